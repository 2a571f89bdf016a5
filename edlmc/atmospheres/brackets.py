"""Each lane's bracketing grid values of a packed per-case atmosphere table, kept while the
lane stays between the same two levels (docs/architecture.md#state-and-batches).

:meth:`edlmc.atmospheres.base.ProfileBatch.sample` interpolates every field linearly between
the two grid levels around a lane's height: it needs the table at the lower level (``lo``) and
the difference to the upper one (``slope``), F values each. Gathering them from a chunk's
table (~200 MB for 5,000 cases, one column per case) was a tenth of a chunk's time. Between
two samples of the same lanes (the stages of a step, the next step) a lane rarely crosses a
level: 8 % of the lanes did over a 1,000-case ``mad-highlands`` chunk, and half the samples
had none. So the last gather of each lane set is kept and only the lanes that moved to another
level are gathered again. The values are the table's, gathered or kept, so the interpolation
is bit for bit the same; the table must not change once sampled (a built batch is never
written).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..integrate.stepper import is_frozen

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Lane sets kept (by lane count): the phases sample one or two sets in turn (a body's lanes,
#: the helicopter-backshell pair's doubled lanes); a retired lane makes a new set.
MAX_SETS = 4


@dataclass(frozen=True)
class Brackets:
    """The bracketing values of one lane set: its table columns' lower grid points ``k``
    (flat indices, level · stride + case), the table there ``lo`` and the difference to the
    level above ``slope`` (both (F, m), read-only)."""

    cols: IntArray
    k: IntArray
    lo: Array
    slope: Array


def _gather(table: Array, k: IntArray, stride: int) -> tuple[Array, Array]:
    """``lo``, ``slope`` at the flat lower grid points ``k`` (np.take gathers several times
    faster than fancy indexing)."""
    lo = np.take(table, k, axis=1)
    hi = np.take(table, k + stride, axis=1)
    return lo, np.subtract(hi, lo, out=hi)


def _frozen(a: Array) -> Array:
    a.flags.writeable = False
    return a


class BracketCache:
    """The last :class:`Brackets` of up to :data:`MAX_SETS` lane sets of one packed
    (F, n_grid · n_cases) table, whose level above a point is ``stride`` columns on."""

    def __init__(self, table: Array, stride: int) -> None:
        self.table = table
        self.stride = int(stride)
        self._sets: dict[int, Brackets] = {}

    def values(self, k: IntArray, cols: IntArray) -> tuple[Array, Array]:
        """``lo``, ``slope`` (F, m; read-only) of lanes at flat lower grid points ``k`` in
        table columns ``cols`` (the lanes' cases)."""
        prev = self._sets.get(k.size)
        if prev is None or not (prev.cols is cols or np.array_equal(prev.cols, cols)):
            lo, slope = _gather(self.table, k, self.stride)
            # the integrator's frozen lanes cannot change: kept as they are, the next sample
            # of the same lanes is recognised by identity
            return self._keep(Brackets(cols if is_frozen(cols) else cols.copy(), k,
                                       _frozen(lo), _frozen(slope)))
        moved = np.flatnonzero(k != prev.k)
        if moved.size == 0:
            return prev.lo, prev.slope
        if 2 * moved.size > k.size:  # most lanes moved: one full gather is cheaper
            lo, slope = _gather(self.table, k, self.stride)
        else:
            lo, slope = prev.lo.copy(), prev.slope.copy()
            lo[:, moved], slope[:, moved] = _gather(self.table, k[moved], self.stride)
        return self._keep(Brackets(prev.cols, k, _frozen(lo), _frozen(slope)))

    def _keep(self, b: Brackets) -> tuple[Array, Array]:
        self._sets.pop(b.k.size, None)
        if len(self._sets) >= MAX_SETS:
            del self._sets[next(iter(self._sets))]  # the set used longest ago
        self._sets[b.k.size] = b
        return b.lo, b.slope
