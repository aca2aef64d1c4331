"""lanekeep: a headless, deterministic lane-keeping driving simulator for imitation and
continual-learning research.

- :class:`LaneKeepEnv`: a gymnasium environment. Observation: the 66x200 RGB camera input
  of the thesis's PilotNet; action: steering in [-1, 1] at 5 Hz, speed held at 20 km/h;
  reward: metres of route progress; ``info["expert_action"]``: the scripted expert's
  command for the current state, for DAgger-style loops.
- :class:`VectorLaneKeepEnv`: several environments stepped in Rust threads, the GIL
  released, equal to as many single environments.
- :func:`read_dataset`, :func:`read_results`: a dataset or an experiment's results from
  disk, checked as the command line checks them, as numpy arrays and lists of dicts.
- :class:`Track`: a track file's route, curves and Frenet projection.

Same seed, same episode, bit for bit: ``reset(seed=s)`` drives exactly the run of
``lanekeep drive`` whose ``runs.json`` lists seed ``s``.
"""

import gymnasium as _gym

from ._lanekeep import Track, __version__, run_seed
from .data import Dataset, Results, read_dataset, read_results
from .env import LaneKeepEnv
from .vector import VectorLaneKeepEnv

# gymnasium.make("lanekeep/LaneKeep-v0", track="tracks/train1.toml", ...)
_gym.register(id="lanekeep/LaneKeep-v0", entry_point="lanekeep.env:LaneKeepEnv")

__all__ = [
    "Dataset",
    "LaneKeepEnv",
    "Results",
    "Track",
    "VectorLaneKeepEnv",
    "__version__",
    "read_dataset",
    "read_results",
    "run_seed",
]
