"""Tests for dualdeblur.photo: users' photo files (pixels, EXIF, ICC) in and out."""

from __future__ import annotations

import dataclasses
import sys
import types
from datetime import UTC, datetime

import cv2
import numpy as np
import pytest
from PIL import Image, ImageOps, JpegImagePlugin
from PIL.TiffImagePlugin import IFDRational

from dualdeblur import exif, photo
from dualdeblur.photo import (
    JPEG_QUALITY,
    PHOTO_SUFFIXES,
    RAW_SUFFIXES,
    PhotoError,
    PhotoInfo,
    read_photo,
    write_photo,
)

try:
    from PIL import ImageCms
except ImportError:  # Pillow built without littleCMS
    ImageCms = None

needs_cms = pytest.mark.skipif(ImageCms is None, reason="Pillow has no ImageCms (littleCMS)")

T = Image.Transpose
# EXIF orientation -> the Pillow operation that turns the stored pixels upright
FIX = {
    2: T.FLIP_LEFT_RIGHT,
    3: T.ROTATE_180,
    4: T.FLIP_TOP_BOTTOM,
    5: T.TRANSPOSE,
    6: T.ROTATE_270,
    7: T.TRANSVERSE,
    8: T.ROTATE_90,
}
# ... and its inverse: how an upright image is stored under that orientation
STORE = {**FIX, 6: T.ROTATE_90, 8: T.ROTATE_270}


def _smooth(h=48, w=64):
    """An asymmetric, smooth RGB image: x ramp, y ramp, a bump off the centre."""
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    bump = np.exp(-((xx - 0.7 * w) ** 2 + (yy - 0.3 * h) ** 2) / (0.1 * w * h))
    img = np.stack([0.1 + 0.8 * xx / (w - 1), 0.1 + 0.8 * yy / (h - 1), 0.2 + 0.6 * bump], 2)
    return img.astype(np.float32)


def _u8(img):
    return np.rint(np.clip(img, 0, 1) * 255).astype(np.uint8)


def _exif(*, orientation=None, subsec="25", when="2024:05:06 07:08:09", extra=None):
    ex = Image.Exif()
    ex[0x010F] = "Acme"
    ex[0x0110] = "Phone 1 Tele"
    if orientation is not None:
        ex[0x0112] = orientation
    sub = ex.get_ifd(0x8769)
    sub[0x829A] = IFDRational(1, 100)  # ExposureTime 1/100 s
    sub[0x920A] = IFDRational(677, 100)  # FocalLength 6.77 mm
    sub[0xA405] = 77  # FocalLengthIn35mmFilm
    if when is not None:
        sub[0x9003] = when
    if subsec is not None:
        sub[0x9291] = subsec
    sub.update(extra or {})
    return ex


def _jpeg(path, img=None, exif=None, **kw):
    img = _smooth() if img is None else img
    opts = {"quality": 95, "subsampling": 0, **kw}
    if exif is not None:
        opts["exif"] = exif.tobytes()
    Image.fromarray(_u8(img)).save(path, **opts)
    return path


def _psnr(a, b):
    return 10 * np.log10(1.0 / np.mean((np.asarray(a, np.float64) - b) ** 2))


# --------------------------------------------------------------------------
# Reading: metadata
# --------------------------------------------------------------------------


def test_pillow_writes_the_exif_sub_ifd(tmp_path):
    p = _jpeg(tmp_path / "a.jpg", exif=_exif(orientation=6))
    with Image.open(p) as im:
        ex = im.getexif()
        assert ex[0x0112] == 6 and ex[0x010F] == "Acme"
        sub = ex.get_ifd(0x8769)
    assert sub[0x829A] == IFDRational(1, 100) and sub[0xA405] == 77
    assert sub[0x9003] == "2024:05:06 07:08:09" and sub[0x9291] == "25"


def test_read_jpeg_every_field(tmp_path):
    p = _jpeg(tmp_path / "tele.jpg", exif=_exif())
    img, info = read_photo(p)
    assert isinstance(info, PhotoInfo) and info.path == p
    assert img.dtype == np.float32 and img.shape == (48, 64, 3)
    assert 0 <= img.min() and img.max() <= 1
    assert _psnr(img, _smooth()) > 35
    assert (info.format, info.width, info.height) == ("JPEG", 64, 48)
    assert (info.bit_depth, info.orientation, info.encoding) == (8, 1, "srgb")
    assert info.make == "Acme" and info.model == "Phone 1 Tele"
    assert info.focal_mm == pytest.approx(6.77) and info.focal_mm35 == 77.0
    assert info.exposure_s == pytest.approx(0.01) and isinstance(info.exposure_s, float)
    when = datetime(2024, 5, 6, 7, 8, 9, tzinfo=UTC).timestamp()
    assert info.timestamp_s == pytest.approx(when + 0.25, abs=1e-9) and info.has_subsec
    assert info.icc_description is None and info.icc_profile is None and info.is_srgb
    assert info.exif.startswith(b"Exif\x00\x00")
    assert "exif=" not in repr(info) and "icc_profile=" not in repr(info)


@pytest.mark.parametrize(
    "unit, expected",
    [(None, 4000 / 25.4), (2, 4000 / 25.4), (3, 400.0), (4, 4000.0), (5, 4e6), (7, None)],
)
def test_focal_plane_resolution_in_pixels_per_mm(tmp_path, unit, expected):
    extra = {0xA20E: IFDRational(4000, 1)}  # FocalPlaneXResolution
    if unit is not None:
        extra[0xA210] = unit  # FocalPlaneResolutionUnit: 2 in, 3 cm, 4 mm, 5 um
    _, info = read_photo(_jpeg(tmp_path / "a.jpg", exif=_exif(extra=extra)))
    if expected is None:  # an unknown unit: not used
        assert info.focal_plane_px_per_mm is None
    else:
        assert info.focal_plane_px_per_mm == pytest.approx(expected)
    _, plain = read_photo(_jpeg(tmp_path / "b.jpg", exif=_exif()))
    assert plain.focal_plane_px_per_mm is None


def test_timestamps_of_two_photos_a_quarter_second_apart(tmp_path):
    a = _jpeg(tmp_path / "a.jpg", exif=_exif(when="2024:05:06 07:08:09", subsec="875"))
    b = _jpeg(tmp_path / "b.jpg", exif=_exif(when="2024:05:06 07:08:10", subsec="125"))
    ta, tb = read_photo(a)[1].timestamp_s, read_photo(b)[1].timestamp_s
    assert tb - ta == pytest.approx(0.25, abs=1e-6)


def test_timestamp_without_subsec_and_blank_dates(tmp_path):
    _, info = read_photo(_jpeg(tmp_path / "a.jpg", exif=_exif(subsec=None)))
    assert info.timestamp_s == datetime(2024, 5, 6, 7, 8, 9, tzinfo=UTC).timestamp()
    assert not info.has_subsec
    _, info = read_photo(_jpeg(tmp_path / "b.jpg", exif=_exif(when="0000:00:00 00:00:00")))
    assert info.timestamp_s is None


def test_no_exif_gives_none(tmp_path):
    img, info = read_photo(_jpeg(tmp_path / "plain.jpg"))
    assert img.shape == (48, 64, 3)
    assert info.orientation == 1 and not info.has_subsec
    for name in (
        "focal_mm",
        "focal_mm35",
        "exposure_s",
        "timestamp_s",
        "make",
        "model",
        "icc_description",
        "exif",
        "icc_profile",
    ):
        assert getattr(info, name) is None, name


def test_zero_rationals_are_none(tmp_path):
    ex = _exif()
    sub = ex.get_ifd(0x8769)
    sub[0x829A] = IFDRational(0, 0)
    sub[0x920A] = IFDRational(0, 1)
    sub[0xA405] = 0
    _, info = read_photo(_jpeg(tmp_path / "z.jpg", exif=ex))
    assert info.exposure_s is None and info.focal_mm is None and info.focal_mm35 is None
    assert info.make == "Acme"


# --------------------------------------------------------------------------
# Reading: orientation, bit depth, grey, ICC
# --------------------------------------------------------------------------


@pytest.mark.parametrize("orientation", range(1, 9))
@pytest.mark.parametrize("suffix", [".jpg", ".png"])
def test_every_orientation_is_turned_upright(tmp_path, orientation, suffix):
    upright = Image.fromarray(_u8(_smooth()))
    stored = upright if orientation == 1 else upright.transpose(STORE[orientation])
    p = tmp_path / f"o{orientation}{suffix}"
    ex = Image.Exif()
    ex[0x0112] = orientation
    stored.save(p, exif=ex.tobytes(), **({"quality": 95} if suffix == ".jpg" else {}))
    img, info = read_photo(p)
    assert info.orientation == orientation
    assert img.shape == (48, 64, 3) and (info.width, info.height) == (64, 48)
    if suffix == ".png":  # lossless: exact, and as Pillow's own exif_transpose
        np.testing.assert_array_equal(_u8(img), np.asarray(upright))
        with Image.open(p) as im:
            np.testing.assert_array_equal(_u8(img), np.asarray(ImageOps.exif_transpose(im)))
    else:
        assert _psnr(img, np.asarray(upright) / 255.0) > 35


@pytest.mark.parametrize("orientation", range(1, 9))
@pytest.mark.parametrize("deep", [False, True], ids=["rgb8", "grey16"])
def test_tiff_orientation(tmp_path, orientation, deep):
    upright = _smooth()
    if deep:
        upright = np.rint(upright[:, :, 0] * 65535).astype(np.uint16)
    else:
        upright = _u8(upright)
    stored = Image.fromarray(upright)
    if orientation != 1:
        stored = stored.transpose(STORE[orientation])
    p = tmp_path / "o.tif"
    stored.save(p, tiffinfo={0x0112: orientation, 0x010F: "Acme"})
    img, info = read_photo(p)
    assert (info.format, info.orientation, info.make) == ("TIFF", orientation, "Acme")
    assert (info.width, info.height, info.bit_depth) == (64, 48, 16 if deep else 8)
    scale = 65535 if deep else 255
    np.testing.assert_array_equal(np.rint(img.astype(np.float64) * scale), upright)


@pytest.mark.parametrize("orientation", [3, 6, 7])
def test_16_bit_rgb_tiff_orientation(tmp_path, orientation):
    tifffile = pytest.importorskip("tifffile", reason="tifffile writes 16-bit RGB TIFFs")
    upright = np.random.default_rng(2).integers(0, 65536, (20, 24, 3), dtype=np.uint16)
    stored = np.asarray(photo._upright(upright, {3: 3, 6: 8, 7: 7}[orientation]))
    stored = stored.astype(np.uint16)  # _upright of the inverse orientation
    p = tmp_path / "o.tif"
    tifffile.imwrite(p, stored, photometric="rgb", extratags=[(0x0112, 3, 1, orientation, True)])
    img, info = read_photo(p)
    assert info.orientation == orientation and info.bit_depth == 16
    np.testing.assert_array_equal(np.rint(img.astype(np.float64) * 65535), upright)


def test_tiff_orientation_when_opencv_leaves_it(tmp_path, monkeypatch):
    upright = _u8(_smooth())
    stored = np.asarray(Image.fromarray(upright).transpose(STORE[6]))
    Image.fromarray(stored).save(tmp_path / "o.tif", tiffinfo={0x0112: 6})
    monkeypatch.setattr(photo, "_opencv_orients_tiff", lambda bits: False)
    monkeypatch.setattr(photo, "read_image", lambda p: stored.astype(np.float32) / 255)
    img, info = read_photo(tmp_path / "o.tif")
    np.testing.assert_array_equal(_u8(img), upright)


def test_tiff_exif_is_rebuilt_from_the_photo_tags(tmp_path):
    ex = _exif()
    ex[0x0112] = 1
    p = tmp_path / "t.tif"
    Image.fromarray(_u8(_smooth())).save(p, exif=ex.tobytes())
    _, info = read_photo(p)
    assert info.make == "Acme" and info.exposure_s == pytest.approx(0.01)
    assert info.exif is not None
    rebuilt = Image.Exif()
    rebuilt.load(info.exif)
    assert rebuilt[0x010F] == "Acme" and 0x0111 not in rebuilt  # no StripOffsets & co
    assert rebuilt.get_ifd(0x8769)[0x9291] == "25"


@pytest.mark.parametrize("suffix", [".png", ".tif"])
def test_16_bit_files(tmp_path, suffix):
    rng = np.random.default_rng(3)
    rgb = rng.integers(0, 65536, (20, 24, 3), dtype=np.uint16)
    p = tmp_path / f"deep{suffix}"
    cv2.imwrite(str(p), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    img, info = read_photo(p)
    assert info.bit_depth == 16 and info.format == ("PNG" if suffix == ".png" else "TIFF")
    assert img.dtype == np.float32
    np.testing.assert_array_equal(np.rint(img.astype(np.float64) * 65535), rgb)


def test_8_bit_and_grey_png(tmp_path):
    grey = _u8(_smooth()[:, :, 0])
    Image.fromarray(grey).save(tmp_path / "g.png")
    img, info = read_photo(tmp_path / "g.png")
    assert img.shape == (48, 64) and info.bit_depth == 8 and info.format == "PNG"
    np.testing.assert_array_equal(_u8(img), grey)


def test_alpha_is_dropped(tmp_path):
    rgba = np.dstack([_u8(_smooth()), np.full((48, 64), 128, np.uint8)])
    Image.fromarray(rgba).save(tmp_path / "a.png")
    img, _ = read_photo(tmp_path / "a.png")
    np.testing.assert_array_equal(_u8(img), rgba[:, :, :3])


@needs_cms
def test_icc_profiles(tmp_path):
    lab = ImageCms.ImageCmsProfile(ImageCms.createProfile("LAB")).tobytes()
    srgb = ImageCms.ImageCmsProfile(ImageCms.createProfile("sRGB")).tobytes()
    _, info = read_photo(_jpeg(tmp_path / "lab.jpg", icc_profile=lab))
    assert info.icc_description == "Lab identity built-in" and not info.is_srgb
    assert info.icc_profile == lab
    _, info = read_photo(_jpeg(tmp_path / "srgb.jpg", icc_profile=srgb))
    assert info.icc_description == "sRGB built-in" and info.is_srgb


@needs_cms
@pytest.mark.parametrize("name", ["sRGB", "LAB", "XYZ"])
def test_icc_description_as_littlecms_reads_it(name):
    prof = ImageCms.ImageCmsProfile(ImageCms.createProfile(name))  # v4 mluc and v2 desc
    expected = ImageCms.getProfileDescription(prof).strip()
    assert exif._icc_description(prof.tobytes()) == expected
    assert exif._icc_description(b"junk") == ""


def test_unreadable_icc_profile_is_not_srgb(tmp_path):
    _, info = read_photo(_jpeg(tmp_path / "j.jpg", icc_profile=b"x" * 200))
    assert info.icc_description == "" and not info.is_srgb


# --------------------------------------------------------------------------
# RAW
# --------------------------------------------------------------------------


def test_raw_needs_rawpy(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "rawpy", None)  # import rawpy fails
    p = tmp_path / "shot.dng"
    p.write_bytes(b"II*\x00 not really a raw file")
    with pytest.raises(PhotoError, match=r"shot\.dng: reading RAW files needs rawpy: pip install"):
        read_photo(p)


class _FakeRaw:
    sizes = types.SimpleNamespace(flip=6)
    calls: list = []

    def __init__(self, rgb):
        self.rgb = rgb

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def postprocess(self, **kw):
        _FakeRaw.calls.append(kw)
        return self.rgb


def test_raw_is_decoded_linearly(tmp_path, monkeypatch):
    rgb = np.random.default_rng(5).integers(0, 65536, (30, 20, 3), dtype=np.uint16)
    fake = types.ModuleType("rawpy")
    fake.ColorSpace = types.SimpleNamespace(sRGB="sRGB-primaries")
    fake.imread = lambda path: _FakeRaw(rgb)
    monkeypatch.setitem(sys.modules, "rawpy", fake)
    _FakeRaw.calls.clear()
    p = tmp_path / "shot.NEF"
    p.write_bytes(b"raw bytes")
    img, info = read_photo(p)
    assert _FakeRaw.calls == [
        {
            "gamma": (1, 1),
            "no_auto_bright": True,
            "output_bps": 16,
            "use_camera_wb": True,
            "output_color": "sRGB-primaries",
        }
    ]
    np.testing.assert_array_equal(np.rint(img.astype(np.float64) * 65535), rgb)
    assert (info.format, info.encoding, info.bit_depth) == ("RAW", "linear", 16)
    assert (info.width, info.height, info.orientation) == (20, 30, 6)  # flip 6 = EXIF 6
    assert info.exif is None and info.make is None

    def broken(path):
        raise RuntimeError("Unsupported file format or not RAW file")

    fake.imread = broken
    with pytest.raises(PhotoError, match=r"shot\.NEF: cannot decode the RAW file .*Unsupported"):
        read_photo(p)


# --------------------------------------------------------------------------
# Reading: errors
# --------------------------------------------------------------------------


def test_read_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"gone\.jpg"):
        read_photo(tmp_path / "gone.jpg")
    with pytest.raises(PhotoError, match="not a regular file"):
        read_photo(tmp_path)
    (tmp_path / "empty.jpg").write_bytes(b"")
    with pytest.raises(PhotoError, match=r"empty\.jpg: the file is empty"):
        read_photo(tmp_path / "empty.jpg")
    (tmp_path / "notes.jpg").write_text("shopping list\n")
    with pytest.raises(PhotoError, match=r"notes\.jpg: cannot decode the image"):
        read_photo(tmp_path / "notes.jpg")
    Image.fromarray(_u8(_smooth())).save(tmp_path / "anim.gif")
    with pytest.raises(PhotoError, match=r"anim\.gif: unsupported file type '\.gif'; supported: "):
        read_photo(tmp_path / "anim.gif")
    (tmp_path / "anim.gif").rename(tmp_path / "anim.png")
    with pytest.raises(PhotoError, match=r"anim\.png: a GIF image; supported are JPEG"):
        read_photo(tmp_path / "anim.png")
    _jpeg(tmp_path / "tiny.jpg", np.zeros((12, 40, 3), np.float32))
    with pytest.raises(PhotoError, match=r"tiny\.jpg: the image is 40x12 px; need at least 16"):
        read_photo(tmp_path / "tiny.jpg")
    assert issubclass(PhotoError, ValueError)


def test_truncated_jpeg_is_refused(tmp_path):
    noise = np.random.default_rng(0).random((64, 64, 3))
    whole = _jpeg(tmp_path / "whole.jpg", noise).read_bytes()
    (tmp_path / "half.jpg").write_bytes(whole[: len(whole) // 2])
    with pytest.raises(PhotoError, match=r"half\.jpg: cannot decode .*truncated"):
        read_photo(tmp_path / "half.jpg")


def test_truncated_png_is_refused(tmp_path):
    cv2.imwrite(str(tmp_path / "w.png"), np.random.default_rng(0).integers(0, 255, (64, 64, 3)))
    whole = (tmp_path / "w.png").read_bytes()
    (tmp_path / "half.png").write_bytes(whole[: len(whole) // 2])
    with pytest.raises(PhotoError, match=r"half\.png: cannot decode"):
        read_photo(tmp_path / "half.png")


@pytest.mark.filterwarnings("ignore:Corrupt EXIF data")
def test_error_messages_are_one_line(tmp_path):
    (tmp_path / "bad.tif").write_bytes(b"II*\x00" + b"\xff" * 64)
    with pytest.raises(PhotoError) as exc:
        read_photo(tmp_path / "bad.tif")
    assert "\n" not in str(exc.value) and "bad.tif" in str(exc.value)


def test_suffixes():
    assert set(RAW_SUFFIXES) < set(PHOTO_SUFFIXES)
    assert {".jpg", ".jpeg", ".png", ".tif", ".tiff", ".dng"} <= set(PHOTO_SUFFIXES)
    assert JPEG_QUALITY == 95


def test_upper_case_suffix(tmp_path):
    _, info = read_photo(_jpeg(tmp_path / "IMG_0001.JPG"))
    assert info.format == "JPEG"


# --------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------


def test_write_jpeg_round_trip(tmp_path):
    img = _smooth(96, 128)
    p = write_photo(tmp_path / "out.jpg", img)
    assert p == tmp_path / "out.jpg" and [q.name for q in tmp_path.iterdir()] == ["out.jpg"]
    back, info = read_photo(p)
    assert _psnr(back, img) > 35
    assert info.exif is None and info.bit_depth == 8
    with Image.open(p) as im:
        assert JpegImagePlugin.get_sampling(im) == 0  # 4:4:4


def test_write_grey_jpeg(tmp_path):
    img = _smooth()[:, :, 1]
    back, _ = read_photo(write_photo(tmp_path / "g.jpeg", img, quality=90))
    assert back.shape == img.shape and _psnr(back, img) > 35


@needs_cms
def test_write_jpeg_carries_exif_and_icc_over(tmp_path):
    srgb = ImageCms.ImageCmsProfile(ImageCms.createProfile("sRGB")).tobytes()
    stored = Image.fromarray(_u8(_smooth())).transpose(STORE[6])  # a portrait shot, 64 x 48
    ex = _exif(orientation=6, extra={0xA002: 48, 0xA003: 64})
    stored.save(tmp_path / "in.jpg", exif=ex.tobytes(), icc_profile=srgb, quality=95)
    img, src = read_photo(tmp_path / "in.jpg")
    assert (src.width, src.height, src.orientation) == (64, 48, 6)

    out = write_photo(tmp_path / "out.jpg", img, like=src)
    back, info = read_photo(out)
    assert info.orientation == 1 and (info.width, info.height) == (64, 48)
    assert _psnr(back, img) > 35
    for name in ("make", "model", "focal_mm", "focal_mm35", "exposure_s", "timestamp_s"):
        assert getattr(info, name) == getattr(src, name), name
    assert info.has_subsec and info.icc_profile == srgb
    with Image.open(out) as im:
        ex = im.getexif()
        assert ex[0x0112] == 1
        assert ex.get_ifd(0x8769)[0xA002] == 64 and ex.get_ifd(0x8769)[0xA003] == 48


def test_write_jpeg_without_a_bad_exif_block(tmp_path):
    _, src = read_photo(_jpeg(tmp_path / "in.jpg", exif=_exif()))
    bad = dataclasses.replace(src, exif=b"Exif\x00\x00garbage")
    _, info = read_photo(write_photo(tmp_path / "out.jpg", _smooth(), like=bad))
    assert info.exif is None and info.make is None


def test_icc_of_another_colour_type_is_not_embedded(tmp_path):
    _, src = read_photo(_jpeg(tmp_path / "in.jpg"))
    rgb_profile = b"\x00" * 16 + b"RGB " + b"\x00" * 108
    src = dataclasses.replace(src, icc_profile=rgb_profile, icc_description="x")
    _, info = read_photo(write_photo(tmp_path / "g.jpg", _smooth()[:, :, 0], like=src))
    assert info.icc_profile is None


@pytest.mark.parametrize("suffix", [".png", ".tiff"])
def test_write_16_bit_like_the_source(tmp_path, suffix):
    deep = (np.random.default_rng(7).integers(0, 65536, (20, 24, 3))).astype(np.uint16)
    cv2.imwrite(str(tmp_path / "in.png"), cv2.cvtColor(deep, cv2.COLOR_RGB2BGR))
    img, src = read_photo(tmp_path / "in.png")
    out = write_photo(tmp_path / f"out{suffix}", img, like=src)
    raw = cv2.imread(str(out), cv2.IMREAD_UNCHANGED)
    assert raw.dtype == np.uint16
    np.testing.assert_array_equal(cv2.cvtColor(raw, cv2.COLOR_BGR2RGB), deep)
    assert read_photo(out)[1].bit_depth == 16
    eight = write_photo(tmp_path / f"eight{suffix}", img, like=src, bit_depth=8)
    assert cv2.imread(str(eight), cv2.IMREAD_UNCHANGED).dtype == np.uint8
    assert cv2.imread(str(write_photo(tmp_path / "d.png", img)), -1).dtype == np.uint8
    # a JPEG of a 16-bit source is 8-bit
    assert read_photo(write_photo(tmp_path / "o.jpg", img, like=src))[1].bit_depth == 8


def test_failed_jpeg_write_leaves_no_file(tmp_path, monkeypatch):
    def disk_full(self, fp, *a, **kw):
        with open(fp, "wb") as f:
            f.write(b"\xff\xd8 half")
        raise OSError("No space left on device")

    monkeypatch.setattr(Image.Image, "save", disk_full)
    out = tmp_path / "out"
    out.mkdir()
    with pytest.raises(OSError, match="No space left"):
        write_photo(out / "a.jpg", _smooth())
    assert list(out.iterdir()) == []


def test_write_replaces_an_existing_file_whole(tmp_path):
    (tmp_path / "a.jpg").write_bytes(b"old")
    write_photo(tmp_path / "a.jpg", _smooth())
    assert read_photo(tmp_path / "a.jpg")[0].shape == (48, 64, 3)
    assert [q.name for q in tmp_path.iterdir()] == ["a.jpg"]


def test_write_errors(tmp_path):
    img = _smooth()
    with pytest.raises(ValueError, match=r"must end in one of \.jpg, .*got '\.gif'"):
        write_photo(tmp_path / "a.gif", img)
    for q in (0, 101, True, 9.5):
        with pytest.raises(ValueError, match=r"quality must be an integer in 1\.\.100"):
            write_photo(tmp_path / "a.jpg", img, quality=q)
    with pytest.raises(ValueError, match="bit_depth must be 8 or 16, got 12"):
        write_photo(tmp_path / "a.png", img, bit_depth=12)
    with pytest.raises(ValueError, match="a JPEG is 8-bit"):
        write_photo(tmp_path / "a.jpg", img, bit_depth=16)
    with pytest.raises(
        ValueError, match=r"float \(H, W\) or \(H, W, 3\).*got shape \(48, 64, 4\)"
    ):
        write_photo(tmp_path / "a.jpg", np.zeros((48, 64, 4)))
    with pytest.raises(ValueError, match=r"got shape \(48, 64, 3\) dtype uint8"):
        write_photo(tmp_path / "a.jpg", _u8(img))
    with pytest.raises(ValueError, match="NaN/inf"):
        write_photo(tmp_path / "a.png", np.full((20, 20), np.nan))
    with pytest.raises(FileNotFoundError, match="does not exist"):
        write_photo(tmp_path / "nodir" / "a.jpg", img)
    assert list(tmp_path.iterdir()) == []


# ----------------------------------------------------------------------- exif_block
def test_exif_block_round_trips_through_write_and_read(tmp_path):
    img = _smooth()
    block = photo.exif_block(
        make="samsung",
        model="SM-G965F",
        focal_mm=4.3,
        focal_mm35=52.4,  # stored as a whole number of mm
        focal_plane_px_per_mm=714.286,
        exposure_s=1 / 25,
        datetime_original="2026:01:01 12:00:00",
        subsec="020",
        width=img.shape[1],
        height=img.shape[0],
    )
    assert block.startswith(b"Exif\x00\x00")
    write_photo(tmp_path / "plain.jpg", img)
    like = dataclasses.replace(read_photo(tmp_path / "plain.jpg")[1], exif=block)
    out = write_photo(tmp_path / "a.jpg", img, like=like)
    _, info = read_photo(out)
    assert (info.make, info.model, info.orientation) == ("samsung", "SM-G965F", 1)
    assert info.focal_mm == pytest.approx(4.3)
    assert info.focal_mm35 == 52.0
    assert info.focal_plane_px_per_mm == pytest.approx(714.286)
    assert info.exposure_s == pytest.approx(0.04)
    assert info.has_subsec
    start = datetime(2026, 1, 1, 12, 0, 0, tzinfo=UTC).timestamp()
    assert info.timestamp_s == pytest.approx(start + 0.020, abs=1e-9)
    exif = Image.Exif()
    exif.load(info.exif)
    sub = exif.get_ifd(0x8769)
    assert (sub[0xA002], sub[0xA003]) == (64, 48)
    et = sub[0x829A]  # ExposureTime: the rational 1/25, as cameras write it
    assert (et.numerator, et.denominator) == (1, 25)


def test_exif_block_writes_only_the_fields_given(tmp_path):
    block = photo.exif_block(make="acme")
    exif = Image.Exif()
    exif.load(block)
    assert dict(exif) == {0x010F: "acme", 0x0112: 1}
    Image.fromarray(_u8(_smooth())).save(tmp_path / "a.jpg", exif=block)
    _, info = read_photo(tmp_path / "a.jpg")
    assert info.make == "acme" and info.model is None and info.timestamp_s is None
    assert info.focal_mm is None and info.exposure_s is None and not info.has_subsec


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"make": ""}, "make must be a non-empty ASCII string"),
        ({"model": 3}, "model must be a non-empty ASCII string"),
        ({"focal_mm": 0}, "focal_mm must be finite and > 0"),
        ({"focal_mm35": float("nan")}, "focal_mm35 must be finite and > 0"),
        ({"exposure_s": "1/25"}, "exposure_s must be a number"),
        ({"datetime_original": "2026-01-01"}, "datetime_original must be 'YYYY:MM:DD"),
        ({"subsec": "0.5"}, "subsec must be the digits"),
        ({"width": 0}, "width must be a positive integer"),
        ({"height": 2.0}, "height must be a positive integer"),
    ],
)
def test_exif_block_refuses_bad_fields(kwargs, match):
    with pytest.raises(ValueError, match=match):
        photo.exif_block(**kwargs)
