"""The depth step of DL-BMD: stereo depth from the two current latent images.

Thesis §5.4, DESIGN.md §3 step 1: the wide latent image is mapped into the
narrow view with the homography ``K_w K_n^-1``, the optical flow between the
narrow image and that warped wide image is taken along the baseline as the
disparity, and ``Z = f_n |l_b| / d`` converts it to metres. A depth map for the
wide view follows by splatting the narrow depth into the wide view.
By default (``matcher="auto"``) semi-global matching along the baseline
(:mod:`dualdeblur.solve.stereo`), which keeps depth edges, replaces the flow's
disparity on images of at least :data:`SGBM_MIN_SIDE_PX` pixels on their
longer side; the flow then only bounds its search range (docs/depth.md).

Conventions
-----------
The wide lens is the reference frame (DESIGN.md §2): a point ``X`` of the wide
frame is at ``R X + l_b`` in the narrow frame, ``l_b = rig.baseline``,
``l_b[2] == 0``, ``R`` the lenses' relative rotation (``rig.rotation``, often
the identity). A narrow pixel ``y`` (``(x, y)`` = (column, row)) of depth
``Z`` (narrow frame) then sees the point whose wide pixel is::

    x_w = pi(K_w R^T K_n^-1 (y - d(y))),   d(y) = f_n l_b[:2] / Z(y)   (pixels),

so with ``L_w->n(y) := L_w(pi(K_w R^T K_n^-1 y))`` (:func:`warp_wide_to_narrow`)::

    L_n(y) = L_w->n(y - d(y)).

The *disparity* reported here is ``d(y) . l_b[:2] / |l_b[:2]|``: positive,
and larger for nearer points (for the default baseline ``+x`` the narrow view
sees a near point further right than the warped wide view does).

Optical-flow convention (OpenCV's DIS and scikit-image's TV-L1 alike, checked
by a synthetic shift test in ``tests/test_depth.py``): ``flow = F(I0, I1)``
satisfies ``I0(y) = I1(y + flow(y))``. With ``I0 = L_n`` and
``I1 = L_w->n`` this gives ``flow = -d``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage
from skimage.registration import optical_flow_tvl1

from ..camera import Rig
from ..colour import grey
from ..geometry import splat_depth
from .stereo import match_sgbm

__all__ = [
    "DEFAULT_DEPTH_BOUNDS",
    "DEFAULT_DIS_PRESET",
    "DIS_PRESETS",
    "FLOW_METHODS",
    "MATCHERS",
    "MAX_MATCH_SIDE_PX",
    "MISREGISTRATION_PX",
    "SGBM_MIN_SIDE_PX",
    "SGBM_RANGE_MARGIN_PX",
    "DepthEstimate",
    "cross_baseline_shift",
    "disparity_from_flow",
    "estimate_depth",
    "flow_dis",
    "flow_tvl1",
    "narrow_to_wide_homography",
    "warp_wide_to_narrow",
    "wide_from_narrow_depth",
]

#: Depth range (near, far) in metres that estimates are clipped to.
DEFAULT_DEPTH_BOUNDS = (0.1, 100.0)

#: OpenCV DIS presets by name.
DIS_PRESETS = {
    "ultrafast": cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST,
    "fast": cv2.DISOPTICAL_FLOW_PRESET_FAST,
    "medium": cv2.DISOPTICAL_FLOW_PRESET_MEDIUM,
}
#: The DIS preset of ``flow="dis"``; chosen by measurement (docs/depth.md):
#: "medium" is the most accurate of the three on the bundled scenes and still
#: takes ~35 ms for the whole depth step on a 370x250 pair.
DEFAULT_DIS_PRESET = "medium"
#: DIS builds its pyramid from the image size and patch size: on images whose
#: larger side is below this (pixels) -- the coarse scales of the pipeline --
#: too few levels are left and large disparities are missed, so such images
#: are upsampled (bicubic) to this size for the flow (docs/depth.md).
DIS_MIN_SIZE_PX = 256

#: Longest narrow side (pixels) the depth step matches at (:func:`estimate_depth`'s
#: ``max_side_px``): larger images are matched reduced to it. Semi-global
#: matching's cost volume grows with pixels x disparities (12 GB at 12 MP).
MAX_MATCH_SIDE_PX = 2048

#: A median flow across the baseline larger than this (pixels of the narrow view
#: at full size) means the two views are not related by the baseline alone:
#: stereo reads the rest as disparity and the depth may be wrong
#: (:attr:`DepthEstimate.cross_baseline_px`). The blurred pairs of equal
#: exposure windows of Table S1 sit within 0.1 px, those of unequal windows
#: 0.3-4.2 px (docs/depth.md, "Misregistered views").
MISREGISTRATION_PX = 1.0

#: Names accepted by ``estimate_depth(flow=...)``.
FLOW_METHODS = ("dis", "dis-medium", "dis-fast", "dis-ultrafast", "tvl1")

#: Names accepted by ``estimate_depth(matcher=...)``: ``"sgbm"`` semi-global
#: matching along the baseline (:func:`dualdeblur.solve.stereo.match_sgbm`),
#: the flow only bounding its search; ``"flow"`` the flow's own disparity;
#: ``"auto"`` (the default) ``"sgbm"`` on images of at least
#: :data:`SGBM_MIN_SIDE_PX` on their longer side, ``"flow"`` on smaller ones.
MATCHERS = ("auto", "sgbm", "flow")
#: Longer side (pixels) of the narrow image from which ``matcher="auto"`` uses
#: semi-global matching: on smaller images (the blind loop's coarse levels) it
#: is no better than the flow, and worse on wide-wide (docs/experiments/depth.md).
SGBM_MIN_SIDE_PX = 256
#: Margin (pixels) added on both sides of the flow's 0.5-99.5 % disparity range
#: to make the SGBM search range (below, the range ends at the larger of
#: ``d_0.5 - margin`` and ``d_0.5 / 1.5``).
SGBM_RANGE_MARGIN_PX = 2.0

#: Flow callable: ``flow(I0, I1) -> (H, W, 2)`` float array of ``(dx, dy)`` in
#: pixels with ``I0(y) = I1(y + flow(y))``; ``I0``, ``I1`` are (H, W) float32
#: grey images in [0, 1].
FlowFn = Callable[[np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class DepthEstimate:
    """Result of :func:`estimate_depth`.

    Attributes
    ----------
    narrow : (Hn, Wn) float32 ndarray, metres
        Depth of the narrow view; finite, within the depth bounds.
    wide : (Hw, Ww) float32 ndarray, metres
        Depth of the wide view; finite, within the depth bounds.
    wide_measured : (Hw, Ww) bool ndarray
        True where the wide depth comes from the narrow's field of view
        (stereo, including small disocclusion holes filled with the
        background), False where it was extrapolated.
    disparity : (Hn, Wn) float32 ndarray, pixels
        Raw disparity along the baseline direction on the narrow grid, before
        clipping and median filtering (``f_n |l_b| / Z`` for a perfect match;
        negative values mean the flow went the wrong way).
    cross_baseline_px : float, pixels of the narrow grid
        Median flow across the baseline (:func:`cross_baseline_shift`): 0 for
        views related by the baseline alone. Views at different camera poses
        (e.g. unequal exposure windows: each blurred view sits at the mean
        pose of its own window) are also shifted along the baseline, which
        stereo cannot tell from disparity; a shift across it above
        :data:`MISREGISTRATION_PX` flags such a pair. NaN if not measured.
    confidence : (Hn, Wn) float32 ndarray in [0, 1], or None
        How far the narrow depth can be trusted: with ``matcher="sgbm"`` the
        share of left-right consistent matches in a Gaussian window
        (``sigma = 1`` px; 0 inside occlusions, which are filled with the
        background). All ones with ``matcher="flow"`` (not measured); None
        when built by hand without it.
    """

    narrow: np.ndarray
    wide: np.ndarray
    wide_measured: np.ndarray
    disparity: np.ndarray
    cross_baseline_px: float = math.nan
    confidence: np.ndarray | None = None


# ----------------------------------------------------------------------- checks
def _check_bounds(depth_bounds) -> tuple[float, float]:
    try:
        near, far = (float(v) for v in depth_bounds)
    except (TypeError, ValueError):
        raise ValueError(
            f"depth_bounds must be a pair (near, far) in metres, got {depth_bounds!r}"
        ) from None
    if not (math.isfinite(near) and math.isfinite(far) and 0 < near < far):
        raise ValueError(
            f"depth_bounds must be finite metres with 0 < near < far, got ({near:g}, {far:g})"
        )
    return near, far


def _baseline_xy(rig: Rig) -> np.ndarray:
    b = np.asarray(rig.baseline, np.float64)[:2]
    if not float(np.hypot(*b)) > 0:
        raise ValueError(
            "depth needs a baseline: rig.baseline is "
            f"{np.asarray(rig.baseline).tolist()} m; set the lens offset in the rig"
        )
    return b


def _check_image(image, rig: Rig, which: str) -> np.ndarray:
    img = np.asarray(image)
    if not (img.ndim == 2 or (img.ndim == 3 and img.shape[2] == 3)):
        raise ValueError(
            f"{which} image must be (H, W) grey or (H, W, 3) RGB, got shape {img.shape}"
        )
    lens = rig.lens(which)
    if img.shape[:2] != lens.shape:
        raise ValueError(
            f"{which} image is {img.shape[1]}x{img.shape[0]} pixels but rig.{which} is "
            f"{lens.width}x{lens.height} (width x height); pass the image of that lens "
            "or a rig of that size (Rig.scaled)"
        )
    img = img.astype(np.float32, copy=False)
    if not np.all(np.isfinite(img)):
        raise ValueError(f"{which} image has NaN or inf pixels")
    return img


# ----------------------------------------------------------------------- warps
def narrow_to_wide_homography(rig: Rig) -> np.ndarray:
    """Narrow pixel -> wide pixel of a point at infinity.

    Returns
    -------
    (2, 3) float64 affine ``K_w K_n^-1`` for parallel lenses, else the (3, 3)
    homography ``K_w R^T K_n^-1`` (``R`` = ``rig.rotation``).
    """
    H = rig.wide.K @ rig.lens_rotation("narrow").T @ np.linalg.inv(rig.narrow.K)
    return H[:2] if not np.any(rig.rotation) else H / H[2, 2]


def warp_wide_to_narrow(wide, rig: Rig) -> np.ndarray:
    """Resample the wide image onto the narrow pixel grid (``L_w->n``).

    Parameters
    ----------
    wide : (Hw, Ww) or (Hw, Ww, 3) float ndarray
        Wide image (any range; bilinear interpolation keeps it).
    rig : Rig

    Returns
    -------
    (Hn, Wn) or (Hn, Wn, 3) float32 ndarray
        ``L_w->n(y) = L_w(K_w K_n^-1 y)`` for every narrow pixel ``y``:
        the wide image as the narrow lens would see it from the wide lens's
        centre (a point at infinity lands on the same pixel in both).

    Notes
    -----
    With parallel lenses ``K_w K_n^-1`` is affine (square pixels, no skew),
    so this is one ``cv2.warpAffine`` (bilinear, replicated borders); with a
    relative rotation ``R`` (``rig.rotation``) the map is the homography
    ``K_w R^T K_n^-1`` (``cv2.warpPerspective``), and the two views then
    differ by the disparity along the baseline alone. Where the wide image is
    shrunk (``f_w > f_n``) it is first low-passed with a Gaussian of
    ``sigma = 0.5 sqrt(s^2 - 1)`` wide pixels, ``s = f_w / f_n``, against
    aliasing.
    """
    img = np.asarray(wide, np.float32)
    if img.shape[:2] != rig.wide.shape:
        raise ValueError(
            f"wide image is {img.shape[1]}x{img.shape[0]} pixels but rig.wide is "
            f"{rig.wide.width}x{rig.wide.height} (width x height)"
        )
    H = narrow_to_wide_homography(rig)
    s = rig.wide.focal_px / rig.narrow.focal_px
    if s > 1.01:
        img = cv2.GaussianBlur(img, (0, 0), 0.5 * math.sqrt(s * s - 1.0))
    warp = cv2.warpAffine if H.shape == (2, 3) else cv2.warpPerspective
    out = warp(
        np.ascontiguousarray(img),
        H.astype(np.float64),
        (rig.narrow.width, rig.narrow.height),
        flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
        borderMode=cv2.BORDER_REPLICATE,
    )
    return out.reshape(rig.narrow.shape + img.shape[2:]).astype(np.float32, copy=False)


# ----------------------------------------------------------------------- flow
def _to_u8(img: np.ndarray) -> np.ndarray:
    return np.round(np.clip(img, 0.0, 1.0) * 255.0).astype(np.uint8)


def flow_dis(
    i0: np.ndarray,
    i1: np.ndarray,
    *,
    preset: str = DEFAULT_DIS_PRESET,
    min_size_px: int = DIS_MIN_SIZE_PX,
) -> np.ndarray:
    """Dense optical flow with OpenCV's DIS (Kroeger et al. 2016).

    Parameters
    ----------
    i0, i1 : (H, W) float ndarray, [0, 1]
        Grey images (quantised to 8 bits, which DIS needs).
    preset : {"ultrafast", "fast", "medium"}
    min_size_px : int, pixels
        Images whose larger side is smaller are upsampled (bicubic) to this
        size for the flow, which is then area-downsampled and rescaled back.

    Returns
    -------
    (H, W, 2) float32 ndarray, pixels
        ``(dx, dy)`` with ``i0(y) = i1(y + flow(y))``.
    """
    if preset not in DIS_PRESETS:
        raise ValueError(f"DIS preset must be one of {', '.join(DIS_PRESETS)}, got {preset!r}")
    a, b = np.asarray(i0, np.float32), np.asarray(i1, np.float32)
    h, w = a.shape
    k = min_size_px / max(h, w)
    if k > 1.0:
        size = (round(w * k), round(h * k))
        a = cv2.resize(a, size, interpolation=cv2.INTER_CUBIC)
        b = cv2.resize(b, size, interpolation=cv2.INTER_CUBIC)
    dis = cv2.DISOpticalFlow_create(DIS_PRESETS[preset])
    flow = dis.calc(_to_u8(a), _to_u8(b), None)
    if k > 1.0:
        scale = np.float32([w / size[0], h / size[1]])
        flow = cv2.resize(flow, (w, h), interpolation=cv2.INTER_AREA) * scale
    return flow.astype(np.float32, copy=False)


def flow_tvl1(i0: np.ndarray, i1: np.ndarray) -> np.ndarray:
    """Dense optical flow with scikit-image's TV-L1 (default parameters).

    Same arguments and convention as :func:`flow_dis`. Slower (about 30x
    DIS's medium preset on a 370x250 pair, docs/depth.md).
    """
    v, u = optical_flow_tvl1(np.asarray(i0, np.float32), np.asarray(i1, np.float32))
    return np.stack([u, v], axis=-1).astype(np.float32)


def _flow_fn(flow) -> FlowFn:
    if callable(flow):
        return flow
    if flow == "dis":
        return flow_dis
    if isinstance(flow, str) and flow.startswith("dis-") and flow[4:] in DIS_PRESETS:
        preset = flow[4:]
        return lambda a, b: flow_dis(a, b, preset=preset)
    if flow == "tvl1":
        return flow_tvl1
    raise ValueError(f"flow must be one of {', '.join(FLOW_METHODS)} or a callable, got {flow!r}")


def _baseline_direction(baseline) -> np.ndarray:
    """Unit (2,) direction of ``l_b[:2]``; ValueError if it has no x/y component."""
    b = np.asarray(baseline, np.float64).ravel()[:2]
    n = float(np.hypot(*b))
    if not n > 0:
        raise ValueError("depth needs a baseline: the baseline has no x/y component")
    return b / n


def disparity_from_flow(flow: np.ndarray, baseline) -> np.ndarray:
    """Disparity along the baseline from the flow narrow -> warped wide.

    Parameters
    ----------
    flow : (H, W, 2) float ndarray, pixels
        ``(dx, dy)`` with ``L_n(y) = L_w->n(y + flow(y))``.
    baseline : (3,) or (2,) array_like, metres
        ``l_b``; only its direction in the image plane is used.

    Returns
    -------
    (H, W) float32 ndarray, pixels
        ``-flow . l_b[:2] / |l_b[:2]|`` (``flow = -d``, module docstring).
    """
    u = _baseline_direction(baseline)
    f = np.asarray(flow, np.float32)
    return (-(f[..., 0] * u[0] + f[..., 1] * u[1])).astype(np.float32)


def cross_baseline_shift(flow: np.ndarray, baseline) -> float:
    """Median flow across the baseline: how far the views are off the stereo geometry.

    Parameters
    ----------
    flow : (H, W, 2) float ndarray, pixels
        ``(dx, dy)`` with ``L_n(y) = L_w->n(y + flow(y))``.
    baseline : (3,) or (2,) array_like, metres
        ``l_b``; only its direction in the image plane is used.

    Returns
    -------
    float, pixels
        Median of ``flow . n`` with ``n`` the baseline direction turned by
        +90 degrees (``(-u_y, u_x)``: for the default ``+x`` baseline, the
        vertical flow, positive when the warped wide view sits lower).
    """
    u = _baseline_direction(baseline)
    # flow . n = -(the "disparity" along n)
    return -float(np.median(disparity_from_flow(flow, (-u[1], u[0]))))


# ----------------------------------------------------------------------- depth
def estimate_depth(
    narrow,
    wide,
    rig: Rig,
    *,
    depth_bounds=DEFAULT_DEPTH_BOUNDS,
    median_px: int = 5,
    flow="dis",
    matcher: str = "auto",
    max_side_px: int | None = MAX_MATCH_SIDE_PX,
) -> DepthEstimate:
    """Depth of both views from the current latent images (DL-BMD depth step).

    Parameters
    ----------
    narrow : (Hn, Wn) or (Hn, Wn, 3) float ndarray, [0, 1]
        Narrow latent image, grey or RGB, of size ``rig.narrow.shape``.
    wide : (Hw, Ww) or (Hw, Ww, 3) float ndarray, [0, 1]
        Wide latent image of size ``rig.wide.shape``.
    rig : Rig
        Intrinsics and baseline (a nonzero ``rig.baseline[:2]`` is required).
    depth_bounds : (near, far), metres
        Depths are clipped to this range; the disparity is clipped below at
        ``f_n |l_b| / far`` before the conversion.
    median_px : int, pixels
        Side of the median filter applied to the narrow depth (odd; 1 = none).
    flow : {"dis", "dis-medium", "dis-fast", "dis-ultrafast", "tvl1"} or callable
        Optical-flow method. ``"dis"`` is OpenCV's DIS with
        :data:`DEFAULT_DIS_PRESET`; ``"tvl1"`` scikit-image's TV-L1. A callable
        ``flow(I0, I1) -> (H, W, 2)`` gets grey float32 images in [0, 1] and
        must return ``(dx, dy)`` with ``I0(y) = I1(y + flow(y))``.
    matcher : {"auto", "sgbm", "flow"}
        ``"auto"`` (default): ``"sgbm"`` when the narrow image's longer side is
        at least :data:`SGBM_MIN_SIDE_PX`, else ``"flow"``. ``"sgbm"``:
        semi-global matching along the baseline with a left-right check,
        occlusions filled with the background, a sub-pixel step and an
        edge-aware weighted median (:func:`dualdeblur.solve.stereo.match_sgbm`);
        the flow only sets its search range (its 0.5-99.5 % disparities
        ± :data:`SGBM_RANGE_MARGIN_PX`, within the depth bounds) and
        ``cross_baseline_px``. ``"flow"``: the flow's disparity itself (the
        method before 2026-12; smooths across depth edges). docs/depth.md
        compares them.
    max_side_px : int or None, pixels
        Match images whose narrow view's longer side exceeds this at that size
        (area-averaged; the rig scaled alike) and bring the depth maps, masks
        and confidence back to full size (nearest neighbour; the disparity
        scaled with the image). Semi-global matching holds a cost volume of
        ``pixels x disparities``, which at 12 MP takes about 12 GB; the blur
        model needs no finer depth. None: always at full size.

    Returns
    -------
    DepthEstimate
        ``narrow`` (Hn, Wn) and ``wide`` (Hw, Ww) float32 metres (finite,
        within bounds), ``wide_measured`` (Hw, Ww) bool, ``disparity``
        (Hn, Wn) float32 pixels (raw, along the baseline),
        ``cross_baseline_px`` (the views' misregistration across it),
        ``confidence`` (Hn, Wn) float32 in [0, 1].

    Raises
    ------
    ValueError
        Image sizes that contradict the rig, non-finite pixels, a rig without
        baseline, bad bounds, an unknown flow method or matcher, or an even
        ``median_px``.

    Notes
    -----
    Thesis §5.4: ``L_w`` is mapped into the narrow view by ``K_w K_n^-1``
    (:func:`warp_wide_to_narrow`); the flow ``F`` from ``L_n`` to ``L_w->n``
    satisfies ``F = -d`` with ``d = f_n l_b[:2] / Z`` (module docstring), so
    ``Z = f_n |l_b| / (-F . l_b[:2] / |l_b[:2]|)``. The component of ``F``
    across the baseline is ignored. The paper used Ce Liu's optical flow with
    its defaults; this uses OpenCV's DIS (docs/depth.md compares the choices).
    The flow runs on grey images (RGB: the channel mean, :func:`dualdeblur.colour.grey`).
    """
    near, far = _check_bounds(depth_bounds)
    b = _baseline_xy(rig)
    median_px = _check_median(median_px)
    if max_side_px is not None and max(rig.narrow.shape) > max_side_px:
        return _estimate_reduced(
            narrow,
            wide,
            rig,
            max_side_px,
            depth_bounds=depth_bounds,
            median_px=median_px,
            flow=flow,
            matcher=matcher,
        )
    fn = _flow_fn(flow)
    if matcher not in MATCHERS:
        raise ValueError(f"matcher must be one of {', '.join(MATCHERS)}, got {matcher!r}")
    n_img = _check_image(narrow, rig, "narrow")
    w_img = _check_image(wide, rig, "wide")

    i0 = grey(n_img)
    i1 = grey(warp_wide_to_narrow(w_img, rig))
    f = np.asarray(fn(i0, i1), np.float32)
    if f.shape != i0.shape + (2,):
        raise ValueError(f"flow returned shape {f.shape}, expected {i0.shape + (2,)}")
    disparity = disparity_from_flow(f, b)

    fb = rig.narrow.focal_px * float(np.hypot(*b))  # pixels * metres
    if matcher == "auto":
        matcher = "sgbm" if max(i0.shape) >= SGBM_MIN_SIDE_PX else "flow"
    if matcher == "sgbm":
        d_lo, d_hi = _sgbm_range(disparity, fb / far, fb / near)
        match = match_sgbm(i0, grey(w_img), rig, (d_lo, d_hi))
        disparity = match.disparity
        confidence = cv2.GaussianBlur(match.consistent.astype(np.float32), (0, 0), 1.0)
        confidence = np.clip(confidence, 0.0, 1.0)
    else:
        confidence = np.ones(i0.shape, np.float32)
    d = np.nan_to_num(disparity, nan=0.0, posinf=0.0, neginf=0.0)
    d = np.clip(d, fb / far, fb / near)
    z = (fb / d).astype(np.float32)
    if median_px in (3, 5):  # OpenCV's float median: same result, ~100x faster
        z = cv2.medianBlur(z, median_px)
    elif median_px > 1:
        z = ndimage.median_filter(z, size=median_px, mode="nearest")
    z = np.clip(z, near, far).astype(np.float32)

    z_wide, measured = wide_from_narrow_depth(z, rig, depth_bounds=(near, far))
    return DepthEstimate(
        narrow=z,
        wide=z_wide,
        wide_measured=measured,
        disparity=disparity,
        cross_baseline_px=cross_baseline_shift(f, b),
        confidence=confidence,
    )


def _estimate_reduced(narrow, wide, rig: Rig, max_side_px: int, **kwargs) -> DepthEstimate:
    """:func:`estimate_depth` at a longer side of ``max_side_px``, back at full size."""
    k = max_side_px / max(rig.narrow.shape)
    small = rig.scaled(k)
    images = []
    for img, which in ((narrow, "narrow"), (wide, "wide")):
        a = _check_image(img, rig, which)
        lens = small.lens(which)
        images.append(cv2.resize(a, (lens.width, lens.height), interpolation=cv2.INTER_AREA))
    est = estimate_depth(*images, small, max_side_px=None, **kwargs)

    def up(a, lens, interpolation=cv2.INTER_NEAREST):
        a = np.asarray(a)
        dtype = a.dtype
        src = a.astype(np.uint8) if dtype is np.dtype(bool) else a
        out = cv2.resize(src, (lens.width, lens.height), interpolation=interpolation)
        return out.astype(dtype) if dtype is np.dtype(bool) else out

    conf = None if est.confidence is None else up(est.confidence, rig.narrow, cv2.INTER_LINEAR)
    return DepthEstimate(
        narrow=up(est.narrow, rig.narrow),
        wide=up(est.wide, rig.wide),
        wide_measured=up(est.wide_measured, rig.wide),
        disparity=(up(est.disparity, rig.narrow) / k).astype(np.float32),
        cross_baseline_px=est.cross_baseline_px / k,
        confidence=conf,
    )


def _sgbm_range(disparity: np.ndarray, d_far: float, d_near: float) -> tuple[float, float]:
    """SGBM search range (pixels) from the flow's disparity, within ``[d_far, d_near]``."""
    d = disparity[np.isfinite(disparity)]
    if d.size == 0:
        return d_far, d_near
    lo_q, hi_q = np.percentile(d, [0.5, 99.5])
    # below, also at most a factor 1.5 in depth: small disparities are large depths
    lo = float(np.clip(max(lo_q - SGBM_RANGE_MARGIN_PX, lo_q / 1.5), d_far, d_near))
    hi = float(np.clip(hi_q + SGBM_RANGE_MARGIN_PX, d_far, d_near))
    if hi - lo < 1.0:  # the flow sits at a bound: search the pixel next to it
        lo, hi = (max(d_far, hi - 1.0), max(d_far, hi - 1.0) + 1.0)
        if hi > d_near:
            lo, hi = d_near - 1.0, d_near
    return lo, hi


def _check_median(median_px) -> int:
    if isinstance(median_px, bool) or not isinstance(median_px, (int, np.integer)):
        raise ValueError(f"median_px must be an odd integer >= 1, got {median_px!r}")
    if median_px < 1 or median_px % 2 == 0:
        raise ValueError(f"median_px must be an odd integer >= 1, got {median_px}")
    return int(median_px)


def _fov_intervals(hit: np.ndarray) -> np.ndarray:
    """Per row, the span between the first and last True (inclusive)."""
    h, w = hit.shape
    any_ = hit.any(axis=1)
    first = np.where(any_, hit.argmax(axis=1), w)
    last = np.where(any_, w - 1 - hit[:, ::-1].argmax(axis=1), -1)
    cols = np.arange(w)[None, :]
    return (cols >= first[:, None]) & (cols <= last[:, None])


def _fill_background_along_rows(z: np.ndarray, good: np.ndarray) -> np.ndarray:
    """Fill ``~good`` entries of each row with the farther nearest good neighbour.

    Like :func:`dualdeblur.synth.fill_rows_background`, but only inside the
    given rows' spans (callers pass a mask of good samples; entries with no
    good neighbour on either side keep ``inf``).
    """
    h, w = z.shape
    cols = np.broadcast_to(np.arange(w)[None, :], (h, w))
    rows = np.broadcast_to(np.arange(h)[:, None], (h, w))
    left = np.maximum.accumulate(np.where(good, cols, -1), axis=1)
    right = np.minimum.accumulate(np.where(good, cols, w)[:, ::-1], axis=1)[:, ::-1]
    zl = np.where(left >= 0, z[rows, np.clip(left, 0, w - 1)], -np.inf)
    zr = np.where(right < w, z[rows, np.clip(right, 0, w - 1)], -np.inf)
    far = np.maximum(zl, zr)
    far[~np.isfinite(far)] = np.inf
    return np.where(good, z, far)


def wide_from_narrow_depth(
    depth_narrow, rig: Rig, *, depth_bounds=DEFAULT_DEPTH_BOUNDS
) -> tuple[np.ndarray, np.ndarray]:
    """Depth of the wide view from the depth of the narrow view.

    Parameters
    ----------
    depth_narrow : (Hn, Wn) float ndarray, metres
        Narrow depth; NaN (or inf) where unknown, otherwise > 0.
    rig : Rig
    depth_bounds : (near, far), metres
        The result (and the input, before splatting) is clipped to this range.

    Returns
    -------
    depth_wide : (Hw, Ww) float32 ndarray, metres
        Finite, within the bounds.
    measured : (Hw, Ww) bool ndarray
        True inside the narrow's field of view (where the depth comes from
        the narrow depth), False where it was extrapolated.

    Notes
    -----
    1. Splat: a narrow-frame point ``Y`` is at ``R^T (Y - l_b)`` in the wide
       frame, so :func:`dualdeblur.geometry.splat_depth` with
       ``K_source = K_n``, ``K_view = K_w``, ``view_shape = rig.wide.shape``,
       ``rotation = R^T`` and ``baseline = -R^T l_b`` (z-buffer, nearest wins).
    2. Field of view: along the baseline's dominant image axis (rows for a
       mostly horizontal baseline, columns otherwise), the span between the
       first and last splatted pixel. Holes inside it are disocclusions (the
       wide lens sees background the narrow one does not) and are filled with
       the farther of the two nearest splatted neighbours on that line (the
       background rule of :func:`dualdeblur.synth.fill_rows_background`).
    3. Outside the field of view (narrow-wide rigs: everything around the
       central part): the nearest measured value
       (``scipy.ndimage.distance_transform_edt``), then a Gaussian in inverse
       depth with ``sigma = max(1, 0.01 * hypot(Hw, Ww))`` pixels on the
       extrapolated pixels only (measured pixels are kept as they are).
    """
    near, far = _check_bounds(depth_bounds)
    _baseline_xy(rig)
    dn = np.asarray(depth_narrow, np.float64)
    if dn.shape != rig.narrow.shape:
        raise ValueError(
            f"depth_narrow is {dn.shape[1] if dn.ndim == 2 else '?'}x"
            f"{dn.shape[0] if dn.ndim else '?'} (shape {dn.shape}) but rig.narrow is "
            f"{rig.narrow.width}x{rig.narrow.height} (width x height)"
        )
    known = np.isfinite(dn)
    if np.any(dn[known] <= 0):
        raise ValueError("depth_narrow must be > 0 metres (NaN where unknown)")
    if not known.any():
        raise ValueError("depth_narrow has no finite value to map into the wide view")
    dn = np.where(known, np.clip(dn, near, far), np.inf)  # inf: splats nothing

    R = rig.lens_rotation("narrow")  # wide frame X = R^T (Y - l_b)
    z = splat_depth(
        dn,
        rig.narrow.K,
        rig.wide.K,
        rig.wide.shape,
        -R.T @ np.asarray(rig.baseline, np.float64),
        rotation=-rig.rotation,
    )
    hit = np.isfinite(z)
    if not hit.any():
        raise ValueError("no narrow depth sample lands in the wide view; check the rig")
    b = np.asarray(rig.baseline, np.float64)
    by_cols = abs(b[1]) > abs(b[0])
    if by_cols:
        z, hit = z.T, hit.T
    fov = _fov_intervals(hit)
    zf = _fill_background_along_rows(z, hit)
    measured = fov & np.isfinite(zf)
    if by_cols:
        zf, measured = zf.T, measured.T

    if not measured.all():
        _, idx = ndimage.distance_transform_edt(~measured, return_indices=True)
        inv = 1.0 / zf[idx[0], idx[1]]
        hw, ww = inv.shape
        sigma = max(1.0, 0.01 * math.hypot(hw, ww))
        smooth = cv2.GaussianBlur(inv.astype(np.float32), (0, 0), sigma).astype(np.float64)
        inv = np.where(measured, inv, smooth)
        zf = 1.0 / inv
    out = np.clip(zf, near, far).astype(np.float32)
    return out, measured
