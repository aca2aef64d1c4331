//! The direct weight gradient ([`crate::wgrad`]) with AVX-512: sixteen filters per
//! vector and 32 vector registers, where the AVX2 kernel has eight and 16. The same
//! operations in the same order for each `dw` value (one FMA chain per block of output
//! positions, from zero; the first block's sum stored, the later ones added), so the
//! same bits as the AVX2 kernel and as gemm. A last vector of filters short of sixteen
//! is loaded under a mask, which AVX-512 does at full speed (AVX2's masked loads are
//! slow on AMD, so the AVX2 kernel avoids them where it can).

#[cfg(target_arch = "x86_64")]
use crate::direct512::{block_vectors, first};
#[cfg(target_arch = "x86_64")]
use crate::kernels::ConvShape;

/// Lanes of one AVX-512 vector.
#[cfg(target_arch = "x86_64")]
const LANES: usize = 16;

/// [`crate::wgrad::weight_grad_image`] after its checks, on AVX-512: blocks of filter
/// vectors (three when that is what is left, else up to two); for each, tiles of
/// consecutive im2col values as wide as the 32 registers allow (9 x 3, 14 x 2 or 16 x 1
/// accumulators, the block's vectors of `dy`, one broadcast input value).
///
/// # Safety
/// AVX-512F is available; `x`, `dy` and `dw` have the lengths of `s`'s image, one
/// image's output and the weights; `kc > 0`.
#[cfg(target_arch = "x86_64")]
#[expect(
    unsafe_code,
    reason = "AVX-512 intrinsics and unchecked loads in the inner loop of the weight gradient"
)]
#[target_feature(enable = "avx512f")]
pub(crate) unsafe fn image(x: &[f32], dy: &[f32], s: &ConvShape, kc: usize, dw: &mut [f32]) {
    let (k, kdim) = (s.k, s.kdim());
    macro_rules! tiles {
        ($f:expr, $nv:literal, $wide:literal; $($p:literal)+) => {{
            let mut j = 0;
            while j < kdim {
                let p = (kdim - j).min($wide);
                // SAFETY: the caller's lengths; `j + p <= kdim` and `f < k`, with the
                // lanes at or past `k` masked off.
                unsafe {
                    match p {
                        $($p => tile::<$p, $nv>(x, dy, s, kc, (j, $f), dw),)+
                        _ => unreachable!("tiles are 1 to {} wide", $wide),
                    }
                }
                j += p;
            }
        }};
    }
    let mut f = 0;
    while f < k {
        let nv = block_vectors((k - f).div_ceil(LANES));
        match nv {
            3 => tiles!(f, 3, 9; 1 2 3 4 5 6 7 8 9),
            2 => tiles!(f, 2, 14; 1 2 3 4 5 6 7 8 9 10 11 12 13 14),
            _ => tiles!(f, 1, 16; 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16),
        }
        f += nv * LANES;
    }
}

/// im2col values `j..j + P`, filters `f..` in `NV` vectors (lanes at or past `k`
/// masked off): the AVX2 kernel's tile, operation for operation.
///
/// # Safety
/// As [`image`], and `j + P <= kdim`, `f < k`.
#[cfg(target_arch = "x86_64")]
#[expect(
    unsafe_code,
    reason = "AVX-512 intrinsics on the caller's checked buffers"
)]
#[target_feature(enable = "avx512f")]
#[inline]
unsafe fn tile<const P: usize, const NV: usize>(
    x: &[f32],
    dy: &[f32],
    s: &ConvShape,
    kc: usize,
    (j, f): (usize, usize),
    dw: &mut [f32],
) {
    use std::arch::x86_64::{_mm512_setzero_ps, _mm512_storeu_ps};
    let (k, kdim, run, ow, positions) = (s.k, s.kdim(), s.kw * s.c, s.ow(), s.positions());
    let step = s.stride * s.c;
    let offset: [usize; P] = std::array::from_fn(|p| {
        let jj = j + p;
        (jj / run) * s.w * s.c + jj % run
    });
    let masks: [u16; NV] = std::array::from_fn(|v| first(k.saturating_sub(f + v * LANES)));
    let mut q0 = 0;
    while q0 < positions {
        let q1 = (q0 + kc).min(positions);
        let mut acc = [[_mm512_setzero_ps(); NV]; P];
        let mut q = q0;
        while q < q1 {
            let (oy, ox) = (q / ow, q % ow);
            let len = (ow - ox).min(q1 - q);
            let origin = (oy * s.stride * s.w + ox * s.stride) * s.c;
            // SAFETY: as the AVX2 kernel's reads: positions `q..q + len` in one output
            // row, so the input values are inside the image; the gradients' lanes past
            // `k` are masked off.
            unsafe {
                let xs: [*const f32; P] =
                    std::array::from_fn(|p| x.as_ptr().add(origin + offset[p]));
                let dyp = dy.as_ptr().add(q * k + f);
                chain::<P, NV>(xs, dyp, (step, k), masks, len, &mut acc);
            }
            q += len;
        }
        for (p, acc) in acc.iter().enumerate() {
            for (v, a) in acc.iter().enumerate() {
                let mut lanes = [0.0f32; LANES];
                // SAFETY: a local array of sixteen values.
                unsafe { _mm512_storeu_ps(lanes.as_mut_ptr(), *a) };
                for (l, value) in lanes.iter().enumerate() {
                    let filter = f + v * LANES + l;
                    if filter < k {
                        let out = &mut dw[filter * kdim + j + p];
                        *out = if q0 == 0 { *value } else { *out + value };
                    }
                }
            }
        }
        q0 = q1;
    }
}

/// `len` positions of the FMA chains of one tile, as the AVX2 kernel's `chain`, the
/// gradients loaded under `masks`. Its own function so that the accumulators stay in
/// registers.
///
/// # Safety
/// AVX-512F is available; every value the AVX2 kernel's chain reads is readable where
/// its lane is on.
#[cfg(target_arch = "x86_64")]
#[expect(unsafe_code, reason = "AVX-512 intrinsics and raw pointer reads")]
#[target_feature(enable = "avx512f")]
#[inline(never)]
unsafe fn chain<const P: usize, const NV: usize>(
    xs: [*const f32; P],
    dyp: *const f32,
    (step, k): (usize, usize),
    masks: [u16; NV],
    len: usize,
    acc: &mut [[std::arch::x86_64::__m512; NV]; P],
) {
    use std::arch::x86_64::{
        _mm512_fmadd_ps, _mm512_maskz_loadu_ps, _mm512_set1_ps, _mm512_setzero_ps,
    };
    let mut a = *acc;
    for t in 0..len {
        // SAFETY: the caller's promise, for `t < len`.
        unsafe {
            let g = dyp.add(t * k);
            let mut gv = [_mm512_setzero_ps(); NV];
            for (v, gv) in gv.iter_mut().enumerate() {
                *gv = _mm512_maskz_loadu_ps(masks[v], g.add(v * LANES));
            }
            for (a, x) in a.iter_mut().zip(&xs) {
                let xv = _mm512_set1_ps(*x.add(t * step));
                for (a, g) in a.iter_mut().zip(&gv) {
                    *a = _mm512_fmadd_ps(*g, xv, *a);
                }
            }
        }
    }
    *acc = a;
}
