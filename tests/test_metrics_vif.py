"""VIF, IFC and VIFp (dualdeblur.metrics.vif)."""

import math
import sys

import cv2
import numpy as np
import pytest
from pyrtools import corrDn
from pyrtools.pyramids import SteerablePyramidSpace
from pyrtools.pyramids.pyr_utils import max_pyr_height
from sewar.full_ref import vifp
from skimage import data

from dualdeblur.colour import grey as to_grey
from dualdeblur.metrics import VIF_MIN_SIDE, VIFP_MIN_SIDE, ifc, vif, vif_pixel

INFO_METRICS = [vif, ifc, vif_pixel]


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


def _noisy(img, sigma, seed=0):
    return img + sigma * np.random.default_rng(seed).standard_normal(img.shape)


def _blurred(img, sigma):
    return cv2.GaussianBlur(img, (0, 0), sigma, borderType=cv2.BORDER_REFLECT)


def _distortions(img):
    return {
        "noise": _noisy(img, 0.03),
        "blur": _blurred(img, 1.0),
        "blur+noise": _noisy(_blurred(img, 0.7), 0.01, seed=1),
        "contrast": img.mean() + 1.2 * (img - img.mean()),
        "darker": 0.6 * img,
    }


# --- VIFp against an independent implementation ---------------------------------------------


def test_vif_pixel_matches_sewar(grey):
    """sewar's vifp is vifp_mscale.m (sigma_nsq = 2, same windows) on images as given: 0-255."""
    for name, est in _distortions(grey).items():
        ours = vif_pixel(est, grey)
        theirs = vifp(grey * 255.0, est * 255.0)  # sewar: (reference, distorted)
        assert ours == pytest.approx(theirs, rel=1e-10, abs=1e-12), name


def test_vif_pixel_border_matches_sewar_on_the_cropped_images(grey):
    est = _noisy(_blurred(grey, 0.8), 0.02)
    b = 5
    crop = (slice(b, -b), slice(b, -b))
    expected = vifp(grey[crop] * 255.0, est[crop] * 255.0)
    assert vif_pixel(est, grey, border=b) == pytest.approx(expected, rel=1e-10)


# --- VIF and IFC against a line-by-line transcription of the MATLAB reference -----------------


def _vifvec_literal(imorg, imdist, *, ifc_instead=False):
    """vifvec.m / ifcvec.m transcribed line by line: MATLAB's band list and index order,
    pyrtools' corrDn with the reference's arguments, inv; images in 0-255."""
    M, subbands, sigma_nsq, tol = 3, [4, 7, 10, 13, 16, 19, 22, 25], 0.4, 1e-15

    def ind2wtree(img):  # 1-based: wtree[numsubs - i + 1] = band i of buildSpyr's pyr vector
        p = SteerablePyramidSpace(img, height=4, order=5, edge_type="reflect1")
        bands = [p.pyr_coeffs["residual_highpass"]]
        bands += [p.pyr_coeffs[(lev, b)] for lev in range(4) for b in range(6)]
        bands += [p.pyr_coeffs["residual_lowpass"]]
        return [None] + bands[::-1]

    org, dist = ind2wtree(imorg), ind2wtree(imdist)
    num = den = 0.0
    for sub in subbands:
        lev = math.ceil((sub - 1) / 6)
        winsize = 2**lev + 1
        win = np.ones((winsize, winsize))
        ny, nx = (s // M * M for s in org[sub].shape)
        y, yn = org[sub][:ny, :nx], dist[sub][:ny, :nx]
        # winstart = floor(M/2)+1 (1-based), winstop = size-ceil(M/2)+1 (1-based, inclusive)
        stop = (ny - math.ceil(M / 2) + 1, nx - math.ceil(M / 2) + 1)

        def cd(a, f, stop=stop):
            return corrDn(a, f, "reflect1", step=(M, M), start=(M // 2, M // 2), stop=stop)

        mean_x, mean_y = cd(y, win / win.sum()), cd(yn, win / win.sum())
        cov_xy = cd(y * yn, win) - win.sum() * mean_x * mean_y
        ss_x = cd(y**2, win) - win.sum() * mean_x**2
        ss_y = cd(yn**2, win) - win.sum() * mean_y**2
        ss_x[ss_x < 0] = 0
        ss_y[ss_y < 0] = 0
        g = cov_xy / (ss_x + tol)
        vv = (ss_y - g * cov_xy) / win.sum()
        g[ss_x < tol] = 0
        vv[ss_x < tol] = ss_y[ss_x < tol]
        g[ss_y < tol] = 0
        vv[ss_y < tol] = 0
        vv[g < 0] = ss_y[g < 0]
        g[g < 0] = 0
        vv[vv <= tol] = tol
        # refparams_vecgsm: y(k:end-(M-k), j:end-(M-j)), reshaped column-major, j outer
        temp = np.array(
            [
                y[k : ny - M + 1 + k, j : nx - M + 1 + j].ravel(order="F")
                for j in range(M)
                for k in range(M)
            ]
        )
        mcu = temp.mean(axis=1, keepdims=True)
        cu = (temp - mcu) @ (temp - mcu).T / temp.shape[1]
        temp = np.array([y[k::M, j::M].ravel(order="F") for j in range(M) for k in range(M)])
        ss = np.sum((np.linalg.inv(cu) @ temp) * temp, axis=0) / (M * M)
        ss = ss.reshape((ny // M, nx // M), order="F")
        lam = np.linalg.eigh(cu)[0]
        off = math.ceil(((winsize - 1) / 2) / M)
        g, vv, ss = (a[off:-off, off:-off] for a in (g, vv, ss))
        for lam_j in lam:
            if ifc_instead:
                num += np.sum(np.log2(1 + g * g * ss * lam_j / (vv + 1e-10)))
            else:
                num += np.sum(np.log2(1 + g * g * ss * lam_j / (vv + sigma_nsq)))
                den += np.sum(np.log2(1 + ss * lam_j / sigma_nsq))
    return num / imorg.size if ifc_instead else num / den


def test_vif_and_ifc_equal_the_literal_transcription(grey):
    for name, est in _distortions(grey).items():
        ref255, est255 = grey * 255.0, est * 255.0
        assert vif(est, grey) == pytest.approx(_vifvec_literal(ref255, est255), rel=1e-9), name
        expected = _vifvec_literal(ref255, est255, ifc_instead=True)
        # Without noise the residual variance is rounding error, compared with IFC's 1e-10
        # floor: the two summation orders then differ by ~2e-5 (so would MATLAB's).
        noise_free = name in ("contrast", "darker")
        assert ifc(est, grey) == pytest.approx(expected, rel=1e-4 if noise_free else 1e-9), name


# --- Properties -------------------------------------------------------------------------------


def test_identical_images(grey):
    assert vif(grey, grey) == pytest.approx(1.0, abs=1e-9)
    assert vif_pixel(grey, grey) == pytest.approx(1.0, abs=1e-9)
    # noise-free channel: set by the 1e-10 floor, as in ifcvec.m (see the summation-order note
    # in test_vif_and_ifc_equal_the_literal_transcription)
    same = ifc(grey, grey)
    literal = _vifvec_literal(grey * 255.0, grey * 255.0, ifc_instead=True)
    assert same == pytest.approx(literal, rel=1e-4)
    assert same > 3 * ifc(_noisy(grey, 0.005), grey)


@pytest.mark.parametrize("metric", INFO_METRICS, ids=lambda f: f.__name__)
def test_decreases_with_noise(grey, metric):
    values = [metric(_noisy(grey, s), grey) for s in (0.0, 0.005, 0.02, 0.05, 0.1)]
    assert all(a > b for a, b in zip(values, values[1:])), values
    # heavy noise leaves some of the reference's information: strictly between 0 and the
    # noise-free value, and the same at the next seed to within a few per cent
    again = metric(_noisy(grey, 0.1, seed=1), grey)
    assert 0 < values[-1] < values[0]
    assert again == pytest.approx(values[-1], rel=0.05)


@pytest.mark.parametrize("metric", INFO_METRICS, ids=lambda f: f.__name__)
def test_decreases_with_blur(grey, metric):
    values = [metric(_blurred(grey, s), grey) for s in (0.5, 1.0, 2.0, 4.0)]
    assert all(a > b for a, b in zip(values, values[1:])), values


@pytest.mark.parametrize("metric", [vif, vif_pixel], ids=lambda f: f.__name__)
def test_contrast_enhancement_gives_more_than_one(grey, metric):
    """A known property of VIF: a noise-free contrast stretch (g > 1) adds information."""
    stretched = grey.mean() + 1.3 * (grey - grey.mean())
    assert metric(stretched, grey) > 1.02
    assert metric(grey, stretched) < 1.0  # the order of the arguments matters


@pytest.mark.parametrize("metric", INFO_METRICS, ids=lambda f: f.__name__)
def test_colour_is_reduced_to_the_channel_mean(colour, metric):
    """The one grey conversion of the package, dualdeblur.colour.grey."""
    est = _noisy(_blurred(colour, 0.8), 0.02)
    assert metric(est, colour) == metric(to_grey(est), to_grey(colour))
    assert metric(est, colour, border=3) == metric(to_grey(est), to_grey(colour), border=3)
    # not a weighted luma: weighting the channels otherwise gives another value
    luma = np.array([0.299, 0.587, 0.114])
    assert metric(est, colour) != pytest.approx(metric(est @ luma, colour @ luma), rel=1e-3)


@pytest.mark.parametrize("metric", INFO_METRICS, ids=lambda f: f.__name__)
def test_border_is_cropped_first(grey, metric):
    est = _noisy(grey, 0.02)
    b = 4
    crop = (slice(b, -b), slice(b, -b))
    assert metric(est, grey, border=b) == pytest.approx(metric(est[crop], grey[crop]), rel=1e-12)


@pytest.mark.parametrize(
    ("metric", "side"), [(vif, VIF_MIN_SIDE), (ifc, VIF_MIN_SIDE), (vif_pixel, VIFP_MIN_SIDE)]
)
def test_smallest_image(metric, side):
    texture = _blurred(np.random.default_rng(3).random((side + 1, side + 7)), 1.0)
    est = _noisy(texture, 0.02)
    small_e, small_r = est[:side, :] * 255.0, texture[:side, :] * 255.0
    if metric is vif_pixel:
        expected = vifp(small_r, small_e)
    else:
        expected = _vifvec_literal(small_r, small_e, ifc_instead=metric is ifc)
    assert metric(est[:side, :], texture[:side, :]) == pytest.approx(expected, rel=1e-9)
    name = metric.__name__
    with pytest.raises(ValueError, match=rf"{name} needs at least {side} pixels on each side"):
        metric(est[: side - 1, :], texture[: side - 1, :])
    with pytest.raises(ValueError, match=rf"got {side + 5}x{side - 1} after cropping a 1 px"):
        metric(est, texture, border=1)


def test_sizes_of_the_limits():
    """The documented derivations of the minimum sides."""
    assert max_pyr_height((VIF_MIN_SIDE, VIF_MIN_SIDE), (9, 9)) == 4
    assert max_pyr_height((VIF_MIN_SIDE - 1, VIF_MIN_SIDE - 1), (9, 9)) == 3

    def vifp_fits(n):
        for scale, size in enumerate((33, 17, 9, 5)):
            if scale:  # 'valid' filter with this scale's window, then subsample by 2
                n = math.ceil((n - size + 1) / 2)
            if n < size:  # no whole window left at this scale
                return False
        return True

    assert vifp_fits(VIFP_MIN_SIDE) and not vifp_fits(VIFP_MIN_SIDE - 1)


# --- Error paths of the image metrics --------------------------------------------------------


@pytest.mark.parametrize("metric", INFO_METRICS, ids=lambda f: f.__name__)
def test_image_errors(grey, metric):
    name = metric.__name__
    with pytest.raises(ValueError, match=r"metric needs equal shapes, got \(96, 128\) and"):
        metric(grey, grey[:90])
    with pytest.raises(ValueError, match=rf"{name} needs \(H, W\) grey or \(H, W, 3\) colour"):
        metric(np.dstack([grey] * 4), np.dstack([grey] * 4))
    with pytest.raises(ValueError, match=rf"{name} needs \(H, W\) grey .* got shape \(128,\)"):
        metric(grey[0], grey[0])
    bad = grey.copy()
    bad[5, 7] = np.nan
    with pytest.raises(ValueError, match=rf"{name} needs finite images"):
        metric(bad, grey)
    with pytest.raises(ValueError, match=r"border must be >= 0 pixels, got -1"):
        metric(grey, grey, border=-1)
    with pytest.raises(ValueError, match=r"border 48 leaves nothing of a 128x96 image"):
        metric(grey, grey, border=48)


def test_undefined_for_a_constant_reference(grey):
    flat = np.full_like(grey, 0.5)
    with pytest.raises(ValueError, match=r"vif is undefined for a constant reference"):
        vif(grey, flat)
    with pytest.raises(ValueError, match=r"vif_pixel is undefined for a reference without"):
        vif_pixel(grey, flat)
    assert ifc(grey, flat) == 0.0  # no information to preserve


@pytest.mark.parametrize("metric", [vif, ifc], ids=lambda f: f.__name__)
def test_missing_pyrtools(grey, metric, monkeypatch):
    monkeypatch.setitem(sys.modules, "pyrtools", None)
    monkeypatch.setitem(sys.modules, "pyrtools.pyramids", None)
    with pytest.raises(ModuleNotFoundError, match=r"pip install pyrtools"):
        metric(grey, grey)
