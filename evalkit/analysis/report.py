"""``evalkit report DIR [DIR...]``: one self-contained HTML page (charts inlined as SVG, snapshots as PNG) about one
or more runs.

Sections: the leaderboard; each sub-metric per agent and stage; the distribution of per-scene EPDMS; EPDMS by scene
family; the worst scenes of each run with their failure snapshots (made from the run's results where the run had
no ``--record``); and every run's provenance (metric version, config hash, commit, package versions).
"""

from __future__ import annotations

import base64
import html
from pathlib import Path

import numpy as np

from evalkit.results.rundir import RunDir
from evalkit.results.tables import merged_leaderboard
from evalkit.viz.svgchart import grouped_bars, step_histograms

WORST_SCENES = 6
FORMULAS = {
    "epdms": "EPDMS = NC x DAC x DDC x TLC x (5 EP + 5 TTC + 2 LK + 2 HC + 2 EC) / 16",
    "pdms": "PDMS (NAVSIM v1.1) = NC x DAC x (5 EP + 5 TTC + 2 C) / 12 (DDC reported, weight 0)",
    "cls": "CLS (closed loop, one drive) = NC x DAC x DDC x TLC (worst 4 s window) x MP (EP >= 0.2) x (5 EP + 5 TTC + 2 LK "
    "+ 2 HC) / 14, EP against PDM-Closed driven closed-loop, TTC / LK / HC averaged over the windows",
}
STYLE = """body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;color:#222}
table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #ccc;padding:4px 8px;text-align:right}
th{background:#f0f0f4}td:first-child,th:first-child{text-align:left}img,svg{max-width:100%;height:auto}
.grid{display:grid;grid-template-columns:repeat(auto-fill,minmax(320px,1fr));gap:12px}
.card{border:1px solid #ddd;padding:8px;border-radius:6px}code{background:#f4f4f4;padding:1px 4px}"""


def _load(run_dir: Path) -> dict:
    run = RunDir(run_dir)
    summary = run.summary()
    metric = summary.definition
    rows = run.rows()
    if metric.name == "cls":  # a drive's windows are scored with EPDMS: the report is about the drives
        rows = [row for row in rows if row["role"] == "drive"]
    return {"dir": run_dir, "summary": summary, "rows": rows, "metric": metric}


def _figures(runs: list[dict]) -> dict[str, str]:
    """The report's three charts as inline SVG: sub-metric means per stage, the per-scene score distribution, and
    the mean scene score per family."""
    names = [r["summary"].agent for r in runs]
    metric = runs[0]["metric"]
    key, label = metric.name, metric.label
    stages = [("stage_one", "stage 1")] + (
        [("stage_two", "stage 2")] if any(r["summary"].stage_two for r in runs) else []
    )
    submetrics = []
    for stage, stage_label in stages:
        series = {}
        for name, r in zip(names, runs):
            means = getattr(r["summary"], stage) or {}
            series[name] = [100 * means[m] if means.get(m) is not None else np.nan for m in metric.names]
        submetrics.append(
            grouped_bars(
                [m.upper() for m in metric.names], series, f"{stage_label} mean [%]", f"{stage_label} sub-metric means"
            )
        )
    scores = {name: np.array([row[key] for row in r["rows"] if row["valid"]], float) for name, r in zip(names, runs)}
    distribution = step_histograms(scores, np.linspace(0, 1, 21), f"per-scene {label}", "scenes", f"per-scene {label}")
    families = sorted({row["family"] for r in runs for row in r["rows"]})
    by_family = {
        name: [100 * np.mean([row[key] for row in r["rows"] if row["family"] == f] or [np.nan]) for f in families]
        for name, r in zip(names, runs)
    }
    family_chart = grouped_bars(
        [f.replace("_", "\n") for f in families],
        by_family,
        f"mean scene {label} [%]",
        f"mean scene {label} by family",
        height=290,
    )
    return {"submetrics": "<br>".join(submetrics), "distribution": distribution, "families": family_chart}


def _snapshot_uri(run: dict, row: dict) -> str | None:
    """The scene's failure snapshot (made now from the run's results if missing), as a data URI."""
    path = run["dir"] / "snapshots" / f"{row['token']}.png"
    if not path.is_file():
        from evalkit.scenarios.schema import load_scene
        from evalkit.scenarios.splits import ensure_split
        from evalkit.viz.snapshots import snapshot

        record = RunDir(run["dir"]).record(row["token"])
        scene_file = ensure_split(run["summary"].split) / f"{row['token']}.json"
        if (
            record is None
            or not scene_file.is_file()
            or snapshot(path, load_scene(scene_file), record, run["summary"].traffic) is None
        ):
            return None
    return "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode()


def _markdown_table(md: str) -> str:
    lines = [ln for ln in md.strip().splitlines() if ln.startswith("|")]
    if not lines:
        return f"<pre>{html.escape(md)}</pre>"
    cells = [[c.strip() for c in ln.strip("|").split("|")] for ln in lines if not set(ln) <= set("|-: ")]
    head, body = cells[0], cells[1:]
    return (
        "<table><tr>"
        + "".join(f"<th>{html.escape(c)}</th>" for c in head)
        + "</tr>"
        + "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>" for row in body)
        + "</table>"
    )


def _worst(run: dict) -> str:
    metric = run["metric"]
    rows = sorted(run["rows"], key=lambda r: (r["valid"], r[metric.name]))[:WORST_SCENES]
    cards = []
    for row in rows:
        fails = [m.upper() for m in metric.multipliers if row.get(m) is not None and np.isfinite(row[m]) and row[m] < 1]
        uri = _snapshot_uri(run, row) if fails else None
        what = (
            html.escape(row["reason"])
            if not row["valid"]
            else ("fails " + ", ".join(fails) if fails else "no multiplier failure")
        )
        img = f'<img alt="snapshot of {row["token"]}" src="{uri}">' if uri else ""
        cards.append(
            f'<div class="card"><b>{html.escape(row["token"])}</b> ({html.escape(row["family"])}, {html.escape(row["role"])}): '
            f"{metric.label} {100 * row[metric.name]:.1f}, {what}<br>{img}<br><code>evalkit view {html.escape(str(run['dir']))} "
            f"{html.escape(row['token'])}</code></div>"
        )
    return '<div class="grid">' + "".join(cards) + "</div>"


def _provenance(run: dict) -> str:
    s = run["summary"]
    env = s.environment
    packages = ", ".join(f"{k} {v}" for k, v in sorted(env.get("packages", {}).items()))
    items = {
        "run": str(run["dir"]),
        "agent": s.agent,
        "split": s.split,
        "stages": s.stages,
        "traffic": s.traffic,
        "metric version": s.metric_version,
        "config hash": s.config_hash,
        "code commit": env.get("commit", "?"),
        "python": env.get("python", "?"),
        "packages": packages,
        "scenes": f"{s.scenes} ({s.invalid_scenes} invalid)",
        "planner latency": ", ".join(f"{k} {v:.1f} ms" for k, v in s.planner_latency_ms.items()),
    }
    return (
        "<table>"
        + "".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(str(v))}</td></tr>" for k, v in items.items())
        + "</table>"
    )


def _markdown_blocks(md: str) -> str:
    """Markdown of tables and paragraphs (blank-line separated) as HTML."""
    return "\n".join(
        _markdown_table(block) if block.lstrip().startswith("|") else f"<p>{html.escape(block.strip())}</p>"
        for block in md.strip().split("\n\n")
    )


def build_report(run_dirs: list[Path], warnings: list[str] = (), stability: dict | None = None) -> str:
    """The HTML page (a string) of ``run_dirs``; they must be comparable (the leaderboard's rule). ``warnings``
    (e.g. runs over different scenes, from :func:`evalkit.results.tables.scene_coverage`) head the page; ``stability``
    (:func:`evalkit.analysis.stability.stability` of the runs) adds the ranking-stability section."""
    runs = [_load(Path(d)) for d in run_dirs]
    metric = runs[0]["metric"]
    board = merged_leaderboard([r["dir"] for r in runs], "md")
    figures = _figures(runs)
    title = "evalkit report: " + ", ".join(r["summary"].agent for r in runs) + f" on {runs[0]['summary'].split}"
    parts = (
        [
            "<!doctype html><html lang='en'><head><meta charset='utf-8'>"
            f"<title>{html.escape(title)}</title><style>{STYLE}</style></head><body>",
            f"<h1>{html.escape(title)}</h1>",
        ]
        + [f"<p><b>Warning:</b> {html.escape(w)}</p>" for w in warnings]
        + [
            "<h2>Leaderboard</h2>",
            _markdown_table(board),
            f"<p>{FORMULAS[metric.name]}, per scene; two-stage splits average stage 1 with the weighted stage 2 of each "
            "group.</p>",
            "<h2>Sub-metrics per stage</h2>",
            figures["submetrics"],
            f"<h2>Per-scene {metric.label}</h2>",
            figures["distribution"],
            "<h2>By scene family</h2>",
            figures["families"],
            "<h2>Worst scenes</h2>",
        ]
    )
    for run in runs:
        parts += [f"<h3>{html.escape(run['summary'].agent)}</h3>", _worst(run)]
    if stability is not None:
        from evalkit.analysis.stability import to_markdown

        parts += ["<h2>Ranking stability</h2>", _markdown_blocks(to_markdown(stability))]
    parts.append("<h2>Provenance</h2>")
    parts += [_provenance(run) for run in runs]
    parts.append("</body></html>")
    return "\n".join(parts)
