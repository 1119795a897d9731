"""Quality metrics: PSNR and SSIM of images, RMSE of depth.

All image metrics take float images in [0, 1] (``data_range = 1``), ``(H, W)``
or ``(H, W, 3)``; ``border`` pixels are cropped from every side first (the
replicated image border of a blur model is not part of the scene).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["depth_rmse", "psnr", "ssim"]


def _pair(estimate, reference, border: int):
    e = np.asarray(estimate, np.float64)
    r = np.asarray(reference, np.float64)
    if e.shape != r.shape:
        raise ValueError(f"metric needs equal shapes, got {e.shape} and {r.shape}")
    if border:
        b = int(border)
        if 2 * b >= min(e.shape[:2]):
            raise ValueError(f"border {b} leaves nothing of a {e.shape[1]}x{e.shape[0]} image")
        e, r = e[b:-b, b:-b], r[b:-b, b:-b]
    return e, r


def psnr(estimate, reference, *, data_range: float = 1.0, border: int = 0) -> float:
    """Peak signal-to-noise ratio (dB): ``10 log10(range^2 / MSE)``."""
    e, r = _pair(estimate, reference, border)
    mse = float(np.mean((e - r) ** 2))
    return float("inf") if mse == 0 else 10.0 * math.log10(data_range**2 / mse)


def ssim(estimate, reference, *, data_range: float = 1.0, border: int = 0) -> float:
    """Structural similarity (scikit-image, Gaussian-weighted as in Wang et al. 2004)."""
    from skimage.metrics import structural_similarity

    e, r = _pair(estimate, reference, border)
    return float(
        structural_similarity(
            e,
            r,
            data_range=data_range,
            channel_axis=-1 if e.ndim == 3 else None,
            gaussian_weights=True,
            sigma=1.5,
            use_sample_covariance=False,
        )
    )


def depth_rmse(estimate, reference, *, mask=None, border: int = 0) -> float:
    """Root-mean-square depth error (metres) over ``mask`` (default: finite pixels)."""
    e, r = _pair(estimate, reference, border)
    ok = np.isfinite(e) & np.isfinite(r)
    if mask is not None:
        m = np.asarray(mask, bool)
        if border:
            m = m[border:-border, border:-border]
        ok &= m
    if not ok.any():
        raise ValueError("no pixel to compare depth on")
    return float(np.sqrt(np.mean((e[ok] - r[ok]) ** 2)))
