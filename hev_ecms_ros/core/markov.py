"""Three-dimensional Markov chain over (slope, acceleration, velocity): paper section 2.1.

State grid (eq. 1-2)
--------------------
Each dimension is cut into classes of a fixed resolution, anchored on multiples of the
resolution so that, e.g., slope classes are [0°, 0.5°), [0.5°, 1.0°), ... exactly as in the
paper's Fig. 3:

* slope:        K = ceil(θmax/θres) - floor(θmin/θres) classes from floor(θmin/θres)·θres,
* acceleration: M = ceil(amax/ares) - floor(amin/ares) classes from floor(amin/ares)·ares,
* velocity:     N = ceil(vmax/vres) classes from 0 (speed is never negative).

Every dimension has at least one class. Classes are half-open ``[lo, hi)``: a value exactly on
an interior boundary belongs to the upper class. The top class is closed: the maximum value (or
anything above it, or below the minimum, when a value outside the data is looked up) is
clipped into the outermost class. A relative tolerance of 1e-9 class widths absorbs rounding,
so 1.0° with θres = 0.5° (two classes up) is never mistaken for 0.99999°.

The flat index of eq. 3 is ``j = (k·M + m)·N + n`` (0-based k, m, n).

Transition table T (sections 2.1.1-2.1.2)
-----------------------------------------
For every observed step i -> i+1 of the history, sample i+1 (its precise v, a, θ) is recorded
as a successor of the state of sample i. T is stored CSR-like: the observed states with at
least one successor, sorted by flat index (``states``), ``offsets`` into ``successors`` (the
history sample indices of the successors, ordered by time within a state). Memory is
O(number of observed transitions), never O((K·M·N)²).

Generation (eq. 6-7)
--------------------
From the current state, the next sample is drawn uniformly among the state's A recorded
successors: with µ uniform in [0, 1), successor number floor(µ·A) (the paper's (i-1)/A < µ <= i/A
with µ in (0, 1]; identical in distribution). Two velocity modes:

* ``precise``: the generated (v, a, θ) are the drawn sample's values (as the paper states); the
  next state is the drawn sample's state.
* ``integrated``: the speed is advanced by the drawn sample's acceleration,
  v[t] = max(0, v[t-1] + a·dt); slope and acceleration class come from the drawn sample, the
  velocity class from the integrated speed.

Dead ends and traps: only the history's last sample has no real successor. If its state has
no other occurrence (a dead end), or its strongly connected component in the state graph is not
the whole graph (a trap: e.g. the final stop of a cycle on a slope class seen nowhere else, a
set of states that every chain drains into and never leaves), a chain that reaches the last
sample draws next from the *nearest* state outside that component (Euclidean distance in class
units (k, m, n), ties to the lowest flat index). In ``integrated`` mode a grid state that was
never observed likewise draws from the nearest observed state. Generation therefore never stops
early and never gets stuck at the end of the history: it always yields exactly the requested
number of samples.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from hev_ecms_ros.core.types import FloatArray, IndexArray

VELOCITY_MODES: tuple[str, ...] = ("precise", "integrated")
_EPS = 1e-9  # class-width tolerance for values that sit on a boundary up to rounding


@dataclass(frozen=True)
class Axis:
    """One dimension of the grid: ``count`` classes of width ``res`` starting at ``origin``."""

    origin: float
    res: float
    count: int

    @staticmethod
    def from_extremes(lo: float, hi: float, res: float, *, origin_zero: bool = False) -> Axis:
        if not (np.isfinite(res) and res > 0):
            raise ValueError(f"resolution must be positive and finite, got {res}")
        if not (np.isfinite(lo) and np.isfinite(hi)) or hi < lo:
            raise ValueError(f"extremes must be finite with min <= max, got [{lo}, {hi}]")
        lo_idx = 0 if origin_zero else int(np.floor(lo / res + _EPS))
        hi_idx = int(np.ceil(hi / res - _EPS))
        return Axis(origin=lo_idx * res, res=float(res), count=max(1, hi_idx - lo_idx))

    def index(self, values: ArrayLike) -> IndexArray:
        """Class index of each value (0-based), boundaries to the upper class, clipped."""
        x = (np.asarray(values, dtype=np.float64) - self.origin) / self.res
        idx = np.floor(x + _EPS).astype(np.intp)
        return np.asarray(np.clip(idx, 0, self.count - 1), dtype=np.intp)

    def bounds(self, index: int) -> tuple[float, float]:
        """[lo, hi) of a class."""
        return self.origin + index * self.res, self.origin + (index + 1) * self.res


@dataclass(frozen=True)
class StateGrid:
    """The K × M × N grid of eq. 1-2 (slope k, acceleration m, velocity n)."""

    slope: Axis
    accel: Axis
    speed: Axis

    @staticmethod
    def from_data(
        speed: ArrayLike,
        accel: ArrayLike,
        slope: ArrayLike,
        v_res: float,
        a_res: float,
        slope_res: float,
    ) -> StateGrid:
        """Grid from the data's extremes (eq. 1); resolutions in m/s, m/s², rad."""
        v = np.asarray(speed, dtype=np.float64)
        a = np.asarray(accel, dtype=np.float64)
        th = np.asarray(slope, dtype=np.float64)
        if v.size == 0 or a.size == 0 or th.size == 0:
            raise ValueError("cannot build a state grid from empty data")
        for name, arr in (("speed", v), ("accel", a), ("slope", th)):
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"{name}: contains NaN or infinite values")
        if float(v.min()) < 0:
            raise ValueError(f"speed: negative value {float(v.min())} m/s")
        return StateGrid(
            slope=Axis.from_extremes(float(th.min()), float(th.max()), slope_res),
            accel=Axis.from_extremes(float(a.min()), float(a.max()), a_res),
            speed=Axis.from_extremes(0.0, float(v.max()), v_res, origin_zero=True),
        )

    @property
    def shape(self) -> tuple[int, int, int]:
        """(K, M, N)."""
        return self.slope.count, self.accel.count, self.speed.count

    @property
    def n_states(self) -> int:
        k, m, n = self.shape
        return k * m * n

    def classes(
        self, speed: ArrayLike, accel: ArrayLike, slope: ArrayLike
    ) -> tuple[IndexArray, IndexArray, IndexArray]:
        """(k, m, n) class indices."""
        return self.slope.index(slope), self.accel.index(accel), self.speed.index(speed)

    def flat(self, k: ArrayLike, m: ArrayLike, n: ArrayLike) -> IndexArray:
        """Flat index j = (k·M + m)·N + n (eq. 3, 0-based)."""
        _, mm, nn = self.shape
        return np.asarray(
            (np.asarray(k, np.intp) * mm + np.asarray(m, np.intp)) * nn + np.asarray(n, np.intp),
            dtype=np.intp,
        )

    def unflat(self, j: ArrayLike) -> tuple[IndexArray, IndexArray, IndexArray]:
        _, mm, nn = self.shape
        jj = np.asarray(j, dtype=np.intp)
        return jj // (mm * nn), (jj // nn) % mm, jj % nn

    def state_index(self, speed: ArrayLike, accel: ArrayLike, slope: ArrayLike) -> IndexArray:
        """Flat state index of each (v, a, θ)."""
        return self.flat(*self.classes(speed, accel, slope))


@dataclass(frozen=True)
class Generation:
    """Raw (unsmoothed) generated traces, shape (candidates, length)."""

    speed: FloatArray  # m/s
    accel: FloatArray  # m/s², the drawn samples' accelerations
    slope: FloatArray  # rad
    source: IndexArray  # history sample index drawn at each step
    fallbacks: IndexArray  # per candidate: number of steps that used the dead-end fallback


class MarkovChain:
    """Sparse transition table T of a history and seeded generation from it."""

    def __init__(
        self,
        speed: ArrayLike,
        accel: ArrayLike,
        slope: ArrayLike,
        v_res: float,
        a_res: float,
        slope_res: float,
        dt: float = 1.0,
    ) -> None:
        v = np.array(speed, dtype=np.float64)
        a = np.array(accel, dtype=np.float64)
        th = np.array(slope, dtype=np.float64)
        if v.ndim != 1 or v.shape != a.shape or v.shape != th.shape:
            raise ValueError(
                f"speed, accel, slope must be 1-D of equal length, got {v.shape}, {a.shape}, "
                f"{th.shape}"
            )
        if v.size < 2:
            raise ValueError(f"a transition table needs at least 2 samples, got {v.size}")
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be positive and finite, got {dt}")
        self.grid = StateGrid.from_data(v, a, th, v_res, a_res, slope_res)
        self.dt = float(dt)
        for arr in (v, a, th):
            arr.setflags(write=False)
        self.speed, self.accel, self.slope = v, a, th
        k, m, n = self.grid.classes(v, a, th)
        self.sample_k, self.sample_m, self.sample_n = k, m, n
        self.sample_state = self.grid.flat(k, m, n)

        # --- CSR table: successors of every transition, grouped by current state ----------
        current = self.sample_state[:-1]
        order = np.argsort(current, kind="stable")
        self.successors: IndexArray = np.asarray(order + 1, dtype=np.intp)
        sorted_states = current[order]
        self.states, first, counts = np.unique(sorted_states, return_index=True, return_counts=True)
        self.offsets: IndexArray = np.append(first, sorted_states.size).astype(np.intp)
        self.counts: IndexArray = counts.astype(np.intp)
        ks, ms, ns = self.grid.unflat(self.states)
        self._state_coords = np.stack([ks, ms, ns], axis=1).astype(np.float64)

        # --- the end of the history: dead end or trap, and its escape row ------------------
        # Only the last sample has no real successor. Its state may still have successors
        # (it occurred before), but when the last state's strongly connected component is not
        # the whole state graph, every chain drains into it and stays there (e.g. the final
        # stop of a cycle on a slope class seen nowhere else). So whenever the chain is at the
        # last sample and its state is a dead end or such a trap, the next draw uses the
        # successors of the nearest state (class units) outside that component.
        pos = np.minimum(np.searchsorted(self.states, self.sample_state), self.states.size - 1)
        rows = pos.astype(np.intp)
        self.trap_states, self.escape_row = self._find_trap()
        last = v.size - 1
        self.end_escapes = self.escape_row >= 0
        if self.end_escapes:
            rows[last] = self.escape_row
        self.sample_row: IndexArray = rows
        self.sample_dead = np.zeros(v.size, dtype=bool)
        self.sample_dead[last] = self.end_escapes
        self._sample_start = self.offsets[rows]
        self._sample_count = self.counts[rows].astype(np.float64)
        self._lookup: IndexArray | None = None  # dense j -> row (integrated mode only)

    # --- table inspection -------------------------------------------------------------------
    @property
    def n_transitions(self) -> int:
        return int(self.successors.size)

    @property
    def nbytes(self) -> int:
        """Bytes held by the transition table T (states, offsets, counts, successors)."""
        return int(
            self.states.nbytes + self.offsets.nbytes + self.counts.nbytes + self.successors.nbytes
        )

    def successors_of(self, state: int) -> IndexArray:
        """History sample indices recorded as successors of flat state ``state`` (maybe none)."""
        pos = int(np.searchsorted(self.states, state))
        if pos >= self.states.size or int(self.states[pos]) != state:
            return np.zeros(0, dtype=np.intp)
        return self.successors[self.offsets[pos] : self.offsets[pos + 1]]

    def lookup_state(self, state: int) -> int:
        """State whose successors a chain in grid state ``state`` draws from (integrated mode).

        ``state`` itself when it has recorded successors, else the nearest such state.
        """
        if not 0 <= state < self.grid.n_states:
            raise ValueError(f"state must be in [0, {self.grid.n_states}), got {state}")
        return int(self.states[self._dense_lookup()[state]])

    def _find_trap(self) -> tuple[IndexArray, int]:
        """States of the last sample's strongly connected component, and the escape row.

        The escape row is -1 when no escape is needed (the last state has successors and its
        component is the whole graph) or possible (no state with successors outside it).
        """
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components

        nodes, node_of = np.unique(self.sample_state, return_inverse=True)
        node_of = node_of.ravel()
        edges = coo_matrix(
            (np.ones(node_of.size - 1), (node_of[:-1], node_of[1:])),
            shape=(nodes.size, nodes.size),
        )
        _, label = connected_components(edges, directed=True, connection="strong")
        in_trap = label == label[node_of[-1]]
        trap = np.asarray(nodes[in_trap], dtype=np.intp)
        last_state = int(self.sample_state[-1])
        has_successors = self.successors_of(last_state).size > 0
        if has_successors and trap.size == nodes.size:
            return trap, -1
        outside = np.flatnonzero(~np.isin(self.states, trap))
        if outside.size == 0:
            return trap, -1
        k, m, n = self.grid.unflat(last_state)
        here = np.array([k, m, n], dtype=np.float64)
        d2 = np.sum((self._state_coords[outside] - here) ** 2, axis=1)
        return trap, int(outside[int(np.argmin(d2))])  # ties: lowest flat index

    def _nearest_rows(self, coords: FloatArray) -> IndexArray:
        """Row (into ``states``) of the nearest state with successors, per coordinate triple.

        Ties break towards the lowest flat index (``states`` is sorted and argmin takes the
        first minimum), so the choice is deterministic.
        """
        out = np.empty(coords.shape[0], dtype=np.intp)
        for start in range(0, coords.shape[0], 256):
            c = coords[start : start + 256]
            d2 = np.sum((c[:, None, :] - self._state_coords[None, :, :]) ** 2, axis=2)
            out[start : start + 256] = np.argmin(d2, axis=1)
        return out

    def _dense_lookup(self) -> IndexArray:
        """Row for every flat grid index (nearest state with successors for unobserved ones).

        Size K·M·N (grows with the grid, not its square); built only when first needed.
        """
        if self._lookup is None:
            lookup = np.full(self.grid.n_states, -1, dtype=np.intp)
            lookup[self.states] = np.arange(self.states.size, dtype=np.intp)
            missing = np.flatnonzero(lookup < 0)
            if missing.size:
                from scipy.spatial import cKDTree

                tree = cKDTree(self._state_coords)
                k, m, n = self.grid.unflat(missing)
                _, rows = tree.query(np.stack([k, m, n], axis=1).astype(np.float64))
                lookup[missing] = np.asarray(rows, dtype=np.intp)
            self._lookup = lookup
        return self._lookup

    # --- generation ---------------------------------------------------------------------
    def generate(
        self,
        length: int,
        candidates: int = 1,
        *,
        start: int | None = None,
        seed: int | np.random.Generator | None = 0,
        mode: str = "precise",
        time_major: bool = False,
        compiled: bool | None = None,
    ) -> Generation:
        """Draw ``candidates`` chains of exactly ``length`` samples following sample ``start``.

        ``start`` is a history sample index (default: the last sample, i.e. "now"); the start
        sample itself is not part of the output. Randomness: one (candidates, length) block
        of uniforms from ``np.random.default_rng(seed)``, so the output is a function of the
        seed (and of ``candidates``). ``time_major=True`` returns (length, candidates) arrays
        (no transposing copies; what the batch smoother wants). ``compiled``: the precise walk
        as one compiled loop (True) or numpy's loop (False; the same draws, tested), None: the
        kernels' switch (``core.ems.kernels.backend``).
        """
        if mode not in VELOCITY_MODES:
            raise ValueError(f"mode must be one of {VELOCITY_MODES}, got {mode!r}")
        if int(length) != length or length < 1:
            raise ValueError(f"length must be a positive integer, got {length}")
        if int(candidates) != candidates or candidates < 1:
            raise ValueError(f"candidates must be a positive integer, got {candidates}")
        n_hist = self.speed.size
        s0 = n_hist - 1 if start is None else int(start)
        if not 0 <= s0 < n_hist:
            raise ValueError(f"start must be a sample index in [0, {n_hist}), got {start}")
        length, candidates = int(length), int(candidates)
        rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        u = rng.random((length, candidates))
        src = np.empty((length, candidates), dtype=np.intp)
        fallbacks = np.zeros(candidates, dtype=np.intp)
        succ = self.successors
        if mode == "precise":
            start_of, count_of = self._sample_start, self._sample_count
            if _compiled() if compiled is None else compiled:  # the same draws, one loop
                src = _precise_walk()(succ, start_of, count_of, u, s0)
            else:
                cur = np.full(candidates, s0, dtype=np.intp)
                for t in range(length):
                    cur = succ[start_of[cur] + (u[t] * count_of[cur]).astype(np.intp)]
                    src[t] = cur
            if self.end_escapes:  # steps taken from the last sample used the escape row
                fallbacks += np.sum(src[:-1] == n_hist - 1, axis=0) + (s0 == n_hist - 1)
            if time_major:
                return Generation(self.speed[src], self.accel[src], self.slope[src], src, fallbacks)
            src_c = src.T
            return Generation(
                speed=self.speed[src_c],
                accel=self.accel[src_c],
                slope=self.slope[src_c],
                source=np.ascontiguousarray(src_c),
                fallbacks=fallbacks,
            )
        # integrated: state = (slope & accel class of the drawn sample, class of integrated v)
        lookup = self._dense_lookup()
        offsets = self.offsets
        counts = self.counts.astype(np.float64)
        observed = np.zeros(self.grid.n_states, dtype=bool)
        observed[self.states] = True
        speed_axis = self.grid.speed
        km_base = self.grid.flat(self.sample_k, self.sample_m, np.zeros_like(self.sample_n))
        speeds = np.empty((length, candidates), dtype=np.float64)
        v = np.full(candidates, self.speed[s0])
        j = np.full(candidates, self.sample_state[s0], dtype=np.intp)
        hist_accel = self.accel
        dt = self.dt
        last = n_hist - 1
        at_end = np.full(candidates, s0 == last and self.end_escapes)
        escape = self.escape_row
        for t in range(length):
            row = lookup[j]
            miss = ~observed[j] | at_end
            fallbacks += miss
            if self.end_escapes:
                row = np.where(at_end, escape, row)
            cur = succ[offsets[row] + (u[t] * counts[row]).astype(np.intp)]
            v = np.maximum(v + hist_accel[cur] * dt, 0.0)
            j = km_base[cur] + speed_axis.index(v)
            src[t] = cur
            speeds[t] = v
            if self.end_escapes:
                at_end = cur == last
        if time_major:
            return Generation(speeds, self.accel[src], self.slope[src], src, fallbacks)
        src_c = src.T
        return Generation(
            speed=np.ascontiguousarray(speeds.T),
            accel=self.accel[src_c],
            slope=self.slope[src_c],
            source=np.ascontiguousarray(src_c),
            fallbacks=fallbacks,
        )


def _compiled() -> bool:
    """The compiled walk is used: the switch of the energy-management kernels
    (``core.backend.backend``: $HEV_ECMS_KERNELS, else ``ecms.kernels``)."""
    from hev_ecms_ros.core.backend import backend

    return backend() == "numba"


def _precise_walk() -> Any:
    from hev_ecms_ros.core._markov_jit import precise_walk

    return precise_walk
