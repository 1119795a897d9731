"""Tests of the hyper-Laplacian final latent step (solve/natural.py)."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from dualdeblur.baselines.irls import ValidConvolution
from dualdeblur.blur import LensBlur
from dualdeblur.camera import Lens
from dualdeblur.colour import grey
from dualdeblur.data import load_scene
from dualdeblur.solve.latent import fourier_preconditioner, tv_deblur
from dualdeblur.solve.natural import hyper_laplacian_deblur, hyper_laplacian_shrink


def psnr(x, sharp, border=4) -> float:
    e = np.clip(x, 0, 1)[border:-border, border:-border] - sharp[border:-border, border:-border]
    return float(10 * np.log10(1.0 / np.mean(e**2)))


def piecewise_smooth(h=64, w=96, channels=None, seed=0) -> np.ndarray:
    """Rectangles and a disc on a smooth ramp, values in [0.1, 0.9]."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    base = 0.3 + 0.2 * xx / w + 0.1 * yy / h
    img = base.copy()
    for _ in range(6):
        y0, x0 = rng.integers(0, h - 16), rng.integers(0, w - 16)
        img[y0 : y0 + rng.integers(8, 24), x0 : x0 + rng.integers(8, 30)] += rng.uniform(-0.3, 0.3)
    img[(yy - h / 2) ** 2 + (xx - w / 3) ** 2 < (h / 5) ** 2] = 0.8
    img = np.clip(img, 0.1, 0.9)
    if channels:
        img = np.stack(
            [np.clip(img * (0.8 + 0.2 * c) + 0.05 * c, 0, 1) for c in range(channels)], -1
        )
    return img


def line_kernel(length: int) -> np.ndarray:
    """A diagonal camera-shake-like line kernel of `length` pixels, sum 1."""
    size = length | 1
    k = np.zeros((size, size))
    t = np.linspace(0, 1, 4 * size)
    ys = np.rint((size - 1) * t).astype(int)
    xs = np.rint((size - 1) * (0.5 + 0.5 * np.sin(np.pi * t)) * 0.6).astype(int)
    np.add.at(k, (ys, xs + (size - 1) // 5), 1.0)
    return k / k.sum()


def texture(h, w, channels=None) -> np.ndarray:
    """A crop of the motorcycle scene (real texture), grey or RGB."""
    img = load_scene("motorcycle").image[200 : 200 + h, 300 : 300 + w].astype(np.float64)
    return img if channels else grey(img)


#: dB by which the default hyper-Laplacian step beats tv_deblur's defaults on a real texture
MARGIN = 0.2


def uniform_case(length, channels=None, noise=0.0, real=False):
    op = ValidConvolution(line_kernel(length), (64, 96))
    make = texture if real else piecewise_smooth
    latent = make(*op.shape, channels=channels)
    blurred = op.crop(op.forward(latent))
    blurred = blurred + np.random.default_rng(1).normal(0, noise, blurred.shape)
    return op, op.embed(blurred).astype(np.float32), op.crop(latent), blurred


# ------------------------------------------------------------------ w-step
@pytest.mark.parametrize("p", [0.3, 0.5, 2 / 3, 0.8, 1.0])
@pytest.mark.parametrize(("weight", "beta"), [(1e-3, 1e-2), (2e-3, 1.0), (0.05, 1.0)])
def test_shrink_is_the_global_minimiser(p, weight, beta):
    v = np.linspace(-0.5, 0.5, 801)
    w = hyper_laplacian_shrink(v, weight, beta, p)
    grid = np.linspace(-0.6, 0.6, 60001)
    energy = weight * np.abs(grid[None]) ** p + beta / 2 * (grid[None] - v[:, None]) ** 2
    ours = weight * np.abs(w) ** p + beta / 2 * (w - v) ** 2
    assert np.all(ours <= energy.min(axis=1) + 1e-10)
    assert w.shape == v.shape and w.dtype == v.dtype


def test_shrink_p1_is_soft_threshold_and_keeps_float32():
    v = np.array([-1.0, -0.1, 0.05, 0.3], np.float32)
    w = hyper_laplacian_shrink(v, 0.1, 1.0, 1.0)
    np.testing.assert_allclose(w, [-0.9, 0.0, 0.0, 0.2], atol=1e-7)
    assert w.dtype == np.float32


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"exponent": 0.0}, r"exponent must be in \(0, 1\], got 0.0"),
        ({"exponent": 1.5}, r"exponent must be in \(0, 1\], got 1.5"),
        ({"weight": 0.0}, "weight must be > 0, got 0.0"),
        ({"beta": -1.0}, "beta must be > 0, got -1.0"),
    ],
)
def test_shrink_errors(kwargs, match):
    args = {"weight": 1e-3, "beta": 1.0, "exponent": 0.5} | kwargs
    with pytest.raises(ValueError, match=match):
        hyper_laplacian_shrink(np.zeros(3), **args)


# ------------------------------------------------------------------ recovery
@pytest.mark.parametrize("length", [15, 30])
def test_recovers_uniform_blur_better_than_tv(length):
    op, b_ext, sharp, blurred = uniform_case(length, noise=1 / 255, real=True)
    pre = functools.partial(fourier_preconditioner, op)
    out = op.crop(hyper_laplacian_deblur(op, b_ext, x0=b_ext, preconditioner=pre))
    tv = op.crop(tv_deblur(op, b_ext, x0=b_ext))
    assert out.dtype == np.float32 and out.shape == sharp.shape
    assert psnr(out, sharp) > psnr(blurred, sharp) + 5.0
    assert psnr(out, sharp) > psnr(tv, sharp) + MARGIN


def test_rgb_matches_per_channel_grey():
    op, b_ext, sharp, blurred = uniform_case(15, channels=3)
    pre = functools.partial(fourier_preconditioner, op)
    out = hyper_laplacian_deblur(op, b_ext, preconditioner=pre)
    assert out.shape == b_ext.shape
    assert psnr(op.crop(out), sharp) > psnr(blurred, sharp) + 8.0
    grey = hyper_laplacian_deblur(op, b_ext[..., 1], preconditioner=pre)
    # the channels are independent; only the shared stopping test couples them
    assert (
        abs(psnr(op.crop(out[..., 1]), sharp[..., 1]) - psnr(op.crop(grey), sharp[..., 1])) < 0.5
    )


def _lensblur(h=64, w=96):
    lens = Lens(w, h, 90.0, name="test")
    t = np.linspace(0, 1, 9)
    poses = np.stack([0.05 * t, 0.03 * np.sin(np.pi * t), 0.01 * t], axis=1)
    depth = np.full((h, w), 1.5, np.float32)
    depth[:, w // 2 :] = 0.8
    return LensBlur(lens, depth, poses, np.full(9, 1 / 9), np.array([0.0, 0.05, -0.1]))


def test_recovers_lensblur_and_preconditioning_agrees():
    op = _lensblur()
    sharp = piecewise_smooth(64, 96)
    blurred = op.forward(sharp.astype(np.float32))
    plain = hyper_laplacian_deblur(op, blurred, cg_iter=20, cg_tol=1e-3)
    pre = functools.partial(fourier_preconditioner, op)
    fast = hyper_laplacian_deblur(op, blurred, cg_iter=20, cg_tol=1e-3, preconditioner=pre)
    assert psnr(plain, sharp) > psnr(blurred, sharp) + 5.0
    assert np.sqrt(np.mean((plain - fast) ** 2)) < 2e-3
    assert psnr(fast, sharp) > psnr(tv_deblur(op, blurred), sharp)


def test_stopping_rule_ends_each_beta_before_the_cap():
    op, b_ext, sharp, _ = uniform_case(15)
    seen = []
    pre = functools.partial(fourier_preconditioner, op)
    hyper_laplacian_deblur(
        op,
        b_ext,
        preconditioner=pre,
        beta_max=1.0,
        inner_iter=50,
        callback=lambda k, x, i: seen.append(i),
    )
    last = {}
    for info in seen:
        last[info["beta_index"]] = info
    assert len(last) == max(last) + 1 > 3
    assert all(i["inner"] < 50 and i["relative_change"] <= 1e-3 for i in last.values())


def test_callback_stops():
    op, b_ext, _, _ = uniform_case(15)
    calls = []
    hyper_laplacian_deblur(op, b_ext, callback=lambda k, x, i: calls.append(k) or k == 3)
    assert calls == [1, 2, 3]


def test_identity_blur_keeps_a_clean_image():
    class Identity:
        def forward(self, x):
            return np.asarray(x)

        def adjoint(self, y):
            return np.asarray(y)

    sharp = piecewise_smooth(48, 64).astype(np.float32)
    out = hyper_laplacian_deblur(Identity(), sharp)
    assert np.max(np.abs(out - sharp)) < 0.05


# ------------------------------------------------------------------ errors
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"exponent": 0.0}, r"exponent must be in \(0, 1\], got 0.0"),
        ({"exponent": 1.2}, r"exponent must be in \(0, 1\], got 1.2"),
        ({"weight": 0.0}, "weight must be finite and > 0, got 0.0"),
        ({"beta_start": -1.0}, "beta_start must be finite and > 0, got -1.0"),
        ({"beta_start": 1.0, "beta_max": 0.5}, "beta_max must be finite and >= beta_start 1.0"),
        ({"beta_rate": 1.0}, "beta_rate must be finite and > 1, got 1.0"),
        ({"inner_iter": 0}, "inner_iter must be an integer >= 1, got 0"),
        ({"cg_iter": 1.5}, "cg_iter must be an integer >= 1, got 1.5"),
        ({"tol": 0.0}, "tol must be finite and > 0, got 0.0"),
        ({"cg_tol": np.nan}, "cg_tol must be finite and > 0, got nan"),
        ({"x0": np.zeros((5, 5))}, r"x0 must have the shape of blurred \(64, 96\)"),
        ({"x0": np.full((64, 96), np.inf)}, "x0 has NaN or inf values"),
    ],
)
def test_errors(kwargs, match):
    op = ValidConvolution(np.ones((1, 1)), (64, 96))
    with pytest.raises(ValueError, match=match):
        hyper_laplacian_deblur(op, np.zeros((64, 96)), **kwargs)


def test_input_errors():
    op = ValidConvolution(np.ones((3, 3)), (64, 96))
    with pytest.raises(TypeError, match="op must have .forward"):
        hyper_laplacian_deblur(object(), np.zeros((66, 98)))
    with pytest.raises(ValueError, match=r"operator is for \(66, 98\) \(H, W\) images"):
        hyper_laplacian_deblur(op, np.zeros((64, 96)))
    with pytest.raises(ValueError, match="blurred has NaN or inf values"):
        hyper_laplacian_deblur(op, np.full((66, 98), np.nan))
    with pytest.raises(ValueError, match=r"blurred must be \(H, W\) or \(H, W, C\)"):
        hyper_laplacian_deblur(op, np.zeros(5))

    class Bad:
        def forward(self, x):
            return x

        def adjoint(self, y):
            return y[:-1]

    with pytest.raises(ValueError, match=r"op.adjoint returned shape \(65, 98\)"):
        hyper_laplacian_deblur(Bad(), np.zeros((66, 98)))
