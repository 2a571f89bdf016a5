"""Campaign runner: chunks of cases as dask tasks, progress, faults, resume
(docs/architecture.md#seeding).

* A chunk is one batch of cases run by :func:`simulate_chunk` (one dask task), every site's
  cases interleaved so that chunks cost the same (:func:`make_chunks`). Its inputs come
  from per-case, per-input random streams (:mod:`.dispersions`), so results do not depend
  on chunking, worker count or order.
* Execution (:mod:`.executor`): ``workers=0`` runs in-process without dask; ``workers=N``
  (default: one per core) starts a ``distributed.LocalCluster`` of N single-threaded worker
  processes; ``scheduler=ADDRESS`` uses an existing cluster (its workers need edlmc installed;
  no shared filesystem is assumed: workers return tables to the client, which writes).
* Faults: a chunk that raises is reported with its case ids and the campaign goes on (it is
  retried by the next ``--resume``); a chunk whose worker dies is recomputed by dask
  (``distributed.scheduler.allowed-failures`` times, then reported like an error). Ctrl-C
  stops cleanly: finished chunks are on disk and ``--resume`` computes only the others.
* Progress (stderr): cases done, cases/s, ETA, failed cases so far, chunk errors.

Test hooks (no effect unless set): ``fail_chunks`` (or env ``EDLMC_TEST_FAIL_CHUNKS="1,3"``)
makes those chunks raise inside the worker; ``interrupt_after`` (or env
``EDLMC_TEST_INTERRUPT_AFTER=N``) raises KeyboardInterrupt in the client after N chunks, as
Ctrl-C would.
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass, field
from typing import IO, Any

import numpy as np
import pandas as pd

from .. import vocabulary as vocab
from ..atmospheres.dispersion import realize_cases
from ..executive import OUTCOMES
from ..simulation import build_phases, cases_frame, nominal_inputs, run_batch, trajectory_of
from ..vehicles.params import BATCH_KEYS, batch_groups, batch_vehicle
from .dispersions import sample_inputs
from .executor import Executor, open_executor
from .spec import CASE_ID_STRIDE, CRITERIA, ResolvedCampaign, SuccessCriteria

#: Height above the site where the realized/nominal density ratio is logged [m].
RHO_RATIO_AGL_M = 2000.0


@dataclass(frozen=True)
class ChunkTask:
    """One chunk: its id, case ids (int64) and site elevations [km] per case."""

    chunk_id: int
    case_ids: np.ndarray
    site_mola_km: np.ndarray
    keep: np.ndarray
    fail: bool = False

    @property
    def n(self) -> int:
        return int(self.case_ids.size)


@dataclass
class ChunkResult:
    """What a worker returns: the chunk's case rows and kept trajectories."""

    chunk_id: int
    cases: pd.DataFrame
    trajectories: dict[str, np.ndarray] | None
    wall_s: float

    @property
    def n_failed(self) -> int:
        return int((~self.cases["success"].to_numpy(dtype=bool)).sum())


#: Most chunks (tasks) one campaign may have (``--chunk-size`` bounds it).
MAX_CHUNKS = 100_000


def _interleaved(ids: np.ndarray) -> np.ndarray:
    """``ids`` ordered by index within the site, then by site."""
    return ids[np.lexsort((ids // CASE_ID_STRIDE, ids % CASE_ID_STRIDE))]


def chunk_cases(chunk_size: int, n_cases: int, workers: int) -> int:
    """Cases per chunk: ``chunk_size``, or fewer where that leaves a worker idle (the
    ``n_cases`` split evenly over ``workers``). The per-step numpy cost is shared by the lanes
    of a chunk, so a chunk is as large as memory allows (``chunk_size``) and as many as the
    workers (a 10,000-case campaign on 2 workers: two chunks of 5,000)."""
    return max(1, min(int(chunk_size), -(-int(n_cases) // max(1, int(workers)))))


def make_chunks(plan: ResolvedCampaign, fail_chunks: Collection[int] = (),
                existing: Sequence[np.ndarray] = (), workers: int = 1) -> list[ChunkTask]:
    """Split the campaign's cases into chunks of :func:`chunk_cases` (``chunk_size``, split
    evenly over ``workers`` where it would leave one idle), elevations interleaved.

    Cases are ordered by their index within the site, then by site (case 0 of every site,
    then case 1 of every site, ...) and cut into consecutive chunks, so every chunk holds the
    same mix of elevations and costs about the same: high sites brake and capture longer, and
    site-by-site chunks left one worker waiting on the most expensive chunk. A case's result
    does not depend on its chunk (per-case seeds, lane-independent physics).

    ``existing``: the case ids of the chunks of a run being resumed (chunk ``k`` holds
    ``existing[k]``, cases of ``plan``): those chunks are kept as they are, and only the cases
    in none of them go into new chunks, numbered after them (a campaign grown on resume).
    """
    ids, sites = plan.case_table()
    site_of = np.asarray(plan.spec.campaign.site_mola_km, dtype=float)
    kept = plan.kept_ids()
    fails = set(fail_chunks)
    old = [_interleaved(np.asarray(a, dtype=np.int64)) for a in existing]
    tasks = [ChunkTask(k, a, site_of[a // CASE_ID_STRIDE], np.isin(a, kept), fail=k in fails)
             for k, a in enumerate(old)]
    if old:
        ids = ids[~np.isin(ids, np.concatenate(old))]
    ids = _interleaved(ids)
    sites = site_of[ids // CASE_ID_STRIDE]
    keep = np.isin(ids, kept)
    size = chunk_cases(plan.spec.campaign.chunk_size, ids.size, workers)
    k0 = len(tasks)
    tasks += [ChunkTask(k0 + k, ids[s:s + size], sites[s:s + size], keep[s:s + size],
                        fail=k0 + k in fails)
              for k, s in enumerate(range(0, ids.size, size))]
    return tasks


def check_chunk_count(plan: ResolvedCampaign, n_existing_chunks: int = 0,
                      n_existing_cases: int = 0, workers: int = 1) -> None:
    """Refuse (ConfigError) a campaign of more than :data:`MAX_CHUNKS` chunks, before any
    chunk is built: each is a task held in memory."""
    from ..config import ConfigError

    c = plan.spec.campaign
    n_cases = c.cases_per_site * len(c.site_mola_km)
    n_new = n_cases - n_existing_cases
    n = n_existing_chunks + -(-n_new // chunk_cases(c.chunk_size, n_new, workers))
    if n > MAX_CHUNKS:
        need = -(-(n_cases - n_existing_cases) // max(1, MAX_CHUNKS - n_existing_chunks))
        raise ConfigError("<options>", "--chunk-size", f"{n_cases} cases in chunks of "
                          f"{c.chunk_size} make {n} chunks; allowed at most {MAX_CHUNKS}: "
                          f"use --chunk-size {need} or more")


# --------------------------------------------------------------------------------------
# One chunk (runs on a worker)
# --------------------------------------------------------------------------------------

def build_chunk_inputs(plan: ResolvedCampaign, task: ChunkTask):
    """The batch of one chunk: ``(CaseInputs, ProfileBatch, atmosphere scalars)``."""
    v = plan.vehicle
    n = task.n
    inputs = nominal_inputs(v, n)
    inputs.site_mola_km = np.asarray(task.site_mola_km, dtype=float).copy()
    overrides: dict[str, np.ndarray] = {}
    for name, vals in sample_inputs(plan.dispersions, plan.root_seed, task.case_ids).items():
        ref = plan.refs[name]
        x = np.asarray(vals, dtype=float)
        if ref.kind == "param":
            inputs.params[ref.key] = x
        else:
            overrides[ref.key] = x
    cov = plan.entry_covariance
    if cov is not None:
        inputs.params.update(cov.sample(plan.covariance_nominal, plan.root_seed, task.case_ids))
    for param, lim in plan.criteria_params.items():
        inputs.params[param] = np.full(n, lim)
    a = plan.spec.atmosphere
    atm, scalars = realize_cases(plan.base_atmosphere, plan.root_seed, task.case_ids,
                                 density=a.density, wind=a.wind, gusts=a.gusts,
                                 site_elevation_m=inputs.site_mola_km * 1e3,
                                 overrides=overrides)
    return inputs, atm, scalars


def read_back_inputs(plan: ResolvedCampaign, inputs: Any, ctx: Any, atm: Any,
                     scalars: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """``in_<name>`` columns from the batch actually run, in campaign units (the vehicle TOML's):
    ``in_aeroshell.cd_scale``, ``in_atmosphere.wind.s_w``.

    Vehicle keys from the run's :class:`CaseContext` params, atmosphere inputs from the
    realization's scalars; plus
    the realized column factor ``atm_F``, the wind rotation ``atm_psi_deg`` (when dispersed)
    and the realized/nominal density ratio 2 km above the site, from the built profile batch.
    """
    cols: dict[str, np.ndarray] = {}
    for name, ref in plan.refs.items():
        x = ctx.params[ref.key] if ref.kind == "param" else scalars["atm_" + ref.key]
        cols[f"in_{name}"] = np.array(x, dtype=float)
    for name in plan.covariance_nominal:
        cols[f"in_{name}"] = np.array(ctx.params[name], dtype=float)
    cols["in_atm_F"] = np.asarray(scalars["atm_F"], dtype=float)
    if plan.spec.atmosphere.wind.psi_sigma_deg > 0:
        cols["in_atm_psi_deg"] = np.degrees(np.asarray(scalars["atm_psi_rad"], dtype=float))
    h = ctx.site_elevation_m + RHO_RATIO_AGL_M
    real = atm.sample(h, np.arange(h.size))["rho"]
    nominal = plan.base_atmosphere.state(h).rho
    cols["in_atm_rho_ratio_2km_agl"] = real / nominal
    return cols


def apply_criteria(df: pd.DataFrame, success: SuccessCriteria,
                   only: Collection[str] | None = None) -> pd.DataFrame:
    """Campaign metric criteria (:data:`.spec.CRITERIA`, restricted to the field names
    ``only``) on the cases the physics calls success."""
    ok = df["outcome"].astype(str).to_numpy() == "success"
    outcome = df["outcome"].astype(str).to_numpy().copy()
    detail = df["failure_detail"].astype(str).to_numpy().copy()
    for fname, col, sense, new_outcome, unit in CRITERIA:
        lim = getattr(success, fname)
        if lim is None or col not in df or (only is not None and fname not in only):
            continue
        x = df[col].to_numpy(dtype=float)
        with np.errstate(invalid="ignore"):
            bad = ok & np.isfinite(x) & ((x < lim) if sense == "min" else (x > lim))
        for i in np.flatnonzero(bad):
            rel = "<" if sense == "min" else ">"
            detail[i] = f"campaign criterion {fname}: {col} {x[i]:.4g} {rel} {lim:g} {unit}"
        outcome[bad] = new_outcome
        ok &= ~bad
    # an undeclared outcome would silently become NaN in the categorical
    vocab.validate_names("the case table", "outcome", sorted(set(outcome.tolist())))
    df["outcome"] = pd.Categorical(outcome, categories=OUTCOMES)
    df["success"] = outcome == "success"
    df["failure_detail"] = detail
    return df


def simulate_chunk(plan: ResolvedCampaign, task: ChunkTask) -> ChunkResult:
    """Run one chunk: sample its inputs, realize its atmospheres, fly it, tabulate it.

    Cases whose batch-wide keys differ (a dispersed integration step or rotor geometry,
    :data:`edlmc.vehicles.params.BATCH_KEYS`) fly in separate sub-batches, each with the
    vehicle carrying its values; rows come back in the chunk's order. Lanes are independent, so
    a case's values are those it has in any batch."""
    t0 = time.perf_counter()
    if task.fail:
        raise RuntimeError(f"forced failure of chunk {task.chunk_id} (test hook)")
    batch = {k: d for k, d in plan.dispersions.items() if k in BATCH_KEYS}
    groups = (batch_groups(sample_inputs(batch, plan.root_seed, task.case_ids)) if batch
              else [np.arange(task.n, dtype=np.int64)])
    parts = [_simulate_group(plan, task, idx) for idx in groups]
    if len(parts) == 1:
        df, traj = parts[0]
    else:
        order = np.argsort(np.concatenate(groups), kind="stable")
        df = pd.concat([p[0] for p in parts], ignore_index=True).iloc[order]
        df = df.reset_index(drop=True)
        traj = _merge_trajectories([p[1] for p in parts], task.case_ids)
    return ChunkResult(task.chunk_id, df, traj, time.perf_counter() - t0)


@dataclass
class FlownBatch:
    """One flown batch of a chunk: its case rows, the executive's result and final context,
    and the vehicle it flew (for :func:`edlmc.simulation.trajectory_of`)."""

    cases: pd.DataFrame
    res: Any
    ctx: Any
    vehicle: Any


def fly_batch(plan: ResolvedCampaign, task: ChunkTask, record_every: int = 0) -> FlownBatch:
    """Fly ``task`` as one batch (its batch-wide keys must agree), recording every
    ``record_every``-th step of its ``keep`` lanes (0: none); its case-table rows with the
    campaign criteria applied. Used by :func:`simulate_chunk` and by replay
    (:mod:`.replay`)."""
    inputs, atm, scalars = build_chunk_inputs(plan, task)
    vehicle = batch_vehicle(plan.vehicle, inputs.params)
    # only the kept cases are recorded: a few trajectories of a large chunk cost memory for
    # those cases alone
    res, ctx = run_batch(vehicle, inputs, atm, record_every=record_every,
                         record_lanes=np.asarray(task.keep, dtype=bool) if record_every
                         else None)
    base = cases_frame(res, inputs, vehicle)
    front = {"case_id": np.asarray(task.case_ids, dtype=np.int64),
             "site_mola_km": inputs.site_mola_km.astype(float)}
    front.update(read_back_inputs(plan, inputs, ctx, atm, scalars))
    rest = base.drop(columns=[c for c in ("site_mola_km",) if c in base])
    df = pd.concat([pd.DataFrame(front), rest.reset_index(drop=True)], axis=1)
    df = apply_criteria(df, plan.spec.success, only=plan.posthoc_criteria)
    return FlownBatch(df, res, ctx, vehicle)


def _simulate_group(plan: ResolvedCampaign, task: ChunkTask, idx: np.ndarray
                    ) -> tuple[pd.DataFrame, dict[str, np.ndarray] | None]:
    """Fly the cases ``idx`` of ``task`` (one batch): their case rows and kept trajectories."""
    if idx.size != task.n:
        task = ChunkTask(task.chunk_id, task.case_ids[idx], task.site_mola_km[idx],
                         task.keep[idx])
    record = plan.spec.keep.record_every if task.keep.any() else 0
    f = fly_batch(plan, task, record)
    traj = (kept_trajectories(f.res, f.ctx, task, f.cases, build_phases(f.vehicle))
            if record else None)
    return f.cases, traj


def kept_trajectories(res: Any, ctx: Any, task: ChunkTask, df: pd.DataFrame,
                       phases: list) -> dict[str, np.ndarray]:
    """The kept cases' trajectories (case x sample arrays, NaN/'' padded) with every variable
    of ``simulate(...).to_xarray()``, the phases' derived ones (helicopter) included: a
    variable a case lacks (it never reached the phase) is NaN there
    (docs/architecture.md#output-directory)."""
    lanes = np.flatnonzero(task.keep)
    trajs = [trajectory_of(res, ctx, int(k), phases) for k in lanes]
    n_max = max(int(t["t_s"].size) for t in trajs)
    out: dict[str, np.ndarray] = {
        "case_id": np.asarray(task.case_ids[lanes], dtype=np.int64),
        "n_samples": np.array([t["t_s"].size for t in trajs], dtype=np.int64),
        "site_mola_km": np.asarray(task.site_mola_km[lanes], dtype=float),
        "outcome": df["outcome"].astype(str).to_numpy()[lanes].astype(str),
    }
    keys = list(dict.fromkeys(k for t in trajs for k in t))  # union, first-seen order
    for key in keys:
        out[key] = _padded([t.get(key) for t in trajs], n_max)
    return out


def _merge_trajectories(parts: list[dict[str, np.ndarray] | None], case_ids: np.ndarray
                        ) -> dict[str, np.ndarray] | None:
    """Kept-trajectory tables of several sub-batches as one, in the order of ``case_ids``
    (the chunk's), as one batch would give them."""
    got = [p for p in parts if p is not None]
    if len(got) <= 1:
        return got[0] if got else None
    n_max = max(int(p["n_samples"].max()) for p in got)
    out: dict[str, np.ndarray] = {}
    for key in dict.fromkeys(k for p in got for k in p):
        if all(key in p and np.ndim(p[key]) == 1 for p in got):  # one value per case
            out[key] = np.concatenate([p[key] for p in got])
            continue
        rows: list[np.ndarray | None] = []
        for p in got:
            rows += list(p[key]) if key in p else [None] * p["case_id"].size
        out[key] = _padded(rows, n_max)
    pos = {int(c): i for i, c in enumerate(case_ids)}
    order = np.argsort([pos[int(c)] for c in out["case_id"]], kind="stable")
    return {k: v[order] for k, v in out.items()}


def _padded(rows: list[np.ndarray | None], n_max: int) -> np.ndarray:
    """Rows of one variable as a (cases, n_max) array: strings padded with '', numbers with
    NaN (also a case without the variable)."""
    text = any(r is not None and np.asarray(r).dtype.kind in "USO" for r in rows)
    arr = np.full((len(rows), n_max), "" if text else np.nan, dtype=object if text else float)
    for i, r in enumerate(rows):
        if r is not None:
            arr[i, :np.asarray(r).size] = np.asarray(r).astype(str) if text else r
    return arr.astype(str) if text else arr


# --------------------------------------------------------------------------------------
# Progress
# --------------------------------------------------------------------------------------

@dataclass
class Progress:
    """Plain-text progress on a stream: cases done, cases/s, ETA, failures, chunk errors."""

    total: int
    already: int = 0
    stream: IO[str] | None = None
    enabled: bool = True
    min_interval_s: float = 1.0
    done: int = 0
    failed: int = 0
    errors: int = 0
    t0: float = field(default_factory=time.perf_counter)
    _last: float = -math.inf
    _open_line: bool = False

    def _line(self) -> str:
        el = time.perf_counter() - self.t0
        rate = self.done / el if el > 0 else 0.0
        left = self.total - self.already - self.done
        eta = left / rate if rate > 0 else math.nan
        eta_s = "--" if not math.isfinite(eta) else time.strftime("%H:%M:%S", time.gmtime(eta))
        pct = 100.0 * (self.already + self.done) / self.total if self.total else 100.0
        return (f"[edlmc] {self.already + self.done}/{self.total} cases ({pct:5.1f}%)  "
                f"{rate:6.2f} cases/s  ETA {eta_s}  failed cases {self.failed}"
                + (f"  chunk errors {self.errors}" if self.errors else ""))

    def update(self, cases: int = 0, failed: int = 0, errors: int = 0,
               force: bool = False) -> None:
        self.done += cases
        self.failed += failed
        self.errors += errors
        now = time.perf_counter()
        if self.enabled and (force or now - self._last >= self.min_interval_s):
            self._last = now
            out = self._out()
            if _isatty(out):
                out.write("\r" + self._line())   # one line rewritten in place on a terminal
                out.flush()
                self._open_line = True
            else:
                print(self._line(), file=out, flush=True)

    def message(self, text: str) -> None:
        if self.enabled:
            out = self._out()
            if self._open_line:
                out.write("\n")
                self._open_line = False
            print(text, file=out, flush=True)

    def close(self) -> None:
        if self.enabled and self._open_line:
            self._out().write("\n")
            self._out().flush()
            self._open_line = False

    def _out(self) -> IO[str]:
        return self.stream or sys.stderr


def _isatty(stream: IO[str]) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


# --------------------------------------------------------------------------------------
# Execution
# --------------------------------------------------------------------------------------

def _env_ints(name: str) -> set[int]:
    raw = os.environ.get(name, "").strip()
    return {int(x) for x in raw.split(",") if x.strip()} if raw else set()


def test_hooks(fail_chunks: Collection[int] | None,
               interrupt_after: int | None) -> tuple[set[int], int | None]:
    """Resolve the test hooks from arguments or environment variables."""
    fails = set(fail_chunks) if fail_chunks is not None else _env_ints("EDLMC_TEST_FAIL_CHUNKS")
    if interrupt_after is None and os.environ.get("EDLMC_TEST_INTERRUPT_AFTER", "").strip():
        interrupt_after = int(os.environ["EDLMC_TEST_INTERRUPT_AFTER"])
    return fails, interrupt_after


test_hooks.__test__ = False  # type: ignore[attr-defined]  # not a pytest test


def default_workers() -> int:
    """Usable CPU cores of this process."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - non-Linux
        return max(1, os.cpu_count() or 1)


OnResult = Callable[[ChunkResult], None]
OnError = Callable[[ChunkTask, BaseException], None]


def execute(plan: ResolvedCampaign, tasks: Sequence[ChunkTask], on_result: OnResult,
            on_error: OnError, workers: int | None = None, scheduler: str | None = None,
            interrupt_after: int | None = None, executor: Executor | None = None) -> None:
    """Run ``tasks``; call ``on_result``/``on_error`` on the client as each chunk finishes.

    ``executor``: an opened :class:`.executor.Executor` (it stays open); without one, one is
    opened for ``workers``/``scheduler`` and closed at the end. KeyboardInterrupt (Ctrl-C or
    the ``interrupt_after`` hook) propagates after the chunks still queued are cancelled;
    chunks already handed to ``on_result`` are kept by the caller.
    """
    finished = 0

    def tick() -> None:
        nonlocal finished
        finished += 1
        if interrupt_after is not None and finished >= interrupt_after:
            raise KeyboardInterrupt(f"test hook: interrupted after {finished} chunks")

    if not tasks:
        return
    if executor is None:
        with open_executor(workers, scheduler) as ex:
            execute(plan, tasks, on_result, on_error, interrupt_after=interrupt_after,
                    executor=ex)
        return
    executor.open()  # no-op when already open; the caller closes it
    if executor.client is None:
        for t in tasks:
            try:
                r = simulate_chunk(plan, t)
            except Exception as exc:  # noqa: BLE001 - reported per chunk, campaign goes on
                on_error(t, exc)
            else:
                on_result(r)
            tick()
        return
    _execute_dask(plan, tasks, on_result, on_error, executor.client, tick)


def _plan_of(plan: ResolvedCampaign) -> ResolvedCampaign:
    return plan


def _execute_dask(plan: ResolvedCampaign, tasks: Sequence[ChunkTask], on_result: OnResult,
                  on_error: OnError, client: Any, tick: Callable[[], None]) -> None:
    """The chunks as dask tasks on ``client``. The plan is one task of the graph (its
    argument is kept by the scheduler, pickled once: about 0.7 MB with the atmosphere
    tables), not data scattered to the workers: when the worker holding it dies, the
    scheduler recomputes it on another (or the restarted) worker and the chunks go on."""
    import uuid

    from distributed import as_completed

    token = uuid.uuid4().hex[:8]
    plan_f = client.submit(_plan_of, plan, key=f"edlmc-plan-{token}", pure=False)
    futures = []
    try:
        by_key = {}
        for t in tasks:
            f = client.submit(simulate_chunk, plan_f, t, key=f"edlmc-chunk-{t.chunk_id}-{token}",
                              pure=False)
            by_key[f.key] = t
            futures.append(f)
        for fut in as_completed(futures):
            t = by_key[fut.key]
            if fut.status == "error":
                on_error(t, fut.exception())
            else:
                try:
                    r = fut.result()
                except Exception as exc:  # noqa: BLE001 - e.g. KilledWorker, CancelledError
                    on_error(t, exc)
                else:
                    on_result(r)
            fut.release()
            tick()
    finally:
        try:
            client.cancel([*futures, plan_f])
        except Exception:  # noqa: BLE001 - shutting down anyway
            pass


__all__ = [
    "MAX_CHUNKS", "ChunkResult", "ChunkTask", "FlownBatch", "Progress", "apply_criteria",
    "build_chunk_inputs", "fly_batch", "kept_trajectories",
    "check_chunk_count", "default_workers", "execute", "make_chunks", "read_back_inputs",
    "simulate_chunk",
]
