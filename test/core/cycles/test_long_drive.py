"""The long drive: standard cycles in turn on the closed road (core.cycles.long_drive).

References: the shipped standard cycles themselves (WLTC3b 1800 s, NEDC 1180 s, JN10-15 660 s
end to end) and the closed road's defining property (altitude back at its start)."""

from __future__ import annotations

import numpy as np
import pytest

from hev_ecms_ros.core.cycles import standard_cycle
from hev_ecms_ros.core.cycles.long_drive import long_drive


def test_two_hours_are_the_standard_cycles_in_turn() -> None:
    c = long_drive(2.0)
    assert c.time.size == 7201 and c.time[-1] == 7200.0 and c.dt == 1.0
    w, n, j = (standard_cycle(x) for x in ("wltc3b", "nedc", "jn1015"))
    np.testing.assert_array_equal(c.speed[:1801], w.speed)
    np.testing.assert_array_equal(c.speed[1800:2981], n.speed)
    np.testing.assert_array_equal(c.speed[2980:3641], j.speed)
    np.testing.assert_array_equal(c.speed[3640:5441], w.speed)  # then WLTC3b again
    assert c.altitude[-1] == pytest.approx(c.altitude[0], abs=1e-6)  # a closed road
    assert np.ptp(c.altitude) > 10.0  # and a hilly one
    again = long_drive(2.0)
    np.testing.assert_array_equal(again.slope, c.slope)  # deterministic
    assert not np.array_equal(long_drive(2.0, seed=1).slope, c.slope)


def test_bad_hours_are_refused() -> None:
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="hours must be > 0"):
            long_drive(bad)
