"""What the single and the vector environment share: spaces, seeds, frames and infos."""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

#: Height, width and channels of an observation: PilotNet's camera input.
OBS_SHAPE = (66, 200, 3)

#: Episode seeds drawn when ``reset()`` is given none are below this.
SEED_BOUND = 2**63


def observation_space() -> spaces.Box:
    return spaces.Box(0, 255, OBS_SHAPE, np.uint8)


def action_space() -> spaces.Box:
    return spaces.Box(-1.0, 1.0, (1,), np.float32)


def episode_seed(given, rng: np.random.Generator) -> int:
    """The seed of the next episode: the one given, else one drawn from the env's
    generator (which ``reset(seed=...)`` seeded, gymnasium's rule)."""
    if given is not None:
        return int(given)
    return int(rng.integers(0, SEED_BOUND))


def steering(action) -> float:
    """The steering command of an action: a number or an array of one number. Kept as
    float64, so that ``info["expert_action"]`` passed back steers exactly."""
    a = np.asarray(action, dtype=np.float64).reshape(-1)
    if a.size != 1:
        raise ValueError(
            f"action: expected one steering command in [-1, 1], got shape {np.shape(action)}"
        )
    value = float(a[0])
    if not np.isfinite(value):
        raise ValueError(f"action: {value} is not a steering command in [-1, 1]")
    return value


def frames(raw: bytes, n: int | None = None) -> np.ndarray:
    """Observation bytes as a writable uint8 array (one frame, or ``n``)."""
    a = np.frombuffer(raw, dtype=np.uint8)
    shape = OBS_SHAPE if n is None else (n, *OBS_SHAPE)
    return a.reshape(shape).copy()


def image(raw: bytes, height: int, width: int) -> np.ndarray:
    return np.frombuffer(raw, dtype=np.uint8).reshape(height, width, 3).copy()


def info(raw: dict) -> dict:
    """The Rust info with numpy-friendly types: seeds are unsigned 64-bit."""
    raw["seed"] = np.uint64(raw["seed"])
    return raw
