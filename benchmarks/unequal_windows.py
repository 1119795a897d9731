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

Then, per draw, the *shared time mass* of the two true MDFs, ``S(d) = sum
min(T_n w_n, T_w w_w(. - d))`` (ms) over shifts ``d`` of the wide MDF (0.5-px
bins, narrow pixels), against the windows' overlap: its value at ``d = 0``
and its peak (value, where), on the MDFs as they are and smoothed by a
Gaussian of 1 px — a cue for the relative gauge that only sharp MDFs give.

Last, the *depth check* that ``dualdeblur deblur`` warns with
(:data:`dualdeblur.solve.depth.MISREGISTRATION_PX`): the median flow across the
baseline between the blurred narrow view and the wide one mapped into it
(narrow pixels; 0 for a pair related by the baseline alone), with the blurred
pair's depth RMSE, for the standard (equal windows) and the unconstrained
capture of each scene and seed.
"""

from __future__ import annotations

import argparse

import cv2
import numpy as np

from dualdeblur.bench.cli import parse_size
from dualdeblur.bench.harness import make_capture, pair_depth
from dualdeblur.blur import LensBlur
from dualdeblur.data import SCENES, load_scene
from dualdeblur.metrics import depth_rmse
from dualdeblur.solve.depth import MISREGISTRATION_PX, estimate_depth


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
    print("seed | overlap (ms) | smoothing (px): S(0), max S at (vertical, horizontal px)")
    for seed in args.seed:
        cap = make_capture(
            load_scene(SCENES[0]),
            config="narrow-wide",
            protocol="unconstrained",
            seed=seed,
            size=args.size,
        )
        rig, t = cap.rig, cap.truth
        (a0, a1), (b0, b1) = rig.narrow.exposure, rig.wide.exposure
        overlap = 1e3 * max(0.0, min(a1, b1) - max(a0, b0))
        cells = []
        for sigma in (0.0, 1.0):
            dens = [
                _density(t.poses, getattr(t, f"mdf_{k}"), rig.narrow.focal_px, 1e3 * (e1 - e0))
                for k, (e0, e1) in (("narrow", (a0, a1)), ("wide", (b0, b1)))
            ]
            s0, smax, at = _shared_mass(*dens, sigma)
            cells.append(f"{sigma:.0f}: {s0:.1f}, {smax:.1f} at ({at[0]:+.1f}, {at[1]:+.1f})")
        print(f"{seed} | {overlap:.1f} | " + "; ".join(cells))
    print(
        f"scene seed | protocol | blurred pair: flow across the baseline (px; flagged above "
        f"{MISREGISTRATION_PX:g}), depth RMSE (m)"
    )
    for name in SCENES:
        scene = load_scene(name)
        for seed in args.seed:
            for protocol in ("standard", "unconstrained"):
                cap = make_capture(
                    scene, config="narrow-wide", protocol=protocol, seed=seed, size=args.size
                )
                cross = estimate_depth(cap.narrow, cap.wide, cap.rig).cross_baseline_px
                print(
                    f"{name} {seed} | {protocol} | {cross:+.2f}"
                    f"{' (flagged)' if abs(cross) > MISREGISTRATION_PX else ''}, "
                    f"{_rmse(cap, cap.narrow, cap.wide):.2f}",
                    flush=True,
                )
    return 0


_BIN = 0.5  # px
_HALF = 40.0  # px


def _density(poses, w, f, duration_ms) -> np.ndarray:
    """Time density (ms per bin) of an MDF on a (tilt, pan) grid of ``_BIN`` px."""
    n = int(2 * _HALF / _BIN) + 1
    xy = poses[:, :2] * f / _BIN + _HALF / _BIN
    out, _, _ = np.histogram2d(xy[:, 0], xy[:, 1], bins=n, range=[[-0.5, n - 0.5]] * 2, weights=w)
    return out * duration_ms / w.sum()


def _shared_mass(dn, dw, sigma, max_px=15.0):
    """``S(0)``, ``max_d S(d)`` and its ``d`` (px) for wide shifts up to ``max_px``."""
    if sigma:
        dn = cv2.GaussianBlur(dn, (0, 0), sigma / _BIN)
        dw = cv2.GaussianBlur(dw, (0, 0), sigma / _BIN)
    r = int(max_px / _BIN)
    best, at, s0 = -1.0, (0.0, 0.0), 0.0
    for i in range(-r, r + 1):
        for j in range(-r, r + 1):
            v = float(np.minimum(dn, np.roll(dw, (i, j), axis=(0, 1))).sum())
            if i == 0 and j == 0:
                s0 = v
            if v > best + 1e-9:
                best, at = v, (i * _BIN, j * _BIN)
    return s0, best, at


if __name__ == "__main__":
    raise SystemExit(main())
