"""Plain against preconditioned CG in the latent step, on the non-blind oracle.

The capture: a bundled scene simulated as narrow-wide (``make_capture``,
seed ``--seed``, ``--size``, ``--blur-px``; enlarged when the view needs it).
For each lens, the blurred grey view is deblurred with the true depth,
poses and MDF through the pipeline's operator (``WarpAdjoint``: exact blur,
fast adjoint), TV weight ``--tv-weight``, by ``tv_deblur`` with ADMM
iterations x CG steps per iteration, plain or preconditioned by
``fourier_preconditioner``. Prints the PSNR (8-pixel border excluded, output
clipped to [0, 1]) against the sharp view, and the time.

Usage::

    python benchmarks/bench_pcg.py [--size 370x250] [--blur-px 15] [--seed 0]
        [--scene motorcycle] [--tv-weight 0.0025]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from dualdeblur.bench import make_capture
from dualdeblur.blur import LensBlur, WarpAdjoint
from dualdeblur.colour import grey
from dualdeblur.data import load_scene
from dualdeblur.solve.latent import TV_WEIGHT, fourier_preconditioner, tv_deblur

#: (ADMM iterations, CG steps, preconditioned)
RUNS = ((10, 2, False), (40, 4, False), (5, 1, True), (10, 1, True), (20, 1, True), (10, 2, True))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--size", default="370x250")
    p.add_argument("--blur-px", type=float, default=15.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--scene", default="motorcycle")
    p.add_argument("--tv-weight", type=float, default=TV_WEIGHT)
    args = p.parse_args(argv)
    size = tuple(int(v) for v in args.size.lower().split("x"))
    cap = make_capture(
        load_scene(args.scene), seed=args.seed, size=size, blur_px=args.blur_px, enlarge=True
    )
    t = cap.truth
    for k in ("narrow", "wide"):
        op = LensBlur.from_rig(
            cap.rig, k, getattr(t, f"depth_{k}"), t.poses, getattr(t, f"mdf_{k}")
        )
        blurred, sharp = grey(getattr(cap, k)), grey(getattr(t, k))

        def psnr(x, sharp=sharp):
            e = np.clip(x, 0, 1)[8:-8, 8:-8] - sharp[8:-8, 8:-8]
            return 10 * np.log10(1.0 / np.mean(e**2))

        print(f"{k}: blurred {psnr(blurred):.2f} dB, {len(op.active)} poses")
        for max_iter, cg_iter, pcg in RUNS:
            pre = (lambda rho, op=op: fourier_preconditioner(op, rho)) if pcg else None
            t0 = time.perf_counter()
            out = tv_deblur(
                WarpAdjoint(op),
                blurred,
                tv_weight=args.tv_weight,
                max_iter=max_iter,
                cg_iter=cg_iter,
                preconditioner=pre,
            )
            seconds = time.perf_counter() - t0
            kind = "preconditioned" if pcg else "plain"
            label = f"{max_iter:2d} ADMM x {cg_iter} {kind:14s} CG"
            print(f"  {label}: {psnr(out):.2f} dB, {seconds:.1f} s", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
