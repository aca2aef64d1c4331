#!/usr/bin/env python3
"""Steps per second of the Python environments: `lanekeep.LaneKeepEnv` stepped one at a
time against `lanekeep.VectorLaneKeepEnv` (Rust threads, GIL released) and gymnasium's
`SyncVectorEnv` over single envs, every env steering with the expert from `info`.
Medians over repeats, in one process, so the ratios compare like with like:

    crates/python/test.sh                      # or: maturin develop --release (faster)
    target/python-venv/bin/python benches/python_env.py --json

Rendering the 66x200 camera input is most of a step (Mesa's software rasterizer when
there is no GPU); the simulator's physics is the rest.
"""
import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np
from gymnasium.vector import SyncVectorEnv

import lanekeep

TRACK = Path(__file__).resolve().parents[1] / "tracks" / "train1.toml"


def timed(step, reset, steps):
    reset()
    t = time.perf_counter()
    for _ in range(steps):
        step()
    return time.perf_counter() - t


def single(steps):
    env = lanekeep.LaneKeepEnv(TRACK)
    state = {}

    def reset():
        state["info"] = env.reset(seed=1)[1]

    def step():
        _, _, te, tr, state["info"] = env.step(state["info"]["expert_action"])
        if te or tr:
            reset()

    return reset, step, 1


def vector(n, threads=0, sync=False):
    if sync:
        env = SyncVectorEnv([lambda: lanekeep.LaneKeepEnv(TRACK) for _ in range(n)])
    else:
        env = lanekeep.VectorLaneKeepEnv(TRACK, n, threads=threads)
    state = {}

    def reset():
        state["info"] = env.reset(seed=1)[1]

    def step():
        a = np.asarray(state["info"]["expert_action"], dtype=np.float64).reshape(n, 1)
        state["info"] = env.step(a)[4]

    return reset, step, n


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=200, help="vector steps per repeat")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--envs", type=int, nargs="+", default=[2, 4, 8])
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    cases = {"single": single(args.steps)}
    for n in args.envs:
        cases[f"vector_{n}"] = vector(n)
        cases[f"vector_{n}_one_thread"] = vector(n, threads=1)
        cases[f"sync_vector_{n}"] = vector(n, sync=True)
    times = {k: [] for k in cases}
    for _ in range(args.repeats):  # interleaved, so drift hits every case alike
        for k, (reset, step, n) in cases.items():
            times[k].append(timed(step, reset, args.steps) / (args.steps * n))
    out = {f"{k}_env_steps_per_s": round(1.0 / statistics.median(v), 1) for k, v in times.items()}
    base = out["single_env_steps_per_s"]
    out.update(
        {k.replace("_env_steps_per_s", "_vs_single"): round(v / base, 2)
         for k, v in out.items() if k != "single_env_steps_per_s"}
    )
    print(json.dumps(out, indent=None if args.json else 2))


if __name__ == "__main__":
    main()
