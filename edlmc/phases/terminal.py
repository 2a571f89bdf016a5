"""Terminal descent after heatshield jettison: backshell + chute + payload on the open DGB.

The heatshield mass leaves (``heatshield_jettison``; a vehicle without a ``[heatshield]``
starts here at ``chute_inflated`` and drops nothing, the closed capsule's drag being the
``[backshell]`` C_D·A); the suspended system's drag is the DGB C_D(M)·S0 plus the backshell's
own C_D·A (docs/models.md#backshell-drag, #parachute-drag). The speed
passing the vehicle's terminal-speed gate (height above ground) is the ``terminal_speed_mps``
metric; the analytic limit on a uniform column is V_t = sqrt(2 m g / (ρ C_D S))
(docs/models.md#ballistic-coefficients). The phase ends at the ground (``touchdown``) until the
helicopter phases take over.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..executive import Phase, PhaseEvent, RunResult
from ..integrate import Event
from ..vehicles.aeroshell import reference_area
from ..vehicles.parachute import DGBParachute
from ..vehicles.spec import VehicleSpec
from . import guards
from .dynamics import BODY_STATE, Array, CaseContext, IntArray, air_data, drag_accel, kinematics_rhs

#: Height above ground at which the terminal speed on the chute is reported (the
#: ``terminal_speed_mps`` metric) [m]: the 1 km gate of the flight references
#: (docs/models.md#ballistic-coefficients); a reporting point, not a vehicle property.
TERMINAL_GATE_AGL_M = 1000.0


def chute_backshell_drag_area(chute: DGBParachute, mach: Array, ctx: CaseContext,
                              lanes: IntArray) -> Array:
    """Drag area [m²] of the open DGB, C_D0(M)·S0, plus the backshell's own C_D·A, per case
    (``parachute.cd_scale``, ``parachute.diameter_m``, ``backshell.cd``, ``backshell.area_m2``)."""
    s0 = reference_area(ctx.p("parachute.diameter_m", lanes))
    return (chute.cd(mach, ctx.p("parachute.cd_scale", lanes)) * s0
            + ctx.p("backshell.cd", lanes) * ctx.p("backshell.area_m2", lanes))


class TerminalDescentPhase(Phase):
    """Heatshield jettison → ground, on the chute."""

    name = "terminal"
    max_duration_s = 3600.0
    state_blocks = BODY_STATE
    #: declared emissions (docs/architecture.md#events, #outcomes; :mod:`edlmc.vocabulary`)
    emits_events: tuple[str, ...] = ("touchdown",)
    #: by :meth:`finish`, from the ``_terminal_gate`` record
    emits_metrics: tuple[str, ...] = ("terminal_speed_mps",)

    def __init__(self, vehicle: VehicleSpec):
        self.vehicle = vehicle
        self.chute = vehicle.parachute_model()
        self.dt = vehicle.integration.dt_terminal_s

    def enter(self, t: Array, y: Array, ctx: CaseContext, lanes: IntArray) -> Array:
        """The heatshield leaves (if there is one): the mass becomes the budget's entry −
        heatshield."""
        if self.vehicle.heatshield is not None:  # none: nothing was jettisoned
            ctx.mass_kg[lanes] = ctx.budget.after_jettison_kg[lanes]
        return y

    def finish(self, res: RunResult, ctx: CaseContext) -> dict[str, Array]:
        """``terminal_speed_mps``: the speed at the terminal-speed gate (``_terminal_gate``,
        logged by this phase or a subclass flying the chute descent)."""
        gate = res.internal_events.get("_terminal_gate")
        return {} if gate is None else {"terminal_speed_mps": gate["speed_mps"]}

    def drag_area(self, mach: Array, ctx: CaseContext, lanes: IntArray) -> Array:
        """Total drag area of chute + backshell [m²]."""
        return chute_backshell_drag_area(self.chute, mach, ctx, lanes)

    def rhs(self, t: Array, y: Array, ctx: CaseContext, lanes: IntArray) -> Array:
        ad = air_data(y, ctx, lanes)
        acc = drag_accel(ad, self.drag_area(ad.mach, ctx, lanes), ctx.mass_kg[lanes])
        return kinematics_rhs(y, acc)

    def observe(self, t: Array, y: Array, ctx: CaseContext, lanes: IntArray) -> dict[str, Array]:
        ad = air_data(y, ctx, lanes)
        return guards.air_guards(ad.alt_m, ad.mach, ctx.atmosphere,
                                 {"chute_mach_table": self.chute.table_mach})

    def events(self, ctx: CaseContext) -> Sequence[PhaseEvent]:
        def g_gate(t, y, ctx, lanes):
            return air_data(y, ctx, lanes).alt_agl_m - TERMINAL_GATE_AGL_M

        def g_ground(t, y, ctx, lanes):
            return air_data(y, ctx, lanes).alt_agl_m

        return (PhaseEvent(Event("ground", g_ground, direction=-1), "end", "touchdown"),
                PhaseEvent(Event("terminal_gate", g_gate, direction=-1, terminal=False),
                           "record", "_terminal_gate"))


def terminal_phases(vehicle: VehicleSpec) -> list[Phase]:
    return [TerminalDescentPhase(vehicle)]


def analytic_terminal_speed(mass_kg: float, rho: float, drag_area_m2: float,
                            g: float) -> float:
    """V_t = sqrt(2 m g / (ρ C_D S)) [m/s] (docs/models.md#ballistic-coefficients)."""
    return float(np.sqrt(2.0 * mass_kg * g / (rho * drag_area_m2)))
