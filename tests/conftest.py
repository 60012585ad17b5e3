import pytest


@pytest.fixture(scope="session")
def generated_dir(tmp_path_factory):
    """One log of every family (one-stage) plus one two-stage group, generated once per test session."""
    from scenarios.splits import generate_log, split_config

    out = tmp_path_factory.mktemp("generated") / "scenes"
    out.mkdir()
    cfg = split_config("navtest-mini")
    rows = [row for i in range(10) for row in generate_log(cfg, i, out)]
    rows += generate_log(split_config("navhard-mini"), 7, out)  # an intersection group
    (out.parent / "rows.json").write_text(__import__("json").dumps(rows))
    return out


@pytest.fixture(scope="session")
def generated_rows(generated_dir):
    import json

    return json.loads((generated_dir.parent / "rows.json").read_text())
