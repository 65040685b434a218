"""The compiled kernels of the 1 kHz loop: are they cached, and loading them up front.

The IK step and the whole-body QP run in numba kernels (:mod:`biped_dcm.robot.ik_kernels`,
:mod:`biped_dcm.robot.qp_kernels`) compiled on first use and cached on disk beside the
package (``__pycache__``). The first robot run after installing or changing them compiles
for ~30 s; later processes load the cache in a fraction of a second.
"""

from __future__ import annotations

import os
from pathlib import Path

KERNEL_MODULES = ("ik_kernels", "qp_kernels")


def kernels_cached() -> bool:
    """Whether numba's cache beside the package holds the loop's kernels: index files
    written since their module last changed (numba keys its cache on the source file's
    modification time). ``True`` when the cache lives elsewhere (``NUMBA_CACHE_DIR``),
    unknown here."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return True
    here = Path(__file__).resolve().parent
    for name in KERNEL_MODULES:
        source = (here / f"{name}.py").stat().st_mtime
        index = [p.stat().st_mtime for p in (here / "__pycache__").glob(f"{name}.*.nbi")]
        if not index or max(index) < source:
            return False
    return True


def load_kernels() -> None:
    """Compile (or load from the cache) every kernel the loop calls, in this process.

    Building the IK and the whole-body controller does it: both run their kernels once
    in their constructors.
    """
    from biped_dcm.robot.ik import WholeBodyIK
    from biped_dcm.robot.model import robot_model
    from biped_dcm.robot.wbc import WholeBodyController

    robot = robot_model()
    WholeBodyIK(robot)
    WholeBodyController(robot, (0.11, 0.06))  # any sole size compiles the same kernels
