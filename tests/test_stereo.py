import cv2
import numpy as np
import pytest

from dualdeblur.camera import Lens, Rig
from dualdeblur.colour import grey
from dualdeblur.solve.depth import estimate_depth
from dualdeblur.solve.stereo import (
    StereoMatch,
    guided_filter,
    match_sgbm,
    rectifying_affine,
    weighted_median_disparity,
)
from dualdeblur.synth import simulate


def texture(h, w, seed=0):
    """A smooth random grey texture: bicubic zoom (x4) of a random image."""
    rng = np.random.default_rng(seed)
    small = rng.random((h // 4, w // 4)).astype(np.float32)
    return np.clip(cv2.resize(small, (w, h), interpolation=cv2.INTER_CUBIC), 0, 1)


def shift(img, dx, dy):
    """``out(x) = img(x - (dx, dy))`` (bilinear, reflected borders)."""
    h, w = img.shape[:2]
    M = np.float64([[1, 0, dx], [0, 1, dy]])
    return cv2.warpAffine(img, M, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)


def equal_rig(baseline=(0.02, 0.0, 0.0), w=64, h=48, f=80.0):
    return Rig(
        Lens(w, h, f, name="narrow"), Lens(w, h, f, name="wide"), baseline=np.asarray(baseline)
    )


# ----------------------------------------------------------------------- rectification
@pytest.mark.parametrize(
    ("direction", "size"),
    [((1, 0), (64, 48)), ((-1, 0), (64, 48)), ((0, 1), (48, 64)), ((0, -2), (48, 64))],
)
def test_rectifying_affine_turns_the_baseline_to_plus_x_exactly(direction, size):
    A, got = rectifying_affine(direction, (48, 64))
    assert got == size
    u = np.asarray(direction, float) / np.hypot(*direction)
    assert np.allclose(A[:, :2] @ u, [1.0, 0.0])
    # integer pixels land on integer pixels inside the canvas
    ys, xs = np.mgrid[0:48, 0:64]
    q = A @ np.stack([xs.ravel(), ys.ravel(), np.ones(xs.size)])
    assert np.allclose(q, np.round(q)) and q.min() == 0
    assert q[0].max() == size[0] - 1 and q[1].max() == size[1] - 1


def test_rectifying_affine_oblique_canvas_holds_the_grid():
    A, (w, h) = rectifying_affine((1, 1), (48, 64))
    corners = np.array([[0, 63, 0, 63], [0, 0, 47, 47], [1, 1, 1, 1]], float)
    q = A @ corners
    assert q.min() >= -1e-9 and q[0].max() <= w - 1 + 1e-9 and q[1].max() <= h - 1 + 1e-9
    assert np.allclose(A[:, :2] @ (np.array([1, 1]) / np.sqrt(2)), [1, 0])


def test_rectifying_affine_zero_direction():
    with pytest.raises(ValueError, match=r"nonzero \(2,\) vector, got \(0, 0\)"):
        rectifying_affine((0, 0), (48, 64))


# ----------------------------------------------------------------------- matching
@pytest.mark.parametrize("baseline", [(0.03, 0, 0), (-0.03, 0, 0), (0, 0.03, 0), (0.02, 0.02, 0)])
def test_match_sgbm_recovers_a_fronto_parallel_plane(baseline):
    rig = equal_rig(baseline)
    d = rig.narrow.focal_px * np.asarray(baseline[:2]) / 1.0  # plane at 1 m
    wide = texture(48, 64, seed=4)
    narrow = shift(wide, d[0], d[1])  # L_n(y) = L_w(y - d)
    m = match_sgbm(narrow, wide, rig, (0.5, 6.0))
    assert isinstance(m, StereoMatch)
    assert m.disparity.shape == (48, 64) and m.disparity.dtype == np.float32
    assert m.consistent.shape == (48, 64) and m.consistent.dtype == bool
    inner = np.s_[6:-6, 6:-6]
    assert np.median(m.disparity[inner]) == pytest.approx(np.hypot(*d), abs=0.05)
    assert m.consistent[inner].mean() > 0.9
    assert m.disparity.min() >= 0.5 and m.disparity.max() <= 6.0


def two_plane_capture():
    """96x128 narrow-narrow views of a near square (0.5 m) on a far plane (2 m), 4 cm baseline."""
    img = np.stack([texture(192, 256, seed=s) for s in (0, 1, 2)], axis=-1)
    dep = np.full((192, 256), 2.0, np.float32)
    dep[60:132, 88:168] = 0.5
    return simulate(img, dep, config="narrow-narrow", rng=0, noise=0, baseline=(0.04, 0, 0))


def test_sgbm_depth_recovers_two_planes_and_their_edges():
    cap = two_plane_capture()
    t = cap.truth
    ok = ~t.masks["disoccluded_narrow"]
    ok[:, :8] = False  # narrow pixels left of the wide view's border (d = 3.8-15 px)
    est = estimate_depth(t.narrow, t.wide, cap.rig, matcher="sgbm")
    rel = np.abs(est.narrow - t.depth_narrow) / t.depth_narrow
    assert np.median(rel[ok]) < 0.01
    assert np.mean(rel[ok] > 0.05) < 0.05  # bad pixels (flow: ~0.10)
    # the square's left and right edges, row by row: 90 % within 1 px of the truth (flow: ~10 %)
    rows = np.arange(t.depth_narrow.shape[0])
    rows = rows[(t.depth_narrow < 1.0).any(axis=1)][3:-3]
    off = []
    for r in rows:
        true_cols = np.flatnonzero(t.depth_narrow[r] < 1.0)
        got_cols = np.flatnonzero(est.narrow[r] < 1.0)
        off += [got_cols.min() - true_cols.min(), got_cols.max() - true_cols.max()]
    assert np.mean(np.abs(off) <= 1) > 0.9
    assert np.max(np.abs(off)) <= 4
    # the flow smooths the same edges
    flow = estimate_depth(t.narrow, t.wide, cap.rig, matcher="flow")
    rel_flow = np.abs(flow.narrow - t.depth_narrow) / t.depth_narrow
    assert np.mean(rel[ok] > 0.05) < 0.5 * np.mean(rel_flow[ok] > 0.05)


def test_sgbm_occlusion_is_filled_with_the_background():
    cap = two_plane_capture()
    t = cap.truth
    est = estimate_depth(t.narrow, t.wide, cap.rig, matcher="sgbm")
    occ = t.masks["disoccluded_narrow"]
    occ[:, :12] = False  # the left border strip has no wide pixel either
    assert occ.sum() > 50
    assert np.median(est.narrow[occ]) == pytest.approx(2.0, rel=0.05)  # background, not 0.5 m
    assert est.confidence[occ].mean() < 0.5 < est.confidence[~t.masks["disoccluded_narrow"]].mean()


def test_sgbm_on_a_small_narrow_wide_pair():
    """Coarse pipeline scales: a 64x48 narrow-wide pair with a 3 cm baseline."""
    img = np.stack([texture(96, 128, seed=s) for s in (0, 1, 2)], axis=-1)
    dep = np.full((96, 128), 2.0, np.float32)
    dep[30:66, 44:84] = 0.5
    cap = simulate(img, dep, config="narrow-wide", rng=0, noise=0, baseline=(0.03, 0, 0))
    t = cap.truth
    est = estimate_depth(t.narrow, t.wide, cap.rig, matcher="sgbm")
    ok = ~t.masks["disoccluded_narrow"]
    rel = np.abs(est.narrow - t.depth_narrow)[ok] / t.depth_narrow[ok]
    assert np.median(rel) < 0.05
    assert np.all(np.isfinite(est.narrow)) and np.all(np.isfinite(est.wide))
    assert est.confidence.dtype == np.float32
    assert est.confidence.min() >= 0 and est.confidence.max() <= 1


def test_sgbm_grey_and_rgb_agree():
    cap = two_plane_capture()
    t = cap.truth
    rgb = estimate_depth(t.narrow, t.wide, cap.rig, matcher="sgbm")
    g = estimate_depth(grey(t.narrow), grey(t.wide), cap.rig, matcher="sgbm")
    np.testing.assert_array_equal(rgb.narrow, g.narrow)


# ----------------------------------------------------------------------- edge-aware filters
def two_region_scene(h=48, w=64, edge_col=27.0, seed=0):
    """A grey image dark left / bright right of a wavy edge, and the disparity of that edge.

    The disparity (3 px far, 9 px near) is taken with its edge moved 1 px into the
    near region (the fattening of a 3x3 matching block), plus noise and 5 %
    outliers: the filter must move it back.
    """
    rng = np.random.default_rng(seed)
    rows = np.arange(h)[:, None]
    cols = np.arange(w)[None, :]
    edge = edge_col + 3.0 * np.sin(rows / 7.0)  # column of the edge in each row
    near = cols >= np.round(edge)
    img = np.where(near, 0.8, 0.2) + 0.02 * rng.standard_normal((h, w))
    bad_near = cols >= np.round(edge) + 1  # the matcher's edge, 1 px off
    d = np.where(bad_near, 9.0, 3.0) + 0.1 * rng.standard_normal((h, w))
    out = rng.random((h, w)) < 0.05
    d[out] = rng.uniform(3.0, 9.0, out.sum())
    return img.astype(np.float32), d.astype(np.float32), near


def test_guided_filter_keeps_constants_and_the_guide_itself():
    rng = np.random.default_rng(1)
    guide = rng.random((48, 64)).astype(np.float32)
    const = np.full((48, 64, 2), (3.0, -1.0), np.float32)
    np.testing.assert_allclose(guided_filter(guide, const, 2, 1e-3), const, rtol=1e-5)
    # p = I: a -> var / (var + eps) -> 1 as eps -> 0
    np.testing.assert_allclose(guided_filter(guide, guide, 2, 1e-8), guide, atol=1e-3)
    # one channel of a stack equals the 2-D call
    stack = rng.random((48, 64, 3)).astype(np.float32)
    np.testing.assert_allclose(
        guided_filter(guide, stack, 3, 1e-2)[..., 1],
        guided_filter(guide, stack[..., 1], 3, 1e-2),
        rtol=1e-5,
        atol=1e-6,
    )


def test_guided_filter_stops_at_guide_edges():
    img, _, near = two_region_scene()
    step = near.astype(np.float32)
    box = cv2.blur(step, (7, 7))
    got = guided_filter(img, step, 3, 1e-3)
    assert np.abs(got - step).max() < 0.15 < 0.4 < np.abs(box - step).max()


def test_weighted_median_moves_the_depth_edge_onto_the_image_edge():
    img, d, near = two_region_scene()
    got = weighted_median_disparity(d, img)
    # per row, the first column of the near region: exact on >= 90 % of the edge
    # (the input: on none), within 1 px on >= 95 %
    true_edge = near.argmax(axis=1)
    got_edge = (got > 6.0).argmax(axis=1)
    assert np.mean((d > 6.0).argmax(axis=1) == true_edge) < 0.1
    assert np.mean(got_edge == true_edge) >= 0.9
    assert np.mean(np.abs(got_edge - true_edge) <= 1) >= 0.95
    # inside the regions the median keeps the level and removes the outliers
    inner_far = ~near & (np.arange(64)[None, :] < true_edge[:, None] - 4)
    assert np.abs(got[inner_far] - 3.0).max() < 0.5
    assert np.abs(np.median(got[inner_far]) - 3.0) < 0.05


def test_weighted_median_keeps_a_sub_pixel_constant_and_follows_weights():
    rng = np.random.default_rng(2)
    guide = rng.random((40, 56)).astype(np.float32)
    d = np.full((40, 56), 4.37, np.float32)
    d[:, 30:] = 7.81
    flat = weighted_median_disparity(np.full((40, 56), 4.37, np.float32), guide)
    np.testing.assert_allclose(flat, 4.37, atol=1e-6)
    # a uniform guide: a plain weighted median; zero-weight columns are overruled
    wrong = d.copy()
    wrong[:, 10:14] = 9.0
    w = np.ones_like(d)
    w[:, 10:14] = 0.0
    got = weighted_median_disparity(wrong, np.full_like(d, 0.5), w, radius_px=3)
    np.testing.assert_allclose(got[:, 10:14], 4.37, atol=0.02)


def test_filter_errors():
    img = np.zeros((48, 64), np.float32)
    with pytest.raises(ValueError, match=r"same H, W; got \(48, 64\) and \(48, 60\)"):
        guided_filter(img, np.zeros((48, 60)), 2, 1e-3)
    with pytest.raises(ValueError, match="radius_px must be an integer >= 1, got 0"):
        guided_filter(img, img, 0, 1e-3)
    with pytest.raises(ValueError, match="eps must be finite and > 0, got 0"):
        guided_filter(img, img, 2, 0.0)
    with pytest.raises(ValueError, match=r"one shape, got \(48, 64\) and \(48, 60\)"):
        weighted_median_disparity(img, np.zeros((48, 60)))
    with pytest.raises(ValueError, match="disparity has NaN or inf"):
        weighted_median_disparity(np.full((48, 64), np.nan), img)
    with pytest.raises(ValueError, match="step_px must be finite and > 0 pixels, got 0"):
        weighted_median_disparity(img, img, step_px=0.0)
    with pytest.raises(ValueError, match="max_bins must be an integer >= 4, got 2"):
        weighted_median_disparity(img, img, max_bins=2)
    with pytest.raises(ValueError, match=r"weight must have the disparity's shape \(48, 64\)"):
        weighted_median_disparity(img, img, np.ones((4, 4)))
    with pytest.raises(ValueError, match="weight must be finite, >= 0 and not all zero"):
        weighted_median_disparity(img, img, np.zeros((48, 64)))


# ----------------------------------------------------------------------- errors
def test_match_sgbm_errors():
    rig = equal_rig()
    img = np.zeros((48, 64), np.float32)
    with pytest.raises(ValueError, match=r"narrow \(48, 64\), wide \(48, 64\) .* got \(48, 60\)"):
        match_sgbm(np.zeros((48, 60)), img, rig, (0.0, 4.0))
    with pytest.raises(ValueError, match=r"d_lo < d_hi, got \(4, 4\)"):
        match_sgbm(img, img, rig, (4.0, 4.0))
    with pytest.raises(ValueError, match=r"finite pixels .* got \(0, inf\)"):
        match_sgbm(img, img, rig, (0.0, np.inf))
    with pytest.raises(ValueError, match="match_sgbm needs a baseline"):
        match_sgbm(img, img, equal_rig((0, 0, 0)), (0.0, 4.0))


def test_unknown_matcher(small_rig):
    img = np.zeros((48, 64), np.float32)
    with pytest.raises(ValueError, match="matcher must be one of auto, sgbm, flow, got 'bm'"):
        estimate_depth(img, img, small_rig, matcher="bm")
