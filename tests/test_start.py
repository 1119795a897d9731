"""The uniform (L0-kernel) start of DL-BMD: kernel -> MDF, and the pipeline option."""

import cv2
import numpy as np
import pytest

from dualdeblur.blur import LensBlur
from dualdeblur.camera import Lens
from dualdeblur.pipeline import Settings, _carry, deblur
from dualdeblur.poses import PoseGrid, pose_grid
from dualdeblur.solve.start import kernel_to_mdf, pan_tilt_jacobian, uniform_start
from dualdeblur.synth import simulate


def _lens(w=96, h=64, f=120.0):
    return Lens(width=w, height=h, focal_px=f, principal_point=((w - 1) / 2, (h - 1) / 2))


def _grid(lens, blur=8):
    from dualdeblur.camera import Rig

    rig = Rig(narrow=lens, wide=lens, baseline=np.zeros(3), cor=np.zeros(3))
    return pose_grid(rig, blur, max_roll_px=0.5)


def test_pan_tilt_jacobian_is_the_focal_length_at_infinity():
    lens = _lens()
    jac = pan_tilt_jacobian(lens)
    # tilt (about x) moves the image vertically, pan (about y) horizontally, by f per radian
    np.testing.assert_allclose(np.abs(jac), [[0, 120], [120, 0]], atol=1e-3)


def test_pan_tilt_jacobian_grows_with_a_cor_behind_and_a_near_scene():
    lens = _lens()
    far = np.abs(pan_tilt_jacobian(lens, 1.0)).max()
    near = np.abs(pan_tilt_jacobian(lens, 1.0, cor=(0, 0, -0.5))).max()
    # X' = R (X - c) + c: a COR 0.5 m behind the lens adds (0.5 / Z) f of motion
    assert near == pytest.approx(far * 1.5, rel=1e-3)


def test_kernel_to_mdf_reproduces_the_kernel_as_the_centre_psf():
    lens = _lens()
    grid = _grid(lens)
    kernel = np.zeros((9, 9))
    kernel[4, 2:7] = [0.1, 0.2, 0.4, 0.2, 0.1]  # a horizontal line
    kernel[2, 6] = 0.2
    kernel /= kernel.sum()
    mdf = kernel_to_mdf(kernel, lens, grid)
    assert mdf.shape == (len(grid),) and mdf.sum() == pytest.approx(1) and mdf.min() >= 0
    assert np.all(grid.indices[mdf > 0, 2] == 0)  # no roll
    op = LensBlur(lens, np.full(lens.shape, np.inf, np.float32), grid.poses, mdf)
    c = (lens.width // 2, lens.height // 2)
    psf = op.psf([c], 4)[0]
    # the lattice is 1 px at the centre, up to the sub-pixel principal point of the even image
    psf_k = cv2.GaussianBlur(psf.astype(np.float64), (3, 3), 0.8)
    ker_k = cv2.GaussianBlur(kernel, (3, 3), 0.8)
    assert np.corrcoef(psf_k.ravel(), ker_k.ravel())[0, 1] > 0.95


def test_kernel_to_mdf_delta_kernel_is_the_identity():
    lens = _lens()
    grid = _grid(lens)
    kernel = np.zeros((5, 5))
    kernel[2, 2] = 1
    np.testing.assert_allclose(kernel_to_mdf(kernel, lens, grid), grid.delta(), atol=1e-12)


def test_kernel_to_mdf_off_grid_kernel_falls_back_to_the_delta():
    lens = _lens()
    tiny = PoseGrid(np.array([1 / 120, 1 / 120, 0.01]), np.zeros((1, 3), int))
    kernel = np.zeros((9, 9))
    kernel[0, 0] = 1  # 4 px away: outside a one-pose grid
    np.testing.assert_array_equal(kernel_to_mdf(kernel, lens, tiny), [1.0])


@pytest.mark.parametrize(
    "kernel, match",
    [
        (np.ones((4, 4)), r"kernel must be \(k, k\) with k odd"),
        (np.ones((3, 5)), r"kernel must be \(k, k\) with k odd"),
        (-np.ones((3, 3)), r"non-negative and not all zero"),
        (np.zeros((3, 3)), r"non-negative and not all zero"),
    ],
)
def test_kernel_to_mdf_rejects_bad_kernels(kernel, match):
    lens = _lens()
    with pytest.raises(ValueError, match=match):
        kernel_to_mdf(kernel, lens, _grid(lens))


def test_uniform_start_finds_a_horizontal_blur():
    from skimage import data

    sharp = cv2.resize(data.camera().astype(np.float32) / 255, (128, 96), cv2.INTER_AREA)
    kernel = np.zeros((9, 9), np.float32)
    kernel[4, :] = 1 / 9
    blurred = cv2.filter2D(sharp, -1, kernel, borderType=cv2.BORDER_REFLECT)
    st = uniform_start(blurred, 9)
    assert st.latent.shape == sharp.shape and st.latent.dtype == np.float32
    assert st.kernel_scale == 1.0 and st.seconds >= 0
    k = st.kernel
    # the mass spreads along the row, not the column
    rows, cols = np.indices(k.shape)
    var_x = np.sum(k * (cols - np.sum(k * cols)) ** 2)
    var_y = np.sum(k * (rows - np.sum(k * rows)) ** 2)
    assert var_x > 3 * var_y


def test_uniform_start_downscales_large_images():
    img = np.random.default_rng(0).random((64, 200)).astype(np.float32)
    st = uniform_start(img, 7, max_side=100)
    assert st.kernel_scale == pytest.approx(0.5)
    assert st.latent.shape == img.shape


def test_pipeline_with_the_uniform_start_runs_and_times_it():
    rng = np.random.default_rng(0)
    img = cv2.resize(rng.random((24, 32, 3)).astype(np.float32), (128, 96), cv2.INTER_CUBIC)
    depth = np.full((96, 128), 2.0, np.float32)
    cap = simulate(np.clip(img, 0, 1), depth, blur_px=4, rng=1, baseline=(0.03, 0, 0))
    s = Settings(n_scales=2, iterations=1, max_blur_px=6, start="uniform")
    res = deblur(cap.narrow, cap.wide, cap.rig, settings=s)
    assert res.timings["start"] > 0
    for k in ("narrow", "wide"):
        assert getattr(res, f"mdf_{k}").sum() == pytest.approx(1)
        assert np.all(np.isfinite(getattr(res, k)))


def test_carry_caps_the_pose_grid():
    lens = _lens()
    grid = _grid(lens, blur=8)
    # a broad bump of weight around a pose away from the identity
    d2 = np.sum((grid.indices - [-3, 2, 0]) ** 2 * [1, 1, 4], axis=1)
    w = np.exp(-d2 / 8.0)
    mdfs = {"narrow": w / w.sum(), "wide": w / w.sum()}
    free = _carry(grid, mdfs, grid.step, grid, Settings(max_poses=None))
    capped = _carry(grid, mdfs, grid.step, grid, Settings(max_poses=80))
    assert len(free) > 80 >= len(capped) >= 27
    # the heaviest pose survives the cap
    best = grid.indices[np.argmax(w)]
    assert np.any(np.all(capped.indices == best, axis=1))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(start="l1"), r"start must be 'shock' or 'uniform'"),
        (dict(max_poses=0), r"max_poses must be >= 1 or None"),
        (dict(mdf_constraint="lasso"), r"mdf_constraint must be 'simplex' or 'tikhonov'"),
    ],
)
def test_bad_start_settings(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Settings(**kwargs)
