from dataclasses import replace

import numpy as np
import pytest

from dualdeblur.bench.spec import make_capture
from dualdeblur.cli import main
from dualdeblur.data import load_scene
from dualdeblur.pipeline import ConsistencyError, Settings, check_pair, deblur
from dualdeblur.synth import write_capture


@pytest.fixture(scope="module")
def nw():
    """Motorcycle, narrow-wide, 128x96 (both views of one size)."""
    return make_capture(load_scene("motorcycle"), config="narrow-wide", seed=0, size=(128, 96))


@pytest.mark.parametrize("config", ["narrow-narrow", "narrow-wide", "wide-wide"])
@pytest.mark.parametrize("scene", ["motorcycle", "layers-coffee", "layers-astronaut"])
def test_bench_captures_pass(scene, config):
    cap = make_capture(load_scene(scene), config=config, seed=1, size=(128, 96))
    assert check_pair(cap.narrow, cap.wide, cap.rig) == []


def test_an_unconstrained_capture_passes():
    cap = make_capture(load_scene("motorcycle"), seed=2, size=(128, 96), protocol="unconstrained")
    assert check_pair(cap.narrow, cap.wide, cap.rig) == []


def test_a_baseline_of_the_wrong_sign_is_named(nw):
    rig = replace(nw.rig, baseline=-nw.rig.baseline)
    (msg,) = check_pair(nw.narrow, nw.wide, rig)
    assert msg.startswith("the disparities have the wrong sign for baseline [-0.015, 0.0, 0.0] m")
    assert "flip the sign of the rig's baseline" in msg


def test_swapped_images_are_named(nw):
    (msg,) = check_pair(nw.wide, nw.narrow, nw.rig)
    assert msg.startswith("the narrow and wide images look swapped (the narrow lens has")
    assert msg.endswith("pass the tele photo as narrow")


@pytest.mark.parametrize("value", [0.0, 1.0, 0.5])
def test_an_image_without_texture_is_named(nw, value):
    flat = np.full_like(nw.wide, value)
    (msg,) = check_pair(nw.narrow, flat, nw.rig)
    assert msg == "the wide image has no texture (grey-level spread 0 of 255): nothing to " + (
        "estimate depth or blur from"
    )


def test_exposure_windows_too_long_or_apart_are_named(nw):
    long = replace(nw.rig, wide=replace(nw.rig.wide, exposure=(0.0, 1e6)))
    (msg,) = check_pair(nw.narrow, nw.wide, long)
    assert msg.startswith("wide.exposure [0, 1e+06] s is 1e+06 s long, more than the 1 s")
    apart = replace(nw.rig, wide=replace(nw.rig.wide, exposure=(0.2, 0.25)))
    found = check_pair(nw.narrow, nw.wide, apart)
    assert any(
        m.startswith("narrow.exposure [0, 0.05] s and wide.exposure [0.2, 0.25] s do not")
        for m in found
    )


def test_deblur_refuses_an_inconsistent_pair_unless_told_not_to_check(nw):
    rig = replace(nw.rig, baseline=-nw.rig.baseline)
    s = Settings(n_scales=1, iterations=1, max_blur_px=6)
    with pytest.raises(ConsistencyError, match=r"wrong sign for baseline"):
        deblur(nw.narrow, nw.wide, rig, settings=s)
    assert deblur(nw.narrow, nw.wide, rig, settings=s, check=False).narrow.shape == (96, 128, 3)


def test_the_command_refuses_swapped_photos_in_one_line(nw, tmp_path, capsys):
    cap = write_capture(nw, tmp_path / "cap")
    out = tmp_path / "res"
    argv = ["deblur", "--narrow", cap / "wide.png", "--wide", cap / "narrow.png"]
    argv += ["--rig", cap / "rig.toml", "-o", out, "--scales", "1", "--max-blur-px", "6", "-q"]
    assert main([str(a) for a in argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "look swapped" in err[0] and err[0].startswith("dualdeblur deblur:")
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["cap"]


def test_deblur_refuses_settings_the_images_cannot_hold(nw):
    with pytest.raises(ValueError, match=r"max_blur_px 200 is more than 0.25 x the longer side"):
        deblur(nw.narrow, nw.wide, nw.rig, settings=Settings(max_blur_px=200))
    with pytest.raises(ValueError, match=r"n_scales 12: the coarsest level of the 128x96"):
        deblur(nw.narrow, nw.wide, nw.rig, settings=Settings(n_scales=12, max_blur_px=6))
