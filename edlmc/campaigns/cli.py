"""``edlmc campaign run | summary | report`` (docs/architecture.md#command-line; comparisons:
docs/architecture.md#comparisons), a typer sub-app mounted by
:mod:`edlmc.cli` as ``app.add_typer(campaign_app, name="campaign")``."""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import typer

campaign_app = typer.Typer(add_completion=False, no_args_is_help=True,
                           help="Monte Carlo campaigns: run them, summarise them.")


def _user_errors(fn: Callable[..., Any]) -> Callable[..., Any]:
    """:func:`edlmc.cli.user_errors`, imported at call time (no import cycle)."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        from ..cli import user_errors

        return user_errors(fn)(*args, **kwargs)

    return wrapper


def _parse_sites(text: str | None) -> list[float] | None:
    from ..config import ConfigError

    if text is None:
        return None
    try:
        vals = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise ConfigError("<command line>", "--site-mola-km",
                          f"{text!r} is not a comma-separated list of numbers (e.g. -2,0,5)"
                          ) from None
    if not vals:
        raise ConfigError("<command line>", "--site-mola-km", "empty list")
    return vals


@campaign_app.command("run")
@_user_errors
def run_cmd(
    campaign: str = typer.Argument(..., help="Built-in campaign (mad-highlands), built-in "
                                   "comparison (landers-vs-mad) or TOML path (a built-in "
                                   "name always means the built-in)."),
    out: Path | None = typer.Option(None, "--out", help="Output directory "
                                    "(default: runs/<campaign name>)."),
    cases: int | None = typer.Option(None, "--cases", min=1, help="Cases per site elevation."),
    site_mola_km: str | None = typer.Option(None, "--site-mola-km",
                                            help="Comma-separated site elevations in km, e.g. "
                                                 "-2,0,5 (replaces the campaign's)."),
    seed: int | None = typer.Option(None, "--seed", min=0, help="Root seed."),
    workers: int | None = typer.Option(None, "--workers", min=0,
                                       help="Local worker processes (0: in-process, no dask; "
                                            "default: one per core)."),
    scheduler: str | None = typer.Option(None, "--scheduler",
                                         help="Address of an existing dask scheduler, "
                                              "tcp://HOST:PORT."),
    connect_timeout: float = typer.Option(10.0, "--connect-timeout", min=0.001,
                                          help="Seconds the --scheduler has to answer."),
    chunk_size: int | None = typer.Option(None, "--chunk-size", min=1,
                                          help="Most cases per task (fewer cases are split "
                                               "evenly over the workers)."),
    resume: bool = typer.Option(False, "--resume", help="Continue DIR: compute only the "
                                                        "missing chunks."),
    force: bool = typer.Option(False, "--force", help="Start an existing edlmc campaign DIR "
                               "again (deletes only edlmc's files in it)."),
    quiet: bool = typer.Option(False, "--quiet", help="No progress output."),
) -> None:
    """Run a campaign; write DIR/manifest.json, cases/, feasibility.parquet, trajectories.nc.

    A comparison (a TOML with a [comparison] table) flies each of its vehicles as such a
    campaign in DIR/<vehicle>/ and writes DIR/comparison.json and DIR/comparison.parquet.
    """
    from . import stats
    from .api import run_campaign
    from .compare import is_comparison

    options = dict(out=out, cases=cases, site_mola_km=_parse_sites(site_mola_km), seed=seed,
                   workers=workers, scheduler=scheduler, chunk_size=chunk_size,
                   resume=resume, force=force, progress=not quiet,
                   connect_timeout=connect_timeout)
    try:
        if is_comparison(campaign):
            _run_comparison(campaign, options)
            return
        r = run_campaign(campaign, **options)  # type: ignore[arg-type]
    except KeyboardInterrupt:
        raise typer.Exit(code=130) from None
    if r.feasibility is not None:
        typer.echo(stats.summary_text(r.feasibility))
    rate = r.cases_per_s
    typer.echo(f"{r.status}: {r.n_done}/{r.n_cases} cases in {r.out} "
               f"({r.computed} computed in {r.wall_s:.1f} s"
               + (f", {rate:.2f} cases/s" if math.isfinite(rate) else "") + ")")
    if r.errors:
        for e in r.errors:
            typer.echo(f"chunk {e['chunk']} (case ids {e['case_ids']}): {e['error']}", err=True)
        raise typer.Exit(code=1)


def _run_comparison(comparison: str, options: dict[str, Any]) -> None:
    from .compare import run_comparison

    c = run_comparison(comparison, **options)
    for key, r in c.runs.items():
        typer.echo(f"{key}: {r.status}: {r.n_done}/{r.n_cases} cases in {r.out} "
                   f"({r.computed} computed in {r.wall_s:.1f} s)")
    if c.table is not None:
        _echo_how_high(c.table)
    typer.echo(f"{c.status}: comparison in {c.out} ({c.wall_s:.1f} s); report: "
               f"edlmc campaign report {c.out}")
    errors = [(k, e) for k, r in c.runs.items() for e in r.errors]
    for k, e in errors:
        typer.echo(f"{k}: chunk {e['chunk']} (case ids {e['case_ids']}): {e['error']}", err=True)
    if errors:
        raise typer.Exit(code=1)


def _json_rows(table: Any) -> list[dict[str, Any]]:
    rows = []
    for rec in table.to_dict(orient="records"):
        clean = {}
        for k, v in rec.items():
            if hasattr(v, "item"):
                v = v.item()
            if isinstance(v, float) and not math.isfinite(v):
                v = None
            clean[k] = v
        rows.append(clean)
    return rows


@campaign_app.command("summary")
@_user_errors
def summary_cmd(
    directory: Path = typer.Argument(..., help="Campaign output directory."),
    as_json: bool = typer.Option(False, "--json", help="Print the feasibility rows as JSON."),
) -> None:
    """Feasibility by site elevation, the elevation figures and the failure modes of DIR
    (of every vehicle and how high each can land, for a comparison DIR)."""
    from . import stats
    from .compare import is_comparison_dir
    from .store import load_cases

    if is_comparison_dir(directory):
        _comparison_summary(directory, as_json)
        return
    cases = load_cases(directory)
    table = stats.feasibility(cases)
    note = partial_note(directory)
    if as_json:
        if note:
            typer.echo(note, err=True)
        typer.echo(json.dumps(_json_rows(table), indent=1))
        return
    if note:
        typer.echo(note)
    typer.echo(stats.summary_text(table, cases))
    _echo_given_box(directory, cases)


def _echo_given_box(directory: Path, cases: Any) -> None:
    """p_success given a deploy inside the run's box (:mod:`.rescore`), per elevation."""
    from .owned import MANIFEST, read_manifest
    from .rescore import given_box, given_box_text, run_limits

    if not (Path(directory) / MANIFEST).is_file():
        return
    box = run_limits(read_manifest(Path(directory) / MANIFEST)).deploy_box
    if box is not None:
        typer.echo(given_box_text(given_box(cases, box), box))


def _echo_how_high(table: Any) -> None:
    from .compare_stats import P_HALF, how_high, how_high_text

    typer.echo("How high can each land?")
    typer.echo(how_high_text(how_high(table)))
    typer.echo(how_high_text(how_high(table, P_HALF), P_HALF))


def _comparison_summary(directory: Path, as_json: bool) -> None:
    from . import stats
    from .compare import load_comparison_table
    from .compare_stats import P_HALF, how_high

    table = load_comparison_table(directory)
    high = how_high(table)
    notes = [n for n in (partial_note(directory / str(k)) for k in table["vehicle"].unique())
             if n]
    if as_json:
        for n in notes:
            typer.echo(n, err=True)
        typer.echo(json.dumps({"feasibility": _json_rows(table), "how_high": _json_rows(high),
                               "how_high_p_half": _json_rows(how_high(table, P_HALF))},
                              indent=1))
        return
    for n in notes:
        typer.echo(n)
    for key, t in table.groupby("vehicle", sort=False):
        typer.echo(f"{key}:")
        typer.echo(stats.summary_text(t.drop(columns="vehicle")))
    _echo_how_high(table)


def partial_note(directory: Path) -> str | None:
    """``"PARTIAL run (status ...): k/n chunks done ..."`` unless the manifest says the run is
    complete; None for a complete run (or a directory without a manifest)."""
    from .owned import MANIFEST, read_manifest

    if not (Path(directory) / MANIFEST).is_file():
        return None
    m = read_manifest(Path(directory) / MANIFEST)
    listed = m.get("chunks")
    chunks = listed if isinstance(listed, list) else []
    n_done = sum(1 for c in chunks if isinstance(c, dict) and c.get("status") == "done")
    status = m.get("status", "unknown")
    if status == "complete" and n_done == len(chunks):
        return None
    return (f"PARTIAL run (status {str(status)[:20]}): {n_done}/{len(chunks)} chunks done; "
            "the statistics below cover the finished chunks only (continue with "
            "`edlmc campaign run ... --resume`)")


@campaign_app.command("replay")
@_user_errors
def replay_cmd(
    directory: Path = typer.Argument(..., help="Campaign output directory."),
    case_id: int = typer.Argument(..., help="Case id (site index x 1000000 + index)."),
    out: Path | None = typer.Option(None, "--out", help="Write the trajectory as netCDF."),
    force: bool = typer.Option(False, "--force", help="Overwrite an existing --out file."),
    record_every: int = typer.Option(1, "--record-every", min=1,
                                     help="Record every k-th integration step."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Re-fly one case of DIR from its manifest: its event timeline, its full trajectory
    (--out) and whether it reproduces its case-table row (exit 1 if not)."""
    from ..cli import _print_timeline
    from ..io import check_writable, safe_replace_target, write_netcdf_atomic
    from .replay import replay_case

    if out is not None:
        safe_replace_target(out, force)
        check_writable(out)
    r = replay_case(directory, case_id, record_every)
    if out is not None:
        write_netcdf_atomic(r.to_xarray(), out, force=force)
    if as_json:
        typer.echo(json.dumps(r.to_dict(), indent=2))
    else:
        typer.echo(f"case {case_id} of {directory}")
        _print_timeline(r.result)
        verdict = {True: "yes", None: "no stored row (its chunk is not done)"}.get(
            r.reproduces, "NO, differing columns: " + ", ".join(r.differences))
        typer.echo(f"\nreproduces the case-table row: {verdict}")
        if out is not None:
            typer.echo(f"trajectory written to {out}")
    if r.reproduces is False:
        raise typer.Exit(code=1)


def _parse_box(text: str | None) -> tuple[float, float, float, float] | None:
    from ..config import ConfigError

    if text is None:
        return None
    try:
        vals = tuple(float(x) for x in text.split(","))
    except ValueError:
        vals = ()
    if len(vals) != 4:
        raise ConfigError("<command line>", "--deploy-box", f"{text!r}; allowed "
                          "MACH_MIN,MACH_MAX,Q_MIN,Q_MAX (4 numbers, q in Pa)")
    return vals


@campaign_app.command("rescore")
@_user_errors
def rescore_cmd(
    directory: Path = typer.Argument(..., help="Campaign output directory."),
    deploy_box: str | None = typer.Option(None, "--deploy-box",
                                          help="MACH_MIN,MACH_MAX,Q_MIN,Q_MAX (q in Pa)."),
    min_separation_m: float | None = typer.Option(None, "--min-separation-m",
                                                  help="Minimum separation [m]."),
    min_hover_agl_m: float | None = typer.Option(None, "--min-hover-agl-m",
                                                 help="Minimum hover height AGL [m]."),
    out: Path | None = typer.Option(None, "--out", help="Table path "
                                    "[default: DIR/rescored-<hash>.parquet]."),
    force: bool = typer.Option(False, "--force", help="Overwrite an existing --out file."),
    as_json: bool = typer.Option(False, "--json", help="Print the table rows as JSON."),
) -> None:
    """Re-score DIR with other success criteria without re-flying: a new feasibility table
    (never the run's own), the cases that cannot be re-scored exactly, and p_success given a
    deploy inside the box."""
    from .rescore import Criteria, rescore, rescore_text

    crit = Criteria(_parse_box(deploy_box), min_separation_m, min_hover_agl_m)
    r = rescore(directory, crit, out, force)
    if as_json:
        typer.echo(json.dumps({"path": str(r.path), "rows": _json_rows(r.table)}, indent=1))
        return
    typer.echo(rescore_text(r))


@campaign_app.command("report")
@_user_errors
def report_cmd(
    directory: Path = typer.Argument(..., help="Campaign output directory."),
    out: Path | None = typer.Option(None, "--out",
                                    help="Report directory, new or a previous edlmc report "
                                    "[default: DIR/report]."),
) -> None:
    """Figures (PNG) and a self-contained index.html for campaign or comparison DIR."""
    from ..reports.report import write_report
    from .compare import is_comparison_dir

    if is_comparison_dir(directory):
        from ..reports.compare_report import write_comparison_report

        typer.echo(f"report written: {write_comparison_report(directory, out)}")
        return
    typer.echo(f"report written: {write_report(directory, out)}")


__all__ = ["campaign_app"]
