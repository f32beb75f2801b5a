"""pandas, polars and pyarrow read `flexmc margins` Parquet output with units."""
import os
import subprocess
import tempfile

import pandas as pd
import polars as pl
import pyarrow.parquet as pq

BIN = os.environ.get("FLEXMC_BIN", "target/release/flexmc")
VEHICLE = "dispersions/vehicles/greensite-maxq.toml"


def run():
    d = tempfile.mkdtemp()
    paths = {k: os.path.join(d, f"{k}.parquet") for k in ("margins", "modes", "response")}
    subprocess.run(
        [BIN, "margins", VEHICLE, "--out", paths["margins"], "--modes", paths["modes"],
         "--response", paths["response"]],
        check=True, capture_output=True)
    return paths


def test_margins_table_reads_everywhere_with_units_and_metadata():
    p = run()
    t = pq.read_table(p["margins"])
    assert t.num_rows == 2
    assert t.schema.field("pm_deg").metadata[b"unit"] == b"deg"
    assert t.schema.field("gm_high_db").metadata[b"unit"] == b"dB"
    meta = t.schema.metadata
    assert meta[b"vehicle"] == b"greensite-maxq" and b"flexmc_version" in meta
    df = pd.read_parquet(p["margins"])
    assert list(df["loop"]) == ["pitch", "yaw"]
    assert df["pm_deg"].dtype == "float64" and df["cl_stable"].dtype == "bool"
    assert (df["pm_deg"] >= 30).all() and (df["gm_low_db"] >= 6).all()
    pl_df = pl.read_parquet(p["margins"])
    assert pl_df.schema["gm_low_db"] == pl.Float64 and pl_df.height == 2


def test_modes_and_response_tables():
    p = run()
    modes = pl.read_parquet(p["modes"])
    assert set(modes["class"]) <= {"gain_stabilized", "phase_stabilized", "unstabilized", "not_coupled"}
    assert modes.filter(pl.col("class") != "not_coupled").height == 4
    resp = pl.read_parquet(p["response"])
    assert resp.columns == ["condition", "loop", "freq_hz", "gain_db", "phase_deg"]
    per_loop = resp.group_by("loop").len()
    assert per_loop["len"].min() >= 2000
