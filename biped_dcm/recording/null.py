"""The recorder of a run that records nothing (``--no-rrd``, sweeps): no Rerun import."""

from __future__ import annotations

import numpy as np

__all__ = ["NullRecorder"]


class NullRecorder:
    """Accepts everything, writes nothing (``--no-rrd``)."""

    enabled = False
    path = None

    def __init__(self, n_ticks: int, dt: float) -> None:
        self.n_ticks = n_ticks

    def channel(self, entity, dim, kind="scalars", names=None, every=1, radius=0.01, **style):
        return np.full((self.n_ticks, dim), np.nan)

    def event(self, t, text, level="INFO"):
        pass

    def log_robot(self, geoms, root="world/robot"):
        pass

    def add_filler(self, fill):
        pass

    def __getattr__(self, name):
        if name.startswith(
            ("log_static", "send_blueprint", "flush", "maybe_flush", "close", "abort")
        ):
            return lambda *a, **k: None
        raise AttributeError(name)
