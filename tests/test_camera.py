import math

import numpy as np
import pytest

from dualdeblur.camera import (
    FULL_FRAME_DIAGONAL_MM,
    Lens,
    Rig,
    RigError,
    check_image_matches,
    focal_px_from_mm35,
    mm35_from_focal_px,
    read_rig,
    write_rig,
)


def test_focal_from_35mm_equivalent_uses_the_diagonal():
    f = focal_px_from_mm35(52.0, 4000, 3000)
    assert f == pytest.approx(52.0 * 5000 / FULL_FRAME_DIAGONAL_MM)
    assert mm35_from_focal_px(f, 4000, 3000) == pytest.approx(52.0)
    assert FULL_FRAME_DIAGONAL_MM == pytest.approx(43.2666, abs=1e-4)


def test_lens_defaults_and_K():
    lens = Lens(64, 48, 50.0)
    assert lens.principal_point == (31.5, 23.5)
    K = lens.K
    assert K[0, 0] == K[1, 1] == 50.0 and K[0, 2] == 31.5 and K[1, 2] == 23.5
    assert lens.shape == (48, 64)


def test_scaled_lens_keeps_pixel_centre_convention():
    lens = Lens(64, 48, 50.0)
    half = lens.scaled(0.5)
    assert (half.width, half.height) == (32, 24)
    assert half.focal_px == pytest.approx(25.0)
    assert half.principal_point == pytest.approx((15.5, 11.5))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(width=64, height=48, focal_px=0.0), r"focal_px must be > 0"),
        (dict(width=64, height=48, focal_px=-3.0), r"focal_px must be > 0"),
        (dict(width=0, height=48, focal_px=10.0), r"width must be a positive integer"),
        (dict(width=64, height=48, focal_px=10.0, exposure=(0.1, 0.1)), r"exposure end"),
        (dict(width=64, height=48, focal_px=np.nan), r"focal_px must be finite"),
    ],
)
def test_impossible_lens_is_refused(kwargs, match):
    with pytest.raises(RigError, match=match):
        Lens(name="narrow", **kwargs)


def test_baseline_with_z_component_is_refused():
    lens = Lens(64, 48, 50.0)
    with pytest.raises(RigError, match=r"baseline must have no z component"):
        Rig(lens, lens, baseline=np.array([0.01, 0.0, 0.002]))
    with pytest.raises(RigError, match=r"cor must be \[x, y, z\]"):
        Rig(lens, lens, cor=np.array([0.0, 0.0]))


def test_toml_round_trip(tmp_path, small_rig):
    path = write_rig(small_rig, tmp_path / "rig.toml")
    rig = read_rig(path)
    assert rig.narrow == small_rig.narrow and rig.wide == small_rig.wide
    np.testing.assert_allclose(rig.baseline, small_rig.baseline)
    np.testing.assert_allclose(rig.cor, small_rig.cor)


def test_toml_accepts_35mm_equivalent(tmp_path):
    p = tmp_path / "rig.toml"
    p.write_text(
        "baseline = [0.01, 0, 0]\n"
        "[narrow]\nwidth = 400\nheight = 300\nfocal_mm35 = 52\n"
        "[wide]\nwidth = 400\nheight = 300\nfocal_mm35 = 26\nexposure = [0.01, 0.04]\n"
    )
    rig = read_rig(p)
    assert rig.narrow.focal_px == pytest.approx(52 * 500 / FULL_FRAME_DIAGONAL_MM)
    assert rig.narrow.focal_px == pytest.approx(2 * rig.wide.focal_px)
    assert rig.wide.exposure == (0.01, 0.04)
    assert rig.max_focal_px == rig.narrow.focal_px


@pytest.mark.parametrize(
    "text, match",
    [
        (
            "[narrow]\nwidth=4\nheight=3\nfocal_px=-1\n[wide]\nwidth=4\nheight=3\nfocal_px=2\n",
            r"rig.toml: narrow.focal_px must be > 0",
        ),
        ("[narrow]\nwidth=4\nheight=3\nfocal_px=1\n", r"rig has no \[wide\] table"),
        (
            "[narrow]\nwidth=4\nheight=3\nfocal_px=1\nfocal_mm35=2\n[wide]\nwidth=4\nheight=3\n"
            "focal_px=2\n",
            r"exactly one of focal_px or focal_mm35",
        ),
        (
            "[narrow]\nwidth=4\nheight=3\nfocal_px=1\nexposure=[0.2, 0.1]\n[wide]\nwidth=4\n"
            "height=3\nfocal_px=2\n",
            r"narrow.exposure end must be after start",
        ),
        (
            "baseline=[0.01, 0, 0.01]\n[narrow]\nwidth=4\nheight=3\nfocal_px=1\n[wide]\nwidth=4\n"
            "height=3\nfocal_px=2\n",
            r"baseline must have no z component",
        ),
        (
            "[narrow]\nwidth=4\nheight=3\nfocal=1\n[wide]\nwidth=4\nheight=3\nfocal_px=2\n",
            r"unknown field narrow.focal",
        ),
        (
            "[narrow]\nheight=3\nfocal_px=1\n[wide]\nwidth=4\nheight=3\nfocal_px=2\n",
            r"narrow.width is missing",
        ),
        ("this is = not toml [", r"not a valid TOML file"),
    ],
)
def test_bad_rig_files_name_the_file_and_field(tmp_path, text, match):
    p = tmp_path / "rig.toml"
    p.write_text(text)
    with pytest.raises(RigError, match=match):
        read_rig(p)


def test_missing_rig_file(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"no such rig file"):
        read_rig(tmp_path / "nope.toml")


def test_image_size_that_contradicts_the_rig():
    lens = Lens(64, 48, 50.0, name="wide")
    check_image_matches(lens, (48, 64, 3))
    with pytest.raises(RigError, match=r"image is 48x64 pixels but the rig's wide lens is 64x48"):
        check_image_matches(lens, (64, 48))


def test_rig_scaled_keeps_metric_quantities(small_rig):
    r2 = small_rig.scaled(0.5)
    assert r2.narrow.width == 32 and r2.wide.height == 24
    np.testing.assert_array_equal(r2.cor, small_rig.cor)
    assert r2.narrow.focal_px == pytest.approx(40.0)
    assert math.isclose(r2.max_focal_px, 40.0)
