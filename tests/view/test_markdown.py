"""Report tables read back from markdown."""

from __future__ import annotations

from stylevla.view.markdown import cell_value, markdown_tables

REPORT = """# Evaluation: baseline:ctra

Split `test`, 30 samples.

| model | Score | PSR (%) | Cmd. resp. (%) |
|---|---:|---:|---:|
| baseline:ctra | 0.750 | 77.39 | – |

## Per style

| style | cases |
|---|---:|
| **all** | 1,280 |
| comfort | −0.5 |
"""


def test_tables_titles_captions_and_numbers():
    tables = markdown_tables(REPORT)
    assert [t["title"] for t in tables] == ["Evaluation: baseline:ctra", "Per style"]
    assert tables[0]["caption"] == "Split test, 30 samples."
    assert tables[0]["headers"] == ["model", "Score", "PSR (%)", "Cmd. resp. (%)"]
    row = tables[0]["rows"][0]
    assert [c["text"] for c in row] == ["baseline:ctra", "0.750", "77.39", "–"]
    assert [c["value"] for c in row] == [None, 0.75, 77.39, None]
    assert [[c["value"] for c in r] for r in tables[1]["rows"]] == [[None, 1280.0], [None, -0.5]]
    assert tables[1]["rows"][0][0]["text"] == "all"


def test_cell_values():
    assert cell_value("1e-3") == 0.001
    assert cell_value("12 %") is None
    assert cell_value("") is None
