"""Table S1 (generalisability to DL set-ups) and the thesis' Table 5.2 (ablation).

Both run :func:`dualdeblur.bench.harness.run_methods` on simulated captures of
the bundled scenes and write, into a new output folder:

* a long-format CSV (``method, config, scene, seed, lens, metric, value``),
  one row per capture, method, lens and metric: the raw numbers;
* a markdown file with the table laid out as in the paper (means over scenes
  and seeds), the settings, the mean run time per method and the paper's own
  numbers for reference;
* ``run.json``: the parameters, run times and wall time.

The CSV holds no timings, so the same parameters give an identical CSV.
"""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..camera import LENSES
from ..data import SCENES, load_scene
from ..io import output_folder
from ..metrics import MAX_ALIGN_SHIFT_PX, psnr
from ..pipeline import (
    DL_BMD,
    NO_PRIOR,
    WITH_COR,
    CorStep,
    MdfStep,
    Steps,
    no_prior,
    plain_prior,
    window_prior,
)
from ..report import finish_figure, pyplot
from ._output import fmt_cell, markdown_table, nanmean, write_csv
from .harness import (
    METHODS,
    TABLE_METHODS,
    check_methods,
    describe_steps,
    pipeline_method,
    run_methods,
    score,
)
from .spec import (
    BORDER,
    bench_settings,
    blur_for_size,
    check_configs,
    check_scenes,
    check_seeds,
    default_size,
    elapsed,
    make_capture,
    progress_fn,
    write_run,
)

__all__ = [
    "ABLATION_PRIORS",
    "ABLATION_VARIANTS",
    "CSV_COLUMNS",
    "PAPER_TABLE_5_2",
    "PAPER_TABLE_S1",
    "UNCONSTRAINED",
    "ablation",
    "ablation_steps",
    "table_s1",
]

#: Columns of the long-format CSV files.
CSV_COLUMNS = ("method", "config", "scene", "seed", "lens", "metric", "value")
#: Name of the unconstrained-protocol block (narrow-wide, exposure overlap
#: 10-100 %, COR in a +-30 cm cube: :func:`dualdeblur.synth.unconstrained_setup`).
UNCONSTRAINED = "unconstrained"
#: Short names of the configurations in the tables (the thesis' N-N, N-W, W-W).
SHORT = {"narrow-narrow": "N-N", "narrow-wide": "N-W", "wide-wide": "W-W", UNCONSTRAINED: "Unc."}

#: Table S1 of the supplement: (image PSNR, IFC, VIF, depth PSNR) per method and
#: configuration ("Xu" = Xu & Jia 2012 [17], "Mohan" = Mohan & Rajagopalan 2018 [9]).
PAPER_TABLE_S1 = {
    "narrow-narrow": {
        "Blurred": (27.27, 1.75, 0.23, 29.22),
        "Xu et al. [17]": (19.90, 1.08, 0.22, 15.83),
        "Mohan et al. [9]": (29.21, 2.30, 0.36, 29.50),
        "Ours": (31.03, 3.04, 0.43, 30.35),
    },
    "narrow-wide": {
        "Blurred": (27.33, 1.78, 0.23, 28.51),
        "Xu et al. [17]": (19.86, 1.13, 0.22, 15.29),
        "Mohan et al. [9]": (26.50, 1.95, 0.31, 28.56),
        "Ours": (30.50, 3.10, 0.42, 31.11),
    },
    "wide-wide": {
        "Blurred": (27.87, 1.97, 0.27, 30.15),
        "Xu et al. [17]": (14.56, 0.94, 0.17, 13.88),
        "Mohan et al. [9]": (25.90, 2.04, 0.32, 28.56),
        "Ours": (30.64, 4.40, 0.56, 30.62),
    },
}

#: The ablation's variants: the pipeline's steps with the DL prior (the window
#: prior, or the one ``ablation(prior=...)`` names) on/off x the COR step on/off;
#: ``None``: the method of :data:`dualdeblur.bench.harness.METHODS` of that name.
ABLATION_VARIANTS: dict[str, Steps | None] = {
    "blurred": None,
    "no-prior-no-cor": NO_PRIOR,
    "no-prior-cor": Steps(cor=CorStep(), mdf=MdfStep(prior=no_prior)),
    "prior-no-cor": DL_BMD,
    "prior-cor": WITH_COR,
    "oracle": None,
}
#: The MDF step of the "with prior" variants for each ``ablation(prior=...)``.
ABLATION_PRIORS = {"window": MdfStep(prior=window_prior), "plain": MdfStep(prior=plain_prior)}
_ABLATION_TITLES = {
    "blurred": "Blur",
    "no-prior-no-cor": "W/o prior, W/o COR",
    "no-prior-cor": "W/o prior, W/ COR",
    "prior-no-cor": "W/ prior, W/o COR",
    "prior-cor": "W/ prior, W/ COR",
    "oracle": "Oracle (non-blind)",
}
#: Thesis Table 5.2: PSNR (dB) of image and depth per variant.
PAPER_TABLE_5_2 = {
    "image": (22.39, 25.69, 26.59, 27.28, 28.88),
    "depth": (28.33, 23.35, 23.59, 29.12, 30.52),
}


# ----------------------------------------------------------------------- checks
def _defaults(scenes, seeds, size, quick, blur_px):
    """The checked scenes, seeds, size and blur (pixels) of a table, defaults for ``None``."""
    scenes = check_scenes((SCENES[:1] if quick else SCENES) if scenes is None else scenes)
    seeds = check_seeds((0,) if seeds is None else seeds)
    size = default_size(size, quick)
    return scenes, seeds, size, blur_for_size(size) if blur_px is None else float(blur_px)


def _rows(method, config, scene, seed, scores):
    return [(method, config, scene, seed, lens, m, v) for (lens, m), v in scores.items()]


def _means(rows) -> dict:
    """(method, config, lens, metric) -> mean over scenes and seeds."""
    acc = defaultdict(list)
    for method, config, _scene, _seed, lens, metric, value in rows:
        acc[(method, config, lens, metric)].append(value)
    return {k: nanmean(v) for k, v in acc.items()}


def _captures(keys, size, blur) -> list:
    """``(key, make)`` per ``key = (scene, block, seed)``: ``make()`` simulates its capture.

    A block is a configuration of :data:`dualdeblur.synth.CONFIGS` or
    :data:`UNCONSTRAINED` (narrow-wide, unconstrained protocol); each scene is
    loaded once, when its first capture is made.
    """
    loaded = {}

    def maker(scene, block, seed):
        def make():
            if scene not in loaded:
                loaded[scene] = load_scene(scene)
            if block == UNCONSTRAINED:
                kw = {"config": "narrow-wide", "protocol": "unconstrained"}
            else:
                kw = {"config": block}
            return make_capture(loaded[scene], seed=seed, size=size, blur_px=blur, **kw)

        return make

    return [(key, maker(*key)) for key in keys]


def _run_grid(tmp, stem, keys, methods, *, size, blur, quick, progress, keep=None):
    """Run ``methods`` on the capture of every key and write the rows to ``tmp/<stem>.csv``.

    ``keys`` are ``(scene, block, seed)`` (:func:`_captures`, views of ``size``, ``blur``
    pixels); the methods get :func:`bench_settings` of ``blur``, ``quick`` and the seed.

    Returns
    -------
    rows : list of tuple
        The CSV rows (:data:`CSV_COLUMNS`).
    means : dict
        :func:`_means` of the rows.
    seconds : dict method -> float
        Mean run time per capture, seconds.
    kept : dict
        The estimates of the capture ``keep`` by method, and ``"_capture"``.
    wall : float
        Seconds for the whole grid.
    """
    say = progress_fn(progress)
    rows, times, kept = [], defaultdict(list), {}
    t_start = time.perf_counter()
    for key, make in _captures(keys, size, blur):
        scene, config, seed = key
        cap = make()
        settings = bench_settings(blur, quick=quick, seed=seed)
        for name, fn in methods.items():
            est = run_methods(cap, {name: fn}, settings=settings)[name]
            times[name].append(est.seconds)
            rows += _rows(name, config, scene, seed, score(cap, est))
            say(f"{scene} {config} seed {seed} {name}: {est.seconds:.1f} s {elapsed(t_start)}")
            if key == keep:
                kept[name] = est
        if key == keep:
            kept["_capture"] = cap
    wall = time.perf_counter() - t_start
    write_csv(tmp / f"{stem}.csv", CSV_COLUMNS, rows)
    seconds = {m: nanmean(t) for m, t in times.items()}
    return rows, _means(rows), seconds, kept, wall


def _write_run(tmp, command: str, fields: dict, seconds: dict, wall: float) -> None:
    """``run.json`` of a table: ``fields``, the border, the mean seconds per method, ``wall``."""
    fields = {**fields, "border_px": BORDER, "mean_seconds_per_capture": seconds}
    write_run(tmp, command, fields, wall)


def _outputs(out_dir, stem: str, means: dict, seconds: dict, wall: float, **files) -> dict:
    """What a table returns: the paths of its files in ``out_dir``, its means and timings.

    ``csv`` (``<stem>.csv``), ``markdown`` (``<stem>.md``), one path per ``files`` item
    (key -> file name), ``means``, ``seconds`` and ``wall_s``.
    """
    out = Path(out_dir)
    paths = {"csv": out / f"{stem}.csv", "markdown": out / f"{stem}.md"}
    paths.update({k: out / name for k, name in files.items()})
    return {**paths, "means": means, "seconds": seconds, "wall_s": wall}


def _intro(per: str, scenes, seeds, quick: bool, text: str) -> str:
    """The paragraph under a table's title: what the means are over, ``text``, quick mode."""
    return (
        f"Means over {len(scenes) * len(seeds)} capture(s){per}: scenes {', '.join(scenes)}; "
        f"seeds {', '.join(map(str, seeds))}. {text}"
        + (" **Quick mode: a smoke test, not a measurement.**" if quick else "")
    )


def _timing(seconds: dict, wall: float) -> str:
    """The markdown line of the mean run time per method and the wall time."""
    return (
        "Mean run time per capture (s): "
        + ", ".join(f"{m} {fmt_cell(t, 1)}" for m, t in seconds.items())
        + f"; wall time {wall:.0f} s."
    )


# ----------------------------------------------------------------------- Table S1
def table_s1(
    out_dir,
    *,
    scenes: Sequence[str] | None = None,
    configs: Sequence[str] = ("narrow-narrow", "narrow-wide", "wide-wide"),
    seeds: Sequence[int] | None = None,
    size: tuple[int, int] | None = None,
    quick: bool = False,
    methods: Sequence[str] = TABLE_METHODS,
    unconstrained: bool = True,
    blur_px: float | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Table S1: every method on every configuration, plus the unconstrained protocol.

    Parameters
    ----------
    out_dir : str or Path
        Folder to create (must not exist, or be empty); written whole or not at all.
    scenes : sequence of str, optional
        Bundled scenes (:data:`dualdeblur.data.SCENES`); default all three
        (the first only with ``quick``).
    configs : sequence of str
        Configurations of :data:`dualdeblur.synth.CONFIGS`, equal exposure
        windows (S2d: "the same exposure time for both cameras").
    seeds : sequence of int, optional
        Capture seeds (trajectory, noise, protocol draws); default ``(0,)``.
        The same seed is used for every scene and configuration.
    size : (width, height), optional
        Image size of both views; default :data:`DEFAULT_SIZE`
        (:data:`QUICK_SIZE` with ``quick``).
    quick : bool
        Tiny images and :func:`bench_settings` ``(quick=True)``: a smoke test,
        not a measurement.
    methods : sequence of str
        Names of :data:`dualdeblur.bench.harness.METHODS`, in table order;
        default :data:`dualdeblur.bench.harness.TABLE_METHODS`.
    unconstrained : bool
        Add the unconstrained-protocol block (narrow-wide, unequal exposure
        windows, random COR; thesis §5.5.2).
    blur_px : float, optional
        Largest blur on the narrow lens (pixels); default
        :func:`dualdeblur.bench.spec.blur_for_size`.
    progress : callable(str), optional
        One line per (scene, configuration, seed, method) with its time.

    Returns
    -------
    dict
        ``csv``, ``markdown``, ``figure`` (paths), ``means``
        ``{(method, config, lens, metric): mean}``, ``seconds`` (per method,
        mean per capture) and ``wall_s``.

    Notes
    -----
    Image metrics are per lens (:data:`IMAGE_METRICS`), depth metrics on the
    narrow view over pixels the source saw (:data:`DEPTH_METRICS`); a
    :data:`BORDER`-pixel border is cropped first. Methods without a depth of
    their own get the depth of their output pair (DL-BMD's depth step, once).
    """
    scenes, seeds, size, blur = _defaults(scenes, seeds, size, quick, blur_px)
    configs = check_configs(configs)
    if not configs and not unconstrained:
        raise ValueError("nothing to run: give a configuration or unconstrained=True")
    fns = {m: METHODS[m] for m in check_methods(methods)}
    blocks = list(configs) + ([UNCONSTRAINED] if unconstrained else [])
    keep_config = "narrow-wide" if "narrow-wide" in blocks else blocks[0]
    keep = (scenes[0], keep_config, seeds[0])
    keys = [(sc, block, seed) for sc in scenes for block in blocks for seed in seeds]
    with output_folder(out_dir) as tmp:
        rows, means, seconds, kept, wall = _run_grid(
            tmp,
            "table_s1",
            keys,
            fns,
            size=size,
            blur=blur,
            quick=quick,
            progress=progress,
            keep=keep,
        )
        md = _table_s1_markdown(
            means, fns, blocks, scenes, seeds, size, blur, quick, seconds, wall
        )
        (tmp / "table_s1.md").write_text(md)
        _crops_figure(
            kept, tmp / "table_s1_crops.png", title=f"{keep[0]}, {keep[1]}, seed {keep[2]}"
        )
        _write_run(
            tmp,
            "table-s1",
            {
                "scenes": scenes,
                "configs": blocks,
                "seeds": seeds,
                "size": size,
                "blur_px": blur,
                "quick": quick,
                "methods": list(fns),
            },
            seconds,
            wall,
        )
    return _outputs(out_dir, "table_s1", means, seconds, wall, figure="table_s1_crops.png")


def _table_s1_markdown(means, fns, blocks, scenes, seeds, size, blur, quick, seconds, wall):
    def mean(m, block, lens, metric):
        return means.get((m, block, lens, metric), float("nan"))

    def triple(m, block, lens):
        return " / ".join(fmt_cell(mean(m, block, lens, k)) for k in ("psnr", "ifc", "vif"))

    header = ["Method"]
    for b in blocks:
        s = SHORT[b]
        header += [f"{s} narrow PSNR/IFC/VIF", f"{s} wide PSNR/IFC/VIF", f"{s} depth PSNR"]
    rows = []
    for m in fns:
        r = [m]
        for b in blocks:
            r += [
                triple(m, b, "narrow"),
                triple(m, b, "wide"),
                fmt_cell(mean(m, b, "narrow", "depth_psnr")),
            ]
        rows.append(r)
    header2 = ["Method"]
    for b in blocks:
        s = SHORT[b]
        header2 += [
            f"{s} aligned PSNR n/w",
            f"{s} SSIM n/w",
            f"{s} depth RMSE (m)",
            f"{s} bad pixels",
        ]
    rows2 = []
    for m in fns:
        r = [m]
        for b in blocks:
            r += [
                fmt_cell(mean(m, b, "narrow", "psnr_aligned"))
                + " / "
                + fmt_cell(mean(m, b, "wide", "psnr_aligned")),
                fmt_cell(mean(m, b, "narrow", "ssim"), 3)
                + " / "
                + fmt_cell(mean(m, b, "wide", "ssim"), 3),
                fmt_cell(mean(m, b, "narrow", "depth_rmse"), 3),
                fmt_cell(mean(m, b, "narrow", "bad_pixel_ratio"), 3),
            ]
        rows2.append(r)
    paper_rows = []
    for c, tab in PAPER_TABLE_S1.items():
        for who, (p, i, v, d) in tab.items():
            paper_rows.append([SHORT[c], who, f"{p:.2f} / {i:.2f} / {v:.2f}", f"{d:.2f}"])
    lines = [
        "# Table S1: generalisability to dual-lens set-ups (simulated captures)",
        "",
        _intro(
            " per block",
            scenes,
            seeds,
            quick,
            f"Views {size[0]}x{size[1]} px, largest blur "
            f"{blur:.1f} px on the narrow lens, equal exposure windows except the "
            f"unconstrained block (narrow-wide, exposure overlap 10-100 %, COR in a +-30 cm "
            f"cube). Metrics after cropping {BORDER} px from every side; depth on the narrow "
            "view over pixels the source saw. Methods without depth of their own (blurred, "
            "oracle, homography, l0-uniform) get the depth of their output pair.",
        ),
        "",
        markdown_table(header, rows),
        "More metrics (PSNR after the best translation of up to "
        f"{MAX_ALIGN_SHIFT_PX:g} px, narrow / wide: a blind estimate is defined up to a "
        "global pose, Köhler et al. 2012; SSIM narrow / wide; depth RMSE in metres and "
        "share of pixels off by more than 5 %, narrow view):",
        "",
        markdown_table(header2, rows2),
        _timing(seconds, wall),
        "",
        "The paper's Table S1 (its own captures, 52/26 mm lenses, three examples; one image "
        "PSNR/IFC/VIF per configuration), for reference:",
        "",
        markdown_table(["Set-up", "Method", "Image PSNR/IFC/VIF", "Depth PSNR"], paper_rows),
    ]
    return "\n".join(lines)


def _crops_figure(kept, path, *, title):
    """Blurred / each method / truth: a centre crop of the narrow view."""
    plt = pyplot()
    cap = kept.pop("_capture")
    truth = cap.truth.narrow
    h, w = truth.shape[:2]
    ch, cw = max(16, h // 2), max(16, w // 2)
    ys, xs = slice((h - ch) // 2, (h - ch) // 2 + ch), slice((w - cw) // 2, (w - cw) // 2 + cw)
    panels = []
    if "blurred" not in kept:
        panels.append(("blurred input", cap.narrow))
    panels += [(name, est.narrow) for name, est in kept.items()]
    panels.append(("truth", truth))
    fig, axes = plt.subplots(1, len(panels), figsize=(2.6 * len(panels), 2.9), squeeze=False)
    for ax, (name, img) in zip(axes[0], panels, strict=True):
        ax.imshow(np.clip(img[ys, xs], 0, 1), interpolation="nearest")
        label = name
        if name != "truth":
            label += f"\n{psnr(img, truth, border=BORDER):.2f} dB"
        ax.set_title(label, fontsize=9)
        ax.axis("off")
    fig.suptitle(f"narrow view, centre crop: {title}", fontsize=10)
    finish_figure(fig, path)


# ----------------------------------------------------------------------- ablation
def ablation(
    out_dir,
    *,
    scenes: Sequence[str] | None = None,
    seeds: Sequence[int] | None = None,
    size: tuple[int, int] | None = None,
    quick: bool = False,
    prior: str = "window",
    blur_px: float | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Thesis Table 5.2: DL-BMD with and without the DL prior and the COR step.

    On the unconstrained protocol (narrow-wide, exposure overlap 10-100 %, COR
    in a +-30 cm cube, drawn from each seed), every capture is deblurred by
    four variants of DL-BMD (the steps of :func:`ablation_steps`: the DL prior
    on/off x the COR step :class:`dualdeblur.pipeline.CorStep` on/off), next
    to the blurred input and the non-blind oracle. Without the COR step the
    COR stays at its start, the optical centre.

    Parameters
    ----------
    out_dir : str or Path
        Folder to create (must not exist, or be empty).
    scenes, seeds, size, quick, blur_px, progress
        As in :func:`table_s1`.
    prior : {"window", "plain"}
        The prior of the "with prior" variants (``"window"``: the default,
        weighted by the windows' overlap; ``"plain"``: the paper's).

    Returns
    -------
    dict
        ``csv`` (``ablation.csv``), ``markdown`` (``ablation.md``), ``means``,
        ``seconds``, ``wall_s``.
    """
    variants = ablation_steps(prior)
    scenes, seeds, size, blur = _defaults(scenes, seeds, size, quick, blur_px)
    fns = {
        name: METHODS[name] if steps is None else pipeline_method(name, steps=steps)
        for name, steps in variants.items()
    }
    keys = [(sc, UNCONSTRAINED, seed) for sc in scenes for seed in seeds]
    with output_folder(out_dir) as tmp:
        rows, means, seconds, _, wall = _run_grid(
            tmp, "ablation", keys, fns, size=size, blur=blur, quick=quick, progress=progress
        )
        (tmp / "ablation.md").write_text(
            _ablation_markdown(
                means, rows, fns, scenes, seeds, size, blur, quick, prior, seconds, wall
            )
        )
        _write_run(
            tmp,
            "ablation",
            {
                "scenes": scenes,
                "seeds": seeds,
                "size": size,
                "blur_px": blur,
                "quick": quick,
                "prior": prior,
                "variants": {
                    k: None if v is None else describe_steps(v) for k, v in variants.items()
                },
            },
            seconds,
            wall,
        )
    return _outputs(out_dir, "ablation", means, seconds, wall)


def ablation_steps(prior: str = "window") -> dict[str, Steps | None]:
    """The ablation's variants with the DL prior ``prior``.

    Parameters
    ----------
    prior : {"window", "plain"}
        The MDF step of the "with prior" variants: :data:`ABLATION_PRIORS`
        (``"window"``: :func:`dualdeblur.pipeline.window_prior`, the default;
        ``"plain"``: the paper's :func:`dualdeblur.pipeline.plain_prior`).

    Returns
    -------
    dict name -> Steps or None
        :data:`ABLATION_VARIANTS` with the "with prior" variants' MDF step
        replaced; ``None`` for the methods of
        :data:`dualdeblur.bench.harness.METHODS` (blurred, oracle).
    """
    if prior not in ABLATION_PRIORS:
        raise ValueError(f"prior must be 'window' or 'plain' for the ablation, got {prior!r}")
    out = {}
    for name, steps in ABLATION_VARIANTS.items():
        with_prior = steps is not None and getattr(steps.mdf, "prior", no_prior) is not no_prior
        out[name] = replace(steps, mdf=ABLATION_PRIORS[prior]) if with_prior else steps
    return out


def _ablation_markdown(means, rows, fns, scenes, seeds, size, blur, quick, prior, seconds, wall):
    # image PSNR of a capture = mean of its narrow and wide PSNRs, then the mean over captures
    per_capture = defaultdict(dict)
    for method, _c, scene, seed, lens, metric, value in rows:
        if metric == "psnr":
            per_capture[(method, scene, seed)][lens] = value
    image = defaultdict(list)
    for (method, _s, _d), v in per_capture.items():
        image[method].append(np.mean([v[k] for k in LENSES]))
    names = list(fns)
    header = ["PSNR (dB)"] + [_ABLATION_TITLES[n] for n in names]

    def row(label, fn, digits=2):
        return [label] + [fmt_cell(fn(n), digits) for n in names]

    def mean_of(lens, metric):
        return lambda n: means.get((n, UNCONSTRAINED, lens, metric), float("nan"))

    table = [
        row("Image (mean of both lenses)", lambda n: nanmean(image[n])),
        row("Image, narrow", mean_of("narrow", "psnr")),
        row("Image, wide", mean_of("wide", "psnr")),
        row("Depth (narrow view)", mean_of("narrow", "depth_psnr")),
    ]
    extra = [
        row("Aligned PSNR narrow", mean_of("narrow", "psnr_aligned")),
        row("Aligned PSNR wide", mean_of("wide", "psnr_aligned")),
        row("Pose-aligned PSNR narrow", mean_of("narrow", "psnr_pose_aligned")),
        row("Pose-aligned PSNR wide", mean_of("wide", "psnr_pose_aligned")),
        row("SSIM narrow", mean_of("narrow", "ssim"), 3),
        row("SSIM wide", mean_of("wide", "ssim"), 3),
        row("Depth RMSE (m)", mean_of("narrow", "depth_rmse"), 3),
        row("Bad-pixel ratio", mean_of("narrow", "bad_pixel_ratio"), 3),
        row("COR error (m)", mean_of("rig", "cor_error_m"), 3),
        row("COR error at the start (m)", mean_of("rig", "cor_start_error_m"), 3),
    ]
    paper = [
        ["Image"] + [f"{v:.2f}" for v in PAPER_TABLE_5_2["image"]],
        ["Depth"] + [f"{v:.2f}" for v in PAPER_TABLE_5_2["depth"]],
    ]
    lines = [
        "# Ablation: the DL prior and the COR step (thesis Table 5.2)",
        "",
        _intro(
            "",
            scenes,
            seeds,
            quick,
            "Unconstrained protocol: narrow-wide, views "
            f"{size[0]}x{size[1]} px, largest blur {blur:.1f} px on the narrow lens, exposure "
            "overlap 10-100 % and COR in a +-30 cm cube drawn per seed. 'W/ prior' is "
            f"`MdfStep(prior={prior}_prior)`; 'W/ COR' runs `CorStep()`, 'W/o COR' keeps the "
            "COR at the optical centre. "
            f"Metrics after cropping {BORDER} px from every side; 'aligned' after the best "
            "translation, 'pose-aligned' after the best camera pose about the true COR with "
            "the true depth (a blind estimate is defined up to a global pose).",
        ),
        "",
        markdown_table(header, table),
        markdown_table(["More"] + header[1:], extra),
        _timing(seconds, wall),
        "",
        "The thesis' Table 5.2 (five Middlebury examples, Köhler trajectories), for reference:",
        "",
        markdown_table(
            ["PSNR (dB)"] + [_ABLATION_TITLES[n] for n in list(ABLATION_VARIANTS)[:5]], paper
        ),
    ]
    return "\n".join(lines)
