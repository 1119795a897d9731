import math

import numpy as np
import pytest

from dualdeblur.geometry import map_pixels
from dualdeblur.poses import PoseGrid, carry_support, grid_steps, pose_grid, splat_to_grid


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
