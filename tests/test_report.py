"""The committed report agrees with the summaries it was generated from, and with the paper."""
from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from ppc_controller_node.laws import LABELS
from scenarios.paper import ORDER, PAPER_TABLE2, SCENARIOS, _e, ppb_cell

REPORT = Path(__file__).resolve().parents[1] / "report"


def test_table2_numbers_match_the_summaries_and_the_paper():
    text = (REPORT / "report.md").read_text()
    table = text[text.index("## Table 2"):]
    table = table[:table.index("\n## ", 1)]
    by_label = {**{v: k for k, v in LABELS.items()}, "CTC": "ctc"}
    names = "|".join(re.escape(x) for x in by_label)
    rows = [ln for ln in table.splitlines() if re.match(rf"\| \S.* \| ({names}) \|", ln)]
    assert len(rows) == len(ORDER) * len(SCENARIOS)
    # the paper's law is labelled PC and sits where the paper has it, its variants below it
    first = [by_label[ln.split("|")[2].strip()] for ln in rows[:len(ORDER)]]
    assert first == ORDER and first.index("ppc") < first.index("ppc_deadzone")
    for row in rows:
        cells = [c.strip() for c in row.strip("|").split("|")]
        scenario = cells[0].split("(")[-1].rstrip(")") if "(" in cells[0] else cells[0]
        controller = by_label[cells[1]]
        summary = json.loads((REPORT / "summaries" / f"{scenario}.json").read_text())
        run = next(r for r in summary["runs"] if r["controller"] == controller)
        paper = PAPER_TABLE2.get(scenario, {}).get(controller, (None, None, None))
        for i in range(3):
            assert cells[2 + 2 * i] == _e(run["rms_rad"][i]), (scenario, controller, i)
            assert cells[3 + 2 * i] == _e(paper[i]), (scenario, controller, i)
        assert cells[8] == ppb_cell(run)
        assert cells[8].startswith("yes" if run["ppb_satisfied"] else "no")
        assert cells[9] == _e(run["diverged_at_s"]) + (
            f" (E over {run['samples']} samples)" if run["diverged_at_s"] is not None else "")


def test_every_figure_the_report_shows_is_committed():
    text = (REPORT / "report.md").read_text()
    figures = re.findall(r"\]\((figures/[^)]+\.png)\)", text)
    assert len(figures) >= 3 * len(SCENARIOS)
    for f in figures:
        assert (REPORT / f).stat().st_size > 10_000, f


#: The paper (shared/seed beside the checkout; not redistributed with the project).
SEED = sorted((REPORT.parents[1] / "shared" / "seed").glob("*.txt"))
#: The paper's scenario numbers, as Section 4 names them
SCENARIO_OF = {1: "normal", 2: "fault", 3: "backlash", 4: "initial_out_of_bound",
               5: "inertia_uncertainty"}


def _number(cell: str) -> float:
    """A Table 2 cell as printed: ``0.0341``, ``$5.1e^{-4}$``, ``$1.43e^{3}$``."""
    m = re.fullmatch(r"\$?([0-9.]+)(?:e\^\{([+-]?[0-9]+)\})?\$?", cell.strip())
    assert m, cell
    return float(f"{m.group(1)}e{m.group(2) or 0}")


@pytest.mark.skipif(not SEED, reason="the paper (shared/seed) is not beside this checkout")
def test_paper_table2_is_quoted_as_printed():
    """PAPER_TABLE2 against Table 2 parsed from the paper's text: every scenario, controller
    and joint."""
    text = SEED[0].read_text()
    block = text[text.index("Table 2"):]
    block = block[:block.index("proposed control. These are confirmed")]
    parsed: dict[str, dict[str, tuple]] = {}
    numbers: list[int] = []
    for line in block.splitlines():
        cells = [c for c in line.split("\t") if c.strip()]
        if cells and cells[0].strip().startswith("Scenario"):
            numbers = [int(n) for n in re.findall(r"Scenario (\d)", line)]
        elif cells and cells[0] in LABELS.values():
            controller = {v: k for k, v in LABELS.items()}[cells[0]]
            values = [_number(c) for c in cells[1:]]
            for i, n in enumerate(numbers):
                parsed.setdefault(SCENARIO_OF[n], {})[controller] = tuple(values[3 * i:3 * i + 3])
    assert parsed == PAPER_TABLE2

def test_the_sensor_robustness_table_is_read_from_the_sweep_results():
    """Each cell of the committed sensor table is its run in report/sweeps/sensors.json, and
    every condition x controller (the six laws and the PC's variants) is there."""
    from scenarios.analysis.tasks import SENSOR_CONDITIONS, column
    text = (REPORT / "report.md").read_text()
    part = text[text.index("## Sensor faults"):]
    part = part[:part.index("**Chattering**")]
    doc = json.loads((REPORT / "sweeps" / "sensors.json").read_text())
    by = {(r["condition"], column(r)): r for r in doc["results"]}
    cols = list(dict.fromkeys(column(r) for r in doc["results"]))
    assert set(ORDER) <= set(cols)
    rows = [ln for ln in part.splitlines() if ln.startswith("| ") and ": " in ln.split("|")[1]]
    assert [ln.split("|")[1].split(":")[0].strip() for ln in rows] == list(SENSOR_CONDITIONS)
    for ln in rows:
        cells = [c.strip() for c in ln.strip("|").split("|")]
        cond = cells[0].split(":")[0]
        for c, cell in zip(cols, cells[1:]):
            r = by[(cond, c)]
            if r["diverged_at_s"] is not None:
                assert cell == f"**diverged {_e(r['diverged_at_s'])} s**", (cond, c)
            else:
                word = "kept" if r["ppb_satisfied"] else "**lost**"
                assert cell == f"{word} {_e(r['max_error_norm_after_settling_rad'])}", (cond, c)


def _section(text: str, title: str) -> str:
    part = text[text.index(title):]
    return part[:part.index("\n## ", 1)]


def test_the_studies_of_where_each_law_holds_are_read_from_their_results():
    """The continuous-time limit (at least four rates, every Table 2 cell), the envelope (every
    law and variant, at least 27 cells each, unlimited and torque-limited), the torque-limited
    Table 2 and the scenario-5 sensitivity are in the report, each number its result's."""
    from scenarios.analysis.sections import ORDER as LAWS
    text = (REPORT / "report.md").read_text()
    lim = json.loads((REPORT / "sweeps" / "limit.json").read_text())
    assert len(lim["cells"][0]["rates_hz"]) >= 4
    part = _section(text, "## The continuous-time limit")
    for c in lim["cells"]:
        assert (f"| {c['scenario']} | {LABELS[c['controller']]} | {c['joint']} | "
                f"{_e(c['E'][0])} | {_e(c['limit'])} |") in part, c
    assert {c["controller"] for c in lim["cells"]} >= {"pid", "smpid", "logblf", "tanblf",
                                                       "ppc", "ppc_deadzone", "ppc_limited"}
    env = json.loads((REPORT / "sweeps" / "envelope.json").read_text())
    part = _section(text, "## Where each law holds")
    for law in LAWS:
        for limited in ("", " limited"):
            n = sum(v for v in env["outcomes"][law + limited].values())
            assert n >= 27, (law, limited)
        a, b = env["outcomes"][law], env["outcomes"][law + " limited"]
        label = LABELS.get(law, "CTC")
        assert (f"| {label} | {a['kept']} | {a['lost']} | {a['diverged']} | {b['kept']} | "
                f"{b['lost']} | {b['diverged']} |") in part
        assert (REPORT / "sweeps" / f"envelope_{law}.png").stat().st_size > 10_000
    torque = json.loads((REPORT / "sweeps" / "torque.json").read_text())
    part = _section(text, "## Table 2 under the PUMA 560 torque limits")
    rows = {tuple(c.strip() for c in ln.strip("|").split("|")[:2]): ln
            for ln in part.splitlines() if ln.startswith("| ")}
    for r in torque["results"]:
        row = rows[(r["scenario"], LABELS.get(r["controller"], "CTC"))]
        assert (", ".join(_e(x) for x in r["rms_rad"])
                + f" | {'yes' if r['ppb_satisfied'] else 'no'} |") in row, row
        assert row.endswith(f"| {_e(r['diverged_at_s'])} |"), row
    assert "## What scenario 5 can show" in text
