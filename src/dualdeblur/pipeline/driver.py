"""DL-BMD's coarse-to-fine driver (thesis §5.4, supplement S2f).

Per scale (coarse to fine) and per iteration the driver runs the steps of a
:class:`Steps` in the paper's order — depth, COR, MDF, latent image — on a
:class:`~dualdeblur.pipeline.state.State`. It starts from the paper's start:
latent images the shock-filtered blurred images, MDFs a delta at the identity
pose, the COR the rig's (the optical centre unless the rig file gives a
guess), and the depth from the blurred pair. The pose grid of the coarsest
scale covers ``max_blur_px`` (pan and tilt); afterwards only the MDFs'
dilated support is kept, within a scale and from scale to scale. A pair
larger than ``Settings.max_blind_pixels`` is estimated on the pyramid's levels
below that size and then deblurred once at full size with the estimated
MDFs: one depth step and one RGB latent step (the *final pass*).
At the end the wide result is moved back across the baseline onto the
stereo geometry (:func:`~dualdeblur.pipeline.steps.register_wide`); where
the last depth step measured the views more than
:data:`~dualdeblur.solve.depth.MISREGISTRATION_PX` apart (unequal exposure
windows) the depth step runs once more, on the registered pair. Then the
result is moved to the output pose, the narrow lens's mean pose
(:func:`~dualdeblur.pipeline.steps.centre_output`).

The steps are passed in, so that the ablations and the normal-camera
baseline are the same driver with other steps (:data:`NO_PRIOR`,
:data:`PLAIN_PRIOR`, :data:`WITH_COR`, :data:`HOMOGRAPHY`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from ..camera import LENSES, Rig, check_image_matches
from ..colour import grey
from ..poses import pose_grid
from ..solve.depth import MISREGISTRATION_PX
from ..solve.latent import shock_filter
from .checks import ConsistencyError, check_limits, check_pair
from .settings import Settings
from .state import Result, State
from .steps import (
    CorStep,
    MdfStep,
    carry,
    centre_output,
    depth_step,
    latent_step,
    no_prior,
    plain_prior,
    register_wide,
    resplat,
    rgb_start,
)

__all__ = ["DL_BMD", "HOMOGRAPHY", "NO_PRIOR", "PLAIN_PRIOR", "WITH_COR", "Steps", "deblur"]

Step = Callable[[State, Settings], None]
#: The stages every timing record has, in the order they run.
STAGES = ("depth", "cor", "mdf", "latent")


@dataclass(frozen=True)
class Steps:
    """The step functions of one alternation (strategy pattern).

    Attributes
    ----------
    depth : callable(state, settings) or None
        The depth step; ``None``: no depth (a normal camera: the depth stays
        ``inf``, where the blur is the depth-invariant homography).
    cor : callable(state, settings) or None
        The COR step (:class:`~dualdeblur.pipeline.steps.CorStep`); ``None``
        (default): the COR stays at its start, the rig's.
    mdf : callable(state, settings)
        The MDF step (:class:`~dualdeblur.pipeline.steps.MdfStep` with its prior).
    latent : callable(state, settings)
        The latent-image step.
    """

    depth: Step | None = depth_step
    cor: Step | None = None
    mdf: Step = field(default_factory=MdfStep)
    latent: Step = latent_step

    def items(self) -> tuple[tuple[str, Step | None], ...]:
        """``(stage, step)`` pairs in the order they run."""
        return tuple((name, getattr(self, name)) for name in STAGES)


#: DL-BMD with its defaults.
DL_BMD = Steps()
#: Without the DL prior (the Fig. S3 ablation).
NO_PRIOR = Steps(mdf=MdfStep(prior=no_prior))
#: With the paper's plain prior instead of the window-aware one.
PLAIN_PRIOR = Steps(mdf=MdfStep(prior=plain_prior))
#: With the paper's COR step (Eq. 5.17).
WITH_COR = Steps(cor=CorStep())
#: The normal-camera method: no depth, no COR, no DL prior (Remarks 1-3).
HOMOGRAPHY = Steps(depth=None, mdf=MdfStep(prior=no_prior))


def deblur(
    narrow,
    wide,
    rig: Rig,
    *,
    settings: Settings | None = None,
    steps: Steps | None = None,
    progress: Callable[[str], None] | None = None,
    check: bool = True,
) -> Result:
    """Blind deblurring of a dual-lens pair (DL-BMD).

    Parameters
    ----------
    narrow, wide : (H, W, 3) or (H, W) float array in [0, 1]
        The blurred images; their sizes must match ``rig``'s lenses.
    rig : Rig
        Lenses, baseline and exposure windows; ``rig.cor`` is the COR's start.
    settings : Settings, optional
    steps : Steps, optional
        The step functions (default :data:`DL_BMD`).
    progress : callable(str), optional
        Called with one line per scale and iteration (sizes, stage times).
    check : bool
        First check the pair against the rig (:func:`dualdeblur.pipeline.checks.check_pair`:
        the baseline's sign, swapped images, the exposure windows, texture).

    Returns
    -------
    Result

    Raises
    ------
    ConsistencyError
        With ``check``: the pair contradicts the rig (the message names the
        field or image to fix).
    ValueError, TypeError
        Images of other sizes than the rig's, out of [0, 1] or not finite;
        settings the images cannot hold (:func:`dualdeblur.pipeline.checks.check_limits`:
        too many scales for their size, too large a ``max_blur_px``).
    """
    settings = settings or Settings()
    steps = steps or DL_BMD
    say = progress or (lambda msg: None)
    images = _check_inputs(narrow, wide, rig)
    check_limits(rig, settings)
    if check and (problems := check_pair(images["narrow"], images["wide"], rig)):
        raise ConsistencyError("; ".join(problems))
    timings = dict.fromkeys(STAGES, 0.0)
    history = []
    t_start = time.perf_counter()
    state = None
    scales = settings.blind_scales(rig)
    final_pass = scales[-1] < 1.0

    def run(names, it, n_iter, step_settings):
        state.info = {}
        rec = {"scale": state.scale_index, "iteration": it, "size": state.rig.narrow.shape}
        for name, fn in steps.items():
            rec[f"t_{name}"] = 0.0
            if fn is None or name not in names:
                continue
            t = time.perf_counter()
            fn(state, step_settings)
            rec[f"t_{name}"] = dt = time.perf_counter() - t
            timings[name] += dt
        rec.update(
            n_poses=len(state.grid),
            cor=state.rig.cor.tolist(),
            rgb=bool(state.rgb),
            depth_misregistration_px=_finite_or_none(state.depth_misregistration_px),
        )
        history.append(rec)
        say(_progress_line(state, rec, it, n_iter))

    n_levels = settings.n_scales
    for scale_index, scale in zip(range(n_levels, 0, -1), scales, strict=False):
        state = _start_scale(state, images, rig, scale_index, scale, settings, steps)
        step_settings = settings.for_scale(state.scale_index, rig)
        n_iter = settings.iterations_at(state.scale_index)
        for it in range(1, n_iter + 1):
            last = state.scale_index == 1 and it > n_iter - settings.rgb_iterations
            state.rgb = last and not final_pass
            run(STAGES, it, n_iter, step_settings)
    if final_pass:  # the MDFs of the working scale, one depth and one RGB latent step
        state = _start_scale(state, images, rig, 1, 1.0, settings, steps)
        state.rgb = True
        final = settings.for_scale(1, rig)
        if settings.final_pass_latent_iter is not None:
            final = replace(final, latent_max_iter=settings.final_pass_latent_iter)
        run(("depth", "latent"), 1, 1, final)
    t = time.perf_counter()
    register_wide(state)
    timings["centre"] = time.perf_counter() - t
    m = state.depth_misregistration_px
    if steps.depth is not None and abs(m) > MISREGISTRATION_PX:  # False for NaN
        # views at different poses: the depth again, from the registered pair; the
        # check keeps the offset the views had (its part along the baseline is unknown)
        t = time.perf_counter()
        steps.depth(state, settings.for_scale(1, rig))
        timings["depth"] += time.perf_counter() - t
        state.depth_misregistration_px = m
    t = time.perf_counter()
    c = centre_output(state)
    timings["centre"] += time.perf_counter() - t
    timings["total"] = time.perf_counter() - t_start
    out = {k: state.latent[k] for k in LENSES}
    for k in LENSES:
        if out[k].ndim == 2:
            out[k] = rgb_start(out[k], images[k])
    return Result(
        narrow=out["narrow"],
        wide=out["wide"],
        depth_narrow=state.depth["narrow"],
        depth_wide=state.depth["wide"],
        depth_wide_measured=state.depth_wide_measured,
        poses=state.grid.poses - c,
        mdf_narrow=state.mdf["narrow"],
        mdf_wide=state.mdf["wide"],
        cor=state.rig.cor.copy(),
        timings=timings,
        final_timings={n: history[-1][f"t_{n}"] for n in STAGES},
        history=history,
        settings=settings,
        depth_misregistration_px=float(state.depth_misregistration_px),
        depth_confidence=state.depth_confidence,
    )


def _start_scale(
    prev: State | None, images, rig: Rig, scale_index: int, scale: float, settings, steps
) -> State:
    """The state at the start of the scale ``scale``: the previous one's, resized.

    ``scale_index`` is the paper's ``i`` (1 = full size). At the first scale
    the paper's start (shock-filtered blurred images, delta
    MDFs on the full blur range, depth from the blurred pair).
    """
    rig_s = rig.scaled(scale).with_cor(rig.cor if prev is None else prev.rig.cor)
    blurred = {k: _resize(images[k], rig_s.lens(k)) for k in LENSES}
    bounds = pose_grid(rig, settings.max_blur_px, scale=scale, max_roll_px=0.0)
    common = dict(
        rig=rig_s,
        scale_index=scale_index,
        scale=scale,
        blurred=blurred,
        blurred_grey={k: grey(blurred[k]) for k in LENSES},
        bounds=bounds,
    )
    if prev is None:
        state = State(
            **common,
            grid=bounds,
            mdf={k: bounds.delta() for k in LENSES},
            latent={k: shock_filter(grey(blurred[k])) for k in LENSES},
            depth={k: np.full(rig_s.lens(k).shape, np.inf, np.float32) for k in LENSES},
            depth_wide_measured=np.zeros(rig_s.wide.shape, bool),
        )
        if steps.depth is not None:  # depth from the blurred pair (thesis §5.4)
            latent, state.latent = state.latent, state.blurred_grey
            steps.depth(state, settings)
            state.latent = latent
        return state
    grid = carry(prev.grid, prev.mdf, bounds.step, bounds, settings)
    return State(
        **common,
        grid=grid,
        mdf={k: resplat(prev.grid, prev.mdf[k], grid) for k in LENSES},
        latent={k: _resize(prev.latent[k], rig_s.lens(k)) for k in LENSES},
        depth={k: _resize_nearest(prev.depth[k], rig_s.lens(k)) for k in LENSES},
        depth_wide_measured=_resize_nearest(prev.depth_wide_measured, rig_s.wide),
        depth_misregistration_px=prev.depth_misregistration_px,
    )


def _finite_or_none(x: float) -> float | None:
    return None if math.isnan(x) else float(x)


def _progress_line(state: State, rec: dict, it: int, n_iter: int) -> str:
    lens = state.rig.narrow
    times = ", ".join(f"{n} {rec['t_' + n]:.2f}s" for n in STAGES)
    return (
        f"scale {state.scale_index} ({lens.width}x{lens.height}) iteration {it}/{n_iter}: "
        f"{times}; {len(state.grid)} poses, COR {np.round(state.rig.cor, 3).tolist()} m"
    )


def _check_inputs(narrow, wide, rig) -> dict[str, np.ndarray]:
    if not isinstance(rig, Rig):
        raise TypeError(f"rig must be a dualdeblur.camera.Rig, got {type(rig).__name__}")
    out = {}
    for k, img in (("narrow", narrow), ("wide", wide)):
        a = np.asarray(img)
        if a.ndim == 2:
            a = np.repeat(a[..., None], 3, axis=2)
        if a.ndim != 3 or a.shape[2] != 3:
            raise ValueError(f"{k} image must be (H, W, 3) RGB or (H, W) grey, got {a.shape}")
        check_image_matches(rig.lens(k), a.shape, f"{k} image")
        a = a.astype(np.float32)
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{k} image has NaN or inf values")
        if a.min() < -1e-3 or a.max() > 1 + 1e-3:
            raise ValueError(f"{k} image must be in [0, 1], got [{a.min():.3g}, {a.max():.3g}]")
        out[k] = np.clip(a, 0, 1)
    return out


def _resize(img, lens) -> np.ndarray:
    """``img`` at ``lens``'s size (area averaging down, bilinear up), float32."""
    h, w = lens.shape
    if img.shape[:2] == (h, w):
        return img.astype(np.float32)
    interp = cv2.INTER_AREA if img.shape[0] > h else cv2.INTER_LINEAR
    return cv2.resize(img, (w, h), interpolation=interp).astype(np.float32)


def _resize_nearest(a, lens) -> np.ndarray:
    """A depth map or mask at ``lens``'s size (nearest neighbour; the dtype kept)."""
    h, w = lens.shape
    if a.dtype == bool:
        return cv2.resize(a.astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST) > 0
    return cv2.resize(a, (w, h), interpolation=cv2.INTER_NEAREST)
