"""`flexmc report`: valid (X)HTML with one SVG per expected figure, each with axes,
labels and the expected number of curves (issue: acceptance, summaries and plots)."""
import os
import subprocess
import tempfile
import xml.etree.ElementTree as ET

import pandas as pd

BIN = os.environ.get("FLEXMC_BIN", "target/release/flexmc")
NS = {"h": "http://www.w3.org/1999/xhtml", "s": "http://www.w3.org/2000/svg"}


def run_and_report(study, samples, *extra):
    d = tempfile.mkdtemp()
    out = os.path.join(d, "ds")
    subprocess.run([BIN, "run", study, "--samples", str(samples), "--out", out],
                   check=True, capture_output=True)
    html = os.path.join(d, "report.html")
    r = subprocess.run([BIN, "report", out, "--out", html, *extra], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return out, ET.parse(html).getroot()  # parses: well-formed XHTML


def svgs(root, prefix):
    return [s for s in root.iter("{%s}svg" % NS["s"]) if s.get("id", "").startswith(prefix)]


def classes(svg, cls):
    return [e for e in svg.iter() if cls in (e.get("class") or "").split()]


def assert_framed(svg):
    for c in ("title", "xlabel", "ylabel"):
        t = classes(svg, c)
        assert len(t) == 1 and t[0].text, (svg.get("id"), c)
    assert len(classes(svg, "tick")) >= 3, svg.get("id")
    assert classes(svg, "axes"), svg.get("id")


def test_margins_study_report():
    out, root = run_and_report("dispersions/greensite-maxq.toml", 40)
    assert root.tag == "{%s}html" % NS["h"]
    reqs = 3  # the Greensite study's three requirements
    rows = root.findall(".//h:table[@id='acceptance']/h:tr", NS)
    assert len(rows) == 1 + reqs
    hist = svgs(root, "hist-")
    assert len(hist) == reqs
    for h in hist:
        assert_framed(h)
        assert len(classes(h, "limit")) == 1
        assert len(classes(h, "bar")) >= 3
    nichols = svgs(root, "nichols-")
    assert sorted(s.get("id") for s in nichols) == ["nichols-max-q-pitch", "nichols-max-q-yaw"]
    samples = pd.read_parquet(os.path.join(out, "samples"))
    ok = int((samples["status"] == "ok").sum())
    for n in nichols:
        assert_framed(n)
        curves = classes(n, "curve")
        assert len(curves) == ok, (len(curves), ok)  # every sample re-run, nominal included
        assert len(classes(n, "nominal")) == 1
        assert classes(n, "exclusion")  # PM/GM requirements give a zone
    sens = svgs(root, "sens-")
    assert len(sens) == reqs
    for s in sens:
        assert_framed(s)
        assert 1 <= len(classes(s, "category")) <= 8


def test_time_history_study_report_and_curve_limit():
    out, root = run_and_report("dispersions/greensite-maxq-gust.toml", 12, "--max-curves", "5")
    env = svgs(root, "env-")
    assert len(env) == 7  # the study keeps seven channels at one condition
    for e in env:
        assert_framed(e)
        assert len(classes(e, "band-minmax")) == 1 and len(classes(e, "band-3sigma")) == 1
        assert len(classes(e, "curve")) == 2  # mean and the nominal history
    for n in svgs(root, "nichols-"):
        assert len(classes(n, "curve")) == 5
    assert not svgs(root, "hist-")  # no requirements in this study
