//! Comparing tables with committed golden files, cell by cell.
//!
//! Closed-loop driving amplifies the last bit of a float: the same config and seed give
//! bit-identical tables on one platform (CPU features that pick candle's and gemm's
//! kernels, the L1 cache their block lengths come from, and the rasterizer that draws
//! the frames), and can drift apart on another.
//! So a comparison is exact where the platform matches the golden's recorded one, and
//! otherwise loose (see [`Tolerance`]).

/// How to compare cells.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Tolerance {
    /// Every cell must match exactly (same platform).
    Exact,
    /// Cells of `*_distance_m` columns may differ by up to `distance_m` (and must be
    /// numbers), `*_finished` cells are not compared, every other cell (iteration, run)
    /// must match exactly.
    Loose {
        /// Largest allowed difference of a distance, metres (may be infinite: then only
        /// the table's shape is checked).
        distance_m: f64,
    },
}

/// A differing cell.
#[derive(Debug, Clone, PartialEq)]
pub struct CellDiff {
    /// Data row (1-based, after the header).
    pub row: usize,
    /// Column name.
    pub column: String,
    /// The golden value.
    pub golden: String,
    /// The value now.
    pub got: String,
}

impl std::fmt::Display for CellDiff {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "row {} column {}: golden {:?}, got {:?}",
            self.row, self.column, self.golden, self.got
        )
    }
}

fn rows(csv: &str) -> Vec<Vec<String>> {
    csv.lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| l.split(',').map(|c| c.trim().to_string()).collect())
        .collect()
}

/// The cells where `got` differs from `golden` (CSV text with a header row). A different
/// header or row count is reported as a difference in row 0 or a missing/extra row.
pub fn compare_csv(golden: &str, got: &str, tol: Tolerance) -> Vec<CellDiff> {
    let (g, n) = (rows(golden), rows(got));
    let mut out = Vec::new();
    let header = g.first().cloned().unwrap_or_default();
    if g.first() != n.first() {
        out.push(CellDiff {
            row: 0,
            column: "(header)".into(),
            golden: header.join(","),
            got: n.first().map(|h| h.join(",")).unwrap_or_default(),
        });
        return out;
    }
    for k in 1..g.len().max(n.len()) {
        match (g.get(k), n.get(k)) {
            (Some(a), Some(b)) => {
                for (c, name) in header.iter().enumerate() {
                    let (x, y) = (
                        a.get(c).cloned().unwrap_or_default(),
                        b.get(c).cloned().unwrap_or_default(),
                    );
                    let same = match tol {
                        Tolerance::Exact => x == y,
                        Tolerance::Loose { .. } if name.ends_with("_finished") => true,
                        Tolerance::Loose { distance_m } if name.ends_with("_distance_m") => {
                            match (x.parse::<f64>(), y.parse::<f64>()) {
                                (Ok(p), Ok(q)) => (p - q).abs() <= distance_m,
                                _ => x == y,
                            }
                        }
                        Tolerance::Loose { .. } => x == y,
                    };
                    if !same {
                        out.push(CellDiff {
                            row: k,
                            column: name.clone(),
                            golden: x,
                            got: y,
                        });
                    }
                }
            }
            (a, b) => out.push(CellDiff {
                row: k,
                column: "(row)".into(),
                golden: a.map(|r| r.join(",")).unwrap_or_else(|| "(missing)".into()),
                got: b.map(|r| r.join(",")).unwrap_or_else(|| "(missing)".into()),
            }),
        }
    }
    out
}

/// A description of what decides the bits of a closed-loop run here: the kernels' line
/// (`lanekeep_policy::numerics::describe`: the CPU architecture, the vector extensions
/// the kernels dispatch on, the L1 data cache gemm's block lengths come from) and the
/// render adapter.
pub fn platform(kernels: &str, adapter: &str) -> String {
    format!("{kernels}; adapter {adapter}")
}

#[cfg(test)]
mod tests {
    use super::*;

    const G: &str = "iteration,run,a_distance_m,a_finished\n0,1,12.5,no\n1,1,100.0,yes\n";

    #[test]
    fn equal_tables_have_no_differences() {
        assert!(compare_csv(G, G, Tolerance::Exact).is_empty());
    }

    #[test]
    fn differing_cells_are_named() {
        let got = "iteration,run,a_distance_m,a_finished\n0,1,12.6,no\n1,1,100.0,no\n";
        let d = compare_csv(G, got, Tolerance::Exact);
        assert_eq!(d.len(), 2);
        assert_eq!(d[0].column, "a_distance_m");
        assert_eq!((d[0].golden.as_str(), d[0].got.as_str()), ("12.5", "12.6"));
        assert_eq!((d[1].row, d[1].column.as_str()), (2, "a_finished"));
        assert!(d[1].to_string().contains("row 2 column a_finished"));
        // Loosely, only distances count, within the tolerance.
        let loose = |m| Tolerance::Loose { distance_m: m };
        assert!(compare_csv(G, got, loose(0.5)).is_empty());
        assert_eq!(compare_csv(G, got, loose(0.05)).len(), 1);
        // ... but the iteration and run columns always must match.
        let shifted = "iteration,run,a_distance_m,a_finished\n0,2,12.5,no\n1,1,100.0,yes\n";
        assert_eq!(
            compare_csv(G, shifted, loose(f64::INFINITY))[0].column,
            "run"
        );
    }

    #[test]
    fn missing_rows_and_other_headers_are_differences() {
        let short = "iteration,run,a_distance_m,a_finished\n0,1,12.5,no\n";
        let d = compare_csv(G, short, Tolerance::Loose { distance_m: 1e9 });
        assert_eq!(d.len(), 1);
        assert_eq!(d[0].got, "(missing)");
        let other = "iteration,run,b_distance_m,b_finished\n0,1,12.5,no\n1,1,100.0,yes\n";
        assert_eq!(
            compare_csv(G, other, Tolerance::Exact)[0].column,
            "(header)"
        );
    }
}
