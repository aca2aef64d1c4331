"""Datasets and experiment results from disk, checked by lanekeep's own readers."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from typing import Any, NamedTuple, Union

import numpy as np

from . import _lanekeep

PathLike = Union[str, "os.PathLike[str]"]

# numpy types of the provenance columns, in the order the dataset's labels file has them.
_COLUMNS = {
    "steering": np.float64,
    "iteration": np.uint32,
    "track": np.str_,
    "run": np.uint32,
    "decision": np.uint64,
    "s_m": np.float64,
    "lateral_m": np.float64,
    "heading_error_rad": np.float64,
    "driver": np.str_,
    "safe": np.bool_,
    "seed": np.uint64,
}


class Dataset(NamedTuple):
    """A dataset in memory."""

    #: (N, 66, 200, 3) uint8 frames, RGB rows, top row first: a read-only view of the
    #: bytes read (no second copy of a large dataset); ``frames.copy()`` to write.
    frames: np.ndarray
    #: (N,) float32 steering labels (the expert's command for each frame).
    labels: np.ndarray
    #: Provenance columns, each an (N,) array: ``steering`` (float64, the label at full
    #: precision), ``iteration``, ``track``, ``run``, ``decision``, ``s_m``,
    #: ``lateral_m``, ``heading_error_rad``, ``driver`` (``expert`` or ``policy``),
    #: ``safe`` and ``seed``.
    provenance: dict[str, np.ndarray]


def read_dataset(path: PathLike) -> Dataset:
    """Reads the dataset folder ``path`` (``lanekeep record --out``, or an experiment's
    ``datasets/...``), verifying every file's size and CRC-32 against the manifest.

    Raises ``FileNotFoundError`` for a missing folder and ``ValueError`` naming the file
    for a malformed, truncated or corrupt one."""
    raw, (h, w, c), columns = _lanekeep.read_dataset(os.fspath(path))
    n = len(columns["steering"])
    frames = np.frombuffer(raw, dtype=np.uint8).reshape(n, h, w, c)
    provenance = {k: np.asarray(columns[k], dtype=t) for k, t in _COLUMNS.items()}
    return Dataset(frames, provenance["steering"].astype(np.float32), provenance)


@dataclass
class Results:
    """An experiment's ``results.json``: ``runs`` (every evaluation run) and
    ``iterations`` (every algorithm's iterations) as lists of dicts, the rest as
    attributes."""

    name: str
    seed: int
    adapter: str
    algorithms: list[str]
    tracks: list[str]
    extra_tracks: list[str]
    base: Any
    runs: list[dict[str, Any]]
    iterations: list[dict[str, Any]]
    stopped: list[Any]
    raw: dict[str, Any] = field(repr=False)

    def runs_frame(self):
        """``runs`` as a pandas DataFrame (pandas must be installed)."""
        return _frame(self.runs)

    def iterations_frame(self):
        """``iterations`` as a pandas DataFrame, nested fields as ``timing.train_s``
        (pandas must be installed)."""
        return _frame(self.iterations)


def _frame(rows):
    try:
        import pandas as pd
    except ImportError as e:  # pandas is optional
        raise ImportError(
            "Results.runs_frame() and iterations_frame() need pandas "
            "(pip install pandas); the lists of dicts need nothing"
        ) from e
    return pd.json_normalize(rows)


def read_results(dir: PathLike) -> Results:
    """Reads ``dir/results.json`` of an experiment folder (``lanekeep experiment --out``),
    checking every field as ``lanekeep report`` does."""
    raw = json.loads(_lanekeep.read_results_json(os.fspath(dir)))
    return Results(
        name=raw["name"],
        seed=raw["seed"],
        adapter=raw["adapter"],
        algorithms=raw["algorithms"],
        tracks=raw["tracks"],
        extra_tracks=raw.get("extra_tracks", []),
        base=raw.get("base"),
        runs=raw["runs"],
        iterations=raw["iterations"],
        stopped=raw["stopped"],
        raw=raw,
    )
