"""Score a result folder of ``dualdeblur deblur`` against the truth of a simulated capture.

:func:`evaluate` reads a result folder (:func:`dualdeblur.results.read_result`)
and a capture's ``truth/`` folder (:func:`dualdeblur.synth.write_capture`)
and returns plain figures: PSNR and SSIM of each deblurred view, the PSNR
after a camera alignment (a blind estimate is defined up to a global pose),
the depth RMSE, the COR error; with the capture folder next to ``truth/``
also the blurred input's figures, the depth of the blurred pair and of the
sharp truth pair (:func:`blurred_pair_figures`) and the reblur residual
(:func:`reblur_residual`).

Conventions: images are float32 in ``[0, 1]``; depth in metres; COR in
metres, wide-lens frame; residuals in grey levels of 255. ``border`` pixels
are left out on every side of every image (replicated-border effects).
"""

from __future__ import annotations

import contextlib
import json
from pathlib import Path

import numpy as np

from .blur import LensBlur
from .camera import LENSES, Rig, read_rig
from .colour import grey
from .io import read_image
from .metrics import (
    bad_pixel_ratio,
    depth_psnr,
    depth_rmse,
    psnr,
    psnr_aligned,
    psnr_pose_aligned,
    psnr_rotation_aligned,
    ssim,
)
from .pipeline.checks import smoothed_correlation
from .results import read_result
from .solve.depth import estimate_depth

__all__ = [
    "ALIGNED_LINES",
    "DEFAULT_BORDER",
    "blurred_pair_figures",
    "evaluate",
    "field_split",
    "reblur_residual",
]

#: Pixels left out at each image border by default.
DEFAULT_BORDER = 8

#: The PSNRs after a camera alignment beyond the translation, as (figure key, label);
#: :func:`evaluate` gives each for the result (``key``) and the blurred input
#: (``key + "_blurred"``) when the rig is next to ``truth/``.
ALIGNED_LINES = (
    (
        "psnr_rotation_aligned",
        "rotation-aligned PSNR (after the best camera rotation K R K^-1: the global pose a "
        "translation matches only near the centre of a wide lens)",
    ),
    (
        "psnr_pose_aligned",
        "pose-aligned PSNR (after the best camera pose about the true COR, with the true "
        "depth: the rotation's parallax too)",
    ),
)


def _seen(masks, lens: str) -> np.ndarray | None:
    """The pixels of ``lens`` the simulator's source saw (not disoccluded); None: all."""
    key = f"disoccluded_{lens}"
    return ~masks[key] if key in masks.files else None


def evaluate(result_dir, truth_dir, *, border: int = DEFAULT_BORDER) -> dict:
    """Figures of a result folder against the truth folder of a simulated capture.

    Parameters
    ----------
    result_dir : str or Path
        A folder written by :func:`dualdeblur.results.write_result`.
    truth_dir : str or Path
        The ``truth/`` folder of a capture written by
        :func:`dualdeblur.synth.write_capture`. Its parent (the capture folder),
        when it holds ``rig.toml`` and the blurred ``narrow.png``/``wide.png``,
        adds the figures that need them.
    border : int
        Pixels left out at each image border.

    Returns
    -------
    dict
        ``"narrow"``, ``"wide"``: dicts of the view's figures: ``psnr`` (dB),
        ``ssim``, ``psnr_aligned`` (dB, after the best sub-pixel translation),
        ``depth_rmse_m``, ``depth_bad_pixel_ratio`` (relative error over
        :data:`dualdeblur.metrics.BAD_PIXEL_THRESHOLD`) and ``depth_psnr_db``
        (peak: the true depth's range; left out for a constant true depth),
        over the pixels the source saw; with the rig, the
        :data:`ALIGNED_LINES` figures; with the blurred view, the same figures
        of the blurred input (``*_blurred``); for the wide view, with the
        result's ``depth_wide_measured.png``, :func:`field_split` of its depth;
        with the whole capture, :func:`blurred_pair_figures`' per-view entries.
        ``"cor_error_m"``: distance of the result's COR to the true one
        (metres); ``"depth_trusted"``, ``"depth_misregistration_px"`` when the
        result has its depth check; ``"reblur_rms_255"`` (and
        ``"reblur_rms_truth_255"``) with the whole capture;
        ``"noise_sigma_255"`` when the truth records the capture's noise.

    Raises
    ------
    ValueError
        ``truth_dir`` has no ``truth.json``, or a result view's size is not
        its truth's.
    FileNotFoundError
        ``result_dir`` is not a result folder.
    """
    truth_dir = Path(truth_dir)
    if not (truth_dir / "truth.json").is_file():
        raise ValueError(f"{truth_dir}: not a truth folder (no truth.json)")
    res = read_result(result_dir)
    masks = np.load(truth_dir / "masks.npz")
    capture = truth_dir.parent
    rig_file = capture / "rig.toml"
    rig = read_rig(rig_file) if rig_file.is_file() else None
    meta = json.loads((truth_dir / "truth.json").read_text())
    out = {}
    _check_same_capture(res, capture, result_dir)
    for k in LENSES:
        sharp = read_image(truth_dir / f"{k}.png")
        z = np.load(truth_dir / f"depth_{k}.npy")
        if sharp.shape != res[k].shape:
            raise ValueError(
                f"{result_dir}/{k}.png is {res[k].shape[1]}x{res[k].shape[0]} but "
                f"the truth is {sharp.shape[1]}x{sharp.shape[0]}"
            )
        row = {
            "psnr": psnr(res[k], sharp, border=border),
            "ssim": ssim(res[k], sharp, border=border),
            "psnr_aligned": psnr_aligned(res[k], sharp, border=border),
        }
        if rig is not None:
            K = rig.lens(k).K
            # the true pose about the true COR, with the true depth (align_pose)
            cor = rig.with_cor(meta["cor"]).lens_cor(k)
            row["psnr_rotation_aligned"] = psnr_rotation_aligned(res[k], sharp, K, border=border)
            row["psnr_pose_aligned"] = psnr_pose_aligned(res[k], sharp, K, z, cor, border=border)
        blurred = capture / f"{k}.png"
        if blurred.is_file():
            b = read_image(blurred)
            row["psnr_blurred"] = psnr(b, sharp, border=border)
            row["ssim_blurred"] = ssim(b, sharp, border=border)
            row["psnr_aligned_blurred"] = psnr_aligned(b, sharp, border=border)
            if rig is not None:
                row["psnr_rotation_aligned_blurred"] = psnr_rotation_aligned(
                    b, sharp, K, border=border
                )
                row["psnr_pose_aligned_blurred"] = psnr_pose_aligned(
                    b, sharp, K, z, cor, border=border
                )
        seen = _seen(masks, k)
        row["depth_rmse_m"] = depth_rmse(res[f"depth_{k}"], z, mask=seen, border=border)
        row["depth_bad_pixel_ratio"] = bad_pixel_ratio(
            res[f"depth_{k}"], z, mask=seen, border=border
        )
        with contextlib.suppress(ValueError):  # a constant true depth has no PSNR peak
            row["depth_psnr_db"] = depth_psnr(res[f"depth_{k}"], z, mask=seen, border=border)
        field = Path(result_dir) / "depth_wide_measured.png"
        if k == "wide" and field.is_file():
            measured = read_image(field) > 0.5
            row.update(field_split(res["depth_wide"], z, measured, seen=seen, border=border))
        out[k] = row
    out["cor_error_m"] = float(
        np.linalg.norm(np.asarray(res["meta"]["cor"]) - np.asarray(meta["cor"]))
    )
    if "depth_trusted" in res["meta"]:  # results written since the depth check
        out["depth_trusted"] = bool(res["meta"]["depth_trusted"])
        out["depth_misregistration_px"] = res["meta"]["depth_misregistration_px"]
    if all((capture / f).is_file() for f in ("narrow.png", "wide.png", "rig.toml")):
        extra = blurred_pair_figures(res, capture, truth_dir, border=border)
        for k in LENSES:
            out[k].update(extra.pop(k))
        out.update(extra)
    if "noise_sigma_255" in meta:
        out["noise_sigma_255"] = float(meta["noise_sigma_255"])
    return out


#: Smallest correlation (after a Gaussian of 2 % of the longer side) between a
#: result's view and the capture's blurred view for the result to be of that
#: capture; a deblurred view of the same capture scores above 0.9 on the bench's
#: captures, another scene near 0.
SAME_CAPTURE_MIN_CORRELATION = 0.5


def _check_same_capture(res: dict, capture: Path, result_dir) -> None:
    """Refuse a truth folder whose capture is not the one the result deblurred."""
    for k in LENSES:
        blurred = capture / f"{k}.png"
        if not blurred.is_file():
            return
        b = grey(read_image(blurred))
        r = grey(res[k])
        if b.shape != r.shape:
            return  # the size check below names it
        c = smoothed_correlation(r, b, 0.02 * max(b.shape))
        if c < SAME_CAPTURE_MIN_CORRELATION:
            raise ValueError(
                f"{result_dir}/{k}.png does not look like a deblurred {blurred} (correlation "
                f"{c:.2f}, expected at least {SAME_CAPTURE_MIN_CORRELATION}): is the truth "
                "folder the one of the capture this result was deblurred from?"
            )


def field_split(depth, depth_truth, measured, *, seen=None, border: int = DEFAULT_BORDER) -> dict:
    """Wide depth RMSE inside the narrow lens's field of view and outside it (extrapolated).

    Parameters
    ----------
    depth, depth_truth : (H, W) float ndarray, metres
        The estimated and the true wide depth.
    measured : (H, W) or (H, W, C) bool ndarray
        True where the wide depth comes from stereo (inside the narrow lens's
        field of view); of an RGB mask the first channel.
    seen : (H, W) bool ndarray, optional
        Pixels to score (default all).
    border : int
        Pixels left out at each border.

    Returns
    -------
    dict
        ``"depth_rmse_in_field_m"`` and ``"depth_rmse_extrapolated_m"``
        (metres), each only where that part has a pixel to score.
    """
    measured = measured[..., 0] if measured.ndim == 3 else measured
    ok = np.ones(depth_truth.shape, bool) if seen is None else seen
    out = {}
    for name, part in (("in_field", measured), ("extrapolated", ~measured)):
        if np.any(part & ok):
            out[f"depth_rmse_{name}_m"] = depth_rmse(
                depth, depth_truth, mask=part & ok, border=border
            )
    return out


def reblur_residual(
    rig: Rig, cor, sharp: dict, depth: dict, poses, mdf: dict, blurred: dict, *, border: int
) -> dict:
    """RMS of a sharp pair blurred by the model against the blurred pair (grey levels of 255).

    Parameters
    ----------
    rig : Rig
        The capture's rig (its COR is replaced by ``cor``).
    cor : (3,) array_like, metres
        Centre of rotation, wide-lens frame.
    sharp, depth, mdf, blurred : dict
        Keyed by lens name: ``(H, W, 3)`` float32 sharp and blurred images in
        [0, 1], ``(H, W)`` depth (metres), ``(N,)`` MDF on ``poses``.
    poses : (N, 3) float ndarray, radians
        Rotation vectors of the MDFs' pose grid.
    border : int
        Pixels left out at each border.

    Returns
    -------
    dict
        ``"narrow"``, ``"wide"``: the RMS of each view; ``"both"``: over both
        views' pixels together.

    Notes
    -----
    Each view is ``A(depth, cor, mdf) sharp - blurred`` with the lens's
    :class:`dualdeblur.blur.LensBlur` (Eq. 4 summed over the MDF's poses).
    """
    sq, n = 0.0, 0
    out = {}
    for k in LENSES:
        op = LensBlur.from_rig(rig.with_cor(cor), k, depth[k], poses, mdf[k], cache_maps=False)
        r = (op.forward(sharp[k]) - blurred[k]).astype(np.float64)
        r = r[border : r.shape[0] - border, border : r.shape[1] - border]
        sq += float(np.sum(r**2))
        n += r.size
        out[k] = 255.0 * float(np.sqrt(np.mean(r**2)))
    out["both"] = 255.0 * float(np.sqrt(sq / n))
    return out


def blurred_pair_figures(
    result: dict, capture_dir, truth_dir, *, border: int = DEFAULT_BORDER
) -> dict:
    """Depth RMSE from the blurred pair, and how well the result reblurs to its input.

    Parameters
    ----------
    result : dict
        A result folder as :func:`dualdeblur.results.read_result` reads it.
    capture_dir : str or Path
        The capture folder (``narrow.png``, ``wide.png``, ``rig.toml``).
    truth_dir : str or Path
        Its ``truth/`` folder.
    border : int
        Pixels left out at each border.

    Returns
    -------
    dict
        ``"narrow"``, ``"wide"``: per view, ``depth_rmse_blurred_pair_m`` (the
        depth step on the blurred grey pair; for the wide view also its
        :func:`field_split` with the suffix ``_blurred_pair``),
        ``depth_rmse_truth_pair_m`` (the same step on the sharp truth pair:
        the depth step's own floor) when the truth has its sharp views,
        ``reblur_rms_255`` and ``reblur_rms_truth_255``; at the top,
        ``reblur_rms_255`` and ``reblur_rms_truth_255`` over both views.

    Notes
    -----
    The reblur residual is the deblurred image blurred with the estimated MDF,
    depth and COR against the blurred input (:func:`reblur_residual`): a
    consistent estimate is near the noise level. The same residual of the
    truth (sharp views, true MDFs, depth and COR; ``*_truth_255``, when the
    truth has all of them) is the floor a lattice MDF can reach on a simulated
    capture: the simulator blurs with the continuous trajectory's poses, and a
    blend of the warps at neighbouring lattice poses is not the warp between
    them (bilinear interpolation smooths).
    """
    capture, truth_dir = Path(capture_dir), Path(truth_dir)
    masks = np.load(truth_dir / "masks.npz")
    rig = read_rig(capture / "rig.toml")
    blurred = {k: read_image(capture / f"{k}.png") for k in LENSES}
    out = {"narrow": {}, "wide": {}}

    def pair_depth_rmse(pair, key, split=False) -> None:
        """Depth RMSE per lens of the depth step on one grey image pair."""
        est = estimate_depth(pair["narrow"], pair["wide"], rig)
        for k, z in (("narrow", est.narrow), ("wide", est.wide)):
            zt = np.load(truth_dir / f"depth_{k}.npy")
            seen = _seen(masks, k)
            out[k][f"depth_rmse_{key}_m"] = depth_rmse(z, zt, mask=seen, border=border)
            if split and k == "wide":
                parts = field_split(z, zt, est.wide_measured, seen=seen, border=border)
                out[k].update({f"{n}_{key}": v for n, v in parts.items()})

    pair_depth_rmse({k: grey(blurred[k]) for k in LENSES}, "blurred_pair", split=True)
    if all((truth_dir / f"{k}.png").is_file() for k in LENSES):
        sharp = {k: grey(read_image(truth_dir / f"{k}.png")) for k in LENSES}
        pair_depth_rmse(sharp, "truth_pair")

    def add_reblur(figures: dict, key: str) -> None:
        for k in LENSES:
            out[k][key] = figures[k]
        out[key] = figures["both"]

    estimate = reblur_residual(
        rig,
        result["meta"]["cor"],
        {k: result[k] for k in LENSES},
        {k: result[f"depth_{k}"] for k in LENSES},
        result["poses"],
        {k: result[f"mdf_{k}"] for k in LENSES},
        blurred,
        border=border,
    )
    add_reblur(estimate, "reblur_rms_255")
    files = [f"{k}.png" for k in LENSES] + [
        f"{s}_{k}.npy" for s in ("depth", "mdf") for k in LENSES
    ]
    if all((truth_dir / f).is_file() for f in [*files, "poses.npy"]):
        floor = reblur_residual(
            rig,
            json.loads((truth_dir / "truth.json").read_text())["cor"],
            {k: read_image(truth_dir / f"{k}.png") for k in LENSES},
            {k: np.load(truth_dir / f"depth_{k}.npy") for k in LENSES},
            np.load(truth_dir / "poses.npy"),
            {k: np.load(truth_dir / f"mdf_{k}.npy") for k in LENSES},
            blurred,
            border=border,
        )
        add_reblur(floor, "reblur_rms_truth_255")
    return out
