"""Re-scoring a run with other success criteria, without re-flying (docs/architecture.md#rescore).

The new criteria (deploy box, minimum separation, minimum hover height) are applied to the
stored case columns (``chute_deploy_mach``, ``chute_deploy_q_pa``, ``min_separation_m``,
``hover_alt_agl_m``) against the limits the run flew with (:func:`run_limits`, from the
manifest). Each case gets a ``rescore`` status:

* ``""``: unchanged; ``"changed"``: its outcome moved, exactly (what the physics or the
  criterion would have given);
* ``"approximate"``: moved by a metric that is not what the physics checks (a tightened
  physics separation limit: the physics arms its check only once the bodies have been the
  limit apart, the metric is the closest approach of any closing or passing episode);
* ``"needs_refly"``: the run's physics stopped or failed the case at the old limit and the new
  one relaxes it, so what follows was never flown (an out-of-box deploy inside the new box,
  whose later outcome the executive did not record; a recontact or a "no hover above h_min"
  under a lower limit): the stored outcome is kept, so p_success is a lower bound where
  ``n_needs_refly > 0``.

Tightening is exact for the cases it moves (a tightened hover height misses a case that
dipped below it before a hover captured above it: the table stores no pre-hover minimum);
relaxing a criterion applied after the run is exact; relaxing a physics limit is not (re-fly
with ``edlmc campaign run`` and the new ``[success]``).
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..config import ConfigError
from ..executive import OUTCOMES
from . import stats
from .owned import FORMAT, read_run_manifest

#: The four deploy-box limits, in ``--deploy-box`` order.
BOX_KEYS = ("mach_min", "mach_max", "q_min_pa", "q_max_pa")
SEPARATION_PARAM = "helicopter.limits.min_separation_m"
HOVER_PARAM = "helicopter.hover.h_min_m"


@dataclass(frozen=True)
class Criteria:
    """Criteria to re-score with (None: as run). ``deploy_box``: (Mach min, Mach max, q min
    [Pa], q max [Pa])."""

    deploy_box: tuple[float, float, float, float] | None = None
    min_separation_m: float | None = None
    min_hover_agl_m: float | None = None

    def __post_init__(self) -> None:
        b = self.deploy_box
        if b is not None and not (len(b) == 4 and all(math.isfinite(x) for x in b)
                                  and 0 <= b[0] < b[1] and 0 <= b[2] < b[3]):
            raise ConfigError("<options>", "--deploy-box", f"{b}; allowed MACH_MIN,MACH_MAX,"
                              "Q_MIN,Q_MAX with 0 <= min < max")
        for key, v in (("--min-separation-m", self.min_separation_m),
                       ("--min-hover-agl-m", self.min_hover_agl_m)):
            if v is not None and not (math.isfinite(v) and v >= 0):
                raise ConfigError("<options>", key, f"{v}; allowed a number >= 0")


@dataclass(frozen=True)
class RunLimits:
    """The limits a run flew with, and whether the physics enforced them (ended the case)."""

    deploy_box: tuple[float, float, float, float] | None
    min_separation_m: float | None
    separation_physics: bool
    min_hover_agl_m: float | None
    hover_physics: bool


def run_limits(manifest: Mapping[str, Any]) -> RunLimits:
    """The run's limits from its manifest (``as_run``: vehicle as flown, criteria)."""
    run = manifest.get("as_run") or {}
    veh = run.get("vehicle") or {}
    box = (veh.get("parachute") or {}).get("deploy_box")
    box_t = tuple(float(box[k]) for k in BOX_KEYS) if isinstance(box, dict) else None
    params = run.get("criteria_params") or {}
    success = (run.get("campaign") or {}).get("success") or {}
    heli = veh.get("helicopter") or {}

    def limit(param: str, crit: str, physics_value: Any, physics: bool) -> tuple[Any, bool]:
        if param in params:
            return float(params[param]), True
        if crit in (run.get("posthoc_criteria") or []) and success.get(crit) is not None:
            return float(success[crit]), False
        return (float(physics_value), True) if physics and physics_value is not None \
            else (None, False)

    sep, sep_phys = limit(SEPARATION_PARAM, "min_separation_m",
                          (heli.get("limits") or {}).get("min_separation_m"),
                          bool(heli) and bool(heli.get("recontact_check", True)))
    hov, hov_phys = limit(HOVER_PARAM, "min_hover_agl_m",
                          (heli.get("hover") or {}).get("h_min_m"), bool(heli))
    return RunLimits(box_t, sep, sep_phys, hov, hov_phys)  # type: ignore[arg-type]


def in_box(cases: pd.DataFrame, box: tuple[float, float, float, float]) -> np.ndarray:
    """Cases whose chute deployed inside ``box`` (bool)."""
    m = cases["chute_deploy_mach"].to_numpy(dtype=float)
    q = cases["chute_deploy_q_pa"].to_numpy(dtype=float)
    with np.errstate(invalid="ignore"):
        return (np.isfinite(m) & np.isfinite(q) & (m >= box[0]) & (m <= box[1])
                & (q >= box[2]) & (q <= box[3]))


class _Scored:
    """Outcome, detail and status arrays being re-scored."""

    def __init__(self, cases: pd.DataFrame):
        self.outcome = cases["outcome"].astype(str).to_numpy().copy()
        self.detail = cases["failure_detail"].astype(str).to_numpy().copy()
        self.status = np.full(len(cases), "", dtype=object)

    def move(self, mask: np.ndarray, outcome: str, details: list[str], status: str) -> None:
        for i, d in zip(np.flatnonzero(mask), details, strict=True):
            self.outcome[i], self.detail[i] = outcome, d
            self.status[i] = status if self.status[i] in ("", "changed") else self.status[i]

    def refly(self, mask: np.ndarray) -> None:
        self.status[mask] = "needs_refly"


def _rescore_box(s: _Scored, cases: pd.DataFrame, box: tuple[float, ...]) -> None:
    m = cases["chute_deploy_mach"].to_numpy(dtype=float)
    q = cases["chute_deploy_q_pa"].to_numpy(dtype=float)
    reached = np.isfinite(m) & np.isfinite(q)
    inside = in_box(cases, box)  # type: ignore[arg-type]
    out = s.outcome == "chute_deploy_out_of_box"
    move = reached & ~inside & ~out
    details = []
    for i in np.flatnonzero(move):
        for lim, val, what, rel, unit in ((box[0], m[i], "Mach", "<", ""),
                                          (box[1], m[i], "Mach", ">", ""),
                                          (box[2], q[i], "q", "<", " Pa"),
                                          (box[3], q[i], "q", ">", " Pa")):
            if (val < lim) if rel == "<" else (val > lim):
                key = BOX_KEYS[[box[0], box[1], box[2], box[3]].index(lim)]
                details.append(f"rescore: chute_deploy {what} {val:.3g}{unit} {rel} {key} = "
                               f"{lim:g}{unit}")
                break
    s.move(move, "chute_deploy_out_of_box", details, "changed")
    s.refly(reached & inside & out)


def _rescore_min(s: _Scored, x: np.ndarray, old: float | None, physics: bool, new: float,
                 outcome: str, criterion: str, physics_marker: str, what: str,
                 approximate: bool) -> None:
    """One minimum criterion (metric ``x`` >= ``new``) against the run's ``old`` limit."""
    fin = np.isfinite(x)
    if old is not None and physics and new == old:
        return
    if old is not None and physics and new < old:  # relaxing a physics limit
        s.refly((s.outcome == outcome) & np.char.find(s.detail.astype(str), physics_marker) >= 0)
        return
    ok = s.outcome == "success"
    with np.errstate(invalid="ignore"):
        bad = ok & fin & (x < new)
        if old is not None and physics:  # the physics passed those below its own limit
            bad &= x >= old
    details = [f"rescore: {what} {x[i]:.4g} < {new:g} m" for i in np.flatnonzero(bad)]
    s.move(bad, outcome, details, "approximate" if physics and approximate else "changed")
    if old is not None and not physics and new < old:  # relaxing a criterion applied after
        back = ((s.outcome == outcome) & fin & (x >= new)
                & np.char.startswith(s.detail.astype(str), f"campaign criterion {criterion}"))
        s.move(back, "success", [""] * int(back.sum()), "changed")


def rescore_cases(cases: pd.DataFrame, run: RunLimits, new: Criteria) -> pd.DataFrame:
    """``cases`` with outcomes re-scored under ``new`` (see the module doc) and a ``rescore``
    status column."""
    s = _Scored(cases)
    if new.deploy_box is not None:
        _rescore_box(s, cases, new.deploy_box)
    if new.min_separation_m is not None and "min_separation_m" in cases:
        _rescore_min(s, cases["min_separation_m"].to_numpy(dtype=float), run.min_separation_m,
                     run.separation_physics, new.min_separation_m, "recontact",
                     "min_separation_m", "separation below the minimum",
                     "min_separation_m", approximate=True)
    if new.min_hover_agl_m is not None and "hover_alt_agl_m" in cases:
        physics = run.hover_physics
        _rescore_min(s, cases["hover_alt_agl_m"].to_numpy(dtype=float), run.min_hover_agl_m,
                     physics, new.min_hover_agl_m,
                     "ground_impact" if physics else "timeline_short", "min_hover_agl_m",
                     "no hover above h_min", "no hover above h_min: hover_alt_agl_m",
                     approximate=False)
    out = cases.copy()
    out["outcome"] = pd.Categorical(s.outcome, categories=OUTCOMES)
    out["success"] = s.outcome == "success"
    out["failure_detail"] = s.detail.astype(str)
    out["rescore"] = s.status.astype(str)
    return out


def given_box(cases: pd.DataFrame, box: tuple[float, float, float, float] | None,
              confidence: float = 0.95) -> pd.DataFrame:
    """Per site elevation: ``n_deploy_in_box`` and p_success given a deploy inside ``box``
    with its Wilson interval (``p_success_given_box``, ``ci_low_given_box``,
    ``ci_high_given_box``)."""
    rows = []
    inside = in_box(cases, box) if box is not None else np.zeros(len(cases), dtype=bool)
    ok = cases["outcome"].astype(str).to_numpy() == "success"
    site = cases["site_mola_km"].to_numpy(dtype=float)
    for h in np.unique(site):
        sel = (site == h) & inside
        n, k = int(sel.sum()), int((sel & ok).sum())
        lo, hi = stats.wilson_interval(k, n, confidence)
        rows.append({"site_mola_km": float(h), "n_deploy_in_box": n,
                     "p_success_given_box": k / n if n else math.nan,
                     "ci_low_given_box": float(lo), "ci_high_given_box": float(hi)})
    return pd.DataFrame(rows, columns=["site_mola_km", "n_deploy_in_box",
                                       "p_success_given_box", "ci_low_given_box",
                                       "ci_high_given_box"])


def rescored_table(cases: pd.DataFrame, box: tuple[float, float, float, float] | None,
                   as_run: Any = None) -> pd.DataFrame:
    """:func:`.stats.feasibility` of re-scored cases (with the run's footprint columns when
    ``as_run`` names its target) plus per elevation ``n_rescored`` (outcome moved),
    ``n_approximate``, ``n_needs_refly`` and the :func:`given_box` columns."""
    from .footprint import frame_of, with_footprint_columns

    table = with_footprint_columns(stats.feasibility(cases), cases, frame_of(as_run))
    st = cases["rescore"].astype(str)
    extra = (cases.assign(n_rescored=st.isin(("changed", "approximate")),
                          n_approximate=st == "approximate", n_needs_refly=st == "needs_refly")
             .groupby("site_mola_km", sort=True)[["n_rescored", "n_approximate",
                                                  "n_needs_refly"]].sum().astype(int)
             .reset_index())
    return table.merge(extra, on="site_mola_km").merge(given_box(cases, box), on="site_mola_km")


@dataclass
class Rescore:
    """Result of :func:`rescore`: the table written to ``path``, the re-scored cases, the
    criteria used (``new`` with the run's values filled in) and the run's limits."""

    path: Path
    table: pd.DataFrame
    cases: pd.DataFrame
    criteria: Criteria
    run: RunLimits


def _protected(root: Path, out: Path) -> bool:
    """True for a path that is one of the run's own files (never replaced by a rescore)."""
    from .owned import ROOT_DIRS, ROOT_FILES

    real = out.resolve()
    if real.parent == root.resolve() and (real.name in ROOT_FILES or real.name in ROOT_DIRS):
        return True
    return any(real.is_relative_to(root.resolve() / d) for d in ROOT_DIRS)


def rescore(run: str | Path, criteria: Criteria, out: str | Path | None = None,
            force: bool = False) -> Rescore:
    """Re-score the cases of run directory ``run`` under ``criteria`` and write the new
    feasibility table to ``out`` (default ``RUN/rescored-<hash>.parquet``, the hash of the
    criteria and the run's spec hash; an existing ``out`` needs ``force``, the run's own
    files are never replaced)."""
    from .store import load_cases, write_parquet

    root = Path(run)
    m = read_run_manifest(root, FORMAT, "; a comparison: give DIR/<vehicle>")
    limits = run_limits(m)
    if criteria.deploy_box is not None and limits.deploy_box is None:
        raise ConfigError("<options>", "--deploy-box", "the run's vehicle has no parachute "
                          "deploy box")
    used = Criteria(criteria.deploy_box or limits.deploy_box,
                    criteria.min_separation_m, criteria.min_hover_agl_m)
    cases = rescore_cases(load_cases(root), limits, criteria)
    table = rescored_table(cases, used.deploy_box, m.get("as_run"))
    meta = {"criteria": asdict(used), "run_limits": asdict(limits),
            "spec_hash": m.get("spec_hash"), "run_id": m.get("run_id")}
    if out is None:
        digest = hashlib.sha256(json.dumps(meta, sort_keys=True).encode()).hexdigest()[:12]
        path, force = root / f"rescored-{digest}.parquet", True  # same criteria, same table
    else:
        path = Path(out)
        if _protected(root, path):
            raise ConfigError(path, None, "is one of the run's own files; a rescore never "
                              "replaces them: choose another --out")
    if not force and path.exists():
        raise ConfigError(path, None, "exists; use --force to overwrite it")
    write_parquet(table, path, meta)
    return Rescore(path, table, cases, used, limits)


def rescore_text(r: Rescore) -> str:
    """The re-scored feasibility summary, the exactness notes and p_success given the box."""
    lines = [stats.summary_text(r.table, r.cases)]
    n_moved, n_apx = int(r.table["n_rescored"].sum()), int(r.table["n_approximate"].sum())
    n_refly = int(r.table["n_needs_refly"].sum())
    lines.append(f"rescored: {n_moved} case(s) changed outcome"
                 + (f" ({n_apx} approximately: a separation metric, not the physics' armed "
                    "check)" if n_apx else ""))
    if n_refly:
        lines.append(f"{n_refly} case(s) cannot be re-scored without re-flying (the run's "
                     "physics stopped or failed them at a limit the new criteria relax): "
                     "their stored outcome is kept, so p_success is a lower bound there")
    lines.append(given_box_text(r.table, r.criteria.deploy_box))
    lines.append(f"table written: {r.path}")
    return "\n".join(lines)


def given_box_text(table: pd.DataFrame, box: tuple[float, ...] | None) -> str:
    """Plain-text p_success given a deploy inside ``box``, per elevation."""
    if box is None:
        return "p_success given a deploy inside the box: no deploy box (no parachute)"
    lines = [f"p_success given a deploy inside the box (Mach {box[0]:g}-{box[1]:g}, q "
             f"{box[2]:g}-{box[3]:g} Pa):",
             f"{'site_km':>8} {'n_in_box':>8} {'p':>7} {'ci_low':>7} {'ci_high':>7}"]
    for r in table.itertuples(index=False):
        lines.append(f"{r.site_mola_km:8.2f} {r.n_deploy_in_box:8d} "
                     f"{r.p_success_given_box:7.4f} {r.ci_low_given_box:7.4f} "
                     f"{r.ci_high_given_box:7.4f}")
    return "\n".join(lines)


__all__ = ["BOX_KEYS", "Criteria", "Rescore", "RunLimits", "given_box", "given_box_text",
           "in_box", "rescore", "rescore_cases", "rescore_text", "rescored_table", "run_limits"]
