"""Per-case parameters: one name everywhere, the dotted key of the vehicle TOML.

:func:`vehicle_keys` walks a :class:`~edlmc.vehicles.spec.VehicleSpec` and lists every numeric
(float or int, not bool or str) field, under its dotted key (``aeroshell.cd_scale``,
``helicopter.rotor.cd_mean``, ``entry.fpa_inertial_deg``), as a :class:`KeyInfo`: the nominal
value, the allowed range and the unit from the field's schema metadata
(:func:`edlmc.config.num`). :func:`vehicle_params` gives the arrays over the cases of a batch,
``{key: array(n)}``, **in the TOML's units** (degrees stay degrees; a phase converts where it
reads, e.g. ``np.radians(ctx.p("aeroshell.bank_deg", lanes))``). That one name is the
dispersion key of a campaign, the ``in_<key>`` column of the case table and the name the
physics reads; a new numeric schema field is dispersible with no code change. A Monte Carlo
dispersion replaces an array, never a code path. How each key is flown:

* **per case** (the rest): the phases read it with ``ctx.p(key, lanes)``;
* **batch-wide** (:data:`BATCH_KEYS`: integration steps, the rotor's geometry and blade
  aerodynamics shared by the tabulated rotor chain, the aeroshell's rarefaction-bridge limits):
  read from the vehicle when the phase chain is built. One batch holds one value
  (:func:`batch_vehicle` builds the vehicle carrying it); a campaign flies cases with
  different values in separate sub-batches (``edlmc.campaigns.runner``), which gives the same
  per-case results because lanes are independent;
* **unset** optional keys: the default their schema documents, computed per case from the
  batch's own arrays (:data:`edlmc.vehicles.derived.DEFAULTS`), or NaN where unset means "off"
  (:data:`OFF_WHEN_UNSET`);
* **not read by the flight** (:func:`unused_keys`, with the reason): the ``[site]`` keys (the
  site elevation is the campaign's site axis), reference values of the rotor tables, trigger
  fields of another trigger kind, mode-specific guidance gains, and the mass keys the mass
  budget cannot feel (:func:`edlmc.vehicles.derived.inert_mass_keys`). They are listed, but a
  campaign refuses to disperse them: the dispersion would change nothing.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .derived import DEFAULTS, fill_defaults, inert_mass_keys
from .spec import _TRIGGER_VALUE_RANGE, VehicleSpec

Array = NDArray[np.float64]

#: Keys read when the phase chain is built (one value per batch; see the module docstring).
BATCH_KEYS: frozenset[str] = frozenset({
    "integration.dt_entry_s", "integration.dt_chute_s", "integration.dt_terminal_s",
    "integration.entry_rtol", "integration.entry_max_step_s",
    "integration.entry_resolve_decel_g",
    "helicopter.dt_s", "helicopter.dt_brake_s", "helicopter.flight_rtol",
    "helicopter.dt_approach_s",
    "helicopter.dt_attached_s",
    *(f"helicopter.rotor.{k}" for k in ("radius", "solidity", "ct_sigma_stall",
                                        "stall_exponent", "lift_slope", "fuselage_cd",
                                        "fuselage_side")),
    "aeroshell.kn_continuum", "aeroshell.kn_free_molecular",
})

#: Optional keys whose absence means "off": NaN per case (the phase then skips the feature).
OFF_WHEN_UNSET: dict[str, str] = {
    "airbag.rad_fire_agl_m": "NaN: RAD ignition by the ignition law",
    "heatshield.jettison_mach_max": "NaN: no Mach gate on the jettison",
}

#: Keys never read by the flight, with the reason.
NOT_FLOWN: dict[str, str] = {
    "site.mola_km": "the site elevation is set per case by the campaign's [campaign] "
                    "site_mola_km",
    "site.lat_deg": "labels the site; the flight starts at entry.lat_deg / entry.lon_deg",
    "site.lon_deg": "labels the site; the flight starts at entry.lat_deg / entry.lon_deg",
    "helicopter.rotor.theta_max_deg": "the paper's blade-pitch limit, logged only "
                                      "(docs/models.md#rotor-chain)",
    "helicopter.rotor.ct_sigma_design": "the paper's design loading, a reference value "
                                        "(docs/models.md#sanity-numbers)",
}


@dataclass(frozen=True)
class KeyInfo:
    """One numeric vehicle key: nominal value and allowed range in the TOML's units.

    ``nominal`` is the vehicle's value, or for an unset key its documented default (NaN:
    off); ``lo_open``: the lower bound itself is excluded (trigger thresholds > 0);
    ``unused``: why the flight does not read the key ("" when it does)."""

    key: str
    nominal: float
    lo: float
    hi: float
    unit: str = "-"
    doc: str = ""
    integer: bool = False
    lo_open: bool = False
    batch: bool = False
    unused: str = ""

    def describe(self) -> str:
        """The allowed interval with its key, for messages."""
        lb = "(" if self.lo_open else "["
        return f"{lb}{self.lo:g}, {self.hi:g}] (vehicle key {self.key})"

    def contains(self, lo: float, hi: float) -> bool:
        """True when the values ``lo <= hi`` all lie inside the allowed range."""
        low_ok = lo > self.lo if self.lo_open else lo >= self.lo
        return bool(low_ok and hi <= self.hi and math.isfinite(lo) and math.isfinite(hi))


def _numeric(tp: Any) -> tuple[bool, bool]:
    """(is numeric, is int) of a field type (``float``, ``int``, ``X | None``)."""
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return _numeric(args[0]) if len(args) == 1 else (False, False)
    return tp in (float, int), tp is int


def _walk(obj: Any, prefix: str) -> Iterator[tuple[str, dataclasses.Field, Any, bool]]:
    """(dotted key, field, value, is int) of every numeric field under config object
    ``obj``; sections that are None (absent) are skipped."""
    hints = typing.get_type_hints(type(obj))
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        key = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(value):
            yield from _walk(value, key + ".")
            continue
        if isinstance(value, dict):  # a table of tables, e.g. a compound trigger's conditions
            for name, sub in value.items():
                if dataclasses.is_dataclass(sub):
                    yield from _walk(sub, f"{key}.{name}.")
            continue
        numeric, is_int = _numeric(hints[f.name])
        if numeric:
            yield key, f, value, is_int


def _triggers(vehicle: VehicleSpec) -> list[tuple[str, Any]]:
    """(dotted key, spec) of the vehicle's triggers: the parachute's deploy trigger, the
    ignition trigger of a vehicle without a parachute."""
    out: list[tuple[str, Any]] = []
    if vehicle.parachute is not None:
        out.append(("parachute.deploy_trigger", vehicle.parachute.deploy_trigger))
    if vehicle.propulsion is not None and vehicle.propulsion.ignition_trigger is not None:
        out.append(("propulsion.ignition_trigger", vehicle.propulsion.ignition_trigger))
    return out


def unused_keys(vehicle: VehicleSpec) -> dict[str, str]:
    """Keys of ``vehicle`` the flight does not read, with the reason (see the module
    docstring)."""
    out = dict(NOT_FLOWN)
    for prefix, trigger in _triggers(vehicle):
        kind = trigger.kind
        used = (("arm_decel_g", "timer_s") if kind == "sensed_decel_timer"
                else ("conditions",) if kind in ("first_of", "all_of") else ("value",))
        for name in ("value", "arm_decel_g", "timer_s"):
            if name not in used:
                out[f"{prefix}.{name}"] = (
                    f"not used by the trigger kind {kind!r} (it uses {', '.join(used)})")
    h = vehicle.helicopter
    if h is not None:
        g = "helicopter.guidance_params."
        if h.guidance != "vrs_avoid":
            for name in ("alpha_safe_deg", "vrs_exit_ratio"):
                out[g + name] = f"read by guidance 'vrs_avoid' only (this one: {h.guidance!r})"
        if h.control_mode != "B":
            for name in ("modeb_vz_gain_deg_per_mps", "modeb_theta_max_deg"):
                out[g + name] = f"read by control_mode 'B' only (this one: {h.control_mode!r})"
        if not h.limits.mtip_check:
            out["helicopter.rotor.mtip_max"] = "helicopter.limits.mtip_check is false"
    out.update(inert_mass_keys(vehicle))
    return out


def _set_values(vehicle: VehicleSpec) -> dict[str, Array]:
    """The keys the vehicle sets (and the off-when-unset ones), as arrays of one case."""
    out: dict[str, Array] = {}
    for key, _, value, _ in _walk(vehicle, ""):
        if value is not None:
            out[key] = np.full(1, float(value))
        elif key in OFF_WHEN_UNSET:
            out[key] = np.full(1, math.nan)
    return out


def vehicle_keys(vehicle: VehicleSpec) -> dict[str, KeyInfo]:
    """Every numeric key of ``vehicle`` (sections it has), in schema order."""
    nominal = _set_values(vehicle)
    fill_defaults(nominal)
    unused = unused_keys(vehicle)
    kinds = {f"{prefix}.value": tr.kind for prefix, tr in _triggers(vehicle)}
    kinds.update({f"{prefix}.conditions.{c}.value": c for prefix, tr in _triggers(vehicle)
                  for c in tr.conditions})
    out: dict[str, KeyInfo] = {}
    for key, f, _, is_int in _walk(vehicle, ""):
        lo, hi = f.metadata.get("range", (-math.inf, math.inf))
        lo_open = False
        if kinds.get(key) in _TRIGGER_VALUE_RANGE:
            lo, hi, _, lo_incl = _TRIGGER_VALUE_RANGE[kinds[key]]
            lo_open = not lo_incl
        x = nominal.get(key)
        doc = f.metadata.get("doc", "")
        if key in DEFAULTS and getattr_path(vehicle, key) is None:
            doc = (doc + "; " if doc else "") + "unset: " + DEFAULTS[key][0]
        out[key] = KeyInfo(key=key, nominal=math.nan if x is None else float(x[0]),
                           lo=float(lo), hi=float(hi), unit=f.metadata.get("unit") or "-",
                           doc=doc, integer=is_int, lo_open=lo_open, batch=key in BATCH_KEYS,
                           unused=unused.get(key, ""))
    return out


def vehicle_params(vehicle: VehicleSpec, n: int) -> dict[str, Array]:
    """Per-case arrays (n identical cases) of every key the vehicle sets, plus the
    off-when-unset keys (NaN). Unset keys with a documented default are left out: the batch
    fills them from its own arrays (:func:`edlmc.vehicles.derived.fill_defaults`), so they
    follow a dispersed source."""
    return {k: np.full(n, v[0]) for k, v in _set_values(vehicle).items()}


def getattr_path(obj: Any, key: str) -> Any:
    """The value at dotted ``key`` under config object ``obj``."""
    for part in key.split("."):
        obj = getattr(obj, part)
    return obj


def with_values(vehicle: VehicleSpec, values: Mapping[str, float]) -> VehicleSpec:
    """Copy of ``vehicle`` with the dotted keys ``values`` replaced (validated as a vehicle
    file would be; int fields take integral values)."""
    def rebuild(obj: Any, vals: Mapping[str, float]) -> Any:
        direct: dict[str, Any] = {}
        nested: dict[str, dict[str, float]] = {}
        hints = typing.get_type_hints(type(obj))
        for k, v in vals.items():
            head, _, rest = k.partition(".")
            if rest:
                nested.setdefault(head, {})[rest] = v
            else:
                direct[head] = int(v) if _numeric(hints[head])[1] else float(v)
        for head, sub in nested.items():
            direct[head] = rebuild(getattr(obj, head), sub)
        return dataclasses.replace(obj, **direct)

    return typing.cast(VehicleSpec, rebuild(vehicle, values)) if values else vehicle


def batch_vehicle(vehicle: VehicleSpec, params: Mapping[str, Array]) -> VehicleSpec:
    """The vehicle carrying the batch-wide keys' values of ``params`` (:data:`BATCH_KEYS`).

    Raises ``ValueError`` if such a key differs between the lanes: a batch flies one value
    (``edlmc.campaigns.runner`` splits a chunk by them)."""
    nominal = _set_values(vehicle)
    fill_defaults(nominal)
    changes: dict[str, float] = {}
    for key in sorted(BATCH_KEYS.intersection(params)):
        arr = np.asarray(params[key], dtype=float)
        if arr.size == 0:
            continue
        if not np.all(arr == arr[0]):
            raise ValueError(f"{key}: batch-wide key (read when the phase chain is built) "
                             "differs between the cases of one batch; fly them in separate "
                             "batches")
        current = nominal.get(key)
        if current is None or float(current[0]) != float(arr[0]):
            changes[key] = float(arr[0])
    return with_values(vehicle, changes)


def batch_groups(params: Mapping[str, Array]) -> list[NDArray[np.int64]]:
    """Lane indices of the cases sharing every batch-wide key's value, in first-seen order
    (one group when none differs)."""
    keys = sorted(BATCH_KEYS.intersection(params))
    n = len(next(iter(params.values()))) if params else 0
    if not keys or n == 0:
        return [np.arange(n, dtype=np.int64)]
    rows = np.stack([np.asarray(params[k], dtype=float) for k in keys], axis=1)
    _, first, inverse = np.unique(rows, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")
    inverse = np.asarray(inverse).reshape(-1)
    return [np.flatnonzero(inverse == g).astype(np.int64) for g in order]


__all__ = ["BATCH_KEYS", "KeyInfo", "NOT_FLOWN", "OFF_WHEN_UNSET", "batch_groups",
           "batch_vehicle", "getattr_path", "unused_keys", "vehicle_keys", "vehicle_params",
           "with_values"]
