"""PSNR gain and time of the latent-image step (TV-ADMM) on the non-blind oracle.

Problem: the bundled motorcycle scene simulated at 200x150
(``simulate(scene.image, scene.depth, rng=0, size=(200, 150))``, default blur
15 px, noise 1 grey level), narrow lens, operator built from the true depth,
poses and MDF (``LensBlur.from_rig``): the non-blind oracle. The blurred
narrow image is deblurred (grey = mean over channels, and RGB) and compared
with the sharp narrow view.

For each ``(cg_iter, rho / tv_weight)`` one ADMM run with the convergence
test switched off (``tol=1e-9``) records, through the callback, the PSNR and
the solver's own time (callback time excluded) after each iteration, so one
run gives every ``max_iter`` up to the largest. PSNR is measured on the
interior (8-pixel border excluded) of the output clipped to [0, 1].

Usage::

    python benchmarks/bench_latent.py [--quick] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from dualdeblur.blur import LensBlur
from dualdeblur.colour import grey
from dualdeblur.data import load_scene
from dualdeblur.solve.latent import TV_WEIGHT, shock_filter, tv_deblur
from dualdeblur.synth import simulate

BORDER = 8
CHECKPOINTS = (3, 5, 10, 15, 20, 30, 40)


def psnr(x: np.ndarray, ref: np.ndarray) -> float:
    s = slice(BORDER, -BORDER)
    err = np.clip(x, 0.0, 1.0)[s, s] - ref[s, s]
    return float(10 * np.log10(1.0 / np.mean(err.astype(np.float64) ** 2)))


def setup():
    scene = load_scene("motorcycle")
    cap = simulate(scene.image, scene.depth, rng=0, size=(200, 150))
    t = cap.truth
    op = LensBlur.from_rig(cap.rig, "narrow", t.depth_narrow, t.poses, t.mdf_narrow)
    return op, cap.narrow, t.narrow


def trace(op, blurred, sharp, *, max_iter, cg_iter, rho_factor, tv_weight=TV_WEIGHT, tol=1e-9):
    """PSNR and solver time after each ADMM iteration."""
    rows = []
    spent = [0.0]  # time inside the callback, excluded from the solver's time
    t0 = time.perf_counter()

    def cb(k, latent, info):
        c0 = time.perf_counter()
        if k in CHECKPOINTS or k == max_iter:
            rows.append(
                {
                    "iter": k,
                    "psnr": psnr(latent, sharp),
                    "time_s": c0 - t0 - spent[0],
                    "rel_primal": info["primal_residual"] / info["eps_primal"] * tol,
                    "rel_dual": info["dual_residual"] / info["eps_dual"] * tol,
                }
            )
        spent[0] += time.perf_counter() - c0

    tv_deblur(
        op,
        blurred,
        tv_weight=tv_weight,
        rho=rho_factor * tv_weight,
        max_iter=max_iter,
        cg_iter=cg_iter,
        tol=tol,
        callback=cb,
    )
    return rows


def timed(op, blurred, sharp, **kw):
    t0 = time.perf_counter()
    n = [0]

    def cb(k, latent, info):
        n[0] = k

    out = tv_deblur(op, blurred, callback=cb, **kw)
    return {"psnr": psnr(out, sharp), "time_s": time.perf_counter() - t0, "iters": n[0]}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a small grid (for a smoke test)")
    ap.add_argument("--no-grid", action="store_true", help="only the defaults and the sweep")
    ap.add_argument("--json", help="write the results here")
    args = ap.parse_args()

    op, blurred_rgb, sharp_rgb = setup()
    blurred_grey = grey(blurred_rgb)
    sharp_grey = grey(sharp_rgb)
    op.forward(blurred_grey)  # build the warp-map cache outside the timings
    res = {
        "size": list(blurred_grey.shape),
        "active_poses": int(op.active.size),
        "blurred_psnr": {
            "grey": psnr(blurred_grey, sharp_grey),
            "rgb": psnr(blurred_rgb, sharp_rgb),
        },
        "shock_psnr": {"grey": psnr(shock_filter(blurred_grey), sharp_grey)},
    }
    print(f"{blurred_grey.shape[1]}x{blurred_grey.shape[0]}, {op.active.size} active poses")
    print(
        f"blurred PSNR grey {res['blurred_psnr']['grey']:.2f} dB, "
        f"rgb {res['blurred_psnr']['rgb']:.2f} dB"
    )

    # grid on grey: cg_iter x rho, traced over max_iter
    cgs, rhos, top = ((2, 5), (4.0,), 20) if args.quick else ((2, 5, 10), (1.0, 4.0, 16.0), 40)
    if args.no_grid:
        cgs = ()
    grid = []
    print("\n[grey] cg_iter  rho/lambda  iter  PSNR(dB)  time(s)")
    for cg in cgs:
        for rf in rhos:
            for row in trace(
                op, blurred_grey, sharp_grey, max_iter=top, cg_iter=cg, rho_factor=rf
            ):
                row.update(cg_iter=cg, rho_factor=rf)
                grid.append(row)
                print(
                    f"        {cg:7d}  {rf:10.0f}  {row['iter']:4d}  {row['psnr']:8.2f}  "
                    f"{row['time_s']:7.2f}"
                )
    res["grey_grid"] = grid

    # defaults, with their convergence test, grey and RGB; TV weight sweep
    res["defaults"] = {}
    for name, b, s in (("grey", blurred_grey, sharp_grey), ("rgb", blurred_rgb, sharp_rgb)):
        r = timed(op, b, s)
        res["defaults"][name] = r
        print(
            f"\n[{name}] defaults: {r['psnr']:.2f} dB in {r['time_s']:.2f} s, {r['iters']} iters"
        )
    if not args.quick:
        r = timed(op, blurred_rgb, sharp_rgb, vectorial=True)
        res["defaults"]["rgb_vectorial"] = r
        print(f"[rgb] vectorial TV: {r['psnr']:.2f} dB in {r['time_s']:.2f} s")
        res["tv_weight"] = {}
        for lam in (0.001, 0.002, 0.005, 0.01, 0.02):
            r = timed(op, blurred_grey, sharp_grey, tv_weight=lam)
            res["tv_weight"][lam] = r
            print(f"[grey] tv_weight {lam}: {r['psnr']:.2f} dB in {r['time_s']:.2f} s")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(res, fh, indent=2)


if __name__ == "__main__":
    main()
