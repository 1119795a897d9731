"""Uniform-kernel blind deblurring with an L0 gradient prior (Pan et al., CVPR 2014).

A single-image, spatially invariant baseline: the photo is modelled as
``y = k * x + n`` with one blur kernel ``k`` for the whole image. This is
J. Pan, Z. Hu, Z. Su and M.-H. Yang, "Deblurring Text Images via
L0-Regularized Intensity and Gradient Prior", CVPR 2014 (called *Pan 2014*
below), in its gradient-only form for natural images, which is also close to
L. Xu, S. Zheng and J. Jia, "Unnatural L0 Sparse Representation for Natural
Image Deblurring", CVPR 2013. Where the paper leaves a detail open, the
authors' released MATLAB code (``blind_deconv.m``, ``blind_deconv_main.m``,
``L0Restoration.m``, ``estimate_psf.m``, ``ringing_artifacts_removal.m``) is
followed and named.

Kernel estimation (grey image, coarse to fine; Pan 2014 Alg. 1 and 3):

* pyramid with ratio ``1/sqrt(2)`` until the kernel is about 5 px
  (``blind_deconv.m``); the kernel of each scale is resampled to the next and
  re-centred on its centroid;
* ``ITERATIONS_PER_SCALE`` alternations per scale of

  1. latent step (Pan 2014 Eq. 4-8, half-quadratic splitting of Xu et al.
     2011, "Image smoothing via L0 gradient minimization")::

         x = argmin_x ||k * x - y||^2 + lambda_pixel ||x||_0 + lambda_grad ||grad x||_0

  2. kernel step (Pan 2014 Eq. 9, closed form in the Fourier domain; or, with
     ``kernel_solver="cg"``, restricted to the window as ``estimate_psf.m``)::

         k = argmin_k ||grad x * k - grad y||^2 + gamma ||k||^2
         K = sum_d conj(F(d x)) F(d y) / (sum_d |F(d x)|^2 + gamma),   d in {dx, dy}

     cropped to the kernel window; negative entries and entries below
     ``kernel_threshold * max`` set to 0, connected components (8-neighbour)
     of mass below ``min_component_mass`` removed, normalised to sum 1;

  3. ``lambda <- max(lambda * LAMBDA_DECAY, LAMBDA_FLOOR)`` for both weights
     (Pan 2014 Alg. 3: ``lambda / 1.1`` down to ``1e-4``); the weights are
     carried over to the next scale.

Final image (Pan 2014 §5 "final latent image", ``ringing_artifacts_removal.m``)
on the full-size input: ``I_l``, deconvolution with a Laplacian (L1 gradient,
anisotropic TV) prior by half-quadratic splitting, channel by channel;
``I_0``, the L0 latent step with ``lambda_l0`` (threshold joint over
channels); result ``I_l - weight_ring * BF(I_l - I_0)`` with a bilateral
filter ``BF`` (sigma 3 px, range 0.1) that smooths the fine texture out of
the difference and keeps its larger waves, the ringing.

Conventions
-----------
* Images are float in [0, 1], ``(H, W)`` grey or ``(H, W, 3)`` RGB; results
  are float32.
* A kernel is ``(k, k)`` with ``k`` odd, non-negative, sum 1, and acts by
  convolution (not correlation) about its centre pixel ``(k // 2, k // 2)``:
  ``y[i, j] = sum_{a, b} kernel[a, b] x[i - a + k // 2, j - b + k // 2]``,
  i.e. ``scipy.signal.fftconvolve(x, kernel, mode="same")``. A kernel drawn
  as an image shows the blur's path as it would look on a point light.
* Gradients are forward differences along x (columns) and y (rows).
* FFT steps assume periodic images; every image is first padded to a fast
  FFT size of at least ``H + k - 1`` by ``W + k - 1`` with a smooth periodic
  continuation (:func:`wrap_boundary`), and cropped back afterwards.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy import fft as sfft
from scipy import ndimage, signal, sparse
from scipy.sparse import linalg as splinalg

__all__ = [
    "BETA_MAX",
    "BILATERAL_SIGMA_RANGE",
    "BILATERAL_SIGMA_SPACE",
    "CG_ITERATIONS",
    "CG_TOL",
    "COARSEST_KERNEL_PX",
    "GAMMA",
    "ITERATIONS_PER_SCALE",
    "KAPPA",
    "KERNEL_THRESHOLD",
    "LAMBDA_DECAY",
    "LAMBDA_FLOOR",
    "LAMBDA_GRAD",
    "LAMBDA_L0_FINAL",
    "LAMBDA_PIXEL_TEXT",
    "LAMBDA_TV",
    "MIN_COMPONENT_MASS",
    "SCALE_FACTOR",
    "WEIGHT_RING",
    "L0Result",
    "center_kernel",
    "estimate_kernel",
    "final_deconvolve",
    "kernel_similarity",
    "l0_blind_deblur",
    "l0_deconvolve",
    "tv_l1_deconvolve",
    "wrap_boundary",
]

# ----------------------------------------------------------------------------- defaults
#: Weight of ``||grad x||_0`` in the latent step (Pan 2014 §6: lambda = 4e-3;
#: ``lambda_grad = 4e-3`` in the authors' demo).
LAMBDA_GRAD = 4e-3
#: Weight of ``||x||_0`` for text images (Pan 2014 §6 / demo ``lambda_pixel = 4e-3``).
#: Natural images use 0 (no intensity term), the default of :func:`l0_blind_deblur`.
LAMBDA_PIXEL_TEXT = 4e-3
#: Per-iteration decay of the L0 weights (Pan 2014 Alg. 3: ``lambda <- lambda / 1.1``).
LAMBDA_DECAY = 1.0 / 1.1
#: Floor of the decayed L0 weights (Pan 2014 Alg. 3: ``max(lambda / 1.1, 1e-4)``).
LAMBDA_FLOOR = 1e-4
#: Tikhonov weight of the kernel step (Pan 2014 §6: gamma = 2), spatial sums, images in [0, 1].
GAMMA = 2.0
#: Penalty growth factor of the half-quadratic splitting (Pan 2014 Alg. 2; Xu et al. 2011).
KAPPA = 2.0
#: Largest penalty of the half-quadratic splitting (Pan 2014 Alg. 2: beta_max = 1e5).
BETA_MAX = 1e5
#: Alternations of latent and kernel step per scale (Pan 2014 Alg. 1; demo ``xk_iter = 5``).
ITERATIONS_PER_SCALE = 5
#: Image ratio between neighbouring scales (``blind_deconv.m``: ``ret = sqrt(0.5)``).
SCALE_FACTOR = math.sqrt(0.5)
#: Kernel size (px) the coarsest scale is chosen for (``blind_deconv.m``: 5).
COARSEST_KERNEL_PX = 5
#: Kernel entries below this fraction of the maximum are set to 0 (``estimate_psf.m``:
#: 0.05; ``k_thresh = 20`` at the end of ``blind_deconv.m``, i.e. the same 1/20).
KERNEL_THRESHOLD = 0.05
#: Connected kernel components lighter than this are removed (``blind_deconv_main.m``: 0.1).
MIN_COMPONENT_MASS = 0.1
#: Conjugate-gradient iterations and relative tolerance of the window-restricted kernel
#: solver (``estimate_psf.m``: ``conjgrad(psf, b, 20, 1e-5, ...)``).
CG_ITERATIONS = 20
CG_TOL = 1e-5
#: Weight of the L1 gradient (Laplacian) prior of the final step (demo ``lambda_tv = 1e-3``).
LAMBDA_TV = 1e-3
#: Weight of the L0 gradient term of the final step's ``I_0`` (demo ``lambda_l0 = 1e-3``).
LAMBDA_L0_FINAL = 1e-3
#: Weight of the removed ringing in the final step (demo ``weight_ring = 1``).
WEIGHT_RING = 1.0
#: Bilateral filter of the ringing removal (``ringing_artifacts_removal.m``:
#: ``bilateral_filter(diff, 3, 0.1)``): spatial sigma in px ...
BILATERAL_SIGMA_SPACE = 3.0
#: ... and range sigma in intensity units of [0, 1].
BILATERAL_SIGMA_RANGE = 0.1

_TV_BETA_MIN = 1e-3  # end of the continuation of deblurring_adm_aniso.m
# MATLAB rgb2gray (ITU-R BT.601 luma, exact values, sum 1), as the authors' code
_GREY_WEIGHTS = np.array([0.298936021293775, 0.587043074451121, 0.114020904255103])


@dataclass
class L0Result:
    """Result of :func:`l0_blind_deblur`.

    Attributes
    ----------
    image : (H, W) or (H, W, 3) float32 ndarray in [0, 1]
        Deblurred image, same shape as the input.
    kernel : (k, k) float64 ndarray
        Estimated blur kernel, non-negative, sum 1, centred (see Conventions
        of :mod:`dualdeblur.baselines.l0_uniform`).
    timings : dict of str to float, seconds
        ``"pad"`` (periodic padding), ``"latent"`` (L0 latent steps),
        ``"kernel"`` (kernel steps), ``"final"`` (final deconvolution),
        ``"total"``.
    history : list of dict
        One record per alternation: ``scale`` (1 = full size), ``iteration``,
        ``kernel_size``, ``image_size`` ``(W, H)``, ``lambda_grad``.
    """

    image: np.ndarray
    kernel: np.ndarray
    timings: dict = field(default_factory=dict)
    history: list = field(default_factory=list)


# ----------------------------------------------------------------------------- checks
def _check_image(image, name: str = "image") -> np.ndarray:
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


def _check_kernel_size(kernel_size, shape) -> int:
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


def _check_kernel(kernel) -> np.ndarray:
    k = np.asarray(kernel, np.float64)
    if k.ndim != 2 or k.shape[0] != k.shape[1] or k.shape[0] % 2 == 0:
        raise ValueError(f"kernel must be square (k, k) with k odd, got shape {k.shape}")
    if not np.all(np.isfinite(k)):
        raise ValueError("kernel contains NaN or infinite values")
    return k


def _check_positive(value, name: str, *, allow_zero: bool = False) -> float:
    v = float(value)
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be finite and {bound}, got {value!r}")
    return v


def _check_fraction(value, name: str) -> float:
    v = float(value)
    if not 0 <= v < 1:
        raise ValueError(f"{name} must be in [0, 1), got {value!r}")
    return v


# ----------------------------------------------------------------------------- helpers
def _fast_shape(shape, kernel_size: int) -> tuple[int, int]:
    return tuple(sfft.next_fast_len(n + kernel_size - 1, real=True) for n in shape[:2])


def _as_channels(img: np.ndarray) -> np.ndarray:
    return img[:, :, None] if img.ndim == 2 else img


def _grey(img: np.ndarray) -> np.ndarray:
    return img if img.ndim == 2 else img @ _GREY_WEIGHTS


def _otf(kernel: np.ndarray, shape) -> np.ndarray:
    """rFFT of ``kernel`` zero-padded to ``shape`` with its centre moved to the origin."""
    r = kernel.shape[0] // 2
    big = np.zeros(shape)
    big[: kernel.shape[0], : kernel.shape[1]] = kernel
    return sfft.rfft2(np.roll(big, (-r, -r), axis=(0, 1)))


def _diff_denominator(shape) -> np.ndarray:
    """``|F(dx)|^2 + |F(dy)|^2`` of periodic forward differences on the rFFT grid."""
    h, w = shape
    fy = 2.0 - 2.0 * np.cos(2.0 * np.pi * np.arange(h) / h)
    fx = 2.0 - 2.0 * np.cos(2.0 * np.pi * np.arange(w // 2 + 1) / w)
    return fy[:, None] + fx[None, :]


def _grad_periodic(x: np.ndarray):
    return np.roll(x, -1, axis=1) - x, np.roll(x, -1, axis=0) - x


def _grad_adjoint_periodic(h: np.ndarray, v: np.ndarray) -> np.ndarray:
    return (np.roll(h, 1, axis=1) - h) + (np.roll(v, 1, axis=0) - v)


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
    """
    img = np.asarray(image, np.float64)
    if img.ndim not in (2, 3):
        raise ValueError(f"image must be (H, W) or (H, W, C), got shape {img.shape}")
    h, w = img.shape[:2]
    h2, w2 = (int(n) for n in shape)
    if h2 < h or w2 < w:
        raise ValueError(f"padded shape {(h2, w2)} is smaller than the image's {(h, w)}")
    chans = _as_channels(img)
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


# ----------------------------------------------------------------------------- latent step
def _l0_periodic(
    y: np.ndarray,
    y_f: np.ndarray,
    kernel: np.ndarray,
    lambda_grad: float,
    lambda_pixel: float,
    beta_max: float,
    kappa: float,
) -> np.ndarray:
    """L0 latent step on a periodic ``(H, W, C)`` image with its rFFT ``y_f``."""
    shape = y.shape[:2]
    k_f = _otf(kernel, shape)[:, :, None]
    num_data = np.conj(k_f) * y_f
    den_data = np.abs(k_f) ** 2
    den_grad = _diff_denominator(shape)[:, :, None]
    x = y.copy()

    def gradient_loop(x, beta_pixel, u_f):
        beta = 2.0 * lambda_grad
        while beta < beta_max:
            h, v = _grad_periodic(x)
            small = np.sum(h * h + v * v, axis=2) < lambda_grad / beta  # joint over channels
            h[small] = 0.0
            v[small] = 0.0
            num = num_data + beta * sfft.rfft2(_grad_adjoint_periodic(h, v), axes=(0, 1))
            den = den_data + beta * den_grad
            if beta_pixel:
                num = num + beta_pixel * u_f
                den = den + beta_pixel
            x = sfft.irfft2(num / den, s=shape, axes=(0, 1))
            beta *= kappa
        return x

    if lambda_pixel == 0:
        return gradient_loop(x, 0.0, None)
    beta_pixel = 2.0 * lambda_pixel
    while beta_pixel < beta_max:
        u = np.where(x * x < lambda_pixel / beta_pixel, 0.0, x)
        x = gradient_loop(x, beta_pixel, sfft.rfft2(u, axes=(0, 1)))
        beta_pixel *= kappa
    return x


def l0_deconvolve(
    blurred,
    kernel,
    *,
    lambda_grad: float = LAMBDA_GRAD,
    lambda_pixel: float = 0.0,
    beta_max: float = BETA_MAX,
    kappa: float = KAPPA,
) -> np.ndarray:
    """Latent step: non-blind deblurring with L0 gradient (and intensity) priors.

    Parameters
    ----------
    blurred : (H, W) or (H, W, 3) float ndarray in [0, 1]
    kernel : (k, k) float ndarray, k odd
        Blur kernel (convolution about its centre, see module Conventions).
    lambda_grad : float
        Weight of ``||grad x||_0`` (count of non-zero gradients).
    lambda_pixel : float
        Weight of ``||x||_0`` (Pan 2014's intensity prior for text; 0 = off).
    beta_max, kappa : float
        Penalty schedule ``beta = 2 lambda, 2 lambda kappa, ... < beta_max``.

    Returns
    -------
    (H, W) or (H, W, 3) float32 ndarray
        Not clipped: the L0 latent image may leave [0, 1] slightly.

    Notes
    -----
    Pan 2014 Eq. 4-8 (Alg. 2), the splitting of Xu et al. 2011::

        min_{x,u,g} ||k*x - y||^2 + beta_p ||x - u||^2 + beta ||grad x - g||^2
                    + lambda_pixel ||u||_0 + lambda_grad ||g||_0

    ``u = x`` where ``x^2 >= lambda_pixel / beta_p`` else 0;
    ``g = grad x`` where ``|grad x|^2 >= lambda_grad / beta`` else 0 (for RGB
    ``|grad x|^2`` is summed over channels, as ``L0Restoration.m``);
    ``x = F^-1[(conj(K) Y + beta conj(D) G + beta_p U) / (|K|^2 + beta |D|^2 + beta_p)]``.
    ``beta`` runs from ``2 lambda_grad`` by factors ``kappa`` below
    ``beta_max`` (inside a loop on ``beta_p`` when ``lambda_pixel > 0``).
    The image is padded with :func:`wrap_boundary` first.
    """
    y = _check_image(blurred, "blurred")
    k = _check_kernel(kernel)
    lambda_grad = _check_positive(lambda_grad, "lambda_grad")
    lambda_pixel = _check_positive(lambda_pixel, "lambda_pixel", allow_zero=True)
    beta_max = _check_positive(beta_max, "beta_max")
    if not float(kappa) > 1:
        raise ValueError(f"kappa must be > 1 (penalty growth factor), got {kappa!r}")
    shape = _fast_shape(y.shape, k.shape[0])
    y_pad = _as_channels(wrap_boundary(y, shape))
    y_f = sfft.rfft2(y_pad, axes=(0, 1))
    x = _l0_periodic(y_pad, y_f, k, lambda_grad, lambda_pixel, beta_max, kappa)
    x = x[: y.shape[0], : y.shape[1]]
    return (x[:, :, 0] if y.ndim == 2 else x).astype(np.float32)


# ----------------------------------------------------------------------------- kernel step
def _prune_kernel(k: np.ndarray, threshold: float, min_component_mass: float) -> np.ndarray:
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
    ks = _check_kernel_size(kernel_size, x.shape)
    gamma = _check_positive(gamma, "gamma")
    if solver not in ("fft", "cg"):
        raise ValueError(f"solver must be 'fft' or 'cg', got {solver!r}")
    shape = _fast_shape((x.shape[0] - 1, x.shape[1] - 1), ks)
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
    threshold = _check_fraction(threshold, "threshold")
    min_component_mass = _check_fraction(min_component_mass, "min_component_mass")
    return _prune_kernel(k, threshold, min_component_mass)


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
    """
    k = np.where(_check_kernel(kernel) > 0, kernel, 0.0)
    total = k.sum()
    if total <= 0:
        raise ValueError("kernel has no positive entry to centre")
    rows, cols = np.indices(k.shape)
    c = k.shape[0] // 2
    shift = (round(c - (k * rows).sum() / total), round(c - (k * cols).sum() / total))
    k = ndimage.shift(k, shift, order=0, mode="constant", cval=0.0)
    return k / k.sum()


def _resize_kernel(kernel: np.ndarray, zoom: float, size: int) -> np.ndarray:
    """Resample a kernel by ``zoom`` about its centre into a ``size`` window (``resizeKer.m``)."""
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
    return k / k.sum() if k.sum() > 0 else _prune_kernel(k, 0.0, 0.0)


def _downsample(img: np.ndarray, ratio: float) -> np.ndarray:
    """Gaussian pre-filter (sigma ``1 / (2 ratio)`` px), bilinear resampling (``downSmpImC.m``)."""
    if ratio == 1:
        return img
    sigma = 1.0 / (2.0 * ratio)
    smooth = cv2.GaussianBlur(img, (0, 0), sigma, borderType=cv2.BORDER_REFLECT)
    size = (max(1, round(img.shape[1] * ratio)), max(1, round(img.shape[0] * ratio)))
    return cv2.resize(smooth, size, interpolation=cv2.INTER_LINEAR)


def _scale_plan(kernel_size: int, scale_factor: float) -> list[tuple[float, int]]:
    """``(ratio, kernel size)`` from coarsest to full size (``blind_deconv.m``)."""
    n = max(math.floor(math.log(COARSEST_KERNEL_PX / kernel_size) / math.log(scale_factor)), 0)
    plan = []
    for s in range(n, -1, -1):
        ratio = scale_factor**s
        ks = math.ceil(kernel_size * ratio)
        plan.append((ratio, ks + (ks % 2 == 0)))
    return plan


def _initial_kernel(size: int) -> np.ndarray:
    """Two-pixel horizontal segment just above-left of the centre (``init_kernel.m``)."""
    k = np.zeros((size, size))
    c = (size - 1) // 2  # MATLAB's 1-based (size-1)/2 is 0-based c - 1
    k[c - 1, c - 1 : c + 1] = 0.5
    return k


# ----------------------------------------------------------------------------- final step
def _tv_l1_periodic(y: np.ndarray, y_f: np.ndarray, kernel: np.ndarray, lam: float) -> np.ndarray:
    """L1-gradient deconvolution of a periodic ``(H, W, C)`` image (``deblurring_adm_aniso.m``)."""
    shape = y.shape[:2]
    k_f = _otf(kernel, shape)[:, :, None]
    num_data = np.conj(k_f) * y_f
    den_data = np.abs(k_f) ** 2
    den_grad = _diff_denominator(shape)[:, :, None]
    x = y.copy()
    h, v = _grad_periodic(x)
    beta = 1.0 / lam
    while beta > _TV_BETA_MIN:
        weight = 1.0 / (2.0 * beta)
        t = beta * lam
        wx = np.sign(h) * np.maximum(np.abs(h) - t, 0.0)
        wy = np.sign(v) * np.maximum(np.abs(v) - t, 0.0)
        num = num_data + weight * sfft.rfft2(_grad_adjoint_periodic(wx, wy), axes=(0, 1))
        x = sfft.irfft2(num / (den_data + weight * den_grad), s=shape, axes=(0, 1))
        h, v = _grad_periodic(x)
        beta /= 2.0
    return x


def tv_l1_deconvolve(blurred, kernel, *, lambda_tv: float = LAMBDA_TV) -> np.ndarray:
    """Non-blind deconvolution with a Laplacian (L1, anisotropic TV) gradient prior.

    Parameters
    ----------
    blurred : (H, W) or (H, W, 3) float ndarray in [0, 1]
    kernel : (k, k) float ndarray, k odd
    lambda_tv : float
        Weight of ``||dx x||_1 + ||dy x||_1``.

    Returns
    -------
    (H, W) or (H, W, 3) float32 ndarray, not clipped

    Notes
    -----
    ``min_x ||k*x - y||^2 + lambda_tv (||dx x||_1 + ||dy x||_1)`` per channel by
    half-quadratic splitting with one pass per penalty, as the authors'
    ``deblurring_adm_aniso.m`` (alpha = 1): with ``b`` halving from
    ``1 / lambda_tv`` while ``b > 1e-3`` and ``w = 1 / (2 b)``,
    ``g = shrink(grad x, b lambda_tv)`` then
    ``x = F^-1[(conj(K) Y + w conj(D) G) / (|K|^2 + w |D|^2)]``.
    """
    y = _check_image(blurred, "blurred")
    k = _check_kernel(kernel)
    lam = _check_positive(lambda_tv, "lambda_tv")
    y_pad = _as_channels(wrap_boundary(y, _fast_shape(y.shape, k.shape[0])))
    x = _tv_l1_periodic(y_pad, sfft.rfft2(y_pad, axes=(0, 1)), k, lam)[: y.shape[0], : y.shape[1]]
    return (x[:, :, 0] if y.ndim == 2 else x).astype(np.float32)


def final_deconvolve(
    blurred,
    kernel,
    *,
    lambda_tv: float = LAMBDA_TV,
    lambda_l0: float = LAMBDA_L0_FINAL,
    weight_ring: float = WEIGHT_RING,
    sigma_space: float = BILATERAL_SIGMA_SPACE,
    sigma_range: float = BILATERAL_SIGMA_RANGE,
) -> np.ndarray:
    """Final non-blind step of Pan 2014 with ringing suppression.

    Parameters
    ----------
    blurred : (H, W) or (H, W, 3) float ndarray in [0, 1]
    kernel : (k, k) float ndarray, k odd
    lambda_tv : float
        Weight of the L1 gradient prior of ``I_l`` (:func:`tv_l1_deconvolve`).
    lambda_l0 : float
        Weight of the L0 gradient prior of ``I_0`` (:func:`l0_deconvolve`).
    weight_ring : float
        How much of the filtered difference is removed; 0 returns ``I_l``.
    sigma_space : float, px
    sigma_range : float, intensity in [0, 1]
        Bilateral filter (OpenCV ``bilateralFilter``) of the difference.

    Returns
    -------
    (H, W) or (H, W, 3) float32 ndarray, clipped to [0, 1]

    Notes
    -----
    ``result = I_l - weight_ring * BF(I_l - I_0)`` (Pan 2014 §5,
    ``ringing_artifacts_removal.m``): the difference holds the ringing of
    ``I_l`` (which ``I_0`` lacks) and the fine texture ``I_0`` flattened; the
    bilateral filter smooths the texture away and keeps the large ringing
    waves, which are then subtracted. ``I_l`` is computed channel by channel;
    ``I_0`` thresholds ``|grad x|^2`` summed over channels (``L0Restoration.m``),
    so colour edges stay in one place (separate channels measured 1.2-1.5 dB
    worse, docs/baselines.md).
    """
    y = _check_image(blurred, "blurred")
    k = _check_kernel(kernel)
    lam_tv = _check_positive(lambda_tv, "lambda_tv")
    lam_l0 = _check_positive(lambda_l0, "lambda_l0")
    weight_ring = _check_positive(weight_ring, "weight_ring", allow_zero=True)
    y_pad = _as_channels(wrap_boundary(y, _fast_shape(y.shape, k.shape[0])))
    y_f = sfft.rfft2(y_pad, axes=(0, 1))
    h, w = y.shape[:2]
    i_l = _tv_l1_periodic(y_pad, y_f, k, lam_tv)[:h, :w]
    if weight_ring > 0:
        i_0 = _l0_periodic(y_pad, y_f, k, lam_l0, 0.0, BETA_MAX, KAPPA)[:h, :w]
        diff = (i_l - i_0).astype(np.float32)
        for ch in range(diff.shape[2]):
            filtered = cv2.bilateralFilter(diff[:, :, ch], -1, float(sigma_range), sigma_space)
            i_l[:, :, ch] -= weight_ring * filtered
    out = np.clip(i_l, 0.0, 1.0).astype(np.float32)
    return out[:, :, 0] if y.ndim == 2 else out


# ----------------------------------------------------------------------------- driver
def l0_blind_deblur(
    image,
    kernel_size: int,
    *,
    lambda_grad: float = LAMBDA_GRAD,
    lambda_pixel: float = 0.0,
    lambda_decay: float = LAMBDA_DECAY,
    lambda_floor: float = LAMBDA_FLOOR,
    gamma: float = GAMMA,
    iterations: int = ITERATIONS_PER_SCALE,
    scale_factor: float = SCALE_FACTOR,
    kernel_threshold: float = KERNEL_THRESHOLD,
    min_component_mass: float = MIN_COMPONENT_MASS,
    kernel_solver: str = "fft",
    lambda_tv: float = LAMBDA_TV,
    lambda_l0: float = LAMBDA_L0_FINAL,
    weight_ring: float = WEIGHT_RING,
    progress: Callable[[str], None] | None = None,
) -> L0Result:
    """Blind deblurring with one blur kernel for the whole image (Pan et al. 2014).

    Parameters
    ----------
    image : (H, W) or (H, W, 3) float ndarray in [0, 1]
        The blurred photo.
    kernel_size : int
        Side of the kernel window at full size, pixels; odd, >= 3 and smaller
        than the image. Choose it a little larger than the blur's extent.
    lambda_grad : float
        Starting weight of ``||grad x||_0`` in the latent step (Pan 2014: 4e-3).
    lambda_pixel : float
        Starting weight of ``||x||_0``; 0 (natural images) or
        :data:`LAMBDA_PIXEL_TEXT` for text. Much slower when > 0 (nested loops).
    lambda_decay, lambda_floor : float
        After each alternation ``lambda <- max(lambda * lambda_decay, lambda_floor)``.
    gamma : float
        Tikhonov weight of the kernel step.
    iterations : int
        Alternations per scale.
    scale_factor : float
        Image ratio between neighbouring scales, in (0, 1).
    kernel_threshold, min_component_mass : float
        Kernel clean-up of :func:`estimate_kernel` (every iteration, and the
        threshold once more on the final kernel).
    kernel_solver : {"fft", "cg"}
        Kernel step solver, see :func:`estimate_kernel`.
    lambda_tv, lambda_l0, weight_ring : float
        Final step, :func:`final_deconvolve`.
    progress : callable(str), optional
        Called with one line per alternation.

    Returns
    -------
    L0Result
        ``image`` float32 in [0, 1], same shape as ``image``; ``kernel``
        ``(kernel_size, kernel_size)``; ``timings`` in seconds; ``history``.

    Raises
    ------
    TypeError
        Non-float image, non-integer ``kernel_size`` or ``iterations``.
    ValueError
        Bad shape, NaN/inf or values outside [0, 1], even/small/too large
        ``kernel_size``, non-positive weights, ``scale_factor`` outside (0, 1),
        ``kernel_threshold`` or ``min_component_mass`` outside [0, 1), an
        unknown ``kernel_solver``.

    Notes
    -----
    See the module docstring for the steps and ``docs/baselines.md`` for what
    differs from the paper. The kernel is estimated on the grey image
    (``0.2989 R + 0.5870 G + 0.1140 B``, MATLAB's ``rgb2gray``); the final
    deconvolution is on the full-size input (RGB: see :func:`final_deconvolve`).
    """
    t_total = time.perf_counter()
    img = _check_image(image)
    ks_full = _check_kernel_size(kernel_size, img.shape)
    lam_g = _check_positive(lambda_grad, "lambda_grad")
    lam_p = _check_positive(lambda_pixel, "lambda_pixel", allow_zero=True)
    decay = _check_positive(lambda_decay, "lambda_decay")
    floor = _check_positive(lambda_floor, "lambda_floor", allow_zero=True)
    gamma = _check_positive(gamma, "gamma")
    if isinstance(iterations, bool) or not isinstance(iterations, int | np.integer):
        raise TypeError(f"iterations must be an int, got {type(iterations).__name__}")
    if iterations < 1:
        raise ValueError(f"iterations must be >= 1, got {iterations}")
    kernel_threshold = _check_fraction(kernel_threshold, "kernel_threshold")
    min_component_mass = _check_fraction(min_component_mass, "min_component_mass")
    if kernel_solver not in ("fft", "cg"):
        raise ValueError(f"kernel_solver must be 'fft' or 'cg', got {kernel_solver!r}")
    if not 0 < float(scale_factor) < 1:
        raise ValueError(f"scale_factor must be in (0, 1), got {scale_factor!r}")
    say = progress or (lambda msg: None)
    timings = {"pad": 0.0, "latent": 0.0, "kernel": 0.0, "final": 0.0}
    history = []

    grey = _grey(img)
    plan = _scale_plan(ks_full, float(scale_factor))
    kernel = _initial_kernel(plan[0][1])
    for si, (ratio, ks) in enumerate(plan):
        scale_index = len(plan) - si
        if si:
            kernel = _resize_kernel(kernel, plan[si][0] / plan[si - 1][0], ks)
        y = _downsample(grey, ratio)
        ks = min(ks, min(y.shape) - 1 - (min(y.shape) % 2))  # tiny images: keep k < side
        if kernel.shape[0] != ks:
            kernel = _resize_kernel(kernel, 1.0, ks)
        t = time.perf_counter()
        y_pad = wrap_boundary(y, _fast_shape(y.shape, ks))[:, :, None]
        y_f = sfft.rfft2(y_pad, axes=(0, 1))
        timings["pad"] += time.perf_counter() - t
        for it in range(1, iterations + 1):
            t = time.perf_counter()
            x = _l0_periodic(y_pad, y_f, kernel, lam_g, lam_p, BETA_MAX, KAPPA)
            timings["latent"] += time.perf_counter() - t
            t = time.perf_counter()
            kernel = estimate_kernel(
                x[: y.shape[0], : y.shape[1], 0],
                y,
                ks,
                gamma=gamma,
                threshold=kernel_threshold,
                min_component_mass=min_component_mass,
                solver=kernel_solver,
            )
            timings["kernel"] += time.perf_counter() - t
            history.append(
                {
                    "scale": scale_index,
                    "iteration": it,
                    "kernel_size": ks,
                    "image_size": (y.shape[1], y.shape[0]),
                    "lambda_grad": lam_g,
                }
            )
            say(
                f"scale {scale_index}/{len(plan)} ({y.shape[1]}x{y.shape[0]}, kernel {ks} px) "
                f"iteration {it}/{iterations}: lambda_grad {lam_g:.2e}"
            )
            lam_g = max(lam_g * decay, floor)
            if lam_p > 0:
                lam_p = max(lam_p * decay, floor)
        kernel = center_kernel(kernel)

    kernel = _prune_kernel(kernel, kernel_threshold, 0.0)
    t = time.perf_counter()
    out = final_deconvolve(
        img, kernel, lambda_tv=lambda_tv, lambda_l0=lambda_l0, weight_ring=weight_ring
    )
    timings["final"] = time.perf_counter() - t
    timings["total"] = time.perf_counter() - t_total
    return L0Result(image=out, kernel=kernel, timings=timings, history=history)


# ----------------------------------------------------------------------------- evaluation
def kernel_similarity(estimate, reference) -> float:
    """Kernel similarity: the largest normalised cross-correlation over all shifts.

    Parameters
    ----------
    estimate, reference : 2-D float ndarray
        Kernels (any sizes).

    Returns
    -------
    float in [-1, 1]; 1 for equal kernels up to a shift and a positive factor.

    Notes
    -----
    ``max_s sum_p a(p) b(p + s) / (||a|| ||b||)`` (Hu & Yang, "Good regions to
    deblur", ECCV 2012), no mean removed.
    """
    a = np.asarray(estimate, np.float64)
    b = np.asarray(reference, np.float64)
    if a.ndim != 2 or b.ndim != 2:
        raise ValueError(f"kernels must be 2-D, got shapes {a.shape} and {b.shape}")
    na, nb = np.linalg.norm(a), np.linalg.norm(b)
    if na == 0 or nb == 0:
        raise ValueError("kernel_similarity of an all-zero kernel is undefined")
    return float(signal.correlate(a, b, mode="full").max() / (na * nb))
