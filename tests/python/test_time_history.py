"""pandas, polars and pyarrow read a `flexmc simulate` time history: float64 columns,
units in the field metadata, the run description in the file metadata."""
import json
import os
import subprocess
import tempfile

import pandas as pd
import polars as pl
import pyarrow.parquet as pq

BIN = os.environ.get("FLEXMC_BIN", "target/release/flexmc")


def test_time_history_reads_back_with_units_and_description():
    out = os.path.join(tempfile.mkdtemp(), "th.parquet")
    subprocess.run(
        [BIN, "simulate", "dispersions/greensite-maxq.toml", "--duration", "2",
         "--input", "wavelet:actuator=engine_pitch,amp_rad=0.001745,freq_hz=1,cycles=1",
         "--gust", "amp_m_s=5,length_s=1,t0_s=0.5", "--out", out],
        check=True, capture_output=True)
    t = pq.read_table(out)
    assert t.num_rows == 201
    assert t.schema.names[0] == "t"
    for name in ["pitch_rad", "q_rad_s", "engine_pitch_rad", "engine_pitch_rate_rad_s",
                 "fuel_z_m", "bend1_pitch_eta", "rg_y_rad_s", "acc_z_m_s2",
                 "engine_pitch_torque_n_m", "pitch_cmd_rad", "gust_z_m_s"]:
        assert str(t.schema.field(name).type) == "double", name
    assert t.schema.field("q_rad_s").metadata[b"unit"] == b"rad/s"
    assert t.schema.field("engine_pitch_torque_n_m").metadata[b"unit"] == b"N m"
    meta = pq.read_metadata(out).metadata
    sim = json.loads(meta[b"simulation"])
    assert sim["duration_s"] == 2.0 and sim["inputs"][0]["type"] == "wavelet"
    assert meta[b"condition"] == b"max-q" and b"integrator_stats" in meta
    df = pd.read_parquet(out)
    assert df["t"].iloc[-1] == 2.0 and df["pitch_rad"].abs().max() > 0
    pl_df = pl.read_parquet(out)
    assert pl_df.schema["q_rad_s"] == pl.Float64
    gust = pl_df.filter((pl.col("t") > 0.99) & (pl.col("t") < 1.01))["gust_z_m_s"][0]
    assert abs(gust - 5.0) < 1e-9  # peak of the 1-cosine at mid-gust
