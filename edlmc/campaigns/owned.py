"""Which directories edlmc may delete: the one "is this edlmc's own" check.

``--force`` (campaign run) and a rewritten report may only remove what edlmc wrote. A campaign
directory is edlmc's when its ``manifest.json`` is a JSON object of format
``edlmc-campaign/1`` and every entry in it is one edlmc writes (:data:`ROOT_FILES`,
:data:`ROOT_DIRS`, a report with its marker, edlmc's temporary dot-files and the lock file);
a report directory is edlmc's when it holds the marker file :data:`REPORT_MARKER`. ``/``, the
home directory and the current directory or any of its parents are never deleted.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import Any

from ..config import ConfigError

FORMAT = "edlmc-campaign/1"
#: Manifest format of a trade directory (edlmc.trades), which holds the same kinds of files.
TRADE_FORMAT = "edlmc-trade/1"
MANIFEST = "manifest.json"
#: Marker file written into every report directory (its content: :data:`REPORT_FORMAT`).
REPORT_MARKER = ".edlmc-report"
REPORT_FORMAT = "edlmc-report/1"
LOCK = ".edlmc.lock"

ROOT_FILES = (MANIFEST, "feasibility.parquet", "trajectories.nc", "footprint.geojson",
              "footprint.kml",
              "designs.parquet", "cells.parquet", "frontier.parquet", "trade.nc")
#: Re-scored feasibility tables (``edlmc campaign rescore``, :mod:`.rescore`).
RESCORED = re.compile(r"rescored-[0-9a-f]{12}\.parquet")
#: Sub-directory -> pattern of the names edlmc writes in it.
ROOT_DIRS = {"cases": re.compile(r"part-\d{6}\.parquet"),
             "trajectories.parts": re.compile(r"chunk-\d{6}\.npz")}
#: Temporary dot-files of the atomic writes (store: ``.NAME.tmp-PID``, edlmc.io:
#: ``.NAME.XXXX.tmp``) and the report's temporary / old directories.
_TEMP = re.compile(r"\.(manifest\.json|feasibility\.parquet|trajectories\.nc"
                   r"|footprint\.geojson|footprint\.kml|part-\d{6}\.parquet"
                   r"|designs\.parquet|cells\.parquet|frontier\.parquet|trade\.nc|chunk-\d{6}\.npz"
                   r"|rescored-[0-9a-f]{12}\.parquet)\.(tmp-\d+|[A-Za-z0-9_]+\.tmp)")
_REPORT_TEMP = re.compile(r"\.report\.(tmp|old)-[A-Za-z0-9_]+")


def read_manifest(path: Path) -> dict[str, Any]:
    """``manifest.json`` as a dict; unreadable, not JSON or not a JSON object: ConfigError."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        what = exc.strerror if isinstance(exc, OSError) else type(exc).__name__
        raise ConfigError(path, None, f"unreadable manifest ({what})") from None
    if not isinstance(data, dict):
        raise ConfigError(path, None, f"not an edlmc manifest (a JSON {type(data).__name__}, "
                          "not an object)")
    return data


def read_run_manifest(root: Path, fmt: str, hint: str = "") -> dict[str, Any]:
    """The manifest of a finished edlmc directory ``root`` whose ``format`` is ``fmt``; a
    missing manifest or another format is a ConfigError (``hint``: what to give instead)."""
    path = root / MANIFEST
    what = "trade" if fmt == TRADE_FORMAT else "campaign run"
    if not path.is_file():
        raise ConfigError(root, None, f"no manifest.json: not an edlmc {what} directory")
    m = read_manifest(path)
    if m.get("format") != fmt:
        raise ConfigError(path, "format", f"{str(m.get('format'))[:40]!r} is not a {what} "
                          f"(allowed {fmt!r}{hint})")
    return m


def check_not_protected(root: Path) -> None:
    """Refuse ``/``, the home directory and the current directory or any of its parents."""
    real = Path(os.path.realpath(root))
    cwd = Path(os.path.realpath(Path.cwd()))
    if real == Path(real.anchor) or real == Path(os.path.realpath(Path.home())):
        raise ConfigError(root, None, "refusing to delete the root or home directory")
    if cwd == real or real in cwd.parents:
        raise ConfigError(root, None, "refusing to delete the current directory or a parent "
                          "of it")


def is_report_dir(path: Path) -> bool:
    """True for a directory (not a link) that holds edlmc's report marker file."""
    marker = path / REPORT_MARKER
    return (path.is_dir() and not path.is_symlink() and marker.is_file()
            and not marker.is_symlink())


def _owned_entry(p: Path) -> bool:
    name = p.name
    if p.is_symlink():
        return False
    if name in ROOT_FILES or _TEMP.fullmatch(name) or RESCORED.fullmatch(name):
        return p.is_file()
    if name in ROOT_DIRS:
        pat = ROOT_DIRS[name]
        return p.is_dir() and all(
            not q.is_symlink() and q.is_file()
            and bool(pat.fullmatch(q.name) or _TEMP.fullmatch(q.name)) for q in p.iterdir())
    if name == "report":
        return is_report_dir(p)
    return bool(_REPORT_TEMP.fullmatch(name)) and p.is_dir()


def check_owned(root: Path) -> list[Path]:
    """The entries of campaign directory ``root`` that ``--force`` deletes (all of them but
    the lock file); ConfigError, deleting nothing, unless ``root`` is edlmc's own."""
    root = Path(root)
    check_not_protected(root)
    manifest = root / MANIFEST
    if not manifest.is_file() or manifest.is_symlink():
        raise ConfigError(root, None, "refusing to delete a non-empty directory that is "
                          "not an edlmc campaign directory (no manifest.json)")
    fmt = read_manifest(manifest).get("format")
    if fmt not in (FORMAT, TRADE_FORMAT):
        raise ConfigError(manifest, "format", f"{str(fmt)[:40]!r} is not an edlmc campaign "
                          f"manifest (allowed {FORMAT!r}, {TRADE_FORMAT!r}); refusing to "
                          f"delete {root}")
    entries = sorted(p for p in root.iterdir() if p.name != LOCK)
    foreign = [p.name for p in entries if not _owned_entry(p)]
    if foreign:
        raise ConfigError(root, None, f"refusing to delete: {len(foreign)} entr"
                          f"{'y is' if len(foreign) == 1 else 'ies are'} not edlmc's (first: "
                          f"{foreign[0][:60]!r}); move them away or choose another --out")
    return entries
