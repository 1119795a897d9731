from dataclasses import fields, replace

import cv2
import numpy as np
import pytest

from dualdeblur.bench.spec import bench_settings, blur_for_size, make_capture
from dualdeblur.blur import LensBlur
from dualdeblur.camera import LENSES
from dualdeblur.colour import grey
from dualdeblur.data import load_scene
from dualdeblur.metrics import depth_rmse, psnr_aligned
from dualdeblur.pipeline import (
    DL_BMD,
    HOMOGRAPHY,
    NO_PRIOR,
    WITH_COR,
    CorStep,
    MdfStep,
    Settings,
    State,
    Steps,
    centre_mdfs,
    centre_output,
    deblur,
    exposure_overlap,
    latent_step,
    no_prior,
    plain_prior,
    window_prior,
)
from dualdeblur.pipeline.steps import carry, register_wide
from dualdeblur.poses import pose_grid
from dualdeblur.solve.depth import estimate_depth
from dualdeblur.synth import simulate


def _capture():
    rng = np.random.default_rng(0)
    img = cv2.resize(
        rng.random((24, 32, 3)).astype(np.float32), (128, 96), interpolation=cv2.INTER_CUBIC
    ).clip(0, 1)
    depth = np.full((96, 128), 2.0, np.float32)
    depth[30:70, 40:80] = 0.6
    return simulate(img, depth, blur_px=4, rng=1, baseline=(0.03, 0, 0))


def _unequal(rig):
    """The rig with the wide window shifted by half: overlap 1/3 (IoU)."""
    return replace(rig, wide=replace(rig.wide, exposure=(0.025, 0.075)))


# ----------------------------------------------------------------------- end to end
@pytest.fixture(scope="module")
def bench_capture():
    """Motorcycle, narrow-wide, seed 1, 192x128: the Table S1 grid's capture."""
    return make_capture(load_scene("motorcycle"), config="narrow-wide", seed=1, size=(192, 128))


def _aligned(images, truth):
    """Mean over both lenses of the PSNR after the best translation (dB)."""
    return np.mean([psnr_aligned(getattr(images, k), getattr(truth, k), border=8) for k in LENSES])


def test_dl_bmd_deblurs_and_its_prior_keeps_the_depth(bench_capture):
    """DL-BMD gains over the blurred input and beats its no-prior ablation (seeded, end to end)."""
    cap = bench_capture
    rig = cap.rig.with_cor(np.zeros(3))  # blind: the COR is not known
    settings = bench_settings(blur_for_size((192, 128)), seed=1)
    res = deblur(cap.narrow, cap.wide, rig, settings=settings)
    ablation = deblur(cap.narrow, cap.wide, rig, settings=settings, steps=NO_PRIOR)
    blurred = _aligned(cap, cap.truth)
    # over the blurred input by +2.5 dB (measured +3.7 on this capture)
    assert _aligned(res, cap.truth) > blurred + 2.5
    # ahead of the ablation in the image (measured +0.29 dB), and far ahead in the depth
    assert _aligned(res, cap.truth) > _aligned(ablation, cap.truth) + 0.15
    err = depth_rmse(res.depth_narrow, cap.truth.depth_narrow, border=8)
    err_ablation = depth_rmse(ablation.depth_narrow, cap.truth.depth_narrow, border=8)
    assert err < 0.2 and err_ablation > 5 * err


def test_pipeline_returns_a_consistent_result():
    cap = _capture()
    messages = []
    s = Settings(n_scales=2, iterations=2, max_blur_px=6)
    res = deblur(cap.narrow, cap.wide, cap.rig, settings=s, progress=messages.append)
    for k in LENSES:
        out = getattr(res, k)
        assert out.shape == getattr(cap, k).shape and out.dtype == np.float32
        assert np.all(np.isfinite(out)) and out.min() >= 0 and out.max() <= 1
        w = getattr(res, f"mdf_{k}")
        assert w.shape == (len(res.poses),) and w.sum() == pytest.approx(1) and w.min() >= 0
        z = getattr(res, f"depth_{k}")
        assert z.shape == cap.rig.lens(k).shape and np.all(np.isfinite(z))
        assert s.depth_bounds[0] <= z.min() and z.max() <= s.depth_bounds[1]
    assert [(h["scale"], h["iteration"]) for h in res.history] == [(2, 1), (2, 2), (1, 1), (1, 2)]
    assert len(messages) == 4 and messages[0].startswith("scale 2 (") and " mdf " in messages[0]
    assert set(res.timings) == {"depth", "cor", "mdf", "latent", "centre", "total"}
    assert res.timings["cor"] < 0.01  # no COR step by default
    assert res.timings["total"] >= sum(res.timings[n] for n in ("depth", "mdf", "latent"))
    assert [h["rgb"] for h in res.history] == [False, False, True, True]
    np.testing.assert_array_equal(res.cor, cap.rig.cor)  # the COR stays at its start
    # a sharp-enough pair of equal windows: the views agree across the baseline
    assert np.isfinite(res.depth_misregistration_px) and res.depth_trusted
    assert res.history[-1]["depth_misregistration_px"] == res.depth_misregistration_px


def test_same_seed_same_result():
    cap = _capture()
    s = Settings(n_scales=1, iterations=1, max_blur_px=6)
    a = deblur(cap.narrow, cap.wide, cap.rig, settings=s)
    b = deblur(cap.narrow, cap.wide, cap.rig, settings=s)
    np.testing.assert_array_equal(a.narrow, b.narrow)
    np.testing.assert_array_equal(a.mdf_wide, b.mdf_wide)


def test_final_iterations_set_the_finest_scale_only():
    cap = _capture()
    s = Settings(n_scales=2, iterations=2, final_iterations=3, max_blur_px=6)
    res = deblur(cap.narrow, cap.wide, cap.rig, settings=s)
    assert [h["scale"] for h in res.history] == [2, 2, 1, 1, 1]
    assert [h["rgb"] for h in res.history] == [False, False, False, True, True]


def test_a_large_pair_is_estimated_on_the_small_levels_and_deblurred_once_at_full_size():
    cap = _capture()  # 64x48
    s = Settings(n_scales=3, iterations=2, max_blur_px=6, max_blind_pixels=64 * 48 // 4)
    assert s.scales() == pytest.approx([0.5, 0.5**0.5, 1.0])
    assert s.blind_scales(cap.rig) == pytest.approx([0.5])
    res = deblur(cap.narrow, cap.wide, cap.rig, settings=s)
    sizes = [tuple(h["size"]) for h in res.history]
    assert sizes == [(24, 32), (24, 32), (48, 64)]
    assert [h["scale"] for h in res.history] == [3, 3, 1]
    # the blind loop stays grey; the final pass runs the depth and an RGB latent step only
    assert [h["rgb"] for h in res.history] == [False, False, True]
    assert res.history[-1]["t_mdf"] == 0.0 and res.history[-1]["t_latent"] > 0.0
    assert res.narrow.shape == cap.narrow.shape and res.depth_narrow.shape == (48, 64)
    # a cap below the coarsest level keeps the coarsest
    assert replace(s, max_blind_pixels=10).blind_scales(cap.rig) == pytest.approx([0.5])
    # under the cap nothing changes
    full = Settings(n_scales=2, iterations=2, max_blur_px=6, max_blind_pixels=None)
    assert full.blind_scales(cap.rig) == full.scales()
    same = replace(full, max_blind_pixels=64 * 48)
    a = deblur(cap.narrow, cap.wide, cap.rig, settings=full)
    b = deblur(cap.narrow, cap.wide, cap.rig, settings=same)
    np.testing.assert_array_equal(a.narrow, b.narrow)


def test_the_final_pass_runs_its_own_number_of_admm_iterations(monkeypatch):
    import dualdeblur.pipeline.steps as steps_module

    calls = []
    real = steps_module.tv_deblur

    def recording(op, blurred, **kw):
        calls.append((blurred.shape, kw["max_iter"]))
        return real(op, blurred, **kw)

    monkeypatch.setattr(steps_module, "tv_deblur", recording)
    cap = _capture()  # 64x48
    s = Settings(
        n_scales=2,
        iterations=1,
        max_blur_px=6,
        max_blind_pixels=64 * 48 // 2,
        latent_max_iter=3,
        final_pass_latent_iter=2,
    )
    deblur(cap.narrow, cap.wide, cap.rig, settings=s)
    blind = [it for shape, it in calls if shape[:2] != (48, 64)]
    final = [it for shape, it in calls if shape[:2] == (48, 64)]
    assert blind == [3, 3] and final == [2, 2]


def test_the_rgb_step_with_the_patch_blur_solves_channel_by_channel(monkeypatch):
    # with the patch-wise blur (maps over the cache's bytes) the RGB latent step solves
    # each channel alone, a third of the solver's memory; per-channel TV makes them
    # separate problems, so the joint solve gives the same image up to CG's shared steps
    import dualdeblur.pipeline.steps as steps_module
    from dualdeblur.patchblur import PatchBlur
    from dualdeblur.solve.latent import fourier_preconditioner, tv_deblur

    shapes = []
    real = steps_module.tv_deblur

    def recording(op, blurred, **kw):
        shapes.append((type(op).__name__, blurred.shape))
        return real(op, blurred, **kw)

    monkeypatch.setattr(steps_module, "tv_deblur", recording)
    monkeypatch.setattr(steps_module, "MAP_CACHE_BYTES", 0)
    cap = _capture()
    s = Settings(n_scales=1, iterations=1, rgb_iterations=1, max_blur_px=6)
    deblur(cap.narrow, cap.wide, cap.rig, settings=s)
    assert shapes == [("PatchBlur", (48, 64))] * 6  # two lenses x three channels

    t = cap.truth
    op = LensBlur.from_rig(cap.rig, "narrow", t.depth_narrow, t.poses, t.mdf_narrow)
    blur = PatchBlur(op)
    kw = dict(tv_weight=0.005, max_iter=6, cg_iter=1)
    kw["preconditioner"] = lambda rho: fourier_preconditioner(op, rho)
    joint = tv_deblur(blur, cap.narrow, x0=cap.narrow, **kw)
    alone = np.stack(
        [tv_deblur(blur, cap.narrow[..., c], x0=cap.narrow[..., c], **kw) for c in range(3)],
        axis=-1,
    )
    assert 10 * np.log10(1 / np.mean((joint - alone) ** 2)) > 45


# ----------------------------------------------------------------------- strategies
def test_homography_steps_estimate_no_depth():
    cap = _capture()
    s = Settings(n_scales=1, iterations=1, max_blur_px=6)
    res = deblur(cap.narrow, cap.wide, cap.rig, settings=s, steps=HOMOGRAPHY)
    assert np.all(np.isinf(res.depth_narrow)) and np.all(np.isinf(res.depth_wide))
    assert np.isnan(res.depth_misregistration_px) and res.depth_trusted
    assert HOMOGRAPHY.mdf.prior is no_prior and HOMOGRAPHY.cor is None


def test_the_cor_step_moves_the_cor_from_its_scale_on():
    # a far COR and unequal windows: on the standard protocol's captures of this size
    # the COR barely changes the blur about the output pose and the step keeps its start
    cap = make_capture(load_scene("motorcycle"), seed=1, size=(128, 96), protocol="unconstrained")
    rig = cap.rig.with_cor(np.zeros(3))
    # two CG steps a latent update (with one the step keeps its start here too)
    s = Settings(n_scales=3, iterations=2, max_blur_px=12, latent_max_iter=5, latent_cg_iter=2)
    res = deblur(cap.narrow, cap.wide, rig, settings=s, steps=WITH_COR)
    assert WITH_COR.cor.from_scale == 3 and DL_BMD.cor is None
    assert np.linalg.norm(res.cor) > 0.05  # moved
    assert np.all(np.abs(res.cor) <= 1.0)  # inside the COR box
    # from_scale=0: the step never runs, the COR stays at its start
    s = Settings(n_scales=1, iterations=1, max_blur_px=12, latent_max_iter=5)
    res = deblur(cap.narrow, cap.wide, rig, settings=s, steps=Steps(cor=CorStep(from_scale=0)))
    np.testing.assert_array_equal(res.cor, np.zeros(3))


def test_steps_run_in_the_papers_order_with_the_finest_scales_settings():
    """Custom steps see the state and the settings of their scale (the final grey TV at 1)."""
    cap = _capture()
    seen = []

    def record(name, step):
        def run(state, settings):
            assert isinstance(state, State)
            seen.append((name, state.scale_index, settings.tv_weight_intermediate))
            step(state, settings)

        return run

    s = Settings(n_scales=2, iterations=1, max_blur_px=6, final_tv_weight_intermediate=0.004)
    steps = Steps(
        depth=None,
        cor=record("cor", lambda st, se: None),
        mdf=record("mdf", MdfStep()),
        latent=record("latent", latent_step),
    )
    deblur(cap.narrow, cap.wide, cap.rig, settings=s, steps=steps)
    w = s.tv_weight_intermediate
    assert seen == [
        ("cor", 2, w), ("mdf", 2, w), ("latent", 2, w),
        ("cor", 1, 0.004), ("mdf", 1, 0.004), ("latent", 1, 0.004),
    ]  # fmt: skip


def test_final_grey_tv_weight_moves_part_of_the_way_with_unequal_windows():
    cap = _capture()
    s = Settings(final_tv_weight_intermediate=0.004)
    assert s.for_scale(2) is s
    assert s.for_scale(1, cap.rig).tv_weight_intermediate == 0.004  # equal windows
    w = (1 / 3) ** s.prior_overlap_power
    expected = s.tv_weight_intermediate + w * (0.004 - s.tv_weight_intermediate)
    assert s.for_scale(1, _unequal(cap.rig)).tv_weight_intermediate == pytest.approx(expected)


def test_priors_follow_the_papers_schedule_and_the_windows_overlap():
    cap = _capture()
    unequal = _unequal(cap.rig)
    paper = 5.0 ** ((9 - 2) / 2)  # S2f at scale index 2
    s = Settings()
    assert window_prior(cap.rig, 2, s) == pytest.approx(paper)  # equal windows
    assert plain_prior(unequal, 2, s) == pytest.approx(paper)
    assert window_prior(unequal, 2, replace(s, prior_overlap_power=1)) == pytest.approx(paper / 3)
    assert window_prior(unequal, 2, s) == pytest.approx(paper / 9)  # default power 2
    assert no_prior(unequal, 2, s) == 0.0
    assert exposure_overlap(cap.rig) == pytest.approx(1.0)
    assert exposure_overlap(unequal) == pytest.approx(0.025 / 0.075)


def test_the_no_prior_mdf_step_sees_alpha_zero(monkeypatch):
    import dualdeblur.pipeline.steps as steps_module

    cap = _capture()
    alphas = []
    real = steps_module.estimate_mdf

    def spy(*args, **kw):
        alphas.append(kw["alpha"])
        return real(*args, **kw)

    monkeypatch.setattr(steps_module, "estimate_mdf", spy)
    s = Settings(n_scales=1, iterations=1, max_blur_px=6)
    deblur(cap.narrow, cap.wide, cap.rig, settings=s, steps=NO_PRIOR)
    deblur(cap.narrow, cap.wide, cap.rig, settings=s)
    assert alphas == [0.0, 0.0, 5.0**4, 5.0**4]  # both lenses; 5^((9-1)/2) at scale 1


# ----------------------------------------------------------------------- the pose grid
def test_carry_caps_the_pose_grid(small_rig):
    grid = pose_grid(small_rig, 16, max_roll_px=2)
    # a broad bump of weight around a pose away from the identity
    d2 = np.sum((grid.indices - [-3, 2, 0]) ** 2 * [1, 1, 4], axis=1)
    w = np.exp(-d2 / 8.0)
    mdfs = {"narrow": w / w.sum(), "wide": w / w.sum()}
    free = carry(grid, mdfs, grid.step, grid, Settings(max_poses=None))
    capped = carry(grid, mdfs, grid.step, grid, Settings(max_poses=80))
    assert len(free) > 80 >= len(capped) >= 27
    best = grid.indices[np.argmax(w)]  # the heaviest pose survives the cap
    assert np.any(np.all(capped.indices == best, axis=1))


def _smooth(rng, shape):
    """A smooth random 48x64 image from a coarse one of ``shape``."""
    coarse = rng.random(shape).astype(np.float32)
    return cv2.resize(coarse, (64, 48), interpolation=cv2.INTER_CUBIC)


def _state(rig, grid, bounds, mdf, img, depth, blurred=None):
    blurred = blurred or {k: img for k in LENSES}
    return State(
        rig=rig,
        scale_index=1,
        scale=1.0,
        blurred=blurred,
        blurred_grey=blurred,
        bounds=bounds,
        grid=grid,
        mdf={k: mdf.copy() for k in LENSES},
        latent={k: img.copy() for k in LENSES},
        depth={k: d.copy() for k, d in depth.items()},
        depth_wide_measured=np.ones(rig.wide.shape, bool),
    )


def test_centre_mdfs_keeps_the_blur_and_moves_the_mean_pose_to_the_identity(small_rig):
    rig = small_rig
    bounds = pose_grid(rig, 8.0)
    rng = np.random.default_rng(3)
    # an MDF well off the identity: 5 poses around lattice (3, -2, 0)
    pick = np.flatnonzero(
        np.all(np.abs(bounds.indices - np.array([3, -2, 0])) <= [1, 1, 0], axis=1)
    )[:5]
    grid = bounds.subset(pick)
    w = rng.random(len(grid)) + 0.5
    w /= w.sum()
    img = cv2.resize(
        rng.random((12, 16)).astype(np.float32), (64, 48), interpolation=cv2.INTER_CUBIC
    )
    depth = {k: np.full(rig.lens(k).shape, 3.0, np.float32) for k in LENSES}
    state = _state(rig, grid, bounds, w, img, depth)
    before = {k: LensBlur.from_rig(rig, k, depth[k], grid.poses, w).forward(img) for k in LENSES}
    expected = np.rint(w @ grid.indices)
    assert np.abs(expected).sum() >= 3
    np.testing.assert_array_equal(centre_mdfs(state), expected)
    for k in LENSES:
        assert np.all(np.abs(state.mdf[k] @ state.grid.indices) <= 0.5 + 1e-9)
        op = LensBlur.from_rig(rig, k, state.depth[k], state.grid.poses, state.mdf[k])
        inner = (slice(6, -6), slice(6, -6))
        err = np.abs(op.forward(state.latent[k]) - before[k])[inner].max()
        moved = np.abs(state.latent[k] - img)[inner].max()
        assert err < 0.1 * moved, (k, err, moved)
    # already centred: nothing moves
    latent = state.latent["narrow"].copy()
    np.testing.assert_array_equal(centre_mdfs(state), [0, 0, 0])
    np.testing.assert_array_equal(state.latent["narrow"], latent)


def test_centre_output_moves_the_latent_to_the_narrow_lens_mean_pose(small_rig):
    rig = small_rig
    rng = np.random.default_rng(5)
    img = cv2.resize(
        rng.random((12, 16)).astype(np.float32), (64, 48), interpolation=cv2.INTER_CUBIC
    )
    depth = {k: np.full(rig.lens(k).shape, 3.0, np.float32) for k in LENSES}
    grid = pose_grid(rig, 3.0)
    # the narrow lens's blur: two poses whose mean is off the lattice
    pick = np.flatnonzero(np.all(np.abs(grid.indices - [1, 0, 0]) <= [1, 0, 0], axis=1))
    w = np.zeros(len(grid))
    w[pick[0]], w[pick[-1]] = 0.25, 0.75
    state = _state(rig, grid, grid, w, img, depth)
    state.mdf["wide"] = grid.delta()  # another window: its own offset
    before = {
        k: LensBlur.from_rig(rig, k, depth[k], grid.poses, state.mdf[k]).forward(img)
        for k in LENSES
    }
    c = centre_output(state)
    np.testing.assert_allclose(c, w @ grid.poses)
    assert np.abs(c).max() > 0.2 * np.abs(grid.step).max()
    inner = (slice(6, -6), slice(6, -6))
    # both lenses moved by c, the poses by -c: the blur is unchanged to first order
    for k in LENSES:
        op = LensBlur.from_rig(rig, k, state.depth[k], grid.poses - c, state.mdf[k])
        err = np.abs(op.forward(state.latent[k]) - before[k])[inner].mean()
        moved = np.abs(state.latent[k] - img)[inner].mean()
        assert err < 0.1 * moved, (k, err, moved)
    # the narrow latent is the view at its mean pose
    at_mean = LensBlur.from_rig(rig, "narrow", depth["narrow"], c[None], np.ones(1)).forward(img)
    off = np.abs(state.latent["narrow"] - at_mean)[inner].mean()
    assert off < 0.1 * np.abs(img - at_mean)[inner].mean()


# ----------------------------------------------------------------------- errors
def test_depth_trusted_follows_the_misregistration():
    cap = _capture()
    s = Settings(n_scales=1, iterations=1, max_blur_px=6)
    res = deblur(cap.narrow, cap.wide, cap.rig, settings=s)
    for px, trusted in ((0.5, True), (-0.9, True), (1.5, False), (-3.0, False), (np.nan, True)):
        assert replace(res, depth_misregistration_px=px).depth_trusted is trusted


BAD_SETTINGS = [
    ("n_scales", 0, r"n_scales must be an integer >= 1, got 0"),
    ("iterations", 2.5, r"iterations must be an integer >= 1, got 2.5"),
    ("final_iterations", 0, r"final_iterations must be an integer >= 1 or None, got 0"),
    ("scale_factor", 1.5, r"scale_factor must be a finite number in \(0, 1\), got 1.5"),
    ("max_blur_px", 0, r"max_blur_px must be a finite number in \(0, inf\), got 0"),
    ("rgb_iterations", 0, r"rgb_iterations must be an integer >= 1, got 0"),
    ("alpha_base", -5.0, r"alpha_base must be a finite number in \(0, inf\), got -5.0"),
    ("prior_overlap_power", -1.0, r"prior_overlap_power must be a finite number in \[0, inf"),
    ("tv_weight", float("nan"), r"tv_weight must be a finite number in \[0, inf\), got nan"),
    ("tv_weight_intermediate", -1.0, r"tv_weight_intermediate must be a finite number in \[0,"),
    ("final_tv_weight_intermediate", None, r"final_tv_weight_intermediate must be a finite"),
    ("keep_gradients", 0.0, r"keep_gradients must be a finite number in \(0, 1\], got 0.0"),
    ("mdf_max_pixels", 0, r"mdf_max_pixels must be an integer >= 1, got 0"),
    ("mdf_tikhonov", -0.1, r"mdf_tikhonov must be a finite number in \[0, inf\), got -0.1"),
    ("mdf_threshold", 1.0, r"mdf_threshold must be a finite number in \[0, 1\), got 1.0"),
    ("mdf_tail_threshold", -0.1, r"mdf_tail_threshold must be a finite number in \[0, 1\)"),
    ("mdf_tail_threshold", 0.06, r"mdf_tail_threshold must be at most mdf_threshold \(0.05\)"),
    ("support_dilation", -1, r"support_dilation must be an integer >= 0, got -1"),
    ("max_poses", 0, r"max_poses must be an integer >= 1 or None, got 0"),
    ("depth_bounds", (2.0, 1.0), r"depth_bounds must be \(near, far\) metres with 0 < near"),
    ("latent_max_iter", 0, r"latent_max_iter must be an integer >= 1, got 0"),
    ("latent_cg_iter", True, r"latent_cg_iter must be an integer >= 1, got True"),
    ("latent_pose_merge", 0.5, r"latent_pose_merge must be a finite number in \[1, inf\)"),
    ("max_blind_pixels", 0, r"max_blind_pixels must be an integer >= 1 or None, got 0"),
    ("final_pass_latent_iter", 0, r"final_pass_latent_iter must be an integer >= 1 or None"),
    ("seed", -1, r"seed must be an integer >= 0, got -1"),
]


@pytest.mark.parametrize("name, value, match", BAD_SETTINGS)
def test_bad_settings(name, value, match):
    with pytest.raises(ValueError, match=match):
        Settings(**{name: value})


def test_every_setting_is_validated_and_there_are_at_most_25():
    names = [f.name for f in fields(Settings)]
    assert len(names) <= 25
    assert sorted(names) == sorted({n for n, _, _ in BAD_SETTINGS})


def test_bad_inputs():
    cap = _capture()
    with pytest.raises(ValueError, match=r"narrow image is 10x10 pixels but the rig's narrow"):
        deblur(np.zeros((10, 10, 3)), cap.wide, cap.rig)
    bad = cap.narrow.copy()
    bad[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match=r"narrow image has NaN"):
        deblur(bad, cap.wide, cap.rig)
    with pytest.raises(ValueError, match=r"must be in \[0, 1\]"):
        deblur(cap.narrow * 255, cap.wide, cap.rig)
    with pytest.raises(TypeError, match=r"rig must be a dualdeblur.camera.Rig, got dict"):
        deblur(cap.narrow, cap.wide, {})
    with pytest.raises(ValueError, match=r"wide image must be \(H, W, 3\) RGB or \(H, W\) grey"):
        deblur(cap.narrow, cap.wide[..., :2], cap.rig)


def test_views_at_different_poses_get_their_depth_from_the_registered_pair():
    """A wide view moved across the baseline: the depth is estimated again after the registration.

    The returned depth is that of the written (registered) pair, and the depth
    check still reports the offset the views had.
    """
    cap = _capture()
    s = Settings(n_scales=2, iterations=2, max_blur_px=6, seed=0)
    for rows, rerun in ((0, False), (3, True)):  # 3 wide px = 6 narrow px across the baseline
        res = deblur(cap.narrow, np.roll(cap.wide, rows, axis=0), cap.rig, settings=s)
        written = estimate_depth(grey(res.narrow), grey(res.wide), cap.rig)
        rel = np.median(np.abs(res.depth_narrow - written.narrow) / written.narrow)
        assert res.depth_trusted is not rerun
        assert abs(written.cross_baseline_px) < 1.0
        if rerun:
            assert abs(res.depth_misregistration_px) > 4.0
            assert rel < 0.01, rel
        else:
            assert rel > 0  # the depth of the alternation's last depth step, not re-estimated


def test_register_wide_cancels_the_offset_across_the_baseline():
    """The wide result, off the stereo geometry by a tilt, comes back onto it; its MDF moves."""
    cap = _capture()
    rig, truth = cap.rig, cap.truth
    tilt = np.array([2.0 / rig.wide.focal_px, 0.0, 0.0])  # about 2 px across the +x baseline
    op = LensBlur.from_rig(rig, "wide", truth.depth_wide, tilt[None, :], np.ones(1))
    wide = np.ascontiguousarray(truth.wide, np.float32)
    off = np.clip(op.warp(wide, 0, cv2.INTER_CUBIC), 0, 1).reshape(wide.shape)
    measured = estimate_depth(grey(truth.narrow), grey(off), rig).cross_baseline_px
    assert abs(measured) > 1.0
    grid = pose_grid(rig, 6, max_roll_px=0.0)
    state = State(
        rig=rig,
        scale_index=1,
        scale=1.0,
        blurred={"narrow": cap.narrow, "wide": cap.wide},
        blurred_grey={"narrow": grey(cap.narrow), "wide": grey(cap.wide)},
        bounds=grid,
        grid=grid,
        mdf={"narrow": grid.delta(), "wide": grid.delta()},
        latent={"narrow": truth.narrow.copy(), "wide": off},
        depth={"narrow": truth.depth_narrow, "wide": truth.depth_wide},
        depth_wide_measured=np.ones(rig.wide.shape, bool),
        depth_misregistration_px=measured,
    )
    d = register_wide(state)
    np.testing.assert_allclose(d, -tilt, atol=0.2 * abs(tilt[0]))
    after = estimate_depth(grey(truth.narrow), grey(state.latent["wide"]), rig).cross_baseline_px
    assert abs(after) < 0.25 * abs(measured)
    # the wide MDF moves the other way (its blur stays), the narrow one stays put
    assert state.mdf["wide"].sum() == pytest.approx(1.0)
    np.testing.assert_allclose(state.mdf["wide"] @ state.grid.poses, -d, atol=1e-9)
    np.testing.assert_allclose(state.mdf["narrow"] @ state.grid.poses, 0.0, atol=1e-12)
    # nothing measured: nothing moves
    state.depth_misregistration_px = float("nan")
    before = state.latent["wide"].copy()
    assert not register_wide(state).any()
    np.testing.assert_array_equal(state.latent["wide"], before)
