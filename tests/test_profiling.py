"""Specification of the generation profile (cdci_gen.profiling, ``cdci-gen generate --profile``).

Self time per pass: a pass entered inside another is charged to itself
only, so the passes add up to the whole; without a current profile marking
a pass does nothing; the CLI prints the table after the report and writes
the same predictor as without it.
"""

from __future__ import annotations

import time

from cdci_gen.cli import main
from cdci_gen.profiling import Profile, profiled, rate, timed


def _spin(seconds: float) -> None:
    end = time.process_time() + seconds
    while time.process_time() < end:
        pass


def test_a_nested_pass_is_charged_to_itself_only():
    profile = Profile()
    with profiled(profile):
        start = time.process_time()
        with timed("outer"):
            _spin(0.02)
            with timed("inner"):
                _spin(0.05)
            _spin(0.02)
        whole = time.process_time() - start
    assert 0.05 <= profile.seconds["inner"] < 0.05 + 0.02
    assert 0.04 <= profile.seconds["outer"] < 0.04 + 0.02
    assert sum(profile.seconds.values()) <= whole
    assert profile.calls == {"outer": 1, "inner": 1}


def test_a_rate_counts_its_nested_passes_too():
    profile = Profile()
    with profiled(profile), rate("dx/dt"), timed("strategy a"):
        _spin(0.03)
    assert profile.rates["dx/dt"] >= profile.seconds["strategy a"] >= 0.03


def test_without_a_current_profile_nothing_is_recorded():
    profile = Profile()
    with timed("pass"), rate("dx/dt"):
        pass
    assert profile.seconds == {} and profile.rates == {}


def test_the_table_lists_the_costliest_pass_first_and_the_total():
    profile = Profile(seconds={"a": 1.0, "b": 3.0}, calls={"a": 2, "b": 1})
    lines = profile.table()
    assert lines[1].split()[:2] == ["b", "3.00"] and lines[2].split()[:2] == ["a", "1.00"]
    assert lines[-1].split() == ["total", "4.00"]


def test_generate_profile_prints_the_passes_and_writes_the_same_predictor(tmp_path, capsys):
    plain, profiled_out = tmp_path / "plain", tmp_path / "profiled"
    assert main(["generate", "railway", "--out", str(plain)]) == 0
    capsys.readouterr()
    assert main(["generate", "railway", "--out", str(profiled_out), "--profile"]) == 0
    out = capsys.readouterr().out
    table = out[out.index("profile: CPU seconds per pass") :]
    for name in ("model file", "strategy monotone", "emit", "total", "dv/dt"):
        assert name in table
    assert (plain / "railway.py").read_bytes() == (profiled_out / "railway.py").read_bytes()
