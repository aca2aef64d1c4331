//! What a scene is built as: which world, its dressing and light, and their checks.

use serde::{Deserialize, Serialize};

/// The world's kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum World {
    /// The world as lanekeep drew it first (one asphalt, one grass, flat).
    Clean,
    /// VBS3-like country within the thesis's conditions (see the module's documentation).
    #[default]
    Varied,
}

impl World {
    /// Parses `clean` or `varied`.
    pub fn parse(s: &str) -> Option<Self> {
        match s.to_ascii_lowercase().as_str() {
            "clean" => Some(Self::Clean),
            "varied" => Some(Self::Varied),
            _ => None,
        }
    }
}

/// The varied world's relief amplitude by default, metres.
pub const DEFAULT_RELIEF_M: f64 = 0.0;
/// The largest relief amplitude accepted, metres.
pub const MAX_RELIEF_M: f64 = 10.0;
/// The relief's shortest wavelength by default, metres.
pub const DEFAULT_RELIEF_WAVELENGTH_M: f64 = 190.0;

/// Scene dressing and light (defaults: the thesis's sunny, unobstructed view, in the
/// varied world).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SceneConfig {
    /// Which world: `varied` (VBS3-like country) or `clean` (one asphalt, one grass, flat).
    pub kind: World,
    /// Seed of the roadside objects' placement.
    pub seed: u64,
    /// Average spacing of roadside trees along each side, metres (0: none).
    pub tree_spacing_m: f64,
    /// Spacing of white delineator posts along each side, metres (0: none).
    pub post_spacing_m: f64,
    /// Sun elevation above the horizon, degrees.
    pub sun_elevation_deg: f64,
    /// Sun azimuth, degrees counter-clockwise from east.
    pub sun_azimuth_deg: f64,
    /// Distance at which haze hides about 63 % of a colour, metres.
    pub haze_m: f64,
    /// Amplitude of the varied world's relief, metres (0: flat ground under the road; see
    /// the varied world's documentation). The clean world is flat whatever this says.
    pub relief_m: f64,
    /// Length of the relief's shortest wave, metres (the others are 1.42 and 2 times as
    /// long): shorter waves dip and crest more often, and more steeply for one amplitude.
    pub relief_wavelength_m: f64,
}

impl Default for SceneConfig {
    fn default() -> Self {
        Self {
            kind: World::Varied,
            seed: 7,
            tree_spacing_m: 35.0,
            post_spacing_m: 50.0,
            sun_elevation_deg: 55.0,
            sun_azimuth_deg: 200.0,
            haze_m: 900.0,
            relief_m: DEFAULT_RELIEF_M,
            relief_wavelength_m: DEFAULT_RELIEF_WAVELENGTH_M,
        }
    }
}

impl SceneConfig {
    /// Checks ranges; the error names the field (`world.haze_m`). Renderers are built
    /// from a checked config only: a spacing near zero would place objects by the million.
    pub fn validate(&self) -> crate::error::Result<()> {
        let bad = |field: &str, reason: String| crate::error::RenderError::Invalid {
            field: format!("world.{field}"),
            reason,
        };
        let spacing = |name: &str, v: f64, lo: f64| {
            if v.is_finite() && (v == 0.0 || (lo..=10_000.0).contains(&v)) {
                Ok(())
            } else {
                Err(bad(
                    name,
                    format!("{v} must be 0 (none) or within {lo}..=10000"),
                ))
            }
        };
        spacing("tree_spacing_m", self.tree_spacing_m, 2.0)?;
        spacing("post_spacing_m", self.post_spacing_m, 1.0)?;
        let within = |name: &str, v: f64, lo: f64, hi: f64| {
            if v.is_finite() && (lo..=hi).contains(&v) {
                Ok(())
            } else {
                Err(bad(name, format!("{v} is outside {lo}..={hi}")))
            }
        };
        within("sun_elevation_deg", self.sun_elevation_deg, 5.0, 90.0)?;
        within("sun_azimuth_deg", self.sun_azimuth_deg, -360.0, 360.0)?;
        within("haze_m", self.haze_m, 10.0, 1.0e6)?;
        within("relief_m", self.relief_m, 0.0, MAX_RELIEF_M)?;
        within(
            "relief_wavelength_m",
            self.relief_wavelength_m,
            40.0,
            5000.0,
        )?;
        Ok(())
    }

    /// The clean world with the default dressing and light: the scene as lanekeep drew
    /// it before the varied world, pixel for pixel.
    pub fn clean() -> Self {
        Self {
            kind: World::Clean,
            relief_m: 0.0,
            ..Self::default()
        }
    }
}

/// Unit vector towards the sun.
pub fn sun_direction(cfg: &SceneConfig) -> [f32; 3] {
    let (el, az) = (
        cfg.sun_elevation_deg.to_radians(),
        cfg.sun_azimuth_deg.to_radians(),
    );
    [
        (el.cos() * az.cos()) as f32,
        (el.cos() * az.sin()) as f32,
        el.sin() as f32,
    ]
}
