"""Centre of pressure and per-foot load from MuJoCo's sole contacts.

After ``mj_step2`` the contact forces of the step just taken are in ``efc_force``;
:class:`SoleContacts` turns the contacts that involve a sole geom into the measured CoP
(the vertical-force-weighted mean of the contact points) and each foot's vertical force.
"""

from __future__ import annotations

import mujoco
import numpy as np

from biped_dcm.robot import truth_kernels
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
        self._geom_side_index = np.full(model.ngeom, -1, dtype=np.int64)
        for side, g in sole_geom.items():
            self._geom_side_index[g] = SIDES.index(side)
        # The compiled read takes a contact's force as its first three efc_force rows: so
        # it is for elliptic cones with condim 3 (what mj_contactForce returns then); other
        # settings take the per-contact loop.
        self._elliptic3 = model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC and all(
            model.geom_condim[g] == 3 for g in sole_geom.values()
        )
        self._out = np.zeros(4)
        if self._elliptic3:  # compile (or load from the cache) now, not at the first tick
            _warm_up(self._geom_side_index, self._out)

    def read(self, d: mujoco.MjData) -> None:
        """Update :attr:`cop` and :attr:`foot_fz` from the contacts of ``d``'s last step."""
        if self._elliptic3:
            con, out = d.contact, self._out
            found = truth_kernels.sole_loads(
                con.dim, con.geom, con.efc_address, con.frame, con.pos, d.efc_force,
                self._geom_side_index, out,
            )  # fmt: skip
            if found:
                self.foot_fz[:] = out[:2]
                self.cop = out[2:].copy()
                return
        self._read_loop(d)

    def _read_loop(self, d: mujoco.MjData) -> None:
        """:meth:`read` with MuJoCo's mj_contactForce, for any cone and condim (and the
        reference the compiled read is tested against)."""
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


def _warm_up(side_of: np.ndarray, out: np.ndarray) -> None:
    """Run the compiled read once on arrays laid out as MuJoCo's contact fields are (views
    strided over its contact structs), with a contact dimension it rejects."""

    def strided(shape: tuple, dtype) -> np.ndarray:
        return np.full((2 * shape[0], *shape[1:]), 6, dtype=dtype)[::2]

    i32 = np.int32
    truth_kernels.sole_loads(strided((2,), i32), strided((2, 2), i32), strided((2,), i32),
                               strided((2, 9), float), strided((2, 3), float), np.zeros(3),
                               side_of, out)  # fmt: skip
