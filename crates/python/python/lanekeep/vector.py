"""The gymnasium vector environment: N episodes stepped together in Rust threads."""

from __future__ import annotations

import os
from typing import Any, Optional, Sequence, Union

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _common
from ._lanekeep import VecEnv as _VecEnv

PathLike = Union[str, "os.PathLike[str]"]


class VectorLaneKeepEnv(VectorEnv):
    """``num_envs`` lane-keeping environments, tracks assigned round-robin from
    ``tracks``, stepped together: one call into Rust per step, the GIL released, every
    environment on a worker thread with its own renderer (``threads``: 0 for one per
    core). Each environment behaves exactly as a :class:`lanekeep.LaneKeepEnv` on its
    track: observations, rewards, ends and infos equal those of
    ``gymnasium.vector.SyncVectorEnv`` over single environments, whatever the thread
    count.

    Autoreset is gymnasium's default, next-step: the step after an episode ends
    resets that environment (reward 0, its action ignored). ``reset(seed=s)`` gives
    environment i the seed ``s + i``; a list gives one seed per environment.
    """

    metadata = {
        "render_modes": ["rgb_array"],
        "render_fps": 5,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(
        self,
        tracks: Union[PathLike, Sequence[PathLike]],
        num_envs: int,
        camera: Optional[PathLike] = None,
        sim: Optional[PathLike] = None,
        render_mode: Optional[str] = None,
        backend: str = "auto",
        threads: int = 0,
    ):
        if isinstance(tracks, (str, os.PathLike)):
            tracks = [tracks]
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode: {render_mode!r}; expected None or 'rgb_array'"
            )
        if not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs: {num_envs!r} is not a positive integer")
        self._core = _VecEnv(
            [os.fspath(t) for t in tracks],
            int(num_envs),
            None if camera is None else os.fspath(camera),
            None if sim is None else os.fspath(sim),
            backend,
            int(threads),
        )
        self.num_envs = int(num_envs)
        self.render_mode = render_mode
        self.single_observation_space = _common.observation_space()
        self.single_action_space = _common.action_space()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._rngs: list[Optional[np.random.Generator]] = [None] * self.num_envs
        self._autoreset = np.zeros(self.num_envs, dtype=np.bool_)

    @property
    def threads(self) -> int:
        """Worker threads a step uses."""
        return self._core.threads

    def _rng(self, i: int) -> np.random.Generator:
        if self._rngs[i] is None:
            self._rngs[i], _ = seeding.np_random()
        return self._rngs[i]

    def _seed(self, i: int, given: Optional[int]) -> int:
        # gymnasium.Env.reset's rule, per environment: a seed re-seeds the generator.
        if given is not None:
            self._rngs[i], _ = seeding.np_random(int(given))
        return _common.episode_seed(given, self._rng(i))

    def reset(
        self,
        *,
        seed: Optional[Union[int, Sequence[Optional[int]]]] = None,
        options: Optional[dict[str, Any]] = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(
                    f"seed: {len(seeds)} seeds given for {self.num_envs} environments"
                )
        episode_seeds = [self._seed(i, s) for i, s in enumerate(seeds)]
        raw, infos = self._core.reset(episode_seeds)
        self._autoreset[:] = False
        return _common.frames(raw, self.num_envs), self._infos(infos)

    def step(self, actions):
        a = np.asarray(actions, dtype=np.float64)
        if a.size != self.num_envs:
            raise ValueError(
                f"actions: expected shape ({self.num_envs}, 1), got {np.shape(actions)}"
            )
        steer = [_common.steering(x) for x in a.reshape(self.num_envs, 1)]
        resets = [
            self._seed(i, None) if self._autoreset[i] else None
            for i in range(self.num_envs)
        ]
        raw, rewards, terminated, truncated, infos = self._core.step(steer, resets)
        terminated = np.array(terminated, dtype=np.bool_)
        truncated = np.array(truncated, dtype=np.bool_)
        self._autoreset = terminated | truncated
        return (
            _common.frames(raw, self.num_envs),
            np.array(rewards, dtype=np.float64),
            terminated,
            truncated,
            self._infos(infos),
        )

    def _infos(self, infos: list[dict]) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for i, info in enumerate(infos):
            out = self._add_info(out, _common.info(info), i)
        return out

    def render(self) -> Optional[tuple[np.ndarray, ...]]:
        """Every environment's full camera frame, with ``render_mode="rgb_array"``."""
        if self.render_mode is None:
            return None
        return tuple(
            _common.image(*self._core.render_frame(i)) for i in range(self.num_envs)
        )
