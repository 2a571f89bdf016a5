"""Accuracy guard of the adaptive entry (docs/models.md#integration) on dispersed cases.

The dispersed atmospheres are the hard case: their density is piecewise linear in altitude with
a kink at every 250 m level, so the deceleration and heat rate are bumpy at that scale near
their peaks. On 44 cases of a `mad-highlands` chunk (every elevation, dispersed atmospheres,
entry states and aerodynamics; MAD without its helicopter: entry → chute → ground), the
Dormand–Prince entry is compared with the classical RK4 at a fifth of the vehicle's fixed entry
step (0.05 s; RK4 at 0.25 s agrees with it to 5e-5 in peak deceleration): peaks within 2e-4,
their times within 5 ms, the deploy within 10 ms (the reference-path tolerance of
test_phases_reference is 50 ms), and no outcome changes.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from edlmc import simulation
from edlmc.campaigns.runner import build_chunk_inputs, make_chunks
from edlmc.campaigns.spec import load_campaign, resolve
from edlmc.simulation import CaseInputs

pytestmark = pytest.mark.slow


def _dispersed(stride: int = 7):
    spec, base = load_campaign("mad-highlands")
    spec = spec.with_overrides(cases=28, site_mola_km=None, seed=None, chunk_size=308,
                               file="mad-highlands")
    plan = resolve(spec, base, "mad-highlands")
    inputs, atm, _ = build_chunk_inputs(plan, make_chunks(plan)[0])
    sel = np.arange(0, inputs.site_mola_km.size, stride)
    params = {k: np.asarray(v)[sel] for k, v in inputs.params.items()
              if not k.startswith("helicopter.")}
    vehicle = dataclasses.replace(plan.vehicle, helicopter=None)
    return vehicle, CaseInputs(inputs.site_mola_km[sel], params), atm.take(sel)


def _run(vehicle, inputs, atm, method: str, dt: float):
    n = inputs.site_mola_km.size
    inputs = CaseInputs(inputs.site_mola_km, {**inputs.params,
                                              "integration.dt_entry_s": np.full(n, dt)})
    v = dataclasses.replace(vehicle, integration=dataclasses.replace(
        vehicle.integration, entry_method=method, dt_entry_s=dt))
    return simulation.run_batch(v, inputs, atm)[0]


def test_adaptive_entry_peaks_and_deploy_match_a_fine_fixed_step_on_dispersed_cases():
    vehicle, inputs, atm = _dispersed()
    fine = _run(vehicle, inputs, atm, "rk4", 0.05)
    dp = _run(vehicle, inputs, atm, "dp54", 0.25)
    assert np.array_equal(dp.outcome, fine.outcome)
    for metric in ("peak_decel_g", "peak_heat_rate_w_cm2"):
        rel = np.abs(dp.metrics[metric] / fine.metrics[metric] - 1.0)
        assert rel.max() <= 2e-4, (metric, rel.max())
    for event, tol in (("peak_deceleration", 5e-3), ("peak_heating", 5e-3),
                       ("chute_deploy", 1e-2)):
        dt = np.abs(dp.events[event]["t_s"] - fine.events[event]["t_s"])
        assert np.nanmax(dt) <= tol, (event, np.nanmax(dt))
