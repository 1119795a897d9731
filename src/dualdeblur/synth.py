"""Simulated dual-lens captures with ground truth.

From one sharp image and its depth map (the *source*, which covers the field
of view of a 26 mm-equivalent lens), render the sharp narrow and wide views of
a rig, blur each with the camera shake over its own exposure window, add noise
and keep the truth beside.

Rendering a view (:func:`render_view`)
-------------------------------------
1. If the view's focal length is below the source's, the source is first
   area-downsampled to the view's focal length (no aliasing); a view whose
   focal length would exceed the source's is refused: the narrow view is the
   central part at its own focal length and never upsamples the source.
2. The source depth is forward-splatted into the view (each source pixel to
   the 2x2 pixels around where Eq. 4 with ``R = I`` puts it, z-buffer keeps
   the nearest); holes left by disocclusion are filled on each row with the
   farther (background) neighbour.
3. Colour is backward-warped from the source with that depth (bilinear).
   Pixels whose source point is nearer than their own depth are disoccluded
   (the source does not see them): they are inpainted (``cv2.inpaint``,
   Telea) and flagged in ``truth/masks.npz``.

Blur: the trajectory samples inside each lens's exposure window are used as
poses (continuous motion, not snapped to a grid), weighted by time
(:meth:`dualdeblur.trajectory.Trajectory.poses_in`). The ground-truth MDF is
the same motion splatted onto the pose grid of :func:`dualdeblur.poses.pose_grid`.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from ._version import __version__
from .blur import LensBlur
from .camera import LENSES, Lens, Rig, read_rig, write_rig
from .geometry import rotation_matrices, splat_depth
from .io import output_folder, read_image, write_image
from .metrics import psnr
from .poses import pose_grid
from .trajectory import Trajectory, mdf_from_trajectory, scale_to_blur, shake_trajectory

__all__ = [
    "CONFIGS",
    "DEFAULT_BASELINE",
    "DEFAULT_COR",
    "Capture",
    "Truth",
    "make_rig",
    "psnr",
    "read_capture",
    "fill_rows_background",
    "render_view",
    "simulate",
    "check_source",
    "read_truth",
    "unconstrained_setup",
    "write_capture",
    "write_truth",
]

#: Table S1's configurations: (narrow, wide) 35 mm-equivalent focal lengths, mm.
CONFIGS = {
    "narrow-narrow": (52.0, 52.0),
    "narrow-wide": (52.0, 26.0),
    "wide-wide": (26.0, 26.0),
}
#: Focal length the source image is taken to have (35 mm-equivalent, mm): the
#: source covers the field of view of the wide lens of Table S1.
SOURCE_FOCAL_MM35 = 26.0
#: Default baseline (m): narrow lens 1.5 cm beside the wide one, as on phones.
DEFAULT_BASELINE = (0.015, 0.0, 0.0)
#: Default centre of rotation (m, wide frame): a hand-held phone turns about
#: the wrist and forearm, below and behind the lenses (10 cm down, 20 cm back).
#: Inside the +-30 cm cube of the paper's unconstrained protocol.
DEFAULT_COR = (0.0, 0.10, -0.20)
#: Default exposure window (s) of both lenses.
DEFAULT_EXPOSURE = (0.0, 0.05)
#: Half-width of the unconstrained protocol's COR cube, metres (thesis §5.5.2: +-30 cm).
UNCONSTRAINED_COR_HALF_WIDTH = 0.30
#: Default largest blur on the narrow lens (pixels).
DEFAULT_BLUR_PX = 15.0
#: Default noise standard deviation, grey levels of 255.
DEFAULT_NOISE = 1.0


# ----------------------------------------------------------------------- rig
def make_rig(
    config: str,
    size: tuple[int, int],
    *,
    baseline=DEFAULT_BASELINE,
    cor=DEFAULT_COR,
    exposure_narrow=DEFAULT_EXPOSURE,
    exposure_wide=DEFAULT_EXPOSURE,
    rotation=None,
) -> Rig:
    """A rig of one of Table S1's configurations.

    Parameters
    ----------
    config : {"narrow-narrow", "narrow-wide", "wide-wide"}
    size : (width, height), pixels
        Image size of both lenses (phones' lenses have equal pixel counts).
    baseline, cor : (3,) metres
    exposure_narrow, exposure_wide : (start, end) seconds
    rotation : (3,) radians, optional
        The lenses' relative rotation (:attr:`dualdeblur.camera.Rig.rotation`);
        default parallel lenses.
    """
    if config not in CONFIGS:
        raise ValueError(f"config must be one of {', '.join(CONFIGS)}, got {config!r}")
    fn, fw = CONFIGS[config]
    w, h = size
    narrow = Lens.from_mm35(w, h, fn, exposure=tuple(exposure_narrow), name="narrow")
    wide = Lens.from_mm35(w, h, fw, exposure=tuple(exposure_wide), name="wide")
    rot = np.zeros(3) if rotation is None else np.asarray(rotation, float)
    return Rig(
        narrow,
        wide,
        baseline=np.asarray(baseline, float),
        cor=np.asarray(cor, float),
        rotation=rot,
    )


def unconstrained_setup(rng, exposure_time: float = DEFAULT_EXPOSURE[1]):
    """Draw the paper's unconstrained protocol (thesis §5.5.2).

    Exposure overlap drawn uniformly from 10-100 % and the COR uniformly in a
    +-30 cm cube. The wide exposure length is drawn in [0.5, 2] times the
    narrow one; the overlap is measured as a fraction of the shorter window.

    Returns
    -------
    exposure_narrow, exposure_wide : (start, end) seconds
    cor : (3,) metres
    overlap : float in [0.1, 1]
    """
    rng = np.random.default_rng(rng)
    tn = float(exposure_time)
    tw = tn * float(rng.uniform(0.5, 2.0))
    overlap = float(rng.uniform(0.1, 1.0))
    inter = overlap * min(tn, tw)
    # the wide window starts after the narrow one, or before it (equally likely)
    if rng.random() < 0.5:
        ws = tn - inter
        en, ew = (0.0, tn), (ws, ws + tw)
    else:
        ns = tw - inter
        en, ew = (ns, ns + tn), (0.0, tw)
    cor = rng.uniform(-UNCONSTRAINED_COR_HALF_WIDTH, UNCONSTRAINED_COR_HALF_WIDTH, 3)
    return en, ew, cor, overlap


# ----------------------------------------------------------------------- rendering
def fill_rows_background(z: np.ndarray) -> np.ndarray:
    """Fill ``inf`` entries of each row with the farther of the nearest finite neighbours.

    For a horizontal baseline, holes left by forward splatting are
    disocclusions, which show the background: the farther neighbour.
    """
    h, w = z.shape
    good = np.isfinite(z)
    if good.all():
        return z
    if not good.any():
        raise ValueError("no depth sample landed in the view")
    cols = np.arange(w)[None, :].repeat(h, 0)
    left = np.where(good, cols, -1)
    np.maximum.accumulate(left, axis=1, out=left)
    right = np.where(good, cols, w)
    right = np.minimum.accumulate(right[:, ::-1], axis=1)[:, ::-1]
    rows = np.arange(h)[:, None].repeat(w, 1)
    zl = np.where(left >= 0, z[rows, np.clip(left, 0, w - 1)], -np.inf)
    zr = np.where(right < w, z[rows, np.clip(right, 0, w - 1)], -np.inf)
    far = np.maximum(zl, zr)
    out = np.where(good, z, far)
    # rows with no finite sample at all: take the column-wise background
    bad = ~np.isfinite(out)
    if bad.any():
        fill = np.nanmax(np.where(np.isfinite(out), out, np.nan))
        out[bad] = fill
    return out


def render_view(image, depth, K_source, lens: Lens, baseline=(0.0, 0.0, 0.0), *, rotation=None):
    """Render the sharp view of a lens from a source image and depth.

    Parameters
    ----------
    image : (Hs, Ws, 3) or (Hs, Ws) float32, [0, 1]
        Source image (reference frame, ``R = I``).
    depth : (Hs, Ws) float32, metres
        Source depth (> 0, finite).
    K_source : (3, 3) array_like
        Source intrinsics (pixels).
    lens : Lens
        The view to render.
    baseline : (3,) metres
        ``l_b`` of the view: a source point ``X`` is at ``R X + baseline``.
    rotation : (3,) radians, optional
        ``R`` of the view as a rotation vector (:attr:`dualdeblur.camera.Rig.rotation`);
        ``None``: parallel to the source.

    Returns
    -------
    view : (H, W[, 3]) float32
    view_depth : (H, W) float32, metres (the view's own z)
    disoccluded : (H, W) bool
        Pixels the source does not see (inpainted) or that fall outside it.

    Notes
    -----
    The view's depth is the source depth splatted forward
    (:func:`dualdeblur.geometry.splat_depth`, disocclusions filled with the
    background); each view pixel ``y`` of depth ``Z`` then reads the source
    at ``pi(K_s R^T K_v^-1 (y - K_v b / Z))`` (bilinear), the point
    ``R^T (Z K_v^-1 y - b)``.
    """
    img = np.asarray(image, np.float32)
    dep = np.asarray(depth, np.float32)
    K_s = np.asarray(K_source, np.float64)
    b = np.asarray(baseline, np.float64).reshape(3)
    f_s = K_s[0, 0]
    if lens.focal_px > f_s * (1 + 1e-6):
        raise ValueError(
            f"the {lens.name} view ({lens.focal_px:.1f} px focal) would upsample the source "
            f"({f_s:.1f} px focal): use a smaller view size or a larger source image"
        )
    ratio = lens.focal_px / f_s
    if ratio < 0.999:
        hs, ws = dep.shape
        w2, h2 = max(1, round(ws * ratio)), max(1, round(hs * ratio))
        sx, sy = w2 / ws, h2 / hs
        img = cv2.resize(img, (w2, h2), interpolation=cv2.INTER_AREA).reshape(
            (h2, w2) + img.shape[2:]
        )
        dep = cv2.resize(dep, (w2, h2), interpolation=cv2.INTER_NEAREST)
        K_s = np.array(
            [
                [K_s[0, 0] * sx, 0, (K_s[0, 2] + 0.5) * sx - 0.5],
                [0, K_s[1, 1] * sy, (K_s[1, 2] + 0.5) * sy - 0.5],
                [0, 0, 1.0],
            ]
        )
    hs, ws = dep.shape
    h, w = lens.shape
    K_v = lens.K
    rotated = rotation is not None and np.any(rotation)
    R = rotation_matrices(rotation) if rotated else np.eye(3)
    # 1) forward-splat depth with a z-buffer, fill disocclusions with background
    zv = fill_rows_background(
        splat_depth(dep, K_s, K_v, (h, w), b, rotation=rotation if rotated else None)
    )
    # 2) backward-warp colour with the view depth: view pixel -> source pixel
    Hinv = K_s @ R.T @ np.linalg.inv(K_v)
    yv, xv = np.mgrid[0:h, 0:w].astype(np.float64)
    xq = xv - K_v[0, 0] * b[0] / zv
    yq = yv - K_v[1, 1] * b[1] / zv
    hz = Hinv[2, 0] * xq + Hinv[2, 1] * yq + Hinv[2, 2]
    mx = ((Hinv[0, 0] * xq + Hinv[0, 1] * yq + Hinv[0, 2]) / hz).astype(np.float32)
    my = ((Hinv[1, 0] * xq + Hinv[1, 1] * yq + Hinv[1, 2]) / hz).astype(np.float32)
    view = cv2.remap(img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    view = view.reshape((h, w) + img.shape[2:])
    if rotated:  # the source frame's z of the point seen, for the visibility test
        zv_src = zv * hz
    else:
        zv_src = zv
    # 3) visibility: the source point must not be nearer than the view's depth
    zsrc = cv2.remap(dep, mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE)
    outside = (mx < -0.5) | (mx > ws - 0.5) | (my < -0.5) | (my > hs - 0.5)
    hidden = zsrc < zv_src * (1.0 - 0.02)
    disocc = hidden | outside
    if hidden.any():
        mask = hidden.astype(np.uint8)
        chans = view.reshape(h, w, -1)
        # OpenCV's float inpainting misbehaves on [0, 1] data: inpaint 16-bit channels
        q = np.round(np.clip(chans, 0, 1) * 65535).astype(np.uint16)
        filled = [
            cv2.inpaint(np.ascontiguousarray(q[..., c]), mask, 3, cv2.INPAINT_TELEA)
            for c in range(q.shape[2])
        ]
        filled = np.stack(filled, axis=-1).astype(np.float32) / 65535.0
        view = np.where(hidden[..., None], filled, chans).reshape(view.shape)
    return np.clip(view, 0.0, 1.0).astype(np.float32), zv.astype(np.float32), disocc


# ----------------------------------------------------------------------- capture
@dataclass
class Truth:
    """Ground truth of a simulated capture (all in the conventions of DESIGN.md §5)."""

    narrow: np.ndarray  # (H, W, 3) sharp narrow view
    wide: np.ndarray  # (H, W, 3) sharp wide view
    depth_narrow: np.ndarray  # (H, W) metres
    depth_wide: np.ndarray  # (H, W) metres
    poses: np.ndarray  # (N, 3) rotation vectors of the MDF support (pose grid points)
    mdf_narrow: np.ndarray  # (N,)
    mdf_wide: np.ndarray  # (N,)
    cor: np.ndarray  # (3,) metres, wide frame
    trajectory: Trajectory
    masks: dict = field(default_factory=dict)  # name -> (H, W) bool
    info: dict = field(default_factory=dict)


@dataclass
class Capture:
    """A blurred dual-lens capture: the two images, the rig and (if simulated) the truth."""

    narrow: np.ndarray  # (H, W, 3) float32 blurred narrow image
    wide: np.ndarray  # (H, W, 3) float32 blurred wide image
    rig: Rig
    truth: Truth | None = None


def check_source(image, depth) -> tuple[np.ndarray, np.ndarray]:
    """A source image and its depth map, checked: ``(H, W, 3)`` float32 RGB, ``(H, W)`` float32.

    A grey image is repeated in three channels; NaN/inf pixels and a depth map
    of another size are refused (``ValueError``, one line).
    """
    img = np.asarray(image, np.float32)
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    if img.ndim != 3 or img.shape[2] != 3:
        raise ValueError(f"image must be (H, W, 3) RGB or (H, W) grey, got shape {img.shape}")
    if not np.all(np.isfinite(img)):
        raise ValueError("image has NaN or inf values")
    dep = np.asarray(depth, np.float32)
    if dep.shape != img.shape[:2]:
        raise ValueError(
            f"depth map is {dep.shape[1]}x{dep.shape[0]} but the image is "
            f"{img.shape[1]}x{img.shape[0]}; they must have the same size"
        )
    return img, dep


def simulate(
    image,
    depth,
    *,
    config: str = "narrow-wide",
    blur_px: float = DEFAULT_BLUR_PX,
    rng=None,
    noise: float = DEFAULT_NOISE,
    exposure_narrow=None,
    exposure_wide=None,
    cor=None,
    baseline=DEFAULT_BASELINE,
    protocol: str = "standard",
    size: tuple[int, int] | None = None,
    valid=None,
    rotation=None,
    rig: Rig | None = None,
) -> Capture:
    """Simulate a blurred dual-lens capture from a sharp image and its depth.

    Parameters
    ----------
    image : (Hs, Ws, 3) float32 in [0, 1]
        Source image; taken to cover the field of view of a 26 mm-equivalent
        lens (the wide lens of Table S1).
    depth : (Hs, Ws) float32, metres
        Depth of the source (finite, > 0).
    config : {"narrow-narrow", "narrow-wide", "wide-wide"}
    blur_px : float, pixels
        Largest image motion on the narrow lens over its exposure
        (:meth:`Trajectory.extent_px`).
    rng : int or numpy.random.Generator, optional
        Seed of the shake trajectory, the noise and the protocol draws.
    noise : float
        Standard deviation of additive white Gaussian noise, grey levels of 255.
    exposure_narrow, exposure_wide : (start, end) seconds, optional
        Exposure windows; default both :data:`DEFAULT_EXPOSURE` (equal).
    cor : (3,) metres, optional
        Centre of rotation; default :data:`DEFAULT_COR`.
    baseline : (3,) metres
    protocol : {"standard", "unconstrained"}
        ``"unconstrained"`` draws the exposure overlap (10-100 %) and the COR
        (+-30 cm cube) from ``rng`` (thesis §5.5.2); windows or COR given
        explicitly are then refused.
    size : (width, height), optional
        Image size of both views; default half the source in each dimension
        (the largest size at which the 52 mm view does not upsample).
    valid : (Hs, Ws) bool, optional
        Where the source depth was measured (kept in the truth masks).
    rotation : (3,) radians, optional
        The lenses' relative rotation (a narrow-frame point is ``R X + baseline``);
        default parallel lenses.
    rig : Rig, optional
        The rig to simulate, used as it is (its lenses may have different image
        sizes, its windows, COR, baseline and rotation are the capture's). Then
        ``config`` and ``baseline`` must keep their defaults and ``size``,
        ``exposure_narrow``, ``exposure_wide``, ``cor`` and ``rotation`` must not
        be given, and the unconstrained protocol is refused (``ValueError``).
        Default: a rig of ``config`` built from those arguments
        (:func:`make_rig`).

    Returns
    -------
    Capture
    """
    img, dep = check_source(image, depth)
    if not np.all(np.isfinite(dep)) or np.any(dep <= 0):
        raise ValueError("depth must be finite and > 0 metres everywhere (fill unknown depth)")
    if not (np.isfinite(blur_px) and blur_px >= 0):
        raise ValueError(f"blur_px must be >= 0 pixels, got {blur_px!r}")
    if not (np.isfinite(noise) and noise >= 0):
        raise ValueError(f"noise must be >= 0 grey levels, got {noise!r}")
    if rig is not None:
        if not isinstance(rig, Rig):
            raise ValueError(f"rig must be a dualdeblur.camera.Rig, got {type(rig).__name__}")
        given = [
            name
            for name, value, default in (
                ("config", config, "narrow-wide"),
                ("size", size, None),
                ("exposure_narrow", exposure_narrow, None),
                ("exposure_wide", exposure_wide, None),
                ("cor", cor, None),
                ("baseline", baseline, DEFAULT_BASELINE),
                ("rotation", rotation, None),
            )
            if not (value is default or (isinstance(value, str) and value == default))
        ]
        if given:
            raise ValueError(
                f"simulate: a rig is given, so {', '.join(given)} must not be (the rig "
                "holds the lenses, windows, COR, baseline and rotation)"
            )
        if protocol == "unconstrained":
            raise ValueError(
                "simulate: the unconstrained protocol draws exposures and COR itself; "
                "it cannot be used with a given rig"
            )
    rng = np.random.default_rng(rng)
    info = {
        "config": config if rig is None else "rig",
        "protocol": protocol,
        "blur_px": float(blur_px),
        "noise_sigma_255": float(noise),
    }
    if protocol == "unconstrained":
        if exposure_narrow is not None or exposure_wide is not None or cor is not None:
            raise ValueError(
                "the unconstrained protocol draws exposures and COR itself; do not also give them"
            )
        exposure_narrow, exposure_wide, cor, overlap = unconstrained_setup(rng)
        info["exposure_overlap"] = overlap
    elif protocol != "standard":
        raise ValueError(f"protocol must be 'standard' or 'unconstrained', got {protocol!r}")
    exposure_narrow = DEFAULT_EXPOSURE if exposure_narrow is None else tuple(exposure_narrow)
    exposure_wide = DEFAULT_EXPOSURE if exposure_wide is None else tuple(exposure_wide)
    cor = DEFAULT_COR if cor is None else cor

    hs, ws = dep.shape
    if rig is None:
        if size is None:
            size = (ws // 2, hs // 2)
        rig = make_rig(
            config,
            size,
            baseline=baseline,
            cor=cor,
            exposure_narrow=exposure_narrow,
            exposure_wide=exposure_wide,
            rotation=rotation,
        )
    K_src = Lens.from_mm35(ws, hs, SOURCE_FOCAL_MM35, name="source").K

    views, depths, masks = {}, {}, {}
    for which in LENSES:
        v, z, occ = render_view(
            img,
            dep,
            K_src,
            rig.lens(which),
            rig.lens_baseline(which),
            rotation=rig.rotation if which == "narrow" else None,
        )
        views[which], depths[which], masks[f"disoccluded_{which}"] = v, z, occ

    # camera shake: one trajectory on the common clock, each lens its window
    t_end = max(rig.narrow.exposure[1], rig.wide.exposure[1])
    t_start = min(rig.narrow.exposure[0], rig.wide.exposure[0])
    traj = shake_trajectory(t_end - t_start, rng=rng)
    traj = Trajectory(traj.times + t_start, traj.rotvecs)
    shake = scale_to_blur(traj, rig.narrow.exposure, rig.narrow, blur_px)
    # the sharp views sit at the output pose, the narrow lens's mean pose
    # (docs/model.md "The output pose"); the blur length is measured from the start
    traj = shake.centred(rig.narrow.exposure)

    grid = pose_grid(rig, _grid_range_px(traj, rig))
    blurred, mdfs = {}, {}
    for which in LENSES:
        lens = rig.lens(which)
        poses, weights = traj.poses_in(lens.exposure)
        op = LensBlur.from_rig(rig, which, depths[which], poses, weights, cache_maps=False)
        b = op.forward(views[which])
        if noise > 0:
            b = b + rng.normal(0.0, noise / 255.0, b.shape).astype(np.float32)
        blurred[which] = np.clip(b, 0.0, 1.0).astype(np.float32)
        mdfs[which] = mdf_from_trajectory(traj, lens.exposure, grid)
    support = (mdfs["narrow"] > 0) | (mdfs["wide"] > 0)
    for which in LENSES:
        info[f"psnr_blurred_{which}"] = psnr(blurred[which], views[which])
        info[f"extent_px_{which}"] = float(
            shake.extent_px(
                rig.lens(which).exposure,
                rig.lens(which).focal_px,
                0.5 * math.hypot(rig.lens(which).width, rig.lens(which).height),
            )
        )
    info["pose_grid_step"] = grid.step.tolist()
    if valid is not None:
        masks["source_depth_valid"] = np.asarray(valid, bool)
    truth = Truth(
        narrow=views["narrow"],
        wide=views["wide"],
        depth_narrow=depths["narrow"],
        depth_wide=depths["wide"],
        poses=grid.poses[support],
        mdf_narrow=mdfs["narrow"][support],
        mdf_wide=mdfs["wide"][support],
        cor=rig.cor.copy(),
        trajectory=traj,
        masks=masks,
        info=info,
    )
    return Capture(blurred["narrow"], blurred["wide"], rig, truth)


def _grid_range_px(traj: Trajectory, rig: Rig) -> float:
    """Blur range (pixels) that holds the whole trajectory on the larger-focal lens."""
    lens = max((rig.narrow, rig.wide), key=lambda ln: ln.focal_px)
    r = 0.5 * math.hypot(lens.width, lens.height)
    rv = traj.rotvecs
    ext = max(float(np.abs(rv[:, :2]).max()) * lens.focal_px, float(np.abs(rv[:, 2]).max()) * r)
    return ext + 2.0


# ----------------------------------------------------------------------- disk
_IMAGE_NAMES = {k: f"{k}.png" for k in LENSES}


def write_capture(capture: Capture, path, *, bit_depth: int = 8) -> Path:
    """Write a capture folder (whole or not at all; never overwrites).

    Layout::

        narrow.png, wide.png      blurred images (``bit_depth`` bits)
        rig.toml                  the rig (dualdeblur.camera); for a simulated capture
                                  its COR is 0 (unknown): the true one is in truth/
        truth/                    only for simulated captures:
          narrow.png, wide.png    sharp views (16 bit)
          depth_narrow.npy, depth_wide.npy   float32 metres
          poses.npy               (N, 3) rotation vectors (radians)
          mdf_narrow.npy, mdf_wide.npy       (N,) MDFs on those poses
          trajectory.npz          times (s), rotvecs (radians)
          masks.npz               boolean masks (disocclusion, valid depth)
          truth.json              COR, windows, settings, PSNR of the blurred views
    """
    path = Path(path)
    with output_folder(path) as tmp:
        write_image(tmp / _IMAGE_NAMES["narrow"], capture.narrow, bit_depth=bit_depth)
        write_image(tmp / _IMAGE_NAMES["wide"], capture.wide, bit_depth=bit_depth)
        # the COR of a simulated capture is truth: the rig file says "unknown" (0, the
        # optical centre, where DL-BMD starts) and truth/truth.json keeps the value
        rig = capture.rig if capture.truth is None else capture.rig.with_cor(np.zeros(3))
        write_rig(rig, tmp / "rig.toml")
        t = capture.truth
        if t is not None:
            write_truth(
                tmp / "truth",
                t,
                {
                    "cor": t.cor.tolist(),
                    "baseline": capture.rig.baseline.tolist(),
                    "exposure_narrow": list(capture.rig.narrow.exposure),
                    "exposure_wide": list(capture.rig.wide.exposure),
                },
            )
    return path


def write_truth(folder, truth: Truth, meta: dict) -> Path:
    """Write the truth of a simulated capture into ``folder`` (created; the caller's
    temporary output, :func:`dualdeblur.io.output_folder`).

    The files of :func:`write_capture`'s ``truth/``; ``truth.json`` holds
    ``truth.info`` updated with ``meta`` and the package version.
    """
    td = Path(folder)
    td.mkdir()
    write_image(td / "narrow.png", truth.narrow, bit_depth=16)
    write_image(td / "wide.png", truth.wide, bit_depth=16)
    np.save(td / "depth_narrow.npy", truth.depth_narrow.astype(np.float32))
    np.save(td / "depth_wide.npy", truth.depth_wide.astype(np.float32))
    np.save(td / "poses.npy", truth.poses)
    np.save(td / "mdf_narrow.npy", truth.mdf_narrow)
    np.save(td / "mdf_wide.npy", truth.mdf_wide)
    np.savez(td / "trajectory.npz", **truth.trajectory.to_npz_dict())
    np.savez_compressed(td / "masks.npz", **truth.masks)
    doc = dict(truth.info)
    doc.update(meta)
    doc["dualdeblur_version"] = __version__
    (td / "truth.json").write_text(json.dumps(doc, indent=2) + "\n")
    return td


def read_truth(folder) -> Truth:
    """Read the ``truth/`` folder that :func:`write_truth` wrote (``info`` = truth.json)."""
    td = Path(folder)
    meta = json.loads((td / "truth.json").read_text())
    with np.load(td / "trajectory.npz") as z:
        traj = Trajectory.from_npz_dict(dict(z))
    with np.load(td / "masks.npz") as z:
        masks = {k: z[k] for k in z.files}
    return Truth(
        narrow=read_image(td / "narrow.png"),
        wide=read_image(td / "wide.png"),
        depth_narrow=np.load(td / "depth_narrow.npy"),
        depth_wide=np.load(td / "depth_wide.npy"),
        poses=np.load(td / "poses.npy"),
        mdf_narrow=np.load(td / "mdf_narrow.npy"),
        mdf_wide=np.load(td / "mdf_wide.npy"),
        cor=np.asarray(meta["cor"], dtype=np.float64),
        trajectory=traj,
        masks=masks,
        info=meta,
    )


def read_capture(path) -> Capture:
    """Read a capture folder written by :func:`write_capture` (truth if present)."""
    path = Path(path)
    if not path.is_dir():
        raise FileNotFoundError(f"{path}: no such capture folder")
    rig = read_rig(path / "rig.toml")
    narrow = read_image(path / _IMAGE_NAMES["narrow"])
    wide = read_image(path / _IMAGE_NAMES["wide"])
    td = path / "truth"
    truth = read_truth(td) if td.is_dir() else None
    if truth is not None:
        rig = rig.with_cor(truth.cor)  # the simulated rig, as it was
    return Capture(narrow, wide, rig, truth)
