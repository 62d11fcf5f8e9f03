"""gluedose tune: seeded, constrained, robust scoring by the worst plant, clean CLI errors."""

import json
import math
import tomllib

import pytest

from gluedose.cli.__main__ import main
from gluedose.experiments.tune import (
    DESIGN_PARAMETERS,
    INFEASIBLE,
    Constraint,
    _score,
    default_space,
    parse_constraint,
    parse_space,
    search_space,
    tune,
)
from gluedose.simulation import controller_for, load_scenario, parse_scenario

SHORT = """
name = "short"
[run]
dt = 0.01
duration = 100.0
[plant]
num = [0.01578]
den = [1.0, 0.276, 0.01578]
dead_time = 3.73
[actuator]
u_min = -15.0
u_max = 35.0
[reference]
shape = "step"
high = 10.0
"""


@pytest.fixture
def short(tmp_path):
    path = tmp_path / "short.toml"
    path.write_text(SHORT)
    return path


def _row(iae, overshoot, verdict="stable"):
    return {"iae": iae, "overshoot_pct": overshoot, "verdict": verdict}


def test_robust_score_is_the_worst_plant_and_feasible_ranks_first():
    c = [Constraint("overshoot_pct", "<=", 1.0)]
    score, ok, obj, worst = _score([_row(500, 0.2), _row(650, 0.9), _row(600, 0.5)], "iae", c)
    assert (score, ok, obj, worst["overshoot_pct"]) == (650, True, 650, 0.9)
    bad, ok_bad, _, _ = _score([_row(400, 0.2), _row(410, 1.5)], "iae", c)
    assert not ok_bad
    assert bad == pytest.approx(INFEASIBLE + 0.5)
    assert bad > score
    unstable, ok_u, _, _ = _score([_row(400, 0.2, "limit-cycle")], "iae", c)
    assert not ok_u
    assert unstable > score


def test_constraint_parsing():
    assert parse_constraint("overshoot_pct<=1") == Constraint("overshoot_pct", "<=", 1.0)
    assert parse_constraint(" tv_u >= 2.5e2 ") == Constraint("tv_u", ">=", 250.0)
    assert math.isinf(Constraint("iae", "<=", 1.0).violation(None))


def test_tune_is_seeded_and_honours_the_constraint(short):
    sc = load_scenario(short)
    runs = [tune(sc, "pid-2dof", constraints=[parse_constraint("overshoot_pct<=2")],
                 budget=12, seed=3, popsize=1, workers=1) for _ in range(2)]
    a, b = ([(t.params, t.score) for t in r.trials] for r in runs)
    assert a == b
    assert len(runs[0].trials) == 12
    best = runs[0].best
    assert best.feasible
    assert best.metrics["overshoot_pct"] <= 2.0
    assert best.score == min(t.score for t in runs[0].trials)


def test_cli_writes_tune_json_best_toml_and_convergence(short, tmp_path, capsys):
    out = tmp_path / "out"
    rc = main(["tune", str(short), "--controller", "pid-2dof", "--budget", "6", "--workers", "1",
               "--constraint", "overshoot_pct<=5", "--space", "b=0:1", "--out", str(out)])
    assert rc == 0
    doc = json.loads((out / "tune.json").read_text())
    assert doc["evaluations"] == len(doc["trials"]) == 6
    assert doc["constraints"] == ["overshoot_pct<=5"]
    assert {"params", "metrics", "score", "feasible"} <= set(doc["trials"][0])
    table = tomllib.loads((out / "best.toml").read_text())
    assert table["controller"]["kind"] == "pid-2dof"
    assert table["controller"]["b"] == doc["best"]["params"]["b"]
    sc = parse_scenario({**tomllib.loads(SHORT), **table}, "best.toml")
    controller_for(sc)  # the table is ready for a scenario
    assert (out / "convergence.png").stat().st_size > 5_000
    assert "6 candidates" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--constraint", "overshoot_pct<1"], "expected METRIC<=VALUE"),
        (["--constraint", "overshot<=1"], "unknown metric 'overshot'"),
        (["--constraint", "iae<=nan"], "must be finite"),
        (["--objective", "mse"], "--objective 'mse'"),
        (["--space", "b=1:0"], "need finite LO < HI"),
        (["--space", "nope=0:1"], "unknown key(s) ['nope']"),
    ],
)
def test_bad_flags_exit_2_with_one_line_and_write_nothing(short, tmp_path, capsys, flags,
                                                         message):
    out = tmp_path / "never"
    rc = main(["tune", str(short), "--controller", "pid-2dof", "--budget", "2", *flags,
               "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2
    assert message in err
    assert err.count("\n") == 1
    assert not out.exists()


TUNABLE = ("pi-simc", "pid-simc", "smith-pi", "adrc", "improved", "mpc", "paper-compound",
           "constant", "pid-2dof", "fsp-pi")


@pytest.mark.parametrize("kind", TUNABLE)
def test_every_kind_tunes_without_space_from_its_design_rules(short, kind):
    sc = load_scenario(short)
    space = default_space(sc, kind)
    assert space
    designed = controller_for(sc, kind).parameters
    for d in space:
        if (kind, d.name) in {(k, n) for k, pairs in DESIGN_PARAMETERS.items() for n, _ in pairs}:
            key = dict(DESIGN_PARAMETERS[kind])[d.name]
            # the decade centred on the design value, on a log axis
            assert d.log
            assert math.sqrt(d.lo * d.hi) == pytest.approx(designed[key], rel=1e-12)
            assert d.hi / d.lo == pytest.approx(10.0, rel=1e-12)
    res = tune(sc, kind, budget=2, seed=0, popsize=1, workers=1)
    assert len(res.trials) == 2
    for t in res.trials:
        assert all(d.lo <= t.params[d.name] <= d.hi for d in space)


def test_pi_simc_space_is_the_decade_around_simc_and_space_still_overrides(short):
    sc = load_scenario(short)
    kc = controller_for(sc, "pi-simc").parameters["Kc"]
    space = {d.name: d for d in search_space("pi-simc", (), sc)}
    assert set(space) == {"kc", "tau_i"}
    decade = (kc / math.sqrt(10), kc * math.sqrt(10))
    assert (space["kc"].lo, space["kc"].hi) == pytest.approx(decade)
    mine = search_space("pi-simc", [parse_space("kc=0.5:2")], sc)
    assert (mine[0].name, mine[0].lo, mine[0].hi) == ("kc", 0.5, 2.0)


def test_cli_tunes_pi_simc_without_space(short, tmp_path, capsys):
    out = tmp_path / "pi"
    assert main(["tune", str(short), "--controller", "pi-simc", "--budget", "2", "--workers", "1",
                 "--out", str(out)]) == 0
    doc = json.loads((out / "tune.json").read_text())
    assert [d["name"] for d in doc["space"]] == ["kc", "tau_i"]
    assert "2 candidates of pi-simc" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("kind", "flags", "message"),
    [
        ("pi-simc", ["--space", "kc=2:1"], "need finite LO < HI"),
        ("pi-simc", ["--space", "kc=0:1:log"], "LO > 0 on a log axis"),
        ("pi-simc", ["--space", "kc"], "expected NAME=LO:HI"),
        ("pi-simc", ["--space", "gain=0.1:1"], "unknown key(s) ['gain']"),
        ("nope", [], "nope"),
    ],
)
def test_a_bad_space_or_kind_is_refused_in_one_line(short, tmp_path, capsys, kind, flags,
                                                    message):
    out = tmp_path / "never"
    assert main(["tune", str(short), "--controller", kind, *flags, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err
    assert err.count("\n") == 1
    assert not out.exists()
