"""Hypersonic entry of the sphere-cone aeroshell, from entry interface to what ends it.

Forces: drag C_D(M, Kn)·S·q along the air-relative velocity and optional trim lift
(L/D)·drag at a bank angle (``edlmc.vehicles.aeroshell``; docs/models.md#aeroshell-drag).
Heating: Sutton-Graves stagnation heat rate integrated into the heat-load state
(``edlmc.vehicles.heating``; docs/models.md#entry-heating). Observables: sensed (non-gravitational)
deceleration in Earth g and heat rate; their maxima are located as events (``peak_deceleration``,
``peak_heating``) at the zero of their rate of change along the trajectory.

The chain builder tells the phase what ends it (:class:`EntryExit`): the deploy trigger of
``[parachute.deploy_trigger]`` (``chute_deploy``), the ignition trigger of a vehicle without a
parachute (``[propulsion.ignition_trigger]``, ``powered_descent_start``), or the ground (a
ballistic vehicle, ``ground_impact``, then :class:`ImpactPhase`). Threshold triggers are
falling crossings of Mach, dynamic pressure (after its peak), the planet-relative speed
(``velocity``), the air-relative speed (``airspeed``) or height above the site;
``time_after_event`` is a time crossing; ``sensed_decel_timer`` arms when the sensed
deceleration first exceeds ``arm_decel_g`` (an internal sub-phase boundary) and fires
``timer_s`` later (MPF heritage, docs/models.md#deploy-triggers). A capsule that climbs back
through the entry interface first ends as ``skip_out`` (:meth:`EntryPhase._skip_out_event`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..constants import G0_EARTH
from ..executive import Phase, PhaseEvent, RunResult
from ..integrate import AdaptiveControl, Event, EventFn
from ..vehicles.aeroshell import reference_area
from ..vehicles.heating import sutton_graves_heat_rate
from ..vehicles.spec import DeployTriggerSpec, VehicleSpec
from . import guards
from .dynamics import (
    BODY_STATE,
    AirData,
    Array,
    CaseContext,
    IntArray,
    StateMemo,
    air_data,
    drag_accel,
    kinematics_rhs,
    lift_accel,
    speed_planet_relative,
)

#: Half-width of the central difference used for the rate of an observable along the flow [s].
_RATE_EPS_S = 1.0e-3


class CapsuleAero:
    """Aerodynamic acceleration and heating of the closed entry capsule (aeroshell).

    Per-case parameters read from the context: ``aeroshell.diameter_m`` (reference area and
    Knudsen length), ``aeroshell.cd_scale``, ``aeroshell.cd_free_molecular``,
    ``aeroshell.lift_to_drag``, ``aeroshell.bank_deg`` and ``aeroshell.nose_radius_m``; the
    C_D table and the rarefaction-bridge Knudsen limits are the vehicle's (batch-wide).
    """

    def __init__(self, vehicle: VehicleSpec):
        self.aero = vehicle.aeroshell_aero()

    def accel(self, ad: AirData, ctx: CaseContext, lanes: IntArray) -> tuple[Array, Array]:
        """(non-gravitational acceleration (3, m), capsule drag area (m,))."""
        d = ctx.p("aeroshell.diameter_m", lanes)
        cd = self.aero.cd(ad.mach, ad.rho, ctx.p("aeroshell.cd_scale", lanes), diameter_m=d,
                          cd_free_molecular=ctx.p("aeroshell.cd_free_molecular", lanes))
        cda = cd * reference_area(d)
        m = ctx.mass_kg[lanes]
        acc = drag_accel(ad, cda, m)
        ld = ctx.p("aeroshell.lift_to_drag", lanes)
        if np.any(ld != 0.0):
            bank = np.radians(ctx.p("aeroshell.bank_deg", lanes))
            acc = acc + lift_accel(ad, cda, ld, bank, m)
        return acc, cda

    def heat_rate(self, ad: AirData, ctx: CaseContext, lanes: IntArray) -> Array:
        """Stagnation heat rate [W m^-2]."""
        return sutton_graves_heat_rate(ad.rho, ad.speed_air,
                                       ctx.p("aeroshell.nose_radius_m", lanes))


@dataclass
class EntryEval:
    """The entry physics at one batch of states: air data, derivative, observables."""

    ad: AirData
    dy: Array
    decel_g: Array  # sensed (non-gravitational) deceleration [Earth g]
    heat_w_cm2: Array  # stagnation heat rate [W cm^-2]


#: observables whose maxima are located as events (names of :class:`EntryEval` fields)
_OBSERVABLE = {"peak_deceleration": "decel_g", "peak_heating": "heat_w_cm2"}


def _decel_g(acc: Array) -> Array:
    """Sensed deceleration [Earth g] of the aerodynamic acceleration ``acc`` (3, m)."""
    return np.sqrt(np.sum(acc * acc, axis=0)) / G0_EARTH


@dataclass(frozen=True)
class EntryExit:
    """What ends the entry phase, chosen by the chain builder from what follows it.

    ``trigger``: the trigger whose firing is the exit (None: the ground is the exit, a ballistic
    vehicle); ``log_as``: the event logged there (the next family's start); ``what``: the
    trigger in messages; ``ground_outcome``: the outcome of reaching the ground before the
    trigger fired (None when the ground is the exit).
    """

    trigger: DeployTriggerSpec | None
    log_as: str
    what: str = ""
    ground_outcome: str | None = None
    #: the trigger's dotted key (its per-case parameters: ``<key>.value``, ...)
    key: str = ""

    @classmethod
    def chute_deploy(cls, trigger: DeployTriggerSpec) -> EntryExit:
        """The parachute's deploy trigger fires the mortar (``chute_deploy``)."""
        return cls(trigger, "chute_deploy", "the deploy trigger", "no_chute_deploy",
                   "parachute.deploy_trigger")

    @classmethod
    def ignition(cls, trigger: DeployTriggerSpec) -> EntryExit:
        """The engines of a vehicle without a parachute start (``powered_descent_start``)."""
        return cls(trigger, "powered_descent_start", "the ignition trigger", "timeline_short",
                   "propulsion.ignition_trigger")

    @classmethod
    def ground(cls) -> EntryExit:
        """A ballistic vehicle: entry ends at the ground (``ground_impact``)."""
        return cls(None, "ground_impact")


class EntryPhase(Phase):
    """Entry interface → its exit (or → the exit trigger's arming point, see ``stage``).

    ``ends``: what ends the phase (default: the parachute's deploy trigger). ``stage``:
    ``"full"`` (one phase ending at the exit), ``"arm"`` (ends when a two-stage trigger arms)
    or ``"timer"`` (ends ``timer_s`` or the delay after arming).
    """

    state_blocks = BODY_STATE
    #: declared emissions (docs/architecture.md#events, #outcomes; :mod:`edlmc.vocabulary`);
    #: the instance adds those of its exit
    emits_events: tuple[str, ...] = ("ground_impact", *_OBSERVABLE)
    emits_outcomes: tuple[str, ...] = ("skip_out",)
    #: by :meth:`finish`
    emits_metrics: tuple[str, ...] = ("heat_load_j_cm2",)
    max_duration_s = 2000.0

    def __init__(self, vehicle: VehicleSpec, stage: str = "full",
                 ends: EntryExit | None = None):
        self.vehicle = vehicle
        self.capsule = CapsuleAero(vehicle)
        self.exit = ends if ends is not None else EntryExit.chute_deploy(
            vehicle.require_parachute().deploy_trigger)
        self.trigger = self.exit.trigger
        self.stage = stage
        self.name = "entry" if stage != "timer" else "entry_timer"
        self.emits_events = (*EntryPhase.emits_events, self.exit.log_as)
        if self.exit.ground_outcome is not None:
            self.emits_outcomes = (*EntryPhase.emits_outcomes, self.exit.ground_outcome)
        tr = self.trigger
        if stage == "arm" and tr is not None and tr.kind != "sensed_decel_timer":
            # the arming event is logged under the trigger's event name
            self.emits_events = (*self.emits_events, str(tr.event))
        self.dt = vehicle.integration.dt_entry_s
        self._memo = StateMemo()
        self._rate_memo = StateMemo()

    def step_control(self) -> AdaptiveControl | None:
        """Dormand–Prince 5(4) on the position and velocity rows (atol 1 mm, 1 mm/s; the
        relative tolerance governs, |r| ~ 3.4e6 m); the heat load is a quadrature; at most one
        atmosphere grid level per step (:meth:`_grid_cap`) (docs/models.md#integration).
        None: fixed-step RK4 (``entry_method = "rk4"``)."""
        ig = self.vehicle.integration
        if ig.entry_method != "dp54":
            return None
        rows = np.r_[np.arange(self.layout.size)[self.layout.r],
                     np.arange(self.layout.size)[self.layout.v]]
        return AdaptiveControl(rtol=ig.entry_rtol, atol=1e-3, h_max=ig.entry_max_step_s,
                               error_rows=tuple(int(i) for i in rows), h_cap=self._grid_cap)

    def _grid_cap(self, t: Array, y: Array, ctx: CaseContext, lanes: IntArray) -> Array:
        """Where the sensed deceleration is at least ``entry_resolve_decel_g``, the time to
        cross one level of the atmosphere table (``dh / |ḣ|``); elsewhere no cap. The
        dispersed density is piecewise linear in altitude with a kink at every level, so the
        deceleration and heat rate are bumpy at that scale near their peaks, where their trend
        is flat: a longer step could hold a bump (its rate changing sign twice inside the
        step) and miss the maximum. The peaks lie in that region: for a ballistic entry the
        deceleration at peak heating is ~0.65 of its peak (Allen & Eggers, NACA TR-1381,
        1958), well above 1 g for Mars entries."""
        r, v = y[self.layout.r], y[self.layout.v]
        hdot = np.abs(np.sum(r * v, axis=0)) / np.sqrt(np.sum(r * r, axis=0))
        decel = self.evaluate(t, y, ctx, lanes).decel_g
        cap = ctx.atmosphere.dh / np.maximum(hdot, 1e-3)
        return np.where(decel >= self.vehicle.integration.entry_resolve_decel_g, cap, np.inf)

    # -- physics ---------------------------------------------------------------------------
    def _aerothermal(self, y: Array, ctx: CaseContext, lanes: IntArray
                     ) -> tuple[AirData, Array, Array]:
        """Air data, aerodynamic acceleration (3, m) and stagnation heat rate [W m^-2]."""
        ad = air_data(y, ctx, lanes)
        acc, _ = self.capsule.accel(ad, ctx, lanes)
        return ad, acc, self.capsule.heat_rate(ad, ctx, lanes)

    def _observed(self, y: Array, ctx: CaseContext, lanes: IntArray) -> dict[str, Array]:
        """The :data:`_OBSERVABLE` fields at states ``y``, without the derivative."""
        _, acc, heat = self._aerothermal(y, ctx, lanes)
        return {"decel_g": _decel_g(acc), "heat_w_cm2": heat * 1.0e-4}

    def _evaluate(self, y: Array, ctx: CaseContext, lanes: IntArray) -> EntryEval:
        ad, acc, heat = self._aerothermal(y, ctx, lanes)
        dy = kinematics_rhs(y, acc)
        dy[self.layout.heat_load] = heat
        return EntryEval(ad=ad, dy=dy, decel_g=_decel_g(acc), heat_w_cm2=heat * 1.0e-4)

    def evaluate(self, t: Array, y: Array, ctx: CaseContext, lanes: IntArray) -> EntryEval:
        """The entry physics at ``(t, y)``, memoised: the step-end events, observables and the
        next step's first stage share one evaluation (the physics does not depend on t)."""
        return self._memo.get(None, y, lanes, lambda: self._evaluate(y, ctx, lanes))

    def rhs(self, t: Array, y: Array, ctx: CaseContext, lanes: IntArray) -> Array:
        return self.evaluate(t, y, ctx, lanes).dy

    def finish(self, res: RunResult, ctx: CaseContext) -> dict[str, Array]:
        """``heat_load_j_cm2``: the final ``heat_load`` (the entry and chute phases heat)."""
        return {"heat_load_j_cm2": res.final_y[self.layout.heat_load] * 1.0e-4}

    def _rates(self, t: Array, y: Array, ctx: CaseContext, lanes: IntArray) -> dict[str, Array]:
        """d/dt of the observables (:data:`_OBSERVABLE` fields) along the trajectory, by a
        central difference of ±ε·(dy/dt); one pair of evaluations of the air data, aerodynamics
        and heating (not of the derivative) serves both peak events."""
        def compute() -> dict[str, Array]:
            f = self.evaluate(t, y, ctx, lanes).dy
            hi = self._observed(y + _RATE_EPS_S * f, ctx, lanes)
            lo = self._observed(y - _RATE_EPS_S * f, ctx, lanes)
            return {k: (hi[k] - lo[k]) / (2.0 * _RATE_EPS_S) for k in _OBSERVABLE.values()}

        return self._rate_memo.get(None, y, lanes, compute)

    def _observable(self, name: str) -> EventFn:
        field_name = _OBSERVABLE[name]
        return lambda t, y, ctx, lanes: getattr(self.evaluate(t, y, ctx, lanes), field_name)

    def _rate_of(self, name: str) -> EventFn:
        field_name = _OBSERVABLE[name]
        return lambda t, y, ctx, lanes: self._rates(t, y, ctx, lanes)[field_name]

    def observe(self, t: Array, y: Array, ctx: CaseContext, lanes: IntArray) -> dict[str, Array]:
        ev = self.evaluate(t, y, ctx, lanes)
        return {"decel_g": ev.decel_g, "heat_rate_w_cm2": ev.heat_w_cm2,
                **guards.air_guards(ev.ad.alt_m, ev.ad.mach, ctx.atmosphere,
                                    {"aeroshell_mach_table": self.capsule.aero.table_mach})}

    # -- events ----------------------------------------------------------------------------
    def _arm_key(self) -> str:
        """Context event whose time starts the timer of a two-stage trigger."""
        tr = self.trigger
        assert tr is not None
        return "_deploy_arm" if tr.kind == "sensed_decel_timer" else str(tr.event)

    def _trigger_event(self) -> PhaseEvent:
        tr = self.trigger
        assert tr is not None
        kind = tr.kind
        log_as = self.exit.log_as
        if self.stage == "arm":
            if kind == "sensed_decel_timer":
                def g_arm(t, y, ctx, lanes):
                    return (self.evaluate(t, y, ctx, lanes).decel_g
                            - ctx.p(f"{self.exit.key}.arm_decel_g", lanes))

                return PhaseEvent(Event("deploy_arm", g_arm, direction=+1), "exit",
                                  "_deploy_arm")
            # a delay after a peak (entry_phases): kind time_after_event, which names its event
            assert tr.event is not None
            return PhaseEvent(Event(tr.event, self._rate_of(tr.event), direction=-1), "exit",
                              tr.event)
        if self.stage == "timer" or kind == "time_after_event":
            key = self._arm_key()
            delay = f"{self.exit.key}." + ("timer_s" if kind == "sensed_decel_timer"
                                            else "value")

            def g_timer(t, y, ctx, lanes):
                return t - (ctx.event_t[key][lanes] + ctx.p(delay, lanes))

            return PhaseEvent(Event("deploy", g_timer, direction=+1), "exit", log_as)

        if kind == "all_of":
            margins = [self._margin(c, f"{self.exit.key}.conditions.{c}.value")
                       for c in tr.conditions]

            def g_all(t, y, ctx, lanes):  # the last condition met: every margin <= 0
                return np.max([m(t, y, ctx, lanes) for m in margins], axis=0)

            return PhaseEvent(Event("deploy", g_all, direction=-1), "exit", log_as)
        return PhaseEvent(Event("deploy", self._margin(kind, f"{self.exit.key}.value"),
                                direction=-1), "exit", log_as)

    def _trigger_events(self) -> list[PhaseEvent]:
        """The exit events: one for a trigger, one per condition of ``first_of`` (the first
        to fire ends the phase; each logs the exit event)."""
        tr = self.trigger
        assert tr is not None
        if tr.kind != "first_of" or self.stage != "full":
            return [self._trigger_event()]
        return [PhaseEvent(Event(f"deploy_{c}", self._margin(
            c, f"{self.exit.key}.conditions.{c}.value"), direction=-1), "exit",
            self.exit.log_as) for c in tr.conditions]

    def _margin(self, kind: str, value_key: str) -> EventFn:
        """Quantity − threshold of a threshold kind (fires where it falls through 0; a q
        condition falls through on the far side of the pulse, after rising past it)."""
        def g_threshold(t, y, ctx, lanes):
            ad = self.evaluate(t, y, ctx, lanes).ad
            if kind == "velocity":  # navigated: planet-relative, wind-independent
                x = speed_planet_relative(y)
            else:
                x = {"mach": ad.mach, "dynamic_pressure": ad.q, "airspeed": ad.speed_air,
                     "altitude_agl": ad.alt_agl_m}[kind]
            return x - ctx.p(value_key, lanes)

        return g_threshold

    def _skip_out_event(self) -> PhaseEvent:
        """``skip_out``: the capsule climbs back through the entry-interface altitude (an
        upward crossing, so with positive radial velocity): too shallow an entry leaves the
        atmosphere on a Keplerian arc (Vinh, Busemann & Culp, *Hypersonic and Planetary Entry
        Flight Mechanics*, 1980, skip trajectories). The lane ends there, so no air data (a
        Mach number in vacuum) is evaluated above the interface."""
        h_ei = self.vehicle.entry.altitude_m

        def g_skip(t, y, ctx, lanes):
            return self.evaluate(t, y, ctx, lanes).ad.alt_m - ctx.p("entry.altitude_m", lanes)

        return PhaseEvent(Event("skip_out", g_skip, direction=+1), "failure", "_skip_out",
                          outcome="skip_out",
                          detail=f"skip-out: climbed back above the entry interface "
                                 f"({h_ei / 1e3:.4g} km) before "
                                 f"{self.exit.what or 'reaching the ground'}"
                                 f"{' fired' if self.exit.what else ''}")

    def _ground_event(self) -> PhaseEvent:
        """The ground: the exit of a ballistic vehicle, else a failure (the trigger never
        fired)."""
        def g_ground(t, y, ctx, lanes):
            return self.evaluate(t, y, ctx, lanes).ad.alt_agl_m

        ev = Event("ground", g_ground, direction=-1)
        if self.exit.ground_outcome is None:
            return PhaseEvent(ev, "exit", "ground_impact")
        return PhaseEvent(ev, "failure", "ground_impact", outcome=self.exit.ground_outcome,
                          detail=f"reached the ground before {self.exit.what} fired")

    def events(self, ctx: CaseContext) -> Sequence[PhaseEvent]:
        out = [self._ground_event(), self._skip_out_event()]
        triggers = self._trigger_events() if self.trigger is not None else []
        out = [*triggers, *out]
        for name in _OBSERVABLE:
            if not any(tr.event.name == name for tr in triggers):
                # the maxima that can be the largest are located, so the peak (the logged event
                # and the metric) is exact even where density perturbations give many
                out.append(PhaseEvent(Event(name, self._rate_of(name), direction=-1,
                                            terminal=False, maximum_of=self._observable(name)),
                                      "record", name))
        return out


@dataclass
class ImpactState:
    """Set at a ground impact (entry of a :class:`RestAfterImpactPhase`), per case [s]."""

    t_impact_s: Array


class RestAfterImpactPhase(Phase):
    """A body at rest after a ground impact: zero right-hand side, and the case ends at once
    (``end_event``, a moment after the impact time its ``enter`` stores with
    :meth:`record_impact`). Subclasses measure the impact state in ``enter``."""

    state_blocks = BODY_STATE
    max_duration_s = 1.0
    dt = 0.01
    end_event = "done"

    @staticmethod
    def record_impact(t: Array, ctx: CaseContext, lanes: IntArray) -> None:
        ctx.state_of(ImpactState).t_impact_s[lanes] = t

    def rhs(self, t: Array, y: Array, ctx: CaseContext, lanes: IntArray) -> Array:
        return np.zeros_like(y)

    def events(self, ctx: CaseContext) -> Sequence[PhaseEvent]:
        def g_done(t, y, ctx, lanes):
            return t - ctx.state_of(ImpactState).t_impact_s[lanes] - 1.0e-6

        return (PhaseEvent(Event(self.end_event, g_done, direction=+1), "end", None),)


class ImpactPhase(RestAfterImpactPhase):
    """Ground impact of a ballistic vehicle: the impact state gives the metrics
    ``impact_speed_mps`` (planet-relative) and ``impact_path_angle_deg`` (below the local
    horizontal, 90 = vertical); the body rests (zero right-hand side) and the case ends at once.
    """

    name = "impact"
    emits_metrics: tuple[str, ...] = ("impact_speed_mps", "impact_path_angle_deg")

    def enter(self, t: Array, y: Array, ctx: CaseContext, lanes: IntArray) -> Array:
        r, v = y[self.layout.r], y[self.layout.v]
        speed = np.sqrt(np.sum(v * v, axis=0))
        down = -np.sum(v * r, axis=0) / np.sqrt(np.sum(r * r, axis=0))
        angle = np.degrees(np.arcsin(np.clip(down / np.where(speed > 0.0, speed, 1.0),
                                             -1.0, 1.0)))
        for key, val in (("impact_speed_mps", speed), ("impact_path_angle_deg", angle)):
            ctx.metrics.setdefault(key, np.full(ctx.n, np.nan))[lanes] = val
        self.record_impact(t, ctx, lanes)
        return y


def entry_phases(vehicle: VehicleSpec, ends: EntryExit | None = None) -> list[Phase]:
    """The entry phase(s) ending at ``ends`` (default: the parachute's deploy trigger): two
    stages for a trigger that arms first (sensed deceleration, or a delay after a peak)."""
    ex = ends if ends is not None else EntryExit.chute_deploy(
        vehicle.require_parachute().deploy_trigger)
    tr = ex.trigger
    if tr is not None and (tr.kind == "sensed_decel_timer" or (
            tr.kind == "time_after_event" and tr.event != "entry_interface")):
        return [EntryPhase(vehicle, "arm", ex), EntryPhase(vehicle, "timer", ex)]
    return [EntryPhase(vehicle, "full", ex)]


def ballistic_phases(vehicle: VehicleSpec) -> list[Phase]:
    """A vehicle with no parachute and no powered descent: entry to the ground, impact."""
    return [*entry_phases(vehicle, EntryExit.ground()), ImpactPhase()]
