"""MDF step from the true sharp image: simplex constraint vs the paper's literal LASSO.

Motorcycle capture, 248x168 views, 10 px blur, seed 0; the grid is the full
pose grid at full scale. For each constraint: the MDF's mass before
normalisation and the PSNR of the sharp image reblurred with the (normalised)
estimate against the blurred image; the truth MDF's reblur PSNR for reference.

Usage::

    python benchmarks/bench_mdf.py
"""

from dualdeblur.blur import LensBlur
from dualdeblur.data import load_scene
from dualdeblur.metrics import psnr
from dualdeblur.poses import pose_grid, splat_to_grid
from dualdeblur.solve.mdf import estimate_mdf
from dualdeblur.synth import simulate


def main():
    scene = load_scene("motorcycle")
    cap = simulate(scene.image, scene.depth, rng=0, size=(248, 168), blur_px=10)
    t = cap.truth
    grid = pose_grid(cap.rig, 14, max_roll_px=3.5)
    wt = splat_to_grid(t.poses, t.mdf_narrow, grid)
    op = LensBlur.from_rig(cap.rig, "narrow", t.depth_narrow, grid.poses, wt)
    sharp, blurred = t.narrow.mean(2), cap.narrow.mean(2)
    print(
        f"{len(grid)} poses; truth MDF reblur PSNR "
        f"{psnr(op.forward(sharp), blurred, border=6):.2f} dB"
    )
    for cons in ("simplex", "lasso"):
        w, info = estimate_mdf(op, sharp, blurred, constraint=cons, border=4)
        print(
            f"{cons:8s}: mass before normalising {info['mass']:.3f}, reblur PSNR "
            f"{psnr(op.with_mdf(w).forward(sharp), blurred, border=6):.2f} dB"
        )


if __name__ == "__main__":
    main()
