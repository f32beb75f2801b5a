"""Flights from Python: `Flight.margins(times=...)` is `flexmc margins FLIGHT --times`
by value (a t_s column, one block per time, in order), `Flight.vehicle(t)` is
`Vehicle.load(path, t=t)`, and `Flight.loops(t)` is that vehicle's broken loop."""
import os
import subprocess

import numpy as np
import pyarrow.parquet as pq
import pytest

import flexmc

BIN = os.environ.get("FLEXMC_BIN", "target/release/flexmc")
FLIGHT = "dispersions/vehicles/heavy-lift-ascent/flight.toml"


def plain(t):
    return t.replace_schema_metadata(None)


def test_flight_margins_equal_the_cli_times(tmp_path):
    times = "0:8:160"
    p = {k: str(tmp_path / f"{k}.parquet") for k in ("margins", "modes", "response")}
    r = subprocess.run([BIN, "margins", FLIGHT, "--times", times, "--brief",
                        "--out", p["margins"], "--modes", p["modes"], "--response", p["response"]],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    f = flexmc.Flight.load(FLIGHT)
    m = f.margins(times)
    for name in ("margins", "modes", "response"):
        got, want = plain(getattr(m, name)), plain(pq.read_table(p[name]))
        assert got.column_names[0] == "t_s"
        assert got.equals(want), name
    assert sorted(set(m.margins.column("t_s").to_pylist())) == [float(t) for t in range(0, 161, 8)]
    # A list of times is the same as the string; one time is the vehicle at t.
    assert plain(f.margins([0.0, 8.0]).margins).equals(plain(m.margins.slice(0, 2 * 3)))
    v = f.vehicle(72.0)
    w = flexmc.Vehicle.load(FLIGHT, t=72.0)
    assert plain(v.margins().margins).equals(plain(w.margins().margins))
    L = f.loops(72.0)
    assert np.array_equal(L.A, w.loops().A)


def test_flight_errors_are_input_errors():
    with pytest.raises(flexmc.InputError, match="not a flight definition"):
        flexmc.Flight.load("dispersions/vehicles/greensite-maxq.toml")
    f = flexmc.Flight.load(FLIGHT)
    with pytest.raises(flexmc.InputError, match="times"):
        f.margins("0:x:10")
    with pytest.raises(flexmc.InputError, match="no flight time"):
        f.margins([])
    with pytest.raises(flexmc.InputError):
        f.margins([1e6])  # outside the mass states
