"""Placement of the tele ("narrow") photo in the main ("wide") photo, from the photos alone.

To deblur a user's photo pair without a hand-written rig file, :func:`fit_placement`
estimates from the two (blurred) photos how the tele lens sits in the main lens's
view: the focal ratio ``s = f_n / f_w`` and the lenses' relative rotation ``R``.
:func:`placement_homography` gives the infinite-depth homography of a fit.

Conventions
-----------
OpenCV camera frame: x right, y down, z forward; pixels ``(x, y) = (column, row)``
with pixel centres at integers. The **wide lens is the reference frame**: a point
``X`` of the wide frame is at ``R @ X + b`` in the narrow frame, ``R`` the rotation
of the rotation vector ``rotation`` (radians, scipy's ``Rotation.from_rotvec``),
``b`` the baseline (metres, ``b[2] == 0``, typically ~1 cm, small against the scene's
depth). Intrinsics ``K = [[f, 0, cx], [0, f, cy], [0, 0, 1]]``, square pixels, and
both principal points are **assumed** at the image centres ``((W - 1) / 2, (H - 1) / 2)``:
a principal-point offset ``delta`` of a lens shifts its image by ``delta``, which to
first order is the rotation ``(-delta_y / f, delta_x / f, 0)`` of that lens (they differ
by a keystone of order ``delta^2 / f``), so an offset is absorbed by the fitted
``rotation``: the fitted rotation is the optical, not the mechanical, one.

The maths
---------
A wide pixel ``x_w`` of depth ``Z`` lands in the narrow photo at::

    y ~ K_n (R K_w^-1 [x_w, 1] Z + b)  =>  y = pi(H x_w) + f_n (b_x, b_y) / (Z h_3),
    H = K_n R K_w^-1,   h_3 = (R K_w^-1 [x_w, 1])_z ~ 1,

``pi`` the perspective division. ``H``, the homography of the points at infinite depth,
has 4 unknowns: ``s`` (``f_w`` is known from EXIF; only the ratio matters) and the 3
components of ``R``. The second term is the **parallax**: along the baseline's image
direction ``d = (b_x, b_y) / |b|`` (``baseline_direction`` rotated by ``R``), of magnitude
``f_n |b| / (Z h_3) >= 0`` (for ``b = (b_x, 0, 0)``, ``b_x > 0``: a near point lies further
right in the narrow photo than ``H`` predicts), unknown per point. So the residual of a
match ``(x_w, y)`` across the baseline, ``(y - pi(H x_w)) . d_perp``, is free of parallax,
and the residual along it, ``(y - pi(H x_w)) . d``, is the unknown parallax.

To first order in the rotation vector ``w``, with ``(u, v) = x_w - c_w``, ``f = f_w``::

    pi(H x_w) - c_n ~ s [(u, v) + w_x (-u v / f, -(f + v^2 / f))
                               + w_y (f + u^2 / f, u v / f) + w_z (-v, u)],

linear in ``(s, s w)``. For a horizontal baseline the across-baseline (y) equation
holds the focal ratio (the scale of ``v``), the roll ``w_z`` (``u``) and the tilt ``w_x``
(a shift ``-s f w_x``); the **pan** ``w_y`` shifts x by ``s f w_y`` -- indistinguishable
from a constant parallax, i.e. from the scene's mean inverse depth -- and enters the
y equation only through the keystone ``s w_y u v / f``: a few pixels at the corners
for a degree. So the pan is the weakly identified parameter: its standard error is
about ``sigma / (s rms(u v / f) sqrt(N))`` for ``N`` inliers of across-baseline noise
``sigma``; a pan error ``e`` (radians) shifts every parallax by ``f_n e``, i.e. biases
the inverse depth by ``e / |b|`` (``0.05 deg`` and ``1 cm``: ``0.087 / m``).
(For another baseline direction the same holds for the rotation about the image axis
perpendicular to ``d``.)

The fit:

1. feature matches (:func:`dualdeblur.solve.correspondences.feature_matches`:
   SIFT on the photos reduced to at most ``max_side_px``, ratio test, mutual check);
2. a first rotation ``R0`` from OpenCV's RANSAC similarity (a loose threshold, for the
   parallax), for misplacements too large for a linear model; then RANSAC on the
   across-baseline equation linearised about ``R0`` with the 3 well-identified
   parameters (the pan held): minimal samples of 3 matches, residuals in units of the
   coarser photo's matching pixel, MSAC score; a least squares of all 4 on its
   consensus;
3. a match is an inlier when its across-baseline residual is within
   :data:`INLIER_THRESHOLD_PX` matching pixels and its parallax within
   :data:`MAX_PARALLAX_SPREAD` of the median parallax (a loose window: the parallax
   of true matches varies with depth; it only rejects the rare false match that
   agrees across the baseline by chance);
4. :func:`scipy.optimize.least_squares` (``loss="soft_l1"``) of ``(s, rotation)`` on the
   exact across-baseline residuals of the inliers. The along-baseline residual enters
   only as a one-sided bound: when more than :data:`PARALLAX_QUANTILE` of the inliers
   would lie "beyond infinity" (parallax below ``-PARALLAX_MARGIN_PX`` matching
   pixels), the pan is moved to the bound and held while the rest is fitted again.
   A per-point parallax is free, so nothing else of the along-baseline residual is
   used. (Measured: the bound changes nothing on the sharp benchmark pairs, whose
   nearest parallax is several pixels, and little on blurred ones; it is a guard that
   keeps far scenes from "negative depths".)
5. dense correspondences (:func:`dualdeblur.solve.correspondences.dense_correspondences`:
   the wide photo warped into the narrow photo's geometry with the fitted ``H``, DIS
   flow both ways on a grid of textured pixels) give thousands of matches, refined as in
   steps 3-4 together with the feature inliers. The working size starts at
   ``max_side_px`` and shrinks (:data:`DENSE_SCALE_STEP`) while the across-baseline
   rms exceeds :data:`DENSE_RMS_MAX_PX` working pixels: differently blurred photos
   give biased flow at fine scales, the pan is best measured where the blur spans a
   few working pixels. Two passes at the chosen size.

A blurred photo's position is defined only up to its blur kernel's centroid: a
kernel whose centroid is ``c`` px off its centre shifts the fit like a rotation of
``c / f``. Measured accuracy: docs/photos.md and docs/experiments/photos.md
(``benchmarks/bench_placement.py``, ``benchmarks/bench_phone.py``).

The fitted placement is checked (:class:`PlacementError`): enough inliers
(:data:`MIN_INLIERS`), a focal ratio >= 1 (otherwise the photos are swapped), the
EXIF ratio within :data:`RATIO_TOLERANCE`, the tele's field inside the main's
(:data:`OUTSIDE_TOLERANCE`) and correspondences over enough of the tele photo
(:data:`MIN_COVERAGE`).
"""

from __future__ import annotations

from dataclasses import dataclass
from numbers import Integral, Real

import cv2
import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from ..colour import grey
from ._tele_geometry import (
    _K,
    _basis,
    _centre,
    _homography,
    _hw,
    _initial_rotation,
    _linear_columns,
    _parallax_direction,
    _residuals,
    _rotvec_from_q,
)
from .correspondences import dense_correspondences, feature_matches, project

__all__ = [
    "COVERAGE_GRID",
    "DENSE_MIN_SIDE_PX",
    "DENSE_PASSES",
    "DENSE_RMS_MAX_PX",
    "DENSE_SCALE_STEP",
    "INLIER_THRESHOLD_PX",
    "MAX_PARALLAX_SPREAD",
    "MIN_COVERAGE",
    "MIN_DENSE",
    "MIN_INLIERS",
    "OUTSIDE_TOLERANCE",
    "PARALLAX_MARGIN_PX",
    "PARALLAX_QUANTILE",
    "RANSAC_ITERATIONS",
    "RANSAC_THRESHOLD_PX",
    "RATIO_TOLERANCE",
    "SIMILARITY_THRESHOLD",
    "Placement",
    "PlacementError",
    "fit_placement",
    "placement_homography",
]

#: Fewest inlier feature matches of a placement: below it the photos are taken not
#: to show the same scene. Measured: different bundled scenes give at most 3 chance
#: inliers, sharp or blurred; a real 640 x 480 pair gives hundreds sharp and about 30
#: under a 15 px blur.
MIN_INLIERS = 20

#: Least fraction of the tele photo's cells (:data:`COVERAGE_GRID`) that hold an
#: inlier: below it the fit rests on a corner of the photo and is unreliable.
MIN_COVERAGE = 0.2

#: Cells (rows, columns) of the coarse grid of the tele photo that measures coverage.
COVERAGE_GRID = (8, 8)

#: Largest relative difference between the fitted focal ratio and the EXIF one.
RATIO_TOLERANCE = 0.25

#: How far (fraction of the main photo's width / height) the tele photo's corners may
#: fall outside the main photo at infinite depth.
OUTSIDE_TOLERANCE = 0.05

#: Reprojection threshold of the first similarity, a fraction of the tele photo's
#: longer side: loose, for the parallax.
SIMILARITY_THRESHOLD = 0.02

#: RANSAC hypotheses (minimal samples of 3 matches).
RANSAC_ITERATIONS = 2000

#: RANSAC's across-baseline inlier threshold, in matching pixels (the larger of a
#: narrow matching pixel and a wide matching pixel seen in the narrow photo). It
#: also holds the linearisation error and the keystone of the pan, left out there.
RANSAC_THRESHOLD_PX = 3.0

#: Final across-baseline inlier threshold, matching pixels.
INLIER_THRESHOLD_PX = 2.0

#: Half-width of the window of plausible parallaxes around the median parallax,
#: a fraction of the tele photo's longer side (a point at a third of the median
#: depth has three times its parallax: typical parallaxes are 1 % of the side).
MAX_PARALLAX_SPREAD = 0.15

#: Dense refinement (step 5): passes, and the fewest dense inliers for a pass to
#: count (the correspondences: :mod:`dualdeblur.solve.correspondences`).
DENSE_PASSES = 2
MIN_DENSE = 50
#: The working size of the dense step: from ``max_side_px`` down by this factor
#: while the rms across-baseline residual of the dense inliers exceeds
#: DENSE_RMS_MAX_PX working pixels (a blurred pair: the flow of differently
#: blurred photos is biased at fine scales; measured best where the blur spans
#: about 5 working pixels, benchmarks/bench_placement.py), but not below
#: DENSE_MIN_SIDE_PX.
DENSE_SCALE_STEP = 2.0 / 3.0
DENSE_RMS_MAX_PX = 0.5
DENSE_MIN_SIDE_PX = 240

#: The parallax bound of the refinement: at most this fraction of the inliers may
#: have a parallax below minus :data:`PARALLAX_MARGIN_PX` matching pixels (points
#: "beyond infinity"); a quantile, not the minimum, so that false matches and
#: noise do not move the pan.
PARALLAX_QUANTILE = 0.05
PARALLAX_MARGIN_PX = 1.0

#: The soft_l1 scale of the refinement, matching pixels.
_LOSS_SCALE_PX = 0.5


class PlacementError(ValueError):
    """The photos cannot be placed: one-line message saying why and what to do."""


@dataclass(frozen=True)
class Placement:
    """How the tele ("narrow") photo sits in the main ("wide") photo.

    Attributes
    ----------
    focal_ratio : float
        ``f_n / f_w``.
    rotation : (3,) float64 ndarray, radians
        Rotation vector of ``R``: a point ``X`` of the wide frame is at
        ``R @ X + baseline`` in the narrow frame.
    offset_px : (2,) float64 ndarray, wide pixels
        ``(x, y)`` where the narrow photo's centre falls in the wide photo at
        infinite depth, minus the wide photo's centre.
    n_matches : int
        Feature matches after the ratio test and the mutual check.
    n_inliers : int
        Feature matches consistent with the placement.
    rms_px : float, narrow pixels at full size
        Root mean square across-baseline residual of the correspondences of the final
        fit (the feature inliers and the dense ones).
    coverage : float
        Fraction of the narrow photo's cells (:data:`COVERAGE_GRID`) holding one of
        those correspondences.
    n_dense : int
        Dense correspondences in the final fit (0: the feature matches alone).
    """

    focal_ratio: float
    rotation: np.ndarray
    offset_px: np.ndarray
    n_matches: int
    n_inliers: int
    rms_px: float
    coverage: float
    n_dense: int = 0

    def __post_init__(self):
        for name in ("rotation", "offset_px"):
            a = np.array(getattr(self, name), np.float64)
            a.flags.writeable = False
            object.__setattr__(self, name, a)


# --------------------------------------------------------------------------
# Geometry
# --------------------------------------------------------------------------


def placement_homography(placement: Placement, narrow_shape, wide_shape, focal_wide_px):
    """The homography of a placement: wide pixels to narrow pixels at infinite depth.

    Parameters
    ----------
    placement : Placement
    narrow_shape, wide_shape : tuple
        ``(H, W)`` or ``(H, W, C)`` of the full-resolution photos.
    focal_wide_px : float, wide pixels
        The wide lens's focal length at full resolution.

    Returns
    -------
    (3, 3) float64 ndarray
        ``H = K_n R K_w^-1`` with ``f_n = focal_ratio * focal_wide_px`` and the
        principal points at the image centres: ``y ~ H [x_w, 1]``.
    """
    f_w = _positive(focal_wide_px, "focal_wide_px")
    return _homography(
        placement.focal_ratio,
        placement.rotation,
        f_w,
        _hw(narrow_shape, "narrow_shape"),
        _hw(wide_shape, "wide_shape"),
    )


# --------------------------------------------------------------------------
# Inputs
# --------------------------------------------------------------------------


def _positive(value, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, Real):
        raise TypeError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if not (np.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    return v


def _grey_image(a, name: str) -> np.ndarray:
    """The grey float32 image of a photo argument, checked."""
    arr = np.asarray(a)
    if arr.ndim not in (2, 3) or (arr.ndim == 3 and arr.shape[2] not in (1, 3, 4)):
        raise ValueError(f"{name} must be an (H, W) or (H, W, 3) image, got shape {arr.shape}")
    if arr.shape[0] < 16 or arr.shape[1] < 16:
        raise ValueError(f"{name} is too small to match ({arr.shape[1]} x {arr.shape[0]} px)")
    if not np.issubdtype(arr.dtype, np.floating):
        raise TypeError(
            f"{name} must be a float image in [0, 1], got dtype {arr.dtype}; convert it with "
            "dualdeblur.io.read_image or divide 8-bit values by 255"
        )
    if arr.ndim == 3:
        arr = arr[..., :3] if arr.shape[2] != 1 else arr[..., 0]
    g = grey(arr)
    if not np.all(np.isfinite(g)):
        raise ValueError(f"{name} holds NaN or infinite values")
    return g


def _generator(rng) -> np.random.Generator:
    if isinstance(rng, np.random.Generator):
        return rng
    if rng is None or isinstance(rng, Integral):
        return np.random.default_rng(rng)
    raise TypeError(f"rng must be an int or a numpy Generator, got {type(rng).__name__}")


# --------------------------------------------------------------------------
# Fit
# --------------------------------------------------------------------------


def _ransac(cols, t, unit_n, unit_w, gen) -> np.ndarray:
    """The best linear hypothesis ``(s, s b, s g)`` of the across-baseline equation.

    ``cols`` (N, 3) across-baseline columns (scale, tilt, roll), ``t`` (N,) the
    across-baseline coordinate of the narrow points minus the centre's; residuals
    are scaled by the hypothesis's matching pixel ``max(unit_n, s unit_w)``.
    """
    n = len(t)
    samples = np.stack([gen.choice(n, 3, replace=False) for _ in range(RANSAC_ITERATIONS)])
    A = cols[samples]  # (k, 3, 3)
    b = t[samples]
    det = np.linalg.det(A)
    scale = np.prod(np.abs(A).max(axis=1), axis=1)
    ok = np.abs(det) > 1e-9 * np.maximum(scale, 1e-300)
    if not ok.any():
        return None
    q = np.linalg.solve(A[ok], b[ok][..., None])[..., 0]  # (k', 3)
    q = q[q[:, 0] > 0]
    if len(q) == 0:
        return None
    unit = np.maximum(unit_n, q[:, 0] * unit_w)  # (k',)
    r = (cols @ q.T - t[:, None]) / unit  # (N, k')
    score = np.minimum(r * r, RANSAC_THRESHOLD_PX**2).sum(axis=0)
    return q[np.argmin(score)]


def _select(s, rotvec, f_w, narrow_hw, wide_hw, pts_n, pts_w, d, unit) -> np.ndarray:
    """Inliers: across-baseline residual and parallax window (module docstring, step 3)."""
    r_perp, r_par = _residuals(s, rotvec, f_w, narrow_hw, wide_hw, pts_n, pts_w, d)
    inl = np.abs(r_perp) < INLIER_THRESHOLD_PX * unit
    if inl.sum() >= 3:
        inl &= np.abs(r_par - np.median(r_par[inl])) <= MAX_PARALLAX_SPREAD * max(narrow_hw)
    return inl


def _fit_across(s0, w0, f_w, narrow_hw, wide_hw, pts_n, pts_w, d, unit, pan=None):
    """Least squares of ``(s, rotvec)`` on the across-baseline residuals / ``unit``.

    ``pan``: the weak component (along ``a_w`` of :func:`_basis`) held at this value.
    """
    B = _basis(d)
    c0 = B.T @ np.asarray(w0, np.float64)

    def rotvec(p):
        return B @ np.array([p[1], p[2], p[3] if pan is None else pan])

    def fun(p):
        r_perp, _ = _residuals(p[0], rotvec(p), f_w, narrow_hw, wide_hw, pts_n, pts_w, d)
        return r_perp / unit

    p0 = np.array([s0, c0[0], c0[1], c0[2]]) if pan is None else np.array([s0, c0[0], c0[1]])
    res = least_squares(
        fun,
        p0,
        loss="soft_l1",
        f_scale=_LOSS_SCALE_PX,
        x_scale=np.r_[1e-3 * s0, np.full(len(p0) - 1, 1e-3)],
        method="trf",
        max_nfev=200,
    )
    return float(res.x[0]), rotvec(res.x)


def _refine(s0, w0, f_w, narrow_hw, wide_hw, pts_n, pts_w, d, unit):
    """The fit of step 4 (module docstring): across-baseline least squares, parallax bound.

    ``unit`` (M,): each correspondence's matching pixel, narrow pixels at full size.
    When the :data:`PARALLAX_QUANTILE` of the parallaxes is below
    ``-PARALLAX_MARGIN_PX`` matching pixels, the pan is moved to bring it there (a
    pan error shifts every parallax alike, by ``s f_w`` per radian) and held while
    the other parameters are fitted again.
    """
    geo = (f_w, narrow_hw, wide_hw)
    s, w = _fit_across(s0, w0, *geo, pts_n, pts_w, d, unit)
    margin = PARALLAX_MARGIN_PX * float(np.median(unit))
    B = _basis(d)
    for _ in range(3):
        _, r_par = _residuals(s, w, *geo, pts_n, pts_w, d)
        q = float(np.quantile(r_par, PARALLAX_QUANTILE))
        if q >= -margin - 1e-3 * margin:
            break
        pan = (B.T @ w)[2] - (-margin - q) / (s * f_w)
        s, w = _fit_across(s, w, *geo, pts_n, pts_w, d, unit, pan=pan)
    return s, w


def _coverage(pts_n: np.ndarray, narrow_hw) -> float:
    gy, gx = COVERAGE_GRID
    h, w = narrow_hw
    ix = np.clip(np.floor((pts_n[:, 0] + 0.5) / w * gx), 0, gx - 1).astype(int)
    iy = np.clip(np.floor((pts_n[:, 1] + 0.5) / h * gy), 0, gy - 1).astype(int)
    return len(np.unique(iy * gx + ix)) / float(gx * gy)


def _not_same_scene(n: int) -> PlacementError:
    return PlacementError(
        f"the two photos do not show the same scene (only {n} features match); "
        "give the tele and the main photo of one shot"
    )


def _dense_pass(gn, gw, s, rotvec, geo, e, side, pts_n, pts_w, sift_unit):
    """One dense pass at working size ``side``: matches, inliers, refinement.

    The parallax direction follows the rotation of the pass's start
    (:func:`_parallax_direction` of ``e``).

    The feature matches that are inliers join the dense ones (each weighted by its
    matching pixel). Returns ``(s, rotvec, fit_n, fit_w, n_dense, rms_work)``, the
    last the rms across-baseline residual of the dense inliers in working pixels,
    or None with fewer than :data:`MIN_DENSE` dense inliers.
    """
    d = _parallax_direction(e, rotvec)
    H = _homography(s, rotvec, *geo)
    dn, dw, du = dense_correspondences(gn, gw, H, s, side)
    dinl = _select(s, rotvec, *geo, dn, dw, d, du)
    if dinl.sum() < MIN_DENSE:
        return None
    sinl = _select(s, rotvec, *geo, pts_n, pts_w, d, sift_unit)
    n_s = int(sinl.sum())
    cand_n = np.concatenate([pts_n[sinl], dn[dinl]])
    cand_w = np.concatenate([pts_w[sinl], dw[dinl]])
    cand_u = np.concatenate([np.full(n_s, sift_unit), np.full(int(dinl.sum()), du)])
    s, rotvec = _refine(s, rotvec, *geo, cand_n, cand_w, d, cand_u)
    keep = _select(s, rotvec, *geo, cand_n, cand_w, d, cand_u)
    keep_d = keep.copy()
    keep_d[:n_s] = False
    if keep_d.sum() < MIN_DENSE:
        return None
    r_perp, _ = _residuals(s, rotvec, *geo, cand_n[keep_d], cand_w[keep_d], d)
    rms_work = float(np.sqrt(np.mean((r_perp / du) ** 2)))
    return s, rotvec, cand_n[keep], cand_w[keep], int(keep_d.sum()), rms_work


def _feature_fit(gn, gw, geo, e, max_side_px, gen):
    """Steps 1-4 (module docstring) on the feature matches.

    ``e``: the baseline's direction before the rotation (:func:`_parallax_direction`).
    Returns ``(s, rotvec, pts_n, pts_w, inl, unit_n, unit_w)``: the fit, the matches
    (full-resolution pixels), their inliers and the matching pixels of each photo
    (full pixels).
    """
    f_w, narrow_hw, wide_hw = geo
    pts_n, pts_w, unit_n, unit_w = feature_matches(gn, gw, max_side_px)
    if len(pts_n) < MIN_INLIERS:
        raise _not_same_scene(len(pts_n))

    c_n, c_w = _centre(narrow_hw), _centre(wide_hw)
    R0 = _initial_rotation(
        pts_n,
        pts_w,
        narrow_hw,
        wide_hw,
        f_w,
        threshold_px=SIMILARITY_THRESHOLD * max(narrow_hw),
        min_inliers=MIN_INLIERS,
    )
    K_w = _K(f_w, wide_hw)
    pts_w0 = project(K_w @ R0 @ np.linalg.inv(K_w), pts_w)
    d = _parallax_direction(e, Rotation.from_matrix(R0).as_rotvec())
    d_perp = np.array([-d[1], d[0]])
    cols4 = _linear_columns(pts_w0, c_w, f_w, d) @ d_perp  # (N, 4)
    t = (pts_n - c_n) @ d_perp
    q3 = _ransac(cols4[:, :3], t, unit_n, unit_w, gen)
    if q3 is None:
        raise _not_same_scene(0)
    inl = np.abs(cols4[:, :3] @ q3 - t) < RANSAC_THRESHOLD_PX * max(unit_n, q3[0] * unit_w)
    if inl.sum() < MIN_INLIERS:
        raise _not_same_scene(int(inl.sum()))
    q, *_ = np.linalg.lstsq(cols4[inl], t[inl], rcond=None)
    if not q[0] > 0:
        raise _not_same_scene(int(inl.sum()))
    s, delta = _rotvec_from_q(q, d)
    rotvec = (Rotation.from_rotvec(delta) * Rotation.from_matrix(R0)).as_rotvec()

    for _ in range(2):
        d = _parallax_direction(e, rotvec)
        unit = max(unit_n, s * unit_w)
        inl = _select(s, rotvec, *geo, pts_n, pts_w, d, unit)
        if inl.sum() < MIN_INLIERS:
            raise _not_same_scene(int(inl.sum()))
        s, rotvec = _refine(s, rotvec, *geo, pts_n[inl], pts_w[inl], d, np.full(inl.sum(), unit))
    d = _parallax_direction(e, rotvec)
    inl = _select(s, rotvec, *geo, pts_n, pts_w, d, max(unit_n, s * unit_w))
    if inl.sum() < MIN_INLIERS:
        raise _not_same_scene(int(inl.sum()))
    return s, rotvec, pts_n, pts_w, inl, unit_n, unit_w


def _check(s, rotvec, geo, guess) -> None:
    """The checks of a fit that need no precision: swapped photos, EXIF ratio, tele field."""
    f_w, narrow_hw, wide_hw = geo
    if s < 1.0:
        raise PlacementError(
            f"the fitted focal ratio {s:.2f} is below 1: the 'tele' photo is wider than the "
            "'main' photo, the photos look swapped; give the tele photo as narrow and the "
            "main photo as wide"
        )
    if guess is not None and abs(s / guess - 1.0) > RATIO_TOLERANCE:
        raise PlacementError(
            f"the photos give a focal ratio of {s:.2f} but the EXIF focal lengths give "
            f"{guess:.2f}: the EXIF focal lengths and the photos disagree; check that these "
            "are the tele and main photos of one shot and their EXIF data"
        )
    (hn, wn), (hw, ww) = narrow_hw, wide_hw
    Hinv = np.linalg.inv(_homography(s, rotvec, *geo))
    corners = project(Hinv, np.array([[0.0, 0.0], [wn - 1, 0], [wn - 1, hn - 1], [0, hn - 1]]))
    out_px = np.maximum(-corners, corners - np.array([ww - 1, hw - 1]))
    if np.max(out_px / (OUTSIDE_TOLERANCE * np.array([ww, hw]))) > 1.0:
        raise PlacementError(
            "the tele photo is not inside the main photo's view (at infinite depth its "
            f"corners fall up to {np.max(out_px):.0f} main-photo pixels outside it); give the "
            "tele and the main photo of one shot, uncropped"
        )


def _dense_fit(gn, gw, s, rotvec, geo, e, max_side_px, pts_n, pts_w, sift_unit):
    """Step 5 (module docstring): ``(s, rotvec, fit_n, fit_w, n_dense)`` or None."""
    side = min(max_side_px, max(geo[1]))
    best = None
    while True:
        res = _dense_pass(gn, gw, s, rotvec, geo, e, side, pts_n, pts_w, sift_unit)
        if res is None:
            break
        best, rms_work = (*res[:5], side), res[5]
        s, rotvec = res[0], res[1]
        next_side = round(side * DENSE_SCALE_STEP)
        if rms_work <= DENSE_RMS_MAX_PX or next_side < DENSE_MIN_SIDE_PX:
            break
        side = next_side
    if best is None:
        return None
    for _ in range(DENSE_PASSES - 1):
        res = _dense_pass(gn, gw, best[0], best[1], geo, e, best[5], pts_n, pts_w, sift_unit)
        if res is None:
            break
        best = (*res[:5], best[5])
    return best[:5]


def fit_placement(
    narrow,
    wide,
    *,
    focal_wide_px: float,
    focal_ratio_guess: float | None = None,
    baseline_direction=(1.0, 0.0),
    max_side_px: int = 1200,
    rng=0,
    dense: bool = True,
) -> Placement:
    """Estimate how the tele photo sits in the main photo (module docstring).

    Parameters
    ----------
    narrow, wide : (H, W) or (H, W, 3) float array_like, values in [0, 1]
        The tele and the main photo at their own full resolutions (blurred or not);
        colour photos are matched on their grey image (:func:`dualdeblur.colour.grey`).
    focal_wide_px : float, wide pixels
        The wide lens's focal length at full resolution (from EXIF).
    focal_ratio_guess : float, optional
        ``f_n / f_w`` from EXIF, when known; it only checks the fit.
    baseline_direction : (2,) float
        Direction ``e = (e_x, e_y)`` of the baseline before the lenses' rotation,
        up to scale: the baseline is ``b = R (e_x, e_y, 0) |b|`` (for the tele's
        centre at ``p`` in the main lens's frame, ``e = -p``), so the parallax of a
        near point is along ``(R e)_xy``, a direction the fit updates with each
        fitted ``R``.
    max_side_px : int, pixels
        The photos are matched downscaled to at most this longer side (and the dense
        step starts at this size).
    rng : int or numpy Generator
        Seeds RANSAC and OpenCV's RNG: the same seed gives the same result.
    dense : bool
        Refine with the dense correspondences of step 5 (module docstring); False:
        with the feature matches alone (faster, much less precise pan).

    Returns
    -------
    Placement
        In full-resolution pixel units.

    Raises
    ------
    PlacementError
        Too few matches or inliers (< :data:`MIN_INLIERS`: not the same scene); a
        fitted focal ratio < 1 (the photos are swapped); a ratio more than
        :data:`RATIO_TOLERANCE` from ``focal_ratio_guess``; the tele photo's corners
        outside the main photo by more than :data:`OUTSIDE_TOLERANCE` of its size;
        correspondences over less than :data:`MIN_COVERAGE` of the tele photo.
    ValueError, TypeError
        Bad arguments (shapes, dtypes, non-finite values, non-positive focal length, ...).
    """
    gn = _grey_image(narrow, "narrow")
    gw = _grey_image(wide, "wide")
    f_w = _positive(focal_wide_px, "focal_wide_px")
    guess = (
        None if focal_ratio_guess is None else _positive(focal_ratio_guess, "focal_ratio_guess")
    )
    d = np.asarray(baseline_direction, np.float64).reshape(-1)
    if d.shape != (2,) or not np.all(np.isfinite(d)) or np.hypot(*d) == 0:
        raise ValueError(
            f"baseline_direction must be a non-zero (x, y), got {baseline_direction!r}"
        )
    e = d / np.hypot(*d)
    if isinstance(max_side_px, bool) or not isinstance(max_side_px, Integral) or max_side_px < 64:
        raise ValueError(f"max_side_px must be an int >= 64, got {max_side_px!r}")
    gen = _generator(rng)
    cv2.setRNGSeed(int(gen.integers(2**31 - 1)))
    geo = (f_w, gn.shape, gw.shape)

    s, rotvec, pts_n, pts_w, inl, unit_n, unit_w = _feature_fit(
        gn, gw, geo, e, int(max_side_px), gen
    )
    _check(s, rotvec, geo, guess)
    fit_n, fit_w, n_dense = pts_n[inl], pts_w[inl], 0
    if dense:
        res = _dense_fit(
            gn, gw, s, rotvec, geo, e, int(max_side_px), pts_n, pts_w, max(unit_n, s * unit_w)
        )
        if res is not None:
            s, rotvec, fit_n, fit_w, n_dense = res
            _check(s, rotvec, geo, guess)
    d = _parallax_direction(e, rotvec)
    n_inliers = int(_select(s, rotvec, *geo, pts_n, pts_w, d, max(unit_n, s * unit_w)).sum())
    coverage = _coverage(fit_n, gn.shape)
    if coverage < MIN_COVERAGE:
        raise PlacementError(
            f"the matches cover only {100 * coverage:.0f} % of the tele photo (at least "
            f"{100 * MIN_COVERAGE:.0f} % needed): the fit is unreliable; give photos with "
            "texture across the tele's view"
        )
    r_perp, _ = _residuals(s, rotvec, *geo, fit_n, fit_w, d)
    Hinv = np.linalg.inv(_homography(s, rotvec, *geo))
    offset = project(Hinv, _centre(gn.shape)[None])[0] - _centre(gw.shape)
    return Placement(
        focal_ratio=float(s),
        rotation=np.asarray(rotvec, np.float64),
        offset_px=offset,
        n_matches=len(pts_n),
        n_inliers=n_inliers,
        rms_px=float(np.sqrt(np.mean(r_perp**2))),
        coverage=float(coverage),
        n_dense=n_dense,
    )
