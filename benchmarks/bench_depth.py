"""Accuracy and speed of the depth step (:func:`dualdeblur.solve.depth.estimate_depth`).

For each bundled scene, config and seed, a capture is simulated with
``simulate(scene.image, scene.depth, config=..., rng=seed, noise=0)`` and depth
is estimated from the sharp pair (``cap.truth.narrow`` / ``cap.truth.wide``)
and from the blurred pair (``cap.narrow`` / ``cap.wide``) with every matcher.
Errors of the narrow depth against ``cap.truth.depth_narrow`` over the pixels
not in ``cap.truth.masks["disoccluded_narrow"]``: depth PSNR (dB, peak = the
truth's range, :func:`dualdeblur.metrics.depth.depth_psnr`), RMSE (m), the
bad-pixel ratio (relative error > 5 %) and the median absolute error (m); time
is the median of ``--repeat`` calls of the whole step (flow, matching,
conversion, median filter, wide depth).

``--scale`` runs the same at a coarser image scale (the source resized before
simulating), as the pipeline's coarse levels see it.

The matcher ``opencv-sgbm`` is the baseline: OpenCV's semi-global matcher
alone on the narrow image and the wide image mapped into its geometry
(``warp_wide_to_narrow``), with the parameters of OpenCV's stereo sample
(``P1 = 8 b^2``, ``P2 = 32 b^2``, uniqueness 10, speckle window 100 / range 2,
``disp12MaxDiff`` 1, 3-way mode), the block side ``--baseline-block`` (best of
3, 5, 7, 9 on the sharp pairs: 5), invalid pixels filled with the farther
nearest valid value on their row; no left-right check of ours, no sub-pixel
step, no weighted median. It needs a baseline along +x (the bundled rigs').

Usage::

    python benchmarks/bench_depth.py [--config narrow-wide narrow-narrow wide-wide]
        [--seed 0 1] [--matcher sgbm flow] [--flow dis] [--dis-min-size 256]
        [--scale 1.0] [--repeat 1] [--median-px 5] [--json rows.json]
        [--matcher opencv-sgbm --baseline-block 5]
    python benchmarks/bench_depth.py --boundary-ceiling [--scale 2]
"""

from __future__ import annotations

import argparse
import json
import time

import cv2
import numpy as np

from dualdeblur.colour import grey
from dualdeblur.data import SCENES, load_scene
from dualdeblur.metrics.depth import bad_pixel_ratio, depth_psnr, depth_rmse
from dualdeblur.solve.depth import (
    DIS_MIN_SIZE_PX,
    FLOW_METHODS,
    MATCHERS,
    DepthEstimate,
    estimate_depth,
    flow_dis,
    warp_wide_to_narrow,
)
from dualdeblur.solve.stereo import fill_farther_along_rows
from dualdeblur.synth import simulate

CONFIGS = ("narrow-wide", "narrow-narrow", "wide-wide")
#: The baseline matcher of this script (not a matcher of the depth step).
BASELINE = "opencv-sgbm"


def boundary_ceiling(config: str = "narrow-narrow", scale: float = 1.0) -> None:
    """Print what one-pixel boundary errors cost in depth PSNR, from the truth alone.

    Per scene (370x250 times ``scale``, seed 0): every depth boundary moved one
    pixel towards the background (a 3x3 erosion of the true depth), all else
    exact; and on the boundary pixels (3x3 depth range over 5 %) a random side
    each.
    """
    rng = np.random.default_rng(0)
    kernel = np.ones((3, 3), np.uint8)
    for name in SCENES:
        sc = load_scene(name)
        img, dep = sc.image, sc.depth
        if scale != 1.0:
            h, w = dep.shape
            size = (round(w * scale), round(h * scale))
            img = cv2.resize(img, size, interpolation=cv2.INTER_AREA)
            dep = cv2.resize(dep, size, interpolation=cv2.INTER_NEAREST)
        cap = simulate(img, dep, config=config, rng=0, noise=0)
        z = cap.truth.depth_narrow.astype(np.float32)
        ok = ~cap.truth.masks["disoccluded_narrow"]
        lo, hi = cv2.erode(z, kernel), cv2.dilate(z, kernel)
        edge = (hi - lo) > 0.05 * z
        mixed = np.where(edge, np.where(rng.random(z.shape) < 0.5, lo, hi), z)
        print(
            f"{name:17s} boundary pixels {100 * edge[ok].mean():.1f} %; every boundary 1 px "
            f"off: {depth_psnr(lo, z, mask=ok):.1f} dB; a random side on each boundary "
            f"pixel: {depth_psnr(mixed, z, mask=ok):.1f} dB, "
            f"{100 * bad_pixel_ratio(mixed, z, mask=ok):.1f} % bad"
        )


def opencv_sgbm_depth(narrow, wide, rig, *, block=5, depth_bounds=(0.1, 100.0)):
    """OpenCV's SGBM alone (module docstring): the narrow depth, metres."""
    b = np.asarray(rig.baseline, np.float64)
    if not (b[0] > 0 and abs(b[1]) < 1e-12):
        raise ValueError(f"the opencv-sgbm baseline needs a baseline along +x, got {b.tolist()}")
    fb = rig.narrow.focal_px * b[0]
    n_disp = 16 * int(np.ceil((fb / depth_bounds[0] + 1) / 16))
    to_u8 = lambda a: np.round(np.clip(a, 0, 1) * 255).astype(np.uint8)  # noqa: E731
    left = to_u8(grey(np.asarray(narrow, np.float32)))
    right = to_u8(grey(warp_wide_to_narrow(np.asarray(wide, np.float32), rig)))
    pad = n_disp
    lp = cv2.copyMakeBorder(left, 0, 0, pad, 0, cv2.BORDER_REPLICATE)
    rp = cv2.copyMakeBorder(right, 0, 0, pad, 0, cv2.BORDER_REPLICATE)
    sgbm = cv2.StereoSGBM_create(
        minDisparity=0,
        numDisparities=n_disp,
        blockSize=block,
        P1=8 * block * block,
        P2=32 * block * block,
        disp12MaxDiff=1,
        uniquenessRatio=10,
        speckleWindowSize=100,
        speckleRange=2,
        mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    )
    d = sgbm.compute(lp, rp)[:, pad:].astype(np.float32) / 16.0
    good = d > 0
    d = fill_farther_along_rows(d, good)
    z = np.clip(fb / np.maximum(d, fb / depth_bounds[1]), *depth_bounds).astype(np.float32)
    return DepthEstimate(narrow=z, wide=z, wide_measured=good, disparity=d)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", nargs="+", default=list(CONFIGS), choices=CONFIGS)
    ap.add_argument("--seed", nargs="+", type=int, default=[0, 1])
    ap.add_argument(
        "--matcher", nargs="+", default=["sgbm", "flow"], choices=[*MATCHERS, BASELINE]
    )
    ap.add_argument("--baseline-block", type=int, default=5, help="opencv-sgbm's block side")
    ap.add_argument("--flow", default="dis", choices=FLOW_METHODS)
    ap.add_argument(
        "--dis-min-size",
        type=int,
        default=DIS_MIN_SIZE_PX,
        help="DIS upsamples smaller images to this size (0: never; docs/depth.md)",
    )
    ap.add_argument("--scale", type=float, default=1.0)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--median-px", type=int, default=5)
    ap.add_argument("--json", default=None, help="write every row to this file")
    ap.add_argument(
        "--boundary-ceiling",
        action="store_true",
        help="only print the depth PSNR of one-pixel boundary errors of the truth",
    )
    args = ap.parse_args(argv)
    if args.boundary_ceiling:
        boundary_ceiling(scale=args.scale)
        return
    flow = args.flow
    if args.dis_min_size != DIS_MIN_SIZE_PX:
        if not flow.startswith("dis"):
            ap.error(f"--dis-min-size needs a DIS flow, got --flow {flow}")
        preset = "medium" if flow == "dis" else flow[4:]

        def flow(a, b, preset=preset):
            return flow_dis(a, b, preset=preset, min_size_px=args.dis_min_size)

    rows = []
    print(
        f"seeds={args.seed} scale={args.scale} flow={args.flow} "
        f"dis_min_size={args.dis_min_size} median_px={args.median_px} "
        f"repeat={args.repeat}"
    )
    head = (
        f"{'config':13s} {'scene':16s} {'seed':>4s} {'pair':5s} {'matcher':11s} "
        f"{'PSNR dB':>7s} {'RMSE m':>7s} {'bad %':>6s} {'MedAE m':>8s} {'ms':>6s}"
    )
    print(head)
    for config in args.config:
        for name in SCENES:
            sc = load_scene(name)
            img, dep = sc.image, sc.depth
            if args.scale != 1.0:
                h, w = dep.shape
                size = (round(w * args.scale), round(h * args.scale))
                img = cv2.resize(img, size, interpolation=cv2.INTER_AREA)
                dep = cv2.resize(dep, size, interpolation=cv2.INTER_NEAREST)
            for seed in args.seed:
                cap = simulate(img, dep, config=config, rng=seed, noise=0)
                t = cap.truth
                ok = ~t.masks["disoccluded_narrow"]
                pairs = {"sharp": (t.narrow, t.wide), "blur": (cap.narrow, cap.wide)}
                for pair, (n, w) in pairs.items():
                    for matcher in args.matcher:
                        times = []
                        for _ in range(max(1, args.repeat)):
                            t0 = time.perf_counter()
                            if matcher == BASELINE:
                                est = opencv_sgbm_depth(n, w, cap.rig, block=args.baseline_block)
                            else:
                                est = estimate_depth(
                                    n,
                                    w,
                                    cap.rig,
                                    flow=flow,
                                    matcher=matcher,
                                    median_px=args.median_px,
                                )
                            times.append(time.perf_counter() - t0)
                        z, zt = est.narrow, t.depth_narrow
                        row = dict(
                            config=config,
                            scene=name,
                            seed=seed,
                            pair=pair,
                            matcher=matcher,
                            size=list(zt.shape),
                            psnr_db=depth_psnr(z, zt, mask=ok),
                            rmse_m=depth_rmse(z, zt, mask=ok),
                            bad=bad_pixel_ratio(z, zt, mask=ok),
                            medae_m=float(np.median(np.abs(z - zt)[ok])),
                            ms=1e3 * float(np.median(times)),
                        )
                        rows.append(row)
                        print(
                            f"{config:13s} {name:16s} {seed:4d} {pair:5s} {matcher:11s} "
                            f"{row['psnr_db']:7.2f} {row['rmse_m']:7.3f} {100 * row['bad']:6.2f} "
                            f"{row['medae_m']:8.4f} {row['ms']:6.1f}",
                            flush=True,
                        )
    print("\nmean over seeds " + " ".join(map(str, args.seed)))
    print(head.replace(" seed", "     "))
    keys = sorted(
        {(r["config"], r["scene"], r["pair"], r["matcher"]) for r in rows},
        key=lambda k: (
            CONFIGS.index(k[0]),
            SCENES.index(k[1]),
            k[2] != "sharp",
            [*MATCHERS, BASELINE].index(k[3]),
        ),
    )
    for key in keys:
        sel = [r for r in rows if (r["config"], r["scene"], r["pair"], r["matcher"]) == key]
        m = {
            f: float(np.mean([r[f] for r in sel]))
            for f in ("psnr_db", "rmse_m", "bad", "medae_m", "ms")
        }
        print(
            f"{key[0]:13s} {key[1]:16s} {'':4s} {key[2]:5s} {key[3]:11s} {m['psnr_db']:7.2f} "
            f"{m['rmse_m']:7.3f} {100 * m['bad']:6.2f} {m['medae_m']:8.4f} {m['ms']:6.1f}"
        )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
