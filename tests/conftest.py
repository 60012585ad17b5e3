import pytest

import evalkit.scenarios.splits as splits


@pytest.fixture(scope="session")
def generated_dir(tmp_path_factory):
    """One log of every family (one-stage) plus one two-stage group, generated once per test session without
    curation (its frames at 4 s, where the families place their events: these are tests of the generator)."""
    from evalkit.scenarios.curation import UNCURATED
    from evalkit.scenarios.generation import FAMILY_ORDER, first_slot, generate_log
    from evalkit.scenarios.splits import split_config

    out = tmp_path_factory.mktemp("generated") / "scenes"
    out.mkdir()
    cfg = split_config("navtest-mini")
    rows = [row for family in FAMILY_ORDER for row in generate_log(cfg, first_slot(family), out, UNCURATED)]
    rows += generate_log(
        split_config("navhard-mini"), first_slot("signalized_intersection"), out, UNCURATED
    )  # an intersection group
    (out.parent / "rows.json").write_text(__import__("json").dumps(rows))
    return out


@pytest.fixture(scope="session")
def generated_rows(generated_dir):
    import json

    return json.loads((generated_dir.parent / "rows.json").read_text())


TINY = {
    "navhard-mini": splits.SplitConfig("navhard-mini", "two_stage", num_logs=3, base_seed=5000, followups=(2, 2)),
    "navtest-mini": splits.SplitConfig("navtest-mini", "one_stage", num_logs=4, base_seed=4000),
}


@pytest.fixture(scope="session")
def _tiny_cache(tmp_path_factory):
    cache = tmp_path_factory.mktemp("cache")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("EVALKIT_CACHE", str(cache))
        mp.setattr(splits, "SPLITS", dict(splits.SPLITS, **TINY))
        for name in TINY:
            splits.ensure_split(name, workers=1)
    return cache


@pytest.fixture()
def tiny_navhard(_tiny_cache, monkeypatch):
    """A 3-group navhard-mini (2 follow-up pairs each) and a 4-frame navtest-mini in a private cache, for one test."""
    monkeypatch.setenv("EVALKIT_CACHE", str(_tiny_cache))
    monkeypatch.setattr(splits, "SPLITS", dict(splits.SPLITS, **TINY))
    return _tiny_cache


def pytest_collection_modifyitems(items):
    """Slow-marked tests first: with ``-n auto --dist loadfile`` their files start at once on their own workers
    instead of ending the run as its tail (each worker collects the same order, as xdist needs)."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)
