"""Speed of the depth-aware forward blur: 1280x720 RGB, 100 active poses.

Each variant runs in its own subprocess (so its peak memory, ru_maxrss, is
its own) and reports the median of ``--repeat`` timed calls after one warm-up
call:

* ``dualdeblur``        : LensBlur.forward with cached warp maps (the default);
* ``dualdeblur-nocache``: LensBlur.forward recomputing the maps on every call;
* ``plain-remap``       : the reference "plain loop" — cv2.remap of the
  3-channel image over precomputed float maps, accumulated with numpy;
* ``maps``              : computing the 100 warp maps once (operator set-up).

Also checks the fast forward against the exact warp sum (bilinear gather in
float64, :func:`dualdeblur.blur.bilinear_sample`) on the same data.

Usage::

    python benchmarks/bench_blur.py [--repeat 7] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time

import cv2
import numpy as np

from dualdeblur.blur import LensBlur, bilinear_sample
from dualdeblur.camera import Lens
from dualdeblur.data import load_scene
from dualdeblur.geometry import pixel_grid, unmap_pixels
from dualdeblur.poses import pose_grid
from dualdeblur.synth import DEFAULT_COR, make_rig
from dualdeblur.trajectory import mdf_from_trajectory, scale_to_blur, shake_trajectory

W, H, N_POSES, BLUR_PX = 1280, 720, 100, 30.0


def setup(cache=True):
    """The 1280x720 RGB image and the narrow lens's operator with the 100 heaviest poses."""
    scene = load_scene("motorcycle")
    img = cv2.resize(scene.image, (W, H), interpolation=cv2.INTER_CUBIC).clip(0, 1)
    depth = cv2.resize(scene.depth, (W, H), interpolation=cv2.INTER_NEAREST)
    rig = make_rig("narrow-wide", (W, H), cor=DEFAULT_COR)
    lens: Lens = rig.narrow
    traj = scale_to_blur(shake_trajectory(0.05, rng=3), lens.exposure, lens, BLUR_PX)
    grid = pose_grid(rig, BLUR_PX + 2)
    mdf = mdf_from_trajectory(traj, lens.exposure, grid)
    top = np.argsort(mdf)[::-1][:N_POSES]
    poses, w = grid.poses[top], mdf[top] / mdf[top].sum()
    assert np.all(w > 0) and len(w) == N_POSES
    op = LensBlur.from_rig(rig, "narrow", depth, poses, w, cache_maps=cache)
    return img.astype(np.float32), op


def run_variant(name: str, repeat: int) -> dict:
    """Time one variant ``repeat`` times in this process (see the module docstring)."""
    img, op = setup(cache=(name != "dualdeblur-nocache"))
    times = []
    if name == "maps":
        for _ in range(repeat):
            op2 = op.with_mdf(op.mdf)
            op2._cache.clear()
            op2._cache["inv_depth"] = (1.0 / op.depth).astype(np.float32)
            t = time.perf_counter()
            for i in range(len(op.mdf)):
                op2.sample_points(i)
            times.append(time.perf_counter() - t)
    elif name == "plain-remap":
        maps = [op.sample_points(i) for i in range(len(op.mdf))]
        for _ in range(repeat + 1):
            t = time.perf_counter()
            acc = np.zeros_like(img)
            for (mx, my), wi in zip(maps, op.mdf, strict=True):
                acc += np.float32(wi) * cv2.remap(
                    img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
                )
            times.append(time.perf_counter() - t)
        times = times[1:]
    else:
        for _ in range(repeat + 1):
            t = time.perf_counter()
            op.forward(img)
            times.append(time.perf_counter() - t)
        times = times[1:]
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return {
        "variant": name,
        "median_s": float(np.median(times)),
        "min_s": float(np.min(times)),
        "runs": len(times),
        "peak_rss_mb": peak_mb,
    }


def accuracy() -> dict:
    """Fast forward vs the exact float64 bilinear warp sum, on a 1280x720 crop."""
    img, op = setup()
    fast = op.forward(img)
    xy = pixel_grid(H, W)
    exact = np.zeros((H * W, 3))
    for i in range(len(op.mdf)):
        src = unmap_pixels(xy, op.depth.ravel(), op.poses[i : i + 1], op.lens.K, op.cor)[0]
        exact += op.mdf[i] * bilinear_sample(img.astype(np.float64), src)
    err = np.abs(fast.reshape(-1, 3) - exact)
    return {"max_abs_error": float(err.max()), "rms_error": float(np.sqrt((err**2).mean()))}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--variant", help=argparse.SUPPRESS)
    ap.add_argument("--json", help="also write the results to this JSON file")
    args = ap.parse_args()
    if args.variant:
        print(json.dumps(run_variant(args.variant, args.repeat)))
        return 0
    results = []
    for v in ("dualdeblur", "plain-remap", "dualdeblur-nocache", "maps"):
        out = subprocess.run(
            [sys.executable, __file__, "--variant", v, "--repeat", str(args.repeat)],
            capture_output=True,
            text=True,
            check=True,
        )
        results.append(json.loads(out.stdout.strip().splitlines()[-1]))
    acc = accuracy()
    base = next(r for r in results if r["variant"] == "plain-remap")["median_s"]
    print(f"forward blur, {W}x{H} RGB, {N_POSES} active poses, median of {args.repeat}")
    print(f"{'variant':22s} {'median s':>9s} {'min s':>7s} {'vs plain':>9s} {'peak MB':>8s}")
    for r in results:
        print(
            f"{r['variant']:22s} {r['median_s']:9.3f} {r['min_s']:7.3f} "
            f"{r['median_s'] / base:9.2f} {r['peak_rss_mb']:8.0f}"
        )
    print(
        f"fast vs exact float64 warp sum: max |err| {acc['max_abs_error']:.2e}, "
        f"rms {acc['rms_error']:.2e} (image in [0, 1])"
    )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"results": results, "accuracy": acc}, fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
