//! Driving with the camera in the loop: every decision renders the model input from the
//! car's pose and hands it to the driver.

use lanekeep_render::{CameraConfig, CameraPose, Image, Renderer};
use lanekeep_sim::{BodyPose, CameraFrame, Driver, Observation, RunRecord, SimConfig, Simulation};
use lanekeep_track::Track;

use crate::error::Result;

/// The camera pose for a car body: mounted on the ground point below the chassis centre,
/// tilting with the body's roll and pitch.
pub fn camera_pose(cam: &CameraConfig, body: &BodyPose) -> CameraPose {
    let base = [body.position[0], body.position[1], 0.0];
    CameraPose::on_body(cam, base, body.forward, body.up)
}

/// What a decision saw and did, for callers that record or save frames.
pub struct Decision<'a> {
    /// The observation, camera frame attached.
    pub obs: &'a Observation<'a>,
    /// The model input image.
    pub input: &'a Image,
    /// The command the driver returned (before actuator noise).
    pub steer: f64,
}

/// Runs one episode of `driver` on `track`, rendering the model input at every decision
/// and calling `on_decision` before the command is applied. `on_decision` returns `false`
/// to stop the episode early (reported as a timeout).
pub fn drive_with_camera(
    track: &Track,
    cfg: &SimConfig,
    seed: u64,
    renderer: &mut Renderer,
    driver: &mut dyn Driver,
    mut on_decision: impl FnMut(&Decision<'_>) -> Result<bool>,
) -> Result<RunRecord> {
    driver.reset();
    let cam = *renderer.camera();
    let mut sim = Simulation::new(track, cfg, seed)?;
    loop {
        let pose = camera_pose(&cam, &sim.observe(None).body);
        let input = renderer.render_input(&pose)?;
        let frame = CameraFrame {
            width: input.width,
            height: input.height,
            rgb: input.rgb.clone(),
        };
        let obs = sim.observe(Some(&frame));
        let steer = driver.steer(&obs);
        let go_on = on_decision(&Decision {
            obs: &obs,
            input: &input,
            steer,
        })?;
        if !go_on || sim.step_decision(steer).is_some() {
            break;
        }
    }
    Ok(sim.into_record())
}
