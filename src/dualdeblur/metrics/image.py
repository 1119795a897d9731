"""Full-reference image metrics: PSNR and SSIM, and the checks every metric shares.

Images are float in [0, 1] (``data_range = 1``), ``(H, W)`` grey or ``(H, W, 3)``
colour; ``border`` pixels are cropped from every side first (the replicated
image border of a blur model is not part of the scene).

Conventions: every metric takes ``(estimate, reference)`` in that order.
"""

from __future__ import annotations

import math

import numpy as np
from skimage.metrics import structural_similarity

__all__ = ["psnr", "ssim"]


def _crop(a, border: int):
    """``a`` without ``border`` pixels on every side of its first two axes."""
    return a[border:-border, border:-border] if border else a


def _pair(estimate, reference, border: int):
    """``estimate`` and ``reference`` as float64 arrays of one shape, ``border`` cropped.

    Parameters
    ----------
    estimate, reference : (H, W) or (H, W, C) array_like
    border : int, pixels
        Cropped from every side; ``0 <= 2 border < min(H, W)``.

    Returns
    -------
    e, r : (H - 2 border, W - 2 border[, C]) float64 ndarrays

    Raises
    ------
    ValueError
        Unequal shapes, a negative border, or a border that leaves nothing.
    """
    e = np.asarray(estimate, np.float64)
    r = np.asarray(reference, np.float64)
    if e.shape != r.shape:
        raise ValueError(f"metric needs equal shapes, got {e.shape} and {r.shape}")
    b = int(border)
    if b < 0:
        raise ValueError(f"border must be >= 0 pixels, got {b}")
    if b and 2 * b >= min(e.shape[:2]):
        raise ValueError(f"border {b} leaves nothing of a {e.shape[1]}x{e.shape[0]} image")
    return _crop(e, b), _crop(r, b)


def psnr(estimate, reference, *, data_range: float = 1.0, border: int = 0) -> float:
    """Peak signal-to-noise ratio.

    Parameters
    ----------
    estimate, reference : (H, W) or (H, W, C) float array_like, [0, data_range]
    data_range : float
        The peak value (1 for [0, 1] images).
    border : int, pixels
        Cropped from every side first.

    Returns
    -------
    float, dB
        ``10 log10(data_range^2 / MSE)`` with the MSE over all pixels and channels;
        ``inf`` for identical images.

    Raises
    ------
    ValueError
        Unequal shapes, a negative border, or a border that leaves nothing.
    """
    e, r = _pair(estimate, reference, border)
    mse = float(np.mean((e - r) ** 2))
    return float("inf") if mse == 0 else 10.0 * math.log10(data_range**2 / mse)


def ssim(estimate, reference, *, data_range: float = 1.0, border: int = 0) -> float:
    """Structural similarity (Wang et al. 2004), Gaussian-weighted.

    Parameters
    ----------
    estimate, reference : (H, W) or (H, W, 3) float array_like, [0, data_range]
        A colour image's SSIM is the mean of its channels'.
    data_range : float
        The peak value (1 for [0, 1] images).
    border : int, pixels
        Cropped from every side first.

    Returns
    -------
    float
        SSIM, dimensionless, <= 1; 1 for identical images.

    Raises
    ------
    ValueError
        Unequal shapes, a negative border, or a border that leaves nothing.

    Notes
    -----
    scikit-image's ``structural_similarity`` with the settings of Wang et al.: an
    11-tap Gaussian window of sigma 1.5 px and population (not sample) covariances.
    """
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
