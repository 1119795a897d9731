"""Blind deblurring of real stereo pairs blurred by one camera shake: DL-BMD against uniform L0.

Pairs (``--pairs``):

* ``motorcycle``: the bundled Middlebury pair (``skimage.data.stereo_motorcycle``,
  both views real), left view as the narrow lens and right as the wide one
  of a narrow-narrow rig with the Middlebury calibration (focal 994.978 px,
  baseline 0.193 m, principal points ``doffs`` apart), area-resized to ``--size``;
* ``astronaut``, ``coffee``, ``chelsea``, ``rocket``: real photos
  (``skimage.data``) as a fronto-parallel plane at 2 m seen by that rig
  (the right view rendered from the left with the plane's disparity).

Blur: one shake trajectory (``shake_trajectory``, seed ``--seed``) scaled to
``--blur-px`` on the left lens and centred on its mean pose (the output
pose, docs/model.md), its PSF at the image centre (COR 0, depth infinite)
convolved with both views (replicated border); Gaussian noise sigma 1/255.
Both images are then quantised to 8 bits.

Methods: DL-BMD (``dualdeblur.pipeline.deblur``, the default settings,
grid ``2 x --blur-px``, COR starting at 0, the true rig) and the uniform L0
baseline on each view alone (``l0_blind_deblur``, kernel side
``2 x blur + 1``, odd). Scores: grey PSNR of the left view (8 px border),
as written and after the best translation (``psnr_aligned``), the time, and
the left view's depth RMSE against the truth (Middlebury's disparity, or
the plane) of the depth step on the sharp pair, on the blurred pair and of
DL-BMD's result.

Usage::

    python benchmarks/bench_real_pairs.py [--pairs motorcycle,astronaut,coffee]
        [--size 370x250] [--blur-px 15] [--seed 0]
"""

from __future__ import annotations

import argparse
import math
import time

import cv2
import numpy as np
from scipy import ndimage
from skimage import data as skdata

from dualdeblur.baselines import l0_blind_deblur
from dualdeblur.blur import LensBlur
from dualdeblur.camera import Lens, Rig
from dualdeblur.colour import grey
from dualdeblur.data import MOTORCYCLE_CALIBRATION, depth_from_disparity
from dualdeblur.metrics import psnr, psnr_aligned
from dualdeblur.pipeline import Settings, deblur
from dualdeblur.solve.depth import estimate_depth
from dualdeblur.synth import render_view
from dualdeblur.trajectory import scale_to_blur, shake_trajectory

PHOTOS = ("astronaut", "coffee", "chelsea", "rocket")
EXPOSURE = (0.0, 0.05)
PLANE_DEPTH_M = 2.0
BORDER = 8


def _float(img) -> np.ndarray:
    img = np.asarray(img)
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    return (img[..., :3].astype(np.float32) / 255.0).clip(0, 1)


def _fit(img: np.ndarray, w: int, h: int) -> np.ndarray:
    """Centre-crop to the aspect of ``w x h``, then area-resize."""
    H, W = img.shape[:2]
    if W / H > w / h:
        cw = int(round(H * w / h))
        x0 = (W - cw) // 2
        img = img[:, x0 : x0 + cw]
    else:
        ch = int(round(W * h / w))
        y0 = (H - ch) // 2
        img = img[y0 : y0 + ch]
    return cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)


def _rig(w: int, h: int, scale: float) -> Rig:
    cal = MOTORCYCLE_CALIBRATION
    f = cal["focal_px"] * scale
    cx, cy = cal["principal_point_x_px"] * scale, cal["principal_point_y_px"] * scale
    left = Lens(w, h, f, principal_point=(cx, cy), exposure=EXPOSURE, name="narrow")
    right = Lens(
        w, h, f, principal_point=(cx + cal["doffs_px"] * scale, cy), exposure=EXPOSURE, name="wide"
    )
    # the narrow (left) frame is the wide (right) frame + baseline
    return Rig(left, right, baseline=np.array([cal["baseline_m"], 0.0, 0.0]), cor=np.zeros(3))


def make_pair(name: str, size: tuple[int, int]):
    """Sharp left / right views (float32 RGB), the rig and the left view's true depth.

    The depth is (H, W) float32 metres, NaN where Middlebury has no disparity.
    """
    w, h = size
    if name == "motorcycle":
        left, right, disp = skdata.stereo_motorcycle()
        scale = w / left.shape[1]
        cal = MOTORCYCLE_CALIBRATION
        z = depth_from_disparity(disp, cal["focal_px"], cal["baseline_m"], cal["doffs_px"])
        z = cv2.resize(z.astype(np.float32), (w, h), interpolation=cv2.INTER_NEAREST)
        left = cv2.resize(_float(left), (w, h), interpolation=cv2.INTER_AREA)
        right = cv2.resize(_float(right), (w, h), interpolation=cv2.INTER_AREA)
        return left, right, _rig(w, h, scale), z
    img = _fit(_float(getattr(skdata, name)()), w, h)
    rig = _rig(w, h, w / 741.0)
    depth = np.full((h, w), PLANE_DEPTH_M, np.float64)
    # the left view is the source (its own lens, baseline 0), the right one rendered
    right, _, _ = render_view(img, depth, rig.narrow.K, rig.wide, -rig.baseline)
    return img, right.astype(np.float32), rig, depth.astype(np.float32)


def shake_kernel(rig: Rig, blur_px: float, seed: int) -> np.ndarray:
    """The centre PSF of one hand shake on the left lens, centred on its mean pose."""
    lens = rig.narrow
    traj = shake_trajectory(EXPOSURE[1] - EXPOSURE[0], rng=seed)
    traj = scale_to_blur(traj, EXPOSURE, lens, blur_px).centred(EXPOSURE)
    poses, weights = traj.poses_in(EXPOSURE)
    op = LensBlur(lens, np.full(lens.shape, np.inf, np.float32), poses, weights, np.zeros(3))
    r = int(math.ceil(blur_px)) + 2
    centre = np.array([[lens.width // 2, lens.height // 2]])
    k = op.psf(centre, r)[0].astype(np.float64)
    return k / k.sum()


def blur(img: np.ndarray, kernel: np.ndarray, rng) -> np.ndarray:
    out = np.stack(
        [ndimage.convolve(img[..., c], kernel, mode="nearest") for c in range(3)], axis=-1
    )
    out = out + rng.normal(0.0, 1.0 / 255.0, out.shape)
    return (np.round(out.clip(0, 1) * 255.0) / 255.0).astype(np.float32)


def _scores(est, sharp) -> tuple[float, float]:
    e, s = grey(est)[BORDER:-BORDER, BORDER:-BORDER], grey(sharp)[BORDER:-BORDER, BORDER:-BORDER]
    return psnr(e, s), psnr_aligned(e, s)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--pairs", default="motorcycle,astronaut,coffee")
    p.add_argument("--size", default="370x250")
    p.add_argument("--blur-px", type=float, default=15.0)
    p.add_argument("--seed", type=int, nargs="+", default=[0])
    args = p.parse_args(argv)
    size = tuple(int(v) for v in args.size.lower().split("x"))
    ks = 2 * int(round(args.blur_px)) + 1
    rows = []
    for name in args.pairs.split(","):
        left, right, rig, truth_z = make_pair(name, size)
        for seed in args.seed:
            kernel = shake_kernel(rig, args.blur_px, seed)
            rng = np.random.default_rng(seed)
            bl, br = blur(left, kernel, rng), blur(right, kernel, rng)
            t = time.perf_counter()
            res = deblur(bl, br, rig, settings=Settings(max_blur_px=2 * args.blur_px, seed=seed))
            t_dl = time.perf_counter() - t
            t = time.perf_counter()
            l0 = l0_blind_deblur(bl, ks).image
            t_l0 = time.perf_counter() - t
            b, dl, lz = _scores(bl, left), _scores(res.narrow, left), _scores(l0, left)
            rows.append((b, dl, lz))
            z = {
                "sharp": estimate_depth(left, right, rig).narrow,
                "blurred": estimate_depth(bl, br, rig).narrow,
                "dl-bmd": res.depth_narrow,
            }
            ok = np.isfinite(truth_z)
            ok[:BORDER], ok[-BORDER:], ok[:, :BORDER], ok[:, -BORDER:] = False, False, False, False
            rmse = {k: float(np.sqrt(np.mean((v[ok] - truth_z[ok]) ** 2))) for k, v in z.items()}
            print(
                f"{name} seed {seed}: blurred {b[0]:.2f} (aligned {b[1]:.2f}); "
                f"DL-BMD {dl[0]:.2f} (aligned {dl[1]:.2f}) {t_dl:.1f} s; "
                f"L0 {lz[0]:.2f} (aligned {lz[1]:.2f}) {t_l0:.1f} s; "
                "depth RMSE (m) " + ", ".join(f"{k} {v:.3f}" for k, v in rmse.items()),
                flush=True,
            )
    m = np.mean(np.array(rows), axis=0)
    print(
        f"mean: blurred {m[0, 0]:.2f} / {m[0, 1]:.2f}, DL-BMD {m[1, 0]:.2f} / {m[1, 1]:.2f}, "
        f"L0 {m[2, 0]:.2f} / {m[2, 1]:.2f} (plain / aligned)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
