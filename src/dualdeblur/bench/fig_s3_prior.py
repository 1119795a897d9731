"""Fig. S3: MDF and image error of DL-BMD with and without the DL prior (blind)."""

from __future__ import annotations

import math
import time
from collections import defaultdict
from collections.abc import Callable, Sequence

import numpy as np

from ..camera import LENSES
from ..io import output_folder
from ..poses import grid_steps
from ..report import finish_figure, mdf_image, pyplot
from ._output import write_csv
from .harness import METHODS, run_methods, score
from .spec import Experiment, elapsed, figure_outputs, progress_fn, write_run

__all__ = ["PRIOR_VARIANTS", "mdf_errors", "prior_effect"]

#: The methods of :data:`dualdeblur.bench.harness.METHODS` that :func:`prior_effect` compares.
PRIOR_VARIANTS = ("dl-bmd", "dl-bmd-noprior")


def _lattice(poses, mdf, step) -> dict:
    idx = np.rint(np.asarray(poses) / step).astype(np.int64)
    out = defaultdict(float)
    for i, w in zip(map(tuple, idx), np.asarray(mdf, float), strict=True):
        out[i] += w
    return out


def mdf_errors(truth, est_poses, est_mdf, rig) -> dict:
    """Errors of estimated MDFs against the true ones.

    Parameters
    ----------
    truth : dualdeblur.synth.Truth
    est_poses : (N, 3) rotation vectors (radians); est_mdf : {"narrow", "wide": (N,)}
    rig : Rig

    Returns
    -------
    dict (lens, metric) -> float
        ``mdf_l1`` (L1 distance of the normalised MDFs on the pose lattice,
        0-2), ``centroid_px`` (distance of the mean poses, as image motion at
        the centre of the lens with the larger focal length, pixels), and
        ``("pair", "drift_px")``: the error of the narrow-minus-wide mean pose,
        the relative shift the DL prior is there to remove (Claim 1).
    """
    step = grid_steps(rig, 1.0)
    f = rig.max_focal_px
    out, cent = {}, {}
    for k in LENSES:
        wt = np.asarray(getattr(truth, f"mdf_{k}"), float)
        we = np.asarray(est_mdf[k], float)
        wt, we = wt / wt.sum(), we / we.sum()
        a, b = _lattice(truth.poses, wt, step), _lattice(est_poses, we, step)
        out[(k, "mdf_l1")] = float(
            sum(abs(a.get(i, 0.0) - b.get(i, 0.0)) for i in set(a) | set(b))
        )
        ct, ce = wt @ truth.poses, we @ np.asarray(est_poses)
        cent[k] = (ct, ce)
        out[(k, "centroid_px")] = float(f * np.linalg.norm((ce - ct)[:2]))
    dt = cent["narrow"][0] - cent["wide"][0]
    de = cent["narrow"][1] - cent["wide"][1]
    out[("pair", "drift_px")] = float(f * np.linalg.norm((de - dt)[:2]))
    return out


def prior_effect(
    out_dir,
    *,
    scenes: Sequence[str] | None = None,
    config: str = "narrow-wide",
    seed: int = 0,
    size: tuple[int, int] | None = None,
    quick: bool = False,
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Fig. S3: MDF and image error of DL-BMD with and without the DL prior (blind).

    Parameters
    ----------
    out_dir : str or Path
    scenes, config, seed, size, quick
        As in :func:`dualdeblur.bench.cor_sensitivity` (equal exposure windows).
    progress : callable(str), optional

    Returns
    -------
    dict with ``csv``, ``figure``, ``rows``
        CSV columns ``scene, variant, lens, metric, value``; ``variant`` is
        ``dl-bmd`` (with the prior) or ``dl-bmd-noprior``; metrics those of
        :func:`dualdeblur.bench.harness.score` and of :func:`mdf_errors`.
    """
    exp = Experiment.of(scenes, config, seed, size, quick)
    say = progress_fn(progress)
    settings = exp.settings()
    first = exp.scenes[0]
    rows, shown = [], {}
    t0 = time.perf_counter()
    with output_folder(out_dir) as tmp:
        for sc in exp.scenes:
            cap = exp.capture(sc)
            for v in PRIOR_VARIANTS:
                est = run_methods(cap, {v: METHODS[v]}, settings=settings)[v]
                for (lens, metric), val in score(cap, est).items():
                    rows.append((sc, v, lens, metric, val))
                mdf = {k: est.extra[f"mdf_{k}"] for k in LENSES}
                for (lens, metric), val in mdf_errors(
                    cap.truth, est.extra["poses"], mdf, cap.rig
                ).items():
                    rows.append((sc, v, lens, metric, val))
                if sc == first:
                    shown[v] = est
                say(f"{sc} {v}: {est.seconds:.1f} s {elapsed(t0)}")
            if sc == first:
                shown["_capture"] = cap
        write_csv(tmp / "prior_effect.csv", ("scene", "variant", "lens", "metric", "value"), rows)
        _prior_figure(shown, tmp / "prior_effect.png", rows, first)
        write_run(tmp, "prior", exp.record(), time.perf_counter() - t0)
    return figure_outputs(out_dir, "prior_effect", rows)


def _prior_figure(shown, path, rows, scene):
    plt = pyplot()
    cap = shown.pop("_capture")
    t = cap.truth
    step = grid_steps(cap.rig, 1.0)
    fig, axes = plt.subplots(2, 5, figsize=(17, 6.8))
    h, w = t.wide.shape[:2]
    ys, xs = slice(h // 4, h // 4 + h // 2), slice(w // 4, w // 4 + w // 2)

    def val(v, lens, metric):
        return next(
            (
                r[4]
                for r in rows
                if r[0] == scene and r[1] == v and r[2] == lens and r[3] == metric
            ),
            math.nan,
        )

    for row, k in enumerate(LENSES):
        mdfs = [("true MDF", t.poses, getattr(t, f"mdf_{k}"))]
        for v, est in shown.items():
            mdfs.append((v, est.extra["poses"], est.extra[f"mdf_{k}"]))
        # a common extent so that shifts show
        allp = np.concatenate([m[1] for m in mdfs])
        for col, (label, p, m) in enumerate(mdfs):
            pp = np.concatenate([allp, p])
            mm = np.concatenate([np.zeros(len(allp)), m])
            img, ext = mdf_image(pp, mm, step)
            ax = axes[row, col]
            ax.imshow(img, cmap="magma", extent=ext, interpolation="nearest")
            title = f"{k}: {label}"
            if label != "true MDF":
                title += (
                    f"\nL1 {val(label, k, 'mdf_l1'):.2f}, "
                    f"centroid {val(label, k, 'centroid_px'):.1f} px"
                )
            ax.set_title(title, fontsize=8)
            ax.set_xlabel("pan (grid steps)", fontsize=7)
        ax = axes[row, 3]
        ax.imshow(np.clip(t.wide[ys, xs] if k == "wide" else t.narrow[ys, xs], 0, 1))
        ax.set_title(f"{k}: truth (centre crop)", fontsize=8)
        ax.axis("off")
        ax = axes[row, 4]
        pair = [np.clip(getattr(est, k)[ys, xs], 0, 1) for est in shown.values()]
        ax.imshow(np.concatenate(pair, axis=1))
        ax.set_title(
            f"{k}: " + " | ".join(f"{v} {val(v, k, 'psnr'):.2f} dB" for v in shown), fontsize=8
        )
        ax.axis("off")
    drift = " | ".join(f"{v} {val(v, 'pair', 'drift_px'):.1f} px" for v in shown)
    fig.suptitle(
        f"Fig. S3: effect of the DL prior (blind DL-BMD), {scene}; relative narrow-wide MDF "
        f"drift: {drift}",
        fontsize=10,
    )
    finish_figure(fig, path)
