"""Trajectory samples of the kept lanes of a batch, packed NaN-padded into :class:`Samples`
(docs/models.md#integration)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .core import Array, BoolArray, IntArray, Samples
from .stepper import ActiveLanes, StepEnd


@dataclass(frozen=True)
class SampleRows:
    """Rows recorded at one step: sample columns, step index, times ``(k,)``, states
    ``(n_state, k)``."""

    cols: IntArray
    step: int
    t: Array
    y: Array


class Recorder:
    """Collects trajectory rows per lane: every ``every``-th step plus each lane's initial and
    final state; ``keep`` selects the recorded batch positions (default all; a sample column is
    a lane's rank among them)."""

    def __init__(self, n: int, n_state: int, every: int, keep: BoolArray | None = None,
                 spacing: Array | None = None) -> None:
        self.col = (np.arange(n, dtype=np.int64) if keep is None
                    else np.where(keep, np.cumsum(keep) - 1, -1).astype(np.int64))
        self.n = int(n if keep is None else np.count_nonzero(keep))
        self.n_state = n_state
        self.every = every
        #: adaptive stepping: every accepted step end is recorded, and inside a step longer
        #: than a lane's ``spacing`` (``every`` fixed steps' worth), points on the lane's grid
        #: ``t0 + j·spacing`` interpolated (:func:`hermite`)
        self.spacing = spacing
        self.rows: list[SampleRows] = []

    def add(self, pos: IntArray, step: int, t: Array, y: Array) -> None:
        """Record ``(t, y)`` of batch positions ``pos`` (those that are kept) at ``step``."""
        c = self.col[pos]
        kept = c >= 0
        sel: BoolArray | slice = slice(None) if kept.all() else kept
        c = c[sel]
        if c.size:
            self.rows.append(SampleRows(c, step, np.array(t[sel], dtype=float),
                                        np.array(y[:, sel], dtype=float)))

    def after_step(self, it: int, lanes: ActiveLanes, s: StepEnd, go_on: BoolArray,
                   done_ok: BoolArray) -> None:
        """Record step ``it`` of the lanes that go on (if it is a recorded step) or reached
        ``t_end``, and the last finite state of the lanes that became non-finite."""
        if self.spacing is not None:
            moved = go_on & (s.h > 0.0)
            self._interior(it, lanes, s, moved)
            sel_rec = moved | done_ok
        else:
            sel_rec = go_on if it % self.every == 0 else done_ok
        self.add(lanes.pos[sel_rec], it, s.t[sel_rec], s.y[:, sel_rec])
        if not s.ok.all() and (it - 1) % self.every != 0:
            bad = ~s.ok
            self.add(lanes.pos[bad], it - 1, lanes.t[bad], lanes.y[:, bad])

    def _interior(self, it: int, lanes: ActiveLanes, s: StepEnd, moved: BoolArray) -> None:
        """The grid points strictly inside step ``it`` of the ``moved`` lanes, in time order."""
        assert self.spacing is not None and lanes.k1 is not None
        idx = np.flatnonzero(moved)
        if idx.size == 0:
            return
        sp = self.spacing[lanes.pos[idx]]
        t_a, t_b, t0 = lanes.t[idx], s.t[idx], lanes.ts0[idx]
        j = np.floor((t_a - t0) / sp) + 1.0
        while idx.size:
            tj = t0 + j * sp
            inside = (tj > t_a) & (tj < t_b - 1e-9 * sp)
            if not inside.any():
                break
            k = idx[inside]
            y = hermite(lanes.y[:, k], lanes.k1[:, k], s.y[:, k], s.k_end[:, k], t_a[inside],
                        t_b[inside], tj[inside])
            self.add(lanes.pos[k], it, tj[inside], y)
            idx, sp, t_a, t_b, t0, j = (idx[inside], sp[inside], t_a[inside], t_b[inside],
                                        t0[inside], j[inside] + 1.0)

    def pack(self) -> Samples:
        count = np.zeros(self.n, dtype=np.int64)
        for r in self.rows:
            count[r.cols] += 1
        n_rows = int(count.max()) if self.n else 0
        ts = np.full((n_rows, self.n), np.nan)
        ys = np.full((n_rows, self.n_state, self.n), np.nan)
        st = np.full((n_rows, self.n), -1, dtype=np.int64)
        cur = np.zeros(self.n, dtype=np.int64)
        for r in self.rows:
            k = cur[r.cols]
            ts[k, r.cols] = r.t
            ys[k, :, r.cols] = r.y.T
            st[k, r.cols] = r.step
            cur[r.cols] += 1
        return Samples(t=ts, y=ys, step=st, count=count)


def hermite(y_a: Array, f_a: Array, y_b: Array, f_b: Array, t_a: Array, t_b: Array,
            t: Array) -> Array:
    """The cubic Hermite interpolant of a step at ``t`` from its end states and derivatives
    (third order; Hairer, Nørsett & Wanner, *Solving ODEs I*, §II.6): samples only, never fed
    back into the integration."""
    h = t_b - t_a
    th = (t - t_a) / h
    th2, th3 = th * th, th * th * th
    return ((2.0 * th3 - 3.0 * th2 + 1.0) * y_a + (th3 - 2.0 * th2 + th) * h * f_a
            + (3.0 * th2 - 2.0 * th3) * y_b + (th3 - th2) * h * f_b)


def pack_series(series: Sequence[tuple[Array, Array]], n_state: int) -> Samples:
    """Pack per-lane ``(t (k,), y (n_state, k))`` series into NaN-padded :class:`Samples`."""
    n = len(series)
    count = np.array([ts.size for ts, _ in series], dtype=np.int64)
    rows = int(count.max()) if n else 0
    ts_out = np.full((rows, n), np.nan)
    ys_out = np.full((rows, n_state, n), np.nan)
    st = np.full((rows, n), -1, dtype=np.int64)
    for i, (ts, ys) in enumerate(series):
        k = ts.size
        ts_out[:k, i] = ts
        ys_out[:k, :, i] = ys.T
        st[:k, i] = np.arange(k)
    return Samples(t=ts_out, y=ys_out, step=st, count=count)
