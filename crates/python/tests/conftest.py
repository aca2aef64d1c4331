"""Shared fixtures: the repository's fixture tracks and the `lanekeep` command line the
tests compare the Python package against."""

import json
import os
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[3]
FIXTURES = REPO / "tests" / "fixtures"


def _bin() -> Path:
    p = Path(os.environ.get("LANEKEEP_BIN", REPO / "target" / "debug" / "lanekeep"))
    if not p.is_file():
        raise RuntimeError(
            f"{p}: the lanekeep binary is missing; build it (cargo build --bin lanekeep) "
            "or set LANEKEEP_BIN (crates/python/test.sh does both)"
        )
    return p


@pytest.fixture(scope="session")
def cli():
    """Runs `lanekeep ARGS...`, failing the test with its stderr when it fails."""
    exe = _bin()

    def run(*args):
        r = subprocess.run(
            [str(exe), *map(str, args)], capture_output=True, text=True, cwd=REPO
        )
        assert r.returncode == 0, f"lanekeep {' '.join(map(str, args))}:\n{r.stderr}"
        return r.stdout

    return run


@pytest.fixture(scope="session")
def track():
    """A fixture track's path by name (tests/fixtures/NAME.toml)."""
    return lambda name: FIXTURES / f"{name}.toml"


def expert_episode(env, seed):
    """Drives one episode with the expert through info["expert_action"]; returns the
    observations, rewards and infos, and the final flags."""
    obs, info = env.reset(seed=seed)
    frames, rewards, infos = [obs], [], [info]
    while True:
        obs, r, terminated, truncated, info = env.step(info["expert_action"])
        frames.append(obs)
        rewards.append(r)
        infos.append(info)
        if terminated or truncated:
            return frames, rewards, infos, terminated, truncated


def read_json(path):
    return json.loads(Path(path).read_text())
