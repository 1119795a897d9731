"""Tests for dualdeblur.batch and ``dualdeblur batch``: parallel, resumable, like deblur."""

import argparse
import json
import os
import re
import shutil
import subprocess
import sys

import cv2
import numpy as np
import pytest
from dask.distributed import Client, LocalCluster

import dualdeblur.batch as batch_module
from dualdeblur.batch import find_captures, run_batch
from dualdeblur.cli import build_parser, main
from dualdeblur.cli.batch import NEEDS_DASK
from dualdeblur.cli.deblur import depth_warning
from dualdeblur.data import load_scene
from dualdeblur.pipeline import Settings
from dualdeblur.synth import simulate, write_capture

#: Tiny captures, two scales of one alternation: about a second each on a worker.
SETTINGS = Settings(n_scales=2, iterations=1, max_blur_px=6.0)
OPTIONS = ["--scales", "2", "--iterations", "1", "--max-blur-px", "6"]
#: The files of a result folder that depend on the inputs and settings only (report.png
#: shows the run time; result.json the timings and the input paths).
IMAGES = [
    "narrow.png",
    "wide.png",
    "depth_narrow.npy",
    "depth_wide.npy",
    "depth_narrow.png",
    "depth_wide.png",
    "depth_wide_measured.png",
    "mdf_narrow.npy",
    "mdf_wide.npy",
    "poses.npy",
]


@pytest.fixture(scope="module")
def client():
    """The module's one Dask cluster: two single-threaded worker processes."""
    with (
        LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        Client(cluster) as c,
    ):
        yield c


@pytest.fixture(scope="module")
def captures(tmp_path_factory):
    """A folder of three tiny simulated captures, cap0..cap2 (read them, never write)."""
    scene = load_scene("layers-coffee")
    root = tmp_path_factory.mktemp("batch") / "captures"
    root.mkdir()
    for seed in range(3):
        cap = simulate(scene.image, scene.depth, blur_px=3, rng=seed, size=(64, 48))
        write_capture(cap, root / f"cap{seed}")
    return root


def address(client) -> str:
    return client.scheduler_info()["address"]


def run(argv, capsys):
    rc = main(argv)
    out = capsys.readouterr()
    return rc, out.out, out.err


def _copy(captures, names, dest):
    dest.mkdir(exist_ok=True)
    for name in names:
        shutil.copytree(captures / name, dest / name)
    return dest


# ----------------------------------------------------------------------- the same results
#: Dask's workers run BLAS on one thread (``distributed.nanny.pre-spawn-environ``); a
#: BLAS on several threads sums in another order (docs/batch.md).
ONE_BLAS_THREAD = {k: "1" for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}


def test_batch_results_are_byte_identical_to_deblur_one_at_a_time(captures, client, tmp_path):
    rep = run_batch([captures], tmp_path / "out", settings=SETTINGS, client=client)
    names = ["cap0", "cap1", "cap2"]
    assert [c.name for c in rep.done] == names and rep.skipped == () and rep.ok
    assert [o.status for o in rep.outcomes] == ["done"] * 3
    assert all(o.seconds > 0 and o.error == "" for o in rep.outcomes)
    # `dualdeblur deblur` on each, one after the other, in a process of its own
    argvs = [
        ["deblur", str(captures / n), "-o", str(tmp_path / "one" / n), *OPTIONS, "-q"]
        for n in names
    ]
    (tmp_path / "one").mkdir()
    code = f"from dualdeblur.cli import main\nfor a in {argvs!r}:\n    assert main(a) == 0\n"
    env = {**os.environ, **ONE_BLAS_THREAD}
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    for name in names:
        res, one = tmp_path / "out" / name, tmp_path / "one" / name
        assert sorted(p.name for p in res.iterdir()) == sorted(p.name for p in one.iterdir())
        for f in IMAGES:
            assert (res / f).read_bytes() == (one / f).read_bytes(), (name, f)
        a, b = (json.loads((d / "result.json").read_text()) for d in (res, one))
        assert a["settings"] == b["settings"] and a["cor"] == b["cor"]
        assert (
            a["inputs"]
            == b["inputs"]
            == [str(captures / name / f) for f in ("narrow.png", "wide.png", "rig.toml")]
        )


# ----------------------------------------------------------------------- resume
def test_a_rerun_computes_only_the_captures_without_a_finished_result(
    captures, client, tmp_path, monkeypatch
):
    caps = _copy(captures, ["cap0", "cap1"], tmp_path / "caps")
    out = tmp_path / "out"
    seen = []
    rep = run_batch([caps], out, settings=SETTINGS, client=client, progress=seen.append)
    assert sorted(c.name for c in rep.done) == ["cap0", "cap1"]
    assert sorted(o.name for o in seen) == ["cap0", "cap1"]
    mtimes = {p: p.stat().st_mtime_ns for p in out.rglob("*")}
    _copy(captures, ["cap2"], caps)
    seen.clear()
    rep = run_batch([caps], out, settings=SETTINGS, client=client, progress=seen.append)
    assert [c.name for c in rep.done] == ["cap2"]
    assert [c.name for c in rep.skipped] == ["cap0", "cap1"] and rep.ok
    # the skipped ones are reported first, before any work
    assert [(o.name, o.status) for o in seen] == [
        ("cap0", "skipped"),
        ("cap1", "skipped"),
        ("cap2", "done"),
    ]
    assert str(seen[0]) == f"cap0: skipped, {out / 'cap0'} is finished"
    assert re.fullmatch(
        rf"cap2: done in \d+\.\d s, wrote {re.escape(str(out))}/cap2", str(seen[2])
    )
    assert {p: p.stat().st_mtime_ns for p in mtimes} == mtimes  # untouched
    # nothing left to do: no cluster is started at all
    monkeypatch.setattr(batch_module, "LocalCluster", None)
    rep = run_batch([caps], out, settings=SETTINGS, client=None)
    assert len(rep.skipped) == 3 and rep.done == ()


def test_a_finished_result_with_other_settings_is_not_taken_as_done(captures, client, tmp_path):
    caps = _copy(captures, ["cap0"], tmp_path / "caps")
    out = tmp_path / "out"
    run_batch([caps], out, settings=SETTINGS, client=client)
    other = Settings(n_scales=2, iterations=1, max_blur_px=6.0, seed=1)
    rep = run_batch([caps], out, settings=other, client=client)
    assert rep.done == () and rep.skipped == ()
    assert re.fullmatch(
        r"ValueError: .*cap0 is finished with other settings \(seed\); give those, another "
        r"OUT, or move it away to redo it",
        rep.failed[caps / "cap0"],
    )


def test_an_unfinished_folder_in_out_fails_its_capture_only(captures, client, tmp_path):
    caps = _copy(captures, ["cap0"], tmp_path / "caps")
    (tmp_path / "out" / "cap0").mkdir(parents=True)
    (tmp_path / "out" / "cap0" / "notes.txt").write_text("mine")
    rep = run_batch([caps], tmp_path / "out", settings=SETTINGS, client=client)
    assert re.fullmatch(
        r"FileExistsError: .*cap0 exists but is not a finished result \(no result\.json\); "
        r"move it away and run again",
        rep.failed[caps / "cap0"],
    )
    assert (tmp_path / "out" / "cap0" / "notes.txt").read_text() == "mine"


# ----------------------------------------------------------------------- the command
def test_a_failing_capture_is_reported_and_the_others_finish(captures, client, tmp_path, capsys):
    caps = _copy(captures, ["cap0", "cap1"], tmp_path / "caps")
    shutil.copytree(captures / "cap2", caps / "broken")
    (caps / "broken" / "rig.toml").write_text("[narrow\nwidth = ")
    out = tmp_path / "out"
    argv = ["batch", str(caps), "-o", str(out), "--scheduler", address(client)]
    rc, stdout, err = run([*argv, *OPTIONS], capsys)
    assert rc == 1 and stdout == ""
    lines = err.splitlines()
    assert lines[0] == (
        f"batch: 3 captures into {out}, on the Dask cluster at {address(client)}, "
        "2 scales x 1 iterations"
    )
    failed = [line for line in lines if "error" in line]
    assert len(failed) == 2 and re.fullmatch(
        r"dualdeblur batch: error: broken: RigError: .*broken/rig\.toml: not a valid TOML "
        r"file \(.*\)",
        failed[0],
    )
    assert failed[1] == (
        "dualdeblur batch: error: 1 of 3 captures failed (above); the same command again "
        "skips the finished ones"
    )
    done = [re.sub(r"\[\d/3\] ", "", line) for line in lines if " done in " in line]
    assert sorted(d.split(" done in ")[0] for d in done) == ["batch: cap0:", "batch: cap1:"]
    assert re.fullmatch(r"batch: 2 done, 0 skipped, 1 failed in \d+\.\d s", lines[-2])
    assert sorted(p.name for p in out.iterdir()) == ["cap0", "cap1"]  # nothing of broken
    # -q: the errors only; the finished ones are skipped
    rc, stdout, err = run([*argv, *OPTIONS, "-q"], capsys)
    assert rc == 1 and stdout == ""
    lines = err.splitlines()
    assert len(lines) == 2 and lines[0].startswith("dualdeblur batch: error: broken: RigError")
    assert lines[1].startswith("dualdeblur batch: error: 1 of 3 captures failed")


def test_the_command_skips_finished_results_and_quiet_prints_nothing(
    captures, client, tmp_path, capsys
):
    caps = _copy(captures, ["cap0"], tmp_path / "caps")
    argv = ["batch", str(caps / "cap0"), "-o", str(tmp_path / "out"), *OPTIONS, "-q"]
    argv += ["--scheduler", address(client)]
    assert run(argv, capsys) == (0, "", "")
    assert (tmp_path / "out" / "cap0" / "result.json").is_file()
    rc, _, err = run(argv[:-3], capsys)  # without -q and --scheduler: nothing to run
    assert rc == 0
    assert err.splitlines()[1:] == [
        f"batch: [1/1] cap0: skipped, {tmp_path / 'out' / 'cap0'} is finished",
        "batch: 0 done, 1 skipped, 0 failed in 0.0 s",
    ]


def test_the_default_cluster_is_local_single_threaded_processes(captures, tmp_path, monkeypatch):
    made = {}

    class Stop(Exception):
        pass

    def fake_cluster(**kwargs):
        made.update(kwargs)
        raise Stop

    monkeypatch.setattr(batch_module, "LocalCluster", fake_cluster)
    with pytest.raises(Stop):
        run_batch([captures / "cap0"], tmp_path / "out", workers=3)
    assert made["n_workers"] == 3 and made["threads_per_worker"] == 1 and made["processes"]
    made.clear()
    monkeypatch.setenv("DUALDEBLUR_LOG_DIR", str(tmp_path))  # its log
    # the command reports an unexpected error in one line (status 1), not a traceback
    assert main(["batch", str(captures / "cap0"), "-o", str(tmp_path / "o2"), "-q"]) == 1
    assert made["n_workers"] == 2  # the command's default


# ----------------------------------------------------------------------- finding captures
def test_a_folder_of_captures_is_expanded_in_name_order(captures, tmp_path):
    shutil.copytree(captures / "cap0", tmp_path / "one")
    assert find_captures([captures]) == [captures / f"cap{i}" for i in range(3)]
    # a capture named twice counts once; folders without narrow.png and hidden ones are
    # passed over (an unfinished write leaves a hidden temporary folder)
    root = tmp_path / "root"
    _copy(captures, ["cap1", "cap0"], root)
    shutil.copytree(captures / "cap2", root / ".cap2.tmp1234")
    (root / "notes").mkdir()
    got = find_captures([tmp_path / "one", root, root / "cap0"])
    assert got == [tmp_path / "one", root / "cap0", root / "cap1"]


@pytest.mark.parametrize(
    "argv, match",
    [
        (["batch", "{tmp}/empty", "-o", "{tmp}/out"], r"empty: no captures found \(no narrow"),
        (["batch", "{tmp}/nowhere", "-o", "{tmp}/out"], r"nowhere: no such capture folder$"),
        (
            ["batch", "{tmp}/a", "{tmp}/b", "-o", "{tmp}/out"],
            r"two captures named 'cap0': .*a/cap0 and .*b/cap0; their results would be the "
            r"same folder: rename one",
        ),
        (["batch", "{tmp}/a", "-o", "{tmp}/file"], r"file is a file, not a folder; choose"),
        (["batch", "{tmp}/a", "-o", "{tmp}/out", "--workers", "0"], r"workers must be a whole"),
    ],
)
def test_batch_errors(captures, tmp_path, capsys, argv, match):
    (tmp_path / "empty" / "sub").mkdir(parents=True)
    for d in ("a", "b"):
        _copy(captures, ["cap0"], tmp_path / d)
    (tmp_path / "file").write_text("x")
    rc, _, err = run([a.replace("{tmp}", str(tmp_path)) for a in argv], capsys)
    assert rc == 2
    lines = err.splitlines()
    assert lines[-1].startswith("dualdeblur batch: error: ") and re.search(match, lines[-1])
    assert not (tmp_path / "out").exists()


def test_workers_and_scheduler_exclude_each_other(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["batch", str(tmp_path), "-o", "o", "--workers", "2", "--scheduler", "tcp://x:1"])
    assert exc.value.code == 2
    assert "argument --scheduler: not allowed with argument --workers" in capsys.readouterr().err


# ----------------------------------------------------------------------- options, Dask
def _subparser(name: str) -> argparse.ArgumentParser:
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices[name]


def test_the_settings_options_are_deblurs():
    def settings_options(p):
        return {
            a.option_strings[0]: (a.default, a.help, a.type, a.metavar)
            for a in p._actions
            if a.dest
            in (
                "scales",
                "iterations",
                "final_iterations",
                "max_blur_px",
                "max_blind_pixels",
                "seed",
            )
        }

    batch, deblur = _subparser("batch"), _subparser("deblur")
    shared = settings_options(batch)
    assert shared == settings_options(deblur) and len(shared) == 6
    options = {a.option_strings[0] for a in batch._actions if a.option_strings}
    assert options == {"-h", "-o", "--workers", "--scheduler", "-q", *shared}
    assert all(a.help for a in batch._actions)
    text = batch.format_help()
    assert "(default: None)" not in text and "(default: False)" not in text
    assert re.search(r"single-threaded processes of the local cluster\s+\(default: 2\)", text)


def test_without_dask_the_command_says_how_to_install_it(monkeypatch, tmp_path, capsys):
    monkeypatch.setattr("dualdeblur.cli.batch._batch_module", lambda: None)
    rc, _, err = run(["batch", str(tmp_path), "-o", str(tmp_path / "out")], capsys)
    assert rc == 2 and err == NEEDS_DASK + "\n"
    assert NEEDS_DASK == "dualdeblur batch needs Dask: pip install 'dualdeblur[dask]'"
    assert not (tmp_path / "out").exists()


def test_the_rest_of_the_cli_works_without_dask(tmp_path):
    """A Python where ``import dask`` fails: the CLI imports, batch says so, others run."""
    code = (
        "import sys; sys.modules['dask'] = sys.modules['distributed'] = None\n"
        "from dualdeblur.cli import main\n"
        f"assert main(['batch', {str(tmp_path)!r}, '-o', {str(tmp_path / 'o')!r}]) == 2\n"
        "import dualdeblur.cli.deblur, dualdeblur.results\n"
        "assert 'dualdeblur.batch' not in sys.modules\n"
        f"sys.exit(main(['synth', '--scene', 'layers-coffee', '--size', '32', '24', '-q', "
        f"'-o', {str(tmp_path / 'cap')!r}]))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stderr == NEEDS_DASK + "\n"
    assert (tmp_path / "cap" / "rig.toml").is_file()


def test_a_misregistered_pair_gets_deblurs_warning_with_its_name(
    captures, client, tmp_path, capsys
):
    caps = _copy(captures, ["cap0"], tmp_path / "caps")
    wide = cv2.imread(str(caps / "cap0" / "wide.png"), cv2.IMREAD_UNCHANGED)
    cv2.imwrite(str(caps / "cap0" / "wide.png"), np.roll(wide, 3, axis=0))
    argv = ["batch", str(caps), "-o", str(tmp_path / "out"), *OPTIONS, "-q"]
    rc, _, err = run([*argv, "--scheduler", address(client)], capsys)
    assert rc == 0
    meta = json.loads((tmp_path / "out" / "cap0" / "result.json").read_text())
    assert meta["depth_trusted"] is False
    px = meta["depth_misregistration_px"]
    assert err == depth_warning(px, command="batch", capture="cap0") + "\n"
    assert err.startswith("dualdeblur batch: warning: cap0: the deblurred views were ")
