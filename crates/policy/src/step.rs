//! The training step on the CPU in buffers kept across steps: forward, loss, backward,
//! the L2 and EWC gradients and Adam, without candle's per-op tensors and its graph.
//!
//! A step through candle's autograd made some fifty tensors (activations, masks, every
//! gradient, the L2 and EWC terms and their gradients, each summed into the gradient
//! store), most of them fresh, zeroed and page-faulted every step: a third of a step at 2
//! threads went outside the convolutions. Here every buffer is made once per training
//! call. The arithmetic is the model's: the same convolution kernels, the dense layers as
//! gemms, the same dropout draws from the same stream, and the loss
//! `mean((y - label)^2) + l2 / 2 * sum(w^2) + EWC`. The gradients equal candle's autograd
//! within float32 round-off (`tests/fused_step.rs`), not bit for bit: sums go in another
//! order. Every reduction has one order whatever the thread count (convolutions image by
//! image, then reduced in image order; the dense layers single-threaded), so results do
//! not depend on it.

use candle_core::{DType, Tensor};
use candle_nn::optim::ParamsAdamW;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::adam::SliceAdam;
use crate::error::{PolicyError, Result};
use crate::ewc::Ewc;
use crate::kernels::{
    ConvScratch, ConvShape, conv_backward_into, conv_forward_into, elu_backward_in_place,
    elu_in_place, flat_backward_len, linear_backward_into, linear_forward_into,
};
use crate::model::{Architecture, FRAME_BYTES, PilotNet};

/// The losses of one step, each the mean over the batch (as f32, as candle's were).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepLoss {
    /// Mean squared error.
    pub mse: f32,
    /// The EWC penalty, when there are anchors.
    pub penalty: Option<f32>,
    /// Everything minimised: MSE, L2 and EWC.
    pub total: f32,
}

/// One EWC anchor as plain vectors, in the parameters' order.
struct FlatAnchor {
    fisher: Vec<Vec<f32>>,
    star: Vec<Vec<f32>>,
}

/// Parameters, their gradients, Adam's moments and every activation buffer of a
/// training run on the CPU. [`FusedTrainer::write_back`] copies the parameters into the
/// network (before validation, and at the end).
pub struct FusedTrainer {
    /// The network's layers ([`Architecture::conv_shapes`], the hidden widths).
    arch: Architecture,
    features: usize,
    theta: Vec<Vec<f32>>,
    grads: Vec<Vec<f32>>,
    /// Indices into `theta` of the weights (what L2 acts on).
    weights: Vec<usize>,
    l2: f32,
    lambda: f32,
    anchors: Vec<FlatAnchor>,
    adam: SliceAdam,
    x: Vec<f32>,
    acts: Vec<Vec<f32>>,
    flats: Vec<Vec<f32>>,
    scratch: Vec<ConvScratch>,
    hid: Vec<Vec<f32>>,
    masks: Vec<Vec<f32>>,
    dropped: Vec<Vec<f32>>,
    dhid: Vec<Vec<f32>>,
    dfeat: Vec<f32>,
    pred: Vec<f32>,
}

/// The input of dense layer `i` (the output layer is `i == hidden.len()`): the
/// convolutions' features for the first, the previous layer's output after dropout for
/// the others.
fn dense_input<'a>(acts: &'a [Vec<f32>], dropped: &'a [Vec<f32>], i: usize) -> &'a [f32] {
    if i == 0 {
        acts.last().expect("the network has a convolution")
    } else {
        &dropped[i - 1]
    }
}

fn values(t: &Tensor) -> Result<Vec<f32>> {
    Ok(t.to_dtype(DType::F32)?.flatten_all()?.to_vec1::<f32>()?)
}

impl FusedTrainer {
    /// The trainer for `net` on the CPU with `l2` and, when given, EWC's anchors and
    /// lambda as they are now; `None` on another device (candle's autograd trains there).
    pub fn new(
        net: &PilotNet,
        adam: ParamsAdamW,
        l2: f64,
        ewc: Option<&Ewc>,
    ) -> Result<Option<Self>> {
        if !net.device().is_cpu() {
            return Ok(None);
        }
        let params = net.params();
        let theta = params
            .iter()
            .map(|(_, v)| values(v.as_tensor()))
            .collect::<Result<Vec<_>>>()?;
        let weights = params
            .iter()
            .enumerate()
            .filter(|(_, (n, _))| n.ends_with(".weight"))
            .map(|(i, _)| i)
            .collect();
        let mut anchors = Vec::new();
        let mut lambda = 0.0;
        if let Some(e) = ewc.filter(|e| e.lambda != 0.0) {
            lambda = e.lambda as f32;
            for a in &e.anchors {
                let mut fisher = Vec::new();
                let mut star = Vec::new();
                for (name, _) in params {
                    let (Some(f), Some(s)) = (a.fisher.get(name), a.params.get(name)) else {
                        return Err(PolicyError::Shape(format!("EWC anchor lacks {name}")));
                    };
                    fisher.push(values(f)?);
                    star.push(values(s)?);
                }
                anchors.push(FlatAnchor { fisher, star });
            }
        }
        let arch = net.architecture();
        let (h, w, c) = arch.conv_output();
        let lens: Vec<usize> = theta.iter().map(Vec::len).collect();
        Ok(Some(Self {
            arch: arch.clone(),
            features: h * w * c,
            grads: lens.iter().map(|&n| vec![0.0; n]).collect(),
            adam: SliceAdam::new(lens, adam),
            theta,
            weights,
            l2: l2 as f32,
            lambda,
            anchors,
            x: Vec::new(),
            acts: Vec::new(),
            flats: Vec::new(),
            scratch: Vec::new(),
            hid: Vec::new(),
            masks: Vec::new(),
            dropped: Vec::new(),
            dhid: Vec::new(),
            dfeat: Vec::new(),
            pred: Vec::new(),
        }))
    }

    /// One step on a batch of raw frames and their labels: the gradients of the loss,
    /// then Adam. Dropout draws its masks from `rng` as [`PilotNet::forward`] does
    /// (hidden layer by layer, row by row). A loss that is not finite is returned
    /// without a step, so the caller can stop with the parameters of the last good one.
    pub fn step(
        &mut self,
        frames: &[u8],
        labels: &[f32],
        keep: f64,
        rng: &mut ChaCha8Rng,
    ) -> Result<StepLoss> {
        let loss = self.gradients_of(frames, labels, keep, rng)?;
        if loss.total.is_finite() {
            self.adam.step(&mut self.theta, &self.grads);
        }
        Ok(loss)
    }

    /// The gradient of each parameter (in the network's order) from the last
    /// [`FusedTrainer::gradients_of`].
    pub fn gradients(&self) -> &[Vec<f32>] {
        &self.grads
    }

    /// The loss of a batch and, when it is finite, the gradients of every parameter
    /// (read with [`FusedTrainer::gradients`]); no step is taken.
    pub fn gradients_of(
        &mut self,
        frames: &[u8],
        labels: &[f32],
        keep: f64,
        rng: &mut ChaCha8Rng,
    ) -> Result<StepLoss> {
        let n = labels.len();
        if n == 0 || frames.len() != n * FRAME_BYTES {
            return Err(PolicyError::Shape(format!(
                "a step needs frames for its {n} labels, got {} bytes",
                frames.len()
            )));
        }
        let shapes = self.arch.conv_shapes(n);
        self.fit(&shapes);
        self.forward(frames, &shapes, keep, rng);
        let loss = self.losses(labels);
        if loss.total.is_finite() {
            self.backward(labels, &shapes);
        }
        Ok(loss)
    }

    /// Every buffer sized for a batch of these shapes.
    fn fit(&mut self, shapes: &[ConvShape]) {
        let (n, nconv, nhid) = (shapes[0].n, shapes.len(), self.arch.hidden.len());
        // Buffers, grown to this batch (the last batch of an epoch may be smaller).
        let fit = |v: &mut Vec<f32>, len: usize| v.resize(len, 0.0);
        fit(&mut self.x, n * FRAME_BYTES);
        self.acts.resize_with(nconv, Vec::new);
        self.flats.resize_with(nconv, Vec::new);
        self.scratch.resize_with(nconv, ConvScratch::default);
        for (l, s) in shapes.iter().enumerate() {
            fit(&mut self.acts[l], s.y_len());
            fit(&mut self.flats[l], flat_backward_len(s, l > 0));
        }
        for v in [
            &mut self.hid,
            &mut self.masks,
            &mut self.dropped,
            &mut self.dhid,
        ] {
            v.resize_with(nhid, Vec::new);
        }
        for (i, &width) in self.arch.hidden.iter().enumerate() {
            for v in [
                &mut self.hid[i],
                &mut self.masks[i],
                &mut self.dropped[i],
                &mut self.dhid[i],
            ] {
                fit(v, n * width);
            }
        }
        fit(&mut self.dfeat, n * self.features);
        fit(&mut self.pred, n);
    }

    /// The forward pass: activations, dropout masks and predictions.
    fn forward(&mut self, frames: &[u8], shapes: &[ConvShape], keep: f64, rng: &mut ChaCha8Rng) {
        let (n, nconv, nhid) = (shapes[0].n, shapes.len(), self.arch.hidden.len());
        // images_to_tensor's arithmetic, image by image over the pool.
        self.x
            .par_chunks_mut(FRAME_BYTES)
            .zip(frames.par_chunks(FRAME_BYTES))
            .for_each(|(x, f)| {
                for (x, &v) in x.iter_mut().zip(f) {
                    *x = f32::from(v) / 127.5 - 1.0;
                }
            });
        for (l, s) in shapes.iter().enumerate() {
            let (done, rest) = self.acts.split_at_mut(l);
            let input = if l == 0 { &self.x } else { &done[l - 1] };
            conv_forward_into(
                input,
                &self.theta[2 * l],
                &self.theta[2 * l + 1],
                s,
                true,
                &mut rest[0],
            );
        }
        let scale = (1.0 / keep) as f32;
        let mut fan_in = self.features;
        for (i, &width) in self.arch.hidden.iter().enumerate() {
            let p = 2 * (nconv + i);
            let input = dense_input(&self.acts, &self.dropped, i);
            linear_forward_into(
                input,
                &self.theta[p],
                &self.theta[p + 1],
                (n, fan_in, width),
                &mut self.hid[i],
            );
            elu_in_place(&mut self.hid[i]);
            for ((m, d), &h) in self.masks[i]
                .iter_mut()
                .zip(self.dropped[i].iter_mut())
                .zip(&self.hid[i])
            {
                *m = if rng.random::<f64>() < keep {
                    scale
                } else {
                    0.0
                };
                *d = h * *m;
            }
            fan_in = width;
        }
        let po = 2 * (nconv + nhid);
        let last = dense_input(&self.acts, &self.dropped, nhid);
        linear_forward_into(
            last,
            &self.theta[po],
            &self.theta[po + 1],
            (n, fan_in, 1),
            &mut self.pred,
        );
    }

    /// The losses of the last forward pass.
    fn losses(&self, labels: &[f32]) -> StepLoss {
        let n = labels.len();
        let mut sq = 0.0f32;
        for (p, y) in self.pred.iter().zip(labels) {
            sq += (p - y) * (p - y);
        }
        let mse = sq / n as f32;
        let mut total = mse;
        if self.l2 > 0.0 {
            let mut sum = 0.0f32;
            for &i in &self.weights {
                sum += self.theta[i].iter().map(|w| w * w).sum::<f32>();
            }
            total += sum * (0.5 * self.l2);
        }
        let penalty = if self.anchors.is_empty() {
            None
        } else {
            let mut sum = 0.0f32;
            for a in &self.anchors {
                for ((t, f), s) in self.theta.iter().zip(&a.fisher).zip(&a.star) {
                    sum += t
                        .iter()
                        .zip(f)
                        .zip(s)
                        .map(|((t, f), s)| (t - s) * (t - s) * f)
                        .sum::<f32>();
                }
            }
            Some(sum * (0.5 * self.lambda))
        };
        if let Some(p) = penalty {
            total += p;
        }
        StepLoss {
            mse,
            penalty,
            total,
        }
    }

    /// The backward pass after [`FusedTrainer::forward`]: every parameter's gradient,
    /// the penalties' included.
    fn backward(&mut self, labels: &[f32], shapes: &[ConvShape]) {
        let (n, nconv, nhid) = (shapes[0].n, shapes.len(), self.arch.hidden.len());
        let po = 2 * (nconv + nhid);
        let fan_in = self.arch.hidden.last().copied().unwrap_or(self.features);
        // d loss / d prediction, then layer by layer.
        let g: Vec<f32> = self
            .pred
            .iter()
            .zip(labels)
            .map(|(p, y)| 2.0 * (p - y) / n as f32)
            .collect();
        let (gw, rest) = self.grads.split_at_mut(po + 1);
        let last_in = dense_input(&self.acts, &self.dropped, nhid);
        let upstream = if nhid == 0 {
            &mut self.dfeat
        } else {
            &mut self.dhid[nhid - 1]
        };
        linear_backward_into(
            last_in,
            &self.theta[po],
            &g,
            (n, fan_in, 1),
            (&mut gw[po], &mut rest[0]),
            Some(upstream),
        );
        for i in (0..nhid).rev() {
            let width = self.arch.hidden[i];
            let fan = if i == 0 {
                self.features
            } else {
                self.arch.hidden[i - 1]
            };
            let p = 2 * (nconv + i);
            // Through dropout, then the ELU (from its output).
            let (before, this) = self.dhid.split_at_mut(i);
            let d = &mut this[0];
            for (d, &m) in d.iter_mut().zip(&self.masks[i]) {
                *d *= m;
            }
            elu_backward_in_place(&self.hid[i], d);
            let input = dense_input(&self.acts, &self.dropped, i);
            let (gw, gb) = self.grads[p..p + 2].split_at_mut(1);
            let dx = if i == 0 {
                &mut self.dfeat
            } else {
                &mut before[i - 1]
            };
            linear_backward_into(
                input,
                &self.theta[p],
                d,
                (n, fan, width),
                (&mut gw[0], &mut gb[0]),
                Some(dx),
            );
        }
        for l in (0..nconv).rev() {
            let s = &shapes[l];
            // The gradient of conv l's output is the input gradient of the layer above:
            // the features' (dfeat) or conv l + 1's dx, the head of flats[l + 1].
            let (lower, upper) = self.flats.split_at_mut(l + 1);
            let out = &mut lower[l];
            let dy: &mut [f32] = if l == nconv - 1 {
                &mut self.dfeat
            } else {
                &mut upper[0][..s.y_len()]
            };
            elu_backward_in_place(&self.acts[l], dy);
            let input = if l == 0 { &self.x } else { &self.acts[l - 1] };
            conv_backward_into(
                input,
                &self.theta[2 * l],
                dy,
                s,
                l > 0,
                out,
                &mut self.scratch[l],
            );
            let (nx, nw) = (if l > 0 { s.x_len() } else { 0 }, s.w_len());
            self.grads[2 * l].copy_from_slice(&out[nx..nx + nw]);
            self.grads[2 * l + 1].copy_from_slice(&out[nx + nw..]);
        }
        // The penalties' gradients: l2 * w, and lambda * F * (theta - theta*) per anchor.
        if self.l2 > 0.0 {
            for &i in &self.weights {
                for (g, &t) in self.grads[i].iter_mut().zip(&self.theta[i]) {
                    *g += self.l2 * t;
                }
            }
        }
        for a in &self.anchors {
            for (((g, t), f), s) in self
                .grads
                .iter_mut()
                .zip(&self.theta)
                .zip(&a.fisher)
                .zip(&a.star)
            {
                for (((g, &t), &f), &s) in g.iter_mut().zip(t).zip(f).zip(s) {
                    *g += self.lambda * f * (t - s);
                }
            }
        }
    }

    /// The parameters as they are now, into the network's variables.
    pub fn write_back(&self, net: &PilotNet) -> Result<()> {
        for ((_, var), theta) in net.params().iter().zip(&self.theta) {
            var.set(&Tensor::from_slice(theta, var.shape(), var.device())?)?;
        }
        Ok(())
    }
}
