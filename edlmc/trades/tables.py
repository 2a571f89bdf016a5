"""A trade's tables: one row per cell, one per design, and the design × elevation dataset.

* :func:`cells_table`: per (design, elevation): n, successes, p, the look interval of the
  sequential rule (``ci_low``/``ci_high``) and the plain 95 % Wilson interval, the decision per
  threshold, counts per failure mode, and p1/p50/p99 of the key margins
  (:data:`edlmc.campaigns.stats.KEY_MARGINS`);
* :func:`frontier_table`: per design: its variables, the highest feasible elevation at the
  frontier threshold with its bracket, cells and cases flown, monotonicity violations;
* :func:`trade_dataset`: the cells table as an :class:`xarray.Dataset` over
  (design, site_mola_km) with units and long names (``trade.nc``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..campaigns.stats import FAILURE_MODES, KEY_MARGINS, wilson_interval
from .sequential import SequentialRule

PERCENTILES: tuple[int, ...] = (1, 50, 99)


def decision_column(p: float) -> str:
    """``decision_p0.99`` for threshold 0.99."""
    return f"decision_p{p:g}"


def cells_table(cases: pd.DataFrame, rule: SequentialRule) -> pd.DataFrame:
    """One row per (design_id, site_mola_km) of ``cases`` (see module)."""
    rows = []
    outcome = cases["outcome"].astype(str)
    for (d, h), idx in cases.groupby(["design_id", "site_mola_km"], sort=True).groups.items():
        o = outcome.loc[idx]
        n, k = int(o.size), int((o == "success").sum())
        lo, hi = rule.bounds(k, n)
        wlo, whi = wilson_interval(k, n, 0.95)
        row: dict[str, Any] = {"design_id": int(d), "site_mola_km": float(h), "n": n,
                               "n_success": k, "p_success": k / n, "ci_low": lo,
                               "ci_high": hi, "wilson95_low": float(wlo),
                               "wilson95_high": float(whi)}
        for p, dec in rule.decisions(k, n).items():
            row[decision_column(p)] = dec
        row.update({f"n_{m}": int((o == m).sum()) for m in FAILURE_MODES})
        sub = cases.loc[idx]
        for m in KEY_MARGINS:
            v = sub[m].to_numpy(dtype=float) if m in sub else np.full(n, np.nan)
            v = v[np.isfinite(v)]
            for q in PERCENTILES:
                row[f"{m}_p{q:02d}"] = float(np.percentile(v, q)) if v.size else math.nan
        rows.append(row)
    return pd.DataFrame(rows)


def frontier_table(designs: pd.DataFrame, searches: Mapping[int, Mapping[float, Any]],
                   cells: pd.DataFrame, primary: float) -> pd.DataFrame:
    """One row per design (see module): per threshold p, ``highest_feasible_km_p<p>`` and
    ``frontier_upper_km_p<p>``; without suffix, those of the ``primary`` threshold."""
    out = designs.copy()
    ids = [int(d) for d in designs["design_id"]]
    for p in searches[ids[0]]:
        brackets = [searches[d][p].bracket() for d in ids]
        out[f"highest_feasible_km_p{p:g}"] = [b[0] for b in brackets]
        out[f"frontier_upper_km_p{p:g}"] = [b[1] for b in brackets]
    out["threshold"] = primary
    out["highest_feasible_km"] = out[f"highest_feasible_km_p{primary:g}"]
    out["frontier_upper_km"] = out[f"frontier_upper_km_p{primary:g}"]
    n_cells = cells.groupby("design_id").size() if len(cells) else pd.Series(dtype=int)
    n_cases = cells.groupby("design_id")["n"].sum() if len(cells) else pd.Series(dtype=int)
    out["n_cells"] = [int(n_cells.get(d, 0)) for d in ids]
    out["n_cases"] = [int(n_cases.get(d, 0)) for d in ids]
    out["monotone_violations"] = [sum(len(s.monotone_violations) for s in searches[d].values())
                                  for d in ids]
    return out


_UNITS = {"site_mola_km": ("km", "site elevation above the MOLA areoid"),
          "n": ("1", "cases flown"), "n_success": ("1", "successful cases"),
          "p_success": ("1", "fraction of successful cases"),
          "ci_low": ("1", "lower bound of the sequential rule's look interval"),
          "ci_high": ("1", "upper bound of the sequential rule's look interval"),
          "wilson95_low": ("1", "95 % Wilson interval, lower bound"),
          "wilson95_high": ("1", "95 % Wilson interval, upper bound")}


def trade_dataset(cells: pd.DataFrame, designs: pd.DataFrame,
                  attrs: Mapping[str, Any] | None = None):
    """The cells table over (design, site_mola_km); a cell not sampled is NaN / ''."""

    ds = cells.set_index(["design_id", "site_mola_km"]).to_xarray()
    ds = ds.rename({"design_id": "design"})
    for name in designs.columns:
        if name != "design_id":
            ds.coords[name] = ("design", designs.set_index("design_id")[name]
                               .reindex(ds["design"].values).to_numpy())
    for name, var in ds.variables.items():
        unit, long = _UNITS.get(str(name), ("1", str(name).replace("_", " ")))
        if str(name).startswith(("n_",)):
            long = f"cases ending in {str(name)[2:]}"
        for m in KEY_MARGINS:
            if str(name).startswith(m + "_p"):
                unit = "Pa" if m.endswith("_pa") else "m"
                long = f"{m} percentile {str(name)[-2:]}"
        var.attrs.setdefault("units", unit)
        var.attrs.setdefault("long_name", long)
    ds.attrs.update({k: str(v) for k, v in (attrs or {}).items()})
    return ds


def load_trade_dir(directory: str | Path) -> tuple[dict[str, Any], pd.DataFrame, pd.DataFrame]:
    """(manifest, designs, frontier) of a finished trade directory, or a ConfigError."""
    from ..campaigns.owned import TRADE_FORMAT, read_run_manifest
    from ..config import ConfigError

    root = Path(directory)
    manifest = read_run_manifest(root, TRADE_FORMAT)
    if manifest.get("status") != "complete" or not (root / "frontier.parquet").is_file():
        raise ConfigError(root, None, f"trade not complete (status "
                          f"{str(manifest.get('status'))[:20]}); continue it with "
                          "`edlmc trade run ... --resume`")
    return (manifest, pd.read_parquet(root / "designs.parquet"),
            pd.read_parquet(root / "frontier.parquet"))
