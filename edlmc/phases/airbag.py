"""Airbag landing (Pathfinder/MER class): RAD rockets on radar altitude, bridle cut, free fall.

After heatshield jettison the lander hangs on its bridle below the backshell; here backshell +
chute + lander are **one body** (the bridle dynamics, the backshell's swing and the TIRS
rockets MER fired to cancel it are not modelled) with the drag of the terminal descent
(:class:`~edlmc.phases.terminal.TerminalDescentPhase`). Phases (docs/models.md#airbag-landing):

* :class:`AirbagChutePhase`: on the chute until the radar-altitude RAD ignition
  (``rad_ignition``): at a fixed height ``rad_fire_agl_m``, or by the ignition law that ends
  the deceleration (velocity null, or burn end) at ``rad_null_agl_m`` from the sensed descent
  speed: h_fire = h_null + d(v), d = v²/(2a) if v/a ≤ t_b else v t_b − a t_b²/2, with
  a = I/(t_b m) − g (constant thrust, no drag credit: the chute's drag makes it stop higher).
* :class:`RadBurnPhase`: thrust T = I/t_b along the local vertical, mass m(t) = m0 − (m_p/t_b)τ,
  until the bridle cut (``bridle_cut``) at the first of: vertical velocity null, height
  ``bridle_cut_agl_m``, end of burn. The rockets carry the backshell away (not flown further).
* :class:`AirbagFallPhase`: the airbag-encased lander (payload mass) falls without drag (the
  airbag drag, ~q·20 m² ≈ 15 N at 10 m/s, is < 2 % of its weight: neglected) to the first
  impact (``touchdown``).
* :class:`AirbagImpactPhase`: at the impact state, vertical or horizontal (planet-relative)
  speed above the airbag limits ends the case as ``airbag_overspeed``; the impact speeds are
  the metrics ``airbag_impact_vertical_mps`` and ``airbag_impact_horizontal_mps``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .. import planet
from ..executive import Phase, PhaseEvent
from ..integrate import Event
from ..vehicles.spec import VehicleSpec
from . import guards
from .dynamics import (
    BODY,
    BODY_STATE,
    Array,
    CaseContext,
    IntArray,
    air_data,
    drag_accel,
    kinematics_rhs,
)
from .entry import RestAfterImpactPhase
from .terminal import TERMINAL_GATE_AGL_M, TerminalDescentPhase


def vertical_horizontal(y: Array) -> tuple[Array, Array, Array]:
    """Planet-relative vertical speed (up +), horizontal speed [m/s] and local gravity
    magnitude [m/s²] of body states ``y``."""
    r, v = y[BODY.r], y[BODY.v]
    up = r / np.sqrt(np.sum(r * r, axis=0))
    vz = np.sum(v * up, axis=0)
    vh = np.sqrt(np.maximum(np.sum(v * v, axis=0) - vz * vz, 0.0))
    g = -np.sum(planet.gravity(r) * up, axis=0)
    return vz, vh, g


def ignition_height(descent_mps: Array, impulse_ns: Array, burn_s: Array, mass_kg: Array,
                    g: Array, null_agl_m: Array) -> Array:
    """Ignition-law height above ground [m]: the constant-thrust deceleration from
    ``descent_mps`` ends (null, or burn end) at ``null_agl_m``."""
    a = np.maximum(impulse_ns / (burn_s * mass_kg) - g, 1e-3)
    v = np.maximum(descent_mps, 0.0)
    d = np.where(v / a <= burn_s, v * v / (2.0 * a), v * burn_s - 0.5 * a * burn_s * burn_s)
    return null_agl_m + d


def _ground_short(during: str) -> PhaseEvent:
    def g_ground(t, y, ctx, lanes):
        return air_data(y, ctx, lanes).alt_agl_m

    return PhaseEvent(Event("ground", g_ground, direction=-1), "failure", "ground_impact",
                      outcome="timeline_short", detail=f"reached the ground {during}")


@dataclass
class RadState:
    """Set at RAD ignition (entry of :class:`RadBurnPhase`), per case."""

    t_ignition_s: Array
    #: mass at ignition [kg]
    mass0_kg: Array


class AirbagChutePhase(TerminalDescentPhase):
    """Heatshield jettison → RAD ignition, on the chute (lander on the bridle, one body)."""

    name = "airbag_chute"
    emits_events: tuple[str, ...] = ("rad_ignition", "ground_impact")
    emits_outcomes: tuple[str, ...] = ("timeline_short",)

    def events(self, ctx: CaseContext) -> Sequence[PhaseEvent]:
        def g_fire(t, y, ctx, lanes):
            vz, _, g = vertical_horizontal(y)
            law = ignition_height(-vz, ctx.p("airbag.rad_total_impulse_ns", lanes),
                                  ctx.p("airbag.rad_burn_s", lanes), ctx.mass_kg[lanes], g,
                                  ctx.p("airbag.rad_null_agl_m", lanes))
            fixed = ctx.p("airbag.rad_fire_agl_m", lanes)  # NaN: the ignition law
            h = np.where(np.isfinite(fixed), fixed, law)
            return h - air_data(y, ctx, lanes).alt_agl_m

        def g_gate(t, y, ctx, lanes):
            return air_data(y, ctx, lanes).alt_agl_m - TERMINAL_GATE_AGL_M

        return (PhaseEvent(Event("rad_fire", g_fire, direction=+1), "exit", "rad_ignition"),
                _ground_short("on the chute, before RAD ignition"),
                PhaseEvent(Event("terminal_gate", g_gate, direction=-1, terminal=False),
                           "record", "_terminal_gate"))


class RadBurnPhase(AirbagChutePhase):
    """RAD burn on the chute: thrust I/t_b up, propellant mass flow, until the bridle cut."""

    name = "rad_burn"
    max_duration_s = 60.0
    emits_events = ("bridle_cut", "ground_impact")
    emits_metrics: tuple[str, ...] = ("rad_ignition_agl_m",)

    def __init__(self, vehicle: VehicleSpec):
        super().__init__(vehicle)
        self.dt = min(vehicle.integration.dt_terminal_s, 0.05)

    def enter(self, t: Array, y: Array, ctx: CaseContext, lanes: IntArray) -> Array:
        st = ctx.state_of(RadState)
        st.t_ignition_s[lanes] = t
        st.mass0_kg[lanes] = ctx.mass_kg[lanes]
        agl = air_data(y, ctx, lanes).alt_agl_m
        ctx.metrics.setdefault("rad_ignition_agl_m", np.full(ctx.n, np.nan))[lanes] = agl
        return y

    # The phase ends at the burn end at the latest (the bridle cut), so thrust and mass flow
    # are on throughout it: no discontinuity inside an RK4 step (the step that straddles the
    # burn end is cut back to it by the event, from a smooth right-hand side).
    def mass(self, t: Array, ctx: CaseContext, lanes: IntArray) -> Array:
        """m(t) = m0 − (m_p/t_b)·(t − t0) [kg]."""
        st = ctx.state_of(RadState)
        tau = np.maximum(t - st.t_ignition_s[lanes], 0.0)
        return (st.mass0_kg[lanes]
                - ctx.p("airbag.rad_propellant_kg", lanes) / ctx.p("airbag.rad_burn_s", lanes)
                * tau)

    def thrust(self, t: Array, ctx: CaseContext, lanes: IntArray) -> Array:
        """T = I/t_b [N] (the burn lasts the whole phase)."""
        return ctx.p("airbag.rad_total_impulse_ns", lanes) / ctx.p("airbag.rad_burn_s", lanes)

    def rhs(self, t: Array, y: Array, ctx: CaseContext, lanes: IntArray) -> Array:
        ad = air_data(y, ctx, lanes)
        m = self.mass(t, ctx, lanes)
        acc = drag_accel(ad, self.drag_area(ad.mach, ctx, lanes), m)
        acc = acc + (self.thrust(t, ctx, lanes) / m) * ad.up
        return kinematics_rhs(y, acc)

    def events(self, ctx: CaseContext) -> Sequence[PhaseEvent]:
        def g_cut(t, y, ctx, lanes):
            vz, _, _ = vertical_horizontal(y)
            low = ctx.p("airbag.bridle_cut_agl_m", lanes) - air_data(y, ctx, lanes).alt_agl_m
            done = (t - ctx.state_of(RadState).t_ignition_s[lanes]
                    - ctx.p("airbag.rad_burn_s", lanes))
            return np.maximum(np.maximum(vz, low), done)

        return (PhaseEvent(Event("bridle_cut", g_cut, direction=+1), "exit", "bridle_cut"),
                _ground_short("during the RAD burn, before the bridle cut"))


class AirbagFallPhase(Phase):
    """Bridle cut → first airbag impact: drag-free fall of the lander."""

    name = "airbag_fall"
    max_duration_s = 120.0
    state_blocks = BODY_STATE
    emits_events: tuple[str, ...] = ("touchdown",)

    def __init__(self, vehicle: VehicleSpec):
        self.vehicle = vehicle
        self.dt = min(vehicle.integration.dt_terminal_s, 0.05)

    def enter(self, t: Array, y: Array, ctx: CaseContext, lanes: IntArray) -> Array:
        """The lander (the budget's payload side) leaves the backshell and the RAD."""
        ctx.mass_kg[lanes] = ctx.budget.payload_side_kg[lanes]
        return y

    def rhs(self, t: Array, y: Array, ctx: CaseContext, lanes: IntArray) -> Array:
        return kinematics_rhs(y, np.zeros((3, lanes.size)))

    def observe(self, t: Array, y: Array, ctx: CaseContext, lanes: IntArray) -> dict[str, Array]:
        ad = air_data(y, ctx, lanes)
        return guards.air_guards(ad.alt_m, ad.mach, ctx.atmosphere, {})

    def events(self, ctx: CaseContext) -> Sequence[PhaseEvent]:
        def g_ground(t, y, ctx, lanes):
            return air_data(y, ctx, lanes).alt_agl_m

        return (PhaseEvent(Event("ground", g_ground, direction=-1), "exit", "touchdown"),)


class AirbagImpactPhase(RestAfterImpactPhase):
    """The first impact (the ``touchdown`` state): impact speeds against the airbag limits.

    The lander rests (zero right-hand side) and the phase ends at once; entering it measures the
    planet-relative vertical and horizontal speeds of the impact state itself."""

    name = "airbag_impact"
    end_event = "landed"
    emits_outcomes: tuple[str, ...] = ("airbag_overspeed",)
    emits_metrics: tuple[str, ...] = ("airbag_impact_vertical_mps",
                                      "airbag_impact_horizontal_mps")

    def enter(self, t: Array, y: Array, ctx: CaseContext, lanes: IntArray) -> Array:
        vz, vh, _ = vertical_horizontal(y)
        for key, val in (("airbag_impact_vertical_mps", -vz),
                         ("airbag_impact_horizontal_mps", vh)):
            ctx.metrics.setdefault(key, np.full(ctx.n, np.nan))[lanes] = val
        self.record_impact(t, ctx, lanes)
        return y

    def check_on_entry(self, t, y, ctx, lanes):
        vz = ctx.metrics["airbag_impact_vertical_mps"][lanes]
        vh = ctx.metrics["airbag_impact_horizontal_mps"][lanes]
        lim_z = ctx.p("airbag.vmax_vertical_mps", lanes)
        lim_h = ctx.p("airbag.vmax_horizontal_mps", lanes)
        out = []
        for i in np.flatnonzero((vz > lim_z) | (vh > lim_h)):
            m = np.zeros(lanes.size, dtype=bool)
            m[i] = True
            what = (f"vertical {vz[i]:.3g} m/s > vmax_vertical_mps = {lim_z[i]:g}"
                    if vz[i] > lim_z[i]
                    else f"horizontal {vh[i]:.3g} m/s > vmax_horizontal_mps = {lim_h[i]:g}")
            out.append((m, "airbag_overspeed", f"airbag impact {what}"))
        return out



def airbag_phases(vehicle: VehicleSpec) -> list[Phase]:
    """Chute descent to RAD ignition, RAD burn to bridle cut, fall to the first impact."""
    return [AirbagChutePhase(vehicle), RadBurnPhase(vehicle), AirbagFallPhase(vehicle),
            AirbagImpactPhase()]

