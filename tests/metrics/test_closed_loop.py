"""CLS from a drive's windows, by hand (``evalkit.metrics.closed_loop``)."""

import numpy as np
import pytest

from evalkit.core.types import StateIndex as S
from evalkit.metrics.closed_loop import drive_ep, drive_progress_m, drive_score, drive_values, window_starts
from evalkit.metrics.definition import CLS


def window(**changes):
    values = {"nc": 1.0, "dac": 1.0, "ddc": 1.0, "tlc": 1.0, "ep": 0.9, "ttc": 1.0, "lk": 1.0, "hc": 1.0, "ec": 1.0}
    return dict(values, **changes)


def test_windows_tile_the_drive_with_the_last_one_ending_at_the_horizon():
    assert window_starts(150) == (0, 40, 80, 110)  # 15 s: 0-4, 4-8, 8-12 and 11-15
    assert window_starts(160) == (0, 40, 80, 120)
    assert window_starts(40) == (0,)
    with pytest.raises(ValueError, match="at least 40 steps"):
        window_starts(39)


def test_cls_by_hand_multipliers_take_the_worst_window_and_the_rest_average():
    windows = [window(), window(ttc=0.0, lk=0.0), window(nc=0.5), window(hc=0.0)]
    values = drive_values(windows, progress_m=80.0, reference_progress_m=100.0)
    # NC: min(1, 1, 0.5, 1); EP: 80 / 100; TTC: (1 + 0 + 1 + 1) / 4; LK: 3 / 4; HC: 3 / 4
    assert values == {
        "nc": 0.5,
        "dac": 1.0,
        "ddc": 1.0,
        "tlc": 1.0,
        "mp": 1.0,
        "ep": 0.8,
        "ttc": 0.75,
        "lk": 0.75,
        "hc": 0.75,
    }
    # 0.5 x (5 x 0.8 + 5 x 0.75 + 2 x 0.75 + 2 x 0.75) / 14 = 0.5 x 10.75 / 14
    assert drive_score(values) == pytest.approx(0.5 * 10.75 / 14)
    assert CLS.names == ("nc", "dac", "ddc", "tlc", "mp", "ep", "ttc", "lk", "hc")


def test_a_drive_that_stands_still_scores_0_however_safe():
    """nuPlan's making-progress multiplier: EP 0.19 (below 0.2) zeroes a drive that fails nothing else."""
    values = drive_values([window()] * 4, progress_m=19.0, reference_progress_m=100.0)
    assert values["ep"] == 0.19 and values["mp"] == 0.0 and drive_score(values) == 0.0
    values = drive_values([window()] * 4, progress_m=20.0, reference_progress_m=100.0)
    assert values["mp"] == 1.0 and drive_score(values) == pytest.approx((5 * 0.2 + 5 + 2 + 2) / 14)


def test_one_red_light_anywhere_fails_the_whole_drive():
    values = drive_values([window(), window(), window(tlc=0.0), window()], 100.0, 100.0)
    assert values["tlc"] == 0.0 and drive_score(values) == 0.0


def test_ep_against_the_closed_loop_reference_and_its_5_m_rule():
    assert drive_ep(50.0, 200.0) == 0.25
    assert drive_ep(300.0, 200.0) == 1.0  # faster than PDM-Closed: clipped
    assert drive_ep(3.0, 4.0) == 1.0  # neither got 5 m: nothing to compare
    assert drive_ep(0.0, 4.9) == 1.0 and drive_ep(0.0, 5.1) == 0.0


def test_progress_is_the_box_centre_along_the_centreline():
    states = np.zeros((151, 11))
    states[:, S.X] = np.linspace(0.0, 150.0, 151)
    states[:, S.Y] = 3.0  # beside the centreline: only the arc length counts
    centerline = np.array([[-50.0, 0.0], [500.0, 0.0]])
    assert drive_progress_m(states, centerline) == pytest.approx(150.0)
    assert drive_progress_m(states[::-1], centerline) == 0.0  # backwards: clipped at 0
