import cv2
import numpy as np
import pytest
import skimage.data
from scipy.optimize import nnls

from dualdeblur.blur import LensBlur
from dualdeblur.camera import Lens, Rig
from dualdeblur.poses import coarse_basis, pose_grid
from dualdeblur.solve.mdf import (
    estimate_mdf,
    estimate_mdf_pair,
    image_gradients,
    nonneg_lasso_gram,
    prior_weight,
    project_simplex,
    sample_pixels,
    select_pixels,
)


@pytest.fixture
def problem():
    img = cv2.resize(
        skimage.data.camera().astype(np.float32) / 255, (96, 64), interpolation=cv2.INTER_AREA
    )
    lens = Lens(96, 64, 100.0, name="narrow")
    rig = Rig(lens, Lens(96, 64, 50.0, name="wide"))
    grid = pose_grid(rig, 4, max_roll_px=1)
    true = np.zeros(len(grid))
    for idx, wt in [
        ([0, 0, 0], 0.3),
        ([1, 0, 0], 0.25),
        ([2, 1, 0], 0.2),
        ([3, 1, 0], 0.15),
        ([3, 2, 1], 0.1),
    ]:
        true[grid.lookup([idx])[0]] = wt
    depth = np.full(lens.shape, 1.0)
    depth[:, 48:] = 0.5
    op = LensBlur(lens, depth, grid.poses, true, np.array([0, 0.05, -0.1]))
    rng = np.random.default_rng(0)
    blurred = op.forward(img) + rng.normal(0, 0.002, img.shape).astype(np.float32)
    return op, img, blurred, true, grid


def test_mdf_step_recovers_a_known_mdf(problem):
    op, img, blurred, true, grid = problem
    w, info = estimate_mdf(op, img, blurred, border=6)
    assert info["solver"].converged
    assert w.sum() == pytest.approx(1.0)
    assert np.abs(w - true).sum() < 0.1
    np.testing.assert_allclose(w @ grid.poses, true @ grid.poses, atol=0.05 * grid.step.max())


def test_prior_pulls_towards_the_other_mdf(problem):
    op, img, blurred, true, grid = problem
    other = grid.delta()
    w0, _ = estimate_mdf(op, img, blurred, border=6)
    w1, _ = estimate_mdf(op, img, blurred, prior=other, alpha=1e4, border=6)
    assert np.abs(w1 - other).sum() < np.abs(w0 - other).sum()
    assert w1[grid.identity_index()] > 0.9


def test_solver_matches_nnls():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(60, 12))
    x = np.abs(rng.normal(size=12)) * (rng.random(12) > 0.5)
    b = A @ x + 0.01 * rng.normal(size=60)
    w, info = nonneg_lasso_gram(A.T @ A, A.T @ b, lam=0.0, tol=1e-10, max_iter=20000)
    ref, _ = nnls(A, b)
    assert info.converged
    np.testing.assert_allclose(w, ref, atol=1e-5)


def test_lasso_weight_sparsifies():
    rng = np.random.default_rng(4)
    A = rng.normal(size=(50, 20))
    b = A @ rng.random(20)
    w0, _ = nonneg_lasso_gram(A.T @ A, A.T @ b, lam=0.0, tol=1e-9, max_iter=20000)
    w1, _ = nonneg_lasso_gram(A.T @ A, A.T @ b, lam=50.0, tol=1e-9, max_iter=20000)
    assert w1.sum() < w0.sum() and (w1 > 1e-8).sum() <= (w0 > 1e-8).sum()


def test_simplex_projection_and_constraint():
    v = np.array([0.5, 2.0, -1.0, 0.1])
    p = project_simplex(v)
    assert p.sum() == pytest.approx(1) and np.all(p >= 0)
    np.testing.assert_allclose(project_simplex(np.array([0.2, 0.3, 0.5])), [0.2, 0.3, 0.5])
    C = np.eye(3)
    w, _ = nonneg_lasso_gram(C, np.array([2.0, 2.0, 2.0]), simplex=True, tol=1e-10)
    np.testing.assert_allclose(w, [1 / 3] * 3, atol=1e-6)


def test_prior_weight_schedule():
    assert prior_weight(5) == pytest.approx(25.0)
    assert prior_weight(1) == pytest.approx(625.0)
    with pytest.raises(ValueError, match=r"scale index counts from 1"):
        prior_weight(0)


def test_pixel_selection_covers_every_bin():
    rng = np.random.default_rng(0)
    g = image_gradients(rng.random((64, 96)).astype(np.float32))
    idx = select_pixels(g, bins=(4, 4), fraction=0.1, border=2)
    ys, xs = np.divmod(idx, 96)
    hist, _, _ = np.histogram2d(ys, xs, bins=(4, 4), range=((2, 62), (2, 94)))
    assert np.all(hist > 0)


def test_uniform_sampling_is_unbiased_and_seeded():
    idx = sample_pixels((64, 96), max_pixels=500, border=3, rng=1)
    assert len(idx) == 500 and np.all(np.diff(idx) > 0)
    ys, xs = np.divmod(idx, 96)
    assert ys.min() >= 3 and ys.max() < 61 and xs.min() >= 3 and xs.max() < 93
    np.testing.assert_array_equal(idx, sample_pixels((64, 96), max_pixels=500, border=3, rng=1))
    # few pixels: all of them
    assert len(sample_pixels((10, 10), max_pixels=500, border=2)) == 36


def test_uniform_and_gradient_sampling_recover_the_mdf(problem):
    op, img, blurred, true, grid = problem
    for sampling in ("uniform", "gradient"):
        w, _ = estimate_mdf(op, img, blurred, border=6, sampling=sampling, max_pixels=4000)
        assert np.abs(w - true).sum() < 0.15, sampling


def test_tikhonov_constraint_recovers_the_mdf(problem):
    op, img, blurred, true, grid = problem
    w, info = estimate_mdf(op, img, blurred, border=6, constraint="tikhonov", tikhonov=1e-4)
    assert w.sum() == pytest.approx(1.0) and w.min() >= 0
    assert np.abs(w - true).sum() < 0.15
    # a large weight spreads the mass over more poses (it shrinks towards 0, not a vertex)
    wide, _ = estimate_mdf(
        op, img, blurred, border=6, constraint="tikhonov", tikhonov=10.0, tikhonov_threshold=0
    )
    assert (wide > 1e-6).sum() > (w > 1e-6).sum()


def test_a_coarse_basis_recovers_an_mdf_it_can_represent(problem):
    op, img, blurred, true, grid = problem
    B = coarse_basis(grid, 2.0)
    # the truth: two coarse nodes, spread over the grid (the basis's own form)
    v = np.zeros(B.shape[1])
    v[[10, 11]] = 0.6, 0.4
    coarse_true = B @ v
    op2 = LensBlur(op.lens, op.depth, grid.poses, coarse_true, op.cor)
    b2 = op2.forward(img)
    w, info = estimate_mdf(op2, img, b2, border=6, basis=B, constraint="tikhonov", tikhonov=1e-4)
    assert w.sum() == pytest.approx(1.0) and w.min() >= 0
    assert np.abs(w - coarse_true).sum() < 0.15
    with pytest.raises(ValueError, match=r"basis must be \(\d+, M\) for a grid of"):
        estimate_mdf(op, img, blurred, basis=np.ones((3, 2)))
    with pytest.raises(ValueError, match=r"basis columns must be non-negative and sum to 1"):
        estimate_mdf(op, img, blurred, basis=2 * B)


def test_coarse_basis_is_a_bilinear_spread():
    from dualdeblur.poses import PoseGrid

    idx = np.stack(np.meshgrid(np.arange(-4, 5), np.arange(-4, 5), [0], indexing="ij"), -1)
    g = PoseGrid(np.full(3, 1e-3), idx.reshape(-1, 3))
    B = coarse_basis(g, 2.0)
    assert B.shape == (81, 25) and B.min() >= 0
    np.testing.assert_allclose(B.sum(axis=0), 1.0)
    # an interior node spreads as the tent (1/4, 1/2, 1/4) x (1/4, 1/2, 1/4) over 9 poses
    centre = np.argmax(B[g.lookup([[0, 0, 0]])[0]])
    col = B[:, centre].reshape(9, 9)
    np.testing.assert_allclose(col[3:6, 3:6], np.outer([1, 2, 1], [1, 2, 1]) / 16)
    # ratio 1: one column per pose
    assert coarse_basis(g, 1.0).shape == (81, 81)
    with pytest.raises(ValueError, match=r"ratio must be >= 1, got 0.5"):
        coarse_basis(g, 0.5)


def test_pair_recovers_both_mdfs_and_couples_them(problem):
    op, img, blurred, true, grid = problem
    ops = {"narrow": op, "wide": op}
    imgs = {"narrow": img, "wide": img}
    # the wide lens sees no blur: alpha = 0 gives two independent answers
    blurs = {"narrow": blurred, "wide": img}
    w, info = estimate_mdf_pair(ops, imgs, blurs, alpha=0.0, border=6)
    assert info["solver"].converged
    assert np.abs(w["narrow"] - true).sum() < 0.1
    assert w["wide"][grid.identity_index()] > 0.9
    for k in w:
        assert w[k].sum() == pytest.approx(1.0) and w[k].min() >= 0
    # a strong prior pulls the two together
    w2, _ = estimate_mdf_pair(ops, imgs, blurs, alpha=1e5, border=6)
    assert np.abs(w2["narrow"] - w2["wide"]).sum() < 0.2 * np.abs(w["narrow"] - w["wide"]).sum()


def test_errors(problem):
    op, img, blurred, true, grid = problem
    with pytest.raises(ValueError, match=r"prior has 3 weights but the grid has"):
        estimate_mdf(op, img, blurred, prior=np.ones(3), alpha=1)
    with pytest.raises(ValueError, match=r"alpha must be >= 0"):
        estimate_mdf(op, img, blurred, alpha=-1)
    with pytest.raises(ValueError, match=r"constraint must be 'simplex', 'lasso' or 'tikhonov'"):
        estimate_mdf(op, img, blurred, constraint="l2")
    with pytest.raises(ValueError, match=r"need tikhonov >= 0 and tikhonov_threshold in \[0, 1\)"):
        estimate_mdf(op, img, blurred, constraint="tikhonov", tikhonov=-1)
    with pytest.raises(ValueError, match=r"grey \(H, W\) images"):
        image_gradients(np.zeros((4, 4, 3)))
    with pytest.raises(ValueError, match=r"C must be \(2, 2\)"):
        nonneg_lasso_gram(np.eye(3), np.ones(2))
    with pytest.raises(ValueError, match=r"3 weights do not split into 2 equal blocks"):
        nonneg_lasso_gram(np.eye(3), np.ones(3), simplex=True, blocks=2)
    with pytest.raises(ValueError, match=r"sampling must be 'uniform' or 'gradient'"):
        estimate_mdf(op, img, blurred, sampling="edges")
    with pytest.raises(ValueError, match=r"border 6 leaves no pixel"):
        sample_pixels((10, 12), border=6)
    ops = {"narrow": op, "wide": op}
    imgs = {"narrow": img, "wide": img}
    with pytest.raises(ValueError, match=r"alpha must be >= 0"):
        estimate_mdf_pair(ops, imgs, imgs, alpha=-1)
