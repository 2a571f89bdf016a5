"""Figures and the campaign report, built from small real runs (no synthetic data).

Runs (module scope, about a minute in all): nominal Pathfinder and InSight, a MAD nominal with
coarser helicopter steps (the same physics, a test-time vehicle file), the paper's helicopter
release case flown at α = 90° and VRS-avoiding, the validation runs, and a 2 × 3-case
``mad-highlands`` campaign with the same coarse-step vehicle. Each figure is checked for the
plotted data (line/point/bar counts), labelled axes with units, and limits that hold the data.
"""

from __future__ import annotations

import re
from html.parser import HTMLParser
from pathlib import Path

import matplotlib
import numpy as np
import pandas as pd
import pytest

import edlmc
from edlmc.reports import figures
from edlmc.reports import paper_figures as pf
from edlmc.reports.figures_campaign import HISTOGRAMS
from edlmc.reports.figures_heli import after_release, get, vi_hat

REPO = Path(__file__).resolve().parents[1]
UNIT = re.compile(r"\(.+\)\s*$")  # every axis label ends with "(unit)"


@pytest.fixture(scope="module")
def workdir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("reports")


@pytest.fixture(scope="module")
def edl_runs(workdir):
    return {"MAD": edlmc.simulate("mad", site_mola_km=5.0, record_every=1),
            "Pathfinder": edlmc.simulate("pathfinder", record_every=1),
            "InSight": edlmc.simulate("insight", record_every=1)}


@pytest.fixture(scope="module")
def release_runs():
    return pf.release_run("alpha90"), pf.release_run("vrs_avoid")


@pytest.fixture(scope="module")
def validation_rows():
    from edlmc.validation import run_validation

    return run_validation()


@pytest.fixture(scope="module")
def campaign_dir(workdir) -> Path:
    from edlmc.campaigns import run_campaign

    src = (REPO / "edlmc" / "campaigns" / "mad-highlands.toml").read_text()
    src = re.sub(r'^name = "mad-highlands"', 'name = "report-test"', src, flags=re.M)
    camp = workdir / "camp.toml"
    camp.write_text(src)
    out = workdir / "run"
    run_campaign(str(camp), out=out, cases=3, site_mola_km=[0.0, 5.0], workers=0,
                 progress=False)
    return out


@pytest.fixture(scope="module")
def cases(campaign_dir) -> pd.DataFrame:
    return pd.read_parquet(campaign_dir / "cases")


# ---------------------------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------------------------


def data_axes(fig):
    return [ax for ax in fig.axes if ax.get_visible()]


def check_labels(ax, x=True, y=True):
    if x:
        assert UNIT.search(ax.get_xlabel()), f"x label without unit: {ax.get_xlabel()!r}"
    if y:
        assert UNIT.search(ax.get_ylabel()), f"y label without unit: {ax.get_ylabel()!r}"


def inside(ax, x, y, tol=1e-6):
    """Finite points (x, y) lie within the axis limits (log axes too)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y)
    x0, x1 = sorted(ax.get_xlim())
    y0, y1 = sorted(ax.get_ylim())
    sx, sy = tol * max(abs(x0), abs(x1), 1), tol * max(abs(y0), abs(y1), 1)
    return bool(np.all((x[ok] >= x0 - sx) & (x[ok] <= x1 + sx)
                       & (y[ok] >= y0 - sy) & (y[ok] <= y1 + sy)))


def line_by_label(ax, label):
    found = [ln for ln in ax.get_lines() if ln.get_label() == label]
    assert found, f"no line {label!r} in {[ln.get_label() for ln in ax.get_lines()]}"
    return found[0]


def test_figures_are_agg_and_backend_untouched(validation_rows):
    before = matplotlib.get_backend()
    fig = figures.validation_comparison(validation_rows)
    assert type(fig.canvas).__name__ == "FigureCanvasAgg"
    assert matplotlib.get_backend() == before


# ---------------------------------------------------------------------------------------------
# EDL and validation
# ---------------------------------------------------------------------------------------------


def test_edl_comparison(edl_runs, workdir):
    fig = figures.edl_comparison(edl_runs)
    ax, az = data_axes(fig)
    for a in (ax, az):
        check_labels(a)
    assert ax.get_xscale() == "log"
    for label, r in edl_runs.items():
        ln = line_by_label(ax, label)
        x, y = ln.get_data()
        assert len(x) == len(r.trajectory["t_s"])
        np.testing.assert_allclose(y, r.trajectory["alt_mola_m"] / 1e3)
        assert inside(ax, x, y)
        line_by_label(az, label)
    # deploy and jettison marked for each of the three runs, release for MAD: marker points
    markers = [ln for ln in ax.get_lines() if ln.get_marker() in ("o", "s", "^")
               and len(ln.get_xdata()) == 1]
    assert len(markers) == 3 * 2 + 1
    dep = edl_runs["MAD"].events.set_index("name").loc["chute_deploy"]
    assert any(np.isclose(m.get_xdata()[0], dep.speed_mps)
               and np.isclose(m.get_ydata()[0], dep.alt_mola_m / 1e3) for m in markers)
    for m in markers:
        assert inside(ax, m.get_xdata(), m.get_ydata())
    fig.savefig(workdir / "edl.png")


def test_validation_comparison(validation_rows):
    fig = figures.validation_comparison(validation_rows)
    (ax,) = data_axes(fig)
    check_labels(ax, y=False)
    n = len(validation_rows)
    assert len(ax.get_yticklabels()) == n
    pts = np.concatenate([c.get_offsets()[:, 0] for c in ax.collections])
    assert len(pts) == n
    np.testing.assert_allclose(np.sort(pts), np.sort([r.error_pct for r in validation_rows]))
    bands = [p for p in ax.patches]
    assert len(bands) == n
    assert inside(ax, pts, np.zeros_like(pts))
    assert all(abs(r.tolerance_pct) <= max(np.abs(ax.get_xlim())) for r in validation_rows)


# ---------------------------------------------------------------------------------------------
# helicopter
# ---------------------------------------------------------------------------------------------


def test_heli_descent(release_runs):
    run = release_runs[0]
    s, t0 = after_release(run)
    fig = figures.heli_descent(run, limits=pf.rotor_limits(site_mola_km=pf.PAPER_SITE_MOLA_KM))
    axs = data_axes(fig)
    assert len(axs) == 6
    for i, ax in enumerate(axs):
        check_labels(ax, x=i >= 4)
        ln = line_by_label(ax, "helicopter")
        x, y = ln.get_data()
        assert len(x) == len(s["t_s"]) > 10
        assert np.isfinite(y).sum() > 10
        assert inside(ax, x, y)
    np.testing.assert_allclose(line_by_label(axs[0], "helicopter").get_ydata(), s["alt_mola_m"])
    np.testing.assert_allclose(line_by_label(axs[3], "helicopter").get_ydata(),
                               get(s, "ct_sigma"))
    np.testing.assert_allclose(line_by_label(axs[4], "helicopter").get_ydata(),
                               get(s, "omega"))
    assert line_by_label(axs[0], "helicopter").get_xdata()[0] == pytest.approx(0.0)


def test_inflow_vs_descent_ratio(release_runs):
    run = release_runs[0]
    k, f = pf.inflow_factors()
    fig = figures.inflow_vs_descent_ratio(run, k=k, f=f)
    (ax,) = data_axes(fig)
    check_labels(ax)
    mt = line_by_label(ax, "momentum theory")
    vrs = line_by_label(ax, f"VRS model (Johnson, f = {f:g}, k = {k:g})")
    # hover point: v_i = k v_h for both models
    i0 = np.argmin(np.abs(mt.get_xdata()))
    assert mt.get_ydata()[i0] == pytest.approx(k, rel=1e-3)
    assert vrs.get_ydata()[i0] == pytest.approx(k, rel=1e-3)
    sim = line_by_label(ax, "simulated trajectory")
    s, _ = after_release(run)
    zz, vv = get(s, "vz_hat"), vi_hat(s)
    assert len(sim.get_xdata()) == len(zz)
    np.testing.assert_allclose(sim.get_xdata(), -zz)
    np.testing.assert_allclose(sim.get_ydata(), vv)
    assert inside(ax, sim.get_xdata(), sim.get_ydata())


def test_vrs_boundary(release_runs):
    runs = {"α = 90°": release_runs[0], "VRS-avoiding": release_runs[1]}
    fig = figures.vrs_boundary(runs)
    (ax,) = data_axes(fig)
    check_labels(ax)
    assert len(ax.collections) >= 1  # the shaded N-X region
    for label, run in runs.items():
        ln = line_by_label(ax, label)
        s, _ = after_release(run)
        assert len(ln.get_xdata()) == len(s["t_s"])
        assert inside(ax, ln.get_xdata(), ln.get_ydata())
    rays = [t.get_text() for t in ax.texts]
    assert "α = 90°" in rays and any(t.startswith("α = 3") for t in rays)


# ---------------------------------------------------------------------------------------------
# campaign
# ---------------------------------------------------------------------------------------------


def test_p_success_vs_elevation(campaign_dir, cases):
    feas = pd.read_parquet(campaign_dir / "feasibility.parquet")
    fig = figures.p_success_vs_elevation(feas)
    (ax,) = data_axes(fig)
    check_labels(ax)
    ln = ax.get_lines()[0]
    np.testing.assert_allclose(ln.get_xdata(), sorted(cases["site_mola_km"].unique()))
    assert inside(ax, ln.get_xdata(), ln.get_ydata())
    assert inside(ax, feas["site_mola_km"], feas["ci_high"])
    # the error bars are the campaign's Wilson interval (edlmc.campaigns.stats, the one copy),
    # read from the table or, for a table without it, computed by stats
    f = feas.sort_values("site_mola_km")
    bars = errorbar_limits(ax)
    np.testing.assert_allclose(bars, f[["ci_low", "ci_high"]].to_numpy(float), atol=1e-12)
    (ax2,) = data_axes(figures.p_success_vs_elevation(feas.drop(columns=["ci_low", "ci_high"])))
    np.testing.assert_allclose(errorbar_limits(ax2), bars, atol=1e-12)


def errorbar_limits(ax) -> np.ndarray:
    """(low, high) of the first errorbar's vertical bars, one row per point."""
    seg = ax.containers[0].lines[2][0].get_segments()
    return np.array([[s[0][1], s[1][1]] for s in seg])


def test_failure_modes(cases):
    fig = figures.failure_modes(cases)
    (ax,) = data_axes(fig)
    check_labels(ax)
    heights = sum(p.get_height() for p in ax.patches)
    assert heights == len(cases)
    assert {t.get_text() for t in ax.get_legend().get_texts()} == set(
        cases["outcome"].astype(str))
    assert ax.get_ylim()[1] >= cases.groupby("site_mola_km").size().max()


def test_deploy_mach_q(cases):
    fig = figures.deploy_mach_q(cases, box=(1.1, 2.2, 250.0, 850.0))
    (ax,) = data_axes(fig)
    check_labels(ax)
    pts = np.concatenate([c.get_offsets() for c in ax.collections])
    assert len(pts) == len(cases)
    assert inside(ax, pts[:, 0], pts[:, 1])
    assert inside(ax, [250.0, 850.0], [1.1, 2.2])  # the box is in view
    assert len(ax.patches) == 1


def test_metric_histograms(cases):
    fig = figures.metric_histograms(cases, min_separation_m=10.0)
    axs = data_axes(fig)
    assert len(axs) == 3
    for ax, col in zip(axs, HISTOGRAMS, strict=True):
        check_labels(ax)
        n = int(np.isfinite(cases[col].to_numpy(float)).sum())
        counted = sum(p.get_height() for p in ax.patches)
        assert counted == n
        if n:
            v = cases[col].to_numpy(float)
            assert inside(ax, v, np.zeros_like(v))
    assert np.isfinite(cases["release_alt_agl_m"]).any()  # the helicopter was released


def test_separation_metric_is_what_the_criterion_tests(cases):
    """A success never shows min_separation_m below the recontact minimum (the check ends the
    run there), and the raw closest approach is never above it: the criterion's quantity is
    the raw one restricted to the armed samples."""
    lim = 10.0  # mad-highlands [success] min_separation_m, handed to the physics
    released = cases[np.isfinite(cases["release_alt_agl_m"])]
    assert len(released), "no helicopter released: the test would be vacuous"
    ok = released[released["success"]]
    sep = ok["min_separation_m"].to_numpy(float)
    assert not (sep[np.isfinite(sep)] < lim).any()
    both = released.dropna(subset=["min_separation_m", "closest_approach_m"])
    assert (both["closest_approach_m"] <= both["min_separation_m"]).all()
    # the raw approach exists wherever the criterion's does
    assert not (released["min_separation_m"].notna() & released["closest_approach_m"].isna()
                ).any()


def test_sensitivity_tornado(cases):
    rho = figures.rank_correlations(cases)
    fig = figures.sensitivity_tornado(cases, top=10)
    axs = data_axes(fig)
    cols = rho.dropna(how="all", axis=1).columns
    assert len(axs) == len(cols) >= 1
    for ax in axs:
        check_labels(ax, y=False)
        assert 0 < len(ax.patches) <= 10
        assert ax.get_xlim() == (-1.0, 1.0)
    labels = [t.get_text() for t in axs[0].get_yticklabels()]
    assert all(f"in_{lbl}" in rho.index for lbl in labels)


# ---------------------------------------------------------------------------------------------
# report and paper figures
# ---------------------------------------------------------------------------------------------


class _Refs(HTMLParser):
    def __init__(self):
        super().__init__()
        self.refs: list[str] = []
        self.tags: list[str] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        for k, v in attrs:
            if k in ("src", "href") and v:
                self.refs.append(v)


def test_write_report(campaign_dir, validation_rows):
    from edlmc.reports.report import write_report

    index = write_report(campaign_dir, validation=validation_rows)
    assert index == campaign_dir / "report" / "index.html"
    parser = _Refs()
    text = index.read_text(encoding="utf-8")
    parser.feed(text)
    parser.close()
    assert {"html", "head", "body", "table", "img"} <= set(parser.tags)
    # the page's own files (the inline icon is a data URI, no file)
    files = [r for r in parser.refs if not r.startswith(("#", "data:"))]
    assert files, "no figures referenced"
    for r in files:
        assert "://" not in r and not r.startswith("/")
        assert (index.parent / r).is_file(), r
    pngs = {p.name for p in index.parent.glob("*.png")}
    assert pngs == set(files)
    assert {"p_success.png", "failure_modes.png", "deploy_mach_q.png", "metrics.png",
            "sensitivity.png", "validation.png"} <= pngs
    assert "not drawn" not in text
    for section in ("Feasibility by site elevation", "Failure modes", "Validation",
                    "Campaign spec", "Margins by site elevation", "Worst cases",
                    "Dispersions as run"):
        assert section in text
    assert "p_convergence.png" in pngs
    _check_review_tables(text, pd.read_parquet(campaign_dir / "cases"))
    _check_self_contained(index.parent / "report.html", pngs)
    # rewriting replaces the report in place and leaves no temporary directories behind
    write_report(campaign_dir, validation=False)
    assert not [p for p in campaign_dir.iterdir() if p.name.startswith(".report")]
    assert "validation.png" not in {p.name for p in (campaign_dir / "report").glob("*.png")}


def _section(text: str, anchor: str) -> str:
    """The HTML of the page's section ``anchor`` (up to the next <h2>)."""
    start = text.index(f'<h2 id="{anchor}">')
    end = text.find("<h2", start + 1)
    return text[start:end if end > 0 else None]


def _check_review_tables(text: str, cases: pd.DataFrame) -> None:
    """The dispersion table names every dispersed input (each in_<input> column of the case
    table; the atmosphere realization's in_atm_* under the atmosphere sections) with its
    distribution; the percentile table has p1/p50/p99 per site and key margin; the manifest
    is behind a <details>."""
    disp = _section(text, "dispersions")
    ins = [c.removeprefix("in_") for c in cases if c.startswith("in_")
           and not c.startswith("in_atm_")]
    assert ins
    for name in ins:
        assert f"<td class=\"l\">{name}</td>" in disp, name
    assert "atmosphere.density" in disp and "atmosphere.wind" in disp
    assert "truncated_normal" in disp and "[assumption]" in disp
    pct = _section(text, "percentiles")
    for head in ("p1", "p50", "p99", "site_mola_km", "margin"):
        assert f">{head}</th>" in pct, head
    for site in cases["site_mola_km"].unique():
        assert pct.count(f">{site:.4g}</td>") >= 3  # one row per key margin
    assert "min_separation_m" in pct and "hover_alt_agl_m" in pct
    assert "<details>" in _section(text, "spec")


def _check_self_contained(page: Path, pngs: set[str]) -> None:
    """report.html embeds every figure as a data URI and references nothing else."""
    parser = _Refs()
    parser.feed(page.read_text(encoding="utf-8"))
    parser.close()
    srcs = [r for r in parser.refs if not r.startswith("#")]
    assert len(srcs) == len(pngs) + 1  # the figures and the empty inline icon
    assert all(r.startswith("data:") for r in srcs), [r[:40] for r in srcs]
    assert sum(r.startswith("data:image/png;base64,") for r in srcs) == len(pngs)


def test_p_success_convergence(cases, campaign_dir):
    from edlmc.campaigns import stats

    fig = figures.p_success_convergence(cases)
    (ax,) = data_axes(fig)
    check_labels(ax)
    feas = stats.feasibility(cases)
    assert len(ax.lines) == len(feas)
    for line, row in zip(ax.lines, feas.itertuples(), strict=True):
        n, p = line.get_data()
        assert n[-1] == row.n and p[-1] == pytest.approx(row.p_success)
        assert np.all((p >= 0) & (p <= 1))
    assert len(ax.collections) == len(feas)  # one Wilson band per site


def test_deploy_mach_q_colours_by_the_box_not_the_outcome(cases):
    from edlmc.reports.figures_campaign import in_deploy_box

    box = (1.1, 2.2, 250.0, 850.0)
    fig = figures.deploy_mach_q(cases, box=box)
    (ax,) = data_axes(fig)
    inside_pts = ax.collections[0].get_offsets()
    m, q = np.asarray(inside_pts)[:, 1], np.asarray(inside_pts)[:, 0]
    assert np.all((m >= 1.1) & (m <= 2.2) & (q >= 250.0) & (q <= 850.0))
    assert len(inside_pts) == int(in_deploy_box(cases, box).sum())
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any(lbl.startswith("inside the box") for lbl in labels)
    assert not any("success" in lbl for lbl in labels)


def test_write_report_rejects_non_campaign_dir(tmp_path):
    from edlmc.config import ConfigError
    from edlmc.reports.report import write_report

    with pytest.raises(ConfigError):
        write_report(tmp_path)
    assert not (tmp_path / "report").exists()


def test_paper_figures_from_given_runs(edl_runs, release_runs, validation_rows, tmp_path):
    figs = pf.build_paper_figures(edl=edl_runs, alpha90=release_runs[0], avoid=release_runs[1],
                                  validation_rows=validation_rows)
    assert tuple(figs) == pf.FIGURE_FILES
    for name, fig in figs.items():
        fig.savefig(tmp_path / name, dpi=60)
        assert (tmp_path / name).stat().st_size > 5000
