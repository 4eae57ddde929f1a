//! What the viewport draws each frame: vertex data for the input, the offset,
//! feature lines and the slice plane, rebuilt only when its key changes.

use super::*;
use crate::app::colormap::value_range;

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
            .map(|m| m.intersecting_faces.as_slice());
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
        let plane = if view.show_plane {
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
        } else {
            None
        };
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
            offset: offset_mesh
                .and(self.cache.offset.as_ref())
                .map(|(_, g)| (g.clone(), view.offset)),
            features: view
                .feature_edges
                .then(|| self.cache.features.as_ref().map(|(_, g)| g.clone()))
                .flatten(),
            plane,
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

    /// The colour bar of the slice, made by the library's own colour map.
    pub(super) fn colorbar(&mut self, ctx: &egui::Context) -> egui::TextureHandle {
        if let Some(t) = &self.colorbar {
            return t.clone();
        }
        let n = 256;
        let grid = SliceGrid {
            axis: Axis::Z,
            offset: 0.0,
            width: n,
            height: 1,
            origin: DVec3::ZERO,
            step_u: DVec3::X,
            step_v: DVec3::Y,
            values: (0..n).map(|i| i as f64 / (n - 1) as f64).collect(),
        };
        let image = egui::ColorImage::from_rgba_unmultiplied([n, 1], &grid.to_rgba(&[]));
        let t = ctx.load_texture("wnoffset-colorbar", image, egui::TextureOptions::LINEAR);
        self.colorbar = Some(t.clone());
        t
    }
}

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
