"""Registration primitive: the global translation between two views of a scene.

A blind method's latent image is defined up to a global pose; the pipeline
registers its result to the input with the phase-correlation translation of
:func:`align_translation`, and the aligned metrics (:mod:`dualdeblur.metrics`)
score after it.

Conventions
-----------
Shifts are ``(row, column)`` in pixels, the amount ``estimate`` is moved to
land on ``reference`` (``scipy.ndimage.shift`` convention: a positive row
shift moves the content down). Images are ``(H, W)`` grey or ``(H, W, C)``
colour; colour images are compared on their grey image
(:func:`dualdeblur.colour.grey`, the channel mean), and every channel is
shifted alike.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import shift as nd_shift
from skimage.registration import phase_cross_correlation

from ..colour import grey

__all__ = ["MAX_ALIGN_SHIFT_PX", "align_translation", "translation_shift"]

#: Largest translation (pixels) :func:`align_translation` accepts; a blind
#: method's latent image is defined up to a global pose, and benchmarks of
#: blind deblurring score after the best translation (Köhler et al., ECCV 2012).
#: The simulator's sharp views and DL-BMD's results are at the narrow lens's
#: mean pose; other methods' results may sit several pixels from it.
MAX_ALIGN_SHIFT_PX = 10.0

#: Sub-pixel resolution of the phase-correlation peak: 1 / 10 px.
_UPSAMPLE = 10


def _grey64(a: np.ndarray) -> np.ndarray:
    """``a`` as the float64 grey image: colour through :func:`dualdeblur.colour.grey`."""
    return np.asarray(grey(a), np.float64) if a.ndim == 3 else a


def translation_shift(estimate, reference, *, max_shift: float = MAX_ALIGN_SHIFT_PX) -> np.ndarray:
    """The trusted (row, column) translation that brings ``estimate`` onto ``reference``.

    Parameters
    ----------
    estimate, reference : (H, W) or (H, W, C) float array_like of equal shape
        Colour images are compared on their grey image (channel mean).
    max_shift : float, pixels
        Largest trusted shift per axis.

    Returns
    -------
    (2,) float64 ndarray, pixels
        The peak of the phase correlation (scikit-image ``phase_cross_correlation``,
        1/10 px, no normalisation); zeros when either component exceeds ``max_shift``
        (the peak is then not trusted).

    Raises
    ------
    ValueError
        Unequal shapes.
    """
    e = np.asarray(estimate, np.float64)
    r = np.asarray(reference, np.float64)
    if e.shape != r.shape:
        raise ValueError(f"alignment needs equal shapes, got {e.shape} and {r.shape}")
    shift, _, _ = phase_cross_correlation(
        _grey64(r), _grey64(e), upsample_factor=_UPSAMPLE, normalization=None
    )
    shift = np.asarray(shift, np.float64)
    if not np.all(np.abs(shift) <= max_shift):
        return np.zeros(2)
    return shift


def align_translation(estimate, reference, *, max_shift: float = MAX_ALIGN_SHIFT_PX):
    """Shift ``estimate`` onto ``reference`` by the best sub-pixel translation.

    The translation is the peak of the phase correlation of the grey images
    (:func:`translation_shift`: scikit-image ``phase_cross_correlation``, 1/10 px),
    applied with bilinear interpolation (scipy ``ndimage.shift``, edges replicated);
    a peak beyond ``max_shift`` is not trusted and the image is returned as is.

    Parameters
    ----------
    estimate, reference : (H, W) or (H, W, C) float array_like of equal shape
        Colour images are registered on their grey image (:func:`dualdeblur.colour.grey`,
        the channel mean); every channel is shifted alike.
    max_shift : float, pixels
        Largest trusted shift per axis.

    Returns
    -------
    aligned : float64 ndarray, the shape of ``estimate``
        ``estimate`` shifted (as float64, unshifted if the peak is not trusted).
    shift : (2,) float64 ndarray, pixels
        The (row, column) shift applied; zeros if not trusted.

    Raises
    ------
    ValueError
        Unequal shapes.
    """
    e = np.asarray(estimate, np.float64)
    shift = translation_shift(e, reference, max_shift=max_shift)
    if not shift.any():
        return e, shift
    full = tuple(shift) + (0.0,) * (e.ndim - 2)
    return nd_shift(e, full, order=1, mode="nearest"), shift
