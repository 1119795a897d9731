"""MDF step: non-negative least squares with the dual-lens prior (Eq. S11, thesis 5.18-5.19).

For one lens, with the other lens's current MDF ``w~`` as prior::

    min_w  ||A w - b||^2 + alpha ||w - w~||^2 + t ||w||^2      s.t. w >= 0

``A``'s columns are the current latent image's gradients warped to each pose of
the grid (:meth:`dualdeblur.operators.BlurOperator.columns`), ``b`` the blurred
image's gradients (estimation on gradients improves the conditioning, Cho & Lee
2009), on a uniform random subset of pixels. In Gram form (thesis Eq. 5.19) the
prior costs nothing: ``C = A^T A + alpha I``, ``d = A^T b + alpha w~``. The
paper solves it as a non-negative LASSO (``lambda3 ||w||_1``, LARS); we replace
the l1 term by a Tikhonov term ``t = TIKHONOV_WEIGHT * mean(diag C)`` and clean
the estimate as Pan et al. (2014) clean their kernels (weights below
``TIKHONOV_THRESHOLD * max`` dropped, the rest normalised), which spreads the
mass along the motion instead of concentrating it (docs/mdf.md). The
non-negative quadratic program is solved with FISTA (Beck & Teboulle 2009) with
adaptive restart and a KKT-residual convergence test (:func:`nonneg_lasso_gram`).

Scaling. The paper's weights (S2f: ``alpha = 5^((9-i)/2)`` at scale ``i``,
1 = full size) are for data terms summed over all pixels of the scale. We
estimate on a subset of pixels and rescale the Gram matrix by ``sum over all
pixels |grad B|^2 / sum over the subset``, so the data term keeps the size it
would have over the whole image.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

__all__ = [
    "ALPHA_BASE",
    "TAIL_THRESHOLD",
    "TIKHONOV_THRESHOLD",
    "TIKHONOV_WEIGHT",
    "MdfInfo",
    "connected_tail",
    "estimate_mdf",
    "image_gradients",
    "mdf_system",
    "nonneg_lasso_gram",
    "prior_weight",
    "sample_pixels",
]

#: Relative Tikhonov weight of :func:`estimate_mdf` (ours, in place of the paper's
#: LASSO weight ``lambda3 = 0.01``; a multiple of the Gram matrix's mean diagonal).
TIKHONOV_WEIGHT = 0.01
#: Weights below this share of the largest are dropped after the MDF step
#: (as Pan et al. 2014 clean their kernels).
TIKHONOV_THRESHOLD = 0.05
#: Weights from this share of the largest up to :data:`TIKHONOV_THRESHOLD` stay
#: where they connect on the pose lattice to a weight above it
#: (:func:`connected_tail`, ours): a camera path is connected, so is its MDF.
TAIL_THRESHOLD = 0.02
#: Base of the DL-prior weight schedule: ``alpha = 5^((9-i)/2)`` at scale ``i`` (S2f).
ALPHA_BASE = 5.0


def prior_weight(scale_index: int, base: float = ALPHA_BASE) -> float:
    """DL-prior weight at scale ``scale_index`` (1 = full size): ``base^((9 - i) / 2)`` (S2f)."""
    if scale_index < 1:
        raise ValueError(f"scale index counts from 1 (full size), got {scale_index}")
    return float(base) ** ((9 - scale_index) / 2.0)


def connected_tail(indices, mdf, threshold: float = TIKHONOV_THRESHOLD) -> np.ndarray:
    """Keep the weights connected to a strong one: hysteresis on the pose lattice.

    A weight of at least ``threshold * max`` is strong; any other non-zero
    weight stays only where a chain of non-zero weights, neighbours on the
    lattice (the 26 around a lattice point), joins it to a strong one. The
    camera's path is connected, so the faint tail of its MDF is joined to
    the bulk, while a faint weight on its own is not (as the edge tracking
    of Canny 1986 keeps weak edges that touch strong ones).

    Parameters
    ----------
    indices : (N, 3) int
        Lattice coordinates of the poses (:attr:`dualdeblur.poses.PoseGrid.indices`).
    mdf : (N,) float, non-negative
    threshold : float in [0, 1)

    Returns
    -------
    (N,) float64, the kept weights normalised to sum 1 (``mdf`` unchanged
    if all its weights are 0)
    """
    w = np.asarray(mdf, np.float64).reshape(-1)
    idx = np.asarray(indices, np.int64).reshape(-1, 3)
    if idx.shape[0] != w.shape[0]:
        raise ValueError(f"mdf has {w.shape[0]} weights but there are {idx.shape[0]} poses")
    if not 0 <= threshold < 1:
        raise ValueError(f"threshold must be in [0, 1), got {threshold}")
    if w.max(initial=0.0) <= 0:
        return w
    idx = idx - idx.min(axis=0)
    support = np.zeros(tuple(idx.max(axis=0) + 1), bool)
    support[tuple(idx.T)] = w > 0
    labels, _ = ndimage.label(support, structure=np.ones((3, 3, 3), bool))
    label = labels[tuple(idx.T)]
    strong = np.unique(label[w >= threshold * w.max()])
    kept = np.where(np.isin(label, strong), w, 0.0)
    return kept / kept.sum()


def image_gradients(image) -> np.ndarray:
    """(H, W, 2) float32 forward differences ``(d/dx, d/dy)`` of a grey image.

    The differences are 0 on the last column / row.
    """
    img = np.asarray(image, np.float32)
    if img.ndim != 2:
        raise ValueError(f"MDF estimation works on grey (H, W) images, got shape {img.shape}")
    g = np.zeros(img.shape + (2,), np.float32)
    g[:, :-1, 0] = img[:, 1:] - img[:, :-1]
    g[:-1, :, 1] = img[1:, :] - img[:-1, :]
    return g


def sample_pixels(shape, *, max_pixels: int = 20000, border: int = 0, rng=None) -> np.ndarray:
    """A uniform random subset of the pixels inside ``border`` (all if they are few).

    Rows chosen without looking at either image give an unbiased subsample of
    the full data term (rows chosen at strong latent gradients see only the
    centres of the blurred edges, not their tails, and bias a blind estimate
    towards compact MDFs).

    Parameters
    ----------
    shape : (H, W)
    max_pixels : int, the most pixels returned
    border : int, pixels to ignore at each image border
    rng : seed or Generator

    Returns
    -------
    (M,) int64 flat pixel indices, sorted.
    """
    h, w = int(shape[0]), int(shape[1])
    b = int(border)
    if h - 2 * b < 1 or w - 2 * b < 1:
        raise ValueError(f"border {b} leaves no pixel of a {w}x{h} image")
    yy, xx = np.mgrid[b : h - b, b : w - b]
    idx = (yy * w + xx).ravel()
    if idx.size > max_pixels:
        rng = np.random.default_rng(rng)
        idx = np.sort(rng.choice(idx, size=max_pixels, replace=False))
    return idx.astype(np.int64)


def mdf_system(
    op,
    latent,
    blurred,
    pixels=None,
    *,
    keep_gradients: float = 1.0,
    max_pixels: int = 20000,
    border: int = 0,
    rng=None,
):
    """Gram system of the MDF step on gradients.

    Parameters
    ----------
    op : BlurOperator
        Operator whose ``poses`` are the pose grid (its MDF is ignored).
    latent, blurred : (H, W) float grey images
    pixels : (M,) flat indices, optional
        Default a uniform random subset (:func:`sample_pixels` with
        ``max_pixels``, ``border``, ``rng``).
    keep_gradients : float in (0, 1]
        Keep only this share of the latent's gradients (the strongest), zeroing
        the rest: the edge prediction of Cho & Lee (2009), which keeps the
        alternation away from the no-blur solution.

    Returns
    -------
    C : (N, N) float64, ``s A^T A``
    d : (N,) float64, ``s A^T b``
    info : dict with ``pixels`` and the scale ``s``.
    """
    gl = image_gradients(latent)
    gb = image_gradients(blurred)
    if not 0 < keep_gradients <= 1:
        raise ValueError(f"keep_gradients must be in (0, 1], got {keep_gradients}")
    if keep_gradients < 1:
        mag = np.hypot(gl[..., 0], gl[..., 1])
        thr = np.quantile(mag, 1.0 - keep_gradients)
        gl = np.where((mag >= thr)[..., None], gl, 0.0).astype(np.float32)
    if pixels is None:
        pixels = sample_pixels(gl.shape[:2], max_pixels=max_pixels, border=border, rng=rng)
    if len(pixels) == 0:
        raise ValueError("no pixel with a gradient: the latent image is flat")
    A = op.columns(gl, pixels)  # (M, 2, N)
    m, _, n = A.shape
    A = A.reshape(m * 2, n).astype(np.float64)
    bvec = gb.reshape(-1, 2)[pixels].reshape(-1).astype(np.float64)
    total = float(np.sum(gb.astype(np.float64) ** 2))
    part = float(np.sum(bvec**2))
    s = total / part if part > 0 else 1.0
    C = s * (A.T @ A)
    d = s * (A.T @ bvec)
    return C, d, {"pixels": pixels, "scale": s}


@dataclass(frozen=True)
class MdfInfo:
    """Convergence record of :func:`nonneg_lasso_gram`."""

    iterations: int
    converged: bool
    kkt_residual: float
    objective: float


def _lipschitz(C: np.ndarray, iters: int = 60) -> float:
    n = C.shape[0]
    v = np.ones(n) / np.sqrt(n)
    lam = 0.0
    for _ in range(iters):
        u = C @ v
        lam = float(np.linalg.norm(u))
        if lam == 0:
            return 1.0
        v = u / lam
    return 2.0 * lam * 1.05


def nonneg_lasso_gram(
    C,
    d,
    *,
    lam: float = 0.0,
    x0=None,
    max_iter: int = 3000,
    tol: float = 1e-6,
) -> tuple[np.ndarray, MdfInfo]:
    """Solve ``min_w w^T C w - 2 d^T w + lam * sum(w)`` over ``w >= 0`` by FISTA.

    Parameters
    ----------
    C : (N, N) symmetric positive semi-definite
    d : (N,)
    lam : float >= 0, l1 weight (for ``w >= 0`` the l1 norm is ``sum(w)``)
    x0 : (N,) optional warm start (clipped to ``w >= 0``)
    max_iter : int
    tol : float
        Stop when the gradient mapping ``L ||w - P(w - grad / L)||_inf`` (the
        KKT residual of a projected method; ``P`` the projection onto
        ``w >= 0``) is below ``tol * max(1, ||2 d||_inf)``.

    Returns
    -------
    w : (N,) float64
    info : MdfInfo

    Notes
    -----
    FISTA (Beck & Teboulle 2009) with step ``1/L``, ``L = 2 lambda_max(C)``
    (power iteration), and adaptive restart (O'Donoghue & Candes 2015).
    """
    C = np.asarray(C, np.float64)
    d = np.asarray(d, np.float64).reshape(-1)
    n = d.shape[0]
    if C.shape != (n, n):
        raise ValueError(f"C must be ({n}, {n}) for d of length {n}, got {C.shape}")
    if lam < 0:
        raise ValueError(f"lam must be >= 0, got {lam}")

    def proj(v):
        return np.maximum(v, 0.0)

    L = _lipschitz(C)
    step = 1.0 / L
    if x0 is None:
        w = proj(np.full(n, 1.0 / n))
    else:
        w = proj(np.asarray(x0, np.float64).reshape(n))
    y, t = w.copy(), 1.0
    scale = tol * max(1.0, float(np.abs(2 * d).max(initial=0.0)))

    def grad(v):
        return 2.0 * (C @ v - d) + lam

    res = np.inf
    it = 0
    for it in range(1, max_iter + 1):
        w_new = proj(y - step * grad(y))
        if np.dot(y - w_new, w_new - w) > 0:  # adaptive restart
            t = 1.0
            w_new = proj(w - step * grad(w))
        t_new = 0.5 * (1 + np.sqrt(1 + 4 * t * t))
        y = w_new + ((t - 1) / t_new) * (w_new - w)
        w, t = w_new, t_new
        if it % 10 == 0 or it == max_iter:
            res = float(L * np.abs(w - proj(w - step * grad(w))).max(initial=0.0))
            if res <= scale:
                break
    obj = float(w @ C @ w - 2 * d @ w + lam * w.sum())
    return w, MdfInfo(it, res <= scale, res, obj)


def estimate_mdf(
    op,
    latent,
    blurred,
    *,
    prior=None,
    alpha: float = 0.0,
    x0=None,
    pixels=None,
    keep_gradients: float = 1.0,
    tikhonov: float = TIKHONOV_WEIGHT,
    threshold: float = TIKHONOV_THRESHOLD,
    max_pixels: int = 20000,
    border: int = 0,
    rng=None,
) -> tuple[np.ndarray, dict]:
    """One MDF step (Eq. S11 with a Tikhonov term): the MDF of one lens given its latent image.

    Parameters
    ----------
    op : BlurOperator
        Operator of this lens; its ``poses`` are the pose grid.
    latent, blurred : (H, W) float32 grey images
    prior : (N,) optional, the other lens's MDF on the same grid (``w~``)
    alpha : float >= 0, DL-prior weight (:func:`prior_weight`); 0 disables it
    x0 : (N,) optional warm start
    pixels : optional flat pixel indices (default: see :func:`mdf_system`)
    keep_gradients : float in (0, 1], see :func:`mdf_system`
    tikhonov : float >= 0
        Tikhonov weight relative to the Gram matrix's mean diagonal.
    threshold : float in [0, 1)
        Weights below ``threshold * max`` are set to 0 before normalising.
    max_pixels, border, rng
        The pixel subsample (:func:`sample_pixels`).

    Returns
    -------
    mdf : (N,) float64, non-negative, sums to 1 (unless all weights are 0)
    info : dict (solver record, pixel count, Gram scale, mass before normalising)
    """
    n = len(op.poses)
    if prior is not None:
        prior = np.asarray(prior, np.float64).reshape(-1)
        if prior.shape[0] != n:
            raise ValueError(f"prior has {prior.shape[0]} weights but the grid has {n} poses")
    if alpha < 0:
        raise ValueError(f"alpha must be >= 0, got {alpha}")
    if tikhonov < 0 or not 0 <= threshold < 1:
        raise ValueError(
            f"need tikhonov >= 0 and threshold in [0, 1), got {tikhonov}, {threshold}"
        )
    C, d, sysinfo = mdf_system(
        op,
        latent,
        blurred,
        pixels,
        keep_gradients=keep_gradients,
        max_pixels=max_pixels,
        border=border,
        rng=rng,
    )
    if prior is not None and alpha > 0:
        C = C + alpha * np.eye(n)
        d = d + alpha * prior
    C = C + (tikhonov * float(np.trace(C)) / n) * np.eye(n)
    w, info = nonneg_lasso_gram(C, d, lam=0.0, x0=x0)
    if w.max(initial=0.0) > 0:
        w = np.where(w >= threshold * w.max(), w, 0.0)
    total = w.sum()
    if total > 0:
        w = w / total
    return w, {
        "solver": info,
        "n_pixels": int(len(sysinfo["pixels"])),
        "gram_scale": sysinfo["scale"],
        "mass": float(total),
    }
