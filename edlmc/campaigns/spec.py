"""Campaign definition: TOML schema as frozen dataclasses, loading and resolution.

A campaign TOML (built-in ``mad-highlands`` or a file)::

    [campaign]
    name = "my-campaign"
    vehicle = "mad"               # built-in vehicle or a TOML path (relative to this file)
    atmosphere = "mars-nominal"   # built-in atmosphere or a profile file path
    site_mola_km = [-2.0, 0.0, 5.0]
    cases_per_site = 200
    root_seed = 20201013
    chunk_size = 50               # most cases per dask task

    [atmosphere.density]          # edlmc.atmospheres.DensityDispersion fields
    sigma_F = 0.10
    [atmosphere.wind]             # WindDispersion fields
    [atmosphere.gusts]            # GustModel fields
    enabled = true

    [dispersions.entry.fpa_inertial_deg]    # one table per dispersed input, named by its
    dist = "normal"                         # vehicle key (or ["entry.fpa_inertial_deg"])
    sd = 0.07
    doc = "delivery error, 3-sigma 0.2 deg"

    [success]                     # campaign success criteria
    min_separation_m = 10.0
    min_hover_agl_m = 50.0
    [success.deploy_box]          # replaces the vehicle's qualified deploy box
    mach_min = 1.1

    [keep]
    trajectories_per_site = 2     # kept trajectories: lowest case ids of each site
    record_every = 10             # every k-th integration step
    failed = false                # also every failed case (re-flown at the end of the run)
    worst_per_mode = 0            # also N cases per failure outcome, lowest sites first
    worst_margins = []            # also the worst_per_margin (3) worst cases of these metrics

Case ids: case ``j`` (0-based) of site ``s`` (index in ``site_mola_km``) has id
``s * CASE_ID_STRIDE + j``, so adding cases or sites never changes the ids, hence the inputs,
of the existing ones.
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import json
import math
import re
import tomllib
from collections.abc import Collection, Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from ..atmospheres import Atmosphere
from ..atmospheres.dispersion import DensityDispersion
from ..atmospheres.winds import GustModel, WindDispersion
from ..config import ConfigError, from_mapping, num, read_toml, set_dotted, to_mapping
from ..vehicles.spec import DeployBoxSpec, VehicleSpec
from .bounds import check_masses, check_ranges
from .covariance import NAME as COVARIANCE_NAME
from .covariance import EntryCovariance, split_table
from .dispersions import LEGACY_STREAMS, Distribution, InputRef, flatten_dispersions, input_registry

#: Built-in campaigns (``edlmc/campaigns/<name>.toml``).
BUILTIN_CAMPAIGNS: tuple[str, ...] = ("mad-highlands",)

#: A campaign name is one plain path component (the default output is ``runs/<name>``).
NAME_PATTERN = r"[A-Za-z0-9][A-Za-z0-9._-]{0,127}"

#: Case id stride between sites (max cases per site).
CASE_ID_STRIDE = 1_000_000
#: Largest site count so that every case id fits a netCDF3 int32.
MAX_SITES = 2000
#: ``[campaign]`` keys a resumed campaign may grow (not in :meth:`ResolvedCampaign.spec_hash`).
GROWABLE = ("site_mola_km", "cases_per_site")


@dataclass(frozen=True)
class CampaignInfo:
    """``[campaign]``: what is flown, where, how many times, with which seed."""

    name: str
    description: str = ""
    vehicle: str = "mad"
    atmosphere: str = "mars-nominal"
    atmosphere_format: str | None = None
    atmosphere_datum: str | None = None
    site_mola_km: tuple[float, ...] = field(
        default=(0.0,), metadata={"range": (-9.0, 22.0), "unit": "km", "length": (1, MAX_SITES),
                                  "doc": "site elevations above the MOLA areoid"})
    cases_per_site: int = num(100, 1, CASE_ID_STRIDE, doc="cases per site elevation")
    root_seed: int = num(0, 0, 2**63 - 1, doc="root of every SeedSequence")
    chunk_size: int = num(50, 1, 100_000, doc="most cases per dask task (fewer where that "
                          "would leave a worker idle: the cases split evenly over the workers)")

    def __post_init__(self) -> None:
        if not re.fullmatch(NAME_PATTERN, self.name):
            raise ValueError(f"name: {self.name[:40]!r} is not a plain directory name; allowed "
                             "1 to 128 letters, digits, '.', '_' or '-', starting with a "
                             "letter or digit")
        if len(set(self.site_mola_km)) != len(self.site_mola_km):
            raise ValueError("site_mola_km: elevations must be distinct")


@dataclass(frozen=True)
class AtmosphereSection:
    """``[atmosphere]``: the realization model of every case
    (docs/models.md#atmosphere-dispersion)."""

    density: DensityDispersion = field(default_factory=DensityDispersion)
    wind: WindDispersion = field(default_factory=WindDispersion)
    gusts: GustModel = field(default_factory=GustModel)


@dataclass(frozen=True)
class SuccessCriteria:
    """``[success]``: campaign success criteria on top of the physics outcomes.

    ``deploy_box`` replaces the vehicle's qualified parachute-deploy box (the physics then flags
    ``chute_deploy_out_of_box`` against it). ``min_separation_m`` and ``min_hover_agl_m`` are
    handed to the physics as the per-case limits of its own checks (vehicle keys
    ``helicopter.limits.min_separation_m`` and ``helicopter.hover.h_min_m``,
    :data:`CRITERIA_PARAMS`) when the vehicle
    has them, so the physics' definitions (e.g. a separation check armed only once the bodies
    have separated) apply. Otherwise, and for the rotor limits, a limit applies after the run
    to cases the physics calls ``success`` and whose metric is finite; a case that breaks one
    takes the matching outcome (``recontact``, ``timeline_short`` for a hover too low,
    ``rotor_limit``) with a ``campaign criterion`` failure detail. ``None``: no campaign limit.
    """

    deploy_box: DeployBoxSpec | None = None
    min_separation_m: float | None = num(None, 0.0, 1.0e4, "m",
                                         "minimum helicopter-backshell separation")
    min_hover_agl_m: float | None = num(None, 0.0, 1.0e5, "m", "minimum hover height AGL")
    max_rotor_torque_nm: float | None = num(None, 0.0, 1.0e4, "N m", "rotor torque limit")
    max_rotor_speed_rad_s: float | None = num(None, 0.0, 1.0e4, "rad/s", "rotor speed limit")
    max_ct_sigma: float | None = num(None, 0.0, 1.0, "-", "blade loading limit")


#: (criterion field, metric column, sense, outcome, unit) of the metric criteria.
CRITERIA: tuple[tuple[str, str, str, str, str], ...] = (
    ("min_separation_m", "min_separation_m", "min", "recontact", "m"),
    ("min_hover_agl_m", "hover_alt_agl_m", "min", "timeline_short", "m"),
    ("max_rotor_torque_nm", "max_rotor_torque_nm", "max", "rotor_limit", "N m"),
    ("max_rotor_speed_rad_s", "max_rotor_speed_rad_s", "max", "rotor_limit", "rad/s"),
    ("max_ct_sigma", "max_ct_sigma", "max", "rotor_limit", ""),
)


#: Criteria handed to the physics as parameters when the vehicle has them.
CRITERIA_PARAMS: dict[str, str] = {"min_separation_m": "helicopter.limits.min_separation_m",
                                   "min_hover_agl_m": "helicopter.hover.h_min_m"}


@dataclass(frozen=True)
class KeepSpec:
    """``[keep]``: which trajectories go to ``trajectories.nc`` and how densely."""

    trajectories_per_site: int = num(2, 0, 100_000, doc="lowest case ids of each site")
    record_every: int = num(10, 1, 100_000, doc="keep every k-th integration step")
    #: selections by result, re-flown at the end of the run (:mod:`.replay`)
    failed: bool = False
    worst_per_mode: int = num(0, 0, 100_000, doc="cases per failure outcome, lowest sites")
    worst_margins: tuple[str, ...] = ()
    worst_per_margin: int = num(3, 0, 100_000, doc="cases per worst_margins column")

    def __post_init__(self) -> None:
        from .. import vocabulary as vocab

        names = [t.name for t in vocab.CASE_METRICS]
        bad = [m for m in self.worst_margins if m not in names]
        if bad:
            raise ValueError(f"worst_margins: {bad[0][:40]!r} is not a case metric; allowed: "
                             + ", ".join(names))

    @property
    def by_result(self) -> bool:
        """True when trajectories are selected by outcome or margin (re-flown at the end)."""
        return self.failed or self.worst_per_mode > 0 or (
            bool(self.worst_margins) and self.worst_per_margin > 0)


#: ``[keep]`` keys added after format 1: hashed only when set (older runs keep their hash).
_KEEP_LATER = {"failed": False, "worst_per_mode": 0, "worst_margins": [],
               "worst_per_margin": 3}


@dataclass(frozen=True)
class CampaignSpec:
    """A whole campaign file."""

    campaign: CampaignInfo
    atmosphere: AtmosphereSection = field(default_factory=AtmosphereSection)
    dispersions: dict[str, Distribution] = field(default_factory=dict)
    success: SuccessCriteria = field(default_factory=SuccessCriteria)
    keep: KeepSpec = field(default_factory=KeepSpec)
    #: ``[dispersions.entry_covariance]`` (:mod:`.covariance`), None without one
    entry_covariance: EntryCovariance | None = None

    def with_overrides(self, cases: int | None = None,
                       site_mola_km: tuple[float, ...] | None = None,
                       seed: int | None = None, chunk_size: int | None = None,
                       file: str | None = None) -> CampaignSpec:
        """Copy with CLI/API overrides (validated like the file)."""
        c = to_mapping(self.campaign)
        for key, v in (("cases_per_site", cases), ("root_seed", seed),
                       ("chunk_size", chunk_size)):
            if v is not None:
                c[key] = v
        if site_mola_km is not None:
            c["site_mola_km"] = list(site_mola_km)
        info = _refined(lambda: from_mapping(CampaignInfo, c, file=file or "<overrides>",
                                             prefix="campaign"))
        return dataclasses.replace(self, campaign=info)


_KEY_PREFIX = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*(?:\.[A-Za-z_][A-Za-z0-9_]*)*): (.+)$", re.S)


def _refined(fn: Any) -> Any:
    """Run ``fn``; move a ``"key: message"`` prefix of a ConfigError into its key."""
    try:
        return fn()
    except ConfigError as exc:
        m = _KEY_PREFIX.match(exc.message)
        if not m:
            raise
        key = f"{exc.key}.{m.group(1)}" if exc.key else m.group(1)
        raise ConfigError(exc.file, key, m.group(2)) from None


def campaign_from_mapping(data: Mapping[str, Any], file: str | Path | None = None
                          ) -> CampaignSpec:
    """Validate a parsed campaign TOML (``file`` labels the errors); ``[dispersions]`` may name
    an input by a quoted dotted key or by nested tables (:func:`.dispersions.
    flatten_dispersions`)."""
    disp = data.get("dispersions")
    cov = None
    if isinstance(disp, Mapping):
        label = str(file) if file is not None else "<input>"
        rest, raw = split_table(dict(disp))
        data = {**data, "dispersions": flatten_dispersions(rest, label)}
        if raw is not None:
            cov = _refined(lambda: from_mapping(EntryCovariance, raw, file=file,
                                                prefix=f"dispersions.{COVARIANCE_NAME}"))
    spec = _refined(lambda: from_mapping(CampaignSpec, data, file=file))
    return spec if cov is None else dataclasses.replace(spec, entry_covariance=cov)


def _builtin_text(name: str) -> str:
    return resources.files(__package__).joinpath(f"{name}.toml").read_text(encoding="utf-8")


def load_campaign(name_or_path: str | Path) -> tuple[CampaignSpec, Path | None]:
    """Load a built-in campaign by name or a campaign TOML by path.

    Returns the spec and the directory that relative vehicle/atmosphere paths are taken
    from (``None`` for a built-in). A built-in name is always the built-in (write
    ``./NAME`` for a file of that name); anything else is a path.
    """
    key = str(name_or_path)
    path = Path(name_or_path)
    if key in BUILTIN_CAMPAIGNS:
        label = f"<builtin campaign {key}>"
        try:
            data = tomllib.loads(_builtin_text(key))
        except tomllib.TOMLDecodeError as exc:  # pragma: no cover - shipped files are tested
            raise ConfigError(label, None, f"TOML syntax error: {exc}") from None
        return campaign_from_mapping(data, file=label), None
    if not path.exists():
        raise ConfigError(path, None, "no such campaign file or built-in campaign; built-ins: "
                          + ", ".join(BUILTIN_CAMPAIGNS))
    return campaign_from_mapping(read_toml(path), file=path), path.resolve().parent


def builtin_campaigns() -> dict[str, str]:
    """Built-in campaign names with their descriptions."""
    return {n: str(tomllib.loads(_builtin_text(n)).get("campaign", {}).get("description", ""))
            for n in BUILTIN_CAMPAIGNS}


# --------------------------------------------------------------------------------------
# Resolution against the vehicle and atmosphere
# --------------------------------------------------------------------------------------

@dataclass(frozen=True)
class ResolvedCampaign:
    """Everything a worker needs to run chunks (picklable, no file access).

    ``dispersions``: resolved (absolute) distributions of the inputs present in the physics;
    ``skipped``: optional entries whose input the physics lacks; ``refs``: their registry
    entries. ``vehicle`` has the campaign deploy box applied.
    """

    spec: CampaignSpec
    vehicle: VehicleSpec
    base_atmosphere: Atmosphere
    dispersions: dict[str, Distribution]
    refs: dict[str, InputRef]
    skipped: tuple[str, ...]
    label: str = "<campaign>"
    #: physics parameter -> campaign limit, set for every case (:data:`CRITERIA_PARAMS`)
    criteria_params: dict[str, float] = field(default_factory=dict)
    #: criteria (field names of :class:`SuccessCriteria`) applied after the run
    posthoc_criteria: tuple[str, ...] = ()
    #: SHA-256 of the contents of the vehicle / atmosphere files the campaign names
    #: (``vehicle``, ``atmosphere``; built-ins have none)
    input_digests: dict[str, str] = field(default_factory=dict)
    #: nominal values of the ``entry_covariance`` inputs (campaign units)
    covariance_nominal: dict[str, float] = field(default_factory=dict)

    @property
    def entry_covariance(self) -> EntryCovariance | None:
        return self.spec.entry_covariance

    @property
    def root_seed(self) -> int:
        return self.spec.campaign.root_seed

    def case_table(self) -> tuple[np.ndarray, np.ndarray]:
        """(case_id int64, site_mola_km float) of every case, site by site."""
        c = self.spec.campaign
        n = c.cases_per_site
        ids = np.concatenate([s * CASE_ID_STRIDE + np.arange(n, dtype=np.int64)
                              for s in range(len(c.site_mola_km))])
        sites = np.repeat(np.asarray(c.site_mola_km, dtype=float), n)
        return ids, sites

    def kept_ids(self) -> np.ndarray:
        """Case ids whose trajectories are kept."""
        c = self.spec.campaign
        k = min(self.spec.keep.trajectories_per_site, c.cases_per_site)
        return np.array([s * CASE_ID_STRIDE + j for s in range(len(c.site_mola_km))
                         for j in range(k)], dtype=np.int64)

    def as_run(self) -> dict[str, Any]:
        """The campaign as run (for the manifest): spec, vehicle, dispersions resolved."""
        spec = to_mapping(self.spec)
        if spec.get("entry_covariance") is None:  # absent: the hash of older runs is kept
            spec.pop("entry_covariance", None)
        return {"campaign": spec,
                "vehicle": to_mapping(self.vehicle),
                "atmosphere": self.base_atmosphere.describe(),
                "dispersions_resolved": {k: to_mapping(v) for k, v in self.dispersions.items()},
                "skipped_dispersions": list(self.skipped),
                "criteria_params": dict(self.criteria_params),
                "posthoc_criteria": list(self.posthoc_criteria),
                "input_files_sha256": dict(self.input_digests)}

    def spec_hash(self) -> str:
        """SHA-256 of :meth:`as_run` without the site list and the cases per site (what
        decides every case's result), for ``--resume``.

        Sites and cases are left out so that a campaign can grow on resume: case ids, hence
        inputs, of existing cases do not depend on them (the growth is checked separately:
        sites may only be appended, cases per site only increase)."""
        run = _jsonable(self.as_run())
        info = run["campaign"]["campaign"]
        for k in GROWABLE:
            info.pop(k, None)
        keep = run["campaign"].get("keep", {})
        for k, default in _KEEP_LATER.items():
            if keep.get(k) == default:
                keep.pop(k, None)
        text = json.dumps(run, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)
    if isinstance(x, np.generic):
        return x.item()
    return x


def _resolve_path(ref: str, base_dir: Path | None, builtin_names: Collection[str]) -> str:
    """A vehicle / atmosphere named in a campaign TOML: a built-in name is the built-in;
    anything else is a path, relative to the TOML's directory ``base_dir`` (never to the
    current directory)."""
    if ref in builtin_names or base_dir is None or Path(ref).is_absolute():
        return ref
    return str(base_dir / ref)


def _file_digest(ref: str, builtin_names: Collection[str]) -> str | None:
    """SHA-256 of the file ``ref`` names (None for a built-in name)."""
    path = Path(ref)
    if ref in builtin_names or not path.is_file():
        return None
    with open(path, "rb") as fh:
        return hashlib.file_digest(fh, "sha256").hexdigest()


def _check_nonnegative(d: Distribution, label: str, name: str) -> None:
    """Atmosphere scale factors must stay >= 0 (F_anchor > 0): bounded distributions only."""
    if d.dist == "normal":
        raise ConfigError(label, f"dispersions.{name}.dist", "a scale factor needs a bounded "
                          "distribution (truncated_normal, uniform, choice or constant)")
    lo = min(d.values) if d.dist == "choice" else d.value if d.dist == "constant" else d.low
    if lo is None or lo < 0 or (name == "atmosphere.density.F_anchor" and lo <= 0):
        raise ConfigError(label, f"dispersions.{name}", f"lowest possible value {lo} is not "
                          "allowed; a scale factor must be >= 0 (F_anchor > 0)")


def with_vehicle_values(vehicle: VehicleSpec, values: Mapping[str, Any], label: str
                        ) -> VehicleSpec:
    """``vehicle`` with the nominal values at dotted keys ``values`` replaced (e.g. a trade's
    ``parachute.diameter_m``), validated as if written in the vehicle file."""
    from ..vehicles import vehicle_from_mapping

    if not values:
        return vehicle
    m = to_mapping(vehicle)
    for key, value in values.items():
        try:
            set_dotted(m, key, value)
        except KeyError:
            raise ConfigError(label, f"variables.{key}", "not a key of the vehicle (its "
                              "tables: " + ", ".join(k for k, v in m.items()
                                                     if isinstance(v, dict)) + ")") from None
    try:
        return vehicle_from_mapping(m, file=label)
    except ConfigError as exc:
        raise ConfigError(label, f"variables.{exc.key}", exc.message) from None


def _moved_nominals(refs: Mapping[str, InputRef], nominal_vehicle: VehicleSpec,
                    spec: CampaignSpec) -> dict[str, float]:
    """Input -> how far a design moved its nominal from the vehicle file's (input units):
    an absolute dispersion of that input is centred on the new nominal (nominal + error)."""
    before = input_registry(nominal_vehicle, spec.atmosphere.density, spec.atmosphere.wind)
    return {k: r.nominal - before[k].nominal for k, r in refs.items()
            if k in before and math.isfinite(r.nominal) and math.isfinite(before[k].nominal)
            and r.nominal != before[k].nominal}
def _unused(ref: InputRef) -> str:
    """Why the flight does not read input ``ref`` ("" when it does)."""
    return ref.info.unused if ref.info is not None else ""


def _unknown_input(name: str, refs: Mapping[str, InputRef]) -> str:
    """The message for a dispersion naming no input: its new name if it is an old one, else
    the closest valid names."""
    renamed = [k for k, old in LEGACY_STREAMS.items() if old == name and k in refs]
    read = [k for k in renamed if not _unused(refs[k])]
    renamed = read or renamed
    if renamed:
        return f"unknown input (renamed: disperse {' or '.join(renamed)})"
    close = difflib.get_close_matches(name, list(refs), n=5, cutoff=0.6)
    if not close:  # e.g. the key without its section: match the last component
        tail = name.rsplit(".", 1)[-1]
        close = [k for k in refs if k.rsplit(".", 1)[-1] == tail][:5]
    hint = ("; close matches: " + ", ".join(close)) if close else ""
    return (f"unknown input{hint}; inputs are the numeric vehicle keys (e.g. "
            f"aeroshell.cd_scale) and {', '.join(k for k in refs if k.startswith('atmosphere.'))}")


def _check_integral(d: Distribution, label: str, name: str) -> None:
    """An integer key (e.g. an engine count) takes integral values: ``choice`` or ``constant``
    of whole numbers."""
    vals = d.values if d.dist == "choice" else (d.value,) if d.dist == "constant" else None
    if vals is None or any(v is None or v != round(v) for v in vals):
        raise ConfigError(label, f"dispersions.{name}", "an integer key takes whole numbers: "
                          "use dist 'choice' or 'constant' with integral values")


def _active_dispersions(dispersions: Mapping[str, Distribution],
                        refs: Mapping[str, InputRef], label: str,
                        moved: Mapping[str, float] | None = None
                        ) -> tuple[dict[str, Distribution], list[str]]:
    """The resolved distributions of the inputs ``refs`` has and the flight reads, and the
    optional entries skipped; any other entry is a ConfigError (see :func:`resolve`).
    ``moved``: input -> how far a trade design moved its nominal (the dispersion follows)."""
    active: dict[str, Distribution] = {}
    skipped: list[str] = []
    for name, dist in dispersions.items():
        ref = refs.get(name)
        unused = _unused(ref) if ref is not None else ""
        if ref is None or unused:
            if dist.optional:
                skipped.append(name)
                continue
            raise ConfigError(label, f"dispersions.{name}",
                              f"not read by this vehicle's flight: {unused}" if unused
                              else _unknown_input(name, refs))
        if not math.isfinite(ref.nominal) and (dist.relative or (
                dist.dist in ("normal", "truncated_normal") and dist.mean is None)):
            raise ConfigError(label, f"dispersions.{name}", "unset in the vehicle (off), so "
                              "there is no nominal value: give absolute values (mean, low, "
                              "high), not relative = true")
        try:
            active[name] = dist.shifted((moved or {}).get(name, 0.0)).resolved(ref.nominal)
        except ValueError as exc:
            raise ConfigError(label, f"dispersions.{name}", str(exc)) from None
        if ref.kind == "atmosphere":
            _check_nonnegative(active[name], label, name)
        elif ref.info is not None and ref.info.integer:
            _check_integral(active[name], label, name)
    return active, skipped


def _covariance_nominal(spec: CampaignSpec, refs: Mapping[str, InputRef],
                        active: Mapping[str, Distribution], crit_params: Mapping[str, float],
                        label: str) -> dict[str, float]:
    """Nominal values of the entry-covariance inputs; an input also dispersed on its own is a
    ConfigError."""
    cov = spec.entry_covariance
    if cov is None:
        return {}
    for name in cov.inputs:
        if name in active or name in crit_params:
            raise ConfigError(label, f"dispersions.{COVARIANCE_NAME}.inputs",
                              f"{name} also has its own [dispersions.{name}] entry; keep one")
    return {name: float(refs[name].nominal) for name in cov.inputs}


def resolve(spec: CampaignSpec, base_dir: Path | None = None,
            label: str = "<campaign>",
            vehicle_values: Mapping[str, Any] | None = None) -> ResolvedCampaign:
    """Resolve the vehicle, atmosphere and dispersion table of ``spec``.

    An entry naming an input this vehicle does not have is a :class:`ConfigError` naming the
    close matches (an old name: its new one), one naming a key the flight does not read gives
    the reason; unless it is ``optional`` (then skipped and recorded). So is one whose values
    can leave the vehicle schema's range for that input, or a mass combination that leaves
    less than the backshell hardware (:mod:`edlmc.campaigns.bounds`). ``vehicle_values``
    (dotted vehicle key -> value) replace vehicle nominal values (:func:`with_vehicle_values`).
    """
    from ..atmospheres import builtins as atmosphere_builtins
    from ..atmospheres import load as load_atmosphere
    from ..vehicles import builtin_vehicles, load_vehicle

    c = spec.campaign
    vehicle_ref = _resolve_path(c.vehicle, base_dir, builtin_vehicles())
    nominal_vehicle = load_vehicle(vehicle_ref)
    vehicle = with_vehicle_values(nominal_vehicle, vehicle_values or {}, label)
    if spec.success.deploy_box is not None:
        if vehicle.parachute is None:
            raise ConfigError(label, "success.deploy_box", f"vehicle {vehicle.name!r} has no "
                              "[parachute]: a deploy box does not apply")
        vehicle = dataclasses.replace(
            vehicle, parachute=dataclasses.replace(vehicle.parachute,
                                                   deploy_box=spec.success.deploy_box))
    atm_ref = _resolve_path(c.atmosphere, base_dir, atmosphere_builtins())
    atm = load_atmosphere(atm_ref, format=c.atmosphere_format, datum=c.atmosphere_datum)
    digests = {k: d for k, d in (("vehicle", _file_digest(vehicle_ref, builtin_vehicles())),
                                 ("atmosphere", _file_digest(atm_ref, atmosphere_builtins())))
               if d is not None}
    refs = input_registry(vehicle, spec.atmosphere.density, spec.atmosphere.wind)
    moved = _moved_nominals(refs, nominal_vehicle, spec) if vehicle_values else {}
    active, skipped = _active_dispersions(spec.dispersions, refs, label, moved)
    crit_params: dict[str, float] = {}
    posthoc: list[str] = []
    for fname, *_ in CRITERIA:
        lim = getattr(spec.success, fname)
        if lim is None:
            continue
        param = CRITERIA_PARAMS.get(fname)
        if param is not None and param in refs and refs[param].kind == "param":
            if param in active:
                raise ConfigError(label, f"success.{fname}", f"sets physics parameter {param}, "
                                  f"which dispersions.{param} also sets; keep one")
            crit_params[param] = float(lim)
        else:
            posthoc.append(fname)
    cov_nominal = _covariance_nominal(spec, refs, active, crit_params, label)
    plan = ResolvedCampaign(spec=spec, vehicle=vehicle, base_atmosphere=atm, dispersions=active,
                            refs={k: refs[k] for k in active}, skipped=tuple(skipped),
                            label=label, criteria_params=crit_params,
                            posthoc_criteria=tuple(posthoc), input_digests=digests,
                            covariance_nominal=cov_nominal)
    extents = check_ranges(active, plan.refs, vehicle, c.root_seed, plan.case_table()[0], label)
    check_masses(extents, vehicle, label)
    return plan


__all__ = [
    "AtmosphereSection", "BUILTIN_CAMPAIGNS", "CASE_ID_STRIDE", "CRITERIA", "CRITERIA_PARAMS",
    "GROWABLE",
    "CampaignInfo",
    "CampaignSpec", "KeepSpec", "ResolvedCampaign", "SuccessCriteria", "builtin_campaigns",
    "campaign_from_mapping", "load_campaign", "resolve",
]
