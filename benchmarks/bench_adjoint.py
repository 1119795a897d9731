"""Exact (scatter) vs fast (forward-warp) adjoint of LensBlur, and their effect on TV deblurring.

Motorcycle capture (default synth settings, seed 0, 370x250, grey), truth MDF:
relative error of ``adjoint_warp`` against ``adjoint`` on an image and on a
residual, time of each (median of 5), and the oracle TV deblurring PSNR with
each adjoint.

Usage::

    python benchmarks/bench_adjoint.py
"""

import time

import numpy as np

from dualdeblur.blur import LensBlur, WarpAdjoint
from dualdeblur.colour import grey
from dualdeblur.data import load_scene
from dualdeblur.metrics import psnr
from dualdeblur.solve.latent import tv_deblur
from dualdeblur.synth import simulate


def main():
    scene = load_scene("motorcycle")
    cap = simulate(scene.image, scene.depth, rng=0)
    t = cap.truth
    op = LensBlur.from_rig(cap.rig, "narrow", t.depth_narrow, t.poses, t.mdf_narrow)
    blurred, sharp = grey(cap.narrow), grey(t.narrow)
    m = np.zeros(blurred.shape, bool)
    m[10:-10, 10:-10] = True
    for name, x in (("image", blurred), ("residual", blurred - op.forward(sharp))):
        a, b = op.adjoint(x), op.adjoint_warp(x)
        print(
            f"adjoint_warp vs adjoint, {name}: relative error "
            f"{np.linalg.norm((a - b)[m]) / np.linalg.norm(a[m]):.4f}"
        )
    for f in (op.forward, op.adjoint, op.adjoint_warp):
        f(blurred)
        ts = []
        for _ in range(5):
            t0 = time.perf_counter()
            f(blurred)
            ts.append(time.perf_counter() - t0)
        print(f"{f.__name__:13s} {np.median(ts) * 1e3:7.1f} ms ({len(op.active)} poses)")
    print(f"blurred PSNR {psnr(blurred, sharp, border=8):.2f} dB")
    for name, o in (("exact", op), ("warp", WarpAdjoint(op))):
        for it in (20, 10):
            t0 = time.perf_counter()
            lat = tv_deblur(o, blurred, max_iter=it, cg_iter=2)
            dt = time.perf_counter() - t0
            print(
                f"oracle TV deblur, {name} adjoint, {it} ADMM: "
                f"{psnr(np.clip(lat, 0, 1), sharp, border=8):.2f} dB, {dt:.2f} s"
            )


if __name__ == "__main__":
    main()
