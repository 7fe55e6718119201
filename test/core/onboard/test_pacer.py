"""GNSS of any rate onto the model grid (FixGrid) and the lock-step pacer, without processes:
the grid rule against a brute-force nearest-fix search, the pacer on an injected clock."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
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


def nearest_within_half(stamps: list[int], dt: float) -> dict[int, int]:
    """Brute force: grid sample k (origin the first stamp) -> the stamp nearest k·dt among
    those within dt/2 of it (k = 0: the first stamp), for the grid times up to the last stamp
    (a later grid time is decided only by a fix after it)."""
    t = (np.array(stamps) - stamps[0]) * 1e-9
    out = {0: stamps[0]}
    for k in range(1, int(t[-1] / dt + 1e-6) + 1):
        d = np.abs(t - k * dt)
        j = int(np.argmin(d))
        if d[j] <= dt / 2 + 1e-6 * dt and j > 0:  # FixGrid: GRID_TOLERANCE
            out[k] = stamps[j]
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


def test_early_fix_is_decided_by_the_next_one():
    # 1 Hz, fix 2 is 30 ms early: sample 2 is that fix, released when fix 3 arrives
    stamps = [T0, T0 + S, T0 + 2 * S - 30_000_000, T0 + 3 * S]
    assert grid_groups(stamps, 1.0) == [(1, T0), (1, T0 + S), (0, None), (2, T0 + 3 * S)]
    assert released(stamps, 1.0)[2] == T0 + 2 * S - 30_000_000


def test_a_gap_leaves_the_sample_missing():
    stamps = [T0, T0 + S, T0 + 4 * S]
    assert sorted(released(stamps, 1.0)) == [0, 1, 4]


@settings(deadline=None, max_examples=150)
@given(
    st.sampled_from([1.0, 2.0, 5.0, 10.0]),
    st.floats(0.01, 0.45),  # a jitter: no fix exactly half a period from two grid times
    st.integers(0, 2**31),
    st.floats(0.0, 0.2),
)
def test_property_causal_rule_is_the_nearest_fix(hz, jitter, seed, drop):
    """Any rate, jittered (up to 45 % of a fix period), with dropouts: the causal grid rule
    picks, for every grid time, the fix nearest it within half a period, and nothing else."""
    rng = np.random.default_rng(seed)
    n = int(30 * hz)
    t = np.arange(n) / hz + rng.uniform(-jitter, jitter, n) / hz
    t[0] = 0.0
    keep = np.concatenate([[True], rng.uniform(size=n - 1) >= drop])
    t = np.unique(np.round(t[keep] * 1e9).astype(np.int64))
    stamps = [T0 + int(x) for x in t if x >= 0]
    assert released(stamps, 1.0) == nearest_within_half(stamps, 1.0)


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
