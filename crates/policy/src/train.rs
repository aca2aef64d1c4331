//! Training: Adam, MSE, L2, dropout, seeded shuffling, a validation split, and the EWC
//! penalty when there is one.

use candle_core::Tensor;
use candle_nn::optim::{Optimizer, ParamsAdamW};
use rand::seq::SliceRandom;
use serde::{Deserialize, Serialize};

use crate::adam::Adam;
use crate::error::{PolicyError, Result};
use crate::ewc::Ewc;
use crate::model::{Dropout, FRAME_BYTES, PilotNet, images_to_tensor};
use crate::step::FusedTrainer;

/// Training settings (defaults: the thesis's table A.1).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Passes over the training split (75 for SafeDAGGER, 28 for the others in the thesis).
    pub epochs: usize,
    /// Examples per step.
    pub batch_size: usize,
    /// Adam's learning rate.
    pub learning_rate: f64,
    /// L2 regularisation: `l2 / 2 * sum w^2` over weights (not biases) added to the loss,
    /// as TensorFlow's `l2_loss` does.
    pub l2: f64,
    /// Dropout keep probability on the hidden dense layers.
    pub keep_prob: f64,
    /// Fraction of the examples held out for validation (never trained on).
    pub validation_fraction: f64,
    /// Seed of the split, the shuffling and the dropout masks. Set by the caller, never
    /// read from or written to a config file: an experiment derives one per training
    /// from its own seed, so a `[train] seed` there could only be ignored (it is refused).
    #[serde(skip)]
    pub seed: u64,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            epochs: 28,
            batch_size: 50,
            learning_rate: 1e-4,
            l2: 1e-4,
            keep_prob: 0.8,
            validation_fraction: 0.1,
            seed: lanekeep_seed::THESIS_SEED,
        }
    }
}

impl TrainConfig {
    /// Checks ranges.
    pub fn validate(&self) -> Result<()> {
        let bad = |field: &str, reason: String| {
            Err(PolicyError::Invalid {
                field: field.to_string(),
                reason,
            })
        };
        if !(1..=10_000).contains(&self.epochs) {
            return bad(
                "epochs",
                format!(
                    "{} is outside the limits 1..=10000 (zero epochs would train nothing)",
                    self.epochs
                ),
            );
        }
        if !(1..=4096).contains(&self.batch_size) {
            return bad(
                "batch_size",
                format!("{} is outside the limits 1..=4096", self.batch_size),
            );
        }
        if !(self.learning_rate.is_finite() && self.learning_rate > 0.0) {
            return bad(
                "learning_rate",
                format!("must be positive, got {}", self.learning_rate),
            );
        }
        if !(self.l2.is_finite() && self.l2 >= 0.0) {
            return bad("l2", format!("must be >= 0, got {}", self.l2));
        }
        if !(self.keep_prob > 0.0 && self.keep_prob <= 1.0) {
            return bad(
                "keep_prob",
                format!("must be in (0, 1], got {}", self.keep_prob),
            );
        }
        if !(0.0..0.9).contains(&self.validation_fraction) {
            return bad(
                "validation_fraction",
                format!("must be in [0, 0.9), got {}", self.validation_fraction),
            );
        }
        Ok(())
    }
}

/// Examples to learn from: `n` frames of 66x200 RGB and `n` steering labels.
#[derive(Debug, Clone, Copy)]
pub struct Examples<'a> {
    /// `n * 66 * 200 * 3` bytes.
    pub frames: &'a [u8],
    /// `n` labels.
    pub labels: &'a [f32],
}

impl Examples<'_> {
    /// Number of examples.
    pub fn len(&self) -> usize {
        self.labels.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.labels.is_empty()
    }

    fn check(&self) -> Result<()> {
        if self.frames.len() != self.labels.len() * FRAME_BYTES {
            return Err(PolicyError::Shape(format!(
                "{} labels but {} bytes of frames ({} per frame)",
                self.labels.len(),
                self.frames.len(),
                FRAME_BYTES
            )));
        }
        if let Some(i) = self.labels.iter().position(|v| !v.is_finite()) {
            return Err(PolicyError::Shape(format!("label {i} is not finite")));
        }
        Ok(())
    }

    fn batch(&self, idx: &[usize]) -> (Vec<u8>, Vec<f32>) {
        let mut f = Vec::with_capacity(idx.len() * FRAME_BYTES);
        let mut l = Vec::with_capacity(idx.len());
        for &i in idx {
            f.extend_from_slice(&self.frames[i * FRAME_BYTES..(i + 1) * FRAME_BYTES]);
            l.push(self.labels[i]);
        }
        (f, l)
    }
}

/// What training did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainReport {
    /// Mean training MSE per epoch (without regularisation, with dropout).
    pub train_mse: Vec<f64>,
    /// Mean EWC penalty per epoch (`lambda / 2 * sum F (theta - theta*)^2`; empty without
    /// EWC).
    #[serde(default)]
    pub ewc_penalty: Vec<f64>,
    /// The penalty's share of the mean loss (MSE + L2 + penalty) per epoch (empty without
    /// EWC).
    #[serde(default)]
    pub ewc_penalty_share: Vec<f64>,
    /// Validation MSE per epoch (no dropout), if there is a validation split.
    pub validation_mse: Vec<f64>,
    /// Examples trained on / held out.
    pub train_examples: usize,
    /// Held-out examples.
    pub validation_examples: usize,
    /// Wall time, seconds.
    pub seconds: f64,
}

/// Mean squared error of `net` on `data`, in evaluation mode, in batches.
pub fn evaluate_mse(net: &PilotNet, data: &Examples<'_>, batch: usize) -> Result<f64> {
    data.check()?;
    if data.is_empty() {
        return Ok(f64::NAN);
    }
    let idx: Vec<usize> = (0..data.len()).collect();
    let mut sum = 0.0;
    for chunk in idx.chunks(batch.max(1)) {
        let (f, l) = data.batch(chunk);
        let pred = net.predict_batch(&f)?;
        sum += pred
            .iter()
            .zip(&l)
            .map(|(p, y)| f64::from(p - y).powi(2))
            .sum::<f64>();
    }
    Ok(sum / data.len() as f64)
}

/// Trains `net` on `data` (a seeded `validation_fraction` held out), with the EWC penalty
/// of `ewc` when given. `progress(step, total_steps)` is called after every step.
pub fn train(
    net: &PilotNet,
    data: &Examples<'_>,
    cfg: &TrainConfig,
    ewc: Option<&Ewc>,
    progress: impl FnMut(usize, usize) + Send,
) -> Result<TrainReport> {
    cfg.validate()?;
    data.check()?;
    let mut rng = lanekeep_seed::stream(cfg.seed, lanekeep_seed::names::TRAIN_SPLIT);
    let mut order: Vec<usize> = (0..data.len()).collect();
    order.shuffle(&mut rng);
    let n_val = (data.len() as f64 * cfg.validation_fraction).round() as usize;
    let (val_idx, train_idx) = order.split_at(n_val);
    let (vf, vl) = data.batch(val_idx);
    let (tf, tl) = data.batch(train_idx);
    train_split(
        net,
        &Examples {
            frames: &tf,
            labels: &tl,
        },
        &Examples {
            frames: &vf,
            labels: &vl,
        },
        cfg,
        ewc,
        progress,
    )
}

/// Where a training's epochs run. [`train_split`] runs them in the caller's rayon pool;
/// an experiment's lane runs each in a pool sized to its share of the cores when the
/// epoch begins, so a training that outlasts the others gets their threads for its
/// remaining epochs (an experiment's data collection takes its runs' pools from it the
/// same way). Results never depend on the pool: every kernel reduces each value in one
/// fixed order whatever the thread count.
pub trait EpochPool {
    /// Runs `epoch` once, in the pool the epoch should use.
    fn run(&self, epoch: &mut (dyn FnMut() + Send));

    /// The threads of the pool that [`EpochPool::run`] would use if called now.
    fn threads(&self) -> usize;
}

/// Every epoch in the caller's own pool.
#[derive(Debug, Clone, Copy, Default)]
pub struct CallersPool;

impl EpochPool for CallersPool {
    fn run(&self, epoch: &mut (dyn FnMut() + Send)) {
        epoch();
    }

    fn threads(&self) -> usize {
        rayon::current_num_threads()
    }
}

/// Trains `net` on `data`, measuring the MSE on `validation` (never trained on) after
/// every epoch; `cfg.validation_fraction` is not used. Shuffling and dropout draw from
/// `cfg.seed`.
pub fn train_split(
    net: &PilotNet,
    data: &Examples<'_>,
    validation: &Examples<'_>,
    cfg: &TrainConfig,
    ewc: Option<&Ewc>,
    progress: impl FnMut(usize, usize) + Send,
) -> Result<TrainReport> {
    train_split_in(net, data, validation, cfg, ewc, progress, &CallersPool)
}

/// [`train_split`] with each epoch run by `pool` (see [`EpochPool`]).
pub fn train_split_in(
    net: &PilotNet,
    data: &Examples<'_>,
    validation: &Examples<'_>,
    cfg: &TrainConfig,
    ewc: Option<&Ewc>,
    progress: impl FnMut(usize, usize) + Send,
    pool: &dyn EpochPool,
) -> Result<TrainReport> {
    cfg.validate()?;
    data.check()?;
    validation.check()?;
    let t0 = std::time::Instant::now();
    if data.is_empty() {
        return Err(PolicyError::Data(format!(
            "no training examples left ({} held out for validation)",
            validation.len()
        )));
    }
    let adam = ParamsAdamW {
        lr: cfg.learning_rate,
        weight_decay: 0.0,
        ..ParamsAdamW::default()
    };
    // On the CPU the whole step runs in reused buffers (step.rs); elsewhere candle's
    // autograd and optimiser train, and they are the tests' reference.
    let fused = FusedTrainer::new(net, adam.clone(), cfg.l2, ewc)?;
    let opt = match fused {
        Some(_) => None,
        None => Some(Adam::new(net.vars(), adam)?),
    };
    let weights: Vec<Tensor> = net
        .params()
        .iter()
        .filter(|(n, _)| n.ends_with(".weight"))
        .map(|(_, v)| v.as_tensor().clone())
        .collect();
    let train_idx: Vec<usize> = (0..data.len()).collect();
    let steps_per_epoch = train_idx.len().div_ceil(cfg.batch_size);
    let mut run = Training {
        net,
        data,
        validation,
        cfg,
        ewc,
        progress,
        fused,
        opt,
        weights,
        shuffle_rng: lanekeep_seed::stream(cfg.seed, lanekeep_seed::names::TRAIN_SHUFFLE),
        dropout_rng: lanekeep_seed::stream(cfg.seed, lanekeep_seed::names::TRAIN_DROPOUT),
        report: TrainReport {
            train_mse: Vec::new(),
            ewc_penalty: Vec::new(),
            ewc_penalty_share: Vec::new(),
            validation_mse: Vec::new(),
            train_examples: train_idx.len(),
            validation_examples: validation.len(),
            seconds: 0.0,
        },
        train_idx,
        step: 0,
        total: steps_per_epoch * cfg.epochs,
    };
    for epoch in 1..=cfg.epochs {
        let mut outcome = None;
        pool.run(&mut || outcome = Some(run.epoch(epoch)));
        outcome.expect("an EpochPool runs the epoch it is given")?;
    }
    let mut report = run.report;
    report.seconds = t0.elapsed().as_secs_f64();
    Ok(report)
}

/// One training call's state between epochs.
struct Training<'a, P> {
    net: &'a PilotNet,
    data: &'a Examples<'a>,
    validation: &'a Examples<'a>,
    cfg: &'a TrainConfig,
    ewc: Option<&'a Ewc>,
    progress: P,
    fused: Option<FusedTrainer>,
    opt: Option<Adam>,
    weights: Vec<Tensor>,
    train_idx: Vec<usize>,
    shuffle_rng: rand_chacha::ChaCha8Rng,
    dropout_rng: rand_chacha::ChaCha8Rng,
    report: TrainReport,
    step: usize,
    total: usize,
}

impl<P: FnMut(usize, usize)> Training<'_, P> {
    /// Epoch `epoch` (from 1): its steps, then the validation MSE.
    fn epoch(&mut self, epoch: usize) -> Result<()> {
        let (net, data, cfg) = (self.net, self.data, self.cfg);
        self.train_idx.shuffle(&mut self.shuffle_rng);
        let (mut sum, mut penalty_sum, mut loss_sum) = (0.0, 0.0, 0.0);
        let mut penalised = false;
        for (b, chunk) in self.train_idx.chunks(cfg.batch_size).enumerate() {
            let (f, l) = data.batch(chunk);
            if let Some(ft) = self.fused.as_mut() {
                let loss = ft.step(&f, &l, cfg.keep_prob, &mut self.dropout_rng)?;
                if let Some(p) = loss.penalty {
                    penalty_sum += f64::from(p) * chunk.len() as f64;
                    penalised = true;
                }
                loss_sum += f64::from(loss.total) * chunk.len() as f64;
                if !loss.total.is_finite() {
                    ft.write_back(net)?;
                    return Err(PolicyError::Diverged {
                        epoch,
                        batch: b + 1,
                        value: loss.total,
                    });
                }
                sum += f64::from(loss.mse) * chunk.len() as f64;
                self.step += 1;
                (self.progress)(self.step, self.total);
                continue;
            }
            let x = images_to_tensor(&f, net.device())?;
            let y = Tensor::from_vec(l, chunk.len(), net.device())?;
            let pred = net.forward(
                &x,
                Some(Dropout {
                    keep: cfg.keep_prob,
                    rng: &mut self.dropout_rng,
                }),
            )?;
            let mse = (pred - y)?.sqr()?.mean_all()?;
            let mut loss = mse.clone();
            if cfg.l2 > 0.0 {
                let mut l2 = self.weights[0].sqr()?.sum_all()?;
                for w in &self.weights[1..] {
                    l2 = (l2 + w.sqr()?.sum_all()?)?;
                }
                loss = (loss + (l2 * (0.5 * cfg.l2))?)?;
            }
            if let Some(p) = self.ewc.map(|e| e.penalty(net)).transpose()?.flatten() {
                penalty_sum += f64::from(p.to_scalar::<f32>()?) * chunk.len() as f64;
                penalised = true;
                loss = (loss + p)?;
            }
            let value = loss.to_scalar::<f32>()?;
            loss_sum += f64::from(value) * chunk.len() as f64;
            if !value.is_finite() {
                return Err(PolicyError::Diverged {
                    epoch,
                    batch: b + 1,
                    value,
                });
            }
            self.opt
                .as_mut()
                .expect("candle's optimiser wherever the fused step is not")
                .backward_step(&loss)?;
            sum += f64::from(mse.to_scalar::<f32>()?) * chunk.len() as f64;
            self.step += 1;
            (self.progress)(self.step, self.total);
        }
        if let Some(ft) = &self.fused {
            ft.write_back(net)?;
        }
        let n = self.train_idx.len() as f64;
        let report = &mut self.report;
        report.train_mse.push(sum / n);
        if penalised {
            report.ewc_penalty.push(penalty_sum / n);
            report.ewc_penalty_share.push(if loss_sum > 0.0 {
                penalty_sum / loss_sum
            } else {
                0.0
            });
        }
        if !self.validation.is_empty() {
            report
                .validation_mse
                .push(evaluate_mse(net, self.validation, 100)?);
        }
        Ok(())
    }
}
