"""The gymnasium environment."""

from __future__ import annotations

import os
from typing import Any, Optional, Union

import gymnasium as gym
import numpy as np

from . import _common
from ._lanekeep import Env as _Env

PathLike = Union[str, "os.PathLike[str]"]


class LaneKeepEnv(gym.Env):
    """Lane keeping on one track at 20 km/h, seen through the car's camera.

    Args:
        track: a track file (TOML, see ``tracks/`` and the track format in ``docs/tracks.md``).
        seed: the first ``reset()`` without a seed acts as ``reset(seed=seed)``.
        camera: a camera config file (TOML; the defaults otherwise).
        sim: a simulator config file (TOML: rates, speed, vehicle, noise; the defaults,
            the thesis's 20 km/h and 5 Hz decisions, otherwise).
        render_mode: ``None`` or ``"rgb_array"`` (``render()`` returns the 800x600 frame).
        backend: ``"auto"``, ``"vulkan"`` or ``"gl"``: the software rasterizer renders
            without a GPU or display. One backend per process.

    Observation: the 66x200x3 uint8 model input. Action: steering in [-1, 1], one
    number, held for a decision (0.2 s at 5 Hz); values outside are clamped by the car,
    and actuator noise is added as configured. Reward: metres of route progress during
    the step (arc length of the car's centre along the route, clamped to the route; the
    sum over an episode is how far along the route it got). Terminated: the car reached
    the end of the route, left the road, or crossed into the opposite lane; truncated:
    the time limit ran out. ``info``: ``progress_m``, ``distance_m`` (odometer),
    ``lateral_m`` (from the right-lane centre, positive left), ``heading_error_rad``,
    ``end`` (``None``, ``"finished"``, ``"off_road"``, ``"opposite_lane"`` or
    ``"timeout"``), ``expert_action`` (the human-like expert's command for this
    state, a float: pass it back as the action to let the expert drive, exactly),
    ``seed``, ``decision``, ``time_s`` and ``track_length_m``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 5}

    def __init__(
        self,
        track: PathLike,
        seed: Optional[int] = None,
        camera: Optional[PathLike] = None,
        sim: Optional[PathLike] = None,
        render_mode: Optional[str] = None,
        backend: str = "auto",
    ):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode: {render_mode!r}; expected None or 'rgb_array'"
            )
        self._core = _Env(
            os.fspath(track),
            None if camera is None else os.fspath(camera),
            None if sim is None else os.fspath(sim),
            backend,
        )
        self.render_mode = render_mode
        self.observation_space = _common.observation_space()
        self.action_space = _common.action_space()
        self.metadata = dict(self.metadata, render_fps=self._core.decision_hz)
        self.track_name = self._core.track_name
        self._first_seed = seed

    def reset(
        self, *, seed: Optional[int] = None, options: Optional[dict[str, Any]] = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Starts an episode. With ``seed``, the episode's seed is ``seed`` (the run of
        ``lanekeep drive`` whose runs.json lists it) and the generator is re-seeded;
        without, the seed is drawn from the generator."""
        if seed is None:
            seed, self._first_seed = self._first_seed, None
        else:
            self._first_seed = None
        super().reset(seed=seed)
        s = _common.episode_seed(seed, self.np_random)
        raw, info = self._core.reset(s)
        return _common.frames(raw), _common.info(info)

    def step(self, action) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        raw, reward, terminated, truncated, info = self._core.step(_common.steering(action))
        return _common.frames(raw), reward, terminated, truncated, _common.info(info)

    def render(self) -> Optional[np.ndarray]:
        """The full camera frame (600x800x3 uint8 by default) with ``render_mode="rgb_array"``."""
        if self.render_mode is None:
            gym.logger.warn(
                "render() without a render_mode: make the env with render_mode='rgb_array'"
            )
            return None
        raw, h, w = self._core.render_frame()
        return _common.image(raw, h, w)
