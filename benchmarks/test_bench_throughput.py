"""Batch throughput in scenario-steps/s, and the scalar engine against python-control.

* batch: 1000 plant-scale scenarios (seeds and dead times varied) of 40,000 steps each through
  the compiled batch loop on all cores; signal generation and metrics are excluded (timed
  separately by the sweep), compile time excluded (warm-up call first).
* python-control: ``input_output_response`` of the same SIMC PI loop with a 5th-order Padé
  delay on a 100 s grid at dt = 0.01; our scalar engine and the batch loop (200 copies,
  2 threads) on the same loop; the
  ratios are printed and stored in ``extra_info``.
"""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from gluedose.controllers import simc_pi
from gluedose.plants import paper_plant
from gluedose.simulation import load_scenario, simulate
from gluedose.simulation._batch import BatchCase, closed_loop_rows, prepare_chunk

N_SCEN = 1000
KINDS = ["pi-simc", "paper-compound", "improved"]
#: improved runs 75 observers per scenario (≈ 8 µs a sample): 100 scenarios keep the run short
N_SCEN_OF = {"improved": 100}


def _chunk(kind: str, n: int):
    sc = load_scenario("plant-scale-noise")
    cases = [BatchCase(sc.override("run.seed", i), kind, {}) for i in range(n)]
    return prepare_chunk(cases)


def _run_on_two_threads(chunks) -> int:
    """Reset the prepared chunks, run them on two threads, return the steps simulated."""
    for c in chunks:
        c.reset()
    with ThreadPoolExecutor(2) as pool:
        list(pool.map(lambda c: closed_loop_rows(*c.args), chunks))
    return sum(int(c.stop.sum()) for c in chunks)


@pytest.mark.parametrize("kind", KINDS)
def test_batch_throughput(benchmark, kind):
    from gluedose.controllers import controller_kinds

    if kind not in controller_kinds():
        pytest.skip(f"{kind} not registered")
    n_scen = N_SCEN_OF.get(kind, N_SCEN)
    parts = [_chunk(kind, n_scen // 2) for _ in range(2)]
    closed_loop_rows(*_chunk(kind, 1).args)  # compile / load from cache

    steps = benchmark.pedantic(_run_on_two_threads, args=(parts,), rounds=3, iterations=1)
    rate = steps / benchmark.stats.stats.median
    benchmark.extra_info["scenario_steps_per_s"] = rate
    benchmark.extra_info["steps_run"] = steps
    print(f"\n{kind}: {rate:.3g} scenario-steps/s ({steps} steps run of {n_scen * 40000})")


def test_against_python_control(benchmark):
    ct = pytest.importorskip("control")
    model = paper_plant()
    tun = simc_pi(model)
    dt, t_end = 0.01, 100.0
    t = np.arange(0.0, t_end, dt)
    num, den = ct.pade(model.dead_time, 5)
    plant = ct.tf(list(model.num), list(model.den)) * ct.tf(num, den)
    pi = ct.tf([tun.kc * tun.tau_i, tun.kc], [tun.tau_i, 0.0])
    loop = ct.feedback(ct.ss(pi * plant), 1)
    r = np.ones_like(t)
    t0 = time.perf_counter()
    ct.input_output_response(loop, t, r)
    pc_rate = t.size / (time.perf_counter() - t0)

    sc = load_scenario("plant-scale").without_disturbance_and_noise()
    sc = sc.override("run.duration", t_end).override("reference.shape", "step")
    sc = sc.override("actuator.u_min", -1e9).override("actuator.u_max", 1e9)
    simulate(sc, "pi-simc")
    t0 = time.perf_counter()
    simulate(sc, "pi-simc")
    scalar_rate = t.size / (time.perf_counter() - t0)

    cases = [BatchCase(sc.override("run.seed", i), "pi-simc", {}) for i in range(100)]
    chunks = [prepare_chunk(cases), prepare_chunk(cases)]
    closed_loop_rows(*chunks[0].args)

    steps = benchmark.pedantic(_run_on_two_threads, args=(chunks,), rounds=3, iterations=1)
    batch_rate = steps / benchmark.stats.stats.median
    benchmark.extra_info.update(
        python_control_steps_per_s=pc_rate,
        scalar_steps_per_s=scalar_rate,
        batch_steps_per_s=batch_rate,
        scalar_over_python_control=scalar_rate / pc_rate,
        batch_over_python_control=batch_rate / pc_rate,
    )
    print(
        f"\npython-control {pc_rate:.3g} steps/s; scalar engine {scalar_rate:.3g} "
        f"({scalar_rate / pc_rate:.0f}x); batch loop, 2 threads {batch_rate:.3g} "
        f"({batch_rate / pc_rate:.0f}x)"
    )
