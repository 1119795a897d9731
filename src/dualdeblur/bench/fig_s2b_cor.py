"""Fig. S2(b): deblurring PSNR against the error of the centre of rotation (COR)."""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Callable, Sequence

import numpy as np

from ..camera import LENSES
from ..io import output_folder
from ..metrics import psnr
from ..pipeline import deblur
from ..report import finish_figure, pyplot
from ._output import nanmean, write_csv
from .harness import nonblind_deblur
from .spec import BORDER, Experiment, elapsed, figure_outputs, floats, progress_fn, write_run

__all__ = ["AXES", "COR_OFFSETS_CM", "cor_sensitivity"]

#: Default COR offsets (cm) of :func:`cor_sensitivity` (the thesis plots -20..50 cm).
COR_OFFSETS_CM = (-30.0, -20.0, -10.0, -5.0, 0.0, 5.0, 10.0, 20.0, 30.0)
#: Axes of the COR displacement (wide frame) and their coordinate index.
AXES = {"x": 0, "y": 1, "z": 2}


def cor_sensitivity(
    out_dir,
    *,
    scenes: Sequence[str] | None = None,
    config: str = "narrow-wide",
    seed: int = 0,
    size: tuple[int, int] | None = None,
    quick: bool = False,
    offsets_cm: Sequence[float] | None = None,
    axis: str = "z",
    blind: bool = False,
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Fig. S2(b): deblurring PSNR of both lenses against the error of the COR.

    The captures are blurred about the true COR; each lens is then deblurred
    **non-blind**, with the true MDF and depth but the COR displaced by
    ``offset`` along ``axis`` (and once with the COR at the optical centre,
    the normal-camera assumption). With ``blind=True`` DL-BMD also runs with
    its COR step off and the COR fixed at each displaced value.

    Parameters
    ----------
    out_dir : str or Path
        Folder to create (must not exist, or be empty).
    scenes : sequence of str, optional
        Default the first bundled scene; the plot averages over scenes.
    config : str
        Configuration of :data:`dualdeblur.synth.CONFIGS`.
    seed : int
        Capture seed.
    size : (width, height), pixels, optional
        Default :data:`dualdeblur.bench.spec.DEFAULT_SIZE`
        (:data:`~dualdeblur.bench.spec.QUICK_SIZE` with ``quick``).
    quick : bool
        Three offsets, tiny images,
        :data:`~dualdeblur.bench.spec.QUICK_NONBLIND_MAX_ITER` iterations per penalty
        (also in the other figure experiments' quick modes).
    offsets_cm : sequence of float, optional
        COR displacements in centimetres; default :data:`COR_OFFSETS_CM`.
    axis : {"x", "y", "z"}
        Direction of the displacement (wide frame); ``"z"`` (front-back)
        matters most for pan and tilt.
    blind : bool
        Also run DL-BMD (COR step off, COR fixed at the displaced value).
    progress : callable(str), optional

    Returns
    -------
    dict with ``csv``, ``figure`` and ``rows``
        CSV columns ``scene, mode, case, offset_cm, lens, metric, value``;
        ``mode`` is ``non-blind`` or ``blind``, ``case`` ``displaced`` or
        ``optical-centre`` (whose ``offset_cm`` is its distance to the true COR).
    """
    exp = Experiment.of(scenes, config, seed, size, quick)
    if axis not in AXES:
        raise ValueError(f"axis must be 'x', 'y' or 'z', got {axis!r}")
    if offsets_cm is None:
        offsets_cm = (-20.0, 0.0, 20.0) if quick else COR_OFFSETS_CM
    offsets = floats(offsets_cm, "offsets_cm", -100.0, 100.0)
    say = progress_fn(progress)
    unit = np.zeros(3)
    unit[AXES[axis]] = 1.0
    rows = []
    t0 = time.perf_counter()
    with output_folder(out_dir) as tmp:
        for sc in exp.scenes:
            cap = exp.capture(sc)
            true_cor = cap.truth.cor
            cases = [("displaced", off, true_cor + unit * off / 100.0) for off in offsets]
            cases.append(("optical-centre", 100.0 * float(np.linalg.norm(true_cor)), np.zeros(3)))
            for case, off, cor in cases:
                t = time.perf_counter()
                for k in LENSES:
                    x = nonblind_deblur(cap, k, cor=cor, max_iter=exp.nonblind_max_iter)
                    v = psnr(x, getattr(cap.truth, k), border=BORDER)
                    rows.append((sc, "non-blind", case, off, k, "psnr", v))
                say(
                    f"{sc} non-blind COR {case} {off:+.1f} cm: {time.perf_counter() - t:.1f} s "
                    + elapsed(t0)
                )
                if blind:
                    t = time.perf_counter()
                    # DL-BMD's default steps (no COR step): the COR stays where it is held
                    est = deblur(
                        cap.narrow, cap.wide, cap.rig.with_cor(cor), settings=exp.settings()
                    )
                    for k in LENSES:
                        v = psnr(getattr(est, k), getattr(cap.truth, k), border=BORDER)
                        rows.append((sc, "blind", case, off, k, "psnr", v))
                    say(
                        f"{sc} blind COR {case} {off:+.1f} cm: {time.perf_counter() - t:.1f} s "
                        + elapsed(t0)
                    )
        cols = ("scene", "mode", "case", "offset_cm", "lens", "metric", "value")
        write_csv(tmp / "cor_sensitivity.csv", cols, rows)
        plt = pyplot()
        fig, ax = plt.subplots(figsize=(6.4, 4.2))
        modes = ["non-blind"] + (["blind"] if blind else [])
        for mode in modes:
            for k, colour in zip(LENSES, ("C0", "C1"), strict=True):
                pts = defaultdict(list)
                centre = []
                for r in rows:
                    if r[1] == mode and r[4] == k:
                        (pts[r[3]] if r[2] == "displaced" else centre).append(r[6])
                xs = sorted(pts)
                style = "-o" if mode == "non-blind" else "--s"
                ax.plot(
                    xs, [nanmean(pts[x]) for x in xs], style, color=colour, label=f"{k} ({mode})"
                )
                if mode == "non-blind":
                    ax.axhline(
                        nanmean(centre),
                        color=colour,
                        ls=":",
                        lw=1,
                        label=f"{k}: COR at optical centre",
                    )
        ax.set_xlabel(f"COR displacement along {axis} (cm)")
        ax.set_ylabel("PSNR (dB)")
        ax.set_title(
            f"Fig. S2(b): COR sensitivity, {exp.config}, {exp.size[0]}x{exp.size[1]}\n"
            "non-blind: true MDF and depth, displaced COR"
            + (" (+ blind DL-BMD)" if blind else ""),
            fontsize=9,
        )
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
        finish_figure(fig, tmp / "cor_sensitivity.png")
        write_run(
            tmp,
            "cor",
            {**exp.record(), "axis": axis, "offsets_cm": offsets, "blind": blind},
            time.perf_counter() - t0,
        )
    return figure_outputs(out_dir, "cor_sensitivity", rows)
