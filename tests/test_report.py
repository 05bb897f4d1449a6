"""`report.html`: `mascot report DIR` and `--report`; the page loaded in headless Chromium."""

import os
import re
import shutil
from pathlib import Path

import pytest
from helpers import run_cli

from mascot._cli._run import shortfalls, status_text
from mascot._metrics import claims
from mascot._scenario._templates import example_text

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
# markup in the scenario's description: the page must show it as text
HOSTILE = '<img src=x onerror="alert(1)">&<script>alert(2)</script>'


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """A 0.5 s run of the `mascot init` template written with `--report`."""
    from mascot._cli import main

    tmp = tmp_path_factory.mktemp("report")
    path = tmp / "scenario.toml"
    path.write_text(example_text("custom"), encoding="utf-8")
    out = tmp / "run"
    argv = ["run", str(path), "--out", str(out), "--quiet", "--t1", "0.5", "--report"]
    argv += ["--format", "png,svg", "--set", f"description={_toml_string(HOSTILE)}"]
    assert main(argv) == 0
    return out


def _toml_string(text):
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def test_the_report_is_written_by_run_report(folder):
    text = (folder / "report.html").read_text(encoding="utf-8")
    assert text.startswith("<!DOCTYPE html>")
    # self-contained: no scripts, no stylesheets or fonts to fetch, every image a data URI
    assert "<script" not in text and "<link" not in text and "@import" not in text
    assert "url(" not in text
    srcs = re.findall(r'<img src="([^"]*)"', text)
    assert srcs and all(s.startswith("data:image/png;base64,") for s in srcs)
    assert len(srcs) == len(list(folder.glob("*.png")))
    # every text from the input escaped
    assert HOSTILE not in text and "<img src=x" not in text
    assert "&lt;img src=x onerror=&quot;alert(1)&quot;&gt;&amp;&lt;script&gt;" in text
    # the sections
    for needle in (
        "The paper's claims, checked",
        "the outputs reach consensus",
        "every closed-loop signal stays bounded",
        "Communication graph",
        "C1: every agent has a neighbour",
        "Assumptions of the paper",
        "all assumptions hold",
        "Theorem 1 (spanning tree)",
        "Solver statistics",
        "accepted_steps",
        "Metrics",
        "final_spread",
        "Resolved scenario",
        "trajectory.nc",
    ):
        assert needle in text, needle
    # a 0.5 s run does not settle: consensus is marked failed, boundedness passed
    assert text.count("&#10008; fail") == 1 and text.count("&#10004; pass") == 1


def test_mascot_report_rewrites_the_same_page(folder, tmp_path, capsys):
    copy = tmp_path / "copy"
    shutil.copytree(folder, copy)
    (copy / "report.html").unlink()
    code, out, err = run_cli(["report", copy], capsys)
    assert code == 0, err
    assert err.strip() == f"report written to {copy / 'report.html'}"
    assert (copy / "report.html").read_text(encoding="utf-8") == (folder / "report.html").read_text(
        encoding="utf-8"
    )
    assert sorted(p.name for p in copy.iterdir()) == sorted(p.name for p in folder.iterdir())


def test_mascot_report_of_a_folder_that_holds_no_results(tmp_path, capsys):
    for target in (tmp_path / "missing", tmp_path):
        code, out, err = run_cli(["report", target], capsys)
        assert code == 2 and err.startswith("mascot: error: ") and err.count("\n") == 1, err
    assert list(tmp_path.iterdir()) == []


def _c2(**kw):
    summary = {
        "name": "net",
        "complete": True,
        "case": "C2",
        "root": 1,
        "gamma_root": 0.5,
        "initial_spread": 2.0,
        "final_spread": 0.001,
        "settling_band": 0.02,
        "settling_time": 3.0,
        "t_final": 5.0,
        "all_finite": True,
        "peak_abs_u_max": 10.0,
        "peak_abs_x_max_per_step": [1.0, 2.0],
        "final_distance_to_gamma_root": [0.0, 0.001, 0.0005],
    }
    summary.update(kw)
    return summary


def test_the_claims_and_the_warnings():
    assert [c.holds for c in claims(_c2())] == [True, True, True]
    assert shortfalls(_c2()) == [] and status_text(_c2()) == "ok"
    far = _c2(final_distance_to_gamma_root=[0.0, 0.3, 0.0005])
    assert [c.name for c in claims(far) if not c.holds] == ["gamma"]
    (line,) = shortfalls(far)
    assert "have not reached the root's gamma = 0.5: max |y_i - gamma| = 0.3" in line
    assert status_text(far) == "ok (gamma not reached)"
    both = _c2(settling_time=None, final_distance_to_gamma_root=[0.0, 0.3, 0.0])
    assert len(shortfalls(both)) == 2
    assert status_text(both) == "ok (not settled, gamma not reached)"
    # a diverged run is reported as such, not warned about
    assert shortfalls(_c2(complete=False, settling_time=None)) == []
    assert status_text(_c2(complete=False)) == "DIVERGED"
    assert not claims(_c2(all_finite=False))[1].holds


@pytest.mark.browser
def test_the_report_in_headless_chromium(folder, tmp_path):
    sync_api = pytest.importorskip("playwright.sync_api")
    if not CHROMIUM.exists():
        pytest.skip(f"no Chromium at {CHROMIUM}")
    page_path = (folder / "report.html").resolve()
    url = page_path.as_uri()
    errors, requests = [], []
    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": 1200, "height": 900})
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.on("request", lambda r: requests.append(r.url))
            page.goto(url, wait_until="load")
            images = page.evaluate(
                "Array.from(document.images).map(i => [i.alt, i.complete, i.naturalWidth])"
            )
            svgs = page.evaluate(
                "Array.from(document.querySelectorAll('svg'))"
                ".map(s => s.getBoundingClientRect().width)"
            )
            title = page.title()
            heading = page.inner_text("h1")
            body = page.inner_text("body")
            shot = tmp_path / "report.png"
            page.screenshot(path=str(shot), full_page=True)
        finally:
            browser.close()
    print(f"report screenshot: {shot}")
    artifacts = os.environ.get("MASCOT_TEST_ARTIFACTS")
    if artifacts:
        Path(artifacts).mkdir(parents=True, exist_ok=True)
        kept = Path(artifacts) / "report.png"
        shutil.copyfile(shot, kept)
        print(f"report screenshot kept: {kept}")
    figures = {p.stem for p in folder.glob("*.png")}
    assert {alt for alt, _, _ in images} == figures
    assert all(done and width > 0 for _, done, width in images), images
    assert all(width > 0 for width in svgs), svgs
    assert errors == []
    assert requests and all(u == url or u.startswith("data:") for u in requests), requests
    assert title == "my_network: mascot report" and heading == "my_network"
    assert HOSTILE in body  # the markup is shown as text
    assert shot.stat().st_size > 10_000


def test_the_report_of_an_ensemble_folder(folder, tmp_path):
    """An ensemble's `metrics.json` (its summary over members) gives the claims over members;
    a figure written as SVG only is embedded as an SVG data URI."""
    import json

    from mascot._report import report_html

    ens = tmp_path / "ens"
    ens.mkdir()
    shutil.copyfile(folder / "scenario.toml", ens / "scenario.toml")
    shutil.copyfile(folder / "spread.svg", ens / "ensemble_spread.svg")
    q = {"q05": 0.1, "q25": 0.2, "q50": 0.3, "q75": 0.4, "q95": 0.5}
    summary = {
        "members": 4,
        "completed": 4,
        "settled": 3,
        "success_rate": 1.0,
        "final_spread": q,
        "settling_time": q,
        "peak_abs_u": q,
        "name": "ens <1>",
        "complete": True,
        "t1": 0.5,
    }
    (ens / "metrics.json").write_text(json.dumps(summary), encoding="utf-8")
    text = report_html(ens)
    assert "<h1>ens &lt;1&gt;</h1>" in text and "ensemble of 4 members" in text
    assert "3 of 4 members settle" in text and "4 of 4 members completed" in text
    assert text.count("&#10008; fail") == 1 and text.count("&#10004; pass") == 1
    assert text.count('<img src="data:image/svg+xml;base64,') == 1


def test_ensemble_settling_band_both_ways():
    """`mascot ensemble --settling-band`: the settling times over the members in an
    absolute band or a percentage of each member's initial spread."""
    from types import SimpleNamespace

    import numpy as np

    from mascot._cli._ensemble import _settling_quantiles
    from mascot._cli._run import settling_band

    ts = np.array([0.0, 1.0, 2.0, 3.0])
    members = [
        SimpleNamespace(complete=True, ts=ts, spread=np.array([1.0, 0.5, 0.04, 0.001])),
        SimpleNamespace(complete=True, ts=ts, spread=np.array([10.0, 5.0, 0.2, 0.2])),
        SimpleNamespace(complete=False, ts=ts[:2], spread=np.array([1.0, 0.5])),
    ]
    result = SimpleNamespace(members=members)
    q, settled = _settling_quantiles(result, settling_band("0.1"))
    assert settled == 1 and q["q50"] == 2.0  # member 2 stays at 0.2 > 0.1
    q, settled = _settling_quantiles(result, settling_band("5%"))
    assert settled == 2 and q["q05"] == pytest.approx(2.0) and q["q95"] == pytest.approx(2.0)
    q, settled = _settling_quantiles(result, settling_band("0.5%"))
    assert settled == 1 and q["q50"] == 3.0
