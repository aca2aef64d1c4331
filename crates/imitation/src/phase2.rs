//! Phase two of the thesis's collection: once a model finishes both training tracks but
//! not the test track, data is collected on training-track stretches that resemble where
//! it failed on the test track, with deliberate deviations so the expert intervenes. The
//! test track is only ever looked at for its geometry near the failure, never driven for
//! data.

use lanekeep_sim::{Driver, Observation};
use lanekeep_track::Track;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// A stretch of a training track chosen to resemble a failure.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stretch {
    /// Index of the track in the candidates list.
    pub track: usize,
    /// Where to start driving (arc length, metres), some way before the curve.
    pub start_s: f64,
    /// Arc length of the curve's sharpest point.
    pub apex_s: f64,
    /// Signed curvature at the apex (positive = left), 1/m.
    pub curvature: f64,
    /// How unlike the failure it is (0 = identical curvature; lower is better).
    pub distance: f64,
}

/// The sharpest signed curvature within `window` metres of `s` on `track`.
pub fn curvature_near(track: &Track, s: f64, window: f64) -> f64 {
    track
        .samples()
        .iter()
        .filter(|p| (p.s - s).abs() <= window)
        .map(|p| p.point.curvature)
        .fold(0.0, |a: f64, k| if k.abs() > a.abs() { k } else { a })
}

/// Curves on `candidates` that turn the same way as the test track does near `fail_s`
/// (within 30 m before it), ranked by how close their peak curvature is, best first.
/// Each curve is reported once (at its sharpest sample), with a start `lead_m` before it.
pub fn similar_stretches(
    test: &Track,
    fail_s: f64,
    candidates: &[&Track],
    lead_m: f64,
) -> Vec<Stretch> {
    let target = curvature_near(test, fail_s - 15.0, 20.0);
    if target == 0.0 {
        return Vec::new();
    }
    let mut out = Vec::new();
    for (ti, t) in candidates.iter().enumerate() {
        // One entry per constant-sign run of curvature: its sharpest point.
        let mut best: Option<(f64, f64)> = None; // (s, k)
        let mut flush = |best: &mut Option<(f64, f64)>| {
            if let Some((s, k)) = best.take() {
                out.push(Stretch {
                    track: ti,
                    start_s: (s - lead_m).max(0.0),
                    apex_s: s,
                    curvature: k,
                    distance: (k.abs().recip() - target.abs().recip()).abs(),
                });
            }
        };
        for p in t.samples() {
            let k = p.point.curvature;
            if k * target > 0.0 {
                if best.is_none_or(|(_, bk)| k.abs() > bk.abs()) {
                    best = Some((p.s, k));
                }
            } else {
                flush(&mut best);
            }
        }
        flush(&mut best);
    }
    out.sort_by(|a, b| {
        a.distance
            .total_cmp(&b.distance)
            .then(a.track.cmp(&b.track))
            .then(a.apex_s.total_cmp(&b.apex_s))
    });
    out
}

/// Wraps a driver and adds seeded steering pulses: with probability `rate` per decision a
/// pulse of `amplitude` (random sign) starts and lasts `length` decisions. Used to provoke
/// deviations that the expert must correct.
pub struct Perturbed<D> {
    /// The driver being disturbed.
    pub inner: D,
    /// Chance per decision that a pulse starts.
    pub rate: f64,
    /// Pulse size, command units.
    pub amplitude: f64,
    /// Pulse length, decisions.
    pub length: u32,
    rng: ChaCha8Rng,
    left: u32,
    sign: f64,
}

impl<D: Driver> Perturbed<D> {
    /// Disturbs `inner` with pulses drawn from `rng`.
    pub fn new(inner: D, rate: f64, amplitude: f64, length: u32, rng: ChaCha8Rng) -> Self {
        Self {
            inner,
            rate,
            amplitude,
            length,
            rng,
            left: 0,
            sign: 1.0,
        }
    }
}

impl<D: Driver> Driver for Perturbed<D> {
    fn name(&self) -> &str {
        self.inner.name()
    }
    fn reset(&mut self) {
        self.inner.reset();
        self.left = 0;
    }
    fn steer(&mut self, obs: &Observation<'_>) -> f64 {
        let base = self.inner.steer(obs);
        if self.left == 0 && self.rng.random::<f64>() < self.rate {
            self.left = self.length;
            self.sign = if self.rng.random::<bool>() { 1.0 } else { -1.0 };
        }
        if self.left > 0 {
            self.left -= 1;
            base + self.sign * self.amplitude
        } else {
            base
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn load(name: &str) -> Track {
        Track::load(Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../tracks/{name}.toml")))
            .unwrap()
    }

    #[test]
    fn the_sharp_right_of_the_test_track_matches_right_curves_on_the_training_tracks() {
        let (test, t1, t2) = (load("test"), load("train1"), load("train2"));
        // The thesis's failure point: the sharp right turn around 204 m.
        let k = curvature_near(&test, 204.0, 20.0);
        assert!(k < -1.0 / 25.0, "{k}");
        let found = similar_stretches(&test, 210.0, &[&t1, &t2], 40.0);
        assert!(!found.is_empty());
        assert!(
            found.iter().all(|s| s.curvature < 0.0),
            "same turn direction only"
        );
        // Best first: the 22 m turn's counterpart, train2's 23 m right, then train1's 24 m.
        assert_eq!(found[0].track, 1);
        assert!((1.0 / found[0].curvature.abs() - 23.0).abs() < 1e-6);
        assert_eq!(found[1].track, 0);
        assert!((1.0 / found[1].curvature.abs() - 24.0).abs() < 1e-6);
        assert!(found.windows(2).all(|w| w[0].distance <= w[1].distance));
        // One entry per curve: train1 has 5 right curves, train2 has 5.
        assert_eq!(found.iter().filter(|s| s.track == 0).count(), 5);
        assert_eq!(found.iter().filter(|s| s.track == 1).count(), 5);
        for s in &found {
            assert!(s.start_s <= s.apex_s && s.apex_s - s.start_s <= 40.0 + 1e-9);
        }
    }

    #[test]
    fn perturbations_are_seeded_pulses() {
        use lanekeep_seed as seed;
        use lanekeep_sim::{Constant, PurePursuit, SimConfig, run_episode};
        let t = Track::load(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/short_straight.toml"),
        )
        .unwrap();
        let cfg = SimConfig::default();
        let calm = run_episode(&t, &cfg, &mut PurePursuit::default(), 1).unwrap();
        let mut p = Perturbed::new(
            PurePursuit::default(),
            0.2,
            0.3,
            3,
            seed::stream(4, "perturb"),
        );
        let shaken = run_episode(&t, &cfg, &mut p, 1).unwrap();
        assert!(
            shaken.max_abs_lateral_m > calm.max_abs_lateral_m + 0.1,
            "{} vs {}",
            shaken.max_abs_lateral_m,
            calm.max_abs_lateral_m
        );
        let mut again = Perturbed::new(
            PurePursuit::default(),
            0.2,
            0.3,
            3,
            seed::stream(4, "perturb"),
        );
        assert_eq!(
            run_episode(&t, &cfg, &mut again, 1).unwrap().trajectory,
            shaken.trajectory
        );
        // Pulses hold for `length` decisions.
        let mut c = Perturbed::new(Constant(0.0), 1.0, 0.5, 2, seed::stream(1, "p"));
        let obs_track = &t;
        let sim = lanekeep_sim::Simulation::new(obs_track, &cfg, 1).unwrap();
        let o = sim.observe(None);
        let v: Vec<f64> = (0..4).map(|_| c.steer(&o)).collect();
        assert!(v.iter().all(|x| x.abs() == 0.5), "{v:?}");
        assert_eq!(v[0], v[1]);
    }
}
