"""``gluedose whatif``: the current loop replayed on the identified twin gives what was recorded,
and the proposed controller's predicted IAE is what the change then gives on the twin.

Two lockstep runs of plant-scale-noisy at a period of 0.1 s, 720 s each: A with ``improved``
(the history), B with ``pi-simc`` (the change applied). The twin's disturbance and noise are
functions of plant time, so B's last 8 minutes see what A's did.
"""

from __future__ import annotations

import asyncio
import json

import numpy as np
import pytest

from gluedose.cli.__main__ import main
from gluedose.experiments.whatif import measures
from gluedose.historian import open_reader
from gluedose.runtime import build_settings, run_async

DURATION = 720.0
MINUTES = 8.0


def _run(tmp_path, kind):
    s = build_settings("plant-scale-noisy", controller=kind, clock="lockstep", period=0.1,
                       duration=DURATION, out=str(tmp_path / kind))
    asyncio.run(run_async(s, asyncio.Event()))
    return s.out / "history.sqlite"


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("whatif")
    return _run(tmp, "improved"), _run(tmp, "pi-simc"), tmp


def _recorded(db, t_from):
    r = open_reader(db)
    try:
        chunks = list(r.samples(1, "flow", t_from, None))
    finally:
        r.close()
    col = {n: np.concatenate([c.column(n) for c in chunks]) for n in ("sp", "pv", "cv_applied")}
    return col["sp"], col["pv"], col["cv_applied"]


def test_the_proposed_iae_is_what_the_change_gives_on_the_twin(runs, capsys):
    hist, applied, tmp = runs
    out = tmp / "w"
    assert main(["whatif", str(hist), "--controller", "pi-simc", "--minutes", str(MINUTES),
                 "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "proposed (pi-simc)" in text
    res = json.loads((out / "whatif.json").read_text())
    t0 = res["span_s"][0]
    # the replay of the current loop gives the recorded IAE
    assert res["current"]["iae"] == pytest.approx(res["recorded"]["iae"], rel=0.05)
    # what pi-simc then does on the twin over the same compared span
    n_cmp = round((res["span_s"][1] - t0) / res["period_s"]) + 1
    sp, pv, ua = _recorded(applied, t0)
    sp, pv, ua = sp[-n_cmp:], pv[-n_cmp:], ua[-n_cmp:]
    skip = n_cmp - res["compared_samples"]
    got = measures(sp[skip:], pv[skip:], ua[skip:], res["period_s"])
    assert res["proposed"]["iae"] == pytest.approx(got.iae, rel=0.05)


@pytest.mark.parametrize(("args", "what"), [
    (["--controller", "no-such"], "no-such"),
    (["--controller", "pi-simc", "--set", "kp"], "--set 'kp': expected KEY=VALUE"),
    (["--controller", "pi-simc", "--minutes", "-1"], "--minutes must be a positive number"),
    (["--controller", "pi-simc", "--run", "7"], "no run 7"),
])
def test_a_wrong_whatif_input_is_one_line(runs, capsys, args, what):
    hist, _, _ = runs
    assert main(["whatif", str(hist), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert what in err
    assert "\n" not in err
