"""The diagnosis report in a real browser: a small diagnose run (bundled hidden-maxwell,
two candidates, small draws, one round) writes report.html; headless Chromium renders it
at a desktop and a narrow window width and a script in the page checks that every image
loads (complete, naturalWidth > 0) and that no element reaches past the page width
(elements inside their own horizontal scroll box, the wide tables, excepted). Skipped with
a reason where no Chromium / Chrome is installed (Debian: ``apt-get install chromium``).
"""

import base64
import json
import re
import shutil
import subprocess

import pytest

from calib.discrepancy.loop import diagnose
from calib.discrepancy.report import write_report

BROWSERS = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")

CHECK = """<script>
window.addEventListener('load', () => {
  const imgs = [...document.images];
  const bad = imgs.filter(i => !(i.complete && i.naturalWidth > 0)).map(i => i.alt);
  const W = document.documentElement.clientWidth;
  const over = [];
  for (const el of document.body.querySelectorAll('*')) {
    let p = el.parentElement, boxed = false;
    while (p && p !== document.body) {
      const o = getComputedStyle(p).overflowX;
      if (o === 'auto' || o === 'scroll') { boxed = true; break; }
      p = p.parentElement;
    }
    if (boxed) continue;
    const r = el.getBoundingClientRect();
    if (r.width > 0 && (r.right > W + 1 || r.left < -1)) over.push(el.tagName);
  }
  document.title = 'ISOCAL-CHECK' + JSON.stringify({n: imgs.length, bad: bad, W: W,
      scroll: document.documentElement.scrollWidth, over: over.slice(0, 10)});
});
</script>"""


def _browser():
    for b in BROWSERS:
        path = shutil.which(b)
        if path:
            return path
    return None


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("diag")
    d = diagnose("hidden-maxwell", "linear", candidates=["maxwell", "cubic_damping"],
                 max_iterations=1, seed=0, n_draws=200, n_proposal=600, n_starts=3,
                 sindy=False)
    _, page = write_report(d, out)
    return d, page


def test_report_embeds_every_figure(report):
    d, page = report
    doc = page.read_text()
    assert "Model curves not available" not in doc
    imgs = re.findall(r'<img src="data:image/png;base64,([A-Za-z0-9+/=]+)"', doc)
    n_levels = len(d.settings["levels_rms_n"])
    # residual spectra, one per level, f_n / zeta trend, ranking, error history
    assert len(imgs) == 1 + n_levels + 1 + 1 + 1
    for b in imgs:
        assert base64.b64decode(b)[:8] == b"\x89PNG\r\n\x1a\n"
    assert "http://" not in doc.replace('xmlns="http://www.w3.org/2000/svg"', "")
    assert "https://" not in doc


@pytest.mark.parametrize("width", [1280, 760])
def test_report_renders_in_a_browser(report, tmp_path, width):
    exe = _browser()
    if exe is None:
        pytest.skip("no Chromium/Chrome installed (Debian: apt-get install chromium)")
    _, page = report
    doc = page.read_text().replace("</body>", CHECK + "</body>")
    f = tmp_path / "check.html"
    f.write_text(doc)
    r = subprocess.run([exe, "--headless", "--disable-gpu", "--no-sandbox",
                        f"--window-size={width},900", "--virtual-time-budget=10000",
                        "--dump-dom", f.as_uri()], capture_output=True, text=True,
                       timeout=120)
    m = re.search(r"ISOCAL-CHECK(\{.*?\})</title>", r.stdout)
    assert m, (r.returncode, r.stderr[-2000:])
    res = json.loads(m.group(1).replace("&quot;", '"'))
    assert res["n"] >= 5
    assert res["bad"] == [], res
    assert res["over"] == [], res
    assert res["scroll"] <= res["W"], res
