"""EXIF and ICC metadata of photos: read the fields dualdeblur uses, write a block.

The metadata half of :mod:`dualdeblur.photo`: :func:`read_metadata` (focal
lengths, exposure time, capture time with sub-seconds, make, model,
orientation, the ICC profile's description, the EXIF block to carry over),
:func:`exif_for_output` (that block for an upright result) and
:func:`exif_block` (a new block, for simulated phone photos). Through Pillow's
``Image.Exif``; the photo tags live in the Exif sub-IFD (``0x8769``).
"""

from __future__ import annotations

import math
import re
import struct
from datetime import UTC, datetime

import numpy as np
from PIL import Image

__all__ = [
    "ORIENTATION_TAG",
    "exif_block",
    "exif_for_output",
    "icc_colour_space",
    "read_metadata",
]

_EXIF_HEADER = b"Exif\x00\x00"
_MAX_JPEG_EXIF = 65533  # bytes: the payload of one JPEG APP1 marker (Pillow's limit too)

# EXIF tags (IFD0, then the Exif sub-IFD)
#: The EXIF Orientation tag (IFD0).
ORIENTATION_TAG = 0x0112
_ORIENTATION, _MAKE, _MODEL = 0x0112, 0x010F, 0x0110
_EXIF_IFD, _GPS_IFD, _INTEROP_IFD, _MAKER_NOTE = 0x8769, 0x8825, 0xA005, 0x927C
_EXPOSURE_TIME, _FOCAL_LENGTH, _FOCAL_35MM = 0x829A, 0x920A, 0xA405
_DATETIME_ORIGINAL, _SUBSEC_ORIGINAL = 0x9003, 0x9291
_PIXEL_X, _PIXEL_Y = 0xA002, 0xA003
_FOCAL_PLANE_X, _FOCAL_PLANE_UNIT = 0xA20E, 0xA210
#: FocalPlaneResolutionUnit codes -> millimetres (EXIF 2.3; 2, inches, is the default)
_UNIT_MM = {2: 25.4, 3: 10.0, 4: 1.0, 5: 0.001}
# IFD0 tags carried over when the EXIF block is rebuilt (TIFF, RAW): not the TIFF layout tags
_CARRIED_IFD0 = (_MAKE, _MODEL, _ORIENTATION, 0x010E, 0x0131, 0x0132, 0x013B, 0x8298)


def read_metadata(im: Image.Image | None, *, rebuild_exif: bool) -> dict:
    """The :class:`PhotoInfo` fields read from EXIF and the ICC profile of ``im``."""
    try:
        exif = im.getexif() if im is not None else Image.Exif()
        ifd0 = dict(exif)
        sub = exif.get_ifd(_EXIF_IFD)
    except Exception:  # a damaged EXIF block: the pixels are still a photo
        exif, ifd0, sub = Image.Exif(), {}, {}

    def tag(t):
        return sub.get(t, ifd0.get(t))

    orientation = _int_or_none(ifd0.get(_ORIENTATION))
    subsec = _subsec(tag(_SUBSEC_ORIGINAL))
    timestamp = _timestamp(tag(_DATETIME_ORIGINAL))
    if timestamp is not None and subsec is not None:
        timestamp += subsec
    if rebuild_exif:
        block = _rebuilt_exif(exif, ifd0, sub)
    else:
        block = im.info.get("exif") or None
        if block is not None and not block.startswith(_EXIF_HEADER):
            block = _EXIF_HEADER + block  # a PNG eXIf chunk holds the TIFF data alone
    icc = (im.info.get("icc_profile") or None) if im is not None else None
    return {
        "orientation": orientation if orientation in range(1, 9) else 1,
        "focal_mm": _positive(tag(_FOCAL_LENGTH)),
        "focal_mm35": _positive(tag(_FOCAL_35MM)),
        "focal_plane_px_per_mm": _focal_plane(tag(_FOCAL_PLANE_X), tag(_FOCAL_PLANE_UNIT)),
        "exposure_s": _positive(tag(_EXPOSURE_TIME)),
        "timestamp_s": timestamp,
        "has_subsec": subsec is not None,
        "make": _text(ifd0.get(_MAKE)),
        "model": _text(ifd0.get(_MODEL)),
        "icc_description": None if icc is None else _icc_description(icc),
        "exif": block,
        "icc_profile": icc,
    }


def _focal_plane(resolution, unit) -> float | None:
    """Pixels per millimetre on the sensor from FocalPlaneXResolution and its unit."""
    res = _positive(resolution)
    code = _int_or_none(unit)
    unit_mm = _UNIT_MM.get(2 if code is None else code)
    if res is None or unit_mm is None:
        return None
    return res / unit_mm


def _rebuilt_exif(exif: Image.Exif, ifd0: dict, sub: dict) -> bytes | None:
    """A clean EXIF block of the photo tags of ``exif`` (not a TIFF file's layout tags)."""
    try:
        out = Image.Exif()
        for t in _CARRIED_IFD0:
            if t in ifd0:
                out[t] = ifd0[t]
        if sub:
            # pointers into the source file would dangle: leave Interop and MakerNote out
            kept = {t: v for t, v in sub.items() if t not in (_INTEROP_IFD, _MAKER_NOTE)}
            out.get_ifd(_EXIF_IFD).update(kept)
        gps = exif.get_ifd(_GPS_IFD)
        if gps:
            out.get_ifd(_GPS_IFD).update(gps)
        if not len(out) and not sub and not gps:
            return None
        return out.tobytes()
    except Exception:  # tags Pillow cannot write back: carry nothing over
        return None


def _float_or_none(value) -> float | None:
    if isinstance(value, tuple | list):
        value = value[0] if value else None
    if value is None:
        return None
    try:
        v = float(value)  # IFDRational, int or str
    except (TypeError, ValueError, ZeroDivisionError):
        return None
    return v if math.isfinite(v) else None


def _positive(value) -> float | None:
    """An EXIF number as a float; None for missing, 0, 0/0 and nonsense."""
    v = _float_or_none(value)
    return v if v is not None and v > 0 else None


def _int_or_none(value) -> int | None:
    v = _float_or_none(value)
    return int(v) if v is not None and v == int(v) else None


def _text(value) -> str | None:
    if isinstance(value, bytes):
        value = value.decode("latin-1")
    if not isinstance(value, str):
        return None
    value = value.replace("\x00", " ").strip()
    return value or None


_DATETIME = re.compile(r"(\d{4})[:-](\d{2})[:-](\d{2})[ T](\d{2}):(\d{2}):(\d{2})")


def _timestamp(value) -> float | None:
    """EXIF ``YYYY:MM:DD HH:MM:SS`` as seconds since the epoch (naive time taken as UTC)."""
    m = _DATETIME.match(_text(value) or "")
    if m is None:
        return None
    try:
        return datetime(*map(int, m.groups()), tzinfo=UTC).timestamp()
    except ValueError:  # 0000:00:00 00:00:00 and the like
        return None


def _subsec(value) -> float | None:
    """EXIF SubSecTime (the digits of the fraction: ``"25"`` -> 0.25) as seconds."""
    s = _text(value)
    if s is None or not s.isdigit():
        return None
    return int(s) / 10 ** len(s)


def _icc_description(icc: bytes) -> str:
    """The ``desc`` tag of an ICC profile (v2 ``desc`` or v4 ``mluc``); ``""`` if unreadable."""
    try:
        (count,) = struct.unpack_from(">I", icc, 128)
        for i in range(min(count, 256)):
            sig, offset, size = struct.unpack_from(">4sII", icc, 132 + 12 * i)
            if sig != b"desc":
                continue
            data = icc[offset : offset + size]
            if data[:4] == b"desc":  # textDescriptionType: ASCII
                (n,) = struct.unpack_from(">I", data, 8)
                text = data[12 : 12 + n].split(b"\x00", 1)[0].decode("latin-1")
            elif data[:4] == b"mluc":  # multiLocalizedUnicodeType: UTF-16BE records
                nrec, recsize = struct.unpack_from(">II", data, 8)
                records = [
                    struct.unpack_from(">2s2sII", data, 16 + recsize * j) for j in range(nrec)
                ]
                if not records:
                    return ""
                lang, _, n, start = next((r for r in records if r[0] == b"en"), records[0])
                text = data[start : start + n].decode("utf-16-be", errors="replace")
            else:
                return ""
            return text.replace("\x00", "").strip()
    except (struct.error, UnicodeDecodeError):
        pass
    return ""


def exif_for_output(block: bytes | None, *, width: int, height: int) -> bytes | None:
    """``block`` rewritten for an upright ``width`` x ``height`` result; None if it cannot be."""
    if not block:
        return None
    try:
        exif = Image.Exif()
        exif.load(block)
        exif[_ORIENTATION] = 1  # the pixels are upright
        sub = exif.get_ifd(_EXIF_IFD)
        if _PIXEL_X in sub or _PIXEL_Y in sub:
            sub[_PIXEL_X], sub[_PIXEL_Y] = width, height
        data = exif.tobytes()  # IFD0 + Exif + GPS: the thumbnail (IFD1) is left out
    except Exception:  # a block Pillow cannot rewrite: write the result without EXIF
        return None
    return data if len(data) <= _MAX_JPEG_EXIF else None


def icc_colour_space(icc: bytes) -> bytes:
    """The data colour space of an ICC profile (``b"RGB "``, ``b"GRAY"``, ...)."""
    return icc[16:20]


def exif_block(
    *,
    make: str | None = None,
    model: str | None = None,
    focal_mm: float | None = None,
    focal_mm35: float | None = None,
    focal_plane_px_per_mm: float | None = None,
    exposure_s: float | None = None,
    datetime_original: str | None = None,
    subsec: str | None = None,
    width: int | None = None,
    height: int | None = None,
) -> bytes:
    """An EXIF block of a camera's photo tags, as a JPEG's APP1 marker holds it.

    Every field is optional: a tag is written only for a field given. IFD0 holds
    Make, Model and Orientation (always 1: the pixels are upright); the Exif
    sub-IFD (0x8769) holds the others. :func:`read_photo` reads every field back
    (``PixelXDimension`` / ``PixelYDimension`` are kept in ``PhotoInfo.exif``).

    Parameters
    ----------
    make, model : str, optional
        EXIF Make and Model (non-empty ASCII).
    focal_mm : float, optional
        FocalLength, millimetres (the lens's real focal length; > 0), stored as a
        rational to 1/1000 mm.
    focal_mm35 : float, optional
        FocalLengthIn35mmFilm, millimetres (> 0), stored as a whole number (rounded).
    focal_plane_px_per_mm : float, optional
        FocalPlaneXResolution, pixels per millimetre on the sensor (> 0), stored
        as a rational to 1/1000 with FocalPlaneResolutionUnit 4 (mm).
    exposure_s : float, optional
        ExposureTime, seconds (> 0), stored as a rational: ``1/25`` for 0.04.
    datetime_original : str, optional
        DateTimeOriginal, ``"YYYY:MM:DD HH:MM:SS"`` (the camera's local time).
    subsec : str, optional
        SubSecTimeOriginal: the digits of the fraction of a second (``"020"`` is
        0.020 s).
    width, height : int, optional
        PixelXDimension / PixelYDimension, pixels (> 0).

    Returns
    -------
    bytes
        The block, starting ``b"Exif\\x00\\x00"``: pass it as ``exif=`` to Pillow's
        ``Image.save`` of a JPEG.

    Raises
    ------
    ValueError
        A field of the wrong type or out of range (the message names it).
    """
    from fractions import Fraction

    from PIL.TiffImagePlugin import IFDRational

    def positive(name, value) -> float:
        real = int | float | np.integer | np.floating
        if isinstance(value, bool) or not isinstance(value, real):
            raise ValueError(f"exif_block: {name} must be a number, got {value!r}")
        v = float(value)
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"exif_block: {name} must be finite and > 0, got {value!r}")
        return v

    def rational(name, value, max_denominator) -> IFDRational:
        f = Fraction(positive(name, value)).limit_denominator(max_denominator)
        if f <= 0:
            raise ValueError(f"exif_block: {name} {value!r} is too small to store")
        return IFDRational(f.numerator, f.denominator)

    def text(name, value) -> str:
        if not isinstance(value, str) or not value.strip() or not value.isascii():
            raise ValueError(f"exif_block: {name} must be a non-empty ASCII string, got {value!r}")
        return value

    exif = Image.Exif()
    exif[_ORIENTATION] = 1
    if make is not None:
        exif[_MAKE] = text("make", make)
    if model is not None:
        exif[_MODEL] = text("model", model)
    sub: dict = {}
    if exposure_s is not None:
        sub[_EXPOSURE_TIME] = rational("exposure_s", exposure_s, 1_000_000)
    if focal_mm is not None:
        sub[_FOCAL_LENGTH] = rational("focal_mm", focal_mm, 1000)
    if focal_mm35 is not None:
        mm = int(round(positive("focal_mm35", focal_mm35)))
        if not 1 <= mm <= 65535:
            raise ValueError(f"exif_block: focal_mm35 must be in 1..65535 mm, got {focal_mm35!r}")
        sub[_FOCAL_35MM] = mm
    if focal_plane_px_per_mm is not None:
        sub[_FOCAL_PLANE_X] = rational("focal_plane_px_per_mm", focal_plane_px_per_mm, 1000)
        sub[_FOCAL_PLANE_UNIT] = 4
    if datetime_original is not None:
        if (
            not isinstance(datetime_original, str)
            or len(datetime_original) != 19
            or _timestamp(datetime_original) is None
        ):
            raise ValueError(
                "exif_block: datetime_original must be 'YYYY:MM:DD HH:MM:SS', "
                f"got {datetime_original!r}"
            )
        sub[_DATETIME_ORIGINAL] = datetime_original
    if subsec is not None:
        if not isinstance(subsec, str) or not subsec.isdigit() or not subsec.isascii():
            raise ValueError(
                f"exif_block: subsec must be the digits of a fraction of a second, got {subsec!r}"
            )
        sub[_SUBSEC_ORIGINAL] = subsec
    for name, tag, value in (("width", _PIXEL_X, width), ("height", _PIXEL_Y, height)):
        if value is None:
            continue
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value <= 0:
            raise ValueError(f"exif_block: {name} must be a positive integer, got {value!r}")
        sub[tag] = int(value)
    if sub:
        exif.get_ifd(_EXIF_IFD).update(sub)
    return exif.tobytes()
