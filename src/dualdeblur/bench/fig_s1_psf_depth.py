"""Fig. S1: the PSF against depth, and what a constant-depth model does to deblurring."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from ..blur import LensBlur
from ..camera import LENSES
from ..geometry import map_pixels
from ..io import output_folder
from ..metrics import psnr
from ..report import finish_figure, pyplot
from ._output import write_csv
from .harness import nonblind_deblur
from .spec import BORDER, Experiment, floats, progress_fn, write_run

__all__ = ["PSF_DEPTHS", "PSF_SCENE", "psf_depth"]

#: Depths (metres) of :func:`psf_depth`.
PSF_DEPTHS = (0.3, 0.5, 1.0, 2.0, 5.0, math.inf)
#: Default scene of :func:`psf_depth`: three distinct depth layers (0.45, 0.9, ~2 m).
PSF_SCENE = "layers-coffee"


def psf_depth(
    out_dir,
    *,
    scenes: Sequence[str] | None = None,
    config: str = "narrow-wide",
    seed: int = 0,
    size: tuple[int, int] | None = None,
    quick: bool = False,
    depths: Sequence[float] | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Fig. S1: the PSF against depth, and what a constant-depth model does to deblurring.

    (b) PSFs: for the shake of the scene's capture (true trajectory and COR),
    the PSF of each lens (:meth:`dualdeblur.blur.LensBlur.psf`, Eq. 4) at the
    image centre and at a point a quarter in from the top-left corner, with
    the scene at each of ``depths``. (d) For the narrow lens of the first
    scene, **non-blind** deblurring with the true MDF and COR and either the
    true depth or a constant depth (the near, middle or far layer's median:
    a depth-invariant model fitted to one depth), scored by PSNR inside each
    depth layer (thirds of the true inverse-depth range).

    Parameters
    ----------
    out_dir : str or Path
    scenes, config, seed, size, quick
        As in :func:`dualdeblur.bench.cor_sensitivity`, but the default scene
        is :data:`PSF_SCENE` (three depth layers); only the first scene is used.
    depths : sequence of float, optional
        Depths in metres (``inf`` allowed); default :data:`PSF_DEPTHS`.
    progress : callable(str), optional

    Returns
    -------
    dict with ``csv`` (``psf_depth.csv``: ``lens, pixel_x, pixel_y, depth_m,
    metric, value`` with ``centroid_dx_px``, ``centroid_dy_px``,
    ``centroid_shift_px`` (to the PSF at infinity), ``spread_px`` (RMS radius
    about the centroid)), ``csv_deblur`` (``psf_depth_deblur.csv``: ``model,
    model_depth_m, region, metric, value``), ``figure``, ``figure_deblur``.
    """
    exp = Experiment.of(scenes, config, seed, size, quick, default_scenes=(PSF_SCENE,))
    depths = floats(PSF_DEPTHS if depths is None else depths, "depths", 1e-3, math.inf)
    say = progress_fn(progress)
    t0 = time.perf_counter()
    scene = exp.scenes[0]
    cap = exp.capture(scene)
    rig, traj = cap.rig, cap.truth.trajectory
    rows, patches = [], {}
    with output_folder(out_dir) as tmp:
        for k in LENSES:
            lens = rig.lens(k)
            poses, w = traj.poses_in(lens.exposure)
            poses, c = rig.lens_poses(k, poses), rig.lens_cor(k)
            points = [
                ("centre", (lens.width // 2, lens.height // 2)),
                ("corner", (lens.width // 4, lens.height // 4)),
            ]
            for _name, (px, py) in points:
                x = np.array([[px, py]], float)
                ref = w @ map_pixels(x, math.inf, poses, lens.K, c)[:, 0]
                disp = [map_pixels(x, z, poses, lens.K, c)[:, 0] for z in depths]
                radius = int(math.ceil(max(np.abs(d - x).max() for d in disp))) + 2
                for z, d in zip(depths, disp, strict=True):
                    cen = w @ d
                    spread = math.sqrt(float(w @ np.sum((d - cen) ** 2, axis=1)))
                    rows += [
                        (k, px, py, z, "centroid_dx_px", float(cen[0] - px)),
                        (k, px, py, z, "centroid_dy_px", float(cen[1] - py)),
                        (k, px, py, z, "centroid_shift_px", float(np.linalg.norm(cen - ref))),
                        (k, px, py, z, "spread_px", spread),
                    ]
                    op = LensBlur(
                        lens, np.full(lens.shape, z, np.float32), poses, w, c, cache_maps=False
                    )
                    patches[(k, px, py, z)] = op.psf([(px, py)], radius)[0]
            say(f"PSFs {k}: {time.perf_counter() - t0:.1f} s")
        write_csv(
            tmp / "psf_depth.csv",
            ("lens", "pixel_x", "pixel_y", "depth_m", "metric", "value"),
            rows,
        )
        _psf_figure(patches, depths, tmp / "psf_depth.png", rig, exp.config)
        # (d): constant-depth models, non-blind, narrow lens
        t = cap.truth
        zt = t.depth_narrow
        seen = ~np.asarray(t.masks["disoccluded_narrow"], bool)
        b = BORDER
        core = np.zeros_like(seen)
        core[b:-b, b:-b] = True
        valid = seen & core
        # layers: thirds of the inverse-depth (disparity) range of the true depth
        inv = 1.0 / zt
        lo, hi = float(inv[valid].min()), float(inv[valid].max())
        c1, c2 = hi - (hi - lo) / 3, hi - 2 * (hi - lo) / 3
        regions = {
            "near": valid & (inv >= c1),
            "middle": valid & (inv < c1) & (inv >= c2),
            "far": valid & (inv < c2),
        }
        models = [("true depth", math.nan, zt)]
        for name, m in regions.items():
            if m.any():
                z0 = float(np.median(zt[m]))
                models.append((f"constant ({name})", z0, np.full_like(zt, z0)))
        drows = []
        for label, z0, z in models:
            tt = time.perf_counter()
            x = nonblind_deblur(cap, "narrow", depth=z, max_iter=exp.nonblind_max_iter)
            for region, m in regions.items():
                if m.any():
                    mse = float(np.mean((x[m].astype(np.float64) - t.narrow[m]) ** 2))
                    v = math.inf if mse == 0 else -10 * math.log10(mse)
                    drows.append((label, z0, region, "psnr", v))
            drows.append((label, z0, "all", "psnr", psnr(x, t.narrow, border=BORDER)))
            say(f"deblur with {label}: {time.perf_counter() - tt:.1f} s")
        write_csv(
            tmp / "psf_depth_deblur.csv",
            ("model", "model_depth_m", "region", "metric", "value"),
            drows,
        )
        plt = pyplot()
        fig, ax = plt.subplots(figsize=(7, 4))
        labels = [m[0] for m in models]
        regs = [r for r in regions if regions[r].any()] + ["all"]
        width = 0.8 / len(labels)
        for i, label in enumerate(labels):
            vals = [next(r[4] for r in drows if r[0] == label and r[2] == g) for g in regs]
            ax.bar(np.arange(len(regs)) + i * width, vals, width, label=label)
        ax.set_xticks(np.arange(len(regs)) + 0.4 - width / 2)
        ax.set_xticklabels([f"{g} layer" if g != "all" else "whole image" for g in regs])
        ax.set_ylabel("PSNR (dB)")
        lo = min(r[4] for r in drows)
        ax.set_ylim(max(0.0, lo - 3), None)
        # the legend below the axes: inside, it covers the highest bars
        ax.legend(fontsize=8, ncol=len(labels), loc="upper center", bbox_to_anchor=(0.5, -0.1))
        ax.set_title(
            f"Fig. S1(d): non-blind, true MDF and COR; true vs constant depth\n"
            f"{scene}, narrow lens, {exp.config}, {exp.size[0]}x{exp.size[1]}",
            fontsize=9,
        )
        finish_figure(fig, tmp / "psf_depth_deblur.png")
        write_run(
            tmp,
            "psf",
            {
                "scene": scene,
                "config": exp.config,
                "seed": exp.seed,
                "size": exp.size,
                "quick": exp.quick,
                "depths_m": depths,
                "cor": rig.cor,
            },
            time.perf_counter() - t0,
        )
    out = Path(out_dir)
    return {
        "csv": out / "psf_depth.csv",
        "csv_deblur": out / "psf_depth_deblur.csv",
        "figure": out / "psf_depth.png",
        "figure_deblur": out / "psf_depth_deblur.png",
        "rows": rows,
        "deblur_rows": drows,
    }


def _psf_figure(patches, depths, path, rig, config):
    plt = pyplot()
    keys = list(dict.fromkeys((k, px, py) for k, px, py, _ in patches))  # the order measured
    fig, axes = plt.subplots(
        len(keys), len(depths), figsize=(1.7 * len(depths) + 1, 1.8 * len(keys)), squeeze=False
    )
    for i, (k, px, py) in enumerate(keys):
        for j, z in enumerate(depths):
            p = patches[(k, px, py, z)]
            ax = axes[i, j]
            ax.imshow(p / max(float(p.max()), 1e-12), cmap="magma", interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            if i == 0:
                ax.set_title("Z = inf" if math.isinf(z) else f"Z = {z:g} m", fontsize=9)
            if j == 0:
                ax.set_ylabel(f"{k}\n({px}, {py})", fontsize=8)
    fig.suptitle(
        f"Fig. S1(b): PSF against depth, {config}, COR {np.round(rig.cor, 2).tolist()} m",
        fontsize=9,
    )
    finish_figure(fig, path)
