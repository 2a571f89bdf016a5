"""Dispersion distributions, the registry of dispersible inputs, and per-case sampling.

A campaign's ``[dispersions]`` table names inputs of the physics and gives each a distribution
(:class:`Distribution`). Dispersing an input only replaces its per-case array in the batch
(:class:`~edlmc.simulation.CaseInputs` field, ``params`` entry or atmosphere realization
override); the code path is the same for every case.

Distributions (parameters in the **input's units**, or, with ``relative = true``, in units of
the input's nominal value, e.g. ``low = 0.98, high = 1.02`` for ±2 %):

``normal``            mean (default: the nominal value), sd: 1σ spread.
``truncated_normal``  mean (default: nominal), sd: 1σ of the *parent* normal; low, high: the
                      bounds outside which values are physically meaningless or out of the
                      qualified range. Sampled by inverse CDF from one uniform draw.
``uniform``           low, high: the bounds of an interval with no preferred value inside.
``choice``            values (list) and optional weights (relative probabilities).
``constant``          value: fixed for every case (a campaign-wide change of an input).

Seeding (docs/architecture.md#seeding): case ``i`` draws input ``name`` from its own stream,
``SeedSequence(root_seed, spawn_key=(i, stream_index(stream_name(name))))``, exactly one value
per case. A case's inputs therefore depend only on (root seed, case id, input name), never on
chunking, worker count or the order of the table. The stream of an input that existed before
the inputs were named by their vehicle keys keeps its old name (:data:`LEGACY_STREAMS`, frozen
stream ids for reproducibility across versions); any other input's stream is
``"input." + name``.

Input names (:func:`input_registry`): the dotted key of every numeric vehicle field
(:func:`edlmc.vehicles.params.vehicle_keys`: ``entry.fpa_inertial_deg``,
``aeroshell.cd_scale``, ``helicopter.rotor.cd_mean``, ...), in the vehicle TOML's units
(degrees stay degrees); and the atmosphere realization overrides under their campaign keys
``atmosphere.density.s_rho``, ``atmosphere.density.F_anchor``, ``atmosphere.wind.s_w``,
``atmosphere.wind.S_w`` (docs/models.md#atmosphere-dispersion, #winds).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..atmospheres.dispersion import DensityDispersion, case_generators, stream_index
from ..atmospheres.winds import WindDispersion
from ..config import ConfigError, choice, num
from ..seeding import spawned_uniforms
from ..vehicles.params import KeyInfo, vehicle_keys
from ..vehicles.spec import VehicleSpec

Array = NDArray[np.float64]

#: Distribution kinds of a dispersion-table entry.
DIST_KINDS: tuple[str, ...] = ("normal", "truncated_normal", "uniform", "choice", "constant")

#: Atmosphere realization inputs that a dispersion may set per case (realize_batch overrides),
#: named by their ``[atmosphere]`` campaign keys.
ATMOSPHERE_INPUTS: dict[str, tuple[str, str, str]] = {
    # campaign name: (override key, unit, meaning)
    "atmosphere.density.s_rho": ("s_rho", "-", "density perturbation scale (Mars-GRAM rpscale)"),
    "atmosphere.density.F_anchor": ("F_anchor", "-", "median density column scale factor"),
    "atmosphere.wind.s_w": ("s_w", "-", "mean-wind profile scale factor (Mars-GRAM wmscale)"),
    "atmosphere.wind.S_w": ("S_w", "-", "random-wind scale factor (Mars-GRAM rwscale)"),
}

#: Frozen stream ids for reproducibility across versions: input name -> the name its random
#: stream had before inputs were named by their vehicle keys (``"input." + old name``). Used
#: only to derive the stream (:func:`stream_name`), so every published draw is reproduced;
#: never extend it (a new input's stream is ``"input." + its name``). The deploy-trigger
#: threshold and the sensed-deceleration timer shared the old name ``trigger_value`` (a
#: vehicle has one of them); the old radian parameters were given in radians under these
#: names, the new keys in degrees.
LEGACY_STREAMS: dict[str, str] = {
    "entry.fpa_inertial_deg": "fpa_inertial_deg",
    "entry.speed_inertial_mps": "speed_inertial_mps",
    "entry.mass_kg": "entry_mass_kg",
    "aeroshell.cd_scale": "aeroshell_cd_scale",
    "aeroshell.lift_to_drag": "lift_to_drag",
    "aeroshell.bank_deg": "bank_deg",
    "parachute.cd_scale": "chute_cd_scale",
    "parachute.inflation_n": "inflation_n",
    "parachute.deploy_trigger.value": "trigger_value",
    "parachute.deploy_trigger.timer_s": "trigger_value",
    "parachute.line_stretch_delay_s": "line_stretch_delay_s",
    "heatshield.jettison_delay_s": "jettison_delay_s",
    "heatshield.mass_kg": "heatshield_mass_kg",
    **{f"helicopter.rotor.{k}": f"heli_{k}" for k in (
        "vrs_f", "k_induced", "cd_mean", "ct_sigma_max", "omega_max", "tau_max", "mtip_max")},
    "helicopter.rotor.mass": "heli_mass_kg",
    "helicopter.extraction.delay_after_jettison_s": "heli_extraction_delay_s",
    "helicopter.extraction.duration_s": "heli_extraction_duration_s",
    "helicopter.extraction.offset_m": "heli_sep_offset_m",
    "helicopter.spinup.time_s": "heli_spinup_time_s",
    "helicopter.spinup.torque_limit_nm": "heli_spinup_torque_nm",
    "helicopter.spinup.omega_cmd_rad_s": "heli_omega_cmd",
    "helicopter.spinup.inertia_kg_m2": "heli_rotor_inertia",
    "helicopter.spinup.pi_kp": "heli_pi_kp",
    "helicopter.spinup.pi_ki": "heli_pi_ki",
    "helicopter.release.agl_m": "heli_release_agl_m",
    "helicopter.release.altimeter_bias_m": "heli_altimeter_bias_m",
    "helicopter.release.altimeter_scale_error": "heli_altimeter_scale_err",
    "helicopter.release.alpha_deg": "heli_release_alpha_deg",
    "helicopter.release.delta_v_mps": "heli_sep_dv_mps",
    "helicopter.release.agl_min_m": "heli_release_agl_min_m",
    "helicopter.release.agl_max_m": "heli_release_agl_max_m",
    "helicopter.release.speed_max_mps": "heli_release_speed_max_mps",
    "helicopter.guidance_params.coast_s": "heli_coast_s",
    "helicopter.guidance_params.ct_sigma_brake": "heli_ct_sigma_brake",
    "helicopter.guidance_params.alpha_safe_deg": "heli_alpha_safe_deg",
    "helicopter.guidance_params.vrs_exit_ratio": "heli_vrs_exit_ratio",
    "helicopter.guidance_params.divert_tilt_deg": "heli_divert_tilt_deg",
    "helicopter.guidance_params.divert_offset_m": "heli_divert_offset_m",
    "helicopter.guidance_params.divert_azimuth_deg": "heli_divert_azimuth_deg",
    "helicopter.guidance_params.capture_speed_mps": "heli_capture_speed_mps",
    "helicopter.guidance_params.kv": "heli_kv",
    "helicopter.guidance_params.kp": "heli_kp",
    "helicopter.guidance_params.modeb_vz_gain_deg_per_mps": "heli_modeb_vz_gain",
    "helicopter.guidance_params.modeb_theta_max_deg": "heli_modeb_theta_max",
    "helicopter.attitude.tau_s": "heli_att_tau_s",
    "helicopter.attitude.rate_max_deg_s": "heli_att_rate_max",
    "helicopter.attitude.tilt_max_deg": "heli_tilt_max",
    "helicopter.hover.speed_max_mps": "heli_hover_speed_mps",
    "helicopter.hover.accel_max_mps2": "heli_hover_accel_mps2",
    "helicopter.hover.sustain_s": "heli_hover_sustain_s",
    "helicopter.hover.h_min_m": "heli_h_min_m",
    "helicopter.hover.backshell_clear_m": "heli_backshell_clear_m",
    "helicopter.hover.hold_max_s": "heli_hold_max_s",
    "helicopter.limits.min_separation_m": "heli_min_separation_m",
    "helicopter.limits.backshell_radius_m": "heli_backshell_radius_m",
    "helicopter.limits.vrs_time_max_s": "heli_vrs_time_max_s",
    "helicopter.limits.torque_saturation_max_s": "heli_sat_time_max_s",
    "helicopter.limits.omega_margin": "heli_omega_margin",
    **{f"airbag.{k}": k for k in ("rad_total_impulse_ns", "rad_burn_s", "rad_propellant_kg",
                                  "rad_null_agl_m", "rad_fire_agl_m", "bridle_cut_agl_m")},
    "airbag.vmax_vertical_mps": "airbag_vmax_vertical_mps",
    "airbag.vmax_horizontal_mps": "airbag_vmax_horizontal_mps",
    "atmosphere.density.s_rho": "atm_s_rho",
    "atmosphere.density.F_anchor": "atm_F_anchor",
    "atmosphere.wind.s_w": "atm_s_w",
    "atmosphere.wind.S_w": "atm_S_w",
}


def stream_name(name: str) -> str:
    """Random-stream name of dispersed input ``name``: ``"input." + name``, or for an input
    of :data:`LEGACY_STREAMS` ``"input." + its old name`` (see :func:`input_generators`)."""
    return "input." + LEGACY_STREAMS.get(name, name)


def input_stream_index(name: str) -> int:
    """Spawn-key index of input ``name``'s stream: ``stream_index(stream_name(name))``."""
    return stream_index(stream_name(name))


def input_generators(root_seed: int, case_ids: ArrayLike, name: str) -> list[np.random.Generator]:
    """One generator per case for input ``name``:
    ``SeedSequence(root_seed, spawn_key=(case_id, input_stream_index(name)))``."""
    s = stream_name(name)
    return case_generators(root_seed, case_ids, streams=(s,),
                           indices={s: input_stream_index(name)})[s]


@dataclass(frozen=True)
class Distribution:
    """One ``[dispersions.<input>]`` entry: a distribution in the input's units.

    ``doc`` states the physical meaning and the reason for the numbers; ``optional = true``
    lets a campaign name an input that the vehicle's physics may not provide yet (it is then
    skipped with a note, recorded in the manifest) instead of being an error.
    """

    dist: str = choice("normal", DIST_KINDS, "distribution kind")
    mean: float | None = num(None, doc="mean (normal / truncated normal); default: nominal")
    sd: float | None = num(None, 0.0, math.inf, doc="1-sigma (of the parent normal)")
    low: float | None = num(None, doc="lower bound (uniform / truncated normal)")
    high: float | None = num(None, doc="upper bound (uniform / truncated normal)")
    values: tuple[float, ...] = field(default=(), metadata={"doc": "choice values"})
    weights: tuple[float, ...] = field(default=(), metadata={"range": (0.0, math.inf),
                                                             "doc": "choice weights"})
    value: float | None = num(None, doc="constant value")
    relative: bool = False
    optional: bool = False
    doc: str = ""

    def __post_init__(self) -> None:
        d = self.dist
        used = {"normal": {"mean", "sd"}, "truncated_normal": {"mean", "sd", "low", "high"},
                "uniform": {"low", "high"}, "choice": {"values", "weights"},
                "constant": {"value"}}[d]
        for key in ("mean", "sd", "low", "high", "value"):
            if getattr(self, key) is not None and key not in used:
                raise ValueError(f"{key}: not a parameter of dist {d!r} (its parameters: "
                                 f"{', '.join(sorted(used))})")
        for key in ("values", "weights"):
            if getattr(self, key) and key not in used:
                raise ValueError(f"{key}: not a parameter of dist {d!r} (its parameters: "
                                 f"{', '.join(sorted(used))})")
        if d in ("normal", "truncated_normal") and self.sd is None:
            raise ValueError(f"sd: required for dist {d!r} (1-sigma, >= 0, in the input's units)")
        if d in ("uniform", "truncated_normal"):
            if self.low is None or self.high is None:
                raise ValueError(f"{'low' if self.low is None else 'high'}: required for dist "
                                 f"{d!r} (finite bounds, low < high)")
            if not self.low < self.high:
                raise ValueError(f"low: {self.low} must be < high {self.high}")
        if d == "truncated_normal":
            assert self.sd is not None
            if self.sd <= 0.0:
                raise ValueError("sd: must be > 0 for a truncated normal")
            if self.mean is not None and not self.low <= self.mean <= self.high:  # type: ignore
                raise ValueError(f"mean: {self.mean} must lie in [low, high] = "
                                 f"[{self.low}, {self.high}]")
        if d == "choice":
            if not self.values:
                raise ValueError("values: required for dist 'choice' (a non-empty list)")
            if self.weights and len(self.weights) != len(self.values):
                raise ValueError(f"weights: {len(self.weights)} weights for "
                                 f"{len(self.values)} values")
            if self.weights and sum(self.weights) <= 0.0:
                raise ValueError("weights: must not all be zero")
        if d == "constant" and self.value is None:
            raise ValueError("value: required for dist 'constant'")

    # ------------------------------------------------------------------ resolved numbers
    def resolved(self, nominal: float) -> Distribution:
        """Absolute parameters: the mean defaulted to ``nominal``, relative ones × nominal."""
        from dataclasses import replace

        f = nominal if self.relative else 1.0

        def sc(x: float | None) -> float | None:
            return None if x is None else x * f

        mean = self.mean
        if self.dist in ("normal", "truncated_normal") and mean is None:
            mean = 1.0 if self.relative else nominal
        if self.dist == "truncated_normal":
            m, a, b = sc(mean), sc(self.low), sc(self.high)
            a, b = min(a, b), max(a, b)  # type: ignore[type-var]
            if not a <= m <= b:  # type: ignore[operator]
                raise ValueError(f"mean: {m} (nominal {nominal}) lies outside [low, high] = "
                                 f"[{a}, {b}]")
        lo, hi = sc(self.low), sc(self.high)
        if lo is not None and hi is not None and lo > hi:  # negative nominal, relative
            lo, hi = hi, lo
        return replace(self, mean=sc(mean), sd=None if self.sd is None else abs(self.sd * f),
                       low=lo, high=hi, values=tuple(v * f for v in self.values),
                       value=sc(self.value), relative=False)

    def shifted(self, delta: float) -> Distribution:
        """The same error around a nominal moved by ``delta`` (input units): every absolute
        location parameter moves (mean, bounds, choice values, constant); a relative
        distribution is already expressed around its nominal and stays as it is."""
        from dataclasses import replace

        if self.relative or delta == 0.0:
            return self

        def sh(x: float | None) -> float | None:
            return None if x is None else x + delta

        return replace(self, mean=sh(self.mean), low=sh(self.low), high=sh(self.high),
                       values=tuple(v + delta for v in self.values), value=sh(self.value))

    def moments(self) -> tuple[float, float]:
        """Theoretical (mean, standard deviation) of a resolved distribution."""
        d = self.dist
        if d == "normal":
            return float(self.mean), float(self.sd)  # type: ignore[arg-type]
        if d == "truncated_normal":
            from scipy.stats import truncnorm

            a, b = self._ab()
            m, v = truncnorm.stats(a, b, loc=self.mean, scale=self.sd, moments="mv")
            return float(m), float(math.sqrt(v))
        if d == "uniform":
            lo, hi = float(self.low), float(self.high)  # type: ignore[arg-type]
            return 0.5 * (lo + hi), (hi - lo) / math.sqrt(12.0)
        if d == "choice":
            vals = np.asarray(self.values, dtype=float)
            w = self._weights()
            m = float(np.sum(w * vals))
            return m, float(math.sqrt(np.sum(w * (vals - m) ** 2)))
        return float(self.value), 0.0  # type: ignore[arg-type]

    def _ab(self) -> tuple[float, float]:
        sd = float(self.sd)  # type: ignore[arg-type]
        return ((float(self.low) - float(self.mean)) / sd,  # type: ignore[arg-type]
                (float(self.high) - float(self.mean)) / sd)  # type: ignore[arg-type]

    def _weights(self) -> Array:
        w = np.asarray(self.weights, dtype=float) if self.weights \
            else np.ones(len(self.values))
        return w / w.sum()

    # ------------------------------------------------------------------ sampling
    def sample(self, gens: Sequence[np.random.Generator]) -> Array:
        """One value per generator (case) of a resolved distribution; one draw per case."""
        n = len(gens)
        d = self.dist
        if d == "constant":
            return np.full(n, float(self.value))  # type: ignore[arg-type]
        if d == "normal":
            z = np.array([g.standard_normal() for g in gens], dtype=float)
            return float(self.mean) + float(self.sd) * z  # type: ignore[arg-type]
        return self.from_uniform(np.array([g.random() for g in gens], dtype=float))

    @property
    def draws_uniform(self) -> bool:
        """Whether a case's value is a function of one ``random()`` draw of its stream."""
        return self.dist in ("uniform", "truncated_normal", "choice")

    def from_uniform(self, u: Array) -> Array:
        """The values of a :attr:`draws_uniform` distribution at uniform draws ``u``
        (inverse transform)."""
        d = self.dist
        if d == "uniform":
            lo, hi = float(self.low), float(self.high)  # type: ignore[arg-type]
            return lo + (hi - lo) * u
        if d == "truncated_normal":
            from scipy.stats import truncnorm

            a, b = self._ab()
            x = truncnorm.ppf(u, a, b, loc=self.mean, scale=self.sd)
            return np.clip(np.asarray(x, dtype=float), self.low, self.high)
        if d != "choice":
            raise ValueError(f"a {d!r} distribution is not drawn from one uniform")
        cum = np.cumsum(self._weights())
        idx = np.minimum(np.searchsorted(cum, u, side="right"), len(self.values) - 1)
        return np.asarray(self.values, dtype=float)[idx]


# --------------------------------------------------------------------------------------
# Input registry
# --------------------------------------------------------------------------------------

@dataclass(frozen=True)
class InputRef:
    """A dispersible input: where it lives in the batch and its nominal value.

    ``kind``: ``"param"`` (``CaseInputs.params[key]``, a vehicle key; ``info`` its schema
    entry) or ``"atmosphere"`` (realization override ``key``). Values are in the campaign's
    units, which are the vehicle TOML's (degrees stay degrees)."""

    name: str
    kind: str
    key: str
    nominal: float
    unit: str = "-"
    meaning: str = ""
    info: KeyInfo | None = None


def input_registry(vehicle: VehicleSpec, density: DensityDispersion | None = None,
                   wind: WindDispersion | None = None) -> dict[str, InputRef]:
    """Every input a campaign may name for ``vehicle``, by campaign name: every numeric
    vehicle key (walked from the schema, :func:`edlmc.vehicles.params.vehicle_keys`, so a new
    field is dispersible without changes here; keys the flight does not read carry the reason
    in ``info.unused`` and are refused by :func:`edlmc.campaigns.spec.resolve`) and the
    atmosphere realization overrides."""
    density = DensityDispersion() if density is None else density
    wind = WindDispersion() if wind is None else wind
    reg: dict[str, InputRef] = {}
    for key, info in vehicle_keys(vehicle).items():
        reg[key] = InputRef(key, "param", key, info.nominal, info.unit,
                            info.doc or f"vehicle key {key}", info)
    atm_nominal = {"s_rho": density.s_rho, "F_anchor": density.F_anchor, "s_w": wind.s_w,
                   "S_w": wind.S_w}
    for name, (key, unit, meaning) in ATMOSPHERE_INPUTS.items():
        reg[name] = InputRef(name, "atmosphere", key, float(atm_nominal[key]), unit, meaning)
    return reg


def flatten_dispersions(table: Mapping[str, Any], file: str, prefix: str = "dispersions"
                        ) -> dict[str, Any]:
    """The ``[dispersions]`` table keyed by dotted input names.

    ``[dispersions."aeroshell.cd_scale"]`` (a quoted dotted key) and
    ``[dispersions.aeroshell.cd_scale]`` (nested tables) name the same input: a table holding
    ``dist``, any value that is not a table, or nothing is one input's entry; a table of tables
    only is a level of the name. Naming an input twice is a ConfigError."""
    out: dict[str, Any] = {}

    def walk(node: Mapping[str, Any], path: str) -> None:
        for k, v in node.items():
            name = f"{path}.{k}" if path else str(k)
            leaf = (not isinstance(v, Mapping) or not v or "dist" in v
                    or any(not isinstance(x, Mapping) for x in v.values()))
            if not leaf:
                walk(v, name)
            elif name in out:
                raise ConfigError(file, f"{prefix}.{name}", "named twice (as a quoted dotted "
                                  "key and as nested tables); keep one")
            else:
                out[name] = v

    walk(table, "")
    return out


def sample_inputs(dispersions: Mapping[str, Distribution], root_seed: int,
                  case_ids: ArrayLike) -> dict[str, Array]:
    """Per-case values (campaign units) of resolved ``dispersions`` for ``case_ids``."""
    ids = np.atleast_1d(np.asarray(case_ids, dtype=np.int64))
    return {name: _sample_input(dist, root_seed, ids, name)
            for name, dist in dispersions.items()}


def _sample_input(dist: Distribution, root_seed: int, ids: NDArray[np.int64], name: str
                  ) -> Array:
    """``dist.sample(input_generators(root_seed, ids, name))``; a one-uniform distribution
    takes its draws from :func:`~edlmc.seeding.spawned_uniforms` (bitwise the generators'
    first ``random()``, without building them)."""
    if dist.draws_uniform:
        return dist.from_uniform(spawned_uniforms(int(root_seed), ids, input_stream_index(name)))
    return dist.sample(input_generators(root_seed, ids, name))


__all__ = [
    "ATMOSPHERE_INPUTS", "DIST_KINDS", "Distribution", "InputRef", "LEGACY_STREAMS",
    "flatten_dispersions", "input_generators", "input_registry", "input_stream_index",
    "sample_inputs", "stream_name",
]
