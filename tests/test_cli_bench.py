"""Tests of ``dualdeblur bench`` (dualdeblur.cli.bench): parsing, errors, quick runs."""

import argparse
import json

import pytest

from dualdeblur.bench import format_gains, mean_gains, read_scores
from dualdeblur.cli import CLIError, main
from dualdeblur.cli.bench import EXPERIMENTS, add_parser, parse_size


@pytest.fixture
def parser():
    p = argparse.ArgumentParser(prog="dualdeblur")
    sub = p.add_subparsers(dest="command")
    add_parser(sub)
    return p


def test_cli_table_s1_quick(tmp_path, parser, capsys):
    out = tmp_path / "cli"
    args = parser.parse_args(
        [
            "bench",
            "table-s1",
            "-o",
            str(out),
            "--quick",
            "--methods",
            "blurred",
            "--configs",
            "narrow-narrow",
            "--seed",
            "0",
            "--size",
            "128x96",
        ]
    )
    assert args.func(args) == 0
    err = capsys.readouterr().err
    assert "bench table-s1: layers-coffee" not in err  # default quick scene is the first
    assert "bench table-s1: motorcycle narrow-narrow seed 0 blurred:" in err
    assert f"bench table-s1: wrote {out / 'table_s1.csv'}, {out / 'table_s1.md'}" in err
    meta = json.loads((out / "run.json").read_text())
    assert meta["size"] == [128, 96] and meta["configs"] == ["narrow-narrow", "unconstrained"]
    assert meta["methods"] == ["blurred"] and meta["scenes"] == ["motorcycle"]


def test_cli_quiet_prints_nothing(tmp_path, parser, capsys):
    args = parser.parse_args(["bench", "homography", "-o", str(tmp_path / "h"), "--quick", "-q"])
    assert args.func(args) == 0
    assert capsys.readouterr().err == ""
    assert (tmp_path / "h" / "homography_error.csv").is_file()


def test_cli_refuses_a_non_empty_output(tmp_path, parser):
    full = tmp_path / "full"
    full.mkdir()
    (full / "x").write_text("keep")
    for cmd in EXPERIMENTS:
        args = parser.parse_args(["bench", cmd, "-o", str(full), "--quick"])
        with pytest.raises(CLIError, match="already exists and is not empty"):
            args.func(args)
    assert (full / "x").read_text() == "keep"


def test_cli_bad_arguments(tmp_path, parser, capsys):
    for argv, msg in [
        (["bench", "table-s1", "-o", "x", "--size", "big"], "size must be WIDTHxHEIGHT"),
        (["bench", "cor", "-o", "x", "--scenes", "moon"], "unknown scene 'moon'"),
        (["bench", "table-s1", "-o", "x", "--methods", "xu"], "unknown method 'xu'"),
        (["bench", "table-s1", "-o", "x", "--configs", "tele"], "unknown configuration 'tele'"),
        (["bench", "nope", "-o", "x"], "invalid choice"),
        (["bench", "psf"], "required: -o"),
        (["bench", "gains"], "required: CSV"),
    ]:
        with pytest.raises(SystemExit):
            parser.parse_args(argv)
        assert msg in capsys.readouterr().err
    args = parser.parse_args(["bench", "homography", "-o", str(tmp_path / "p"), "--scenes", "all"])
    with pytest.raises(CLIError, match="takes no --scenes"):
        args.func(args)
    args = parser.parse_args(["bench", "psf", "-o", str(tmp_path / "p"), "--size", "60x40"])
    with pytest.raises(CLIError, match="too small"):
        args.func(args)
    args = parser.parse_args(["bench", "noise", "-o", str(tmp_path / "p"), "--seed", "-3"])
    with pytest.raises(CLIError, match="--seed must be >= 0"):
        args.func(args)
    args = parser.parse_args(["bench", "depth-noise", "-o", str(tmp_path / "p"), "--trials", "0"])
    with pytest.raises(CLIError, match="--trials must be >= 1"):
        args.func(args)
    args = parser.parse_args(["bench", "ablation", "-o", str(tmp_path / "p"), "--blur-px", "0"])
    with pytest.raises(CLIError, match="--blur-px must be > 0 pixels"):
        args.func(args)
    assert not (tmp_path / "p").exists()


def test_parse_size():
    assert parse_size("192x128") == (192, 128)
    assert parse_size("96X64") == (96, 64)
    with pytest.raises(argparse.ArgumentTypeError, match="positive"):
        parse_size("0x5")
    with pytest.raises(argparse.ArgumentTypeError, match="WIDTHxHEIGHT"):
        parse_size("12x")


def test_cli_has_every_experiment(parser):
    assert EXPERIMENTS == (
        "table-s1",
        "ablation",
        "cor",
        "noise",
        "depth-noise",
        "homography",
        "psf",
        "prior",
    )
    for cmd in EXPERIMENTS:
        args = parser.parse_args(["bench", cmd, "-o", "x"])
        assert callable(args.func) and args.command == "bench"
        assert args.quick is False and args.size is None
    args = parser.parse_args(["bench", "table-s1", "-o", "x", "--scenes", "all"])
    assert args.scenes == ("motorcycle", "layers-coffee", "layers-astronaut")


HEADER = "method,config,scene,seed,lens,metric,value\n"


def test_cli_gains_prints_the_mean_gains(tmp_path, capsys):
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    a.write_text(
        HEADER + "blurred,narrow-wide,s,0,narrow,psnr,20\ndl-bmd,narrow-wide,s,0,narrow,psnr,23\n"
    )
    b.write_text(
        HEADER + "blurred,narrow-wide,s,1,narrow,psnr,20\ndl-bmd,narrow-wide,s,1,narrow,psnr,21\n"
        "blurred,unconstrained,s,1,wide,psnr,18\ndl-bmd,unconstrained,s,1,wide,psnr,17\n"
    )
    assert main(["bench", "gains", str(a), str(b)]) == 0
    out = capsys.readouterr().out
    # narrow-wide: (+3 + 1) / 2; the unconstrained block is not among the defaults
    assert out.splitlines()[1].split() == ["dl-bmd", "psnr", "-", "+2.00", "-", "+2.00", "(2)"]
    assert out == format_gains(mean_gains(read_scores([a, b])))
    argv = ["bench", "gains", str(a), str(b), "--blocks", "narrow-wide,unconstrained"]
    assert main([*argv, "--methods", "dl-bmd"]) == 0
    row = capsys.readouterr().out.splitlines()[1].split()
    assert row == ["dl-bmd", "psnr", "+2.00", "-1.00", "+1.00", "(3)"]


def test_cli_gains_errors_are_one_line(tmp_path, capsys):
    a = tmp_path / "a.csv"
    a.write_text(HEADER + "blurred,narrow-wide,s,0,narrow,psnr,20\n")
    assert main(["bench", "gains", str(a), "--methods", "xu"]) == 2
    err = capsys.readouterr().err
    assert (
        err == "dualdeblur bench: error: method 'xu' is not in the CSV files; they hold blurred\n"
    )
    assert main(["bench", "gains", str(tmp_path / "none.csv")]) == 2
    assert "no such CSV file" in capsys.readouterr().err
