"""The final latent step: hyper-Laplacian prior against TV, and the IRLS reference.

Default mode, the non-blind oracle of the spatially varying blur: a bundled
scene simulated as narrow-wide (``make_capture``, ``--seeds``, ``--size``,
``--blur-px``; enlarged when the view needs it). Each lens's blurred view
(grey and/or RGB) is deblurred with the true depth, poses and MDF through
the pipeline's operator (``WarpAdjoint``: exact blur, fast adjoint; ``--exact``
uses the exact adjoint instead; ``--trajectory`` takes the simulator's own
trajectory samples as the poses instead of the MDF gridded on the pose
lattice, so the oracle's model is the simulator's exactly) by

* ``tv20``: ``tv_deblur(op, b, tv_weight=TV_WEIGHT, max_iter=20)`` (the
  harness oracle's call);
* ``tv-conv``: ``tv_deblur`` converged (100 ADMM x 4 preconditioned CG);
* ``hl w=.. p=..``: ``hyper_laplacian_deblur`` (Fourier-preconditioned, its
  default continuation and stopping rule) over the ``--weights`` x
  ``--exponents`` grid.

``--uniform``: real textures under a uniform camera-shake kernel. A crop of
each scene's sharp image (``--size``, plus the kernel's half-size on every
side) is blurred by one kernel, the PSF at the image centre of the seed's
simulated shake on the narrow lens with the COR at the camera centre, and
only the "valid" part is kept, plus noise of sigma 1/255 (seeded). Every
method sees the same boundary model (``ValidConvolution``): ``irls``
(``irls_deconvolve``, Levin et al. 2007), ``hl`` and ``tv20`` / ``tv-conv``
on the enlarged domain.

Prints PSNR (8-pixel border excluded, output clipped to [0, 1]) against the
sharp image, the time, and for ``hl`` the L-steps / CG iterations / L-steps
that hit ``inner_iter``; then the mean PSNR of each method over all cases.

Usage::

    python benchmarks/bench_final.py [--scenes motorcycle,layers-coffee]
        [--seeds 0,1] [--size 370x250] [--blur-px 15] [--lenses narrow,wide]
        [--colour grey,rgb] [--weights 1e-3,2e-3,5e-3] [--exponents 0.5,0.67,0.8]
        [--beta-start B] [--beta-max B] [--inner-iter N] [--cg-iter N] [--tol T]
        [--no-tv] [--exact] [--trajectory] [--noise SIGMA] [--uniform [--no-irls]]
"""

from __future__ import annotations

import argparse
import functools
import time
from collections import defaultdict

import numpy as np

from dualdeblur.baselines.irls import ValidConvolution, irls_deconvolve
from dualdeblur.bench import make_capture
from dualdeblur.blur import LensBlur, WarpAdjoint
from dualdeblur.colour import grey
from dualdeblur.data import load_scene
from dualdeblur.solve.latent import TV_WEIGHT, fourier_preconditioner, tv_deblur
from dualdeblur.solve.natural import HL_EXPONENT, HL_WEIGHT, hyper_laplacian_deblur


def psnr(x, sharp) -> float:
    e = np.clip(x, 0, 1)[8:-8, 8:-8] - sharp[8:-8, 8:-8]
    return float(10 * np.log10(1.0 / np.mean(e**2)))


def _floats(text: str) -> list[float]:
    return [float(v) for v in text.split(",") if v]


def run_methods(op, blurred, sharp, args, *, crop=lambda x: x, x0=None, label="", table=None):
    """Every method on one case; prints a line each and adds PSNRs to `table`."""
    pre = functools.partial(fourier_preconditioner, op)
    results = []

    def record(name, fn, crop=crop):
        t0 = time.perf_counter()
        out, extra = fn()
        seconds = time.perf_counter() - t0
        value = psnr(crop(out), sharp)
        table[name].append(value)
        results.append((name, value))
        print(f"  {label} {name:16s} {value:6.2f} dB {seconds:6.1f} s {extra}", flush=True)

    if not args.no_tv:
        tv20 = functools.partial(tv_deblur, tv_weight=TV_WEIGHT, max_iter=20)
        record("tv20", lambda: (tv20(op, blurred, x0=x0), ""))
        record(
            "tv-conv",
            lambda: (
                tv_deblur(op, blurred, x0=x0, max_iter=100, cg_iter=4, preconditioner=pre),
                "",
            ),
        )
    if args.irls is not None:
        record("irls", lambda: (args.irls(), ""), crop=lambda x: x)  # returns the interior
    for w in args.weights:
        for p in args.exponents:
            stats = {"steps": 0, "cg": 0, "capped": 0}

            def count(k, x, info, stats=stats):
                stats["steps"] += 1
                stats["cg"] += info["cg_iterations"]
                stats["capped"] += info["inner"] == args.inner_iter and (
                    info["relative_change"] > args.tol
                )

            def hl(w=w, p=p, count=count, stats=stats):
                out = hyper_laplacian_deblur(
                    op,
                    blurred,
                    weight=w,
                    exponent=p,
                    x0=x0,
                    preconditioner=pre,
                    callback=count,
                    **args.hl_kwargs,
                )
                return out, f"{stats['steps']} L-steps, {stats['cg']} CG, {stats['capped']} capped"

            record(f"hl w={w:g} p={p:g}", hl)
    return results


def oracle(args, table) -> None:
    for scene in args.scenes:
        for seed in args.seeds:
            cap = make_capture(
                load_scene(scene),
                seed=seed,
                size=args.size,
                blur_px=args.blur_px,
                enlarge=True,
                noise=args.noise,
            )
            t = cap.truth
            for k in args.lenses:
                if args.trajectory:  # the simulator's own poses: no gridding error
                    poses, weights = t.trajectory.poses_in(cap.rig.lens(k).exposure)
                else:
                    poses, weights = t.poses, getattr(t, f"mdf_{k}")
                exact = LensBlur.from_rig(cap.rig, k, getattr(t, f"depth_{k}"), poses, weights)
                op = exact if args.exact else WarpAdjoint(exact)
                for colour in args.colour:
                    conv = grey if colour == "grey" else (lambda a: a)
                    blurred, sharp = conv(getattr(cap, k)), conv(getattr(t, k))
                    label = f"{scene} s{seed} {args.blur_px:g}px {k} {colour}"
                    table["blurred"].append(psnr(blurred, sharp))
                    print(f"{label}: blurred {psnr(blurred, sharp):.2f} dB", flush=True)
                    run_methods(op, blurred, sharp, args, label="", table=table)
                exact.release()


def shake_kernel(seed: int, size, blur_px: float) -> np.ndarray:
    """PSF at the image centre of the seed's shake, narrow lens, COR at the camera."""
    cap = make_capture(load_scene("motorcycle"), seed=seed, size=size, blur_px=blur_px)
    lens = cap.rig.lens("narrow")
    h, w = lens.height, lens.width
    op = LensBlur(lens, np.ones((h, w), np.float32), cap.truth.poses, cap.truth.mdf_narrow)
    radius = int(np.ceil(op.reach())) + 1
    k = op.psf([[w // 2, h // 2]], radius)[0].astype(np.float64)
    nz = np.nonzero(k)  # trim to the support, keeping the centre
    r = int(max(np.max(np.abs(nz[0] - radius)), np.max(np.abs(nz[1] - radius))))
    k = k[radius - r : radius + r + 1, radius - r : radius + r + 1]
    return k / k.sum()


def uniform(args, table) -> None:
    w, h = args.size
    for seed in args.seeds:
        kernel = shake_kernel(seed, args.size, args.blur_px)
        r = kernel.shape[0] // 2
        for scene in args.scenes:
            img = load_scene(scene).image
            rng = np.random.default_rng(seed)
            y0 = (img.shape[0] - h - 2 * r) // 2
            x0 = (img.shape[1] - w - 2 * r) // 2
            crop = img[y0 : y0 + h + 2 * r, x0 : x0 + w + 2 * r].astype(np.float64)
            for colour in args.colour:
                latent = grey(crop) if colour == "grey" else crop
                op = ValidConvolution(kernel, (h, w))
                blurred = op.crop(op.forward(latent))
                blurred = blurred + rng.normal(0, 1 / 255, blurred.shape)
                sharp = op.crop(latent)
                label = f"{scene} s{seed} {args.blur_px:g}px k{kernel.shape[0]} {colour}"
                table["blurred"].append(psnr(blurred, sharp))
                print(f"{label}: blurred {psnr(blurred, sharp):.2f} dB", flush=True)
                b_ext = op.embed(blurred).astype(np.float32)
                if not args.no_irls:
                    args.irls = functools.partial(irls_deconvolve, blurred, kernel)
                run_methods(op, b_ext, sharp, args, crop=op.crop, table=table)
                args.irls = None


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--scenes", default="motorcycle,layers-coffee")
    p.add_argument("--seeds", default="0,1")
    p.add_argument("--size", default="370x250")
    p.add_argument("--blur-px", type=float, default=15.0)
    p.add_argument("--lenses", default="narrow,wide")
    p.add_argument("--colour", default="grey,rgb")
    p.add_argument("--weights", default=f"{HL_WEIGHT:g}")
    p.add_argument("--exponents", default=f"{HL_EXPONENT:g}")
    p.add_argument("--beta-start", type=float, default=None)
    p.add_argument("--beta-max", type=float, default=None)
    p.add_argument("--inner-iter", type=int, default=None)
    p.add_argument("--cg-iter", type=int, default=None)
    p.add_argument("--tol", type=float, default=None)
    p.add_argument("--no-tv", action="store_true")
    p.add_argument("--exact", action="store_true")
    p.add_argument(
        "--noise", type=float, default=None, help="capture noise, grey levels (default 1)"
    )
    p.add_argument(
        "--trajectory",
        action="store_true",
        help="oracle blur from the simulator's trajectory samples instead of the gridded MDF",
    )
    p.add_argument("--uniform", action="store_true")
    p.add_argument("--no-irls", action="store_true")
    args = p.parse_args(argv)
    args.size = tuple(int(v) for v in args.size.lower().split("x"))
    args.scenes = [s for s in args.scenes.split(",") if s]
    args.seeds = [int(v) for v in args.seeds.split(",") if v]
    args.lenses = [s for s in args.lenses.split(",") if s]
    args.colour = [s for s in args.colour.split(",") if s]
    args.weights, args.exponents = _floats(args.weights), _floats(args.exponents)
    defaults = hyper_laplacian_deblur.__kwdefaults__
    args.hl_kwargs = {
        key: val
        for key, val in (
            ("beta_start", args.beta_start),
            ("beta_max", args.beta_max),
            ("inner_iter", args.inner_iter),
            ("cg_iter", args.cg_iter),
            ("tol", args.tol),
        )
        if val is not None
    }
    args.inner_iter = args.hl_kwargs.get("inner_iter", defaults["inner_iter"])
    args.tol = args.hl_kwargs.get("tol", defaults["tol"])
    args.irls = None
    table: dict[str, list[float]] = defaultdict(list)
    t0 = time.perf_counter()
    (uniform if args.uniform else oracle)(args, table)
    print(f"mean over {len(table['blurred'])} cases ({time.perf_counter() - t0:.0f} s):")
    for name, values in table.items():
        print(f"  {name:16s} {np.mean(values):6.2f} dB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
