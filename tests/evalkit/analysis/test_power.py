"""``evalkit power``: the variance model by hand, the spreads read from runs, the CLI's errors."""

import json
import math

import numpy as np
import pytest

from evalkit.analysis.power import PowerError, RetrainDelta, detectable, estimate, paired_group_deltas, power_table
from evalkit.cli import main
from tests.evalkit.analysis.test_compare import _group, _write_run

Z = 1.959963984540054 + 0.8416212335729143  # z(0.975) + z(0.8)


def test_the_detectable_difference_by_hand():
    # 2 * 1^2 / 2 + 10^2 / (100 * 2) = 1.5
    assert detectable(10.0, 1.0, groups=100, seeds=2) == pytest.approx(Z * math.sqrt(1.5))
    # more groups never remove the retraining term: with infinitely many, 2 sigma_seed^2 / S is left
    assert detectable(10.0, 2.0, groups=10**9, seeds=1) == pytest.approx(Z * 2.0 * math.sqrt(2), rel=1e-6)
    table = power_table({"sigma_pair": 10.0, "sigma_seed": 1.0}, [20, 100], [1, 3], effect=3.0)
    assert table["detectable"]["100x3"] == pytest.approx(Z * math.sqrt(2 / 3 + 100 / 300))
    # 20x1 7.2, 20x3 4.2, 100x1 5.4, 100x3 2.8: only 100 groups x 3 seeds resolve 3 points
    assert table["cheapest"] == {"groups": 100, "seeds": 3}
    assert power_table({"sigma_pair": 10.0, "sigma_seed": 5.0}, [20], [1], effect=3.0)["cheapest"] is None


def _runs(tmp_path, name, ep_by_group):
    return _write_run(tmp_path / name, [_group(f"g{i}", {"ep": ep}) for i, ep in enumerate(ep_by_group)])


def test_the_spreads_come_from_the_runs(tmp_path):
    # EP moves the original frame's EPDMS by 5/16 of its change (weights EP 5, TTC 5, LK 2, HC 2, EC 2), and the
    # group's by half of that (S_g = mean of the stage-1 score and the perfect stage 2)
    a = _runs(tmp_path, "a", [1.0, 1.0, 1.0, 1.0])
    b = _runs(tmp_path, "b", [0.68, 1.0, 1.0, 1.0])  # group 0: -0.32 EP -> -0.1 * 100 / 2 = -5 points
    d = paired_group_deltas(a, b)
    assert d == pytest.approx([-5.0, 0.0, 0.0, 0.0])
    est = estimate([(a, b)], [], [RetrainDelta(3.0, 20, "recorded")])
    sd = float(np.std(d, ddof=1))
    assert est["sigma_pair"] == pytest.approx(sd)
    # E[m^2] = 2 sigma_seed^2 + sigma_pair^2 / G  ->  sigma_seed^2 = (9 - sd^2 / 20) / 2
    assert est["sigma_seed"] == pytest.approx(math.sqrt((9 - sd**2 / 20) / 2))
    # a retrain pair of runs counts towards both spreads: its mean -1.25 over 4 groups is what group noise alone
    # gives (sd^2 / 4 = 6.25 / 4 = 1.25^2), so no retraining spread is left
    both = estimate([], [(a, b)], [])
    assert sd**2 / 4 == pytest.approx(1.25**2) and both["sigma_seed"] == pytest.approx(0.0, abs=1e-6)
    assumed = estimate([(a, b)], [], [], sigma_seed=1.5)
    assert assumed["sigma_seed"] == 1.5 and assumed["sigma_seed_assumed"] and not est["sigma_seed_assumed"]
    with pytest.raises(PowerError, match="no retraining difference"):
        estimate([(a, b)], [], [])
    with pytest.raises(PowerError, match="no pair of runs"):
        estimate([], [], [RetrainDelta(1.0, 10, "x")])


def test_the_cli_prints_the_table_and_names_bad_input(tmp_path, capsys):
    a = _runs(tmp_path, "a", [1.0, 1.0, 0.5, 1.0])
    b = _runs(tmp_path, "b", [0.72, 1.0, 1.0, 1.0])
    out = tmp_path / "power.json"
    assert (
        main(
            [
                "power",
                "--pair",
                str(a),
                str(b),
                "--retrain-delta=-2.3@20",
                "--groups",
                "20,225",
                "--seeds",
                "1,3",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "| 225 |" in text and "3 seeds" in text and "A 3-point difference needs" in text
    doc = json.loads(out.read_text())
    assert set(doc["table"]["detectable"]) == {"20x1", "20x3", "225x1", "225x3"}
    assert main(["power", "--pair", str(a), str(b), "--retrain-delta", "2.3"]) == 2
    assert "expected DELTA@GROUPS" in capsys.readouterr().out
    assert main(["power", "--pair", str(a), str(tmp_path / "nope"), "--retrain-delta", "1@5"]) == 2
    assert "nope" in capsys.readouterr().out
    assert main(["power", "--pair", str(a), str(b), "--retrain-delta", "1@5", "--seeds", "0"]) == 2
    assert main(["power", "--pair", str(a), str(b), "--sigma-seed", "1.0"]) == 0
    assert "1.00 points (assumed)" in capsys.readouterr().out


def test_a_sweeps_seeds_are_its_retrain_pairs(tmp_path, capsys):
    from evalkit.analysis.power import retrain_pairs_from_sweep

    sweep = tmp_path / "sweep"
    scores = {
        "full-s0": [1.0, 1.0, 1.0],
        "full-s1": [0.68, 1.0, 1.0],
        "full-s2": [1.0, 0.68, 1.0],
        "nf-s0": [1.0, 1.0, 0.68],
    }
    for name, eps in scores.items():
        _runs(sweep / "cells", name, eps)
    cells = [
        {
            "name": n,
            "params": {"agent_params.variant": n.split("-")[0], "agent_params.seed": int(n[-1])},
            "status": "done",
        }
        for n in scores
    ]
    cells += [
        {"name": "human", "params": {"agent": "human"}, "status": "done"},
        {"name": "full-s3", "params": {"agent_params.variant": "full", "agent_params.seed": 3}, "status": "failed"},
    ]
    (sweep / "sweep.json").write_text(json.dumps({"cells": cells}))
    pairs = retrain_pairs_from_sweep(sweep)
    # full's three finished seeds give three pairs; no-future's one seed, the baseline and the failed cell none
    assert [(a.name, b.name) for a, b in pairs] == [
        ("full-s0", "full-s1"),
        ("full-s0", "full-s2"),
        ("full-s1", "full-s2"),
    ]
    # per pair the mean differences (points, 3 groups): -5/3, -5/3, 0; each pair's per-group SD from (-5, 0, 0) etc.
    est = estimate([], pairs, [])
    assert [r["mean_delta"] for r in est["runs"]] == pytest.approx([-5 / 3, -5 / 3, 0.0])
    assert main(["power", "--sweep", str(sweep)]) == 0 and "full-s1 - " in capsys.readouterr().out
    (sweep / "sweep.json").write_text(json.dumps({"cells": cells[3:4]}))
    with pytest.raises(PowerError, match="no two finished cells differ only in agent_params.seed"):
        retrain_pairs_from_sweep(sweep)
    assert main(["power", "--sweep", str(tmp_path / "nowhere")]) == 2
    assert "sweep.json: not a finished sweep" in capsys.readouterr().out
