//! `lanekeep bench`: the benchmarks, one per file, each reporting medians over repeats (text,
//! or JSON with `--json`).

mod closed_loop;
mod policy;
mod render;
mod sim;

pub use closed_loop::{LoopBenchArgs, closed_loop};
pub use policy::{PolicyBenchArgs, policy};
pub use render::{RenderBenchArgs, render};
pub use sim::{SimBenchArgs, sim};

/// The median of `v` (the mean of the middle two for an even count).
fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}
