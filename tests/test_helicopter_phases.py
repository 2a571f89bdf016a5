"""Helicopter extraction, release and powered descent (issue 4), against independent values.

Independent references: the exact (iterative) Johnson/momentum-theory functions of
:mod:`edlmc.vehicles.inflow` and the bisection Mode A of :mod:`edlmc.vehicles.rotor` (not the
tabulated batch chain the phases integrate), closed-form momentum theory, and the
docs/models.md#sanity-numbers numbers (254 m with the Glenn density; ~290 m expected with the
Mars-GRAM-like density).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from edlmc import simulation as S
from edlmc.atmospheres import ProfileBatch, load
from edlmc.config import ConfigError
from edlmc.phases import helicopter as H
from edlmc.vehicles import inflow as I
from edlmc.vehicles import load_vehicle, vehicle_from_mapping
from edlmc.vehicles import rotor as R
from edlmc.vehicles.helicopter import HelicopterSpec, inflow_table, rotor_state
from edlmc.vehicles.params import vehicle_params

MAD = load_vehicle("mad")
#: the paper reproduction: no coast, divert, mechanism push or linkage offset
PAPER = {"helicopter.guidance_params.coast_s": 0.0,
         "helicopter.guidance_params.divert_tilt_deg": 0.0,
         "helicopter.release.delta_v_mps": 0.0, "helicopter.extraction.offset_m": 0.0}


def calm_nominal() -> ProfileBatch:
    pb = ProfileBatch.from_atmosphere(load("mars-nominal"))
    return dataclasses.replace(pb, u_east=np.zeros_like(pb.u_east),
                               v_north=np.zeros_like(pb.v_north), w_up=None)


def vehicle_with(**heli_changes) -> object:
    return dataclasses.replace(MAD, helicopter=dataclasses.replace(MAD.helicopter,
                                                                   **heli_changes))


def fly(vehicle, params=None, speed=30.0, alt=6000.0, record_every=5):
    res, ctx = S.run_from_release(vehicle, alt, speed, 0.0, calm_nominal(), params=params,
                                  record_every=record_every)
    tr = S.trajectory_of(res, ctx, 0, S.heli_phases.flight_phases(vehicle)) \
        if record_every else None
    return res, tr


@pytest.fixture(scope="module")
def paper_a():
    return fly(vehicle_with(recontact_check=False), PAPER)


# ------------------------------------------------------------------------------------------
# configuration and the tabulated inflow


def test_mad_helicopter_section_and_mass_check() -> None:
    h = MAD.helicopter
    assert isinstance(h, HelicopterSpec)
    assert h.rotor.mass == pytest.approx(MAD.payload_release_mass_kg)
    assert MAD.backshell_release_mass_kg == pytest.approx(181.859)
    assert h.control_mode == "A" and h.limits.min_separation_m == 10.0
    prm = vehicle_params(MAD, 3)
    for name in ("helicopter.release.agl_m", "helicopter.release.altimeter_bias_m",
                 "helicopter.guidance_params.coast_s", "helicopter.rotor.tau_max",
                 "helicopter.rotor.vrs_f", "helicopter.rotor.mass"):
        assert prm[name].shape == (3,)
    assert prm["helicopter.release.agl_m"][0] == MAD.helicopter.release.agl_m
    import tomllib
    from importlib import resources
    data = tomllib.loads(resources.files("edlmc.vehicles").joinpath("mad.toml").read_text())
    data["helicopter"]["rotor"]["mass"] = 5.0
    with pytest.raises(ConfigError, match="helicopter.rotor.mass"):
        vehicle_from_mapping(data)
    data["helicopter"]["rotor"]["mass"] = 4.141
    data["helicopter"]["guidance"] = "spiral"
    with pytest.raises(ConfigError):
        vehicle_from_mapping(data)


def test_inflow_table_matches_exact_model() -> None:
    rng = np.random.default_rng(7)
    x = rng.uniform(0.0, 5.0, 20000)
    z = rng.uniform(-5.0, 3.0, 20000)
    keep = np.abs(x - I.V_XM) > 0.03  # square-root edge of the increment at V̂x = 0.95
    tab = inflow_table()
    err = np.abs(tab(x, z, np.ones_like(x)) - I.johnson_inflow(x, z, f=1.0))
    assert err[keep].max() < 0.01
    zs = np.linspace(-2.5, 0.5, 601)
    assert np.abs(tab(0 * zs, zs, np.ones_like(zs)) - I.johnson_inflow(0 * zs, zs)).max() < 1e-3
    # far field: momentum theory
    xf, zf = rng.uniform(0, 50, 500), rng.uniform(-60, 60, 500)
    assert np.allclose(tab(xf, zf, np.ones_like(xf)), I.johnson_inflow(xf, zf), rtol=2e-3)


def test_batch_chain_torque_and_saturation_match_rotor_module() -> None:
    p = R.RotorParams()
    one = np.ones(3)
    vz = np.array([0.0, -15.0, -30.0])
    st = rotor_state(p, 0.161 * one, 302.0 * one, 0.0086 * one, 0 * one, vz, one, 1.1 * one,
                     0.03 * one, 4.41 * one)
    ref = R.rotor_loads(p, 0.161, 302.0, 0.0086, 0.0, vz)
    assert np.allclose(st.torque_rotor, ref.torque_rotor, rtol=2e-3)
    sat = rotor_state(p, 0.161 * one, 302.0 * one, 0.0086 * one, 0 * one, vz, one, 1.1 * one,
                      0.03 * one, 1.2 * one)
    ref_sat = R.mode_a(p, 0.161, 302.0, 0.0086, 0.0, vz, tau_max=1.2)
    assert sat.saturated.all()
    assert np.allclose(sat.ct_sigma, ref_sat.ct_sigma, rtol=2e-3)
    assert np.all(sat.torque_rotor <= 1.2 + 1e-9)


# ------------------------------------------------------------------------------------------
# paper reproduction (docs/models.md#sanity-numbers) and Mode B


def test_paper_reproduction_mode_a(paper_a) -> None:
    res, tr = paper_a
    m = res.metrics
    assert res.outcome[0] == "success"
    loss = float(m["alt_loss_release_to_hover_m"][0])
    # paper: ~250 m; docs/models.md#sanity-numbers: 254 m (Glenn ρ), ~290 m (GRAM ρ)
    assert 200.0 < loss < 300.0
    assert m["vrs_time_s"][0] > 0.0
    assert m["max_ct_sigma"][0] == pytest.approx(0.161)
    # docs/models.md#sanity-numbers: peak 1.78 N m per rotor
    assert 1.5 < m["max_rotor_torque_nm"][0] < 1.9
    for ev in ("vrs_entry", "vrs_exit", "hover"):
        assert np.isfinite(res.events[ev]["t_s"][0])
    # inside the N-X band the Johnson inflow exceeds momentum theory (normal branch × k)
    inside = tr["in_vrs"] > 0
    assert inside.sum() > 10
    vx, vz = tr["vx_over_vh"][inside], tr["vz_over_vh"][inside]
    mt = 1.1 * np.asarray(I.momentum_inflow(vx, vz))
    assert np.all(tr["vi_over_vh"][inside] > mt + 0.02)
    # VRS-plane trajectory starts at the release descent ratio ≈ 30/33
    # (docs/models.md#sanity-numbers: 0.91)
    first = np.flatnonzero(np.isfinite(tr["vz_over_vh"]))[0]
    assert tr["vz_over_vh"][first] == pytest.approx(-0.91, abs=0.04)
    ds = S.Result("mad", 0.0, "success", "", "", S.events_frame(res, 0), {}, tr).to_xarray()
    assert {"vx_over_vh", "vz_over_vh", "vi_over_vh", "ct_sigma", "omega_rad_s",
            "torque_rotor_nm", "vertical_speed_mps", "horizontal_speed_mps"} <= set(ds)


def test_helicopter_step_halving_moves_nothing(paper_a) -> None:
    """The default steps (20 ms, braking and approach 40 ms) are converged: halving them moves
    the altitude loss by < 5 cm and the VRS and hover events by < 5 ms (mad.toml [helicopter]
    dt_s, dt_brake_s, dt_approach_s)."""
    h = MAD.helicopter
    assert (h.dt_s, h.dt_brake_s, h.dt_approach_s) == (0.02, 0.04, 0.04)
    res_half, _ = fly(vehicle_with(recontact_check=False, dt_s=0.01, dt_brake_s=0.02,
                                   dt_approach_s=0.02), PAPER, record_every=0)
    res = paper_a[0]
    loss = res.metrics["alt_loss_release_to_hover_m"][0]
    assert abs(res_half.metrics["alt_loss_release_to_hover_m"][0] - loss) < 0.05
    for ev in ("vrs_entry", "vrs_exit", "hover"):
        assert abs(res_half.events[ev]["t_s"][0] - res.events[ev]["t_s"][0]) < 5e-3, ev


def test_adaptive_coast_agrees_with_a_fine_fixed_step_coast(monkeypatch) -> None:
    """The separation coast steps adaptively at a tenth of the flight tolerances
    (``COAST_TOL_FACTOR``): against the same flight with the coast in RK4 steps of 2 ms (the
    other phases unchanged), the VRS exit and hover events agree to 0.1 ms and the altitude
    loss to 1 mm, in a handful of tries instead of the 50 fixed 20 ms steps."""
    ctl = H.SeparationCoastPhase(MAD).step_control()
    assert ctl is not None and ctl.rtol == pytest.approx(0.1 * MAD.helicopter.flight_rtol)
    res, _ = fly(MAD, record_every=0)
    coast = next(s for s in res.phase_stats if s["phase"] == "heli_coast")
    assert coast["steps"] < 15
    init = H.SeparationCoastPhase.__init__

    def fine_fixed(self, vehicle):
        init(self, vehicle)
        self.dt = 0.002

    monkeypatch.setattr(H.SeparationCoastPhase, "__init__", fine_fixed)
    monkeypatch.setattr(H.SeparationCoastPhase, "step_control", lambda self: None)
    ref, _ = fly(MAD, record_every=0)
    assert next(s for s in ref.phase_stats if s["phase"] == "heli_coast")["steps"] == 500
    for ev in ("vrs_exit", "hover"):
        assert abs(res.events[ev]["t_s"][0] - ref.events[ev]["t_s"][0]) < 1e-4, ev
    key = "alt_loss_release_to_hover_m"
    assert abs(res.metrics[key][0] - ref.metrics[key][0]) < 1e-3


def test_paper_reproduction_mode_b_loses_more_altitude(paper_a) -> None:
    v = vehicle_with(recontact_check=False, control_mode="B", dt_s=0.02)
    res, _ = fly(v, PAPER, record_every=0)
    assert res.outcome[0] == "success"
    loss_b = float(res.metrics["alt_loss_release_to_hover_m"][0])
    loss_a = float(paper_a[0].metrics["alt_loss_release_to_hover_m"][0])
    assert loss_b > loss_a + 50.0  # the N-X band's thrust loss at the feedforward collective
    assert res.metrics["max_ct_sigma"][0] <= 0.161 + 1e-9


# ------------------------------------------------------------------------------------------
# torque saturation and recontact


def test_torque_saturation_reduces_thrust_as_specified() -> None:
    tau = 1.3  # per motor: below the ~1.7 N m the braking needs
    v = vehicle_with(recontact_check=False)
    res, tr = fly(v, {**PAPER, "helicopter.rotor.tau_max": tau,
                    "helicopter.limits.torque_saturation_max_s": 3.0})
    assert res.outcome[0] == "rotor_limit"
    brake = np.flatnonzero(tr["phase"] == "heli_brake")
    j = brake[len(brake) // 2]
    ref = R.mode_a(R.RotorParams(), 0.161, tr["omega_rad_s"][j], tr["rho_kg_m3"][j],
                   tr["vx_rotor_mps"][j], tr["vz_rotor_mps"][j], tau_max=tau)
    assert bool(ref.flag)  # the exact Mode A says: saturated
    assert tr["ct_sigma"][j] < 0.161
    assert tr["ct_sigma"][j] == pytest.approx(float(ref.ct_sigma), rel=3e-3)
    assert tr["thrust_n"][j] == pytest.approx(float(ref.thrust), rel=3e-3)
    assert tr["torque_rotor_nm"][j] <= tau + 1e-6
    assert res.metrics["torque_saturation_s"][0] == pytest.approx(3.0, abs=0.02)
    # with the default 0.5 s limit the same case fails as rotor_limit
    res2, _ = fly(v, {**PAPER, "helicopter.rotor.tau_max": tau}, record_every=0)
    assert res2.outcome[0] == "rotor_limit"
    assert "saturated" in res2.failure_detail[0]


def test_straight_braking_under_the_backshell_is_recontact() -> None:
    res, _ = fly(MAD, PAPER | {"helicopter.extraction.offset_m": 3.0}, speed=40.0, record_every=0)
    assert res.outcome[0] == "recontact"
    assert res.failure_phase[0] == "heli_brake"


# ------------------------------------------------------------------------------------------
# the whole chain


def test_simulate_mad_5km_entry_to_hover() -> None:
    r = S.simulate("mad", site_mola_km=5.0)
    assert r.outcome == "success", r.failure_detail
    names = list(r.events["name"])
    order = ["heatshield_jettison", "heli_extraction", "heli_spinup_complete", "heli_release",
             "vrs_entry", "hover"]
    assert [n for n in names if n in order] == order
    m = r.metrics
    assert m["release_alt_agl_m"] == pytest.approx(1500.0, abs=1.0)
    assert m["min_separation_m"] > MAD.helicopter.limits.min_separation_m
    assert m["hover_alt_agl_m"] > MAD.helicopter.hover.h_min_m
    assert m["alt_loss_release_to_hover_m"] > 0.0
    assert 0.0 < m["vrs_time_s"] < MAD.helicopter.limits.vrs_time_max_s
    assert m["max_rotor_speed_rad_s"] <= 302.0 * 1.01
    assert 0.0 < m["energy_used_wh"] < 119.1


def test_hover_capture_through_wind_shear_reaches_hover():
    """mad-highlands case 160 (-2 km site) enters hover capture still sinking at ~5 m/s and
    drifts ~380 m down through wind shear. With the hold point moving at the capture-entry
    wind it kept a steady air speed of (K_v/K_p)·Δwind > 0.5 m/s and never met the hover
    criterion (600 s phase limit); with the hold point moving with the air it hovers."""
    from edlmc.campaigns import runner
    from edlmc.campaigns.spec import load_campaign, resolve
    from edlmc.simulation import cases_frame, run_batch

    spec, base = load_campaign("mad-highlands")
    plan = resolve(spec, base)
    ids, sites = plan.case_table()
    task = runner.ChunkTask(0, ids[160:161], sites[160:161], np.zeros(1, dtype=bool))
    inputs, atm, _ = runner.build_chunk_inputs(plan, task)
    res, _ = run_batch(plan.vehicle, inputs, atm)
    row = cases_frame(res, inputs).iloc[0]
    assert row["site_mola_km"] == -2.0
    assert np.isfinite(row["hover_t_s"])
    capture = [p for p in res.phase_stats if p["phase"] == "heli_capture"][0]
    assert capture["steps"] * plan.vehicle.helicopter.dt_s < 60.0
    assert row["hover_alt_agl_m"] > plan.vehicle.helicopter.hover.h_min_m
