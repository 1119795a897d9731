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
    value = {
        (r["lens"], r["pixel_x"], float(r["depth_m"]), r["metric"]): float(r["value"])
        for r in rows
    }
    points = {(lens, x) for lens, x, _, _ in value}
    assert len(points) == 4  # two pixels per lens
    for lens, x in points:
        spread = {z: value[(lens, x, z, "spread_px")] for z in (0.3, 1.0, np.inf)}
        shift = {z: value[(lens, x, z, "centroid_shift_px")] for z in (0.3, 1.0, np.inf)}
        # the nearer the scene, the longer the blur (the COR's translation) ...
        assert spread[0.3] > spread[1.0] > spread[np.inf] > 0.3
        assert spread[0.3] > 1.4 * spread[np.inf]
        # ... about a centre that stays put: the sharp views are at the lens's mean
        # pose, so depth moves the PSF's centroid only to second order
        assert shift[np.inf] == pytest.approx(0, abs=1e-9)
        assert shift[0.3] < 0.05 * spread[0.3]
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
