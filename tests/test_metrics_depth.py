"""Depth-map metrics (dualdeblur.metrics.depth)."""

import math

import numpy as np
import pytest

from dualdeblur.metrics import BAD_PIXEL_THRESHOLD, bad_pixel_ratio, depth_psnr, depth_rmse


@pytest.fixture
def depth():
    """A 48x64 depth ramp from 1 to 5 m (range 4 m)."""
    return np.tile(np.linspace(1.0, 5.0, 64), (48, 1))


def test_depth_psnr_known_value(depth):
    # peak 4 m, error 0.04 m everywhere: 10 log10(16 / 0.0016) = 40 dB
    assert depth_psnr(depth + 0.04, depth) == pytest.approx(40.0)
    assert depth_psnr(depth, depth) == float("inf")
    # invariant to the unit and to a common offset
    assert depth_psnr(1000 * depth + 40, 1000 * depth) == pytest.approx(40.0)
    assert depth_psnr(depth + 2.04, depth + 2.0) == pytest.approx(40.0)


def test_depth_psnr_peak_and_mse_are_over_the_compared_pixels(depth):
    est = depth + 0.04
    est[:, :2] = 100.0  # wrong, but masked out
    est[3, 10] = np.nan  # not finite: left out
    mask = np.ones(depth.shape, bool)
    mask[:, :2] = False
    ref = depth.copy()
    ref[:, -1] = 50.0  # widens the peak only if compared
    mask[:, -1] = False
    assert depth_psnr(est, ref, mask=mask) == pytest.approx(
        10 * math.log10((depth[0, -2] - depth[0, 2]) ** 2 / 0.04**2)
    )
    # border: the crop drops columns 0-1 and 62-63 (and rows) before the peak is taken
    assert depth_psnr(est, ref, border=2) == pytest.approx(
        10 * math.log10((depth[0, -3] - depth[0, 2]) ** 2 / 0.04**2)
    )


def test_bad_pixel_ratio_known_values():
    ref = np.full((48, 64), 4.0)
    est = ref + 0.125  # 3.125 % off: good at the default 5 %
    est[:6, :8] = 4.5  # 12.5 % off: bad, 48 of 3072 pixels
    est[10, :16] = 3.5  # -12.5 %: bad, 16 more
    assert BAD_PIXEL_THRESHOLD == 0.05
    assert bad_pixel_ratio(est, ref) == pytest.approx(64 / 3072)
    assert bad_pixel_ratio(est, ref, threshold=0.2) == 0.0
    assert bad_pixel_ratio(est, ref, threshold=0.01) == 1.0
    # strictly greater: an error of exactly threshold * depth (0.25 m = 0.0625 * 4 m) is good
    assert bad_pixel_ratio(ref + 0.25, ref, threshold=0.0625) == 0.0
    mask = np.zeros(ref.shape, bool)
    mask[:6, :16] = True  # 48 bad of 96
    assert bad_pixel_ratio(est, ref, mask=mask) == pytest.approx(0.5)
    est_nan = est.copy()
    est_nan[20:, :] = np.nan
    assert bad_pixel_ratio(est_nan, ref) == pytest.approx(64 / (20 * 64))
    assert bad_pixel_ratio(est, ref, border=1) == pytest.approx((5 * 7 + 15) / (46 * 62))


def test_depth_rmse_known_value(depth):
    est = depth + 0.5
    est[0, 0] = np.inf
    assert depth_rmse(est, depth) == pytest.approx(0.5)
    # the mean is over the compared pixels only: 0.5 m off on 16 of 64 columns, 0 elsewhere
    est = depth.copy()
    est[:, :16] += 0.5
    assert depth_rmse(est, depth) == pytest.approx(0.5 * math.sqrt(16 / 64))
    mask = np.zeros(depth.shape, bool)
    mask[:, 8:24] = True  # 8 of 16 columns off
    assert depth_rmse(est, depth, mask=mask) == pytest.approx(0.5 * math.sqrt(8 / 16))
    # border 4: 12 of the 56 columns left are off
    assert depth_rmse(est, depth, border=4) == pytest.approx(0.5 * math.sqrt(12 / 56))


@pytest.mark.parametrize("metric", [depth_rmse, depth_psnr, bad_pixel_ratio])
def test_depth_errors(depth, metric):
    with pytest.raises(ValueError, match=r"metric needs equal shapes, got \(48, 64\) and"):
        metric(depth, depth[:, :60])
    with pytest.raises(ValueError, match=r"mask must have the depth maps' shape \(48, 64\), got"):
        metric(depth, depth, mask=np.ones(64, bool))
    with pytest.raises(ValueError, match=r"no pixel to compare depth on"):
        metric(depth, depth, mask=np.zeros(depth.shape, bool))
    with pytest.raises(ValueError, match=r"no pixel to compare depth on"):
        metric(np.full_like(depth, np.nan), depth)
    with pytest.raises(ValueError, match=r"border must be >= 0 pixels"):
        metric(depth, depth, border=-2)
    with pytest.raises(ValueError, match=r"border 24 leaves nothing of a 64x48 image"):
        metric(depth, depth, border=24)


def test_depth_psnr_constant_reference():
    ref = np.full((48, 64), 3.0)
    with pytest.raises(ValueError, match=r"depth_psnr's peak, the reference depth range .* is 0"):
        depth_psnr(ref + 0.1, ref)


def test_bad_pixel_ratio_errors(depth):
    for t in (0.0, -0.1, float("nan"), float("inf")):
        with pytest.raises(ValueError, match=r"threshold must be a positive relative error"):
            bad_pixel_ratio(depth, depth, threshold=t)
    ref = depth.copy()
    ref[0, :3] = 0.0
    ref[1, 0] = -1.0
    with pytest.raises(ValueError, match=r"needs positive reference depth; 4 compared pixels"):
        bad_pixel_ratio(depth, ref)
    mask = ref > 0
    assert bad_pixel_ratio(depth, ref, mask=mask) == 0.0
