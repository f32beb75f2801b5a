"""The Python package: every binding returns the CLI's numbers, tables are
zero-copy, bad input raises flexmc.InputError with the CLI's message, a run stopped by
Ctrl-C resumes to exactly the CLI's dataset, and to_control() has flexmc's frequency
response."""
import os
import shutil
import signal
import subprocess
import tempfile
import threading

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import flexmc

BIN = os.environ.get("FLEXMC_BIN", "target/release/flexmc")
GREENSITE = "dispersions/vehicles/greensite-maxq.toml"
HEAVY = "dispersions/vehicles/heavy-lift-maxq.toml"


def cli(*args):
    return subprocess.run([BIN, *args], capture_output=True, text=True)


def without_meta(t: pa.Table) -> pa.Table:
    """The table with no schema metadata (it carries the creation time)."""
    return t.replace_schema_metadata(None)


@pytest.mark.parametrize("vehicle", [GREENSITE, HEAVY])
def test_vehicle_margins_equal_the_cli_tables_by_value(vehicle, tmp_path):
    p = {k: str(tmp_path / f"{k}.parquet") for k in ("margins", "modes", "response")}
    r = cli("margins", vehicle, "--out", p["margins"], "--modes", p["modes"], "--response", p["response"])
    assert r.returncode == 0, r.stderr
    m = flexmc.Vehicle.load(vehicle).margins()
    for name, got in (("margins", m.margins), ("modes", m.modes), ("response", m.response)):
        want = pq.read_table(p[name])
        assert without_meta(got).equals(without_meta(want)), name
        assert got.schema.field(0).metadata == want.schema.field(0).metadata  # units
    assert m.to_pandas()["loop"].tolist() == pq.read_table(p["margins"]).column("loop").to_pylist()
    assert m.to_polars().height == m.margins.num_rows


def test_tables_cross_without_a_copy():
    # The buffer pyarrow holds is the one Rust allocated.
    batch, addr = flexmc._flexmc._batch_with_address(100_000)
    assert batch.column(0).buffers()[1].address == addr
    t = pa.Table.from_batches([batch])
    assert t.column(0).chunks[0].buffers()[1].address == addr
    # A real analysis: pyarrow's allocator hands out nothing for the tables.
    v = flexmc.Vehicle.load(HEAVY)
    before = pa.total_allocated_bytes()
    m = v.margins()
    assert m.response.nbytes > 100_000
    assert pa.total_allocated_bytes() - before == 0


def test_linearize_equals_the_cli_json(tmp_path):
    import json

    out = tmp_path / "m.json"
    assert cli("linearize", GREENSITE, "--out", str(out)).returncode == 0
    j = json.loads(out.read_text())
    lm = flexmc.Vehicle.load(GREENSITE).linearize()
    for k in "EABCD":
        assert np.array_equal(getattr(lm, k), np.array(j[k]))
    assert lm.states == j["states"] and lm.inputs == j["inputs"] and lm.outputs == j["outputs"]


def test_to_control_has_flexmcs_frequency_response():
    control = pytest.importorskip("control")
    v = flexmc.Vehicle.load(GREENSITE)
    sys = v.to_control()
    assert isinstance(sys, control.StateSpace)
    w = np.logspace(-2, 2.5, 400)
    h = v.frequency_response(w)
    worst = 0.0
    for k, wk in enumerate(w):
        hc = np.asarray(sys(1j * wk))
        scale = max(np.abs(h[k]).max(), 1e-300)
        worst = max(worst, np.abs(hc - h[k]).max() / scale)
    print(f"to_control vs flexmc: worst relative difference {worst:.2e} over {len(w)} frequencies")
    assert worst < 1e-9


def test_bad_input_raises_input_error_with_the_cli_message(tmp_path):
    text = open(GREENSITE).read().replace("mass_kg = ", "mass_kg = -", 1)
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    r = cli("show", str(bad))
    assert r.returncode == 2
    with pytest.raises(flexmc.InputError) as e:
        flexmc.Vehicle.load(bad)
    assert "mass_kg" in str(e.value)
    assert r.stderr.strip() == f"error: {e.value}"
    assert issubclass(flexmc.InputError, flexmc.FlexmcError)
    with pytest.raises(flexmc.InputError, match="no such|cannot read|No such"):
        flexmc.Study.load(tmp_path / "missing.toml")


def test_simulate_equals_the_cli_history(tmp_path):
    spec = "wavelet:actuator=engine_pitch,amp_rad=0.001745,freq_hz=1,cycles=3"
    out = tmp_path / "th.parquet"
    r = cli("simulate", GREENSITE, "--duration", "2", "--input", spec, "--out", str(out))
    assert r.returncode == 0, r.stderr
    got = flexmc.Vehicle.load(GREENSITE).simulate(2.0, inputs=[spec])
    want = pq.read_table(out)
    assert without_meta(got).equals(without_meta(want))


def greensite_study(tmp_path, samples):
    text = open("dispersions/greensite-maxq.toml").read()
    text = text.replace('vehicle = "vehicles/', f'vehicle = "{os.path.abspath("dispersions/vehicles")}/')
    p = tmp_path / "study.toml"
    p.write_text(text)
    return p, samples


def tables_equal(a, b, names=("samples", "margins", "modes")):
    for n in names:
        ta, tb = a.table(n), b.table(n)
        assert without_meta(ta).equals(without_meta(tb)), n


def test_ctrl_c_leaves_a_dataset_that_resume_completes_exactly(tmp_path, python_sigint):
    study, n = greensite_study(tmp_path, 4000)
    ref = tmp_path / "cli"
    r = cli("run", str(study), "--samples", str(n), "--out", str(ref))
    assert r.returncode == 0, r.stderr
    st = flexmc.Study.load(study)
    out = tmp_path / "py"
    seen = []
    # Ctrl-C as a notebook sends it: SIGINT to this process while the run is busy
    # (with Python's own handler: the `python_sigint` fixture). The signal goes once a
    # chunk is sealed (not after a fixed time, which a busy machine may not reach a
    # chunk's end in).
    sent = []

    def progress(d, t, r):
        seen.append(d)
        if not sent and list((out / "seals").glob("*.seal")):
            sent.append(d)
            os.kill(os.getpid(), signal.SIGINT)

    with pytest.raises(KeyboardInterrupt):
        st.run(out, samples=n, progress=progress)
    assert sent and sent[0] < n
    status = cli("status", str(out))
    assert status.returncode == 1, status.stdout  # incomplete, not corrupt
    ds = st.run(out, samples=n, resume=True, progress=False)
    assert st.last_run["chunks_skipped"] > 0, st.last_run  # the interrupted run's chunks were kept
    assert cli("status", str(out)).returncode == 0
    tables_equal(ds, flexmc.open_dataset(ref))
    # check and summary as the CLI gives them.
    v = ds.check()
    assert v.num_rows > 0 and "pass" in v.column_names
    assert "pm_deg" in ds.summary(metrics=["pm_deg"])


def test_evaluate_one_sample_in_memory_equals_the_dataset(tmp_path):
    study, n = greensite_study(tmp_path, 20)
    out = tmp_path / "ds"
    assert cli("run", str(study), "--samples", str(n), "--out", str(out)).returncode == 0
    st = flexmc.Study.load(study)
    s = st.evaluate(7, samples=n)
    assert s.status == "ok"
    ds = flexmc.open_dataset(out).margins().to_pandas()
    row = ds[ds["sample_id"] == 7]
    got = list(s.margins.values())[0].margins.to_pandas()
    assert np.array_equal(row["pm_deg"].to_numpy(), got["pm_deg"].to_numpy())
    samples = flexmc.open_dataset(out).samples().to_pandas()
    srow = samples[samples["sample_id"] == 7].iloc[0]
    for k, val in s.draws.items():
        assert srow[k] == val


def test_loop_margins_takes_a_python_control_system(tmp_path):
    control = pytest.importorskip("control")
    L = control.tf([25.0], [1.0, 10.0, 10.0, 10.0])
    t = flexmc.loop_margins(L)
    m = t["margins"].to_pandas().iloc[0]
    assert abs(m["disk_alpha"] - 0.4581) < 1e-4
    assert abs(m["gm_high_db"] - 20 * np.log10(90 / 25)) < 1e-9
    with pytest.raises(flexmc.InputError, match="continuous time"):
        flexmc.loop_margins(control.sample_system(L, 0.01))


def test_rerun_gives_the_dataset_numbers_and_envelopes_read(tmp_path):
    text = open("dispersions/greensite-maxq-gust.toml").read()
    text = text.replace('vehicle = "vehicles/', f'vehicle = "{os.path.abspath("dispersions/vehicles")}/')
    study = tmp_path / "gust.toml"
    study.write_text(text)
    out = tmp_path / "ds"
    r = cli("run", str(study), "--samples", "6", "--out", str(out))
    assert r.returncode == 0, r.stderr
    ds = flexmc.open_dataset(out)
    cases = ds.rerun([0, 3])
    assert [c.id for c in cases[:1]] == [0]
    m = ds.margins().to_pandas()
    for c in cases:
        assert c.error is None and c.margins is not None and c.history is not None
        want = m[(m["sample_id"] == c.id) & (m["condition"] == c.condition)]["pm_deg"].to_numpy()
        assert np.array_equal(c.margins.margins.column("pm_deg").to_numpy(), want)
    env = ds.envelopes()
    assert env.num_rows > 0
    assert ds.time_histories().num_rows > 0


def test_the_gil_is_released_while_margins_compute():
    # Another Python thread keeps running while Vehicle.margins() computes: with the
    # GIL held it could only tick between the calls (about 10 times).
    import time

    v = flexmc.Vehicle.load(HEAVY)
    ticks, stop = [], threading.Event()

    def tick():
        while not stop.is_set():
            ticks.append(time.perf_counter())
            time.sleep(0.001)

    th = threading.Thread(target=tick)
    th.start()
    time.sleep(0.01)
    t0 = time.perf_counter()
    for _ in range(10):
        v.margins()
    t1 = time.perf_counter()
    stop.set()
    th.join()
    during = [t for t in ticks if t0 <= t <= t1]
    print(f"{len(during)} ticks of the other thread during {1e3 * (t1 - t0):.0f} ms of margins")
    assert len(during) >= 30


def test_study_tune_equals_the_cli_tuning(tmp_path):
    """Study.tune finds the design `flexmc tune --no-verify` finds, bit for bit, and
    writes the same tuned files; a tuning file of another study is refused."""
    d = {}
    for name in ("a", "b"):
        root = tmp_path / name
        (root / "vehicles").mkdir(parents=True)
        shutil.copy("dispersions/greensite-maxq.toml", root / "greensite-maxq.toml")
        shutil.copy(GREENSITE, root / "vehicles" / "greensite-maxq.toml")
        (root / "tune.toml").write_text(
            'study = "greensite-maxq.toml"\n'
            '[[parameters]]\npath = "control.loops[*].kp"\nlower = 0.8\nupper = 4.0\nlog = true\n'
            '[[parameters]]\npath = "control.loops[*].kd"\nlower = 0.2\nupper = 2.0\nlog = true\n'
            "[design]\nsamples = 4\nseed = 5\n[optimizer]\nmax_evaluations = 12\nstarts = 1\n"
        )
        d[name] = root
    r = cli("tune", str(d["a"] / "tune.toml"), "--no-verify", "--out", str(tmp_path / "out"))
    assert r.returncode in (0, 1), r.stderr
    st = flexmc.Study.load(d["b"] / "greensite-maxq.toml")
    t = st.tune(d["b"] / "tune.toml")
    assert t.parameters == ["control.loops[*].kp", "control.loops[*].kd"]
    assert t.history.num_rows == 12 and t.constraints.num_rows > 0
    cli_vehicle = (d["a"] / "vehicles" / "greensite-maxq-tuned.toml").read_text()
    py_vehicle = (d["b"] / "vehicles" / "greensite-maxq-tuned.toml").read_text()
    strip = lambda s: "\n".join(l for l in s.splitlines() if not l.startswith("#"))
    assert strip(cli_vehicle) == strip(py_vehicle)
    assert f"kp = {t.tuned[0]!r}" in py_vehicle
    with pytest.raises(flexmc.InputError, match="not this study"):
        flexmc.Study.load(d["a"] / "greensite-maxq.toml").tune(d["b"] / "tune.toml")
