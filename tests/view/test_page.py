"""The page in a real headless browser (Debian's chromium, driven by Playwright): open a dataset
and runs, filter, move the step slider, toggle a style, open a sample from a run's table, play a
closed-loop episode. Screenshots must have content; numbers in the DOM must be metrics.json's."""

from __future__ import annotations

import io
import json
import shutil

import numpy as np
import pytest
from PIL import Image

from stylevla.drive.run import read_episodes
from stylevla.view.catalog import open_folders
from stylevla.view.server import create_app

from ..serving import LocalServer

CHROMIUM = "/usr/bin/chromium"
ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
pytestmark = pytest.mark.skipif(
    shutil.which(CHROMIUM) is None, reason="needs Debian's chromium (make system-deps)"
)


@pytest.fixture(scope="module")
def page(view_folders):
    """One browser for the module, on a server over the dataset, both runs and both drives."""
    sync_api = pytest.importorskip("playwright.sync_api")
    catalog = open_folders(
        [
            view_folders.data,
            view_folders.ctra,
            view_folders.oracle,
            view_folders.drive_ctra,
            view_folders.drive_planner,
        ]
    )
    server = LocalServer(create_app(catalog))
    with server, sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        pg = browser.new_page(viewport={"width": 1400, "height": 1000})
        errors: list[str] = []
        pg.on("pageerror", lambda e: errors.append(str(e)))
        pg.goto(f"http://127.0.0.1:{server.port}/")
        pg.wait_for_selector("body[data-ready='1']", timeout=60_000)
        pg.errors = errors
        yield pg
        browser.close()
    assert errors == []


def _has_content(png: bytes, min_share: float = 0.05, min_colours: int = 50) -> bool:
    """Whether a screenshot is more than one flat colour: enough pixels differ from the most
    common one, and there are enough distinct colours."""
    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).reshape(-1, 3)
    colours, counts = np.unique(img, axis=0, return_counts=True)
    return len(colours) >= min_colours and 1 - counts.max() / len(img) >= min_share


def _wait_sample(page, sample_id: str) -> None:
    page.wait_for_function(
        "id => document.getElementById('sample-line').dataset.sample === id", arg=sample_id
    )


def test_open_and_filter(page, view_folders):
    kinds = page.locator("#folders .folder b").all_inner_texts()
    assert sorted(kinds) == sorted(
        ["dataset", "evaluation run", "evaluation run", "export", "drive run", "drive run"]
    )
    assert page.locator("#scenarios li.scenario").count() == 2
    assert page.inner_text("#scenario-count") == "2 of 2"
    options = page.locator("#filter-country option").all_inner_texts()
    assert options == ["any country (2)", "USA (1)", "ZAM (1)"]
    page.select_option("#filter-country", "USA")
    assert page.locator("#scenarios li.scenario").all_inner_texts()[0].startswith("USA_US101")
    assert page.inner_text("#scenario-count") == "1 of 2"
    # the other filters count within the chosen country
    assert page.locator("#filter-style option").first.inner_text() == "any style (1)"
    page.select_option("#filter-country", "")
    assert page.locator("#scenarios li.scenario").count() == 2


def test_slider_and_style_toggles(page):
    page.click("#tabs button[data-tab=scenario]")
    page.click("li.scenario[data-id='USA_US101-3_3_T-1']")
    scenario = page.evaluate("S.scenario")
    steps = scenario["rollouts"][0]["steps"]
    _wait_sample(page, steps[0]["id"])
    first = page.locator("#bev-frame").screenshot()
    assert _has_content(first) and _has_content(page.locator("#fpv-frame").screenshot())
    page.locator("#step").fill("3")
    _wait_sample(page, steps[3]["id"])
    assert steps[3]["id"] in page.get_attribute("#bev-img", "src")
    assert steps[3]["id"] in page.get_attribute("#fpv-img", "src")
    page.wait_for_function("document.getElementById('bev-img').complete")
    styles = page.evaluate("Object.keys(S.sample.futures)")
    assert len(styles) >= 2
    lines = page.locator("#bev-overlay polyline.future")
    assert lines.count() == len(styles)
    before = page.locator("#bev-frame").screenshot()
    hidden = styles[-1]
    page.uncheck(f"#style-toggles input[data-style={hidden}]")
    assert lines.count() == len(styles) - 1
    assert page.locator(f"#bev-overlay [data-style={hidden}]").count() == 0
    assert page.locator(f"#speed-chart [data-style={hidden}]").count() == 0
    assert page.locator("#speed-chart polyline.speed-future").count() == len(styles) - 1
    after = page.locator("#bev-frame").screenshot()
    assert before != after and _has_content(after)
    page.check(f"#style-toggles input[data-style={hidden}]")
    assert lines.count() == len(styles)


def test_open_a_sample_from_the_run_table(page, view_folders):
    metrics = json.loads((view_folders.ctra / "metrics.json").read_text())
    per = metrics["per_sample"]
    page.click("#tabs button[data-tab=runs]")
    run = page.locator(".run[data-run=r0]")
    # the report's own table, with metrics.json's numbers
    header = run.locator("table.report").first.locator("th").all_inner_texts()
    cells = run.locator("table.report").first.locator("tbody tr").first.locator("td")
    ade_cell = cells.nth([h.split(" ▼")[0] for h in header].index("ADE (m)"))
    assert ade_cell.inner_text() == f"{metrics['overall']['ade']:.3f}"
    # the samples table: worst ADE first; a click opens the sample
    rows = run.locator("table.samples tbody tr")
    worst = max(
        range(len(per["ids"])), key=lambda i: per["ade"][i] if per["ade"][i] is not None else -1
    )
    assert rows.first.get_attribute("data-id") == per["ids"][worst]
    run.locator("button.worst-disagreement").click()
    top = float(rows.first.locator("td[data-key=disagreement]").get_attribute("data-value"))
    shown = [
        float(v) if v else -1.0
        for v in rows.locator("td[data-key=disagreement]").evaluate_all(
            "tds => tds.map(td => td.dataset.value)"
        )
    ]
    assert top == max(shown) == 1.0  # the command-blind baseline disagrees on every state
    sample_id = rows.first.get_attribute("data-id")
    rows.first.click()
    _wait_sample(page, sample_id)
    assert page.locator("#scenario-view").is_visible()
    i = per["ids"].index(sample_id)
    factual = page.locator("#answers-table tr.answer-row[data-run=r0][data-counterfactual='0']")
    assert factual.count() == 1
    for key in ("score", "ade", "fde", "kce", "mae_v", "mae_heading"):
        value = factual.locator(f"td[data-key={key}]").get_attribute("data-value")
        assert float(value) == per[key][i], key
    counterfactual = page.locator(
        "#answers-table tr.answer-row[data-run=r0][data-counterfactual='1']"
    )
    assert counterfactual.count() >= 1
    assert (
        page.locator("#answers-table tr.answer-row[data-run=r1]").count()
        == 1 + counterfactual.count()
    )
    shown = page.locator("#answers-table tr.disagreement-row[data-run=r0] .disagreement")
    assert float(shown.get_attribute("data-value")) == 1.0
    assert page.locator("#bev-overlay polyline.answer[data-run=r0]").count() >= 2
    assert page.inner_text("#prompt").startswith("You are the motion planner")


def test_play_a_closed_loop_episode(page, view_folders):
    page.click("#tabs button[data-tab=drive]")
    episode_id = page.input_value("#episode")
    panels = page.locator(".episode-panel")
    assert panels.count() == 2  # the model and the planner, side by side
    lines = {e["id"]: e for e in read_episodes(view_folders.drive_ctra)}
    ctra = page.locator(".episode-panel[data-drive=c0]")
    assert ctra.locator(".end-reason").inner_text() == lines[episode_id]["end_reason"]
    frame0 = ctra.locator(".episode-frame").get_attribute("src")
    path0 = ctra.locator("polyline.path-driven").get_attribute("points").count(" ")
    page.click("#play")
    page.wait_for_function("S.tick >= 3", timeout=10_000)
    page.click("#play")  # pause
    assert ctra.locator(".episode-frame").get_attribute("src") != frame0
    assert ctra.locator("polyline.path-driven").get_attribute("points").count(" ") > path0
    tick = page.evaluate("S.tick")
    assert ctra.locator(".tick-line").get_attribute("data-tick") == str(tick)
    page.wait_for_function(
        "[...document.querySelectorAll('.episode-frame')].every(i => i.complete && i.naturalWidth)"
    )
    assert _has_content(ctra.screenshot())
