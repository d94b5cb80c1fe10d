""":func:`optional_deps.require`: a dependency that does not import is a skip that names it
outside CI, and a failure under ``CI=true``."""

from __future__ import annotations

import sys

import pytest
from optional_deps import MISSING, in_ci, require


@pytest.mark.parametrize("value", ["true", "TRUE", "1", "yes"])
def test_under_ci_a_missing_dependency_fails_naming_it(monkeypatch, value):
    monkeypatch.setenv("CI", value)
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)  # as if not installed
    with pytest.raises(pytest.fail.Exception, match=r"stable_baselines3 does not import .*"
                       r"CI=true.*pip install 'uav-timewindow\[rl\]'"):
        require("stable_baselines3", "rl")


@pytest.mark.parametrize("value", [None, "", "false", "0"])
def test_outside_ci_a_missing_dependency_skips_naming_it(monkeypatch, value):
    if value is None:
        monkeypatch.delenv("CI", raising=False)
    else:
        monkeypatch.setenv("CI", value)
    monkeypatch.setitem(sys.modules, "ray", None)
    monkeypatch.setattr("optional_deps.MISSING", {})
    assert not in_ci()
    with pytest.raises(pytest.skip.Exception,
                       match=r"ray does not import \(.*\): pip install 'uav-timewindow\[ray\]'"):
        require("ray", "ray")
    import optional_deps

    assert optional_deps.MISSING == {"ray": "ray"}  # named again at the end of the run


def test_an_installed_dependency_is_returned(monkeypatch):
    monkeypatch.setenv("CI", "true")
    assert require("numpy", "test") is sys.modules["numpy"]
    assert "numpy" not in MISSING
