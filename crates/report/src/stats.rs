//! Statistics over seeds: percentile-bootstrap intervals of a mean or a median, least
//! squares slopes, and the verdict of a claim from the interval of its effect.
//!
//! The bootstrap draws from its own fixed-seed generator (SplitMix64), so a report is the
//! same every time it is written from the same results.

/// Resamples per bootstrap interval.
pub const RESAMPLES: usize = 10_000;
/// The interval's coverage.
pub const LEVEL: f64 = 0.95;

/// An estimate with its 95 % interval over `n` values (seeds).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Interval {
    /// The estimate (mean or median of the values).
    pub estimate: f64,
    /// Lower end.
    pub lo: f64,
    /// Upper end.
    pub hi: f64,
    /// How many values.
    pub n: usize,
}

impl Interval {
    /// `1.5 [0.5, 2.5]`, with `digits` decimals; `never` for infinities.
    pub fn show(&self, digits: usize) -> String {
        let f = |v: f64| {
            if v.is_infinite() {
                "never".to_string()
            } else {
                format!("{v:.digits$}")
            }
        };
        format!("{} [{}, {}]", f(self.estimate), f(self.lo), f(self.hi))
    }
}

/// SplitMix64: small, fast, and fully determined by its seed.
struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    fn below(&mut self, n: usize) -> usize {
        // Lemire's multiply-shift; the bias is below 2^-32 for the sizes used here.
        ((u128::from(self.next()) * n as u128) >> 64) as usize
    }
}

/// The `q` quantile of sorted `v` (linear interpolation between order statistics).
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let pos = q.clamp(0.0, 1.0) * (sorted.len() - 1) as f64;
    let (i, frac) = (pos.floor() as usize, pos - pos.floor());
    if i + 1 >= sorted.len() || frac == 0.0 {
        sorted[i]
    } else if sorted[i].is_infinite() || sorted[i + 1].is_infinite() {
        if frac < 0.5 { sorted[i] } else { sorted[i + 1] }
    } else {
        sorted[i] + frac * (sorted[i + 1] - sorted[i])
    }
}

fn sorted(v: &[f64]) -> Vec<f64> {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s
}

/// The mean.
pub fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

/// The median (infinities allowed: "never" sorts last).
pub fn median(v: &[f64]) -> f64 {
    quantile(&sorted(v), 0.5)
}

fn bootstrap(values: &[f64], stat: fn(&[f64]) -> f64) -> Option<Interval> {
    if values.is_empty() || values.iter().any(|v| v.is_nan()) {
        return None;
    }
    let estimate = stat(values);
    let mut rng = SplitMix(0x1a4e_4ee9_5eed_2018);
    let mut sample = vec![0.0; values.len()];
    let mut stats: Vec<f64> = (0..RESAMPLES)
        .map(|_| {
            for s in sample.iter_mut() {
                *s = values[rng.below(values.len())];
            }
            stat(&sample)
        })
        .collect();
    stats.sort_by(f64::total_cmp);
    let tail = (1.0 - LEVEL) / 2.0;
    Some(Interval {
        estimate,
        lo: quantile(&stats, tail),
        hi: quantile(&stats, 1.0 - tail),
        n: values.len(),
    })
}

/// The mean of `values` with its 95 % percentile-bootstrap interval; `None` for no
/// values or a NaN among them.
pub fn mean_interval(values: &[f64]) -> Option<Interval> {
    bootstrap(values, mean)
}

/// The median of `values` (infinities allowed) with its 95 % percentile-bootstrap
/// interval.
pub fn median_interval(values: &[f64]) -> Option<Interval> {
    bootstrap(values, median)
}

/// The least-squares slope of y on x; `None` with fewer than two distinct x.
pub fn slope(points: &[(f64, f64)]) -> Option<f64> {
    if points.len() < 2 {
        return None;
    }
    let n = points.len() as f64;
    let mx = points.iter().map(|p| p.0).sum::<f64>() / n;
    let my = points.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = points.iter().map(|p| (p.0 - mx) * (p.0 - mx)).sum();
    if sxx == 0.0 {
        return None;
    }
    let sxy: f64 = points.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    Some(sxy / sxx)
}

/// A claim's verdict at the seeds there are.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// The effect's interval lies on the claim's side of zero.
    Supported,
    /// The interval lies on the other side, or at zero (no seed shows the effect).
    Contradicted,
    /// The interval contains zero, or there are fewer than two seeds.
    NotResolved,
}

impl Verdict {
    /// As the report writes it.
    pub fn as_str(self) -> &'static str {
        match self {
            Verdict::Supported => "supported",
            Verdict::Contradicted => "contradicted",
            Verdict::NotResolved => "not resolved at this number of seeds",
        }
    }
}

/// The verdict on "the effect is positive" from its interval: supported when the whole
/// interval is above zero, contradicted when none of it is (an effect of exactly zero in
/// every seed contradicts "positive" too), and not resolved otherwise or with fewer than
/// two seeds. An interval of a constant effect (every seed agreeing) is
/// a point, and decides as that point.
pub fn verdict(effect: Option<&Interval>) -> Verdict {
    match effect {
        Some(i) if i.n >= 2 && i.lo > 0.0 => Verdict::Supported,
        Some(i) if i.n >= 2 && i.hi <= 0.0 => Verdict::Contradicted,
        _ => Verdict::NotResolved,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_interval_of_a_mean_covers_it_and_shrinks_with_more_seeds() {
        let few = [1.0, 2.0, 3.0, 4.0];
        let i = mean_interval(&few).unwrap();
        assert_eq!(i.estimate, 2.5);
        assert!(
            i.lo >= 1.0 && i.lo < 2.5 && i.hi > 2.5 && i.hi <= 4.0,
            "{i:?}"
        );
        let many: Vec<f64> = (0..64).map(|k| f64::from(k % 4 + 1)).collect();
        let j = mean_interval(&many).unwrap();
        assert_eq!(j.estimate, 2.5);
        assert!(j.hi - j.lo < (i.hi - i.lo) / 2.0, "{i:?} {j:?}");
        // For 64 values of standard deviation 1.118 the normal interval is +-0.274.
        assert!((j.hi - j.lo - 0.548).abs() < 0.06, "{j:?}");
        // The same values give the same interval every time.
        assert_eq!(mean_interval(&few), Some(i));
        assert_eq!(mean_interval(&[]), None);
        assert_eq!(mean_interval(&[1.0, f64::NAN]), None);
    }

    #[test]
    fn a_constant_effect_is_a_point_and_decides() {
        let i = mean_interval(&[2.0, 2.0, 2.0]).unwrap();
        assert_eq!((i.lo, i.hi), (2.0, 2.0));
        assert_eq!(verdict(Some(&i)), Verdict::Supported);
        let neg = mean_interval(&[-1.0, -2.0, -1.5, -1.0, -3.0]).unwrap();
        assert_eq!(verdict(Some(&neg)), Verdict::Contradicted);
        let none = mean_interval(&[0.0, 0.0, 0.0, 0.0]).unwrap();
        assert_eq!(verdict(Some(&none)), Verdict::Contradicted);
        let mixed = mean_interval(&[-1.0, 2.0, -1.5, 1.0, 0.5]).unwrap();
        assert_eq!(verdict(Some(&mixed)), Verdict::NotResolved);
        // One seed decides nothing, however large its effect.
        let one = mean_interval(&[10.0]).unwrap();
        assert_eq!(verdict(Some(&one)), Verdict::NotResolved);
        assert_eq!(verdict(None), Verdict::NotResolved);
    }

    #[test]
    fn medians_quantiles_and_slopes() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[1.0, 2.0, 3.0, 4.0]), 2.5);
        assert_eq!(median(&[1.0, f64::INFINITY, f64::INFINITY]), f64::INFINITY);
        let m = median_interval(&[1.0, 2.0, f64::INFINITY]).unwrap();
        assert_eq!(m.estimate, 2.0);
        assert_eq!(m.hi, f64::INFINITY);
        assert_eq!(m.show(0), "2 [1, never]");
        assert_eq!(quantile(&[0.0, 10.0], 0.25), 2.5);
        assert_eq!(slope(&[(1.0, 3.0), (2.0, 5.0), (3.0, 7.0)]), Some(2.0));
        assert_eq!(slope(&[(1.0, 3.0)]), None);
        assert_eq!(slope(&[(1.0, 3.0), (1.0, 4.0)]), None);
    }
}
