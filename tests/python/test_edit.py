"""Vehicles edited in memory: `Vehicle.with_values` through the definition-path engine
equals the hand-edited file bit for bit, `Vehicle.sweep` equals one CLI run per value,
and bad paths or values raise InputError naming the field."""
import os
import re
import subprocess

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import flexmc

BIN = os.environ.get("FLEXMC_BIN", "target/release/flexmc")
GREENSITE = "dispersions/vehicles/greensite-maxq.toml"
HEAVY = "dispersions/vehicles/heavy-lift-maxq.toml"


def plain(t: pa.Table) -> pa.Table:
    return t.replace_schema_metadata(None)


def edited_copy(tmp_path, kp_pitch):
    """The Greensite file with the pitch loop's kp replaced in its text (the first of
    the two `kp = 1.5` lines is the pitch loop's)."""
    text = open(GREENSITE).read()
    assert text.count("kp = 1.5\n") == 2 and text.index('axis = "pitch"') < text.index("kp = 1.5")
    p = tmp_path / f"kp-{kp_pitch}.toml"
    p.write_text(text.replace("kp = 1.5\n", f"kp = {kp_pitch!r}\n", 1))
    return str(p)


def test_with_values_equals_the_hand_edited_file_bit_for_bit(tmp_path):
    """kp of the pitch loop and a same-shape array (the base CM) set in memory: the
    margins, modes and response tables and the linear model equal those of the file
    edited by hand, value for value."""
    v = flexmc.Vehicle.load(GREENSITE)
    got = v.with_values({"control.loops[pitch].kp": 1.7})
    want = flexmc.Vehicle.load(edited_copy(tmp_path, 1.7))
    a, b = got.margins(), want.margins()
    for name in ("margins", "modes", "response"):
        assert plain(getattr(a, name)).equals(plain(getattr(b, name))), name
    la, lb = got.linearize(), want.linearize()
    for k in "EABCD":
        assert np.array_equal(getattr(la, k), getattr(lb, k)), k
    # The original is unchanged, and the edit changed something.
    pm0 = v.margins().margins.column("pm_deg").to_pylist()
    assert pm0 != a.margins.column("pm_deg").to_pylist()
    assert pm0 == flexmc.Vehicle.load(GREENSITE).margins().margins.column("pm_deg").to_pylist()
    # An array path: the base CM moved, as in the file.
    text = open(GREENSITE).read()
    m = re.search(r"cm_m = \[([^\]]*)\]", text)
    cm = [float(x) for x in m.group(1).split(",")]
    moved = [cm[0] + 0.25, cm[1], cm[2]]
    p = tmp_path / "cm.toml"
    p.write_text(text.replace(m.group(0), "cm_m = [%r, %r, %r]" % tuple(moved), 1))
    la = v.with_values({"base.cm_m": moved}).linearize()
    lb = flexmc.Vehicle.load(str(p)).linearize()
    for k in "EABCD":
        assert np.array_equal(getattr(la, k), getattr(lb, k)), k


def test_a_kp_sweep_in_one_call_equals_one_cli_run_per_value(tmp_path):
    """20 values of the pitch kp in one `sweep` call: each block of the margins table
    (led by the path's column) equals `flexmc margins` on the hand-edited file."""
    values = [float(x) for x in np.linspace(0.8, 2.4, 20)]
    path = "control.loops[pitch].kp"
    s = flexmc.Vehicle.load(GREENSITE).sweep(path, values)
    m = s.margins
    assert m.column_names[0] == path
    assert m.column(path).to_pylist() == [x for x in values for _ in range(2)]  # two loops
    for i, x in enumerate(values):
        out = str(tmp_path / f"m{i}.parquet")
        r = subprocess.run([BIN, "margins", edited_copy(tmp_path, x), "--out", out],
                           capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        want = plain(pq.read_table(out))
        got = plain(m.slice(2 * i, 2).drop_columns([path]))
        assert got.equals(want), (x, got.to_pandas().compare(want.to_pandas()))
    assert s.modes.column_names[0] == path and s.response.column_names[0] == path


def test_bad_paths_and_values_raise_input_error_naming_the_field():
    v = flexmc.Vehicle.load(GREENSITE)
    cases = [
        ({"control.loops[roll].kp": 1.0}, ["with_values.control.loops[roll].kp", "roll"]),
        ({"base.mass_kg": -5.0}, ["base.mass_kg"]),
        ({"base.cm_m": [1.0, 2.0]}, ["with_values.base.cm_m"]),
        ({"base.mass_kg": float("nan")}, ["with_values.base.mass_kg", "finite"]),
        ({"base.mass_kg": "heavy"}, ["with_values.base.mass_kg"]),
    ]
    for values, want in cases:
        with pytest.raises(flexmc.InputError) as e:
            v.with_values(values)
        for w in want:
            assert w in str(e.value), (values, w, str(e.value))
        assert GREENSITE in str(e.value) or "with_values." in str(e.value)
    with pytest.raises(flexmc.InputError, match="not a finite number"):
        v.sweep("control.loops[pitch].kp", [1.0, float("inf")])
    with pytest.raises(flexmc.InputError, match="no values"):
        v.sweep("control.loops[pitch].kp", [])


def test_with_values_needs_no_file_beside_the_vehicle(tmp_path):
    """The heavy-lift vehicle's modes come from its relative `[beam] file`: an edit in
    memory re-uses the loaded definition (modes resolved) and reads no file, while the
    file copied elsewhere fails naming the field that referred to the missing file."""
    v = flexmc.Vehicle.load(HEAVY)
    w = v.with_values({"control.loops[pitch].kd": 0.9})
    assert w.margins().margins.num_rows == v.margins().margins.num_rows
    copy = tmp_path / "heavy.toml"
    copy.write_text(open(HEAVY).read())
    with pytest.raises(flexmc.InputError, match=r"beam\.file.*no such file"):
        flexmc.Vehicle.load(str(copy))
