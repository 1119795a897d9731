"""Time and accuracy of DL-BMD's MDF step given the true sharp images and depth.

Motorcycle capture, narrow-wide, 248x168 views, 10 px blur, seed 0. The
state is the full-size scale of the pipeline with the latent images the true
sharp (grey) views, the true depth and COR, and the true MDFs splatted on the
full pose grid (pan and tilt, ``max_blur_px = 14``) as the start, as a warm
start from a previous scale would be (the DL prior of each lens is then the
other's true MDF): one call of the MDF step
(:class:`dualdeblur.pipeline.MdfStep`: the Tikhonov fit of each lens with the
other as the DL prior, the support clean-up, the grid carried and centred).
Prints, per prior (the window prior, DL-BMD's default, and none), the median
time of ``--repeat`` calls, the poses kept and, per lens, the PSNR of the sharp
image reblurred with the estimate against the blurred image; the truth MDF's
reblur PSNR for reference. The step's centring moves the MDFs and the latent
images together by one pose, so the reblur PSNR, not the MDF itself, is compared.

Usage::

    python benchmarks/bench_mdf.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from dualdeblur.blur import LensBlur
from dualdeblur.camera import LENSES
from dualdeblur.colour import grey
from dualdeblur.data import load_scene
from dualdeblur.metrics import psnr
from dualdeblur.pipeline import MdfStep, Settings, State, no_prior, window_prior
from dualdeblur.poses import pose_grid, splat_to_grid
from dualdeblur.synth import simulate

SIZE, BLUR_PX, GRID_PX, BORDER = (248, 168), 10.0, 14.0, 6


def start_state(cap, settings: Settings) -> State:
    """The full-size state with the truth's sharp views, depth, COR and MDFs."""
    t = cap.truth
    grid = pose_grid(cap.rig, settings.max_blur_px, max_roll_px=0.0)
    blurred = {k: getattr(cap, k) for k in LENSES}
    return State(
        rig=cap.rig,
        scale_index=1,
        scale=1.0,
        blurred=blurred,
        blurred_grey={k: grey(v) for k, v in blurred.items()},
        bounds=grid,
        grid=grid,
        mdf={k: splat_to_grid(t.poses, getattr(t, f"mdf_{k}"), grid) for k in LENSES},
        latent={k: grey(getattr(t, k)) for k in LENSES},
        depth={k: getattr(t, f"depth_{k}") for k in LENSES},
        depth_wide_measured=np.ones(cap.rig.wide.shape, bool),
    )


def reblur_psnr(state: State, k: str, poses, mdf) -> float:
    """PSNR (dB) of lens ``k``'s sharp image blurred with ``(poses, mdf)`` against its input."""
    op = LensBlur.from_rig(state.rig, k, state.depth[k], poses, mdf)
    return psnr(op.forward(state.latent[k]), state.blurred_grey[k], border=BORDER)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="timed calls per prior (median)")
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error("--repeat must be >= 1")
    scene = load_scene("motorcycle")
    cap = simulate(scene.image, scene.depth, rng=0, size=SIZE, blur_px=BLUR_PX)
    settings = Settings(max_blur_px=GRID_PX)
    step_settings = settings.for_scale(1, cap.rig)
    t = cap.truth
    truth = {
        k: reblur_psnr(start_state(cap, settings), k, t.poses, getattr(t, f"mdf_{k}"))
        for k in LENSES
    }
    n_grid = len(start_state(cap, settings).grid)
    print(
        f"{SIZE[0]}x{SIZE[1]}, {BLUR_PX:g} px blur, {n_grid} poses on the start grid; truth MDF "
        "reblur PSNR " + ", ".join(f"{k} {v:.2f} dB" for k, v in truth.items())
    )
    for name, prior in (("window prior", window_prior), ("no prior", no_prior)):
        step = MdfStep(prior=prior)
        times = []
        for _ in range(args.repeat):
            state = start_state(cap, settings)
            t0 = time.perf_counter()
            step(state, step_settings)
            times.append(time.perf_counter() - t0)
        scores = {k: reblur_psnr(state, k, state.grid.poses, state.mdf[k]) for k in LENSES}
        print(
            f"{name:12s}: {statistics.median(times):.2f} s (median of {args.repeat}), "
            f"{len(state.grid)} poses kept; reblur PSNR "
            + ", ".join(f"{k} {v:.2f} dB" for k, v in scores.items())
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
