"""Powered terminal descent of a legged lander (InSight/Phoenix class), after the chute.

A vehicle without a parachute (supersonic retropropulsion, docs/models.md#vehicles-without-a-
parachute) enters :class:`RetroGravityTurnPhase` straight from entry at its ignition trigger
(``powered_descent_start``), then flies the same constant-velocity and landed phases.

Phases (docs/models.md#powered-descent), after heatshield jettison:

* :class:`LanderChutePhase`: lander + backshell on the DGB until the radar-sensed height above
  ground ``separation_agl_m`` (``backshell_separation``). The lander then leaves the backshell
  and chute (mass − ``backshell.mass_kg``); the propellant becomes a state row
  (block ``propellant``, :data:`PROPELLANT`, kg).
* :class:`FreeFallPhase`: engines off for ``ignition_delay_s`` (``powered_descent_start``).
* :class:`GravityTurnPhase`: thrust opposite the planet-relative velocity (the radar-measured
  one; against the air-relative velocity a lander drifting with the wind would arrive at h_cv
  with the wind's ground speed and hover it off); the throttle asks for
  the constant deceleration that reaches the constant-velocity speed V_cv at the
  constant-velocity height h_cv along the current path, a_req = (V² − V_cv²)/(2 s) with
  s = (h − h_cv)/sin γ, so T = m (a_req + g sin γ), clipped to [0, T_max]
  (``constant_velocity_start`` at h_cv).
* :class:`ConstantVelocityPhase`: velocity hold toward −V_cv·up, thrust
  T = m ((v_cmd − v)/τ − g − a_rot − a_drag), clipped to T_max and to the upper hemisphere,
  until the ground (``touchdown``).
* :class:`LandedPhase`: the touchdown state is kept; touchdown vertical and horizontal speed are
  checked against the legs' limits (``touchdown_overspeed``) and the metrics are stored.

Engines: T = throttle·n_engines·thrust_per_engine, ṁ = −T/(Isp g0) (g0 = 9.80665 m/s²). The
pulse-modulated engines are modelled as a continuous throttle (time-averaged duty cycle);
propellant reaching 0 before touchdown ends the case as ``propellant_depleted``. The lander
body is a point mass (no attitude dynamics: the thrust points where guidance asks).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .. import planet
from ..constants import OMEGA_MARS
from ..executive import Phase, PhaseEvent
from ..integrate import Event
from ..state import StateBlock
from ..vehicles.spec import PropulsionSpec, VehicleSpec
from .dynamics import (
    BODY,
    BODY_STATE,
    AirData,
    Array,
    CaseContext,
    IntArray,
    air_data,
    drag_accel,
    kinematics_rhs,
)
from .terminal import TerminalDescentPhase

#: standard gravity of the rocket equation [m/s²]
G0 = 9.80665
#: state block of the usable propellant mass [kg] (the lander phases' own row)
PROPELLANT = StateBlock("propellant", 1, "kg", "usable descent propellant mass")
#: the blocks of the lander phases after separation
LANDER_STATE = (*BODY_STATE, PROPELLANT)
#: fixed RK4 step of the powered phases [s]
DT_POWERED_S = 0.05
#: least sin γ used for the gravity-turn distance to go (near-level flight)
_MIN_SIN_GAMMA = 0.05


def _spec(vehicle: VehicleSpec) -> PropulsionSpec:
    if vehicle.propulsion is None:
        raise ValueError(f"vehicle {vehicle.name!r} has no [propulsion] section")
    return vehicle.propulsion


def max_thrust_n(ctx: CaseContext, lanes: IntArray) -> Array:
    """All engines full on [N]: ``propulsion.n_engines`` × ``propulsion.thrust_per_engine_n``."""
    return ctx.p("propulsion.n_engines", lanes) * ctx.p("propulsion.thrust_per_engine_n", lanes)


def _ground(log_as: str, outcome: str, detail: str) -> PhaseEvent:
    def g_ground(t, y, ctx, lanes):
        return air_data(y, ctx, lanes).alt_agl_m

    return PhaseEvent(Event("ground", g_ground, direction=-1), "failure", log_as,
                      outcome=outcome, detail=detail)


def vertical_horizontal_speed(y: Array) -> tuple[Array, Array]:
    """Planet-relative vertical (up positive) and horizontal speed [m/s] of states ``y``."""
    r, v = y[BODY.r], y[BODY.v]
    up = r / np.sqrt(np.sum(r * r, axis=0))
    vz = np.sum(v * up, axis=0)
    vh = np.sqrt(np.maximum(np.sum(v * v, axis=0) - vz * vz, 0.0))
    return vz, vh


class LanderChutePhase(TerminalDescentPhase):
    """Heatshield jettison → backshell separation at ``separation_agl_m``, on the chute."""

    name = "lander_chute"
    emits_events = ("backshell_separation", "ground_impact")
    emits_outcomes = ("timeline_short",)

    def events(self, ctx: CaseContext) -> Sequence[PhaseEvent]:
        _spec(self.vehicle)

        def g_sep(t, y, ctx, lanes):
            return air_data(y, ctx, lanes).alt_agl_m - ctx.p("propulsion.separation_agl_m", lanes)

        gate = [e for e in super().events(ctx) if e.kind == "record"]
        return (PhaseEvent(Event("separation", g_sep, direction=-1), "exit",
                           "backshell_separation"),
                _ground("ground_impact", "timeline_short",
                        "reached the ground on the chute, before backshell separation"),
                *gate)


class _LanderPhase(Phase):
    """The lander alone: gravity, its own drag and the engines' thrust (subclasses guide)."""

    state_blocks = LANDER_STATE
    max_duration_s = 600.0
    emits_events: tuple[str, ...] = ("ground_impact",)
    emits_outcomes: tuple[str, ...] = ("propellant_depleted", "touchdown_overspeed")

    def __init__(self, vehicle: VehicleSpec):
        self.vehicle = vehicle
        self.prop = _spec(vehicle)
        self.dt = DT_POWERED_S

    def thrust(self, t: Array, y: Array, ad: AirData, mass: Array, ctx: CaseContext,
               lanes: IntArray) -> Array:
        """Commanded thrust vector [N] (3, m), magnitude within [0, T_max]."""
        return np.zeros((3, lanes.size))

    def forces(self, t: Array, y: Array, ctx: CaseContext,
               lanes: IntArray) -> tuple[AirData, Array, Array, Array]:
        """Air data, mass [kg], drag acceleration and thrust [N] at the lanes' states."""
        ad = air_data(y, ctx, lanes)
        mass = ctx.mass_kg[lanes] + np.maximum(y[self.layout.propellant], 0.0)
        a_drag = drag_accel(ad, ctx.p("propulsion.lander_cda_m2", lanes), mass)
        thrust = self.thrust(t, y, ad, mass, ctx, lanes) * (y[self.layout.propellant] > 0.0)
        return ad, mass, a_drag, thrust

    def rhs(self, t: Array, y: Array, ctx: CaseContext, lanes: IntArray) -> Array:
        _, mass, a_drag, thrust = self.forces(t, y, ctx, lanes)
        dy = kinematics_rhs(y, a_drag + thrust / mass)
        dy[self.layout.propellant] = -np.sqrt(np.sum(thrust * thrust, axis=0)) / (
            ctx.p("propulsion.isp_s", lanes) * G0)
        return dy

    def _depleted(self) -> PhaseEvent:
        def g_prop(t, y, ctx, lanes):
            return y[self.layout.propellant]

        return PhaseEvent(Event("depleted", g_prop, direction=-1), "failure", None,
                          outcome="propellant_depleted",
                          detail=f"propellant ran out during {self.name}, before touchdown")


class FreeFallPhase(_LanderPhase):
    """Separation → engine start (``ignition_delay_s`` later), engines off."""

    name = "lander_free_fall"
    emits_events = (*_LanderPhase.emits_events, "powered_descent_start")
    emits_outcomes = ("timeline_short",)

    def enter(self, t: Array, y: Array, ctx: CaseContext, lanes: IntArray) -> Array:
        """The backshell and chute (the budget's backshell side) leave; the propellant becomes
        state block ``propellant`` and ``ctx.mass_kg`` the lander's dry mass."""
        prop = ctx.p("propulsion.propellant_mass_kg", lanes)
        ctx.mass_kg[lanes] = ctx.mass_kg[lanes] - ctx.budget.backshell_side_kg[lanes] - prop
        y = y.copy()
        y[self.layout.propellant] = prop
        return y

    def events(self, ctx: CaseContext) -> Sequence[PhaseEvent]:
        def g_ignite(t, y, ctx, lanes):
            return t - (ctx.event_t["backshell_separation"][lanes]
                        + ctx.p("propulsion.ignition_delay_s", lanes))

        return (PhaseEvent(Event("ignition", g_ignite, direction=+1), "exit",
                           "powered_descent_start"),
                _ground("ground_impact", "timeline_short",
                        "reached the ground after separation, before engine start"))


class GravityTurnPhase(_LanderPhase):
    """Engine start → constant-velocity height: thrust opposite the planet-relative velocity."""

    name = "gravity_turn"
    emits_events = (*_LanderPhase.emits_events, "constant_velocity_start")

    def thrust(self, t, y, ad, mass, ctx, lanes):
        v = y[self.layout.v]
        speed = np.sqrt(np.sum(v * v, axis=0))
        sin_g = np.maximum(-np.sum(v * ad.up, axis=0) / np.maximum(speed, 1e-9), _MIN_SIN_GAMMA)
        to_go = np.maximum(ad.alt_agl_m - ctx.p("propulsion.constant_velocity_agl_m", lanes),
                           1e-3) / sin_g
        a_req = (speed * speed - ctx.p("propulsion.constant_velocity_mps", lanes) ** 2) / (
            2.0 * to_go)
        g = np.sqrt(np.sum(planet.gravity(y[self.layout.r]) ** 2, axis=0))
        mag = np.clip(mass * (a_req + g * sin_g), 0.0, max_thrust_n(ctx, lanes))
        return -mag * v / np.maximum(speed, 1e-9)

    def events(self, ctx: CaseContext) -> Sequence[PhaseEvent]:
        def g_cv(t, y, ctx, lanes):
            return (air_data(y, ctx, lanes).alt_agl_m
                    - ctx.p("propulsion.constant_velocity_agl_m", lanes))

        return (PhaseEvent(Event("constant_velocity", g_cv, direction=-1), "exit",
                           "constant_velocity_start"),
                self._depleted(),
                _ground("ground_impact", "touchdown_overspeed",
                        "reached the ground in the gravity turn"))


class RetroGravityTurnPhase(GravityTurnPhase):
    """Supersonic retropropulsion (a vehicle without a parachute): the gravity turn starts from
    entry at ``powered_descent_start`` (the ignition trigger). Nothing separates: the whole
    entry vehicle is the lander, ``lander_cda_m2`` its drag area during the burn."""

    def enter(self, t: Array, y: Array, ctx: CaseContext, lanes: IntArray) -> Array:
        """The propellant becomes the state block ``propellant`` and ``ctx.mass_kg`` the dry
        mass."""
        prop = ctx.p("propulsion.propellant_mass_kg", lanes)
        ctx.mass_kg[lanes] = ctx.mass_kg[lanes] - prop
        y = y.copy()
        y[self.layout.propellant] = prop
        return y


class ConstantVelocityPhase(_LanderPhase):
    """Constant-velocity height → ground: hold −V_cv·up (vertical, horizontal nulled)."""

    name = "constant_velocity"
    emits_events = ("touchdown",)

    def thrust(self, t, y, ad, mass, ctx, lanes):
        r, v = y[self.layout.r], y[self.layout.v]
        a_drag = drag_accel(ad, ctx.p("propulsion.lander_cda_m2", lanes), mass)
        a_cmd = ((-ctx.p("propulsion.constant_velocity_mps", lanes) * ad.up - v)
                 / ctx.p("propulsion.cv_time_constant_s", lanes)
                 - planet.gravity(r) - planet.rotating_frame_acceleration(r, v, OMEGA_MARS)
                 - a_drag)
        f = mass * a_cmd * (np.sum(a_cmd * ad.up, axis=0) > 0.0)
        mag = np.sqrt(np.sum(f * f, axis=0))
        return f * np.minimum(1.0, max_thrust_n(ctx, lanes) / np.maximum(mag, 1e-9))

    def events(self, ctx: CaseContext) -> Sequence[PhaseEvent]:
        def g_ground(t, y, ctx, lanes):
            return air_data(y, ctx, lanes).alt_agl_m

        return (PhaseEvent(Event("ground", g_ground, direction=-1), "exit", "touchdown"),
                self._depleted())


class LandedPhase(Phase):
    """On the ground: touchdown checks and metrics; the state is held for one short step."""

    name = "landed"
    state_blocks = LANDER_STATE
    dt = 0.01
    max_duration_s = 1.0
    emits_outcomes = ("touchdown_overspeed",)
    emits_metrics = ("propellant_used_kg", "propellant_margin_kg",
                     "touchdown_vertical_speed_mps", "touchdown_horizontal_speed_mps")

    def __init__(self, vehicle: VehicleSpec):
        self.prop = _spec(vehicle)

    def enter(self, t: Array, y: Array, ctx: CaseContext, lanes: IntArray) -> Array:
        vz, vh = vertical_horizontal_speed(y)
        margin = y[self.layout.propellant]
        used = ctx.p("propulsion.propellant_mass_kg", lanes) - margin
        for key, val in (("propellant_used_kg", used),
                         ("propellant_margin_kg", margin),
                         ("touchdown_vertical_speed_mps", -vz),
                         ("touchdown_horizontal_speed_mps", vh)):
            ctx.metrics.setdefault(key, np.full(ctx.n, np.nan))[lanes] = val
        return y

    def check_on_entry(self, t, y, ctx, lanes):
        vz, vh = vertical_horizontal_speed(y)
        out = []
        for what, val in (("vertical", -vz), ("horizontal", vh)):
            lim = ctx.p(f"propulsion.touchdown_{what}_max_mps", lanes)
            for i in np.flatnonzero(val > lim):
                m = np.zeros(lanes.size, dtype=bool)
                m[i] = True
                out.append((m, "touchdown_overspeed",
                            f"touchdown {what} speed {val[i]:.3g} m/s > "
                            f"touchdown_{what}_max_mps = {float(lim[i]):g} m/s"))
        return out

    def rhs(self, t: Array, y: Array, ctx: CaseContext, lanes: IntArray) -> Array:
        return np.zeros_like(y)

    def events(self, ctx: CaseContext) -> Sequence[PhaseEvent]:
        def g_done(t, y, ctx, lanes):
            return t - (ctx.event_t["touchdown"][lanes] + 0.5 * self.dt)

        return (PhaseEvent(Event("landed", g_done, direction=+1), "end"),)


def propulsive_phases(vehicle: VehicleSpec) -> list[Phase]:
    """Chute to separation, free fall, gravity turn, constant velocity, landed; without a
    parachute (supersonic retropropulsion, entered at the ignition trigger) gravity turn,
    constant velocity, landed."""
    if vehicle.parachute is None:
        return [RetroGravityTurnPhase(vehicle), ConstantVelocityPhase(vehicle),
                LandedPhase(vehicle)]
    return [LanderChutePhase(vehicle), FreeFallPhase(vehicle), GravityTurnPhase(vehicle),
            ConstantVelocityPhase(vehicle), LandedPhase(vehicle)]
