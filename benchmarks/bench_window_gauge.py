"""Unequal windows: where each lens's blind result sits, and the shared-mass cue.

On the unconstrained protocol (narrow-wide, unequal exposure windows) every
capture (``--scenes`` x ``--seeds``, 370x250) is deblurred blind with the
default settings. Per capture it prints

- the windows' overlap (ms);
- the best translation of each written view onto the truth (row, col px;
  :func:`dualdeblur.metrics.registration.align_translation`): how far each
  result sits from the output pose, the narrow lens's mean pose;
- the shared-mass cue of docs/experiments/windows.md on the blind MDFs: the
  MDFs scaled to time density (``w_k T_k``) share the trajectory of the
  windows' overlap, so ``sum min(T_n w_n, T_w w_w(. - d))`` should peak at
  the lattice shift ``d`` that puts the wide MDF in the narrow's frame, and
  reach the overlap's length there. Printed: its value at ``d = 0`` and its
  peak, with the peak's shift in wide-view pixels (rotation about x, about
  y: a vertical and a horizontal shift).

Usage::

    python benchmarks/bench_window_gauge.py [--scenes S,S] [--seeds 0,1,2,3] [--search 12]
"""

from __future__ import annotations

import argparse

import numpy as np

from dualdeblur.bench import make_capture
from dualdeblur.bench.harness import pipeline_method
from dualdeblur.data import load_scene
from dualdeblur.metrics.registration import align_translation
from dualdeblur.pipeline import Settings


def shared_mass(a: dict, b: dict, d: tuple[int, int]) -> float:
    """``sum min(a, b shifted by d)`` over lattice points (dicts index -> mass)."""
    return sum(min(v, b.get((k[0] - d[0], k[1] - d[1], k[2]), 0.0)) for k, v in a.items())


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--scenes", default="motorcycle,layers-coffee,layers-astronaut")
    p.add_argument("--seeds", default="0,1,2,3")
    p.add_argument("--search", type=int, default=12, help="largest lattice shift tried per axis")
    args = p.parse_args(argv)
    for scene in args.scenes.split(","):
        for seed in (int(s) for s in args.seeds.split(",")):
            cap = make_capture(
                load_scene(scene),
                config="narrow-wide",
                seed=seed,
                size=(370, 250),
                protocol="unconstrained",
            )
            est = pipeline_method()(cap, Settings(seed=seed))
            poses = est.extra["poses"]
            steps = [np.min(np.diff(np.unique(poses[:, i]))) for i in range(2)]
            step = float(min(steps))
            idx = np.rint(poses / step).astype(int)
            (n0, n1), (w0, w1) = cap.rig.narrow.exposure, cap.rig.wide.exposure
            wn, ww = est.extra["mdf_narrow"], est.extra["mdf_wide"]
            a = {tuple(i): v * (n1 - n0) for i, v in zip(idx, wn, strict=True) if v > 0}
            b = {tuple(i): v * (w1 - w0) for i, v in zip(idx, ww, strict=True) if v > 0}
            r = range(-args.search, args.search + 1)
            best = max((shared_mass(a, b, (i, j)), (i, j)) for i in r for j in r)
            px = np.array(best[1]) * step * cap.rig.wide.focal_px
            _, sn = align_translation(est.narrow, cap.truth.narrow)
            _, sw = align_translation(est.wide, cap.truth.wide)
            overlap = max(0.0, min(n1, w1) - max(n0, w0))
            print(
                f"{scene} seed {seed}: overlap {overlap * 1e3:.0f} ms; result off by "
                f"narrow {np.round(sn, 1)}, wide {np.round(sw, 1)} px (row, col); shared mass "
                f"at 0 {shared_mass(a, b, (0, 0)) * 1e3:.1f} ms, peak {best[0] * 1e3:.1f} ms "
                f"at {np.round(px, 1)} px (about x, about y; wide view)",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
