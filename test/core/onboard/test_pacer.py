"""GNSS of any rate onto the model grid (FixGrid) and the lock-step pacer, without processes:
the grid rule against a brute-force nearest-fix search, the pacer on an injected clock."""

from __future__ import annotations

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from hev_ecms_ros.core.onboard import FixGrid, grid_groups
from hev_ecms_ros.core.onboard.pacer import (
    Done,
    Group,
    LockstepPacer,
    PacerTiming,
    Send,
    Stalled,
    make_groups,
)

S = 1_000_000_000
T0 = 1_700_000_000 * S


def nearest_within_half(stamps: list[int], dt: float, beyond: float = 0.0) -> dict[int, int]:
    """Brute force: grid sample k (origin the first stamp) -> the stamp nearest k·dt among
    those within dt/2 of it (k = 0: the first stamp), for the grid times up to ``beyond`` s
    after the last stamp."""
    t = (np.array(stamps) - stamps[0]) * 1e-9
    out = {0: stamps[0]}
    for k in range(1, int((t[-1] + beyond) / dt + 1e-6) + 1):
        d = np.abs(t - k * dt)
        j = int(np.argmin(d))
        if d[j] <= dt / 2 + 1e-6 * dt and j > 0:  # FixGrid: GRID_TOLERANCE
            out[k] = stamps[j]
    return out


def grid_rule(stamps: list[int], dt: float) -> dict[int, int]:
    """Brute force of FixGrid's rule, from its definition: r_i = min(dt/2, half the smallest
    of the last 8 fix intervals up to fix i; for the first 8 fixes after the first, of the
    intervals so far and at most 0.04 s: half the 0.08 s that a 10 Hz receiver's fixes are
    apart at least with 10 ms of stamp jitter); sample
    k is the first fix i with |t_i − t_k| <= r_i, else the fix nearest t_k within dt/2 once
    some fix i lies beyond t_k + r_i (k = 0: the first stamp)."""
    tol = 1e-6 * dt
    t = (np.array(stamps) - stamps[0]) * 1e-9
    iv = np.diff(np.array(stamps)) * 1e-9
    n = len(stamps)
    r = [
        0.0 if i == 0 else min(dt / 2, iv[max(i - 8, 0) : i].min() / 2, 0.04 if i < 8 else dt)
        for i in range(n)
    ]
    out = {0: stamps[0]}
    for k in range(1, int(t[-1] / dt) + 2):
        tk = k * dt
        window = [i for i in range(1, n) if abs(t[i] - tk) <= dt / 2 + tol]
        inner = [i for i in window if abs(t[i] - tk) <= r[i] + tol]
        if inner:
            out[k] = stamps[inner[0]]
        elif window and any(t[i] > tk + r[i] + tol for i in range(1, n)):
            out[k] = stamps[min(window, key=lambda i: (abs(t[i] - tk), i))]
    return out


def released(stamps: list[int], dt: float) -> dict[int, int]:
    g: FixGrid[int] = FixGrid(dt)
    out: dict[int, int] = {}
    for ns in stamps:
        for r in g.add(ns, ns):
            assert r.k not in out
            assert r.ns == stamps[0] + round(r.k * dt * 1e9)
            out[r.k] = r.value
    return out


def test_on_grid_1hz_every_fix_at_once():
    stamps = [T0 + k * S for k in range(10)]
    assert grid_groups(stamps, 1.0) == [(1, ns) for ns in stamps]


def test_5hz_every_fifth_fix_is_the_sample():
    stamps = [T0 + k * S // 5 for k in range(26)]
    rel = released(stamps, 1.0)
    assert rel == {k: T0 + k * S for k in range(6)}
    groups = make_groups(stamps, 1.0)
    assert [(g.first, g.last) for g in groups] == [(0, 0)] + [
        (5 * k - 4, 5 * k) for k in (1, 2, 3, 4, 5)
    ]
    assert all(g.answer_ns == T0 + k * S for k, g in enumerate(groups))


def test_early_fix_within_the_receiver_radius_is_taken_at_once():
    # 1 Hz, fix 9 is 30 ms early: the last 8 intervals 1 s and 0.97 s, radius min(0.5, 0.485)
    # s; the fix is 0.03 s from its grid time, so no closer one can come: sample 9 at once
    stamps = [T0 + k * S for k in range(9)] + [T0 + 9 * S - 30_000_000, T0 + 10 * S]
    assert grid_groups(stamps, 1.0) == [(1, T0 + k * S) for k in range(11)]
    assert released(stamps, 1.0)[9] == T0 + 9 * S - 30_000_000
    # before 8 intervals are observed the radius is 0.04 s (no accepted receiver, 10 Hz with
    # 10 ms of jitter, gives two fixes closer than 0.08 s): a 1 Hz driver's fix 30 ms early is
    # its sample at once, one 60 ms early waits for the next fix (which is farther: it is taken)
    early = [T0, T0 + S, T0 + 2 * S - 30_000_000, T0 + 3 * S]
    assert grid_groups(early, 1.0) == [(1, T0 + k * S) for k in range(4)]
    assert released(early, 1.0)[2] == T0 + 2 * S - 30_000_000
    late = [T0, T0 + S, T0 + 2 * S - 60_000_000, T0 + 3 * S]
    assert grid_groups(late, 1.0) == [(1, T0), (1, T0 + S), (0, None), (2, T0 + 3 * S)]
    assert released(late, 1.0)[2] == T0 + 2 * S - 60_000_000


def test_early_fix_beyond_the_radius_waits_for_the_next_one():
    # 5 Hz (radius 0.1 s): fixes 0.15 s before and 0.12 s after t_2 = 2 s, none within 0.1 s:
    # the earlier is held, the later decides (it is nearer: sample 2 is the later fix)
    ms = 1_000_000
    stamps = [T0 + i * 200 * ms for i in range(10)] + [T0 + 1850 * ms, T0 + 2120 * ms]
    assert released(stamps, 1.0) == {0: T0, 1: T0 + S, 2: T0 + 2120 * ms}
    # the earlier one nearer (0.18 s after instead): sample 2 is it, released by the later
    stamps[-1] = T0 + 2180 * ms
    g = grid_groups(stamps, 1.0)
    assert g[-2] == (0, None) and g[-1] == (1, T0 + 2 * S)
    assert released(stamps, 1.0) == {0: T0, 1: T0 + S, 2: T0 + 1850 * ms}


# receiver rates of the properties: 1-10 Hz (consumer receivers) and faster ones (20, 25, 50
# Hz: survey and automotive receivers)
RATES_HZ = [1.0, 2.0, 5.0, 10.0, 20.0, 25.0, 50.0]


@settings(deadline=None, max_examples=80)
@given(st.sampled_from(RATES_HZ), st.floats(0.0, 0.1), st.integers(0, 2**31))
def test_property_a_driver_jitter_costs_no_fix_period(hz, jitter, seed):
    """A driver stamping with jitter up to 10 % of the fix period: every model sample is
    released by its own fix (no wait for the next one) once the receiver period is observed
    (8 intervals), and it is the nearest fix."""
    rng = np.random.default_rng(seed)
    n = int(20 * hz)
    t = np.arange(n) / hz + rng.uniform(-jitter, jitter, n) / hz
    t[0] = 0.0
    stamps = [T0 + round(x * 1e9) for x in t]
    g: FixGrid[int] = FixGrid(1.0)
    for i, ns in enumerate(stamps):
        for rel in g.add(ns, ns):
            assert i <= 8 or rel.value == ns, (rel.k, rel.value, ns)
    # the last grid time too, when the last fix is within a fix period's half of it
    assert released(stamps, 1.0) == nearest_within_half(stamps, 1.0, min(1.0, 1 / hz) / 2)


@settings(deadline=None, max_examples=60)
@given(st.sampled_from([1.0, 2.0, 5.0, 10.0]), st.floats(0.0, 0.01), st.integers(0, 2**31))
def test_property_a_cold_start_waits_for_no_fix(hz, jitter_s, seed):
    """A receiver on the grid's rate (1-10 Hz) whose driver stamps with up to 10 ms of jitter:
    from the first fix on, every model sample is released by its own fix (no wait for the next
    one, before the receiver period is observed too), and it is the nearest fix."""
    rng = np.random.default_rng(seed)
    n = int(20 * hz)
    t = np.arange(n) / hz + rng.uniform(-jitter_s, jitter_s, n)
    stamps = [T0 + round(x * 1e9) for x in t]
    g: FixGrid[int] = FixGrid(1.0)
    for ns in stamps:
        for rel in g.add(ns, ns):
            assert rel.value == ns, (rel.k, rel.value, ns)
    assert released(stamps, 1.0) == nearest_within_half(stamps, 1.0, min(1.0, 1 / hz) / 2)


@settings(deadline=None, max_examples=120)
@given(st.sampled_from([*RATES_HZ, 100.0]), st.floats(0.0, 0.01), st.integers(0, 2**31))
def test_property_any_rate_the_fix_taken_is_within_four_jitters_of_the_nearest(hz, jitter_s, seed):
    """Any rate, a driver's stamp jitter of up to ±10 ms (at 50-100 Hz as large as the period:
    stamps may even swap), no fix lost: every grid time with a fix within dt/2 gets a sample
    (but the last, which may still wait for the fix that decides it), and the fix taken is at
    most 4·jitter farther from t_k than the nearest fix (brute force). The bound, from the
    rule: a fix a taken within r of t_k while a nearer b came later is, with a and b on either
    side of t_k, 2|a − t_k| − (b − a) ≤ 2r − (b − a) farther; 2r ≤ the smallest of the last 8
    intervals ≤ P + 2·jitter, and b − a ≥ P − 2·jitter (0 when the jitter swaps stamps,
    then 2r ≤ P + 2·jitter < 4·jitter); with both on one side b − a < r, the same bound."""
    rng = np.random.default_rng(seed)
    n = int(20 * hz)
    t = np.arange(n) / hz + rng.uniform(-jitter_s, jitter_s, n)
    stamps = sorted({T0 + int(x) for x in np.round(t * 1e9).astype(np.int64)})
    got = released(stamps, 1.0)
    want = nearest_within_half(stamps, 1.0)
    last = max(want)
    assert set(want) - {last} <= set(got)
    for k, nearest in want.items():
        if k in got:
            grid = stamps[0] + k * S
            excess = abs(got[k] - grid) - abs(nearest - grid)
            assert excess <= 4 * jitter_s * 1e9 + 1, (k, got[k], nearest, excess)


def test_a_gap_leaves_the_sample_missing():
    stamps = [T0, T0 + S, T0 + 4 * S]
    assert sorted(released(stamps, 1.0)) == [0, 1, 4]


@settings(deadline=None, max_examples=150)
@given(
    st.sampled_from(RATES_HZ),
    st.floats(0.01, 0.45),  # a jitter: no fix exactly half a period from two grid times
    st.integers(0, 2**31),
    st.floats(0.0, 0.2),
)
def test_property_causal_rule_is_its_definition(hz, jitter, seed, drop):
    """Any rate, jittered (up to 45 % of a fix period), with dropouts: the causal grid rule
    releases, for every grid time, the fix its definition names (brute force), nothing else."""
    rng = np.random.default_rng(seed)
    n = int(30 * hz)
    t = np.arange(n) / hz + rng.uniform(-jitter, jitter, n) / hz
    t[0] = 0.0
    keep = np.concatenate([[True], rng.uniform(size=n - 1) >= drop])
    t = np.unique(np.round(t[keep] * 1e9).astype(np.int64))
    stamps = [T0 + int(x) for x in t if x >= 0]
    assert released(stamps, 1.0) == grid_rule(stamps, 1.0)


@settings(deadline=None, max_examples=80)
@given(
    st.sampled_from([0.5, *RATES_HZ]),
    st.floats(0.0, 0.999),
    st.integers(0, 2**31),
    st.floats(0.0, 0.2),
)
def test_property_a_regular_receiver_gets_the_nearest_fix(hz, phase, seed, drop):
    """A receiver of constant period (after a first fix that sets the grid at any phase against
    it, dropouts): the rule picks the fix nearest each grid time within half a period, as a
    full search would."""
    rng = np.random.default_rng(seed)
    n = int(30 * hz)
    t = np.concatenate([[0.0], (np.arange(1, n) + phase) / hz])
    # no two fixes (nearly) equally near a grid time: a tie the rule may break either way
    d = np.sort(np.abs(t[1:, None] - np.arange(1, int(t[-1]) + 2)[None, :]), axis=0)
    assume(bool(np.all(d[1] - d[0] > 1e-3)))
    keep = np.concatenate([[True], rng.uniform(size=n - 1) >= drop])
    stamps = [T0 + round(x * 1e9) for x in t[keep]]
    # up to the last grid time within the radius (half the period, at most dt/2) of the last fix
    assert released(stamps, 1.0) == nearest_within_half(stamps, 1.0, min(1.0, 1 / hz) / 2)


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


TIMING = PacerTiming(resend_after_s=1.0, stall_timeout_s=5.0, heartbeat_timeout_s=2.5)


def test_pacer_sends_a_group_and_waits_for_its_model_sample():
    stamps = [T0 + k * S // 5 for k in range(12)]  # 5 Hz: groups [0], [1-5], [6-10], [11]
    clock = FakeClock()
    p = LockstepPacer(make_groups(stamps, 1.0), TIMING, clock)
    assert p.start() == [Send(0, 0)]
    assert p.answered(T0 - 5000) == []  # an older answer: still waiting
    assert p.answered(T0) == [Send(1, 5)]
    clock.t += 0.5
    assert p.tick(busy=False) == []
    assert p.answered(T0 + S - 500) == [Send(6, 10)]  # within the 1 us tolerance
    # the tail (fix 11, 0.2 s after sample 2) releases nothing: sent without waiting
    assert p.answered(T0 + 2 * S) == [Send(11, 11), Done()]
    assert p.in_flight is None and p.answered(T0 + 3 * S) == []


def test_pacer_resends_then_stalls_on_an_idle_graph():
    stamps = [T0 + k * S for k in range(3)]
    clock = FakeClock()
    p = LockstepPacer(make_groups(stamps, 1.0), TIMING, clock)
    p.start()
    clock.t += 1.01
    assert p.tick(busy=False) == [Send(0, 0, resend=1)]
    clock.t += 0.5
    assert p.tick(busy=False) == []
    clock.t += 0.6
    assert p.tick(busy=False) == [Send(0, 0, resend=2)]
    clock.t += 3.0  # 5.11 s idle
    out = p.tick(busy=False)
    assert out[-1] == Stalled("stalled", 0, out[-1].age_s, 3) and p.finished
    assert p.resends == 3


def test_pacer_waits_while_busy_and_longer_at_an_update():
    groups = [Group(0, 0, T0, update=True), Group(1, 1, T0 + S)]
    clock = FakeClock()
    p = LockstepPacer(groups, TIMING, clock)
    p.start()
    for _ in range(20):  # busy for 20 s: no resend, no stall (lockstep_timeout_s 120)
        clock.t += 1.0
        assert p.tick(busy=True) == []
    clock.t += 3.0  # 3 s idle: an update's first resend comes after 1 + 2.5 s
    assert p.tick(busy=False) == []
    clock.t += 0.6
    assert p.tick(busy=False) == [Send(0, 0, resend=1)]
    assert p.answered(T0) == [Send(1, 1)]
    assert p.answered(T0 + S) == [Done()]


def test_pacer_times_out_a_busy_graph():
    clock = FakeClock()
    p = LockstepPacer([Group(0, 0, T0)], PacerTiming(lockstep_timeout_s=10.0), clock)
    p.start()
    clock.t += 10.5
    assert p.tick(busy=True) == [Stalled("timeout", 0, 10.5, 0)]


def test_groups_mark_updates():
    stamps = [T0 + k * S // 2 for k in range(9)]  # 2 Hz, H = 2 s: updates at samples 0, 2, 4
    groups = make_groups(stamps, 1.0, horizon_s=2.0)
    assert [(g.last, g.update) for g in groups] == [
        (0, True),
        (2, False),
        (4, True),
        (6, False),
        (8, True),
    ]
