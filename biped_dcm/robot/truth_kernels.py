"""What the robot backend reads of MuJoCo's true state every tick, compiled: the soles'
loads from the contact arrays (:class:`biped_dcm.backends.mujoco_contacts.SoleContacts`),
the judge of the feet and motors (:class:`biped_dcm.backends.mujoco_judge.
PhysicalJudge`) and a lower bound on the soles' distance (:class:`biped_dcm.backends.
mujoco_stepping.SoleClearance`). Never the controller's: they judge and measure a run.

Plain loops over a handful of numbers. ``tests/test_contacts.py`` checks the loads against
MuJoCo's ``mj_contactForce`` (:meth:`SoleContacts._read_loop
<biped_dcm.backends.mujoco_contacts.SoleContacts._read_loop>`), ``tests/test_judge.py``
the judge against its definition.
"""

from __future__ import annotations

import math

from biped_dcm.robot.jit import njit

__all__ = ["box_gap_bound", "judge_feet", "sole_loads"]


@njit
def box_gap_bound(xpos, xmat, size, a, b) -> float:
    """A lower bound [m] on the distance between the box geoms ``a`` and ``b`` (negative:
    they may overlap), from MuJoCo's ``geom_xpos`` (ngeom, 3), ``geom_xmat`` (ngeom, 9)
    and ``geom_size`` (ngeom, 3) (half-extents): the gap between the two boxes'
    projections on the line through their centres, ``n . (c_b - c_a) - h_a(n) - h_b(n)``
    with ``h(n) = sum_i size_i |n . axis_i|`` a box's extent along the unit vector ``n``.
    Any two convex sets are at least their projections' gap apart on any line."""
    dx = xpos[b, 0] - xpos[a, 0]
    dy = xpos[b, 1] - xpos[a, 1]
    dz = xpos[b, 2] - xpos[a, 2]
    norm = math.sqrt(dx * dx + dy * dy + dz * dz)
    if norm == 0.0:
        return -math.inf
    nx, ny, nz = dx / norm, dy / norm, dz / norm
    gap = norm
    for g in (a, b):
        for i in range(3):  # the box's axis i is column i of its rotation (row-major xmat)
            proj = nx * xmat[g, i] + ny * xmat[g, 3 + i] + nz * xmat[g, 6 + i]
            gap -= size[g, i] * abs(proj)
    return gap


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


@njit
def judge_feet(site_xpos, site_xmat, sites, stance, late, landed, foot_fz, loaded_force,
               touchdown_force, dt, ref, has_ref, swing_sum, tau, inv_lo, inv_hi, ratio_max,
               out) -> None:  # fmt: skip
    """One tick of :meth:`PhysicalJudge.update <biped_dcm.backends.mujoco_judge.
    PhysicalJudge.update>`: into ``out`` (3,) the largest slip [m], loaded-sole tilt [rad]
    and current swing's impulse [N s]; ``ref`` (2, 2), ``has_ref`` (2,), ``swing_sum``
    (2,) and ``ratio_max`` (1,) are its state, updated in place.

    ``sites`` the two sole sites, ``stance`` (2,) 1 for a foot the gait has in stance,
    ``late`` the index of the swing foot late in its swing (-1: none), ``landed`` (2,)
    state: 1 for a foot out of the gait's stance that has landed (on the first tick late
    in its swing with more than ``touchdown_force`` on it, latched until the gait has it
    in stance; its swing's impulse no longer grows), ``foot_fz`` (2,) [N] the soles'
    vertical forces, ``tau``
    the torques asked [N m], ``inv_lo`` / ``inv_hi`` 1 / each motor's negative / positive
    limit (0: none)."""
    slip = 0.0
    tilt = 0.0
    swing = 0.0
    for i in range(2):
        fz = foot_fz[i]
        loaded = fz > loaded_force
        site = sites[i]
        if stance[i]:
            landed[i] = False
            if loaded:
                x, y = site_xpos[site, 0], site_xpos[site, 1]
                if not has_ref[i]:
                    ref[i, 0], ref[i, 1] = x, y
                    has_ref[i] = True
                else:
                    slip = max(slip, math.hypot(x - ref[i, 0], y - ref[i, 1]))
            swing_sum[i] = 0.0
        else:
            has_ref[i] = False
            if late == i and fz > touchdown_force:
                landed[i] = True
            if not landed[i]:
                swing_sum[i] += fz * dt
            swing = max(swing, swing_sum[i])
        if loaded:
            tilt = max(tilt, math.acos(max(-1.0, min(1.0, site_xmat[site, 8]))))
    out[0], out[1], out[2] = slip, tilt, swing
    r_max = ratio_max[0]
    for j in range(tau.shape[0]):
        t = tau[j]
        r = t * inv_hi[j] if t >= 0.0 else -t * inv_lo[j]
        if r > r_max:
            r_max = r
    ratio_max[0] = r_max
