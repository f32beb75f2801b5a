"""A dataset knows which run it holds, is checked when opened, renders its report from
Python, and `Study.evaluate(i, dataset=ds)` is that dataset's sample i (not sample i of
a run of the file's N)."""
import os
import subprocess
import xml.etree.ElementTree as ET

import numpy as np
import pyarrow as pa
import pytest

import flexmc

BIN = os.environ.get("FLEXMC_BIN", "target/release/flexmc")
STUDY = "dispersions/greensite-maxq.toml"


@pytest.fixture(scope="module")
def run20(tmp_path_factory):
    out = tmp_path_factory.mktemp("id") / "ds"
    r = subprocess.run([BIN, "run", STUDY, "--samples", "20", "--seed", "5", "--out", str(out)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return out


def test_opening_what_is_no_dataset_raises_input_error(tmp_path):
    with pytest.raises(flexmc.InputError):
        flexmc.open_dataset("/nonexistent/flexmc-dataset")
    with pytest.raises(flexmc.InputError):
        flexmc.open_dataset(str(tmp_path))  # an empty directory


def test_identity_names_the_run(run20):
    ds = flexmc.open_dataset(run20)
    st = flexmc.Study.load(STUDY)
    i = ds.identity
    assert (i.samples, i.seed, i.complete_samples, i.total_samples) == (20, 5, 21, 21)
    assert i.study == st.name and i.study_hash == st._s.study_hash
    assert i.flexmc_version == flexmc.__version__
    assert "N = 20" in repr(ds) and "seed 5" in repr(ds)


def test_evaluate_with_the_dataset_is_its_sample(run20):
    """Sample 7 of the 20-sample run: its recorded draws and margins, exactly; the
    file's N (1000) gives other draws (the Latin hypercube's strata depend on N)."""
    ds = flexmc.open_dataset(run20)
    st = flexmc.Study.load(STUDY)
    s = st.evaluate(7, dataset=ds)
    row = ds.samples().to_pandas().set_index("sample_id").loc[7]
    for k, x in s.draws.items():
        assert row[k] == x, k
    (re,) = ds.rerun([7])
    (m,) = s.margins.values()
    assert m.margins.replace_schema_metadata(None).equals(re.margins.margins.replace_schema_metadata(None))
    other = st.evaluate(7)
    assert any(other.draws[k] != x for k, x in s.draws.items())
    with pytest.raises(flexmc.InputError, match="contradicts"):
        st.evaluate(7, samples=1000, dataset=ds)
    with pytest.raises(flexmc.InputError, match="another study"):
        flexmc.Study.load("dispersions/greensite-maxq-tuned.toml").evaluate(1, dataset=ds)


def test_bad_sample_ids_raise_input_error():
    st = flexmc.Study.load(STUDY)
    for bad in (-1, 2.5, True):
        with pytest.raises(flexmc.InputError, match="sample_id"):
            st.evaluate(bad)
    with pytest.raises(flexmc.InputError, match="seed"):
        st.evaluate(1, seed=-3)


def test_report_from_python_is_the_cli_page(run20, tmp_path):
    ds = flexmc.open_dataset(run20)
    page = ds.report(tmp_path / "py.html")
    r = subprocess.run([BIN, "report", str(run20), "--out", str(tmp_path / "cli.html")],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    ids = lambda p: [s.get("id") for s in ET.parse(p).getroot().iter("{http://www.w3.org/2000/svg}svg")]
    assert ids(page) == ids(tmp_path / "cli.html") and len(ids(page)) > 3
    assert not list(tmp_path.glob("*.partial"))
    with pytest.raises(flexmc.InputError, match="max_curves"):
        ds.report(tmp_path / "x.html", max_curves=0)
    assert not (tmp_path / "x.html").exists()


def test_progress_without_tqdm_is_a_plain_line(tmp_path, monkeypatch, capsys):
    """With tqdm missing (an import that fails), `progress=True` still shows progress:
    one line on stderr ending at N/N samples (before: nothing at all)."""
    import sys
    monkeypatch.setitem(sys.modules, "tqdm.auto", None)
    monkeypatch.setitem(sys.modules, "tqdm", None)
    st = flexmc.Study.load(STUDY)
    st.run(str(tmp_path / "p"), samples=40, progress=True)
    err = capsys.readouterr().err
    assert "flexmc: 41/41 samples (100 %)" in err, err


def test_bad_run_arguments_raise_input_error(tmp_path):
    """samples=0 (the sampler's refusal, behind the run) and a negative N or seed are
    bad input: InputError, naming the argument (before: FlexmcError and OverflowError)."""
    st = flexmc.Study.load(STUDY)
    with pytest.raises(flexmc.InputError, match="samples"):
        st.run(str(tmp_path / "a"), samples=0, progress=False)
    for kw in (dict(samples=-1), dict(seed=-2), dict(samples=2.5)):
        with pytest.raises(flexmc.InputError, match=next(iter(kw))):
            st.run(str(tmp_path / "b"), progress=False, **kw)
