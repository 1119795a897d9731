import numpy as np
import pytest

from dualdeblur.camera import Lens
from dualdeblur.geometry import (
    homography,
    lens_cor,
    map_pixels,
    pan_tilt_jacobian,
    pixel_grid,
    rotation_matrices,
    splat_depth,
    unmap_pixels,
)

K = np.array([[80.0, 0, 31.5], [0, 80.0, 23.5], [0, 0, 1]])


def _reference_map(x, Z, rotvec, cor):
    """Eq. 4 computed the long way, in 3D: X = Z K^-1 x, X' = R (X - c) + c."""
    R = rotation_matrices(rotvec)
    X = Z * (np.linalg.inv(K) @ np.array([x[0], x[1], 1.0]))
    Xp = R @ (X - cor) + cor
    xp = K @ Xp
    return xp[:2] / xp[2], Xp[2]


def test_rotation_matrices_identity_and_shape_errors():
    np.testing.assert_allclose(rotation_matrices(np.zeros((2, 3))), np.stack([np.eye(3)] * 2))
    with pytest.raises(ValueError, match=r"poses must be \(N, 3\) rotation vectors"):
        rotation_matrices(np.zeros((2, 4)))


def test_map_pixels_matches_3d_construction(rng):
    cor = np.array([0.05, 0.1, -0.2])
    poses = rng.normal(0, 0.02, (5, 3))
    pix = rng.uniform(0, 60, (7, 2))
    Z = rng.uniform(0.3, 3.0, 7)
    out = map_pixels(pix, Z, poses, K, cor)
    assert out.shape == (5, 7, 2)
    for n in range(5):
        for m in range(7):
            ref, _ = _reference_map(pix[m], Z[m], poses[n], cor)
            np.testing.assert_allclose(out[n, m], ref, rtol=1e-10, atol=1e-9)


def test_unmap_is_the_exact_inverse_given_the_moved_depth(rng):
    cor = np.array([0.05, 0.1, -0.2])
    poses = rng.normal(0, 0.02, (4, 3))
    pix = rng.uniform(0, 60, (6, 2))
    Z = rng.uniform(0.3, 3.0, 6)
    for n in range(4):
        for m in range(6):
            xp, Zp = _reference_map(pix[m], Z[m], poses[n], cor)
            back = unmap_pixels(xp[None], Zp, poses[n : n + 1], K, cor)[0, 0]
            np.testing.assert_allclose(back, pix[m], atol=1e-9)


def test_no_cor_no_baseline_is_the_depth_invariant_homography(rng):
    poses = rng.normal(0, 0.02, (3, 3))
    pix = rng.uniform(0, 60, (5, 2))
    a = map_pixels(pix, 0.4, poses, K)
    b = map_pixels(pix, 40.0, poses, K)
    np.testing.assert_allclose(a, b, atol=1e-12)
    H = homography(K, poses)
    h = np.c_[pix, np.ones(5)] @ np.transpose(H, (0, 2, 1))
    np.testing.assert_allclose(a, h[..., :2] / h[..., 2:], atol=1e-10)


def test_depth_at_infinity_is_the_homography(rng):
    poses = rng.normal(0, 0.02, (3, 3))
    pix = rng.uniform(0, 60, (5, 2))
    cor = np.array([0.0, 0.1, -0.1])
    at_inf = map_pixels(pix, np.inf, poses, K, cor)
    np.testing.assert_allclose(at_inf, map_pixels(pix, 1, poses, K))


def test_rotation_about_y_moves_the_centre_by_f_theta():
    theta = 0.01
    out = map_pixels([[31.5, 23.5]], 2.0, [[0.0, theta, 0.0]], K)
    assert out[0, 0, 0] - 31.5 == pytest.approx(80.0 * np.tan(theta))
    assert out[0, 0, 1] == pytest.approx(23.5)


def test_cor_parallax_scales_with_inverse_depth():
    """A COR behind the lens turns a pan into a pan plus a depth-dependent shift."""
    theta, cz = 0.02, -0.2
    cor = np.array([0.0, 0.0, cz])
    x0 = [[31.5, 23.5]]
    d = {Z: map_pixels(x0, Z, [[0, theta, 0]], K, cor)[0, 0, 0] for Z in (0.5, 1.0, 2.0)}
    # small-angle prediction: extra shift = -f * sin(theta) * cz / Z
    for Z1, Z2 in [(0.5, 1.0), (1.0, 2.0)]:
        pred = -80.0 * np.sin(theta) * cz * (1 / Z1 - 1 / Z2)
        assert d[Z1] - d[Z2] == pytest.approx(pred, rel=0.02)


def test_lens_cor_adds_baseline():
    np.testing.assert_allclose(lens_cor([0, 0.1, 0], [0.01, 0, 0]), [0.01, 0.1, 0])
    np.testing.assert_allclose(lens_cor([0, 0.1, 0]), [0, 0.1, 0])


def test_bad_depth_and_shapes():
    with pytest.raises(ValueError, match=r"depth must be > 0"):
        map_pixels([[1.0, 2.0]], np.nan, [[0, 0, 0]], K)
    with pytest.raises(ValueError, match=r"one depth per pixel"):
        map_pixels([[1.0, 2.0], [3, 4]], [1.0, 2.0, 3.0], [[0, 0, 0]], K)


def test_pixel_grid_is_row_major_xy():
    g = pixel_grid(2, 3)
    np.testing.assert_array_equal(g[:4], [[0, 0], [1, 0], [2, 0], [0, 1]])


def test_pan_tilt_jacobian_is_the_focal_length_at_infinity():
    lens = Lens(width=96, height=64, focal_px=120.0)
    jac = pan_tilt_jacobian(lens)
    # tilt (about x) moves the image vertically, pan (about y) horizontally, by f per radian
    np.testing.assert_allclose(np.abs(jac), [[0, 120], [120, 0]], atol=1e-3)


def test_pan_tilt_jacobian_grows_with_a_cor_behind_and_a_near_scene():
    lens = Lens(width=96, height=64, focal_px=120.0)
    far = np.abs(pan_tilt_jacobian(lens, 1.0)).max()
    near = np.abs(pan_tilt_jacobian(lens, 1.0, cor=(0, 0, -0.5))).max()
    # X' = R (X - c) + c: a COR 0.5 m behind the lens adds (0.5 / Z) f of motion
    assert near == pytest.approx(far * 1.5, rel=1e-3)


def test_splat_depth_with_a_rotation_is_the_3d_construction():
    from dualdeblur.camera import Lens

    rng = np.random.default_rng(4)
    src = Lens(40, 30, 50.0)
    view = Lens(64, 48, 70.0)
    rot = np.radians([1.5, -2.0, 4.0])
    b = np.array([0.02, -0.01, 0.0])
    depth = rng.uniform(0.8, 3.0, src.shape)
    z = splat_depth(depth, src.K, view.K, view.shape, b, rotation=rot)
    # each source pixel, moved in 3-D and projected, finds its own depth in a 2x2 cell
    ys, xs = np.mgrid[0:30, 0:40]
    X = (
        depth.ravel()[:, None]
        * (np.linalg.inv(src.K) @ np.stack([xs.ravel(), ys.ravel(), np.ones(1200)])).T
    )
    Y = X @ rotation_matrices(rot).T + b
    p = Y @ view.K.T
    u, v = p[:, 0] / p[:, 2], p[:, 1] / p[:, 2]
    inside = (u >= 0) & (u < 63) & (v >= 0) & (v < 47)
    assert inside.sum() > 1000
    cell = z[np.floor(v[inside]).astype(int), np.floor(u[inside]).astype(int)]
    # the z-buffer keeps the nearest: never farther than the point's own view depth
    assert np.all(cell <= Y[inside, 2] + 1e-9)
    assert np.median(np.abs(cell - Y[inside, 2]) / Y[inside, 2]) < 0.05
    # no rotation: the parallel formula, exactly
    np.testing.assert_array_equal(
        splat_depth(depth, src.K, view.K, view.shape, b),
        splat_depth(depth, src.K, view.K, view.shape, b, rotation=np.zeros(3)),
    )
