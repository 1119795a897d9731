"""Fig. S2(a): how well a normal camera's homography models Eq. 4 across depths."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence

import numpy as np
from scipy.optimize import least_squares

from ..camera import LENSES
from ..geometry import homography, map_pixels
from ..io import output_folder
from ..report import finish_figure, pyplot
from ..synth import DEFAULT_COR, make_rig
from ..trajectory import scale_to_blur, shake_trajectory
from ._output import write_csv
from .spec import (
    blur_for_size,
    check_config,
    default_size,
    figure_outputs,
    floats,
    progress_fn,
    write_run,
)

__all__ = ["HOMOGRAPHY_DEPTHS", "HOMOGRAPHY_FIT_DEPTHS", "homography_error", "lens_label"]

#: Depths (metres) of :func:`homography_error`.
HOMOGRAPHY_DEPTHS = tuple(float(z) for z in np.geomspace(0.3, 10.0, 16)) + (math.inf,)
#: Depths (metres) the homography is fitted at in :func:`homography_error`.
HOMOGRAPHY_FIT_DEPTHS = (0.5, 1.0, 3.0)


def _shake(rig, seed: int, blur_px: float):
    """The trajectory of a capture of ``rig`` (as :func:`dualdeblur.synth.simulate` draws it)."""
    t_end = max(rig.narrow.exposure[1], rig.wide.exposure[1])
    traj = shake_trajectory(t_end, rng=seed)
    return scale_to_blur(traj, rig.narrow.exposure, rig.narrow, blur_px)


def _rotated(K, rotvec, pixels) -> np.ndarray:
    """(M, 2) where the homography ``K R K^-1`` of rotation vector ``rotvec`` takes ``pixels``."""
    H = homography(K, np.atleast_2d(rotvec))[0]
    p = np.c_[pixels, np.ones(len(pixels))] @ H.T
    return p[:, :2] / p[:, 2:3]


def _fit_rotation(K, pixels, target, x0) -> np.ndarray:
    """Rotation vector whose homography ``K R K^-1`` best maps ``pixels`` onto ``target``."""

    def resid(r):
        return (_rotated(K, r, pixels) - target).ravel()

    return least_squares(resid, x0, method="lm", xtol=1e-14, ftol=1e-14).x


def _homography_rms(K, rotvec, pixels, target) -> np.ndarray:
    """(M,) pixels: how far :func:`_rotated` lands from ``target``, per pixel."""
    return np.linalg.norm(_rotated(K, rotvec, pixels) - target, axis=1)


def homography_error(
    out_dir,
    *,
    config: str = "narrow-wide",
    seed: int = 0,
    size: tuple[int, int] | None = None,
    quick: bool = False,
    depths: Sequence[float] | None = None,
    fit_depths: Sequence[float] | None = None,
    cor=DEFAULT_COR,
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Fig. S2(a): how well a normal camera's homography models Eq. 4 across depths.

    For the pose of the shake farthest from the identity (over the narrow
    window) and for the whole window's poses, the normal-camera mapping
    ``x' ~ K R' K^-1 x`` (Eq. S14, three degrees of freedom) is fitted by least
    squares to the dual-lens mapping of Eq. 4 at one depth ``Z0``; its error
    (pixels) is then measured at every depth ``Z``. Curve ``"each"`` fits at
    every ``Z`` itself (the best a depth-invariant model can do for a
    fronto-parallel plane at ``Z``); ``"rotation only"`` takes ``R' = R``
    (the homography of the true rotation, ``l_c = l_b = 0``). The depth-aware
    model of Eq. 4 is exact by construction (error 0). Geometry only: no image.

    Parameters
    ----------
    out_dir : str or Path
    config, seed, size, quick
        The rig (:func:`dualdeblur.synth.make_rig`) and the seed of the shake
        (blur as in the captures, :func:`dualdeblur.bench.spec.blur_for_size`).
    depths : sequence of float, optional
        Evaluation depths (metres; ``inf`` allowed); default
        :data:`HOMOGRAPHY_DEPTHS`.
    fit_depths : sequence of float, optional
        Depths the homography is fitted at; default :data:`HOMOGRAPHY_FIT_DEPTHS`.
    cor : (3,) metres
        Centre of rotation (wide frame).
    progress : callable(str), optional

    Returns
    -------
    dict with ``csv``, ``figure``, ``rows``
        CSV columns ``lens, fit, depth_m, metric, value``; ``fit`` is the
        fitting depth in metres, ``each`` or ``rotation only``; metrics
        ``rms_px`` / ``max_px`` (the farthest pose, over a grid of pixels) and
        ``psf_rms_px`` (RMS over the window's poses, time-weighted, and pixels).
    """
    config = check_config(config)
    size = default_size(size, quick)
    if depths is None:
        depths = HOMOGRAPHY_DEPTHS[::3] + (math.inf,) if quick else HOMOGRAPHY_DEPTHS
    depths = floats(depths, "depths", 1e-3, math.inf)
    fit_depths = floats(
        (HOMOGRAPHY_FIT_DEPTHS if fit_depths is None else fit_depths), "fit_depths", 1e-3, math.inf
    )
    say = progress_fn(progress)
    t0 = time.perf_counter()
    rig = make_rig(config, size, cor=cor)
    traj = _shake(rig, int(seed), blur_for_size(size))
    poses, weights = traj.poses_in(rig.narrow.exposure)
    if quick:
        sub = slice(None, None, max(1, len(poses) // 5))
        poses, weights = poses[sub], weights[sub] / weights[sub].sum()
    far_pose = poses[int(np.argmax(np.linalg.norm(poses, axis=1)))]
    rows = []
    with output_folder(out_dir) as tmp:
        for k in LENSES:
            lens = rig.lens(k)
            K, c = lens.K, rig.lens_cor(k)
            n = 5 if quick else 9
            xs = np.linspace(0, lens.width - 1, n + 2)[1:-1]
            ys = np.linspace(0, lens.height - 1, n + 2)[1:-1]
            pix = np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2)
            fits = [(f"{z0:g}", z0) for z0 in fit_depths] + [("each", None), ("rotation only", 0)]
            for label, z0 in fits:
                for z in depths:
                    errs = []
                    for p in [far_pose, *poses]:
                        tgt = map_pixels(pix, z, p[None], K, c)[0]
                        if label == "rotation only":
                            r = p
                        else:
                            zf = z if z0 is None else z0
                            r = _fit_rotation(K, pix, map_pixels(pix, zf, p[None], K, c)[0], p)
                        errs.append(_homography_rms(K, r, pix, tgt))
                    far = errs[0]
                    rest = np.stack(errs[1:])  # (P, M)
                    psf_rms = math.sqrt(float(weights @ np.mean(rest**2, axis=1)))
                    rows += [
                        (k, label, z, "rms_px", math.sqrt(float(np.mean(far**2)))),
                        (k, label, z, "max_px", float(far.max())),
                        (k, label, z, "psf_rms_px", psf_rms),
                    ]
            say(f"{k}: {time.perf_counter() - t0:.1f} s")
        write_csv(
            tmp / "homography_error.csv", ("lens", "fit", "depth_m", "metric", "value"), rows
        )
        plt = pyplot()
        fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
        finite = [z for z in depths if math.isfinite(z)]
        for ax, k in zip(axes, LENSES, strict=True):
            labels = [f"{z0:g}" for z0 in fit_depths] + ["each", "rotation only"]
            for label in labels:
                ys = [
                    next(
                        r[4]
                        for r in rows
                        if r[0] == k and r[1] == label and r[2] == z and r[3] == "rms_px"
                    )
                    for z in finite
                ]
                name = f"fitted at {label} m" if label[0].isdigit() else label
                ax.plot(finite, ys, "-o", ms=3, label=name)
            ax.set_xscale("log")
            ax.set_xlabel("scene depth (m)")
            ax.set_title(f"{k} lens ({lens_label(rig, k)})", fontsize=9)
            ax.grid(alpha=0.3)
        axes[0].set_ylabel("RMS error of the homography (px)")
        axes[0].legend(fontsize=8)
        fig.suptitle(
            f"Fig. S2(a): homography vs Eq. 4, {config}, {size[0]}x{size[1]}, COR "
            f"{np.round(rig.cor, 2).tolist()} m, farthest pose of the shake (Eq. 4 itself: 0 px)",
            fontsize=9,
        )
        finish_figure(fig, tmp / "homography_error.png")
        write_run(
            tmp,
            "homography",
            {
                "config": config,
                "seed": int(seed),
                "size": size,
                "quick": quick,
                "cor": rig.cor,
                "pose_rotvec": far_pose,
                "depths_m": depths,
                "fit_depths_m": fit_depths,
            },
            time.perf_counter() - t0,
        )
    return figure_outputs(out_dir, "homography_error", rows)


def lens_label(rig, which: str) -> str:
    """``"<35-mm equivalent focal length> mm, f = <focal length> px"`` of one lens of ``rig``."""
    lens = rig.lens(which)
    return f"{lens.focal_mm35:.0f} mm, f = {lens.focal_px:.0f} px"
