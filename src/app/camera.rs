//! Orbit camera: the only transforms the editor computes itself.

use glam::{DVec3, Mat4, Vec3};

/// A camera orbiting a target point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OrbitCamera {
    /// Point looked at.
    pub target: Vec3,
    /// Distance from the target to the eye.
    pub distance: f32,
    /// Rotation about the up (z) axis, radians.
    pub yaw: f32,
    /// Elevation above the xy plane, radians.
    pub pitch: f32,
    /// Vertical field of view, radians.
    pub fov_y: f32,
    /// Radius of the scene, for the clip planes.
    pub radius: f32,
}

impl Default for OrbitCamera {
    fn default() -> Self {
        Self {
            target: Vec3::ZERO,
            distance: 3.0,
            yaw: 0.8,
            pitch: 0.5,
            fov_y: 40f32.to_radians(),
            radius: 1.0,
        }
    }
}

impl OrbitCamera {
    /// Unit vector from the target towards the eye.
    pub fn back(&self) -> Vec3 {
        let (sy, cy) = self.yaw.sin_cos();
        let (sp, cp) = self.pitch.sin_cos();
        Vec3::new(cp * cy, cp * sy, sp)
    }

    /// Eye position.
    pub fn eye(&self) -> Vec3 {
        self.target + self.distance * self.back()
    }

    /// World-to-clip matrix (wgpu depth range 0..1).
    pub fn view_proj(&self, aspect: f32) -> Mat4 {
        let view = glam::camera::rh::view::look_at_mat4(self.eye(), self.target, Vec3::Z);
        // Clip planes from the scene radius, so nothing is cut at any zoom.
        let near = (self.distance - 2.0 * self.radius)
            .max(self.distance * 1e-3)
            .max(1e-6);
        let far = self.distance + 2.0 * self.radius;
        // wgpu's clip space is DirectX's: y up, depth 0..1.
        glam::camera::rh::proj::directx::perspective(self.fov_y, aspect.max(1e-3), near, far) * view
    }

    /// Rotates by a drag of `(dx, dy)` points.
    pub fn orbit(&mut self, dx: f32, dy: f32) {
        self.yaw -= dx * 0.01;
        let limit = std::f32::consts::FRAC_PI_2 - 0.01;
        self.pitch = (self.pitch + dy * 0.01).clamp(-limit, limit);
    }

    /// Moves the target by a drag of `(dx, dy)` points in a view `height` points tall.
    pub fn pan(&mut self, dx: f32, dy: f32, height: f32) {
        let back = self.back();
        let right = Vec3::Z.cross(back).normalize_or_zero();
        let up = back.cross(right);
        let per_point = 2.0 * self.distance * (0.5 * self.fov_y).tan() / height.max(1.0);
        self.target += (-dx * right + dy * up) * per_point;
    }

    /// Zooms by a scroll of `delta` points (positive: closer).
    pub fn zoom(&mut self, delta: f32) {
        let factor = (-delta * 0.002).exp();
        self.distance = (self.distance * factor).clamp(self.radius * 0.01, self.radius * 100.0);
    }

    /// The viewing ray through the point `(x, y)` of the image in normalized
    /// device coordinates (-1..1, y up) of a view with this `aspect`:
    /// `(origin, direction)`, the direction scaled so that its component
    /// along the view axis is 1 (a hit at ray parameter `t` lies at depth `t`).
    pub fn ray(&self, x: f32, y: f32, aspect: f32) -> (DVec3, DVec3) {
        let back = self.back().as_dvec3();
        let right = DVec3::Z.cross(back).normalize_or_zero();
        let up = back.cross(right);
        let tan = (0.5 * self.fov_y as f64).tan();
        let dir =
            -back + (x as f64 * tan * aspect.max(1e-3) as f64) * right + (y as f64 * tan) * up;
        (self.eye().as_dvec3(), dir)
    }

    /// Where `p` appears in a view of `size` points (from its top left),
    /// `None` behind the eye.
    pub fn project(&self, p: Vec3, size: [f32; 2]) -> Option<[f32; 2]> {
        let clip = self.view_proj(size[0] / size[1].max(1.0)) * p.extend(1.0);
        (clip.w > 1e-9).then(|| {
            let (x, y) = (clip.x / clip.w, clip.y / clip.w);
            [(x + 1.0) * 0.5 * size[0], (1.0 - y) * 0.5 * size[1]]
        })
    }

    /// Model units one point of a view `height` points tall spans at `depth`
    /// in front of the eye.
    pub fn world_per_point(&self, depth: f64, height: f32) -> f64 {
        2.0 * depth * (0.5 * self.fov_y as f64).tan() / height.max(1.0) as f64
    }

    /// Frames the box `(lo, hi)`.
    pub fn fit(&mut self, lo: Vec3, hi: Vec3) {
        self.target = 0.5 * (lo + hi);
        self.radius = (0.5 * (hi - lo).length()).max(1e-6);
        self.distance = self.radius / (0.5 * self.fov_y).sin() * 1.05;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ray_projects_back_to_its_pixel() {
        let cam = OrbitCamera {
            target: Vec3::new(0.3, -0.2, 0.1),
            distance: 4.0,
            yaw: 1.1,
            pitch: -0.4,
            ..OrbitCamera::default()
        };
        let aspect = 1.6;
        let m = cam.view_proj(aspect);
        for (x, y) in [(0.0, 0.0), (0.5, -0.3), (-0.9, 0.8)] {
            let (o, d) = cam.ray(x, y, aspect);
            for t in [1.0, 3.5] {
                let p = (o + t * d).as_vec3();
                let clip = m * p.extend(1.0);
                let ndc = clip.truncate() / clip.w;
                assert!(
                    (ndc.x - x).abs() < 1e-4 && (ndc.y - y).abs() < 1e-4,
                    "{ndc}"
                );
                // Depth along the view axis is the ray parameter.
                let depth = (p - cam.eye()).dot(-cam.back());
                assert!((depth - t as f32).abs() < 1e-4);
            }
        }
        // One point at the target's depth: the view height over the point count.
        let h = cam.world_per_point(cam.distance as f64, 500.0);
        let full = 2.0 * cam.distance as f64 * (0.5 * cam.fov_y as f64).tan();
        assert!((h * 500.0 - full).abs() < 1e-9);
    }
}
