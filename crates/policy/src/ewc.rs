//! Elastic weight consolidation (thesis eq. 2.2) and its online variant.
//!
//! The penalty added to the loss is `sum over anchors, parameters i of lambda / 2 *
//! F_i * (theta_i - theta*_i)^2`: each anchor is a diagonal Fisher information `F` and the
//! parameters `theta*` it was computed at.
//!
//! For a regression with MSE there are two diagonal Fishers in use; both are here:
//!
//! - [`FisherKind::Output`] (this crate's default): squared gradients of the model's output,
//!   `E[(d f(x) / d theta)^2]`. This is the Fisher of the Gaussian likelihood
//!   `y ~ N(f(x), 1)` that MSE assumes, with the expectation over the model's own
//!   predictive distribution taken exactly (the variance is 1). It depends only on the
//!   inputs, so it stays large for parameters the task relies on however well the task
//!   is fit.
//! - [`FisherKind::Empirical`]: squared gradients of each example's loss
//!   `(f(x) - y)^2 / 2`, i.e. `(f(x) - y)^2 (d f / d theta)^2`: roughly the residual
//!   variance times the output Fisher, so it vanishes as the residuals shrink and the
//!   tasks learned best are protected least. It needs labelled examples, as the thesis
//!   kept, and it is the kind the experiment's protocol pairs with the thesis's
//!   lambda = 5000: with the output Fisher that lambda is two orders of magnitude stiffer.
//!
//! Both are averaged over a held-out set of examples per task (80 by default, never
//! trained on). Gradients are detached before they are squared and summed, and anchors
//! are deep copies, so neither keeps a graph alive nor follows later updates.

use std::collections::BTreeMap;

use candle_core::Tensor;
use serde::{Deserialize, Serialize};

use crate::error::{PolicyError, Result};
use crate::model::{FRAME_BYTES, PilotNet, images_to_tensor};

/// The thesis's EWC strength.
pub const DEFAULT_LAMBDA: f64 = 5000.0;
/// Examples held out per task for its Fisher in the thesis.
pub const DEFAULT_FISHER_SAMPLES: usize = 80;

/// Which diagonal Fisher to compute.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FisherKind {
    /// Squared gradients of the output (Gaussian-likelihood Fisher).
    #[default]
    Output,
    /// Squared gradients of each example's loss.
    Empirical,
}

/// Per-parameter tensors by name.
pub type ParamMap = BTreeMap<String, Tensor>;

/// The diagonal Fisher of `net` over the examples (`frames`: `n * 66 * 200 * 3` bytes,
/// `labels`: `n` steering values), in evaluation mode (no dropout).
pub fn diagonal_fisher(
    net: &PilotNet,
    frames: &[u8],
    labels: &[f32],
    kind: FisherKind,
) -> Result<ParamMap> {
    let n = frames.len() / FRAME_BYTES;
    if n == 0 || n * FRAME_BYTES != frames.len() || labels.len() != n {
        return Err(PolicyError::Shape(format!(
            "Fisher needs matching frames and labels, got {} bytes and {} labels",
            frames.len(),
            labels.len()
        )));
    }
    let mut acc: BTreeMap<String, Tensor> = BTreeMap::new();
    for i in 0..n {
        let x = images_to_tensor(
            &frames[i * FRAME_BYTES..(i + 1) * FRAME_BYTES],
            net.device(),
        )?;
        let out = net.forward(&x, None)?.sum_all()?;
        let target = match kind {
            FisherKind::Output => out,
            FisherKind::Empirical => {
                let d = (out - f64::from(labels[i]))?;
                (d.sqr()? * 0.5)?
            }
        };
        let grads = target.backward()?;
        for (name, var) in net.params() {
            let g = grads
                .get(var.as_tensor())
                .ok_or_else(|| PolicyError::Shape(format!("no gradient for {name}")))?
                .detach();
            let sq = g.sqr()?;
            let e = match acc.remove(name) {
                Some(a) => (a + sq)?,
                None => sq,
            };
            acc.insert(name.clone(), e);
        }
    }
    acc.into_iter()
        .map(|(k, v)| Ok((k, (v / n as f64)?.detach())))
        .collect()
}

/// One consolidated task: its Fisher and the parameters it was computed at.
#[derive(Debug, Clone)]
pub struct Anchor {
    /// Diagonal Fisher per parameter.
    pub fisher: ParamMap,
    /// theta* per parameter (deep copies).
    pub params: ParamMap,
}

/// How anchors accumulate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "mode")]
pub enum EwcMode {
    /// One (Fisher, parameters) pair appended per task (the thesis's EWC).
    PerTask,
    /// One running Fisher `F <- gamma F + F_new` and one anchor at the latest
    /// parameters (Schwarz et al., "Progress & Compress"): memory stays constant.
    Online {
        /// Decay of the old Fisher, in [0, 1].
        gamma: f64,
    },
}

/// The EWC state of a learner.
#[derive(Debug, Clone)]
pub struct Ewc {
    /// Strength (the thesis's 5000).
    pub lambda: f64,
    /// Accumulation rule.
    pub mode: EwcMode,
    /// Anchors (one for online EWC).
    pub anchors: Vec<Anchor>,
}

impl Ewc {
    /// No anchors yet.
    pub fn new(lambda: f64, mode: EwcMode) -> Result<Self> {
        if !(lambda.is_finite() && lambda >= 0.0) {
            return Err(PolicyError::Invalid {
                field: "ewc.lambda".into(),
                reason: format!("must be finite and >= 0, got {lambda}"),
            });
        }
        if let EwcMode::Online { gamma } = mode
            && !(0.0..=1.0).contains(&gamma)
        {
            return Err(PolicyError::Invalid {
                field: "ewc.online_gamma".into(),
                reason: format!("must be in [0, 1], got {gamma}"),
            });
        }
        Ok(Self {
            lambda,
            mode,
            anchors: Vec::new(),
        })
    }

    /// Consolidates the current parameters of `net` with `fisher`.
    pub fn consolidate(&mut self, net: &PilotNet, fisher: ParamMap) -> Result<()> {
        let params = net.snapshot()?;
        match self.mode {
            EwcMode::PerTask => self.anchors.push(Anchor { fisher, params }),
            EwcMode::Online { gamma } => {
                let merged = match self.anchors.pop() {
                    None => fisher,
                    Some(old) => fisher
                        .into_iter()
                        .map(|(k, f)| {
                            let prev = old.fisher.get(&k).ok_or_else(|| {
                                PolicyError::Shape(format!("online EWC: {k} missing"))
                            })?;
                            Ok((k, ((prev * gamma)? + f)?))
                        })
                        .collect::<Result<ParamMap>>()?,
                };
                self.anchors.push(Anchor {
                    fisher: merged,
                    params,
                });
            }
        }
        Ok(())
    }

    /// The penalty `lambda / 2 * sum F (theta - theta*)^2` as a scalar tensor on the
    /// graph of `net`'s parameters, or `None` with no anchors.
    pub fn penalty(&self, net: &PilotNet) -> Result<Option<Tensor>> {
        if self.anchors.is_empty() || self.lambda == 0.0 {
            return Ok(None);
        }
        let mut total: Option<Tensor> = None;
        for a in &self.anchors {
            for (name, var) in net.params() {
                let (f, star) = match (a.fisher.get(name), a.params.get(name)) {
                    (Some(f), Some(s)) => (f, s),
                    _ => return Err(PolicyError::Shape(format!("EWC anchor lacks {name}"))),
                };
                let d = (var.as_tensor() - star)?;
                let term = (d.sqr()? * f)?.sum_all()?;
                total = Some(match total {
                    Some(t) => (t + term)?,
                    None => term,
                });
            }
        }
        Ok(match total {
            Some(t) => Some((t * (0.5 * self.lambda))?),
            None => None,
        })
    }

    /// Bytes the anchors occupy (Fisher and parameters, f32).
    pub fn bytes(&self) -> usize {
        self.anchors
            .iter()
            .map(|a| {
                4 * a
                    .fisher
                    .values()
                    .chain(a.params.values())
                    .map(Tensor::elem_count)
                    .sum::<usize>()
            })
            .sum()
    }
}
