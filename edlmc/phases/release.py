"""Helicopter extraction, spin-up and the release trigger, under the chute (attached phases).

The body is still the suspended backshell system (the body blocks; the heatshield is gone); its
drag is that of :class:`~edlmc.phases.terminal.TerminalDescentPhase` (DGB C_D(M)·S0 + backshell
C_D·A). The helicopter adds its rotor states (the blocks
:data:`~edlmc.phases.helicopter.HELICOPTER_STATE`):

* :class:`StowedPhase`: heatshield jettison → ``heli_extraction`` at
  ``helicopter.extraction.delay_after_jettison_s`` after ``heatshield_jettison`` [ASSUMED
  timing; the paper gives none]. Ground first: ``timeline_short``.
* :class:`SpinupPhase`: the linkage extracts the helicopter
  (``helicopter.extraction.duration_s``),
  then the PI governor tracks a speed reference ramping from 0 to Ω_cmd in
  ``helicopter.spinup.time_s``, at zero collective (C_T = 0: profile torque only, in the
  near-stagnant flow below the open backshell, Young et al. 2020 as cited by the paper), with
  the motor torque limited to ``helicopter.spinup.torque_limit_nm``:
  I_R Ω̇ = τ_motor − Q_profile/2.
  ``heli_spinup_complete`` when Ω ≥ 0.995 Ω_cmd after the ramp. Failures ``timeline_short``:
  the release altimeter trigger is reached first, or the ground.
* :class:`ArmedPhase`: rotors at speed until the backshell altimeter reading (true AGL with
  a scale error and a bias, per-case parameters) falls to ``helicopter.release.agl_m``:
  ``heli_release``. Ground first: ``timeline_short``.

The rotor's thrust, drag and torque reaction on the 186 kg system are neglected while
attached (C_T = 0).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ..executive import Phase, PhaseEvent
from ..integrate import Event
from ..state import StateLayout
from ..vehicles.rotor import profile_torque_rotor
from ..vehicles.spec import VehicleSpec
from . import guards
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
from .helicopter import (
    HELICOPTER_STATE,
    governor,
    motor_torque_limit,
)
from .terminal import TERMINAL_GATE_AGL_M, TerminalDescentPhase


@dataclass
class SpinupState:
    """Set at ``heli_extraction`` (entry of :class:`SpinupPhase`), per case [s]."""

    #: motor start: extraction + the linkage stroke ``helicopter.extraction.duration_s``
    t_motor_start_s: Array


def altimeter_agl(true_agl: Array, ctx: CaseContext, lanes: IntArray) -> Array:
    """Backshell altimeter reading: true AGL (1 + scale error) + bias."""
    return (true_agl * (1.0 + ctx.p("helicopter.release.altimeter_scale_error", lanes))
            + ctx.p("helicopter.release.altimeter_bias_m", lanes))


def _g_release(t, y, ctx, lanes):
    return (altimeter_agl(air_data(y, ctx, lanes).alt_agl_m, ctx, lanes)
            - ctx.p("helicopter.release.agl_m", lanes))


def _g_ground(t, y, ctx, lanes):
    return air_data(y, ctx, lanes).alt_agl_m


def _timeline_ground(phase: str) -> PhaseEvent:
    return PhaseEvent(Event("ground", _g_ground, direction=-1), "failure", "touchdown",
                      outcome="timeline_short",
                      detail=f"reached the ground during {phase}, before heli_release")


class StowedPhase(TerminalDescentPhase):
    """Terminal descent on the chute with the helicopter stowed, until extraction."""

    name = "heli_stowed"
    #: declared emissions (docs/architecture.md#events, #outcomes; :mod:`edlmc.vocabulary`)
    emits_events = ("heli_extraction", "touchdown")
    emits_outcomes = ("timeline_short",)

    def events(self, ctx: CaseContext) -> Sequence[PhaseEvent]:
        def g_extract(t, y, ctx, lanes):
            return t - (ctx.event_t["heatshield_jettison"][lanes]
                        + ctx.p("helicopter.extraction.delay_after_jettison_s", lanes))

        def g_gate(t, y, ctx, lanes):
            return air_data(y, ctx, lanes).alt_agl_m - TERMINAL_GATE_AGL_M

        return (PhaseEvent(Event("extraction", g_extract, direction=1), "exit",
                           "heli_extraction"),
                _timeline_ground("the stowed descent"),
                PhaseEvent(Event("terminal_gate", g_gate, direction=-1, terminal=False),
                           "record", "_terminal_gate"))


class _AttachedPhase(Phase):
    """Backshell system on the chute with the extracted helicopter's rotors (``omega``,
    ``pi_integral``, ``energy``; the other helicopter blocks stay zero until release)."""

    state_blocks = (*BODY_STATE, *HELICOPTER_STATE)
    #: declared emissions (docs/architecture.md#events, #outcomes; :mod:`edlmc.vocabulary`)
    emits_events: tuple[str, ...] = ("touchdown",)
    emits_outcomes: tuple[str, ...] = ("timeline_short",)

    def __init__(self, vehicle: VehicleSpec):
        assert vehicle.helicopter is not None
        self.vehicle = vehicle
        self.heli = vehicle.helicopter
        self.rp = self.heli.rotor
        self.terminal = TerminalDescentPhase(vehicle)
        self.dt = self.heli.dt_attached_s

    def omega_ref(self, t: Array, ctx: CaseContext, lanes: IntArray) -> Array:
        t0 = ctx.state_of(SpinupState).t_motor_start_s[lanes]
        frac = np.clip((t - t0) / ctx.p("helicopter.spinup.time_s", lanes), 0.0, 1.0)
        return frac * ctx.p("helicopter.spinup.omega_cmd_rad_s", lanes)

    def profile_torque_rotor(self, omega: Array, rho: Array, cd: Array) -> Array:
        """Q/2 at C_T = 0, μ = 0: :func:`edlmc.vehicles.rotor.profile_torque_rotor`."""
        return profile_torque_rotor(self.rp, omega, rho, cd)

    def chute_descent(self, y: Array, ctx: CaseContext, lanes: IntArray) -> tuple[Array, AirData]:
        """Derivative with the suspended system's body blocks on the chute filled in, others 0,
        and the air data at the system."""
        ad = air_data(y, ctx, lanes)
        acc = drag_accel(ad, self.terminal.drag_area(ad.mach, ctx, lanes), ctx.mass_kg[lanes])
        dy = np.zeros_like(y)
        dy[: BODY.size] = kinematics_rhs(y[: BODY.size], acc)
        return dy, ad

    def rhs(self, t: Array, y: Array, ctx: CaseContext, lanes: IntArray) -> Array:
        dy, ad = self.chute_descent(y, ctx, lanes)
        ix = self.layout
        omega = y[ix.omega]
        lim = np.minimum(ctx.p("helicopter.spinup.torque_limit_nm", lanes),
                         motor_torque_limit(self.heli, ctx.p("helicopter.rotor.tau_max", lanes)))
        motor_on = t >= ctx.state_of(SpinupState).t_motor_start_s[lanes]
        tau_m, dint = governor(omega, y[ix.pi_integral], self.omega_ref(t, ctx, lanes),
                               ctx.p("helicopter.spinup.pi_kp", lanes),
                               ctx.p("helicopter.spinup.pi_ki", lanes), lim)
        tau_m = np.where(motor_on, tau_m, 0.0)
        q = self.profile_torque_rotor(omega, ad.rho, ctx.p("helicopter.rotor.cd_mean", lanes))
        dy[ix.omega] = (tau_m - q) / ctx.p("helicopter.spinup.inertia_kg_m2", lanes)
        dy[ix.pi_integral] = np.where(motor_on, dint, 0.0)
        dy[ix.energy] = 2.0 * tau_m * omega
        return dy

    def observe(self, t, y, ctx, lanes):
        ad = air_data(y, ctx, lanes)
        return {"omega": y[self.layout.omega],
                **guards.air_guards(ad.alt_m, ad.mach, ctx.atmosphere,
                                    {"chute_mach_table": self.terminal.chute.table_mach})}


class SpinupPhase(_AttachedPhase):
    """Extraction stroke, then rotor spin-up at zero collective under a torque limit."""

    name = "heli_spinup"
    emits_events = (*_AttachedPhase.emits_events, "heli_spinup_complete")
    max_duration_s = 600.0

    def enter(self, t, y, ctx, lanes):
        y = y.copy()
        for b in HELICOPTER_STATE:
            y[self.layout.slice_of(b.name)] = 0.0
        ctx.state_of(SpinupState).t_motor_start_s[lanes] = (
            t + ctx.p("helicopter.extraction.duration_s", lanes))
        return y

    def check_on_entry(self, t, y, ctx, lanes):
        low = _g_release(t, y, ctx, lanes) <= 0.0
        return [(low, "timeline_short",
                 "heli_extraction below the release altimeter height")] if np.any(low) else []

    def events(self, ctx: CaseContext) -> Sequence[PhaseEvent]:
        ix = self.layout

        def g_done(t, y, ctx, lanes):
            t_end = (ctx.state_of(SpinupState).t_motor_start_s[lanes]
                     + ctx.p("helicopter.spinup.time_s", lanes))
            omega_cmd = ctx.p("helicopter.spinup.omega_cmd_rad_s", lanes)
            return np.minimum(y[ix.omega] - 0.995 * omega_cmd, t - t_end)

        return (PhaseEvent(Event("spinup_complete", g_done, direction=1), "exit",
                           "heli_spinup_complete"),
                PhaseEvent(Event("release_early", _g_release, direction=-1), "failure", None,
                           outcome="timeline_short",
                           detail="release altimeter height reached before spin-up complete"),
                _timeline_ground("spin-up"))


class ArmedPhase(_AttachedPhase):
    """Rotors at speed, waiting for the release altimeter trigger.

    Once spun up, the governor holds Ω at Ω_cmd against the zero-collective profile torque,
    which stays far below the motor limit (≈ 0.4 of 4.41 N·m): Ω and the PI integral are held
    (quasi-steady governor) and the motors supply the profile power. That lets this long phase
    (minutes on the chute) fly at the terminal-descent step instead of the spin-up step.
    """

    name = "heli_armed"
    max_duration_s = 3600.0
    emits_events = (*_AttachedPhase.emits_events, "heli_release")

    def __init__(self, vehicle: VehicleSpec):
        super().__init__(vehicle)
        self.dt = vehicle.integration.dt_terminal_s

    def rhs(self, t: Array, y: Array, ctx: CaseContext, lanes: IntArray) -> Array:
        dy, ad = self.chute_descent(y, ctx, lanes)
        omega = y[self.layout.omega]
        q = self.profile_torque_rotor(omega, ad.rho, ctx.p("helicopter.rotor.cd_mean", lanes))
        dy[self.layout.energy] = 2.0 * q * omega
        return dy

    def events(self, ctx: CaseContext) -> Sequence[PhaseEvent]:
        return (PhaseEvent(Event("release", _g_release, direction=-1), "exit", "heli_release"),
                _timeline_ground("the wait for the release trigger"))


def attached_phases(vehicle: VehicleSpec) -> list[Phase]:
    """Stowed → spin-up → armed (ends at ``heli_release``)."""
    return [StowedPhase(vehicle), SpinupPhase(vehicle), ArmedPhase(vehicle)]


def spun_up_state(layout: StateLayout, vehicle: VehicleSpec, y_system: Array, rho: Array,
                  params: Mapping[str, Array]) -> Array:
    """Full state ``(layout.size, n)`` of the attached system (``y_system``: its first rows)
    with the rotors already at Ω_cmd and the governor integral preset to the profile torque
    (for runs that start at release); ``params``: the batch's per-case parameters (Ω_cmd,
    c̄_d, K_i)."""
    heli = vehicle.helicopter
    assert heli is not None
    n = y_system.shape[1]
    y = np.zeros((layout.size, n))
    y[: y_system.shape[0]] = y_system
    w = np.asarray(params["helicopter.spinup.omega_cmd_rad_s"], dtype=float)
    q = profile_torque_rotor(heli.rotor, w, rho, params["helicopter.rotor.cd_mean"])
    y[layout.omega] = w
    y[layout.pi_integral] = q / np.maximum(params["helicopter.spinup.pi_ki"], 1e-12)
    return y
