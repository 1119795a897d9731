"""Tests of the uniform-kernel L0 baseline (dualdeblur.baselines.l0).

Thresholds are margins below figures measured on these exact problems
(docs/baselines.md, "Test problems"); they are not tuned to let a weaker
method pass.
"""

import cv2
import numpy as np
import pytest
from scipy.signal import fftconvolve
from skimage import data

import dualdeblur.baselines
import dualdeblur.baselines.l0
from dualdeblur.baselines import L0Result, kernel_similarity, l0_blind_deblur
from dualdeblur.baselines.l0 import (
    center_kernel,
    estimate_kernel,
    final_deconvolve,
    l0_deconvolve,
    tv_l1_deconvolve,
    wrap_boundary,
)
from dualdeblur.baselines.l0.primitives import fast_shape, pad_periodic
from dualdeblur.colour import grey
from dualdeblur.metrics import psnr

BORDER = 8


def blur(sharp, kernel):
    """Convolution with reflected borders (not the methods' periodic model)."""
    r = kernel.shape[0] // 2
    if sharp.ndim == 3:
        return np.stack([blur(sharp[..., c], kernel) for c in range(3)], axis=-1)
    return fftconvolve(np.pad(sharp, r, mode="reflect"), kernel, mode="valid")


def l_kernel():
    """9x9 L-shaped motion kernel (6 px right, then 6 px down), centroid-centred."""
    k = np.zeros((9, 9))
    k[2, 1:7] = 1.0
    k[2:8, 6] = 1.0
    return center_kernel(k / k.sum())


def arc_kernel():
    """9x9 curved camera-shake-like path ``y = 6 t^2, x = 6 t``, bilinear splat, centred."""
    t = np.linspace(0.0, 1.0, 400)
    ys, xs = 1 + 6 * t**2, 1 + 6 * t
    k = np.zeros((9, 9))
    y0, x0 = np.floor(ys).astype(int), np.floor(xs).astype(int)
    for dy in (0, 1):
        for dx in (0, 1):
            w = np.abs(1 - dy - (ys - y0)) * np.abs(1 - dx - (xs - x0))
            np.add.at(k, (y0 + dy, x0 + dx), w)
    return center_kernel(k / k.sum())


@pytest.fixture(scope="module")
def sharp():
    """Cameraman at 128x96 (W x H; asymmetric so a swapped axis shows)."""
    img = data.camera().astype(np.float64) / 255.0
    return cv2.resize(img, (128, 96), interpolation=cv2.INTER_AREA)


def blurred_of(sharp, kernel, noise=0.005, seed=0):
    n = np.random.default_rng(seed).normal(0.0, noise, sharp.shape)
    return np.clip(blur(sharp, kernel) + n, 0.0, 1.0)


def aligned_gain(estimate, blurred, sharp, reach=2):
    """PSNR gain over the blurred input, estimate shifted by the best whole-pixel offset.

    A blind method finds the kernel only up to a shift (here: centroid rounding).
    """
    base = psnr(blurred, sharp, border=BORDER)
    best = max(
        psnr(np.roll(estimate, (dy, dx), axis=(0, 1)), sharp, border=BORDER)
        for dy in range(-reach, reach + 1)
        for dx in range(-reach, reach + 1)
    )
    return best - base


# ----------------------------------------------------------------------------- kernel step
@pytest.mark.parametrize("solver", ["fft", "cg"])
def test_kernel_step_recovers_known_kernel(sharp, solver):
    k = l_kernel()
    est = estimate_kernel(sharp, blurred_of(sharp, k), 9, solver=solver)
    assert est.shape == (9, 9)
    assert est.min() >= 0 and est.sum() == pytest.approx(1.0)
    # measured 0.9995 (fft and cg); the 180-degree-rotated kernel (correlation instead of
    # convolution) scores 0.55, so this also pins the convolution convention
    assert kernel_similarity(est, k) > 0.98
    assert kernel_similarity(est, k[::-1, ::-1]) < 0.7


def test_kernel_step_prunes_to_window_and_sum_one(rng):
    latent = rng.random((40, 56))
    est = estimate_kernel(latent, latent, 7)  # no blur: a delta
    assert est.shape == (7, 7)
    assert est[3, 3] == pytest.approx(1.0, abs=1e-6)


# ----------------------------------------------------------------------------- latent step
def test_latent_step_with_known_kernel_improves_psnr(sharp):
    k = arc_kernel()
    y = blurred_of(sharp, k)
    base = psnr(y, sharp, border=BORDER)
    latent = np.clip(l0_deconvolve(y, k), 0, 1)
    final = final_deconvolve(y, k)
    assert latent.dtype == np.float32 and latent.shape == y.shape
    # measured +1.96 dB for the L0 latent (a piecewise-constant image: it is meant for
    # kernel estimation) and +6.64 dB for the final step (min over 10 noise seeds 1.89, 6.54)
    assert psnr(latent, sharp, border=BORDER) - base > 1.0
    assert psnr(final, sharp, border=BORDER) - base > 5.0


def test_latent_step_intensity_prior_on_text():
    img = np.full((48, 80), 255, np.uint8)
    cv2.putText(img, "L0", (8, 38), cv2.FONT_HERSHEY_SIMPLEX, 1.2, 0, 3)
    img = img / 255.0
    k = l_kernel()
    y = blurred_of(img, k)
    base = psnr(y, img, border=BORDER)
    x = np.clip(l0_deconvolve(y, k, lambda_pixel=4e-3), 0, 1)
    # measured +8.78 dB (+15.0 dB without the intensity term on this black-on-white text)
    assert psnr(x, img, border=BORDER) - base > 5.0


def test_latent_step_no_blur_keeps_piecewise_constant_image():
    img = np.full((48, 64), 0.2)
    img[10:30, 15:50] = 0.8
    img[30:40, 5:20] = 0.5
    delta = np.zeros((5, 5))
    delta[2, 2] = 1.0
    np.testing.assert_allclose(l0_deconvolve(img, delta), img, atol=1e-3)


def test_final_step_without_ringing_removal_is_tv(sharp):
    k = arc_kernel()
    y = blurred_of(sharp, k)
    tv = np.clip(tv_l1_deconvolve(y, k), 0, 1)
    np.testing.assert_allclose(final_deconvolve(y, k, weight_ring=0.0), tv, atol=1e-6)


def test_rgb_tv_step_is_per_channel(sharp):
    k = arc_kernel()
    y = blurred_of(sharp[:64, :80], k)
    rgb = np.stack([y, 1 - y, y**2], axis=-1)
    out = tv_l1_deconvolve(rgb, k)
    assert out.shape == rgb.shape and out.dtype == np.float32
    for c in range(3):
        np.testing.assert_allclose(out[:, :, c], tv_l1_deconvolve(rgb[:, :, c], k), atol=1e-5)


def test_rgb_l0_step_couples_channels(sharp):
    k = arc_kernel()
    y = blurred_of(sharp[:64, :80], k)
    rgb = np.repeat(y[:, :, None], 3, axis=2)
    out = l0_deconvolve(rgb, k)
    # one threshold on |grad|^2 summed over channels: equal channels stay equal, and
    # keep more gradients than the grey image alone (sum = 3 |grad|^2)
    np.testing.assert_array_equal(out[:, :, 0], out[:, :, 1])
    grey = l0_deconvolve(y, k)
    n_rgb = np.count_nonzero(np.abs(np.diff(out[:, :, 0], axis=1)) > 1e-3)
    assert n_rgb > np.count_nonzero(np.abs(np.diff(grey, axis=1)) > 1e-3)


# ----------------------------------------------------------------------------- blind pipeline
def test_blind_pipeline_improves_psnr(sharp):
    k = arc_kernel()
    y = blurred_of(sharp, k)
    seen = []
    res = l0_blind_deblur(y, 11, progress=seen.append)
    assert isinstance(res, L0Result)
    assert res.image.shape == y.shape and res.image.dtype == np.float32
    assert 0.0 <= res.image.min() and res.image.max() <= 1.0
    assert res.kernel.shape == (11, 11)
    assert res.kernel.min() >= 0 and res.kernel.sum() == pytest.approx(1.0)
    assert set(res.timings) == {"pad", "latent", "kernel", "final", "total"}
    assert len(res.history) == len(seen) == 3 * 5  # 11 px: scales with 7, 9, 11 px kernels
    assert [h["kernel_size"] for h in res.history[::5]] == [7, 9, 11]
    # measured: kernel similarity 0.908, aligned gain +2.51 dB (10 noise seeds: similarity
    # 0.86-0.94, aligned gain 2.5-4.4 dB); the final step with a delta kernel gains -0.12 dB
    assert kernel_similarity(res.kernel, k) > 0.8
    assert aligned_gain(res.image, y, sharp) > 1.5


def test_blind_pipeline_rgb_estimates_kernel_on_channel_mean(sharp):
    k = arc_kernel()
    rgb = np.stack([sharp, sharp**1.2, sharp**0.8], axis=-1)[:64, :80]
    y = np.clip(blur(rgb, k), 0, 1)
    res = l0_blind_deblur(y, 9, iterations=2)
    assert res.image.shape == (64, 80, 3) and res.image.dtype == np.float32
    # the kernel comes from the one grey conversion (channel mean), bit for bit
    np.testing.assert_array_equal(res.kernel, l0_blind_deblur(grey(y), 9, iterations=2).kernel)
    # measured: similarity 0.949, aligned gain +8.6 dB (5 noise seeds at 0.005: 0.947-0.952,
    # 8.3-8.7 dB)
    assert kernel_similarity(res.kernel, k) > 0.9
    assert aligned_gain(res.image, y, rgb) > 6.0


# ----------------------------------------------------------------------------- helpers
def test_wrap_boundary_is_smooth_and_periodic(rng):
    img = cv2.GaussianBlur(rng.random((48, 64)), (0, 0), 3)
    out = wrap_boundary(img, (60, 80))
    assert out.shape == (60, 80)
    np.testing.assert_array_equal(out[:48, :64], img)
    # harmonic fill: within the image's range, and no jump at the periodic seams
    assert img.min() - 1e-9 <= out.min() and out.max() <= img.max() + 1e-9
    jump_raw = max(np.abs(img[:, 0] - img[:, -1]).max(), np.abs(img[0] - img[-1]).max())
    jump = max(np.abs(np.diff(out, axis=1, append=out[:, :1])).max(),
               np.abs(np.diff(out, axis=0, append=out[:1])).max())  # fmt: skip
    assert jump < 0.5 * jump_raw
    rgb = wrap_boundary(np.stack([img, 1 - img, img], -1), (60, 80))
    np.testing.assert_allclose(rgb[..., 0], out)
    np.testing.assert_allclose(rgb[..., 1], 1 - out)


def test_pad_periodic_is_the_wrapped_image_and_its_spectrum(rng):
    img = rng.random((48, 64))
    y, y_f = pad_periodic(img, 7)
    assert y.shape == fast_shape(img.shape, 7) + (1,)
    np.testing.assert_array_equal(y[..., 0], wrap_boundary(img, y.shape[:2]))
    np.testing.assert_array_equal(y_f, np.fft.rfft2(y, axes=(0, 1)))
    rgb, _ = pad_periodic(np.stack([img, 1 - img, img], -1), 7)
    assert rgb.shape == y.shape[:2] + (3,)
    np.testing.assert_allclose(rgb[..., 1], 1 - y[..., 0])


def test_center_kernel_moves_centroid_to_centre():
    k = np.zeros((7, 7))
    k[0, 5] = 2.0
    k[1, 5] = 2.0
    out = center_kernel(k)
    # centroid (0.5, 5) -> shift by (round(2.5), -2) = (2, -2): zeros shifted in, sum 1
    expected = np.zeros((7, 7))
    expected[2:4, 3] = 0.5
    np.testing.assert_array_equal(out, expected)


def test_kernel_similarity_is_shift_invariant():
    k = np.pad(l_kernel(), 3)
    shifted = np.roll(k, (2, -3), axis=(0, 1))  # nothing wraps: 3 zero px on each side
    assert kernel_similarity(shifted, k) == pytest.approx(1.0)
    assert kernel_similarity(l_kernel(), k) == pytest.approx(1.0)
    assert kernel_similarity(k.T, k) < 0.9


def test_package_exports_one_api():
    package = dualdeblur.baselines.l0
    assert dualdeblur.baselines.l0_blind_deblur is package.l0_blind_deblur
    assert dualdeblur.baselines.__all__ == [
        "L0Result",
        "irls_deconvolve",
        "kernel_similarity",
        "l0_blind_deblur",
    ]
    assert [name for name in package.__all__ if not hasattr(package, name)] == []


# ----------------------------------------------------------------------------- errors
@pytest.fixture
def image():
    return np.full((32, 40), 0.5)


def test_rejects_integer_images(image):
    with pytest.raises(TypeError, match="float array in \\[0, 1\\], got dtype uint8"):
        l0_blind_deblur((image * 255).astype(np.uint8), 5)


@pytest.mark.parametrize("shape", [(32,), (32, 40, 4), (32, 40, 1), (2, 32, 40, 3)])
def test_rejects_bad_shapes(shape):
    with pytest.raises(ValueError, match=r"\(H, W\) grey or \(H, W, 3\) RGB, got shape"):
        l0_blind_deblur(np.full(shape, 0.5), 5)


def test_rejects_nan_and_range(image):
    bad = image.copy()
    bad[3, 4] = np.nan
    with pytest.raises(ValueError, match="NaN or infinite"):
        l0_blind_deblur(bad, 5)
    with pytest.raises(ValueError, match=r"values must be in \[0, 1\], got \[0.5, 1.5\]"):
        l0_blind_deblur(image + 1.0 * (np.arange(40) == 0), 5)
    with pytest.raises(ValueError, match=r"in \[0, 1\], got \[-0.1"):
        l0_blind_deblur(image - 0.6 * (np.arange(40) == 0), 5)


@pytest.mark.parametrize(
    ("size", "message"),
    [
        (4, "odd and >= 3, got 4"),
        (1, "odd and >= 3, got 1"),
        (-3, "odd and >= 3, got -3"),
        (33, "smaller than the image's shorter side \\(40x32 image\\)"),
    ],
)
def test_rejects_bad_kernel_size(image, size, message):
    with pytest.raises(ValueError, match=message):
        l0_blind_deblur(image, size)


@pytest.mark.parametrize("size", [5.0, "5", True])
def test_rejects_non_integer_kernel_size(image, size):
    with pytest.raises(TypeError, match="kernel_size must be an int"):
        l0_blind_deblur(image, size)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"lambda_grad": 0.0}, "lambda_grad must be finite and > 0"),
        ({"lambda_pixel": -1e-3}, "lambda_pixel must be finite and >= 0"),
        ({"gamma": float("nan")}, "gamma must be finite and > 0"),
        ({"iterations": 0}, "iterations must be >= 1, got 0"),
        ({"scale_factor": 1.0}, "scale_factor must be in \\(0, 1\\), got 1.0"),
        ({"kernel_solver": "lsqr"}, "kernel_solver must be 'fft' or 'cg', got 'lsqr'"),
        ({"kernel_threshold": 1.0}, "kernel_threshold must be in \\[0, 1\\), got 1.0"),
        ({"min_component_mass": -0.1}, "min_component_mass must be in \\[0, 1\\)"),
    ],
)
def test_rejects_bad_options(image, kwargs, message):
    with pytest.raises(ValueError, match=message):
        l0_blind_deblur(image, 5, **kwargs)


def test_rejects_non_integer_iterations(image):
    with pytest.raises(TypeError, match="iterations must be an int, got float"):
        l0_blind_deblur(image, 5, iterations=2.0)


def test_step_errors(image):
    with pytest.raises(ValueError, match="square \\(k, k\\) with k odd, got shape \\(4, 4\\)"):
        l0_deconvolve(image, np.ones((4, 4)) / 16)
    with pytest.raises(ValueError, match="kappa must be > 1"):
        l0_deconvolve(image, np.ones((3, 3)) / 9, kappa=1.0)
    with pytest.raises(ValueError, match="one shape, got \\(32, 40\\) and \\(32, 39\\)"):
        estimate_kernel(image, image[:, :-1], 5)
    with pytest.raises(ValueError, match="solver must be 'fft' or 'cg'"):
        estimate_kernel(image, image, 5, solver="x")
    with pytest.raises(ValueError, match="smaller than the image's"):
        wrap_boundary(image, (30, 40))
    with pytest.raises(ValueError, match="no positive entry"):
        center_kernel(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="all-zero kernel"):
        kernel_similarity(np.zeros((3, 3)), np.ones((3, 3)))
    with pytest.raises(ValueError, match="weight_ring must be finite and >= 0"):
        final_deconvolve(image, np.ones((3, 3)) / 9, weight_ring=-1)
    with pytest.raises(ValueError, match="lambda_tv must be a number, got 'big'"):
        tv_l1_deconvolve(image, np.ones((3, 3)) / 9, lambda_tv="big")
