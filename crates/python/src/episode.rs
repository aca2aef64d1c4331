//! One environment's episode: the simulator, the expert beside it and the camera, stepped
//! one decision at a time. Shared by the single and the vector environment, so that the
//! two cannot drift apart.

use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};

use lanekeep_imitation::{
    camera_pose,
    renderers::{Sight, with_renderer},
};
use lanekeep_render::{Backend, CameraConfig, Image, SceneConfig};
use lanekeep_sim::{Driver, EndReason, Expert, ExpertConfig, SimConfig, Simulation};
use lanekeep_track::Track;

use crate::error::{BindingError, Result};

/// The graphics backend this process renders with: Mesa's software Vulkan and GL drivers
/// corrupted the heap when both were open in one process (see `lanekeep_render::Backend`),
/// so the first environment's choice holds for the life of the interpreter.
static BACKEND: OnceLock<Backend> = OnceLock::new();

fn claim_backend(asked: Backend) -> Result<Backend> {
    let held = *BACKEND.get_or_init(|| asked);
    if held != asked {
        return Err(BindingError::Input(format!(
            "backend {asked:?}: this process already renders with {held:?}, and the two are \
             never opened together (Mesa's software drivers corrupt the heap); use one \
             backend per process"
        )));
    }
    Ok(held)
}

/// What an environment is made of: the track, the simulator and camera settings and the
/// backend, loaded and checked once.
#[derive(Debug, Clone)]
pub struct Setup {
    /// The route.
    pub track: Arc<Track>,
    /// Simulator settings (rates, speed, vehicle, noise).
    pub sim: SimConfig,
    /// Camera settings (the 66x200 model input and the 800x600 frame).
    pub camera: CameraConfig,
    /// Graphics backend.
    pub backend: Backend,
    /// The world the camera sees (the varied one, as in the experiments).
    pub world: SceneConfig,
    /// The expert of `info["expert_action"]`: `lanekeep drive`'s default, the human-like
    /// joystick driver with a 6 m look-ahead (each episode's built from its seed).
    pub expert: ExpertConfig,
}

impl Setup {
    /// Loads the track and the optional config files; `backend` is `auto`, `vulkan` or `gl`.
    pub fn load(
        track: &Path,
        camera: Option<&Path>,
        sim: Option<&Path>,
        backend: &str,
    ) -> Result<Self> {
        let backend = Backend::parse(backend).ok_or_else(|| {
            BindingError::Input(format!(
                "backend {backend:?}: expected \"auto\", \"vulkan\" or \"gl\""
            ))
        })?;
        let track = Arc::new(Track::load(track)?);
        let sim = match sim {
            None => SimConfig::default(),
            Some(p) => SimConfig::load(p)?,
        };
        let camera = match camera {
            None => CameraConfig::default(),
            Some(p) => CameraConfig::load(p)?,
        };
        camera.validate()?;
        check_observation_size(&camera)?;
        let backend = claim_backend(backend)?;
        Ok(Self {
            track,
            sim,
            camera,
            backend,
            world: SceneConfig::default(),
            expert: ExpertConfig::default(),
        })
    }

    /// What the environment's camera sees, and how.
    pub fn sight(&self) -> Sight<'_> {
        Sight {
            camera: &self.camera,
            world: &self.world,
            backend: self.backend,
        }
    }

    /// The track file.
    pub fn source(&self) -> PathBuf {
        self.track.source().to_path_buf()
    }
}

/// The observation is the policy's input: refuse a camera whose input is another size,
/// since the observation space promises 66x200x3.
fn check_observation_size(camera: &CameraConfig) -> Result<()> {
    if (camera.input_width, camera.input_height) != (200, 66) {
        return Err(BindingError::Input(format!(
            "camera.input_width, input_height: the environment's observation is the \
             policy's 200x66 input, got {}x{}",
            camera.input_width, camera.input_height
        )));
    }
    Ok(())
}

/// What `info` holds after a reset or a step.
#[derive(Debug, Clone, PartialEq)]
pub struct Info {
    /// The episode's seed (all its random streams derive from it).
    pub seed: u64,
    /// Decisions taken so far.
    pub decision: u64,
    /// Simulated time, seconds.
    pub time_s: f64,
    /// Route progress: arc length of the car's centre, clamped to the route, metres.
    pub progress_m: f64,
    /// Odometer: distance driven, metres (the thesis's "distance driven").
    pub distance_m: f64,
    /// Offset from the right-lane centre, metres (positive = left).
    pub lateral_m: f64,
    /// Heading error against the route, radians.
    pub heading_error_rad: f64,
    /// Why the episode ended, once it has.
    pub end: Option<EndReason>,
    /// The expert's command for this state, [-1, 1].
    pub expert_action: f64,
    /// Length of the route, metres.
    pub track_length_m: f64,
}

/// The result of one step.
#[derive(Debug, Clone)]
pub struct Step {
    /// The model input after the step, 66x200 RGB rows.
    pub frame: Image,
    /// Metres of route progress during the step.
    pub reward: f64,
    /// Ended by reaching the target, leaving the road or entering the opposite lane.
    pub terminated: bool,
    /// Ended by the time limit.
    pub truncated: bool,
    /// The state after the step.
    pub info: Info,
}

/// One episode in progress.
pub struct Episode {
    setup: Setup,
    sim: Simulation<'static>,
    expert: Expert,
    seed: u64,
    expert_action: f64,
}

impl Episode {
    /// Starts an episode with `seed`: the same start, noise and expert as `lanekeep drive`
    /// gives the run whose seed (in its `runs.json`) is `seed`.
    pub fn start(setup: &Setup, seed: u64) -> Result<(Self, Image, Info)> {
        let sim = Simulation::new_shared(Arc::clone(&setup.track), &setup.sim, seed)?;
        let expert = setup.expert.build(&setup.sim, seed);
        let mut ep = Self {
            setup: setup.clone(),
            sim,
            expert,
            seed,
            expert_action: 0.0,
        };
        ep.expert_action = ep.expert.steer(&ep.sim.observe(None));
        let frame = ep.render_input()?;
        let info = ep.info();
        Ok((ep, frame, info))
    }

    /// Applies `steer` for one decision (clamped to [-1, 1] by the car, plus actuator
    /// noise), then renders the new input and asks the expert about the new state.
    pub fn step(&mut self, steer: f64) -> Result<Step> {
        if let Some(end) = self.sim.end() {
            return Err(BindingError::Runtime(format!(
                "{}: the episode ended ({}); call reset() before stepping again",
                self.setup.track.source().display(),
                end.as_str()
            )));
        }
        if !steer.is_finite() {
            return Err(BindingError::Input(format!(
                "{}: decision {}: the action is {steer}, not a steering command in [-1, 1]",
                self.setup.track.source().display(),
                self.sim.observe(None).decision
            )));
        }
        let before = self.progress();
        let end = self.sim.step_decision(steer);
        // The expert is asked once per state, in order, as when it drives itself: its
        // projector keeps a hint between calls.
        self.expert_action = self.expert.steer(&self.sim.observe(None));
        let frame = self.render_input()?;
        Ok(Step {
            frame,
            reward: self.progress() - before,
            terminated: matches!(
                end,
                Some(EndReason::Finished | EndReason::OffRoad | EndReason::OppositeLane)
            ),
            truncated: end == Some(EndReason::Timeout),
            info: self.info(),
        })
    }

    fn progress(&self) -> f64 {
        self.sim.frenet().s.clamp(0.0, self.setup.track.length())
    }

    /// The state now.
    pub fn info(&self) -> Info {
        let f = self.sim.frenet();
        let obs = self.sim.observe(None);
        Info {
            seed: self.seed,
            decision: obs.decision,
            time_s: obs.time_s,
            progress_m: self.progress(),
            distance_m: self.sim.odometer(),
            lateral_m: f.lateral_offset,
            heading_error_rad: f.heading_error,
            end: self.sim.end(),
            expert_action: self.expert_action,
            track_length_m: self.setup.track.length(),
        }
    }

    /// The model input from the car's camera now.
    pub fn render_input(&self) -> Result<Image> {
        let pose = camera_pose(&self.setup.camera, &self.sim.observe(None).body);
        Ok(with_renderer(&self.setup.track, self.setup.sight(), |r| {
            Ok(r.render_input(&pose)?)
        })?)
    }

    /// The full camera frame now (800x600 by default).
    pub fn render_frame(&self) -> Result<Image> {
        let pose = camera_pose(&self.setup.camera, &self.sim.observe(None).body);
        Ok(with_renderer(&self.setup.track, self.setup.sight(), |r| {
            Ok(r.render_frame(&pose)?)
        })?)
    }
}
