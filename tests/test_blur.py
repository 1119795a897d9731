import cv2
import numpy as np
import pytest

from dualdeblur.blur import LensBlur, WarpAdjoint, bilinear_sample, bilinear_splat, remap_points
from dualdeblur.camera import Lens, RigError
from dualdeblur.operators import BlurOperator, dot_test


def _operator(rng, *, n=9, cor=(0.03, 0.08, -0.1), spread=0.04, depth=None, lens=None):
    lens = lens or Lens(64, 48, 80.0, name="narrow")
    if depth is None:
        depth = rng.uniform(0.4, 2.0, lens.shape)
    poses = rng.normal(0, spread, (n, 3))
    mdf = rng.random(n)
    return LensBlur(lens, depth, poses, mdf, np.asarray(cor))


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("channels", [None, 3])
def test_dot_test(dtype, channels):
    rng = np.random.default_rng(7)
    # large rotations push samples past the border: the replicated border is covered too
    op = _operator(rng, spread=0.1)
    assert isinstance(op, BlurOperator)
    assert dot_test(op, channels=channels, dtype=dtype, rng=3) < 1e-5


def test_dot_test_sees_a_wrong_adjoint(rng):
    op = _operator(rng, spread=0.1)
    # the fast adjoint is approximate: the dot test must tell it from the exact one
    assert dot_test(WarpAdjoint(op), rng=3) > 1e-4
    assert isinstance(WarpAdjoint(op), BlurOperator)


def test_identity_pose_is_the_identity(rng):
    lens = Lens(64, 48, 80.0)
    op = LensBlur(
        lens, rng.uniform(0.4, 2, lens.shape), np.zeros((1, 3)), [1.0], np.array([0.1, 0.1, -0.1])
    )
    x = rng.random((48, 64, 3)).astype(np.float32)
    np.testing.assert_array_equal(op.forward(x), x)
    np.testing.assert_allclose(op.adjoint(x), x, atol=1e-6)


def test_without_cor_and_baseline_it_is_a_homography_and_depth_invariant(rng):
    lens = Lens(64, 48, 80.0)
    poses = rng.normal(0, 0.02, (4, 3))
    mdf = rng.random(4)
    x = rng.random((48, 64)).astype(np.float32)
    near = LensBlur(lens, np.full(lens.shape, 0.3), poses, mdf)
    far = LensBlur(lens, rng.uniform(1, 50, lens.shape), poses, mdf)
    np.testing.assert_allclose(near.forward(x), far.forward(x), atol=1e-5)
    # equivalence with OpenCV's homography warp, pose by pose
    from dualdeblur.geometry import homography

    for i, H in enumerate(homography(lens.K, poses)):
        ref = cv2.warpPerspective(
            x, H, (64, 48), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
        )
        np.testing.assert_allclose(near.warp(x, i)[2:-2, 2:-2], ref[2:-2, 2:-2], atol=2e-3)


def test_psf_changes_with_depth_as_eq4_predicts():
    """Pan theta about a COR cz behind the lens: PSF shifts by -f sin(theta) cz (1/Z1 - 1/Z2)."""
    lens = Lens(65, 49, 80.0)  # principal point (32, 24): both pixels 16 px off-centre
    theta, cz = 0.05, -0.4
    thetas = np.linspace(0, theta, 13)
    poses = np.c_[np.zeros(13), thetas, np.zeros(13)]
    mdf = np.full(13, 1 / 13)
    depth = np.full(lens.shape, 2.0)
    depth[:, :32] = 0.5
    op = LensBlur(lens, depth, poses, mdf, np.array([0.0, 0.0, cz]))
    k = op.psf([[16, 24], [48, 24]], radius=10)
    r = np.arange(-10, 11)
    cx = [(kk.sum(0) * r).sum() / kk.sum() for kk in k]
    # prediction from the small-angle COR term, independent of the implementation
    pan = np.mean(80 * np.tan(thetas))
    par = -80 * np.mean(np.sin(thetas)) * cz
    # 16 px off-centre the small-angle terms grow by (1 + (16/80)^2) = 4 %
    assert cx[0] == pytest.approx(pan + par / 0.5, rel=0.05)
    assert cx[1] == pytest.approx(pan + par / 2.0, rel=0.05)
    assert cx[0] - cx[1] == pytest.approx(par * (1 / 0.5 - 1 / 2.0), rel=0.05)
    assert cx[0] - cx[1] > 1.0  # nearer -> longer blur


def test_pan_moves_the_image_centre_by_f_theta():
    lens = Lens(65, 49, 80.0)
    theta = 0.05
    op = LensBlur(lens, np.full(lens.shape, 1.0), np.array([[0.0, theta, 0.0]]), [1.0])
    img = np.zeros(lens.shape, np.float32)
    img[24, 32] = 1.0
    out = op.forward(img)
    ys, xs = np.nonzero(out > 1e-6)
    cx = (out[ys, xs] * xs).sum() / out.sum()
    assert cx - 32 == pytest.approx(80 * theta, abs=0.1)


def test_columns_reproduce_the_blur(rng):
    op = _operator(rng)
    x = rng.random((48, 64)).astype(np.float32)
    A = op.columns(x)
    np.testing.assert_allclose(A @ op.mdf, op.forward(x).ravel(), atol=1e-4)
    pix = np.array([[0, 0], [63, 47], [10, 20]])
    sub = op.columns(x, pix)
    flat = pix[:, 1] * 64 + pix[:, 0]
    np.testing.assert_allclose(sub, A[flat], atol=1e-6)
    rgb = rng.random((48, 64, 3)).astype(np.float32)
    assert op.columns(rgb, pix).shape == (3, 3, 9)


def test_psf_is_the_blur_of_a_point_at_constant_depth(rng):
    lens = Lens(64, 48, 80.0)
    op = _operator(rng, spread=0.03, depth=np.full(lens.shape, 0.8), lens=lens)
    img = np.zeros(lens.shape, np.float32)
    img[24, 32] = 1.0
    blurred = op.forward(img)[24 - 10 : 24 + 11, 32 - 10 : 32 + 11]
    k = op.psf([[32, 24]], 10)[0]
    assert k.sum() == pytest.approx(op.mdf.sum(), rel=1e-5)
    # both spread the same mass around the same centroid (bilinear kernels differ slightly)
    r = np.arange(-10, 11)
    for a in (0, 1):
        ca = (blurred.sum(a) * r).sum() / blurred.sum()
        cb = (k.sum(a) * r).sum() / k.sum()
        assert ca == pytest.approx(cb, abs=0.1)


def test_with_mdf_shares_maps_and_is_new(rng):
    op = _operator(rng)
    x = rng.random((48, 64)).astype(np.float32)
    op.forward(x)
    op2 = op.with_mdf(np.ones(9) / 9)
    assert op2 is not op and op2._cache is op._cache
    np.testing.assert_allclose(
        op2.forward(x), op.columns(x).mean(axis=1).reshape(48, 64), atol=1e-5
    )


def test_bilinear_splat_is_adjoint_of_sample(rng):
    img = rng.random((20, 30))
    pts = rng.uniform(-3, 33, (40, 2))
    v = rng.random(40)
    lhs = np.dot(bilinear_sample(img, pts), v)
    rhs = np.vdot(img, bilinear_splat(v, pts, (20, 30)))
    assert lhs == pytest.approx(rhs, rel=1e-5)


def test_errors(rng):
    lens = Lens(64, 48, 80.0, name="wide")
    good = np.ones(lens.shape)
    with pytest.raises(ValueError, match=r"depth map is 48x64 but the wide lens is 64x48"):
        LensBlur(lens, np.ones((64, 48)), np.zeros((1, 3)), [1.0])
    bad = good.copy()
    bad[3, 3] = np.nan
    with pytest.raises(ValueError, match=r"fill unknown depth first"):
        LensBlur(lens, bad, np.zeros((1, 3)), [1.0])
    with pytest.raises(ValueError, match=r"mdf has 2 weights but there are 1 poses"):
        LensBlur(lens, good, np.zeros((1, 3)), [1.0, 2.0])
    with pytest.raises(ValueError, match=r"mdf must be finite and non-negative"):
        LensBlur(lens, good, np.zeros((1, 3)), [-1.0])
    op = LensBlur(lens, good, np.zeros((1, 3)), [1.0])
    with pytest.raises(RigError, match=r"image is 60x40 pixels but the rig's wide lens is 64x48"):
        op.forward(np.zeros((40, 60)))
    with pytest.raises(ValueError, match=r"PSF pixels must lie inside"):
        op.psf([[100, 0]], 3)


def test_warp_adjoint_approximates_the_exact_adjoint(rng):
    lens = Lens(96, 64, 100.0)
    depth = np.full(lens.shape, 1.0)
    depth[:, 48:] = 0.6
    th = np.linspace(0, 1, 7)
    poses = np.c_[0.03 * th, 0.04 * th, 0.005 * th]
    op = LensBlur(lens, depth, poses, np.full(7, 1 / 7), np.array([0, 0.05, -0.1]))
    import cv2 as _cv2

    g = _cv2.GaussianBlur(rng.random((64, 96)).astype(np.float32), (0, 0), 2)
    exact, fast = op.adjoint(g), op.adjoint_warp(g)
    inner = (slice(8, -8), slice(8, -8))
    rel = np.linalg.norm((exact - fast)[inner]) / np.linalg.norm(exact[inner])
    assert rel < 0.03
    from dualdeblur.blur import WarpAdjoint

    w = WarpAdjoint(op)
    np.testing.assert_array_equal(w.forward(g), op.forward(g))
    assert w.shape == op.shape


def test_remap_points_in_several_remaps_matches_bilinear_sample(rng, monkeypatch):
    """More points than one remap's map holds (SHRT_MAX rows): split, same samples."""
    import dualdeblur.blur as B

    monkeypatch.setattr(B, "_REMAP_LAYOUT", (16, 3))  # 48 points per remap
    img = rng.random((20, 30, 3)).astype(np.float32)
    pts = rng.uniform(-2, 31, (350, 2))  # 350 points: 8 remaps, the last one partial
    np.testing.assert_allclose(remap_points(img, pts), bilinear_sample(img, pts), atol=2e-5)


def test_remap_points_matches_bilinear_sample(rng):
    # a smooth 2-channel image (like the gradients the MDF step samples)
    img = cv2.GaussianBlur(rng.random((48, 64, 2)).astype(np.float32), (0, 0), 2.0)
    pts = np.stack([rng.uniform(-4, 68, (3, 5000)), rng.uniform(-4, 52, (3, 5000))], axis=-1)
    ref = bilinear_sample(img, pts)
    out = remap_points(img, pts)  # 15000 points: more than one row of the map layout
    assert out.shape == ref.shape == (3, 5000, 2) and out.dtype == np.float32
    # float weights (OpenCV's 2-channel path would quantise positions to 1/32 pixel)
    np.testing.assert_allclose(out, ref, atol=2e-5)
    grey = remap_points(img[..., 0], pts[0])
    assert grey.shape == (5000,)
    np.testing.assert_allclose(grey, ref[0, :, 0], atol=2e-5)
    rgb = rng.random((48, 64, 3)).astype(np.float32)  # not smooth: any quantisation shows
    np.testing.assert_allclose(remap_points(rgb, pts), bilinear_sample(rgb, pts), atol=2e-5)


def test_merging_neighbouring_poses_barely_changes_the_blur(rng):
    from dualdeblur.poses import merge_poses

    lens = Lens(64, 48, 80.0, name="narrow")
    step = np.array([1 / 80, 1 / 80, 1.0])  # one pixel per pan/tilt step
    walk = np.cumsum(rng.integers(-1, 2, (40, 2)), axis=0)  # a lattice path, ~1 px a step
    idx = np.unique(np.concatenate([walk, walk + [1, 0]]), axis=0)
    poses = np.column_stack([idx * step[:2], np.zeros(len(idx))])
    mdf = rng.random(len(idx))
    depth = rng.uniform(0.8, 2.0, lens.shape)
    x = cv2.GaussianBlur(rng.random((48, 64)).astype(np.float32), (0, 0), 1.0)
    exact = LensBlur(lens, depth, poses, mdf, np.array([0.0, 0.05, -0.1]))
    mp, mw = merge_poses(poses, mdf, 2 * step)
    merged = LensBlur(lens, depth, mp, mw, np.array([0.0, 0.05, -0.1]))
    assert len(mw) < 0.6 * len(mdf)
    b, bm = exact.forward(x), merged.forward(x)
    # the change is a small fraction of what the blur does to the image
    assert np.linalg.norm(bm - b) < 0.1 * np.linalg.norm(b - x)


def test_map_pool_recycles_the_maps_of_a_released_operator(rng):
    from dualdeblur.blur import MapPool

    pool = MapPool()
    lens = Lens(64, 48, 80.0)
    depth = rng.uniform(0.5, 2.0, lens.shape)
    poses, mdf = rng.normal(0, 0.01, (5, 3)), rng.random(5)
    x = rng.random((48, 64)).astype(np.float32)
    ref = LensBlur(lens, depth, poses, mdf, np.array([0.0, 0.05, -0.1])).forward(x)
    op = LensBlur(lens, depth, poses, mdf, np.array([0.0, 0.05, -0.1]), pool=pool)
    np.testing.assert_array_equal(op.forward(x), ref)
    assert len(pool) == 1  # the scratch denominator, reused for every map
    op.release()
    assert len(pool) == 1 + 2 * 5 and op.with_mdf(mdf)._cache.keys() == {"inv_depth"}
    # a new operator (another depth) refills the same buffers and is still right
    depth2 = rng.uniform(0.5, 2.0, lens.shape)
    ref2 = LensBlur(lens, depth2, poses, mdf, np.array([0.0, 0.05, -0.1])).forward(x)
    op2 = LensBlur(lens, depth2, poses, mdf, np.array([0.0, 0.05, -0.1]), pool=pool)
    np.testing.assert_array_equal(op2.forward(x), ref2)
    assert len(pool) == 1
    # released operators keep working
    np.testing.assert_array_equal(op.forward(x), ref)


def test_forward_strip_by_strip_equals_the_whole_image(rng, monkeypatch):
    import dualdeblur.blur as blur_module

    op = _operator(rng, spread=0.03)
    x = rng.random((48, 64, 3)).astype(np.float32)
    whole = op.forward(x)
    whole_adj = op.adjoint_warp(x)
    monkeypatch.setattr(blur_module, "_STRIP_BYTES", 20 * 64 * 16)  # 20-row strips (3 of them)
    np.testing.assert_array_equal(op.forward(x), whole)
    np.testing.assert_array_equal(op.adjoint_warp(x), whole_adj)


# ------------------------------------------------------- lenses that are not parallel
def test_rotated_rig_blur_is_the_shaken_rotated_lens():
    """One shake pose Q on a rig whose narrow lens is turned by R (COR at the wide lens):
    the narrow operator's image equals the narrow view rendered at pose R Q directly."""
    from scipy.spatial.transform import Rotation

    from dualdeblur.synth import make_rig, render_view

    rng = np.random.default_rng(5)
    small = rng.random((24, 32, 3)).astype(np.float32)
    src = cv2.resize(small, (256, 192), interpolation=cv2.INTER_CUBIC).clip(0, 1)
    dep = np.full((192, 256), 1.5, np.float32)
    R = np.radians([4.0, 0.0, 0.0])
    q = np.radians([[0.0, 3.0, 0.0]])  # a pan in the wide frame
    rig = make_rig("narrow-narrow", (96, 72), rotation=R, cor=(0.0, 0.0, 0.0))
    K_src = Lens.from_mm35(256, 192, 26.0).K
    view, z, _ = render_view(src, dep, K_src, rig.narrow, rig.baseline, rotation=R)
    # the rig turned by Q about the wide lens: the narrow frame is R Q (X) + b
    RQ = (Rotation.from_rotvec(R) * Rotation.from_rotvec(q[0])).as_rotvec()
    shaken, _, _ = render_view(src, dep, K_src, rig.narrow, rig.baseline, rotation=RQ)
    op = LensBlur.from_rig(rig, "narrow", z, q, [1.0], cache_maps=False)
    inner = (slice(10, -10), slice(10, -10))

    def err(img):
        return float(np.mean(np.abs(img - shaken)[inner]))

    assert err(op.forward(view)) < 0.01
    # the same pose without the conjugation (the wide frame's q in the narrow lens) is worse
    plain = LensBlur(rig.narrow, z, q, [1.0], rig.lens_cor("narrow"), cache_maps=False)
    assert err(plain.forward(view)) > 1.3 * err(op.forward(view))


def test_rotated_rig_operator_passes_the_dot_test():
    from dualdeblur.synth import make_rig

    rng = np.random.default_rng(2)
    rig = make_rig("narrow-wide", (64, 48), rotation=np.radians([0.5, -1.0, 0.7]))
    rig = rig.with_cor([0.02, 0.1, -0.15])
    op = LensBlur.from_rig(
        rig, "narrow", rng.uniform(0.5, 2.0, (48, 64)), rng.normal(0, 0.02, (7, 3)), rng.random(7)
    )
    assert dot_test(op, rng=1) < 1e-5
