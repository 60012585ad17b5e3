import pytest

import scenarios.splits as splits


@pytest.fixture(scope="session")
def tiny_navhard(tmp_path_factory):
    """A 3-group navhard-mini (2 follow-up pairs each) and a 4-frame navtest-mini in a private cache."""
    cache = tmp_path_factory.mktemp("cache")
    mp = pytest.MonkeyPatch()
    mp.setenv("EVALKIT_CACHE", str(cache))
    mp.setattr(splits, "SPLITS", dict(splits.SPLITS, **{
        "navhard-mini": splits.SplitConfig("navhard-mini", "two_stage", num_logs=3, base_seed=5000, followups=(2, 2)),
        "navtest-mini": splits.SplitConfig("navtest-mini", "one_stage", num_logs=4, base_seed=4000),
    }))
    splits.ensure_split("navhard-mini", workers=1)
    splits.ensure_split("navtest-mini", workers=1)
    yield cache
    mp.undo()
