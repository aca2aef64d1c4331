//! A uniform grid over centre-line samples for nearest-sample queries without a full scan.

use std::collections::HashMap;

use crate::track::Sample;

/// Buckets of sample indices keyed by grid cell.
#[derive(Debug, Clone)]
pub(crate) struct SampleGrid {
    cell: f64,
    cells: HashMap<(i64, i64), Vec<usize>>,
}

impl SampleGrid {
    pub(crate) fn new(samples: &[Sample], cell: f64) -> Self {
        let mut cells: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
        for (i, s) in samples.iter().enumerate() {
            cells
                .entry(Self::key(cell, s.point.x, s.point.y))
                .or_default()
                .push(i);
        }
        Self { cell, cells }
    }

    fn key(cell: f64, x: f64, y: f64) -> (i64, i64) {
        ((x / cell).floor() as i64, (y / cell).floor() as i64)
    }

    /// The cells that touch the disc of radius `r` around (x, y): each cell's sample
    /// indices, ascending (so by arc length too).
    pub(crate) fn cells_near(&self, x: f64, y: f64, r: f64) -> impl Iterator<Item = &[usize]> {
        let (x0, y0) = Self::key(self.cell, x - r, y - r);
        let (x1, y1) = Self::key(self.cell, x + r, y + r);
        (x0..=x1)
            .flat_map(move |cx| (y0..=y1).map(move |cy| (cx, cy)))
            .filter_map(|key| self.cells.get(&key).map(Vec::as_slice))
    }

    /// Indices of samples in the cells that touch the disc of radius `r` around (x, y),
    /// in ascending order (a superset of the samples within `r`).
    pub(crate) fn near(&self, x: f64, y: f64, r: f64) -> Vec<usize> {
        let mut out: Vec<usize> = self.cells_near(x, y, r).flatten().copied().collect();
        out.sort_unstable();
        out
    }

    /// The index of the sample nearest to (x, y) among those within `max_r`, if any.
    pub(crate) fn nearest(&self, samples: &[Sample], x: f64, y: f64, max_r: f64) -> Option<usize> {
        let mut r = self.cell;
        loop {
            let best = self
                .near(x, y, r)
                .into_iter()
                .map(|i| {
                    let p = &samples[i].point;
                    ((p.x - x).powi(2) + (p.y - y).powi(2), i)
                })
                .filter(|(d2, _)| *d2 <= r * r)
                .min_by(|a, b| a.0.total_cmp(&b.0));
            if let Some((_, i)) = best {
                return Some(i);
            }
            if r >= max_r {
                return None;
            }
            r = (r * 2.0).min(max_r);
        }
    }
}
