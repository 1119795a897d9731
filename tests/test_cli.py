import argparse
import json
import re
import shutil
import subprocess
import sys

import cv2
import numpy as np
import pytest

from dualdeblur._version import __version__
from dualdeblur.camera import read_rig
from dualdeblur.cli import EXIT_USAGE, CLIError, build_parser, main, run_command
from dualdeblur.cli.deblur import settings_from_args
from dualdeblur.cli.evaluate import figure_lines
from dualdeblur.evaluate import evaluate
from dualdeblur.io import read_image, write_image
from dualdeblur.pipeline import Settings
from dualdeblur.synth import DEFAULT_NOISE

SMALL = ["--size", "92", "62", "--blur-px", "4"]
#: A deblur run of a fraction of a second on a SMALL capture.
QUICK = ["--scales", "1", "--iterations", "1", "--max-blur-px", "6", "-q"]


def run(argv, capsys):
    rc = main(argv)
    out = capsys.readouterr()
    return rc, out.out, out.err


@pytest.fixture(scope="module")
def capture(tmp_path_factory):
    """A small simulated capture of layers-coffee (read it, never write into it)."""
    cap = tmp_path_factory.mktemp("cli") / "cap"
    assert main(["synth", "--scene", "layers-coffee", *SMALL, "-q", "-o", str(cap)]) == 0
    return cap


def _subparser(name: str) -> argparse.ArgumentParser:
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices[name]


# ----------------------------------------------------------------------- synth, psf
def test_synth_and_psf_end_to_end(tmp_path, capsys):
    cap = tmp_path / "cap"
    rc, _, err = run(["synth", "--scene", "layers-coffee", *SMALL, "-o", str(cap)], capsys)
    assert rc == 0, err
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
    assert read_image(cap / "narrow.png").shape == (62, 92, 3)
    meta = json.loads((cap / "truth" / "truth.json").read_text())
    assert meta["scene"] == "layers-coffee" and meta["seed"] == 0
    assert meta["noise_sigma_255"] == DEFAULT_NOISE
    # the log line reports the capture's own figures
    assert (
        f"PSNR blurred vs sharp: narrow {meta['psnr_blurred_narrow']:.2f} dB, "
        f"wide {meta['psnr_blurred_wide']:.2f} dB"
    ) in err
    rc, _, err = run(
        ["psf", str(cap), "-o", str(tmp_path / "psf.png"), "--grid", "3", "2"], capsys
    )
    assert rc == 0, err
    assert (tmp_path / "psf.png").stat().st_size > 1000
    lines = err.strip().splitlines()
    assert [line.split(" centre PSF")[0] for line in lines[:2]] == ["psf: narrow", "psf: wide"]
    assert lines[-1] == f"psf: wrote {tmp_path / 'psf.png'}"
    rc, _, err = run(
        ["psf", str(cap), "-o", str(tmp_path / "n.png"), "--lens", "narrow", "--use-mdf"],
        capsys,
    )
    assert rc == 0, err
    assert [line.split(" centre PSF")[0] for line in err.strip().splitlines()] == [
        "psf: narrow",
        f"psf: wrote {tmp_path / 'n.png'}",
    ]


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
    cv2.imwrite(str(tmp_path / "disp.png"), disp)
    img = ["--image", str(tmp_path / "img.png"), "--blur-px", "3", "-q"]
    rc, _, err = run(
        ["synth", *img, "--disparity", str(tmp_path / "disp.png"), "--focal", "100"]
        + ["--baseline", "0.1", "--doffs", "0", "--depth-range", "0.5", "2"]
        + ["-o", str(tmp_path / "cap")],
        capsys,
    )
    assert rc == 0, err
    z = np.load(tmp_path / "cap" / "truth" / "depth_wide.npy")
    assert z.min() == pytest.approx(0.5, abs=0.01) and z.max() == pytest.approx(2.0, abs=0.01)
    np.save(tmp_path / "depth.npy", np.full((64, 96), 1.0, np.float32))
    rc, _, err = run(
        ["synth", *img, "--depth", str(tmp_path / "depth.npy"), "-o", str(tmp_path / "cap2")],
        capsys,
    )
    assert rc == 0, err
    z = np.load(tmp_path / "cap2" / "truth" / "depth_narrow.npy")
    assert np.all(z == 1.0)  # a constant depth stays constant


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
            ["synth", "--image", "{tmp}/img.png", "--depth", "{tmp}/d.npy", "--focal", "9"]
            + ["-o", "{tmp}/o"],
            r"--focal/--baseline/--doffs convert a --disparity map",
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
            ["synth", "--image", "{tmp}/img.png", "--depth", "{tmp}/nan.npy", "-o", "{tmp}/o"],
            r"nan.npy has no known depth value",
        ),
        (
            ["synth", "--scene", "layers-coffee", "--rig-baseline", "0.01", "0", "0.01"]
            + ["-o", "{tmp}/o"],
            r"baseline must have no z component",
        ),
        (
            ["synth", "--scene", "layers-coffee", "--exposure-wide", "0.05", "0.01"]
            + ["-o", "{tmp}/o"],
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
        (
            ["synth", "--scene", "layers-coffee", "-o", "{tmp}/full"],
            r"full already exists and is not empty; choose another -o DIR",
        ),
        (["psf", "{tmp}/nocap", "-o", "{tmp}/p.png"], r"nocap: no such capture folder"),
        (["psf", "{tmp}/full", "-o", "{tmp}/p.png"], r"no such rig file"),
        (["psf", "{tmp}/full", "-o", "{tmp}/p.jpg"], r"p.jpg: the PSF field is written as PNG"),
        (
            ["psf", "{tmp}/full", "-o", "{tmp}/p.png", "--grid", "0", "2"],
            r"--grid needs at least 1x1 PSFs, got 0x2",
        ),
        (["psf", "{tmp}/full", "-o", "{tmp}/img.png"], r"img.png already exists"),
        (
            ["demo", "-o", "{tmp}/full"],
            r"full already exists and is not empty; choose another -o DIR",
        ),
    ],
)
def test_errors_are_one_line_and_write_nothing(tmp_path, capsys, argv, match):
    write_image(tmp_path / "img.png", np.zeros((64, 96, 3), np.float32))
    np.save(tmp_path / "d.npy", np.ones((64, 96), np.float32))
    np.save(tmp_path / "nan.npy", np.full((64, 96), np.nan, np.float32))
    np.save(tmp_path / "wrong.npy", np.ones((10, 10), np.float32))
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "keep.txt").write_text("mine")
    before = sorted(p.name for p in tmp_path.rglob("*"))
    rc, _, err = run([a.replace("{tmp}", str(tmp_path)) for a in argv], capsys)
    assert rc == EXIT_USAGE == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"dualdeblur {argv[0]}: error: ")
    assert re.search(match, lines[0]), lines[0]
    assert sorted(p.name for p in tmp_path.rglob("*")) == before
    assert (tmp_path / "full" / "keep.txt").read_text() == "mine"


def test_psf_refuses_existing_output_and_captures_without_truth(capture, tmp_path, capsys):
    (tmp_path / "p.png").write_bytes(b"mine")
    rc, _, err = run(["psf", str(capture), "-o", str(tmp_path / "p.png")], capsys)
    assert rc == 2
    assert re.fullmatch(
        r"dualdeblur psf: error: .*p\.png already exists; choose another output file\n", err
    )
    assert (tmp_path / "p.png").read_bytes() == b"mine"
    cap = tmp_path / "cap"
    shutil.copytree(capture, cap)
    shutil.rmtree(cap / "truth")
    rc, _, err = run(["psf", str(cap), "-o", str(tmp_path / "q.png")], capsys)
    assert rc == 2
    assert re.search(r"cap has no truth/ folder: the PSF field needs the true depth", err)
    assert not (tmp_path / "q.png").exists()


# ----------------------------------------------------------------------- help
#: The options of ``dualdeblur deblur`` (the adopted settings only).
DEBLUR_OPTIONS = {
    "-h",
    "--narrow",
    "--wide",
    "--rig",
    "-o",
    "--scales",
    "--iterations",
    "--final-iterations",
    "--max-blur-px",
    "--max-blind-pixels",
    "--cor",
    "--seed",
    "--baseline",
    "--focal-mm35",
    "--exposure",
    "--tele-start",
    "--quality",
    "-q",
}


def test_deblur_help_is_short_and_lists_exactly_the_adopted_options(monkeypatch, capsys):
    monkeypatch.setenv("COLUMNS", "80")
    with pytest.raises(SystemExit) as exc:
        main(["deblur", "--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    assert len(text.splitlines()) <= 75
    listed = set(re.findall(r"^  (-{1,2}[a-z][a-z0-9-]*)", text, flags=re.M))
    assert listed == DEBLUR_OPTIONS, listed ^ DEBLUR_OPTIONS
    p = _subparser("deblur")
    assert {a.option_strings[0] for a in p._actions if a.option_strings} == DEBLUR_OPTIONS
    assert [a.metavar for a in p._actions if not a.option_strings] == ["INPUT"]
    seed = r"--seed N\s+seed of the MDF step's pixel subsampling; the same\s+seed gives the same"
    assert re.search(seed + r" result \(default: 0\)", text)


def test_deblur_help_states_behaviour_only(monkeypatch, capsys):
    monkeypatch.setenv("COLUMNS", "80")
    with pytest.raises(SystemExit):
        main(["deblur", "--help"])
    text = capsys.readouterr().out
    assert not re.search(r"\bdB\b|\b20\d\d\b|\(default: None\)|\(default: False\)", text), text
    # the defaults shown are the library's
    assert "number of scales (default: 5)" in text
    assert "alternations per scale (default: 6)" in text


@pytest.mark.parametrize("command", ["synth", "psf", "deblur", "evaluate", "demo"])
def test_every_option_has_help_and_no_none_default_noise(command, monkeypatch, capsys):
    monkeypatch.setenv("COLUMNS", "80")
    p = _subparser(command)
    missing = [a.dest for a in p._actions if not a.help]
    assert missing == []
    seed = [a.help for a in p._actions if "--seed" in a.option_strings]
    assert seed == ([] if command in ("psf", "evaluate") else [seed[0]])
    assert all("the same seed gives the same" in h for h in seed)
    text = p.format_help()
    assert text.startswith(f"usage: dualdeblur {command} ")
    assert "(default: None)" not in text and "(default: False)" not in text


@pytest.mark.parametrize(
    "option",
    [
        ["--prior", "window"],
        ["--estimate-cor"],
        ["--cor-compensate"],
        ["--start", "uniform"],
        ["--max-roll-px", "2"],
        ["--latent-pose-merge", "1"],
        ["--edge-prediction"],
        ["--no-centre"],
        ["--no-register"],
    ],
)
def test_deblur_refuses_the_removed_options(option, tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["deblur", str(tmp_path), "-o", str(tmp_path / "o"), *option])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert f"dualdeblur: error: unrecognized arguments: {' '.join(option)}" in err
    assert not (tmp_path / "o").exists()


def test_python_m_dualdeblur_is_the_command():
    out = subprocess.run(
        [sys.executable, "-m", "dualdeblur", "--version"], capture_output=True, text=True
    )
    assert out.returncode == 0 and out.stdout.strip() == f"dualdeblur {__version__}"
    out = subprocess.run(
        [sys.executable, "-m", "dualdeblur", "deblur", "-o", "x", "--no-centre"],
        capture_output=True,
        text=True,
    )
    assert out.returncode == 2
    assert out.stderr.splitlines()[-1] == "dualdeblur: error: unrecognized arguments: --no-centre"


# ----------------------------------------------------------------------- errors
def test_run_command_turns_errors_into_one_line_and_an_exit_code(capsys):
    def fail(exc):
        def func(args):
            raise exc

        return argparse.Namespace(func=func, command="x")

    assert run_command(fail(CLIError("bad thing\nmore", exit_code=3))) == 3
    assert capsys.readouterr().err == "dualdeblur x: error: bad thing\n"
    assert run_command(fail(ValueError("n_scales must be >= 1"))) == EXIT_USAGE
    assert capsys.readouterr().err == "dualdeblur x: error: n_scales must be >= 1\n"
    assert run_command(fail(FileExistsError())) == EXIT_USAGE
    assert capsys.readouterr().err == "dualdeblur x: error: FileExistsError\n"
    assert run_command(fail(KeyboardInterrupt())) == 130
    assert capsys.readouterr().err == "dualdeblur x: interrupted; nothing was written\n"
    with pytest.raises(ZeroDivisionError, match="a bug"):  # a bug is not a user error
        run_command(fail(ZeroDivisionError("a bug")))


# ----------------------------------------------------------------------- deblur, evaluate
def test_deblur_evaluate_round_trip(capture, tmp_path, capsys):
    out = tmp_path / "res"
    rc, _, err = run(
        ["deblur", str(capture), "-o", str(out), "--scales", "2", "--iterations", "1"]
        + ["--max-blur-px", "6"],
        capsys,
    )
    assert rc == 0, err
    lines = err.strip().splitlines()
    assert lines[0] == (
        f"deblur: {capture / 'narrow.png'} + {capture / 'wide.png'}, 92x62, "
        "2 scales x 1 iterations"
    )
    assert [line.split(" iteration")[0] for line in lines[1:3]] == [
        "deblur: scale 2 (65x44)",
        "deblur: scale 1 (92x62)",
    ]
    assert lines[-1].startswith("deblur: COR [0.0, 0.0, 0.0] m; time ")
    assert lines[-1].endswith(f"; wrote {out}") and len(lines) == 4
    for f in [
        "narrow.png",
        "wide.png",
        "depth_narrow.npy",
        "depth_wide.npy",
        "depth_narrow.png",
        "depth_narrow_mm.png",
        "depth_wide_mm.png",
        "confidence_narrow.npy",
        "confidence_narrow.png",
        "mdf_narrow.npy",
        "mdf_wide.npy",
        "poses.npy",
        "result.json",
        "report.png",
    ]:
        assert (out / f).is_file(), f
    # the 16-bit depth holds millimetres; the confidence is in [0, 1]
    mm = cv2.imread(str(out / "depth_narrow_mm.png"), cv2.IMREAD_UNCHANGED)
    z = np.load(out / "depth_narrow.npy")
    assert mm.dtype == np.uint16 and mm.shape == z.shape
    np.testing.assert_allclose(mm / 1000.0, np.minimum(z, 65.535), atol=5e-4)
    d = np.load(out / "disparity_narrow.npy")
    rig = read_rig(capture / "rig.toml")
    b = np.hypot(*rig.baseline[:2])
    np.testing.assert_allclose(d * z, rig.narrow.focal_px * b, rtol=1e-5)
    conf = np.load(out / "confidence_narrow.npy")
    assert conf.shape == z.shape and 0 <= conf.min() and conf.max() <= 1
    meta = json.loads((out / "result.json").read_text())
    assert meta["dualdeblur_version"] == __version__
    assert meta["inputs"] == [str(capture / f) for f in ("narrow.png", "wide.png", "rig.toml")]
    assert meta["cor"] == [0.0, 0.0, 0.0]  # the rig file's (a simulated capture's: unknown)
    assert meta["depth_trusted"] is True
    assert set(meta["timings_s"]) == {"depth", "cor", "mdf", "latent", "centre", "total"}
    s = meta["settings"]
    assert (s["n_scales"], s["iterations"], s["max_blur_px"], s["seed"]) == (2, 1, 6.0, 0)
    assert len(meta["history"]) == 2
    rc, stdout, err = run(
        ["evaluate", str(out), "--truth", str(capture / "truth"), "--json", str(tmp_path / "e")],
        capsys,
    )
    assert rc == 0 and err == ""
    # the command prints and writes the library's figures
    fig = evaluate(out, capture / "truth")
    assert json.loads((tmp_path / "e").read_text()) == fig
    assert stdout.splitlines() == figure_lines(fig)
    truth = json.loads((capture / "truth" / "truth.json").read_text())
    assert fig["cor_error_m"] == pytest.approx(np.linalg.norm(truth["cor"]), abs=1e-12)
    assert fig["noise_sigma_255"] == DEFAULT_NOISE
    for k in ("narrow", "wide"):
        assert 0 <= fig[k]["depth_bad_pixel_ratio"] <= 1 and np.isfinite(fig[k]["depth_psnr_db"])
    assert any(
        line.startswith("depth PSNR (peak: the true depth's range)") for line in figure_lines(fig)
    )
    lo, hi = sorted(fig[k]["reblur_rms_255"] for k in ("narrow", "wide"))
    assert lo <= fig["reblur_rms_255"] <= hi
    for k in ("narrow", "wide"):
        # an alignment is a search that includes none: never below the plain PSNR
        assert fig[k]["psnr_rotation_aligned"] >= fig[k]["psnr"] - 0.05
        assert fig[k]["psnr_pose_aligned_blurred"] >= fig[k]["psnr_blurred"] - 0.05
        # the truth through the same operator explains most of the blur
        sharp, blurred = (
            read_image(capture / "truth" / f"{k}.png"),
            read_image(capture / f"{k}.png"),
        )
        unblurred = 255 * float(np.sqrt(np.mean((sharp - blurred)[8:-8, 8:-8] ** 2)))
        assert fig[k]["reblur_rms_truth_255"] < 0.5 * unblurred
    printed = dict(line.split(": ", 1) for line in stdout.splitlines()[3:] if ": " in line)
    assert printed["COR error"] == f"{fig['cor_error_m']:.3f} m"
    # a second --json to the same file is refused before any work
    rc, _, err = run(
        ["evaluate", str(out), "--truth", str(capture / "truth"), "--json", str(tmp_path / "e")],
        capsys,
    )
    assert rc == 2 and err.endswith("e already exists; choose another file\n")


def test_deblur_warns_when_the_views_are_misregistered(capture, tmp_path, capsys):
    """A wide view moved across the baseline: the depth is flagged, even with -q."""
    cap = tmp_path / "cap"
    shutil.copytree(capture, cap)
    wide = cv2.imread(str(cap / "wide.png"), cv2.IMREAD_UNCHANGED)
    cv2.imwrite(str(cap / "wide.png"), np.roll(wide, 3, axis=0))  # 3 wide px = 6 narrow px
    out = tmp_path / "res"
    rc, _, err = run(["deblur", str(cap), "-o", str(out), *QUICK], capsys)
    assert rc == 0, err
    assert re.fullmatch(
        r"dualdeblur deblur: warning: the deblurred views were \d+\.\d px apart across the "
        r"baseline, .* so the depth maps may be wrong\. Check .* rig file\.\n",
        err,
    ), err
    meta = json.loads((out / "result.json").read_text())
    assert meta["depth_trusted"] is False and abs(meta["depth_misregistration_px"]) > 3
    assert f"{abs(meta['depth_misregistration_px']):.1f} px apart" in err
    rc, stdout, err = run(["evaluate", str(out), "--truth", str(cap / "truth")], capsys)
    assert rc == 0, err
    assert (
        f"depth check: the result's views were {abs(meta['depth_misregistration_px']):.1f} px "
        "apart across the baseline (result.json: depth_trusted false); its depth may be wrong"
    ) in stdout.splitlines()


@pytest.mark.parametrize(
    "argv, match",
    [
        (
            ["deblur", "-o", "{tmp}/o"],
            r"no capture: give CAPTURE_DIR, TELE MAIN, or --narrow, --wide, --rig",
        ),
        (
            ["deblur", "--narrow", "{tmp}/img.png", "-o", "{tmp}/o"],
            r"no capture: give CAPTURE_DIR, TELE MAIN, or --wide, --rig$",
        ),
        (["deblur", "{tmp}/nowhere", "-o", "{tmp}/o"], r"nowhere: no such capture folder"),
        (
            ["deblur", "{tmp}/full", "--narrow", "x.png", "-o", "{tmp}/o"],
            r"give CAPTURE_DIR or --narrow/--wide/--rig, not both",
        ),
        (
            ["deblur", "--narrow", "{tmp}/img.png", "--wide", "{tmp}/img.png"]
            + ["--rig", "{tmp}/rig.toml", "-o", "{tmp}/o"],
            r"img.png is 96x64 but .*rig.toml says the narrow lens is 50x40; fix the rig or",
        ),
        (
            ["deblur", "{tmp}/full", "-o", "{tmp}/full"],
            r"full already exists and is not empty; choose another -o DIR",
        ),
        (["evaluate", "{tmp}/full", "--truth", "{tmp}/full"], r"full: not a truth folder"),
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
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"dualdeblur {argv[0]}: error: ")
    assert re.search(match, lines[0]), lines[0]
    assert sorted(p.name for p in tmp_path.rglob("*")) == before


@pytest.mark.parametrize(
    "option, match",
    [
        (["--scales", "0"], r"n_scales must be an integer >= 1, got 0"),
        (["--final-iterations", "0"], r"final_iterations must be an integer >= 1 or None, got 0"),
        (["--max-blur-px", "-1"], r"max_blur_px must be"),
        (["--seed", "-1"], r"seed must be an integer >= 0, got -1"),
        (
            ["--max-blind-pixels", "-5"],
            r"max_blind_pixels must be an integer >= 1 or None, got -5",
        ),
    ],
)
def test_deblur_rejects_a_bad_setting_before_writing(capture, tmp_path, capsys, option, match):
    out = tmp_path / "res"
    rc, _, err = run(["deblur", str(capture), "-o", str(out), *option], capsys)
    assert rc == 2
    assert re.fullmatch(rf"dualdeblur deblur: error: {match}.*\n", err), err
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_max_blind_pixels_reaches_the_settings_and_zero_means_every_level():
    p = _subparser("deblur")
    base = ["x", "-o", "y"]
    assert settings_from_args(p.parse_args(base)).max_blind_pixels == Settings().max_blind_pixels
    zero = p.parse_args([*base, "--max-blind-pixels", "0"])
    assert settings_from_args(zero).max_blind_pixels is None
    args = p.parse_args([*base, "--max-blind-pixels", "1000"])
    assert settings_from_args(args).max_blind_pixels == 1000


def test_deblur_with_a_fixed_cor(capture, tmp_path, capsys):
    out = tmp_path / "res"
    rc, _, err = run(
        ["deblur", str(capture), "-o", str(out), *QUICK, "--cor", "0.01", "0.1", "-0.2"], capsys
    )
    assert rc == 0, err
    assert json.loads((out / "result.json").read_text())["cor"] == [0.01, 0.1, -0.2]


def test_deblur_final_iterations_and_seed(capture, tmp_path, capsys):
    """--final-iterations reaches the settings; the same --seed gives the same result."""
    results = []
    for name in ("a", "b"):
        out = tmp_path / name
        argv = ["deblur", str(capture), "-o", str(out), *QUICK, "--final-iterations", "2"]
        rc, _, err = run([*argv, "--seed", "3"], capsys)
        assert rc == 0, err
        results.append(out)
    meta = json.loads((results[0] / "result.json").read_text())
    assert meta["settings"]["final_iterations"] == 2 and meta["settings"]["seed"] == 3
    assert len(meta["history"]) == 2
    for f in ("narrow.png", "wide.png", "mdf_narrow.npy", "mdf_wide.npy", "depth_wide.npy"):
        assert (results[0] / f).read_bytes() == (results[1] / f).read_bytes(), f
