"""Tests of dualdeblur.bench.fig_s1_psf_depth (Fig. S1, quick mode)."""

import csv
import json

import numpy as np
import pytest

from dualdeblur.bench import psf_depth


def test_psf_depth_quick(tmp_path):
    res = psf_depth(tmp_path / "p", quick=True, depths=(0.3, 1.0, float("inf")))
    with open(res["csv"], newline="") as fh:
        header = next(csv.reader(fh))
    assert header == ["lens", "pixel_x", "pixel_y", "depth_m", "metric", "value"]
    rows = list(csv.DictReader(open(res["csv"], newline="")))
    shift = {
        (r["lens"], r["pixel_x"], float(r["depth_m"])): float(r["value"])
        for r in rows
        if r["metric"] == "centroid_shift_px"
    }
    points = {(lens, x) for lens, x, _ in shift}
    assert len(points) == 4  # two pixels per lens
    for lens, x in points:
        # shifts to the PSF at infinity: the nearer the scene, the farther the PSF moves
        assert shift[(lens, x, np.inf)] == pytest.approx(0, abs=1e-9)
        assert shift[(lens, x, 0.3)] > shift[(lens, x, 1.0)] > 0.01
    assert max(shift.values()) > 0.1
    with open(res["csv_deblur"], newline="") as fh:
        assert next(csv.reader(fh)) == ["model", "model_depth_m", "region", "metric", "value"]
    drows = list(csv.DictReader(open(res["csv_deblur"], newline="")))
    whole = {r["model"]: float(r["value"]) for r in drows if r["region"] == "all"}
    assert set(whole) == {"true depth", "constant (near)", "constant (middle)", "constant (far)"}
    # the true depth deblurs the whole image better than any one constant depth
    for model, v in whole.items():
        if model != "true depth":
            assert whole["true depth"] > v + 0.3
    assert res["figure"].read_bytes()[:4] == b"\x89PNG"
    assert res["figure_deblur"].read_bytes()[:4] == b"\x89PNG"
    meta = json.loads((tmp_path / "p" / "run.json").read_text())
    assert meta["command"] == "psf" and meta["scene"] == "layers-coffee"
    assert "scenes" not in meta and meta["depths_m"][:2] == [0.3, 1.0]


def test_psf_depth_refuses_bad_depths(tmp_path):
    with pytest.raises(ValueError, match="depths must lie in"):
        psf_depth(tmp_path / "p", quick=True, depths=(-1.0,))
    assert not (tmp_path / "p").exists()
