"""Campaign runs: determinism across chunking and workers, resume, faults, an external dask
cluster, read-back of the applied inputs, the output directory and the CLI.

The physics is real but small: a light test vehicle (MAD entry and parachute, no helicopter,
coarse steps) and 2 sites x 5 cases, so each run costs a few seconds.
"""

from __future__ import annotations

import io
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import typer
import xarray as xr
from _procs import stop_processes
from typer.testing import CliRunner

from edlmc.atmospheres.dispersion import realize_cases
from edlmc.campaigns import load_cases, load_manifest, load_trajectories, run_campaign
from edlmc.campaigns import runner as runner_mod
from edlmc.campaigns.cli import campaign_app
from edlmc.campaigns.runner import make_chunks, simulate_chunk
from edlmc.campaigns.spec import CASE_ID_STRIDE, load_campaign, resolve
from edlmc.campaigns.store import CampaignStore, parquet_manifest
from edlmc.config import ConfigError
from edlmc.simulation import cases_frame, nominal_inputs, run_batch

VEHICLE = """
[vehicle]
name = "mad-light"
description = "test vehicle: MAD entry and parachute, no helicopter, coarse steps"
[site]
lat_deg = 18.44
lon_deg = 77.45
mola_km = 0.0
[entry]
mass_kg = 256.0
altitude_m = 126010.0
speed_inertial_mps = 7300.0
fpa_inertial_deg = -12.5
lat_deg = 18.10
lon_deg = 66.08
azimuth_deg = 86.4
[aeroshell]
diameter_m = 2.65
nose_radius_m = 0.6638
[parachute]
diameter_m = 14.0
inflation_n = 9.0
[parachute.deploy_trigger]
kind = "mach"
value = 2.0
[heatshield]
mass_kg = 70.0
[backshell]
mass_kg = 145.0
payload_mass_kg = 4.141
extra_mass_kg = 36.859
[integration]
dt_entry_s = 0.5
dt_chute_s = 0.05
dt_terminal_s = 1.0
"""

CAMPAIGN = """
[campaign]
name = "test-small"
vehicle = "light.toml"
site_mola_km = [0.0, 4.0]
cases_per_site = 5
root_seed = 7
chunk_size = 7
[atmosphere.density]
sigma_F = 0.10
[atmosphere.wind]
psi_sigma_deg = 30.0
[atmosphere.gusts]
enabled = true
[dispersions.entry.fpa_inertial_deg]
dist = "normal"
sd = 0.3
[dispersions.entry.mass_kg]
dist = "truncated_normal"
sd = 2.0
low = 250.0
high = 262.0
[dispersions."parachute.cd_scale"]
dist = "uniform"
low = 0.9
high = 1.1
[dispersions.aeroshell.bank_deg]
dist = "uniform"
low = -180.0
high = 180.0
[dispersions.aeroshell.lift_to_drag]
dist = "uniform"
low = 0.0
high = 0.04
[dispersions.parachute.inflation_n]
dist = "choice"
values = [8.0, 9.0, 10.0, 11.0]
[dispersions.atmosphere.wind.s_w]
dist = "uniform"
low = 0.5
high = 1.5
[dispersions.helicopter.not_in_this_vehicle]
dist = "normal"
sd = 1.0
optional = true
[keep]
trajectories_per_site = 1
record_every = 20
"""

N_CASES = 10


@pytest.fixture(scope="module")
def ref_dir(camp, tmp_path_factory) -> Path:
    """The reference run: in-process, chunk size 7 (chunks of 7 and 3 cases)."""
    out = tmp_path_factory.mktemp("runs") / "ref"
    r = run_campaign(camp, out=out, workers=0, progress=False)
    assert r.status == "complete" and r.n_done == N_CASES and r.computed == N_CASES
    assert r.skipped_dispersions == ("helicopter.not_in_this_vehicle",)
    return out


@pytest.fixture(scope="module")
def ref(ref_dir) -> pd.DataFrame:
    return load_cases(ref_dir)


def _same(a: pd.DataFrame, b: pd.DataFrame) -> None:
    a = a.sort_values("case_id").reset_index(drop=True)
    b = b.sort_values("case_id").reset_index(drop=True)
    pd.testing.assert_frame_equal(a, b, check_exact=True)  # NaN == NaN here


def test_reference_output_directory(ref_dir, ref):
    assert sorted(p.name for p in ref_dir.iterdir()) == [
        "cases", "feasibility.parquet", "footprint.geojson", "footprint.kml", "manifest.json",
        "trajectories.nc"]
    assert sorted(p.name for p in (ref_dir / "cases").iterdir()) == [
        "part-000000.parquet", "part-000001.parquet"]
    cases = pd.read_parquet(ref_dir / "cases")
    assert len(cases) == N_CASES and cases["case_id"].is_unique
    assert sorted(cases["case_id"]) == [0, 1, 2, 3, 4, *(CASE_ID_STRIDE + np.arange(5))]
    assert cases["case_id"].dtype == np.int64
    assert isinstance(cases["outcome"].dtype, pd.CategoricalDtype)
    for col in ("site_mola_km", "in_entry.fpa_inertial_deg", "in_entry.mass_kg",
                "in_aeroshell.bank_deg", "in_parachute.cd_scale", "in_atmosphere.wind.s_w",
                "in_atm_F", "in_atm_psi_deg", "in_atm_rho_ratio_2km_agl",
                "outcome", "success", "failure_detail", "chute_deploy_mach",
                "chute_deploy_q_pa", "touchdown_t_s", "peak_decel_g", "downrange_km"):
        assert col in cases, col
    assert "in_helicopter.not_in_this_vehicle" not in cases
    assert cases["in_entry.mass_kg"].between(250.0, 262.0).all()
    assert set(cases["in_parachute.inflation_n"]) <= {8.0, 9.0, 10.0, 11.0}
    # manifest, also in the Parquet key-value metadata
    m = load_manifest(ref_dir)
    assert m["status"] == "complete" and m["root_seed"] == 7 and m["n_chunks"] == 2
    assert [c["status"] for c in m["chunks"]] == ["done", "done"]
    # chunks interleave the sites (case 0 of each site, case 1 of each site, ...): chunk 0 of
    # 7 holds cases 0-3 of site 0 and 0-2 of site 1
    assert m["chunks"][0]["case_ranges"] == [[0, 4], [CASE_ID_STRIDE, CASE_ID_STRIDE + 3]]
    assert m["chunks"][1]["case_ranges"] == [[4, 5], [CASE_ID_STRIDE + 3, CASE_ID_STRIDE + 5]]
    pm = parquet_manifest(ref_dir / "cases" / "part-000001.parquet")
    assert pm["spec_hash"] == m["spec_hash"] and pm["chunk"] == 1
    assert pm["as_run"]["campaign"]["campaign"]["name"] == "test-small"
    # feasibility table
    feas = pd.read_parquet(ref_dir / "feasibility.parquet")
    assert list(feas["site_mola_km"]) == [0.0, 4.0] and list(feas["n"]) == [5, 5]
    assert (feas["n_success"] == ref.groupby("site_mola_km")["success"].sum().values).all()
    assert "elevation_limits" in parquet_manifest(ref_dir / "feasibility.parquet")
    # trajectories of the kept cases (lowest case id of each site)
    with xr.open_dataset(ref_dir / "trajectories.nc") as ds:
        assert ds.sizes["case"] == 2 and list(ds["case"].values) == [0, CASE_ID_STRIDE]
        assert {"t_s", "alt_agl_m", "mach", "q_pa", "phase", "n_samples"} <= set(ds.variables)
        n0 = int(ds["n_samples"][0])
        assert np.all(np.diff(ds["t_s"].values[0, :n0]) >= 0)  # phase ends repeat
        assert list(ds["outcome"].values) == list(ref.set_index("case_id").loc[
            [0, CASE_ID_STRIDE], "outcome"].astype(str))
    assert load_trajectories(ref_dir).sizes["case"] == 2


def test_determinism_chunk_size_50_via_cli(camp, ref, tmp_path):
    app = typer.Typer()
    app.add_typer(campaign_app, name="campaign")
    out = tmp_path / "c50"
    r = CliRunner().invoke(app, ["campaign", "run", str(camp), "--out", str(out),
                                 "--workers", "0", "--chunk-size", "50", "--quiet"])
    assert r.exit_code == 0, r.output
    assert "complete: 10/10 cases" in r.output
    assert len(list((out / "cases").glob("part-*.parquet"))) == 1
    _same(load_cases(out), ref)
    # summary --json prints the feasibility rows
    s = CliRunner().invoke(app, ["campaign", "summary", str(out), "--json"])
    assert s.exit_code == 0, s.output
    rows = json.loads(s.output)
    assert [row["site_mola_km"] for row in rows] == [0.0, 4.0]
    assert {"n", "n_success", "p_success", "ci_low", "ci_high", "n_ground_impact"} <= set(rows[0])
    t = CliRunner().invoke(app, ["campaign", "summary", str(out)])
    assert t.exit_code == 0 and "highest elevation" in t.output


def test_determinism_two_local_workers(camp, ref, tmp_path):
    out = tmp_path / "w2"
    err = io.StringIO()
    r = run_campaign(camp, out=out, workers=2, stream=err)
    assert r.status == "complete", err.getvalue()
    assert "cases/s" in err.getvalue() and "ETA" in err.getvalue()
    _same(load_cases(out), ref)


def test_local_workers_keep_glibc_allocator_defaults():
    # dask's nanny default MALLOC_TRIM_THRESHOLD_=65536 made every large numpy temporary an
    # mmap/munmap pair: a chunk flew 1.7x slower in a worker than in-process
    from edlmc.campaigns.executor import start_local_cluster

    cluster, client = start_local_cluster(1)
    try:
        env = client.run(lambda: os.environ.get("MALLOC_TRIM_THRESHOLD_"))
        assert list(env.values()) == [os.environ.get("MALLOC_TRIM_THRESHOLD_")]
        # the nanny's other defaults are kept
        threads = client.run(lambda: os.environ.get("OMP_NUM_THREADS"))
        assert list(threads.values()) == [os.environ.get("OMP_NUM_THREADS", "1")]
    finally:
        client.close()
        cluster.close()


def test_local_cluster_housekeeping_is_rare():
    # with dask's defaults a worker's event loop (the 10 ms profiler, the 20 ms tick, the
    # monitors) took 1.6 s of the GIL from an 18 s chunk; edlmc's local cluster turns the
    # profiler off and makes the rest rarer, in the workers and in the campaign process
    import dask

    from edlmc.campaigns.executor import CLUSTER_CONFIG, start_local_cluster

    def housekeeping(dask_worker):
        import gc

        w = dask_worker
        return {"profile": "profile" in w.periodic_callbacks, "tick_s": w._tick_interval,
                # the preload froze the imported modules' objects out of full collections
                "frozen": gc.get_freeze_count() > 50_000,
                "memory_monitor_ms": w.periodic_callbacks["memory_monitor"].callback_time,
                **{k: dask.config.get(k) for k in CLUSTER_CONFIG}}

    def distributed_log_level():
        import logging

        return logging.getLogger("distributed").level

    cluster, client = start_local_cluster(1)
    try:
        (seen,) = client.run(housekeeping).values()
        assert seen == {"profile": False, "tick_s": 1.0, "frozen": True,
                        "memory_monitor_ms": 1000.0, **CLUSTER_CONFIG}
        assert cluster.scheduler._tick_interval == 1.0
        # closing: the workers' distributed log lines are off first (a heartbeat meeting the
        # closed scheduler logged an ERROR traceback on the user's stderr once)
        import logging

        from edlmc.campaigns.executor import _quiet_workers

        assert list(client.run(distributed_log_level).values()) != [logging.CRITICAL]
        _quiet_workers(client)
        assert list(client.run(distributed_log_level).values()) == [logging.CRITICAL]
    finally:
        client.close()
        cluster.close()
    # the settings held only while the cluster was built
    assert dask.config.get("distributed.worker.profile.enabled") is True


def test_interrupt_then_resume(camp, ref, tmp_path):
    out = tmp_path / "resume"
    with pytest.raises(KeyboardInterrupt):
        run_campaign(camp, out=out, workers=0, chunk_size=3, progress=False, interrupt_after=2)
    m = load_manifest(out)
    assert m["status"] == "interrupted" and m["n_chunks"] == 4
    assert [c["status"] for c in m["chunks"]] == ["done", "done", "pending", "pending"]
    assert len(load_cases(out)) == 6
    # no overwrite without --resume/--force; a different campaign cannot resume
    with pytest.raises(ConfigError, match="--resume"):
        run_campaign(camp, out=out, workers=0, progress=False)
    with pytest.raises(ConfigError, match="different campaign"):
        run_campaign(camp, out=out, workers=0, seed=8, resume=True, progress=False)
    # a finished chunk that holds other cases than this edlmc's layout (a run begun with
    # another chunk layout) is refused, not silently mixed
    other = tmp_path / "other-layout"
    shutil.copytree(out, other)
    mo = json.loads((other / "manifest.json").read_text())
    mo["chunks"][0]["case_ranges"] = [[0, 3]]
    (other / "manifest.json").write_text(json.dumps(mo))
    with pytest.raises(ConfigError, match="chunk layout"):
        run_campaign(camp, out=other, workers=0, resume=True, progress=False)
    r = run_campaign(camp, out=out, workers=0, resume=True, progress=False)
    assert r.status == "complete" and r.computed == 4      # only the missing chunks
    done = load_cases(out)
    assert done["case_id"].is_unique and len(done) == N_CASES
    _same(done, ref)
    with xr.open_dataset(out / "trajectories.nc") as ds:
        assert list(ds["case"].values) == [0, CASE_ID_STRIDE]
    # resuming a complete campaign computes nothing and keeps the trajectories
    r = run_campaign(camp, out=out, workers=0, resume=True, progress=False)
    assert r.computed == 0 and r.status == "complete"
    assert load_trajectories(out).sizes["case"] == 2


def test_failing_chunk_is_reported_and_others_finish(camp, ref, tmp_path):
    out = tmp_path / "fault"
    err = io.StringIO()
    r = run_campaign(camp, out=out, workers=0, stream=err, fail_chunks={0})
    assert r.status == "incomplete" and r.computed == 3
    assert r.errors[0]["chunk"] == 0
    assert r.errors[0]["case_ids"] == f"0-3, {CASE_ID_STRIDE}-{CASE_ID_STRIDE + 2}"
    assert "chunk 0 failed (case ids 0-3, 1000000-1000002)" in err.getvalue()
    assert "forced failure" in err.getvalue()
    m = load_manifest(out)
    assert m["status"] == "incomplete" and m["chunks"][0]["status"] == "error"
    part = load_cases(out)
    _same(part, ref[ref["case_id"].isin(part["case_id"])])
    r = run_campaign(camp, out=out, workers=0, resume=True, progress=False)
    assert r.status == "complete" and r.computed == 7
    _same(load_cases(out), ref)


def scheduler_address(sched_file: Path, proc: subprocess.Popen, timeout_s: float = 60.0) -> str:
    """The address in a `dask scheduler --scheduler-file` once the file is whole: the
    scheduler writes it in place, so it can exist before it parses."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        assert proc.poll() is None, f"the scheduler exited with code {proc.returncode}"
        try:
            return str(json.loads(sched_file.read_text())["address"])
        except (FileNotFoundError, json.JSONDecodeError, KeyError):
            time.sleep(0.05)
    raise AssertionError(f"no scheduler address in {sched_file} after {timeout_s:.0f} s")


def test_external_dask_scheduler_and_worker(camp, ref, tmp_path):
    """A real `dask scheduler` + `dask worker` on loopback; one chunk forced to raise on the
    worker is reported, the other comes back identical to the in-process run."""
    dask_cli = Path(sys.executable).with_name("dask")
    sched_file = tmp_path / "scheduler.json"
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    procs = [subprocess.Popen([str(dask_cli), "scheduler", "--host", "127.0.0.1", "--port", "0",
                               "--no-dashboard", "--scheduler-file", str(sched_file)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)]
    try:
        address = scheduler_address(sched_file, procs[0])
        assert address.startswith("tcp://127.0.0.1:")
        procs.append(subprocess.Popen(
            [str(dask_cli), "worker", address, "--nthreads", "1", "--nworkers", "1",
             "--no-dashboard", "--host", "127.0.0.1"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env))
        err = io.StringIO()
        r = run_campaign(camp, out=tmp_path / "ext", scheduler=address, stream=err,
                         fail_chunks={1})
        assert r.status == "incomplete" and r.computed == 7, err.getvalue()
        assert r.errors[0]["chunk"] == 1 and "forced failure" in r.errors[0]["error"]
        got = load_cases(tmp_path / "ext")
        _same(got, ref[ref["case_id"].isin(got["case_id"])])
        with pytest.raises(ConfigError, match="either --workers or --scheduler"):
            run_campaign(camp, out=tmp_path / "x", scheduler=address, workers=2)
    finally:
        stop_processes(procs)


def test_in_columns_reproduce_the_case(camp, ref):
    """Rebuilding one case from its in_ columns alone gives the same results bit for bit."""
    spec, base_dir = load_campaign(camp)
    plan = resolve(spec, base_dir)
    row = ref[ref["case_id"] == CASE_ID_STRIDE + 3].iloc[0]
    v = plan.vehicle
    inp = nominal_inputs(v, 1, site_mola_km=float(row["site_mola_km"]))
    for name in ("entry.fpa_inertial_deg", "entry.mass_kg", "parachute.cd_scale",
                 "aeroshell.lift_to_drag", "parachute.inflation_n", "aeroshell.bank_deg"):
        inp.params[name] = np.array([row[f"in_{name}"]])
    a = spec.atmosphere
    atm, sc = realize_cases(plan.base_atmosphere, 7, [CASE_ID_STRIDE + 3], density=a.density,
                            wind=a.wind, gusts=a.gusts,
                            site_elevation_m=inp.site_mola_km * 1e3,
                            overrides={"s_w": [row["in_atmosphere.wind.s_w"]]})
    assert sc["atm_F"][0] == row["in_atm_F"]
    res, _ = run_batch(v, inp, atm)
    one = cases_frame(res, inp).iloc[0]
    for col in ("chute_deploy_t_s", "chute_deploy_mach", "chute_deploy_q_pa", "peak_decel_g",
                "terminal_speed_mps", "downrange_km", "touchdown_t_s"):
        assert one[col] == row[col] or (np.isnan(one[col]) and np.isnan(row[col])), col
    assert one["outcome"] == row["outcome"]


def test_in_columns_are_read_back_not_echoed(camp, monkeypatch):
    """If the batch that runs differs from what was sampled, in_ shows what ran."""
    spec, base_dir = load_campaign(camp)
    plan = resolve(spec.with_overrides(cases=2, site_mola_km=(4.0,)), base_dir)
    real = runner_mod.run_batch

    def clamping_run_batch(vehicle, inputs, atmosphere, **kw):
        inputs.params["parachute.cd_scale"] = np.full(inputs.site_mola_km.size, 0.95)
        return real(vehicle, inputs, atmosphere, **kw)

    monkeypatch.setattr(runner_mod, "run_batch", clamping_run_batch)
    task = make_chunks(plan)[0]
    r = simulate_chunk(plan, task)
    assert list(r.cases["in_parachute.cd_scale"]) == [0.95, 0.95]
    sampled = runner_mod.sample_inputs(plan.dispersions, 7, task.case_ids)["parachute.cd_scale"]
    assert not np.any(sampled == 0.95)
    np.testing.assert_array_equal(r.cases["in_entry.fpa_inertial_deg"],
                                  runner_mod.sample_inputs(plan.dispersions, 7, task.case_ids)
                                  ["entry.fpa_inertial_deg"])


def test_force_and_refusals(camp, tmp_path):
    other = tmp_path / "not-a-campaign"
    other.mkdir()
    (other / "precious.txt").write_text("keep me")
    with pytest.raises(ConfigError, match="--force"):
        run_campaign(camp, out=other, workers=0, progress=False)
    with pytest.raises(ConfigError, match="refusing to delete"):
        CampaignStore(other).prepare(resume=False, force=True)
    assert (other / "precious.txt").exists()
    fake = tmp_path / "old-campaign"
    (fake / "cases").mkdir(parents=True)
    (fake / "manifest.json").write_text('{"format": "edlmc-campaign/1"}')
    assert CampaignStore(fake).prepare(resume=False, force=True) is None
    assert sorted(p.name for p in fake.iterdir()) == ["cases"]


def test_cli_errors_are_one_line_exit_2(tmp_path):
    from edlmc.cli import user_errors  # noqa: F401 - the decorator the sub-app uses

    app = typer.Typer()
    app.add_typer(campaign_app, name="campaign")
    bad = tmp_path / "bad.toml"
    bad.write_text('[campaign]\nname = "b"\ncases_per_site = 0\n')
    r = CliRunner().invoke(app, ["campaign", "run", str(bad), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2
    assert "campaign.cases_per_site" in r.output and "allowed [1, 1000000]" in r.output
    r = CliRunner().invoke(app, ["campaign", "run", "mad-highlands", "--site-mola-km", "a,b",
                                 "--out", str(tmp_path / "o2")])
    assert r.exit_code == 2 and "--site-mola-km" in r.output
    r = CliRunner().invoke(app, ["campaign", "summary", str(tmp_path / "nothing")])
    assert r.exit_code == 2 and "no case results" in r.output


def test_chunks_are_as_large_as_chunk_size_and_as_many_as_the_workers(camp):
    """A chunk holds ``chunk_size`` cases unless that would leave a worker idle: then the
    cases split evenly over the workers (every case still in exactly one chunk)."""
    assert runner_mod.chunk_cases(5000, 9999, 2) == 5000
    assert runner_mod.chunk_cases(5000, 2200, 2) == 1100
    assert runner_mod.chunk_cases(1000, 2200, 2) == 1000
    assert runner_mod.chunk_cases(50, 3, 8) == 1
    assert runner_mod.chunk_cases(50, 120, 1) == 50
    spec, base_dir = load_campaign(camp)
    plan = resolve(spec.with_overrides(cases=9, site_mola_km=(0.0, 4.0), chunk_size=50),
                   base_dir)
    one = make_chunks(plan)
    two = make_chunks(plan, workers=2)
    assert [t.n for t in one] == [18] and [t.n for t in two] == [9, 9]
    ids = np.sort(np.concatenate([t.case_ids for t in two]))
    np.testing.assert_array_equal(ids, np.sort(one[0].case_ids))
