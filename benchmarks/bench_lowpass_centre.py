"""Is the written image at the blur's centroid? A low-frequency registration check.

For a blur ``B = K * L`` the low frequencies of ``B`` are those of ``L`` moved by
the centroid of ``K`` (the whole kernel's, faint tail included). So registering
the deblurred image to the blurred input after a strong Gaussian low-pass
(``--sigma`` px; Gauss-Newton on the translation, a 24 px border left out)
measures how far the result sits from the true centroid, whatever the
estimated MDF missed. Prints, per capture and lens, the plain PSNR gain, the
shift found and the plain gain after applying it.

Captures: ``--grid`` the equal-window grid of ``benchmarks/bench_settings.py``
(370x250, 15 px, default settings, blind rig), or ``--real`` the real pairs
of ``benchmarks/bench_real_pairs.py`` (seeds ``--seeds``; left view, grey
PSNR).

Usage::

    python benchmarks/bench_lowpass_centre.py --grid [--sigma 2,4,8]
    python benchmarks/bench_lowpass_centre.py --real [--seeds 0,1] [--sigma 8,16]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np
from scipy.ndimage import shift as nd_shift

from dualdeblur.bench import make_capture
from dualdeblur.colour import grey
from dualdeblur.data import SCENES, load_scene
from dualdeblur.metrics import psnr
from dualdeblur.pipeline import Settings, deblur

CONFIGS = ("narrow-narrow", "narrow-wide", "wide-wide")


def lowpass_shift(result, blurred, sigma: float, border: int = 24) -> np.ndarray:
    """(row, column) shift that brings ``result`` onto ``blurred`` after a low-pass."""
    r = cv2.GaussianBlur(grey(result).astype(np.float64), (0, 0), sigma)
    b = cv2.GaussianBlur(grey(blurred).astype(np.float64), (0, 0), sigma)
    m = np.zeros(r.shape, bool)
    m[border:-border, border:-border] = True
    d = np.zeros(2)
    for _ in range(10):
        rs = nd_shift(r, d, order=3, mode="nearest")
        gy, gx = np.gradient(rs)
        step = np.linalg.lstsq(np.stack([gy[m], gx[m]], 1), (b - rs)[m], rcond=None)[0]
        d -= step  # d/dd of r(x - d) is -grad r
        if np.abs(step).max() < 1e-3:
            break
    return d


def _shifted(img, d):
    chans = [nd_shift(img[..., c], d, order=3, mode="nearest") for c in range(img.shape[2])]
    return np.clip(np.stack(chans, -1), 0, 1)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grid", action="store_true")
    ap.add_argument("--real", action="store_true")
    ap.add_argument("--seeds", default="0,1")
    ap.add_argument("--sigma", default="2,4,8")
    args = ap.parse_args(argv)
    sigmas = [float(s) for s in args.sigma.split(",")]
    seeds = [int(s) for s in args.seeds.split(",")]
    gains = {s: [] for s in ["plain", *sigmas]}
    if args.grid:
        for scene in SCENES:
            for config in CONFIGS:
                for seed in seeds:
                    cap = make_capture(load_scene(scene), config=config, seed=seed)
                    res = deblur(
                        cap.narrow,
                        cap.wide,
                        cap.rig.with_cor(np.zeros(3)),
                        settings=Settings(seed=seed),
                    )
                    line = f"{scene} {config} {seed}:"
                    for k in ("narrow", "wide"):
                        est, b, t = getattr(res, k), getattr(cap, k), getattr(cap.truth, k)
                        base = psnr(b, t, border=8)
                        gains["plain"].append(psnr(est, t, border=8) - base)
                        line += f" {k} plain {gains['plain'][-1]:+.2f}"
                        for s in sigmas:
                            d = lowpass_shift(est, b, s)
                            gains[s].append(psnr(_shifted(est, d), t, border=8) - base)
                            line += f" sigma {s:g}: ({d[0]:+.2f}, {d[1]:+.2f}) {gains[s][-1]:+.2f}"
                    print(line, flush=True)
    if args.real:
        sys.path.insert(0, str(Path(__file__).parent))
        import bench_real_pairs as rp

        for name in ("motorcycle", "astronaut", "coffee"):
            left, right, rig, _ = rp.make_pair(name, (370, 250))
            for seed in seeds:
                kernel = rp.shake_kernel(rig, 15.0, seed)
                rng = np.random.default_rng(seed)
                bl, br = rp.blur(left, kernel, rng), rp.blur(right, kernel, rng)
                res = deblur(bl, br, rig, settings=Settings(max_blur_px=30.0, seed=seed))
                plain, aligned = rp._scores(res.narrow, left)
                line = f"{name} {seed}: plain {plain:.2f} aligned {aligned:.2f}"
                for s in sigmas:
                    d = lowpass_shift(res.narrow, bl, s)
                    line += f" sigma {s:g}: ({d[0]:+.2f}, {d[1]:+.2f}) "
                    line += f"{rp._scores(_shifted(res.narrow, d), left)[0]:.2f}"
                print(line, flush=True)
    if args.grid:
        print("mean gains: " + ", ".join(f"{k}: {np.mean(v):+.3f}" for k, v in gains.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
