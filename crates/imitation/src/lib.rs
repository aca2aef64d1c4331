//! The lanekeep imitation loop: the camera in the driving loop, datasets of frames with
//! steering labels and provenance, expert recording, the safety strategy, and the
//! experiment runner that compares the algorithms.
//!
//! - [`camera_loop`]: episodes where every decision renders the 66x200 model input from
//!   the car's pose and gives it to the driver.
//! - [`dataset`]: the documented on-disk dataset format (streamed appends, manifest with
//!   checksums, CSV labels) with a reader that refuses truncated or corrupt data.
//! - [`record`]: the expert's demonstrations (the thesis's initial 901 frames).
//! - [`safety`]: who drives: the rule by which the expert takes over from the policy and
//!   hands back (lane offset, heading error, SafeDAgger's disagreement for k frames).
//! - [`classifier`]: the original SafeDAgger's learned safety policy, an alternative to
//!   the rule's disagreement criterion.
//! - [`phase2`]: training-track stretches that resemble a test-track failure, and seeded
//!   steering perturbations that provoke the expert's interventions there.
//! - [`supervise`]: the policy at the wheel under that rule, with a camera, counting
//!   takeovers.
//! - [`buffered`], [`budget`] and [`turns`]: a collection's runs driven side by side on
//!   free threads, ahead of their turn, stopped once the runs before them fill the
//!   budget, and cut to the budget their turn leaves, so that the data is that of one run
//!   after the other.
//! - [`experiment`]: the whole study: base model, iterations of collection, training and
//!   evaluation per algorithm, resumable state and `results.json`.

pub mod budget;
pub mod buffered;
pub mod camera_loop;
pub mod classifier;
pub mod dataset;
pub mod error;
pub mod experiment;
pub mod fsutil;
pub mod lanes;
pub mod lock;
pub mod lockstep;
pub mod paths;
pub mod phase2;
pub mod record;
pub mod renderers;
pub mod round;
pub mod safety;
pub mod supervise;
pub mod turns;

pub use budget::Budget;
pub use buffered::BufferedRun;
pub use camera_loop::{
    camera_pose, continue_with_camera, drive_with_camera, drive_with_camera_from, replay,
};
pub use classifier::{SafetyClassifier, safety_targets, train_classifier};
pub use dataset::{Controller, Dataset, DatasetWriter, FrameShape, Manifest, SampleMeta};
pub use error::{ImitationError, Result};
pub use fsutil::{MAX_CONFIG_BYTES, MAX_STATE_BYTES, read_text};
pub use lock::{LOCK_FILE, OutputLock, Turn, is_held, wait_turn};
pub use paths::{check_apart, check_replaceable, is_empty_folder, resolve};
pub use phase2::{Perturbed, Stretch, curvature_near, similar_stretches};
pub use record::{RecordPlan, RecordSummary, record_expert};
pub use round::{RoundRun, run_round};
pub use safety::{
    Criterion, InControl, SafetyConfig, SafetyRule, Situation, Trigger, Verdict,
    time_to_line_crossing,
};
pub use supervise::{
    CollectPlan, FirstTakeover, PolicyDriver, Supervised, SupervisedRun, Watch, collect_supervised,
    drive_supervised, drive_supervised_from, drive_watched, resume_supervised,
};
