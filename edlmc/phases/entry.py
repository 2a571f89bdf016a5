"""Hypersonic entry of the 70° sphere-cone aeroshell, from entry interface to mortar fire.

Forces: drag C_D(M, Kn)·S·q along the air-relative velocity and optional trim lift
(L/D)·drag at a bank angle (``edlmc.vehicles.aeroshell``; spec entry-and-parachute §2).
Heating: Sutton-Graves stagnation heat rate integrated into the heat-load state
(``edlmc.vehicles.heating``; spec §1.3). Observables: sensed (non-gravitational) deceleration
in Earth g and heat rate; their maxima are located as events (``peak_deceleration``,
``peak_heating``) at the zero of their rate of change along the trajectory.

The deploy trigger of ``[parachute.deploy_trigger]`` ends the phase (``chute_deploy``):
threshold kinds are falling crossings of Mach, dynamic pressure (after its peak), speed or
height above the site; ``time_after_event`` is a time crossing; ``sensed_decel_timer`` arms
when the sensed deceleration first exceeds ``arm_decel_g`` (an internal sub-phase boundary)
and fires ``timer_s`` later (MPF heritage, spec §3.3).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from ..constants import G0_EARTH
from ..executive import Phase, PhaseEvent
from ..integrate import Event
from ..vehicles.heating import sutton_graves_heat_rate
from ..vehicles.spec import VehicleSpec
from . import guards
from .dynamics import (
    IX_HEAT,
    AirData,
    Array,
    CaseContext,
    air_data,
    drag_accel,
    kinematics_rhs,
    lift_accel,
)

#: Half-width of the central difference used for the rate of an observable along the flow [s].
_RATE_EPS_S = 1.0e-3


class CapsuleAero:
    """Aerodynamic acceleration and heating of the closed entry capsule (aeroshell).

    Per-case parameters read from the context: ``aeroshell_cd_scale``, ``lift_to_drag``,
    ``bank_rad``. Optional ``extra_drag_area`` callable adds a drag area [m²] (the parachute).
    """

    def __init__(self, vehicle: VehicleSpec):
        self.aero = vehicle.aeroshell_aero()
        self.area = vehicle.aeroshell_area_m2
        self.nose_radius = vehicle.aeroshell.nose_radius_m

    def accel(self, ad: AirData, ctx: CaseContext, lanes: Array) -> tuple[Array, Array]:
        """(non-gravitational acceleration (3, m), capsule drag area (m,))."""
        cd = self.aero.cd(ad.mach, ad.rho, ctx.p("aeroshell_cd_scale", lanes))
        cda = cd * self.area
        m = ctx.mass_kg[lanes]
        acc = drag_accel(ad, cda, m)
        ld = ctx.p("lift_to_drag", lanes)
        if np.any(ld != 0.0):
            acc = acc + lift_accel(ad, cda, ld, ctx.p("bank_rad", lanes), m)
        return acc, cda

    def heat_rate(self, ad: AirData) -> Array:
        """Stagnation heat rate [W m^-2]."""
        return sutton_graves_heat_rate(ad.rho, ad.speed_air, self.nose_radius)


def _rate_along_flow(phase: Phase, quantity: Callable[[Array, Array, CaseContext, Array], Array],
                     t: Array, y: Array, ctx: CaseContext, lanes: Array) -> Array:
    """d(quantity)/dt along the trajectory by a central difference of ±ε·(dy/dt)."""
    f = phase.rhs(t, y, ctx, lanes)
    hi = quantity(t + _RATE_EPS_S, y + _RATE_EPS_S * f, ctx, lanes)
    lo = quantity(t - _RATE_EPS_S, y - _RATE_EPS_S * f, ctx, lanes)
    return (hi - lo) / (2.0 * _RATE_EPS_S)


class EntryPhase(Phase):
    """Entry interface → deploy trigger (or → the trigger's arming point, see ``stage``).

    ``stage``: ``"full"`` (one phase ending at ``chute_deploy``), ``"arm"`` (ends when the
    sensed-deceleration trigger arms) or ``"timer"`` (ends ``timer_s`` after arming).
    """

    max_duration_s = 2000.0

    def __init__(self, vehicle: VehicleSpec, stage: str = "full"):
        self.vehicle = vehicle
        self.capsule = CapsuleAero(vehicle)
        self.trigger = vehicle.parachute.deploy_trigger
        self.stage = stage
        self.name = "entry" if stage != "timer" else "entry_timer"
        self.dt = vehicle.integration.dt_entry_s

    # -- physics ---------------------------------------------------------------------------
    def rhs(self, t: Array, y: Array, ctx: CaseContext, lanes: Array) -> Array:
        ad = air_data(y, ctx, lanes)
        acc, _ = self.capsule.accel(ad, ctx, lanes)
        dy = kinematics_rhs(y, acc)
        dy[IX_HEAT] = self.capsule.heat_rate(ad)
        return dy

    def _decel_g(self, t: Array, y: Array, ctx: CaseContext, lanes: Array) -> Array:
        acc, _ = self.capsule.accel(air_data(y, ctx, lanes), ctx, lanes)
        return np.sqrt(np.sum(acc * acc, axis=0)) / G0_EARTH

    def _heat_w_cm2(self, t: Array, y: Array, ctx: CaseContext, lanes: Array) -> Array:
        return self.capsule.heat_rate(air_data(y, ctx, lanes)) * 1.0e-4

    def observe(self, t: Array, y: Array, ctx: CaseContext, lanes: Array) -> dict[str, Array]:
        ad = air_data(y, ctx, lanes)
        acc, _ = self.capsule.accel(ad, ctx, lanes)
        return {"decel_g": np.sqrt(np.sum(acc * acc, axis=0)) / G0_EARTH,
                "heat_rate_w_cm2": self.capsule.heat_rate(ad) * 1.0e-4,
                **guards.air_guards(ad.alt_m, ad.mach, ctx.atmosphere,
                                    {"aeroshell_mach_table": self.capsule.aero.table_mach})}

    # -- events ----------------------------------------------------------------------------
    def _arm_key(self) -> str:
        """Context event whose time starts the timer of a two-stage trigger."""
        return "_deploy_arm" if self.trigger.kind == "sensed_decel_timer" else self.trigger.event

    def _trigger_event(self) -> PhaseEvent:
        tr = self.trigger
        kind = tr.kind
        if self.stage == "arm":
            if kind == "sensed_decel_timer":
                arm = tr.arm_decel_g

                def g_arm(t, y, ctx, lanes):
                    return self._decel_g(t, y, ctx, lanes) - arm

                return PhaseEvent(Event("deploy_arm", g_arm, direction=+1), "exit",
                                  "_deploy_arm")
            peak = {"peak_deceleration": self._decel_g, "peak_heating": self._heat_w_cm2}[
                tr.event]

            def g_peak(t, y, ctx, lanes):
                return _rate_along_flow(self, peak, t, y, ctx, lanes)

            return PhaseEvent(Event(tr.event, g_peak, direction=-1), "exit", tr.event)
        if self.stage == "timer" or kind == "time_after_event":
            key = self._arm_key()

            def g_timer(t, y, ctx, lanes):
                return t - (ctx.event_t[key][lanes] + ctx.p("trigger_value", lanes))

            return PhaseEvent(Event("deploy", g_timer, direction=+1), "exit", "chute_deploy")

        def g_threshold(t, y, ctx, lanes):
            ad = air_data(y, ctx, lanes)
            x = {"mach": ad.mach, "dynamic_pressure": ad.q, "velocity": ad.speed_air,
                 "altitude_agl": ad.alt_agl_m}[kind]
            return x - ctx.p("trigger_value", lanes)

        return PhaseEvent(Event("deploy", g_threshold, direction=-1), "exit", "chute_deploy")

    def events(self, ctx: CaseContext) -> Sequence[PhaseEvent]:
        def g_ground(t, y, ctx, lanes):
            return air_data(y, ctx, lanes).alt_agl_m

        def g_peak_decel(t, y, ctx, lanes):
            return _rate_along_flow(self, self._decel_g, t, y, ctx, lanes)

        def g_peak_heat(t, y, ctx, lanes):
            return _rate_along_flow(self, self._heat_w_cm2, t, y, ctx, lanes)

        trigger = self._trigger_event()
        out = [trigger,
               PhaseEvent(Event("ground", g_ground, direction=-1), "failure", "ground_impact",
                          outcome="no_chute_deploy",
                          detail="reached the ground before the deploy trigger fired")]
        for name, fn, quantity in (("peak_deceleration", g_peak_decel, self._decel_g),
                                   ("peak_heating", g_peak_heat, self._heat_w_cm2)):
            if trigger.event.name != name:
                # the maxima that can be the largest are located, so the peak (the logged event
                # and the metric) is exact even where density perturbations give many
                out.append(PhaseEvent(Event(name, fn, direction=-1, terminal=False,
                                            maximum_of=quantity), "record", name))
        return out


def entry_phases(vehicle: VehicleSpec) -> list[Phase]:
    """The entry phase(s) for this vehicle's deploy trigger."""
    tr = vehicle.parachute.deploy_trigger
    if tr.kind == "sensed_decel_timer" or (tr.kind == "time_after_event"
                                           and tr.event != "entry_interface"):
        return [EntryPhase(vehicle, "arm"), EntryPhase(vehicle, "timer")]
    return [EntryPhase(vehicle, "full")]
