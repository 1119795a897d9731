"""Quality metrics of depth maps: RMSE, PSNR and the bad-pixel ratio.

:func:`depth_rmse` in metres, :func:`depth_psnr` normalised by the reference depth's range,
and :func:`bad_pixel_ratio`, the share of pixels with a large relative error. Definitions:
docs/metrics.md.

Depth maps are ``(H, W)`` float in metres; NaN or infinite pixels and pixels where ``mask`` is
False are left out (``mask`` has the uncropped shape); ``border`` pixels are cropped from
every side first. Conventions: every metric takes ``(estimate, reference)`` in that order.
"""

from __future__ import annotations

import math

import numpy as np

from .image import _crop, _pair

__all__ = ["BAD_PIXEL_THRESHOLD", "bad_pixel_ratio", "depth_psnr", "depth_rmse"]

#: Default relative-error threshold of :func:`bad_pixel_ratio`: a pixel is bad when its depth is
#: off by more than 5 % of the true depth.
BAD_PIXEL_THRESHOLD = 0.05


def _depth_pixels(estimate, reference, mask, border: int):
    """Estimated and reference depths (1-D) at the finite pixels of ``mask``, border cropped."""
    shape = np.shape(reference)
    e, r = _pair(estimate, reference, border)
    ok = np.isfinite(e) & np.isfinite(r)
    if mask is not None:
        m = np.asarray(mask)
        if m.shape != shape:
            raise ValueError(f"mask must have the depth maps' shape {shape}, got {m.shape}")
        ok &= _crop(m.astype(bool), int(border))
    if not ok.any():
        raise ValueError("no pixel to compare depth on (all masked out or not finite)")
    return e[ok], r[ok]


def depth_rmse(estimate, reference, *, mask=None, border: int = 0) -> float:
    """Root-mean-square depth error over the compared pixels.

    Parameters
    ----------
    estimate, reference : (H, W) float ndarray, metres
        Estimated and true depth; NaN or infinite pixels are left out.
    mask : (H, W) bool ndarray, optional
        Pixels to compare (before the border crop); default all finite pixels.
    border : int, pixels
        Cropped from every side first.

    Returns
    -------
    float, metres
        ``sqrt(mean((estimate - reference)^2))`` over the compared pixels; >= 0.

    Raises
    ------
    ValueError
        Unequal shapes, a mask of another shape, or no pixel to compare.
    """
    e, r = _depth_pixels(estimate, reference, mask, border)
    return float(np.sqrt(np.mean((e - r) ** 2)))


def depth_psnr(estimate, reference, *, mask=None, border: int = 0) -> float:
    """PSNR of a depth map (dB), the peak being the reference depth's range.

    Parameters
    ----------
    estimate, reference : (H, W) float ndarray, metres
        Estimated and true depth; NaN or infinite pixels are left out.
    mask : (H, W) bool ndarray, optional
        Pixels to compare (before the border crop); default all finite pixels.
    border : int, pixels
        Cropped from every side first.

    Returns
    -------
    float
        ``10 log10(peak^2 / MSE)`` dB with ``peak = max(reference) - min(reference)`` and the
        MSE over the compared pixels only; ``inf`` for an exact estimate. Invariant to the
        depth unit and to a common offset.

    Raises
    ------
    ValueError
        Unequal shapes, a mask of another shape, no pixel to compare, or a constant reference
        over the compared pixels (peak 0).
    """
    e, r = _depth_pixels(estimate, reference, mask, border)
    peak = float(r.max() - r.min())
    if peak == 0:
        raise ValueError(
            "depth_psnr's peak, the reference depth range over the compared pixels, is 0 "
            f"(constant depth {r[0]:g}); use depth_rmse"
        )
    mse = float(np.mean((e - r) ** 2))
    return float("inf") if mse == 0 else 10.0 * math.log10(peak**2 / mse)


def bad_pixel_ratio(
    estimate,
    reference,
    *,
    threshold: float = BAD_PIXEL_THRESHOLD,
    mask=None,
    border: int = 0,
) -> float:
    """Share of pixels whose relative depth error exceeds ``threshold``.

    Parameters
    ----------
    estimate, reference : (H, W) float ndarray, metres
        Estimated and true depth; NaN or infinite pixels are left out.
    threshold : float, dimensionless
        Largest acceptable relative error; default ``BAD_PIXEL_THRESHOLD`` = 0.05 (5 %).
    mask : (H, W) bool ndarray, optional
        Pixels to compare (before the border crop); default all finite pixels.
    border : int, pixels
        Cropped from every side first.

    Returns
    -------
    float
        In [0, 1]: the share of compared pixels with
        ``|estimate - reference| > threshold * reference``.

    Raises
    ------
    ValueError
        A non-positive or non-finite threshold, unequal shapes, a mask of another shape, no
        pixel to compare, or a reference depth <= 0 at a compared pixel.
    """
    t = float(threshold)
    if not (math.isfinite(t) and t > 0):
        raise ValueError(f"threshold must be a positive relative error (0.05 = 5 %), got {t}")
    e, r = _depth_pixels(estimate, reference, mask, border)
    if (r <= 0).any():
        raise ValueError(
            f"bad_pixel_ratio needs positive reference depth; {int(np.sum(r <= 0))} compared "
            "pixels are <= 0 (mask them out)"
        )
    return float(np.mean(np.abs(e - r) > t * r))
