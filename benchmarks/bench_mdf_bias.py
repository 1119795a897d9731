"""Is the MDF step unbiased at the truth? Its output pose given the true sharp image.

The blind loop's fixed point can only be as unbiased as its MDF step. This
gives the step the *true* sharp left view of a real pair
(``benchmarks/bench_real_pairs.py``: one shake kernel, centred on its mean
pose, both views, 370x250, 15 px, noise 1/255, 8 bits) on a full pan/tilt
pose grid (no roll: the blur is one kernel), with no DL prior and no
clean-up, for each ``--keep`` share of the latent's gradients
(:func:`dualdeblur.solve.mdf.estimate_mdf`'s ``keep_gradients``; the
pipeline's default is ``Settings.keep_gradients``). It prints where the
written image would sit: the estimated kernel's centroid after it is
registered onto the true kernel (phase correlation, 1/20 px), minus the
true centroid, in pixels (row, column); 0 is an unbiased step. Also the
kernel's peak (the true one's is printed first).

``--dilate N`` grows the kept gradients' mask by ``N`` pixels (a wider edge
mask; 0 is the pipeline's). ``--bootstrap`` instead deblurs each pair
(DL-BMD, default settings), prints the written left view's offset from the
truth (the best translation, px) and the shift a parametric bootstrap
would correct by: the result's grey image reblurred by its own narrow MDF
(noise 1/255, 8 bits), the MDF step (default ``keep_gradients``) re-run on
it given that image, and the change of the MDF's centroid (the rotations
about x and y times the focal length, px).

Usage::

    python benchmarks/bench_mdf_bias.py [--pairs motorcycle,astronaut,coffee]
        [--seeds 0,1] [--keep 0.1,0.3,1] [--dilate 0]
    python benchmarks/bench_mdf_bias.py --bootstrap [--pairs ...] [--seeds 0,1]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from scipy import ndimage
from skimage.registration import phase_cross_correlation

from dualdeblur.blur import LensBlur
from dualdeblur.colour import grey
from dualdeblur.pipeline import Settings, deblur
from dualdeblur.poses import pose_grid
from dualdeblur.solve.mdf import estimate_mdf, image_gradients, nonneg_lasso_gram
from dualdeblur.solve.register import translation_shift

sys.path.insert(0, str(Path(__file__).parent))
from bench_real_pairs import blur, make_pair, shake_kernel  # noqa: E402

BLUR_PX = 15.0


def _centroid(k: np.ndarray) -> np.ndarray:
    r = (k.shape[0] - 1) / 2
    yy, xx = np.mgrid[: k.shape[0], : k.shape[1]]
    return np.array([(k * yy).sum() - r, (k * xx).sum() - r]) / k.sum()


def _dilated_fit(op, latent, blurred, keep: float, dilate: int) -> np.ndarray:
    """The MDF step (Tikhonov, no prior, no clean-up) with the edge mask grown by ``dilate`` px."""
    gl, gb = image_gradients(latent), image_gradients(blurred)
    mag = np.hypot(gl[..., 0], gl[..., 1])
    mask = ndimage.binary_dilation(mag >= np.quantile(mag, 1.0 - keep), iterations=dilate)
    gl = np.where(mask[..., None], gl, 0.0).astype(np.float32)
    rows = np.random.default_rng(0).choice(gl.shape[0] * gl.shape[1], 20000, replace=False)
    A = op.columns(gl, np.sort(rows)).reshape(len(rows) * 2, -1).astype(np.float64)
    b = gb.reshape(-1, 2)[np.sort(rows)].reshape(-1).astype(np.float64)
    C = A.T @ A
    C += 0.01 * np.trace(C) / len(C) * np.eye(len(C))
    w, _ = nonneg_lasso_gram(C, A.T @ b)
    return w / w.sum()


def bootstrap(name: str, seeds) -> None:
    left, right, rig, _ = make_pair(name, (370, 250))
    lens = rig.narrow
    for seed in seeds:
        k = shake_kernel(rig, BLUR_PX, seed)
        rng = np.random.default_rng(seed)
        bl, br = blur(left, k, rng), blur(right, k, rng)
        res = deblur(bl, br, rig, settings=Settings(max_blur_px=2 * BLUR_PX, seed=seed))
        g = grey(res.narrow).astype(np.float32)
        off = translation_shift(g[8:-8, 8:-8], grey(left)[8:-8, 8:-8])
        op = LensBlur(lens, res.depth_narrow, res.poses, res.mdf_narrow, res.cor)
        reblurred = op.forward(g).reshape(g.shape) + rng.normal(0, 1 / 255, g.shape)
        reblurred = (np.round(reblurred.clip(0, 1) * 255) / 255).astype(np.float32)
        w, _ = estimate_mdf(op, g, reblurred, keep_gradients=Settings().keep_gradients, rng=0)
        d = (w - res.mdf_narrow) @ res.poses[:, :2] * lens.focal_px
        print(
            f"{name} seed {seed}: written image off by ({off[0]:+.2f}, {off[1]:+.2f}) px; "
            f"bootstrap centroid shift (about x, about y) x focal ({d[0]:+.2f}, {d[1]:+.2f}) px",
            flush=True,
        )


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--pairs", default="motorcycle,astronaut,coffee")
    p.add_argument("--seeds", default="0,1")
    p.add_argument("--keep", default="0.1,0.3,1")
    p.add_argument("--dilate", type=int, default=0)
    p.add_argument("--bootstrap", action="store_true")
    args = p.parse_args(argv)
    if args.bootstrap:
        for name in args.pairs.split(","):
            bootstrap(name, [int(s) for s in args.seeds.split(",")])
        return 0
    keeps = [float(v) for v in args.keep.split(",")]
    for name in args.pairs.split(","):
        left, right, rig, _ = make_pair(name, (370, 250))
        lens = rig.narrow
        inf = np.full(lens.shape, np.inf, np.float32)
        grid = pose_grid(rig, BLUR_PX + 3, max_roll_px=0)
        centre = np.array([[lens.width // 2, lens.height // 2]])
        op = LensBlur(lens, inf, grid.poses, grid.delta(), np.zeros(3))
        for seed in [int(s) for s in args.seeds.split(",")]:
            k = shake_kernel(rig, BLUR_PX, seed)
            r = (k.shape[0] - 1) // 2
            bl = blur(left, k, np.random.default_rng(seed))
            parts = [f"{name} seed {seed}: true peak {k.max():.3f}"]
            for keep in keeps:
                sharp, blurred = grey(left).astype(np.float32), grey(bl).astype(np.float32)
                if args.dilate:
                    w = _dilated_fit(op, sharp, blurred, keep, args.dilate)
                else:
                    w, _ = estimate_mdf(
                        op, sharp, blurred, keep_gradients=keep, threshold=0.0, rng=0
                    )
                ke = LensBlur(lens, inf, grid.poses, w, np.zeros(3)).psf(centre, r)[0]
                ke = ke.astype(np.float64) / ke.sum()
                reg = phase_cross_correlation(k, ke, upsample_factor=20, normalization=None)[0]
                off = _centroid(ke) + reg - _centroid(k)
                parts.append(
                    f"keep {keep:g}: offset ({off[0]:+.2f}, {off[1]:+.2f}) px, peak {ke.max():.3f}"
                )
            print("; ".join(parts), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
