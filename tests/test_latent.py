import cv2
import numpy as np
import pytest
from skimage import data

from dualdeblur.blur import LensBlur
from dualdeblur.camera import Lens
from dualdeblur.operators import BlurOperator
from dualdeblur.solve.latent import (
    TV_WEIGHT,
    conjugate_gradient,
    fourier_preconditioner,
    gradient,
    gradient_adjoint,
    shock_filter,
    total_variation,
    tv_deblur,
)

BORDER = 8


class Identity:
    def forward(self, x):
        return np.asarray(x, np.float32)

    def adjoint(self, y):
        return np.asarray(y, np.float32)


def _psnr(x, ref):
    s = slice(BORDER, -BORDER)
    return 10 * np.log10(1.0 / np.mean((x[s, s].astype(np.float64) - ref[s, s]) ** 2))


def _sharp(rgb=False):
    """A natural image, 96x64 (W x H), float32 in [0, 1]."""
    if rgb:
        img = data.astronaut()
    else:
        img = data.camera()
    img = cv2.resize(img.astype(np.float32) / 255.0, (96, 64), interpolation=cv2.INTER_AREA)
    return np.clip(img, 0.0, 1.0)


def _operator(two_layers=False):
    """~6 px curved shake on a 96x64 lens with f = 100 px."""
    lens = Lens(96, 64, 100.0)
    t = np.linspace(0.0, 1.0, 9)
    poses = np.stack([0.03 * np.sin(2.0 * t), 0.06 * t - 0.03, 0.01 * t * t], axis=1)
    depth = np.full(lens.shape, 1.0)
    if two_layers:
        depth[:, 48:] = 0.5
    return LensBlur(lens, depth, poses, np.full(9, 1 / 9), np.array([0.0, 0.05, -0.1]))


# ------------------------------------------------------------------ gradient
@pytest.mark.parametrize("dtype, rtol", [(np.float32, 1e-5), (np.float64, 1e-12)])
@pytest.mark.parametrize("shape", [(48, 64), (48, 64, 3)])
def test_gradient_adjoint_dot_test(dtype, rtol, shape):
    rng = np.random.default_rng(3)
    x = rng.standard_normal(shape).astype(dtype)
    g = rng.standard_normal((2,) + shape).astype(dtype)
    gx = gradient(x)
    gtg = gradient_adjoint(g)
    assert gx.shape == (2,) + shape and gx.dtype == dtype
    assert gtg.shape == shape and gtg.dtype == dtype
    lhs = np.vdot(gx.astype(np.float64), g.astype(np.float64))
    rhs = np.vdot(x.astype(np.float64), gtg.astype(np.float64))
    assert abs(lhs - rhs) / abs(lhs) < rtol


def test_gradient_axes_and_boundary():
    x = np.zeros((48, 64))
    x[:, 40:] = 1.0  # vertical edge: horizontal difference only
    g = gradient(x)
    assert g[0, :, 39].tolist() == [1.0] * 48 and np.count_nonzero(g[0]) == 48
    assert not np.any(g[1])
    y = np.arange(48.0)[:, None] * np.ones((1, 64))
    g = gradient(y)
    assert np.all(g[1, :-1] == 1.0) and np.all(g[1, -1] == 0.0) and not np.any(g[0])


def test_total_variation():
    assert total_variation(np.full((48, 64, 3), 0.3)) == 0.0
    x = np.zeros((48, 64))
    x[:, 40:] = 1.0
    assert total_variation(x) == pytest.approx(48.0)
    rgb = np.repeat(x[..., None], 3, axis=2)
    assert total_variation(rgb) == pytest.approx(3 * 48.0)
    assert total_variation(rgb, vectorial=True) == pytest.approx(np.sqrt(3) * 48.0)


# ------------------------------------------------------------------ CG
def test_conjugate_gradient_solves_spd_system():
    rng = np.random.default_rng(5)
    q = rng.standard_normal((30, 30))
    a = q.T @ q + 0.5 * np.eye(30)
    x_true = rng.standard_normal((5, 6))
    b = (a @ x_true.ravel()).reshape(5, 6)
    x, n = conjugate_gradient(
        lambda v: (a @ v.ravel()).reshape(v.shape), b, np.zeros_like(b), max_iter=200, tol=1e-10
    )
    np.testing.assert_allclose(x, x_true, rtol=1e-6, atol=1e-7)
    assert 0 < n <= 200
    # warm start at the solution: nothing to do
    _, n0 = conjugate_gradient(
        lambda v: (a @ v.ravel()).reshape(v.shape), b, x_true, max_iter=5, tol=1e-6
    )
    assert n0 == 0


def test_preconditioned_cg_solves_spd_system_and_an_exact_inverse_takes_one_step():
    rng = np.random.default_rng(6)
    q = rng.standard_normal((30, 30))
    a = q.T @ q + 0.5 * np.eye(30)
    x_true = rng.standard_normal(30)
    b = a @ x_true
    jacobi = np.diag(a)
    x, n = conjugate_gradient(
        lambda v: a @ v,
        b,
        np.zeros(30),
        max_iter=200,
        tol=1e-10,
        preconditioner=lambda r: r / jacobi,
    )
    np.testing.assert_allclose(x, x_true, rtol=1e-6, atol=1e-7)
    inv = np.linalg.inv(a)
    x1, n1 = conjugate_gradient(
        lambda v: a @ v, b, np.zeros(30), max_iter=5, tol=1e-8, preconditioner=lambda r: inv @ r
    )
    assert n1 == 1
    np.testing.assert_allclose(x1, x_true, rtol=1e-6, atol=1e-6)


def test_fourier_preconditioner_is_spd_and_speeds_up_cg():
    op = _operator()
    rho = 4 * TV_WEIGHT
    apply_p = fourier_preconditioner(op, rho)
    rng = np.random.default_rng(8)
    x, y = rng.standard_normal((2,) + op.shape)
    px, py = apply_p(x), apply_p(y)
    assert abs(np.vdot(px, y) - np.vdot(x, py)) < 1e-5 * abs(np.vdot(px, y))
    assert np.vdot(px, x) > 0
    assert apply_p(np.stack([x, y], axis=-1)).shape == op.shape + (2,)

    def normal(v):
        out = op.adjoint(op.forward(v.astype(np.float32))).astype(np.float64)
        return out + rho * gradient_adjoint(gradient(v))

    sharp = _sharp().astype(np.float64)
    b = normal(sharp)
    x0 = op.forward(sharp.astype(np.float32)).astype(np.float64)

    def error(pc):
        x, _ = conjugate_gradient(normal, b, x0, max_iter=4, tol=1e-12, preconditioner=pc)
        return _psnr(x, sharp)

    assert error(apply_p) > error(None) + 3.0


def test_fourier_preconditioner_errors():
    op = _operator()
    with pytest.raises(ValueError, match="rho must be > 0, got 0"):
        fourier_preconditioner(op, 0.0)
    with pytest.raises(ValueError, match="probes must be an integer >= 1, got 0"):
        fourier_preconditioner(op, 1.0, probes=0)


def test_preconditioned_tv_deblur_is_closer_to_the_converged_solution():
    rng = np.random.default_rng(23)
    op = _operator(two_layers=True)
    sharp = _sharp()
    blurred = op.forward(sharp) + rng.normal(0, 0.005, sharp.shape).astype(np.float32)
    converged = tv_deblur(op, blurred, max_iter=200, cg_iter=4, tol=1e-6)
    fast = tv_deblur(
        op, blurred, max_iter=10, preconditioner=lambda rho: fourier_preconditioner(op, rho)
    )
    slow = tv_deblur(op, blurred, max_iter=10)
    assert _psnr(fast, converged) > _psnr(slow, converged) + 2.0
    assert _psnr(fast, sharp) > _psnr(slow, sharp)


def test_conjugate_gradient_carries_A_x_between_warm_starts():
    rng = np.random.default_rng(6)
    q = rng.standard_normal((20, 20))
    a = q.T @ q + 0.5 * np.eye(20)
    calls = []

    def apply_a(v):
        calls.append(1)
        return a @ v

    b1, b2 = rng.standard_normal(20), rng.standard_normal(20)
    x1, _, ax1 = conjugate_gradient(
        apply_a, b1, np.zeros(20), max_iter=3, tol=1e-9, return_Ax=True
    )
    np.testing.assert_allclose(ax1, a @ x1, rtol=1e-9, atol=1e-9)
    # a second solve from x1 with the carried A x1 skips the residual's application of A
    calls.clear()
    x2, n2, ax2 = conjugate_gradient(
        apply_a, b2, x1, max_iter=3, tol=1e-9, Ax0=ax1, return_Ax=True
    )
    assert len(calls) == n2 == 3
    x2_ref, _ = conjugate_gradient(lambda v: a @ v, b2, x1, max_iter=3, tol=1e-9)
    np.testing.assert_allclose(x2, x2_ref, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(ax2, a @ x2, rtol=1e-8, atol=1e-8)
    with pytest.raises(ValueError, match=r"Ax0 must have the shape of b \(20,\), got \(3,\)"):
        conjugate_gradient(apply_a, b2, x1, max_iter=3, tol=1e-9, Ax0=np.ones(3))


def test_conjugate_gradient_errors():
    with pytest.raises(ValueError, match=r"x0 must have the shape of b \(3,\), got \(4,\)"):
        conjugate_gradient(lambda v: v, np.ones(3), np.ones(4), max_iter=3, tol=1e-3)
    with pytest.raises(ValueError, match="tol must be > 0"):
        conjugate_gradient(lambda v: v, np.ones(3), np.ones(3), max_iter=3, tol=0.0)


# ------------------------------------------------------------------ TV-ADMM
def test_lensblur_is_a_blur_operator():
    assert isinstance(_operator(), BlurOperator)
    # S2f: 0.005 for ||M L - B||^2 + 0.005 ||grad L||_1 (thesis Eq. 5.18); ours has a 1/2
    assert TV_WEIGHT == pytest.approx(0.005 / 2)


def test_identity_operator_denoises():
    rng = np.random.default_rng(11)
    clean = _sharp()
    noisy = (clean + rng.normal(0, 0.05, clean.shape)).astype(np.float32)
    out = tv_deblur(Identity(), noisy, tv_weight=0.03)
    assert out.dtype == np.float32 and out.shape == noisy.shape
    assert total_variation(out) < 0.5 * total_variation(noisy)
    assert _psnr(out, clean) > _psnr(noisy, clean) + 3.0


def test_huge_weight_gives_nearly_constant():
    rng = np.random.default_rng(12)
    noisy = (_sharp() + rng.normal(0, 0.05, (64, 96))).astype(np.float32)
    out = tv_deblur(Identity(), noisy, tv_weight=1e3, max_iter=50, cg_iter=20)
    assert np.std(out) < 0.02 * np.std(noisy)
    assert np.mean(out) == pytest.approx(np.mean(noisy), abs=1e-3)


def test_convergence_test_stops_early_and_callback():
    rng = np.random.default_rng(13)
    noisy = (_sharp() + rng.normal(0, 0.05, (64, 96))).astype(np.float32)
    seen = []

    def cb(k, latent, info):
        seen.append((k, info["primal_residual"] <= info["eps_primal"]))

    tv_deblur(Identity(), noisy, tv_weight=0.03, max_iter=500, tol=1e-2, callback=cb)
    assert 1 < len(seen) < 500 and seen[-1][1]
    stopped = []
    tv_deblur(Identity(), noisy, max_iter=50, callback=lambda k, x, i: stopped.append(k) or k == 3)
    assert stopped == [1, 2, 3]


@pytest.mark.parametrize("rgb, two_layers", [(False, False), (True, True)])
def test_non_blind_recovery_gains_5db(rgb, two_layers):
    rng = np.random.default_rng(21)
    op = _operator(two_layers)
    sharp = _sharp(rgb)
    blurred = op.forward(sharp) + rng.normal(0, 0.005, sharp.shape).astype(np.float32)
    out = tv_deblur(op, blurred)
    assert out.shape == blurred.shape and out.dtype == np.float32
    assert _psnr(out, sharp) >= _psnr(blurred, sharp) + 5.0


def test_warm_start_from_the_answer_stays():
    rng = np.random.default_rng(22)
    op = _operator()
    sharp = _sharp()
    blurred = op.forward(sharp) + rng.normal(0, 0.005, sharp.shape).astype(np.float32)
    ref = tv_deblur(op, blurred, max_iter=40)
    again = tv_deblur(op, blurred, x0=ref, max_iter=10)
    assert abs(_psnr(again, sharp) - _psnr(ref, sharp)) < 0.2
    assert np.sqrt(np.mean((again - ref) ** 2)) < 0.01


def test_tv_deblur_errors():
    op = _operator()
    good = np.zeros((64, 96), np.float32)
    with pytest.raises(ValueError, match=r"operator is for \(64, 96\).*shape \(48, 64\)"):
        tv_deblur(op, np.zeros((48, 64), np.float32))
    bad = good.copy()
    bad[3, 4] = np.nan
    with pytest.raises(ValueError, match="blurred has NaN"):
        tv_deblur(op, bad)
    with pytest.raises(ValueError, match="x0 has NaN"):
        tv_deblur(op, good, x0=bad)
    with pytest.raises(ValueError, match=r"x0 must have the shape of blurred \(64, 96\), got"):
        tv_deblur(op, good, x0=np.zeros((64, 96, 3)))
    with pytest.raises(ValueError, match=r"must be \(H, W\) or \(H, W, C\), got shape \(64,\)"):
        tv_deblur(op, np.zeros(64))
    with pytest.raises(ValueError, match="rho must be finite and > 0"):
        tv_deblur(op, good, rho=0.0)
    with pytest.raises(ValueError, match="tv_weight must be finite and >= 0"):
        tv_deblur(op, good, tv_weight=-1.0)
    with pytest.raises(ValueError, match="cg_iter must be an integer >= 1"):
        tv_deblur(op, good, cg_iter=0)
    with pytest.raises(TypeError, match="must have .forward"):
        tv_deblur(object(), good)

    class Cropping(Identity):
        def adjoint(self, y):
            return np.asarray(y)[:-1]

    with pytest.raises(ValueError, match=r"op.adjoint returned shape \(63, 96\)"):
        tv_deblur(Cropping(), good)


# ------------------------------------------------------------------ shock filter
@pytest.mark.parametrize("channels", [None, 3])
def test_shock_filter_sharpens_and_keeps_range(channels):
    x = np.zeros((48, 64), np.float32)
    x[:, 30:] = 1.0
    x[20:, :] *= 0.6
    blurred = cv2.GaussianBlur(x, (0, 0), 2.0)
    if channels:
        blurred = np.stack([blurred, 0.5 * blurred, 1.0 - blurred], axis=2)
    out = shock_filter(blurred)
    assert out.shape == blurred.shape and out.dtype == np.float32
    assert out.min() >= 0.0 and out.max() <= 1.0
    energy = lambda im: float(np.sum(gradient(im) ** 2))  # noqa: E731
    assert energy(out) > 1.5 * energy(blurred)
    # the step stays where the edge was (between columns 29 and 30)
    row = out[10, :, 0] if channels else out[10]
    assert row[26] < 0.1 and row[33] > 0.9


def test_shock_filter_errors():
    with pytest.raises(ValueError, match=r"dt must be in \(0, 0.5\]"):
        shock_filter(np.zeros((8, 8)), dt=1.0)
    with pytest.raises(ValueError, match="image has NaN"):
        shock_filter(np.full((8, 8), np.nan))
    with pytest.raises(ValueError, match="iterations must be an integer >= 0"):
        shock_filter(np.zeros((8, 8)), iterations=-1)
