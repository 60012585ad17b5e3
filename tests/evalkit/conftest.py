import pytest

import scenarios.splits as splits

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
