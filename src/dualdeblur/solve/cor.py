"""COR step: the centre of rotation from both lenses (thesis Eq. 5.17).

::

    l_c = argmin  sum_{k in {n, w}} || g(B_k) - g( sum_p w_k(p) P_k(L_k, Z_k, l_c) ) ||^2

``g`` stacks the first- and second-order gradients (``d/dx, d/dy, d2/dx2,
d2/dy2, d2/dxdy``); the residual is kept only on pixels whose ``|g(B)|`` is
among the strongest of their spatial bin (thresholding per bin, so that every
region of the image constrains the COR). Solved with
``scipy.optimize.least_squares`` (trust-region-reflective, the counterpart of
MATLAB's ``lsqnonlin``), warm-started from the previous estimate, inside a
box (default +-1 m).

For speed the step may work on a downscaled copy of the current scale
(``max_pixels``): the COR is three global numbers, the poses and depths do not
depend on the image scale.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy.optimize import least_squares

from ..blur import LensBlur
from ..camera import LENSES
from ._bins import iter_bins

__all__ = [
    "COR_BOUND_M",
    "bin_mask",
    "estimate_cor",
    "gradient_features",
    "median_depth",
]

#: Box for the COR (metres, each axis): a hand-held camera turns about a point
#: within an arm's length.
COR_BOUND_M = 1.0


def gradient_features(image) -> np.ndarray:
    """(5, H, W) float32: ``gx, gy, gxx, gyy, gxy`` of a grey image (central differences)."""
    img = np.asarray(image, np.float32)
    gx = cv2.Sobel(img, cv2.CV_32F, 1, 0, ksize=1, scale=0.5, borderType=cv2.BORDER_REPLICATE)
    gy = cv2.Sobel(img, cv2.CV_32F, 0, 1, ksize=1, scale=0.5, borderType=cv2.BORDER_REPLICATE)
    gxx = cv2.Sobel(img, cv2.CV_32F, 2, 0, ksize=1, borderType=cv2.BORDER_REPLICATE)
    gyy = cv2.Sobel(img, cv2.CV_32F, 0, 2, ksize=1, borderType=cv2.BORDER_REPLICATE)
    gxy = cv2.Sobel(img, cv2.CV_32F, 1, 1, ksize=3, scale=0.125, borderType=cv2.BORDER_REPLICATE)
    return np.stack([gx, gy, gxx, gyy, gxy])


def bin_mask(features, *, bins=(8, 8), fraction: float = 0.25, border: int = 0) -> np.ndarray:
    """Pixels whose feature magnitude is in the top ``fraction`` of their spatial bin.

    Parameters
    ----------
    features : (F, H, W)
    bins : (nx, ny)
    fraction : float in (0, 1]
    border : int, pixels ignored at the image border

    Returns
    -------
    (H, W) bool
    """
    if not 0 < fraction <= 1:
        raise ValueError(f"fraction must be in (0, 1], got {fraction}")
    mag = np.sqrt(np.sum(np.asarray(features, np.float64) ** 2, axis=0))
    mask = np.zeros(mag.shape, bool)
    for rows, cols in iter_bins(*mag.shape, bins=bins, border=border):
        cell = mag[rows, cols]
        thr = np.quantile(cell, 1.0 - fraction)
        mask[rows, cols] = (cell >= thr) & (cell > 0)
    return mask


def median_depth(depth) -> float:
    """Median of the finite values of a depth map (metres; ``inf`` if there are none)."""
    z = np.asarray(depth, np.float64)
    z = z[np.isfinite(z)]
    return float(np.median(z)) if z.size else float("inf")


def _downscale(rig, images, depths, max_pixels):
    h, w = rig.narrow.shape
    n = max(h * w, rig.wide.height * rig.wide.width)
    if max_pixels is None or n <= max_pixels:
        return rig, images, depths
    f = float(np.sqrt(max_pixels / n))
    rig2 = rig.scaled(f)
    imgs, deps = {}, {}
    for k in images:
        lens = rig2.lens(k)
        imgs[k] = {
            key: cv2.resize(v, (lens.width, lens.height), interpolation=cv2.INTER_AREA)
            for key, v in images[k].items()
        }
        deps[k] = cv2.resize(depths[k], (lens.width, lens.height), interpolation=cv2.INTER_NEAREST)
    return rig2, imgs, deps


def estimate_cor(
    rig,
    latents: dict,
    blurred: dict,
    depths: dict,
    poses,
    mdfs: dict,
    cor0=None,
    *,
    bound: float = COR_BOUND_M,
    fraction: float = 0.25,
    bins=(8, 8),
    border: int = 4,
    max_pixels: int | None = 60000,
    max_nfev: int = 30,
) -> tuple[np.ndarray, dict]:
    """Estimate the centre of rotation (metres, wide frame) from both lenses.

    Parameters
    ----------
    rig : Rig
        Rig at the current scale (its ``cor`` is the default start).
    latents, blurred : {"narrow", "wide": (H, W) float32 grey}
    depths : {"narrow", "wide": (H, W) float32 metres}
    poses : (N, 3) rotation vectors of the pose grid
    mdfs : {"narrow", "wide": (N,) MDFs}
    cor0 : (3,) start; default ``rig.cor``
    bound : float, metres; the COR is kept in ``[-bound, bound]^3``
    fraction, bins, border : per-bin thresholding of ``|g(B)|`` (:func:`bin_mask`)
    max_pixels : int, downscale the images for this step above this many pixels
    max_nfev : int, cap on residual evaluations (each one reblurs both images)

    Returns
    -------
    cor : (3,) float64
    info : dict (cost at start and end, evaluations, status)
    """
    cor0 = np.asarray(rig.cor if cor0 is None else cor0, np.float64).reshape(3)
    cor0 = np.clip(cor0, -bound * 0.999, bound * 0.999)
    images = {k: {"latent": latents[k], "blurred": blurred[k]} for k in LENSES}
    rig_s, images, deps = _downscale(rig, images, depths, max_pixels)
    poses = np.asarray(poses, np.float64)
    data = {}
    for k in LENSES:
        w = np.asarray(mdfs[k], np.float64)
        act = w > 0
        gb = gradient_features(images[k]["blurred"])
        mask = bin_mask(gb, bins=bins, fraction=fraction, border=border)
        data[k] = (poses[act], w[act], gb[:, mask], mask, deps[k], images[k]["latent"])

    def residual(c):
        out = []
        r = rig_s.with_cor(c)
        for k in LENSES:
            p, w, gbm, mask, dep, lat = data[k]
            op = LensBlur.from_rig(r, k, dep, p, w, cache_maps=False)
            g = gradient_features(op.forward(lat))
            out.append((g[:, mask] - gbm).ravel())
        return np.concatenate(out).astype(np.float64)

    r0 = residual(cor0)
    sol = least_squares(
        residual,
        cor0,
        method="trf",
        bounds=(-bound, bound),
        x_scale=0.1,
        diff_step=5e-3,
        max_nfev=max_nfev,
    )
    return sol.x.copy(), {
        "cost_start": float(0.5 * r0 @ r0),
        "cost": float(sol.cost),
        "nfev": int(sol.nfev),
        "status": int(sol.status),
        "n_residuals": int(r0.size),
        "image_size": rig_s.narrow.shape,
    }
