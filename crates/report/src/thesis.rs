//! The thesis's results as data: tables 4.1-4.6, transcribed into
//! `assets/reference/thesis.toml` and compiled in, for the fidelity report.

use serde::Deserialize;

use lanekeep_imitation::experiment::Algorithm;

const TEXT: &str = include_str!("../../../assets/reference/thesis.toml");

/// One evaluation run of the thesis: per track (train1, train2, test) the distance driven
/// and whether it finished.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ThesisRun {
    /// Iteration, 1-based.
    pub iteration: u32,
    /// Run, 1-based.
    pub run: u32,
    /// Distance driven per track, metres.
    pub distance_m: [f64; 3],
    /// Finished per track.
    pub finished: [bool; 3],
}

/// One algorithm's tables.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ThesisAlgorithm {
    /// The algorithm (lanekeep's name).
    pub name: Algorithm,
    /// Which of tables 4.1-4.4.
    pub table: String,
    /// Iterations it ran.
    pub iterations_run: u32,
    /// Every run.
    pub runs: Vec<ThesisRun>,
    /// Table 4.5 per iteration: validation MSE, then (not for SafeDAGGER) the previous
    /// task's data MSE.
    pub mse: Vec<Vec<f64>>,
    /// Table 4.6: samples collected per iteration.
    pub samples: Vec<u64>,
}

/// The thesis's results.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Thesis {
    /// Track names, in the runs' order.
    pub tracks: [String; 3],
    /// Their lengths, metres.
    pub track_lengths_m: [f64; 3],
    /// The base model's distances driven, the range the text gives.
    pub base_distance_m: [f64; 2],
    /// The four algorithms.
    pub algorithm: Vec<ThesisAlgorithm>,
}

impl Thesis {
    /// The transcription shipped with lanekeep.
    pub fn reference() -> Self {
        toml::from_str(TEXT).expect("assets/reference/thesis.toml is valid (tested)")
    }

    /// One algorithm's tables, if the thesis has it.
    pub fn get(&self, a: Algorithm) -> Option<&ThesisAlgorithm> {
        self.algorithm.iter().find(|t| t.name == a)
    }
}

impl ThesisAlgorithm {
    /// Runs of iteration `i`.
    pub fn runs_of(&self, i: u32) -> impl Iterator<Item = &ThesisRun> {
        self.runs.iter().filter(move |r| r.iteration == i)
    }

    /// The first iteration with every run on every track finished.
    pub fn first_all_finished(&self) -> Option<u32> {
        (1..=self.iterations_run).find(|&i| self.runs_of(i).all(|r| r.finished.iter().all(|&f| f)))
    }

    /// Mean test-track completion in percent at iteration `i` (distance over the track's
    /// length, at most 100 %), as figure 4.1.
    pub fn test_completion(&self, i: u32, test_length_m: f64) -> Option<f64> {
        let v: Vec<f64> = self
            .runs_of(i)
            .map(|r| (100.0 * r.distance_m[2] / test_length_m).min(100.0))
            .collect();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    }

    /// Where the test runs of iteration `i` that did not finish ended (distance, m).
    pub fn test_failures(&self, i: u32) -> Vec<f64> {
        self.runs_of(i)
            .filter(|r| !r.finished[2])
            .map(|r| r.distance_m[2])
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_transcription_matches_the_text_of_chapter_4() {
        let t = Thesis::reference();
        assert_eq!(t.algorithm.len(), 4);
        for a in &t.algorithm {
            for i in 1..=a.iterations_run {
                assert_eq!(a.runs_of(i).count(), 3, "{:?} iteration {i}", a.name);
            }
            assert_eq!(a.runs.len() as u32, 3 * a.iterations_run);
            assert_eq!(a.mse.len() as u32, a.iterations_run);
        }
        let get = |a| t.get(a).unwrap();
        // "SafeDAGGER reaches 100% after four iterations, the rehearsal approach reaches
        // 100% after two iterations and EWC-SD only reaches 87%" (figure 4.1).
        assert_eq!(get(Algorithm::Safedagger).first_all_finished(), Some(4));
        assert_eq!(get(Algorithm::EwcSdRehearsal).first_all_finished(), Some(2));
        assert_eq!(get(Algorithm::EwcSd).first_all_finished(), None);
        assert_eq!(get(Algorithm::Naive).first_all_finished(), None);
        let ewc10 = get(Algorithm::EwcSd).test_completion(10, 1939.0).unwrap();
        assert!((ewc10 - 87.0).abs() < 1.0, "{ewc10}");
        // "In the third iteration, the model fails after 204 meters on the test track".
        assert_eq!(
            get(Algorithm::Safedagger).test_failures(3),
            vec![204.4, 204.5, 204.4]
        );
        // Table 4.6's means: 447.6 (over three iterations), 440.9, 454.5, 448.3.
        let mean = |a| {
            let s = &get(a).samples;
            s.iter().sum::<u64>() as f64 / s.len() as f64
        };
        assert!((mean(Algorithm::Safedagger) - 447.67).abs() < 0.01);
        assert!((mean(Algorithm::EwcSd) - 440.9).abs() < 0.01);
        assert!((mean(Algorithm::EwcSdRehearsal) - 454.5).abs() < 0.01);
        assert!((mean(Algorithm::Naive) - 448.25).abs() < 0.01);
    }
}
