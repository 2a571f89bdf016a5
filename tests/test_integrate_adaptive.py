"""Tests of the adaptive Dormand–Prince 5(4) stepper (edlmc.integrate.dopri).

Reference values are closed forms (harmonic oscillator, exponential decay, the zero crossings
of cos(ωt)); the entry against the tight solve_ivp reference is in test_phases_reference.py.
"""

from __future__ import annotations

import numpy as np
import pytest

from edlmc.integrate import STATUS_NONFINITE, STATUS_T_END, AdaptiveControl, Event, rk4_batch
from edlmc.integrate.dopri import _A, _B, _C, _E


def oscillator(t, y, ctx, lanes):
    w = ctx[lanes]
    return np.stack([y[1], -(w * w) * y[0]])


def osc_y0(n):
    return np.tile(np.array([[1.0], [0.0]]), (1, n))


def test_tableau_is_consistent_fifth_and_fourth_order():
    # row sums equal the nodes; the weights integrate 1, t, t², t³, t⁴ exactly (order
    # conditions of the quadrature part, Hairer I §II.1), the embedded weights (B − E) too up
    # to t³, and the error weights sum to zero
    for c, row in zip(_C, _A, strict=True):
        assert sum(row) == pytest.approx(c, abs=1e-15)
    b5 = np.array([*_B, 0.0])
    b4 = b5 - np.array(_E)
    c = np.array([*_C, 1.0])
    for q in range(5):
        assert b5 @ c ** q == pytest.approx(1.0 / (q + 1), abs=1e-14)
    for q in range(4):
        assert b4 @ c ** q == pytest.approx(1.0 / (q + 1), abs=1e-14)
    assert sum(_E) == pytest.approx(0.0, abs=1e-16)


@pytest.mark.parametrize("rtol", [1e-6, 1e-8, 1e-10])
def test_oscillator_error_follows_the_tolerance(rtol):
    w = np.array([0.7, 1.3, 2.9])
    T = 10.0
    r = rk4_batch(oscillator, 0.0, osc_y0(3), 0.1, T, ctx=w,
                  adaptive=AdaptiveControl(rtol=rtol, atol=rtol))
    assert np.all(r.status == STATUS_T_END) and np.all(r.t == T)
    err = np.max(np.abs(r.y - np.stack([np.cos(w * T), -w * np.sin(w * T)])), axis=0)
    # global error a small multiple of the local tolerance times the number of periods
    assert np.all(err < 50.0 * rtol * w * T), err
    assert np.all(err > 1e-3 * rtol)  # really controlled, not over-resolved by a tiny h_max


def test_fewer_steps_at_a_looser_tolerance_and_h_max_is_respected():
    w = np.array([1.0])
    steps = []
    for rtol in (1e-10, 1e-6):
        r = rk4_batch(oscillator, 0.0, osc_y0(1), 0.1, 20.0, ctx=w,
                      adaptive=AdaptiveControl(rtol=rtol, atol=rtol))
        steps.append(int(r.steps[0]))
    assert steps[1] < steps[0] / 3
    r = rk4_batch(oscillator, 0.0, osc_y0(1), 0.1, 20.0, ctx=w, record_every=1,
                  adaptive=AdaptiveControl(rtol=1e-3, atol=1e-3, h_max=0.5))
    assert r.samples is not None
    assert np.max(np.diff(r.samples.t[: r.samples.count[0], 0])) <= 0.5 * (1.0 + 1e-12)


def test_recorded_samples_fill_long_steps_by_interpolation():
    w = np.array([0.8, 1.7])
    ctl = AdaptiveControl(rtol=1e-9, atol=1e-9)
    plain = rk4_batch(oscillator, 0.0, osc_y0(2), 0.05, 12.0, ctx=w, adaptive=ctl)
    r = rk4_batch(oscillator, 0.0, osc_y0(2), 0.05, 12.0, ctx=w, adaptive=ctl, record_every=2)
    assert np.array_equal(r.y, plain.y)  # recording never changes the result
    s = r.samples
    assert s is not None
    for j in range(2):
        t = s.t[: s.count[j], j]
        assert t[0] == 0.0 and t[-1] == 12.0 and np.all(np.diff(t) > 0.0)
        assert np.max(np.diff(t)) <= 0.1 + 1e-12  # k·dt: as dense as fixed steps would be
        x = s.y[: s.count[j], 0, j]
        # interpolated points: third order, far below the plot scale
        assert np.max(np.abs(x - np.cos(w[j] * t))) < 1e-4


def test_event_located_on_the_dopri_partial_step():
    w = np.array([0.9, 1.3, 2.2])
    ev = Event("x0", lambda t, y, c, l: y[0], direction=-1)
    r = rk4_batch(oscillator, 0.0, osc_y0(3), 0.25, 20.0, [ev], ctx=w, event_tol=1e-9,
                  adaptive=AdaptiveControl(rtol=1e-10, atol=1e-10))
    assert np.all(r.status == 0)
    np.testing.assert_allclose(r.t, np.pi / (2.0 * w), atol=1e-8)
    np.testing.assert_allclose(r.y[1], -w, rtol=1e-8)  # the located state, not a far step end


def test_lane_alone_equals_lane_in_a_heterogeneous_batch_bitwise():
    rng = np.random.default_rng(7)
    n, k = 400, 123
    w = rng.uniform(0.2, 5.0, n)
    t_end = rng.uniform(3.0, 30.0, n)
    ev = Event("x0", lambda t, y, c, l: y[0], direction=-1, terminal=False)
    ctl = AdaptiveControl(rtol=1e-7, atol=1e-9, h_max=1.0)
    batch = rk4_batch(oscillator, 0.0, osc_y0(n), 0.2, t_end, [ev], ctx=w, adaptive=ctl)
    alone = rk4_batch(oscillator, 0.0, osc_y0(1), 0.2, t_end[k:k + 1], [ev], ctx=w[k:k + 1],
                      adaptive=ctl)
    assert np.array_equal(batch.y[:, k:k + 1], alone.y)
    assert batch.t[k] == alone.t[0] and batch.steps[k] == alone.steps[0]
    assert np.array_equal(batch.event_t["x0"][k:k + 1], alone.event_t["x0"])


def test_error_rows_leave_a_quadrature_uncontrolled():
    # y0' = -y0 (controlled), y1' = |sin(2 t)| (a quadrature with kinks at multiples of π/2):
    # controlling only row 0 takes fewer steps, and row 1 is still integrated, to the accuracy
    # those steps give it
    def rhs(t, y, ctx, lanes):
        return np.stack([-y[0], np.abs(np.sin(2.0 * t))])

    y0 = np.array([[1.0], [0.0]])
    full = rk4_batch(rhs, 0.0, y0, 0.1, 5.0, adaptive=AdaptiveControl(rtol=1e-9, atol=1e-9))
    row0 = rk4_batch(rhs, 0.0, y0, 0.1, 5.0,
                     adaptive=AdaptiveControl(rtol=1e-9, atol=1e-9, error_rows=(0,)))
    assert row0.steps[0] < 0.6 * full.steps[0]
    # atol 1e-9 on a value decaying to 6.7e-3: the local bound is ~1.5e-7 relative at the end
    assert row0.y[0, 0] == pytest.approx(np.exp(-5.0), rel=1e-6)
    # ∫₀⁵ |sin 2t| dt = 3 (three half-periods) + (1 − cos(10 − 3π))/2
    assert row0.y[1, 0] == pytest.approx(3.0 + (1.0 - np.cos(10.0 - 3.0 * np.pi)) / 2.0,
                                         rel=1e-3)


def test_nonfinite_lane_is_flagged_and_the_others_unchanged():
    def rhs(t, y, ctx, lanes):
        return np.where(lanes == 1, y * y, -y)  # lane 1 blows up at t = 1

    y0 = np.ones((1, 3))
    ctl = AdaptiveControl(rtol=1e-8, atol=1e-8)
    r = rk4_batch(rhs, 0.0, y0, 0.1, 3.0, adaptive=ctl)
    assert r.status[1] == STATUS_NONFINITE or r.t[1] < 1.0
    assert r.status[0] == STATUS_T_END and r.y[0, 0] == pytest.approx(np.exp(-3.0), rel=1e-7)
    alone = rk4_batch(rhs, 0.0, y0[:, :1], 0.1, 3.0, adaptive=ctl, lanes=[2])
    assert np.array_equal(alone.y[:, 0], r.y[:, 2])


def test_bad_control_is_rejected():
    with pytest.raises(ValueError, match="rtol"):
        AdaptiveControl(rtol=0.0)


def test_partly_rejected_steps_serve_events_and_observers_from_the_tried_arrays():
    # lanes of very different frequencies under a small first step: some lanes reject tries
    # while others accept. The events and the step observer must see the arrays the step-end
    # derivative was evaluated on (so a phase's memo of them serves, no re-evaluation), and the
    # observer only lanes that moved: each lane's observed times strictly increase
    w = np.array([0.3, 8.0, 25.0, 1.0])
    rhs_arrays: list[np.ndarray] = []  # the arrays themselves: ids of freed ones are reused
    event_arrays: list[np.ndarray] = []

    def rhs(t, y, ctx, lanes):
        rhs_arrays.append(y)
        return oscillator(t, y, ctx, lanes)

    def g(t, y, ctx, lanes):
        event_arrays.append(y)
        return y[0] - 2.0  # never crosses: evaluated every step

    seen: dict[int, list[float]] = {int(k): [] for k in range(w.size)}

    def on_step(t, y, ctx, lanes, mask):
        keep = np.ones(t.size, dtype=bool) if mask is None else mask
        for tk, lk in zip(t[keep], lanes[keep], strict=True):
            seen[int(lk)].append(float(tk))

    r = rk4_batch(rhs, 0.0, osc_y0(w.size), 1.0, 6.0, [Event("never", g, terminal=False)],
                  ctx=w, on_step=on_step, step_mask=True,
                  adaptive=AdaptiveControl(rtol=1e-8, atol=1e-8, fac_max=2.0))
    assert np.all(r.status == STATUS_T_END)
    assert int(np.max(r.steps)) > int(np.min(r.steps))  # lanes took different tries
    # every event evaluation after the first is on an array the rhs was just called on
    assert all(any(e is a for a in rhs_arrays) for e in event_arrays)
    for k, ts in seen.items():
        assert np.all(np.diff(ts) > 0.0), k
        assert ts[-1] == 6.0
    # the observed states are the accepted ones: the lanes' final states are exact to the
    # tolerance
    np.testing.assert_allclose(r.y[0], np.cos(w * 6.0), atol=1e-5)


def test_step_cap_is_read_at_each_lane_step_start_from_the_arrays_the_rhs_saw():
    # a cap of a state (|y1| = |x'| large: short steps) on lanes of different frequencies that
    # reject tries at different passes: every try after the first reads the cap on an array the
    # rhs was just evaluated on (a phase's memo serves it, no second evaluation on the mixed
    # array of a partly rejected pass), and every accepted step obeys the cap of the state it
    # started from
    w = np.array([0.3, 8.0, 25.0, 1.0])
    rhs_arrays: list[np.ndarray] = []
    cap_arrays: list[np.ndarray] = []

    def rhs(t, y, ctx, lanes):
        rhs_arrays.append(y)
        return oscillator(t, y, ctx, lanes)

    def cap_of(y):
        return 0.05 + 0.5 / (1.0 + np.abs(y[1]))

    def h_cap(t, y, ctx, lanes):
        cap_arrays.append(y)
        return cap_of(y)

    starts: dict[int, list[tuple[float, float]]] = {int(k): [(0.0, cap_of(osc_y0(1))[0])]
                                                    for k in range(w.size)}

    def on_step(t, y, ctx, lanes, mask):
        keep = np.ones(t.size, dtype=bool) if mask is None else mask
        for tk, ck, lk in zip(t[keep], cap_of(y)[keep], lanes[keep], strict=True):
            starts[int(lk)].append((float(tk), float(ck)))

    ctl = AdaptiveControl(rtol=1e-8, atol=1e-8, fac_max=2.0, h_cap=h_cap)
    r = rk4_batch(rhs, 0.0, osc_y0(w.size), 1.0, 6.0, ctx=w, on_step=on_step, step_mask=True,
                  adaptive=ctl)
    assert np.all(r.status == STATUS_T_END)
    assert int(np.max(r.steps)) > int(np.min(r.steps))  # lanes took different tries
    assert all(any(c is a for a in rhs_arrays) for c in cap_arrays[1:])
    for k, pts in starts.items():
        t_k, cap_k = np.array(pts).T
        assert np.all(np.diff(t_k) <= cap_k[:-1] * (1.0 + 1e-12)), k
    np.testing.assert_allclose(r.y[0], np.cos(w * 6.0), atol=1e-5)
