import dataclasses
import json

import numpy as np
import pytest

from dlo import artifacts
from dlo.artifacts import Artifact, Provenance
from dlo.errors import InputError


@dataclasses.dataclass
class Sample(Artifact):
    KIND = "sample"
    VERSION = (1, 2)

    name: str
    values: list[float]
    image: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 0)))


def _save(tmp_path, **prov):
    a = Sample("x", [1.0, 2.5], np.arange(12, dtype=np.float32).reshape(3, 4))
    return artifacts.save(a, tmp_path / "s", Provenance(stage="test", config={"k": 1}, seed=3, **prov))


def test_round_trip_keeps_values_arrays_and_provenance(tmp_path):
    path = _save(tmp_path)
    saved = artifacts.load_with_provenance(Sample, path)
    assert saved.artifact.name == "x" and saved.artifact.values == [1.0, 2.5]
    np.testing.assert_array_equal(saved.artifact.image, np.arange(12, dtype=np.float32).reshape(3, 4))
    p = saved.provenance
    assert p.stage == "test" and p.seed == 3 and p.config == {"k": 1} and p.config_hash and p.created
    assert json.loads(path.read_text())["schema"] == "dlo.sample/1.2"


def test_content_hash_ignores_time_but_not_content(tmp_path):
    a = _save(tmp_path / "a", created="2026-01-01T00:00:00+00:00", wall_s=1.0)
    b = _save(tmp_path / "b", created="2027-05-05T00:00:00+00:00", wall_s=9.0)
    assert artifacts.content_hash(a) == artifacts.content_hash(b)
    c = artifacts.save(Sample("y", [1.0, 2.5], np.zeros(2)), tmp_path / "c", Provenance(stage="test"))
    assert artifacts.content_hash(c) != artifacts.content_hash(a)


def _one_line_error(excinfo, *needles):
    msg = str(excinfo.value)
    assert "\n" not in msg
    for n in needles:
        assert n in msg, msg


def test_truncated_npz_is_refused(tmp_path):
    path = _save(tmp_path)
    npz = path.with_suffix(".npz")
    npz.write_bytes(npz.read_bytes()[:40])
    with pytest.raises(InputError) as e:
        artifacts.load(Sample, path)
    _one_line_error(e, "s.npz", "corrupt NPZ")


def test_npz_from_another_run_is_refused(tmp_path):
    path = _save(tmp_path)
    other = artifacts.save(Sample("x", [1.0, 2.5], np.ones((3, 4), np.float32)), tmp_path / "o", Provenance("t"))
    path.with_suffix(".npz").write_bytes(other.with_suffix(".npz").read_bytes())
    with pytest.raises(InputError) as e:
        artifacts.load(Sample, path)
    _one_line_error(e, "does not match")


def test_invalid_json_is_refused(tmp_path):
    path = _save(tmp_path)
    path.write_text('{"schema": "dlo.sample/1.2", ')
    with pytest.raises(InputError) as e:
        artifacts.load(Sample, path)
    _one_line_error(e, "s.json", "invalid JSON")


def test_other_kind_and_newer_major_are_refused(tmp_path):
    path = _save(tmp_path)
    doc = json.loads(path.read_text())
    path.write_text(json.dumps({**doc, "schema": "dlo.frame/1.0"}))
    with pytest.raises(InputError) as e:
        artifacts.load(Sample, path)
    _one_line_error(e, "dlo.frame", "expected dlo.sample")
    path.write_text(json.dumps({**doc, "schema": "dlo.sample/2.0"}))
    with pytest.raises(InputError) as e:
        artifacts.load(Sample, path)
    _one_line_error(e, "newer")
    path.write_text(json.dumps({**doc, "schema": "dlo.sample/1.7"}))  # newer minor: still readable
    assert artifacts.load(Sample, path).name == "x"


def test_missing_field_is_named(tmp_path):
    path = _save(tmp_path)
    doc = json.loads(path.read_text())
    del doc["data"]["values"]
    path.write_text(json.dumps(doc))
    with pytest.raises(InputError) as e:
        artifacts.load(Sample, path)
    _one_line_error(e, "missing field 'values'")


def test_missing_file_is_named(tmp_path):
    with pytest.raises(InputError) as e:
        artifacts.load(Sample, tmp_path / "nothing.json")
    _one_line_error(e, "nothing.json", "no such artifact")


def test_failed_write_leaves_no_output_and_keeps_the_old(tmp_path):
    path = _save(tmp_path)
    before = path.read_bytes()
    bad = Sample("x", [float("nan")], np.zeros(1))
    with pytest.raises(ValueError):
        artifacts.save(bad, tmp_path / "s", Provenance("t"))
    assert path.read_bytes() == before
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
    with pytest.raises(ValueError):
        artifacts.save(bad, tmp_path / "fresh", Provenance("t"))
    assert not (tmp_path / "fresh.json").exists()


def test_how_long_planning_took_is_left_out_of_the_content_hash():
    # plan-handover records its planning time in the plan: two runs of `make run` had different
    # plan hashes, and so different hashes for every artifact after it
    from tests.conftest import ROOT

    doc = json.loads((ROOT / "fixtures" / "handovers" / "beyond-the-fingertips" / "plan.json").read_text())
    other = json.loads(json.dumps(doc))
    other["data"]["planning_s"] += 1.0
    for c in other["data"]["candidates"]:
        c["plan_s"] += 0.5
    assert artifacts.content_hash_of_document(doc) == artifacts.content_hash_of_document(other)
    other["data"]["cost"] += 0.1
    assert artifacts.content_hash_of_document(doc) != artifacts.content_hash_of_document(other)
