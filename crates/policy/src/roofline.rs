//! How fast a training step could be on this machine: the arithmetic of one image's
//! step ([`step_flops`]) against the CPU's fused multiply-add peak, measured on the
//! threads of the caller's pool at once ([`fma_peak_gflops`]). Their ratio bounds the
//! training throughput that any float32 kernel can reach here without doing less
//! arithmetic (so without changing the numerics), whatever the framework; the same
//! for inference with one image's forward products ([`forward_flops`]).

use crate::direct::Isa;
use crate::model::Architecture;

/// Each layer's forward multiply-adds for one image: the convolutions', then the dense
/// layers' (the output layer last).
fn forward_macs(arch: &Architecture) -> (Vec<usize>, Vec<usize>) {
    let shapes = arch.conv_shapes(1);
    let convs: Vec<usize> = shapes
        .iter()
        .map(|s| s.positions() * s.kdim() * s.k)
        .collect();
    let (h, w, c) = arch.conv_output();
    let mut fan_in = h * w * c;
    let mut dense = Vec::with_capacity(arch.hidden.len() + 1);
    for &width in arch.hidden.iter().chain(&[1]) {
        dense.push(fan_in * width);
        fan_in = width;
    }
    (convs, dense)
}

/// Floating-point operations (two per multiply-add) of one image's training step as
/// [`crate::step`] computes it: every layer's forward product, its weight gradient and
/// its input gradient, except the first convolution's (nothing needs it). Only the
/// products: bias, ELU, dropout, loss and Adam are elementwise and add well under 1 %
/// for PilotNet.
pub fn step_flops(arch: &Architecture) -> f64 {
    let (convs, dense) = forward_macs(arch);
    let macs: usize = convs
        .iter()
        .enumerate()
        .map(|(l, m)| m * if l == 0 { 2 } else { 3 })
        .chain(dense.iter().map(|m| 3 * m))
        .sum();
    2.0 * macs as f64
}

/// Floating-point operations (two per multiply-add) of one image's inference: every
/// layer's forward product, as [`step_flops`] counts them (bias and ELU left out).
pub fn forward_flops(arch: &Architecture) -> f64 {
    let (convs, dense) = forward_macs(arch);
    2.0 * convs.iter().chain(&dense).sum::<usize>() as f64
}

/// Independent accumulators of the peak loop: more than an FMA's latency times its
/// throughput on any x86-64 core with FMA (5 x 2 at most), so the loop is bound by
/// throughput alone.
const CHAINS: usize = 12;

/// FMAs per chain in one timed run: about 25 ms at 4 GFMA/s per vector pipe.
const STEPS: usize = 4_000_000;

/// The float32 FMA peak of the caller's rayon pool, in GFLOP/s: every pool thread runs
/// register-resident FMA chains at the same time (`rayon::broadcast`) (so cores that
/// share their FMA units, such as hyper-threads, count once), best of three runs, on
/// the widest vectors this CPU has and the kernels run on (AVX-512 where it has it,
/// else AVX2: [`Isa::best`]). `None` on a CPU without AVX2 and FMA, where the kernels of
/// this crate do not run either.
pub fn fma_peak_gflops() -> Option<f64> {
    if !crate::direct::cpu_has_avx2_fma() {
        return None;
    }
    let isa = Isa::best();
    let threads = rayon::current_num_threads();
    let flops = (threads * CHAINS * STEPS * lanes(isa) * 2) as f64;
    let best = (0..3)
        .map(|_| {
            let t0 = std::time::Instant::now();
            std::hint::black_box(rayon::broadcast(|_| fma_chains(isa, STEPS)));
            t0.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min);
    Some(flops / best / 1e9)
}

/// Lanes of one vector of `isa`.
fn lanes(isa: Isa) -> usize {
    match isa {
        Isa::Avx2 => 8,
        Isa::Avx512 => 16,
    }
}

/// [`CHAINS`] vectors of `isa`, each lane `steps` times `a = a * M + 1/64` from zero,
/// summed over chains, then lanes in order: a value [`fma_chains_expected`] predicts,
/// so a test can tell that every FMA ran. Only where the CPU has `isa` (panics
/// otherwise).
#[expect(
    unsafe_code,
    reason = "the call into the AVX2 or AVX-512 loop, after its check"
)]
pub(crate) fn fma_chains(isa: Isa, steps: usize) -> f32 {
    assert!(
        crate::direct::cpu_has_avx2_fma(),
        "the FMA peak loop needs AVX2 and FMA"
    );
    #[cfg(target_arch = "x86_64")]
    match isa {
        // SAFETY: checked above that the CPU has AVX2 and FMA; the loop touches no memory.
        Isa::Avx2 => unsafe { x86::chains(steps) },
        Isa::Avx512 => {
            assert!(
                crate::direct512::cpu_has_avx512(),
                "the AVX-512 peak loop needs AVX-512F"
            );
            // SAFETY: AVX-512F checked just now; the loop touches no memory.
            unsafe { x86::chains512(steps) }
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = (isa, steps);
        unreachable!("cpu_has_avx2_fma is false off x86-64")
    }
}

/// The multiplier of the peak loop: below 1, so every chain converges to a fixed point
/// instead of overflowing.
const M: f32 = 0.5;
/// The addend of the peak loop.
const ADD: f32 = 1.0 / 64.0;

#[cfg(target_arch = "x86_64")]
#[expect(
    unsafe_code,
    reason = "AVX2 and AVX-512 intrinsics in the FMA peak loop"
)]
mod x86 {
    use std::arch::x86_64::{
        _mm256_add_ps, _mm256_fmadd_ps, _mm256_set1_ps, _mm256_setzero_ps, _mm256_storeu_ps,
    };

    use super::{ADD, CHAINS, M};

    /// [`super::fma_chains`] after its check that the CPU has AVX2 and FMA.
    #[target_feature(enable = "avx2,fma")]
    pub(super) fn chains(steps: usize) -> f32 {
        let (m, add) = (_mm256_set1_ps(M), _mm256_set1_ps(ADD));
        let mut acc = [_mm256_setzero_ps(); CHAINS];
        for _ in 0..steps {
            for a in &mut acc {
                *a = _mm256_fmadd_ps(*a, m, add);
            }
            // Keeps LLVM from folding the steps (it cannot see through an asm).
            for a in &mut acc {
                let mut v = *a;
                // SAFETY: an empty asm on a register.
                unsafe {
                    std::arch::asm!(
                        "/* {0} */",
                        inout(ymm_reg) v,
                        options(pure, nomem, nostack, preserves_flags)
                    );
                }
                *a = v;
            }
        }
        let mut sum = _mm256_setzero_ps();
        for a in acc {
            sum = _mm256_add_ps(sum, a);
        }
        let mut lanes = [0.0f32; 8];
        // SAFETY: a local array of eight values.
        unsafe { _mm256_storeu_ps(lanes.as_mut_ptr(), sum) };
        lanes.iter().sum()
    }

    /// [`super::fma_chains`] on AVX-512, after its check that the CPU has AVX-512F.
    #[target_feature(enable = "avx512f")]
    pub(super) fn chains512(steps: usize) -> f32 {
        use std::arch::x86_64::{
            _mm512_add_ps, _mm512_fmadd_ps, _mm512_set1_ps, _mm512_setzero_ps, _mm512_storeu_ps,
        };
        let (m, add) = (_mm512_set1_ps(M), _mm512_set1_ps(ADD));
        let mut acc = [_mm512_setzero_ps(); CHAINS];
        for _ in 0..steps {
            for a in &mut acc {
                *a = _mm512_fmadd_ps(*a, m, add);
            }
            for a in &mut acc {
                let mut v = *a;
                // SAFETY: an empty asm on a register.
                unsafe {
                    std::arch::asm!(
                        "/* {0} */",
                        inout(zmm_reg) v,
                        options(pure, nomem, nostack, preserves_flags)
                    );
                }
                *a = v;
            }
        }
        let mut sum = _mm512_setzero_ps();
        for a in acc {
            sum = _mm512_add_ps(sum, a);
        }
        let mut lanes = [0.0f32; 16];
        // SAFETY: a local array of sixteen values.
        unsafe { _mm512_storeu_ps(lanes.as_mut_ptr(), sum) };
        lanes.iter().sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// What [`fma_chains`] returns on `isa` for `steps`, computed in plain scalar code.
    fn fma_chains_expected(isa: Isa, steps: usize) -> f32 {
        let mut a = 0.0f32;
        for _ in 0..steps {
            a = a.mul_add(M, ADD);
        }
        // Every lane of every chain holds `a`; the sum is over vectors, then lanes.
        let mut v = 0.0f32;
        for _ in 0..CHAINS {
            v += a;
        }
        let mut s = 0.0f32;
        for _ in 0..lanes(isa) {
            s += v;
        }
        s
    }

    #[test]
    fn pilotnets_step_and_inference_are_the_products_counted_by_hand() {
        // Forward multiply-adds per image: conv1 3,038 positions x 75 x 24, conv2 658 x
        // 600 x 36, conv3 110 x 900 x 48, conv4 60 x 432 x 64; dense 3,840 x 100,
        // 100 x 50, 50 x 10, 10 x 1.
        let convs = [
            3038 * 75 * 24,
            658 * 600 * 36,
            110 * 900 * 48,
            60 * 432 * 64,
        ];
        let dense = 3840 * 100 + 100 * 50 + 50 * 10 + 10;
        // Backward: a weight gradient for every layer, an input gradient for all but conv1.
        let macs = 3 * convs.iter().sum::<usize>() - convs[0] + 3 * dense;
        assert_eq!(macs, 73_976_370);
        assert_eq!(step_flops(&Architecture::default()), 2.0 * macs as f64);
        let forward = convs.iter().sum::<usize>() + dense;
        assert_eq!(forward, 26_481_590);
        assert_eq!(
            forward_flops(&Architecture::default()),
            2.0 * forward as f64
        );
    }

    #[test]
    fn the_peak_loop_runs_every_fma() {
        if !crate::direct::cpu_has_avx2_fma() {
            eprintln!("SKIPPED: this CPU has no AVX2 and FMA");
            return;
        }
        // 1/64 / (1 - 1/2) = 1/32 is the fixed point: a few steps have not reached it,
        // so the value tells the step count; after 0 steps every chain is zero.
        for isa in crate::direct::tests::isas() {
            for steps in [0, 1, 2, 3, 7, 20] {
                assert_eq!(
                    fma_chains(isa, steps).to_bits(),
                    fma_chains_expected(isa, steps).to_bits(),
                    "{steps} steps on {isa:?}"
                );
            }
            assert_ne!(fma_chains(isa, 3), fma_chains(isa, 4));
        }
    }

    #[test]
    fn the_peak_is_a_positive_rate_where_the_kernels_run() {
        let peak = fma_peak_gflops();
        assert_eq!(peak.is_some(), crate::direct::cpu_has_avx2_fma());
        if let Some(p) = peak {
            assert!(p.is_finite() && p > 0.0, "{p}");
        }
    }
}
