//! Drives the expert over the given tracks and prints each run's metrics.
use lanekeep_sim::{PurePursuit, SimConfig, run_episode, seed};
use lanekeep_track::Track;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let look: f64 = std::env::var("LOOK")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(6.0);
    let lead: f64 = std::env::var("LEAD")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0.1);
    let cfg = SimConfig::default();
    for path in &args {
        let track = Track::load(path).unwrap();
        for run in 1..=3 {
            let mut e = PurePursuit::new(look, lead);
            let t0 = std::time::Instant::now();
            let r = run_episode(
                &track,
                &cfg,
                &mut e,
                seed::run_seed(20180423, track.name(), run),
            )
            .unwrap();
            println!(
                "{} run {run}: {:?} dist {:.1} prog {:.1}/{:.1} max|lat| {:.3} mean {:.3} in {:.3}s ({} steps)",
                track.name(),
                r.end,
                r.distance_m,
                r.progress_m,
                track.length(),
                r.max_abs_lateral_m,
                r.mean_abs_lateral_m,
                t0.elapsed().as_secs_f64(),
                r.physics_steps
            );
        }
    }
}
