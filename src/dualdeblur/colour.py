"""Colour conversions shared by every layer: one grey image, one dtype.

Conventions
-----------
* Images are float32 in ``[0, 1]``, ``(H, W)`` grey or ``(H, W, 3)`` RGB
  (DESIGN.md §5); :func:`as_float_image` is the one place that converts.
* The grey image is the **mean of the three channels**. The blur model acts on
  each channel alike and the data term sums over them, so the mean is the grey
  image whose blur is the mean of the channels' blurs; the solver steps, the
  depth step, the metrics that work on grey images (VIF, IFC, registration) and
  the baselines all use this one conversion.
"""

from __future__ import annotations

import numpy as np

__all__ = ["DTYPE", "as_float_image", "grey"]

#: The dtype of every image and depth map the package computes with.
DTYPE = np.float32


def as_float_image(image) -> np.ndarray:
    """``image`` as a :data:`DTYPE` array (no copy when it already is one)."""
    return np.asarray(image, dtype=DTYPE)


def grey(image) -> np.ndarray:
    """The grey image: the mean of the channels of an RGB image.

    Parameters
    ----------
    image : (H, W) or (H, W, C) array_like
        A grey image is returned as it is (as :data:`DTYPE`).

    Returns
    -------
    (H, W) float32 ndarray
    """
    a = np.asarray(image)
    if a.ndim == 3:
        return a.mean(axis=2).astype(DTYPE)
    if a.ndim != 2:
        raise ValueError(f"image must be (H, W) or (H, W, C), got shape {a.shape}")
    return a.astype(DTYPE)
