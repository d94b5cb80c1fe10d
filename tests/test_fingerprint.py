"""The output fingerprints (agents.measuring.fingerprint): the same outputs give the same
line, and one bit of difference gives another."""

from __future__ import annotations

import numpy as np

from agents.measuring import fingerprint


def test_a_digest_sees_one_bit_and_the_dtype():
    a = np.linspace(0.0, 1.0, 7)
    b = a.copy()
    b[3] = np.nextafter(b[3], 2.0)
    assert fingerprint._digest(a) == fingerprint._digest(a.copy())
    assert fingerprint._digest(a) != fingerprint._digest(b)
    assert fingerprint._digest(a) != fingerprint._digest(a.astype(np.float32))
    assert fingerprint._digest([1, {"x": 2.0}]) == fingerprint._digest([1, {"x": 2.0}])


def test_the_env_areas_are_the_same_run_after_run():
    assert fingerprint._pettingzoo() == fingerprint._pettingzoo()
    assert fingerprint._batched() == fingerprint._batched()
