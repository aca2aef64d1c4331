"""Datasets and results read from disk: a round trip against the command line, and
corrupt files refused."""

import json

import numpy as np
import pytest

import lanekeep
from conftest import read_json


def test_dataset_round_trip_against_lanekeep_record(cli, track, tmp_path):
    t = track("short_curves")
    out = tmp_path / "data"
    cli("record", "--track", t, "--samples", "250", "--seed", "31", "--out", out)
    ds = lanekeep.read_dataset(out)
    n = read_json(out / "manifest.json")["samples"]
    assert n == 250
    assert ds.frames.shape == (n, 66, 200, 3) and ds.frames.dtype == np.uint8
    assert ds.labels.shape == (n,) and ds.labels.dtype == np.float32
    p = ds.provenance
    assert set(p["track"]) == {"short_curves"} and set(p["driver"]) == {"expert"}
    assert np.array_equal(ds.labels, p["steering"].astype(np.float32))
    assert p["seed"].dtype == np.uint64
    # Every sample is the frame and label the environment gives at that decision of that
    # run: the same episode, replayed from its seed.
    env = lanekeep.LaneKeepEnv(t)
    for run in np.unique(p["run"]):
        rows = np.flatnonzero(p["run"] == run)
        seed = int(p["seed"][rows[0]])
        assert seed == lanekeep.run_seed(31, "short_curves", int(run))
        obs, info = env.reset(seed=seed)
        by_decision = {}
        while True:
            by_decision[info["decision"]] = (obs, info)
            obs, _, te, tr, info = env.step(info["expert_action"])
            if te or tr:
                break
        for i in rows:
            frame, at = by_decision[int(p["decision"][i])]
            assert np.array_equal(ds.frames[i], frame), (run, p["decision"][i])
            assert p["steering"][i] == at["expert_action"]
            assert p["s_m"][i] == at["progress_m"] or p["s_m"][i] < 0


def test_a_corrupt_or_missing_dataset_is_refused(cli, track, tmp_path):
    out = tmp_path / "data"
    cli("record", "--track", track("short_straight"), "--samples", "20", "--out", out)
    manifest = read_json(out / "manifest.json")
    chunk = out / manifest["chunks"][0]["file"]
    raw = bytearray(chunk.read_bytes())
    raw[1000] ^= 0xFF
    chunk.write_bytes(bytes(raw))
    with pytest.raises(ValueError, match=r"checksum.*|.*checksum") as e:
        lanekeep.read_dataset(out)
    assert chunk.name in str(e.value)
    with pytest.raises(FileNotFoundError, match="elsewhere"):
        lanekeep.read_dataset(tmp_path / "elsewhere")


def test_read_results_of_an_experiment(cli, tmp_path):
    out = tmp_path / "exp"
    cli("experiment", "--preset", "tiny", "--algorithms", "naive", "--out", out)
    r = lanekeep.read_results(out)
    raw = read_json(out / "results.json")
    assert r.name == "tiny" and r.seed == raw["seed"]
    assert r.algorithms == ["naive"]
    assert r.runs == raw["runs"] and r.iterations == raw["iterations"]
    assert len(r.runs) > 0 and {"distance_m", "finished", "iteration"} <= r.runs[0].keys()
    try:
        import pandas  # noqa: F401
    except ImportError:
        with pytest.raises(ImportError, match="pandas"):
            r.runs_frame()
    else:
        assert len(r.runs_frame()) == len(r.runs)
    # A results file with a field of the wrong type is refused, naming the file.
    raw["runs"][0]["distance_m"] = "far"
    (out / "results.json").write_text(json.dumps(raw))
    with pytest.raises(ValueError, match="results.json"):
        lanekeep.read_results(out)
    with pytest.raises(FileNotFoundError, match="results.json"):
        lanekeep.read_results(tmp_path)
