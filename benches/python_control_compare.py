"""flexmc vs python-control + slycot on the same per-sample margins work, in one run.

    python3 -m venv /tmp/pc && /tmp/pc/bin/pip install control slycot numpy scipy
    cargo build --release
    /tmp/pc/bin/python benches/python_control_compare.py [--vehicle FILE] [--repeat N]

1. `flexmc linearize VEHICLE --loops` exports the broken-loop state space L (every loop
   open, Padé delays) and flexmc's analysis grid.
2. flexmc's time per sample: `flexmc margins VEHICLE --timing N` (assembly from the
   vehicle file, kernel, all loops on the full grid, refined crossings, mode peaks,
   disk margins, closed-loop eigenvalues; one thread).
3. The peer's time per sample for less work: python-control's frequency response of
   the exported L on the same grid (slycot's tb05ad, Laub's Hessenberg method), each
   loop-at-a-time response with the other loops closed, gain/phase margins and the
   disk margin read from the grid (no refinement, no mode peaks), and the closed-loop
   eigenvalues (numpy) — starting from the already exported matrices.
4. Why the peer's margins come from its frequency response: `control.stability_margins`
   on the state-space loop of this size is run and its answer compared.

Both sides run on one core: flexmc's timing is single-threaded, and the peer's BLAS is
pinned to one thread (OPENBLAS/OMP/MKL_NUM_THREADS=1) unless PEER_BLAS_THREADS is set
(e.g. PEER_BLAS_THREADS=default leaves numpy's own choice — on this 2-vCPU machine
that is slower, 768 vs 528 ms, because the threads contend for the small solves).
"""
import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
import warnings

PEER_BLAS_THREADS = os.environ.get("PEER_BLAS_THREADS", "1")
if PEER_BLAS_THREADS != "default":
    # Before numpy loads its BLAS.
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = PEER_BLAS_THREADS

import numpy as np  # noqa: E402

try:
    import control as ct
    import slycot  # noqa: F401  (python-control uses it for frequency responses)
except ImportError as e:  # pragma: no cover
    sys.exit(f"needs python-control and slycot: {e}")


def single_loops(L):
    """L_k with the other loops closed, for every k: L is (nw, m, m), negative feedback."""
    nw, m, _ = L.shape
    out = np.empty((m, nw), dtype=complex)
    for k in range(m):
        o = [i for i in range(m) if i != k]
        if not o:
            out[k] = L[:, 0, 0]
            continue
        G = -L
        Goo = G[:, o][:, :, o]
        Gko = G[:, k, o][:, None, :]
        Gok = G[:, o, k][:, :, None]
        sol = np.linalg.solve(np.eye(len(o))[None] - Goo, Gok)
        out[k] = -(G[:, k, k] + (Gko @ sol)[:, 0, 0])
    return out


def grid_margins(w, l):
    """Classical margins read off a gridded SISO response (linear interpolation)."""
    mag, ph = np.abs(l), np.unwrap(np.angle(l))
    gm, pm = [], []
    lg = np.log(mag)
    for i in np.nonzero(lg[:-1] * lg[1:] < 0)[0]:
        t = lg[i] / (lg[i] - lg[i + 1])
        p = np.degrees(ph[i] + t * (ph[i + 1] - ph[i]))
        pm.append(((p + 180.0) + 180.0) % 360.0 - 180.0)
    im = l.imag
    for i in np.nonzero(im[:-1] * im[1:] < 0)[0]:
        t = im[i] / (im[i] - im[i + 1])
        re = l.real[i] + t * (l.real[i + 1] - l.real[i])
        if re < 0:
            gm.append(-20 * np.log10(-re))
    disk = 1.0 / np.max(np.abs(1.0 / (1.0 + l) - 0.5))
    return (min(gm, key=abs) if gm else None, min(pm, key=abs) if pm else None, disk)


def peer_sample(sys_l, w, A, B, C, D):
    resp = sys_l(1j * w)  # (m, m, nw), slycot tb05ad
    L = np.moveaxis(resp, -1, 0)
    ls = single_loops(L)
    margins = [grid_margins(w, lk) for lk in ls]
    m = D.shape[0]
    acl = A - B @ np.linalg.solve(np.eye(m) + D, C)
    ev = np.linalg.eigvals(acl)
    return margins, ev, ls


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--vehicle", default="dispersions/vehicles/heavy-lift-maxq.toml")
    ap.add_argument("--bin", default=os.environ.get("FLEXMC_BIN", "target/release/flexmc"))
    ap.add_argument("--repeat", type=int, default=10)
    a = ap.parse_args()

    d = tempfile.mkdtemp()
    lj = os.path.join(d, "loops.json")
    subprocess.run([a.bin, "linearize", a.vehicle, "--loops", "--out", lj], check=True,
                   capture_output=True)
    m = json.load(open(lj))
    A, B, C, D = (np.array(m[k], dtype=float) for k in "ABCD")
    w = 2 * np.pi * np.array(m["freq_hz"])
    names = m["loops"]
    print(f"{a.vehicle}: broken loop {A.shape[0]} states, loops {names}, {len(w)} grid points")

    out = subprocess.run([a.bin, "margins", a.vehicle, "--timing", str(a.repeat)],
                         check=True, capture_output=True, text=True).stdout
    t = re.search(r"median ([0-9.]+) ms", out)
    flexmc_ms = float(t.group(1))

    sys_l = ct.ss(A, B, C, D)
    peer_sample(sys_l, w, A, B, C, D)  # warm-up
    times = []
    for _ in range(a.repeat):
        t0 = time.perf_counter()
        margins, ev, ls = peer_sample(sys_l, w, A, B, C, D)
        times.append(time.perf_counter() - t0)
    peer_ms = 1e3 * float(np.median(times))

    print(f"flexmc (margins --timing {a.repeat}, median per sample): {flexmc_ms:9.1f} ms")
    print(f"peer BLAS threads: {PEER_BLAS_THREADS}")
    print(f"python-control {ct.__version__} + slycot {slycot.__version__} "
          f"(grid response, margins off the grid, eigenvalues): {peer_ms:9.1f} ms")
    print(f"ratio (peer / flexmc): {peer_ms / flexmc_ms:.1f}x")
    print(f"closed-loop max Re (peer, Padé): {ev.real.max():.3e} 1/s")
    for name, (gm, pm, disk) in zip(names, margins):
        fmt = lambda x: "-" if x is None else f"{x:7.2f}"
        print(f"  peer {name:8s} GM {fmt(gm)} dB  PM {fmt(pm)} deg  disk alpha {disk:.3f}")

    # stability_margins on the state-space loop of this size.
    k = 0
    K = np.eye(len(names))
    K[k, k] = 0.0
    lk = ct.feedback(sys_l, K, sign=-1)[k, k]
    print(f"\ncontrol.stability_margins on the {names[k]} loop ({lk.nstates} states, other loops "
          "closed by control.feedback):")
    ref = margins[k]
    t0 = time.perf_counter()
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            gm, pm, sm, wpc, wgc, wms = ct.stability_margins(lk)
        dt = time.perf_counter() - t0
        gm_db = 20 * np.log10(gm) if gm and np.isfinite(gm) and gm > 0 else gm
        print(f"  returned GM {gm_db} dB at {wpc} rad/s, PM {pm} deg at {wgc} rad/s "
              f"({dt * 1e3:.0f} ms, {len(caught)} warnings)")
        print(f"  its own frequency response on the grid says: GM {ref[0]} dB, PM {ref[1]} deg")
        # Where it says the gain crosses over, evaluate the loop directly.
        for wc in np.atleast_1d(wgc):
            if np.isfinite(wc):
                print(f"  |L(j{wc:.4g})| from the state space = {abs(lk(1j * wc)):.4g} "
                      "(a gain crossover needs 1)")
    except Exception as e:  # the failure is the finding
        print(f"  raised {type(e).__name__}: {e}")


if __name__ == "__main__":
    main()
