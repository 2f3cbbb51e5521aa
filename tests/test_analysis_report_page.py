"""The report as a reviewer reads it: opened in a real headless Chromium at 1280 px, a study with
three conditions of simulated observers. The summary comes first; the verdict is said in the
words that match the CI ("detection exceeds the margin"); no "0.000" anywhere; every singular
variance named; the GLMM, the likelihood-ratio tests, the lag table and the per-condition power
are there; no table runs off the page; the timelines colour each condition's intervals."""

from __future__ import annotations

import base64
import io
import json
from dataclasses import replace

import numpy as np
import pytest
from conftest import need_tool

CONDITIONS = ("lstm", "ridge", "control")


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    from analysis.report.write import build_report
    from analysis.results import ReportSettings
    from analysis.simulation.observers import ObserverModel, write_logs
    from stimuli.design.schedule import ScheduleParams
    from stimuli.synthetic import write_key

    root = tmp_path_factory.mktemp("page")
    key = write_key(root / "key" / "key.json", n_items=6, versions=3, duration_s=40.0,
                    params=ScheduleParams(count=3, catch=1, min_duration=1.5, max_duration=3.0, min_gap=1.5),
                    conditions=CONDITIONS)
    m = ObserverModel()
    hits = (("lstm", 0.35), ("ridge", 0.5), ("control", 0.95))
    model = replace(m, first=replace(m.first, condition_hit_prob=hits),
                    repeated=replace(m.repeated, condition_hit_prob=hits))
    write_logs(key, root / "logs", 14, model, seed=3)
    stats = build_report(root / "key", [root / "logs"], root / "report", ReportSettings(n_pb=0, n_boot=300))
    return root / "report", stats


def test_the_report_reads_as_a_reviewer_needs(report, tmp_path):
    need_tool("chromium", "chromedriver")
    from selenium.webdriver.common.by import By

    from study_app.online.browser import chromium

    folder, stats = report
    driver = chromium()
    try:
        driver.set_window_size(1280, 900)
        driver.get((folder / "report.html").as_uri())
        text = driver.find_element(By.TAG_NAME, "body").text
        driver.save_screenshot(str(tmp_path / "report-top.png"))  # looked at: the summary first
        headings = [h.text for h in driver.find_elements(By.CSS_SELECTOR, "h2")]
        assert headings[0] == "Summary" and headings.index("Results") > headings.index("Summary")
        first_img = driver.find_elements(By.CSS_SELECTOR, "figure img")[0]
        assert first_img.get_attribute("alt") == "summary figure"
        # the CI lies above the margin: said as a finding, with its test
        assert "not equivalent: detection exceeds the margin" in text and "minimum-effect test" in text
        assert "equivalence not shown" not in text and "0.000" not in text
        # every singular variance named, in its model's paragraph
        for model, title in (("glmm", "Binomial GLMM of marked segments"), ("mixed_model", "Linear mixed model")):
            para = driver.execute_script(
                "const h = [...document.querySelectorAll('h3')].find(x => x.textContent.startsWith(arguments[0]));"
                "return h.nextElementSibling.textContent;", title)
            for name in stats[model]["singular"]:
                assert name in para, (model, name)
            assert ("Singular fit" in para) == bool(stats[model]["singular"])
        for needle in ("Binomial GLMM of marked segments (primary)", "Model comparison", "Information criteria",
                       "Main results at other reaction lags", "Participants needed", "Per-item rates",
                       "Holm (1979) step-down within each family", "the 9 conditions"):
            assert needle in text, needle
        power = {(r["condition"], r["phase"]) for r in stats["power"]["rows"]}
        assert {(c, "first") for c in ("all", *CONDITIONS)} <= power
        lrt = {(r["model"], r["term"]) for r in stats["model_comparison"]["tests"]}
        assert {("GLMM", "type"), ("GLMM", "condition"), ("GLMM", "by-participant slopes"), ("LMM", "type")} <= lrt
        # no table cut off: each sits in a box inside the page that scrolls sideways when it is wider
        boxes = driver.execute_script("""
            return [...document.querySelectorAll('table')].map(t => {
              const box = t.closest('div.scroll'); if (!box) return {box: false};
              const r = box.getBoundingClientRect();
              return {box: true, overflow: getComputedStyle(box).overflowX, right: r.right,
                      wide: t.scrollWidth > box.clientWidth, scrolls: box.scrollWidth > box.clientWidth};
            });""")
        assert boxes and all(b["box"] for b in boxes)
        assert all(b["overflow"] in ("auto", "scroll") and b["right"] <= 1280 for b in boxes)
        assert all(b["scrolls"] == b["wide"] for b in boxes)
        assert any(b["wide"] for b in boxes)  # some tables are wider than the page: they scroll
    finally:
        driver.quit()


def test_the_timelines_colour_each_condition(report):
    """A timeline's predicted intervals in each condition's colour (blended over white as drawn)."""
    from PIL import Image

    from analysis.report.figures import condition_colors

    folder, _ = report
    html = (folder / "report.html").read_text()
    start = html.index('<figure id="timeline-')
    b64 = html[html.index("base64,", start) + 7:html.index('"', html.index("base64,", start))]
    img = np.asarray(Image.open(io.BytesIO(base64.b64decode(b64))).convert("RGB"), float)
    for cond, hexcol in condition_colors(CONDITIONS).items():
        rgb = np.array([int(hexcol[k:k + 2], 16) for k in (1, 3, 5)], float)
        blended = 0.3 * rgb + 0.7 * 255  # the spans' alpha over the white axes
        close = (np.abs(img - blended).max(axis=2) < 12).sum()
        assert close > 200, (cond, close)  # a band of that colour, not a stray pixel


def test_stats_json_holds_the_models_and_their_criteria(report):
    folder, _ = report
    stats = json.loads((folder / "stats.json").read_text())
    assert stats["models"]["primary"].startswith("the binomial GLMM")
    assert stats["glmm"]["family"] == "binomial" and stats["glmm"]["formula"].startswith("cbind(k, n - k)")
    crit = stats["model_comparison"]["criteria"]
    assert set(crit) == {"GLMM", "LMM"} and all(np.isfinite(crit[m]["aic"]) and np.isfinite(crit[m]["bic"])
                                                for m in crit)
    fams = {f["family"]: f["size"] for f in stats["multiple_comparisons"]["families"]}
    assert fams == {"pooled contrasts": 3, "conditions": 9, "pairs of conditions": 6}
    lags = {r["lag_s"] for r in stats["lag_table"]}
    assert lags == {0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9}
    assert (folder / "tables" / "items.csv").is_file() and (folder / "tables" / "lag_table.csv").is_file()
    est = stats["observer_estimates"][0]
    assert est["hit_rate_ci_low"] <= est["hit_rate"] <= est["hit_rate_ci_high"]
