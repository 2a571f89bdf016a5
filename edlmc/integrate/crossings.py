"""Crossing detection in the step loop: event values of the active lanes, sign changes after
every step, handed to the locator as :class:`~edlmc.integrate.locator.Crossing` records
(docs/models.md#integration)."""

from __future__ import annotations

from typing import Any

import numpy as np

from .core import Array, BoolArray, IntArray
from .events import Event, crossed, eval_event, eval_value
from .locator import Crossing, PartialStep, Pending
from .stepper import ActiveLanes, StepEnd, rk4_step


class EventWatch:
    """Event values ``g`` (and ``maximum_of`` values ``v``) of the active lanes; detects the
    crossings of each step into :attr:`pending`."""

    def __init__(self, evs: tuple[Event, ...], ctx: Any, n: int, lanes: ActiveLanes,
                 partial: PartialStep = rk4_step) -> None:
        self.evs = evs
        self.ctx = ctx
        self.g = [eval_event(e, lanes.t, lanes.y, ctx, lanes.la) for e in evs]
        self.pending = Pending(evs, n, partial)
        self.v = [eval_value(e, lanes.t, lanes.y, ctx, lanes.la) for e in evs]
        for j, vj in enumerate(self.v):
            if vj is not None:
                vmax = self.pending.vmax[j]
                assert vmax is not None  # an event with a value has a running maximum
                vmax[lanes.pos] = vj
        self.g_new: list[Array] = []
        self.v_new: list[Array | None] = []

    def detect(self, lanes: ActiveLanes, s: StepEnd, it: int,
               ev_n: dict[str, IntArray]) -> BoolArray:
        """Detect the crossings of step ``it`` (now; they are located later, see
        :class:`Pending`); returns the lanes that crossed a terminal event and stop."""
        stopped = np.zeros(lanes.pos.size, dtype=bool)
        self.g_new, self.v_new = [], []
        t_ev, y_ev = s.evaluated()
        for j, e in enumerate(self.evs):
            gn = eval_event(e, t_ev, y_ev, self.ctx, lanes.la)
            vn = eval_value(e, t_ev, y_ev, self.ctx, lanes.la)
            if s.accepted is not None:
                # a rejected lane did not move: its values are those it had
                gn = np.where(s.accepted, gn, self.g[j])
                v_old = self.v[j]
                if vn is not None and v_old is not None:
                    vn = np.where(s.accepted, vn, v_old)
            self.g_new.append(gn)
            self.v_new.append(vn)
            idx = np.flatnonzero(crossed(e, self.g[j], gn) & s.ok)
            if idx.size and not e.terminal:
                # only the first occurrence of a non-terminal event is located; later
                # crossings are counted (root finding them would cost for nothing)
                seen = self.pending.seen[j][lanes.pos[idx]]
                if seen.any():
                    ev_n[e.name][lanes.pos[idx[seen]]] += 1
                    idx = idx[~seen]
            if idx.size == 0:
                continue
            self.pending.add(j, self._crossing(j, idx, lanes, s, it))
            if e.terminal:
                stopped[idx] = True
        return stopped

    def _crossing(self, j: int, idx: IntArray, lanes: ActiveLanes, s: StepEnd,
                  it: int) -> Crossing:
        g, gn, vn = self.g[j], self.g_new[j], self.v_new[j]
        if vn is None:
            bound = np.zeros(idx.size)
        else:
            # a maximum inside the step exceeds the larger end value by at most about
            # h·max|rate| (factor 2 for margin)
            v = self.v[j]
            assert v is not None
            bound = (np.maximum(v[idx], vn[idx]) + 2.0 * s.h[idx]
                     * np.maximum(np.abs(g[idx]), np.abs(gn[idx])))
        assert lanes.k1 is not None
        return Crossing(pos=lanes.pos[idx], step=np.full(idx.size, it, dtype=np.int64),
                        t=lanes.t[idx], y=lanes.y[:, idx], h=s.h[idx], k1=lanes.k1[:, idx],
                        g_a=g[idx], g_b=gn[idx], y_b=s.y[:, idx], lanes=lanes.la[idx],
                        t_full=s.t[idx], bound=bound)

    def note_values(self, pos: IntArray, go_on: BoolArray) -> None:
        """Largest step-end ``maximum_of`` value of the lanes that reach the step end."""
        for j, vn in enumerate(self.v_new):
            if vn is not None:
                vm = self.pending.vmax[j]
                assert vm is not None
                vm[pos[go_on]] = np.maximum(vm[pos[go_on]], vn[go_on])

    def advance(self, keep: BoolArray | None) -> None:
        """Move to the step end, keeping only the ``keep`` lanes (all if None)."""
        if keep is None:
            self.g, self.v = self.g_new, self.v_new
        else:
            self.g = [gn[keep] for gn in self.g_new]
            self.v = [None if vn is None else vn[keep] for vn in self.v_new]
