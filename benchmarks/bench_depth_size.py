"""The depth step on a large pair, matched at full size or reduced (``max_side_px``).

Simulates the speed benchmark's capture (motorcycle, narrow-wide, seed 0,
enlarged) at ``--size`` with ``--blur-px``, runs
:func:`dualdeblur.solve.depth.estimate_depth` on the blurred pair for each
``--max-side`` value (``none`` = full size) in that order, and prints the
time, the median relative error of the narrow depth against the truth and the
process's peak memory so far (the peak only grows: put the cheaper runs
first).

Usage::

    python benchmarks/bench_depth_size.py --size 2304x1728 --blur-px 45 --max-side 2048 none 2048
"""

from __future__ import annotations

import argparse
import resource
import time

import numpy as np

from dualdeblur.bench.spec import make_capture
from dualdeblur.colour import grey
from dualdeblur.data import load_scene
from dualdeblur.solve.depth import estimate_depth


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="2304x1728", help="WxH of both views")
    ap.add_argument("--blur-px", type=float, default=45.0)
    ap.add_argument("--max-side", nargs="+", default=["2048", "none"])
    args = ap.parse_args(argv)
    w, h = (int(v) for v in args.size.split("x"))
    cap = make_capture(
        load_scene("motorcycle"),
        config="narrow-wide",
        seed=0,
        size=(w, h),
        blur_px=args.blur_px,
        enlarge=True,
    )
    n, wd, t = grey(cap.narrow), grey(cap.wide), cap.truth
    for side in args.max_side:
        ms = None if side == "none" else int(side)
        t0 = time.perf_counter()
        est = estimate_depth(n, wd, cap.rig, max_side_px=ms)
        dt = time.perf_counter() - t0
        err = float(np.median(np.abs(est.narrow - t.depth_narrow) / t.depth_narrow))
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6
        print(
            f"{w}x{h} max_side {side}: {dt:.1f} s, median relative depth error {err:.3f}, "
            f"peak so far {peak:.2f} GB",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
