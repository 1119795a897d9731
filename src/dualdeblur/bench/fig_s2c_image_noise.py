"""Fig. S2(c): image and depth PSNR against additive white Gaussian image noise."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np

from ..camera import LENSES
from ..io import output_folder
from ..report import finish_figure, pyplot
from ._output import nanmean, write_csv
from .harness import METHODS, check_methods, run_methods, score
from .spec import Experiment, elapsed, figure_outputs, floats, progress_fn, write_run

__all__ = ["NOISE_SIGMAS", "image_noise"]

#: Default image-noise levels of :func:`image_noise` (standard deviation, grey levels of 255).
NOISE_SIGMAS = (0.0, 1.0, 2.0, 3.0, 4.0, 5.0)


def image_noise(
    out_dir,
    *,
    scenes: Sequence[str] | None = None,
    config: str = "narrow-wide",
    seed: int = 0,
    size: tuple[int, int] | None = None,
    quick: bool = False,
    sigmas: Sequence[float] | None = None,
    methods: Sequence[str] = ("blurred", "oracle", "dl-bmd"),
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Fig. S2(c): image and depth PSNR against additive white Gaussian image noise.

    One noise-free capture per scene; for each ``sigma`` the same standard
    normal pattern (seeded by ``seed``) times ``sigma / 255`` is added to
    both blurred images (then clipped to [0, 1]). DL-BMD runs **blind**
    (:func:`dualdeblur.pipeline.deblur`, defaults); the blurred input and the
    non-blind oracle are shown beside it.

    Parameters
    ----------
    out_dir : str or Path
    scenes, config, seed, size, quick
        As in :func:`dualdeblur.bench.cor_sensitivity`.
    sigmas : sequence of float, optional
        Noise standard deviations, grey levels of 255 (0-5 in S2c); default
        :data:`NOISE_SIGMAS` (``(0, 5)`` with ``quick``).
    methods : sequence of str
        Names of :data:`dualdeblur.bench.harness.METHODS`.
    progress : callable(str), optional

    Returns
    -------
    dict with ``csv``, ``figure``, ``rows``
        CSV columns ``scene, sigma_255, method, lens, metric, value`` (the
        metrics of :func:`dualdeblur.bench.harness.score`).
    """
    exp = Experiment.of(scenes, config, seed, size, quick)
    if sigmas is None:
        sigmas = (0.0, 5.0) if quick else NOISE_SIGMAS
    sigmas = floats(sigmas, "sigmas", 0.0, 255.0)
    fns = {m: METHODS[m] for m in check_methods(methods)}
    say = progress_fn(progress)
    settings = exp.settings()
    rows = []
    t0 = time.perf_counter()
    with output_folder(out_dir) as tmp:
        for sc in exp.scenes:
            clean = exp.capture(sc, noise=0.0)
            gen = np.random.default_rng([exp.seed, 1])
            pattern = {k: gen.standard_normal(getattr(clean, k).shape) for k in LENSES}
            for sigma in sigmas:
                noisy = {
                    k: np.clip(getattr(clean, k) + pattern[k] * sigma / 255.0, 0, 1).astype(
                        np.float32
                    )
                    for k in LENSES
                }
                # the truth records the noise added, as the oracle's weight follows it
                info = {**clean.truth.info, "noise_sigma_255": float(sigma)}
                cap = replace(clean, truth=replace(clean.truth, info=info), **noisy)
                for name, fn in fns.items():
                    est = run_methods(cap, {name: fn}, settings=settings)[name]
                    for (lens, metric), v in score(cap, est).items():
                        rows.append((sc, sigma, name, lens, metric, v))
                    say(f"{sc} sigma {sigma:g} {name}: {est.seconds:.1f} s {elapsed(t0)}")
        cols = ("scene", "sigma_255", "method", "lens", "metric", "value")
        write_csv(tmp / "image_noise.csv", cols, rows)
        plt = pyplot()
        fig, axes = plt.subplots(1, 2, figsize=(10, 4))
        for name in fns:
            for ax, (lens, metric, label) in zip(
                axes,
                (("image", "psnr", "image PSNR"), ("narrow", "depth_psnr", "depth PSNR")),
                strict=True,
            ):
                ys = []
                for s in sigmas:
                    vals = [
                        r[5]
                        for r in rows
                        if r[1] == s
                        and r[2] == name
                        and r[4] == metric
                        and (lens == "image" or r[3] == lens)
                    ]
                    ys.append(nanmean(vals))
                ax.plot(sigmas, ys, "-o", label=name)
                ax.set_ylabel(f"{label} (dB)")
        axes[0].set_title("image PSNR (mean of narrow and wide)", fontsize=9)
        axes[1].set_title("depth PSNR (narrow view)", fontsize=9)
        for ax in axes:
            ax.set_xlabel("noise standard deviation (grey levels of 255)")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
        fig.suptitle(
            f"Fig. S2(c): image noise, {exp.config}, {exp.size[0]}x{exp.size[1]}; dl-bmd blind, "
            "oracle non-blind",
            fontsize=10,
        )
        finish_figure(fig, tmp / "image_noise.png")
        fields = {**exp.record(), "sigmas_255": sigmas, "methods": list(fns)}
        write_run(tmp, "noise", fields, time.perf_counter() - t0)
    return figure_outputs(out_dir, "image_noise", rows)
