"""Fig. S2(d): non-blind deblurring PSNR against noise in the depth map."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

import numpy as np

from ..camera import LENSES
from ..io import output_folder
from ..metrics import bad_pixel_ratio, depth_rmse, psnr
from ..report import finish_figure, pyplot
from ..solve.depth import DEFAULT_DEPTH_BOUNDS
from ._output import nanmean, write_csv
from .harness import nonblind_deblur
from .spec import BORDER, Experiment, elapsed, figure_outputs, floats, progress_fn, write_run

__all__ = ["DEPTH_NOISE_LEVELS", "DEPTH_NOISE_TRIALS", "depth_noise", "noisy_depth"]

#: Default depth-noise levels of :func:`depth_noise` (fraction of the mean disparity).
DEPTH_NOISE_LEVELS = (0.0, 0.1, 0.2, 0.3, 0.4)
#: Trials per depth-noise level (S2c: "averaged over five trials").
DEPTH_NOISE_TRIALS = 5


def noisy_depth(depth, level: float, rng) -> np.ndarray:
    """Depth with Gaussian noise added in the disparity (inverse-depth) domain.

    Parameters
    ----------
    depth : (H, W) float, metres (> 0)
    level : float
        Noise standard deviation as a fraction of the mean disparity.
    rng : numpy.random.Generator

    Returns
    -------
    (H, W) float32 ndarray, metres

    Notes
    -----
    Disparity is ``d = f |l_b| / Z``, so noise of standard deviation
    ``level * mean(d)`` on ``d`` is noise of ``level * mean(1/Z)`` on ``1/Z``
    (independent of the focal length and baseline). Inverse depths below
    ``1 / far`` (``far`` = 100 m, the depth step's bound) are clipped there.
    """
    q = 1.0 / np.asarray(depth, np.float64)
    qn = q + rng.standard_normal(q.shape) * level * float(q.mean())
    return (1.0 / np.maximum(qn, 1.0 / DEFAULT_DEPTH_BOUNDS[1])).astype(np.float32)


def depth_noise(
    out_dir,
    *,
    scenes: Sequence[str] | None = None,
    config: str = "narrow-wide",
    seed: int = 0,
    size: tuple[int, int] | None = None,
    quick: bool = False,
    levels: Sequence[float] | None = None,
    trials: int | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Fig. S2(d): deblurring PSNR against noise in the depth map.

    Each lens is deblurred **non-blind** with the true MDF and COR and the
    true depth corrupted in the disparity domain (:func:`noisy_depth`, a
    fresh draw per trial, the same draw scaled across levels).

    Parameters
    ----------
    out_dir : str or Path
    scenes, config, seed, size, quick
        As in :func:`dualdeblur.bench.cor_sensitivity`.
    levels : sequence of float, optional
        Noise standard deviations as fractions of the mean disparity (S2d:
        0-40 %); default :data:`DEPTH_NOISE_LEVELS` (``(0, 0.4)`` with ``quick``).
    trials : int, optional
        Draws per level (S2d: 5); default :data:`DEPTH_NOISE_TRIALS` (1 with ``quick``).
    progress : callable(str), optional

    Returns
    -------
    dict with ``csv``, ``figure``, ``rows``
        CSV columns ``scene, level_pct, trial, lens, metric, value``; metrics
        ``psnr`` (dB, per lens), and for the noisy depth given to the deblurring
        ``depth_rmse`` (m), ``bad_pixel_ratio`` and ``disparity_rmse_px``
        (narrow lens, ``f_n |l_b|`` pixels x metres), over pixels the source saw.
    """
    exp = Experiment.of(scenes, config, seed, size, quick)
    if levels is None:
        levels = (0.0, 0.4) if quick else DEPTH_NOISE_LEVELS
    levels = floats(levels, "levels", 0.0, 10.0)
    trials = (1 if quick else DEPTH_NOISE_TRIALS) if trials is None else trials
    if isinstance(trials, bool) or not isinstance(trials, (int, np.integer)) or trials < 1:
        raise ValueError(f"trials must be an integer >= 1, got {trials!r}")
    say = progress_fn(progress)
    rows = []
    t0 = time.perf_counter()
    with output_folder(out_dir) as tmp:
        for sc in exp.scenes:
            cap = exp.capture(sc)
            t = cap.truth
            seen = ~np.asarray(t.masks["disoccluded_narrow"], bool)
            fb = cap.rig.narrow.focal_px * float(np.linalg.norm(cap.rig.baseline[:2]))
            for trial in range(trials):
                for level in levels:
                    tt = time.perf_counter()
                    for i, k in enumerate(LENSES):
                        gen = np.random.default_rng([exp.seed, trial, i])
                        z = noisy_depth(getattr(t, f"depth_{k}"), level, gen)
                        x = nonblind_deblur(cap, k, depth=z, max_iter=exp.nonblind_max_iter)
                        key = (sc, 100 * level, trial, k)
                        rows.append((*key, "psnr", psnr(x, getattr(t, k), border=BORDER)))
                        if k == "narrow":
                            zt = t.depth_narrow
                            rows += [
                                (*key, "depth_rmse", depth_rmse(z, zt, mask=seen, border=BORDER)),
                                (
                                    *key,
                                    "bad_pixel_ratio",
                                    bad_pixel_ratio(z, zt, mask=seen, border=BORDER),
                                ),
                                (
                                    *key,
                                    "disparity_rmse_px",
                                    depth_rmse(fb / z, fb / zt, mask=seen, border=BORDER),
                                ),
                            ]
                    say(
                        f"{sc} depth noise {100 * level:.0f} % trial {trial}: "
                        f"{time.perf_counter() - tt:.1f} s {elapsed(t0)}"
                    )
        cols = ("scene", "level_pct", "trial", "lens", "metric", "value")
        write_csv(tmp / "depth_noise.csv", cols, rows)
        pct = [100 * lv for lv in levels]

        def curve(lens, metric):
            return [
                nanmean(r[5] for r in rows if r[1] == p and r[3] == lens and r[4] == metric)
                for p in pct
            ]

        plt = pyplot()
        fig, axes = plt.subplots(1, 2, figsize=(10, 4))
        for k in LENSES:
            axes[0].plot(pct, curve(k, "psnr"), "-o", label=f"{k} image")
        axes[0].set_ylabel("image PSNR (dB)")
        axes[0].set_title("non-blind deblurring: true MDF and COR, noisy depth", fontsize=9)
        axes[1].plot(
            pct,
            curve("narrow", "disparity_rmse_px"),
            "-o",
            color="C2",
            label="disparity RMSE (px)",
        )
        axes[1].set_ylabel("disparity RMSE of the given depth (px)")
        ax2 = axes[1].twinx()
        ax2.plot(pct, curve("narrow", "bad_pixel_ratio"), "--s", color="C3", label="bad pixels")
        ax2.set_ylabel("bad-pixel ratio (> 5 % depth error)")
        axes[1].set_title("the noisy depth (narrow view)", fontsize=9)
        for ax in axes:
            ax.set_xlabel("depth noise (% of mean disparity)")
            ax.grid(alpha=0.3)
        axes[0].legend(fontsize=8)
        axes[1].legend(loc="upper left", fontsize=8)
        ax2.legend(loc="lower right", fontsize=8)
        fig.suptitle(
            f"Fig. S2(d): depth noise, {exp.config}, {exp.size[0]}x{exp.size[1]}, "
            f"{trials} trial(s)",
            fontsize=10,
        )
        finish_figure(fig, tmp / "depth_noise.png")
        fields = {**exp.record(), "levels": levels, "trials": trials}
        write_run(tmp, "depth-noise", fields, time.perf_counter() - t0)
    return figure_outputs(out_dir, "depth_noise", rows)
