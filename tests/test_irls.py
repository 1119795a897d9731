"""Tests of the uniform-blur IRLS reference (baselines/irls.py)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import fftconvolve
from test_natural import line_kernel, piecewise_smooth, psnr

from dualdeblur.baselines import irls_deconvolve
from dualdeblur.baselines.irls import (
    ValidConvolution,
    _derivatives,
    _derivatives_adjoint,
)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("channels", [None, 3])
def test_valid_convolution_dot_test(dtype, channels):
    rng = np.random.default_rng(7)
    op = ValidConvolution(rng.random((7, 5)), (30, 41))
    shape = op.shape + ((channels,) if channels else ())
    x = rng.standard_normal(shape).astype(dtype)
    y = rng.standard_normal(shape).astype(dtype)
    fx, aty = op.forward(x), op.adjoint(y)
    assert fx.dtype == dtype and aty.dtype == dtype and fx.shape == shape
    lhs, rhs = np.vdot(fx.astype(np.float64), y), np.vdot(x, aty.astype(np.float64))
    assert abs(lhs - rhs) <= (1e-5 if dtype == np.float32 else 1e-12) * abs(lhs)


def test_valid_convolution_is_scipy_valid_convolution():
    rng = np.random.default_rng(3)
    k = rng.random((5, 9))
    op = ValidConvolution(k, (20, 33))
    assert op.shape == (24, 41)
    x = rng.random(op.shape)
    np.testing.assert_allclose(op.crop(op.forward(x)), fftconvolve(x, k, "valid"), atol=1e-12)
    assert np.all(op.forward(x)[:2] == 0) and np.all(op.forward(x)[:, -4:] == 0)
    psf = op.psf([[0, 0], [5, 5]], 6)
    assert psf.shape == (2, 13, 13)
    np.testing.assert_allclose(psf[1, 4:9, 2:11], k)


def test_derivative_adjoint():
    rng = np.random.default_rng(5)
    x = rng.standard_normal((12, 17))
    ds = [rng.standard_normal(d.shape) for d in _derivatives(x)]
    lhs = sum(np.vdot(a, b) for a, b in zip(_derivatives(x), ds, strict=True))
    assert abs(lhs - np.vdot(x, _derivatives_adjoint(ds, x.shape))) < 1e-10 * abs(lhs)


@pytest.mark.parametrize("channels", [None, 3])
def test_recovers_a_blurred_image_without_border_ringing(channels):
    kernel = line_kernel(15)
    op = ValidConvolution(kernel, (64, 96))
    latent = piecewise_smooth(*op.shape, channels=channels)
    sharp = op.crop(latent)
    blurred = op.crop(op.forward(latent)) + np.random.default_rng(0).normal(
        0, 1 / 255, sharp.shape
    )
    out = irls_deconvolve(blurred, kernel, cg_iter=100)
    assert out.shape == blurred.shape and out.dtype == np.float32
    assert psnr(out, sharp, border=1) > psnr(blurred, sharp, border=1) + 8.0
    # the borders are as good as the interior (no ringing from a wrong boundary)
    err = np.abs(np.clip(out, 0, 1) - sharp)
    assert err[:4].mean() < 3 * err[8:-8, 8:-8].mean() + 0.01


@pytest.mark.parametrize(
    ("args", "kwargs", "match"),
    [
        ((np.zeros(5), np.ones((3, 3))), {}, r"blurred must be \(H, W\) or \(H, W, C\)"),
        ((np.full((8, 8), np.nan), np.ones((3, 3))), {}, "blurred has NaN or inf"),
        ((np.zeros((8, 8)), np.ones((2, 3))), {}, r"kernel must be 2-D with odd sides"),
        ((np.zeros((8, 8)), np.full((3, 3), np.inf)), {}, "kernel has NaN or inf"),
        ((np.zeros((8, 8)), np.zeros((3, 3))), {}, "kernel must have a positive sum, got 0.0"),
        ((np.zeros((8, 8)), np.ones((3, 3))), {"weight": 0}, "weight must be finite and > 0"),
        ((np.zeros((8, 8)), np.ones((3, 3))), {"eps": -1}, "eps must be finite and > 0"),
        ((np.zeros((8, 8)), np.ones((3, 3))), {"cg_tol": 0}, "cg_tol must be finite and > 0"),
        ((np.zeros((8, 8)), np.ones((3, 3))), {"exponent": 3}, r"exponent must be in \(0, 2\]"),
        ((np.zeros((8, 8)), np.ones((3, 3))), {"iterations": -1}, "iterations must be an"),
        ((np.zeros((8, 8)), np.ones((3, 3))), {"cg_iter": 0}, "cg_iter must be an integer >= 1"),
    ],
)
def test_errors(args, kwargs, match):
    with pytest.raises(ValueError, match=match):
        irls_deconvolve(*args, **kwargs)


def test_operator_errors():
    op = ValidConvolution(np.ones((3, 3)), (8, 8))
    with pytest.raises(ValueError, match=r"image must be \(10, 10\)"):
        op.forward(np.zeros((8, 8)))
    with pytest.raises(ValueError, match=r"blurred must be \(8, 8\) \(H, W\), got shape \(9, 8\)"):
        op.embed(np.zeros((9, 8)))
    with pytest.raises(ValueError, match=r"observed_shape must be \(H, W\) >= 1"):
        ValidConvolution(np.ones((3, 3)), (0, 8))
