import cv2
import numpy as np
import pytest

from dualdeblur.camera import Lens, Rig
from dualdeblur.colour import grey
from dualdeblur.solve.depth import (
    DEFAULT_DEPTH_BOUNDS,
    MISREGISTRATION_PX,
    DepthEstimate,
    cross_baseline_shift,
    disparity_from_flow,
    estimate_depth,
    flow_dis,
    flow_tvl1,
    warp_wide_to_narrow,
    wide_from_narrow_depth,
)
from dualdeblur.synth import simulate


def texture(h, w, seed=0, channels=3):
    """A smooth random texture: bicubic zoom (x4) of a random image."""
    rng = np.random.default_rng(seed)
    small = rng.random((h // 4, w // 4, channels)).astype(np.float32)
    img = cv2.resize(small, (w, h), interpolation=cv2.INTER_CUBIC)
    return np.clip(img.reshape(h, w, channels), 0, 1).squeeze()


def two_layer_scene():
    """96x128 source: a near square at 0.5 m on a plane at 2 m."""
    img = texture(96, 128, seed=0)
    dep = np.full((96, 128), 2.0, np.float32)
    dep[30:66, 44:84] = 0.5
    return img, dep


def shift(img, dx, dy):
    """``out(x) = img(x - (dx, dy))`` (bilinear, replicated borders)."""
    h, w = img.shape[:2]
    M = np.float64([[1, 0, dx], [0, 1, dy]])
    return cv2.warpAffine(img, M, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)


def equal_rig(baseline=(0.02, 0.0, 0.0), w=64, h=48, f=80.0):
    narrow = Lens(w, h, f, name="narrow")
    wide = Lens(w, h, f, name="wide")
    return Rig(narrow, wide, baseline=np.asarray(baseline, float))


# ----------------------------------------------------------------------- flow
@pytest.mark.parametrize("fn", [flow_dis, flow_tvl1])
def test_flow_convention_i0_equals_i1_at_y_plus_flow(fn):
    a = texture(48, 64, seed=1, channels=1)
    b = shift(a, 2.0, -1.0)  # b(x) = a(x - s)  =>  a(x) = b(x + s)
    f = fn(a, b)
    assert f.shape == (48, 64, 2)
    inner = np.s_[8:-8, 8:-8]
    assert np.median(f[inner][..., 0]) == pytest.approx(2.0, abs=0.15)
    assert np.median(f[inner][..., 1]) == pytest.approx(-1.0, abs=0.15)


def test_flow_between_identical_images_is_zero():
    a = texture(48, 64, seed=2, channels=1)
    assert np.abs(flow_dis(a, a)).max() < 1e-3


def test_disparity_from_flow_is_minus_flow_along_baseline():
    f = np.zeros((3, 4, 2), np.float32)
    f[..., 0], f[..., 1] = -2.0, 5.0
    assert np.allclose(disparity_from_flow(f, [0.01, 0, 0]), 2.0)
    assert np.allclose(disparity_from_flow(f, [0, -0.03, 0]), 5.0)


def test_cross_baseline_shift_is_the_median_flow_turned_from_the_baseline():
    f = np.zeros((3, 4, 2), np.float32)
    f[..., 0], f[..., 1] = -2.0, 5.0
    f[0, 0, 1] = 100.0  # one outlier: a median
    assert cross_baseline_shift(f, [0.01, 0, 0]) == pytest.approx(5.0)  # +x: vertical flow
    assert cross_baseline_shift(f, [0, 0.03, 0]) == pytest.approx(2.0)  # +y: -horizontal
    with pytest.raises(ValueError, match="the baseline has no x/y component"):
        cross_baseline_shift(f, [0, 0, 0.01])


@pytest.mark.parametrize("dy", [0.0, 3.0])
def test_depth_reports_a_pair_shifted_across_the_baseline(dy):
    """A pair that differs also across the baseline is flagged by its cross-baseline flow."""
    rig = equal_rig((0.02, 0, 0))
    wide = texture(48, 64, seed=4)
    narrow = shift(wide, 1.6, dy)  # 1 m along the baseline, plus dy across it
    est = estimate_depth(narrow, wide, rig)
    # L_n(y) = L_w(y - (d, dy)): the flow narrow -> wide is -(d, dy)
    assert est.cross_baseline_px == pytest.approx(-dy, abs=0.1)
    assert (abs(est.cross_baseline_px) > MISREGISTRATION_PX) == (dy > 0)


# ----------------------------------------------------------------------- warp
def test_warp_wide_to_narrow_is_the_homography(small_rig):
    h, w = small_rig.wide.shape
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    ramp = np.stack([xs, ys], -1)  # the image of its own coordinates
    out = warp_wide_to_narrow(ramp, small_rig)
    H = small_rig.wide.K @ np.linalg.inv(small_rig.narrow.K)
    yn, xn = np.mgrid[0:h, 0:w].astype(np.float64)
    exp_x = H[0, 0] * xn + H[0, 2]
    exp_y = H[1, 1] * yn + H[1, 2]
    assert out.shape == (48, 64, 2)
    assert np.allclose(out[..., 0], exp_x, atol=1e-3)
    assert np.allclose(out[..., 1], exp_y, atol=1e-3)


def test_warp_equal_lenses_is_identity():
    rig = equal_rig()
    img = texture(48, 64, seed=3)
    assert np.allclose(warp_wide_to_narrow(img, rig), img, atol=1e-6)


# ----------------------------------------------------------------------- depth
def test_depth_from_sharp_simulated_pair_recovers_truth():
    img, dep = two_layer_scene()
    # 3 cm baseline: disparities 1.4-5.8 px on the 64x48 narrow view
    cap = simulate(img, dep, config="narrow-wide", rng=0, noise=0, baseline=(0.03, 0, 0))
    t = cap.truth
    assert t.narrow.shape[:2] == (48, 64)
    est = estimate_depth(t.narrow, t.wide, cap.rig)
    assert isinstance(est, DepthEstimate)
    ok = ~t.masks["disoccluded_narrow"]
    rel = np.abs(est.narrow - t.depth_narrow)[ok] / t.depth_narrow[ok]
    assert np.median(rel) < 0.10
    near = (t.depth_narrow < 1.0) & ok
    far = (t.depth_narrow > 1.0) & ok
    assert np.median(est.narrow[near]) < 0.5 * np.median(est.narrow[far])
    # output contract
    lo, hi = DEFAULT_DEPTH_BOUNDS
    for z, shape in ((est.narrow, cap.rig.narrow.shape), (est.wide, cap.rig.wide.shape)):
        assert z.dtype == np.float32 and z.shape == shape
        assert np.all(np.isfinite(z)) and z.min() >= lo and z.max() <= hi
    assert est.disparity.shape == cap.rig.narrow.shape and est.disparity.dtype == np.float32
    assert est.wide_measured.shape == cap.rig.wide.shape and est.wide_measured.dtype == bool


def test_depth_grey_and_rgb_agree():
    img, dep = two_layer_scene()
    cap = simulate(img, dep, config="narrow-narrow", rng=0, noise=0)
    t = cap.truth
    rgb = estimate_depth(t.narrow, t.wide, cap.rig)
    from_grey = estimate_depth(
        grey(t.narrow),
        grey(t.wide),
        cap.rig,
    )
    np.testing.assert_array_equal(rgb.narrow, from_grey.narrow)


@pytest.mark.parametrize("baseline", [(0.02, 0, 0), (-0.02, 0, 0), (0, 0.02, 0)])
@pytest.mark.parametrize("flow", ["dis", "tvl1"])
def test_fronto_parallel_plane_gives_its_depth(baseline, flow):
    rig = equal_rig(baseline)
    z_true = 1.0
    d = rig.narrow.focal_px * np.asarray(baseline[:2]) / z_true  # 1.6 px
    wide = texture(48, 64, seed=4)
    narrow = shift(wide, d[0], d[1])  # L_n(y) = L_w(y - d)
    est = estimate_depth(narrow, wide, rig, flow=flow)
    inner = np.s_[6:-6, 6:-6]
    assert np.median(est.narrow[inner]) == pytest.approx(z_true, rel=0.03)
    assert np.median(est.disparity[inner]) == pytest.approx(1.6, abs=0.05)


def test_plane_narrow_wide_via_simulate():
    img = texture(96, 128, seed=5)
    dep = np.full((96, 128), 0.8, np.float32)
    cap = simulate(img, dep, config="narrow-wide", rng=0, noise=0)
    est = estimate_depth(cap.truth.narrow, cap.truth.wide, cap.rig)
    assert np.median(est.narrow) == pytest.approx(0.8, rel=0.05)


def test_swapped_images_give_negative_disparity_clipped_far():
    img, dep = two_layer_scene()
    cap = simulate(img, dep, config="narrow-narrow", rng=0, noise=0)
    t = cap.truth
    right = estimate_depth(t.narrow, t.wide, cap.rig)
    swapped = estimate_depth(t.wide, t.narrow, cap.rig, depth_bounds=(0.1, 50.0))
    assert np.median(right.disparity) > 0.3
    assert np.median(swapped.disparity) < -0.3
    assert np.mean(swapped.narrow == np.float32(50.0)) > 0.5


def test_callable_flow_is_used():
    rig = equal_rig()
    img = texture(48, 64, seed=6)
    est = estimate_depth(
        img, img, rig, flow=lambda a, b: np.full(a.shape + (2,), [-0.8, 0.0], np.float32)
    )
    # d = 0.8 px, Z = f |l_b| / d = 80 * 0.02 / 0.8 = 2 m
    assert np.allclose(est.narrow, 2.0, rtol=1e-5)


# ----------------------------------------------------------------------- wide
def test_wide_from_narrow_flags_outside_fov(small_rig):
    zn = np.full(small_rig.narrow.shape, 1.0, np.float32)
    zw, measured = wide_from_narrow_depth(zn, small_rig)
    assert zw.shape == small_rig.wide.shape and zw.dtype == np.float32
    assert np.all(np.isfinite(zw))
    # narrow f=80 vs wide f=40: the narrow FOV is the central half of the wide one
    assert 0.2 < measured.mean() < 0.3
    assert not measured[0].any() and not measured[-1].any()
    assert not measured[:, :10].any() and not measured[:, -10:].any()
    assert measured[24, 32]
    assert np.allclose(zw, 1.0, rtol=1e-5)  # a plane extrapolates to itself


def test_wide_from_narrow_fills_disocclusion_with_background(small_rig):
    zn = np.full(small_rig.narrow.shape, 3.0, np.float32)
    zn[16:32, 24:40] = 0.3  # near square: 1.3 px shift in the wide view
    zw, measured = wide_from_narrow_depth(zn, small_rig)
    vals = zw[measured]
    assert np.all(np.isclose(vals, 0.3) | np.isclose(vals, 3.0))
    assert np.isclose(vals, 0.3).sum() > 0
    assert np.all(np.isfinite(zw)) and zw.min() >= 0.3 - 1e-6 and zw.max() <= 3.0 + 1e-6


def test_wide_from_narrow_nan_is_unknown(small_rig):
    zn = np.full(small_rig.narrow.shape, 2.0, np.float32)
    zn[:, :8] = np.nan
    zw, measured = wide_from_narrow_depth(zn, small_rig)
    assert np.all(np.isfinite(zw)) and np.allclose(zw, 2.0)


# ----------------------------------------------------------------------- errors
def test_wrong_image_sizes(small_rig):
    good = np.zeros((48, 64), np.float32)
    with pytest.raises(ValueError, match=r"narrow image is 60x48 .* rig.narrow is 64x48"):
        estimate_depth(np.zeros((48, 60)), good, small_rig)
    with pytest.raises(ValueError, match=r"wide image is 64x50 .* rig.wide is 64x48"):
        estimate_depth(good, np.zeros((50, 64)), small_rig)
    with pytest.raises(ValueError, match=r"\(H, W, 3\) RGB"):
        estimate_depth(np.zeros((48, 64, 4)), good, small_rig)
    with pytest.raises(ValueError, match="rig.narrow is 64x48"):
        wide_from_narrow_depth(np.ones((10, 10)), small_rig)


def test_zero_baseline():
    rig = equal_rig(baseline=(0.0, 0.0, 0.0))
    img = np.zeros((48, 64), np.float32)
    with pytest.raises(ValueError, match="depth needs a baseline"):
        estimate_depth(img, img, rig)
    with pytest.raises(ValueError, match="depth needs a baseline"):
        wide_from_narrow_depth(np.ones((48, 64)), rig)


@pytest.mark.parametrize("bounds", [(1.0, 0.5), (0.0, 10.0), (-1.0, 2.0), (0.1, np.inf), (1.0,)])
def test_bad_bounds(small_rig, bounds):
    img = np.zeros((48, 64), np.float32)
    with pytest.raises(ValueError, match="depth_bounds"):
        estimate_depth(img, img, small_rig, depth_bounds=bounds)
    with pytest.raises(ValueError, match="depth_bounds"):
        wide_from_narrow_depth(np.ones((48, 64)), small_rig, depth_bounds=bounds)


def test_other_bad_arguments(small_rig):
    img = np.zeros((48, 64), np.float32)
    with pytest.raises(ValueError, match="median_px must be an odd integer"):
        estimate_depth(img, img, small_rig, median_px=4)
    with pytest.raises(ValueError, match="flow must be one of"):
        estimate_depth(img, img, small_rig, flow="liu")
    bad = img.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="narrow image has NaN"):
        estimate_depth(bad, img, small_rig)
    with pytest.raises(ValueError, match="> 0 metres"):
        wide_from_narrow_depth(-np.ones((48, 64)), small_rig)
    with pytest.raises(ValueError, match="no finite value"):
        wide_from_narrow_depth(np.full((48, 64), np.nan), small_rig)


# ----------------------------------------------------------------------- matchers
def test_depth_estimate_confidence_defaults_and_flow_confidence():
    z = np.ones((2, 3), np.float32)
    est = DepthEstimate(z, z, z > 0, z)  # built without the newer fields
    assert est.confidence is None
    rig = equal_rig()
    img = texture(48, 64, seed=6)
    flow = estimate_depth(shift(img, 1.6, 0), img, rig, matcher="flow")
    assert flow.confidence.shape == (48, 64) and flow.confidence.dtype == np.float32
    assert np.all(flow.confidence == 1.0)


@pytest.mark.parametrize("baseline", [(0.02, 0, 0), (-0.02, 0, 0), (0, 0.02, 0)])
def test_sgbm_fronto_parallel_plane_gives_its_depth(baseline):
    rig = equal_rig(baseline)
    d = rig.narrow.focal_px * np.asarray(baseline[:2]) / 1.0  # 1.6 px
    wide = texture(48, 64, seed=4)
    est = estimate_depth(shift(wide, d[0], d[1]), wide, rig, matcher="sgbm")
    inner = np.s_[6:-6, 6:-6]
    assert np.median(est.narrow[inner]) == pytest.approx(1.0, rel=0.03)
    assert np.median(est.disparity[inner]) == pytest.approx(1.6, abs=0.05)
    assert np.median(est.confidence[inner]) > 0.9
    assert abs(est.cross_baseline_px) < 0.2  # still measured by the flow


def test_sgbm_swapped_images_give_far_depths():
    img, dep = two_layer_scene()
    cap = simulate(img, dep, config="narrow-narrow", rng=0, noise=0)
    t = cap.truth
    swapped = estimate_depth(t.wide, t.narrow, cap.rig, depth_bounds=(0.1, 50.0), matcher="sgbm")
    # the flow's disparities are negative: the search sits at the far bound (the scene
    # is at 1-2 m; the weighted median averages the bound's 0.03-0.07 px: ~20 m)
    assert np.median(swapped.narrow) > 10.0
    assert np.all(swapped.narrow <= 50.0)


def test_auto_matcher_is_sgbm_on_large_images_and_the_flow_on_small_ones():
    from dualdeblur.solve.depth import SGBM_MIN_SIDE_PX

    rig = equal_rig()
    img = texture(48, 64, seed=6)
    small = [estimate_depth(shift(img, 1.6, 0), img, rig, matcher=m) for m in ("auto", "flow")]
    np.testing.assert_array_equal(small[0].narrow, small[1].narrow)
    big_rig = equal_rig(w=SGBM_MIN_SIDE_PX, h=80)
    big = texture(80, SGBM_MIN_SIDE_PX, seed=6)
    pair = (shift(big, 1.6, 0), big, big_rig)
    auto, sgbm = (estimate_depth(*pair, matcher=m) for m in ("auto", "sgbm"))
    np.testing.assert_array_equal(auto.narrow, sgbm.narrow)
    np.testing.assert_array_equal(auto.confidence, sgbm.confidence)


# ------------------------------------------------------- lenses that are not parallel
@pytest.mark.parametrize("matcher", ["flow", "sgbm"])
def test_depth_of_a_rotated_rig_recovers_truth_and_needs_the_rotation(matcher):
    from dataclasses import replace

    img, dep = two_layer_scene()
    rot = np.radians([0.8, -1.5, 1.0])
    cap = simulate(
        img, dep, config="narrow-wide", rng=0, noise=0, baseline=(0.03, 0, 0), rotation=rot
    )
    t = cap.truth
    ok = ~t.masks["disoccluded_narrow"]

    def error(rig):
        est = estimate_depth(t.narrow, t.wide, rig, matcher=matcher)
        return float(np.median(np.abs(est.narrow - t.depth_narrow)[ok] / t.depth_narrow[ok]))

    assert error(cap.rig) < 0.12
    assert error(replace(cap.rig, rotation=np.zeros(3))) > 2 * error(cap.rig)


def test_warp_wide_to_narrow_undoes_the_rotation_for_far_points():
    img = texture(96, 128, seed=3)
    dep = np.full((96, 128), 1e4, np.float32)  # far: no parallax
    rot = np.radians([1.0, 2.0, -1.5])
    cap = simulate(img, dep, config="narrow-wide", rng=0, noise=0, rotation=rot)
    t = cap.truth
    warped = warp_wide_to_narrow(t.wide, cap.rig)
    inner = (slice(6, -6), slice(6, -6))
    err = np.abs(grey(warped) - grey(t.narrow))[inner]
    assert np.median(err) < 0.02
    from dataclasses import replace

    parallel = warp_wide_to_narrow(t.wide, replace(cap.rig, rotation=np.zeros(3)))
    assert np.median(np.abs(grey(parallel) - grey(t.narrow))[inner]) > 2 * np.median(err)


def test_large_images_are_matched_reduced_and_returned_at_full_size():
    img, dep = two_layer_scene()
    cap = simulate(img, dep, config="narrow-wide", rng=0, noise=0, baseline=(0.03, 0, 0))
    t = cap.truth
    full = estimate_depth(t.narrow, t.wide, cap.rig, matcher="flow")
    half = estimate_depth(t.narrow, t.wide, cap.rig, matcher="flow", max_side_px=32)
    for a, b in ((full.narrow, half.narrow), (full.wide, half.wide)):
        assert a.shape == b.shape and a.dtype == b.dtype
    assert half.wide_measured.dtype == bool and half.wide_measured.shape == cap.rig.wide.shape
    ok = ~t.masks["disoccluded_narrow"]
    rel = np.abs(half.narrow - t.depth_narrow)[ok] / t.depth_narrow[ok]
    assert np.median(rel) < 0.15
    # the disparity is in full-size pixels
    assert np.median(half.disparity[ok]) == pytest.approx(np.median(full.disparity[ok]), rel=0.1)
