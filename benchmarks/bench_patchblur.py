"""The efficient filter flow (``dualdeblur.patchblur.PatchBlur``) against the exact blur.

For the true blur of simulated captures (motorcycle, narrow-wide, seed 0; the
bundled scene enlarged for large views, ``make_capture(..., enlarge=True)``)
it prints, per lens, patch grid (stride, ramp) and layer step: the number of
depth layers, the kernel radius, the PSNR of the patch-wise blur of the sharp
view against the exact operator's (``LensBlur.forward``; peak 1), the time of
one forward and one adjoint (the second call of each, median of
``--repeat``), and the exact operator's forward (cached maps) and fast
adjoint (``adjoint_warp``) for comparison.

Usage::

    python benchmarks/bench_patchblur.py [--size 370x250 1280x720] [--repeat 3]
        [--grids 48:48 96:32 192:32] [--layer-steps 0.5 1 2] [--blur-px PX]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from dualdeblur.bench import make_capture
from dualdeblur.blur import LensBlur
from dualdeblur.colour import grey
from dualdeblur.data import load_scene
from dualdeblur.patchblur import PatchBlur


def _size(text: str) -> tuple[int, int]:
    w, h = (int(v) for v in text.lower().split("x"))
    return w, h


def _grid(text: str) -> tuple[int, int]:
    s, r = (int(v) for v in text.split(":"))
    return s, r


def _timed(fn, repeat: int) -> float:
    fn()  # the first call builds caches (maps, kernel spectra)
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--size", type=_size, nargs="+", default=[(370, 250), (1280, 720)])
    p.add_argument("--grids", type=_grid, nargs="+", default=[(48, 48), (96, 32), (192, 32)])
    p.add_argument("--layer-steps", type=float, nargs="+", default=[0.5, 1.0, 2.0])
    p.add_argument("--blur-px", type=float, default=None, help="default: the bench's for the size")
    p.add_argument("--repeat", type=int, default=3)
    args = p.parse_args(argv)
    scene = load_scene("motorcycle")
    for size in args.size:
        blur = args.blur_px if args.blur_px is not None else 15.0 * size[0] / 370
        cap = make_capture(scene, size=size, seed=0, blur_px=blur, enlarge=True)
        t = cap.truth
        print(f"== {size[0]}x{size[1]}, {blur:.1f} px blur")
        for k in ("narrow", "wide"):
            op = LensBlur.from_rig(
                cap.rig, k, getattr(t, f"depth_{k}"), t.poses, getattr(t, f"mdf_{k}")
            )
            img = grey(getattr(t, k))
            exact = op.forward(img)
            t_fwd = _timed(lambda op=op, img=img: op.forward(img), args.repeat)
            t_adj = _timed(lambda op=op, img=img: op.adjoint_warp(img), args.repeat)
            print(
                f"{k}: {len(op.active)} poses, exact forward {t_fwd * 1e3:.0f} ms, "
                f"fast adjoint {t_adj * 1e3:.0f} ms"
            )
            print("  stride ramp step | layers radius fft | PSNR dB | forward ms adjoint ms")
            for stride, ramp in args.grids:
                for step in args.layer_steps:
                    pb = PatchBlur(op, stride=stride, ramp=ramp, layer_step_px=step)
                    err = pb.forward(img) - exact
                    psnr = 10 * np.log10(1.0 / max(float(np.mean(err**2)), 1e-20))
                    f = _timed(lambda pb=pb, img=img: pb.forward(img), args.repeat)
                    a = _timed(lambda pb=pb, img=img: pb.adjoint(img), args.repeat)
                    print(
                        f"  {stride:6d} {ramp:4d} {step:4.1f} | {pb.n_layers:6d} {pb.radius:6d} "
                        f"{pb.fft_size:3d} | {psnr:7.1f} | {f * 1e3:10.0f} {a * 1e3:10.0f}",
                        flush=True,
                    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
