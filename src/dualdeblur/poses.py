"""Discrete 3D rotation spaces (pose grids) and MDFs on them.

A :class:`PoseGrid` is a set of points of a regular lattice in rotation-vector
space: ``poses = indices * step``. The step is chosen so that one step moves
the image by about one pixel on the lens with the larger focal length in
pixels (the finest motion that lens can resolve, DESIGN.md §3):

* about x (tilt) and y (pan): ``step = 1 / f`` radians, since a rotation
  ``theta`` moves the image centre by ``f * tan(theta) ~ f * theta`` pixels;
* about z (roll): ``step = 1 / r`` radians, ``r`` the half-diagonal of that
  lens, since a roll moves the image corner by ``r * theta`` pixels.

The range follows a maximum blur length ``L`` in pixels (at the grid's scale):
``|index| <= ceil(L)`` on every axis, i.e. every trajectory whose image motion
stays within ``L`` pixels of the identity pose fits. Between scales, the MDF's
support is carried (:func:`carry_support`): the active poses of a coarse
estimate are mapped to the finer lattice and dilated, so the grid stays small.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "PoseGrid",
    "carry_support",
    "grid_steps",
    "merge_poses",
    "pose_grid",
    "splat_to_grid",
]


def grid_steps(rig, scale: float = 1.0) -> np.ndarray:
    """(3,) pose-grid steps in radians for a rig seen at image ``scale``.

    Parameters
    ----------
    rig : Rig
    scale : float
        Image scale (1 = full resolution).

    Returns
    -------
    (3,) float64 ndarray, radians per step: ``(1/f, 1/f, 1/r)``.
    """
    lens = max((rig.narrow, rig.wide), key=lambda ln: ln.focal_px)
    f = lens.focal_px * scale
    r = 0.5 * math.hypot(lens.width, lens.height) * scale
    return np.array([1.0 / f, 1.0 / f, 1.0 / r])


@dataclass(frozen=True, eq=False)
class PoseGrid:
    """A set of lattice points in rotation-vector space.

    Parameters
    ----------
    step : (3,) float, radians
        Lattice spacing per axis.
    indices : (N, 3) int
        Integer lattice coordinates of the poses (unique).
    """

    step: np.ndarray
    indices: np.ndarray

    def __post_init__(self):
        step = np.asarray(self.step, dtype=np.float64).reshape(3)
        if not np.all(step > 0):
            raise ValueError(f"pose-grid steps must be > 0, got {step}")
        idx = np.asarray(self.indices, dtype=np.int64).reshape(-1, 3)
        object.__setattr__(self, "step", step)
        object.__setattr__(self, "indices", idx)

    def __len__(self) -> int:
        return self.indices.shape[0]

    @property
    def poses(self) -> np.ndarray:
        """(N, 3) float64 rotation vectors (radians)."""
        return self.indices * self.step

    def identity_index(self) -> int:
        """Position of the identity pose in the grid (``ValueError`` if absent)."""
        hit = np.flatnonzero(np.all(self.indices == 0, axis=1))
        if hit.size == 0:
            raise ValueError("the pose grid does not contain the identity pose")
        return int(hit[0])

    def delta(self) -> np.ndarray:
        """(N,) MDF that is a Kronecker delta at the identity pose."""
        w = np.zeros(len(self))
        w[self.identity_index()] = 1.0
        return w

    def lookup(self, indices) -> np.ndarray:
        """Positions of lattice ``indices`` (M, 3) in the grid; -1 where absent."""
        q = np.asarray(indices, dtype=np.int64).reshape(-1, 3)
        keys = _keys(self.indices)
        order = np.argsort(keys)
        sk = keys[order]
        qk = _keys(q)
        pos = np.searchsorted(sk, qk)
        pos = np.clip(pos, 0, max(len(sk) - 1, 0))
        found = (len(sk) > 0) & (sk[pos] == qk) if len(sk) else np.zeros(len(qk), bool)
        return np.where(found, order[pos], -1)

    def subset(self, mask) -> PoseGrid:
        """The grid restricted to ``mask`` (boolean (N,) or index array)."""
        return PoseGrid(self.step, self.indices[mask])


_KEY_OFFSET = 1 << 20


def _keys(idx: np.ndarray) -> np.ndarray:
    i = idx.astype(np.int64) + _KEY_OFFSET
    if np.any(i < 0) or np.any(i >= 2 * _KEY_OFFSET):
        raise ValueError("pose-grid index out of range (|index| must be < 2**20)")
    return (i[:, 0] << 42) | (i[:, 1] << 21) | i[:, 2]


def pose_grid(rig, max_blur_px: float, *, scale: float = 1.0, max_roll_px=None) -> PoseGrid:
    """Full pose grid for a rig at an image scale.

    Parameters
    ----------
    rig : Rig
    max_blur_px : float, pixels at full resolution
        Largest image motion to represent on the lens with the larger focal
        length (pan/tilt at the centre, roll at the corner).
    scale : float
        Image scale; the range and the step both follow it.
    max_roll_px : float, optional
        Largest roll motion at the image corner (pixels, full resolution);
        default ``max_blur_px``.

    Returns
    -------
    PoseGrid
        ``(2 Lxy + 1)^2 (2 Lz + 1)`` poses, ``L = ceil(px * scale)``.
    """
    if not (np.isfinite(max_blur_px) and max_blur_px >= 0):
        raise ValueError(f"max_blur_px must be >= 0, got {max_blur_px!r}")
    roll = max_blur_px if max_roll_px is None else max_roll_px
    if not (np.isfinite(roll) and roll >= 0):
        raise ValueError(f"max_roll_px must be >= 0, got {max_roll_px!r}")
    lxy = int(math.ceil(max_blur_px * scale - 1e-9))
    lz = int(math.ceil(roll * scale - 1e-9))
    axes = [np.arange(-lxy, lxy + 1), np.arange(-lxy, lxy + 1), np.arange(-lz, lz + 1)]
    idx = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    return PoseGrid(grid_steps(rig, scale), idx)


def splat_to_grid(poses, weights, grid: PoseGrid, *, mode: str = "linear") -> np.ndarray:
    """Resample weighted continuous poses onto a grid's lattice points.

    Parameters
    ----------
    poses : (M, 3) array_like, radians
    weights : (M,) array_like
        Non-negative weights (e.g. fraction of exposure at each pose).
    grid : PoseGrid
    mode : {"linear", "nearest"}
        Trilinear splatting (preserves the weighted mean pose) or nearest
        lattice point.

    Returns
    -------
    (N,) float64 ndarray
        MDF on ``grid``. Weight falling on lattice points outside the grid is
        dropped; the total is preserved otherwise.
    """
    p = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    w = np.asarray(weights, dtype=np.float64).reshape(-1)
    if w.shape[0] != p.shape[0]:
        raise ValueError(f"need one weight per pose: {p.shape[0]} poses, {w.shape[0]} weights")
    u = p / grid.step
    out = np.zeros(len(grid))
    if mode == "nearest":
        pos = grid.lookup(np.rint(u).astype(np.int64))
        ok = pos >= 0
        np.add.at(out, pos[ok], w[ok])
        return out
    if mode != "linear":
        raise ValueError(f"mode must be 'linear' or 'nearest', got {mode!r}")
    base = np.floor(u).astype(np.int64)
    frac = u - base
    for corner in itertools.product((0, 1), repeat=3):
        c = np.array(corner)
        wc = w * np.prod(np.where(c == 1, frac, 1.0 - frac), axis=1)
        pos = grid.lookup(base + c)
        ok = (pos >= 0) & (wc > 0)
        np.add.at(out, pos[ok], wc[ok])
    return out


def merge_poses(poses, weights, cell) -> tuple[np.ndarray, np.ndarray]:
    """Merge weighted poses that share a lattice cell into their weighted mean.

    A cheaper MDF for a blur operator: an operator costs one image warp per
    pose, and neighbouring lattice poses move the image by about a pixel
    each. Replacing the poses of one cell by a single pose at their weighted
    mean (with their summed weight) keeps the MDF's mass and, per cell, its
    mean pose; the blur changes only by the spread inside a cell (for a
    cell of 2 x 2 lattice steps, a fraction of a pixel in the PSF).

    Parameters
    ----------
    poses : (N, 3) array_like, radians
    weights : (N,) array_like
        Non-negative MDF weights; zero-weight poses are dropped.
    cell : (3,) array_like, radians
        Cell size per rotation axis. Cells are offset by a quarter cell from
        the origin, so that lattice points at multiples of the step never sit
        on a cell boundary.

    Returns
    -------
    poses : (M, 3) float64 ndarray, radians, M <= number of non-zero weights
    weights : (M,) float64 ndarray, same total as `weights`
    """
    p = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    w = np.asarray(weights, dtype=np.float64).reshape(-1)
    if w.shape[0] != p.shape[0]:
        raise ValueError(f"need one weight per pose: {p.shape[0]} poses, {w.shape[0]} weights")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError("weights must be finite and non-negative")
    cell = np.asarray(cell, dtype=np.float64).reshape(3)
    if not np.all(cell > 0):
        raise ValueError(f"cell sizes must be > 0 radians, got {cell}")
    keep = w > 0
    p, w = p[keep], w[keep]
    if p.shape[0] == 0:
        return p, w
    key = np.floor(p / cell + 0.25).astype(np.int64)
    _, inv = np.unique(key, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    n = int(inv.max()) + 1
    total = np.bincount(inv, weights=w, minlength=n)
    mean = np.stack([np.bincount(inv, weights=w * p[:, j], minlength=n) for j in range(3)], 1)
    return mean / total[:, None], total


def carry_support(
    grid: PoseGrid,
    mdf,
    step,
    *,
    threshold: float = 0.02,
    dilation: int = 1,
    bounds: PoseGrid | None = None,
) -> tuple[PoseGrid, np.ndarray]:
    """Carry an MDF's support to a finer lattice (coarse-to-fine).

    Parameters
    ----------
    grid : PoseGrid
        Grid of the current (coarse) estimate.
    mdf : (N,) array_like
        MDF on ``grid``.
    step : (3,) array_like, radians
        Lattice step of the next scale (:func:`grid_steps`).
    threshold : float
        Poses with ``mdf > threshold * max(mdf)`` are active.
    dilation : int
        Active lattice points are dilated by this many steps on every axis
        (a cube of side ``2 * dilation + 1``).
    bounds : PoseGrid, optional
        If given, the result is restricted to poses of this grid (its full
        range at the next scale).

    Returns
    -------
    new_grid : PoseGrid
        The dilated support on the finer lattice (always contains the
        identity pose).
    new_mdf : (N',) float64 ndarray
        The MDF splatted onto it (same total weight as the active part).
    """
    w = np.asarray(mdf, dtype=np.float64).reshape(-1)
    if w.shape[0] != len(grid):
        raise ValueError(f"mdf has {w.shape[0]} entries but the grid has {len(grid)} poses")
    if dilation < 0:
        raise ValueError(f"dilation must be >= 0, got {dilation}")
    step = np.asarray(step, dtype=np.float64).reshape(3)
    wmax = w.max() if w.size else 0.0
    active = w > threshold * wmax if wmax > 0 else np.zeros(w.shape, bool)
    centres = np.rint(grid.poses[active] / step).astype(np.int64)
    centres = np.vstack([centres, np.zeros((1, 3), np.int64)])
    r = np.arange(-dilation, dilation + 1)
    offsets = np.stack(np.meshgrid(r, r, r, indexing="ij"), axis=-1).reshape(-1, 3)
    cand = (centres[:, None, :] + offsets[None, :, :]).reshape(-1, 3)
    cand = np.unique(cand, axis=0)
    if bounds is not None:
        lo, hi = bounds.indices.min(axis=0), bounds.indices.max(axis=0)
        scale_b = bounds.step / step
        lo, hi = np.floor(lo * scale_b), np.ceil(hi * scale_b)
        keep = np.all((cand >= lo) & (cand <= hi), axis=1)
        cand = cand[keep]
    new_grid = PoseGrid(step, cand)
    new_mdf = splat_to_grid(grid.poses[active], w[active], new_grid)
    return new_grid, new_mdf
