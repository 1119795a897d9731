"""Figures: the PSF field of a capture (Fig. S1(b)), a result's report, depth previews.

The ``plot_*`` functions draw with :func:`pyplot` (matplotlib's Agg backend, no display
needed) and save through :func:`finish_figure` (:func:`save_figure`): whole or not at all,
never over an existing file.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt
import numpy as np

from .blur import LensBlur
from .camera import LENSES
from .geometry import map_pixels
from .io import atomic_file

__all__ = [
    "depth_preview",
    "depth_psf_difference",
    "finish_figure",
    "mdf_image",
    "plot_psf_field",
    "plot_result",
    "psf_field",
    "pyplot",
    "save_figure",
]


def pyplot():
    """matplotlib's pyplot on the Agg backend (no display needed)."""
    matplotlib.use("Agg")
    return plt


def save_figure(fig, path, *, dpi: int = 110) -> Path:
    """Save a matplotlib figure atomically; never overwrites an existing file.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    path : str or Path
        The file to create (its ending picks the format); its folder must exist.
    dpi : int
        Dots per inch.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    FileExistsError
        ``path`` exists.
    FileNotFoundError
        Its folder does not exist.
    """
    path = Path(path)
    if path.exists():
        raise FileExistsError(f"{path} already exists; choose another output file")
    if not path.parent.resolve().is_dir():
        raise FileNotFoundError(f"{path.parent}: the folder for the output does not exist")
    with atomic_file(path, suffix=path.suffix or ".png") as tmp:
        fig.savefig(tmp, dpi=dpi)
    return path


def finish_figure(fig, path) -> Path:
    """Lay out ``fig`` (``tight_layout``), save it as :func:`save_figure` does and close it.

    Returns
    -------
    Path
        ``path``.
    """
    fig.tight_layout()
    out = save_figure(fig, path)
    plt.close(fig)
    return out


def depth_preview(depth, *, near=None, far=None) -> np.ndarray:
    """Colour preview of a depth map: inverse depth through ``viridis`` (near = bright).

    Parameters
    ----------
    depth : (H, W) array_like, metres
        Depth, > 0 where finite (values are clipped to at least 1e-6 m).
    near, far : float, metres, optional
        Depths mapped to the bright and the dark end of the colour map;
        default the 99th and the 1st percentile of the inverse depth (NaN
        ignored).

    Returns
    -------
    (H, W, 3) float32 ndarray
        RGB in [0, 1].
    """
    z = np.asarray(depth, np.float64)
    inv = 1.0 / np.clip(z, 1e-6, None)
    lo = 1.0 / far if far else np.nanpercentile(inv, 1)
    hi = 1.0 / near if near else np.nanpercentile(inv, 99)
    t = np.clip((inv - lo) / max(hi - lo, 1e-12), 0, 1)
    return matplotlib.colormaps["viridis"](t)[..., :3].astype(np.float32)


def psf_field(op: LensBlur, grid=(6, 4), radius: int | None = None):
    """PSFs on a regular grid of pixels.

    Parameters
    ----------
    op : LensBlur
    grid : (nx, ny)
        Number of PSFs across and down.
    radius : int, optional
        Patch radius (pixels); default large enough for the widest PSF.

    Returns
    -------
    pixels : (nx*ny, 2) int ``(x, y)``
    psfs : (nx*ny, 2r+1, 2r+1) float32
    """
    h, w = op.shape
    nx, ny = grid
    xs = np.linspace(0, w - 1, nx + 2)[1:-1].round().astype(int)
    ys = np.linspace(0, h - 1, ny + 2)[1:-1].round().astype(int)
    pix = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
    if radius is None:
        z = op.depth[pix[:, 1], pix[:, 0]]
        dst = map_pixels(pix.astype(float), z, op.poses[op.active], op.lens.K, op.cor)
        radius = int(np.ceil(np.abs(dst - pix[None]).max())) + 2
    return pix, op.psf(pix, radius)


def depth_psf_difference(op: LensBlur, pixel, near: float, far: float) -> dict:
    """How much the PSF at one pixel changes between two depths.

    Parameters
    ----------
    op : LensBlur
    pixel : (x, y) int
    near, far : float, metres

    Returns
    -------
    dict with ``max_px`` (largest per-pose displacement difference, Eq. 4),
    ``centroid_px`` (distance between the two PSF centroids) and the two
    ``(2r+1, 2r+1)`` PSFs ``psf_near`` / ``psf_far``.
    """
    x = np.asarray([pixel], float)
    act = op.active
    a = map_pixels(x, near, op.poses[act], op.lens.K, op.cor)[:, 0]
    b = map_pixels(x, far, op.poses[act], op.lens.K, op.cor)[:, 0]
    w = op.mdf[act] / op.mdf[act].sum()
    r = int(np.ceil(max(np.abs(a - x).max(), np.abs(b - x).max()))) + 2
    ops = {}
    for key, z in (("near", near), ("far", far)):
        d = op.depth.copy()
        d[int(pixel[1]), int(pixel[0])] = z
        ops[key] = replace(op, depth=d, _cache={}).psf([pixel], r)[0]
    return {
        "max_px": float(np.linalg.norm(a - b, axis=1).max()),
        "centroid_px": float(np.linalg.norm(w @ a - w @ b)),
        "psf_near": ops["near"],
        "psf_far": ops["far"],
    }


def _crop_common(psfs: np.ndarray, pad: int = 1) -> np.ndarray:
    """Crop a stack of PSF patches to the bounding box of all their support."""
    nz = np.argwhere(psfs.max(axis=0) > 1e-4 * psfs.max())
    if nz.size == 0:
        return psfs
    (y0, x0), (y1, x1) = nz.min(0), nz.max(0)
    s = psfs.shape[1]
    y0, x0 = max(0, y0 - pad), max(0, x0 - pad)
    y1, x1 = min(s, y1 + pad + 1), min(s, x1 + pad + 1)
    return psfs[:, y0:y1, x0:x1]


def plot_psf_field(ops: dict, images: dict, depths: dict, path, *, grid=(6, 4), title=None):
    """Draw the PSF field of each lens over its image and depth (Fig. S1(b)).

    Columns: blurred image, depth map, PSF field (each PSF magnified into
    its cell and labelled with its depth), and the PSF at the image centre
    for the nearest and the farthest depth of the scene.

    Parameters
    ----------
    ops : {"narrow": LensBlur, "wide": LensBlur}
    images : {name: (H, W, 3) float32}
        Blurred images.
    depths : {name: (H, W) float32 metres}
    path : str or Path, output PNG (not overwritten)
    grid : (nx, ny)
    title : str, optional

    Returns
    -------
    path : Path
    differences : {name: dict}
        :func:`depth_psf_difference` at the centre pixel, nearest vs farthest depth.
    """
    names = list(ops)
    fig, axes = pyplot().subplots(
        len(names),
        4,
        figsize=(19, 4.2 * len(names)),
        squeeze=False,
        gridspec_kw={"width_ratios": [1, 1, 1, 0.7]},
    )
    diffs = {}
    for row, name in enumerate(names):
        op = ops[name]
        h, w = op.shape
        pix, psfs = psf_field(op, grid)
        psfs = _crop_common(psfs)
        ax = axes[row, 0]
        ax.imshow(np.clip(images[name], 0, 1))
        ax.set_title(f"{name}: blurred")
        ax.axis("off")
        ax = axes[row, 1]
        im = ax.imshow(depths[name], cmap="viridis_r")
        fig.colorbar(im, ax=ax, fraction=0.035, label="depth (m)")
        ax.set_title(f"{name}: depth")
        ax.axis("off")
        ax = axes[row, 2]
        cell_w, cell_h = w / grid[0], h / grid[1]
        canvas = np.zeros((h, w), np.float32)
        ph, pw = psfs.shape[1:]
        mag = max(1, int(min(cell_w / pw, 0.8 * cell_h / ph)))
        for (x, y), k in zip(pix, psfs, strict=True):
            kk = np.kron(k / max(k.max(), 1e-12), np.ones((mag, mag), np.float32))
            sh, sw = kk.shape
            y0, x0 = int(y - sh // 2), int(x - sw // 2)
            ys0, xs0 = max(0, y0), max(0, x0)
            ys1, xs1 = min(h, y0 + sh), min(w, x0 + sw)
            canvas[ys0:ys1, xs0:xs1] = kk[ys0 - y0 : ys1 - y0, xs0 - x0 : xs1 - x0]
        ax.imshow(canvas, cmap="magma", vmax=0.6)
        for x, y in pix:
            ax.text(
                x,
                y + ph * mag / 2,
                f"{depths[name][y, x]:.2f} m",
                color="w",
                fontsize=7,
                ha="center",
                va="top",
            )
        ax.set_title(f"{name}: PSFs ({pw}x{ph} px, shown x{mag})")
        ax.axis("off")
        # centre pixel at the scene's nearest and farthest depth
        zc = depths[name]
        near, far = float(np.min(zc)), float(np.max(zc))
        centre = (w // 2, h // 2)
        d = depth_psf_difference(op, centre, near, far)
        diffs[name] = {k: v for k, v in d.items() if not k.startswith("psf")}
        pair = _crop_common(np.stack([d["psf_near"], d["psf_far"]]), pad=2)
        sep = np.full((pair.shape[1], 2), np.nan, np.float32)
        ax = axes[row, 3]
        ax.imshow(
            np.hstack([pair[0] / pair[0].max(), sep, pair[1] / pair[1].max()]),
            cmap="magma",
            vmax=0.6,
            interpolation="nearest",
        )
        ax.set_title(
            f"centre PSF at {near:.2f} m | {far:.2f} m\n"
            f"max shift {d['max_px']:.1f} px, centroid {d['centroid_px']:.1f} px",
            fontsize=9,
        )
        ax.axis("off")
    if title:
        fig.suptitle(title)
    return finish_figure(fig, path), diffs


def mdf_image(poses, mdf, step=None):
    """Project an MDF on the pan/tilt plane: (image, extent) for ``imshow``.

    Parameters
    ----------
    poses : (N, 3) rotation vectors; mdf : (N,) weights
    step : (3,) lattice step (default: smallest spacing found per axis)

    Returns
    -------
    img : (ny, nx) float, summed over roll; extent : (x0, x1, y1, y0) in grid steps
    """
    p = np.asarray(poses, float)
    w = np.asarray(mdf, float)
    if step is None:
        step = []
        for a in range(3):
            u = np.unique(np.round(p[:, a], 12))
            d = np.diff(u)
            step.append(d[d > 0].min() if np.any(d > 0) else 1.0)
        step = np.asarray(step)
    idx = np.rint(p / step).astype(int)
    # rotation about y pans the image along x, about x tilts it along y
    ix, iy = idx[:, 1], -idx[:, 0]
    x0, y0 = ix.min(), iy.min()
    img = np.zeros((iy.max() - y0 + 1, ix.max() - x0 + 1))
    np.add.at(img, (iy - y0, ix - x0), w)
    return img, (x0 - 0.5, ix.max() + 0.5, iy.max() + 0.5, y0 - 0.5)


def _crop_box(h, w, frac=0.4):
    ch, cw = int(h * frac), int(w * frac)
    y0, x0 = (h - ch) // 2, (w - cw) // 2
    return slice(y0, y0 + ch), slice(x0, x0 + cw)


def plot_result(blurred: dict, result, path):
    """Report figure of a deblurring result: crops, MDFs and depth, per lens.

    Parameters
    ----------
    blurred : {"narrow", "wide": (H, W, 3) float32}
    result : dualdeblur.pipeline.Result
    path : output PNG (not overwritten)
    """
    fig, axes = pyplot().subplots(2, 4, figsize=(18, 8.5))
    for row, k in enumerate(LENSES):
        b = blurred[k]
        d = getattr(result, k)
        ys, xs = _crop_box(*b.shape[:2])
        axes[row, 0].imshow(np.clip(b[ys, xs], 0, 1))
        axes[row, 0].set_title(f"{k}: blurred (centre crop)")
        axes[row, 1].imshow(np.clip(d[ys, xs], 0, 1))
        axes[row, 1].set_title(f"{k}: deblurred (centre crop)")
        img, ext = mdf_image(result.poses, getattr(result, f"mdf_{k}"))
        axes[row, 2].imshow(img, cmap="magma", extent=ext, interpolation="nearest")
        axes[row, 2].set_title(f"{k}: MDF (pan/tilt, grid steps; summed over roll)")
        z = getattr(result, f"depth_{k}")
        axes[row, 3].imshow(depth_preview(z))
        axes[row, 3].set_title(f"{k}: depth {np.min(z):.2f}-{np.max(z):.2f} m (bright = near)")
        for a in (axes[row, 0], axes[row, 1], axes[row, 3]):
            a.axis("off")
    cor = np.round(result.cor, 3).tolist()
    t = result.timings.get("total", float("nan"))
    fig.suptitle(f"dualdeblur: COR {cor} m, {t:.1f} s")
    return finish_figure(fig, path)
