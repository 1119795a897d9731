"""The geometry of the tele photo in the main photo (:mod:`dualdeblur.solve.placement`).

The infinite-depth homography ``H = K_n R K_w^-1`` of a focal ratio ``s`` and a
rotation vector, with the principal points at the image centres; its
linearisation in ``(s, s w)`` about the identity; the across- and
along-baseline residuals of correspondences; the parallax direction under the
lens rotation; and a first rotation from a similarity. The maths is in the placement
module's docstring.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from .correspondences import project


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


def _residuals(s, rotvec, f_w, narrow_hw, wide_hw, pts_n, pts_w, d):
    """Across- and along-baseline residuals ``(y - pi(H x_w)) . (d_perp, d)``, narrow px."""
    e = pts_n - project(_homography(s, rotvec, f_w, narrow_hw, wide_hw), pts_w)
    return e @ np.array([-d[1], d[0]]), e @ d


def _basis(d: np.ndarray) -> np.ndarray:
    """(3, 3) orthonormal columns ``a_s`` (tilt), ``e_z`` (roll), ``a_w`` (the weak pan)."""
    return np.array([[d[0], 0.0, -d[1]], [d[1], 0.0, d[0]], [0.0, 1.0, 0.0]])


def _parallax_direction(e: np.ndarray, rotvec) -> np.ndarray:
    """The parallax direction in the tele photo, ``(R (e_x, e_y, 0))_xy`` normalised.

    ``e`` is the baseline's direction before the lenses' rotation (module
    docstring); the rig's baseline is ``R`` applied to it, so a roll of the tele
    lens turns the parallax off ``e`` (0.5 degrees of roll put a tenth of a pixel
    of a near point's parallax across the baseline, which biases the pan).
    """
    R = Rotation.from_rotvec(np.array(rotvec, np.float64)).as_matrix()
    v = R[:2, :2] @ e
    return v / np.hypot(*v)


def _initial_rotation(
    pts_n, pts_w, narrow_hw, wide_hw, f_w, *, threshold_px: float, min_inliers: int
) -> np.ndarray:
    """A first rotation from a RANSAC similarity (OpenCV), for misplacements too large
    for the linearised model; the identity when none is found.

    The similarity's angle is the roll; the wide point it maps the narrow centre to
    is brought onto the optical axis (the smallest rotation that does it). Its
    reprojection threshold ``threshold_px`` (narrow pixels) must let the parallax
    through; fewer than ``min_inliers`` inliers give the identity.
    """
    M, mask = cv2.estimateAffinePartial2D(
        pts_w.astype(np.float32),
        pts_n.astype(np.float32),
        method=cv2.RANSAC,
        ransacReprojThreshold=threshold_px,
        maxIters=2000,
        confidence=0.999,
    )
    if M is None or mask is None or int(mask.sum()) < min_inliers:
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
