"""The depth-aware blur operator of one lens (Eqs. 2-5).

A blurred image is the MDF-weighted sum of the sharp image warped to each pose
(Eq. 3)::

    B = sum_p w_p W_p(I)          W_p(I)(y) = I(s_p(y))

where ``s_p(y)`` is the inverse of the Eq. 4 mapping at pose ``p``
(:func:`dualdeblur.geometry.unmap_pixels`, with the depth at the target pixel
``y``) and ``I(s)`` is bilinear interpolation with replicated borders.

Conventions
-----------
* Images are float32, ``(H, W)`` or ``(H, W, C)``; pixel ``(x, y)`` is
  ``image[y, x]``.
* ``W_p`` is a **backward** warp: the value at target pixel ``y`` is read from
  the sharp image at ``s_p(y)``. It moves image content *forward* by Eq. 4: a
  point at ``x`` appears at ``map_pixels(x)``.
* The adjoint ``W_p^T`` scatters each target value back onto the four pixels
  around ``s_p(y)`` with the same bilinear weights, so ``forward`` and
  ``adjoint`` are exact transposes of one matrix (dot-test to float precision).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from .camera import Lens, check_image_matches
from .geometry import map_pixels, pose_projections, unmap_pixels

__all__ = [
    "LensBlur",
    "LensBlurWrapper",
    "MapPool",
    "WarpAdjoint",
    "bilinear_sample",
    "bilinear_splat",
    "remap_points",
]


# --------------------------------------------------------------------------- helpers
def _stencil(mx: np.ndarray, my: np.ndarray, height: int, width: int):
    """Flat indices and weights of the 4 bilinear neighbours (replicated border).

    Parameters
    ----------
    mx, my : (M,) float arrays, pixels
        Sample positions.

    Returns
    -------
    idx : (4, M) int64, flat indices into an ``(H, W)`` image
    wts : (4, M) float32 bilinear weights (sum to 1 per sample)
    """
    x0f = np.floor(mx)
    y0f = np.floor(my)
    fx = (mx - x0f).astype(np.float32)
    fy = (my - y0f).astype(np.float32)
    # clip before casting so that far-away samples cannot overflow int
    x0 = np.clip(x0f, -1, width).astype(np.int64)
    y0 = np.clip(y0f, -1, height).astype(np.int64)
    xa = np.clip(x0, 0, width - 1)
    xb = np.clip(x0 + 1, 0, width - 1)
    ya = np.clip(y0, 0, height - 1) * width
    yb = np.clip(y0 + 1, 0, height - 1) * width
    idx = np.stack([ya + xa, ya + xb, yb + xa, yb + xb])
    gx, gy = 1.0 - fx, 1.0 - fy
    wts = np.stack([gx * gy, fx * gy, gx * fy, fx * fy])
    return idx, wts


def bilinear_sample(image: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Bilinear samples of an image at sub-pixel points (replicated border).

    Parameters
    ----------
    image : (H, W) or (H, W, C) ndarray
    points : (..., 2) array_like, pixels ``(x, y)``

    Returns
    -------
    (...,) or (..., C) float32 ndarray
    """
    img = np.asarray(image, dtype=np.float32)
    h, w = img.shape[:2]
    pts = np.asarray(points, dtype=np.float64)
    lead = pts.shape[:-1]
    idx, wts = _stencil(pts[..., 0].ravel(), pts[..., 1].ravel(), h, w)
    flat = img.reshape(h * w, -1)
    out = np.einsum("km,kmc->mc", wts, flat[idx])
    return out.reshape(lead + img.shape[2:])


def remap_points(image: np.ndarray, points: np.ndarray) -> np.ndarray:
    """:func:`bilinear_sample` by ``cv2.remap``: the same samples, tens of times faster.

    OpenCV's float-map bilinear remap interpolates 1-, 3- and 4-channel
    float32 images with float weights (it matches :func:`bilinear_sample` to
    ~5e-6 for images in [0, 1]) but 2-channel ones with fixed-point weights
    (1/32 pixel); those are remapped one channel at a time here.

    Parameters
    ----------
    image : (H, W) or (H, W, C) ndarray
    points : (..., 2) array_like, pixels ``(x, y)``

    Returns
    -------
    (...,) or (..., C) float32 ndarray
    """
    pts = np.asarray(points)
    return _remap_xy(image, pts[..., 0], pts[..., 1])


#: (columns, most rows) of one ``cv2.remap`` of scattered points: both below
#: SHRT_MAX, OpenCV's limit on a map's sides.
_REMAP_LAYOUT = (8192, 32766)


def _remap_xy(image, mx, my) -> np.ndarray:
    """``cv2.remap`` (bilinear, replicated border) at positions ``(mx, my)`` of any shape."""
    img = np.ascontiguousarray(image, dtype=np.float32)
    if img.ndim == 3 and img.shape[2] == 2:
        # OpenCV interpolates 2-channel images with fixed-point weights (1/32 pixel);
        # 1, 3 and 4 channels with float weights: remap the two channels one by one
        return np.stack([_remap_xy(img[..., c], mx, my) for c in range(2)], axis=-1)
    lead = np.shape(mx)
    chans = img.shape[2:]
    if len(lead) == 2 and 0 < lead[1] < 32767:
        out = cv2.remap(
            img,
            np.ascontiguousarray(mx, np.float32),
            np.ascontiguousarray(my, np.float32),
            cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_REPLICATE,
        )
        return out.reshape(lead + chans)
    n = int(np.prod(lead, dtype=np.int64))
    # OpenCV wants maps narrower and shorter than SHRT_MAX: lay the points out in
    # rows of `cols`, at most `max_rows` rows per remap
    cols, max_rows = _REMAP_LAYOUT
    fx, fy = np.reshape(mx, -1), np.reshape(my, -1)
    out = np.empty((n,) + chans, np.float32)
    for a in range(0, n, cols * max_rows):
        b = min(n, a + cols * max_rows)
        rows = -(-(b - a) // cols)
        px = np.zeros(rows * cols, np.float32)
        py = np.zeros(rows * cols, np.float32)
        px[: b - a], py[: b - a] = fx[a:b], fy[a:b]
        part = cv2.remap(
            img,
            px.reshape(rows, cols),
            py.reshape(rows, cols),
            cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_REPLICATE,
        )
        out[a:b] = part.reshape((rows * cols,) + chans)[: b - a]
    return out.reshape(lead + chans)


def bilinear_splat(values: np.ndarray, points: np.ndarray, shape) -> np.ndarray:
    """Adjoint of :func:`bilinear_sample`: splat values at points onto a grid.

    Parameters
    ----------
    values : (M,) or (M, C) array_like
    points : (M, 2) array_like, pixels ``(x, y)``
    shape : (H, W) tuple

    Returns
    -------
    (H, W) or (H, W, C) float32 ndarray
    """
    h, w = shape
    v = np.asarray(values, dtype=np.float64)
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    idx, wts = _stencil(pts[:, 0], pts[:, 1], h, w)
    flat_idx = idx.ravel()
    vv = v.reshape(pts.shape[0], -1)
    out = np.empty((h * w, vv.shape[1]), np.float64)
    for c in range(vv.shape[1]):
        out[:, c] = np.bincount(flat_idx, weights=(wts * vv[:, c]).ravel(), minlength=h * w)
    return out.reshape((h, w) + v.shape[1:]).astype(np.float32)


def _check_depth(depth, lens: Lens) -> np.ndarray:
    d = np.asarray(depth, dtype=np.float32)
    if d.ndim != 2:
        raise ValueError(f"depth must be a 2-D (H, W) map in metres, got shape {d.shape}")
    if d.shape != lens.shape:
        raise ValueError(
            f"depth map is {d.shape[1]}x{d.shape[0]} but the {lens.name} lens is "
            f"{lens.width}x{lens.height}; resample the depth to the lens's image size"
        )
    if np.any(np.isnan(d)) or np.any(d <= 0):
        raise ValueError(
            "depth must be > 0 metres everywhere (inf allowed); it has NaN or <= 0 values: "
            "fill unknown depth first (dualdeblur.data.fill_depth)"
        )
    return d


#: Bytes of one strip of :meth:`LensBlur.forward`'s sum (a few MB: the sum's strip and
#: the warped strip stay in the last-level cache while all poses are added).
_STRIP_BYTES = 4 << 20


# --------------------------------------------------------------------------- map pool
class MapPool:
    """Recycled ``(H, W)`` float32 buffers for warp maps.

    A warp map of a 1280x720 image is 3.7 MB; an operator caches two per
    pose, hundreds of them, and a solver builds a new operator every step.
    Memory fresh from the system costs a page fault per page at its first
    touch: on the 2-core benchmark machine (a Firecracker VM) filling a fresh
    map takes ~10x as long as refilling a used one, a quarter of a latent
    step. Operators made with the same pool take their maps from it and
    :meth:`LensBlur.release` gives them back, so the next operator refills
    used memory.
    """

    def __init__(self):
        self._free: dict[tuple, list[np.ndarray]] = {}

    def take(self, shape) -> np.ndarray:
        """An uninitialised float32 array of ``shape`` (recycled if one is free)."""
        free = self._free.get(tuple(shape))
        return free.pop() if free else np.empty(shape, np.float32)

    def give(self, *arrays: np.ndarray) -> None:
        """Return arrays to the pool (they must not be used afterwards)."""
        for a in arrays:
            self._free.setdefault(a.shape, []).append(a)

    def __len__(self) -> int:
        return sum(len(v) for v in self._free.values())


# --------------------------------------------------------------------------- operator
@dataclass(frozen=True, eq=False)
class LensBlur:
    """Depth-aware, spatially varying blur of one lens (Eq. 3 with Eq. 4).

    Parameters
    ----------
    lens : Lens
        Intrinsics and image size.
    depth : (H, W) float32 ndarray, metres
        Depth of every pixel of the lens's image (> 0, ``inf`` allowed).
    poses : (N, 3) ndarray, radians
        Rotation vectors of the pose grid.
    mdf : (N,) ndarray
        Motion density function: non-negative weight of each pose.
    cor : (3,) ndarray, metres
        Centre of rotation **in this lens's frame**, ``l_c + l_b``
        (:meth:`from_rig` computes it).
    cache_maps : bool
        Keep each pose's warp maps after first use (``8 * H * W`` bytes per
        map and pose).
    pool : MapPool, optional
        Take the cached maps from this pool; :meth:`release` gives them back.

    Notes
    -----
    Forward: ``B = sum_p w_p W_p I``, one ``cv2.remap`` per active pose
    (``w_p > 0``) over cached float maps ``s_p``. Adjoint:
    ``A^T G = sum_p w_p W_p^T G``, a bilinear scatter (``numpy.bincount``)
    with the same weights, so ``<B x, y> = <x, B^T y>`` exactly.

    The operator never changes once made; :meth:`with_mdf` returns a new one
    that shares the cached warp maps (they depend on depth, poses and COR
    only). Memory for the cache: ``8 * H * W`` bytes per pose used.
    """

    lens: Lens
    depth: np.ndarray
    poses: np.ndarray
    mdf: np.ndarray
    cor: np.ndarray = field(default_factory=lambda: np.zeros(3))
    cache_maps: bool = True
    _cache: dict = field(default_factory=dict, repr=False, compare=False)
    pool: MapPool | None = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        if not isinstance(self.lens, Lens):
            raise TypeError(f"lens must be a dualdeblur.camera.Lens, got {type(self.lens)}")
        object.__setattr__(self, "depth", _check_depth(self.depth, self.lens))
        poses = np.asarray(self.poses, dtype=np.float64)
        if poses.ndim != 2 or poses.shape[1] != 3:
            raise ValueError(f"poses must be (N, 3) rotation vectors, got shape {poses.shape}")
        mdf = np.asarray(self.mdf, dtype=np.float64).reshape(-1)
        if mdf.shape[0] != poses.shape[0]:
            raise ValueError(
                f"mdf has {mdf.shape[0]} weights but there are {poses.shape[0]} poses"
            )
        if not np.all(np.isfinite(mdf)) or np.any(mdf < 0):
            raise ValueError("mdf must be finite and non-negative")
        cor = np.asarray(self.cor, dtype=np.float64).reshape(3)
        object.__setattr__(self, "poses", poses)
        object.__setattr__(self, "mdf", mdf)
        object.__setattr__(self, "cor", cor)
        if "inv_depth" not in self._cache:
            self._cache["inv_depth"] = (1.0 / self.depth).astype(np.float32)

    # ----------------------------------------------------------- construction
    @classmethod
    def from_rig(cls, rig, which: str, depth, poses, mdf, **kwargs) -> LensBlur:
        """Operator of the ``"narrow"`` or ``"wide"`` lens of a rig.

        ``poses`` are wide-frame rotation vectors (the MDFs' pose grid); the
        operator holds them in the lens's own frame, ``R q`` for the narrow
        lens (:meth:`dualdeblur.camera.Rig.lens_poses`), and the COR in the
        lens frame, ``R rig.cor + baseline`` for the narrow lens and
        ``rig.cor`` for the wide (reference) lens (``R = I`` for parallel
        lenses).
        """
        lens = rig.lens(which)
        cor = rig.lens_cor(which)
        return cls(lens, depth, rig.lens_poses(which, poses), mdf, cor, **kwargs)

    def with_mdf(self, mdf) -> LensBlur:
        """The same operator with another MDF (shares the warp-map cache)."""
        return LensBlur(
            self.lens,
            self.depth,
            self.poses,
            mdf,
            self.cor,
            self.cache_maps,
            self._cache,
            self.pool,
        )

    def release(self) -> None:
        """Drop the cached warp maps, back into the pool if there is one.

        The operator stays usable (it rebuilds maps as needed); arrays that
        :meth:`sample_points` / :meth:`forward_points` returned before are
        invalid afterwards when a pool recycles them. Operators made by
        :meth:`with_mdf` share the cache and are released with it.
        """
        for key in [k for k in self._cache if k != "inv_depth"]:
            maps = self._cache.pop(key)
            if self.pool is not None:
                self.pool.give(*maps)

    # ----------------------------------------------------------- properties
    @property
    def shape(self) -> tuple[int, int]:
        """``(H, W)`` image shape."""
        return self.lens.shape

    @property
    def active(self) -> np.ndarray:
        """Indices of the poses with non-zero weight."""
        return np.flatnonzero(self.mdf > 0)

    # ----------------------------------------------------------- warp maps
    def _pose_maps(self, key, i: int, inverse: bool) -> tuple[np.ndarray, np.ndarray]:
        """Maps ``P (x, y, 1, 1/Z)`` of pose ``i`` over the image, cached under ``key``."""
        if key in self._cache:
            return self._cache[key]
        P = pose_projections(self.lens.K, self.poses[i], self.cor, inverse=inverse)[0]
        P = P.astype(np.float32)
        h, w = self.shape
        xs = np.arange(w, dtype=np.float32)
        ys = np.arange(h, dtype=np.float32)
        q = self._cache["inv_depth"]
        take = self.pool.take if self.pool is not None else (lambda shape: None)

        def row(j) -> np.ndarray:
            # P[j] . (x, y, 1, 1/Z): the plane part as an outer sum, then the depth term;
            # OpenCV's in-place arithmetic: ~7x faster than numpy's (bench_operator_parts.py)
            out = np.add.outer(P[j, 1] * ys + P[j, 2], P[j, 0] * xs, out=take((h, w)))
            if P[j, 3] != 0:
                cv2.scaleAdd(q, float(P[j, 3]), out, dst=out)
            return out

        inv_den = row(2)
        cv2.divide(1.0, inv_den, dst=inv_den)
        mx = row(0)
        cv2.multiply(mx, inv_den, dst=mx)
        my = row(1)
        cv2.multiply(my, inv_den, dst=my)
        if self.pool is not None:
            self.pool.give(inv_den)
        maps = (mx, my)
        if self.cache_maps:
            self._cache[key] = maps
        return maps

    def sample_points(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Backward-warp maps ``s_i`` of pose ``i``: ``(map_x, map_y)``, (H, W) float32."""
        return self._pose_maps(("map", int(i)), i, inverse=True)

    def forward_points(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Forward maps of pose ``i``: where each pixel lands (Eq. 4, its own depth).

        ``(map_x, map_y)``, (H, W) float32; the (approximate) inverse of
        :meth:`sample_points`, used by :meth:`adjoint_warp`.
        """
        return self._pose_maps(("fmap", int(i)), i, inverse=False)

    def _check_image(self, image, what="image") -> np.ndarray:
        img = np.asarray(image)
        if img.ndim not in (2, 3):
            raise ValueError(f"{what} must be (H, W) or (H, W, C), got shape {img.shape}")
        check_image_matches(self.lens, img.shape, what)
        return np.ascontiguousarray(img, dtype=np.float32)

    # ----------------------------------------------------------- operator
    def warp(self, image, i: int, interpolation: int = cv2.INTER_LINEAR) -> np.ndarray:
        """``W_i I``: the sharp image seen at pose ``i`` (same shape as input).

        ``interpolation`` is an OpenCV flag (bilinear by default, as in the
        blur; ``cv2.INTER_NEAREST`` for depth maps and masks); borders are
        replicated.
        """
        img = self._check_image(image)
        mx, my = self.sample_points(i)
        out = cv2.remap(img, mx, my, interpolation, borderMode=cv2.BORDER_REPLICATE)
        return out.reshape(img.shape)

    def _remap_sum(self, img, maps_of, border) -> np.ndarray:
        """``sum_p w_p remap(img, maps_of(p))`` over the active poses."""
        work = img
        if img.ndim == 3 and img.shape[2] == 3:
            # OpenCV's remap is markedly faster on 4 interleaved channels than on 3
            work = np.concatenate([img, np.zeros(img.shape[:2] + (1,), np.float32)], axis=2)
        h = work.shape[0]
        acc = np.zeros(work.shape, np.float32)
        # with cached maps, go strip by strip so that the strip of the sum and the
        # warped strip stay in the cache over all poses (bench_operator_parts.py)
        rows = h
        if self.cache_maps:
            rows = max(16, _STRIP_BYTES // (work[0].size * work.itemsize))
        tmp = np.empty((min(rows, h),) + work.shape[1:], np.float32)
        for a in range(0, h, rows):
            b = min(h, a + rows)
            part, out = acc[a:b], tmp[: b - a]
            for i in self.active:
                mx, my = maps_of(i)
                cv2.remap(work, mx[a:b], my[a:b], cv2.INTER_LINEAR, dst=out, borderMode=border)
                cv2.scaleAdd(out, float(self.mdf[i]), part, dst=part)
        if work is not img:
            acc = np.ascontiguousarray(acc[..., :3])
        return acc.reshape(img.shape)

    def forward(self, image) -> np.ndarray:
        """Blur a sharp image: ``sum_p w_p W_p I``.

        Parameters
        ----------
        image : (H, W) or (H, W, C) float ndarray

        Returns
        -------
        float32 ndarray, same shape.
        """
        return self._remap_sum(self._check_image(image), self.sample_points, cv2.BORDER_REPLICATE)

    __call__ = forward

    def adjoint(self, image) -> np.ndarray:
        """Adjoint of :meth:`forward`: ``sum_p w_p W_p^T G`` (bilinear scatter).

        Parameters
        ----------
        image : (H, W) or (H, W, C) float ndarray

        Returns
        -------
        float32 ndarray, same shape.
        """
        g = self._check_image(image, "adjoint input")
        h, w = self.shape
        flat = g.reshape(h * w, -1).astype(np.float64)
        acc = np.zeros_like(flat)
        for i in self.active:
            mx, my = self.sample_points(i)
            idx, wts = _stencil(mx.ravel(), my.ravel(), h, w)
            fi = idx.ravel()
            for c in range(flat.shape[1]):
                acc[:, c] += self.mdf[i] * np.bincount(
                    fi, weights=(wts * flat[:, c]).ravel(), minlength=h * w
                )
        return acc.reshape(g.shape).astype(np.float32)

    def adjoint_warp(self, image) -> np.ndarray:
        """Fast approximate adjoint: ``sum_p w_p G(map_p(z))`` by forward warping.

        The exact adjoint of a backward warp ``W_p`` scatters; for a smooth,
        invertible warp it equals sampling at the inverse map times the
        Jacobian determinant of that map. Here the inverse map is Eq. 4 itself
        (each pixel with its own depth) and the determinant is taken as 1
        (rotations of a few milliradians change areas by ~1e-3). Errors
        concentrate at depth edges, where the warp folds. It costs one
        ``cv2.remap`` per pose (like :meth:`forward`) instead of a scatter;
        the latent-image solver uses it at large sizes (docs/model.md gives its
        measured error).
        """
        return self._remap_sum(
            self._check_image(image, "adjoint input"), self.forward_points, cv2.BORDER_CONSTANT
        )

    def normal(self, image) -> np.ndarray:
        """``A^T A x`` (for conjugate gradients)."""
        return self.adjoint(self.forward(image))

    # ----------------------------------------------------------- columns of A
    def columns(self, image, pixels=None) -> np.ndarray:
        """The per-pose warped images that form the columns of ``A`` (Eq. 5).

        ``A[:, p] = (W_p I)`` restricted to ``pixels``, so that
        ``A @ mdf == forward(I)[pixels]``.

        Parameters
        ----------
        image : (H, W) or (H, W, C) float ndarray
            Sharp (latent) image.
        pixels : (M, 2) int array_like ``(x, y)``, or (M,) flat indices, optional
            Pixels to keep; default all pixels.

        Returns
        -------
        (M, N) or (M, C, N) float32 ndarray, one column per pose of the grid.
        """
        img = self._check_image(image)
        h, w = self.shape
        if pixels is None:
            flat_idx = np.arange(h * w)
        else:
            pix = np.asarray(pixels)
            if pix.ndim == 2 and pix.shape[1] == 2:
                px = pix[:, 0].astype(np.int64)
                py = pix[:, 1].astype(np.int64)
                if np.any((px < 0) | (px >= w) | (py < 0) | (py >= h)):
                    raise ValueError(f"pixels must lie inside the {w}x{h} image")
                flat_idx = py * w + px
            elif pix.ndim == 1:
                flat_idx = pix.astype(np.int64)
                if np.any((flat_idx < 0) | (flat_idx >= h * w)):
                    raise ValueError(f"flat pixel indices must be in [0, {h * w})")
            else:
                raise ValueError(f"pixels must be (M, 2) or (M,), got shape {pix.shape}")
        # the backward maps s_p at the pixels, in float32 like the operator's own maps
        xy = np.stack([flat_idx % w, flat_idx // w], axis=1)
        depth = self.depth.reshape(-1)[flat_idx]
        src = unmap_pixels(xy, depth, self.poses, self.lens.K, self.cor, dtype=np.float32)
        samples = _remap_xy(img, src[..., 0], src[..., 1])  # (N, M) or (N, M, C)
        return np.ascontiguousarray(np.moveaxis(samples, 0, -1))

    # ----------------------------------------------------------- PSFs
    def offsets(self, pixels, depth) -> np.ndarray:
        """How far each active pose moves image content at ``pixels``: ``y - s_p(y)``.

        Parameters
        ----------
        pixels : (M, 2) array_like, pixels ``(x, y)`` (need not be inside the image)
        depth : float or (M,) array_like, metres
            Depth at the pixels (``inf`` allowed).

        Returns
        -------
        (Na, M, 2) float64 ndarray, pixels; ``Na`` the active poses (none: 0 rows).
        """
        pix = np.asarray(pixels, np.float64).reshape(-1, 2)
        act = self.active
        if not len(act):
            return np.zeros((0, len(pix), 2))
        src = unmap_pixels(pix, depth, self.poses[act], self.lens.K, self.cor)
        return pix[None] - src

    def reach(self) -> float:
        """The largest offset (pixels) of any active pose at the image's corners and centre.

        Over the nearest and the farthest depth of the map; 0 without active poses.
        """
        h, w = self.shape
        probe = np.array(
            [[0, 0], [w - 1, 0], [0, h - 1], [w - 1, h - 1], [(w - 1) / 2, (h - 1) / 2]]
        )
        d = [self.offsets(probe, float(z)) for z in (self.depth.min(), self.depth.max())]
        return max(float(np.max(np.abs(x), initial=0.0)) for x in d)

    def psf(self, pixels, radius: int) -> np.ndarray:
        """Point-spread functions: the image of a point under the blur.

        A point at integer pixel ``x`` with depth ``Z(x)`` is imaged at
        ``map_pixels(x, Z(x))`` (Eq. 4) at each pose; the PSF is those
        positions weighted by the MDF and splatted bilinearly on a
        ``(2 radius + 1)^2`` patch centred on ``x``.

        Parameters
        ----------
        pixels : (M, 2) int array_like, pixels ``(x, y)``
        radius : int, pixels

        Returns
        -------
        (M, 2 radius + 1, 2 radius + 1) float32 ndarray; ``psf[m, r + dy, r + dx]``
        is the weight landing at ``x + (dx, dy)``. Each sums to ``sum(mdf)``
        minus what falls outside the patch.
        """
        pix = np.asarray(pixels, dtype=np.int64).reshape(-1, 2)
        h, w = self.shape
        if np.any((pix[:, 0] < 0) | (pix[:, 0] >= w) | (pix[:, 1] < 0) | (pix[:, 1] >= h)):
            raise ValueError(f"PSF pixels must lie inside the {w}x{h} image")
        radius = int(radius)
        if radius < 0:
            raise ValueError(f"radius must be >= 0, got {radius}")
        act = self.active
        z = self.depth[pix[:, 1], pix[:, 0]]
        dst = map_pixels(pix.astype(np.float64), z, self.poses[act], self.lens.K, self.cor)
        size = 2 * radius + 1
        out = np.zeros((pix.shape[0], size, size), np.float32)
        for m in range(pix.shape[0]):
            local = dst[:, m, :] - pix[m] + radius  # (Na, 2), patch coordinates
            inside = np.all((local > -1) & (local < size), axis=1)
            if not np.any(inside):
                continue
            padded = bilinear_splat(
                self.mdf[act][inside], local[inside] + 1.0, (size + 2, size + 2)
            )
            out[m] = padded[1:-1, 1:-1]
        return out


class LensBlurWrapper:
    """Base of operators built on a :class:`LensBlur` ``op``: its exact parts.

    ``shape``, ``poses``, :meth:`columns`, :meth:`warp`, :meth:`psf`,
    :meth:`reach` are the wrapped operator's and :meth:`normal` is
    ``adjoint(forward(x))``; subclasses give ``forward`` and ``adjoint``.
    """

    def __init__(self, op: LensBlur):
        if not isinstance(op, LensBlur):
            raise TypeError(f"op must be a dualdeblur.blur.LensBlur, got {type(op).__name__}")
        self.op = op
        self.shape = op.shape
        self.poses = op.poses

    def normal(self, image) -> np.ndarray:
        """``A^T A x``."""
        return self.adjoint(self.forward(image))

    def columns(self, image, pixels=None) -> np.ndarray:
        """The exact operator's columns (:meth:`LensBlur.columns`)."""
        return self.op.columns(image, pixels)

    def warp(self, image, i: int, interpolation: int = cv2.INTER_LINEAR) -> np.ndarray:
        """The exact operator's warp (:meth:`LensBlur.warp`)."""
        return self.op.warp(image, i, interpolation)

    def psf(self, pixels, radius: int) -> np.ndarray:
        """The exact operator's PSFs (:meth:`LensBlur.psf`)."""
        return self.op.psf(pixels, radius)

    def reach(self) -> float:
        """The exact operator's reach (:meth:`LensBlur.reach`)."""
        return self.op.reach()


class WarpAdjoint(LensBlurWrapper):
    """A :class:`LensBlur` whose adjoint is the fast :meth:`LensBlur.adjoint_warp`.

    For iterative solvers at large image sizes: forward, columns and warps are
    the exact operator's, the adjoint is approximate (see
    :meth:`LensBlur.adjoint_warp`); the exact pair stays available as
    ``op.forward`` / ``op.adjoint`` of the wrapped operator.
    """

    def forward(self, image) -> np.ndarray:
        return self.op.forward(image)

    def adjoint(self, image) -> np.ndarray:
        return self.op.adjoint_warp(image)
