#!/usr/bin/env python3
"""Two lanekeep binaries on one experiment preset, alternating, side by side.

For each round and binary: the wall time, each stage's sum over the iterations
(collect, train, Fisher, evaluate, as results.json records them; iteration 1's shared
collection, quoted by every algorithm that shares it, counted once) and every later
iteration's collection (where one algorithm may run alone); then whether the two
binaries' results.json are equal once the wall-clock fields are removed. Only the
standard library; only ratios from one window mean anything on a shared machine.

    python3 benches/experiment_stages.py OLD_BINARY NEW_BINARY [--preset quick] [--rounds 2]
"""

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def without_timing(results):
    for it in results["iterations"]:
        it.pop("timing", None)
    for k in ("train_s", "record_s", "fisher_s", "eval_s"):
        results["base"].pop(k, None)
    return results


def run(binary, preset, out):
    t0 = time.monotonic()
    subprocess.run(
        [binary, "experiment", "--preset", preset, "--out", str(out)],
        check=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    wall = time.monotonic() - t0
    results = json.loads((out / "results.json").read_text())
    its = results["iterations"]
    sums = {k: sum(i["timing"][k] for i in its) for k in ("collect_s", "train_s", "fisher_s", "eval_s")}
    # Iteration 1's shared collection is quoted by every algorithm that shares it, and ran
    # once: count it once.
    shared = [i["timing"]["collect_s"] for i in its if i["timing"].get("collect_shared")]
    sums["collect_s"] -= sum(shared[1:])
    later = [(i["algorithm"], i["iteration"], i["timing"]["collect_s"]) for i in its if i["iteration"] > 1]
    return wall, sums, later, without_timing(results)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("old")
    ap.add_argument("new")
    ap.add_argument("--preset", default="quick")
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="lanekeep-stages-"))
    kept = {}
    try:
        for r in range(1, args.rounds + 1):
            for name, binary in (("old", args.old), ("new", args.new)):
                out = work / f"{name}-{r}"
                wall, sums, later, results = run(binary, args.preset, out)
                kept.setdefault(name, results)
                stages = ", ".join(f"{k[:-2]} {v:.1f} s" for k, v in sums.items())
                print(f"round {r} {name}: wall {wall:.1f} s; stage sums: {stages}")
                for a, i, c in later:
                    print(f"    {a} iteration {i}: collect {c:.1f} s")
                shutil.rmtree(out)
        same = kept["old"] == kept["new"]
        print("results.json without wall-clock fields:", "equal" if same else "DIFFERENT")
        return 0 if same else 1
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
