"""Spatial bins shared by the MDF and COR steps (every region of the image constrains)."""

from __future__ import annotations

import numpy as np


def iter_bins(height: int, width: int, bins=(8, 8), border: int = 0):
    """Yield ``(rows, cols)`` slices of a regular ``bins = (nx, ny)`` grid of cells.

    ``border`` pixels are left out on every side (ignored when the image is
    too small for it).
    """
    b = int(max(0, border))
    if 2 * b >= min(height, width):
        b = 0
    ys = np.linspace(b, height - b, bins[1] + 1).astype(int)
    xs = np.linspace(b, width - b, bins[0] + 1).astype(int)
    for y0, y1 in zip(ys[:-1], ys[1:], strict=True):
        for x0, x1 in zip(xs[:-1], xs[1:], strict=True):
            if y1 > y0 and x1 > x0:
                yield slice(y0, y1), slice(x0, x1)
