"""Building blocks of the L0 baseline: input checks, FFT helpers, periodic padding.

The other modules of :mod:`dualdeblur.baselines.l0` share these; only
:func:`wrap_boundary` is part of the package's public API.

Conventions
-----------
* Images are ``(H, W)`` or ``(H, W, C)`` float arrays; the FFT helpers work on
  the first two axes and use the real FFT (``scipy.fft.rfft2``), so a spectrum
  of an ``(H, W)`` image is ``(H, W // 2 + 1)``.
* Gradients are periodic forward differences along x (columns, axis 1) and y
  (rows, axis 0).
* A kernel ``(k, k)``, ``k`` odd, acts by convolution about its centre pixel
  ``(k // 2, k // 2)``.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy import fft as sfft
from scipy import sparse
from scipy.sparse import linalg as splinalg

__all__ = [
    "as_channels",
    "check_fraction",
    "check_image",
    "check_kernel",
    "check_kernel_size",
    "diff_denominator",
    "downsample",
    "fast_shape",
    "grad_adjoint_periodic",
    "grad_periodic",
    "otf",
    "pad_periodic",
    "wrap_boundary",
]


# ----------------------------------------------------------------------------- checks
def check_image(image, name: str = "image") -> np.ndarray:
    """``image`` as a float64 array after checking dtype, shape, finiteness and range.

    Parameters
    ----------
    image : (H, W) or (H, W, 3) float array_like in [0, 1]
    name : str
        Name used in the error messages.

    Returns
    -------
    (H, W) or (H, W, 3) float64 ndarray

    Raises
    ------
    TypeError
        A non-float dtype.
    ValueError
        Another shape, NaN or infinite values, values outside [0, 1].
    """
    a = np.asarray(image)
    if not np.issubdtype(a.dtype, np.floating):
        raise TypeError(
            f"{name} must be a float array in [0, 1], got dtype {a.dtype}; "
            "convert with skimage.util.img_as_float"
        )
    if a.ndim not in (2, 3) or (a.ndim == 3 and a.shape[2] != 3):
        raise ValueError(
            f"{name} must be (H, W) grey or (H, W, 3) RGB, got shape {a.shape}; "
            "drop an alpha channel or squeeze a single-channel axis"
        )
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains NaN or infinite values")
    lo, hi = float(a.min()), float(a.max())
    if lo < 0.0 or hi > 1.0:
        raise ValueError(
            f"{name} values must be in [0, 1], got [{lo:.4g}, {hi:.4g}]; "
            "scale or np.clip the image first"
        )
    return a.astype(np.float64)


def check_kernel_size(kernel_size, shape) -> int:
    """``kernel_size`` as an int: odd, >= 3 and smaller than the shorter side of ``shape``.

    Parameters
    ----------
    kernel_size : int, px
    shape : tuple of int
        Image shape ``(H, W, ...)``.

    Returns
    -------
    int

    Raises
    ------
    TypeError
        Not an integer (``bool`` included).
    ValueError
        Even, below 3, or not smaller than ``min(H, W)``.
    """
    if isinstance(kernel_size, bool) or not isinstance(kernel_size, int | np.integer):
        raise TypeError(f"kernel_size must be an int, got {type(kernel_size).__name__}")
    ks = int(kernel_size)
    if ks < 3 or ks % 2 == 0:
        raise ValueError(f"kernel_size must be odd and >= 3, got {ks}")
    if ks >= min(shape[:2]):
        raise ValueError(
            f"kernel_size {ks} must be smaller than the image's shorter side "
            f"({shape[1]}x{shape[0]} image)"
        )
    return ks


def check_kernel(kernel) -> np.ndarray:
    """``kernel`` as a float64 ``(k, k)`` array, ``k`` odd, all values finite.

    Parameters
    ----------
    kernel : (k, k) float array_like

    Returns
    -------
    (k, k) float64 ndarray

    Raises
    ------
    ValueError
        Not square with an odd side, or NaN or infinite values.
    """
    k = np.asarray(kernel, np.float64)
    if k.ndim != 2 or k.shape[0] != k.shape[1] or k.shape[0] % 2 == 0:
        raise ValueError(f"kernel must be square (k, k) with k odd, got shape {k.shape}")
    if not np.all(np.isfinite(k)):
        raise ValueError("kernel contains NaN or infinite values")
    return k


def check_fraction(value, name: str) -> float:
    """``value`` as a float in [0, 1).

    Parameters
    ----------
    value : float
    name : str
        Name used in the error message.

    Returns
    -------
    float

    Raises
    ------
    ValueError
        Otherwise, naming ``name``.
    """
    v = float(value)
    if not 0 <= v < 1:
        raise ValueError(f"{name} must be in [0, 1), got {value!r}")
    return v


# ----------------------------------------------------------------------------- FFT helpers
def fast_shape(shape, kernel_size: int) -> tuple[int, int]:
    """Fast real-FFT size of at least ``(H + k - 1, W + k - 1)``.

    Parameters
    ----------
    shape : tuple of int
        Image shape ``(H, W, ...)``.
    kernel_size : int, px
        Kernel side ``k``.

    Returns
    -------
    (int, int)
        ``scipy.fft.next_fast_len(n + k - 1, real=True)`` for ``n`` in ``(H, W)``.
    """
    return tuple(sfft.next_fast_len(n + kernel_size - 1, real=True) for n in shape[:2])


def as_channels(img: np.ndarray) -> np.ndarray:
    """An ``(H, W)`` image as a ``(H, W, 1)`` view; ``(H, W, C)`` as it is."""
    return img[:, :, None] if img.ndim == 2 else img


def otf(kernel: np.ndarray, shape) -> np.ndarray:
    """rFFT of ``kernel`` zero-padded to ``shape`` with its centre moved to the origin.

    Parameters
    ----------
    kernel : (k, k) float ndarray, k odd
    shape : (int, int)
        ``(H, W)`` of the periodic image, each at least ``k``.

    Returns
    -------
    (H, W // 2 + 1) complex128 ndarray
    """
    r = kernel.shape[0] // 2
    big = np.zeros(shape)
    big[: kernel.shape[0], : kernel.shape[1]] = kernel
    return sfft.rfft2(np.roll(big, (-r, -r), axis=(0, 1)))


def diff_denominator(shape) -> np.ndarray:
    """``|F(dx)|^2 + |F(dy)|^2`` of periodic forward differences on the rFFT grid.

    Parameters
    ----------
    shape : (int, int)
        ``(H, W)``.

    Returns
    -------
    (H, W // 2 + 1) float64 ndarray
        ``(2 - 2 cos(2 pi u / H)) + (2 - 2 cos(2 pi v / W))``.
    """
    h, w = shape
    fy = 2.0 - 2.0 * np.cos(2.0 * np.pi * np.arange(h) / h)
    fx = 2.0 - 2.0 * np.cos(2.0 * np.pi * np.arange(w // 2 + 1) / w)
    return fy[:, None] + fx[None, :]


def grad_periodic(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Periodic forward differences ``(x[i, j+1] - x[i, j], x[i+1, j] - x[i, j])``.

    Parameters
    ----------
    x : (H, W) or (H, W, C) float ndarray

    Returns
    -------
    h, v : float ndarrays, the shape of ``x``
        Along x (columns) and along y (rows).
    """
    return np.roll(x, -1, axis=1) - x, np.roll(x, -1, axis=0) - x


def grad_adjoint_periodic(h: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Adjoint of :func:`grad_periodic`: ``D_x^T h + D_y^T v`` (a negative divergence).

    Parameters
    ----------
    h, v : (H, W) or (H, W, C) float ndarrays

    Returns
    -------
    float ndarray, the shape of ``h``
    """
    return (np.roll(h, 1, axis=1) - h) + (np.roll(v, 1, axis=0) - v)


# ----------------------------------------------------------------------------- padding, resizing
def wrap_boundary(image, shape) -> np.ndarray:
    """Pad an image to ``shape`` so that it is smooth when repeated periodically.

    The image is kept in the top-left corner; the added rows and columns are
    the harmonic interpolation (discrete Laplace equation on the torus, known
    pixels as boundary values) between the image's opposite borders, so the
    periodic image an FFT sees has no jump at the seams. It stands in for
    the boundary continuation of Liu & Jia, "Reducing boundary artifacts in
    image deconvolution", ICIP 2008 (``wrap_boundary_liu.m`` in the authors'
    code), which also makes the padded image smooth and periodic, by a
    different construction.

    Parameters
    ----------
    image : (H, W) or (H, W, C) float ndarray
    shape : (int, int)
        Padded ``(H2, W2)``, each at least the image's.

    Returns
    -------
    (H2, W2) or (H2, W2, C) float64 ndarray
        ``out[:H, :W] == image``.

    Raises
    ------
    ValueError
        ``image`` not 2-D or 3-D, or ``shape`` smaller than the image.
    """
    img = np.asarray(image, np.float64)
    if img.ndim not in (2, 3):
        raise ValueError(f"image must be (H, W) or (H, W, C), got shape {img.shape}")
    h, w = img.shape[:2]
    h2, w2 = (int(n) for n in shape)
    if h2 < h or w2 < w:
        raise ValueError(f"padded shape {(h2, w2)} is smaller than the image's {(h, w)}")
    chans = as_channels(img)
    out = np.zeros((h2, w2, chans.shape[2]))
    out[:h, :w] = chans
    unknown = np.ones((h2, w2), bool)
    unknown[:h, :w] = False
    n = int(unknown.sum())
    if n:
        index = np.full((h2, w2), -1, np.intp)
        index[unknown] = np.arange(n)
        r, c = np.nonzero(unknown)
        ids = np.arange(n)
        rows, cols, vals = [ids], [ids], [np.full(n, 4.0)]
        rhs = np.zeros((n, chans.shape[2]))
        for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            rr, cc = (r + dr) % h2, (c + dc) % w2
            nb = index[rr, cc]
            free = nb >= 0
            rows.append(ids[free])
            cols.append(nb[free])
            vals.append(-np.ones(int(free.sum())))
            rhs[~free] += out[rr[~free], cc[~free]]
        a = sparse.csc_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)
        )
        solve = splinalg.factorized(a)
        for ch in range(chans.shape[2]):
            out[unknown, ch] = solve(rhs[:, ch])
    return out[:, :, 0] if img.ndim == 2 else out


def pad_periodic(image, kernel_size: int) -> tuple[np.ndarray, np.ndarray]:
    """An image padded for deconvolution by a ``kernel_size`` kernel, and its spectrum.

    Parameters
    ----------
    image : (H, W) or (H, W, C) float ndarray
    kernel_size : int, pixels
        Side ``k`` of the kernel.

    Returns
    -------
    y : (H2, W2, C) float64 ndarray
        ``image`` padded by :func:`wrap_boundary` to :func:`fast_shape` ``(H + k - 1,
        W + k - 1)`` (``C = 1`` for a grey image), in its top-left corner.
    y_f : (H2, W2 // 2 + 1, C) complex128 ndarray
        ``scipy.fft.rfft2(y, axes=(0, 1))``.
    """
    y = as_channels(wrap_boundary(image, fast_shape(np.shape(image), kernel_size)))
    return y, sfft.rfft2(y, axes=(0, 1))


def downsample(img: np.ndarray, ratio: float) -> np.ndarray:
    """Shrink an image by ``ratio`` for a coarser scale (``downSmpImC.m``).

    Parameters
    ----------
    img : (H, W) float ndarray
    ratio : float in (0, 1]
        New size over old size; 1 returns ``img`` itself.

    Returns
    -------
    (round(H ratio), round(W ratio)) float ndarray, dtype of ``img``

    Notes
    -----
    Gaussian pre-filter with sigma ``1 / (2 ratio)`` px (reflected borders),
    then bilinear resampling (OpenCV ``INTER_LINEAR``).
    """
    if ratio == 1:
        return img
    sigma = 1.0 / (2.0 * ratio)
    smooth = cv2.GaussianBlur(img, (0, 0), sigma, borderType=cv2.BORDER_REFLECT)
    size = (max(1, round(img.shape[1] * ratio)), max(1, round(img.shape[0] * ratio)))
    return cv2.resize(smooth, size, interpolation=cv2.INTER_LINEAR)
