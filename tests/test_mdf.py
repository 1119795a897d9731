import cv2
import numpy as np
import pytest
import skimage.data
from scipy.optimize import nnls

from dualdeblur.blur import LensBlur
from dualdeblur.camera import Lens, Rig
from dualdeblur.poses import pose_grid
from dualdeblur.solve.mdf import (
    TAIL_THRESHOLD,
    TIKHONOV_THRESHOLD,
    TIKHONOV_WEIGHT,
    connected_tail,
    estimate_mdf,
    image_gradients,
    mdf_system,
    nonneg_lasso_gram,
    prior_weight,
    sample_pixels,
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
    w, info = estimate_mdf(op, img, blurred, border=6, tikhonov=1e-4)
    assert info["solver"].converged
    assert w.sum() == pytest.approx(1.0) and w.min() >= 0
    assert np.abs(w - true).sum() < 0.15
    np.testing.assert_allclose(w @ grid.poses, true @ grid.poses, atol=0.05 * grid.step.max())
    # the defaults (a stronger Tikhonov term) spread the mass a little but keep its place
    w, _ = estimate_mdf(op, img, blurred, border=6)
    assert (TIKHONOV_WEIGHT, TIKHONOV_THRESHOLD) == (0.01, 0.05)
    assert np.abs(w - true).sum() < 0.5
    np.testing.assert_allclose(w @ grid.poses, true @ grid.poses, atol=0.2 * grid.step.max())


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


def test_prior_weight_schedule():
    assert prior_weight(5) == pytest.approx(25.0)
    assert prior_weight(1) == pytest.approx(625.0)
    with pytest.raises(ValueError, match=r"scale index counts from 1"):
        prior_weight(0)


def test_uniform_sampling_is_unbiased_and_seeded():
    idx = sample_pixels((64, 96), max_pixels=500, border=3, rng=1)
    assert len(idx) == 500 and np.all(np.diff(idx) > 0)
    ys, xs = np.divmod(idx, 96)
    assert ys.min() >= 3 and ys.max() < 61 and xs.min() >= 3 and xs.max() < 93
    np.testing.assert_array_equal(idx, sample_pixels((64, 96), max_pixels=500, border=3, rng=1))
    # few pixels: all of them
    assert len(sample_pixels((10, 10), max_pixels=500, border=2)) == 36


def test_a_pixel_subsample_recovers_the_mdf(problem):
    op, img, blurred, true, grid = problem
    w, info = estimate_mdf(op, img, blurred, border=6, max_pixels=4000, tikhonov=1e-4, rng=2)
    assert info["n_pixels"] == 4000
    assert np.abs(w - true).sum() < 0.2
    # the Gram scale makes the subsample's data term the size of the whole image's
    C, d, sys_info = mdf_system(op, img, blurred, max_pixels=4000, border=6, rng=2)
    C_all, _, _ = mdf_system(op, img, blurred, border=6)
    assert sys_info["scale"] > 1
    assert np.trace(C) == pytest.approx(np.trace(C_all), rel=0.15)


def test_a_large_tikhonov_weight_spreads_the_mass(problem):
    op, img, blurred, true, grid = problem
    w, _ = estimate_mdf(op, img, blurred, border=6, tikhonov=1e-4)
    # it shrinks towards 0, not towards a vertex: more poses carry weight
    wide, _ = estimate_mdf(op, img, blurred, border=6, tikhonov=10.0, threshold=0)
    assert (wide > 1e-6).sum() > (w > 1e-6).sum()
    # the clean-up drops the weights below threshold * max
    clean, _ = estimate_mdf(op, img, blurred, border=6, tikhonov=10.0, threshold=0.5)
    kept = clean[clean > 0]
    assert kept.min() >= 0.5 * kept.max() - 1e-12 and len(kept) < (wide > 1e-6).sum()


def test_connected_tail_keeps_the_faint_path_and_drops_a_lone_weight():
    # a path along pan with a faint tail, and a faint weight two lattice steps off it
    indices = np.array([[0, 0, 0], [1, 0, 0], [2, 1, 0], [3, 2, 0], [4, 2, 0], [0, 3, 0]])
    w = np.array([0.5, 0.3, 0.04, 0.03, 0.03, 0.03])
    kept = connected_tail(indices, w, threshold=0.1)
    np.testing.assert_allclose(kept, np.r_[w[:5], 0.0] / w[:5].sum())
    # a faint weight on its own, or everything strong: the threshold as it is
    assert connected_tail(indices, w, threshold=0.0) == pytest.approx(w / w.sum())
    lone = np.array([0.9, 0.0, 0.0, 0.0, 0.0, 0.1])
    assert connected_tail(indices, lone, threshold=0.5) == pytest.approx([1, 0, 0, 0, 0, 0])
    # diagonal neighbours in all three axes connect; zeros pass through
    diagonal = connected_tail([[0, 0, 0], [1, 1, 1]], [1.0, 0.01], 0.5)
    assert diagonal == pytest.approx(np.array([1.0, 0.01]) / 1.01)
    assert not connected_tail(indices, np.zeros(6)).any()


def test_the_faint_tail_of_a_known_mdf_is_recovered(problem):
    """The hysteresis keeps a tail that the plain clean-up drops, and its centroid."""
    op, img, blurred, true, grid = problem
    # the truth of `problem` with a faint tail added: 4 % of the largest weight per pose
    tail = [[-1, 0, 0], [-2, -1, 0], [-3, -1, 0], [-4, -2, 0]]
    faint = true.copy()
    faint[grid.lookup(tail)] = 0.013
    faint /= faint.sum()
    op = LensBlur(op.lens, op.depth, grid.poses, faint, op.cor)
    rng = np.random.default_rng(1)
    blurred = op.forward(img) + rng.normal(0, 0.002, img.shape).astype(np.float32)
    w, _ = estimate_mdf(op, img, blurred, border=6, tikhonov=1e-4, threshold=TAIL_THRESHOLD)
    plain, _ = estimate_mdf(op, img, blurred, border=6, tikhonov=1e-4)
    hyst = connected_tail(grid.indices, w, TIKHONOV_THRESHOLD)
    err = {
        k: np.linalg.norm((v - faint) @ grid.poses) for k, v in (("plain", plain), ("hyst", hyst))
    }
    assert err["hyst"] < 0.5 * err["plain"], err
    assert hyst[grid.lookup(tail)].sum() > 0.5 * faint[grid.lookup(tail)].sum()


def test_errors(problem):
    op, img, blurred, true, grid = problem
    with pytest.raises(ValueError, match=r"prior has 3 weights but the grid has"):
        estimate_mdf(op, img, blurred, prior=np.ones(3), alpha=1)
    with pytest.raises(ValueError, match=r"alpha must be >= 0"):
        estimate_mdf(op, img, blurred, alpha=-1)
    with pytest.raises(ValueError, match=r"need tikhonov >= 0 and threshold in \[0, 1\)"):
        estimate_mdf(op, img, blurred, tikhonov=-1)
    with pytest.raises(ValueError, match=r"need tikhonov >= 0 and threshold in \[0, 1\)"):
        estimate_mdf(op, img, blurred, threshold=1.0)
    with pytest.raises(ValueError, match=r"mdf has 2 weights but there are 3 poses"):
        connected_tail(np.zeros((3, 3), int), np.ones(2))
    with pytest.raises(ValueError, match=r"threshold must be in \[0, 1\), got 1.0"):
        connected_tail(np.zeros((2, 3), int), np.ones(2), threshold=1.0)
    with pytest.raises(ValueError, match=r"lam must be >= 0"):
        nonneg_lasso_gram(np.eye(2), np.ones(2), lam=-1)
    with pytest.raises(ValueError, match=r"grey \(H, W\) images"):
        image_gradients(np.zeros((4, 4, 3)))
    with pytest.raises(ValueError, match=r"C must be \(2, 2\)"):
        nonneg_lasso_gram(np.eye(3), np.ones(2))
    with pytest.raises(ValueError, match=r"border 6 leaves no pixel"):
        sample_pixels((10, 12), border=6)
