"""Does the flow across the baseline tell the pan between two views at different poses?

With unequal exposure windows the two views sit at different mean poses.
The part of that rotation that moves the wide view *along* the baseline
(the pan, for the default ``+x`` baseline) cannot be told from a constant
offset of inverse depth by the flow along the baseline. A rotation is not a
translation, though: the flow *across* the baseline of a rotation ``w``
(small angles, narrow-view pixels ``(x, y)`` from the principal point,
focal ``f``) is

    v = w_x f (1 + y^2 / f^2) + w_y x y / f + w_z x     (signs as fitted)

and a stereo pair has ``v = 0``, so the saddle term ``x y / f`` carries the
pan. This script fits ``(w_x, w_y, w_z)`` to the flow across the baseline
(``flow_dis`` or ``flow_tvl1`` between the narrow view and the wide view
warped to it, 12 px border, Huber-weighted least squares) on the blurred
pair and on the sharp truth pair of each unconstrained capture, and prints
them next to the true relative mean pose of the two windows (milliradians;
the "pan as px" is ``w_y f``, the shift along the baseline it causes at
the image centre).

``--results`` also deblurs each capture (the pipeline's defaults, COR
starting at the optical centre) and fits the written pair: its views are
sharp, so the fit is not biased by the blur, and the pan it finds is to be
compared with where the results sit: the translation (row, column) that
best registers each written view onto its sharp truth (phase correlation)
and the difference of the two in narrow pixels (wide minus narrow, the
wide one scaled by the focal ratio). It also rolls the written wide view by
the fitted ``w_z`` about its optical axis (:func:`unroll`) and prints
its plain PSNR gain over the blurred wide view before and after.

Usage::

    python benchmarks/bench_pan_saddle.py [--seeds 0,1,2,3] [--size 370x250]
        [--flow dis|tvl1] [--results]
"""

from __future__ import annotations

import argparse

import cv2
import numpy as np

from dualdeblur.bench import make_capture
from dualdeblur.bench.harness import BORDER as SCORE_BORDER
from dualdeblur.blur import LensBlur
from dualdeblur.colour import grey
from dualdeblur.data import load_scene
from dualdeblur.metrics import psnr
from dualdeblur.pipeline import Settings, deblur
from dualdeblur.solve.depth import flow_dis, flow_tvl1, warp_wide_to_narrow
from dualdeblur.solve.register import translation_shift

SCENES = ("motorcycle", "layers-coffee", "layers-astronaut")
BORDER = 12


def fit_rotation(narrow, wide, rig, flow) -> np.ndarray:
    """``(w_x, w_y, w_z)`` (radians) fitted to the flow across a ``+x`` baseline."""
    i0 = grey(narrow)
    i1 = grey(warp_wide_to_narrow(wide, rig))
    v = np.asarray(flow(i0, i1), np.float64)[..., 1]
    h, w = i0.shape
    cx, cy = rig.narrow.principal_point
    f = rig.narrow.focal_px
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    x, y = x - cx, y - cy
    inner = (slice(BORDER, h - BORDER), slice(BORDER, w - BORDER))
    basis = [f * (1 + (y / f) ** 2), x * y / f, x]
    X = np.stack([b[inner].ravel() for b in basis], axis=-1)
    r = v[inner].ravel()
    weight = np.ones_like(r)
    for _ in range(5):  # Huber weights, 1.5 robust sigmas
        c = np.linalg.lstsq(X * weight[:, None], r * weight, rcond=None)[0]
        res = r - X @ c
        s = 1.4826 * np.median(np.abs(res)) + 1e-9
        weight = 1.0 / np.maximum(1.0, np.abs(res) / (1.5 * s))
    return c


def unroll(img: np.ndarray, w_z: float, rig) -> np.ndarray:
    """The wide view ``img`` rotated by ``-w_z`` about its optical axis (the lens's own warp)."""
    inf = np.full(rig.wide.shape, np.inf, np.float32)
    op = LensBlur.from_rig(rig, "wide", inf, np.array([[0.0, 0.0, -w_z]]), np.ones(1))
    return np.clip(op.warp(np.ascontiguousarray(img, np.float32), 0, cv2.INTER_CUBIC), 0.0, 1.0)


def _psnr(a, b) -> float:
    """PSNR with the bench's border cropped."""
    s = (slice(SCORE_BORDER, -SCORE_BORDER),) * 2
    return psnr(a[s], b[s])


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--seeds", default="0,1,2,3")
    p.add_argument("--size", default="370x250", help="WxH")
    p.add_argument("--flow", choices=("dis", "tvl1"), default="dis")
    p.add_argument("--results", action="store_true", help="also fit the deblurred pair")
    args = p.parse_args(argv)
    size = tuple(int(v) for v in args.size.lower().split("x"))
    flow = flow_dis if args.flow == "dis" else flow_tvl1
    extra = {"enlarge": True} if size[0] > 370 else {}
    for seed in [int(s) for s in args.seeds.split(",")]:
        for scene in SCENES:
            cap = make_capture(
                load_scene(scene),
                config="narrow-wide",
                seed=seed,
                size=size,
                protocol="unconstrained",
                **extra,
            )
            rig, truth = cap.rig, cap.truth
            mean = {}
            for k in ("narrow", "wide"):
                poses, mdf = truth.trajectory.poses_in(rig.lens(k).exposure)
                mean[k] = np.asarray(mdf) @ np.asarray(poses)
            d = mean["wide"] - mean["narrow"]
            blurred = fit_rotation(cap.narrow, cap.wide, rig, flow)
            sharp = fit_rotation(truth.narrow, truth.wide, rig, flow)
            f = rig.narrow.focal_px
            line = (
                f"{scene} seed {seed}: true (mrad) {np.round(d * 1e3, 2)}, pan as px "
                f"{d[1] * f:+.2f}; fitted on the blurred pair {np.round(blurred * 1e3, 2)}, "
                f"on the sharp pair {np.round(sharp * 1e3, 2)}"
            )
            if args.results:
                res = deblur(
                    cap.narrow, cap.wide, rig.with_cor(np.zeros(3)), settings=Settings(seed=seed)
                )
                fitted = fit_rotation(res.narrow, res.wide, rig, flow)
                off = {
                    k: translation_shift(getattr(res, k), getattr(truth, k))
                    for k in ("narrow", "wide")
                }
                ratio = rig.narrow.focal_px / rig.wide.focal_px
                rel = off["wide"] * ratio - off["narrow"]
                base = _psnr(cap.wide, truth.wide)
                unrolled = unroll(res.wide, fitted[2], rig)
                line += (
                    f"; on the written pair {np.round(fitted * 1e3, 2)} (pan as px "
                    f"{fitted[1] * f:+.2f}); written offsets narrow {np.round(off['narrow'], 2)}, "
                    f"wide {np.round(off['wide'], 2)}, wide - narrow {np.round(rel, 2)} px; "
                    f"wide plain gain {_psnr(res.wide, truth.wide) - base:+.2f}, unrolled "
                    f"{_psnr(unrolled, truth.wide) - base:+.2f}"
                )
            print(line, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
