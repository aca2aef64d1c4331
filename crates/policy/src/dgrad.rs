//! A convolution's input gradient without its `dcols` matrix: `dx = col2im(dy w)`, one
//! image, each tile of output positions' rows of `dy w` computed into a buffer that
//! stays in the L1 cache and added into `dx` at once, instead of gemm writing the whole
//! matrix (1.6 MB for PilotNet's conv2, more than the L2 cache) and col2im reading it
//! back.
//!
//! Bit-identical to the gemm path, as [`crate::direct`] and [`crate::wgrad`] are: gemm
//! 0.19 reduces each `dcols` value as one chain of fused multiply-adds over the filters,
//! in order and from zero, in blocks whose length it derives from the cache sizes (the
//! first block's sum stored, each later one added); col2im then adds the rows into `dx`
//! position by position, in order. This kernel does both with the same operations in
//! the same order: every `dx` value still receives its terms position by position,
//! because a tile's rows are added in order and tiles come in order. [`gemm_block_len`]
//! finds the block length per shape (one image both ways, the first time a shape
//! comes); [`plan`] takes the kernel for the layers where it is the faster.

use crate::direct::{BlockCache, cpu_has_avx2_fma, same_bits};
use crate::direct512::cpu_has_avx512;
use crate::kernels::{ConvShape, input_grad_image_gemm};

/// Lanes of one AVX2 vector: a `dcols` row is computed eight values at a time.
const LANES: usize = 8;

/// Output positions per tile: the rows of `dy w` computed together, sharing each load
/// of the filters (six positions times two vectors fill twelve of the sixteen vector
/// registers with accumulators, as gemm's own kernel does).
const TILE: usize = 6;

/// Block lengths found so far in this process.
static BLOCKS: BlockCache = BlockCache::new();

/// The block length to compute shape `s`'s input gradient with on the direct kernel, or
/// `None` where it stays on gemm and col2im: where [`gemm_block_len`] finds none.
/// Measured on one image (`--example layers`, fourth table; AVX2, best of 40 rounds,
/// gemm and col2im against direct), it is the faster for each of PilotNet's layers
/// that has an input gradient: conv2 378-384 against 345-357 us, conv3 123 against
/// 116-119, conv4 41 against 37-38.
///
/// Where the CPU has AVX-512F, gemm runs its AVX-512 kernels (the workspace builds it
/// with its `x86-v4` feature) and is the faster for all three against this AVX2 kernel
/// (one image on a Zen 5 EPYC, quiet: conv2 181 against 276 us, conv3 59 against 92,
/// conv4 20 against 31), so there the input gradient stays on gemm and col2im.
pub fn plan(s: &ConvShape) -> Option<usize> {
    if cpu_has_avx512() {
        return None;
    }
    gemm_block_len(s)
}

/// Whether the input gradient of this shape can take the direct kernel. The conditions
/// mirror gemm's dispatch for its product `dcols[p x kdim] = dy[p x k] w[k x kdim]`: its
/// own kernels for a reduction over 1 or 2 filters, for a single output position or a
/// single im2col value (matrix-vector products) and for products of at most 256 values
/// (horizontal dot products, another order).
pub fn eligible(s: &ConvShape) -> bool {
    let (p, kdim, k) = (s.positions(), s.kdim(), s.k);
    k > 2 && p > 1 && kdim > 1 && p * kdim > 16 * 16 && cpu_has_avx2_fma()
}

/// The block length (over filters) for which the direct kernel gives gemm's bits for
/// shape `s` on this machine, or `None`. Found once per shape and process.
pub fn gemm_block_len(s: &ConvShape) -> Option<usize> {
    BLOCKS.get(s, probe)
}

fn probe(s: &ConvShape) -> Option<usize> {
    if !eligible(s) {
        return None;
    }
    let dy = crate::direct::probe_values(s.y_len(), 0x1f83_d9ab_fb41_bd6b);
    let w = crate::direct::probe_values(s.w_len(), 0x5be0_cd19_137e_2179);
    let mut want = vec![0.0f32; s.x_len()];
    input_grad_image_gemm(&dy, &w, s, &mut want, &mut Vec::new());
    let mut got = vec![0.0f32; s.x_len()];
    for kc in crate::direct::block_candidates(s.k) {
        input_grad_image(&dy, &w, s, kc, &mut got, &mut Vec::new());
        if same_bits(&got, &want) {
            return Some(kc);
        }
    }
    None
}

/// One image's input gradient, `dx = col2im(dy w)` (`dx` overwritten), each `dcols`
/// value reduced over the filters in blocks of `kc`, with `rows` as scratch (grown as
/// needed, kept by the caller so that it is not allocated per image; every value read
/// is written first). Only for [`eligible`] shapes (panics otherwise).
#[expect(
    unsafe_code,
    reason = "the call into the AVX2 kernel, after its checks"
)]
pub fn input_grad_image(
    dy_img: &[f32],
    w: &[f32],
    s: &ConvShape,
    kc: usize,
    dx_img: &mut [f32],
    rows: &mut Vec<f32>,
) {
    assert!(
        eligible(s),
        "direct input gradient: unsupported shape {s:?}"
    );
    assert!(kc > 0, "direct input gradient: a block of no filters");
    assert_eq!(dy_img.len(), s.positions() * s.k);
    assert_eq!(w.len(), s.w_len());
    assert_eq!(dx_img.len(), s.h * s.w * s.c);
    dx_img.fill(0.0);
    if rows.len() < TILE * s.kdim() {
        rows.resize(TILE * s.kdim(), 0.0);
    }
    #[cfg(target_arch = "x86_64")]
    // SAFETY: `eligible` checked that this CPU has AVX2 and FMA, and the asserts above
    // give every buffer the length of its shape, which is all `image` reads or writes;
    // `rows` holds at least `TILE` rows of `kdim`.
    unsafe {
        x86::image(dy_img, w, s, kc, rows, dx_img);
    }
}

#[cfg(target_arch = "x86_64")]
#[expect(
    unsafe_code,
    reason = "AVX2 intrinsics and unchecked loads in the inner loop of the input gradient"
)]
mod x86 {
    use std::arch::x86_64::{
        __m256, __m256i, _mm256_add_ps, _mm256_broadcast_ss, _mm256_fmadd_ps, _mm256_loadu_ps,
        _mm256_maskload_ps, _mm256_setr_epi32, _mm256_setzero_ps, _mm256_storeu_ps,
    };

    use super::{LANES, TILE};
    use crate::kernels::ConvShape;

    /// [`super::input_grad_image`] after its checks, `dx` zeroed: tiles of up to
    /// [`TILE`] consecutive output positions (running on across output rows), in
    /// order; for each, its rows of `dy w` into `rows`, two vectors of values at a
    /// time (then one, then a masked last one), and then the rows added into `dx`, in
    /// order.
    ///
    /// # Safety
    /// AVX2 and FMA are available; `dy`, `w` and `dx` have the lengths of one image's
    /// output, the weights and one image of `s`; `rows` holds at least `TILE * kdim`
    /// values.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn image(
        dy: &[f32],
        w: &[f32],
        s: &ConvShape,
        kc: usize,
        rows: &mut [f32],
        dx: &mut [f32],
    ) {
        let (positions, kdim) = (s.positions(), s.kdim());
        // The values `j..j + 8 nv` of the rows of the tile of `np` positions from `pos`.
        macro_rules! tile {
            ($pos:expr, $np:expr, $j:expr, $nv:literal, $masked:literal) => {
                // SAFETY: the caller's lengths; `pos + np <= positions`, and the values
                // `j..j + 8 nv` are below `kdim` (or masked off past it).
                unsafe {
                    match $np {
                        1 => tile::<1, $nv, $masked>(dy, w, s, kc, ($pos, $j), rows),
                        2 => tile::<2, $nv, $masked>(dy, w, s, kc, ($pos, $j), rows),
                        3 => tile::<3, $nv, $masked>(dy, w, s, kc, ($pos, $j), rows),
                        4 => tile::<4, $nv, $masked>(dy, w, s, kc, ($pos, $j), rows),
                        5 => tile::<5, $nv, $masked>(dy, w, s, kc, ($pos, $j), rows),
                        _ => tile::<6, $nv, $masked>(dy, w, s, kc, ($pos, $j), rows),
                    }
                }
            };
        }
        let mut pos = 0;
        while pos < positions {
            let np = (positions - pos).min(TILE);
            let mut j = 0;
            while j + 2 * LANES <= kdim {
                tile!(pos, np, j, 2, false);
                j += 2 * LANES;
            }
            if j + LANES <= kdim {
                tile!(pos, np, j, 1, false);
                j += LANES;
            }
            if j < kdim {
                tile!(pos, np, j, 1, true);
            }
            // SAFETY: the caller's lengths, and `pos + np <= positions`.
            unsafe { scatter(s, pos, np, rows, dx) };
            pos += np;
        }
    }

    /// The load mask of the values from `j` of `kdim`: the lanes below `kdim`.
    fn mask(j: usize, kdim: usize) -> __m256i {
        let on = |l: usize| if j + l < kdim { -1 } else { 0 };
        // SAFETY: no memory is touched; the caller runs with AVX2.
        unsafe { _mm256_setr_epi32(on(0), on(1), on(2), on(3), on(4), on(5), on(6), on(7)) }
    }

    /// Positions `pos..pos + P`, `dcols` values `j..j + 8 NV` (the lanes past `kdim`
    /// masked off when `MASKED`): block by block of `kc` filters, one FMA chain over
    /// the block's filters in order, from zero; the first block's sum stored into
    /// `rows`, the later ones added: gemm's operations, in gemm's order.
    ///
    /// # Safety
    /// As [`image`], `pos + P <= positions`, and `j + 8 NV <= kdim` unless `MASKED`
    /// (then `NV == 1` and `j < kdim`).
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    unsafe fn tile<const P: usize, const NV: usize, const MASKED: bool>(
        dy: &[f32],
        w: &[f32],
        s: &ConvShape,
        kc: usize,
        (pos, j): (usize, usize),
        rows: &mut [f32],
    ) {
        let (k, kdim) = (s.k, s.kdim());
        let m = mask(j, kdim);
        // The masked tail's sums go through a local array, its real lanes into `rows`.
        let mut lanes = [0.0f32; TILE * LANES];
        let mut f0 = 0;
        while f0 < k {
            let f1 = (f0 + kc).min(k);
            // SAFETY: the gradients read, `(pos + p) k + f` for `p < P` and `f < k`, are
            // inside the image's output; the weights read, `f kdim + j + 8 v + l`, are
            // inside the weights wherever their lane is on (the caller's promise); the
            // sums go to values `j..j + 8 NV <= kdim` of rows `p < P <= TILE`, or to
            // the `P` rows of eight of `lanes`.
            unsafe {
                let dyp = dy.as_ptr().add(pos * k + f0);
                let wp = w.as_ptr().add(f0 * kdim + j);
                let out = if MASKED {
                    (lanes.as_mut_ptr(), LANES, false)
                } else {
                    (rows.as_mut_ptr().add(j), kdim, f0 > 0)
                };
                chain::<P, NV, MASKED>(dyp, wp, (k, kdim), m, f1 - f0, out);
            }
            if MASKED {
                for p in 0..P {
                    let out = &mut rows[p * kdim + j..(p + 1) * kdim];
                    for (o, l) in out.iter_mut().zip(&lanes[p * LANES..]) {
                        *o = if f0 == 0 { *l } else { *o + l };
                    }
                }
            }
            f0 = f1;
        }
    }

    /// `len` filters of the FMA chains of one tile, from zero: at filter `t`, the
    /// output gradient at `dyp + p k + t` (position `p`) times the weights at
    /// `wp + t kdim + 8 v` (lanes `m` when `MASKED`); each sum then stored at
    /// `out + p stride + 8 v`, or added to the value there when `add`. Its own
    /// function, with the accumulators in locals, so that LLVM keeps them in registers.
    ///
    /// # Safety
    /// AVX2 and FMA are available; every value named above is readable where its lane
    /// is on, and the `P` rows of `8 NV` values at `out` are writable.
    #[target_feature(enable = "avx2,fma")]
    #[inline(never)]
    unsafe fn chain<const P: usize, const NV: usize, const MASKED: bool>(
        dyp: *const f32,
        wp: *const f32,
        (k, kdim): (usize, usize),
        m: __m256i,
        len: usize,
        (out, stride, add): (*mut f32, usize, bool),
    ) {
        let mut a = [[_mm256_setzero_ps(); NV]; P];
        for t in 0..len {
            // SAFETY: the caller's promise, for `t < len`.
            unsafe {
                let wt = wp.add(t * kdim);
                let mut wv = [_mm256_setzero_ps(); NV];
                for (v, w) in wv.iter_mut().enumerate() {
                    *w = if MASKED {
                        _mm256_maskload_ps(wt.add(v * LANES), m)
                    } else {
                        _mm256_loadu_ps(wt.add(v * LANES))
                    };
                }
                for (p, a) in a.iter_mut().enumerate() {
                    let g: __m256 = _mm256_broadcast_ss(&*dyp.add(p * k + t));
                    for (a, w) in a.iter_mut().zip(&wv) {
                        *a = _mm256_fmadd_ps(g, *w, *a);
                    }
                }
            }
        }
        for (p, a) in a.iter().enumerate() {
            for (v, a) in a.iter().enumerate() {
                // SAFETY: the caller's promise.
                unsafe {
                    let o = out.add(p * stride + v * LANES);
                    let sum = if add {
                        _mm256_add_ps(_mm256_loadu_ps(o), *a)
                    } else {
                        *a
                    };
                    _mm256_storeu_ps(o, sum);
                }
            }
        }
    }

    /// col2im for the rows of positions `pos..pos + np`, in order: each row's kernel
    /// rows added into `dx` under the position's window, eight values at a time.
    ///
    /// # Safety
    /// AVX2 is available; `dx` is one image of `s`, `rows` holds `np` rows of `kdim`,
    /// and `pos + np <= positions`.
    #[target_feature(enable = "avx2,fma")]
    unsafe fn scatter(s: &ConvShape, pos: usize, np: usize, rows: &[f32], dx: &mut [f32]) {
        let (ow, run, kdim) = (s.ow(), s.kw * s.c, s.kdim());
        let whole = run / LANES * LANES;
        for (q, row) in (pos..pos + np).zip(rows.chunks_exact(kdim)) {
            let (oy, ox) = (q / ow, q % ow);
            for (ky, part) in row.chunks_exact(run).enumerate() {
                let dst = ((oy * s.stride + ky) * s.w + ox * s.stride) * s.c;
                let out = &mut dx[dst..dst + run];
                for i in (0..whole).step_by(LANES) {
                    // SAFETY: `i + 8 <= run`, the length of both slices.
                    unsafe {
                        let d = out.as_mut_ptr().add(i);
                        let v = _mm256_loadu_ps(part.as_ptr().add(i));
                        _mm256_storeu_ps(d, _mm256_add_ps(_mm256_loadu_ps(d), v));
                    }
                }
                for (d, v) in out[whole..].iter_mut().zip(&part[whole..]) {
                    *d += v;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::direct::tests::{assert_same_bits, pilotnet_shapes, shape};

    /// PilotNet's four layers and shapes with rows that are not whole vectors, filters
    /// from 3 up, strides 1-3, a last tile cut short.
    fn shapes() -> Vec<ConvShape> {
        let mut out = pilotnet_shapes();
        out.extend([
            shape(9, 40, 1, 4, 1, 3, 1),
            shape(11, 13, 3, 12, 3, 3, 2),
            shape(20, 23, 8, 8, 2, 3, 3),
            shape(40, 60, 2, 20, 3, 3, 1),
            shape(9, 31, 5, 3, 4, 5, 1),
            shape(8, 7, 7, 40, 2, 2, 2),
        ]);
        out
    }

    #[test]
    fn the_direct_input_gradient_gives_the_gemm_paths_bits() {
        if !cpu_has_avx2_fma() {
            assert!(shapes().iter().all(|s| plan(s).is_none()));
            return;
        }
        for (i, s) in shapes().iter().enumerate() {
            assert!(eligible(s), "{s:?}");
            let kc = gemm_block_len(s).unwrap_or_else(|| panic!("no block length for {s:?}"));
            let seed = 500 + i as u64;
            let dy = crate::direct::probe_values(s.y_len(), seed);
            let w = crate::direct::probe_values(s.w_len(), seed + 1);
            let mut want = vec![0.0; s.x_len()];
            input_grad_image_gemm(&dy, &w, s, &mut want, &mut Vec::new());
            let mut got = vec![f32::NAN; s.x_len()];
            input_grad_image(&dy, &w, s, kc, &mut got, &mut Vec::new());
            assert_same_bits(&got, &want, &format!("input gradient {s:?} (block {kc})"));
        }
    }

    /// A reduction split into blocks gives other bits than one chain, so the probe can
    /// tell block lengths apart (PilotNet's filters fit in one block).
    #[test]
    fn another_block_length_gives_other_bits() {
        if !cpu_has_avx2_fma() {
            return;
        }
        let s = shape(5, 22, 48, 64, 3, 3, 1);
        assert_eq!(gemm_block_len(&s), Some(64));
        let dy = crate::direct::probe_values(s.y_len(), 21);
        let w = crate::direct::probe_values(s.w_len(), 22);
        let run = |kc| {
            let mut dx = vec![0.0; s.x_len()];
            input_grad_image(&dy, &w, &s, kc, &mut dx, &mut Vec::new());
            dx
        };
        let (a, o) = (run(64), run(32));
        assert!(a.iter().zip(&o).any(|(a, o)| a.to_bits() != o.to_bits()));
    }

    #[test]
    fn the_plan_takes_every_layer_with_an_input_gradient_unless_gemm_has_avx512() {
        let [_, c2, c3, c4, ..] = shapes()[..] else {
            unreachable!()
        };
        for s in [c2, c3, c4] {
            let direct = cpu_has_avx2_fma() && !cpu_has_avx512();
            assert_eq!(plan(&s).is_some(), direct, "{s:?}");
            // The kernel itself stays usable (and tested) where the plan passes it by.
            assert_eq!(gemm_block_len(&s).is_some(), cpu_has_avx2_fma(), "{s:?}");
        }
    }

    #[test]
    fn gemms_own_kernels_are_never_replaced() {
        // Two filters (gemm's outer-product kernel), one position, one im2col value,
        // and a product of at most 256 values.
        assert!(!eligible(&shape(9, 9, 3, 2, 3, 3, 1)));
        assert!(!eligible(&shape(3, 3, 4, 8, 3, 3, 1)));
        assert!(!eligible(&shape(9, 9, 1, 8, 1, 1, 1)));
        assert!(!eligible(&shape(4, 4, 2, 8, 3, 3, 1)));
    }
}
