"""Why the truth does not reblur to the noise level: the pose lattice, and roll.

    python benchmarks/reblur_floor.py [--scene motorcycle] [--config narrow-wide] [--seed 0]

Simulates the capture of ``dualdeblur synth --scene S --config C --seed N``
(the demo's by default) and prints, per view, the RMS residual (grey levels
of 255, 8 px border) of the *true* sharp view blurred by
:class:`dualdeblur.blur.LensBlur` (true depth and COR) against the blurred
capture, with the motion given as

- the continuous trajectory's own poses (the simulator blurs exactly so: the
  residual is the capture's noise);
- the true MDF on the pose lattice the simulator writes (``truth/mdf_*.npy``,
  trilinear splatting; what ``dualdeblur evaluate`` reblurs as its floor);
- the trajectory splatted on lattices of 1/2 and 1/4 of that step;
- the continuous trajectory with its roll set to 0 (what a pan/tilt MDF,
  DL-BMD's default ``Settings.max_roll_px=0``, can represent at best).

A blend of the warps at two neighbouring lattice poses is not the warp at the
pose between them (bilinear interpolation is a low-pass filter), so a lattice
MDF leaves a residual above the noise even when it is the true motion.
"""

from __future__ import annotations

import argparse

import numpy as np

from dualdeblur.blur import LensBlur
from dualdeblur.data import load_scene
from dualdeblur.poses import PoseGrid, grid_steps, splat_to_grid
from dualdeblur.synth import simulate

BORDER = 8


def _lattice(poses, weights, step) -> tuple[np.ndarray, np.ndarray]:
    """Poses splatted (trilinear) on the lattice ``step`` around them: (poses, weights)."""
    lo = np.floor(poses.min(axis=0) / step).astype(np.int64) - 1
    hi = np.ceil(poses.max(axis=0) / step).astype(np.int64) + 1
    axes = [np.arange(a, b + 1) for a, b in zip(lo, hi, strict=True)]
    idx = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    grid = PoseGrid(step, idx)
    w = splat_to_grid(poses, weights, grid)
    keep = w > 0
    return grid.poses[keep], w[keep]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="motorcycle")
    ap.add_argument("--config", default="narrow-wide")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    scene = load_scene(args.scene)
    cap = simulate(scene.image, scene.depth, config=args.config, rng=args.seed, valid=scene.valid)
    truth, rig = cap.truth, cap.rig
    b = BORDER

    def rms(k, poses, weights) -> float:
        depth = getattr(truth, f"depth_{k}")
        op = LensBlur.from_rig(rig, k, depth, poses, weights, cache_maps=False)
        r = (op.forward(getattr(truth, k)) - getattr(cap, k)).astype(np.float64)
        return 255.0 * float(np.sqrt(np.mean(r[b:-b, b:-b] ** 2)))

    step = grid_steps(rig)
    print(
        f"{args.scene} {args.config} seed {args.seed}, {cap.narrow.shape[1]}x"
        f"{cap.narrow.shape[0]}; residual RMS / 255 of the truth reblurred, per view"
    )
    print("view | continuous | lattice (the truth's MDF) | lattice / 2 | lattice / 4 | no roll")
    for k in ("narrow", "wide"):
        poses, weights = truth.trajectory.poses_in(rig.lens(k).exposure)
        flat = poses.copy()
        flat[:, 2] = 0.0
        row = [
            rms(k, poses, weights),
            rms(k, truth.poses, getattr(truth, f"mdf_{k}")),
            rms(k, *_lattice(poses, weights, step / 2)),
            rms(k, *_lattice(poses, weights, step / 4)),
            rms(k, flat, weights),
        ]
        print(f"{k} | " + " | ".join(f"{v:.2f}" for v in row), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
