"""The analyses of the supplement's Figs. S1-S3, one function each.

Each writes a PNG figure, a CSV of the numbers behind it and ``run.json``
into a new output folder (written whole or not at all):

==================  =========  ==========================================================
function            figure     what, and how
==================  =========  ==========================================================
cor_sensitivity     S2(b)      image PSNR vs COR error; non-blind (true MDF and depth,
                               displaced COR), optionally blind with the COR fixed
image_noise         S2(c)      image and depth PSNR vs image noise 0-5 grey levels;
                               blind (DL-BMD), with the blurred input and the oracle
depth_noise         S2(d)      image PSNR vs depth noise 0-40 % of the mean disparity;
                               non-blind (true MDF and COR, noisy depth)
homography_error    S2(a)      pixel error of the best normal-camera homography against
                               Eq. 4 as depth varies; geometry only
psf_depth           S1         PSFs against depth (geometry), and non-blind deblurring
                               with a constant-depth model per depth layer (S1(d))
prior_effect        S3         MDF and image error with and without the DL prior; blind
==================  =========  ==========================================================

Captures come from :func:`dualdeblur.bench.harness.make_capture` (default
narrow-wide, equal exposure windows, the default COR 10 cm below and 20 cm
behind the lenses).
"""

from __future__ import annotations

import math
import time
from collections import defaultdict
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from ..blur import LensBlur
from ..data import SCENES, load_scene
from ..geometry import homography, lens_cor, map_pixels
from ..metrics import bad_pixel_ratio, depth_rmse, psnr
from ..pipeline import Settings
from ..poses import grid_steps
from ..solve.depth import DEFAULT_DEPTH_BOUNDS
from ..synth import CONFIGS, DEFAULT_COR, make_rig
from ..trajectory import scale_to_blur, shake_trajectory
from ._output import nanmean, output_folder, pyplot, save_png, write_csv, write_json
from .harness import (
    BORDER,
    DEFAULT_SIZE,
    LENSES,
    METHODS,
    ORACLE_MAX_ITER,
    QUICK_NONBLIND_MAX_ITER,
    QUICK_SIZE,
    bench_settings,
    blur_for_size,
    check_size,
    make_capture,
    nonblind_deblur,
    run_methods,
    score,
)
from .tables import check_scenes

__all__ = [
    "cor_sensitivity",
    "depth_noise",
    "homography_error",
    "image_noise",
    "prior_effect",
    "psf_depth",
]

#: Default COR offsets (cm) of :func:`cor_sensitivity` (the thesis plots -20..50 cm).
COR_OFFSETS_CM = (-30.0, -20.0, -10.0, -5.0, 0.0, 5.0, 10.0, 20.0, 30.0)
#: Default image-noise levels of :func:`image_noise` (standard deviation, grey levels of 255).
NOISE_SIGMAS = (0.0, 1.0, 2.0, 3.0, 4.0, 5.0)
#: Default depth-noise levels of :func:`depth_noise` (fraction of the mean disparity).
DEPTH_NOISE_LEVELS = (0.0, 0.1, 0.2, 0.3, 0.4)
#: Trials per depth-noise level (S2c: "averaged over five trials").
DEPTH_NOISE_TRIALS = 5
#: Depths (metres) of :func:`homography_error` and :func:`psf_depth`.
HOMOGRAPHY_DEPTHS = tuple(float(z) for z in np.geomspace(0.3, 10.0, 16)) + (math.inf,)
PSF_DEPTHS = (0.3, 0.5, 1.0, 2.0, 5.0, math.inf)
#: Depths (metres) the homography is fitted at in :func:`homography_error`.
HOMOGRAPHY_FIT_DEPTHS = (0.5, 1.0, 3.0)
#: Default scene of :func:`psf_depth`: three distinct depth layers (0.45, 0.9, ~2 m).
PSF_SCENE = "layers-coffee"
_AXES = {"x": 0, "y": 1, "z": 2}


def _say(progress):
    return progress or (lambda msg: None)


def _setup(scenes, config, seed, size, quick):
    scenes = check_scenes((SCENES[:1]) if scenes is None else scenes)
    if config not in CONFIGS:
        raise ValueError(f"unknown configuration {config!r}; expected one of {', '.join(CONFIGS)}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    size = check_size((QUICK_SIZE if quick else DEFAULT_SIZE) if size is None else size)
    return scenes, int(seed), size


def _floats(values, name, lo=-math.inf, hi=math.inf) -> tuple[float, ...]:
    out = tuple(float(v) for v in values)
    if not out:
        raise ValueError(f"{name} must hold at least one value")
    for v in out:
        if math.isnan(v) or not lo <= v <= hi:
            raise ValueError(f"{name} must lie in [{lo:g}, {hi:g}], got {v!r}")
    return out


# ----------------------------------------------------------------------- S2(b)
def cor_sensitivity(
    out_dir,
    *,
    scenes: Sequence[str] | None = None,
    config: str = "narrow-wide",
    seed: int = 0,
    size: tuple[int, int] | None = None,
    quick: bool = False,
    offsets_cm: Sequence[float] | None = None,
    axis: str = "z",
    blind: bool = False,
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Fig. S2(b): deblurring PSNR of both lenses against the error of the COR.

    The captures are blurred about the true COR; each lens is then deblurred
    **non-blind**, with the true MDF and depth but the COR displaced by
    ``offset`` along ``axis`` (and once with the COR at the optical centre,
    the normal-camera assumption). With ``blind=True`` DL-BMD also runs with
    its COR step off and the COR fixed at each displaced value.

    Parameters
    ----------
    out_dir : str or Path
        Folder to create (must not exist, or be empty).
    scenes : sequence of str, optional
        Default the first bundled scene; the plot averages over scenes.
    config : str
        Configuration of :data:`dualdeblur.synth.CONFIGS`.
    seed : int
        Capture seed.
    size : (width, height), optional
    quick : bool
        Three offsets, tiny images, :data:`QUICK_NONBLIND_MAX_ITER` ADMM
        iterations (also in the other analyses' quick modes).
    offsets_cm : sequence of float, optional
        COR displacements in centimetres; default :data:`COR_OFFSETS_CM`.
    axis : {"x", "y", "z"}
        Direction of the displacement (wide frame); ``"z"`` (front-back)
        matters most for pan and tilt.
    blind : bool
        Also run DL-BMD (COR step off, COR fixed at the displaced value).
    progress : callable(str), optional

    Returns
    -------
    dict with ``csv``, ``figure`` and ``rows``
        CSV columns ``scene, mode, case, offset_cm, lens, metric, value``;
        ``mode`` is ``non-blind`` or ``blind``, ``case`` ``displaced`` or
        ``optical-centre`` (whose ``offset_cm`` is its distance to the true COR).
    """
    scenes, seed, size = _setup(scenes, config, seed, size, quick)
    if axis not in _AXES:
        raise ValueError(f"axis must be 'x', 'y' or 'z', got {axis!r}")
    if offsets_cm is None:
        offsets_cm = (-20.0, 0.0, 20.0) if quick else COR_OFFSETS_CM
    offsets = _floats(offsets_cm, "offsets_cm", -100.0, 100.0)
    say = _say(progress)
    unit = np.zeros(3)
    unit[_AXES[axis]] = 1.0
    blur = blur_for_size(size)
    iters = QUICK_NONBLIND_MAX_ITER if quick else ORACLE_MAX_ITER
    rows = []
    t0 = time.perf_counter()
    with output_folder(out_dir) as tmp:
        for sc in scenes:
            cap = make_capture(load_scene(sc), config=config, seed=seed, size=size)
            true_cor = cap.truth.cor
            cases = [("displaced", off, true_cor + unit * off / 100.0) for off in offsets]
            cases.append(("optical-centre", 100.0 * float(np.linalg.norm(true_cor)), np.zeros(3)))
            for case, off, cor in cases:
                t = time.perf_counter()
                for k in LENSES:
                    x = nonblind_deblur(cap, k, cor=cor, max_iter=iters)
                    v = psnr(x, getattr(cap.truth, k), border=BORDER)
                    rows.append((sc, "non-blind", case, off, k, "psnr", v))
                say(
                    f"{sc} non-blind COR {case} {off:+.1f} cm: {time.perf_counter() - t:.1f} s "
                    f"(elapsed {time.perf_counter() - t0:.0f} s)"
                )
                if blind:
                    t = time.perf_counter()
                    s = replace(bench_settings(blur, quick=quick, seed=seed), estimate_cor=False)
                    fixed = replace(cap, rig=cap.rig.with_cor(cor))
                    est = _run_fixed_cor(fixed, s)
                    for k in LENSES:
                        v = psnr(getattr(est, k), getattr(cap.truth, k), border=BORDER)
                        rows.append((sc, "blind", case, off, k, "psnr", v))
                    say(
                        f"{sc} blind COR {case} {off:+.1f} cm: {time.perf_counter() - t:.1f} s "
                        f"(elapsed {time.perf_counter() - t0:.0f} s)"
                    )
        cols = ("scene", "mode", "case", "offset_cm", "lens", "metric", "value")
        write_csv(tmp / "cor_sensitivity.csv", cols, rows)
        plt = pyplot()
        fig, ax = plt.subplots(figsize=(6.4, 4.2))
        modes = ["non-blind"] + (["blind"] if blind else [])
        for mode in modes:
            for k, colour in zip(LENSES, ("C0", "C1"), strict=True):
                pts = defaultdict(list)
                centre = []
                for r in rows:
                    if r[1] == mode and r[4] == k:
                        (pts[r[3]] if r[2] == "displaced" else centre).append(r[6])
                xs = sorted(pts)
                style = "-o" if mode == "non-blind" else "--s"
                ax.plot(
                    xs, [nanmean(pts[x]) for x in xs], style, color=colour, label=f"{k} ({mode})"
                )
                if mode == "non-blind":
                    ax.axhline(
                        nanmean(centre),
                        color=colour,
                        ls=":",
                        lw=1,
                        label=f"{k}: COR at optical centre",
                    )
        ax.set_xlabel(f"COR displacement along {axis} (cm)")
        ax.set_ylabel("PSNR (dB)")
        ax.set_title(
            f"Fig. S2(b): COR sensitivity, {config}, {size[0]}x{size[1]}\n"
            "non-blind: true MDF and depth, displaced COR"
            + (" (+ blind DL-BMD)" if blind else ""),
            fontsize=9,
        )
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
        fig.tight_layout()
        save_png(fig, tmp / "cor_sensitivity.png")
        write_json(
            tmp / "run.json",
            {
                "command": "cor",
                "scenes": scenes,
                "config": config,
                "seed": seed,
                "size": size,
                "quick": quick,
                "axis": axis,
                "offsets_cm": offsets,
                "blind": blind,
                "wall_s": time.perf_counter() - t0,
            },
        )
    out = Path(out_dir)
    return {
        "csv": out / "cor_sensitivity.csv",
        "figure": out / "cor_sensitivity.png",
        "rows": rows,
    }


def _run_fixed_cor(capture, settings: Settings):
    """DL-BMD with the COR fixed at ``capture.rig.cor`` (not reset to the optical centre)."""
    from ..pipeline import deblur

    res = deblur(capture.narrow, capture.wide, capture.rig, settings=settings)
    return res


# ----------------------------------------------------------------------- S2(c)
def image_noise(
    out_dir,
    *,
    scenes: Sequence[str] | None = None,
    config: str = "narrow-wide",
    seed: int = 0,
    size: tuple[int, int] | None = None,
    quick: bool = False,
    sigmas: Sequence[float] | None = None,
    methods: Sequence[str] = ("blurred", "oracle", "dl-bmd"),
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Fig. S2(c): image and depth PSNR against additive white Gaussian image noise.

    One noise-free capture per scene; for each ``sigma`` the same standard
    normal pattern (seeded by ``seed``) times ``sigma / 255`` is added to
    both blurred images (then clipped to [0, 1]). DL-BMD runs **blind**
    (:func:`dualdeblur.pipeline.deblur`, defaults); the blurred input and the
    non-blind oracle are shown beside it.

    Parameters
    ----------
    out_dir : str or Path
    scenes, config, seed, size, quick
        As in :func:`cor_sensitivity`.
    sigmas : sequence of float, optional
        Noise standard deviations, grey levels of 255 (0-5 in S2c); default
        :data:`NOISE_SIGMAS` (``(0, 5)`` with ``quick``).
    methods : sequence of str
        Names of :data:`dualdeblur.bench.harness.METHODS`.
    progress : callable(str), optional

    Returns
    -------
    dict with ``csv``, ``figure``, ``rows``
        CSV columns ``scene, sigma_255, method, lens, metric, value`` (the
        metrics of :func:`dualdeblur.bench.harness.score`).
    """
    scenes, seed, size = _setup(scenes, config, seed, size, quick)
    if sigmas is None:
        sigmas = (0.0, 5.0) if quick else NOISE_SIGMAS
    sigmas = _floats(sigmas, "sigmas", 0.0, 255.0)
    for m in methods:
        if m not in METHODS:
            raise ValueError(f"unknown method {m!r}; expected one of {', '.join(METHODS)}")
    fns = {m: METHODS[m] for m in methods}
    say = _say(progress)
    settings = bench_settings(blur_for_size(size), quick=quick, seed=seed)
    rows = []
    t0 = time.perf_counter()
    with output_folder(out_dir) as tmp:
        for sc in scenes:
            clean = make_capture(load_scene(sc), config=config, seed=seed, size=size, noise=0.0)
            gen = np.random.default_rng([seed, 1])
            pattern = {k: gen.standard_normal(getattr(clean, k).shape) for k in LENSES}
            for sigma in sigmas:
                noisy = {
                    k: np.clip(getattr(clean, k) + pattern[k] * sigma / 255.0, 0, 1).astype(
                        np.float32
                    )
                    for k in LENSES
                }
                cap = replace(clean, **noisy)
                for name, fn in fns.items():
                    est = run_methods(cap, {name: fn}, settings=settings)[name]
                    for (lens, metric), v in score(cap, est).items():
                        rows.append((sc, sigma, name, lens, metric, v))
                    say(
                        f"{sc} sigma {sigma:g} {name}: {est.seconds:.1f} s "
                        f"(elapsed {time.perf_counter() - t0:.0f} s)"
                    )
        cols = ("scene", "sigma_255", "method", "lens", "metric", "value")
        write_csv(tmp / "image_noise.csv", cols, rows)
        plt = pyplot()
        fig, axes = plt.subplots(1, 2, figsize=(10, 4))
        for name in fns:
            for ax, (lens, metric, label) in zip(
                axes,
                (("image", "psnr", "image PSNR"), ("narrow", "depth_psnr", "depth PSNR")),
                strict=True,
            ):
                ys = []
                for s in sigmas:
                    vals = [
                        r[5]
                        for r in rows
                        if r[1] == s
                        and r[2] == name
                        and r[4] == metric
                        and (lens == "image" or r[3] == lens)
                    ]
                    ys.append(nanmean(vals))
                ax.plot(sigmas, ys, "-o", label=name)
                ax.set_ylabel(f"{label} (dB)")
        axes[0].set_title("image PSNR (mean of narrow and wide)", fontsize=9)
        axes[1].set_title("depth PSNR (narrow view)", fontsize=9)
        for ax in axes:
            ax.set_xlabel("noise standard deviation (grey levels of 255)")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
        fig.suptitle(
            f"Fig. S2(c): image noise, {config}, {size[0]}x{size[1]}; dl-bmd blind, "
            "oracle non-blind",
            fontsize=10,
        )
        fig.tight_layout()
        save_png(fig, tmp / "image_noise.png")
        write_json(
            tmp / "run.json",
            {
                "command": "noise",
                "scenes": scenes,
                "config": config,
                "seed": seed,
                "size": size,
                "quick": quick,
                "sigmas_255": sigmas,
                "methods": list(fns),
                "wall_s": time.perf_counter() - t0,
            },
        )
    out = Path(out_dir)
    return {"csv": out / "image_noise.csv", "figure": out / "image_noise.png", "rows": rows}


# ----------------------------------------------------------------------- S2(d)
def noisy_depth(depth, level: float, rng) -> np.ndarray:
    """Depth with Gaussian noise added in the disparity (inverse-depth) domain.

    Parameters
    ----------
    depth : (H, W) float, metres (> 0)
    level : float
        Noise standard deviation as a fraction of the mean disparity.
    rng : numpy.random.Generator

    Returns
    -------
    (H, W) float32 ndarray, metres

    Notes
    -----
    Disparity is ``d = f |l_b| / Z``, so noise of standard deviation
    ``level * mean(d)`` on ``d`` is noise of ``level * mean(1/Z)`` on ``1/Z``
    (independent of the focal length and baseline). Inverse depths below
    ``1 / far`` (``far`` = 100 m, the depth step's bound) are clipped there.
    """
    q = 1.0 / np.asarray(depth, np.float64)
    qn = q + rng.standard_normal(q.shape) * level * float(q.mean())
    return (1.0 / np.maximum(qn, 1.0 / DEFAULT_DEPTH_BOUNDS[1])).astype(np.float32)


def depth_noise(
    out_dir,
    *,
    scenes: Sequence[str] | None = None,
    config: str = "narrow-wide",
    seed: int = 0,
    size: tuple[int, int] | None = None,
    quick: bool = False,
    levels: Sequence[float] | None = None,
    trials: int | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Fig. S2(d): deblurring PSNR against noise in the depth map.

    Each lens is deblurred **non-blind** with the true MDF and COR and the
    true depth corrupted in the disparity domain (:func:`noisy_depth`, a
    fresh draw per trial, the same draw scaled across levels).

    Parameters
    ----------
    out_dir : str or Path
    scenes, config, seed, size, quick
        As in :func:`cor_sensitivity`.
    levels : sequence of float, optional
        Noise standard deviations as fractions of the mean disparity (S2d:
        0-40 %); default :data:`DEPTH_NOISE_LEVELS` (``(0, 0.4)`` with ``quick``).
    trials : int, optional
        Draws per level (S2d: 5); default :data:`DEPTH_NOISE_TRIALS` (1 with ``quick``).
    progress : callable(str), optional

    Returns
    -------
    dict with ``csv``, ``figure``, ``rows``
        CSV columns ``scene, level_pct, trial, lens, metric, value``; metrics
        ``psnr`` (dB, per lens), and for the noisy depth given to the deblurring
        ``depth_rmse`` (m), ``bad_pixel_ratio`` and ``disparity_rmse_px``
        (narrow lens, ``f_n |l_b|`` pixels x metres), over pixels the source saw.
    """
    scenes, seed, size = _setup(scenes, config, seed, size, quick)
    if levels is None:
        levels = (0.0, 0.4) if quick else DEPTH_NOISE_LEVELS
    levels = _floats(levels, "levels", 0.0, 10.0)
    trials = (1 if quick else DEPTH_NOISE_TRIALS) if trials is None else trials
    if isinstance(trials, bool) or not isinstance(trials, (int, np.integer)) or trials < 1:
        raise ValueError(f"trials must be an integer >= 1, got {trials!r}")
    iters = QUICK_NONBLIND_MAX_ITER if quick else ORACLE_MAX_ITER
    say = _say(progress)
    rows = []
    t0 = time.perf_counter()
    with output_folder(out_dir) as tmp:
        for sc in scenes:
            cap = make_capture(load_scene(sc), config=config, seed=seed, size=size)
            t = cap.truth
            seen = ~np.asarray(t.masks["disoccluded_narrow"], bool)
            fb = cap.rig.narrow.focal_px * float(np.linalg.norm(cap.rig.baseline[:2]))
            for trial in range(trials):
                for level in levels:
                    tt = time.perf_counter()
                    for i, k in enumerate(LENSES):
                        gen = np.random.default_rng([seed, trial, i])
                        z = noisy_depth(getattr(t, f"depth_{k}"), level, gen)
                        x = nonblind_deblur(cap, k, depth=z, max_iter=iters)
                        rows.append(
                            (
                                sc,
                                100 * level,
                                trial,
                                k,
                                "psnr",
                                psnr(x, getattr(t, k), border=BORDER),
                            )
                        )
                        if k == "narrow":
                            zt = t.depth_narrow
                            rows += [
                                (
                                    sc,
                                    100 * level,
                                    trial,
                                    k,
                                    "depth_rmse",
                                    depth_rmse(z, zt, mask=seen, border=BORDER),
                                ),
                                (
                                    sc,
                                    100 * level,
                                    trial,
                                    k,
                                    "bad_pixel_ratio",
                                    bad_pixel_ratio(z, zt, mask=seen, border=BORDER),
                                ),
                                (
                                    sc,
                                    100 * level,
                                    trial,
                                    k,
                                    "disparity_rmse_px",
                                    depth_rmse(fb / z, fb / zt, mask=seen, border=BORDER),
                                ),
                            ]
                    say(
                        f"{sc} depth noise {100 * level:.0f} % trial {trial}: "
                        f"{time.perf_counter() - tt:.1f} s "
                        f"(elapsed {time.perf_counter() - t0:.0f} s)"
                    )
        cols = ("scene", "level_pct", "trial", "lens", "metric", "value")
        write_csv(tmp / "depth_noise.csv", cols, rows)
        pct = [100 * lv for lv in levels]

        def curve(lens, metric):
            return [
                nanmean(r[5] for r in rows if r[1] == p and r[3] == lens and r[4] == metric)
                for p in pct
            ]

        plt = pyplot()
        fig, axes = plt.subplots(1, 2, figsize=(10, 4))
        for k in LENSES:
            axes[0].plot(pct, curve(k, "psnr"), "-o", label=f"{k} image")
        axes[0].set_ylabel("image PSNR (dB)")
        axes[0].set_title("non-blind deblurring: true MDF and COR, noisy depth", fontsize=9)
        axes[1].plot(
            pct,
            curve("narrow", "disparity_rmse_px"),
            "-o",
            color="C2",
            label="disparity RMSE (px)",
        )
        axes[1].set_ylabel("disparity RMSE of the given depth (px)")
        ax2 = axes[1].twinx()
        ax2.plot(pct, curve("narrow", "bad_pixel_ratio"), "--s", color="C3", label="bad pixels")
        ax2.set_ylabel("bad-pixel ratio (> 5 % depth error)")
        axes[1].set_title("the noisy depth (narrow view)", fontsize=9)
        for ax in axes:
            ax.set_xlabel("depth noise (% of mean disparity)")
            ax.grid(alpha=0.3)
        axes[0].legend(fontsize=8)
        axes[1].legend(loc="upper left", fontsize=8)
        ax2.legend(loc="lower right", fontsize=8)
        fig.suptitle(
            f"Fig. S2(d): depth noise, {config}, {size[0]}x{size[1]}, {trials} trial(s)",
            fontsize=10,
        )
        fig.tight_layout()
        save_png(fig, tmp / "depth_noise.png")
        write_json(
            tmp / "run.json",
            {
                "command": "depth-noise",
                "scenes": scenes,
                "config": config,
                "seed": seed,
                "size": size,
                "quick": quick,
                "levels": levels,
                "trials": trials,
                "wall_s": time.perf_counter() - t0,
            },
        )
    out = Path(out_dir)
    return {"csv": out / "depth_noise.csv", "figure": out / "depth_noise.png", "rows": rows}


# ----------------------------------------------------------------------- S2(a)
def _shake(rig, seed: int, blur_px: float):
    """The trajectory of a capture of ``rig`` (as :func:`dualdeblur.synth.simulate` draws it)."""
    t_end = max(rig.narrow.exposure[1], rig.wide.exposure[1])
    traj = shake_trajectory(t_end, rng=seed)
    return scale_to_blur(traj, rig.narrow.exposure, rig.narrow, blur_px)


def _fit_rotation(K, pixels, target, x0) -> np.ndarray:
    """Rotation vector whose homography ``K R K^-1`` best maps ``pixels`` onto ``target``."""

    def resid(r):
        H = homography(K, r[None])[0]
        p = np.c_[pixels, np.ones(len(pixels))] @ H.T
        return (p[:, :2] / p[:, 2:3] - target).ravel()

    return least_squares(resid, x0, method="lm", xtol=1e-14, ftol=1e-14).x


def _homography_rms(K, rotvec, pixels, target) -> np.ndarray:
    H = homography(K, np.atleast_2d(rotvec))[0]
    p = np.c_[pixels, np.ones(len(pixels))] @ H.T
    return np.linalg.norm(p[:, :2] / p[:, 2:3] - target, axis=1)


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
        (blur as in the captures, :func:`dualdeblur.bench.harness.blur_for_size`).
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
    if config not in CONFIGS:
        raise ValueError(f"unknown configuration {config!r}; expected one of {', '.join(CONFIGS)}")
    size = check_size((QUICK_SIZE if quick else DEFAULT_SIZE) if size is None else size)
    if depths is None:
        depths = HOMOGRAPHY_DEPTHS[::3] + (math.inf,) if quick else HOMOGRAPHY_DEPTHS
    depths = _floats(depths, "depths", 1e-3, math.inf)
    fit_depths = _floats(
        (HOMOGRAPHY_FIT_DEPTHS if fit_depths is None else fit_depths), "fit_depths", 1e-3, math.inf
    )
    say = _say(progress)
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
            K, c = lens.K, lens_cor(rig.cor, rig.lens_baseline(k))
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
        fig.tight_layout()
        save_png(fig, tmp / "homography_error.png")
        write_json(
            tmp / "run.json",
            {
                "command": "homography",
                "config": config,
                "seed": int(seed),
                "size": size,
                "quick": quick,
                "cor": rig.cor,
                "pose_rotvec": far_pose,
                "depths_m": depths,
                "fit_depths_m": fit_depths,
                "wall_s": time.perf_counter() - t0,
            },
        )
    out = Path(out_dir)
    return {
        "csv": out / "homography_error.csv",
        "figure": out / "homography_error.png",
        "rows": rows,
    }


def lens_label(rig, which: str) -> str:
    lens = rig.lens(which)
    return f"{lens.focal_mm35:.0f} mm, f = {lens.focal_px:.0f} px"


# ----------------------------------------------------------------------- S1
def psf_depth(
    out_dir,
    *,
    scenes: Sequence[str] | None = None,
    config: str = "narrow-wide",
    seed: int = 0,
    size: tuple[int, int] | None = None,
    quick: bool = False,
    depths: Sequence[float] | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Fig. S1: the PSF against depth, and what a constant-depth model does to deblurring.

    (b) PSFs: for the shake of the scene's capture (true trajectory and COR),
    the PSF of each lens (:meth:`dualdeblur.blur.LensBlur.psf`, Eq. 4) at the
    image centre and at a point a quarter in from the top-left corner, with
    the scene at each of ``depths``. (d) For the narrow lens of the first
    scene, **non-blind** deblurring with the true MDF and COR and either the
    true depth or a constant depth (the near, middle or far layer's median:
    a depth-invariant model fitted to one depth), scored by PSNR inside each
    depth layer (thirds of the true inverse-depth range).

    Parameters
    ----------
    out_dir : str or Path
    scenes, config, seed, size, quick
        As in :func:`cor_sensitivity`, but the default scene is :data:`PSF_SCENE`
        (three depth layers); only the first scene is used.
    depths : sequence of float, optional
        Depths in metres (``inf`` allowed); default :data:`PSF_DEPTHS`.
    progress : callable(str), optional

    Returns
    -------
    dict with ``csv`` (``psf_depth.csv``: ``lens, pixel_x, pixel_y, depth_m,
    metric, value`` with ``centroid_dx_px``, ``centroid_dy_px``,
    ``centroid_shift_px`` (to the PSF at infinity), ``spread_px`` (RMS radius
    about the centroid)), ``csv_deblur`` (``psf_depth_deblur.csv``: ``model,
    model_depth_m, region, metric, value``), ``figure``, ``figure_deblur``.
    """
    scenes = (PSF_SCENE,) if scenes is None else scenes
    scenes, seed, size = _setup(scenes, config, seed, size, quick)
    depths = _floats(PSF_DEPTHS if depths is None else depths, "depths", 1e-3, math.inf)
    iters = QUICK_NONBLIND_MAX_ITER if quick else ORACLE_MAX_ITER
    say = _say(progress)
    t0 = time.perf_counter()
    cap = make_capture(load_scene(scenes[0]), config=config, seed=seed, size=size)
    rig, traj = cap.rig, cap.truth.trajectory
    rows, patches = [], {}
    with output_folder(out_dir) as tmp:
        for k in LENSES:
            lens = rig.lens(k)
            poses, w = traj.poses_in(lens.exposure)
            c = lens_cor(rig.cor, rig.lens_baseline(k))
            points = [
                ("centre", (lens.width // 2, lens.height // 2)),
                ("corner", (lens.width // 4, lens.height // 4)),
            ]
            for _name, (px, py) in points:
                x = np.array([[px, py]], float)
                ref = w @ map_pixels(x, math.inf, poses, lens.K, c)[:, 0]
                disp = [map_pixels(x, z, poses, lens.K, c)[:, 0] for z in depths]
                radius = int(math.ceil(max(np.abs(d - x).max() for d in disp))) + 2
                for z, d in zip(depths, disp, strict=True):
                    cen = w @ d
                    spread = math.sqrt(float(w @ np.sum((d - cen) ** 2, axis=1)))
                    rows += [
                        (k, px, py, z, "centroid_dx_px", float(cen[0] - px)),
                        (k, px, py, z, "centroid_dy_px", float(cen[1] - py)),
                        (k, px, py, z, "centroid_shift_px", float(np.linalg.norm(cen - ref))),
                        (k, px, py, z, "spread_px", spread),
                    ]
                    op = LensBlur(
                        lens, np.full(lens.shape, z, np.float32), poses, w, c, cache_maps=False
                    )
                    patches[(k, px, py, z)] = op.psf([(px, py)], radius)[0]
            say(f"PSFs {k}: {time.perf_counter() - t0:.1f} s")
        write_csv(
            tmp / "psf_depth.csv",
            ("lens", "pixel_x", "pixel_y", "depth_m", "metric", "value"),
            rows,
        )
        _psf_figure(patches, depths, tmp / "psf_depth.png", rig, config)
        # (d): constant-depth models, non-blind, narrow lens
        t = cap.truth
        zt = t.depth_narrow
        seen = ~np.asarray(t.masks["disoccluded_narrow"], bool)
        b = BORDER
        core = np.zeros_like(seen)
        core[b:-b, b:-b] = True
        valid = seen & core
        # layers: thirds of the inverse-depth (disparity) range of the true depth
        inv = 1.0 / zt
        lo, hi = float(inv[valid].min()), float(inv[valid].max())
        c1, c2 = hi - (hi - lo) / 3, hi - 2 * (hi - lo) / 3
        regions = {
            "near": valid & (inv >= c1),
            "middle": valid & (inv < c1) & (inv >= c2),
            "far": valid & (inv < c2),
        }
        models = [("true depth", math.nan, zt)]
        for name, m in regions.items():
            if m.any():
                z0 = float(np.median(zt[m]))
                models.append((f"constant ({name})", z0, np.full_like(zt, z0)))
        drows = []
        for label, z0, z in models:
            tt = time.perf_counter()
            x = nonblind_deblur(cap, "narrow", depth=z, max_iter=iters)
            for region, m in regions.items():
                if m.any():
                    mse = float(np.mean((x[m].astype(np.float64) - t.narrow[m]) ** 2))
                    v = math.inf if mse == 0 else -10 * math.log10(mse)
                    drows.append((label, z0, region, "psnr", v))
            drows.append((label, z0, "all", "psnr", psnr(x, t.narrow, border=BORDER)))
            say(f"deblur with {label}: {time.perf_counter() - tt:.1f} s")
        write_csv(
            tmp / "psf_depth_deblur.csv",
            ("model", "model_depth_m", "region", "metric", "value"),
            drows,
        )
        plt = pyplot()
        fig, ax = plt.subplots(figsize=(7, 4))
        labels = [m[0] for m in models]
        regs = [r for r in regions if regions[r].any()] + ["all"]
        width = 0.8 / len(labels)
        for i, label in enumerate(labels):
            vals = [next(r[4] for r in drows if r[0] == label and r[2] == g) for g in regs]
            ax.bar(np.arange(len(regs)) + i * width, vals, width, label=label)
        ax.set_xticks(np.arange(len(regs)) + 0.4 - width / 2)
        ax.set_xticklabels([f"{g} layer" if g != "all" else "whole image" for g in regs])
        ax.set_ylabel("PSNR (dB)")
        lo = min(r[4] for r in drows)
        ax.set_ylim(max(0.0, lo - 3), None)
        ax.legend(fontsize=8)
        ax.set_title(
            f"Fig. S1(d): non-blind, true MDF and COR; true vs constant depth\n"
            f"{scenes[0]}, narrow lens, {config}, {size[0]}x{size[1]}",
            fontsize=9,
        )
        fig.tight_layout()
        save_png(fig, tmp / "psf_depth_deblur.png")
        write_json(
            tmp / "run.json",
            {
                "command": "psf",
                "scene": scenes[0],
                "config": config,
                "seed": seed,
                "size": size,
                "quick": quick,
                "depths_m": depths,
                "cor": rig.cor,
                "wall_s": time.perf_counter() - t0,
            },
        )
    out = Path(out_dir)
    return {
        "csv": out / "psf_depth.csv",
        "csv_deblur": out / "psf_depth_deblur.csv",
        "figure": out / "psf_depth.png",
        "figure_deblur": out / "psf_depth_deblur.png",
        "rows": rows,
        "deblur_rows": drows,
    }


def _psf_figure(patches, depths, path, rig, config):
    plt = pyplot()
    keys = sorted({(k, px, py) for k, px, py, _ in patches}, key=lambda t: (LENSES.index(t[0]),))
    fig, axes = plt.subplots(
        len(keys), len(depths), figsize=(1.7 * len(depths) + 1, 1.8 * len(keys)), squeeze=False
    )
    for i, (k, px, py) in enumerate(keys):
        for j, z in enumerate(depths):
            p = patches[(k, px, py, z)]
            ax = axes[i, j]
            ax.imshow(p / max(float(p.max()), 1e-12), cmap="magma", interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            if i == 0:
                ax.set_title("Z = inf" if math.isinf(z) else f"Z = {z:g} m", fontsize=9)
            if j == 0:
                ax.set_ylabel(f"{k}\n({px}, {py})", fontsize=8)
    fig.suptitle(
        f"Fig. S1(b): PSF against depth, {config}, COR {np.round(rig.cor, 2).tolist()} m",
        fontsize=9,
    )
    fig.tight_layout()
    save_png(fig, path)


# ----------------------------------------------------------------------- S3
def _lattice(poses, mdf, step) -> dict:
    idx = np.rint(np.asarray(poses) / step).astype(np.int64)
    out = defaultdict(float)
    for i, w in zip(map(tuple, idx), np.asarray(mdf, float), strict=True):
        out[i] += w
    return out


def mdf_errors(truth, est_poses, est_mdf, rig) -> dict:
    """Errors of estimated MDFs against the true ones.

    Parameters
    ----------
    truth : dualdeblur.synth.Truth
    est_poses : (N, 3) rotation vectors (radians); est_mdf : {"narrow", "wide": (N,)}
    rig : Rig

    Returns
    -------
    dict (lens, metric) -> float
        ``mdf_l1`` (L1 distance of the normalised MDFs on the pose lattice,
        0-2), ``centroid_px`` (distance of the mean poses, as image motion at
        the centre of the lens with the larger focal length, pixels), and
        ``("pair", "drift_px")``: the error of the narrow-minus-wide mean pose,
        the relative shift the DL prior is there to remove (Claim 1).
    """
    step = grid_steps(rig, 1.0)
    f = rig.max_focal_px
    out, cent = {}, {}
    for k in LENSES:
        wt = np.asarray(getattr(truth, f"mdf_{k}"), float)
        we = np.asarray(est_mdf[k], float)
        wt, we = wt / wt.sum(), we / we.sum()
        a, b = _lattice(truth.poses, wt, step), _lattice(est_poses, we, step)
        out[(k, "mdf_l1")] = float(
            sum(abs(a.get(i, 0.0) - b.get(i, 0.0)) for i in set(a) | set(b))
        )
        ct, ce = wt @ truth.poses, we @ np.asarray(est_poses)
        cent[k] = (ct, ce)
        out[(k, "centroid_px")] = float(f * np.linalg.norm((ce - ct)[:2]))
    dt = cent["narrow"][0] - cent["wide"][0]
    de = cent["narrow"][1] - cent["wide"][1]
    out[("pair", "drift_px")] = float(f * np.linalg.norm((de - dt)[:2]))
    return out


def prior_effect(
    out_dir,
    *,
    scenes: Sequence[str] | None = None,
    config: str = "narrow-wide",
    seed: int = 0,
    size: tuple[int, int] | None = None,
    quick: bool = False,
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Fig. S3: MDF and image error of DL-BMD with and without the DL prior (blind).

    Parameters
    ----------
    out_dir : str or Path
    scenes, config, seed, size, quick
        As in :func:`cor_sensitivity` (equal exposure windows).
    progress : callable(str), optional

    Returns
    -------
    dict with ``csv``, ``figure``, ``rows``
        CSV columns ``scene, variant, lens, metric, value``; ``variant`` is
        ``dl-bmd`` (with the prior) or ``dl-bmd-noprior``; metrics those of
        :func:`dualdeblur.bench.harness.score` and of :func:`mdf_errors`.
    """
    scenes, seed, size = _setup(scenes, config, seed, size, quick)
    say = _say(progress)
    settings = bench_settings(blur_for_size(size), quick=quick, seed=seed)
    variants = ("dl-bmd", "dl-bmd-noprior")
    rows, shown = [], {}
    t0 = time.perf_counter()
    with output_folder(out_dir) as tmp:
        for sc in scenes:
            cap = make_capture(load_scene(sc), config=config, seed=seed, size=size)
            for v in variants:
                est = run_methods(cap, {v: METHODS[v]}, settings=settings)[v]
                for (lens, metric), val in score(cap, est).items():
                    rows.append((sc, v, lens, metric, val))
                mdf = {k: est.extra[f"mdf_{k}"] for k in LENSES}
                for (lens, metric), val in mdf_errors(
                    cap.truth, est.extra["poses"], mdf, cap.rig
                ).items():
                    rows.append((sc, v, lens, metric, val))
                if sc == scenes[0]:
                    shown[v] = est
                say(f"{sc} {v}: {est.seconds:.1f} s (elapsed {time.perf_counter() - t0:.0f} s)")
            if sc == scenes[0]:
                shown["_capture"] = cap
        write_csv(tmp / "prior_effect.csv", ("scene", "variant", "lens", "metric", "value"), rows)
        _prior_figure(shown, tmp / "prior_effect.png", rows, scenes[0])
        write_json(
            tmp / "run.json",
            {
                "command": "prior",
                "scenes": scenes,
                "config": config,
                "seed": seed,
                "size": size,
                "quick": quick,
                "wall_s": time.perf_counter() - t0,
            },
        )
    out = Path(out_dir)
    return {"csv": out / "prior_effect.csv", "figure": out / "prior_effect.png", "rows": rows}


def _prior_figure(shown, path, rows, scene):
    from ..report import mdf_image

    plt = pyplot()
    cap = shown.pop("_capture")
    t = cap.truth
    step = grid_steps(cap.rig, 1.0)
    fig, axes = plt.subplots(2, 5, figsize=(17, 6.8))
    h, w = t.wide.shape[:2]
    ys, xs = slice(h // 4, h // 4 + h // 2), slice(w // 4, w // 4 + w // 2)

    def val(v, lens, metric):
        return next(
            (
                r[4]
                for r in rows
                if r[0] == scene and r[1] == v and r[2] == lens and r[3] == metric
            ),
            math.nan,
        )

    for row, k in enumerate(LENSES):
        mdfs = [("true MDF", t.poses, getattr(t, f"mdf_{k}"))]
        for v, est in shown.items():
            mdfs.append((v, est.extra["poses"], est.extra[f"mdf_{k}"]))
        # a common extent so that shifts show
        allp = np.concatenate([m[1] for m in mdfs])
        for col, (label, p, m) in enumerate(mdfs):
            pp = np.concatenate([allp, p])
            mm = np.concatenate([np.zeros(len(allp)), m])
            img, ext = mdf_image(pp, mm, step)
            ax = axes[row, col]
            ax.imshow(img, cmap="magma", extent=ext, interpolation="nearest")
            title = f"{k}: {label}"
            if label != "true MDF":
                title += (
                    f"\nL1 {val(label, k, 'mdf_l1'):.2f}, "
                    f"centroid {val(label, k, 'centroid_px'):.1f} px"
                )
            ax.set_title(title, fontsize=8)
            ax.set_xlabel("pan (grid steps)", fontsize=7)
        ax = axes[row, 3]
        ax.imshow(np.clip(t.wide[ys, xs] if k == "wide" else t.narrow[ys, xs], 0, 1))
        ax.set_title(f"{k}: truth (centre crop)", fontsize=8)
        ax.axis("off")
        ax = axes[row, 4]
        pair = [np.clip(getattr(est, k)[ys, xs], 0, 1) for est in shown.values()]
        ax.imshow(np.concatenate(pair, axis=1))
        ax.set_title(
            f"{k}: " + " | ".join(f"{v} {val(v, k, 'psnr'):.2f} dB" for v in shown), fontsize=8
        )
        ax.axis("off")
    drift = " | ".join(f"{v} {val(v, 'pair', 'drift_px'):.1f} px" for v in shown)
    fig.suptitle(
        f"Fig. S3: effect of the DL prior (blind DL-BMD), {scene}; relative narrow-wide MDF "
        f"drift: {drift}",
        fontsize=10,
    )
    fig.tight_layout()
    save_png(fig, path)
