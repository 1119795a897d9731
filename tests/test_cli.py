import json
import re
import subprocess
import sys

import numpy as np
import pytest

from dualdeblur.cli import main
from dualdeblur.data import write_image

SMALL = ["--size", "92", "62", "--blur-px", "4"]


def run(argv, capsys):
    rc = main(argv)
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_synth_and_psf_end_to_end(tmp_path, capsys):
    cap = tmp_path / "cap"
    rc, _, err = run(["synth", "--scene", "layers-coffee", *SMALL, "-o", str(cap)], capsys)
    assert rc == 0, err
    assert "PSNR blurred vs sharp" in err
    for f in [
        "narrow.png",
        "wide.png",
        "rig.toml",
        "truth/narrow.png",
        "truth/mdf_wide.npy",
        "truth/depth_narrow.npy",
        "truth/poses.npy",
        "truth/trajectory.npz",
        "truth/truth.json",
    ]:
        assert (cap / f).is_file(), f
    meta = json.loads((cap / "truth" / "truth.json").read_text())
    assert meta["scene"] == "layers-coffee" and meta["seed"] == 0
    rc, _, err = run(
        ["psf", str(cap), "-o", str(tmp_path / "psf.png"), "--grid", "3", "2"], capsys
    )
    assert rc == 0, err
    assert (tmp_path / "psf.png").stat().st_size > 1000
    assert "poses differ by up to" in err


def test_quiet_prints_nothing(tmp_path, capsys):
    rc, out, err = run(
        ["synth", "--scene", "layers-coffee", *SMALL, "-q", "-o", str(tmp_path / "c")], capsys
    )
    assert rc == 0 and out == "" and err == ""


def test_synth_from_image_and_disparity(tmp_path, capsys):
    rng = np.random.default_rng(0)
    write_image(tmp_path / "img.png", rng.random((64, 96, 3)).astype(np.float32))
    disp = np.full((64, 96), 40, np.uint8)
    disp[20:40, 30:60] = 80
    disp[0, 0] = 0  # unknown
    import cv2

    cv2.imwrite(str(tmp_path / "disp.png"), disp)
    rc, _, err = run(
        [
            "synth",
            "--image",
            str(tmp_path / "img.png"),
            "--disparity",
            str(tmp_path / "disp.png"),
            "--focal",
            "100",
            "--baseline",
            "0.1",
            "--doffs",
            "0",
            "--depth-range",
            "0.5",
            "2",
            "--blur-px",
            "3",
            "-o",
            str(tmp_path / "cap"),
        ],
        capsys,
    )
    assert rc == 0, err
    z = np.load(tmp_path / "cap" / "truth" / "depth_wide.npy")
    assert z.min() == pytest.approx(0.5, abs=0.01) and z.max() == pytest.approx(2.0, abs=0.01)
    np.save(tmp_path / "depth.npy", np.full((64, 96), 1.0, np.float32))
    rc, _, err = run(
        [
            "synth",
            "--image",
            str(tmp_path / "img.png"),
            "--depth",
            str(tmp_path / "depth.npy"),
            "--blur-px",
            "3",
            "-o",
            str(tmp_path / "cap2"),
        ],
        capsys,
    )
    assert rc == 0, err


def test_deblur_warns_when_the_views_are_misregistered(tmp_path, capsys):
    """A wide view moved across the baseline: the depth is flagged, even with -q."""
    import cv2

    cap = tmp_path / "cap"
    assert main(["synth", "--scene", "layers-coffee", *SMALL, "-q", "-o", str(cap)]) == 0
    wide = cv2.imread(str(cap / "wide.png"), cv2.IMREAD_UNCHANGED)
    cv2.imwrite(str(cap / "wide.png"), np.roll(wide, 3, axis=0))  # 3 wide px = 6 narrow px
    out = tmp_path / "res"
    argv = ["deblur", str(cap), "-o", str(out), "--scales", "1", "--iterations", "1", "-q"]
    rc, _, err = run([*argv, "--edge-prediction"], capsys)
    assert rc == 0, err
    assert re.fullmatch(
        r"dualdeblur deblur: warning: the deblurred views are \d+\.\d px apart across the "
        r"baseline, .* so the depth maps may be wrong\. Check .* rig file\.\n",
        err,
    ), err
    meta = json.loads((out / "result.json").read_text())
    assert meta["depth_trusted"] is False and abs(meta["depth_misregistration_px"]) > 3
    assert meta["settings"]["edge_prediction"] is True  # the flag reaches the settings
    rc, stdout, err = run(["evaluate", str(out), "--truth", str(cap / "truth")], capsys)
    assert rc == 0, err
    assert "depth check: the result's views were" in stdout and "may be wrong" in stdout


@pytest.mark.parametrize(
    "argv, match",
    [
        (["synth", "-o", "{tmp}/o"], r"no scene: give --scene NAME"),
        (
            ["synth", "--scene", "motorcycle", "--image", "x.png", "-o", "{tmp}/o"],
            r"either --scene or --image",
        ),
        (["synth", "--image", "{tmp}/img.png", "-o", "{tmp}/o"], r"exactly one of --depth"),
        (
            ["synth", "--image", "{tmp}/img.png", "--disparity", "{tmp}/img.png", "-o", "{tmp}/o"],
            r"--disparity needs --focal, --baseline, --doffs",
        ),
        (
            ["synth", "--image", "{tmp}/missing.png", "--depth", "{tmp}/d.npy", "-o", "{tmp}/o"],
            r"missing.png",
        ),
        (
            ["synth", "--image", "{tmp}/img.png", "--depth", "{tmp}/wrong.npy", "-o", "{tmp}/o"],
            r"wrong.npy is 10x10 but .*img.png is 96x64",
        ),
        (
            [
                "synth",
                "--scene",
                "layers-coffee",
                "--rig-baseline",
                "0.01",
                "0",
                "0.01",
                "-o",
                "{tmp}/o",
            ],
            r"baseline must have no z component",
        ),
        (
            [
                "synth",
                "--scene",
                "layers-coffee",
                "--exposure-wide",
                "0.05",
                "0.01",
                "-o",
                "{tmp}/o",
            ],
            r"wide.exposure end must be after start",
        ),
        (
            ["synth", "--scene", "layers-coffee", "--depth-range", "2", "1", "-o", "{tmp}/o"],
            r"depth",
        ),
        (
            ["synth", "--scene", "layers-coffee", "--size", "2000", "1000", "-o", "{tmp}/o"],
            r"would upsample the source",
        ),
        (["synth", "--scene", "layers-coffee", "-o", "{tmp}/full"], r"already exists"),
        (["psf", "{tmp}/nocap", "-o", "{tmp}/p.png"], r"no such"),
        (["psf", "{tmp}/full", "-o", "{tmp}/p.png"], r"no such rig file"),
    ],
)
def test_errors_are_one_line_and_write_nothing(tmp_path, capsys, argv, match):
    write_image(tmp_path / "img.png", np.zeros((64, 96, 3), np.float32))
    np.save(tmp_path / "d.npy", np.ones((64, 96), np.float32))
    np.save(tmp_path / "wrong.npy", np.ones((10, 10), np.float32))
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "keep.txt").write_text("mine")
    before = sorted(p.name for p in tmp_path.rglob("*"))
    rc, _, err = run([a.replace("{tmp}", str(tmp_path)) for a in argv], capsys)
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"dualdeblur {argv[0]}: error: ")
    import re

    assert re.search(match, lines[0]), lines[0]
    assert sorted(p.name for p in tmp_path.rglob("*")) == before
    assert (tmp_path / "full" / "keep.txt").read_text() == "mine"


def test_psf_refuses_existing_output_and_captures_without_truth(tmp_path, capsys):
    cap = tmp_path / "cap"
    assert main(["synth", "--scene", "layers-coffee", *SMALL, "-q", "-o", str(cap)]) == 0
    (tmp_path / "p.png").write_bytes(b"mine")
    rc, _, err = run(["psf", str(cap), "-o", str(tmp_path / "p.png")], capsys)
    assert rc == 2 and "already exists" in err
    assert (tmp_path / "p.png").read_bytes() == b"mine"
    import shutil

    shutil.rmtree(cap / "truth")
    rc, _, err = run(["psf", str(cap), "-o", str(tmp_path / "q.png")], capsys)
    assert rc == 2 and "has no truth/ folder" in err


@pytest.mark.parametrize("cmd", [[], ["synth"], ["psf"], ["deblur"], ["evaluate"], ["demo"]])
def test_help(cmd):
    out = subprocess.run(
        [sys.executable, "-m", "dualdeblur.cli", *cmd, "--help"], capture_output=True, text=True
    )
    assert out.returncode == 0 and "usage: dualdeblur" in out.stdout


def test_python_m_dualdeblur_is_the_command():
    out = subprocess.run(
        [sys.executable, "-m", "dualdeblur", "demo", "--help"], capture_output=True, text=True
    )
    assert out.returncode == 0 and "usage: dualdeblur demo" in out.stdout


def test_deblur_evaluate_round_trip(tmp_path, capsys):
    cap = tmp_path / "cap"
    assert main(["synth", "--scene", "layers-coffee", *SMALL, "-q", "-o", str(cap)]) == 0
    out = tmp_path / "res"
    rc, _, err = run(
        [
            "deblur",
            str(cap),
            "-o",
            str(out),
            "--scales",
            "2",
            "--iterations",
            "1",
            "--max-blur-px",
            "6",
        ],
        capsys,
    )
    assert rc == 0, err
    assert "deblur: scale 2" in err and "wrote" in err
    for f in [
        "narrow.png",
        "wide.png",
        "depth_narrow.npy",
        "depth_wide.npy",
        "depth_narrow.png",
        "mdf_narrow.npy",
        "mdf_wide.npy",
        "poses.npy",
        "result.json",
        "report.png",
    ]:
        assert (out / f).is_file(), f
    meta = json.loads((out / "result.json").read_text())
    assert {"cor", "timings_s", "settings", "dualdeblur_version"} <= set(meta)
    assert meta["depth_trusted"] is True and "warning" not in err
    assert set(meta["timings_s"]) >= {"depth", "cor", "mdf", "latent", "total"}
    rc, stdout, err = run(
        ["evaluate", str(out), "--truth", str(cap / "truth"), "--json", str(tmp_path / "ev.json")],
        capsys,
    )
    assert rc == 0, err
    assert "narrow" in stdout and "depth RMSE" in stdout
    ev = json.loads((tmp_path / "ev.json").read_text())
    assert ev["narrow"]["psnr"] > 10 and ev["wide"]["psnr_blurred"] > 10
    # the capture folder is next to truth/: depth from the blurred pair and the reblur residual
    assert "depth RMSE from the blurred pair" in stdout and "reblur residual" in stdout
    for k in ("narrow", "wide"):
        assert 0 < ev[k]["depth_rmse_blurred_pair_m"] < 100
        assert 0 < ev[k]["depth_rmse_truth_pair_m"] < 100
        assert 0 < ev[k]["reblur_rms_255"] < 50
    assert "the same depth step on the sharp truth pair" in stdout
    assert "wide depth RMSE inside the narrow's field / extrapolated outside it" in stdout
    assert ev["wide"]["depth_rmse_in_field_m"] > 0 and ev["wide"]["depth_rmse_extrapolated_m"] > 0
    assert ev["noise_sigma_255"] > 0
    lo, hi = sorted(ev[k]["reblur_rms_255"] for k in ("narrow", "wide"))
    assert lo <= ev["reblur_rms_255"] <= hi
    # the rig is next to truth/: PSNR after the best camera rotation, never below no alignment
    assert "rotation-aligned PSNR" in stdout
    for k in ("narrow", "wide"):
        assert ev[k]["psnr_rotation_aligned"] >= ev[k]["psnr"] - 0.05
        assert ev[k]["psnr_rotation_aligned_blurred"] >= ev[k]["psnr_blurred"] - 0.05
    # and after the best pose about the true COR (truth.json), with the true depth
    assert "pose-aligned PSNR (after the best camera pose about the true COR" in stdout
    for k in ("narrow", "wide"):
        assert ev[k]["psnr_pose_aligned"] >= ev[k]["psnr"] - 0.05
        assert ev[k]["psnr_pose_aligned_blurred"] >= ev[k]["psnr_blurred"] - 0.05
    # the floor: the truth through the same operator explains most of the blur
    assert "the truth reblurred the same way" in stdout
    from dualdeblur.data import read_image

    for k in ("narrow", "wide"):
        sharp, blurred = read_image(cap / "truth" / f"{k}.png"), read_image(cap / f"{k}.png")
        unblurred = 255 * float(np.sqrt(np.mean((sharp - blurred)[8:-8, 8:-8] ** 2)))
        assert 0 < ev[k]["reblur_rms_truth_255"] < 0.5 * unblurred


@pytest.mark.parametrize(
    "argv, match",
    [
        (["deblur", "-o", "{tmp}/o"], r"no capture: give CAPTURE_DIR, or --narrow, --wide"),
        (["deblur", "{tmp}/nowhere", "-o", "{tmp}/o"], r"no such capture folder"),
        (["deblur", "{tmp}/full", "--narrow", "x.png", "-o", "{tmp}/o"], r"not both"),
        (
            [
                "deblur",
                "--narrow",
                "{tmp}/img.png",
                "--wide",
                "{tmp}/img.png",
                "--rig",
                "{tmp}/rig.toml",
                "-o",
                "{tmp}/o",
            ],
            r"img.png is 96x64 but .*rig.toml says",
        ),
        (["evaluate", "{tmp}/full", "--truth", "{tmp}/full"], r"not a truth folder"),
        (
            ["deblur", "{tmp}/full", "--cor-compensate", "-o", "{tmp}/o"],
            r"--cor-compensate acts on the COR step: give --estimate-cor too",
        ),
    ],
)
def test_deblur_and_evaluate_errors(tmp_path, capsys, argv, match):
    write_image(tmp_path / "img.png", np.zeros((64, 96, 3), np.float32))
    (tmp_path / "rig.toml").write_text(
        "[narrow]\nwidth = 50\nheight = 40\nfocal_px = 60\n"
        "[wide]\nwidth = 50\nheight = 40\nfocal_px = 30\n"
    )
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "keep.txt").write_text("mine")
    before = sorted(p.name for p in tmp_path.rglob("*"))
    rc, _, err = run([a.replace("{tmp}", str(tmp_path)) for a in argv], capsys)
    assert rc == 2
    import re

    assert re.search(match, err.strip().splitlines()[-1]), err
    assert sorted(p.name for p in tmp_path.rglob("*")) == before


def test_deblur_rejects_a_bad_setting_before_writing(tmp_path, capsys):
    cap = tmp_path / "cap"
    assert main(["synth", "--scene", "layers-coffee", *SMALL, "-q", "-o", str(cap)]) == 0
    out = tmp_path / "res"
    rc, _, err = run(["deblur", str(cap), "-o", str(out), "--latent-pose-merge", "0.5"], capsys)
    assert rc == 2
    assert "latent_pose_merge must be >= 1 (lattice steps; 1 = off), got 0.5" in err
    assert not out.exists()


def test_deblur_with_a_fixed_cor(tmp_path, capsys):
    cap = tmp_path / "cap"
    assert main(["synth", "--scene", "layers-coffee", *SMALL, "-q", "-o", str(cap)]) == 0
    out = tmp_path / "res"
    rc, _, err = run(
        [
            "deblur",
            str(cap),
            "-o",
            str(out),
            "--scales",
            "1",
            "--iterations",
            "1",
            "--max-blur-px",
            "6",
            "--cor",
            "0.01",
            "0.1",
            "-0.2",
            "-q",
        ],
        capsys,
    )
    assert rc == 0, err
    assert json.loads((out / "result.json").read_text())["cor"] == [0.01, 0.1, -0.2]


def test_deblur_with_the_uniform_start(tmp_path, capsys):
    cap = tmp_path / "cap"
    assert main(["synth", "--scene", "layers-coffee", *SMALL, "-q", "-o", str(cap)]) == 0
    out = tmp_path / "res"
    argv = ["deblur", str(cap), "-o", str(out), "--scales", "1", "--iterations", "1"]
    rc, _, err = run(
        [*argv, "--max-blur-px", "6", "--start", "uniform", "--no-centre", "--no-register"]
        + ["--max-roll-px", "2", "--latent-pose-merge", "1", "--final-iterations", "2"],
        capsys,
    )
    assert rc == 0, err
    result = json.loads((out / "result.json").read_text())
    assert result["settings"]["start"] == "uniform" and result["timings_s"]["start"] > 0
    settings = result["settings"]
    assert settings["centre"] is False and settings["register"] is False
    assert settings["max_roll_px"] == 2 and settings["latent_pose_merge"] == 1
    assert settings["final_iterations"] == 2 and len(result["history"]) == 2
