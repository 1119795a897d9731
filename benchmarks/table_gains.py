"""Mean PSNR gain over the blurred input, from one or more ``bench`` CSV files.

    python benchmarks/table_gains.py DIR_A/table_s1.csv [DIR_B/table_s1.csv ...]
        [--methods dl-bmd,dl-bmd-noprior] [--blocks narrow-narrow,narrow-wide,wide-wide]

Issue 3 asks for the mean PSNR gain of DL-BMD over 3 configurations x 3
scenes x 2 seeds (two ``table-s1`` runs, ``--seed 0`` and ``--seed 1``) and
for it to be higher with the DL prior than without. For every method this
prints, per block and over all the blocks asked for, the mean over captures
and both lenses of ``PSNR(method) - PSNR(blurred)``, plain and after
alignment (``psnr_aligned``: a translation; ``psnr_rotation_aligned``: a camera
rotation, :func:`dualdeblur.metrics.align_rotation`; ``psnr_pose_aligned``: a
camera pose about the true COR with the true depth,
:func:`dualdeblur.metrics.align_pose`; left out where a file lacks it), and the
number of (capture, lens) pairs. Rows
of the files are matched on (config, scene, seed, lens); a method missing on
a capture is left out of that capture.
"""

from __future__ import annotations

import argparse
import csv
from collections import defaultdict

import numpy as np

#: The image metrics whose gains are printed.
METRICS = ("psnr", "psnr_aligned", "psnr_rotation_aligned", "psnr_pose_aligned")


def load(paths):
    vals = {}
    for p in paths:
        with open(p, newline="") as fh:
            for r in csv.DictReader(fh):
                key = (r["method"], r["config"], r["scene"], r["seed"], r["lens"], r["metric"])
                vals[key] = float(r["value"])
    return vals


def gains(vals, methods, blocks):
    out = defaultdict(lambda: defaultdict(list))
    for (m, c, sc, seed, lens, metric), v in vals.items():
        if m not in methods or c not in blocks or metric not in METRICS:
            continue
        ref = vals.get(("blurred", c, sc, seed, lens, metric))
        if ref is None:
            continue
        out[(m, metric)][c].append(v - ref)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("csv", nargs="+")
    ap.add_argument("--methods", default=None, help="comma-separated (default: all but blurred)")
    ap.add_argument(
        "--blocks",
        default="narrow-narrow,narrow-wide,wide-wide",
        help="comma-separated configurations / blocks",
    )
    args = ap.parse_args(argv)
    vals = load(args.csv)
    all_methods = sorted({k[0] for k in vals} - {"blurred"})
    methods = args.methods.split(",") if args.methods else all_methods
    blocks = args.blocks.split(",")
    g = gains(vals, set(methods), set(blocks))
    print(
        f"{'method':18s} {'metric':21s} " + " ".join(f"{b:>14s}" for b in blocks) + "      all (n)"
    )
    for m in methods:
        for metric in METRICS:
            per = g.get((m, metric), {})
            cells = [f"{np.mean(per[b]):+14.2f}" if b in per else f"{'-':>14s}" for b in blocks]
            every = [x for b in blocks for x in per.get(b, [])]
            total = f"{np.mean(every):+8.2f} ({len(every)})" if every else "-"
            print(f"{m:18s} {metric:21s} " + " ".join(cells) + f" {total}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
