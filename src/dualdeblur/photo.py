"""Users' photo files: JPEG, PNG, TIFF and camera RAW in, JPEG / PNG / TIFF out.

The phone workflow ("tele JPEG + main JPEG in, sharp photos out") reads photos
with their metadata (:func:`read_photo` gives the pixels and a
:class:`PhotoInfo`: size, bit depth, EXIF orientation, focal lengths, exposure
time, capture time, ICC profile) and writes the results (:func:`write_photo`)
with the EXIF block of the photo they came from. Nothing here deblurs.

Conventions
-----------
* Images are float32 (:data:`dualdeblur.colour.DTYPE`) in ``[0, 1]``,
  ``(H, W, 3)`` **RGB** or ``(H, W)`` grey; an alpha channel is dropped.
* Values are **as stored**: sRGB-encoded for JPEG / PNG / TIFF
  (``PhotoInfo.encoding == "srgb"``, whatever ICC profile the file embeds: the
  profile is reported, not applied). Decoding to linear light is **not** done
  here: :func:`dualdeblur.colour.srgb_to_linear` does it. RAW files are decoded
  linearly (``encoding == "linear"``, sRGB primaries, camera white balance).
* The EXIF orientation is applied on read, so the pixels are upright and
  ``PhotoInfo.width`` / ``height`` are those of the upright image; on write the
  EXIF Orientation tag is reset to 1 (the pixels already are upright).
* Every file is written whole or not at all (:func:`dualdeblur.io.atomic_file`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path

import cv2
import numpy as np
from PIL import Image

from dualdeblur.colour import DTYPE
from dualdeblur.exif import (
    ORIENTATION_TAG,
    exif_block,
    exif_for_output,
    icc_colour_space,
    read_metadata,
)
from dualdeblur.io import _check_readable, atomic_file, read_image, write_image

__all__ = [
    "JPEG_QUALITY",
    "PHOTO_SUFFIXES",
    "RAW_SUFFIXES",
    "PhotoError",
    "PhotoInfo",
    "exif_block",
    "read_photo",
    "write_photo",
]

#: The default quality of JPEG results (Pillow's 1..100 scale; saved with 4:4:4 chroma).
JPEG_QUALITY = 95

#: Camera RAW files, read through the optional ``rawpy`` (``pip install 'dualdeblur[raw]'``).
RAW_SUFFIXES = (".dng", ".cr2", ".cr3", ".nef", ".arw", ".rw2", ".orf", ".raf")

#: Every file ending :func:`read_photo` reads (lower case; matched case-insensitively).
PHOTO_SUFFIXES = (".jpg", ".jpeg", ".png", ".tif", ".tiff") + RAW_SUFFIXES

_JPEG_SUFFIXES = (".jpg", ".jpeg")
_WRITE_SUFFIXES = _JPEG_SUFFIXES + (".png", ".tif", ".tiff")
_MIN_SIDE = 16  # px: smaller images are refused
# LibRaw's ``flip`` (applied by rawpy) -> the EXIF orientation it stands for
_LIBRAW_FLIP_TO_ORIENTATION = {0: 1, 1: 2, 3: 3, 2: 4, 4: 5, 6: 6, 7: 7, 5: 8}


class PhotoError(ValueError):
    """A photo file that cannot be used; one-line message naming the file."""


@dataclass(frozen=True)
class PhotoInfo:
    """What :func:`read_photo` found in a photo file besides its pixels.

    Attributes
    ----------
    path : pathlib.Path
        The file read.
    format : str
        ``"JPEG"``, ``"PNG"``, ``"TIFF"`` or ``"RAW"`` (from the file's content).
    width, height : int
        Pixels, after the EXIF orientation is applied (the upright image's size).
    bit_depth : int
        8 or 16: what a result of this photo should be written in (16 for files of
        more than 8 bits per channel and for RAW files).
    orientation : int
        The EXIF Orientation (1-8) that was applied; 1 if the file has none.
    encoding : str
        ``"srgb"`` (JPEG / PNG / TIFF: values as stored) or ``"linear"`` (RAW decoded
        linearly).
    focal_mm : float or None
        EXIF FocalLength, millimetres.
    focal_mm35 : float or None
        EXIF FocalLengthIn35mmFilm, millimetres (35 mm-equivalent).
    focal_plane_px_per_mm : float or None
        EXIF FocalPlaneXResolution in pixels per millimetre of the sensor (its
        FocalPlaneResolutionUnit applied): with ``focal_mm``, the focal length in
        pixels of a photo at the camera's own resolution.
    exposure_s : float or None
        EXIF ExposureTime, seconds.
    timestamp_s : float or None
        DateTimeOriginal (+ SubSecTimeOriginal) as seconds since the epoch, the
        camera's naive local time taken as UTC (differences between photos are
        right; the absolute value is off by the camera's time zone). None if absent.
    has_subsec : bool
        Whether SubSecTimeOriginal was present (and readable).
    make, model : str or None
        EXIF Make and Model.
    icc_description : str or None
        The description of the embedded ICC profile; None if there is no profile,
        ``""`` if the profile's description cannot be read.
    exif : bytes or None
        The EXIF block (starting ``b"Exif\\x00\\x00"``) to carry over to outputs: as
        stored for JPEG / PNG, rebuilt from the readable tags for TIFF / RAW.
    icc_profile : bytes or None
        The embedded ICC profile.
    """

    path: Path
    format: str
    width: int
    height: int
    bit_depth: int
    orientation: int
    encoding: str
    focal_mm: float | None
    focal_mm35: float | None
    exposure_s: float | None
    timestamp_s: float | None
    has_subsec: bool
    make: str | None
    model: str | None
    icc_description: str | None
    exif: bytes | None = field(default=None, repr=False)
    icc_profile: bytes | None = field(default=None, repr=False)
    focal_plane_px_per_mm: float | None = None

    @property
    def is_srgb(self) -> bool:
        """True when there is no ICC profile or its description mentions sRGB."""
        return self.icc_description is None or "srgb" in self.icc_description.lower()


# --------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------


def read_photo(path: str | os.PathLike) -> tuple[np.ndarray, PhotoInfo]:
    """Read a photo file: upright pixels and its metadata.

    Parameters
    ----------
    path : str or path-like
        A JPEG, 8- or 16-bit PNG, 8- or 16-bit TIFF, or a camera RAW file (one of
        :data:`RAW_SUFFIXES`, through the optional ``rawpy``). The ending must be one
        of :data:`PHOTO_SUFFIXES` (any case); a JPEG / PNG / TIFF is read as what its
        content is, whichever of those endings it has.

    Returns
    -------
    image : (H, W, 3) RGB or (H, W) grey float32 ndarray, values in [0, 1]
        With the EXIF orientation applied (all 8), alpha dropped. Values as stored
        (sRGB-encoded) for JPEG / PNG / TIFF, linear light for RAW (see the module's
        conventions).
    info : PhotoInfo
        Its metadata; ``info.width, info.height == W, H``.

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    PhotoError
        A folder, an empty file, an unsupported ending, a file that is not an image
        or is damaged or cut short (never half-decoded), an image of another format
        (GIF, WebP, ...), smaller than 16 px on a side, or a RAW file without
        ``rawpy`` installed.
    PermissionError
        If the file cannot be opened for reading.
    """
    try:
        p = _check_readable(path)
    except FileNotFoundError:
        raise
    except ValueError:
        raise PhotoError(
            f"{path}: not a regular file (a folder?); give the path of a photo file"
        ) from None
    suffix = p.suffix.lower()
    if suffix not in PHOTO_SUFFIXES:
        raise PhotoError(
            f"{p}: unsupported file type {suffix or '(no ending)'!r}; "
            f"supported: {', '.join(PHOTO_SUFFIXES)}"
        )
    if p.stat().st_size == 0:
        raise PhotoError(f"{p}: the file is empty")
    if suffix in RAW_SUFFIXES:
        return _read_raw(p)
    return _read_pillow(p)


def _one_line(err: BaseException) -> str:
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__


def _check_size(p: Path, width: int, height: int) -> None:
    if min(width, height) < _MIN_SIDE:
        raise PhotoError(
            f"{p}: the image is {width}x{height} px; need at least {_MIN_SIDE} px on each side"
        )


def _read_pillow(p: Path) -> tuple[np.ndarray, PhotoInfo]:
    """JPEG (pixels by Pillow) and PNG / TIFF (pixels by :func:`dualdeblur.io.read_image`)."""
    image = None
    try:
        # Pillow refuses a cut-short file on .load() (ImageFile.LOAD_TRUNCATED_IMAGES is
        # False by default, and must stay so): a truncated JPEG is never half-decoded.
        with Image.open(p) as im:
            fmt = {"MPO": "JPEG"}.get(im.format, im.format)
            if fmt not in ("JPEG", "PNG", "TIFF"):
                raise PhotoError(
                    f"{p}: a {im.format} image; supported are JPEG, PNG and TIFF photos "
                    f"and camera RAW ({', '.join(RAW_SUFFIXES)})"
                )
            _check_size(p, *im.size)
            meta = read_metadata(im, rebuild_exif=fmt == "TIFF")
            if fmt == "JPEG":
                im.load()
                if im.mode not in ("L", "RGB"):
                    im = im.convert("RGB")  # CMYK and the like
                image = np.asarray(im, dtype=DTYPE) / DTYPE(255)
                bit_depth = 8
            elif fmt == "PNG":
                stored_size = im.size
                with open(p, "rb") as f:
                    bit_depth = 16 if f.read(25)[24:25] == b"\x10" else 8  # IHDR bit depth
            else:
                # Pillow's TIFF size is the upright one: the stored one is in the tags
                stored_size = (int(im.tag_v2[256]), int(im.tag_v2[257]))
                bits = im.tag_v2.get(258, 8)  # BitsPerSample
                bits = max(bits) if isinstance(bits, tuple | list) else bits
                bit_depth = 16 if int(bits) > 8 else 8
    except (PhotoError, MemoryError, PermissionError):
        raise
    except Exception as err:  # any decoder error: the file is damaged or not an image
        raise PhotoError(
            f"{p}: cannot decode the image ({_one_line(err)}); "
            "the file is damaged, cut short or not a JPEG/PNG/TIFF image"
        ) from err
    orientation = meta["orientation"]
    if image is None:
        # PNG / TIFF: 16-bit RGB needs OpenCV (Pillow reduces 16-bit RGB to 8 bits)
        try:
            image = read_image(p)
        except ValueError as err:
            raise PhotoError(f"{p}: cannot decode the image ({_one_line(err)})") from err
        if fmt == "TIFF" and orientation != 1 and _opencv_orients_tiff(bit_depth):
            orientation = 1  # OpenCV's TIFF decoder turned it upright already
            if meta["orientation"] in (5, 6, 7, 8):
                stored_size = stored_size[::-1]
        if image.shape[1::-1] != stored_size:
            raise PhotoError(
                f"{p}: decoded {image.shape[1]}x{image.shape[0]} px but the file says "
                f"{stored_size[0]}x{stored_size[1]}; the file is damaged"
            )
    image = _upright(image, orientation)
    info = PhotoInfo(
        path=p,
        format=fmt,
        width=image.shape[1],
        height=image.shape[0],
        bit_depth=bit_depth,
        encoding="srgb",
        **meta,
    )
    return image, info


#: bits (8, 16) -> whether OpenCV's TIFF decoder applies the Orientation tag itself
_OPENCV_ORIENTS_TIFF: dict[int, bool] = {}


def _opencv_orients_tiff(bit_depth: int) -> bool:
    """Whether :func:`dualdeblur.io.read_image` gives a TIFF of ``bit_depth`` upright.

    OpenCV ignores the EXIF orientation of PNG and JPEG files under
    ``IMREAD_UNCHANGED``, but its TIFF decoder (libtiff) applies the TIFF
    Orientation tag itself, at least in recent versions. Which one this OpenCV
    does is found once per bit depth by decoding a 3 x 2 TIFF stored with
    Orientation 7 (a transpose and two flips: every orientation differs from it).
    """
    if bit_depth not in _OPENCV_ORIENTS_TIFF:
        stored = np.arange(6, dtype=np.uint8 if bit_depth == 8 else np.uint16).reshape(2, 3)
        stored *= 1 if bit_depth == 8 else 1000
        buf = BytesIO()
        Image.fromarray(stored).save(buf, format="TIFF", tiffinfo={ORIENTATION_TAG: 7})
        got = cv2.imdecode(np.frombuffer(buf.getvalue(), np.uint8), cv2.IMREAD_UNCHANGED)
        upright = _upright(stored, 7).astype(stored.dtype)
        _OPENCV_ORIENTS_TIFF[bit_depth] = got is not None and np.array_equal(got, upright)
    return _OPENCV_ORIENTS_TIFF[bit_depth]


def _read_raw(p: Path) -> tuple[np.ndarray, PhotoInfo]:
    """A camera RAW file, decoded linearly by rawpy (LibRaw)."""
    try:
        import rawpy
    except ImportError:
        raise PhotoError(
            f"{p}: reading RAW files needs rawpy: pip install 'dualdeblur[raw]'"
        ) from None
    try:
        with rawpy.imread(str(p)) as raw:
            flip = int(getattr(raw.sizes, "flip", 0) or 0)
            rgb = raw.postprocess(
                gamma=(1, 1),
                no_auto_bright=True,
                output_bps=16,
                use_camera_wb=True,
                output_color=rawpy.ColorSpace.sRGB,
            )
    except (MemoryError, PermissionError):
        raise
    except Exception as err:  # LibRawError and its kind: not a RAW file LibRaw can decode
        raise PhotoError(
            f"{p}: cannot decode the RAW file ({_one_line(err)}); "
            "the file is damaged or of a camera LibRaw does not know"
        ) from err
    rgb = np.asarray(rgb)
    if rgb.ndim == 3 and rgb.shape[2] == 1:
        rgb = rgb[:, :, 0]
    scale = 65535.0 if rgb.dtype == np.uint16 else 255.0
    image = (rgb.astype(DTYPE) / DTYPE(scale)).astype(DTYPE)
    _check_size(p, image.shape[1], image.shape[0])
    meta = _raw_metadata(p)
    meta["orientation"] = _LIBRAW_FLIP_TO_ORIENTATION.get(flip, 1)  # LibRaw applied it
    info = PhotoInfo(
        path=p,
        format="RAW",
        width=image.shape[1],
        height=image.shape[0],
        bit_depth=16,
        encoding="linear",
        **meta,
    )
    return image, info


def _raw_metadata(p: Path) -> dict:
    """EXIF of a TIFF-based RAW (DNG, CR2, NEF, ARW) through Pillow; nothing for others."""
    try:
        with Image.open(p) as im:
            return read_metadata(im, rebuild_exif=True)
    except Exception:  # not TIFF-based (CR3, RAF, ORF, RW2), or unreadable: no metadata
        return read_metadata(None, rebuild_exif=True)


def _upright(image: np.ndarray, orientation: int) -> np.ndarray:
    """The stored pixels turned upright as the EXIF ``orientation`` (1-8) says."""
    a = image
    if orientation == 2:  # mirrored left-right
        a = a[:, ::-1]
    elif orientation == 3:  # rotated 180 degrees
        a = a[::-1, ::-1]
    elif orientation == 4:  # mirrored top-bottom
        a = a[::-1]
    elif orientation == 5:  # mirrored along the main diagonal
        a = a.swapaxes(0, 1)
    elif orientation == 6:  # turn 90 degrees clockwise to view
        a = np.rot90(a, -1)
    elif orientation == 7:  # mirrored along the anti-diagonal
        a = a[::-1, ::-1].swapaxes(0, 1)
    elif orientation == 8:  # turn 90 degrees counter-clockwise to view
        a = np.rot90(a, 1)
    return np.ascontiguousarray(a, dtype=DTYPE)


# --------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------


def write_photo(
    path: str | os.PathLike,
    image: np.ndarray,
    *,
    like: PhotoInfo | None = None,
    quality: int = JPEG_QUALITY,
    bit_depth: int | None = None,
) -> Path:
    """Write an upright image as a JPEG, PNG or TIFF, with the metadata of a photo.

    Parameters
    ----------
    path : str or path-like
        Ends in ``.jpg`` / ``.jpeg`` (8-bit, 4:4:4 chroma), ``.png``, ``.tif`` or
        ``.tiff`` (8 or 16 bit, through :func:`dualdeblur.io.write_image`); its folder
        must exist. Written whole or not at all; an existing file is replaced.
    image : (H, W) or (H, W, 3) RGB float ndarray, values in [0, 1]
        Upright pixels, values as they are to be stored (clipped to [0, 1], scaled,
        rounded).
    like : PhotoInfo, optional
        The photo this result comes from. A JPEG gets its EXIF block, with the
        Orientation set to 1 and the pixel dimensions set to the image's (no
        thumbnail; if the block cannot be rewritten, or is too long for a JPEG, the
        file is written without EXIF), and its ICC profile when the profile is for
        the image's colour type (RGB or grey). PNG / TIFF get neither.
    quality : int
        JPEG quality, 1..100 (checked for every format).
    bit_depth : {8, 16}, optional
        Bits per channel; default ``like.bit_depth`` if ``like`` is given, else 8.
        A JPEG is always 8-bit (a ``bit_depth`` of 16 asked for one is refused; one
        taken from ``like`` is ignored).

    Returns
    -------
    pathlib.Path
        The path written.

    Raises
    ------
    ValueError
        Unknown ending, ``quality`` outside 1..100, ``bit_depth`` not 8 or 16 (or 16
        for a JPEG), an image that is not an ``(H, W)`` / ``(H, W, 3)`` array of
        finite floats; the message says what was expected and what was given.
    FileNotFoundError
        If the folder of ``path`` does not exist.
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix not in _WRITE_SUFFIXES:
        raise ValueError(
            f"write_photo: {p} must end in one of {', '.join(_WRITE_SUFFIXES)}, "
            f"got {suffix or '(no ending)'!r}"
        )
    if (
        isinstance(quality, bool)
        or not isinstance(quality, int | np.integer)
        or not 1 <= quality <= 100
    ):
        raise ValueError(f"write_photo: quality must be an integer in 1..100, got {quality!r}")
    is_jpeg = suffix in _JPEG_SUFFIXES
    if bit_depth is not None and bit_depth not in (8, 16):
        raise ValueError(f"write_photo: bit_depth must be 8 or 16, got {bit_depth!r}")
    if is_jpeg and bit_depth == 16:
        raise ValueError(
            f"write_photo: a JPEG is 8-bit, got bit_depth 16 for {p}; write .png or .tif "
            "for 16 bits"
        )
    depth = bit_depth if bit_depth is not None else (like.bit_depth if like else 8)
    img = np.asarray(image)
    if not (img.ndim == 2 or (img.ndim == 3 and img.shape[2] == 3)) or not np.issubdtype(
        img.dtype, np.floating
    ):
        raise ValueError(
            "write_photo: image must be a float (H, W) or (H, W, 3) RGB array in [0, 1], "
            f"got shape {img.shape} dtype {img.dtype}"
        )
    if not np.all(np.isfinite(img)):
        raise ValueError("write_photo: image must be finite, got NaN/inf pixels")
    if not p.parent.is_dir():
        raise FileNotFoundError(
            f"write_photo: folder {str(p.parent)!r} does not exist; create it first"
        )
    if not is_jpeg:
        return write_image(p, img, depth)

    pixels = np.rint(np.clip(img.astype(np.float64), 0.0, 1.0) * 255).astype(np.uint8)
    out = Image.fromarray(pixels)
    options: dict = {"quality": int(quality), "subsampling": 0}  # 0: 4:4:4, full-res chroma
    if like is not None:
        exif = exif_for_output(like.exif, width=img.shape[1], height=img.shape[0])
        if exif is not None:
            options["exif"] = exif
        if like.icc_profile and icc_colour_space(like.icc_profile) == (
            b"GRAY" if img.ndim == 2 else b"RGB "
        ):
            options["icc_profile"] = like.icc_profile
    with atomic_file(p, suffix=p.suffix) as tmp:
        out.save(tmp, format="JPEG", **options)
    return p
