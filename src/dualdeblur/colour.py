"""Colour conversions shared by every layer: one grey image, one dtype.

Conventions
-----------
* Images are :data:`DTYPE` (float32) in ``[0, 1]``, ``(H, W)`` grey or
  ``(H, W, 3)`` RGB (DESIGN.md §5); depth maps float32 metres. Inputs are
  converted where they enter (:func:`dualdeblur.io.read_image`,
  :func:`dualdeblur.pipeline.deblur`, :func:`dualdeblur.synth.simulate`);
  solvers that need it accumulate in float64 and return float32.
* The grey image is the **mean of the three channels**. The blur model acts on
  each channel alike and the data term sums over them, so the mean is the grey
  image whose blur is the mean of the channels' blurs; the solver steps, the
  depth step, the metrics that work on grey images (VIF, IFC, registration) and
  the baselines all use this one conversion.
"""

from __future__ import annotations

import numpy as np

__all__ = ["DTYPE", "grey", "linear_to_srgb", "srgb_to_linear"]

#: The dtype of every image and depth map the package computes with.
DTYPE = np.float32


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


def srgb_to_linear(image) -> np.ndarray:
    """Decode sRGB-encoded values to linear light (IEC 61966-2-1).

    Parameters
    ----------
    image : ndarray, values in [0, 1]
        sRGB-encoded image (any shape); clipped to [0, 1] first.

    Returns
    -------
    ndarray of :data:`DTYPE`, same shape, linear light in [0, 1]
        ``v / 12.92`` for ``v <= 0.04045``, else ``((v + 0.055) / 1.055) ** 2.4``.
    """
    v = np.clip(np.asarray(image, np.float64), 0.0, 1.0)
    out = np.where(v <= 0.04045, v / 12.92, np.power((v + 0.055) / 1.055, 2.4))
    return out.astype(DTYPE)


def linear_to_srgb(image) -> np.ndarray:
    """Encode linear light as sRGB values (IEC 61966-2-1), the inverse of :func:`srgb_to_linear`.

    Parameters
    ----------
    image : ndarray, values in [0, 1]
        Linear-light image (any shape); clipped to [0, 1] first.

    Returns
    -------
    ndarray of :data:`DTYPE`, same shape, sRGB-encoded in [0, 1]
        ``12.92 x`` for ``x <= 0.0031308``, else ``1.055 x ** (1 / 2.4) - 0.055``.
    """
    x = np.clip(np.asarray(image, np.float64), 0.0, 1.0)
    out = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
    return out.astype(DTYPE)
