//! Drawing the scene last triangle first, so that the depth test skips hidden fragments,
//! with the same surface winning at every pixel as in build order.
//!
//! The scene is built bottom-up: the ground first, then each chunk's asphalt, the paint on
//! it and the roadside objects. In that order every road pixel is shaded twice (grass, then
//! asphalt) and every marking three times, and shading is most of a frame's cost on a
//! software rasterizer. Drawn in reverse, the upper layers come first and the early depth
//! test rejects the grass and asphalt beneath them before the fragment shader runs.
//!
//! Why the pixels stay the same, bit for bit: every surface is opaque and unblended, so a
//! pixel shows the fragment that wins the depth test, and each fragment's depth and colour
//! depend only on its triangle and the pixel, not on the order. In build order with
//! `Less`, the winner is the nearest fragment, the first drawn among equals (a later one
//! must be strictly nearer). In reverse order with `LessEqual`, the winner is the nearest,
//! the last drawn among equals: the same fragment. The far plane needs the same care:
//! against a buffer cleared to 1.0, `Less` never keeps a fragment at depth exactly 1.0, so
//! the reversed draw clears to the largest float below 1.0 ([`REVERSED_CLEAR_DEPTH`]): a
//! fragment passes `LessEqual` against it exactly when it passes `Less` against 1.0.

use std::ops::Range;

/// The depth buffer's clear value for the reversed draw: the largest `f32` below 1.0.
pub const REVERSED_CLEAR_DEPTH: f32 = 0.999_999_94;

/// The index list with its triangles in reverse order, each triangle's own vertex order
/// (and so its winding and provoking vertex) kept.
pub fn reverse_triangles(indices: &[u32]) -> Vec<u32> {
    debug_assert!(indices.len().is_multiple_of(3), "a triangle list");
    indices.rchunks_exact(3).flatten().copied().collect()
}

/// Where the triangles of `range` (indices into the build-order list of `total` indices,
/// whole triangles) sit in [`reverse_triangles`]'s list.
pub fn reversed_range(range: &Range<u32>, total: u32) -> Range<u32> {
    debug_assert!(
        range.start.is_multiple_of(3) && range.end.is_multiple_of(3) && range.end <= total
    );
    total - range.end..total - range.start
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_clear_depth_is_the_float_just_below_one() {
        assert_eq!(REVERSED_CLEAR_DEPTH.to_bits(), 1.0f32.to_bits() - 1);
    }

    #[test]
    fn reversed_ranges_hold_the_same_triangles() {
        let indices: Vec<u32> = (0..30).map(|i| (i * 7 + 3) % 11).collect();
        let rev = reverse_triangles(&indices);
        assert_eq!(rev.len(), indices.len());
        assert_eq!(&rev[..3], &indices[27..]);
        for (a, b) in [(0, 30), (3, 9), (12, 15), (27, 30), (0, 3)] {
            let r = reversed_range(&(a..b), 30);
            let mut got: Vec<&[u32]> = rev[r.start as usize..r.end as usize].chunks(3).collect();
            got.reverse();
            let want: Vec<&[u32]> = indices[a as usize..b as usize].chunks(3).collect();
            assert_eq!(got, want, "{a}..{b}");
        }
    }

    /// A depth-tested framebuffer of one pixel: `(depth, id)` fragments in draw order.
    fn winner(fragments: impl Iterator<Item = (f32, u32)>, clear: f32, less_equal: bool) -> u32 {
        let (mut depth, mut id) = (clear, u32::MAX);
        for (d, i) in fragments {
            if d < depth || (less_equal && d == depth) {
                (depth, id) = (d, i);
            }
        }
        id
    }

    #[test]
    fn the_reversed_draw_keeps_every_pixels_winner_ties_and_far_plane_included() {
        // Depths from a few values, so that ties are common, 1.0 included.
        let levels = [0.25f32, 0.5, 0.5, 0.75, REVERSED_CLEAR_DEPTH, 1.0];
        let mut state = 0x9E37_79B9u64;
        for _ in 0..2000 {
            let n = 1 + (state % 6) as usize;
            let frags: Vec<(f32, u32)> = (0..n as u32)
                .map(|i| {
                    state = state
                        .wrapping_mul(6_364_136_223_846_793_005)
                        .wrapping_add(1_442_695_040_888_963_407);
                    (levels[((state >> 33) % levels.len() as u64) as usize], i)
                })
                .collect();
            let forward = winner(frags.iter().copied(), 1.0, false);
            let reversed = winner(frags.iter().rev().copied(), REVERSED_CLEAR_DEPTH, true);
            assert_eq!(forward, reversed, "{frags:?}");
        }
    }
}
