//! A convolution's weight gradient without im2col: `dw[k][kdim] = dy^T cols`, one image,
//! read straight from the image and the output gradient, as [`crate::direct`] does for
//! the forward product.
//!
//! Bit-identical to the gemm path for the same reason: gemm 0.19 reduces each `dw`
//! value as one chain of fused multiply-adds over the output positions, in order and
//! from zero, in blocks whose length it derives from the cache sizes; the first block's
//! sum is stored (this product does not accumulate into `dw`) and each later one added.
//! [`gemm_block_len`] finds the block length per shape the way the forward kernel's does:
//! one image both ways, the first time a shape comes. [`plan`] takes it for the layers
//! where it is the faster: short im2col rows (conv1).

use crate::direct::{BlockCache, Isa, cpu_has_avx2_fma, same_bits};
use crate::direct512::cpu_has_avx512;
use crate::kernels::{ConvShape, weight_grad_image_gemm};

/// Lanes of one AVX2 vector: filters are computed eight at a time.
const LANES: usize = 8;

/// Block lengths found so far in this process.
static BLOCKS: BlockCache = BlockCache::new();

/// The longest im2col row whose weight gradient the direct kernel computes.
pub const MAX_KDIM: usize = 128;

/// The block length to compute shape `s`'s weight gradient with on the direct kernel,
/// or `None` where it stays on im2col + gemm: where [`gemm_block_len`] finds none, and
/// for rows longer than [`MAX_KDIM`]. The kernel reads the whole image and output
/// gradient once per tile of three im2col values, which pays for conv1's 75 values
/// and not for the others' 432-900. One image, best of 40 interleaved rounds, gemm
/// path against direct (`--example layers`): conv1 228 against 170 us, conv2 365
/// against 576, conv3 122 against 153, conv4 40 against 63.
///
/// Where the CPU has AVX-512 both sides run on it (gemm's AVX-512 kernels against
/// [`crate::wgrad512`]) and the split is the same: one image on a Zen 5 EPYC, quiet,
/// conv1 125 against 74 us, conv2 190 against 194, conv3 59 against 64, conv4 19
/// against 29.
pub fn plan(s: &ConvShape) -> Option<usize> {
    if s.kdim() > MAX_KDIM {
        return None;
    }
    gemm_block_len(s)
}

/// Whether the weight gradient of this shape can take the direct kernel: gemm has its
/// own kernels for a reduction over 1 or 2 positions and for a single filter or a
/// single im2col value (matrix-vector products).
pub fn eligible(s: &ConvShape) -> bool {
    s.positions() > 2 && s.kdim() > 1 && s.k > 1 && cpu_has_avx2_fma()
}

/// The block length (over output positions) for which the direct kernel gives gemm's
/// bits for shape `s` on this machine, or `None`. Found once per shape and process.
pub fn gemm_block_len(s: &ConvShape) -> Option<usize> {
    BLOCKS.get(s, probe)
}

fn probe(s: &ConvShape) -> Option<usize> {
    if !eligible(s) {
        return None;
    }
    let x = crate::direct::probe_values(s.x_len(), 0x51_7cc1_b727_220a);
    let dy = crate::direct::probe_values(s.y_len(), 0x2545_f491_4f6c_dd1d);
    let mut want = vec![0.0f32; s.w_len()];
    weight_grad_image_gemm(&x, &dy, s, &mut want, &mut Vec::new());
    let mut got = vec![0.0f32; s.w_len()];
    for kc in crate::direct::block_candidates(s.positions()) {
        weight_grad_image(&x, &dy, s, kc, &mut got);
        if same_bits(&got, &want) {
            return Some(kc);
        }
    }
    None
}

/// One image's weight gradient, `dw[f][j] = sum over positions q of dy[q][f] cols[q][j]`
/// (`dw` overwritten), reduced in blocks of `kc` positions, on the widest vectors this
/// CPU has (AVX-512 where it has it: [`crate::wgrad512`], the same bits). Only for
/// [`eligible`] shapes (panics otherwise).
pub fn weight_grad_image(x_img: &[f32], dy_img: &[f32], s: &ConvShape, kc: usize, dw: &mut [f32]) {
    weight_grad_image_on(Isa::best(), x_img, dy_img, s, kc, dw);
}

/// [`weight_grad_image`] on the kernel for `isa` (which this CPU must have: panics
/// otherwise).
#[expect(
    unsafe_code,
    reason = "the call into the AVX2 or AVX-512 kernel, after its checks"
)]
pub(crate) fn weight_grad_image_on(
    isa: Isa,
    x_img: &[f32],
    dy_img: &[f32],
    s: &ConvShape,
    kc: usize,
    dw: &mut [f32],
) {
    assert!(
        eligible(s),
        "direct weight gradient: unsupported shape {s:?}"
    );
    assert!(kc > 0, "direct weight gradient: a block of no positions");
    assert_eq!(x_img.len(), s.h * s.w * s.c);
    assert_eq!(dy_img.len(), s.positions() * s.k);
    assert_eq!(dw.len(), s.w_len());
    #[cfg(target_arch = "x86_64")]
    match isa {
        // SAFETY: `eligible` checked that this CPU has AVX2 and FMA, and the asserts
        // above give every buffer the length of its shape, which is all `image` reads
        // or writes.
        Isa::Avx2 => unsafe { x86::image(x_img, dy_img, s, kc, dw) },
        Isa::Avx512 => {
            assert!(cpu_has_avx512(), "direct weight gradient: no AVX-512 here");
            // SAFETY: as above, and AVX-512F checked just now.
            unsafe { crate::wgrad512::image(x_img, dy_img, s, kc, dw) }
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = isa;
}

#[cfg(target_arch = "x86_64")]
#[expect(
    unsafe_code,
    reason = "AVX2 intrinsics and unchecked loads in the inner loop of the weight gradient"
)]
mod x86 {
    use std::arch::x86_64::{
        __m256, __m256i, _mm256_broadcast_ss, _mm256_fmadd_ps, _mm256_loadu_ps, _mm256_maskload_ps,
        _mm256_setr_epi32, _mm256_setzero_ps, _mm256_storeu_ps,
    };

    use super::LANES;
    use crate::kernels::ConvShape;

    /// The load mask of a vector of filters starting at `lo` of `k`: its lanes below `k`.
    fn mask(lo: usize, k: usize) -> __m256i {
        let on = |l: usize| if lo + l < k { -1 } else { 0 };
        // SAFETY: no memory is touched; the caller runs with AVX2.
        unsafe { _mm256_setr_epi32(on(0), on(1), on(2), on(3), on(4), on(5), on(6), on(7)) }
    }

    /// [`super::weight_grad_image`] after its checks: blocks of up to three vectors of
    /// filters; for each, tiles of consecutive im2col values as wide as the registers
    /// allow (the accumulators, the block's vectors of `dy`, one broadcast input).
    ///
    /// # Safety
    /// AVX2 and FMA are available; `x`, `dy` and `dw` have the lengths of `s`'s image,
    /// one image's output and the weights.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn image(x: &[f32], dy: &[f32], s: &ConvShape, kc: usize, dw: &mut [f32]) {
        let (k, kdim) = (s.k, s.kdim());
        let kp = k.next_multiple_of(LANES);
        macro_rules! tiles {
            ($f:expr, $nv:literal, $wide:literal; $($p:literal)+) => {{
                let mut j = 0;
                while j < kdim {
                    let p = (kdim - j).min($wide);
                    // SAFETY: the caller's lengths; `j + p <= kdim` and `f + 8 nv <= kp`,
                    // with the lanes at or past `k` masked off.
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
        while f < kp {
            let nv = ((kp - f) / LANES).min(3);
            match nv {
                3 => tiles!(f, 3, 3; 1 2 3),
                2 => tiles!(f, 2, 5; 1 2 3 4 5),
                _ => tiles!(f, 1, 8; 1 2 3 4 5 6 7 8),
            }
            f += nv * LANES;
        }
    }

    /// im2col values `j..j + P`, filters `f..f + 8 NV`: for each `dw` value, block by
    /// block of `kc` positions, one FMA chain over the block's positions in order, from
    /// zero; the first block's sum stored, the later ones added: gemm's operations, in
    /// gemm's order.
    ///
    /// # Safety
    /// As [`image`], and `j + P <= kdim`, `f + 8 NV <= kp`.
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    unsafe fn tile<const P: usize, const NV: usize>(
        x: &[f32],
        dy: &[f32],
        s: &ConvShape,
        kc: usize,
        (j, f): (usize, usize),
        dw: &mut [f32],
    ) {
        let (k, kdim, run, ow, positions) = (s.k, s.kdim(), s.kw * s.c, s.ow(), s.positions());
        let step = s.stride * s.c;
        // Where im2col value `j + p` of a position lies, from the position's first value.
        let offset: [usize; P] = std::array::from_fn(|p| {
            let jj = j + p;
            (jj / run) * s.w * s.c + jj % run
        });
        let masks: [__m256i; NV] = std::array::from_fn(|v| mask(f + v * LANES, k));
        let mut q0 = 0;
        while q0 < positions {
            let q1 = (q0 + kc).min(positions);
            let mut acc = [[_mm256_setzero_ps(); NV]; P];
            // The block's positions, a stretch of one output row at a time.
            let mut q = q0;
            while q < q1 {
                let (oy, ox) = (q / ow, q % ow);
                let len = (ow - ox).min(q1 - q);
                let origin = (oy * s.stride * s.w + ox * s.stride) * s.c;
                // SAFETY: positions `q..q + len` are inside one output row, so the
                // input values read, `origin + t step + offset[p]` for `t < len`, are
                // inside the image; the gradients read, `(q + t) k + f + 8 v + l`, are
                // below `positions k` wherever their lane is not masked off.
                unsafe {
                    let xs: [*const f32; P] =
                        std::array::from_fn(|p| x.as_ptr().add(origin + offset[p]));
                    let dyp = dy.as_ptr().add(q * k + f);
                    if f + NV * LANES <= k {
                        chain::<P, NV, false>(xs, dyp, (step, k), &masks, len, &mut acc);
                    } else {
                        chain::<P, NV, true>(xs, dyp, (step, k), &masks, len, &mut acc);
                    }
                }
                q += len;
            }
            for (p, acc) in acc.iter().enumerate() {
                for (v, a) in acc.iter().enumerate() {
                    let mut lanes = [0.0f32; LANES];
                    // SAFETY: a local array of eight values.
                    unsafe { _mm256_storeu_ps(lanes.as_mut_ptr(), *a) };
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

    /// `len` positions of the FMA chains of one tile: at position `t`, the input value
    /// at `xs[p] + t step` times the filters' gradients at `dyp + t k + 8 v` (lanes
    /// `masks[v]` when `MASKED`: masked loads are slow on AMD, so whole vectors of
    /// filters go without), added to `acc[p][v]`. Its own function, with the
    /// accumulators in locals, so that LLVM keeps them in registers.
    ///
    /// # Safety
    /// AVX2 and FMA are available; every value named above is readable where its lane
    /// is on (every lane unless `MASKED`).
    #[target_feature(enable = "avx2,fma")]
    #[inline(never)]
    unsafe fn chain<const P: usize, const NV: usize, const MASKED: bool>(
        xs: [*const f32; P],
        dyp: *const f32,
        (step, k): (usize, usize),
        masks: &[__m256i; NV],
        len: usize,
        acc: &mut [[__m256; NV]; P],
    ) {
        let mut a = *acc;
        for t in 0..len {
            // SAFETY: the caller's promise, for `t < len`.
            unsafe {
                let g = dyp.add(t * k);
                let mut gv = [_mm256_setzero_ps(); NV];
                for (v, gv) in gv.iter_mut().enumerate() {
                    *gv = if MASKED {
                        _mm256_maskload_ps(g.add(v * LANES), masks[v])
                    } else {
                        _mm256_loadu_ps(g.add(v * LANES))
                    };
                }
                for (a, x) in a.iter_mut().zip(&xs) {
                    let xv: __m256 = _mm256_broadcast_ss(&*x.add(t * step));
                    for (a, g) in a.iter_mut().zip(&gv) {
                        *a = _mm256_fmadd_ps(*g, xv, *a);
                    }
                }
            }
        }
        *acc = a;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::direct::tests::{assert_same_bits, isas, pilotnet_shapes, shape};

    /// PilotNet's four layers and shapes with filters that are not whole vectors,
    /// reductions of one to several gemm blocks, strides 1-3.
    fn shapes() -> Vec<ConvShape> {
        let mut out = pilotnet_shapes();
        out.extend([
            shape(9, 40, 1, 4, 1, 3, 1),
            shape(11, 13, 3, 12, 3, 3, 2),
            shape(20, 23, 8, 8, 2, 3, 3),
            shape(40, 60, 2, 20, 3, 3, 1),
            shape(3, 4, 5, 3, 2, 2, 1),
        ]);
        out
    }

    #[test]
    fn the_direct_weight_gradient_gives_the_gemm_paths_bits() {
        if !cpu_has_avx2_fma() {
            assert!(shapes().iter().all(|s| plan(s).is_none()));
            return;
        }
        for (i, s) in shapes().iter().enumerate() {
            assert!(eligible(s), "{s:?}");
            let kc = gemm_block_len(s).unwrap_or_else(|| panic!("no block length for {s:?}"));
            let seed = 300 + i as u64;
            let x = crate::direct::probe_values(s.x_len(), seed);
            let dy = crate::direct::probe_values(s.y_len(), seed + 1);
            let mut want = vec![0.0; s.w_len()];
            weight_grad_image_gemm(&x, &dy, s, &mut want, &mut Vec::new());
            for isa in isas() {
                let mut got = vec![f32::NAN; s.w_len()];
                weight_grad_image_on(isa, &x, &dy, s, kc, &mut got);
                let what = format!("weight gradient {s:?} (block {kc}, {isa:?})");
                assert_same_bits(&got, &want, &what);
            }
        }
    }

    /// conv1's 3,038 positions are more than one gemm block: another block length gives
    /// other bits, so the probe tells them apart.
    #[test]
    fn another_block_length_gives_other_bits() {
        if !cpu_has_avx2_fma() {
            return;
        }
        let s = shape(66, 200, 3, 24, 5, 5, 2);
        let kc = gemm_block_len(&s).expect("conv1 has a block length");
        let x = crate::direct::probe_values(s.x_len(), 11);
        let dy = crate::direct::probe_values(s.y_len(), 12);
        let run = |kc| {
            let mut dw = vec![0.0; s.w_len()];
            weight_grad_image(&x, &dy, &s, kc, &mut dw);
            dw
        };
        let other = if kc == s.positions() {
            s.positions().div_ceil(2)
        } else {
            s.positions()
        };
        let (a, o) = (run(kc), run(other));
        assert!(a.iter().zip(&o).any(|(a, o)| a.to_bits() != o.to_bits()));
    }

    #[test]
    fn the_plan_takes_short_rows_only() {
        let [c1, c2, c3, c4, ..] = shapes()[..] else {
            unreachable!()
        };
        assert_eq!(plan(&c1).is_some(), cpu_has_avx2_fma());
        assert_eq!((plan(&c2), plan(&c3), plan(&c4)), (None, None, None));
    }

    #[test]
    fn gemms_own_kernels_are_never_replaced() {
        assert!(!eligible(&shape(2, 3, 2, 4, 2, 2, 1)));
        assert!(!eligible(&shape(5, 5, 2, 1, 3, 3, 1)));
        assert!(!eligible(&shape(5, 5, 1, 4, 1, 1, 1)));
    }
}
