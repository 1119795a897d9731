import math

import numpy as np
import pytest

from dualdeblur.geometry import map_pixels
from dualdeblur.poses import (
    PoseGrid,
    carry_support,
    grid_steps,
    merge_poses,
    pose_grid,
    splat_to_grid,
)


def test_one_step_is_about_one_pixel_on_the_longer_lens(small_rig):
    step = grid_steps(small_rig)
    lens = small_rig.narrow  # 80 px focal > 40 px
    c = [lens.principal_point]
    for axis in (0, 1):
        pose = np.zeros((1, 3))
        pose[0, axis] = step[axis]
        d = map_pixels(c, np.inf, pose, lens.K)[0, 0] - np.array(c[0])
        assert np.hypot(*d) == pytest.approx(1.0, rel=1e-3)
    corner = [[0.0, 0.0]]
    d = map_pixels(corner, np.inf, [[0, 0, step[2]]], lens.K)[0, 0]
    assert np.hypot(*d) == pytest.approx(1.0, rel=3e-2)  # corner 39.3 px, r = 40


def test_grid_range_follows_blur_and_scale(small_rig):
    g = pose_grid(small_rig, 3.2)
    assert len(g) == 9 * 9 * 9
    assert g.identity_index() >= 0
    g2 = pose_grid(small_rig, 3.2, scale=0.5, max_roll_px=0)
    assert len(g2) == 5 * 5 * 1
    np.testing.assert_allclose(g2.step, 2 * g.step)


def test_delta_and_lookup(small_rig):
    g = pose_grid(small_rig, 1)
    d = g.delta()
    assert d.sum() == 1 and d[g.identity_index()] == 1
    pos = g.lookup([[1, -1, 0], [5, 5, 5]])
    assert pos[1] == -1 and np.array_equal(g.indices[pos[0]], [1, -1, 0])


def test_linear_splat_preserves_mass_and_mean(small_rig, rng):
    g = pose_grid(small_rig, 4)
    poses = rng.uniform(-2.5, 2.5, (50, 3)) * g.step
    w = rng.random(50)
    m = splat_to_grid(poses, w, g)
    assert m.sum() == pytest.approx(w.sum())
    np.testing.assert_allclose(m @ g.poses, w @ poses, rtol=1e-10)
    n = splat_to_grid(poses, w, g, mode="nearest")
    assert n.sum() == pytest.approx(w.sum())
    with pytest.raises(ValueError, match=r"mode must be"):
        splat_to_grid(poses, w, g, mode="cubic")


def test_carry_support_to_a_finer_scale(small_rig):
    coarse = pose_grid(small_rig, 6, scale=0.5)
    fine_full = pose_grid(small_rig, 6, scale=1 / math.sqrt(2))
    mdf = np.zeros(len(coarse))
    hits = coarse.lookup([[0, 0, 0], [1, 0, 0], [2, 1, 0]])
    mdf[hits] = [0.5, 0.3, 0.2]
    new, w = carry_support(coarse, mdf, fine_full.step, dilation=1, bounds=fine_full)
    assert w.sum() == pytest.approx(1.0)
    np.testing.assert_allclose(w @ new.poses, mdf @ coarse.poses, atol=1e-12)
    assert len(new) < len(fine_full)
    assert new.identity_index() >= 0
    # every active coarse pose has its whole dilated neighbourhood in the new grid
    c = np.rint(coarse.poses[hits] / fine_full.step).astype(int)
    for offs in ([1, 1, 1], [-1, 0, 1]):
        assert np.all(new.lookup(c + offs) >= 0)


def test_carry_support_errors(small_rig):
    g = pose_grid(small_rig, 1)
    with pytest.raises(ValueError, match=r"mdf has 3 entries but the grid has"):
        carry_support(g, np.ones(3), g.step)
    with pytest.raises(ValueError, match=r"dilation must be >= 0"):
        carry_support(g, g.delta(), g.step, dilation=-1)


def test_bad_grid_inputs(small_rig):
    with pytest.raises(ValueError, match=r"max_blur_px must be >= 0"):
        pose_grid(small_rig, -1)
    with pytest.raises(ValueError, match=r"steps must be > 0"):
        PoseGrid(np.array([0.0, 1, 1]), np.zeros((1, 3)))
    g = PoseGrid(np.ones(3), np.array([[1, 0, 0]]))
    with pytest.raises(ValueError, match=r"does not contain the identity"):
        g.identity_index()


def test_merge_poses_keeps_mass_and_cell_means(small_rig, rng):
    grid = pose_grid(small_rig, 6.0, max_roll_px=0.0)
    w = rng.random(len(grid)) * (rng.random(len(grid)) > 0.3)
    step = grid.step
    # one lattice step per cell: nothing merges (zero weights dropped)
    p1, w1 = merge_poses(grid.poses, w, step)
    assert len(w1) == np.count_nonzero(w)
    np.testing.assert_allclose(np.sort(w1), np.sort(w[w > 0]))
    # 2 x 2 steps on pan/tilt: about a quarter of the poses, mass and mean pose kept
    p2, w2 = merge_poses(grid.poses, w, 2 * step)
    side = int(np.ptp(grid.indices[:, 0])) + 1
    assert len(w2) <= ((side + 2) // 2) ** 2 < 0.5 * np.count_nonzero(w)
    assert w2.sum() == pytest.approx(w.sum())
    np.testing.assert_allclose(w2 @ p2 / w2.sum(), w @ grid.poses / w.sum(), atol=1e-12)
    # every merged pose lies within one cell (2 steps) of each of its members
    d = np.abs(p2[:, None, :2] - grid.poses[None, w > 0, :2]).max(axis=2)
    assert np.all(d.min(axis=1) < 2 * step[0])


def test_merge_poses_errors():
    with pytest.raises(ValueError, match="need one weight per pose: 2 poses, 3 weights"):
        merge_poses(np.zeros((2, 3)), np.ones(3), np.ones(3))
    with pytest.raises(ValueError, match="weights must be finite and non-negative"):
        merge_poses(np.zeros((2, 3)), np.array([1.0, -1.0]), np.ones(3))
    with pytest.raises(ValueError, match="cell sizes must be > 0 radians"):
        merge_poses(np.zeros((2, 3)), np.ones(2), np.array([1.0, 0.0, 1.0]))
