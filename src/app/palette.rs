//! The editor's colours: the input and offset meshes, highlights, and a
//! stable colour per patch id.

/// Colour of patch `id` (a fixed hash, so colours are stable between runs).
pub fn patch_color(id: u32) -> [f32; 4] {
    let h = id.wrapping_mul(2_654_435_761);
    let c = |s: u32| 0.35 + 0.6 * (((h >> s) & 0xff) as f32 / 255.0);
    [c(0), c(8), c(16), 1.0]
}

/// The input mesh.
pub(crate) const INPUT_RED: [f32; 4] = [0.85, 0.18, 0.15, 1.0];

/// The offset mesh.
pub(crate) const OFFSET_BLUE: [f32; 4] = [0.2, 0.42, 0.92, 1.0];

/// Self-intersecting faces and other highlights.
pub(crate) const HIGHLIGHT: [f32; 4] = [1.0, 0.9, 0.1, 1.0];
