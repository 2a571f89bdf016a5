"""Phase contract v2 (issue 13): one vocabulary, validated chains, an executive without physics.

* a phase that names an outcome, event or metric the vocabulary does not declare is rejected
  when the chain is built (naming the phase and the name);
* a phase that emits a name it did not declare is rejected before it integrates;
* ``edlmc.executive`` imports nothing from ``edlmc.phases``;
* the case table, ``Result.to_xarray`` and a campaign's ``trajectories.nc`` take their names,
  units and long names from :mod:`edlmc.vocabulary`; the README and docs/architecture.md list
  the vocabulary's events and outcomes.
"""

from __future__ import annotations

import ast
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

import edlmc
from edlmc import vocabulary as vocab
from edlmc.executive import EVENT_NAMES, OUTCOMES, Executive, Phase, PhaseEvent
from edlmc.integrate import Event
from edlmc.phases.dynamics import CaseContext, event_record, kinematics_rhs
from edlmc.simulation import (
    METRIC_NAMES,
    build_phases,
    make_executive,
    nominal_inputs,
    resolve_atmosphere,
    run_batch,
)
from edlmc.vehicles import load_vehicle

ROOT = Path(__file__).resolve().parents[1]


class _Falling(Phase):
    """Vacuum fall that fails with ``outcome`` when it drops 1 km (a toy stage)."""

    name = "toy_stage"
    dt = 0.5
    max_duration_s = 100.0

    def __init__(self, outcome: str = "ground_impact", declare: bool = True):
        self.outcome = outcome
        if declare:
            self.emits_outcomes = (outcome,)

    def rhs(self, t, y, ctx, lanes):
        return kinematics_rhs(y, np.zeros((3, lanes.size)))

    def events(self, ctx):
        r0 = float(np.linalg.norm(ctx.params["_r0"]))

        def g_low(t, y, ctx, lanes):
            return np.linalg.norm(y[0:3], axis=0) - (r0 - 1.0e3)

        return (PhaseEvent(Event("low", g_low, direction=-1), "failure", None,
                           outcome=self.outcome, detail="fell 1 km"),)


def _toy_run(phase: Phase, **executive_options):
    spec = load_vehicle("mad")
    inputs = nominal_inputs(spec, 1)
    y0 = np.zeros((7, 1))
    y0[0:3, 0] = [3.39e6 + 10.0e3, 0.0, 0.0]
    ctx = CaseContext(atmosphere=resolve_atmosphere("mars-nominal"),
                      site_elevation_m=inputs.site_mola_km * 1e3, mass_kg=np.ones(1),
                      params={"_r0": y0[0:3, 0]})
    return Executive([phase], recorder=event_record, **executive_options).run(np.zeros(1), y0,
                                                                               ctx)


def test_undeclared_outcome_is_a_build_time_error():
    with pytest.raises(vocab.VocabularyError, match=r"toy_stage.*'crashed_softly'"):
        Executive([_Falling("crashed_softly")], recorder=event_record)
    # the chain builder validates too, before anything flies
    spec = load_vehicle("mad")
    with pytest.raises(vocab.VocabularyError, match=r"toy_stage.*outcome 'crashed_softly'"):
        make_executive(spec, [*build_phases(spec)[:1], _Falling("crashed_softly")])
    # a declared outcome builds and flies to it
    res = _toy_run(_Falling("ground_impact"))
    assert res.outcome[0] == "ground_impact" and res.failure_phase[0] == "toy_stage"


def test_undeclared_event_and_metric_are_build_time_errors():
    class LogsNonsense(Phase):
        name = "nonsense_logger"
        emits_events = ("teleported",)

    class StoresNonsense(Phase):
        name = "nonsense_metric"
        emits_metrics = ("happiness_index",)

    with pytest.raises(vocab.VocabularyError, match=r"nonsense_logger.*event 'teleported'"):
        Executive([LogsNonsense()], recorder=event_record)
    with pytest.raises(vocab.VocabularyError, match=r"nonsense_metric.*'happiness_index'"):
        Executive([StoresNonsense()], recorder=event_record)
    with pytest.raises(vocab.VocabularyError, match="peak events.*'peak_fun'"):
        Executive([], peak_events={"x": "peak_fun"}, recorder=event_record)


def test_emitting_an_outcome_the_phase_did_not_declare_fails_before_flying():
    with pytest.raises(vocab.VocabularyError, match=r"toy_stage.*'ground_impact'.*declare"):
        _toy_run(_Falling("ground_impact", declare=False))


def test_every_built_chain_is_declared():
    for name in ("mad", "pathfinder", "insight"):
        spec = load_vehicle(name)
        make_executive(spec)  # validates
        for phase in build_phases(spec):
            d = phase.declares()
            assert set(d.events) <= set(EVENT_NAMES), phase.name
            assert set(d.outcomes) <= set(OUTCOMES), phase.name


def test_executive_imports_nothing_from_phases():
    tree = ast.parse((ROOT / "edlmc" / "executive.py").read_text())
    mods = [n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
    mods += [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
    assert not [m for m in mods if "phases" in m], mods


def test_readme_and_architecture_list_the_vocabulary():
    readme = (ROOT / "README.md").read_text()
    m = re.search(r"Events use the fixed vocabulary `([^`]*)`", readme)
    assert m is not None
    assert [s.strip() for s in m.group(1).split(",")] == list(EVENT_NAMES)
    listed = re.findall(r"`([a-z_]+)`", readme[m.end(): m.end() + 900])
    assert [o for o in listed if o in OUTCOMES][: len(OUTCOMES)] == list(OUTCOMES)
    arch = (ROOT / "docs" / "architecture.md").read_text()
    events = arch[arch.index("## Events"): arch.index("## Outcomes")]
    assert re.findall(r"`([a-z_]+)`", events)[: len(EVENT_NAMES)] == list(EVENT_NAMES)
    outcomes = arch[arch.index("## Outcomes"): arch.index("## Command line")]
    for o in OUTCOMES:
        assert f"`{o}`" in outcomes, o
    assert "edlmc/vocabulary.py" in events and "edlmc/vocabulary.py" in outcomes


def test_case_table_columns_come_from_the_vocabulary():
    spec = load_vehicle("pathfinder")
    res, _ = run_batch(spec, nominal_inputs(spec, 1), resolve_atmosphere("mars-nominal"))
    df = edlmc.simulation.cases_frame(res)
    want = [f"{e}_{f}" for e in EVENT_NAMES for f in vocab.CASE_EVENT_FIELDS]
    assert [c for c in df.columns if c in want] == want
    # hover_alt_agl_m is both a metric and the hover event's alt_agl_m column: one column
    front = ["outcome", "success", "failure_detail", "validity_flags"]
    assert list(df.columns) == list(dict.fromkeys([*front, *want, *METRIC_NAMES]))
    assert METRIC_NAMES == vocab.names(vocab.CASE_METRICS)


def _attrs_complete(ds: xr.Dataset) -> None:
    for k in ds.variables:
        assert ds[k].attrs.get("units") is not None, k
        assert ds[k].attrs.get("long_name"), k


@pytest.fixture(scope="module")
def mad_campaign(tmp_path_factory):
    from edlmc.campaigns import load_trajectories, run_campaign
    from edlmc.campaigns.spec import load_campaign

    spec, _ = load_campaign("mad-highlands")
    spec = spec.with_overrides(cases=1, site_mola_km=(0.0,), chunk_size=1)
    spec = replace(spec, keep=replace(spec.keep, trajectories_per_site=1, record_every=50))
    out = tmp_path_factory.mktemp("vocab") / "mad"
    run = run_campaign(spec, out=out, workers=0, progress=False)
    assert run.status == "complete"
    return load_trajectories(out)


def test_campaign_trajectories_hold_every_simulate_variable(mad_campaign):
    ds = mad_campaign
    one = edlmc.simulate("mad", site_mola_km=0.0, record_every=50).to_xarray()
    _attrs_complete(one)
    _attrs_complete(ds)
    want = {str(k) for k in one.variables} - {"time"}
    have = {str(k) for k in ds.variables}
    assert "omega_rad_s" in want and "separation_m" in want  # the helicopter flew
    assert want <= have, sorted(want - have)
    assert have - want == {"case", "sample", "t_s", "n_samples", "outcome"}
    # time and the site elevation label the data (issue 15 item 5)
    assert {"time", "site_mola_km"} <= set(one.coords)
    assert {"t_s", "site_mola_km"} <= set(ds.coords)
    assert ds["t_s"].dims == ("case", "sample") and ds["site_mola_km"].dims == ("case",)
    assert {"fpa_deg", "heading_deg", "load_factor_g", "heat_rate_w_cm2"} <= have
    heli = ds["omega_rad_s"].values
    assert np.isfinite(heli).any()


class _Braking(_Falling):
    """The toy fall observing a quantity that is largest at the phase's first state."""

    def observe(self, t, y, ctx, lanes):
        speed = np.linalg.norm(y[3:6], axis=0)
        return {"decel_g": 1.0 - speed / 100.0}


def test_peaks_include_the_first_state_of_a_phase():
    # the integrator observes step ends only; the executive adds each phase's first state, so
    # a peak at a phase start (a command that steps there) is not missed. Starting at rest,
    # the observable's largest value is exactly 1 at t = 0
    res = _toy_run(_Braking(), metric_from_peaks={"peak_decel_g": ("decel_g", 1.0)})
    assert res.outcome[0] == "ground_impact"  # it flew its steps
    assert res.metrics["peak_decel_g"][0] == 1.0
