import base64
import re
import shutil
import subprocess
import xml.etree.ElementTree as ET
from html.parser import HTMLParser

import pytest

from evalkit.analysis.report import build_report
from evalkit.cli import main
from evalkit.results.rundir import RunDirError
from evalkit.run.runner import RunConfig, run


class _Collect(HTMLParser):
    def __init__(self):
        super().__init__()
        self.tags, self.images, self.text = [], [], []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        if tag == "img":
            self.images.append(dict(attrs)["src"])

    def handle_data(self, data):
        self.text.append(data)


@pytest.fixture()
def two_runs(tiny_navhard, tmp_path):
    a, b = tmp_path / "cv", tmp_path / "stop"
    run(RunConfig(agent="constant-velocity", split="navhard-mini", stages=2, limit=2), a)
    run(RunConfig(agent="stop", split="navhard-mini", stages=2, limit=2), b)
    return a, b


def test_the_report_is_self_contained_and_holds_every_section(two_runs):
    page = build_report(list(two_runs))
    doc = _Collect()
    doc.feed(page)
    text = " ".join(doc.text)
    for heading in (
        "Leaderboard",
        "Sub-metrics per stage",
        "Per-scene EPDMS",
        "By scene family",
        "Worst scenes",
        "Provenance",
    ):
        assert heading in text
    assert "constant-velocity" in text and "stop" in text and "epdms-navsim" in text and "config hash" in text
    assert doc.tags.count("tr") >= 4 + 2 * 12  # leaderboard (2 agents x 2 stages) and two provenance tables
    charts = re.findall(r"<svg .*?</svg>", page, flags=re.S)
    assert len(charts) == 4  # sub-metrics of stage 1 and of stage 2, the distribution, the families
    for chart in charts:  # well-formed, with one bar per (agent, sub-metric) drawn where the value exists
        ET.fromstring(chart)
    assert charts[0].count("<rect") > 2 * 5 and "<polyline" in charts[2]
    for src in doc.images:  # the snapshots; nothing is fetched from elsewhere
        assert src.startswith("data:image/png;base64,")
        assert base64.b64decode(src.split(",", 1)[1])[:4] == b"\x89PNG"
    assert not re.search(r"(src|href)=\"(http|/|\.)", page)


def test_the_cli_writes_the_page_and_refuses_a_non_run(two_runs, tmp_path, capsys):
    out = tmp_path / "r.html"
    assert main(["report", *map(str, two_runs), "--out", str(out)]) == 0 and out.stat().st_size > 10_000
    with pytest.raises(RunDirError, match="no summary.json"):
        build_report([tmp_path])
    assert main(["report", str(tmp_path)]) == 2


@pytest.mark.skipif(
    not (shutil.which("chromium") or shutil.which("chromium-browser")), reason="no chromium on this machine"
)
def test_a_headless_browser_renders_the_page(two_runs, tmp_path):
    out = tmp_path / "r.html"
    out.write_text(build_report(list(two_runs)))
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    dom = subprocess.run(
        [browser, "--headless", "--no-sandbox", "--disable-gpu", "--dump-dom", out.as_uri()],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert dom.returncode == 0 and "<table>" in dom.stdout and "constant-velocity" in dom.stdout
    shot = tmp_path / "shot.png"
    subprocess.run(
        [
            browser,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            f"--screenshot={shot}",
            "--window-size=1200,2000",
            out.as_uri(),
        ],
        capture_output=True,
        timeout=120,
    )
    assert shot.is_file() and shot.stat().st_size > 10_000
