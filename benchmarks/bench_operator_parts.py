"""The micro-measurements behind the blur operator's speed choices (1280x720).

    python benchmarks/bench_operator_parts.py [--repeat 15]

Prints the median time (ms) of each pair of alternatives that docs/model.md
and docs/benchmarks.md ("Speed") cite:

* filling 100 fresh 3.7 MB maps vs refilling 100 used ones (first touch;
  why :class:`dualdeblur.blur.MapPool` exists);
* one pose's warp maps by numpy broadcasting vs OpenCV in-place arithmetic;
* an RGBA remap sum over 60 poses in one pass vs strip by strip;
* ``cv2.remap`` of a 2-channel image at 600 x 20000 points vs two 1-channel
  remaps (and whether each is exact against float64 bilinear interpolation);
* a grey remap with float maps vs fixed-point maps (``cv2.convertMaps``).

The machine is shared: compare the two numbers of a row, not rows of runs
made at different times.
"""

from __future__ import annotations

import argparse
import statistics
import time

import cv2
import numpy as np

from dualdeblur.blur import bilinear_sample

H, W = 720, 1280


def median_ms(fn, repeat: int) -> float:
    fn()
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1e3 * statistics.median(times)


def row(name, a_name, a_ms, b_name, b_ms):
    print(f"{name}: {a_name} {a_ms:.2f} ms, {b_name} {b_ms:.2f} ms ({a_ms / b_ms:.1f}x)")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=15, help="timed calls per variant")
    args = ap.parse_args(argv)
    n = args.repeat
    rng = np.random.default_rng(0)

    # first touch: an operator's worth of maps (100) allocated and freed again each
    # time (what happened per latent step), against the same 100 refilled
    kept = [np.empty((H, W), np.float32) for _ in range(100)]

    def fresh():
        maps = [np.empty((H, W), np.float32) for _ in range(100)]
        for m in maps:
            m.fill(1.0)

    def refill():
        for m in kept:
            m.fill(1.0)

    reps = max(3, n // 5)
    row(
        "fill 100 maps of 3.7 MB, per map",
        "fresh",
        median_ms(fresh, reps) / 100,
        "used",
        median_ms(refill, reps) / 100,
    )
    kept.clear()

    # warp maps of one pose: numpy broadcasting against OpenCV in-place arithmetic
    P = (rng.random((3, 4)) * 1e-3 + np.eye(3, 4)).astype(np.float32)
    q = rng.uniform(0.4, 2.5, (H, W)).astype(np.float32)
    xs, ys = np.arange(W, dtype=np.float32), np.arange(H, dtype=np.float32)

    def maps_numpy():
        x, y = xs[None, :], ys[:, None]
        den = P[2, 0] * x + P[2, 1] * y + P[2, 2] + P[2, 3] * q
        return (
            (P[0, 0] * x + P[0, 1] * y + P[0, 2] + P[0, 3] * q) / den,
            (P[1, 0] * x + P[1, 1] * y + P[1, 2] + P[1, 3] * q) / den,
        )

    bufs = [np.empty((H, W), np.float32) for _ in range(3)]

    def maps_cv():
        out = []
        for j, b in zip((2, 0, 1), bufs, strict=True):
            np.add.outer(P[j, 1] * ys + P[j, 2], P[j, 0] * xs, out=b)
            cv2.scaleAdd(q, float(P[j, 3]), b, dst=b)
            out.append(b)
        cv2.divide(1.0, out[0], dst=out[0])
        cv2.multiply(out[1], out[0], dst=out[1])
        cv2.multiply(out[2], out[0], dst=out[2])
        return out[1], out[2]

    assert np.allclose(maps_numpy()[0], maps_cv()[0], atol=1e-3)
    row("maps of one pose", "numpy", median_ms(maps_numpy, n), "OpenCV", median_ms(maps_cv, n))

    # RGBA remap sum over 60 poses: whole image against 4 strips
    img4 = rng.random((H, W, 4)).astype(np.float32)
    gx, gy = np.meshgrid(xs, ys)
    poses = [(gx + rng.uniform(-9, 9), gy + rng.uniform(-9, 9)) for _ in range(60)]
    wts = rng.random(60)

    def remap_sum(strips):
        acc = np.zeros_like(img4)
        bounds = np.linspace(0, H, strips + 1).astype(int)
        tmp = np.empty((bounds[1] - bounds[0] + 1, W, 4), np.float32)
        for a, b in zip(bounds[:-1], bounds[1:], strict=True):
            t, part = tmp[: b - a], acc[a:b]
            for (mx, my), wt in zip(poses, wts, strict=True):
                cv2.remap(img4, mx[a:b], my[a:b], cv2.INTER_LINEAR, dst=t)
                cv2.scaleAdd(t, float(wt), part, dst=part)
        return acc

    row(
        "RGBA sum of 60 poses",
        "whole",
        median_ms(lambda: remap_sum(1), reps),
        "4 strips",
        median_ms(lambda: remap_sum(4), reps),
    )

    # 2-channel remap at scattered points: one call against two 1-channel calls
    img2 = rng.random((H, W, 2)).astype(np.float32)
    mx = rng.uniform(0, W - 1, (600, 20000)).astype(np.float32)
    my = rng.uniform(0, H - 1, (600, 20000)).astype(np.float32)
    chans = [np.ascontiguousarray(img2[..., c]) for c in range(2)]

    def two_ch():
        return cv2.remap(img2, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)

    def one_ch_twice():
        return [
            cv2.remap(c, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE) for c in chans
        ]

    row(
        "2-channel remap, 12M points",
        "one 2-ch call",
        median_ms(two_ch, reps),
        "two 1-ch calls",
        median_ms(one_ch_twice, reps),
    )
    pts = np.stack([mx[:2, :500], my[:2, :500]], axis=-1).astype(np.float64)
    ref = bilinear_sample(img2, pts)
    err2 = np.abs(two_ch()[:2, :500] - ref).max()
    err1 = max(np.abs(one_ch_twice()[c][:2, :500] - ref[..., c]).max() for c in range(2))
    print(f"  max error against float64 bilinear: 2-ch {err2:.1e}, 1-ch {err1:.1e}")

    # grey remap: float maps against fixed-point maps
    grey = rng.random((H, W)).astype(np.float32)
    fmx, fmy = poses[0]
    m1, m2 = cv2.convertMaps(fmx, fmy, cv2.CV_16SC2)
    out = np.empty_like(grey)
    row(
        "grey remap",
        "float maps",
        median_ms(lambda: cv2.remap(grey, fmx, fmy, cv2.INTER_LINEAR, dst=out), n),
        "fixed-point maps",
        median_ms(lambda: cv2.remap(grey, m1, m2, cv2.INTER_LINEAR, dst=out), n),
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
