//! The 3D viewport: a wgpu renderer behind an egui paint callback.
//!
//! The scene is drawn in `prepare()` into the viewport's own colour and depth
//! textures (egui's pass may have no depth attachment, and kittest renders
//! without one); `paint()` only blits the colour texture into egui's pass.
//! Pipelines and buffers live in egui-wgpu's `callback_resources`; vertex
//! buffers are re-uploaded only when their geometry key changes.

use super::state::MeshStyle;
use crate::mesh::TriMesh;
use eframe::egui;
use eframe::egui_wgpu::{self, wgpu};
use std::sync::Arc;

/// Floats per vertex: position (3), normal (3), colour (4).
const FLOATS_PER_VERTEX: usize = 10;
/// Scene colour format (egui wants non-sRGB targets; colours are stored as is).
const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// Bytes of one uniform block (mat4 + 4 vec4).
const UNIFORM_BYTES: u64 = 16 * 4 + 4 * 16;
/// Uniform slots: input, offset, lines, plane, contours.
const SLOTS: usize = 5;

const SHADER: &str = r#"
struct Uniforms {
    view_proj: mat4x4<f32>,
    light_dir: vec4<f32>,
    tint: vec4<f32>,
    // x: 1 = lit (triangles), 0 = unlit (lines); y: 1 = cut at the clip plane
    mode: vec4<f32>,
    // Points with dot(clip.xyz, p) > clip.w are cut away (when mode.y = 1).
    clip: vec4<f32>,
};
@group(0) @binding(0) var<uniform> u: Uniforms;

struct VsIn {
    @location(0) pos: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) color: vec4<f32>,
};
struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) normal: vec3<f32>,
    @location(1) color: vec4<f32>,
    @location(2) world: vec3<f32>,
};

@vertex
fn vs_main(v: VsIn) -> VsOut {
    var o: VsOut;
    o.clip = u.view_proj * vec4<f32>(v.pos, 1.0);
    o.normal = v.normal;
    o.color = v.color;
    o.world = v.pos;
    return o;
}

@fragment
fn fs_main(i: VsOut, @builtin(front_facing) front: bool) -> @location(0) vec4<f32> {
    if (u.mode.y > 0.5 && dot(u.clip.xyz, i.world) > u.clip.w) {
        discard;
    }
    var n = normalize(i.normal);
    // Back faces are lit like front faces so open or inverted meshes stay readable.
    if (!front) { n = -n; }
    let lambert = abs(dot(n, normalize(u.light_dir.xyz)));
    let shade = mix(1.0, 0.3 + 0.7 * lambert, u.mode.x);
    let c = i.color * u.tint;
    return vec4<f32>(c.rgb * shade, c.a);
}

struct BlitOut {
    @builtin(position) pos: vec4<f32>,
    @location(0) uv: vec2<f32>,
};

@vertex
fn vs_blit(@builtin(vertex_index) i: u32) -> BlitOut {
    // One triangle covering the viewport.
    let uv = vec2<f32>(f32((i << 1u) & 2u), f32(i & 2u));
    var o: BlitOut;
    o.pos = vec4<f32>(uv.x * 2.0 - 1.0, 1.0 - uv.y * 2.0, 0.0, 1.0);
    o.uv = uv;
    return o;
}

@group(0) @binding(0) var scene_tex: texture_2d<f32>;
@group(0) @binding(1) var scene_sampler: sampler;

@fragment
fn fs_blit(i: BlitOut) -> @location(0) vec4<f32> {
    return textureSample(scene_tex, scene_sampler, i.uv);
}
"#;

/// Vertex data of one mesh: flat-shaded triangles and its wireframe.
pub struct MeshGeometry {
    /// Changes whenever the data changes (GPU buffers follow it).
    pub key: u64,
    /// Triangle-list vertices.
    pub triangles: Vec<f32>,
    /// Line-list vertices of every triangle edge.
    pub wireframe: Vec<f32>,
}

/// Vertex data of a set of lines.
pub struct LineGeometry {
    /// Changes whenever the data changes.
    pub key: u64,
    /// Line-list vertices.
    pub vertices: Vec<f32>,
}

fn push_vertex(out: &mut Vec<f32>, p: [f32; 3], n: [f32; 3], c: [f32; 4]) {
    out.extend_from_slice(&p);
    out.extend_from_slice(&n);
    out.extend_from_slice(&c);
}

fn to_f32(v: glam::DVec3) -> [f32; 3] {
    v.as_vec3().to_array()
}

impl MeshGeometry {
    /// Builds vertices for `mesh` with one colour per face (flat normals from the library).
    pub fn new(
        key: u64,
        mesh: &TriMesh,
        face_color: impl Fn(usize) -> [f32; 4],
        wire: [f32; 4],
    ) -> Self {
        Self::with_corner_colors(key, mesh, |f, _| face_color(f), wire)
    }

    /// Builds vertices for `mesh` with a colour per face corner
    /// (`corner_color(face, vertex)`), interpolated across each face.
    pub fn with_corner_colors(
        key: u64,
        mesh: &TriMesh,
        corner_color: impl Fn(usize, u32) -> [f32; 4],
        wire: [f32; 4],
    ) -> Self {
        let mut triangles = Vec::with_capacity(mesh.num_faces() * 3 * FLOATS_PER_VERTEX);
        let mut wireframe = Vec::with_capacity(mesh.num_faces() * 6 * FLOATS_PER_VERTEX);
        let n_vertices = mesh.num_vertices();
        for (f, face) in mesh.faces.iter().enumerate() {
            if face.iter().any(|&v| v as usize >= n_vertices) {
                continue;
            }
            let n = to_f32(mesh.face_normal(f));
            let t = mesh.triangle(f).map(to_f32);
            for (p, &v) in t.into_iter().zip(face) {
                push_vertex(&mut triangles, p, n, corner_color(f, v));
            }
            for (a, b) in [(0, 1), (1, 2), (2, 0)] {
                push_vertex(&mut wireframe, t[a], n, wire);
                push_vertex(&mut wireframe, t[b], n, wire);
            }
        }
        Self {
            key,
            triangles,
            wireframe,
        }
    }
}

impl LineGeometry {
    /// Lines between vertex pairs of `mesh`.
    pub fn edges(key: u64, mesh: &TriMesh, edges: &[[u32; 2]], color: [f32; 4]) -> Self {
        let mut vertices = Vec::with_capacity(edges.len() * 2 * FLOATS_PER_VERTEX);
        for e in edges {
            let (Some(a), Some(b)) = (
                mesh.positions.get(e[0] as usize),
                mesh.positions.get(e[1] as usize),
            ) else {
                continue;
            };
            push_vertex(&mut vertices, to_f32(*a), [0.0, 0.0, 1.0], color);
            push_vertex(&mut vertices, to_f32(*b), [0.0, 0.0, 1.0], color);
        }
        Self { key, vertices }
    }
}

impl LineGeometry {
    /// Lines from segments (model units), each with its colour.
    pub fn segments<'a>(
        key: u64,
        segments: impl IntoIterator<Item = (&'a [glam::DVec3; 2], [f32; 4])>,
    ) -> Self {
        let mut vertices = Vec::new();
        for ([a, b], color) in segments {
            push_vertex(&mut vertices, to_f32(*a), [0.0, 0.0, 1.0], color);
            push_vertex(&mut vertices, to_f32(*b), [0.0, 0.0, 1.0], color);
        }
        Self { key, vertices }
    }
}

/// The slice plane coloured by its samples: a grid of `cols` x `rows`
/// vertices at `corner(c, r)` with colour `color(c, r)`, unlit, and its
/// outline.
pub fn colored_grid_geometry(
    key: u64,
    cols: usize,
    rows: usize,
    corner: impl Fn(usize, usize) -> [f32; 3],
    color: impl Fn(usize, usize) -> [f32; 4],
) -> MeshGeometry {
    let n = [0.0, 0.0, 1.0];
    let mut triangles = Vec::with_capacity(cols * rows * 6 * FLOATS_PER_VERTEX);
    for r in 0..rows.saturating_sub(1) {
        for c in 0..cols.saturating_sub(1) {
            for (dc, dr) in [(0, 0), (1, 0), (1, 1), (0, 0), (1, 1), (0, 1)] {
                let (cc, rr) = (c + dc, r + dr);
                push_vertex(&mut triangles, corner(cc, rr), n, color(cc, rr));
            }
        }
    }
    let (c1, r1) = (cols.saturating_sub(1), rows.saturating_sub(1));
    let outline = [(0, 0), (c1, 0), (c1, r1), (0, r1)];
    let mut wireframe = Vec::new();
    for i in 0..4 {
        let (a, b) = (outline[i], outline[(i + 1) % 4]);
        push_vertex(&mut wireframe, corner(a.0, a.1), n, [0.1, 0.1, 0.1, 1.0]);
        push_vertex(&mut wireframe, corner(b.0, b.1), n, [0.1, 0.1, 0.1, 1.0]);
    }
    MeshGeometry {
        key,
        triangles,
        wireframe,
    }
}

/// A translucent quad (the slice plane), as two triangles.
pub fn quad_geometry(key: u64, corners: [[f32; 3]; 4], color: [f32; 4]) -> MeshGeometry {
    let mut triangles = Vec::with_capacity(6 * FLOATS_PER_VERTEX);
    let n = [0.0, 0.0, 1.0];
    for i in [0, 1, 2, 0, 2, 3] {
        push_vertex(&mut triangles, corners[i], n, color);
    }
    let mut wireframe = Vec::new();
    for (a, b) in [(0, 1), (1, 2), (2, 3), (3, 0)] {
        push_vertex(&mut wireframe, corners[a], n, [0.1, 0.1, 0.1, 1.0]);
        push_vertex(&mut wireframe, corners[b], n, [0.1, 0.1, 0.1, 1.0]);
    }
    MeshGeometry {
        key,
        triangles,
        wireframe,
    }
}

/// One frame's scene, handed to the paint callback.
#[derive(Clone)]
pub struct FrameScene {
    /// World-to-clip matrix, column major.
    pub view_proj: [f32; 16],
    /// Direction towards the light (world).
    pub light_dir: [f32; 3],
    /// Background colour.
    pub clear: [f64; 4],
    /// Input mesh and how to draw it.
    pub input: Option<(Arc<MeshGeometry>, MeshStyle)>,
    /// Offset mesh and how to draw it.
    pub offset: Option<(Arc<MeshGeometry>, MeshStyle)>,
    /// Feature edges.
    pub features: Option<Arc<LineGeometry>>,
    /// Slice plane.
    pub plane: Option<Arc<MeshGeometry>>,
    /// The slice's contour lines on the plane.
    pub contours: Option<Arc<LineGeometry>>,
    /// Cut the meshes and feature lines away where `dot(n, p) > d`
    /// (`[n.x, n.y, n.z, d]`).
    pub clip: Option<[f32; 4]>,
}

/// A vertex buffer tagged with the key of the data it holds.
#[derive(Default)]
struct GpuBuffer {
    key: Option<u64>,
    buffer: Option<wgpu::Buffer>,
    vertices: u32,
}

impl GpuBuffer {
    fn sync(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, key: u64, data: &[f32]) {
        if self.key == Some(key) {
            return;
        }
        self.key = Some(key);
        self.vertices = (data.len() / FLOATS_PER_VERTEX) as u32;
        if data.is_empty() {
            self.buffer = None;
            return;
        }
        let bytes: Vec<u8> = data.iter().flat_map(|x| x.to_ne_bytes()).collect();
        // Same size (new colours while painting, a new step's positions): refill in place.
        if let Some(b) = &self.buffer
            && b.size() == bytes.len() as u64
        {
            queue.write_buffer(b, 0, &bytes);
            return;
        }
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("wnoffset vertices"),
            size: bytes.len() as u64,
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        queue.write_buffer(&buffer, 0, &bytes);
        self.buffer = Some(buffer);
    }

    fn draw(&self, pass: &mut wgpu::RenderPass<'_>) {
        if let Some(b) = &self.buffer
            && self.vertices > 0
        {
            pass.set_vertex_buffer(0, b.slice(..));
            pass.draw(0..self.vertices, 0..1);
        }
    }
}

/// Colour and depth textures the scene renders into.
struct Target {
    size: [u32; 2],
    color_view: wgpu::TextureView,
    depth_view: wgpu::TextureView,
    blit_group: wgpu::BindGroup,
}

/// GPU state of the viewport, kept in egui-wgpu's callback resources.
pub struct ViewportResources {
    opaque: wgpu::RenderPipeline,
    translucent: wgpu::RenderPipeline,
    lines: wgpu::RenderPipeline,
    blit: wgpu::RenderPipeline,
    blit_layout: wgpu::BindGroupLayout,
    sampler: wgpu::Sampler,
    uniforms: Vec<wgpu::Buffer>,
    uniform_groups: Vec<wgpu::BindGroup>,
    input_tris: GpuBuffer,
    input_wire: GpuBuffer,
    offset_tris: GpuBuffer,
    offset_wire: GpuBuffer,
    features: GpuBuffer,
    plane_tris: GpuBuffer,
    plane_wire: GpuBuffer,
    contours: GpuBuffer,
    target: Option<Target>,
}

/// Creates the viewport's pipelines once and stores them in the renderer's callback resources.
pub fn install(render_state: &egui_wgpu::RenderState) {
    let device = &render_state.device;
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("wnoffset viewport shader"),
        source: wgpu::ShaderSource::Wgsl(SHADER.into()),
    });
    let uniform_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("wnoffset uniforms"),
        entries: &[wgpu::BindGroupLayoutEntry {
            binding: 0,
            visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        }],
    });
    let blit_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("wnoffset blit"),
        entries: &[
            wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Texture {
                    sample_type: wgpu::TextureSampleType::Float { filterable: true },
                    view_dimension: wgpu::TextureViewDimension::D2,
                    multisampled: false,
                },
                count: None,
            },
            wgpu::BindGroupLayoutEntry {
                binding: 1,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                count: None,
            },
        ],
    });
    let scene_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("wnoffset scene"),
        bind_group_layouts: &[Some(&uniform_layout)],
        immediate_size: 0,
    });
    let blit_pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("wnoffset blit"),
        bind_group_layouts: &[Some(&blit_layout)],
        immediate_size: 0,
    });
    let attributes = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32x4];
    let vertex_layout = Some(wgpu::VertexBufferLayout {
        array_stride: (FLOATS_PER_VERTEX * 4) as u64,
        step_mode: wgpu::VertexStepMode::Vertex,
        attributes: &attributes,
    });
    let scene_pipeline = |label: &str,
                          topology: wgpu::PrimitiveTopology,
                          depth_write: bool,
                          blend: Option<wgpu::BlendState>,
                          bias: wgpu::DepthBiasState| {
        device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some(label),
            layout: Some(&scene_layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs_main"),
                compilation_options: Default::default(),
                buffers: std::slice::from_ref(&vertex_layout),
            },
            primitive: wgpu::PrimitiveState {
                topology,
                cull_mode: None,
                ..Default::default()
            },
            depth_stencil: Some(wgpu::DepthStencilState {
                format: DEPTH_FORMAT,
                depth_write_enabled: Some(depth_write),
                depth_compare: Some(wgpu::CompareFunction::LessEqual),
                stencil: Default::default(),
                bias,
            }),
            multisample: Default::default(),
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some("fs_main"),
                compilation_options: Default::default(),
                targets: &[Some(wgpu::ColorTargetState {
                    format: COLOR_FORMAT,
                    blend,
                    write_mask: wgpu::ColorWrites::ALL,
                })],
            }),
            multiview_mask: None,
            cache: None,
        })
    };
    // Triangles are pushed back a little so wireframes and feature lines win the depth test.
    let push_back = wgpu::DepthBiasState {
        constant: 2,
        slope_scale: 1.0,
        clamp: 0.0,
    };
    let opaque = scene_pipeline(
        "wnoffset opaque",
        wgpu::PrimitiveTopology::TriangleList,
        true,
        None,
        push_back,
    );
    let translucent = scene_pipeline(
        "wnoffset translucent",
        wgpu::PrimitiveTopology::TriangleList,
        false,
        Some(wgpu::BlendState::ALPHA_BLENDING),
        push_back,
    );
    let lines = scene_pipeline(
        "wnoffset lines",
        wgpu::PrimitiveTopology::LineList,
        true,
        None,
        Default::default(),
    );
    let blit = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("wnoffset blit"),
        layout: Some(&blit_pipeline_layout),
        vertex: wgpu::VertexState {
            module: &module,
            entry_point: Some("vs_blit"),
            compilation_options: Default::default(),
            buffers: &[],
        },
        primitive: Default::default(),
        depth_stencil: None,
        multisample: Default::default(),
        fragment: Some(wgpu::FragmentState {
            module: &module,
            entry_point: Some("fs_blit"),
            compilation_options: Default::default(),
            targets: &[Some(wgpu::ColorTargetState {
                format: render_state.target_format,
                blend: None,
                write_mask: wgpu::ColorWrites::ALL,
            })],
        }),
        multiview_mask: None,
        cache: None,
    });
    let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
        label: Some("wnoffset blit sampler"),
        mag_filter: wgpu::FilterMode::Linear,
        min_filter: wgpu::FilterMode::Linear,
        ..Default::default()
    });
    let uniforms: Vec<wgpu::Buffer> = (0..SLOTS)
        .map(|_| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("wnoffset uniform"),
                size: UNIFORM_BYTES,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        })
        .collect();
    let uniform_groups = uniforms
        .iter()
        .map(|b| {
            device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("wnoffset uniform group"),
                layout: &uniform_layout,
                entries: &[wgpu::BindGroupEntry {
                    binding: 0,
                    resource: b.as_entire_binding(),
                }],
            })
        })
        .collect();
    let resources = ViewportResources {
        opaque,
        translucent,
        lines,
        blit,
        blit_layout,
        sampler,
        uniforms,
        uniform_groups,
        input_tris: GpuBuffer::default(),
        input_wire: GpuBuffer::default(),
        offset_tris: GpuBuffer::default(),
        offset_wire: GpuBuffer::default(),
        features: GpuBuffer::default(),
        plane_tris: GpuBuffer::default(),
        plane_wire: GpuBuffer::default(),
        contours: GpuBuffer::default(),
        target: None,
    };
    render_state
        .renderer
        .write()
        .callback_resources
        .insert(resources);
}

impl ViewportResources {
    fn ensure_target(&mut self, device: &wgpu::Device, size: [u32; 2]) {
        if self.target.as_ref().is_some_and(|t| t.size == size) {
            return;
        }
        let extent = wgpu::Extent3d {
            width: size[0],
            height: size[1],
            depth_or_array_layers: 1,
        };
        let texture = |label: &str, format: wgpu::TextureFormat, usage: wgpu::TextureUsages| {
            device
                .create_texture(&wgpu::TextureDescriptor {
                    label: Some(label),
                    size: extent,
                    mip_level_count: 1,
                    sample_count: 1,
                    dimension: wgpu::TextureDimension::D2,
                    format,
                    usage,
                    view_formats: &[],
                })
                .create_view(&Default::default())
        };
        let color_view = texture(
            "wnoffset scene colour",
            COLOR_FORMAT,
            wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
        );
        let depth_view = texture(
            "wnoffset scene depth",
            DEPTH_FORMAT,
            wgpu::TextureUsages::RENDER_ATTACHMENT,
        );
        let blit_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("wnoffset blit group"),
            layout: &self.blit_layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::TextureView(&color_view),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::Sampler(&self.sampler),
                },
            ],
        });
        self.target = Some(Target {
            size,
            color_view,
            depth_view,
            blit_group,
        });
    }
}

/// Uniform block bytes: matrix, light, tint, mode.
fn uniform_bytes(
    view_proj: &[f32; 16],
    light: [f32; 3],
    tint: [f32; 4],
    lit: bool,
    clip: Option<[f32; 4]>,
) -> Vec<u8> {
    let mut floats = Vec::with_capacity(32);
    floats.extend_from_slice(view_proj);
    floats.extend_from_slice(&[light[0], light[1], light[2], 0.0]);
    floats.extend_from_slice(&tint);
    let cut = if clip.is_some() { 1.0 } else { 0.0 };
    floats.extend_from_slice(&[if lit { 1.0 } else { 0.0 }, cut, 0.0, 0.0]);
    floats.extend_from_slice(&clip.unwrap_or([0.0; 4]));
    floats.iter().flat_map(|x| x.to_ne_bytes()).collect()
}

/// The paint callback of one frame.
pub struct ViewportCallback {
    /// What to draw.
    pub scene: FrameScene,
    /// Viewport size in pixels.
    pub size_px: [u32; 2],
}

/// Alpha of translucent meshes.
const TRANSLUCENT_ALPHA: f32 = 0.35;

impl egui_wgpu::CallbackTrait for ViewportCallback {
    fn prepare(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        _screen: &egui_wgpu::ScreenDescriptor,
        encoder: &mut wgpu::CommandEncoder,
        resources: &mut egui_wgpu::CallbackResources,
    ) -> Vec<wgpu::CommandBuffer> {
        let Some(res) = resources.get_mut::<ViewportResources>() else {
            return Vec::new();
        };
        let size = [self.size_px[0].max(1), self.size_px[1].max(1)];
        res.ensure_target(device, size);
        let s = &self.scene;
        if let Some((g, _)) = &s.input {
            res.input_tris.sync(device, queue, g.key, &g.triangles);
            res.input_wire.sync(device, queue, g.key, &g.wireframe);
        }
        if let Some((g, _)) = &s.offset {
            res.offset_tris.sync(device, queue, g.key, &g.triangles);
            res.offset_wire.sync(device, queue, g.key, &g.wireframe);
        }
        if let Some(g) = &s.features {
            res.features.sync(device, queue, g.key, &g.vertices);
        }
        if let Some(g) = &s.plane {
            res.plane_tris.sync(device, queue, g.key, &g.triangles);
            res.plane_wire.sync(device, queue, g.key, &g.wireframe);
        }
        if let Some(g) = &s.contours {
            res.contours.sync(device, queue, g.key, &g.vertices);
        }
        let alpha = |style: &MeshStyle| {
            if style.translucent {
                TRANSLUCENT_ALPHA
            } else {
                1.0
            }
        };
        let input_alpha = s.input.as_ref().map_or(1.0, |(_, st)| alpha(st));
        let offset_alpha = s.offset.as_ref().map_or(1.0, |(_, st)| alpha(st));
        // The plane and its contours lie on the clip plane: never cut.
        let tints = [
            ([1.0, 1.0, 1.0, input_alpha], true, s.clip),
            ([1.0, 1.0, 1.0, offset_alpha], true, s.clip),
            ([1.0, 1.0, 1.0, 1.0], false, s.clip),
            ([1.0, 1.0, 1.0, 1.0], false, None),
            ([1.0, 1.0, 1.0, 1.0], false, None),
        ];
        for (buffer, (tint, lit, clip)) in res.uniforms.iter().zip(tints) {
            queue.write_buffer(
                buffer,
                0,
                &uniform_bytes(&s.view_proj, s.light_dir, tint, lit, clip),
            );
        }
        let Some(target) = &res.target else {
            return Vec::new();
        };
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("wnoffset scene"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &target.color_view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color {
                        r: s.clear[0],
                        g: s.clear[1],
                        b: s.clear[2],
                        a: s.clear[3],
                    }),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &target.depth_view,
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(1.0),
                    store: wgpu::StoreOp::Store,
                }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        let visible = |m: &Option<(Arc<MeshGeometry>, MeshStyle)>| {
            m.as_ref().map(|(_, st)| *st).filter(|st| st.visible)
        };
        let input = visible(&s.input);
        let offset = visible(&s.offset);
        // Opaque surfaces first, then lines, then everything translucent.
        pass.set_pipeline(&res.opaque);
        if input.is_some_and(|st| !st.translucent) {
            pass.set_bind_group(0, &res.uniform_groups[0], &[]);
            res.input_tris.draw(&mut pass);
        }
        if offset.is_some_and(|st| !st.translucent) {
            pass.set_bind_group(0, &res.uniform_groups[1], &[]);
            res.offset_tris.draw(&mut pass);
        }
        pass.set_pipeline(&res.lines);
        pass.set_bind_group(0, &res.uniform_groups[2], &[]);
        if s.features.is_some() {
            res.features.draw(&mut pass);
        }
        if input.is_some_and(|st| st.wireframe) {
            res.input_wire.draw(&mut pass);
        }
        if offset.is_some_and(|st| st.wireframe) {
            res.offset_wire.draw(&mut pass);
        }
        if s.plane.is_some() {
            pass.set_bind_group(0, &res.uniform_groups[3], &[]);
            res.plane_wire.draw(&mut pass);
        }
        if s.contours.is_some() {
            pass.set_bind_group(0, &res.uniform_groups[4], &[]);
            res.contours.draw(&mut pass);
        }
        pass.set_pipeline(&res.translucent);
        if s.plane.is_some() {
            pass.set_bind_group(0, &res.uniform_groups[3], &[]);
            res.plane_tris.draw(&mut pass);
        }
        if offset.is_some_and(|st| st.translucent) {
            pass.set_bind_group(0, &res.uniform_groups[1], &[]);
            res.offset_tris.draw(&mut pass);
        }
        if input.is_some_and(|st| st.translucent) {
            pass.set_bind_group(0, &res.uniform_groups[0], &[]);
            res.input_tris.draw(&mut pass);
        }
        Vec::new()
    }

    fn paint(
        &self,
        _info: egui::PaintCallbackInfo,
        pass: &mut wgpu::RenderPass<'static>,
        resources: &egui_wgpu::CallbackResources,
    ) {
        let Some(res) = resources.get::<ViewportResources>() else {
            return;
        };
        let Some(target) = &res.target else {
            return;
        };
        pass.set_pipeline(&res.blit);
        pass.set_bind_group(0, &target.blit_group, &[]);
        pass.draw(0..3, 0..1);
    }
}
