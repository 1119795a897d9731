"""MDF step: non-negative LASSO with the dual-lens prior (Eq. S11, thesis 5.18-5.19).

For one lens, with the other lens's current MDF ``w~`` as prior::

    min_w  ||A w - b||^2 + alpha ||w - w~||^2 + lambda3 ||w||_1      s.t. w >= 0

``A``'s columns are the current latent image's gradients warped to each pose of
the grid (:meth:`dualdeblur.blur.LensBlur.columns`), ``b`` the blurred
image's gradients (estimation on gradients improves the conditioning, Cho & Lee
2009), on a subset of pixels. In Gram form (thesis Eq. 5.19) the prior costs
nothing: ``C = A^T A + alpha I``, ``d = A^T b + alpha w~`` and the problem is
``min_w w^T C w - 2 d^T w + lambda3 sum(w)`` over ``w >= 0`` (for ``w >= 0``
the l1 norm is the sum). We solve it with FISTA (Beck & Teboulle 2009) with
adaptive restart and a KKT-residual convergence test
(:func:`nonneg_lasso_gram`), an accelerated proximal method.

Scaling. The paper's weights (S2f: ``lambda3 = 0.01``, ``alpha = 5^((9-i)/2)``
at scale ``i``, 1 = full size) are for data terms summed over all pixels of
the scale. We estimate on a subset of strong-gradient pixels and rescale the
Gram matrix by ``sum over all pixels |grad B|^2 / sum over the subset``, so the
data term keeps the size it would have over the whole image.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._bins import iter_bins

__all__ = [
    "LAMBDA3",
    "TIKHONOV_THRESHOLD",
    "TIKHONOV_WEIGHT",
    "MdfInfo",
    "estimate_mdf",
    "estimate_mdf_pair",
    "image_gradients",
    "mdf_system",
    "nonneg_lasso_gram",
    "project_simplex",
    "prior_weight",
    "sample_pixels",
    "select_pixels",
]

#: Sparsity weight of the MDF (S2f: "sparsity regularization (lambda3) as 0.01").
LAMBDA3 = 0.01
#: Relative Tikhonov weight of ``estimate_mdf(constraint="tikhonov")`` (ours; a
#: multiple of the Gram matrix's mean diagonal).
TIKHONOV_WEIGHT = 0.01
#: Weights below this share of the largest are dropped after the Tikhonov step
#: (as Pan et al. 2014 clean their kernels).
TIKHONOV_THRESHOLD = 0.05
#: Base of the DL-prior weight schedule: ``alpha = 5^((9-i)/2)`` at scale ``i`` (S2f).
ALPHA_BASE = 5.0


def prior_weight(scale_index: int, base: float = ALPHA_BASE) -> float:
    """DL-prior weight at scale ``scale_index`` (1 = full size): ``base^((9 - i) / 2)`` (S2f)."""
    if scale_index < 1:
        raise ValueError(f"scale index counts from 1 (full size), got {scale_index}")
    return float(base) ** ((9 - scale_index) / 2.0)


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


def select_pixels(
    grad,
    *,
    bins=(8, 8),
    fraction: float = 0.3,
    max_pixels: int = 20000,
    border: int = 0,
    rng=None,
) -> np.ndarray:
    """Strong-gradient pixels in every spatial bin (so that every region constrains).

    Parameters
    ----------
    grad : (H, W, 2) gradients
    bins : (nx, ny) spatial bins
    fraction : float in (0, 1], the share of each bin's pixels kept (largest |grad|)
    max_pixels : int, cap on the total (random subsample if over, seeded)
    border : int, pixels to ignore at the image border (replicated-border mismatch)
    rng : seed or Generator

    Returns
    -------
    (M,) int64 flat pixel indices, sorted.
    """
    if not 0 < fraction <= 1:
        raise ValueError(f"fraction must be in (0, 1], got {fraction}")
    mag = np.hypot(grad[..., 0], grad[..., 1])
    keep = np.zeros(mag.shape, bool)
    for rows, cols in iter_bins(*mag.shape, bins=bins, border=border):
        cell = mag[rows, cols]
        k = max(1, int(round(fraction * cell.size)))
        thr = np.partition(cell.ravel(), cell.size - k)[cell.size - k]
        keep[rows, cols] |= (cell >= thr) & (cell > 0)
    idx = np.flatnonzero(keep)
    if idx.size > max_pixels:
        rng = np.random.default_rng(rng)
        idx = np.sort(rng.choice(idx, size=max_pixels, replace=False))
    return idx


def sample_pixels(shape, *, max_pixels: int = 20000, border: int = 0, rng=None) -> np.ndarray:
    """A uniform random subset of the pixels inside ``border`` (all if they are few).

    The MDF step's default: rows chosen without looking at either image give
    an unbiased subsample of the full data term. Choosing rows where the
    latent image has strong gradients (:func:`select_pixels`) looks only at
    the centres of the blurred edges, not their tails, and biases a blind
    estimate towards compact MDFs: at the coarsest scale of the motorcycle
    capture the estimate then drifts away from the truth over the
    alternations instead of towards it (docs/mdf.md).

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
    sampling: str = "uniform",
    **select_kw,
):
    """Gram system of the MDF step on gradients.

    Parameters
    ----------
    op : LensBlur
        Operator whose ``poses`` are the pose grid (its MDF is ignored).
    latent, blurred : (H, W) float grey images
    pixels : (M,) flat indices, optional; default chosen by `sampling`.
    sampling : {"uniform", "gradient"}
        Without `pixels`: ``"uniform"`` (default) a uniform random subset
        (:func:`sample_pixels`), ``"gradient"`` the strongest latent
        gradients per spatial bin (:func:`select_pixels`).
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
        if sampling == "uniform":
            kw = {k: v for k, v in select_kw.items() if k in ("max_pixels", "border", "rng")}
            pixels = sample_pixels(gl.shape[:2], **kw)
        elif sampling == "gradient":
            pixels = select_pixels(gl, **select_kw)
        else:
            raise ValueError(f"sampling must be 'uniform' or 'gradient', got {sampling!r}")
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


def project_simplex(v) -> np.ndarray:
    """Euclidean projection onto the probability simplex ``{w >= 0, sum w = 1}``.

    Sort-based algorithm of Duchi et al. (ICML 2008), ``O(N log N)``.
    """
    v = np.asarray(v, np.float64)
    u = np.sort(v)[::-1]
    css = np.cumsum(u)
    k = np.arange(1, v.size + 1)
    rho = np.flatnonzero(u * k > css - 1.0)[-1]
    theta = (css[rho] - 1.0) / (rho + 1.0)
    return np.maximum(v - theta, 0.0)


def nonneg_lasso_gram(
    C,
    d,
    *,
    lam: float = LAMBDA3,
    x0=None,
    max_iter: int = 3000,
    tol: float = 1e-6,
    simplex: bool = False,
    blocks: int = 1,
) -> tuple[np.ndarray, MdfInfo]:
    """Solve ``min_w w^T C w - 2 d^T w + lam * sum(w)`` over ``w >= 0`` by FISTA.

    Parameters
    ----------
    C : (N, N) symmetric positive semi-definite
    d : (N,)
    lam : float >= 0, l1 weight (for ``w >= 0`` the l1 norm is ``sum(w)``)
    x0 : (N,) optional warm start (projected onto the feasible set)
    max_iter : int
    tol : float
        Stop when the gradient mapping ``L ||w - P(w - grad / L)||_inf`` (the
        KKT residual of a projected method; ``P`` the projection onto the
        feasible set) is below ``tol * max(1, ||2 d||_inf)``.
    simplex : bool
        Constrain ``w`` to the probability simplex (``w >= 0, sum w = 1``):
        an MDF is a distribution of the exposure over poses. ``lam`` then adds
        a constant and has no effect.
    blocks : int
        With ``simplex``: ``w`` is ``blocks`` MDFs of equal length stacked,
        each constrained to its own simplex (:func:`estimate_mdf_pair`).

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
    if blocks < 1 or n % blocks:
        raise ValueError(f"{n} weights do not split into {blocks} equal blocks")
    if simplex and blocks > 1:

        def proj(v):
            return np.concatenate([project_simplex(b) for b in np.split(v, blocks)])

    elif simplex:
        proj = project_simplex
    else:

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
    lam: float = LAMBDA3,
    x0=None,
    pixels=None,
    constraint: str = "simplex",
    keep_gradients: float = 1.0,
    tikhonov: float = TIKHONOV_WEIGHT,
    tikhonov_threshold: float = TIKHONOV_THRESHOLD,
    basis=None,
    **select_kw,
) -> tuple[np.ndarray, dict]:
    """One MDF step (Eq. S11): the MDF of one lens given its latent image.

    Parameters
    ----------
    op : LensBlur
        Operator of this lens; its ``poses`` are the pose grid.
    latent, blurred : (H, W) float32 grey images
    prior : (N,) optional, the other lens's MDF on the same grid (``w~``)
    alpha : float, DL-prior weight (:func:`prior_weight`); 0 disables it
    lam : float, sparsity weight (:data:`LAMBDA3`)
    x0 : (N,) optional warm start
    pixels : optional flat pixel indices (default: chosen by ``sampling``, see
        :func:`mdf_system`)
    constraint : {"simplex", "lasso", "tikhonov"}
        ``"simplex"`` (default): ``w >= 0, sum w = 1`` — an MDF is the
        fraction of the exposure spent at each pose, so it is a distribution;
        ``lam`` then has no effect (the l1 norm is 1). ``"lasso"``: the
        paper's literal non-negative LASSO with ``lam``, rescaled to sum 1
        afterwards. On gradients the grid cannot represent a continuous
        motion exactly and the free LASSO inflates the mass to make up for it
        (1.36 on the motorcycle capture), which the rescaling then loses:
        reblur PSNR 30.6 dB against 43.9 dB with the simplex (docs/mdf.md).
        ``"tikhonov"`` (ours, in the spirit of the kernel step of Pan et al.
        2014): non-negative least squares with ``tikhonov * mean(diag C) *
        ||w||^2`` instead of the simplex, then weights below
        ``tikhonov_threshold * max`` set to 0 and the rest normalised; the
        quadratic penalty spreads the mass instead of concentrating it
        (docs/mdf.md, "Blind behaviour").
    tikhonov, tikhonov_threshold : float
        Relative Tikhonov weight and clean-up threshold of ``"tikhonov"``.
    basis : (N, M) array_like, optional
        Estimate ``w = basis @ v`` with ``v >= 0`` instead of ``w`` itself:
        non-negative columns that sum to 1 (each spreads a unit of mass over
        the grid), e.g. :func:`dualdeblur.poses.coarse_basis` for a lens that
        resolves the grid only at a coarser step. The Gram system becomes
        ``basis^T C basis``, ``basis^T d`` (exact), ``sum w = sum v``.

    Returns
    -------
    mdf : (N,) float64
    info : dict (solver record, pixel count, Gram scale)
    """
    n = len(op.poses)
    if prior is not None:
        prior = np.asarray(prior, np.float64).reshape(-1)
        if prior.shape[0] != n:
            raise ValueError(f"prior has {prior.shape[0]} weights but the grid has {n} poses")
    if alpha < 0:
        raise ValueError(f"alpha must be >= 0, got {alpha}")
    if basis is not None:
        basis = np.asarray(basis, np.float64)
        if basis.ndim != 2 or basis.shape[0] != n:
            raise ValueError(f"basis must be ({n}, M) for a grid of {n} poses, got {basis.shape}")
        if np.any(basis < 0) or not np.allclose(basis.sum(axis=0), 1.0):
            raise ValueError("basis columns must be non-negative and sum to 1")
    C, d, sysinfo = mdf_system(
        op, latent, blurred, pixels, keep_gradients=keep_gradients, **select_kw
    )
    if prior is not None and alpha > 0:
        C = C + alpha * np.eye(n)
        d = d + alpha * prior
    if constraint not in ("simplex", "lasso", "tikhonov"):
        raise ValueError(
            f"constraint must be 'simplex', 'lasso' or 'tikhonov', got {constraint!r}"
        )
    if basis is not None:
        C = basis.T @ C @ basis
        d = basis.T @ d
        if x0 is not None:  # the coarse weights whose spread is nearest x0 (non-negative)
            x0 = np.maximum(np.linalg.lstsq(basis, np.asarray(x0, np.float64), rcond=None)[0], 0)
        n = basis.shape[1]
    if constraint == "tikhonov":
        if tikhonov < 0 or not 0 <= tikhonov_threshold < 1:
            raise ValueError(
                f"need tikhonov >= 0 and tikhonov_threshold in [0, 1), got {tikhonov}, "
                f"{tikhonov_threshold}"
            )
        C = C + (tikhonov * float(np.trace(C)) / n) * np.eye(n)
        w, info = nonneg_lasso_gram(C, d, lam=0.0, x0=x0)
        if w.max(initial=0.0) > 0:
            w = np.where(w >= tikhonov_threshold * w.max(), w, 0.0)
    else:
        w, info = nonneg_lasso_gram(C, d, lam=lam, x0=x0, simplex=constraint == "simplex")
    if basis is not None:
        w = basis @ w
    total = w.sum()
    if total > 0:
        w = w / total
    return w, {
        "solver": info,
        "n_pixels": int(len(sysinfo["pixels"])),
        "gram_scale": sysinfo["scale"],
        "mass": float(total),
    }


def estimate_mdf_pair(
    ops: dict,
    latents: dict,
    blurred: dict,
    *,
    alpha: float,
    x0: dict | None = None,
    keep_gradients: float = 1.0,
    **select_kw,
) -> tuple[dict, dict]:
    """Both MDFs at once: the DL-prior objective minimised jointly.

    ::

        min  sum_k ||A_k w_k - b_k||^2 + alpha ||w_n - w_w||^2,   w_k in the simplex

    is the sum over both lenses of Eq. S11 (thesis 5.18), the objective the
    paper minimises one lens at a time with the other's MDF as the prior. One
    lens at a time is block-coordinate descent on it, and both MDFs start as
    the same delta: with a strong ``alpha`` each step keeps each MDF at the
    other's, and the alternation never leaves the delta (measured: with
    ``alpha_base = 40`` the motorcycle estimate stays at one pose). Solving
    for both at once (a ``2N`` Gram system with the coupling blocks
    ``-alpha I``) has the same minimiser and no such trap; as ``alpha`` grows
    it becomes one MDF fitted to both lenses' data.

    Parameters
    ----------
    ops, latents, blurred : {"narrow", "wide": ...}
        Per lens as in :func:`estimate_mdf` (the operators share one pose grid).
    alpha : float >= 0, DL-prior weight (0: two independent estimates)
    x0 : {"narrow", "wide": (N,)} optional warm starts
    keep_gradients, **select_kw : as :func:`mdf_system`

    Returns
    -------
    mdfs : {"narrow", "wide": (N,) float64}, each on the simplex
    info : dict (solver record, pixel counts)
    """
    if alpha < 0:
        raise ValueError(f"alpha must be >= 0, got {alpha}")
    keys = ("narrow", "wide")
    n = len(ops["narrow"].poses)
    if len(ops["wide"].poses) != n:
        raise ValueError("the two operators must share one pose grid")
    systems = {
        k: mdf_system(ops[k], latents[k], blurred[k], keep_gradients=keep_gradients, **select_kw)
        for k in keys
    }
    eye = alpha * np.eye(n)
    C = np.block(
        [
            [systems["narrow"][0] + eye, -eye],
            [-eye, systems["wide"][0] + eye],
        ]
    )
    d = np.concatenate([systems["narrow"][1], systems["wide"][1]])
    start = None if x0 is None else np.concatenate([np.asarray(x0[k], np.float64) for k in keys])
    w, info = nonneg_lasso_gram(C, d, lam=0.0, x0=start, simplex=True, blocks=2)
    wn, ww = np.split(w, 2)
    return {"narrow": wn, "wide": ww}, {
        "solver": info,
        "n_pixels": {k: int(len(systems[k][2]["pixels"])) for k in keys},
    }
