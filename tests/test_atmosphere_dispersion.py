"""Atmosphere dispersion and winds (docs/models.md#atmosphere-dispersion,
#winds; docs/architecture.md#seeding).

Statistical checks compare the realizations with the model's own stated distribution. Each
tolerance is four standard errors of the estimator (computed from the sample itself, cases being
independent) and, where docs/models.md states one, also that tolerance. The seeds are fixed, so
the tests are deterministic.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from edlmc.atmospheres.base import ProfileBatch, TabulatedAtmosphere, WindProfile
from edlmc.atmospheres.dispersion import (
    STREAM_INDEX,
    DensityDispersion,
    DispersedAtmosphere,
    case_generators,
    realize_batch,
    realize_cases,
    sigma_rho,
    stream_index,
)
from edlmc.atmospheres.winds import (
    GustModel,
    WindDispersion,
    sigma_wind,
    surface_layer_factor,
)
from edlmc.config import ConfigError, from_mapping

N_BIG = 4000  # the 4000-run statistics check
ROOT = 20240218

FIELDS = ("ln_rho", "ln_p", "T", "u_east", "v_north", "w_up")


def _base() -> TabulatedAtmosphere:
    """Exponential-density table (H = 11 km) with a non-isothermal T and a turning mean wind."""
    h = np.arange(-10.0e3, 200.001e3, 1.0e3)
    rho = 0.015 * np.exp(-h / 11.0e3)
    T = np.interp(h, [0.0, 100.0e3], [215.0, 150.0])
    wind = WindProfile([0.0, 10.0e3, 20.0e3, 60.0e3], [11.0, 30.0, 47.0, 20.0],
                       [3.0, -6.0, 4.0, 10.0])
    return TabulatedAtmosphere(h, rho, T, wind=wind, name="exp-test")


BASE = _base()
NOM = ProfileBatch.from_atmosphere(BASE)
H = NOM.heights


def idx(h_m: float) -> int:
    i = int(round((h_m - H[0]) / (H[1] - H[0])))
    assert H[i] == h_m
    return i


def log(msg: str) -> None:
    print(msg)  # visible with pytest -s; the measured numbers of the report


@pytest.fixture(scope="module")
def big():
    """4000 cases, default density (s_rho = 1, σ_F = 0) and wind dispersion, no gusts."""
    return realize_cases(BASE, ROOT, np.arange(N_BIG))


def _pooled_corr(x: np.ndarray, rows: np.ndarray, lag: int) -> tuple[float, float]:
    """Lag correlation of unit-variance columns x (n_grid, N), pooled over base rows; returns
    (estimate, standard error) with the SE from the spread of the per-case averages."""
    per_case = np.mean(x[rows] * x[rows + lag], axis=0)
    return float(per_case.mean()), float(per_case.std(ddof=1) / math.sqrt(x.shape[1]))


# ------------------------------------------------------------------------ density ----

def test_sigma_rho_law():
    got = sigma_rho(np.array([0.0, 5.0, 40.0, 100.0, 115.0, 130.0, 160.0]) * 1e3)
    want = [0.02, 0.02, 0.02 * math.e, 0.02 * math.exp(95 / 35), 0.375, 0.45, 0.45]
    np.testing.assert_allclose(got, want, rtol=1e-12)
    assert abs(sigma_rho(40e3) - 0.0543) < 1e-4


def test_density_std_matches_sigma_rho(big):
    batch, _ = big
    d = batch.ln_rho - NOM.ln_rho[:, :1]
    for h_km in (2.0, 20.0, 40.0, 70.0, 100.0, 150.0):
        want = float(sigma_rho(h_km * 1e3))
        got = d[idx(h_km * 1e3)].std()
        tol = 4 * want / math.sqrt(2 * N_BIG)
        log(f"std ln(rho/rho_nom) at {h_km:5.0f} km: {got:.5f} (model {want:.5f} +- {tol:.5f})")
        assert abs(got - want) < tol
    got40 = d[idx(40e3)].std()
    assert abs(got40 / 0.0543 - 1.0) < 0.05  # docs/models.md#atmosphere-dispersion: 0.054 ± 5 %


def test_density_lag_correlation(big):
    batch, _ = big
    eta = (batch.ln_rho - NOM.ln_rho[:, :1]) / sigma_rho(H)[:, None]
    rows = np.array([idx(h * 1e3) for h in range(0, 151, 10)])
    for lag_km in (5.0, 10.0):
        r, se = _pooled_corr(eta, rows, int(lag_km * 4))
        want = math.exp(-lag_km / 8.0)
        log(f"density lag {lag_km:.0f} km correlation: {r:.4f} (model {want:.4f}, SE {se:.4f})")
        assert abs(r - want) < min(0.03, 4 * se)
    # the quoted values 0.54 / 0.29 (exp(-Δh/8 km))
    assert abs(_pooled_corr(eta, rows, 20)[0] - 0.54) < 0.03
    assert abs(_pooled_corr(eta, rows, 40)[0] - 0.29) < 0.03


def test_density_mean_unbiased_in_log(big):
    batch, _ = big
    d = batch.ln_rho - NOM.ln_rho[:, :1]
    for h_km in (10.0, 40.0, 100.0):
        row = d[idx(h_km * 1e3)]
        se = row.std() / math.sqrt(N_BIG)
        log(f"mean ln(rho/rho_nom) at {h_km:.0f} km: {row.mean():+.5f} (SE {se:.5f})")
        assert abs(row.mean()) < 4 * se
    # ρ itself sits above nominal by exp(σ²/2): +4.7 % at 100 km
    # (docs/models.md#atmosphere-dispersion)
    ratio = np.exp(d[idx(100e3)])
    want = math.exp(sigma_rho(100e3) ** 2 / 2)
    assert abs(ratio.mean() - want) < 4 * ratio.std() / math.sqrt(N_BIG)


def test_column_factor_sigma_F():
    dd = DensityDispersion(sigma_F=0.1)
    batch, sc = realize_cases(BASE, ROOT + 1, np.arange(N_BIG), density=dd)
    ln_F = np.log(sc["atm_F"])
    tol = 4 * 0.1 / math.sqrt(2 * N_BIG)
    log(f"std ln F: {ln_F.std():.5f} (model 0.1 +- {tol:.5f})")
    assert abs(ln_F.std() - 0.1) < tol
    np.testing.assert_allclose(ln_F, 0.1 * sc["atm_xi_F"], rtol=0, atol=1e-15)
    # isobaric: p = p_nom·F at every height, so ln p − ln p_nom is the column's ln F
    np.testing.assert_allclose(batch.ln_p - NOM.ln_p[:, :1], np.broadcast_to(ln_F, batch.T.shape),
                               rtol=0, atol=1e-12)
    total = math.hypot(0.1, float(sigma_rho(40e3)))
    got = (batch.ln_rho - NOM.ln_rho[:, :1])[idx(40e3)].std()
    assert abs(got - total) < 4 * total / math.sqrt(2 * N_BIG)


def test_isobaric_mode_keeps_gas_law():
    dd = DensityDispersion(sigma_F=0.05)
    batch, sc = realize_cases(BASE, 5, np.arange(64), density=dd)
    rho, p, T = np.exp(batch.ln_rho), np.exp(batch.ln_p), batch.T
    rho0, p0, T0 = np.exp(NOM.ln_rho[:, :1]), np.exp(NOM.ln_p[:, :1]), NOM.T[:, :1]
    np.testing.assert_allclose(p, p0 * sc["atm_F"], rtol=1e-12)
    R_nom = np.broadcast_to(p0 / (rho0 * T0), T.shape)
    np.testing.assert_allclose(p / (rho * T), R_nom, rtol=1e-12)  # p = ρ R T as for the nominal
    np.testing.assert_allclose(p / (rho * T), 189.0, rtol=1e-5)  # table rows: exact 189
    assert np.std(T / T0) > 0.01


def test_isothermal_mode_keeps_temperature():
    iso, _ = realize_cases(BASE, 5, np.arange(64), density=DensityDispersion(mode="isobaric"))
    bat, _ = realize_cases(BASE, 5, np.arange(64), density=DensityDispersion(mode="isothermal"))
    assert np.array_equal(bat.T, np.broadcast_to(NOM.T[:, :1], bat.T.shape))
    np.testing.assert_allclose(bat.ln_p - bat.ln_rho,
                               np.broadcast_to(NOM.ln_p[:, :1] - NOM.ln_rho[:, :1], bat.T.shape),
                               rtol=0, atol=1e-12)  # p ∝ ρ
    assert np.array_equal(bat.ln_rho, iso.ln_rho)  # same draws, same density in both modes


def test_amat_bias_is_fully_correlated():
    n = 2000
    plain, _ = realize_cases(BASE, 9, np.arange(n))
    bias, sc = realize_cases(BASE, 9, np.arange(n), density=DensityDispersion(amat_bias=True))
    shift = bias.ln_rho - plain.ln_rho
    np.testing.assert_allclose(shift, sigma_rho(H)[:, None] * sc["atm_xi_bias"][None, :],
                               rtol=1e-9, atol=1e-14)
    want = math.sqrt(2) * float(sigma_rho(40e3))
    got = (bias.ln_rho - NOM.ln_rho[:, :1])[idx(40e3)].std()
    assert abs(got - want) < 4 * want / math.sqrt(2 * n)


def test_per_case_overrides():
    batch, sc = realize_cases(BASE, 3, [0, 1, 2],
                              overrides={"s_rho": [0.0, 1.0, 2.0], "F_anchor": [1.0, 0.8, 1.2]})
    np.testing.assert_allclose(batch.ln_rho[:, 0], NOM.ln_rho[:, 0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(batch.ln_p[:, 1] - NOM.ln_p[:, 0], math.log(0.8), atol=1e-12)
    np.testing.assert_allclose(sc["atm_s_rho"], [0.0, 1.0, 2.0])
    with pytest.raises(ValueError, match="unknown override"):
        realize_cases(BASE, 3, [0], overrides={"rpscale": 1.0})
    with pytest.raises(ValueError, match="one value per case"):
        realize_cases(BASE, 3, [0, 1], overrides={"s_w": [1.0, 2.0, 3.0]})


def test_one_base_per_case():
    other = TabulatedAtmosphere(H, np.exp(NOM.ln_rho[:, 0]) * 1.1, NOM.T[:, 0])
    mixed, _ = realize_cases([BASE, other, BASE], 11, [0, 1, 2])
    a, _ = realize_cases(BASE, 11, [0, 1, 2])
    b, _ = realize_cases(other, 11, [0, 1, 2])
    assert np.array_equal(mixed.ln_rho[:, 0], a.ln_rho[:, 0])
    assert np.array_equal(mixed.ln_rho[:, 1], b.ln_rho[:, 1])


# -------------------------------------------------------------------------- winds ------

def test_wind_random_part_std_and_independence(big):
    batch, _ = big
    ru = batch.u_east - NOM.u_east[:, :1]
    rv = batch.v_north - NOM.v_north[:, :1]
    for h_km in (1.0, 10.0, 50.0, 120.0, 199.0):
        i = idx(h_km * 1e3)
        want = float(sigma_wind(h_km * 1e3))
        tol = 4 * want / math.sqrt(2 * N_BIG)
        log(f"wind random std at {h_km:5.0f} km: u {ru[i].std():.3f} v {rv[i].std():.3f} "
            f"(model {want:.3f} +- {tol:.3f})")
        assert abs(ru[i].std() - want) < tol and abs(rv[i].std() - want) < tol
        assert abs(np.corrcoef(ru[i], rv[i])[0, 1]) < 4 / math.sqrt(N_BIG)
    assert float(sigma_wind(300e3)) == 25.0


def test_wind_lag_correlation(big):
    batch, _ = big
    rows = np.array([idx(h * 1e3) for h in range(0, 151, 10)])
    for name, f in (("u", "u_east"), ("v", "v_north")):
        eta = (getattr(batch, f) - getattr(NOM, f)[:, :1]) / sigma_wind(H)[:, None]
        for lag_km in (2.0, 5.0, 10.0):
            r, se = _pooled_corr(eta, rows, int(lag_km * 4))
            want = math.exp(-lag_km / 8.0)
            log(f"wind {name} lag {lag_km:.0f} km correlation: {r:.4f} (model {want:.4f}, "
                f"SE {se:.4f})")
            assert abs(r - want) < min(0.03, 4 * se)


def test_wind_mean_is_scaled_rotated_mean():
    n = 2000
    batch, _ = realize_cases(BASE, 21, np.arange(n), wind=WindDispersion(s_w=1.3))
    for h_km in (5.0, 15.0, 40.0):
        i = idx(h_km * 1e3)
        se = float(sigma_wind(h_km * 1e3)) / math.sqrt(n)
        assert abs(batch.u_east[i].mean() - 1.3 * NOM.u_east[i, 0]) < 4 * se
        assert abs(batch.v_north[i].mean() - 1.3 * NOM.v_north[i, 0]) < 4 * se
    # with S_w = 0 each case is exactly s_w R(ψ) (u_nom, v_nom); ψ ~ N(0, 30°)
    wd = WindDispersion(s_w=0.8, S_w=0.0, psi_sigma_deg=30.0, surface_layer=False)
    batch, sc = realize_cases(BASE, 22, np.arange(n), wind=wd)
    psi = sc["atm_psi_rad"]
    c, s = np.cos(psi), np.sin(psi)
    u0, v0 = NOM.u_east[:, :1], NOM.v_north[:, :1]
    np.testing.assert_allclose(batch.u_east, 0.8 * (u0 * c - v0 * s), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(batch.v_north, 0.8 * (u0 * s + v0 * c), rtol=1e-12, atol=1e-12)
    want = math.radians(30.0)
    assert abs(psi.std() - want) < 4 * want / math.sqrt(2 * n)


def test_surface_layer_taper():
    wd = WindDispersion(S_w=0.0)
    batch, _ = realize_cases(BASE, 1, [0], wind=wd, site_elevation_m=-10.0)
    i0 = idx(0.0)  # this node is 10 m above the ground
    f = math.log(10 / 0.01) / math.log(100 / 0.01)
    assert f == pytest.approx(0.75)
    np.testing.assert_allclose(batch.u_east[i0, 0], f * NOM.u_east[i0, 0], rtol=1e-12)
    np.testing.assert_allclose(batch.v_north[i0, 0], f * NOM.v_north[i0, 0], rtol=1e-12)
    assert batch.u_east[i0 - 1, 0] == 0.0  # below ground
    assert batch.u_east[i0 + 1, 0] == NOM.u_east[i0 + 1, 0]  # 260 m AGL: untouched
    np.testing.assert_allclose(surface_layer_factor([-5.0, 0.01, 1.0, 10.0, 100.0, 500.0]),
                               [0.0, 0.0, 0.5, 0.75, 1.0, 1.0], rtol=1e-12)
    off, _ = realize_cases(BASE, 1, [0], wind=WindDispersion(S_w=0.0, surface_layer=False),
                           site_elevation_m=-10.0)
    assert off.u_east[i0, 0] == NOM.u_east[i0, 0]


def test_gusts_below_boundary_layer_only():
    n = 2000
    rng = np.random.default_rng(0)
    site = rng.uniform(-3000.0, 3000.0, n)
    calm = WindDispersion(s_w=0.0, S_w=0.0)
    batch, _ = realize_cases(BASE, 31, np.arange(n), wind=calm, site_elevation_m=site,
                             gusts=GustModel(enabled=True))
    h_agl = H[:, None] - site[None, :]
    inside = (h_agl >= 0.0) & (h_agl < 4000.0)
    outside = h_agl >= 4000.0
    for f, sigma in (("u_east", 2.5), ("v_north", 2.5), ("w_up", 1.5)):
        g = getattr(batch, f)
        assert np.all(g[outside] == 0.0)
        # pooled over the layer; SE from the per-case mean squares (cases independent)
        ms = np.where(inside, g * g, 0.0).sum(0) / inside.sum(0)
        std, se = math.sqrt(ms.mean()), ms.std(ddof=1) / math.sqrt(n) / (2 * math.sqrt(ms.mean()))
        log(f"gust {f} std below z_i: {std:.3f} (model {sigma} +- {4 * se:.3f})")
        assert abs(std - sigma) < 4 * se
    # first-order Gauss-Markov in altitude: adjacent-node correlation exp(-Δh/L)
    at = idx(1000.0)
    both = inside[at] & inside[at + 1]
    for f, L in (("u_east", 500.0), ("w_up", 250.0)):
        g = getattr(batch, f)
        r = np.corrcoef(g[at, both], g[at + 1, both])[0, 1]
        want = math.exp(-250.0 / L)
        assert abs(r - want) < 4 * (1 - want**2) / math.sqrt(both.sum())
    night, _ = realize_cases(BASE, 32, np.arange(n), wind=calm,
                             gusts=GustModel(enabled=True, regime="night"))
    assert np.all(night.u_east[H >= 500.0] == 0.0)
    g = night.u_east[(H >= 0.0) & (H < 500.0)]
    assert abs(g.std() - 1.0) < 0.05
    plain, _ = realize_cases(BASE, 32, [0, 1])
    assert plain.w_up is None


# ------------------------------------------------------------------ determinism ------

def _full_options():
    return dict(density=DensityDispersion(sigma_F=0.1, amat_bias=True),
                wind=WindDispersion(psi_sigma_deg=30.0, S_w=1.2),
                gusts=GustModel(enabled=True))


def _assert_same_columns(a: ProfileBatch, ca: int, b: ProfileBatch, cb: int) -> None:
    for f in FIELDS:
        x, y = getattr(a, f), getattr(b, f)
        assert np.array_equal(x[:, ca], y[:, cb]), f


def test_same_seed_bit_identical():
    ids = np.arange(20)
    a, sa = realize_cases(BASE, 77, ids, site_elevation_m=-2500.0, **_full_options())
    b, sb = realize_cases(BASE, 77, ids, site_elevation_m=-2500.0, **_full_options())
    for f in FIELDS:
        assert np.array_equal(getattr(a, f), getattr(b, f)), f
    assert all(np.array_equal(sa[k], sb[k]) for k in sa)
    c, _ = realize_cases(BASE, 78, ids, site_elevation_m=-2500.0, **_full_options())
    assert not np.array_equal(a.ln_rho, c.ln_rho)


def _interp_column(batch: ProfileBatch, name: str, h: np.ndarray, case: int) -> np.ndarray:
    """One field of one case at heights ``h`` inside the grid, by np.interp on the column."""
    return np.interp(h, batch.heights, getattr(batch, name)[:, case])


@pytest.mark.parametrize("n_cases", [1, 40])
def test_batch_holds_its_columns_once_and_samples_them(n_cases):
    ids = np.arange(n_cases)
    batch, _ = realize_cases(BASE, 31, ids, site_elevation_m=-1500.0, **_full_options())
    # the six per-case fields are rows of one table: the columns are not held twice
    table = batch.ln_rho.base
    assert all(getattr(batch, f).base is table for f in FIELDS)
    assert table.nbytes == len(FIELDS) * batch.ln_rho.nbytes
    rng = np.random.default_rng(2)
    lanes = rng.integers(0, ids.size, 300)
    h = rng.uniform(H[0], H[-1], lanes.size)
    got = batch.sample(h, lanes)
    for f, key in zip(FIELDS, ("rho", "p", "T", "u_east", "v_north", "w_up"), strict=True):
        want = np.array([_interp_column(batch, f, h[j:j + 1], int(c))[0]
                         for j, c in enumerate(lanes)])
        want = np.exp(want) if f.startswith("ln_") else want
        np.testing.assert_allclose(got[key], want, rtol=1e-12, atol=1e-12, err_msg=f)
    # a replaced field gives a batch with its own table; the original is unchanged
    calm = dataclasses.replace(batch, u_east=np.zeros_like(batch.u_east), w_up=None)
    still = calm.sample(h, lanes)
    assert not still["u_east"].any() and not still["w_up"].any()
    np.testing.assert_array_equal(still["rho"], got["rho"])
    np.testing.assert_array_equal(batch.sample(h, lanes)["u_east"], got["u_east"])


def test_kept_brackets_sample_bit_for_bit_as_a_fresh_batch():
    """The brackets kept between samples (edlmc/atmospheres/brackets.py) give the values a
    batch that never sampled before gives, on every path: no lane moved, a few, most, a new
    lane set, the doubled lanes of a body pair, more sets than are kept, below and above the
    grid."""
    ids = np.arange(60)
    batch, _ = realize_cases(BASE, 31, ids, site_elevation_m=-1500.0, **_full_options())
    rng = np.random.default_rng(7)
    lanes = np.sort(rng.choice(ids.size, 40, replace=False))
    h = rng.uniform(H[0] + 1.0e3, H[-1] - 1.0e3, lanes.size)
    dh = H[1] - H[0]
    steps = [(h, lanes), (h + 0.1, lanes),  # none moved
             (h + np.where(np.arange(lanes.size) < 3, 2.0 * dh, 0.0), lanes),  # three moved
             (h - 3.0 * dh, lanes),  # all moved
             (h[:30], lanes[:30]),  # lanes retired: a new set
             (np.r_[h, h + 50.0], np.r_[lanes, lanes]),  # a pair of bodies
             (np.r_[h, h + 60.0], np.r_[lanes, lanes]),
             (h[:30] + dh, lanes[:30])]
    steps += [(h[:n], lanes[:n]) for n in (5, 6, 7, 8, 9)]  # more sets than are kept
    steps += [(h[:5] + dh, lanes[:5]), (np.full(9, H[0] - 500.0), lanes[:9]),
              (np.full(9, H[-1] + 500.0), lanes[:9]), (h, lanes[::-1])]
    frozen = lanes.copy()
    frozen.flags.writeable = False  # the integrator's lanes: kept by reference
    steps += [(h, frozen), (h + 2.0 * dh, frozen), (h, lanes)]
    for j, (hj, lj) in enumerate(steps):
        got = batch.sample(hj, lj)
        fresh = dataclasses.replace(batch).sample(hj, lj)
        for key, want in fresh.items():
            np.testing.assert_array_equal(got[key], want, err_msg=f"step {j}: {key}")


def test_case_independent_of_batch_composition():
    rng = np.random.default_rng(5)
    ids = rng.permutation(np.arange(100, 150))
    sites = rng.uniform(-4000.0, 2000.0, ids.size)
    batch, sc = realize_cases(BASE, 123, ids, site_elevation_m=sites, **_full_options())
    for k in (0, 17, 49):
        alone, sc1 = realize_cases(BASE, 123, [ids[k]], site_elevation_m=sites[k],
                                   **_full_options())
        _assert_same_columns(batch, k, alone, 0)
        assert all(sc[name][k] == sc1[name][0] for name in sc)


def test_dispersed_atmosphere_equals_batch_column():
    opts = _full_options()
    batch, sc = realize_cases(BASE, 99, [3, 8, 17], site_elevation_m=-1000.0, **opts)
    atm = DispersedAtmosphere(BASE, seed=99, case_id=8, site_elevation_m=-1000.0, **opts)
    _assert_same_columns(batch, 1, atm.batch, 0)
    assert atm.scalars == {k: float(v[1]) for k, v in sc.items()}
    st = atm.state(H)
    np.testing.assert_allclose(st.rho, np.exp(batch.ln_rho[:, 1]), rtol=1e-15)
    np.testing.assert_allclose(st.p, np.exp(batch.ln_p[:, 1]), rtol=1e-15)
    np.testing.assert_allclose(st.T, batch.T[:, 1], rtol=1e-15)
    np.testing.assert_allclose(st.R, np.exp(NOM.ln_p[:, 0] - NOM.ln_rho[:, 0]) / NOM.T[:, 0],
                               rtol=1e-12)
    u, v = atm.wind(H)
    np.testing.assert_allclose(u, batch.u_east[:, 1], rtol=1e-15, atol=1e-15)
    np.testing.assert_allclose(v, batch.v_north[:, 1], rtol=1e-15, atol=1e-15)
    np.testing.assert_allclose(atm.wind_up(H), batch.w_up[:, 1], rtol=1e-15, atol=1e-15)
    assert np.shape(atm.density(40e3)) == () and atm.density(np.zeros((2, 3))).shape == (2, 3)
    # the generator-mapping form gives the same realization
    gens = {s: g[0] for s, g in case_generators(99, [8]).items()}
    same = DispersedAtmosphere(BASE, seed=gens, site_elevation_m=-1000.0, **opts)
    _assert_same_columns(same.batch, 0, atm.batch, 0)


def test_generators_and_stream_indices():
    # stable, documented spawn keys: changing them would reseed every stored campaign
    assert dict(STREAM_INDEX) == {"density": stream_index("atmosphere.density"),
                                  "wind": stream_index("atmosphere.wind"),
                                  "gust": stream_index("atmosphere.gust")}
    assert STREAM_INDEX["density"] == 2723212539
    g = case_generators(7, [4])["wind"][0]
    ref = np.random.Generator(np.random.PCG64(
        np.random.SeedSequence(7, spawn_key=(4, STREAM_INDEX["wind"]))))
    assert g.standard_normal() == ref.standard_normal()
    with pytest.raises(ValueError, match="missing random stream"):
        realize_batch(BASE, {"density": [np.random.default_rng(1)]})


# ------------------------------------------------------------------ config -------------

def test_config_validation_and_defaults():
    assert DensityDispersion() == from_mapping(DensityDispersion, {})
    with pytest.raises(ConfigError, match="s_rho"):
        from_mapping(DensityDispersion, {"s_rho": 3.0})
    with pytest.raises(ConfigError, match="mode"):
        from_mapping(DensityDispersion, {"mode": "adiabatic"})
    with pytest.raises(ValueError, match="L_rho_m"):
        DensityDispersion(L_rho_m=10.0)
    with pytest.raises(ValueError):
        WindDispersion(z0_m=0.5, h_sl_m=0.4)
    g = from_mapping(GustModel, {"enabled": True, "regime": "night", "z_i_m": 800})
    p = g.resolved()
    assert (p.z_i_m, p.sigma_h_mps, p.sigma_w_mps, p.L_h_m, p.L_v_m) == (800.0, 1.0, 0.6,
                                                                          500.0, 250.0)
    d = GustModel().resolved()
    assert (d.z_i_m, d.sigma_h_mps, d.sigma_w_mps) == (4000.0, 2.5, 1.5)
