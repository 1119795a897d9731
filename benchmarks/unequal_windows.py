"""Why the depth breaks on unequal exposure windows: the lenses' relative mean pose.

    python benchmarks/unequal_windows.py [--seed 0 1] [--size 192x128]

For each bundled scene and seed, simulates the unconstrained capture of
``dualdeblur bench table-s1`` (narrow-wide, random exposure overlap and COR)
and prints: the two exposure windows; the difference of the true MDFs' mean
poses ``m_n - m_w`` in narrow pixels (vertical = tilt, horizontal = pan); and
the narrow depth RMSE (m, 8 px border) of the depth step on the sharp true
pair, on the blurred pair, and on the blurred pair after moving the wide view
by the true relative mean pose (all of it, or its vertical part only). An
oracle diagnostic: a blind method does not know ``m_n - m_w``.
"""

from __future__ import annotations

import argparse

import numpy as np

from dualdeblur.bench.cli import parse_size
from dualdeblur.bench.harness import make_capture, pair_depth
from dualdeblur.blur import LensBlur
from dualdeblur.data import SCENES, load_scene
from dualdeblur.metrics import depth_rmse


def _rmse(cap, narrow, wide) -> float:
    """Narrow depth RMSE (m) of the depth step on one image pair of ``cap``."""
    z = pair_depth(cap, narrow, wide)[0]
    return depth_rmse(z, cap.truth.depth_narrow, border=8)


def _moved_wide(cap, pose) -> np.ndarray:
    """The wide blurred view moved by one pose (content moves forward by it)."""
    far = np.full(cap.rig.wide.shape, np.inf, np.float32)
    op = LensBlur(cap.rig.wide, far, np.asarray(pose, np.float64)[None, :], np.ones(1))
    return np.clip(op.forward(cap.wide), 0, 1)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, nargs="+", default=[0, 1], help="capture seeds")
    ap.add_argument("--size", type=parse_size, default=(192, 128), help="WxH of both views")
    args = ap.parse_args(argv)
    print(
        "scene seed | windows narrow / wide (ms) | m_n - m_w (px: vertical, horizontal) | "
        "depth RMSE (m): sharp pair, blurred pair, wide moved by m_n - m_w, vertical part only"
    )
    for name in SCENES:
        scene = load_scene(name)
        for seed in args.seed:
            cap = make_capture(
                scene, config="narrow-wide", protocol="unconstrained", seed=seed, size=args.size
            )
            t, rig = cap.truth, cap.rig
            mean = {
                k: getattr(t, f"mdf_{k}") @ t.poses / getattr(t, f"mdf_{k}").sum()
                for k in ("narrow", "wide")
            }
            delta = mean["narrow"] - mean["wide"]
            win = [1e3 * np.asarray(rig.lens(k).exposure) for k in ("narrow", "wide")]
            px = delta[:2] * rig.narrow.focal_px
            print(
                f"{name} {seed} | {win[0][0]:.0f}-{win[0][1]:.0f} / {win[1][0]:.0f}-"
                f"{win[1][1]:.0f} | {px[0]:+.2f}, {px[1]:+.2f} | "
                f"{_rmse(cap, t.narrow, t.wide):.2f}, {_rmse(cap, cap.narrow, cap.wide):.2f}, "
                f"{_rmse(cap, cap.narrow, _moved_wide(cap, delta)):.2f}, "
                f"{_rmse(cap, cap.narrow, _moved_wide(cap, [delta[0], 0.0, 0.0])):.2f}",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
