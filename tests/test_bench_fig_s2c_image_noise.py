"""Tests of dualdeblur.bench.fig_s2c_image_noise (Fig. S2(c), quick mode)."""

import csv

import pytest

from dualdeblur.bench import harness, image_noise


def test_image_noise_quick(tmp_path):
    res = image_noise(tmp_path / "n", quick=True, methods=("blurred", "dl-bmd"))
    with open(res["csv"], newline="") as fh:
        header = next(csv.reader(fh))
        rows = list(csv.DictReader(open(res["csv"], newline="")))
    assert header == ["scene", "sigma_255", "method", "lens", "metric", "value"]
    assert {r["method"] for r in rows} == {"blurred", "dl-bmd"}
    for lens in ("narrow", "wide"):
        p = {
            float(r["sigma_255"]): float(r["value"])
            for r in rows
            if r["method"] == "blurred" and r["lens"] == lens and r["metric"] == "psnr"
        }
        # noise of 5 grey levels costs the blurred input PSNR
        assert set(p) == {0.0, 5.0} and p[0.0] > p[5.0] + 0.2
    assert res["figure"].read_bytes()[:4] == b"\x89PNG"


def test_image_noise_records_the_added_noise_in_the_truth(tmp_path, monkeypatch):
    # the oracle's prior weight follows truth.info["noise_sigma_255"]
    seen = []
    original = harness.METHODS["blurred"]

    def recording(capture, settings):
        seen.append(capture.truth.info["noise_sigma_255"])
        return original(capture, settings)

    monkeypatch.setitem(harness.METHODS, "blurred", recording)
    image_noise(tmp_path / "n", quick=True, methods=("blurred",), sigmas=(0.0, 3.0))
    assert seen == [0.0, 3.0]


def test_image_noise_refuses_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="sigmas must lie in"):
        image_noise(tmp_path / "n", quick=True, sigmas=(-1,))
    with pytest.raises(ValueError, match="unknown method 'xu'"):
        image_noise(tmp_path / "n", quick=True, methods=("xu",))
    assert not (tmp_path / "n").exists()
