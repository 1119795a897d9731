"""Figures of the simulator: how blurred the captures are, how much the PSF depends on depth.

For every bundled scene and Table S1 configuration (default settings, seed 0):
PSNR of each blurred view against its sharp view; the blur extent on each lens;
how far the PSF at the image centre moves between the scene's nearest and
farthest depth (per pose, Eq. 4); and how well the gridded ground-truth MDF
reproduces the blur of the continuous trajectory (noise-free).

Usage::

    python benchmarks/synth_stats.py [--seed 0]
"""

from __future__ import annotations

import argparse

from dualdeblur.blur import LensBlur
from dualdeblur.data import SCENES, load_scene
from dualdeblur.report import depth_psf_difference
from dualdeblur.synth import CONFIGS, psnr, simulate


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    hdr = (
        f"{'scene':17s} {'config':13s} {'PSNR n':>7s} {'PSNR w':>7s} {'ext n':>6s} "
        f"{'ext w':>6s} {'dPSF n':>7s} {'dPSF w':>7s} {'grid n':>7s} {'grid w':>7s}"
    )
    print(hdr)
    print("-" * len(hdr))
    for name in SCENES:
        scene = load_scene(name)
        for config in CONFIGS:
            cap = simulate(scene.image, scene.depth, config=config, rng=args.seed)
            clean = simulate(scene.image, scene.depth, config=config, rng=args.seed, noise=0)
            t, row = cap.truth, []
            for which in ("narrow", "wide"):
                row.append(t.info[f"psnr_blurred_{which}"])
            for which in ("narrow", "wide"):
                row.append(t.info[f"extent_px_{which}"])
            for which in ("narrow", "wide"):
                z = getattr(t, f"depth_{which}")
                poses, w = t.trajectory.poses_in(cap.rig.lens(which).exposure)
                op = LensBlur.from_rig(cap.rig, which, z, poses, w, cache_maps=False)
                h, wd = z.shape
                d = depth_psf_difference(op, (wd // 2, h // 2), float(z.min()), float(z.max()))
                row.append(d["max_px"])
            for which in ("narrow", "wide"):
                op = LensBlur.from_rig(
                    clean.rig,
                    which,
                    getattr(t, f"depth_{which}"),
                    t.poses,
                    getattr(t, f"mdf_{which}"),
                )
                row.append(psnr(op.forward(getattr(t, which)), getattr(clean, which)))
            fmts = ["7.2f", "7.2f", "6.1f", "6.1f", "7.2f", "7.2f", "7.2f", "7.2f"]
            cells = " ".join(format(v, f) for v, f in zip(row, fmts, strict=True))
            print(f"{name:17s} {config:13s} {cells}")
    print("\nPSNR n/w: blurred vs sharp view (dB); ext: blur extent (px, Trajectory.extent_px);")
    print(
        "dPSF: largest per-pose shift of the centre PSF between nearest and farthest depth (px);"
    )
    print("grid: PSNR of the blur by the gridded truth MDF vs the continuous blur (dB, no noise).")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
