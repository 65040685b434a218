"""The compiled kernels of the 1 kHz loop: the ``njit`` they are built with, their on-disk
cache, and whether it is filled (loading them all up front, for the robot:
:func:`biped_dcm.backends.mujoco_kernels.load_kernels`).

The IK step and the whole-body QP run in numba kernels (:mod:`biped_dcm.robot.ik_kernels`,
:mod:`biped_dcm.robot.qp_kernels` and the QP's steps it calls, sharing
:mod:`biped_dcm.robot.nb_linalg` and :mod:`biped_dcm.robot.nb_spatial`), compiled on first
use and cached on disk. The first robot run after installing or changing them compiles for
~30 s; later processes load the cache in a fraction of a second.

Why a cache directory of our own: numba keys each function's cache entry on its own source
file only, but a kernel's machine code includes every kernel it calls, from any module, and
the integer constants (buffer layouts) it reads. A change to a shared module would leave
the callers' cached code stale. So every kernel is cached in one directory named after a
hash of all the kernel sources (:data:`KERNEL_SOURCES`): any change to any of them selects
a new, empty directory, and everything recompiles.

Where that directory lives (:func:`kernel_cache_dir`): under ``NUMBA_CACHE_DIR`` if it is
set, else beside the package (``robot/__pycache__``), else, for a read-only install, in
the user's cache directory (``$XDG_CACHE_HOME`` or ``~/.cache``, ``biped-dcm/``). If none
is writable the kernels compile in every process, uncached.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import sys
import tempfile
from collections.abc import Callable
from functools import cache
from pathlib import Path

__all__ = [
    "KERNEL_MODULES",
    "KERNEL_SOURCES",
    "kernel_cache_dir",
    "kernels_cached",
    "njit",
    "skip_blas_probe",
    "source_key",
]

_HERE = Path(__file__).resolve().parent
#: Every module whose source a kernel's machine code can depend on (the kernels, what they
#: call, the layouts they read, this file: it decides where the cache lives).
KERNEL_SOURCES = (
    "jit.py",
    "layout.py",
    "nb_linalg.py",
    "nb_spatial.py",
    "eq39_kernels.py",
    "ik_kernels.py",
    "qp_clamp.py",
    "qp_assembly.py",
    "qp_kkt.py",
    "qp_active_set.py",
    "qp_torques.py",
    "qp_kernels.py",
    "estimator_kernels.py",
    "truth_kernels.py",
)
#: Modules of the package outside ``robot/`` whose constants kernels read (hashed too):
#: the support polygon's tolerances, which the QP's clamp shares.
SHARED_SOURCES = ("support.py",)
#: The modules whose kernels the loop calls (:func:`kernels_cached` looks for them).
KERNEL_MODULES = ("ik_kernels", "qp_kernels", "estimator_kernels", "truth_kernels")
_PREFIX = "kernels-"


def source_key(paths: tuple[Path, ...] | None = None) -> str:
    """A 16-hex-digit hash of the kernel sources (file names and contents), default
    :data:`KERNEL_SOURCES` and :data:`SHARED_SOURCES`: it changes whenever any of them
    does."""
    if paths is None:
        paths = tuple(_HERE / n for n in KERNEL_SOURCES)
        paths += tuple(_HERE.parent / n for n in SHARED_SOURCES)
    h = hashlib.sha256()
    for path in paths:
        h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()[:16]


def _writable(path: Path) -> bool:
    try:
        path.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=path).close()
    except OSError:
        return False
    return True


def _user_cache_root() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "biped-dcm"


def _remove_stale(root: Path, keep: Path) -> None:
    """Remove the cache directories of earlier sources from ``root``, and the per-file
    entries numba's own cache left there before this scheme (``<module>.<kernel>.nbi``)."""
    for old in root.glob(_PREFIX + "*"):
        if old != keep:
            shutil.rmtree(old, ignore_errors=True)
    modules = {name.removesuffix(".py") for name in KERNEL_SOURCES}
    for old in (*root.glob("*.nbi"), *root.glob("*.nbc")):
        if old.name.split(".", 1)[0] in modules:
            old.unlink(missing_ok=True)


@cache
def kernel_cache_dir() -> Path | None:
    """The directory this process caches its kernels in (created), ``None`` if no candidate
    is writable. Beside the package, directories of earlier sources are removed (one source
    tree, so they are stale); elsewhere (shared by installs) they are left."""
    key = _PREFIX + source_key()
    user = os.environ.get("NUMBA_CACHE_DIR")
    in_tree = _HERE / "__pycache__"
    roots = [Path(user) / "biped-dcm"] if user else [in_tree, _user_cache_root()]
    for root in roots:
        path = root / key
        fresh = not path.is_dir()
        if not _writable(path):
            continue
        if fresh and root == in_tree:
            _remove_stale(root, keep=path)
        return path
    return None


_skip_blas_probe = False


def skip_blas_probe() -> None:
    """In a process of our own (the command line calls this first thing): load numba's
    array functions, when the first kernel is made, without their BLAS probe. Saves ~0.25 s
    of every robot run's start.

    When numba first loads or compiles a kernel it imports ``numba.np.arraymath``, which
    probes for a BLAS by importing ``scipy.linalg.cython_blas``; that imports all of
    ``scipy.linalg`` and, through SciPy's array-API layer, numpy's ``f2py``, ``ma`` and
    ``testing``. The kernels here use no BLAS (plain loops, see
    :mod:`biped_dcm.robot.qp_kernels`), and nothing else in a run needs SciPy. With the
    probe answered "no BLAS", numba computes ``np.dot`` of two vectors in compiled code by
    a plain loop; every other linear-algebra function still imports SciPy when it is
    compiled. A library import does not do this (it would change other numba code of the
    process): only :func:`biped_dcm.cli.headless` asks for it.
    """
    global _skip_blas_probe
    _skip_blas_probe = True


@cache
def _load_numba_arrays() -> None:
    """``numba.np.arraymath`` loaded, its BLAS probe answered "none" (see
    :func:`skip_blas_probe`); nothing if it or ``scipy.linalg`` is already loaded (the probe
    ran, or costs nothing now)."""
    if "numba.np.arraymath" in sys.modules or "scipy.linalg" in sys.modules:
        return
    name = "scipy.linalg.cython_blas"
    sys.modules[name] = None  # an import of it raises ModuleNotFoundError at once
    try:
        import numba.np.arraymath  # noqa: F401
    finally:
        if name in sys.modules and sys.modules[name] is None:
            del sys.modules[name]


def njit(*args, **options) -> Callable:
    """``numba.njit``, cached in :func:`kernel_cache_dir` (``cache=True`` is implied):
    the decorator of every kernel in :data:`KERNEL_SOURCES`.

    Used as ``@njit`` or ``@njit(signature, ...)``. numba picks a function's cache
    directory when it is decorated (``numba.config.CACHE_DIR`` at that moment), so the
    directory is set around the decoration only: other numba code in the process keeps
    its own cache.
    """
    if len(args) == 1 and callable(args[0]):  # bare @njit
        return njit(**options)(args[0])
    import numba

    if _skip_blas_probe:
        _load_numba_arrays()

    directory = kernel_cache_dir()
    options["cache"] = directory is not None

    def decorate(func: Callable) -> Callable:
        saved = numba.config.CACHE_DIR
        if directory is not None:
            numba.config.CACHE_DIR = str(directory)
        try:
            return numba.njit(*args, **options)(func)
        finally:
            numba.config.CACHE_DIR = saved

    return decorate


def kernels_cached() -> bool:
    """Whether the kernel cache holds the loop's kernels (an index file of each module in
    :data:`KERNEL_MODULES`) for the current sources; read without importing numba."""
    directory = kernel_cache_dir()
    if directory is None:
        return False
    return all(any(directory.glob(f"*/{name}.*.nbi")) for name in KERNEL_MODULES)
