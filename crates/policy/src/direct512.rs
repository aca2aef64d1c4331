//! The direct convolution's forward product ([`crate::direct`]) with AVX-512: sixteen
//! filters per vector and 32 vector registers, where the AVX2 kernel has eight and 16.
//! The same operations in the same order for each output (one FMA chain per block of
//! im2col values, from zero, added to the bias or the output), so the same bits as the
//! AVX2 kernel and as gemm; only more outputs are computed at once.
//!
//! The filters keep the AVX2 layout (`kp` a multiple of eight): a layer's vectors are
//! whole sixteens and, where `kp` is an odd multiple of eight, one half vector, loaded
//! and stored under a mask (PilotNet's conv1, 24 filters, is one vector and a half).

#[cfg(target_arch = "x86_64")]
use crate::direct::Filters;
#[cfg(target_arch = "x86_64")]
use crate::kernels::ConvShape;

/// Lanes of one AVX-512 vector.
#[cfg(target_arch = "x86_64")]
const LANES: usize = 16;

/// Whether this CPU runs the AVX-512 kernel (AVX-512F; never off x86-64).
pub(crate) fn cpu_has_avx512() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx512f")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// [`crate::direct::conv_forward_image`] after its checks, on AVX-512: blocks of
/// filter vectors (three when that is what is left, else up to two), for each block
/// tiles of consecutive output positions as wide as the 32 registers allow (9 x 3, 14 x
/// 2 or 16 x 1 accumulators, the block's filter vectors and one broadcast value).
///
/// # Safety
/// AVX-512F is available; `x` and `y` have the lengths of `s`'s image and one image's
/// output, `filters` was made for `s`, `b` holds `s.k` values.
#[cfg(target_arch = "x86_64")]
#[expect(
    unsafe_code,
    reason = "AVX-512 intrinsics and unchecked loads in the inner loop of the convolution"
)]
#[target_feature(enable = "avx512f")]
pub(crate) unsafe fn image(x: &[f32], filters: &Filters, b: &[f32], s: &ConvShape, y: &mut [f32]) {
    let (positions, kp) = (s.positions(), filters.kp);
    macro_rules! tiles {
        ($f:expr, $nv:literal, $wide:literal; $($p:literal)+) => {{
            let mut pos = 0;
            while pos < positions {
                let p = (positions - pos).min($wide);
                // SAFETY: the caller's lengths; `pos + p <= positions` and the block's
                // vectors start below `kp`, keep every index inside them.
                unsafe {
                    match p {
                        $($p => tile::<$p, $nv>(x, filters, b, s, (pos, $f), y),)+
                        _ => unreachable!("tiles are 1 to {} wide", $wide),
                    }
                }
                pos += p;
            }
        }};
    }
    let mut f = 0;
    while f < kp {
        let nv = block_vectors((kp - f).div_ceil(LANES));
        match nv {
            3 => tiles!(f, 3, 9; 1 2 3 4 5 6 7 8 9),
            2 => tiles!(f, 2, 14; 1 2 3 4 5 6 7 8 9 10 11 12 13 14),
            _ => tiles!(f, 1, 16; 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16),
        }
        f += nv * LANES;
    }
}

/// How many of the `vectors` left of a layer's filters one block takes: three when
/// that is all, else up to two (the tiles' register budget: 9 x 3, 14 x 2, 16 x 1). This
/// kernel's and [`crate::wgrad512`]'s.
#[cfg(target_arch = "x86_64")]
pub(crate) fn block_vectors(vectors: usize) -> usize {
    if vectors == 3 { 3 } else { vectors.min(2) }
}

/// The mask of the first `n` of a vector's sixteen lanes (this kernel's and
/// [`crate::wgrad512`]'s).
#[cfg(target_arch = "x86_64")]
pub(crate) fn first(n: usize) -> u16 {
    if n >= LANES {
        u16::MAX
    } else {
        (1u16 << n) - 1
    }
}

/// Output positions `pos..pos + P`, filters `f..` in `NV` vectors (the last may be cut
/// short by `kp`): the AVX2 kernel's tile, operation for operation.
///
/// # Safety
/// As [`image`], and `pos + P <= positions`, `f < kp`.
#[cfg(target_arch = "x86_64")]
#[expect(
    unsafe_code,
    reason = "AVX-512 intrinsics on the caller's checked buffers"
)]
#[target_feature(enable = "avx512f")]
#[inline]
unsafe fn tile<const P: usize, const NV: usize>(
    x: &[f32],
    filters: &Filters,
    b: &[f32],
    s: &ConvShape,
    (pos, f): (usize, usize),
    y: &mut [f32],
) {
    use std::arch::x86_64::{
        _mm512_add_ps, _mm512_mask_storeu_ps, _mm512_maskz_loadu_ps, _mm512_setzero_ps,
    };
    let (k, kp, kdim, run, ow) = (s.k, filters.kp, s.kdim(), s.kw * s.c, s.ow());
    // The lanes of each vector inside the padded filters (what is loaded) and inside
    // the real ones (what is stored).
    let wmask: [u16; NV] = std::array::from_fn(|v| first(kp.saturating_sub(f + v * LANES)));
    let ymask: [u16; NV] = std::array::from_fn(|v| first(k.saturating_sub(f + v * LANES)));
    let origin: [usize; P] = std::array::from_fn(|p| {
        let (oy, ox) = ((pos + p) / ow, (pos + p) % ow);
        (oy * s.stride * s.w + ox * s.stride) * s.c
    });
    let mut k0 = 0;
    while k0 < kdim {
        let k1 = (k0 + filters.kc).min(kdim);
        let mut acc = [[_mm512_setzero_ps(); NV]; P];
        let mut kk = k0;
        while kk < k1 {
            let (ky, j0) = (kk / run, kk % run);
            let (rows, len) = if j0 == 0 && k1 - kk >= run {
                ((k1 - kk) / run, run)
            } else {
                (1, run.min(j0 + (k1 - kk)) - j0)
            };
            let at = ky * s.w * s.c + j0;
            // SAFETY: as the AVX2 kernel's reads (kernel rows `ky + r < kh` under
            // positions inside the image); the weights' lanes past `kp` are masked off.
            unsafe {
                let xs: [*const f32; P] = std::array::from_fn(|p| x.as_ptr().add(origin[p] + at));
                let wp = filters.wt.as_ptr().add((ky * run + j0) * kp + f);
                let strides = (kp, s.w * s.c, run * kp);
                chain::<P, NV>(xs, wp, wmask, strides, (rows, len), &mut acc);
            }
            kk += rows * len;
        }
        for (p, acc) in acc.iter().enumerate() {
            let base = (pos + p) * k + f;
            for (v, a) in acc.iter().enumerate() {
                let m = ymask[v];
                if m == 0 {
                    continue;
                }
                // SAFETY: the lanes under `m` are filters below `k`, of the bias and of
                // an output position inside the image's output.
                unsafe {
                    let out = y.as_mut_ptr().add(base + v * LANES);
                    let to = if k0 == 0 {
                        b.as_ptr().add(f + v * LANES)
                    } else {
                        out.cast_const()
                    };
                    let sum = _mm512_add_ps(_mm512_maskz_loadu_ps(m, to), *a);
                    _mm512_mask_storeu_ps(out, m, sum);
                }
            }
        }
        k0 = k1;
    }
}

/// The FMA chains of one tile, as the AVX2 kernel's `chain`, the weights loaded under
/// `wmask`. Its own function so that the accumulators stay in registers.
///
/// # Safety
/// AVX-512F is available; every value the AVX2 kernel's chain reads is readable, and
/// the weights' lanes under `wmask`.
#[cfg(target_arch = "x86_64")]
#[expect(unsafe_code, reason = "AVX-512 intrinsics and raw pointer reads")]
#[target_feature(enable = "avx512f")]
#[inline(never)]
unsafe fn chain<const P: usize, const NV: usize>(
    xs: [*const f32; P],
    wp: *const f32,
    wmask: [u16; NV],
    (kp, xrow, wrow): (usize, usize, usize),
    (rows, len): (usize, usize),
    acc: &mut [[std::arch::x86_64::__m512; NV]; P],
) {
    use std::arch::x86_64::{
        _mm512_fmadd_ps, _mm512_maskz_loadu_ps, _mm512_set1_ps, _mm512_setzero_ps,
    };
    let mut a = *acc;
    for r in 0..rows {
        for j in 0..len {
            // SAFETY: the caller's promise, for `r < rows` and `j < len`.
            unsafe {
                let wj = wp.add(r * wrow + j * kp);
                let mut wv = [_mm512_setzero_ps(); NV];
                for (v, w) in wv.iter_mut().enumerate() {
                    *w = _mm512_maskz_loadu_ps(wmask[v], wj.add(v * LANES));
                }
                for (a, x) in a.iter_mut().zip(&xs) {
                    let xv = _mm512_set1_ps(*x.add(r * xrow + j));
                    for (a, w) in a.iter_mut().zip(&wv) {
                        *a = _mm512_fmadd_ps(xv, *w, *a);
                    }
                }
            }
        }
    }
    *acc = a;
}
