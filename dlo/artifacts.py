"""The artifact contract: typed, versioned records saved as ``<name>.json`` + ``<name>.npz``.

Every artifact is a dataclass deriving from :class:`Artifact`. Its ``np.ndarray`` fields go to
the NPZ file, everything else to the JSON file under ``data``. The JSON also carries the
schema (``dlo.<kind>/<major>.<minor>``), the provenance, and the shape, dtype and sha256 of each
array, so that an NPZ that does not belong to its JSON (a truncated file, a copy from another
run) is refused on load.

Loading is strict: another kind, a newer major version, a missing field, an unreadable file —
each is an :class:`~dlo.errors.InputError` whose message names the file. Writes go through
:mod:`dlo.outputs`: the NPZ and JSON of an artifact, and every other file the same command
writes, are replaced together or not at all.

The content hash (:func:`content_hash`) covers what was computed and from what — data, arrays,
stage, package version, config, inputs, seed — and leaves out when and how fast it was
computed and at which commit, so two runs of the same command compare equal.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import functools
import hashlib
import importlib
import io
import json
import os
import subprocess
import time
import types
import typing
from pathlib import Path
from typing import Any, ClassVar, TypeVar

import numpy as np

from dlo import __version__
from dlo.config import to_dict
from dlo.errors import InputError

# Provenance fields that say when, how fast and at which commit: not part of the content hash.
VOLATILE_PROVENANCE = ("created", "wall_s", "git_rev")


@dataclasses.dataclass
class Provenance:
    stage: str
    config: dict[str, Any] = dataclasses.field(default_factory=dict)
    config_hash: str = ""
    inputs: dict[str, str] = dataclasses.field(default_factory=dict)
    seed: int | None = None
    version: str = __version__
    git_rev: str | None = None
    created: str = ""
    wall_s: float | None = None


def provenance(stage: str, config, inputs: dict[str, Path] | None = None, seed: int | None = None,
               t0: float | None = None, hashes: dict[str, str | None] | None = None):
    """A stage's provenance. ``inputs``: the input artifacts, recorded by content hash; ``hashes``:
    hashes recorded as given (None left out): inputs already hashed, inputs that are no artifact
    (an image file, a bag), and what the inputs came from (the world a frame was captured in), so
    that a later stage can check its inputs belong together."""
    cfg = config if isinstance(config, dict) else to_dict(config)
    recorded = {name: content_hash(p) for name, p in (inputs or {}).items()}
    recorded.update({name: h for name, h in (hashes or {}).items() if h})
    return Provenance(
        stage=stage,
        config=cfg,
        config_hash=config_hash(cfg),
        inputs=recorded,
        seed=seed,
        wall_s=None if t0 is None else round(time.perf_counter() - t0, 3),
    )


@dataclasses.dataclass
class Artifact:
    """Base of every artifact. Subclasses set KIND and VERSION and declare their fields."""

    KIND: ClassVar[str] = ""
    VERSION: ClassVar[tuple[int, int]] = (1, 0)
    # Checked on load, with each array's rank, fixed sizes and dtype kind taken from its default:
    NAN_OK: ClassVar[tuple[str, ...]] = ()  # float arrays where NaN means "no data" (inf never does)
    # data that says how fast it was computed (dotted, name[] for a list's items): not in the content hash
    VOLATILE: ClassVar[tuple[str, ...]] = ()
    SAME: ClassVar[tuple[tuple[str, ...], ...]] = ()  # groups of "array.axis" whose sizes agree

    def check(self) -> str | None:
        """What makes a loaded artifact unusable beyond its types and arrays (None: nothing)."""
        return None

    @classmethod
    def schema(cls) -> str:
        return f"dlo.{cls.KIND}/{cls.VERSION[0]}.{cls.VERSION[1]}"


A = TypeVar("A", bound=Artifact)


@dataclasses.dataclass
class Saved:
    """An artifact with the provenance it was saved with."""

    artifact: Any
    provenance: Provenance
    json_path: Path


def artifact_paths(path: str | os.PathLike) -> tuple[Path, Path]:
    """``x``, ``x.json`` or ``x.npz`` -> (``x.json``, ``x.npz``)."""
    p = Path(path)
    if p.suffix in (".json", ".npz"):
        p = p.with_suffix("")
    return p.with_name(p.name + ".json"), p.with_name(p.name + ".npz")


def _canonical(obj: Any) -> bytes:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False).encode()


def sha256_bytes(b: bytes) -> str:
    return hashlib.sha256(b).hexdigest()


def _array_sha(a: np.ndarray) -> str:
    h = hashlib.sha256()
    h.update(f"{a.dtype.str}{a.shape}".encode())
    h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def config_hash(config: dict[str, Any]) -> str:
    return sha256_bytes(_canonical(config))[:16]


@functools.lru_cache(maxsize=1)
def git_revision() -> str | None:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short=12", "HEAD"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=2,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None if out.returncode == 0 else None


def _jsonable(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _jsonable(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float) and not np.isfinite(value):
        raise ValueError(f"non-finite float {value} cannot be stored in JSON; use an array field")
    return value


def _field_is_array(tp: Any) -> bool:
    return tp is np.ndarray or typing.get_origin(tp) is np.ndarray


def _split_fields(cls: type) -> tuple[list[dataclasses.Field], list[dataclasses.Field]]:
    hints = typing.get_type_hints(cls)
    arrays, values = [], []
    for f in dataclasses.fields(cls):
        (arrays if _field_is_array(hints[f.name]) else values).append(f)
    return arrays, values


def _atomic_write(path: Path, payload: bytes) -> None:
    from dlo import outputs

    outputs.write(path, payload)


def write_bytes_atomic(path: str | os.PathLike, payload: bytes) -> None:
    """Any other output (PNG overlays, reports), committed with the command's artifacts."""
    _atomic_write(Path(path), payload)


def _document(artifact: Artifact, provenance: Provenance) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    arrays_f, values_f = _split_fields(type(artifact))
    arrays = {f.name: np.asarray(getattr(artifact, f.name)) for f in arrays_f}
    for name, a in arrays.items():
        if a.dtype == object:
            raise TypeError(f"array field {name!r} has dtype object; artifacts hold plain arrays only")
    doc = {
        "schema": artifact.schema(),
        "provenance": _jsonable(provenance),
        "data": {f.name: _jsonable(getattr(artifact, f.name)) for f in values_f},
        "arrays": {
            n: {"shape": list(a.shape), "dtype": a.dtype.str, "sha256": _array_sha(a)} for n, a in arrays.items()
        },
    }
    return doc, arrays


def content_hash_of_document(doc: dict[str, Any]) -> str:
    doc = json.loads(json.dumps(doc))
    for key in VOLATILE_PROVENANCE:
        doc.get("provenance", {}).pop(key, None)
    try:
        volatile = artifact_class(_parse_schema(doc.get("schema", ""), Path("?"))[0]).VOLATILE
    except InputError:
        volatile = ()
    for path in volatile:
        _drop(doc.get("data", {}), path.split("."))
    return sha256_bytes(_canonical(doc))


def _drop(node: Any, keys: list[str]) -> None:
    """Remove ``keys`` (a dotted path, ``name[]`` for each item of a list) from ``node``."""
    key, rest = keys[0], keys[1:]
    items = node.get(key[:-2], []) if key.endswith("[]") else None
    if items is not None:
        for item in items if isinstance(items, list) else []:
            if isinstance(item, dict) and rest:
                _drop(item, rest)
    elif isinstance(node, dict):
        if rest:
            _drop(node.get(key, {}), rest)
        else:
            node.pop(key, None)


def save(artifact: Artifact, path: str | os.PathLike, provenance: Provenance) -> Path:
    """Save atomically; returns the JSON path. Fills the provenance's time, version and git rev."""
    json_path, npz_path = artifact_paths(path)
    provenance = dataclasses.replace(
        provenance,
        config_hash=provenance.config_hash or config_hash(provenance.config),
        created=provenance.created or _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        git_rev=provenance.git_rev or git_revision(),
    )
    doc, arrays = _document(artifact, provenance)
    if arrays:
        buf = io.BytesIO()
        np.savez_compressed(buf, **arrays)
        _atomic_write(npz_path, buf.getvalue())
    _atomic_write(json_path, json.dumps(doc, indent=1, sort_keys=True).encode() + b"\n")
    return json_path


def read_document(path: str | os.PathLike) -> tuple[dict[str, Any], Path]:
    from dlo import outputs

    json_path, _ = artifact_paths(path)
    try:
        raw = outputs.readable(json_path).read_bytes()
    except FileNotFoundError:
        raise InputError(f"{json_path}: no such artifact") from None
    except OSError as e:
        raise InputError(f"{json_path}: cannot read ({e.strerror})") from None
    try:
        doc = json.loads(raw, parse_constant=_no_constant)
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise InputError(f"{json_path}: invalid JSON ({e})") from None
    except _NonFinite as e:
        raise InputError(f"{json_path}: {e} in JSON (numbers must be finite)") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("schema"), str):
        raise InputError(f"{json_path}: not a dlo artifact (no 'schema' field)")
    return doc, json_path


class _NonFinite(ValueError):
    pass


def _no_constant(name: str):
    raise _NonFinite(name)


def content_hash(path: str | os.PathLike) -> str:
    """Hash of an artifact's content, ignoring when/how fast/at which commit it was made."""
    doc, _ = read_document(path)
    return content_hash_of_document(doc)


def _parse_schema(schema: str, where: Path) -> tuple[str, int, int]:
    try:
        kind, ver = schema.split("/")
        major, minor = (int(x) for x in ver.split("."))
        if not kind.startswith("dlo."):
            raise ValueError
    except ValueError:
        raise InputError(f"{where}: malformed schema {schema!r}") from None
    return kind[4:], major, minor


def _coerce(value: Any, tp: Any, where: str) -> Any:
    """JSON value -> the declared field type (nested dataclasses, tuples, optionals)."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None:
            return None
        return _coerce(value, args[0], where) if len(args) == 1 else value
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise InputError(f"{where}: expected an object")
        return from_dict(tp, value, where)
    if origin in (list, tuple):
        args = typing.get_args(tp)
        if not isinstance(value, list):
            raise InputError(f"{where}: expected a list")
        if origin is tuple and args and args[-1] is not Ellipsis:
            return tuple(_coerce(v, a, where) for v, a in zip(value, args))
        inner = args[0] if args else Any
        items = [_coerce(v, inner, where) for v in value]
        return tuple(items) if origin is tuple else items
    if origin is dict:
        _, vt = typing.get_args(tp) or (Any, Any)
        return {k: _coerce(v, vt, where) for k, v in value.items()}
    if tp in _SCALARS:
        return _scalar(value, tp, where)
    return value


_SCALARS = {float: "a number", int: "an integer", str: "a string", bool: "true or false"}


def _scalar(value: Any, tp: type, where: str) -> Any:
    """A JSON scalar of the declared type: "diameter": "thick" or "robot": null is refused here,
    not passed on to a stage (or a 4-minute mount) that fails on it or, worse, does not."""
    ok = (isinstance(value, bool) if tp is bool else
          isinstance(value, (int, float)) and not isinstance(value, bool) if tp is float else
          isinstance(value, int) and not isinstance(value, bool) if tp is int else isinstance(value, str))
    if not ok:
        raise InputError(f"{where}: expected {_SCALARS[tp]}, got {json.dumps(value)[:40]}")
    if tp is float and not np.isfinite(value):
        raise InputError(f"{where}: expected a finite number, got {value!r}")
    return float(value) if tp is float else value


def from_dict(cls: type, data: dict[str, Any], where: str) -> Any:
    """Build a dataclass from a JSON object; a missing required field is an error naming it."""
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for f in dataclasses.fields(cls):
        if _field_is_array(hints[f.name]):
            continue
        if f.name in data:
            kwargs[f.name] = _coerce(data[f.name], hints[f.name], f"{where}: field {f.name!r}")
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise InputError(f"{where}: missing field {f.name!r}")
    return cls(**kwargs)


def artifact_class(kind: str) -> type[Artifact]:
    """The class of artifacts of ``kind`` (every artifact class is defined in dlo.schema)."""
    importlib.import_module("dlo.schema")  # defines them

    found, todo = {}, [Artifact]
    while todo:
        for sub in todo.pop().__subclasses__():
            found.setdefault(sub.KIND, sub)
            todo.append(sub)
    if kind not in found:
        raise InputError(f"unknown artifact kind dlo.{kind}")
    return found[kind]


def verify(path: str | os.PathLike) -> Saved:
    """Load whatever artifact ``path`` is, with every check a stage's load makes (its NPZ
    included): `dlo artifact show --check` and `dlo artifact hash`."""
    doc, json_path = read_document(path)
    kind, _, _ = _parse_schema(doc["schema"], json_path)
    return load_with_provenance(artifact_class(kind), json_path)


def load(cls: type[A], path: str | os.PathLike) -> A:
    return load_with_provenance(cls, path).artifact


def load_with_provenance(cls: type[A], path: str | os.PathLike) -> Saved:
    doc, json_path = read_document(path)
    kind, major, minor = _parse_schema(doc["schema"], json_path)
    if kind != cls.KIND:
        raise InputError(f"{json_path}: is a dlo.{kind} artifact, expected dlo.{cls.KIND}")
    if major > cls.VERSION[0]:
        raise InputError(
            f"{json_path}: schema {doc['schema']} is newer than this dlo reads ({cls.schema()}); upgrade dlo"
        )
    if major < cls.VERSION[0]:
        raise InputError(f"{json_path}: schema {doc['schema']} is older than this dlo reads ({cls.schema()})")
    for key in ("data", "provenance", "arrays"):
        if not isinstance(doc.get(key), dict):
            raise InputError(f"{json_path}: missing field {key!r}")
    where = str(json_path)
    arrays_f, _ = _split_fields(cls)
    arrays: dict[str, np.ndarray] = {}
    if arrays_f:
        arrays = _load_arrays(json_path, doc["arrays"], [f.name for f in arrays_f])
    artifact = from_dict(cls, doc["data"], where)
    if arrays:
        _check_arrays(cls, arrays, artifact_paths(json_path)[1])
    for name, a in arrays.items():
        setattr(artifact, name, a)
    problem = artifact.check()
    if problem:
        raise InputError(f"{json_path}: {problem}")
    provenance = from_dict(Provenance, doc["provenance"], f"{where}: provenance")
    return Saved(artifact, provenance, json_path)


def _kind(dtype: np.dtype) -> str:
    return "integer" if dtype.kind in "iu" else {"f": "float", "b": "bool"}.get(dtype.kind, dtype.str)


def _check_arrays(cls: type, arrays: dict[str, np.ndarray], npz_path: Path) -> None:
    """Each array as its field's default declares it (rank, the sizes of its later axes that are not
    0 there, dtype kind, uint8 exactly), finite (NaN only where the class allows it), and the sizes in
    ``cls.SAME`` in agreement: an NPZ with consistent hashes can still hold the wrong thing."""
    defaults = {f.name: f.default_factory() for f in dataclasses.fields(cls)
                if f.name in arrays and f.default_factory is not dataclasses.MISSING}
    for name, a in arrays.items():
        d = defaults.get(name)
        if isinstance(d, np.ndarray):
            # the first axis counts items (its default size says nothing); a later one of a size is fixed
            want = "x".join(str(n) if n and i else "N" for i, n in enumerate(d.shape)) or "a scalar"
            if a.ndim != d.ndim or any(m and i and n != m for i, (n, m) in enumerate(zip(a.shape, d.shape))):
                raise InputError(f"{npz_path}: array {name!r} is {'x'.join(map(str, a.shape)) or 'a scalar'}, "
                                 f"expected {want}")
            if (d.dtype == np.uint8 and a.dtype != np.uint8) or _kind(a.dtype) != _kind(d.dtype):
                raise InputError(f"{npz_path}: array {name!r} has dtype {a.dtype}, expected {d.dtype}")
        if a.dtype.kind == "f" and a.size:
            if np.isinf(a).any():
                raise InputError(f"{npz_path}: array {name!r} holds infinite values")
            if name not in cls.NAN_OK and np.isnan(a).any():
                raise InputError(f"{npz_path}: array {name!r} holds NaN")
    for group in cls.SAME:
        sizes = {}
        for ref in group:
            name, axis = ref.rsplit(".", 1)
            a = arrays.get(name)
            if a is not None and a.ndim > int(axis) and a.size:  # an empty array: that part is absent
                sizes[ref] = a.shape[int(axis)]
        if len(set(sizes.values())) > 1:
            raise InputError(f"{npz_path}: sizes do not agree: " + ", ".join(f"{r} {n}" for r, n in sizes.items()))


def _load_arrays(json_path: Path, declared: dict[str, Any], names: list[str]) -> dict[str, np.ndarray]:
    _, npz_path = artifact_paths(json_path)
    for name in names:
        if name not in declared:
            raise InputError(f"{json_path}: missing array {name!r}")
    from dlo import outputs

    source = outputs.readable(npz_path)
    try:
        with open(source, "rb") as f:
            magic = f.read(4)
    except FileNotFoundError:
        raise InputError(f"{npz_path}: no such file (the arrays of {json_path.name})") from None
    except OSError as e:
        raise InputError(f"{npz_path}: cannot read ({e.strerror})") from None
    if magic != b"PK\x03\x04":
        raise InputError(f"{npz_path}: not an NPZ file (corrupt or of another kind)")
    try:
        with np.load(source, allow_pickle=False) as npz:
            out = {}
            for name in names:
                if name not in npz.files:
                    raise InputError(f"{npz_path}: missing array {name!r}")
                out[name] = npz[name]
    except FileNotFoundError:
        raise InputError(f"{npz_path}: no such file (the arrays of {json_path.name})") from None
    except InputError:
        raise
    except Exception as e:  # zip, deflate, .npy header (numpy parses it as Python literals): corrupt, whatever raised
        raise InputError(f"{npz_path}: corrupt NPZ ({type(e).__name__}: {e})") from None
    for name, a in out.items():
        if _array_sha(a) != declared[name].get("sha256"):
            raise InputError(f"{npz_path}: array {name!r} does not match its JSON (file from another run?)")
    return out
