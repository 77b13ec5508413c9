"""``report.html`` of ``rig process``: one self-contained file with report.md's tables and plots, checked by
the standard library's HTML parser, and opened in headless Chromium where one is installed.

The diagnosis routes' report.html is checked in tests/test_diagnose_cli.py and
tests/test_diagnose_modal_only.py on the reports those tests write anyway."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from rig.analysis.pipeline import ProcessOptions
from rig.analysis.report import process_session
from rig.analysis.synth import simulated_session
from tests._html import check_self_contained

CAR = Path(__file__).resolve().parents[1] / "configs" / "cars" / "champcar_street.yaml"
CHROMIUM = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable", "headless_shell")


@pytest.fixture(scope="module")
def report(tmp_path_factory: pytest.TempPathFactory) -> Path:
    base = tmp_path_factory.mktemp("html")
    session = simulated_session(base / "heave.mcap", CAR, duration_s=40.0, kind="heave", seed=3)
    out = base / "out"
    summary = process_session(session, out, ProcessOptions())
    assert summary.files is not None and summary.files.report_html == "report.html"
    return out


def test_report_html_holds_the_tables_and_plots_of_report_md(report: Path) -> None:
    parts = check_self_contained(report / "report.html", report / "report.md")
    assert parts.tables >= 2 and len(parts.images) >= 3
    # the same PNG bytes as the files rig process wrote beside it
    pngs = {p.read_bytes() for p in report.glob("*.png")}
    assert set(parts.images) <= pngs


def _chromium() -> str | None:
    return next((path for name in CHROMIUM if (path := shutil.which(name))), None)


def test_report_html_opens_in_headless_chromium_with_the_network_off(report: Path, tmp_path: Path) -> None:
    browser = _chromium()
    if browser is None:
        pytest.skip(f"no headless Chromium on this machine (looked for {', '.join(CHROMIUM)} on PATH)")
    common = [
        browser, "--headless", "--no-sandbox", "--disable-gpu", "--host-resolver-rules=MAP * ~NOTFOUND",
        f"--user-data-dir={tmp_path / 'profile'}",
    ]  # fmt: skip
    url = (report / "report.html").as_uri()
    dump = [*common, "--dump-dom", url]
    dom = subprocess.run(dump, capture_output=True, text=True, timeout=120, check=True)
    md = (report / "report.md").read_text().splitlines()
    assert dom.stdout.count("<table") == sum(line.startswith("| ---") for line in md)
    assert dom.stdout.count('src="data:image/png;base64,') >= 3
    shot = tmp_path / "page.png"
    subprocess.run(
        [*common, f"--screenshot={shot}", "--window-size=1200,3000", url],
        capture_output=True, timeout=120, check=True,
    )  # fmt: skip
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and shot.stat().st_size > 20_000
