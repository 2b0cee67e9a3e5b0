"""The `dlo` command as a user meets it: help, one-line errors with exit codes, no partial output."""

import json
import subprocess
import sys


from tests.conftest import ROOT, run_dlo


def test_help_lists_the_commands_without_heavy_imports():
    r = run_dlo("--help")
    assert r.returncode == 0
    for cmd in ("sim", "capture", "artifact", "config", "bench"):
        assert cmd in r.stdout
    # `dlo --help` must stay instant: the CLI module imports no simulator, numerics or learning stack.
    probe = ("import sys, dlo.cli.main; heavy = [m for m in ('pybullet', 'numpy', 'scipy', 'cv2', 'torch', 'open3d') "
             "if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, cwd=ROOT)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr


def _assert_one_line_error(r, code, *needles):
    assert r.returncode == code, (r.returncode, r.stdout, r.stderr)
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, r.stderr
    assert "Traceback" not in r.stderr
    for n in needles:
        assert n in lines[0], lines[0]


def test_zero_cables_is_bad_input(tmp_path):
    r = run_dlo("sim", "new-bin", "--cables", 0, "--out", tmp_path / "w")
    _assert_one_line_error(r, 2, "--cables")
    assert not (tmp_path / "w").exists()


def test_missing_world(tmp_path):
    r = run_dlo("capture", "--world", tmp_path / "none.json", "--out", tmp_path / "f")
    _assert_one_line_error(r, 2, "none.json", "no such artifact")
    assert list(tmp_path.iterdir()) == []


def test_corrupt_world_json(tmp_path, scenes):
    w = tmp_path / "world.json"
    w.write_text((scenes / "small" / "world.json").read_text()[:500])
    r = run_dlo("capture", "--world", w, "--out", tmp_path / "f")
    _assert_one_line_error(r, 2, "world.json", "invalid JSON")
    assert not (tmp_path / "f.json").exists()


def test_corrupt_world_npz(tmp_path, scenes):
    (tmp_path / "world.json").write_text((scenes / "small" / "world.json").read_text())
    (tmp_path / "world.npz").write_bytes((scenes / "small" / "world.npz").read_bytes()[:1000])
    r = run_dlo("capture", "--world", tmp_path / "world.json", "--out", tmp_path / "f")
    _assert_one_line_error(r, 2, "world.npz", "corrupt NPZ")
    assert not (tmp_path / "f.json").exists()


def test_frame_given_as_world_is_refused(tmp_path, scenes):
    r = run_dlo("capture", "--world", scenes / "small" / "top.json", "--out", tmp_path / "f")
    _assert_one_line_error(r, 2, "dlo.frame", "expected dlo.world")
    assert not (tmp_path / "f.json").exists()


def test_unknown_camera(tmp_path, scenes):
    r = run_dlo("capture", "--world", scenes / "small" / "world.json", "--camera", "side", "--out", tmp_path / "f")
    _assert_one_line_error(r, 2, "unknown camera 'side'", "top")
    assert list(tmp_path.iterdir()) == []


def test_unknown_config_key(tmp_path, scenes):
    r = run_dlo("capture", "--world", scenes / "small" / "world.json", "--set", "noise_sigma=3",
                "--out", tmp_path / "f")
    _assert_one_line_error(r, 2, "unknown config key 'noise_sigma'")


def test_existing_output_survives_a_failed_run(tmp_path, scenes):
    out = tmp_path / "top"
    r = run_dlo("capture", "--world", scenes / "small" / "world.json", "--out", out)
    assert r.returncode == 0, r.stderr
    before = (tmp_path / "top.json").read_bytes()
    r = run_dlo("capture", "--world", scenes / "small" / "world.json", "--camera", "side", "--out", out)
    assert r.returncode == 2
    assert (tmp_path / "top.json").read_bytes() == before


def test_capture_writes_frame_truth_and_overlay(tmp_path, scenes):
    r = run_dlo("capture", "--world", scenes / "medium" / "world.json", "--camera", "inclined",
                "--out", tmp_path / "f", "--truth", tmp_path / "t", "--overlay", tmp_path / "o.png")
    assert r.returncode == 0, r.stderr
    assert r.stdout == ""  # stdout is kept for data; messages go to stderr
    doc = json.loads((tmp_path / "f.json").read_text())
    assert doc["schema"] == "dlo.frame/1.1" and doc["arrays"]["depth"]["dtype"] == "<f4"
    assert doc["provenance"]["inputs"]["world"]
    assert (tmp_path / "o.png").read_bytes()[:4] == b"\x89PNG"


def test_config_show_and_artifact_hash(scenes):
    r = run_dlo("config", "show", "new-bin")
    assert r.returncode == 0 and "cables = 31" in r.stdout and "[cable]" in r.stdout
    r = run_dlo("artifact", "hash", scenes / "small" / "world.json")
    assert r.returncode == 0 and len(r.stdout.split()[0]) == 64
    _assert_one_line_error(run_dlo("config", "show", "nope"), 2, "unknown stage")


def test_the_progress_bar_says_how_long_it_ran_and_what_is_left():
    import io

    from dlo.cli.common import ProgressBar

    t = [100.0]
    out = io.StringIO()
    bar = ProgressBar(stream=out, clock=lambda: t[0])
    bar(0, 4, "bin 1")
    t[0] += 90
    bar(1, 4, "bin 1 done")
    t[0] += 90
    bar(2, 4, "bin 2 done")
    t[0] += 200
    bar(4, 4, "done")
    lines = out.getvalue().splitlines()
    assert lines[0].endswith("0/4 bin 1 (0:00)")
    assert lines[1].endswith("1/4 bin 1 done (1:30, about 4:30 left)")  # 90 s a bin, 3 to go
    assert lines[2].endswith("2/4 bin 2 done (3:00, about 3:00 left)")
    assert lines[3].endswith("4/4 done (6:20)")
    bar(0, 10, "a new count")  # another total starts the clock anew
    assert out.getvalue().splitlines()[-1].endswith("(0:00)")


def test_version():
    from dlo import __version__

    r = run_dlo("--version")
    assert r.returncode == 0 and r.stdout.startswith(f"dlo {__version__}"), (r.stdout, r.stderr)


def test_artifact_show_is_one_json_document_with_the_data():
    r = run_dlo("artifact", "show", ROOT / "fixtures" / "scenes" / "small" / "top.json")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["schema"].startswith("dlo.frame/") and doc["data"]["camera"] == "top"
    assert doc["provenance"]["stage"] == "capture" and "rgb" in doc["arrays"]


def test_help_lists_the_stages_in_pipeline_order():
    r = run_dlo("--help")
    listed = [line.split()[1] for line in r.stdout.splitlines() if line.startswith("│ ") and line[2:3].isalpha()]
    stages = ["capture", "segment", "select-grasp", "pick", "move", "capture-tactile", "reconstruct", "correct",
              "plan-handover", "handover", "mount"]
    assert [n for n in listed if n in stages] == stages, listed


def test_no_help_text_loses_its_brackets_to_markup():
    # rich reads [...] as markup: "[[gelsight]]" in a help text came out as "[]"
    import typer.main
    from typer.testing import CliRunner

    from dlo.cli.main import app

    root = typer.main.get_command(app)

    def paths(cmd, prefix=()):
        yield prefix
        if hasattr(cmd, "commands"):  # a group (typer may vendor click: no isinstance)
            for name, sub in cmd.commands.items():
                yield from paths(sub, prefix + (name,))

    runner = CliRunner()
    for path in paths(root):
        out = runner.invoke(app, [*path, "--help"], terminal_width=200).output
        assert "[]" not in out, (path, [line for line in out.splitlines() if "[]" in line])
