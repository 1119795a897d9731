"""Latent-image step of DL-BMD: TV-regularised non-blind deblurring (thesis Eq. 5.18).

Given a blur operator ``M`` of one lens (depth, COR, poses and MDF fixed) and
its blurred image ``B``, the latent (sharp) image is

    L = argmin_L  1/2 ||M L - B||^2 + lambda * TV(L)

with the isotropic total variation ``TV(L) = sum_i ||(grad L)_i||_2``
(supplement S2f: ``lambda = 0.005`` on ``||M L - B||^2`` without the 1/2, thesis
Eq. 5.18, i.e. ``lambda = 0.0025`` here, for images in [0, 1]). It is solved by
ADMM (Boyd et al. 2011) with the split ``z = grad L``; the quadratic
``L``-update is solved by conjugate gradients. Only ``forward`` and
``adjoint`` of the operator are used (:class:`dualdeblur.operators.BlurOperator`), so a
:class:`dualdeblur.blur.LensBlur` or any wrapper with the same two methods can
be passed in.

The step is initialised (first scale, first iteration) from shock-filtered
blurred images (thesis §5.4.1), :func:`shock_filter`.

Conventions
-----------
* Images are ``(H, W)`` or ``(H, W, C)`` float arrays; the result is float32.
* Gradients are stacked ``(2, H, W[, C])``: index 0 is the horizontal
  difference (along x, columns), index 1 the vertical one (along y, rows).
  Forward differences, zero on the last column / row (Neumann boundary).
* TV is isotropic within a channel and **separate over channels** by default
  (``TV(L) = sum_c TV(L_c)``), so that a grey image copied into three channels
  has the same minimiser as the grey image and one weight serves both;
  ``vectorial=True`` couples the channels (colour TV, ``sqrt`` over the two
  directions and all channels), which keeps edges aligned across channels.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import scipy.fft
from scipy import ndimage

from ..operators import BlurOperator

__all__ = [
    "TV_WEIGHT",
    "conjugate_gradient",
    "fourier_preconditioner",
    "gradient",
    "gradient_adjoint",
    "shock_filter",
    "total_variation",
    "tv_deblur",
]

#: TV weight of the latent-image step for images in [0, 1], with the data term
#: written ``1/2 ||M L - B||^2``: the supplement's 0.005 (S2f) is for thesis
#: Eq. 5.18, ``||M L - B||^2 + 0.005 ||grad L||_1`` (no 1/2), i.e. 0.0025 here.
TV_WEIGHT = 0.0025

#: Default ADMM penalty as a multiple of the TV weight (``rho = RHO_PER_WEIGHT * tv_weight``);
#: measured on the motorcycle oracle, docs/latent.md.
RHO_PER_WEIGHT = 4.0

_TINY = 1e-12


# --------------------------------------------------------------------------- gradients
def _float_array(img, what: str) -> np.ndarray:
    a = np.asarray(img)
    if not np.issubdtype(a.dtype, np.floating):
        a = a.astype(np.float64)
    if a.ndim not in (2, 3):
        raise ValueError(f"{what} must be (H, W) or (H, W, C), got shape {a.shape}")
    return a


def gradient(img) -> np.ndarray:
    """Forward-difference image gradient with a Neumann boundary.

    Parameters
    ----------
    img : (H, W) or (H, W, C) float ndarray

    Returns
    -------
    (2, H, W) or (2, H, W, C) ndarray, same float dtype as `img` (float64 for
    integer input). ``g[0]`` is the horizontal difference
    ``I[y, x + 1] - I[y, x]`` (0 on the last column), ``g[1]`` the vertical
    one ``I[y + 1, x] - I[y, x]`` (0 on the last row).
    """
    a = _float_array(img, "image")
    g = np.zeros((2,) + a.shape, a.dtype)
    np.subtract(a[:, 1:], a[:, :-1], out=g[0, :, :-1])
    np.subtract(a[1:], a[:-1], out=g[1, :-1])
    return g


def gradient_adjoint(g) -> np.ndarray:
    """Exact adjoint of :func:`gradient` (minus the divergence).

    Parameters
    ----------
    g : (2, H, W) or (2, H, W, C) float ndarray

    Returns
    -------
    (H, W) or (H, W, C) ndarray, same float dtype as `g`.

    Notes
    -----
    ``<gradient(I), g> = <I, gradient_adjoint(g)>`` for all ``I`` and ``g``.
    The entries of ``g[0]`` on the last column and of ``g[1]`` on the last row
    multiply the identically-zero boundary differences, so they are ignored.
    """
    g = np.asarray(g)
    if not np.issubdtype(g.dtype, np.floating):
        g = g.astype(np.float64)
    if g.ndim not in (3, 4) or g.shape[0] != 2:
        raise ValueError(f"gradient must be (2, H, W) or (2, H, W, C), got shape {g.shape}")
    out = np.zeros(g.shape[1:], g.dtype)
    gx = g[0, :, :-1]
    gy = g[1, :-1]
    out[:, :-1] -= gx
    out[:, 1:] += gx
    out[:-1] -= gy
    out[1:] += gy
    return out


def _magnitude(g: np.ndarray, vectorial: bool) -> np.ndarray:
    """Per-pixel gradient norm: over directions (and channels when vectorial)."""
    sq = g[0] * g[0] + g[1] * g[1]
    if vectorial and sq.ndim == 3:
        sq = sq.sum(axis=2, keepdims=True)
    return np.sqrt(sq)


def total_variation(img, *, vectorial: bool = False) -> float:
    """Isotropic total variation ``sum_i ||(grad I)_i||_2``.

    Parameters
    ----------
    img : (H, W) or (H, W, C) float ndarray
    vectorial : bool
        For colour images, couple the channels (norm over both directions and
        all channels per pixel) instead of summing per-channel TVs.

    Returns
    -------
    float, in image units times pixels (e.g. a unit step across a ``W``-pixel
    wide grey image has TV ``W``).
    """
    g = gradient(np.asarray(img, dtype=np.float64))
    mag = _magnitude(g, vectorial)
    return float(mag.sum())


def _shrink(v: np.ndarray, threshold: float, vectorial: bool) -> np.ndarray:
    """Proximal map of ``threshold * sum_i ||v_i||_2`` (isotropic soft threshold)."""
    mag = _magnitude(v, vectorial)
    scale = np.maximum(1.0 - threshold / np.maximum(mag, _TINY), 0.0)
    return v * scale


def _project(v: np.ndarray, radius: float, vectorial: bool) -> np.ndarray:
    """Projection onto the per-pixel balls ``||v_i|| <= radius`` (``v - shrink(v)``)."""
    mag = _magnitude(v, vectorial)
    return v * (radius / np.maximum(np.maximum(mag, radius), _TINY))


# --------------------------------------------------------------------------- CG
def conjugate_gradient(
    apply_A: Callable[[np.ndarray], np.ndarray],
    b: np.ndarray,
    x0: np.ndarray,
    *,
    max_iter: int,
    tol: float,
    Ax0: np.ndarray | None = None,
    return_Ax: bool = False,
    preconditioner: Callable[[np.ndarray], np.ndarray] | None = None,
) -> tuple[np.ndarray, int] | tuple[np.ndarray, int, np.ndarray]:
    """Conjugate gradients for ``A x = b`` with a symmetric positive definite ``A``.

    Parameters
    ----------
    apply_A : callable
        ``apply_A(x) -> A x`` on arrays of the shape of `b`.
    b : ndarray, any shape
        Right-hand side.
    x0 : ndarray, shape of `b`
        Starting point (warm start).
    max_iter : int
        Most iterations (applications of ``A``); 0 returns `x0`.
    tol : float
        Stop when ``||b - A x|| <= tol * ||b||``.
    Ax0 : ndarray, shape of `b`, optional
        ``A x0`` if the caller has it (e.g. from the previous solve with the
        same ``A``): saves the application of ``A`` for the initial residual.
    return_Ax : bool
        Also return ``A x`` of the result, for the next warm start's `Ax0`.
        It is ``b - r`` with the recurrence residual ``r``, i.e. no extra
        application of ``A`` (exact in exact arithmetic).
    preconditioner : callable, optional
        ``preconditioner(r) -> z``, a symmetric positive definite approximation
        of ``A^{-1}`` (preconditioned CG, Saad Alg. 9.1); default none.

    Returns
    -------
    x : float64 ndarray, shape of `b`
    n_iter : int
        Iterations run (0 if `x0` already met the tolerance).
    Ax : float64 ndarray, shape of `b`
        Only with ``return_Ax``: ``A x``.

    Notes
    -----
    Hestenes–Stiefel recurrences (Saad, *Iterative Methods for Sparse Linear
    Systems*, Alg. 6.18) on flattened arrays, state and inner products in
    float64. One application of ``A`` per iteration plus one for the initial
    residual (none with `Ax0`).
    """
    b = np.asarray(b, dtype=np.float64)
    x = np.array(x0, dtype=np.float64, copy=True)
    if x.shape != b.shape:
        raise ValueError(f"x0 must have the shape of b {b.shape}, got {x.shape}")
    if max_iter < 0:
        raise ValueError(f"max_iter must be >= 0, got {max_iter}")
    if not tol > 0:
        raise ValueError(f"tol must be > 0, got {tol}")
    bnorm = float(np.linalg.norm(b))
    if bnorm == 0.0:
        zero = np.zeros_like(b)
        return (zero, 0, zero.copy()) if return_Ax else (zero, 0)
    if Ax0 is None:
        if max_iter == 0 and not return_Ax:
            return x, 0
        Ax = np.asarray(apply_A(x), dtype=np.float64)
    else:
        Ax = np.asarray(Ax0, dtype=np.float64)
        if Ax.shape != b.shape:
            raise ValueError(f"Ax0 must have the shape of b {b.shape}, got {Ax.shape}")
    r = b - Ax
    rr = float(np.vdot(r, r))
    stop = (tol * bnorm) ** 2

    def precondition(res):
        return res if preconditioner is None else np.asarray(preconditioner(res), np.float64)

    z = precondition(r)
    rz = float(np.vdot(r, z))
    p = z.copy()
    k = 0
    while k < max_iter and rr > stop and rz > 0.0:
        Ap = np.asarray(apply_A(p), dtype=np.float64)
        pAp = float(np.vdot(p, Ap))
        if pAp <= 0.0:  # not positive definite along p (or exactly solved)
            break
        alpha = rz / pAp
        x += alpha * p
        r -= alpha * Ap
        rr = float(np.vdot(r, r))
        k += 1
        if k == max_iter or rr <= stop:
            break
        z = precondition(r)
        rz_new = float(np.vdot(r, z))
        p *= rz_new / rz
        p += z
        rz = rz_new
    if return_Ax:
        return x, k, b - r
    return x, k


# --------------------------------------------------------------------------- preconditioner
def fourier_preconditioner(
    op, rho: float, *, probes: int = 3
) -> Callable[[np.ndarray], np.ndarray]:
    """An approximate inverse of ``M^T M + rho grad^T grad`` by one FFT.

    The blur is taken as one convolution whose power spectrum ``|K|^2`` is
    the mean of the operator's PSFs' at a ``probes x probes`` grid over the
    image; ``|D|^2`` is the forward-difference gradient's. The inverse
    ``E^T F^{-1} (|K|^2 + rho |D|^2)^{-1} F E`` (``E`` zero-pads the image
    by the blur's reach) is symmetric positive definite, and exact for a
    uniform blur away from the borders, so preconditioned CG needs few
    iterations where the blur is nearly uniform (Krishnan and Fergus, NIPS
    2009, solve the uniform case by this division alone).

    Parameters
    ----------
    op : BlurOperator with ``psf(pixels, radius)`` and ``reach()``
        E.g. :class:`dualdeblur.blur.LensBlur`.
    rho : float
        Weight of ``grad^T grad`` (> 0).
    probes : int
        PSFs per image axis (>= 1).

    Returns
    -------
    callable
        ``apply(r) -> z`` on ``(H, W)`` or ``(H, W, C)`` arrays (float64 out).
    """
    rho = float(rho)
    if not (np.isfinite(rho) and rho > 0):
        raise ValueError(f"rho must be > 0, got {rho}")
    if int(probes) != probes or probes < 1:
        raise ValueError(f"probes must be an integer >= 1, got {probes}")
    h, w = op.shape
    radius = int(np.ceil(op.reach())) + 2
    xs = np.rint(np.linspace(0, w - 1, probes + 2)[1:-1])
    ys = np.rint(np.linspace(0, h - 1, probes + 2)[1:-1])
    pixels = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2).astype(np.int64)
    psfs = np.asarray(op.psf(pixels, radius), np.float32)
    size = (
        scipy.fft.next_fast_len(h + 2 * radius, real=True),
        scipy.fft.next_fast_len(w + 2 * radius, real=True),
    )
    kern = np.zeros((len(psfs),) + size, np.float32)
    kern[:, : 2 * radius + 1, : 2 * radius + 1] = psfs
    kern = np.roll(kern, (-radius, -radius), axis=(1, 2))  # centre on pixel (0, 0)
    spec = scipy.fft.rfft2(kern)
    power = np.mean(spec.real**2 + spec.imag**2, axis=0)
    fy = np.fft.fftfreq(size[0])[:, None]
    fx = np.fft.rfftfreq(size[1])[None, :]
    d2 = 4.0 - 2.0 * np.cos(2 * np.pi * fy) - 2.0 * np.cos(2 * np.pi * fx)
    inv = (1.0 / (power + rho * d2)).astype(np.float32)

    def apply(r: np.ndarray) -> np.ndarray:
        r = np.asarray(r)
        buf = np.zeros(size + r.shape[2:], np.float32)
        buf[:h, :w] = r
        spec = scipy.fft.rfft2(buf, axes=(0, 1))
        spec *= inv if r.ndim == 2 else inv[..., None]
        out = scipy.fft.irfft2(spec, s=size, axes=(0, 1))
        return np.asarray(out[:h, :w], np.float64)

    return apply


# --------------------------------------------------------------------------- ADMM
def _check_operator(op) -> None:
    if not (callable(getattr(op, "forward", None)) and callable(getattr(op, "adjoint", None))):
        raise TypeError(
            "op must have .forward(x) and .adjoint(y) methods on images "
            f"(e.g. dualdeblur.blur.LensBlur), got {type(op).__name__}"
        )


def _check_finite(a: np.ndarray, what: str) -> None:
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{what} has NaN or inf values; expected a finite image")


def _problem(op, blurred, x0) -> tuple[np.ndarray, np.ndarray]:
    """Checked float64 copies of `blurred` and the start `x0` (default `blurred`).

    Raises the one-line errors of the non-blind solvers: an operator without
    ``forward``/``adjoint``, an operator for another image size, NaN or inf,
    a start of another shape.
    """
    _check_operator(op)
    b = _float_array(blurred, "blurred").astype(np.float64)
    _check_finite(b, "blurred")
    op_shape = getattr(op, "shape", None)
    if op_shape is not None and tuple(op_shape) != b.shape[:2]:
        raise ValueError(
            f"operator is for {tuple(op_shape)} (H, W) images but blurred has shape {b.shape}; "
            "use the operator of this lens at this scale"
        )
    if x0 is None:
        x = b.copy()
    else:
        x = np.asarray(x0, dtype=np.float64)
        if x.shape != b.shape:
            raise ValueError(f"x0 must have the shape of blurred {b.shape}, got {x.shape}")
        _check_finite(x, "x0")
        x = x.copy()
    return b, x


def tv_deblur(
    op: BlurOperator,
    blurred,
    *,
    tv_weight: float = TV_WEIGHT,
    x0=None,
    rho: float | None = None,
    max_iter: int = 20,
    cg_iter: int = 2,
    tol: float = 1e-3,
    cg_tol: float | None = None,
    vectorial: bool = False,
    preconditioner: Callable[[float], Callable[[np.ndarray], np.ndarray]] | None = None,
    callback: Callable[[int, np.ndarray, dict], bool | None] | None = None,
) -> np.ndarray:
    """TV-regularised non-blind deblurring by ADMM (thesis Eq. 5.18, supplement S2f).

    Parameters
    ----------
    op : BlurOperator
        The blur ``M``: ``op.forward`` and ``op.adjoint`` on images of the
        shape of `blurred` (e.g. :class:`dualdeblur.blur.LensBlur`). If it has
        a ``shape`` attribute, it must be the ``(H, W)`` of `blurred`.
    blurred : (H, W) or (H, W, C) float ndarray, values in [0, 1]
        The blurred image ``B``.
    tv_weight : float
        ``lambda`` >= 0; default :data:`TV_WEIGHT` = 0.0025 (S2f's 0.005 without
        the 1/2), for images in [0, 1] and the data term ``1/2 ||M L - B||^2``.
    x0 : ndarray, shape of `blurred`, optional
        Starting latent image (warm start, e.g. the previous DL-BMD
        iteration's); default `blurred`.
    rho : float, optional
        ADMM penalty ``rho`` > 0; default ``RHO_PER_WEIGHT * tv_weight``
        (= 4 * tv_weight; 1e-3 when ``tv_weight`` is 0), so the soft threshold
        ``tv_weight / rho`` is 0.25.
    max_iter : int
        Most ADMM iterations (>= 1).
    cg_iter : int
        Most conjugate-gradient iterations per ``L``-update (>= 1), each one
        ``op.forward`` plus one ``op.adjoint``.
    tol : float
        Relative tolerance (> 0) of the ADMM primal and dual residuals (see
        Notes).
    cg_tol : float, optional
        Each CG solve stops at ``||rhs - A L|| <= cg_tol * ||rhs||`` (or after
        `cg_iter` iterations); default ``tol / 10``. The right-hand side is
        dominated by ``M^T B``, much larger than the gradients the ADMM test
        looks at, so the inner tolerance must be tighter than `tol`.
    vectorial : bool
        Colour TV coupling the channels; default per-channel TV (module
        Conventions).
    preconditioner : callable, optional
        ``preconditioner(rho) -> apply``, ``apply(r)`` an approximate inverse
        of ``M^T M + rho grad^T grad`` (e.g.
        :meth:`dualdeblur.patchblur.PatchBlur.preconditioner`): the
        ``L``-updates run preconditioned CG. Default plain CG.
    callback : callable, optional
        ``callback(k, latent, info)`` after ADMM iteration ``k`` (from 1), with
        ``latent`` the current float64 estimate (do not modify) and ``info`` a
        dict with ``primal_residual``, ``dual_residual``, ``eps_primal``,
        ``eps_dual``, ``cg_iterations``. Returning True stops the solver.

    Returns
    -------
    float32 ndarray, shape of `blurred`
        The latent image (not clipped to [0, 1]).

    Raises
    ------
    TypeError
        `op` lacks ``forward`` / ``adjoint``.
    ValueError
        Shape mismatch between `op`, `blurred` and `x0`; NaN or inf in the
        inputs; a non-positive `rho` or `tol`, negative `tv_weight`, or
        iteration caps < 1.

    Notes
    -----
    Scaled-form ADMM (Boyd et al. 2011, §3.1.1, §6.4.1) for
    ``min 1/2 ||M L - B||^2 + lambda ||z||_{2,1}`` subject to ``z = grad L``:

    1. ``L <- argmin 1/2 ||M L - B||^2 + rho/2 ||grad L - z + u||^2``, i.e.
       ``(M^T M + rho grad^T grad) L = M^T B + rho grad^T (z - u)``, solved by
       at most `cg_iter` CG iterations warm-started from the previous ``L``;
    2. ``z <- shrink(grad L + u, lambda / rho)``, the isotropic soft threshold
       ``v max(1 - t / |v|, 0)`` per pixel (per channel, or over channels
       when `vectorial`);
    3. ``u <- u + grad L - z``.

    Stopping (Boyd §3.3.1 with relative tolerances): primal residual
    ``r = ||grad L - z||``, dual residual ``s = rho ||grad^T (z - z_prev)||``;
    stop when ``r <= tol * max(||grad L||, ||z||)`` and
    ``s <= tol * rho ||grad^T u||``, or after `max_iter` iterations. Start:
    ``L = x0``, ``z = grad x0``, ``u = 0``.

    Each ADMM iteration costs up to ``cg_iter`` forward/adjoint pairs: the
    normal operator applied to ``L`` is carried from one CG solve to the next
    (``Ax0``), so only the first solve spends one more on its residual. The
    defaults (``max_iter=20, cg_iter=2, rho=4*tv_weight``) were chosen on
    the motorcycle oracle (docs/latent.md): they reach the converged PSNR
    (+7.9 dB) at half the cost of 5 CG iterations; 10 iterations give 97 %
    of it. When `x0` is given, ``u``
    starts as the projection of ``grad x0`` onto the balls of radius
    ``lambda / rho`` (the dual of a converged solution), else at 0.
    """
    b, x = _problem(op, blurred, x0)
    lam = float(tv_weight)
    if not (np.isfinite(lam) and lam >= 0):
        raise ValueError(f"tv_weight must be finite and >= 0, got {tv_weight}")
    if rho is None:
        rho = RHO_PER_WEIGHT * lam if lam > 0 else 1e-3
    rho = float(rho)
    if not (np.isfinite(rho) and rho > 0):
        raise ValueError(f"rho must be finite and > 0, got {rho}")
    for name, val in (("max_iter", max_iter), ("cg_iter", cg_iter)):
        if int(val) != val or val < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {val}")
    if not (np.isfinite(tol) and tol > 0):
        raise ValueError(f"tol must be > 0, got {tol}")
    cg_tol = 0.1 * tol if cg_tol is None else float(cg_tol)
    if not (np.isfinite(cg_tol) and cg_tol > 0):
        raise ValueError(f"cg_tol must be > 0, got {cg_tol}")

    mtb = np.asarray(op.adjoint(b.astype(np.float32)), dtype=np.float64)
    if mtb.shape != b.shape:
        raise ValueError(
            f"op.adjoint returned shape {mtb.shape} for blurred of shape {b.shape}; "
            "expected the same shape"
        )

    # The TV variables (z, u and the gradients) are float32 like the operator's images:
    # half the memory traffic of float64, and RGB gradient stacks small enough for the
    # allocator to recycle (fresh memory is slow to touch). CG keeps float64.
    def normal(v: np.ndarray) -> np.ndarray:
        v32 = v.astype(np.float32)
        out = np.asarray(op.adjoint(op.forward(v32)), dtype=np.float64)
        out += rho * gradient_adjoint(gradient(v32))
        return out

    apply_p = None if preconditioner is None else preconditioner(rho)
    z = gradient(x.astype(np.float32))
    u = _project(z, lam / rho, vectorial) if x0 is not None else np.zeros_like(z)
    nx = None  # (M^T M + rho grad^T grad) x, carried from one CG solve to the next
    for k in range(1, int(max_iter) + 1):
        rhs = mtb + rho * gradient_adjoint(z - u)
        x, n_cg, nx = conjugate_gradient(
            normal,
            rhs,
            x,
            max_iter=int(cg_iter),
            tol=cg_tol,
            Ax0=nx,
            return_Ax=True,
            preconditioner=apply_p,
        )
        gx = gradient(x.astype(np.float32))
        z_prev = z
        v = gx + u
        z = _shrink(v, lam / rho, vectorial)
        u = v - z
        r = float(np.linalg.norm(gx - z))
        s = rho * float(np.linalg.norm(gradient_adjoint(z - z_prev)))
        eps_pri = tol * max(float(np.linalg.norm(gx)), float(np.linalg.norm(z))) + _TINY
        eps_dual = tol * rho * float(np.linalg.norm(gradient_adjoint(u))) + _TINY
        if callback is not None:
            info = {
                "primal_residual": r,
                "dual_residual": s,
                "eps_primal": eps_pri,
                "eps_dual": eps_dual,
                "cg_iterations": n_cg,
            }
            if callback(k, x, info):
                break
        if r <= eps_pri and s <= eps_dual:
            break
    return x.astype(np.float32)


# --------------------------------------------------------------------------- shock filter
def _minmod(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.where(a * b > 0, np.sign(a) * np.minimum(np.abs(a), np.abs(b)), 0.0)


def shock_filter(img, *, iterations: int = 10, dt: float = 0.25, sigma: float = 1.0) -> np.ndarray:
    """Osher–Rudin shock filter: sharpen blurred edges into steps.

    Initialises the latent images of DL-BMD ("latent images = shock-filtered
    blurred images", thesis §5.4.1).

    Parameters
    ----------
    img : (H, W) or (H, W, C) float ndarray, values in [0, 1]
    iterations : int
        Explicit time steps (>= 0).
    dt : float
        Time step, 0 < dt <= 0.5 (the stability bound of the minmod scheme on
        a unit grid).
    sigma : float, pixels
        Standard deviation of the Gaussian pre-smoothing of the image whose
        second derivative decides the sign (0: none).

    Returns
    -------
    float32 ndarray, shape of `img`, values within the range of `img` (so in
    [0, 1] for an input in [0, 1]).

    Notes
    -----
    Iterates ``I <- I - dt * sign(D_etaeta(G_sigma * I)) * |grad I|``
    (Osher & Rudin 1990, with the Gaussian pre-smoothing of Alvarez & Mazorra
    1994): on the bright side of an edge (second derivative along the
    gradient direction ``eta`` < 0) the image dilates, on the dark side it
    erodes, so the edge becomes a step at the inflection point.
    ``D_etaeta = (Ix^2 Ixx + 2 Ix Iy Ixy + Iy^2 Iyy) / |grad|^2`` from central
    differences of the smoothed image; ``|grad I|`` is the minmod (upwind,
    TVD) gradient of the unsmoothed image, so no new extrema appear. Colour
    channels are filtered independently; borders are replicated.
    """
    a = _float_array(img, "image")
    _check_finite(a, "image")
    if int(iterations) != iterations or iterations < 0:
        raise ValueError(f"iterations must be an integer >= 0, got {iterations}")
    if not (0 < dt <= 0.5):
        raise ValueError(f"dt must be in (0, 0.5] for stability, got {dt}")
    if not (np.isfinite(sigma) and sigma >= 0):
        raise ValueError(f"sigma must be >= 0 pixels, got {sigma}")
    x = a.astype(np.float64)
    lo, hi = float(x.min()), float(x.max())
    smooth_sigma = (sigma, sigma) + (0,) * (x.ndim - 2)
    for _ in range(int(iterations)):
        s = ndimage.gaussian_filter(x, smooth_sigma, mode="nearest") if sigma > 0 else x
        sp = np.pad(s, [(1, 1), (1, 1)] + [(0, 0)] * (x.ndim - 2), mode="edge")
        sx = 0.5 * (sp[1:-1, 2:] - sp[1:-1, :-2])
        sy = 0.5 * (sp[2:, 1:-1] - sp[:-2, 1:-1])
        sxx = sp[1:-1, 2:] - 2 * s + sp[1:-1, :-2]
        syy = sp[2:, 1:-1] - 2 * s + sp[:-2, 1:-1]
        sxy = 0.25 * (sp[2:, 2:] - sp[2:, :-2] - sp[:-2, 2:] + sp[:-2, :-2])
        d_etaeta = (sx * sx * sxx + 2 * sx * sy * sxy + sy * sy * syy) / np.maximum(
            sx * sx + sy * sy, _TINY
        )
        xp = np.pad(x, [(1, 1), (1, 1)] + [(0, 0)] * (x.ndim - 2), mode="edge")
        gx = _minmod(xp[1:-1, 2:] - x, x - xp[1:-1, :-2])
        gy = _minmod(xp[2:, 1:-1] - x, x - xp[:-2, 1:-1])
        x = x - dt * np.sign(d_etaeta) * np.sqrt(gx * gx + gy * gy)
    return np.clip(x, lo, hi).astype(np.float32)


#: Weight of the L0 gradient prior of the intermediate latent images (Xu et
#: al. 2013, Pan et al. 2016 use 4e-3 for images in [0, 1]).
L0_WEIGHT = 4e-3


def l0_deblur(
    op: BlurOperator,
    blurred,
    *,
    weight: float = L0_WEIGHT,
    x0=None,
    beta_max: float = 1e3,
    kappa: float = 2.0,
    cg_iter: int = 4,
) -> np.ndarray:
    """Intermediate latent image with an L0 gradient prior (edge prediction).

    ``min_L 1/2 ||M L - B||^2 + weight * #{i : (grad L)_i != 0}`` by
    half-quadratic splitting (Xu, Zheng & Jia, CVPR 2013): alternate the hard
    threshold ``g = grad L`` where ``|grad L|^2 > 2 weight / beta`` (else 0)
    with the quadratic step ``(M^T M + beta grad^T grad) L = M^T B + beta
    grad^T g`` (CG, warm-started), for ``beta = 2 weight, 2 kappa weight, ...``
    up to ``beta_max``. It keeps salient edges and flattens the rest, the
    image that MDF estimation needs; the final images use :func:`tv_deblur`.

    Parameters
    ----------
    op : BlurOperator
    blurred : (H, W) float ndarray in [0, 1]
    weight : float > 0
    x0 : optional start (default ``blurred``)
    beta_max, kappa : continuation of the splitting weight
    cg_iter : int, CG iterations per quadratic step

    Returns
    -------
    (H, W) float32 ndarray
    """
    _check_operator(op)
    b = _float_array(blurred, "blurred").astype(np.float64)
    _check_finite(b, "blurred")
    if not (np.isfinite(weight) and weight > 0):
        raise ValueError(f"weight must be > 0, got {weight}")
    if kappa <= 1:
        raise ValueError(f"kappa must be > 1, got {kappa}")
    x = b.copy() if x0 is None else np.asarray(x0, np.float64).copy()
    if x.shape != b.shape:
        raise ValueError(f"x0 must have the shape of blurred {b.shape}, got {x.shape}")
    mtb = np.asarray(op.adjoint(b.astype(np.float32)), np.float64)
    beta = 2.0 * weight
    while beta <= beta_max:
        gx = gradient(x)
        mag2 = np.sum(gx**2, axis=0)
        g = np.where(mag2 > 2.0 * weight / beta, gx, 0.0)

        def normal(v, beta=beta):
            out = np.asarray(op.adjoint(op.forward(v.astype(np.float32))), np.float64)
            return out + beta * gradient_adjoint(gradient(v))

        rhs = mtb + beta * gradient_adjoint(g)
        x, _ = conjugate_gradient(normal, rhs, x, max_iter=int(cg_iter), tol=1e-4)
        beta *= kappa
    return x.astype(np.float32)
