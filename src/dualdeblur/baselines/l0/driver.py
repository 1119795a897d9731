"""The coarse-to-fine blind driver of the L0 baseline (Pan 2014 Alg. 1, ``blind_deconv.m``).

:func:`l0_blind_deblur` alternates the latent step
(:func:`~dualdeblur.baselines.l0.deconvolution.l0_periodic`) and the kernel
step (:func:`~dualdeblur.baselines.l0.kernel.estimate_kernel`) on a pyramid of
the grey image, then deconvolves the full-size input with
:func:`~dualdeblur.baselines.l0.deconvolution.final_deconvolve`.
:func:`kernel_similarity` scores an estimated kernel against the truth.
Conventions: see :mod:`dualdeblur.baselines.l0`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy import signal

from ...colour import grey
from ...io import check_positive_number
from .deconvolution import (
    BETA_MAX,
    KAPPA,
    LAMBDA_GRAD,
    LAMBDA_L0_FINAL,
    LAMBDA_TV,
    WEIGHT_RING,
    final_deconvolve,
    l0_periodic,
)
from .kernel import (
    GAMMA,
    KERNEL_THRESHOLD,
    MIN_COMPONENT_MASS,
    center_kernel,
    estimate_kernel,
    initial_kernel,
    prune_kernel,
    resize_kernel,
)
from .primitives import (
    check_fraction,
    check_image,
    check_kernel_size,
    downsample,
    pad_periodic,
)

__all__ = [
    "COARSEST_KERNEL_PX",
    "ITERATIONS_PER_SCALE",
    "LAMBDA_DECAY",
    "LAMBDA_FLOOR",
    "SCALE_FACTOR",
    "L0Result",
    "kernel_similarity",
    "l0_blind_deblur",
]

#: Per-iteration decay of the L0 weights (Pan 2014 Alg. 3: ``lambda <- lambda / 1.1``).
LAMBDA_DECAY = 1.0 / 1.1
#: Floor of the decayed L0 weights (Pan 2014 Alg. 3: ``max(lambda / 1.1, 1e-4)``).
LAMBDA_FLOOR = 1e-4
#: Alternations of latent and kernel step per scale (Pan 2014 Alg. 1; demo ``xk_iter = 5``).
ITERATIONS_PER_SCALE = 5
#: Image ratio between neighbouring scales (``blind_deconv.m``: ``ret = sqrt(0.5)``).
SCALE_FACTOR = math.sqrt(0.5)
#: Kernel size (px) the coarsest scale is chosen for (``blind_deconv.m``: 5).
COARSEST_KERNEL_PX = 5


@dataclass
class L0Result:
    """Result of :func:`l0_blind_deblur`.

    Attributes
    ----------
    image : (H, W) or (H, W, 3) float32 ndarray in [0, 1]
        Deblurred image, same shape as the input.
    kernel : (k, k) float64 ndarray
        Estimated blur kernel, non-negative, sum 1, centred (see the
        Conventions of :mod:`dualdeblur.baselines.l0`).
    timings : dict of str to float, seconds
        ``"pad"`` (periodic padding), ``"latent"`` (L0 latent steps),
        ``"kernel"`` (kernel steps), ``"final"`` (final deconvolution),
        ``"total"``.
    history : list of dict
        One record per alternation: ``scale`` (1 = full size), ``iteration``,
        ``kernel_size``, ``image_size`` ``(W, H)``, ``lambda_grad``.
    """

    image: np.ndarray
    kernel: np.ndarray
    timings: dict = field(default_factory=dict)
    history: list = field(default_factory=list)


def _scale_plan(kernel_size: int, scale_factor: float) -> list[tuple[float, int]]:
    """``(ratio, kernel size)`` from coarsest to full size (``blind_deconv.m``)."""
    n = max(math.floor(math.log(COARSEST_KERNEL_PX / kernel_size) / math.log(scale_factor)), 0)
    plan = []
    for s in range(n, -1, -1):
        ratio = scale_factor**s
        ks = math.ceil(kernel_size * ratio)
        plan.append((ratio, ks + (ks % 2 == 0)))
    return plan


def l0_blind_deblur(
    image,
    kernel_size: int,
    *,
    lambda_grad: float = LAMBDA_GRAD,
    lambda_pixel: float = 0.0,
    lambda_decay: float = LAMBDA_DECAY,
    lambda_floor: float = LAMBDA_FLOOR,
    gamma: float = GAMMA,
    iterations: int = ITERATIONS_PER_SCALE,
    scale_factor: float = SCALE_FACTOR,
    kernel_threshold: float = KERNEL_THRESHOLD,
    min_component_mass: float = MIN_COMPONENT_MASS,
    kernel_solver: str = "fft",
    lambda_tv: float = LAMBDA_TV,
    lambda_l0: float = LAMBDA_L0_FINAL,
    weight_ring: float = WEIGHT_RING,
    progress: Callable[[str], None] | None = None,
) -> L0Result:
    """Blind deblurring with one blur kernel for the whole image (Pan et al. 2014).

    Parameters
    ----------
    image : (H, W) or (H, W, 3) float ndarray in [0, 1]
        The blurred photo.
    kernel_size : int
        Side of the kernel window at full size, pixels; odd, >= 3 and smaller
        than the image. Choose it a little larger than the blur's extent.
    lambda_grad : float
        Starting weight of ``||grad x||_0`` in the latent step (Pan 2014: 4e-3).
    lambda_pixel : float
        Starting weight of ``||x||_0``; 0 (natural images) or
        :data:`~dualdeblur.baselines.l0.deconvolution.LAMBDA_PIXEL_TEXT` for
        text. Much slower when > 0 (nested loops).
    lambda_decay, lambda_floor : float
        After each alternation ``lambda <- max(lambda * lambda_decay, lambda_floor)``.
    gamma : float
        Tikhonov weight of the kernel step.
    iterations : int
        Alternations per scale.
    scale_factor : float
        Image ratio between neighbouring scales, in (0, 1).
    kernel_threshold, min_component_mass : float
        Kernel clean-up of :func:`estimate_kernel` (every iteration, and the
        threshold once more on the final kernel).
    kernel_solver : {"fft", "cg"}
        Kernel step solver, see :func:`estimate_kernel`.
    lambda_tv, lambda_l0, weight_ring : float
        Final step, :func:`final_deconvolve`.
    progress : callable(str), optional
        Called with one line per alternation.

    Returns
    -------
    L0Result
        ``image`` float32 in [0, 1], same shape as ``image``; ``kernel``
        ``(kernel_size, kernel_size)``; ``timings`` in seconds; ``history``.

    Raises
    ------
    TypeError
        Non-float image, non-integer ``kernel_size`` or ``iterations``.
    ValueError
        Bad shape, NaN/inf or values outside [0, 1], even/small/too large
        ``kernel_size``, non-positive weights, ``scale_factor`` outside (0, 1),
        ``kernel_threshold`` or ``min_component_mass`` outside [0, 1), an
        unknown ``kernel_solver``.

    Notes
    -----
    See :mod:`dualdeblur.baselines.l0` for the steps and ``docs/baselines.md``
    for what differs from the paper. The kernel is estimated on the grey
    image, the channel mean of :func:`dualdeblur.colour.grey` (the authors'
    code uses MATLAB's ``rgb2gray``, ``0.2989 R + 0.5870 G + 0.1140 B``); a
    grey input is used as it is, in float64. The final deconvolution is on the
    full-size input (RGB: see :func:`final_deconvolve`).
    """
    t_total = time.perf_counter()
    img = check_image(image)
    ks_full = check_kernel_size(kernel_size, img.shape)
    lam_g = check_positive_number(lambda_grad, "lambda_grad")
    lam_p = check_positive_number(lambda_pixel, "lambda_pixel", allow_zero=True)
    decay = check_positive_number(lambda_decay, "lambda_decay")
    floor = check_positive_number(lambda_floor, "lambda_floor", allow_zero=True)
    gamma = check_positive_number(gamma, "gamma")
    if isinstance(iterations, bool) or not isinstance(iterations, int | np.integer):
        raise TypeError(f"iterations must be an int, got {type(iterations).__name__}")
    if iterations < 1:
        raise ValueError(f"iterations must be >= 1, got {iterations}")
    kernel_threshold = check_fraction(kernel_threshold, "kernel_threshold")
    min_component_mass = check_fraction(min_component_mass, "min_component_mass")
    if kernel_solver not in ("fft", "cg"):
        raise ValueError(f"kernel_solver must be 'fft' or 'cg', got {kernel_solver!r}")
    if not 0 < float(scale_factor) < 1:
        raise ValueError(f"scale_factor must be in (0, 1), got {scale_factor!r}")
    say = progress or (lambda msg: None)
    timings = {"pad": 0.0, "latent": 0.0, "kernel": 0.0, "final": 0.0}
    history = []

    # a float64 grey input stays as it is (grey() would round it to float32)
    grey_full = img if img.ndim == 2 else grey(img).astype(np.float64)
    plan = _scale_plan(ks_full, float(scale_factor))
    kernel = initial_kernel(plan[0][1])
    for si, (ratio, ks) in enumerate(plan):
        scale_index = len(plan) - si
        if si:
            kernel = resize_kernel(kernel, plan[si][0] / plan[si - 1][0], ks)
        y = downsample(grey_full, ratio)
        ks = min(ks, min(y.shape) - 1 - (min(y.shape) % 2))  # tiny images: keep k < side
        if kernel.shape[0] != ks:
            kernel = resize_kernel(kernel, 1.0, ks)
        t = time.perf_counter()
        y_pad, y_f = pad_periodic(y, ks)
        timings["pad"] += time.perf_counter() - t
        for it in range(1, iterations + 1):
            t = time.perf_counter()
            x = l0_periodic(y_pad, y_f, kernel, lam_g, lam_p, BETA_MAX, KAPPA)
            timings["latent"] += time.perf_counter() - t
            t = time.perf_counter()
            kernel = estimate_kernel(
                x[: y.shape[0], : y.shape[1], 0],
                y,
                ks,
                gamma=gamma,
                threshold=kernel_threshold,
                min_component_mass=min_component_mass,
                solver=kernel_solver,
            )
            timings["kernel"] += time.perf_counter() - t
            history.append(
                {
                    "scale": scale_index,
                    "iteration": it,
                    "kernel_size": ks,
                    "image_size": (y.shape[1], y.shape[0]),
                    "lambda_grad": lam_g,
                }
            )
            say(
                f"scale {scale_index}/{len(plan)} ({y.shape[1]}x{y.shape[0]}, kernel {ks} px) "
                f"iteration {it}/{iterations}: lambda_grad {lam_g:.2e}"
            )
            lam_g = max(lam_g * decay, floor)
            if lam_p > 0:
                lam_p = max(lam_p * decay, floor)
        kernel = center_kernel(kernel)

    kernel = prune_kernel(kernel, kernel_threshold, 0.0)
    t = time.perf_counter()
    out = final_deconvolve(
        img, kernel, lambda_tv=lambda_tv, lambda_l0=lambda_l0, weight_ring=weight_ring
    )
    timings["final"] = time.perf_counter() - t
    timings["total"] = time.perf_counter() - t_total
    return L0Result(image=out, kernel=kernel, timings=timings, history=history)


def kernel_similarity(estimate, reference) -> float:
    """Kernel similarity: the largest normalised cross-correlation over all shifts.

    Parameters
    ----------
    estimate, reference : 2-D float ndarray
        Kernels (any sizes).

    Returns
    -------
    float in [-1, 1]; 1 for equal kernels up to a shift and a positive factor.

    Raises
    ------
    ValueError
        A kernel that is not 2-D or is all zero.

    Notes
    -----
    ``max_s sum_p a(p) b(p + s) / (||a|| ||b||)`` (Hu & Yang, "Good regions to
    deblur", ECCV 2012), no mean removed.
    """
    a = np.asarray(estimate, np.float64)
    b = np.asarray(reference, np.float64)
    if a.ndim != 2 or b.ndim != 2:
        raise ValueError(f"kernels must be 2-D, got shapes {a.shape} and {b.shape}")
    na, nb = np.linalg.norm(a), np.linalg.norm(b)
    if na == 0 or nb == 0:
        raise ValueError("kernel_similarity of an all-zero kernel is undefined")
    return float(signal.correlate(a, b, mode="full").max() / (na * nb))
