"""Campaign definition, dispersion distributions and per-case seeding (no physics runs)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats as sps

from edlmc.atmospheres.dispersion import stream_index
from edlmc.campaigns.dispersions import Distribution, input_generators, sample_inputs
from edlmc.campaigns.spec import (
    CASE_ID_STRIDE,
    campaign_from_mapping,
    load_campaign,
    resolve,
)
from edlmc.config import ConfigError

N_DRAWS = 5000
IDS = np.arange(N_DRAWS, dtype=np.int64)


def _check_moments(d: Distribution, x: np.ndarray) -> None:
    mean, sd = d.moments()
    n = x.size
    if sd == 0.0:
        assert np.all(x == mean)
        return
    # mean within 4 standard errors; sd within 4 standard errors of the sample sd
    # (se(s) ~ sd * sqrt((kurtosis - 1) / 4n); kurtosis <= 3 here, so use sd / sqrt(n / 2)).
    assert abs(x.mean() - mean) < 4.0 * sd / math.sqrt(n), (d, x.mean(), mean)
    assert abs(x.std(ddof=1) - sd) < 4.0 * sd / math.sqrt(n / 2.0), (d, x.std(ddof=1), sd)


DISTS = (
    Distribution(dist="normal", mean=-12.5, sd=0.07),
    Distribution(dist="truncated_normal", mean=256.0, sd=1.0, low=253.0, high=259.0),
    Distribution(dist="truncated_normal", mean=90.0, sd=5.0, low=75.0, high=90.0),
    Distribution(dist="uniform", low=8.0, high=11.0),
    Distribution(dist="choice", values=(1.0, 2.0, 5.0), weights=(0.5, 0.3, 0.2)),
    Distribution(dist="constant", value=3.5),
)


@pytest.mark.parametrize("dist", DISTS)
def test_distribution_moments_over_5000_draws(dist):
    x = sample_inputs({"x": dist}, root_seed=11, case_ids=IDS)["x"]
    assert x.shape == (N_DRAWS,)
    _check_moments(dist, x)
    if dist.low is not None:
        assert x.min() >= dist.low and x.max() <= dist.high


def test_truncated_normal_matches_scipy_distribution():
    d = Distribution(dist="truncated_normal", mean=2.0, sd=0.05, low=1.85, high=2.15)
    x = sample_inputs({"t": d}, 3, IDS)["t"]
    a, b = (1.85 - 2.0) / 0.05, (2.15 - 2.0) / 0.05
    ks = sps.kstest(x, sps.truncnorm(a, b, loc=2.0, scale=0.05).cdf)
    assert ks.pvalue > 1e-3


def test_choice_frequencies():
    d = Distribution(dist="choice", values=(8.0, 9.0, 10.0, 11.0))
    x = sample_inputs({"c": d}, 5, IDS)["c"]
    counts = np.array([(x == v).sum() for v in (8.0, 9.0, 10.0, 11.0)])
    assert counts.sum() == N_DRAWS
    assert np.all(np.abs(counts / N_DRAWS - 0.25) < 4 * math.sqrt(0.25 * 0.75 / N_DRAWS))


def test_relative_distribution_and_default_mean():
    d = Distribution(dist="uniform", low=0.98, high=1.02, relative=True).resolved(4.141)
    assert d.low == pytest.approx(0.98 * 4.141) and d.high == pytest.approx(1.02 * 4.141)
    n = Distribution(dist="normal", sd=0.1).resolved(-12.5)
    assert n.mean == -12.5 and n.sd == 0.1
    with pytest.raises(ValueError, match="outside"):
        Distribution(dist="truncated_normal", sd=1.0, low=0.0, high=1.0).resolved(5.0)


def test_seeding_rule_and_independence_from_chunking():
    """Case i, input x: SeedSequence(root, spawn_key=(i, stream_index('input.x')))."""
    d = Distribution(dist="normal", mean=0.0, sd=1.0)
    root = 20201013
    g = np.random.Generator(np.random.PCG64(
        np.random.SeedSequence(root, spawn_key=(17, stream_index("input.helicopter.dt_s")))))
    assert sample_inputs({"helicopter.dt_s": d}, root, [17])["helicopter.dt_s"][0] \
        == g.standard_normal()
    # same values whatever the chunk and whatever other inputs are drawn
    whole = sample_inputs({"a": d, "b": d}, root, np.arange(100))
    part = sample_inputs({"b": d}, root, np.arange(50, 80))
    np.testing.assert_array_equal(whole["b"][50:80], part["b"])
    assert not np.array_equal(whole["a"], whole["b"])  # one stream per input
    assert len(input_generators(root, [1, 2, 3], "a")) == 3


@pytest.mark.parametrize("dist", DISTS, ids=lambda d: d.dist)
def test_inputs_are_each_cases_generator_draw_whatever_the_path(dist):
    # a one-uniform distribution draws from the vectorised PCG64 (edlmc.seeding), the others
    # from the generators: both are the case's own generator, bit for bit
    root, ids = 4242, np.r_[np.arange(300), 2**32 - 1]
    want = dist.sample(input_generators(root, ids, "entry.mass_kg"))
    got = sample_inputs({"entry.mass_kg": dist}, root, ids)["entry.mass_kg"]
    np.testing.assert_array_equal(got, want)


def test_builtin_campaign_resolves_with_documented_entries():
    spec, base = load_campaign("mad-highlands")
    assert base is None
    c = spec.campaign
    assert c.site_mola_km == tuple(float(h) for h in range(-2, 9))
    names = set(spec.dispersions)
    for required in ("entry.fpa_inertial_deg", "entry.speed_inertial_mps", "entry.mass_kg",
                     "aeroshell.cd_scale", "parachute.cd_scale", "parachute.inflation_n",
                     "parachute.deploy_trigger.value", "atmosphere.wind.s_w"):
        assert required in names
    assert spec.atmosphere.density.sigma_F > 0 and spec.atmosphere.density.s_rho > 0
    assert spec.atmosphere.gusts.enabled and spec.atmosphere.wind.S_w > 0
    assert all(d.doc for d in spec.dispersions.values())
    plan = resolve(spec)
    # optional entries are helicopter inputs only, skipped only when the physics lacks them
    assert all(n.startswith("helicopter.") for n in plan.skipped)
    assert all(spec.dispersions[n].optional for n in plan.skipped)
    # every resolved built-in distribution: moments over 5000 draws
    xs = sample_inputs(plan.dispersions, c.root_seed, IDS)
    for name, d in plan.dispersions.items():
        _check_moments(d, xs[name])


def test_case_ids_are_stable_under_more_cases_and_sites():
    spec, _ = load_campaign("mad-highlands")
    small = resolve(spec.with_overrides(cases=3, site_mola_km=(0.0, 5.0)))
    big = resolve(spec.with_overrides(cases=5, site_mola_km=(0.0, 5.0, 6.0)))
    ids_s, sites_s = small.case_table()
    ids_b, _ = big.case_table()
    assert list(ids_s) == [0, 1, 2, CASE_ID_STRIDE, CASE_ID_STRIDE + 1, CASE_ID_STRIDE + 2]
    assert set(ids_s) <= set(ids_b)
    assert list(sites_s) == [0.0, 0.0, 0.0, 5.0, 5.0, 5.0]
    assert list(small.kept_ids()) == [0, 1, CASE_ID_STRIDE, CASE_ID_STRIDE + 1]


def _base(**extra):
    data = {"campaign": {"name": "t", "site_mola_km": [0.0], "cases_per_site": 2}}
    data.update(extra)
    return data


@pytest.mark.parametrize("data, key, text", [
    ({"campaign": {"name": "t", "cases_per_site": 0}}, "campaign.cases_per_site",
     "allowed [1, 1000000]"),
    ({"campaign": {"name": "t", "site_mola_km": [30.0]}}, "campaign.site_mola_km[0]",
     "allowed [-9.0, 22.0] km"),
    ({"campaign": {"name": "t", "chunk_size": 2.5}}, "campaign.chunk_size", "integer"),
    ({"campaign": {"name": "t"}, "bogus": {}}, "bogus", "allowed keys here"),
    (_base(dispersions={"x": {"dist": "normal"}}), "dispersions.x.sd", "required"),
    (_base(dispersions={"x": {"dist": "gamma"}}), "dispersions.x.dist", "allowed"),
    (_base(dispersions={"x": {"dist": "uniform", "low": 2.0, "high": 1.0}}),
     "dispersions.x.low", "must be < high"),
    (_base(dispersions={"x": {"dist": "uniform", "low": 1.0, "high": 2.0, "sd": 1.0}}),
     "dispersions.x.sd", "not a parameter"),
    (_base(dispersions={"x": {"dist": "normal", "sd": -1.0}}), "dispersions.x.sd",
     "allowed [0.0, inf]"),
    (_base(atmosphere={"density": {"s_rho": 5.0}}), "atmosphere.density.s_rho",
     "allowed [0.0, 2.0]"),
    (_base(success={"min_separation_m": -1.0}), "success.min_separation_m", "allowed"),
])
def test_bad_campaign_is_config_error_with_key_and_range(tmp_path, data, key, text):
    with pytest.raises(ConfigError) as ei:
        campaign_from_mapping(data, file="bad.toml")
    assert ei.value.file == "bad.toml"
    assert ei.value.key == key
    assert text in ei.value.message


def test_bad_campaign_file_names_the_file(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text('[campaign]\nname = "t"\ncases_per_site = -3\n')
    with pytest.raises(ConfigError) as ei:
        load_campaign(p)
    assert ei.value.file == str(p) and ei.value.key == "campaign.cases_per_site"
    with pytest.raises(ConfigError, match="built-ins: mad-highlands"):
        load_campaign(tmp_path / "missing.toml")


def test_unknown_input_names_close_matches_and_optional_is_skipped():
    spec = campaign_from_mapping(_base(dispersions={"aeroshell.cd_scal": {"dist": "normal",
                                                                          "sd": 1.0}}))
    with pytest.raises(ConfigError) as ei:
        resolve(spec, label="c.toml")
    assert ei.value.key == "dispersions.aeroshell.cd_scal"
    assert "close matches: aeroshell.cd_scale" in ei.value.message
    assert "\n" not in str(ei.value)
    # a key without its section: the keys ending in that name
    with pytest.raises(ConfigError, match="close matches: helicopter.rotor.cd_mean"):
        resolve(campaign_from_mapping(_base(dispersions={"cd_mean": {"dist": "constant",
                                                                     "value": 0.03}})))
    # an old name: its new one
    with pytest.raises(ConfigError, match=r"renamed: disperse parachute\.cd_scale"):
        resolve(campaign_from_mapping(_base(dispersions={"chute_cd_scale": {
            "dist": "constant", "value": 1.0}})))
    spec = campaign_from_mapping(_base(dispersions={"no_such_param": {
        "dist": "normal", "sd": 1.0, "optional": True}}))
    assert resolve(spec).skipped == ("no_such_param",)


def test_quoted_and_nested_dispersion_keys_name_the_same_input():
    d = {"dist": "uniform", "low": 0.9, "high": 1.1}
    quoted = campaign_from_mapping(_base(dispersions={"aeroshell.cd_scale": d}))
    nested = campaign_from_mapping(_base(dispersions={"aeroshell": {"cd_scale": d}}))
    deep = campaign_from_mapping(_base(dispersions={"helicopter": {"rotor": {"cd_mean": {
        "dist": "constant", "value": 0.03}}}, "entry": {"mass_kg": {"sd": 1.0}}}))
    assert quoted.dispersions == nested.dispersions
    assert list(quoted.dispersions) == ["aeroshell.cd_scale"]
    assert list(deep.dispersions) == ["helicopter.rotor.cd_mean", "entry.mass_kg"]
    assert deep.dispersions["entry.mass_kg"].dist == "normal"  # a leaf without dist
    x = [sample_inputs(resolve(c).dispersions, 5, np.arange(4))["aeroshell.cd_scale"]
         for c in (quoted, nested)]
    np.testing.assert_array_equal(x[0], x[1])
    with pytest.raises(ConfigError, match="named twice") as ei:
        campaign_from_mapping(_base(dispersions={"aeroshell.cd_scale": d,
                                                 "aeroshell": {"cd_scale": d}}), file="c.toml")
    assert ei.value.key == "dispersions.aeroshell.cd_scale"


def test_atmosphere_scale_factor_needs_bounded_nonnegative_distribution():
    spec = campaign_from_mapping(_base(dispersions={"atmosphere.wind.s_w": {
        "dist": "normal", "sd": 0.2}}))
    with pytest.raises(ConfigError, match="bounded"):
        resolve(spec)
    spec = campaign_from_mapping(_base(dispersions={"atmosphere": {"wind": {"S_w": {
        "dist": "uniform", "low": -0.5, "high": 1.0}}}}))
    with pytest.raises(ConfigError, match=">= 0"):
        resolve(spec)


def test_angles_are_given_in_degrees_like_the_vehicle_file():
    spec = campaign_from_mapping(_base(dispersions={"aeroshell.bank_deg": {
        "dist": "uniform", "low": -180.0, "high": 180.0}}))
    plan = resolve(spec)
    ref = plan.refs["aeroshell.bank_deg"]
    assert ref.key == "aeroshell.bank_deg" and ref.unit == "deg"
    assert ref.info is not None and (ref.info.lo, ref.info.hi) == (-180.0, 180.0)
    with pytest.raises(ConfigError):
        resolve(campaign_from_mapping(_base(dispersions={"aeroshell.bank_rad": {
            "dist": "constant", "value": 0.1}})))


def test_success_criteria_go_to_the_physics_or_apply_after_the_run():
    import pandas as pd

    from edlmc.campaigns.dispersions import input_registry
    from edlmc.campaigns.runner import apply_criteria
    from edlmc.campaigns.spec import CRITERIA_PARAMS

    spec, _ = load_campaign("mad-highlands")
    plan = resolve(spec)
    reg = input_registry(plan.vehicle)
    for fname, param in CRITERIA_PARAMS.items():
        if param in reg:
            assert plan.criteria_params[param] == getattr(spec.success, fname)
            assert fname not in plan.posthoc_criteria
        else:
            assert fname in plan.posthoc_criteria
    # a vehicle without helicopter parameters: post-hoc on the metrics
    plain = campaign_from_mapping(_base(campaign={"name": "t", "vehicle": "pathfinder"},
                                        success={"min_hover_agl_m": 50.0,
                                                 "max_ct_sigma": 0.16}))
    p2 = resolve(plain)
    assert p2.criteria_params == {} and set(p2.posthoc_criteria) == {"min_hover_agl_m",
                                                                     "max_ct_sigma"}
    df = pd.DataFrame({"outcome": ["success", "success", "success", "ground_impact"],
                       "success": [True, True, True, False],
                       "failure_detail": ["", "", "", "no hover"],
                       "hover_alt_agl_m": [120.0, 30.0, np.nan, 10.0],
                       "max_ct_sigma": [0.15, 0.15, 0.17, 0.2]})
    out = apply_criteria(df.copy(), p2.spec.success, only=p2.posthoc_criteria)
    assert list(out["outcome"].astype(str)) == ["success", "timeline_short", "rotor_limit",
                                                "ground_impact"]
    assert list(out["success"]) == [True, False, False, False]
    assert out.loc[1, "failure_detail"].startswith("campaign criterion min_hover_agl_m")
    assert out.loc[3, "failure_detail"] == "no hover"      # physics failures untouched
    if "helicopter.limits.min_separation_m" in reg:
        clash = campaign_from_mapping(_base(
            success={"min_separation_m": 10.0},
            dispersions={"helicopter.limits.min_separation_m": {"dist": "uniform", "low": 5.0,
                                                                "high": 15.0}}))
        with pytest.raises(ConfigError, match="keep one"):
            resolve(clash)
