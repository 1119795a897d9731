"""Tests of dualdeblur.bench.fig_s2a_homography (Fig. S2(a), quick mode)."""

import csv

import pytest

from dualdeblur.bench import homography_error
from dualdeblur.bench.fig_s2a_homography import lens_label
from dualdeblur.synth import make_rig


def test_homography_error_quick(tmp_path):
    res = homography_error(tmp_path / "h", quick=True)
    with open(res["csv"], newline="") as fh:
        header = next(csv.reader(fh))
    assert header == ["lens", "fit", "depth_m", "metric", "value"]
    rows = list(csv.DictReader(open(res["csv"], newline="")))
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
    assert res["figure"].read_bytes()[:4] == b"\x89PNG"


def test_homography_fitted_at_one_depth_is_off_at_others(tmp_path):
    res = homography_error(tmp_path / "h", quick=True, depths=(0.5, 2.0), fit_depths=(0.5,))
    err = {(r[0], r[1], r[2]): r[4] for r in res["rows"] if r[3] == "rms_px"}
    for lens in ("narrow", "wide"):
        # fitted at 0.5 m it is the best homography there, and four times the depth away
        # it is off by more than four times that
        assert err[(lens, "0.5", 0.5)] == err[(lens, "each", 0.5)]
        assert err[(lens, "0.5", 2.0)] > 4 * err[(lens, "0.5", 0.5)]
        # the rotation's own homography misses the COR's parallax, which goes as 1 / depth
        ratio = err[(lens, "rotation only", 0.5)] / err[(lens, "rotation only", 2.0)]
        assert ratio == pytest.approx(4.0, rel=0.05)


def test_homography_error_refuses_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="unknown configuration 'tele'"):
        homography_error(tmp_path / "h", config="tele")
    with pytest.raises(ValueError, match="depths must lie in"):
        homography_error(tmp_path / "h", quick=True, depths=(0.0,))
    assert not (tmp_path / "h").exists()


def test_lens_label():
    rig = make_rig("narrow-wide", (192, 128))
    assert lens_label(rig, "narrow") == (
        f"{rig.narrow.focal_mm35:.0f} mm, f = {rig.narrow.focal_px:.0f} px"
    )
