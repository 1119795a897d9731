"""Quality metrics of images and depth maps.

Images: PSNR, SSIM and the information-fidelity metrics of Sheikh & Bovik:
VIF in the wavelet domain (:func:`vif`), its pixel-domain variant
(:func:`vif_pixel`) and IFC (:func:`ifc`). Depth: RMSE, PSNR normalised by the
reference depth range (:func:`depth_psnr`) and the share of pixels with a large
relative error (:func:`bad_pixel_ratio`). Definitions, parameters and their
validation: docs/metrics.md.

All image metrics take float images in [0, 1] (``data_range = 1``), ``(H, W)``
or ``(H, W, 3)``; ``border`` pixels are cropped from every side first (the
replicated image border of a blur model is not part of the scene). VIF, IFC and
VIFp are computed on grey images (ITU-R BT.601 luma of a colour image) scaled
to 0-255, the range their reference parameters were tuned for.

Conventions: every metric takes ``(estimate, reference)`` in that order; for the
information metrics ``reference`` is the undistorted image (``img1`` / ``ref``
of the MATLAB codes) and ``estimate`` the distorted one. The order matters.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

__all__ = [
    "BAD_PIXEL_THRESHOLD",
    "bad_pixel_ratio",
    "depth_psnr",
    "depth_rmse",
    "ifc",
    "MAX_ALIGN_SHIFT_PX",
    "align_pose",
    "align_rotation",
    "align_translation",
    "psnr",
    "psnr_aligned",
    "psnr_pose_aligned",
    "psnr_rotation_aligned",
    "ssim",
    "vif",
    "vif_pixel",
]

# --- Grey conversion -------------------------------------------------------------------------

#: ITU-R BT.601 luma weights, Y' = 0.299 R' + 0.587 G' + 0.114 B' (what MATLAB's ``rgb2gray``
#: uses), applied to the gamma-encoded [0, 1] values as given.
LUMA_BT601 = (0.299, 0.587, 0.114)

#: Grey levels per unit of a [0, 1] image. The reference codes take 0-255 images ("whose dynamic
#: range is 0-255"), and their noise variances (``VIF_SIGMA_NSQ``, ``VIFP_SIGMA_NSQ``) are in
#: those units, so VIF, IFC and VIFp are not invariant to this scale.
GREY_LEVELS = 255.0

# --- Wavelet-domain VIF and IFC ----------------------------------------------------------------
# H. R. Sheikh and A. C. Bovik, "Image information and visual quality", IEEE Trans. Image
# Process. 15(2):430-444, 2006 (VIF); H. R. Sheikh, A. C. Bovik and G. de Veciana, "An
# information fidelity criterion for image quality assessment using natural scene statistics",
# IEEE Trans. Image Process. 14(12):2117-2128, 2005 (IFC). Parameters are those of the authors'
# MATLAB reference codes vifvec.m and ifcvec.m (LIVE, UT Austin, 2005), which differ slightly
# from the papers (more subbands, boundary handling, scale-dependent windows).

#: Variance of the visual (HVS) noise, sigma_n^2 of the VIF paper, in 0-255 grey levels squared;
#: vifvec.m: ``sigma_nsq = 0.4``.
VIF_SIGMA_NSQ = 0.4
#: Side M of the M x M neighbourhood of coefficients forming one GSM vector (M^2 = 9 entries);
#: vifvec.m / ifcvec.m: ``M = 3``. The vectors are also the blocks of the S field.
VIF_BLOCK = 3
#: Scales of the steerable pyramid; vifvec.m: ``buildSpyr(img, 4, 'sp5Filters', 'reflect1')``.
VIF_SCALES = 4
#: Orientations per scale of the ``sp5Filters`` pyramid (5th-order derivatives: 6 bands, 30
#: degrees apart).
VIF_ORIENTATIONS = 6
#: Orientation bands used at every scale. vifvec.m's ``subbands = [4 7 10 13 16 19 22 25]``
#: (indices into ``ind2wtree``'s reversed band list) are bands 1 and 4 of each of the 4 scales in
#: MATLAB numbering: the 0 and 90 degree bands, 0 and 3 here; 8 subbands in all.
VIF_BANDS = (0, 3)
#: Variance below which the distortion channel is taken as degenerate (and the floor of its
#: noise variance); vifvec.m ``vifsub_est_M``: ``tol = 1e-15``.
VIF_TOL = 1e-15
#: Floor added to the distortion-noise variance in IFC, which has no visual noise; ifcvec.m:
#: ``vv + 1e-10``.
IFC_NOISE_FLOOR = 1e-10
#: Smallest image side (pixels) for a 4-scale pyramid: the image, halved 3 times, must still
#: cover the 9-tap sp5 filters (pyrtools' ``max_pyr_height``).
VIF_MIN_SIDE = 9 * 2 ** (VIF_SCALES - 1)

# --- Pixel-domain VIF (VIFp) -------------------------------------------------------------------
# The authors' vifp_mscale.m ("a computationally simpler derivative of the algorithm presented in
# the paper"; not described in it): scalar GSM on Gaussian windows over 4 dyadic scales.

#: Visual-noise variance of VIFp in 0-255 grey levels squared; vifp_mscale.m: ``sigma_nsq = 2``.
VIFP_SIGMA_NSQ = 2.0
#: Scales of VIFp; at scale s = 1..4 the Gaussian window is N = 2^(5 - s) + 1 = 33, 17, 9, 5
#: pixels wide with sigma = N / 5 (vifp_mscale.m: ``fspecial('gaussian', N, N/5)``).
VIFP_SCALES = 4
#: Variance below which VIFp's channel is taken as degenerate; vifp_mscale.m: ``1e-10``.
VIFP_TOL = 1e-10
#: Smallest image side (pixels) for VIFp: the 'valid' 33-tap filter, then per scale a 'valid'
#: filter and a factor-2 subsampling, must leave at least one window at every scale
#: (81 -> 33 -> 13 -> 5 pixels at scales 2-4, the windows being 17, 9 and 5 wide).
VIFP_MIN_SIDE = 81

# --- Depth --------------------------------------------------------------------------------------

#: Default relative-error threshold of :func:`bad_pixel_ratio`: a pixel is bad when its depth is
#: off by more than 5 % of the true depth.
BAD_PIXEL_THRESHOLD = 0.05


def _crop(a, border: int):
    return a[border:-border, border:-border] if border else a


def _pair(estimate, reference, border: int):
    e = np.asarray(estimate, np.float64)
    r = np.asarray(reference, np.float64)
    if e.shape != r.shape:
        raise ValueError(f"metric needs equal shapes, got {e.shape} and {r.shape}")
    b = int(border)
    if b < 0:
        raise ValueError(f"border must be >= 0 pixels, got {b}")
    if b and 2 * b >= min(e.shape[:2]):
        raise ValueError(f"border {b} leaves nothing of a {e.shape[1]}x{e.shape[0]} image")
    return _crop(e, b), _crop(r, b)


def psnr(estimate, reference, *, data_range: float = 1.0, border: int = 0) -> float:
    """Peak signal-to-noise ratio (dB): ``10 log10(range^2 / MSE)``."""
    e, r = _pair(estimate, reference, border)
    mse = float(np.mean((e - r) ** 2))
    return float("inf") if mse == 0 else 10.0 * math.log10(data_range**2 / mse)


def ssim(estimate, reference, *, data_range: float = 1.0, border: int = 0) -> float:
    """Structural similarity (scikit-image, Gaussian-weighted as in Wang et al. 2004)."""
    from skimage.metrics import structural_similarity

    e, r = _pair(estimate, reference, border)
    return float(
        structural_similarity(
            e,
            r,
            data_range=data_range,
            channel_axis=-1 if e.ndim == 3 else None,
            gaussian_weights=True,
            sigma=1.5,
            use_sample_covariance=False,
        )
    )


# --- Information fidelity: shared helpers ------------------------------------------------------


def _grey_pair(estimate, reference, border: int, name: str, min_side: int, why: str):
    """Cropped, grey (BT.601 luma), 0-255 float64 images, checked for the metric ``name``."""
    e, r = _pair(estimate, reference, border)
    if e.ndim == 3 and e.shape[2] == 3:
        e, r = e @ np.asarray(LUMA_BT601), r @ np.asarray(LUMA_BT601)
    elif e.ndim != 2:
        raise ValueError(
            f"{name} needs (H, W) grey or (H, W, 3) colour images, got shape {e.shape}"
        )
    if not (np.isfinite(e).all() and np.isfinite(r).all()):
        raise ValueError(f"{name} needs finite images, got NaN or infinite values")
    h, w = e.shape
    if min(h, w) < min_side:
        raise ValueError(
            f"{name} needs at least {min_side} pixels on each side ({why}), got {w}x{h}"
            + (f" after cropping a {border} px border" if border else "")
            + "; use a larger image or a smaller border"
        )
    return e * GREY_LEVELS, r * GREY_LEVELS


def _steerable_bands(img):
    """The oriented subbands VIF and IFC use, finest scale first.

    Parameters
    ----------
    img : (H, W) float64 ndarray, 0-255 grey levels

    Returns
    -------
    list of (level, band) with ``level`` 0 (finest) .. ``VIF_SCALES - 1`` and ``band`` a
    ``(ceil(H / 2^level), ceil(W / 2^level))`` float64 ndarray, for each of ``VIF_BANDS``.
    """
    try:
        from pyrtools.pyramids import SteerablePyramidSpace
    except ModuleNotFoundError as err:
        raise ModuleNotFoundError(
            "vif and ifc need the steerable pyramid of pyrtools: pip install pyrtools"
        ) from err
    pyr = SteerablePyramidSpace(
        img, height=VIF_SCALES, order=VIF_ORIENTATIONS - 1, edge_type="reflect1"
    )
    return [(lv, pyr.pyr_coeffs[(lv, b)]) for lv in range(VIF_SCALES) for b in VIF_BANDS]


def _vif_window(level: int) -> int:
    """Side of the distortion-channel window at pyramid ``level`` (0 = finest): 17, 9, 5, 3.

    vifvec.m: ``winsize = 2^lev + 1`` with ``lev = ceil((sub - 1) / 6)`` = 4 at the finest scale.
    """
    return 2 ** (VIF_SCALES - level) + 1


def _block_crop(band):
    m = VIF_BLOCK
    return band[: band.shape[0] // m * m, : band.shape[1] // m * m]


def _block_means(a, window: int):
    """Means of ``a`` over ``window``-square windows centred on every ``VIF_BLOCK`` block.

    Equals vifvec.m's ``corrDn(a, ones(w)/w^2, 'reflect1', [M M], floor(M/2)+1, ...)``:
    reflect-about-the-edge-pixel borders (scipy's ``mirror``), one value per block.
    """
    c = VIF_BLOCK // 2
    return ndimage.uniform_filter(a, window, mode="mirror")[c::VIF_BLOCK, c::VIF_BLOCK]


def _distortion_channel(ref_band, dist_band, window: int):
    """Gain ``g`` and noise variance ``vv`` of the channel ``dist = g ref + v``, per block.

    A transcription of vifvec.m's ``vifsub_est_M`` (the same in ifcvec.m), including its
    fall-backs: where the channel is degenerate ``vv`` takes the window *sum* of squared
    deviations of the distorted band (not its mean), as in the reference code.

    Returns
    -------
    g, vv : (H // M, W // M) float64 ndarrays, ``M = VIF_BLOCK``; ``vv`` in grey levels squared.
    """
    x, y = _block_crop(ref_band), _block_crop(dist_band)
    area = window * window
    mx, my = _block_means(x, window), _block_means(y, window)
    cov_xy = area * (_block_means(x * y, window) - mx * my)
    ss_x = np.maximum(area * (_block_means(x * x, window) - mx * mx), 0.0)
    ss_y = np.maximum(area * (_block_means(y * y, window) - my * my), 0.0)
    g = cov_xy / (ss_x + VIF_TOL)
    vv = (ss_y - g * cov_xy) / area
    flat_x, flat_y = ss_x < VIF_TOL, ss_y < VIF_TOL
    g[flat_x], vv[flat_x] = 0.0, ss_y[flat_x]
    g[flat_y], vv[flat_y] = 0.0, 0.0
    negative = g < 0
    vv[negative], g[negative] = ss_y[negative], 0.0
    return g, np.maximum(vv, VIF_TOL)


def _gsm_reference(ref_band):
    """S field and covariance eigenvalues of a reference subband (vifvec.m ``refparams_vecgsm``).

    The GSM vectors are the coefficients of ``M x M`` neighbourhoods, ``C_U`` their covariance
    over all (overlapping) neighbourhoods, and ``s^2 = u^T C_U^-1 u / M^2`` per non-overlapping
    block ``u``.

    Returns
    -------
    s2 : (H // M, W // M) float64 ndarray, the S field (dimensionless)
    lam : (M * M,) float64 ndarray, eigenvalues of ``C_U``, grey levels squared
    """
    m = VIF_BLOCK
    y = _block_crop(ref_band)
    u = np.lib.stride_tricks.sliding_window_view(y, (m, m)).reshape(-1, m * m)
    cov = np.cov(u, rowvar=False, bias=True)
    h, w = y.shape[0] // m, y.shape[1] // m
    blocks = y.reshape(h, m, w, m).transpose(0, 2, 1, 3).reshape(h, w, m * m)
    # pinv equals the reference's inv for a regular C_U; it also keeps subbands without
    # texture in some direction (synthetic images) from blowing up.
    s2 = np.einsum("hwi,ij,hwj->hw", blocks, np.linalg.pinv(cov, hermitian=True), blocks)
    return s2 / (m * m), np.maximum(np.linalg.eigvalsh(cov), 0.0)


def _gsm_channels(estimate, reference):
    """Per used subband ``(g, vv, s2, lam)`` with the border blocks dropped (vifvec.m).

    The blocks within ``ceil(((window - 1) / 2) / M)`` of a subband edge are left out, as in
    the reference, to avoid boundary effects of the windows.
    """
    out = []
    for (level, r_band), (_, e_band) in zip(
        _steerable_bands(reference), _steerable_bands(estimate), strict=True
    ):
        window = _vif_window(level)
        g, vv = _distortion_channel(r_band, e_band, window)
        s2, lam = _gsm_reference(r_band)
        k = math.ceil((window - 1) / 2 / VIF_BLOCK)
        inner = (slice(k, -k), slice(k, -k))
        out.append((g[inner], vv[inner], s2[inner], lam))
    return out


def _bits(snr) -> float:
    """``sum(log2(1 + snr))``."""
    return float(np.sum(np.log1p(snr)) / math.log(2.0))


def vif(estimate, reference, *, border: int = 0) -> float:
    """Visual information fidelity in the wavelet domain (Sheikh & Bovik 2006).

    The share of the reference image's visual information that survives in the estimate:
    1 for identical images, 0 when nothing of the reference is left, and above 1 for a
    contrast enhancement without noise.

    Parameters
    ----------
    estimate, reference : (H, W) or (H, W, 3) float ndarray, [0, 1]
        Distorted and reference image; colour is reduced to BT.601 luma. ``H, W >= 72``
        after the border crop (``VIF_MIN_SIDE``).
    border : int, pixels
        Cropped from every side first.

    Returns
    -------
    float
        VIF, dimensionless, >= 0.

    Raises
    ------
    ValueError
        Unequal shapes, not grey or RGB, non-finite values, too small for the pyramid,
        or a constant reference (no information, VIF undefined).
    ModuleNotFoundError
        Without pyrtools (the steerable pyramid).

    Notes
    -----
    Both images (0-255 grey) go through a 4-scale, 6-orientation steerable pyramid
    (``sp5Filters``, reflected borders; pyrtools' ``SteerablePyramidSpace``, the pyramid of
    the reference code); the 0 and 90 degree bands of every scale are used. In each subband
    the reference coefficients are a Gaussian scale mixture: ``M x M`` vectors
    ``C = s U`` with ``U ~ N(0, C_U)``, eigenvalues ``lambda_j`` of ``C_U``; the distortion is
    ``D = g C + V``, ``V ~ N(0, sigma_v^2)``, with ``g`` and ``sigma_v^2`` fitted by local
    regression on scale-dependent square windows; the visual noise has variance
    ``sigma_n^2 = VIF_SIGMA_NSQ``. The information of a block ``k`` is split over the
    eigenvalues, and both sums run over blocks, eigenvalues and subbands:

        VIF = sum log2(1 + g_k^2 s_k^2 lambda_j / (sigma_v,k^2 + sigma_n^2))
              / sum log2(1 + s_k^2 lambda_j / sigma_n^2)

    This follows vifvec.m step by step; see docs/metrics.md for the remaining differences.
    """
    e, r = _grey_pair(
        estimate, reference, border, "vif", VIF_MIN_SIDE, "4-scale steerable pyramid"
    )
    if np.ptp(r) == 0:
        raise ValueError("vif is undefined for a constant reference image (no information)")
    num = den = 0.0
    for g, vv, s2, lam in _gsm_channels(e, r):
        s_lam = s2[..., None] * lam
        num += _bits((g * g)[..., None] * s_lam / (vv[..., None] + VIF_SIGMA_NSQ))
        den += _bits(s_lam / VIF_SIGMA_NSQ)
    if den == 0:
        raise ValueError("vif is undefined: the reference carries no information in its subbands")
    return num / den


def ifc(estimate, reference, *, border: int = 0) -> float:
    """Information fidelity criterion (Sheikh, Bovik & de Veciana 2005), bits per pixel.

    The mutual information between the reference's and the estimate's subband coefficients,
    normalised by the number of (grey, cropped) image pixels as in ifcvec.m. Unbounded above;
    large (but finite) for identical images, 0 when nothing of the reference is left.

    Parameters
    ----------
    estimate, reference : (H, W) or (H, W, 3) float ndarray, [0, 1]
        Distorted and reference image; colour is reduced to BT.601 luma. ``H, W >= 72``
        after the border crop (``VIF_MIN_SIDE``).
    border : int, pixels
        Cropped from every side first.

    Returns
    -------
    float
        IFC, bits per pixel, >= 0.

    Raises
    ------
    ValueError
        Unequal shapes, not grey or RGB, non-finite values, too small for the pyramid.
    ModuleNotFoundError
        Without pyrtools (the steerable pyramid).

    Notes
    -----
    The model and its estimation are those of :func:`vif` (shared code), without visual noise:

        IFC = sum log2(1 + g_k^2 s_k^2 lambda_j / (sigma_v,k^2 + IFC_NOISE_FLOOR)) / (H W)

    Like ifcvec.m, this leaves out the factor 1/2 of the Gaussian channel's mutual information
    ``1/2 log2(1 + SNR)``: the value is twice the information in bits per pixel.
    """
    e, r = _grey_pair(
        estimate, reference, border, "ifc", VIF_MIN_SIDE, "4-scale steerable pyramid"
    )
    info = sum(
        _bits((g * g * s2)[..., None] * lam / (vv[..., None] + IFC_NOISE_FLOOR))
        for g, vv, s2, lam in _gsm_channels(e, r)
    )
    return info / r.size


def _gaussian_valid(img, size: int):
    """MATLAB's ``filter2(fspecial('gaussian', size, size / 5), img, 'valid')``.

    The window is separable (``fspecial`` zeroes no tap here: the corner weight is
    ``exp(-6.25)`` of the centre's), so it is applied as two 1-D passes.
    """
    x = np.arange(size) - size // 2
    w = np.exp(-(x**2) / (2.0 * (size / 5.0) ** 2))
    w /= w.sum()
    k = size // 2
    out = ndimage.correlate1d(img, w, axis=0, mode="constant")[k:-k]
    return ndimage.correlate1d(out, w, axis=1, mode="constant")[:, k:-k]


def vif_pixel(estimate, reference, *, border: int = 0) -> float:
    """Pixel-domain visual information fidelity, VIFp (Sheikh & Bovik's vifp_mscale.m).

    Parameters
    ----------
    estimate, reference : (H, W) or (H, W, 3) float ndarray, [0, 1]
        Distorted and reference image; colour is reduced to BT.601 luma. ``H, W >= 81``
        after the border crop (``VIFP_MIN_SIDE``).
    border : int, pixels
        Cropped from every side first.

    Returns
    -------
    float
        VIFp, dimensionless, >= 0; 1 for identical images.

    Raises
    ------
    ValueError
        Unequal shapes, not grey or RGB, non-finite values, too small for the 4 scales, or a
        reference without local variance (VIFp undefined).

    Notes
    -----
    At scales s = 1..4 (0-255 grey; before scales 2-4 both images are filtered with that
    scale's window, 'valid', and subsampled by 2), Gaussian windows of N = 33, 17, 9, 5 px
    (sigma = N / 5) give local variances ``sigma_r^2``, ``sigma_e^2`` and covariance
    ``sigma_re``; with the gain ``g = sigma_re / sigma_r^2`` and the noise variance
    ``sigma_v^2 = sigma_e^2 - g sigma_re`` (clipped as in the reference code):

        VIFp = sum log(1 + g^2 sigma_r^2 / (sigma_v^2 + sigma_n^2))
               / sum log(1 + sigma_r^2 / sigma_n^2),     sigma_n^2 = VIFP_SIGMA_NSQ = 2.
    """
    e, r = _grey_pair(estimate, reference, border, "vif_pixel", VIFP_MIN_SIDE, "4 scales")
    num = den = 0.0
    for scale in range(1, VIFP_SCALES + 1):
        size = 2 ** (VIFP_SCALES - scale + 1) + 1
        if scale > 1:
            r = _gaussian_valid(r, size)[::2, ::2]
            e = _gaussian_valid(e, size)[::2, ::2]
        mu_r, mu_e = _gaussian_valid(r, size), _gaussian_valid(e, size)
        var_r = np.maximum(_gaussian_valid(r * r, size) - mu_r * mu_r, 0.0)
        var_e = np.maximum(_gaussian_valid(e * e, size) - mu_e * mu_e, 0.0)
        cov = _gaussian_valid(r * e, size) - mu_r * mu_e
        g = cov / (var_r + VIFP_TOL)
        sv = var_e - g * cov
        flat_r, flat_e = var_r < VIFP_TOL, var_e < VIFP_TOL
        g[flat_r], sv[flat_r], var_r[flat_r] = 0.0, var_e[flat_r], 0.0
        g[flat_e], sv[flat_e] = 0.0, 0.0
        negative = g < 0
        sv[negative], g[negative] = var_e[negative], 0.0
        sv = np.maximum(sv, VIFP_TOL)
        num += _bits(g * g * var_r / (sv + VIFP_SIGMA_NSQ))
        den += _bits(var_r / VIFP_SIGMA_NSQ)
    if den == 0:
        raise ValueError("vif_pixel is undefined for a reference without local variance")
    return num / den


# --- Depth --------------------------------------------------------------------------------------


def _depth_pixels(estimate, reference, mask, border: int):
    """Estimated and reference depths (1-D) at the finite pixels of ``mask``, border cropped."""
    shape = np.shape(reference)
    e, r = _pair(estimate, reference, border)
    ok = np.isfinite(e) & np.isfinite(r)
    if mask is not None:
        m = np.asarray(mask)
        if m.shape != shape:
            raise ValueError(f"mask must have the depth maps' shape {shape}, got {m.shape}")
        ok &= _crop(m.astype(bool), int(border))
    if not ok.any():
        raise ValueError("no pixel to compare depth on (all masked out or not finite)")
    return e[ok], r[ok]


def depth_rmse(estimate, reference, *, mask=None, border: int = 0) -> float:
    """Root-mean-square depth error (metres) over ``mask`` (default: finite pixels)."""
    e, r = _depth_pixels(estimate, reference, mask, border)
    return float(np.sqrt(np.mean((e - r) ** 2)))


def depth_psnr(estimate, reference, *, mask=None, border: int = 0) -> float:
    """PSNR of a depth map (dB), the peak being the reference depth's range.

    Parameters
    ----------
    estimate, reference : (H, W) float ndarray, metres
        Estimated and true depth; NaN or infinite pixels are left out.
    mask : (H, W) bool ndarray, optional
        Pixels to compare (before the border crop); default all finite pixels.
    border : int, pixels
        Cropped from every side first.

    Returns
    -------
    float
        ``10 log10(peak^2 / MSE)`` dB with ``peak = max(reference) - min(reference)`` and the
        MSE over the compared pixels only; ``inf`` for an exact estimate. Invariant to the
        depth unit and to a common offset.

    Raises
    ------
    ValueError
        Unequal shapes, a mask of another shape, no pixel to compare, or a constant reference
        over the compared pixels (peak 0).
    """
    e, r = _depth_pixels(estimate, reference, mask, border)
    peak = float(r.max() - r.min())
    if peak == 0:
        raise ValueError(
            "depth_psnr's peak, the reference depth range over the compared pixels, is 0 "
            f"(constant depth {r[0]:g}); use depth_rmse"
        )
    mse = float(np.mean((e - r) ** 2))
    return float("inf") if mse == 0 else 10.0 * math.log10(peak**2 / mse)


def bad_pixel_ratio(
    estimate,
    reference,
    *,
    threshold: float = BAD_PIXEL_THRESHOLD,
    mask=None,
    border: int = 0,
) -> float:
    """Share of pixels whose relative depth error exceeds ``threshold``.

    Parameters
    ----------
    estimate, reference : (H, W) float ndarray, metres
        Estimated and true depth; NaN or infinite pixels are left out.
    threshold : float, dimensionless
        Largest acceptable relative error; default ``BAD_PIXEL_THRESHOLD`` = 0.05 (5 %).
    mask : (H, W) bool ndarray, optional
        Pixels to compare (before the border crop); default all finite pixels.
    border : int, pixels
        Cropped from every side first.

    Returns
    -------
    float
        In [0, 1]: the share of compared pixels with
        ``|estimate - reference| > threshold * reference``.

    Raises
    ------
    ValueError
        A non-positive or non-finite threshold, unequal shapes, a mask of another shape, no
        pixel to compare, or a reference depth <= 0 at a compared pixel.
    """
    t = float(threshold)
    if not (math.isfinite(t) and t > 0):
        raise ValueError(f"threshold must be a positive relative error (0.05 = 5 %), got {t}")
    e, r = _depth_pixels(estimate, reference, mask, border)
    if (r <= 0).any():
        raise ValueError(
            f"bad_pixel_ratio needs positive reference depth; {int(np.sum(r <= 0))} compared "
            "pixels are <= 0 (mask them out)"
        )
    return float(np.mean(np.abs(e - r) > t * r))


# --- Alignment ---------------------------------------------------------------------------------
#: Largest translation (pixels) :func:`align_translation` accepts; a blind
#: method's latent image is defined up to a global pose, and benchmarks of
#: blind deblurring score after the best translation (Köhler et al., ECCV 2012).
#: The simulator's sharp views are at the trajectory's start, which lies up to
#: about 7 px from the blur's mean pose on the bundled captures (15 px blur).
MAX_ALIGN_SHIFT_PX = 10.0


def align_translation(estimate, reference, *, max_shift: float = MAX_ALIGN_SHIFT_PX):
    """Shift ``estimate`` onto ``reference`` by the best sub-pixel translation.

    The translation is the peak of the phase correlation of the grey (BT.601
    luma) images (scikit-image ``phase_cross_correlation``, 1/10 px), applied with bilinear
    interpolation (scipy ``ndimage.shift``, edges replicated); a peak beyond
    ``max_shift`` is not trusted and the image is returned as is.

    Parameters
    ----------
    estimate, reference : (H, W) or (H, W, 3) float arrays of equal shape
    max_shift : float, pixels

    Returns
    -------
    aligned : ndarray, the shape of ``estimate``
    shift : (2,) float, the (row, column) shift applied, pixels
    """
    from scipy.ndimage import shift as nd_shift

    e, shift = _translation_peak(estimate, reference, max_shift)
    if not shift.any():
        return e, shift
    full = tuple(shift) + (0.0,) * (e.ndim - 2)
    return nd_shift(e, full, order=1, mode="nearest"), shift


def _translation_peak(estimate, reference, max_shift) -> tuple[np.ndarray, np.ndarray]:
    """``(estimate as float64, (row, col) phase-correlation shift)``; zeros if not trusted."""
    from skimage.registration import phase_cross_correlation

    e = np.asarray(estimate, np.float64)
    r = np.asarray(reference, np.float64)
    if e.shape != r.shape:
        raise ValueError(f"alignment needs equal shapes, got {e.shape} and {r.shape}")
    luma = np.asarray(LUMA_BT601)
    ge = e @ luma if e.ndim == 3 else e
    gr = r @ luma if r.ndim == 3 else r
    shift, _, _ = phase_cross_correlation(gr, ge, upsample_factor=10, normalization=None)
    shift = np.asarray(shift, np.float64)
    if not np.all(np.abs(shift) <= max_shift):
        return e, np.zeros(2)
    return e, shift


def psnr_aligned(
    estimate,
    reference,
    *,
    data_range: float = 1.0,
    border: int = 0,
    max_shift: float = MAX_ALIGN_SHIFT_PX,
) -> float:
    """PSNR (dB) after :func:`align_translation` (``border`` should exceed the shift)."""
    aligned, _ = align_translation(estimate, reference, max_shift=max_shift)
    return psnr(aligned, reference, data_range=data_range, border=border)


def _rotation_homography(K, Kinv, u, f) -> np.ndarray:
    """``K R K^-1`` of the rotation vector ``u / f`` (``u`` in pixels at the focal length)."""
    import cv2

    R, _ = cv2.Rodrigues(np.asarray(u, np.float64).reshape(3, 1) / f)
    return K @ R @ Kinv


def align_rotation(estimate, reference, K, *, max_shift: float = MAX_ALIGN_SHIFT_PX, border=8):
    """Bring ``estimate`` onto ``reference`` by the best rotation of the camera.

    A blind deblurring result is defined up to a global camera pose. For a
    camera rotating about its optical centre that is the homography
    ``K R K^-1``, which a translation matches only near the image centre: at a
    wide lens's edge a pan moves the image by ``1 + (x/f)^2`` times its motion
    at the centre. The rotation ``R`` (3 parameters: tilt, pan, roll)
    minimises the squared difference of the grey (BT.601 luma) images inside
    ``border`` (``scipy.optimize.least_squares``, trust-region reflective),
    started at the phase-correlation translation of :func:`align_translation`;
    it is applied with bilinear interpolation (OpenCV ``warpPerspective``,
    edges replicated). A rotation that moves the image centre, or by its roll
    a corner, by more than ``max_shift`` pixels is not trusted (as a
    translation beyond it is not) and the image is returned as is.
    :func:`align_pose` is the same about a centre of rotation away from the
    lens, with the scene's depth.

    Parameters
    ----------
    estimate, reference : (H, W) or (H, W, 3) float arrays of equal shape
    K : (3, 3) array_like
        Intrinsic matrix of the lens (pixels).
    max_shift : float, pixels
    border : int, pixels
        Cropped from every side of the residual.

    Returns
    -------
    aligned : float64 ndarray, the shape of ``estimate``
    rotvec : (3,) float ndarray, radians (zeros if not trusted)
    """
    return align_pose(estimate, reference, K, max_shift=max_shift, border=border)


def align_pose(
    estimate,
    reference,
    K,
    *,
    depth=None,
    cor=None,
    max_shift: float = MAX_ALIGN_SHIFT_PX,
    border=8,
):
    """Bring ``estimate`` onto ``reference`` by the best pose of the camera (Eq. 4).

    :func:`align_rotation` for a camera that rotates about a centre ``cor``
    away from its optical centre: the global pose a blind estimate is defined
    up to then moves each pixel by a rotation and a depth-dependent parallax
    ``K (I - R) c / Z``, which no homography matches. Where the two exposure
    windows of a dual-lens capture differ, the blur's mean pose (where a blind
    estimate sits) is far from the pose the reference was rendered at, and a
    far COR turns that into parallax of a pixel or more: a perfect image at
    the mean pose then scores no better than the blurred input after
    :func:`align_rotation` (docs/benchmarks.md, "Scoring at a blind gauge").
    The estimate is sampled at where each reference pixel lands under the
    pose, with the **reference's** depth (:func:`dualdeblur.geometry.map_pixels`;
    OpenCV ``remap``, bilinear, edges replicated); the pose is found as in
    :func:`align_rotation`, started at that function's rotation, and
    trusted as there, with the median pixel's motion in
    place of the centre's (a pixel at the COR's depth does not move under a
    pure pan). With ``cor=None`` this is :func:`align_rotation`.

    Parameters
    ----------
    estimate, reference : (H, W) or (H, W, 3) float arrays of equal shape
    K : (3, 3) array_like
        Intrinsic matrix of the lens (pixels).
    depth : (H, W) float array_like, metres, optional
        Depth of the reference view (finite or ``inf``, > 0); needed with ``cor``.
    cor : (3,) array_like, metres, optional
        Centre of rotation in this lens's frame (:func:`dualdeblur.geometry.lens_cor`).
    max_shift : float, pixels
    border : int, pixels
        Cropped from every side of the residual.

    Returns
    -------
    aligned : float64 ndarray, the shape of ``estimate``
    rotvec : (3,) float ndarray, radians (zeros if not trusted)
    """
    import cv2
    from scipy.optimize import least_squares

    e = np.asarray(estimate, np.float64)
    r = np.asarray(reference, np.float64)
    if e.shape != r.shape:
        raise ValueError(f"alignment needs equal shapes, got {e.shape} and {r.shape}")
    K = np.asarray(K, np.float64)
    if K.shape != (3, 3) or not np.all(np.isfinite(K)) or K[0, 0] <= 0:
        raise ValueError(f"K must be a finite (3, 3) intrinsic matrix, got shape {K.shape}")
    h, w = e.shape[:2]
    if min(h, w) <= 2 * border + 2:
        raise ValueError(f"a {w}x{h} image leaves nothing inside a {border}-pixel border")
    f = float(K[0, 0])
    c = np.array([K[0, 2], K[1, 2], 1.0])
    luma = np.asarray(LUMA_BT601)
    ge = (e @ luma if e.ndim == 3 else e).astype(np.float32)
    gr = (r @ luma if r.ndim == 3 else r).astype(np.float64)
    inner = (slice(border, h - border), slice(border, w - border))
    Kinv = np.linalg.inv(K)

    def centre_of(u):  # where the image centre goes under the rotation alone
        q = _rotation_homography(K, Kinv, u, f) @ c
        return q[:2] / q[2]

    if cor is None:
        flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP

        def warp(img, u):
            H = _rotation_homography(K, Kinv, u, f)
            return cv2.warpPerspective(
                img, H, (w, h), flags=flags, borderMode=cv2.BORDER_REPLICATE
            )

        def motion(u):  # pixels: the centre's
            return float(np.hypot(*(centre_of(u) - c[:2])))

    else:
        from .geometry import map_pixels, pixel_grid

        if depth is None:
            raise ValueError("align_pose with a cor needs the reference's depth")
        z = np.asarray(depth, np.float64)
        if z.shape != (h, w):
            raise ValueError(f"depth must be ({h}, {w}) like the images, got {z.shape}")
        grid = pixel_grid(h, w)

        def moved(u):
            return map_pixels(grid, z.ravel(), (np.asarray(u) / f)[None], K, cor)[0]

        def warp(img, u):
            m = moved(u).astype(np.float32)
            mx, my = m[:, 0].reshape(h, w), m[:, 1].reshape(h, w)
            return cv2.remap(img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)

        def motion(u):  # pixels: the median pixel's (with parallax the centre may not move)
            return float(np.median(np.hypot(*(moved(u) - grid).T)))

    def residual(u):
        return (warp(ge, u)[inner] - gr[inner]).ravel()

    # start: with a COR, the rotation about the optical centre (the parallax is the smaller
    # part); else (or if that is not trusted) the translation (row, col) that phase
    # correlation finds, as a pan/tilt: the warp samples the estimate at the moved pixel,
    # so it should move the centre by -shift
    rot = np.zeros(3)
    if cor is not None:
        rot = align_pose(e, r, K, max_shift=max_shift, border=border)[1]
    if rot.any():
        u0 = rot * f
    else:
        _, shift = _translation_peak(e, r, max_shift)
        jac = np.empty((2, 2))
        for a in range(2):
            u = np.zeros(3)
            u[a] = 1.0
            jac[:, a] = centre_of(u) - c[:2]
        u0 = np.zeros(3)
        u0[:2] = np.linalg.solve(jac, -np.asarray(shift)[::-1])
    # remap samples at 1/32 px (OpenCV's INTER_TAB_SIZE): a smaller difference step is flat
    step = 0.02 if cor is None else 0.1
    fit = least_squares(residual, u0, method="trf", diff_step=step, xtol=1e-6, max_nfev=60)
    u = fit.x
    # trusted as far as a translation is: the centre moves by at most max_shift, and
    # so does a corner by the roll alone (a pan moves a wide lens's corners more)
    roll = abs(float(u[2]) / f) * 0.5 * math.hypot(w, h)
    if not (motion(u) <= max_shift and roll <= max_shift):
        return e, np.zeros(3)
    out = warp(e.astype(np.float32), u).astype(np.float64).reshape(e.shape)
    return out, u / f


def psnr_rotation_aligned(
    estimate,
    reference,
    K,
    *,
    data_range: float = 1.0,
    border: int = 8,
    max_shift: float = MAX_ALIGN_SHIFT_PX,
) -> float:
    """PSNR (dB) after :func:`align_rotation` (``border`` should exceed the motion)."""
    aligned, _ = align_rotation(estimate, reference, K, max_shift=max_shift, border=border)
    return psnr(aligned, reference, data_range=data_range, border=border)


def psnr_pose_aligned(
    estimate,
    reference,
    K,
    depth,
    cor,
    *,
    data_range: float = 1.0,
    border: int = 8,
    max_shift: float = MAX_ALIGN_SHIFT_PX,
) -> float:
    """PSNR (dB) after :func:`align_pose` (``border`` should exceed the motion)."""
    aligned, _ = align_pose(
        estimate, reference, K, depth=depth, cor=cor, max_shift=max_shift, border=border
    )
    return psnr(aligned, reference, data_range=data_range, border=border)
