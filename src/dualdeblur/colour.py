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

__all__ = ["DTYPE", "grey"]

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
