"""Run a trade: every design's cells sampled sequentially, round by round, into one directory.

Each round asks every design's elevation search (:mod:`.frontier`) which cells it needs
decided, asks each such cell's rule (:class:`~.sequential.SequentialRule`) how many cases it
should hold next, and flies the missing cases of all designs together (in-process, on a local
dask cluster or an existing scheduler, like a campaign: :mod:`edlmc.campaigns.executor`).
Rounds repeat until every search is over.

Case ids (docs/trades.md#seeding): the cases of the cell at elevation h are
``site_index(h) × CASE_ID_STRIDE + j``, j = 0, 1, ..., with ``site_index`` the elevation in
metres above −9 km. A case's inputs depend only on (root seed, case id, input), never on the
design, the round or the chunk, so every design at h flies the same dispersed cases (common
random numbers: design differences are not masked by sampling noise), and a resumed trade or
a larger cap continues with the next ids.

The directory (docs/trades.md#output-directory): ``manifest.json`` (format
``edlmc-trade/1``), ``designs.parquet``, ``cases/part-NNNNNN.parquet`` (every case with its
design id and design values), ``cells.parquet`` and ``trade.nc`` (:mod:`.tables`).
"""

from __future__ import annotations

import hashlib
import json
import time
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np
import pandas as pd

from ..campaigns.executor import Executor, open_executor
from ..campaigns.owned import TRADE_FORMAT
from ..campaigns.runner import ChunkResult, ChunkTask, Progress, simulate_chunk
from ..campaigns.spec import CASE_ID_STRIDE, ResolvedCampaign, load_campaign
from ..campaigns.store import CampaignStore, case_ranges, read_part, write_parquet
from ..config import ConfigError, to_mapping
from .designs import design_plan, design_values, make_designs
from .frontier import FrontierSearch, GridSearch
from .sequential import SequentialRule
from .spec import TradeSpec, load_trade

#: Elevation of site index 0 [km] and the size of one index step [km] (case ids, see module).
SITE_ORIGIN_KM = -9.0
SITE_STEP_KM = 0.001

Search = FrontierSearch | GridSearch


def site_index(h_km: float) -> int:
    """Index of elevation ``h_km`` on the metre grid from −9 km (the case-id block)."""
    return int(round((h_km - SITE_ORIGIN_KM) / SITE_STEP_KM))


def cell_case_ids(h_km: float, start: int, stop: int) -> np.ndarray:
    """Case ids ``start`` to ``stop − 1`` of the cell at elevation ``h_km``."""
    return site_index(h_km) * CASE_ID_STRIDE + np.arange(start, stop, dtype=np.int64)


@dataclass
class Cell:
    """Counts of one (design, elevation) cell so far."""

    n: int = 0
    k: int = 0


@dataclass
class TradeState:
    """Everything a run holds between rounds."""

    spec: TradeSpec
    rule: SequentialRule
    designs: pd.DataFrame
    plans: dict[int, ResolvedCampaign]
    #: design -> threshold -> its elevation search (every threshold of the rule is searched;
    #: the searches of one design share its cells)
    searches: dict[int, dict[float, Search]]
    cells: dict[tuple[int, float], Cell] = field(default_factory=dict)
    base: Any = None
    camp_dir: Path | None = None
    label: str = "<trade>"

    def add_designs(self, rows: pd.DataFrame) -> None:
        """Resolve and search ``rows`` (``design_id`` + variables) too."""
        for r in rows.to_dict(orient="records"):
            d = int(r["design_id"])
            self.plans[d] = design_plan(self.base, self.camp_dir,
                                        self.spec.expand(design_values(r)),
                                        f"{self.label} (design {d})")
            self.searches[d] = {p: new_search(self.spec, self.base.campaign.site_mola_km)
                                for p in self.rule.thresholds}
        self.designs = pd.concat([self.designs, rows], ignore_index=True) if len(
            self.designs) else rows.reset_index(drop=True)

    def wanted(self) -> list[tuple[int, float, int, int]]:
        """(design, elevation, from, to): the cases each pending cell needs next; a cell whose
        rule says stop hands its decisions to the searches first (which may then want more)."""
        out: list[tuple[int, float, int, int]] = []
        for d, by_p in self.searches.items():
            while self._settle(d, by_p, out):
                pass
        return out

    def _settle(self, d: int, by_p: dict[float, Search],
                out: list[tuple[int, float, int, int]]) -> bool:
        """One pass over design ``d``'s searches; True if a search moved on."""
        changed = False
        for p, search in by_p.items():
            for h in search.pending():
                c = self.cells.setdefault((d, h), Cell())
                nxt = self.rule.next_total(c.k, c.n)
                if nxt is None:
                    search.update(h, self.rule.decisions(c.k, c.n)[p])
                    changed = True
                elif not any(w[0] == d and w[1] == h for w in out):
                    out.append((d, h, c.n, nxt))
        return changed


def new_search(spec: TradeSpec, base_sites: Sequence[float]) -> Search:
    f = spec.trade.frontier
    if f.search == "grid":
        return GridSearch(tuple(f.elevations_km) or tuple(base_sites))
    return FrontierSearch(f.low_km, f.high_km, tol_km=f.tol_km, grid_km=f.grid_km)


def trade_hash(spec: TradeSpec, designs: pd.DataFrame | None, base_hash: str) -> str:
    """SHA-256 of what decides every case: the trade without its cap (a cap may grow on
    resume), the design table (None: designs added as the run goes, checked one by one) and
    the base campaign's own spec hash."""
    m = to_mapping(spec)
    m["trade"]["sequential"].pop("cap", None)
    table = None if designs is None else designs.to_dict(orient="list")
    text = json.dumps({"trade": m, "designs": table, "base": base_hash}, sort_keys=True,
                      default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def _tasks(state: TradeState, wanted: list[tuple[int, float, int, int]], first_id: int
           ) -> list[tuple[int, ChunkTask]]:
    """The round's cases, design by design, cut into chunks of ``chunk_size``: the cells of
    one design share chunks (each case carries its own elevation), since a chunk's cost is
    mostly per integration step, not per case."""
    size = state.spec.trade.chunk_size
    out: list[tuple[int, ChunkTask]] = []
    k = first_id
    for d in dict.fromkeys(w[0] for w in wanted):
        cells = [w for w in wanted if w[0] == d]
        ids = np.concatenate([cell_case_ids(h, a, b) for _, h, a, b in cells])
        sites = np.concatenate([np.full(b - a, h) for _, h, a, b in cells])
        for s in range(0, ids.size, size):
            sl = slice(s, s + size)
            out.append((d, ChunkTask(k, ids[sl], sites[sl], np.zeros(ids[sl].size, bool))))
            k += 1
    return out


def _count(state: TradeState, d: int, cases: pd.DataFrame) -> None:
    """Add a chunk's cases to its design's cells."""
    for h, grp in cases.groupby("site_mola_km"):
        cell = state.cells.setdefault((d, float(h)), Cell())
        cell.n += len(grp)
        cell.k += int(grp["success"].sum())


def _plan_of(plan: ResolvedCampaign) -> ResolvedCampaign:
    return plan


def run_pairs(pairs: Sequence[tuple[ResolvedCampaign, ChunkTask]],
              on_result: Callable[[int, ChunkResult], None], executor: Executor) -> None:
    """Fly (plan, task) pairs; ``on_result(index, result)`` on the client as each finishes.
    On dask every plan is one task of the graph (recomputable if its worker dies)."""
    executor.open()
    if executor.client is None:
        for i, (plan, task) in enumerate(pairs):
            on_result(i, simulate_chunk(plan, task))
        return
    from distributed import as_completed

    client = executor.client
    token = uuid.uuid4().hex[:8]
    plan_f: dict[int, Any] = {}
    index: dict[str, int] = {}
    futures = []
    try:
        for i, (plan, task) in enumerate(pairs):
            if id(plan) not in plan_f:
                plan_f[id(plan)] = client.submit(_plan_of, plan, pure=False,
                                                 key=f"edlmc-trade-plan-{len(plan_f)}-{token}")
            f = client.submit(simulate_chunk, plan_f[id(plan)], task, pure=False,
                              key=f"edlmc-trade-chunk-{task.chunk_id}-{token}")
            index[f.key] = i
            futures.append(f)
        for fut in as_completed(futures):
            on_result(index[fut.key], fut.result())
    finally:
        client.cancel(futures + list(plan_f.values()))


# --------------------------------------------------------------------------------------
# The run: directory, rounds, tables
# --------------------------------------------------------------------------------------

@dataclass
class TradeRun:
    """What :func:`run_trade` returns (the files are in ``out_dir``)."""

    out_dir: Path
    designs: pd.DataFrame
    cells: pd.DataFrame
    frontier: pd.DataFrame
    cases_flown: int
    cases_reused: int
    wall_s: float
    saved: dict[str, int]


def _prepare_state(spec: TradeSpec, base_dir: Path | None, label: str, cap: int | None,
                   designs: pd.DataFrame | None = None) -> tuple[TradeState, str]:
    """The state of a trade with ``designs`` (default: the trade's own) and the trade hash
    (``designs=None`` in the hash when the designs are given: an optimisation adds its own)."""
    import dataclasses

    base, camp_dir = load_campaign(_campaign_ref(spec, base_dir))
    settings = spec.trade.sequential
    if cap is not None:
        settings = dataclasses.replace(settings, cap=cap)
    base_plan = design_plan(base, camp_dir, {}, label)
    own = designs is None
    rows = make_designs(spec) if designs is None else designs
    state = TradeState(spec, settings.rule(), rows.iloc[:0].copy(), {}, {},
                       base=base, camp_dir=camp_dir, label=label)
    state.add_designs(rows)
    return state, trade_hash(spec, rows if own else None, base_plan.spec_hash())


def _campaign_ref(spec: TradeSpec, base_dir: Path | None) -> str:
    from ..campaigns.spec import BUILTIN_CAMPAIGNS

    ref = spec.trade.campaign
    if ref in BUILTIN_CAMPAIGNS or base_dir is None or Path(ref).is_absolute():
        return ref
    return str(base_dir / ref)


def _reload(store: CampaignStore, manifest: dict[str, Any], state: TradeState) -> list[Any]:
    """The case parts of a resumed trade (each checked), counted into the cells."""
    from ..campaigns.store import RunIdentity

    ident = RunIdentity.of(manifest)
    parts = []
    for c in manifest.get("chunks", []):
        p = store.part_path(int(c["id"]))
        if not p.is_file():
            continue
        t = read_part(p, c, ident).to_pandas()
        _count(state, int(c["design_id"]), t)
        parts.append(t)
    return parts


def trade_of(trade: str | Path | TradeSpec) -> tuple[TradeSpec, Path | None, str]:
    """(spec, directory of its relative paths, label for errors) of a built-in name, a trade
    TOML path or a spec."""
    if isinstance(trade, TradeSpec):
        return trade, None, f"<trade {trade.trade.name}>"
    spec, base_dir = load_trade(trade)
    return spec, base_dir, str(trade)


def run_trade(trade: str | Path | TradeSpec, out: str | Path | None = None,
              workers: int | None = None, scheduler: str | None = None,
              resume: bool = False, force: bool = False, cap: int | None = None,
              progress: bool = True, stream: IO[str] | None = None,
              connect_timeout: float | None = None) -> TradeRun:
    """Run a trade (built-in name, TOML path or spec) into ``out`` (default
    ``runs/<trade name>``); ``cap`` overrides the cases-per-cell cap (it may grow on
    resume); workers/scheduler/resume/force as :func:`edlmc.run_campaign`."""
    executor = open_executor(workers, scheduler, connect_timeout)
    spec, base_dir, label = trade_of(trade)
    state, thash = _prepare_state(spec, base_dir, label, cap)
    store = CampaignStore(Path(out) if out is not None else Path("runs") / spec.trade.name)
    store.check(resume=resume, force=force)
    with executor, store.lock():
        existing = store.check(resume=resume, force=force)
        manifest, parts = _open_manifest(store, existing, state, thash, label)
        return _rounds(store, manifest, parts, state, executor, progress, stream)


def _open_manifest(store: CampaignStore, existing: dict[str, Any] | None, state: TradeState,
                   thash: str, label: str) -> tuple[dict[str, Any], list[Any]]:
    if existing is not None:
        if existing.get("format") != TRADE_FORMAT:
            raise ConfigError(store.root, None, f"cannot resume: not a trade directory "
                              f"(manifest format {str(existing.get('format'))[:40]!r})")
        if existing.get("spec_hash") != thash:
            raise ConfigError(store.root, None, "cannot resume: the trade, its designs or its "
                              "base campaign changed (only the cap may grow); use --force or "
                              "another --out")
        existing.update(status="running", rule=to_mapping(state.rule))
        return existing, _reload(store, existing, state)
    store.create()
    manifest: dict[str, Any] = {"format": TRADE_FORMAT, "spec_hash": thash,
                                "run_id": uuid.uuid4().hex, "trade": to_mapping(state.spec),
                                "label": label, "rule": to_mapping(state.rule),
                                "status": "running", "chunks": []}
    write_parquet(state.designs, store.root / "designs.parquet", {"spec_hash": thash})
    store.write_manifest(manifest)
    return manifest, []


def _rounds(store: CampaignStore, manifest: dict[str, Any], parts: list[Any],
            state: TradeState, executor: Executor, progress: bool,
            stream: IO[str] | None) -> TradeRun:
    reused = sum(len(p) for p in parts)
    prog = Progress(total=0, stream=stream, enabled=progress)
    t0 = time.perf_counter()
    flown = fly(store, manifest, parts, state, executor, prog)
    prog.close()
    return _finish(store, manifest, parts, state, flown, reused, time.perf_counter() - t0)


def fly(store: CampaignStore, manifest: dict[str, Any], parts: list[Any], state: TradeState,
        executor: Executor, prog: Progress) -> int:
    """Rounds until no search wants a case; each chunk is written (and listed in the
    manifest) as it arrives. Returns the cases flown."""
    static = {"spec_hash": manifest["spec_hash"], "run_id": manifest["run_id"]}
    flown = 0
    rnd = 0
    while wanted := state.wanted():
        rnd += 1
        pairs = _tasks(state, wanted, len(manifest["chunks"]))
        prog.message(f"[edlmc] trade round {rnd}: {len(wanted)} cells, "
                     f"{sum(t.n for _, t in pairs)} cases ({sum(len(p) for p in parts)} "
                     "so far)")

        def on_result(i: int, r: ChunkResult, pairs: list = pairs) -> None:
            nonlocal flown
            d, task = pairs[i]
            df = _with_design(r.cases, state.designs, d)
            store.write_chunk(task.chunk_id, df, None, {**static, "chunk": task.chunk_id})
            manifest["chunks"].append({"id": task.chunk_id, "design_id": d,
                                       "case_ranges": case_ranges(task.case_ids),
                                       "status": "done"})
            store.write_manifest(manifest)
            _count(state, d, df)
            flown += len(df)
            parts.append(df)

        run_pairs([(state.plans[d], t) for d, t in pairs], on_result, executor)
    return flown


def _with_design(cases: pd.DataFrame, designs: pd.DataFrame, d: int) -> pd.DataFrame:
    row = designs[designs["design_id"] == d].iloc[0]
    front = pd.DataFrame({c: np.repeat(row[c], len(cases)) for c in designs.columns})
    return pd.concat([front, cases.reset_index(drop=True)], axis=1)


def _finish(store: CampaignStore, manifest: dict[str, Any], parts: list[Any],
            state: TradeState, flown: int, reused: int, wall: float) -> TradeRun:
    from .sequential import cases_saved, cell_result
    from .tables import cells_table, frontier_table, trade_dataset

    cases = pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()
    cells = cells_table(cases, state.rule) if len(cases) else pd.DataFrame()
    frontier = frontier_table(state.designs, state.searches, cells,
                              state.spec.trade.frontier.threshold)
    saved = cases_saved(state.rule, [cell_result(state.rule, c.k, c.n)
                                     for c in state.cells.values() if c.n])
    static = {"spec_hash": manifest["spec_hash"], "run_id": manifest["run_id"]}
    write_parquet(cells, store.root / "cells.parquet", static)
    write_parquet(frontier, store.root / "frontier.parquet", static)
    ds = trade_dataset(cells, state.designs, {"trade": state.spec.trade.name,
                                              "spec_hash": manifest["spec_hash"]})
    from ..io import to_netcdf_local, write_atomic

    write_atomic(store.root / "trade.nc", lambda tmp: to_netcdf_local(ds, tmp), force=True)
    manifest.update(status="complete", cases_flown=flown, cases_reused=reused,
                    wall_s=round(wall, 3), cases_saved=saved,
                    frontier=frontier.to_dict(orient="records"))
    store.write_manifest(manifest)
    return TradeRun(store.root, state.designs, cells, frontier, flown, reused, wall, saved)
