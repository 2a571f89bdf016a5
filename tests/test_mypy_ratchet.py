"""The mypy ratchet's bookkeeping (tools/mypy_ratchet.py); mypy itself runs in `make lint`."""

from __future__ import annotations

import importlib.util
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _load():
    path = ROOT / "tools" / "mypy_ratchet.py"
    spec = importlib.util.spec_from_file_location("mypy_ratchet", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


mr = _load()

OUTPUT = """\
edlmc/executive.py:24: error: Incompatible types in assignment  [assignment]
edlmc/executive.py:30:5: error: Item "None" has no attribute "x"  [union-attr]
edlmc/phases/__init__.py:3: error: Name "y" is not defined  [name-defined]
edlmc/integrate.py:10: note: Possible overload variants:
Found 3 errors in 2 files (checked 65 source files)
"""


def test_errors_are_counted_per_module():
    assert mr.modules_with_errors(OUTPUT) == {"edlmc.executive", "edlmc.phases"}


def test_a_listed_module_without_errors_is_reported():
    listed = ["edlmc.executive", "edlmc.integrate", "edlmc.phases.*", "edlmc.reports.*"]
    erroring = mr.modules_with_errors(OUTPUT)
    assert mr.now_clean(listed, erroring) == ["edlmc.integrate", "edlmc.reports.*"]


def test_an_empty_ratchet_lists_nothing_and_nothing_is_clean():
    assert mr.ratchet_modules({}) == []
    only_imports = {"tool": {"mypy": {"overrides": [
        {"module": ["scipy.*"], "ignore_missing_imports": True}]}}}
    assert mr.ratchet_modules(only_imports) == []
    assert mr.now_clean([], mr.modules_with_errors(OUTPUT)) == []


def test_the_ratchet_is_empty():
    # the list only shrinks, and it has reached zero: the whole package, the core included, is
    # checked; a module with mypy errors is fixed, not put (back) on an ignore_errors list
    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    assert mr.ratchet_modules(config) == []
