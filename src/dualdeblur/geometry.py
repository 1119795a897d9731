"""Rotations and the dual-lens pixel mapping (Eq. 4) with its inverse.

All functions are pure, vectorised over poses ``(N, ...)`` and pixels
``(M, ...)``.

Conventions
-----------
* Pixels are ``(x, y)`` = (column, row), OpenCV order; pixel centres at integers.
* Poses are rotation vectors (axis * angle, radians), ``(N, 3)``; a pose ``R``
  moves a point ``X`` of the lens frame to ``R (X - c) + c``, ``c`` the centre
  of rotation in that lens's frame (:func:`lens_cor`).
* Depth ``Z`` is the z coordinate in metres; ``inf`` is a point at infinity.

The mapping of Eq. 4 (derived in S1a) sends pixel ``x`` of depth ``Z`` to::

    x' ~ K R K^-1 x + (1/Z) K (I - R) (l_c + l_b)

(``~``: equal up to the scale that makes the third coordinate 1). We write it
as one projective 3x4 matrix per pose acting on ``(x, y, 1, 1/Z)``:
``P = [K R K^-1 | K (I - R) c]``. With ``c = 0`` it is the homography of a
normal camera [16] and does not depend on depth.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = [
    "homography",
    "lens_cor",
    "map_pixels",
    "pan_tilt_jacobian",
    "pixel_grid",
    "pose_projections",
    "project_points",
    "rotation_matrices",
    "splat_depth",
    "unmap_pixels",
]


def rotation_matrices(poses) -> np.ndarray:
    """Rotation matrices of rotation vectors.

    Parameters
    ----------
    poses : (N, 3) or (3,) array_like, radians
        Rotation vectors.

    Returns
    -------
    (N, 3, 3) float64 ndarray (or (3, 3) for a single pose).
    """
    p = np.asarray(poses, dtype=np.float64)
    if p.shape[-1:] != (3,) or p.ndim not in (1, 2):
        raise ValueError(f"poses must be (N, 3) rotation vectors, got shape {p.shape}")
    return Rotation.from_rotvec(np.array(p)).as_matrix()  # a copy: scipy refuses read-only


def lens_cor(cor, baseline=None) -> np.ndarray:
    """Centre of rotation in a lens's own frame: ``l_c + l_b`` (metres).

    ``baseline`` is ``None`` (or zero) for the wide (reference) lens.
    """
    c = np.asarray(cor, dtype=np.float64).reshape(3)
    if baseline is not None:
        c = c + np.asarray(baseline, dtype=np.float64).reshape(3)
    return c


def homography(K, poses, K_src=None) -> np.ndarray:
    """Depth-invariant homographies ``K R K_src^-1`` of a normal camera [16].

    Parameters
    ----------
    K : (3, 3) array_like
        Intrinsics of the destination (and source unless ``K_src`` is given).
    poses : (N, 3) array_like, radians
    K_src : (3, 3) array_like, optional

    Returns
    -------
    (N, 3, 3) float64 ndarray
    """
    K = np.asarray(K, dtype=np.float64)
    Ks = K if K_src is None else np.asarray(K_src, dtype=np.float64)
    R = rotation_matrices(np.atleast_2d(poses))
    return K @ R @ np.linalg.inv(Ks)


def pose_projections(K, poses, cor=None, *, inverse=False) -> np.ndarray:
    """Projective 3x4 matrices of Eq. 4, one per pose.

    Parameters
    ----------
    K : (3, 3) array_like
        Lens intrinsics (pixels).
    poses : (N, 3) array_like, radians
    cor : (3,) array_like, metres, optional
        Centre of rotation in the lens frame (:func:`lens_cor`); ``None`` = 0.
    inverse : bool
        If true, the matrices of the inverse motion ``R^T`` about the same
        centre, i.e. the backward map used to warp an image (see
        :func:`unmap_pixels`).

    Returns
    -------
    (N, 3, 4) float64 ndarray
        ``[K R K^-1 | K (I - R) c]`` acting on ``(x, y, 1, 1/Z)``.
    """
    K = np.asarray(K, dtype=np.float64)
    R = rotation_matrices(np.atleast_2d(poses))
    if inverse:
        R = np.swapaxes(R, 1, 2)
    c = np.zeros(3) if cor is None else np.asarray(cor, dtype=np.float64).reshape(3)
    P = np.empty((R.shape[0], 3, 4))
    P[:, :, :3] = K @ R @ np.linalg.inv(K)
    P[:, :, 3] = ((np.eye(3) - R) @ c) @ K.T
    return P


def project_points(P, pixels, inv_depth, *, dtype=np.float64) -> np.ndarray:
    """Apply projective 3x4 matrices to pixels with inverse depth.

    Parameters
    ----------
    P : (N, 3, 4) array_like
    pixels : (M, 2) array_like, pixels ``(x, y)``
    inv_depth : (M,) array_like, 1/metres (0 at infinity)
    dtype : numpy float dtype
        Precision of the product (float32: half the memory, ~1e-4 px at
        1280 px; what the blur operator's own maps use).

    Returns
    -------
    (N, M, 2) ndarray of `dtype`: the mapped pixels.
    """
    P = np.asarray(P, dtype=dtype)
    x = np.asarray(pixels, dtype=dtype)
    q = np.asarray(inv_depth, dtype=dtype).reshape(-1)
    if x.ndim != 2 or x.shape[1] != 2:
        raise ValueError(f"pixels must be (M, 2) (x, y) pairs, got shape {x.shape}")
    if q.shape[0] != x.shape[0]:
        raise ValueError(f"need one depth per pixel: {x.shape[0]} pixels, {q.shape[0]} depths")
    h = np.stack([x[:, 0], x[:, 1], np.ones_like(q), q], axis=0)  # (4, M)
    y = P @ h  # (N, 3, M)
    out = y[:, :2, :] / y[:, 2:3, :]
    return np.transpose(out, (0, 2, 1))


def _inv_depth(depth, n: int) -> np.ndarray:
    z = np.asarray(depth, dtype=np.float64).reshape(-1)
    if z.shape[0] == 1 and n > 1:
        z = np.full(n, z[0])
    if np.any(np.isnan(z)) or np.any(z <= 0):
        raise ValueError("depth must be > 0 metres (inf allowed) at every pixel, got NaN or <= 0")
    return 1.0 / z


def map_pixels(pixels, depth, poses, K, cor=None) -> np.ndarray:
    """Eq. 4: where pixel ``x`` of depth ``Z`` lands at each pose.

    Parameters
    ----------
    pixels : (M, 2) array_like, pixels ``(x, y)``
    depth : (M,) array_like or float, metres
        Depth of each pixel (``inf`` allowed).
    poses : (N, 3) array_like, radians
    K : (3, 3) array_like
    cor : (3,) array_like, metres, optional
        Centre of rotation in this lens's frame, ``l_c + l_b`` (:func:`lens_cor`).

    Returns
    -------
    (N, M, 2) float64 ndarray
    """
    x = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    return project_points(pose_projections(K, poses, cor), x, _inv_depth(depth, len(x)))


def unmap_pixels(pixels, depth_at_target, poses, K, cor=None, *, dtype=np.float64) -> np.ndarray:
    """Inverse of Eq. 4: the source pixel that lands on ``x'`` at each pose.

    The exact inverse of ``X' = R (X - c) + c`` is ``X = R^T (X' - c) + c``;
    projecting needs the depth ``Z'`` of the moved point, which we take from
    the depth map **at the target pixel** ``x'`` (exact for fronto-parallel
    planes up to the tiny change of ``Z`` under the rotation; this is the
    backward warp of DESIGN.md §2).

    Parameters
    ----------
    pixels : (M, 2) array_like, target pixels ``(x', y')``
    depth_at_target : (M,) array_like or float, metres
    poses : (N, 3) array_like, radians
    K : (3, 3) array_like
    cor : (3,) array_like, metres, optional
    dtype : numpy float dtype
        Precision of the projection (:func:`project_points`).

    Returns
    -------
    (N, M, 2) ndarray of `dtype`: the source pixels.
    """
    x = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    P = pose_projections(K, poses, cor, inverse=True)
    return project_points(P, x, _inv_depth(depth_at_target, len(x)), dtype=dtype)


def pixel_grid(height: int, width: int) -> np.ndarray:
    """(H*W, 2) float64 array of all pixel centres ``(x, y)``, row-major."""
    yy, xx = np.mgrid[0:height, 0:width]
    return np.stack([xx.ravel(), yy.ravel()], axis=1).astype(np.float64)


def splat_depth(
    depth, K_source, K_view, view_shape, baseline=(0.0, 0.0, 0.0), *, rotation=None
) -> np.ndarray:
    """Forward-splat a depth map into another view (z-buffer).

    Parameters
    ----------
    depth : (Hs, Ws) array_like, metres
        Depth of the source view, > 0; ``inf`` entries land where a point at
        infinity does and never win the z-buffer (they splat nothing).
    K_source : (3, 3) array_like, pixels
        Intrinsics of the source view.
    K_view : (3, 3) array_like, pixels
        Intrinsics of the view to splat into.
    view_shape : (H, W) ints, pixels
        Size of that view, numpy order.
    baseline : (3,) array_like, metres
        ``b``: a source-frame point ``X`` is at ``R X + b`` in the view's frame.
    rotation : (3,) array_like, radians, optional
        ``R`` as a rotation vector; ``None`` or zero: the views are parallel,
        and then ``b[2] == 0`` (the two optical centres lie in one plane).

    Returns
    -------
    (H, W) float64 ndarray, metres
        The nearest depth that landed on each view pixel (the view's own z);
        ``inf`` where none landed.

    Notes
    -----
    Eq. 4 with the view's frame: source pixel ``x`` of depth ``Z`` is the
    point ``X = Z K_source^-1 x``; it lands at ``x_v = pi(K_view (R X + b))``
    with depth ``(R X + b)_z``. For parallel views (``R = I``) that is
    ``x_v = K_view K_source^-1 x + K_view b / Z`` at depth ``Z``.
    Its depth is written to the 2x2 view pixels around ``x_v`` (floor and
    floor + 1 on each axis), and the nearest depth wins.

    Conventions: pixels ``(x, y)`` = (column, row), centres at integers.
    """
    dep = np.asarray(depth, np.float64)
    K_s = np.asarray(K_source, np.float64)
    K_v = np.asarray(K_view, np.float64)
    b = np.asarray(baseline, np.float64).reshape(3)
    if dep.ndim != 2:
        raise ValueError(f"depth must be a 2-D (Hs, Ws) array, got shape {dep.shape}")
    if K_s.shape != (3, 3) or K_v.shape != (3, 3):
        raise ValueError(
            f"K_source and K_view must be (3, 3) intrinsics, got {K_s.shape} and {K_v.shape}"
        )
    hs, ws = dep.shape
    h, w = (int(n) for n in view_shape)
    ys, xs = np.mgrid[0:hs, 0:ws].astype(np.float64)
    if rotation is None or not np.any(rotation):
        A = K_v @ np.linalg.inv(K_s)
        u = A[0, 0] * xs + A[0, 1] * ys + A[0, 2] + K_v[0, 0] * b[0] / dep
        v = A[1, 0] * xs + A[1, 1] * ys + A[1, 2] + K_v[1, 1] * b[1] / dep
        zview = dep
    else:
        M = K_v @ rotation_matrices(rotation) @ np.linalg.inv(K_s)
        kb = K_v @ b
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = np.where(np.isinf(dep), 0.0, 1.0 / dep)
            # K_v (R X + b) / Z, X = Z K_s^-1 x: homogeneous M x + K_v b / Z
            hx = M[0, 0] * xs + M[0, 1] * ys + M[0, 2] + kb[0] * inv
            hy = M[1, 0] * xs + M[1, 1] * ys + M[1, 2] + kb[1] * inv
            hz = M[2, 0] * xs + M[2, 1] * ys + M[2, 2] + kb[2] * inv
            u, v = hx / hz, hy / hz
            zview = np.where(np.isinf(dep), np.inf, dep * hz)
        bad = ~(np.isfinite(u) & np.isfinite(v)) | (hz <= 0)
        u, v = np.where(bad, -1e9, u), np.where(bad, -1e9, v)
    zbuf = np.full(h * w, np.inf)
    u0, v0 = np.floor(u).astype(np.int64), np.floor(v).astype(np.int64)
    zflat = zview.ravel()
    for du in (0, 1):
        for dv in (0, 1):
            uu, vv = (u0 + du).ravel(), (v0 + dv).ravel()
            ok = (uu >= 0) & (uu < w) & (vv >= 0) & (vv < h)
            np.minimum.at(zbuf, vv[ok] * w + uu[ok], zflat[ok])
    return zbuf.reshape(h, w)


def pan_tilt_jacobian(lens, depth: float = math.inf, cor=None, eps: float = 1e-4) -> np.ndarray:
    """(2, 2) image motion of the centre pixel per radian of tilt (x) and pan (y).

    Parameters
    ----------
    lens : dualdeblur.camera.Lens
    depth : float, metres (``inf`` allowed): depth of the centre pixel
    cor : (3,) metres, the COR in this lens's frame (:func:`lens_cor`)
    eps : float, radians, the finite-difference step

    Returns
    -------
    (2, 2) float64: column ``j`` is ``d(x, y) / d(pose_j)`` for ``j`` in (tilt, pan).
    """
    c = np.array([[lens.principal_point[0], lens.principal_point[1]]], np.float64)
    poses = np.array([[eps, 0, 0], [-eps, 0, 0], [0, eps, 0], [0, -eps, 0]], np.float64)
    d = map_pixels(c, float(depth), poses, lens.K, cor)[:, 0, :]  # (4, 2)
    return np.stack([(d[0] - d[1]) / (2 * eps), (d[2] - d[3]) / (2 * eps)], axis=1)
