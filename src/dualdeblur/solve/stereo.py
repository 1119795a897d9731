"""Semi-global stereo matching along the baseline, for the depth step.

:func:`match_sgbm` finds the disparity ``d`` of every narrow pixel between the
narrow image and the wide image mapped into the narrow's geometry
(``L_n(y) = L_w->n(y - d(y) u)``, ``u`` the unit baseline direction; see
:mod:`dualdeblur.solve.depth`). Steps:

1. **Rectify.** Both images are rotated (exactly, for baselines along ``±x``
   or ``±y``) so that ``u`` points along ``+x``; the narrow image is the left
   image of OpenCV's convention ``L(x) = R(x - d)``. The wide image is mapped
   onto a canvas that extends ``pad`` pixels to the left of the narrow grid,
   so that a narrow-wide rig keeps the wide pixels outside the narrow's field
   of view that the border pixels match.
2. **Match resolution.** Where the wide lens has fewer pixels per radian
   (``s = f_w / f_n < 1``), the narrow image is area-downsampled by ``s`` and
   upsampled back, so that both images carry the same detail.
3. **SGBM** (``cv2.StereoSGBM``, 8 paths) from left to right and, on the
   mirrored pair, from right to left; a left-right check keeps the pixels whose
   two disparities agree within :data:`LR_TOLERANCE_PX`.
4. **Occlusions.** Rejected pixels take the smaller disparity (the farther
   surface) of the nearest accepted pixels on their row, the simulator's
   disocclusion rule; a 3x3 median removes isolated speckles.
5. **Sub-pixel refinement.** One Lucas-Kanade step along ``x``: with
   ``R_d(x) = R(x - d(x))`` and ``g = dR/dx (x - d(x))``,
   ``delta = -G(w g (L - R_d)) / G(w g^2)``, ``G`` a guided filter
   (:func:`guided_filter`, radius :data:`REFINE_RADIUS_PX`, guided by the
   narrow image, so that the window stays on the pixel's own surface) and
   ``w`` the left-right weight (1 accepted, 0.01 rejected); clipped to
   ``±MAX_REFINE_PX`` and not taken where ``G(w)`` is below 0.5. SGBM's own
   sub-pixel fit is biased towards integers (docs/experiments/depth.md).
6. **Edge-aware weighted median** (:func:`weighted_median_disparity`): each
   pixel takes the median of the disparities in a
   ``(2 WM_RADIUS_PX + 1)``-pixel window, weighted by the guided filter's
   similarity of the narrow image and by the left-right check (1 accepted,
   :data:`WM_REJECTED_WEIGHT` rejected). It moves depth edges onto image
   edges and averages the refinement's sub-pixel noise.

Conventions
-----------
Disparities are in pixels of the narrow grid, positive and larger for nearer
points; ``(x, y)`` = (column, row).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from ..camera import Rig

__all__ = [
    "LR_TOLERANCE_PX",
    "MAX_REFINE_PX",
    "REFINE_RADIUS_PX",
    "SGBM_BLOCK_PX",
    "GUIDE_EPS",
    "WM_RADIUS_PX",
    "WM_REJECTED_WEIGHT",
    "WM_STEP_PX",
    "StereoMatch",
    "fill_farther_along_rows",
    "guided_filter",
    "match_sgbm",
    "rectifying_affine",
    "weighted_median_disparity",
]

#: SGBM block side (pixels, odd). 3 beat 5 and 7 on the depth edges of the
#: bundled scenes, which carry most of the error (docs/experiments/depth.md).
SGBM_BLOCK_PX = 3
#: Largest |left - right| disparity difference (pixels) of an accepted pixel.
LR_TOLERANCE_PX = 1.0
#: Guided-filter window radius (pixels) of the sub-pixel Lucas-Kanade step.
REFINE_RADIUS_PX = 2
#: Largest change (pixels) of the sub-pixel step.
MAX_REFINE_PX = 0.75
#: Guided-filter regulariser ``eps`` (grey levels in [0, 1], squared): edges of
#: a smaller local variance than this are smoothed over.
GUIDE_EPS = 1e-3
#: Window radius (pixels) of the edge-aware weighted median (3: a 7x7 window).
WM_RADIUS_PX = 3
#: Weighted-median weight of a pixel rejected by the left-right check (accepted:
#: 1). 0.05 lets the foreground spread into the occlusions that step 4 filled
#: with the background; 1 (no weighting) has more bad pixels
#: (docs/experiments/depth.md).
WM_REJECTED_WEIGHT = 0.5
#: Bin spacing (pixels) of the weighted median's disparity histogram; a 1 px
#: spacing loses sub-pixel accuracy (more bad pixels, docs/experiments/depth.md).
WM_STEP_PX = 0.5
#: At most this many bins; wider ranges get a coarser spacing.
WM_MAX_BINS = 32
#: cv2.boxFilter takes at most this many channels at once.
_BOX_MAX_CHANNELS = 128


@dataclass(frozen=True)
class StereoMatch:
    """Result of :func:`match_sgbm`.

    Attributes
    ----------
    disparity : (Hn, Wn) float32 ndarray, pixels
        Along the baseline, on the narrow grid; finite, within the searched range.
    consistent : (Hn, Wn) bool ndarray
        True where the left-right check accepted the match, False where the
        value was filled from the farther neighbour (occlusions, mismatches).
    """

    disparity: np.ndarray
    consistent: np.ndarray


def rectifying_affine(direction, shape) -> tuple[np.ndarray, tuple[int, int]]:
    """The rotation that turns the baseline direction into ``+x``.

    Parameters
    ----------
    direction : (2,) array_like
        Baseline direction ``(u_x, u_y)`` in the image (any length > 0).
    shape : (H, W)
        Size of the grid to rotate.

    Returns
    -------
    A : (2, 3) float64 ndarray
        ``q = A @ (x, y, 1)``: rectified coordinates of grid pixel ``(x, y)``.
        Integer pixels map to integer pixels when the direction is along an axis.
    size : (width, height)
        The rectified canvas holding the rotated grid.
    """
    ux, uy = (float(v) for v in np.asarray(direction, np.float64).ravel()[:2])
    n = math.hypot(ux, uy)
    if not n > 0:
        raise ValueError(f"direction must be a nonzero (2,) vector, got ({ux:g}, {uy:g})")
    c, s = ux / n, uy / n
    for cq, sq in ((1, 0), (0, 1), (-1, 0), (0, -1)):  # snap axis directions: exact warps
        if abs(c - cq) < 1e-9 and abs(s - sq) < 1e-9:
            c, s = float(cq), float(sq)
    rot = np.array([[c, s], [-s, c]])  # rot @ u = (1, 0)
    h, w = shape
    corners = np.array([[0, 0], [w - 1, 0], [0, h - 1], [w - 1, h - 1]], np.float64)
    q = corners @ rot.T
    lo = np.floor(q.min(axis=0) + 1e-9)
    hi = np.ceil(q.max(axis=0) - 1e-9)
    A = np.hstack([rot, -lo[:, None]])
    size = (int(hi[0] - lo[0]) + 1, int(hi[1] - lo[1]) + 1)
    return A, size


def _affine_inverse(A: np.ndarray) -> np.ndarray:
    M = np.linalg.inv(np.vstack([A, [0.0, 0.0, 1.0]]))
    return M[:2]


def _compose(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``A ∘ B`` for (2, 3) affine maps (``B`` first)."""
    return (np.vstack([A, [0, 0, 1.0]]) @ np.vstack([B, [0, 0, 1.0]]))[:2]


def _sgbm(left: np.ndarray, right: np.ndarray, d_min: int, n_disp: int) -> np.ndarray:
    """OpenCV SGBM ``left(x) = right(x - d)``, ``d`` in [d_min, d_min + n_disp); NaN invalid."""
    # SGBM leaves the first d_min + n_disp columns invalid and gets the last one wrong: pad both
    pad = max(0, d_min + n_disp)
    tail = SGBM_BLOCK_PX + 1
    lp = cv2.copyMakeBorder(left, 0, 0, pad, tail, cv2.BORDER_REPLICATE)
    rp = cv2.copyMakeBorder(right, 0, 0, pad, tail, cv2.BORDER_REPLICATE)
    bs = SGBM_BLOCK_PX
    sgbm = cv2.StereoSGBM_create(
        minDisparity=d_min,
        numDisparities=n_disp,
        blockSize=bs,
        P1=8 * bs * bs,
        P2=32 * bs * bs,
        disp12MaxDiff=-1,
        uniquenessRatio=5,
        speckleWindowSize=0,
        preFilterCap=63,
        mode=cv2.STEREO_SGBM_MODE_HH,
    )
    d = sgbm.compute(lp, rp)[:, pad:-tail].astype(np.float32) / 16.0
    d[d < d_min - 0.5] = np.nan
    return d


def fill_farther_along_rows(d: np.ndarray, good: np.ndarray) -> np.ndarray:
    """Rejected pixels take the smaller disparity of the nearest good pixels on their row.

    Parameters
    ----------
    d : (H, W) float ndarray, pixels
        Disparities (any value where ``good`` is False).
    good : (H, W) bool ndarray
        The pixels to keep.

    Returns
    -------
    (H, W) ndarray
        ``d`` where ``good``; elsewhere the smaller (farther) of the nearest
        good values to the left and right on the row (the background of an
        occlusion); rows without a good pixel take the median of all good ones
        (0 if none).
    """
    h, w = d.shape
    cols = np.broadcast_to(np.arange(w)[None, :], (h, w))
    rows = np.broadcast_to(np.arange(h)[:, None], (h, w))
    left = np.maximum.accumulate(np.where(good, cols, -1), axis=1)
    right = np.minimum.accumulate(np.where(good, cols, w)[:, ::-1], axis=1)[:, ::-1]
    dl = np.where(left >= 0, d[rows, np.clip(left, 0, w - 1)], np.inf)
    dr = np.where(right < w, d[rows, np.clip(right, 0, w - 1)], np.inf)
    out = np.where(good, d, np.minimum(dl, dr))
    if not np.isfinite(out).all():  # rows without any good pixel
        fallback = float(np.median(d[good])) if good.any() else 0.0
        out[~np.isfinite(out)] = fallback
    return out


def _box(a: np.ndarray, r: int) -> np.ndarray:
    """Mean over a (2r+1)x(2r+1) window (reflected borders), any number of channels."""
    k = (2 * r + 1, 2 * r + 1)
    if a.ndim == 3 and a.shape[2] > _BOX_MAX_CHANNELS:
        parts = [
            _box(np.ascontiguousarray(a[..., i : i + _BOX_MAX_CHANNELS]), r)
            for i in range(0, a.shape[2], _BOX_MAX_CHANNELS)
        ]
        return np.concatenate([p.reshape(a.shape[:2] + (-1,)) for p in parts], axis=2)
    out = cv2.boxFilter(a, -1, k, normalize=True, borderType=cv2.BORDER_REFLECT)
    return out.reshape(a.shape)


def guided_filter(guide, src, radius_px: int, eps: float) -> np.ndarray:
    """Grey guided filter (He et al. 2010) of one or several images.

    Parameters
    ----------
    guide : (H, W) float ndarray, [0, 1]
        Guide image ``I`` (grey).
    src : (H, W) or (H, W, K) float ndarray
        Images ``p`` to filter (each channel on its own).
    radius_px : int, pixels
        Window radius ``r`` >= 1 (windows of ``(2r+1) x (2r+1)``).
    eps : float, > 0
        Regulariser (units of ``I`` squared).

    Returns
    -------
    (H, W) or (H, W, K) float32 ndarray
        ``q = mean_w(a) I + mean_w(b)``, like ``src``.

    Notes
    -----
    In every window ``w``, ``q = a I + b`` with ``a = cov_w(I, p) / (var_w(I) +
    eps)``, ``b = mean_w(p) - a mean_w(I)`` (He et al. 2010, Eqs. 7-8); each
    pixel averages the ``(a, b)`` of the windows holding it. Linear in ``p``;
    an edge of ``I`` stronger than ``sqrt(eps)`` stops the smoothing. Means are
    ``cv2.boxFilter`` with reflected borders.
    """
    I = np.asarray(guide, np.float32)
    p = np.asarray(src, np.float32)
    if I.ndim != 2 or p.shape[:2] != I.shape or p.ndim not in (2, 3):
        raise ValueError(
            f"guided_filter needs a (H, W) guide and a (H, W) or (H, W, K) source of the "
            f"same H, W; got {I.shape} and {p.shape}"
        )
    if (
        isinstance(radius_px, bool)
        or not isinstance(radius_px, (int, np.integer))
        or radius_px < 1
    ):
        raise ValueError(f"radius_px must be an integer >= 1, got {radius_px!r}")
    if not (math.isfinite(eps) and eps > 0):
        raise ValueError(f"eps must be finite and > 0, got {eps!r}")
    r = int(radius_px)
    p3 = np.ascontiguousarray(p.reshape(p.shape[:2] + (-1,)))
    m_i = _box(I, r)
    inv_var = 1.0 / (_box(I * I, r) - m_i * m_i + np.float32(eps))
    m_p = _box(p3, r)
    a = _box(p3 * I[..., None], r)
    a -= m_i[..., None] * m_p
    a *= inv_var[..., None]  # a = cov(I, p) / (var(I) + eps)
    m_p -= a * m_i[..., None]  # b
    q = _box(a, r)
    q *= I[..., None]
    q += _box(m_p, r)
    return q.reshape(p.shape).astype(np.float32, copy=False)


def weighted_median_disparity(
    disparity,
    guide,
    weight=None,
    *,
    radius_px: int = WM_RADIUS_PX,
    eps: float = GUIDE_EPS,
    step_px: float = WM_STEP_PX,
    max_bins: int = WM_MAX_BINS,
) -> np.ndarray:
    """Edge-aware weighted median of a disparity map, guided by the image.

    Parameters
    ----------
    disparity : (H, W) float ndarray, pixels
        Finite disparities.
    guide : (H, W) float ndarray, [0, 1]
        Grey image whose edges the result follows (the narrow image).
    weight : (H, W) float ndarray, >= 0, optional
        Trust in each input disparity (e.g. 1 where the left-right check
        passed, less where it failed); all ones if None.
    radius_px : int, pixels
        Window radius of the guided filter (>= 1).
    eps : float, > 0
        Guided-filter regulariser (grey levels squared).
    step_px : float, pixels
        Bin spacing of the disparity histogram (> 0).
    max_bins : int
        Largest number of bins (>= 4); wider ranges get a coarser spacing.

    Returns
    -------
    (H, W) float32 ndarray, pixels
        At each pixel the disparity ``t`` where the weighted cumulative
        distribution ``F(t)`` of its window first reaches 1/2, within the
        input's range.

    Notes
    -----
    ``F_x(t) = sum_y k(x, y) w(y) H(t - d(y)) / sum_y k(x, y) w(y)`` with ``k``
    the guided filter's kernel (:func:`guided_filter`, which need not be
    computed: it is linear, so filtering the images ``w H(t_j - d)`` and
    ``w`` does it) at bins ``t_j`` of spacing ``step``. ``H`` is a ramp of
    width ``2 step`` (``clip((t - d) / (2 step) + 1/2, 0, 1)``), so ``F`` of
    a constant disparity is linear between the two bins around it and the
    linear interpolation of the crossing returns it exactly. Cost:
    ``4 (n_bins + 2)`` box filters (~40 ms at 370x250 for 40 bins).
    """
    d = np.asarray(disparity, np.float32)
    I = np.asarray(guide, np.float32)
    if d.ndim != 2 or I.shape != d.shape:
        raise ValueError(
            f"weighted_median_disparity needs (H, W) disparity and guide of one shape, "
            f"got {d.shape} and {I.shape}"
        )
    if not np.all(np.isfinite(d)):
        raise ValueError("disparity has NaN or inf values; fill them first")
    if not (math.isfinite(step_px) and step_px > 0):
        raise ValueError(f"step_px must be finite and > 0 pixels, got {step_px!r}")
    if isinstance(max_bins, bool) or not isinstance(max_bins, (int, np.integer)) or max_bins < 4:
        raise ValueError(f"max_bins must be an integer >= 4, got {max_bins!r}")
    if weight is None:
        w = None
    else:
        w = np.asarray(weight, np.float32)
        if w.shape != d.shape:
            raise ValueError(f"weight must have the disparity's shape {d.shape}, got {w.shape}")
        if not (np.all(np.isfinite(w)) and np.all(w >= 0) and w.max() > 0):
            raise ValueError("weight must be finite, >= 0 and not all zero")
    lo, hi = float(d.min()), float(d.max())
    step = max(float(step_px), (hi - lo) / (max_bins - 3))
    if hi - lo < 1e-6:
        return d.copy()
    n = int(math.ceil((hi - lo) / step)) + 3
    t = (lo - step + step * np.arange(n)).astype(np.float32)
    cdf = np.clip((t[None, None, :] - d[..., None]) / np.float32(2 * step) + 0.5, 0.0, 1.0)
    if w is None:
        F = guided_filter(I, cdf, radius_px, eps)
        half = np.float32(0.5)
    else:
        cdf *= w[..., None]
        F = guided_filter(I, np.concatenate([cdf, w[..., None]], axis=2), radius_px, eps)
        half = 0.5 * np.maximum(F[..., -1], 1e-6)  # F_x(t) = G(w H) / G(w) >= 1/2
        F = F[..., :-1]
        half = half[..., None]
    k = np.clip(np.argmax(F >= half, axis=2), 1, n - 1)  # first bin at or above 1/2
    f_hi = np.take_along_axis(F, k[..., None], axis=2)[..., 0]
    f_lo = np.take_along_axis(F, (k - 1)[..., None], axis=2)[..., 0]
    h = half if np.ndim(half) == 0 else half[..., 0]
    frac = np.clip((h - f_lo) / np.maximum(f_hi - f_lo, 1e-12), 0.0, 1.0)
    return np.clip(t[k - 1] + frac * np.float32(step), lo, hi).astype(np.float32)


def _refine(left, right, d, weight, xs, ys, guide):
    """One Lucas-Kanade step of the disparity along x (module docstring, step 5)."""
    grad = cv2.Sobel(right, cv2.CV_32F, 1, 0, ksize=3) / 8.0
    mx = (xs - d).astype(np.float32)
    r_d = cv2.remap(right, mx, ys, cv2.INTER_CUBIC, borderMode=cv2.BORDER_REPLICATE)
    g = cv2.remap(grad, mx, ys, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    terms = np.dstack([weight * g * (left - r_d), weight * g * g, weight])
    num, den, support = np.moveaxis(guided_filter(guide, terms, REFINE_RADIUS_PX, GUIDE_EPS), 2, 0)
    den = den + 1e-5
    ok = (support > 0.5) & (den > 1e-5)  # no step where most matches were rejected
    delta = np.clip(-num / np.maximum(den, 1e-5), -MAX_REFINE_PX, MAX_REFINE_PX)
    return d + np.where(ok, delta, 0.0)


def match_sgbm(narrow, wide, rig: Rig, d_range: tuple[float, float]) -> StereoMatch:
    """Disparity of the narrow view by semi-global matching (module docstring).

    Parameters
    ----------
    narrow : (Hn, Wn) float ndarray, [0, 1]
        Grey narrow image of size ``rig.narrow.shape``.
    wide : (Hw, Ww) float ndarray, [0, 1]
        Grey wide image of size ``rig.wide.shape`` (not warped).
    rig : Rig
        Intrinsics and baseline (``rig.baseline[:2]`` nonzero).
    d_range : (d_lo, d_hi), pixels
        Disparities searched (``d_lo < d_hi``; negative allowed); the result is
        clipped to it.

    Returns
    -------
    StereoMatch
        ``disparity`` (Hn, Wn) float32 pixels along the baseline and
        ``consistent`` (Hn, Wn) bool.

    Raises
    ------
    ValueError
        Images of other sizes than the rig's, a rig without baseline or an
        empty range.
    """
    n_img = np.asarray(narrow, np.float32)
    w_img = np.asarray(wide, np.float32)
    if n_img.shape != rig.narrow.shape or w_img.shape != rig.wide.shape:
        raise ValueError(
            f"match_sgbm needs grey images of the rig's sizes: narrow {rig.narrow.shape}, "
            f"wide {rig.wide.shape} (H, W); got {n_img.shape} and {w_img.shape}"
        )
    lo, hi = (float(v) for v in d_range)
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ValueError(f"d_range must be finite pixels with d_lo < d_hi, got ({lo:g}, {hi:g})")
    b = np.asarray(rig.baseline, np.float64)[:2]
    if not float(np.hypot(*b)) > 0:
        raise ValueError(f"match_sgbm needs a baseline: rig.baseline is {rig.baseline.tolist()} m")

    # 1) rectify: narrow grid -> canvas (q = A p), wide on a canvas padded on the left
    A, (cw, ch) = rectifying_affine(b, rig.narrow.shape)
    d_min = int(math.floor(lo))
    n_disp = 16 * max(1, math.ceil((math.ceil(hi) - d_min + 1) / 16))
    pad = max(0, d_min + n_disp) + 1
    shift = np.array([[1.0, 0.0, pad], [0.0, 1.0, 0.0]])  # canvas q -> padded canvas
    A_pad = _compose(shift, A)
    size = (cw + pad, ch)
    s = rig.wide.focal_px / rig.narrow.focal_px
    n_src = n_img
    if s < 0.99:  # 2) the wide lens resolves less: take the same detail out of the narrow
        hn, wn = n_img.shape
        small_size = (max(1, round(wn * s)), max(1, round(hn * s)))
        small = cv2.resize(n_img, small_size, interpolation=cv2.INTER_AREA)
        n_src = cv2.resize(small, (wn, hn), interpolation=cv2.INTER_LINEAR)
    left = cv2.warpAffine(
        n_src, A_pad, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
    )
    guide = left
    if n_src is not n_img:  # the refinement's windows follow the full-detail narrow image
        guide = cv2.warpAffine(
            n_img, A_pad, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
        )
    # padded canvas -> narrow pixel -> wide pixel (a homography when the lenses are not parallel)
    H = rig.wide.K @ rig.lens_rotation("narrow").T @ np.linalg.inv(rig.narrow.K)
    to_wide = H @ np.vstack([_affine_inverse(A_pad), [0.0, 0.0, 1.0]])
    to_wide /= to_wide[2, 2]
    w_src = w_img
    if s > 1.01:
        w_src = cv2.GaussianBlur(w_img, (0, 0), 0.5 * math.sqrt(s * s - 1.0))
    warp_args = dict(
        flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_REPLICATE
    )
    if np.any(rig.rotation):
        right = cv2.warpPerspective(w_src, to_wide, size, **warp_args)
    else:
        right = cv2.warpAffine(w_src, to_wide[:2], size, **warp_args)
    # canvas pixels that the narrow grid and the wide image really cover
    qy, qx = np.mgrid[0:ch, 0 : cw + pad].astype(np.float64)
    p = _affine_inverse(A_pad)
    px = p[0, 0] * qx + p[0, 1] * qy + p[0, 2]
    py = p[1, 0] * qx + p[1, 1] * qy + p[1, 2]
    hn, wn = rig.narrow.shape
    in_narrow = (px > -0.5) & (px < wn - 0.5) & (py > -0.5) & (py < hn - 0.5)
    wz = to_wide[2, 0] * qx + to_wide[2, 1] * qy + to_wide[2, 2]
    wx = (to_wide[0, 0] * qx + to_wide[0, 1] * qy + to_wide[0, 2]) / wz
    wy = (to_wide[1, 0] * qx + to_wide[1, 1] * qy + to_wide[1, 2]) / wz
    hw, ww = rig.wide.shape
    in_wide = (wx > -0.5) & (wx < ww - 0.5) & (wy > -0.5) & (wy < hw - 0.5)

    # 3) SGBM both ways (right-to-left on the mirrored pair) and the left-right check
    to_u8 = lambda a: np.round(np.clip(a, 0.0, 1.0) * 255.0).astype(np.uint8)  # noqa: E731
    l8, r8 = to_u8(left), to_u8(right)
    d_l = _sgbm(l8, r8, d_min, n_disp)
    d_r = _sgbm(r8[:, ::-1].copy(), l8[:, ::-1].copy(), d_min, n_disp)[:, ::-1]
    rows = np.arange(ch)[:, None]
    cols = np.arange(cw + pad)[None, :]
    src = cols - np.round(np.nan_to_num(d_l, nan=0.0)).astype(int)
    src_ok = (src >= 0) & (src < cw + pad)
    src = np.clip(src, 0, cw + pad - 1)
    good = (
        np.isfinite(d_l)
        & src_ok
        & in_wide[rows, src]
        & (np.abs(np.nan_to_num(d_r[rows, src], nan=np.inf) - d_l) <= LR_TOLERANCE_PX)
    )
    good &= in_narrow

    # 4) occlusions: the farther neighbour; speckles: a 3x3 median
    d = fill_farther_along_rows(np.nan_to_num(d_l, nan=0.0), good).astype(np.float32)
    d = cv2.medianBlur(d, 3)

    # 5) sub-pixel step, 6) edge-aware weighted median
    xs = np.broadcast_to(np.arange(cw + pad, dtype=np.float32)[None, :], (ch, cw + pad))
    ys = np.broadcast_to(np.arange(ch, dtype=np.float32)[:, None], (ch, cw + pad))
    good_f = good.astype(np.float32)
    d = _refine(
        left,
        right,
        d,
        good_f + 0.01,
        np.ascontiguousarray(xs),
        np.ascontiguousarray(ys),
        guide,
    )
    d = np.clip(d, lo, hi).astype(np.float32)
    d = weighted_median_disparity(d, left, np.where(good, 1.0, WM_REJECTED_WEIGHT))

    # back onto the narrow grid: dst p reads canvas A_pad p
    back = dict(flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_REPLICATE)
    # WARP_INVERSE_MAP takes dst -> src, i.e. narrow pixel -> canvas: A_pad
    disp = cv2.warpAffine(d, A_pad, (wn, hn), **back)
    ok = cv2.warpAffine(good.astype(np.uint8), A_pad, (wn, hn), **back).astype(bool)
    return StereoMatch(disp.astype(np.float32), ok)
