"""The adaptive stepper: Dormand–Prince 5(4) with per-lane error control
(docs/models.md#integration).

The embedded pair of Dormand & Prince (*J. Comput. Appl. Math.* 6, 19–26, 1980; Hairer, Nørsett
& Wanner, *Solving Ordinary Differential Equations I*, 2nd ed., §II.5, Table 5.2): seven stages,
the fifth-order solution propagated (local extrapolation), the difference to the embedded
fourth-order one as the error estimate, and the last stage ``f(t + h, y₅)`` the next step's
first (first same as last), so an accepted step costs six evaluations.

Every lane controls its own step: the error of lane ``j`` is the largest scaled component
``max_i |err_ij| / (atol + rtol·max(|y_ij|, |y₅_ij|))`` (a reduction along the state axis
only), a step is accepted when it is <= 1, and the next step is
``h·min(fac_max, max(fac_min, 0.9·err^(-1/5)))`` (Hairer I, §II.4, eq. 4.13; no growth right
after a rejection), never above ``h_max``. A rejected lane stays where it is for that pass of
the batch loop and tries again with the smaller step in the next, in the same call as the
others (retrying the few rejected lanes on their own cost a fixed numpy overhead per call), so
a lane's steps depend on its own values only (bitwise the same alone or inside any batch).
A lane's ``steps`` count is then its passes (tries), accepted or not.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .core import Array, BoolArray, IntArray
from .stepper import ActiveLanes, RhsCounter, StepEnd

# Butcher tableau (Hairer I, Table 5.2): nodes C, stage rows A, fifth-order weights B (the
# last stage's row, so y5 = y + h Σ B_i k_i uses k1..k6), error weights E = B5 − B4 (k1..k7).
_C = (0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0)
_A = ((),
      (1 / 5,),
      (3 / 40, 9 / 40),
      (44 / 45, -56 / 15, 32 / 9),
      (19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729),
      (9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656))
_B = (35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84)
_E = (71 / 57600, 0.0, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525, -1 / 40)


@dataclass(frozen=True)
class AdaptiveControl:
    """Error control of the adaptive stepper: relative and absolute tolerance (per state
    component, in its SI unit), the largest step [s], the step-change bounds and the rows
    whose error is controlled (None: all). Rows left out are quadratures (a heat load: a
    running integral no other rate reads) that follow the steps the controlled rows choose,
    as a fixed step would (CVODES's default for quadrature variables; Hindmarsh et al.,
    *ACM TOMS* 31, 363–396, 2005)."""

    rtol: float = 1e-8
    atol: float = 1e-6
    h_max: float = np.inf
    fac_min: float = 0.2
    fac_max: float = 5.0
    error_rows: tuple[int, ...] | None = None
    #: optional ``cap(t, y, ctx, lanes) -> (m,)``: a lane's largest step at its step start
    #: (element-wise per lane), for what the error estimate cannot see (a phase's physics)
    h_cap: Callable[[Array, Array, Any, IntArray], Array] | None = None

    def __post_init__(self) -> None:
        if not (self.rtol > 0.0 and self.atol > 0.0 and self.h_max > 0.0):
            raise ValueError("rtol, atol and h_max must be > 0")


def _weighted_sum(coefs: tuple[float, ...], ks: list[Array], h: Array,
                  rows: list[int] | None = None) -> Array:
    """``h · Σ c_j k_j`` over the first ``len(coefs)`` stages (only their rows ``rows``, if
    given), in one new array: the arithmetic of ``h * sum(c * k for ... if c != 0.0)``
    (Python's ``sum`` starts from 0), accumulated in place instead of in a new state-sized
    array per term (a pass allocated ~30 of them)."""
    terms = [(c, k if rows is None else np.take(k, rows, axis=0))
             for c, k in zip(coefs, ks, strict=False) if c != 0.0]
    acc = np.multiply(terms[0][1], terms[0][0])
    np.add(acc, 0.0, out=acc)  # sum's start, 0 + x (which makes -0.0 into 0.0)
    tmp = np.empty_like(acc)
    for c, k in terms[1:]:
        np.add(acc, np.multiply(k, c, out=tmp), out=acc)
    return np.multiply(acc, h, out=acc)


def dp5_stages(f: RhsCounter, t: Array, y: Array, h: Array, k1: Array,
               lanes: IntArray) -> tuple[Array, list[Array]]:
    """The fifth-order solution of one step of size ``h`` and its stages ``k1..k6``."""
    ks = [k1]
    for i in range(1, 6):
        ks.append(f(t + _C[i] * h, y + _weighted_sum(_A[i], ks, h), lanes))
    y5 = y + _weighted_sum(_B, ks, h)
    return y5, ks


def dp5_partial(f: RhsCounter, t: Array, y: Array, h: Array, k1: Array,
                lanes: IntArray) -> Array:
    """``Φ(h)``: the fifth-order state one step of size ``h`` from ``(t, y)`` (``k1`` given);
    the event locator's partial step (five evaluations)."""
    return dp5_stages(f, t, y, h, k1, lanes)[0]


def _error(ctl: AdaptiveControl, y: Array, y5: Array, h: Array, ks: list[Array]) -> Array:
    """The scaled error of each lane (NaN where the step is not finite)."""
    rows = None if ctl.error_rows is None else list(ctl.error_rows)
    if rows is not None:
        y, y5 = y[rows], y5[rows]
    err = _weighted_sum(_E, ks, h, rows)
    scale = ctl.atol + ctl.rtol * np.maximum(np.abs(y), np.abs(y5))
    return np.max(np.abs(err) / scale, axis=0)


@dataclass
class AdaptiveLanes(ActiveLanes):
    """:class:`ActiveLanes` stepped by Dormand–Prince 5(4): the grid fields give the first
    trial step (``h0``) and the end ``te``; ``h_next`` is each lane's next trial step and
    ``capped`` marks the lanes whose last try was rejected (their next step may not grow)."""

    ctl: AdaptiveControl = AdaptiveControl()
    h_next: Array | None = None
    capped: BoolArray | None = None
    #: each lane's ``h_cap`` at its current state (None: not computed yet, or no cap)
    cap: Array | None = None
    _after: tuple[Array, BoolArray, Array | None] | None = None

    @classmethod
    def start_adaptive(cls, pos: IntArray, t0: Array, y0: Array, dt: Array, t_end: Array,
                       lanes: IntArray, ctl: AdaptiveControl) -> AdaptiveLanes:
        base = ActiveLanes.start(pos, t0, y0, dt, t_end, lanes)
        return cls(**{k: getattr(base, k) for k in ("pos", "t", "y", "ts0", "te", "h0", "snap",
                                                     "la")},
                   ctl=ctl, h_next=np.minimum(base.h0, ctl.h_max),
                   capped=np.zeros(pos.size, dtype=bool))

    def step(self, f: RhsCounter, it: int) -> StepEnd:
        """One try of every active lane (the last one shortened to land on ``te``): accepted
        lanes move to the step end; rejected ones stay where they are (``h`` = 0, so no event
        can cross) and try again next time with a smaller step."""
        assert self.k1 is not None and self.h_next is not None and self.capped is not None
        ctl = self.ctl
        h = np.minimum(self.h_next, self.te - self.t)
        if ctl.h_cap is not None:
            if self.cap is None:
                self.cap = ctl.h_cap(self.t, self.y, f.ctx, self.la)
            h = np.minimum(h, self.cap)
        last = self.t + h >= self.te - self.snap
        h = np.where(last, self.te - self.t, h)
        y5, ks = dp5_stages(f, self.t, self.y, h, self.k1, self.la)
        t5 = np.where(last, self.te, self.t + h)
        ks.append(f(t5, y5, self.la))
        err = _error(ctl, self.y, y5, h, ks)
        h_min = 16.0 * np.finfo(float).eps * np.maximum(np.abs(self.t), 1.0)
        accept = (err <= 1.0) | (h <= h_min)
        with np.errstate(divide="ignore", invalid="ignore"):
            fac = np.where(np.isfinite(err), 0.9 * err ** -0.2, ctl.fac_min)
        fac = np.minimum(np.where(self.capped, 1.0, ctl.fac_max), np.maximum(ctl.fac_min, fac))
        self._after = (np.minimum(h * fac, ctl.h_max), ~accept,
                       self._cap_after(f, t5, y5, accept))
        if accept.all():  # the usual case: the step end is the array k7 was evaluated on
            ok = np.asarray(np.isfinite(y5).all(axis=0))
            return StepEnd(t=t5, y=y5, h=h, last=last, ok=ok, k_end=ks[-1])
        y_new = np.where(accept, y5, self.y)
        ok = np.asarray(np.isfinite(y_new).all(axis=0))
        return StepEnd(t=np.where(accept, t5, self.t), y=y_new, h=np.where(accept, h, 0.0),
                       last=last & accept, ok=ok, k_end=np.where(accept, ks[-1], self.k1),
                       t_tried=t5, y_tried=y5, accepted=accept)

    def _cap_after(self, f: RhsCounter, t5: Array, y5: Array, accept: BoolArray
                   ) -> Array | None:
        """The lanes' ``h_cap`` for their next try: at the tried step end, the arrays the
        step-end derivative was just evaluated on (a phase's memoised evaluation serves it;
        the mixed array of a partly rejected pass would be evaluated again), and a rejected
        lane's own, as it did not move. The cap is element-wise per lane, so it is the value
        at the lane's next step start."""
        if self.ctl.h_cap is None:
            return None
        assert self.cap is not None
        cap = self.ctl.h_cap(t5, y5, f.ctx, self.la)
        return cap if accept.all() else np.where(accept, cap, self.cap)

    def advance(self, s: StepEnd, keep: BoolArray | None) -> None:
        assert self._after is not None
        h_next, capped, cap = self._after
        self.h_next = h_next if keep is None else h_next[keep]
        self.capped = capped if keep is None else capped[keep]
        self.cap = cap if keep is None or cap is None else cap[keep]
        super().advance(s, keep)
