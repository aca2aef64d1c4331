//! `lanekeep._lanekeep.VecEnv`: several episodes stepped together, each on a Rust worker
//! thread with its own renderer, the GIL released for the whole step. The engine of
//! `lanekeep.VectorLaneKeepEnv` (the gymnasium class, in Python, adds the spaces, the
//! autoreset and the seeding rules).
//!
//! Every frame is rendered alone, as the single environment renders it: several cameras
//! in one atlas (`Renderer::render_inputs`) round a few pixels differently from a frame
//! drawn alone, and the vector environment must equal N single ones, whatever the thread
//! count.

use std::path::PathBuf;
use std::sync::Mutex;

use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyList};
use rayon::prelude::*;

use crate::convert::{bytes, info_dict};
use crate::env::not_reset;
use crate::episode::{Episode, Info, Setup};
use crate::error::{BindingError, Result};

/// Most environments in one vector (each keeps a simulator; the renderers are per thread).
const MAX_ENVS: usize = 4096;

/// Several environments, tracks assigned round-robin.
#[pyclass(module = "lanekeep._lanekeep")]
pub struct VecEnv {
    setups: Vec<Setup>,
    episodes: Mutex<Vec<Option<Episode>>>,
    threads: usize,
}

/// What one environment gives back from a step: frame, reward, terminated, truncated, info.
type Out = (Vec<u8>, f64, bool, bool, Info);

type VecStep<'py> = (
    Bound<'py, PyBytes>,
    Vec<f64>,
    Vec<bool>,
    Vec<bool>,
    Bound<'py, PyList>,
);

#[pymethods]
impl VecEnv {
    #[new]
    #[pyo3(signature = (tracks, num_envs, camera=None, sim=None, backend="auto", threads=0))]
    fn new(
        py: Python<'_>,
        tracks: Vec<PathBuf>,
        num_envs: usize,
        camera: Option<PathBuf>,
        sim: Option<PathBuf>,
        backend: &str,
        threads: usize,
    ) -> PyResult<Self> {
        if tracks.is_empty() {
            return Err(BindingError::Input("tracks: give at least one track file".into()).into());
        }
        if num_envs == 0 || num_envs > MAX_ENVS {
            return Err(BindingError::Input(format!(
                "num_envs: {num_envs} is outside 1..={MAX_ENVS}"
            ))
            .into());
        }
        let backend = backend.to_string();
        let setups = py.detach(|| {
            let loaded = tracks
                .iter()
                .map(|t| Setup::load(t, camera.as_deref(), sim.as_deref(), &backend))
                .collect::<Result<Vec<_>>>()?;
            Ok::<_, BindingError>(
                (0..num_envs)
                    .map(|i| loaded[i % loaded.len()].clone())
                    .collect::<Vec<_>>(),
            )
        })?;
        let threads = if threads == 0 {
            std::thread::available_parallelism().map_or(1, |n| n.get())
        } else {
            threads
        }
        .min(num_envs);
        Ok(Self {
            episodes: Mutex::new((0..num_envs).map(|_| None).collect()),
            setups,
            threads,
        })
    }

    /// Starts every environment's episode, env i with `seeds[i]`.
    fn reset<'py>(
        &self,
        py: Python<'py>,
        seeds: Vec<u64>,
    ) -> PyResult<(Bound<'py, PyBytes>, Bound<'py, PyList>)> {
        self.check_len("seeds", seeds.len())?;
        let resets: Vec<Option<u64>> = seeds.into_iter().map(Some).collect();
        let actions = vec![0.0; resets.len()];
        let outs = py.detach(|| self.advance(&actions, &resets))?;
        let (frames, _, _, _, infos) = self.pack(py, outs)?;
        Ok((frames, infos))
    }

    /// One decision of every environment: env i steers `actions[i]`, or, where
    /// `resets[i]` is a seed, starts a new episode with it instead (reward 0).
    fn step<'py>(
        &self,
        py: Python<'py>,
        actions: Vec<f64>,
        resets: Vec<Option<u64>>,
    ) -> PyResult<VecStep<'py>> {
        self.check_len("actions", actions.len())?;
        self.check_len("resets", resets.len())?;
        let outs = py.detach(|| self.advance(&actions, &resets))?;
        self.pack(py, outs)
    }

    /// The full camera frame of environment `index` (800x600 RGB by default).
    fn render_frame<'py>(
        &self,
        py: Python<'py>,
        index: usize,
    ) -> PyResult<(Bound<'py, PyBytes>, u32, u32)> {
        self.check_index(index)?;
        let img = py.detach(|| match self.lock()[index].as_ref() {
            Some(ep) => ep.render_frame(),
            None => Err(not_reset()),
        })?;
        Ok((bytes(py, &img.rgb), img.height, img.width))
    }

    /// Environments in the vector.
    #[getter]
    fn num_envs(&self) -> usize {
        self.setups.len()
    }

    /// Worker threads a step uses.
    #[getter]
    fn threads(&self) -> usize {
        self.threads
    }

    /// The track file of every environment.
    #[getter]
    fn track_paths(&self) -> Vec<PathBuf> {
        self.setups.iter().map(Setup::source).collect()
    }

    /// (height, width) of the full frame.
    #[getter]
    fn frame_shape(&self) -> (u32, u32) {
        let c = &self.setups[0].camera;
        (c.height, c.width)
    }
}

impl VecEnv {
    fn lock(&self) -> std::sync::MutexGuard<'_, Vec<Option<Episode>>> {
        self.episodes.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn check_len(&self, what: &str, n: usize) -> Result<()> {
        if n != self.setups.len() {
            return Err(BindingError::Input(format!(
                "{what}: {n} given for {} environments",
                self.setups.len()
            )));
        }
        Ok(())
    }

    fn check_index(&self, index: usize) -> Result<()> {
        if index >= self.setups.len() {
            return Err(BindingError::Input(format!(
                "index {index}: the vector has {} environments",
                self.setups.len()
            )));
        }
        Ok(())
    }

    /// Steps or restarts every environment on the worker threads. Each one's result
    /// depends on its own episode only, so neither the thread count nor the order in
    /// which threads take them changes anything.
    fn advance(&self, actions: &[f64], resets: &[Option<u64>]) -> Result<Vec<Out>> {
        let mut guard = self.lock();
        let episodes: &mut [Option<Episode>] = &mut guard;
        let outs: Vec<Result<Out>> = lanekeep_imitation::lanes::in_pool(self.threads, || {
            episodes
                .par_iter_mut()
                .zip(self.setups.par_iter())
                .zip(actions.par_iter().zip(resets.par_iter()))
                .with_max_len(1)
                .map(|((slot, setup), (&action, reset))| match reset {
                    Some(seed) => {
                        let (ep, frame, info) = Episode::start(setup, *seed)?;
                        *slot = Some(ep);
                        Ok((frame.rgb, 0.0, false, false, info))
                    }
                    None => match slot.as_mut() {
                        Some(ep) => {
                            let s = ep.step(action)?;
                            Ok((s.frame.rgb, s.reward, s.terminated, s.truncated, s.info))
                        }
                        None => Err(not_reset()),
                    },
                })
                .collect()
        });
        outs.into_iter()
            .enumerate()
            .map(|(i, r)| {
                r.map_err(|e| match e {
                    BindingError::NotFound(m) => BindingError::NotFound(format!("env {i}: {m}")),
                    BindingError::Input(m) => BindingError::Input(format!("env {i}: {m}")),
                    BindingError::Runtime(m) => BindingError::Runtime(format!("env {i}: {m}")),
                })
            })
            .collect()
    }

    fn pack<'py>(&self, py: Python<'py>, outs: Vec<Out>) -> PyResult<VecStep<'py>> {
        let mut frames = Vec::with_capacity(outs.iter().map(|o| o.0.len()).sum());
        let (mut rewards, mut terms, mut truncs) = (Vec::new(), Vec::new(), Vec::new());
        let infos = PyList::empty(py);
        for (f, r, te, tr, info) in outs {
            frames.extend_from_slice(&f);
            rewards.push(r);
            terms.push(te);
            truncs.push(tr);
            infos.append(info_dict(py, &info)?)?;
        }
        Ok((bytes(py, &frames), rewards, terms, truncs, infos))
    }
}
