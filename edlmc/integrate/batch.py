"""Batch fixed-step RK4 with event location: the step loop composing the stepper, the crossing
detector, the recorder and the locator (docs/models.md#integration).

A *batch* is a state array of shape ``(n_state, n)``: one column ("lane") per Monte Carlo case.
Lanes are never mixed: the integrator uses only element-wise operations per lane and
reductions along the *state* axis, and every per-lane decision (step size, event bracketing,
stopping) depends only on that lane's values. The same lane run alone or inside a batch of any
size therefore gives bitwise-identical results, *provided the right-hand side and event
functions are element-wise per lane too* (no sums or matrix products across the lane axis).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .core import (
    RHS,
    STATUS_MAX_STEPS,
    STATUS_NONFINITE,
    Array,
    BatchResult,
    BoolArray,
    IntArray,
    MaskedStepCallback,
    StepCallback,
    as_masked,
    lane_ids,
    lane_vector,
)
from .crossings import EventWatch
from .dopri import AdaptiveControl, AdaptiveLanes, dp5_partial
from .events import Event, check_events
from .locator import PartialStep
from .recorder import Recorder
from .stepper import ActiveLanes, LaneOutputs, RhsCounter, rk4_step


@dataclass(frozen=True)
class BatchProblem:
    """A batch to integrate, normalised: ``t0``, ``dt``, ``t_end`` and ``lanes`` are ``(n,)``,
    ``y0`` is ``(n_state, n)``; see :func:`rk4_batch` for their meaning."""

    rhs: RHS
    t0: Array
    y0: Array
    dt: Array
    t_end: Array
    events: tuple[Event, ...]
    ctx: Any
    lanes: IntArray

    @classmethod
    def of(cls, rhs: RHS, t0: ArrayLike, y0: ArrayLike, dt: ArrayLike, t_end: ArrayLike,
           events: Sequence[Event] = (), ctx: Any = None,
           lanes: ArrayLike | None = None) -> BatchProblem:
        """Check and normalise the inputs (scalars broadcast to every lane)."""
        y0a = np.array(y0, dtype=float)
        if y0a.ndim == 1:
            y0a = y0a[:, None]
        if y0a.ndim != 2:
            raise ValueError(f"y0 must have shape (n_state, n), got {y0a.shape}")
        n = y0a.shape[1]
        t0a = lane_vector(t0, n, "t0")
        tea = lane_vector(t_end, n, "t_end")
        dta = lane_vector(dt, n, "dt")
        if not np.all(np.isfinite(dta) & (dta > 0.0)):
            raise ValueError("dt must be finite and > 0")
        return cls(rhs=rhs, t0=t0a, y0=y0a, dt=dta, t_end=tea, events=check_events(events),
                   ctx=ctx, lanes=lane_ids(lanes, n))


@dataclass(frozen=True)
class StepOptions:
    """Options of :func:`integrate_batch`; see :func:`rk4_batch` for their meaning."""

    max_steps: int = 10**6
    record_every: int = 0
    record_lanes: BoolArray | None = None
    event_tol: float = 1e-6
    max_event_iter: int = 100
    #: None: fixed-step RK4 at ``dt``; else Dormand–Prince 5(4) with this error control and
    #: ``dt`` as each lane's first trial step (:mod:`edlmc.integrate.dopri`)
    adaptive: AdaptiveControl | None = None

    def __post_init__(self) -> None:
        if not self.event_tol > 0.0:
            raise ValueError("event_tol must be > 0")
        if self.record_every < 0:
            raise ValueError("record_every must be >= 0")


def rk4_batch(rhs: RHS, t0: ArrayLike, y0: ArrayLike, dt: ArrayLike, t_end: ArrayLike,
              events: Sequence[Event] = (), ctx: Any = None, lanes: ArrayLike | None = None, *,
              max_steps: int = 10**6, record_every: int = 0,
              record_lanes: ArrayLike | None = None,
              on_step: StepCallback | None = None, step_mask: bool = False,
              event_tol: float = 1e-6, max_event_iter: int = 100,
              adaptive: AdaptiveControl | None = None) -> BatchResult:
    """Integrate a batch of lanes with fixed-step classical RK4 (or, with ``adaptive``,
    Dormand–Prince 5(4) with per-lane step control) and event location.

    Parameters
    ----------
    rhs
        ``rhs(t (m,), y (n_state, m), ctx, lanes (m,)) -> dy/dt (n_state, m)``; called only on
        the active lanes, ``lanes`` holding their indices into the original batch (entries of
        the ``lanes`` argument).
    t0, t_end
        Start and end time, scalars or ``(n,)`` arrays (lanes may start and end at different
        times). Lanes with ``t0 >= t_end`` take no step (status -1).
    y0
        Initial state ``(n_state, n)`` (a 1-D array is one lane).
    dt
        Fixed step [s], scalar (or an ``(n,)`` array of per-lane steps). Lane times are
        ``t0 + k*dt`` (no accumulated round-off); the last step is shortened to land exactly on
        ``t_end`` (a remainder below ``1e-9 dt`` is absorbed into the previous step).
    events
        :class:`Event` sequence, evaluated after every step; crossings located to better than
        ``event_tol`` seconds (see :mod:`edlmc.integrate.locator`). If several terminal events
        cross in the same step the earliest stops the lane (ties: the lower index); non-terminal
        events up to that time are recorded, later ones are not.
    ctx
        Passed through to ``rhs``, event functions and ``on_step``.
    lanes
        ``(n,)`` int lane indices handed to the callbacks; default ``arange(n)``.
    max_steps
        Lanes still running after this many steps stop with status -3.
    record_every
        ``k > 0`` records every ``k``-th step plus the initial and final state of each lane into
        :attr:`BatchResult.samples` (:class:`Samples`); 0 records nothing. With ``adaptive``:
        every accepted step, and inside longer steps the points ``t0 + j·k·dt`` by cubic
        Hermite interpolation (samples only), so samples are never further apart than the
        fixed-step ones would be.
    record_lanes
        Optional ``(n,)`` bool mask: record only these lanes (the samples' columns are the
        recorded lanes in batch order), so a few kept trajectories of a large batch cost memory
        for those lanes only.
    on_step
        With ``step_mask=True``, the one signature of :class:`MaskedStepCallback`:
        ``on_step(t, y, ctx, lanes, mask)`` with the step-end arrays of all the lanes that took
        the step (the very arrays the event functions saw, so a phase's memoised step-end
        evaluation serves it) and ``mask``, the bool mask of the lanes that go on (None: all).
        With ``step_mask=False`` (default), ``on_step(t, y, ctx, lanes)`` gets those lanes
        only. The lanes stopped by a terminal event are passed their located event state in
        one last call after the step loop. The initial state is not passed. Must not modify
        its arguments.
    adaptive
        :class:`~edlmc.integrate.dopri.AdaptiveControl`: step each lane with Dormand–Prince
        5(4) under this error control instead, ``dt`` being its first trial step; lane times
        are then each lane's own, and events are located on the Dormand–Prince partial step.
    event_tol
        Event time tolerance [s] (bracket width of the root finder).
    max_event_iter
        Iteration cap of the root finder (not reached in practice: each iteration shrinks the
        bracket by at least ``event_tol/16``).

    Floating-point warnings (overflow, invalid) are silenced inside the integrator: non-finite
    states are detected and reported per lane (status -2; ``t``/``y`` then hold the lane's last
    finite state), and never affect other lanes.
    """
    problem = BatchProblem.of(rhs, t0, y0, dt, t_end, events, ctx, lanes)
    n = problem.y0.shape[1]
    keep = None if record_lanes is None else np.asarray(record_lanes, dtype=bool).reshape(n)
    opts = StepOptions(max_steps=max_steps, record_every=record_every, record_lanes=keep,
                       event_tol=event_tol, max_event_iter=max_event_iter, adaptive=adaptive)
    return integrate_batch(problem, opts, as_masked(on_step, step_mask))


def integrate_batch(p: BatchProblem, opts: StepOptions = StepOptions(),
                    on_step: MaskedStepCallback | None = None) -> BatchResult:
    """:func:`rk4_batch` on a normalised problem: step, detect crossings, observe, record and
    retire lanes until none is left; then locate the crossings (see the module docstring)."""
    n_state, n = p.y0.shape
    f = RhsCounter(p.rhs, p.ctx)
    out = LaneOutputs.start(p.t0, p.y0, [e.name for e in p.events])
    rec = None
    if opts.record_every > 0:
        spacing = None if opts.adaptive is None else opts.record_every * p.dt
        rec = Recorder(n, n_state, opts.record_every, opts.record_lanes, spacing)
        rec.add(np.arange(n), 0, p.t0, p.y0)
    with np.errstate(all="ignore"):
        finite0 = np.isfinite(p.y0).all(axis=0) & np.isfinite(p.t0) & ~np.isnan(p.t_end)
        out.status[~finite0] = STATUS_NONFINITE
        act = np.flatnonzero(finite0 & (p.t0 < p.t_end))
        lanes, partial = _start_lanes(p, act, opts.adaptive)
        watch = EventWatch(p.events, p.ctx, n, lanes, partial)
        it = 0
        lanes.k1 = f(lanes.t, lanes.y, lanes.la) if act.size else None
        while lanes.pos.size and it < opts.max_steps:
            it += 1
            s = lanes.step(f, it)
            stopped = watch.detect(lanes, s, it, out.ev_n)
            # a lane that crossed a terminal event stops in this step; its final state (the
            # located event state) is filled in by Pending.resolve after the loop
            go_on = s.ok & ~stopped
            watch.note_values(lanes.pos, go_on)
            if on_step is not None:
                # observed where the events were (a rejected lane, which did not move, is not)
                seen = go_on if s.accepted is None else go_on & s.accepted
                if seen.any():
                    on_step(*s.evaluated(), p.ctx, lanes.la, None if seen.all() else seen)
            done_ok = go_on & s.last
            if rec is not None:
                rec.after_step(it, lanes, s, go_on, done_ok)
            keep = lanes.retire(s, it, stopped, done_ok, out)
            watch.advance(keep)
            lanes.advance(s, keep)
        if lanes.pos.size:  # max_steps reached
            _stop_running(lanes, it, out, rec)
        event_all = watch.pending.resolve(f, p.ctx, opts.event_tol, opts.max_event_iter, out,
                                          on_step, rec, p.lanes)
    return BatchResult(t=out.t, y=out.y, status=out.status, event_t=out.ev_t, event_y=out.ev_y,
                       samples=rec.pack() if rec is not None else None, n_steps=it,
                       event_count=out.ev_n, steps=out.steps, lanes=p.lanes,
                       n_rhs_calls=f.calls, n_rhs_lane_evals=f.lane_evals, event_all=event_all)


def _start_lanes(p: BatchProblem, act: IntArray, adaptive: AdaptiveControl | None
                 ) -> tuple[ActiveLanes, PartialStep]:
    """The active lanes of the chosen method, and the partial step its locator uses."""
    if adaptive is None:
        return ActiveLanes.start(act, p.t0, p.y0, p.dt, p.t_end, p.lanes), rk4_step
    return (AdaptiveLanes.start_adaptive(act, p.t0, p.y0, p.dt, p.t_end, p.lanes, adaptive),
            dp5_partial)


def _stop_running(lanes: ActiveLanes, it: int, out: LaneOutputs, rec: Recorder | None) -> None:
    """The lanes still running after ``max_steps`` steps end with status -3."""
    out.t[lanes.pos] = lanes.t
    out.y[:, lanes.pos] = lanes.y
    out.status[lanes.pos] = STATUS_MAX_STEPS
    out.steps[lanes.pos] = it
    if rec is not None and it % rec.every != 0:
        rec.add(lanes.pos, it, lanes.t, lanes.y)
