"""`flexmc report`: valid (X)HTML with one SVG per expected figure, each with axes,
labels and the expected number of curves (issue: acceptance, summaries and plots)."""
import glob
import json
import os
import re
import shutil
import subprocess
import tempfile
import time
import xml.etree.ElementTree as ET

import numpy as np
import pytest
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


def frame(svg):
    """The plot rectangle: the first rect of the axes group."""
    r = next(classes(svg, "axes")[0].iter("{%s}rect" % NS["s"]))
    x, y = float(r.get("x")), float(r.get("y"))
    return x, y, x + float(r.get("width")), y + float(r.get("height"))


def assert_legends_outside(root):
    """Every chart's legend box lies outside its plot rectangle (it never hides data)."""
    n = 0
    for svg in root.iter("{%s}svg" % NS["s"]):
        x0, y0, x1, y1 = frame(svg)
        for box in classes(svg, "legend-box"):
            bx, by = float(box.get("x")), float(box.get("y"))
            bx1, by1 = bx + float(box.get("width")), by + float(box.get("height"))
            assert bx1 <= x0 or bx >= x1 or by1 <= y0 or by >= y1, (svg.get("id"), (bx, by, bx1, by1))
            assert by1 <= float(svg.get("height")), svg.get("id")  # and inside the picture
            n += 1
    assert n > 0


def path_points(d):
    """The absolute points of a path of M (absolute) and l (relative) polylines, as
    the report writes them."""
    pts = []
    for part in re.findall(r"M[^M]*", d):
        head, _, steps = part[1:].partition("l")
        x, y = (float(v) for v in head.split(","))
        pts.append((x, y))
        for s in steps.split():
            dx, dy = (float(v) for v in s.split(","))
            x, y = x + dx, y + dy
            pts.append((x, y))
    return pts


def y_of_pixel(svg):
    """Data y of a pixel row, from the y-axis tick labels (their text and position)."""
    ticks = [t for t in classes(svg, "tick") if t.get("text-anchor") == "end"]
    py = np.array([float(t.get("y")) - 4.0 for t in ticks])
    val = np.array([float(t.text) for t in ticks])
    a, b = np.polyfit(py, val, 1)
    return lambda p: a * p + b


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
    # Failing samples in the failure style: every re-run sample that violates a
    # requirement (from the margins table in pandas, each sample's worst value against
    # the study's limits) is red, or one of the labelled worst samples.
    m = pd.read_parquet(os.path.join(out, "margins"))
    per = m[m["sample_id"] > 0].groupby("sample_id").agg(
        pm=("pm_deg", "min"), gm=("gm_low_db", "min"), cl=("cl_max_real_1_s", "max"))
    bad = set(per.index[(per.pm < 20.0) | (per.gm < 3.0) | (per.cl > 1e-6)])
    assert bad, "the 40-sample Greensite run has closed-loop-unstable samples"
    for n in nichols:
        worst = {int(c.get("class").split("sample-")[1]) for c in classes(n, "worst")}
        assert len(worst) == len(classes(n, "worst")) >= 2  # one colour and label per id
        strokes = {c.get("style").split(";")[0] for c in classes(n, "worst")}
        assert len(strokes) == len(worst)
        legend = [t.text for t in n.iter("{%s}text" % NS["s"]) if t.text and t.text.startswith("sample ")]
        assert {int(t.split()[1].rstrip(":")) for t in legend} == worst
        assert len(classes(n, "failing")) == len(bad - worst)
    # Statuses: a requirement with no violation at N = 40 < 852 is not demonstrated.
    result = {r[0].text: r[-1].text for r in rows[1:]}
    assert result["closed loop stable"] == "FAIL"
    for name, res in result.items():
        if name != "closed loop stable":
            assert res in ("NOT DEMONSTRATED", "FAIL"), (name, res)
    assert "NOT DEMONSTRATED" in result.values()
    assert_legends_outside(root)
    # The summary at the top: per requirement its status, the worst sample and where
    # (pandas' own argmin/argmax over the margins rows), the nominal value, and links
    # that resolve to figures of the page; a contents list of every section.
    summ = root.findall(".//h:table[@id='summary-table']/h:tr", NS)[1:]
    assert len(summ) == reqs
    ids = {e.get("id") for e in root.iter() if e.get("id")}
    rules = {"rigid phase margin": ("pm_deg", min), "aero gain margin": ("gm_low_db", min),
             "closed loop stable": ("cl_max_real_1_s", max)}
    for tr in summ:
        cells = tr.findall("h:td", NS)
        name = cells[0].text
        col, pick = rules[name]
        disp = m[m["sample_id"] > 0].dropna(subset=[col])
        row = disp.loc[disp[col].idxmin() if pick is min else disp[col].idxmax()]
        worst = cells[2].text
        assert f"(sample {int(row.sample_id)}, max-q, {row['loop']} loop)" in worst, (worst, row)
        nominal = m[m["sample_id"] == 0][col]
        assert abs(float(cells[3].text) - pick(nominal)) <= 1e-3 * max(1.0, abs(pick(nominal))), name
        assert cells[1].text.split(":")[0] == result[name]
        links = [a.get("href")[1:] for a in cells[4].findall("h:a", NS)]
        assert links and all(l in ids for l in links), links
    # The worst-sample table: one column per worst sample of the summary, every
    # dispersed parameter's recorded value (pandas) and its draw in σ units; for the
    # additive normal CM offset (3σ = 0.05 m) that is (x - x_nominal) / (0.05 / 3).
    wt = root.findall(".//h:table[@id='worst-samples']/h:tr", NS)
    heads = [th.text for th in wt[0].findall("h:th", NS)[3:]]
    worst_ids = [int(h.split()[1]) for h in heads]
    summary_ids = {int(tr.findall("h:td", NS)[2].text.split("(sample ")[1].split(",")[0]) for tr in summ}
    assert set(worst_ids) == summary_ids
    allsamples = pd.read_parquet(os.path.join(out, "samples")).set_index("sample_id")
    for tr in wt[1:]:
        cells = tr.findall("h:td", NS)
        col = cells[1].find("h:code", NS).text
        assert cells[0].text and cells[0].text != col  # words, not the path
        assert float(cells[2].text) == pytest.approx(allsamples.loc[0, col], rel=1e-3)
        for sid, cell in zip(worst_ids, cells[3:]):
            value, sigma = cell.text.split(" (")
            x = allsamples.loc[sid, col]
            assert float(value) == pytest.approx(x, rel=1e-3, abs=1e-9), (col, sid)
            if col == "base.cm_m[0]":
                z = (x - allsamples.loc[0, col]) / (0.05 / 3)
                assert abs(float(sigma.rstrip("σ)")) - z) <= 0.006, (sid, z, sigma)
    disp = root.findall(".//h:table[@id='dispersions']/h:tr", NS)
    assert len(disp) == 1 + 13  # the Greensite study's thirteen dispersions
    toc = [a.get("href")[1:] for a in root.findall(".//h:nav[@id='contents']//h:a", NS)]
    h2 = [h.get("id") for h in root.iter("{%s}h2" % NS["h"])]
    assert toc == h2 and "summary" in toc
    sens = svgs(root, "sens-")
    assert len(sens) == reqs
    samples = pd.read_parquet(os.path.join(out, "samples")).set_index("sample_id")
    helps, hurts = "fill:rgb(68,170,136)", "fill:rgb(210,90,40)"
    signed = 0
    for s in sens:
        assert_framed(s)
        assert 1 <= len(classes(s, "category")) <= 8
        assert len(classes(s, "interval")) == len(classes(s, "category"))  # one whisker per bar
        # A bar with a significant rho: green when raising the parameter moves the
        # metric away from the limit, red when towards it (rho's sign from pandas).
        name = s.get("id")[len("sens-"):]
        rule = {"rigid-phase-margin": ("pm", True), "aero-gain-margin": ("gm", True),
                "closed-loop-stable": ("cl", False)}[name]
        for bar, lab in zip(classes(s, "bar"), classes(s, "category")):
            if "ρ" not in lab.text:
                assert bar.get("style") not in (helps, hurts), lab.text
                continue
            param = lab.text.rsplit(" ", 3)[0]
            worst = per[rule[0]]
            rho = samples.loc[worst.index, param].rank().corr(worst.rank())
            assert np.sign(rho) == np.sign(float(lab.text.split("ρ")[1].split()[0])), lab.text
            assert bar.get("style") == (helps if (rho > 0) == rule[1] else hurts), (lab.text, rho)
            signed += 1
    assert signed >= 2
    # The stability requirement fails in some of the 40 samples: its failure drivers
    # with the significance threshold drawn.
    drivers = svgs(root, "drivers-")
    assert [d.get("id") for d in drivers] == ["drivers-closed-loop-stable"]
    for d in drivers:
        assert_framed(d)
        assert len(classes(d, "threshold")) == 1
        assert 1 <= len(classes(d, "category")) <= 8


def test_time_history_study_report_and_curve_limit():
    out, root = run_and_report("dispersions/greensite-maxq-gust.toml", 12, "--max-curves", "5")
    env = svgs(root, "env-")
    assert len(env) == 7  # the study keeps seven channels at one condition
    for e in env:
        assert_framed(e)
        # 12 samples cannot resolve the 0.135 % percentile: only min-max, named so
        # with the envelope's own count.
        assert len(classes(e, "band-minmax")) == 1 and not classes(e, "band-3sigma")
        texts = [t.text or "" for t in e.iter("{%s}text" % NS["s"])]
        n = int(pd.read_parquet(os.path.join(out, "envelopes"))["count"].max())
        assert any(t.startswith(f"min – max (N = {n}; 0.135–99.865 % needs N ≥ 741)") for t in texts)
        assert len(classes(e, "curve")) == 2  # mean and the nominal history
    for n in svgs(root, "nichols-"):
        assert len(classes(n, "curve")) == 5
    assert not svgs(root, "hist-")  # no requirements in this study


def test_flight_study_report_margins_against_time():
    """The whole-ascent study's report charts every loop's margins against
    flight time — two bands, the nominal, the worst samples and each requirement's
    limit — with band outlines made from the margins_envelopes table as pandas reads
    it, and shows the Nichols charts at the worst slice (smallest 0.135 % disk margin)."""
    n = 4
    out, root = run_and_report("dispersions/heavy-lift-ascent.toml", n)
    env = pd.read_parquet(os.path.join(out, "margins_envelopes"))
    margins = pd.read_parquet(os.path.join(out, "margins"))
    loops = sorted(margins["loop"].unique())
    req_metrics = ["pm_deg", "gm_low_db", "gm_high_all_db", "cl_max_real_1_s"]
    metrics = req_metrics + ["disk_alpha"]
    charts = {s.get("id"): s for s in svgs(root, "time-")}
    slug = lambda s: "".join(c if c.isalnum() else "-" for c in s)
    expected = {f"time-heavy-lift-ascent-{l}-{slug(m)}" for l in loops for m in metrics}
    # A metric with one value in every sample at every time (pandas says which) is
    # one line of text, not a chart.
    const = {f"time-heavy-lift-ascent-{l}-{slug(m)}" for l in loops for m in metrics
             if margins[margins["loop"] == l][m].dropna().nunique() == 1}
    lines = {p.get("id"): p.text for p in root.iter("{%s}p" % NS["h"]) if p.get("class") == "constant"}
    assert set(charts) == expected - const, sorted(set(charts) ^ (expected - const))
    # In the order of the requirements (then the default metrics), then by loop.
    order = [f"time-heavy-lift-ascent-{l}-{slug(m)}" for m in metrics for l in loops]
    assert [c.get("id") for c in svgs(root, "time-")] == [o for o in order if o in charts]
    assert const <= set(lines), (const, lines)
    for l in loops:
        for m in metrics:
            key = f"time-heavy-lift-ascent-{l}-{slug(m)}"
            if key in const:
                v = margins[margins["loop"] == l][m].dropna().unique()[0]
                assert f"{v:g} in every sample at every analysed time" in lines[key].replace(f"{v}", f"{v:g}")
                continue
            svg = charts[key]
            assert_framed(svg)
            e = env[(env["loop"] == l) & (env["metric"] == m)].sort_values("t_s")
            assert len(e) == 161 and e["count"].max() <= n
            for band, lo, hi in [("band-minmax", "min", "max")]:
                b = classes(svg, band)
                assert len(b) == 1
                finite = (np.isfinite(e[lo]) & np.isfinite(e[hi])).sum()
                assert len(b[0].get("points").split()) == 2 * finite, (l, m, band)
            assert not classes(svg, "band-3sigma")  # N = 4 resolves no 0.135 % band
            assert len(classes(svg, "nominal")) == 1
            assert len(classes(svg, "worst")) == min(3, n)
            # Each worst sample in its own colour; the worst point marked.
            assert len({c.get("style") for c in classes(svg, "worst")}) == min(3, n)
            assert len(classes(svg, "worst-point")) == 1
            assert len(classes(svg, "limit")) == (1 if m in req_metrics else 0)
    d = env[env["metric"] == "disk_alpha"]
    worst_t = d.loc[d["p0_135"].idxmin(), "t_s"]
    # Nichols charts at the worst disk-margin slice and at each requirement's worst
    # flight time (pandas' first argmin/argmax within its t_range_s; none for a
    # metric constant over the samples), each caption saying why.
    times = {worst_t}
    disp = margins[margins["sample_id"] > 0]
    for m, lo, hi, pick in [("pm_deg", 0, 160, "min"), ("gm_low_db", 40, 120, "min"),
                            ("gm_high_all_db", 0, 160, "min"), ("cl_max_real_1_s", 0, 160, "max")]:
        rows = disp[(disp["t_s"] >= lo) & (disp["t_s"] <= hi)].dropna(subset=[m])
        if rows[m].nunique() > 1:
            times.add(rows.loc[getattr(rows[m], "idx" + pick)(), "t_s"])
    nichols = sorted(s.get("id") for s in svgs(root, "nichols-"))
    want = sorted(f"nichols-heavy-lift-ascent{slug(f' at t = {t:g} s')}-{l}" for t in times for l in loops)
    assert nichols == want, (nichols, want)
    # The keep-out zone from the requirements whatever the metric is called:
    # gm_high_all_db >= 6 below 0 dB; gm_low_db >= 3 above, within its 40-120 s only
    # (else a sliver at 0 dB), read back in dB from the chart's own tick labels.
    for n in svgs(root, "nichols-"):
        t = float(n.get("id").split("-at-t---")[1].split("-s-")[0])
        top_db = 3.0 if 40 <= t <= 120 else 0.25
        y = y_of_pixel(n)
        for z in classes(n, "exclusion"):
            top, h = float(z.get("y")), float(z.get("height"))
            assert abs(y(top) - top_db) < 0.05 and abs(y(top + h) + 6.0) < 0.05, (t, y(top), y(top + h))
        assert classes(n, "exclusion")
    assert_legends_outside(root)


def test_subset_study_report_shows_the_levels_and_level_zero():
    """A subset dataset's page: the acceptance row judged on the estimate, a levels
    table with one row per level, the chart of each level's values with a threshold
    per conditioned level and the limit, and the histogram of level 0 only."""
    out, root = run_and_report("dispersions/greensite-maxq-subset.toml", 200)
    rows = root.findall(".//h:table[@id='acceptance']/h:tr", NS)
    assert len(rows) == 2  # only the subset requirement is judged
    levels = root.findall(".//h:table[@id='levels']/h:tr", NS)
    samples = pd.read_parquet(os.path.join(out, "samples"))
    n_levels = int(samples.level.max()) + 1
    assert len(levels) == 1 + n_levels >= 3
    (chart,) = svgs(root, "levels-")
    assert_framed(chart)
    assert len(classes(chart, "threshold")) == n_levels - 1
    assert len(classes(chart, "limit")) == 1
    assert 0 < len(classes(chart, "point")) <= 200 * n_levels
    (hist,) = svgs(root, "hist-")
    text = ET.tostring(root, encoding="unicode")
    assert "Level 0 of the subset simulation (its 200 independent samples" in text
    assert not svgs(root, "drivers-")  # chain states are no sample for KS drivers


def test_wind_study_envelope_draws_the_q_alpha_limit():
    """The wind-shear study requires max |q·α| <= 3500 Pa·rad: its envelope chart draws
    the limit at +3500 and -3500 (read back from the chart's tick labels), named in the
    legend, and every legend stays outside the plot."""
    out, root = run_and_report("dispersions/heavy-lift-maxq-wind.toml", 2)
    (chart,) = [s for s in svgs(root, "env-") if s.get("id").endswith("q-alpha-pa-rad")]
    y = y_of_pixel(chart)
    lines = classes(chart, "limit")
    assert len(lines) == 2
    levels = sorted(y(path_points(l.get("d"))[1][1]) for l in lines)
    assert abs(levels[0] + 3500) < 5 and abs(levels[1] - 3500) < 5, levels
    legend = [t.text for t in chart.iter("{%s}text" % NS["s"])]
    assert "requirement limit" in legend
    assert_legends_outside(root)


def test_a_2000_sample_report_stays_under_2_mb():
    """Curves are thinned to within half a pixel of the full responses and written as
    relative steps: the 2,000-sample Greensite page (200 curves per Nichols chart)
    stays under 2 MB, every Nichols curve decodes to points inside the picture, and
    no two labels overlap."""
    d = tempfile.mkdtemp()
    out, html = os.path.join(d, "ds"), os.path.join(d, "r.html")
    subprocess.run([BIN, "run", "dispersions/greensite-maxq.toml", "--samples", "2000", "--out", out],
                   check=True, capture_output=True)
    r = subprocess.run([BIN, "report", out, "--out", html], check=True, capture_output=True, text=True)
    size = os.path.getsize(html)
    assert size < 2_000_000, size
    said = r.stdout + r.stderr
    drawn = int(said.split(" samples in the Nichols charts")[0].rsplit(", ", 1)[1])
    assert 150 <= drawn <= 200, said
    root = ET.parse(html).getroot()
    for n in svgs(root, "nichols-"):
        assert len(classes(n, "curve")) == drawn
        w, h = float(n.get("width")), float(n.get("height"))
        for c in classes(n, "curve"):
            pts = path_points(c.get("d"))
            assert len(pts) >= 2
            assert all(-w <= x <= 2 * w and -h <= y <= 2 * h for x, y in pts), c.get("class")
    probed, overlaps = label_overlaps(html)
    assert probed > 0 and not overlaps, overlaps


def chromium(*args, timeout=180):
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    assert exe, "headless Chromium is needed (.ci/run installs the distribution's chromium)"
    return subprocess.run([exe, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                           "--enable-logging=stderr", "--v=0", *args],
                          capture_output=True, text=True, timeout=timeout)


# Run in a copy of the page: every pair of non-empty SVG texts whose rendered boxes
# (getBoundingClientRect, so rotated labels too) overlap by more than a pixel.
OVERLAP_PROBE = """
(function () {
  var out = [];
  document.querySelectorAll('svg').forEach(function (svg) {
    var t = Array.prototype.filter.call(svg.querySelectorAll('text'), function (e) {
      return e.textContent.trim(); }).map(function (e) {
      return {s: e.textContent.trim(), b: e.getBoundingClientRect()}; });
    for (var i = 0; i < t.length; i++) for (var j = i + 1; j < t.length; j++) {
      var a = t[i].b, b = t[j].b, m = 1.0;
      if (a.left + m < b.right && b.left + m < a.right && a.top + m < b.bottom && b.top + m < a.bottom)
        out.push(svg.id + ': ' + t[i].s + ' / ' + t[j].s);
    }
  });
  var pre = document.createElement('pre');
  pre.id = 'label-overlaps';
  pre.textContent = JSON.stringify({probed: document.querySelectorAll('svg').length, overlaps: out});
  document.body.appendChild(pre);
})();
"""


def label_overlaps(html):
    """The overlapping label pairs of a page as Chromium lays it out (and how many SVGs
    were probed)."""
    probe = html[:-5] + "-probe.html"
    page = open(html).read().replace(
        "</body>", "<script>//<![CDATA[\n" + OVERLAP_PROBE + "\n//]]></script></body>")
    open(probe, "w").write(page)
    dom = chromium("--window-size=1400,3000", "--dump-dom", "file://" + probe)
    assert dom.returncode == 0, dom.stderr[-2000:]
    start = dom.stdout.index('<pre id="label-overlaps">') + len('<pre id="label-overlaps">')
    text = dom.stdout[start:dom.stdout.index("</pre>", start)]
    for k, v in (("&quot;", '"'), ("&lt;", "<"), ("&gt;", ">"), ("&amp;", "&")):
        text = text.replace(k, v)
    r = json.loads(text)
    return r["probed"], r["overlaps"]


def test_the_overlap_probe_finds_overlapping_labels():
    """The probe the report tests use, on a page with two labels drawn over each other
    and one apart: it finds exactly the one pair."""
    d = tempfile.mkdtemp()
    html = os.path.join(d, "syn.html")
    open(html, "w").write(
        '<!DOCTYPE html><html><body><svg id="x" width="200" height="100">'
        '<text x="10" y="20">hello world</text><text x="20" y="22">overlap</text>'
        '<text x="10" y="80">apart</text></svg></body></html>')
    assert label_overlaps(html) == (1, ["x: hello world / overlap"])


def test_every_shipped_study_report_renders_in_headless_chromium():
    """Each shipped study's report (a few samples each) opened in headless Chromium:
    the parsed page holds every SVG of the file and no XML parser error, the console
    logs no error, no two labels of a chart overlap as Chromium lays them out, and a
    screenshot is kept in target/report-screenshots/ (CI artefacts)."""
    shots = os.path.abspath("target/report-screenshots")
    os.makedirs(shots, exist_ok=True)
    studies = sorted(glob.glob("dispersions/*.toml"))
    assert len(studies) >= 9
    for study in studies:
        name = os.path.basename(study)[:-5]
        n = 10 if 'scheme = "subset"' in open(study).read() else 6
        out, root = run_and_report(study, n)
        html = os.path.join(os.path.dirname(out), "report.html")
        url = "file://" + html
        t0 = time.time()
        dom = chromium("--dump-dom", url)
        assert dom.returncode == 0, (name, dom.stderr[-2000:])
        assert "parsererror" not in dom.stdout, name
        assert dom.stdout.count("<svg") == len(list(root.iter("{%s}svg" % NS["s"]))) > 0, name
        console = [l for l in dom.stderr.splitlines() if "CONSOLE" in l]
        assert not console, (name, console)
        probed, overlaps = label_overlaps(html)
        assert probed == dom.stdout.count("<svg") and not overlaps, (name, overlaps)
        png = os.path.join(shots, f"{name}.png")
        shot = chromium(f"--screenshot={png}", "--window-size=1400,3000", url)
        assert shot.returncode == 0 and os.path.getsize(png) > 20_000, (name, shot.stderr[-2000:])
        print(f"{name}: {os.path.getsize(html)} bytes, rendered in {time.time() - t0:.1f} s")


def test_worst_case_section_shows_the_search_it_is_given():
    """`flexmc worst-case --json` on the Greensite study, then `report --worst-case`:
    the record holds what the command printed (worst value, β), the section states it
    (worst value, β, Φ(−β)), charts the worst point's coordinates with the legend
    outside the plot, tables every dispersed parameter with its recorded ξ, and the
    summary links the requirement to it. A record of another study text, or a
    malformed one, is refused naming the file, and no page is written."""
    study = "dispersions/greensite-maxq.toml"
    d = tempfile.mkdtemp()
    out = os.path.join(d, "ds")
    subprocess.run([BIN, "run", study, "--samples", "40", "--out", out],
                   check=True, capture_output=True)
    rec = os.path.join(d, "wc.json")
    r = subprocess.run([BIN, "worst-case", study, "--requirement", "rigid phase margin",
                        "--starts", "1", "--evaluations", "150", "--json", rec],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    w = json.load(open(rec))
    assert w["format"] == "flexmc worst-case 1" and w["requirement"] == "rigid phase margin"
    printed = {l.split()[0]: l for l in r.stdout.splitlines() if l}
    assert f"worst value {w['worst_value']}" in printed["nominal"]
    assert w["verified_value"] == w["worst_value"]
    html = os.path.join(d, "report.html")
    r = subprocess.run([BIN, "report", out, "--out", html, "--worst-case", rec],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    root = ET.parse(html).getroot()
    text = ET.tostring(root, encoding="unicode", method="text")
    assert "Worst case and design point" in text
    assert w["design"] is not None  # PM >= 20 deg fails within 8 sigma of the nominal
    assert f"β = {w['design']['beta']:.4f}" in text
    assert f"Φ(−β) = {w['design']['pf']:.3e}" in text
    (chart,) = svgs(root, "worstcase-rigid-phase-margin")
    assert_framed(chart)
    assert_legends_outside(root)
    assert len(classes(chart, "bar")) == 2 * min(12, len(w["coordinates"]))
    rows = root.findall(".//h:table[@id='worstcase-rigid-phase-margin-table']/h:tr", NS)
    assert len(rows) == 1 + len(w["coordinates"])
    recorded = {c["name"]: c["sigma"] for c in w["coordinates"]}
    for row in rows[1:]:
        cells = row.findall("h:td", NS)
        name = cells[1].find("h:code", NS).text
        assert float(cells[2].text) == pytest.approx(recorded.pop(name), abs=5e-4)
    assert not recorded
    links = [a.get("href") for a in root.findall(".//h:table[@id='summary-table']//h:a", NS)]
    assert "#worstcase-rigid-phase-margin" in links
    probed, overlaps = label_overlaps(html)
    assert probed > 0 and not overlaps, overlaps

    other = dict(w, study_hash="0" * 16)
    bad = os.path.join(d, "other.json")
    json.dump(other, open(bad, "w"))
    fresh = os.path.join(d, "refused.html")
    r = subprocess.run([BIN, "report", out, "--out", fresh, "--worst-case", bad],
                       capture_output=True, text=True)
    assert r.returncode != 0 and bad in r.stderr and "study hashes differ" in r.stderr, r.stderr
    assert not os.path.exists(fresh)
    broken = dict(w)
    del broken["radius"]
    json.dump(broken, open(bad, "w"))
    r = subprocess.run([BIN, "report", out, "--out", fresh, "--worst-case", bad],
                       capture_output=True, text=True)
    assert r.returncode != 0 and bad in r.stderr and "radius" in r.stderr, r.stderr
    assert not os.path.exists(fresh)


def test_samples_failing_on_a_missing_value_are_drawn_as_failing():
    """A requirement on a mode's phase margin that no sample has (the yaw bending mode
    is not coupled into the pitch loop, so its pm_deg is null in the modes table) with
    `missing = "fail"` fails every sample: check counts them all as missing, and the
    Nichols charts draw every dispersed sample in the failure style (or as a labelled
    worst sample); without that requirement only the value violations are red."""
    d = tempfile.mkdtemp()
    text = open("dispersions/greensite-maxq.toml").read()
    base = os.path.abspath("dispersions")
    text = text.replace('"vehicles/', '"%s/vehicles/' % base)
    assert base in text
    study = os.path.join(d, "study.toml")
    open(study, "w").write(text + """
[[requirements]]
name = "yaw bending in pitch"
metric = "pm_deg"
loop = "pitch"
mode = "bend1_yaw"
comparator = ">="
limit = 30.0
probability = 0.9973
confidence = 0.9
missing = "fail"
""")
    out = os.path.join(d, "ds")
    subprocess.run([BIN, "run", study, "--samples", "20", "--out", out], check=True, capture_output=True)
    modes = pd.read_parquet(os.path.join(out, "modes"))
    sel = modes[(modes["loop"] == "pitch") & (modes["mode"] == "bend1_yaw") & (modes["sample_id"] > 0)]
    assert len(sel) == 20 and sel["pm_deg"].isna().all()
    subprocess.run([BIN, "check", out, "--json", os.path.join(d, "c.json")],
                         capture_output=True, text=True)
    v = {r["name"]: r for r in json.load(open(os.path.join(d, "c.json")))}
    assert v["yaw bending in pitch"]["failures"] == 20 and v["yaw bending in pitch"]["missing"] == 20
    html = os.path.join(d, "report.html")
    subprocess.run([BIN, "report", out, "--out", html], check=True, capture_output=True)
    root = ET.parse(html).getroot()
    for n in svgs(root, "nichols-"):
        assert not [c for c in classes(n, "curve") if "failing" not in c.get("class")
                    and "worst" not in c.get("class") and "nominal" not in c.get("class")]
        assert classes(n, "failing")
