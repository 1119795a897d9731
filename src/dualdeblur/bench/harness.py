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
    The pipeline's final non-blind step
    (:func:`dualdeblur.solve.natural.hyper_laplacian_deblur`, the weight of
    :func:`oracle_weight` for the capture's noise, its default exponent, RGB,
    exact adjoint, Fourier-preconditioned CG, at most :data:`ORACLE_MAX_ITER`
    iterations per penalty) with the **true**
    blur: the simulator's own trajectory samples in the lens's window as the
    poses (not the MDF gridded on the pose lattice, whose trilinear splat is a
    blurrier kernel than the simulator's), the true depth and COR; depth from
    the deblurred pair.
``"homography"``
    The normal-camera method: DL-BMD's driver with the homography model
    (:data:`dualdeblur.pipeline.HOMOGRAPHY`: no depth, ``l_b = l_c = 0``, no DL
    prior) on each lens alone (Remarks 1-3); depth from the deblurred pair.
``"dl-bmd-noprior"``
    DL-BMD without the DL prior (:data:`dualdeblur.pipeline.NO_PRIOR`, Fig. S3).
``"l0-uniform"``
    One uniform kernel per image (Pan et al. 2014,
    :func:`dualdeblur.baselines.l0_blind_deblur`) on each image alone; depth
    from the deblurred pair.
``"dl-bmd"``
    DL-BMD with its defaults (:func:`dualdeblur.pipeline.deblur`,
    :data:`dualdeblur.pipeline.DL_BMD`).

On request also (see :data:`METHODS`): ``"dl-bmd-plain-prior"`` (the paper's
plain DL prior, :data:`dualdeblur.pipeline.PLAIN_PRIOR`), ``"dl-bmd-cor"``
(the paper's COR step, :data:`dualdeblur.pipeline.WITH_COR`),
``"dl-bmd-true-cor"`` (DL-BMD with the COR held at the truth: an oracle for
what the COR step could give) and ``"dl-bmd-true-depth-cor"`` (the depth
held at the truth as well: what a right depth and COR could give the MDF and
latent steps).

Every method reports what comes out; nothing here is tuned per method.
:func:`score` computes the paper's metrics against the truth.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field, fields, is_dataclass, replace

import cv2
import numpy as np

from ..baselines import l0_blind_deblur
from ..blur import LensBlur
from ..camera import LENSES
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
from ..pipeline import DL_BMD, HOMOGRAPHY, NO_PRIOR, PLAIN_PRIOR, WITH_COR, Settings, Steps, deblur
from ..solve.depth import estimate_depth
from ..solve.latent import fourier_preconditioner
from ..solve.natural import HL_WEIGHT, hyper_laplacian_deblur
from ..synth import Capture
from .spec import BORDER, ORACLE_MAX_ITER, bench_settings, check_names, progress_fn

__all__ = [
    "DEPTH_METRICS",
    "IMAGE_METRICS",
    "METHODS",
    "TABLE_METHODS",
    "Estimate",
    "check_methods",
    "describe_steps",
    "l0_kernel_size",
    "nonblind_deblur",
    "oracle_weight",
    "pair_depth",
    "pipeline_method",
    "pose_aligned_psnr",
    "run_methods",
    "score",
]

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


#: The oracle's prior weight follows the capture's noise: ``HL_WEIGHT`` (measured at
#: 1/255) times ``max(sigma, ORACLE_NOISE_FLOOR) ** ORACLE_NOISE_POWER``, ``sigma``
#: in grey levels of 255 (docs/experiments/latent.md, "The oracle's weight and the noise").
ORACLE_NOISE_POWER = 1.5
ORACLE_NOISE_FLOOR = 0.4


def oracle_weight(noise_sigma_255: float) -> float:
    """The final step's prior weight for a capture of noise ``sigma`` (grey levels of 255)."""
    sigma = max(float(noise_sigma_255), ORACLE_NOISE_FLOOR)
    return HL_WEIGHT * sigma**ORACLE_NOISE_POWER


def nonblind_deblur(
    capture: Capture,
    which: str,
    *,
    cor=None,
    depth=None,
    poses=None,
    mdf=None,
    weight: float | None = None,
    max_iter: int = ORACLE_MAX_ITER,
    blurred=None,
) -> np.ndarray:
    """Non-blind deblurring of one lens by the final step, with the true model, parts replaced.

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
        Default the true motion: the truth's trajectory samples in the lens's
        exposure window with their time weights
        (:meth:`dualdeblur.trajectory.Trajectory.poses_in`, the simulator's own
        blur). Give both or neither.
    weight : float, optional
        Prior weight for images in [0, 1]; default :func:`oracle_weight` of the
        capture's noise (``truth.info["noise_sigma_255"]``, 1 if not recorded).
    max_iter : int
        Most iterations per penalty of the final step (its ``inner_iter``).
    blurred : (H, W, 3) float32, optional
        Default the capture's blurred image of that lens.

    Returns
    -------
    (H, W, 3) float32 ndarray in [0, 1]

    Notes
    -----
    The step is the pipeline's final one
    (:func:`dualdeblur.solve.natural.hyper_laplacian_deblur`) with the
    operator's exact adjoint, not the fast approximate one of the pipeline
    (:class:`dualdeblur.blur.WarpAdjoint`): with a COR far from the optical
    centre (the unconstrained protocol) the approximation is poor and the
    iteration can diverge.
    """
    t = _truth(capture)
    rig = capture.rig if cor is None else capture.rig.with_cor(cor)
    depth = getattr(t, f"depth_{which}") if depth is None else depth
    if weight is None:
        weight = oracle_weight(t.info.get("noise_sigma_255", 1.0))
    if (poses is None) != (mdf is None):
        raise ValueError("give both poses and mdf, or neither (the true motion)")
    if poses is None:
        poses, mdf = t.trajectory.poses_in(rig.lens(which).exposure)
    op = LensBlur.from_rig(rig, which, depth, poses, mdf, cache_maps=True)
    b = getattr(capture, which) if blurred is None else blurred
    x = hyper_laplacian_deblur(
        op,
        b,
        weight=weight,
        inner_iter=max_iter,
        preconditioner=lambda rho: fourier_preconditioner(op, rho),
    )
    return _rgb(x)


# ----------------------------------------------------------------------- methods
def _pair_estimate(capture: Capture, narrow, wide, settings: Settings, extra=None) -> Estimate:
    """The estimate of a method with no depth of its own: depth from its output pair."""
    zn, zw = pair_depth(capture, narrow, wide, settings)
    return Estimate(narrow, wide, zn, zw, "pair", {} if extra is None else extra)


def method_blurred(capture: Capture, settings: Settings) -> Estimate:
    """The blurred input; depth from the blurred pair."""
    return _pair_estimate(capture, _rgb(capture.narrow), _rgb(capture.wide), settings)


def method_oracle(capture: Capture, settings: Settings) -> Estimate:
    """The final non-blind step with the true MDF, depth and COR (RGB)."""
    out = {k: nonblind_deblur(capture, k) for k in LENSES}
    return _pair_estimate(capture, out["narrow"], out["wide"], settings)


def _true_depth_step(truth) -> Callable:
    """A depth step that sets both lenses' depth to the truth at the current scale.

    The true depth maps are resized (nearest) to the scale's images; the whole
    wide view counts as measured.
    """

    def true_depth_step(state, settings) -> None:
        depth = {}
        for k in LENSES:
            h, w = state.blurred_grey[k].shape
            z = getattr(truth, f"depth_{k}")
            depth[k] = cv2.resize(z, (w, h), interpolation=cv2.INTER_NEAREST)
        state.depth = depth
        state.depth_wide_measured = np.ones(depth["wide"].shape, bool)

    return true_depth_step


def describe_steps(steps: Steps) -> dict:
    """The step functions of ``steps`` by name, for records (``run.json``, docstrings).

    Returns
    -------
    dict stage -> str or None
        ``"depth_step"``, ``"CorStep(max_pixels=60000, ...)"``,
        ``"MdfStep(prior=window_prior)"``, ... (``None``: the stage is off).
    """
    return {name: _describe(fn) for name, fn in steps.items()}


def _describe(obj) -> str | None:
    if obj is None:
        return None
    if is_dataclass(obj) and not isinstance(obj, type):
        inner = ", ".join(f"{f.name}={_describe(getattr(obj, f.name))}" for f in fields(obj))
        return f"{type(obj).__name__}({inner})"
    return getattr(obj, "__name__", None) or repr(obj)


def pipeline_method(
    name: str = "dl-bmd",
    *,
    steps: Steps = DL_BMD,
    true_cor: bool = False,
    true_depth: bool = False,
) -> MethodFn:
    """A method that runs :func:`dualdeblur.pipeline.deblur` with the steps ``steps``.

    Parameters
    ----------
    name : str
        For the docstring of the returned function.
    steps : Steps
        The pipeline's step functions (:data:`dualdeblur.pipeline.DL_BMD`,
        :data:`~dualdeblur.pipeline.NO_PRIOR`, :data:`~dualdeblur.pipeline.HOMOGRAPHY`, ...).
    true_cor : bool
        Start the COR at the truth instead of the optical centre (an oracle
        diagnostic: without a COR step, as by default, it stays there).
    true_depth : bool
        Replace the depth step by the true depth of both lenses (resized to
        each scale; an oracle diagnostic). The centring still moves the
        latent images, so the held depth is off their gauge by the MDFs'
        mean pose (a few pixels at depth edges).

    Returns
    -------
    callable(capture, settings) -> Estimate
        Blind: the rig's COR is reset to the optical centre first (unless
        ``true_cor``). With no depth step (``steps.depth is None``, the
        normal camera) the depth is estimated from the deblurred pair.
    """
    if not isinstance(steps, Steps):
        raise TypeError(f"steps must be a dualdeblur.pipeline.Steps, got {type(steps).__name__}")

    def run(capture: Capture, settings: Settings) -> Estimate:
        rig = capture.rig.with_cor(_truth(capture).cor) if true_cor else _blind_rig(capture)
        used = replace(steps, depth=_true_depth_step(_truth(capture))) if true_depth else steps
        res = deblur(capture.narrow, capture.wide, rig, settings=settings, steps=used)
        n, w = _rgb(res.narrow), _rgb(res.wide)
        extra = {
            "cor": res.cor,
            "poses": res.poses,
            "mdf_narrow": res.mdf_narrow,
            "mdf_wide": res.mdf_wide,
            "timings": dict(res.timings),
        }
        if used.depth is None:
            return _pair_estimate(capture, n, w, settings, extra)
        return Estimate(n, w, res.depth_narrow, res.depth_wide, "method", extra)

    oracle = [s for s, on in (("true COR", true_cor), ("true depth", true_depth)) if on]
    run.__name__ = f"method_{name.replace('-', '_')}"
    run.__doc__ = f"{name}: pipeline.deblur with steps {describe_steps(steps)}" + (
        f", {' and '.join(oracle)}." if oracle else "."
    )
    return run


def l0_kernel_size(settings: Settings) -> int:
    """Odd kernel side (pixels) of the uniform baseline: the blind grid's blur range."""
    return max(3, int(math.ceil(settings.max_blur_px)) | 1)


def method_l0_uniform(capture: Capture, settings: Settings) -> Estimate:
    """Uniform-kernel L0 blind deblurring (Pan et al. 2014) of each image alone (its defaults)."""
    ks = l0_kernel_size(settings)
    out, extra = {}, {}
    for k in LENSES:
        res = l0_blind_deblur(_rgb(getattr(capture, k)), ks)
        out[k] = _rgb(res.image)
        extra[f"kernel_{k}"] = res.kernel
    return _pair_estimate(capture, out["narrow"], out["wide"], settings, extra)


#: The methods of the evaluation, in table order.
METHODS: dict[str, MethodFn] = {
    "blurred": method_blurred,
    "oracle": method_oracle,
    "homography": pipeline_method("homography", steps=HOMOGRAPHY),
    "dl-bmd-noprior": pipeline_method("dl-bmd-noprior", steps=NO_PRIOR),
    "l0-uniform": method_l0_uniform,
    "dl-bmd": pipeline_method("dl-bmd"),
    "dl-bmd-plain-prior": pipeline_method("dl-bmd-plain-prior", steps=PLAIN_PRIOR),
    "dl-bmd-true-cor": pipeline_method("dl-bmd-true-cor", true_cor=True),
    "dl-bmd-cor": pipeline_method("dl-bmd-cor", steps=WITH_COR),
    "dl-bmd-true-depth-cor": pipeline_method(
        "dl-bmd-true-depth-cor", true_cor=True, true_depth=True
    ),
}
#: The methods ``table-s1`` runs by default (the paper's table; the others on request).
TABLE_METHODS = ("blurred", "oracle", "homography", "dl-bmd-noprior", "l0-uniform", "dl-bmd")


def check_methods(methods) -> tuple[str, ...]:
    """Names of :data:`METHODS` (one, or a sequence) as a tuple, refusing unknown or none.

    Raises
    ------
    ValueError
        No name, or a name not in :data:`METHODS` (the message lists them).
    """
    return check_names(methods, METHODS, "method")


def _resolve(methods) -> dict[str, MethodFn]:
    if isinstance(methods, Mapping):
        out = dict(methods)
    else:
        names = [methods] if isinstance(methods, str) else list(methods)
        out = {m: METHODS[m] for m in check_methods(names)} if names else {}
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
    say = progress_fn(progress)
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
    cor = capture.rig.with_cor(t.cor).lens_cor(which)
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
