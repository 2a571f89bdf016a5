"""Phase executive: runs an ordered list of phases over a batch of cases.

Each :class:`Phase` supplies its right-hand side, its exit events (go on to the next phase),
failure events (the case ends with an outcome of docs/architecture.md#outcomes) and logged
non-terminal events, a transition applied on entry (mass drop, aero change), and per-step
observables used for peak metrics. The executive integrates each phase for the lanes that reached it
(with the batch RK4 path or, for tests and benchmarks, the one-case-at-a-time ``solve_ivp``
reference), logs events in the vocabulary of :mod:`edlmc.vocabulary` (docs/architecture.md#events)
and fills outcomes and metrics (docs/architecture.md#outcomes, #case-table).
One code path serves one case and 10^5 cases.

The executive knows no physics (docs/architecture.md#data-flow): it imports nothing from
``edlmc.phases``; the chain builder (:func:`edlmc.simulation.make_executive`) injects the event
recorder and the finaliser, and every phase declares what it emits
(:meth:`Phase.declares`), checked against the vocabulary when the chain is built, and the state
blocks it integrates (:attr:`Phase.state_blocks`), from which the executive allocates the rows
of the state array (:class:`~edlmc.state.StateLayout`, docs/architecture.md#phases).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass, field
from enum import IntEnum
from functools import cached_property
from typing import Any, Protocol, TypedDict

import numpy as np
from numpy.typing import NDArray

from . import integrate
from . import vocabulary as vocab
from .integrate import BoolArray, IntArray
from .state import StateBlock, StateLayout

Array = NDArray[np.float64]

#: Event vocabulary (docs/architecture.md#events; the source is :mod:`edlmc.vocabulary`).
EVENT_NAMES = vocab.names(vocab.EVENTS)

#: Outcomes (docs/architecture.md#outcomes): success or the first failure.
OUTCOMES = vocab.names(vocab.OUTCOMES)

#: Fields of each event record (docs/architecture.md#events).
EVENT_FIELDS = vocab.names(vocab.EVENT_FIELDS)

#: The event logged for every case when the chain starts.
START_EVENT = "entry_interface"


class StopStatus(IntEnum):
    """Why the integrator stopped a lane (:class:`edlmc.integrate.BatchResult` ``status``;
    values >= 0 are the index of the terminal event that fired)."""

    T_END = integrate.STATUS_T_END
    NONFINITE = integrate.STATUS_NONFINITE
    MAX_STEPS = integrate.STATUS_MAX_STEPS


class Context(Protocol):
    """What the executive needs of the per-case context (the phases'
    :class:`~edlmc.phases.dynamics.CaseContext`): event times and metrics by name."""

    event_t: dict[str, Array]
    metrics: dict[str, Array]


CaseContext = Any  # the phases' context; the executive only uses the :class:`Context` part

#: ``recorder(t, y, ctx, lanes)``: the event-record fields (:data:`EVENT_FIELDS`) at states
#: ``y`` of ``lanes`` (docs/architecture.md#events); injected by the chain builder.
Recorder = Callable[[Array, Array, Any, IntArray], dict[str, Array]]
#: ``finaliser(failure_detail, validity_flags, peaks)``: annotates the cases in place from the
#: running maxima of the observables (e.g. the model-validity guards).
Finaliser = Callable[[NDArray[np.object_], NDArray[np.object_], dict[str, Array]], None]


@dataclass(frozen=True)
class PhaseEvent:
    """An event of a phase and what the executive does when it fires.

    ``kind``: ``"exit"`` (the lane moves to the next phase), ``"failure"`` (the lane ends with
    ``outcome``), ``"end"`` (the lane ends, outcome unchanged) or ``"record"`` (non-terminal,
    logged). ``log_as`` is the vocabulary name logged for it (None: internal event).
    ``detail`` describes the crossed limit for failures.
    """

    event: integrate.Event
    kind: str
    log_as: str | None = None
    outcome: str | None = None
    detail: str = ""


class Phase:
    """Base class of a trajectory phase. Subclasses override the hooks they need."""

    name: str = "phase"
    #: fixed RK4 step [s]; with a :meth:`step_control`, the first trial step
    dt: float = 0.1
    #: the state blocks the phase reads and integrates (docs/architecture.md#phases). The
    #: executive allocates the state's rows from the blocks of every phase of its chain, in
    #: declaration order (:class:`~edlmc.state.StateLayout`), and integrates for the phase the
    #: rows from 0 through its last block (rows of other blocks inside them keep a zero rate
    #: unless the phase sets one). A phase that declares none integrates the whole state.
    state_blocks: tuple[StateBlock, ...] = ()
    #: longest the phase may last [s]; reaching it ends the lane as ``numerical``
    max_duration_s: float = 3600.0
    #: what the phase emits (docs/architecture.md#events, #outcomes): vocabulary names of the
    #: events it logs, the outcomes it can end a case with, the metrics it stores in
    #: ``ctx.metrics``; the chain is validated against :mod:`edlmc.vocabulary` when built
    emits_events: tuple[str, ...] = ()
    emits_outcomes: tuple[str, ...] = ()
    emits_metrics: tuple[str, ...] = ()

    @cached_property
    def layout(self) -> StateLayout:
        """Where the phase finds its blocks in ``y`` (``y[self.layout.omega]``): the chain's
        layout once an executive has bound the phase (:meth:`bind`), else, for a phase used on
        its own, a layout of its own blocks."""
        return StateLayout(self.state_blocks)

    def bind(self, layout: StateLayout) -> None:
        """Read the state rows from ``layout`` (the chain's), which must hold the phase's
        blocks as declared."""
        for b in self.state_blocks:
            if b.name not in layout or layout.block(b.name) != b:
                raise ValueError(f"phase {self.name!r}: state block {b.name!r} is not in "
                                 f"the layout {layout!r} as declared")
        self.__dict__["layout"] = layout  # a plain attribute: no per-step cost

    def declares(self) -> vocab.Declaration:
        """The phase's :class:`~edlmc.vocabulary.Declaration` (from the ``emits_*``
        attributes)."""
        return vocab.Declaration(tuple(self.emits_events), tuple(self.emits_outcomes),
                                 tuple(self.emits_metrics))

    def step_control(self) -> integrate.AdaptiveControl | None:
        """None: fixed-step RK4 at :attr:`dt`; else the error control of the adaptive
        Dormand–Prince 5(4) stepper (docs/models.md#integration), read when the phase is
        integrated (after :meth:`bind`, so it may name the layout's rows)."""
        return None

    def rhs(self, t: Array, y: Array, ctx: CaseContext, lanes: IntArray) -> Array:
        raise NotImplementedError

    def events(self, ctx: CaseContext) -> Sequence[PhaseEvent]:
        return ()

    def enter(self, t: Array, y: Array, ctx: CaseContext, lanes: IntArray) -> Array:
        """Transition applied to the lanes entering the phase; returns the (new) state.

        ``y`` holds every row of the executive's state array (not only this phase's prefix)."""
        return y

    def observe(self, t: Array, y: Array, ctx: CaseContext, lanes: IntArray) -> dict[str, Array]:
        """Per-step observables whose maxima become metrics (name -> (m,) array)."""
        return {}

    def check_on_entry(self, t: Array, y: Array, ctx: CaseContext,
                       lanes: IntArray) -> list[tuple[BoolArray, str, str]]:
        """Soft checks on entry: list of (failed mask, outcome, detail). The case keeps flying
        but its outcome becomes the first failure."""
        return []

    def finish(self, res: RunResult, ctx: CaseContext) -> dict[str, Array]:
        """Metrics computed once at the end of the run from the result (final state by block
        name, events): name -> (n,) array, each declared in :attr:`emits_metrics`. A finish
        inherited by several phases of a chain (a phase family) runs once, on the first of
        them (:meth:`Executive.finish`)."""
        return {}


class TrajectoryPart(TypedDict):
    """The samples one phase recorded (an entry of :attr:`RunResult.trajectory`)."""

    phase: str
    #: the case (lane) of each sample column
    lanes: IntArray
    samples: integrate.Samples


@dataclass
class RunResult:
    """Per-case results of a batch run (arrays over cases)."""

    outcome: NDArray[np.object_]
    failure_detail: NDArray[np.object_]
    failure_phase: NDArray[np.object_]
    events: dict[str, dict[str, Array]]
    metrics: dict[str, Array]
    final_t: Array
    final_y: Array
    trajectory: list[TrajectoryPart] = field(default_factory=list)
    #: internal (non-vocabulary) events such as the terminal-speed gate, same layout as events
    internal_events: dict[str, dict[str, Array]] = field(default_factory=dict)
    #: rows of ``final_y`` (and of the recorded samples) by block name
    layout: StateLayout = field(default_factory=StateLayout)
    #: per case: comma-separated keys of the model-validity guards it tripped
    #: (:mod:`edlmc.phases.guards`; their messages are appended to ``failure_detail``)
    validity_flags: NDArray[np.object_] | None = None
    #: cost of each phase: name, lanes, steps, rhs_calls, rhs_lane_evals, wall_s (profiling)
    phase_stats: list[dict[str, Any]] = field(default_factory=list)

    @property
    def n(self) -> int:
        return int(self.outcome.shape[0])


class _PeakTracker:
    """Running maxima of per-step observables; for those in ``with_state`` (the located peak
    events) also the time and state at the maximum."""

    def __init__(self, n: int, n_state: int, with_state: Collection[str] = ()):
        self.n, self.n_state = n, n_state
        self.with_state = frozenset(with_state)
        self.value: dict[str, Array] = {}
        self.t: dict[str, Array] = {}
        self.y: dict[str, Array] = {}

    def update(self, obs: dict[str, Array], t: Array, y: Array, lanes: IntArray,
               repeated: bool = False) -> None:
        """Fold samples into the running maxima; ``repeated``: a lane may occur several times
        in ``lanes`` (located maxima), so each lane's largest sample is kept."""
        y = y[: self.n_state]
        for name, val in obs.items():
            if name not in self.value:
                self.value[name] = np.full(self.n, -np.inf)
                if name in self.with_state:
                    self.t[name] = np.full(self.n, np.nan)
                    self.y[name] = np.full((self.n_state, self.n), np.nan)
            cur = self.value[name][lanes]
            better = val > cur
            if repeated and lanes.size > 1:
                # several samples of one lane (located maxima): keep each lane's largest
                o = np.lexsort((val, lanes))
                last = np.ones(o.size, dtype=bool)
                last[:-1] = lanes[o][1:] != lanes[o][:-1]
                keep = np.zeros(lanes.size, dtype=bool)
                keep[o[last]] = True
                better &= keep
            if np.any(better):
                idx = lanes[better]
                self.value[name][idx] = val[better]
                if name in self.with_state:
                    self.t[name][idx] = t[better]
                    self.y[name][:, idx] = y[:, better]


IntegratorName = str


class Executive:
    """Runs ``phases`` in order over a batch (docs/architecture.md#data-flow, #state-and-batches,
    #events, #outcomes).

    ``integrator``: ``"rk4"`` (the batch path) or ``"reference"`` (scipy ``solve_ivp`` DOP853,
    rtol 1e-10, one case at a time; the accuracy oracle).
    """

    def __init__(self, phases: Sequence[Phase], peak_events: dict[str, str] | None = None,
                 metric_from_peaks: dict[str, tuple[str, float]] | None = None, *,
                 recorder: Recorder, finaliser: Finaliser | None = None,
                 peak_blocks: Sequence[StateBlock] = ()):
        self.phases = list(phases)
        #: the state's rows, from the blocks every phase declares (docs/architecture.md#phases);
        #: a block declared differently by two phases is a StateLayoutError here
        self.layout = StateLayout(b for p in self.phases for b in p.state_blocks)
        for p in self.phases:
            p.bind(self.layout)
        #: observable name -> vocabulary event logged at its maximum
        self.peak_events = dict(peak_events or {})
        #: metric name -> (observable, scale factor)
        self.metric_from_peaks = dict(metric_from_peaks or {})
        #: event records come from the chain builder (the executive knows no physics)
        self.recorder = recorder
        self.finaliser = finaliser
        #: state blocks kept with each running maximum (the event recorder reads them; none:
        #: the whole state)
        self.peak_blocks = tuple(peak_blocks)
        self._validate()

    def _validate(self) -> None:
        """Build-time check against :mod:`edlmc.vocabulary` (docs/architecture.md#events,
        #outcomes): every declared name, peak event and peak metric must be in the vocabulary;
        a :class:`~edlmc.vocabulary.VocabularyError` names the phase and the name."""
        vocab.validate_chain((p.name, p.declares()) for p in self.phases)
        vocab.validate_names("the executive", "event", [START_EVENT])
        vocab.validate_names("the executive's peak events", "event", self.peak_events.values())
        vocab.validate_names("the executive's peak metrics", "metric", self.metric_from_peaks)

    def _declared_specs(self, phase: Phase, ctx: Any) -> list[PhaseEvent]:
        """The phase's events, each checked against what the phase declared."""
        decl = phase.declares()
        specs = list(phase.events(ctx))
        for spec in specs:
            vocab.check_emitted(phase.name, decl, "event", spec.log_as)
            if spec.kind == "failure":
                vocab.check_emitted(phase.name, decl, "outcome", spec.outcome or "numerical")
        return specs

    def _check_metrics(self, ctx: Context) -> None:
        """Every metric the phases stored in ``ctx.metrics`` was declared by one of them."""
        declared = {m for p in self.phases for m in p.declares().metrics}
        for name in ctx.metrics:
            if not vocab.is_internal(name) and name not in declared:
                vocab.validate_names("a phase of the chain", "metric", [name])
                raise vocab.VocabularyError(
                    f"metric {name!r} was stored by a phase that does not declare it "
                    f"(declared by the chain: {', '.join(sorted(declared)) or 'none'})")

    def run(self, t0: Array, y0: Array, ctx: CaseContext, integrator: IntegratorName = "rk4",
            record_every: int = 0, reference_options: dict[str, Any] | None = None,
            record_lanes: BoolArray | None = None, finish: bool = True) -> RunResult:
        """Fly the batch; ``record_every=k`` records every k-th step of the cases in
        ``record_lanes`` (bool over cases; default all) into :attr:`RunResult.trajectory`.
        ``finish=False`` leaves the phases' :meth:`finish` metrics to a later
        :meth:`finish` call (a caller that adds events first)."""
        n = y0.shape[1]
        t = np.asarray(np.broadcast_to(np.asarray(t0, dtype=float), (n,)), dtype=float).copy()
        n_rows = max(y0.shape[0], self.layout.size)
        y = np.zeros((n_rows, n))
        y[: y0.shape[0]] = y0
        lanes_all = np.arange(n, dtype=np.int64)
        outcome = np.full(n, "success", dtype=object)
        detail = np.full(n, "", dtype=object)
        failure_phase = np.full(n, "", dtype=object)
        events: dict[str, dict[str, Array]] = {}
        peaks = _PeakTracker(n, self.layout.extent(self.peak_blocks) if self.peak_blocks
                             else n_rows, with_state=self.peak_events)
        event_record = self.recorder
        trajectory: list[TrajectoryPart] = []
        phase_stats: list[dict[str, Any]] = []

        def log(name: str, rec: dict[str, Array], idx: IntArray) -> None:
            if name not in events:
                events[name] = {f: np.full(n, np.nan) for f in EVENT_FIELDS}
            first = np.isnan(events[name]["t_s"][idx])
            for f in EVENT_FIELDS:
                events[name][f][idx[first]] = rec[f][first]
            if name not in ctx.event_t:
                ctx.event_t[name] = np.full(n, np.nan)
            ctx.event_t[name][idx[first]] = rec["t_s"][first]

        def fail(idx: IntArray, out: str, why: str, phase: str) -> None:
            fresh = idx[outcome[idx] == "success"]
            outcome[fresh] = out
            detail[fresh] = why
            failure_phase[fresh] = phase

        log(START_EVENT, event_record(t, y, ctx, lanes_all), lanes_all)
        active = lanes_all
        for phase in self.phases:
            if active.size == 0:
                break
            y[:, active] = phase.enter(t[active], y[:, active], ctx, active)
            k = self.layout.extent(phase.state_blocks) if phase.state_blocks else n_rows
            for mask, out, why in phase.check_on_entry(t[active], y[:k, active], ctx, active):
                vocab.check_emitted(phase.name, phase.declares(), "outcome", out)
                fail(active[mask], out, why, phase.name)
            specs = self._declared_specs(phase, ctx)
            evs = [s.event for s in specs]

            def on_step(ts: Array, ys: Array, c: CaseContext, ln: IntArray,
                        mask: BoolArray | None = None, _p: Phase = phase):
                # observed on the step-end arrays the events saw (a phase's memoised
                # evaluation serves them), then restricted to the lanes that go on
                obs = _p.observe(ts, ys, c, ln)
                if mask is not None:
                    obs = {k: v[mask] for k, v in obs.items()}
                    ts, ys, ln = ts[mask], ys[:, mask], ln[mask]
                peaks.update(obs, ts, ys, ln)

            t_end = t[active] + phase.max_duration_s
            # the peaks include the phase's first state (with its physics: a command that
            # steps at the phase start, e.g. the braking thrust); the integrator observes
            # step ends only
            on_step(t[active], y[:k, active], ctx, active)
            wall0 = time.perf_counter()
            rec_mask = None if record_lanes is None else np.asarray(record_lanes)[active]
            rec_every = record_every if rec_mask is None or rec_mask.any() else 0
            res = self._integrate(phase, t[active], y[:k, active], t_end, evs, ctx, active,
                                  on_step, integrator, rec_every, reference_options, rec_mask)
            phase_stats.append({"phase": phase.name, "dt_s": phase.dt, "lanes": int(active.size),
                                "steps": int(res.n_steps), "rhs_calls": int(res.n_rhs_calls),
                                "rhs_lane_evals": int(res.n_rhs_lane_evals),
                                "wall_s": time.perf_counter() - wall0})
            t[active] = res.t
            y[:k, active] = res.y
            if rec_every and res.samples is not None:
                rec_lanes = active if rec_mask is None else active[rec_mask]
                trajectory.append({"phase": phase.name, "lanes": rec_lanes,
                                   "samples": res.samples})
            # log every event that occurred (first occurrence); event states also feed the
            # peak observables, so a located maximum is exact rather than step-sampled
            peak_names = set(self.peak_events.values())
            for spec in specs:
                name = spec.event.name
                if name in res.event_all:
                    # located candidate maxima: the peak observables see them all, and a peak
                    # event is logged at the largest one (after the last phase)
                    pos, t_all, y_all = res.event_all[name]
                    if pos.size:
                        idx = active[pos]
                        peaks.update(phase.observe(t_all, y_all, ctx, idx), t_all, y_all, idx,
                                     repeated=True)
                    if spec.log_as in peak_names:
                        continue
                et = res.event_t.get(name)
                if et is None:
                    continue
                hit = np.isfinite(et)
                if np.any(hit):
                    idx = active[hit]
                    ey = res.event_y[name][:, hit]
                    peaks.update(phase.observe(et[hit], ey, ctx, idx), et[hit], ey, idx)
                    if spec.log_as is not None:
                        log(spec.log_as, event_record(et[hit], ey, ctx, idx), idx)
            next_active = []
            status = res.status
            for k, spec in enumerate(specs):
                sel = status == k
                if not np.any(sel):
                    continue
                idx = active[sel]
                if spec.kind == "exit":
                    next_active.append(idx)
                elif spec.kind == "failure":
                    fail(idx, spec.outcome or "numerical", spec.detail, phase.name)
                # "end": lane finishes with its outcome unchanged
            bad = active[status == StopStatus.NONFINITE]
            fail(bad, "numerical", "non-finite state", phase.name)
            late = active[(status == StopStatus.T_END) | (status == StopStatus.MAX_STEPS)]
            fail(late, "numerical", f"phase {phase.name} exceeded {phase.max_duration_s:g} s",
                 phase.name)
            active = (np.sort(np.concatenate(next_active)) if next_active
                      else np.array([], dtype=np.int64))

        for obs_name, ev_name in self.peak_events.items():
            if obs_name in peaks.value:
                ok = np.isfinite(peaks.t[obs_name])
                idx = lanes_all[ok]
                if idx.size:
                    log(ev_name, event_record(peaks.t[obs_name][ok], peaks.y[obs_name][:, ok], ctx,
                                              idx), idx)
        metrics: dict[str, Array] = {k: v.copy() for k, v in ctx.metrics.items()}
        for metric, (obs_name, scale) in self.metric_from_peaks.items():
            val = peaks.value.get(obs_name, np.full(n, -np.inf))
            metrics[metric] = np.where(np.isfinite(val), val * scale, np.nan)
        flags = np.full(n, "", dtype=object)
        if self.finaliser is not None:
            self.finaliser(detail, flags, peaks.value)
        self._check_metrics(ctx)
        internal = {k: events.pop(k) for k in list(events) if k.startswith("_")}
        run = RunResult(outcome=outcome, failure_detail=detail, failure_phase=failure_phase,
                        events=events, metrics=metrics, final_t=t, final_y=y,
                        trajectory=trajectory, internal_events=internal, layout=self.layout,
                        phase_stats=phase_stats, validity_flags=flags)
        if finish:
            self.finish(run, ctx)
        return run

    def finish(self, res: RunResult, ctx: CaseContext) -> None:
        """Each phase's :meth:`Phase.finish` into ``res.metrics``, in chain order; a finish
        shared by several phases (inherited from one class) runs once, on the first of them.
        Every metric it returns must be declared by that phase."""
        done: set[Callable] = set()
        for phase in self.phases:
            fn = type(phase).finish
            if fn is Phase.finish or fn in done:
                continue
            done.add(fn)
            out = phase.finish(res, ctx)
            decl = phase.declares()
            for name in out:
                vocab.check_emitted(phase.name, decl, "metric", name)
            res.metrics.update(out)

    @staticmethod
    def _integrate(phase: Phase, t0: Array, y0: Array, t_end: Array, evs: list, ctx: CaseContext,
                   lanes: IntArray, on_step: Callable, integrator: str, record_every: int,
                   reference_options: dict[str, Any] | None,
                   record_mask: BoolArray | None = None) -> integrate.BatchResult:
        if integrator == "rk4":
            return integrate.rk4_batch(phase.rhs, t0, y0, phase.dt, t_end, evs, ctx, lanes,
                                       record_every=record_every, on_step=on_step,
                                       step_mask=True, record_lanes=record_mask,
                                       adaptive=phase.step_control())
        if integrator == "reference":
            opts = dict(reference_options or {})
            res = integrate.solve_ivp_reference_batch(phase.rhs, t0, y0, t_end, evs, ctx, lanes,
                                                      on_step=on_step, step_mask=True, **opts)
            if record_mask is not None and res.samples is not None:
                s = res.samples
                res.samples = integrate.Samples(t=s.t[:, record_mask], y=s.y[:, :, record_mask],
                                                step=s.step[:, record_mask],
                                                count=s.count[record_mask])
            return res
        raise ValueError(f"unknown integrator {integrator!r}; use 'rk4' or 'reference'")

