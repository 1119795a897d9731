"""Tests of dualdeblur.bench.gains on small hand-written Table S1 CSV files."""

import math

import pytest

from dualdeblur.bench import format_gains, mean_gains, read_scores
from dualdeblur.bench.gains import DEFAULT_BLOCKS, GAIN_METRICS

HEADER = "method,config,scene,seed,lens,metric,value\n"
# seed 0: dl-bmd gains +3 (narrow) and +1 (wide) on narrow-wide, -0.5 on wide-wide
SEED0 = HEADER + (
    "blurred,narrow-wide,s1,0,narrow,psnr,20\n"
    "blurred,narrow-wide,s1,0,wide,psnr,22\n"
    "dl-bmd,narrow-wide,s1,0,narrow,psnr,23\n"
    "dl-bmd,narrow-wide,s1,0,wide,psnr,23\n"
    "blurred,wide-wide,s1,0,narrow,psnr,30\n"
    "dl-bmd,wide-wide,s1,0,narrow,psnr,29.5\n"
    "blurred,narrow-wide,s1,0,narrow,psnr_aligned,21\n"
    "dl-bmd,narrow-wide,s1,0,narrow,psnr_aligned,25\n"
    "blurred,narrow-wide,s1,0,narrow,ssim,0.5\n"
    "dl-bmd,narrow-wide,s1,0,narrow,ssim,0.9\n"
)
# seed 1: dl-bmd +2, l0-uniform -1 on narrow-wide; dl-bmd +3 unconstrained; an oracle
# row without its blurred row
SEED1 = HEADER + (
    "blurred,narrow-wide,s1,1,narrow,psnr,20\n"
    "dl-bmd,narrow-wide,s1,1,narrow,psnr,22\n"
    "l0-uniform,narrow-wide,s1,1,narrow,psnr,19\n"
    "blurred,unconstrained,s1,1,narrow,psnr,18\n"
    "dl-bmd,unconstrained,s1,1,narrow,psnr,21\n"
    "oracle,wide-wide,s2,1,wide,psnr,40\n"
)


@pytest.fixture
def files(tmp_path):
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    a.write_text(SEED0)
    b.write_text(SEED1)
    return a, b


def _by(gains):
    return {(g.method, g.metric): g for g in gains}


def test_mean_gains_over_two_files(files):
    scores = read_scores(files)
    assert len(scores) == 16
    assert scores[("dl-bmd", "wide-wide", "s1", "0", "narrow", "psnr")] == 29.5
    g = _by(mean_gains(scores))
    # methods: all but blurred, sorted; metrics: the four PSNRs
    assert list(dict.fromkeys(m for m, _ in g)) == ["dl-bmd", "l0-uniform", "oracle"]
    assert [x.metric for x in mean_gains(scores, methods=["dl-bmd"])] == list(GAIN_METRICS)
    psnr = g[("dl-bmd", "psnr")]
    assert psnr.per_block == {"narrow-wide": 2.0, "wide-wide": -0.5}
    assert psnr.counts == {"narrow-wide": 3, "wide-wide": 1}
    assert psnr.mean == 1.375 and psnr.n == 4
    aligned = g[("dl-bmd", "psnr_aligned")]
    assert aligned.per_block == {"narrow-wide": 4.0} and aligned.n == 1
    rot = g[("dl-bmd", "psnr_rotation_aligned")]
    assert rot.per_block == {} and rot.n == 0 and math.isnan(rot.mean)
    assert g[("l0-uniform", "psnr")].mean == -1.0
    assert g[("oracle", "psnr")].n == 0  # no blurred row to compare with


def test_mean_gains_of_chosen_blocks(files):
    scores = read_scores(files)
    g = _by(mean_gains(scores, methods=["dl-bmd"], blocks=["narrow-wide", "unconstrained"]))
    assert g[("dl-bmd", "psnr")].per_block == {"narrow-wide": 2.0, "unconstrained": 3.0}
    assert g[("dl-bmd", "psnr")].mean == 2.25
    # a later file replaces the rows of an earlier one with the same key
    later = files[0].parent / "later.csv"
    later.write_text(HEADER + "dl-bmd,wide-wide,s1,0,narrow,psnr,31.5\n")
    g = _by(mean_gains(read_scores([*files, later]), methods=["dl-bmd"]))
    assert g[("dl-bmd", "psnr")].per_block["wide-wide"] == 1.5


def test_format_gains_lays_out_the_table(files):
    gains = mean_gains(read_scores(files), methods=["dl-bmd"])
    text = format_gains(gains)
    lines = text.splitlines()
    assert lines[0].split() == ["method", "metric", *DEFAULT_BLOCKS, "all", "(n)"]
    assert len(lines) == 1 + len(GAIN_METRICS)
    assert lines[1] == (
        f"{'dl-bmd':18s} {'psnr':21s} {'-':>14s} {'+2.00':>14s} {'-0.50':>14s}    +1.38 (4)"
    )
    assert lines[3].endswith(f"{'-':>14s} -")  # no rotation-aligned rows
    assert text.endswith("\n")


def test_bad_gains_input(tmp_path, files):
    with pytest.raises(ValueError, match="no CSV file given"):
        read_scores([])
    with pytest.raises(FileNotFoundError, match="no such CSV file"):
        read_scores([tmp_path / "missing.csv"])
    bad = tmp_path / "bad.csv"
    bad.write_text("method,config,value\nx,y,1\n")
    with pytest.raises(ValueError, match="lacks the column.s. scene, seed, lens, metric"):
        read_scores([bad])
    bad.write_text(HEADER + "blurred,narrow-wide,s1,0,narrow,psnr,high\n")
    with pytest.raises(ValueError, match="line 2: value 'high' is not a number"):
        read_scores([bad])
    scores = read_scores(files)
    with pytest.raises(ValueError, match="method 'xu' is not in the CSV files"):
        mean_gains(scores, methods=["xu"])
    with pytest.raises(ValueError, match="block 'tele' is not in the CSV files"):
        mean_gains(scores, blocks=["tele"])
    no_ref = {k: v for k, v in scores.items() if k[0] != "blurred"}
    with pytest.raises(ValueError, match="no 'blurred' rows"):
        mean_gains(no_ref)
