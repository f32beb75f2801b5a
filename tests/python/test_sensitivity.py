"""What drives a dataset's margins and failures, from Python: the failure drivers'
Kolmogorov-Smirnov distances equal scipy's two-sample statistic on the failed and
passed samples as pandas selects them from the tables, and the sensitivity table's
Spearman correlations equal scipy's."""
import os
import subprocess
import tempfile

import numpy as np
import pandas as pd
from scipy import stats

import flexmc

BIN = os.environ.get("FLEXMC_BIN", "target/release/flexmc")


def greensite(n):
    out = os.path.join(tempfile.mkdtemp(), "ds")
    subprocess.run([BIN, "run", "dispersions/greensite-maxq.toml", "--samples", str(n), "--out", out],
                   check=True, capture_output=True)
    return flexmc.open_dataset(out)


def test_failure_drivers_are_scipys_ks_statistic_on_the_failed_and_passed_samples():
    ds = greensite(600)
    drivers = ds.failure_drivers().to_pandas()
    verdicts = ds.check().to_pandas().set_index("requirement")
    samples = ds.samples().to_pandas().set_index("sample_id")
    margins = ds.margins().to_pandas()
    margins = margins[margins.sample_id > 0]
    assert len(drivers) > 0
    for req, d in drivers.groupby("requirement"):
        v = verdicts.loc[req]
        worst = margins.groupby("sample_id")[v.metric].agg("max" if v.comparator == "<=" else "min").dropna()
        failed = worst > v.limit if v.comparator == "<=" else worst < v.limit
        assert d.failed.iloc[0] == failed.sum() and d.passed.iloc[0] == (~failed).sum()
        for _, row in d.iterrows():
            x = samples.loc[worst.index, row.parameter]
            ks = stats.ks_2samp(x[failed.values], x[~failed.values])
            assert abs(row.distance - ks.statistic) < 1e-12, (req, row.parameter)
            assert row.significant == (row.distance > row.threshold)
        # Sorted by distance, and a significant driver is one scipy finds at 5 % with
        # Bonferroni too.
        assert list(d.distance) == sorted(d.distance, reverse=True)
        k = d.parameter.nunique()
        top = d.iloc[0]
        x = samples.loc[worst.index, top.parameter]
        assert top.significant == (stats.ks_2samp(x[failed.values], x[~failed.values]).pvalue < 0.05 / k)


def test_sensitivity_table_has_every_parameter_and_scipys_spearman():
    ds = greensite(300)
    t = ds.sensitivity(metrics=["pm_deg"]).to_pandas()
    samples = ds.samples().to_pandas().set_index("sample_id")
    params = [c for c in samples.columns if samples[c].dtype == np.float64]
    margins = ds.margins().to_pandas()
    assert set(t.method) == {"given_data"}
    for lp, g in t.groupby("loop"):
        assert sorted(g.parameter) == sorted(params)
        assert (g.first_lo <= g["first"]).all() and (g["first"] <= g.first_hi).all()
        assert g.total.isna().all() and ((g.p_value >= 0) & (g.p_value <= 1)).all()
        m = margins[(margins.loop == lp) & (margins.sample_id > 0)].set_index("sample_id").pm_deg
        for _, row in g.iterrows():
            rho = stats.spearmanr(samples.loc[m.index, row.parameter], m).statistic
            assert abs(row.rho - rho) < 1e-12, (lp, row.parameter)
