"""Lenses and the dual-lens rig: intrinsics, exposure windows, baseline, COR.

Conventions
-----------
OpenCV camera frame: x right, y down, z forward. 3D quantities in metres,
image quantities in pixels, times in seconds. The **wide lens is the reference
frame** (DESIGN.md §2): a point ``X`` (wide frame) sits at ``R X + baseline``
in the narrow lens's frame, with ``R`` the lenses' relative rotation
(``rotation``, a rotation vector; zero for parallel lenses, a real module's
are off by up to about a degree) and ``baseline[2] == 0``; the centre of
rotation (COR) ``cor`` is given in the wide frame.

Pixel centres are at integer coordinates; the default principal point of a
``W x H`` image is ``((W - 1) / 2, (H - 1) / 2)``.

A rig is stored as TOML::

    # dualdeblur rig, wide lens = reference frame, metres / pixels / seconds
    baseline = [0.015, 0.0, 0.0]   # narrow-lens frame = R (wide frame) + baseline
    cor = [0.0, 0.08, -0.12]       # centre of rotation, wide frame
    rotation_deg = [0.0, 0.3, 0.1] # optional: R as a rotation vector, degrees

    [narrow]
    width = 370
    height = 250
    focal_mm35 = 52.0              # or focal_px = 536.0 (exactly one of them)
    principal_point = [184.5, 124.5]   # optional, default image centre
    exposure = [0.0, 0.05]         # [start, end] on the rig's common clock

    [wide]
    ...
"""

from __future__ import annotations

import json
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from numbers import Real
from pathlib import Path

import numpy as np
import tomli_w
from scipy.spatial.transform import Rotation

__all__ = [
    "FOCAL_RANGE_DIAGONALS",
    "FULL_FRAME_DIAGONAL_MM",
    "LENSES",
    "MAX_COR_M",
    "MAX_ROTATION_DEG",
    "MAX_SIDE_PX",
    "Lens",
    "Rig",
    "RigError",
    "exposure_overlap",
    "focal_px_from_mm35",
    "mm35_from_focal_px",
    "read_rig",
    "write_rig",
]

#: The two lenses of a rig, in the order every per-lens loop and table uses.
LENSES = ("narrow", "wide")

#: Diagonal of a 36 mm x 24 mm film frame, the reference of "35 mm-equivalent"
#: focal lengths (mm).
FULL_FRAME_DIAGONAL_MM = math.hypot(36.0, 24.0)


class RigError(ValueError):
    """An impossible or inconsistent rig description (names the field)."""


def focal_px_from_mm35(focal_mm35: float, width: int, height: int) -> float:
    """Focal length in pixels from a 35 mm-equivalent focal length.

    Parameters
    ----------
    focal_mm35 : float, mm
        35 mm-equivalent focal length (e.g. 52 mm tele, 26 mm wide).
    width, height : int, pixels
        Image size.

    Returns
    -------
    float, pixels
        ``focal_mm35 * hypot(width, height) / 43.27`` (the equivalence is
        defined through the image diagonal).
    """
    return float(focal_mm35) * math.hypot(width, height) / FULL_FRAME_DIAGONAL_MM


def mm35_from_focal_px(focal_px: float, width: int, height: int) -> float:
    """Inverse of :func:`focal_px_from_mm35` (mm)."""
    return float(focal_px) * FULL_FRAME_DIAGONAL_MM / math.hypot(width, height)


def _show(value) -> str:
    """``value`` as a rig file writes it, for messages (``"0.015 0 0"``, ``[1, 2]``, ``true``)."""
    if isinstance(value, bool | np.bool_):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, Mapping):
        return "a table"
    if isinstance(value, np.ndarray) and value.ndim == 0:
        return _show(value.item())
    if isinstance(value, list | tuple | np.ndarray):
        return "[" + ", ".join(_show(v) for v in value) + "]"
    if isinstance(value, Real):
        return repr(float(value)) if isinstance(value, float | np.floating) else str(value)
    return repr(value)


def _is_number(value) -> bool:
    """A real number and not a bool (TOML's ``true`` is no number) nor a string."""
    return isinstance(value, Real) and not isinstance(value, bool | np.bool_)


def _numbers(name: str, value, shape: tuple[int, ...], expected: str) -> np.ndarray:
    """``value`` as a float64 array of ``shape``, refusing strings, bools and NaN/inf.

    ``expected`` is what the message says the field must be (``"[x, y, z] ..."``).
    """
    arr = None
    try:
        if isinstance(value, np.ndarray) and value.dtype.kind in "iuf":
            arr = value.astype(np.float64)
        elif shape == () and _is_number(value):
            arr = np.float64(value)
        elif shape != () and isinstance(value, list | tuple) and all(_is_number(v) for v in value):
            arr = np.asarray(value, dtype=np.float64)
    except OverflowError:  # an integer beyond any float
        arr = np.full(shape, np.inf)
    if arr is None or arr.shape != shape:
        raise RigError(f"{name} must be {expected}, got {_show(value)}")
    if not np.all(np.isfinite(arr)):
        raise RigError(f"{name} must be finite, got {_show(value)}")
    return arr


def _size(name: str, value) -> int:
    """An image side: a positive integer (pixels), never a bool, float or string."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | np.integer) or value <= 0:
        raise RigError(f"{name} must be a positive integer (pixels), got {_show(value)}")
    return int(value)


@dataclass(frozen=True)
class Lens:
    """One lens of the rig: pinhole intrinsics and exposure window.

    Parameters
    ----------
    width, height : int, pixels
        Image size.
    focal_px : float, pixels
        Focal length (square pixels, no skew).
    principal_point : (2,) float, pixels, optional
        ``(cx, cy)``; default is the image centre ``((W-1)/2, (H-1)/2)``.
    exposure : (2,) float, seconds
        ``(start, end)`` of the exposure on the rig's common clock.
    name : str
        ``"narrow"`` or ``"wide"`` (informational).
    """

    width: int
    height: int
    focal_px: float
    principal_point: tuple[float, float] | None = None
    exposure: tuple[float, float] = (0.0, 1.0)
    name: str = "lens"

    def __post_init__(self):
        where = f"{self.name}"
        for key in ("width", "height"):
            object.__setattr__(self, key, _size(f"{where}.{key}", getattr(self, key)))
        f = float(_numbers(f"{where}.focal_px", self.focal_px, (), "a number (pixels)"))
        if f <= 0:
            raise RigError(f"{where}.focal_px must be > 0, got {_show(self.focal_px)}")
        object.__setattr__(self, "focal_px", f)
        if self.principal_point is None:
            pp = ((self.width - 1) / 2.0, (self.height - 1) / 2.0)
        else:
            pp = _numbers(
                f"{where}.principal_point",
                self.principal_point,
                (2,),
                "[cx, cy] pixels (two numbers)",
            )
            pp = (float(pp[0]), float(pp[1]))
        object.__setattr__(self, "principal_point", pp)
        ex = _numbers(
            f"{where}.exposure", self.exposure, (2,), "[start, end] seconds (two numbers)"
        )
        if not ex[1] > ex[0]:
            raise RigError(
                f"{where}.exposure end must be after start, got start={ex[0]:g} end={ex[1]:g}"
            )
        object.__setattr__(self, "exposure", (float(ex[0]), float(ex[1])))

    # ------------------------------------------------------------------ derived
    @classmethod
    def from_mm35(cls, width: int, height: int, focal_mm35: float, **kwargs) -> Lens:
        """Lens whose focal length is given as a 35 mm-equivalent (mm)."""
        name = kwargs.get("name", "lens")
        f = float(_numbers(f"{name}.focal_mm35", focal_mm35, (), "a number (mm)"))
        if not f > 0:
            raise RigError(f"{name}.focal_mm35 must be > 0, got {_show(focal_mm35)}")
        width, height = _size(f"{name}.width", width), _size(f"{name}.height", height)
        return cls(width, height, focal_px_from_mm35(f, width, height), **kwargs)

    @property
    def shape(self) -> tuple[int, int]:
        """``(height, width)`` in pixels, numpy order."""
        return (self.height, self.width)

    @property
    def K(self) -> np.ndarray:
        """(3, 3) float64 intrinsic matrix ``[[f, 0, cx], [0, f, cy], [0, 0, 1]]``."""
        cx, cy = self.principal_point
        return np.array([[self.focal_px, 0.0, cx], [0.0, self.focal_px, cy], [0.0, 0.0, 1.0]])

    @property
    def focal_mm35(self) -> float:
        """35 mm-equivalent focal length (mm)."""
        return mm35_from_focal_px(self.focal_px, self.width, self.height)

    @property
    def exposure_time(self) -> float:
        """Exposure duration (s)."""
        return self.exposure[1] - self.exposure[0]

    def scaled(self, factor: float) -> Lens:
        """The same lens seen at image scale ``factor`` (scale space).

        The image size is rounded to whole pixels and the intrinsics follow the
        pixel-centre convention: ``c' = (c + 0.5) * s - 0.5`` with
        ``s = size' / size`` per axis, ``f' = f * s`` (mean of both axes).
        """
        if not factor > 0:
            raise ValueError(f"scale factor must be > 0, got {factor!r}")
        w = max(1, int(round(self.width * factor)))
        h = max(1, int(round(self.height * factor)))
        sx, sy = w / self.width, h / self.height
        cx, cy = self.principal_point
        return replace(
            self,
            width=w,
            height=h,
            focal_px=self.focal_px * 0.5 * (sx + sy),
            principal_point=((cx + 0.5) * sx - 0.5, (cy + 0.5) * sy - 0.5),
        )

    def to_dict(self) -> dict:
        return {
            "width": self.width,
            "height": self.height,
            "focal_px": self.focal_px,
            "principal_point": list(self.principal_point),
            "exposure": list(self.exposure),
        }


def _vec3(name: str, value) -> np.ndarray:
    return _numbers(name, value, (3,), "three numbers [x, y, z] (metres)")


@dataclass(frozen=True)
class Rig:
    """A dual-lens rig: narrow and wide lens, baseline and centre of rotation.

    Parameters
    ----------
    narrow, wide : Lens
        The two lenses. The wide lens is the reference frame.
    baseline : (3,) float, metres
        ``l_b``: a point ``X`` in the wide frame is at ``R X + baseline`` in
        the narrow frame; ``baseline[2]`` must be 0 (both lenses see the same
        depth, DESIGN.md §2).
    cor : (3,) float, metres
        ``l_c``: centre of rotation of the hand shake, wide frame.
    rotation : (3,) float, radians
        ``R`` of the lenses, a rotation vector: a point ``X`` of the wide frame
        is at ``R X + baseline`` in the narrow frame. Zero (the default) for
        parallel lenses; at most :data:`MAX_ROTATION_DEG`.

    Notes
    -----
    A hand-shake rotation ``Q`` of the rigid rig, ``Q`` in the wide frame, is
    ``R Q R^T`` in the narrow frame: its rotation vector is ``R`` applied to
    that of ``Q`` (:meth:`lens_poses`), and the COR sits at ``R l_c + l_b``
    there (:meth:`lens_cor`). MDFs are kept on wide-frame poses.
    """

    narrow: Lens
    wide: Lens
    baseline: np.ndarray = field(default_factory=lambda: np.array([0.015, 0.0, 0.0]))
    cor: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rotation: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self):
        for key in ("narrow", "wide"):
            if not isinstance(getattr(self, key), Lens):
                raise RigError(f"{key} must be a Lens, got {type(getattr(self, key)).__name__}")
        b = _vec3("baseline", self.baseline)
        if abs(b[2]) > 1e-12:
            raise RigError(
                f"baseline must have no z component (both lenses see the same depth), "
                f"got baseline[2]={b[2]:g} m"
            )
        if float(np.linalg.norm(b)) > 1.0:
            raise RigError(
                f"baseline {_show(b)} is {np.linalg.norm(b):g} m long; the lenses of a "
                "dual-lens camera are at most 1 m apart (give metres)"
            )
        object.__setattr__(self, "baseline", b)
        object.__setattr__(self, "cor", _vec3("cor", self.cor))
        r = _numbers("rotation", self.rotation, (3,), "three numbers [x, y, z] (radians)")
        if math.degrees(float(np.linalg.norm(r))) > MAX_ROTATION_DEG:
            raise RigError(
                f"rotation {_show(np.round(np.degrees(r), 4))} degrees turns the narrow lens "
                f"{math.degrees(float(np.linalg.norm(r))):.3g} degrees from the wide one; the "
                f"lenses of a dual-lens module are parallel to within {MAX_ROTATION_DEG:g} degrees"
            )
        object.__setattr__(self, "rotation", r)

    def lens(self, which: str) -> Lens:
        """``"narrow"`` or ``"wide"``."""
        if which not in ("narrow", "wide"):
            raise ValueError(f"lens must be 'narrow' or 'wide', got {which!r}")
        return getattr(self, which)

    def lens_baseline(self, which: str) -> np.ndarray:
        """(3,) baseline of a lens relative to the reference: ``baseline`` or 0."""
        self.lens(which)
        return self.baseline.copy() if which == "narrow" else np.zeros(3)

    def lens_rotation(self, which: str) -> np.ndarray:
        """(3, 3) rotation of a lens's frame relative to the reference: ``R`` or ``I``."""
        self.lens(which)
        if which == "wide" or not np.any(self.rotation):
            return np.eye(3)
        return Rotation.from_rotvec(self.rotation).as_matrix()

    def lens_cor(self, which: str) -> np.ndarray:
        """(3,) the COR in a lens's own frame, metres: ``R l_c + l_b`` or ``l_c``."""
        return self.lens_rotation(which) @ self.cor + self.lens_baseline(which)

    def lens_poses(self, which: str, poses) -> np.ndarray:
        """Wide-frame shake poses as a lens sees them in its own frame.

        Parameters
        ----------
        which : {"narrow", "wide"}
        poses : (N, 3) array_like, radians
            Rotation vectors in the wide (reference) frame.

        Returns
        -------
        (N, 3) float64 ndarray, radians
            ``R q`` for every rotation vector ``q`` (the rotation ``R Q R^T``);
            ``poses`` unchanged for the wide lens or parallel lenses.
        """
        p = np.asarray(poses, dtype=np.float64)
        if which == "wide" or not np.any(self.rotation):
            self.lens(which)
            return p
        return p @ self.lens_rotation(which).T

    def homography_wide_to_narrow(self) -> np.ndarray:
        """(3, 3) ``K_n R K_w^-1``: wide pixel -> narrow pixel of a point at infinity."""
        return self.narrow.K @ self.lens_rotation("narrow") @ np.linalg.inv(self.wide.K)

    @property
    def max_focal_px(self) -> float:
        """The larger focal length of the two lenses (pixels)."""
        return max(self.narrow.focal_px, self.wide.focal_px)

    def scaled(self, factor: float) -> Rig:
        """Both lenses at image scale ``factor``; baseline and COR unchanged."""
        return replace(self, narrow=self.narrow.scaled(factor), wide=self.wide.scaled(factor))

    def with_cor(self, cor) -> Rig:
        """A copy with another centre of rotation (metres, wide frame)."""
        return replace(self, cor=np.asarray(cor, dtype=np.float64))

    def to_dict(self) -> dict:
        d = {"baseline": self.baseline.tolist(), "cor": self.cor.tolist()}
        if np.any(self.rotation):
            d["rotation_deg"] = np.degrees(self.rotation).tolist()
        d.update({"narrow": self.narrow.to_dict(), "wide": self.wide.to_dict()})
        return d

    @classmethod
    def from_dict(cls, data: Mapping) -> Rig:
        """Build a rig from the TOML layout (see the module docstring).

        Every field is checked by type and range (numbers are numbers: a string
        is refused, never converted); image sides are at most
        :data:`MAX_SIDE_PX`, focal lengths within :data:`FOCAL_RANGE_DIAGONALS`
        of the image diagonal, the principal point within one image size of the
        image and the COR within :data:`MAX_COR_M` of the wide lens.

        Raises
        ------
        RigError
            A missing, unknown or invalid field (the message names it, what it
            must be and what it is).
        """
        if not isinstance(data, Mapping):
            raise RigError(f"rig must be a table, got {_show(data)}")
        missing = [k for k in ("narrow", "wide") if k not in data]
        if missing:
            raise RigError(f"rig has no [{missing[0]}] table")
        unknown = set(data) - {"narrow", "wide", "baseline", "cor", "rotation_deg"}
        if unknown:
            raise RigError(f"unknown rig field {sorted(unknown)[0]!r}")
        lenses = {k: _lens_from_dict(k, data[k]) for k in ("narrow", "wide")}
        kwargs = {}
        if "baseline" in data:
            kwargs["baseline"] = data["baseline"]
        if "cor" in data:
            kwargs["cor"] = data["cor"]
        if "rotation_deg" in data:
            deg = _numbers(
                "rotation_deg", data["rotation_deg"], (3,), "three numbers [x, y, z] (degrees)"
            )
            kwargs["rotation"] = np.radians(deg)
        rig = cls(**lenses, **kwargs)
        if float(np.linalg.norm(rig.cor)) > MAX_COR_M:
            raise RigError(
                f"cor {_show(rig.cor)} m is {np.linalg.norm(rig.cor):.3g} m from the wide lens; "
                f"the hand shake turns the camera about a point within {MAX_COR_M:g} m of it "
                "(give metres, wide-lens frame)"
            )
        return rig


_LENS_KEYS = {"width", "height", "focal_px", "focal_mm35", "principal_point", "exposure"}

#: Longest image side a rig file may give (pixels): OpenCV remaps images of
#: sides below ``SHRT_MAX``.
MAX_SIDE_PX = 32766
#: Focal lengths a rig file may give, as multiples of the image diagonal: a
#: 168 degree to a 0.6 degree diagonal field of view (about 2 to 4300 mm
#: 35 mm-equivalent).
FOCAL_RANGE_DIAGONALS = (0.05, 100.0)
#: Farthest centre of rotation a rig file may give (metres from the wide lens).
MAX_COR_M = 10.0
#: Largest relative rotation of the two lenses a rig may have (degrees): a
#: phone's module holds them parallel to about a degree.
MAX_ROTATION_DEG = 5.0


def _lens_from_dict(name: str, d) -> Lens:
    """The lens of table ``[name]`` of a rig file, every field checked by type and range."""
    if not isinstance(d, Mapping):
        raise RigError(f"[{name}] must be a table, got {_show(d)}")
    unknown = set(d) - _LENS_KEYS
    if unknown:
        raise RigError(f"unknown field {name}.{sorted(unknown)[0]}")
    for key in ("width", "height"):
        if key not in d:
            raise RigError(f"{name}.{key} is missing")
    w, h = (_size(f"{name}.{key}", d[key]) for key in ("width", "height"))
    for key, v in (("width", w), ("height", h)):
        if v > MAX_SIDE_PX:
            raise RigError(f"{name}.{key} must be at most {MAX_SIDE_PX} pixels, got {v}")
    has_px, has_mm = "focal_px" in d, "focal_mm35" in d
    if has_px == has_mm:
        raise RigError(f"{name}: give exactly one of focal_px or focal_mm35")
    kw = {"name": name}
    if "principal_point" in d:
        kw["principal_point"] = d["principal_point"]
    if "exposure" in d:
        kw["exposure"] = d["exposure"]
    lens = (
        Lens.from_mm35(w, h, d["focal_mm35"], **kw) if has_mm else Lens(w, h, d["focal_px"], **kw)
    )
    diagonal = math.hypot(w, h)
    lo, hi = (k * diagonal for k in FOCAL_RANGE_DIAGONALS)
    if not lo <= lens.focal_px <= hi:
        k_lo, k_hi = FOCAL_RANGE_DIAGONALS
        if has_mm:
            mm_lo, mm_hi = (k * FULL_FRAME_DIAGONAL_MM for k in FOCAL_RANGE_DIAGONALS)
            got, allowed = f"focal_mm35 = {lens.focal_mm35:g}", f"{mm_lo:.3g}-{mm_hi:.4g} mm"
        else:
            got, allowed = f"focal_px = {lens.focal_px:g}", f"{lo:.1f}-{hi:.1f} px"
        raise RigError(
            f"{name}.{got} is outside {allowed} ({k_lo:g}x to {k_hi:g}x the {w}x{h} image's "
            f"diagonal); check the focal length and its unit"
        )
    cx, cy = lens.principal_point
    if not (-w <= cx <= 2 * w and -h <= cy <= 2 * h):
        raise RigError(
            f"{name}.principal_point [{cx:g}, {cy:g}] is more than one image size off the "
            f"{w}x{h} image (cx in [{-w}, {2 * w}], cy in [{-h}, {2 * h}] pixels); the image "
            f"centre is [{(w - 1) / 2:g}, {(h - 1) / 2:g}]"
        )
    return lens


def read_rig(path: str | Path) -> Rig:
    """Read a rig TOML file.

    Raises
    ------
    FileNotFoundError
        When the file does not exist.
    RigError
        When the file is not valid TOML or describes an impossible rig (every
        field is checked by type and range: :meth:`Rig.from_dict`); the
        message names the file and the field. This is the only error a file
        that exists can give.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such rig file")
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise RigError(f"{path}: cannot read the rig file ({exc.strerror})") from None
    except UnicodeDecodeError as exc:
        raise RigError(f"{path}: not a valid TOML file ({exc})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise RigError(f"{path}: not a valid TOML file ({exc})") from None
    try:
        return Rig.from_dict(data)
    except RigError as exc:
        raise RigError(f"{path}: {exc}") from None


def write_rig(rig: Rig, path: str | Path) -> Path:
    """Write a rig as TOML (focal lengths in pixels); returns the path."""
    path = Path(path)
    text = (
        "# dualdeblur rig: wide lens = reference frame; metres, pixels, seconds.\n"
        "# baseline: narrow-lens frame = R (wide frame) + baseline, R the rotation_deg\n"
        "# rotation vector (absent: parallel lenses); cor: centre of rotation.\n"
        + tomli_w.dumps(rig.to_dict())
    )
    path.write_text(text)
    return path


def check_image_matches(lens: Lens, shape: tuple[int, ...], source: str = "image") -> None:
    """Refuse an image whose size contradicts the lens (one-line message)."""
    h, w = shape[:2]
    if (h, w) != lens.shape:
        raise RigError(
            f"{source} is {w}x{h} pixels but the rig's {lens.name} lens is "
            f"{lens.width}x{lens.height}; fix the rig's {lens.name}.width/height or the image"
        )


def exposure_overlap(rig: Rig) -> float:
    """Intersection over union of the two exposure windows (1 = equal, 0 = disjoint)."""
    (a0, a1), (b0, b1) = rig.narrow.exposure, rig.wide.exposure
    inter = max(0.0, min(a1, b1) - max(a0, b0))
    union = max(a1, b1) - min(a0, b0)
    return inter / union
