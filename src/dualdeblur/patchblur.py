"""A fast approximation of the depth-aware blur: efficient filter flow with depth layers.

The exact operator (:class:`dualdeblur.blur.LensBlur`) warps the image once per
pose; its cost grows with the number of poses (hundreds). Over a small patch
the blur of a camera shake is nearly one kernel, so the image can be cut into
overlapping windowed patches, each blurred by the kernel of its centre, all
by FFT (the *efficient filter flow*, Hirsch, Sra, Schölkopf and Harmeling,
CVPR 2010; Hirsch et al., ICCV 2011). The kernel also depends on the depth
of the target pixel through the COR's offset (Eq. 4); that dependence is
affine in the inverse depth ``q = 1/Z``, so a few depth layers, spaced
evenly in ``q``, carry it (the layered-depth model of Xu and Jia, ECCV 2012,
and Hu, Xu and Yang, CVPR 2014)::

    B(y) = sum_l a_l(y) sum_r (k_{r,l} * (w_r I))(y)

``w_r`` are separable windows that sum to 1: flat over a patch's core, linear
ramps of ``ramp`` pixels where neighbours overlap (between cores the kernel
is interpolated linearly), ``k_{r,l}``
the MDF-weighted sum of the pose offsets at patch ``r``'s centre and layer
``l``'s depth, bilinearly splatted (exact for a translation), and ``a_l(y)``
the hat functions in ``q`` of the target pixel's depth (they sum to 1). The
image is extended by replicating its border, as the exact operator samples
it. The cost is a few FFTs of the patches per layer, independent of the
number of poses.

:meth:`PatchBlur.adjoint` is the exact transpose of :meth:`PatchBlur.forward`
(dot-tested to float precision), so solvers see a consistent pair; the
approximation is in the forward model itself, measured against the exact
operator (docs/model.md, ``benchmarks/bench_patchblur.py``).
"""

from __future__ import annotations

import math
import os

import numpy as np
import scipy.fft
from numpy.lib.stride_tricks import sliding_window_view

from .blur import LensBlur, LensBlurWrapper

__all__ = ["LAYER_STEP_PX", "MAX_LAYERS", "STRIDE", "PatchBlur"]

#: Patch stride (pixels): patches are ``STRIDE + RAMP`` wide.
STRIDE = 128

#: Overlap of neighbouring patches (pixels), where their windows ramp.
RAMP = 32

#: Largest change of the kernel (pixels, over all poses) between neighbouring depth layers.
LAYER_STEP_PX = 1.0

#: Most depth layers.
MAX_LAYERS = 24

#: Bytes of the kernel spectra an operator keeps (above it they are rebuilt per use).
_SPECTRA_BYTES = 384 << 20

#: Bytes of the FFT work arrays of one batch of patches.
_CHUNK_BYTES = 48 << 20


def _window(stride: int, ramp: int) -> np.ndarray:
    """``(stride + ramp,)`` window: linear ramps of ``ramp`` at both ends, 1 between.

    Copies ``stride`` apart sum to 1.
    """
    u = np.arange(stride + ramp, dtype=np.float64) + 0.5
    return np.clip(np.minimum(u, stride + ramp - u) / ramp, 0, 1).astype(np.float32)


class PatchBlur(LensBlurWrapper):
    """The blur of a :class:`~dualdeblur.blur.LensBlur` by patch-wise FFTs and depth layers.

    Parameters
    ----------
    op : LensBlur
        The exact operator (lens, depth, poses, MDF, COR); :meth:`columns`
        and :meth:`warp` are its own.
    stride : int
        Patch stride, pixels.
    ramp : int
        Overlap of neighbouring patches, pixels (``1 <= ramp <= stride``);
        patches are ``stride + ramp`` wide.
    layer_step_px : float
        Depth layers are spaced so that no pose's offset changes by more than
        this many pixels between neighbouring layers.
    max_layers : int
        Cap on the number of depth layers.
    workers : int, optional
        Threads of ``scipy.fft``; default all CPUs.

    Attributes
    ----------
    radius : int
        Kernel radius, pixels (the largest offset of any pose, plus one).
    n_layers : int
        Depth layers used (1 for a constant depth).
    fft_size : int
        Side of the FFTs.

    Notes
    -----
    Memory: the kernel spectra, ``8 * patches * layers * N * (N/2 + 1)``
    bytes, are kept up to a budget and rebuilt batch by batch above it; the
    work arrays are bounded per batch of patches. Nothing scales with
    pixels times poses.
    """

    def __init__(
        self,
        op: LensBlur,
        *,
        stride: int = STRIDE,
        ramp: int = RAMP,
        layer_step_px: float = LAYER_STEP_PX,
        max_layers: int = MAX_LAYERS,
        workers: int | None = None,
    ):
        super().__init__(op)
        if int(stride) != stride or stride < 4:
            raise ValueError(f"stride must be an integer >= 4 pixels, got {stride}")
        if int(ramp) != ramp or not 1 <= ramp <= stride:
            raise ValueError(f"ramp must be an integer in [1, stride={stride}] pixels, got {ramp}")
        if not (math.isfinite(layer_step_px) and layer_step_px > 0):
            raise ValueError(f"layer_step_px must be > 0, got {layer_step_px}")
        if int(max_layers) != max_layers or max_layers < 1:
            raise ValueError(f"max_layers must be an integer >= 1, got {max_layers}")
        self.stride = s = int(stride)
        self.ramp = t = int(ramp)
        self._len = L = s + t  # patch side
        self.workers = workers or os.cpu_count() or 1
        h, w = self.shape
        act = op.active
        self._weights = op.mdf[act].astype(np.float64)

        # ---- depth layers, evenly spaced in inverse depth
        q = op._cache["inv_depth"].astype(np.float64)
        q_lo, q_hi = float(q.min()), float(q.max())
        h_, w_ = h - 1, w - 1
        probe = np.array([[0, 0], [w_, 0], [0, h_], [w_, h_], [w_ / 2, h_ / 2]], np.float64)
        near, far = self._offsets(probe, q_hi), self._offsets(probe, q_lo)
        span = float(np.max(np.abs(near - far), initial=0.0))
        self.n_layers = int(min(max_layers, 1 + math.ceil(span / layer_step_px - 1e-9)))
        self.layer_q = np.linspace(q_lo, q_hi, self.n_layers)

        # ---- kernels centred on one integer shift, the source moved by it instead
        both = np.concatenate([near, far], axis=0).reshape(-1, 2)
        mid = (both.min(axis=0) + both.max(axis=0)) / 2 if len(both) else np.zeros(2)
        self._shift = c0 = np.rint(mid).astype(np.int64)  # (x, y), pixels
        # the patch centres lie outside the image by up to the radius, where perspective
        # moves points a little further: widen the radius until it holds at every centre
        R = int(math.ceil(float(np.max(np.abs(both - c0), initial=0.0)))) + 1
        while True:
            # J: the image shifted by c0, replicate-padded by R; patch a covers rows
            # [a s - t, a s + s) of J, whose pixel u is the target pixel u - R
            self._ny = -(-(h + 2 * R + t) // s)
            self._nx = -(-(w + 2 * R + t) // s)
            rows = np.arange(self._ny) * s - t + L / 2 - 0.5 - R  # patch centres, image
            cols = np.arange(self._nx) * s - t + L / 2 - 0.5 - R
            self._centres = np.stack(np.meshgrid(cols, rows), axis=-1).reshape(-1, 2)
            need = max(
                float(np.max(np.abs(self._offsets(self._centres, ql) - c0), initial=0.0))
                for ql in (q_lo, q_hi)
            )
            if need + 1 <= R:
                break
            R = int(math.ceil(need)) + 1
        self.radius = R
        self.fft_size = N = scipy.fft.next_fast_len(L + 2 * R, real=True)

        # ---- the output canvas; the layers each patch's output block touches
        self._m = M = L + 2 * R  # output block side
        self._canvas_shape = ((self._ny - 1) * s + M, (self._nx - 1) * s + M)
        self._origin = t + 2 * R  # canvas index of image row/col 0
        lo, hi = self._block_ranges(q.astype(np.float32))
        dq = self.layer_q[1] - self.layer_q[0] if self.n_layers > 1 else np.inf
        self._layer_patches = [
            np.flatnonzero((lo < ql + dq) & (hi > ql - dq) & (hi >= lo)) for ql in self.layer_q
        ]
        self._live = np.unique(np.concatenate(self._layer_patches))  # in some layer
        self._window = np.outer(_window(s, t), _window(s, t))
        self._spectra: dict[int, np.ndarray] = {}
        n_spec = sum(len(p) for p in self._layer_patches)
        self._keep_spectra = n_spec * N * (N // 2 + 1) * 8 <= _SPECTRA_BYTES
        self._chunk = max(1, _CHUNK_BYTES // (N * N * 16))

    def _block_ranges(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per patch, the smallest and largest inverse depth its output block may see.

        From ``stride``-square tiles of the canvas (a block's tiles cover it, so
        the range can only be wider); ``lo > hi`` for blocks off the image.
        """
        s, M, o = self.stride, self._m, self._origin
        h, w = self.shape
        k = -(-M // s) + 1  # tiles a block may overlap
        ty, tx = self._ny - 1 + k, self._nx - 1 + k
        lo_c = np.full((ty * s, tx * s), np.inf, np.float32)
        lo_c[o : o + h, o : o + w] = q
        hi_c = np.where(np.isinf(lo_c), -np.inf, lo_c)
        lo_t = lo_c.reshape(ty, s, tx, s).min(axis=(1, 3))
        hi_t = hi_c.reshape(ty, s, tx, s).max(axis=(1, 3))
        lo = sliding_window_view(lo_t, (k, k))[: self._ny, : self._nx].min(axis=(2, 3))
        hi = sliding_window_view(hi_t, (k, k))[: self._ny, : self._nx].max(axis=(2, 3))
        return lo.ravel(), hi.ravel()

    # ----------------------------------------------------------- kernels
    def _offsets(self, pixels, inv_depth: float) -> np.ndarray:
        """``(Na, M, 2)`` offsets of the active poses at ``pixels``, one inverse depth."""
        return self.op.offsets(pixels, np.inf if inv_depth <= 0 else 1.0 / inv_depth)

    def _kernel_spectra(self, layer: int, patches: np.ndarray) -> np.ndarray:
        """``(len(patches), N, N/2+1)`` complex64 spectra of layer ``layer``'s kernels."""
        N = self.fft_size
        d = self._offsets(self._centres[patches], self.layer_q[layer]) - self._shift
        n_p = len(patches)
        kern = np.zeros(n_p * N * N, np.float64)
        if d.size:
            x0 = np.floor(d[..., 0])
            y0 = np.floor(d[..., 1])
            fx = d[..., 0] - x0
            fy = d[..., 1] - y0
            base = (np.arange(n_p) * N * N)[None, :]
            w = self._weights[:, None]
            for dy, wy in ((0, 1 - fy), (1, fy)):
                for dx, wx in ((0, 1 - fx), (1, fx)):
                    idx = (
                        base
                        + ((y0 + dy) % N).astype(np.int64) * N
                        + (x0 + dx).astype(np.int64) % N
                    )
                    kern += np.bincount(idx.ravel(), (w * wy * wx).ravel(), n_p * N * N)
        kern = kern.reshape(n_p, N, N).astype(np.float32)
        return scipy.fft.rfft2(kern, workers=self.workers)

    def _spectra_of(self, layer: int, a: int, b: int) -> np.ndarray:
        """Kernel spectra of layer ``layer``'s patches ``a:b`` (of its patch list)."""
        ids = self._layer_patches[layer]
        if not self._keep_spectra:
            return self._kernel_spectra(layer, ids[a:b])
        if layer not in self._spectra:
            N = self.fft_size
            spec = np.empty((len(ids), N, N // 2 + 1), np.complex64)
            for c in range(0, len(ids), self._chunk):
                spec[c : c + self._chunk] = self._kernel_spectra(layer, ids[c : c + self._chunk])
            self._spectra[layer] = spec
        return self._spectra[layer][a:b]

    def _membership(self, layer: int) -> np.ndarray:
        """``(H, W)`` float32 hat weights of layer ``layer`` at every pixel (sum 1 over layers)."""
        q = self.op._cache["inv_depth"]
        if self.n_layers == 1:
            return np.ones(self.shape, np.float32)
        dq = float(self.layer_q[1] - self.layer_q[0])
        a = 1.0 - np.abs(q - np.float32(self.layer_q[layer])) * np.float32(1.0 / dq)
        if layer == 0:
            a[q < self.layer_q[0]] = 1.0
        if layer == self.n_layers - 1:
            a[q > self.layer_q[-1]] = 1.0
        return np.maximum(a, 0.0, out=a)

    # ----------------------------------------------------------- operator
    def _check(self, image, what) -> np.ndarray:
        img = np.asarray(image, dtype=np.float32)
        if img.ndim not in (2, 3) or img.shape[:2] != tuple(self.shape):
            raise ValueError(
                f"{what} must be {self.shape} (H, W) or (H, W, C), got shape {img.shape}"
            )
        return img

    def forward(self, image) -> np.ndarray:
        """Blur a sharp image (patch-wise FFT convolutions, depth layers).

        Parameters
        ----------
        image : (H, W) or (H, W, C) float ndarray

        Returns
        -------
        float32 ndarray, same shape.
        """
        return _per_channel(self._forward, self._check(image, "image"))

    __call__ = forward

    def adjoint(self, image) -> np.ndarray:
        """Exact transpose of :meth:`forward`.

        Parameters
        ----------
        image : (H, W) or (H, W, C) float ndarray

        Returns
        -------
        float32 ndarray, same shape.
        """
        return _per_channel(self._adjoint, self._check(image, "adjoint input"))

    def release(self) -> None:
        """Drop the kernel spectra (and the exact operator's maps)."""
        self._spectra.clear()
        self.op.release()

    # ----------------------------------------------------------- internals
    def _source_index(self) -> tuple[np.ndarray, np.ndarray]:
        """Image row and column of each pixel of J (shifted by the kernels' centre, replicated)."""
        h, w = self.shape
        R, (cx, cy) = self.radius, self._shift
        rows = np.clip(np.arange(h + 2 * R) - R - cy, 0, h - 1)
        cols = np.clip(np.arange(w + 2 * R) - R - cx, 0, w - 1)
        return rows, cols

    def _zero_extended(self) -> np.ndarray:
        """Zeros over the patch grid's extent in J (J's pixel 0 at ``(ramp, ramp)``)."""
        s, t = self.stride, self.ramp
        return np.zeros((self._ny * s + t, self._nx * s + t), np.float32)

    def _blocks(self, array: np.ndarray, ids: np.ndarray, size: int) -> np.ndarray:
        """Copies of the ``size``-square blocks of patches ``ids`` (stride s) of ``array``."""
        view = sliding_window_view(array, (size, size))[:: self.stride, :: self.stride]
        return view[ids // self._nx, ids % self._nx]

    def _add_blocks(self, target: np.ndarray, ids, blocks: np.ndarray, size: int) -> None:
        """Overlap-add ``blocks[i]`` at patch ``ids[i]``'s place (``size`` square, stride s)."""
        s, nx = self.stride, self._nx
        for p, blk in zip(ids, blocks, strict=True):
            a, b = divmod(int(p), nx)
            target[a * s : a * s + size, b * s : b * s + size] += blk

    def _chunks(self, ids: np.ndarray):
        for a in range(0, len(ids), self._chunk):
            yield a, min(len(ids), a + self._chunk)

    def _forward(self, img: np.ndarray) -> np.ndarray:
        t, L, R = self.ramp, self._len, self.radius
        N, M = self.fft_size, self._m
        h, w = self.shape
        jz = self._zero_extended()
        jz[t : t + h + 2 * R, t : t + w + 2 * R] = img[np.ix_(*self._source_index())]
        # spectra of the windowed source patches, once for all layers
        n_p = len(self._centres)
        X = np.zeros((n_p, N, N // 2 + 1), np.complex64)
        live = self._live
        for a, b in self._chunks(live):
            ids = live[a:b]
            buf = np.zeros((len(ids), N, N), np.float32)
            buf[:, R : R + L, R : R + L] = self._blocks(jz, ids, L) * self._window
            X[ids] = scipy.fft.rfft2(buf, workers=self.workers)
        o = self._origin
        out = np.zeros((h, w), np.float32)
        canvas = np.empty(self._canvas_shape, np.float32)
        for layer, lids in enumerate(self._layer_patches):
            if not len(lids):
                continue
            canvas[:] = 0.0
            for a, b in self._chunks(lids):
                Y = X[lids[a:b]] * self._spectra_of(layer, a, b)
                y = scipy.fft.irfft2(Y, s=(N, N), workers=self.workers)
                self._add_blocks(canvas, lids[a:b], y[:, :M, :M], M)
            out += canvas[o : o + h, o : o + w] * self._membership(layer)
        return out

    def _adjoint(self, g: np.ndarray) -> np.ndarray:
        t, L, R = self.ramp, self._len, self.radius
        N, M = self.fft_size, self._m
        h, w = self.shape
        o = self._origin
        n_p = len(self._centres)
        G = np.zeros((n_p, N, N // 2 + 1), np.complex64)
        canvas = np.zeros(self._canvas_shape, np.float32)
        for layer, lids in enumerate(self._layer_patches):
            if not len(lids):
                continue
            canvas[o : o + h, o : o + w] = g * self._membership(layer)
            for a, b in self._chunks(lids):
                ids = lids[a:b]
                buf = np.zeros((len(ids), N, N), np.float32)
                buf[:, :M, :M] = self._blocks(canvas, ids, M)
                spec = scipy.fft.rfft2(buf, workers=self.workers)
                spec *= np.conj(self._spectra_of(layer, a, b))
                G[ids] += spec
        jz = self._zero_extended()
        live = self._live
        for a, b in self._chunks(live):
            ids = live[a:b]
            back = scipy.fft.irfft2(G[ids], s=(N, N), workers=self.workers)
            self._add_blocks(jz, ids, back[:, R : R + L, R : R + L] * self._window, L)
        rows, cols = self._source_index()
        out = _fold(jz[t : t + h + 2 * R, t : t + w + 2 * R], rows, h)
        return np.ascontiguousarray(_fold(out.T, cols, w).T)


def _per_channel(fn, img: np.ndarray) -> np.ndarray:
    """``fn`` of a grey image, or of each channel of a colour one."""
    if img.ndim == 3:
        return np.stack([fn(img[..., c]) for c in range(img.shape[2])], axis=-1)
    return fn(img)


def _fold(a: np.ndarray, index: np.ndarray, n: int) -> np.ndarray:
    """Adjoint of ``image[index]`` along axis 0: row ``i`` of ``a`` added to row ``index[i]``."""
    out = np.zeros((n,) + a.shape[1:], np.float32)
    np.add.at(out, index, a)
    return out
