"""The vector environment equals as many single environments, whatever its threads."""

import numpy as np
import pytest
from gymnasium.vector import SyncVectorEnv

import lanekeep


def _actions(steps, n, seed=3):
    # Hard steering now and then, so that episodes end at different steps and the
    # autoreset is exercised.
    rng = np.random.default_rng(seed)
    a = rng.uniform(-0.25, 0.25, size=(steps, n, 1))
    a[rng.random((steps, n)) < 0.08] = 1.0
    return a


def _rollout(vec, actions, seed):
    obs, info = vec.reset(seed=seed)
    out = [(obs, info)]
    for a in actions:
        out.append(vec.step(a))
    return out


def _assert_same(xs, ys):
    assert len(xs) == len(ys)
    for x, y in zip(xs, ys):
        assert len(x) == len(y)
        for u, v in zip(x, y):
            if isinstance(u, dict):
                assert u.keys() == v.keys()
                for k in u:
                    assert np.array_equal(u[k], v[k]), k
            else:
                assert np.array_equal(u, v)


def test_the_vector_env_equals_n_single_envs(track):
    tracks = [track("short_straight"), track("short_curves"), track("short_sharp")]
    n = 5
    actions = _actions(70, n)
    vec = lanekeep.VectorLaneKeepEnv(tracks, num_envs=n, threads=2)
    sync = SyncVectorEnv(
        [lambda t=tracks[i % 3]: lanekeep.LaneKeepEnv(t) for i in range(n)]
    )
    got = _rollout(vec, actions, seed=40)
    want = _rollout(sync, actions, seed=40)
    _assert_same(got, want)
    ends = sum(int(np.sum(s[2] | s[3])) for s in got[1:])
    assert ends >= 3, "the actions should end several episodes"
    assert vec.observation_space.shape == (n, 66, 200, 3)
    assert vec.action_space.shape == (n, 1)


def test_threads_change_nothing(track):
    tracks = [track("short_curves"), track("short_left")]
    actions = _actions(30, 4, seed=8)
    one = _rollout(lanekeep.VectorLaneKeepEnv(tracks, 4, threads=1), actions, seed=2)
    two = _rollout(lanekeep.VectorLaneKeepEnv(tracks, 4, threads=2), actions, seed=2)
    _assert_same(one, two)


def test_the_expert_drives_every_env_to_the_end(track):
    vec = lanekeep.VectorLaneKeepEnv(track("short_sharp"), num_envs=3)
    _, info = vec.reset(seed=[5, 6, 7])
    assert list(info["seed"]) == [5, 6, 7]
    done = np.zeros(3, dtype=bool)
    for _ in range(400):
        _, _, te, tr, info = vec.step(info["expert_action"].reshape(3, 1))
        for i in np.flatnonzero(te | tr):
            assert info["end"][i] == "finished"
            done[i] = True
        if done.all():
            break
    assert done.all()


def test_vector_bad_input(track, tmp_path):
    with pytest.raises(ValueError, match="num_envs"):
        lanekeep.VectorLaneKeepEnv(track("short_curves"), num_envs=0)
    with pytest.raises(FileNotFoundError, match="nope.toml"):
        lanekeep.VectorLaneKeepEnv([track("short_curves"), tmp_path / "nope.toml"], 2)
    vec = lanekeep.VectorLaneKeepEnv(track("short_curves"), num_envs=2)
    vec.reset(seed=0)
    with pytest.raises(ValueError, match="actions"):
        vec.step(np.zeros((3, 1)))
    with pytest.raises(ValueError, match="seed"):
        vec.reset(seed=[1, 2, 3])
