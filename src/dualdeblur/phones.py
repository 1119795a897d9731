"""Phones' dual cameras: the two lenses of a phone, and their rig at a photo scale.

:class:`Phone` describes a tele and a main lens side by side (35 mm-equivalent
and real focal lengths, photo sizes, the distance of the lenses, exposure
times); :data:`PHONES` holds the presets, :func:`generic_phone` builds one from
two focal lengths and :func:`phone_rig` gives the rig of its photos
(:mod:`dualdeblur.phonesim` simulates them). Conventions as in
:mod:`dualdeblur.phonesim`: the tele's optical centre at ``p = (baseline_m, 0,
0)`` in the main's frame, the rig's baseline ``-R p`` (z set to 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from .camera import Lens, Rig
from .synth import DEFAULT_COR

__all__ = ["PHONES", "Phone", "as_phone", "generic_phone", "phone_rig"]

#: Smallest side of a simulated photo (pixels): what :func:`dualdeblur.photo.read_photo` reads.
_MIN_SIDE_PX = 16


def _positive(name: str, value, *, allow_zero: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ValueError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise ValueError(f"{name} must be finite and {'>=' if allow_zero else '>'} 0, got {v!r}")
    return v


def _size(name: str, value) -> tuple[int, int]:
    try:
        w, h = value
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be (width, height) pixels, got {value!r}") from None
    for v in (w, h):
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or v <= 0:
            raise ValueError(f"{name} must be two positive integers (pixels), got {value!r}")
    return int(w), int(h)


@dataclass(frozen=True)
class Phone:
    """A phone's dual camera: a tele and a main lens side by side.

    Attributes
    ----------
    name : str
        Short name (the key of :data:`PHONES`).
    make, model : str
        EXIF Make and Model of its photos.
    tele_mm35, main_mm35 : float, mm
        35 mm-equivalent focal lengths (the tele's >= the main's).
    tele_focal_mm, main_focal_mm : float, mm
        Real focal lengths (EXIF FocalLength).
    tele_size, main_size : (width, height), pixels
        Full size of the photos (upright, landscape).
    baseline_m : float, metres
        Distance of the lenses' optical centres, the tele to the **right** of the
        main in the upright photo (negative: to the left); below 1 m.
    tele_exposure_s, main_exposure_s : float, seconds
        Exposure times.
    """

    name: str
    make: str
    model: str
    tele_mm35: float
    main_mm35: float
    tele_focal_mm: float
    main_focal_mm: float
    tele_size: tuple[int, int]
    main_size: tuple[int, int]
    baseline_m: float
    tele_exposure_s: float
    main_exposure_s: float

    def __post_init__(self):
        for key in ("name", "make", "model"):
            v = getattr(self, key)
            if not isinstance(v, str) or not v.strip() or not v.isascii():
                raise ValueError(f"Phone.{key} must be a non-empty ASCII string, got {v!r}")
        for key in (
            "tele_mm35",
            "main_mm35",
            "tele_focal_mm",
            "main_focal_mm",
            "tele_exposure_s",
            "main_exposure_s",
        ):
            object.__setattr__(self, key, _positive(f"Phone.{key}", getattr(self, key)))
        for key in ("tele_size", "main_size"):
            object.__setattr__(self, key, _size(f"Phone.{key}", getattr(self, key)))
        if self.tele_mm35 < self.main_mm35:
            raise ValueError(
                f"Phone.tele_mm35 ({self.tele_mm35:g} mm) must be at least main_mm35 "
                f"({self.main_mm35:g} mm): the tele is the narrower lens"
            )
        b = self.baseline_m
        if isinstance(b, bool) or not isinstance(b, int | float | np.integer | np.floating):
            raise ValueError(f"Phone.baseline_m must be a number (metres), got {b!r}")
        if not (math.isfinite(float(b)) and abs(float(b)) < 1.0):
            raise ValueError(f"Phone.baseline_m must be below 1 m, got {b!r}")
        object.__setattr__(self, "baseline_m", float(b))

    def sizes(self, scale: float = 1.0) -> dict[str, tuple[int, int]]:
        """``{"tele": (w, h), "main": (w, h)}``: the photo sizes at ``scale`` (rounded, px)."""
        s = _positive("scale", scale)
        out = {}
        for photo, (w, h) in (("tele", self.tele_size), ("main", self.main_size)):
            ws, hs = max(1, int(round(w * s))), max(1, int(round(h * s)))
            if min(ws, hs) < _MIN_SIDE_PX:
                raise ValueError(
                    f"scale {s:g} makes the {photo} photo {ws}x{hs} px; photos need at least "
                    f"{_MIN_SIDE_PX} px on each side (use a larger scale)"
                )
            out[photo] = (ws, hs)
        return out


#: The phones known by name.
PHONES: dict[str, Phone] = {
    "s9plus": Phone(
        "s9plus",
        "samsung",
        "SM-G965F",
        52.0,
        26.0,
        6.0,
        4.3,
        (4032, 3024),
        (4032, 3024),
        0.01,
        1 / 25,
        1 / 25,
    ),
}


def generic_phone(
    tele_mm35: float,
    main_mm35: float,
    *,
    size: tuple[int, int] = (4032, 3024),
    tele_size: tuple[int, int] | None = None,
    main_size: tuple[int, int] | None = None,
    baseline_m: float = 0.01,
    exposure_s: float = 1 / 25,
    tele_exposure_s: float | None = None,
    main_exposure_s: float | None = None,
    crop_factor: float = 26.0 / 4.3,
    name: str = "generic",
    make: str = "dualdeblur",
    model: str = "generic dual camera",
) -> Phone:
    """A phone of any two focal lengths, with a 12 MP sensor behind each lens by default.

    Parameters
    ----------
    tele_mm35, main_mm35 : float, mm
        35 mm-equivalent focal lengths (``tele_mm35 >= main_mm35``).
    size : (width, height), pixels
        Size of both photos, unless ``tele_size`` / ``main_size`` say otherwise.
    baseline_m : float, metres
        The tele's distance to the right of the main.
    exposure_s : float, seconds
        Exposure time of both lenses, unless ``tele_exposure_s`` / ``main_exposure_s``.
    crop_factor : float
        35 mm-equivalent over real focal length, for EXIF FocalLength (default that
        of the S9+'s main camera, 26 / 4.3).
    name, make, model : str
        The phone's short name and EXIF Make / Model.

    Returns
    -------
    Phone
    """
    cf = _positive("crop_factor", crop_factor)
    return Phone(
        name,
        make,
        model,
        tele_mm35,
        main_mm35,
        _positive("tele_mm35", tele_mm35) / cf,
        _positive("main_mm35", main_mm35) / cf,
        size if tele_size is None else tele_size,
        size if main_size is None else main_size,
        baseline_m,
        exposure_s if tele_exposure_s is None else tele_exposure_s,
        exposure_s if main_exposure_s is None else main_exposure_s,
    )


def as_phone(phone) -> Phone:
    if isinstance(phone, Phone):
        return phone
    if isinstance(phone, str) and phone in PHONES:
        return PHONES[phone]
    raise ValueError(
        f"phone must be a Phone or one of {', '.join(sorted(PHONES))}, got {phone!r} "
        "(generic_phone(tele_mm35, main_mm35) makes any other)"
    )


def phone_rig(
    phone: Phone,
    *,
    scale: float = 1.0,
    rotation_deg=(0.0, 0.0, 0.0),
    start_offset_s: float = 0.0,
    cor=DEFAULT_COR,
) -> Rig:
    """The rig of a phone's photos at ``scale``: narrow = tele, wide = main.

    Parameters
    ----------
    phone : Phone
    scale : float
        Photo size as a fraction of the phone's full size (focal lengths follow
        from the 35 mm equivalents at that size; principal points at the centres).
    rotation_deg : (3,) degrees
        The tele's rotation ``R`` from the main, a rotation vector.
    start_offset_s : float, seconds
        The tele's exposure start minus the main's (the main starts at 0).
    cor : (3,) metres
        Centre of rotation of the hand shake, main frame.

    Returns
    -------
    Rig
        ``baseline = -R p`` with ``p = (phone.baseline_m, 0, 0)`` (z set to 0).
    """
    sizes = phone.sizes(scale)
    rot = np.radians(_vector3("rotation_deg", rotation_deg))
    t0 = float(start_offset_s)
    if not math.isfinite(t0):
        raise ValueError(f"start_offset_s must be finite seconds, got {start_offset_s!r}")
    tele = Lens.from_mm35(
        *sizes["tele"], phone.tele_mm35, exposure=(t0, t0 + phone.tele_exposure_s), name="narrow"
    )
    main = Lens.from_mm35(
        *sizes["main"], phone.main_mm35, exposure=(0.0, phone.main_exposure_s), name="wide"
    )
    # The tele's centre p sits to the right of the main's: a main-frame point X is at
    # R (X - p) in the tele's frame, so the rig's baseline is -R p. Its z component
    # (|b| sin(angle), under 0.1 mm per degree) is dropped: both lenses see one depth.
    p = np.array([phone.baseline_m, 0.0, 0.0])
    R = Rotation.from_rotvec(rot).as_matrix()
    baseline = -R @ p
    baseline[2] = 0.0
    return Rig(tele, main, baseline=baseline, cor=_vector3("cor", cor), rotation=rot)


def _vector3(name: str, value) -> np.ndarray:
    v = np.asarray(value, dtype=np.float64)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{name} must be three finite numbers [x, y, z], got {value!r}")
    return v
