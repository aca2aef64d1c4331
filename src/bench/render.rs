//! `lanekeep bench render`: the camera's frames per second, one world or two side by side.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;
use clap::Args;
use serde::Serialize;

use super::median;

/// Arguments of `lanekeep bench render`.
#[derive(Debug, Args)]
pub struct RenderBenchArgs {
    /// Track whose scene is rendered.
    #[arg(long, default_value = "tracks/test.toml")]
    pub track: PathBuf,
    /// Graphics backend.
    #[arg(long, value_enum, default_value_t = crate::render_cmd::BackendArg::Auto)]
    pub backend: crate::render_cmd::BackendArg,
    /// Frames per repeat.
    #[arg(long, default_value_t = 200)]
    pub frames: usize,
    /// Repeats (the median is reported).
    #[arg(long, default_value_t = 5)]
    pub repeat: usize,
    /// Cameras per submission in the batched measurement.
    #[arg(long, default_value_t = 8)]
    pub batch: usize,
    /// Supersampling factor of the direct model-input path.
    #[arg(long, default_value_t = CameraConfigDefaults::SUPERSAMPLE)]
    pub supersample: u32,
    /// Far clip distance, metres (geometry beyond it is not drawn).
    #[arg(long, default_value_t = CameraConfigDefaults::FAR_M)]
    pub far: f64,
    /// Fragment shader: the default, or the reference it is tested against (the same
    /// pixels), to measure one against the other.
    #[arg(long, value_enum, default_value_t = ShadingArg::Uniform)]
    pub shading: ShadingArg,
    /// The world rendered: the varied one (the default of every experiment) or the clean
    /// one, to measure one against the other.
    #[arg(long, value_enum, default_value_t = crate::render_cmd::WorldArg::Varied)]
    pub world: crate::render_cmd::WorldArg,
    /// Also measure this world, alternately with `--world` repeat by repeat in the same
    /// process, and report the paired ratios (the side-by-side comparison of two worlds).
    #[arg(long, value_enum)]
    pub against: Option<crate::render_cmd::WorldArg>,
    /// Amplitude of the varied world's relief, metres, in both worlds measured (the clean
    /// one is always flat); the varied world's default otherwise.
    #[arg(long)]
    pub relief: Option<f64>,
    /// Length of the relief's shortest wave, metres; the varied world's default otherwise.
    #[arg(long)]
    pub relief_wavelength: Option<f64>,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

/// `lanekeep bench render --shading`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ShadingArg {
    /// Two noise lookups a pixel, weighted by its material (what every command draws).
    Uniform,
    /// A branch per material, as the shader was.
    Reference,
}

impl From<ShadingArg> for lanekeep_render::Shading {
    fn from(s: ShadingArg) -> Self {
        match s {
            ShadingArg::Uniform => Self::Uniform,
            ShadingArg::Reference => Self::Reference,
        }
    }
}

/// Defaults shown in `--help`, taken from the camera's own defaults.
struct CameraConfigDefaults;
impl CameraConfigDefaults {
    const SUPERSAMPLE: u32 = 1;
    const FAR_M: f64 = 300.0;
}

/// One world's figures in `bench render`.
#[derive(Serialize)]
struct WorldBench {
    world: crate::render_cmd::WorldArg,
    triangles: usize,
    input_single_fps: f64,
    input_batched_fps: f64,
    full_frame_fps: f64,
}

#[derive(Serialize)]
struct RenderBench {
    adapter: String,
    shading: ShadingArg,
    /// The fragment entry point the renderer ran (`fs_main` or `fs_reference`), so the
    /// report shows what was drawn, not only what was asked for.
    fragment_entry_point: &'static str,
    repeats: usize,
    batch: usize,
    #[serde(flatten)]
    measured: WorldBench,
    /// With `--against`: the other world, measured repeat by repeat alternately with the
    /// first in the same process, and the medians of the paired ratios (first / other).
    #[serde(skip_serializing_if = "Option::is_none")]
    against: Option<WorldBench>,
    #[serde(skip_serializing_if = "Option::is_none")]
    paired_ratio: Option<[f64; 3]>,
}

/// `lanekeep bench render`.
pub fn render(args: &RenderBenchArgs) -> Result<()> {
    use lanekeep_render::{CameraConfig, CameraPose, Renderer};
    let track = lanekeep_track::Track::load(&args.track)?;
    let cam = CameraConfig {
        supersample: args.supersample,
        far_m: args.far,
        ..CameraConfig::default()
    };
    let make = |world: crate::render_cmd::WorldArg| -> Result<Renderer> {
        let scene = crate::render_cmd::WorldArgs {
            world,
            relief: args.relief,
            relief_wavelength: args.relief_wavelength,
        }
        .scene();
        let mut r = Renderer::new(&track, &cam, &scene, args.backend.into())?;
        r.set_shading(args.shading.into());
        Ok(r)
    };
    let mut renderers = vec![(args.world, make(args.world)?)];
    if let Some(other) = args.against {
        renderers.push((other, make(other)?));
    }
    let n = args.frames.max(args.batch.max(1));
    // Poses spread along the route, as a drive would visit them.
    let poses: Vec<CameraPose> = (0..n)
        .map(|i| {
            let s = track.length() * (i as f64 + 0.5) / n as f64;
            let (x, y) = track.offset_point(s, track.right_lane_offset());
            CameraPose::on_car(&cam, x, y, track.point_at(s).heading)
        })
        .collect();
    let batch = args.batch.max(1);
    for (_, r) in &mut renderers {
        // Warm-up: pipeline and target creation.
        r.render_input(&poses[0])?;
        r.render_inputs(&poses[..batch])?;
        r.render_frame(&poses[0])?;
    }
    // Frames a second of each measurement, per renderer and repeat; the renderers take
    // turns within every repeat, so that both see the same machine, first one then the
    // other leading (the one measured first came out about 6 % faster, same world or not).
    let mut fps = vec![[Vec::new(), Vec::new(), Vec::new()]; renderers.len()];
    for rep in 0..args.repeat.max(1) {
        let mut order: Vec<usize> = (0..renderers.len()).collect();
        if rep % 2 == 1 {
            order.reverse();
        }
        for k in order {
            let r = &mut renderers[k].1;
            let t0 = Instant::now();
            for p in &poses {
                r.render_input(p)?;
            }
            fps[k][0].push(n as f64 / t0.elapsed().as_secs_f64());
            let t0 = Instant::now();
            for chunk in poses.chunks(batch) {
                r.render_inputs(chunk)?;
            }
            fps[k][1].push(n as f64 / t0.elapsed().as_secs_f64());
            let t0 = Instant::now();
            for p in &poses {
                r.render_frame(p)?;
            }
            fps[k][2].push(n as f64 / t0.elapsed().as_secs_f64());
        }
    }
    let figures = |k: usize| {
        let (world, r) = &renderers[k];
        WorldBench {
            world: *world,
            triangles: r.triangles(),
            input_single_fps: median(fps[k][0].clone()),
            input_batched_fps: median(fps[k][1].clone()),
            full_frame_fps: median(fps[k][2].clone()),
        }
    };
    let paired = (renderers.len() > 1).then(|| {
        [0, 1, 2].map(|m| {
            median(
                fps[0][m]
                    .iter()
                    .zip(&fps[1][m])
                    .map(|(a, b)| a / b)
                    .collect(),
            )
        })
    });
    let report = RenderBench {
        adapter: renderers[0].1.adapter().to_string(),
        shading: args.shading,
        fragment_entry_point: renderers[0].1.fragment_entry_point().unwrap_or("none"),
        repeats: args.repeat.max(1),
        batch,
        measured: figures(0),
        against: (renderers.len() > 1).then(|| figures(1)),
        paired_ratio: paired,
    };
    if args.json {
        return crate::output::print_out(&format!("{}\n", serde_json::to_string_pretty(&report)?));
    }
    let mut text = format!(
        "adapter: {}\nshading: {:?} ({})\nmedians of {} repeats of {n} frames\n",
        report.adapter, report.shading, report.fragment_entry_point, report.repeats,
    );
    for w in std::iter::once(&report.measured).chain(report.against.as_ref()) {
        text.push_str(&format!(
            "world {:?}: {} triangles\n\
             \x20 model input {}x{} (direct, {}x supersampled), one per submission: {:>7.0} frames/s\n\
             \x20 model input, {batch} cameras per submission:                  {:>7.0} frames/s\n\
             \x20 full frame {}x{}:                                          {:>7.0} frames/s\n",
            w.world,
            w.triangles,
            cam.input_width,
            cam.input_height,
            cam.supersample,
            w.input_single_fps,
            w.input_batched_fps,
            cam.width,
            cam.height,
            w.full_frame_fps,
        ));
    }
    if let (Some(o), Some(p)) = (&report.against, report.paired_ratio) {
        text.push_str(&format!(
            "{:?} / {:?}, medians of the paired ratios: {:.3} one per submission, {:.3} batched, \
             {:.3} full frames\n",
            report.measured.world, o.world, p[0], p[1], p[2]
        ));
    }
    crate::output::print_out(&text)
}
