"""Consistency of a blurred pair with its rig, checked before the long work.

:func:`check_pair` looks for the mistakes that otherwise give silent garbage
(a result at exit 0 that is worse than the input, or a depth map pinned at a
bound): a baseline of the wrong sign, the two photos swapped, exposure windows
that cannot be one dual-lens shot, and images with nothing to estimate from.
Each finding names the rig field or image to fix. :func:`dualdeblur.pipeline.deblur`
runs it first and raises :class:`ConsistencyError` (a ``ValueError``) on any.

The image tests run on the blurred pair at a reduced size (the longer side
:data:`CHECK_SIDE_PX`), in about 50 ms:

- **Texture.** The grey image's standard deviation below
  :data:`MIN_TEXTURE_STD` (0.01 of full range: about 2.5 grey levels of 255):
  a constant, black or white image.
- **Which image is which.** With unequal focal lengths, the narrow image must
  match the wide image mapped into the narrow's geometry
  (:func:`dualdeblur.solve.depth.warp_wide_to_narrow`) better than the swapped
  pair does: normalised cross-correlation of the two, smoothed by a Gaussian of
  :data:`MATCH_SIGMA` of the longer side so that the disparity and the two
  blurs do not count; swapped wins by :data:`SWAP_MARGIN`: refused.
- **Baseline sign.** The optical flow's disparity along the baseline
  (:func:`dualdeblur.solve.depth.disparity_from_flow`) must be positive for a
  point in front of the cameras. Of the pixels whose disparity is at least
  :data:`SIGN_MIN_PX` in size, more than :data:`SIGN_SHARE` negative, with a
  median below ``-SIGN_MIN_PX``: the baseline points the wrong way.

Exposure windows (rig only): each at most :data:`MAX_EXPOSURE_S` long (a
hand-held shot; DL-BMD models hand shake), and the two must overlap (the
lenses shoot at once; the dual-lens prior couples their motion).

The thresholds were checked for false alarms on every capture of the
benchmark (docs/benchmarks.md "Consistency checks").
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import cv2
import numpy as np

from ..camera import LENSES, Rig
from ..colour import grey
from ..solve.depth import disparity_from_flow, flow_dis, warp_wide_to_narrow
from .settings import Settings

__all__ = [
    "CHECK_SIDE_PX",
    "MAX_BLUR_SHARE",
    "MAX_START_POSES_PER_AXIS",
    "MIN_LEVEL_SIDE_PX",
    "MATCH_SIGMA",
    "MAX_EXPOSURE_S",
    "MIN_TEXTURE_STD",
    "SIGN_MIN_PX",
    "SIGN_SHARE",
    "SWAP_MARGIN",
    "ConsistencyError",
    "check_limits",
    "check_pair",
    "smoothed_correlation",
]

#: Longest exposure window (seconds) of a hand-held shot.
MAX_EXPOSURE_S = 1.0
#: Smallest standard deviation of a grey image (range [0, 1]) with texture.
MIN_TEXTURE_STD = 0.01
#: Longer side (pixels) of the images the image tests run on.
CHECK_SIDE_PX = 256
#: Gaussian of the swap test, as a share of the longer side.
MATCH_SIGMA = 0.02
#: The swapped pair must correlate better by this much to be called swapped.
SWAP_MARGIN = 0.1
#: Disparities (pixels at the checks' size) smaller than this are not counted.
SIGN_MIN_PX = 0.5
#: Share of negative disparities that calls the baseline's sign wrong.
SIGN_SHARE = 0.8


#: Fewest pixels on each side of both images at the pyramid's coarsest level (the
#: MDF step leaves out 4 pixels at each border; the depth step matches windows).
MIN_LEVEL_SIDE_PX = 12
#: The largest blur (``max_blur_px``) is at most this share of the longer side of
#: the image of the lens it is measured on (the one with the longer focal length).
MAX_BLUR_SHARE = 0.25
#: The blind loop starts at the coarsest level from every pose of the grid: at most
#: this many per axis (pan and tilt), which bounds its memory and time.
MAX_START_POSES_PER_AXIS = 81

#: The names :func:`check_limits` gives the settings by default.
_SETTING_NAMES = {"n_scales": "n_scales", "max_blur_px": "max_blur_px"}


class ConsistencyError(ValueError):
    """The pair and its rig contradict each other (the message says what to fix)."""


def _windows(rig: Rig) -> list[str]:
    out = []
    for k in ("narrow", "wide"):
        t0, t1 = rig.lens(k).exposure
        if t1 - t0 > MAX_EXPOSURE_S:
            out.append(
                f"{k}.exposure [{t0:g}, {t1:g}] s is {t1 - t0:g} s long, more than the "
                f"{MAX_EXPOSURE_S:g} s of a hand-held shot; give the window in seconds"
            )
    (a0, a1), (b0, b1) = rig.narrow.exposure, rig.wide.exposure
    if min(a1, b1) <= max(a0, b0):
        out.append(
            f"narrow.exposure [{a0:g}, {a1:g}] s and wide.exposure [{b0:g}, {b1:g}] s do not "
            "overlap: the two lenses must shoot at once; check the windows' start times"
        )
    return out


def _small(img: np.ndarray, k: float) -> np.ndarray:
    g = grey(np.asarray(img, np.float32))
    if k >= 1.0:
        return g
    h, w = g.shape
    size = (max(1, round(w * k)), max(1, round(h * k)))
    return cv2.resize(g, size, interpolation=cv2.INTER_AREA)


def smoothed_correlation(a: np.ndarray, b: np.ndarray, sigma: float) -> float:
    """Normalised cross-correlation of two grey images after a Gaussian of ``sigma`` px.

    Parameters
    ----------
    a, b : (H, W) float ndarray
        Images of one size.
    sigma : float, pixels
        The Gaussian's standard deviation; ``2 sigma`` pixels at each border
        (replicated by the blur) are left out.

    Returns
    -------
    float in [-1, 1]
        0 when either image is constant there.
    """
    a = cv2.GaussianBlur(a, (0, 0), sigma)
    b = cv2.GaussianBlur(b, (0, 0), sigma)
    m = max(1, int(math.ceil(2 * sigma)))  # the borders replicate: leave them out
    a, b = a[m:-m, m:-m], b[m:-m, m:-m]
    a, b = a - a.mean(), b - b.mean()
    den = float(np.sqrt((a * a).sum() * (b * b).sum()))
    return float((a * b).sum() / den) if den > 0 else 0.0


def check_pair(narrow, wide, rig: Rig) -> list[str]:
    """What contradicts the rig in a blurred pair (module docstring).

    Parameters
    ----------
    narrow : (Hn, Wn) or (Hn, Wn, 3) float ndarray, [0, 1]
        The narrow lens's blurred image, of size ``rig.narrow.shape``.
    wide : (Hw, Ww) or (Hw, Ww, 3) float ndarray, [0, 1]
        The wide lens's blurred image, of size ``rig.wide.shape``.
    rig : Rig

    Returns
    -------
    list of str
        One line per finding, naming the field or image to fix; empty when the
        pair is consistent. The image tests that need a baseline are skipped
        without one.
    """
    found = _windows(rig)
    k = CHECK_SIDE_PX / max(rig.narrow.shape)
    small_rig = rig.scaled(k) if k < 1.0 else rig
    images = {"narrow": _small(narrow, k), "wide": _small(wide, k)}
    flat = [n for n, img in images.items() if float(img.std()) < MIN_TEXTURE_STD]
    for name in flat:
        spread = 255 * float(images[name].std())
        found.append(
            f"the {name} image has no texture (grey-level spread {spread:.2g} of 255): "
            "nothing to estimate depth or blur from"
        )
    if flat:
        return found
    n_img, w_img = images["narrow"], images["wide"]
    if n_img.shape != small_rig.narrow.shape or w_img.shape != small_rig.wide.shape:
        return found  # a rounding of the reduced sizes: leave the image tests out
    sigma = MATCH_SIGMA * max(n_img.shape)
    ratio = rig.narrow.focal_px / rig.wide.focal_px
    if abs(math.log(ratio)) > math.log(1.2) and n_img.shape == w_img.shape:
        as_given = smoothed_correlation(n_img, warp_wide_to_narrow(w_img, small_rig), sigma)
        swapped = smoothed_correlation(w_img, warp_wide_to_narrow(n_img, small_rig), sigma)
        if swapped > as_given + SWAP_MARGIN:
            longer = "narrow" if ratio > 1 else "wide"
            return [
                *found,
                f"the narrow and wide images look swapped (the {longer} lens has the longer "
                f"focal length in the rig, but the other image matches it better: correlation "
                f"{swapped:.2f} against {as_given:.2f}); pass the tele photo as narrow",
            ]
    b = np.asarray(rig.baseline, np.float64)[:2]
    if float(np.hypot(*b)) > 0:
        flow = flow_dis(n_img, warp_wide_to_narrow(w_img, small_rig))
        d = disparity_from_flow(flow, b)
        d = d[np.isfinite(d) & (np.abs(d) >= SIGN_MIN_PX)]
        if d.size >= 0.05 * n_img.size:
            negative = float(np.mean(d < 0))
            if negative > SIGN_SHARE and float(np.median(d)) < -SIGN_MIN_PX:
                shown = (np.round(rig.baseline, 6) + 0.0).tolist()  # no "-0.0"
                found.append(
                    f"the disparities have the wrong sign for baseline {shown} m "
                    f"({100 * negative:.0f} % of the "
                    "measured pixels point away from it): flip the sign of the rig's baseline "
                    "(a wide-frame point X is at X + baseline in the narrow frame)"
                )
    return found


def _level_size(lens, scale: float) -> tuple[int, int]:
    s = lens.scaled(scale)
    return s.width, s.height


def check_limits(rig: Rig, settings: Settings, *, names: Mapping[str, str] | None = None) -> None:
    """Refuse settings whose work the images cannot hold, before any work.

    Parameters
    ----------
    rig : Rig
        The rig of the pair (its image sizes).
    settings : Settings
    names : mapping, optional
        How the messages name ``n_scales`` and ``max_blur_px`` (the CLI's
        ``--scales``, ``--max-blur-px``); default those names.

    Raises
    ------
    ValueError
        An image smaller than :data:`MIN_LEVEL_SIDE_PX` on a side; more scales than
        keep the coarsest level at least that size; or a ``max_blur_px`` over
        :data:`MAX_BLUR_SHARE` of the longer image side, or one the coarsest level
        would start from with more than :data:`MAX_START_POSES_PER_AXIS` poses per
        axis. Each message gives the allowed range.

    Notes
    -----
    The level of scale ``s`` has the size :meth:`dualdeblur.camera.Lens.scaled`
    gives; the pose grid of level ``s`` spans ``2 ceil(max_blur_px s) + 1`` poses
    per axis (:func:`dualdeblur.poses.pose_grid`).
    """
    names = {**_SETTING_NAMES, **(names or {})}
    n_opt, blur_opt = names["n_scales"], names["max_blur_px"]
    m = MIN_LEVEL_SIDE_PX
    for k in LENSES:
        lens = rig.lens(k)
        if min(lens.width, lens.height) < m:
            raise ValueError(
                f"the {k} image is {lens.width}x{lens.height} pixels; dualdeblur needs images "
                f"of at least {m}x{m} pixels"
            )
    coarsest = settings.scales()[0]

    def fits(scale: float) -> bool:
        return all(min(_level_size(rig.lens(k), scale)) >= m for k in LENSES)

    if not fits(coarsest):
        most = 1
        while most < settings.n_scales and fits(settings.scale_factor**most):
            most += 1
        k = min(LENSES, key=lambda k: min(_level_size(rig.lens(k), coarsest)))
        w, h = _level_size(rig.lens(k), coarsest)
        lens = rig.lens(k)
        side = math.ceil((m - 0.5) / coarsest)
        raise ValueError(
            f"{n_opt} {settings.n_scales}: the coarsest level of the {lens.width}x{lens.height} "
            f"{k} image would be {w}x{h} pixels, and each level needs at least {m} pixels a "
            f"side; give {n_opt} 1 to {most} for these images (for {settings.n_scales} scales "
            f"the images need at least {side} pixels a side)"
        )
    which = "narrow" if rig.narrow.focal_px >= rig.wide.focal_px else "wide"
    longer = rig.lens(which)
    by_size = MAX_BLUR_SHARE * max(longer.width, longer.height)
    by_poses = ((MAX_START_POSES_PER_AXIS - 1) // 2) / coarsest
    blur = settings.max_blur_px
    if blur > by_size + 1e-9:
        raise ValueError(
            f"{blur_opt} {blur:g} is more than {MAX_BLUR_SHARE:g} x the longer side of the "
            f"{longer.width}x{longer.height} {which} image: give {blur_opt} up to "
            f"{math.floor(by_size * 10) / 10:g}"
        )
    if blur > by_poses + 1e-9:
        n = 2 * math.ceil(blur * coarsest - 1e-9) + 1
        p = MAX_START_POSES_PER_AXIS
        raise ValueError(
            f"{blur_opt} {blur:g} needs {n}x{n} poses at the coarsest of {settings.n_scales} "
            f"scales, more than the {p}x{p} it may start from: give {blur_opt} up to "
            f"{math.floor(by_poses * 10) / 10:g}, or more {n_opt} for a larger blur"
        )
