//! What the viewport draws each frame: vertex data for the input, the offset,
//! feature lines and the slice plane, rebuilt only when its key changes.

use super::*;
use crate::app::colormap::{ColorMap, value_range};
use crate::app::viewport::colored_grid_geometry;

/// Colour of a vertex without a value (off the feature lines, for the
/// dihedral change).
const NO_VALUE_GREY: [f32; 4] = [0.45, 0.45, 0.45, 1.0];

/// Per-vertex values and the range of their colour bar.
#[derive(Clone, Debug)]
pub(super) struct ColoredValues {
    /// One value per offset vertex (NaN: none).
    pub values: Arc<Vec<f64>>,
    /// Value at the bar's first colour.
    pub lo: f64,
    /// Value at its last colour.
    pub hi: f64,
}

/// Cached vertex data, rebuilt when its key changes.
#[derive(Default)]
pub(super) struct SceneCache {
    input: Option<(u64, Arc<MeshGeometry>)>,
    offset: Option<(u64, Arc<MeshGeometry>)>,
    features: Option<(u64, Arc<LineGeometry>)>,
    plane: Option<(u64, Arc<MeshGeometry>)>,
    contours: Option<(u64, Arc<LineGeometry>)>,
}

impl EditorApp {
    pub(super) fn scene(&mut self, size_px: [u32; 2], ui: &egui::Ui) -> Option<FrameScene> {
        let input = self.doc.input.clone()?;
        let values = self.vertex_values();
        let view = &self.settings.view;
        let v = self.doc.input_version;
        let patch_mode = view.patch_colors && self.doc.patches.is_some();
        let selected = self.doc.selected_patch;
        let patches = self.doc.patches.as_deref().filter(|_| patch_mode);
        let face_color = |base: [f32; 4]| {
            move |f: usize| match (patches, patch_mode) {
                (Some(p), true) => {
                    let id = p.get(f).copied().unwrap_or(0);
                    let c = patch_color(id);
                    if selected.is_some_and(|s| s != id) {
                        [c[0] * 0.55, c[1] * 0.55, c[2] * 0.55, 1.0]
                    } else {
                        c
                    }
                }
                _ => base,
            }
        };
        let key_input = hash(&[
            v,
            patch_mode as u64,
            selected.map_or(u64::MAX, u64::from),
            if patch_mode {
                self.doc.patches_version
            } else {
                0
            },
        ]);
        if self
            .cache
            .input
            .as_ref()
            .is_none_or(|(k, _)| *k != key_input)
        {
            let g = MeshGeometry::new(
                key_input,
                &input,
                face_color(INPUT_RED),
                [0.3, 0.05, 0.05, 1.0],
            );
            self.cache.input = Some((key_input, Arc::new(g)));
        }
        let highlight: Option<&[u32]> = self
            .doc
            .metrics
            .as_ref()
            .filter(|_| view.highlight_intersections)
            .filter(|m| m.step == self.doc.shown_step)
            .map(|m| m.report.self_intersections.faces.as_slice());
        let step = self.doc.shown_step;
        let key_offset = hash(&[
            key_input,
            step as u64,
            self.doc.steps_done() as u64,
            highlight.map_or(0, |_| self.metrics_version + 1),
            values.as_ref().map_or(0, |_| {
                self.metrics_version + 1 + ((view.color_map as u64) << 40)
            }),
            view.color_by as u64,
        ]);
        let offset_mesh = (step > 0).then(|| self.doc.history.get(step)).flatten();
        if let Some(positions) = offset_mesh
            && self
                .cache
                .offset
                .as_ref()
                .is_none_or(|(k, _)| *k != key_offset)
        {
            let mesh = TriMesh {
                positions: positions.as_ref().clone(),
                faces: input.faces.clone(),
                patches: None,
            };
            let hl: std::collections::HashSet<u32> =
                highlight.unwrap_or(&[]).iter().copied().collect();
            let base = face_color(OFFSET_BLUE);
            let map = view.color_map;
            let g = MeshGeometry::with_corner_colors(
                key_offset,
                &mesh,
                |f, v| {
                    if hl.contains(&(f as u32)) {
                        return HIGHLIGHT;
                    }
                    match &values {
                        Some(ColoredValues { values, lo, hi }) => {
                            match values.get(v as usize).filter(|x| x.is_finite()) {
                                Some(x) => map.rgba((x - lo) / (hi - lo)),
                                None => NO_VALUE_GREY,
                            }
                        }
                        None => base(f),
                    }
                },
                [0.05, 0.1, 0.3, 1.0],
            );
            self.cache.offset = Some((key_offset, Arc::new(g)));
        }
        let key_features = hash(&[v, 7, self.doc.features_version]);
        if self
            .cache
            .features
            .as_ref()
            .is_none_or(|(k, _)| *k != key_features)
        {
            let g = LineGeometry::edges(
                key_features,
                &input,
                &self.doc.feature_edges,
                [0.05, 0.05, 0.05, 1.0],
            );
            self.cache.features = Some((key_features, Arc::new(g)));
        }
        // The slice itself once it shows the plane asked for; until then an
        // outline quad where it will be.
        let shown =
            self.doc.slice.as_ref().map(|s| &s.result).filter(|r| {
                r.plane == self.settings.slice.plane() && r.at == self.settings.slice.at
            });
        let map = self.settings.slice.color_map;
        let plane = if !view.show_plane {
            None
        } else if let Some(r) = shown {
            let key = hash(&[self.slice_version, map as u64, 11]);
            if self.cache.plane.as_ref().is_none_or(|(k, _)| *k != key) {
                self.cache.plane = Some((key, Arc::new(slice_plane_geometry(key, r, map))));
            }
            self.cache.plane.as_ref().map(|(_, g)| g.clone())
        } else {
            let corners = plane_corners(
                &input,
                self.doc.slice.as_ref().map(|s| &s.result),
                &self.settings.slice,
            );
            corners.and_then(|(corners, key)| {
                if self.cache.plane.as_ref().is_none_or(|(k, _)| *k != key) {
                    let g = viewport::quad_geometry(key, corners, [0.2, 0.8, 0.3, 0.25]);
                    self.cache.plane = Some((key, Arc::new(g)));
                }
                self.cache.plane.as_ref().map(|(_, g)| g.clone())
            })
        };
        let contours = shown.filter(|_| view.show_plane).map(|r| {
            let key = hash(&[self.slice_version, 13]);
            if self.cache.contours.as_ref().is_none_or(|(k, _)| *k != key) {
                let lines = r.contours.iter().flat_map(|c| {
                    let color = if c.target {
                        [0.0, 0.67, 0.0, 1.0]
                    } else {
                        [0.0, 0.0, 0.0, 1.0]
                    };
                    c.segments.iter().map(move |s| (s, color))
                });
                self.cache.contours = Some((key, Arc::new(LineGeometry::segments(key, lines))));
            }
            self.cache.contours.as_ref().map(|(_, g)| g.clone())
        });
        let clip = shown.filter(|_| self.settings.slice.cut).map(|r| {
            let (n, d) = r.grid.plane();
            [n.x as f32, n.y as f32, n.z as f32, d as f32]
        });
        let aspect = size_px[0] as f32 / size_px[1].max(1) as f32;
        let bg = ui.visuals().extreme_bg_color;
        let srgb = |c: u8| c as f64 / 255.0;
        Some(FrameScene {
            view_proj: self.camera.view_proj(aspect).to_cols_array(),
            light_dir: self.camera.back().to_array(),
            clear: [srgb(bg.r()), srgb(bg.g()), srgb(bg.b()), 1.0],
            input: self
                .cache
                .input
                .as_ref()
                .map(|(_, g)| (g.clone(), view.input)),
            // Coloured by a value, the offset is drawn opaque: at the
            // translucent alpha its colours could not be read.
            offset: offset_mesh.and(self.cache.offset.as_ref()).map(|(_, g)| {
                let mut style = view.offset;
                style.translucent &= values.is_none();
                (g.clone(), style)
            }),
            features: view
                .feature_edges
                .then(|| self.cache.features.as_ref().map(|(_, g)| g.clone()))
                .flatten(),
            plane,
            contours: contours.flatten(),
            clip,
        })
    }

    /// The values the offset is coloured by, with the colour bar's range:
    /// `None` unless a value is chosen and the shown step is measured.
    pub(super) fn vertex_values(&mut self) -> Option<ColoredValues> {
        let by = self.settings.view.color_by;
        let m = self
            .doc
            .metrics
            .as_ref()
            .filter(|m| m.step == self.doc.shown_step && self.doc.shown_step > 0)?;
        let key = (self.metrics_version, by);
        if self.values_cache.as_ref().is_none_or(|(k, _)| *k != key) {
            let colored = m.vertex_values(by).and_then(|values| {
                let (lo, hi) = value_range(&values)?;
                Some(ColoredValues {
                    values: Arc::new(values),
                    lo,
                    hi,
                })
            });
            self.values_cache = Some((key, colored));
        }
        self.values_cache.as_ref().and_then(|(_, v)| v.clone())
    }

    /// The colour bar of the slice's colour map.
    pub(super) fn colorbar(&mut self, ctx: &egui::Context) -> egui::TextureHandle {
        let map = self.settings.slice.color_map;
        if let Some((m, t)) = &self.colorbar
            && *m == map
        {
            return t.clone();
        }
        let n = 256;
        let rgba: Vec<u8> = (0..n)
            .flat_map(|i| map.rgba8(i as f64 / (n - 1) as f64))
            .collect();
        let image = egui::ColorImage::from_rgba_unmultiplied([n, 1], &rgba);
        let t = ctx.load_texture("wnoffset-colorbar", image, egui::TextureOptions::LINEAR);
        self.colorbar = Some((map, t.clone()));
        t
    }
}

/// Largest number of vertices along a side of the slice drawn in 3D: the
/// grid is subsampled to it (the 2D view shows every sample).
const PLANE_GRID: usize = 129;

/// The slice drawn on its plane: the samples' colours on a vertex grid
/// (subsampled to [`PLANE_GRID`]), slightly translucent.
fn slice_plane_geometry(key: u64, r: &SliceResult, map: ColorMap) -> MeshGeometry {
    let g = &r.grid;
    let (cols, rows) = (g.width.clamp(2, PLANE_GRID), g.height.clamp(2, PLANE_GRID));
    let sample = |c: usize, r: usize| {
        let col = c * (g.width - 1) / (cols - 1);
        let row = r * (g.height - 1) / (rows - 1);
        (col, row)
    };
    colored_grid_geometry(
        key,
        cols,
        rows,
        |c, r| {
            let (col, row) = sample(c, r);
            g.point(col, row).as_vec3().to_array()
        },
        |c, r| {
            let (col, row) = sample(c, r);
            let mut rgba = map.rgba(g.value(col, row));
            rgba[3] = SLICE_ALPHA;
            rgba
        },
    )
}

/// Alpha of the slice drawn in 3D: the meshes show through a little.
const SLICE_ALPHA: f32 = 0.85;

/// Corners of the slice plane and a key of them: the extent of the slice
/// grid when it shows the requested plane, else (while it is computed) the
/// box for an axis-aligned plane and the previous grid for a free one.
fn plane_corners(
    mesh: &TriMesh,
    shown: Option<&SliceResult>,
    s: &crate::app::state::SliceSettings,
) -> Option<([[f32; 3]; 4], u64)> {
    let current = shown.filter(|r| r.plane == s.plane());
    let corners = match current.or(shown.filter(|_| s.free)) {
        Some(r) => {
            let g = &r.grid;
            let a = g.origin - 0.5 * (g.step_u + g.step_v);
            let (u, v) = (g.width as f64 * g.step_u, g.height as f64 * g.step_v);
            [a, a + u, a + u + v, a + v]
        }
        None if s.free => return None,
        None => {
            let axis = s.field_axis();
            let (iu, iv) = axis.image_axes();
            let (lo, hi) = mesh.bounding_box().unwrap_or((DVec3::ZERO, DVec3::ONE));
            let corner = |u: f64, v: f64| {
                let mut p = DVec3::ZERO;
                p[axis.index()] = lo[axis.index()] + s.at * (hi - lo)[axis.index()];
                p[iu] = u;
                p[iv] = v;
                p
            };
            [
                corner(lo[iu], lo[iv]),
                corner(hi[iu], lo[iv]),
                corner(hi[iu], hi[iv]),
                corner(lo[iu], hi[iv]),
            ]
        }
    };
    let corners = corners.map(|p| p.as_vec3().to_array());
    let key = hash(
        &corners
            .iter()
            .flatten()
            .map(|x| x.to_bits() as u64)
            .collect::<Vec<_>>(),
    );
    Some((corners, key))
}

fn hash(values: &[u64]) -> u64 {
    use std::hash::{Hash, Hasher};
    let mut h = std::collections::hash_map::DefaultHasher::new();
    values.hash(&mut h);
    h.finish()
}
