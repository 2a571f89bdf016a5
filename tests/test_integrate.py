"""Tests of the batch RK4 integrator and the solve_ivp reference path (edlmc.integrate).

Reference values are independent: closed-form solutions (harmonic oscillator, exponential
decay, event times of cos(ωt)) and, for quadratic drag (no closed form in 2-D), scipy's DOP853
at rtol 1e-10 through :func:`solve_ivp_reference`.
"""

from __future__ import annotations

import numpy as np
import pytest

from edlmc.integrate import (
    STATUS_MAX_STEPS,
    STATUS_NONFINITE,
    STATUS_T_END,
    Event,
    rk4_batch,
    solve_ivp_reference,
    solve_ivp_reference_batch,
)

OMEGA = 1.3  # rad/s; pi/(2 omega) = 1.2083 s is not a multiple of any step used below


def oscillator(t, y, ctx, lanes):
    """x'' = -omega^2 x; omega per lane from ctx (default OMEGA)."""
    w = OMEGA if ctx is None else ctx[lanes]
    return np.stack([y[1], -(w * w) * y[0]])


def x_of(t, y, ctx, lanes):
    return y[0]


def decay(t, y, ctx, lanes):
    return -ctx[lanes] * y


def osc_y0(n=1):
    return np.tile(np.array([[1.0], [0.0]]), (1, n))


# ------------------------------------------------------------------ accuracy and convergence


def test_harmonic_oscillator_closed_form_and_fourth_order():
    T = 10.0
    errs = []
    for dt in (0.1, 0.05, 0.025):
        r = rk4_batch(oscillator, 0.0, osc_y0(), dt, T)
        assert r.status[0] == STATUS_T_END and r.t[0] == T
        exact = np.array([np.cos(OMEGA * T), -OMEGA * np.sin(OMEGA * T)])
        errs.append(np.max(np.abs(r.y[:, 0] - exact)))
    assert errs[-1] < 1e-6
    for coarse, fine in zip(errs, errs[1:], strict=False):
        assert 14.0 < coarse / fine < 18.0  # 2^4 = 16


def test_exponential_decay_batch_closed_form_and_fourth_order():
    lam = np.array([0.1, 0.5, 1.0, 2.0])
    y0 = np.array([[1.0, 2.0, 3.0, 4.0]])
    T = 3.0
    exact = y0[0] * np.exp(-lam * T)
    err = []
    for dt in (0.1, 0.05):
        r = rk4_batch(decay, 0.0, y0, dt, T, ctx=lam)
        np.testing.assert_array_equal(r.t, T)
        err.append(np.abs(r.y[0] - exact))
    assert np.max(err[1] / exact) < 1e-5
    ratio = err[0][1:] / err[1][1:]  # lam=0.1 error is at round-off level, skip it
    assert np.all((ratio > 14.0) & (ratio < 18.0))


# ------------------------------------------------------------------------- event location


def test_event_time_independent_of_step():
    truth = np.pi / (2 * OMEGA)
    ev = Event("x_zero", x_of, direction=-1)
    t_ev = {}
    for dt in (0.02, 0.01, 0.3, 0.15):
        r = rk4_batch(oscillator, 0.0, osc_y0(), dt, 10.0, [ev])
        assert r.status[0] == 0
        t_ev[dt] = r.event_t["x_zero"][0]
        assert r.t[0] == t_ev[dt]  # terminal: lane stops at the event
        np.testing.assert_array_equal(r.y[:, 0], r.event_y["x_zero"][:, 0])
        # event state is an RK4 state, accurate like any RK4 step: x ~ 0, v ~ -omega
        assert abs(r.y[0, 0]) < 1e-6
        assert abs(r.y[1, 0] + OMEGA) < (1e-8 if dt <= 0.02 else 1e-3)
    assert abs(t_ev[0.02] - truth) < 1e-6
    assert abs(t_ev[0.01] - truth) < 1e-6
    assert abs(t_ev[0.02] - t_ev[0.01]) < 1e-6
    # coarse steps (0.3 s = a quarter of the event time): still far better than the step
    assert abs(t_ev[0.3] - truth) < 1e-3
    assert abs(t_ev[0.15] - truth) < 1e-3


def test_event_tol_is_honoured():
    truth = np.pi / (2 * OMEGA)
    ev = Event("x_zero", x_of, direction=-1)
    r = rk4_batch(oscillator, 0.0, osc_y0(), 0.005, 5.0, [ev], event_tol=1e-9)
    assert abs(r.event_t["x_zero"][0] - truth) < 1e-9


def test_direction_filtering():
    ev_down = Event("down", x_of, direction=-1, terminal=False)
    ev_up = Event("up", x_of, direction=+1, terminal=False)
    ev_any = Event("any", x_of, direction=0, terminal=False)
    r = rk4_batch(oscillator, 0.0, osc_y0(), 0.05, 6.0, [ev_down, ev_up, ev_any])
    assert abs(r.event_t["down"][0] - np.pi / (2 * OMEGA)) < 1e-6
    assert abs(r.event_t["up"][0] - 3 * np.pi / (2 * OMEGA)) < 1e-6
    assert abs(r.event_t["any"][0] - np.pi / (2 * OMEGA)) < 1e-6
    assert r.event_y["down"][1, 0] < 0 < r.event_y["up"][1, 0]
    # terminal, wrong direction only: never fires
    r = rk4_batch(oscillator, 0.0, osc_y0(), 0.05, 2.0, [Event("up", x_of, direction=+1)])
    assert r.status[0] == STATUS_T_END and np.isnan(r.event_t["up"][0])


def test_non_terminal_events_recorded_integration_continues():
    T = 20.0
    ev = Event("x_zero", x_of, direction=0, terminal=False)
    r = rk4_batch(oscillator, 0.0, osc_y0(), 0.05, T, [ev])
    assert r.status[0] == STATUS_T_END and r.t[0] == T
    assert abs(r.event_t["x_zero"][0] - np.pi / (2 * OMEGA)) < 1e-6  # first occurrence
    zeros = (np.arange(20) + 0.5) * np.pi / OMEGA
    assert r.event_count["x_zero"][0] == np.count_nonzero(zeros < T)
    # the continuing trajectory is unaffected by event location
    clean = rk4_batch(oscillator, 0.0, osc_y0(), 0.05, T)
    np.testing.assert_array_equal(r.y, clean.y)


def test_earliest_of_several_events_wins():
    def at(tc):
        return lambda t, y, ctx, lanes: t - tc

    events = [
        Event("late_terminal", at(2.0)),
        Event("early_terminal", at(1.95)),
        Event("before_nonterminal", at(1.9), terminal=False),
        Event("after_nonterminal", at(1.99), terminal=False),
        Event("next_step_terminal", at(2.2)),
    ]
    r = rk4_batch(oscillator, 0.0, osc_y0(), 0.5, 5.0, events)  # all cross in step (1.5, 2]
    assert r.status[0] == 1
    assert abs(r.t[0] - 1.95) < 1e-6
    assert abs(r.event_t["before_nonterminal"][0] - 1.9) < 1e-6
    for name in ("late_terminal", "after_nonterminal", "next_step_terminal"):
        assert np.isnan(r.event_t[name][0])
        assert np.all(np.isnan(r.event_y[name][:, 0]))


def test_per_lane_t0_and_t_end():
    lam = np.array([0.5, 1.0, 2.0, 0.7])
    t0 = np.array([0.0, 1.3, 2.0, 5.0])
    t_end = np.array([3.0, 2.0, 2.05, 4.0])  # last lane: t0 > t_end, takes no step
    y0 = np.array([[1.0, 2.0, 3.0, 4.0]])
    dt = 0.1
    r = rk4_batch(decay, t0, y0, dt, t_end, ctx=lam)
    np.testing.assert_array_equal(r.status, STATUS_T_END)
    np.testing.assert_array_equal(r.t[:3], t_end[:3])
    assert r.t[3] == 5.0 and r.y[0, 3] == 4.0 and r.steps[3] == 0
    np.testing.assert_array_equal(r.steps[:3], [30, 7, 1])
    exact = y0[0, :3] * np.exp(-lam[:3] * (t_end[:3] - t0[:3]))
    np.testing.assert_allclose(r.y[0, :3], exact, rtol=2e-6)


def test_finished_lanes_are_not_evaluated():
    n = 8
    t_end = np.arange(1, n + 1, dtype=float)  # lane i stops at t = i + 1
    calls = []

    def counting(t, y, ctx, lanes):
        calls.append((lanes.copy(), t.copy()))
        return decay(t, y, ctx, lanes)

    dt = 0.25
    r = rk4_batch(counting, 0.0, np.ones((1, n)), dt, t_end, ctx=np.ones(n))
    lane_evals = sum(lanes.size for lanes, _ in calls)
    expected_steps = np.round(t_end / dt).astype(int)
    np.testing.assert_array_equal(r.steps, expected_steps)
    # first same as last: a step's first stage is the previous step's end derivative (sliced
    # when lanes retire), so a lane costs 4 evaluations per step plus its initial state; a
    # finished lane is never evaluated (not 4 * n * max)
    assert lane_evals == 4 * expected_steps.sum() + n == r.n_rhs_lane_evals
    for lanes, t in calls:
        assert np.all(t <= t_end[lanes] + 1e-12)  # never past a lane's end
    sizes = [lanes.size for lanes, _ in calls]
    assert sizes[0] == n and sizes[-1] == 1 and sorted(sizes, reverse=True) == sizes


def test_nonfinite_lane_flagged_others_bit_identical():
    n = 6
    bad = 3
    omega = np.linspace(0.8, 1.8, n)

    def poisoned(t, y, ctx, lanes):
        dy = oscillator(t, y, ctx, lanes)
        dy[1] = np.where((lanes == bad) & (t > 0.5), np.inf, dy[1])
        return dy

    ev = Event("x_zero", x_of, direction=-1)
    y0 = osc_y0(n)
    r = rk4_batch(poisoned, 0.0, y0, 0.05, 5.0, [ev], ctx=omega, record_every=3)
    assert r.status[bad] == STATUS_NONFINITE
    assert np.all(np.isfinite(r.y[:, bad])) and 0.45 <= r.t[bad] <= 0.55  # last finite state
    others = np.delete(np.arange(n), bad)
    assert np.all(r.status[others] == 0)
    clean = rk4_batch(oscillator, 0.0, y0[:, others], 0.05, 5.0, [ev], ctx=omega, lanes=others,
                      record_every=3)
    np.testing.assert_array_equal(r.t[others], clean.t)
    np.testing.assert_array_equal(r.y[:, others], clean.y)
    np.testing.assert_array_equal(r.event_t["x_zero"][others], clean.event_t["x_zero"])
    np.testing.assert_array_equal(r.event_y["x_zero"][:, others], clean.event_y["x_zero"])
    s, c = r.samples, clean.samples
    rows = c.t.shape[0]
    np.testing.assert_array_equal(s.t[:rows, others], c.t)
    np.testing.assert_array_equal(s.y[:rows, :, others], c.y)


# ------------------------------------------------------------------------------ determinism


def _entry_like(t, y, ctx, lanes):
    """2-D point mass: exponential atmosphere, quadratic drag, lift, gravity (nonlinear)."""
    x, z, vx, vz = y
    beta, lift = ctx["beta"][lanes], ctx["lift"][lanes]
    rho = 0.02 * np.exp(-z / 11_000.0)
    v = np.sqrt(vx * vx + vz * vz)
    k = 0.5 * rho * v / beta
    bank = np.cos(0.3 * np.sin(1e-2 * t))
    ax = -k * vx - lift * k * vz * bank
    az = -k * vz + lift * k * vx * bank - 3.71
    return np.stack([vx, vz, ax, az])


def _entry_batch(n, seed=7):
    rng = np.random.default_rng(seed)
    ctx = {"beta": rng.uniform(60.0, 140.0, n), "lift": rng.uniform(0.0, 0.3, n)}
    v0 = rng.uniform(3500.0, 5500.0, n)
    gam = np.deg2rad(rng.uniform(-18.0, -10.0, n))
    y0 = np.stack([np.zeros(n), np.full(n, 60_000.0), v0 * np.cos(gam), v0 * np.sin(gam)])
    t0 = rng.uniform(0.0, 5.0, n)
    return ctx, y0, t0


ENTRY_EVENTS = (
    Event("ground", lambda t, y, c, l: y[1], direction=-1),
    Event("deploy", lambda t, y, c, l: np.hypot(y[2], y[3]) - 600.0, direction=-1),
    Event("z_40km", lambda t, y, c, l: y[1] - 40_000.0, direction=-1, terminal=False),
)


def test_lane_alone_equals_lane_in_batch_of_1000_bitwise():
    n = 1000
    ctx, y0, t0 = _entry_batch(n)
    peaks = {}

    def on_step(t, y, c, lanes):
        q = np.hypot(y[2], y[3])
        peaks.setdefault(lanes.size == 1, []).append((lanes.copy(), q))

    kw = dict(events=ENTRY_EVENTS, ctx=ctx, record_every=10, on_step=on_step)
    full = rk4_batch(_entry_like, t0, y0, 0.1, t0 + 400.0, **kw)
    assert set(np.unique(full.status)) <= {0, 1} and np.any(full.status == 1)
    for i in (0, 137, 999):
        one = rk4_batch(_entry_like, t0[i], y0[:, i:i + 1], 0.1, t0[i] + 400.0,
                        lanes=np.array([i]), **kw)
        assert np.array_equal(one.t, full.t[i:i + 1])
        assert np.array_equal(one.y, full.y[:, i:i + 1])
        assert np.array_equal(one.status, full.status[i:i + 1])
        assert one.steps[0] == full.steps[i]
        for e in ENTRY_EVENTS:
            assert np.array_equal(one.event_t[e.name], full.event_t[e.name][i:i + 1],
                                  equal_nan=True)
            assert np.array_equal(one.event_y[e.name], full.event_y[e.name][:, i:i + 1],
                                  equal_nan=True)
        k = one.samples.count[0]
        assert k == full.samples.count[i]
        assert np.array_equal(one.samples.t[:k, 0], full.samples.t[:k, i])
        assert np.array_equal(one.samples.y[:k, :, 0], full.samples.y[:k, :, i])
    # on_step saw lane 137 with the same values in both runs
    batch_q = np.concatenate([q[lanes == 137] for lanes, q in peaks[False]])
    alone_q = np.concatenate([q for lanes, q in peaks[True] if lanes[0] == 137])
    assert np.array_equal(batch_q, alone_q)


# ------------------------------------------------------------------- recording and limits


def test_record_every_and_on_step():
    seen = []

    def on_step(t, y, ctx, lanes):
        seen.append((t.copy(), lanes.copy()))

    ev = Event("x_zero", x_of, direction=-1)
    omega = np.array([1.0, 2.0])
    r = rk4_batch(oscillator, 0.0, osc_y0(2), 0.1, 10.0, [ev], ctx=omega, record_every=4,
                  on_step=on_step)
    s = r.samples
    assert len(seen) == r.n_steps == r.steps.max()
    for i in range(2):
        k = s.count[i]
        assert s.t[0, i] == 0.0 and s.t[k - 1, i] == r.t[i]  # initial and final (event) state
        np.testing.assert_array_equal(s.y[k - 1, :, i], r.y[:, i])
        np.testing.assert_array_equal(s.step[:k - 1, i], 4 * np.arange(k - 1))
        assert s.step[k - 1, i] == r.steps[i]
        assert np.all(np.isnan(s.t[k:, i])) and np.all(s.step[k:, i] == -1)
        np.testing.assert_allclose(s.y[:k, 0, i], np.cos(omega[i] * s.t[:k, i]), atol=1e-4)
    # lane 0: event at pi/2 in step 16 -> rows at steps 0, 4, 8, 12, 16 (event state)
    # lane 1: event at pi/4 in step 8 -> rows at steps 0, 4, 8
    np.testing.assert_array_equal(s.count, [5, 3])
    np.testing.assert_array_equal(r.steps, [16, 8])
    # on_step: every step on the lanes that go on (steps 1-7 both lanes, 8-15 lane 0), then
    # once more with each stopped lane's located event state
    assert [ln.tolist() for _, ln in seen] == [[0, 1]] * 7 + [[0]] * 8 + [[0, 1]]
    np.testing.assert_array_equal(seen[-1][0], r.t)


def test_max_steps_status():
    r = rk4_batch(oscillator, 0.0, osc_y0(), 0.1, 100.0, max_steps=7)
    assert r.status[0] == STATUS_MAX_STEPS and r.steps[0] == 7
    assert abs(r.t[0] - 0.7) < 1e-12


def test_input_validation():
    with pytest.raises(ValueError, match="direction"):
        Event("e", x_of, direction=2)
    with pytest.raises(ValueError, match="unique"):
        rk4_batch(oscillator, 0.0, osc_y0(), 0.1, 1.0, [Event("e", x_of), Event("e", x_of)])
    with pytest.raises(ValueError, match="dt"):
        rk4_batch(oscillator, 0.0, osc_y0(), 0.0, 1.0)
    with pytest.raises(ValueError, match="t_end"):
        rk4_batch(oscillator, 0.0, osc_y0(3), 0.1, np.ones(2))


# ----------------------------------------------------------------------- reference path


def _projectile(t, y, ctx, lanes):
    """2-D projectile with quadratic drag, a = -k |v| v - g."""
    k = ctx[lanes]
    v = np.sqrt(y[2] ** 2 + y[3] ** 2)
    return np.stack([y[2], y[3], -k * v * y[2], -k * v * y[3] - 9.81])


def test_projectile_quadratic_drag_rk4_vs_reference():
    kdrag = np.array([0.002, 0.01, 0.05])
    y0 = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 50.0], [40.0, 80.0, 30.0],
                   [30.0, 60.0, 5.0]])
    ground = Event("ground_impact", lambda t, y, c, l: y[1], direction=-1)
    apex = Event("apex", lambda t, y, c, l: y[3], direction=-1, terminal=False)
    kw = dict(events=[ground, apex], ctx=kdrag)
    fast = rk4_batch(_projectile, 0.0, y0, 0.01, 60.0, **kw)
    ref = solve_ivp_reference_batch(_projectile, 0.0, y0, 60.0, **kw)
    np.testing.assert_array_equal(fast.status, 0)
    np.testing.assert_array_equal(ref.status, 0)
    for name in ("ground_impact", "apex"):
        assert np.max(np.abs(fast.event_t[name] - ref.event_t[name])) < 1e-4
        # positions to 10 µm, velocities to 1 µm/s (event time tolerance 1e-6 s x |v| < 30 m/s)
        np.testing.assert_allclose(fast.event_y[name], ref.event_y[name], rtol=0, atol=1e-5)
    assert np.max(np.abs(fast.t - ref.t)) < 1e-6
    np.testing.assert_allclose(fast.y, ref.y, rtol=0, atol=1e-5)
    assert np.all(fast.y[1] <= 0.0) and np.all(fast.y[1] > -1e-5)  # stopped just past z = 0
    # vacuum limit (k = 0): closed-form impact time of the reference path
    r0 = solve_ivp_reference(_projectile, 0.0, y0[:, 0], 60.0, [ground], ctx=np.zeros(1))
    vz, z0 = y0[3, 0], y0[1, 0]
    t_hit = (vz + np.sqrt(vz * vz + 2 * 9.81 * z0)) / 9.81
    assert r0.status[0] == 0 and abs(r0.t[0] - t_hit) < 1e-9


def test_reference_oscillator_events_and_batch_consistency():
    truth = np.pi / (2 * OMEGA)
    events = [Event("down", x_of, direction=-1, terminal=False),
              Event("up", x_of, direction=+1)]
    r = solve_ivp_reference(oscillator, 0.0, osc_y0(), 10.0, events)
    assert r.status[0] == 1  # stopped by "up" at 3 pi / (2 omega)
    assert abs(r.event_t["down"][0] - truth) < 1e-9
    assert abs(r.t[0] - 3 * truth) < 1e-9
    assert abs(r.y[1, 0] - OMEGA) < 1e-8
    # lane selection from a batch, per-lane t_end, on_step and atol vector
    omega = np.array([1.0, OMEGA, 2.0])
    steps = []
    rb = solve_ivp_reference_batch(oscillator, 0.0, osc_y0(3), np.array([1.0, 10.0, 10.0]),
                                   events, ctx=omega, atol=np.array([1e-10, 1e-10]),
                                   on_step=lambda t, y, c, l: steps.append(l[0]))
    np.testing.assert_array_equal(rb.status, [STATUS_T_END, 1, 1])
    one = solve_ivp_reference(oscillator, 0.0, osc_y0(3), 10.0, events, ctx=omega, lane=1)
    assert rb.event_t["up"][1] == one.event_t["up"][0]
    assert len(steps) == rb.steps.sum()
    k = rb.samples.count
    np.testing.assert_allclose(rb.samples.t[k - 1, np.arange(3)], rb.t, rtol=0, atol=0)


def test_every_crossing_is_located_batch_and_reference():
    """``maximum_of``: each maximum of x = cos(ωt) + (v0/ω) sin(ωt) (v falls through 0 at
    t = (2πk + atan(v0/ω))/ω) is located, in the batch path to the step's accuracy and matching
    the solve_ivp reference (all maxima are equal, so each can be the largest); event_t is the
    one with the largest x."""
    ev = Event("x_max", lambda t, y, ctx, lanes: y[1], direction=-1, terminal=False,
               maximum_of=x_of)
    omega = np.array([1.0, 1.7, 2.9])
    y0 = np.tile(np.array([[1.0], [-1e-3]]), (1, 3))  # just past the t = 0 maximum
    r = rk4_batch(oscillator, 0.0, y0, 0.01, 20.0, [ev], ctx=omega)
    ref = solve_ivp_reference_batch(oscillator, 0.0, y0, 20.0, [ev], ctx=omega)
    pos, t_all, y_all = r.event_all["x_max"]
    rpos, rt, _ = ref.event_all["x_max"]
    for i, w in enumerate(omega):
        t_i = np.sort(t_all[pos == i])
        k = np.arange(1, t_i.size + 1)
        assert t_i.size == int(20.0 * w / (2 * np.pi)) == r.event_count["x_max"][i]
        exact = (2 * np.pi * k + np.arctan(-1e-3 / w)) / w
        np.testing.assert_allclose(t_i, exact, atol=1e-5)
        np.testing.assert_allclose(t_i, np.sort(rt[rpos == i]), atol=1e-5)
        assert r.event_t["x_max"][i] in t_i
    np.testing.assert_allclose(y_all[0], 1.0, atol=1e-4)  # x at each maximum


def test_maximum_of_only_locates_maxima_that_can_be_the_largest():
    """A decaying oscillation: only the first maximum can be the largest; the later, smaller
    ones are counted, not located; event_t is the first (largest) maximum."""

    def damped(t, y, ctx, lanes):
        return np.stack([y[1], -y[0] - 0.2 * y[1]])

    ev = Event("x_max", lambda t, y, ctx, lanes: y[1], direction=-1, terminal=False,
               maximum_of=x_of)
    y0 = np.array([[0.0], [1.0]])
    r = rk4_batch(damped, 0.0, y0, 0.01, 30.0, [ev])
    pos, t_all, _ = r.event_all["x_max"]
    assert pos.size == 1 and r.event_count["x_max"][0] >= 4
    wd = np.sqrt(1 - 0.01)  # x = e^{-0.1 t} sin(wd t)/wd; max where tan(wd t) = wd/0.1
    np.testing.assert_allclose(r.event_t["x_max"][0], np.arctan(wd / 0.1) / wd, atol=1e-6)


def test_maximum_of_needs_a_nonterminal_event():
    with pytest.raises(ValueError, match="non-terminal"):
        Event("e", x_of, terminal=True, maximum_of=x_of)


def test_record_lanes_records_only_the_selected_lanes_and_nothing_else_changes():
    omega = np.array([1.0, 2.0, 3.0])
    ev = Event("x_zero", x_of, direction=-1)
    full = rk4_batch(oscillator, 0.0, osc_y0(3), 0.1, 10.0, [ev], ctx=omega, record_every=3)
    part = rk4_batch(oscillator, 0.0, osc_y0(3), 0.1, 10.0, [ev], ctx=omega, record_every=3,
                     record_lanes=np.array([False, True, False]))
    assert part.samples.t.shape[1] == 1 and part.samples.y.shape[2] == 1
    k = full.samples.count[1]
    assert part.samples.count[0] == k
    np.testing.assert_array_equal(part.samples.y[:k, :, 0], full.samples.y[:k, :, 1])
    np.testing.assert_array_equal(part.samples.step[:k, 0], full.samples.step[:k, 1])
    np.testing.assert_array_equal(part.y, full.y)
    np.testing.assert_array_equal(part.event_t["x_zero"], full.event_t["x_zero"])
