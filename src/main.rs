//! `lanekeep`: the command-line front end of the lane-keeping simulator.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand, ValueEnum};

mod bench;
mod drive;
mod experiment_cmd;
mod output;
mod predict_cmd;
mod record_cmd;
mod render_cmd;
mod sweep_cmd;
mod track_cmd;
mod train_cmd;

/// mimalloc keeps freed memory for reuse instead of returning it to the system: training
/// allocates and frees large buffers every step, and glibc's allocator hands them back as
/// fresh pages to fault in. Side by side (`lanekeep bench policy`, 2 cores): training
/// 474-501 images/s with glibc against 512-535, the experiment's training call 440-450
/// against 503-513. Allocation never changes a result.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// Headless, deterministic lane-keeping simulator with an imitation-learning loop.
///
/// Tracks are TOML files of straights, arcs and clothoids (see tracks/ and docs/tracks.md);
/// the car is a rapier3d ray-cast vehicle held at 20 km/h; the expert, standing in for the
/// thesis's human driver, is a human-like joystick driver on a pure-pursuit controller with
/// privileged state.
#[derive(Debug, Parser)]
#[command(name = "lanekeep", version, about, long_about = None, propagate_version = true)]
struct Cli {
    /// Log level for diagnostics on stderr (error, warn, info, debug, trace); also RUST_LOG.
    #[arg(long, global = true, default_value = "warn")]
    log: String,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Inspect and draw track files.
    #[command(subcommand)]
    Track(TrackCommand),
    /// Run the thesis's experiment end to end (default: the quick preset into runs/).
    ///
    /// A base model from expert demonstrations, then for every algorithm (the thesis's
    /// naive, SafeDAGGER, EWC-SD and EWC-SD + rehearsal; DAgger and EWC-SD with online EWC
    /// on request) up to N iterations of collecting data with the supervisor stepping in,
    /// retraining, and the evaluation round (each track driven several times: distance,
    /// finished, takeovers).
    ///
    /// Everything lands in the output folder: config.toml (the resolved config),
    /// results.json, log.txt, the base model and each iteration's data, model and
    /// evaluation trajectories, and report/ (tables, figure 4.1, maps, summary.md). State is
    /// saved after every iteration: --resume DIR continues a killed run and ends exactly as
    /// an uninterrupted one would. Results do not depend on --jobs.
    Experiment(experiment_cmd::ExperimentArgs),
    /// Write an experiment's report (tables 4.1-4.6, figure 4.1, cost, maps, summary.md).
    ///
    /// Reads DIR/results.json (and DIR/config.toml and the evaluation trajectories for the
    /// maps) and writes DIR/report/. Works on a finished or a partial experiment: the
    /// iterations an algorithm did not run are N/A.
    Report(experiment_cmd::ReportArgs),
    /// Sweeps: an experiment over seeds and settings, run here or on a Slurm cluster, with
    /// statistics over seeds (intervals, the thesis's claims with verdicts, sensitivity).
    ///
    /// `plan` resolves a sweep file into a folder of ordinary experiment folders (one per
    /// variant and seed) and jobs (one per shared base model, one per cell and
    /// algorithm); `run` runs them here, `submit --slurm` as sbatch job arrays; `status`
    /// shows each job's state; `report` writes the statistics. A cell's results are the
    /// same bit for bit wherever and however its jobs ran.
    #[command(subcommand)]
    Sweep(sweep_cmd::SweepCommand),
    /// Drive tracks with a driver and report distance driven per run (the thesis's table).
    Drive(drive::DriveArgs),
    /// Render the car camera at a point of a track: the 800x600 frame and the 200x66 model input.
    Render(render_cmd::RenderArgs),
    /// Record expert demonstrations (camera frames, steering labels, provenance) into a dataset.
    Record(record_cmd::RecordArgs),
    /// Train the PilotNet policy on datasets (behaviour cloning) and save a checkpoint.
    Train(train_cmd::TrainArgs),
    /// A checkpoint's steering output for every frame of a dataset, as CSV (with the labels
    /// and provenance), for checking a network outside lanekeep.
    Predict(predict_cmd::PredictArgs),
    /// Inspect, verify and export datasets.
    #[command(subcommand)]
    Dataset(record_cmd::DatasetCommand),
    /// Measure speed: the simulator (sim), the camera (render) and the learner (policy).
    #[command(subcommand)]
    Bench(BenchCommand),
}

#[derive(Debug, Subcommand)]
enum TrackCommand {
    /// Validate track files and print length, tightest radius, elements and turning.
    Info {
        /// Track files (TOML).
        #[arg(required = true)]
        files: Vec<PathBuf>,
        /// Print JSON (an object per file; an array for several files).
        #[arg(long)]
        json: bool,
    },
    /// Draw a track's bird's-eye view to PNG or SVG.
    Map {
        /// Track file (TOML).
        file: PathBuf,
        /// Output image; the extension (.png or .svg) picks the format.
        #[arg(long, short)]
        out: PathBuf,
        /// Image width in pixels.
        #[arg(long, default_value_t = 1400)]
        width: u32,
    },
}

#[derive(Debug, Subcommand)]
enum BenchCommand {
    /// Physics steps per second for one car, and the real-time factor of one expert run
    /// over each track (no rendering). Reports medians over repeats.
    Sim(bench::SimBenchArgs),
    /// Camera frames per second (render + readback): 200x66 model inputs one at a time and
    /// batched per submission, and full 800x600 frames. Reports medians over repeats.
    Render(bench::RenderBenchArgs),
    /// Policy speed: training images/s at batch 50, inference latency at batch 1 and
    /// throughput at batch 16 (PilotNet on the CPU). Reports medians over repeats.
    Policy(bench::PolicyBenchArgs),
    /// The closed loop: real-time factor of one evaluation round (3 tracks x 3 runs, the
    /// camera rendering and the CNN inferring at every decision, runs in parallel), and
    /// a decision's time inside the network and outside it.
    Loop(bench::LoopBenchArgs),
}

/// Mesa's Vulkan device-select layer prints `XDG_RUNTIME_DIR is invalid` on headless
/// machines whenever adapters are enumerated; `NODEVICE_SELECT=1` turns the layer off
/// (wgpu still sees every adapter). A user's own setting wins.
#[expect(
    unsafe_code,
    reason = "set_var is unsafe since the 2024 edition; called before any thread exists"
)]
fn quiet_mesa_device_select() {
    if std::env::var_os("NODEVICE_SELECT").is_none() {
        // SAFETY: called first thing in `main`, before any other thread exists, so no
        // concurrent reader of the environment can observe the write.
        unsafe { std::env::set_var("NODEVICE_SELECT", "1") };
    }
}

/// Mesa's software rasterizers split every draw over their own threads (one per core).
/// Where runs already go in parallel, one per core, those threads only compete with them:
/// an evaluation round measured 158x real time with `LP_NUM_THREADS=0` (rasterize in the
/// calling thread) against 145x without (`lanekeep bench loop`). A user's setting wins.
#[expect(
    unsafe_code,
    reason = "set_var is unsafe since the 2024 edition; called before any thread exists"
)]
fn rasterize_in_the_calling_thread() {
    if std::env::var_os("LP_NUM_THREADS").is_none() {
        // SAFETY: called from `main` right after parsing the arguments, before any other
        // thread exists.
        unsafe { std::env::set_var("LP_NUM_THREADS", "0") };
    }
}

/// Which driver steers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum DriverKind {
    /// The pure-pursuit expert (privileged pose and lane centre line).
    Expert,
    /// A trained PilotNet (`--model`), steering from the camera alone.
    Policy,
}

fn main() -> ExitCode {
    quiet_mesa_device_select();
    let cli = Cli::parse();
    if matches!(
        cli.command,
        Command::Experiment(_)
            | Command::Drive(_)
            | Command::Bench(BenchCommand::Loop(_))
            | Command::Sweep(sweep_cmd::SweepCommand::Run(_) | sweep_cmd::SweepCommand::Job(_))
    ) {
        rasterize_in_the_calling_thread();
    }
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(&cli.log));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .init();
    let result = match cli.command {
        Command::Track(TrackCommand::Info { files, json }) => track_cmd::info(&files, json),
        Command::Track(TrackCommand::Map { file, out, width }) => {
            track_cmd::map(&file, &out, width)
        }
        Command::Drive(args) => drive::run(&args),
        Command::Experiment(args) => experiment_cmd::run(&args),
        Command::Report(args) => experiment_cmd::report(&args),
        Command::Sweep(cmd) => sweep_cmd::run(&cmd),
        Command::Bench(BenchCommand::Sim(args)) => bench::sim(&args),
        Command::Bench(BenchCommand::Render(args)) => bench::render(&args),
        Command::Bench(BenchCommand::Policy(args)) => bench::policy(&args),
        Command::Bench(BenchCommand::Loop(args)) => bench::closed_loop(&args),
        Command::Render(args) => render_cmd::run(&args),
        Command::Record(args) => record_cmd::record(&args),
        Command::Dataset(cmd) => record_cmd::dataset(&cmd),
        Command::Train(args) => train_cmd::run(&args),
        Command::Predict(args) => predict_cmd::run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            for cause in e.chain().skip(1) {
                eprintln!("  caused by: {cause}");
            }
            ExitCode::FAILURE
        }
    }
}
