"""Documents that describe code stay true to it."""

from __future__ import annotations

from pathlib import Path

from mambo_sim.run.metrics import EXPECTABLE_METRICS
from mambo_sim.scenario.spec import scenario_field_table

DOCS = Path(__file__).resolve().parent.parent / "docs"


def test_scenarios_doc_field_table_is_current():
    text = (DOCS / "scenarios.md").read_text()
    start = text.index("-->\n", text.index("<!-- generated")) + 4
    end = text.index("\n<!-- end of generated table -->")
    assert text[start:end] == scenario_field_table(), "run: mambo-sim schema --markdown"


def test_scenarios_doc_lists_every_metric():
    text = (DOCS / "scenarios.md").read_text()
    for metric in EXPECTABLE_METRICS:
        assert f"`{metric}`" in text, metric
