"""Writing output files safely: atomic files, a lock per folder, a manifest of what mmctrl wrote.

* Every file is written under a temporary name in its own folder (``.NAME.tmp-PID-XXXX``
  plus the file's suffix) and renamed into place with :func:`os.replace`, so a file under
  its final name is always complete: a killed process leaves at most a hidden temporary
  file, which the next command writing into that folder removes.
* A folder an ``mmctrl run``, ``compare``, ``sweep`` or ``tune`` writes into is locked for
  the whole command (``fcntl.flock`` on ``FOLDER/.lock``; the OS drops it when the process
  dies): a second command on the same folder is refused.
* ``FOLDER/.mmctrl-manifest.json`` lists the files mmctrl wrote in the folder. A file that
  exists and is not listed there (the user's own file) or that is an input of the command
  is never overwritten unless ``force``. When a run writes a folder, the files of the
  previous run it will not rewrite (its report, replay, figures, other controllers' logs)
  are removed, and the previous report, replay, figures and metrics are removed before the
  first new file is written, so no report or replay is ever older than the metrics beside it.

Manifest updates outside a locked folder (a replay written elsewhere) are atomic but not
serialised: two commands racing on one such folder may drop an entry, which only makes a
later command ask for ``--force``.

Links and special files (docs/trust.md): the output folder itself may be a symbolic link
(the user named it), but nothing inside it that mmctrl would write, open, lock or delete
may be one, nor any folder between it and the file (``figures``, ``heldout-tuned``): such a
path is refused, ``--force`` or not (:func:`check_inside`); the lock is opened with
``O_NOFOLLOW``. A rename never writes through a link anyway, and a file replaced is the link,
not its target. Every file mmctrl reads (a manifest, a spec, a user's input) is opened
without blocking and read only if it is a regular file (:func:`read_regular`): a FIFO,
socket or device is refused in one line, never waited on.

Every JSON file is strict JSON (:func:`json_text`): a non-finite number is written as
``null``.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import secrets
import stat
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

from .errors import OutputError

__all__ = [
    "MANIFEST",
    "OutputFolder",
    "atomic_path",
    "atomic_write_bytes",
    "atomic_write_text",
    "check_folder",
    "check_inside",
    "check_target",
    "folder_lock",
    "input_files",
    "json_text",
    "read_regular",
    "record_written",
]

MANIFEST = ".mmctrl-manifest.json"
LOCK = ".lock"
_TMP_MARK = ".tmp-"


def _temporary(path: Path) -> Path:
    suffix = "".join(path.suffixes[-1:])
    return path.with_name(f".{path.name}{_TMP_MARK}{os.getpid()}-{secrets.token_hex(4)}{suffix}")


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """A temporary path beside ``path`` (same suffix) to write to; renamed onto ``path``.

    The rename happens only if the block ends without an exception; otherwise the
    temporary file is removed and ``path`` is left as it was.
    """
    final = Path(path)
    tmp = _temporary(final)
    try:
        yield tmp
        if not tmp.exists():
            raise OutputError(f"{final}: nothing was written")
        os.replace(tmp, final)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file and a rename."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def atomic_write_text(path: str | os.PathLike[str], text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` through a temporary file and a rename.

    ``encoding``: of the file (default UTF-8).
    """
    return atomic_write_bytes(path, text.encode(encoding))


def _finite(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


def json_text(data: Any, indent: int | None = 2) -> str:
    """``data`` as strict JSON text (RFC 8259: no ``NaN`` or ``Infinity``), a non-finite
    number written as ``null``; with ``indent`` (None: one line) and a final newline.

    ``data``: plain dicts, lists, strings, numbers, booleans and None.
    """
    return json.dumps(_finite(data), indent=indent, allow_nan=False) + "\n"


# ------------------------------------------------------------------ reading safely

_KINDS = (
    (stat.S_ISDIR, "a folder"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISSOCK, "a socket"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
)


def _kind(mode: int) -> str:
    return next((what for test, what in _KINDS if test(mode)), "not a regular file")


def read_regular(
    path: str | os.PathLike[str], *, what: str = "", follow: bool = True, max_bytes: int = 0
) -> bytes | None:
    """The bytes of ``path`` if it is a regular file; None if it does not exist.

    The file is opened without blocking (``O_NONBLOCK``: a FIFO with no writer does not
    wait) and checked with ``fstat`` before a byte is read: a folder, FIFO, socket or
    device raises OutputError in one line, and so does a symbolic link unless ``follow``
    (``O_NOFOLLOW``: the files mmctrl keeps in an output folder). ``what``: the words
    before the path in the message (``--gains``); ``max_bytes``: refuse a larger file
    (0: no limit).
    """
    where = f"{what} {os.fspath(path)}".strip()
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    if not follow:
        flags |= getattr(os, "O_NOFOLLOW", 0)
    try:
        fd = os.open(path, flags)
    except FileNotFoundError:
        if not follow and os.path.islink(path):  # a dangling link
            raise _link_error(Path(path)) from None
        return None
    except OSError as exc:
        if not follow and os.path.islink(path):
            raise _link_error(Path(path)) from None
        raise OutputError(f"{where}: cannot open it ({exc.strerror or exc})") from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise OutputError(
                f"{where}: is {_kind(info.st_mode)}, not a regular file; refusing to read it"
            )
        if max_bytes and info.st_size > max_bytes:
            raise OutputError(f"{where}: is {info.st_size} bytes, over the {max_bytes} limit")
        os.set_blocking(fd, True)
        with os.fdopen(fd, "rb", closefd=False) as handle:
            data = handle.read(max_bytes + 1) if max_bytes else handle.read()
    except OSError as exc:
        raise OutputError(f"{where}: cannot read it ({exc.strerror or exc})") from None
    finally:
        os.close(fd)
    if max_bytes and len(data) > max_bytes:
        raise OutputError(f"{where}: is over the {max_bytes}-byte limit")
    return data


def _link_error(path: Path) -> OutputError:
    return OutputError(
        f"{path}: is a symbolic link; mmctrl does not write, read or remove through links "
        "inside an output folder (remove it, or choose another --out)"
    )


def check_inside(folder: str | os.PathLike[str], rel: str | os.PathLike[str]) -> Path:
    """``folder / rel`` once no part of ``rel`` is a symbolic link or a special file.

    ``folder`` itself may be a link (the user named it); each folder between it and the
    last part must be a real folder, and the last part, if it exists, a regular file or a
    real folder. Raises OutputError naming the first offending path.

    ``folder``: the output folder; ``rel``: a path inside it.
    """
    base = Path(folder)
    parts = Path(rel).parts
    path = base
    for i, part in enumerate(parts):
        path = path / part
        try:
            info = path.lstat()
        except FileNotFoundError:
            break  # nothing there yet (nor below it)
        except OSError as exc:
            raise OutputError(f"{path}: cannot inspect it ({exc.strerror or exc})") from None
        if stat.S_ISLNK(info.st_mode):
            raise _link_error(path)
        last = i == len(parts) - 1
        if not stat.S_ISDIR(info.st_mode) and (not last or not stat.S_ISREG(info.st_mode)):
            wanted = "a regular file or folder" if last else "a folder"
            raise OutputError(
                f"{path}: is {_kind(info.st_mode)}, where mmctrl expects {wanted}; "
                "refusing to use it (remove it, or choose another --out)"
            )
    return base.joinpath(*parts)


# ------------------------------------------------------------------ manifest


def _read_manifest(folder: Path) -> set[str]:
    raw = read_regular(check_inside(folder, MANIFEST), follow=False)
    if raw is None:
        return set()
    try:
        files = json.loads(raw.decode("utf-8"))["files"]
        return {str(f) for f in files} if isinstance(files, list) else set()
    except (ValueError, KeyError, TypeError):
        return set()


def _write_manifest(folder: Path, files: Iterable[str]) -> None:
    data = {"written_by": "mmctrl", "files": sorted(set(files))}
    atomic_write_text(folder / MANIFEST, json_text(data, indent=1))


def _rel(folder: Path, path: Path) -> str | None:
    """``path`` relative to ``folder`` (posix), or None if it is outside it; compared as
    written (absolute, ``..`` folded), not through links, so a link inside ``folder`` that
    points elsewhere is still inside it (and refused by :func:`check_inside`)."""
    try:
        rel = Path(os.path.abspath(path)).relative_to(os.path.abspath(folder)).as_posix()
    except ValueError:
        return None
    return None if rel == "." else rel


def _same_file(a: Path, b: Path) -> bool:
    try:
        return a.resolve() == b.resolve() or (a.exists() and b.exists() and a.samefile(b))
    except OSError:
        return False


def check_target(
    path: str | os.PathLike[str],
    *,
    inputs: Iterable[str | os.PathLike[str]] = (),
    force: bool = False,
    known: Iterable[str] | None = None,
    key: str | None = None,
) -> None:
    """Refuse to overwrite an input of the command, or a file mmctrl did not write.

    ``known`` is a manifest that lists the file as ``key`` (default: the manifest of the
    file's own folder, listing it by name).

    ``path``: the file to write; ``inputs``: the files the command reads; ``force``: allow
    both.
    """
    target = Path(path)
    if target.is_symlink():  # never replaced, --force or not: the link is the user's
        raise OutputError(
            f"{target}: is a symbolic link; mmctrl does not write through or replace links "
            "(give the real path, or remove the link)"
        )
    check_inside(target.parent, target.name)  # a FIFO, socket or device: refused
    if force:
        return
    for item in inputs:
        if _same_file(target, Path(item)):
            raise OutputError(
                f"{target}: is an input of this command; refusing to overwrite it "
                "(choose another output, or pass --force)"
            )
    if not target.exists() and not target.is_symlink():
        return
    if target.is_dir():
        raise OutputError(f"{target}: is a folder; expected a file to write")
    listed = _read_manifest(target.parent) if known is None else set(known)
    if (key or target.name) not in listed:
        raise OutputError(
            f"{target}: exists and is not listed as written by mmctrl (in {MANIFEST} beside it); "
            "refusing to overwrite it "
            "(remove it, choose another output, or pass --force)"
        )


def check_folder(
    folder: str | os.PathLike[str],
    names: Iterable[str],
    *,
    force: bool = False,
    inputs: Iterable[str | os.PathLike[str]] = (),
) -> None:
    """Refuse now what a later step will refuse in ``folder`` (a held-out sweep's, a fair
    study case's): a link or special file on the way to one of ``names``, or one that exists
    and ``folder``'s own manifest does not list (unless ``force``), or an input. Creates
    nothing; the step itself checks again under its lock.

    ``folder``: the folder (need not exist); ``names``: the files the step writes there
    (relative); ``force``, ``inputs``: as :func:`check_target`.
    """
    base = Path(folder)
    listed = _read_manifest(base) if base.is_dir() else set()
    for name in names:
        target = check_inside(base, name)
        check_target(target, inputs=inputs, force=force, known=listed, key=name)


def input_files(*paths: str | os.PathLike[str]) -> list[Path]:
    """Those of ``paths`` that are files (a command's inputs, never overwritten without
    ``--force``); a built-in name that is no file is left out.

    ``paths``: the inputs a command names (a scenario's source, a URDF).
    """
    return [Path(p) for p in paths if Path(p).is_file()]


def record_written(paths: Iterable[str | os.PathLike[str]]) -> None:
    """Add files to the manifests of their folders (for files written outside a locked folder).

    ``paths``: the files written.
    """
    by_folder: dict[Path, set[str]] = {}
    for p in paths:
        path = Path(p)
        by_folder.setdefault(path.parent, set()).add(path.name)
    for folder, names in by_folder.items():
        _write_manifest(folder, _read_manifest(folder) | names)


# ------------------------------------------------------------------ lock


@contextlib.contextmanager
def folder_lock(folder: Path) -> Iterator[None]:
    """Hold ``folder/.lock`` (advisory, dropped by the OS if the process dies); refuse if held."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{folder}: cannot create the folder ({exc.strerror})") from None
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not on POSIX
        yield
        return
    lock = check_inside(folder, LOCK)
    flags = os.O_RDWR | os.O_CREAT | os.O_NONBLOCK | os.O_CLOEXEC | getattr(os, "O_NOFOLLOW", 0)
    try:
        fd = os.open(lock, flags, 0o644)  # never truncated: a lock file holds nothing
    except OSError as exc:
        if lock.is_symlink():
            raise _link_error(lock) from None
        raise OutputError(f"{folder}: cannot create its lock file ({exc.strerror})") from None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise OutputError(f"{lock}: is {_kind(os.fstat(fd).st_mode)}, not a lock file")
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise OutputError(
                f"{folder}: another mmctrl command (run, compare, sweep or tune) is writing "
                "to this folder; wait for it or choose another --out"
            ) from None
        yield
    finally:
        os.close(fd)


# ------------------------------------------------------------------ a run's folder


class OutputFolder:
    """The ``--out`` folder of one command (run, compare, sweep, tune, the fair study),
    locked while it is open.

    Use::

        with OutputFolder(out, force=..., inputs=...) as folder:
            folder.plan(["metrics.json", ...])      # refuses before anything is computed
            folder.claim()                          # (a resumable command: list them now)
            ...                                    # simulate
            folder.begin()                          # removes the previous summaries
            ... write files, folder.wrote(path) ...
            folder.finish()                         # removes the rest of the previous run

    Files of the previous run are removed only if the manifest lists them (mmctrl wrote them).
    """

    #: files of a previous run removed before the first new file is written: a report,
    #: a replay or a figure must never sit beside metrics it was not made from
    DERIVED_SUFFIXES = (".md", ".html", ".png", ".json")

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        force: bool = False,
        inputs: Iterable[str | os.PathLike[str]] = (),
    ) -> None:
        self.path = Path(path)
        self.force = force
        self.inputs = [Path(p) for p in inputs]
        self.previous: set[str] = set()
        self.planned: set[str] = set()
        self.written: set[str] = set()
        self._stack: contextlib.ExitStack | None = None

    def __enter__(self) -> OutputFolder:
        stack = contextlib.ExitStack()
        stack.enter_context(folder_lock(self.path))
        self._stack = stack
        self.previous = _read_manifest(self.path)
        self._remove_temporaries()
        return self

    def __exit__(self, *exc: Any) -> None:
        if self._stack is not None:
            self._stack.close()
            self._stack = None

    def _remove_temporaries(self) -> None:
        for tmp in self.path.glob(f".*{_TMP_MARK}*"):
            with contextlib.suppress(OSError):
                if tmp.is_file():
                    tmp.unlink()

    def name(self, path: str | os.PathLike[str]) -> str | None:
        """The manifest name of ``path`` (relative to the working folder) if it is inside."""
        return _rel(self.path, Path(path))

    def plan(self, names: Iterable[str]) -> None:
        """Check the files the run will write in the folder (names relative to it)."""
        for name in names:
            self.plan_file(self.path / name)

    def plan_file(self, path: str | os.PathLike[str]) -> None:
        """Check a file the run will write (anywhere; a file outside the folder is checked
        against the manifest of its own folder)."""
        target = Path(path)
        rel = self.name(target)
        if rel is not None:
            check_inside(self.path, rel)  # no link or special file on the way
        if rel is not None and rel in self.planned:
            raise OutputError(f"{target}: this command writes that file already; choose another")
        known = self.previous if rel is not None else None
        check_target(target, inputs=self.inputs, force=self.force, known=known, key=rel)
        if rel is not None:
            self.planned.add(rel)

    def subfolder(self, rel: str) -> Path:
        """The folder ``rel`` inside this one (another command's ``--out``: a held-out
        sweep, a case of the fair study), refused if it or a folder above it is a link."""
        return check_inside(self.path, rel)

    def claim(self) -> None:
        """List the planned files in the manifest before any is created (a command killed
        before :meth:`finish` leaves them listed as mmctrl's: the same command resumes)."""
        _write_manifest(self.path, self.previous | self.planned)

    def begin(self, keep: Iterable[str] = ()) -> None:
        """Before the first new file: list the planned files, remove the previous summaries
        (but ``keep``: the state a resumable command keeps, ``tune.json``, ``sweep.json``)."""
        self.claim()
        kept = set(keep)
        # what is made from the metrics first, the metrics (.json) last: killed in between,
        # the folder holds old metrics without their reports, never a report without them
        for rel in sorted(self.previous, key=lambda r: (r.endswith(".json"), r)):
            if rel.endswith(self.DERIVED_SUFFIXES) and rel not in kept:
                self._remove(rel)

    def wrote(self, path: str | os.PathLike[str]) -> None:
        rel = self.name(path)
        if rel is not None:
            self.written.add(rel)

    def finish(self) -> None:
        """Remove the previous run's files this run did not rewrite; list what it wrote."""
        for rel in sorted(self.previous - self.written):
            self._remove(rel)
        _write_manifest(self.path, self.written)

    def _remove(self, rel: str) -> None:
        if rel in (MANIFEST, LOCK):
            return
        try:  # through no link: a file is removed only where the manifest says it is
            path = check_inside(self.path, rel)
        except OutputError:
            return
        if not path.is_file():
            return
        with contextlib.suppress(OSError):
            path.unlink()
