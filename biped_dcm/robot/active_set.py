"""The whole-body QP solved exactly on a guessed set of active friction constraints.

The QP of :mod:`biped_dcm.robot.wbc` (unknowns ``x = [dv (nv,), f (3 per corner)]``,
forces in the QP's units)::

    min 1/2 x^T H x + g^T x   s.t.  A x = b (8 rows),  P f_c <= 0 for every corner c

with ``H = blockdiag(H_dv, h_f I)`` and ``P`` the four rows of the friction pyramid
``(+-1, 0, -mu)``, ``(0, +-1, -mu)`` (they also imply ``f_z >= 0``). Between two 1 kHz
ticks the optimum's active constraints rarely change, so each corner keeps a state:

- *free*: no pyramid row active;
- *sliding*: some rows active (a bit mask of the four), ``f_z > 0``;
- *unloaded*: ``f_c = 0``, the pyramid's apex, where all four rows are active (they are
  linearly dependent there, so the corner's three forces are fixed to zero instead).

With those states as equalities the QP's optimality (KKT) conditions are one linear
system, solved by LU. Its solution is *the* optimum exactly when it is also primal
feasible (every pyramid row <= 0) and dual feasible (the sliding rows' multipliers
>= 0; at an unloaded corner the multiplier ``l`` of ``f_c = 0`` lies in the cone of the
pyramid rows, ``l_z + mu (|l_x| + |l_y|) <= 0``); the QP is strictly convex, so that
optimum is unique. :meth:`ActiveSetQp.solve` tries last tick's states, then once the
states corrected by what failed, and returns ``None`` if neither is optimal (the caller
then runs its general solver and hands its solution to :meth:`ActiveSetQp.learn`).
"""

from __future__ import annotations

import numpy as np

from biped_dcm.robot.linalg import dgesv

#: Tolerance of the optimality checks (QP units: accelerations, forces / FORCE_SCALE).
TOLERANCE = 1e-9
#: A corner whose solved f_z is below this is taken as unloaded by :meth:`learn`.
UNLOADED = 1e-7
UNLOADED_STATE = -1


class _Pattern:
    """The KKT system of one tuple of corner states, constant parts filled once."""

    def __init__(self, states: tuple[int, ...], nv: int, rows: np.ndarray, h_force: float):
        free = [c for c, s in enumerate(states) if s != UNLOADED_STATE]
        self.cols = np.array(list(range(nv)) + [nv + 3 * c + j for c in free for j in range(3)])
        m = len(self.cols)
        self.slide = [(c, r) for c in free for r in range(4) if states[c] >> r & 1]
        k = 8 + len(self.slide)
        self.m, self.k = m, k
        self.K = np.zeros((m + k, m + k))
        self.K[nv:m, nv:m] = h_force * np.eye(m - nv)
        for i, (c, r) in enumerate(self.slide):
            col = nv + 3 * free.index(c)
            self.K[m + 8 + i, col : col + 3] = rows[r]
            self.K[col : col + 3, m + 8 + i] = rows[r]
        self.rhs = np.zeros(m + k)
        unloaded = [c for c, s in enumerate(states) if s == UNLOADED_STATE]
        self.unloaded = unloaded
        self.unloaded_cols = np.array([nv + 3 * c + j for c in unloaded for j in range(3)], int)


class ActiveSetQp:
    """Exact solves of the whole-body QP from the previous tick's active constraints.

    Args:
        nv: number of acceleration unknowns (the first ``nv`` of x).
        n_corners: number of contact corners (3 force unknowns each, after dv).
        mu: the pyramid's ``mu / sqrt(2)``.
        h_force: the force block of H, ``h_f`` (H = blockdiag(H_dv, h_f I)).
    """

    def __init__(self, nv: int, n_corners: int, mu: float, h_force: float) -> None:
        self.nv, self.n_corners, self.mu, self.h_force = nv, n_corners, mu, h_force
        self.rows = np.array([[1.0, 0.0, -mu], [-1.0, 0.0, -mu], [0.0, 1.0, -mu], [0.0, -1.0, -mu]])
        self.states: tuple[int, ...] = (0,) * n_corners
        self._patterns: dict[tuple[int, ...], _Pattern] = {}
        self.n = nv + 3 * n_corners
        self.hits = 0
        self.misses = 0

    def solve(
        self, H_dv: np.ndarray, g_dv: np.ndarray, A: np.ndarray, b: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """The QP's optimum ``(x (n,), y (8,), z (4 n_corners,))``, or ``None``.

        Args:
            H_dv, g_dv: the acceleration block of H (nv, nv) and of g (nv,) (the force
                part of g is zero, the force block of H is ``h_f I``).
            A, b: the equalities (8, n), (8,).

        ``y`` and ``z`` are the multipliers in proxsuite's convention
        (``H x + g + A^T y + C^T z = 0``); at an unloaded corner ``z`` is one
        non-negative decomposition of its multiplier on the pyramid rows.
        """
        for _ in range(2):
            out, corrected = self._try(self.states, H_dv, g_dv, A, b)
            if out is not None:
                self.hits += 1
                return out
            if corrected is None or corrected == self.states:
                break
            self.states = corrected
        self.misses += 1
        return None

    def learn(self, x: np.ndarray) -> None:
        """Take the corner states of a solution ``x`` (n,) for the next tick's guess."""
        f = x[self.nv :].reshape(self.n_corners, 3)
        side = f @ self.rows.T  # (corners, 4): <= 0 inside the pyramid
        states = []
        for c in range(self.n_corners):
            if f[c, 2] < UNLOADED:
                states.append(UNLOADED_STATE)
            else:
                states.append(sum(1 << r for r in range(4) if side[c, r] > -UNLOADED))
        self.states = tuple(_normalised(s) for s in states)

    def _pattern(self, states: tuple[int, ...]) -> _Pattern:
        pat = self._patterns.get(states)
        if pat is None:
            if len(self._patterns) > 256:  # a bound, never reached in practice
                self._patterns.clear()
            pat = self._patterns[states] = _Pattern(states, self.nv, self.rows, self.h_force)
        return pat

    def _try(self, states, H_dv, g_dv, A, b):
        """``(solution or None, corrected states or None)`` for one guess."""
        nv = self.nv
        pat = self._pattern(states)
        m, K, rhs = pat.m, pat.K, pat.rhs
        K[:nv, :nv] = H_dv
        Ac = A[:, pat.cols]
        K[:m, m : m + 8] = Ac.T
        K[m : m + 8, :m] = Ac
        np.negative(g_dv, out=rhs[:nv])
        rhs[m : m + 8] = b
        _, sol, info = dgesv(K, rhs)
        if info != 0:
            return None, None
        x = np.zeros(self.n)
        x[pat.cols] = sol[:m]
        y = sol[m : m + 8]
        z_slide = sol[m + 8 :]
        f = x[nv:].reshape(self.n_corners, 3)
        side = f @ self.rows.T  # pyramid rows, (corners, 4)
        primal_ok = side.max() <= TOLERANCE
        dual_ok = len(z_slide) == 0 or z_slide.min() >= -TOLERANCE
        lam = None
        cone_ok = True
        if pat.unloaded:
            # Multiplier of f_c = 0 (stationarity in the corner's unknowns, x_c = 0, no
            # linear force cost): l_c = -(A^T y)_c; it must lie in the pyramid rows' cone.
            lam = -(A[:, pat.unloaded_cols].T @ y).reshape(-1, 3)
            cone = lam[:, 2] + self.mu * (np.abs(lam[:, 0]) + np.abs(lam[:, 1]))
            cone_ok = cone.max() <= TOLERANCE
        if primal_ok and dual_ok and cone_ok:
            z = np.zeros(4 * self.n_corners)
            for i, (c, r) in enumerate(pat.slide):
                z[4 * c + r] = z_slide[i]
            if lam is not None:
                for i, c in enumerate(pat.unloaded):
                    z[4 * c : 4 * c + 4] = _cone_split(lam[i], self.mu)
            return (x, y, z), None
        # Correct the guess once: rows beyond the pyramid become active (a corner pulled
        # below f_z = 0 becomes unloaded), rows with a negative multiplier are released,
        # unloaded corners whose multiplier leaves the cone become free.
        new = list(states)
        for c in range(self.n_corners):
            if states[c] == UNLOADED_STATE:
                continue
            if f[c, 2] < 0.0:
                new[c] = UNLOADED_STATE
                continue
            for r in range(4):
                if side[c, r] > TOLERANCE:
                    new[c] |= 1 << r
        for i, (c, r) in enumerate(pat.slide):
            if z_slide[i] < -TOLERANCE and new[c] != UNLOADED_STATE:
                new[c] &= ~(1 << r)
        if lam is not None:
            for i, c in enumerate(pat.unloaded):
                if lam[i, 2] + self.mu * (abs(lam[i, 0]) + abs(lam[i, 1])) > TOLERANCE:
                    new[c] = 0
        return None, tuple(_normalised(s) for s in new)


def _normalised(state: int) -> int:
    """Both rows of an axis active means f_z = 0: the corner is unloaded."""
    if state == UNLOADED_STATE:
        return state
    if (state & 3) == 3 or (state & 12) == 12:
        return UNLOADED_STATE
    return state


def _cone_split(lam: np.ndarray, mu: float) -> np.ndarray:
    """Non-negative z (4,) with P^T z = lam, for lam in the pyramid rows' cone."""
    lx, ly, lz = float(lam[0]), float(lam[1]), float(lam[2])
    spare = max(-lz / mu - abs(lx) - abs(ly), 0.0) / 4.0
    return np.array(
        (max(lx, 0.0) + spare, max(-lx, 0.0) + spare, max(ly, 0.0) + spare, max(-ly, 0.0) + spare)
    )
