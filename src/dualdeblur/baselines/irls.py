"""Uniform-blur reference: IRLS deconvolution with a sparse derivative prior.

The non-blind deconvolution of Levin, Fergus, Durand & Freeman, "Image and
depth from a conventional camera with a coded aperture" (SIGGRAPH 2007),
their ``deconvSps``: for a known uniform kernel ``k`` and blurred image
``B``,

    L = argmin_L  1/2 ||S (k * L) - B||^2
                  + weight * (sum_{f in D1} |f * L|^p + 1/4 sum_{f in D2} |f * L|^p)

with the first derivatives ``D1 = {d_x, d_y}``, the second ones
``D2 = {d_xx, d_yy, d_xy}`` (at a quarter of the weight, as ``deconvSps``),
``p = 0.8``, solved by iteratively reweighted least squares: each
reweighting replaces ``|d|^p`` by the quadratic ``p/2 max(|d_t|, eps)^(p-2) d^2``
around the current estimate (a majoriser, up to a constant) and solves the
normal equations by conjugate gradients.

Boundary model ("valid" convolution, as ``deconvSps``'s mask): the blurred
``(H, W)`` image is the part of ``k * L`` that depends only on the latent
image ``L``, which is larger by the kernel's half-size on every side and
unobserved there (``S`` selects the interior). Nothing is assumed about the
scene beyond the frame, so the borders do not ring; the returned image is
the ``(H, W)`` interior, aligned with `blurred`. :class:`ValidConvolution`
is this operator, usable by the project's solvers
(:func:`dualdeblur.solve.latent.tv_deblur`,
:func:`dualdeblur.solve.natural.hyper_laplacian_deblur`) on the enlarged
domain.

Conventions
-----------
* Images are ``(H, W)`` or ``(H, W, C)`` floats in [0, 1]; colour channels
  are deconvolved independently (one CG over all channels, a block-diagonal
  system).
* ``kernel[r_y + dy, r_x + dx]`` is the weight a point spreads to the pixel
  ``(dx, dy)`` away (convolution; ``r`` the half-sizes), the PSF of
  :meth:`dualdeblur.blur.LensBlur.psf`.
* The data term carries a 1/2, like the rest of the project; ``deconvSps``
  writes ``||k * L - B||^2 + we * w0 * sum |d|^p-weights d^2`` with
  ``w0 = 0.1``, so its ``we`` is ``weight * p / w0`` here (``we = 0.002``
  is ``weight = 2.5e-4``).
"""

from __future__ import annotations

import numpy as np
import scipy.fft

from ..solve.latent import conjugate_gradient

__all__ = [
    "IRLS_EPS",
    "IRLS_EXPONENT",
    "IRLS_WEIGHT",
    "ValidConvolution",
    "irls_deconvolve",
]

#: Weight of the sparse prior for images in [0, 1] (data term with 1/2).
#: ``deconvSps``'s ``we`` of 0.001-0.004 (Levin et al.'s demo) is 1.25e-4 to
#: 5e-4 here; measured on the uniform-blur textures of
#: ``benchmarks/bench_final.py --uniform``.
IRLS_WEIGHT = 5e-4

#: Exponent of the prior (``deconvSps``: ``exp_a = 0.8``).
IRLS_EXPONENT = 0.8

#: Smallest derivative magnitude in the reweighting (``deconvSps``: ``thr_e = 0.01``).
IRLS_EPS = 0.01

#: The first solve's weights: ``deconvSps`` starts with unit weights against
#: ``w0 = 0.1`` in the reweighted solves, i.e. a Gaussian prior 1/w0 times stronger.
_INITIAL_WEIGHT = 10.0

#: Relative weight of the second-derivative terms (``deconvSps``: 0.25).
_SECOND_ORDER = 0.25


def _check_kernel(kernel) -> np.ndarray:
    k = np.asarray(kernel, dtype=np.float64)
    if k.ndim != 2 or k.shape[0] % 2 == 0 or k.shape[1] % 2 == 0:
        raise ValueError(f"kernel must be 2-D with odd sides (kh, kw), got shape {k.shape}")
    if not np.all(np.isfinite(k)):
        raise ValueError("kernel has NaN or inf values; expected a finite PSF")
    if not k.sum() > 0:
        raise ValueError(f"kernel must have a positive sum, got {k.sum()}")
    return k


class ValidConvolution:
    """Uniform blur observed on the interior: ``S (k * L)`` on an enlarged image.

    Parameters
    ----------
    kernel : (kh, kw) float ndarray, odd sides
        The PSF (module Conventions); not normalised here.
    observed_shape : (H, W) tuple of int, pixels
        Size of the blurred image.

    Attributes
    ----------
    shape : (H + 2 r_y, W + 2 r_x)
        The latent image's size (``r = (kh // 2, kw // 2)``); forward and
        adjoint map images of this size (with an optional channel axis) to
        images of this size.
    interior : (slice, slice)
        Where the observed ``(H, W)`` image lies in the enlarged one.

    Notes
    -----
    ``forward(L) = S^T S (k * L)`` (zero outside the interior), ``adjoint(Y)
    = k~ * (S^T S Y)`` with ``k~`` the flipped kernel (correlation), so
    ``<forward(L), Y> = <L, adjoint(Y)>`` exactly: each interior output
    pixel uses latent pixels inside the enlarged image only. Both are one
    FFT product on a padded grid (float64 inside; float32 out for float32
    in, else float64).
    """

    def __init__(self, kernel, observed_shape):
        self.kernel = _check_kernel(kernel)
        h, w = (int(v) for v in observed_shape)
        if h < 1 or w < 1:
            raise ValueError(f"observed_shape must be (H, W) >= 1, got {tuple(observed_shape)}")
        self.radius = (self.kernel.shape[0] // 2, self.kernel.shape[1] // 2)
        ry, rx = self.radius
        self.observed_shape = (h, w)
        self.shape = (h + 2 * ry, w + 2 * rx)
        self.interior = (slice(ry, ry + h), slice(rx, rx + w))
        self._fft_shape = (
            scipy.fft.next_fast_len(self.shape[0] + 2 * ry, real=True),
            scipy.fft.next_fast_len(self.shape[1] + 2 * rx, real=True),
        )
        buf = np.zeros(self._fft_shape)
        buf[: self.kernel.shape[0], : self.kernel.shape[1]] = self.kernel
        self._spec = scipy.fft.rfft2(buf)

    def _check(self, image, what: str) -> np.ndarray:
        a = np.asarray(image, dtype=np.float64)
        if a.ndim not in (2, 3) or a.shape[:2] != self.shape:
            raise ValueError(
                f"{what} must be {self.shape} (H + 2 r_y, W + 2 r_x) with an optional "
                f"channel axis, got shape {a.shape}"
            )
        return a

    @staticmethod
    def _dtype(image):
        dt = np.asarray(image).dtype
        return dt if dt in (np.float32, np.float64) else np.float64

    def _filter(self, a: np.ndarray, spec: np.ndarray) -> np.ndarray:
        """'same'-size linear convolution of ``a`` with the kernel of ``spec``."""
        ry, rx = self.radius
        h, w = self.shape
        s = spec if a.ndim == 2 else spec[..., None]
        out = scipy.fft.irfft2(
            scipy.fft.rfft2(a, s=self._fft_shape, axes=(0, 1)) * s, s=self._fft_shape, axes=(0, 1)
        )
        return out[ry : ry + h, rx : rx + w]

    def forward(self, image) -> np.ndarray:
        """``S^T S (k * L)``: the blur, zero outside the observed interior."""
        full = self._filter(self._check(image, "image"), self._spec)
        out = np.zeros_like(full, dtype=self._dtype(image))
        out[self.interior] = full[self.interior]
        return out

    def adjoint(self, image) -> np.ndarray:
        """``k~ * (S^T S Y)``: correlation with the kernel of the interior of ``Y``."""
        a = self._check(image, "image")
        masked = np.zeros_like(a)
        masked[self.interior] = a[self.interior]
        # correlation = convolution with the flipped kernel: conjugate spectrum, shifted
        ry, rx = self.radius
        h, w = self.shape
        s = np.conj(self._spec) if a.ndim == 2 else np.conj(self._spec)[..., None]
        full = scipy.fft.irfft2(
            scipy.fft.rfft2(masked, s=self._fft_shape, axes=(0, 1)) * s,
            s=self._fft_shape,
            axes=(0, 1),
        )
        full = np.roll(full, (ry, rx), axis=(0, 1))
        return full[:h, :w].astype(self._dtype(image))

    def embed(self, blurred) -> np.ndarray:
        """`blurred` ``(H, W[, C])`` in the enlarged frame, edges replicated outside.

        The values outside the interior do not enter the data term (the
        adjoint masks them); replicated edges make a neutral starting image.
        """
        b = np.asarray(blurred)
        if b.shape[:2] != self.observed_shape:
            raise ValueError(f"blurred must be {self.observed_shape} (H, W), got shape {b.shape}")
        ry, rx = self.radius
        pad = [(ry, ry), (rx, rx)] + [(0, 0)] * (b.ndim - 2)
        return np.pad(b, pad, mode="edge")

    def crop(self, image) -> np.ndarray:
        """The observed ``(H, W[, C])`` interior of an enlarged image."""
        return np.asarray(image)[self.interior]

    def reach(self) -> float:
        """Largest offset of the kernel, pixels (for ``fourier_preconditioner``)."""
        return float(max(self.radius))

    def psf(self, pixels, radius: int) -> np.ndarray:
        """The kernel on a ``(2 radius + 1)^2`` patch for each pixel (it is uniform)."""
        n = len(np.asarray(pixels).reshape(-1, 2))
        radius = int(radius)
        size = 2 * radius + 1
        out = np.zeros((n, size, size), np.float32)
        ry, rx = self.radius
        kh, kw = self.kernel.shape
        y0, x0 = radius - ry, radius - rx
        ys0, xs0 = max(-y0, 0), max(-x0, 0)
        ys1, xs1 = min(kh, size - y0), min(kw, size - x0)
        out[:, y0 + ys0 : y0 + ys1, x0 + xs0 : x0 + xs1] = self.kernel[ys0:ys1, xs0:xs1]
        return out


# --------------------------------------------------------------------------- derivatives
def _derivatives(x: np.ndarray) -> list[np.ndarray]:
    """'valid' first and second differences: d_x, d_y, d_xx, d_yy, d_xy."""
    return [
        x[:, 1:] - x[:, :-1],
        x[1:] - x[:-1],
        x[:, 2:] - 2.0 * x[:, 1:-1] + x[:, :-2],
        x[2:] - 2.0 * x[1:-1] + x[:-2],
        x[1:, 1:] - x[1:, :-1] - x[:-1, 1:] + x[:-1, :-1],
    ]


def _derivatives_adjoint(ds: list[np.ndarray], shape) -> np.ndarray:
    """Exact adjoint of :func:`_derivatives` (sum over the five filters)."""
    dx, dy, dxx, dyy, dxy = ds
    out = np.zeros(shape + dx.shape[2:], dx.dtype)
    out[:, 1:] += dx
    out[:, :-1] -= dx
    out[1:] += dy
    out[:-1] -= dy
    out[:, 2:] += dxx
    out[:, 1:-1] -= 2.0 * dxx
    out[:, :-2] += dxx
    out[2:] += dyy
    out[1:-1] -= 2.0 * dyy
    out[:-2] += dyy
    out[1:, 1:] += dxy
    out[1:, :-1] -= dxy
    out[:-1, 1:] -= dxy
    out[:-1, :-1] += dxy
    return out


_ORDER_WEIGHTS = (1.0, 1.0, _SECOND_ORDER, _SECOND_ORDER, _SECOND_ORDER)


# --------------------------------------------------------------------------- solver
def irls_deconvolve(
    blurred,
    kernel,
    *,
    weight: float = IRLS_WEIGHT,
    exponent: float = IRLS_EXPONENT,
    iterations: int = 2,
    cg_iter: int = 200,
    cg_tol: float = 1e-4,
    eps: float = IRLS_EPS,
) -> np.ndarray:
    """Non-blind uniform deconvolution by IRLS with a sparse prior (Levin et al. 2007).

    Parameters
    ----------
    blurred : (H, W) or (H, W, C) float ndarray, values in [0, 1]
        The blurred image, the "valid" part of ``kernel * L`` (module
        docstring).
    kernel : (kh, kw) float ndarray, odd sides
        The PSF (module Conventions), normalised here to sum 1.
    weight : float
        Weight of the prior (> 0) per unit ``|d|^p`` for images in [0, 1],
        data term with 1/2; default :data:`IRLS_WEIGHT`.
    exponent : float
        ``p`` in (0, 2]; default :data:`IRLS_EXPONENT` = 0.8.
    iterations : int
        Reweightings after the initial Gaussian-prior solve (>= 0;
        ``deconvSps``: 2).
    cg_iter : int
        Most CG iterations per solve (>= 1; ``deconvSps``: 200).
    cg_tol : float
        Each solve stops at relative residual `cg_tol` (> 0).
    eps : float
        Floor of ``|d|`` in the weights (> 0, image units per pixel;
        ``deconvSps``: 0.01).

    Returns
    -------
    float32 ndarray, shape of `blurred`
        The latent image's observed interior (not clipped).

    Raises
    ------
    ValueError
        `blurred` not (H, W) or (H, W, C), or NaN/inf in it; `kernel` not
        2-D with odd sides, not finite, or with a non-positive sum;
        `weight`, `cg_tol` or `eps` not > 0; `exponent` outside (0, 2];
        `iterations` < 0 or `cg_iter` < 1.

    Notes
    -----
    With ``A = ValidConvolution(kernel, (H, W))`` on the enlarged image and
    the derivative filters ``f`` with order weights ``c_f`` (1 for the first
    derivatives, 1/4 for the second), each solve is

        (A^T A + weight * p * sum_f c_f f^T W_f f) L = A^T B,
        W_f = max(|f * L_t|, eps)^(p - 2)

    (``W_f = 10`` everywhere in the first solve: ``deconvSps``'s unit
    weights against its ``w0 = 0.1``), by CG warm-started from the previous
    solve. A fixed number of reweightings, as in ``deconvSps``: it is the
    reference method, not tuned here beyond its weight.
    """
    b = np.asarray(blurred)
    if not np.issubdtype(b.dtype, np.floating):
        b = b.astype(np.float64)
    if b.ndim not in (2, 3):
        raise ValueError(f"blurred must be (H, W) or (H, W, C), got shape {b.shape}")
    if not np.all(np.isfinite(b)):
        raise ValueError("blurred has NaN or inf values; expected a finite image")
    k = _check_kernel(kernel)
    k = k / k.sum()
    for name, val in (("weight", weight), ("cg_tol", cg_tol), ("eps", eps)):
        if not (np.isfinite(val) and val > 0):
            raise ValueError(f"{name} must be finite and > 0, got {val}")
    p = float(exponent)
    if not (0.0 < p <= 2.0):
        raise ValueError(f"exponent must be in (0, 2], got {exponent}")
    if int(iterations) != iterations or iterations < 0:
        raise ValueError(f"iterations must be an integer >= 0, got {iterations}")
    if int(cg_iter) != cg_iter or cg_iter < 1:
        raise ValueError(f"cg_iter must be an integer >= 1, got {cg_iter}")

    op = ValidConvolution(k, b.shape[:2])
    b_ext = op.embed(b).astype(np.float64)
    rhs = np.asarray(op.adjoint(b_ext), np.float64)
    x = b_ext.copy()
    wp = float(weight) * p
    weights = [np.full(d.shape, _INITIAL_WEIGHT) for d in _derivatives(x)]
    for t in range(int(iterations) + 1):
        if t > 0:
            weights = [np.maximum(np.abs(d), eps) ** (p - 2.0) for d in _derivatives(x)]
        coeffs = [wp * c * w for c, w in zip(_ORDER_WEIGHTS, weights, strict=True)]

        def normal(v, coeffs=coeffs):
            out = np.asarray(op.adjoint(op.forward(v)), np.float64)
            ds = [c * d for c, d in zip(coeffs, _derivatives(v), strict=True)]
            return out + _derivatives_adjoint(ds, op.shape)

        x, _ = conjugate_gradient(normal, rhs, x, max_iter=int(cg_iter), tol=float(cg_tol))
    return op.crop(x).astype(np.float32)
