"""Coverage campaigns: the laws fail at their stated rate, the verdicts catch overclaims.

End to end on the railway (docs/coverage.md): the selection-aware rule's
claims hold at per-reading risk 1e-2 under all four error laws; the paper's
rule overclaims on the accelerometers (the narrowest pair union) and the
test says so with p < 1e-3; an overconfident configuration (windows half
their calibrated width) is caught. The tallies do not depend on how the
campaign is cut or where it runs.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import binomtest

from cdci_gen.cli import main
from cdci_gen.coverage import LAWS, Campaign, Count, run_campaign, runs_needed
from cdci_gen.coverage import campaign as campaign_module
from cdci_gen.coverage.laws import draw_errors, miss_probability
from cdci_gen.coverage.setup import scaled_objectives
from cdci_gen.coverage.statistics import Tally, test_claims
from cdci_gen.errors import InputFileError, ScenarioError

UNICYCLE = str(Path(__file__).parent / "fixtures" / "unicycle_rates.py")


@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize("risk", [0.01, 0.2], ids=["risk-0.01", "risk-0.2"])
def test_each_law_misses_its_window_at_exactly_the_stated_risk(law, risk):
    half = 0.5
    assert miss_probability(law, half, risk) == pytest.approx(risk, rel=1e-9)
    draws = 400_000
    errors = draw_errors(np.random.default_rng(1), law, half, risk, draws)
    misses = int(np.count_nonzero(np.abs(errors) > half))
    test = binomtest(misses, draws, risk)
    assert test.pvalue > 1e-4, (misses / draws, risk)
    if law == "skew":
        assert (errors >= -half).all()  # every failure on one side


@pytest.mark.parametrize(
    ("risk", "expected"),
    [
        pytest.param(1e-4, {"p": 0.9999, "alpha": 0.9998, "acceleration": 0.999999}, id="study"),
        pytest.param(1e-2, {"p": 0.99, "alpha": 0.9859, "acceleration": 0.999}, id="1e-2"),
    ],
)
def test_objectives_move_with_the_sensor_risk(risk, expected):
    study = {"p": 0.9999, "alpha": 0.9998, "acceleration": 0.999999}
    assert scaled_objectives(study, 1e-4, risk) == expected


def test_the_claim_test_flags_excess_misses_only():
    assert not test_claims("q", Count(10_000, 100, 100.0)).overclaimed
    assert not test_claims("q", Count(10_000, 0, 100.0)).overclaimed
    verdict = test_claims("q", Count(10_000, 150, 100.0))
    assert verdict.overclaimed and verdict.p_value < 1e-3 and verdict.ratio == 1.5


def test_rare_risks_need_many_runs():
    # a two-fold overclaim of a 1e-4 risk over 601-instant runs
    assert 300 <= runs_needed(1e-4) <= 1500
    assert runs_needed(1e-6) == pytest.approx(100 * runs_needed(1e-4), rel=0.02)


@pytest.mark.parametrize("law", LAWS)
def test_the_aware_rule_delivers_its_claims_under_every_law(law):
    report = run_campaign(Campaign("railway", runs=20, law=law, duration=300.0))
    assert report.met, report.table()
    p = report.quantities[0]
    assert p.name == "p" and p.expected > 50  # misses are observable at this risk
    assert p.misses > 0.5 * p.expected  # the claim is tight, not vacuous


def test_the_paper_rule_overclaims_on_the_accelerometers():
    # Acceleration objective at R^2: the paper picks the narrowest pair union,
    # which fails when its two readings fail on the same side (the skew law).
    campaign = Campaign(
        "railway", runs=20, law="skew", risk=0.05, duration=300.0, correction="paper",
        objectives=(("acceleration", 1 - 0.05**2),),
    )
    report = run_campaign(campaign)
    # its risks depend on the data: the runs leave the lockstep as they part, rerun alone
    assert report.as_dict()["lockstep"] and report.tally.detached > 0
    acceleration = report.quantities[3]
    assert acceleration.name == "acceleration"
    assert acceleration.overclaimed and acceleration.p_value < 1e-3, report.table()
    assert not report.met
    aware = run_campaign(Campaign(**{**campaign.__dict__, "correction": "aware"}))
    assert aware.met, aware.table()


def test_an_overconfident_configuration_is_caught():
    report = run_campaign(Campaign("railway", runs=8, law="gaussian", duration=120.0, narrow=0.5))
    assert not report.met
    assert report.quantities[0].overclaimed and report.quantities[0].p_value < 1e-10


def _totals(tally):
    return {
        table: {key: (c.instants, c.misses) for key, c in getattr(tally, table).items()}
        for table in ("quantities", "expressions", "bins")
    }


@pytest.mark.parametrize("labels", [None, ("a",), ("a", "b", "c")])
def test_a_risk_shared_by_every_instant_tallies_as_that_risk_repeated(labels):
    """A lockstep instant's one risk (0-d) counts as the same risk given per instant."""
    rng = np.random.default_rng(3)
    shared, repeated = Tally(), Tally()
    for risk in (0.01, 0.013, 0.5):
        miss = rng.uniform(size=97) < 0.3
        codes = None if labels is None else rng.integers(0, len(labels), 97)
        shared.add_group("q", miss, np.float64(risk), labels, codes)
        repeated.add_group("q", miss, np.full(97, risk), labels, codes)
    for table in ("quantities", "expressions", "bins"):
        mine, theirs = getattr(shared, table), getattr(repeated, table)
        assert mine.keys() == theirs.keys()
        for key, count in mine.items():
            assert (count.instants, count.misses) == (theirs[key].instants, theirs[key].misses)
            assert count.expected == pytest.approx(theirs[key].expected, rel=1e-13)


def test_lockstep_chunking_and_the_loop_give_the_same_tallies(monkeypatch):
    # windows a fifth of their calibrated width: some runs leave the lockstep, several
    # at one instant (rerun in a lockstep of their own, tallied from that instant on,
    # however few: LOCKSTEP_FROM 2)
    from cdci_gen.observer.lockstep import LockstepObserver

    monkeypatch.setattr(campaign_module, "LOCKSTEP_FROM", 2)
    base = Campaign("railway", runs=12, law="gaussian", risk=0.2, duration=30.0, narrow=0.2)
    runs = []
    lockstep = LockstepObserver.run

    def counted(self, log, **options):
        runs.append(log.runs)
        return lockstep(self, log, **options)

    monkeypatch.setattr(LockstepObserver, "run", counted)
    one = run_campaign(base)
    assert one.tally.detached > 0  # the detached runs' path is exercised
    assert len(runs) > 1 and 1 < runs[1] < runs[0]
    cut = run_campaign(Campaign(**{**base.__dict__, "chunk": 5}))
    loop = run_campaign(Campaign(**{**base.__dict__, "lockstep": False}))
    assert _totals(one.tally) == _totals(cut.tally) == _totals(loop.tally)
    for key, count in one.tally.quantities.items():
        assert count.expected == pytest.approx(loop.tally.quantities[key].expected, rel=1e-12)


@pytest.mark.parametrize(
    ("runs", "jobs", "chunk", "sizes"),
    [
        pytest.param(10_000, 2, None, [1000] * 10, id="target-chunks-of-1000"),
        pytest.param(1500, 2, None, [750, 750], id="every-worker-gets-work"),
        pytest.param(7, 1, 3, [3, 3, 1], id="chunk-as-asked"),
    ],
)
def test_the_campaign_is_cut_into_chunks_for_its_workers(runs, jobs, chunk, sizes):
    campaign = Campaign("railway", runs=runs, duration=10.0, chunk=chunk)
    chunks = campaign.chunks(jobs)
    assert [len(c) for c in chunks] == sizes
    assert [r for c in chunks for r in c] == list(range(runs))


def test_the_dask_executor_gives_the_local_result():
    distributed = pytest.importorskip("distributed")
    campaign = Campaign("railway", runs=6, law="student", risk=0.05, duration=60.0, chunk=2)
    local = run_campaign(campaign)
    # Threaded workers in this process (they share its warm setup): a small,
    # fast cluster reached through its scheduler's address like a remote one.
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        dask = run_campaign(campaign, executor="dask", scheduler=cluster.scheduler_address)
    assert dask.as_dict()["quantities"] == local.as_dict()["quantities"]
    assert _totals(dask.tally) == _totals(local.tally)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        pytest.param({"model": "nosuch"}, InputFileError, "built-in", id="unknown-model"),
        pytest.param({"model": "single_track"}, ScenarioError, "no scenario", id="no-scenario"),
        pytest.param({"law": "cauchy"}, ScenarioError, "law", id="bad-law"),
        pytest.param({"risk": 1.5}, ScenarioError, "risk", id="bad-risk"),
        pytest.param({"narrow": 0.0}, ScenarioError, "narrowing", id="bad-narrow"),
        pytest.param({"runs": 0}, ScenarioError, "runs", id="no-runs"),
        pytest.param({"objectives": (("q", 0.9),)}, ScenarioError, "'q'", id="bad-objective"),
    ],
)
def test_bad_campaigns_are_refused_by_name(kwargs, error, match):
    campaign = Campaign(**{"model": "railway", "runs": 2, "duration": 10.0, **kwargs})
    with pytest.raises(error, match=match):
        run_campaign(campaign)


def test_the_command_line_reports_writes_and_exits_by_verdict(tmp_path, capsys):
    out = tmp_path / "report.json"
    plot = tmp_path / "reliability.png"
    args = ["coverage", "railway", "--runs", "4", "--duration", "60", "--risk", "0.05"]
    assert main([*args, "--json", str(out), "--plot", str(plot)]) == 0
    data = json.loads(out.read_text())
    assert data["verdict"] == "met" and set(data["quantities"]) == {
        "p", "v", "alpha", "acceleration"
    }
    assert data["quantities"]["p"]["instants"] == 4 * 61
    assert plot.stat().st_size > 0
    assert main([*args, "--narrow", "0.3"]) == 1
    assert "overclaimed" in capsys.readouterr().out
    assert main([*args, "--objective", "acceleration=2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--objective" in err[0]
    assert not math.isnan(data["quantities"]["p"]["p_value"])


def test_the_command_line_offers_the_librarys_laws_executors_significance_and_chunks():
    from cdci_gen.cli import coverage as cli
    from cdci_gen.coverage.campaign import EXECUTORS, LOCKSTEP_CHUNK, LOOP_CHUNK
    from cdci_gen.coverage.statistics import SIGNIFICANCE

    assert (cli.LAWS, cli.EXECUTORS, cli.SIGNIFICANCE) == (LAWS, EXECUTORS, SIGNIFICANCE)
    assert (cli.LOCKSTEP_CHUNK, cli.LOOP_CHUNK) == (LOCKSTEP_CHUNK, LOOP_CHUNK)


def test_the_default_runs_catch_an_overclaim_by_two_at_the_default_risk():
    from cdci_gen.cli import coverage as cli

    assert runs_needed(1e-2, 2.0) <= runs_needed(1e-2, 1.5) <= cli.DEFAULT_RUNS


def test_building_the_command_line_imports_no_scipy():
    import subprocess
    import sys

    code = (
        "import sys; from cdci_gen.cli import build_parser; build_parser(); "
        "print('scipy' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


@pytest.mark.parametrize(
    ("count", "text"),
    [
        pytest.param(Count(61_600, 2, 616.0), "met, conservative: at most 0.02x the claimed rate",
                     id="far-below-the-claim"),
        pytest.param(Count(6020, 60, 59.59), "met (consistent with the claim)", id="at-the-claim"),
        pytest.param(Count(10_000, 150, 100.0), "overclaimed: 1.5x the expected misses",
                     id="overclaimed"),
    ],
)
def test_a_verdict_says_how_conservative_it_is(count, text):
    from cdci_gen.coverage.campaign import verdict_text

    assert verdict_text(test_claims("q", count)) == text


def test_progress_goes_to_a_log_in_lines_when_stderr_is_no_terminal(capsys):
    assert main(["coverage", "railway", "--runs", "2", "--duration", "20"]) == 0
    err = capsys.readouterr().err.splitlines()
    assert err[0] == "cdci-gen coverage: railway, 2 runs of 20 s in 1 chunk(s) on 1 process(es)"
    assert [line.split(" (")[0] for line in err[1:]] == [
        f"cdci-gen coverage: {10 * k}% of the runs done" for k in range(1, 11)
    ]


@pytest.mark.parametrize("law", ["uniform", "gaussian", "skew"])
def test_a_users_model_is_audited_on_the_truth_simulator(law):
    report = run_campaign(Campaign(UNICYCLE, runs=6, law=law, duration=60.0))
    assert report.met, report.table()
    assert report.as_dict()["lockstep"]
    x = report.quantities[0]
    assert x.name == "x" and x.instants == 6 * 60 and x.expected > 3
    narrow = run_campaign(Campaign(UNICYCLE, runs=6, law=law, duration=60.0, narrow=0.5))
    assert not narrow.met, narrow.table()


def test_on_the_simulator_lockstep_chunks_and_the_loop_give_the_same_tallies():
    base = Campaign(UNICYCLE, runs=6, law="gaussian", risk=0.2, duration=20.0, narrow=0.3)
    one = run_campaign(base)
    cut = run_campaign(Campaign(**{**base.__dict__, "chunk": 4}))
    loop = run_campaign(Campaign(**{**base.__dict__, "lockstep": False}))
    assert _totals(one.tally) == _totals(cut.tally) == _totals(loop.tally)


def test_each_simulated_run_draws_its_own_truth_whatever_the_chunk():
    from cdci_gen.coverage.setup import build_setup

    setup = build_setup(UNICYCLE, duration=10.0)
    whole = setup.sample(3, range(0, 4))
    part = setup.sample(3, range(2, 4))
    assert np.array_equal(whole.truth["x"][:, 2:], part.truth["x"])
    assert np.array_equal(whole.log.lower[:, 2:], part.log.lower)
    assert not np.array_equal(whole.truth["v"][:, 0], whole.truth["v"][:, 1])


@pytest.mark.parametrize("correction, risk, narrow, detached", [
    ("aware", 0.2, 0.3, 0),
    ("intersection", 0.05, 1.0, 1),  # run 1 leaves the group of three; 0, 2, 3 run alone
])
@pytest.mark.parametrize("lockstep_from", [2, campaign_module.LOCKSTEP_FROM])
def test_runs_with_a_silent_sensor_run_in_lockstep_groups_as_one_run_at_a_time(
    tmp_path, monkeypatch, correction, risk, narrow, detached, lockstep_from
):
    # groups of fewer than LOCKSTEP_FROM runs run alone (5: every group here)
    monkeypatch.setattr(campaign_module, "LOCKSTEP_FROM", lockstep_from)
    if lockstep_from > 3:
        detached = 0
    # the wheel reads only while v >= 1 m/s: the runs starting slower have fewer rows
    wheel = 'Sensor("wheel", state="v", rate=1, half_width=0.05)'
    text = Path(UNICYCLE).read_text().replace(
        wheel, wheel[:-1] + ', reads_while={"v": (1.0, np.inf)})')
    model = tmp_path / "unicycle.py"
    model.write_text(text)
    base = Campaign(str(model), runs=6, law="gaussian", risk=risk, duration=20.0,
                    narrow=narrow, correction=correction)
    groups = base.setup().sample(0, range(6)).groups()
    assert [columns.tolist() for columns, _log in groups] == [[0], [1, 4, 5], [2], [3]]
    one = run_campaign(base)
    assert one.tally.detached == detached
    loop = run_campaign(Campaign(**{**base.__dict__, "lockstep": False}))
    assert _totals(one.tally) == _totals(loop.tally)
    assert one.tally.conditions == loop.tally.conditions


@pytest.mark.slow
@pytest.mark.skipif(os.environ.get("CDCI_GEN_SLOW") != "1", reason="set CDCI_GEN_SLOW=1 (~10 s)")
def test_the_car_runs_in_lockstep_groups_as_one_run_at_a_time(monkeypatch):
    # its default scenario (finite memory, the course wrapped and read only at v >= 2 m/s):
    # run 0 starts below 2 m/s, its course silent at first (a group of its own); runs 1-4
    # in lockstep (run 4 left it at the first course reading while the heading started
    # (-pi, pi) wide: two copies met it; none leaves since it starts two periods wide)
    monkeypatch.setattr(campaign_module, "LOCKSTEP_FROM", 2)
    base = Campaign("car", runs=5, duration=1.0)
    one = run_campaign(base)
    assert one.tally.detached == 0
    loop = run_campaign(Campaign(**{**base.__dict__, "lockstep": False}))
    assert _totals(one.tally) == _totals(loop.tally)
    assert one.met, one.table()


def test_an_angle_interval_holds_the_truth_when_it_holds_one_of_its_copies():
    from cdci_gen.coverage.setup import misses

    lower, upper = np.array([3.0, 3.0, 12.5, -1.0]), np.array([3.3, 3.3, 13.0, 1.0])
    # copies 3.24 (in), 3.44 (out), 0.3 + 4 pi = 12.87 (in), 0.5 itself (in)
    truth = np.array([-math.pi + 0.1, -math.pi + 0.3, 0.3, 0.5])
    assert misses(lower, upper, truth, 2 * math.pi).tolist() == [False, True, False, False]
    assert misses(lower, upper, truth).tolist() == [True, True, True, False]


def test_a_wrapped_sensor_runs_in_lockstep_as_one_run_at_a_time():
    # the vessel on the simulator: per-run truths, the compass read in (-pi, pi]
    base = Campaign("vessel", runs=3, law="gaussian", risk=0.2, duration=10.0, narrow=0.3)
    one = run_campaign(base)
    assert one.as_dict()["lockstep"]
    loop = run_campaign(Campaign(**{**base.__dict__, "lockstep": False}))
    assert _totals(one.tally) == _totals(loop.tally)


def test_a_wrapped_sensor_is_scored_modulo_its_period():
    # the vessel's compass reads in (-pi, pi], its heading estimate is unwrapped
    report = run_campaign(Campaign("vessel", runs=2, law="skew", duration=20.0))
    assert report.met, report.table()
    narrow = run_campaign(Campaign("vessel", runs=2, law="skew", duration=20.0, narrow=0.5))
    assert not narrow.met, narrow.table()


def test_a_sensor_without_a_rate_cannot_be_audited(tmp_path):
    text = Path(UNICYCLE).read_text().replace('state="v", rate=1, ', 'state="v", ')
    model = tmp_path / "unicycle.py"
    model.write_text(text)
    with pytest.raises(ScenarioError, match="sensor 'wheel' has no rate="):
        run_campaign(Campaign(str(model), runs=2, duration=10.0))


def test_the_railway_with_a_track_file_runs_on_the_truth_simulator(tmp_path):
    from cdci_gen.studies.railway.track import default_track

    track = tmp_path / "track.csv"
    default_track().write_csv(track)
    out = tmp_path / "report.json"
    args = ["coverage", "railway", "--runs", "2", "--duration", "10", "--json", str(out)]
    assert main([*args, "--table", f"r={track}"]) == 0
    # the simulator reads from t = 1 s; the study's hand-made truth from t = 0
    assert json.loads(out.read_text())["quantities"]["p"]["instants"] == 2 * 10
    assert main(args) == 0
    assert json.loads(out.read_text())["quantities"]["p"]["instants"] == 2 * 11


@pytest.mark.parametrize(("stopped", "status", "said"), [
    pytest.param(2, 1, "claims NOT AUDITED", id="every-run-stopped"),
    pytest.param(1, 0, "claims met", id="one-of-two-stopped"),
])
def test_runs_stopped_by_a_condition_are_said_and_all_stopped_audits_nothing(
    monkeypatch, capsys, stopped, status, said
):
    from cdci_gen.coverage import campaign as module

    real = module.run_campaign

    def with_conditions(*args, **kwargs):
        report = real(*args, **kwargs)
        report.tally.conditions.extend((run, "diverged", 0.5) for run in range(stopped))
        return report

    monkeypatch.setattr(module, "run_campaign", with_conditions)
    assert main(["coverage", "railway", "--runs", "2", "--duration", "10"]) == status
    captured = capsys.readouterr()
    assert captured.out.strip().splitlines()[-1].startswith(said)
    assert (f"{stopped} of 2 runs stopped" in captured.err) == (stopped < 2)


def test_restarts_after_a_divergence_are_scored_and_said(tmp_path, capsys):
    # the vessel's own objectives 1 - 1e-4 against readings at 1e-2: no reading can
    # narrow a box, every run's box escapes near 4.4 s and restarts at t = 5 s
    states = ("x", "y", "psi", "u", "v", "r")
    out = tmp_path / "report.json"
    args = ["coverage", "vessel", "--runs", "2", "--duration", "8", "--json", str(out)]
    for state in states:
        args += ["--objective", f"{state}=0.9999"]
    assert main(args) == 0
    said = capsys.readouterr().out
    assert "2 run(s) restarted from their readings after their box diverged" in said
    report = json.loads(out.read_text())
    assert report["conditions"] == []
    assert sorted(r["run"] for r in report["restarts"]) == [0, 1]
    assert all(4 < r["diverged"] < 5 and r["restarted"] == 5.0 for r in report["restarts"])
    # every 10-Hz instant but those from the divergence (an input row's time, or a
    # reading's) to the restart is scored
    lost = sum(math.floor(round((5.0 - r["diverged"]) * 10, 9)) for r in report["restarts"])
    assert report["quantities"]["psi"]["instants"] == 2 * 80 - lost


def test_a_validated_campaign_observes_with_the_validated_mode(capsys):
    plain = Campaign(model=UNICYCLE, runs=2, duration=5.0, seed=1)
    checked = Campaign(**{**plain.__dict__, "validated": True})
    assert not plain.setup().scenario.validated and checked.setup().scenario.validated
    assert main(["coverage", UNICYCLE, "--runs", "2", "--duration", "5", "--validated"]) in (0, 1)
    assert ", validated;" in capsys.readouterr().out
