import copy
import math
import re

import numpy as np
import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dualdeblur.camera import (
    FOCAL_RANGE_DIAGONALS,
    FULL_FRAME_DIAGONAL_MM,
    MAX_COR_M,
    MAX_SIDE_PX,
    Lens,
    Rig,
    RigError,
    check_image_matches,
    focal_px_from_mm35,
    mm35_from_focal_px,
    read_rig,
    write_rig,
)


def test_focal_from_35mm_equivalent_uses_the_diagonal():
    f = focal_px_from_mm35(52.0, 4000, 3000)
    assert f == pytest.approx(52.0 * 5000 / FULL_FRAME_DIAGONAL_MM)
    assert mm35_from_focal_px(f, 4000, 3000) == pytest.approx(52.0)
    assert FULL_FRAME_DIAGONAL_MM == pytest.approx(43.2666, abs=1e-4)


def test_lens_defaults_and_K():
    lens = Lens(64, 48, 50.0)
    assert lens.principal_point == (31.5, 23.5)
    K = lens.K
    assert K[0, 0] == K[1, 1] == 50.0 and K[0, 2] == 31.5 and K[1, 2] == 23.5
    assert lens.shape == (48, 64)


def test_scaled_lens_keeps_pixel_centre_convention():
    lens = Lens(64, 48, 50.0)
    half = lens.scaled(0.5)
    assert (half.width, half.height) == (32, 24)
    assert half.focal_px == pytest.approx(25.0)
    assert half.principal_point == pytest.approx((15.5, 11.5))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(width=64, height=48, focal_px=0.0), r"focal_px must be > 0"),
        (dict(width=64, height=48, focal_px=-3.0), r"focal_px must be > 0"),
        (dict(width=0, height=48, focal_px=10.0), r"width must be a positive integer"),
        (dict(width=64, height=48, focal_px=10.0, exposure=(0.1, 0.1)), r"exposure end"),
        (dict(width=64, height=48, focal_px=np.nan), r"focal_px must be finite"),
    ],
)
def test_impossible_lens_is_refused(kwargs, match):
    with pytest.raises(RigError, match=match):
        Lens(name="narrow", **kwargs)


def test_baseline_with_z_component_is_refused():
    lens = Lens(64, 48, 50.0)
    with pytest.raises(RigError, match=r"baseline must have no z component"):
        Rig(lens, lens, baseline=np.array([0.01, 0.0, 0.002]))
    with pytest.raises(RigError, match=r"cor must be three numbers \[x, y, z\] \(metres\)"):
        Rig(lens, lens, cor=np.array([0.0, 0.0]))


def test_toml_round_trip(tmp_path, small_rig):
    path = write_rig(small_rig, tmp_path / "rig.toml")
    rig = read_rig(path)
    assert rig.narrow == small_rig.narrow and rig.wide == small_rig.wide
    np.testing.assert_allclose(rig.baseline, small_rig.baseline)
    np.testing.assert_allclose(rig.cor, small_rig.cor)


def test_toml_accepts_35mm_equivalent(tmp_path):
    p = tmp_path / "rig.toml"
    p.write_text(
        "baseline = [0.01, 0, 0]\n"
        "[narrow]\nwidth = 400\nheight = 300\nfocal_mm35 = 52\n"
        "[wide]\nwidth = 400\nheight = 300\nfocal_mm35 = 26\nexposure = [0.01, 0.04]\n"
    )
    rig = read_rig(p)
    assert rig.narrow.focal_px == pytest.approx(52 * 500 / FULL_FRAME_DIAGONAL_MM)
    assert rig.narrow.focal_px == pytest.approx(2 * rig.wide.focal_px)
    assert rig.wide.exposure == (0.01, 0.04)
    assert rig.max_focal_px == rig.narrow.focal_px


@pytest.mark.parametrize(
    "text, match",
    [
        (
            "[narrow]\nwidth=4\nheight=3\nfocal_px=-1\n[wide]\nwidth=4\nheight=3\nfocal_px=2\n",
            r"rig.toml: narrow.focal_px must be > 0",
        ),
        ("[narrow]\nwidth=4\nheight=3\nfocal_px=1\n", r"rig has no \[wide\] table"),
        (
            "[narrow]\nwidth=4\nheight=3\nfocal_px=1\nfocal_mm35=2\n[wide]\nwidth=4\nheight=3\n"
            "focal_px=2\n",
            r"exactly one of focal_px or focal_mm35",
        ),
        (
            "[narrow]\nwidth=4\nheight=3\nfocal_px=1\nexposure=[0.2, 0.1]\n[wide]\nwidth=4\n"
            "height=3\nfocal_px=2\n",
            r"narrow.exposure end must be after start",
        ),
        (
            "baseline=[0.01, 0, 0.01]\n[narrow]\nwidth=4\nheight=3\nfocal_px=1\n[wide]\nwidth=4\n"
            "height=3\nfocal_px=2\n",
            r"baseline must have no z component",
        ),
        (
            "[narrow]\nwidth=4\nheight=3\nfocal=1\n[wide]\nwidth=4\nheight=3\nfocal_px=2\n",
            r"unknown field narrow.focal",
        ),
        (
            "[narrow]\nheight=3\nfocal_px=1\n[wide]\nwidth=4\nheight=3\nfocal_px=2\n",
            r"narrow.width is missing",
        ),
        ("this is = not toml [", r"not a valid TOML file"),
    ],
)
def test_bad_rig_files_name_the_file_and_field(tmp_path, text, match):
    p = tmp_path / "rig.toml"
    p.write_text(text)
    with pytest.raises(RigError, match=match):
        read_rig(p)


def test_missing_rig_file(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"no such rig file"):
        read_rig(tmp_path / "nope.toml")


def test_image_size_that_contradicts_the_rig():
    lens = Lens(64, 48, 50.0, name="wide")
    check_image_matches(lens, (48, 64, 3))
    with pytest.raises(RigError, match=r"image is 48x64 pixels but the rig's wide lens is 64x48"):
        check_image_matches(lens, (64, 48))


def test_rig_scaled_keeps_metric_quantities(small_rig):
    r2 = small_rig.scaled(0.5)
    assert r2.narrow.width == 32 and r2.wide.height == 24
    np.testing.assert_array_equal(r2.cor, small_rig.cor)
    assert r2.narrow.focal_px == pytest.approx(40.0)
    assert math.isclose(r2.max_focal_px, 40.0)


# ----------------------------------------------------------------------- every field checked
_RIG = (
    "{top}[narrow]\nwidth = 370\nheight = 250\nfocal_px = 536.0\n{narrow}\n"
    "[wide]\nwidth = 370\nheight = 250\nfocal_mm35 = 26.0\n"
)


@pytest.mark.parametrize(
    "top, narrow, match",
    [
        (
            "",
            "exposure = 0.05",
            r"narrow.exposure must be \[start, end\] seconds \(two numbers\), "
            r"got 0.05$",
        ),
        ("", 'exposure = [0, "0.05"]', r"narrow.exposure must be .* got \[0, \"0.05\"\]$"),
        ("", "exposure = [0, 1, 2]", r"narrow.exposure must be \[start, end\]"),
        (
            "",
            "principal_point = 47.5",
            r"narrow.principal_point must be \[cx, cy\] pixels "
            r"\(two numbers\), got 47.5$",
        ),
        (
            "",
            "principal_point = [1e5, 3]",
            r"narrow.principal_point \[100000, 3\] is more than "
            r"one image size off the 370x250 image \(cx in \[-370, 740\]",
        ),
        (
            'baseline = "0.015 0 0"\n',
            "",
            r"baseline must be three numbers \[x, y, z\] "
            r"\(metres\), got \"0.015 0 0\"$",
        ),
        ("baseline = [0.015, 0]\n", "", r"baseline must be three numbers .* got \[0.015, 0\]$"),
        ("baseline = [true, 0, 0]\n", "", r"baseline must be three numbers .* got \[true, 0, 0\]"),
        (
            "baseline = [5.0, 0, 0]\n",
            "",
            r"baseline \[5.0, 0.0, 0.0\] is 5 m long; .* at most 1 m",
        ),
        ('cor = ["0", 0, 0]\n', "", r"cor must be three numbers .* got \[\"0\", 0, 0\]$"),
        ("cor = [0, 0, 100]\n", "", r"cor \[0.0, 0.0, 100.0\] m is 100 m from the wide lens"),
        ("cor = [0, nan, 0]\n", "", r"cor must be finite, got \[0, nan, 0\]$"),
        ("", "", None),  # the valid rig
    ],
)
def test_every_rig_field_is_checked_by_type_and_range(tmp_path, top, narrow, match):
    p = tmp_path / "rig.toml"
    p.write_text(_RIG.format(top=top, narrow=narrow))
    if match is None:
        assert read_rig(p).narrow.focal_px == 536.0
        return
    with pytest.raises(RigError, match=rf"^{re.escape(str(p))}: {match}"):
        read_rig(p)


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("width", '"370"', r"narrow.width must be a positive integer \(pixels\), got \"370\"$"),
        ("width", "370.0", r"narrow.width must be a positive integer \(pixels\), got 370.0$"),
        ("width", "true", r"narrow.width must be a positive integer \(pixels\), got true$"),
        ("width", "40000", r"narrow.width must be at most 32766 pixels, got 40000$"),
        ("focal_px", '"536"', r"narrow.focal_px must be a number \(pixels\), got \"536\"$"),
        ("focal_px", "inf", r"narrow.focal_px must be finite, got inf$"),
        ("focal_px", "0", r"narrow.focal_px must be > 0, got 0$"),
        (
            "focal_px",
            "1e-4",
            r"narrow.focal_px = 0.0001 is outside 22.3-44654.2 px \(0.05x to "
            r"100x the 370x250 image's diagonal\)",
        ),
        ("focal_px", "1e300", r"narrow.focal_px = 1e\+300 is outside 22.3-44654.2 px"),
        ("focal_mm35", "[52]", r"narrow.focal_mm35 must be a number \(mm\), got \[52\]$"),
        ("focal_mm35", "1e-4", r"narrow.focal_mm35 = 0.0001 is outside 2.16-4327 mm"),
    ],
)
def test_rig_numbers_are_numbers_in_range(tmp_path, field, value, match):
    text = _RIG.format(top="", narrow="")
    key = "width = 370" if field == "width" else "focal_px = 536.0"
    p = tmp_path / "rig.toml"
    p.write_text(text.replace(key, f"{field} = {value}", 1))
    with pytest.raises(RigError, match=rf"^{re.escape(str(p))}: {match}"):
        read_rig(p)


def test_the_api_refuses_strings_where_numbers_belong():
    with pytest.raises(RigError, match=r"lens.focal_px must be a number \(pixels\), got \"50\""):
        Lens(64, 48, "50")
    with pytest.raises(RigError, match=r"narrow.exposure must be .* got \[\"0\", \"1\"\]"):
        Lens(64, 48, 50.0, exposure=("0", "1"), name="narrow")
    lens = Lens(64, 48, 50.0)
    with pytest.raises(RigError, match=r"baseline must be three numbers .* got \"0.01 0 0\""):
        Rig(lens, lens, baseline="0.01 0 0")
    # numpy numbers and arrays are numbers
    rig = Rig(Lens(np.int64(64), 48, np.float32(50.0)), lens, baseline=np.array([0.01, 0, 0]))
    assert rig.narrow.width == 64 and isinstance(rig.narrow.width, int)


# ----------------------------------------------------------------------- property test
_FIELDS = ["width", "height", "focal_px", "focal_mm35", "principal_point", "exposure"]
_ints = st.integers(min_value=-(2**63), max_value=2**63 - 1)
_scalars = st.one_of(
    st.integers(min_value=-5, max_value=600),
    _ints,
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-1.0, max_value=1000.0),
    st.text(max_size=8),
    st.booleans(),
    st.just("0.015 0 0"),
)
_values = st.recursive(
    _scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4),
        st.dictionaries(st.sampled_from([*_FIELDS, "x"]), inner, max_size=3),
    ),
    max_leaves=8,
)
#: A valid rig document; each field of a drawn document is this, junk, or absent.
_VALID = {
    "baseline": [0.015, 0.0, 0.0],
    "cor": [0.0, 0.08, -0.12],
    "narrow": {"width": 370, "height": 250, "focal_px": 536.0, "exposure": [0.0, 0.05]},
    "wide": {
        "width": 370,
        "height": 250,
        "focal_mm35": 26.0,
        "principal_point": [184.5, 124.5],
        "exposure": [0.01, 0.04],
    },
}
_plausible = st.one_of(
    st.integers(min_value=-2, max_value=50000),
    st.floats(min_value=-10.0, max_value=1e5),
    st.lists(st.floats(min_value=-500.0, max_value=1000.0), min_size=2, max_size=3),
)


#: What a drawn document may change: a top-level field, a lens field, a field added.
_PATHS = [
    *[(k,) for k in _VALID],
    *[(k, f) for k in ("narrow", "wide") for f in _VALID[k]],
    ("narrow", "focal_mm35"),
    ("wide", "focal_px"),
    ("narrow", "focal"),
    ("junk",),
]


@st.composite
def _documents(draw):
    """The valid rig with up to three fields removed, added or set to junk or numbers."""
    doc = copy.deepcopy(_VALID)
    for path in draw(st.lists(st.sampled_from(_PATHS), max_size=3)):
        *tables, key = path
        target = doc
        for t in tables:
            target = target.get(t)
        if not isinstance(target, dict):
            continue
        action = draw(st.sampled_from(["junk", "plausible", "absent"]))
        if action == "absent":
            target.pop(key, None)
        else:
            target[key] = draw(_values if action == "junk" else _plausible)
    return doc


@settings(
    max_examples=200,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(doc=_documents())
def test_read_rig_returns_a_valid_rig_or_raises_rig_error(tmp_path, doc):
    """Any TOML document: a rig that holds every documented invariant, or one RigError."""
    p = tmp_path / "rig.toml"
    p.write_text(tomli_w.dumps(doc))
    try:
        rig = read_rig(p)
    except RigError as exc:
        msg = str(exc)
        assert msg.startswith(f"{p}: ") and "\n" not in msg, msg
        return
    for lens in (rig.narrow, rig.wide):
        assert isinstance(lens.width, int) and 1 <= lens.width <= MAX_SIDE_PX
        assert isinstance(lens.height, int) and 1 <= lens.height <= MAX_SIDE_PX
        lo, hi = FOCAL_RANGE_DIAGONALS
        assert lo <= lens.focal_px / math.hypot(lens.width, lens.height) <= hi
        assert all(math.isfinite(v) for v in (*lens.principal_point, *lens.exposure))
        assert lens.exposure[1] > lens.exposure[0]
    assert rig.baseline.shape == rig.cor.shape == (3,) and rig.baseline[2] == 0
    assert np.all(np.isfinite(rig.baseline)) and np.linalg.norm(rig.cor) <= MAX_COR_M
    again = read_rig(write_rig(rig, tmp_path / "again.toml"))  # what is read can be written
    assert again.narrow == rig.narrow and again.wide == rig.wide


# ------------------------------------------------------- the lenses' relative rotation
def _rotated_rig(deg=(0.4, -0.7, 0.2)):
    from dualdeblur.synth import make_rig

    return make_rig("narrow-wide", (96, 64), rotation=np.radians(deg))


def test_rotation_round_trips_through_the_rig_file_in_degrees(tmp_path):
    rig = _rotated_rig()
    path = write_rig(rig, tmp_path / "rig.toml")
    assert "rotation_deg = [" in path.read_text()
    back = read_rig(path)
    np.testing.assert_allclose(back.rotation, rig.rotation, atol=1e-12)
    np.testing.assert_allclose(np.degrees(back.rotation), [0.4, -0.7, 0.2])


def test_parallel_lenses_write_no_rotation(tmp_path):
    from dualdeblur.synth import make_rig

    text = write_rig(make_rig("narrow-wide", (96, 64)), tmp_path / "rig.toml").read_text()
    assert "rotation_deg =" not in text


def test_lens_poses_are_the_shake_seen_in_the_lens_frame():
    from scipy.spatial.transform import Rotation

    rig = _rotated_rig((3.0, -2.0, 1.0))
    q = np.array([[0.01, -0.02, 0.005], [0.0, 0.0, 0.03]])
    R = Rotation.from_rotvec(rig.rotation).as_matrix()
    got = Rotation.from_rotvec(rig.lens_poses("narrow", q)).as_matrix()
    want = R @ Rotation.from_rotvec(q).as_matrix() @ R.T
    np.testing.assert_allclose(got, want, atol=1e-12)
    np.testing.assert_array_equal(rig.lens_poses("wide", q), q)
    # the COR in the narrow frame: R c + b
    rig = rig.with_cor([0.0, 0.1, -0.2])
    np.testing.assert_allclose(rig.lens_cor("narrow"), R @ [0.0, 0.1, -0.2] + rig.baseline)
    np.testing.assert_allclose(rig.lens_cor("wide"), [0.0, 0.1, -0.2])


def test_a_rotation_beyond_a_module_tolerance_is_refused():
    with pytest.raises(RigError, match=r"turns the narrow lens 6 degrees.*within 5 degrees"):
        _rotated_rig((0.0, 6.0, 0.0))
    with pytest.raises(RigError, match=r"rotation_deg must be three numbers \[x, y, z\] \(deg"):
        Rig.from_dict({**_rotated_rig().to_dict(), "rotation_deg": [1.0, 2.0]})
