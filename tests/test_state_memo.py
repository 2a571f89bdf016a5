"""The one-entry state memo of the phases (edlmc.phases.dynamics.StateMemo) and the read-only
states the integrator hands the physics (edlmc.integrate.stepper.freeze)."""

import numpy as np
import pytest

from edlmc.integrate.stepper import RhsCounter, freeze
from edlmc.phases.dynamics import StateMemo


def _counting():
    calls = []

    def compute():
        calls.append(1)
        return len(calls)

    return calls, compute


def test_writeable_state_changed_in_place_is_recomputed():
    memo, (calls, compute) = StateMemo(), _counting()
    y, t, lanes = np.ones((3, 4)), np.zeros(4), np.arange(4)
    assert memo.get(t, y, lanes, compute) == 1
    assert memo.get(t, y, lanes, compute) == 1  # same arrays, same contents: a hit
    y[0, 2] = 5.0
    assert memo.get(t, y, lanes, compute) == 2  # changed in place: recomputed
    t[1] = 1.0
    assert memo.get(t, y, lanes, compute) == 3
    assert memo.get(t, y.copy(), lanes, compute) == 4  # another array: a miss
    assert len(calls) == 4


def test_read_only_state_is_trusted_without_a_copy():
    memo, (calls, compute) = StateMemo(), _counting()
    y, t, lanes = freeze(np.ones((3, 4))), freeze(np.zeros(4)), np.arange(4)
    assert memo.get(t, y, lanes, compute) == 1
    assert memo.get(t, y, lanes, compute) == 1
    assert memo._entry[3] is None  # nothing copied
    with pytest.raises(ValueError):
        y[0, 0] = 2.0  # the integrator's states cannot be written
    # made writeable again (nothing in edlmc does): no longer trusted, recomputed
    y.flags.writeable = True
    assert memo.get(t, y, lanes, compute) == 2
    assert len(calls) == 2


def test_a_view_is_never_trusted_by_its_flag():
    base = np.ones((3, 4))
    view = base[:, :2]
    view.flags.writeable = False
    memo, (calls, compute) = StateMemo(), _counting()
    assert freeze(view) is view and view.base is base
    memo.get(None, view, np.arange(2), compute)
    base[0, 0] = 7.0  # changes the read-only view through its base
    memo.get(None, view, np.arange(2), compute)
    assert len(calls) == 2


def test_rhs_counter_hands_the_physics_read_only_states():
    seen = []

    def rhs(t, y, ctx, lanes):
        seen.append((t.flags.writeable, y.flags.writeable))
        return -y

    f = RhsCounter(rhs, None)
    y, t = np.ones((2, 3)), np.zeros(3)
    dy = f(t, y, np.arange(3))
    assert seen == [(False, False)] and dy.flags.writeable  # the derivative stays writeable
    assert f.calls == 1 and f.lane_evals == 3


def test_case_parameters_are_kept_for_the_integrators_lanes():
    from edlmc.phases.dynamics import CaseContext
    from edlmc.simulation import resolve_atmosphere

    n = 6
    ctx = CaseContext(atmosphere=resolve_atmosphere("mars-nominal"), site_elevation_m=np.zeros(n),
                      mass_kg=np.ones(n), params={"k": np.arange(n) * 10.0})
    lanes = freeze(np.array([4, 1, 2]))
    first = ctx.p("k", lanes)
    np.testing.assert_array_equal(first, [40.0, 10.0, 20.0])
    assert ctx.p("k", lanes) is first  # the same read-only lanes: the kept values
    with pytest.raises(ValueError):
        first[0] = 0.0  # shared between readers, so read-only
    other = freeze(np.array([4, 1, 2]))
    assert ctx.p("k", other) is not first  # another lanes array: gathered again
    plain = np.array([0, 5])  # writeable lanes could change: never kept
    np.testing.assert_array_equal(ctx.p("k", plain), [0.0, 50.0])
    plain[1] = 3
    np.testing.assert_array_equal(ctx.p("k", plain), [0.0, 30.0])


def test_site_elevations_and_pair_lanes_are_kept_like_parameters():
    from edlmc.phases.dynamics import CaseContext
    from edlmc.simulation import resolve_atmosphere

    n = 5
    ctx = CaseContext(atmosphere=resolve_atmosphere("mars-nominal"),
                      site_elevation_m=np.arange(n) * 100.0, mass_kg=np.ones(n))
    lanes = freeze(np.array([3, 0]))
    site = ctx.site_elevation(lanes)
    np.testing.assert_array_equal(site, [300.0, 0.0])
    assert ctx.site_elevation(lanes) is site and not site.flags.writeable
    pair = ctx.pair_lanes(lanes)
    np.testing.assert_array_equal(pair, [3, 0, 3, 0])
    assert ctx.pair_lanes(lanes) is pair and not pair.flags.writeable
    assert ctx.site_elevation(lanes) is site  # the kinds are kept apart
    plain = np.array([1, 4])
    np.testing.assert_array_equal(ctx.pair_lanes(plain), [1, 4, 1, 4])
    plain[0] = 2
    np.testing.assert_array_equal(ctx.pair_lanes(plain), [2, 4, 2, 4])
    np.testing.assert_array_equal(ctx.site_elevation(plain), [200.0, 400.0])
