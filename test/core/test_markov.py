"""3-D Markov chain: state grid (eq. 1-3), sparse T, uniform draws (eq. 6-7), dead ends."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import chisquare

from hev_ecms_ros.core.markov import Axis, MarkovChain, StateGrid

KMH = 1 / 3.6
V_RES, A_RES, TH_RES = 8 * KMH, 0.2, math.radians(0.5)


# --- grid -------------------------------------------------------------------------------------
def test_class_counts_follow_eq1_by_hand() -> None:
    # slope in [-1.2°, 2.6°] at 0.5°: floor(-2.4) = -3, ceil(5.2) = 6 -> K = 9 from -1.5°
    ax = Axis.from_extremes(math.radians(-1.2), math.radians(2.6), TH_RES)
    assert ax.count == 9
    assert ax.origin == pytest.approx(math.radians(-1.5))
    # velocity up to 131.3 km/h at 8 km/h: ceil(16.4125) = 17 classes from 0
    vx = Axis.from_extremes(0.0, 131.3 * KMH, V_RES, origin_zero=True)
    assert (vx.origin, vx.count) == (0.0, 17)


def test_boundaries_go_to_the_upper_class_and_the_maximum_to_the_top_class() -> None:
    ax = Axis.from_extremes(0.0, math.radians(1.0), TH_RES)  # classes [0,0.5) [0.5,1.0]
    assert ax.count == 2
    idx = ax.index(np.radians([0.0, 0.25, 0.5, 0.75, 1.0]))
    assert idx.tolist() == [0, 0, 1, 1, 1]  # 0.5° -> upper class; 1.0° (max) -> top class
    # rounding: 0.6/0.2 is 2.9999999999999996 in floating point, still class 3 (1e-9 tolerance);
    # a real gap below a boundary (5e-7 class widths) stays in the lower class
    ac = Axis.from_extremes(0.0, 1.0, 0.2)
    assert ac.index([0.6, 3 * 0.2, 0.1999999]).tolist() == [3, 3, 0]
    # outside the data: clipped to the outermost classes
    assert ac.index([-5.0, 50.0]).tolist() == [0, ac.count - 1]


def test_degenerate_extremes_give_one_class() -> None:
    ax = Axis.from_extremes(0.0, 0.0, 0.2)
    assert ax.count == 1
    assert ax.index([0.0]).tolist() == [0]


def test_flat_index_is_a_bijection() -> None:
    grid = StateGrid(Axis(0.0, 1.0, 3), Axis(0.0, 1.0, 4), Axis(0.0, 1.0, 5))
    k, m, n = np.meshgrid(np.arange(3), np.arange(4), np.arange(5), indexing="ij")
    j = grid.flat(k.ravel(), m.ravel(), n.ravel())
    assert sorted(j.tolist()) == list(range(60))
    kk, mm, nn = grid.unflat(j)
    assert (kk == k.ravel()).all() and (mm == m.ravel()).all() and (nn == n.ravel()).all()


# --- random histories for property tests -------------------------------------------------
@st.composite
def histories(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    n = draw(st.integers(3, 120))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    speed = np.abs(np.cumsum(rng.normal(0, 1.5, n)))
    accel = np.r_[0.0, np.diff(speed)]
    slope = np.radians(np.repeat(rng.uniform(-5, 5, n // 10 + 1), 10)[:n])
    return speed, accel, slope


def _chain(h: tuple[np.ndarray, np.ndarray, np.ndarray]) -> MarkovChain:
    return MarkovChain(*h, V_RES, A_RES, TH_RES)


@settings(deadline=None, max_examples=40)
@given(histories())
def test_counts_sum_to_observed_steps_and_every_step_is_recorded(h: tuple) -> None:
    ch = _chain(h)
    n = h[0].size
    assert ch.counts.sum() == n - 1 == ch.n_transitions
    assert np.all(np.diff(ch.states) > 0)
    for i in range(n - 1):
        assert i + 1 in ch.successors_of(int(ch.sample_state[i])).tolist()
    # nothing else is recorded: the multiset of (state, successor) pairs is the history's
    pairs = sorted(
        (int(s), int(x))
        for row, s in enumerate(ch.states)
        for x in ch.successors[ch.offsets[row] : ch.offsets[row + 1]]
    )
    assert pairs == sorted((int(ch.sample_state[i]), i + 1) for i in range(n - 1))


def _allowed_next(ch: MarkovChain, prev_sample: int) -> set[int]:
    """Samples a precise-mode chain may draw after ``prev_sample`` (independent of generate)."""
    last = ch.speed.size - 1
    if prev_sample == last and ch.end_escapes:
        state = int(ch.states[ch.escape_row])
    else:
        state = int(ch.sample_state[prev_sample])
    return set(ch.successors_of(state).tolist())


@settings(deadline=None, max_examples=40)
@given(histories(), st.integers(1, 150), st.integers(0, 2**31), st.booleans())
def test_precise_generation_uses_only_recorded_transitions(
    h: tuple, length: int, seed: int, from_start: bool
) -> None:
    ch = _chain(h)
    start = 0 if from_start else None
    gen = ch.generate(length, 3, start=start, seed=seed)
    assert gen.speed.shape == gen.accel.shape == gen.slope.shape == (3, length)
    s0 = 0 if from_start else h[0].size - 1
    for c in range(3):
        prev = s0
        for cur in gen.source[c]:
            assert int(cur) in _allowed_next(ch, prev)
            prev = int(cur)
        np.testing.assert_array_equal(gen.speed[c], h[0][gen.source[c]])
        np.testing.assert_array_equal(gen.slope[c], h[2][gen.source[c]])
    again = ch.generate(length, 3, start=start, seed=seed)
    np.testing.assert_array_equal(gen.source, again.source)


@settings(deadline=None, max_examples=40)
@given(histories(), st.integers(1, 150), st.integers(1, 9), st.integers(0, 2**31), st.booleans())
def test_compiled_precise_walk_draws_what_the_numpy_walk_draws(
    h: tuple, length: int, candidates: int, seed: int, time_major: bool
) -> None:
    # the switch of the energy-management kernels also selects the compiled walk: the same
    # seed gives the same chains, sample for sample
    from hev_ecms_ros.core.ems import kernels

    ch = _chain(h)
    out = {}
    with pytest.MonkeyPatch.context() as mp:
        for backend in kernels.BACKENDS:
            mp.setenv(kernels.ENV, backend)
            out[backend] = ch.generate(length, candidates, seed=seed, time_major=time_major)
    fast, ref = out["numba"], out["numpy"]
    for f in ("source", "speed", "accel", "slope", "fallbacks"):
        np.testing.assert_array_equal(getattr(fast, f), getattr(ref, f), err_msg=f)


@settings(deadline=None, max_examples=30)
@given(histories(), st.integers(1, 150), st.integers(0, 2**31))
def test_integrated_generation_integrates_the_drawn_acceleration(
    h: tuple, length: int, seed: int
) -> None:
    ch = _chain(h)
    gen = ch.generate(length, 2, seed=seed, mode="integrated")
    assert gen.speed.shape == (2, length)
    assert np.all(gen.speed >= 0)
    last = h[0].size - 1
    for c in range(2):
        v_prev = h[0][last]
        prev = last
        k_prev, m_prev = ch.sample_k[last], ch.sample_m[last]
        for t, cur in enumerate(gen.source[c]):
            v = max(0.0, v_prev + h[1][cur])
            assert gen.speed[c, t] == pytest.approx(v, abs=1e-12)
            # the drawn sample is a recorded successor of the state the chain was in
            j = int(ch.grid.flat(k_prev, m_prev, ch.grid.speed.index(v_prev)))
            if prev == last and ch.end_escapes:
                state = int(ch.states[ch.escape_row])
            else:
                state = ch.lookup_state(j)
                if ch.successors_of(j).size:
                    assert state == j
            assert int(cur) in ch.successors_of(state).tolist()
            v_prev, prev = v, int(cur)
            k_prev, m_prev = ch.sample_k[cur], ch.sample_m[cur]
        np.testing.assert_array_equal(gen.slope[c], h[2][gen.source[c]])


def test_lookup_of_unobserved_states_is_a_nearest_observed_state() -> None:
    rng = np.random.default_rng(5)
    speed = np.abs(np.cumsum(rng.normal(0, 1.5, 300)))
    ch = MarkovChain(speed, np.r_[0, np.diff(speed)], np.zeros(300), V_RES, A_RES, TH_RES)
    coords = np.stack(ch.grid.unflat(ch.states), axis=1)
    for j in range(ch.grid.n_states):
        got = np.array(ch.grid.unflat(ch.lookup_state(j)))
        here = np.array(ch.grid.unflat(j))
        best = np.min(np.sum((coords - here) ** 2, axis=1))
        assert np.sum((got - here) ** 2) == best


# --- reference: hand-built 3-state history, chi-square at a fixed seed --------------------------
# States differ only in speed class (1 m/s resolution; flat, zero acceleration):
#   A = 0.5 m/s, B = 1.5 m/s, C = 2.5 m/s.   History: A B A C A A B C B A
# successors recorded:  A -> {B, C, A, B}   (samples 1, 3, 5, 6)
#                       B -> {A, C, A}      (samples 2, 7, 9)
#                       C -> {A, B}         (samples 4, 8)
# the last sample is A, which has successors and every state reaches every other: no escape.
_SEQ = "ABACAABCBA"
_SPEED = {"A": 0.5, "B": 1.5, "C": 2.5}


def _three_state_chain() -> MarkovChain:
    speed = np.array([_SPEED[s] for s in _SEQ])
    return MarkovChain(speed, np.zeros(speed.size), np.zeros(speed.size), 1.0, 0.2, TH_RES)


def test_three_state_table_by_hand() -> None:
    ch = _three_state_chain()
    assert ch.grid.shape == (1, 1, 3)
    assert not ch.end_escapes
    assert ch.successors_of(0).tolist() == [1, 3, 5, 6]
    assert ch.successors_of(1).tolist() == [2, 7, 9]
    assert ch.successors_of(2).tolist() == [4, 8]


def test_three_state_draw_frequencies_chi_square() -> None:
    ch = _three_state_chain()
    # one step from A (sample 0), many candidates: each recorded successor with p = 1/4
    gen = ch.generate(1, 40_000, start=0, seed=20190101)
    counts = np.bincount(gen.source[:, 0], minlength=10)[[1, 3, 5, 6]]
    assert counts.sum() == 40_000
    assert chisquare(counts).pvalue > 1e-3
    # a long chain: empirical state-to-state transition frequencies against T by hand
    gen = ch.generate(30_000, 1, start=0, seed=7)
    states = np.r_[0, ch.sample_state[gen.source[0]]]
    expected = {0: [1 / 4, 2 / 4, 1 / 4], 1: [2 / 3, 0, 1 / 3], 2: [1 / 2, 1 / 2, 0]}
    for s, probs in expected.items():
        nxt = states[1:][states[:-1] == s]
        obs = np.bincount(nxt, minlength=3)
        keep = np.array(probs) > 0
        assert obs[~keep].sum() == 0
        assert chisquare(obs[keep], np.array(probs)[keep] * nxt.size).pvalue > 1e-3


def test_a_wrong_distribution_is_rejected_by_the_same_check() -> None:
    """The chi-square check above has power: a 1/2-1/2 hypothesis for B's successors fails."""
    ch = _three_state_chain()
    gen = ch.generate(1, 40_000, start=1, seed=3)  # from sample 1 (state B)
    states = ch.sample_state[gen.source[:, 0]]
    obs = np.bincount(states, minlength=3)[[0, 2]]
    assert chisquare(obs, [20_000, 20_000]).pvalue < 1e-6


# --- dead ends and traps --------------------------------------------------------------------
def test_dead_end_last_sample_falls_back_to_the_nearest_state() -> None:
    # A A B A A B C: the last state C never occurs before -> no successor recorded
    speed = np.array([0.5, 0.5, 1.5, 0.5, 0.5, 1.5, 2.5])
    ch = MarkovChain(speed, np.zeros(7), np.zeros(7), 1.0, 0.2, TH_RES)
    assert ch.successors_of(2).size == 0
    assert ch.end_escapes
    assert int(ch.states[ch.escape_row]) == 1  # B is the nearest state with successors
    gen = ch.generate(500, 4, seed=1)  # from the last sample
    assert gen.source.shape == (4, 500)
    assert set(gen.source[:, 0].tolist()) <= {3, 6}  # B's successors
    assert np.all(gen.fallbacks >= 1)


def test_a_trap_at_the_end_of_the_history_is_escaped() -> None:
    # the history drives, then stops for good on a slope class seen nowhere else: the final
    # stop's state only leads to itself. Without the escape every chain would end there.
    drive = np.abs(10 * np.sin(np.linspace(0, 6 * np.pi, 200)))
    speed = np.r_[drive, np.zeros(30)]
    slope = np.r_[np.zeros(200), np.full(30, math.radians(4.0))]
    ch = MarkovChain(speed, np.r_[0, np.diff(speed)], slope, V_RES, A_RES, TH_RES)
    assert ch.end_escapes
    gen = ch.generate(3000, 8, start=0, seed=11)
    in_trap = gen.source >= 200
    assert in_trap.any()  # the chain does reach the final stop ...
    assert (~in_trap[:, -500:]).any(axis=1).all()  # ... and keeps leaving it
    assert gen.speed.max(axis=1).min() > 5.0


def test_strongly_connected_history_needs_no_escape() -> None:
    ch = _three_state_chain()
    assert ch.escape_row == -1
    assert ch.trap_states.size == 3


# --- sparse storage -------------------------------------------------------------------------
def test_storage_grows_with_transitions_not_with_the_grid_squared() -> None:
    rng = np.random.default_rng(2)
    n = 1800
    speed = np.abs(np.cumsum(rng.normal(0, 1.0, n)))
    accel = np.r_[0, np.diff(speed)]
    slope = np.radians(np.repeat(rng.uniform(-10, 10, 19), 100)[:n])
    coarse = MarkovChain(speed, accel, slope, V_RES, A_RES, TH_RES)
    fine = MarkovChain(speed, accel, slope, V_RES / 4, A_RES / 4, TH_RES / 4)
    assert fine.grid.n_states > 40 * coarse.grid.n_states
    # at most 4 integers per observed transition (successor, state, offset, count)
    for ch in (coarse, fine):
        assert ch.nbytes <= 4 * 8 * (n + 1)
        assert ch.nbytes < ch.grid.n_states**2 * 8 / 1000


# --- errors -----------------------------------------------------------------------------------
def test_bad_inputs_raise() -> None:
    with pytest.raises(ValueError, match="at least 2"):
        MarkovChain([1.0], [0.0], [0.0], V_RES, A_RES, TH_RES)
    with pytest.raises(ValueError, match="NaN"):
        MarkovChain([1.0, float("nan")], [0.0, 0.0], [0.0, 0.0], V_RES, A_RES, TH_RES)
    with pytest.raises(ValueError, match="equal length"):
        MarkovChain([1.0, 2.0], [0.0], [0.0, 0.0], V_RES, A_RES, TH_RES)
    with pytest.raises(ValueError, match="negative"):
        MarkovChain([1.0, -2.0], [0.0, 0.0], [0.0, 0.0], V_RES, A_RES, TH_RES)
    with pytest.raises(ValueError, match="resolution"):
        MarkovChain([1.0, 2.0], [0.0, 0.0], [0.0, 0.0], 0.0, A_RES, TH_RES)
    ch = _three_state_chain()
    with pytest.raises(ValueError, match="mode"):
        ch.generate(5, mode="exact")
    with pytest.raises(ValueError, match="length"):
        ch.generate(0)
    with pytest.raises(ValueError, match="start"):
        ch.generate(5, start=10)
