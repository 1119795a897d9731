"""Figures of the uniform-kernel L0 baseline (Pan et al. 2014), docs/baselines.md.

Synthetic uniform blur: a sharp image (scikit-image sample images, resized
with ``INTER_AREA``) is convolved with a seeded random camera-shake kernel
(:func:`motion_kernel`, its centroid on the centre pixel so that a perfect
estimate gives an aligned image), with reflected borders, plus Gaussian noise
(sigma 0.005 and 0.01 in [0, 1] units, seed 0), clipped to [0, 1]. The blind
method is given a window ``KERNEL_MARGIN`` px larger than the kernel's.

For each case it records: PSNR of the blurred input; of the blind result with
the closed-form ``"fft"`` (default) and the window-restricted ``"cg"`` kernel
solvers, as is and after the best whole-pixel shift within 2 px (``_aligned``:
a blind kernel is found only up to a shift); of the final step with the true
kernel, with and without ringing removal (the non-blind ceiling); of the L0
latent step with the true kernel; and the kernel similarity (max normalised
cross-correlation over shifts) of each estimate with the truth. PSNR is over
the interior (a border of the window size cropped).

Then it times the blind method on a 640x360 image (astronaut, 23 px kernel,
noise 0.005) with a 25 px window, grey (the channel mean,
:func:`dualdeblur.colour.grey`) and RGB (median of ``--repeat`` runs), and
scores the first run.

Usage::

    python benchmarks/bench_l0_uniform.py [--quick] [--noise 0.005,0.01] [--repeat 3]
                                          [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import time

import cv2
import numpy as np
from scipy.signal import fftconvolve
from skimage import data

from dualdeblur.baselines.l0 import (
    center_kernel,
    final_deconvolve,
    kernel_similarity,
    l0_blind_deblur,
    l0_deconvolve,
)
from dualdeblur.colour import grey
from dualdeblur.metrics import psnr

NOISE = 0.01
KERNEL_MARGIN = 2
# (image, (W, H), kernel size, kernel seed)
CASES = [
    ("camera", (256, 256), 13, 1),
    ("camera", (256, 256), 19, 2),
    ("astronaut", (320, 240), 15, 3),
    ("astronaut", (320, 240), 23, 4),
    ("coffee", (320, 240), 17, 5),
    ("coffee", (320, 240), 23, 6),
    ("chelsea", (320, 240), 15, 7),
    ("chelsea", (320, 240), 21, 8),
    ("rocket", (240, 320), 19, 9),
    ("immunohistochemistry", (256, 256), 13, 10),
]
QUICK = [0, 3, 5]
TIMING_KEYS = ("pad", "latent", "kernel", "final", "total")


def motion_kernel(size: int, rng, *, steps: int = 2000, turn: float = 0.08) -> np.ndarray:
    """A random smooth path (unit speed, Gaussian heading changes) drawn into a kernel.

    The path, of length ``0.8 size``, is shrunk if needed to fit in ``size - 2``
    pixels, splatted bilinearly, normalised and centred on its centroid.
    """
    rng = np.random.default_rng(rng)
    v = rng.normal(size=2)
    v /= np.linalg.norm(v)
    pts = np.empty((steps, 2))
    p = np.zeros(2)
    for i in range(steps):
        v += rng.normal(scale=turn, size=2)
        v /= np.linalg.norm(v)
        p = p + v * 0.8 * size / steps
        pts[i] = p
    pts -= pts.mean(axis=0)
    reach = np.abs(pts).max()
    if reach > (size - 3) / 2:
        pts *= (size - 3) / 2 / reach
    k = np.zeros((size, size))
    pts += size // 2
    base = np.floor(pts).astype(int)
    frac = pts - base
    for dy in (0, 1):
        for dx in (0, 1):
            w = np.abs(1 - dy - frac[:, 0]) * np.abs(1 - dx - frac[:, 1])
            np.add.at(k, (base[:, 0] + dy, base[:, 1] + dx), w)
    return center_kernel(k / k.sum())


def blur(sharp: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """Convolution with reflected borders, same size as ``sharp``."""
    r = kernel.shape[0] // 2
    if sharp.ndim == 3:
        return np.stack([blur(sharp[..., c], kernel) for c in range(3)], axis=-1)
    return fftconvolve(np.pad(sharp, r, mode="reflect"), kernel, mode="valid")


def sample(name: str, size) -> np.ndarray:
    img = getattr(data, name)().astype(np.float64) / 255.0
    return cv2.resize(img, size, interpolation=cv2.INTER_AREA)


def aligned_psnr(estimate, sharp, border, reach=2):
    """PSNR after the best whole-pixel shift within ``reach`` (a blind kernel is found
    only up to a shift: Levin et al. 2009 and Koehler et al. 2012 align likewise)."""
    return max(
        psnr(np.roll(estimate, (dy, dx), axis=(0, 1)), sharp, border=border)
        for dy in range(-reach, reach + 1)
        for dx in range(-reach, reach + 1)
    )


def make_case(name, size, ksize, seed, noise=NOISE):
    sharp = sample(name, size)
    kernel = motion_kernel(ksize, seed)
    noise = np.random.default_rng(0).normal(0.0, noise, sharp.shape)
    blurred = np.clip(blur(sharp, kernel) + noise, 0.0, 1.0)
    return sharp, kernel, blurred


def run_case(name, size, ksize, seed, noise):
    sharp, kernel, blurred = make_case(name, size, ksize, seed, noise)
    window = ksize + KERNEL_MARGIN
    row = {"image": name, "size": list(size), "kernel": ksize, "seed": seed, "window": window}
    row["noise"] = noise
    row["psnr_blurred"] = psnr(blurred, sharp, border=window)
    row["psnr_true_kernel"] = psnr(final_deconvolve(blurred, kernel), sharp, border=window)
    tv = final_deconvolve(blurred, kernel, weight_ring=0.0)
    row["psnr_true_kernel_no_ring_removal"] = psnr(tv, sharp, border=window)
    latent = np.clip(l0_deconvolve(blurred, kernel), 0, 1)
    row["psnr_true_kernel_l0"] = psnr(latent, sharp, border=window)
    for solver in ("fft", "cg"):
        t = time.perf_counter()
        res = l0_blind_deblur(blurred, window, kernel_solver=solver)
        row[f"time_{solver}"] = time.perf_counter() - t
        row[f"psnr_{solver}"] = psnr(res.image, sharp, border=window)
        row[f"psnr_{solver}_aligned"] = aligned_psnr(res.image, sharp, window)
        row[f"sim_{solver}"] = kernel_similarity(res.kernel, kernel)
        ring0 = final_deconvolve(blurred, res.kernel, weight_ring=0.0)
        row[f"psnr_{solver}_no_ring_removal"] = aligned_psnr(ring0, sharp, window)
    return row


def timing(repeat: int):
    """Time (and score) the blind method on a 640x360 image, 23 px kernel, 25 px window."""
    rgb = sample("astronaut", (640, 360))
    kernel = motion_kernel(23, 0)
    out = {}
    for label, sharp in (("grey", grey(rgb).astype(np.float64)), ("rgb", rgb)):
        noise = np.random.default_rng(0).normal(0.0, 0.005, sharp.shape)
        blurred = np.clip(blur(sharp, kernel) + noise, 0.0, 1.0)
        runs = [l0_blind_deblur(blurred, 25) for _ in range(repeat)]
        med = {k: float(np.median([r.timings[k] for r in runs])) for k in runs[0].timings}
        med["psnr_blurred"] = psnr(blurred, sharp, border=25)
        med["psnr_blind"] = psnr(runs[0].image, sharp, border=25)
        med["sim"] = kernel_similarity(runs[0].kernel, kernel)
        out[label] = med
    return out


def summarise(rows):
    out = {}
    keys = ["fft", "fft_aligned", "cg", "cg_aligned", "fft_no_ring_removal", "true_kernel"]
    keys += ["true_kernel_no_ring_removal", "true_kernel_l0"]
    for key in keys:
        gains = [r[f"psnr_{key}"] - r["psnr_blurred"] for r in rows]
        out[f"gain_{key}_mean_db"] = round(float(np.mean(gains)), 2)
        out[f"gain_{key}_min_db"] = round(float(np.min(gains)), 2)
        out[f"gain_{key}_improved"] = f"{sum(g > 0 for g in gains)}/{len(gains)}"
    for key in ("fft", "cg"):
        sims = [r[f"sim_{key}"] for r in rows]
        out[f"sim_{key}_mean"] = round(float(np.mean(sims)), 3)
        out[f"sim_{key}_min"] = round(float(np.min(sims)), 3)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help=f"only cases {QUICK}, noise 0.01")
    ap.add_argument("--noise", default="0.005,0.01", help="comma-separated noise sigmas")
    ap.add_argument("--repeat", type=int, default=3, help="timing runs (median)")
    ap.add_argument("--json", help="write the figures to this file")
    args = ap.parse_args()
    cases = [CASES[i] for i in QUICK] if args.quick else CASES
    noises = [NOISE] if args.quick else [float(v) for v in args.noise.split(",")]
    rows, summary = [], {}
    head = (
        f"{'image':21s} {'k':>3s} {'noise':>5s} {'blur':>6s} {'fft':>6s} {'fft_al':>6s} "
        f"{'cg_al':>6s} {'trueK':>6s} {'tK_TV':>6s} {'tK_L0':>6s} {'s_fft':>5s} {'s_cg':>5s} "
        f"{'t_fft':>5s}"
    )
    for noise in noises:
        print(head)
        block = []
        for case in cases:
            r = run_case(*case, noise)
            block.append(r)
            print(
                f"{r['image']:21s} {r['kernel']:3d} {noise:5.3f} {r['psnr_blurred']:6.2f} "
                f"{r['psnr_fft']:6.2f} {r['psnr_fft_aligned']:6.2f} {r['psnr_cg_aligned']:6.2f} "
                f"{r['psnr_true_kernel']:6.2f} {r['psnr_true_kernel_no_ring_removal']:6.2f} "
                f"{r['psnr_true_kernel_l0']:6.2f} {r['sim_fft']:5.3f} {r['sim_cg']:5.3f} "
                f"{r['time_fft']:5.2f}"
            )
        summary[str(noise)] = summarise(block)
        print(json.dumps(summary[str(noise)]))
        rows += block
    times = timing(args.repeat)
    for label, t in times.items():
        parts = ", ".join(f"{k} {v:.2f}s" for k, v in t.items() if k in TIMING_KEYS)
        print(
            f"640x360 {label}, 25 px window: {parts}; PSNR {t['psnr_blurred']:.2f} -> "
            f"{t['psnr_blind']:.2f} dB, kernel similarity {t['sim']:.3f}"
        )
    if args.json:
        with open(args.json, "w") as f:
            out = {"cases": rows, "summary": summary, "timing_640x360": times}
            json.dump(out | {"cpus": os.cpu_count()}, f, indent=1)


if __name__ == "__main__":
    main()
