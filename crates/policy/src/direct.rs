//! Direct convolution: the forward product of [`crate::kernels::conv_forward_image`]
//! read straight from the image, without writing its im2col matrix and without the
//! gemm crate packing that matrix again. For PilotNet's first layer (an im2col row of
//! 75 values against 24 filters) the copies cost more than the arithmetic.
//!
//! Bit-identical to the gemm path, by construction and checked at run time. gemm 0.19
//! reduces each output as one chain of fused multiply-adds over its im2col row, in
//! order and from zero, in blocks of `kc` values whose length it derives from the
//! cache sizes; each block's chain is added to the output, which starts as the bias.
//! This kernel does the same operations in the same order for each output, only with
//! the operands loaded from where they already lie. Which block length gemm takes for
//! a shape on this machine is not part of its interface, so [`gemm_block_len`] finds
//! it: the first time it meets a shape it runs one image both ways and keeps the block
//! length that gives gemm's bits, or the gemm path where none does. [`plan`] then
//! takes the direct kernel only for the layers where it is the faster.
//!
//! x86-64 with AVX2 and FMA (checked at run time), on sixteen-lane AVX-512 vectors where
//! the CPU has them ([`crate::direct512`], the same bits); everything else takes the
//! gemm path.

use std::sync::Mutex;

use crate::kernels::{ConvShape, conv_product_image_gemm};

/// Lanes of one AVX2 vector: filters are computed eight at a time.
const LANES: usize = 8;

/// Output positions per filter from which the direct kernel pays (see [`plan`]).
pub const MIN_POSITIONS_PER_FILTER: usize = 8;

/// Block lengths found so far in this process, by shape without its batch size (what a
/// block length depends on): one per kernel.
pub(crate) struct BlockCache(Mutex<Vec<(ShapeKey, Option<usize>)>>);

type ShapeKey = (usize, usize, usize, usize, usize, usize, usize);

impl BlockCache {
    pub(crate) const fn new() -> Self {
        Self(Mutex::new(Vec::new()))
    }

    /// The cached block length of `s`, or `probe`'s for one image of it, kept.
    pub(crate) fn get(
        &self,
        s: &ConvShape,
        probe: fn(&ConvShape) -> Option<usize>,
    ) -> Option<usize> {
        let key = (s.h, s.w, s.c, s.k, s.kh, s.kw, s.stride);
        let mut found = self
            .0
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        if let Some(&(_, kc)) = found.iter().find(|(k, _)| *k == key) {
            return kc;
        }
        let kc = probe(&ConvShape { n: 1, ..*s });
        found.push((key, kc));
        kc
    }
}

static BLOCKS: BlockCache = BlockCache::new();

/// The block length to run shape `s` with on the direct kernel, or `None` where it
/// stays on im2col + gemm: where [`gemm_block_len`] finds none, and where the direct
/// kernel does not pay. Its filters are a transposed copy, made once for the `s.n`
/// images of a batch (once per frame at inference, frame by frame), while what it
/// saves (writing and packing the im2col matrix) grows with the batch's output
/// positions; so it takes the shapes with at least [`MIN_POSITIONS_PER_FILTER`]
/// positions per filter over the batch. Measured on one image (AVX2, 2 cores, best of
/// 40 rounds, gemm path against direct, plus the transposition): PilotNet's conv1
/// (3,038 positions, 24 filters) 211-216 against 136-137 us + 0.6; conv2 (658, 36)
/// 436-446 against 382-386 + 6; conv3 (110, 48) 120-122 against 110-113 + 11; conv4
/// (60, 64) 44 against 36-38 + 7. So conv1 and conv2 take it at every batch size, conv3
/// from 4 images and conv4 from 9 (a training batch). Either way the bits are the same.
///
/// Where the CPU has AVX-512 both sides run on it (gemm's AVX-512 kernels against
/// [`crate::direct512`]) and the split is about the same: one image on a Zen 5 EPYC,
/// quiet, conv1 111 against 80 us + 0.4, conv2 206 against 177 + 4, conv3 58 against
/// 44 + 8, conv4 21 against 16 + 5 (so conv3 one frame at a time would gain 6 us there).
pub fn plan(s: &ConvShape) -> Option<usize> {
    if s.n * s.positions() < MIN_POSITIONS_PER_FILTER * s.k {
        return None;
    }
    gemm_block_len(s)
}

/// The block length for which the direct kernel gives gemm's bits for shape `s` on
/// this machine, or `None` (a CPU without AVX2 and FMA, a shape gemm sends to another
/// kernel, or no block length that matches). Found once per shape and process, by
/// running one image of made-up values both ways.
pub fn gemm_block_len(s: &ConvShape) -> Option<usize> {
    BLOCKS.get(s, probe)
}

/// Whether this shape can take the direct kernel at all. The conditions mirror gemm's
/// dispatch: it has its own kernels for rows of 1 or 2 values, for a single output
/// position (a matrix-vector product) and for products of at most 16 x 16 outputs
/// (horizontal dot products, another order).
pub fn eligible(s: &ConvShape) -> bool {
    let (kdim, p, k) = (s.kdim(), s.positions(), s.k);
    kdim >= 3 && p > 1 && k > 0 && p * k > 16 * 16 && cpu_has_avx2_fma()
}

/// Whether this CPU runs the AVX2 + FMA kernels (never, off x86-64).
pub(crate) fn cpu_has_avx2_fma() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// The block lengths gemm 0.19 may take for a reduction of `depth` values, longest
/// first: the whole of it; `depth / n` rounded up for `n` equal blocks of at least
/// 512 (its cache-derived split, allowing blocks down to 256 for a margin); and blocks
/// of exactly 512 (its split for products of at most 64 x 64 outputs).
pub(crate) fn block_candidates(depth: usize) -> Vec<usize> {
    let mut out: Vec<usize> = (1..=depth.div_ceil(256))
        .map(|n| depth.div_ceil(n))
        .chain([512.min(depth)])
        .collect();
    out.sort_unstable_by(|a, b| b.cmp(a));
    out.dedup();
    out
}

fn probe(s: &ConvShape) -> Option<usize> {
    if !eligible(s) {
        return None;
    }
    let x = probe_values(s.x_len(), 0x9e37_79b9_7f4a_7c15);
    let w: Vec<f32> = probe_values(s.w_len(), 0x6a09_e667_f3bc_c908)
        .iter()
        .map(|v| v * 0.1)
        .collect();
    let b = probe_values(s.k, 0xbb67_ae85_84ca_a73b);
    let mut want = vec![0.0f32; s.y_len()];
    let mut cols = Vec::new();
    conv_product_image_gemm(&x, &w, &b, s, &mut want, &mut cols);
    let mut got = vec![0.0f32; s.y_len()];
    for kc in block_candidates(s.kdim()) {
        let filters = Filters::new(&w, s, kc);
        conv_forward_image(&x, &filters, &b, s, &mut got);
        if same_bits(&got, &want) {
            return Some(kc);
        }
    }
    None
}

/// Whether two outputs are the same bit for bit (what a probe asks of a kernel).
pub(crate) fn same_bits(a: &[f32], b: &[f32]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(a, b)| a.to_bits() == b.to_bits())
}

/// Made-up values for a probe: full mantissas of both signs in [-0.5, 0.5), so that
/// sums in another order or with another rounding differ in some output.
pub(crate) fn probe_values(len: usize, seed: u64) -> Vec<f32> {
    let mut state = seed;
    (0..len)
        .map(|_| {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            ((state >> 40) as f32 / (1u64 << 24) as f32) - 0.5
        })
        .collect()
}

/// A layer's filters laid out for the direct kernel: `[kdim][kp]`, each im2col
/// position's weights for every filter side by side (one vector load per 8 filters),
/// `kp` the filter count rounded up to whole vectors with zeros; and the block length
/// to reduce in ([`plan`], [`gemm_block_len`]).
#[derive(Debug, Clone)]
pub struct Filters {
    pub(crate) wt: Vec<f32>,
    pub(crate) kp: usize,
    pub(crate) kc: usize,
}

impl Filters {
    /// From `w` as `[k][kdim]` and a block length of [`plan`] or [`gemm_block_len`].
    pub fn new(w: &[f32], s: &ConvShape, kc: usize) -> Self {
        let (k, kdim) = (s.k, s.kdim());
        assert_eq!(w.len(), k * kdim);
        assert!(kc > 0, "direct convolution: a block of no values");
        let kp = k.next_multiple_of(LANES);
        let mut wt = vec![0.0f32; kdim * kp];
        // Row by row of the result: its writes in order, its reads one value from
        // each filter, the same cache lines again for the next row.
        for (j, row) in wt.chunks_exact_mut(kp).enumerate() {
            for (v, filter) in row.iter_mut().zip(w.chunks_exact(kdim)) {
                *v = filter[j];
            }
        }
        Self { wt, kp, kc }
    }
}

/// The vector extension a direct kernel runs on: the same bits either way.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Isa {
    /// AVX2 and FMA, eight lanes (this module's kernel).
    Avx2,
    /// AVX-512F, sixteen lanes ([`crate::direct512`]).
    Avx512,
}

impl Isa {
    /// The widest this CPU runs (the direct kernels need AVX2 and FMA at least:
    /// [`eligible`]).
    pub(crate) fn best() -> Self {
        if crate::direct512::cpu_has_avx512() {
            Self::Avx512
        } else {
            Self::Avx2
        }
    }
}

/// One image: `y_img[p][k] = b + conv(x_img, w)`, before any activation, with `filters`
/// made for this shape, on the widest vectors this CPU has. Only for [`eligible`]
/// shapes (panics otherwise).
pub fn conv_forward_image(
    x_img: &[f32],
    filters: &Filters,
    b: &[f32],
    s: &ConvShape,
    y_img: &mut [f32],
) {
    conv_forward_image_on(Isa::best(), x_img, filters, b, s, y_img);
}

/// [`conv_forward_image`] on the kernel for `isa` (which this CPU must have: panics
/// otherwise).
#[expect(
    unsafe_code,
    reason = "the call into the AVX2 or AVX-512 kernel, after its checks"
)]
pub(crate) fn conv_forward_image_on(
    isa: Isa,
    x_img: &[f32],
    filters: &Filters,
    b: &[f32],
    s: &ConvShape,
    y_img: &mut [f32],
) {
    assert!(eligible(s), "direct convolution: unsupported shape {s:?}");
    assert_eq!(x_img.len(), s.h * s.w * s.c);
    assert_eq!(filters.wt.len(), s.kdim() * filters.kp);
    assert_eq!(filters.kp, s.k.next_multiple_of(LANES));
    assert_eq!(b.len(), s.k);
    assert_eq!(y_img.len(), s.positions() * s.k);
    #[cfg(target_arch = "x86_64")]
    match isa {
        // SAFETY: `eligible` checked that this CPU has AVX2 and FMA, and the asserts
        // above give every buffer the length of its shape, which is all `image` reads
        // or writes.
        Isa::Avx2 => unsafe { x86::image(x_img, filters, b, s, y_img) },
        Isa::Avx512 => {
            assert!(
                crate::direct512::cpu_has_avx512(),
                "direct convolution: no AVX-512 here"
            );
            // SAFETY: as above, and AVX-512F checked just now.
            unsafe { crate::direct512::image(x_img, filters, b, s, y_img) }
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = isa;
}

#[cfg(target_arch = "x86_64")]
#[expect(
    unsafe_code,
    reason = "AVX2 intrinsics and unchecked loads in the inner loop of the convolution"
)]
mod x86 {
    use std::arch::x86_64::{
        __m256, _mm256_add_ps, _mm256_broadcast_ss, _mm256_fmadd_ps, _mm256_loadu_ps,
        _mm256_setzero_ps, _mm256_storeu_ps,
    };

    use super::{Filters, LANES};
    use crate::kernels::ConvShape;

    /// [`super::conv_forward_image`] after its checks: blocks of
    /// two vectors of filters (three when that is all of them, one for an odd last
    /// one); for each block, tiles of consecutive output positions (running on across
    /// output rows) as wide as the registers allow. The 16 vector registers hold the
    /// accumulators (positions x vectors: 3 x 3, 6 x 2 or 12 x 1), the block's filter
    /// vectors and one broadcast input value. Per image, best of 40 rounds: blocks of
    /// three vectors then two took conv2 (5 vectors) 397 us, conv3 (6) 137 and conv4
    /// (8) 44; blocks of two, 382-386, 110-113 and 36-38; conv1 (3) 136 either way, and
    /// 157 in a block of two and one.
    ///
    /// # Safety
    /// AVX2 and FMA are available; `x` and `y` have the lengths of `s`'s image and one
    /// image's output, `filters` was made for `s`.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn image(
        x: &[f32],
        filters: &Filters,
        b: &[f32],
        s: &ConvShape,
        y: &mut [f32],
    ) {
        let (positions, kp) = (s.positions(), filters.kp);
        // Tiles of up to `$wide` positions with `$nv` vectors of filters.
        macro_rules! tiles {
            ($f:expr, $nv:literal, $wide:literal; $($p:literal)+) => {{
                let mut pos = 0;
                while pos < positions {
                    let p = (positions - pos).min($wide);
                    // SAFETY: the caller's lengths; `pos + p <= positions` and
                    // `f + 8 nv <= kp` keep every index inside them.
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
            let nv = if kp == 3 * LANES {
                3
            } else {
                ((kp - f) / LANES).min(2)
            };
            match nv {
                3 => tiles!(f, 3, 3; 1 2 3),
                2 => tiles!(f, 2, 6; 1 2 3 4 5 6),
                _ => tiles!(f, 1, 12; 1 2 3 4 5 6 7 8 9 10 11 12),
            }
            f += nv * LANES;
        }
    }

    /// Output positions `pos..pos + P`, filters `f..f + 8 NV` (of the padded `kp`):
    /// for each output, block by block, one FMA chain over the block's im2col values
    /// in order (kernel row, then column, then channel), from zero, then added to the
    /// bias (the first block) or to the output (the later ones): gemm's operations, in
    /// gemm's order, where the output starts as the bias. Padding filters are computed
    /// and not stored.
    ///
    /// # Safety
    /// As [`image`], and the tile inside the output: `pos + P <= positions`,
    /// `f + 8 NV <= kp`.
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    unsafe fn tile<const P: usize, const NV: usize>(
        x: &[f32],
        filters: &Filters,
        b: &[f32],
        s: &ConvShape,
        (pos, f): (usize, usize),
        y: &mut [f32],
    ) {
        let (k, kp, kdim, run, ow) = (s.k, filters.kp, s.kdim(), s.kw * s.c, s.ow());
        // Each position's first value of kernel row 0.
        let origin: [usize; P] = std::array::from_fn(|p| {
            let (oy, ox) = ((pos + p) / ow, (pos + p) % ow);
            (oy * s.stride * s.w + ox * s.stride) * s.c
        });
        let mut k0 = 0;
        while k0 < kdim {
            let k1 = (k0 + filters.kc).min(kdim);
            let mut acc = [[_mm256_setzero_ps(); NV]; P];
            // The block's values, in order: a partial kernel row, whole rows, a
            // partial row (each part possibly empty).
            let mut kk = k0;
            while kk < k1 {
                let (ky, j0) = (kk / run, kk % run);
                let (rows, len) = if j0 == 0 && k1 - kk >= run {
                    ((k1 - kk) / run, run)
                } else {
                    (1, run.min(j0 + (k1 - kk)) - j0)
                };
                let at = ky * s.w * s.c + j0;
                // SAFETY: the values read, `origin[p] + (ky + r) w c + j` for `r <
                // rows`, `p < P` and `j0 <= j < j0 + len <= run`, are kernel row
                // `ky + r < kh` under output position `pos + p < positions`: inside
                // the image. The weights read, `((ky + r) run + j) kp + f + 8 v` for
                // `v < NV`, stay below `kdim kp`.
                unsafe {
                    let xs: [*const f32; P] =
                        std::array::from_fn(|p| x.as_ptr().add(origin[p] + at));
                    let wp = filters.wt.as_ptr().add((ky * run + j0) * kp + f);
                    let strides = (kp, s.w * s.c, run * kp);
                    chain::<P, NV>(xs, wp, strides, (rows, len), &mut acc);
                }
                kk += rows * len;
            }
            // The block's sums added to the bias or the outputs, the real filters only.
            for (p, acc) in acc.iter().enumerate() {
                let base = (pos + p) * k + f;
                for (v, a) in acc.iter().enumerate() {
                    let lo = f + v * LANES;
                    if lo + LANES <= k {
                        // SAFETY: filters `lo..lo + 8 <= k` of the bias and of an output
                        // position inside the image's output.
                        unsafe {
                            let out = y.as_mut_ptr().add(base + v * LANES);
                            let to = if k0 == 0 {
                                b.as_ptr().add(lo)
                            } else {
                                out.cast_const()
                            };
                            _mm256_storeu_ps(out, _mm256_add_ps(_mm256_loadu_ps(to), *a));
                        }
                    } else if lo < k {
                        let mut lanes = [0.0f32; LANES];
                        // SAFETY: a local array of eight values.
                        unsafe { _mm256_storeu_ps(lanes.as_mut_ptr(), *a) };
                        let out = &mut y[base + v * LANES..base + k - f];
                        for ((o, l), bias) in out.iter_mut().zip(lanes).zip(&b[lo..]) {
                            *o = if k0 == 0 { bias + l } else { *o + l };
                        }
                    }
                }
            }
            k0 = k1;
        }
    }

    /// The FMA chains of one tile over `rows` kernel rows of `len` values: step `j` of
    /// row `r` multiplies the value at `xs[p] + r xrow + j` (position `p`) by the eight
    /// filters at `wp + r wrow + j kp + 8 v` and adds it to `acc[p][v]`. Its own
    /// function, with the accumulators in locals, so that LLVM keeps them in
    /// registers: inlined into the tile's block loop it spilled and shuffled them and
    /// ran at half the speed.
    ///
    /// # Safety
    /// AVX2 and FMA are available; every value named above is readable.
    #[target_feature(enable = "avx2,fma")]
    #[inline(never)]
    unsafe fn chain<const P: usize, const NV: usize>(
        xs: [*const f32; P],
        wp: *const f32,
        (kp, xrow, wrow): (usize, usize, usize),
        (rows, len): (usize, usize),
        acc: &mut [[__m256; NV]; P],
    ) {
        let mut a = *acc;
        for r in 0..rows {
            for j in 0..len {
                // SAFETY: the caller's promise, for `r < rows` and `j < len`.
                unsafe {
                    let wj = wp.add(r * wrow + j * kp);
                    let mut wv = [_mm256_setzero_ps(); NV];
                    for (v, w) in wv.iter_mut().enumerate() {
                        *w = _mm256_loadu_ps(wj.add(v * LANES));
                    }
                    for (a, x) in a.iter_mut().zip(&xs) {
                        let xv: __m256 = _mm256_broadcast_ss(&*x.add(r * xrow + j));
                        for (a, w) in a.iter_mut().zip(&wv) {
                            *a = _mm256_fmadd_ps(xv, *w, *a);
                        }
                    }
                }
            }
        }
        *acc = a;
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A one-image shape (the weight gradient's tests use it too).
    pub(crate) fn shape(
        h: usize,
        w: usize,
        c: usize,
        k: usize,
        kh: usize,
        kw: usize,
        stride: usize,
    ) -> ConvShape {
        ConvShape {
            n: 1,
            h,
            w,
            c,
            k,
            kh,
            kw,
            stride,
        }
    }

    /// PilotNet's four convolutions, one image each (every kernel's tests start here).
    pub(crate) fn pilotnet_shapes() -> Vec<ConvShape> {
        vec![
            shape(66, 200, 3, 24, 5, 5, 2),
            shape(31, 98, 24, 36, 5, 5, 2),
            shape(14, 47, 36, 48, 5, 5, 2),
            shape(5, 22, 48, 64, 3, 3, 1),
        ]
    }

    /// That a kernel's output `got` is `want` bit for bit, naming the first value that
    /// is not (`what` says which kernel, shape and block).
    pub(crate) fn assert_same_bits(got: &[f32], want: &[f32], what: &str) {
        assert_eq!(got.len(), want.len(), "{what}: lengths");
        for (j, (g, w)) in got.iter().zip(want).enumerate() {
            assert_eq!(
                g.to_bits(),
                w.to_bits(),
                "{what}, value {j}: {g} against {w}"
            );
        }
    }

    /// PilotNet's four layers and shapes that reach every branch: filters that are
    /// not whole vectors (4, 12, 36), one, two and several blocks of vectors, rows of
    /// 3 to 1,200 values (one to three gemm blocks of either kind, partial kernel rows
    /// at block edges), strides 1 to 3, tiles cut short at the end of the image.
    fn shapes() -> Vec<ConvShape> {
        let mut out = pilotnet_shapes();
        out.extend([
            shape(9, 40, 1, 4, 1, 3, 1),
            shape(11, 13, 3, 12, 3, 3, 2),
            shape(20, 23, 8, 8, 2, 3, 3),
            shape(12, 30, 40, 20, 3, 3, 1),
            shape(9, 31, 48, 40, 5, 5, 1),
            shape(7, 19, 56, 72, 4, 5, 1),
            // At most 64 x 64 outputs and a row past 512: gemm's fixed blocks of 512.
            shape(8, 12, 40, 16, 5, 5, 1),
        ]);
        out
    }

    #[test]
    fn the_direct_kernel_gives_the_gemm_paths_bits() {
        if !cpu_has_avx2_fma() {
            eprintln!("no AVX2 and FMA here: the direct kernel is never taken");
            assert!(shapes().iter().all(|s| plan(s).is_none()));
            return;
        }
        for (i, s) in shapes().iter().enumerate() {
            assert!(eligible(s), "{s:?}");
            let kc = gemm_block_len(s).unwrap_or_else(|| panic!("no block length for {s:?}"));
            // Data the probe did not see.
            let seed = 100 + i as u64;
            let (x, b) = (probe_values(s.x_len(), seed), probe_values(s.k, seed + 1));
            let w: Vec<f32> = probe_values(s.w_len(), seed + 2)
                .iter()
                .map(|v| v * 0.2)
                .collect();
            let mut want = vec![0.0; s.y_len()];
            conv_product_image_gemm(&x, &w, &b, s, &mut want, &mut Vec::new());
            // Every kernel this CPU has, whichever the plan takes.
            for isa in isas() {
                let mut got = vec![f32::NAN; s.y_len()];
                conv_forward_image_on(isa, &x, &Filters::new(&w, s, kc), &b, s, &mut got);
                assert_same_bits(&got, &want, &format!("forward {s:?} (block {kc}, {isa:?})"));
            }
        }
    }

    /// The direct kernels this CPU runs: AVX2, and AVX-512 where it has it.
    pub(crate) fn isas() -> Vec<Isa> {
        if crate::direct512::cpu_has_avx512() {
            vec![Isa::Avx2, Isa::Avx512]
        } else {
            eprintln!("no AVX-512 here: only the AVX2 kernel is checked");
            vec![Isa::Avx2]
        }
    }

    /// The kernels run the widest vectors the CPU has: where the kernel's own
    /// `/proc/cpuinfo` lists AVX-512F (a source apart from `std`'s detection), `best` is
    /// the AVX-512 kernel (picking AVX2 there gives the same bits at half the speed, so
    /// no bit test would notice); where it lists no AVX-512F, AVX2.
    #[test]
    fn the_widest_kernel_the_cpu_has_is_the_one_used() {
        let Ok(info) = std::fs::read_to_string("/proc/cpuinfo") else {
            eprintln!("no /proc/cpuinfo here: the choice is not checked");
            return;
        };
        let Some(flags) = info.lines().find(|l| l.starts_with("flags")) else {
            eprintln!("/proc/cpuinfo lists no flags here: the choice is not checked");
            return;
        };
        let has = |f: &str| flags.split_whitespace().any(|w| w == f);
        if !(has("avx2") && has("fma")) {
            eprintln!("no AVX2 and FMA here: no direct kernel runs");
            return;
        }
        let want = if has("avx512f") {
            Isa::Avx512
        } else {
            Isa::Avx2
        };
        assert_eq!(Isa::best(), want, "cpuinfo's flags: {flags}");
    }

    /// A block length other than gemm's changes the bits: the probe can tell them
    /// apart, so the block length it keeps is gemm's, not the first it tried.
    #[test]
    fn another_block_length_gives_other_bits() {
        if !cpu_has_avx2_fma() {
            return;
        }
        let s = shape(14, 47, 36, 48, 5, 5, 2);
        let kc = gemm_block_len(&s).expect("conv3 has a block length");
        let (x, b) = (probe_values(s.x_len(), 7), probe_values(s.k, 8));
        let w: Vec<f32> = probe_values(s.w_len(), 9).iter().map(|v| v * 0.2).collect();
        let run = |kc| {
            let mut y = vec![0.0; s.y_len()];
            conv_forward_image(&x, &Filters::new(&w, &s, kc), &b, &s, &mut y);
            y
        };
        let other = if kc == s.kdim() {
            s.kdim().div_ceil(2)
        } else {
            s.kdim()
        };
        let (a, o) = (run(kc), run(other));
        assert!(a.iter().zip(&o).any(|(a, o)| a.to_bits() != o.to_bits()));
    }

    #[test]
    fn the_plan_takes_the_shapes_with_many_positions_per_filter_over_the_batch() {
        let [c1, c2, c3, c4, ..] = shapes()[..] else {
            unreachable!()
        };
        let has = cpu_has_avx2_fma();
        let batch = |s: ConvShape, n| ConvShape { n, ..s };
        assert_eq!(plan(&c1).is_some(), has);
        assert_eq!(plan(&c2).is_some(), has);
        // conv3 and conv4 one frame at a time stay on gemm, a training batch does not.
        assert_eq!(plan(&c3), None);
        assert_eq!(plan(&c4), None);
        assert_eq!(plan(&batch(c3, 3)), None);
        assert_eq!(plan(&batch(c3, 4)).is_some(), has);
        assert_eq!(plan(&batch(c4, 8)), None);
        assert_eq!(plan(&batch(c4, 50)).is_some(), has);
        // gemm's own kernels for small products: never direct.
        assert!(!eligible(&shape(3, 10, 3, 8, 3, 3, 1)));
        assert!(!eligible(&shape(5, 5, 2, 16, 5, 5, 1)));
        assert!(!eligible(&shape(6, 40, 1, 8, 1, 2, 1)));
    }
}
