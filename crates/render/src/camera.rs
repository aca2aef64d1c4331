//! The car-mounted camera: where it sits, where it looks, and its projection.
//!
//! Track coordinates throughout: x east, y north, z up, metres. The camera looks along
//! its forward vector, pitched down by `pitch_deg`; the horizon (the vanishing line of the
//! flat ground) is therefore `tan(pitch) / tan(fov_y / 2)` of the half-height above the
//! image centre. The thesis's preprocessing crops everything above it and resizes the rest
//! to the model's 66x200.

use serde::{Deserialize, Serialize};

/// Camera intrinsics and mounting (defaults: a windscreen camera on a saloon).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraConfig {
    /// Height above the ground, metres.
    pub height_m: f64,
    /// Distance ahead of the car's centre, metres.
    pub forward_m: f64,
    /// Downward pitch, degrees.
    pub pitch_deg: f64,
    /// Vertical field of view of the full frame, degrees.
    pub fov_y_deg: f64,
    /// Full frame width, pixels (the thesis's 800).
    pub width: u32,
    /// Full frame height, pixels (the thesis's 600).
    pub height: u32,
    /// Model input width, pixels (PilotNet's 200).
    pub input_width: u32,
    /// Model input height, pixels (PilotNet's 66).
    pub input_height: u32,
    /// The direct model-input path renders at this multiple of the input size and
    /// box-filters down (anti-aliasing thin lane markings like the resize does).
    pub supersample: u32,
    /// Near clip plane, metres.
    pub near_m: f64,
    /// Far clip plane, metres.
    pub far_m: f64,
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            height_m: 1.4,
            forward_m: 0.8,
            pitch_deg: 8.0,
            fov_y_deg: 45.0,
            width: 800,
            height: 600,
            input_width: 200,
            input_height: 66,
            supersample: 1,
            near_m: 0.3,
            far_m: 300.0,
        }
    }
}

/// Largest camera config file read, bytes.
pub const MAX_CONFIG_BYTES: u64 = 1 << 20;

impl CameraConfig {
    /// Reads a TOML file of these fields (absent keys take their defaults) and validates
    /// it; every error names the file.
    pub fn load(path: &std::path::Path) -> crate::error::Result<Self> {
        let file = |reason: String| crate::error::RenderError::File {
            path: path.to_path_buf(),
            reason,
        };
        let cam: CameraConfig =
            lanekeep_track::read_toml(path, MAX_CONFIG_BYTES, "camera config").map_err(file)?;
        cam.validate().map_err(|e| file(e.to_string()))?;
        Ok(cam)
    }

    /// Checks ranges; errors name the field.
    pub fn validate(&self) -> crate::error::Result<()> {
        let bad = |field: &str, reason: String| crate::error::RenderError::Invalid {
            field: format!("camera.{field}"),
            reason,
        };
        let fin = |name: &str, v: f64, lo: f64, hi: f64| {
            if v.is_finite() && v >= lo && v <= hi {
                Ok(())
            } else {
                Err(bad(name, format!("{v} is outside {lo}..={hi}")))
            }
        };
        fin("height_m", self.height_m, 0.2, 10.0)?;
        fin("forward_m", self.forward_m, -5.0, 5.0)?;
        fin("pitch_deg", self.pitch_deg, 0.5, 45.0)?;
        fin("fov_y_deg", self.fov_y_deg, 10.0, 120.0)?;
        fin("near_m", self.near_m, 0.01, 10.0)?;
        fin("far_m", self.far_m, self.near_m + 1.0, 10_000.0)?;
        if self.pitch_deg >= 0.5 * self.fov_y_deg {
            return Err(bad(
                "pitch_deg",
                "the horizon must stay in view (pitch below half the field of view)".into(),
            ));
        }
        for (name, v) in [
            ("width", self.width),
            ("height", self.height),
            ("input_width", self.input_width),
            ("input_height", self.input_height),
        ] {
            if !(8..=4096).contains(&v) {
                return Err(bad(name, format!("{v} is outside 8..=4096")));
            }
        }
        if !(1..=4).contains(&self.supersample) {
            return Err(bad(
                "supersample",
                format!("{} is outside 1..=4", self.supersample),
            ));
        }
        for (name, v) in [
            ("input_width", self.input_width),
            ("input_height", self.input_height),
        ] {
            if v * self.supersample > 4096 {
                return Err(bad(
                    name,
                    format!(
                        "{v} x supersample {} = {} pixels is above the limit of 4096",
                        self.supersample,
                        v * self.supersample
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Vertical position of the horizon in normalised device coordinates (-1 bottom,
    /// +1 top).
    pub fn horizon_ndc(&self) -> f64 {
        self.pitch_deg.to_radians().tan() / (0.5 * self.fov_y_deg.to_radians()).tan()
    }

    /// First row of the full frame at or below the horizon (the crop's top row).
    pub fn horizon_row(&self) -> u32 {
        let h = f64::from(self.height);
        ((1.0 - self.horizon_ndc()) * 0.5 * h).ceil() as u32
    }

    /// The projection of the full frame.
    pub fn full_projection(&self) -> Mat4 {
        let t = self.near_m * (0.5 * self.fov_y_deg.to_radians()).tan();
        let r = t * f64::from(self.width) / f64::from(self.height);
        frustum(-r, r, -t, t, self.near_m, self.far_m)
    }

    /// The projection of the crop below the horizon row, exactly the sub-window of the
    /// full frame that [`crate::crop_below_horizon`] keeps.
    pub fn input_projection(&self) -> Mat4 {
        let t = self.near_m * (0.5 * self.fov_y_deg.to_radians()).tan();
        let r = t * f64::from(self.width) / f64::from(self.height);
        // Row y (0 at top) spans NDC 1 - 2y/H; the crop's top edge is the horizon row.
        let top_ndc = 1.0 - 2.0 * f64::from(self.horizon_row()) / f64::from(self.height);
        frustum(-r, r, -t, t * top_ndc, self.near_m, self.far_m)
    }
}

/// Where the camera is and where it looks, in track coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraPose {
    /// Eye position (x, y, z up).
    pub eye: [f64; 3],
    /// Unit viewing direction.
    pub forward: [f64; 3],
    /// Unit up direction (perpendicular to `forward`).
    pub up: [f64; 3],
}

impl CameraPose {
    /// The camera of `cfg` on a car whose centre is at ground point (x, y) with heading
    /// `yaw`, level (no roll or pitch of the body).
    pub fn on_car(cfg: &CameraConfig, x: f64, y: f64, yaw: f64) -> Self {
        Self::on_body(
            cfg,
            [x, y, 0.0],
            [yaw.cos(), yaw.sin(), 0.0],
            [0.0, 0.0, 1.0],
        )
    }

    /// The camera of `cfg` on a body at ground point `base` with unit `forward` and `up`
    /// vectors (body roll and pitch tilt the camera with it).
    pub fn on_body(cfg: &CameraConfig, base: [f64; 3], forward: [f64; 3], up: [f64; 3]) -> Self {
        let eye = [
            base[0] + cfg.forward_m * forward[0] + cfg.height_m * up[0],
            base[1] + cfg.forward_m * forward[1] + cfg.height_m * up[1],
            base[2] + cfg.forward_m * forward[2] + cfg.height_m * up[2],
        ];
        let p = cfg.pitch_deg.to_radians();
        let (c, s) = (p.cos(), p.sin());
        let f = [
            c * forward[0] - s * up[0],
            c * forward[1] - s * up[1],
            c * forward[2] - s * up[2],
        ];
        let u = [
            s * forward[0] + c * up[0],
            s * forward[1] + c * up[1],
            s * forward[2] + c * up[2],
        ];
        Self {
            eye,
            forward: f,
            up: u,
        }
    }

    /// The view matrix (right-handed, camera looking down its -z).
    pub fn view(&self) -> Mat4 {
        let f = normalize(self.forward);
        let r = normalize(cross(f, self.up));
        let u = cross(r, f);
        let e = self.eye;
        Mat4([
            [r[0], r[1], r[2], -dot(r, e)],
            [u[0], u[1], u[2], -dot(u, e)],
            [-f[0], -f[1], -f[2], dot(f, e)],
            [0.0, 0.0, 0.0, 1.0],
        ])
    }
}

/// A row-major 4x4 matrix in f64 (converted to f32 column-major for the GPU).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mat4(pub [[f64; 4]; 4]);

impl Mat4 {
    /// Matrix product `self * o`.
    pub fn mul(&self, o: &Mat4) -> Mat4 {
        let mut m = [[0.0; 4]; 4];
        for (i, row) in m.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = (0..4).map(|k| self.0[i][k] * o.0[k][j]).sum();
            }
        }
        Mat4(m)
    }

    /// Applies the matrix to a point, returning clip coordinates.
    pub fn transform(&self, p: [f64; 3]) -> [f64; 4] {
        let v = [p[0], p[1], p[2], 1.0];
        let mut out = [0.0; 4];
        for (i, o) in out.iter_mut().enumerate() {
            *o = (0..4).map(|k| self.0[i][k] * v[k]).sum();
        }
        out
    }

    /// Column-major f32, as WGSL's `mat4x4<f32>` expects.
    pub fn to_gpu(&self) -> [[f32; 4]; 4] {
        let mut c = [[0.0f32; 4]; 4];
        for (j, col) in c.iter_mut().enumerate() {
            for (i, v) in col.iter_mut().enumerate() {
                *v = self.0[i][j] as f32;
            }
        }
        c
    }
}

/// Off-centre perspective frustum for a right-handed view, depth mapped to 0..1.
pub fn frustum(l: f64, r: f64, b: f64, t: f64, n: f64, f: f64) -> Mat4 {
    Mat4([
        [2.0 * n / (r - l), 0.0, (r + l) / (r - l), 0.0],
        [0.0, 2.0 * n / (t - b), (t + b) / (t - b), 0.0],
        [0.0, 0.0, f / (n - f), n * f / (n - f)],
        [0.0, 0.0, -1.0, 0.0],
    ])
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn normalize(a: [f64; 3]) -> [f64; 3] {
    let n = dot(a, a).sqrt().max(1e-12);
    [a[0] / n, a[1] / n, a[2] / n]
}

/// Where a ground point lands in the full frame: pixel (column, row) with (0, 0) the
/// top-left corner, or `None` behind the camera. The geometric tests use this to check
/// the renderer against the camera model.
pub fn project_to_pixel(cfg: &CameraConfig, pose: &CameraPose, p: [f64; 3]) -> Option<(f64, f64)> {
    let c = cfg.full_projection().mul(&pose.view()).transform(p);
    if c[3] <= 1e-9 {
        return None;
    }
    let (x, y) = (c[0] / c[3], c[1] / c[3]);
    Some((
        (x + 1.0) * 0.5 * f64::from(cfg.width),
        (1.0 - y) * 0.5 * f64::from(cfg.height),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_far_ground_point_straight_ahead_sits_on_the_horizon() {
        let cfg = CameraConfig::default();
        let pose = CameraPose::on_car(&cfg, 0.0, 0.0, 0.3);
        let (px, py) =
            project_to_pixel(&cfg, &pose, [1e5 * 0.3f64.cos(), 1e5 * 0.3f64.sin(), 0.0]).unwrap();
        assert!((px - 400.0).abs() < 0.01, "{px}");
        let horizon_y = (1.0 - cfg.horizon_ndc()) * 300.0;
        assert!((py - horizon_y).abs() < 0.05, "{py} vs {horizon_y}");
        assert!(cfg.horizon_row() < 300 && cfg.horizon_row() > 150);
        // A point on the left of the road lands left of centre.
        let (lx, _) = project_to_pixel(
            &cfg,
            &pose,
            [
                20.0 * 0.3f64.cos() - 3.0 * 0.3f64.sin(),
                20.0 * 0.3f64.sin() + 3.0 * 0.3f64.cos(),
                0.0,
            ],
        )
        .unwrap();
        assert!(lx < 400.0);
    }

    #[test]
    fn input_projection_is_the_crop_window_of_the_full_one() {
        let cfg = CameraConfig::default();
        let pose = CameraPose::on_car(&cfg, 5.0, 2.0, 1.0);
        let p = [5.0 + 12.0 * 1f64.cos(), 2.0 + 12.0 * 1f64.sin(), 0.0];
        let full = cfg.full_projection().mul(&pose.view()).transform(p);
        let crop = cfg.input_projection().mul(&pose.view()).transform(p);
        let (fy, cy) = (full[1] / full[3], crop[1] / crop[3]);
        // Full-frame row -> crop row.
        let row_full = (1.0 - fy) * 0.5 * 600.0;
        let rows = 600.0 - f64::from(cfg.horizon_row());
        let row_crop = (1.0 - cy) * 0.5 * rows + f64::from(cfg.horizon_row());
        assert!(
            (row_full - row_crop).abs() < 1e-6,
            "{row_full} vs {row_crop}"
        );
        assert!((full[0] / full[3] - crop[0] / crop[3]).abs() < 1e-12);
    }

    #[test]
    fn bad_camera_values_name_the_field() {
        let c = CameraConfig {
            pitch_deg: 30.0,
            ..CameraConfig::default()
        };
        assert!(c.validate().unwrap_err().to_string().contains("pitch_deg"));
        let c = CameraConfig {
            width: 0,
            ..CameraConfig::default()
        };
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("camera.width")
        );
        CameraConfig::default().validate().unwrap();
    }
}
