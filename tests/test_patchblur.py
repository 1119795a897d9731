import numpy as np
import pytest
from scipy import ndimage

from dualdeblur.blur import LensBlur
from dualdeblur.camera import Lens
from dualdeblur.operators import BlurOperator, dot_test
from dualdeblur.patchblur import PatchBlur


def _shake(n=25, length=6e-3, seed=0):
    """Poses along a smooth random pan/tilt path (a camera shake), equal weights."""
    rng = np.random.default_rng(seed)
    steps = np.cumsum(rng.normal(0, 1, (n, 2)), axis=0)
    steps = ndimage.gaussian_filter1d(steps, 2, axis=0)
    steps -= steps[0]
    steps *= length / max(np.abs(steps).max(), 1e-12)
    return np.column_stack([steps, np.zeros(n)]), np.full(n, 1.0 / n)


def _texture(shape, seed=1):
    rng = np.random.default_rng(seed)
    img = ndimage.gaussian_filter(rng.random(shape), 1.5)
    return ((img - img.min()) / np.ptp(img)).astype(np.float32)


def _operator(depth=None, cor=(0.02, -0.01, 0.05), lens=None, seed=0):
    lens = lens or Lens(96, 72, 300.0, name="narrow")
    if depth is None:
        yy = np.linspace(0, 1, lens.height)[:, None]
        depth = np.broadcast_to(0.5 + 3.0 * yy, lens.shape).copy()  # a receding floor
    poses, mdf = _shake(seed=seed)
    return LensBlur(lens, depth, poses, mdf, np.asarray(cor))


def _psnr(a, b):
    return 10 * np.log10(1.0 / np.mean((a - b) ** 2))


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("channels", [None, 3])
@pytest.mark.parametrize(("stride", "ramp"), [(16, 16), (24, 8), (64, 32)])
def test_adjoint_is_the_exact_transpose(dtype, channels, stride, ramp):
    pb = PatchBlur(_operator(), stride=stride, ramp=ramp, layer_step_px=0.2)
    assert isinstance(pb, BlurOperator)
    assert pb.n_layers > 1  # the layers' masks are covered too
    assert dot_test(pb, channels=channels, dtype=dtype, rng=2) < 1e-5


def test_a_translation_is_reproduced_exactly():
    # a very long lens at infinite depth: every pose is a translation, the same everywhere
    lens = Lens(80, 60, 1e6, name="narrow")
    poses = np.array([[0, 0, 0], [2e-6, 0, 0], [2e-6, 3.5e-6, 0], [-1e-6, 5e-6, 0]])
    op = LensBlur(lens, np.full(lens.shape, np.inf, np.float32), poses, np.ones(4) / 4)
    img = _texture(lens.shape)
    pb = PatchBlur(op, stride=16, ramp=8)
    assert pb.n_layers == 1
    np.testing.assert_allclose(pb.forward(img), op.forward(img), atol=2e-5)


def test_close_to_the_exact_operator_and_closer_with_finer_patches_and_layers():
    op = _operator()
    img = _texture(op.shape)
    exact = op.forward(img)
    coarse = PatchBlur(op, stride=64, ramp=16, layer_step_px=2.0)
    fine = PatchBlur(op, stride=16, ramp=16, layer_step_px=0.1)
    assert fine.n_layers > coarse.n_layers
    p_coarse, p_fine = _psnr(coarse.forward(img), exact), _psnr(fine.forward(img), exact)
    assert p_fine > 45.0
    assert p_fine > p_coarse + 3.0
    # and far closer to the exact blur than the blurred image is to the sharp one
    assert p_coarse > _psnr(exact, img) + 10.0


def test_depth_layers_follow_the_depth_dependence():
    flat = PatchBlur(_operator(depth=np.full((72, 96), 2.0, np.float32)))
    assert flat.n_layers == 1
    no_offset = PatchBlur(_operator(cor=(0.0, 0.0, 0.0)))
    assert no_offset.n_layers == 1  # a rotation about the optical centre: no depth effect
    assert PatchBlur(_operator(), layer_step_px=0.1).n_layers > 2


def test_colour_is_blurred_channel_by_channel():
    op = _operator()
    pb = PatchBlur(op, stride=24, ramp=8)
    img = np.stack([_texture(op.shape, seed=s) for s in range(3)], axis=-1)
    out = pb.forward(img)
    for c in range(3):
        np.testing.assert_allclose(out[..., c], pb.forward(img[..., c]), atol=1e-6)


def test_columns_and_warps_are_the_exact_operators():
    op = _operator()
    pb = PatchBlur(op)
    img = _texture(op.shape)
    np.testing.assert_array_equal(
        pb.columns(img, [[3, 4], [50, 60]]), op.columns(img, [[3, 4], [50, 60]])
    )
    np.testing.assert_array_equal(pb.warp(img, 5), op.warp(img, 5))
    assert pb.reach() == op.reach()
    np.testing.assert_array_equal(pb.psf([[40, 30]], 8), op.psf([[40, 30]], 8))


def test_the_radius_holds_every_kernel():
    op = _operator()
    pb = PatchBlur(op, stride=16, ramp=8, layer_step_px=0.5)
    for q in pb.layer_q:
        d = pb._offsets(pb._centres, q) - pb._shift
        assert np.abs(d).max() + 1 <= pb.radius


def test_errors():
    op = _operator()
    with pytest.raises(TypeError, match="op must be a dualdeblur.blur.LensBlur"):
        PatchBlur("blur")
    with pytest.raises(ValueError, match="stride must be an integer >= 4 pixels, got 2"):
        PatchBlur(op, stride=2)
    with pytest.raises(
        ValueError, match=r"ramp must be an integer in \[1, stride=16\] pixels, got 17"
    ):
        PatchBlur(op, stride=16, ramp=17)
    with pytest.raises(ValueError, match="layer_step_px must be > 0, got 0"):
        PatchBlur(op, layer_step_px=0)
    with pytest.raises(ValueError, match="max_layers must be an integer >= 1, got 0"):
        PatchBlur(op, max_layers=0)
    with pytest.raises(
        ValueError, match=r"image must be \(72, 96\) \(H, W\) or \(H, W, C\), got shape \(72, 95\)"
    ):
        PatchBlur(op).forward(np.zeros((72, 95), np.float32))
    with pytest.raises(ValueError, match="adjoint input must be"):
        PatchBlur(op).adjoint(np.zeros((5,), np.float32))
