"""How a joined sweep reads: its CSV, ``summary.md`` and ``sweep.png``."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np

from evalkit.analysis.compare import MIN_UNITS_FOR_CI
from evalkit.analysis.sweep.spec import Cell, Sweep
from evalkit.core.files import atomic_write, points


def cells_csv(rows: list[dict]) -> str:
    columns = list(dict.fromkeys(k for r in rows for k in r))
    buf = io.StringIO()
    writer = csv.DictWriter(buf, columns, lineterminator="\n")
    writer.writeheader()
    for r in rows:
        writer.writerow({k: ("" if isinstance(v, float) and math.isnan(v) else v) for k, v in r.items()})
    return buf.getvalue()


def few_groups_warning(shared: int) -> str | None:
    """The warning a sweep over too few shared groups carries: its intervals only restate the values."""
    if shared >= MIN_UNITS_FOR_CI:
        return None
    return (
        f"only {shared} group(s) shared by every finished cell: the intervals have no width to speak of "
        f"(a bootstrap needs {MIN_UNITS_FOR_CI} or more); run more groups (--limit) before reading them"
    )


def summary_markdown(sweep: Sweep, rows: list[dict], marginals: dict, ref: Cell | None, shared: int) -> str:
    lines = [
        f"# Sweep {sweep.name}",
        "",
        f"{len(rows)} cells from `{sweep.path}`; EPDMS in points; intervals are "
        f"bootstrap 95% over the {shared} groups every finished cell scored; the reference cell is "
        f"`{ref.name if ref else '(none finished)'}`.",
        "",
    ]
    if few_groups_warning(shared):
        lines += [f"**Warning:** {few_groups_warning(shared)}.", ""]
    head = list(sweep.axes) + ["EPDMS", "S1 EPDMS", "S2 EPDMS", "vs reference (95% CI)", "status"]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        delta = (
            f"{100 * r['delta_vs_reference']:+.1f} ({100 * r['delta_ci_low']:+.1f} .. {100 * r['delta_ci_high']:+.1f})"
            if "delta_vs_reference" in r
            else "-"
        )
        state = r["status"] + (f": {r['reason']}" if r["reason"] else "")
        lines.append(
            "| "
            + " | ".join(
                [r[a] for a in sweep.axes]
                + [points(r.get("epdms")), points(r.get("s1_epdms")), points(r.get("s2_epdms")), delta, state]
            )
            + " |"
        )
    for axis, m in marginals.items():
        lines += [
            "",
            f"## {axis} (marginal over the other axes; reference {m['reference']})",
            "",
            "| level | cells | EPDMS (95% CI) | vs reference (95% CI over groups) | cells' EPDMS (SD) | "
            "vs reference (Welch 95% CI over cells) |",
            "|---|---|---|---|---|---|",
        ]
        for e in m["levels"]:
            spread = (
                "-"
                if e["cells"] < 2
                else " / ".join(points(x) for x in e["cell_epdms"]) + f" ({100 * e['cell_sd']:.1f})"
            )
            over_cells = (
                "-"
                if math.isnan(e["delta_cells_ci_low"])
                else f"{100 * e['delta_cells_ci_low']:+.1f} .. {100 * e['delta_cells_ci_high']:+.1f}"
            )
            lines.append(
                f"| {e['level']} | {e['cells']} | {points(e['epdms'])} ({points(e['ci_low'])} .. {points(e['ci_high'])}) | "
                f"{100 * e['delta']:+.1f} ({100 * e['delta_ci_low']:+.1f} .. {100 * e['delta_ci_high']:+.1f}) | {spread} | "
                f"{over_cells} |"
            )
    return "\n".join(lines) + "\n"


def plot_marginals(sweep: Sweep, marginals: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not marginals:
        return
    width = sum(2.4 + 0.35 * len(m["levels"]) for m in marginals.values())
    fig, axes = plt.subplots(
        1,
        len(marginals),
        figsize=(max(5.0, width), 3.8),
        squeeze=False,
        gridspec_kw={"width_ratios": [2.4 + 0.35 * len(m["levels"]) for m in marginals.values()]},
    )
    for ax, (axis, m) in zip(axes[0], marginals.items()):
        levels = m["levels"]
        x = np.arange(len(levels))
        y = np.array([100 * e["epdms"] for e in levels])
        spread = np.array(
            [[100 * (e["epdms"] - e["ci_low"]) for e in levels], [100 * (e["ci_high"] - e["epdms"]) for e in levels]]
        )
        ref_mean = y[[e["level"] for e in levels].index(m["reference"])]
        paired_lo = np.array([ref_mean + 100 * e["delta_ci_low"] for e in levels])
        paired_hi = np.array([ref_mean + 100 * e["delta_ci_high"] for e in levels])
        ax.errorbar(x, y, yerr=spread, fmt="none", ecolor="0.6", elinewidth=1, capsize=3, label="level mean, 95% CI")
        ax.vlines(
            x,
            np.minimum(paired_lo, y),
            np.maximum(paired_hi, y),
            colors="C0",
            linewidth=5,
            alpha=0.6,
            label="paired vs reference, 95% CI",
        )
        ax.plot(x, y, "o", color="C0")
        ax.set_xlim(-0.5, len(levels) - 0.5)
        ax.set_xticks(
            x,
            [e["level"] for e in levels],
            rotation=30 if len(levels) > 3 else 0,
            ha="right" if len(levels) > 3 else "center",
        )
        ax.set_title(axis, fontsize=9)
        ax.set_ylabel("EPDMS (95% CI)")
        ax.grid(axis="y", alpha=0.3)
    axes[0][0].legend(fontsize=7, loc="best")
    note = (
        "\nWARNING: too few groups, the intervals mean nothing"
        if any(m.get("few_groups") for m in marginals.values())
        else ""
    )
    fig.suptitle(
        f"sweep {sweep.name}: EPDMS per level\nthin: the level's 95% interval over groups; thick: the paired "
        "95% interval of its difference to the reference level" + note,
        fontsize=8,
    )
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    atomic_write(path, buf.getvalue())
