"""The steps of one DL-BMD alternation, each a function of (state, settings).

In the paper's order (thesis §5.4): depth, COR, MDF, latent image. Every step
reads and updates a :class:`~dualdeblur.pipeline.state.State` in place and
returns nothing; the parameterised ones (:class:`CorStep`, :class:`MdfStep`)
are small frozen callables, so that an ablation is another object, not a flag
read inside a step. The MDF step's DL prior is a strategy of its own: a
function ``(rig, scale_index, settings) -> alpha`` (:func:`window_prior`,
:func:`plain_prior`, :func:`no_prior`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import partial

import cv2
import numpy as np

from ..blur import LensBlur, WarpAdjoint
from ..camera import LENSES, Rig, exposure_overlap
from ..colour import grey
from ..patchblur import PatchBlur
from ..poses import PoseGrid, carry_support, merge_poses, splat_to_grid
from ..solve.cor import estimate_cor
from ..solve.depth import estimate_depth
from ..solve.latent import fourier_preconditioner, tv_deblur
from ..solve.mdf import connected_tail, estimate_mdf, prior_weight
from .settings import Settings
from .state import State

__all__ = [
    "MAP_CACHE_BYTES",
    "MDF_BORDER",
    "CorStep",
    "MdfStep",
    "Prior",
    "carry",
    "centre_mdfs",
    "centre_output",
    "depth_step",
    "latent_blur",
    "latent_step",
    "no_prior",
    "plain_prior",
    "register_wide",
    "resplat",
    "window_prior",
]

#: Pixels at each image border the MDF step ignores (replicated-border mismatch).
MDF_BORDER = 4

#: Most bytes of warp maps the latent step caches per lens (above: :func:`latent_blur`).
MAP_CACHE_BYTES = 1 << 30

Prior = Callable[[Rig, int, Settings], float]


# ----------------------------------------------------------------------- priors
def window_prior(rig: Rig, scale_index: int, settings: Settings) -> float:
    """The DL prior weighted by the exposure windows (ours, the default).

    ``alpha_base^((9 - i) / 2)`` (S2f) times ``exposure_overlap(rig) **
    prior_overlap_power``: equal windows give the paper's weight, windows that
    overlap less a weaker prior (equal MDFs are not the truth then).
    """
    alpha = plain_prior(rig, scale_index, settings)
    return alpha * exposure_overlap(rig) ** settings.prior_overlap_power


def plain_prior(rig: Rig, scale_index: int, settings: Settings) -> float:
    """The paper's DL prior ``alpha ||w_n - w_w||^2``, ``alpha = alpha_base^((9-i)/2)`` (S2f)."""
    return prior_weight(scale_index, settings.alpha_base)


def no_prior(rig: Rig, scale_index: int, settings: Settings) -> float:
    """No DL prior: each lens's MDF on its own (the Fig. S3 ablation)."""
    return 0.0


# ----------------------------------------------------------------------- operators
def lens_operator(
    state: State, k: str, poses, mdf, *, cache: bool, active: bool = False, pool=None
) -> LensBlur:
    """The blur of lens ``k`` at the state's scale, depth and COR.

    ``active``: only the poses of non-zero weight.
    """
    if active:
        keep = np.asarray(mdf) > 0
        poses, mdf = poses[keep], np.asarray(mdf)[keep]
    return LensBlur.from_rig(state.rig, k, state.depth[k], poses, mdf, cache_maps=cache, pool=pool)


# ----------------------------------------------------------------------- steps
def depth_step(state: State, settings: Settings) -> None:
    """Depth of both lenses from the current latent images (thesis §5.4, step 1).

    Sets ``state.depth``, ``state.depth_wide_measured``,
    ``state.depth_confidence`` and ``state.depth_misregistration_px``
    (:func:`dualdeblur.solve.depth.estimate_depth`).
    """
    est = estimate_depth(
        grey(state.latent["narrow"]),
        grey(state.latent["wide"]),
        state.rig,
        depth_bounds=settings.depth_bounds,
    )
    state.depth = {"narrow": est.narrow, "wide": est.wide}
    state.depth_wide_measured = est.wide_measured
    state.depth_confidence = est.confidence
    # in pixels of the full-size narrow view
    state.depth_misregistration_px = est.cross_baseline_px / state.scale


@dataclass(frozen=True)
class CorStep:
    """The paper's COR step (Eq. 7, thesis 5.17) from scale ``from_scale`` on.

    Least squares between the gradients of the blurred images and of the
    reblurred estimates, both lenses (:func:`dualdeblur.solve.cor.estimate_cor`);
    updates ``state.rig``'s COR.

    Attributes
    ----------
    max_pixels : int
        Pixel budget of the step (the images are downscaled to fit).
    max_nfev : int
        Residual evaluations per call (``least_squares``' ``max_nfev``).
    from_scale : int
        The step runs at scales ``i <= from_scale`` (1 = full size): at the
        coarsest scales the latent images are too poor to constrain the COR.
    """

    max_pixels: int = 60000
    max_nfev: int = 10
    from_scale: int = 3

    def __call__(self, state: State, settings: Settings) -> None:
        if state.scale_index > self.from_scale:
            return
        cor, info = estimate_cor(
            state.rig,
            {k: grey(state.latent[k]) for k in LENSES},
            state.blurred_grey,
            state.depth,
            state.grid.poses,
            state.mdf,
            state.rig.cor,
            max_pixels=self.max_pixels,
            max_nfev=self.max_nfev,
        )
        state.rig = state.rig.with_cor(cor)
        state.info["cor"] = info


@dataclass(frozen=True)
class MdfStep:
    """The MDF step (Eq. S11, thesis 5.18-5.19): narrow, then wide, each with the other as prior.

    Each lens's MDF is fitted on image gradients
    (:func:`dualdeblur.solve.mdf.estimate_mdf`, weights below
    ``mdf_tail_threshold * max`` dropped) with the other lens's MDF as the DL
    prior of weight ``prior(rig, scale_index, settings)``; then both keep
    the weights above ``mdf_threshold * max`` and those joined to them on
    the lattice (:func:`dualdeblur.solve.mdf.connected_tail`), the grid
    shrinks to the dilated support of both MDFs (:func:`carry`) and both
    MDFs are centred on the identity pose (:func:`centre_mdfs`).

    Attributes
    ----------
    prior : callable(rig, scale_index, settings) -> float
        The DL prior's weight (:func:`window_prior` by default).
    """

    prior: Prior = window_prior

    def __call__(self, state: State, settings: Settings) -> None:
        grid = state.grid
        alpha = self.prior(state.rig, state.scale_index, settings)
        mdfs = {}
        for k, other in (("narrow", "wide"), ("wide", "narrow")):
            op = lens_operator(state, k, grid.poses, state.mdf[k], cache=False)
            mdfs[k], state.info[f"mdf_{k}"] = estimate_mdf(
                op,
                grey(state.latent[k]),
                state.blurred_grey[k],
                keep_gradients=settings.keep_gradients,
                prior=mdfs.get(other, state.mdf[other]),
                alpha=alpha,
                x0=state.mdf[k],
                tikhonov=settings.mdf_tikhonov,
                threshold=settings.mdf_tail_threshold,
                max_pixels=settings.mdf_max_pixels,
                border=MDF_BORDER,
                rng=settings.seed,
            )
        for k in LENSES:
            state.mdf[k] = connected_tail(grid.indices, mdfs[k], settings.mdf_threshold)
        new_grid = carry(grid, state.mdf, grid.step, state.bounds, settings)
        for k in LENSES:
            state.mdf[k] = resplat(grid, state.mdf[k], new_grid)
        state.grid = new_grid
        state.info["centre_shift"] = centre_mdfs(state)


def latent_step(state: State, settings: Settings) -> None:
    """TV-regularised non-blind deblurring of each lens (thesis §5.4, step 4).

    Grey or RGB as ``state.rgb`` says; ADMM (:func:`dualdeblur.solve.latent.tv_deblur`)
    on :func:`latent_blur` (the exact blur with the fast approximate adjoint,
    or the patch-wise blur when the warp maps would not fit in memory),
    CG preconditioned by the blur's mean power spectrum
    (:func:`dualdeblur.solve.latent.fourier_preconditioner`), and the MDF's
    poses merged in cells of ``latent_pose_merge`` lattice steps.
    """
    for k in LENSES:
        blurred = state.blurred[k] if state.rgb else state.blurred_grey[k]
        x0 = state.latent[k]
        if state.rgb and x0.ndim == 2:
            x0 = rgb_start(x0, state.blurred[k])
        elif not state.rgb and x0.ndim == 3:
            x0 = grey(x0)
        poses, mdf = state.grid.poses, state.mdf[k]
        if settings.latent_pose_merge > 1:
            poses, mdf = merge_poses(poses, mdf, settings.latent_pose_merge * state.grid.step)
        # the maps of one scale's operators recycle the same memory (MapPool)
        lens_op = lens_operator(state, k, poses, mdf, cache=True, active=True, pool=state.pool)
        weight = settings.tv_weight if state.rgb else settings.tv_weight_intermediate
        blur = latent_blur(lens_op)
        solve = partial(
            tv_deblur,
            blur,
            tv_weight=weight,
            max_iter=settings.latent_max_iter,
            cg_iter=settings.latent_cg_iter,
            preconditioner=partial(fourier_preconditioner, lens_op),
        )
        if blurred.ndim == 3 and isinstance(blur, PatchBlur):
            # per-channel TV: the channels are separate problems, and one at a time the
            # solver holds a third of the memory (PatchBlur blurs per channel anyway)
            channels = [solve(blurred[..., c], x0=x0[..., c]) for c in range(blurred.shape[2])]
            latent = np.stack(channels, axis=-1)
        else:
            latent = solve(blurred, x0=x0)
        state.latent[k] = np.clip(latent, 0, 1).astype(np.float32)
        lens_op.release()


def latent_blur(op: LensBlur):
    """The blur the latent step solves with: exact warps while their maps fit, else patches.

    :class:`~dualdeblur.blur.WarpAdjoint` (the exact blur, the fast
    approximate adjoint) caches two float32 maps per pose; when they would
    take more than :data:`MAP_CACHE_BYTES`, the efficient filter flow
    :class:`~dualdeblur.patchblur.PatchBlur`, whose memory does not grow with
    the poses.
    """
    h, w = op.shape
    if 8 * h * w * len(op.active) > MAP_CACHE_BYTES:
        return PatchBlur(op)
    return WarpAdjoint(op)


# ----------------------------------------------------------------------- the global pose
def _warp_views(state: State, pose, interpolation: int, lenses=LENSES) -> None:
    """Warp the latent images (``interpolation``), depth maps and their masks (nearest)."""
    for k in lenses:
        op = lens_operator(state, k, np.asarray(pose, np.float64)[None, :], np.ones(1), cache=True)
        img = np.ascontiguousarray(state.latent[k], np.float32)
        state.latent[k] = np.clip(op.warp(img, 0, interpolation), 0, 1).reshape(img.shape)
        depth = op.warp(state.depth[k], 0, cv2.INTER_NEAREST)
        if k == "wide":
            mask = state.depth_wide_measured.astype(np.float32)
            state.depth_wide_measured = op.warp(mask, 0, cv2.INTER_NEAREST) > 0.5
        elif state.depth_confidence is not None and state.depth_confidence.shape == depth.shape:
            conf = np.ascontiguousarray(state.depth_confidence, np.float32)
            state.depth_confidence = op.warp(conf, 0, cv2.INTER_NEAREST).reshape(depth.shape)
        state.depth[k] = depth
        op.release()


def centre_mdfs(state: State) -> np.ndarray:
    """Fix the global-pose ambiguity: move the MDFs' mean pose to the identity.

    ``B = sum_p w_p W_p L`` is unchanged (to first order in the rotation) when
    the poses become ``p - c`` and the latent image ``W_c L``. ``c`` is the
    lattice point nearest the mean pose of both MDFs (their average, so the
    two lenses keep their relative pose), so the MDF weights move without
    resampling. The latent images and depth maps are warped by ``c``
    (bilinear and nearest), the grid's lattice indices shifted. Nothing moves
    if the shifted grid would leave the scale's pose bounds.

    Returns
    -------
    (3,) int ndarray
        The lattice shift applied (zeros if none).
    """
    grid = state.grid
    mean = sum(state.mdf[k] @ grid.indices for k in LENSES) / len(LENSES)
    shift = np.rint(mean).astype(np.int64)
    inside = np.all(
        np.abs(grid.indices - shift) <= np.abs(state.bounds.indices).max(axis=0), axis=1
    )
    if not shift.any() or not inside.all():
        return np.zeros(3, np.int64)
    _warp_views(state, shift * grid.step, cv2.INTER_LINEAR)
    state.grid = PoseGrid(grid.step, grid.indices - shift)
    return shift


def centre_output(state: State) -> np.ndarray:
    """Move the latent images to the output pose: the narrow lens's mean pose.

    The output pose (docs/model.md "The output pose") is the
    exposure-weighted mean pose of the narrow lens's motion, the centroid
    ``c = sum_p w_p p`` of its MDF; the simulator's sharp views sit there
    too. Both lenses' latent images (bicubic) and depth maps (nearest) are
    warped by ``c`` and the caller moves the poses by ``-c``, so that
    ``sum_p w_p W_p L`` is unchanged to first order and the narrow MDF's
    mean pose becomes the identity. Both lenses move by the same pose, so
    with unequal windows the wide MDF keeps its offset and the two
    results stay in one frame.

    Returns
    -------
    (3,) float ndarray
        The pose ``c`` (radians).
    """
    c = state.mdf["narrow"] @ state.grid.poses
    if np.any(c):
        _warp_views(state, c, cv2.INTER_CUBIC)
    return c


def register_wide(state: State, probe: float = 0.01) -> np.ndarray:
    """Move the wide result across the baseline onto the narrow's stereo geometry.

    A stereo pair has no offset across its baseline; the last depth step
    measured one (``state.depth_misregistration_px``, full-size narrow
    pixels, :func:`dualdeblur.solve.depth.cross_baseline_shift`): with
    unequal exposure windows the wide lens's blind estimate keeps near its
    own blurred view's mean pose. The wide latent image, depth map and
    measured mask are warped by the pan/tilt pose ``d`` that cancels it (its
    image motion found by warping with ``probe`` radians about x and y),
    and the wide MDF moves by ``-d`` (bilinear splat onto the grid, grown
    by the shifted lattice), so that the wide blur is unchanged to first
    order. The offset along the baseline is not measurable (it is a constant
    inverse-depth offset) and stays.

    Returns
    -------
    (3,) float ndarray
        The pose ``d`` (radians; zeros when nothing was measured).
    """
    m = state.depth_misregistration_px
    if not np.isfinite(m) or m == 0:
        return np.zeros(3)
    b = np.asarray(state.rig.baseline, np.float64)[:2]
    u = b / np.hypot(*b)
    across = np.array([-u[1], u[0]])  # (x, y): positive m = the wide view sits that way
    ratio = state.rig.wide.focal_px / state.rig.narrow.focal_px
    target = -m * state.scale * ratio * across  # wide pixels at the state's scale
    img = np.ascontiguousarray(grey(state.latent["wide"]), np.float32)
    ref = img.astype(np.float64)
    jac = np.empty((2, 2))
    for i in range(2):
        pose = np.zeros((1, 3))
        pose[0, i] = probe
        op = lens_operator(state, "wide", pose, np.ones(1), cache=False)
        moved = op.warp(img, 0, cv2.INTER_LINEAR).reshape(img.shape).astype(np.float64)
        jac[:, i] = np.asarray(cv2.phaseCorrelate(ref, moved)[0]) / probe
    d = np.zeros(3)
    d[:2] = np.linalg.solve(jac, target)
    _warp_views(state, d, cv2.INTER_CUBIC, lenses=("wide",))
    grid = state.grid
    shift = np.rint(-d / grid.step).astype(np.int64)
    grown = PoseGrid(grid.step, np.unique(np.vstack([grid.indices, grid.indices + shift]), axis=0))
    state.mdf["narrow"] = resplat(grid, state.mdf["narrow"], grown)
    state.mdf["wide"] = resplat(grid, state.mdf["wide"], grown, offset=-d)
    state.grid = grown
    return d


# ----------------------------------------------------------------------- the pose grid
def carry(grid: PoseGrid, mdfs, step, bounds, settings: Settings) -> PoseGrid:
    """The dilated support of both MDFs on the lattice ``step``, at most ``max_poses`` poses.

    The support: the poses where the MDFs' sum is at least
    ``mdf_tail_threshold`` of its largest weight. Over the cap that threshold
    is raised (x1.5 at a time) until the grid fits: the weakest poses go first.
    """
    w_sum = mdfs["narrow"] + mdfs["wide"]
    threshold = settings.mdf_tail_threshold
    while True:
        new_grid, _ = carry_support(
            grid,
            w_sum,
            step,
            threshold=threshold,
            dilation=settings.support_dilation,
            bounds=bounds,
        )
        if settings.max_poses is None or len(new_grid) <= settings.max_poses or threshold >= 0.99:
            return new_grid
        threshold = min(0.99, threshold * 1.5)  # < 1: the heaviest pose always stays


def resplat(grid: PoseGrid, w, new_grid: PoseGrid, offset=None) -> np.ndarray:
    """An MDF on ``grid`` moved onto ``new_grid`` (bilinear splat, mass 1).

    ``offset`` (3,) radians, optional: every pose moves by it first.
    """
    w = np.asarray(w, np.float64)
    act = w > 0
    poses = grid.poses[act] if offset is None else grid.poses[act] + np.asarray(offset)
    out = splat_to_grid(poses, w[act], new_grid)
    s = out.sum()
    return out / s if s > 0 else new_grid.delta()


def rgb_start(grey_latent, blurred_rgb) -> np.ndarray:
    """An RGB start from a grey latent image: the blurred image's chroma added."""
    return np.clip(blurred_rgb - grey(blurred_rgb)[..., None] + grey_latent[..., None], 0, 1)
