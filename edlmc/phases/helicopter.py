"""Helicopter flight after release: separation coast, braking, hover approach and capture,
hover hold.

Two bodies share the case's atmosphere column (docs/models.md#backshell-after-release,
docs/models.md#atmosphere-dispersion):

* body blocks ``r``, ``v``: the **helicopter** (4.141 kg) from ``heli_release`` on (before it,
  the suspended backshell system); ``heat_load`` keeps the entry heat load;
* ``backshell_r``, ``backshell_v``: the **backshell + chute** (181.9 kg: backshell + chute + the
  36.9 kg that stays with it), point mass with drag C_D0(M)·S0 + backshell C_D·A;
* rotor speed Ω, PI-governor integral, thrust-axis tilt vector (2), battery energy [J], time
  inside the Johnson N-X band [s], cumulative torque-saturation time [s], hover-criteria timer
  [s], time with the separation above its minimum [s] (arms recontact), time closing on the
  backshell once armed [s], the air-relative displacement of hover capture [m]
  (:data:`HELICOPTER_STATE`, read by name: ``y[self.layout.omega]``).

Helicopter dynamics (docs/models.md#rotor-chain, #helicopter-dynamics):
m V̇ = T n + D_fuselage + m g (+ rotating-frame terms); thrust along the thrust axis n, whose tilt
follows the guidance command as a first-order response with rate and tilt limits. Rotor speed:
I_R Ω̇ = τ_motor − Q/2 per motor, the motor torque from a PI governor on Ω (the paper's PI
controller keeping the tip speed) saturated at τ_max. Control modes (docs/models.md#control-modes):

* **Mode A** (default, the paper's): C_T/σ commanded and held, so the VRS model acts only on
  inflow, torque, power and collective; where Q_rotor would exceed τ_max, C_T/σ is reduced to
  the torque limit (the thrust loss of torque saturation, logged as saturation time).
* **Mode B** [ASSUMED]: the collective is commanded, θ_75 = θ_ff + K_vz (V_d − V_d,ref), with
  θ_ff the uniform-inflow collective of the wanted C_T/σ using the *baseline* inflow (the
  controller's model does not know the VRS bump) and V_d,ref a constant-deceleration descent
  profile; the thrust follows from blade-element theory with the VRS inflow, so the N-X band
  shows its thrust loss and the vertical-speed loop has to fight it.

Guidance (docs/models.md#guidance, #backshell-after-release; all per-case parameters): separation
coast at zero thrust (Mode A C_T/σ = 0, i.e. the collective set for zero thrust — the paper's
"negative collective at deployment"), then braking (α = 90° or VRS-avoiding α_safe) with a lateral
divert toward a heading while the horizontal offset from the backshell is small, then PD hover
capture (its start, until the air speed is below twice the hover speed, flown as ``heli_approach``
at a coarser step: a step schedule, not a different law), the ``hover`` event
(docs/models.md#hover-and-failures criteria sustained), and a hover hold until the backshell has
passed below (so a backshell falling onto a hovering helicopter is still seen).

Failures: ``recontact`` (separation below the minimum once it has first opened beyond it, or
bodies touching before it ever opened; d = |r_h − r_b| − (R_backshell + R_rotor)),
``rotor_limit`` (torque saturation time, Ω above Ω_max, advancing-tip Mach, VRS exposure),
``ground_impact`` (below h_min before hover).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .. import planet
from ..constants import R_AREOID
from ..executive import Phase, PhaseEvent, RunResult
from ..integrate import AdaptiveControl, BoolArray, Event
from ..state import StateBlock
from ..vehicles.helicopter import (
    HelicopterSpec,
    RotorState,
    inflow_table,
    rotor_state,
    rotor_state_mode_b,
)
from ..vehicles.inflow import vrs_penetration
from ..vehicles.spec import VehicleSpec
from . import guards
from . import guidance as gd
from .dynamics import (
    BODY_STATE,
    Array,
    CaseContext,
    IntArray,
    StateMemo,
    air_data,
    air_data_pair,
    drag_accel,
    local_up_east_north,
)
from .terminal import chute_backshell_drag_area

#: State blocks of the helicopter phases (docs/architecture.md#phases), after the body's
#: (:data:`~edlmc.phases.dynamics.BODY_STATE`; from release on the body is the helicopter).
#: The attached phases (:mod:`edlmc.phases.release`) declare them too: one set of rows.
HELICOPTER_STATE = (
    StateBlock("backshell_r", 3, "m", "planet-fixed position of the backshell + chute"),
    StateBlock("backshell_v", 3, "m/s", "planet-relative velocity of the backshell + chute"),
    StateBlock("omega", 1, "rad/s", "rotor speed"),
    StateBlock("pi_integral", 1, "rad", "rotor-speed governor integral of the speed error"),
    StateBlock("tilt_east", 1, "rad", "thrust-axis tilt toward east"),
    StateBlock("tilt_north", 1, "rad", "thrust-axis tilt toward north"),
    StateBlock("energy", 1, "J", "battery energy used"),
    StateBlock("vrs_time", 1, "s", "time inside the vortex-ring-state band"),
    StateBlock("saturation_time", 1, "s", "cumulative rotor torque-saturation time"),
    StateBlock("hover_time", 1, "s", "hover-criteria timer"),
    StateBlock("armed_time", 1, "s", "time with the separation above its minimum"),
    StateBlock("closing_time", 1, "s", "time closing on the backshell once armed"),
    # the hover hold point moves with the air at the helicopter
    StateBlock("air_displacement", 3, "m",
               "air-relative displacement since hover-capture entry"),
)

#: Metrics of the helicopter phases (docs/architecture.md#case-table), by
#: :meth:`HeliFlightPhase.finish`: the release, hover and monitor metrics, the terminal speed
#: at release where the gate was not reached, and the rotor and separation maxima kept only
#: for released cases.
HELICOPTER_METRICS = ("vrs_time_s", "energy_used_wh", "torque_saturation_s",
                      "release_alt_agl_m", "terminal_speed_mps", "hover_alt_agl_m",
                      "alt_loss_release_to_hover_m", "time_release_to_hover_s",
                      "min_separation_m", "closest_approach_m", "max_rotor_torque_nm",
                      "max_ct_sigma", "max_vrs_penetration", "max_rotor_power_w")

#: The separation coast's share of the flight tolerances when it steps adaptively: on the
#: 308-case ``mad-highlands`` chunk against RK4 at 5 ms, a tenth left every hover, VRS and
#: separation error at or below that of the fixed 20 ms step, in 103 instead of 245
#: evaluations per lane; the flight tolerances themselves (1e-6) let one case's hover height
#: move by 0.20 m (docs/models.md#integration).
COAST_TOL_FACTOR = 0.1


@dataclass
class FlightState:
    """Set at the entry of each post-release phase, per case [s]."""

    t_phase_s: Array


@dataclass
class ReleaseState:
    """Set at the release transition (:func:`release_transition`), per case."""

    t_release_s: Array
    #: planet-relative speed of the suspended system at release [m/s]
    speed_mps: Array


@dataclass
class BrakeState:
    """Set at the entry of :class:`BrakingPhase`, per case: the guidance's constants."""

    t_brake_s: Array
    #: divert heading (sin, cos of ``helicopter.guidance_params.divert_azimuth_deg``)
    divert_sin_az: Array
    divert_cos_az: Array
    divert_tilt_rad: Array
    #: Mode B reference: descent rate at braking entry [m/s] and its deceleration [m/s²]
    descent0_mps: Array
    aref_mps2: Array


@dataclass
class HoverState:
    """Set at ``hover`` (entry of :class:`HoverHoldPhase`), per case [s]."""

    t_hover_s: Array


def motor_torque_limit(heli: HelicopterSpec, tau_max: Array) -> Array:
    """Per-motor torque limit: τ_max per motor (default) or τ_max/2 when it bounds the pair."""
    return tau_max if heli.rotor.tau_max_applies == "per_motor" else 0.5 * tau_max


def governor(omega: Array, integ: Array, omega_ref: Array, kp: Array, ki: Array,
             tau_lim: Array) -> tuple[Array, Array]:
    """PI rotor-speed governor with clamping anti-windup: (motor torque, d integral/dt)."""
    e = omega_ref - omega
    tau_cmd = kp * e + ki * integ
    tau_m = np.minimum(np.maximum(tau_cmd, -tau_lim), tau_lim)
    wind = ((tau_cmd > tau_lim) & (e > 0.0)) | ((tau_cmd < -tau_lim) & (e < 0.0))
    return tau_m, np.where(wind, 0.0, e)


@dataclass
class Command:
    """Guidance output for a batch of lanes."""

    n_cmd: Array  # (3, m) wanted thrust axis
    ct_sigma: Array  # (m,) wanted C_T/σ (Mode A command; Mode B feedforward)
    descent_ref: Array  # (m,) Mode B descent-rate reference [m/s]
    vz_gain: Array  # (m,) Mode B vertical-speed gain [rad/(m/s)] (0: no feedback)
    hover_active: bool = False


@dataclass
class HeliEval:
    """Everything the helicopter phases compute at one batch of states."""

    dy: Array
    rs: RotorState
    n: Array
    v_air: Array
    vx: Array
    vz: Array
    alt_agl: Array
    separation: Array
    in_vrs: BoolArray
    vrs_pen: Array  # signed depth into the N-X band (> 0 inside), see vrs_penetration
    tip_mach: Array
    tau_motor: Array
    bs_alt_agl: Array
    bs_above: Array  # backshell altitude minus helicopter altitude [m]
    rho: Array
    range_rate: Array  # d|r_h - r_b|/dt [m/s], < 0 while the bodies close on each other


class HeliFlightPhase(Phase):
    """Base of the post-release helicopter phases (two bodies, rotor, attitude)."""

    state_blocks = (*BODY_STATE, *HELICOPTER_STATE)
    #: per-step guidance law; subclasses override :meth:`command`
    name = "heli"
    #: declared emissions (docs/architecture.md#events, #outcomes; :mod:`edlmc.vocabulary`)
    emits_events: tuple[str, ...] = ("ground_impact", "vrs_entry", "vrs_exit")
    emits_outcomes: tuple[str, ...] = ("recontact", "rotor_limit", "ground_impact")
    #: the family's metrics (:meth:`finish`; ``release_alt_agl_m`` also by
    #: :func:`release_transition`)
    emits_metrics: tuple[str, ...] = HELICOPTER_METRICS

    def __init__(self, vehicle: VehicleSpec):
        if vehicle.helicopter is None:
            raise ValueError(f"vehicle {vehicle.name!r} has no [helicopter] section")
        self.vehicle = vehicle
        self.heli: HelicopterSpec = vehicle.helicopter
        self.rp = self.heli.rotor
        self.dt = self.heli.dt_s
        self.chute = vehicle.parachute_model()
        self._memo = StateMemo()
        inflow_table(self.rp.xe_closure, self.rp.attenuation)  # build the table up front

    # ---- guidance (override) ---------------------------------------------------------------
    def flight_control(self, tighten: float = 1.0) -> AdaptiveControl | None:
        """The adaptive stepping of braking and hover capture (``flight_rtol`` set):
        Dormand–Prince 5(4) on every row, timers included (their switching costs a few
        rejected tries each; docs/models.md#integration); None: fixed-step RK4. ``tighten``
        scales both tolerances (the separation coast's tenth)."""
        rtol = self.heli.flight_rtol
        return None if rtol is None else AdaptiveControl(rtol=tighten * rtol,
                                                         atol=tighten * 1e-4)

    def command(self, t: Array, y: Array, ctx: CaseContext, lanes: IntArray, ad, up: Array,
                east: Array, north: Array, v_h_brake: Array, n_act: Array, g_vec: Array,
                drag: Array) -> Command:
        """Guidance at the lanes' states; ``n_act`` is the current thrust axis, ``g_vec`` the
        gravitational acceleration and ``drag`` the fuselage drag force [N] at the helicopter."""
        raise NotImplementedError

    # ---- shared evaluation ---------------------------------------------------------------
    def evaluate(self, t: Array, y: Array, ctx: CaseContext, lanes: IntArray) -> HeliEval:
        """The helicopter physics at ``(t, y)``, memoised: the step-end events, observables and
        the next step's first stage share one evaluation."""
        return self._memo.get(t, y, lanes, lambda: self._evaluate(t, y, ctx, lanes))

    def _evaluate(self, t: Array, y: Array, ctx: CaseContext, lanes: IntArray) -> HeliEval:
        p = lambda name: ctx.p(name, lanes)  # noqa: E731
        rp = self.rp
        ix = self.layout
        r = y[ix.r]
        frame, (ad, adb), (g_h, g_b), (rot_h, rot_b) = air_data_pair(
            y[ix.r], y[ix.v], y[ix.backshell_r], y[ix.backshell_v], ctx, lanes)
        up, east, north, _ = frame
        omega = y[ix.omega]
        n = gd.tilt_to_axis(y[ix.tilt_east], y[ix.tilt_north], up, east, north)
        va = ad.v_air
        vz = gd.dot(va, n)
        vperp = va - vz * n
        vx = gd.norm(vperp)
        rho = ad.rho
        f, k = p("helicopter.rotor.vrs_f"), p("helicopter.rotor.k_induced")
        cd = p("helicopter.rotor.cd_mean")
        tau_max = p("helicopter.rotor.tau_max")
        ct_max = p("helicopter.rotor.ct_sigma_max")
        mass = p("helicopter.rotor.mass")
        tip = omega * rp.radius
        v_h_brake = np.sqrt(np.maximum(p("helicopter.guidance_params.ct_sigma_brake"), 1e-9)
                            * rp.solidity
                            * tip * tip / 2.0)
        speed = ad.speed_air
        drag = -0.5 * rp.fuselage_cd * rho * rp.fuselage_area * speed * va
        cmd = self.command(t, y, ctx, lanes, ad, up, east, north, v_h_brake, n, g_h, drag)
        c_cmd = np.minimum(np.maximum(cmd.ct_sigma, 0.0), ct_max)
        if self.heli.control_mode == "A":
            rs = rotor_state(rp, c_cmd, omega, rho, vx, vz, f, k, cd, tau_max)
        else:
            # controller model: baseline inflow (f = 0) at the wanted thrust
            model = rotor_state(rp, c_cmd, omega, rho, vx, vz, 0.0 * f, k, cd, tau_max,
                                saturate=False)
            descent = -gd.dot(ad.v_air, up)
            theta = (6.0 * c_cmd / rp.lift_slope + 1.5 * model.lam
                     + cmd.vz_gain * (descent - cmd.descent_ref))
            th_max = np.radians(p("helicopter.guidance_params.modeb_theta_max_deg"))
            theta = np.clip(theta, -th_max, th_max)
            rs = rotor_state_mode_b(rp, theta, omega, rho, vx, vz, f, k, cd)
            over = rs.ct_sigma > ct_max
            if np.any(over):
                # ideal loading limiter (docs/models.md#hover-and-failures): the collective is
                # lowered to the value whose blade-element solution is C_T/σ_max,
                # θ = 6 c_max/a + 1.5 λ(c_max)
                rs_max = rotor_state(rp, ct_max, omega, rho, vx, vz, f, k, cd, tau_max,
                                     saturate=False)
                for name in ("ct_sigma", "thrust", "v_h", "v_induced", "lam", "mu", "vx_hat",
                             "vz_hat", "torque", "torque_rotor", "power", "theta75"):
                    setattr(rs, name, np.where(over, getattr(rs_max, name), getattr(rs, name)))
        # forces on the helicopter
        acc = (rs.thrust * n + drag) / mass
        dy = np.zeros_like(y)
        dy[ix.r] = y[ix.v]
        dy[ix.v] = (g_h + rot_h + acc)
        # backshell + chute
        area = chute_backshell_drag_area(self.chute, adb.mach, ctx, lanes)
        accb = drag_accel(adb, area, ctx.budget.backshell_side_kg[lanes])
        rb, vb = y[ix.backshell_r], y[ix.backshell_v]
        dy[ix.backshell_r] = vb
        dy[ix.backshell_v] = (g_b + rot_b + accb)
        # rotor speed and governor
        tau_lim = motor_torque_limit(self.heli, tau_max)
        tau_m, dint = governor(omega, y[ix.pi_integral], p("helicopter.spinup.omega_cmd_rad_s"),
                               p("helicopter.spinup.pi_kp"),
                               p("helicopter.spinup.pi_ki"), tau_lim)
        dy[ix.omega] = (tau_m - rs.torque_rotor) / p("helicopter.spinup.inertia_kg_m2")
        dy[ix.pi_integral] = dint
        dy[ix.energy] = 2.0 * tau_m * omega
        # attitude
        te_c, tn_c = gd.axis_to_tilt(cmd.n_cmd, up, east, north,
                                     np.radians(p("helicopter.attitude.tilt_max_deg")))
        dte, dtn = gd.attitude_rate(y[ix.tilt_east], y[ix.tilt_north], te_c, tn_c,
                                    p("helicopter.attitude.tau_s"),
                                    np.radians(p("helicopter.attitude.rate_max_deg_s")))
        dy[ix.tilt_east] = dte
        dy[ix.tilt_north] = dtn
        # monitors
        # inside the N-X band <=> penetration > 0 (the same comparisons, see inflow.in_vrs)
        pen = np.asarray(vrs_penetration(rs.vx_hat, rs.vz_hat), dtype=float)
        vrs = (pen > 0.0) & (rs.thrust > 1e-6)
        dy[ix.vrs_time] = vrs.astype(float)
        dy[ix.saturation_time] = rs.saturated.astype(float)
        if cmd.hover_active:
            acc_tot = gd.norm(dy[ix.v])
            ok = ((ad.speed_air <= p("helicopter.hover.speed_max_mps"))
                  & (acc_tot <= p("helicopter.hover.accel_max_mps2"))
                  & (ad.alt_agl_m >= p("helicopter.hover.h_min_m")) & ~rs.saturated
                  & (omega <= p("helicopter.rotor.omega_max")
                     * (1.0 + p("helicopter.limits.omega_margin"))))
            dy[ix.hover_time] = np.where(ok, 1.0, np.where(y[ix.hover_time] > 0.0, -10.0, 0.0))
        sep = (gd.norm(r - rb) - p("helicopter.limits.backshell_radius_m") - rp.radius)
        armed = y[ix.armed_time] > 0.0
        dy[ix.armed_time] = (sep > p("helicopter.limits.min_separation_m")).astype(float)
        rel = r - rb
        range_rate = gd.dot(rel, y[ix.v] - vb) / np.maximum(gd.norm(rel), 1e-9)
        dy[ix.closing_time] = (armed & (range_rate < -0.01)).astype(float)
        dy[ix.air_displacement] = va
        mtip = (tip + vx) / ad.a
        return HeliEval(dy=dy, rs=rs, n=n, v_air=va, vx=vx, vz=vz, alt_agl=ad.alt_agl_m,
                        bs_above=adb.alt_m - ad.alt_m, rho=rho,
                        separation=sep, in_vrs=vrs, vrs_pen=pen, tip_mach=mtip, tau_motor=tau_m,
                        bs_alt_agl=adb.alt_agl_m, range_rate=range_rate)

    # ---- Phase hooks -------------------------------------------------------------------
    def enter(self, t: Array, y: Array, ctx: CaseContext, lanes: IntArray) -> Array:
        ctx.state_of(FlightState).t_phase_s[lanes] = t
        return self.on_enter(t, y, ctx, lanes)

    def on_enter(self, t: Array, y: Array, ctx: CaseContext, lanes: IntArray) -> Array:
        return y

    def rhs(self, t: Array, y: Array, ctx: CaseContext, lanes: IntArray) -> Array:
        return self.evaluate(t, y, ctx, lanes).dy

    def observe(self, t: Array, y: Array, ctx: CaseContext, lanes: IntArray) -> dict[str, Array]:
        ev = self.evaluate(t, y, ctx, lanes)
        ix = self.layout
        armed = y[ix.armed_time] > 0.0
        # separation metrics (docs/models.md#backshell-after-release). `min_separation_m`, the
        # quantity the recontact check tests: the closest approach while the check is armed (the
        # bodies have opened beyond the minimum) once they close again, and the separation at
        # the backshell's pass of the helicopter's altitude (sampled exactly at the located
        # `_backshell_pass` event) if armed by then. `closest_approach_m`, raw: the same
        # whether armed or not, plus any sample where the bodies close on each other (the
        # release moment itself, d = extraction offset - radii, is an opening and not counted)
        closing = armed & (y[ix.closing_time] > 0.0)
        passing = np.abs(ev.bs_above) < 1e-3
        approach = closing | passing | (ev.range_rate < -0.01)
        return {"omega": y[ix.omega], "torque_rotor": ev.rs.torque_rotor,
                "ct_sigma": ev.rs.ct_sigma, "power_w": ev.rs.power,
                "neg_separation": np.where(armed & (closing | passing), -ev.separation, -np.inf),
                "neg_approach": np.where(approach, -ev.separation, -np.inf),
                "vrs_penetration": np.where(ev.rs.thrust > 1e-6, ev.vrs_pen, -np.inf),
                guards.key("rotor_advance_ratio"): guards.advance_ratio_excess(ev.rs.mu),
                guards.key("atmosphere_grid"): guards.atmosphere_excess(
                    gd.norm(y[ix.r]) - R_AREOID, ctx.atmosphere)}

    def derived(self, t: Array, y: Array, ctx: CaseContext, lanes: IntArray) -> dict[str, Array]:
        """Time-history quantities for the trajectory output (VRS plane, rotor, backshell)."""
        ev = self.evaluate(t, y, ctx, lanes)
        rs = ev.rs
        on = rs.thrust > 1e-6  # the VRS plane is undefined at zero thrust
        vh = np.where(on, np.maximum(rs.v_h, 1e-8), np.nan)
        ix = self.layout
        up = local_up_east_north(y[ix.r])[0]
        vel = y[ix.v]
        vert = gd.dot(vel, up)
        horiz = gd.norm(vel - vert * up)
        tilt = np.sqrt(y[ix.tilt_east] ** 2 + y[ix.tilt_north] ** 2)
        return {"vx_over_vh": np.where(on, rs.vx_hat, np.nan),
                "vz_over_vh": np.where(on, rs.vz_hat, np.nan),
                "vi_over_vh": rs.v_induced / vh, "v_h_mps": rs.v_h,
                "vx_rotor_mps": ev.vx, "vz_rotor_mps": ev.vz, "rho_kg_m3": ev.rho,
                "vertical_speed_mps": vert, "horizontal_speed_mps": horiz,
                "ct_sigma": rs.ct_sigma, "thrust_n": rs.thrust, "omega_rad_s": y[ix.omega],
                "torque_rotor_nm": rs.torque_rotor, "motor_torque_nm": ev.tau_motor,
                "power_w": rs.power, "theta75_deg": np.degrees(rs.theta75),
                "tilt_deg": np.degrees(tilt), "in_vrs": ev.in_vrs.astype(float),
                "tip_mach": ev.tip_mach, "separation_m": ev.separation,
                "backshell_alt_agl_m": ev.bs_alt_agl, "energy_wh": y[ix.energy] / 3600.0}

    def finish(self, res: RunResult, ctx: CaseContext) -> dict[str, Array]:
        """The helicopter metrics (docs/architecture.md#case-table) from the events and the
        final monitor blocks; once for the family (the first flight phase of the chain)."""
        rel = res.events.get("heli_release")
        if rel is None:
            return {}
        m = res.metrics
        ix = self.layout
        y = res.final_y
        released = np.isfinite(rel["t_s"])
        ext = res.events.get("heli_extraction")
        extracted = np.isfinite(ext["t_s"]) if ext is not None else released
        out = {"vrs_time_s": np.where(released, y[ix.vrs_time], np.nan),
               "energy_used_wh": np.where(extracted, y[ix.energy] / 3600.0, np.nan),
               "torque_saturation_s": np.where(released, y[ix.saturation_time], np.nan),
               "release_alt_agl_m": np.where(released, rel["alt_agl_m"], np.nan)}
        # the chute's terminal speed at the gate, or (released above the gate) at release
        ts = m.get("terminal_speed_mps", np.full(res.n, np.nan))
        out["terminal_speed_mps"] = np.where(np.isfinite(ts), ts,
                                             np.where(released, rel["speed_mps"], np.nan))
        hov = res.events.get("hover")
        if hov is not None:
            out["hover_alt_agl_m"] = hov["alt_agl_m"]
            out["alt_loss_release_to_hover_m"] = rel["alt_mola_m"] - hov["alt_mola_m"]
            out["time_release_to_hover_s"] = hov["t_s"] - rel["t_s"]
        for k in ("min_separation_m", "closest_approach_m", "max_rotor_torque_nm",
                  "max_ct_sigma", "max_vrs_penetration", "max_rotor_power_w"):
            if k in m:
                out[k] = np.where(released, m[k], np.nan)
        return out

    # ---- events ------------------------------------------------------------------------
    def common_events(self, ctx: CaseContext, before_hover: bool = True) -> list[PhaseEvent]:
        heli = self.heli
        ix = self.layout
        out: list[PhaseEvent] = []

        def g_recontact(t, y, ctx, lanes):
            sep = self.evaluate(t, y, ctx, lanes).separation
            return np.where(y[ix.armed_time] > 0.0,
                            sep - ctx.p("helicopter.limits.min_separation_m", lanes),
                            sep)

        if heli.recontact_check:
            out.append(PhaseEvent(Event("recontact", g_recontact, direction=-1), "failure",
                                  None, outcome="recontact",
                                  detail=(f"helicopter-backshell separation below the minimum "
                                          f"({heli.limits.min_separation_m:g} m beyond the "
                                          f"bodies' radii) during {self.name}")))

        def g_sat(t, y, ctx, lanes):
            return y[ix.saturation_time] - ctx.p("helicopter.limits.torque_saturation_max_s", lanes)

        def g_omega(t, y, ctx, lanes):
            return y[ix.omega] - ctx.p("helicopter.rotor.omega_max", lanes) * (
                1.0 + ctx.p("helicopter.limits.omega_margin", lanes))

        def g_vrs(t, y, ctx, lanes):
            return y[ix.vrs_time] - ctx.p("helicopter.limits.vrs_time_max_s", lanes)

        out += [
            PhaseEvent(Event("torque_saturation", g_sat, direction=1), "failure", None,
                       outcome="rotor_limit",
                       detail=f"motor torque saturated (Q_rotor > tau_max) longer than "
                              f"{heli.limits.torque_saturation_max_s:g} s in {self.name}"),
            PhaseEvent(Event("overspeed", g_omega, direction=1), "failure", None,
                       outcome="rotor_limit", detail=f"rotor speed above omega_max in "
                                                     f"{self.name}"),
            PhaseEvent(Event("vrs_exposure", g_vrs, direction=1), "failure", None,
                       outcome="rotor_limit",
                       detail=f"time in the Johnson N-X band above "
                              f"{heli.limits.vrs_time_max_s:g} s"),
        ]
        if heli.limits.mtip_check:
            def g_mtip(t, y, ctx, lanes):
                return (self.evaluate(t, y, ctx, lanes).tip_mach
                        - ctx.p("helicopter.rotor.mtip_max", lanes))

            out.append(PhaseEvent(Event("tip_mach", g_mtip, direction=1), "failure", None,
                                  outcome="rotor_limit",
                                  detail=f"advancing-tip Mach above "
                                         f"{heli.rotor.mtip_max:g} in {self.name}"))
        if before_hover:
            def g_hmin(t, y, ctx, lanes):
                return (self.evaluate(t, y, ctx, lanes).alt_agl
                        - ctx.p("helicopter.hover.h_min_m", lanes))

            out.append(PhaseEvent(Event("below_h_min", g_hmin, direction=-1), "failure", None,
                                  outcome="ground_impact",
                                  detail=f"no hover above h_min = {heli.hover.h_min_m:g} m AGL "
                                         f"(descended below it in {self.name})"))
        else:
            def g_ground(t, y, ctx, lanes):
                return self.evaluate(t, y, ctx, lanes).alt_agl

            out.append(PhaseEvent(Event("ground", g_ground, direction=-1), "failure",
                                  "ground_impact", outcome="ground_impact",
                                  detail="helicopter reached the ground after hover"))

        def g_vrs_pen(t, y, ctx, lanes):
            ev = self.evaluate(t, y, ctx, lanes)
            rs, pen = ev.rs, ev.vrs_pen
            # outside at the phase start, so a band entered at a phase boundary is logged
            started = t > ctx.state_of(FlightState).t_phase_s[lanes]
            return np.where((rs.thrust > 1e-6) & started, pen, -1.0)

        def g_pass(t, y, ctx, lanes):
            return -self.evaluate(t, y, ctx, lanes).bs_above

        out += [PhaseEvent(Event("backshell_pass", g_pass, direction=1, terminal=False),
                           "record", "_backshell_pass"),
                PhaseEvent(Event("vrs_entry", g_vrs_pen, direction=1, terminal=False), "record",
                           "vrs_entry"),
                PhaseEvent(Event("vrs_exit", g_vrs_pen, direction=-1, terminal=False), "record",
                           "vrs_exit")]
        return out


class SeparationCoastPhase(HeliFlightPhase):
    """Release transition and the unpowered separation coast (zero thrust, attitude held).

    ``enter`` performs the release: rows 7-12 become the backshell + chute (the suspended
    state), rows 0-5 the helicopter, ``helicopter.extraction.offset_m`` below the backshell
    centre (the extraction linkage), with the mechanism's separation Δv (down, or along −n) and
    the backshell's reaction (momentum conserved); the tilt is set from the release disk angle.
    """

    name = "heli_coast"
    max_duration_s = 60.0
    emits_outcomes = (*HeliFlightPhase.emits_outcomes, "release_out_of_envelope")

    def step_control(self) -> AdaptiveControl | None:
        """Adaptive like braking (``flight_rtol`` set; ``dt_s`` is then the first try), at
        :data:`COAST_TOL_FACTOR` of its tolerances: the coast's end is braking's start."""
        return self.flight_control(COAST_TOL_FACTOR)

    def on_enter(self, t: Array, y: Array, ctx: CaseContext, lanes: IntArray) -> Array:
        return release_transition(self, t, y, ctx, lanes)

    def check_on_entry(self, t, y, ctx, lanes):
        p = lambda name: ctx.p(name, lanes)  # noqa: E731
        agl = ctx.metrics["release_alt_agl_m"][lanes]
        spd = ctx.state_of(ReleaseState).speed_mps[lanes]
        lo, hi = p("helicopter.release.agl_min_m"), p("helicopter.release.agl_max_m")
        vmax = p("helicopter.release.speed_max_mps")
        out = []
        for mask, limit in ((agl < lo, lambda i: f"{agl[i]:.0f} m AGL < heli_release_agl_min_m"
                                                 f" = {lo[i]:g} m"),
                            (agl > hi, lambda i: f"{agl[i]:.0f} m AGL > heli_release_agl_max_m"
                                                 f" = {hi[i]:g} m"),
                            (spd > vmax, lambda i: f"{spd[i]:.1f} m/s > heli_release_"
                                                   f"speed_max_mps = {vmax[i]:g} m/s")):
            for i in np.flatnonzero(mask):
                m = np.zeros(lanes.size, dtype=bool)
                m[i] = True
                out.append((m, "release_out_of_envelope", f"heli_release {limit(i)}"))
        return out

    def command(self, t, y, ctx, lanes, ad, up, east, north, v_h_brake, n_act, g_vec,
                drag):
        z = np.zeros(lanes.size)
        return Command(n_cmd=n_act, ct_sigma=z, descent_ref=z, vz_gain=z)  # attitude held

    def events(self, ctx: CaseContext) -> Sequence[PhaseEvent]:
        def g_done(t, y, ctx, lanes):
            return (t - ctx.state_of(ReleaseState).t_release_s[lanes]
                    - np.maximum(ctx.p("helicopter.guidance_params.coast_s", lanes), 1e-4))

        return [PhaseEvent(Event("coast_done", g_done, direction=1), "exit", "_coast_done"),
                *self.common_events(ctx)]


class BrakingPhase(HeliFlightPhase):
    """Braking at C_T/σ_brake: α = 90° (+ lateral divert) or the VRS-avoiding disk angle."""

    name = "heli_brake"
    max_duration_s = 600.0

    def __init__(self, vehicle: VehicleSpec):
        super().__init__(vehicle)
        if self.heli.dt_brake_s is not None:
            self.dt = self.heli.dt_brake_s

    def step_control(self) -> AdaptiveControl | None:
        return self.flight_control()

    def on_enter(self, t, y, ctx, lanes):
        p = lambda name: ctx.p(name, lanes)  # noqa: E731
        ix = self.layout
        up = local_up_east_north(y[ix.r])[0]
        descent = -gd.dot(air_data(y, ctx, lanes).v_air, up)
        rho = air_data(y, ctx, lanes).rho
        tip = y[ix.omega] * self.rp.radius
        thrust = (p("helicopter.guidance_params.ct_sigma_brake") * self.rp.solidity * rho
                  * self.rp.disk_area
                  * tip * tip)
        g = gd.norm(planet.gravity(y[ix.r]))
        a_ref = np.maximum(0.8 * (thrust / p("helicopter.rotor.mass") - g), 0.05)
        st = ctx.state_of(BrakeState)
        st.t_brake_s[lanes] = t
        # per-lane constants of the guidance, converted once
        az = np.radians(p("helicopter.guidance_params.divert_azimuth_deg"))
        st.divert_sin_az[lanes] = np.sin(az)
        st.divert_cos_az[lanes] = np.cos(az)
        st.divert_tilt_rad[lanes] = np.radians(p("helicopter.guidance_params.divert_tilt_deg"))
        st.descent0_mps[lanes] = descent
        st.aref_mps2[lanes] = a_ref
        return y

    def command(self, t, y, ctx, lanes, ad, up, east, north, v_h_brake, n_act, g_vec,
                drag):
        p = lambda name: ctx.p(name, lanes)  # noqa: E731
        ix = self.layout
        va = ad.v_air
        st = ctx.state_of(BrakeState)
        heading = st.divert_sin_az[lanes] * east + st.divert_cos_az[lanes] * north
        if self.heli.guidance == "vrs_avoid":
            n_base = gd.brake_axis_alpha(
                va, np.radians(p("helicopter.guidance_params.alpha_safe_deg")), heading, up)
        else:
            n_base = gd.brake_axis_alpha90(va, up)
        rel = y[ix.r] - y[ix.backshell_r]
        rel_h = gd.norm(rel - gd.dot(rel, up) * up)
        active = rel_h < p("helicopter.guidance_params.divert_offset_m")
        tilt = st.divert_tilt_rad[lanes]
        if self.heli.limits.mtip_check:
            # keep the divert's in-plane airspeed |Va| sin(tilt) inside the advancing-tip Mach
            # limit (0.01 margin): at MAD's Ω_max the hover tip Mach is already ~0.80
            v_allow = (p("helicopter.rotor.mtip_max") - 0.01) * ad.a - y[ix.omega] * self.rp.radius
            ratio = np.minimum(np.maximum(v_allow / np.maximum(ad.speed_air, 1e-6), 0.0), 1.0)
            tilt = np.minimum(tilt, np.arcsin(ratio))
        n_cmd = gd.add_divert(n_base, heading, tilt, active)
        ref = np.maximum(st.descent0_mps[lanes] - st.aref_mps2[lanes] * (t - st.t_brake_s[lanes]),
                         0.0)
        gain = np.radians(p("helicopter.guidance_params.modeb_vz_gain_deg_per_mps"))
        return Command(n_cmd=n_cmd, ct_sigma=p("helicopter.guidance_params.ct_sigma_brake"),
                       descent_ref=ref, vz_gain=gain)

    def events(self, ctx: CaseContext) -> Sequence[PhaseEvent]:
        avoid = self.heli.guidance == "vrs_avoid"
        ix = self.layout

        def g_capture(t, y, ctx, lanes):
            ev = self.evaluate(t, y, ctx, lanes)
            speed = gd.norm(ev.v_air)
            g = ctx.p("helicopter.guidance_params.capture_speed_mps", lanes) - speed
            if avoid:
                tip = y[ix.omega] * self.rp.radius
                vhb = np.sqrt(ctx.p("helicopter.guidance_params.ct_sigma_brake", lanes)
                              * self.rp.solidity
                              * tip * tip / 2.0)
                g = np.maximum(g, ctx.p("helicopter.guidance_params.vrs_exit_ratio", lanes) * vhb
                               - speed)
            return g

        return [PhaseEvent(Event("capture", g_capture, direction=1), "exit", "_hover_capture"),
                *self.common_events(ctx)]


class HoverCapturePhase(HeliFlightPhase):
    """PD hover capture, air-relative: a_c = −K_v V_a − K_p (r − r_hold)_h with the hold point
    starting where capture starts and moving with the air at the helicopter (r − r_hold is the
    integrated air-relative displacement, state block ``air_displacement``); until ``hover``."""

    name = "heli_capture"
    emits_events = (*HeliFlightPhase.emits_events, "hover")
    max_duration_s = 600.0

    def __init__(self, vehicle: VehicleSpec, after_approach: bool = False):
        super().__init__(vehicle)
        #: continue a :class:`HoverApproachPhase` (keep its hold point and capture start)
        self.after_approach = after_approach

    def step_control(self) -> AdaptiveControl | None:
        return self.flight_control()

    def on_enter(self, t, y, ctx, lanes):
        if self.after_approach:
            return y
        ix = self.layout
        y = y.copy()
        y[ix.hover_time] = 0.0
        y[ix.air_displacement] = 0.0
        return y

    def command(self, t, y, ctx, lanes, ad, up, east, north, v_h_brake, n_act, g_vec,
                drag):
        p = lambda name: ctx.p(name, lanes)  # noqa: E731
        # hover is air-relative (docs/models.md#hover-and-failures): the hold point moves with the
        # air at the helicopter, so the position error is the air-relative displacement since
        # capture entry. (A hold point drifting at the capture-entry wind left a steady air speed of
        # K_v/K_p times the wind change after descending through shear, and the case never met the
        # hover criterion: found on mad-highlands cases stuck for the 600 s phase limit.)
        rp = self.rp
        ix = self.layout
        t_vec = gd.hover_capture_thrust(ad.v_air, y[ix.air_displacement], up, g_vec, drag,
                                        p("helicopter.rotor.mass"),
                                        p("helicopter.guidance_params.kv"),
                                        p("helicopter.guidance_params.kp"))
        n_cmd = gd.unit(t_vec, up)
        tip = y[ix.omega] * rp.radius
        denom = rp.solidity * ad.rho * rp.disk_area * tip * tip
        c = np.maximum(gd.dot(t_vec, n_act), 0.0) / np.maximum(denom, 1e-12)
        z = np.zeros(lanes.size)
        gain = np.radians(p("helicopter.guidance_params.modeb_vz_gain_deg_per_mps"))
        return Command(n_cmd=n_cmd, ct_sigma=c, descent_ref=z, vz_gain=gain,
                       hover_active=True)

    def events(self, ctx: CaseContext) -> Sequence[PhaseEvent]:
        ix = self.layout

        def g_hover(t, y, ctx, lanes):
            return y[ix.hover_time] - ctx.p("helicopter.hover.sustain_s", lanes)

        return [PhaseEvent(Event("hover", g_hover, direction=1), "exit", "hover"),
                *self.common_events(ctx)]


class HoverApproachPhase(HoverCapturePhase):
    """The start of hover capture, until the air speed is below twice the hover speed: the
    same PD law, state and hold point, at the coarser ``dt_approach_s``. The hover criteria
    cannot hold yet (air speed above the hover speed), so the step-size error of the hover
    timer does not arise here; :class:`HoverCapturePhase` then continues at ``dt_s``. (A
    helicopter that cannot hover, sinking for a minute at full thrust, flies this phase.)"""

    name = "heli_approach"

    def __init__(self, vehicle: VehicleSpec):
        super().__init__(vehicle)
        if self.heli.dt_approach_s is not None:
            self.dt = self.heli.dt_approach_s

    def events(self, ctx: CaseContext) -> Sequence[PhaseEvent]:
        def g_slow(t, y, ctx, lanes):
            speed = gd.norm(self.evaluate(t, y, ctx, lanes).v_air)
            # also crosses 1 ms after entry for a lane that enters already slow
            return np.minimum(2.0 * ctx.p("helicopter.hover.speed_max_mps", lanes) - speed,
                              t - ctx.state_of(FlightState).t_phase_s[lanes] - 1e-3)

        return [PhaseEvent(Event("approach_done", g_slow, direction=1), "exit",
                           "_approach_done"),
                *self.common_events(ctx)]


class HoverHoldPhase(HoverCapturePhase):
    """Hover hold after ``hover`` until the backshell has passed below (or ``hold_max_s``)."""

    name = "heli_hover"

    def on_enter(self, t, y, ctx, lanes):
        ctx.state_of(HoverState).t_hover_s[lanes] = t
        return y  # keep the hold point of the capture

    def events(self, ctx: CaseContext) -> Sequence[PhaseEvent]:
        def g_clear(t, y, ctx, lanes):
            ev = self.evaluate(t, y, ctx, lanes)
            dt = t - ctx.state_of(HoverState).t_hover_s[lanes]
            below = ((ev.alt_agl - ev.bs_alt_agl)
                     - ctx.p("helicopter.hover.backshell_clear_m", lanes))
            return np.maximum(np.minimum(dt - 0.5, below),
                              dt - ctx.p("helicopter.hover.hold_max_s", lanes))

        return [PhaseEvent(Event("backshell_clear", g_clear, direction=1), "end",
                           "_backshell_clear"),
                *self.common_events(ctx, before_hover=False)]


def release_transition(phase: HeliFlightPhase, t: Array, y: Array, ctx: CaseContext,
                       lanes: IntArray) -> Array:
    """Split the suspended system into backshell (``backshell_r``, ``backshell_v``) and
    helicopter (the body's ``r``, ``v``)."""
    p = lambda name: ctx.p(name, lanes)  # noqa: E731
    ix = phase.layout
    y = y.copy()
    up, east, north, _ = local_up_east_north(y[ix.r])
    ad = air_data(y, ctx, lanes)
    ctx.metrics.setdefault("release_alt_agl_m", np.full(ctx.n, np.nan))[lanes] = ad.alt_agl_m
    speed = gd.norm(y[ix.v])
    st = ctx.state_of(ReleaseState)
    st.speed_mps[lanes] = speed
    st.t_release_s[lanes] = t
    # release attitude: tilt 90° - α toward the divert heading
    heading_az = np.radians(p("helicopter.guidance_params.divert_azimuth_deg"))
    tilt = np.radians(90.0 - p("helicopter.release.alpha_deg"))
    te, tn = tilt * np.sin(heading_az), tilt * np.cos(heading_az)
    n = gd.tilt_to_axis(te, tn, up, east, north)
    direction = -up if phase.heli.release.delta_v_direction == "down" else -n
    dv = p("helicopter.release.delta_v_mps") * direction
    # mass conservation at the split (edlmc.vehicles.derived): the backshell side is what the
    # suspended system (entry − heatshield, per case) leaves after the helicopter's mass
    m_h = ctx.budget.payload_side_kg[lanes]
    m_b = ctx.budget.backshell_side_kg[lanes]
    y[ix.backshell_r] = y[ix.r]
    y[ix.backshell_v] = y[ix.v] - (m_h / m_b) * dv
    y[ix.r] = y[ix.r] - p("helicopter.extraction.offset_m") * up
    y[ix.v] = y[ix.v] + dv
    y[ix.tilt_east] = te
    y[ix.tilt_north] = tn
    for row in (ix.vrs_time, ix.saturation_time, ix.hover_time, ix.armed_time):
        y[row] = 0.0
    ctx.mass_kg[lanes] = m_h
    return y


def flight_phases(vehicle: VehicleSpec) -> list[Phase]:
    """Post-release phases: coast (release) → braking → hover approach → hover capture →
    hover hold."""
    return [SeparationCoastPhase(vehicle), BrakingPhase(vehicle), HoverApproachPhase(vehicle),
            HoverCapturePhase(vehicle, after_approach=True), HoverHoldPhase(vehicle)]
