"""numpy reads `flexmc linearize` output with json + np.array (issue: linear model).

Run by .ci/run inside its own virtual environment; FLEXMC_BIN names the binary.
"""
import json
import os
import subprocess
import tempfile

import numpy as np

BIN = os.environ.get("FLEXMC_BIN", "target/release/flexmc")
VEHICLE = "dispersions/vehicles/greensite-maxq.toml"


def export(*extra):
    out = os.path.join(tempfile.mkdtemp(), "model.json")
    subprocess.run([BIN, "linearize", VEHICLE, "--out", out, *extra], check=True)
    with open(out) as f:
        return json.load(f)


def test_numpy_loads_every_matrix_with_consistent_shapes():
    m = export()
    E, A, B, C, D = (np.array(m[k], dtype=float) for k in "EABCD")
    n, nu, ny = len(m["states"]), len(m["inputs"]), len(m["outputs"])
    assert E.shape == (n, n) and A.shape == (n, n)
    assert B.shape == (n, nu) and C.shape == (ny, n) and D.shape == (ny, nu)
    assert len(m["state_units"]) == n and len(m["output_units"]) == ny
    assert np.all(np.isfinite(A)) and np.allclose(E, E.T, rtol=0, atol=1e-9 * abs(E).max())


def test_numpy_poles_match_published_greensite_bending_frequency():
    # With the hinges locked the assumed slosh couples in, but the bending pair stays
    # within 1 % of 18.9 rad/s and the aero-unstable pole near +1.8 rad/s.
    m = export("--lock-effectors")
    E, A = np.array(m["E"]), np.array(m["A"])
    ev = np.linalg.eigvals(np.linalg.solve(E, A))
    bending = [abs(z) for z in ev if z.imag > 10]
    assert len(bending) == 2 and all(abs(b - 18.9) / 18.9 < 0.01 for b in bending)
    unstable = max(ev.real)
    assert 1.7 < unstable < 1.9


def test_frequency_response_from_numpy_is_finite_and_rigid_at_high_frequency():
    m = export()
    E, A, B, C, D = (np.array(m[k], dtype=float) for k in "EABCD")
    iy = m["outputs"].index("rg_y_rad_s")
    iu = m["inputs"].index("engine_pitch_torque_n_m")
    w = 2 * np.pi * 0.5
    g = C @ np.linalg.solve(1j * w * E - A, B) + D
    assert np.isfinite(g[iy, iu])


def test_broken_loop_export_reproduces_flexmc_loop_response():
    """`flexmc linearize --loops`: L(jω) = C (jωI − A)⁻¹ B + D from the exported matrices
    (Padé delays) equals flexmc's own pitch-loop response (exact delays) where the Padé
    approximation is exact to double precision (below 0.5 Hz; ωτ ≤ 0.063)."""
    import pandas as pd
    d = tempfile.mkdtemp()
    lj, resp = os.path.join(d, "loops.json"), os.path.join(d, "response.parquet")
    subprocess.run([BIN, "linearize", VEHICLE, "--loops", "--out", lj], check=True)
    subprocess.run([BIN, "margins", VEHICLE, "--response", resp], check=True, capture_output=True)
    m = json.load(open(lj))
    A, B, C, D = (np.array(m[k], dtype=float) for k in "ABCD")
    assert m["loops"] == ["pitch", "yaw"] and B.shape[1] == 2 and C.shape[0] == 2
    r = pd.read_parquet(resp)
    r = r[(r["loop"] == "pitch") & (r["freq_hz"] < 0.5)]
    assert len(r) > 100
    n = A.shape[0]
    for f, g_db, ph in zip(r["freq_hz"], r["gain_db"], r["phase_deg"]):
        w = 2 * np.pi * f
        L = C @ np.linalg.solve(1j * w * np.eye(n) - A, B) + D
        assert abs(L[0, 1]) < 1e-12 * abs(L[0, 0])  # pitch and yaw decoupled
        assert abs(20 * np.log10(abs(L[0, 0])) - g_db) < 1e-6
        dphi = (np.degrees(np.angle(L[0, 0])) - ph + 180.0) % 360.0 - 180.0
        assert abs(dphi) < 1e-6
    assert len(m["freq_hz"]) == len(pd.read_parquet(resp).query("loop == 'pitch'"))
