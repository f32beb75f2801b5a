"""Studies edited in memory, one name for a flight condition everywhere, progress per
sample, Ctrl-C in long calls, status and plan, units in data frames. Each test fails on
the wheel before these changes (named in its docstring)."""
import _thread
import math
import os
import shutil
import subprocess
import threading
import time

import pyarrow as pa
import pyarrow.compute as pc
import pytest

import flexmc

BIN = os.environ.get("FLEXMC_BIN", "target/release/flexmc")
STUDY = "dispersions/greensite-maxq.toml"
GREENSITE = "dispersions/vehicles/greensite-maxq.toml"
FLIGHT = "dispersions/vehicles/heavy-lift-ascent/flight.toml"
ASCENT = "dispersions/heavy-lift-ascent.toml"


def plain(t: pa.Table) -> pa.Table:
    return t.replace_schema_metadata(None)


def edited_study(tmp_path, kp):
    """A copy of the Greensite study naming a copy of its vehicle whose pitch kp is
    edited in the text (as a user would by hand)."""
    vtext = open(GREENSITE).read()
    assert vtext.count("kp = 1.5\n") == 2
    (tmp_path / "v.toml").write_text(vtext.replace("kp = 1.5\n", f"kp = {kp!r}\n", 1))
    stext = open(STUDY).read()
    assert stext.count('vehicle = "vehicles/greensite-maxq.toml"') == 1
    p = tmp_path / "study.toml"
    p.write_text(stext.replace('vehicle = "vehicles/greensite-maxq.toml"', 'vehicle = "v.toml"'))
    return str(p)


def test_study_with_values_equals_the_hand_edited_files_bit_for_bit(tmp_path):
    """`Study.with_values` (no such method before): samples 0 and 7 in memory equal
    those of the hand-edited study and vehicle, table for table; its run's dataset
    records the edit, so check, rerun and evaluate(dataset=) see the edited design."""
    st = flexmc.Study.load(STUDY)
    ed = st.with_values({"control.loops[pitch].kp": 1.7})
    want = flexmc.Study.load(edited_study(tmp_path, 1.7))
    assert ed._s.study_hash != st._s.study_hash
    for i in (0, 7):
        a, b = ed.evaluate(i), want.evaluate(i)
        assert a.draws == b.draws
        for name in ("margins", "modes", "response"):
            assert plain(a.table(name)).equals(plain(b.table(name))), (i, name)
    # The original is unchanged, and the edit moved the margins.
    pm = lambda s: s.evaluate(0).table().column("pm_deg").to_pylist()
    assert pm(st) != pm(ed)
    # A run: the dataset names the edited study; rerun gives the run's rows exactly.
    ds = ed.run(tmp_path / "ds", samples=12, seed=3, progress=False)
    assert ds.identity.study_hash == ed._s.study_hash
    m = ds.margins()
    rows = m.filter(pc.equal(m.column("sample_id"), 5))
    r = ds.rerun([5])[0]
    got = r.margins.margins
    for c in ("loop", "gm_low_db", "pm_deg", "pm_freq_hz"):
        assert rows.column(c).to_pylist() == got.column(c).to_pylist(), c
    ws = flexmc.Study.load(edited_study(tmp_path, 1.7)).run(tmp_path / "ws", samples=12, seed=3, progress=False)
    for c in ("gm_low_db", "pm_deg"):
        assert ds.margins().column(c).to_pylist() == ws.margins().column(c).to_pylist(), c
    assert ds.check().column("pass").to_pylist() == ws.check().column("pass").to_pylist()
    e = ed.evaluate(5, dataset=ds)
    assert e.table().column("pm_deg").to_pylist() == got.column("pm_deg").to_pylist()
    # Bad edits are refused as input, naming the path.
    with pytest.raises(flexmc.InputError, match=r"set\.control\.loops\[nope\]\.kp"):
        st.with_values({"control.loops[nope].kp": 1.0})
    with pytest.raises(flexmc.InputError, match="kp"):
        st.with_values({"control.loops[pitch].kp": float("nan")})


def test_an_edited_study_is_not_tuned_with_its_edit_overriding_the_tuned_values(tmp_path):
    """A study file with [[set]] entries: tuning it is refused (the tuned study would
    keep the set values over the tuned ones)."""
    text = open(STUDY).read().replace('vehicle = "vehicles/', f'vehicle = "{os.path.abspath("dispersions/vehicles")}/')
    p = tmp_path / "s.toml"
    p.write_text(text + '\n[[set]]\npath = "control.loops[pitch].kp"\nvalue = 1.6\n')
    flexmc.Study.load(p)  # a valid study
    t = tmp_path / "t.toml"
    t.write_text(f'study = "s.toml"\n[[parameters]]\npath = "control.loops[pitch].kp"\nlower = 0.8\nupper = 3.0\n')
    with pytest.raises(flexmc.FlexmcError, match=r"\[\[set\]\]"):
        flexmc.Study.load(p).tune(t)


def test_unknown_dispersion_target_is_refused_at_load(tmp_path):
    """Before: Study.load succeeded and the run raised."""
    text = open(STUDY).read().replace('vehicle = "vehicles/', f'vehicle = "{os.path.abspath("dispersions/vehicles")}/')
    assert 'target = "' in text
    i = text.index('target = "')
    j = text.index('"', i + len('target = "'))
    p = tmp_path / "bad.toml"
    p.write_text(text[:i] + 'target = "base.no_such_field"' + text[j + 1:])
    with pytest.raises(flexmc.InputError, match="no_such_field"):
        flexmc.Study.load(p)


def test_a_flight_condition_has_one_name_everywhere():
    """Before: 't=72s' from Vehicle.load and Flight.margins, the state file's name at a
    mass state's time, 'heavy-lift-ascent@72' from evaluate, 'heavy-lift-ascent' in
    datasets. Now the flight's name, the time in t_s."""
    fl = flexmc.Flight.load(FLIGHT)
    for t in (0.0, 20.0, 72.0, 73.5):
        v = flexmc.Vehicle.load(FLIGHT, t=t)
        assert v.name == fl.name and v.conditions == [fl.name], t
    m = fl.margins("0,72").margins
    assert set(m.column("condition").to_pylist()) == {fl.name}
    s = flexmc.Study.load(ASCENT).evaluate(0)
    assert (fl.name, 72.0) in s.margins
    t = s.table()
    assert t.column_names[0] == "t_s"
    at72 = s.margins[(fl.name, 72.0)].margins
    assert set(at72.column("condition").to_pylist()) == {fl.name}
    assert at72.column("t_s").to_pylist() == [72.0] * at72.num_rows
    assert "…" in repr(s) and len(repr(s)) < 200


def test_progress_is_reported_per_sample_not_per_chunk(tmp_path):
    """heavy-lift, one chunk of 16 samples: before, the callback saw only the chunk's
    end (16 of 16); now the samples evaluated inside it too."""
    seen = []
    st = flexmc.Study.load("dispersions/heavy-lift.toml")
    st.run(tmp_path / "hl", samples=15, progress=lambda d, t, r: seen.append((d, t)))
    assert seen[-1] == (16, 16)
    assert all(t == 16 for _, t in seen)
    inside = {d for d, _ in seen if 0 < d < 16}
    assert inside, seen
    assert [d for d, _ in seen] == sorted(d for d, _ in seen)


def stop_once_sealed(out):
    """A progress callback that raises KeyboardInterrupt (as Ctrl-C does) once a
    chunk of the dataset `out` is complete."""
    def cb(done, total, run):
        if list((out / "seals").glob("*.seal")):
            raise KeyboardInterrupt
    return cb


def test_an_interrupted_run_leaves_its_summary_in_last_run(tmp_path):
    """Before: last_run kept the previous run's summary after a KeyboardInterrupt."""
    st = flexmc.Study.load(STUDY)
    st.run(tmp_path / "a", samples=10, progress=False)
    assert st.last_run["interrupted"] is False

    with pytest.raises(KeyboardInterrupt):
        st.run(tmp_path / "b", samples=2000, progress=stop_once_sealed(tmp_path / "b"))
    assert st.last_run["interrupted"] is True
    assert 0 < st.last_run["chunks_complete"] < st.last_run["chunks_total"]
    st.run(tmp_path / "b", samples=2000, resume=True, progress=False)
    assert flexmc.open_dataset(tmp_path / "b").status().complete


def interrupt_after(s):
    threading.Timer(s, _thread.interrupt_main).start()


def test_ctrl_c_stops_a_long_flight_sweep_and_evaluate_at_once(python_sigint):
    """Flight.margins over 481 flight times (seconds of work) and evaluate of an
    ascent sample: Ctrl-C 0.3 s in raises KeyboardInterrupt long before the work would
    end (before: only when the call returned)."""
    fl = flexmc.Flight.load(FLIGHT)
    t0 = time.monotonic()
    fl.margins("0:1:40")
    per_time = (time.monotonic() - t0) / 41
    full = per_time * 481
    assert full > 2.0, full
    t0 = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        interrupt_after(0.3)
        fl.margins("0:0.333333333333:160")
    took = time.monotonic() - t0
    assert took < 0.3 + 0.35 * full, (took, full)
    st = flexmc.Study.load(ASCENT)
    t0 = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        interrupt_after(0.2)
        st.evaluate(1)
    assert time.monotonic() - t0 < 0.2 + 0.35 * per_time * 161 * 2 + 0.5


def test_status_and_plan():
    """Dataset.status() and flexmc.plan (neither existed)."""
    assert flexmc.plan(0.9973, 0.9) == math.ceil(math.log(0.1) / math.log(0.9973)) == 852
    assert flexmc.plan(0.99, 0.9, failures=0) == math.ceil(math.log(0.1) / math.log(0.99))
    for bad in ((1.0, 0.9), (0.99, 0.0), (-0.5, 0.9)):
        with pytest.raises(flexmc.InputError):
            flexmc.plan(*bad)
    with pytest.raises(flexmc.InputError):
        flexmc.plan(0.99, 0.9, failures=-1)


def test_status_of_a_partial_dataset(tmp_path):
    st = flexmc.Study.load(STUDY)
    out = tmp_path / "p"
    with pytest.raises(KeyboardInterrupt):
        st.run(out, samples=2000, progress=stop_once_sealed(out))
    s = flexmc.Dataset(out, allow_incomplete=True).status()
    assert not s.complete and 0 < s.samples_done < s.samples_total == 2001
    assert s.ok + s.rejected + s.failed == s.samples_done
    assert s.chunks_complete + s.chunks_missing == s.chunks_total
    assert s.part_files["samples"] == s.chunks_complete and not s.live
    # The same counts as `flexmc status`.
    r = subprocess.run([BIN, "status", str(out)], capture_output=True, text=True)
    assert f"samples: {s.samples_done} of {s.samples_total} done: {s.ok} ok" in r.stdout, r.stdout
    assert f"chunks: {s.chunks_complete} complete, {s.chunks_missing} missing" in r.stdout


def test_errors_are_input_errors_worded_for_python(tmp_path):
    """Joining another study's dataset: before, a FlexmcError without what to do."""
    st = flexmc.Study.load(STUDY)
    st.run(tmp_path / "d", samples=5, progress=False)
    other = st.with_values({"control.loops[pitch].kp": 1.6})
    with pytest.raises(flexmc.InputError, match=r"force=True") as e:
        other.run(tmp_path / "d", samples=5, progress=False)
    assert "--" not in str(e.value)
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "f").write_text("not a dataset")
    with pytest.raises(flexmc.InputError, match=r"force=True"):
        st.run(tmp_path / "x", samples=5, progress=False)


def test_units_reach_pandas_and_reprs_are_short(tmp_path):
    """Before: the units (Arrow field metadata) were lost in pandas; a Rerun's repr
    printed a 51-column table."""
    v = flexmc.Vehicle.load(GREENSITE)
    m = v.margins()
    df = m.to_pandas()
    assert df.attrs["units"]["gm_low_db"] == "dB" and df.attrs["units"]["pm_deg"] == "deg"
    assert flexmc.units(m.margins)["pm_freq_hz"] == "Hz"
    ds = flexmc.Study.load(STUDY).run(tmp_path / "u", samples=4, progress=False)
    d2 = flexmc.to_pandas(ds.margins())
    assert d2.attrs["units"]["gm_low_db"] == "dB"
    assert df.attrs["metadata"]["vehicle_file"].endswith("greensite-maxq.toml")
    pl = flexmc.to_polars(ds.margins())
    assert pl.columns == ds.margins().column_names
    r = ds.rerun([2])
    assert len(repr(r)) < 200, repr(r)
