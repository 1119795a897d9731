import math
import sys

import cv2
import numpy as np
import pytest
from skimage import data

from dualdeblur.metrics import (
    BAD_PIXEL_THRESHOLD,
    LUMA_BT601,
    VIF_MIN_SIDE,
    VIFP_MIN_SIDE,
    bad_pixel_ratio,
    depth_psnr,
    depth_rmse,
    ifc,
    psnr,
    ssim,
    vif,
    vif_pixel,
)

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
    from sewar.full_ref import vifp

    for name, est in _distortions(grey).items():
        ours = vif_pixel(est, grey)
        theirs = vifp(grey * 255.0, est * 255.0)  # sewar: (reference, distorted)
        assert ours == pytest.approx(theirs, rel=1e-10, abs=1e-12), name


def test_vif_pixel_border_matches_sewar_on_the_cropped_images(grey):
    from sewar.full_ref import vifp

    est = _noisy(_blurred(grey, 0.8), 0.02)
    b = 5
    crop = (slice(b, -b), slice(b, -b))
    expected = vifp(grey[crop] * 255.0, est[crop] * 255.0)
    assert vif_pixel(est, grey, border=b) == pytest.approx(expected, rel=1e-10)


# --- VIF and IFC against a line-by-line transcription of the MATLAB reference -----------------


def _vifvec_literal(imorg, imdist, *, ifc_instead=False):
    """vifvec.m / ifcvec.m transcribed line by line: MATLAB's band list and index order,
    pyrtools' corrDn with the reference's arguments, inv; images in 0-255."""
    from pyrtools import corrDn
    from pyrtools.pyramids import SteerablePyramidSpace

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
    same = ifc(grey, grey)
    assert math.isfinite(same) and same > 20.0  # bits per pixel; noise-free channel
    assert same > 3 * ifc(_noisy(grey, 0.005), grey)


@pytest.mark.parametrize("metric", INFO_METRICS, ids=lambda f: f.__name__)
def test_decreases_with_noise(grey, metric):
    values = [metric(_noisy(grey, s), grey) for s in (0.0, 0.005, 0.02, 0.05, 0.1)]
    assert all(a > b for a, b in zip(values, values[1:])), values
    assert values[-1] > 0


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
def test_colour_is_reduced_to_bt601_luma(colour, metric):
    est = _noisy(_blurred(colour, 0.8), 0.02)
    luma = np.asarray(LUMA_BT601)
    assert metric(est, colour) == pytest.approx(metric(est @ luma, colour @ luma), rel=1e-12)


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
    assert math.isfinite(metric(est[:side, :], texture[:side, :]))
    name = metric.__name__
    with pytest.raises(ValueError, match=rf"{name} needs at least {side} pixels on each side"):
        metric(est[: side - 1, :], texture[: side - 1, :])
    with pytest.raises(ValueError, match=rf"got {side + 5}x{side - 1} after cropping a 1 px"):
        metric(est, texture, border=1)


def test_sizes_of_the_limits():
    """The documented derivations of the minimum sides."""
    from pyrtools.pyramids.pyr_utils import max_pyr_height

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


def test_psnr_and_ssim_known_values(grey):
    assert psnr(grey + 0.01, grey) == pytest.approx(40.0)
    assert psnr(grey, grey) == float("inf")
    assert ssim(grey, grey) == pytest.approx(1.0)


# --- Depth --------------------------------------------------------------------------------------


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


def test_alignment_undoes_a_subpixel_translation():
    from scipy.ndimage import gaussian_filter
    from scipy.ndimage import shift as nd_shift

    from dualdeblur.metrics import align_translation, psnr_aligned

    rng = np.random.default_rng(3)
    ref = gaussian_filter(rng.random((96, 128)), 2.0)
    moved = nd_shift(ref, (1.5, -2.0), order=1, mode="nearest")
    aligned, shift = align_translation(moved, ref)
    np.testing.assert_allclose(shift, (-1.5, 2.0), atol=0.15)
    assert psnr_aligned(moved, ref, border=6) > psnr(moved, ref, border=6) + 10
    assert psnr(aligned, ref, border=6) == pytest.approx(psnr_aligned(moved, ref, border=6))
    # colour images are aligned on their grey level, all channels alike
    rgb = np.stack([moved, moved, moved], axis=2)
    a3, s3 = align_translation(rgb, np.stack([ref] * 3, axis=2))
    np.testing.assert_allclose(s3, shift)
    np.testing.assert_allclose(a3[..., 1], aligned)
    # a peak beyond max_shift is not trusted: the image comes back as is
    far = nd_shift(ref, (0.0, 9.0), order=1, mode="nearest")
    same, s = align_translation(far, ref, max_shift=5)
    np.testing.assert_array_equal(s, 0)
    np.testing.assert_array_equal(same, far)
    with pytest.raises(ValueError, match=r"alignment needs equal shapes"):
        align_translation(ref, ref[:10])


def test_rotation_alignment_undoes_a_camera_rotation_that_a_translation_cannot():
    import cv2
    from scipy.ndimage import gaussian_filter

    from dualdeblur.camera import Lens
    from dualdeblur.metrics import align_rotation, psnr_aligned, psnr_rotation_aligned

    rng = np.random.default_rng(4)
    ref = gaussian_filter(rng.random((96, 128, 3)), (1.5, 1.5, 0)).astype(np.float32)
    lens = Lens.from_mm35(128, 96, 16.0)  # a wide lens: f ~ 0.56 of the width
    K = lens.K
    true = np.array([0.01, -0.02, 0.005])  # tilt, pan, roll (radians)
    R, _ = cv2.Rodrigues(true.reshape(3, 1))
    H = K @ R @ np.linalg.inv(K)
    flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
    moved = cv2.warpPerspective(ref, H, (128, 96), flags=flags, borderMode=cv2.BORDER_REPLICATE)
    aligned, rotvec = align_rotation(moved, ref, K, border=10)
    np.testing.assert_allclose(rotvec, -true, atol=1e-3)  # the inverse rotation
    rot = psnr_rotation_aligned(moved, ref, K, border=10)
    assert rot == pytest.approx(psnr(aligned, ref, border=10))
    assert rot > psnr_aligned(moved, ref, border=10) + 5  # a translation is not enough
    # beyond max_shift (the centre moves ~1.3 px) it is not trusted: back as is
    same, r0 = align_rotation(moved, ref, K, border=10, max_shift=1.0)
    np.testing.assert_array_equal(r0, 0)
    np.testing.assert_array_equal(same, moved)
    with pytest.raises(ValueError, match=r"alignment needs equal shapes"):
        align_rotation(ref, ref[:10], K)
    with pytest.raises(ValueError, match=r"K must be a finite \(3, 3\) intrinsic matrix"):
        align_rotation(ref, ref, np.eye(2))
    with pytest.raises(ValueError, match=r"leaves nothing inside a 60-pixel border"):
        align_rotation(ref, ref, K, border=60)


def test_pose_alignment_undoes_a_pose_about_a_far_cor_that_a_rotation_cannot():
    from scipy.ndimage import gaussian_filter

    from dualdeblur.blur import LensBlur
    from dualdeblur.camera import Lens
    from dualdeblur.metrics import align_pose, align_rotation, psnr_pose_aligned

    rng = np.random.default_rng(4)
    ref = gaussian_filter(rng.random((96, 128, 3)), (1.5, 1.5, 0)).astype(np.float32)
    lens = Lens.from_mm35(128, 96, 16.0)
    K = lens.K
    depth = np.full((96, 128), 4.0, np.float32)
    depth[:, 40:90] = 0.5  # a near layer: parallax of the COR's translation
    cor = np.array([0.25, -0.2, 0.3])  # metres, as far as the unconstrained protocol draws
    true = np.array([0.01, -0.02, 0.005])
    # the view at pose `true` about the COR, as the simulator renders it (Eq. 4)
    op = LensBlur(lens, depth, true[None], np.ones(1), cor)
    moved = np.stack([op.forward(ref[..., i]) for i in range(3)], axis=2)
    aligned, rotvec = align_pose(moved, ref, K, depth=depth, cor=cor, border=10)
    np.testing.assert_allclose(rotvec, true, atol=1e-3)
    pose = psnr_pose_aligned(moved, ref, K, depth, cor, border=10)
    assert pose == pytest.approx(psnr(aligned, ref, border=10))
    rot = psnr(align_rotation(moved, ref, K, border=10)[0], ref, border=10)
    assert pose > rot + 2  # a homography misses the parallax
    # without a COR it is the rotation alignment
    np.testing.assert_array_equal(
        align_pose(moved, ref, K, border=10)[0], align_rotation(moved, ref, K, border=10)[0]
    )
    # beyond max_shift (the median pixel moves ~1.5 px) it is not trusted: back as is
    same, r0 = align_pose(moved, ref, K, depth=depth, cor=cor, border=10, max_shift=1.0)
    np.testing.assert_array_equal(r0, 0)
    np.testing.assert_array_equal(same, moved)
    with pytest.raises(ValueError, match=r"align_pose with a cor needs the reference's depth"):
        align_pose(moved, ref, K, cor=cor)
    with pytest.raises(ValueError, match=r"depth must be \(96, 128\) like the images"):
        align_pose(moved, ref, K, depth=depth[:10], cor=cor)
