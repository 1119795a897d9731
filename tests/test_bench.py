"""Tests of dualdeblur.bench: the harness, the tables, the analyses and the CLI (quick modes)."""

import argparse
import csv
import json
from pathlib import Path

import numpy as np
import pytest

from dualdeblur.bench import analyses, tables
from dualdeblur.bench.cli import add_bench_parser, parse_size
from dualdeblur.bench.harness import (
    BORDER,
    METHODS,
    QUICK_SIZE,
    TABLE_METHODS,
    Estimate,
    bench_settings,
    blur_for_size,
    check_size,
    make_capture,
    pipeline_method,
    pose_aligned_psnr,
    run_methods,
    score,
)
from dualdeblur.data import load_scene

CHEAP = ("blurred", "oracle")


def _csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _header(path):
    with open(path, newline="") as fh:
        return next(csv.reader(fh))


@pytest.fixture(scope="module")
def scene():
    return load_scene("layers-coffee")


@pytest.fixture(scope="module")
def capture(scene):
    return make_capture(scene, config="narrow-wide", seed=3, size=QUICK_SIZE)


@pytest.fixture
def parser():
    p = argparse.ArgumentParser(prog="dualdeblur")
    sub = p.add_subparsers(dest="command")
    add_bench_parser(sub)
    return p


# ----------------------------------------------------------------------- harness
def test_registry_has_the_papers_methods():
    assert TABLE_METHODS == (
        "blurred",
        "oracle",
        "homography",
        "dl-bmd-noprior",
        "l0-uniform",
        "dl-bmd",
    )
    # the table's default methods first, then the ones run on request
    assert list(METHODS) == [
        *TABLE_METHODS,
        "dl-bmd-l0-start",
        "dl-bmd-simplex",
        "dl-bmd-roll",
        "dl-bmd-plain-prior",
        "dl-bmd-prior-focal",
        "dl-bmd-true-cor",
        "dl-bmd-cor",
        "dl-bmd-cor-compensated",
        "dl-bmd-true-cor-exact",
        "dl-bmd-true-depth-cor",
    ]


def test_oracle_beats_the_blurred_input(capture):
    est = run_methods(capture, CHEAP, settings=bench_settings(5.0, quick=True))
    s = {name: score(capture, e) for name, e in est.items()}
    for lens in ("narrow", "wide"):
        # non-blind with the true MDF, depth and COR: it must gain clearly
        assert s["oracle"][(lens, "psnr")] > s["blurred"][(lens, "psnr")] + 3.0
        assert s["oracle"][(lens, "vif")] > s["blurred"][(lens, "vif")]
    assert set(s["blurred"]) == {
        (lens, m)
        for lens in ("narrow", "wide")
        for m in (
            "psnr",
            "psnr_aligned",
            "psnr_rotation_aligned",
            "psnr_pose_aligned",
            "ssim",
            "ifc",
            "vif",
        )
    } | {("narrow", m) for m in ("depth_psnr", "depth_rmse", "bad_pixel_ratio")}
    e = est["blurred"]
    assert isinstance(e, Estimate) and e.depth_source == "pair"
    assert e.narrow.shape == capture.narrow.shape and e.depth_narrow.shape == QUICK_SIZE[::-1]
    assert e.seconds >= 0


def test_pose_aligned_psnr_scores_the_truth_above_the_blur(capture):
    blurred = run_methods(capture, ["blurred"], settings=bench_settings(5.0, quick=True))
    s = score(capture, blurred["blurred"])
    for lens in ("narrow", "wide"):
        b = pose_aligned_psnr(capture, lens, getattr(capture, lens))
        assert b == pytest.approx(s[(lens, "psnr_pose_aligned")])
        assert pose_aligned_psnr(capture, lens, getattr(capture.truth, lens)) > b + 10.0


def test_pose_aligned_psnr_needs_the_truth(capture):
    from dataclasses import replace

    with pytest.raises(ValueError, match="needs a simulated capture with truth"):
        pose_aligned_psnr(replace(capture, truth=None), "narrow", capture.narrow)


def test_oracle_beats_blurred_with_a_far_cor_and_unequal_windows(scene):
    # the fast approximate adjoint (WarpAdjoint) diverged on this wide view (14.9 dB < 15.6)
    cap = make_capture(
        load_scene("layers-astronaut"),
        config="narrow-wide",
        protocol="unconstrained",
        seed=0,
        size=QUICK_SIZE,
    )
    est = run_methods(cap, CHEAP, settings=bench_settings(5.0, quick=True))
    s = {name: score(cap, e) for name, e in est.items()}
    for lens in ("narrow", "wide"):
        assert s["oracle"][(lens, "psnr")] > s["blurred"][(lens, "psnr")] + 3.0


def test_blurred_scores_are_the_blurred_psnr(capture):
    est = run_methods(capture, ["blurred"], settings=bench_settings(5.0, quick=True))["blurred"]
    from dualdeblur.metrics import psnr

    assert score(capture, est)[("narrow", "psnr")] == pytest.approx(
        psnr(capture.narrow, capture.truth.narrow, border=BORDER)
    )


def test_pipeline_method_resets_the_cor_and_passes_settings(capture, monkeypatch):
    seen = {}

    def fake_deblur(narrow, wide, rig, *, settings, steps=None):
        seen["cor"], seen["settings"] = rig.cor, settings
        from types import SimpleNamespace

        z = np.ones(narrow.shape[:2], np.float32)
        return SimpleNamespace(
            narrow=narrow,
            wide=wide,
            depth_narrow=z,
            depth_wide=z,
            cor=rig.cor,
            poses=np.zeros((1, 3)),
            mdf_narrow=np.ones(1),
            mdf_wide=np.ones(1),
            timings={},
        )

    import dualdeblur.bench.harness as h

    monkeypatch.setattr(h, "deblur", fake_deblur)
    fn = pipeline_method("x", prior="none", estimate_cor=False)
    est = fn(capture, bench_settings(5.0, quick=True))
    assert np.all(seen["cor"] == 0)  # blind: the true COR is not given away
    assert seen["settings"].prior == "none" and not seen["settings"].estimate_cor
    assert est.depth_source == "method"
    # a method with a COR is scored on it: here it stayed at the start, the optical centre
    sc = score(capture, est)
    true_dist = float(np.linalg.norm(capture.truth.cor))
    assert sc[("rig", "cor_error_m")] == pytest.approx(true_dist)
    assert sc[("rig", "cor_start_error_m")] == pytest.approx(true_dist)


def test_progress_one_line_per_method(capture):
    lines = []
    run_methods(capture, ["blurred"], settings=bench_settings(5.0), progress=lines.append)
    assert len(lines) == 1 and lines[0].startswith("blurred: ") and lines[0].endswith(" s")


def test_bad_harness_arguments(capture):
    with pytest.raises(ValueError, match="unknown method 'nope'"):
        run_methods(capture, ["nope"])
    with pytest.raises(ValueError, match="no method to run"):
        run_methods(capture, [])
    with pytest.raises(ValueError, match="too small"):
        check_size((64, 48))
    with pytest.raises(ValueError, match=r"\(width, height\)"):
        check_size("big")
    assert blur_for_size((370, 250)) == pytest.approx(15.0)


# ----------------------------------------------------------------------- tables
def test_table_s1_quick_writes_its_files(tmp_path):
    lines = []
    methods = ("blurred", "l0-uniform")
    res = tables.table_s1(
        tmp_path / "t",
        quick=True,
        methods=methods,
        configs=("narrow-wide",),
        progress=lines.append,
    )
    out = tmp_path / "t"
    assert sorted(p.name for p in out.iterdir()) == [
        "run.json",
        "table_s1.csv",
        "table_s1.md",
        "table_s1_crops.png",
    ]
    assert _header(out / "table_s1.csv") == list(tables.CSV_COLUMNS)
    rows = _csv(out / "table_s1.csv")
    assert {r["method"] for r in rows} == set(methods)
    assert {r["config"] for r in rows} == {"narrow-wide", "unconstrained"}
    assert {r["metric"] for r in rows} >= {"psnr", "ifc", "vif", "ssim", "depth_psnr"}
    # 2 captures x 2 methods x (2 lenses x 7 image metrics + 3 depth metrics)
    assert len(rows) == 2 * 2 * 17
    md = (out / "table_s1.md").read_text()
    assert "| l0-uniform |" in md and "N-W narrow PSNR/IFC/VIF" in md and "Unc. depth PSNR" in md
    assert "Quick mode" in md
    # one progress line per (scene, configuration, seed, method)
    assert len(lines) == 4 and all(" s (elapsed " in ln for ln in lines)
    # the means are the per-capture values here (one scene, one seed)
    for r in rows:
        key = (r["method"], r["config"], r["lens"], r["metric"])
        assert res["means"][key] == pytest.approx(float(r["value"]))
    assert (out / "table_s1_crops.png").read_bytes()[:4] == b"\x89PNG"


def test_table_s1_same_seed_same_csv(tmp_path):
    kw = {"quick": True, "methods": ("blurred", "l0-uniform"), "configs": ("wide-wide",)}
    kw["unconstrained"] = False
    tables.table_s1(tmp_path / "a", seeds=(1,), **kw)
    tables.table_s1(tmp_path / "b", seeds=(1,), **kw)
    tables.table_s1(tmp_path / "c", seeds=(2,), **kw)
    a, b, c = ((tmp_path / d / "table_s1.csv").read_text() for d in "abc")
    assert a == b
    assert a != c


def test_table_s1_refuses_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="unknown scene 'moon'"):
        tables.table_s1(tmp_path / "x", scenes=("moon",), quick=True)
    with pytest.raises(ValueError, match="unknown configuration 'tele'"):
        tables.table_s1(tmp_path / "x", configs=("tele",), quick=True)
    with pytest.raises(ValueError, match="unknown method 'xu'"):
        tables.table_s1(tmp_path / "x", methods=("xu",), quick=True)
    with pytest.raises(ValueError, match="seeds must be non-negative"):
        tables.table_s1(tmp_path / "x", seeds=(-1,), quick=True)
    with pytest.raises(ValueError, match="too small"):
        tables.table_s1(tmp_path / "x", size=(50, 40))
    full = tmp_path / "full"
    full.mkdir()
    (full / "keep.txt").write_text("mine")
    with pytest.raises(FileExistsError, match="not empty"):
        tables.table_s1(full, quick=True, methods=("blurred",))
    assert (full / "keep.txt").read_text() == "mine"
    assert not (tmp_path / "x").exists()


def test_ablation_quick_writes_its_files(tmp_path, monkeypatch):
    calls = []
    real = tables.pipeline_method

    def spy(name, **over):
        calls.append((name, over))
        return real(name, **over)

    monkeypatch.setattr(tables, "pipeline_method", spy)
    monkeypatch.setitem(tables.METHODS, "oracle", METHODS["blurred"])  # tested above; slow
    tables.ablation(tmp_path / "ab", quick=True)
    out = tmp_path / "ab"
    assert sorted(p.name for p in out.iterdir()) == ["ablation.csv", "ablation.md", "run.json"]
    assert _header(out / "ablation.csv") == list(tables.CSV_COLUMNS)
    rows = _csv(out / "ablation.csv")
    assert {r["method"] for r in rows} == set(tables.ABLATION_VARIANTS)
    assert {r["config"] for r in rows} == {"unconstrained"}
    assert sorted(calls) == sorted(
        [
            ("no-prior-no-cor", {"prior": "none", "estimate_cor": False}),
            ("no-prior-cor", {"prior": "none", "estimate_cor": True}),
            ("prior-no-cor", {"estimate_cor": False, "prior": "window"}),
            ("prior-cor", {"estimate_cor": True, "prior": "window"}),
        ]
    )
    md = (out / "ablation.md").read_text()
    assert "W/o prior, W/o COR" in md and "| Depth (narrow view) |" in md
    assert "| Pose-aligned PSNR narrow |" in md and "| COR error (m) |" in md
    assert "22.39" in md  # the thesis' numbers for reference
    with pytest.raises(ValueError, match="prior must be 'window' or 'plain'"):
        tables.ablation(tmp_path / "ab2", quick=True, prior="none")


def test_dl_bmd_runs_in_quick_mode(capture):
    # one real blind run (quick settings): the harness reports whatever comes out
    settings = bench_settings(2.0, quick=True)  # a 3-px grid: integration, not quality
    est = run_methods(capture, ["dl-bmd"], settings=settings)["dl-bmd"]
    s = score(capture, est)
    assert est.depth_source == "method" and "mdf_narrow" in est.extra
    again = run_methods(capture, ["dl-bmd"], settings=settings)["dl-bmd"]
    assert score(capture, again) == s  # same seed, same numbers
    assert all(np.isfinite(v) for k, v in s.items() if k[1] != "depth_psnr")


def test_true_depth_oracle_holds_the_true_depth_and_cor(capture):
    settings = bench_settings(2.0, quick=True)
    est = run_methods(capture, ["dl-bmd-true-depth-cor"], settings=settings)
    est = est["dl-bmd-true-depth-cor"]
    t = capture.truth
    np.testing.assert_allclose(est.extra["cor"], t.cor)
    for z, zt in ((est.depth_narrow, t.depth_narrow), (est.depth_wide, t.depth_wide)):
        # the truth, moved only by the final centring / registration (a few pixels)
        assert np.median(np.abs(z - zt) / zt) < 0.01


# ----------------------------------------------------------------------- analyses
def test_cor_sensitivity_quick(tmp_path):
    res = analyses.cor_sensitivity(tmp_path / "c", quick=True, offsets_cm=(0, 20))
    rows = _csv(res["csv"])
    assert _header(res["csv"]) == ["scene", "mode", "case", "offset_cm", "lens", "metric", "value"]
    assert len(rows) == (2 + 1) * 2
    ps = {(r["case"], float(r["offset_cm"]), r["lens"]): float(r["value"]) for r in rows}
    for lens in ("narrow", "wide"):
        # the true COR deblurs best
        assert ps[("displaced", 0.0, lens)] > ps[("displaced", 20.0, lens)]
    assert res["figure"].is_file()
    with pytest.raises(ValueError, match="axis must be"):
        analyses.cor_sensitivity(tmp_path / "c2", quick=True, axis="w")


def test_image_noise_quick(tmp_path):
    res = analyses.image_noise(tmp_path / "n", quick=True, methods=("blurred", "dl-bmd"))
    assert _header(res["csv"]) == ["scene", "sigma_255", "method", "lens", "metric", "value"]
    rows = _csv(res["csv"])
    assert {r["method"] for r in rows} == {"blurred", "dl-bmd"}
    p = {
        float(r["sigma_255"]): float(r["value"])
        for r in rows
        if r["method"] == "blurred" and r["lens"] == "narrow" and r["metric"] == "psnr"
    }
    assert set(p) == {0.0, 5.0} and p[0.0] > p[5.0]
    assert res["figure"].is_file()
    with pytest.raises(ValueError, match="sigmas must lie in"):
        analyses.image_noise(tmp_path / "n2", quick=True, sigmas=(-1,))


def test_depth_noise_quick(tmp_path):
    res = analyses.depth_noise(tmp_path / "d", quick=True)
    assert _header(res["csv"]) == ["scene", "level_pct", "trial", "lens", "metric", "value"]
    rows = _csv(res["csv"])
    assert {r["metric"] for r in rows} == {
        "psnr",
        "depth_rmse",
        "bad_pixel_ratio",
        "disparity_rmse_px",
    }
    rmse = {
        float(r["level_pct"]): float(r["value"])
        for r in rows
        if r["metric"] == "disparity_rmse_px"
    }
    assert rmse[0.0] == 0.0 and rmse[40.0] > 0
    with pytest.raises(ValueError, match="trials must be an integer >= 1"):
        analyses.depth_noise(tmp_path / "d2", quick=True, trials=0)


def test_noisy_depth_statistics():
    z = np.full((200, 300), 2.0)
    zn = analyses.noisy_depth(z, 0.1, np.random.default_rng(0))
    q = 1 / zn
    assert q.mean() == pytest.approx(0.5, rel=0.01)
    assert q.std() == pytest.approx(0.05, rel=0.05)


def test_homography_error_quick(tmp_path):
    res = analyses.homography_error(tmp_path / "h", quick=True)
    assert _header(res["csv"]) == ["lens", "fit", "depth_m", "metric", "value"]
    rows = _csv(res["csv"])
    err = {
        (r["lens"], r["fit"], float(r["depth_m"])): float(r["value"])
        for r in rows
        if r["metric"] == "rms_px"
    }
    for lens in ("narrow", "wide"):
        # at infinity Eq. 4 is the rotation's homography; near, a rotation-only model is off
        assert err[(lens, "rotation only", float("inf"))] == pytest.approx(0, abs=1e-9)
        near = min(z for (ln, f, z) in err if ln == lens)
        assert err[(lens, "rotation only", near)] > 0.1
        assert err[(lens, "each", near)] <= err[(lens, "rotation only", near)] + 1e-9
    assert res["figure"].is_file()


def test_psf_depth_quick(tmp_path):
    res = analyses.psf_depth(tmp_path / "p", quick=True, depths=(0.3, 1.0, float("inf")))
    assert _header(res["csv"]) == ["lens", "pixel_x", "pixel_y", "depth_m", "metric", "value"]
    rows = _csv(res["csv"])
    shift = {
        (r["lens"], r["pixel_x"], float(r["depth_m"])): float(r["value"])
        for r in rows
        if r["metric"] == "centroid_shift_px"
    }
    for (_lens, _x, z), v in shift.items():
        if np.isinf(z):
            assert v == pytest.approx(0, abs=1e-9)
    assert max(shift.values()) > 0.1  # near PSFs move: the blur depends on depth
    assert _header(res["csv_deblur"]) == ["model", "model_depth_m", "region", "metric", "value"]
    drows = _csv(res["csv_deblur"])
    assert {r["model"] for r in drows} >= {"true depth"}
    assert res["figure"].is_file() and res["figure_deblur"].is_file()


def test_prior_effect_quick(tmp_path):
    res = analyses.prior_effect(tmp_path / "s3", quick=True)
    assert _header(res["csv"]) == ["scene", "variant", "lens", "metric", "value"]
    rows = _csv(res["csv"])
    assert {r["variant"] for r in rows} == {"dl-bmd", "dl-bmd-noprior"}
    assert {r["metric"] for r in rows} >= {"psnr", "mdf_l1", "centroid_px", "drift_px"}
    assert all(float(r["value"]) >= 0 for r in rows if r["metric"] == "mdf_l1")
    assert res["figure"].is_file()


def test_mdf_errors_of_the_truth_are_zero(capture):
    t = capture.truth
    e = analyses.mdf_errors(t, t.poses, {"narrow": t.mdf_narrow, "wide": t.mdf_wide}, capture.rig)
    assert all(v == pytest.approx(0, abs=1e-9) for v in e.values())


# ----------------------------------------------------------------------- CLI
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
    assert "bench table-s1: wrote" in err
    meta = json.loads((out / "run.json").read_text())
    assert meta["size"] == [128, 96] and meta["configs"] == ["narrow-narrow", "unconstrained"]


def test_cli_quiet_prints_nothing(tmp_path, parser, capsys):
    args = parser.parse_args(["bench", "homography", "-o", str(tmp_path / "h"), "--quick", "-q"])
    assert args.func(args) == 0
    assert capsys.readouterr().err == ""


def test_cli_refuses_a_non_empty_output(tmp_path, parser):
    from dualdeblur.cli import CLIError

    full = tmp_path / "full"
    full.mkdir()
    (full / "x").write_text("keep")
    for cmd in (
        "table-s1",
        "ablation",
        "cor",
        "noise",
        "depth-noise",
        "homography",
        "psf",
        "prior",
    ):
        args = parser.parse_args(["bench", cmd, "-o", str(full), "--quick"])
        with pytest.raises(CLIError, match="already exists and is not empty"):
            args.func(args)
    assert (full / "x").read_text() == "keep"


def test_cli_bad_arguments(tmp_path, parser, capsys):
    from dualdeblur.cli import CLIError

    for argv, msg in [
        (["bench", "table-s1", "-o", "x", "--size", "big"], "size must be WIDTHxHEIGHT"),
        (["bench", "cor", "-o", "x", "--scenes", "moon"], "unknown scene 'moon'"),
        (["bench", "table-s1", "-o", "x", "--methods", "xu"], "unknown method 'xu'"),
        (["bench", "table-s1", "-o", "x", "--configs", "tele"], "unknown configuration 'tele'"),
        (["bench", "nope", "-o", "x"], "invalid choice"),
        (["bench", "psf"], "required: -o"),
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
    assert not (tmp_path / "p").exists()


def test_parse_size():
    assert parse_size("192x128") == (192, 128)
    assert parse_size("96X64") == (96, 64)
    with pytest.raises(argparse.ArgumentTypeError, match="positive"):
        parse_size("0x5")


def test_cli_has_every_experiment(parser):
    for cmd in (
        "table-s1",
        "ablation",
        "cor",
        "noise",
        "depth-noise",
        "homography",
        "psf",
        "prior",
    ):
        args = parser.parse_args(["bench", cmd, "-o", "x"])
        assert callable(args.func) and args.command == "bench"
        assert args.quick is False and args.size is None


def test_written_whole_or_not_at_all(tmp_path, monkeypatch):
    def boom(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(tables, "_crops_figure", boom)
    with pytest.raises(RuntimeError, match="disk full"):
        tables.table_s1(tmp_path / "t", quick=True, methods=("blurred",), configs=("wide-wide",))
    assert list(tmp_path.iterdir()) == []
    assert Path(tmp_path).is_dir()
