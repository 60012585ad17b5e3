"""evalkit's readers against the field's own: ``.ci/run`` reads the fixtures and the shared real sample with ``av2``
and ``commonroad-io`` in venvs of their own (``tests/crosscheck/``) and points ``EVALKIT_CROSSCHECK_DIR`` at what they
returned; this compares it, field for field, with what evalkit's readers return for the same files. Without that
directory the check is skipped, unless ``EVALKIT_REQUIRE_CROSSCHECK=1`` (as in CI) makes its absence a failure.

What is compared: Argoverse 2, every track's type, steps, positions, headings and velocities, every lane segment's
type, intersection flag, boundaries, successors, predecessors and neighbours, the drivable areas and crossings (not
the centrelines: av2 derives its own from the boundaries); Argoverse 2 sensor logs, every annotation's time,
category, size, centre and yaw, and every ego pose; CommonRoad, the time step, every lanelet's bounds, types,
successors, predecessors and adjacent lanelets with their direction, every obstacle's role, type, size and states,
the light cycles and the intersections."""

import json
import os
from pathlib import Path

import numpy as np
import pytest

from evalkit.scenarios.recorded.av2 import map_elements, scenario_files, track_elements
from evalkit.scenarios.recorded.av2_sensor import log_elements
from evalkit.scenarios.recorded.commonroad import scenario_elements

DIR = os.environ.get("EVALKIT_CROSSCHECK_DIR")
pytestmark = pytest.mark.skipif(
    not DIR and os.environ.get("EVALKIT_REQUIRE_CROSSCHECK") != "1",
    reason="no EVALKIT_CROSSCHECK_DIR (.ci/run makes one with av2 and commonroad-io in venvs of their own)",
)


def _foreign(name: str) -> tuple[dict, dict]:
    assert DIR, "EVALKIT_REQUIRE_CROSSCHECK=1 but no EVALKIT_CROSSCHECK_DIR"
    directory = Path(DIR)
    return json.loads((directory / "inputs.json").read_text())[name], json.loads(
        (directory / f"{name}.json").read_text()
    )


def _close(ours, theirs, what: str, atol: float = 1e-9) -> None:
    ours, theirs = np.asarray(ours, dtype=np.float64), np.asarray(theirs, dtype=np.float64)
    assert ours.shape == theirs.shape, f"{what}: shape {ours.shape} here, {theirs.shape} in the field's reader"
    assert np.allclose(ours, theirs, atol=atol, rtol=0.0), f"{what}: differs by {np.abs(ours - theirs).max():g}"


def test_argoverse_2_reads_as_av2_reads_it():
    inputs, foreign = _foreign("av2")
    assert set(foreign) == set(inputs) and "fixture" in inputs
    for name, folder in inputs.items():
        theirs = foreign[name]
        ((parquet, map_path),) = scenario_files(Path(folder))
        scenario_id, _, tracks = track_elements(parquet)
        assert scenario_id == theirs["scenario_id"]
        assert set(tracks) == set(theirs["tracks"]), name
        for tid, track in tracks.items():
            other = theirs["tracks"][tid]
            assert track["type"] == other["type"] and list(track["step"]) == other["step"], (name, tid)
            for key in ("x", "y", "heading", "vx", "vy"):
                _close(track[key], other[key], f"{name} track {tid} {key}")
        elements = map_elements(map_path)
        assert set(elements["lanes"]) == set(theirs["lanes"]), name
        for lid, lane in elements["lanes"].items():
            other = theirs["lanes"][lid]
            for key in (
                "lane_type",
                "is_intersection",
                "successors",
                "predecessors",
                "left_neighbor",
                "right_neighbor",
            ):
                assert lane[key] == other[key], (name, lid, key, lane[key], other[key])
            _close(lane["left"], other["left"], f"{name} lane {lid} left boundary")
            _close(lane["right"], other["right"], f"{name} lane {lid} right boundary")
        assert set(elements["drivable_areas"]) == set(theirs["drivable_areas"])
        for key, ring in elements["drivable_areas"].items():  # av2 closes every ring with its first vertex
            _close(_open(ring), _open(theirs["drivable_areas"][key]), f"{name} drivable area {key}")
        for key, (edge1, edge2) in elements["crossings"].items():
            _close(edge1, theirs["crossings"][key][0], f"{name} crossing {key} edge1")
            _close(edge2, theirs["crossings"][key][1], f"{name} crossing {key} edge2")


def test_argoverse_2_sensor_logs_read_as_av2_reads_them():
    """Every annotation row (time, category, size, centre and yaw in its sweep's ego frame) and every ego pose."""
    inputs, foreign = _foreign("av2-sensor")
    assert set(foreign) == set(inputs) and "fixture" in inputs
    for name, folder in inputs.items():
        ours, theirs = log_elements(Path(folder)), foreign[name]
        ann, other = ours["annotations"], theirs["annotations"]
        assert list(ann["timestamp_ns"]) == other["timestamp_ns"] and ann["category"] == other["category"], name
        for key in ("length_m", "width_m", "x", "y"):
            _close(ann[key], other[key], f"{name} annotations {key}")
        _close(np.cos(ann["yaw"] - np.array(other["yaw"])), np.ones(len(other["yaw"])), f"{name} annotation yaws")
        order = np.argsort(ours["poses"]["timestamp_ns"], kind="stable")
        assert list(ours["poses"]["timestamp_ns"][order]) == theirs["poses"]["timestamp_ns"], name
        for key in ("x", "y"):
            _close(ours["poses"][key][order], theirs["poses"][key], f"{name} ego {key}")
        _close(
            np.cos(ours["poses"]["yaw"][order] - np.array(theirs["poses"]["yaw"])),
            np.ones(len(order)),
            f"{name} ego yaws",
        )


def _open(ring) -> np.ndarray:
    ring = np.asarray(ring, dtype=np.float64)
    while len(ring) > 1 and np.allclose(ring[0], ring[-1]):
        ring = ring[:-1]
    return ring


def _colour(name: str) -> str:
    return name.lower().replace("_", "")


def test_commonroad_reads_as_commonroad_io_reads_it():
    inputs, foreign = _foreign("commonroad")
    assert set(foreign) == set(inputs) and "fixture-2020a" in inputs
    for name, path in inputs.items():
        theirs = foreign[name]
        assert "refused" not in theirs, f"commonroad-io refused {name}: {theirs.get('refused')}"
        ours = scenario_elements(Path(path))
        assert ours["dt_s"] == pytest.approx(theirs["dt_s"])
        assert set(ours["lanelets"]) == set(theirs["lanelets"]), name
        for lid, lanelet in ours["lanelets"].items():
            other = theirs["lanelets"][lid]
            _close(lanelet["left"], other["left"], f"{name} lanelet {lid} left bound")
            _close(lanelet["right"], other["right"], f"{name} lanelet {lid} right bound")
            for key in ("successors", "predecessors"):
                assert sorted(lanelet[key]) == sorted(other[key]), (name, lid, key)
            for key in ("adjacent_left", "adjacent_right"):
                assert (list(lanelet[key]) if lanelet[key] else None) == other[key], (name, lid, key)
            if ours["version"] == "2020a":  # 2018b has no lanelet types; commonroad-io fills in its own
                assert lanelet["types"] == other["types"], (name, lid)
        assert set(ours["obstacles"]) == set(theirs["obstacles"]), name
        for oid, ob in ours["obstacles"].items():
            other = theirs["obstacles"][oid]
            assert (ob["role"], ob["type"]) == (other["role"], other["type"]), (name, oid)
            _close(ob["size"], other["size"], f"{name} obstacle {oid} size")
            states = np.array([[np.nan if v is None else v for v in row] for row in other["states"]])
            _close(ob["states"][:, :4], states[:, :4], f"{name} obstacle {oid} states")
            logged = np.isfinite(states[:, 4])
            _close(ob["states"][logged, 4], states[logged, 4], f"{name} obstacle {oid} speeds")
        assert set(ours["lights"]) == set(theirs["lights"]), name
        for lid, light in ours["lights"].items():
            other = theirs["lights"][lid]
            assert [(_colour(c), d) for c, d in light["cycle"]] == [(_colour(c), d) for c, d in other["cycle"]]
            assert light["offset"] == other["offset"]
        for iid, incomings in ours["intersections"].items():
            assert sorted([sorted(a), sorted(b)] for a, b in incomings) == theirs["intersections"][iid], (name, iid)
