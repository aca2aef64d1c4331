//! The ELU activation (alpha 1) and its gradient, as the CPU kernels compute them.
//!
//! `exp(x) - 1` is [`expm1_neg`]'s own approximation (within 1 ulp), not libm's, so
//! that the activation vectorises. Where the CPU has AVX2, [`elu_in_place`] runs an
//! eight-lane copy of the same IEEE operations in the same order (sixteen lanes where
//! it has AVX-512F), bit for bit the scalar result (tested), so a machine's results do
//! not depend on which loop ran.
//! Neither loop fuses a multiply and an add: Rust never contracts them. The baseline
//! build (x86-64 v1) runs the scalar loop four lanes wide, and its polynomial's
//! latency, not its arithmetic, set its speed: 141 us for conv1's 72,912 outputs,
//! against 72 us for the AVX2 loop (best of 40 rounds, one image, in one window), and
//! 48 us once LLVM no longer stored it through a masked store (best of 200, another
//! window, 66 us before). On a Zen 3 EPYC the loop took 72 us again until the vectors
//! of a step went through `elu8` in a plain loop instead of a closure LLVM left
//! uninlined: 48 us (best of 400, three rounds each, one window).

use rayon::prelude::*;

/// ln 2 in two parts (Cody and Waite): the high part has 9 significant bits
/// (0x3f318000), so `k * LN2_HI` is exact for every `k` [`expm1_neg`] meets.
const LN2_HI: f32 = 0.693_359_4;
/// ln 2 - [`LN2_HI`].
const LN2_LO: f32 = -2.121_944_4e-4;
/// Adding 1.5 * 2^23 rounds to an integer, held in the low mantissa bits.
const SHIFTER: f32 = 12_582_912.0;

/// `elu(x) = x` for x > 0, `exp(x) - 1` otherwise (alpha 1). Branch-free, so the
/// activation loop vectorises: libm's scalar `expm1f` was a tenth of a training step.
#[inline]
pub(crate) fn elu(v: f32) -> f32 {
    let e = expm1_neg(v);
    if v > 0.0 { v } else { e }
}

/// `exp(x) - 1` for `x <= 0` (ELU's negative side) within 1 ulp (0.75 measured), with
/// no branch or call: `x = k ln2 + r` with `|r| <= ln2 / 2` (Cody and Waite's two-part ln2, exact in
/// `k * hi` for every `k` here), `expm1(r)` by its Taylor series to `r^7 / 7!` (its
/// truncation error is below 2^-26 of the result on that range), then
/// `expm1(x) = 2^k expm1(r) + (2^k - 1)`. Below -87, where `exp` underflows, the
/// result is -1; a NaN stays a NaN (a diverged step must still be seen).
#[inline]
fn expm1_neg(x: f32) -> f32 {
    let x = if x < -87.0 { -87.0 } else { x };
    let t = x * std::f32::consts::LOG2_E + SHIFTER;
    let kf = t - SHIFTER;
    let k = t.to_bits() as i32 - SHIFTER.to_bits() as i32;
    let r = (x - kf * LN2_HI) - kf * LN2_LO;
    let poly = 1.0 / 2.0
        + r * (1.0 / 6.0
            + r * (1.0 / 24.0 + r * (1.0 / 120.0 + r * (1.0 / 720.0 + r * (1.0 / 5040.0)))));
    let em1_r = r + r * r * poly;
    let two_k = f32::from_bits(((k + 127) as u32) << 23);
    two_k * em1_r + (two_k - 1.0)
}

/// `elu` in place: the activation of every convolution on the CPU, and of the dense
/// layers in the training step.
pub fn elu_in_place(v: &mut [f32]) {
    if crate::direct512::cpu_has_avx512() {
        elu_in_place_avx512(v);
    } else if cpu_has_avx2() {
        elu_in_place_avx2(v);
    } else {
        elu_in_place_scalar(v);
    }
}

/// Whether this CPU runs the AVX2 loop (never off x86-64).
fn cpu_has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// The eight-lane loop of [`elu_in_place`] (panics without AVX2).
#[expect(unsafe_code, reason = "the call into the AVX2 loop, after its check")]
fn elu_in_place_avx2(v: &mut [f32]) {
    assert!(cpu_has_avx2(), "the AVX2 ELU needs AVX2");
    #[cfg(target_arch = "x86_64")]
    // SAFETY: the CPU has AVX2.
    unsafe {
        x86::elu_in_place(v);
    }
}

/// The sixteen-lane loop of [`elu_in_place`] (panics without AVX-512F).
#[expect(
    unsafe_code,
    reason = "the call into the AVX-512 loop, after its check"
)]
fn elu_in_place_avx512(v: &mut [f32]) {
    assert!(
        crate::direct512::cpu_has_avx512(),
        "the AVX-512 ELU needs AVX-512F"
    );
    #[cfg(target_arch = "x86_64")]
    // SAFETY: the CPU has AVX-512F.
    unsafe {
        x86::elu_in_place512(v);
    }
}

/// The portable loop of [`elu_in_place`] (compiled for the baseline CPU: four lanes).
fn elu_in_place_scalar(v: &mut [f32]) {
    for v in v {
        *v = elu(*v);
    }
}

/// Gradient through the ELU, from its output: `g * (y > 0 ? 1 : y + 1)`.
pub fn elu_backward(y: &[f32], g: &[f32]) -> Vec<f32> {
    assert_eq!(y.len(), g.len());
    y.iter().zip(g).map(|(&y, &g)| elu_grad(y, g)).collect()
}

/// [`elu_backward`] in place: `g` becomes the gradient before the activation. Large
/// buffers (a convolution's output) are split over the rayon pool; each element's
/// result is the same either way.
pub fn elu_backward_in_place(y: &[f32], g: &mut [f32]) {
    assert_eq!(y.len(), g.len());
    const CHUNK: usize = 1 << 15;
    let run = |g: &mut [f32], y: &[f32]| {
        for (g, &y) in g.iter_mut().zip(y) {
            *g = elu_grad(y, *g);
        }
    };
    if g.len() <= CHUNK {
        run(g, y);
    } else {
        g.par_chunks_mut(CHUNK)
            .zip(y.par_chunks(CHUNK))
            .for_each(|(g, y)| run(g, y));
    }
}

#[inline]
fn elu_grad(y: f32, g: f32) -> f32 {
    if y > 0.0 { g } else { g * (y + 1.0) }
}

#[cfg(target_arch = "x86_64")]
#[expect(
    unsafe_code,
    reason = "AVX2 intrinsics over a slice, and an empty asm that hides a value from LLVM"
)]
mod x86 {
    use std::arch::x86_64::{
        __m256, _CMP_GT_OQ, _mm256_add_epi32, _mm256_add_ps, _mm256_blendv_ps, _mm256_castps_si256,
        _mm256_castsi256_ps, _mm256_cmp_ps, _mm256_loadu_ps, _mm256_max_ps, _mm256_mul_ps,
        _mm256_set1_epi32, _mm256_set1_ps, _mm256_setzero_ps, _mm256_slli_epi32, _mm256_storeu_ps,
        _mm256_sub_epi32, _mm256_sub_ps,
    };

    use super::{LN2_HI, LN2_LO, SHIFTER, elu};

    /// Vectors per step: four independent chains, so that the polynomial's latency
    /// overlaps (one chain at a time ran at a third of the throughput).
    const UNROLL: usize = 4;

    /// [`super::elu_in_place`] eight lanes at a time, [`UNROLL`] vectors per step, the
    /// tail by the scalar function. The result is stored whole (a blend, then a plain
    /// store): LLVM's own AVX2 build of the loop stored it through `vmaskmovps`,
    /// which is microcoded on AMD, and so did this loop until each loaded vector went
    /// through an empty asm (LLVM had seen that the blend's positive lanes are the
    /// values already in memory).
    #[target_feature(enable = "avx2")]
    pub(super) fn elu_in_place(v: &mut [f32]) {
        let mut chunks = v.chunks_exact_mut(8 * UNROLL);
        for c in &mut chunks {
            let p = c.as_mut_ptr();
            // SAFETY: `c` holds `8 UNROLL` values; each vector is the eight at
            // `p + 8 u`, read and then written back.
            unsafe {
                let mut x = [_mm256_setzero_ps(); UNROLL];
                for (u, x) in x.iter_mut().enumerate() {
                    let mut v = _mm256_loadu_ps(p.add(8 * u));
                    // An empty asm: to LLVM the value is no longer the one in memory,
                    // so it cannot turn the blend and store back into a masked store
                    // of the negative lanes (vmaskmovps, microcoded on AMD).
                    std::arch::asm!(
                        "/* {0} */",
                        inout(ymm_reg) v,
                        options(pure, nomem, nostack, preserves_flags)
                    );
                    *x = v;
                }
                // A loop, not `x.map(|x| elu8(x))`: LLVM did not inline that closure,
                // so each vector was a call whose chain of 25 dependent operations ran
                // alone (72 us for conv1's outputs on a Zen 3 EPYC, against 48 as a loop).
                let mut y = x;
                for y in &mut y {
                    *y = elu8(*y);
                }
                for (u, y) in y.iter().enumerate() {
                    _mm256_storeu_ps(p.add(8 * u), *y);
                }
            }
        }
        for v in chunks.into_remainder() {
            *v = elu(*v);
        }
    }

    /// [`super::elu_in_place`] sixteen lanes at a time, [`UNROLL`] vectors per step,
    /// the tail by the scalar function: [`elu8`]'s operations on AVX-512 vectors. A
    /// masked store is a plain instruction on AVX-512 (no microcode), so the loop needs
    /// no asm to keep LLVM from one.
    #[target_feature(enable = "avx512f")]
    pub(super) fn elu_in_place512(v: &mut [f32]) {
        use std::arch::x86_64::{_mm512_loadu_ps, _mm512_setzero_ps, _mm512_storeu_ps};
        let mut chunks = v.chunks_exact_mut(16 * UNROLL);
        for c in &mut chunks {
            let p = c.as_mut_ptr();
            // SAFETY: `c` holds `16 UNROLL` values; each vector is the sixteen at
            // `p + 16 u`, read and then written back.
            unsafe {
                let mut x = [_mm512_setzero_ps(); UNROLL];
                for (u, x) in x.iter_mut().enumerate() {
                    *x = _mm512_loadu_ps(p.add(16 * u));
                }
                // A loop, as in `elu_in_place`: the closure of `x.map` was not inlined.
                let mut y = x;
                for y in &mut y {
                    *y = elu16(*y);
                }
                for (u, y) in y.iter().enumerate() {
                    _mm512_storeu_ps(p.add(16 * u), *y);
                }
            }
        }
        for v in chunks.into_remainder() {
            *v = elu(*v);
        }
    }

    /// [`elu8`] on sixteen lanes, the same operations in the same order.
    #[target_feature(enable = "avx512f")]
    #[inline]
    fn elu16(v: std::arch::x86_64::__m512) -> std::arch::x86_64::__m512 {
        use std::arch::x86_64::{
            __m512, _mm512_add_epi32, _mm512_add_ps, _mm512_castps_si512, _mm512_castsi512_ps,
            _mm512_cmp_ps_mask, _mm512_mask_blend_ps, _mm512_max_ps, _mm512_mul_ps,
            _mm512_set1_epi32, _mm512_set1_ps, _mm512_setzero_ps, _mm512_slli_epi32,
            _mm512_sub_epi32, _mm512_sub_ps,
        };
        let c = _mm512_set1_ps;
        // max_ps returns its second operand when either is a NaN, as AVX2's does.
        let x = _mm512_max_ps(c(-87.0), v);
        let t = _mm512_add_ps(_mm512_mul_ps(x, c(std::f32::consts::LOG2_E)), c(SHIFTER));
        let kf = _mm512_sub_ps(t, c(SHIFTER));
        let k = _mm512_sub_epi32(
            _mm512_castps_si512(t),
            _mm512_set1_epi32(SHIFTER.to_bits() as i32),
        );
        let r = _mm512_sub_ps(
            _mm512_sub_ps(x, _mm512_mul_ps(kf, c(LN2_HI))),
            _mm512_mul_ps(kf, c(LN2_LO)),
        );
        let horner = |acc: __m512, coef: f32| _mm512_add_ps(c(coef), _mm512_mul_ps(r, acc));
        let mut poly = horner(c(1.0 / 5040.0), 1.0 / 720.0);
        poly = horner(poly, 1.0 / 120.0);
        poly = horner(poly, 1.0 / 24.0);
        poly = horner(poly, 1.0 / 6.0);
        poly = horner(poly, 1.0 / 2.0);
        let em1_r = _mm512_add_ps(r, _mm512_mul_ps(_mm512_mul_ps(r, r), poly));
        let two_k = _mm512_castsi512_ps(_mm512_slli_epi32::<23>(_mm512_add_epi32(
            k,
            _mm512_set1_epi32(127),
        )));
        let e = _mm512_add_ps(_mm512_mul_ps(two_k, em1_r), _mm512_sub_ps(two_k, c(1.0)));
        // `if v > 0 { v } else { e }`: an ordered compare, false for a NaN.
        let positive = _mm512_cmp_ps_mask::<_CMP_GT_OQ>(v, _mm512_setzero_ps());
        _mm512_mask_blend_ps(positive, e, v)
    }

    /// [`super::elu`] on eight lanes: [`super::expm1_neg`]'s operations one by one.
    #[target_feature(enable = "avx2")]
    #[inline]
    fn elu8(v: __m256) -> __m256 {
        let c = _mm256_set1_ps;
        // `if x < -87 { -87 } else { x }`: max_ps returns its second operand when
        // either is a NaN, so a NaN stays.
        let x = _mm256_max_ps(c(-87.0), v);
        let t = _mm256_add_ps(_mm256_mul_ps(x, c(std::f32::consts::LOG2_E)), c(SHIFTER));
        let kf = _mm256_sub_ps(t, c(SHIFTER));
        let k = _mm256_sub_epi32(
            _mm256_castps_si256(t),
            _mm256_set1_epi32(SHIFTER.to_bits() as i32),
        );
        let r = _mm256_sub_ps(
            _mm256_sub_ps(x, _mm256_mul_ps(kf, c(LN2_HI))),
            _mm256_mul_ps(kf, c(LN2_LO)),
        );
        let horner = |acc: __m256, coef: f32| _mm256_add_ps(c(coef), _mm256_mul_ps(r, acc));
        let mut poly = horner(c(1.0 / 5040.0), 1.0 / 720.0);
        poly = horner(poly, 1.0 / 120.0);
        poly = horner(poly, 1.0 / 24.0);
        poly = horner(poly, 1.0 / 6.0);
        poly = horner(poly, 1.0 / 2.0);
        let em1_r = _mm256_add_ps(r, _mm256_mul_ps(_mm256_mul_ps(r, r), poly));
        let two_k = _mm256_castsi256_ps(_mm256_slli_epi32::<23>(_mm256_add_epi32(
            k,
            _mm256_set1_epi32(127),
        )));
        let e = _mm256_add_ps(_mm256_mul_ps(two_k, em1_r), _mm256_sub_ps(two_k, c(1.0)));
        // `if v > 0 { v } else { e }`: an ordered compare, false for a NaN.
        _mm256_blendv_ps(e, v, _mm256_cmp_ps::<_CMP_GT_OQ>(v, _mm256_setzero_ps()))
    }
}
#[cfg(test)]
mod tests {
    use super::*;

    /// Every 1/4096 from -90 to 0, the values near 0 densely, and the ends: within 1 ulp
    /// of expm1 in f64 rounded to f32; NaN stays NaN; positive inputs pass through elu.
    #[test]
    fn expm1_neg_is_within_two_ulp() {
        let mut xs: Vec<f32> = (0..=90 * 4096).map(|i| -(i as f32) / 4096.0).collect();
        xs.extend((0..2000).map(|i| -1e-8 * 1.01f32.powi(i)));
        xs.extend([
            -0.0,
            -f32::MIN_POSITIVE,
            -87.0,
            -87.5,
            -200.0,
            f32::NEG_INFINITY,
        ]);
        // The spacing of f32 values at |v| (the smaller one, below a power of two).
        let ulp = |v: f32| {
            let a = v.abs().max(f32::MIN_POSITIVE);
            f64::from(a - f32::from_bits(a.to_bits() - 1))
        };
        let mut worst = 0.0f64;
        for &x in &xs {
            let got = expm1_neg(x);
            let exact = f64::from(x).exp_m1();
            let err = (f64::from(got) - exact).abs() / ulp(exact as f32);
            assert!(
                err <= 1.0,
                "expm1({x:e}) = {got:e}, exactly {exact:e} ({err} ulp)"
            );
            worst = worst.max(err);
        }
        println!("expm1_neg: worst error {worst:.3} ulp");
        assert!(
            worst > 0.0,
            "the test should reach the approximation's rounding"
        );
        assert!(expm1_neg(f32::NAN).is_nan() && elu(f32::NAN).is_nan());
        assert_eq!(elu(2.5), 2.5);
        assert_eq!(elu(-87.5), -1.0);
    }

    /// A loop over a slice, by name.
    type Loop = (&'static str, fn(&mut [f32]));

    /// The vector loops this CPU runs, by name.
    fn vector_loops() -> Vec<Loop> {
        let mut out: Vec<Loop> = Vec::new();
        if cpu_has_avx2() {
            out.push(("AVX2", elu_in_place_avx2));
        }
        if crate::direct512::cpu_has_avx512() {
            out.push(("AVX-512", elu_in_place_avx512));
        } else {
            eprintln!("no AVX-512 here: its loop is not checked");
        }
        out.push(("the dispatch", elu_in_place));
        out
    }

    /// The AVX2 and AVX-512 loops give the scalar function's bits on every input class:
    /// the expm1 range densely, positives, both zeros, subnormals, the clamp,
    /// infinities and NaNs, at every offset of a vector (lengths that leave every tail).
    #[test]
    fn the_vector_loops_are_the_scalar_function_bit_for_bit() {
        for (name, run) in vector_loops() {
            check_loop(name, run);
        }
    }

    fn check_loop(name: &str, run: fn(&mut [f32])) {
        let mut xs: Vec<f32> = (0..=100 * 1024).map(|i| -(i as f32) / 1024.0).collect();
        xs.extend((0..20_000).map(|i| (i as f32 - 10_000.0) * 1e-3));
        xs.extend((0..3_000).map(|i| -1e-30 * 1.05f32.powi(i)));
        xs.extend([
            0.0,
            -0.0,
            f32::MIN_POSITIVE,
            -f32::MIN_POSITIVE,
            -1e-45,
            -86.999,
            -87.0,
            -87.001,
            -1e30,
            f32::MAX,
            f32::MIN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
            -f32::NAN,
            f32::from_bits(0x7fc0_1234),
        ]);
        let want: Vec<u32> = xs.iter().map(|&x| elu(x).to_bits()).collect();
        let mut got = xs.clone();
        run(&mut got);
        let got: Vec<u32> = got.iter().map(|v| v.to_bits()).collect();
        for (i, (g, w)) in got.iter().zip(&want).enumerate() {
            assert_eq!(g, w, "{name}: elu({:e}): {g:#x} against {w:#x}", xs[i]);
        }
        for len in 0..70 {
            let mut v = xs[xs.len() - len..].to_vec();
            run(&mut v);
            for (g, w) in v.iter().zip(&want[want.len() - len..]) {
                assert_eq!(g.to_bits(), *w, "{name}: length {len}");
            }
        }
    }

    #[test]
    fn the_scalar_loop_is_the_scalar_function() {
        let xs: Vec<f32> = (0..1000).map(|i| (i as f32 - 500.0) / 50.0).collect();
        let mut v = xs.clone();
        elu_in_place_scalar(&mut v);
        for (x, y) in xs.iter().zip(&v) {
            assert_eq!(y.to_bits(), elu(*x).to_bits());
        }
    }
}
