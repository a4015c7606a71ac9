"""The report as a browser shows it: a report built from synthetic tables, rendered by headless
Chromium. A small wrapper page in the temporary folder (nothing is added to the report) loads
index.html in an iframe and, once it has loaded, writes what it sees into its own DOM, which
``--dump-dom`` prints: every image must have loaded (``complete`` and a natural width), the
figures of a section must sit above its tables, and a screenshot must not be blank.

Skipped where Chromium is not installed, except under CI (``CI`` set), where that fails:
``.ci/run`` installs it.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from analysis.report import write_report
from tests.analysis.synthetic import Spec, as_stored, make_dataset, provenance
from tests.unavailable import unavailable

pytestmark = pytest.mark.integration  # starts processes or servers, or runs whole commands

PNG = b"\x89PNG\r\n\x1a\n"
WINDOW = (1280, 2000)
PROBE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>probe</title></head><body>
<pre id="result">pending</pre>
<iframe id="page" src="%(src)s" width="%(w)d" height="%(h)d"></iframe>
<script>
document.getElementById('page').addEventListener('load', function () {
  var out = document.getElementById('result');
  try {
    var doc = document.getElementById('page').contentDocument;
    var top = function (el) { return el ? el.getBoundingClientRect().top : null; };
    var sections = Array.prototype.map.call(doc.querySelectorAll('section'), function (s) {
      var figs = s.querySelectorAll('figure'), tabs = s.querySelectorAll('details');
      return {id: s.id, lastFigure: figs.length ? top(figs[figs.length - 1]) : null,
              firstTable: tabs.length ? top(tabs[0]) : null};
    });
    out.textContent = 'RESULT ' + JSON.stringify({
      title: doc.title,
      images: Array.prototype.map.call(doc.images, function (i) {
        return {src: i.getAttribute('src'), complete: i.complete, width: i.naturalWidth,
                shown: i.getBoundingClientRect().width};
      }),
      sections: sections,
      openTables: Array.prototype.map.call(doc.querySelectorAll('details[open] table'), function (t) {
        return t.getBoundingClientRect().height; })
    });
  } catch (e) { out.textContent = 'RESULT ' + JSON.stringify({error: String(e)}); }
});
</script></body></html>
"""


def _chromium() -> str:
    found = shutil.which("chromium") or shutil.which("chromium-browser")
    if found is None:
        message = "chromium not found (apt-get install chromium; .ci/run installs it)"
        unavailable(message)
    return found


def _chrome(tmp: Path, *args: str) -> subprocess.CompletedProcess:
    chromium = _chromium()
    cmd = [
        chromium,
        "--headless",
        "--disable-gpu",
        "--no-sandbox",
        "--disable-dev-shm-usage",
        "--no-first-run",
        "--hide-scrollbars",
        "--mute-audio",
        f"--user-data-dir={tmp / 'chromium-profile'}",
        *args,
    ]
    env = dict(os.environ, HOME=str(tmp))  # its profile and caches stay in the temporary folder
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120, env=env)


def _probe(tmp: Path, index: Path) -> dict:
    """What the browser sees of ``index`` (see PROBE), through a wrapper page next to its folder."""
    wrapper = tmp / "probe.html"
    src = index.relative_to(tmp).as_posix()
    wrapper.write_text(PROBE % {"src": src, "w": WINDOW[0], "h": WINDOW[1]}, encoding="utf-8")
    done = _chrome(
        tmp,
        "--allow-file-access-from-files",
        "--virtual-time-budget=15000",
        "--dump-dom",
        wrapper.as_uri(),
    )
    found = re.search(r"RESULT (\{.*?\})</pre>", done.stdout, re.S)
    assert found, (
        f"no result from chromium (exit {done.returncode}): {done.stdout[-500:]} {done.stderr[-1500:]}"
    )
    result = json.loads(
        found.group(1).replace("&lt;", "<").replace("&gt;", ">").replace("&amp;", "&")
    )
    assert "error" not in result, result
    return result


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    _chromium()  # skip (or fail under CI) before building anything
    spec = Spec(
        suites={"brax": ("hopper",), "minatar": ("breakout", "freeway")},
        baseline_trials=6,
        final_seeds=4,
        sigmas=(0.5, 1.0, 1.5, 2.0),
        nesterov_sigmas=(0.4, 0.8),
        nesterov_mus=(0.1, 0.5),
        bias_alphas=(0.1, 0.7),
        bias_mus=(0.0, 0.6),
    )
    runs, evaluations, trials = make_dataset(spec)
    runs = as_stored(runs)
    tmp = tmp_path_factory.mktemp("browser")
    summary = write_report(
        runs,
        evaluations,
        trials,
        tmp / "report",
        reps=50,
        provenance=provenance(runs, trials, spec),
    )
    assert summary.figures and not [m for m in summary.missing if m.startswith("error")], (
        summary.missing
    )
    return summary, tmp


def test_every_image_of_the_report_loads_and_figures_come_first(report):
    summary, tmp = report
    seen = _probe(tmp, summary.index)
    assert seen["title"] == "Outer-PPO report"
    assert sorted(i["src"] for i in seen["images"]) == sorted(
        f"figures/{p.name}" for p in summary.figures
    )
    broken = [
        i["src"]
        for i in seen["images"]
        if not (i["complete"] and i["width"] > 0 and i["shown"] > 0)
    ]
    assert not broken, broken
    ids = [s["id"] for s in seen["sections"]]
    assert ids[:2] == ["aggregate-performance", "reproducibility-card"]
    for s in seen["sections"]:
        if s["lastFigure"] is not None and s["firstTable"] is not None:
            assert s["lastFigure"] < s["firstTable"], s
    assert (
        len(seen["openTables"]) == 1 and seen["openTables"][0] > 100
    )  # the card's checklist, unfolded


def test_the_probe_notices_a_missing_image(report, tmp_path):
    """The check above can fail: the same page with one figure gone reports exactly that one."""
    summary, _ = report
    copy = tmp_path / "report"
    shutil.copytree(summary.out_dir, copy)
    gone = summary.figures[0].name
    (copy / "figures" / gone).unlink()
    seen = _probe(tmp_path, copy / "index.html")
    broken = [i["src"] for i in seen["images"] if not (i["complete"] and i["width"] > 0)]
    assert broken == [f"figures/{gone}"]


def test_a_screenshot_of_the_report_is_a_full_non_blank_page(report, tmp_path):
    from PIL import Image

    summary, _ = report
    shot = tmp_path / "report.png"
    done = _chrome(
        tmp_path,
        f"--window-size={WINDOW[0]},{WINDOW[1]}",
        f"--screenshot={shot}",
        summary.index.as_uri(),
    )
    assert shot.is_file() and shot.stat().st_size > 10_000, done.stderr[-1500:]
    assert shot.read_bytes().startswith(PNG)
    with Image.open(shot) as im:
        assert im.size == WINDOW
        lo, hi = im.convert("L").getextrema()
        assert hi - lo > 100  # text and figures, not a blank page
