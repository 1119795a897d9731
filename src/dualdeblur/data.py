"""Bundled scenes (sharp image + depth) and depth utilities.

Nothing is downloaded at run time: every scene is built from images that
scikit-image ships inside its wheel (``skimage/data/*.png``, ``*.jpg``,
``motorcycle_disp.npz``). See ``docs/scenes.md`` for what each scene is, how
its depth was obtained and why its depth range was chosen. Image and depth
files are read and written by :mod:`dualdeblur.io`.

Conventions
-----------
Images are float32 in [0, 1], ``(H, W, 3)`` **RGB**. Depth is float32
**metres** along the optical axis (z), ``(H, W)``, NaN where unknown.
Disparity is in pixels, positive, left image minus right image column
(Middlebury convention).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage
from skimage import data as skdata

from .io import check_positive_number

__all__ = [
    "DEFAULT_DEPTH_RANGE",
    "MOTORCYCLE_CALIBRATION",
    "SCENES",
    "Scene",
    "depth_from_disparity",
    "fill_depth",
    "load_scene",
    "rescale_depth",
]

#: Names of the bundled scenes, in the order ``load_scene`` documents them.
SCENES: tuple[str, ...] = ("motorcycle", "layers-coffee", "layers-astronaut")

#: Depth range ``(near_m, far_m)`` of each scene as loaded by default (metres).
#: For "motorcycle" it is a choice (close range, so that the depth-dependent
#: part of the blur is visible); for the layered scenes it is the range the
#: layers are built with.
DEFAULT_DEPTH_RANGE: dict[str, tuple[float, float]] = {
    "motorcycle": (0.4, 1.6),
    "layers-coffee": (0.45, 2.4),
    "layers-astronaut": (0.5, 3.0),
}

#: Calibration of the down-sampled Middlebury 2014 "Motorcycle" pair shipped by
#: scikit-image, from the docstring of ``skimage.data.stereo_motorcycle``.
MOTORCYCLE_CALIBRATION: dict[str, float] = {
    "focal_px": 994.978,
    "principal_point_x_px": 311.193,
    "principal_point_y_px": 254.877,
    "doffs_px": 31.086,
    "baseline_m": 0.193001,
}

#: Size ``(H, W)`` of the layered scenes (pixels), the order of the
#: motorcycle's 500 x 741.
LAYERED_SHAPE: tuple[int, int] = (500, 740)


@dataclass(frozen=True)
class Scene:
    """A sharp image with a depth map, the input of the capture simulator.

    Attributes
    ----------
    name : str
        One of `SCENES`.
    image : (H, W, 3) float32 ndarray
        Sharp RGB image in [0, 1].
    depth : (H, W) float32 ndarray, metres
        Depth along the optical axis, finite and > 0 everywhere (unknown
        pixels filled by `fill_depth`).
    valid : (H, W) bool ndarray
        True where the depth is measured or known by construction, False
        where it was filled.
    description : str
        One paragraph: what the scene is and where its depth comes from.
    """

    name: str
    image: np.ndarray
    depth: np.ndarray
    valid: np.ndarray
    description: str

    def __post_init__(self) -> None:
        img, depth, valid = self.image, self.depth, self.valid
        if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.float32:
            raise ValueError(
                f"Scene {self.name!r}: image must be (H, W, 3) float32, got "
                f"{img.shape} {img.dtype}; convert with read_image or "
                "np.asarray(..., np.float32)"
            )
        hw = img.shape[:2]
        if depth.shape != hw or depth.dtype != np.float32:
            raise ValueError(
                f"Scene {self.name!r}: depth must be {hw} float32 metres, got "
                f"{depth.shape} {depth.dtype}"
            )
        if valid.shape != hw or valid.dtype != np.bool_:
            raise ValueError(
                f"Scene {self.name!r}: valid must be a {hw} bool mask, got "
                f"{valid.shape} {valid.dtype}"
            )
        if not (np.all(np.isfinite(depth)) and np.all(depth > 0)):
            raise ValueError(
                f"Scene {self.name!r}: depth must be finite and > 0 everywhere; "
                "fill unknown pixels with fill_depth first"
            )

    @property
    def shape(self) -> tuple[int, int]:
        """``(H, W)`` of the image and depth (pixels)."""
        return self.depth.shape  # type: ignore[return-value]


# --------------------------------------------------------------------------
# Depth utilities
# --------------------------------------------------------------------------


def _check_range(near: float, far: float, what: str = "depth range") -> tuple[float, float]:
    try:
        near_f, far_f = float(near), float(far)
    except (TypeError, ValueError):
        raise ValueError(
            f"{what} must be two numbers (near_m, far_m), got {near!r}, {far!r}"
        ) from None
    if not (math.isfinite(near_f) and math.isfinite(far_f)):
        raise ValueError(f"{what} must be finite, got near={near_f}, far={far_f}")
    if near_f <= 0:
        raise ValueError(f"{what}: near must be > 0 metres, got near={near_f}")
    if far_f <= near_f:
        raise ValueError(
            f"{what}: far must be > near, got near={near_f}, far={far_f}; "
            "pass (near_m, far_m) with near < far"
        )
    return near_f, far_f


def _as_depth_array(depth: np.ndarray, name: str = "depth") -> np.ndarray:
    arr = np.asarray(depth)
    if arr.ndim != 2:
        raise ValueError(f"{name} must be a 2-D (H, W) array, got shape {arr.shape}")
    if not np.issubdtype(arr.dtype, np.number) or np.iscomplexobj(arr):
        raise ValueError(f"{name} must be a real numeric array, got dtype {arr.dtype}")
    return arr.astype(np.float64)


def depth_from_disparity(
    disparity: np.ndarray, focal_px: float, baseline_m: float, doffs_px: float
) -> np.ndarray:
    """Depth from a rectified stereo disparity map (Middlebury convention).

    Parameters
    ----------
    disparity : (H, W) array_like, pixels
        Left-minus-right column offset. Non-finite or <= 0 means unknown.
    focal_px : float
        Focal length of the rectified pair (pixels), > 0.
    baseline_m : float
        Distance between the two optical centres (metres), > 0.
    doffs_px : float
        Difference of the principal points' x coordinates, right minus left
        (pixels); 0 for a pair rectified to a common principal point.

    Returns
    -------
    depth : (H, W) float32 ndarray, metres
        ``Z = focal_px * baseline_m / (disparity + doffs_px)``; NaN where the
        disparity is unknown or where ``disparity + doffs_px <= 0``.
    """
    d = _as_depth_array(disparity, "disparity")
    f = check_positive_number(focal_px, "focal_px")
    b = check_positive_number(baseline_m, "baseline_m")
    try:
        doffs = float(doffs_px)
    except (TypeError, ValueError):
        raise ValueError(f"doffs_px must be a number of pixels, got {doffs_px!r}") from None
    if not math.isfinite(doffs):
        raise ValueError(f"doffs_px must be finite, got {doffs}")
    with np.errstate(invalid="ignore", divide="ignore"):
        denom = d + doffs
        known = np.isfinite(d) & (d > 0) & (denom > 0)
        z = np.where(known, f * b / np.where(known, denom, 1.0), np.nan)
    return z.astype(np.float32)


def rescale_depth(depth: np.ndarray, near: float, far: float) -> np.ndarray:
    """Map a depth map onto ``[near, far]`` by an affine map of inverse depth.

    Parameters
    ----------
    depth : (H, W) array_like, metres
        Depth, > 0 where finite; NaN (or any non-finite value) is unknown.
    near, far : float
        Target range (metres), ``0 < near < far``.

    Returns
    -------
    depth : (H, W) float32 ndarray, metres
        The nearest known pixel lands exactly on `near`, the farthest on
        `far`; order is preserved; unknown pixels stay NaN.

    Notes
    -----
    With ``u = 1 / Z``, ``u' = 1/far + (u - u_min) (1/near - 1/far) /
    (u_max - u_min)``. Since inverse depth is proportional to
    ``disparity + doffs`` for a stereo rig, an affine map of it is the depth
    the same disparities would give on another rig (other baseline and
    principal-point offset): the scene's structure (planes stay planes,
    occlusion order) is kept, only its scale and relief change.
    """
    near_f, far_f = _check_range(near, far)
    z = _as_depth_array(depth)
    known = np.isfinite(z)
    if not known.any():
        raise ValueError("rescale_depth: depth has no finite pixel to rescale")
    if np.any(z[known] <= 0):
        raise ValueError(
            f"rescale_depth: known depth must be > 0 metres, got min {z[known].min():g}"
        )
    inv = np.where(known, 1.0 / np.where(known, z, 1.0), np.nan)
    u_min, u_max = float(inv[known].min()), float(inv[known].max())
    if not u_max > u_min:
        raise ValueError(
            f"rescale_depth: depth is constant ({1.0 / u_min:g} m), cannot span "
            f"[{near_f:g}, {far_f:g}]; rescale a map with more than one depth"
        )
    inv_near, inv_far = 1.0 / near_f, 1.0 / far_f
    inv_new = inv_far + (inv - u_min) * ((inv_near - inv_far) / (u_max - u_min))
    with np.errstate(invalid="ignore"):
        out = np.clip(1.0 / inv_new, near_f, far_f)
    out[~known] = np.nan
    return out.astype(np.float32)


def _nearest_along_rows(known: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Value of the nearest known pixel to the left on each row (NaN if none).

    Returns ``(value, found)`` for every pixel; a known pixel is its own
    neighbour.
    """
    h, w = known.shape
    cols = np.broadcast_to(np.arange(w), (h, w))
    idx = np.where(known, cols, -1)
    idx = np.maximum.accumulate(idx, axis=1)
    found = idx >= 0
    picked = np.take_along_axis(values, np.maximum(idx, 0), axis=1)
    return np.where(found, picked, np.nan), found


def fill_depth(depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fill unknown depth, preferring the background at occlusion holes.

    Parameters
    ----------
    depth : (H, W) array_like, metres
        Depth, > 0 where finite; non-finite pixels are unknown.

    Returns
    -------
    filled : (H, W) float32 ndarray, metres
        Known pixels unchanged; each unknown pixel takes the **farther** of the
        nearest known depths to its left and right on its row (only one side
        if the other has none); pixels of rows with no known depth take the
        value of the nearest pixel (2-D, Euclidean distance transform) of a
        row that has known depth, after that row was filled.
    valid : (H, W) bool ndarray
        True where `depth` was known.

    Notes
    -----
    Holes in stereo ground truth are mostly occlusions: pixels of the
    background hidden in the other view, next to a foreground edge. Taking the
    farther neighbour on the scan line (the epipolar line of a rectified pair)
    extends the background into them instead of fattening the foreground.
    """
    z = _as_depth_array(depth)
    valid = np.isfinite(z)
    if not valid.any():
        raise ValueError(
            "fill_depth: depth has no finite pixel; nothing to fill from "
            "(mark unknown pixels NaN, known ones with their depth in metres)"
        )
    if np.any(z[valid] <= 0):
        raise ValueError(f"fill_depth: known depth must be > 0 metres, got min {z[valid].min():g}")
    filled = z.copy()
    if not valid.all():
        left, has_left = _nearest_along_rows(valid, z)
        right, has_right = _nearest_along_rows(valid[:, ::-1], z[:, ::-1])
        right, has_right = right[:, ::-1], has_right[:, ::-1]
        both = has_left & has_right
        row_fill = np.where(both, np.fmax(left, right), np.where(has_left, left, right))
        hole = ~valid
        filled[hole] = row_fill[hole]
        has_row = has_left | has_right
        rest = ~has_row
        if rest.any():
            # Rows with no known pixel: nearest pixel (2-D) of a row that has.
            _, (iy, ix) = ndimage.distance_transform_edt(rest, return_indices=True)
            filled[rest] = filled[iy[rest], ix[rest]]
    return filled.astype(np.float32), valid


# --------------------------------------------------------------------------
# Scenes
# --------------------------------------------------------------------------


def _to_float(img: np.ndarray) -> np.ndarray:
    img = np.asarray(img)
    if img.ndim == 2:
        img = np.repeat(img[:, :, None], 3, axis=2)
    return (img[:, :, :3].astype(np.float32) / 255.0).astype(np.float32)


def _fit(img: np.ndarray, h: int, w: int) -> np.ndarray:
    """Centre-crop `img` to the aspect of ``(h, w)`` and resize it to it.

    Shrinking uses ``cv2.INTER_AREA``; enlarging (where a bundled image is
    smaller than the layer) uses ``cv2.INTER_CUBIC``, since INTER_AREA is
    nearest-neighbour-like when zooming.
    """
    ih, iw = img.shape[:2]
    if ih * w > iw * h:  # too tall
        ch = round(iw * h / w)
        top = (ih - ch) // 2
        img = img[top : top + ch]
    else:
        cw = round(ih * w / h)
        left = (iw - cw) // 2
        img = img[:, left : left + cw]
    shrink = img.shape[0] >= h and img.shape[1] >= w
    interp = cv2.INTER_AREA if shrink else cv2.INTER_CUBIC
    out = cv2.resize(img, (w, h), interpolation=interp)
    return np.clip(out, 0.0, 1.0).astype(np.float32)


def _mirror_tile(img: np.ndarray, h: int, w: int) -> np.ndarray:
    """Tile `img` with mirrored copies (no seams) and crop the top-left ``(h, w)``."""
    ih, iw = img.shape[:2]
    row = np.concatenate([img, img[:, ::-1]], axis=1)
    block = np.concatenate([row, row[::-1]], axis=0)
    reps = (-(-h // (2 * ih)), -(-w // (2 * iw))) + (1,) * (img.ndim - 2)
    return np.tile(block, reps)[:h, :w].copy()


def _plane_depth(h: int, w: int, z_start: float, z_end: float, axis: int) -> np.ndarray:
    """Depth of a plane seen by a pinhole camera, slanted along one image axis.

    Inverse depth is affine in the pixel coordinate (what a plane projects
    to), ``z_start`` at index 0 and ``z_end`` at the last index of `axis`
    (0 = rows, top to bottom; 1 = columns, left to right).
    """
    n = (h, w)[axis]
    t = np.linspace(0.0, 1.0, n)
    z = 1.0 / (1.0 / z_start + t * (1.0 / z_end - 1.0 / z_start))
    return np.broadcast_to(z[:, None] if axis == 0 else z[None, :], (h, w)).astype(np.float64)


def _disc_mask(h: int, w: int, cy: float, cx: float, r: float) -> np.ndarray:
    yy, xx = np.mgrid[0:h, 0:w]
    return (yy - cy) ** 2 + (xx - cx) ** 2 <= r**2


def _rounded_rect_mask(
    h: int, w: int, top: int, left: int, height: int, width: int, radius: float
) -> np.ndarray:
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    # Distance to the rectangle shrunk by `radius`, <= radius inside.
    y0, y1 = top + radius, top + height - 1 - radius
    x0, x1 = left + radius, left + width - 1 - radius
    dy = np.maximum(np.maximum(y0 - yy, yy - y1), 0.0)
    dx = np.maximum(np.maximum(x0 - xx, xx - x1), 0.0)
    return dx**2 + dy**2 <= radius**2


def _paste(canvas: np.ndarray, layer: np.ndarray, mask: np.ndarray, top: int, left: int) -> None:
    """Put `layer` (box at ``top, left``) onto `canvas` where `mask` is True."""
    lh, lw = layer.shape[:2]
    full = np.zeros(canvas.shape[:2] + layer.shape[2:], dtype=layer.dtype)
    full[top : top + lh, left : left + lw] = layer
    canvas[mask] = full[mask]


def _paste_card(canvas, picture, top: int, left: int, height: int, width: int, radius: float):
    """Put ``picture``, fitted to ``height x width``, on a rounded card at ``top, left``.

    Returns the card's (H, W) bool mask.
    """
    card = _rounded_rect_mask(*canvas.shape[:2], top, left, height, width, radius=radius)
    _paste(canvas, _fit(picture, height, width), card, top, left)
    return card


def _paste_disc(canvas, picture, cy: int, cx: int, r: int):
    """Put ``picture``, fitted to the disc's ``2 r + 1`` box, in a disc about ``(cx, cy)``.

    Returns the disc's (H, W) bool mask.
    """
    disc = _disc_mask(*canvas.shape[:2], cy, cx, r)
    _paste(canvas, _fit(picture, 2 * r + 1, 2 * r + 1), disc, cy - r, cx - r)
    return disc


def _motorcycle() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    left, _right, disp = skdata.stereo_motorcycle()
    cal = MOTORCYCLE_CALIBRATION
    depth = depth_from_disparity(disp, cal["focal_px"], cal["baseline_m"], cal["doffs_px"])
    return _to_float(left), depth.astype(np.float64), np.isfinite(depth)


def _layers_coffee() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    h, w = LAYERED_SHAPE
    # Far: immunohistochemistry slide, mirror-tiled, plane slanted left (far)
    # to right.
    image = _mirror_tile(_to_float(skdata.immunohistochemistry()), h, w)
    depth = _plane_depth(h, w, 2.4, 1.8, axis=1)
    # Mid: the cat on a rounded card at 0.9 m.
    top, left, ch, cw = 50, 70, 250, 350
    card = _paste_card(image, _to_float(skdata.chelsea()), top, left, ch, cw, radius=30)
    depth[card] = 0.9
    # Near: the espresso cup and saucer in a disc at 0.45 m.
    cy, cx, r = 320, 520, 150
    cup = _to_float(skdata.coffee())[10:390, 40:420]  # cup and saucer, square crop
    disc = _paste_disc(image, cup, cy, cx, r)
    depth[disc] = 0.45
    return image, depth, np.ones((h, w), dtype=bool)


def _layers_astronaut() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    h, w = LAYERED_SHAPE
    # Far: the wooden table of "coffee" as a floor-like plane, 3.0 m at the
    # top row to 1.6 m at the bottom row.
    image = _fit(_to_float(skdata.coffee()), h, w)
    depth = _plane_depth(h, w, 3.0, 1.6, axis=0)
    # Mid: the astronaut on a rounded card turned about the vertical axis,
    # 1.0 m at its left edge to 1.3 m at its right edge.
    top, left, ch, cw = 70, 330, 360, 330
    card = _paste_card(image, _to_float(skdata.astronaut()), top, left, ch, cw, radius=40)
    card_depth = np.zeros((h, w))
    card_depth[:, left : left + cw] = _plane_depth(h, cw, 1.0, 1.3, axis=1)
    depth[card] = card_depth[card]
    # Near: the cat's face in a disc at 0.5 m.
    cy, cx, r = 330, 190, 130
    face = _to_float(skdata.chelsea())[20:290, 110:380]
    disc = _paste_disc(image, face, cy, cx, r)
    depth[disc] = 0.5
    return image, depth, np.ones((h, w), dtype=bool)


_BUILDERS = {
    "motorcycle": _motorcycle,
    "layers-coffee": _layers_coffee,
    "layers-astronaut": _layers_astronaut,
}

_DESCRIPTIONS = {
    "motorcycle": (
        "Middlebury 2014 'Motorcycle' left view (500 x 741, down-sampled by 4, "
        "bundled with scikit-image). Depth from its ground-truth disparity with the "
        "published calibration (f = 994.978 px, baseline = 193.001 mm, doffs = "
        "31.086 px; about 2.1-5.0 m), holes filled with the farther row neighbour, "
        "then inverse depth mapped affinely onto the requested range (default "
        "0.4-1.6 m, a choice: the image is used as a texture at close range)."
    ),
    "layers-coffee": (
        "Synthetic 3-layer scene (500 x 740): mirror-tiled immunohistochemistry "
        "slide on a plane slanted from 2.4 m (left) to 1.8 m (right); the cat "
        "('chelsea') on a rounded card at 0.9 m; the espresso cup ('coffee') in a "
        "disc at 0.45 m. Depth exact by construction, hard occlusion edges."
    ),
    "layers-astronaut": (
        "Synthetic 3-layer scene (500 x 740): the wooden table of 'coffee' on a "
        "floor-like plane from 3.0 m (top) to 1.6 m (bottom); the astronaut on a "
        "rounded card turned about the vertical axis, 1.0 m (left edge) to 1.3 m "
        "(right edge); the cat's face in a disc at 0.5 m. Depth exact by "
        "construction, hard occlusion edges."
    ),
}


def load_scene(name: str, *, depth_range: tuple[float, float] | None = None) -> Scene:
    """Load a bundled scene (no download).

    Parameters
    ----------
    name : str
        One of `SCENES`: ``"motorcycle"`` (Middlebury 2014, measured depth),
        ``"layers-coffee"``, ``"layers-astronaut"`` (synthetic layers, exact
        depth).
    depth_range : (near_m, far_m), optional
        Map the depth onto this range with `rescale_depth` (affine in inverse
        depth, structure kept). Default: ``DEFAULT_DEPTH_RANGE[name]``, which
        for the layered scenes is their built-in depth (left unchanged).

    Returns
    -------
    scene : Scene
        ``image`` (H, W, 3) float32 RGB in [0, 1]; ``depth`` (H, W) float32
        metres, finite, within the range; ``valid`` (H, W) bool.

    Raises
    ------
    ValueError
        Unknown `name` (the message lists the valid ones) or a bad
        `depth_range` (``near <= 0``, ``far <= near``, non-finite).
    """
    if name not in _BUILDERS:
        raise ValueError(f"Unknown scene {name!r}; expected one of {', '.join(SCENES)}")
    if depth_range is not None:
        try:
            near, far = depth_range
        except (TypeError, ValueError):
            raise ValueError(
                f"depth_range must be a pair (near_m, far_m), got {depth_range!r}"
            ) from None
        near, far = _check_range(near, far, "depth_range")
    image, depth, valid = _BUILDERS[name]()
    if depth_range is not None or name == "motorcycle":
        near, far = (near, far) if depth_range is not None else DEFAULT_DEPTH_RANGE[name]
        depth = rescale_depth(depth, near, far)
    depth, _ = fill_depth(depth)
    return Scene(
        name=name,
        image=np.ascontiguousarray(image, dtype=np.float32),
        depth=np.ascontiguousarray(depth, dtype=np.float32),
        valid=np.ascontiguousarray(valid, dtype=bool),
        description=_DESCRIPTIONS[name],
    )
