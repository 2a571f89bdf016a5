"""Model-validity guards (issue 7): cases that leave a model's range are flagged in
``failure_detail`` / ``validity_flags`` with the excess, not extrapolated silently, and a case
inside every range carries no flag."""

from __future__ import annotations

import numpy as np
import pytest
from _phase_helpers import run_spec, vehicle, with_trigger

from edlmc import simulation as sim
from edlmc.atmospheres import ProfileBatch, load
from edlmc.phases import guards


def test_mach_table_excess_flags_only_the_ends_that_are_not_benign():
    # a table to Mach 30: a Mach-36 entry is Mach independent (not flagged)
    assert guards.mach_table_excess(np.array([36.0]), [0.1, 30.0])[0] < 0
    # a DGB table to Mach 2.2: Mach 2.5 is 0.3 beyond it
    assert guards.mach_table_excess(np.array([2.5]), [0.1, 2.2])[0] == pytest.approx(0.3)
    # below a table starting at 0.1 the flow is incompressible: not flagged; from 0.5: flagged
    assert guards.mach_table_excess(np.array([0.05]), [0.1, 2.2])[0] < 0
    assert guards.mach_table_excess(np.array([0.2]), [0.5, 2.2])[0] == pytest.approx(0.3)
    np.testing.assert_allclose(guards.grid_excess(np.array([-11e3, 0.0, 201e3]), -10e3, 200e3),
                               [1e3, -10e3, 1e3])
    assert guards.advance_ratio_excess(np.array([0.7]))[0] == pytest.approx(0.2)


def test_annotate_appends_to_an_existing_detail_and_lists_the_keys():
    detail = np.array(["", "recontact during heli_brake"], dtype=object)
    flags = np.array(["", ""], dtype=object)
    guards.annotate(detail, flags, {guards.key("rotor_advance_ratio"): np.array([-0.1, 0.25]),
                                    guards.key("atmosphere_grid"): np.array([-5.0, 120.0])})
    assert detail[0] == "" and flags[0] == ""
    assert detail[1].startswith("recontact during heli_brake; model validity: ")
    assert "by up to 120 m" in detail[1] and "by up to 0.25 -" in detail[1]
    assert flags[1] == "atmosphere_grid,rotor_advance_ratio"


def test_nominal_run_is_inside_every_model_range():
    res, _ = run_spec(vehicle("mad"), 5.0, -12.5)
    assert res.validity_flags[0] == "" and res.failure_detail[0] == ""


def test_entry_above_the_atmosphere_table_is_flagged_with_its_excess():
    """Entry interface at 125 km on a column that stops at 100 km: flagged, 25 km excess."""
    spec = vehicle("mad")
    atm = ProfileBatch.from_atmosphere(load("mars-nominal"), grid=(-10e3, 100e3, 250.0))
    res, _ = sim.run_batch(spec, sim.nominal_inputs(spec, 1, 5.0, -12.5), atm)
    assert res.validity_flags[0] == "atmosphere_grid"
    assert "model validity: altitude outside the height range" in res.failure_detail[0]
    # sampled at the steps: the first 0.25 s entry step descends ~0.4 km below the interface
    entry_alt = res.events["entry_interface"]["alt_mola_m"][0]
    assert entry_alt - 100e3 - 500.0 < _excess(res.failure_detail[0], "extrapolated") \
        <= entry_alt - 100e3
    assert res.outcome[0] == "success"  # flagged, not failed


def test_deploy_beyond_the_parachute_table_is_flagged():
    """A Mach-2.6 deploy trigger: the DGB C_D table ends at Mach 2.2."""
    spec = with_trigger(vehicle("mad"), kind="mach", value=2.6)
    res, _ = run_spec(spec, 5.0, -12.5)
    assert "chute_mach_table" in res.validity_flags[0].split(",")
    assert res.outcome[0] == "chute_deploy_out_of_box"  # the qualified box is a failure
    assert "model validity: Mach outside the parachute C_D table" in res.failure_detail[0]
    # observed from the mortar phase's first state on (the deploy state): the largest excess
    # is the deploy Mach's, as printed (3 significant digits)
    mach = res.events["chute_deploy"]["mach"][0]
    assert _excess(res.failure_detail[0], "parachute C_D table, C_D clamped") \
        == pytest.approx(mach - 2.2, abs=5e-3)


def _excess(detail: str, after: str) -> float:
    return float(detail.split(after + " (by up to ")[1].split(" ")[0])
