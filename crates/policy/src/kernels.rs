//! CPU kernels: NHWC convolution as im2col + one gemm, with bias and ELU fused, and its
//! two backward products (weights, inputs) as gemms too. The forward product takes the
//! direct kernel ([`crate::direct`]) where that gives the same bits faster
//! ([`ForwardFilters`]).
//!
//! Layouts: input `x` is `[N, H, W, C]`, weights `w` are `[K, kh, kw, C]` (one row of
//! `kdim = kh * kw * C` per output channel), output `y` is `[N, OH, OW, K]`, all row-major
//! and contiguous. No padding ("valid" convolution), square stride `s`. Work is split over
//! images with rayon and each gemm runs single-threaded, so results do not depend on the
//! thread count: every output element is reduced in the same order.

use rayon::prelude::*;

pub use crate::elu::{elu_backward, elu_backward_in_place, elu_in_place};
use crate::scratch::with_scratch;
use crate::{dgrad, direct, wgrad};

/// Shape of one convolution.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConvShape {
    /// Batch size.
    pub n: usize,
    /// Input height.
    pub h: usize,
    /// Input width.
    pub w: usize,
    /// Input channels.
    pub c: usize,
    /// Output channels.
    pub k: usize,
    /// Kernel height.
    pub kh: usize,
    /// Kernel width.
    pub kw: usize,
    /// Stride.
    pub stride: usize,
}

impl ConvShape {
    /// Output height.
    pub fn oh(&self) -> usize {
        (self.h - self.kh) / self.stride + 1
    }
    /// Output width.
    pub fn ow(&self) -> usize {
        (self.w - self.kw) / self.stride + 1
    }
    /// Length of one im2col row.
    pub fn kdim(&self) -> usize {
        self.kh * self.kw * self.c
    }
    /// Output positions per image.
    pub fn positions(&self) -> usize {
        self.oh() * self.ow()
    }
    /// Elements of the input.
    pub fn x_len(&self) -> usize {
        self.n * self.h * self.w * self.c
    }
    /// Elements of the output.
    pub fn y_len(&self) -> usize {
        self.n * self.positions() * self.k
    }
    /// Elements of the weights.
    pub fn w_len(&self) -> usize {
        self.k * self.kdim()
    }
}

/// `dst[m x n] (+)= lhs[m x k] * rhs[k x n]` with explicit row and column strides.
#[expect(
    unsafe_code,
    clippy::too_many_arguments,
    reason = "the gemm crate's entry point is unsafe and takes every stride"
)]
fn gemm(
    (m, n, k): (usize, usize, usize),
    dst: &mut [f32],
    (dst_rs, dst_cs): (usize, usize),
    lhs: &[f32],
    (lhs_rs, lhs_cs): (usize, usize),
    rhs: &[f32],
    (rhs_rs, rhs_cs): (usize, usize),
    accumulate: bool,
) {
    if m == 0 || n == 0 {
        return;
    }
    let last = |rows: usize, cols: usize, rs: usize, cs: usize| (rows - 1) * rs + (cols - 1) * cs;
    assert!(
        last(m, n, dst_rs, dst_cs) < dst.len(),
        "gemm: dst too small"
    );
    if k > 0 {
        assert!(
            last(m, k, lhs_rs, lhs_cs) < lhs.len(),
            "gemm: lhs too small"
        );
        assert!(
            last(k, n, rhs_rs, rhs_cs) < rhs.len(),
            "gemm: rhs too small"
        );
    }
    // SAFETY: the asserts above keep every index the strides can reach inside the slices;
    // `dst` is uniquely borrowed and does not alias `lhs` or `rhs` (distinct borrows).
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            dst_cs as isize,
            dst_rs as isize,
            accumulate,
            lhs.as_ptr(),
            lhs_cs as isize,
            lhs_rs as isize,
            rhs.as_ptr(),
            rhs_cs as isize,
            rhs_rs as isize,
            1.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

/// Matrix product for dense layers: `y[m x n] = x[m x k] * w^T` with `w` as `[n x k]`,
/// plus `bias[n]` on every row.
pub fn linear_forward(
    x: &[f32],
    w: &[f32],
    bias: &[f32],
    (m, k, n): (usize, usize, usize),
) -> Vec<f32> {
    let mut y = vec![0.0; m * n];
    linear_forward_into(x, w, bias, (m, k, n), &mut y);
    y
}

/// [`linear_forward`] into `y[m x n]` (its old values are overwritten).
pub fn linear_forward_into(
    x: &[f32],
    w: &[f32],
    bias: &[f32],
    (m, k, n): (usize, usize, usize),
    y: &mut [f32],
) {
    assert_eq!(y.len(), m * n);
    for row in y.chunks_exact_mut(n) {
        row.copy_from_slice(bias);
    }
    gemm((m, n, k), y, (n, 1), x, (k, 1), w, (1, k), true);
}

/// The two gradients of a dense layer `y = x w^T + b` given `dy[m x n]`: `dw[n x k] =
/// dy^T x` and `db[n]`, the column sums of `dy` in row order (both overwritten), and,
/// when `dx` is given, `dx[m x k] = dy w` (overwritten).
pub fn linear_backward_into(
    x: &[f32],
    w: &[f32],
    dy: &[f32],
    (m, k, n): (usize, usize, usize),
    (dw, db): (&mut [f32], &mut [f32]),
    dx: Option<&mut [f32]>,
) {
    assert_eq!((x.len(), w.len(), dy.len()), (m * k, n * k, m * n));
    assert_eq!((dw.len(), db.len()), (n * k, n));
    gemm((n, k, m), dw, (k, 1), dy, (1, n), x, (k, 1), false);
    db.fill(0.0);
    for row in dy.chunks_exact(n) {
        for (a, v) in db.iter_mut().zip(row) {
            *a += v;
        }
    }
    if let Some(dx) = dx {
        assert_eq!(dx.len(), m * k);
        gemm((m, k, n), dx, (k, 1), dy, (n, 1), w, (k, 1), false);
    }
}

fn im2col_image(x_img: &[f32], s: &ConvShape, cols: &mut [f32]) {
    let (ow, kdim, run) = (s.ow(), s.kdim(), s.kw * s.c);
    for oy in 0..s.oh() {
        for ox in 0..ow {
            let row = &mut cols[(oy * ow + ox) * kdim..][..kdim];
            for ky in 0..s.kh {
                let iy = oy * s.stride + ky;
                let src = (iy * s.w + ox * s.stride) * s.c;
                row[ky * run..(ky + 1) * run].copy_from_slice(&x_img[src..src + run]);
            }
        }
    }
}

/// Forward: `y = elu(conv(x, w) + b)` (or without ELU when `act` is false).
pub fn conv_forward(x: &[f32], w: &[f32], b: &[f32], s: &ConvShape, act: bool) -> Vec<f32> {
    let mut y = vec![0.0f32; s.y_len()];
    conv_forward_into(x, w, b, s, act, &mut y);
    y
}

/// [`conv_forward`] into `y` of [`ConvShape::y_len`] (its old values are overwritten).
pub fn conv_forward_into(x: &[f32], w: &[f32], b: &[f32], s: &ConvShape, act: bool, y: &mut [f32]) {
    assert_eq!(x.len(), s.x_len());
    assert_eq!(y.len(), s.y_len());
    let (p, k) = (s.positions(), s.k);
    let img_in = s.h * s.w * s.c;
    let filters = ForwardFilters::new(w, s);
    y.par_chunks_mut(p * k)
        .zip(x.par_chunks(img_in))
        .for_each(|(y_img, x_img)| {
            with_scratch(|cols| conv_forward_image(x_img, &filters, b, s, act, y_img, cols));
        });
}

/// A convolution's filters as its forward product reads them: laid out for the direct
/// kernel ([`crate::direct`]) where it reproduces gemm for the shape on this machine,
/// as they are for im2col and gemm otherwise. Made once per batch, not per image.
#[derive(Debug)]
pub enum ForwardFilters<'a> {
    /// `[k][kdim]`, for im2col + gemm.
    Gemm(&'a [f32]),
    /// Transposed for [`direct::conv_forward_image`].
    Direct(direct::Filters),
}

impl<'a> ForwardFilters<'a> {
    /// The filters `w` (`[k][kdim]`) of a layer of shape `s`.
    pub fn new(w: &'a [f32], s: &ConvShape) -> Self {
        assert_eq!(w.len(), s.w_len());
        match direct::plan(s) {
            Some(kc) => Self::Direct(direct::Filters::new(w, s, kc)),
            None => Self::Gemm(w),
        }
    }
}

/// One image of [`conv_forward_into`] (`x_img` and `y_img` one image of `s`'s shapes),
/// with its im2col scratch `cols` (grown as needed, untouched on the direct path): the
/// arithmetic every batch uses, image by image.
pub fn conv_forward_image(
    x_img: &[f32],
    filters: &ForwardFilters<'_>,
    b: &[f32],
    s: &ConvShape,
    act: bool,
    y_img: &mut [f32],
    cols: &mut Vec<f32>,
) {
    match filters {
        ForwardFilters::Gemm(w) => conv_product_image_gemm(x_img, w, b, s, y_img, cols),
        ForwardFilters::Direct(f) => direct::conv_forward_image(x_img, f, b, s, y_img),
    }
    if act {
        elu_in_place(y_img);
    }
}

/// `y_img = b + conv(x_img, w)` for one image through im2col and gemm: the bias is
/// written first and gemm accumulates the product into it. [`crate::direct`] checks
/// itself against this.
pub(crate) fn conv_product_image_gemm(
    x_img: &[f32],
    w: &[f32],
    b: &[f32],
    s: &ConvShape,
    y_img: &mut [f32],
    cols: &mut Vec<f32>,
) {
    let (p, k, kdim) = (s.positions(), s.k, s.kdim());
    assert_eq!(x_img.len(), s.h * s.w * s.c);
    assert_eq!(w.len(), s.w_len());
    assert_eq!(b.len(), k);
    assert_eq!(y_img.len(), p * k);
    if cols.len() < p * kdim {
        cols.resize(p * kdim, 0.0);
    }
    let cols = &mut cols[..p * kdim];
    im2col_image(x_img, s, cols);
    for row in y_img.chunks_exact_mut(k) {
        row.copy_from_slice(b);
    }
    gemm(
        (p, k, kdim),
        y_img,
        (k, 1),
        cols,
        (kdim, 1),
        w,
        (1, kdim),
        true,
    );
}

/// `y[m x n] = x[m x k] * w^T` (`w` as `[n x k]`, `y` overwritten), then `bias[n]` added
/// to every row: candle's `x.matmul(&w.t()) + b`, bit for bit (the same product, and the
/// bias added after it rather than accumulated into it as [`linear_forward_into`] does).
pub fn linear_forward_then_bias(
    x: &[f32],
    w: &[f32],
    bias: &[f32],
    (m, k, n): (usize, usize, usize),
    y: &mut [f32],
) {
    assert_eq!(
        (x.len(), w.len(), bias.len(), y.len()),
        (m * k, n * k, n, m * n)
    );
    gemm((m, n, k), y, (n, 1), x, (k, 1), w, (1, k), false);
    for row in y.chunks_exact_mut(n) {
        for (v, b) in row.iter_mut().zip(bias) {
            *v += b;
        }
    }
}

/// One image's weight gradient through im2col and gemm: `dw[k x kdim] = dy^T[k x p] *
/// cols[p x kdim]` (`dw` overwritten), with `cols` as scratch. [`crate::wgrad`] checks
/// itself against this.
pub fn weight_grad_image_gemm(
    x_img: &[f32],
    dy_img: &[f32],
    s: &ConvShape,
    dw: &mut [f32],
    cols: &mut Vec<f32>,
) {
    let (p, k, kdim) = (s.positions(), s.k, s.kdim());
    assert_eq!(x_img.len(), s.h * s.w * s.c);
    assert_eq!(dy_img.len(), p * k);
    assert_eq!(dw.len(), k * kdim);
    if cols.len() < p * kdim {
        cols.resize(p * kdim, 0.0);
    }
    let cols = &mut cols[..p * kdim];
    im2col_image(x_img, s, cols);
    gemm(
        (k, kdim, p),
        dw,
        (kdim, 1),
        dy_img,
        (1, k),
        cols,
        (kdim, 1),
        false,
    );
}

/// One image's input gradient through gemm and col2im: `dcols[p x kdim] = dy[p x k] *
/// w[k x kdim]`, then each row added into `dx` (overwritten) under the kernel window of
/// its output position, positions in order; `cols` is scratch. [`crate::dgrad`] checks
/// itself against this.
pub fn input_grad_image_gemm(
    dy_img: &[f32],
    w: &[f32],
    s: &ConvShape,
    dx_img: &mut [f32],
    cols: &mut Vec<f32>,
) {
    let (p, k, kdim) = (s.positions(), s.k, s.kdim());
    assert_eq!(dy_img.len(), p * k);
    assert_eq!(w.len(), k * kdim);
    assert_eq!(dx_img.len(), s.h * s.w * s.c);
    if cols.len() < p * kdim {
        cols.resize(p * kdim, 0.0);
    }
    let cols = &mut cols[..p * kdim];
    gemm(
        (p, kdim, k),
        cols,
        (kdim, 1),
        dy_img,
        (k, 1),
        w,
        (kdim, 1),
        false,
    );
    dx_img.fill(0.0);
    let (ow, run) = (s.ow(), s.kw * s.c);
    for (q, row) in cols.chunks_exact(kdim).enumerate() {
        let (oy, ox) = (q / ow, q % ow);
        for (ky, part) in row.chunks_exact(run).enumerate() {
            let dst = ((oy * s.stride + ky) * s.w + ox * s.stride) * s.c;
            for (d, v) in dx_img[dst..dst + run].iter_mut().zip(part) {
                *d += v;
            }
        }
    }
}

/// Gradients of a convolution given `dy` (the gradient of its pre-activation output):
/// `(dx, dw, db)`; `dx` is empty when `need_dx` is false (the first layer: its input is
/// the image, which needs no gradient).
pub fn conv_backward(
    x: &[f32],
    w: &[f32],
    dy: &[f32],
    s: &ConvShape,
    need_dx: bool,
) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let mut flat = vec![0.0f32; flat_backward_len(s, need_dx)];
    conv_backward_flat(x, w, dy, s, need_dx, &mut flat);
    let (nx, nw) = (if need_dx { s.x_len() } else { 0 }, s.w_len());
    let db = flat.split_off(nx + nw);
    let dw = flat.split_off(nx);
    (flat, dw, db)
}

/// Length of `[dx | dw | db]` (dx empty unless `need_dx`).
pub fn flat_backward_len(s: &ConvShape, need_dx: bool) -> usize {
    (if need_dx { s.x_len() } else { 0 }) + s.w_len() + s.k
}

/// [`conv_backward`] into one buffer `[dx | dw | db]` of [`flat_backward_len`], the
/// layout the autograd op hands on: no copy of dx (the largest gradient of a step) to
/// append the others. Every value of `flat` is overwritten.
pub fn conv_backward_flat(
    x: &[f32],
    w: &[f32],
    dy: &[f32],
    s: &ConvShape,
    need_dx: bool,
    flat: &mut [f32],
) {
    conv_backward_into(x, w, dy, s, need_dx, flat, &mut ConvScratch::default());
}

/// The per-image partial weight and bias gradients of [`conv_backward_into`], kept by
/// a caller that runs many steps so that they are not allocated (and their pages
/// faulted in) again every step.
#[derive(Debug, Default)]
pub struct ConvScratch {
    pdw: Vec<f32>,
    pdb: Vec<f32>,
}

/// [`conv_backward_flat`] with its scratch buffers supplied.
pub fn conv_backward_into(
    x: &[f32],
    w: &[f32],
    dy: &[f32],
    s: &ConvShape,
    need_dx: bool,
    flat: &mut [f32],
    scratch: &mut ConvScratch,
) {
    assert_eq!(x.len(), s.x_len());
    assert_eq!(dy.len(), s.y_len());
    let (p, k, kdim) = (s.positions(), s.k, s.kdim());
    let img_in = s.h * s.w * s.c;
    // Per-image partial weight and bias gradients, each written in place, then reduced
    // in image order: the same sums, in the same order, whatever the thread count.
    // Buffers are made once per call (im2col's scratch is the thread's own, kept between
    // calls: `scratch.rs`), not per image: with the copy of dx that appended dw and db,
    // fresh zeroed megabytes per image cost 12 % of training throughput (`bench policy`,
    // 2 threads).
    assert_eq!(flat.len(), flat_backward_len(s, need_dx));
    let (dw_len, n) = (k * kdim, s.n);
    // Every partial is overwritten below (the weight gemm does not accumulate, the bias
    // sums are zeroed first), so growing is all these need.
    if scratch.pdw.len() < n * dw_len {
        scratch.pdw.resize(n * dw_len, 0.0);
    }
    if scratch.pdb.len() < n * k {
        scratch.pdb.resize(n * k, 0.0);
    }
    let (pdw, pdb) = (&mut scratch.pdw[..n * dw_len], &mut scratch.pdb[..n * k]);
    let (dx, rest) = flat.split_at_mut(if need_dx { x.len() } else { 0 });
    let (dw, db) = rest.split_at_mut(dw_len);
    let dx_parts: Vec<Option<&mut [f32]>> = if need_dx {
        dx.chunks_mut(img_in).map(Some).collect()
    } else {
        (0..n).map(|_| None).collect()
    };
    // The weight and input gradients skip im2col and col2im where the direct kernels
    // give gemm's bits.
    let wgrad_kc = wgrad::plan(s);
    let dgrad_kc = if need_dx { dgrad::plan(s) } else { None };
    x.par_chunks(img_in)
        .zip(dy.par_chunks(p * k))
        .zip(pdw.par_chunks_mut(dw_len))
        .zip(pdb.par_chunks_mut(k))
        .zip(dx_parts.into_par_iter())
        .for_each(|((((x_img, dy_img), dw), db), dx_img)| {
            // The thread's scratch: im2col's matrix for the gemm paths, the direct input
            // gradient's rows (the direct weight gradient needs none).
            with_scratch(|cols| {
                match wgrad_kc {
                    Some(kc) => wgrad::weight_grad_image(x_img, dy_img, s, kc, dw),
                    None => weight_grad_image_gemm(x_img, dy_img, s, dw, cols),
                }
                db.fill(0.0);
                for row in dy_img.chunks_exact(k) {
                    for (a, v) in db.iter_mut().zip(row) {
                        *a += v;
                    }
                }
                if let Some(dx_img) = dx_img {
                    match dgrad_kc {
                        Some(kc) => dgrad::input_grad_image(dy_img, w, s, kc, dx_img, cols),
                        None => input_grad_image_gemm(dy_img, w, s, dx_img, cols),
                    }
                }
            });
        });
    // `0.0 + v` for the first image, as the sums into a zeroed buffer always were (it
    // turns -0 into +0, so the bits are those of every earlier version).
    dw.fill(0.0);
    db.fill(0.0);
    for (part_w, part_b) in pdw.chunks_exact(dw_len).zip(pdb.chunks_exact(k)) {
        for (a, v) in dw.iter_mut().zip(part_w) {
            *a += v;
        }
        for (a, v) in db.iter_mut().zip(part_b) {
            *a += v;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive_conv(x: &[f32], w: &[f32], b: &[f32], s: &ConvShape) -> Vec<f32> {
        let mut y = vec![0.0; s.y_len()];
        for n in 0..s.n {
            for oy in 0..s.oh() {
                for ox in 0..s.ow() {
                    for k in 0..s.k {
                        let mut acc = b[k];
                        for ky in 0..s.kh {
                            for kx in 0..s.kw {
                                for c in 0..s.c {
                                    let xi =
                                        ((n * s.h + oy * s.stride + ky) * s.w + ox * s.stride + kx)
                                            * s.c
                                            + c;
                                    let wi = ((k * s.kh + ky) * s.kw + kx) * s.c + c;
                                    acc += x[xi] * w[wi];
                                }
                            }
                        }
                        y[((n * s.oh() + oy) * s.ow() + ox) * s.k + k] = acc;
                    }
                }
            }
        }
        y
    }

    fn data(len: usize, seed: u32) -> Vec<f32> {
        (0..len)
            .map(|i| (((i as u32).wrapping_mul(2_654_435_761) ^ seed) % 1000) as f32 / 500.0 - 1.0)
            .collect()
    }

    #[test]
    fn forward_matches_a_direct_loop() {
        let s = ConvShape {
            n: 2,
            h: 9,
            w: 12,
            c: 3,
            k: 4,
            kh: 3,
            kw: 5,
            stride: 2,
        };
        let (x, w, b) = (data(s.x_len(), 1), data(s.w_len(), 2), data(s.k, 3));
        let y = conv_forward(&x, &w, &b, &s, false);
        let r = naive_conv(&x, &w, &b, &s);
        for (a, b) in y.iter().zip(&r) {
            assert!((a - b).abs() < 1e-4, "{a} vs {b}");
        }
    }

    #[test]
    fn backward_matches_finite_differences() {
        let s = ConvShape {
            n: 2,
            h: 7,
            w: 8,
            c: 2,
            k: 3,
            kh: 3,
            kw: 3,
            stride: 2,
        };
        let (x, w, b) = (data(s.x_len(), 4), data(s.w_len(), 5), data(s.k, 6));
        let g = data(s.y_len(), 7);
        // Loss = sum(g * conv(x)).
        let loss = |x: &[f32], w: &[f32], b: &[f32]| -> f64 {
            naive_conv(x, w, b, &s)
                .iter()
                .zip(&g)
                .map(|(a, b)| f64::from(a * b))
                .sum()
        };
        let (dx, dw, db) = conv_backward(&x, &w, &g, &s, true);
        let eps = 1e-2f32;
        for (i, d) in dw.iter().enumerate() {
            let (mut wp, mut wm) = (w.clone(), w.clone());
            wp[i] += eps;
            wm[i] -= eps;
            let fd = (loss(&x, &wp, &b) - loss(&x, &wm, &b)) / (2.0 * f64::from(eps));
            assert!((f64::from(*d) - fd).abs() < 1e-2, "dw[{i}] {d} vs {fd}");
        }
        for (i, d) in dx.iter().enumerate().step_by(3) {
            let (mut xp, mut xm) = (x.clone(), x.clone());
            xp[i] += eps;
            xm[i] -= eps;
            let fd = (loss(&xp, &w, &b) - loss(&xm, &w, &b)) / (2.0 * f64::from(eps));
            assert!((f64::from(*d) - fd).abs() < 1e-2, "dx[{i}] {d} vs {fd}");
        }
        let sums: Vec<f32> = (0..s.k)
            .map(|k| g.iter().skip(k).step_by(s.k).sum())
            .collect();
        for (a, b) in db.iter().zip(&sums) {
            assert!((a - b).abs() < 1e-4);
        }
    }

    #[test]
    fn no_kernel_reads_what_an_earlier_call_left_in_the_thread_scratch() {
        // Each of PilotNet's layers forward and backward, every path (gemm, direct;
        // batches of 9 take conv3 and conv4 onto the direct forward), on a new thread
        // against one whose scratch is full of NaN: the same bits.
        let run = |poison: bool| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(1)
                .build()
                .expect("pool");
            pool.install(|| {
                if poison {
                    with_scratch(|b| {
                        b.clear();
                        b.resize(1 << 20, f32::NAN);
                    });
                }
                let mut out = Vec::new();
                for (l, s) in crate::direct::tests::pilotnet_shapes()
                    .into_iter()
                    .enumerate()
                {
                    let s = ConvShape { n: 9, ..s };
                    let seed = 20 + 4 * l as u32;
                    let (x, w, b) = (
                        data(s.x_len(), seed),
                        data(s.w_len(), seed + 1),
                        data(s.k, seed + 2),
                    );
                    out.push(conv_forward(&x, &w, &b, &s, true));
                    let (dx, dw, db) = conv_backward(&x, &w, &data(s.y_len(), seed + 3), &s, l > 0);
                    out.extend([dx, dw, db]);
                }
                out
            })
        };
        let (fresh, poisoned) = (run(false), run(true));
        for (i, (a, b)) in fresh.iter().zip(&poisoned).enumerate() {
            crate::direct::tests::assert_same_bits(b, a, &format!("output {i}"));
        }
    }

    #[test]
    fn linear_matches_a_direct_loop() {
        let (m, k, n) = (3, 5, 4);
        let (x, w, b) = (data(m * k, 8), data(n * k, 9), data(n, 10));
        let y = linear_forward(&x, &w, &b, (m, k, n));
        for i in 0..m {
            for j in 0..n {
                let r: f32 = b[j] + (0..k).map(|t| x[i * k + t] * w[j * k + t]).sum::<f32>();
                assert!((y[i * n + j] - r).abs() < 1e-5);
            }
        }
    }
}
