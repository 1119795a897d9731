"""The set-up every experiment of :mod:`dualdeblur.bench` shares.

One place for what the tables and the figure experiments have in common: the
image sizes and the blur they get, the base DL-BMD settings, the checks of
their arguments (scenes, configurations, seeds, sizes, value lists), the
simulated captures, the progress callback and the outputs (``run.json``, the
files a figure experiment returns).
:class:`Experiment` bundles the arguments of a figure experiment (scenes,
configuration, seed, size, quick mode), checked once.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ..data import SCENES, load_scene
from ..pipeline import Settings
from ..synth import CONFIGS, DEFAULT_BLUR_PX, Capture, simulate
from ._output import write_json

__all__ = [
    "BORDER",
    "DEFAULT_SIZE",
    "GRID_MARGIN",
    "MIN_SIDE",
    "ORACLE_MAX_ITER",
    "QUICK_GRID_MARGIN",
    "QUICK_NONBLIND_MAX_ITER",
    "QUICK_SIZE",
    "REFERENCE_WIDTH",
    "Experiment",
    "bench_settings",
    "blur_for_size",
    "check_config",
    "check_configs",
    "check_names",
    "check_scenes",
    "check_seed",
    "check_seeds",
    "check_size",
    "default_size",
    "elapsed",
    "figure_outputs",
    "floats",
    "make_capture",
    "progress_fn",
    "write_run",
]

#: Pixels cropped from every side before any metric: the blur model replicates
#: the image border, which is not part of the scene.
BORDER = 8
#: Smallest image side: VIF's 4-scale pyramid needs 72 px after the border crop.
MIN_SIDE = 72 + 2 * BORDER
#: Default image size (width, height) of both views for the full benchmarks:
#: the demo's, with the 15 px blur of ``dualdeblur synth``, so that the figures
#: are measured at a size users deblur (the 192 x 128 thumbnails of earlier
#: figures: ``--size 192x128``). The run times: docs/benchmarks.md.
DEFAULT_SIZE = (370, 250)
#: Image size of the ``quick`` mode (tests, smoke runs).
QUICK_SIZE = (128, 96)
#: View width (pixels) at which :data:`dualdeblur.synth.DEFAULT_BLUR_PX` is the
#: blur: the default size of ``dualdeblur synth`` (half the 741 x 500 source).
REFERENCE_WIDTH = 370
#: The pose grid of the blind methods covers this many times the simulated blur
#: (the pipeline's own defaults: 30 px grid for 15 px blur).
GRID_MARGIN = 2.0
#: The same in the quick mode (smaller grid, faster).
QUICK_GRID_MARGIN = 1.5
#: Most iterations per penalty of the oracle's non-blind deblurring (the final
#: step's default ``inner_iter``; it stops earlier when the image settles).
ORACLE_MAX_ITER = 10
#: The same for the non-blind runs of the figure experiments in their quick mode.
QUICK_NONBLIND_MAX_ITER = 4


# ----------------------------------------------------------------------- settings
def blur_for_size(size: tuple[int, int]) -> float:
    """Largest blur (pixels, narrow lens) of a view of ``size``.

    The blur of ``dualdeblur synth`` (:data:`dualdeblur.synth.DEFAULT_BLUR_PX`
    at its default 370-px-wide views) scaled to the view width: the same hand
    shake seen by a sensor with fewer pixels.

    Parameters
    ----------
    size : (width, height), pixels

    Returns
    -------
    float, pixels
    """
    return DEFAULT_BLUR_PX * size[0] / REFERENCE_WIDTH


def bench_settings(blur_px: float, *, quick: bool = False, seed: int = 0) -> Settings:
    """Base DL-BMD settings of the benchmarks.

    Parameters
    ----------
    blur_px : float, pixels
        Simulated blur on the narrow lens; the pose grid covers
        ``GRID_MARGIN * blur_px`` (at least 2 px).
    quick : bool
        Two scales a factor 2 apart, one iteration each (the last in RGB),
        five ADMM iterations per latent step and a pose grid of
        ``QUICK_GRID_MARGIN * blur_px``: for tests and smoke runs only.
    seed : int
        Seed of the pipeline's pixel subsampling.

    Returns
    -------
    Settings
        The paper's defaults (5 scales x 6 iterations, ...) unless ``quick``.
    """
    max_blur = max(2.0, (QUICK_GRID_MARGIN if quick else GRID_MARGIN) * float(blur_px))
    if quick:
        return Settings(
            n_scales=2,
            scale_factor=0.5,
            iterations=1,
            rgb_iterations=1,
            max_blur_px=max_blur,
            latent_max_iter=5,
            seed=seed,
        )
    return Settings(max_blur_px=max_blur, seed=seed)


# ----------------------------------------------------------------------- checks
def check_size(size) -> tuple[int, int]:
    """``(width, height)`` as ints, refusing sizes the metrics cannot score.

    Raises
    ------
    ValueError
        Not two integers, or a side below :data:`MIN_SIDE` pixels.
    """
    try:
        w, h = (int(v) for v in size)
    except (TypeError, ValueError):
        raise ValueError(f"size must be (width, height) in pixels, got {size!r}") from None
    if min(w, h) < MIN_SIDE:
        raise ValueError(
            f"size {w}x{h} is too small: the metrics need at least {MIN_SIDE} px on each side "
            f"(VIF after a {BORDER} px border); use e.g. --size {QUICK_SIZE[0]}x{QUICK_SIZE[1]}"
        )
    return w, h


def default_size(size, quick: bool) -> tuple[int, int]:
    """The checked image size (:func:`check_size`), or the default for ``None``.

    Parameters
    ----------
    size : (width, height), pixels, or None
        ``None``: :data:`DEFAULT_SIZE`, or :data:`QUICK_SIZE` with ``quick``.
    quick : bool

    Returns
    -------
    (width, height) : tuple of int, pixels
    """
    return check_size((QUICK_SIZE if quick else DEFAULT_SIZE) if size is None else size)


def check_names(names, known, what: str) -> tuple[str, ...]:
    """Names (one, or a sequence) as a tuple, refusing none or one not in ``known``.

    Parameters
    ----------
    names : str or sequence of str
    known : collection of str
        The names there are, in the order the message lists them.
    what : str
        What a name is (``"scene"``, ``"method"``), for the message.

    Returns
    -------
    tuple of str
        ``names`` in their order.

    Raises
    ------
    ValueError
        No name, or one not in ``known`` (the message lists ``known``).
    """
    if isinstance(names, str):
        names = [names]
    out = tuple(names)
    if not out:
        raise ValueError(f"no {what} given; choose from {', '.join(known)}")
    for n in out:
        if n not in known:
            raise ValueError(f"unknown {what} {n!r}; expected one of {', '.join(known)}")
    return out


def check_scenes(scenes) -> tuple[str, ...]:
    """Scene names as a tuple, refusing unknown or no scenes."""
    return check_names(scenes, SCENES, "scene")


def _is_seed(seed) -> bool:
    return not isinstance(seed, bool) and isinstance(seed, (int, np.integer)) and seed >= 0


def check_seed(seed) -> int:
    """One capture seed: a non-negative int."""
    if not _is_seed(seed):
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    return int(seed)


def check_seeds(seeds) -> tuple[int, ...]:
    """Seeds as a tuple of non-negative ints."""
    if isinstance(seeds, (int, np.integer)):
        seeds = [seeds]
    out = []
    for s in seeds:
        if not _is_seed(s):
            raise ValueError(f"seeds must be non-negative integers, got {s!r}")
        out.append(int(s))
    if not out:
        raise ValueError("no seed given; give at least one seed, e.g. 0")
    return tuple(out)


def check_config(config) -> str:
    """One configuration of :data:`dualdeblur.synth.CONFIGS`."""
    if config not in CONFIGS:
        raise ValueError(f"unknown configuration {config!r}; expected one of {', '.join(CONFIGS)}")
    return config


def check_configs(configs) -> tuple[str, ...]:
    """Configurations of :data:`dualdeblur.synth.CONFIGS` as a tuple (may be empty)."""
    if isinstance(configs, str):
        configs = [configs]
    return tuple(check_config(c) for c in configs)


def floats(values: Iterable, name: str, lo=-math.inf, hi=math.inf) -> tuple[float, ...]:
    """A non-empty tuple of floats in ``[lo, hi]`` (no NaN); ``name`` for the message."""
    out = tuple(float(v) for v in values)
    if not out:
        raise ValueError(f"{name} must hold at least one value")
    for v in out:
        if math.isnan(v) or not lo <= v <= hi:
            raise ValueError(f"{name} must lie in [{lo:g}, {hi:g}], got {v!r}")
    return out


def progress_fn(progress: Callable[[str], None] | None) -> Callable[[str], None]:
    """``progress``, or a callback that prints nothing."""
    return progress or (lambda msg: None)


def elapsed(t0: float) -> str:
    """``"(elapsed N s)"``: the whole seconds since ``t0``, a :func:`time.perf_counter` value."""
    return f"(elapsed {time.perf_counter() - t0:.0f} s)"


# ----------------------------------------------------------------------- captures
def make_capture(
    scene,
    *,
    config: str = "narrow-wide",
    protocol: str = "standard",
    seed: int = 0,
    size: tuple[int, int] = DEFAULT_SIZE,
    blur_px: float | None = None,
    noise: float | None = None,
    enlarge: bool = False,
) -> Capture:
    """Simulate the capture of a bundled scene that every method then sees.

    Parameters
    ----------
    scene : dualdeblur.data.Scene
    config : {"narrow-narrow", "narrow-wide", "wide-wide"}
    protocol : {"standard", "unconstrained"}
        ``"unconstrained"`` draws the exposure overlap and COR from ``seed``.
    seed : int
        ``rng`` of :func:`dualdeblur.synth.simulate` as it is, so that
        ``dualdeblur synth --scene S --config C --seed N --size W H --blur-px B``
        makes the same capture.
    size : (width, height), pixels
    blur_px : float, optional
        Largest blur on the narrow lens, pixels; default :func:`blur_for_size`.
    noise : float, optional
        Noise standard deviation, grey levels of 255; default synth's.
    enlarge : bool
        For views larger than the bundled scenes allow (the simulator never
        upsamples): enlarge the scene first (bicubic, nearest for depth and
        mask) by the smallest whole factor that fits, as for the speed
        benchmarks' photo-sized captures (a realistic blur, no new detail).

    Returns
    -------
    Capture
    """
    kw = {} if noise is None else {"noise": float(noise)}
    for factor in range(1, 65 if enlarge else 2):
        try:
            image, depth, valid = _enlarged(scene, factor)
            return simulate(
                image,
                depth,
                config=config,
                blur_px=blur_for_size(size) if blur_px is None else float(blur_px),
                rng=int(seed),
                protocol=protocol,
                size=tuple(size),
                valid=valid,
                **kw,
            )
        except ValueError as err:
            if not enlarge or "upsample" not in str(err):
                raise
    raise ValueError(f"no enlargement up to 64x of the scene fits a {size[0]}x{size[1]} view")


def _enlarged(scene, factor: int):
    """``(image, depth, valid)`` of ``scene`` enlarged ``factor`` times."""
    if factor == 1:
        return scene.image, scene.depth, scene.valid
    image = cv2.resize(scene.image, None, fx=factor, fy=factor, interpolation=cv2.INTER_CUBIC)
    depth = cv2.resize(scene.depth, None, fx=factor, fy=factor, interpolation=cv2.INTER_NEAREST)
    valid = cv2.resize(
        scene.valid.astype(np.uint8), None, fx=factor, fy=factor, interpolation=cv2.INTER_NEAREST
    ).astype(bool)
    return np.clip(image, 0, 1).astype(np.float32), depth, valid


@dataclass(frozen=True)
class Experiment:
    """The checked arguments of one figure experiment.

    Attributes
    ----------
    scenes : tuple of str
        Bundled scenes (:data:`dualdeblur.data.SCENES`).
    config : str
        Configuration of :data:`dualdeblur.synth.CONFIGS`.
    seed : int
        Capture seed (trajectory, noise, protocol draws).
    size : (width, height), pixels
    quick : bool
        Smoke-test mode: tiny images, quick settings, fewer points.
    """

    scenes: tuple[str, ...]
    config: str
    seed: int
    size: tuple[int, int]
    quick: bool

    @classmethod
    def of(
        cls,
        scenes: Sequence[str] | None,
        config: str,
        seed: int,
        size: tuple[int, int] | None,
        quick: bool,
        *,
        default_scenes: Sequence[str] = SCENES[:1],
    ) -> Experiment:
        """Check the arguments; ``None`` scenes / size take the defaults.

        The default size is :data:`DEFAULT_SIZE` (:data:`QUICK_SIZE` with
        ``quick``); the default scenes ``default_scenes`` (the first bundled
        scene).
        """
        return cls(
            scenes=check_scenes(tuple(default_scenes) if scenes is None else scenes),
            config=check_config(config),
            seed=check_seed(seed),
            size=default_size(size, quick),
            quick=bool(quick),
        )

    @property
    def blur_px(self) -> float:
        """Largest blur on the narrow lens, pixels (:func:`blur_for_size`)."""
        return blur_for_size(self.size)

    @property
    def nonblind_max_iter(self) -> int:
        """Most iterations per penalty of the non-blind runs (fewer in the quick mode)."""
        return QUICK_NONBLIND_MAX_ITER if self.quick else ORACLE_MAX_ITER

    def settings(self) -> Settings:
        """The base DL-BMD settings (:func:`bench_settings`) of the experiment."""
        return bench_settings(self.blur_px, quick=self.quick, seed=self.seed)

    def capture(self, scene: str, **kwargs) -> Capture:
        """The capture of bundled scene ``scene`` (:func:`make_capture`; ``kwargs`` passed on)."""
        return make_capture(
            load_scene(scene), config=self.config, seed=self.seed, size=self.size, **kwargs
        )

    def record(self) -> dict:
        """The arguments as ``run.json`` lists them."""
        return {
            "scenes": self.scenes,
            "config": self.config,
            "seed": self.seed,
            "size": self.size,
            "quick": self.quick,
        }


# ----------------------------------------------------------------------- outputs
def write_run(folder, command: str, fields: dict, wall_s: float) -> Path:
    """Write ``run.json``: ``{"command": command, **fields, "wall_s": wall_s}`` (seconds)."""
    return write_json(Path(folder) / "run.json", {"command": command, **fields, "wall_s": wall_s})


def figure_outputs(out_dir, stem: str, rows: list) -> dict:
    """What a figure experiment returns: the paths of its CSV file and figure, and its rows.

    Parameters
    ----------
    out_dir : str or Path
        The experiment's output folder.
    stem : str
        Name of both files without the ending.
    rows : list of tuple
        The rows of the CSV file.

    Returns
    -------
    dict
        ``csv`` (``out_dir/<stem>.csv``), ``figure`` (``out_dir/<stem>.png``), ``rows``.
    """
    out = Path(out_dir)
    return {"csv": out / f"{stem}.csv", "figure": out / f"{stem}.png", "rows": rows}
