"""Tests for dualdeblur.trajectory: shake model, windows, scaling, MDFs."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from dualdeblur.camera import Lens, Rig
from dualdeblur.poses import PoseGrid, pose_grid, splat_to_grid
from dualdeblur.trajectory import (
    Trajectory,
    mdf_from_trajectory,
    scale_to_blur,
    shake_trajectory,
)

SEEDS = range(10)


@pytest.fixture
def rig():
    # asymmetric sizes so a swapped axis shows
    narrow = Lens(64, 48, 80.0, exposure=(0.0, 0.05), name="narrow")
    wide = Lens(48, 36, 30.0, exposure=(0.02, 0.07), name="wide")
    return Rig(narrow, wide)


def _ramp(t_end=0.1, n=101) -> Trajectory:
    """rotvec x = t (rad), the others 0: poses read as times."""
    t = np.linspace(0.0, t_end, n)
    return Trajectory(t, np.stack([t, np.zeros_like(t), np.zeros_like(t)], axis=1))


# --------------------------------------------------------------- the model
def test_same_seed_same_trajectory_different_seed_different():
    a = shake_trajectory(0.2, rng=3)
    b = shake_trajectory(0.2, rng=3)
    c = shake_trajectory(0.2, rng=4)
    d = shake_trajectory(0.2, rng=np.random.default_rng(3))
    assert np.array_equal(a.rotvecs, b.rotvecs)
    assert np.array_equal(a.rotvecs, d.rotvecs)
    assert not np.allclose(a.rotvecs, c.rotvecs)


def test_starts_at_identity_and_covers_duration():
    tr = shake_trajectory(0.3, rng=0, rate_hz=500.0)
    assert np.array_equal(tr.rotvecs[0], np.zeros(3))
    assert tr.times[0] == 0.0
    assert tr.times[-1] == pytest.approx(0.3)
    assert tr.dt <= 1 / 500.0 + 1e-12
    assert np.all(np.abs(tr.rotvecs[1]) > 0)  # already moving at t = 0


def test_default_magnitudes_are_hand_shake():
    # per-axis RMS angular velocity ~ 2 deg/s pan/tilt, roll ~ 0.3 of that
    rms = np.array(
        [
            np.sqrt(np.mean(np.degrees(shake_trajectory(1.0, rng=s).angular_velocity()) ** 2, 0))
            for s in range(20)
        ]
    ).mean(0)
    assert 1.2 < rms[0] < 3.0 and 1.2 < rms[1] < 3.0
    assert 0.2 < rms[2] / rms[:2].mean() < 0.45


def test_no_tremor_no_drift_is_static():
    tr = shake_trajectory(0.1, rng=0, drift_speed_dps=0.0, tremor_speed_dps=0.0)
    assert np.array_equal(tr.rotvecs, np.zeros_like(tr.rotvecs))


def test_spectrum_dominated_by_low_frequencies():
    low = []
    for s in SEEDS:
        tr = shake_trajectory(1.0, rng=s)
        x = tr.rotvecs[:, :2] - tr.rotvecs[:, :2].mean(0)
        f = np.fft.rfftfreq(len(tr), tr.dt)
        P = np.sum(np.abs(np.fft.rfft(x * np.hanning(len(tr))[:, None], axis=0)) ** 2, axis=1)
        low.append(P[(f > 0) & (f <= 5)].sum() / P[1:].sum())
    assert np.median(low) > 0.9


def test_angular_velocity_is_smooth_not_jitter():
    # lag-10 ms autocorrelation of the angular velocity: ~0.85 for the model,
    # ~0 for random-walk jitter (white angular velocity)
    ac = []
    for s in SEEDS:
        v = shake_trajectory(1.0, rng=s).angular_velocity()[:, :2]
        v = v - v.mean(0)
        ac.append(np.sum(v[10:] * v[:-10]) / np.sum(v * v))
    assert np.mean(ac) > 0.7


def test_paths_are_curved_but_not_tangled():
    bend, tort = [], []
    for s in SEEDS:
        p, _ = shake_trajectory(0.2, rng=s).poses_in((0.0, 0.125))
        xy = p[:, 1::-1]
        chord = xy[-1] - xy[0]
        L = np.linalg.norm(chord)
        rel = xy - xy[0]
        bend.append(np.max(np.abs(chord[0] * rel[:, 1] - chord[1] * rel[:, 0])) / L**2)
        tort.append(np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=1)) / L)
    assert np.median(bend) > 0.05  # not straight lines
    assert np.median(tort) < 2.0  # not random-walk jitter


# ------------------------------------------------------------------ windows
def test_poses_in_weights_and_window():
    tr = _ramp()
    start, end = 0.0123, 0.0456  # not on sample times
    poses, w = tr.poses_in((start, end))
    assert w.shape == (poses.shape[0],)
    assert np.sum(w) == pytest.approx(1.0, rel=1e-12)
    assert np.all(w > 0)
    assert np.all((poses[:, 0] > start) & (poses[:, 0] < end))
    assert np.sum(w * poses[:, 0]) == pytest.approx(0.5 * (start + end), rel=1e-12)
    assert poses.shape[0] == math.ceil((end - start) / tr.dt)


def test_poses_in_whole_span_and_tiny_window():
    tr = _ramp()
    poses, w = tr.poses_in(tr.span)
    assert poses.shape[0] == len(tr) - 1
    p1, w1 = tr.poses_in((0.05, 0.05 + 1e-6))
    assert p1.shape == (1, 3) and w1[0] == 1.0
    assert p1[0, 0] == pytest.approx(0.05 + 0.5e-6)


def test_equal_windows_equal_mdfs_disjoint_windows_differ(rig):
    tr = scale_to_blur(shake_trajectory(0.2, rng=1), (0.0, 0.1), rig.narrow, 6.0)
    grid = pose_grid(rig, 8.0)
    a = mdf_from_trajectory(tr, (0.01, 0.06), grid)
    b = mdf_from_trajectory(tr, (0.01, 0.06), grid)
    c = mdf_from_trajectory(tr, (0.06, 0.1), grid)
    assert np.array_equal(a, b)
    assert np.abs(a - c).sum() > 1.0


def test_extent_px_formula():
    t = np.linspace(0.0, 1.0, 11)
    rv = np.zeros((11, 3))
    rv[:, 0] = 0.003 * t
    rv[:, 1] = -0.004 * t
    rv[:, 2] = 0.001 * t
    tr = Trajectory(t, rv)
    p, _ = tr.poses_in((0.0, 1.0))
    last = p[-1]
    expected = math.hypot(100 * last[0], 100 * last[1]) + 50 * abs(last[2])
    assert tr.extent_px((0.0, 1.0), 100.0, 50.0) == pytest.approx(expected, rel=1e-12)


def test_scale_to_blur_hits_extent(rig):
    tr = shake_trajectory(0.2, rng=5)
    for lens, blur in ((rig.narrow, 7.5), (rig.wide, 2.0)):
        out = scale_to_blur(tr, (0.03, 0.15), lens, blur)
        r = 0.5 * math.hypot(lens.width, lens.height)
        assert out.extent_px((0.03, 0.15), lens.focal_px, r) == pytest.approx(blur, rel=1e-6)
    # window=None uses the lens's exposure
    out = scale_to_blur(tr, None, rig.wide, 3.0)
    r = 0.5 * math.hypot(rig.wide.width, rig.wide.height)
    assert out.extent_px(rig.wide.exposure, rig.wide.focal_px, r) == pytest.approx(3.0, rel=1e-6)


def test_mean_pose_and_centred_put_a_window_mean_at_the_identity():
    tr = _ramp()  # rotvec x = t
    np.testing.assert_allclose(tr.mean_pose((0.02, 0.06)), [0.04, 0.0, 0.0], atol=1e-12)
    c = tr.centred((0.02, 0.06))
    np.testing.assert_array_equal(c.times, tr.times)
    np.testing.assert_allclose(c.mean_pose((0.02, 0.06)), 0.0, atol=1e-12)
    # the motion is unchanged: only the reference moves
    np.testing.assert_allclose(np.diff(c.rotvecs, axis=0), np.diff(tr.rotvecs, axis=0))
    shake = shake_trajectory(0.1, rng=2)
    np.testing.assert_allclose(shake.centred((0.0, 0.05)).mean_pose((0.0, 0.05)), 0, atol=1e-12)


def test_scaled_multiplies_rotvecs():
    tr = shake_trajectory(0.1, rng=2)
    assert np.array_equal(tr.scaled(2.5).rotvecs, tr.rotvecs * 2.5)
    assert np.array_equal(tr.scaled(2.5).times, tr.times)


# --------------------------------------------------------------------- MDFs
@pytest.mark.parametrize("window", [(0.0, 0.05), (0.02, 0.07), (0.0137, 0.0911)])
def test_mdf_sums_to_one_and_keeps_mean_pose(rig, window):
    tr = scale_to_blur(shake_trajectory(0.1, rng=7), (0.0, 0.1), rig.narrow, 5.0)
    grid = pose_grid(rig, 7.0)
    mdf = mdf_from_trajectory(tr, window, grid)
    poses, w = tr.poses_in(window)
    assert mdf.shape == (len(grid),)
    assert np.all(mdf >= 0)
    assert mdf.sum() == pytest.approx(1.0, rel=1e-12)
    np.testing.assert_allclose(mdf @ grid.poses, w @ poses, rtol=1e-9, atol=1e-15)
    np.testing.assert_array_equal(mdf, splat_to_grid(poses, w, grid))


def test_mdf_nearest_mode(rig):
    tr = scale_to_blur(shake_trajectory(0.1, rng=7), (0.0, 0.1), rig.narrow, 5.0)
    mdf = mdf_from_trajectory(tr, (0.0, 0.1), pose_grid(rig, 7.0), mode="nearest")
    assert mdf.sum() == pytest.approx(1.0)


def test_static_trajectory_gives_delta(rig):
    tr = Trajectory(np.linspace(0, 0.1, 11), np.zeros((11, 3)))
    grid = pose_grid(rig, 3.0)
    np.testing.assert_allclose(mdf_from_trajectory(tr, (0.0, 0.1), grid), grid.delta(), atol=1e-12)


def test_mdf_warns_when_weight_leaves_grid(rig):
    tr = scale_to_blur(shake_trajectory(0.1, rng=7), (0.0, 0.1), rig.narrow, 12.0)
    with pytest.warns(UserWarning, match=r"fell outside the pose grid"):
        mdf = mdf_from_trajectory(tr, (0.0, 0.1), pose_grid(rig, 2.0))
    assert mdf.sum() < 0.99
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        mdf_from_trajectory(tr, (0.0, 0.1), pose_grid(rig, 14.0))


# ---------------------------------------------------------------------- I/O
def test_npz_round_trip(tmp_path):
    tr = shake_trajectory(0.1, rng=9)
    path = tmp_path / "traj.npz"
    np.savez(path, **tr.to_npz_dict())
    with np.load(path) as d:
        back = Trajectory.from_npz_dict(d)
    assert np.array_equal(back.times, tr.times)
    assert np.array_equal(back.rotvecs, tr.rotvecs)


def test_arrays_are_read_only():
    tr = shake_trajectory(0.05, rng=0)
    with pytest.raises(ValueError, match="read-only"):
        tr.rotvecs[0, 0] = 1.0


# ------------------------------------------------------------------- errors
@pytest.mark.parametrize(
    ("times", "rotvecs", "match"),
    [
        (np.zeros(1), np.zeros((1, 3)), r"T >= 2, got shape \(1,\)"),
        (np.zeros((3, 1)), np.zeros((3, 3)), r"\(T,\) array"),
        (np.arange(3.0), np.zeros((3, 2)), r"shape \(3, 3\), got \(3, 2\)"),
        (np.array([0.0, np.nan, 2.0]), np.zeros((3, 3)), "times must be finite"),
        (np.arange(3.0), np.full((3, 3), np.inf), "rotvecs must be finite"),
        (np.array([0.0, 1.0, 1.0]), np.zeros((3, 3)), "strictly increasing"),
        (np.array([0.0, 1.0, 3.0]), np.zeros((3, 3)), "uniformly spaced"),
    ],
)
def test_trajectory_validation(times, rotvecs, match):
    with pytest.raises(ValueError, match=match):
        Trajectory(times, rotvecs)


@pytest.mark.parametrize(
    ("window", "match"),
    [
        ((0.05, 0.05), "end must be after start"),
        ((0.06, 0.05), "end must be after start"),
        ((-0.01, 0.05), r"inside the trajectory's span \[0, 0.1\]"),
        ((0.05, 0.2), "inside the trajectory's span"),
        ((0.0, np.nan), "window must be finite"),
        ((0.0, 0.01, 0.02), r"window must be \(start, end\)"),
    ],
)
def test_poses_in_errors(window, match):
    with pytest.raises(ValueError, match=match):
        _ramp().poses_in(window)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"duration": 0.0}, "duration must be > 0"),
        ({"duration": 0.1, "rate_hz": -1.0}, "rate_hz must be > 0"),
        ({"duration": 0.1, "drift_tau_s": 0.0}, "drift_tau_s must be > 0"),
        ({"duration": 0.1, "drift_speed_dps": -1.0}, "drift_speed_dps must be >= 0"),
        ({"duration": 0.1, "roll_ratio": np.nan}, "roll_ratio must be >= 0"),
        ({"duration": 0.1, "tremor_speed_dps": -0.1}, "tremor_speed_dps must be >= 0"),
        ({"duration": 0.1, "tremor_band_hz": (12.0, 8.0)}, "low <= high"),
    ],
)
def test_shake_trajectory_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        shake_trajectory(**kwargs, rng=0)


def test_other_errors(rig):
    tr = _ramp()
    static = Trajectory(tr.times, np.zeros_like(tr.rotvecs))
    with pytest.raises(ValueError, match="does not move during the window"):
        scale_to_blur(static, (0.0, 0.05), rig.narrow, 3.0)
    with pytest.raises(ValueError, match="blur_px must be >= 0"):
        scale_to_blur(tr, (0.0, 0.05), rig.narrow, -1.0)
    with pytest.raises(ValueError, match="focal_px must be > 0"):
        tr.extent_px((0.0, 0.05), 0.0, 10.0)
    with pytest.raises(ValueError, match="half_diagonal_px must be >= 0"):
        tr.extent_px((0.0, 0.05), 10.0, -1.0)
    with pytest.raises(ValueError, match="scale factor must be finite"):
        tr.scaled(np.inf)
    with pytest.raises(TypeError, match="grid must be a dualdeblur.poses.PoseGrid"):
        mdf_from_trajectory(tr, (0.0, 0.05), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="mode must be 'linear' or 'nearest'"):
        mdf_from_trajectory(tr, (0.0, 0.05), PoseGrid(np.ones(3), np.zeros((1, 3))), mode="x")
    with pytest.raises(ValueError, match="missing 'rotvecs'"):
        Trajectory.from_npz_dict({"times": tr.times})
