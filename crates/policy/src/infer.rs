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

use crate::direct;
use crate::elu::elu_in_place;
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
    let split = splits(frames.len());
    let frame = |img: &[u8]| -> f32 {
        // The buffers are taken out of the thread's slot for the frame and put back
        // after it: a thread that waits in a split convolution's join may run another
        // frame meanwhile (rayon steals work while it waits), which then grows its own.
        let mut scratch = SCRATCH.with(|cell| std::mem::take(&mut *cell.borrow_mut()));
        let y = {
            let Scratch { x, acts, cols, hid } = &mut scratch;
            x.clear();
            x.extend(img.iter().map(|&v| f32::from(v) / 127.5 - 1.0));
            acts.resize_with(shapes.len(), Vec::new);
            for (l, s) in shapes.iter().enumerate() {
                let (done, rest) = acts.split_at_mut(l);
                let y = &mut rest[0];
                y.resize(s.y_len(), 0.0);
                let input: &[f32] = if l == 0 { x } else { &done[l - 1] };
                if split {
                    conv_forward_image_halves(input, &filters[l], p[2 * l + 1], s, y, cols);
                } else {
                    conv_forward_image(input, &filters[l], p[2 * l + 1], s, true, y, cols);
                }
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
        };
        SCRATCH.with(|cell| *cell.borrow_mut() = scratch);
        y
    };
    Ok(if frames.len() == FRAME_BYTES {
        vec![frame(frames)]
    } else {
        frames.par_chunks(FRAME_BYTES).map(frame).collect()
    })
}

/// One frame's convolution and ELU (`y = elu(b + conv(x, w))`), its output rows in two
/// halves under `rayon::join`, where the layer runs on the direct kernel: a thread of
/// the pool with nothing to do takes the second half. That happens at the end of an
/// evaluation round, when the last run drives alone (9 runs on 2 cores: about a tenth
/// of the round's thread time was idle); while every thread has a run, nobody steals
/// and the calling thread does both halves itself, one after the other.
///
/// The same bits as [`conv_forward_image`]: output rows `r0..r1` are the convolution of
/// input rows `r0 s..(r1 - 1) s + kh` with the same filters, and the direct kernel
/// computes each output alone, with the filters' block length (the whole shape's); the
/// ELU is per value.
fn conv_forward_image_halves(
    x_img: &[f32],
    filters: &ForwardFilters<'_>,
    b: &[f32],
    s: &ConvShape,
    y_img: &mut [f32],
    cols: &mut Vec<f32>,
) {
    let (ForwardFilters::Direct(f), Some([top, bottom])) = (filters, row_halves(s)) else {
        return conv_forward_image(x_img, filters, b, s, true, y_img, cols);
    };
    let x_top = &x_img[top.x_start..][..top.shape.x_len()];
    let x_bottom = &x_img[bottom.x_start..][..bottom.shape.x_len()];
    let (y_top, y_bottom) = y_img.split_at_mut(bottom.y_start);
    let half = |x: &[f32], shape: &ConvShape, y: &mut [f32]| {
        direct::conv_forward_image(x, f, b, shape, y);
        elu_in_place(y);
    };
    rayon::join(
        || half(x_top, &top.shape, y_top),
        || half(x_bottom, &bottom.shape, y_bottom),
    );
}

/// Whether `predict` splits a call of `frames` bytes: one frame, on a worker of a pool
/// with more than one thread (outside a pool, `rayon::join` would hand each half to the
/// global pool's threads and wait for them).
fn splits(frames: usize) -> bool {
    frames == FRAME_BYTES
        && rayon::current_thread_index().is_some()
        && rayon::current_num_threads() > 1
}

/// One half of a split convolution: the shape of its input rows, where they start in
/// the image and where its outputs start in the image's output.
struct Half {
    shape: ConvShape,
    x_start: usize,
    y_start: usize,
}

/// Output rows `0..oh / 2` and `oh / 2..oh` of one image of `s`, as convolutions of their
/// own input rows (`r0 s..(r1 - 1) s + kh`); `None` below four output rows.
fn row_halves(s: &ConvShape) -> Option<[Half; 2]> {
    let oh = s.oh();
    if s.n != 1 || oh < 4 {
        return None;
    }
    let half = |r0: usize, r1: usize| Half {
        shape: ConvShape {
            h: (r1 - r0 - 1) * s.stride + s.kh,
            ..*s
        },
        x_start: r0 * s.stride * s.w * s.c,
        y_start: r0 * s.ow() * s.k,
    };
    Some([half(0, oh / 2), half(oh / 2, oh)])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Architecture;

    fn values(n: usize, seed: u32) -> Vec<f32> {
        (0..n)
            .map(|i| {
                let v = (i as u32).wrapping_mul(2_654_435_761).wrapping_add(seed);
                (v >> 8) as f32 / (1u32 << 24) as f32 - 0.5
            })
            .collect()
    }

    /// Split in halves or whole, on one thread or two (where the idle one takes the
    /// second half), a layer's outputs are the same bits: for PilotNet's layers (conv3
    /// and conv4 take gemm one frame at a time, so they are not split) and for shapes
    /// with odd and few output rows.
    #[test]
    fn a_split_convolution_gives_the_whole_ones_bits() {
        let mut shapes = Architecture::default().conv_shapes(1);
        // Four output rows (the fewest that split), 41 columns.
        shapes.push(ConvShape {
            n: 1,
            h: 9,
            w: 84,
            c: 5,
            k: 20,
            kh: 3,
            kw: 3,
            stride: 2,
        });
        // Seven output rows: halves of three and four.
        shapes.push(ConvShape {
            n: 1,
            h: 9,
            w: 30,
            c: 4,
            k: 16,
            kh: 3,
            kw: 5,
            stride: 1,
        });
        let (mut direct_layers, mut split_layers) = (0, 0);
        for (i, s) in shapes.iter().enumerate() {
            let x = values(s.x_len(), i as u32);
            let w: Vec<f32> = values(s.w_len(), 77 + i as u32)
                .iter()
                .map(|v| v * 0.2)
                .collect();
            let b = values(s.k, 5 + i as u32);
            let filters = ForwardFilters::new(&w, &ConvShape { n: 1, ..*s });
            direct_layers += usize::from(matches!(filters, ForwardFilters::Direct(_)));
            let mut whole = vec![0.0; s.y_len()];
            conv_forward_image(&x, &filters, &b, s, true, &mut whole, &mut Vec::new());
            let bits = |v: &[f32]| v.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            // The halves cover the output rows, and each alone gives its rows' bits.
            if let (ForwardFilters::Direct(f), Some([top, bottom])) = (&filters, row_halves(s)) {
                split_layers += 1;
                assert_eq!(top.shape.oh() + bottom.shape.oh(), s.oh(), "{s:?}");
                assert_eq!((top.x_start, top.y_start), (0, 0));
                for h in [&top, &bottom] {
                    let mut y = vec![0.0; h.shape.y_len()];
                    let x = &x[h.x_start..][..h.shape.x_len()];
                    direct::conv_forward_image(x, f, &b, &h.shape, &mut y);
                    elu_in_place(&mut y);
                    assert_eq!(bits(&y), bits(&whole[h.y_start..][..y.len()]), "{s:?}");
                }
            }
            for threads in [1, 2] {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap();
                let mut halves = vec![0.0; s.y_len()];
                pool.install(|| {
                    conv_forward_image_halves(&x, &filters, &b, s, &mut halves, &mut Vec::new());
                });
                assert_eq!(bits(&halves), bits(&whole), "{s:?} on {threads} thread(s)");
            }
        }
        if crate::direct::cpu_has_avx2_fma() {
            // conv1, conv2 and the two made-up shapes take the direct kernel and split.
            assert!(
                direct_layers >= 4 && split_layers == direct_layers,
                "{direct_layers} layers on the direct kernel, {split_layers} split"
            );
        }
    }

    /// A lone frame is split on a worker of a pool of two, and nowhere else: not in a
    /// pool of one, not outside a pool, not in a batch.
    #[test]
    fn only_a_lone_frame_on_a_pool_with_a_spare_thread_is_split() {
        let pool = |n| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .unwrap()
        };
        assert!(pool(2).install(|| splits(FRAME_BYTES)));
        assert!(!pool(2).install(|| splits(2 * FRAME_BYTES)));
        assert!(!pool(1).install(|| splits(FRAME_BYTES)));
        assert!(!splits(FRAME_BYTES));
        let below = ConvShape {
            n: 1,
            h: 7,
            w: 40,
            c: 3,
            k: 16,
            kh: 3,
            kw: 3,
            stride: 2,
        };
        assert_eq!(below.oh(), 3);
        assert!(row_halves(&below).is_none());
    }
}
