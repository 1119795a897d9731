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
direction ``d = (b_x, b_y) / |b|`` (given as ``baseline_direction``), of magnitude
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

1. SIFT features of the grey photos, each downscaled to at most ``max_side_px``
   (SIFT is scale invariant: the photos' different scales need no pre-scaling),
   RootSIFT descriptors, Lowe's ratio test and a mutual nearest-neighbour check;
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
5. dense correspondences: the wide photo is warped into the narrow photo's geometry
   with the fitted ``H``; OpenCV's DIS optical flow both ways (their mean, where they
   agree) on a grid of textured pixels gives thousands of matches, refined as in
   steps 3-4 together with the feature inliers. The working size starts at
   ``max_side_px`` and shrinks (:data:`DENSE_SCALE_STEP`) while the across-baseline
   rms exceeds :data:`DENSE_RMS_MAX_PX` working pixels: differently blurred photos
   give biased flow at fine scales, the pan is best measured where the blur spans a
   few working pixels. Two passes at the chosen size.

Measured accuracy (``benchmarks/bench_placement.py``, 15 pairs of 1008 x 756 rendered
from the bundled scenes with a 1 cm parallax, s in [1.8, 2.2], rotations up to 1 deg;
the largest errors): sharp pairs s 0.003 %, tilt 0.0002 deg, roll 0.002 deg, pan 0.015
deg, offset 0.2 px; the pan degrades with blur, the others much less (a 9 px line blur
in both photos: pan 0.05 deg, roll 0.015 deg; 15 px: pan 0.35 deg, roll 0.04 deg, s
0.1 %; on 2016 x 1512 pairs a 15 px blur, ~30 px at 12 MP: pan 0.05 deg). With the
feature matches alone (``dense=False``) the pan errors are about 2x (sharp) to 3x
(15 px blur) larger. A blurred photo's position is defined only up to its blur
kernel's centroid: a kernel whose centroid is ``c`` px off its centre shifts the fit
like a rotation of ``c / f``.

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

__all__ = [
    "COVERAGE_GRID",
    "DENSE_FB_PX",
    "DENSE_MIN_SIDE_PX",
    "DENSE_PASSES",
    "DENSE_RMS_MAX_PX",
    "DENSE_SCALE_STEP",
    "DENSE_SIGMA_PX",
    "DENSE_STEP_PX",
    "DENSE_TEXTURE_QUANTILE",
    "INLIER_THRESHOLD_PX",
    "LOWE_RATIO",
    "MAX_FEATURES",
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
    "SIFT_CONTRAST",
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

#: Lowe's ratio test: the best descriptor distance over the second best.
LOWE_RATIO = 0.85

#: Most SIFT features per photo (the strongest are kept).
MAX_FEATURES = 6000

#: SIFT's contrast threshold (OpenCV's default 0.04): lower, as blurred photos have
#: little contrast.
SIFT_CONTRAST = 0.01

#: Rows per block of the descriptor similarities.
_MATCH_BLOCK = 1024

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

#: Dense refinement (step 5): passes, grid step and Gaussian pre-blur (working
#: pixels), forward-backward tolerance (working pixels), texture quantile, and the
#: fewest dense inliers for a pass to count.
DENSE_PASSES = 2
DENSE_STEP_PX = 8
DENSE_SIGMA_PX = 1.0
DENSE_FB_PX = 1.0
DENSE_TEXTURE_QUANTILE = 0.3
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


def _hw(shape, name: str) -> tuple[int, int]:
    """``(H, W)`` of an image shape ``(H, W)`` or ``(H, W, C)``."""
    try:
        h, w = int(shape[0]), int(shape[1])
    except (TypeError, ValueError, IndexError):
        raise ValueError(f"{name} must be an image shape (H, W[, C]), got {shape!r}") from None
    if h < 2 or w < 2:
        raise ValueError(f"{name} must be at least 2 x 2 pixels, got {shape!r}")
    return h, w


def _centre(hw: tuple[int, int]) -> np.ndarray:
    """The image centre ``((W - 1) / 2, (H - 1) / 2)`` of an ``(H, W)`` image."""
    return np.array([(hw[1] - 1) / 2.0, (hw[0] - 1) / 2.0])


def _K(f: float, hw: tuple[int, int]) -> np.ndarray:
    c = _centre(hw)
    return np.array([[f, 0.0, c[0]], [0.0, f, c[1]], [0.0, 0.0, 1.0]])


def _homography(s, rotvec, f_w, narrow_hw, wide_hw) -> np.ndarray:
    """``K_n R K_w^-1`` (wide pixels -> narrow pixels at infinite depth)."""
    # a copy: scipy's from_rotvec refuses read-only arrays (Placement's are)
    R = Rotation.from_rotvec(np.array(rotvec, np.float64)).as_matrix()
    return _K(s * f_w, narrow_hw) @ R @ np.linalg.inv(_K(f_w, wide_hw))


def _project(H: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """``pi(H [p, 1])`` of (N, 2) points."""
    q = pts @ H[:, :2].T + H[:, 2]
    return q[:, :2] / q[:, 2:3]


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


def _linear_columns(pts_w, c_w, f_w, d) -> np.ndarray:
    """(N, 4, 2): the columns of the linearised ``pi(H x_w) - c_n`` in ``(s, s w)``.

    Basis of the rotation: ``a_s = (d_x, d_y, 0)`` (the well-identified tilt),
    ``a_w = (-d_y, d_x, 0)`` (the weak pan, moving points along ``d``), ``e_z`` (roll);
    the columns are in the order (scale, tilt, roll, pan).
    """
    u = pts_w[:, 0] - c_w[0]
    v = pts_w[:, 1] - c_w[1]
    Ax = np.stack([-u * v / f_w, -(f_w + v * v / f_w)], axis=1)
    Ay = np.stack([f_w + u * u / f_w, u * v / f_w], axis=1)
    Az = np.stack([-v, u], axis=1)
    As = d[0] * Ax + d[1] * Ay
    Aw = -d[1] * Ax + d[0] * Ay
    return np.stack([np.stack([u, v], axis=1), As, Az, Aw], axis=1)


def _rotvec_from_q(q: np.ndarray, d: np.ndarray) -> tuple[float, np.ndarray]:
    """``(s, rotvec)`` from the linear parameters ``(s, s b, s g, s a)`` (see above)."""
    s = float(q[0])
    b, g, a = q[1] / s, q[2] / s, q[3] / s
    return s, np.array([b * d[0] - a * d[1], b * d[1] + a * d[0], g])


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
# Matching
# --------------------------------------------------------------------------


def _reduce(g: np.ndarray, max_side_px: int) -> tuple[np.ndarray, np.ndarray]:
    """The uint8 grey photo at most ``max_side_px`` on its longer side, and its scale.

    Returns the image and ``(sx, sy)``: full-resolution ``x = (x_small + 0.5) sx - 0.5``
    (OpenCV's pixel-area alignment of ``resize``).
    """
    h, w = g.shape
    t = min(1.0, max_side_px / max(h, w))
    if t < 1.0:
        size = (max(16, round(w * t)), max(16, round(h * t)))
        g = cv2.resize(g, size, interpolation=cv2.INTER_AREA)
    u8 = np.round(np.clip(g, 0.0, 1.0) * 255.0).astype(np.uint8)
    return u8, np.array([w / u8.shape[1], h / u8.shape[0]])


def _sift():
    """OpenCV's SIFT with the precise upscaling of its first octave (OpenCV >= 4.8).

    The default upscaling maps pixel ``x`` to ``2 x + 0.5``, which biases every keypoint
    by +0.25 px of its image: at ``s = 2`` a 0.25 px across-baseline shift between the
    photos, a 0.015 deg tilt error (measured).
    """
    try:
        return cv2.SIFT_create(
            nfeatures=MAX_FEATURES, contrastThreshold=SIFT_CONTRAST, enable_precise_upscale=True
        )
    except TypeError:  # an older OpenCV: undo the bias by hand
        sift = cv2.SIFT_create(nfeatures=MAX_FEATURES, contrastThreshold=SIFT_CONTRAST)
        return _ShiftedSIFT(sift)


class _ShiftedSIFT:
    """OpenCV's SIFT with its keypoints moved by -0.25 px (see :func:`_sift`)."""

    def __init__(self, sift):
        self._sift = sift

    def detectAndCompute(self, image, mask):  # noqa: N802 (OpenCV's name)
        kps, desc = self._sift.detectAndCompute(image, mask)
        for k in kps:
            k.pt = (k.pt[0] - 0.25, k.pt[1] - 0.25)
        return kps, desc


def _features(u8: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """SIFT keypoints (N, 2) and RootSIFT descriptors (N, 128) float32."""
    kps, desc = _sift().detectAndCompute(u8, None)
    if desc is None or len(kps) == 0:
        return np.zeros((0, 2)), np.zeros((0, 128), np.float32)
    pts = np.array([k.pt for k in kps], np.float64)
    desc = desc.astype(np.float32)
    desc /= np.maximum(desc.sum(axis=1, keepdims=True), 1e-12)
    return pts, np.sqrt(desc)


def _match(dn: np.ndarray, dw: np.ndarray) -> np.ndarray:
    """(M, 2) index pairs (narrow, wide): Lowe's ratio test and a mutual nearest-neighbour check.

    RootSIFT descriptors have unit norm: ``|a - b|^2 = 2 - 2 a.b``; the similarities
    are computed in row blocks (bounded memory), exactly and deterministically.
    """
    if len(dn) < 2 or len(dw) < 2:
        return np.zeros((0, 2), np.intp)
    n2w = np.empty(len(dn), np.intp)
    ok = np.zeros(len(dn), bool)
    col_best = np.full(len(dw), -np.inf, np.float32)
    col_arg = np.zeros(len(dw), np.intp)
    for i0 in range(0, len(dn), _MATCH_BLOCK):
        sim = dn[i0 : i0 + _MATCH_BLOCK] @ dw.T  # (b, Nw)
        top2 = np.argpartition(-sim, 1, axis=1)[:, :2]
        s2 = np.take_along_axis(sim, top2, axis=1)
        first = np.argmax(s2, axis=1)
        best = top2[np.arange(len(sim)), first]
        d1 = np.maximum(2.0 - 2.0 * s2.max(axis=1), 0.0)
        d2 = np.maximum(2.0 - 2.0 * s2.min(axis=1), 0.0)
        n2w[i0 : i0 + len(sim)] = best
        ok[i0 : i0 + len(sim)] = d1 < LOWE_RATIO**2 * d2
        j = np.argmax(sim, axis=0)
        v = sim[j, np.arange(sim.shape[1])]
        better = v > col_best
        col_best[better] = v[better]
        col_arg[better] = j[better] + i0
    i = np.flatnonzero(ok)
    i = i[col_arg[n2w[i]] == i]
    return np.stack([i, n2w[i]], axis=1)


# --------------------------------------------------------------------------
# Dense correspondences
# --------------------------------------------------------------------------


def _pixel_scale(sx: float, sy: float) -> np.ndarray:
    """(3, 3): reduced pixels -> full pixels, ``x = (x_r + 0.5) s - 0.5``."""
    return np.array([[sx, 0.0, (sx - 1) / 2], [0.0, sy, (sy - 1) / 2], [0.0, 0.0, 1.0]])


def _resize(g: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    """``g`` resized by ``t <= 1`` (pixel areas) and its (3, 3) reduced -> full map."""
    h, w = g.shape
    if t < 1.0:
        g = cv2.resize(
            g, (max(16, round(w * t)), max(16, round(h * t))), interpolation=cv2.INTER_AREA
        )
    return g, _pixel_scale(w / g.shape[1], h / g.shape[0])


def _u8(g: np.ndarray) -> np.ndarray:
    return np.round(np.clip(g, 0.0, 1.0) * 255.0).astype(np.uint8)


def _dense_matches(gn, gw, H, s, max_side_px):
    """Correspondences of a grid of narrow pixels, by optical flow against the warped wide photo.

    The wide photo is warped into the narrow photo's geometry with ``H`` (at the
    working size: the narrow photo reduced to ``max_side_px``); what is left is the
    parallax and the error of ``H``, which OpenCV's DIS flow measures both ways.
    Grid points (every :data:`DENSE_STEP_PX`) with a forward-backward disagreement
    under :data:`DENSE_FB_PX`, inside the wide photo and on texture (the smaller
    eigenvalue of the structure tensor above the :data:`DENSE_TEXTURE_QUANTILE` of
    the image's) are kept.

    Returns
    -------
    pts_n, pts_w : (M, 2) float64 ndarray, full-resolution pixels
    unit : float, narrow pixels at full size
        A working pixel.
    """
    t_n = min(1.0, max_side_px / max(gn.shape))
    a, Sn = _resize(gn, t_n)
    b_src, Sw = _resize(gw, min(1.0, s * t_n))
    Hw = np.linalg.inv(Sn) @ H @ Sw  # reduced wide -> working narrow
    h, w = a.shape
    warped = cv2.warpPerspective(
        b_src, Hw, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=-1.0
    )
    inside_wide = warped >= 0
    if not inside_wide.any():
        return np.zeros((0, 2)), np.zeros((0, 2)), float(Sn[0, 0])
    # outside the wide photo: a flat grey, and no grid point within a grid step of it
    warped = np.where(inside_wide, warped, np.float32(warped[inside_wide].mean()))
    st = DENSE_STEP_PX
    kernel = np.ones((2 * st + 1, 2 * st + 1), np.uint8)
    valid = cv2.erode(inside_wide.astype(np.uint8), kernel, borderValue=1) > 0
    if DENSE_SIGMA_PX > 0:
        a = cv2.GaussianBlur(a, (0, 0), DENSE_SIGMA_PX)
        warped = cv2.GaussianBlur(warped, (0, 0), DENSE_SIGMA_PX)
    dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)
    a8, b8 = _u8(a), _u8(warped)
    fwd = dis.calc(a8, b8, None)
    bwd = dis.calc(b8, a8, None)
    yy, xx = np.mgrid[st // 2 : h : st, st // 2 : w : st]
    fl = fwd[yy, xx].astype(np.float64)
    x2, y2 = xx + fl[..., 0], yy + fl[..., 1]
    back = cv2.remap(bwd, x2.astype(np.float32), y2.astype(np.float32), cv2.INTER_LINEAR)
    fb = np.hypot(fl[..., 0] + back[..., 0], fl[..., 1] + back[..., 1])
    gx = cv2.Sobel(a, cv2.CV_32F, 1, 0)
    gy = cv2.Sobel(a, cv2.CV_32F, 0, 1)
    k = (2 * st + 1, 2 * st + 1)
    jxx, jyy, jxy = cv2.blur(gx * gx, k), cv2.blur(gy * gy, k), cv2.blur(gx * gy, k)
    lam = 0.5 * (jxx + jyy - np.sqrt((jxx - jyy) ** 2 + 4 * jxy * jxy))
    lam_g = lam[yy, xx]
    inside = (x2 >= 0) & (x2 <= w - 1) & (y2 >= 0) & (y2 <= h - 1)
    xi = np.clip(np.round(x2), 0, w - 1).astype(int)
    yi = np.clip(np.round(y2), 0, h - 1).astype(int)
    ok = inside & valid[yy, xx] & valid[yi, xi] & (fb < DENSE_FB_PX)
    if ok.any():
        ok &= lam_g > max(np.quantile(lam_g[valid[yy, xx]], DENSE_TEXTURE_QUANTILE), 1e-6)
    pn = np.stack([xx[ok], yy[ok]], axis=1).astype(np.float64)
    # the mean of the forward and the (negated) backward flow: less biased than either
    x2, y2 = xx + 0.5 * (fl[..., 0] - back[..., 0]), yy + 0.5 * (fl[..., 1] - back[..., 1])
    pt = np.stack([x2[ok], y2[ok]], axis=1)
    pts_n = _project(Sn, pn)
    pts_w = _project(Sw, _project(np.linalg.inv(Hw), pt))
    return pts_n, pts_w, float(Sn[0, 0])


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


def _residuals(s, rotvec, f_w, narrow_hw, wide_hw, pts_n, pts_w, d):
    """Across- and along-baseline residuals ``(y - pi(H x_w)) . (d_perp, d)``, narrow px."""
    e = pts_n - _project(_homography(s, rotvec, f_w, narrow_hw, wide_hw), pts_w)
    return e @ np.array([-d[1], d[0]]), e @ d


def _select(s, rotvec, f_w, narrow_hw, wide_hw, pts_n, pts_w, d, unit) -> np.ndarray:
    """Inliers: across-baseline residual and parallax window (module docstring, step 3)."""
    r_perp, r_par = _residuals(s, rotvec, f_w, narrow_hw, wide_hw, pts_n, pts_w, d)
    inl = np.abs(r_perp) < INLIER_THRESHOLD_PX * unit
    if inl.sum() >= 3:
        inl &= np.abs(r_par - np.median(r_par[inl])) <= MAX_PARALLAX_SPREAD * max(narrow_hw)
    return inl


def _basis(d: np.ndarray) -> np.ndarray:
    """(3, 3) orthonormal columns ``a_s`` (tilt), ``e_z`` (roll), ``a_w`` (the weak pan)."""
    return np.array([[d[0], 0.0, -d[1]], [d[1], 0.0, d[0]], [0.0, 1.0, 0.0]])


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


def _initial_rotation(pts_n, pts_w, narrow_hw, wide_hw, f_w) -> np.ndarray:
    """A first rotation from a RANSAC similarity (OpenCV), for misplacements too large
    for the linearised model; the identity when none is found.

    The similarity's angle is the roll; the wide point it maps the narrow centre to
    is brought onto the optical axis (the smallest rotation that does it). Its
    threshold, :data:`SIMILARITY_THRESHOLD` of the narrow photo's longer side, lets
    the parallax through.
    """
    M, mask = cv2.estimateAffinePartial2D(
        pts_w.astype(np.float32),
        pts_n.astype(np.float32),
        method=cv2.RANSAC,
        ransacReprojThreshold=SIMILARITY_THRESHOLD * max(narrow_hw),
        maxIters=2000,
        confidence=0.999,
    )
    if M is None or mask is None or int(mask.sum()) < MIN_INLIERS:
        return np.eye(3)
    A, tr = M[:, :2].astype(np.float64), M[:, 2].astype(np.float64)
    if abs(np.linalg.det(A)) < 1e-12:
        return np.eye(3)
    p_c = np.linalg.solve(A, _centre(narrow_hw) - tr)
    r = np.array([*((p_c - _centre(wide_hw)) / f_w), 1.0])
    r /= np.linalg.norm(r)
    axis = np.cross(r, [0.0, 0.0, 1.0])
    sin = np.linalg.norm(axis)
    align = np.zeros(3) if sin < 1e-12 else axis / sin * np.arctan2(sin, r[2])
    roll = np.arctan2(A[1, 0], A[0, 0])
    return (
        Rotation.from_rotvec([0.0, 0.0, roll]).as_matrix()
        @ Rotation.from_rotvec(align).as_matrix()
    )


def _not_same_scene(n: int) -> PlacementError:
    return PlacementError(
        f"the two photos do not show the same scene (only {n} features match); "
        "give the tele and the main photo of one shot"
    )


def _dense_pass(gn, gw, s, rotvec, geo, d, side, pts_n, pts_w, sift_unit):
    """One dense pass at working size ``side``: matches, inliers, refinement.

    The feature matches that are inliers join the dense ones (each weighted by its
    matching pixel). Returns ``(s, rotvec, fit_n, fit_w, n_dense, rms_work)``, the
    last the rms across-baseline residual of the dense inliers in working pixels,
    or None with fewer than :data:`MIN_DENSE` dense inliers.
    """
    H = _homography(s, rotvec, *geo)
    dn, dw, du = _dense_matches(gn, gw, H, s, side)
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


def _feature_fit(gn, gw, geo, d, max_side_px, gen):
    """Steps 1-4 (module docstring) on the feature matches.

    Returns ``(s, rotvec, pts_n, pts_w, inl, unit_n, unit_w)``: the fit, the matches
    (full-resolution pixels), their inliers and the matching pixels of each photo
    (full pixels).
    """
    f_w, narrow_hw, wide_hw = geo
    un8, scale_n = _reduce(gn, max_side_px)
    uw8, scale_w = _reduce(gw, max_side_px)
    kn, dn = _features(un8)
    kw, dw = _features(uw8)
    pairs = _match(dn, dw)
    if len(pairs) < MIN_INLIERS:
        raise _not_same_scene(len(pairs))
    pts_n = (kn[pairs[:, 0]] + 0.5) * scale_n - 0.5
    pts_w = (kw[pairs[:, 1]] + 0.5) * scale_w - 0.5
    unit_n, unit_w = float(scale_n.max()), float(scale_w.max())

    c_n, c_w = _centre(narrow_hw), _centre(wide_hw)
    R0 = _initial_rotation(pts_n, pts_w, narrow_hw, wide_hw, f_w)
    K_w = _K(f_w, wide_hw)
    pts_w0 = _project(K_w @ R0 @ np.linalg.inv(K_w), pts_w)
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
        unit = max(unit_n, s * unit_w)
        inl = _select(s, rotvec, *geo, pts_n, pts_w, d, unit)
        if inl.sum() < MIN_INLIERS:
            raise _not_same_scene(int(inl.sum()))
        s, rotvec = _refine(s, rotvec, *geo, pts_n[inl], pts_w[inl], d, np.full(inl.sum(), unit))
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
    corners = _project(Hinv, np.array([[0.0, 0.0], [wn - 1, 0], [wn - 1, hn - 1], [0, hn - 1]]))
    out_px = np.maximum(-corners, corners - np.array([ww - 1, hw - 1]))
    if np.max(out_px / (OUTSIDE_TOLERANCE * np.array([ww, hw]))) > 1.0:
        raise PlacementError(
            "the tele photo is not inside the main photo's view (at infinite depth its "
            f"corners fall up to {np.max(out_px):.0f} main-photo pixels outside it); give the "
            "tele and the main photo of one shot, uncropped"
        )


def _dense_fit(gn, gw, s, rotvec, geo, d, max_side_px, pts_n, pts_w, sift_unit):
    """Step 5 (module docstring): ``(s, rotvec, fit_n, fit_w, n_dense)`` or None."""
    side = min(max_side_px, max(geo[1]))
    best = None
    while True:
        res = _dense_pass(gn, gw, s, rotvec, geo, d, side, pts_n, pts_w, sift_unit)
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
        res = _dense_pass(gn, gw, best[0], best[1], geo, d, best[5], pts_n, pts_w, sift_unit)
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
        Direction of the baseline in the narrow photo, ``(b_x, b_y)`` of the
        baseline ``b`` up to scale: the parallax of a near point is along it.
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
    d = d / np.hypot(*d)
    if isinstance(max_side_px, bool) or not isinstance(max_side_px, Integral) or max_side_px < 64:
        raise ValueError(f"max_side_px must be an int >= 64, got {max_side_px!r}")
    gen = _generator(rng)
    cv2.setRNGSeed(int(gen.integers(2**31 - 1)))
    geo = (f_w, gn.shape, gw.shape)

    s, rotvec, pts_n, pts_w, inl, unit_n, unit_w = _feature_fit(
        gn, gw, geo, d, int(max_side_px), gen
    )
    _check(s, rotvec, geo, guess)
    fit_n, fit_w, n_dense = pts_n[inl], pts_w[inl], 0
    if dense:
        res = _dense_fit(
            gn, gw, s, rotvec, geo, d, int(max_side_px), pts_n, pts_w, max(unit_n, s * unit_w)
        )
        if res is not None:
            s, rotvec, fit_n, fit_w, n_dense = res
            _check(s, rotvec, geo, guess)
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
    offset = _project(Hinv, _centre(gn.shape)[None])[0] - _centre(gw.shape)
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
