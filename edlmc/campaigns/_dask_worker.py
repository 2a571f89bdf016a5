"""Preloaded into every local dask worker process of a campaign, including one that its nanny
restarts after a crash (``LocalCluster(preload=[__name__])``): SIGINT is ignored there, so
that Ctrl-C to the process group stops the campaign process alone, which then closes the
cluster without a traceback from every worker.

The worker also imports the chunk's code and then freezes the garbage collector's objects
(:func:`gc.freeze`): the ~120,000 objects of the imported modules (dask, pandas, scipy, edlmc)
go to the collector's permanent generation, which its full collections do not scan. A
5,000-case chunk triggers ~5 full collections; they took 0.47 s of it with those objects
scanned, and ~0.05 s without (measured with ``gc.callbacks`` in a worker). The chunk's own
objects are collected as before.

:func:`quiet_shutdown` is run in every worker once the campaign has its results, before the
cluster closes."""

from __future__ import annotations

import gc
import logging
import signal
import threading
from typing import Any


def dask_setup(worker: Any) -> None:
    """distributed's preload hook: runs in the worker process as the worker starts."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    from . import runner  # noqa: F401 - the chunk's code, imported before the freeze

    gc.freeze()


def quiet_shutdown() -> None:
    """No distributed log lines from this worker from now on: the campaign is done and the
    cluster is closing, and a heartbeat that meets the closed scheduler would log an ERROR
    with a traceback on the user's stderr (a race of distributed's shutdown, seen once in a
    test run)."""
    logging.getLogger("distributed").setLevel(logging.CRITICAL)
