"""One harness that runs every method on the same simulated captures.

A *method* is a function ``(capture, settings) -> Estimate``: it sees the
blurred pair, the rig (with the centre of rotation reset to the optical
centre for blind methods: the true COR is part of the truth) and, for the
oracle only, the truth. :data:`METHODS` holds the methods of the paper's
evaluation (DESIGN.md §3, "Baselines"):

``"blurred"``
    The input as it is; depth from the blurred pair
    (:func:`dualdeblur.solve.depth.estimate_depth`).
``"oracle"``
    Non-blind TV deblurring (:func:`dualdeblur.solve.latent.tv_deblur`, TV
    weight TV_WEIGHT (S2f), RGB, exact adjoint, :data:`ORACLE_MAX_ITER` ADMM
    iterations) with the **true** MDF (on the truth's pose grid), depth and
    COR; depth from the deblurred pair.
``"homography"``
    The normal-camera method: DL-BMD's driver with the homography model
    (``l_b = l_c = 0``, no depth) on each lens alone, without the DL prior
    (Remarks 1-3); depth from the deblurred pair.
``"dl-bmd-noprior"``
    DL-BMD without the DL prior (Fig. S3).
``"l0-uniform"``
    One uniform kernel per image (Pan et al. 2014,
    :func:`dualdeblur.baselines.l0_uniform.l0_blind_deblur`) on each image
    alone; depth from the deblurred pair.
``"dl-bmd"``
    DL-BMD with its defaults (:func:`dualdeblur.pipeline.deblur`).

On request also variants (``"dl-bmd-simplex"``, ``"dl-bmd-roll"``, ...; see
:data:`METHODS`), among them ``"dl-bmd-true-cor"``: DL-BMD with the COR held
at the truth (an oracle for what the COR step could give),
``"dl-bmd-true-cor-exact"`` the same with the exact adjoint in the latent step
(:class:`dualdeblur.blur.WarpAdjoint` is poor far from the optical centre, see
:func:`nonblind_deblur`), and ``"dl-bmd-true-depth-cor"`` with the depth held
at the truth as well (what a right depth and COR could give the MDF and latent
steps); ``"dl-bmd-cor"`` runs the paper's COR step, ``"dl-bmd-cor-compensated"``
the compensated one (``Settings.cor_compensate``).

Every method reports what comes out; nothing here is tuned per method.
:func:`score` computes the paper's metrics against the truth.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from ..blur import LensBlur, WarpAdjoint
from ..geometry import lens_cor
from ..metrics import (
    bad_pixel_ratio,
    depth_psnr,
    depth_rmse,
    ifc,
    psnr,
    psnr_aligned,
    psnr_pose_aligned,
    psnr_rotation_aligned,
    ssim,
    vif,
)
from ..pipeline import Settings, Steps, deblur
from ..solve.depth import estimate_depth
from ..solve.latent import TV_WEIGHT, tv_deblur
from ..synth import DEFAULT_BLUR_PX, Capture, simulate

__all__ = [
    "BORDER",
    "DEFAULT_SIZE",
    "IMAGE_METRICS",
    "TABLE_METHODS",
    "DEPTH_METRICS",
    "LENSES",
    "METHODS",
    "MIN_SIDE",
    "QUICK_SIZE",
    "Estimate",
    "bench_settings",
    "blur_for_size",
    "make_capture",
    "nonblind_deblur",
    "pair_depth",
    "pipeline_method",
    "run_methods",
    "score",
]

LENSES = ("narrow", "wide")

#: Pixels cropped from every side before any metric: the blur model replicates
#: the image border, which is not part of the scene.
BORDER = 8
#: Image metrics per lens, in the order of the tables.
IMAGE_METRICS = (
    "psnr",
    "psnr_aligned",
    "psnr_rotation_aligned",
    "psnr_pose_aligned",
    "ssim",
    "ifc",
    "vif",
)
#: Depth metrics of the narrow view: PSNR (dB, peak = true depth range), RMSE
#: (metres) and the share of pixels off by more than 5 % of the true depth.
DEPTH_METRICS = ("depth_psnr", "depth_rmse", "bad_pixel_ratio")
#: Smallest image side: VIF's 4-scale pyramid needs 72 px after the border crop.
MIN_SIDE = 72 + 2 * BORDER

#: Default image size (width, height) of both views for the full benchmarks,
#: chosen from measured run times so that Table S1 (3 scenes x 3 configurations
#: + the unconstrained protocol = 12 captures, all six methods) fits in an hour
#: on 2 cores. Measured at commit d7d0275 on an idle 2-core machine, wall
#: seconds per capture: motorcycle narrow-wide oracle 1.4 (fast adjoint; about
#: 6 with the exact one), l0-uniform 0.7, homography 37, dl-bmd 40,
#: dl-bmd-noprior 39 (about 125 s); layers-astronaut unconstrained 190 s;
#: about 30 min for the table. The blind methods' time follows the pipeline
#: (its pose support above all): re-measure when it changes.
DEFAULT_SIZE = (192, 128)
#: Image size of the ``quick`` mode (tests, smoke runs).
QUICK_SIZE = (128, 96)
#: View width (pixels) at which :data:`dualdeblur.synth.DEFAULT_BLUR_PX` is the
#: blur: the default size of ``dualdeblur synth`` (half the 741 x 500 source).
REFERENCE_WIDTH = 370
#: The pose grid of the blind methods covers this many times the simulated blur
#: (the pipeline's own defaults: 30 px grid for 15 px blur).
GRID_MARGIN = 2.0
#: The same in the quick mode (smaller grid, faster).
QUICK_GRID_MARGIN = 1.5
#: ADMM iterations of the oracle's non-blind deblurring (tv_deblur's default).
ORACLE_MAX_ITER = 20
#: ADMM iterations of the non-blind runs of the analyses in their quick mode.
QUICK_NONBLIND_MAX_ITER = 10


# ----------------------------------------------------------------------- settings
def blur_for_size(size: tuple[int, int]) -> float:
    """Largest blur (pixels, narrow lens) of a view of ``size``.

    The blur of ``dualdeblur synth`` (:data:`dualdeblur.synth.DEFAULT_BLUR_PX`
    at its default 370-px-wide views) scaled to the view width: the same hand
    shake seen by a sensor with fewer pixels.

    Parameters
    ----------
    size : (width, height), pixels

    Returns
    -------
    float, pixels
    """
    return DEFAULT_BLUR_PX * size[0] / REFERENCE_WIDTH


def bench_settings(blur_px: float, *, quick: bool = False, seed: int = 0) -> Settings:
    """Base DL-BMD settings of the benchmarks.

    Parameters
    ----------
    blur_px : float, pixels
        Simulated blur on the narrow lens; the pose grid covers
        ``GRID_MARGIN * blur_px``.
    quick : bool
        Two scales a factor 2 apart, one iteration each (the last in RGB),
        five ADMM iterations per latent step and a pose grid of
        ``QUICK_GRID_MARGIN * blur_px``: for tests and smoke runs only.
    seed : int
        Seed of the pipeline's pixel subsampling.

    Returns
    -------
    Settings
        The paper's defaults (5 scales x 6 iterations, ...) unless ``quick``.
    """
    max_blur = max(2.0, (QUICK_GRID_MARGIN if quick else GRID_MARGIN) * float(blur_px))
    if quick:
        return Settings(
            n_scales=2,
            scale_factor=0.5,
            iterations=1,
            rgb_iterations=1,
            max_blur_px=max_blur,
            latent_max_iter=5,
            seed=seed,
        )
    return Settings(max_blur_px=max_blur, seed=seed)


def check_size(size) -> tuple[int, int]:
    """``(width, height)`` as ints, refusing sizes the metrics cannot score."""
    try:
        w, h = (int(v) for v in size)
    except (TypeError, ValueError):
        raise ValueError(f"size must be (width, height) in pixels, got {size!r}") from None
    if min(w, h) < MIN_SIDE:
        raise ValueError(
            f"size {w}x{h} is too small: the metrics need at least {MIN_SIDE} px on each side "
            f"(VIF after a {BORDER} px border); use e.g. --size {QUICK_SIZE[0]}x{QUICK_SIZE[1]}"
        )
    return w, h


def make_capture(
    scene,
    *,
    config: str = "narrow-wide",
    protocol: str = "standard",
    seed: int = 0,
    size: tuple[int, int] = DEFAULT_SIZE,
    blur_px: float | None = None,
    noise: float | None = None,
) -> Capture:
    """Simulate the capture of a bundled scene that every method then sees.

    Parameters
    ----------
    scene : dualdeblur.data.Scene
    config : {"narrow-narrow", "narrow-wide", "wide-wide"}
    protocol : {"standard", "unconstrained"}
        ``"unconstrained"`` draws the exposure overlap and COR from ``seed``.
    seed : int
        ``rng`` of :func:`dualdeblur.synth.simulate` as it is, so that
        ``dualdeblur synth --scene S --config C --seed N --size W H --blur-px B``
        makes the same capture.
    size : (width, height), pixels
    blur_px : float, optional
        Default :func:`blur_for_size`.
    noise : float, optional
        Noise standard deviation, grey levels of 255; default synth's.

    Returns
    -------
    Capture
    """
    kw = {} if noise is None else {"noise": float(noise)}
    return simulate(
        scene.image,
        scene.depth,
        config=config,
        blur_px=blur_for_size(size) if blur_px is None else float(blur_px),
        rng=int(seed),
        protocol=protocol,
        size=tuple(size),
        valid=scene.valid,
        **kw,
    )


# ----------------------------------------------------------------------- estimate
@dataclass
class Estimate:
    """What a method returns.

    Attributes
    ----------
    narrow, wide : (H, W, 3) float32 ndarray in [0, 1]
        The restored images.
    depth_narrow, depth_wide : (H, W) float32 ndarray, metres
    depth_source : {"method", "pair"}
        ``"method"``: the method's own depth; ``"pair"``: estimated from the
        method's output pair with :func:`pair_depth` (methods with no depth).
    extra : dict
        Method-specific outputs (``cor``, ``poses``, ``mdf_narrow``,
        ``mdf_wide``, ``timings``, ``kernel_narrow``, ...).
    seconds : float
        Wall time of the method (set by :func:`run_methods`).
    """

    narrow: np.ndarray
    wide: np.ndarray
    depth_narrow: np.ndarray
    depth_wide: np.ndarray
    depth_source: str = "pair"
    extra: dict = field(default_factory=dict)
    seconds: float = float("nan")


MethodFn = Callable[[Capture, Settings], Estimate]


def _rgb(img) -> np.ndarray:
    a = np.asarray(img, np.float32)
    if a.ndim == 2:
        a = np.repeat(a[..., None], 3, axis=2)
    return np.clip(a, 0.0, 1.0).astype(np.float32)


def pair_depth(capture: Capture, narrow, wide, settings: Settings | None = None):
    """Depth of both views from an image pair (DL-BMD's depth step, once).

    Parameters
    ----------
    capture : Capture
        For the rig.
    narrow, wide : (H, W, 3) float32 in [0, 1]
    settings : Settings, optional
        For the depth bounds.

    Returns
    -------
    depth_narrow, depth_wide : (H, W) float32 ndarray, metres
    """
    bounds = (settings or Settings()).depth_bounds
    est = estimate_depth(narrow, wide, capture.rig, depth_bounds=bounds)
    return est.narrow, est.wide


def _blind_rig(capture: Capture):
    """The rig a blind method sees: the COR is unknown (its start, the optical centre)."""
    return capture.rig.with_cor(np.zeros(3))


def _truth(capture: Capture):
    if capture.truth is None:
        raise ValueError("this method needs a simulated capture with truth (Capture.truth)")
    return capture.truth


def nonblind_deblur(
    capture: Capture,
    which: str,
    *,
    cor=None,
    depth=None,
    poses=None,
    mdf=None,
    tv_weight: float = TV_WEIGHT,
    max_iter: int = ORACLE_MAX_ITER,
    blurred=None,
    fast_adjoint: bool = False,
) -> np.ndarray:
    """Non-blind TV deblurring of one lens with the true model, parts replaced.

    Parameters
    ----------
    capture : Capture
        With truth.
    which : {"narrow", "wide"}
    cor : (3,) metres, wide frame, optional
        Default the true COR.
    depth : (H, W) float32 metres, optional
        Default the lens's true depth.
    poses : (N, 3) radians, optional; mdf : (N,), optional
        Default the true MDF on the truth's pose grid.
    tv_weight : float
        TV weight for images in [0, 1] (default :data:`TV_WEIGHT`, S2f).
    max_iter : int
        ADMM iterations.
    blurred : (H, W, 3) float32, optional
        Default the capture's blurred image of that lens.
    fast_adjoint : bool
        Use :class:`dualdeblur.blur.WarpAdjoint` (forward warp as the
        adjoint, as the pipeline's latent step does by default) instead of
        the exact adjoint. Off: on unconstrained captures with a far COR the
        approximate adjoint is 15-30 % off the exact one and the ADMM
        diverges (a wide view restored to 5 dB instead of 36 dB, layers-astronaut,
        seed 0, 192x128); the exact adjoint costs about 3 s per lens there.

    Returns
    -------
    (H, W, 3) float32 ndarray in [0, 1]
    """
    t = _truth(capture)
    rig = capture.rig if cor is None else capture.rig.with_cor(cor)
    depth = getattr(t, f"depth_{which}") if depth is None else depth
    poses = t.poses if poses is None else poses
    mdf = getattr(t, f"mdf_{which}") if mdf is None else mdf
    op = LensBlur.from_rig(rig, which, depth, poses, mdf, cache_maps=True)
    b = getattr(capture, which) if blurred is None else blurred
    x = tv_deblur(
        WarpAdjoint(op) if fast_adjoint else op, b, tv_weight=tv_weight, max_iter=max_iter
    )
    return _rgb(x)


# ----------------------------------------------------------------------- methods
def method_blurred(capture: Capture, settings: Settings) -> Estimate:
    """The blurred input; depth from the blurred pair."""
    n, w = _rgb(capture.narrow), _rgb(capture.wide)
    zn, zw = pair_depth(capture, n, w, settings)
    return Estimate(n, w, zn, zw, "pair")


def method_oracle(capture: Capture, settings: Settings) -> Estimate:
    """Non-blind TV deblurring with the true MDF, depth and COR (RGB, TV_WEIGHT)."""
    out = {k: nonblind_deblur(capture, k, tv_weight=TV_WEIGHT) for k in LENSES}
    zn, zw = pair_depth(capture, out["narrow"], out["wide"], settings)
    return Estimate(out["narrow"], out["wide"], zn, zw, "pair")


def _true_depth_step(truth) -> Callable:
    """A depth step that sets both lenses' depth to the truth at the current scale."""

    def step(state, settings) -> None:
        for k in LENSES:
            h, w = state["blurred_grey"][k].shape
            z = getattr(truth, f"depth_{k}")
            state["depth"][k] = cv2.resize(z, (w, h), interpolation=cv2.INTER_NEAREST)
        state["depth_wide_measured"] = np.ones(state["depth"]["wide"].shape, bool)

    return step


def pipeline_method(
    name: str = "dl-bmd", *, true_cor: bool = False, true_depth: bool = False, **overrides
) -> MethodFn:
    """A method that runs :func:`dualdeblur.pipeline.deblur` with settings overridden.

    Parameters
    ----------
    name : str
        For the docstring of the returned function.
    true_cor : bool
        Start the COR at the truth instead of the optical centre (an oracle
        diagnostic: with the COR step off, as by default, it stays there).
    true_depth : bool
        Replace the depth step by the true depth of both lenses (resized to
        each scale; an oracle diagnostic). The centring still moves the
        latent images, so the held depth is off their gauge by the MDFs'
        mean pose (a few pixels at depth edges).
    **overrides
        Fields of :class:`dualdeblur.pipeline.Settings` replaced in the base
        settings (e.g. ``prior="none"``, ``estimate_cor=False``,
        ``model="homography"``).

    Returns
    -------
    callable(capture, settings) -> Estimate
        Blind: the rig's COR is reset to the optical centre first (unless
        ``true_cor``). With
        ``model="homography"`` (no depth) the depth is estimated from the
        deblurred pair.
    """

    def run(capture: Capture, settings: Settings) -> Estimate:
        s = replace(settings, **overrides)
        rig = capture.rig.with_cor(_truth(capture).cor) if true_cor else _blind_rig(capture)
        steps = Steps(depth=_true_depth_step(_truth(capture))) if true_depth else None
        res = deblur(capture.narrow, capture.wide, rig, settings=s, steps=steps)
        n, w = _rgb(res.narrow), _rgb(res.wide)
        extra = {
            "cor": res.cor,
            "poses": res.poses,
            "mdf_narrow": res.mdf_narrow,
            "mdf_wide": res.mdf_wide,
            "timings": dict(res.timings),
        }
        if s.model == "homography":
            zn, zw = pair_depth(capture, n, w, s)
            return Estimate(n, w, zn, zw, "pair", extra)
        return Estimate(n, w, res.depth_narrow, res.depth_wide, "method", extra)

    run.__name__ = f"method_{name.replace('-', '_')}"
    run.__doc__ = f"{name}: pipeline.deblur with Settings overrides {overrides or 'none'}."
    return run


def l0_kernel_size(settings: Settings) -> int:
    """Odd kernel side (pixels) of the uniform baseline: the blind grid's blur range."""
    return max(3, int(math.ceil(settings.max_blur_px)) | 1)


def method_l0_uniform(capture: Capture, settings: Settings) -> Estimate:
    """Uniform-kernel L0 blind deblurring (Pan et al. 2014) of each image alone (its defaults)."""
    from ..baselines.l0_uniform import l0_blind_deblur

    ks = l0_kernel_size(settings)
    out, extra = {}, {}
    for k in LENSES:
        res = l0_blind_deblur(_rgb(getattr(capture, k)), ks)
        out[k] = _rgb(res.image)
        extra[f"kernel_{k}"] = res.kernel
    zn, zw = pair_depth(capture, out["narrow"], out["wide"], settings)
    return Estimate(out["narrow"], out["wide"], zn, zw, "pair", extra)


#: The methods of the evaluation, in table order.
METHODS: dict[str, MethodFn] = {
    "blurred": method_blurred,
    "oracle": method_oracle,
    "homography": pipeline_method("homography", model="homography", prior="none"),
    "dl-bmd-noprior": pipeline_method("dl-bmd-noprior", prior="none"),
    "l0-uniform": method_l0_uniform,
    "dl-bmd": pipeline_method("dl-bmd"),
    "dl-bmd-l0-start": pipeline_method("dl-bmd-l0-start", start="uniform"),
    "dl-bmd-simplex": pipeline_method("dl-bmd-simplex", mdf_constraint="simplex"),
    "dl-bmd-roll": pipeline_method("dl-bmd-roll", max_roll_px=None),
    "dl-bmd-plain-prior": pipeline_method("dl-bmd-plain-prior", prior="plain"),
    "dl-bmd-prior-focal": pipeline_method("dl-bmd-prior-focal", prior_focal=True),
    "dl-bmd-true-cor": pipeline_method("dl-bmd-true-cor", true_cor=True),
    "dl-bmd-cor": pipeline_method("dl-bmd-cor", estimate_cor=True),
    "dl-bmd-cor-compensated": pipeline_method(
        "dl-bmd-cor-compensated", estimate_cor=True, cor_compensate=True
    ),
    "dl-bmd-true-cor-exact": pipeline_method(
        "dl-bmd-true-cor-exact", true_cor=True, fast_adjoint=False
    ),
    "dl-bmd-true-depth-cor": pipeline_method(
        "dl-bmd-true-depth-cor", true_cor=True, true_depth=True, fast_adjoint=False
    ),
}
#: The methods ``table-s1`` runs by default (the paper's table; the others on request).
TABLE_METHODS = ("blurred", "oracle", "homography", "dl-bmd-noprior", "l0-uniform", "dl-bmd")


def _resolve(methods) -> dict[str, MethodFn]:
    if isinstance(methods, Mapping):
        out = dict(methods)
    else:
        if isinstance(methods, str):
            methods = [methods]
        out = {}
        for m in methods:
            if m not in METHODS:
                raise ValueError(f"unknown method {m!r}; expected one of {', '.join(METHODS)}")
            out[m] = METHODS[m]
    if not out:
        raise ValueError("no method to run; give at least one of " + ", ".join(METHODS))
    for name, fn in out.items():
        if not callable(fn):
            raise TypeError(f"method {name!r} must be callable(capture, settings)")
    return out


def run_methods(
    capture: Capture,
    methods: Iterable[str] | Mapping[str, MethodFn] = tuple(METHODS),
    *,
    settings: Settings | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Estimate]:
    """Run methods on one capture.

    Parameters
    ----------
    capture : Capture
        A simulated capture (the oracle needs its truth).
    methods : sequence of str, or mapping name -> callable(capture, settings)
        Names from :data:`METHODS`, or methods of one's own.
    settings : Settings, optional
        Base settings of the DL-BMD methods (and the kernel size of
        ``"l0-uniform"``); default :func:`bench_settings` for the capture's
        simulated blur.
    progress : callable(str), optional
        Called with one line per method: ``"<name>: <seconds> s"``.

    Returns
    -------
    dict name -> Estimate, in the order of ``methods``.
    """
    fns = _resolve(methods)
    if settings is None:
        blur = (capture.truth.info.get("blur_px") if capture.truth else None) or 15.0
        settings = bench_settings(blur)
    say = progress or (lambda msg: None)
    out = {}
    for name, fn in fns.items():
        t0 = time.perf_counter()
        est = fn(capture, settings)
        est.seconds = time.perf_counter() - t0
        out[name] = est
        say(f"{name}: {est.seconds:.1f} s")
    return out


# ----------------------------------------------------------------------- scores
def pose_aligned_psnr(capture: Capture, which: str, image, *, border: int = BORDER) -> float:
    """PSNR of one lens's image after the best camera pose about the true COR (dB).

    :func:`dualdeblur.metrics.psnr_pose_aligned` against the truth's view of
    lens ``which``, with its true depth and the true COR in that lens's frame:
    the score of a blind estimate, defined up to a global pose (docs/metrics.md).

    Parameters
    ----------
    capture : Capture
        With truth.
    which : {"narrow", "wide"}
    image : (H, W, 3) float ndarray in [0, 1]
        The lens's full-size image (an estimate, or the blurred view itself).
    border : int, pixels
        Cropped from every side first.

    Returns
    -------
    float
    """
    t = _truth(capture)
    cor = lens_cor(t.cor, capture.rig.lens_baseline(which))
    K = capture.rig.lens(which).K
    z = getattr(t, f"depth_{which}")
    return psnr_pose_aligned(image, getattr(t, which), K, z, cor, border=border)


def score(capture: Capture, estimate: Estimate, *, border: int = BORDER) -> dict:
    """The paper's metrics of one estimate against the truth.

    Parameters
    ----------
    capture : Capture
        With truth.
    estimate : Estimate
    border : int, pixels
        Cropped from every side first.

    Returns
    -------
    dict (lens, metric) -> float
        ``("narrow" | "wide", m)`` for ``m`` in :data:`IMAGE_METRICS`, and
        ``("narrow", m)`` for ``m`` in :data:`DEPTH_METRICS` over the pixels
        the source saw (``~truth.masks["disoccluded_narrow"]``); depth RMSE in
        metres, bad-pixel ratio in [0, 1]. Methods that estimate a COR (their
        ``extra["cor"]``) also get ``("rig", "cor_error_m")`` and
        ``("rig", "cor_start_error_m")`` (the start's, the optical centre), metres.
    """
    t = _truth(capture)
    out = {}
    for k in LENSES:
        e, r = getattr(estimate, k), getattr(t, k)
        out[(k, "psnr")] = psnr(e, r, border=border)
        out[(k, "psnr_aligned")] = psnr_aligned(e, r, border=border)
        K = capture.rig.lens(k).K
        out[(k, "psnr_rotation_aligned")] = psnr_rotation_aligned(e, r, K, border=border)
        out[(k, "psnr_pose_aligned")] = pose_aligned_psnr(capture, k, e, border=border)
        out[(k, "ssim")] = ssim(e, r, border=border)
        out[(k, "ifc")] = ifc(e, r, border=border)
        out[(k, "vif")] = vif(e, r, border=border)
    seen = ~np.asarray(t.masks["disoccluded_narrow"], bool)
    z, zt = estimate.depth_narrow, t.depth_narrow
    out[("narrow", "depth_psnr")] = depth_psnr(z, zt, mask=seen, border=border)
    out[("narrow", "depth_rmse")] = depth_rmse(z, zt, mask=seen, border=border)
    out[("narrow", "bad_pixel_ratio")] = bad_pixel_ratio(z, zt, mask=seen, border=border)
    if "cor" in estimate.extra and estimate.extra["cor"] is not None:
        # the blind methods start at the optical centre (_blind_rig)
        cor_t = np.asarray(t.cor, np.float64)
        out[("rig", "cor_error_m")] = float(np.linalg.norm(estimate.extra["cor"] - cor_t))
        out[("rig", "cor_start_error_m")] = float(np.linalg.norm(cor_t))
    return out
