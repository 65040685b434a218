"""The soles' loads from MuJoCo's contact arrays, compiled (the read of
:class:`biped_dcm.backends.mujoco_contacts.SoleContacts`, every tick).

Plain loops over the handful of contacts of two soles; ``tests/test_contacts.py`` checks
them against MuJoCo's ``mj_contactForce`` (:meth:`SoleContacts._read_loop
<biped_dcm.backends.mujoco_contacts.SoleContacts._read_loop>`).
"""

from __future__ import annotations

import math

from biped_dcm.robot.jit import njit

__all__ = ["sole_loads"]


@njit
def sole_loads(dim, geom, efc_address, frame, pos, efc_force, side_of, out) -> bool:
    """Each sole's vertical force and the CoP of their contacts, into ``out`` (4,):
    ``[fz left, fz right, cop x, cop y]`` [N, m] (the CoP NaN when the soles carry 1 N or
    less). MuJoCo's arrays of ``d.contact`` (``dim``, ``geom`` (ncon, 2), ``efc_address``,
    ``frame`` (ncon, 9), ``pos`` (ncon, 3)) and ``d.efc_force``; ``side_of`` maps a geom
    id to its side's index (-1: not a sole).

    A contact's force is its first three ``efc_force`` rows (elliptic cone, condim 3):
    returns False, with ``out`` untouched, if any contact has another dimension."""
    n = dim.shape[0]
    for i in range(n):
        if dim[i] != 3:
            return False
    num_x = 0.0
    num_y = 0.0
    total = 0.0
    foot0 = 0.0
    foot1 = 0.0
    for i in range(n):
        side = side_of[geom[i, 0]]
        if side < 0:
            side = side_of[geom[i, 1]]  # geom1 first
        a = efc_address[i]
        if side < 0 or a < 0:  # not a sole, or no efc rows: no force
            continue
        # Contact-frame force (normal, tangent 1, tangent 2) = its efc_force rows; its
        # world z = the frame's z column (the frame's rows are its axes) . f.
        fz = abs(frame[i, 2] * efc_force[a] + frame[i, 5] * efc_force[a + 1]
                 + frame[i, 8] * efc_force[a + 2])  # fmt: skip
        num_x += fz * pos[i, 0]
        num_y += fz * pos[i, 1]
        total += fz
        if side == 0:
            foot0 += fz
        else:
            foot1 += fz
    out[0] = foot0
    out[1] = foot1
    if total > 1.0:
        out[2] = num_x / total
        out[3] = num_y / total
    else:
        out[2] = math.nan
        out[3] = math.nan
    return True
