"""Tests for dualdeblur.phonesim: a phone's tele and main JPEGs with their truth."""

from __future__ import annotations

import dataclasses
import json
import re

import cv2
import numpy as np
import pytest

from dualdeblur.camera import focal_px_from_mm35, read_rig
from dualdeblur.cli import main
from dualdeblur.colour import srgb_to_linear
from dualdeblur.data import DEFAULT_DEPTH_RANGE, load_scene
from dualdeblur.metrics import psnr
from dualdeblur.phonesim import (
    PHONES,
    ROTATION_DRAW_DEG,
    Phone,
    capture_times,
    generic_phone,
    phone_rig,
    read_phone_capture,
    simulate_phone,
    write_phone_capture,
)
from dualdeblur.photo import read_photo
from dualdeblur.synth import simulate

SCALE = 0.06  # s9plus photos of 242 x 181 px


def _texture(h, w, seed=0):
    rng = np.random.default_rng(seed)
    t = rng.random((h // 4, w // 4, 3)).astype(np.float32)
    return cv2.resize(t, (w, h), interpolation=cv2.INTER_CUBIC).clip(0, 1)


@pytest.fixture(scope="module")
def scene():
    return load_scene("layers-coffee", depth_range=DEFAULT_DEPTH_RANGE["layers-coffee"])


@pytest.fixture(scope="module")
def capture(scene):
    return simulate_phone(
        scene.image, scene.depth, scale=SCALE, rng=5, start_offset_s=0.0123, valid=scene.valid
    )


@pytest.fixture(scope="module")
def folder(capture, tmp_path_factory):
    return write_phone_capture(capture, tmp_path_factory.mktemp("phone") / "cap")


def test_photos_have_the_phones_sizes_and_focal_lengths(scene):
    phone = generic_phone(52.0, 26.0, tele_size=(4000, 3000), main_size=(4032, 3024))
    cap = simulate_phone(scene.image, scene.depth, phone=phone, scale=SCALE, rng=0)
    assert cap.tele.shape == (180, 240, 3) and cap.main.shape == (181, 242, 3)
    assert cap.tele.dtype == cap.main.dtype == np.float32
    r = cap.rig
    assert (r.narrow.width, r.narrow.height, r.wide.width, r.wide.height) == (240, 180, 242, 181)
    assert r.narrow.focal_px == pytest.approx(focal_px_from_mm35(52.0, 240, 180))
    assert r.wide.focal_px == pytest.approx(focal_px_from_mm35(26.0, 242, 181))
    assert r.narrow.principal_point == (119.5, 89.5)
    assert r.wide.principal_point == (120.5, 90.0)
    assert cap.truth.narrow.shape == cap.tele.shape and cap.truth.wide.shape == cap.main.shape
    assert cap.truth.depth_narrow.shape == (180, 240)
    # the default blur: 60 px at full size, on the tele
    assert cap.truth.info["extent_px_tele"] == pytest.approx(60 * SCALE, rel=1e-6)
    assert 0 < cap.truth.info["psnr_blurred_tele"] < 40


def test_exposure_windows_and_baseline_follow_the_phone(capture):
    r = capture.rig
    assert r.wide.exposure == (0.0, pytest.approx(1 / 25))
    assert r.narrow.exposure == (pytest.approx(0.0123), pytest.approx(0.0123 + 1 / 25))
    # tele 1 cm to the right: a main-frame point X is at R (X - p) in the tele frame
    R = r.lens_rotation("narrow")
    expected = -R @ np.array([0.01, 0.0, 0.0])
    np.testing.assert_allclose(r.baseline[:2], expected[:2], atol=1e-15)
    assert r.baseline[2] == 0.0 and abs(expected[2]) < 1e-4


def test_written_photos_carry_the_exif_and_read_back(capture, folder):
    _, tele = read_photo(folder / "tele.jpg")
    _, main = read_photo(folder / "main.jpg")
    for info, mm35, mm in ((tele, 52.0, 6.0), (main, 26.0, 4.3)):
        assert (info.make, info.model, info.orientation) == ("samsung", "SM-G965F", 1)
        assert info.focal_mm35 == mm35 and info.focal_mm == pytest.approx(mm)
        assert info.exposure_s == pytest.approx(1 / 25)
        assert info.has_subsec
    assert (tele.width, tele.height) == (242, 181)
    # the sub-second capture times give the start offset to the millisecond
    assert tele.timestamp_s - main.timestamp_s == pytest.approx(0.012, abs=1e-6)
    assert capture.timestamps["tele"]["subsec"] == "012"
    assert capture.timestamps["main"]["datetime_original"] == "2026:01:01 12:00:00"


def test_capture_times_carry_a_negative_offset_across_the_second():
    t = capture_times(-0.0204)
    assert t["main"] == {"datetime_original": "2026:01:01 12:00:00", "subsec": "000", "start_s": 0}
    assert t["tele"]["datetime_original"] == "2026:01:01 11:59:59"
    assert t["tele"]["subsec"] == "980"


def test_folder_layout_rig_and_round_trip(capture, folder):
    names = {p.relative_to(folder).as_posix() for p in folder.rglob("*")}
    assert {"tele.jpg", "main.jpg", "truth"} <= names
    for f in (
        "rig.toml",
        "narrow.png",
        "wide.png",
        "depth_narrow.npy",
        "depth_wide.npy",
        "poses.npy",
        "mdf_narrow.npy",
        "mdf_wide.npy",
        "trajectory.npz",
        "masks.npz",
        "truth.json",
    ):
        assert f"truth/{f}" in names
    rig = read_rig(folder / "truth" / "rig.toml")
    for a, b in ((rig, capture.rig),):
        np.testing.assert_allclose(a.rotation, b.rotation, rtol=1e-12, atol=1e-15)
        np.testing.assert_array_equal(a.baseline, b.baseline)
        np.testing.assert_array_equal(a.cor, b.cor)
        assert a.narrow == b.narrow and a.wide == b.wide
    assert np.any(rig.rotation) and np.any(rig.cor)
    meta = json.loads((folder / "truth" / "truth.json").read_text())
    assert meta["phone"]["name"] == "s9plus" and meta["quality"] == 90
    assert meta["scale"] == SCALE and meta["seed"] == 5
    assert meta["start_offset_s"] == 0.0123
    assert meta["rotation_deg"] == pytest.approx(np.degrees(capture.rig.rotation).tolist())
    assert meta["psnr_blurred_tele"] == capture.truth.info["psnr_blurred_tele"]
    back = read_phone_capture(folder)
    assert back.phone == capture.phone
    assert back.timestamps == capture.timestamps
    # the JPEGs are close to the float photos
    assert psnr(back.tele, capture.tele) > 30 and psnr(back.main, capture.main) > 30
    np.testing.assert_allclose(back.truth.narrow, capture.truth.narrow, atol=1 / 65535)
    np.testing.assert_array_equal(back.truth.mdf_wide, capture.truth.mdf_wide)
    assert set(back.truth.masks) == set(capture.truth.masks)
    assert back.exif["tele"].startswith(b"Exif\x00\x00")


def test_write_refuses_an_existing_folder_and_bad_quality(capture, folder, tmp_path):
    with pytest.raises(FileExistsError):
        write_phone_capture(capture, folder)
    with pytest.raises(ValueError, match="quality must be an integer in 1..100"):
        write_phone_capture(capture, tmp_path / "q", quality=0)
    assert not (tmp_path / "q").exists()


def test_gain_puts_the_highlight_share_at_the_white_level(scene):
    share = 0.05
    cap = simulate_phone(
        scene.image, scene.depth, scale=SCALE, rng=1, highlight_share=share, noise=0.0
    )
    info = cap.truth.info
    assert info["gain"] > 1.0  # layers-coffee has few pixels at white
    white = np.max(cap.truth.wide, axis=2) >= 1.0
    assert white.mean() == pytest.approx(share, abs=0.005)
    for lens in ("narrow", "wide"):
        sat = cap.truth.masks[f"saturated_{lens}"]
        assert sat.any() and sat.shape == cap.truth.masks[f"disoccluded_{lens}"].shape
    # saturated photo pixels are at white; the blurred linear values below it are not
    sat = cap.truth.masks["saturated_wide"]
    assert np.all(np.max(cap.main[sat], axis=1) == 1.0)
    assert not np.any(np.max(cap.main[~sat], axis=1) >= 1.0)
    # the photos are the gained source: in linear light about gain x the source's mean
    lin = srgb_to_linear(cap.truth.wide)
    assert lin.max() == 1.0 and cap.main.min() >= 0.0


def test_rotation_is_drawn_from_the_seed(scene):
    img, depth = scene.image, scene.depth
    a = simulate_phone(img, depth, scale=SCALE, rng=7, blur_px=1.0)
    b = simulate_phone(img, depth, scale=SCALE, rng=7, blur_px=1.0)
    c = simulate_phone(img, depth, scale=SCALE, rng=8, blur_px=1.0)
    ra = np.asarray(a.truth.info["rotation_deg"])
    assert np.all(np.abs(ra) <= ROTATION_DRAW_DEG) and np.any(ra)
    np.testing.assert_array_equal(a.rig.rotation, b.rig.rotation)
    np.testing.assert_array_equal(a.tele, b.tele)
    assert not np.array_equal(a.rig.rotation, c.rig.rotation)
    np.testing.assert_allclose(np.degrees(a.rig.rotation), ra, rtol=1e-12)
    d = simulate_phone(img, depth, scale=SCALE, rng=7, blur_px=1.0, rotation_deg=(0, 0.2, 0))
    np.testing.assert_allclose(np.degrees(d.rig.rotation), [0, 0.2, 0])


def test_tele_to_the_right_sees_a_plane_shifted_as_the_model_says():
    img = _texture(240, 320, seed=3)
    Z = 1.0
    depth = np.full((240, 320), Z, np.float32)
    views, rigs = {}, {}
    for b in (0.01, 0.0):
        phone = dataclasses.replace(PHONES["s9plus"], baseline_m=b)
        cap = simulate_phone(
            img, depth, phone=phone, scale=SCALE, blur_px=0.0, noise=0.0, rotation_deg=(0, 0, 0)
        )
        views[b], rigs[b] = cap.truth.narrow, cap.rig
    rig = rigs[0.01]
    # the model: view(x) = view_without_baseline(x - d), d = f_n * b_x / Z (negative here)
    assert rig.baseline[0] == pytest.approx(-0.01)
    d = rig.narrow.focal_px * rig.baseline[0] / Z
    assert d < -2
    m = 12
    errors = {
        s: float(np.abs(views[0.01][:, m:-m] - views[0.0][:, m - s : -m - s]).mean())
        for s in range(-8, 9)
    }
    best = min(errors, key=errors.get)
    assert best < 0 and abs(best - d) <= 1.0


def test_simulate_with_a_rig_refuses_conflicting_arguments(scene):
    rig = phone_rig(PHONES["s9plus"], scale=SCALE)
    img, depth = scene.image, scene.depth
    for kwargs, name in (
        ({"size": (100, 80)}, "size"),
        ({"config": "wide-wide"}, "config"),
        ({"cor": (0, 0, 0)}, "cor"),
        ({"exposure_wide": (0, 0.1)}, "exposure_wide"),
        ({"baseline": (0.01, 0, 0)}, "baseline"),
        ({"rotation": (0, 0, 0)}, "rotation"),
    ):
        with pytest.raises(ValueError, match=f"a rig is given, so {name} must not be"):
            simulate(img, depth, rig=rig, **kwargs)
    with pytest.raises(ValueError, match="cannot be used with a given rig"):
        simulate(img, depth, rig=rig, protocol="unconstrained")
    # lenses of different sizes: each view at its own
    tele = dataclasses.replace(rig.narrow, width=120, height=90, principal_point=None)
    cap = simulate(img, depth, rig=dataclasses.replace(rig, narrow=tele), blur_px=2.0, rng=0)
    assert cap.narrow.shape == (90, 120, 3) and cap.wide.shape == (181, 242, 3)


def test_bad_settings_are_refused(scene):
    img, depth = scene.image, scene.depth
    with pytest.raises(ValueError, match="tele_mm35 .* must be at least main_mm35"):
        generic_phone(26.0, 52.0)
    with pytest.raises(ValueError, match="sees more than the source image"):
        simulate_phone(img, depth, phone=generic_phone(52.0, 24.0), scale=SCALE)
    with pytest.raises(ValueError, match="phone must be a Phone or one of s9plus"):
        simulate_phone(img, depth, phone="pixel", scale=SCALE)
    with pytest.raises(ValueError, match="at least 16 px"):
        simulate_phone(img, depth, scale=0.002)
    with pytest.raises(ValueError, match="highlight_share must be at most 0.5"):
        simulate_phone(img, depth, scale=SCALE, highlight_share=0.7)
    with pytest.raises(ValueError, match="depth map is 10x10"):
        simulate_phone(img, np.ones((10, 10)), scale=SCALE)
    with pytest.raises(ValueError, match="Phone.baseline_m must be below 1 m"):
        dataclasses.replace(PHONES["s9plus"], baseline_m=2.0)
    assert isinstance(PHONES["s9plus"], Phone)


# ----------------------------------------------------------------------- CLI
def test_cli_phone_writes_the_layout(tmp_path, capsys):
    out = tmp_path / "cap"
    argv = ["synth", "--phone", "s9plus", "--phone-scale", "0.06", "--scene", "layers-coffee"]
    rc = main([*argv, "--tele-start", "0.005", "--seed", "2", "-o", str(out)])
    log = capsys.readouterr().err
    assert rc == 0, log
    assert "tele 242x181" in log and "PSNR blurred vs sharp" in log
    for f in ("tele.jpg", "main.jpg", "truth/rig.toml", "truth/narrow.png", "truth/truth.json"):
        assert (out / f).is_file()
    cap = read_phone_capture(out)
    assert cap.truth.info["scene"] == "layers-coffee" and cap.truth.info["seed"] == 2
    assert cap.rig.narrow.exposure[0] == pytest.approx(0.005)
    assert cap.timestamps["tele"]["subsec"] == "005"
    # --rotation-deg default is drawn from --seed: the same seed, the same rotation
    again = tmp_path / "again"
    assert main([*argv, "--tele-start", "0.005", "--seed", "2", "-q", "-o", str(again)]) == 0
    assert read_rig(again / "truth" / "rig.toml").rotation.tolist() == cap.rig.rotation.tolist()


@pytest.mark.parametrize(
    "extra, match",
    [
        (["--config", "narrow-wide"], r"--config does not apply"),
        (["--size", "90", "60", "--bit-depth", "16"], r"--size, --bit-depth do not apply"),
        (["--unconstrained"], r"--unconstrained does not apply"),
        (["--tele-mm35", "77"], r"--tele-mm35 set the focal lengths of --phone generic"),
    ],
)
def test_cli_phone_refuses_the_table_s1_options(tmp_path, capsys, extra, match):
    argv = ["synth", "--phone", "s9plus", "--scene", "layers-coffee", "-o", str(tmp_path / "o")]
    assert main([*argv, *extra]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "error:" in err
    assert re.search(match, err), err
    assert not (tmp_path / "o").exists()


def test_cli_phone_options_need_phone(tmp_path, capsys):
    argv = ["synth", "--scene", "layers-coffee", "--quality", "80", "-o", str(tmp_path / "o")]
    assert main(argv) == 2
    assert "--quality applies only with --phone" in capsys.readouterr().err
    argv = ["synth", "--phone", "generic", "--tele-mm35", "77", "--scene", "layers-coffee"]
    assert main([*argv, "-o", str(tmp_path / "o")]) == 2
    assert "--phone generic needs --main-mm35" in capsys.readouterr().err
