"""The standard cycles against the regulations' figures and JRC's ``wltp`` tables.

Expected values come from outside the code under test: the regulations' figures (UNECE GTR
15 for WLTC3b, UNECE R83 for NEDC, the MLIT 10-15 mode segment list), JRC's ``wltp``
package tables, and hand calculations written out below.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hev_ecms_ros.core import cycles as cy
from test.core.cycles.test_statistics import BODY

KMH = 1 / 3.6
DATA = Path(cy.__file__).parent / "data"


def _csv_kmh(name: str) -> tuple[str, np.ndarray]:
    lines = (DATA / f"{name}.csv").read_text(encoding="utf-8").splitlines()
    assert lines[0].startswith("#")
    assert lines[1] == "time_s,speed_kmh"
    rows = np.array([[float(x) for x in line.split(",")] for line in lines[2:]])
    np.testing.assert_array_equal(rows[:, 0], np.arange(rows.shape[0]))
    return lines[0], rows[:, 1]


# --- published figures ------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("name", "samples", "duration", "km", "km_tol", "vmax_kmh", "vmean_kmh"),
    [
        ("wltc3b", 1801, 1800.0, 23.27, 0.01, 131.3, 46.5),
        ("nedc", 1181, 1180.0, 11.01, 0.02, 120.0, 33.6),
        ("jn1015", 661, 660.0, 4.16, 0.01, 70.0, 22.7),
    ],
)
def test_published_figures(name, samples, duration, km, km_tol, vmax_kmh, vmean_kmh):
    c = cy.standard_cycle(name)
    assert c.n_samples == samples
    assert c.time[0] == 0.0 and c.dt == 1.0
    assert c.duration == duration
    assert c.speed[0] == 0.0 and c.speed[-1] == 0.0
    assert np.all(c.slope == 0.0) and np.all(c.altitude == 0.0)
    assert abs(c.distance / 1000 - km) <= km_tol
    assert c.speed.max() / KMH == pytest.approx(vmax_kmh, abs=1e-9)
    stats = cy.cycle_statistics(c, BODY)
    assert stats.duration == duration
    # published means are rounded to 0.1 km/h
    assert abs(stats.mean_speed / KMH - vmean_kmh) < 0.05
    assert stats.max_speed / KMH == pytest.approx(vmax_kmh, abs=1e-9)


def test_wltc3b_checksum():
    # GTR 15 / wltp 'checksum': sum of the 1 Hz speeds in km/h
    assert np.sum(cy.wltc3b().speed) / KMH == pytest.approx(83758.6, abs=1e-6)


def test_jn1015_structure_and_hand_distance():
    c = cy.jn1015()
    v = c.speed / KMH
    # 44 s idle, then the 10-mode body (115 s) three times with idles 20, 20, 65
    assert np.all(v[:45] == 0.0)
    starts = [44, 44 + 115 + 20, 44 + 2 * (115 + 20)]
    for s in starts:
        np.testing.assert_allclose(v[s : s + 116], v[44:160], atol=1e-12)
    assert np.all(v[159:179] == 0) and np.all(v[429:494] == 0)
    # hand-picked points of the segment list
    assert v[44 + 7] == pytest.approx(20.0)  # end of first accel
    assert v[44 + 3] == pytest.approx(20.0 * 3 / 7)  # linear ramp
    assert v[44 + 7 + 15 + 7 + 16 + 14] == pytest.approx(40.0)
    assert v[494 + 18] == pytest.approx(50.0)  # 15-mode first accel end
    assert v[494 + 18 + 12 + 4 + 4 + 16 + 10 + 11] == pytest.approx(70.0)
    assert np.all(v[650:] == 0)
    # trapezoid areas by hand (km/h·s): 10-mode body 2390, 15-mode 7825
    body_m = 2390 / 3.6
    assert c.window(44, 160).distance == pytest.approx(body_m, abs=1e-9)
    assert round(body_m / 1000, 3) == 0.664  # the published one-body figure
    assert abs(c.window(44, 160).distance / 1000 - 0.664) < 0.0005
    assert c.distance == pytest.approx((3 * 2390 + 7825) / 3.6, abs=1e-9)


def test_csv_matches_wltp_package_sample_by_sample():
    wltp = pytest.importorskip(
        "wltp", reason="JRC wltp package not installed (pip install --no-deps wltp==0.1.2a0)"
    )
    from wltp.cycles import class3, nedc

    header, w = _csv_kmh("wltc3b")
    assert "wltp" in header and "GTR" in header
    ref = np.array(class3.class_data_b()["cycle"], dtype=float)
    assert w.size == ref.size == 1801
    np.testing.assert_array_equal(w, ref)
    header, n = _csv_kmh("nedc")
    assert "wltp" in header
    ref = np.array(nedc.cycle_data()["cycle"], dtype=float)
    # the package lists t = 1..1180 s; the CSV prepends the t = 0 standstill
    assert ref.size == 1180 and n.size == 1181
    assert n[0] == 0.0
    np.testing.assert_array_equal(n[1:], ref)
    # and the core converts exactly to m/s
    np.testing.assert_allclose(cy.wltc3b().speed, w / 3.6, rtol=1e-15, atol=0)
    np.testing.assert_allclose(cy.nedc().speed, n / 3.6, rtol=1e-15, atol=0)
    assert wltp is not None


def test_nedc_regulation_timing():
    # UNECE R83 ECE-15: idle 0-11 s, accelerate to 15 km/h at t = 15 s, 15 km/h until 23 s,
    # standstill again at 28 s; EUDC tops at 120 km/h.
    v = cy.nedc().speed / KMH
    assert np.all(v[:12] == 0.0)
    assert v[15] == pytest.approx(15.0) and v[23] == pytest.approx(15.0)
    assert v[28] == 0.0 and v[27] > 0.0
    # four identical ECE-15 elementary cycles of 195 s
    for k in range(1, 4):
        np.testing.assert_array_equal(v[195 * k : 195 * (k + 1)], v[:195])


def test_standard_cycle_unknown_name():
    with pytest.raises(ValueError, match="unknown standard cycle 'ftp75'"):
        cy.standard_cycle("ftp75")
    assert cy.standard_cycle("WLTC3B") is cy.wltc3b()
