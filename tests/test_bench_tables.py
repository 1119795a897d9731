"""Tests of dualdeblur.bench.tables: Table S1 and the ablation (quick mode, cheap methods)."""

import csv
import json
from pathlib import Path

import pytest

from dualdeblur.bench import METHODS, ablation, ablation_steps, table_s1, tables
from dualdeblur.pipeline import (
    DL_BMD,
    NO_PRIOR,
    PLAIN_PRIOR,
    WITH_COR,
    CorStep,
    MdfStep,
    Steps,
    no_prior,
    plain_prior,
)


def _csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _header(path):
    with open(path, newline="") as fh:
        return next(csv.reader(fh))


def test_table_s1_quick_writes_its_files(tmp_path):
    lines = []
    methods = ("blurred", "l0-uniform")
    res = table_s1(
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
    # the markdown shows those means (blurred narrow PSNR / IFC / VIF of the N-W block)
    m = res["means"]
    triple = " / ".join(
        f"{m[('blurred', 'narrow-wide', 'narrow', k)]:.2f}" for k in ("psnr", "ifc", "vif")
    )
    assert f"| blurred | {triple} |" in md
    assert (out / "table_s1_crops.png").read_bytes()[:4] == b"\x89PNG"
    meta = json.loads((out / "run.json").read_text())
    assert meta["methods"] == list(methods) and meta["configs"] == ["narrow-wide", "unconstrained"]
    assert meta["size"] == [128, 96] and meta["quick"] is True


def test_table_s1_same_seed_same_csv(tmp_path):
    kw = {"quick": True, "methods": ("blurred",), "configs": ("wide-wide",)}
    kw["unconstrained"] = False
    table_s1(tmp_path / "a", seeds=(1,), **kw)
    table_s1(tmp_path / "b", seeds=(1,), **kw)
    table_s1(tmp_path / "c", seeds=(2,), **kw)
    a, b, c = ((tmp_path / d / "table_s1.csv").read_text() for d in "abc")
    assert a == b
    assert a != c


def test_table_s1_refuses_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="unknown scene 'moon'"):
        table_s1(tmp_path / "x", scenes=("moon",), quick=True)
    with pytest.raises(ValueError, match="unknown configuration 'tele'"):
        table_s1(tmp_path / "x", configs=("tele",), quick=True)
    with pytest.raises(ValueError, match="unknown method 'xu'"):
        table_s1(tmp_path / "x", methods=("xu",), quick=True)
    with pytest.raises(ValueError, match="seeds must be non-negative"):
        table_s1(tmp_path / "x", seeds=(-1,), quick=True)
    with pytest.raises(ValueError, match="too small"):
        table_s1(tmp_path / "x", size=(50, 40))
    with pytest.raises(ValueError, match="nothing to run"):
        table_s1(tmp_path / "x", configs=(), unconstrained=False, quick=True)
    full = tmp_path / "full"
    full.mkdir()
    (full / "keep.txt").write_text("mine")
    with pytest.raises(FileExistsError, match="not empty"):
        table_s1(full, quick=True, methods=("blurred",))
    assert (full / "keep.txt").read_text() == "mine"
    assert not (tmp_path / "x").exists()


def test_ablation_steps_are_the_papers_variants():
    window = ablation_steps()
    assert list(window) == list(tables.ABLATION_VARIANTS)
    assert window["blurred"] is None and window["oracle"] is None
    assert window["no-prior-no-cor"] == NO_PRIOR
    assert window["no-prior-cor"] == Steps(cor=CorStep(), mdf=MdfStep(prior=no_prior))
    assert window["prior-no-cor"] == DL_BMD
    assert window["prior-cor"] == WITH_COR
    plain = ablation_steps("plain")
    assert plain["prior-no-cor"] == PLAIN_PRIOR
    assert plain["prior-cor"] == Steps(cor=CorStep(), mdf=MdfStep(prior=plain_prior))
    assert plain["no-prior-cor"] == window["no-prior-cor"]  # no prior stays no prior
    with pytest.raises(ValueError, match="prior must be 'window' or 'plain'"):
        ablation_steps("none")


def test_ablation_quick_writes_its_files(tmp_path, monkeypatch):
    calls = []
    real = tables.pipeline_method

    def spy(name, *, steps):
        calls.append((name, steps))
        return real(name, steps=steps)

    monkeypatch.setattr(tables, "pipeline_method", spy)
    monkeypatch.setitem(tables.METHODS, "oracle", METHODS["blurred"])  # tested elsewhere; slow
    res = ablation(tmp_path / "ab", quick=True, prior="plain")
    out = tmp_path / "ab"
    assert sorted(p.name for p in out.iterdir()) == ["ablation.csv", "ablation.md", "run.json"]
    assert _header(out / "ablation.csv") == list(tables.CSV_COLUMNS)
    rows = _csv(out / "ablation.csv")
    assert {r["method"] for r in rows} == set(tables.ABLATION_VARIANTS)
    assert {r["config"] for r in rows} == {"unconstrained"}
    plain = ablation_steps("plain")
    assert dict(calls) == {k: v for k, v in plain.items() if v is not None}
    # the COR variants report their COR error; the start is the optical centre
    means = res["means"]
    start = means[("prior-cor", "unconstrained", "rig", "cor_start_error_m")]
    assert means[("prior-no-cor", "unconstrained", "rig", "cor_error_m")] == pytest.approx(start)
    md = (out / "ablation.md").read_text()
    assert "W/o prior, W/o COR" in md and "| Depth (narrow view) |" in md
    assert "| Pose-aligned PSNR narrow |" in md and "| COR error (m) |" in md
    assert "`MdfStep(prior=plain_prior)`" in md
    assert "22.39" in md  # the thesis' numbers for reference
    meta = json.loads((out / "run.json").read_text())
    assert meta["prior"] == "plain" and meta["variants"]["blurred"] is None
    assert meta["variants"]["prior-cor"] == {
        "depth": "depth_step",
        "cor": "CorStep(max_pixels=60000, max_nfev=10, from_scale=3)",
        "mdf": "MdfStep(prior=plain_prior)",
        "latent": "latent_step",
    }
    with pytest.raises(ValueError, match="prior must be 'window' or 'plain'"):
        ablation(tmp_path / "ab2", quick=True, prior="none")
    assert not (tmp_path / "ab2").exists()


def test_written_whole_or_not_at_all(tmp_path, monkeypatch):
    def boom(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(tables, "_crops_figure", boom)
    with pytest.raises(RuntimeError, match="disk full"):
        table_s1(tmp_path / "t", quick=True, methods=("blurred",), configs=("wide-wide",))
    assert list(tmp_path.iterdir()) == []
    assert Path(tmp_path).is_dir()
