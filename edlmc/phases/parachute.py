"""Disk-Gap-Band parachute phases: mortar fire → line stretch → inflation → heatshield jettison.

* ``chute_deploy`` (mortar fire) starts :class:`MortarPhase`; the deploy Mach and q are checked
  against the qualified box (``chute_deploy_out_of_box`` is a soft failure: the case keeps
  flying, the outcome records the first failure and the limit crossed).
* Line stretch follows after the mortar-to-line-stretch delay (docs/models.md#inflation).
* :class:`InflationPhase`: drag area grows as ((t − t_ls)/t_inf)^p with t_inf = n·D0/V_ls;
  it ends at ``chute_inflated``. The opening load is the Knacke-style estimate
  C_x·q_ls·C_D0·S0 at the simulated line-stretch state (metric ``chute_peak_load_n``).
* :class:`SteadyChutePhase`: capsule + fully open DGB until ``heatshield_jettison`` at a delay
  after ``chute_deploy`` (optionally gated on Mach). A vehicle without a ``[heatshield]`` has no
  such phase: its terminal descent starts at ``chute_inflated``.

Drag of the suspended system = capsule aeroshell drag + DGB C_D(M)·S0·fraction
(docs/models.md#parachute-drag). Heating continues to be integrated (negligible below Mach 2).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..executive import Phase, PhaseEvent
from ..integrate import Event
from ..vehicles.aeroshell import reference_area
from ..vehicles.parachute import check_deploy_box, inflation_time, opening_load
from ..vehicles.spec import VehicleSpec
from . import guards
from .dynamics import BODY_STATE, Array, CaseContext, IntArray, air_data, drag_accel, kinematics_rhs
from .entry import CapsuleAero


def _ground_failure(phase: str, before: str = "heatshield jettison") -> PhaseEvent:
    def g_ground(t, y, ctx, lanes):
        return air_data(y, ctx, lanes).alt_agl_m

    return PhaseEvent(Event("ground", g_ground, direction=-1), "failure", "ground_impact",
                      outcome="timeline_short",
                      detail=f"reached the ground during {phase}, before {before}")


def chute_s0_m2(ctx: CaseContext, lanes: IntArray) -> Array:
    """Nominal canopy area S0 = π D0²/4 [m²] of ``parachute.diameter_m`` per case."""
    return reference_area(ctx.p("parachute.diameter_m", lanes))


@dataclass
class InflationState:
    """Set at line stretch (entry of :class:`InflationPhase`), per case [s]."""

    t_line_stretch_s: Array
    #: inflation time t_inf = n D0 / V_ls
    t_inflation_s: Array


class _ChuteBase(Phase):
    """Capsule with the parachute deployed; subclasses define the canopy drag-area fraction."""

    state_blocks = BODY_STATE
    #: declared emissions (docs/architecture.md#events, #outcomes; :mod:`edlmc.vocabulary`)
    emits_events: tuple[str, ...] = ("ground_impact",)
    emits_outcomes: tuple[str, ...] = ("timeline_short",)

    def __init__(self, vehicle: VehicleSpec):
        self.vehicle = vehicle
        self.capsule = CapsuleAero(vehicle)
        self.chute = vehicle.parachute_model()
        self.dt = vehicle.integration.dt_chute_s
        #: the event the chute phases lead to (no heatshield: the inflated chute ends them)
        self.until = ("heatshield jettison" if vehicle.heatshield is not None
                      else "the terminal descent")

    def canopy_fraction(self, t: Array, ctx: CaseContext, lanes: IntArray) -> Array:
        raise NotImplementedError

    def canopy_drag_area(self, t: Array, mach: Array, ctx: CaseContext, lanes: IntArray) -> Array:
        cd = self.chute.cd(mach, ctx.p("parachute.cd_scale", lanes))
        return cd * chute_s0_m2(ctx, lanes) * self.canopy_fraction(t, ctx, lanes)

    def rhs(self, t: Array, y: Array, ctx: CaseContext, lanes: IntArray) -> Array:
        ad = air_data(y, ctx, lanes)
        acc, _ = self.capsule.accel(ad, ctx, lanes)
        acc = acc + drag_accel(ad, self.canopy_drag_area(t, ad.mach, ctx, lanes),
                               ctx.mass_kg[lanes])
        dy = kinematics_rhs(y, acc)
        dy[self.layout.heat_load] = self.capsule.heat_rate(ad, ctx, lanes)
        return dy

    def observe(self, t: Array, y: Array, ctx: CaseContext, lanes: IntArray) -> dict[str, Array]:
        ad = air_data(y, ctx, lanes)
        return guards.air_guards(ad.alt_m, ad.mach, ctx.atmosphere,
                                 {"aeroshell_mach_table": self.capsule.aero.table_mach,
                                  "chute_mach_table": self.chute.table_mach})


class MortarPhase(_ChuteBase):
    """Mortar fire to line stretch: the canopy is not yet open."""

    name = "mortar"
    max_duration_s = 30.0
    emits_outcomes = (*_ChuteBase.emits_outcomes, "chute_deploy_out_of_box")

    def canopy_fraction(self, t, ctx, lanes):
        return np.zeros_like(t)

    def check_on_entry(self, t, y, ctx, lanes):
        ad = air_data(y, ctx, lanes)
        box = {k: ctx.p(f"parachute.deploy_box.{k}", lanes)
               for k in ("mach_min", "mach_max", "q_min_pa", "q_max_pa")}
        chk = check_deploy_box(ad.mach, ad.q, box["mach_min"], box["mach_max"],
                               box["q_min_pa"], box["q_max_pa"])
        out = []
        for limit, mask, val, unit in (("mach_min", chk.mach_low, ad.mach, ""),
                                       ("mach_max", chk.mach_high, ad.mach, ""),
                                       ("q_min_pa", chk.q_low, ad.q, " Pa"),
                                       ("q_max_pa", chk.q_high, ad.q, " Pa")):
            if np.any(mask):
                lim = box[limit]
                what = "Mach" if limit.startswith("mach") else "q"
                for i in np.flatnonzero(mask):
                    m = np.zeros(lanes.size, dtype=bool)
                    m[i] = True
                    rel = "<" if limit.endswith("min") or limit == "q_min_pa" else ">"
                    out.append((m, "chute_deploy_out_of_box",
                                f"chute_deploy {what} {val[i]:.3g}{unit} {rel} {limit} = "
                                f"{float(lim[i]):g}{unit}"))
        return out

    def events(self, ctx: CaseContext) -> Sequence[PhaseEvent]:
        def g_ls(t, y, ctx, lanes):
            return t - (ctx.event_t["chute_deploy"][lanes]
                        + ctx.p("parachute.line_stretch_delay_s", lanes))

        return (PhaseEvent(Event("line_stretch", g_ls, direction=+1), "exit", "_line_stretch"),
                _ground_failure("parachute deployment", self.until))


class InflationPhase(_ChuteBase):
    """Line stretch to full inflation; the drag area grows with the inflation law."""

    name = "inflation"
    max_duration_s = 30.0
    emits_events = (*_ChuteBase.emits_events, "chute_inflated")
    emits_metrics = ("chute_peak_load_n",)

    def enter(self, t, y, ctx, lanes):
        ad = air_data(y, ctx, lanes)
        st = ctx.state_of(InflationState)
        st.t_line_stretch_s[lanes] = t
        st.t_inflation_s[lanes] = inflation_time(ctx.p("parachute.diameter_m", lanes),
                                                 ad.speed_air,
                                                 ctx.p("parachute.inflation_n", lanes))
        # Knacke's estimate with the subsonic C_D0 (DGBParachute.opening_load), per case
        cd0 = self.chute.table_cd[0] * ctx.p("parachute.cd_scale", lanes)
        load = opening_load(ad.q, cd0, chute_s0_m2(ctx, lanes),
                            ctx.p("parachute.opening_load_factor", lanes))
        ctx.metrics.setdefault("chute_peak_load_n", np.full(ctx.n, np.nan))[lanes] = load
        return y

    def canopy_fraction(self, t, ctx, lanes):
        st = ctx.state_of(InflationState)
        x = (t - st.t_line_stretch_s[lanes]) / st.t_inflation_s[lanes]
        return np.clip(x, 0.0, 1.0) ** ctx.p("parachute.inflation_exponent", lanes)

    def events(self, ctx: CaseContext) -> Sequence[PhaseEvent]:
        def g_inflated(t, y, ctx, lanes):
            st = ctx.state_of(InflationState)
            return t - (st.t_line_stretch_s[lanes] + st.t_inflation_s[lanes])

        return (PhaseEvent(Event("inflated", g_inflated, direction=+1), "exit",
                           "chute_inflated"),
                _ground_failure("parachute inflation", self.until))


class SteadyChutePhase(_ChuteBase):
    """Fully inflated DGB with the heatshield still on, until heatshield jettison."""

    name = "chute"
    max_duration_s = 1200.0
    emits_events = (*_ChuteBase.emits_events, "heatshield_jettison")

    def __init__(self, vehicle: VehicleSpec):
        super().__init__(vehicle)
        self.dt = vehicle.integration.dt_terminal_s
        if vehicle.heatshield is None:
            raise ValueError(f"vehicle {vehicle.name!r} has no [heatshield] to jettison")

    def canopy_fraction(self, t, ctx, lanes):
        return np.ones_like(t)

    def events(self, ctx: CaseContext) -> Sequence[PhaseEvent]:
        def g_jettison(t, y, ctx, lanes):
            g = t - (ctx.event_t["chute_deploy"][lanes]
                     + ctx.p("heatshield.jettison_delay_s", lanes))
            gate = ctx.p("heatshield.jettison_mach_max", lanes)  # NaN: no gate
            gated = np.isfinite(gate)
            if np.any(gated):
                # both conditions: time elapsed and Mach at or below the gate (scaled to ~s)
                g = np.where(gated, np.minimum(g, 10.0 * (gate - air_data(y, ctx, lanes).mach)),
                             g)
            return g

        return (PhaseEvent(Event("jettison", g_jettison, direction=+1), "exit",
                           "heatshield_jettison"),
                _ground_failure("the parachute phase"))


def parachute_phases(vehicle: VehicleSpec) -> list[Phase]:
    """Mortar, inflation and (with a heatshield to jettison) steady-chute phases of this
    vehicle; without a heatshield the next family starts at ``chute_inflated``."""
    head: list[Phase] = [MortarPhase(vehicle), InflationPhase(vehicle)]
    return head + ([SteadyChutePhase(vehicle)] if vehicle.heatshield is not None else [])
