"""The photo workflow: two phone photos in, sharp photos out (``dualdeblur.phone``, issue 19).

A small phone-style capture (``dualdeblur.phonesim``: JPEGs with EXIF, a lens
rotation, linear-light blur) goes through ``dualdeblur rig`` and ``dualdeblur
deblur TELE MAIN``; every bad input of the workflow is refused in one line and
leaves nothing behind.
"""

import re
import tomllib

import numpy as np
import pytest
from PIL import Image

from dualdeblur.camera import read_rig
from dualdeblur.cli import main
from dualdeblur.data import load_scene
from dualdeblur.phone import infer_rig, read_photos, rig_toml
from dualdeblur.phonesim import simulate_phone, write_phone_capture
from dualdeblur.photo import exif_block, read_photo

QUICK = ["--scales", "1", "--iterations", "1", "--max-blur-px", "8", "-q"]


@pytest.fixture(scope="module")
def phone(tmp_path_factory):
    """A phone-style capture of 323x242 photos (read it, never write into it)."""
    scene = load_scene("layers-coffee")
    cap = simulate_phone(scene.image, scene.depth, scale=0.08, rng=0)
    return write_phone_capture(cap, tmp_path_factory.mktemp("phone") / "cap"), cap


@pytest.fixture(scope="module")
def phone_484(tmp_path_factory):
    """The same at 484x363: the side is read from the parallax reliably from this size.

    (The right side's across-baseline rms is 1.7-1.9x below the wrong side's at this
    size, 1.3x at 323x242, about the side threshold ``SIDE_RMS_RATIO``.)
    """
    scene = load_scene("layers-coffee")
    cap = simulate_phone(scene.image, scene.depth, scale=0.12, rng=0)
    return write_phone_capture(cap, tmp_path_factory.mktemp("phone") / "cap484"), cap


@pytest.fixture(scope="module")
def other_scene(tmp_path_factory):
    scene = load_scene("motorcycle")
    cap = simulate_phone(scene.image, scene.depth, scale=0.08, rng=1)
    return write_phone_capture(cap, tmp_path_factory.mktemp("phone") / "other")


@pytest.fixture(autouse=True)
def _log_dir(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("DUALDEBLUR_LOG_DIR", str(tmp_path_factory.mktemp("logs")))


def run(argv, capsys):
    rc = main([str(a) for a in argv])
    return rc, capsys.readouterr().err


def _jpeg(path, image, **exif):
    """Write ``image`` as a JPEG with the EXIF fields ``exif`` (none: no EXIF)."""
    img = Image.fromarray(np.round(np.clip(image, 0, 1) * 255).astype(np.uint8))
    img.save(path, quality=95, **({"exif": exif_block(**exif)} if exif else {}))
    return path


# ----------------------------------------------------------------------- the rig
def test_the_inferred_rig_is_the_true_one(phone_484):
    folder, cap = phone_484
    inferred = infer_rig(read_photos(folder / "tele.jpg", folder / "main.jpg"))
    rig, true = inferred.rig, cap.rig
    ratio, true_ratio = (r.narrow.focal_px / r.wide.focal_px for r in (rig, true))
    assert ratio == pytest.approx(true_ratio, rel=0.01)
    assert rig.wide.focal_px == pytest.approx(true.wide.focal_px, rel=1e-3)  # EXIF: 26 mm
    np.testing.assert_allclose(np.degrees(rig.rotation), np.degrees(true.rotation), atol=0.1)
    # the tele is 1 cm to the right: the side comes from the photos' parallax
    np.testing.assert_allclose(rig.baseline, true.baseline, atol=1e-3)
    assert rig.narrow.exposure == pytest.approx(true.narrow.exposure, abs=1e-3)
    assert rig.wide.exposure == pytest.approx(true.wide.exposure, abs=1e-3)
    assert "EXIF FocalLengthIn35mmFilm" in inferred.sources["wide.focal_px"]
    assert "side: the photos' parallax" in inferred.sources["baseline"]
    assert "sub-second" in inferred.sources["narrow.exposure"]


def test_the_rig_file_names_each_source_and_reads_back(phone):
    folder, _ = phone
    inferred = infer_rig(read_photos(folder / "tele.jpg", folder / "main.jpg"))
    text = rig_toml(inferred)
    assert re.search(r"^#   rotation_deg: the photos \(\d+ matched features\)$", text, re.M)
    assert re.search(r"^#   baseline: default: 1 cm \(--baseline\)", text, re.M)
    data = tomllib.loads(text)
    assert data["rotation_deg"] == pytest.approx(np.degrees(inferred.rig.rotation).tolist())


def test_dualdeblur_rig_writes_the_file_and_refuses_to_overwrite(phone, tmp_path, capsys):
    folder, cap = phone
    out = tmp_path / "rig.toml"
    rc, err = run(["rig", folder / "tele.jpg", folder / "main.jpg", "-o", out], capsys)
    assert rc == 0, err
    assert re.search(r"rig: tele 323x242 at [\d.]+ px, main 323x242", err)
    rig = read_rig(out)
    assert rig.narrow.shape == cap.rig.narrow.shape
    rc, err = run(["rig", folder / "tele.jpg", folder / "main.jpg", "-o", out], capsys)
    assert rc == 2 and re.search(r"rig.toml already exists; .*--force", err)


def test_a_baseline_on_the_wrong_side_is_refused_naming_the_flag(phone_484, tmp_path, capsys):
    folder, _ = phone_484
    out = tmp_path / "rig.toml"
    argv = ["rig", folder / "tele.jpg", folder / "main.jpg", "-o", out, "--baseline", "-0.01", "0"]
    rc, err = run(argv, capsys)
    assert rc == 2
    assert re.search(r"error: the photos' parallax says the tele lens is on the other side", err)
    assert "flip the sign, --baseline 0.01 0" in err
    assert not out.exists()


# ----------------------------------------------------------------------- deblur
def test_deblur_tele_main_writes_photos_with_their_exif(phone, tmp_path, capsys):
    folder, _ = phone
    out = tmp_path / "out"
    rc, err = run(["deblur", folder / "tele.jpg", folder / "main.jpg", "-o", out, *QUICK], capsys)
    assert rc == 0, err
    names = {p.name for p in out.iterdir()}
    assert {"tele.jpg", "main.jpg", "rig.toml", "result.json", "depth_narrow.npy"} <= names
    assert not {"narrow.png", "wide.png"} & names
    for name in ("tele", "main"):
        img, info = read_photo(out / f"{name}.jpg")
        _, src = read_photo(folder / f"{name}.jpg")
        assert img.shape[:2] == (242, 323) and info.format == "JPEG"
        assert info.focal_mm35 == src.focal_mm35 and info.exposure_s == src.exposure_s
        assert info.orientation == 1
    assert read_rig(out / "rig.toml").rotation.any()
    doc = tomllib.loads((out / "rig.toml").read_text())
    assert "rotation_deg" in doc


def test_deblur_with_a_rig_file_uses_it(phone, tmp_path, capsys):
    folder, _ = phone
    out = tmp_path / "out"
    argv = [
        "deblur",
        folder / "tele.jpg",
        folder / "main.jpg",
        "--rig",
        folder / "truth" / "rig.toml",
    ]
    rc, err = run([*argv, "-o", out, *QUICK], capsys)
    assert rc == 0, err
    assert (out / "rig.toml").read_text() == (folder / "truth" / "rig.toml").read_text()
    rc, err = run([*argv, "--baseline", "0.01", "0", "-o", tmp_path / "o2", *QUICK], capsys)
    assert rc == 2 and "--baseline and --rig both give the rig" in err


# ----------------------------------------------------------------------- bad input
def _case(argv, capsys, out, match):
    rc, err = run([*argv, "-o", out, *QUICK], capsys)
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and re.search(match, lines[0]), err
    assert not out.exists()


def test_photos_of_different_scenes_are_refused(phone, other_scene, tmp_path, capsys):
    folder, _ = phone
    argv = ["deblur", folder / "tele.jpg", other_scene / "main.jpg"]
    _case(argv, capsys, tmp_path / "o", r"error: the two photos do not show the same scene")


def test_swapped_photos_are_refused(phone, tmp_path, capsys):
    folder, _ = phone
    argv = ["deblur", folder / "main.jpg", folder / "tele.jpg"]
    _case(argv, capsys, tmp_path / "o", r"error: .*the photos look swapped")


def test_a_tele_outside_the_main_view_is_refused(phone, tmp_path, capsys):
    folder, _ = phone
    tele, info = read_photo(folder / "tele.jpg")
    main_img, _ = read_photo(folder / "main.jpg")
    # the main photo's left edge, enlarged 2x: a "tele" half outside the main's view
    h, w = main_img.shape[:2]
    crop = main_img[h // 4 : h // 4 + h // 2, : w // 2]
    fake = np.asarray(Image.fromarray((crop * 255).astype(np.uint8)).resize((w, h), Image.BICUBIC))
    exif = dict(focal_mm35=52, exposure_s=1 / 25, datetime_original="2026:01:01 12:00:00")
    t = _jpeg(tmp_path / "t.jpg", fake / 255.0, **exif)
    argv = ["deblur", t, folder / "main.jpg"]
    _case(
        argv, capsys, tmp_path / "o", r"error: the tele photo is not inside the main photo's view"
    )


def test_photos_without_exif_name_the_flags(phone, tmp_path, capsys):
    folder, _ = phone
    t = _jpeg(tmp_path / "t.jpg", read_photo(folder / "tele.jpg")[0])
    m = _jpeg(tmp_path / "m.jpg", read_photo(folder / "main.jpg")[0])
    _case(["deblur", t, m], capsys, tmp_path / "o", r"m.jpg: no 35 mm-equivalent .*--focal-mm35")
    argv = ["deblur", t, m, "--focal-mm35", "52", "26"]
    _case(argv, capsys, tmp_path / "o", r"t.jpg: no exposure time .*--exposure TELE MAIN")
    out = tmp_path / "ok"
    argv = [*argv, "--exposure", "0.04", "0.04"]
    rc, err = run([*argv, "-o", out, *QUICK[:-1]], capsys)
    assert rc == 0, err
    assert "no sub-second capture times: the two exposures are taken to start together" in err


def test_the_focal_length_from_focal_length_and_the_sensor_pixel_density(phone, tmp_path):
    """No FocalLengthIn35mmFilm: FocalLength x FocalPlaneXResolution gives the pixels."""
    folder, cap = phone
    exif = dict(exposure_s=1 / 25, datetime_original="2026:01:01 12:00:00")
    photos = {}
    for name, lens, mm in (("tele", cap.rig.narrow, 6.0), ("main", cap.rig.wide, 4.3)):
        img = read_photo(folder / f"{name}.jpg")[0]
        density = lens.focal_px / mm  # pixels per mm of the sensor
        photos[name] = _jpeg(
            tmp_path / f"{name}.jpg", img, focal_mm=mm, focal_plane_px_per_mm=density, **exif
        )
    inferred = infer_rig(read_photos(photos["tele"], photos["main"]))
    assert inferred.rig.wide.focal_px == pytest.approx(cap.rig.wide.focal_px, rel=1e-3)
    source = inferred.sources["wide.focal_px"]
    assert source == "EXIF FocalLength 4.3 mm x FocalPlaneXResolution of main.jpg"
    assert "EXIF focal ratio" in inferred.sources["narrow.focal_px"]  # the tele's, a check


def test_photos_of_wildly_different_exposure_are_refused(phone, tmp_path, capsys):
    folder, _ = phone
    tele, info = read_photo(folder / "tele.jpg")
    exif = dict(focal_mm35=52, exposure_s=1 / 25, datetime_original="2026:01:01 12:00:00")
    t = _jpeg(tmp_path / "t.jpg", tele * 0.2, **exif)  # ~10x darker in linear light
    argv = ["deblur", t, folder / "main.jpg"]
    _case(argv, capsys, tmp_path / "o", r"error: the tele photo t.jpg is [\d.]+ times darker")


def test_photos_taken_seconds_apart_are_refused(phone, tmp_path, capsys):
    folder, _ = phone
    tele, _ = read_photo(folder / "tele.jpg")
    exif = dict(focal_mm35=52, exposure_s=1 / 25, datetime_original="2026:01:01 12:00:09")
    t = _jpeg(tmp_path / "t.jpg", tele, **exif)
    argv = ["deblur", t, folder / "main.jpg"]
    _case(argv, capsys, tmp_path / "o", r"were taken 9 s apart .*not one shot")


def test_a_truncated_photo_is_refused(phone, tmp_path, capsys):
    folder, _ = phone
    data = (folder / "tele.jpg").read_bytes()
    t = tmp_path / "t.jpg"
    t.write_bytes(data[: len(data) // 2])
    _case(["deblur", t, folder / "main.jpg"], capsys, tmp_path / "o", r"error: .*t.jpg")


def test_three_inputs_and_photo_flags_on_a_capture_folder_are_refused(phone, tmp_path, capsys):
    folder, _ = phone
    argv = ["deblur", folder / "tele.jpg", folder / "main.jpg", folder / "main.jpg"]
    _case(argv, capsys, tmp_path / "o", r"give one capture folder or two photos .*got 3 inputs")
    _case(
        ["deblur", folder, "--baseline", "0.01", "0"],
        capsys,
        tmp_path / "o",
        r"--baseline is for photos \(TELE MAIN\), not for a capture folder",
    )


def test_a_non_empty_output_is_refused_before_any_work(phone, tmp_path, capsys):
    folder, _ = phone
    out = tmp_path / "o"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    rc, err = run(["deblur", folder / "tele.jpg", folder / "main.jpg", "-o", out, *QUICK], capsys)
    assert rc == 2 and "exists" in err
    assert [p.name for p in out.iterdir()] == ["keep.txt"]


def test_ctrl_c_midway_leaves_no_result_folder(phone, tmp_path, capsys, monkeypatch):
    import dualdeblur.phone as phone_module

    folder, _ = phone

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(phone_module, "deblur", interrupted)
    out = tmp_path / "o"
    rc, err = run(["deblur", folder / "tele.jpg", folder / "main.jpg", "-o", out, *QUICK], capsys)
    assert rc == 130 and "interrupted; nothing was written" in err
    assert list(tmp_path.iterdir()) == []  # no result, no lock file
