"""Accuracy and speed of the depth step (:func:`dualdeblur.solve.depth.estimate_depth`).

For each bundled scene, a capture is simulated with
``simulate(scene.image, scene.depth, config=..., rng=0, noise=0)`` and depth is
estimated from the sharp pair (``cap.truth.narrow`` / ``cap.truth.wide``) and
from the blurred pair (``cap.narrow`` / ``cap.wide``), for every flow method.
Errors are against ``cap.truth.depth_narrow`` over the pixels not flagged in
``cap.truth.masks["disoccluded_narrow"]``: RMSE (m), median absolute error (m)
and median relative error; time is the median of ``--repeat`` calls of the
whole step (flow, conversion, median filter, wide depth).

``--scale`` runs the same at a coarser image scale (the source resized before
simulating), where ``--min-size`` variants show the effect of
``DIS_MIN_SIZE_PX`` (DIS on upsampled images).

Usage::

    python benchmarks/bench_depth.py [--config narrow-wide] [--scale 1.0] [--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import time

import cv2
import numpy as np

from dualdeblur.data import SCENES, load_scene
from dualdeblur.solve.depth import estimate_depth, flow_dis
from dualdeblur.synth import simulate


def methods(with_min_size: bool):
    out = {
        "dis-ultrafast": "dis-ultrafast",
        "dis-fast": "dis-fast",
        "dis-medium": "dis-medium",
        "tvl1": "tvl1",
    }
    if with_min_size:
        out["dis-medium/no-upsample"] = lambda a, b: flow_dis(a, b, min_size_px=0)
        out["dis-fast/no-upsample"] = lambda a, b: flow_dis(a, b, preset="fast", min_size_px=0)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="narrow-wide")
    ap.add_argument("--scale", type=float, default=1.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--median-px", type=int, default=5)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    rows = []
    print(f"config={args.config} scale={args.scale} median_px={args.median_px}")
    print(
        f"{'scene':17s} {'pair':5s} {'flow':24s} {'RMSE m':>7s} {'MedAE m':>8s} "
        f"{'MedRel':>7s} {'ms':>7s}"
    )
    for name in SCENES:
        sc = load_scene(name)
        img, dep = sc.image, sc.depth
        if args.scale != 1.0:
            h, w = dep.shape
            size = (round(w * args.scale), round(h * args.scale))
            img = cv2.resize(img, size, interpolation=cv2.INTER_AREA)
            dep = cv2.resize(dep, size, interpolation=cv2.INTER_NEAREST)
        cap = simulate(img, dep, config=args.config, rng=0, noise=0)
        t = cap.truth
        ok = ~t.masks["disoccluded_narrow"]
        for pair, (n, w) in {"sharp": (t.narrow, t.wide), "blur": (cap.narrow, cap.wide)}.items():
            for label, flow in methods(args.scale < 1.0).items():
                times = []
                for _ in range(args.repeat):
                    t0 = time.perf_counter()
                    est = estimate_depth(n, w, cap.rig, flow=flow, median_px=args.median_px)
                    times.append(time.perf_counter() - t0)
                err = (est.narrow - t.depth_narrow)[ok]
                rel = np.abs(err) / t.depth_narrow[ok]
                row = dict(
                    scene=name,
                    pair=pair,
                    flow=label,
                    size=list(t.narrow.shape[:2]),
                    rmse_m=float(np.sqrt(np.mean(err**2))),
                    medae_m=float(np.median(np.abs(err))),
                    medrel=float(np.median(rel)),
                    ms=1e3 * float(np.median(times)),
                )
                rows.append(row)
                print(
                    f"{name:17s} {pair:5s} {label:24s} {row['rmse_m']:7.3f} "
                    f"{row['medae_m']:8.4f} {row['medrel']:7.3f} {row['ms']:7.1f}"
                )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
