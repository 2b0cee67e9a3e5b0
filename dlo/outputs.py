"""Outputs: every file a command writes, checked before any work and replaced together.

A command's outputs (artifacts, truths, logs, overlays, reports) are one unit: after any failure
or kill either the whole previous state or the whole new one remains. Three parts:

* :func:`check_output` refuses an output path that cannot be written (no folder, a read-only
  one, a directory where a file goes, an empty or overlong name) with an ``InputError`` naming
  the path, *before* the command does any work: a mount must not simulate for minutes and then
  find that its folder is read-only.
* :class:`Transaction` stages every write of a command as a temporary file beside its target
  (``.NAME.dlo-TXID.tmp``, fully written and synced) and commits them together: it writes a
  journal naming every (temporary, target) pair into each folder involved, renames, and removes
  the journals. Commits to one folder are serialised by a lock on the folder.
* :func:`recover` completes or undoes a transaction a kill interrupted. A journal present in every
  folder it names means the commit point was passed: the remaining renames are done (roll
  forward). A journal missing from one of its folders means it was not: its temporaries are
  removed and no target was touched (roll back). Temporaries of a dead process that no journal
  names are removed. Every load and every commit recovers its folders first, so the next run on
  an output (or the next read of it) sees one whole state.

The command line opens one transaction around each command (``cli/main.py``); outside one
(a library call) :func:`write` stages and commits a single file the same way.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import re
import secrets
from pathlib import Path

from dlo.errors import InputError

_JOURNAL = re.compile(r"^\.dlo-commit-(?P<tx>[0-9]+-[0-9a-f]+)\.json$")
_TEMP = re.compile(r"^\..+\.dlo-(?P<tx>(?P<pid>[0-9]+)-[0-9a-f]+)\.tmp$")
_NAME_MAX = 255 - len(".dlo-0000000-00000000.tmp") - 6  # room for the temp's prefix and suffix
_SUFFIXES = {"artifact": (".json", ".npz"), "file": ("",), "folder": ()}

_active: list["Transaction"] = []
_declared: set[Path] = set()  # outputs of the running command (an input equal to one is refused)


def check_output(path: Path | str, kind: str = "file") -> Path:
    """``path`` as an output of ``kind`` ("artifact": PATH.json + PATH.npz; "file"; "folder"),
    or an InputError naming the path and why it cannot be written."""
    p = Path(path)
    text = str(path)
    if text.strip() == "":
        raise InputError("output path is empty")
    if kind != "folder" and (p.name in ("", ".", "..") or text.endswith(os.sep)):
        raise InputError(f"{text}: output is a folder, expected a file name")
    for part in p.parts[:-1]:
        if len(part.encode()) > 255:
            raise InputError(f"{text}: a folder name in the path is {len(part.encode())} bytes long (at most 255)")
    names = [p.name + s for s in _SUFFIXES[kind]] if kind != "folder" else []
    for name in names + ([p.name] if kind == "folder" else []):
        if len(name.encode()) > _NAME_MAX:
            raise InputError(f"{text}: output name is {len(name.encode())} bytes long (at most {_NAME_MAX})")
    if kind == "folder":
        if p.exists() and not p.is_dir():
            raise InputError(f"{p}: output folder is a file")
        _check_folder(p)
        return p
    if p.is_dir():
        raise InputError(f"{text}: output is a folder, expected a file name")
    base = p.with_suffix("") if kind == "artifact" and p.suffix in (".json", ".npz") else p
    for name in ([base.name + s for s in _SUFFIXES[kind]] if kind == "artifact" else [p.name]):
        target = base.with_name(name)
        if target.is_dir():
            raise InputError(f"{target}: output is a folder, expected a file")
    _check_folder(p.parent)
    return p


def _check_folder(folder: Path) -> None:
    """``folder`` exists and can be written, or can be made inside one that can."""
    f = folder if str(folder) else Path(".")
    probe = f
    while not probe.exists():
        if probe.is_symlink():
            raise InputError(f"{probe}: output folder is a broken link")
        probe = probe.parent
    if not probe.is_dir():
        raise InputError(f"{probe}: is a file, not a folder (output {f})")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise InputError(f"{probe}: output folder is not writable" + ("" if probe == f else f" (to make {f})"))


def declare(path: Path | str, kind: str) -> Path:
    """Check an output of the running command and remember it: reading it as an input is refused."""
    p = check_output(path, kind)
    if kind == "artifact":
        from dlo.artifacts import artifact_paths

        _declared.update(q.resolve() for q in artifact_paths(p))
    elif kind == "file":
        _declared.add(p.resolve())
    return p


def refuse_if_output(path: Path) -> None:
    """An input that is also an output of the same command would be overwritten by its own result."""
    if _declared and path.resolve() in _declared:
        raise InputError(f"{path}: is both an input and an output of this command")


class Transaction:
    """The staged writes of one command; :meth:`commit` replaces their targets together."""

    def __init__(self) -> None:
        self.tx = f"{os.getpid()}-{secrets.token_hex(4)}"
        self.staged: dict[Path, Path] = {}  # target -> its temporary
        self.made: list[Path] = []  # folders this transaction created (removed again on rollback)

    def stage(self, target: Path, payload: bytes) -> None:
        target = Path(target)
        self._make_folder(target.parent)
        old = self.staged.pop(target, None)
        if old is not None:
            old.unlink(missing_ok=True)
        tmp = target.with_name(f".{target.name}.dlo-{self.tx}.tmp")
        try:
            _write_synced(tmp, payload)
        except OSError as e:
            tmp.unlink(missing_ok=True)
            raise InputError(f"{target}: cannot write ({e.strerror or e})") from None
        self.staged[target] = tmp

    def _make_folder(self, folder: Path) -> None:
        missing = []
        f = folder
        while not f.exists():
            missing.append(f)
            f = f.parent
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise InputError(f"{folder}: cannot make the output folder ({e.strerror or e})") from None
        self.made.extend(reversed(missing))

    def journal(self) -> tuple[list[Path], list[list[str]], bytes]:
        """The folders involved, the (temporary, target) pairs, and the journal naming them."""
        folders = sorted({t.parent.resolve() for t in self.staged})
        pairs = [[str(tmp.resolve()), str(t.resolve())] for t, tmp in self.staged.items()]
        return folders, pairs, json.dumps({"tx": self.tx, "folders": [str(f) for f in folders],
                                           "pairs": pairs}).encode()

    def commit(self) -> None:
        if not self.staged:
            return
        folders, pairs, journal = self.journal()
        name = f".dlo-commit-{self.tx}.json"
        with _locked(folders):
            for f in folders:
                _recover_locked(f)
            try:
                for f in folders:
                    part = f / f".{name}.dlo-{self.tx}.tmp"  # a journal is whole or absent
                    _write_synced(part, journal)
                    os.replace(part, f / name)
            except OSError as e:
                # before the commit point nothing was replaced: this transaction's files go
                for f in folders:
                    (f / f".{name}.dlo-{self.tx}.tmp").unlink(missing_ok=True)
                self._remove_journals(folders)
                self.rollback()
                raise InputError(f"{folders[0]}: cannot write ({e.strerror or e})") from None
            # the commit point: every folder has the journal; from here on recovery rolls forward
            try:
                for tmp, target in pairs:
                    os.replace(tmp, target)
            except OSError as e:
                raise InputError(f"{target}: cannot replace ({e.strerror or e}); "
                                 "the next run on this folder completes the write") from None
            _sync_folders(folders)
            self._remove_journals(folders)
        self.staged.clear()
        self.made.clear()

    def _remove_journals(self, folders) -> None:
        for f in folders:
            (f / f".dlo-commit-{self.tx}.json").unlink(missing_ok=True)

    def rollback(self) -> None:
        for tmp in self.staged.values():
            tmp.unlink(missing_ok=True)
        self.staged.clear()
        for f in reversed(self.made):
            with contextlib.suppress(OSError):
                f.rmdir()  # only if still empty
        self.made.clear()


@contextlib.contextmanager
def transaction():
    """Stage every write inside; commit them together on success, remove them on any failure."""
    tx = Transaction()
    _active.append(tx)
    try:
        yield tx
    except SystemExit as e:
        if e.code in (0, None):
            tx.commit()
        else:
            tx.rollback()
        raise
    except BaseException:
        tx.rollback()
        raise
    else:
        tx.commit()
    finally:
        _active.remove(tx)
        if not _active:
            _declared.clear()


def active() -> Transaction | None:
    return _active[-1] if _active else None


def write(target: Path | str, payload: bytes) -> None:
    """Write ``target``: staged in the running transaction, or replaced at once outside one."""
    tx = active()
    if tx is not None:
        tx.stage(Path(target), payload)
        return
    with transaction() as tx:
        tx.stage(Path(target), payload)


def readable(path: Path) -> Path:
    """Where the content of input ``path`` is now: its staged temporary inside a transaction that
    wrote it, else the file itself (after recovering its folder from an interrupted commit). An
    input that is an output of the running command and not yet written by it is refused."""
    for tx in reversed(_active):
        if Path(path) in tx.staged:
            return tx.staged[Path(path)]
    refuse_if_output(Path(path))
    recover(Path(path).parent)
    return Path(path)


def recover(folder: Path) -> None:
    """Finish or undo interrupted commits in ``folder`` and remove dead processes' temporaries.
    A folder that cannot be written is left as it is (nothing could be finished there)."""
    folder = Path(folder) if str(folder) else Path(".")
    try:
        names = os.listdir(folder)
    except OSError:
        return
    if not any(_JOURNAL.match(n) or _TEMP.match(n) for n in names):
        return
    if not os.access(folder, os.W_OK):
        return
    with _locked([folder.resolve()]):
        _recover_locked(folder.resolve())


def _recover_locked(folder: Path) -> None:
    try:
        names = os.listdir(folder)
    except OSError:
        return
    named: set[str] = set()
    for n in names:
        m = _JOURNAL.match(n)
        if not m:
            continue
        try:
            doc = json.loads((folder / n).read_bytes())
            folders = [Path(f) for f in doc["folders"]]
            pairs = doc["pairs"]
        except (OSError, ValueError, KeyError, TypeError):
            continue  # never delete what cannot be read
        committed = all((f / n).exists() for f in folders)
        for tmp, target in pairs:
            named.add(Path(tmp).name)
            if Path(tmp).exists():
                if committed:
                    os.replace(tmp, target)
                else:
                    Path(tmp).unlink(missing_ok=True)
        for f in folders:
            (f / n).unlink(missing_ok=True)
    for n in names:
        m = _TEMP.match(n)
        if m and n not in named and not _alive(int(m["pid"])):
            (folder / n).unlink(missing_ok=True)


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


@contextlib.contextmanager
def _locked(folders):
    """An exclusive lock on each folder (in sorted order, so that two committers cannot deadlock)."""
    fds = []
    try:
        for f in sorted(folders):
            fd = os.open(f, os.O_RDONLY | os.O_DIRECTORY)
            fds.append(fd)
            fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        for fd in reversed(fds):
            with contextlib.suppress(OSError):
                fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)


def _write_synced(path: Path, payload: bytes) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)  # the umask applies
    try:
        view = memoryview(payload)
        while view:
            n = os.write(fd, view)
            view = view[n:]
        os.fsync(fd)
    except BaseException:
        os.close(fd)
        with contextlib.suppress(OSError):
            os.unlink(path)
        raise
    os.close(fd)


def _sync_folders(folders) -> None:
    for f in folders:
        with contextlib.suppress(OSError):
            fd = os.open(f, os.O_RDONLY | os.O_DIRECTORY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)

