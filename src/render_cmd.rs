//! `lanekeep render`: camera frames at a chosen pose.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use lanekeep_render::{Backend, CameraPose, Renderer, SceneConfig, preprocess};
use lanekeep_report::write_atomic;
use lanekeep_track::Track;

use crate::output::print_out;

/// Which graphics API renders.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BackendArg {
    /// Vulkan if available (GPU or lavapipe), else GL (llvmpipe).
    Auto,
    /// Vulkan only.
    Vulkan,
    /// OpenGL through EGL only.
    Gl,
}

impl From<BackendArg> for Backend {
    fn from(b: BackendArg) -> Self {
        match b {
            BackendArg::Auto => Backend::Auto,
            BackendArg::Vulkan => Backend::Vulkan,
            BackendArg::Gl => Backend::Gl,
        }
    }
}

/// Which world the camera sees.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum WorldArg {
    /// VBS3-like country: varied asphalt, verges, terrain, vegetation, shadows, relief.
    Varied,
    /// The world as lanekeep drew it first: one asphalt, one grass, flat.
    Clean,
}

/// The world options of the commands that render (`render`, `drive`, `record`).
#[derive(Debug, Clone, Copy, Args)]
pub struct WorldArgs {
    /// Which world.
    #[arg(long, value_enum, default_value_t = WorldArg::Varied)]
    pub world: WorldArg,
    /// Amplitude of the varied world's relief, metres (0: flat ground under the road; the
    /// clean world is always flat); the varied world's default otherwise.
    #[arg(long)]
    pub relief: Option<f64>,
    /// Length of the relief's shortest wave, metres; the varied world's default otherwise.
    #[arg(long)]
    pub relief_wavelength: Option<f64>,
}

impl WorldArgs {
    /// The scene of this world with the default dressing and light.
    pub fn scene(self) -> SceneConfig {
        let d = SceneConfig::default();
        match self.world {
            WorldArg::Varied => SceneConfig {
                relief_m: self.relief.unwrap_or(d.relief_m),
                relief_wavelength_m: self.relief_wavelength.unwrap_or(d.relief_wavelength_m),
                ..d
            },
            WorldArg::Clean => SceneConfig::clean(),
        }
    }
}

/// Arguments of `lanekeep render`.
#[derive(Debug, Args)]
pub struct RenderArgs {
    /// Track file (TOML).
    #[arg(long)]
    pub track: PathBuf,
    /// Arc length along the route where the car's centre is, metres.
    #[arg(long)]
    pub at: f64,
    /// Lateral offset of the car's centre from the right-lane centre, metres (positive = left).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub offset: f64,
    /// Heading relative to the road, degrees (positive = pointing left).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub heading: f64,
    /// Graphics backend.
    #[arg(long, value_enum, default_value_t = BackendArg::Auto)]
    pub backend: BackendArg,
    #[command(flatten)]
    pub world: WorldArgs,
    /// Camera config (TOML: height_m, forward_m, pitch_deg, fov_y_deg, width, height,
    /// supersample, ...); the defaults otherwise.
    #[arg(long)]
    pub camera: Option<PathBuf>,
    /// Output folder: frame.png (800x600), input.png (200x66, direct), input-from-frame.png
    /// (200x66, cropped and resized from the frame).
    #[arg(long, short)]
    pub out: PathBuf,
}

/// `lanekeep render`.
pub fn run(args: &RenderArgs) -> Result<()> {
    let mut inputs = vec![args.track.as_path()];
    inputs.extend(args.camera.as_deref());
    lanekeep_imitation::check_apart(&args.out, &inputs, "output folder")?;
    let track = Track::load(&args.track)?;
    if !(args.at.is_finite() && (0.0..=track.length()).contains(&args.at)) {
        anyhow::bail!(
            "--at {} is outside the route (0 to {:.1} m)",
            args.at,
            track.length()
        );
    }
    if !args.offset.is_finite() || !args.heading.is_finite() {
        anyhow::bail!("--offset and --heading must be finite numbers");
    }
    let cam = crate::output::load_camera_config(args.camera.as_deref())?;
    let mut r = Renderer::new(&track, &cam, &args.world.scene(), args.backend.into())
        .context("cannot start the renderer")?;
    let (x, y) = track.offset_point(args.at, track.right_lane_offset() + args.offset);
    let yaw = track.point_at(args.at).heading + args.heading.to_radians();
    let pose = CameraPose::on_car(&cam, x, y, yaw);
    let frame = r.render_frame(&pose)?;
    let input = r.render_input(&pose)?;
    let from_frame = preprocess(&frame, &cam);
    let _lock = lanekeep_imitation::OutputLock::claim_folder(
        &args.out,
        "lanekeep render",
        "lanekeep render",
    )?;
    write_atomic(&args.out.join("frame.png"), &frame.to_png()?)?;
    write_atomic(&args.out.join("input.png"), &input.to_png()?)?;
    write_atomic(
        &args.out.join("input-from-frame.png"),
        &from_frame.to_png()?,
    )?;
    let mad = input.mean_abs_diff(&from_frame).unwrap_or(f64::NAN);
    print_out(&format!(
        "rendered on {}\nwrote {}/frame.png ({}x{}), input.png and input-from-frame.png ({}x{}); \
         direct vs crop+resize: mean abs difference {mad:.2} / 255\n",
        r.adapter(),
        args.out.display(),
        frame.width,
        frame.height,
        input.width,
        input.height
    ))
}
