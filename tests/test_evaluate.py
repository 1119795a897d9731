import json

import numpy as np
import pytest

from dualdeblur.camera import LENSES
from dualdeblur.colour import grey
from dualdeblur.evaluate import (
    ALIGNED_LINES,
    blurred_pair_figures,
    evaluate,
    field_split,
    reblur_residual,
)
from dualdeblur.io import read_image
from dualdeblur.metrics import depth_rmse
from dualdeblur.pipeline import Result
from dualdeblur.results import read_result, write_result
from dualdeblur.solve.depth import estimate_depth
from dualdeblur.synth import read_capture, simulate, write_capture


@pytest.fixture(scope="module")
def capture(tmp_path_factory):
    """A small simulated capture (two depth layers, 92x62, 4 px blur)."""
    rng = np.random.default_rng(0)
    image = rng.random((124, 184, 3)).astype(np.float32)
    depth = np.full((124, 184), 1.5, np.float32)
    depth[30:90, 50:130] = 0.8
    cap = simulate(image, depth, blur_px=4, rng=0, size=(92, 62))
    path = tmp_path_factory.mktemp("eval") / "cap"
    write_capture(cap, path)
    return path


def _truth_result(capture, path, *, measured=True) -> None:
    """Write the truth of ``capture`` as if it were a deblurring result."""
    t = read_capture(capture).truth
    shape = t.wide.shape[:2]
    write_result(
        Result(
            narrow=t.narrow,
            wide=t.wide,
            depth_narrow=t.depth_narrow,
            depth_wide=t.depth_wide,
            depth_wide_measured=np.full(shape, measured),
            poses=t.poses,
            mdf_narrow=t.mdf_narrow,
            mdf_wide=t.mdf_wide,
            cor=np.asarray(t.cor, float),
        ),
        path,
        bit_depth=16,
    )


def test_the_truth_scores_as_perfect(capture, tmp_path):
    """A result that is the truth: no image error, no depth error, no COR error."""
    _truth_result(capture, tmp_path / "res")
    fig = evaluate(tmp_path / "res", capture / "truth")
    for k in LENSES:
        assert fig[k]["psnr"] == np.inf and fig[k]["ssim"] == pytest.approx(1.0)
        assert fig[k]["depth_rmse_m"] == 0.0
        for key, _ in ALIGNED_LINES:
            assert fig[k][key] >= fig[k]["psnr_blurred"]
    assert fig["cor_error_m"] == 0.0
    # its reblur residual is the truth's own floor, to the bit
    assert fig["reblur_rms_255"] == fig["reblur_rms_truth_255"]
    for k in LENSES:
        assert fig[k]["reblur_rms_255"] == fig[k]["reblur_rms_truth_255"]
    # all of the wide view measured: no extrapolated part to score
    assert fig["wide"]["depth_rmse_in_field_m"] == 0.0
    assert "depth_rmse_extrapolated_m" not in fig["wide"]
    meta = json.loads((capture / "truth" / "truth.json").read_text())
    assert fig["noise_sigma_255"] == meta["noise_sigma_255"] == 1.0
    assert fig["depth_trusted"] is True


def test_the_blurred_input_scores_as_in_truth_json(capture, tmp_path):
    _truth_result(capture, tmp_path / "res")
    fig = evaluate(tmp_path / "res", capture / "truth", border=0)
    meta = json.loads((capture / "truth" / "truth.json").read_text())
    for k in LENSES:  # the simulator's PSNR of the blurred views, without a border
        assert fig[k]["psnr_blurred"] == pytest.approx(meta[f"psnr_blurred_{k}"], abs=0.02)


def test_blurred_pair_figures_are_the_depth_step_on_each_pair(capture, tmp_path):
    _truth_result(capture, tmp_path / "res")
    res = read_result(tmp_path / "res")
    fig = blurred_pair_figures(res, capture, capture / "truth", border=8)
    rig = read_capture(capture).rig
    masks = np.load(capture / "truth" / "masks.npz")
    for pair_dir, key in ((capture, "blurred_pair"), (capture / "truth", "truth_pair")):
        est = estimate_depth(
            grey(read_image(pair_dir / "narrow.png")), grey(read_image(pair_dir / "wide.png")), rig
        )
        for k, z in (("narrow", est.narrow), ("wide", est.wide)):
            zt = np.load(capture / "truth" / f"depth_{k}.npy")
            seen = ~masks[f"disoccluded_{k}"]
            expected = depth_rmse(z, zt, mask=seen, border=8)
            assert fig[k][f"depth_rmse_{key}_m"] == expected
    assert "depth_rmse_in_field_m_blurred_pair" in fig["wide"]
    lo, hi = sorted(fig[k]["reblur_rms_255"] for k in LENSES)
    assert lo <= fig["reblur_rms_255"] <= hi


def test_field_split_scores_each_part():
    zt = np.ones((6, 8))
    z = zt.copy()
    z[:, :4] += 0.5  # error 0.5 m inside the field, none outside
    measured = np.zeros((6, 8), bool)
    measured[:, :4] = True
    out = field_split(z, zt, measured, border=0)
    assert out == {"depth_rmse_in_field_m": 0.5, "depth_rmse_extrapolated_m": 0.0}
    # an RGB mask counts by its first channel; a part with nothing seen is left out
    seen = measured.copy()
    out = field_split(z, zt, np.repeat(measured[..., None], 3, axis=2), seen=seen, border=0)
    assert out == {"depth_rmse_in_field_m": 0.5}


def test_reblur_residual_of_no_motion_is_the_image_difference(small_rig):
    rng = np.random.default_rng(3)
    sharp = {k: rng.random((48, 64, 3)).astype(np.float32) for k in LENSES}
    depth = {k: np.full((48, 64), 2.0, np.float32) for k in LENSES}
    poses, mdf = np.zeros((1, 3)), {k: np.ones(1) for k in LENSES}
    out = reblur_residual(small_rig, small_rig.cor, sharp, depth, poses, mdf, sharp, border=2)
    assert out == {"narrow": 0.0, "wide": 0.0, "both": 0.0}
    blurred = {"narrow": sharp["narrow"] + 0.1, "wide": sharp["wide"]}
    out = reblur_residual(small_rig, small_rig.cor, sharp, depth, poses, mdf, blurred, border=2)
    assert out["narrow"] == pytest.approx(25.5, rel=1e-5) and out["wide"] == 0.0
    assert out["both"] == pytest.approx(25.5 / np.sqrt(2), rel=1e-5)


def test_evaluate_refuses_a_folder_without_truth(capture, tmp_path):
    with pytest.raises(ValueError, match=r"cap: not a truth folder \(no truth.json\)"):
        evaluate(tmp_path, capture)


def test_evaluate_refuses_a_result_of_another_size(capture, tmp_path):
    t = read_capture(capture).truth
    small = {k: getattr(t, k)[:40, :60] for k in LENSES}
    write_result(
        Result(
            narrow=small["narrow"],
            wide=small["wide"],
            depth_narrow=np.ones((40, 60), np.float32),
            depth_wide=np.ones((40, 60), np.float32),
            depth_wide_measured=np.ones((40, 60), bool),
            poses=t.poses,
            mdf_narrow=t.mdf_narrow,
            mdf_wide=t.mdf_wide,
            cor=np.zeros(3),
        ),
        tmp_path / "res",
    )
    with pytest.raises(ValueError, match=r"res/narrow.png is 60x40 but the truth is 92x62"):
        evaluate(tmp_path / "res", capture / "truth")


def test_evaluate_refuses_a_missing_result(capture, tmp_path):
    with pytest.raises(FileNotFoundError, match=r"nowhere: no such result folder"):
        evaluate(tmp_path / "nowhere", capture / "truth")


def test_cor_error_is_the_distance_to_the_true_cor(capture, tmp_path):
    _truth_result(capture, tmp_path / "res")
    doc = json.loads((tmp_path / "res" / "result.json").read_text())
    doc["cor"] = [0.0, 0.0, 0.0]  # the COR of the capture's rig file
    (tmp_path / "res" / "result.json").write_text(json.dumps(doc))
    fig = evaluate(tmp_path / "res", capture / "truth")
    true_cor = json.loads((capture / "truth" / "truth.json").read_text())["cor"]
    assert fig["cor_error_m"] == pytest.approx(np.linalg.norm(true_cor), abs=1e-12)
    assert fig["cor_error_m"] == pytest.approx(np.hypot(0.10, 0.20))
