"""The truncated-normal reference the Rust test compares with is mpmath's."""
import json
import pathlib

import mpmath as mp

import truncnorm_reference as ref

ROOT = pathlib.Path(__file__).resolve().parents[2]


def test_reference_json_is_what_mpmath_gives():
    stored = json.loads((ROOT / "tests/reference/truncated_normal_mpmath.json").read_text())
    fresh = ref.cases()
    assert len(stored["cases"]) == len(fresh) == len(ref.BOUNDS) * len(ref.US)
    for s, f in zip(stored["cases"], fresh):
        assert (s["lower"], s["upper"], s["u_text"]) == (f["lower"], f["upper"], f["u_text"])
        assert abs(mp.mpf(s["z"]) - mp.mpf(f["z"])) <= mp.mpf("1e-25") * max(1, abs(mp.mpf(f["z"])))
