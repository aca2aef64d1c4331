//! The thesis's PilotNet variant (appendix A): four convolutions, three hidden fully
//! connected layers, one output.
//!
//! | layer | shape | output (H x W x C) | parameters |
//! |---|---|---|---|
//! | input | 66x200 RGB, scaled to [-1, 1] (`x / 127.5 - 1`) | 66 x 200 x 3 | |
//! | conv1 | 24 filters 5x5, stride 2, ELU | 31 x 98 x 24 | 1,824 |
//! | conv2 | 36 filters 5x5, stride 2, ELU | 14 x 47 x 36 | 21,636 |
//! | conv3 | 48 filters 5x5, stride 2, ELU | 5 x 22 x 48 | 43,248 |
//! | conv4 | 64 filters 3x3, stride 1, ELU | 3 x 20 x 64 | 27,712 |
//! | fc1 | 3840 -> 100, ELU, dropout (keep 0.8) | 100 | 384,100 |
//! | fc2 | 100 -> 50, ELU, dropout | 50 | 5,050 |
//! | fc3 | 50 -> 10, ELU, dropout | 10 | 510 |
//! | out | 10 -> 1, linear: the steering command | 1 | 11 |
//! | total | | | **484,091** |
//!
//! NVIDIA's PilotNet has five convolutions (the fifth, 64 3x3, gives 1 x 18 x 64 and
//! 252,219 parameters in all); the thesis says its altered version has four, which is
//! what is built here: the first four of NVIDIA's, so the flattened features are 3 x 20 x 64.
//! Images are NHWC; convolution weights are `[out, kh, kw, in]`; dense weights `[out, in]`.
//! Weights are Glorot-uniform and biases zero (TensorFlow's defaults, the thesis's
//! framework), drawn from a seeded stream.

use std::collections::BTreeMap;

use candle_core::{DType, Device, Tensor, Var};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::ops::ConvElu;

/// Input height.
pub const INPUT_H: usize = 66;
/// Input width.
pub const INPUT_W: usize = 200;
/// Input channels.
pub const INPUT_C: usize = 3;
/// Bytes of one input frame.
pub const FRAME_BYTES: usize = INPUT_H * INPUT_W * INPUT_C;

/// The one check that frames of `width` x `height` RGB pixels fit the network (what
/// config loading, datasets and checkpoints call, instead of comparing with 200x66 each).
pub fn check_input_size(width: u32, height: u32) -> std::result::Result<(), String> {
    if (width as usize, height as usize) == (INPUT_W, INPUT_H) {
        Ok(())
    } else {
        Err(format!(
            "frames of {width}x{height} pixels do not fit the policy, which takes {INPUT_W}x{INPUT_H}"
        ))
    }
}

/// One convolution layer: filters, square kernel, stride.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ConvSpec {
    /// Output channels.
    pub filters: usize,
    /// Kernel size.
    pub kernel: usize,
    /// Stride.
    pub stride: usize,
}

/// The network's shape (saved with every checkpoint and checked on load).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Architecture {
    /// Name of the architecture.
    pub name: String,
    /// Convolutions in order.
    pub convs: Vec<ConvSpec>,
    /// Hidden dense layer widths in order.
    pub hidden: Vec<usize>,
    /// Input normalisation, for the record.
    pub normalisation: String,
}

impl Default for Architecture {
    fn default() -> Self {
        let c = |filters, kernel, stride| ConvSpec {
            filters,
            kernel,
            stride,
        };
        Self {
            name: "pilotnet-4conv".into(),
            convs: vec![c(24, 5, 2), c(36, 5, 2), c(48, 5, 2), c(64, 3, 1)],
            hidden: vec![100, 50, 10],
            normalisation: "x / 127.5 - 1 per channel value".into(),
        }
    }
}

/// Limits every architecture is checked against before a network is built from it (a
/// checkpoint's JSON is input like any other): sizes that fit PilotNet-like networks many
/// times over, and none that could overflow or exhaust memory.
pub mod limits {
    /// Most convolution layers.
    pub const MAX_CONVS: usize = 8;
    /// Most filters in one convolution.
    pub const MAX_FILTERS: usize = 1024;
    /// Largest kernel side.
    pub const MAX_KERNEL: usize = 15;
    /// Largest stride.
    pub const MAX_STRIDE: usize = 8;
    /// Most hidden dense layers.
    pub const MAX_HIDDEN_LAYERS: usize = 8;
    /// Widest hidden dense layer.
    pub const MAX_WIDTH: usize = 16_384;
    /// Most parameters in all (PilotNet has 484,091).
    pub const MAX_PARAMETERS: usize = 50_000_000;
    /// Longest name or normalisation text, characters.
    pub const MAX_TEXT_CHARS: usize = 1_000;
}

impl Architecture {
    /// The convolutions' shapes for a batch of `n` images, each layer's input the
    /// output of the one before it (the first's the camera input).
    pub fn conv_shapes(&self, n: usize) -> Vec<crate::kernels::ConvShape> {
        let (mut h, mut w, mut c) = (INPUT_H, INPUT_W, INPUT_C);
        self.convs
            .iter()
            .map(|spec| {
                let s = crate::kernels::ConvShape {
                    n,
                    h,
                    w,
                    c,
                    k: spec.filters,
                    kh: spec.kernel,
                    kw: spec.kernel,
                    stride: spec.stride,
                };
                (h, w, c) = (s.oh(), s.ow(), s.k);
                s
            })
            .collect()
    }

    /// Checks every size against [`limits`] and that each convolution fits the image
    /// left by the ones before it; errors name the field (`convs[2].kernel`) and the limit.
    pub fn validate(&self) -> Result<()> {
        use limits::*;
        let bad = |field: String, reason: String| {
            Err(crate::error::PolicyError::Invalid {
                field: format!("architecture.{field}"),
                reason,
            })
        };
        for (field, text) in [("name", &self.name), ("normalisation", &self.normalisation)] {
            let n = text.chars().count();
            if n > MAX_TEXT_CHARS {
                return bad(
                    field.into(),
                    format!("{n} characters are above the limit of {MAX_TEXT_CHARS}"),
                );
            }
        }
        if self.convs.is_empty() || self.convs.len() > MAX_CONVS {
            return bad(
                "convs".into(),
                format!(
                    "{} layers is outside the limits 1..={MAX_CONVS}",
                    self.convs.len()
                ),
            );
        }
        if self.hidden.len() > MAX_HIDDEN_LAYERS {
            return bad(
                "hidden".into(),
                format!(
                    "{} layers is above the limit of {MAX_HIDDEN_LAYERS}",
                    self.hidden.len()
                ),
            );
        }
        let (mut h, mut w) = (INPUT_H, INPUT_W);
        for (i, s) in self.convs.iter().enumerate() {
            for (what, v, max) in [
                ("filters", s.filters, MAX_FILTERS),
                ("kernel", s.kernel, MAX_KERNEL),
                ("stride", s.stride, MAX_STRIDE),
            ] {
                if !(1..=max).contains(&v) {
                    return bad(
                        format!("convs[{i}].{what}"),
                        format!("{v} is outside the limits 1..={max}"),
                    );
                }
            }
            if s.kernel > h || s.kernel > w {
                return bad(
                    format!("convs[{i}].kernel"),
                    format!(
                        "{} does not fit the {h}x{w} image left by the layers before",
                        s.kernel
                    ),
                );
            }
            h = (h - s.kernel) / s.stride + 1;
            w = (w - s.kernel) / s.stride + 1;
        }
        for (i, &n) in self.hidden.iter().enumerate() {
            if !(1..=MAX_WIDTH).contains(&n) {
                return bad(
                    format!("hidden[{i}]"),
                    format!("{n} is outside the limits 1..={MAX_WIDTH}"),
                );
            }
        }
        // Every factor is bounded above, so this product cannot overflow a u64.
        let count: u64 = self
            .parameters()
            .iter()
            .map(|(_, s)| s.iter().map(|&d| d as u64).product::<u64>())
            .sum();
        if count > MAX_PARAMETERS as u64 {
            return bad(
                "parameters".into(),
                format!("{count} is above the limit of {MAX_PARAMETERS}"),
            );
        }
        Ok(())
    }

    /// (height, width, channels) after the convolutions.
    pub fn conv_output(&self) -> (usize, usize, usize) {
        let (mut h, mut w, mut c) = (INPUT_H, INPUT_W, INPUT_C);
        for s in &self.convs {
            h = (h - s.kernel) / s.stride + 1;
            w = (w - s.kernel) / s.stride + 1;
            c = s.filters;
        }
        (h, w, c)
    }

    /// Parameter names and shapes, in a stable order.
    pub fn parameters(&self) -> Vec<(String, Vec<usize>)> {
        let mut out = Vec::new();
        let mut c = INPUT_C;
        for (i, s) in self.convs.iter().enumerate() {
            out.push((
                format!("conv{}.weight", i + 1),
                vec![s.filters, s.kernel, s.kernel, c],
            ));
            out.push((format!("conv{}.bias", i + 1), vec![s.filters]));
            c = s.filters;
        }
        let (h, w, c) = self.conv_output();
        let mut fan_in = h * w * c;
        for (i, &n) in self.hidden.iter().enumerate() {
            out.push((format!("fc{}.weight", i + 1), vec![n, fan_in]));
            out.push((format!("fc{}.bias", i + 1), vec![n]));
            fan_in = n;
        }
        out.push(("out.weight".into(), vec![1, fan_in]));
        out.push(("out.bias".into(), vec![1]));
        out
    }

    /// Number of parameters.
    pub fn parameter_count(&self) -> usize {
        self.parameters()
            .iter()
            .map(|(_, s)| s.iter().product::<usize>())
            .sum()
    }
}

/// The network: named parameters in a fixed order.
#[derive(Debug)]
pub struct PilotNet {
    arch: Architecture,
    device: Device,
    params: Vec<(String, Var)>,
}

/// Dropout during training: the probability of keeping a unit and the stream masks come from.
pub struct Dropout<'a> {
    /// Keep probability (the thesis's 0.8).
    pub keep: f64,
    /// Seeded stream.
    pub rng: &'a mut ChaCha8Rng,
}

impl PilotNet {
    /// A freshly initialised network (Glorot-uniform weights from `seed`, zero biases).
    pub fn new(arch: Architecture, seed: u64, device: &Device) -> Result<Self> {
        arch.validate()?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut params = Vec::new();
        for (name, shape) in arch.parameters() {
            let n: usize = shape.iter().product();
            let data: Vec<f32> = if name.ends_with(".bias") {
                vec![0.0; n]
            } else {
                // Convolutions [out, kh, kw, in]: fans scale with the receptive field.
                let (fan_in, fan_out) = if shape.len() == 4 {
                    let field = shape[1] * shape[2];
                    (field * shape[3], field * shape[0])
                } else {
                    (shape[1], shape[0])
                };
                let limit = (6.0 / (fan_in + fan_out) as f64).sqrt();
                (0..n)
                    .map(|_| rng.random_range(-limit..limit) as f32)
                    .collect()
            };
            let t = Tensor::from_vec(data, shape.as_slice(), device)?;
            params.push((name, Var::from_tensor(&t)?));
        }
        Ok(Self {
            arch,
            device: device.clone(),
            params,
        })
    }

    /// The architecture.
    pub fn architecture(&self) -> &Architecture {
        &self.arch
    }

    /// The device.
    pub fn device(&self) -> &Device {
        &self.device
    }

    /// Named parameters, in architecture order.
    pub fn params(&self) -> &[(String, Var)] {
        &self.params
    }

    /// The parameter called `name`.
    pub fn param(&self, name: &str) -> Option<&Var> {
        self.params.iter().find(|(n, _)| n == name).map(|(_, v)| v)
    }

    /// All trainable variables.
    pub fn vars(&self) -> Vec<Var> {
        self.params.iter().map(|(_, v)| v.clone()).collect()
    }

    /// Snapshot of every parameter: deep copies (`Var::set` updates storage in place,
    /// so a view would follow the parameters) cut from the graph (`copy` alone records a
    /// backprop edge to the variable, which would cancel an EWC penalty's gradient).
    pub fn snapshot(&self) -> Result<BTreeMap<String, Tensor>> {
        self.params
            .iter()
            .map(|(n, v)| Ok((n.clone(), v.as_tensor().copy()?.detach())))
            .collect()
    }

    /// Overwrites every parameter from `values` (names and shapes must match).
    pub fn assign(&self, values: &BTreeMap<String, Tensor>) -> Result<()> {
        for (n, v) in &self.params {
            let t = values.get(n).ok_or_else(|| {
                crate::error::PolicyError::Shape(format!("missing parameter {n}"))
            })?;
            if t.dims() != v.dims() {
                return Err(crate::error::PolicyError::Shape(format!(
                    "{n}: shape {:?}, the model has {:?}",
                    t.dims(),
                    v.dims()
                )));
            }
            v.set(&t.to_dtype(DType::F32)?.to_device(&self.device)?)?;
        }
        Ok(())
    }

    fn p(&self, name: &str) -> &Tensor {
        self.param(name)
            .expect("architecture parameter")
            .as_tensor()
    }

    /// Steering for a batch of normalised NHWC images `[N, 66, 200, 3]`; `[N]` out.
    /// With `dropout`, masks are drawn for the hidden dense layers (training mode).
    pub fn forward(&self, x: &Tensor, dropout: Option<Dropout<'_>>) -> Result<Tensor> {
        self.head(&self.features(x)?, dropout)
    }

    /// The convolutions: `[N, 66, 200, 3]` to the flattened features `[N, F]`.
    fn features(&self, x: &Tensor) -> Result<Tensor> {
        let mut h = x.clone();
        for (i, s) in self.arch.convs.iter().enumerate() {
            let (w, b) = (
                self.p(&format!("conv{}.weight", i + 1)),
                self.p(&format!("conv{}.bias", i + 1)),
            );
            h = if self.device.is_cpu() {
                h.apply_op3(
                    w,
                    b,
                    ConvElu {
                        stride: s.stride,
                        elu: true,
                        need_dx: i > 0,
                    },
                )?
            } else {
                stock_conv_elu(&h, w, b, s.stride)?
            };
        }
        let n = h.dims()[0];
        Ok(h.reshape((n, ()))?)
    }

    /// The dense layers and the output: `[N, F]` to `[N]`.
    fn head(&self, features: &Tensor, mut dropout: Option<Dropout<'_>>) -> Result<Tensor> {
        let mut h = features.clone();
        let n = h.dims()[0];
        for i in 0..self.arch.hidden.len() {
            let (w, b) = (
                self.p(&format!("fc{}.weight", i + 1)),
                self.p(&format!("fc{}.bias", i + 1)),
            );
            h = h.matmul(&w.t()?)?.broadcast_add(b)?.elu(1.0)?;
            if let Some(d) = dropout.as_mut() {
                let width = h.dims()[1];
                let scale = (1.0 / d.keep) as f32;
                let mask: Vec<f32> = (0..n * width)
                    .map(|_| {
                        if d.rng.random::<f64>() < d.keep {
                            scale
                        } else {
                            0.0
                        }
                    })
                    .collect();
                h = h.mul(&Tensor::from_vec(mask, (n, width), &self.device)?)?;
            }
        }
        let out = h
            .matmul(&self.p("out.weight").t()?)?
            .broadcast_add(self.p("out.bias"))?;
        Ok(out.reshape(n)?)
    }

    /// Inference on raw frames as one batched forward pass: faster than [`PilotNet::predict`]
    /// for many frames, but a frame's output may differ from its `predict` output in the
    /// last bits, by how the batch blocks the dense layers' products. For fixed batchings
    /// whose numbers are reported, not driven on (validation MSE in chunks of 100).
    pub fn predict_batch(&self, frames: &[u8]) -> Result<Vec<f32>> {
        let x = images_to_tensor(frames, &self.device)?;
        Ok(self.forward(&x, None)?.to_vec1::<f32>()?)
    }

    /// Inference on raw frames (`n * 66 * 200 * 3` RGB bytes). On the CPU each frame's
    /// output is bit-identical whatever batch it comes in (alone, or with the other runs
    /// of an evaluation round): the convolutions work image by image, and the dense
    /// layers run one row at a time, because a batched matrix product blocks its
    /// reductions by the batch size, which moves the last bits.
    ///
    /// On the CPU the frames go through the `infer` module (buffers kept per thread, no
    /// tensors), which gives candle's forward pass on each frame alone to the bit. A
    /// batch's frames spread over the caller's rayon pool; a single frame called from a
    /// worker of a pool with more than one thread has its largest convolutions split in
    /// two halves that an idle worker may take (the same bits).
    pub fn predict(&self, frames: &[u8]) -> Result<Vec<f32>> {
        check_frames(frames)?;
        if self.device.is_cpu() {
            return crate::infer::predict_cpu(self, frames);
        }
        let x = images_to_tensor(frames, &self.device)?;
        Ok(self.forward(&x, None)?.to_vec1::<f32>()?)
    }
}

/// The stock candle path for non-CPU devices: NCHW conv2d, ELU. candle's strided conv
/// backward mis-sizes its output when `(H - k) % s != (W - k) % s`; narrowing away the
/// rows and columns the kernel never reads (an identical result) avoids it.
fn stock_conv_elu(x: &Tensor, w: &Tensor, b: &Tensor, stride: usize) -> Result<Tensor> {
    let (_, h, wd, _) = x.dims4()?;
    let k = w.dims()[1];
    let used = |n: usize| (n - k) / stride * stride + k;
    let x = x.narrow(1, 0, used(h))?.narrow(2, 0, used(wd))?;
    let xc = x.permute((0, 3, 1, 2))?.contiguous()?;
    let wc = w.permute((0, 3, 1, 2))?.contiguous()?;
    let y = xc.conv2d(&wc, 0, stride, 1, 1)?;
    let y = y.broadcast_add(&b.reshape((1, (), 1, 1))?)?.elu(1.0)?;
    Ok(y.permute((0, 2, 3, 1))?.contiguous()?)
}

/// `frames` is one or more whole `66x200` RGB frames.
fn check_frames(frames: &[u8]) -> Result<()> {
    if frames.is_empty() || !frames.len().is_multiple_of(FRAME_BYTES) {
        return Err(crate::error::PolicyError::Shape(format!(
            "{} bytes is not a whole number of {INPUT_H}x{INPUT_W} RGB frames",
            frames.len()
        )));
    }
    Ok(())
}

/// Raw RGB frames to the normalised input tensor `[N, 66, 200, 3]`.
pub fn images_to_tensor(frames: &[u8], device: &Device) -> Result<Tensor> {
    check_frames(frames)?;
    let n = frames.len() / FRAME_BYTES;
    let data: Vec<f32> = frames.iter().map(|&v| f32::from(v) / 127.5 - 1.0).collect();
    Ok(Tensor::from_vec(
        data,
        (n, INPUT_H, INPUT_W, INPUT_C),
        device,
    )?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parameter_count_is_documented() {
        let a = Architecture::default();
        assert_eq!(a.conv_output(), (3, 20, 64));
        assert_eq!(a.parameter_count(), 484_091);
    }
}
