"""DL-BMD: scale space and alternating minimisation (thesis §5.4, supplement S2f).

Per scale (coarse to fine) and per iteration, in the paper's order:

1. depth   — disparity between the narrow latent image and the wide one mapped
   into the narrow view (:func:`dualdeblur.solve.depth.estimate_depth`);
2. COR     — least squares on first/second-order gradients of both lenses
   (:func:`dualdeblur.solve.cor.estimate_cor`);
3. MDF     — narrow then wide, each with the other's MDF as prior
   (:func:`dualdeblur.solve.mdf.estimate_mdf`);
4. latent  — TV-regularised non-blind deblurring of each lens
   (:func:`dualdeblur.solve.latent.tv_deblur`), grey until the final scale's
   ``iterations - rgb_iterations + 1``-th iteration, then RGB.

Start: latent images are the shock-filtered blurred images, MDFs a delta at
the identity pose, the COR the rig's (the optical centre unless the rig file
gives a guess). The pose grid of the coarsest scale covers ``max_blur_px``;
afterwards only the MDFs' support (dilated by ``support_dilation`` steps) is
kept, within a scale and when going to the next one. After every MDF step
both MDFs are moved to a mean pose at the identity and the latent images
warped to match (:func:`centre_mdfs`), so the result lines up with the input.
The pose grid is pan/tilt only by default (``Settings.max_roll_px``; the
paper's 3-D rotations with ``max_roll_px=None``).

The steps are passed in (:class:`Steps`), so that the normal-camera baseline
and the ablations run the same driver with other steps or settings.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace

import cv2
import numpy as np

from .blur import LensBlur, MapPool, WarpAdjoint
from .camera import Rig, check_image_matches
from .geometry import lens_cor
from .metrics import align_translation
from .poses import (
    PoseGrid,
    carry_support,
    coarse_basis,
    merge_poses,
    pose_grid,
    splat_to_grid,
)
from .solve.cor import estimate_cor, median_depth
from .solve.depth import DEFAULT_DEPTH_BOUNDS, MISREGISTRATION_PX, estimate_depth
from .solve.latent import TV_WEIGHT, shock_filter, tv_deblur
from .solve.mdf import (
    ALPHA_BASE,
    LAMBDA3,
    TIKHONOV_THRESHOLD,
    TIKHONOV_WEIGHT,
    estimate_mdf,
    estimate_mdf_pair,
)
from .solve.start import kernel_to_mdf, pan_tilt_jacobian, uniform_start

__all__ = [
    "LENSES",
    "Result",
    "Settings",
    "Steps",
    "centre_mdfs",
    "deblur",
    "exposure_overlap",
    "register_to_input",
]

LENSES = ("narrow", "wide")


@dataclass(frozen=True)
class Settings:
    """Settings of DL-BMD; defaults are the paper's where it gives them (S2f).

    Attributes
    ----------
    n_scales : int
        Number of scales (S2f: 5).
    iterations : int
        Alternations per scale (S2f: 6).
    scale_factor : float
        Scale ``i`` is ``scale_factor^(i-1)`` of full size (S2f: ``1/sqrt(2)``).
    max_blur_px : float
        Largest blur (pixels, full size, on the longer lens) the pose grid covers
        (S2f's timing example: 30 px).
    max_roll_px : float or None
        Largest roll motion at the image corner (pixels). Default 0: the MDF
        lives on pan and tilt only (ours: on ``dualdeblur bench table-s1``,
        whose trajectories do roll, the roll axis added more ambiguity than
        it explained: mean aligned gain +3.21 dB without it against +1.31 dB
        with ``max_blur_px / 4`` of roll, and a third of the run time;
        docs/mdf.md). ``None``: ``max_blur_px / 4``, the 3-D rotations of the
        paper.
    lambda3 : float
        MDF sparsity weight (S2f: 0.01).
    alpha_base : float
        DL-prior weight ``alpha_base^((9-i)/2)`` at scale ``i`` (S2f: 5).
    prior : {"window", "plain", "none"}
        ``"plain"``: the paper's ``alpha ||w_n - w_w||^2``; ``"window"``
        (default): the same, weighted by the exposure windows' overlap
        (intersection over union, 1 for equal windows, to the power
        ``prior_overlap_power``); ``"none"``: no prior.
    prior_overlap_power : float
        Exponent (>= 0) of the overlap weight of the ``"window"`` prior
        (ours). 2 (default): on the unconstrained protocol, over seeds 0-3,
        0.30 dB aligned and 0.48 dB rotation-aligned above 1, and level with
        no prior at all, which the equal-window blocks need (docs/benchmarks.md,
        "Window-aware against the paper's plain prior").
    prior_focal : bool
        Weight each lens's prior by ``min(1, (f_other / f_lens)^2)``: the
        longer lens takes the shorter one's coarser MDF as a weaker prior
        (ours; equal lenses unchanged).
    tv_weight : float
        TV weight of the latent step for images in [0, 1] (S2f's 0.005 for a
        data term without the 1/2 of ours: 0.0025).
    estimate_cor : bool
        Run the COR step (else the COR stays at its start). The paper runs
        it; off by default because, with today's blind MDFs, it drifts
        (motorcycle capture: to z = +0.32 m at its first call, truth -0.20 m)
        and the MDFs degrade after it (docs/mdf.md). A right COR is worth
        3.7 dB on the narrow view even non-blind (``dualdeblur bench cor``).
    cor_compensate : bool
        In the COR step, hold each lens's motion at its median depth as the
        MDFs were fitted and let only the depth-dependent part of a change of
        COR act (:func:`dualdeblur.solve.cor.compensating_poses`). Ours.
    model : {"dual-lens", "homography"}
        ``"homography"`` is a normal camera (``l_b = l_c = 0``, no depth:
        Remarks 1-3); it skips the depth and COR steps.
    rgb_iterations : int
        The last this-many iterations of the finest scale estimate RGB latent
        images (S2f: grey until the final scale's 5th iteration).
    final_iterations : int or None
        Iterations at the finest scale (the RGB ones included); ``None``:
        ``iterations``, the paper's 6.
    mdf_lens_lattice : bool
        The MDF step of a lens whose focal length is at least 1.5x shorter
        than the other's seeks its MDF on a pan/tilt lattice of one pixel of
        *its own* image motion, spread bilinearly onto the common grid
        (:func:`dualdeblur.poses.coarse_basis`; ours): the common grid is one
        pixel on the longer lens, which the shorter one does not resolve.
    tv_weight_intermediate : float
        TV weight of the grey intermediate latent images of the coarser scales
        (ours: 0.02; the paper's weight, ``tv_weight``, is used for the final
        RGB images and, by ``final_tv_weight_intermediate``, for the finest
        scale's grey ones). A stronger prior in the intermediate images gives
        cleaner edges for the MDF step.
    edge_prediction : bool
        The MDF step sees the shock-filtered latent image (``shock_iterations``,
        ``shock_sigma``; Cho & Lee 2009; ours). Off (default): it sees the
        latent image itself, as the paper does (the shock filter only starts
        the latent images). Measured on 2026-12-15 (docs/mdf.md): level on
        equal windows, 0.1-0.3 dB better without on unequal ones.
    keep_gradients : float
        The MDF step uses only the strongest ``keep_gradients`` share of the
        latent image's gradients (Cho & Lee 2009); at the finest scale, see
        ``final_keep_gradients``.
    fast_adjoint : bool
        The latent step uses :class:`dualdeblur.blur.WarpAdjoint` (forward
        warping for the adjoint: ~16x faster, same PSNR on the oracle).
    cor_from_scale : int
        The COR step runs from this scale index on (1 = full size); at the
        coarsest scales the latent images are too poor to constrain it.
    latent_max_iter, latent_cg_iter : int
        ADMM and CG iterations of each latent step.
    latent_pose_merge : float
        The latent steps (grey and RGB) blur with a cheaper MDF: the poses
        within cells of this many lattice steps per axis merge into their
        weighted mean (:func:`dualdeblur.poses.merge_poses`); 1 = off, the
        MDF's own poses. The MDF, depth and COR steps always use the MDF as
        estimated. Ours: 2 (about a third of the poses, 0.55x the time of a
        capture for ~0.1 dB; docs/benchmarks.md "Speed").
    final_pose_step : float
        Pose-grid step of the finest scale, in lattice steps (one pixel of
        motion on the longer lens, :func:`dualdeblur.poses.grid_steps`); 1 =
        the paper's lattice. A finer lattice (e.g. 0.5) lowers the floor of
        the reblur residual (``benchmarks/reblur_floor.py``) but, measured,
        loses aligned PSNR (more unknowns, the same data; docs/benchmarks.md).
    mdf_max_pixels, mdf_fraction, cor_max_pixels
        Pixel budgets of the MDF and COR steps (speed).
    mdf_sampling : {"uniform", "gradient"}
        Which pixels the MDF step fits (:func:`dualdeblur.solve.mdf.mdf_system`):
        a uniform random subset (default; unbiased) or the strongest latent
        gradients per bin (``mdf_fraction`` of each; biased towards compact MDFs).
    mdf_joint : bool
        Solve the MDF step for both lenses at once
        (:func:`dualdeblur.solve.mdf.estimate_mdf_pair`) instead of the paper's
        one lens at a time with the other's MDF as prior (the default: it
        measured better on the motorcycle capture, docs/mdf.md).
    mdf_constraint : {"tikhonov", "simplex"}
        Constraint of the one-lens MDF step (:func:`dualdeblur.solve.mdf.estimate_mdf`):
        non-negative least squares with a Tikhonov term of relative weight
        ``mdf_tikhonov`` and Pan et al.'s clean-up (default; ours, measured
        better than the simplex with the pan/tilt grid, docs/mdf.md) or the
        probability simplex.
    mdf_threshold : float
        Pan et al.'s clean-up of the ``"tikhonov"`` step: weights below
        ``mdf_threshold * max`` are set to 0 before normalising
        (:data:`dualdeblur.solve.mdf.TIKHONOV_THRESHOLD`).
    final_keep_gradients, final_mdf_threshold, final_tv_weight_intermediate : float or None
        ``keep_gradients``, ``mdf_threshold`` and ``tv_weight_intermediate`` at
        the finest scale (ours; default: the paper's TV weight ``TV_WEIGHT``
        for the grey latent images, the others as at the coarser scales;
        ``None``: the same as at the coarser ones;
        :meth:`for_scale`; with unequal exposure windows only in part, by the
        windows' overlap weight). The edge selection, the clean-up and the
        strong intermediate TV keep the coarse scales away from the no-blur
        solution but bias the estimate: started at the true MDF, the finest
        scale's alternation drifts away from it (docs/mdf.md, "A gentler
        finest scale").
    support_threshold, support_dilation
        MDF weights below ``support_threshold * max`` are dropped; the support
        kept for the next estimate is dilated by ``support_dilation`` steps.
    max_poses : int or None
        Cap on the pose grid carried between steps and scales (ours: 600); over
        it the support threshold rises until the grid fits. Without it the COR
        step on an unconstrained capture grew the support to 2400 poses at
        136x91 px and the MDF step took 28 s an iteration.
    cor_max_nfev : int
        Residual evaluations per COR step (``least_squares``' ``max_nfev``,
        the Jacobian's finite differences not counted).
    depth_bounds : (near, far) metres
    start : {"shock", "uniform"}
        ``"shock"``: the paper's start (shock-filtered blurred images, delta
        MDFs). ``"uniform"``: each lens's latent image and MDF start from the
        uniform L0 blind estimate (:mod:`dualdeblur.solve.start`; ours).
    centre : bool
        After every MDF step, move both MDFs by the lattice step nearest to
        their mean pose and warp the latent images (and depth maps) by it
        (:func:`centre_mdfs`; ours, as kernel estimators centre their kernels).
        A blind estimate is defined only up to a global pose; this fixes it at
        the blur's mean pose, where the blurred input itself sits, so the
        result stays registered with the input.
    register : bool
        After the last iteration, move the result by the pan/tilt that best
        registers both latent images to their blurred inputs (phase
        correlation; :func:`register_to_input`) and the poses by its inverse.
        The mean pose (``centre``) is where the blur's mass is, not where the
        blurred photo "sits" for the eye (a long faint tail pulls it); this puts
        the output where a before/after comparison expects it. Ours.
    seed : int, for the pixel subsampling of the MDF step
    """

    n_scales: int = 5
    iterations: int = 6
    scale_factor: float = 1.0 / math.sqrt(2.0)
    max_blur_px: float = 30.0
    max_roll_px: float | None = 0.0
    lambda3: float = LAMBDA3
    alpha_base: float = ALPHA_BASE
    prior: str = "window"
    prior_overlap_power: float = 2.0
    prior_focal: bool = False
    tv_weight: float = TV_WEIGHT
    tv_weight_intermediate: float = 0.02
    estimate_cor: bool = False
    cor_compensate: bool = False
    model: str = "dual-lens"
    rgb_iterations: int = 2
    final_iterations: int | None = None
    mdf_lens_lattice: bool = False
    mdf_max_pixels: int = 20000
    mdf_sampling: str = "uniform"
    mdf_joint: bool = False
    mdf_constraint: str = "tikhonov"
    mdf_tikhonov: float = TIKHONOV_WEIGHT
    mdf_threshold: float = TIKHONOV_THRESHOLD
    final_keep_gradients: float | None = None
    final_mdf_threshold: float | None = None
    final_tv_weight_intermediate: float | None = TV_WEIGHT
    mdf_fraction: float = 0.3
    cor_max_pixels: int = 60000
    support_threshold: float = 0.02
    support_dilation: int = 1
    max_poses: int | None = 600
    cor_max_nfev: int = 10
    depth_bounds: tuple[float, float] = DEFAULT_DEPTH_BOUNDS
    latent_max_iter: int | None = 10
    latent_cg_iter: int | None = 2
    latent_pose_merge: float = 2.0
    final_pose_step: float = 1.0
    fast_adjoint: bool = True
    edge_prediction: bool = False
    shock_iterations: int = 5
    shock_sigma: float = 0.7
    keep_gradients: float = 0.1
    cor_from_scale: int = 3
    start: str = "shock"
    centre: bool = True
    register: bool = True
    seed: int = 0

    def __post_init__(self):
        if self.n_scales < 1 or self.iterations < 1:
            raise ValueError("n_scales and iterations must be >= 1")
        if self.final_iterations is not None and self.final_iterations < 1:
            raise ValueError(f"final_iterations must be >= 1 or None, got {self.final_iterations}")
        if not 0 < self.scale_factor < 1:
            raise ValueError(f"scale_factor must be in (0, 1), got {self.scale_factor}")
        if self.prior not in ("window", "plain", "none"):
            raise ValueError(f"prior must be 'window', 'plain' or 'none', got {self.prior!r}")
        if not (np.isfinite(self.prior_overlap_power) and self.prior_overlap_power >= 0):
            raise ValueError(f"prior_overlap_power must be >= 0, got {self.prior_overlap_power}")
        if self.model not in ("dual-lens", "homography"):
            raise ValueError(f"model must be 'dual-lens' or 'homography', got {self.model!r}")
        if self.mdf_constraint not in ("simplex", "tikhonov"):
            raise ValueError(
                f"mdf_constraint must be 'simplex' or 'tikhonov', got {self.mdf_constraint!r}"
            )
        for name in ("mdf_threshold", "final_mdf_threshold"):
            v = getattr(self, name)
            if v is not None and not 0 <= v < 1:
                raise ValueError(f"{name} must be in [0, 1), got {v}")
        for name in ("keep_gradients", "final_keep_gradients"):
            v = getattr(self, name)
            if v is not None and not 0 < v <= 1:
                raise ValueError(f"{name} must be in (0, 1], got {v}")
        for name in ("tv_weight_intermediate", "final_tv_weight_intermediate"):
            v = getattr(self, name)
            if v is not None and not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be >= 0, got {v}")
        if self.start not in ("shock", "uniform"):
            raise ValueError(f"start must be 'shock' or 'uniform', got {self.start!r}")
        if self.max_poses is not None and self.max_poses < 1:
            raise ValueError(f"max_poses must be >= 1 or None, got {self.max_poses}")
        if not (np.isfinite(self.latent_pose_merge) and self.latent_pose_merge >= 1):
            raise ValueError(
                f"latent_pose_merge must be >= 1 (lattice steps; 1 = off), "
                f"got {self.latent_pose_merge}"
            )
        if not (np.isfinite(self.final_pose_step) and 0 < self.final_pose_step <= 1):
            raise ValueError(
                f"final_pose_step must be in (0, 1] (lattice steps), got {self.final_pose_step}"
            )
        if not (np.isfinite(self.max_blur_px) and self.max_blur_px > 0):
            raise ValueError(f"max_blur_px must be > 0, got {self.max_blur_px}")

    def for_scale(self, scale_index: int, rig: Rig | None = None) -> Settings:
        """The settings the steps see at scale ``scale_index`` (1 = full size).

        At the finest scale the ``final_*`` values, where given, replace
        ``keep_gradients``, ``mdf_threshold`` and ``tv_weight_intermediate``;
        with a ``rig`` whose exposure windows differ, only in part: each value
        moves from the coarse scales' one towards its ``final_*`` by the
        windows' overlap weight ``exposure_overlap(rig) ** prior_overlap_power``
        (1 for equal windows, the weight of the ``"window"`` prior). Elsewhere
        the settings themselves.
        """
        if scale_index != 1:
            return self
        w = 1.0 if rig is None else exposure_overlap(rig) ** self.prior_overlap_power
        final = {}
        for name in ("keep_gradients", "mdf_threshold", "tv_weight_intermediate"):
            target = getattr(self, f"final_{name}")
            if target is not None:
                coarse = getattr(self, name)
                final[name] = target if w == 1 else coarse + w * (target - coarse)
        return replace(self, **final) if final else self

    def scales(self) -> list[float]:
        """Image scale of each level, coarse to fine (the last is 1)."""
        return [self.scale_factor ** (i - 1) for i in range(self.n_scales, 0, -1)]


@dataclass
class Result:
    """What :func:`deblur` returns (full-size, float32, conventions of DESIGN.md §5)."""

    narrow: np.ndarray  # (H, W, 3) deblurred narrow image
    wide: np.ndarray  # (H, W, 3) deblurred wide image
    depth_narrow: np.ndarray  # (H, W) metres
    depth_wide: np.ndarray  # (H, W) metres
    depth_wide_measured: np.ndarray  # (H, W) bool: inside the narrow's field of view
    poses: np.ndarray  # (N, 3) rotation vectors (radians)
    mdf_narrow: np.ndarray  # (N,)
    mdf_wide: np.ndarray  # (N,)
    cor: np.ndarray  # (3,) metres, wide frame
    timings: dict = field(default_factory=dict)  # stage -> seconds (all scales)
    final_timings: dict = field(default_factory=dict)  # stage -> s, final scale, last iteration
    history: list = field(default_factory=list)
    settings: Settings | None = None
    # pixels of the full-size narrow view; NaN if no depth step measured it
    depth_misregistration_px: float = math.nan

    @property
    def depth_trusted(self) -> bool:
        """False when the last depth step saw the two views misregistered across the baseline.

        The views of a stereo pair differ along the baseline only; a shift
        across it (:attr:`depth_misregistration_px`, the median over the
        narrow view, full-size pixels) above
        :data:`dualdeblur.solve.depth.MISREGISTRATION_PX` means they sit at
        different camera poses (unequal exposure windows, a wrong rig file),
        and the part of that shift along the baseline was read as disparity:
        the depth may be wrong (by as much as that part's disparity). True
        when it was not measured (e.g. ``model="homography"``).
        """
        return not abs(self.depth_misregistration_px) > MISREGISTRATION_PX


def exposure_overlap(rig: Rig) -> float:
    """Intersection over union of the two exposure windows (1 = equal, 0 = disjoint)."""
    (a0, a1), (b0, b1) = rig.narrow.exposure, rig.wide.exposure
    inter = max(0.0, min(a1, b1) - max(a0, b0))
    union = max(a1, b1) - min(a0, b0)
    return inter / union


def _grey(img):
    return img.mean(axis=2).astype(np.float32) if img.ndim == 3 else img.astype(np.float32)


def _resize(img, lens):
    h, w = lens.shape
    if img.shape[:2] == (h, w):
        return img.astype(np.float32)
    interp = cv2.INTER_AREA if img.shape[0] > h else cv2.INTER_LINEAR
    return cv2.resize(img, (w, h), interpolation=interp).astype(np.float32)


# ----------------------------------------------------------------------- steps
def depth_step(state, settings):
    if settings.model == "homography":
        return
    est = estimate_depth(
        _grey(state["latent"]["narrow"]),
        _grey(state["latent"]["wide"]),
        state["rig"],
        depth_bounds=settings.depth_bounds,
    )
    state["depth"] = {"narrow": est.narrow, "wide": est.wide}
    state["depth_wide_measured"] = est.wide_measured
    # in pixels of the full-size narrow view
    state["depth_misregistration_px"] = est.cross_baseline_px / state["scale"]


def cor_step(state, settings):
    if settings.model == "homography" or not settings.estimate_cor:
        return
    if state["scale_index"] > settings.cor_from_scale:
        return
    grey = {k: _grey(state["latent"][k]) for k in LENSES}
    cor, info = estimate_cor(
        state["rig"],
        grey,
        state["blurred_grey"],
        state["depth"],
        state["grid"].poses,
        state["mdf"],
        state["rig"].cor,
        max_pixels=settings.cor_max_pixels,
        max_nfev=settings.cor_max_nfev,
        compensate=settings.cor_compensate,
    )
    state["rig"] = state["rig"].with_cor(cor)
    state["last"]["cor_info"] = info


def mdf_step(state, settings):
    grid = state["grid"]
    alpha = _prior_alpha(state["rig"], state["scale_index"], settings)
    select = dict(
        max_pixels=settings.mdf_max_pixels,
        fraction=settings.mdf_fraction,
        sampling=settings.mdf_sampling,
        border=4,
        rng=settings.seed,
    )
    ops, sharp = {}, {}
    for k in LENSES:
        ops[k] = _operator(state, k, grid.poses, state["mdf"][k], cache=False)
        sharp[k] = _grey(state["latent"][k])
        if settings.edge_prediction:
            sharp[k] = shock_filter(
                sharp[k], iterations=settings.shock_iterations, sigma=settings.shock_sigma
            )
    if settings.mdf_joint:
        mdfs, info = estimate_mdf_pair(
            ops,
            sharp,
            state["blurred_grey"],
            alpha=alpha,
            x0=state["mdf"],
            keep_gradients=settings.keep_gradients,
            **select,
        )
        state["last"]["mdf_info"] = info
    else:
        mdfs = {}
        for k, other in (("narrow", "wide"), ("wide", "narrow")):
            mdfs[k], info = estimate_mdf(
                ops[k],
                sharp[k],
                state["blurred_grey"][k],
                keep_gradients=settings.keep_gradients,
                prior=mdfs.get(other, state["mdf"][other]),
                alpha=alpha * _prior_focal_factor(state["rig"], k, other, settings),
                lam=settings.lambda3,
                x0=state["mdf"][k],
                constraint=settings.mdf_constraint,
                tikhonov=settings.mdf_tikhonov,
                tikhonov_threshold=settings.mdf_threshold,
                basis=_lens_basis(state, k) if settings.mdf_lens_lattice else None,
                **select,
            )
            state["last"][f"mdf_info_{k}"] = info
    for k in LENSES:
        # drop the long tail of tiny weights (as kernel estimators do), keep the mass 1
        w = mdfs[k]
        w = np.where(w >= settings.support_threshold * w.max(), w, 0.0)
        state["mdf"][k] = w / w.sum()
    # keep only the (dilated) support of both MDFs
    new_grid = _carry(grid, state["mdf"], grid.step, state["bounds"], settings)
    for k in LENSES:
        state["mdf"][k] = _resplat(grid, state["mdf"][k], new_grid)
    state["grid"] = new_grid
    if settings.centre:
        state["last"]["centre_shift"] = centre_mdfs(state)


def _prior_alpha(rig, scale_index: int, settings) -> float:
    """DL-prior weight of the MDF step at ``scale_index`` (1 = full size).

    ``alpha_base^((9 - i) / 2)`` (S2f), times the windows' overlap to the
    power ``prior_overlap_power`` for the ``"window"`` prior; 0 for ``"none"``.
    """
    if settings.prior == "none":
        return 0.0
    alpha = settings.alpha_base ** ((9 - scale_index) / 2.0)
    if settings.prior == "window":
        alpha *= exposure_overlap(rig) ** settings.prior_overlap_power
    return alpha


def _lens_basis(state, k) -> np.ndarray | None:
    """:func:`coarse_basis` at lens ``k``'s own pixel step, or None where it is the grid's."""
    rig = state["rig"]
    ratio = max(rig.narrow.focal_px, rig.wide.focal_px) / rig.lens(k).focal_px
    if ratio < 1.5:
        return None
    return coarse_basis(state["grid"], ratio)


def _prior_focal_factor(rig, lens, other, settings) -> float:
    """``min(1, (f_other / f_lens)^2)`` with ``Settings.prior_focal``, else 1.

    An MDF on the common pose lattice is seen at ``f`` pixels per radian: the
    longer lens resolves it ``f_n / f_w`` times finer, so the shorter lens's
    MDF is the weaker prior for it (and not the other way round).
    """
    if not settings.prior_focal:
        return 1.0
    ratio = rig.lens(other).focal_px / rig.lens(lens).focal_px
    return min(1.0, ratio**2)


def _warp_views(state, pose, interpolation) -> None:
    """Warp both latent images (``interpolation``) and depth maps (nearest) by one pose."""
    for k in LENSES:
        op = _operator(state, k, np.asarray(pose, np.float64)[None, :], np.ones(1), cache=False)
        mx, my = op.sample_points(0)

        def remap(a, interp, mx=mx, my=my):
            return cv2.remap(a, mx, my, interp, borderMode=cv2.BORDER_REPLICATE)

        img = np.ascontiguousarray(state["latent"][k], np.float32)
        state["latent"][k] = np.clip(remap(img, interpolation), 0, 1).reshape(img.shape)
        state["depth"][k] = remap(state["depth"][k], cv2.INTER_NEAREST)
        if k == "wide" and "depth_wide_measured" in state:
            mask = state["depth_wide_measured"].astype(np.uint8)
            state["depth_wide_measured"] = remap(mask, cv2.INTER_NEAREST).astype(bool)


def centre_mdfs(state) -> np.ndarray:
    """Fix the global-pose ambiguity: move the MDFs' mean pose to the identity.

    ``B = sum_p w_p W_p L`` is unchanged (to first order in the rotation) when
    the poses become ``p - c`` and the latent image ``W_c L``. ``c`` is the
    lattice point nearest the mean pose of both MDFs (their average, so the
    two lenses keep their relative pose), so the MDF weights move without
    resampling. The latent images and depth maps of ``state`` are warped by
    ``c`` (bilinear and nearest), the grid's lattice indices shifted.

    Nothing moves if the shifted grid would leave the scale's pose bounds.

    Returns
    -------
    (3,) int ndarray
        The lattice shift applied (zeros if none).
    """
    grid = state["grid"]
    mean = sum(state["mdf"][k] @ grid.indices for k in LENSES) / len(LENSES)
    shift = np.rint(mean).astype(np.int64)
    bounds = state["bounds"]
    inside = np.all(np.abs(grid.indices - shift) <= np.abs(bounds.indices).max(axis=0), axis=1)
    if not shift.any() or not inside.all():
        return np.zeros(3, np.int64)
    _warp_views(state, shift * grid.step, cv2.INTER_LINEAR)
    state["grid"] = PoseGrid(grid.step, grid.indices - shift)
    return shift


def _centre_depth_and_cor(depth_map, rig, k) -> tuple[float, np.ndarray]:
    """Median finite depth of a lens (metres, ``inf`` if none) and its COR in its frame."""
    return median_depth(depth_map), lens_cor(rig.cor, rig.lens_baseline(k))


def register_to_input(state) -> np.ndarray:
    """Translate the latent images onto their blurred inputs by one common pose.

    For each lens the sub-pixel translation ``d_k`` (pixels) that best
    registers the latent image to the blurred one is the phase-correlation
    peak (:func:`dualdeblur.metrics.align_translation`); the pan/tilt ``c``
    solves ``J_k c = d_k`` for both lenses in the least-squares sense (``J_k``
    the centre pixel's motion per radian, :func:`pan_tilt_jacobian`, at the
    lens's median depth). The latent images (bicubic) and depth maps (nearest)
    are warped by ``c`` and the pose grid's poses become ``p - c``, so that
    ``sum_p w_p W_p L`` is unchanged to first order. A lens whose peak is not
    trusted (beyond ``max_shift``) asks for no shift.

    Returns
    -------
    (3,) float ndarray
        The pose ``c`` (radians; roll 0).
    """
    rig = state["rig"]
    rows, rhs = [], []
    for k in LENSES:
        _, shift = align_translation(_grey(state["latent"][k]), state["blurred_grey"][k])
        depth, cor = _centre_depth_and_cor(state["depth"][k], rig, k)
        rows.append(pan_tilt_jacobian(rig.lens(k), depth=depth, cor=cor))
        rhs.append(shift[::-1])  # (row, col) -> (x, y)
    c2, *_ = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)
    c = np.array([c2[0], c2[1], 0.0])
    if c.any():
        _warp_views(state, c, cv2.INTER_CUBIC)
    state["poses"] = state["grid"].poses - c
    return c


def latent_step(state, settings):
    rgb = state["rgb"]
    for k in LENSES:
        blurred = state["blurred"][k] if rgb else state["blurred_grey"][k]
        x0 = state["latent"][k]
        if rgb and x0.ndim == 2:
            x0 = _rgb_start(x0, state["blurred"][k])
        elif not rgb and x0.ndim == 3:
            x0 = _grey(x0)
        poses, mdf = state["grid"].poses, state["mdf"][k]
        if settings.latent_pose_merge > 1:
            poses, mdf = merge_poses(poses, mdf, settings.latent_pose_merge * state["grid"].step)
        # the maps of one scale's operators recycle the same memory (MapPool)
        pool = state.setdefault("map_pool", MapPool())
        lens_op = _operator(state, k, poses, mdf, cache=True, active=True, pool=pool)
        op = WarpAdjoint(lens_op) if settings.fast_adjoint else lens_op
        kw = {}
        if settings.latent_max_iter is not None:
            kw["max_iter"] = settings.latent_max_iter
        if settings.latent_cg_iter is not None:
            kw["cg_iter"] = settings.latent_cg_iter
        weight = settings.tv_weight if rgb else settings.tv_weight_intermediate
        state["latent"][k] = np.clip(
            tv_deblur(op, blurred, tv_weight=weight, x0=x0, **kw), 0, 1
        ).astype(np.float32)
        lens_op.release()


@dataclass(frozen=True)
class Steps:
    """The step functions of one alternation, run in this order (strategy pattern)."""

    depth: Callable = depth_step
    cor: Callable = cor_step
    mdf: Callable = mdf_step
    latent: Callable = latent_step

    def items(self):
        return (
            ("depth", self.depth),
            ("cor", self.cor),
            ("mdf", self.mdf),
            ("latent", self.latent),
        )


def _carry(grid: PoseGrid, mdfs, step, bounds, settings) -> PoseGrid:
    """The dilated support of both MDFs on the lattice ``step``, at most ``max_poses`` poses.

    Over the cap the support threshold is raised (x1.5 at a time) until the
    grid fits: the weakest poses go first.
    """
    w_sum = mdfs["narrow"] + mdfs["wide"]
    threshold = settings.support_threshold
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


def _uniform_start(state, images, rig, grid, settings):
    """Latent images and MDFs from the uniform L0 estimate of each lens (``start="uniform"``)."""
    for k in LENSES:
        lens = rig.lens(k)
        blur_k = settings.max_blur_px * lens.focal_px / rig.max_focal_px
        st = uniform_start(_grey(images[k]), blur_k)
        depth, cor = _centre_depth_and_cor(state["depth"][k], rig, k)
        state["mdf"][k] = kernel_to_mdf(
            st.kernel, rig.scaled(st.kernel_scale).lens(k), grid, depth=depth, cor=cor
        )
        state["latent"][k] = _resize(st.latent, state["rig"].lens(k))


def _rgb_start(grey_latent, blurred_rgb):
    """An RGB start from a grey latent image: add the blurred image's chroma."""
    return np.clip(blurred_rgb - _grey(blurred_rgb)[..., None] + grey_latent[..., None], 0, 1)


def _resplat(grid: PoseGrid, w, new_grid: PoseGrid) -> np.ndarray:
    w = np.asarray(w, np.float64)
    act = w > 0
    out = splat_to_grid(grid.poses[act], w[act], new_grid)
    s = out.sum()
    return out / s if s > 0 else new_grid.delta()


def _operator(
    state, k, poses, mdf, *, cache: bool, active: bool = False, pool: MapPool | None = None
) -> LensBlur:
    rig = state["rig"]
    depth = state["depth"][k]
    if active:
        keep = np.asarray(mdf) > 0
        poses, mdf = poses[keep], np.asarray(mdf)[keep]
    if state["model"] == "homography":
        return LensBlur(rig.lens(k), depth, poses, mdf, np.zeros(3), cache_maps=cache, pool=pool)
    return LensBlur.from_rig(rig, k, depth, poses, mdf, cache_maps=cache, pool=pool)


# ----------------------------------------------------------------------- driver
def _check_inputs(narrow, wide, rig):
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


def deblur(
    narrow,
    wide,
    rig: Rig,
    *,
    settings: Settings | None = None,
    steps: Steps | None = None,
    progress: Callable[[str], None] | None = None,
) -> Result:
    """Blind deblurring of a dual-lens pair (DL-BMD).

    Parameters
    ----------
    narrow, wide : (H, W, 3) float32 in [0, 1]
        The blurred images; their sizes must match ``rig``'s lenses.
    rig : Rig
        Lenses, baseline and exposure windows; ``rig.cor`` is the COR's start.
    settings : Settings, optional
    steps : Steps, optional
        Step functions (default: DL-BMD's).
    progress : callable(str), optional
        Called with one line per scale/iteration/stage.

    Returns
    -------
    Result
    """
    settings = settings or Settings()
    steps = steps or Steps()
    say = progress or (lambda msg: None)
    images = _check_inputs(narrow, wide, rig)
    roll = settings.max_roll_px if settings.max_roll_px is not None else settings.max_blur_px / 4
    timings = {name: 0.0 for name, _ in steps.items()}
    history = []
    state: dict = {"model": settings.model, "last": {}}
    scales = settings.scales()
    t_start = time.perf_counter()
    for si, scale in enumerate(scales):
        scale_index = len(scales) - si  # paper's i: 1 = full size
        rig_s = replace(rig.scaled(scale), cor=state["rig"].cor if "rig" in state else rig.cor)
        state["rig"] = rig_s
        state["scale_index"] = scale_index
        state["scale"] = scale
        state["map_pool"] = MapPool()  # new image size: the last scale's maps are freed
        state["blurred"] = {k: _resize(images[k], rig_s.lens(k)) for k in LENSES}
        state["blurred_grey"] = {k: _grey(state["blurred"][k]) for k in LENSES}
        grid_scale = scale
        if si == len(scales) - 1:
            grid_scale = scale / settings.final_pose_step  # the finest scale's lattice
        bounds = pose_grid(rig, settings.max_blur_px, scale=grid_scale, max_roll_px=roll)
        state["bounds"] = bounds
        if si == 0:
            state["grid"] = bounds
            state["mdf"] = {k: bounds.delta() for k in LENSES}
            state["latent"] = {k: shock_filter(state["blurred_grey"][k]) for k in LENSES}
            inf = {k: np.full(rig_s.lens(k).shape, np.inf, np.float32) for k in LENSES}
            state["depth"] = inf
            state["depth_wide_measured"] = np.zeros(rig_s.wide.shape, bool)
            if settings.model != "homography":
                # depth from the blurred pair (thesis §5.4)
                saved = state["latent"]
                state["latent"] = state["blurred_grey"]
                steps.depth(state, settings)
                state["latent"] = saved
            if settings.start == "uniform":
                t = time.perf_counter()
                _uniform_start(state, images, rig, bounds, settings)
                timings["start"] = time.perf_counter() - t
        else:
            grid = state["grid"]
            new_grid = _carry(grid, state["mdf"], bounds.step, bounds, settings)
            state["mdf"] = {k: _resplat(grid, state["mdf"][k], new_grid) for k in LENSES}
            state["grid"] = new_grid
            state["latent"] = {k: _resize(state["latent"][k], rig_s.lens(k)) for k in LENSES}
            state["depth"] = {
                k: cv2.resize(
                    state["depth"][k], rig_s.lens(k).shape[::-1], interpolation=cv2.INTER_NEAREST
                )
                for k in LENSES
            }
            state["depth_wide_measured"] = cv2.resize(
                state["depth_wide_measured"].astype(np.uint8),
                rig_s.wide.shape[::-1],
                interpolation=cv2.INTER_NEAREST,
            ).astype(bool)
        last_scale = si == len(scales) - 1
        step_settings = settings.for_scale(scale_index, rig)
        n_iter = settings.iterations
        if last_scale and settings.final_iterations is not None:
            n_iter = settings.final_iterations
        for it in range(1, n_iter + 1):
            state["rgb"] = last_scale and it > n_iter - settings.rgb_iterations
            state["last"] = {}
            rec = {"scale": scale_index, "iteration": it, "size": rig_s.narrow.shape}
            for name, fn in steps.items():
                t = time.perf_counter()
                fn(state, step_settings)
                dt = time.perf_counter() - t
                timings[name] += dt
                rec[f"t_{name}"] = dt
            rec.update(
                n_poses=len(state["grid"]),
                cor=state["rig"].cor.tolist(),
                rgb=bool(state["rgb"]),
                depth_misregistration_px=state.get("depth_misregistration_px"),
            )
            history.append(rec)
            say(
                f"scale {scale_index} ({rig_s.narrow.width}x{rig_s.narrow.height}) iteration "
                f"{it}/{n_iter}: "
                + ", ".join(f"{n} {rec['t_' + n]:.2f}s" for n, _ in steps.items())
                + f"; {len(state['grid'])} poses, COR "
                f"{np.round(state['rig'].cor, 3).tolist()} m"
            )
    state["poses"] = state["grid"].poses
    if settings.register:
        t = time.perf_counter()
        state["last"]["register_pose"] = register_to_input(state)
        timings["register"] = time.perf_counter() - t
    timings["total"] = time.perf_counter() - t_start
    final = {n: history[-1][f"t_{n}"] for n, _ in steps.items()}
    out = {k: state["latent"][k] for k in LENSES}
    for k in LENSES:
        if out[k].ndim == 2:
            out[k] = _rgb_start(out[k], images[k])
    return Result(
        narrow=out["narrow"],
        wide=out["wide"],
        depth_narrow=state["depth"]["narrow"],
        depth_wide=state["depth"]["wide"],
        depth_wide_measured=state["depth_wide_measured"],
        poses=state["poses"],
        mdf_narrow=state["mdf"]["narrow"],
        mdf_wide=state["mdf"]["wide"],
        cor=state["rig"].cor.copy(),
        timings=timings,
        final_timings=final,
        history=history,
        settings=settings,
        depth_misregistration_px=float(state.get("depth_misregistration_px", math.nan)),
    )


def settings_dict(settings: Settings) -> dict:
    """Settings as a JSON-friendly dict."""
    d = asdict(settings)
    d["depth_bounds"] = list(d["depth_bounds"])
    return d
