"""Final latent step with a natural-image (hyper-Laplacian) gradient prior.

Given a blur operator ``M`` of one lens (depth, COR, poses and MDF fixed)
and its blurred image ``B``, the final latent image is

    L = argmin_L  1/2 ||M L - B||^2 + weight * sum_i |(grad L)_i|^p

with ``0 < p <= 1``, the sum over both directions, every pixel and every
channel separately (anisotropic). Gradients of natural images follow a
heavy-tailed law close to ``exp(-|g|^p)`` with ``p`` of 0.5-0.8
(Krishnan & Fergus); ``p = 1`` is anisotropic total variation (compare the
isotropic :func:`dualdeblur.solve.latent.tv_deblur`). The default exponent
was measured (:data:`HL_EXPONENT`).

Method: half-quadratic splitting with continuation (Krishnan & Fergus,
"Fast image deconvolution using hyper-Laplacian priors", NIPS 2009). With
an auxiliary ``w`` for ``grad L`` the energy

    1/2 ||M L - B||^2 + weight * sum |w|^p + beta/2 ||w - grad L||^2

is minimised alternately over ``w`` (a separable 1-D problem per element,
:func:`hyper_laplacian_shrink`) and over ``L`` (a linear system solved by
conjugate gradients), while ``beta`` grows geometrically, so that ``w``
tends to ``grad L``. Krishnan & Fergus solve the ``L``-step for a uniform
blur by one division in the Fourier domain; here the blur is spatially
varying, so the ``L``-step runs (optionally Fourier-preconditioned) CG
through the operator's ``forward`` and ``adjoint``.

Conventions
-----------
* Images are ``(H, W)`` or ``(H, W, C)`` float arrays in [0, 1]; the
  result is float32 and not clipped.
* Gradients as in :func:`dualdeblur.solve.latent.gradient`: ``(2, H, W[, C])``,
  forward differences, index 0 along x (columns), index 1 along y (rows),
  zero on the last column / row.
* The data term carries the 1/2 (as :func:`~dualdeblur.solve.latent.tv_deblur`):
  Krishnan & Fergus's ``lambda/2 ||K x - y||^2 + sum |grad x|^p`` is
  ``weight = 1 / lambda`` here, and their ``beta`` is ``beta * lambda``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..operators import BlurOperator
from .latent import (
    _problem,
    conjugate_gradient,
    gradient,
    gradient_adjoint,
)

__all__ = [
    "HL_EXPONENT",
    "HL_WEIGHT",
    "hyper_laplacian_deblur",
    "hyper_laplacian_shrink",
]

#: Weight of ``sum |grad L|^p`` for images in [0, 1] with the data term
#: ``1/2 ||M L - B||^2``, for noise of about 1/255. Measured with
#: ``benchmarks/bench_final.py`` (docs/experiments/latent.md) over 5e-5 to 2e-3
#: on exact blurs: a uniform shake kernel of real textures (best here) and the
#: simulator's own spatially varying blur (true trajectory, depth and COR; a
#: weaker weight is slightly better there). A blur model with errors above the
#: noise (e.g. an MDF gridded on the pose lattice) needs a stronger weight.
HL_WEIGHT = 2.5e-4

#: Exponent ``p`` of the prior, measured on the same captures over 0.67-1: with
#: the continuation below, ``p = 1`` (anisotropic TV) gave the best images; the
#: sparser priors flattened low-contrast texture.
HL_EXPONENT = 1.0

_NEWTON_STEPS = 30


# --------------------------------------------------------------------------- w-step
def _threshold(lam: float, p: float) -> tuple[float, float]:
    """The smallest ``|v|`` with a non-zero minimiser, and that minimiser.

    For ``min_w lam |w|^p + 1/2 (w - v)^2`` (Zuo et al., ICCV 2013, GST):
    ``w_tau = (2 lam (1 - p))^(1 / (2 - p))``, ``tau = w_tau + lam p w_tau^(p - 1)``.
    """
    if p == 1.0:
        return lam, 0.0
    w_tau = (2.0 * lam * (1.0 - p)) ** (1.0 / (2.0 - p))
    return w_tau + lam * p * w_tau ** (p - 1.0), w_tau


def hyper_laplacian_shrink(v, weight: float, beta: float, exponent: float) -> np.ndarray:
    """Element-wise ``argmin_w weight |w|^p + beta/2 (w - v)^2`` (the w-step).

    Parameters
    ----------
    v : ndarray, any shape, float
        The values to shrink (gradients, image units per pixel).
    weight : float
        Weight of ``|w|^p`` (> 0).
    beta : float
        Weight of the quadratic coupling (> 0).
    exponent : float
        ``p`` in (0, 1].

    Returns
    -------
    ndarray, shape and float dtype of `v` (float64 for integer input)
        The global minimiser per element; where two minimisers tie (``|v|``
        exactly at the threshold) the non-zero one.

    Notes
    -----
    With ``lam = weight / beta`` and ``a = |v|``: for ``p = 1`` the soft
    threshold ``sign(v) max(a - lam, 0)``. For ``p < 1`` the energy of
    ``w = sign(v) u``, ``u >= 0``, is ``lam u^p + (u - a)^2 / 2``; it has a
    non-zero local minimum below ``a`` only when ``a`` is large enough, and
    that minimum beats ``u = 0`` exactly when ``a >= tau`` (the GST
    threshold, Zuo et al. 2013, ``_threshold``), so ``w = 0`` below
    ``tau``. Above it the minimiser is the larger root of the stationary
    equation ``f(u) = u - a + lam p u^(p - 1) = 0``; ``f`` is convex and
    increasing there, so Newton's method started at ``u = a`` (where
    ``f > 0``) decreases monotonically to it, quadratically, without
    overshooting below the root, and the root is at least ``w_tau`` where
    ``f' >= 1 - p / 2 > 0``.
    """
    v = np.asarray(v)
    if not np.issubdtype(v.dtype, np.floating):
        v = v.astype(np.float64)
    p = float(exponent)
    if not (0.0 < p <= 1.0):
        raise ValueError(f"exponent must be in (0, 1], got {exponent}")
    if not (np.isfinite(weight) and weight > 0):
        raise ValueError(f"weight must be > 0, got {weight}")
    if not (np.isfinite(beta) and beta > 0):
        raise ValueError(f"beta must be > 0, got {beta}")
    lam = float(weight) / float(beta)
    a = np.abs(v)
    if p == 1.0:
        return (np.sign(v) * np.maximum(a - lam, 0.0)).astype(v.dtype, copy=False)
    tau, w_tau = _threshold(lam, p)
    out = np.zeros_like(v)
    big = a >= tau
    if not np.any(big):
        return out
    ab = a[big].astype(np.float64)
    u = ab.copy()
    c = lam * p
    for _ in range(_NEWTON_STEPS):
        up = u ** (p - 2.0)
        f = u - ab + c * up * u
        step = f / (1.0 + c * (p - 1.0) * up)
        u -= step
        if np.max(np.abs(step)) <= 1e-9 * max(float(ab.max()), 1e-30):
            break
    u = np.maximum(u, w_tau)  # guard rounding at the threshold
    out[big] = (np.sign(v[big]) * u).astype(v.dtype, copy=False)
    return out


# --------------------------------------------------------------------------- solver
def _positive(name: str, value) -> float:
    v = float(value)
    if not (np.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be finite and > 0, got {value}")
    return v


def hyper_laplacian_deblur(
    op: BlurOperator,
    blurred,
    *,
    weight: float = HL_WEIGHT,
    exponent: float = HL_EXPONENT,
    x0=None,
    beta_start: float = 1e-2,
    beta_max: float = 0.04,
    beta_rate: float = 2.0 * np.sqrt(2.0),
    inner_iter: int = 10,
    cg_iter: int = 4,
    cg_tol: float = 0.1,
    tol: float = 1e-3,
    preconditioner: Callable[[float], Callable[[np.ndarray], np.ndarray]] | None = None,
    callback: Callable[[int, np.ndarray, dict], bool | None] | None = None,
) -> np.ndarray:
    """Non-blind deblurring with a hyper-Laplacian gradient prior (Krishnan & Fergus 2009).

    Minimises ``1/2 ||M L - B||^2 + weight * sum |grad L|^exponent``
    (module docstring) by half-quadratic splitting with continuation.

    Parameters
    ----------
    op : BlurOperator
        The blur ``M``: ``op.forward`` and ``op.adjoint`` on images of the
        shape of `blurred` (e.g. :class:`dualdeblur.blur.LensBlur`, or the
        pipeline's :class:`dualdeblur.blur.WarpAdjoint`). If it has a
        ``shape`` attribute, it must be the ``(H, W)`` of `blurred`.
    blurred : (H, W) or (H, W, C) float ndarray, values in [0, 1]
        The blurred image ``B``.
    weight : float
        Weight of the prior (> 0), per unit ``|grad L|^p`` for images in
        [0, 1]; default :data:`HL_WEIGHT`.
    exponent : float
        ``p`` in (0, 1]; 1 is anisotropic TV. Default :data:`HL_EXPONENT`.
    x0 : ndarray, shape of `blurred`, optional
        Starting latent image (warm start); default `blurred`.
    beta_start, beta_max : float
        First and last splitting weight ``beta`` (``0 < beta_start <=
        beta_max``), in the units of the data term (Krishnan & Fergus's
        ``beta`` divided by their ``lambda``). The result is the minimiser of
        the split energy at ``beta_max`` (module docstring), which tends to
        the minimiser of the model as ``beta_max`` grows; like Krishnan &
        Fergus (who stop at ``beta = 256``, i.e. ``256 weight`` here) the
        defaults stop early, at ``beta_max = 20 weight``: on the oracle a
        larger ``beta_max`` gave worse images at every weight and exponent
        tried (the split energy's smoothed prior keeps more texture).
        With the pipeline's approximate adjoint (``WarpAdjoint``) and the
        Fourier preconditioner, ``beta_start`` below about 5e-3 made CG
        diverge; the default starts at 1e-2, the TV step's ``rho``.
    beta_rate : float
        Factor between successive ``beta`` (> 1); Krishnan & Fergus's
        ``2 sqrt(2)``.
    inner_iter : int
        Most alternations (w-step, L-step) at one ``beta`` (>= 1).
    cg_iter : int
        Most conjugate-gradient iterations per L-step (>= 1), each one
        ``op.forward`` plus one ``op.adjoint``.
    cg_tol : float
        Each CG solve stops when its residual ``||rhs - A L||`` is `cg_tol`
        times the one it started from (> 0), i.e. relative to the change of
        the right-hand side since the last solve, not to ``||M^T B||``.
    tol : float
        The stopping rule (> 0): at each ``beta`` the alternations stop when
        the L-step moved the image by ``||L_k - L_{k-1}|| <= tol ||L_k||``.
    preconditioner : callable, optional
        ``preconditioner(beta) -> apply``, ``apply(r)`` an approximate
        inverse of ``M^T M + beta grad^T grad``, called once per ``beta``
        (e.g. ``functools.partial(dualdeblur.solve.latent.fourier_preconditioner, op)``);
        the L-steps then run preconditioned CG. Default plain CG.
    callback : callable, optional
        ``callback(k, latent, info)`` after every L-step ``k`` (from 1,
        counted over all ``beta``), with ``latent`` the current float64
        estimate (do not modify) and ``info`` a dict with ``beta``,
        ``beta_index`` (from 0), ``inner`` (alternation at this ``beta``,
        from 1), ``relative_change``, ``cg_iterations``. Returning True
        stops the solver.

    Returns
    -------
    float32 ndarray, shape of `blurred`
        The latent image (not clipped to [0, 1]).

    Raises
    ------
    TypeError
        `op` lacks ``forward`` / ``adjoint``.
    ValueError
        Shape mismatch between `op`, `blurred`, `x0` and ``op.adjoint``'s
        output; NaN or inf in the inputs; `exponent` outside (0, 1];
        non-positive `weight`, `beta_start`, `tol` or `cg_tol`; `beta_max`
        below `beta_start`; `beta_rate` <= 1; iteration caps < 1.

    Notes
    -----
    For ``beta = beta_start, beta_start * beta_rate, ...`` while
    ``beta <= beta_max`` (the last one is ``beta_max`` itself when the
    sequence does not land on it), repeat up to `inner_iter` times:

    1. w-step, per element: ``w = argmin weight |w|^p + beta/2 (w - grad L)^2``
       (:func:`hyper_laplacian_shrink`, exact);
    2. L-step: ``(M^T M + beta grad^T grad) L = M^T B + beta grad^T w``, by
       at most `cg_iter` CG iterations warm-started from the previous ``L``
       (run on the increment, so that `cg_tol` is relative to the initial
       residual; ``A L`` is carried from one solve to the next at the same
       ``beta``, one operator pair per ``beta`` to start it);

    and go on to the next ``beta`` as soon as the relative change of ``L``
    falls below `tol`. The run ends after ``beta_max``. Start ``L = x0``.

    The split energy at a fixed ``beta`` is
    ``1/2 ||M L - B||^2 + sum_i phi(grad_i L)`` with
    ``phi(g) = min_w weight |w|^p + beta/2 (w - g)^2``, the Moreau envelope of
    the prior: ``weight |g|^p`` smoothed near ``g = 0``.
    """
    b, x = _problem(op, blurred, x0)
    p = float(exponent)
    if not (0.0 < p <= 1.0):
        raise ValueError(f"exponent must be in (0, 1], got {exponent}")
    weight = _positive("weight", weight)
    beta_start = _positive("beta_start", beta_start)
    beta_max = float(beta_max)
    if not (np.isfinite(beta_max) and beta_max >= beta_start):
        raise ValueError(f"beta_max must be finite and >= beta_start {beta_start}, got {beta_max}")
    beta_rate = float(beta_rate)
    if not (np.isfinite(beta_rate) and beta_rate > 1):
        raise ValueError(f"beta_rate must be finite and > 1, got {beta_rate}")
    for name, val in (("inner_iter", inner_iter), ("cg_iter", cg_iter)):
        if int(val) != val or val < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {val}")
    tol = _positive("tol", tol)
    cg_tol = _positive("cg_tol", cg_tol)

    mtb = np.asarray(op.adjoint(b.astype(np.float32)), dtype=np.float64)
    if mtb.shape != b.shape:
        raise ValueError(
            f"op.adjoint returned shape {mtb.shape} for blurred of shape {b.shape}; "
            "expected the same shape"
        )

    betas = [beta_start]
    while betas[-1] * beta_rate <= beta_max * (1 + 1e-9):
        betas.append(betas[-1] * beta_rate)
    if betas[-1] < beta_max * (1 - 1e-9):
        betas.append(beta_max)

    k = 0
    for j, beta in enumerate(betas):

        def normal(v: np.ndarray, beta=beta) -> np.ndarray:
            v32 = v.astype(np.float32)
            out = np.asarray(op.adjoint(op.forward(v32)), dtype=np.float64)
            out += beta * gradient_adjoint(gradient(v32))
            return out

        apply_p = None if preconditioner is None else preconditioner(beta)
        nx = normal(x)  # (M^T M + beta grad^T grad) x, then carried at this beta
        for inner in range(1, int(inner_iter) + 1):
            w = hyper_laplacian_shrink(gradient(x.astype(np.float32)), weight, beta, p)
            residual = mtb + beta * gradient_adjoint(w) - nx
            # CG from x on the increment: the same iterates as warm-started CG on the
            # full system, with the tolerance relative to the initial residual
            step, n_cg, a_step = conjugate_gradient(
                normal,
                residual,
                np.zeros_like(x),
                max_iter=int(cg_iter),
                tol=cg_tol,
                Ax0=np.zeros_like(x),
                return_Ax=True,
                preconditioner=apply_p,
            )
            x = x + step
            nx += a_step
            change = float(np.linalg.norm(step)) / max(float(np.linalg.norm(x)), 1e-12)
            k += 1
            if callback is not None:
                info = {
                    "beta": beta,
                    "beta_index": j,
                    "inner": inner,
                    "relative_change": change,
                    "cg_iterations": n_cg,
                }
                if callback(k, x, info):
                    return x.astype(np.float32)
            if change <= tol:
                break
    return x.astype(np.float32)
