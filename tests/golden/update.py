"""Rerun the baselines on the mini splits and rewrite ``tests/golden/scores.json`` (see ``tests/golden``)."""

import json

from tests.golden import GOLDEN_FILE, run_baselines, versions

if __name__ == "__main__":
    doc = {**versions(), "scores": run_baselines()}
    GOLDEN_FILE.write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")
    print(f"wrote {GOLDEN_FILE}")
