"""CSV, JSON and markdown text of the benchmarks.

The experiments write into :func:`dualdeblur.io.output_folder` (whole or not at all) and
draw and save figures with :func:`dualdeblur.report.pyplot` and
:func:`dualdeblur.report.finish_figure`.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np


def fmt_value(v) -> str:
    """A number as CSV text: full precision (``repr``), ``inf``/``nan`` spelled so."""
    if isinstance(v, str):
        return v
    if isinstance(v, (bool, np.bool_)):
        return str(bool(v))
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    f = float(v)
    if math.isnan(f):
        return "nan"
    if math.isinf(f):
        return "inf" if f > 0 else "-inf"
    return repr(f)


def write_csv(path, columns: Sequence[str], rows: Iterable[Sequence]) -> Path:
    """Write rows (sequences in ``columns`` order) as a CSV file with a header."""
    path = Path(path)
    with path.open("w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(columns)
        for r in rows:
            if len(r) != len(columns):
                raise ValueError(f"CSV row {r!r} does not match columns {list(columns)}")
            w.writerow([fmt_value(v) for v in r])
    return path


def write_json(path, data) -> Path:
    """Write ``data`` as indented JSON (arrays, numpy scalars, paths and tuples as JSON)."""
    path = Path(path)
    path.write_text(json.dumps(data, indent=2, default=_json_default) + "\n")
    return path


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    if isinstance(o, tuple):
        return list(o)
    return str(o)


def nanmean(values) -> float:
    """Mean of finite-or-inf values, NaN for none (no warning)."""
    a = np.asarray(list(values), np.float64)
    a = a[~np.isnan(a)]
    return float(a.mean()) if a.size else float("nan")


def fmt_cell(v, digits: int = 2) -> str:
    """A table cell: fixed decimals, ``-`` for NaN."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if math.isinf(v):
        return "inf"
    return f"{v:.{digits}f}"


def markdown_table(header: Sequence[str], rows: Iterable[Sequence[str]]) -> str:
    """A markdown table of text cells, ending with a newline."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"
