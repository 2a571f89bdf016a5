"""Run mypy as configured in pyproject.toml, then hold the ratchet: fail when a module on the
not-yet-clean list (the `[[tool.mypy.overrides]]` with `ignore_errors = true`) has become clean,
so the list can only shrink. The list is empty now (the whole package is checked), and then
only the first pass runs.

The second pass checks the same files with that override switched off (a copy of the config in
a temporary folder) and counts the errors per module; a listed module with none must come off
the list. Both passes must run from the repository root, as `make lint` does.

Usage: python tools/mypy_ratchet.py
"""

from __future__ import annotations

import re
import subprocess
import sys
import tempfile
import tomllib
from collections.abc import Iterable, Sequence
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
_ERROR = re.compile(r"^(?P<path>[^:\s][^:]*\.py):\d+(?::\d+)?: error:", re.MULTILINE)
_SWITCH = "ignore_errors = true"


def ratchet_modules(config: dict) -> list[str]:
    """The modules of the ignore_errors override in a parsed pyproject.toml."""
    listed: list[str] = []
    for ov in config.get("tool", {}).get("mypy", {}).get("overrides", []):
        if ov.get("ignore_errors"):
            mods = ov["module"]
            listed.extend([mods] if isinstance(mods, str) else mods)
    return listed


def module_of(path: str) -> str:
    """`edlmc/phases/entry.py` -> `edlmc.phases.entry`; a package's `__init__.py` -> the package."""
    parts = list(Path(path).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def modules_with_errors(mypy_output: str) -> set[str]:
    return {module_of(m.group("path")) for m in _ERROR.finditer(mypy_output)}


def now_clean(listed: Iterable[str], erroring: set[str]) -> list[str]:
    """Listed modules (or `pkg.*` patterns) with no error left."""
    out = []
    for mod in listed:
        if mod.endswith(".*"):
            pkg = mod[:-2]
            if not any(e == pkg or e.startswith(pkg + ".") for e in erroring):
                out.append(mod)
        elif mod not in erroring:
            out.append(mod)
    return out


def _mypy(args: Sequence[str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "mypy", *args], cwd=ROOT, text=True,
                          capture_output=True, check=False)


def main() -> int:
    text = (ROOT / "pyproject.toml").read_text(encoding="utf-8")
    listed = ratchet_modules(tomllib.loads(text))
    first = _mypy([])
    sys.stdout.write(first.stdout + first.stderr)
    if first.returncode != 0:
        return first.returncode
    if not listed:
        print("mypy_ratchet: no module on the not-yet-clean list; the whole package is checked")
        return 0
    if text.count(_SWITCH) != 1:
        print(f"mypy_ratchet: expected one '{_SWITCH}' in pyproject.toml (the ratchet)")
        return 2
    with tempfile.TemporaryDirectory() as tmp:
        cfg = Path(tmp) / "ratchet-off.toml"
        cfg.write_text(text.replace(_SWITCH, "ignore_errors = false"), encoding="utf-8")
        second = _mypy(["--config-file", str(cfg), "--cache-dir", str(ROOT / ".mypy_cache" /
                                                                      "ratchet-off")])
    if second.returncode not in (0, 1):  # 2: mypy itself failed
        sys.stdout.write(second.stdout + second.stderr)
        return second.returncode
    clean = now_clean(listed, modules_with_errors(second.stdout))
    if clean:
        for mod in clean:
            print(f"mypy_ratchet: {mod} is clean now; take it off the ignore_errors list in "
                  "pyproject.toml (the list only shrinks)")
        return 1
    print(f"mypy_ratchet: {len(listed)} modules still on the not-yet-clean list, none clean")
    return 0


if __name__ == "__main__":
    sys.exit(main())
