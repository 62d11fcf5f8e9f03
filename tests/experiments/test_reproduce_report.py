"""``gluedose reproduce --fast`` produces every artefact, and every number it prints is the one
in its metrics.json (the report reads numbers, it never types them)."""

import html
import json
import re

import pytest

from gluedose.cli.__main__ import main
from gluedose.report._html import fmt_value, lookup

FIGURES = ["fig4", "fig7", "fig8", "fig9", "fig10", "fig11", "fig12", "true_plant",
           "plant_scale", "plant_scale_noise", "pump_command"]


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    assert main(["reproduce", "--fast", "--no-cache", "--out", str(out)]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    return out, doc, (out / "report.html").read_text()


def test_every_artefact_is_written(report):
    out, _, page = report
    for name in FIGURES:
        assert (out / f"{name}.png").stat().st_size > 5_000, name
    for n in (4, 7, 8, 9, 10, 11, 12):
        assert f"Fig. {n}" in page


def test_report_is_self_contained(report):
    _, _, page = report
    assert page.count('src="data:image/png;base64,') >= len(FIGURES)
    assert not re.search(r'src="(?!data:)', page)
    assert "http://" not in page
    assert "https://" not in page


def test_every_number_in_the_report_is_read_from_metrics_json(report):
    _, doc, page = report
    spans = re.findall(r'<span class="num" data-key="([^"]+)" data-fmt="([^"]*)">([^<]*)</span>',
                       page)
    assert len(spans) > 50
    for key, fmt, text in spans:
        key, fmt = html.unescape(key), html.unescape(fmt)
        assert html.unescape(text) == fmt_value(lookup(doc, key), fmt), key


def test_findings_state_what_the_paper_s_controller_does(report):
    """docs/paper.md (facts): stable on its model with |u| ~ 1e6, diverges on the true plant, the
    NN estimates almost nothing; with pump limits a relay limit cycle."""
    _, doc, page = report
    f = doc["findings"]
    assert f["paper_verdict"] == "stable"
    assert f["paper_peak_u"] > 1e5
    assert f["true_plant_verdict"] == "diverged"
    assert f["nn1_max_abs_fhat"] < 1e-8
    assert f["nn4_explained_pct"] > 90.0
    assert f["euler_2ms_verdict"] == "diverged"
    assert f["plant_scale_paper_compound_verdict"] in ("limit-cycle", "not-settled", "diverged")
    findings = page.split("<h2>Findings</h2>")[1].split("<h2>")[0]
    assert 'data-key="findings.paper_peak_u"' in findings


def test_findings_summarise_every_section(report):
    """The line, the strongest competitors (where improved wins and loses) and the real pump
    each have their item, every number in it tagged with its metrics.json key."""
    _, doc, page = report
    findings = page.split("<h2>Findings</h2>")[1].split("<h2>")[0]
    for key in ("findings.line.kinds", "findings.competitors.nominal.wins",
                "findings.competitors.nominal.compared", "real_actuator.cases_passed",
                "real_actuator.worst_iae_ratio", "findings.robustness_improved_failures"):
        assert f'data-key="{key}"' in findings, key
    for layer, row in doc["findings"]["line"]["layers"].items():
        assert row["best_kind"] in doc["line"]["kinds"]
        assert f'data-key="findings.line.layers.{layer}.best_mad_pct"' in findings
    nominal = doc["findings"]["competitors"]["nominal"]
    assert nominal["compared"] == nominal["wins"] + nominal["losses"] >= 1
    for name, row in nominal["scenarios"].items():
        assert (row["outcome"] == "loses") == (row["ratio"] > 1.0)
        if row["outcome"] == "loses":
            assert f'data-key="findings.competitors.nominal.scenarios.{name}.best"' in findings


def test_computed_sections_are_marked_and_written_with_their_provenance(report):
    out, doc, page = report
    assert set(doc["provenance"]) == {"competitors", "real_actuator", "robustness", "line"}
    for p in doc["provenance"].values():
        assert p["source"] == "computed"
        assert p["current"]
        assert p["fast"]
    sections = json.loads((out / "sections.json").read_text())["sections"]
    assert set(sections) == set(doc["provenance"])
    assert sections["line"]["doc"]["line"] == doc["line"]
    assert "Where the long sections come from" in page
    assert "STALE" not in page
