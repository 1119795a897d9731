"""Tests of dualdeblur.bench.fig_s2d_depth_noise (Fig. S2(d), quick mode)."""

import csv

import numpy as np
import pytest

from dualdeblur.bench import depth_noise, noisy_depth


def test_depth_noise_quick(tmp_path):
    res = depth_noise(tmp_path / "d", quick=True)
    with open(res["csv"], newline="") as fh:
        header = next(csv.reader(fh))
    assert header == ["scene", "level_pct", "trial", "lens", "metric", "value"]
    rows = list(csv.DictReader(open(res["csv"], newline="")))
    assert {r["metric"] for r in rows} == {
        "psnr",
        "depth_rmse",
        "bad_pixel_ratio",
        "disparity_rmse_px",
    }
    value = {(float(r["level_pct"]), r["lens"], r["metric"]): float(r["value"]) for r in rows}
    assert value[(0.0, "narrow", "disparity_rmse_px")] == 0.0
    assert value[(0.0, "narrow", "bad_pixel_ratio")] == 0.0
    assert value[(40.0, "narrow", "disparity_rmse_px")] > 0.5
    for lens in ("narrow", "wide"):
        # a noisy depth deblurs worse than the true one (at the mean-pose output a depth
        # error changes the PSF's shape, not its centre: the loss is a few tenths of a dB)
        assert value[(0.0, lens, "psnr")] > value[(40.0, lens, "psnr")] + 0.25
    assert res["figure"].read_bytes()[:4] == b"\x89PNG"


def test_depth_noise_refuses_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="trials must be an integer >= 1"):
        depth_noise(tmp_path / "d", quick=True, trials=0)
    with pytest.raises(ValueError, match=r"levels must lie in \[0, 10\]"):
        depth_noise(tmp_path / "d", quick=True, levels=(-0.1,))
    assert not (tmp_path / "d").exists()


def test_noisy_depth_statistics():
    z = np.full((200, 300), 2.0)
    zn = noisy_depth(z, 0.1, np.random.default_rng(0))
    assert zn.dtype == np.float32
    q = 1 / zn
    assert q.mean() == pytest.approx(0.5, rel=0.01)
    assert q.std() == pytest.approx(0.05, rel=0.05)
    # no noise: the depth itself; huge noise: clipped at the depth step's far bound
    np.testing.assert_array_equal(noisy_depth(z, 0.0, np.random.default_rng(0)), 2.0)
    assert noisy_depth(z, 50.0, np.random.default_rng(0)).max() == pytest.approx(100.0)
