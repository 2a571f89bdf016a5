"""Vehicle description: frozen config dataclasses loaded from a vehicle TOML file.

Units are in the key names (SI, angles in degrees where the name ends in ``_deg``). Each
section validates its own ranges (via :func:`edlmc.config.num` / :func:`edlmc.config.choice`)
and cross-field consistency in ``__post_init__``; every error names the file and dotted key.

TOML schema (``?`` = optional, ``=`` default)::

    [vehicle]     name, description = ""
    [site]        lat_deg, lon_deg (east +), mola_km (site elevation above the MOLA areoid)
    [entry]       mass_kg, altitude_m = 126010 (r = 3522.2 km over the 3396.19 km sphere),
                  lat_deg, lon_deg, speed_inertial_mps, fpa_inertial_deg (< 0 descending),
                  azimuth_deg (clockwise from north)
    [aeroshell]   diameter_m, nose_radius_m, cd_scale = 1, lift_to_drag = 0, bank_deg = 0,
                  cd_free_molecular = 2.05, kn_continuum = 1e-3, kn_free_molecular = 10,
                  mach_table? + cd_table? (override of the working C_D(Mach) curve)
    [parachute]?  diameter_m (D0), cd_scale = 1, mach_table? + cd_table?,
                  line_stretch_delay_s? (default: geometry estimate), inflation_n = 9,
                  inflation_exponent = 1.5, opening_load_factor = 1.3
    [parachute.deploy_trigger]  kind, value?, arm_decel_g?, timer_s?, event?
    [parachute.deploy_box]      mach_min = 1.1, mach_max = 2.2, q_min_pa = 250, q_max_pa = 850
    [heatshield]? mass_kg, jettison_delay_s = 20, jettison_mach_max? (gate: jettison only once
                  Mach <= this); the jettisoned heatshield is not flown further
                  (docs/models.md#heatshield-jettison), so it has no drag keys. Only a vehicle
                  with a parachute jettisons one; without it the heatshield stays on
    [backshell]   mass_kg (backshell + chute), cd = 1.2, area_m2? (default aeroshell S),
                  payload_mass_kg, payload_name = "payload", extra_mass_kg = 0,
                  extra_mass_with = "backshell" | "payload"
    [integration] dt_entry_s = 0.25, dt_chute_s = 0.02, dt_terminal_s = 0.25
    [propulsion]? optional powered terminal descent (InSight/Phoenix class), after the chute:
                  separation_agl_m (with a parachute), ignition_delay_s = 0.5, n_engines,
                  thrust_per_engine_n,
                  isp_s, propellant_mass_kg, constant_velocity_mps = 2.4,
                  constant_velocity_agl_m, cv_time_constant_s = 1, lander_cda_m2 = 0,
                  touchdown_vertical_max_mps, touchdown_horizontal_max_mps
                  (:mod:`edlmc.phases.propulsive`; docs/models.md#powered-descent)
    [propulsion.ignition_trigger]  (only without a parachute: supersonic retropropulsion) the
                  engines start from entry on this trigger, same kinds and keys as
                  ``[parachute.deploy_trigger]`` (docs/models.md#supersonic-retropropulsion)
    [helicopter]? optional rotorcraft payload released under the chute; schema in
                  :mod:`edlmc.vehicles.helicopter` (sub-tables rotor, extraction, spinup,
                  release, guidance_params, attitude, hover, limits)
    [airbag]?     optional airbag lander (Pathfinder/MER class, :mod:`edlmc.phases.airbag`):
                  rad_total_impulse_ns, rad_burn_s, rad_propellant_kg, rad_null_agl_m = 15,
                  rad_fire_agl_m? (fixed ignition height; default: the ignition law),
                  bridle_cut_agl_m = 0 (cut at velocity null or end of burn, or here if
                  reached first), vmax_vertical_mps, vmax_horizontal_mps

Optional sections (docs/models.md#vehicles-without-a-parachute): without ``[parachute]`` the
entry phase ends at what the next family starts on: the ignition trigger of ``[propulsion]``
(supersonic retropropulsion) or, with no family, the ground (a ballistic probe, metric
``impact_speed_mps``). ``[helicopter]`` and ``[airbag]`` need a parachute, ``[helicopter]`` also
a heatshield (extraction is timed from its jettison); without a heatshield nothing is
jettisoned under the chute (the terminal descent starts at ``chute_inflated``). Without a
parachute nothing separates: the backshell's mass stays with the vehicle to the ground.

Mass staging: entry mass = heatshield + backshell + payload + extra (+ residual >= 0, which
goes with ``extra_mass_with``; a missing heatshield counts 0). After heatshield jettison the
suspended mass is entry − heatshield; at release the backshell side keeps ``mass_kg`` (+ extra
if with backshell) and the payload side ``payload_mass_kg`` (+ extra if with payload). In a run
the split is made per case from the (possibly dispersed) inputs (:mod:`edlmc.vehicles.derived`):
the side the extra goes with takes the rest, so mass is conserved at release whatever is
dispersed.

Deploy trigger ``kind`` (semantics in :mod:`edlmc.vehicles.parachute`): ``mach`` (value [-]),
``dynamic_pressure`` (value [Pa]), ``velocity`` (planet-relative speed, value [m/s]),
``airspeed`` (air-relative speed, value [m/s]), ``altitude_agl`` (value [m]),
``time_after_event`` (value [s] after ``event``), ``sensed_decel_timer`` (``arm_decel_g`` [Earth
g] and ``timer_s`` [s]; no ``value``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..config import choice, num
from ..constants import R_AREOID, R_ENTRY_INTERFACE
from .aeroshell import AeroshellAero, continuum_cd, reference_area
from .helicopter import HelicopterSpec
from .parachute import (
    HERITAGE_MACH_MAX,
    HERITAGE_MACH_MIN,
    HERITAGE_Q_MAX_PA,
    HERITAGE_Q_MIN_PA,
    INFLATION_EXPONENT,
    INFLATION_N,
    OPENING_LOAD_FACTOR,
    THRESHOLD_KINDS,
    TRIGGER_KINDS,
    DGBParachute,
    line_stretch_delay,
)

#: Events a ``time_after_event`` trigger may refer to (those that precede ``chute_deploy`` in
#: the docs/architecture.md#events vocabulary).
TRIGGER_EVENTS: tuple[str, ...] = ("entry_interface", "peak_heating", "peak_deceleration")

#: Default entry-interface altitude [m]: r = 3522.2 km (Desai & Knocke 2007) over the
#: 3396.19 km planet sphere = 126.01 km.
ENTRY_ALTITUDE_M: float = R_ENTRY_INTERFACE - R_AREOID

_MASS_TOL_KG = 1e-6

#: Allowed range of ``value`` per trigger kind: (lo, hi, unit, lo_inclusive).
_TRIGGER_VALUE_RANGE = {
    "mach": (0.0, 10.0, "Mach number [-]", False),
    "dynamic_pressure": (0.0, 1.0e5, "dynamic pressure [Pa]", False),
    "velocity": (0.0, 2.0e4, "planet-relative speed [m/s]", False),
    "airspeed": (0.0, 2.0e4, "air-relative speed [m/s]", False),
    "altitude_agl": (0.0, 2.0e5, "height above the site [m]", False),
    "time_after_event": (0.0, 1.0e4, "delay after the event [s]", True),
}


def _table_errors(mach: tuple[float, ...], cd: tuple[float, ...]) -> str | None:
    if not mach and not cd:
        return None
    if len(mach) != len(cd):
        return (f"mach_table: mach_table ({len(mach)} items) and cd_table ({len(cd)} items) "
                "must have equal lengths")
    if len(mach) < 2:
        return "mach_table: needs at least 2 points"
    if any(b <= a for a, b in zip(mach, mach[1:], strict=False)):
        return f"mach_table: must be strictly increasing, got {list(mach)}"
    if any(m < 0.0 for m in mach):
        return "mach_table: Mach numbers must be >= 0"
    if any(c <= 0.0 for c in cd):
        return "cd_table: drag coefficients must be > 0"
    return None


@dataclass(frozen=True)
class VehicleInfo:
    """``[vehicle]``: name (used in outputs) and a one-line description."""

    name: str
    description: str = ""

    def __post_init__(self) -> None:
        if not self.name.strip():
            raise ValueError("name: must not be empty")


@dataclass(frozen=True)
class SiteSpec:
    """``[site]``: nominal landing site (planetocentric lat/lon, east longitude, MOLA km)."""

    lat_deg: float = num(lo=-90.0, hi=90.0, unit="deg")
    lon_deg: float = num(lo=-180.0, hi=360.0, unit="deg", doc="east positive")
    mola_km: float = num(lo=-9.0, hi=22.0, unit="km", doc="site elevation above the areoid")


@dataclass(frozen=True)
class EntrySpec:
    """``[entry]``: entry-interface state (inertial speed and flight-path angle)."""

    mass_kg: float = num(lo=1.0, hi=1.0e4, unit="kg")
    lat_deg: float = num(lo=-90.0, hi=90.0, unit="deg")
    lon_deg: float = num(lo=-180.0, hi=360.0, unit="deg")
    speed_inertial_mps: float = num(lo=500.0, hi=2.0e4, unit="m/s")
    fpa_inertial_deg: float = num(lo=-90.0, hi=0.0, unit="deg", doc="negative = descending")
    azimuth_deg: float = num(lo=0.0, hi=360.0, unit="deg", doc="clockwise from north")
    altitude_m: float = num(ENTRY_ALTITUDE_M, 3.0e4, 1.0e6, "m",
                            "above the 3396.19 km sphere")


@dataclass(frozen=True)
class AeroshellSpec:
    """``[aeroshell]``: 70° sphere-cone geometry, drag scaling, trim and optional C_D table."""

    diameter_m: float = num(lo=0.1, hi=20.0, unit="m")
    nose_radius_m: float = num(lo=0.01, hi=20.0, unit="m")
    cd_scale: float = num(1.0, 0.5, 2.0, "-")
    lift_to_drag: float = num(0.0, -0.5, 0.5, "-")
    bank_deg: float = num(0.0, -180.0, 180.0, "deg")
    cd_free_molecular: float = num(2.05, 1.0, 3.0, "-")
    kn_continuum: float = num(1.0e-3, 1.0e-6, 1.0e2, "-")
    kn_free_molecular: float = num(10.0, 1.0e-5, 1.0e4, "-")
    mach_table: tuple[float, ...] = field(default=(), metadata={"range": (0.0, 100.0)})
    cd_table: tuple[float, ...] = field(default=(), metadata={"range": (0.0, 10.0)})

    def __post_init__(self) -> None:
        if self.nose_radius_m > 0.5 * self.diameter_m:
            raise ValueError(f"nose_radius_m: {self.nose_radius_m} m exceeds the base radius "
                             f"{0.5 * self.diameter_m} m (diameter_m / 2)")
        if not self.kn_continuum < self.kn_free_molecular:
            raise ValueError(f"kn_continuum: {self.kn_continuum} must be < kn_free_molecular "
                             f"{self.kn_free_molecular}")
        err = _table_errors(self.mach_table, self.cd_table)
        if err:
            raise ValueError(err)

    @property
    def reference_area_m2(self) -> float:
        """S = π D²/4 [m²]."""
        return float(reference_area(self.diameter_m))


@dataclass(frozen=True)
class TriggerCondition:
    """``[<trigger>.conditions.<kind>]``: one threshold of a compound trigger."""

    value: float = num(lo=-math.inf, hi=math.inf, doc="threshold in the kind's unit")


@dataclass(frozen=True)
class DeployTriggerSpec:
    """``[parachute.deploy_trigger]``: what fires the mortar (``chute_deploy``); also
    ``[propulsion.ignition_trigger]``, what starts the engines of a vehicle without a parachute
    (``powered_descent_start``).

    ``value`` carries the threshold of the threshold kinds and the delay of
    ``time_after_event``; ``sensed_decel_timer`` uses ``arm_decel_g`` and ``timer_s``; the
    compound kinds ``first_of`` / ``all_of`` use ``conditions`` (threshold kind -> its value),
    e.g. ``[parachute.deploy_trigger.conditions.mach] value = 2.1``.
    """

    kind: str = choice("mach", TRIGGER_KINDS)
    value: float | None = num(None, -math.inf, math.inf)
    arm_decel_g: float | None = num(None, 0.0, 100.0, "Earth g")
    timer_s: float | None = num(None, 0.0, 1.0e4, "s")
    event: str | None = choice(None, TRIGGER_EVENTS)
    conditions: dict[str, TriggerCondition] = field(default_factory=dict)

    def __post_init__(self) -> None:
        k = self.kind
        if k in ("first_of", "all_of"):
            self._check_compound()
            return
        if self.conditions:
            raise ValueError(f"conditions: only used by kinds 'first_of' and 'all_of' (this "
                             f"trigger is {k!r})")
        if k == "sensed_decel_timer":
            if self.arm_decel_g is None or not self.arm_decel_g > 0.0:
                raise ValueError("arm_decel_g: required and > 0 for kind 'sensed_decel_timer' "
                                 "(sensed deceleration that arms the timer, Earth g)")
            if self.timer_s is None:
                raise ValueError("timer_s: required for kind 'sensed_decel_timer' "
                                 "(delay from arming to mortar fire, s)")
            if self.value is not None:
                raise ValueError("value: not used by kind 'sensed_decel_timer' "
                                 "(use arm_decel_g and timer_s)")
        else:
            lo, hi, what, lo_inc = _TRIGGER_VALUE_RANGE[k]
            if self.value is None:
                raise ValueError(f"value: required for kind {k!r} ({what})")
            above = self.value >= lo if lo_inc else self.value > lo
            if not (above and self.value <= hi):
                bracket = "[" if lo_inc else "("
                raise ValueError(f"value: {self.value!r} is out of range for kind {k!r}; "
                                 f"allowed {bracket}{lo}, {hi}] ({what})")
            for name in ("arm_decel_g", "timer_s"):
                if getattr(self, name) is not None:
                    raise ValueError(f"{name}: only used by kind 'sensed_decel_timer'")
        if k == "time_after_event":
            if self.event is None:
                raise ValueError("event: required for kind 'time_after_event'; allowed "
                                 + ", ".join(TRIGGER_EVENTS))
        elif self.event is not None:
            raise ValueError("event: only used by kind 'time_after_event'")

    def _check_compound(self) -> None:
        k = self.kind
        for name in ("value", "arm_decel_g", "timer_s", "event"):
            if getattr(self, name) is not None:
                raise ValueError(f"{name}: not used by kind {k!r} (give conditions.<kind>.value)")
        allowed = [c for c in THRESHOLD_KINDS if k == "first_of" or c != "dynamic_pressure"]
        if len(self.conditions) < 2:
            raise ValueError(f"conditions: kind {k!r} needs at least two, e.g. "
                             f"[...conditions.mach] value = 2.1; allowed kinds: "
                             + ", ".join(allowed))
        for c, cond in self.conditions.items():
            if c not in allowed:
                why = (" (a q condition arms on the rising side of the pulse: use first_of)"
                       if c == "dynamic_pressure" else "")
                raise ValueError(f"conditions.{c}: not a condition kind of {k!r}{why}; "
                                 "allowed: " + ", ".join(allowed))
            lo, hi, what, lo_inc = _TRIGGER_VALUE_RANGE[c]
            if not ((cond.value >= lo if lo_inc else cond.value > lo) and cond.value <= hi):
                raise ValueError(f"conditions.{c}.value: {cond.value!r} is out of range; "
                                 f"allowed ({lo}, {hi}] ({what})")


@dataclass(frozen=True)
class DeployBoxSpec:
    """``[parachute.deploy_box]``: qualified deploy window (defaults: DGB heritage, B)."""

    mach_min: float = num(HERITAGE_MACH_MIN, 0.0, 10.0, "-")
    mach_max: float = num(HERITAGE_MACH_MAX, 0.0, 10.0, "-")
    q_min_pa: float = num(HERITAGE_Q_MIN_PA, 0.0, 1.0e5, "Pa")
    q_max_pa: float = num(HERITAGE_Q_MAX_PA, 0.0, 1.0e5, "Pa")

    def __post_init__(self) -> None:
        if not self.mach_min < self.mach_max:
            raise ValueError(f"mach_min: {self.mach_min} must be < mach_max {self.mach_max}")
        if not self.q_min_pa < self.q_max_pa:
            raise ValueError(f"q_min_pa: {self.q_min_pa} must be < q_max_pa {self.q_max_pa}")


@dataclass(frozen=True)
class ParachuteSpec:
    """``[parachute]``: DGB size, drag, trigger, deploy box, inflation and opening load."""

    diameter_m: float = num(lo=1.0, hi=60.0, unit="m", doc="nominal diameter D0")
    deploy_trigger: DeployTriggerSpec = field(
        default_factory=lambda: DeployTriggerSpec(kind="mach", value=2.0))
    deploy_box: DeployBoxSpec = field(default_factory=DeployBoxSpec)
    cd_scale: float = num(1.0, 0.3, 2.0, "-")
    mach_table: tuple[float, ...] = field(default=(), metadata={"range": (0.0, 100.0)})
    cd_table: tuple[float, ...] = field(default=(), metadata={"range": (0.0, 10.0)})
    line_stretch_delay_s: float | None = num(None, 0.0, 10.0, "s")
    inflation_n: float = num(INFLATION_N, 1.0, 30.0, "-")
    inflation_exponent: float = num(INFLATION_EXPONENT, 0.25, 4.0, "-")
    opening_load_factor: float = num(OPENING_LOAD_FACTOR, 0.5, 4.0, "-")

    def __post_init__(self) -> None:
        err = _table_errors(self.mach_table, self.cd_table)
        if err:
            raise ValueError(err)

    @property
    def s0_m2(self) -> float:
        """Nominal area S0 = π D0²/4 [m²]."""
        return float(reference_area(self.diameter_m))

    @property
    def line_stretch_delay(self) -> float:
        """Mortar fire to line stretch [s]: the TOML value, or the geometry estimate."""
        if self.line_stretch_delay_s is not None:
            return self.line_stretch_delay_s
        return float(line_stretch_delay(self.diameter_m))


@dataclass(frozen=True)
class HeatshieldSpec:
    """``[heatshield]``: jettisoned mass and jettison timing (it is not flown after jettison,
    docs/models.md#heatshield-jettison)."""

    mass_kg: float = num(lo=0.0, hi=5000.0, unit="kg")
    jettison_delay_s: float = num(20.0, 0.0, 600.0, "s", "after chute_deploy")
    jettison_mach_max: float | None = num(None, 0.0, 10.0, "-")


@dataclass(frozen=True)
class BackshellSpec:
    """``[backshell]``: backshell + chute mass, its own drag, payload and unassigned mass."""

    mass_kg: float = num(lo=0.0, hi=5000.0, unit="kg", doc="backshell + parachute")
    payload_mass_kg: float = num(lo=0.0, hi=1.0e4, unit="kg")
    payload_name: str = "payload"
    cd: float = num(1.2, 0.1, 3.0, "-")
    area_m2: float | None = num(None, 0.01, 500.0, "m2")
    extra_mass_kg: float = num(0.0, 0.0, 1.0e4, "kg")
    extra_mass_with: str = choice("backshell", ("backshell", "payload"))


@dataclass(frozen=True)
class AirbagSpec:
    """``[airbag]``: RAD solid rockets, bridle cut and airbag impact limits
    (docs/models.md#airbag-landing). The lander that falls after the bridle cut is the payload
    side (``backshell.payload_mass_kg`` + extra mass with the payload)."""

    rad_total_impulse_ns: float = num(lo=0.0, hi=1.0e6, unit="N s", doc="all RAD motors")
    rad_burn_s: float = num(lo=0.05, hi=30.0, unit="s")
    vmax_vertical_mps: float = num(lo=0.1, hi=200.0, unit="m/s")
    vmax_horizontal_mps: float = num(lo=0.1, hi=200.0, unit="m/s")
    rad_propellant_kg: float = num(0.0, 0.0, 1000.0, "kg", "all RAD motors")
    rad_null_agl_m: float = num(15.0, 0.0, 1000.0, "m",
                                "height at which the ignition law nulls the descent")
    rad_fire_agl_m: float | None = num(None, 1.0, 5000.0, "m", "fixed ignition height")
    bridle_cut_agl_m: float = num(0.0, 0.0, 1000.0, "m")


@dataclass(frozen=True)
class IntegrationSpec:
    """``[integration]``: steps per phase [s]; the entry's method (docs/models.md#integration):
    ``dp54`` (adaptive Dormand–Prince 5(4) to ``entry_rtol``, steps up to
    ``entry_max_step_s``, at most one atmosphere level per step where the deceleration is at
    least ``entry_resolve_decel_g``, first trial step ``dt_entry_s``) or ``rk4`` (fixed
    ``dt_entry_s``)."""

    entry_method: str = choice("dp54", ("dp54", "rk4"))
    entry_rtol: float = num(1.0e-8, 1.0e-13, 1.0e-3, "")
    entry_max_step_s: float = num(2.0, 1.0e-3, 100.0, "s")
    entry_resolve_decel_g: float = num(1.0, 0.0, 100.0, "g")
    dt_entry_s: float = num(0.25, 1.0e-4, 10.0, "s")
    dt_chute_s: float = num(0.02, 1.0e-4, 10.0, "s")
    dt_terminal_s: float = num(0.25, 1.0e-4, 10.0, "s")


@dataclass(frozen=True)
class PropulsionSpec:
    """``[propulsion]``: backshell separation and powered descent of a legged lander
    (docs/models.md#powered-descent). The lander after separation is the suspended mass less
    ``backshell.mass_kg``; ``propellant_mass_kg`` of it is usable propellant."""

    n_engines: int = num(lo=1, hi=64, unit="-")
    thrust_per_engine_n: float = num(lo=1.0, hi=1.0e5, unit="N", doc="full-on thrust")
    isp_s: float = num(lo=50.0, hi=500.0, unit="s")
    propellant_mass_kg: float = num(lo=0.0, hi=5000.0, unit="kg", doc="usable, at separation")
    constant_velocity_agl_m: float = num(lo=0.5, hi=1000.0, unit="m")
    touchdown_vertical_max_mps: float = num(lo=0.1, hi=50.0, unit="m/s")
    touchdown_horizontal_max_mps: float = num(lo=0.0, hi=50.0, unit="m/s")
    ignition_delay_s: float = num(0.5, 0.0, 30.0, "s", "separation to engine start")
    constant_velocity_mps: float = num(2.4, 0.1, 20.0, "m/s")
    cv_time_constant_s: float = num(1.0, 0.05, 30.0, "s", "velocity-hold time constant")
    lander_cda_m2: float = num(0.0, 0.0, 50.0, "m2", "lander drag area C_D A")
    separation_agl_m: float | None = num(None, 10.0, 1.0e4, "m",
                                         "radar-sensed height (vehicles with a parachute)")
    ignition_trigger: DeployTriggerSpec | None = None

    def __post_init__(self) -> None:
        h_start = self.separation_agl_m
        tr = self.ignition_trigger
        if h_start is None and tr is not None and tr.kind == "altitude_agl":
            h_start = tr.value
            what = "ignition_trigger.value"
        else:
            what = "separation_agl_m"
        if h_start is not None and not self.constant_velocity_agl_m < h_start:
            raise ValueError(f"constant_velocity_agl_m: {self.constant_velocity_agl_m} m must "
                             f"be < {what} {h_start} m")

    @property
    def max_thrust_n(self) -> float:
        """All engines full on [N]."""
        return float(self.n_engines * self.thrust_per_engine_n)


@dataclass(frozen=True, kw_only=True)
class VehicleSpec:
    """A whole vehicle TOML (see the module docstring for the schema)."""

    vehicle: VehicleInfo
    site: SiteSpec
    entry: EntrySpec
    aeroshell: AeroshellSpec
    parachute: ParachuteSpec | None = None
    heatshield: HeatshieldSpec | None = None
    backshell: BackshellSpec
    integration: IntegrationSpec = field(default_factory=IntegrationSpec)
    helicopter: HelicopterSpec | None = None
    propulsion: PropulsionSpec | None = None
    airbag: AirbagSpec | None = None

    def __post_init__(self) -> None:
        b = self.backshell
        families = [k for k in ("helicopter", "propulsion", "airbag")
                    if getattr(self, k) is not None]
        if len(families) > 1:
            raise ValueError(f"{families[1]}: a vehicle has at most one of [helicopter], "
                             f"[propulsion], [airbag] (this one has {', '.join(families)})")
        self._check_optional_sections()
        if self.propulsion is not None:
            lander = self.powered_mass_kg
            if self.propulsion.propellant_mass_kg >= lander:
                where = ("at separation (entry - heatshield - backshell)"
                         if self.parachute is not None else "at ignition (the entry mass)")
                raise ValueError(f"propulsion.propellant_mass_kg: "
                                 f"{self.propulsion.propellant_mass_kg} kg is not less than the "
                                 f"lander mass {where} = {lander:.6g} kg")
        if self.airbag is not None and self.airbag.rad_propellant_kg >= self.mass_under_chute_kg:
            raise ValueError(f"airbag.rad_propellant_kg: {self.airbag.rad_propellant_kg} kg is not "
                             f"less than the mass under the chute {self.mass_under_chute_kg:g} kg")
        if self.helicopter is not None:
            m_h = self.helicopter.rotor.mass
            if abs(m_h - self.payload_release_mass_kg) > 1e-6:
                raise ValueError(
                    f"helicopter.rotor.mass: {m_h} kg differs from the payload side at release "
                    f"({self.payload_release_mass_kg:.6g} kg = backshell.payload_mass_kg"
                    f" + extra mass with the payload)")
        parts = self.heatshield_mass_kg + b.mass_kg + b.payload_mass_kg + b.extra_mass_kg
        if self.entry.mass_kg + _MASS_TOL_KG < parts:
            hs = "heatshield.mass_kg + " if self.heatshield is not None else ""
            raise ValueError(
                f"entry.mass_kg: {self.entry.mass_kg} kg is less than {hs}"
                f"backshell.mass_kg + backshell.payload_mass_kg + backshell.extra_mass_kg = "
                f"{parts:.6g} kg")

    def _check_optional_sections(self) -> None:
        """What needs a ``[parachute]`` / ``[heatshield]`` (docs/models.md#vehicles-without-a-
        parachute); each message starts with the missing or misplaced key."""
        for family, why in (("helicopter", "the helicopter is extracted and released under "
                                           "the chute"),
                            ("airbag", "the RAD rockets and the bridle hang under the chute")):
            if getattr(self, family) is not None and self.parachute is None:
                raise ValueError(f"parachute: missing section; a [{family}] vehicle needs one "
                                 f"({why})")
        if self.helicopter is not None and self.heatshield is None:
            raise ValueError("heatshield: missing section; a [helicopter] vehicle needs one "
                             "(extraction is timed from heatshield_jettison)")
        if self.heatshield is not None and self.parachute is None:
            raise ValueError("heatshield: only a vehicle with a [parachute] jettisons a "
                             "heatshield (jettison_delay_s after chute_deploy); without one "
                             "the heatshield stays on: leave [heatshield] out and count its "
                             "mass in [backshell]")
        p = self.propulsion
        if p is None:
            return
        if self.parachute is not None:
            if p.separation_agl_m is None:
                raise ValueError("propulsion.separation_agl_m: missing required key for a "
                                 "vehicle with a [parachute] (radar-sensed backshell "
                                 "separation height, [10.0, 10000.0] m)")
            if p.ignition_trigger is not None:
                raise ValueError("propulsion.ignition_trigger: only used without a [parachute] "
                                 "(with one, powered descent starts after backshell "
                                 "separation at separation_agl_m)")
        else:
            if p.ignition_trigger is None:
                raise ValueError("propulsion.ignition_trigger: missing; without a [parachute] "
                                 "the engines start from entry on this trigger (a table like "
                                 "[parachute.deploy_trigger])")
            if p.separation_agl_m is not None:
                raise ValueError("propulsion.separation_agl_m: only used with a [parachute] "
                                 "(backshell separation under the chute); without one the "
                                 "engines start on propulsion.ignition_trigger")

    # ---- derived quantities -------------------------------------------------------------
    @property
    def name(self) -> str:
        """Vehicle name."""
        return self.vehicle.name

    @property
    def aeroshell_area_m2(self) -> float:
        """Aeroshell reference area S [m²]."""
        return self.aeroshell.reference_area_m2

    @property
    def parachute_area_m2(self) -> float:
        """Parachute nominal area S0 [m²]."""
        return self.require_parachute().s0_m2

    def require_parachute(self) -> ParachuteSpec:
        """The ``[parachute]`` section; a ``ValueError`` naming the vehicle if it has none."""
        if self.parachute is None:
            raise ValueError(f"vehicle {self.name!r} has no [parachute] section")
        return self.parachute

    @property
    def heatshield_mass_kg(self) -> float:
        """Jettisoned heatshield mass [kg]; 0 without a ``[heatshield]``."""
        return 0.0 if self.heatshield is None else self.heatshield.mass_kg

    @property
    def entry_trigger(self) -> tuple[str, DeployTriggerSpec] | None:
        """The trigger that ends the entry phase, with its dotted key: the parachute's deploy
        trigger, or (no parachute) the ignition trigger of ``[propulsion]``; None when the
        ground ends entry (a ballistic vehicle)."""
        if self.parachute is not None:
            return "parachute.deploy_trigger", self.parachute.deploy_trigger
        if self.propulsion is not None and self.propulsion.ignition_trigger is not None:
            return "propulsion.ignition_trigger", self.propulsion.ignition_trigger
        return None

    @property
    def powered_mass_kg(self) -> float:
        """Lander mass (with propellant) when powered descent starts [kg]: entry − heatshield −
        backshell after separation under the chute; without a parachute nothing separates, so
        the entry mass."""
        if self.parachute is None:
            return self.entry.mass_kg
        return self.mass_under_chute_kg - self.backshell.mass_kg

    @property
    def backshell_area_m2(self) -> float:
        """Backshell drag reference area [m²] (default: aeroshell S)."""
        a = self.backshell.area_m2
        return self.aeroshell_area_m2 if a is None else a

    @property
    def residual_mass_kg(self) -> float:
        """Entry mass not assigned to any part [kg] (>= 0); goes with ``extra_mass_with``."""
        b = self.backshell
        r = (self.entry.mass_kg - self.heatshield_mass_kg - b.mass_kg - b.payload_mass_kg
             - b.extra_mass_kg)
        return r if r > _MASS_TOL_KG else 0.0

    @property
    def mass_under_chute_kg(self) -> float:
        """Suspended mass after heatshield jettison [kg] = entry − heatshield (the entry mass
        without a heatshield)."""
        return self.entry.mass_kg - self.heatshield_mass_kg

    @property
    def backshell_release_mass_kg(self) -> float:
        """Backshell + chute side after payload release [kg]."""
        b = self.backshell
        extra = b.extra_mass_kg + self.residual_mass_kg
        return b.mass_kg + (extra if b.extra_mass_with == "backshell" else 0.0)

    @property
    def payload_release_mass_kg(self) -> float:
        """Payload (lander / helicopter) side after release [kg]."""
        b = self.backshell
        extra = b.extra_mass_kg + self.residual_mass_kg
        return b.payload_mass_kg + (extra if b.extra_mass_with == "payload" else 0.0)

    def entry_ballistic_coefficient_kg_m2(self, mach: float = 10.0) -> float:
        """β = m / (C_D(M) S) at entry [kg/m²], continuum C_D (default at Mach 10)."""
        a = self.aeroshell
        table_m = a.mach_table or None
        cd = (continuum_cd(mach, a.cd_scale) if table_m is None
              else continuum_cd(mach, a.cd_scale, a.mach_table, a.cd_table))
        return float(self.entry.mass_kg / (cd * self.aeroshell_area_m2))

    def aeroshell_aero(self) -> AeroshellAero:
        """The :class:`~edlmc.vehicles.aeroshell.AeroshellAero` of this vehicle."""
        return AeroshellAero.from_spec(self.aeroshell)

    def parachute_model(self) -> DGBParachute:
        """The :class:`~edlmc.vehicles.parachute.DGBParachute` of this vehicle (a
        ``ValueError`` without a ``[parachute]``)."""
        return DGBParachute.from_spec(self.require_parachute())


__all__ = [
    "AeroshellSpec", "AirbagSpec", "BackshellSpec", "DeployBoxSpec", "DeployTriggerSpec",
    "EntrySpec", "HeatshieldSpec", "IntegrationSpec", "ParachuteSpec", "PropulsionSpec",
    "SiteSpec", "TRIGGER_EVENTS", "VehicleInfo", "VehicleSpec",
]
