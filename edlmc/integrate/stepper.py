"""The fixed-step RK4 stepper over the active lanes of a batch (docs/models.md#integration).

Classical RK4 (Hairer, Nørsett & Wanner, *Solving Ordinary Differential Equations I*, 2nd ed.,
§II.1, Table 1.2; Press et al., *Numerical Recipes*, 3rd ed., §17.1, eq. 17.1.3), for a step
of size ``h`` from ``(t, y)``::

    k1 = f(t,       y)
    k2 = f(t + h/2, y + h/2 k1)
    k3 = f(t + h/2, y + h/2 k2)
    k4 = f(t + h,   y + h   k3)
    y(t + h) ≈ y + h/6 (k1 + 2 k2 + 2 k3 + k4)

The derivative at the step end is the next step's ``k1`` (first same as last). Lanes that
finish are retired into :class:`LaneOutputs` and the active set is compacted.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np

from .core import (
    RHS,
    STATUS_NONFINITE,
    STATUS_T_END,
    Array,
    BoolArray,
    IntArray,
)

_ArrayT = TypeVar("_ArrayT", bound=np.ndarray)


def freeze(a: _ArrayT) -> _ArrayT:
    """``a`` made read-only where it owns its data (not a view): what the integrator hands to
    the physics is then never changed after the fact, so a phase's memo
    (:class:`edlmc.phases.dynamics.StateMemo`) can trust it without a copy."""
    if a.base is None and a.flags.writeable:
        a.flags.writeable = False
    return a


def is_frozen(a: np.ndarray) -> bool:
    """Whether ``a`` owns its data and cannot be written (what :func:`freeze` makes of an
    array): it cannot change after the fact, so a cache may keep it by reference (a view
    could still change through its base)."""
    return a.base is None and not a.flags.writeable


class RhsCounter:
    """Per-call evaluation counter wrapping the right-hand side (no global state). The states,
    times and lanes it passes on are frozen (:func:`freeze`): a stage's arrays are read by the
    physics, the events and the observers, never written."""

    __slots__ = ("rhs", "ctx", "calls", "lane_evals")

    def __init__(self, rhs: RHS, ctx: Any) -> None:
        self.rhs = rhs
        self.ctx = ctx
        self.calls = 0
        self.lane_evals = 0

    def __call__(self, t: Array, y: Array, lanes: IntArray) -> Array:
        self.calls += 1
        self.lane_evals += t.size
        dy = np.asarray(self.rhs(freeze(t), freeze(y), self.ctx, freeze(lanes)), dtype=float)
        if dy.shape != y.shape:
            raise ValueError(f"rhs returned shape {dy.shape}, expected {y.shape}")
        return dy


def rk4_step(f: RhsCounter, t: Array, y: Array, h: Array, k1: Array, lanes: IntArray) -> Array:
    """One classical RK4 step of per-lane size ``h`` from ``(t, y)``, given ``k1 = f(t, y)``."""
    hh = 0.5 * h
    th = t + hh
    k2 = f(th, y + hh * k1, lanes)
    k3 = f(th, y + hh * k2, lanes)
    k4 = f(t + h, y + h * k3, lanes)
    return y + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


@dataclass(frozen=True)
class StepEnd:
    """One step of the active lanes: its end time and state, size, whether it is the lane's
    last (lands on ``t_end``), whether the end state is finite, and ``f`` there.

    A step that some lanes rejected (adaptive stepping) also carries the arrays the step-end
    derivative was evaluated on (``t_tried``, ``y_tried``: every lane's tried end) and the
    ``accepted`` mask: the end state of an accepted lane is its tried end, a rejected lane's
    is where it was. Events and observers read the tried arrays (a phase's memoised
    evaluation of them serves), the accepted lanes only."""

    t: Array        # (m,)
    y: Array        # (n_state, m)
    h: Array        # (m,)
    last: BoolArray
    ok: BoolArray
    k_end: Array    # (n_state, m)
    t_tried: Array | None = None
    y_tried: Array | None = None
    accepted: BoolArray | None = None

    def evaluated(self) -> tuple[Array, Array]:
        """The arrays the step-end derivative saw: ``(t, y)``, or the tried ends."""
        if self.t_tried is None or self.y_tried is None:
            return self.t, self.y
        return self.t_tried, self.y_tried


@dataclass
class LaneOutputs:
    """Per-lane results of a batch, filled in as lanes finish."""

    t: Array
    y: Array
    status: IntArray
    steps: IntArray
    ev_t: dict[str, Array]
    ev_y: dict[str, Array]
    ev_n: dict[str, IntArray]

    @classmethod
    def start(cls, t0: Array, y0: Array, names: list[str]) -> LaneOutputs:
        n_state, n = y0.shape
        return cls(t=t0.copy(), y=y0.copy(), status=np.full(n, STATUS_T_END, dtype=np.int64),
                   steps=np.zeros(n, dtype=np.int64),
                   ev_t={k: np.full(n, np.nan) for k in names},
                   ev_y={k: np.full((n_state, n), np.nan) for k in names},
                   ev_n={k: np.zeros(n, dtype=np.int64) for k in names})


@dataclass
class ActiveLanes:
    """The lanes still running, compacted as lanes finish: batch positions ``pos``, current
    ``(t, y)`` and ``k1 = f(t, y)``, step grid ``ts0 + k*h0`` up to ``te`` (``snap``: a
    remainder below it is absorbed into the previous step), lane ids ``la``."""

    pos: IntArray
    t: Array
    y: Array
    ts0: Array
    te: Array
    h0: Array
    snap: Array
    la: IntArray
    k1: Array | None = None

    @classmethod
    def start(cls, pos: IntArray, t0: Array, y0: Array, dt: Array, t_end: Array,
              lanes: IntArray) -> ActiveLanes:
        te, h0 = t_end[pos], dt[pos]
        snap = np.maximum(1e-9 * h0, 4.0 * np.finfo(float).eps * np.abs(te))
        return cls(pos=pos, t=t0[pos], y=y0[:, pos], ts0=t0[pos], te=te, h0=h0, snap=snap,
                   la=lanes[pos])

    def step(self, f: RhsCounter, it: int) -> StepEnd:
        """Step ``it`` of every active lane (the last one shortened to land on ``te``)."""
        t_nom = self.ts0 + it * self.h0
        last = t_nom >= self.te - self.snap
        t_new = np.where(last, self.te, t_nom)
        h = t_new - self.t
        assert self.k1 is not None
        y_new = rk4_step(f, self.t, self.y, h, self.k1, self.la)
        ok = np.asarray(np.isfinite(y_new).all(axis=0))
        # the derivative at the step end is the next step's first stage; evaluated before
        # the events, so a phase that memoises its evaluation serves them from it, and
        # sliced (not recomputed) when lanes retire (each lane's physics is its own)
        k_end = f(t_new, y_new, self.la)
        return StepEnd(t=t_new, y=y_new, h=h, last=last, ok=ok, k_end=k_end)

    def retire(self, s: StepEnd, it: int, stopped: BoolArray, done_ok: BoolArray,
               out: LaneOutputs) -> BoolArray | None:
        """Write the lanes that finished in step ``it`` (reached ``t_end``, became non-finite,
        or crossed a terminal event: ``stopped``, whose state :class:`Pending` fills in) into
        ``out``; return the mask of the lanes that go on, None if all do."""
        fin = done_ok | ~s.ok | stopped
        if not fin.any():
            return None
        fo = done_ok | ~s.ok
        pos = self.pos[fo]
        okf = s.ok[fo]
        out.t[pos] = np.where(okf, s.t[fo], self.t[fo])
        out.y[:, pos] = np.where(okf, s.y[:, fo], self.y[:, fo])
        out.status[pos] = np.where(okf, STATUS_T_END, STATUS_NONFINITE)
        out.steps[pos] = np.where(okf, it, it - 1)
        out.steps[self.pos[stopped]] = it
        return ~fin

    def advance(self, s: StepEnd, keep: BoolArray | None) -> None:
        """Move to the step end, keeping only the ``keep`` lanes (all if None)."""
        if keep is None:
            self.t, self.y, self.k1 = s.t, s.y, s.k_end
            return
        self.pos = self.pos[keep]
        self.t, self.y, self.k1 = s.t[keep], s.y[:, keep], s.k_end[:, keep]
        self.ts0, self.te, self.h0 = self.ts0[keep], self.te[keep], self.h0[keep]
        self.snap, self.la = self.snap[keep], self.la[keep]
