"""Frozen per-run atmosphere realizations: density/temperature/pressure and wind dispersion.

Models: docs/models.md#atmosphere-dispersion, #winds, #tabulated-profiles; seeding:
docs/architecture.md#seeding.

* One realization per case, precomputed on the 0.25 km grid of
  :data:`~edlmc.atmospheres.base.DEFAULT_GRID_M` (−10…200 km) and shared by every body of the
  case (capsule, heatshield, backshell, helicopter) - a :class:`ProfileBatch` column.
* Density::

      ξ ~ N(0,1);  F = F_anchor exp(σ_F ξ)                      column scale factor
      η: unit AR(1) in altitude, top down, φ = exp(−Δh/L_ρ)     L_ρ = 8 km
      δ = s_ρ σ_ρ(h) η  (+ s_ρ σ_ρ(h) ξ₂ with amat_bias)
      ρ = ρ_nom F e^δ
      isobaric  (default, as GRAM): p = p_nom F,      T = T_nom e^−δ  (p = ρ R T still holds)
      isothermal (AMAT-like):       p = p_nom F e^δ,  T = T_nom

  σ_ρ(h) is the project's fit to Mars-GRAM 2010 ``sigD``. ``s_rho`` plays the role of
  Mars-GRAM's ``rpscale``; 0.4-0.6 is closer to TES / mesoscale variability (Justh & Justus
  2007, as summarised in docs/models.md#atmosphere-dispersion). ``amat_bias`` adds a fully
  correlated σ_ρ(h)·ξ₂ shift like AMAT's DENSLO/DENSHI profiles; it is scaled by ``s_rho`` here, as
  GRAM's ±1σ profiles are by ``rpscale``.
* Winds and gusts: :mod:`.winds` (docs/models.md#winds).

Seeding (docs/architecture.md#seeding): case ``i`` draws stream ``k`` from
``SeedSequence(root_seed, spawn_key=(i, k))`` — the same as child ``k`` of
``SeedSequence(root_seed, spawn_key=(i,))`` — with a stable index per stream name
(:func:`stream_index`). Every case draws a fixed number of normals per stream in a fixed order,
so its realization depends only on its own generators, never on the batch it is built in, and
switching an option (e.g. ``amat_bias``) does not reshuffle the other draws.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..config import choice, num, to_mapping
from ..constants import gamma_co2_mix
from ..seeding import spawned_generators
from .base import DEFAULT_GRID_M, Atmosphere, AtmState, ProfileBatch
from .winds import (
    GustModel,
    WindDispersion,
    check_fields,
    realize_gusts,
    realize_winds,
)
from .winds import ar1_columns as _ar1

Array = NDArray[np.float64]


@dataclass(frozen=True)
class DensityDispersion:
    """Density / temperature / pressure dispersion settings
    (docs/models.md#atmosphere-dispersion)."""

    #: Perturbation scale (Mars-GRAM ``rpscale``); 1 = Mars-GRAM-size σ_ρ(h). 0.4-0.6 is closer
    #: to TES/mesoscale variability (Justh & Justus 2007) - sweep it.
    s_rho: float = num(1.0, 0.0, 2.0, doc="density perturbation scale (rpscale)")
    #: Vertical correlation length: 8 km, project fit to Mars-GRAM vertical profiles.
    L_rho_m: float = num(8000.0, 1000.0, 50000.0, "m", "AR(1) correlation length in altitude")
    #: 1σ of ln F: 0 with a site-specific profile; use 0.10 when the built-in nominal stands in
    #: for another site or season, 0.05 for a well-characterised one [assumption].
    sigma_F: float = num(0.0, 0.0, 0.5, doc="1-sigma of the log column scale factor")
    #: Median column scale: 1, or from a target surface pressure
    #: (docs/models.md#site-elevation).
    F_anchor: float = num(1.0, 0.05, 20.0, doc="median column scale factor")
    #: "isobaric": random part moves ρ and T at fixed p, as GRAM; "isothermal": T fixed,
    #: p ∝ ρ, as AMAT.
    mode: str = choice("isobaric", ("isobaric", "isothermal"), "thermodynamic closure")
    #: Off: no fully correlated shift (Mars-GRAM-like); on: AMAT's DENSLO/DENSHI-style bias.
    amat_bias: bool = False

    def __post_init__(self) -> None:
        check_fields(self)


def sigma_rho(h_m: ArrayLike) -> Array:
    """Fractional 1σ of ln ρ versus areoid height (docs/models.md#atmosphere-dispersion; fit to
    Mars-GRAM ``sigD``).

    2 % up to 5 km; 2 %·exp((h − 5)/35) to 100 km; 30 % + 0.5 %/km to 130 km; 45 % above.
    """
    hk = np.asarray(h_m, dtype=float) / 1000.0
    mid = 0.02 * np.exp((np.clip(hk, 5.0, 100.0) - 5.0) / 35.0)
    high = 0.30 + 0.005 * (hk - 100.0)
    return np.where(hk <= 100.0, mid, np.where(hk <= 130.0, high, 0.45))


# --------------------------------------------------------------------------------------
# Seeding (docs/architecture.md#seeding)
# --------------------------------------------------------------------------------------

#: Random streams of an atmosphere realization and what each case draws from them, in order:
#: density: ξ (F), ξ₂ (amat bias), ε_ρ[n_grid]; wind: ψ, ε_u[n_grid], ε_v[n_grid];
#: gust: ε_gu, ε_gv, ε_gw [n_grid each].
ATM_STREAMS: tuple[str, ...] = ("density", "wind", "gust")


def stream_index(name: str) -> int:
    """Stable 32-bit index of a named random stream: the first 4 bytes (big-endian) of the
    BLAKE2b digest of ``"edlmc.stream." + name``. Independent of Python's hash seed and of any
    list order, so adding a stream anywhere never reseeds the others."""
    digest = hashlib.blake2b(("edlmc.stream." + name).encode(), digest_size=8).digest()
    return int.from_bytes(digest[:4], "big")


#: Spawn-key index of each atmosphere stream (read-only).
STREAM_INDEX: Mapping[str, int] = MappingProxyType(
    {s: stream_index("atmosphere." + s) for s in ATM_STREAMS})


def case_generators(root_seed: int, case_ids: ArrayLike,
                    streams: Sequence[str] = ATM_STREAMS,
                    indices: Mapping[str, int] | None = None
                    ) -> dict[str, list[np.random.Generator]]:
    """One PCG64 generator per case and stream:
    ``SeedSequence(root_seed, spawn_key=(case_id, index[stream]))``
    (docs/architecture.md#seeding), built for the whole batch at once
    (:func:`edlmc.seeding.spawned_generators`, bitwise numpy's)."""
    idx = STREAM_INDEX if indices is None else indices
    return {s: spawned_generators(int(root_seed), case_ids, int(idx[s])) for s in streams}


# --------------------------------------------------------------------------------------
# Batch realization
# --------------------------------------------------------------------------------------

_OVERRIDABLE = ("s_rho", "sigma_F", "F_anchor", "s_w", "S_w")


def _grid_heights(grid: tuple[float, float, float]) -> Array:
    lo, hi, step = grid
    return np.arange(lo, hi + 0.5 * step, step)


def _nominal(base: Atmosphere | Sequence[Atmosphere], n: int,
             grid: tuple[float, float, float]) -> tuple[Array, ...]:
    """Nominal (ln ρ, ln p, T, u, v) columns: shape (n_grid, 1) for one base, (n_grid, n) for
    one base per case (each distinct object sampled once)."""
    if isinstance(base, Atmosphere):
        b = ProfileBatch.from_atmosphere(base, 1, grid)
        return tuple(np.asarray(x[:, :1]) for x in (b.ln_rho, b.ln_p, b.T, b.u_east, b.v_north))
    bases = list(base)
    if len(bases) != n:
        raise ValueError(f"{len(bases)} base atmospheres for {n} cases")
    cache: dict[int, ProfileBatch] = {}
    for a in bases:
        if id(a) not in cache:
            cache[id(a)] = ProfileBatch.from_atmosphere(a, 1, grid)
    cols = [cache[id(a)] for a in bases]
    return tuple(np.concatenate([getattr(c, f)[:, :1] for c in cols], axis=1)
                 for f in ("ln_rho", "ln_p", "T", "u_east", "v_north"))


def _per_case(name: str, default: float, overrides: Mapping[str, ArrayLike], n: int) -> Array:
    x = np.asarray(overrides.get(name, default), dtype=float)
    try:
        x = np.broadcast_to(x, (n,)).astype(float)
    except ValueError:
        raise ValueError(f"override {name!r} must be a scalar or have one value per case "
                         f"({n}), got shape {x.shape}") from None
    if not np.all(np.isfinite(x)) or np.any(x < 0) or (name == "F_anchor" and np.any(x <= 0)):
        raise ValueError(f"override {name!r} must be finite and non-negative"
                         + (" (F_anchor > 0)" if name == "F_anchor" else ""))
    return x


def _draws(gens: Sequence[np.random.Generator], size: int) -> Array:
    """(n_cases, size) standard normals, one call per case on its own generator."""
    return np.stack([np.asarray(g.standard_normal(size), dtype=float) for g in gens])


def realize_batch(base: Atmosphere | Sequence[Atmosphere],
                  rngs: Mapping[str, Sequence[np.random.Generator]], *,
                  density: DensityDispersion | None = None,
                  wind: WindDispersion | None = None,
                  gusts: GustModel | None = None,
                  site_elevation_m: ArrayLike = 0.0,
                  overrides: Mapping[str, ArrayLike] | None = None,
                  grid: tuple[float, float, float] = DEFAULT_GRID_M,
                  ) -> tuple[ProfileBatch, dict[str, Array]]:
    """Dispersed atmosphere columns for ``n`` cases (docs/models.md#atmosphere-dispersion, #winds).

    ``base``: the nominal atmosphere (or one per case, e.g. picks from a ``ProfileSet``).
    ``rngs``: ``{"density": [g_0..g_{n-1}], "wind": [...], "gust": [...]}`` - one generator per
    case per stream (:func:`case_generators`); "gust" is needed only with gusts enabled.
    ``site_elevation_m``: MOLA site height per case (scalar or (n,)) for h_agl = h − h_site
    (surface-layer taper, gust layer). ``overrides``: per-case values (scalar or (n,)) replacing
    the config's ``s_rho``, ``sigma_F``, ``F_anchor``, ``s_w`` or ``S_w`` (e.g. campaign-dispersed
    scale factors, F_anchor from a target surface pressure, docs/models.md#site-elevation).

    Returns the :class:`ProfileBatch` (fields (n_grid, n)) and the realized per-case scalars,
    for the campaign's ``in_<name>`` columns: ``atm_F``, ``atm_xi_F``, ``atm_F_anchor``,
    ``atm_s_rho``, ``atm_psi_rad``, ``atm_s_w``, ``atm_S_w`` (+ ``atm_xi_bias`` with amat_bias).
    """
    density = DensityDispersion() if density is None else density
    wind = WindDispersion() if wind is None else wind
    gust_on = gusts is not None and gusts.enabled
    overrides = {} if overrides is None else dict(overrides)
    bad = sorted(set(overrides) - set(_OVERRIDABLE))
    if bad:
        raise ValueError(f"unknown override {bad[0]!r}; allowed: {', '.join(_OVERRIDABLE)}")
    needed = ("density", "wind", "gust") if gust_on else ("density", "wind")
    missing = [s for s in needed if s not in rngs]
    if missing:
        raise ValueError(f"missing random stream(s) {missing}; needed: {list(needed)}")
    n = len(rngs["density"])
    if n < 1 or any(len(rngs[s]) != n for s in needed):
        raise ValueError("each stream needs one generator per case (and at least one case)")

    h = _grid_heights(grid)
    ng = h.size
    h_site = np.broadcast_to(np.asarray(site_elevation_m, dtype=float), (n,)).astype(float)
    ln_rho_nom, ln_p_nom, T_nom, u_nom, v_nom = _nominal(base, n, grid)
    s_rho = _per_case("s_rho", density.s_rho, overrides, n)
    sigma_F = _per_case("sigma_F", density.sigma_F, overrides, n)
    F_anchor = _per_case("F_anchor", density.F_anchor, overrides, n)
    s_w = _per_case("s_w", wind.s_w, overrides, n)
    S_w = _per_case("S_w", wind.S_w, overrides, n)

    bases = [base] if isinstance(base, Atmosphere) else list(base)
    # the columns are written into the batch's packed table as they are made (held once)
    batch = ProfileBatch.allocate(float(h[0]), float(h[1] - h[0]) if ng > 1 else float(grid[2]),
                                  ng, n, w_up=gust_on,
                                  data_h_min=max(b.valid_range_m[0] for b in bases),
                                  data_h_max=min(b.valid_range_m[1] for b in bases))

    # density, temperature, pressure
    zd = _draws(rngs["density"], 2 + ng)
    xi, xi2 = zd[:, 0].copy(), zd[:, 1].copy()
    phi = math.exp(-(h[1] - h[0]) / density.L_rho_m) if ng > 1 else 0.0
    eta = _ar1(np.ascontiguousarray(zd[:, 2:].T), phi, top_down=True)
    del zd
    amp = s_rho[None, :] * sigma_rho(h)[:, None]
    delta = amp * eta
    del eta
    if density.amat_bias:
        delta = delta + amp * xi2[None, :]
    del amp
    ln_F = np.log(F_anchor) + sigma_F * xi
    np.add(ln_rho_nom + ln_F[None, :], delta, out=batch.ln_rho)
    if density.mode == "isobaric":
        np.add(ln_p_nom, ln_F[None, :], out=batch.ln_p)
        np.multiply(T_nom, np.exp(-delta), out=batch.T)
    else:
        np.add(ln_p_nom + ln_F[None, :], delta, out=batch.ln_p)
        batch.T[...] = T_nom
    del delta

    # winds
    zw = _draws(rngs["wind"], 1 + 2 * ng)
    u, v, psi = realize_winds(h, u_nom, v_nom, h_site, wind, zw, s_w, S_w)
    del zw
    batch.u_east[...] = u
    batch.v_north[...] = v
    del u, v
    if gust_on:
        assert gusts is not None and batch.w_up is not None
        zg = _draws(rngs["gust"], 3 * ng)
        gu, gv, w_up = realize_gusts(h, h_site, gusts.resolved(), zg)
        del zg
        batch.u_east += gu
        batch.v_north += gv
        batch.w_up[...] = w_up
        del gu, gv, w_up

    scalars: dict[str, Array] = {
        "atm_F": np.exp(ln_F), "atm_xi_F": xi, "atm_F_anchor": F_anchor, "atm_s_rho": s_rho,
        "atm_psi_rad": psi, "atm_s_w": s_w, "atm_S_w": S_w,
    }
    if density.amat_bias:
        scalars["atm_xi_bias"] = xi2
    src = base.describe() if isinstance(base, Atmosphere) else "per-case base atmospheres"
    meta = {
        "source": src + " + dispersion (docs/models.md#atmosphere-dispersion)",
        "density": to_mapping(density), "wind": to_mapping(wind),
        "gusts": to_mapping(gusts) if gust_on else None,
        "site_elevation_m": h_site.copy(),
    }
    batch.meta.update(meta)
    return batch, scalars


def realize_cases(base: Atmosphere | Sequence[Atmosphere], root_seed: int, case_ids: ArrayLike,
                  **options: object) -> tuple[ProfileBatch, dict[str, Array]]:
    """:func:`realize_batch` with the generators of :func:`case_generators`
    (docs/architecture.md#seeding).

    ``options`` are realize_batch's keyword arguments. The batch meta records the root seed,
    case ids and stream indices, which reproduce every draw.
    """
    gusts = options.get("gusts")
    streams = ATM_STREAMS if isinstance(gusts, GustModel) and gusts.enabled \
        else ("density", "wind")
    ids = np.atleast_1d(np.asarray(case_ids, dtype=np.int64))
    batch, scalars = realize_batch(base, case_generators(root_seed, ids, streams),
                                   **options)  # type: ignore[arg-type]
    batch.meta.update({"root_seed": int(root_seed), "case_ids": ids.copy(),
                       "stream_index": {s: STREAM_INDEX[s] for s in streams}})
    return batch, scalars


# --------------------------------------------------------------------------------------
# Single-case view
# --------------------------------------------------------------------------------------

class DispersedAtmosphere(Atmosphere):
    """One frozen realization as an :class:`Atmosphere` (docs/models.md#tabulated-profiles): a batch
    of one built by :func:`realize_batch`, so it equals column ``case_id`` of any batch with the
    same seeds.

    ``seed``: the campaign root seed (generators from :func:`case_generators` for ``case_id``),
    or a mapping ``{"density": gen, "wind": gen[, "gust": gen]}`` of this case's generators.
    Realized scalars are in :attr:`scalars`; the column in :attr:`batch`.
    """

    name = "dispersed"

    def __init__(self, base: Atmosphere, density: DensityDispersion | None = None,
                 wind: WindDispersion | None = None, gusts: GustModel | None = None,
                 seed: int | Mapping[str, np.random.Generator] = 0,
                 site_elevation_m: float = 0.0, case_id: int = 0,
                 overrides: Mapping[str, float] | None = None,
                 grid: tuple[float, float, float] = DEFAULT_GRID_M):
        if isinstance(seed, Mapping):
            self.batch, sc = realize_batch(
                base, {k: [g] for k, g in seed.items()}, density=density, wind=wind,
                gusts=gusts, site_elevation_m=site_elevation_m, overrides=overrides, grid=grid)
        else:
            self.batch, sc = realize_cases(
                base, int(seed), [case_id], density=density, wind=wind, gusts=gusts,
                site_elevation_m=site_elevation_m, overrides=overrides, grid=grid)
        self.scalars: dict[str, float] = {k: float(v[0]) for k, v in sc.items()}
        self.base = base
        self.datum = base.datum
        self.source = f"{base.describe()} dispersed (case {case_id})"

    def _sample(self, h_m: ArrayLike) -> tuple[tuple[int, ...], dict[str, Array]]:
        h = np.asarray(h_m, dtype=float)
        return h.shape, self.batch.sample(h.ravel())

    def state(self, h_m: ArrayLike) -> AtmState:
        shape, s = self._sample(h_m)
        rho, T, p = (s[k].reshape(shape) for k in ("rho", "T", "p"))
        with np.errstate(divide="ignore", invalid="ignore"):
            R = p / (rho * T)
        return AtmState(rho=rho, T=T, p=p, a=s["a"].reshape(shape),
                        gamma=gamma_co2_mix(T), R=R)

    def wind(self, h_m: ArrayLike) -> tuple[Array, Array]:
        """Dispersed horizontal wind (east, north) [m s^-1], taper and gusts included."""
        shape, s = self._sample(h_m)
        return s["u_east"].reshape(shape), s["v_north"].reshape(shape)

    @property
    def valid_range_m(self) -> tuple[float, float]:
        """The base atmosphere's data range (the dispersion does not add data)."""
        return self.base.valid_range_m

    def wind_up(self, h_m: ArrayLike) -> Array:
        """Vertical gust component [m s^-1] (zero without gusts)."""
        shape, s = self._sample(h_m)
        return s["w_up"].reshape(shape)


__all__ = [
    "DensityDispersion", "WindDispersion", "GustModel", "DispersedAtmosphere", "sigma_rho",
    "realize_batch", "realize_cases", "case_generators", "stream_index", "STREAM_INDEX",
    "ATM_STREAMS",
]
