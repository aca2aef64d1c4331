"""The gymnasium environment: the API contract, the expert, determinism, bad input."""

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import lanekeep
from conftest import expert_episode, read_json


def test_check_env_passes(track):
    env = lanekeep.LaneKeepEnv(track("short_curves"), render_mode="rgb_array")
    check_env(env, skip_render_check=False)
    assert env.observation_space == gym.spaces.Box(0, 255, (66, 200, 3), np.uint8)
    assert env.action_space == gym.spaces.Box(-1, 1, (1,), np.float32)
    assert env.metadata["render_fps"] == 5
    # Through the registry too, with gymnasium's own wrappers around it.
    made = gym.make("lanekeep/LaneKeep-v0", track=track("short_sharp"), render_mode="rgb_array")
    check_env(made.unwrapped)
    obs, info = made.reset(seed=4)
    assert made.observation_space.contains(obs) and "expert_action" in info


def test_the_expert_through_info_finishes_every_fixture_track(track):
    for name in ["short_curves", "short_sharp", "short_left", "short_straight"]:
        env = lanekeep.LaneKeepEnv(track(name))
        frames, rewards, infos, terminated, truncated = expert_episode(env, seed=11)
        last = infos[-1]
        assert terminated and not truncated, (name, last)
        assert last["end"] == "finished", (name, last)
        assert last["progress_m"] == pytest.approx(last["track_length_m"])
        # The reward is progress: the episode's sum is how far along the route it got.
        assert math.fsum(rewards) == pytest.approx(last["progress_m"], abs=1e-9)
        assert all(r > 0 for r in rewards), name
        # At 20 km/h and 5 Hz, a decision covers about 1.1 m.
        assert sum(rewards) / len(rewards) == pytest.approx(20 / 3.6 / 5, rel=0.05)
        assert abs(last["lateral_m"]) < 0.5
        assert all(f.shape == (66, 200, 3) and f.dtype == np.uint8 for f in frames)


def test_a_seeded_episode_equals_lanekeep_drive(cli, track, tmp_path):
    tracks = [track("short_curves"), track("short_sharp")]
    args = ["drive", "--runs", "2", "--seed", "99", "--out", tmp_path / "drive"]
    for t in tracks:
        args += ["--track", t]
    cli(*args)
    rows = read_json(tmp_path / "drive" / "runs.json")
    assert len(rows) == 4
    for t in tracks:
        env = lanekeep.LaneKeepEnv(t)
        for row in [r for r in rows if r["track"] == t.stem]:
            assert row["seed"] == lanekeep.run_seed(99, t.stem, row["run"])
            _, _, infos, _, _ = expert_episode(env, seed=row["seed"])
            last = infos[-1]
            # To the last bit: the same physics, noise streams and expert.
            assert last["distance_m"] == row["distance_m"], (t.stem, row["run"])
            assert last["progress_m"] == row["progress_m"]
            assert last["time_s"] == row["duration_s"]
            assert last["end"] == row["end"]
            assert max(abs(i["lateral_m"]) for i in infos) <= row["max_abs_lateral_m"]


def test_same_seed_same_episode_and_gymnasium_seeding(track):
    t = track("short_curves")
    rng = np.random.default_rng(5)
    actions = rng.uniform(-0.3, 0.3, size=40)

    def episode(env, **reset):
        obs, info = env.reset(**reset)
        out = [obs]
        for a in actions:
            obs, r, te, tr, info = env.step(np.array([a], dtype=np.float32))
            out.append(obs)
            if te or tr:
                break
        return np.stack(out), info

    a, b = lanekeep.LaneKeepEnv(t), lanekeep.LaneKeepEnv(t)
    fa, ia = episode(a, seed=123)
    fb, ib = episode(b, seed=123)
    assert np.array_equal(fa, fb) and ia == ib
    # Without a seed, the next episode's seed comes from the generator reset(seed=...)
    # seeded: the same for both, and another episode than the first.
    fa2, ia2 = episode(a)
    fb2, ib2 = episode(b)
    assert ia2 == ib2 and np.array_equal(fa2, fb2)
    assert ia2["seed"] != ia["seed"]
    # The constructor's seed stands in for the first reset's.
    c = lanekeep.LaneKeepEnv(t, seed=123)
    fc, ic = episode(c)
    assert np.array_equal(fc, fa) and ic == ia
    # Another seed, another start (the start pose is perturbed from the seed).
    fd, _ = episode(lanekeep.LaneKeepEnv(t), seed=124)
    assert not np.array_equal(fd[0], fa[0])


def test_ends_off_road_and_opposite_lane_are_terminations(track):
    env = lanekeep.LaneKeepEnv(track("short_straight"))
    for steer, end in [(-1.0, "off_road"), (1.0, "opposite_lane")]:
        env.reset(seed=1)
        while True:
            _, _, terminated, truncated, info = env.step(steer)
            if terminated or truncated:
                break
        assert terminated and not truncated and info["end"] == end
        with pytest.raises(RuntimeError, match="reset"):
            env.step(0.0)


def test_render_gives_the_full_frame(track):
    env = lanekeep.LaneKeepEnv(track("short_curves"), render_mode="rgb_array")
    env.reset(seed=3)
    frame = env.render()
    assert frame.shape == (600, 800, 3) and frame.dtype == np.uint8
    # Sky above, road below.
    assert frame[:100].mean(axis=(0, 1))[2] > frame[-100:].mean(axis=(0, 1))[2]
    assert lanekeep.LaneKeepEnv(track("short_curves")).render() is None


def test_bad_input_raises_python_exceptions_naming_the_problem(track, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("name = 'x'\n[road]\nlane_width_m = -3\n")
    with pytest.raises(ValueError, match="bad.toml"):
        lanekeep.LaneKeepEnv(bad)
    with pytest.raises(ValueError, match="bad.toml"):
        lanekeep.Track(bad)
    with pytest.raises(FileNotFoundError, match="missing.toml"):
        lanekeep.LaneKeepEnv(tmp_path / "missing.toml")
    sim = tmp_path / "sim.toml"
    sim.write_text("speed_kmh = -20\n")
    with pytest.raises(ValueError, match="sim.toml"):
        lanekeep.LaneKeepEnv(track("short_curves"), sim=sim)
    with pytest.raises(ValueError, match="backend"):
        lanekeep.LaneKeepEnv(track("short_curves"), backend="metal")
    with pytest.raises(ValueError, match="render_mode"):
        lanekeep.LaneKeepEnv(track("short_curves"), render_mode="human")
    env = lanekeep.LaneKeepEnv(track("short_curves"))
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0.0)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="not a steering command"):
        env.step(float("nan"))
    with pytest.raises(ValueError, match="one steering command"):
        env.step([0.1, 0.2])


def test_track_length_curves_and_projection(track):
    t = lanekeep.Track(track("short_curves"))
    assert t.name == "short_curves"
    assert t.length == pytest.approx(209.3411945678072)
    assert [c["direction"] for c in t.curves] == ["left", "right"]
    assert all(c["min_radius_m"] > 0 for c in t.curves)
    for s in [0.0, 50.0, 120.0, 200.0]:
        x, y, heading, _ = t.point_at(s)
        f = t.project(x, y, heading)
        assert f["s"] == pytest.approx(s, abs=1e-6)
        assert f["lateral_from_centre"] == pytest.approx(0.0, abs=1e-6)
        assert f["heading_error"] == pytest.approx(0.0, abs=1e-6)
    # A point 1 m left of the centre line is 1 m from it, right-lane offset included.
    x, y, heading, _ = t.point_at(10.0)
    f = t.project(x - math.sin(heading), y + math.cos(heading))
    assert f["lateral_from_centre"] == pytest.approx(1.0, abs=1e-6)
    assert f["lateral_offset"] == pytest.approx(1.0 - t.right_lane_offset, abs=1e-6)
    with pytest.raises(ValueError, match="finite"):
        t.project(float("inf"), 0.0)
