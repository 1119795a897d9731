"""Lenses and the dual-lens rig: intrinsics, exposure windows, baseline, COR.

Conventions
-----------
OpenCV camera frame: x right, y down, z forward. 3D quantities in metres,
image quantities in pixels, times in seconds. The **wide lens is the reference
frame** (DESIGN.md §2): a point ``X`` (wide frame) sits at ``X + baseline`` in
the narrow lens's frame, ``baseline[2] == 0``, and the centre of rotation (COR)
``cor`` is given in the wide frame.

Pixel centres are at integer coordinates; the default principal point of a
``W x H`` image is ``((W - 1) / 2, (H - 1) / 2)``.

A rig is stored as TOML::

    # dualdeblur rig, wide lens = reference frame, metres / pixels / seconds
    baseline = [0.015, 0.0, 0.0]   # narrow-lens frame = wide frame + baseline
    cor = [0.0, 0.08, -0.12]       # centre of rotation, wide frame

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

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import tomli_w

__all__ = [
    "FULL_FRAME_DIAGONAL_MM",
    "LENSES",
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


def _finite(name: str, value) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        raise RigError(f"{name} must be finite, got {value!r}")
    return arr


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
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v <= 0:
                raise RigError(f"{where}.{key} must be a positive integer, got {v!r}")
            object.__setattr__(self, key, int(v))
        f = float(_finite(f"{where}.focal_px", self.focal_px))
        if f <= 0:
            raise RigError(f"{where}.focal_px must be > 0, got {self.focal_px!r}")
        object.__setattr__(self, "focal_px", f)
        if self.principal_point is None:
            pp = ((self.width - 1) / 2.0, (self.height - 1) / 2.0)
        else:
            pp = _finite(f"{where}.principal_point", self.principal_point)
            if pp.shape != (2,):
                raise RigError(f"{where}.principal_point must be [cx, cy], got {pp.tolist()}")
            pp = (float(pp[0]), float(pp[1]))
        object.__setattr__(self, "principal_point", pp)
        ex = _finite(f"{where}.exposure", self.exposure)
        if ex.shape != (2,):
            raise RigError(f"{where}.exposure must be [start, end], got {self.exposure!r}")
        if not ex[1] > ex[0]:
            raise RigError(
                f"{where}.exposure end must be after start, got start={ex[0]:g} end={ex[1]:g}"
            )
        object.__setattr__(self, "exposure", (float(ex[0]), float(ex[1])))

    # ------------------------------------------------------------------ derived
    @classmethod
    def from_mm35(cls, width: int, height: int, focal_mm35: float, **kwargs) -> Lens:
        """Lens whose focal length is given as a 35 mm-equivalent (mm)."""
        if not (np.isfinite(focal_mm35) and focal_mm35 > 0):
            name = kwargs.get("name", "lens")
            raise RigError(f"{name}.focal_mm35 must be > 0, got {focal_mm35!r}")
        return cls(width, height, focal_px_from_mm35(focal_mm35, width, height), **kwargs)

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
    arr = _finite(name, value)
    if arr.shape != (3,):
        raise RigError(f"{name} must be [x, y, z] in metres, got {np.asarray(value).tolist()}")
    return arr


@dataclass(frozen=True)
class Rig:
    """A dual-lens rig: narrow and wide lens, baseline and centre of rotation.

    Parameters
    ----------
    narrow, wide : Lens
        The two lenses. The wide lens is the reference frame.
    baseline : (3,) float, metres
        ``l_b``: a point ``X`` in the wide frame is at ``X + baseline`` in the
        narrow frame; ``baseline[2]`` must be 0 (both lenses see the same
        depth, DESIGN.md §2).
    cor : (3,) float, metres
        ``l_c``: centre of rotation of the hand shake, wide frame.
    """

    narrow: Lens
    wide: Lens
    baseline: np.ndarray = field(default_factory=lambda: np.array([0.015, 0.0, 0.0]))
    cor: np.ndarray = field(default_factory=lambda: np.zeros(3))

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
            raise RigError(f"baseline of {np.linalg.norm(b):g} m is not a dual-lens camera")
        object.__setattr__(self, "baseline", b)
        object.__setattr__(self, "cor", _vec3("cor", self.cor))

    def lens(self, which: str) -> Lens:
        """``"narrow"`` or ``"wide"``."""
        if which not in ("narrow", "wide"):
            raise ValueError(f"lens must be 'narrow' or 'wide', got {which!r}")
        return getattr(self, which)

    def lens_baseline(self, which: str) -> np.ndarray:
        """(3,) baseline of a lens relative to the reference: ``baseline`` or 0."""
        return self.baseline.copy() if which == "narrow" else np.zeros(3)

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
        return {
            "baseline": self.baseline.tolist(),
            "cor": self.cor.tolist(),
            "narrow": self.narrow.to_dict(),
            "wide": self.wide.to_dict(),
        }

    @classmethod
    def from_dict(cls, data: Mapping) -> Rig:
        """Build a rig from the TOML layout (see the module docstring)."""
        if not isinstance(data, Mapping):
            raise RigError("rig must be a table")
        missing = [k for k in ("narrow", "wide") if k not in data]
        if missing:
            raise RigError(f"rig has no [{missing[0]}] table")
        unknown = set(data) - {"narrow", "wide", "baseline", "cor"}
        if unknown:
            raise RigError(f"unknown rig field {sorted(unknown)[0]!r}")
        lenses = {k: _lens_from_dict(k, data[k]) for k in ("narrow", "wide")}
        kwargs = {}
        if "baseline" in data:
            kwargs["baseline"] = data["baseline"]
        if "cor" in data:
            kwargs["cor"] = data["cor"]
        return cls(**lenses, **kwargs)


_LENS_KEYS = {"width", "height", "focal_px", "focal_mm35", "principal_point", "exposure"}


def _lens_from_dict(name: str, d) -> Lens:
    if not isinstance(d, Mapping):
        raise RigError(f"[{name}] must be a table")
    unknown = set(d) - _LENS_KEYS
    if unknown:
        raise RigError(f"unknown field {name}.{sorted(unknown)[0]}")
    for key in ("width", "height"):
        if key not in d:
            raise RigError(f"{name}.{key} is missing")
    has_px, has_mm = "focal_px" in d, "focal_mm35" in d
    if has_px == has_mm:
        raise RigError(f"{name}: give exactly one of focal_px or focal_mm35")
    kw = {"name": name}
    if "principal_point" in d:
        kw["principal_point"] = tuple(d["principal_point"])
    if "exposure" in d:
        kw["exposure"] = tuple(d["exposure"])
    if has_mm:
        return Lens.from_mm35(d["width"], d["height"], d["focal_mm35"], **kw)
    return Lens(d["width"], d["height"], d["focal_px"], **kw)


def read_rig(path: str | Path) -> Rig:
    """Read a rig TOML file.

    Raises
    ------
    FileNotFoundError
        When the file does not exist.
    RigError
        When the file is not valid TOML or describes an impossible rig; the
        message names the file and the field.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such rig file")
    try:
        data = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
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
        "# baseline: narrow-lens frame = wide frame + baseline; cor: centre of rotation.\n"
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
