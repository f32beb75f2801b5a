"""Cost of `flexmc.Vehicle.margins()` called from Python against the same analysis in
Rust, interleaved in one run so both see the same machine.

    .ci/run   (builds the wheel into target/ci-venv), then
    target/ci-venv/bin/python benches/python_overhead.py [--vehicle FILE] [--repeat N] [--rounds R]

Rust side: `flexmc margins VEHICLE --timing N` (the per-sample analysis: assembly,
kernel, every loop on the full grid, refined crossings, mode peaks, disk margins,
closed-loop eigenvalues; one thread) — the work `cargo bench --bench margins` times.
Python side: `Vehicle.margins()` on a loaded vehicle, N calls: the same analysis plus
the three tables built and handed to pyarrow (zero-copy) — everything a notebook pays.
Medians per round; the ratio Python/Rust per round and over all rounds. On a shared or
virtual machine the rounds scatter by ±15 %; `--instructions` counts instead (valgrind's
callgrind, repeatable whatever else the machine does): each side run with 1 and 1 + K
calls, the difference over K is one call's instructions, interpreter start and imports
excluded. `--in-process N` alternates, call by call, `margins()` with the bare Rust
analysis run inside the extension (`Vehicle._analysis_seconds`, the same analyze()).
"""
import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time

import flexmc

p = argparse.ArgumentParser()
p.add_argument("--vehicle", default="dispersions/vehicles/heavy-lift-maxq.toml")
p.add_argument("--repeat", type=int, default=30)
p.add_argument("--rounds", type=int, default=5)
p.add_argument("--in-process", type=int, metavar="N", help="alternate N Python calls with N bare Rust analyses in this process")
p.add_argument("--instructions", type=int, metavar="K", help="count instructions of K calls under callgrind instead of timing")
a = p.parse_args()
BIN = os.environ.get("FLEXMC_BIN", "target/release/flexmc")


def callgrind(cmd, env=None):
    """Instructions the command executes (all threads), counted by callgrind."""
    with tempfile.TemporaryDirectory() as d:
        r = subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={d}/cg.out", *cmd], capture_output=True, text=True, check=True, env=env)
    return int(re.search(r"Collected : (\d+)", r.stderr).group(1))


if a.instructions:
    k = a.instructions
    snippet = "import sys, flexmc\nv = flexmc.Vehicle.load(sys.argv[1])\nfor _ in range(int(sys.argv[2])): v.margins()\n"
    # numpy's OpenBLAS threads poll while idle, which callgrind counts at random:
    # one BLAS thread keeps the count repeatable (margins() uses no BLAS).
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    py = [callgrind([sys.executable, "-c", snippet, a.vehicle, str(n)], env) for n in (1, 1 + k)]
    rs = [callgrind([BIN, "margins", a.vehicle, "--timing", str(n), "--brief"]) for n in (1, 1 + k)]
    py_call, rs_call = (py[1] - py[0]) / k, (rs[1] - rs[0]) / k
    print(f"{a.vehicle}: one call {py_call / 1e6:.1f} M instructions from Python, {rs_call / 1e6:.1f} M in Rust: ratio {py_call / rs_call:.4f} ({k} calls)")
    sys.exit(0)
v = flexmc.Vehicle.load(a.vehicle)
v.margins()  # warm
if a.in_process:
    # Call by call: margins() from Python, then the bare Rust analysis in the same
    # process (the extension's own analyze(), timed in Rust), so drift hits both alike.
    py, rs = [], []
    for _ in range(a.in_process):
        t0 = time.perf_counter()
        v.margins()
        py.append(time.perf_counter() - t0)
        rs.append(v._v._analysis_seconds())
    p_ms, r_ms = 1e3 * statistics.median(py), 1e3 * statistics.median(rs)
    print(f"{v.name}: {a.in_process} alternated calls: Python margins() median {p_ms:.3f} ms, Rust analysis median {r_ms:.3f} ms, ratio {p_ms / r_ms:.4f}")
    sys.exit(0)
ratios = []
for r in range(a.rounds):
    out = subprocess.run([BIN, "margins", a.vehicle, "--timing", str(a.repeat), "--brief"], capture_output=True, text=True, check=True).stdout
    rust_ms = float(re.search(r"median ([0-9.]+) ms", out).group(1))
    ts = []
    for _ in range(a.repeat):
        t0 = time.perf_counter()
        v.margins()
        ts.append(time.perf_counter() - t0)
    py_ms = 1e3 * statistics.median(ts)
    ratios.append(py_ms / rust_ms)
    print(f"round {r + 1}: Rust median {rust_ms:.3f} ms, Python median {py_ms:.3f} ms, ratio {py_ms / rust_ms:.4f}")
print(f"{v.name}: Python/Rust median ratio {statistics.median(ratios):.4f} (range {min(ratios):.4f}-{max(ratios):.4f}) over {a.rounds} rounds of {a.repeat}")
