"""The measured CoP and foot loads (biped_dcm.backends.mujoco_contacts) on the real scene."""

from __future__ import annotations

import mujoco
import numpy as np

from biped_dcm.backends.mujoco_contacts import SoleContacts
from biped_dcm.robot.model import SIDES, load_mujoco

GRAVITY = 9.81


def standing(n_steps: int = 500, shift: float = 0.0):
    """The scene standing on its MJCF servos at the ``stand`` keyframe for ``n_steps``
    ticks, its pelvis pushed sideways by ``shift`` [N] (to load one foot more)."""
    m, d = load_mujoco(scene=True)
    mujoco.mj_resetDataKeyframe(m, d, m.key("stand").id)
    d.xfrc_applied[m.body("pelvis").id, 1] = shift
    for _ in range(n_steps):
        mujoco.mj_step(m, d)
    return m, d


def sole_geoms(m):
    return {side: m.geom(f"{side}_sole_box").id for side in SIDES}


def test_fast_read_equals_mj_contact_force_loop():
    """The vectorised read (elliptic cones, condim 3) gives mj_contactForce's numbers."""
    for shift in (0.0, 40.0, -40.0):
        m, d = standing(shift=shift)
        fast, loop = SoleContacts(m, sole_geoms(m)), SoleContacts(m, sole_geoms(m))
        assert fast._elliptic3
        fast.read(d)
        loop._read_loop(d)
        np.testing.assert_allclose(fast.cop, loop.cop, rtol=0, atol=1e-12)
        np.testing.assert_allclose(fast.foot_fz, loop.foot_fz, rtol=1e-12, atol=1e-9)


def test_standing_still_the_soles_carry_the_weight_under_the_com():
    """At rest (pushed sideways or not) the soles carry the weight plus nothing, and the
    CoP is under the whole-body COM, where the pushing force's moment puts it."""
    for shift in (0.0, 40.0):
        m, d = standing(n_steps=4000, shift=shift)  # settled: |qvel| ~1e-3
        contacts = SoleContacts(m, sole_geoms(m))
        contacts.read(d)
        weight = float(m.body_subtreemass[1]) * GRAVITY
        assert abs(contacts.foot_fz.sum() - weight) < 1e-3 * weight
        com = d.subtree_com[1]
        # Moment balance about the CoP: the push at the pelvis height h moves the CoP by
        # shift * h / weight towards the push.
        h = d.xipos[m.body("pelvis").id, 2]
        expected_y = com[1] + shift * h / weight
        assert abs(contacts.cop[0] - com[0]) < 0.002
        assert abs(contacts.cop[1] - expected_y) < 0.002
        if shift > 0:
            assert contacts.foot_fz[SIDES.index("left")] > contacts.foot_fz[SIDES.index("right")]


def test_no_sole_contact_gives_nan_cop():
    """In the air: no load, the CoP is NaN."""
    m, d = load_mujoco(scene=True)
    mujoco.mj_resetDataKeyframe(m, d, m.key("stand").id)
    d.qpos[2] += 0.5
    mujoco.mj_forward(m, d)
    contacts = SoleContacts(m, sole_geoms(m))
    contacts.read(d)
    assert np.isnan(contacts.cop).all() and not contacts.foot_fz.any()
