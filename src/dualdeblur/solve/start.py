"""Start of the alternation from a uniform blind estimate (our addition to DL-BMD).

The paper starts DL-BMD from shock-filtered blurred images and a delta MDF at
the identity pose (S2f). From there the alternation climbs to a compact MDF
that finds the dwell of the hand shake and misses its tail (docs/mdf.md,
"Blind behaviour"). The uniform L0 method of Pan et al. (2014,
:mod:`dualdeblur.baselines.l0_uniform`) estimates a single kernel per image
with a far better-behaved alternation, in a second per image. Its kernel is
what the centre of the image sees; :func:`kernel_to_mdf` turns it into the
MDF over pan and tilt that has that kernel as its PSF at the image centre,
and :func:`uniform_start` gives the pipeline a start from it: the L0 latent
image and that MDF. The dual-lens steps then refine both: depth-dependent and
spatially varying blur, the roll, the two lenses' shared motion.

The kernel is centred on its centroid (as the L0 method does at every
scale), so the MDF it gives has its mean at the identity pose: blind
estimates are defined up to a global pose, and the latent images come out at
the blur's mean pose rather than at the trajectory's start (score them after
alignment, :func:`dualdeblur.metrics.psnr_aligned`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import cv2
import numpy as np

from ..geometry import map_pixels
from ..poses import PoseGrid, splat_to_grid

__all__ = ["UniformStart", "kernel_to_mdf", "pan_tilt_jacobian", "uniform_start"]

#: The uniform estimate runs on a copy no larger than this many pixels on the
#: longer side (speed: the kernel is a start, refined at every scale).
START_MAX_SIDE = 512


def pan_tilt_jacobian(lens, depth: float = math.inf, cor=None, eps: float = 1e-4) -> np.ndarray:
    """(2, 2) image motion of the centre pixel per radian of tilt (x) and pan (y).

    Parameters
    ----------
    lens : Lens
    depth : float, metres (``inf`` allowed): depth of the centre pixel
    cor : (3,) metres, the COR in this lens's frame (:func:`dualdeblur.geometry.lens_cor`)
    eps : float, radians, the finite-difference step

    Returns
    -------
    (2, 2) float64: column ``j`` is ``d(x, y) / d(pose_j)`` for ``j`` in (tilt, pan).
    """
    c = np.array([[lens.principal_point[0], lens.principal_point[1]]], np.float64)
    poses = np.array([[eps, 0, 0], [-eps, 0, 0], [0, eps, 0], [0, -eps, 0]], np.float64)
    d = map_pixels(c, float(depth), poses, lens.K, cor)[:, 0, :]  # (4, 2)
    return np.stack([(d[0] - d[1]) / (2 * eps), (d[2] - d[3]) / (2 * eps)], axis=1)


def kernel_to_mdf(
    kernel, lens, grid: PoseGrid, *, depth: float = math.inf, cor=None
) -> np.ndarray:
    """The MDF over pan and tilt whose PSF at the image centre is ``kernel``.

    Each kernel pixel at offset ``u`` (pixels, from the kernel's centre) is the
    pose ``(tilt, pan) = J^-1 u`` with no roll (``J`` from
    :func:`pan_tilt_jacobian`), splatted trilinearly onto the grid.

    Parameters
    ----------
    kernel : (k, k) float array, non-negative, convolution convention of
        :mod:`dualdeblur.baselines.l0_uniform` (``kernel[k//2 + dy, k//2 + dx]``
        is the share of a point imaged at offset ``(dx, dy)``)
    lens : Lens at the kernel's image scale
    grid : PoseGrid
    depth : float, metres, depth of the centre pixel
    cor : (3,) metres, COR in this lens's frame

    Returns
    -------
    (N,) float64 MDF on ``grid``, sum 1 (the delta if no kernel weight falls
    on the grid).
    """
    k = np.asarray(kernel, np.float64)
    if k.ndim != 2 or k.shape[0] != k.shape[1] or k.shape[0] % 2 == 0:
        raise ValueError(f"kernel must be (k, k) with k odd, got shape {k.shape}")
    if not np.all(np.isfinite(k)) or np.any(k < 0) or k.sum() <= 0:
        raise ValueError("kernel must be finite, non-negative and not all zero")
    r = k.shape[0] // 2
    dy, dx = np.nonzero(k > 0)
    w = k[dy, dx]
    u = np.stack([dx - r, dy - r], axis=1).astype(np.float64)  # (M, 2) pixels
    jac = pan_tilt_jacobian(lens, depth, cor)
    tp = np.linalg.solve(jac, u.T).T  # (M, 2): tilt, pan
    poses = np.column_stack([tp, np.zeros(len(tp))])
    out = splat_to_grid(poses, w, grid)
    s = out.sum()
    return out / s if s > 0 else grid.delta()


@dataclass(frozen=True)
class UniformStart:
    """A start for one lens: the uniform estimate's latent image and kernel."""

    latent: np.ndarray  # (H, W) float32 grey, full size, in [0, 1]
    kernel: np.ndarray  # (k, k) float64 at scale `kernel_scale`
    kernel_scale: float  # image scale the kernel was estimated at (1 = full size)
    seconds: float


def uniform_start(grey, kernel_size_px: float, *, max_side: int = START_MAX_SIDE) -> UniformStart:
    """Run the L0 uniform blind estimate on a (downscaled) grey image.

    Parameters
    ----------
    grey : (H, W) float32 in [0, 1], the blurred image
    kernel_size_px : float, the largest blur on this lens at full size (pixels)
    max_side : int, the estimate runs on a copy at most this long

    Returns
    -------
    UniformStart
    """
    from ..baselines.l0_uniform import l0_blind_deblur

    t0 = time.perf_counter()
    img = np.asarray(grey, np.float32)
    h, w = img.shape
    s = min(1.0, max_side / max(h, w))
    small = (
        img
        if s == 1.0
        else cv2.resize(img, (round(w * s), round(h * s)), interpolation=cv2.INTER_AREA)
    )
    ks = max(3, int(math.ceil(kernel_size_px * s)) | 1)
    ks = min(ks, (min(small.shape) - 2) | 1)
    res = l0_blind_deblur(np.clip(small, 0, 1), ks)
    latent = res.image
    if latent.shape != img.shape:
        latent = cv2.resize(latent, (w, h), interpolation=cv2.INTER_LINEAR)
    return UniformStart(
        np.clip(latent, 0, 1).astype(np.float32),
        res.kernel,
        float(small.shape[1] / w),
        time.perf_counter() - t0,
    )
