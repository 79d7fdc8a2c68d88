"""Kernel families: plain-Python loops compiled together by numba, or run by CPython.

A *family* is a set of modules of plain-Python functions on flat buffers (the plant's
:mod:`mmctrl.kernels.plant`, the controllers' :mod:`mmctrl.kernels.ticks`, and the
shared :mod:`mmctrl.kernels.sparse` they call). The same functions run on three paths:

* ``"compiled"``: :meth:`Family.compiled` compiles every function of every module of the
  family with numba (``njit``, ``cache=True``, ``error_model="numpy"``, no ``fastmath``:
  LLVM neither reassociates nor contracts ``a * b + c``), each copy calling the compiled
  copies of the others, while the modules themselves stay plain Python; the functions a
  module names in its ``INLINE`` tuple are inlined by numba into their callers
  (``inline="always"``: the same operations, without the reference counting of the
  arrays handed over at each call, which costs the plant's RK4 step about 0.1 us);
* ``"interpreted"``: :meth:`Family.interpreted` runs the same functions by CPython, on
  Python lists copied from and back to the same buffers (:func:`interpreted`): the same
  IEEE-754 operations in the same order, bit for bit the compiled results;
* ``"numpy"``: not a kernel at all: the readable numpy formulas of each object (the
  specification the two others are tested against).

:func:`resolve_path` turns a requested path into one that runs, or raises
:class:`PathUnavailable`; :func:`default_path` is ``"compiled"`` when numba imports and
``"interpreted"`` otherwise or when ``MMCTRL_PURE_PYTHON=1`` is set. This module imports
numba only inside :meth:`Family.compiled` and :func:`numba_available`. :func:`direct`
gives a compiled kernel's entry point for fixed argument types (no dispatcher per call),
for the hot calls whose arguments are a run's own buffers.

The on-disk cache: numba checks a cached kernel against its own source file only (a
content hash; numba's documentation: "cache invalidation fails to recognize changes in
functions defined in a different file"), while a tick inlines the sparse kernels and reads
its slot numbers from :mod:`.ticks.common` and :mod:`.layout` as constants. So every kernel
is cached in a folder named by a hash of all of ``mmctrl/kernels/`` (and of its own file
when that lies outside, :func:`cache_folder`): an edit to any kernel source (a ``git
pull``, a branch) gives every kernel a fresh cache, never a stale one. The folder lies
under ``NUMBA_CACHE_DIR`` when it is set, else in ``mmctrl/kernels/__pycache__``.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import inspect
import os
import types
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path as FilePath
from typing import Any, Literal

import numpy as np

from ..errors import MmctrlError

__all__ = [
    "PATHS",
    "CACHE_GRACE_S",
    "KEPT_CACHES",
    "PURE_PYTHON_ENV",
    "Family",
    "Path",
    "PathUnavailable",
    "cache_folder",
    "default_path",
    "direct",
    "interpreted",
    "numba_available",
    "prune_caches",
    "pure_python_forced",
    "resolve_path",
    "source_stamp",
]

#: the paths of a plant or a controller (see the module docstring)
Path = Literal["compiled", "interpreted", "numpy"]
PATHS: tuple[str, ...] = ("compiled", "interpreted", "numpy")

#: set to ``1`` to make ``"interpreted"`` the default path (``"compiled"`` stays available)
PURE_PYTHON_ENV = "MMCTRL_PURE_PYTHON"


class PathUnavailable(MmctrlError, RuntimeError):
    """A path was asked for that cannot run here (``"compiled"`` without numba)."""


def pure_python_forced() -> bool:
    """True when ``MMCTRL_PURE_PYTHON`` is set to anything but ``""``, ``0``, ``false``, ``no``."""
    value = os.environ.get(PURE_PYTHON_ENV, "").strip().lower()
    return value not in ("", "0", "false", "no", "off")


_NUMBA: list[bool] = []  # memo of numba_available()


def numba_available() -> bool:
    """Whether numba imports (it may be absent, or broken, e.g. too new a numpy for it)."""
    if not _NUMBA:
        try:
            import numba  # noqa: F401
        except ImportError:
            _NUMBA.append(False)
        else:
            _NUMBA.append(True)
    return _NUMBA[0]


def default_path() -> str:
    """``"compiled"`` when numba imports, else ``"interpreted"``; ``"interpreted"`` also
    when ``MMCTRL_PURE_PYTHON=1`` is set."""
    if pure_python_forced() or not numba_available():
        return "interpreted"
    return "compiled"


def resolve_path(path: str | None, what: str = "kernels") -> str:
    """``path`` checked (``None``: :func:`default_path`); :class:`PathUnavailable` when
    ``"compiled"`` is asked for and numba does not import, ValueError for an unknown name.
    ``what`` names the caller in the error messages."""
    if path is None:
        return default_path()
    if path not in PATHS:
        raise PathUnavailable(f"{what}: unknown path {path!r}; paths: {', '.join(PATHS)}")
    if path == "compiled" and not numba_available():
        raise PathUnavailable(
            f"{what}: the compiled path needs numba, which does not import here; "
            "install numba or ask for path='interpreted'"
        )
    return path


def interpreted(fn: Callable[..., Any], written: Sequence[str]) -> Callable[..., Any]:
    """``fn`` (a kernel) wrapped to run on Python lists, for CPython.

    Each call hands every 1-D array argument to ``fn`` as a Python list (element access
    and arithmetic on Python floats are several times faster than on numpy scalars, and
    give the same IEEE-754 results), leaves other arguments (2-D arrays: Pinocchio's
    matrices, logs) as they are, and copies the lists of the 1-D arguments named in
    ``written`` back into their arrays, in the order of ``written`` (a buffer first, then
    an output that may be a view into it).
    """
    params = list(inspect.signature(fn).parameters)
    indices = tuple(params.index(name) for name in written if name in params)

    def call(*args: Any) -> Any:
        plain = [a.tolist() if isinstance(a, np.ndarray) and a.ndim == 1 else a for a in args]
        result = fn(*plain)
        for i in indices:
            target = args[i]
            if isinstance(target, np.ndarray) and target.ndim == 1:
                target[:] = plain[i]
        return result

    call.__name__ = call.__qualname__ = fn.__name__
    call.__doc__ = fn.__doc__
    return call


class Family:
    """Modules of kernels that call one another, and the entry points callers use.

    ``modules``: every module whose functions the family compiles (helpers included:
    all functions defined in them); ``entries``: the names callers use, looked up in
    ``modules`` in order; ``written``: the 1-D arguments an entry point writes (copied
    back on the interpreted path).
    """

    def __init__(
        self,
        modules: Sequence[types.ModuleType],
        entries: Sequence[str],
        written: Sequence[str],
    ) -> None:
        self.modules = tuple(modules)
        self.entries = tuple(entries)
        self.written = tuple(written)
        self._compiled: types.SimpleNamespace | None = None
        self._interpreted: types.SimpleNamespace | None = None

    def _functions(self) -> list[tuple[types.ModuleType, types.FunctionType]]:
        return [
            (module, fn)
            for module in self.modules
            for fn in vars(module).values()
            if isinstance(fn, types.FunctionType) and fn.__module__ == module.__name__
        ]

    def _entry(self, name: str, table: dict[str, Any]) -> Any:
        for module in self.modules:
            fn = vars(module).get(name)
            if fn is not None:
                return table[f"{module.__name__}.{name}"]
        raise KeyError(name)  # pragma: no cover (entries are checked by the tests)

    def compiled(self) -> types.SimpleNamespace:
        """The entry points compiled by numba (lazily at their first call), memoised.

        Every function is copied with a private copy of its module's globals in which each
        compiled function (wherever it is imported) is bound to its compiled copy. A module
        is compiled once per process whatever families it is in (:func:`_compile_modules`),
        so a shared module (:mod:`.sparse`) has one dispatcher and one on-disk cache.
        """
        if self._compiled is None:
            by_name = _compile_modules(self.modules)
            self._compiled = types.SimpleNamespace(
                **{name: self._entry(name, by_name) for name in self.entries}
            )
        return self._compiled

    def interpreted(self) -> types.SimpleNamespace:
        """The entry points run by CPython (:func:`interpreted`), memoised."""
        if self._interpreted is None:
            table = {
                f"{m.__name__}.{fn.__name__}": interpreted(fn, self.written)
                for m, fn in self._functions()
            }
            self._interpreted = types.SimpleNamespace(
                **{name: self._entry(name, table) for name in self.entries}
            )
        return self._interpreted

    def kernels(self, path: str) -> types.SimpleNamespace:
        """The entry points of ``path`` (``"compiled"`` or ``"interpreted"``)."""
        return self.compiled() if path == "compiled" else self.interpreted()


def direct(kernel: Any, *args: Any) -> Any:
    """``kernel`` to be called with arguments of the types of ``args`` on every call: a
    numba kernel's compiled entry point for exactly these types (compiled now if need
    be), which skips the dispatcher's type resolution (about 0.1 us per call of five
    arrays); a plain function (the interpreted path) is returned as is.

    The entry point does not check its arguments: an array of another dtype or layout is
    read as if it had these, so hand it only buffers whose types are fixed (a run's own
    buffers, Pinocchio's results). If numba's internals moved, the dispatcher is returned.
    """
    overloads = getattr(kernel, "overloads", None)
    if overloads is None:
        return kernel
    try:
        signature = tuple(kernel.typeof_pyval(a) for a in args)
        if signature not in overloads:
            kernel.compile(signature)
        return overloads[signature].entry_point
    except Exception:  # an internal of numba moved: the dispatcher still works
        return kernel


#: the folder of the kernels' sources (all of it is hashed into the cache folder's name)
KERNEL_FOLDER = FilePath(__file__).resolve().parent


def source_stamp(files: Sequence[str | os.PathLike[str]]) -> str:
    """A hash of the names (relative to :data:`KERNEL_FOLDER` when inside it) and contents
    of ``files``, in sorted order: 16 hex digits.

    ``files``: the source files."""
    digest = hashlib.sha256()
    for path in sorted(FilePath(f).resolve() for f in files):
        name = path.relative_to(KERNEL_FOLDER) if path.is_relative_to(KERNEL_FOLDER) else path
        digest.update(f"{name}\0".encode())
        digest.update(path.read_bytes())
        digest.update(b"\0")
    return digest.hexdigest()[:16]


@functools.cache
def _kernel_sources() -> tuple[FilePath, ...]:
    return tuple(sorted(KERNEL_FOLDER.rglob("*.py")))


def cache_folder(module: types.ModuleType) -> FilePath:
    """The folder numba caches ``module``'s compiled kernels in: ``mmctrl-<stamp>`` under
    ``NUMBA_CACHE_DIR`` (numba's setting) if set, else under ``mmctrl/kernels/__pycache__``;
    the stamp (:func:`source_stamp`) covers every source of ``mmctrl/kernels/`` and
    ``module``'s own file.

    ``module``: a module of kernels."""
    config = _numba_config()
    own = FilePath(inspect.getfile(module)).resolve()
    stamp = source_stamp(sorted({*_kernel_sources(), own}))
    base = FilePath(config.CACHE_DIR) if config.CACHE_DIR else KERNEL_FOLDER / "__pycache__"
    return base / f"mmctrl-{stamp}"


#: :func:`prune_caches` keeps this many cache folders of earlier sources besides the
#: current one (a branch switched back to, a checkout one pull behind)
KEPT_CACHES = 2
#: ... and any folder written in the last this many seconds (a process of older sources
#: that may still be saving kernels into it)
CACHE_GRACE_S = 24 * 3600.0


def prune_caches(
    keep: int = KEPT_CACHES,
    grace_s: float = CACHE_GRACE_S,
    now: float | None = None,
    base: FilePath | None = None,
) -> list[FilePath]:
    """Remove the kernel caches of earlier sources from ``mmctrl/kernels/__pycache__``:
    every ``mmctrl-<stamp>`` folder there but the current sources' one, the ``keep`` most
    recently written others, and those written in the last ``grace_s`` seconds (a long
    run of older sources may still write into its folder). Each edit of the kernels'
    sources starts a new folder (:func:`cache_folder`), about 4 MB once compiled; nothing
    else removes the old ones. A ``NUMBA_CACHE_DIR`` of the user's is never touched (it may
    be shared). Returns the folders removed; one that cannot be removed is left.

    ``now``: the time to age the folders against (``time.time()`` by default); ``base``:
    the folder to prune (``mmctrl/kernels/__pycache__`` by default)."""
    import shutil
    import time

    base = KERNEL_FOLDER / "__pycache__" if base is None else FilePath(base)
    current = base / f"mmctrl-{source_stamp(_kernel_sources())}"
    now = time.time() if now is None else now
    others = []
    for folder in base.glob("mmctrl-*"):
        if folder != current and folder.is_dir() and not folder.is_symlink():
            with contextlib.suppress(OSError):
                others.append((folder.stat().st_mtime, folder))
    others.sort(reverse=True)
    removed = []
    for mtime, folder in others[max(keep, 0) :]:
        if now - mtime < grace_s:
            continue
        try:
            shutil.rmtree(folder)
        except OSError:
            continue
        removed.append(folder)
    return removed


def _numba_config() -> Any:
    """numba's settings (``numba.core.config``, attributes read from the environment)."""
    from numba.core import config

    return config


@contextlib.contextmanager
def _caching_in(folder: FilePath) -> Iterator[None]:
    """numba's cache folder setting (``NUMBA_CACHE_DIR``) is ``folder`` meanwhile: the
    dispatchers made meanwhile keep it (numba reads it when a dispatcher is made)."""
    config = _numba_config()
    saved = config.CACHE_DIR
    config.CACHE_DIR = str(folder)
    try:
        yield
    finally:
        config.CACHE_DIR = saved


_SPACES: dict[str, dict[str, Any]] = {}  # module name -> the compiled copies' globals
_CLONES: dict[int, Any] = {}  # id of a plain function -> its compiled copy
_BY_NAME: dict[str, Any] = {}  # "module.function" -> its compiled copy
_KEEP: list[Any] = []  # the plain functions whose ids key _CLONES (kept alive)


def _compile_modules(modules: Sequence[types.ModuleType]) -> dict[str, Any]:
    """Compiled copies (numba dispatchers) of every function of ``modules``, by
    ``"module.function"``; modules compiled before are reused."""
    for module in modules:
        if module.__name__ in _SPACES:
            continue
        space = _SPACES[module.__name__] = dict(vars(module))
        with _caching_in(cache_folder(module)):
            _compile_module(module, space)
    for space in _SPACES.values():  # every reference to a compiled function: its copy
        for key, value in list(space.items()):
            if isinstance(value, types.FunctionType) and id(value) in _CLONES:
                space[key] = _CLONES[id(value)]
    return _BY_NAME


def _compile_module(module: types.ModuleType, space: dict[str, Any]) -> None:
    """numba dispatchers (compiling lazily) of the functions of ``module``, in
    :data:`_CLONES` and :data:`_BY_NAME`, each with ``space`` for its globals."""
    from numba import njit

    for fn in list(vars(module).values()):
        if not (isinstance(fn, types.FunctionType) and fn.__module__ == module.__name__):
            continue
        clone = types.FunctionType(fn.__code__, space, fn.__name__, fn.__defaults__)
        clone.__qualname__ = fn.__qualname__
        clone.__module__ = fn.__module__
        clone.__doc__ = fn.__doc__
        inline: Literal["always", "never"] = (
            "always" if fn.__name__ in getattr(module, "INLINE", ()) else "never"
        )
        jitted = njit(cache=True, error_model="numpy", inline=inline)(clone)
        _CLONES[id(fn)] = jitted
        _KEEP.append(fn)
        _BY_NAME[f"{module.__name__}.{fn.__name__}"] = jitted
