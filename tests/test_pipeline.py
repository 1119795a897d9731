import numpy as np
import pytest

from dualdeblur.pipeline import Settings, deblur, exposure_overlap
from dualdeblur.synth import simulate


def _capture():
    rng = np.random.default_rng(0)
    import cv2

    img = cv2.resize(
        rng.random((24, 32, 3)).astype(np.float32), (128, 96), interpolation=cv2.INTER_CUBIC
    ).clip(0, 1)
    depth = np.full((96, 128), 2.0, np.float32)
    depth[30:70, 40:80] = 0.6
    return simulate(img, depth, blur_px=4, rng=1, baseline=(0.03, 0, 0))


def test_pipeline_runs_and_returns_a_consistent_result():
    cap = _capture()
    messages = []
    s = Settings(n_scales=2, iterations=2, max_blur_px=6)
    res = deblur(cap.narrow, cap.wide, cap.rig, settings=s, progress=messages.append)
    for k in ("narrow", "wide"):
        out = getattr(res, k)
        assert out.shape == getattr(cap, k).shape and out.dtype == np.float32
        assert np.all(np.isfinite(out)) and out.min() >= 0 and out.max() <= 1
        w = getattr(res, f"mdf_{k}")
        assert w.shape == (len(res.poses),) and w.sum() == pytest.approx(1) and w.min() >= 0
        z = getattr(res, f"depth_{k}")
        assert z.shape == cap.rig.lens(k).shape and np.all(np.isfinite(z)) and z.min() > 0
    assert len(res.history) == 4 and len(messages) == 4
    assert "scale 2" in messages[0] and "mdf" in messages[0]
    assert set(res.timings) >= {"depth", "cor", "mdf", "latent", "total"}
    assert res.history[-1]["rgb"] and not res.history[0]["rgb"]
    # a sharp-enough pair of equal windows: the views agree across the baseline
    assert np.isfinite(res.depth_misregistration_px) and res.depth_trusted
    assert res.history[-1]["depth_misregistration_px"] == res.depth_misregistration_px


@pytest.mark.parametrize("edge_prediction, calls", [(False, 2), (True, 4)])
def test_edge_prediction_shock_filters_the_mdf_steps_latent(monkeypatch, edge_prediction, calls):
    """The shock filter starts both latent images; edge prediction also feeds each MDF step."""
    import dualdeblur.pipeline as P

    seen = []

    def counting(img, **kw):
        seen.append(kw)
        return img

    monkeypatch.setattr(P, "shock_filter", counting)
    cap = _capture()
    s = Settings(n_scales=1, iterations=1, edge_prediction=edge_prediction)
    deblur(cap.narrow, cap.wide, cap.rig, settings=s)
    assert len(seen) == calls
    if edge_prediction:
        assert seen[-1] == {"iterations": s.shock_iterations, "sigma": s.shock_sigma}


def test_the_finest_scale_gets_the_final_settings():
    """``final_*`` reach the MDF and latent steps at scale 1 only; ``None`` keeps the value."""
    from dualdeblur.pipeline import Steps, latent_step, mdf_step

    s = Settings(
        final_keep_gradients=0.3, final_mdf_threshold=0.0, final_tv_weight_intermediate=None
    )
    assert s.for_scale(2) is s
    fine = s.for_scale(1)
    assert (fine.keep_gradients, fine.mdf_threshold) == (0.3, 0.0)
    assert fine.tv_weight_intermediate == s.tv_weight_intermediate
    same = dict(
        final_keep_gradients=None, final_mdf_threshold=None, final_tv_weight_intermediate=None
    )
    assert Settings(**same).for_scale(1) == Settings(**same)
    # unequal windows: part of the way, by the overlap weight of the window prior
    from dataclasses import replace

    cap = _capture()
    assert s.for_scale(1, cap.rig) == fine  # equal windows: all the way
    rig = replace(cap.rig, wide=replace(cap.rig.wide, exposure=(0.025, 0.075)))
    w = (1 / 3) ** s.prior_overlap_power
    part = s.for_scale(1, rig)
    assert part.keep_gradients == pytest.approx(s.keep_gradients + w * (0.3 - s.keep_gradients))
    assert part.mdf_threshold == pytest.approx((1 - w) * s.mdf_threshold)
    assert part.tv_weight_intermediate == s.tv_weight_intermediate

    seen = []

    def mdf(state, settings):
        seen.append(("mdf", state["scale_index"], settings.keep_gradients, settings.mdf_threshold))
        mdf_step(state, settings)

    def latent(state, settings):
        seen.append(("latent", state["scale_index"], settings.tv_weight_intermediate))
        latent_step(state, settings)

    s = Settings(
        n_scales=2,
        iterations=1,
        max_blur_px=6,
        final_keep_gradients=0.5,
        final_mdf_threshold=0.01,
        final_tv_weight_intermediate=0.004,
    )
    deblur(cap.narrow, cap.wide, cap.rig, settings=s, steps=Steps(mdf=mdf, latent=latent))
    assert seen == [
        ("mdf", 2, s.keep_gradients, s.mdf_threshold),
        ("latent", 2, s.tv_weight_intermediate),
        ("mdf", 1, 0.5, 0.01),
        ("latent", 1, 0.004),
    ]


def test_depth_trusted_follows_the_misregistration():
    from dataclasses import replace

    cap = _capture()
    res = deblur(cap.narrow, cap.wide, cap.rig, settings=Settings(n_scales=1, iterations=1))
    for px, trusted in ((0.5, True), (-0.9, True), (1.5, False), (-3.0, False), (np.nan, True)):
        assert replace(res, depth_misregistration_px=px).depth_trusted is trusted


def test_same_seed_same_result():
    cap = _capture()
    s = Settings(n_scales=1, iterations=1, max_blur_px=6)
    a = deblur(cap.narrow, cap.wide, cap.rig, settings=s)
    b = deblur(cap.narrow, cap.wide, cap.rig, settings=s)
    np.testing.assert_array_equal(a.narrow, b.narrow)
    np.testing.assert_array_equal(a.mdf_wide, b.mdf_wide)


def test_final_pose_step_refines_the_finest_lattice():
    cap = _capture()
    f = cap.rig.narrow.focal_px  # the longer lens: one lattice step is 1/f radians
    for step in (1.0, 0.5):
        s = Settings(n_scales=2, iterations=1, max_blur_px=6, final_pose_step=step, register=False)
        px = deblur(cap.narrow, cap.wide, cap.rig, settings=s).poses[:, :2] * f / step
        np.testing.assert_allclose(px, np.rint(px), atol=1e-6)  # on the lattice of that step
    assert np.abs(px / 2 - np.rint(px / 2)).max() > 0.4  # 0.5: not all on the 1-px lattice


def test_exposure_overlap():
    cap = _capture()
    assert exposure_overlap(cap.rig) == pytest.approx(1.0)
    from dataclasses import replace

    rig = replace(cap.rig, wide=replace(cap.rig.wide, exposure=(0.025, 0.075)))
    assert exposure_overlap(rig) == pytest.approx(0.025 / 0.075)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(prior="strong"), r"prior must be 'window', 'plain' or 'none'"),
        (dict(model="pinhole"), r"model must be 'dual-lens' or 'homography'"),
        (dict(scale_factor=1.5), r"scale_factor must be in \(0, 1\)"),
        (dict(max_blur_px=0), r"max_blur_px must be > 0"),
        (dict(latent_pose_merge=0.5), r"latent_pose_merge must be >= 1 \(lattice steps"),
        (dict(final_pose_step=2.0), r"final_pose_step must be in \(0, 1\] \(lattice steps\)"),
        (dict(final_iterations=0), r"final_iterations must be >= 1 or None, got 0"),
        (dict(prior_overlap_power=-1.0), r"prior_overlap_power must be >= 0, got -1.0"),
        (dict(mdf_threshold=1.0), r"mdf_threshold must be in \[0, 1\), got 1.0"),
        (dict(final_mdf_threshold=-0.1), r"final_mdf_threshold must be in \[0, 1\), got -0.1"),
        (dict(keep_gradients=0.0), r"keep_gradients must be in \(0, 1\], got 0.0"),
        (dict(final_keep_gradients=1.5), r"final_keep_gradients must be in \(0, 1\], got 1.5"),
        (dict(tv_weight_intermediate=-1.0), r"tv_weight_intermediate must be >= 0, got -1.0"),
        (
            dict(final_tv_weight_intermediate=float("nan")),
            r"final_tv_weight_intermediate must be >= 0, got nan",
        ),
    ],
)
def test_bad_settings(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Settings(**kwargs)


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


def test_centre_mdfs_keeps_the_blur_and_moves_the_mean_pose_to_the_identity(small_rig):
    import cv2

    from dualdeblur.blur import LensBlur
    from dualdeblur.pipeline import LENSES, centre_mdfs
    from dualdeblur.poses import pose_grid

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
    img = rng.random((12, 16)).astype(np.float32)
    img = cv2.resize(img, (64, 48), interpolation=cv2.INTER_CUBIC)
    depth = {k: np.full(rig.lens(k).shape, 3.0, np.float32) for k in LENSES}
    state = {
        "rig": rig,
        "model": "dual-lens",
        "grid": grid,
        "bounds": bounds,
        "mdf": {k: w.copy() for k in LENSES},
        "latent": {k: img.copy() for k in LENSES},
        "depth": {k: d.copy() for k, d in depth.items()},
        "depth_wide_measured": np.ones(rig.wide.shape, bool),
    }
    before = {k: LensBlur.from_rig(rig, k, depth[k], grid.poses, w).forward(img) for k in LENSES}
    expected = np.rint(w @ grid.indices)
    assert np.abs(expected).sum() >= 3
    np.testing.assert_array_equal(centre_mdfs(state), expected)
    new = state["grid"]
    for k in LENSES:
        mean = state["mdf"][k] @ new.indices
        assert np.all(np.abs(mean) <= 0.5 + 1e-9)
        after = LensBlur.from_rig(rig, k, state["depth"][k], new.poses, state["mdf"][k]).forward(
            state["latent"][k]
        )
        inner = (slice(6, -6), slice(6, -6))
        err = np.abs(after - before[k])[inner].max()
        moved = np.abs(state["latent"][k] - img)[inner].max()
        assert err < 0.1 * moved, (k, err, moved)
    # already centred: nothing moves
    latent = state["latent"]["narrow"].copy()
    np.testing.assert_array_equal(centre_mdfs(state), [0, 0, 0])
    np.testing.assert_array_equal(state["latent"]["narrow"], latent)


def test_register_to_input_moves_the_latent_onto_the_blurred_image(small_rig):
    import cv2

    from dualdeblur.blur import LensBlur
    from dualdeblur.pipeline import LENSES, register_to_input
    from dualdeblur.poses import pose_grid

    rig = small_rig
    rng = np.random.default_rng(5)
    img = rng.random((24, 32)).astype(np.float32)
    img = cv2.resize(img, (64, 48), interpolation=cv2.INTER_CUBIC)
    depth = {k: np.full(rig.lens(k).shape, 3.0, np.float32) for k in LENSES}
    true_pose = np.array([[0.018, -0.012, 0.0]])  # ~1.4 / 1.0 px on the narrow lens
    blurred = {
        k: LensBlur.from_rig(rig, k, depth[k], true_pose, np.ones(1)).forward(img) for k in LENSES
    }
    grid = pose_grid(rig, 2.0)
    state = {
        "rig": rig,
        "model": "dual-lens",
        "grid": grid,
        "latent": {k: img.copy() for k in LENSES},
        "blurred_grey": blurred,
        "depth": {k: d.copy() for k, d in depth.items()},
    }
    c = register_to_input(state)
    np.testing.assert_allclose(c, true_pose[0], atol=0.003)
    np.testing.assert_allclose(state["poses"], grid.poses - c)
    inner = (slice(6, -6), slice(6, -6))
    for k in LENSES:
        before = np.abs(img - blurred[k])[inner].mean()
        after = np.abs(state["latent"][k] - blurred[k])[inner].mean()
        assert after < 0.35 * before, (k, before, after)


def test_prior_weight_follows_the_windows_overlap():
    from dataclasses import replace

    from dualdeblur.pipeline import _prior_alpha

    cap = _capture()
    unequal = replace(cap.rig, wide=replace(cap.rig.wide, exposure=(0.025, 0.075)))  # IoU 1/3
    paper = 5.0 ** ((9 - 2) / 2)  # S2f at scale index 2
    assert _prior_alpha(cap.rig, 2, Settings()) == pytest.approx(paper)  # equal windows
    assert _prior_alpha(unequal, 2, Settings(prior="plain")) == pytest.approx(paper)
    assert _prior_alpha(unequal, 2, Settings(prior_overlap_power=1)) == pytest.approx(paper / 3)
    assert _prior_alpha(unequal, 2, Settings()) == pytest.approx(paper / 9)  # default power 2
    assert _prior_alpha(unequal, 2, Settings(prior="none")) == 0.0


def test_prior_focal_weights_the_shorter_lens_prior_down_for_the_longer_lens():
    from dualdeblur.pipeline import _prior_focal_factor

    cap = _capture()  # narrow-wide: the narrow's focal length is twice the wide's
    rig = cap.rig
    assert rig.narrow.focal_px == pytest.approx(2 * rig.wide.focal_px)
    on, off = Settings(prior_focal=True), Settings()
    assert _prior_focal_factor(rig, "narrow", "wide", on) == pytest.approx(0.25)
    assert _prior_focal_factor(rig, "wide", "narrow", on) == 1.0
    assert _prior_focal_factor(rig, "narrow", "wide", off) == 1.0


def test_final_iterations_set_the_finest_scale_only():
    cap = _capture()
    s = Settings(n_scales=2, iterations=2, final_iterations=3, max_blur_px=6)
    res = deblur(cap.narrow, cap.wide, cap.rig, settings=s)
    scales = [h["scale"] for h in res.history]
    assert scales == [2, 2, 1, 1, 1]
    assert [h["rgb"] for h in res.history] == [False, False, False, True, True]


def test_mdf_lens_lattice_gives_only_the_shorter_lens_a_coarse_basis(monkeypatch):
    from dualdeblur import pipeline

    cap = _capture()  # narrow-wide: focal ratio 2
    seen = []
    real = pipeline.estimate_mdf

    def spy(op, latent, blurred, **kw):
        seen.append((op.lens.name, None if kw.get("basis") is None else kw["basis"].shape))
        return real(op, latent, blurred, **kw)

    monkeypatch.setattr(pipeline, "estimate_mdf", spy)
    s = Settings(n_scales=1, iterations=1, max_blur_px=6, mdf_lens_lattice=True)
    deblur(cap.narrow, cap.wide, cap.rig, settings=s)
    (narrow, nb), (wide, wb) = seen
    assert (narrow, nb) == ("narrow", None)
    assert wide == "wide" and wb[1] < wb[0] / 2  # about a quarter of the poses
