"""pandas, polars and pyarrow open a `flexmc run` dataset's tables as datasets."""
import json
import os
import subprocess
import tempfile

import pandas as pd
import polars as pl
import pyarrow.dataset as ds

BIN = os.environ.get("FLEXMC_BIN", "target/release/flexmc")


def make_dataset():
    d = tempfile.mkdtemp()
    out = os.path.join(d, "ds")
    subprocess.run([BIN, "run", "dispersions/greensite-maxq.toml", "--samples", "20", "--out", out],
                   check=True, capture_output=True)
    return out


def test_tables_open_as_datasets_with_dtypes_metadata_and_units():
    out = make_dataset()
    manifest = json.load(open(os.path.join(out, "dataset.json")))
    assert manifest["samples"] == 20 and manifest["study_name"] == "greensite-maxq"
    samples = ds.dataset(os.path.join(out, "samples"), format="parquet").to_table()
    assert samples.num_rows == 21
    assert str(samples.schema.field("sample_id").type) == "uint64"
    assert str(samples.schema.field("base.mass_kg").type) == "double"
    margins = ds.dataset(os.path.join(out, "margins"), format="parquet")
    t = margins.to_table()
    assert t.num_rows == 42  # 21 samples x 2 loops
    assert margins.schema.field("pm_deg").metadata[b"unit"] == b"deg"
    meta = margins.schema.metadata
    assert meta[b"master_seed"] == b"20261214" and b"study_text" in meta
    df = pd.read_parquet(os.path.join(out, "margins"))
    assert df["sample_id"].dtype == "uint64" and len(df) == 42
    pm = pl.scan_parquet(os.path.join(out, "margins", "*.parquet")).filter(pl.col("loop") == "pitch").collect()
    assert pm.height == 21 and pm.schema["pm_deg"] == pl.Float64
    modes = pl.read_parquet(os.path.join(out, "modes", "*.parquet"))
    assert set(modes.columns) >= {"sample_id", "condition", "loop", "mode", "freq_hz", "peak_gain_db", "class"}


def test_time_histories_and_envelopes_open_with_dtypes_and_units():
    out = os.path.join(tempfile.mkdtemp(), "gust")
    subprocess.run([BIN, "run", "dispersions/greensite-maxq-gust.toml", "--samples", "10", "--out", out],
                   check=True, capture_output=True)
    th = ds.dataset(os.path.join(out, "time_histories"), format="parquet")
    t = th.to_table()
    assert t.num_rows == 11 * 401  # nominal + 10 samples, 4 s at 0.01 s
    assert t.schema.names[:3] == ["sample_id", "condition", "t"]
    assert str(t.schema.field("sample_id").type) == "uint64"
    assert str(t.schema.field("q_rad_s").type) == "double"
    assert th.schema.field("q_rad_s").metadata[b"unit"] == b"rad/s"
    assert th.schema.field("engine_pitch_torque_n_m").metadata[b"unit"] == b"N m"
    assert b"study_text" in th.schema.metadata
    df = pd.read_parquet(os.path.join(out, "time_histories"))
    assert df["t"].max() == 4.0 and df["sample_id"].nunique() == 11
    env = pl.read_parquet(os.path.join(out, "envelopes", "envelopes.parquet"))
    assert set(env.columns) >= {"condition", "channel", "unit", "t", "count", "mean", "std", "min", "max",
                                "p0_135", "p2_275", "p50", "p97_725", "p99_865"}
    assert env.height == 7 * 401 and env.schema["p99_865"] == pl.Float64
    q = env.filter((pl.col("channel") == "q_rad_s") & (pl.col("t") == 1.0)).row(0, named=True)
    vals = pl.from_pandas(df).filter(pl.col("t") == 1.0)["q_rad_s"]
    assert q["count"] == 11 and q["min"] == vals.min() and q["max"] == vals.max()
    assert abs(q["p50"] - vals.median()) <= 1e-15 * abs(vals).max()


def test_check_verdicts_as_parquet_and_json_agree():
    out = make_dataset()
    d = os.path.dirname(out)
    pq_path, js_path = os.path.join(d, "verdicts.parquet"), os.path.join(d, "verdicts.json")
    r = subprocess.run([BIN, "check", out, "--parquet", pq_path, "--json", js_path], capture_output=True)
    assert r.returncode in (0, 1), r.stderr  # 1: a requirement fails (the Greensite study does)
    v = pd.read_parquet(pq_path)
    j = json.load(open(js_path))
    assert list(v["requirement"]) == [x["name"] for x in j]
    assert v["n"].dtype == "uint64" and v["pass"].dtype == "bool"
    for row, x in zip(v.to_dict("records"), j):
        assert row["failures"] == x["failures"] and row["pass"] == x["pass"]
        assert row["failure_upper_bound"] == x["failure_upper_bound"]
        assert (row["tolerance_bound"] == x["tolerance_bound"]) or (
            x["tolerance_bound"] is None and pd.isna(row["tolerance_bound"]))
    assert (r.returncode == 0) == bool(v["pass"].all())
