"""Tests of dualdeblur.report: saving figures (the figures are drawn by the CLI tests)."""

import pytest

from dualdeblur.report import finish_figure, pyplot


def test_finish_figure_saves_a_png_once_and_closes_the_figure(tmp_path):
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(2, 1.5))
    ax.plot([0, 1], [1, 0])
    path = finish_figure(fig, tmp_path / "f.png")
    assert path == tmp_path / "f.png"
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not plt.fignum_exists(fig.number)
    assert [p.name for p in tmp_path.iterdir()] == ["f.png"]  # no temporary file left
    fig2, _ = plt.subplots()
    with pytest.raises(FileExistsError, match="f.png already exists"):
        finish_figure(fig2, path)
    with pytest.raises(FileNotFoundError, match="the folder for the output does not exist"):
        finish_figure(fig2, tmp_path / "none" / "g.png")
    plt.close(fig2)
