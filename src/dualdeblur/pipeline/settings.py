"""Settings of DL-BMD: the adopted options only, each validated by name.

Defaults are the paper's numbers where it gives them (supplement S2f, thesis
§5.5), named and cited; the others are ours and were measured against the
paper's choice (docs/mdf.md, docs/latent.md, docs/benchmarks.md; the options
measured and not adopted are in docs/experiments/). Which steps run — the
dual-lens prior or not, the COR step, the normal-camera model, oracle parts —
is not a setting but a strategy (:class:`dualdeblur.pipeline.Steps`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from numbers import Integral, Real

from ..camera import Rig, exposure_overlap
from ..solve.depth import DEFAULT_DEPTH_BOUNDS
from ..solve.latent import TV_WEIGHT
from ..solve.mdf import ALPHA_BASE, TAIL_THRESHOLD, TIKHONOV_THRESHOLD, TIKHONOV_WEIGHT

__all__ = [
    "FINAL_PASS_LATENT_ITER",
    "INTERMEDIATE_TV_WEIGHT",
    "MAX_BLIND_PIXELS",
    "Settings",
    "settings_dict",
]

#: TV weight of the grey intermediate latent images of the coarser scales
#: (ours): a stronger prior there gives the MDF step cleaner edges.
INTERMEDIATE_TV_WEIGHT = 0.02

#: Pixels of the blind loop's finest level (ours): larger pairs are estimated
#: below it and deblurred once at full size (:attr:`Settings.max_blind_pixels`).
MAX_BLIND_PIXELS = 250_000

#: ADMM iterations of the final pass's latent step (ours): it starts from the
#: working level's latent images, upsampled, and more iterations cost time
#: without a gain in PSNR (docs/experiments/speed.md, 2026-12-17).
FINAL_PASS_LATENT_ITER = 6


@dataclass(frozen=True)
class Settings:
    """Settings of DL-BMD (:func:`dualdeblur.pipeline.deblur`).

    Attributes
    ----------
    n_scales : int
        Number of scales (S2f: 5).
    iterations : int
        Alternations per scale (S2f: 6).
    final_iterations : int or None
        Alternations at the finest scale, the RGB ones included; ``None``:
        ``iterations``. Fewer is faster.
    scale_factor : float
        Scale ``i`` is ``scale_factor^(i-1)`` of full size (S2f: ``1/sqrt(2)``).
    max_blur_px : float
        Largest blur (pixels, full size, on the longer lens) the pose grid
        covers (S2f's timing example: 30 px). The grid is pan and tilt.
    rgb_iterations : int
        The last this-many alternations of the finest scale estimate RGB latent
        images, the others grey (S2f: grey until the finest scale's 5th of 6).
    alpha_base : float
        DL-prior weight ``alpha_base^((9-i)/2)`` at scale ``i`` (S2f: 5).
    prior_overlap_power : float
        The DL prior is weighted by the exposure windows' overlap
        (intersection over union, 1 for equal windows) to this power (ours);
        the finest scale's grey TV weight moves towards its final value by the
        same weight (:meth:`for_scale`).
    tv_weight : float
        TV weight of the RGB latent step for images in [0, 1] (S2f's 0.005 for
        a data term without our 1/2: :data:`dualdeblur.solve.latent.TV_WEIGHT`).
    tv_weight_intermediate : float
        TV weight of the grey latent images of the coarser scales (ours).
    final_tv_weight_intermediate : float
        TV weight of the finest scale's grey latent images (the paper's
        ``TV_WEIGHT``).
    keep_gradients : float in (0, 1]
        The MDF step uses only this share of the latent image's gradients,
        the strongest (Cho & Lee 2009).
    mdf_max_pixels : int
        Pixels (a uniform random subset) the MDF step fits.
    mdf_tikhonov : float
        Relative Tikhonov weight of the MDF step
        (:data:`dualdeblur.solve.mdf.TIKHONOV_WEIGHT`).
    mdf_threshold : float in [0, 1)
        After the MDF step, weights below ``mdf_threshold * max`` are set to 0
        (Pan et al. 2014's clean-up; :data:`dualdeblur.solve.mdf.TIKHONOV_THRESHOLD`)
        unless ``mdf_tail_threshold`` keeps them.
    mdf_tail_threshold : float in [0, mdf_threshold]
        Weights from ``mdf_tail_threshold * max`` up stay where they connect
        on the pose lattice to one above ``mdf_threshold * max``
        (:func:`dualdeblur.solve.mdf.connected_tail`,
        :data:`dualdeblur.solve.mdf.TAIL_THRESHOLD`); ``mdf_threshold``: the
        plain clean-up. The pose grid carried on is the dilated support of
        both MDFs above this share of their sum's largest weight.
    support_dilation : int
        The support kept for the next estimate (and scale) is dilated by this
        many lattice steps.
    max_poses : int or None
        Cap on the pose grid carried between steps and scales; over it the
        threshold of the carried support rises until the grid fits.
    depth_bounds : (near, far), metres
        Range of the depth step.
    latent_max_iter, latent_cg_iter : int
        ADMM and conjugate-gradient iterations of each latent step.
    latent_pose_merge : float
        The latent steps blur with a cheaper MDF: poses within cells of this
        many lattice steps per axis merge into their weighted mean
        (:func:`dualdeblur.poses.merge_poses`); 1: the MDF's own poses.
    max_blind_pixels : int or None
        The blind alternations run on the pyramid's levels whose narrow
        image has at most this many pixels (at least on the coarsest); a
        larger pair is then deblurred once at full size with the estimated
        MDFs (one depth step and one RGB latent step, the *final pass*).
        ``None``: every level, up to full size.
    final_pass_latent_iter : int or None
        ADMM iterations of the final pass's latent step (it starts from the
        working level's latent images, upsampled); ``None``: ``latent_max_iter``.
    seed : int
        Seed of the MDF step's pixel subsampling.
    """

    n_scales: int = 5
    iterations: int = 6
    final_iterations: int | None = None
    scale_factor: float = 1.0 / math.sqrt(2.0)
    max_blur_px: float = 30.0
    rgb_iterations: int = 2
    alpha_base: float = ALPHA_BASE
    prior_overlap_power: float = 2.0
    tv_weight: float = TV_WEIGHT
    tv_weight_intermediate: float = INTERMEDIATE_TV_WEIGHT
    final_tv_weight_intermediate: float = TV_WEIGHT
    keep_gradients: float = 0.1
    mdf_max_pixels: int = 20000
    mdf_tikhonov: float = TIKHONOV_WEIGHT
    mdf_threshold: float = TIKHONOV_THRESHOLD
    mdf_tail_threshold: float = TAIL_THRESHOLD
    support_dilation: int = 1
    max_poses: int | None = 600
    depth_bounds: tuple[float, float] = DEFAULT_DEPTH_BOUNDS
    latent_max_iter: int = 10
    latent_cg_iter: int = 1
    latent_pose_merge: float = 2.0
    max_blind_pixels: int | None = MAX_BLIND_PIXELS
    final_pass_latent_iter: int | None = FINAL_PASS_LATENT_ITER
    seed: int = 0

    def __post_init__(self):
        for name in (
            "n_scales",
            "iterations",
            "rgb_iterations",
            "mdf_max_pixels",
            "latent_max_iter",
            "latent_cg_iter",
        ):
            _check_int(self, name, lo=1)
        _check_int(self, "support_dilation", lo=0)
        _check_int(self, "seed", lo=0)
        optional = ("final_iterations", "max_poses", "max_blind_pixels", "final_pass_latent_iter")
        for name in optional:
            if getattr(self, name) is not None:
                _check_int(self, name, lo=1, none="or None")
        _check_real(self, "scale_factor", lo=0, hi=1, closed="()")
        _check_real(self, "max_blur_px", lo=0, closed="(")
        _check_real(self, "alpha_base", lo=0, closed="(")
        for name in (
            "prior_overlap_power",
            "tv_weight",
            "tv_weight_intermediate",
            "final_tv_weight_intermediate",
            "mdf_tikhonov",
        ):
            _check_real(self, name, lo=0, closed="[")
        _check_real(self, "keep_gradients", lo=0, hi=1, closed="(]")
        _check_real(self, "mdf_threshold", lo=0, hi=1, closed="[)")
        _check_real(self, "mdf_tail_threshold", lo=0, hi=1, closed="[)")
        if self.mdf_tail_threshold > self.mdf_threshold:
            raise ValueError(
                f"mdf_tail_threshold must be at most mdf_threshold ({self.mdf_threshold:g}), "
                f"got {self.mdf_tail_threshold!r}"
            )
        _check_real(self, "latent_pose_merge", lo=1, closed="[")
        bounds = self.depth_bounds
        if (
            not isinstance(bounds, tuple | list)
            or len(bounds) != 2
            or not all(isinstance(v, Real) and math.isfinite(v) for v in bounds)
            or not 0 < bounds[0] < bounds[1]
        ):
            raise ValueError(
                f"depth_bounds must be (near, far) metres with 0 < near < far, got {bounds!r}"
            )
        object.__setattr__(self, "depth_bounds", (float(bounds[0]), float(bounds[1])))

    def for_scale(self, scale_index: int, rig: Rig | None = None) -> Settings:
        """The settings the steps see at scale ``scale_index`` (1 = full size).

        At the finest scale ``final_tv_weight_intermediate`` replaces
        ``tv_weight_intermediate``; with a ``rig`` whose exposure windows
        differ, only in part: the weight moves from the coarse scales' value
        towards the final one by ``exposure_overlap(rig) ** prior_overlap_power``
        (1 for equal windows, the weight of the DL prior). Elsewhere the
        settings themselves.
        """
        if scale_index != 1:
            return self
        w = 1.0 if rig is None else exposure_overlap(rig) ** self.prior_overlap_power
        coarse, target = self.tv_weight_intermediate, self.final_tv_weight_intermediate
        return replace(
            self, tv_weight_intermediate=target if w == 1 else coarse + w * (target - coarse)
        )

    def blind_scales(self, rig: Rig) -> list[float]:
        """Image scales of the blind loop for ``rig``, coarse to fine.

        The pyramid's levels (:meth:`scales`) whose narrow image has at most
        ``max_blind_pixels`` pixels, and at least the coarsest; when the
        finest of them is not 1, a final pass at full size follows.
        """
        levels = self.scales()
        if self.max_blind_pixels is None:
            return levels
        pixels = rig.narrow.width * rig.narrow.height
        kept = [s for s in levels if s * s * pixels <= self.max_blind_pixels]
        return kept or levels[:1]

    def scales(self) -> list[float]:
        """Image scale of each level, coarse to fine (the last is 1)."""
        return [self.scale_factor ** (i - 1) for i in range(self.n_scales, 0, -1)]

    def iterations_at(self, scale_index: int) -> int:
        """Alternations at scale ``scale_index`` (1 = full size)."""
        if scale_index == 1 and self.final_iterations is not None:
            return self.final_iterations
        return self.iterations


def _check_int(settings, name: str, *, lo: int, none: str = "") -> None:
    v = getattr(settings, name)
    if isinstance(v, bool) or not isinstance(v, Integral) or v < lo:
        tail = f" {none}" if none else ""
        raise ValueError(f"{name} must be an integer >= {lo}{tail}, got {v!r}")


def _check_real(settings, name: str, *, lo: float, hi: float = math.inf, closed: str) -> None:
    """``closed`` names the interval's brackets: "(" / "[" for ``lo``, ")" / "]" for ``hi``."""
    v = getattr(settings, name)
    ok = isinstance(v, Real) and not isinstance(v, bool) and math.isfinite(v)
    if ok:
        ok = (v > lo if closed[0] == "(" else v >= lo) and (
            hi == math.inf or (v < hi if closed[-1] == ")" else v <= hi)
        )
    if not ok:
        left = closed[0]
        right = closed[1] if len(closed) > 1 else ")"
        span = f"{left}{lo:g}, {'inf' if hi == math.inf else f'{hi:g}'}{right}"
        raise ValueError(f"{name} must be a finite number in {span}, got {v!r}")


def settings_dict(settings: Settings) -> dict:
    """Settings as a JSON-friendly dict (field name -> value)."""
    d = asdict(settings)
    d["depth_bounds"] = list(d["depth_bounds"])
    return d
