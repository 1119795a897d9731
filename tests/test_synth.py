"""Tests for dualdeblur.synth: rendering views, simulated captures, capture folders."""

import cv2
import numpy as np
import pytest

from dualdeblur.blur import LensBlur
from dualdeblur.camera import LENSES, Lens, read_rig
from dualdeblur.synth import (
    make_rig,
    psnr,
    read_capture,
    render_view,
    simulate,
    unconstrained_setup,
    write_capture,
)


def _texture(h, w, seed=0):
    rng = np.random.default_rng(seed)
    t = rng.random((h // 4, w // 4, 3)).astype(np.float32)
    return cv2.resize(t, (w, h), interpolation=cv2.INTER_CUBIC).clip(0, 1)


def _two_layer(h=96, w=128):
    img = _texture(h, w)
    depth = np.full((h, w), 2.0, np.float32)
    depth[30:70, 40:80] = 0.5
    return img, depth


def test_zero_baseline_half_focal_is_the_area_downsampled_source():
    img = _texture(96, 128)
    K_s = Lens(128, 96, 100.0).K
    view, z, occ = render_view(img, np.full((96, 128), 1.0, np.float32), K_s, Lens(64, 48, 50.0))
    ref = cv2.resize(img, (64, 48), interpolation=cv2.INTER_AREA)
    assert np.abs(view - ref)[2:-2, 2:-2].max() < 1e-4
    assert not occ.any() and np.allclose(z, 1.0)


def test_baseline_shifts_a_plane_by_f_b_over_z():
    img = _texture(96, 128)
    K_s = Lens(128, 96, 100.0).K
    Z, b = 0.5, 0.01  # disparity f b / Z = 2 px
    view, _, _ = render_view(
        img, np.full((96, 128), Z, np.float32), K_s, Lens(128, 96, 100.0), baseline=(b, 0, 0)
    )
    np.testing.assert_allclose(view[:, 10:-10], img[:, 8:-12], atol=1e-5)


def test_occlusion_leaves_a_flagged_strip_of_the_predicted_width():
    img, depth = _two_layer()
    K_s = Lens(128, 96, 100.0).K
    b = 0.02  # disparities 4 px (near) and 1 px (far): 3 px disoccluded beside the square
    view, z, occ = render_view(img, depth, K_s, Lens(128, 96, 100.0), baseline=(b, 0, 0))
    row = occ[50]
    cols = np.flatnonzero(row[20:110]) + 20
    assert len(cols) == pytest.approx(3, abs=1)
    assert 40 <= cols.min() <= 46  # left edge of the square, seen from the shifted lens
    assert z[50, 60] == pytest.approx(0.5) and z[50, 10] == pytest.approx(2.0)
    assert np.all(np.isfinite(view))


def test_narrow_view_never_upsamples():
    img, depth = _two_layer()
    with pytest.raises(ValueError, match=r"would upsample the source"):
        render_view(img, depth, Lens(128, 96, 100.0).K, Lens(128, 96, 150.0, name="narrow"))


def test_simulate_blurs_measurably_and_keeps_truth():
    img, depth = _two_layer()
    cap = simulate(img, depth, blur_px=6, rng=1, noise=0.0)
    t = cap.truth
    assert cap.narrow.shape == (48, 64, 3) and cap.wide.shape == (48, 64, 3)
    # seeded: the same capture every run; the narrow lens (twice the focal
    # length) is blurred more than the wide one
    expected = {"narrow": 20.537, "wide": 20.892}
    for which in LENSES:
        p = psnr(getattr(cap, which), getattr(t, which))
        assert p == pytest.approx(expected[which], abs=0.05)
        assert t.info[f"psnr_blurred_{which}"] == pytest.approx(p)
    assert t.mdf_narrow.sum() == pytest.approx(1) and t.mdf_wide.sum() == pytest.approx(1)
    np.testing.assert_allclose(t.mdf_narrow, t.mdf_wide)  # equal windows -> equal MDFs
    assert t.info["extent_px_narrow"] == pytest.approx(6)
    assert cap.rig.narrow.focal_px == pytest.approx(2 * cap.rig.wide.focal_px)


def test_no_motion_no_noise_is_the_sharp_view():
    img, depth = _two_layer()
    cap = simulate(img, depth, blur_px=0, rng=1, noise=0.0)
    for which in LENSES:
        assert cap.truth.info[f"extent_px_{which}"] == 0.0
        np.testing.assert_allclose(getattr(cap, which), getattr(cap.truth, which), atol=1e-5)


def test_gridded_truth_mdf_reproduces_the_blur():
    img, depth = _two_layer()
    cap = simulate(img, depth, blur_px=6, rng=2, noise=0.0)
    t = cap.truth
    op = LensBlur.from_rig(cap.rig, "narrow", t.depth_narrow, t.poses, t.mdf_narrow)
    assert psnr(op.forward(t.narrow), cap.narrow) > 35


def test_unequal_windows_give_unequal_mdfs():
    img, depth = _two_layer()
    cap = simulate(
        img, depth, blur_px=6, rng=1, exposure_narrow=(0, 0.04), exposure_wide=(0.03, 0.08)
    )
    assert np.abs(cap.truth.mdf_narrow - cap.truth.mdf_wide).sum() > 0.5


def test_truth_is_the_view_at_the_narrow_lens_mean_pose():
    img, depth = _two_layer()
    cap = simulate(
        img, depth, blur_px=6, rng=1, exposure_narrow=(0, 0.04), exposure_wide=(0.03, 0.08)
    )
    t = cap.truth
    np.testing.assert_allclose(t.trajectory.mean_pose(cap.rig.narrow.exposure), 0, atol=1e-12)
    step = np.abs(np.diff(np.unique(t.poses[:, 0]))).min()
    assert np.all(np.abs(t.mdf_narrow @ t.poses) < 1e-6 * step + 1e-12)  # the splat keeps it
    assert np.abs(t.mdf_wide @ t.poses).max() > 0.5 * step  # the later window is offset


def test_same_seed_same_capture_other_seed_other():
    img, depth = _two_layer()
    a = simulate(img, depth, blur_px=5, rng=4)
    b = simulate(img, depth, blur_px=5, rng=4)
    c = simulate(img, depth, blur_px=5, rng=5)
    np.testing.assert_array_equal(a.narrow, b.narrow)
    assert np.abs(a.narrow - c.narrow).max() > 0.01


def test_unconstrained_protocol_draws_overlap_and_cor():
    for seed in range(20):
        en, ew, cor, overlap = unconstrained_setup(seed)
        assert 0.1 <= overlap <= 1.0 and np.all(np.abs(cor) <= 0.3)
        inter = min(en[1], ew[1]) - max(en[0], ew[0])
        shorter = min(en[1] - en[0], ew[1] - ew[0])
        assert inter / shorter == pytest.approx(overlap)
    img, depth = _two_layer()
    cap = simulate(img, depth, blur_px=5, rng=3, protocol="unconstrained")
    # the protocol's draws come first from the seeded generator
    en, ew, cor, overlap = unconstrained_setup(3)
    assert cap.truth.info["exposure_overlap"] == overlap
    assert (cap.rig.narrow.exposure, cap.rig.wide.exposure) == (en, ew)
    np.testing.assert_array_equal(cap.rig.cor, cor)
    with pytest.raises(ValueError, match=r"draws exposures and COR itself"):
        simulate(img, depth, protocol="unconstrained", cor=(0, 0, 0))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(config="tele-tele"), r"config must be one of"),
        (dict(blur_px=-1), r"blur_px must be >= 0"),
        (dict(noise=np.nan), r"noise must be >= 0"),
        (dict(protocol="wild"), r"protocol must be"),
    ],
)
def test_bad_settings(kwargs, match):
    img, depth = _two_layer()
    with pytest.raises(ValueError, match=match):
        simulate(img, depth, **kwargs)


def test_bad_depth():
    img, depth = _two_layer()
    with pytest.raises(ValueError, match=r"depth map is 64x32 but the image is 128x96"):
        simulate(img, np.ones((32, 64)))
    depth[0, 0] = np.nan
    with pytest.raises(ValueError, match=r"fill unknown depth"):
        simulate(img, depth)


def test_capture_round_trip_and_no_overwrite(tmp_path):
    img, depth = _two_layer()
    cap = simulate(img, depth, blur_px=5, rng=0)
    out = write_capture(cap, tmp_path / "cap")
    back = read_capture(out)
    assert np.abs(back.narrow - cap.narrow).max() <= 0.5 / 255 + 1e-6
    np.testing.assert_allclose(back.truth.mdf_wide, cap.truth.mdf_wide)
    np.testing.assert_array_equal(back.truth.depth_narrow, cap.truth.depth_narrow)
    np.testing.assert_allclose(back.truth.cor, cap.rig.cor)
    assert back.rig.narrow == cap.rig.narrow
    before = sorted(p.name for p in tmp_path.iterdir())
    with pytest.raises(FileExistsError, match=r"already exists and is not empty"):
        write_capture(cap, out)
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # no temp folder left


def test_make_rig_configs():
    r = make_rig("wide-wide", (400, 300))
    assert r.narrow.focal_px == pytest.approx(r.wide.focal_px)
    assert r.narrow.focal_mm35 == pytest.approx(26)


def test_rig_file_of_a_simulated_capture_does_not_leak_the_cor(tmp_path):
    img, depth = _two_layer()
    cap = simulate(img, depth, blur_px=5, rng=0, cor=(0.05, 0.1, -0.2))
    out = write_capture(cap, tmp_path / "cap")
    np.testing.assert_array_equal(read_rig(out / "rig.toml").cor, [0, 0, 0])
    np.testing.assert_allclose(read_capture(out).rig.cor, [0.05, 0.1, -0.2])
