"""Scores after registration: a blind estimate is defined up to a global camera pose.

Before it is scored, a blind method's latent image is brought onto the reference by the
best translation (:func:`align_translation`, from :mod:`dualdeblur.solve.register`), camera
rotation (:func:`align_rotation`) or camera pose about a centre of rotation
(:func:`align_pose`, Eq. 4 of the paper); :func:`psnr_aligned`,
:func:`psnr_rotation_aligned` and :func:`psnr_pose_aligned` are the PSNR after each.
Colour images are registered on their grey image (:func:`dualdeblur.colour.grey`, the
channel mean), and every channel is moved alike.

Conventions: every function takes ``(estimate, reference)`` in that order and moves the
estimate; rotation vectors are in radians, in the lens's OpenCV camera frame (x right,
y down, z forward); shifts are ``(row, column)`` pixels.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from scipy.optimize import least_squares

from ..colour import grey
from ..geometry import map_pixels, pixel_grid
from ..solve.register import MAX_ALIGN_SHIFT_PX, align_translation, translation_shift
from .image import psnr

__all__ = [
    "MAX_ALIGN_SHIFT_PX",
    "align_pose",
    "align_rotation",
    "align_translation",
    "psnr_aligned",
    "psnr_pose_aligned",
    "psnr_rotation_aligned",
]


def psnr_aligned(
    estimate,
    reference,
    *,
    data_range: float = 1.0,
    border: int = 0,
    max_shift: float = MAX_ALIGN_SHIFT_PX,
) -> float:
    """PSNR after :func:`align_translation`.

    Parameters
    ----------
    estimate, reference : (H, W) or (H, W, C) float array_like, [0, data_range]
    data_range : float
        The peak value (1 for [0, 1] images).
    border : int, pixels
        Cropped from every side before the PSNR; it should exceed the shift (the shifted
        image's edges are replicated).
    max_shift : float, pixels
        Largest trusted shift per axis (see :func:`align_translation`).

    Returns
    -------
    float, dB
    """
    aligned, _ = align_translation(estimate, reference, max_shift=max_shift)
    return psnr(aligned, reference, data_range=data_range, border=border)


def _rotation_homography(K, Kinv, u, f) -> np.ndarray:
    """``K R K^-1`` of the rotation vector ``u / f`` (``u`` in pixels at the focal length)."""
    R, _ = cv2.Rodrigues(np.asarray(u, np.float64).reshape(3, 1) / f)
    return K @ R @ Kinv


def align_rotation(estimate, reference, K, *, max_shift: float = MAX_ALIGN_SHIFT_PX, border=8):
    """Bring ``estimate`` onto ``reference`` by the best rotation of the camera.

    A blind deblurring result is defined up to a global camera pose. For a
    camera rotating about its optical centre that is the homography
    ``K R K^-1``, which a translation matches only near the image centre: at a
    wide lens's edge a pan moves the image by ``1 + (x/f)^2`` times its motion
    at the centre. The rotation ``R`` (3 parameters: tilt, pan, roll)
    minimises the squared difference of the grey images (channel mean) inside
    ``border`` (``scipy.optimize.least_squares``, trust-region reflective),
    started at the phase-correlation translation of :func:`align_translation`;
    it is applied with bilinear interpolation (OpenCV ``warpPerspective``,
    edges replicated). A rotation that moves the image centre, or by its roll
    a corner, by more than ``max_shift`` pixels is not trusted (as a
    translation beyond it is not) and the image is returned as is.
    :func:`align_pose` is the same about a centre of rotation away from the
    lens, with the scene's depth.

    Parameters
    ----------
    estimate, reference : (H, W) or (H, W, C) float arrays of equal shape
        Colour images are registered on their grey image (channel mean); every channel
        is moved alike.
    K : (3, 3) array_like
        Intrinsic matrix of the lens (pixels).
    max_shift : float, pixels
    border : int, pixels
        Cropped from every side of the residual.

    Returns
    -------
    aligned : float64 ndarray, the shape of ``estimate``
    rotvec : (3,) float ndarray, radians (zeros if not trusted)

    Raises
    ------
    ValueError
        Unequal shapes, a ``K`` that is not a finite (3, 3) intrinsic matrix, or a border
        that leaves nothing.
    """
    return align_pose(estimate, reference, K, max_shift=max_shift, border=border)


def align_pose(
    estimate,
    reference,
    K,
    *,
    depth=None,
    cor=None,
    max_shift: float = MAX_ALIGN_SHIFT_PX,
    border=8,
):
    """Bring ``estimate`` onto ``reference`` by the best pose of the camera (Eq. 4).

    :func:`align_rotation` for a camera that rotates about a centre ``cor``
    away from its optical centre: the global pose a blind estimate is defined
    up to then moves each pixel by a rotation and a depth-dependent parallax
    ``K (I - R) c / Z``, which no homography matches. Where the two exposure
    windows of a dual-lens capture differ, the blur's mean pose (where a blind
    estimate sits) is far from the pose the reference was rendered at, and a
    far COR turns that into parallax of a pixel or more: a perfect image at
    the mean pose then scores no better than the blurred input after
    :func:`align_rotation` (docs/benchmarks.md, "Scoring at a blind gauge").
    The estimate is sampled at where each reference pixel lands under the
    pose, with the **reference's** depth (:func:`dualdeblur.geometry.map_pixels`;
    OpenCV ``remap``, bilinear, edges replicated); the pose is found as in
    :func:`align_rotation`, started at that function's rotation, and
    trusted as there, with the median pixel's motion in
    place of the centre's (a pixel at the COR's depth does not move under a
    pure pan). With ``cor=None`` this is :func:`align_rotation`.

    Parameters
    ----------
    estimate, reference : (H, W) or (H, W, C) float arrays of equal shape
        Colour images are registered on their grey image (channel mean); every channel
        is moved alike.
    K : (3, 3) array_like
        Intrinsic matrix of the lens (pixels).
    depth : (H, W) float array_like, metres, optional
        Depth of the reference view (finite or ``inf``, > 0); needed with ``cor``.
    cor : (3,) array_like, metres, optional
        Centre of rotation in this lens's frame (:func:`dualdeblur.geometry.lens_cor`).
    max_shift : float, pixels
    border : int, pixels
        Cropped from every side of the residual.

    Returns
    -------
    aligned : float64 ndarray, the shape of ``estimate``
    rotvec : (3,) float ndarray, radians (zeros if not trusted)

    Raises
    ------
    ValueError
        As :func:`align_rotation`; and with ``cor``, a missing ``depth`` or one of
        another shape than the images'.
    """
    e = np.asarray(estimate, np.float64)
    r = np.asarray(reference, np.float64)
    if e.shape != r.shape:
        raise ValueError(f"alignment needs equal shapes, got {e.shape} and {r.shape}")
    K = np.asarray(K, np.float64)
    if K.shape != (3, 3) or not np.all(np.isfinite(K)) or K[0, 0] <= 0:
        raise ValueError(f"K must be a finite (3, 3) intrinsic matrix, got shape {K.shape}")
    h, w = e.shape[:2]
    if min(h, w) <= 2 * border + 2:
        raise ValueError(f"a {w}x{h} image leaves nothing inside a {border}-pixel border")
    f = float(K[0, 0])
    c = np.array([K[0, 2], K[1, 2], 1.0])
    ge = grey(e)  # float32, what the warps take
    gr = np.asarray(grey(r), np.float64) if r.ndim == 3 else r
    inner = (slice(border, h - border), slice(border, w - border))
    Kinv = np.linalg.inv(K)

    def centre_of(u):  # where the image centre goes under the rotation alone
        q = _rotation_homography(K, Kinv, u, f) @ c
        return q[:2] / q[2]

    if cor is None:
        flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP

        def warp(img, u):
            H = _rotation_homography(K, Kinv, u, f)
            return cv2.warpPerspective(
                img, H, (w, h), flags=flags, borderMode=cv2.BORDER_REPLICATE
            )

        def motion(u):  # pixels: the centre's
            return float(np.hypot(*(centre_of(u) - c[:2])))

    else:
        if depth is None:
            raise ValueError("align_pose with a cor needs the reference's depth")
        z = np.asarray(depth, np.float64)
        if z.shape != (h, w):
            raise ValueError(f"depth must be ({h}, {w}) like the images, got {z.shape}")
        grid = pixel_grid(h, w)

        def moved(u):
            return map_pixels(grid, z.ravel(), (np.asarray(u) / f)[None], K, cor)[0]

        def warp(img, u):
            m = moved(u).astype(np.float32)
            mx, my = m[:, 0].reshape(h, w), m[:, 1].reshape(h, w)
            return cv2.remap(img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)

        def motion(u):  # pixels: the median pixel's (with parallax the centre may not move)
            return float(np.median(np.hypot(*(moved(u) - grid).T)))

    def residual(u):
        return (warp(ge, u)[inner] - gr[inner]).ravel()

    # start: with a COR, the rotation about the optical centre (the parallax is the smaller
    # part); else (or if that is not trusted) the translation (row, col) that phase
    # correlation finds, as a pan/tilt: the warp samples the estimate at the moved pixel,
    # so it should move the centre by -shift
    rot = np.zeros(3)
    if cor is not None:
        rot = align_pose(e, r, K, max_shift=max_shift, border=border)[1]
    if rot.any():
        u0 = rot * f
    else:
        shift = translation_shift(e, r, max_shift=max_shift)
        jac = np.empty((2, 2))
        for a in range(2):
            u = np.zeros(3)
            u[a] = 1.0
            jac[:, a] = centre_of(u) - c[:2]
        u0 = np.zeros(3)
        u0[:2] = np.linalg.solve(jac, -np.asarray(shift)[::-1])
    # remap samples at 1/32 px (OpenCV's INTER_TAB_SIZE): a smaller difference step is flat
    step = 0.02 if cor is None else 0.1
    fit = least_squares(residual, u0, method="trf", diff_step=step, xtol=1e-6, max_nfev=60)
    u = fit.x
    # trusted as far as a translation is: the centre moves by at most max_shift, and
    # so does a corner by the roll alone (a pan moves a wide lens's corners more)
    roll = abs(float(u[2]) / f) * 0.5 * math.hypot(w, h)
    if not (motion(u) <= max_shift and roll <= max_shift):
        return e, np.zeros(3)
    out = warp(e.astype(np.float32), u).astype(np.float64).reshape(e.shape)
    return out, u / f


def psnr_rotation_aligned(
    estimate,
    reference,
    K,
    *,
    data_range: float = 1.0,
    border: int = 8,
    max_shift: float = MAX_ALIGN_SHIFT_PX,
) -> float:
    """PSNR after :func:`align_rotation`.

    Parameters
    ----------
    estimate, reference : (H, W) or (H, W, C) float array_like, [0, data_range]
    K : (3, 3) array_like
        Intrinsic matrix of the lens (pixels).
    data_range : float
        The peak value (1 for [0, 1] images).
    border : int, pixels
        Cropped from every side of the fit's residual and before the PSNR; it should
        exceed the motion.
    max_shift : float, pixels
        Largest trusted motion (see :func:`align_rotation`).

    Returns
    -------
    float, dB
    """
    # align_rotation is align_pose about the optical centre
    kw = {"data_range": data_range, "border": border, "max_shift": max_shift}
    return psnr_pose_aligned(estimate, reference, K, depth=None, cor=None, **kw)


def psnr_pose_aligned(
    estimate,
    reference,
    K,
    depth,
    cor,
    *,
    data_range: float = 1.0,
    border: int = 8,
    max_shift: float = MAX_ALIGN_SHIFT_PX,
) -> float:
    """PSNR after :func:`align_pose` about ``cor``, with the reference's ``depth``.

    Parameters
    ----------
    estimate, reference : (H, W) or (H, W, C) float array_like, [0, data_range]
    K : (3, 3) array_like
        Intrinsic matrix of the lens (pixels).
    depth : (H, W) float array_like, metres
        Depth of the reference view.
    cor : (3,) array_like, metres, or None
        Centre of rotation in this lens's frame; ``None`` gives :func:`psnr_rotation_aligned`.
    data_range : float
        The peak value (1 for [0, 1] images).
    border : int, pixels
        Cropped from every side of the fit's residual and before the PSNR; it should
        exceed the motion.
    max_shift : float, pixels
        Largest trusted motion (see :func:`align_pose`).

    Returns
    -------
    float, dB
    """
    aligned, _ = align_pose(
        estimate, reference, K, depth=depth, cor=cor, max_shift=max_shift, border=border
    )
    return psnr(aligned, reference, data_range=data_range, border=border)
