"""Correspondences between the tele and the main photo: features and dense flow.

The measurements of :mod:`dualdeblur.solve.placement`: :func:`feature_matches`
(SIFT on the reduced photos, scale invariant, so the photos' different focal
lengths need no pre-scaling) and :func:`dense_correspondences` (a grid of tele
pixels followed by DIS optical flow into the main photo warped by a placement's
homography, kept where the flow agrees both ways and the image has texture).

Conventions
-----------
Pixels ``(x, y)`` = (column, row), centres at integers; a photo reduced by
``cv2.resize`` (pixel areas) maps back by ``x = (x_r + 0.5) s - 0.5``.
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = [
    "DENSE_FB_PX",
    "DENSE_SIGMA_PX",
    "DENSE_STEP_PX",
    "DENSE_TEXTURE_QUANTILE",
    "LOWE_RATIO",
    "MAX_FEATURES",
    "SIFT_CONTRAST",
    "dense_correspondences",
    "feature_matches",
    "project",
]

#: Lowe's ratio test: the best descriptor distance over the second best.
LOWE_RATIO = 0.85

#: Most SIFT features per photo (the strongest are kept).
MAX_FEATURES = 6000

#: SIFT's contrast threshold (OpenCV's default 0.04): lower, as blurred photos have
#: little contrast.
SIFT_CONTRAST = 0.01

#: Rows per block of the descriptor similarities.
_MATCH_BLOCK = 1024

#: Dense correspondences: grid step and Gaussian pre-blur (working pixels),
#: forward-backward tolerance (working pixels) and texture quantile.
DENSE_STEP_PX = 8
DENSE_SIGMA_PX = 1.0
DENSE_FB_PX = 1.0
DENSE_TEXTURE_QUANTILE = 0.3


def project(H: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """``pi(H [p, 1])`` of (N, 2) points."""
    q = pts @ H[:, :2].T + H[:, 2]
    return q[:, :2] / q[:, 2:3]


# --------------------------------------------------------------------------
# Matching
# --------------------------------------------------------------------------


def feature_matches(gn, gw, max_side_px: int):
    """SIFT matches of two grey photos, each reduced to at most ``max_side_px``.

    SIFT with the precise first-octave upscaling (:func:`_sift`), RootSIFT
    descriptors, Lowe's ratio test (:data:`LOWE_RATIO`) and a mutual
    nearest-neighbour check (:func:`_match`).

    Parameters
    ----------
    gn, gw : (H, W) float ndarray, values in [0, 1]
        The narrow and the wide photo, grey, at full resolution.
    max_side_px : int, pixels

    Returns
    -------
    pts_n, pts_w : (M, 2) float64 ndarray, full-resolution pixels
    unit_n, unit_w : float, full-resolution pixels
        A matching pixel of each photo.
    """
    an, Sn = _resize(gn, min(1.0, max_side_px / max(gn.shape)))
    aw, Sw = _resize(gw, min(1.0, max_side_px / max(gw.shape)))
    kn, dn = _features(_u8(an))
    kw, dw = _features(_u8(aw))
    pairs = _match(dn, dw)
    pts_n = project(Sn, kn[pairs[:, 0]]) if len(pairs) else np.zeros((0, 2))
    pts_w = project(Sw, kw[pairs[:, 1]]) if len(pairs) else np.zeros((0, 2))
    return pts_n, pts_w, float(max(Sn[0, 0], Sn[1, 1])), float(max(Sw[0, 0], Sw[1, 1]))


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


def dense_correspondences(gn, gw, H, s, max_side_px):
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
    pts_n = project(Sn, pn)
    pts_w = project(Sw, project(np.linalg.inv(Hw), pt))
    return pts_n, pts_w, float(Sn[0, 0])
