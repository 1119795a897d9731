"""Tests of dualdeblur.bench.fig_s3_prior (Fig. S3, quick mode) and its MDF errors."""

import csv

import pytest

from dualdeblur.bench import make_capture, mdf_errors, prior_effect
from dualdeblur.bench.spec import QUICK_SIZE
from dualdeblur.data import load_scene


@pytest.fixture(scope="module")
def capture():
    return make_capture(load_scene("layers-coffee"), config="narrow-wide", seed=3, size=QUICK_SIZE)


def test_prior_effect_quick(tmp_path):
    res = prior_effect(tmp_path / "s3", quick=True)
    with open(res["csv"], newline="") as fh:
        assert next(csv.reader(fh)) == ["scene", "variant", "lens", "metric", "value"]
    rows = list(csv.DictReader(open(res["csv"], newline="")))
    assert {r["variant"] for r in rows} == {"dl-bmd", "dl-bmd-noprior"}
    assert {r["metric"] for r in rows} >= {"psnr", "mdf_l1", "centroid_px", "drift_px"}
    v = {(r["variant"], r["lens"], r["metric"]): float(r["value"]) for r in rows}
    for variant in ("dl-bmd", "dl-bmd-noprior"):
        for lens in ("narrow", "wide"):
            assert 0 < v[(variant, lens, "mdf_l1")] <= 2.0
    # the DL prior keeps the two lenses' MDFs together: less relative drift without it
    assert v[("dl-bmd", "pair", "drift_px")] < v[("dl-bmd-noprior", "pair", "drift_px")]
    assert res["figure"].read_bytes()[:4] == b"\x89PNG"


def test_mdf_errors_of_the_truth_are_zero(capture):
    t = capture.truth
    e = mdf_errors(t, t.poses, {"narrow": t.mdf_narrow, "wide": t.mdf_wide}, capture.rig)
    assert set(e) == {
        ("narrow", "mdf_l1"),
        ("narrow", "centroid_px"),
        ("wide", "mdf_l1"),
        ("wide", "centroid_px"),
        ("pair", "drift_px"),
    }
    assert all(v == pytest.approx(0, abs=1e-9) for v in e.values())


def test_mdf_errors_of_a_shifted_mdf(capture):
    t, rig = capture.truth, capture.rig
    mdf = {"narrow": t.mdf_narrow, "wide": t.mdf_wide}
    pan = 3.0 / rig.max_focal_px  # 3 px of pan at the longer focal length
    e = mdf_errors(t, t.poses + [pan, 0.0, 0.0], mdf, rig)
    # both lenses moved together: each centroid 3 px off, no relative drift
    assert e[("narrow", "centroid_px")] == pytest.approx(3.0)
    assert e[("wide", "centroid_px")] == pytest.approx(3.0)
    assert e[("pair", "drift_px")] == pytest.approx(0, abs=1e-9)
    assert e[("narrow", "mdf_l1")] > 1.0  # the lattice cells no longer overlap much
