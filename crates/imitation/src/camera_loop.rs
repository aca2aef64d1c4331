//! Driving with the camera in the loop: every decision renders the model input from the
//! car's pose, attaches it to the observation, and asks the caller for the command.

use lanekeep_render::{CameraConfig, CameraPose, Image, Renderer};
use lanekeep_sim::{BodyPose, CameraFrame, Observation, RunRecord, SimConfig, Simulation};
use lanekeep_track::Track;

use crate::error::{ImitationError, Result};

/// The camera pose for a car body: mounted on the ground point below the chassis centre,
/// tilting with the body's roll and pitch.
pub fn camera_pose(cam: &CameraConfig, body: &BodyPose) -> CameraPose {
    let base = [body.position[0], body.position[1], 0.0];
    CameraPose::on_body(cam, base, body.forward, body.up)
}

/// Runs one episode on `track`, rendering the model input at every decision and calling
/// `decide(observation, input)` for the command to apply (before actuator noise).
/// `decide` returns `None` to stop the episode early (reported as a timeout); a
/// non-finite command is an error naming the track, the decision and the place.
pub fn drive_with_camera(
    track: &Track,
    cfg: &SimConfig,
    seed: u64,
    renderer: &mut Renderer,
    decide: impl FnMut(&Observation<'_>, &Image) -> Result<Option<f64>>,
) -> Result<RunRecord> {
    drive_with_camera_from(track, cfg, seed, 0.0, renderer, decide)
}

/// [`drive_with_camera`] starting at arc length `start_s` (phase-two collection starts
/// shortly before a chosen curve).
pub fn drive_with_camera_from(
    track: &Track,
    cfg: &SimConfig,
    seed: u64,
    start_s: f64,
    renderer: &mut Renderer,
    decide: impl FnMut(&Observation<'_>, &Image) -> Result<Option<f64>>,
) -> Result<RunRecord> {
    continue_with_camera(
        Simulation::new_at(track, cfg, seed, start_s)?,
        renderer,
        decide,
    )
}

/// [`drive_with_camera`] from the episode `sim` as it stands (a [`replay`]'s), the
/// record covering the whole episode.
pub fn continue_with_camera(
    mut sim: Simulation<'_>,
    renderer: &mut Renderer,
    mut decide: impl FnMut(&Observation<'_>, &Image) -> Result<Option<f64>>,
) -> Result<RunRecord> {
    let cam = *renderer.camera();
    loop {
        let pose = camera_pose(&cam, &sim.observe(None).body);
        let input = renderer.render_input(&pose)?;
        let obs = sim.observe(Some(CameraFrame {
            width: input.width,
            height: input.height,
            rgb: &input.rgb,
        }));
        match decide(&obs, &input)? {
            // A broken driver (a NaN model, a failed inference) fails the run: it is
            // never scored as one that steered straight.
            Some(steer) if !steer.is_finite() => {
                return Err(ImitationError::Failed {
                    what: format!(
                        "{} at decision {} (s = {:.1} m)",
                        obs.track.source().display(),
                        obs.decision,
                        obs.frenet.s
                    ),
                    reason: format!(
                        "the steering command is {steer}, not a number the car can take"
                    ),
                });
            }
            Some(steer) if sim.step_decision(steer).is_none() => {}
            _ => break,
        }
    }
    Ok(sim.into_record())
}

/// The episode of `seed` on `track` from the route start after `commands`, one per
/// decision, were applied: bit for bit the state (and the record so far) of the run that
/// steered so and went on, whoever steered it, reached by the physics alone, with no
/// camera and no driver. An error where the episode ends at one of them.
pub fn replay<'t>(
    track: &'t Track,
    cfg: &SimConfig,
    seed: u64,
    commands: &[f64],
) -> Result<Simulation<'t>> {
    let mut sim = Simulation::new(track, cfg, seed)?;
    for (k, &steer) in commands.iter().enumerate() {
        if let Some(end) = sim.step_decision(steer) {
            return Err(ImitationError::Failed {
                what: format!("{} replaying seed {seed}", track.source().display()),
                reason: format!(
                    "the episode ended ({}) at decision {} of the {} commands replayed, \
                     so no run that went on after them applied them",
                    end.as_str(),
                    k + 1,
                    commands.len()
                ),
            });
        }
    }
    Ok(sim)
}
