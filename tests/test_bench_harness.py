"""Tests of dualdeblur.bench.spec and dualdeblur.bench.harness (quick settings, tiny images)."""

from dataclasses import replace
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from dualdeblur.bench import (
    BORDER,
    METHODS,
    QUICK_SIZE,
    TABLE_METHODS,
    Estimate,
    bench_settings,
    harness,
    make_capture,
    pipeline_method,
    run_methods,
    score,
)
from dualdeblur.bench.harness import (
    ORACLE_NOISE_FLOOR,
    check_methods,
    describe_steps,
    l0_kernel_size,
    nonblind_deblur,
    oracle_weight,
    pose_aligned_psnr,
)
from dualdeblur.bench.spec import (
    DEFAULT_SIZE,
    GRID_MARGIN,
    ORACLE_MAX_ITER,
    QUICK_NONBLIND_MAX_ITER,
    Experiment,
    blur_for_size,
    check_names,
    check_seed,
    check_seeds,
    check_size,
    default_size,
    figure_outputs,
    floats,
)
from dualdeblur.data import load_scene
from dualdeblur.metrics import psnr
from dualdeblur.pipeline import DL_BMD, HOMOGRAPHY, NO_PRIOR, CorStep, Settings, Steps
from dualdeblur.solve.natural import HL_WEIGHT

CHEAP = ("blurred", "oracle")
LENSES = ("narrow", "wide")


@pytest.fixture(scope="module")
def scene():
    return load_scene("layers-coffee")


@pytest.fixture(scope="module")
def capture(scene):
    return make_capture(scene, config="narrow-wide", seed=3, size=QUICK_SIZE)


@pytest.fixture(scope="module")
def cheap(capture):
    return run_methods(capture, CHEAP, settings=bench_settings(5.0, quick=True))


# ----------------------------------------------------------------------- spec
def test_bench_settings_scale_the_grid_to_the_blur():
    full = bench_settings(10.0, seed=4)
    assert full == Settings(max_blur_px=GRID_MARGIN * 10.0, seed=4)
    quick = bench_settings(10.0, quick=True)
    assert (quick.n_scales, quick.iterations, quick.rgb_iterations) == (2, 1, 1)
    assert quick.scale_factor == 0.5 and quick.latent_max_iter == 5
    assert quick.max_blur_px == pytest.approx(15.0)
    assert bench_settings(0.5).max_blur_px == 2.0  # never below 2 px


def test_blur_follows_the_view_width():
    assert blur_for_size((370, 250)) == pytest.approx(15.0)
    assert blur_for_size((185, 90)) == pytest.approx(7.5)


def test_bad_spec_arguments():
    with pytest.raises(ValueError, match="too small"):
        check_size((64, 48))
    with pytest.raises(ValueError, match=r"\(width, height\)"):
        check_size("big")
    with pytest.raises(ValueError, match="seed must be a non-negative integer"):
        check_seed(-1)
    with pytest.raises(ValueError, match="at least one value"):
        floats([], "sigmas")
    with pytest.raises(ValueError, match=r"sigmas must lie in \[0, 5\]"):
        floats([1.0, float("nan")], "sigmas", 0, 5)
    with pytest.raises(ValueError, match="unknown configuration 'tele'"):
        Experiment.of(None, "tele", 0, None, True)
    with pytest.raises(ValueError, match="unknown scene 'moon'"):
        Experiment.of(("moon",), "narrow-wide", 0, None, True)


def test_check_names_takes_one_or_many_known_names():
    assert check_names("b", ("a", "b"), "letter") == ("b",)
    assert check_names(["b", "a"], ("a", "b"), "letter") == ("b", "a")
    with pytest.raises(ValueError, match=r"no letter given; choose from a, b"):
        check_names([], ("a", "b"), "letter")
    with pytest.raises(ValueError, match=r"unknown letter 'c'; expected one of a, b"):
        check_names(["a", "c"], ("a", "b"), "letter")
    assert check_methods("oracle") == ("oracle",)
    with pytest.raises(ValueError, match="unknown method 'xu'; expected one of blurred, oracle"):
        check_methods(["dl-bmd", "xu"])


def test_seeds_sizes_and_figure_outputs(tmp_path):
    assert check_seeds(3) == (3,) and check_seeds([0, np.int64(2)]) == (0, 2)
    with pytest.raises(ValueError, match="seeds must be non-negative integers, got True"):
        check_seeds([0, True])
    assert default_size(None, quick=True) == QUICK_SIZE
    assert default_size(None, quick=False) == DEFAULT_SIZE
    assert default_size([100, 90], quick=True) == (100, 90)
    out = figure_outputs(tmp_path / "f", "depth_noise", [(1, 2)])
    assert out == {
        "csv": tmp_path / "f" / "depth_noise.csv",
        "figure": tmp_path / "f" / "depth_noise.png",
        "rows": [(1, 2)],
    }


def test_experiment_defaults_and_capture():
    exp = Experiment.of(None, "wide-wide", 2, None, True)
    assert exp.scenes == ("motorcycle",) and exp.size == QUICK_SIZE
    assert exp.nonblind_max_iter == QUICK_NONBLIND_MAX_ITER
    assert exp.settings() == bench_settings(blur_for_size(QUICK_SIZE), quick=True, seed=2)
    assert exp.record() == {
        "scenes": ("motorcycle",),
        "config": "wide-wide",
        "seed": 2,
        "size": QUICK_SIZE,
        "quick": True,
    }
    full = Experiment.of(("layers-coffee",), "narrow-wide", 0, (96, 96), False)
    assert full.nonblind_max_iter == ORACLE_MAX_ITER
    assert full.blur_px == pytest.approx(15.0 * 96 / 370)
    cap = exp.capture("motorcycle", noise=0.0)
    same = make_capture(
        load_scene("motorcycle"), config="wide-wide", seed=2, size=QUICK_SIZE, noise=0.0
    )
    np.testing.assert_array_equal(cap.narrow, same.narrow)
    assert cap.narrow.shape == (QUICK_SIZE[1], QUICK_SIZE[0], 3)


def test_a_scene_too_small_for_the_view_is_enlarged_on_request():
    scene = load_scene("motorcycle")
    small = replace(
        scene,
        image=cv2.resize(scene.image, (60, 40), interpolation=cv2.INTER_AREA),
        depth=cv2.resize(scene.depth, (60, 40), interpolation=cv2.INTER_NEAREST),
        valid=np.ones((40, 60), bool),
    )
    with pytest.raises(ValueError, match="would upsample the source"):
        make_capture(small, size=(64, 48), blur_px=3.0)
    cap = make_capture(small, size=(64, 48), blur_px=3.0, enlarge=True)
    assert cap.narrow.shape == (48, 64, 3) and cap.truth.depth_narrow.shape == (48, 64)
    # the smallest whole factor that fits: the same capture as from the scene enlarged by hand
    for factor in range(2, 9):
        f = dict(fx=factor, fy=factor)
        image = cv2.resize(small.image, None, **f, interpolation=cv2.INTER_CUBIC)
        depth = cv2.resize(small.depth, None, **f, interpolation=cv2.INTER_NEAREST)
        valid = np.ones(depth.shape, bool)
        big = replace(small, image=image.clip(0, 1).astype(np.float32), depth=depth, valid=valid)
        try:
            ref = make_capture(big, size=(64, 48), blur_px=3.0)
        except ValueError:
            continue
        break
    np.testing.assert_array_equal(cap.narrow, ref.narrow)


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
        "dl-bmd-plain-prior",
        "dl-bmd-true-cor",
        "dl-bmd-cor",
        "dl-bmd-true-depth-cor",
    ]


def test_oracle_beats_the_blurred_input(capture, cheap):
    s = {name: score(capture, e) for name, e in cheap.items()}
    for lens in LENSES:
        # non-blind with the true MDF, depth and COR: it must gain clearly
        assert s["oracle"][(lens, "psnr")] > s["blurred"][(lens, "psnr")] + 3.0
        assert s["oracle"][(lens, "vif")] > s["blurred"][(lens, "vif")]
    assert set(s["blurred"]) == {
        (lens, m)
        for lens in LENSES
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
    e = cheap["blurred"]
    assert isinstance(e, Estimate) and e.depth_source == "pair"
    np.testing.assert_array_equal(e.narrow, capture.narrow)
    assert e.depth_narrow.shape == QUICK_SIZE[::-1]


def test_blurred_scores_are_the_blurred_psnr(capture, cheap):
    assert score(capture, cheap["blurred"])[("narrow", "psnr")] == pytest.approx(
        psnr(capture.narrow, capture.truth.narrow, border=BORDER)
    )


def test_pose_aligned_psnr_scores_the_truth_above_the_blur(capture, cheap):
    s = score(capture, cheap["blurred"])
    for lens in LENSES:
        b = pose_aligned_psnr(capture, lens, getattr(capture, lens))
        assert b == pytest.approx(s[(lens, "psnr_pose_aligned")])
        assert pose_aligned_psnr(capture, lens, getattr(capture.truth, lens)) > b + 10.0


def test_pose_aligned_psnr_needs_the_truth(capture):
    with pytest.raises(ValueError, match="needs a simulated capture with truth"):
        pose_aligned_psnr(replace(capture, truth=None), "narrow", capture.narrow)


def test_oracle_beats_blurred_with_a_far_cor_and_unequal_windows():
    # the exact adjoint: the fast approximate one diverged on this wide view
    cap = make_capture(
        load_scene("layers-astronaut"),
        config="narrow-wide",
        protocol="unconstrained",
        seed=0,
        size=QUICK_SIZE,
    )
    est = run_methods(cap, CHEAP, settings=bench_settings(5.0, quick=True))
    s = {name: score(cap, e) for name, e in est.items()}
    for lens in LENSES:
        assert s["oracle"][(lens, "psnr")] > s["blurred"][(lens, "psnr")] + 3.0


def _fake_result(narrow, wide, rig):
    z = np.full(narrow.shape[:2], 2.0, np.float32)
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


def test_pipeline_method_resets_the_cor_and_passes_the_steps(capture, monkeypatch):
    seen = {}

    def fake_deblur(narrow, wide, rig, *, settings, steps):
        seen.update(cor=rig.cor, settings=settings, steps=steps)
        return _fake_result(narrow, wide, rig)

    monkeypatch.setattr(harness, "deblur", fake_deblur)
    settings = bench_settings(5.0, quick=True)
    est = pipeline_method("x", steps=NO_PRIOR)(capture, settings)
    assert np.all(seen["cor"] == 0)  # blind: the true COR is not given away
    assert seen["settings"] is settings and seen["steps"] is NO_PRIOR
    assert est.depth_source == "method"
    np.testing.assert_array_equal(est.depth_narrow, 2.0)
    # a method with a COR is scored on it: here it stayed at the start, the optical centre
    sc = score(capture, est)
    true_dist = float(np.linalg.norm(capture.truth.cor))
    assert sc[("rig", "cor_error_m")] == pytest.approx(true_dist)
    assert sc[("rig", "cor_start_error_m")] == pytest.approx(true_dist)
    # the true COR is given to the oracle variants
    pipeline_method("y", true_cor=True)(capture, settings)
    np.testing.assert_array_equal(seen["cor"], capture.truth.cor)
    assert seen["steps"] is DL_BMD


def test_pipeline_method_without_depth_takes_the_pairs_depth(capture, monkeypatch):
    monkeypatch.setattr(harness, "deblur", lambda n, w, rig, **kw: _fake_result(n, w, rig))
    est = pipeline_method("homography", steps=HOMOGRAPHY)(capture, bench_settings(5.0))
    assert est.depth_source == "pair"
    blurred = METHODS["blurred"](capture, bench_settings(5.0))
    np.testing.assert_array_equal(est.depth_narrow, blurred.depth_narrow)


def test_pipeline_method_refuses_settings_overrides():
    with pytest.raises(TypeError, match="unexpected keyword argument 'prior'"):
        pipeline_method("x", prior="none")
    with pytest.raises(TypeError, match="steps must be a dualdeblur.pipeline.Steps"):
        pipeline_method("x", steps="no-prior")


def test_describe_steps_names_every_stage():
    assert describe_steps(DL_BMD) == {
        "depth": "depth_step",
        "cor": None,
        "mdf": "MdfStep(prior=window_prior)",
        "latent": "latent_step",
    }
    assert describe_steps(HOMOGRAPHY)["depth"] is None

    def my_cor_step(state, settings):
        pass

    assert describe_steps(Steps(cor=my_cor_step))["cor"] == "my_cor_step"
    assert describe_steps(Steps(cor=CorStep(max_nfev=3)))["cor"] == (
        "CorStep(max_pixels=60000, max_nfev=3, from_scale=3)"
    )


def test_progress_one_line_per_method(capture):
    lines = []
    run_methods(capture, ["blurred"], settings=bench_settings(5.0), progress=lines.append)
    assert len(lines) == 1 and lines[0].startswith("blurred: ") and lines[0].endswith(" s")
    assert float(lines[0].split()[1]) < 60


def test_bad_harness_arguments(capture):
    with pytest.raises(ValueError, match="unknown method 'nope'"):
        run_methods(capture, ["nope"])
    with pytest.raises(ValueError, match="no method to run"):
        run_methods(capture, [])
    with pytest.raises(TypeError, match="must be callable"):
        run_methods(capture, {"mine": 3})


def test_l0_kernel_size_is_odd_and_covers_the_grid():
    assert l0_kernel_size(Settings(max_blur_px=7.2)) == 9
    assert l0_kernel_size(Settings(max_blur_px=8.0)) == 9
    assert l0_kernel_size(Settings(max_blur_px=1.0)) == 3


def test_dl_bmd_quick_run_is_deterministic_and_well_formed(capture):
    # one real blind run (quick settings, a 3-px grid): the harness reports what comes out
    settings = bench_settings(2.0, quick=True)
    est = run_methods(capture, ["dl-bmd"], settings=settings)["dl-bmd"]
    assert est.depth_source == "method"
    for k in LENSES:
        w = est.extra[f"mdf_{k}"]
        assert w.shape == (len(est.extra["poses"]),) and np.all(w >= 0)
        assert w.sum() == pytest.approx(1.0)
        img = getattr(est, k)
        assert img.shape == getattr(capture, k).shape and 0 <= img.min() and img.max() <= 1
    np.testing.assert_array_equal(est.extra["cor"], 0.0)  # no COR step: the start stays
    lo, hi = settings.depth_bounds
    assert lo <= est.depth_narrow.min() and est.depth_narrow.max() <= hi
    s = score(capture, est)
    again = run_methods(capture, ["dl-bmd"], settings=settings)["dl-bmd"]
    assert score(capture, again) == s  # same seed, same numbers
    # the depth of the pipeline is far closer to the truth than a constant guess
    z, zt = est.depth_narrow, capture.truth.depth_narrow
    guess = np.full_like(zt, float(np.median(zt)))
    assert np.median(np.abs(z - zt)) < 0.5 * np.median(np.abs(guess - zt))


def test_true_depth_oracle_holds_the_true_depth_and_cor(capture):
    settings = bench_settings(2.0, quick=True)
    est = run_methods(capture, ["dl-bmd-true-depth-cor"], settings=settings)
    est = est["dl-bmd-true-depth-cor"]
    t = capture.truth
    np.testing.assert_allclose(est.extra["cor"], t.cor)
    for z, zt in ((est.depth_narrow, t.depth_narrow), (est.depth_wide, t.depth_wide)):
        # the truth, moved only by the final centring / registration (a few pixels)
        assert np.median(np.abs(z - zt) / zt) < 0.01


def test_the_oracle_deblurs_with_the_simulators_own_blur(scene):
    """The default motion is the truth's trajectory: better than the gridded MDF."""
    cap = make_capture(scene, config="narrow-wide", seed=3, size=QUICK_SIZE, noise=0.0)
    t = cap.truth
    sharp = t.narrow[8:-8, 8:-8]
    exact = nonblind_deblur(cap, "narrow", max_iter=QUICK_NONBLIND_MAX_ITER)
    gridded = nonblind_deblur(
        cap, "narrow", poses=t.poses, mdf=t.mdf_narrow, max_iter=QUICK_NONBLIND_MAX_ITER
    )
    assert psnr(exact[8:-8, 8:-8], sharp) > psnr(gridded[8:-8, 8:-8], sharp) + 1.0
    with pytest.raises(ValueError, match="give both poses and mdf, or neither"):
        nonblind_deblur(cap, "narrow", poses=t.poses)


def test_the_oracle_weight_follows_the_noise(scene):
    assert oracle_weight(1.0) == pytest.approx(HL_WEIGHT)
    assert oracle_weight(4.0) == pytest.approx(8 * HL_WEIGHT)
    assert oracle_weight(0.0) == pytest.approx(oracle_weight(ORACLE_NOISE_FLOOR))
    cap = make_capture(scene, config="narrow-wide", seed=3, size=QUICK_SIZE, noise=5.0)
    sharp = cap.truth.narrow[8:-8, 8:-8]
    kw = dict(max_iter=QUICK_NONBLIND_MAX_ITER)
    noisy = nonblind_deblur(cap, "narrow", weight=HL_WEIGHT, **kw)
    default = nonblind_deblur(cap, "narrow", **kw)
    assert psnr(default[8:-8, 8:-8], sharp) > psnr(noisy[8:-8, 8:-8], sharp) + 1.0
