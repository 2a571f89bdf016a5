"""Python API of campaigns (docs/architecture.md#python-api)::

    import edlmc
    run = edlmc.run_campaign("mad-highlands", out="runs/hl", cases=2000, workers=2)
    cases = edlmc.load_cases("runs/hl")          # pandas DataFrame, one row per case
    traj = edlmc.load_trajectories("runs/hl")    # xarray Dataset (case, sample)
    table = edlmc.feasibility(cases)             # per-elevation statistics
"""

from __future__ import annotations

import math
import time
import uuid
from collections.abc import Collection, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np
import pandas as pd

from ..config import ConfigError, diff_keys
from ..geodetic import TargetFrame
from . import stats
from .executor import Executor, open_executor
from .footprint import write_footprint
from .runner import (
    ChunkResult,
    ChunkTask,
    Progress,
    check_chunk_count,
    default_workers,
    execute,
    make_chunks,
    test_hooks,
)
from .spec import (
    CASE_ID_STRIDE,
    GROWABLE,
    CampaignSpec,
    ResolvedCampaign,
    load_campaign,
    resolve,
)
from .store import (
    FORMAT,
    TRAJECTORIES,
    CampaignStore,
    case_ranges,
    describe_ranges,
)
from .store import load_cases as _load_cases
from .store import load_trajectories as _load_trajectories

#: ``--workers`` may be at most this many per usable core.
MAX_WORKERS_PER_CORE = 4


@dataclass
class CampaignRun:
    """Outcome of :func:`run_campaign`.

    ``status``: ``"complete"`` or ``"incomplete"`` (some chunks raised; ``errors`` lists them
    with their case ids; ``--resume`` retries them). ``computed`` cases were run by this call
    in ``wall_s`` seconds.
    """

    out: Path
    status: str
    n_cases: int
    n_done: int
    computed: int
    wall_s: float
    errors: list[dict[str, Any]] = field(default_factory=list)
    skipped_dispersions: tuple[str, ...] = ()
    feasibility: pd.DataFrame | None = None
    limits: dict[str, float] = field(default_factory=dict)

    @property
    def cases_per_s(self) -> float:
        return self.computed / self.wall_s if self.wall_s > 0 else math.nan


def _version() -> str:
    from .. import __version__

    return __version__


def _static_manifest(plan: ResolvedCampaign, run_id: str | None) -> dict[str, Any]:
    return {"format": FORMAT, "edlmc_version": _version(), "name": plan.spec.campaign.name,
            "root_seed": plan.root_seed, "spec_hash": plan.spec_hash(), "run_id": run_id,
            "as_run": plan.as_run()}


def _layout_error(out_dir: Path, why: str) -> ConfigError:
    return ConfigError(out_dir, None, f"cannot resume: the manifest's chunk layout {why}; use "
                       "--force to start again or another --out")


def _existing_layout(out_dir: Path, existing: dict[str, Any],
                     plan: ResolvedCampaign) -> list[np.ndarray]:
    """Case ids of each chunk of the run being resumed (chunk k at index k), checked: chunks
    numbered 0.., disjoint, every case one of this plan's. Those chunks keep their cases; a
    grown campaign gets new chunks for the rest (:func:`.runner.make_chunks`)."""
    c = plan.spec.campaign
    out = []
    for k, entry in enumerate(existing.get("chunks") or []):
        try:
            if entry["id"] != k:
                raise ValueError(f"chunk {k} has id {entry['id']}")
            out.append(np.concatenate([np.arange(int(a), int(b), dtype=np.int64)
                                       for a, b in entry["case_ranges"]] or [np.zeros(0, int)]))
        except (KeyError, TypeError, ValueError) as exc:
            raise _layout_error(out_dir, f"is unreadable at chunk {k} ({exc})") from None
    flat = np.concatenate(out) if out else np.zeros(0, np.int64)
    if np.unique(flat).size != flat.size:
        raise _layout_error(out_dir, "holds a case in two chunks")
    site, j = flat // CASE_ID_STRIDE, flat % CASE_ID_STRIDE
    if flat.size and (flat.min() < 0 or site.max() >= len(c.site_mola_km)
                      or j.max() >= c.cases_per_site):
        raise _layout_error(out_dir, "holds cases this campaign does not have")
    return out


def _old_extent(existing: dict[str, Any]) -> tuple[list[float], int]:
    """(sites, cases per site) of the run being resumed."""
    info = existing.get("as_run", {}).get("campaign", {}).get("campaign", {})
    sites = existing.get("site_mola_km", info.get("site_mola_km", []))
    return [float(x) for x in sites], int(existing.get("cases_per_site",
                                                       info.get("cases_per_site", 0)))


def _check_same_campaign(out_dir: Path, existing: dict[str, Any], static: dict[str, Any],
                         plan: ResolvedCampaign) -> None:
    """Resume only the same campaign (spec hash), grown at most: sites appended, cases per
    site not fewer (case ids, hence inputs, of existing cases stay the same)."""
    if existing.get("spec_hash") != static["spec_hash"]:
        diff = [k for k in diff_keys(existing.get("as_run", {}), _jsonable(static["as_run"]))
                if k.rsplit(".", 1)[-1] not in GROWABLE]
        raise ConfigError(out_dir, None, "cannot resume: the directory holds a different "
                          f"campaign (differs in: {', '.join(diff[:6]) or 'spec'}); use --force "
                          "to start again or another --out")
    old_sites, old_cases = _old_extent(existing)
    c = plan.spec.campaign
    if list(c.site_mola_km[:len(old_sites)]) != old_sites:
        raise ConfigError(out_dir, "site_mola_km", f"cannot resume with sites "
                          f"{list(c.site_mola_km)}: the directory holds sites {old_sites}; new "
                          "sites may only be appended after them (a case id is the site's "
                          "position x 1000000 + its index)")
    if c.cases_per_site < old_cases:
        raise ConfigError(out_dir, "cases_per_site", f"cannot resume with {c.cases_per_site} "
                          f"cases per site: the directory holds {old_cases}; allowed >= "
                          f"{old_cases} (a campaign may only grow)")
    keep = plan.spec.keep.trajectories_per_site
    if old_cases < c.cases_per_site and old_cases < keep:
        raise ConfigError(out_dir, "cases_per_site", f"cannot grow from {old_cases} cases per "
                          f"site: keep.trajectories_per_site = {keep} would keep trajectories "
                          "of cases already run without them; use --force to start again")


def _check_options(workers: int | None, scheduler: str | None) -> None:
    if scheduler is not None and workers is not None:
        raise ConfigError("<options>", "workers", "give either --workers or --scheduler, "
                          "not both")
    limit = MAX_WORKERS_PER_CORE * default_workers()
    if workers is not None and not 0 <= workers <= limit:
        raise ConfigError("<options>", "--workers", f"{workers} is out of range; allowed 0 "
                          f"to {limit} ({MAX_WORKERS_PER_CORE} per usable core; 0 runs "
                          "in-process)")


@dataclass
class _Prepared:
    """A run ready to execute: plan, chunks, finished chunks and the manifest (written)."""

    plan: ResolvedCampaign
    static: dict[str, Any]
    tasks: list[ChunkTask]
    done: set[int]
    manifest: dict[str, Any]


def _chunk_entry(t: ChunkTask, done: set[int], existing: dict[str, Any] | None
                 ) -> dict[str, Any]:
    """Manifest entry of chunk ``t``; a chunk of the run being resumed keeps its ``wall_s``."""
    old = (existing or {}).get("chunks") or []
    entry = {k: v for k, v in (old[t.chunk_id] if t.chunk_id < len(old) else {}).items()
             if k == "wall_s" and t.chunk_id in done}
    return {"id": t.chunk_id, "n": t.n, "case_ranges": case_ranges(t.case_ids),
            "status": "done" if t.chunk_id in done else "pending", **entry}


def _prepare(store: CampaignStore, spec: CampaignSpec, base_dir: Path | None, label: str,
             existing: dict[str, Any] | None, explicit: dict[str, Any], fails: set[int],
             note: Progress, workers: int) -> _Prepared:
    """Resolve the campaign with its overrides, check it against the run being resumed,
    plan the chunks, then create DIR (a fresh run) and write the manifest at once."""
    eff = dict(existing.get("overrides", {})) if existing else {}
    eff.update(explicit)
    spec = spec.with_overrides(cases=eff.get("cases"),
                               site_mola_km=tuple(eff["site_mola_km"])
                               if "site_mola_km" in eff else None,
                               seed=eff.get("seed"), chunk_size=eff.get("chunk_size"),
                               file=label)
    plan = resolve(spec, base_dir, label)
    static = _static_manifest(plan, existing.get("run_id") if existing else uuid.uuid4().hex)
    old: list[np.ndarray] = []
    if existing is not None:
        _check_same_campaign(store.root, existing, static, plan)
        old = _existing_layout(store.root, existing, plan)
        if existing.get("edlmc_version") != static["edlmc_version"]:
            note.message(f"[edlmc] note: resuming a run made with edlmc "
                         f"{existing.get('edlmc_version')} with edlmc {static['edlmc_version']}")
    check_chunk_count(plan, len(old), sum(a.size for a in old), workers)
    tasks = make_chunks(plan, fails, old, workers)
    done = store.done_chunks(existing) if existing is not None else set()
    if existing is None:
        store.create()
    c = plan.spec.campaign
    manifest: dict[str, Any] = {
        **{k: v for k, v in static.items() if k != "as_run"},
        "created": existing.get("created") if existing else time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "status": "running", "overrides": eff, "n_cases": sum(t.n for t in tasks),
        "site_mola_km": list(c.site_mola_km), "cases_per_site": c.cases_per_site,
        "chunk_size": c.chunk_size, "n_chunks": len(tasks),
        "skipped_dispersions": list(plan.skipped),
        "chunks": [_chunk_entry(t, done, existing) for t in tasks],
        "as_run": static["as_run"],
        # where the campaign's relative vehicle / atmosphere paths were taken from (replay
        # re-resolves the plan from them: :mod:`.replay`)
        "inputs": {"campaign": label, "base_dir": str((base_dir or Path.cwd()).resolve())},
    }
    store.write_manifest(manifest)
    return _Prepared(plan, static, tasks, done, manifest)


def run_campaign(campaign: str | Path | CampaignSpec, out: str | Path | None = None,
                 cases: int | None = None, site_mola_km: Sequence[float] | None = None,
                 seed: int | None = None, workers: int | None = None,
                 scheduler: str | None = None, chunk_size: int | None = None,
                 resume: bool = False, force: bool = False, progress: bool = True,
                 stream: IO[str] | None = None, fail_chunks: Collection[int] | None = None,
                 interrupt_after: int | None = None,
                 connect_timeout: float | None = None) -> CampaignRun:
    """Run a campaign (built-in name, TOML path or spec) into directory ``out``.

    ``cases`` (per site), ``site_mola_km``, ``seed`` and ``chunk_size`` override the campaign.
    ``workers``: 0 in-process, N local worker processes (default: one per core, at most 4 per
    core); ``scheduler``: address of an existing dask scheduler (excludes ``workers``), which
    must answer within ``connect_timeout`` seconds (default 10). The cluster is started or
    connected before anything is written; a script needs no ``if __name__ == "__main__":``
    guard around the call. ``out`` defaults to ``runs/<campaign name>``; an existing
    directory needs ``resume`` (compute only the missing chunks of the same campaign, which
    may have grown: sites appended, more cases per site) or ``force`` (start again). One run
    at a time holds ``out`` (lock file ``.edlmc.lock``). Ctrl-C keeps the finished chunks and
    re-raises KeyboardInterrupt. ``fail_chunks`` / ``interrupt_after`` are test hooks
    (:mod:`.runner`).
    """
    _check_options(workers, scheduler)
    executor = open_executor(workers, scheduler, connect_timeout)  # checks; starts nothing
    if isinstance(campaign, CampaignSpec):
        spec, base_dir, label = campaign, None, f"<campaign {campaign.campaign.name}>"
    else:
        spec, base_dir = load_campaign(campaign)
        label = str(campaign)
    out_dir = Path(out) if out is not None else Path("runs") / spec.campaign.name
    store = CampaignStore(out_dir)
    store.check(resume=resume, force=force)  # refuse before making DIR or its lock file
    explicit = {k: v for k, v in (("cases", cases), ("site_mola_km", site_mola_km),
                                  ("seed", seed), ("chunk_size", chunk_size)) if v is not None}
    if site_mola_km is not None:
        explicit["site_mola_km"] = [float(x) for x in site_mola_km]
    fails, interrupt_after = test_hooks(fail_chunks, interrupt_after)
    # the cluster is started / the scheduler connected before anything is written
    with executor, store.lock():
        existing = store.check(resume=resume, force=force)
        prep = _prepare(store, spec, base_dir, label, existing, explicit, fails,
                        Progress(0, stream=stream, enabled=progress), executor.n_workers)
        return _execute_run(store, prep, executor, interrupt_after, stream, progress)


def _execute_run(store: CampaignStore, prep: _Prepared, executor: Executor,
                 interrupt_after: int | None, stream: IO[str] | None,
                 progress: bool) -> CampaignRun:
    """Compute the chunks not done, writing each as it arrives; then the summary files."""
    plan, manifest, tasks, done = prep.plan, prep.manifest, prep.tasks, prep.done
    todo = [t for t in tasks if t.chunk_id not in done]
    prog = Progress(total=manifest["n_cases"], already=sum(t.n for t in tasks
                                                           if t.chunk_id in done),
                    stream=stream, enabled=progress)
    if plan.skipped:
        prog.message("[edlmc] note: optional dispersions skipped (keys this vehicle does not "
                     "have or its flight does not read): " + ", ".join(plan.skipped))
    errors: list[dict[str, Any]] = []
    computed = 0

    def on_result(r: ChunkResult) -> None:
        nonlocal computed
        store.write_chunk(r.chunk_id, r.cases, r.trajectories, prep.static)
        manifest["chunks"][r.chunk_id].update(status="done", wall_s=round(r.wall_s, 3))
        manifest["chunks"][r.chunk_id].pop("error", None)
        store.write_manifest(manifest)
        computed += len(r.cases)
        prog.update(cases=len(r.cases), failed=r.n_failed)

    def on_error(t: ChunkTask, exc: BaseException) -> None:
        ids = describe_ranges(case_ranges(t.case_ids))
        msg = f"{type(exc).__name__}: {exc}"
        errors.append({"chunk": t.chunk_id, "case_ids": ids, "error": msg})
        manifest["chunks"][t.chunk_id].update(status="error", error=msg)
        store.write_manifest(manifest)
        prog.message(f"[edlmc] chunk {t.chunk_id} failed (case ids {ids}): {msg}")
        prog.update(errors=1, force=True)

    t0 = time.perf_counter()
    prog.update(force=True)
    try:
        execute(plan, todo, on_result, on_error, interrupt_after=interrupt_after,
                executor=executor)
    except KeyboardInterrupt:
        prog.close()
        manifest["status"] = "interrupted"
        store.write_manifest(manifest)
        n_kept = sum(1 for c in manifest["chunks"] if c["status"] == "done")
        prog.message(f"[edlmc] interrupted: {n_kept}/{len(tasks)} chunks kept in {store.root}; "
                     "continue with --resume")
        raise
    wall = time.perf_counter() - t0
    prog.update(force=True)
    prog.close()
    return _finish(store, prep, computed, wall, errors, executor, prog)


def _kept_by_result(plan: ResolvedCampaign, cases: pd.DataFrame, executor: Executor,
                    prog: Progress) -> list[dict[str, np.ndarray]]:
    """Trajectory pieces of the cases ``[keep]`` selects by result (failed, worst per mode
    or margin: :func:`.replay.select_kept`), re-flown now that the outcomes are known.

    Re-flying the few selected cases is cheaper than recording every lane of every chunk (a
    recorded lane costs memory for its whole flight) and the selection is over the whole
    campaign, which no chunk sees; lanes are independent, so a re-flown case is the case
    flown in its chunk (its outcome is checked)."""
    from .replay import select_kept

    keep = plan.spec.keep
    ids = select_kept(cases, keep) if keep.by_result else np.zeros(0, np.int64)
    ids = ids[~np.isin(ids, plan.kept_ids())]
    if not ids.size:
        return []
    site_of = np.asarray(plan.spec.campaign.site_mola_km, dtype=float)
    size = plan.spec.campaign.chunk_size
    tasks = [ChunkTask(-1 - k, ids[s:s + size], site_of[ids[s:s + size] // CASE_ID_STRIDE],
                       np.ones(ids[s:s + size].size, dtype=bool))
             for k, s in enumerate(range(0, ids.size, size))]
    prog.message(f"[edlmc] re-flying {ids.size} case(s) kept by result ([keep])")
    pieces: list[dict[str, np.ndarray]] = []
    stored = cases.set_index("case_id")["outcome"].astype(str)

    def on_result(r: ChunkResult) -> None:
        bad = [int(c) for c, o in zip(r.cases["case_id"], r.cases["outcome"].astype(str),
                                      strict=True) if stored.get(int(c)) != o]
        if bad:
            prog.message(f"[edlmc] warning: re-flown case(s) {bad[:5]} do not reproduce "
                         "their stored outcome")
        if r.trajectories is not None:
            pieces.append(r.trajectories)

    def on_error(t: ChunkTask, exc: BaseException) -> None:
        prog.message(f"[edlmc] re-flying kept cases {describe_ranges(case_ranges(t.case_ids))}"
                     f" failed: {type(exc).__name__}: {exc}")

    execute(plan, tasks, on_result, on_error, executor=executor)
    return pieces


def _finish(store: CampaignStore, prep: _Prepared, computed: int, wall: float,
            errors: list[dict[str, Any]], executor: Executor,
            prog: Progress) -> CampaignRun:
    """Feasibility table (with the footprint columns), footprint.geojson / .kml,
    trajectories.nc (merged) and the final manifest."""
    plan, manifest, static = prep.plan, prep.manifest, prep.static
    out_dir = store.root
    complete = not errors and all(c["status"] == "done" for c in manifest["chunks"])
    table, limits = None, {}
    if any(c["status"] == "done" for c in manifest["chunks"]):
        cases_df = store.load_cases()
        table = stats.feasibility(cases_df)
        limits = stats.elevation_limits(table)
        fp_cols = write_footprint(out_dir, cases_df, TargetFrame.of(plan.vehicle))
        if fp_cols is not None:
            table = table.merge(fp_cols, on="site_mola_km", how="left")
        store.write_feasibility(table, {**static, "elevation_limits": limits,
                                        "complete": complete})
        if computed or not (out_dir / TRAJECTORIES).exists():
            extra = _kept_by_result(plan, cases_df, executor, prog)
            store.write_trajectories({"campaign": plan.spec.campaign.name,
                                      "root_seed": str(plan.root_seed),
                                      "edlmc_version": static["edlmc_version"],
                                      "record_every": plan.spec.keep.record_every,
                                      "spec_hash": static["spec_hash"],
                                      "run_id": static["run_id"],
                                      "complete": int(complete)}, extra)
        if complete:
            store.remove_traj_pieces()
    manifest.update(status="complete" if complete else "incomplete",
                    result={"elevation_limits": limits,
                            "n_done": sum(c["n"] for c in manifest["chunks"]
                                          if c["status"] == "done"),
                            "last_run": {"computed": computed, "wall_s": round(wall, 3),
                                         "workers": executor.workers,
                                         "scheduler": executor.scheduler,
                                         "errors": errors}})
    store.write_manifest(manifest)
    if errors:
        prog.message(f"[edlmc] {len(errors)} chunk(s) failed; rerun with --resume to retry "
                     "them")
    return CampaignRun(out=out_dir, status="complete" if complete else "incomplete",
                       n_cases=manifest["n_cases"], n_done=manifest["result"]["n_done"],
                       computed=computed, wall_s=wall, errors=errors,
                       skipped_dispersions=plan.skipped, feasibility=table, limits=limits)


def _jsonable(x: Any) -> Any:
    import json

    from .store import _clean

    return json.loads(json.dumps(_clean(x)))


def load_cases(out: str | Path) -> pd.DataFrame:
    """Case table of a campaign directory (docs/architecture.md#case-table), by ``case_id``."""
    return _load_cases(out)


def load_trajectories(out: str | Path):
    """Kept trajectories of a campaign directory as an xarray Dataset (case, sample)."""
    return _load_trajectories(out)


def feasibility(cases: pd.DataFrame | str | Path, confidence: float = 0.95) -> pd.DataFrame:
    """Per-elevation statistics (:func:`.stats.feasibility`) of a case table or directory."""
    df = cases if isinstance(cases, pd.DataFrame) else _load_cases(cases)
    return stats.feasibility(df, confidence)


def load_manifest(out: str | Path) -> dict[str, Any]:
    """``manifest.json`` of a campaign directory."""
    return CampaignStore(out).read_manifest()


__all__ = ["CampaignRun", "feasibility", "load_cases", "load_manifest", "load_trajectories",
           "run_campaign"]
