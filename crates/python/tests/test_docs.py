"""The README's Python DAgger loop and the numpy example run as written."""

import os
import re
import subprocess
import sys

from conftest import REPO


def _readme_python_block():
    text = (REPO / "README.md").read_text()
    section = text.split("\n## Python\n", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    assert len(blocks) == 1, "the README's Python section shows one Python block"
    return blocks[0]


def test_the_readme_dagger_loop_runs_and_learns(tmp_path):
    code = _readme_python_block()
    assert len([l for l in code.splitlines() if l.strip()]) <= 16
    # One BLAS thread: the least-squares fit then sums in one order on every machine.
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    r = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, env=env
    )
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert [l.split(":")[0] for l in lines] == [f"iteration {i}" for i in range(1, 6)]
    # What the README says: cloned from one demonstration the policy fails early, and
    # aggregation gets it through the whole track.
    assert "finished" not in lines[0]
    assert lines[-1].endswith("finished"), r.stdout


def test_the_numpy_example_trains_and_drives(cli, track, tmp_path):
    data = tmp_path / "demo"
    cli("record", "--track", track("short_curves"), "--samples", "200", "--out", data)
    r = subprocess.run(
        [
            sys.executable,
            str(REPO / "crates" / "python" / "examples" / "train_numpy.py"),
            str(data),
            str(track("short_curves")),
            "--episodes",
            "2",
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("200 frames; train MSE ")
    assert "episode 0: " in r.stdout and "episode 1: " in r.stdout
