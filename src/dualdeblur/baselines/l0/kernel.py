"""Kernel side of the L0 baseline: the kernel step, clean-up, centring and resampling.

* :func:`estimate_kernel`: Pan 2014 Eq. 9, ridge regression of blurred
  gradients on latent gradients, by the closed Fourier form or by conjugate
  gradients on the kernel window (``estimate_psf.m``), then
  :func:`prune_kernel`;
* :func:`center_kernel`: whole-pixel shift of the centroid onto the centre
  pixel (``adjust_psf_center.m``);
* :func:`resize_kernel`, :func:`initial_kernel`: the kernel between scales
  and at the coarsest one (``resizeKer.m``, ``init_kernel.m``).

Conventions: see :mod:`dualdeblur.baselines.l0` (a kernel is ``(k, k)``, ``k``
odd, non-negative, sum 1, convolution about its centre pixel).
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy import fft as sfft
from scipy import ndimage

from ...io import check_positive_number
from .primitives import check_fraction, check_kernel, check_kernel_size, fast_shape

__all__ = [
    "CG_ITERATIONS",
    "CG_TOL",
    "GAMMA",
    "KERNEL_THRESHOLD",
    "MIN_COMPONENT_MASS",
    "center_kernel",
    "estimate_kernel",
    "initial_kernel",
    "prune_kernel",
    "resize_kernel",
]

#: Tikhonov weight of the kernel step (Pan 2014 §6: gamma = 2), spatial sums, images in [0, 1].
GAMMA = 2.0
#: Kernel entries below this fraction of the maximum are set to 0 (``estimate_psf.m``:
#: 0.05; ``k_thresh = 20`` at the end of ``blind_deconv.m``, i.e. the same 1/20).
KERNEL_THRESHOLD = 0.05
#: Connected kernel components lighter than this are removed (``blind_deconv_main.m``: 0.1).
MIN_COMPONENT_MASS = 0.1
#: Conjugate-gradient iterations and relative tolerance of the window-restricted kernel
#: solver (``estimate_psf.m``: ``conjgrad(psf, b, 20, 1e-5, ...)``).
CG_ITERATIONS = 20
CG_TOL = 1e-5


def prune_kernel(k: np.ndarray, threshold: float, min_component_mass: float) -> np.ndarray:
    """Clean a raw kernel estimate: clip, threshold, drop light components, normalise.

    Parameters
    ----------
    k : (k, k) float64 ndarray
        Raw estimate; may be modified in place where it is already non-negative.
    threshold : float in [0, 1)
        Entries below ``threshold * max`` are set to 0.
    min_component_mass : float in [0, 1)
        8-connected components lighter than this (after normalising) are set to
        0; the heaviest one is always kept; 0 = off.

    Returns
    -------
    (k, k) float64 ndarray
        Non-negative, sum 1; a delta at the centre pixel if no entry is positive.
    """
    k = np.where(k > 0, k, 0.0)
    if k.max() <= 0:
        out = np.zeros_like(k)
        out[k.shape[0] // 2, k.shape[1] // 2] = 1.0
        return out
    k[k < threshold * k.max()] = 0.0
    k /= k.sum()
    if min_component_mass > 0:
        labels, n = ndimage.label(k > 0, structure=np.ones((3, 3)))
        if n > 1:
            mass = ndimage.sum(k, labels, index=np.arange(1, n + 1))
            drop = mass < min_component_mass
            drop[np.argmax(mass)] = False  # never remove the heaviest component
            k[np.isin(labels, 1 + np.flatnonzero(drop))] = 0.0
            k /= k.sum()
    return k


def _kernel_cg(num, m, shape, ks, gamma, max_iter, tol):
    """``(A^T A + gamma I) k = A^T b`` on the kernel window by CG (``estimate_psf.m``)."""
    r = ks // 2

    def crop(a):
        return np.roll(a, (r, r), axis=(0, 1))[:ks, :ks]

    def apply(k):
        big = np.zeros(shape)
        big[:ks, :ks] = k
        big = np.roll(big, (-r, -r), axis=(0, 1))
        return crop(sfft.irfft2(m * sfft.rfft2(big), s=shape)) + gamma * k

    b = crop(sfft.irfft2(num, s=shape))
    k = np.full((ks, ks), 1.0 / ks**2)
    res = b - apply(k)
    p = res.copy()
    rs, stop = float((res * res).sum()), tol**2 * float((b * b).sum())
    for _ in range(max_iter):
        if rs <= stop:
            break
        ap = apply(p)
        alpha = rs / float((p * ap).sum())
        k += alpha * p
        res -= alpha * ap
        rs_new = float((res * res).sum())
        p = res + (rs_new / rs) * p
        rs = rs_new
    return k


def estimate_kernel(
    latent,
    blurred,
    kernel_size: int,
    *,
    gamma: float = GAMMA,
    threshold: float = KERNEL_THRESHOLD,
    min_component_mass: float = MIN_COMPONENT_MASS,
    solver: str = "fft",
) -> np.ndarray:
    """Kernel step: ridge regression of blurred gradients on latent gradients.

    Parameters
    ----------
    latent : (H, W) float ndarray
        Current latent (sharp) grey image.
    blurred : (H, W) float ndarray
        Blurred grey image.
    kernel_size : int
        Odd kernel side ``k`` in pixels.
    gamma : float
        Tikhonov weight (spatial sums, images in [0, 1]).
    threshold : float
        Entries below ``threshold * max`` are set to 0 (0 keeps all positive ones).
    min_component_mass : float
        8-connected components of the thresholded, normalised kernel lighter
        than this are removed (0 = off); the heaviest one is always kept.
    solver : {"fft", "cg"}
        ``"fft"``: the paper's closed form over the whole image, cropped to the
        window. ``"cg"``: the same least squares with the kernel restricted to
        the ``k x k`` window, by :data:`CG_ITERATIONS` conjugate-gradient
        iterations from a flat kernel (the authors' ``estimate_psf.m``).

    Returns
    -------
    (k, k) float64 ndarray
        Non-negative, sum 1. A delta if no entry is positive.

    Raises
    ------
    TypeError
        A non-integer ``kernel_size``.
    ValueError
        Images not 2-D of one shape, NaN/inf, a bad ``kernel_size``, ``gamma``
        not > 0, an unknown ``solver``, ``threshold`` or
        ``min_component_mass`` outside [0, 1).

    Notes
    -----
    Pan 2014 Eq. 9::

        k = argmin ||dx x * k - dx y||^2 + ||dy x * k - dy y||^2 + gamma ||k||^2
          = F^-1[(conj(F(dx x)) F(dx y) + conj(F(dy x)) F(dy y))
                  / (|F(dx x)|^2 + |F(dy x)|^2 + gamma)]

    with forward differences taken inside the image (``(H-1, W-1)`` arrays,
    as the 'valid' convolutions of ``blind_deconv_main.m``), zero-padded by
    ``k - 1`` so that the FFT does not wrap. ``"fft"`` crops the full-size
    solution to the ``k x k`` window about the origin; ``"cg"`` solves the
    normal equations on the window, ``A^T A`` applied through the same FFTs.
    """
    x = np.asarray(latent, np.float64)
    y = np.asarray(blurred, np.float64)
    if x.ndim != 2 or x.shape != y.shape:
        raise ValueError(
            f"latent and blurred must be (H, W) grey images of one shape, "
            f"got {x.shape} and {y.shape}"
        )
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise ValueError("latent or blurred contains NaN or infinite values")
    ks = check_kernel_size(kernel_size, x.shape)
    gamma = check_positive_number(gamma, "gamma")
    if solver not in ("fft", "cg"):
        raise ValueError(f"solver must be 'fft' or 'cg', got {solver!r}")
    shape = fast_shape((x.shape[0] - 1, x.shape[1] - 1), ks)
    num = 0.0
    m = 0.0
    for img_x, img_y in (
        (x[:-1, 1:] - x[:-1, :-1], y[:-1, 1:] - y[:-1, :-1]),
        (x[1:, :-1] - x[:-1, :-1], y[1:, :-1] - y[:-1, :-1]),
    ):
        fx = sfft.rfft2(img_x, s=shape)
        fy = sfft.rfft2(img_y, s=shape)
        num = num + np.conj(fx) * fy
        m = m + np.abs(fx) ** 2
    if solver == "fft":
        r = ks // 2
        k = np.roll(sfft.irfft2(num / (m + gamma), s=shape), (r, r), axis=(0, 1))[:ks, :ks]
    else:
        k = _kernel_cg(num, m, shape, ks, gamma, CG_ITERATIONS, CG_TOL)
    threshold = check_fraction(threshold, "threshold")
    min_component_mass = check_fraction(min_component_mass, "min_component_mass")
    return prune_kernel(k, threshold, min_component_mass)


def center_kernel(kernel) -> np.ndarray:
    """Shift a kernel by whole pixels so that its centroid is at the centre pixel.

    Parameters
    ----------
    kernel : (k, k) float ndarray, non-negative

    Returns
    -------
    (k, k) float64 ndarray
        Shifted (rounded centroid offset, zeros shifted in, as
        ``adjust_psf_center.m``), negative entries 0, sum 1.

    Raises
    ------
    ValueError
        Not ``(k, k)`` with ``k`` odd, NaN/inf, or no positive entry.
    """
    k = np.where(check_kernel(kernel) > 0, kernel, 0.0)
    total = k.sum()
    if total <= 0:
        raise ValueError("kernel has no positive entry to centre")
    rows, cols = np.indices(k.shape)
    c = k.shape[0] // 2
    shift = (round(c - (k * rows).sum() / total), round(c - (k * cols).sum() / total))
    k = ndimage.shift(k, shift, order=0, mode="constant", cval=0.0)
    return k / k.sum()


def resize_kernel(kernel: np.ndarray, zoom: float, size: int) -> np.ndarray:
    """Resample a kernel by ``zoom`` about its centre into a ``size`` window (``resizeKer.m``).

    Parameters
    ----------
    kernel : (k, k) float ndarray, k odd
    zoom : float
        Magnification about the centre pixel; > 1 enlarges the kernel's path
        (as from one scale to the next finer one), 1 only changes the window.
    size : int
        Odd side of the new window, px.

    Returns
    -------
    (size, size) float64 ndarray
        Keys cubic interpolation (OpenCV ``INTER_CUBIC``, zeros outside),
        clipped at 0, sum 1; a delta if nothing positive is left.
    """
    c_old, c_new = kernel.shape[0] // 2, size // 2
    inv = 1.0 / zoom
    m = np.array([[inv, 0.0, c_old - inv * c_new], [0.0, inv, c_old - inv * c_new]])
    k = cv2.warpAffine(
        kernel.astype(np.float64),
        m,
        (size, size),
        flags=cv2.INTER_CUBIC | cv2.WARP_INVERSE_MAP,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=0.0,
    )
    k = np.maximum(k, 0.0)
    return k / k.sum() if k.sum() > 0 else prune_kernel(k, 0.0, 0.0)


def initial_kernel(size: int) -> np.ndarray:
    """The coarsest scale's kernel: a two-pixel horizontal segment (``init_kernel.m``).

    Parameters
    ----------
    size : int
        Odd side of the window, px.

    Returns
    -------
    (size, size) float64 ndarray
        0.5 at ``(c - 1, c - 1)`` and ``(c - 1, c)``, ``c = (size - 1) // 2``
        (just above-left of the centre), 0 elsewhere.
    """
    k = np.zeros((size, size))
    c = (size - 1) // 2  # MATLAB's 1-based (size-1)/2 is 0-based c - 1
    k[c - 1, c - 1 : c + 1] = 0.5
    return k
