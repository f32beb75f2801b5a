"""The tutorial notebook (docs/tutorial.ipynb) runs from a fresh kernel, and every
number it prints equals the command line's: `flexmc margins` on the vehicle, `flexmc
run` + `check` + the dataset's worst samples for the study, `flexmc margins FLIGHT
--times` for the ascent; python-control on its broken loop meets flexmc's Padé phase
margin to 1e-9. mypy passes on the notebook's code with the package's stubs."""
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import nbformat
import pyarrow.parquet as pq
import pytest
from nbclient import NotebookClient

import flexmc

BIN = os.environ.get("FLEXMC_BIN", "target/release/flexmc")
ROOT = Path(__file__).resolve().parents[2]
NOTEBOOK = ROOT / "docs" / "tutorial.ipynb"
TAGS = ("MARGINS", "PYCONTROL", "CHECK", "WORST", "RERUN", "ASCENT")


def cli(*args):
    r = subprocess.run([BIN, *map(str, args)], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode in (0, 1), r.stderr  # check exits 1 when a requirement fails
    return r


@pytest.fixture(scope="module")
def printed():
    nb = nbformat.read(NOTEBOOK, as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3",
                   resources={"metadata": {"path": str(ROOT)}}).execute()
    out = {}
    for c in nb.cells:
        for o in c.get("outputs", []):
            assert o.get("output_type") != "error", o
            if o.get("name") == "stdout":
                for line in o["text"].splitlines():
                    tag, _, rest = line.partition(" ")
                    if tag in TAGS:
                        out[tag] = json.loads(rest)
    assert set(out) == set(TAGS), sorted(out)
    return out


def test_vehicle_margins_equal_the_cli(printed, tmp_path):
    cli("margins", "dispersions/vehicles/greensite-maxq.toml", "--out", tmp_path / "m.parquet")
    t = pq.read_table(tmp_path / "m.parquet").to_pandas()
    want = {r.loop: [r.gm_low_db, r.pm_deg, r.pm_freq_hz] for r in t.itertuples()}
    got = printed["MARGINS"]
    assert set(got) == set(want)
    for loop, vals in want.items():
        for a, b in zip(got[loop], vals):
            assert a == b or (math.isnan(a) and math.isnan(b)), (loop, got[loop], vals)


def test_python_control_sees_flexmc_s_phase_margin(printed):
    p = printed["PYCONTROL"]
    assert abs(p["gain_at_crossover"] - 1.0) < 1e-9
    assert abs(p["pm_deg"] - p["flexmc_pm_deg"]) < 1e-9


def test_study_check_worst_and_rerun_equal_the_cli(printed, tmp_path):
    out = tmp_path / "ds"
    r = cli("run", "dispersions/greensite-maxq.toml", "--samples", 200, "--seed", 1, "--out", out)
    assert r.returncode == 0, r.stderr
    cli("check", out, "--json", tmp_path / "c.json")
    verdicts = json.load(open(tmp_path / "c.json"))
    rows = verdicts if isinstance(verdicts, list) else verdicts.get("requirements", verdicts.get("verdicts"))
    want = {v["requirement"] if "requirement" in v else v["name"]: v["status"] for v in rows}
    assert printed["CHECK"] == want
    m = flexmc.open_dataset(out).margins().to_pandas()
    worst = m[m.loop == "pitch"].nsmallest(5, "pm_deg")
    assert printed["WORST"] == [[int(r.sample_id), float(r.pm_deg)] for r in worst.itertuples()]
    assert printed["RERUN"] == printed["WORST"][0]


def test_ascent_margins_equal_the_cli(printed, tmp_path):
    cli("margins", "dispersions/vehicles/heavy-lift-ascent/flight.toml", "--times", "0:5:160",
        "--out", tmp_path / "a.parquet")
    t = pq.read_table(tmp_path / "a.parquet").to_pandas()
    p = t[t.loop == "pitch"]
    assert printed["ASCENT"] == [[float(a), float(b)] for a, b in zip(p.t_s, p.pm_deg)]
    assert len(printed["ASCENT"]) == 33


def test_mypy_passes_on_the_tutorial_code(tmp_path):
    nb = nbformat.read(NOTEBOOK, as_version=4)
    src = "\n\n".join(c.source for c in nb.cells if c.cell_type == "code")
    f = tmp_path / "tutorial.py"
    f.write_text(src + "\n")
    r = subprocess.run([sys.executable, "-m", "mypy", "--ignore-missing-imports", "--no-incremental",
                        "--cache-dir", str(tmp_path / "cache"), str(f)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    # The stubs are in the installed package, and mypy reads them: a wrong call is found.
    bad = tmp_path / "bad.py"
    bad.write_text("import flexmc\nflexmc.Vehicle.load('x').margins(pade='three')\nflexmc.plan('a', 0.9)\n")
    r = subprocess.run([sys.executable, "-m", "mypy", "--ignore-missing-imports", "--no-incremental",
                        "--cache-dir", str(tmp_path / "cache"), str(bad)],
                       capture_output=True, text=True)
    assert r.returncode == 1 and "bad.py:2" in r.stdout and "bad.py:3" in r.stdout, r.stdout
