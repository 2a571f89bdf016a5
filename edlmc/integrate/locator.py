"""The crossing locator: event crossings detected in the step loop, located after it
(docs/models.md#integration).

A lane whose event function changed sign during a step has its crossing located
*independently of the step size*: the map ``Φ(τ)`` = "one RK4 step of size τ from the step
start" is a smooth function of τ, and ``g(t + τ, Φ(τ))`` is bracketed on ``τ ∈ (0, h]`` and
solved with a vectorised Illinois (modified regula falsi) iteration (Dahlquist & Björck,
*Numerical Methods*, §6.2; Press et al., *Numerical Recipes*, 3rd ed., §9.2) with bisection
fallback and a small (``tol/16``) nudge off the bracket ends, as in Brent's method, that makes
the bracket collapse below ``event_tol`` (typically 2-3 iterations, error ~``tol/16``). The
reported event time is the bracket end on the *far* side of the crossing (so ``g`` has crossed
there), and the reported state is the RK4 partial step ``Φ(τ)`` to that time, i.e. as accurate
as an ordinary RK4 step, not an interpolant. Stage ``k1`` is shared with the full step, so each
iteration costs three right-hand-side evaluations, on the crossing lanes only.

Crossings are located after the step loop, all crossings of an event in one vectorised call:
the right-hand side and events depend only on ``(t, y, ctx, lanes)`` (``ctx`` is not changed
while a batch integrates), so the result is the same, bitwise, as locating them in the step
(the iteration is element-wise per lane); locating per step cost a fixed numpy overhead per
step on a handful of lanes.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from .core import Array, IntArray, MaskedStepCallback, Maxima
from .events import Event, eval_event
from .recorder import Recorder
from .stepper import LaneOutputs, RhsCounter, rk4_step

#: ``Φ(τ)``: the state one partial step of size τ from the step start (the stepper's own
#: formula: :func:`~edlmc.integrate.stepper.rk4_step` or
#: :func:`~edlmc.integrate.dopri.dp5_partial`)
PartialStep = Callable[[RhsCounter, Array, Array, Array, Array, IntArray], Array]


@dataclass(frozen=True)
class Crossing:
    """What bracketed the crossings of one event by ``k`` lanes: batch positions, step index,
    the step start ``(t, y, k1)``, step size ``h``, event values at the step ends ``g_a``/
    ``g_b`` (opposite signs, ``g_a != 0``), full-step state ``y_b`` and time ``t_full``, lane
    ids, and (``maximum_of`` events) the bound on the value of a maximum inside the step."""

    pos: IntArray      # (k,)
    step: IntArray     # (k,)
    t: Array           # (k,)
    y: Array           # (n_state, k)
    h: Array
    k1: Array          # (n_state, k)
    g_a: Array
    g_b: Array
    y_b: Array         # (n_state, k)
    lanes: IntArray
    t_full: Array
    bound: Array

    @classmethod
    def concat(cls, parts: list[Crossing]) -> Crossing:
        return cls(**{f.name: np.concatenate([getattr(p, f.name) for p in parts], axis=-1)
                      for f in fields(cls)})

    def take(self, sel: np.ndarray) -> Crossing:
        return Crossing(**{f.name: getattr(self, f.name)[..., sel] for f in fields(self)})


@dataclass(frozen=True)
class Located:
    """Located crossings of one event: batch positions, step index, partial step ``tau``,
    event time and state ``(n_state, k)``, lane ids."""

    pos: IntArray
    step: IntArray
    tau: Array
    t: Array
    y: Array
    lanes: IntArray


def locate(f: RhsCounter, ev: Event, ctx: Any, c: Crossing, tol: float,
           max_iter: int, partial: PartialStep = rk4_step) -> tuple[Array, Array]:
    """Locate ``g(t + τ, Φ(τ)) = 0`` for ``τ ∈ (0, h]`` on the crossing lanes.

    ``Φ(τ)`` is a step of the integrator's method (``partial``; RK4 by default) of size τ
    from ``(c.t, c.y)`` (``c.k1`` given). Vectorised Illinois
    iteration with bisection fallback; each lane iterates until its bracket is shorter than
    ``tol`` (or ``g`` is exactly zero), independently of the others. Returns ``τ`` (far side of
    the crossing) and the state ``Φ(τ)``.
    """
    t, y, h, k1, lanes = c.t, c.y, c.h, c.k1, c.lanes
    a = np.zeros_like(h)
    b = h.copy()
    fa = c.g_a.copy()
    fb = c.g_b.copy()
    yb = c.y_b.copy()
    sa = np.sign(c.g_a)
    side = np.zeros(h.shape, dtype=np.int8)  # +1: last update moved b, -1: moved a
    half = tol / 16.0  # nudge: the bracket collapses to ~tol/16 once the secant converges
    todo = np.flatnonzero(b - a > tol)
    for _ in range(max_iter):
        if todo.size == 0:
            break
        a_, b_, fa_, fb_ = a[todo], b[todo], fa[todo], fb[todo]
        x = b_ - fb_ * (b_ - a_) / (fb_ - fa_)
        use_bisect = ~np.isfinite(x) | (x <= a_) | (x >= b_)
        x = np.where(use_bisect, 0.5 * (a_ + b_), x)
        x = np.minimum(np.maximum(x, a_ + half), b_ - half)
        tt = t[todo]
        ll = lanes[todo]
        yc = partial(f, tt, y[:, todo], x, k1[:, todo], ll)
        gc = eval_event(ev, tt + x, yc, ctx, ll)
        left = gc * sa[todo] <= 0.0  # root in (a, x]; a NaN value counts as "not yet crossed"
        li, ri = todo[left], todo[~left]
        b[li] = x[left]
        fb[li] = gc[left]
        yb[:, li] = yc[:, left]
        fa[li] = np.where(side[li] == 1, 0.5 * fa[li], fa[li])
        side[li] = 1
        a[ri] = x[~left]
        fa[ri] = gc[~left]
        fb[ri] = np.where(side[ri] == -1, 0.5 * fb[ri], fb[ri])
        side[ri] = -1
        todo = todo[(b[todo] - a[todo] > tol) & (gc != 0.0)]
    return b, yb


class Pending:
    """Event crossings detected during the step loop, located together after it.

    A lane that crossed a terminal event left the loop at that step; :meth:`resolve` fills in
    its stopping event, time, state, its ``on_step`` call and its final recorded row.
    """

    def __init__(self, evs: tuple[Event, ...], n: int, partial: PartialStep = rk4_step) -> None:
        self.evs = evs
        self.partial = partial
        self.groups: list[list[Crossing]] = [[] for _ in evs]
        #: lanes whose first crossing of a non-terminal event is pending or recorded
        self.seen = [np.zeros(n, dtype=bool) for _ in evs]
        #: per ``maximum_of`` event: the largest step-end value of each lane
        self.vmax = [np.full(n, -np.inf) if e.maximum_of is not None else None for e in evs]
        #: per ``maximum_of`` event: crossings seen (located or not)
        self.crossings = [np.zeros(n, dtype=np.int64) for _ in evs]

    def add(self, j: int, c: Crossing) -> None:
        self.groups[j].append(c)
        e = self.evs[j]
        if e.maximum_of is not None:
            self.crossings[j][c.pos] += 1
        elif not e.terminal:
            self.seen[j][c.pos] = True

    def located(self, f: RhsCounter, ctx: Any, tol: float, max_iter: int) -> list[Located | None]:
        """Locate every pending crossing, one vectorised call per event."""
        out: list[Located | None] = []
        for j, (e, grp) in enumerate(zip(self.evs, self.groups, strict=True)):
            c = Crossing.concat(grp) if grp else None
            if c is not None and e.maximum_of is not None:
                # only the maxima that can beat the lane's largest step-end value
                vmax = self.vmax[j]
                assert vmax is not None
                c = c.take(c.bound >= vmax[c.pos])
            if c is None or c.pos.size == 0:
                out.append(None)
                continue
            tau, yev = locate(f, e, ctx, c, tol, max_iter, self.partial)
            t_ev = np.where(tau == c.h, c.t_full, c.t + tau)
            out.append(Located(c.pos, c.step, tau, t_ev, yev, c.lanes))
        return out

    def resolve(self, f: RhsCounter, ctx: Any, tol: float, max_iter: int, out: LaneOutputs,
                on_step: MaskedStepCallback | None, rec: Recorder | None,
                lane_ids: IntArray) -> dict[str, Maxima]:
        """Locate, pick each stopped lane's terminal event, fill ``out`` in place; returns
        :attr:`BatchResult.event_all`."""
        located = self.located(f, ctx, tol, max_iter)
        stop_tau, stop_ev = self._stops(located, out)
        maxima = self._log(located, out, ctx, stop_tau, stop_ev >= 0)
        idx = np.flatnonzero(stop_ev >= 0)
        out.status[idx] = stop_ev[idx]
        if idx.size == 0:
            return maxima
        t_s, y_s = out.t[idx], out.y[:, idx]
        if on_step is not None:
            on_step(t_s, y_s, ctx, lane_ids[idx], None)
        if rec is not None:
            for s in np.unique(out.steps[idx]):
                k = out.steps[idx] == s
                rec.add(idx[k], int(s), t_s[k], y_s[:, k])
        return maxima

    def _stops(self, located: list[Located | None], out: LaneOutputs) -> tuple[Array, IntArray]:
        """Each lane's earliest terminal event (ties: the lower index), its time and state
        written to ``out``; returns the partial step to it and its index (-1: none)."""
        n = out.status.size
        stop_tau = np.full(n, np.inf)
        stop_ev = np.full(n, -1, dtype=np.int64)
        for j, (e, loc) in enumerate(zip(self.evs, located, strict=True)):
            if loc is None or not e.terminal:
                continue
            pos = loc.pos
            better = loc.tau < stop_tau[pos]
            stop_tau[pos[better]] = loc.tau[better]
            stop_ev[pos[better]] = j
            out.t[pos[better]] = loc.t[better]
            out.y[:, pos[better]] = loc.y[:, better]
        return stop_tau, stop_ev

    def _log(self, located: list[Located | None], out: LaneOutputs, ctx: Any, stop_tau: Array,
             stopped: np.ndarray) -> dict[str, Maxima]:
        """Record the crossings that happened (up to a lane's terminal event) in ``out``'s
        event arrays; returns the located maxima of ``maximum_of`` events."""
        n_state = out.y.shape[0]
        maxima = {e.name: Maxima(np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros((n_state, 0)))
                  for e in self.evs if e.maximum_of is not None}
        for j, (e, loc) in enumerate(zip(self.evs, located, strict=True)):
            if e.maximum_of is not None:
                out.ev_n[e.name] += self.crossings[j]
            if loc is None:
                continue
            pos = loc.pos
            # a crossing in a lane's stopping step counts only up to its terminal event
            happened = (~(stopped[pos] & (loc.step == out.steps[pos]))
                        | (loc.tau <= stop_tau[pos]))
            sel, t_sel, y_sel = pos[happened], loc.t[happened], loc.y[:, happened]
            if e.maximum_of is not None:
                maxima[e.name] = Maxima(sel, t_sel, y_sel)
                _log_largest(e, ctx, out, sel, t_sel, y_sel, loc.lanes[happened])
                continue
            first = np.isnan(out.ev_t[e.name][sel])
            out.ev_t[e.name][sel[first]] = t_sel[first]
            out.ev_y[e.name][:, sel[first]] = y_sel[:, first]
            np.add.at(out.ev_n[e.name], sel, 1)
        return maxima


def _log_largest(e: Event, ctx: Any, out: LaneOutputs, sel: IntArray, t_sel: Array,
                 y_sel: Array, lanes: IntArray) -> None:
    """The event of each lane: its located maximum with the largest value."""
    assert e.maximum_of is not None
    v = np.asarray(e.maximum_of(t_sel, y_sel, ctx, lanes), dtype=float)
    o = np.lexsort((v, sel))
    top = np.ones(o.size, dtype=bool)
    top[:-1] = sel[o][1:] != sel[o][:-1]
    k = o[top]
    out.ev_t[e.name][sel[k]] = t_sel[k]
    out.ev_y[e.name][:, sel[k]] = y_sel[:, k]
