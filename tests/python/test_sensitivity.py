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


def test_sensitivity_over_flight_time_has_each_times_spearman():
    """A flight study's sensitivity at each flight time: the ascent at five times,
    every parameter at each, and Spearman's rho per time equal to scipy's on the
    margins rows of that time."""
    d = tempfile.mkdtemp()
    text = open("dispersions/heavy-lift-ascent.toml").read()
    flight = os.path.abspath("dispersions/vehicles/heavy-lift-ascent/flight.toml")
    text = text.replace('flight = "vehicles/heavy-lift-ascent/flight.toml"', f'flight = "{flight}"')
    text = text.replace('times_s = "0:1:160"', 'times_s = "0:40:160"')
    study = os.path.join(d, "ascent.toml")
    open(study, "w").write(text)
    out = os.path.join(d, "ds")
    subprocess.run([BIN, "run", study, "--samples", "12", "--out", out], check=True, capture_output=True)
    ds = flexmc.open_dataset(out)
    t = ds.sensitivity_over_time("pitch", "pm_deg").to_pandas()
    samples = ds.samples().to_pandas().set_index("sample_id")
    params = [c for c in samples.columns if samples[c].dtype == np.float64]
    margins = ds.margins().to_pandas()
    assert sorted(t.t_s.unique()) == [0.0, 40.0, 80.0, 120.0, 160.0]
    for ts, g in t.groupby("t_s"):
        assert sorted(g.parameter) == sorted(params)
        m = margins[(margins.loop == "pitch") & (margins.sample_id > 0) & (margins.t_s == ts)].set_index("sample_id").pm_deg
        for _, row in g.iterrows():
            x = samples.loc[m.index, row.parameter]
            if x.nunique() < 2:
                continue
            rho = stats.spearmanr(x, m).statistic
            assert abs(row.rho - rho) < 1e-12, (ts, row.parameter)


def test_rare_event_equals_the_cli_and_returns_every_level():
    """Study.rare_event is flexmc rare-event: the same estimate for the same seed, a
    levels table whose probabilities multiply to it, and every point with its level."""
    st = flexmc.Study.load("dispersions/greensite-maxq.toml")
    r = st.rare_event("closed loop stable", per_level=500, seed=4)
    out = subprocess.run([BIN, "rare-event", "dispersions/greensite-maxq.toml", "--requirement", "closed loop stable",
                          "--per-level", "500", "--seed", "4"], check=True, capture_output=True, text=True).stdout
    cli_p = float(out.splitlines()[0].split(": ")[1].split(",")[0])
    assert abs(cli_p / r.probability - 1) < 1e-4, (cli_p, r.probability)
    levels = r.levels.to_pandas()
    assert abs(np.prod(levels.probability) - r.probability) < 1e-15
    points = r.points.to_pandas()
    assert len(points) == 500 * len(levels) and set(points.level) == set(range(len(levels)))
    assert r.reached and r.interval[0] < r.probability < r.interval[1]


def test_a_subset_study_runs_from_python_into_a_dataset_that_check_and_pandas_read():
    """scheme = "subset" from Python: Study.run writes the levels (a level column, σ
    coordinates), Dataset.check judges the estimate (the same as the CLI's check of the
    dataset), and the estimate equals Study.rare_event's at the same seed and N."""
    d = tempfile.mkdtemp()
    out = os.path.join(d, "ds")
    st = flexmc.Study.load("dispersions/greensite-maxq-subset.toml")
    st.run(out=out, samples=200)
    ds = flexmc.open_dataset(out)
    v = ds.check().to_pandas()
    assert list(v.requirement) == ["rigid phase margin 30.5"]
    p = float(v.subset_probability[0])
    r = st.rare_event("rigid phase margin 30.5", per_level=200, seed=20261224, max_levels=8)
    assert p == r.probability and float(v.subset_cov[0]) == r.cov
    samples = pd.read_parquet(os.path.join(out, "samples"))
    levels = int(v.subset_levels[0])
    assert len(samples) == 1 + 200 * levels
    dispersed = samples[samples.sample_id > 0]
    assert (dispersed.level == (dispersed.sample_id - 1) // 200).all()
    sigma = [c for c in samples.columns if c.endswith("#sigma")]
    assert len(sigma) == 13 and dispersed[sigma].notna().all().all()
    cli = subprocess.run([BIN, "check", out], capture_output=True, text=True).stdout
    cli_p = float(cli.split("P(fail) ")[1].split(",")[0])
    assert abs(cli_p / p - 1) < 1e-4, cli


def test_a_subset_studys_chain_states_are_not_evaluated_by_id():
    """Study.evaluate(i) of a subset study would draw from sample i's stream, which is
    not the dataset's point i: refused as an input error (the nominal still works)."""
    st = flexmc.Study.load("dispersions/greensite-maxq-subset.toml")
    assert st.evaluate(0).status == "ok"
    try:
        st.evaluate(5)
    except flexmc.InputError as e:
        assert "Dataset.rerun" in str(e)
    else:
        raise AssertionError("evaluate(5) of a subset study was not refused")
