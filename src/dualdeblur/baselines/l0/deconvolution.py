"""Non-blind steps of the L0 baseline: the L0 latent step and the final deconvolution.

* :func:`l0_deconvolve`: the latent step of Pan 2014 (Eq. 4-8, Alg. 2), L0
  gradient (and intensity) priors by half-quadratic splitting;
* :func:`tv_l1_deconvolve`: deconvolution with an L1 gradient (anisotropic TV)
  prior (``deblurring_adm_aniso.m``);
* :func:`final_deconvolve`: Pan 2014 §5's final image, the TV result minus the
  bilateral-filtered difference to the L0 result (``ringing_artifacts_removal.m``).

Every public step pads its input with
:func:`~dualdeblur.baselines.l0.primitives.wrap_boundary` to a fast FFT size,
solves on the periodic image and crops back. Conventions: see
:mod:`dualdeblur.baselines.l0`.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy import fft as sfft

from ...io import check_positive_number
from .primitives import (
    check_image,
    check_kernel,
    diff_denominator,
    grad_adjoint_periodic,
    grad_periodic,
    otf,
    pad_periodic,
)

__all__ = [
    "BETA_MAX",
    "BILATERAL_SIGMA_RANGE",
    "BILATERAL_SIGMA_SPACE",
    "KAPPA",
    "LAMBDA_GRAD",
    "LAMBDA_L0_FINAL",
    "LAMBDA_PIXEL_TEXT",
    "LAMBDA_TV",
    "WEIGHT_RING",
    "final_deconvolve",
    "l0_deconvolve",
    "l0_periodic",
    "tv_l1_deconvolve",
]

#: Weight of ``||grad x||_0`` in the latent step (Pan 2014 §6: lambda = 4e-3;
#: ``lambda_grad = 4e-3`` in the authors' demo).
LAMBDA_GRAD = 4e-3
#: Weight of ``||x||_0`` for text images (Pan 2014 §6 / demo ``lambda_pixel = 4e-3``).
#: Natural images use 0 (no intensity term), the default of
#: :func:`~dualdeblur.baselines.l0.l0_blind_deblur`.
LAMBDA_PIXEL_TEXT = 4e-3
#: Penalty growth factor of the half-quadratic splitting (Pan 2014 Alg. 2; Xu et al. 2011).
KAPPA = 2.0
#: Largest penalty of the half-quadratic splitting (Pan 2014 Alg. 2: beta_max = 1e5).
BETA_MAX = 1e5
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


def _fourier_terms(y: np.ndarray, y_f: np.ndarray, kernel: np.ndarray):
    """The fixed terms of the deconvolutions' Fourier-domain updates.

    Parameters
    ----------
    y : (H, W, C) float64 ndarray
        Periodic blurred image.
    y_f : (H, W // 2 + 1, C) complex ndarray
        Its ``rfft2``.
    kernel : (k, k) float64 ndarray, k odd

    Returns
    -------
    shape : (H, W)
    num_data : (H, W // 2 + 1, C) complex ndarray
        ``conj(K) Y``.
    den_data : (H, W // 2 + 1, 1) float ndarray
        ``|K|^2``.
    den_grad : (H, W // 2 + 1, 1) float ndarray
        ``|D|^2`` (:func:`~dualdeblur.baselines.l0.primitives.diff_denominator`).
    """
    shape = y.shape[:2]
    k_f = otf(kernel, shape)[:, :, None]
    return shape, np.conj(k_f) * y_f, np.abs(k_f) ** 2, diff_denominator(shape)[:, :, None]


def _like_input(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """A periodic ``(H2, W2, C)`` result cropped to ``y``'s ``(H, W)`` and layout, float32."""
    x = x[: y.shape[0], : y.shape[1]]
    return (x[:, :, 0] if y.ndim == 2 else x).astype(np.float32)


# ----------------------------------------------------------------------------- latent step
def l0_periodic(
    y: np.ndarray,
    y_f: np.ndarray,
    kernel: np.ndarray,
    lambda_grad: float,
    lambda_pixel: float,
    beta_max: float,
    kappa: float,
) -> np.ndarray:
    """L0 latent step on a periodic image, no checks (the solver of :func:`l0_deconvolve`).

    Parameters
    ----------
    y : (H, W, C) float64 ndarray
        Periodic (already padded) blurred image.
    y_f : (H, W // 2 + 1, C) complex ndarray
        ``scipy.fft.rfft2(y, axes=(0, 1))``.
    kernel : (k, k) float64 ndarray, k odd
    lambda_grad, lambda_pixel, beta_max, kappa : float
        As :func:`l0_deconvolve`; ``lambda_pixel == 0`` skips the intensity loop.

    Returns
    -------
    (H, W, C) float64 ndarray
    """
    shape, num_data, den_data, den_grad = _fourier_terms(y, y_f, kernel)
    x = y.copy()

    def gradient_loop(x, beta_pixel, u_f):
        beta = 2.0 * lambda_grad
        while beta < beta_max:
            h, v = grad_periodic(x)
            small = np.sum(h * h + v * v, axis=2) < lambda_grad / beta  # joint over channels
            h[small] = 0.0
            v[small] = 0.0
            num = num_data + beta * sfft.rfft2(grad_adjoint_periodic(h, v), axes=(0, 1))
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
        Blur kernel (convolution about its centre, see the Conventions of
        :mod:`dualdeblur.baselines.l0`).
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

    Raises
    ------
    TypeError
        A non-float image.
    ValueError
        A bad image shape or range, NaN/inf, a kernel that is not ``(k, k)``
        with ``k`` odd, non-positive weights, ``kappa <= 1``.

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
    y = check_image(blurred, "blurred")
    k = check_kernel(kernel)
    lambda_grad = check_positive_number(lambda_grad, "lambda_grad")
    lambda_pixel = check_positive_number(lambda_pixel, "lambda_pixel", allow_zero=True)
    beta_max = check_positive_number(beta_max, "beta_max")
    if not float(kappa) > 1:
        raise ValueError(f"kappa must be > 1 (penalty growth factor), got {kappa!r}")
    y_pad, y_f = pad_periodic(y, k.shape[0])
    return _like_input(l0_periodic(y_pad, y_f, k, lambda_grad, lambda_pixel, beta_max, kappa), y)


# ----------------------------------------------------------------------------- final step
def _tv_l1_periodic(y: np.ndarray, y_f: np.ndarray, kernel: np.ndarray, lam: float) -> np.ndarray:
    """L1-gradient deconvolution of a periodic ``(H, W, C)`` image (``deblurring_adm_aniso.m``)."""
    shape, num_data, den_data, den_grad = _fourier_terms(y, y_f, kernel)
    x = y.copy()
    h, v = grad_periodic(x)
    beta = 1.0 / lam
    while beta > _TV_BETA_MIN:
        weight = 1.0 / (2.0 * beta)
        t = beta * lam
        wx = np.sign(h) * np.maximum(np.abs(h) - t, 0.0)
        wy = np.sign(v) * np.maximum(np.abs(v) - t, 0.0)
        num = num_data + weight * sfft.rfft2(grad_adjoint_periodic(wx, wy), axes=(0, 1))
        x = sfft.irfft2(num / (den_data + weight * den_grad), s=shape, axes=(0, 1))
        h, v = grad_periodic(x)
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
    y = check_image(blurred, "blurred")
    k = check_kernel(kernel)
    lam = check_positive_number(lambda_tv, "lambda_tv")
    y_pad, y_f = pad_periodic(y, k.shape[0])
    return _like_input(_tv_l1_periodic(y_pad, y_f, k, lam), y)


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
    so colour edges stay in one place (``docs/baselines.md`` compares this with
    separate channels).
    """
    y = check_image(blurred, "blurred")
    k = check_kernel(kernel)
    lam_tv = check_positive_number(lambda_tv, "lambda_tv")
    lam_l0 = check_positive_number(lambda_l0, "lambda_l0")
    weight_ring = check_positive_number(weight_ring, "weight_ring", allow_zero=True)
    y_pad, y_f = pad_periodic(y, k.shape[0])
    h, w = y.shape[:2]
    i_l = _tv_l1_periodic(y_pad, y_f, k, lam_tv)[:h, :w]
    if weight_ring > 0:
        i_0 = l0_periodic(y_pad, y_f, k, lam_l0, 0.0, BETA_MAX, KAPPA)[:h, :w]
        diff = (i_l - i_0).astype(np.float32)
        for ch in range(diff.shape[2]):
            filtered = cv2.bilateralFilter(diff[:, :, ch], -1, float(sigma_range), sigma_space)
            i_l[:, :, ch] -= weight_ring * filtered
    return _like_input(np.clip(i_l, 0.0, 1.0), y)
