"""Quality metrics of images and depth maps.

Images (:mod:`.image`, :mod:`.vif`): PSNR, SSIM and the information-fidelity metrics of
Sheikh & Bovik: VIF in the wavelet domain (:func:`vif`), its pixel-domain variant
(:func:`vif_pixel`) and IFC (:func:`ifc`). Depth (:mod:`.depth`): RMSE, PSNR normalised by
the reference depth range (:func:`depth_psnr`) and the share of pixels with a large relative
error (:func:`bad_pixel_ratio`). Registration (:mod:`.registration`): the PSNR after the best
translation, camera rotation or camera pose, a blind estimate being defined up to a global
pose. Definitions, parameters and their validation: docs/metrics.md.

All image metrics take float images in [0, 1] (``data_range = 1``), ``(H, W)`` or
``(H, W, 3)``; ``border`` pixels are cropped from every side first (the replicated image
border of a blur model is not part of the scene). VIF, IFC and VIFp are computed on grey
images (the channel mean, :func:`dualdeblur.colour.grey`) scaled to 0-255, the range their
reference parameters were tuned for.

Conventions: every metric takes ``(estimate, reference)`` in that order; for the information
metrics ``reference`` is the undistorted image (``img1`` / ``ref`` of the MATLAB codes) and
``estimate`` the distorted one. The order matters.
"""

from .depth import BAD_PIXEL_THRESHOLD, bad_pixel_ratio, depth_psnr, depth_rmse
from .image import psnr, ssim
from .registration import (
    MAX_ALIGN_SHIFT_PX,
    align_pose,
    align_rotation,
    align_translation,
    psnr_aligned,
    psnr_pose_aligned,
    psnr_rotation_aligned,
)
from .vif import (
    GREY_LEVELS,
    IFC_NOISE_FLOOR,
    VIF_BANDS,
    VIF_BLOCK,
    VIF_MIN_SIDE,
    VIF_ORIENTATIONS,
    VIF_SCALES,
    VIF_SIGMA_NSQ,
    VIF_TOL,
    VIFP_MIN_SIDE,
    VIFP_SCALES,
    VIFP_SIGMA_NSQ,
    VIFP_TOL,
    ifc,
    vif,
    vif_pixel,
)

__all__ = [
    "BAD_PIXEL_THRESHOLD",
    "GREY_LEVELS",
    "IFC_NOISE_FLOOR",
    "MAX_ALIGN_SHIFT_PX",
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
    "align_pose",
    "align_rotation",
    "align_translation",
    "bad_pixel_ratio",
    "depth_psnr",
    "depth_rmse",
    "ifc",
    "psnr",
    "psnr_aligned",
    "psnr_pose_aligned",
    "psnr_rotation_aligned",
    "ssim",
    "vif",
    "vif_pixel",
]
