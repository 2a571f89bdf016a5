"""MAD helicopter configuration (``[helicopter]`` TOML section) and the fast batch rotor chain.

:class:`HelicopterSpec` is a frozen config dataclass: the rotor (:class:`RotorParams`, the
paper's values), extraction and spin-up under the chute, the release trigger and mechanism,
control mode, guidance, attitude loop, hover criteria and failure limits. Every numeric field
is a per-case parameter under its dotted key (``helicopter.rotor.cd_mean``,
:mod:`edlmc.vehicles.params`); strings and switches stay configuration.

:func:`rotor_state` is the one thrust/torque/power chain, :func:`edlmc.vehicles.rotor.chain`,
for the integrator's right-hand side: per-lane parameters (f, k, c̄_d, τ_max as arrays), and the
Johnson VRS inflow read from a pre-computed bilinear table of the exact model
(:class:`InflowTable`, built once from :func:`edlmc.vehicles.inflow.baseline_inflow` and
:func:`~edlmc.vehicles.inflow.vrs_increment`), so one evaluation costs tens of microseconds
instead of the milliseconds of the iterative momentum-theory root (the exact functions of
:mod:`edlmc.vehicles.rotor` run the same chain with the exact inflow). Element-wise only: a lane's
result does not depend on its batch. Table accuracy against the exact model (tested): < 1e-3 v_h
axially, < 0.01 v_h elsewhere (largest near the windmill fold V̂z ≈ −2), except within 0.03 of
V̂x = V_xM = 0.95, where the increment has a square-root edge (up to 0.15 v_h in one cell);
compare the model's own uncertainty (closure and attenuation choices of docs/models.md#vrs-model:
0.025-0.2 v_h).

Paper inconsistencies kept visible, not tuned away (docs/models.md#helicopter-data,
#sanity-numbers):

* design C_T/σ = 0.095 cannot brake with the "single" convention (T/W = 0.86 at 6 km): the
  braking command defaults to the max C_T/σ = 0.161 (``guidance.ct_sigma_brake``);
* Ω_max = 302 rad/s gives M_tip ≈ 0.78, not the stated 0.85: Ω_max and the advancing-tip Mach
  limit 0.85 are separate limits (``limits.mtip_check``);
* τ_max = 4.41 N·m per motor or per pair is [MISSING]: ``rotor.tau_max_applies`` (default per
  motor);
* θ_max = 21° is below the uniform-inflow collective estimate while braking: logged only.

Rotor inertia [ASSUMED; MISSING in the sources, docs/models.md#release]: I_R = 0.02 kg·m² per rotor,
from a uniform-rod estimate N_b m_b R²/3 with N_b = 4 blades of m_b ≈ 0.04 kg (Ingenuity-class
carbon-fibre/foam blades of the same R = 0.605 m; order-of-magnitude estimate). With τ_max = 4.41
N·m it spins a rotor to 302 rad/s in ≈ 1.5 s; the spin-up ramp time (default 10 s) dominates.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from ..config import choice, num
from . import inflow as _inflow
from .rotor import RotorParams, bisect_torque_limit, chain, inflow_ratio, limit_torque

Array = NDArray[np.float64]

CONTROL_MODES: tuple[str, ...] = ("A", "B")
GUIDANCE_MODES: tuple[str, ...] = ("alpha90", "vrs_avoid")
DV_DIRECTIONS: tuple[str, ...] = ("down", "rotor_axis")

#: Assumed rotor inertia per rotor [kg m²] (see module docstring).
ROTOR_INERTIA_DEFAULT = 0.02


@dataclass(frozen=True)
class ExtractionSpec:
    """``[helicopter.extraction]``: linkage extraction under the chute [ASSUMED timing]."""

    #: extraction starts this long after heatshield_jettison [s]
    delay_after_jettison_s: float = num(10.0, 0.0, 600.0, "s")
    #: linkage stroke: time from extraction to motor start [s]
    duration_s: float = num(3.0, 0.0, 120.0, "s")
    #: helicopter centre below the backshell centre once extracted [m]
    offset_m: float = num(3.0, 0.0, 50.0, "m")


@dataclass(frozen=True)
class SpinupSpec:
    """``[helicopter.spinup]``: rotor spin-up at zero collective while attached; PI governor."""

    #: ramp time of the speed reference from 0 to the command [s] [ASSUMED]
    time_s: float = num(10.0, 0.1, 300.0, "s")
    #: motor torque limit during spin-up [N m] (default: rotor tau_max)
    torque_limit_nm: float | None = num(None, 0.01, 100.0, "N m")
    #: commanded rotor speed [rad/s] (default: rotor omega_max, the paper's MAD setting)
    omega_cmd_rad_s: float | None = num(None, 1.0, 2000.0, "rad/s")
    #: rotor inertia per rotor [kg m²] [ASSUMED estimate, see module docstring]
    inertia_kg_m2: float = num(ROTOR_INERTIA_DEFAULT, 1e-4, 10.0, "kg m2")
    #: PI governor gains on the rotor-speed error: τ = Kp e + Ki ∫e (per motor)
    pi_kp: float = num(0.4, 0.0, 100.0, "N m s/rad")
    pi_ki: float = num(2.0, 0.0, 1000.0, "N m/rad")


@dataclass(frozen=True)
class ReleaseSpec:
    """``[helicopter.release]``: altimeter trigger, release attitude, mechanism Δv, envelope."""

    #: release when the backshell altimeter reads this height above ground [m]
    agl_m: float = num(1500.0, 10.0, 50000.0, "m")
    #: altimeter bias [m] and scale error [-]: measured = true (1 + scale) + bias
    altimeter_bias_m: float = num(0.0, -1000.0, 1000.0, "m")
    altimeter_scale_error: float = num(0.0, -0.5, 0.5, "")
    #: disk angle of attack at release [deg]: 90 = disk horizontal in vertical descent
    alpha_deg: float = num(90.0, 0.0, 90.0, "deg")
    #: separation Δv from the mechanism [m/s] and its direction
    delta_v_mps: float = num(1.0, 0.0, 20.0, "m/s")
    delta_v_direction: str = choice("down", DV_DIRECTIONS)
    #: release envelope: true AGL window and maximum planet-relative speed
    agl_min_m: float = num(300.0, 0.0, 50000.0, "m")
    agl_max_m: float = num(8000.0, 0.0, 50000.0, "m")
    speed_max_mps: float = num(60.0, 1.0, 500.0, "m/s")

    def __post_init__(self) -> None:
        if not self.agl_min_m < self.agl_max_m:
            raise ValueError(f"agl_min_m: {self.agl_min_m} must be < agl_max_m {self.agl_max_m}")


@dataclass(frozen=True)
class GuidanceSpec:
    """``[helicopter.guidance]``: separation coast, braking law, divert, hover capture."""

    #: unpowered separation coast after release at zero thrust [s]
    coast_s: float = num(1.0, 0.0, 30.0, "s")
    #: C_T/σ command while braking (default: max 0.161; the design 0.095 cannot brake)
    ct_sigma_brake: float = num(0.161, 0.0, 0.5, "")
    #: vrs_avoid: disk angle held while |Va|/v_h >= vrs_exit_ratio [deg] (<= 35 is VRS-safe)
    alpha_safe_deg: float = num(30.0, 0.0, 90.0, "deg")
    vrs_exit_ratio: float = num(0.40, 0.0, 2.0, "")
    #: lateral divert: extra tilt toward the divert azimuth while the horizontal offset from the
    #: backshell is below divert_offset_m (0 disables)
    divert_tilt_deg: float = num(30.0, 0.0, 75.0, "deg")
    divert_offset_m: float = num(40.0, 0.0, 10000.0, "m")
    divert_azimuth_deg: float = num(90.0, -360.0, 360.0, "deg", "clockwise from north")
    #: hover capture starts below this airspeed (alpha90) [m/s]
    capture_speed_mps: float = num(5.0, 0.1, 100.0, "m/s")
    #: hover-capture PD law a_c = -Kv (V - 0) - Kp (r - r_hold), horizontal Kp
    #: (docs/models.md#guidance)
    kv: float = num(1.0, 0.0, 20.0, "1/s")
    kp: float = num(0.2, 0.0, 20.0, "1/s2")
    #: Mode B vertical-speed loop: collective += gain (descent speed - reference) [deg/(m/s)]
    modeb_vz_gain_deg_per_mps: float = num(0.5, 0.0, 20.0, "deg s/m")
    #: Mode B collective command limit [deg] (above the paper's θ_max: see rotor docs)
    modeb_theta_max_deg: float = num(35.0, 0.0, 60.0, "deg")


@dataclass(frozen=True)
class AttitudeSpec:
    """``[helicopter.attitude]``: first-order thrust-axis response with rate and tilt limits."""

    tau_s: float = num(0.2, 0.01, 5.0, "s")
    rate_max_deg_s: float = num(60.0, 1.0, 1000.0, "deg/s")
    tilt_max_deg: float = num(75.0, 0.0, 89.0, "deg")


@dataclass(frozen=True)
class HoverSpec:
    """``[helicopter.hover]``: hover-achieved criteria (docs/models.md#hover-and-failures, project
    defaults)."""

    speed_max_mps: float = num(0.5, 0.01, 10.0, "m/s")
    accel_max_mps2: float = num(0.2, 0.001, 10.0, "m/s2")
    sustain_s: float = num(2.0, 0.0, 60.0, "s")
    h_min_m: float = num(50.0, 0.0, 5000.0, "m")
    #: after hover, keep flying until the backshell is this far below (or this long) [m], [s]
    backshell_clear_m: float = num(20.0, 0.0, 1000.0, "m")
    hold_max_s: float = num(60.0, 1.0, 3600.0, "s")


@dataclass(frozen=True)
class LimitsSpec:
    """``[helicopter.limits]``: failure limits (docs/models.md#hover-and-failures,
    #backshell-after-release)."""

    #: recontact: d = |r_h - r_b| - (R_backshell + R_heli) below this fails [m]
    min_separation_m: float = num(10.0, 0.0, 1000.0, "m")
    backshell_radius_m: float = num(1.325, 0.0, 20.0, "m")
    #: cumulative time in the Johnson N-X band that fails (Mode A project limit) [s]
    vrs_time_max_s: float = num(30.0, 0.0, 1000.0, "s")
    #: cumulative torque-saturation time that fails as rotor_limit [s]
    torque_saturation_max_s: float = num(0.5, 0.0, 100.0, "s")
    #: rotor_limit when Ω exceeds Ω_max by this fraction
    omega_margin: float = num(0.01, 0.0, 1.0, "")
    #: check the advancing-tip Mach against rotor.mtip_max
    mtip_check: bool = True


@dataclass(frozen=True)
class HelicopterSpec:
    """``[helicopter]`` section of a vehicle TOML (see the module docstring)."""

    rotor: RotorParams = field(default_factory=RotorParams)
    control_mode: str = choice("A", CONTROL_MODES, "A: C_T/sigma commanded; B: collective")
    guidance: str = choice("alpha90", GUIDANCE_MODES, "braking law")
    recontact_check: bool = True
    #: RK4 step of the helicopter phases [s] (docs/models.md#helicopter-dynamics: 2-10 ms)
    dt_s: float = num(0.01, 1e-4, 0.05, "s")
    #: RK4 step of the braking phase [s]; unset: ``dt_s``
    dt_brake_s: float | None = num(None, 1e-4, 0.1, "s")
    #: set: braking and hover capture (approach, capture, hold) by adaptive Dormand–Prince
    #: 5(4) to this relative tolerance (atol 1e-4 in each state row's SI unit), their fixed
    #: steps as the first trial step; unset: fixed RK4
    flight_rtol: float | None = num(None, 1e-12, 1e-3)
    #: RK4 step of the hover approach (capture until the air speed is below twice the hover
    #: speed) [s]; unset: ``dt_s``
    dt_approach_s: float | None = num(None, 1e-4, 0.1, "s")
    #: RK4 step of the attached (extraction, spin-up) phases [s]
    dt_attached_s: float = num(0.02, 1e-4, 1.0, "s")
    extraction: ExtractionSpec = field(default_factory=ExtractionSpec)
    spinup: SpinupSpec = field(default_factory=SpinupSpec)
    release: ReleaseSpec = field(default_factory=ReleaseSpec)
    guidance_params: GuidanceSpec = field(default_factory=GuidanceSpec)
    attitude: AttitudeSpec = field(default_factory=AttitudeSpec)
    hover: HoverSpec = field(default_factory=HoverSpec)
    limits: LimitsSpec = field(default_factory=LimitsSpec)

    @property
    def omega_cmd(self) -> float:
        w = self.spinup.omega_cmd_rad_s
        return self.rotor.omega_max if w is None else w

    @property
    def spinup_torque(self) -> float:
        t = self.spinup.torque_limit_nm
        return self.rotor.tau_max if t is None else t


# ---------------------------------------------------------------------------------------------
# Tabulated Johnson inflow (exact model sampled once, bilinear per lane)
# ---------------------------------------------------------------------------------------------


class _Grid:
    def __init__(self, x0: float, x1: float, z0: float, z1: float, h: float,
                 closure: str, attenuation: str):
        self.x0, self.z0, self.h = x0, z0, h
        xs = np.linspace(x0, x1, int(round((x1 - x0) / h)) + 1)
        zs = np.linspace(z0, z1, int(round((z1 - z0) / h)) + 1)
        self.nx, self.nz = xs.size, zs.size
        self.x1, self.z1 = xs[-1], zs[-1]
        xx, zz = np.meshgrid(xs, zs, indexing="ij")
        self.base = np.asarray(_inflow.baseline_inflow(xx, zz), dtype=np.float64).ravel()
        self.incr = np.asarray(_inflow.vrs_increment(
            xx, zz, closure=closure, attenuation=attenuation),  # type: ignore[arg-type]
            dtype=np.float64).ravel()

    def inside(self, x: Array, z: Array) -> NDArray[np.bool_]:
        return (x <= self.x1) & (z >= self.z0) & (z <= self.z1)

    def lookup(self, x: Array, z: Array) -> tuple[Array, Array]:
        fx = np.minimum(np.maximum((x - self.x0) / self.h, 0.0), self.nx - 1.000001)
        fz = np.minimum(np.maximum((z - self.z0) / self.h, 0.0), self.nz - 1.000001)
        i = fx.astype(np.int64)
        j = fz.astype(np.int64)
        wx = fx - i
        wz = fz - j
        k00 = i * self.nz + j
        k10 = k00 + self.nz
        out = []
        for tab in (self.base, self.incr):
            a = tab[k00] + wz * (tab[k00 + 1] - tab[k00])
            b = tab[k10] + wz * (tab[k10 + 1] - tab[k10])
            out.append(a + wx * (b - a))
        return out[0], out[1]


class InflowTable:
    """Johnson baseline v̂_b and VRS increment Δ (k = f = 1) on a fine grid over the model
    region (V̂x ≤ 3, −3 ≤ V̂z ≤ 1, step 0.01), a coarse grid out to ±40 (step 0.2), and the
    momentum-theory asymptote v̂ = 1/‖V̂‖ (Δ = 0) beyond. v̂ = v̂_b + f Δ."""

    def __init__(self, closure: str = "quadratic", attenuation: str = "sixth_power"):
        self.fine = _Grid(0.0, 3.0, -3.0, 1.0, 0.01, closure, attenuation)
        self.coarse = _Grid(0.0, 40.0, -40.0, 40.0, 0.2, closure, attenuation)

    def __call__(self, vx_hat: Array, vz_hat: Array, f: Array) -> Array:
        x = np.abs(vx_hat)
        z = vz_hat
        fine = self.fine.inside(x, z)
        coarse = self.coarse.inside(x, z) & ~fine
        r = np.sqrt(x * x + z * z)
        b = 1.0 / np.maximum(r, 1e-300)
        d = np.zeros_like(b)
        # each lane takes the value of its own region; a region no lane is in is skipped
        # (the result is the same either way, so lanes stay independent of the batch)
        if coarse.any():
            bc, dc = self.coarse.lookup(x, z)
            b = np.where(coarse, bc, b)
            d = np.where(coarse, dc, d)
        if fine.any():
            bf, df = self.fine.lookup(x, z)
            b = np.where(fine, bf, b)
            d = np.where(fine, df, d)
        return b + f * d


@lru_cache(maxsize=8)
def inflow_table(closure: str = "quadratic", attenuation: str = "sixth_power") -> InflowTable:
    """Cached :class:`InflowTable` for a closure/attenuation choice (built in ~0.3 s)."""
    return InflowTable(closure, attenuation)


@dataclass
class RotorState:
    """Rotor chain at a batch of states (pair totals; arrays (m,))."""

    ct_sigma: Array
    thrust: Array
    v_h: Array
    v_induced: Array
    lam: Array
    mu: Array
    vx_hat: Array
    vz_hat: Array
    torque: Array
    torque_rotor: Array
    power: Array
    theta75: Array
    saturated: NDArray[np.bool_]


def rotor_state(rp: RotorParams, c_cmd: Array, omega: Array, rho: Array, vx: Array, vz: Array,
                f: Array, k: Array, cd: Array, tau_max: Array, saturate: bool = True,
                n_bisect: int = 20) -> RotorState:
    """Mode A chain at commanded C_T/σ (docs/models.md#rotor-chain, #control-modes), vectorised over
    lanes.

    Where the limiting torque (Q/2 per motor by default) at the command exceeds τ_max and
    ``saturate``, C_T/σ is reduced by a fixed-count bisection (``n_bisect`` halvings of
    [0, command], on the saturated lanes only, so each lane's result is independent of the
    batch) to the largest value whose torque does not exceed τ_max; ``saturated`` flags them.
    ``vz`` is positive in climb (rotor axis), ``vx`` the in-plane speed.
    """
    tab = inflow_table(rp.xe_closure, rp.attenuation)
    c = np.asarray(c_cmd, dtype=float)
    t, v_h, v, lam, mu, xh, zh, q, _ = chain(rp, tab, c, omega, rho, vx, vz, f, k, cd)
    sat = np.zeros(c.shape, dtype=bool)
    if saturate:
        sat = (limit_torque(rp, q) > tau_max) & (c > 0.0)
        if np.any(sat):
            i = np.flatnonzero(sat)
            args = (omega[i], rho[i], vx[i], vz[i], f[i], k[i], cd[i])
            c = c.copy()
            c[i] = bisect_torque_limit(rp, lambda m: chain(rp, tab, m, *args)[7], c[i],
                                       tau_max[i], n_bisect)
            t, v_h, v, lam, mu, xh, zh, q, _ = chain(rp, tab, c, omega, rho, vx, vz, f, k, cd)
    theta = 6.0 * c / rp.lift_slope + 1.5 * lam
    return RotorState(ct_sigma=c, thrust=t, v_h=v_h, v_induced=v, lam=lam, mu=mu, vx_hat=xh,
                      vz_hat=zh, torque=q, torque_rotor=0.5 * q, power=q * omega,
                      theta75=theta, saturated=sat)


def rotor_state_mode_b(rp: RotorParams, theta75: Array, omega: Array, rho: Array, vx: Array,
                       vz: Array, f: Array, k: Array, cd: Array, n_iter: int = 8) -> RotorState:
    """Mode B (docs/models.md#control-modes [ASSUMED]): C_T/σ from the commanded collective by
    blade-element theory, C_T/σ = (a/6)(θ_75 − 1.5 λ(C_T)), with the tabulated VRS inflow.

    Fixed-count (``n_iter``) Illinois (modified regula falsi) iteration on the residual
    F(c) − c over the bracket [0, (a/6)(θ_75 − 1.5 V_z/(ΩR))] (v ≥ 0 bounds λ from below), so
    the cost is fixed and each lane is independent of its batch. Where the VRS makes F(c) − c
    non-monotone the bracket keeps one sign change (the N-X band can make C_T/σ jump).
    """
    tab = inflow_table(rp.xe_closure, rp.attenuation)
    a6 = rp.lift_slope / 6.0
    tip = np.maximum(omega * rp.radius, 1e-6)

    def resid(c: Array) -> Array:
        lam = inflow_ratio(rp, tab, c, tip, rho, vx, vz, f, k)[3]
        return a6 * (theta75 - 1.5 * lam) - c

    a = np.zeros_like(theta75)
    b = np.maximum(a6 * (theta75 - 1.5 * vz / tip), 0.0)
    fa = resid(a)
    fb = resid(b)
    side = np.zeros(a.shape, dtype=np.int8)
    for _ in range(n_iter):
        den = fb - fa
        c = np.where(np.abs(den) > 0.0, b - fb * (b - a) / np.where(den != 0.0, den, 1.0),
                     0.5 * (a + b))
        c = np.where((c > np.minimum(a, b)) & (c < np.maximum(a, b)), c, 0.5 * (a + b))
        fc = resid(c)
        same_a = np.sign(fc) == np.sign(fa)
        # root in (c, b]: move a; else move b (Illinois halving of the stale end)
        a_new = np.where(same_a, c, a)
        fa_new = np.where(same_a, fc, np.where(side == -1, 0.5 * fa, fa))
        b_new = np.where(same_a, b, c)
        fb_new = np.where(same_a, np.where(side == 1, 0.5 * fb, fb), fc)
        side = np.where(same_a, 1, -1).astype(np.int8)
        a, fa, b, fb = a_new, fa_new, b_new, fb_new
    c = np.where(np.abs(fa) < np.abs(fb), a, b)
    c = np.where(fa * fb > 0.0, np.where(fb > 0.0, b, a), c)  # no sign change: bracket end
    t, v_h, v, lam, mu, xh, zh, q, _ = chain(rp, tab, c, omega, rho, vx, vz, f, k, cd)
    return RotorState(ct_sigma=c, thrust=t, v_h=v_h, v_induced=v, lam=lam, mu=mu, vx_hat=xh,
                      vz_hat=zh, torque=q, torque_rotor=0.5 * q, power=q * omega,
                      theta75=theta75 + 0.0 * c, saturated=np.zeros(c.shape, dtype=bool))


__all__ = [
    "AttitudeSpec", "CONTROL_MODES", "DV_DIRECTIONS", "ExtractionSpec", "GUIDANCE_MODES",
    "GuidanceSpec", "HelicopterSpec", "HoverSpec", "InflowTable", "LimitsSpec", "ReleaseSpec",
    "ROTOR_INERTIA_DEFAULT", "RotorState", "SpinupSpec",
    "inflow_table", "rotor_state", "rotor_state_mode_b",
]
