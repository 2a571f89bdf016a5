"""Replay: re-fly cases of a finished run from its manifest (docs/architecture.md#replay).

A case's inputs depend only on (root seed, case id, input) and the physics lanes are
independent, so case ``k`` flown alone (a chunk of one) gives its case-table row bit for bit:
:func:`replay_case` re-resolves the campaign from ``DIR/manifest.json`` (the campaign as run,
``as_run``, and the directory its relative paths were taken from, ``inputs.base_dir``),
refuses when the vehicle or atmosphere file is missing or its SHA-256 is not the run's, or
when the campaign now resolves to another spec hash (e.g. another edlmc changed a built-in),
flies the case with full recording and compares the new row with the stored one.

:func:`refly_cases` flies a set of cases in batches and returns their rows and trajectories
(the ``[keep]`` selections of failed and worst cases, :func:`select_kept`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..config import ConfigError, diff_keys
from .owned import FORMAT, MANIFEST, read_run_manifest
from .runner import ChunkTask, fly_batch, kept_trajectories
from .spec import (
    CASE_ID_STRIDE,
    CRITERIA,
    KeepSpec,
    ResolvedCampaign,
    _file_digest,
    _jsonable,
    _resolve_path,
    campaign_from_mapping,
    resolve,
)
from .store import CampaignStore, RunIdentity, read_part


@dataclass(frozen=True)
class RunPlan:
    """A run directory's campaign, re-resolved: the plan and the manifest."""

    root: Path
    plan: ResolvedCampaign
    manifest: dict[str, Any]


def _check_input_files(root: Path, spec: Any, base_dir: Path | None,
                       digests: Mapping[str, str]) -> None:
    """Refuse a vehicle / atmosphere file that is missing or whose SHA-256 is not the run's."""
    from ..atmospheres import builtins as atmosphere_builtins
    from ..vehicles import builtin_vehicles

    c = spec.campaign
    for key, ref, names in (("vehicle", c.vehicle, builtin_vehicles()),
                            ("atmosphere", c.atmosphere, atmosphere_builtins())):
        if ref in names:
            continue
        path = Path(_resolve_path(ref, base_dir, names))
        if not path.exists():
            raise ConfigError(root, f"campaign.{key}", f"{path} is missing; replay needs the "
                              f"{key} file the run read")
        got = _file_digest(str(path), names)
        want = digests.get(key)
        if want is not None and got != want:
            raise ConfigError(root, f"campaign.{key}", f"{path} changed since the run (SHA-256 "
                              f"{str(got)[:12]}, the run's {want[:12]}); replay would fly "
                              "other inputs: restore the file or run the campaign again")


def plan_of_run(run: str | Path) -> RunPlan:
    """Re-resolve the campaign of run directory ``run`` (see the module doc); ConfigError
    when it cannot be re-resolved as run."""
    root = Path(run)
    mpath = root / MANIFEST
    m = read_run_manifest(root, FORMAT, "; a comparison: give DIR/<vehicle>")
    if not isinstance(m.get("as_run"), dict):
        raise ConfigError(mpath, "as_run", "missing: the run predates replay (re-run it)")
    as_run = m["as_run"]
    spec = campaign_from_mapping(as_run.get("campaign", {}), file=f"{mpath} (as_run.campaign)")
    got = m.get("inputs")
    inputs: dict[str, Any] = got if isinstance(got, dict) else {}
    base_dir = Path(str(inputs["base_dir"])) if inputs.get("base_dir") else None
    _check_input_files(root, spec, base_dir, as_run.get("input_files_sha256") or {})
    plan = resolve(spec, base_dir, str(root))
    if plan.spec_hash() != m.get("spec_hash"):
        from .. import __version__

        diff = diff_keys(as_run, _jsonable(plan.as_run()))
        raise ConfigError(root, "spec_hash", "the campaign resolves differently now (differs "
                          f"in: {', '.join(diff[:6]) or 'spec'}; edlmc {__version__}, the "
                          f"run's {m.get('edlmc_version')}): cannot replay it as run")
    return RunPlan(root, plan, m)


def check_case_id(root: Path, plan: ResolvedCampaign, case_id: int) -> float:
    """The site elevation [km] of ``case_id``; ConfigError unless it is a case of ``plan``."""
    c = plan.spec.campaign
    s, j = divmod(int(case_id), CASE_ID_STRIDE)
    if case_id < 0 or s >= len(c.site_mola_km) or j >= c.cases_per_site:
        raise ConfigError(root, "CASE_ID", f"{case_id} is not a case of this run; allowed: "
                          f"site index x {CASE_ID_STRIDE} + 0..{c.cases_per_site - 1}, site "
                          f"index 0..{len(c.site_mola_km) - 1}")
    return float(c.site_mola_km[s])


def stored_rows(rp: RunPlan, case_ids: Sequence[int]) -> pd.DataFrame:
    """The stored case-table rows of ``case_ids`` (those whose chunk is done), by case id;
    only the parts holding them are read."""
    store = CampaignStore(rp.root)
    ident = RunIdentity.of(rp.manifest)
    want = np.asarray(case_ids, dtype=np.int64)
    parts = []
    for c in rp.manifest.get("chunks") or []:
        ranges = c.get("case_ranges") or []
        hit = np.zeros(want.size, dtype=bool)
        for a, b in ranges:
            hit |= (want >= int(a)) & (want < int(b))
        path = store.part_path(int(c.get("id", -1)))
        if hit.any() and path.is_file():
            df = read_part(path, c, ident).to_pandas()
            parts.append(df[df["case_id"].isin(want[hit])])
    if not parts:
        return pd.DataFrame()
    return pd.concat(parts, ignore_index=True).sort_values("case_id").reset_index(drop=True)


def differing_columns(new: pd.Series, old: pd.Series) -> list[str]:
    """Columns whose values differ between two case rows (NaN equals NaN; categoricals and
    strings compared as text; a column only one row has differs)."""
    out = []
    for col in dict.fromkeys([*new.index, *old.index]):
        if col not in new.index or col not in old.index:
            out.append(str(col))
            continue
        a, b = new[col], old[col]
        if isinstance(a, str) or isinstance(b, str):
            same = str(a) == str(b)
        else:
            try:
                fa, fb = float(a), float(b)
            except (TypeError, ValueError):
                same = str(a) == str(b)
            else:
                same = fa == fb or (math.isnan(fa) and math.isnan(fb))
        if not same:
            out.append(str(col))
    return out


@dataclass
class Replay:
    """One replayed case: its new row, the stored one (None: its chunk is not done), the
    columns where they differ, and the flight (:class:`edlmc.simulation.Result`, with the
    trajectory)."""

    case_id: int
    row: pd.Series
    stored: pd.Series | None
    differences: list[str]
    result: Any
    attrs: dict[str, Any] = field(default_factory=dict)

    @property
    def reproduces(self) -> bool | None:
        """True when the replayed row equals the stored one column for column."""
        return None if self.stored is None else not self.differences

    def to_dict(self) -> dict[str, Any]:
        return {"case_id": self.case_id, **self.result.to_dict(),
                "reproduces_row": self.reproduces, "differing_columns": self.differences}

    def to_xarray(self):
        """The trajectory over ``time`` (as ``edlmc simulate --out``), with the run's
        identity and the case id as attributes."""
        ds = self.result.to_xarray()
        ds.attrs.update({k: v for k, v in self.attrs.items() if v is not None})
        return ds


def replay_case(run: str | Path, case_id: int, record_every: int = 1) -> Replay:
    """Re-fly case ``case_id`` of run directory ``run`` recording every ``record_every``-th
    step, and compare its row with the stored one (:class:`Replay`)."""
    from ..simulation import METRIC_NAMES, Result, build_phases, events_frame, trajectory_of

    if record_every < 1:
        raise ConfigError("<options>", "--record-every", f"{record_every}; allowed >= 1")
    rp = plan_of_run(run)
    site = check_case_id(rp.root, rp.plan, case_id)
    task = ChunkTask(0, np.array([case_id], dtype=np.int64), np.array([site]),
                     np.array([True]))
    f = fly_batch(rp.plan, task, record_every)
    row = f.cases.iloc[0]
    old = stored_rows(rp, [case_id])
    stored = old.iloc[0] if len(old) else None
    diff = differing_columns(row, stored) if stored is not None else []
    traj = trajectory_of(f.res, f.ctx, 0, build_phases(f.vehicle))
    result = Result(vehicle=f.vehicle.name, site_mola_km=site, outcome=str(row["outcome"]),
                    failure_detail=str(row["failure_detail"]),
                    failure_phase=str(f.res.failure_phase[0]), events=events_frame(f.res, 0),
                    metrics={k: float(row[k]) for k in METRIC_NAMES if k in row.index},
                    trajectory=traj)
    m = rp.manifest
    attrs = {"case_id": int(case_id), "campaign": m.get("name"), "run_id": m.get("run_id"),
             "spec_hash": m.get("spec_hash"), "root_seed": str(m.get("root_seed")),
             "record_every": record_every}
    return Replay(int(case_id), row, stored, diff, result, attrs)


# --------------------------------------------------------------------------------------
# [keep] selections: failed cases, worst per failure mode and per margin
# --------------------------------------------------------------------------------------

#: Margins whose largest value is the worst (the rotor limits); any other margin: smallest.
_MAX_SENSE = {col for _, col, sense, _, _ in CRITERIA if sense == "max"}


def select_kept(cases: pd.DataFrame, keep: KeepSpec) -> np.ndarray:
    """Case ids ``[keep]`` selects by outcome (sorted): every failed case (``failed``), the
    ``worst_per_mode`` cases of each failure outcome at the lowest site elevations (where that
    failure is the least expected), and the ``worst_per_margin`` cases of each
    ``worst_margins`` column with the smallest value (largest for the rotor maxima
    ``max_rotor_*``, ``max_ct_sigma``). Ties go to the lower case id, so the selection does not
    depend on chunking."""
    ids = cases["case_id"].to_numpy(dtype=np.int64)
    outcome = cases["outcome"].astype(str).to_numpy()
    failed = outcome != "success"
    chosen: list[np.ndarray] = []
    if keep.failed:
        chosen.append(ids[failed])
    if keep.worst_per_mode > 0:
        site = cases["site_mola_km"].to_numpy(dtype=float)
        for mode in sorted(set(outcome[failed].tolist())):
            sel = np.flatnonzero(outcome == mode)
            # worst = at the lowest site (where the failure is the least expected), then id
            order = np.lexsort((ids[sel], site[sel]))
            chosen.append(ids[sel[order[:keep.worst_per_mode]]])
    for col in keep.worst_margins:
        if col not in cases or keep.worst_per_margin <= 0:
            continue
        x = cases[col].to_numpy(dtype=float)
        fin = np.flatnonzero(np.isfinite(x))
        key = -x[fin] if col in _MAX_SENSE else x[fin]
        order = np.lexsort((ids[fin], key))
        chosen.append(ids[fin[order[:keep.worst_per_margin]]])
    return np.unique(np.concatenate(chosen)) if chosen else np.zeros(0, np.int64)


def refly_cases(plan: ResolvedCampaign, case_ids: np.ndarray, record_every: int,
                batch: int) -> tuple[pd.DataFrame, list[dict[str, np.ndarray]]]:
    """Fly ``case_ids`` (cases of ``plan``) in batches of ``batch``, recording every lane:
    their rows and trajectory pieces (the layout of ``trajectories.parts``)."""
    from ..simulation import build_phases
    from ..vehicles.params import BATCH_KEYS, batch_groups
    from .dispersions import sample_inputs

    ids = np.sort(np.asarray(case_ids, dtype=np.int64))
    sites = np.asarray(plan.spec.campaign.site_mola_km, dtype=float)[ids // CASE_ID_STRIDE]
    rows, pieces = [], []
    bkeys = {k: d for k, d in plan.dispersions.items() if k in BATCH_KEYS}
    for s in range(0, ids.size, max(1, batch)):
        cid, site = ids[s:s + batch], sites[s:s + batch]
        groups = (batch_groups(sample_inputs(bkeys, plan.root_seed, cid)) if bkeys
                  else [np.arange(cid.size)])
        for g in groups:
            task = ChunkTask(-1, cid[g], site[g], np.ones(g.size, dtype=bool))
            f = fly_batch(plan, task, record_every)
            rows.append(f.cases)
            pieces.append(kept_trajectories(f.res, f.ctx, task, f.cases,
                                            build_phases(f.vehicle)))
    df = pd.concat(rows, ignore_index=True) if rows else pd.DataFrame()
    return df, pieces


__all__ = ["Replay", "RunPlan", "check_case_id", "differing_columns", "plan_of_run",
           "refly_cases", "replay_case", "select_kept", "stored_rows"]
