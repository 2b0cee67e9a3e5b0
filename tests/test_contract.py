"""The error contract, attacked with generated input (hypothesis): a value out of its declared
range, a mistyped or non-finite scalar in an artifact, a changed or truncated NPZ, an array of
the wrong kind with consistent hashes, an unusable output path. Each must end in exit 2 with one
line on stderr that is not an internal error, and leave every file as it was.

The commands run in this process (dlo.cli.main.main), so that an example costs a stage's work and
not an interpreter's start. `pytest -m long tests/test_contract.py` runs many more examples."""

import contextlib
import dataclasses
import io
import json
import os
import shutil
import sys
import tempfile
import typing
from contextlib import redirect_stderr
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dlo import artifacts
from dlo.perception.grasp import SelectGraspConfig
from dlo.perception.segmenter import SegmentConfig
from dlo.schema import Frame
from tests.conftest import SCENES

SMALL = SCENES / "small"
EXAMPLES = {"ci": 12, "long": 300}


def _settings(profile="ci"):
    return settings(max_examples=EXAMPLES[profile], deadline=None, derandomize=profile == "ci",
                    suppress_health_check=[HealthCheck.too_slow])


def dlo(*args) -> tuple[int, str]:
    """`dlo ARGS` in this process: (exit code, stderr)."""
    from dlo.cli.main import main

    err = io.StringIO()
    argv = sys.argv
    sys.argv = ["dlo", *map(str, args)]
    try:
        with redirect_stderr(err):
            try:
                main()
                code = 0
            except SystemExit as e:
                code = e.code if isinstance(e.code, int) else 1
    finally:
        sys.argv = argv
    return code, err.getvalue()


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _assert_refused(code, err, before, folder):
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2, (code, err)
    assert len(lines) == 1, err
    assert lines[0].startswith("dlo: error: ") and "internal error" not in lines[0], lines[0]
    assert _snapshot(folder) == before


def _numeric_fields(cls, prefix=""):
    """(dotted key, metadata, type) of every number (or list of numbers) a config declares."""
    hints = typing.get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        if dataclasses.is_dataclass(default):
            out += _numeric_fields(type(default), prefix + f.name + ".")
        elif tp in (int, float) and "range" in f.metadata:
            out.append((prefix + f.name, f.metadata, tp))
    return out


def _out_of_range(meta, tp):
    """A value that the field's declared range refuses (or a non-finite one)."""
    r = meta["range"]
    bad = [st.sampled_from(["nan", "inf", "-inf"])] if tp is float else []
    if "ge" in r:
        bad.append(st.floats(-1e6, r["ge"], exclude_max=True).map(lambda v: v if tp is float else int(np.floor(v))))
    if "gt" in r:
        bad.append(st.floats(-1e6, r["gt"]).map(lambda v: v if tp is float else int(np.floor(v))))
    if "le" in r:
        bad.append(st.floats(r["le"], 1e6, exclude_min=True).map(lambda v: v if tp is float else int(np.ceil(v))))
    return st.one_of(*bad).filter(lambda v: isinstance(v, str) or not _within(v, r))


def _within(v, r):
    return (("ge" not in r or v >= r["ge"]) and ("gt" not in r or v > r["gt"])
            and ("le" not in r or v <= r["le"]) and ("lt" not in r or v < r["lt"]))


SEGMENT_FIELDS = _numeric_fields(SegmentConfig)
GRASP_FIELDS = _numeric_fields(SelectGraspConfig)


@contextlib.contextmanager
def fresh():
    """A new folder with the small scene's frame and world for each example (an example changes them)."""
    folder = Path(tempfile.mkdtemp(prefix="dlo-contract-"))
    try:
        for name in ("top", "world"):
            for ext in (".json", ".npz"):
                shutil.copy(SMALL / f"{name}{ext}", folder / f"{name}{ext}")
        yield folder
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def _config_attack(work, data, command, fields):
    key, meta, tp = data.draw(st.sampled_from(fields), label="key")
    value = data.draw(_out_of_range(meta, tp), label="value")
    before = _snapshot(work)
    code, err = dlo(*command, "--set", f"{key}={value}")
    _assert_refused(code, err, before, work)
    assert key in err


@given(data=st.data())
@_settings()
def test_an_out_of_range_segment_setting_is_refused_before_any_work(data):
    with fresh() as work:
        _config_attack(work, data, ["segment", "--frame", work / "top", "--out", work / "seg"], SEGMENT_FIELDS)


@given(data=st.data())
@_settings()
def test_an_out_of_range_select_grasp_setting_is_refused(data):
    with fresh() as work:
        code, _ = dlo("segment", "--frame", work / "top", "--out", work / "seg")
        assert code == 0
        _config_attack(work, data, ["select-grasp", "--seg", work / "seg", "--frame", work / "top", "--out", work / "g"],
                       GRASP_FIELDS)


def _scalar_paths(doc, path=()):
    """Paths to the scalars of a frame's data whose declared type is one scalar type."""
    hints = typing.get_type_hints(Frame)
    return [(k,) for k, v in doc["data"].items() if hints.get(k) in (str, float, int, bool)]


WRONG = st.one_of(st.text(max_size=5), st.none(), st.booleans(), st.lists(st.integers(), max_size=2),
                  st.sampled_from(["NaN", "Infinity", "1e999"]))


@given(data=st.data())
@_settings()
def test_a_mistyped_or_non_finite_frame_field_is_refused(data):
    with fresh() as work:
        doc = json.loads((work / "top.json").read_text())
        (key,) = data.draw(st.sampled_from(_scalar_paths(doc)), label="field")
        value = data.draw(WRONG, label="value")
        raw = json.dumps(doc["data"][key])
        if isinstance(value, str) and value in ("NaN", "Infinity", "1e999"):
            text = (work / "top.json").read_text().replace(f'"{key}": {raw}', f'"{key}": {value}', 1)
        else:
            tp = typing.get_type_hints(Frame)[key]
            ok = {str: str, float: (int, float), int: int, bool: bool}[tp]
            if isinstance(value, ok) and not isinstance(value, bool) or (tp is bool and isinstance(value, bool)):
                return  # a value of the right type: not an attack
            doc["data"][key] = value
            text = json.dumps(doc, indent=1)
        (work / "top.json").write_text(text)
        before = _snapshot(work)
        code, err = dlo("segment", "--frame", work / "top", "--out", work / "seg")
        _assert_refused(code, err, before, work)


def _npz_attack(work, data):
    blob = bytearray((work / "top.npz").read_bytes())
    if data.draw(st.booleans(), label="truncate"):
        blob = blob[:data.draw(st.integers(0, len(blob) - 1), label="length")]
    else:
        i = data.draw(st.integers(0, len(blob) - 1), label="offset")
        blob[i] ^= data.draw(st.integers(1, 255), label="xor")
    (work / "top.npz").write_bytes(bytes(blob))
    before = _snapshot(work)
    code, err = dlo("segment", "--frame", work / "top", "--out", work / "seg")
    if code == 0:  # a flip in a zip header field that nothing reads (a timestamp): the arrays are intact
        assert artifacts.load(Frame, work / "top").rgb.size
        return
    _assert_refused(code, err, before, work)
    assert "top.npz" in err


@given(data=st.data())
@_settings()
def test_a_changed_or_truncated_npz_is_refused(data):
    with fresh() as work:
        _npz_attack(work, data)


ARRAY_ATTACKS = st.sampled_from(["dtype", "rank", "columns", "empty", "inf", "all_nan"])


@given(attack=ARRAY_ATTACKS, array=st.sampled_from(["rgb", "depth"]))
@_settings()
def test_an_array_of_the_wrong_kind_with_consistent_hashes_is_refused(attack, array):
    with fresh() as work:
        saved = artifacts.load_with_provenance(Frame, work / "top")
        f = saved.artifact
        a = getattr(f, array)
        bad = {"dtype": a.astype(np.float64 if a.dtype == np.uint8 else np.int32),
               "rank": a.reshape(-1),
               "columns": np.concatenate([a, a[:, :1]], axis=1) if array == "rgb" else a[:, :-1],
               "empty": a[:0],
               "inf": np.where(np.arange(a.size).reshape(a.shape) % 2 == 0, np.inf, a).astype(a.dtype)
               if a.dtype.kind == "f" else None,
               "all_nan": np.full_like(a, np.nan) if a.dtype.kind == "f" else None}[attack]
        if bad is None:
            return
        setattr(f, array, bad)
        artifacts.save(f, work / "top", saved.provenance)  # hashes consistent with the changed array
        before = _snapshot(work)
        code, err = dlo("segment", "--frame", work / "top", "--out", work / "seg")
        _assert_refused(code, err, before, work)


NAMES = st.one_of(st.just(""), st.just("."), st.just(".."), st.text("abc", min_size=256, max_size=300),
                  st.sampled_from(["afile/x", "adir"]))


@given(name=NAMES, option=st.sampled_from(["--out", "--overlay"]))
@_settings()
def test_an_unusable_output_path_is_refused_and_nothing_changes(name, option):
    with fresh() as work:
        (work / "afile").write_text("x")
        (work / "adir").mkdir(exist_ok=True)
        (work / "adir" / "keep").write_text("x")
        before = _snapshot(work)
        paths = {"--out": work / "seg", "--overlay": work / "seg.png"}
        paths[option] = name if name in ("", ".", "..") else work / name
        cwd = os.getcwd()
        os.chdir(work)
        try:
            code, err = dlo("segment", "--frame", work / "top", "--out", paths["--out"], "--overlay", paths["--overlay"])
        finally:
            os.chdir(cwd)
        _assert_refused(code, err, before, work)


@pytest.mark.long
@given(data=st.data())
@_settings("long")
def test_long_out_of_range_settings(data):
    with fresh() as work:
        _config_attack(work, data, ["segment", "--frame", work / "top", "--out", work / "seg"], SEGMENT_FIELDS)


@pytest.mark.long
@given(data=st.data())
@_settings("long")
def test_long_changed_npz(data):
    with fresh() as work:
        _npz_attack(work, data)


# --- the cases the attack found, one by one -------------------------------------------------------

def test_a_corrupt_npy_header_inside_the_npz_is_bad_input():
    # a flipped byte in the .npy header that numpy parses as a Python literal was a TokenError
    with fresh() as work:
        with np.load(work / "top.npz") as z:  # stored uncompressed, so that the header can be reached
            arrays = {k: z[k] for k in z.files}
        np.savez(work / "top.npz", **arrays)
        assert artifacts.load(Frame, work / "top").rgb.size
        blob = bytearray((work / "top.npz").read_bytes())
        i = blob.index(b"{'descr'")
        blob[i + 1] ^= 1
        (work / "top.npz").write_bytes(bytes(blob))
        before = _snapshot(work)
        code, err = dlo("segment", "--frame", work / "top", "--out", work / "seg")
        _assert_refused(code, err, before, work)
        assert "corrupt NPZ" in err


def test_artifact_hash_and_show_check_read_the_npz():
    with fresh() as work:
        assert dlo("artifact", "hash", work / "top")[0] == 0
        blob = bytearray((work / "top.npz").read_bytes())
        blob[len(blob) // 2] ^= 0xFF
        (work / "top.npz").write_bytes(bytes(blob))
        for args in (("artifact", "hash", work / "top"), ("artifact", "show", "--check", work / "top")):
            before = _snapshot(work)
            code, err = dlo(*args)
            _assert_refused(code, err, before, work)


def test_a_truncated_jpeg_is_refused_not_half_decoded(tmp_path):
    import cv2

    rgb = np.zeros((120, 160, 3), np.uint8)
    cv2.circle(rgb, (80, 60), 30, (0, 200, 255), 5)
    ok, jpg = cv2.imencode(".jpg", rgb)
    (tmp_path / "cut.jpg").write_bytes(jpg.tobytes()[: len(jpg) // 2])
    before = _snapshot(tmp_path)
    code, err = dlo("segment", "--rgb", tmp_path / "cut.jpg", "--out", tmp_path / "seg")
    _assert_refused(code, err, before, tmp_path)
    assert "truncated" in err


@pytest.mark.parametrize("args,needle", [
    (["segment", "--frame", SMALL / "top", "--set", "max_pixels=1000"], "max_pixels"),
    (["segment", "--frame", SMALL / "top", "--set", "n_prompts=100000000"], "max_prompts"),
    (["sim", "new-bin", "--cables", "100000"], "max_cables"),
])
def test_inputs_past_the_documented_limits_are_refused_up_front(tmp_path, args, needle):
    code, err = dlo(*args, "--out", tmp_path / "out")
    _assert_refused(code, err, {}, tmp_path)
    assert needle in err


def _held_shape(path, robot="ur10e", provenance_inputs=None):
    from dlo.schema import HeldShape

    t = np.linspace(0, 0.3, 61)
    shape = HeldShape(frame_hash=None, robot=robot, diameter=0.011, clusters=1,
                      points=np.column_stack([0.5 + t, np.zeros_like(t), np.full_like(t, 0.6)]),
                      observed=np.ones(len(t), bool))
    artifacts.save(shape, path, artifacts.Provenance(stage="test", inputs=provenance_inputs or {}))


def test_a_handover_is_not_planned_on_a_world_where_the_holder_holds_nothing(tmp_path):
    _held_shape(tmp_path / "held")
    before = _snapshot(tmp_path)
    code, err = dlo("plan-handover", "--world", SMALL / "world", "--shape", tmp_path / "held",
                    "--out", tmp_path / "plan")
    _assert_refused(code, err, before, tmp_path)
    assert "holds no cable" in err


def test_correct_refuses_a_tactile_frame_of_another_world(tmp_path):
    from dlo.schema import TactileFrame
    from dlo.world import GripperSpec

    _held_shape(tmp_path / "held", provenance_inputs={"world": "0" * 64})
    eye = np.eye(4).tolist()
    tf = TactileFrame(robot="ur10e", gripper=GripperSpec(), opening=0.01, T_world_tcp=eye, T_tcp_gel=eye,
                      source="sim", world_hash="1" * 64, image=np.zeros((8, 8, 3), np.uint8),
                      reference=np.zeros((8, 8, 3), np.uint8))
    artifacts.save(tf, tmp_path / "tactile", artifacts.Provenance(stage="test"))
    before = _snapshot(tmp_path)
    code, err = dlo("correct", "--shape", tmp_path / "held", "--tactile", tmp_path / "tactile",
                    "--out", tmp_path / "corrected")
    _assert_refused(code, err, before, tmp_path)
    assert "another world" in err
