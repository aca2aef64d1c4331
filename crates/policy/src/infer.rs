//! Inference on the CPU without candle's per-op tensors: each frame goes through the
//! network in buffers kept by the thread (the normalised input, every layer's output,
//! the im2col scratch), reading the weights in place from the model's variables.
//!
//! It is candle's CPU forward pass ([`PilotNet::forward`] without dropout) to the bit,
//! frame by frame: the same normalisation, the same convolution kernels, the dense
//! layers' products by the same gemm call with the bias added after it, and candle's
//! ELU (`exp(v) - 1` below zero) on them. So a frame's output does not depend on the
//! batch it comes in, and switching to it moved no result.

use std::cell::RefCell;

use candle_core::{CpuStorage, Storage, StorageRef, Tensor};
use rayon::prelude::*;

use crate::error::{PolicyError, Result};
use crate::kernels::{ConvShape, ForwardFilters, conv_forward_image, linear_forward_then_bias};
use crate::model::{FRAME_BYTES, PilotNet};

/// One thread's buffers, grown to the largest network it has run.
#[derive(Default)]
struct Scratch {
    x: Vec<f32>,
    acts: Vec<Vec<f32>>,
    cols: Vec<f32>,
    hid: Vec<Vec<f32>>,
}

thread_local! {
    static SCRATCH: RefCell<Scratch> = RefCell::new(Scratch::default());
}

/// A CPU float32 tensor's values, read in place.
fn values<'a>(
    guard: &'a (StorageRef<'a>, &'a candle_core::Layout),
    name: &str,
) -> Result<&'a [f32]> {
    let (storage, layout) = guard;
    let Storage::Cpu(CpuStorage::F32(v)) = &**storage else {
        return Err(PolicyError::Shape(format!(
            "{name}: inference on the CPU needs float32 CPU weights"
        )));
    };
    let Some((a, b)) = layout.contiguous_offsets() else {
        return Err(PolicyError::Shape(format!(
            "{name}: weights are not contiguous"
        )));
    };
    Ok(&v[a..b])
}

/// The network's steering for each of `frames` (raw RGB, `n * FRAME_BYTES` bytes), the
/// frames spread over the caller's rayon pool; the same values as candle's CPU forward
/// pass on each frame alone.
pub(crate) fn predict_cpu(net: &PilotNet, frames: &[u8]) -> Result<Vec<f32>> {
    let arch = net.architecture();
    let names: Vec<String> = (1..=arch.convs.len())
        .flat_map(|i| [format!("conv{i}.weight"), format!("conv{i}.bias")])
        .chain(
            (1..=arch.hidden.len()).flat_map(|i| [format!("fc{i}.weight"), format!("fc{i}.bias")]),
        )
        .chain(["out.weight".to_string(), "out.bias".to_string()])
        .collect();
    let tensors: Vec<&Tensor> = names
        .iter()
        .map(|n| {
            net.param(n)
                .map(|v| v.as_tensor())
                .ok_or_else(|| PolicyError::Shape(format!("the network has no parameter {n}")))
        })
        .collect::<Result<_>>()?;
    let guards: Vec<_> = tensors.iter().map(|t| t.storage_and_layout()).collect();
    let p: Vec<&[f32]> = guards
        .iter()
        .zip(&names)
        .map(|(g, n)| values(g, n))
        .collect::<Result<_>>()?;
    let shapes = arch.conv_shapes(1);
    let (h, w, c) = arch.conv_output();
    let features = h * w * c;
    // Once per call: the direct kernel's filters are a transposed copy, shared by the
    // call's frames (which the plan weighs).
    let count = frames.len() / FRAME_BYTES;
    let filters: Vec<ForwardFilters<'_>> = shapes
        .iter()
        .enumerate()
        .map(|(l, s)| ForwardFilters::new(p[2 * l], &ConvShape { n: count, ..*s }))
        .collect();
    let frame = |img: &[u8]| -> f32 {
        SCRATCH.with(|cell| {
            let mut guard = cell.borrow_mut();
            let Scratch { x, acts, cols, hid } = &mut *guard;
            x.clear();
            x.extend(img.iter().map(|&v| f32::from(v) / 127.5 - 1.0));
            acts.resize_with(shapes.len(), Vec::new);
            for (l, s) in shapes.iter().enumerate() {
                let (done, rest) = acts.split_at_mut(l);
                let y = &mut rest[0];
                y.resize(s.y_len(), 0.0);
                let input: &[f32] = if l == 0 { x } else { &done[l - 1] };
                conv_forward_image(input, &filters[l], p[2 * l + 1], s, true, y, cols);
            }
            let features_out: &[f32] = acts.last().map_or(&x[..], |a| &a[..]);
            let base = 2 * shapes.len();
            hid.resize_with(arch.hidden.len(), Vec::new);
            for (i, &out) in arch.hidden.iter().enumerate() {
                let (done, rest) = hid.split_at_mut(i);
                let (input, width) = match i {
                    0 => (features_out, features),
                    _ => (&done[i - 1][..], arch.hidden[i - 1]),
                };
                let y = &mut rest[0];
                y.resize(out, 0.0);
                let (wt, bias) = (p[base + 2 * i], p[base + 2 * i + 1]);
                linear_forward_then_bias(input, wt, bias, (1, width, out), y);
                for v in y.iter_mut() {
                    // candle's ELU, not the convolutions' (`exp(v) - 1`, no expm1).
                    if !v.is_sign_positive() {
                        *v = (v.exp() - 1.0) * 1.0;
                    }
                }
            }
            let (input, width) = match arch.hidden.len() {
                0 => (features_out, features),
                h => (&hid[h - 1][..], arch.hidden[h - 1]),
            };
            let last = base + 2 * arch.hidden.len();
            let mut y = [0.0f32];
            linear_forward_then_bias(input, p[last], p[last + 1], (1, width, 1), &mut y);
            y[0]
        })
    };
    Ok(if frames.len() == FRAME_BYTES {
        vec![frame(frames)]
    } else {
        frames.par_chunks(FRAME_BYTES).map(frame).collect()
    })
}
