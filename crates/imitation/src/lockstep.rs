//! Batched closed-loop inference: the runs of a round step in lockstep, decision by
//! decision, and the network sees all their frames in one batch instead of one frame per
//! call. Each decision renders every running car's camera in parallel (each thread with
//! its own renderer per track), runs the network once on the batch, then steps every car.
//!
//! A frame's output does not depend on the batch it is in ([`PilotNet::predict`]), and a
//! run's frames do not depend on which renderer drew them, so every run is bit-identical
//! to the same run driven alone ([`crate::experiment::workers::drive_policy`]).
//!
//! Not what the evaluation round uses on the CPU: there a batch costs what its frames
//! cost one by one (the convolutions work image by image, so that results never depend
//! on the batch, and each image's work already runs close to the core's FMA peak), the
//! runs driven one per core keep both cores as busy, and the lockstep adds a barrier per
//! decision and an uneven split of the cameras (9 runs on 2 cores). Nor does one
//! submission for several cameras help lavapipe (`lanekeep bench render`: batched model
//! inputs are slower per frame than single ones). `lanekeep bench loop` measures both
//! loops side by side (figures: docs/performance.md and the CHANGELOG).

use lanekeep_policy::PilotNet;
use lanekeep_render::Image;
use lanekeep_sim::{Observation, RunRecord, SimConfig, Simulation};
use lanekeep_track::Track;
use rayon::prelude::*;

use crate::camera_loop::camera_pose;
use crate::error::{ImitationError, Result};
use crate::renderers::{Sight, with_renderer};

/// Drives every `(track, seed)` run with `net` at the wheel, all in lockstep; the records
/// in the runs' order. `progress(done, total)` is called as runs end.
pub fn drive_policy_lockstep(
    runs: &[(&Track, u64)],
    sim: &SimConfig,
    sight: Sight<'_>,
    net: &PilotNet,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<Vec<RunRecord>> {
    let policy: Vec<_> = runs
        .iter()
        .map(|_| |_: &Observation<'_>, out: f32| f64::from(out))
        .collect();
    drive_lockstep(runs, sim, sight, net, policy, progress)
}

/// [`drive_policy_lockstep`] with the command chosen per run by `decide[i](observation,
/// network output)` (the network runs at every decision whoever steers: `lanekeep bench
/// loop` lets the expert steer so that every run covers its whole track).
pub fn drive_lockstep<D>(
    runs: &[(&Track, u64)],
    sim: &SimConfig,
    sight: Sight<'_>,
    net: &PilotNet,
    mut decide: Vec<D>,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<Vec<RunRecord>>
where
    D: FnMut(&Observation<'_>, f32) -> f64 + Send,
{
    assert_eq!(decide.len(), runs.len(), "one decider per run");
    let mut sims: Vec<Option<Simulation<'_>>> = runs
        .iter()
        .map(|&(track, seed)| Ok(Some(Simulation::new_at(track, sim, seed, 0.0)?)))
        .collect::<Result<_>>()?;
    let mut records: Vec<Option<RunRecord>> = runs.iter().map(|_| None).collect();
    let total = runs.len() as u64;
    let mut done = 0u64;
    loop {
        let active: Vec<usize> = (0..sims.len()).filter(|&i| sims[i].is_some()).collect();
        if active.is_empty() {
            break;
        }
        // Every running car's model input, rendered in parallel.
        let inputs: Vec<Image> = active
            .par_iter()
            .map(|&i| {
                let s = sims[i].as_ref().expect("active");
                let pose = camera_pose(sight.camera, &s.observe(None).body);
                with_renderer(runs[i].0, sight, |r| Ok(r.render_input(&pose)?))
            })
            .collect::<Result<_>>()?;
        let mut batch = Vec::with_capacity(inputs.iter().map(|im| im.rgb.len()).sum());
        for im in &inputs {
            batch.extend_from_slice(&im.rgb);
        }
        let out = net.predict(&batch)?;
        // Every car steps one decision with its command.
        // `out` is in the order of the running cars, which is the order of `sims`.
        let mut stepping: Vec<(usize, &mut Simulation<'_>, &mut D, f32)> = sims
            .iter_mut()
            .zip(decide.iter_mut())
            .enumerate()
            .filter_map(|(i, (s, d))| s.as_mut().map(|s| (i, s, d)))
            .zip(&out)
            .map(|((i, s, d), &v)| (i, s, d, v))
            .collect();
        let ended: Vec<Option<usize>> = stepping
            .par_iter_mut()
            .map(|(i, s, d, out)| {
                let obs = s.observe(None);
                let steer = d(&obs, *out);
                if !steer.is_finite() {
                    return Err(ImitationError::Failed {
                        what: format!(
                            "{} at decision {} (s = {:.1} m)",
                            runs[*i].0.source().display(),
                            obs.decision,
                            obs.frenet.s
                        ),
                        reason: format!(
                            "the steering command is {steer}, not a number the car can take"
                        ),
                    });
                }
                Ok(s.step_decision(steer).map(|_| *i))
            })
            .collect::<Result<_>>()?;
        drop(stepping);
        for i in ended.into_iter().flatten() {
            records[i] = sims[i].take().map(Simulation::into_record);
            done += 1;
            progress(done, total);
        }
    }
    Ok(records
        .into_iter()
        .map(|r| r.expect("every run ended"))
        .collect())
}
