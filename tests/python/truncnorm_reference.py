"""High-precision quantiles of the truncated standard normal, by mpmath at 60 digits.

The cases (bounds in standard deviations, probabilities u) are far-tail ones and a
few in the body; the Rust test `truncated_normal_matches_mpmath_to_1e12`
reads the JSON this writes, and `test_truncnorm_reference.py` checks the JSON is what
mpmath gives. Run: python tests/python/truncnorm_reference.py > tests/reference/truncated_normal_mpmath.json
"""
import json

import mpmath as mp

mp.mp.dps = 60

BOUNDS = [(-1.0, 1.0), (0.0, 3.0), (-3.0, 0.5), (2.0, 6.0), (5.0, 5.5), (8.0, 9.0),
          (20.0, 21.0), (38.0, 40.0), (39.9, 40.0), (-40.0, -38.0), (-41.0, -40.0),
          (30.0, 1000.0)]
US = ["1e-12", "1e-6", "0.001", "0.1", "0.5", "0.9", "0.999", "0.999999"]


def upper_tail(z):
    return mp.erfc(z / mp.sqrt(2)) / 2


def lower_tail(z):
    return mp.erfc(-z / mp.sqrt(2)) / 2


def quantile(a, b, u):
    """z with truncated CDF u on [a, b]: Q(a) - Q(z) = u (Q(a) - Q(b)) above the mean,
    Phi(z) - Phi(a) = u (Phi(b) - Phi(a)) otherwise (each the form in which the tail
    probabilities are far from 1, so 60 digits hold them even at 40 sigma)."""
    lo, hi = mp.mpf(a), mp.mpf(b)
    if a > 0:
        qa, qb = upper_tail(lo), upper_tail(hi)
        target = qa - u * (qa - qb)
        below = lambda z: upper_tail(z) > target  # z is below the quantile
    else:
        pa, pb = lower_tail(lo), lower_tail(hi)
        target = pa + u * (pb - pa)
        below = lambda z: lower_tail(z) < target
    # Bisection on a monotone function: slow but sure at any depth of the tail.
    for _ in range(400):
        mid = (lo + hi) / 2
        if below(mid):
            lo = mid
        else:
            hi = mid
    return (lo + hi) / 2


def cases():
    out = []
    for a, b in BOUNDS:
        for u in US:
            z = quantile(mp.mpf(a), mp.mpf(b), mp.mpf(u))
            out.append({"lower": a, "upper": b, "u": float(mp.mpf(u)), "u_text": u,
                        "z": mp.nstr(z, 30)})
    return out


if __name__ == "__main__":
    print(json.dumps({"source": "mpmath 60 digits, bisection on Q(z) = erfc(z/sqrt 2)/2 (a > 0) or Phi(z) = erfc(-z/sqrt 2)/2",
                      "cases": cases()}, indent=1))
