"""Atmosphere protocol, tabulated profiles, mean-wind profiles and per-case profile batches.

Every altitude here is **height above the MOLA areoid** [m]
(``docs/atmosphere-files.md#altitude-datums``; docs/architecture.md#state-and-batches). Every
function takes and returns numpy arrays.

* :class:`Atmosphere` - the protocol: ``state(h)`` plus thin views ``density``, ``temperature``,
  ``pressure``, ``sound_speed`` and ``wind`` (east, north).
* :class:`TabulatedAtmosphere` - a profile given at heights: ln ρ, ln p and T interpolated
  linearly; isothermal-hydrostatic extension below the table, exponential with the top-5 km
  scale height above it (docs/models.md#tabulated-profiles).
* :class:`WindProfile` - piecewise-linear mean wind, constant outside its nodes
  (docs/models.md#nominal-atmosphere).
* :class:`ProfileBatch` - what the trajectory code reads: one profile **per case** on a
  common uniform altitude grid, sampled per lane with O(1) indexing. A single atmosphere is a
  batch whose cases share one column.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import InitVar, dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..constants import G_AREOID_COLUMN, R_GAS_MARS, gamma_co2_mix
from .brackets import BracketCache

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Radius used by the column-gravity law of the atmosphere model [m]
#: (docs/models.md#nominal-atmosphere).
_COLUMN_RADIUS_M = 3396.0e3


def column_gravity(h_m: ArrayLike) -> Array:
    """Column gravity g(h) = 3.71 (3396 km / (3396 km + h))^2 [m s^-2]
    (docs/models.md#nominal-atmosphere)."""
    h = np.asarray(h_m, dtype=float)
    return G_AREOID_COLUMN * (_COLUMN_RADIUS_M / (_COLUMN_RADIUS_M + h)) ** 2


@dataclass(frozen=True)
class AtmState:
    """Thermodynamic state arrays: density ρ [kg m^-3], temperature T [K], pressure p [Pa],
    speed of sound a [m s^-1], specific-heat ratio γ [-] and gas constant R [J kg^-1 K^-1]."""

    rho: Array
    T: Array
    p: Array
    a: Array
    gamma: Array
    R: Array


class Atmosphere:
    """Protocol of every edlmc atmosphere (vectorised over altitudes above the areoid)."""

    name: str = "atmosphere"
    datum: str = "areoid"
    source: str = ""

    def state(self, h_m: ArrayLike) -> AtmState:  # pragma: no cover - interface
        raise NotImplementedError

    def wind(self, h_m: ArrayLike) -> tuple[Array, Array]:
        """Mean horizontal wind (east, north) [m s^-1]; zero unless the model has one."""
        h = np.asarray(h_m, dtype=float)
        return np.zeros_like(h), np.zeros_like(h)

    def density(self, h_m: ArrayLike) -> Array:
        """Density [kg m^-3] at areoid altitude ``h_m``."""
        return self.state(h_m).rho

    def temperature(self, h_m: ArrayLike) -> Array:
        """Temperature [K]."""
        return self.state(h_m).T

    def pressure(self, h_m: ArrayLike) -> Array:
        """Pressure [Pa]."""
        return self.state(h_m).p

    def sound_speed(self, h_m: ArrayLike) -> Array:
        """Speed of sound a = sqrt(γ p / ρ) [m s^-1]."""
        return self.state(h_m).a

    def describe(self) -> str:
        """One-line description (CLI listing)."""
        return self.source or self.name

    @property
    def valid_range_m(self) -> tuple[float, float]:
        """Heights [m] the model has data for (lowest, highest); outside them it extrapolates.
        Analytic models are valid at every height: (−inf, inf)."""
        return (-math.inf, math.inf)


class WindProfile:
    """Mean wind, piecewise linear in areoid altitude, constant outside the nodes.

    Parameters: node heights ``h_m`` (strictly increasing) [m], east component ``u`` and north
    component ``v`` [m s^-1].
    """

    def __init__(self, h_m: ArrayLike, u: ArrayLike, v: ArrayLike):
        self.h = np.asarray(h_m, dtype=float)
        self.u = np.asarray(u, dtype=float)
        self.v = np.asarray(v, dtype=float)
        if self.h.ndim != 1 or self.h.size < 1 or self.u.shape != self.h.shape \
                or self.v.shape != self.h.shape:
            raise ValueError("wind profile arrays must be 1-D and of equal length")
        if self.h.size > 1 and np.any(np.diff(self.h) <= 0):
            raise ValueError("wind profile heights must be strictly increasing")

    def __call__(self, h_m: ArrayLike) -> tuple[Array, Array]:
        h = np.asarray(h_m, dtype=float)
        return np.interp(h, self.h, self.u), np.interp(h, self.h, self.v)

    @staticmethod
    def calm() -> WindProfile:
        return WindProfile([0.0], [0.0], [0.0])


class TabulatedAtmosphere(Atmosphere):
    """Atmosphere from a table of (h, ρ, T[, p]) above the areoid
    (docs/models.md#tabulated-profiles).

    ln ρ, ln p and T are linear in h between rows. Below the first row: isothermal and
    hydrostatic with the column gravity. Above the last row: exponential with the scale
    height of the top 5 km, T constant; ρ = 0 above ``h_cut_m`` if given. A missing ``p`` is
    computed as ρ R_eff T with R_eff = 189.0 J/kg/K (GRAM's effective value,
    docs/models.md#gas-properties).

    Validation: heights strictly increasing, ρ, T, p finite and > 0, and
    |p/(ρ R_eff T) - 1| < 3 % where ``check_gas_law`` is set.
    """

    # Provenance. The file loaders (edlmc.atmospheres.loaders.make_atmosphere) set it per
    # instance and subclasses such as MarsNominal per class; a table built in code is on areoid
    # heights and states nothing else.
    file_datum: str = "areoid"
    has_perturbations: bool = False
    metadata: Mapping[str, Any] = MappingProxyType({})
    site: tuple[float | None, float | None] | str | None = None  # (lat, lon) [deg] or a name
    Ls: float | None = None
    local_time: float | None = None
    dust: float | None = None

    def __init__(self, h_m: ArrayLike, rho: ArrayLike, T: ArrayLike, p: ArrayLike | None = None,
                 wind: WindProfile | None = None, name: str = "table", source: str = "",
                 h_cut_m: float | None = None, check_gas_law: bool = True,
                 gas_constant: float = R_GAS_MARS):
        h = np.asarray(h_m, dtype=float)
        rho = np.asarray(rho, dtype=float)
        T = np.asarray(T, dtype=float)
        if h.ndim != 1 or h.size < 2:
            raise ValueError("an atmosphere table needs at least two rows")
        if rho.shape != h.shape or T.shape != h.shape:
            raise ValueError("altitude, density and temperature columns differ in length")
        for label, arr in (("altitude", h), ("density", rho), ("temperature", T)):
            if not np.all(np.isfinite(arr)):
                i = int(np.flatnonzero(~np.isfinite(arr))[0])
                raise ValueError(f"{label} is not finite in row {i + 1}")
        d = np.diff(h)
        if np.any(d <= 0):
            i = int(np.flatnonzero(d <= 0)[0])
            what = "duplicate" if d[i] == 0 else "decreasing"
            raise ValueError(f"altitudes must be strictly increasing: {what} altitude at row "
                             f"{i + 2} ({h[i + 1]} m after {h[i]} m)")
        if np.any(rho <= 0) or np.any(T <= 0):
            i = int(np.flatnonzero((rho <= 0) | (T <= 0))[0])
            raise ValueError(f"density and temperature must be positive (row {i + 1})")
        p_arr: Array
        if p is None:
            p_arr = rho * gas_constant * T
        else:
            p_arr = np.asarray(p, dtype=float)
            if p_arr.shape != h.shape or not np.all(np.isfinite(p_arr)) or np.any(p_arr <= 0):
                raise ValueError("pressure must be finite and positive in every row")
            if check_gas_law:
                err = np.abs(p_arr / (rho * gas_constant * T) - 1.0)
                if np.any(err > 0.03):
                    i = int(np.argmax(err))
                    raise ValueError(f"p/(rho R T) differs from 1 by {err[i]:.1%} at row {i + 1}"
                                     " (units of p, rho or T?)")
        self.h = h
        self.ln_rho = np.log(rho)
        self.ln_p = np.log(p_arr)
        self.T = T
        self.wind_profile = wind if wind is not None else WindProfile.calm()
        self.name = name
        self.source = source
        self.h_cut_m = h_cut_m
        top = h >= h[-1] - 5000.0
        if np.count_nonzero(top) < 2:
            top = np.zeros_like(h, dtype=bool)
            top[-2:] = True
        self._top_slope_rho = np.polyfit(h[top], self.ln_rho[top], 1)[0]
        self._top_slope_p = np.polyfit(h[top], self.ln_p[top], 1)[0]
        self._R_bottom = p_arr[0] / (rho[0] * T[0])

    def state(self, h_m: ArrayLike) -> AtmState:
        h = np.asarray(h_m, dtype=float)
        ln_rho = np.interp(h, self.h, self.ln_rho)
        ln_p = np.interp(h, self.h, self.ln_p)
        T = np.interp(h, self.h, self.T)
        below = h < self.h[0]
        if np.any(below):
            # isothermal hydrostatic: d ln p/dh = -g/(R T0), integrated exactly for g(h)
            g0 = column_gravity(0.0)
            rr = _COLUMN_RADIUS_M
            # ∫ g dh from h0 to h for g = g0 (rr/(rr+h))^2  ->  g0 rr^2 (1/(rr+h0) - 1/(rr+h))
            hb = h[below]
            work = g0 * rr * rr * (1.0 / (rr + self.h[0]) - 1.0 / (rr + hb))
            dln = -work / (self._R_bottom * self.T[0])
            ln_p = np.where(below, 0.0, ln_p)
            ln_rho = np.where(below, 0.0, ln_rho)
            ln_p[below] = self.ln_p[0] + dln
            ln_rho[below] = self.ln_rho[0] + dln
        above = h > self.h[-1]
        if np.any(above):
            dh = h - self.h[-1]
            ln_rho = np.where(above, self.ln_rho[-1] + self._top_slope_rho * dh, ln_rho)
            ln_p = np.where(above, self.ln_p[-1] + self._top_slope_p * dh, ln_p)
        rho = np.exp(ln_rho)
        p = np.exp(ln_p)
        if self.h_cut_m is not None:
            rho = np.where(h > self.h_cut_m, 0.0, rho)
            p = np.where(h > self.h_cut_m, 0.0, p)
        with np.errstate(divide="ignore", invalid="ignore"):
            gamma = gamma_co2_mix(T)
            R = np.where(rho > 0, p / (rho * T), self._R_bottom)
            a = np.sqrt(gamma * R * T)
        return AtmState(rho=rho, T=T, p=p, a=a, gamma=gamma, R=R)

    def wind(self, h_m: ArrayLike) -> tuple[Array, Array]:
        return self.wind_profile(h_m)

    @property
    def valid_range_m(self) -> tuple[float, float]:
        """First and last row heights [m]: below and above them the state is extrapolated
        (isothermal-hydrostatic below, top-5 km scale height with T held above)."""
        return float(self.h[0]), float(self.h[-1])


# --------------------------------------------------------------------------------------
# Per-case profile batches (the trajectory fast path)
# --------------------------------------------------------------------------------------

#: Default grid of profile batches: -10 km to 200 km every 250 m
#: (docs/models.md#atmosphere-dispersion, Δh = 0.25 km).
DEFAULT_GRID_M = (-10.0e3, 200.0e3, 250.0)


@dataclass
class ProfileBatch:
    """Per-case atmosphere columns on a uniform altitude grid (areoid heights).

    Fields have shape ``(n_grid, n_cases)`` (or ``(n_grid, 1)`` for a shared column): natural
    logs of density and pressure, temperature, and the horizontal wind (east, north, and an
    optional vertical ``w_up``) already including any dispersion, surface-layer taper and
    gusts. :meth:`sample` interpolates linearly in h per lane; outside the grid the end values
    extend with the end slopes of ln ρ and ln p (T and wind held constant).

    ``data_h_min`` / ``data_h_max``: the heights the source atmosphere has data for (a
    profile file's first and last rows; ±inf for analytic models). Between them and the grid
    ends the columns hold the source's own extension (:class:`TabulatedAtmosphere`: isothermal
    hydrostatic below, top-5 km scale height with T held above). The trajectory is **not**
    refused there: :attr:`valid_h_min` / :attr:`valid_h_max` bound the ``atmosphere_grid``
    model-validity flag (:mod:`edlmc.phases.guards`), so a case that flies above a profile
    stopping at 40 km is flown on the extension and says so.

    Every body of a case reads the same column, so separated bodies fly through the same air
    (docs/models.md#atmosphere-dispersion).
    """

    h0: float
    dh: float
    ln_rho: Array
    ln_p: Array
    T: Array
    u_east: Array
    v_north: Array
    w_up: Array | None = None
    meta: dict = field(default_factory=dict)
    data_h_min: float = -math.inf
    data_h_max: float = math.inf
    #: the packed (F, n_grid * n_cases) table whose rows the fields already are (only
    #: :meth:`allocate` passes it; :func:`dataclasses.replace` builds a new table)
    table: InitVar[Array | None] = None

    def __post_init__(self, table: Array | None) -> None:
        # One packed, field-major table for :meth:`sample`: a gather per bracket end serves
        # every field and yields contiguous (F, m) rows. Fields that are one column (shape
        # (n_grid, 1) or broadcast with stride 0) pack as a shared (F, n_grid) table; per-case
        # fields as (F, n_grid * n_cases), column i * n_cases + case, and the fields become
        # views of its rows, so the columns are held once (a chunk's largest array). No
        # ``w_up``: no row (``sample`` returns zeros).
        cols = [self.ln_rho, self.ln_p, self.T, self.u_east, self.v_north]
        if self.w_up is not None:
            cols.append(self.w_up)
        ng, nc = self.ln_rho.shape
        if table is None:
            if all(x.shape[1] == 1 or x.strides[1] == 0 for x in cols):
                self._packed = np.stack([np.asarray(x[:, 0], dtype=float) for x in cols])
                self._shared = True
                return
            table = np.empty((len(cols), ng * nc))
            for row, x in zip(table, cols, strict=True):
                row.reshape(ng, nc)[...] = x
        # one case: the per-case layout (F, n_grid) is the shared one
        self._packed, self._shared = table, nc == 1
        self._brackets = BracketCache(table, nc)
        views = [row.reshape(ng, nc) for row in table]
        self.ln_rho, self.ln_p, self.T, self.u_east, self.v_north = views[:5]
        if self.w_up is not None:
            self.w_up = views[5]

    @classmethod
    def allocate(cls, h0: float, dh: float, n_grid: int, n_cases: int, *, w_up: bool,
                 **kwargs: Any) -> ProfileBatch:
        """A per-case batch of zeros whose fields are the packed table's rows, for a builder
        to fill in place (``np.add(..., out=batch.ln_rho)``): the columns are never held
        twice. ``kwargs``: ``meta``, ``data_h_min``, ``data_h_max``."""
        table = np.zeros((6 if w_up else 5, n_grid * n_cases))
        ln_rho, ln_p, T, u_east, v_north, *gust = (row.reshape(n_grid, n_cases) for row in table)
        return cls(h0, dh, ln_rho, ln_p, T, u_east, v_north, gust[0] if w_up else None,
                   **kwargs, table=table)

    @property
    def n_grid(self) -> int:
        return self.ln_rho.shape[0]

    @property
    def h_top(self) -> float:
        """Highest grid height [m]."""
        return self.h0 + self.dh * (self.n_grid - 1)

    @property
    def valid_h_min(self) -> float:
        """Lowest height [m] with data: the grid's bottom or the source's, the higher."""
        return max(self.h0, self.data_h_min)

    @property
    def valid_h_max(self) -> float:
        """Highest height [m] with data: the grid's top or the source's, the lower."""
        return min(self.h_top, self.data_h_max)

    @property
    def n_cases(self) -> int:
        return self.ln_rho.shape[1]

    @property
    def heights(self) -> Array:
        return self.h0 + self.dh * np.arange(self.n_grid, dtype=np.float64)

    @classmethod
    def from_atmosphere(cls, atm: Atmosphere, n_cases: int = 1,
                        grid: tuple[float, float, float] = DEFAULT_GRID_M) -> ProfileBatch:
        """Sample ``atm`` on the grid; the column is shared by ``n_cases`` cases (broadcast)."""
        lo, hi, step = grid
        h = np.arange(lo, hi + 0.5 * step, step)
        st = atm.state(h)
        u, v = atm.wind(h)
        rho = np.maximum(st.rho, 1e-300)
        p = np.maximum(st.p, 1e-300)

        def col(x: Array) -> Array:
            return np.broadcast_to(np.asarray(x, dtype=float)[:, None], (h.size, n_cases))

        d_lo, d_hi = atm.valid_range_m
        return cls(h0=lo, dh=step, ln_rho=col(np.log(rho)), ln_p=col(np.log(p)), T=col(st.T),
                   u_east=col(u), v_north=col(v), meta={"source": atm.describe()},
                   data_h_min=d_lo, data_h_max=d_hi)

    def take(self, cases: ArrayLike) -> ProfileBatch:
        """Sub-batch of the given case indices (shared columns stay shared)."""
        idx = np.asarray(cases, dtype=int)

        def sel(x: Array) -> Array:
            return x if x.shape[1] == 1 else x[:, idx]

        if self.n_cases == 1:
            return self
        w_up = None if self.w_up is None else sel(self.w_up)
        return ProfileBatch(self.h0, self.dh, sel(self.ln_rho), sel(self.ln_p), sel(self.T),
                            sel(self.u_east), sel(self.v_north), w_up, dict(self.meta),
                            self.data_h_min, self.data_h_max)

    def _index(self, h: Array) -> tuple[IntArray, Array]:
        x = (h - self.h0) / self.dh
        i = np.minimum(np.maximum(np.floor(x).astype(np.int64), 0), self.n_grid - 2)
        return i, x - i

    def _lane_cols(self, lanes: ArrayLike | None, n: int) -> IntArray | None:
        if self.n_cases == 1:
            return None
        if lanes is None:
            if n != self.n_cases:
                raise ValueError("lanes must be given when sampling a subset of cases")
            return np.arange(n, dtype=np.int64)
        return np.asarray(lanes, dtype=np.int64)

    def sample(self, h_m: ArrayLike, lanes: ArrayLike | None = None) -> dict[str, Array]:
        """Atmosphere at altitudes ``h_m`` (one per lane) for case columns ``lanes``.

        Returns a dict with ``rho``, ``T``, ``p``, ``a``, ``u_east``, ``v_north``, ``w_up``.
        """
        h = np.asarray(h_m, dtype=float)
        shape = h.shape
        h = h.reshape(-1)
        i, w = self._index(h)
        c = self._lane_cols(lanes, h.size)
        if c is not None and c.ndim != 1:
            c = c.reshape(-1)
        if self._shared:  # one small table: gathered at each call
            lo = np.take(self._packed, i, axis=1)
            slope = np.take(self._packed, i + 1, axis=1) - lo
        else:  # the chunk's table: each lane's brackets kept while it stays between them
            assert c is not None  # per-case columns mean n_cases > 1, so lanes were resolved
            lo, slope = self._brackets.values(i * self.n_cases + c, c)
        # lo + w (hi - lo); packed fields 0-1 (ln rho, ln p) extend with the end slopes
        # outside the grid, fields 2-5 (T, winds) hold their end values (w clamped to [0, 1])
        vals = np.empty_like(lo)
        np.multiply(slope[:2], w, out=vals[:2])
        np.multiply(slope[2:], np.minimum(np.maximum(w, 0.0), 1.0), out=vals[2:])
        vals += lo
        ln_rho, ln_p, T, u, v = vals[:5]
        wz = vals[5] if vals.shape[0] == 6 else np.zeros_like(T)
        rho = np.exp(ln_rho)
        p = np.exp(ln_p)
        a = np.sqrt(gamma_co2_mix(T) * p / rho)
        out = {"rho": rho, "T": T, "p": p, "a": a, "u_east": u, "v_north": v, "w_up": wz}
        return out if len(shape) == 1 else {k: x.reshape(shape) for k, x in out.items()}


__all__ = [
    "AtmState", "Atmosphere", "TabulatedAtmosphere", "WindProfile", "ProfileBatch",
    "column_gravity", "DEFAULT_GRID_M",
]
