"""edlmc benchmarks (run by ``make bench``; never part of the test suite).

Sections (all by default; ``BENCH_ONLY=chain,e2e,profile,campaign,memory,trade`` picks some):

* ``chain``: what a user compares us with: the same chain (MAD without its helicopter, entry
  → DGB → jettison → ground) in edlmc on ``BENCH_CHAIN_CASES`` (2,000) dispersed cases and in
  the hand-written one-case-at-a-time ``solve_ivp`` script ``benchmarks/scipy_chain.py``
  (RK45, rtol 1e-6), same process; prints both per-case times and the ratio.

* ``e2e``: entry interface → hover per-case time of the batch path (RK4 and adaptive
  Dormand–Prince phases) on ``BENCH_BATCH`` (10,000) cases against the scipy ``solve_ivp``
  DOP853 reference (rtol 1e-10) on ``BENCH_REF`` (20) cases of the same model, same run;
  prints the ratio.
* ``profile``: where the time of one ``mad-highlands`` campaign chunk (``BENCH_PROFILE_CASES``,
  1,000 cases, one process) goes, per phase (steps, right-hand-side calls, lane evaluations,
  wall time) and per model (cProfile time grouped by module), written to
  ``BENCH_OUT/profile.txt`` (default ``runs/bench``).
* ``campaign``: throughput (cases/s) of a ``BENCH_CAMPAIGN_CASES`` (10,000) case
  ``mad-highlands`` campaign with 1 and with 2 dask workers (the campaign's own chunking:
  at most ``chunk_size`` = 5,000 cases, split evenly over the workers; ``BENCH_CHUNK`` sets
  another ``chunk_size``), the 2-worker run repeated to ``BENCH_REPEAT`` (3) runs for the
  run-to-run spread, and the 2-worker scaling efficiency (speed-up / 2); the first 2-worker
  run is kept in ``BENCH_OUT/mad-highlands-<cases>`` (``edlmc campaign summary`` reads it).
* ``memory``: peak resident memory (campaign process + dask workers, sampled every 0.5 s) of a
  ``BENCH_MEMORY_CASES`` (100,000) case campaign with 2 workers, against the 10,000-case run:
  bounded by the chunk size, not the number of cases.

* ``trade``: the built-in ``mad-design`` trade with 2 workers: wall time, cases, the answer.

Sizes can be reduced for a quick look, e.g. ``BENCH_BATCH=1000 BENCH_REF=2``.
"""

from __future__ import annotations

import cProfile
import io
import os
import platform
import pstats
import shutil
import tempfile
import threading
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import psutil

from edlmc import simulation
from edlmc.campaigns import run_campaign
from edlmc.campaigns import runner as campaign_runner
from edlmc.campaigns.spec import load_campaign, resolve
from edlmc.vehicles import load_vehicle

N_BATCH = int(os.environ.get("BENCH_BATCH", "10000"))
N_REF = int(os.environ.get("BENCH_REF", "20"))
N_PROFILE = int(os.environ.get("BENCH_PROFILE_CASES", "1000"))
N_CAMPAIGN = int(os.environ.get("BENCH_CAMPAIGN_CASES", "10000"))
N_MEMORY = int(os.environ.get("BENCH_MEMORY_CASES", "100000"))
REPEAT = int(os.environ.get("BENCH_REPEAT", "3"))
OUT = Path(os.environ.get("BENCH_OUT", "runs/bench"))
SECTIONS = [s.strip() for s in os.environ.get("BENCH_ONLY",
                                              "chain,e2e,profile,campaign,memory,trade"
                                              ).split(",")]
CAMPAIGN = "mad-highlands"
CHUNK = int(os.environ.get("BENCH_CHUNK", str(load_campaign(CAMPAIGN)[0].campaign.chunk_size)))


def _inputs(vehicle, n: int):
    inputs = simulation.nominal_inputs(vehicle, n, site_mola_km=5.0)
    # spread the entry flight-path angle over the paper's corridor so lanes finish at
    # different times, as they do in a campaign
    inputs.params["entry.fpa_inertial_deg"] = np.linspace(-14.5, -11.0, n)
    return inputs


def bench_end_to_end() -> None:
    vehicle = load_vehicle("mad")
    atm = simulation.resolve_atmosphere("mars-nominal")
    t0 = time.perf_counter()
    res, _ = simulation.run_batch(vehicle, _inputs(vehicle, N_BATCH), atm)
    t_batch = time.perf_counter() - t0
    t0 = time.perf_counter()
    simulation.run_batch(vehicle, _inputs(vehicle, N_REF), atm, integrator="reference")
    t_ref = time.perf_counter() - t0
    per_batch, per_ref = t_batch / N_BATCH, t_ref / N_REF
    hovered = int(np.isfinite(res.events.get("hover", {}).get("t_s", np.full(1, np.nan))).sum())
    print("end to end (mad over +5 km MOLA, FPA -14.5..-11 deg, entry interface to hover, "
          "one process):")
    print(f"  batch edlmc    {N_BATCH:7d} cases  {t_batch:8.2f} s  {1e3 * per_batch:8.3f} ms/case"
          f"  {N_BATCH / t_batch:8.1f} cases/s  ({hovered} reach hover)")
    print(f"  solve_ivp ref  {N_REF:7d} cases  {t_ref:8.2f} s  {1e3 * per_ref:8.1f} ms/case")
    print(f"  ratio (reference per-case time / batch per-case time): {per_ref / per_batch:.0f}x")


def _chunk_task(n: int):
    spec, base = load_campaign(CAMPAIGN)
    plan = resolve(spec, base)
    ids, sites = plan.case_table()
    sel = np.linspace(0, ids.size - 1, n).astype(int)  # every elevation, like a real chunk
    return plan, campaign_runner.ChunkTask(0, ids[sel], sites[sel], np.zeros(n, dtype=bool))


def bench_profile() -> None:
    plan, task = _chunk_task(N_PROFILE)
    inputs, atm, _ = campaign_runner.build_chunk_inputs(plan, task)
    t0 = time.perf_counter()
    campaign_runner.build_chunk_inputs(plan, task)
    t_inputs = time.perf_counter() - t0
    prof = cProfile.Profile()
    t0 = time.perf_counter()
    prof.enable()
    res, _ = simulation.run_batch(plan.vehicle, inputs, atm)
    prof.disable()
    t_run = time.perf_counter() - t0
    # a second, unprofiled run gives the per-phase wall times without profiler overhead
    t0 = time.perf_counter()
    res, _ = simulation.run_batch(plan.vehicle, inputs, atm)
    t_plain = time.perf_counter() - t0

    lines = [f"edlmc profile: one {CAMPAIGN} chunk of {task.n} cases (all elevations), "
             f"one process, {platform.processor() or platform.machine()}",
             f"inputs + dispersed atmospheres: {t_inputs:.2f} s; flight: {t_plain:.2f} s "
             f"({1e3 * t_plain / task.n:.1f} ms/case; {t_run:.2f} s under cProfile)", "",
             "per phase (unprofiled run):",
             f"  {'phase':14s} {'dt [s]':>7s} {'lanes':>6s} {'steps':>6s} {'rhs calls':>9s} "
             f"{'lane evals':>11s} {'wall [s]':>8s} {'share':>6s} {'us/lane-eval':>12s}"]
    for p in res.phase_stats:
        lines.append(f"  {p['phase']:14s} {p['dt_s']:7.3f} {p['lanes']:6d} {p['steps']:6d} "
                     f"{p['rhs_calls']:9d} {p['rhs_lane_evals']:11d} {p['wall_s']:8.2f} "
                     f"{100 * p['wall_s'] / t_plain:5.1f}% "
                     f"{1e6 * p['wall_s'] / max(p['rhs_lane_evals'], 1):12.2f}")
    st = pstats.Stats(prof)
    by_module: dict[str, float] = defaultdict(float)
    total = 0.0
    for (file, _, _), (_, _, tottime, _, _) in st.stats.items():  # type: ignore[attr-defined]
        total += tottime
        if "/edlmc/" in file:
            key = "edlmc/" + file.split("/edlmc/", 1)[1]
        elif "numpy" in file:
            key = "numpy (python-level wrappers)"
        elif file == "~":
            key = "built-ins (numpy C functions, ufunc methods)"
        else:
            key = "other"
        by_module[key] += tottime
    lines += ["", "per model (cProfile self time grouped by module):"]
    for key, tt in sorted(by_module.items(), key=lambda kv: -kv[1]):
        lines.append(f"  {key:52s} {tt:7.2f} s  {100 * tt / total:5.1f}%")
    buf = io.StringIO()
    pstats.Stats(prof, stream=buf).sort_stats("tottime").print_stats(30)
    lines += ["", "top functions by self time:", buf.getvalue()]
    OUT.mkdir(parents=True, exist_ok=True)
    path = OUT / "profile.txt"
    path.write_text("\n".join(lines))
    print(f"profile of a {task.n}-case {CAMPAIGN} chunk -> {path}")
    for line in lines[1:5 + len(res.phase_stats)]:
        print("  " + line)


class _PeakRSS:
    """Peak resident memory of this process plus its children (dask workers), sampled."""

    def __init__(self, every_s: float = 0.5):
        self.every_s = every_s
        self.peak = 0
        self.peak_worker = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _sample(self) -> None:
        me = psutil.Process()
        total = me.memory_info().rss
        for child in me.children(recursive=True):
            try:
                rss = child.memory_info().rss
            except psutil.Error:
                continue
            total += rss
            self.peak_worker = max(self.peak_worker, rss)
        self.peak = max(self.peak, total)

    def _run(self) -> None:
        while not self._stop.is_set():
            self._sample()
            self._stop.wait(self.every_s)

    def __enter__(self) -> _PeakRSS:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()


def _campaign(n_cases: int, workers: int, keep: Path | None = None
              ) -> tuple[float, float, _PeakRSS]:
    """Run the campaign into a temporary directory (or ``keep``, left for inspection)."""
    spec, _ = load_campaign(CAMPAIGN)
    per_site = max(1, n_cases // len(spec.campaign.site_mola_km))
    out = keep if keep is not None else Path(tempfile.mkdtemp(prefix="edlmc-bench-"))
    try:
        with _PeakRSS() as mem:
            r = run_campaign(CAMPAIGN, out=out, cases=per_site, workers=workers,
                             chunk_size=CHUNK, force=True, progress=False)
        return r.wall_s, r.n_done / r.wall_s, mem
    finally:
        if keep is None:
            shutil.rmtree(out, ignore_errors=True)


def bench_campaign() -> dict[int, tuple[float, float, _PeakRSS]]:
    keep = OUT / f"{CAMPAIGN}-{N_CAMPAIGN}"  # the 2-worker run is kept (its results)
    runs = {w: _campaign(N_CAMPAIGN, w, keep if w == 2 else None) for w in (1, 2)}
    # run-to-run spread of the 2-worker figure (same code, same inputs, same machine)
    again = [runs[2][0]] + [_campaign(N_CAMPAIGN, 2)[0] for _ in range(REPEAT - 1)]
    n = N_CAMPAIGN - N_CAMPAIGN % 11
    print(f"campaign throughput ({CAMPAIGN}, {n} cases, chunk_size {CHUNK}, dask local "
          f"cluster):")
    for w, (wall, rate, mem) in runs.items():
        print(f"  {w} worker{'s' if w > 1 else ' '}  {wall:8.1f} s  {rate:7.1f} cases/s  "
              f"peak RSS {mem.peak / 2**20:7.0f} MiB (largest worker {mem.peak_worker / 2**20:.0f}"
              f" MiB)")
    if len(again) > 1:
        print(f"  2 workers, {len(again)} runs: " + ", ".join(f"{w:.1f}" for w in again)
              + f" s (min {min(again):.1f}, median {float(np.median(again)):.1f}, "
              f"max {max(again):.1f})")
    eff = runs[2][1] / runs[1][1] / 2.0
    print(f"  2-worker speed-up {runs[2][1] / runs[1][1]:.2f}x, scaling efficiency "
          f"{100 * eff:.0f} %; the 2-worker run is kept in {keep}")
    return runs


def bench_memory(ref: dict[int, tuple[float, float, _PeakRSS]] | None) -> None:
    wall, rate, mem = _campaign(N_MEMORY, 2)
    print(f"peak memory ({CAMPAIGN}, {N_MEMORY - N_MEMORY % 11} cases, chunk_size {CHUNK}, "
          f"2 workers): {mem.peak / 2**20:.0f} MiB total, largest worker "
          f"{mem.peak_worker / 2**20:.0f} MiB ({wall:.0f} s, {rate:.1f} cases/s)")
    if ref is not None:
        print(f"  vs the {N_CAMPAIGN}-case run: {ref[2][2].peak / 2**20:.0f} MiB total, "
              f"ratio {mem.peak / ref[2][2].peak:.2f} for {N_MEMORY / N_CAMPAIGN:.0f}x the cases")


N_CHAIN = int(os.environ.get("BENCH_CHAIN_CASES", "2000"))
N_CHAIN_SCRIPT = int(os.environ.get("BENCH_CHAIN_SCRIPT_CASES", "200"))


def bench_same_chain() -> None:
    """edlmc against the hand-written solve_ivp script (benchmarks/scipy_chain.py) on the same
    chain: MAD without its helicopter, entry → DGB → jettison → ground over +5 km, dispersed
    entry angles, one process. The script's per-case time is measured on its first
    ``N_CHAIN_SCRIPT`` cases (it is linear in the case count)."""
    import dataclasses

    import scipy_chain

    from edlmc.atmospheres import load

    vehicle = dataclasses.replace(load_vehicle("mad"), helicopter=None)
    atm_profile = load("mars-nominal")
    atm = simulation.resolve_atmosphere("mars-nominal")
    rng = np.random.default_rng(1)
    fpa = np.clip(-12.5 + 0.5 * rng.standard_normal(N_CHAIN), -14.5, -11.0)
    inputs = simulation.nominal_inputs(vehicle, N_CHAIN, site_mola_km=5.0)
    inputs.params["entry.fpa_inertial_deg"] = fpa
    t0 = time.perf_counter()
    res, _ = simulation.run_batch(vehicle, inputs, atm)
    t_edlmc = (time.perf_counter() - t0) / N_CHAIN
    k = min(N_CHAIN_SCRIPT, N_CHAIN)
    t0 = time.perf_counter()
    script = scipy_chain.fly_all(vehicle, atm_profile, fpa[:k],
                                 np.full(k, vehicle.entry.speed_inertial_mps), 5.0)
    t_script = (time.perf_counter() - t0) / k
    deploy = res.events["chute_deploy"]["t_s"][:k]
    dt = np.array([s["t_deploy_s"] for s in script]) - deploy
    print("same chain (MAD without helicopter over +5 km: entry -> DGB -> jettison -> ground, "
          "FPA N(-12.5, 0.5) deg, one process):")
    print(f"  edlmc batch    {N_CHAIN:6d} cases  {1e3 * t_edlmc:8.3f} ms/case")
    print(f"  scipy script   {k:6d} cases  {1e3 * t_script:8.3f} ms/case  (RK45 rtol 1e-6, "
          "planar, non-rotating, one case at a time)")
    print(f"  ratio (script per-case time / edlmc per-case time): {t_script / t_edlmc:.1f}x")
    print(f"  same chain? chute deploy time, script - edlmc: median {np.median(dt):+.2f} s, "
          f"max |.| {np.max(np.abs(dt)):.2f} s (the script is planar and non-rotating)")


def bench_trade() -> None:
    """The built-in ``mad-design`` trade with 2 local workers (issue 14's acceptance: <= 15
    minutes on this machine), kept in ``BENCH_OUT/mad-design``."""
    from edlmc.campaigns.owned import MANIFEST, read_manifest
    from edlmc.trades.runner import run_trade
    from edlmc.trades.summary import summary_text

    out = OUT / "mad-design"
    t0 = time.perf_counter()
    r = run_trade("mad-design", out=out, workers=2, force=out.exists(), progress=False)
    wall = time.perf_counter() - t0
    keys = [c for c in r.designs.columns if c != "design_id"]
    print(f"trade mad-design, 2 workers: {wall:.0f} s wall ({wall / 60:.1f} min), "
          f"{r.cases_flown} cases, {len(r.cells)} cells, {len(r.designs)} designs; "
          f"{r.cases_flown / wall:.1f} cases/s")
    print("  " + summary_text(read_manifest(out / MANIFEST), r.frontier, keys)
          .replace("\n", "\n  "))


def main() -> None:
    print(f"edlmc benchmark on {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} cores, {psutil.virtual_memory().total / 2**30:.0f} GiB, "
          f"Python {platform.python_version()}, numpy {np.__version__}")
    ref = None
    if "chain" in SECTIONS:
        bench_same_chain()
    if "e2e" in SECTIONS:
        bench_end_to_end()
    if "profile" in SECTIONS:
        bench_profile()
    if "campaign" in SECTIONS:
        ref = bench_campaign()
    if "memory" in SECTIONS:
        bench_memory(ref)
    if "trade" in SECTIONS:
        bench_trade()


if __name__ == "__main__":
    main()
