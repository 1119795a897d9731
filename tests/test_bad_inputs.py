"""Bad and hostile inputs through the ``dualdeblur`` command (issue 20).

Each case asserts the exit status, the one line the user reads and that
nothing was left behind where the command writes. In-process
(:func:`dualdeblur.cli.main`) where possible; a subprocess for signals, closed
pipes and concurrent runs.
"""

import contextlib
import os
import re
import shutil
import signal
import subprocess
import sys
import time
import tomllib

import numpy as np
import pytest
import tomli_w

from dualdeblur.cli import main
from dualdeblur.io import write_image

#: A small capture (92x62) and a deblur run of a fraction of a second on it.
SYNTH = ["synth", "--scene", "layers-coffee", "--size", "92", "62", "--blur-px", "4", "-q"]
QUICK = ["--scales", "1", "--iterations", "1", "--max-blur-px", "6", "-q"]


@pytest.fixture(scope="module")
def capture(tmp_path_factory):
    """A capture folder (never written into)."""
    cap = tmp_path_factory.mktemp("bad") / "cap"
    assert main([*SYNTH, "-o", str(cap)]) == 0
    return cap


@pytest.fixture(scope="module")
def result(capture):
    """A result folder of ``capture`` (never written into)."""
    out = capture.parent / "res"
    assert main(["deblur", str(capture), "-o", str(out), *QUICK]) == 0
    return out


@pytest.fixture(autouse=True)
def _log_dir(tmp_path_factory, monkeypatch):
    """Error logs go to a folder of their own, not into the output location."""
    logs = tmp_path_factory.mktemp("logs")
    monkeypatch.setenv("DUALDEBLUR_LOG_DIR", str(logs))
    return logs


def _tree(path):
    """Every file and folder under ``path``, hidden ones included."""
    return sorted(str(p.relative_to(path)) for p in path.rglob("*"))


def _run_case(argv, capsys, where, *, rc, match):
    """Run ``argv`` in-process: status ``rc``, one stderr line matching, ``where`` unchanged."""
    before = _tree(where)
    got = main([str(a) for a in argv])
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert got == rc, err
    assert len(lines) == 1, err
    assert re.search(match, lines[0]), lines[0]
    assert _tree(where) == before, "left behind: " + str(set(_tree(where)) ^ set(before))
    return lines[0]


def _rig_variant(capture, tmp_path, edit) -> list:
    """``--narrow/--wide/--rig`` of ``capture`` with its rig file changed by ``edit(doc)``."""
    doc = tomllib.loads((capture / "rig.toml").read_text())
    edit(doc)
    rig = tmp_path / "rig.toml"
    rig.write_text(tomli_w.dumps(doc))
    return ["--narrow", capture / "narrow.png", "--wide", capture / "wide.png", "--rig", rig]


def _set(path, value=None, *, delete=False):
    """An ``edit`` for :func:`_rig_variant`: set (or delete) ``doc[path[0]]...[path[-1]]``."""

    def edit(doc):
        target = doc
        for key in path[:-1]:
            target = target[key]
        if delete:
            del target[path[-1]]
        else:
            target[path[-1]] = value

    return edit


def _replace_focal(value):
    def edit(doc):
        doc["narrow"]["focal_px"] = value

    return edit


# ----------------------------------------------------------------------- rig fields
RIG_CASES = [
    (
        _set(("narrow", "exposure"), 0.05),
        r"rig\.toml: narrow\.exposure must be \[start, end\] seconds \(two numbers\), got 0\.05$",
    ),
    (
        _set(("wide", "exposure"), [0.0, "0.05"]),
        r"rig\.toml: wide\.exposure must be \[start, end\] seconds \(two numbers\), "
        r"got \[0\.0, \"0\.05\"\]$",
    ),
    (
        _set(("narrow", "principal_point"), 47.5),
        r"rig\.toml: narrow\.principal_point must be \[cx, cy\] pixels \(two numbers\), "
        r"got 47\.5$",
    ),
    (
        _set(("narrow", "principal_point"), [5000.0, 30.0]),
        r"narrow\.principal_point \[5000, 30\] is more than one image size off the 92x62 image",
    ),
    (
        _set(("baseline",), "0.015 0 0"),
        r"rig\.toml: baseline must be three numbers \[x, y, z\] \(metres\), got \"0\.015 0 0\"$",
    ),
    (
        _set(("cor",), [0.0, 0.1]),
        r"rig\.toml: cor must be three numbers \[x, y, z\] \(metres\), got \[0\.0, 0\.1\]$",
    ),
    (
        _set(("cor",), [0.0, 0.0, 50.0]),
        r"rig\.toml: cor \[0\.0, 0\.0, 50\.0\] m is 50 m from the wide lens; .* within 10 m",
    ),
    (
        _replace_focal("536"),
        r"rig\.toml: narrow\.focal_px must be a number \(pixels\), got \"536\"$",
    ),
    (
        _replace_focal(1e-4),
        r"rig\.toml: narrow\.focal_px = 0\.0001 is outside 5\.5-11094\.1 px \(0\.05x to 100x "
        r"the 92x62 image's diagonal\)",
    ),
    (_replace_focal(1e300), r"rig\.toml: narrow\.focal_px = 1e\+300 is outside 5\.5-11094\.1 px"),
    (_replace_focal(float("nan")), r"rig\.toml: narrow\.focal_px must be finite, got nan$"),
    (_replace_focal(0.0), r"rig\.toml: narrow\.focal_px must be > 0, got 0\.0$"),
    (
        _set(("narrow", "width"), 92.0),
        r"rig\.toml: narrow\.width must be a positive integer \(pixels\), got 92\.0$",
    ),
    (
        _set(("wide", "height"), True),
        r"rig\.toml: wide\.height must be a positive integer \(pixels\), got true$",
    ),
    (_set(("narrow", "focal"), 3.0), r"rig\.toml: unknown field narrow\.focal$"),
    (_set(("narrow", "height"), delete=True), r"rig\.toml: narrow\.height is missing$"),
    (_set(("wide",), 3), r"rig\.toml: \[wide\] must be a table, got 3$"),
]


@pytest.mark.parametrize("edit, match", RIG_CASES)
def test_a_bad_rig_field_is_named(capture, tmp_path, capsys, edit, match):
    files = _rig_variant(capture, tmp_path, edit)
    argv = ["deblur", *files, "-o", tmp_path / "out", *QUICK]
    _run_case(argv, capsys, tmp_path, rc=2, match=r"^dualdeblur deblur: error: .*" + match)


def test_a_rig_file_that_is_not_utf8(capture, tmp_path, capsys):
    files = _rig_variant(capture, tmp_path, lambda doc: None)
    files[-1].write_bytes(b"\xff\xfe[narrow]\n")
    argv = ["deblur", *files, "-o", tmp_path / "out", *QUICK]
    _run_case(argv, capsys, tmp_path, rc=2, match=r"rig\.toml: not a valid TOML file")


# ----------------------------------------------------------------------- limits
@pytest.mark.parametrize(
    "option, match",
    [
        (
            ["--max-blur-px", "200"],
            r"--max-blur-px 200 is more than 0\.25 x the longer side of the 92x62 narrow "
            r"image: give --max-blur-px up to 23$",
        ),
        (["--max-blur-px", "1000"], r"--max-blur-px 1000 is more than .* up to 23$"),
        (["--max-blur-px", "100"], r"--max-blur-px 100 is more than .* up to 23$"),
        (
            ["--scales", "12"],
            r"--scales 12: the coarsest level of the 92x62 narrow image would be 2x1 pixels, "
            r"and each level needs at least 12 pixels a side; give --scales 1 to 5 for these "
            r"images \(for 12 scales the images need at least 521 pixels a side\)$",
        ),
        (["--scales", "0"], r"n_scales must be an integer >= 1, got 0"),
    ],
)
def test_limits_are_checked_before_any_work(capture, tmp_path, capsys, option, match):
    argv = ["deblur", capture, "-o", tmp_path / "out", "-q", *option]
    t0 = time.perf_counter()
    _run_case(argv, capsys, tmp_path, rc=2, match=r"^dualdeblur deblur: error: " + match)
    assert time.perf_counter() - t0 < 5  # refused up front, not after the work


def _pair(tmp_path, width, height):
    """Noise images of ``width x height`` with a rig that says so (52/26 mm)."""
    rng = np.random.default_rng(0)
    for name in ("narrow", "wide"):
        write_image(tmp_path / f"{name}.png", rng.random((height, width, 3)).astype(np.float32))
    lens = {"width": width, "height": height, "exposure": [0.0, 0.05]}
    doc = {
        "baseline": [0.01, 0.0, 0.0],
        "narrow": {**lens, "focal_mm35": 52.0},
        "wide": {**lens, "focal_mm35": 26.0},
    }
    (tmp_path / "rig.toml").write_text(tomli_w.dumps(doc))
    return ["--narrow", tmp_path / "narrow.png", "--wide", tmp_path / "wide.png"] + [
        "--rig",
        tmp_path / "rig.toml",
    ]


def test_a_tiny_image_states_the_minimum_size(tmp_path, capsys):
    argv = ["deblur", *_pair(tmp_path, 3, 3), "-o", tmp_path / "out", "-q"]
    _run_case(
        argv,
        capsys,
        tmp_path,
        rc=2,
        match=r"error: the narrow image is 3x3 pixels; dualdeblur needs images of at least "
        r"12x12 pixels$",
    )


def test_a_blur_the_coarsest_level_cannot_start_from(tmp_path, capsys):
    argv = ["deblur", *_pair(tmp_path, 200, 48), "-o", tmp_path / "out", "-q"]
    _run_case(
        argv + ["--scales", "1", "--max-blur-px", "45"],
        capsys,
        tmp_path,
        rc=2,
        match=r"error: --max-blur-px 45 needs 91x91 poses at the coarsest of 1 scales, more "
        r"than the 81x81 it may start from: give --max-blur-px up to 40, or more --scales",
    )


@pytest.mark.parametrize(
    "grid, match",
    [
        (["1000", "1000"], r"--grid draws at most 64x64 PSFs \(1 to 64 across and down\), "),
        (["65", "1"], r"--grid draws at most 64x64 PSFs .* got 65x1$"),
        (["0", "3"], r"--grid needs at least 1x1 PSFs, got 0x3$"),
    ],
)
def test_psf_grid_is_bounded(capture, tmp_path, capsys, grid, match):
    argv = ["psf", capture, "-o", tmp_path / "p.png", "--grid", *grid]
    _run_case(argv, capsys, tmp_path, rc=2, match=r"^dualdeblur psf: error: " + match)


# ----------------------------------------------------------------------- result folders
def _broken_result(result, tmp_path, damage):
    res = tmp_path / "res"
    shutil.copytree(result, res)
    damage(res)
    return res


@pytest.mark.parametrize(
    "damage, match",
    [
        (
            lambda r: (r / "result.json").write_text('{"cor": [0, 0'),
            r"res/result\.json: not a valid result\.json \(Expecting .*\); deblur the capture "
            r"again$",
        ),
        (
            lambda r: (r / "result.json").write_text("[1, 2]"),
            r"res/result\.json: not a valid result\.json \(a JSON table expected, got list\)",
        ),
        (
            lambda r: (r / "mdf_narrow.npy").unlink(),
            r"res/mdf_narrow\.npy: missing from the result folder",
        ),
        (
            lambda r: (r / "depth_wide.npy").write_bytes(b"\x93NUMPY garbage"),
            r"res/depth_wide\.npy: not a readable \.npy array",
        ),
        (lambda r: (r / "result.json").unlink(), r"res: not a dualdeblur result"),
    ],
)
def test_a_damaged_result_folder_is_named(capture, result, tmp_path, capsys, damage, match):
    res = _broken_result(result, tmp_path, damage)
    argv = ["evaluate", res, "--truth", capture / "truth", "--json", tmp_path / "e.json"]
    _run_case(argv, capsys, tmp_path, rc=2, match=r"^dualdeblur evaluate: error: .*" + match)


def test_the_truth_of_another_capture_is_refused(capture, result, tmp_path, capsys):
    other = tmp_path / "other"
    synth = [a if a != "layers-coffee" else "motorcycle" for a in SYNTH]
    assert main([*synth, "-o", str(other)]) == 0
    capsys.readouterr()
    argv = ["evaluate", result, "--truth", other / "truth"]
    _run_case(
        argv,
        capsys,
        tmp_path,
        rc=2,
        match=r"res/narrow\.png does not look like a deblurred .*other/narrow\.png "
        r"\(correlation -?[\d.]+, expected at least 0\.5\): is the truth folder the one of "
        r"the capture this result was deblurred from\?$",
    )


# ----------------------------------------------------------------------- outputs
def test_an_existing_output_is_never_overwritten(capture, tmp_path, capsys):
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "keep.txt").write_text("mine")
    argv = ["deblur", capture, "-o", tmp_path / "out", *QUICK]
    _run_case(argv, capsys, tmp_path, rc=2, match=r"out already exists and is not empty")
    assert (tmp_path / "out" / "keep.txt").read_text() == "mine"


_HOLD = """
import sys, time
from dualdeblur.io import claim_output
with claim_output(sys.argv[1]):
    print("held", flush=True)
    time.sleep(60)
"""


@contextlib.contextmanager
def _held(path):
    """A process that holds the claim on ``path`` (another run writing it)."""
    proc = subprocess.Popen([sys.executable, "-c", _HOLD, str(path)], stdout=subprocess.PIPE)
    try:
        assert proc.stdout.readline().strip() == b"held"
        yield proc
    finally:
        proc.kill()
        proc.wait()


@pytest.mark.parametrize("command", ["deblur", "synth", "psf"])
def test_an_output_another_run_writes_is_taken(capture, tmp_path, capsys, command):
    out = tmp_path / ("out.png" if command == "psf" else "out")
    argv = {
        "deblur": ["deblur", capture, "-o", out, *QUICK],
        "synth": [*SYNTH, "-o", out],
        "psf": ["psf", capture, "-o", out, "--grid", "2", "2"],
    }[command]
    with _held(out) as holder:
        _run_case(
            argv,
            capsys,
            tmp_path,
            rc=2,
            match=rf"^dualdeblur {command}: error: .*{out.name} is taken: another dualdeblur "
            rf"run \(process {holder.pid}\) is writing it; wait for it to finish, or choose",
        )
    assert not out.exists()


def _cli(*args, **kwargs):
    return subprocess.Popen(
        [sys.executable, "-m", "dualdeblur", *map(str, args)],
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        **kwargs,
    )


def test_two_runs_to_one_output_one_wins(capture, tmp_path):
    out = tmp_path / "out"
    runs = [_cli("deblur", capture, "-o", out, *QUICK) for _ in range(2)]
    results = sorted((p.wait(timeout=60), p.stderr.read()) for p in runs)
    assert [rc for rc, _ in results] == [0, 2], results
    assert results[0][1] == ""
    assert re.fullmatch(
        r"dualdeblur deblur: error: .*out (is taken: another dualdeblur run( \(process \d+\))? is "
        r"writing it|already exists and is not empty); .*\n",
        results[1][1],
    ), results[1][1]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    assert (out / "result.json").is_file()


# ----------------------------------------------------------------------- unexpected errors
@pytest.mark.parametrize("error", [RuntimeError("boom\nsecond line"), MemoryError()])
def test_an_unexpected_error_is_one_line_and_a_log(
    capture, tmp_path, capsys, monkeypatch, _log_dir, error
):
    def fail(*args, **kwargs):
        raise error

    monkeypatch.setattr("dualdeblur.results.deblur", fail)
    argv = ["deblur", capture, "-o", tmp_path / "out", *QUICK]
    what = "RuntimeError: boom" if isinstance(error, RuntimeError) else "MemoryError"
    line = _run_case(
        argv,
        capsys,
        tmp_path,
        rc=1,
        match=rf"^dualdeblur deblur: error: {what} \(details in .*dualdeblur-deblur-.*\.log\)$",
    )
    log = re.search(r"details in (.*)\)$", line).group(1)
    assert os.path.dirname(log) == str(_log_dir)
    text = open(log).read()
    assert "Traceback (most recent call last)" in text and "in fail" in text


# ----------------------------------------------------------------------- signals, pipes
def _wait_for(proc, prefix, timeout=60):
    """Read ``proc``'s stderr until a line starts with ``prefix``; the lines read."""
    lines, t0 = [], time.monotonic()
    while time.monotonic() - t0 < timeout:
        line = proc.stderr.readline()
        if not line:
            break
        lines.append(line)
        if line.startswith(prefix):
            return lines
    raise AssertionError(f"no {prefix!r} line: {lines}")


@pytest.mark.parametrize("sig, rc", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_during_the_work_cleans_up(capture, tmp_path, sig, rc):
    out = tmp_path / "out"
    proc = _cli(
        "deblur", capture, "-o", out, "--scales", "2", "--iterations", "6", "--max-blur-px", "10"
    )
    _wait_for(proc, "deblur: scale 2")
    proc.send_signal(sig)
    assert proc.wait(timeout=60) == rc
    rest = proc.stderr.read().strip().splitlines()
    assert rest[-1] == "dualdeblur deblur: interrupted; nothing was written", rest
    assert not any("Traceback" in line for line in rest)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "preload, module",
    [
        # the sub-commands' imports (matplotlib, scipy, ...) after the package's
        ("import dualdeblur", "dualdeblur.cli.synth"),
        # the first heavy module: ``import dualdeblur`` is light, so the command's
        # handler is in place by then
        ("pass", "numpy"),
    ],
)
def test_ctrl_c_while_the_command_imports_is_quiet(preload, module):
    """SIGINT arrives while ``dualdeblur.cli`` imports ``module``: status 130, no trace."""
    code = (
        f"import os, signal, sys\n{preload}\n"
        "class Hook:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        f"        if name == {module!r}:\n"
        "            os.kill(os.getpid(), signal.SIGINT)\n"
        "sys.meta_path.insert(0, Hook())\n"
        "from dualdeblur.cli import main\n"
        "sys.exit(main(['--version']))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        timeout=60,
    )
    assert (proc.returncode, proc.stdout, proc.stderr) == (130, "", "")


@pytest.mark.parametrize("command", ["evaluate", "help"])
def test_a_closed_pipe_is_quiet(capture, result, tmp_path, command):
    """``dualdeblur evaluate ... | head -1`` with the reader gone at once: quiet.

    Status 141 (128 + SIGPIPE); argparse's help ignores a failed write itself (0).
    """
    args = {
        "evaluate": ["evaluate", result, "--truth", capture / "truth"],
        "help": ["deblur", "--help"],
    }[command]
    read, write = os.pipe()
    proc = _cli(*args, stdout=write)
    os.close(write)
    os.close(read)  # before the command prints (it imports for a second first)
    assert proc.wait(timeout=60) == (141 if command == "evaluate" else 0)
    assert proc.stderr.read() == ""
    assert list(tmp_path.iterdir()) == []


def test_the_log_dir_can_be_unwritable(capture, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("DUALDEBLUR_LOG_DIR", str(tmp_path / "no" / "such"))
    monkeypatch.setattr("dualdeblur.results.deblur", lambda *a, **k: 1 / 0)
    argv = ["deblur", capture, "-o", tmp_path / "out", *QUICK]
    _run_case(
        argv,
        capsys,
        tmp_path,
        rc=1,
        match=r"^dualdeblur deblur: error: ZeroDivisionError: division by zero \(no log written: ",
    )
