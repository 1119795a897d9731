"""PSNR, SSIM and the checks every image metric shares (dualdeblur.metrics.image)."""

import math

import cv2
import numpy as np
import pytest
from scipy.ndimage import gaussian_filter
from skimage import data

from dualdeblur.metrics import psnr, ssim


@pytest.fixture(scope="module")
def grey():
    """The camera man, 96x128 (asymmetric), [0, 1] float64."""
    cam = data.camera()[64:448].astype(np.float64) / 255.0
    return cv2.resize(cam, (128, 96), interpolation=cv2.INTER_AREA)


@pytest.fixture(scope="module")
def colour():
    """The astronaut, 96x128x3, [0, 1] float64."""
    img = data.astronaut()[64:448].astype(np.float64) / 255.0
    return cv2.resize(img, (128, 96), interpolation=cv2.INTER_AREA)


def test_psnr_known_values(grey):
    assert psnr(grey + 0.01, grey) == pytest.approx(40.0)
    assert psnr(grey, grey) == float("inf")
    # the peak is data_range: the same error on a 0-255 image is the same PSNR
    assert psnr(255 * grey + 2.55, 255 * grey, data_range=255.0) == pytest.approx(40.0)


def test_psnr_is_over_all_pixels_and_channels(colour):
    est = colour.copy()
    est[..., 0] += 0.03  # MSE 0.03^2 / 3 over the three channels
    assert psnr(est, colour) == pytest.approx(10 * math.log10(3 / 0.03**2))


def test_psnr_border_is_cropped_first(grey):
    est = grey.copy()
    est[:3] = 1.0 - est[:3]  # wrong, but in the border
    est[3:-3, 3:-3] += 0.01
    assert psnr(est, grey, border=3) == pytest.approx(40.0)
    assert psnr(est, grey) < 30.0


def test_ssim_known_values(grey, colour):
    assert ssim(grey, grey) == pytest.approx(1.0)
    # a constant offset d leaves contrast and structure: SSIM is the mean luminance term
    # (2 mu (mu + d) + C1) / (mu^2 + (mu + d)^2 + C1), C1 = (0.01 data_range)^2, over the
    # Gaussian windows (sigma 1.5 px, 11 taps) that lie inside the image
    d = 0.01
    mu = gaussian_filter(grey, 1.5, truncate=3.5, mode="reflect")
    term = (2 * mu * (mu + d) + 1e-4) / (mu**2 + (mu + d) ** 2 + 1e-4)
    assert ssim(grey + d, grey) == pytest.approx(term[5:-5, 5:-5].mean(), rel=1e-12)
    # the SSIM of a colour image is the mean of its channels'
    est = cv2.GaussianBlur(colour, (0, 0), 1.0)
    channels = [ssim(est[..., c], colour[..., c]) for c in range(3)]
    assert ssim(est, colour) == pytest.approx(np.mean(channels), rel=1e-12)


def test_ssim_border_is_cropped_first(grey):
    est = cv2.GaussianBlur(grey, (0, 0), 1.2)
    b = 5
    crop = (slice(b, -b), slice(b, -b))
    assert ssim(est, grey, border=b) == pytest.approx(ssim(est[crop], grey[crop]), rel=1e-12)


@pytest.mark.parametrize("metric", [psnr, ssim])
def test_image_errors(grey, metric):
    with pytest.raises(ValueError, match=r"metric needs equal shapes, got \(96, 128\) and"):
        metric(grey, grey[:90])
    with pytest.raises(ValueError, match=r"border must be >= 0 pixels, got -1"):
        metric(grey, grey, border=-1)
    with pytest.raises(ValueError, match=r"border 48 leaves nothing of a 128x96 image"):
        metric(grey, grey, border=48)
