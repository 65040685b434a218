"""Session-wide fixtures: the robot models are built once per test session."""

from __future__ import annotations

import mujoco
import pytest

from biped_dcm.robot.model import RobotModel, load_mujoco, robot_model


@pytest.fixture(scope="session")
def robot() -> RobotModel:
    """The shared Pinocchio model of biped.xml with its MuJoCo index maps."""
    return robot_model()


@pytest.fixture(scope="session")
def mj_scene() -> mujoco.MjModel:
    """The MuJoCo model of scene.xml (robot + floor); make a fresh MjData per test."""
    model, _ = load_mujoco(scene=True)
    return model
