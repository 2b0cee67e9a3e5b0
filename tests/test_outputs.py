"""The outputs of a command are one unit (dlo/outputs.py): unusable paths are refused before any
work; a failure, an I/O error or a kill at any write leaves the whole previous state or the whole
new one; the next run removes what an interrupted one left."""

import os
import shutil
import sys

import pytest

from dlo import artifacts, outputs
from dlo.errors import InputError
from dlo.schema import Frame, Segmentation
from tests.conftest import SCENES, run_dlo
from tests.test_cli import _assert_one_line_error

FRAME = SCENES / "small" / "top"


def _segment(tmp_path, *extra, out="seg"):
    return run_dlo("segment", "--frame", FRAME, "--out", tmp_path / out, "--overlay", tmp_path / f"{out}.png", *extra)


def _leftovers(folder):
    return sorted(n for n in os.listdir(folder) if n.startswith("."))


def _state(tmp_path, name="seg"):
    """The artifact's content hash and its overlay's bytes (None where absent); loading refuses
    a JSON and an NPZ that do not belong together."""
    if not (tmp_path / f"{name}.json").exists():
        return None
    artifacts.load(Segmentation, tmp_path / name)
    return artifacts.content_hash(tmp_path / name), (tmp_path / f"{name}.png").read_bytes()


def test_a_file_where_the_output_folder_should_be_is_refused_before_any_work(tmp_path):
    (tmp_path / "afile").write_text("x")
    r = run_dlo("pick", "--world", SCENES / "small" / "world", "--grasp", tmp_path / "none",
                "--out", tmp_path / "w", "--log", tmp_path / "afile" / "log")
    _assert_one_line_error(r, 2, "afile", "not a folder")
    assert sorted(os.listdir(tmp_path)) == ["afile"]


@pytest.mark.parametrize("out", ["", ".", "..", "n" * 300])
def test_unusable_output_names_are_refused(tmp_path, out):
    r = run_dlo("segment", "--frame", FRAME, "--out", out, cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "internal" not in r.stderr
    assert os.listdir(tmp_path) == []


def test_an_output_whose_json_is_a_folder_leaves_no_orphan(tmp_path):
    (tmp_path / "out.json").mkdir()
    r = run_dlo("segment", "--frame", FRAME, "--out", tmp_path / "out")
    _assert_one_line_error(r, 2, "out.json", "folder")
    assert sorted(os.listdir(tmp_path)) == ["out.json"]


def test_an_unwritable_overlay_keeps_the_previous_artifact(tmp_path):
    assert _segment(tmp_path).returncode == 0
    before = _state(tmp_path)
    (tmp_path / "blocker").write_text("x")
    r = run_dlo("segment", "--frame", FRAME, "--out", tmp_path / "seg", "--set", "n_prompts=5",
                "--overlay", tmp_path / "blocker" / "o.png")
    _assert_one_line_error(r, 2, "blocker")
    assert _state(tmp_path) == before
    assert _leftovers(tmp_path) == []


def test_an_input_that_is_also_the_output_is_refused(tmp_path):
    shutil.copy(f"{FRAME}.json", tmp_path / "top.json")
    shutil.copy(f"{FRAME}.npz", tmp_path / "top.npz")
    r = run_dlo("segment", "--frame", tmp_path / "top", "--out", tmp_path / "top")
    _assert_one_line_error(r, 2, "top.json", "both an input and an output")
    artifacts.load(Frame, tmp_path / "top")


def test_usage_errors_are_one_line(tmp_path):
    r = run_dlo("segment", "--frmae", FRAME, "--out", tmp_path / "s")
    _assert_one_line_error(r, 2, "--frmae")


def _run_in_child(args, fault):
    """Run `dlo ARGS` in a forked child in which ``fault(kind, k)`` may act at the k-th write
    (kind "write": a file's bytes; "replace": a rename); returns the child's exit status."""
    pid = os.fork()
    if pid == 0:  # the child: never returns into pytest
        try:
            counter = {"write": 0, "replace": 0}
            real_write, real_replace = outputs._write_synced, os.replace

            def write(path, payload):
                counter["write"] += 1
                fault("write", counter["write"])
                real_write(path, payload)

            def replace(a, b):
                counter["replace"] += 1
                fault("replace", counter["replace"])
                real_replace(a, b)

            outputs._write_synced = write
            outputs.os.replace = replace
            sys.argv = ["dlo", *map(str, args)]
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, 2)
            from dlo.cli.main import main

            main()
            os._exit(0)
        except SystemExit as e:
            os._exit(e.code if isinstance(e.code, int) else 1)
        except BaseException:
            os._exit(99)
    _, status = os.waitpid(pid, 0)
    return os.waitstatus_to_exitcode(status)


def _segment_args(tmp_path, *extra):
    return ["segment", "--frame", FRAME, "--out", tmp_path / "seg", "--overlay", tmp_path / "seg.png", *extra]


# Three stages that write several files: (arguments, a setting that changes every output)
STAGES = {
    "segment": (lambda d: _segment_args(d), "n_prompts=5"),
    "capture": (lambda d: ["capture", "--world", SCENES / "small" / "world", "--out", d / "top", "--truth",
                           d / "top.truth", "--overlay", d / "top.png"], "noise_scale=0.5"),
    "select-grasp": (lambda d: ["select-grasp", "--seg", SCENES / "small" / "seg", "--frame", FRAME, "--out",
                                d / "grasp", "--overlay", d / "grasp.png"], "r=0.3"),
}


def _outputs(folder):
    """Each output's version: an artifact's content hash (its JSON and NPZ loaded together), a
    PNG's bytes."""
    outputs.recover(folder)  # as the next reader would
    out = {}
    for p in sorted(folder.iterdir()):
        if p.name.startswith("."):
            continue
        if p.suffix == ".json":
            artifacts.verify(p)
            out[p.name] = artifacts.content_hash(p)
        elif p.suffix == ".png":
            out[p.name] = p.read_bytes()
    return out


def _count_writes(args):
    """How many files the command writes (a run in a child that counts them)."""
    r, w = os.pipe()

    def count(what, n):
        os.write(w, what[0].encode())

    assert _run_in_child(args, count) == 0
    os.close(w)
    seen = os.read(r, 1000).decode()
    os.close(r)
    return seen.count("w"), seen.count("r")


@pytest.fixture(scope="module", params=sorted(STAGES))
def stage(request, tmp_path_factory):
    """A stage, the versions of its outputs before (its defaults) and after (the setting), and the
    number of its writes and renames."""
    if request.param == "select-grasp" and not (SCENES / "small" / "seg.json").exists():
        seg = tmp_path_factory.mktemp("seg")
        assert run_dlo(*_segment_args(seg)).returncode == 0
        STAGES["select-grasp"] = (lambda d, s=seg: ["select-grasp", "--seg", s / "seg", "--frame", FRAME, "--out",
                                                     d / "grasp", "--overlay", d / "grasp.png"], "r=0.3")
    args, setting = STAGES[request.param]
    old, new = tmp_path_factory.mktemp("old"), tmp_path_factory.mktemp("new")
    assert run_dlo(*args(old)).returncode == 0
    assert run_dlo(*args(new), "--set", setting).returncode == 0
    before, after = _outputs(old), _outputs(new)
    assert all(before[k] != after[k] for k in before), "the setting must change every output"
    writes, renames = _count_writes([*args(new), "--set", setting])
    return args, setting, before, after, writes, renames


def _fresh_previous(stage, tmp_path):
    args, *_ = stage
    assert run_dlo(*args(tmp_path)).returncode == 0


@pytest.mark.parametrize("kind", ["write", "replace"])
def test_a_kill_at_any_write_of_a_stage_leaves_one_whole_state(stage, tmp_path, kind):
    args, setting, before, after, writes, renames = stage
    for k in range(1, (writes if kind == "write" else renames) + 1):
        folder = tmp_path / f"{kind}{k}"
        folder.mkdir()
        _fresh_previous(stage, folder)

        def kill(what, n, k=k):
            if what == kind and n == k:
                os._exit(137)  # as kill -9: no clean-up runs

        assert _run_in_child([*args(folder), "--set", setting], kill) == 137
        # the next reader sees one whole state: the previous one before the commit point (the
        # journal renamed into place), the new one after it
        state = _outputs(folder)
        assert state == (after if kind == "replace" and k >= 2 else before), (kind, k)
        # the next run on that output leaves no temporary behind
        assert run_dlo(*args(folder)).returncode == 0
        assert _leftovers(folder) == [], (kind, k)


def test_an_io_error_at_any_write_of_a_stage_before_the_commit_keeps_the_previous_state(stage, tmp_path):
    args, setting, before, after, writes, renames = stage
    for kind, k in [("write", k) for k in range(1, writes + 1)] + [("replace", 1)]:
        folder = tmp_path / f"{kind}{k}"
        folder.mkdir()
        _fresh_previous(stage, folder)

        def fail(what, n, kind=kind, k=k):
            if what == kind and n == k:
                raise OSError(5, "Input/output error")

        assert _run_in_child([*args(folder), "--set", setting], fail) == 2, (kind, k)
        assert _leftovers(folder) == [], (kind, k)  # the failed command removed its own, no recovery needed
        assert _outputs(folder) == before, (kind, k)


def test_two_writers_on_one_output_end_in_one_whole_pair(tmp_path):
    import subprocess

    from tests.conftest import ROOT

    cmds = [[sys.executable, "-m", "dlo.cli.main", *map(str, _segment_args(tmp_path, "--set", f"n_prompts={n}"))]
            for n in (5, 20)]
    procs = [subprocess.Popen(c, cwd=ROOT, stderr=subprocess.DEVNULL) for c in cmds]
    assert [p.wait(timeout=300) for p in procs] == [0, 0]
    assert _state(tmp_path) is not None
    assert _leftovers(tmp_path) == []


def test_recovery_rolls_a_passed_commit_forward_and_an_unfinished_one_back(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    (a / "x").write_bytes(b"old x")
    (b / "y").write_bytes(b"old y")
    tx = outputs.Transaction()
    tx.stage(a / "x", b"new x")
    tx.stage(b / "y", b"new y")
    journal = f".dlo-commit-{tx.tx}.json"
    (a / journal).write_bytes(tx.journal()[2])  # the journal reached one folder of two: not committed
    outputs.recover(a)
    assert (a / "x").read_bytes() == b"old x" and (b / "y").read_bytes() == b"old y"
    assert _leftovers(a) == [] and _leftovers(b) == []

    tx = outputs.Transaction()
    tx.stage(a / "x", b"new x")
    tx.stage(b / "y", b"new y")
    journal = f".dlo-commit-{tx.tx}.json"
    for folder in (a, b):  # in every folder: committed, the renames are finished
        (folder / journal).write_bytes(tx.journal()[2])
    os.replace(tx.staged[a / "x"], a / "x")  # one rename done before the kill
    outputs.recover(b)
    assert (a / "x").read_bytes() == b"new x" and (b / "y").read_bytes() == b"new y"
    assert _leftovers(a) == [] and _leftovers(b) == []


def test_check_output_names_the_cause():
    with pytest.raises(InputError, match="empty"):
        outputs.check_output("", "artifact")
    with pytest.raises(InputError, match="is a file"):
        outputs.check_output(__file__ + "/x", "artifact")
