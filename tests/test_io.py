"""Tests for dualdeblur.io: image / depth files and atomic output folders."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
import threading

import cv2
import numpy as np
import pytest

from dualdeblur.io import (
    atomic_file,
    check_positive_number,
    claim_output,
    commit_output,
    output_folder,
    prepare_output,
    read_depth,
    read_disparity_png,
    read_image,
    write_image,
)


@pytest.fixture
def umask_027():
    """Run a test under umask 027 (files 0640, folders 0750), then restore it."""
    old = os.umask(0o027)
    try:
        yield
    finally:
        os.umask(old)


def _mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


# --------------------------------------------------------------------------
# Image and depth files
# --------------------------------------------------------------------------


def _test_image(h=48, w=64):
    yy, xx = np.mgrid[0:h, 0:w]
    return np.stack([xx / (w - 1), yy / (h - 1), 0.25 + 0 * xx], axis=2).astype(np.float32)


@pytest.mark.parametrize("suffix", [".png", ".tif"])
@pytest.mark.parametrize("bit_depth", [8, 16])
def test_image_round_trip(tmp_path, suffix, bit_depth):
    img = _test_image()
    path = write_image(tmp_path / f"im{suffix}", img, bit_depth=bit_depth)
    back = read_image(path)
    assert back.shape == img.shape and back.dtype == np.float32
    tol = 0.5 / (255 if bit_depth == 8 else 65535) + 1e-7
    np.testing.assert_allclose(back, img, atol=tol)
    # RGB order on disk is BGR, as for any other tool.
    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert raw.dtype == (np.uint8 if bit_depth == 8 else np.uint16)
    assert raw[0, -1, 2] == raw.max()  # red channel = x ramp, right column
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left


def test_image_grey_round_trip_and_clipping(tmp_path):
    img = np.linspace(-0.5, 1.5, 48 * 64).reshape(48, 64)
    back = read_image(write_image(tmp_path / "g.png", img, 16))
    assert back.shape == (48, 64)
    np.testing.assert_allclose(back, np.clip(img, 0, 1), atol=1e-5)


def test_read_image_drops_alpha(tmp_path):
    bgra = np.zeros((6, 8, 4), np.uint8)
    bgra[..., 0] = 255  # blue
    bgra[..., 3] = 128
    cv2.imwrite(str(tmp_path / "a.png"), bgra)
    img = read_image(tmp_path / "a.png")
    assert img.shape == (6, 8, 3)
    np.testing.assert_array_equal(img[0, 0], [0, 0, 1])


def test_read_image_missing_and_unreadable(tmp_path):
    with pytest.raises(FileNotFoundError, match="missing.png"):
        read_image(tmp_path / "missing.png")
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"not an image")
    with pytest.raises(ValueError, match=r"Cannot read .*bad\.png"):
        read_image(bad)
    with pytest.raises(ValueError, match="Not a regular file"):
        read_image(tmp_path)


def test_write_image_errors(tmp_path):
    img = _test_image()
    with pytest.raises(ValueError, match="must end in one of"):
        write_image(tmp_path / "x.bmp", img)
    with pytest.raises(ValueError, match="bit_depth must be 8 or 16"):
        write_image(tmp_path / "x.png", img, bit_depth=12)
    with pytest.raises(ValueError, match=r"\(H, W\) or \(H, W, 3\)"):
        write_image(tmp_path / "x.png", np.zeros((4, 4, 2)))
    with pytest.raises(ValueError, match="NaN/inf"):
        write_image(tmp_path / "x.png", np.full((4, 4), np.nan))
    with pytest.raises(FileNotFoundError, match="does not exist"):
        write_image(tmp_path / "nodir" / "x.png", img)
    assert list(tmp_path.iterdir()) == []


def test_read_depth_npy(tmp_path):
    z = np.array([[1.5, np.nan], [0.0, 2.25]], dtype=np.float64)
    np.save(tmp_path / "z.npy", z)
    out = read_depth(tmp_path / "z.npy")
    assert out.dtype == np.float32 and out.shape == (2, 2)
    np.testing.assert_array_equal(out[0, 0], 1.5)
    np.testing.assert_array_equal(out[1, 1], 2.25)
    assert np.isnan(out[0, 1]) and np.isnan(out[1, 0])


def test_read_depth_png_millimetres(tmp_path):
    mm = np.array([[1500, 0, 65535], [450, 1, 2000]], dtype=np.uint16)
    cv2.imwrite(str(tmp_path / "z.png"), mm)
    out = read_depth(tmp_path / "z.png")
    assert out.dtype == np.float32
    np.testing.assert_allclose(out[0, [0, 2]], [1.5, 65.535], rtol=1e-6)
    np.testing.assert_allclose(out[1], [0.45, 0.001, 2.0], rtol=1e-6)
    assert np.isnan(out[0, 1])


def test_read_depth_float_tiff(tmp_path):
    z = np.array([[0.5, 1.25, 3.0]], dtype=np.float32)
    cv2.imwrite(str(tmp_path / "z.tif"), z)
    np.testing.assert_array_equal(read_depth(tmp_path / "z.tif"), z)


def test_read_depth_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="nothere.npy"):
        read_depth(tmp_path / "nothere.npy")
    np.save(tmp_path / "neg.npy", np.array([[1.0, -2.0]]))
    with pytest.raises(ValueError, match=r"neg\.npy.*>= 0"):
        read_depth(tmp_path / "neg.npy")
    np.save(tmp_path / "three.npy", np.ones((2, 3, 3)))
    with pytest.raises(ValueError, match=r"three\.npy.*2-D"):
        read_depth(tmp_path / "three.npy")
    np.save(tmp_path / "int.npy", np.ones((2, 3), dtype=np.int32))
    with pytest.raises(ValueError, match="float metres"):
        read_depth(tmp_path / "int.npy")
    cv2.imwrite(str(tmp_path / "rgb.png"), np.ones((4, 4, 3), np.uint16))
    with pytest.raises(ValueError, match="single-channel"):
        read_depth(tmp_path / "rgb.png")
    cv2.imwrite(str(tmp_path / "eight.png"), np.ones((4, 4), np.uint8))
    with pytest.raises(ValueError, match="8 bits cannot hold depth"):
        read_depth(tmp_path / "eight.png")
    (tmp_path / "junk.npy").write_bytes(b"junk")
    with pytest.raises(ValueError, match=r"Cannot read .*junk\.npy"):
        read_depth(tmp_path / "junk.npy")


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
def test_read_disparity_png(tmp_path, dtype):
    raw = np.array([[0, 10, 200], [5, 0, 1]], dtype=dtype)
    cv2.imwrite(str(tmp_path / "d.png"), raw)
    disp = read_disparity_png(tmp_path / "d.png")
    assert disp.dtype == np.float32
    np.testing.assert_array_equal(np.isnan(disp), raw == 0)
    np.testing.assert_array_equal(disp[raw > 0], raw[raw > 0].astype(np.float32))
    half = read_disparity_png(tmp_path / "d.png", scale=0.5)
    np.testing.assert_array_equal(half[raw > 0], raw[raw > 0] * np.float32(0.5))


def test_read_disparity_png_errors(tmp_path):
    cv2.imwrite(str(tmp_path / "d.png"), np.ones((4, 4), np.uint8))
    with pytest.raises(ValueError, match="scale must be finite and > 0"):
        read_disparity_png(tmp_path / "d.png", scale=0.0)
    cv2.imwrite(str(tmp_path / "rgb.png"), np.ones((4, 4, 3), np.uint8))
    with pytest.raises(ValueError, match="single-channel"):
        read_disparity_png(tmp_path / "rgb.png")
    with pytest.raises(FileNotFoundError, match="gone.png"):
        read_disparity_png(tmp_path / "gone.png")


def test_write_image_gives_the_umask_mode(tmp_path, umask_027):
    path = write_image(tmp_path / "m.png", _test_image())
    assert _mode(path) == 0o640  # 0666 less the umask, not mkstemp's 0600


def test_read_disparity_png_bad_scale_type(tmp_path):
    cv2.imwrite(str(tmp_path / "d.png"), np.ones((4, 4), np.uint8))
    with pytest.raises(ValueError, match="scale must be a number, got 'half'"):
        read_disparity_png(tmp_path / "d.png", scale="half")


def test_check_positive_number():
    assert check_positive_number("2.5", "scale") == 2.5
    assert check_positive_number(0, "weight", allow_zero=True) == 0.0
    with pytest.raises(ValueError, match=r"weight must be finite and > 0, got 0.0"):
        check_positive_number(0, "weight")
    with pytest.raises(ValueError, match=r"weight must be finite and >= 0, got -1.0"):
        check_positive_number(-1, "weight", allow_zero=True)
    with pytest.raises(ValueError, match=r"weight must be finite and > 0, got inf"):
        check_positive_number(np.inf, "weight")
    with pytest.raises(ValueError, match=r"weight must be a number, got None"):
        check_positive_number(None, "weight")


def test_atomic_file_appears_whole_with_the_umask_mode(tmp_path, umask_027):
    target = tmp_path / "a.bin"
    target.write_bytes(b"old")
    with atomic_file(target, suffix=".bin") as tmp:
        assert tmp.parent == tmp_path and tmp.name.startswith(".a.bin.")
        assert tmp.suffix == ".bin" and tmp.read_bytes() == b""
        tmp.write_bytes(b"new")
        assert target.read_bytes() == b"old"  # replaced only once the block ends
    assert target.read_bytes() == b"new" and _mode(target) == 0o640
    assert [p.name for p in tmp_path.iterdir()] == ["a.bin"]


def test_atomic_file_leaves_the_target_on_an_error(tmp_path):
    target = tmp_path / "a.bin"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError, match="disk full"):
        with atomic_file(target) as tmp:
            tmp.write_bytes(b"half")
            raise RuntimeError("disk full")
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["a.bin"]


# --------------------------------------------------------------------------
# Output folders
# --------------------------------------------------------------------------


def test_prepare_then_commit_output(tmp_path, umask_027):
    out = tmp_path / "result"
    tmp = prepare_output(out)
    assert not out.exists()
    assert tmp.parent == tmp_path and tmp.name.startswith(".result.")
    assert list(tmp.iterdir()) == [] and _mode(tmp) == 0o750
    (tmp / "sub").mkdir()
    (tmp / "sub" / "a.txt").write_text("a")
    os.chmod(tmp / "sub" / "a.txt", 0o600)
    commit_output(tmp, out)
    assert not tmp.exists()
    assert (out / "sub" / "a.txt").read_text() == "a"
    assert _mode(out) == 0o750 and _mode(out / "sub") == 0o750
    assert _mode(out / "sub" / "a.txt") == 0o640
    assert sorted(p.name for p in tmp_path.iterdir()) == ["result"]


def test_commit_output_replaces_an_empty_folder(tmp_path):
    out = tmp_path / "result"
    out.mkdir()
    tmp = prepare_output(out)
    (tmp / "x.txt").write_text("x")
    commit_output(tmp, out)
    assert [p.name for p in out.iterdir()] == ["x.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["result"]


def test_prepare_output_never_overwrites(tmp_path):
    full = tmp_path / "full"
    full.mkdir()
    (full / "keep.txt").write_text("mine")
    with pytest.raises(FileExistsError, match=r"full already exists and is not empty"):
        prepare_output(full)
    afile = tmp_path / "afile"
    afile.write_text("mine")
    with pytest.raises(FileExistsError, match=r"afile already exists and is not empty"):
        prepare_output(afile)
    assert (full / "keep.txt").read_text() == "mine" and afile.read_text() == "mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "full"]  # no temp folder


def test_prepare_output_needs_the_parent_folder(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"nodir: the folder for the output does not"):
        prepare_output(tmp_path / "nodir" / "out")


# --------------------------------------------------------------------------
# Claims: one run writes an output at a time
# --------------------------------------------------------------------------

_HOLD = """
import sys, time
from dualdeblur.io import claim_output
with claim_output(sys.argv[1]):
    print("held", flush=True)
    time.sleep(30)
"""


def test_a_claimed_output_is_taken_for_another_process(tmp_path):
    out = tmp_path / "result"
    holder = subprocess.Popen(
        [sys.executable, "-c", _HOLD, str(out)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(
            FileExistsError,
            match=rf"result is taken: another dualdeblur run \(process {holder.pid}\) is writing",
        ):
            prepare_output(out)
        with pytest.raises(FileExistsError, match=r"result is taken"):
            with output_folder(out):
                pass
    finally:
        holder.kill()
        holder.wait()
    # a killed run leaves a lock file but no claim: the next run takes it and cleans up
    with output_folder(out) as tmp:
        (tmp / "a.txt").write_text("a")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["result"]


def test_claims_nest_in_one_thread_and_leave_nothing(tmp_path):
    out = tmp_path / "result"
    with claim_output(out) as p:
        assert p == out and (tmp_path / ".result.lock").is_file()
        with output_folder(out) as tmp:  # the same claim
            (tmp / "a.txt").write_text("a")
        assert (tmp_path / ".result.lock").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["result"]
    with pytest.raises(FileNotFoundError, match=r"nodir: the folder for the output does not"):
        with claim_output(tmp_path / "nodir" / "out"):
            pass


def test_claims_of_two_threads_exclude_each_other(tmp_path):
    out = tmp_path / "result"
    errors = []

    def other():
        try:
            with claim_output(out):
                pass
        except FileExistsError as exc:
            errors.append(str(exc))

    with claim_output(out):
        t = threading.Thread(target=other)
        t.start()
        t.join()
    assert len(errors) == 1 and "result is taken" in errors[0]


def test_commit_output_refuses_a_folder_filled_meanwhile(tmp_path):
    out = tmp_path / "result"
    tmp = prepare_output(out)
    out.mkdir()
    (out / "theirs.txt").write_text("theirs")
    with pytest.raises(FileExistsError, match=r"result appeared while this run was writing it"):
        commit_output(tmp, out)
    assert (out / "theirs.txt").read_text() == "theirs"
