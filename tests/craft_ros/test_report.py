"""The report page names every artefact once, links only files that exist, and refuses to be
written with one missing."""

from __future__ import annotations

import pytest

from craft_ros.report import (
    Artefact,
    Report,
    ReportError,
    StepReport,
    linked_paths,
    missing_artefacts,
    render,
    write_report,
)


def _report() -> Report:
    steps = (
        StepReport("cost", "Cost", "cost: full 20 s, SRP 8 s -> cost.png", "| a | b |\n|---|---|",
                   ("craft bench collect --mode both",),
                   (Artefact("cost.png", "cost", figure=True), Artefact("data/summary.json", "s")),
                   12.5),
        StepReport("export", "Export", "export: 3 episodes -> lerobot/", "",
                   ("craft export lerobot data --out ds",),
                   (Artefact("lerobot/meta/info.json", "features"),
                    Artefact("cost.png", "named twice, listed once", figure=True)), 200.0),
    )
    return Report("demo", "intro", steps, Artefact("summary.png", "main", figure=True), 212.5)


def _make(root, report):
    for a in report.artefacts():
        (root / a.path).parent.mkdir(parents=True, exist_ok=True)
        (root / a.path).write_bytes(b"x")


def test_every_artefact_is_listed_and_every_link_exists(tmp_path):
    report = _report()
    _make(tmp_path, report)
    page = write_report(report, tmp_path).read_text()
    links = linked_paths(page)
    for a in report.artefacts():
        assert f"| [{a.path}]({a.path}) | {a.what} |" in page
        assert a.path in links
    assert [a.path for a in report.artefacts()] == [
        "summary.png", "cost.png", "data/summary.json", "lerobot/meta/info.json"]
    assert all((tmp_path / p).exists() for p in links)
    assert page.count("![cost](cost.png)") == 1
    assert "![main](summary.png)" in page
    assert "[demo] 1/2 cost: full 20 s, SRP 8 s -> cost.png" in page
    assert "| **total** | **3.5 min** |" in page
    assert "```sh\ncraft export lerobot data --out ds\n```" in page


def test_a_missing_artefact_writes_nothing(tmp_path):
    report = _report()
    _make(tmp_path, report)
    (tmp_path / "lerobot" / "meta" / "info.json").unlink()
    assert missing_artefacts(report, tmp_path) == ["lerobot/meta/info.json"]
    with pytest.raises(ReportError, match=r"missing artefacts: lerobot/meta/info\.json$"):
        write_report(report, tmp_path)
    assert not (tmp_path / "report.md").exists()


def test_artefacts_stay_inside_the_report(tmp_path):
    for bad in ("/etc/passwd", "../up.png", ""):
        with pytest.raises(ReportError, match="must be relative"):
            Artefact(bad, "x")


def test_a_step_record_round_trips():
    for step in _report().steps:
        assert StepReport.from_dict(step.to_dict()) == step


def test_links_outside_the_page_are_not_artefacts():
    page = render(_report()) + "\nsee [the site](https://example.org) and [below](#cost)\n"
    assert "https://example.org" not in linked_paths(page)
    assert "#cost" not in linked_paths(page)
