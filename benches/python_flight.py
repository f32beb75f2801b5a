"""A flight sweep from Python against the CLI, interleaved in one run so both see the
same machine: `flexmc.Flight.load(F).margins(times)` (the times spread over the cores,
tables handed to pyarrow) against `flexmc margins F --times T --brief --out FILE` as a
whole process (load, every time in turn, Parquet written).

    .ci/run   (builds the wheel into target/ci-venv), then
    target/ci-venv/bin/python benches/python_flight.py [--flight FILE] [--times 0:1:160] [--rounds 5]

Prints each round's wall times and the ratio Python/CLI (median over rounds).
"""
import argparse
import os
import statistics
import subprocess
import tempfile
import time

import flexmc

p = argparse.ArgumentParser()
p.add_argument("--flight", default="dispersions/vehicles/heavy-lift-ascent/flight.toml")
p.add_argument("--times", default="0:1:160")
p.add_argument("--rounds", type=int, default=5)
p.add_argument("--bin", default=os.environ.get("FLEXMC_BIN", "target/release/flexmc"))
a = p.parse_args()

out = os.path.join(tempfile.mkdtemp(), "m.parquet")
ratios = []
for k in range(a.rounds):
    t0 = time.perf_counter()
    m = flexmc.Flight.load(a.flight).margins(a.times)
    py = time.perf_counter() - t0
    t0 = time.perf_counter()
    subprocess.run([a.bin, "margins", a.flight, "--times", a.times, "--brief", "--out", out],
                   check=True, capture_output=True)
    cli = time.perf_counter() - t0
    ratios.append(py / cli)
    print(f"round {k + 1}: Flight.margins {py:.3f} s, CLI {cli:.3f} s, ratio {py / cli:.2f} ({m.margins.num_rows} rows)")
print(f"median ratio Python/CLI over {a.rounds} rounds: {statistics.median(ratios):.2f} "
      f"(min {min(ratios):.2f}, max {max(ratios):.2f}; {os.cpu_count()} cores)")
