"""The broken loop from Python: `Vehicle.loops()` is the system `flexmc linearize
--loops` writes, and python-control on it — each loop broken with the others closed
through `control.feedback` — has unit gain at every phase margin's crossover with that
phase margin, and phase −180° at every gain margin's crossover with that gain margin (its magnitude in
dB, on the side its kind names),
as `Vehicle.margins(pade=True)` reports them, on every shipped vehicle."""
import glob
import json
import math
import os
import subprocess

import control
import numpy as np
import pytest

import flexmc

BIN = os.environ.get("FLEXMC_BIN", "target/release/flexmc")
VEHICLES = sorted(glob.glob("dispersions/vehicles/*.toml"))
GM_KINDS = ("gm_low", "gm_high", "gm_any", "gm_low_all", "gm_high_all")


def test_loops_equal_the_cli_export(tmp_path):
    """The same matrices, names and grid as `flexmc linearize --loops`."""
    v = "dispersions/vehicles/heavy-lift-maxq.toml"
    out = str(tmp_path / "l.json")
    r = subprocess.run([BIN, "linearize", v, "--loops", "--out", out], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    j = json.load(open(out))
    L = flexmc.Vehicle.load(v).loops()
    for k in "ABCD":
        assert np.array_equal(getattr(L, k), np.array(j[k], dtype=float).reshape(getattr(L, k).shape)), k
    assert L.loops == j["loops"] and L.delay_model == j["delay_model"]
    assert np.array_equal(L.freq_hz, np.array(j["freq_hz"]))


@pytest.mark.parametrize("vehicle", VEHICLES)
def test_python_control_on_the_broken_loop_gives_the_margins(vehicle):
    v = flexmc.Vehicle.load(vehicle)
    L = v.loops()
    sys = L.to_control()
    assert sys.input_labels == [f"{l}_u" for l in L.loops]
    m = v.margins(pade=True).margins.to_pandas()
    n = len(L.loops)
    checked = 0
    for i, name in enumerate(L.loops):
        k = np.eye(n)
        k[i, i] = 0.0
        t = control.feedback(sys, k)[i, i]  # loop i broken, the other loops closed
        row = m[m["loop"] == name].iloc[0]
        f = row["pm_freq_hz"]
        if np.isfinite(f) and np.isfinite(row["pm_deg"]):
            h = complex(t(2j * math.pi * f))
            assert abs(abs(h) - 1.0) < 1e-9, (name, abs(h))
            pm = math.degrees(math.atan2(h.imag, h.real)) + 180.0
            d = (pm - row["pm_deg"] + 180.0) % 360.0 - 180.0
            assert abs(d) < 1e-9, (name, pm, row["pm_deg"])
            checked += 1
        for kind in GM_KINDS:
            f, gm = row[f"{kind}_freq_hz"], row[f"{kind}_db"]
            if not (np.isfinite(f) and np.isfinite(gm)):
                continue
            h = complex(t(2j * math.pi * f))
            assert abs(h.imag) <= 1e-9 * abs(h) and h.real < 0, (name, kind, h)
            # Margins are magnitudes in dB; the kind says the direction: a gain
            # reduction (|L| > 1 there) or a gain increase (|L| < 1).
            db = 20.0 * math.log10(abs(h))
            assert abs(abs(db) - gm) < 1e-9, (name, kind, db, gm)
            if kind.startswith("gm_low"):
                assert db > 0, (name, kind, db)
            elif kind.startswith("gm_high"):
                assert db < 0, (name, kind, db)
            checked += 1
    assert checked >= 2 * n, checked


def test_pade_argument_is_checked():
    v = flexmc.Vehicle.load("dispersions/vehicles/greensite-maxq.toml")
    with pytest.raises(flexmc.InputError, match="pade"):
        v.margins(pade=-2)
    with pytest.raises(flexmc.InputError, match="Padé"):
        v.loops(pade=False)
    exact = v.margins().margins.column("pm_deg").to_pylist()
    pade = v.margins(pade=True).margins.column("pm_deg").to_pylist()
    assert exact != pade and max(abs(a - b) for a, b in zip(exact, pade)) < 0.5
