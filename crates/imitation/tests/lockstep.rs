//! Batched closed-loop inference: runs stepped in lockstep, their frames through the
//! network in one batch, are the same runs, bit for bit, as each driven alone. Needs a
//! graphics adapter (Mesa's lavapipe or llvmpipe).

use std::path::{Path, PathBuf};

use lanekeep_imitation::experiment::workers::{drive_policy, with_renderer};
use lanekeep_imitation::lockstep::drive_policy_lockstep;
use lanekeep_imitation::renderers::Sight;
use lanekeep_policy::{Architecture, PilotNet};
use lanekeep_render::{Backend, CameraConfig, SceneConfig};
use lanekeep_sim::SimConfig;
use lanekeep_track::Track;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/fixtures")
        .join(name)
}

/// The three short fixture tracks.
fn tracks() -> Vec<Track> {
    [
        "short_curves.toml",
        "short_straight.toml",
        "short_sharp.toml",
    ]
    .iter()
    .map(|n| Track::load(fixture(n)).unwrap())
    .collect()
}

#[test]
fn lockstep_runs_equal_the_same_runs_driven_alone() {
    let tracks = tracks();
    let sim = SimConfig::default();
    let camera = CameraConfig::default();
    let world = SceneConfig::default();
    let sight = Sight {
        camera: &camera,
        world: &world,
        backend: Backend::default(),
    };
    // The policy alone at the wheel (untrained networks: short runs).
    for seed in [2, 5] {
        let net = PilotNet::new(Architecture::default(), seed, &candle_core::Device::Cpu).unwrap();
        let runs: Vec<(&Track, u64)> = tracks
            .iter()
            .flat_map(|t| (1..=3u64).map(move |r| (t, 100 * seed + r)))
            .collect();
        let done = std::sync::atomic::AtomicU64::new(0);
        let together = drive_policy_lockstep(&runs, &sim, sight, &net, &|d, n| {
            assert!(d <= n);
            done.store(d, std::sync::atomic::Ordering::Relaxed);
        })
        .unwrap();
        assert_eq!(done.into_inner(), runs.len() as u64);
        for (&(track, run_seed), got) in runs.iter().zip(&together) {
            let alone = with_renderer(track, sight, |r| {
                drive_policy(track, &sim, run_seed, r, &net)
            })
            .unwrap();
            assert_eq!(
                lanekeep_sim::trajectory_csv(&got.trajectory),
                lanekeep_sim::trajectory_csv(&alone.trajectory),
                "{} seed {run_seed}",
                track.source().display()
            );
            assert_eq!(got, &alone);
        }
    }
}

/// The network and the expert steering together (expert + 0.3 x network): runs that go on
/// for different numbers of decisions, so that cars leave the lockstep at different
/// times, each still equal to the run driven alone.
#[test]
fn lockstep_runs_that_end_at_different_decisions_equal_them_driven_alone() {
    let tracks = tracks();
    let sim = SimConfig::default();
    let camera = CameraConfig::default();
    let world = SceneConfig::default();
    let sight = Sight {
        camera: &camera,
        world: &world,
        backend: Backend::default(),
    };
    let net = PilotNet::new(Architecture::default(), 7, &candle_core::Device::Cpu).unwrap();
    let runs: Vec<(&Track, u64)> = tracks
        .iter()
        .flat_map(|t| (1..=3u64).map(move |r| (t, 40 + r)))
        .collect();
    let mixed = || {
        let mut expert = lanekeep_sim::PurePursuit::default();
        move |obs: &lanekeep_sim::Observation<'_>, out: f32| {
            expert.command(obs) + 0.3 * f64::from(out)
        }
    };
    let together = lanekeep_imitation::lockstep::drive_lockstep(
        &runs,
        &sim,
        sight,
        &net,
        runs.iter().map(|_| mixed()).collect(),
        &|_, _| {},
    )
    .unwrap();
    let mut lengths = Vec::new();
    for (&(track, seed), got) in runs.iter().zip(&together) {
        let mut decide = mixed();
        let alone = with_renderer(track, sight, |r| {
            lanekeep_imitation::drive_with_camera(track, &sim, seed, r, |obs, input| {
                Ok(Some(decide(obs, net.predict(&input.rgb)?[0])))
            })
        })
        .unwrap();
        assert_eq!(got, &alone, "{} seed {seed}", track.source().display());
        lengths.push(got.trajectory.len());
    }
    lengths.sort_unstable();
    lengths.dedup();
    assert!(
        lengths.len() > 2,
        "the runs should end at different decisions: {lengths:?}"
    );
}
