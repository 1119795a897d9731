"""Result folders of ``dualdeblur deblur``: read its inputs, deblur, write (whole or not at
all) and read back.

A capture folder holds :data:`CAPTURE_FILES`; :func:`read_pair` reads them (or
any three files) and :func:`deblur_pair` deblurs the pair into a result folder,
as ``dualdeblur deblur`` and ``dualdeblur batch`` do.

Layout of a result folder::

    narrow.png, wide.png          deblurred images (the input's bit depth)
    depth_narrow.npy, depth_wide.npy   float32 metres
    depth_narrow_mm.png, depth_wide_mm.png   16-bit depth in millimetres (0: unknown,
                                  65535: that far or farther)
    depth_narrow.png, depth_wide.png   coloured previews (near = bright)
    confidence_narrow.npy, confidence_narrow.png   the narrow depth's confidence in
                                  [0, 1] (float32; 8-bit grey), when a depth step ran
    disparity_narrow.npy          float32 pixels along the baseline, f_n |baseline| / depth
                                  (written when the rig is known, as by ``deblur``)
    depth_wide_measured.png       white where the wide depth comes from stereo
    poses.npy                     (N, 3) rotation vectors of the pose grid (radians)
    mdf_narrow.npy, mdf_wide.npy  (N,) MDFs on those poses
    result.json                   COR, settings, per-stage timings, history, version,
                                  depth check (``depth_trusted``, ``depth_misregistration_px``),
                                  inputs (the three files read)
    report.png                    blurred vs deblurred crops, MDFs, depth
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ._version import __version__
from .camera import LENSES, Rig, RigError, read_rig
from .io import image_bit_depth, output_folder, prepare_output, read_image, write_image
from .photo import write_photo
from .pipeline import Result, Settings, deblur, settings_dict
from .pipeline.checks import (  # re-exported: the limits of a result's settings
    MAX_BLUR_SHARE,
    MAX_START_POSES_PER_AXIS,
    MIN_LEVEL_SIDE_PX,
    check_limits,
)
from .report import depth_preview, plot_result

__all__ = [
    "CAPTURE_FILES",
    "MAX_BLUR_SHARE",
    "MAX_START_POSES_PER_AXIS",
    "MIN_LEVEL_SIDE_PX",
    "BlurredPair",
    "capture_files",
    "check_limits",
    "deblur_pair",
    "read_pair",
    "read_result",
    "write_result",
]

#: The files of a capture folder (narrow image, wide image, rig), as ``dualdeblur synth``
#: writes them.
CAPTURE_FILES = ("narrow.png", "wide.png", "rig.toml")


@dataclass(frozen=True)
class BlurredPair:
    """A blurred dual-lens pair read from its files, ready to deblur.

    Attributes
    ----------
    narrow, wide : (H, W, 3) float32 ndarray in [0, 1], RGB
        The blurred images (a grey file is repeated in three channels); each
        has its lens's size in ``rig``.
    rig : Rig
        As the rig file says (its COR is where DL-BMD starts).
    paths : tuple of 3 Path
        The narrow image, wide image and rig files read.
    bit_depth : {8, 16}
        The narrow file's: the deblurred PNGs are written in it.
    """

    narrow: np.ndarray
    wide: np.ndarray
    rig: Rig
    paths: tuple[Path, Path, Path]
    bit_depth: int


def capture_files(folder) -> tuple[Path, Path, Path]:
    """The narrow image, wide image and rig file of the capture folder ``folder``.

    Raises
    ------
    FileNotFoundError
        ``folder`` is not a folder (the files themselves are checked by
        :func:`read_pair`).
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder}: no such capture folder")
    return tuple(folder / name for name in CAPTURE_FILES)


def read_pair(narrow, wide, rig) -> BlurredPair:
    """Read a blurred pair: the narrow and wide image files and the rig file.

    Parameters
    ----------
    narrow, wide : str or Path
        8- or 16-bit PNG / TIFF / JPEG, RGB or grey.
    rig : str or Path
        A rig TOML file (:func:`dualdeblur.camera.read_rig`).

    Returns
    -------
    BlurredPair

    Raises
    ------
    FileNotFoundError, ValueError
        A file that is missing or cannot be read (:func:`dualdeblur.io.read_image`).
    RigError
        An invalid rig file, or an image whose size is not its lens's in the rig
        (the message names both files and both sizes).
    """
    paths = (Path(narrow), Path(wide), Path(rig))
    the_rig = read_rig(paths[2])
    imgs = []
    for which, path in zip(LENSES, paths[:2], strict=True):
        img = read_image(path)
        if img.ndim == 2:
            img = np.repeat(img[..., None], 3, axis=2)
        lens = the_rig.lens(which)
        if img.shape[:2] != lens.shape:
            raise RigError(
                f"{path} is {img.shape[1]}x{img.shape[0]} but {paths[2]} says the "
                f"{which} lens is {lens.width}x{lens.height}; fix the rig or the image"
            )
        imgs.append(img)
    return BlurredPair(imgs[0], imgs[1], the_rig, paths, image_bit_depth(paths[0]))


def deblur_pair(
    pair: BlurredPair,
    out,
    *,
    settings: Settings | None = None,
    progress: Callable[[str], None] | None = None,
) -> Result:
    """Deblur ``pair`` with DL-BMD and write the result folder ``out``.

    What ``dualdeblur deblur`` does: :func:`dualdeblur.pipeline.deblur`, then
    :func:`write_result` with the blurred pair (for the report figure), the
    input's bit depth and the input files in ``result.json`` (``"inputs"``).

    Parameters
    ----------
    pair : BlurredPair
        From :func:`read_pair`.
    out : str or Path
        The result folder: it must not exist, or be empty (checked before any work);
        its parent folder must exist.
    settings : Settings, optional
    progress : callable(str), optional
        As :func:`dualdeblur.pipeline.deblur`'s.

    Returns
    -------
    Result
        What was written.

    Raises
    ------
    FileExistsError, FileNotFoundError
        ``out`` exists and is not an empty folder, or its parent is missing, or
        another run writes it (:func:`dualdeblur.io.claim_output`).
    ValueError
        Settings the pair's size cannot hold (:func:`check_limits`).
    """
    prepare_output(out).rmdir()  # refuse an existing output before any work
    res = deblur(pair.narrow, pair.wide, pair.rig, settings=settings, progress=progress)
    write_result(
        res,
        out,
        blurred={"narrow": pair.narrow, "wide": pair.wide},
        bit_depth=pair.bit_depth,
        meta={"inputs": [str(p) for p in pair.paths]},
        rig=pair.rig,
    )
    return res


def write_result(
    result: Result,
    path,
    *,
    blurred=None,
    bit_depth: int = 8,
    meta=None,
    rig: Rig | None = None,
    photos=None,
    quality: int | None = None,
    extra_files=None,
) -> Path:
    """Write a result folder (never overwrites; whole or not at all).

    Parameters
    ----------
    result : Result
    path : str or Path, folder to create
    blurred : {"narrow", "wide": (H, W, 3)} optional, for the report figure
    bit_depth : 8 or 16, of the deblurred PNGs
    meta : dict, optional, extra entries for ``result.json`` (inputs, …)
    rig : Rig, optional
        The pair's rig: with it, also the narrow disparity ``disparity_narrow.npy``.
    photos : {"narrow", "wide": (file name, (H, W, 3) image, PhotoInfo)}, optional
        Write these images as photos (:func:`dualdeblur.photo.write_photo`:
        the format of the name's suffix, the photo's bit depth and EXIF) in
        place of ``narrow.png`` and ``wide.png`` (the phone workflow).
    quality : int, optional
        JPEG quality of ``photos`` (default :data:`dualdeblur.photo.JPEG_QUALITY`).
    extra_files : {name: text}, optional
        Text files written beside the results (the phone workflow's ``rig.toml``).
    """
    path = Path(path)
    with output_folder(path) as tmp:
        for k in LENSES:
            if photos is None:
                write_image(tmp / f"{k}.png", getattr(result, k), bit_depth=bit_depth)
            else:
                name, image, info = photos[k]
                kw = {} if quality is None else {"quality": quality}
                write_photo(tmp / name, image, like=info, **kw)
            z = getattr(result, f"depth_{k}").astype(np.float32)
            np.save(tmp / f"depth_{k}.npy", z)
            write_image(tmp / f"depth_{k}_mm.png", depth_mm_image(z), bit_depth=16)
            write_image(tmp / f"depth_{k}.png", depth_preview(z))
            np.save(tmp / f"mdf_{k}.npy", getattr(result, f"mdf_{k}"))
        write_image(tmp / "depth_wide_measured.png", result.depth_wide_measured.astype(np.float32))
        b = 0.0 if rig is None else float(np.hypot(*np.asarray(rig.baseline)[:2]))
        if b > 0:
            with np.errstate(divide="ignore"):
                d = rig.narrow.focal_px * b / result.depth_narrow.astype(np.float64)
            np.save(tmp / "disparity_narrow.npy", d.astype(np.float32))
        if result.depth_confidence is not None:
            conf = np.clip(result.depth_confidence, 0, 1).astype(np.float32)
            np.save(tmp / "confidence_narrow.npy", conf)
            write_image(tmp / "confidence_narrow.png", conf)
        np.save(tmp / "poses.npy", result.poses)
        doc = {
            "dualdeblur_version": __version__,
            "cor": result.cor.tolist(),
            "depth_trusted": result.depth_trusted,
            "depth_misregistration_px": _finite_or_none(result.depth_misregistration_px),
            "timings_s": result.timings,
            "final_iteration_timings_s": result.final_timings,
            "settings": settings_dict(result.settings) if result.settings else None,
            "history": result.history,
        }
        if meta:
            doc.update(meta)
        for name, text in (extra_files or {}).items():
            (tmp / name).write_text(text)
        (tmp / "result.json").write_text(json.dumps(doc, indent=2, default=_json) + "\n")
        if blurred is not None:
            plot_result(blurred, result, tmp / "report.png")
    return path


def depth_mm_image(depth) -> np.ndarray:
    """A depth map (metres) as the [0, 1] image whose 16-bit PNG holds millimetres.

    Parameters
    ----------
    depth : (H, W) float ndarray, metres

    Returns
    -------
    (H, W) float64 ndarray in [0, 1]
        ``mm / 65535``: written with ``bit_depth=16`` each pixel is the depth
        in whole millimetres; NaN (unknown) is 0, and depths from 65.535 m on
        (``inf`` included) are 65535.
    """
    mm = np.rint(np.asarray(depth, np.float64) * 1000.0)
    mm = np.where(np.isnan(mm), 0.0, np.clip(mm, 0.0, 65535.0))
    return mm / 65535.0


def _finite_or_none(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def _json(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return o.item()
    if isinstance(o, tuple):
        return list(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def read_result(path) -> dict:
    """Read a result folder into a dict of arrays (and ``"meta"``: result.json).

    Raises
    ------
    FileNotFoundError
        ``path`` is not a folder, or a file of the result is missing.
    ValueError
        A file of the result cannot be read (the message names it): a
        ``result.json`` that is not a JSON table, a damaged ``.npy`` or image.
    """
    path = Path(path)
    if not path.is_dir():
        raise FileNotFoundError(f"{path}: no such result folder")
    doc = path / "result.json"
    if not doc.is_file():
        raise FileNotFoundError(f"{path}: not a dualdeblur result (no result.json)")
    try:
        meta = json.loads(doc.read_text(encoding="utf-8"))
    except (ValueError, UnicodeDecodeError) as exc:
        raise ValueError(
            f"{doc}: not a valid result.json ({exc}); deblur the capture again"
        ) from None
    if not isinstance(meta, dict):
        raise ValueError(
            f"{doc}: not a valid result.json (a JSON table expected, got "
            f"{type(meta).__name__}); deblur the capture again"
        )
    out = {"meta": meta}
    for k in LENSES:
        out[k] = read_image(path / f"{k}.png")
        out[f"depth_{k}"] = _load_npy(path / f"depth_{k}.npy")
        out[f"mdf_{k}"] = _load_npy(path / f"mdf_{k}.npy")
    out["poses"] = _load_npy(path / "poses.npy")
    return out


def _load_npy(path: Path) -> np.ndarray:
    """``np.load`` of a result's array; a missing or damaged file is named."""
    if not path.is_file():
        raise FileNotFoundError(f"{path}: missing from the result folder; deblur it again")
    try:
        return np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        raise ValueError(f"{path}: not a readable .npy array ({exc})") from None
