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
    mut decide: impl FnMut(&Observation<'_>, &Image) -> Result<Option<f64>>,
) -> Result<RunRecord> {
    let cam = *renderer.camera();
    let mut sim = Simulation::new_at(track, cfg, seed, start_s)?;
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
                        track.source().display(),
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
