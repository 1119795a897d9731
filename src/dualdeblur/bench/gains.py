"""Mean PSNR gain of methods over the blurred input, from one or more Table S1 CSV files.

For every method and image metric of :data:`GAIN_METRICS` (the PSNR plain and
after alignment: a translation, a camera rotation, a camera pose about the
true COR with the true depth; docs/metrics.md), the gain of one (capture,
lens) pair is ``metric(method) - metric(blurred)`` on the same capture and
lens; :func:`mean_gains` averages it per block (configuration, or the
unconstrained protocol) and over all the blocks asked for. Rows of several
files (e.g. two ``table-s1`` runs with other seeds) are matched on
``(config, scene, seed, lens)``; a method missing on a capture, or a metric
missing in a file, is left out there.
"""

from __future__ import annotations

import csv
import math
from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = [
    "DEFAULT_BLOCKS",
    "GAIN_METRICS",
    "Gain",
    "format_gains",
    "mean_gains",
    "read_scores",
]

#: The image metrics whose gains are reported.
GAIN_METRICS = ("psnr", "psnr_aligned", "psnr_rotation_aligned", "psnr_pose_aligned")
#: The blocks reported by default: the three configurations with equal windows.
DEFAULT_BLOCKS = ("narrow-narrow", "narrow-wide", "wide-wide")
#: The method every gain is measured against.
REFERENCE = "blurred"
#: The columns a scores CSV must have (those of ``table_s1.csv``).
_COLUMNS = ("method", "config", "scene", "seed", "lens", "metric", "value")

Key = tuple[str, str, str, str, str, str]


@dataclass(frozen=True)
class Gain:
    """The mean gain of one method in one metric.

    Attributes
    ----------
    method, metric : str
    per_block : dict block -> float, dB
        Mean gain over the (capture, lens) pairs of each block that has any.
    counts : dict block -> int
        Number of (capture, lens) pairs behind each mean.
    mean : float, dB
        Mean over the pairs of all the blocks asked for (NaN if none).
    n : int
        Number of those pairs.
    """

    method: str
    metric: str
    per_block: dict
    counts: dict
    mean: float
    n: int


def read_scores(paths: Iterable) -> dict[Key, float]:
    """Read long-format scores CSV files (``table_s1.csv`` of ``dualdeblur bench table-s1``).

    Parameters
    ----------
    paths : iterable of str or Path
        Read in order; a row of a later file replaces an equal key of an earlier one.

    Returns
    -------
    dict (method, config, scene, seed, lens, metric) -> float

    Raises
    ------
    FileNotFoundError
        A file does not exist.
    ValueError
        No file given, a file lacks a column of ``table_s1.csv``, or a value is
        not a number.
    """
    paths = [Path(p) for p in paths]
    if not paths:
        raise ValueError("no CSV file given; give one or more table_s1.csv files")
    out = {}
    for p in paths:
        if not p.is_file():
            raise FileNotFoundError(f"{p}: no such CSV file")
        with p.open(newline="") as fh:
            reader = csv.DictReader(fh)
            missing = [c for c in _COLUMNS if c not in (reader.fieldnames or ())]
            if missing:
                raise ValueError(
                    f"{p}: not a table_s1.csv file, it lacks the column(s) {', '.join(missing)}"
                )
            for line, r in enumerate(reader, start=2):
                key = tuple(r[c] for c in _COLUMNS[:-1])
                try:
                    out[key] = float(r["value"])
                except ValueError:
                    raise ValueError(
                        f"{p}, line {line}: value {r['value']!r} is not a number"
                    ) from None
    return out


def _check_names(asked, present, what: str) -> tuple[str, ...]:
    if isinstance(asked, str):
        asked = [asked]
    asked = tuple(asked)
    if not asked:
        raise ValueError(f"no {what} given; the files hold {', '.join(sorted(present))}")
    bad = [a for a in asked if a not in present]
    if bad:
        raise ValueError(
            f"{what} {bad[0]!r} is not in the CSV files; they hold {', '.join(sorted(present))}"
        )
    return asked


def mean_gains(
    scores: dict[Key, float],
    *,
    methods: Sequence[str] | None = None,
    blocks: Sequence[str] | None = None,
    metrics: Sequence[str] = GAIN_METRICS,
) -> list[Gain]:
    """The mean gain over the blurred input of each method, per block and metric.

    Parameters
    ----------
    scores : dict
        What :func:`read_scores` returns.
    methods : sequence of str, optional
        Methods present in ``scores``; default all but ``"blurred"``, sorted.
    blocks : sequence of str, optional
        Blocks (configurations, ``"unconstrained"``) present in ``scores``;
        default :data:`DEFAULT_BLOCKS` (those missing get no mean).
    metrics : sequence of str
        Metrics to report (default :data:`GAIN_METRICS`).

    Returns
    -------
    list of Gain
        One per method and metric, in the order of ``methods`` then ``metrics``.

    Raises
    ------
    ValueError
        No blurred rows, or a method or block asked for is not in ``scores``.
    """
    present_methods = {k[0] for k in scores}
    if REFERENCE not in present_methods:
        raise ValueError(
            "the CSV files have no 'blurred' rows: the gains are over the blurred input "
            "(run table-s1 with the method 'blurred')"
        )
    if methods is None:
        methods = tuple(sorted(present_methods - {REFERENCE}))
    else:
        methods = _check_names(methods, present_methods, "method")
    if blocks is None:
        blocks = DEFAULT_BLOCKS
    else:
        blocks = _check_names(blocks, {k[1] for k in scores}, "block")
    acc = defaultdict(lambda: defaultdict(list))
    wanted_m, wanted_b, wanted_x = set(methods), set(blocks), set(metrics)
    for (m, c, sc, seed, lens, metric), v in scores.items():
        if m not in wanted_m or c not in wanted_b or metric not in wanted_x:
            continue
        ref = scores.get((REFERENCE, c, sc, seed, lens, metric))
        if ref is None:
            continue
        acc[(m, metric)][c].append(v - ref)
    out = []
    for m in methods:
        for metric in metrics:
            per = acc.get((m, metric), {})
            every = [x for b in blocks for x in per.get(b, [])]
            out.append(
                Gain(
                    method=m,
                    metric=metric,
                    per_block={b: float(np.mean(per[b])) for b in blocks if b in per},
                    counts={b: len(per[b]) for b in blocks if b in per},
                    mean=float(np.mean(every)) if every else math.nan,
                    n=len(every),
                )
            )
    return out


def format_gains(gains: Sequence[Gain], blocks: Sequence[str] = DEFAULT_BLOCKS) -> str:
    """A fixed-width text table of :func:`mean_gains`' result, one line per method and metric.

    Columns: method, metric, the mean gain (dB, signed) of each block (``-``
    where none) and over all blocks with the number of (capture, lens) pairs.
    """
    lines = [
        f"{'method':18s} {'metric':21s} " + " ".join(f"{b:>14s}" for b in blocks) + "      all (n)"
    ]
    for g in gains:
        cells = [f"{g.per_block[b]:+14.2f}" if b in g.per_block else f"{'-':>14s}" for b in blocks]
        total = f"{g.mean:+8.2f} ({g.n})" if g.n else "-"
        lines.append(f"{g.method:18s} {g.metric:21s} " + " ".join(cells) + f" {total}")
    return "\n".join(lines) + "\n"
