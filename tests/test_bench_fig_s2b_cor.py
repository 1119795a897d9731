"""Tests of dualdeblur.bench.fig_s2b_cor (Fig. S2(b), quick mode)."""

import csv
import json

import numpy as np
import pytest

from dualdeblur.bench import cor_sensitivity, make_capture
from dualdeblur.bench.spec import QUICK_SIZE
from dualdeblur.data import load_scene


def _csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_cor_sensitivity_quick(tmp_path):
    res = cor_sensitivity(tmp_path / "c", quick=True, offsets_cm=(0, 20), blind=True)
    with open(res["csv"], newline="") as fh:
        header = next(csv.reader(fh))
    assert header == ["scene", "mode", "case", "offset_cm", "lens", "metric", "value"]
    rows = _csv(res["csv"])
    # (2 offsets + the optical centre) x 2 lenses, non-blind and blind
    assert len(rows) == (2 + 1) * 2 * 2
    assert {r["mode"] for r in rows} == {"non-blind", "blind"}
    ps = {
        (r["case"], float(r["offset_cm"]), r["lens"]): float(r["value"])
        for r in rows
        if r["mode"] == "non-blind"
    }
    for lens in ("narrow", "wide"):
        # the true COR deblurs best
        assert ps[("displaced", 0.0, lens)] > ps[("displaced", 20.0, lens)] + 1.0
    # the optical-centre case sits at the true COR's distance from the optical centre
    cap = make_capture(load_scene("motorcycle"), config="narrow-wide", seed=0, size=QUICK_SIZE)
    dist = [float(r["offset_cm"]) for r in rows if r["case"] == "optical-centre"]
    assert dist == pytest.approx([100 * float(np.linalg.norm(cap.truth.cor))] * 4)
    assert res["figure"].read_bytes()[:4] == b"\x89PNG"
    meta = json.loads((tmp_path / "c" / "run.json").read_text())
    assert meta["command"] == "cor" and meta["offsets_cm"] == [0.0, 20.0]
    assert meta["blind"] is True and meta["scenes"] == ["motorcycle"]


def test_cor_sensitivity_refuses_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="axis must be"):
        cor_sensitivity(tmp_path / "c", quick=True, axis="w")
    with pytest.raises(ValueError, match=r"offsets_cm must lie in \[-100, 100\]"):
        cor_sensitivity(tmp_path / "c", quick=True, offsets_cm=(500,))
    with pytest.raises(ValueError, match="seed must be a non-negative integer"):
        cor_sensitivity(tmp_path / "c", quick=True, seed=-2)
    assert not (tmp_path / "c").exists()
