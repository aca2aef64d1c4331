//! The view volume of one camera, for skipping the parts of the scene that cannot reach
//! the image.
//!
//! The rasterizer clips every triangle to the view volume and scissors every fragment to
//! its tile, so a triangle wholly outside the volume writes no pixel. Skipping the chunks
//! and runs of triangles whose bounds lie outside it therefore leaves each image
//! bit-identical, while software rasterizers (lavapipe, llvmpipe) no longer transform,
//! clip and bin those triangles.

use crate::camera::Mat4;

/// Slack added to every test, metres: the GPU transforms `f32` positions with an `f32`
/// matrix, so a vertex's clip coordinates differ from this module's `f64` ones by about
/// 1e-3 m at the 10 km a track may span. A ball is excluded only when it lies this much
/// further outside than its radius.
const MARGIN_M: f64 = 1.0;

/// The six planes of a view-projection's clip volume (`-w <= x, y <= w`, `0 <= z <= w`),
/// each scaled so that its value at a point is the point's distance inside it, in metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frustum {
    planes: [[f64; 4]; 6],
}

impl Frustum {
    /// The clip volume of `view_proj` (projection times view, as the shader applies it).
    pub fn of(view_proj: &Mat4) -> Self {
        let m = &view_proj.0;
        let row = |i: usize| m[i];
        let add = |a: [f64; 4], b: [f64; 4], s: f64| {
            [
                a[0] + s * b[0],
                a[1] + s * b[1],
                a[2] + s * b[2],
                a[3] + s * b[3],
            ]
        };
        let w = row(3);
        let raw = [
            add(w, row(0), 1.0),  // x >= -w
            add(w, row(0), -1.0), // x <= w
            add(w, row(1), 1.0),  // y >= -w
            add(w, row(1), -1.0), // y <= w
            row(2),               // z >= 0
            add(w, row(2), -1.0), // z <= w
        ];
        let planes = raw.map(|p| {
            let n = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
            if n > 0.0 && n.is_finite() {
                p.map(|v| v / n)
            } else {
                // A degenerate plane excludes nothing.
                [0.0, 0.0, 0.0, f64::INFINITY]
            }
        });
        Self { planes }
    }

    /// Whether the ball of `radius` around `centre` lies wholly outside the volume (by more
    /// than the margin), so that nothing inside it can be seen.
    pub fn excludes(&self, centre: [f64; 3], radius: f64) -> bool {
        self.planes.iter().any(|p| {
            let d = p[0] * centre[0] + p[1] * centre[1] + p[2] * centre[2] + p[3];
            d < -(radius + MARGIN_M)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{CameraConfig, CameraPose};

    fn looking_east() -> (CameraConfig, Frustum) {
        let cam = CameraConfig::default();
        let pose = CameraPose::on_car(&cam, 0.0, 0.0, 0.0);
        let f = Frustum::of(&cam.full_projection().mul(&pose.view()));
        (cam, f)
    }

    #[test]
    fn what_is_ahead_is_kept_and_what_is_behind_or_aside_is_not() {
        let (_, f) = looking_east();
        assert!(!f.excludes([30.0, 0.0, 0.0], 1.0), "ahead");
        assert!(!f.excludes([30.0, 10.0, 0.0], 1.0), "ahead, a little left");
        assert!(f.excludes([-30.0, 0.0, 0.0], 5.0), "behind");
        assert!(f.excludes([0.0, 60.0, 0.0], 5.0), "to the left");
        assert!(
            f.excludes([10.0, -40.0, 0.0], 5.0),
            "to the right, slightly ahead"
        );
        assert!(f.excludes([2_000.0, 0.0, 0.0], 5.0), "beyond the far plane");
    }

    #[test]
    fn a_ball_that_reaches_into_the_volume_is_kept() {
        // A level camera, whose side planes are vertical.
        let cam = CameraConfig {
            pitch_deg: 0.0,
            ..CameraConfig::default()
        };
        let pose = CameraPose::on_car(&cam, 0.0, 0.0, 0.0);
        let f = Frustum::of(&cam.full_projection().mul(&pose.view()));
        // Half the horizontal field of view (the frame is 4:3).
        let half = ((0.5 * cam.fov_y_deg.to_radians()).tan() * f64::from(cam.width)
            / f64::from(cam.height))
        .atan();
        // A point at eye height 100 m out, 10 m beyond the left edge of the view.
        let (x, y) = (pose.eye[0] + 100.0 * half.cos(), 100.0 * half.sin());
        let (nx, ny) = (-half.sin(), half.cos());
        let c = [x + 10.0 * nx, y + 10.0 * ny, pose.eye[2]];
        assert!(f.excludes(c, 5.0));
        assert!(!f.excludes(c, 9.5), "reaches within the margin");
        assert!(!f.excludes(c, 12.0), "reaches inside");
    }

    #[test]
    fn the_distance_is_in_metres_whatever_the_projection() {
        let (cam, _) = looking_east();
        let pose = CameraPose::on_car(&cam, 0.0, 0.0, 0.0);
        let f = Frustum::of(&cam.input_projection().mul(&pose.view()));
        // The near plane sits `near_m` ahead of the eye: a ball behind the eye whose
        // radius just reaches past the margin is kept, a smaller one is not.
        let behind = [pose.eye[0] - 20.0, pose.eye[1], pose.eye[2]];
        let gap = 20.0 * pose.forward[0].abs() + cam.near_m;
        assert!(f.excludes(behind, gap - MARGIN_M - 0.1));
        assert!(!f.excludes(behind, gap - MARGIN_M + 0.1));
    }
}
