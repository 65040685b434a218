"""Centre of pressure and per-foot load from MuJoCo's sole contacts.

After ``mj_step2`` the contact forces of the step just taken are in ``efc_force``;
:class:`SoleContacts` turns the contacts that involve a sole geom into the measured CoP
(the vertical-force-weighted mean of the contact points) and each foot's vertical force.
"""

from __future__ import annotations

import mujoco
import numpy as np

from biped_dcm.robot.model import SIDES


class SoleContacts:
    """The sole contacts of one MuJoCo model, read once a tick.

    Args:
        model: the scene.
        sole_geom: the sole geom id of each side.

    Attributes:
        cop: measured CoP ``(2,)`` [m] of the last read (a new array each read); NaN
            when the soles carry less than 1 N.
        foot_fz: vertical force on each sole ``(2,)`` [N], in :data:`SIDES` order
            (updated in place).
    """

    def __init__(self, model: mujoco.MjModel, sole_geom: dict[str, int]) -> None:
        self.model = model
        self.cop = np.full(2, np.nan)
        self.foot_fz = np.zeros(2)
        self._geom_side = {g: s for s, g in sole_geom.items()}
        # Per geom: the index in SIDES of the sole it is, -1 for any other geom.
        self._geom_side_index = np.full(model.ngeom, -1, dtype=int)
        for side, g in sole_geom.items():
            self._geom_side_index[g] = SIDES.index(side)
        # The fast read takes a contact's force as its first three efc_force rows: so it
        # is for elliptic cones with condim 3 (what mj_contactForce returns then); other
        # settings take the per-contact loop.
        self._elliptic3 = model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC and all(
            model.geom_condim[g] == 3 for g in sole_geom.values()
        )

    def read(self, d: mujoco.MjData) -> None:
        """Update :attr:`cop` and :attr:`foot_fz` from the contacts of ``d``'s last step."""
        if not self._elliptic3:
            self._read_loop(d)
            return
        con = d.contact
        # Plain floats: for the handful of contacts of two soles this is several times
        # faster than numpy (or than mj_contactForce and the contact structs per contact).
        dims = con.dim.tolist()
        if any(n != 3 for n in dims):
            self._read_loop(d)
            return
        side_of = self._geom_side_index.tolist()
        geom1, geom2 = con.geom1.tolist(), con.geom2.tolist()
        adr = con.efc_address.tolist()
        frame = con.frame.tolist()
        pos = con.pos.tolist()
        f = d.efc_force.tolist()
        num_x = num_y = fz_total = 0.0
        foot = [0.0, 0.0]
        for i in range(len(dims)):
            side = side_of[geom1[i]]
            if side < 0:
                side = side_of[geom2[i]]  # geom1 first, as the dict lookup of the loop
            if side < 0 or adr[i] < 0:  # not a sole, or no efc rows: no force
                continue
            a, fr = adr[i], frame[i]
            # Contact-frame force (normal, tangent 1, tangent 2) = its efc_force rows
            # (elliptic cone, condim 3); world z = the frame's z column (rows: axes) . f.
            fz = abs(fr[2] * f[a] + fr[5] * f[a + 1] + fr[8] * f[a + 2])
            num_x += fz * pos[i][0]
            num_y += fz * pos[i][1]
            fz_total += fz
            foot[side] += fz
        self.foot_fz[0], self.foot_fz[1] = foot
        if fz_total > 1.0:
            self.cop = np.array((num_x / fz_total, num_y / fz_total))
        else:
            self.cop = np.full(2, np.nan)

    def _read_loop(self, d: mujoco.MjData) -> None:
        """:meth:`read` with MuJoCo's mj_contactForce, for any cone and condim."""
        m = self.model
        f6 = np.zeros(6)
        num = np.zeros(2)
        fz_total = 0.0
        self.foot_fz[:] = 0.0
        for i in range(d.ncon):
            c = d.contact[i]
            side = self._geom_side.get(c.geom1, self._geom_side.get(c.geom2))
            if side is None:
                continue
            mujoco.mj_contactForce(m, d, i, f6)
            # f6 is in the contact frame (rows of c.frame); its world z component:
            fz = abs(float(c.frame.reshape(3, 3)[:, 2] @ f6[:3]))
            num += fz * c.pos[:2]
            fz_total += fz
            self.foot_fz[SIDES.index(side)] += fz
        self.cop = num / fz_total if fz_total > 1.0 else np.full(2, np.nan)
