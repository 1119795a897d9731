"""Result folders of ``dualdeblur deblur``: write (whole or not at all) and read back.

Layout::

    narrow.png, wide.png          deblurred images (the input's bit depth)
    depth_narrow.npy, depth_wide.npy   float32 metres
    depth_narrow.png, depth_wide.png   coloured previews (near = bright)
    depth_wide_measured.png       white where the wide depth comes from stereo
    poses.npy                     (N, 3) rotation vectors of the pose grid (radians)
    mdf_narrow.npy, mdf_wide.npy  (N,) MDFs on those poses
    result.json                   COR, settings, per-stage timings, history, version,
                                  depth check (``depth_trusted``, ``depth_misregistration_px``)
    report.png                    blurred vs deblurred crops, MDFs, depth
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ._version import __version__
from .camera import LENSES
from .io import output_folder, read_image, write_image
from .pipeline import Result, settings_dict
from .report import depth_preview, plot_result

__all__ = ["read_result", "write_result"]


def write_result(result: Result, path, *, blurred=None, bit_depth: int = 8, meta=None) -> Path:
    """Write a result folder (never overwrites; whole or not at all).

    Parameters
    ----------
    result : Result
    path : str or Path, folder to create
    blurred : {"narrow", "wide": (H, W, 3)} optional, for the report figure
    bit_depth : 8 or 16, of the deblurred PNGs
    meta : dict, optional, extra entries for ``result.json`` (inputs, …)
    """
    path = Path(path)
    with output_folder(path) as tmp:
        for k in LENSES:
            write_image(tmp / f"{k}.png", getattr(result, k), bit_depth=bit_depth)
            z = getattr(result, f"depth_{k}").astype(np.float32)
            np.save(tmp / f"depth_{k}.npy", z)
            write_image(tmp / f"depth_{k}.png", depth_preview(z))
            np.save(tmp / f"mdf_{k}.npy", getattr(result, f"mdf_{k}"))
        write_image(tmp / "depth_wide_measured.png", result.depth_wide_measured.astype(np.float32))
        np.save(tmp / "poses.npy", result.poses)
        doc = {
            "dualdeblur_version": __version__,
            "cor": result.cor.tolist(),
            "depth_trusted": result.depth_trusted,
            "depth_misregistration_px": _finite_or_none(result.depth_misregistration_px),
            "timings_s": result.timings,
            "final_iteration_timings_s": result.final_timings,
            "settings": settings_dict(result.settings) if result.settings else None,
            "history": result.history,
        }
        if meta:
            doc.update(meta)
        (tmp / "result.json").write_text(json.dumps(doc, indent=2, default=_json) + "\n")
        if blurred is not None:
            plot_result(blurred, result, tmp / "report.png")
    return path


def _finite_or_none(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def _json(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return o.item()
    if isinstance(o, tuple):
        return list(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def read_result(path) -> dict:
    """Read a result folder into a dict of arrays (and ``"meta"``: result.json)."""
    path = Path(path)
    if not path.is_dir():
        raise FileNotFoundError(f"{path}: no such result folder")
    if not (path / "result.json").is_file():
        raise FileNotFoundError(f"{path}: not a dualdeblur result (no result.json)")
    out = {"meta": json.loads((path / "result.json").read_text())}
    for k in LENSES:
        out[k] = read_image(path / f"{k}.png")
        out[f"depth_{k}"] = np.load(path / f"depth_{k}.npy")
        out[f"mdf_{k}"] = np.load(path / f"mdf_{k}.npy")
    out["poses"] = np.load(path / "poses.npy")
    return out
