"""``python -m tests.crosscheck.write_inputs DIR``: the cross-checks' inputs, listed in ``DIR/inputs.json``: the
fixtures (written here) and the shared real sample where it is beside the project."""

import json
import sys
from pathlib import Path

from tests.scenarios.recorded.fixtures import SHARED, write_av2, write_av2_sensor, write_commonroad


def inputs(directory: Path) -> dict:
    av2 = {"fixture": str(write_av2(directory / "av2-fixture"))}
    commonroad = {
        "fixture-2020a": str(write_commonroad(directory / "cr" / "fixture-2020a.xml")),
        "fixture-2018b": str(write_commonroad(directory / "cr" / "fixture-2018b.xml", version="2018b")),
        "fixture-coarse": str(write_commonroad(directory / "cr" / "fixture-coarse.xml", dt_s=0.2, steps=50)),
    }
    sensor = {"fixture": str(write_av2_sensor(directory / "sensor" / "log-1"))}
    if SHARED.is_dir():
        av2["shared"] = str(SHARED / "av2-forecasting" / "0a1e6f0a-1817-4a98-b02e-db8c9327d151")
        sensor["shared"] = str(SHARED / "av2-sensor" / "adcf7d18-0510-35b0-a2fa-b4cea13a6d76")
        commonroad["shared"] = str(SHARED / "commonroad" / "USA_US101-4_1_T-1.xml")
    return {"av2": av2, "av2-sensor": sensor, "commonroad": commonroad}


if __name__ == "__main__":
    out = Path(sys.argv[1])
    out.mkdir(parents=True, exist_ok=True)
    (out / "inputs.json").write_text(json.dumps(inputs(out), indent=1))
