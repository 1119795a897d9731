"""Information-fidelity image metrics of Sheikh & Bovik: VIF, IFC and VIFp.

VIF in the wavelet domain (:func:`vif`), its pixel-domain variant (:func:`vif_pixel`) and
IFC (:func:`ifc`), with the steerable-pyramid Gaussian-scale-mixture machinery they share.
Definitions, parameters and their validation: docs/metrics.md.

Images are float in [0, 1], ``(H, W)`` or ``(H, W, 3)``; ``border`` pixels are cropped from
every side first. The metrics are computed on grey images (the channel mean of a colour
image, :func:`dualdeblur.colour.grey`) scaled to 0-255, the range their reference
parameters were tuned for.

Conventions: every metric takes ``(estimate, reference)`` in that order; ``reference`` is the
undistorted image (``img1`` / ``ref`` of the MATLAB codes) and ``estimate`` the distorted
one. The order matters.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from ..colour import grey
from .image import _pair

__all__ = [
    "GREY_LEVELS",
    "IFC_NOISE_FLOOR",
    "VIFP_MIN_SIDE",
    "VIFP_SCALES",
    "VIFP_SIGMA_NSQ",
    "VIFP_TOL",
    "VIF_BANDS",
    "VIF_BLOCK",
    "VIF_MIN_SIDE",
    "VIF_ORIENTATIONS",
    "VIF_SCALES",
    "VIF_SIGMA_NSQ",
    "VIF_TOL",
    "ifc",
    "vif",
    "vif_pixel",
]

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


# --- Information fidelity: shared helpers ------------------------------------------------------


def _grey_pair(estimate, reference, border: int, name: str, min_side: int, why: str):
    """Cropped, grey (channel mean), 0-255 float64 images, checked for the metric ``name``."""
    e, r = _pair(estimate, reference, border)
    if e.ndim == 3 and e.shape[2] == 3:
        # the one grey conversion (float32), computed on in float64 like a grey input
        e, r = np.asarray(grey(e), np.float64), np.asarray(grey(r), np.float64)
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
    # imported here, not at the top: pyrtools takes seconds to import (matplotlib, scipy.signal),
    # which every importer of the metrics would pay for PSNR alone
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
        Distorted and reference image; colour is reduced to its channel mean
        (:func:`dualdeblur.colour.grey`). ``H, W >= 72``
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
        Distorted and reference image; colour is reduced to its channel mean
        (:func:`dualdeblur.colour.grey`). ``H, W >= 72``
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
        Distorted and reference image; colour is reduced to its channel mean
        (:func:`dualdeblur.colour.grey`). ``H, W >= 81``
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
