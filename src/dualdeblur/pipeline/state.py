"""The typed state of the scale-space driver, and what :func:`deblur` returns.

Conventions
-----------
Per-lens values are dicts keyed by the lens names of
:data:`dualdeblur.camera.LENSES` (``"narrow"``, ``"wide"``). Images are float32
in [0, 1] at the current scale, ``(H, W)`` grey or ``(H, W, 3)`` RGB; depth
maps float32 metres (``inf`` where no depth is known); MDFs (N,) float64 on
``grid``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..blur import MapPool
from ..camera import Rig
from ..poses import PoseGrid
from ..solve.depth import MISREGISTRATION_PX

__all__ = ["Result", "State"]

PerLens = dict[str, np.ndarray]


@dataclass
class State:
    """What the steps read and update at one scale of the alternation.

    Attributes
    ----------
    rig : Rig
        The rig at this scale, with the current COR estimate.
    scale_index : int
        The paper's scale index ``i`` (1 = full size).
    scale : float
        Image scale of this level (1 = full size).
    blurred, blurred_grey : dict of (H, W, 3) / (H, W) float32
        The blurred inputs at this scale, RGB and grey.
    bounds : PoseGrid
        All poses this scale's grid may hold (the blur range).
    grid : PoseGrid
        The current pose grid: the dilated support of both MDFs.
    mdf : dict of (N,) float64
        The current MDF of each lens on ``grid``.
    latent : dict of (H, W) or (H, W, 3) float32
        The current latent (sharp) images.
    depth : dict of (H, W) float32, metres
        The current depth map of each lens.
    depth_wide_measured : (H, W) bool
        Wide-view pixels inside the narrow view's field (depth measured there).
    rgb : bool
        The latent step estimates RGB images in this iteration.
    depth_confidence : (H, W) float32 or None
        The last depth step's confidence in the narrow depth, in [0, 1]
        (:attr:`dualdeblur.solve.depth.DepthEstimate.confidence`); None
        before a depth step.
    depth_misregistration_px : float
        The last depth step's median shift across the baseline, pixels of the
        full-size narrow view (NaN if none ran).
    pool : MapPool
        Warp maps of this scale's operators, recycled between steps.
    info : dict
        Diagnostics of the steps of the current iteration (solver records).
    """

    rig: Rig
    scale_index: int
    scale: float
    blurred: PerLens
    blurred_grey: PerLens
    bounds: PoseGrid
    grid: PoseGrid
    mdf: PerLens
    latent: PerLens
    depth: PerLens
    depth_wide_measured: np.ndarray
    rgb: bool = False
    depth_confidence: np.ndarray | None = None
    depth_misregistration_px: float = math.nan
    pool: MapPool = field(default_factory=MapPool)
    info: dict = field(default_factory=dict)


@dataclass
class Result:
    """What :func:`dualdeblur.pipeline.deblur` returns (full size, DESIGN.md §5).

    Attributes
    ----------
    narrow, wide : (H, W, 3) float32 ndarray in [0, 1]
        The deblurred images.
    depth_narrow, depth_wide : (H, W) float32 ndarray, metres
        Depth per lens (``inf`` everywhere when no depth step ran).
    depth_wide_measured : (H, W) bool ndarray
        Wide pixels inside the narrow lens's field of view.
    poses : (N, 3) float64 ndarray, radians
        Rotation vectors of the MDFs' pose grid.
    mdf_narrow, mdf_wide : (N,) float64 ndarray
        The MDF of each lens (each sums to 1).
    cor : (3,) float64 ndarray, metres
        The centre of rotation, wide frame.
    timings : dict
        Stage name -> seconds over all scales (``"depth"``, ``"cor"``,
        ``"mdf"``, ``"latent"``, ``"centre"``, ``"total"``).
    final_timings : dict
        Stage name -> seconds of the finest scale's last iteration.
    history : list of dict
        One record per scale and iteration (sizes, times, poses, COR).
    settings : Settings
    depth_misregistration_px : float
        The views' offset across the baseline that the last depth step of the
        alternation measured (before the wide result was registered, see
        :attr:`depth_trusted`); pixels of the full-size narrow view; NaN if
        no depth step measured it.
    depth_confidence : (H, W) float32 ndarray in [0, 1], or None
        How far the narrow depth can be trusted per pixel (the share of
        left-right consistent stereo matches around it; 0 in occlusions, whose
        depth is the background's); None when no depth step measured it.
    """

    narrow: np.ndarray
    wide: np.ndarray
    depth_narrow: np.ndarray
    depth_wide: np.ndarray
    depth_wide_measured: np.ndarray
    poses: np.ndarray
    mdf_narrow: np.ndarray
    mdf_wide: np.ndarray
    cor: np.ndarray
    timings: dict = field(default_factory=dict)
    final_timings: dict = field(default_factory=dict)
    history: list = field(default_factory=list)
    settings: object = None
    depth_misregistration_px: float = math.nan
    depth_confidence: np.ndarray | None = None

    @property
    def depth_trusted(self) -> bool:
        """False when the last depth step saw the two views misregistered across the baseline.

        The views of a stereo pair differ along the baseline only; a shift
        across it (:attr:`depth_misregistration_px`, the median over the
        narrow view, full-size pixels) above
        :data:`dualdeblur.solve.depth.MISREGISTRATION_PX` means they sit at
        different camera poses (unequal exposure windows, a wrong rig file),
        and the part of that shift along the baseline was read as disparity:
        the depth may be wrong (by as much as that part's disparity). The
        pipeline then moves the wide result back across the baseline and
        estimates the depth again from the registered pair, which removes
        the part across it; the part along it cannot be measured, so the
        flag stays. True when it was not measured (no depth step).
        """
        return not abs(self.depth_misregistration_px) > MISREGISTRATION_PX
