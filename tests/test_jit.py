"""The kernel cache (robot/jit.py): keyed by all kernel sources, so that a changed shared
module recompiles its callers; where it lives; and the record layouts the kernels share."""

from __future__ import annotations

import ast
import os
import shutil
import site
import subprocess
import sys
from pathlib import Path

import numpy as np
from numba.core.registry import CPUDispatcher

from biped_dcm.robot import (
    eq39_kernels,
    estimator_kernels,
    ik_kernels,
    jit,
    nb_linalg,
    nb_spatial,
    qp_active_set,
    qp_assembly,
    qp_clamp,
    qp_kernels,
    qp_kkt,
    qp_torques,
    truth_kernels,
)
from biped_dcm.robot.layout import F64, I64, Buffer, record

PACKAGE = Path(jit.__file__).resolve().parents[1]

# Run in a copy of the package: _write_solution (ik_kernels) calls quaternion_xyzw
# (nb_spatial), here on the identity rotation (quaternion w = 1).
PROBE = """
import numpy as np
from biped_dcm.robot import ik_kernels as k, jit
from biped_dcm.robot.layout import Buffer
cached = jit.kernels_cached()
state = Buffer(k.IK_STATE)
state.view.base_rotation_t[:] = np.eye(3)
state.view.q_left[...], state.view.q_right[...] = 7, 13
q = np.zeros(19)
k._write_solution(state.array[0], q)
print(jit.__file__, jit.kernel_cache_dir().name, cached, q[6])
"""


def _copy_package(tmp_path: Path) -> Path:
    root = tmp_path / "src"
    shutil.copytree(PACKAGE, root / "biped_dcm", ignore=shutil.ignore_patterns("__pycache__"))
    return root


def _probe(root: Path) -> tuple[str, bool, float]:
    """``(cache directory name, kernels_cached() at start, a result)`` of PROBE in a new
    process importing the package from ``root`` (``-S``: no editable-install hook)."""
    environ = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    environ["PYTHONPATH"] = os.pathsep.join([str(root), *site.getsitepackages()])
    out = subprocess.run(
        [sys.executable, "-S", "-c", PROBE], env=environ, cwd=root, capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr
    path, key, cached, value = out.stdout.split()
    assert Path(path).is_relative_to(root)
    return key, cached == "True", float(value)


def _dispatchers(module) -> list[CPUDispatcher]:
    return [
        d
        for d in vars(module).values()
        if isinstance(d, CPUDispatcher) and d.py_func.__module__ == module.__name__
    ]


def test_every_kernel_is_cached_in_the_keyed_directory():
    """Every compiled function of the kernel modules is cached under kernel_cache_dir()
    (none was decorated with numba's own njit, whose per-file cache misses other modules)."""
    directory = str(jit.kernel_cache_dir())
    modules = (
        ik_kernels, qp_kernels, qp_assembly, qp_active_set, qp_kkt, qp_clamp, qp_torques,
        nb_linalg, nb_spatial, estimator_kernels, truth_kernels, eq39_kernels,
    )  # fmt: skip
    found = [d for m in modules for d in _dispatchers(m)]
    assert len(found) > 30
    for d in found:
        assert d._cache._cache_path.startswith(directory), d.py_func.__qualname__


def test_the_key_covers_every_module_that_imports_numba():
    """Every module of the package that imports numba is one of KERNEL_SOURCES (its changes
    change the cache key)."""
    users = set()
    for path in PACKAGE.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            if any(n == "numba" or n.startswith("numba.") for n in names):
                users.add(path.relative_to(PACKAGE / "robot").as_posix())
    assert users and users <= set(jit.KERNEL_SOURCES), users - set(jit.KERNEL_SOURCES)


def test_the_key_covers_what_kernels_import_from_outside_robot():
    """A kernel module's module-level imports from the rest of the package (constants its
    compiled code reads) are SHARED_SOURCES, hashed into the key as well."""
    outside = set()
    for name in jit.KERNEL_SOURCES:
        for node in ast.parse((PACKAGE / "robot" / name).read_text()).body:
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("biped_dcm."):
                if not node.module.startswith("biped_dcm.robot"):
                    outside.add(node.module.removeprefix("biped_dcm.").replace(".", "/") + ".py")
    assert "support.py" in outside  # the QP's clamp shares the polygon's tolerances
    assert outside <= set(jit.SHARED_SOURCES), outside - set(jit.SHARED_SOURCES)


def test_source_key_changes_with_any_source(tmp_path):
    """source_key changes when any one file changes, and only then."""
    paths = []
    sources = [PACKAGE / "robot" / n for n in jit.KERNEL_SOURCES]
    for source in sources + [PACKAGE / n for n in jit.SHARED_SOURCES]:
        shutil.copy(source, tmp_path / source.name)
        paths.append(tmp_path / source.name)
    paths = tuple(paths)
    key = jit.source_key(paths)
    assert key == jit.source_key() == jit.kernel_cache_dir().name.removeprefix("kernels-")
    for path in paths:
        text = path.read_text()
        path.write_text(text + "\n")
        assert jit.source_key(paths) != key, path.name
        path.write_text(text)
    assert jit.source_key(paths) == key


def test_a_changed_shared_module_recompiles_its_callers(tmp_path):
    """In a copy of the package: a caller compiled against nb_spatial, then nb_spatial edited,
    a new process runs the edited code (numba's per-file cache alone would load the caller's
    stale machine code); unedited, the next process loads the cache."""
    root = _copy_package(tmp_path)
    key, cached, before = _probe(root)
    assert not cached  # a fresh install: the first-run compile note is due
    assert (key, before) == _probe(root)[::2]  # loaded, same result
    assert before == 1.0
    pycache = root / "biped_dcm" / "robot" / "__pycache__"
    legacy = pycache / "ik_kernels.start-1.py311.nbi"  # numba's own per-file cache entry
    legacy.write_bytes(b"")
    spatial = root / "biped_dcm" / "robot" / "nb_spatial.py"
    text = spatial.read_text()
    edited = text.replace("        out[3] = 0.5 * t\n", "        out[3] = 0.25 * t\n")
    assert edited != text
    spatial.write_text(edited)
    new_key, _, after = _probe(root)
    assert new_key != key and after == 0.5
    # Beside the package only the current sources' cache is kept.
    assert [p.name for p in pycache.glob("kernels-*")] == [new_key]
    assert not legacy.exists()


def test_cache_directory_without_a_writable_package(tmp_path, monkeypatch):
    """A package directory that cannot hold a cache (read-only install) puts it in the user's
    cache directory; NUMBA_CACHE_DIR, if set, takes precedence."""
    here = tmp_path / "robot"
    here.mkdir()
    for name in jit.KERNEL_SOURCES:
        shutil.copy(PACKAGE / "robot" / name, here / name)
    for name in jit.SHARED_SOURCES:
        shutil.copy(PACKAGE / name, tmp_path / name)
    (here / "__pycache__").write_text("")  # not a directory: nothing can be created in it
    monkeypatch.setattr(jit, "_HERE", here)
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "user"))
    key = "kernels-" + jit.source_key()
    assert jit.kernel_cache_dir.__wrapped__() == tmp_path / "user" / "biped-dcm" / key
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "numba"))
    assert jit.kernel_cache_dir.__wrapped__() == tmp_path / "numba" / "biped-dcm" / key
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(here / "__pycache__"))  # not writable either
    assert jit.kernel_cache_dir.__wrapped__() is None


def test_buffer_views_are_the_record_memory():
    """Buffer's views alias the record: what Python writes through a view is in the array
    the kernels get, with each field's declared shape (scalars 0-d)."""
    inner = record(("m", F64, (2, 3)))
    buf = Buffer(record(("x", F64), ("n", I64), ("v", F64, 4), ("sub", inner)))
    v = buf.view
    assert v.x.shape == () and v.v.shape == (4,) and v.sub.shape == (1,)
    v.x[...], v.n[...], v.v[2] = 1.5, 7, 3.0
    v.sub["m"][0, 1, 2] = 4.0
    rec = buf.array[0]
    assert (rec["x"], rec["n"], rec["v"][2], rec["sub"]["m"][1, 2]) == (1.5, 7, 3.0, 4.0)
    assert all(np.shares_memory(getattr(v, n), buf.array) for n in ("x", "n", "v", "sub"))


# In a fresh process: the loop's kernels loaded, then what numba's BLAS probe found and
# whether SciPy's linear algebra was imported for it.
BLAS_PROBE = """
import sys
{prelude}
from biped_dcm.backends.mujoco_kernels import load_kernels
load_kernels()
import numba.np.arraymath as am
print(am._HAVE_BLAS, "scipy.linalg" in sys.modules)
"""


def _blas_probe(prelude: str) -> list[str]:
    code = BLAS_PROBE.format(prelude=prelude)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return out.stdout.split()


def test_the_command_line_loads_the_kernels_without_scipy():
    # biped-dcm's own processes skip numba's BLAS probe: it would import scipy.linalg
    # (~0.25 s of every run's start) for kernels that use no BLAS.
    assert _blas_probe("from biped_dcm.cli import headless; headless()") == ["False", "False"]


def test_a_library_import_leaves_numbas_blas_probe_alone():
    # Imported as a library, the package must not change other numba code's np.dot.
    assert _blas_probe("") == ["True", "True"]
