"""3-DOF translational dynamics in the rotating planet-fixed frame, shared by every phase.

State of one body (the blocks :data:`BODY_STATE`, rows 0-6 of ``y`` in every chain):
planet-fixed position x, y, z [m] (``r``), planet-relative velocity vx, vy, vz [m/s] (``v``),
and the integrated stagnation heat load [J m^-2] (``heat_load``, zero-rate after the chute
phases).

Equations (docs/architecture.md#state-and-batches, docs/models.md#planet-and-gravity):
r' = v;  v' = g(r) (point mass + J2) - 2 ω×v - ω×(ω×r) + F_aero/m.
Aerodynamic forces use the air-relative velocity v - w, where the wind w (east, north, up) comes
from the case's frozen atmosphere column (:class:`edlmc.atmospheres.ProfileBatch`). Altitudes:
areoid altitude h = |r| - R_areoid; AGL = h - site elevation (spherical planet, flat terrain at
the site elevation).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from .. import planet
from ..atmospheres.base import ProfileBatch
from ..constants import OMEGA_MARS, R_AREOID
from ..integrate import IntArray
from ..integrate.stepper import is_frozen
from ..state import StateBlock, StateLayout
from ..vehicles.derived import MassBudget

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

S = TypeVar("S", bound="DataclassInstance")

Array = NDArray[np.float64]

#: The primary body's state blocks (docs/architecture.md#phases): every phase declares them
#: first, so they are the first rows of every chain's layout (checked by
#: :func:`edlmc.simulation.make_executive`).
BODY_STATE = (
    StateBlock("r", 3, "m", "planet-fixed position of the primary body"),
    StateBlock("v", 3, "m/s", "planet-relative velocity of the primary body"),
    StateBlock("heat_load", 1, "J m-2", "integrated stagnation-point heat load"),
)
#: Their rows, as in any chain's layout: the functions here take the state of one body (those
#: rows first, as the chain's ``y`` or a prefix of it) and read it through this layout.
BODY = StateLayout(BODY_STATE)


class StateMemo:
    """One-entry memo of a quantity computed at the states ``(t, y)`` of ``lanes``.

    At a step end the integrator evaluates every event function, the observables and the next
    step's first stage at the same state arrays; a phase routes them through one memo so the
    physics there is computed once. A hit needs the very same array objects (the memo keeps
    them alive, so their identities cannot be reused) and unchanged contents (copies are
    compared, so an array modified in place is recomputed; a read-only array that owns its
    data, as the integrator passes them (:func:`edlmc.integrate.stepper.freeze`), cannot
    change and is neither copied nor compared). ``t=None``: the quantity does not depend on
    time.
    """

    __slots__ = ("_entry",)

    def __init__(self) -> None:
        self._entry: tuple | None = None

    def get(self, t: Array | None, y: Array, lanes: IntArray, compute: Callable[[], Any]) -> Any:
        e = self._entry
        if e is not None and e[0] is y and e[1] is t and e[2] is lanes:
            if e[3] is None:  # held read-only: unchanged while it stays so
                if is_frozen(y) and (t is None or is_frozen(t)):
                    return e[5]
            elif np.array_equal(e[3], y) and (t is None or np.array_equal(e[4], t)):
                return e[5]
        value = compute()
        if is_frozen(y) and (t is None or is_frozen(t)):
            self._entry = (y, t, lanes, None, None, value)
        else:
            self._entry = (y, t, lanes, y.copy(), None if t is None else t.copy(), value)
        return value


def frozen_params(params: Mapping[str, Any]) -> Mapping[str, Array]:
    """Read-only copy of per-case parameter arrays (a mapping proxy over non-writeable float
    arrays): a phase that tried to write one would raise."""
    out: dict[str, Array] = {}
    for k, v in params.items():
        a = np.array(v, dtype=float)
        a.setflags(write=False)
        out[k] = a
    return MappingProxyType(out)


_Kept = TypeVar("_Kept", bound=np.ndarray)


@dataclass
class CaseContext:
    """Per-case data shared by the phases of one batch (arrays of shape ``(n,)``).

    ``params`` holds the per-case parameters under their vehicle keys
    (:mod:`edlmc.vehicles.params`, TOML units), **read-only** for the phases (frozen at
    construction); ``masses`` the per-case mass budget derived from them
    (:mod:`edlmc.vehicles.derived`); ``mass_kg`` is the current mass of the primary body,
    changed by phase transitions; ``event_t`` holds the times of events that later phases refer
    to (NaN until they happen); ``metrics`` holds metrics that phases compute at transitions
    (e.g. the parachute opening load). Values a phase computes at a transition for later use
    live in typed per-phase state (:meth:`state_of`), never in ``params``.
    """

    atmosphere: ProfileBatch
    site_elevation_m: Array
    mass_kg: Array
    params: Mapping[str, Array] = field(default_factory=dict)
    masses: MassBudget | None = None
    event_t: dict[str, Array] = field(default_factory=dict)
    metrics: dict[str, Array] = field(default_factory=dict)
    #: memo of :func:`air_data` (events and observables at a step end share one evaluation)
    air_memo: StateMemo = field(default_factory=StateMemo, repr=False, compare=False)
    #: the last values per name of :meth:`p` (and of :meth:`site_elevation`,
    #: :meth:`pair_lanes`), with the lanes array they were made for
    _p_kept: dict[str, tuple[IntArray, Any]] = field(default_factory=dict, init=False,
                                                    repr=False, compare=False)
    _states: dict[type, Any] = field(default_factory=dict, init=False, repr=False,
                                     compare=False)

    def __post_init__(self) -> None:
        self.params = frozen_params(self.params)

    @property
    def n(self) -> int:
        return int(self.mass_kg.shape[0])

    def p(self, name: str, lanes: IntArray) -> Array:
        """Per-case parameter ``name`` (a dotted vehicle key) for the active ``lanes``,
        read-only. The values of the last read-only ``lanes`` array (the integrator's, see
        :func:`edlmc.integrate.stepper.freeze`) are kept per name: the stages of a step and
        the steps until the lanes change read the same ones, and the gathers were ~3 % of a
        chunk."""
        return self._kept(name, lanes, lambda: self.params[name][lanes])

    def site_elevation(self, lanes: IntArray) -> Array:
        """The site's MOLA elevation [m] of the active ``lanes``, read-only, kept as
        :meth:`p` keeps its values."""
        return self._kept(" site_elevation_m", lanes, lambda: self.site_elevation_m[lanes])

    def pair_lanes(self, lanes: IntArray) -> IntArray:
        """``lanes`` twice (the columns of two bodies flown on the same lanes), read-only,
        kept as :meth:`p` keeps its values."""
        return self._kept(" pair_lanes", lanes, lambda: np.concatenate((lanes, lanes)))

    def _kept(self, key: str, lanes: IntArray, make: Callable[[], _Kept]) -> _Kept:
        """``make()`` read-only, kept under ``key`` for the read-only ``lanes`` it was made
        for (the keys of values other than parameters start with a space: no dotted
        parameter name does)."""
        kept = self._p_kept.get(key)
        if kept is not None and kept[0] is lanes and is_frozen(lanes):
            return kept[1]
        values = make()
        values.flags.writeable = False
        if is_frozen(lanes):
            self._p_kept[key] = (lanes, values)
        return values

    @property
    def budget(self) -> MassBudget:
        """The per-case mass budget (``masses``; built by
        :func:`edlmc.simulation.make_context`)."""
        if self.masses is None:
            raise ValueError("this CaseContext has no mass budget; build it with "
                             "edlmc.simulation.make_context")
        return self.masses

    def state_of(self, cls: type[S]) -> S:
        """The transition state ``cls`` of this batch: a dataclass whose fields are arrays
        over the cases, NaN until a phase transition writes its lanes; made on first use."""
        st = self._states.get(cls)
        if st is None:
            st = cls(**{f.name: np.full(self.n, np.nan) for f in fields(cls)})
            self._states[cls] = st
        return st


@dataclass
class AirData:
    """Air-relative quantities at the lanes' states (all arrays ``(m,)`` or ``(3, m)``)."""

    alt_m: Array
    alt_agl_m: Array
    rho: Array
    a: Array
    T: Array
    v_air: Array
    speed_air: Array
    mach: Array
    q: Array
    up: Array


_AIR_FIELDS = tuple(f.name for f in fields(AirData))


def local_up_east_north(r: Array) -> tuple[Array, Array, Array, Array]:
    """Unit up, east, north vectors and radius at planet-fixed positions ``r`` (3, m)."""
    xy2 = r[0] * r[0] + r[1] * r[1]
    rn = np.sqrt(xy2 + r[2] * r[2])  # the sum as x² + y² + z² is evaluated, left to right
    up = r / rn
    rho_xy = np.sqrt(xy2)
    rho_xy = np.where(rho_xy > 0.0, rho_xy, 1.0)
    ex = -r[1] / rho_xy
    ey = r[0] / rho_xy
    east = np.empty(r.shape)
    east[0] = ex
    east[1] = ey
    east[2] = 0.0
    # north = up x east (east has no z component)
    north = np.empty(r.shape)
    north[0] = -up[2] * ey
    north[1] = up[2] * ex
    north[2] = up[0] * ey - up[1] * ex
    return up, east, north, rn


def air_data(y: Array, ctx: CaseContext, lanes: IntArray) -> AirData:
    """Atmosphere and air-relative flow at the states ``y`` of the active lanes (memoised per
    state array in ``ctx.air_memo``; callers must not modify the result in place)."""
    return ctx.air_memo.get(None, y, lanes,
                            lambda: air_data_at(y[BODY.r], y[BODY.v], ctx, lanes))


def air_data_at(r: Array, v: Array, ctx: CaseContext, lanes: IntArray,
                frame: tuple[Array, Array, Array, Array] | None = None) -> AirData:
    """Air data of a body at planet-fixed position ``r`` and velocity ``v`` (3, m), not
    memoised; ``frame``: its :func:`local_up_east_north` when the caller has it already."""
    up, east, north, rn = local_up_east_north(r) if frame is None else frame
    alt = rn - R_AREOID
    atm = ctx.atmosphere.sample(alt, lanes)
    wind = atm["u_east"] * east + atm["v_north"] * north + atm["w_up"] * up
    v_air = v - wind
    speed = np.sqrt(v_air[0] ** 2 + v_air[1] ** 2 + v_air[2] ** 2)
    return AirData(alt_m=alt, alt_agl_m=alt - ctx.site_elevation(lanes), rho=atm["rho"],
                   a=atm["a"], T=atm["T"], v_air=v_air, speed_air=speed,
                   mach=speed / atm["a"], q=0.5 * atm["rho"] * speed * speed, up=up)


def air_data_pair(r_a: Array, v_a: Array, r_b: Array, v_b: Array, ctx: CaseContext,
                  lanes: IntArray) -> tuple[tuple[Array, Array, Array, Array],
                                            tuple[AirData, AirData],
                                            tuple[Array, Array], tuple[Array, Array]]:
    """Two bodies flying the same lanes (helicopter and backshell) in one pass over 2m columns:
    body a's local frame, both bodies' air data, gravity and rotating-frame accelerations
    (each pair ``(a, b)``). Every column's arithmetic is its own, so the numbers are those of
    two separate passes, at half the per-call cost."""
    m = lanes.size
    r2 = np.concatenate((r_a, r_b), axis=1)
    v2 = np.concatenate((v_a, v_b), axis=1)
    frame2 = local_up_east_north(r2)
    ad2 = air_data_at(r2, v2, ctx, ctx.pair_lanes(lanes), frame2)
    ads = tuple(AirData(**{k: getattr(ad2, k)[..., part] for k in _AIR_FIELDS})
                for part in (slice(0, m), slice(m, None)))
    g2 = planet.gravity(r2)
    rot2 = planet.rotating_frame_acceleration(r2, v2, OMEGA_MARS)
    frame = tuple(x[..., :m] for x in frame2)
    return (frame, ads,  # type: ignore[return-value]
            (g2[:, :m], g2[:, m:]), (rot2[:, :m], rot2[:, m:]))


def drag_accel(ad: AirData, drag_area_m2: Array, mass_kg: Array) -> Array:
    """Drag acceleration -q·(C_D A)/m along the air-relative velocity [m s^-2] (3, m)."""
    safe = np.where(ad.speed_air > 0.0, ad.speed_air, 1.0)
    return -(ad.q * drag_area_m2 / mass_kg / safe) * ad.v_air


def lift_accel(ad: AirData, drag_area_m2: Array, lift_to_drag: Array, bank_rad: Array,
               mass_kg: Array) -> Array:
    """Lift acceleration of magnitude (L/D)·drag, perpendicular to the air-relative velocity.

    Bank 0 puts the lift in the vertical plane toward local up; positive bank rotates it about
    the velocity vector (right-handed). Blunt-body sign convention: the trim angle's L/D is
    passed in signed (docs/models.md#lift-and-trim).
    """
    safe = np.where(ad.speed_air > 0.0, ad.speed_air, 1.0)
    vhat = ad.v_air / safe
    up_perp = ad.up - np.sum(ad.up * vhat, axis=0) * vhat
    n_up = np.sqrt(np.sum(up_perp * up_perp, axis=0))
    up_perp = up_perp / np.where(n_up > 0.0, n_up, 1.0)
    # side = vhat x up_perp, written out (the same products and differences as np.cross)
    side = np.empty_like(vhat)
    side[0] = vhat[1] * up_perp[2] - vhat[2] * up_perp[1]
    side[1] = vhat[2] * up_perp[0] - vhat[0] * up_perp[2]
    side[2] = vhat[0] * up_perp[1] - vhat[1] * up_perp[0]
    direction = np.cos(bank_rad) * up_perp + np.sin(bank_rad) * side
    mag = lift_to_drag * ad.q * drag_area_m2 / mass_kg
    return mag * direction


def kinematics_rhs(y: Array, accel_nongrav: Array) -> Array:
    """Time derivative of the body state given the non-gravitational acceleration (3, m).

    Adds point-mass + J2 gravity and the Coriolis and centrifugal terms of the rotating frame.
    The heat-load row is left at zero (phases that heat add it).
    """
    r = y[BODY.r]
    v = y[BODY.v]
    dy = np.zeros_like(y)
    dy[BODY.r] = v
    dy[BODY.v] = planet.gravity(r) + planet.rotating_frame_acceleration(r, v, OMEGA_MARS) \
        + accel_nongrav
    return dy


def speed_planet_relative(y: Array) -> Array:
    """Planet-relative speed |v| [m/s] of body states ``y``."""
    v = y[BODY.v]
    return np.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2)


def event_record(t: Array, y: Array, ctx: CaseContext, lanes: IntArray) -> dict[str, Array]:
    """Event record fields (docs/architecture.md#events; names and units in
    :data:`edlmc.vocabulary.EVENT_FIELDS`) for states ``y`` of ``lanes`` at times ``t``: the
    recorder :func:`edlmc.simulation.make_executive` injects into the executive."""
    ad = air_data(y, ctx, lanes)
    lat, lon, _ = planet.latitude_longitude_radius(y[BODY.r])
    speed = speed_planet_relative(y)
    v_up = np.sum(y[BODY.v] * ad.up, axis=0)
    return {"t_s": t, "alt_mola_m": ad.alt_m, "alt_agl_m": ad.alt_agl_m,
            "speed_mps": speed, "mach": ad.mach, "q_pa": ad.q,
            "lat_deg": np.degrees(lat), "lon_deg": np.degrees(lon),
            "ground_speed_mps": np.sqrt(np.maximum(speed * speed - v_up * v_up, 0.0))}
