//! The original SafeDAgger's learned safety policy, selectable instead of the rule's
//! disagreement criterion: a network that predicts from the camera frame alone whether
//! the driving policy's command would differ from the expert's by more than `tau`.
//!
//! It is a PilotNet regressed onto 0/1 targets (1: the policy's command on that frame is
//! more than `tau` from the expert's label), read as unsafe above `threshold`. Trained
//! after each policy, on the frames that policy trained on, with the new policy's
//! errors as targets. While collecting, "predicted unsafe for `k` decisions in a row"
//! replaces "disagrees with the expert for `k` decisions"; the lane and heading limits stay,
//! as the human supervisor's would (see [`crate::safety`]).

use candle_core::Device;
use lanekeep_policy::{Architecture, Examples, FRAME_BYTES, PilotNet, TrainConfig, TrainReport};

use crate::error::Result;

/// A trained safety classifier.
pub struct SafetyClassifier {
    /// The network (output: predicted probability that the policy is unsafe).
    pub net: PilotNet,
    /// Unsafe above this output.
    pub threshold: f64,
}

impl SafetyClassifier {
    /// A classifier that gives the same answer on every frame (all weights zero, output
    /// bias 1 or 0): the "always ask the expert" and "never ask" baselines.
    pub fn constant(unsafe_always: bool) -> Result<Self> {
        let net = PilotNet::new(Architecture::default(), 1, &Device::Cpu)?;
        let last = net.params().last().map(|(n, _)| n.clone());
        let value = if unsafe_always { 1.0 } else { 0.0 };
        let vals = net
            .snapshot()?
            .into_iter()
            .map(|(n, t)| {
                let z = t.zeros_like()?;
                let z = if Some(&n) == last.as_ref() {
                    (z + value)?
                } else {
                    z
                };
                Ok((n, z))
            })
            .collect::<candle_core::Result<_>>()
            .map_err(lanekeep_policy::PolicyError::from)?;
        net.assign(&vals)?;
        Ok(Self {
            net,
            threshold: 0.5,
        })
    }

    /// Whether the policy is predicted to deviate on this 200x66 frame.
    pub fn predicts_unsafe(&self, frame: &[u8]) -> Result<bool> {
        Ok(f64::from(self.net.predict(frame)?[0]) > self.threshold)
    }
}

/// SafeDAgger's safety targets: 1 where `policy`'s command on a frame is more than `tau`
/// from its label, else 0.
pub fn safety_targets(policy: &PilotNet, data: &Examples<'_>, tau: f64) -> Result<Vec<f32>> {
    let mut out = Vec::with_capacity(data.len());
    for (frames, labels) in data
        .frames
        .chunks(100 * FRAME_BYTES)
        .zip(data.labels.chunks(100))
    {
        // `predict`: exactly the output the policy steers with, frame by frame.
        let pred = policy.predict(frames)?;
        out.extend(pred.iter().zip(labels).map(|(p, y)| {
            if f64::from(p - y).abs() > tau {
                1.0
            } else {
                0.0
            }
        }));
    }
    Ok(out)
}

/// What training a classifier did.
#[derive(Debug, Clone)]
pub struct ClassifierReport {
    /// Share of frames labelled unsafe.
    pub unsafe_share: f64,
    /// The training run.
    pub train: TrainReport,
}

/// Trains a safety classifier for `policy` on `data` (targets: more than `tau` off; read
/// as unsafe above `threshold`), continuing from `previous` (or from a fresh network
/// seeded with `init_seed`).
pub fn train_classifier(
    policy: &PilotNet,
    data: &Examples<'_>,
    (tau, threshold): (f64, f64),
    previous: Option<PilotNet>,
    init_seed: u64,
    cfg: &TrainConfig,
    progress: impl FnMut(usize, usize) + Send,
) -> Result<(SafetyClassifier, ClassifierReport)> {
    let targets = safety_targets(policy, data, tau)?;
    let unsafe_share =
        targets.iter().map(|&t| f64::from(t)).sum::<f64>() / targets.len().max(1) as f64;
    let net = match previous {
        Some(n) => n,
        None => PilotNet::new(Architecture::default(), init_seed, &Device::Cpu)?,
    };
    let report = lanekeep_policy::train(
        &net,
        &Examples {
            frames: data.frames,
            labels: &targets,
        },
        cfg,
        None,
        progress,
    )?;
    Ok((
        SafetyClassifier { net, threshold },
        ClassifierReport {
            unsafe_share,
            train: report,
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn constant_net(unsafe_always: bool) -> PilotNet {
        SafetyClassifier::constant(unsafe_always).unwrap().net
    }

    #[test]
    fn targets_mark_frames_where_the_policy_is_off_by_more_than_tau() {
        let policy = constant_net(false);
        let frames = vec![7u8; 4 * FRAME_BYTES];
        let labels = [0.0f32, 0.05, 0.15, -0.2];
        let t = safety_targets(
            &policy,
            &Examples {
                frames: &frames,
                labels: &labels,
            },
            0.1,
        )
        .unwrap();
        assert_eq!(t, vec![0.0, 0.0, 1.0, 1.0]);
        let sure = SafetyClassifier::constant(true).unwrap();
        assert!(sure.predicts_unsafe(&frames[..FRAME_BYTES]).unwrap());
        let calm = SafetyClassifier::constant(false).unwrap();
        assert!(!calm.predicts_unsafe(&frames[..FRAME_BYTES]).unwrap());
    }

    #[test]
    fn training_learns_the_share_of_unsafe_frames() {
        // Half the frames bright (policy far off), half dark (on target): the classifier
        // must tell them apart.
        let policy = constant_net(false);
        let mut frames = Vec::new();
        let mut labels = Vec::new();
        for i in 0..60 {
            let bright = i % 2 == 0;
            frames.extend(std::iter::repeat_n(
                if bright { 230u8 } else { 20 },
                FRAME_BYTES,
            ));
            labels.push(if bright { 0.5 } else { 0.0 });
        }
        let data = Examples {
            frames: &frames,
            labels: &labels,
        };
        let cfg = TrainConfig {
            epochs: 30,
            batch_size: 20,
            learning_rate: 1e-3,
            validation_fraction: 0.0,
            keep_prob: 1.0,
            ..TrainConfig::default()
        };
        let (c, report) =
            train_classifier(&policy, &data, (0.1, 0.5), None, 3, &cfg, |_, _| {}).unwrap();
        assert!((report.unsafe_share - 0.5).abs() < 1e-9);
        assert!(c.predicts_unsafe(&frames[..FRAME_BYTES]).unwrap());
        assert!(
            !c.predicts_unsafe(&frames[FRAME_BYTES..2 * FRAME_BYTES])
                .unwrap()
        );
    }
}
