"""benchmarks/bench_replan.py: when a simulator run counts as complete.

The recorded case is a real run: ``impeller-7bl-xyzac.ngc`` lines 1-4510 at ``G94 F1000``
(``bench_replan.source_part``) on the xyzac-trt sim, T1 50 mm, RUNTIME 402.301 s, line 4507,
0 errors. ``full``: each cutting source tip's distance from the executed tip polyline
(``executed_tip_deviations`` of its 1 ms samples); ``stopped``: the same from the first 90 %
of those samples, as if the sim had stopped there.
"""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("bench_replan", ROOT / "benchmarks" / "bench_replan.py")
br = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(br)

RECORDED = ROOT / "tests" / "data" / "impeller_full_source_f1000_tip_deviations.npz"


@pytest.fixture(scope="module")
def recorded():
    with np.load(RECORDED) as z:
        return {k: z[k].astype(float) for k in z.files}


def test_the_whole_source_run_with_freely_rounded_corners_is_complete(recorded):
    d = recorded["full"]
    # without G64 P LinuxCNC rounds three plunge -> cut corners of operation 3 just past the threshold
    assert d.max() > br.INCOMPLETE_MM and np.count_nonzero(d > br.INCOMPLETE_MM) == 3
    complete, why = br.run_complete(402.301, False, d)
    assert complete, why


def test_a_run_stopped_part_way_is_incomplete(recorded):
    complete, why = br.run_complete(362.0, False, recorded["stopped"])
    assert not complete and "last source tip" in why


def test_a_run_that_misses_more_than_the_allowed_share_of_tips_is_incomplete(recorded):
    d = recorded["full"].copy()
    lines = recorded["line"]
    d[(lines > 2000) & (lines < 2400)] = 2.0            # a stretch of the path never run
    complete, why = br.run_complete(402.301, False, d)
    assert not complete and "source tips missed" in why


@pytest.mark.parametrize("runtime, limit", [(None, False), (0.4, False), (402.3, True)])
def test_a_run_that_did_not_move_or_hit_the_time_limit_is_incomplete(recorded, runtime, limit):
    assert not br.run_complete(runtime, limit, recorded["full"])[0]


def test_the_runner_log_figures_are_read():
    f = br.sim_log_figures("CONTROLLER: x\nRUNTIME 402.301 s, line 4507, errors 1\nsamples: 3 lines\n")
    assert (f["runtime_s"], f["line"], f["errors"], f["limit_reached"]) == (402.301, 4507, 1, False)
    assert f["controller_messages"] == ["CONTROLLER: x"]
    assert br.sim_log_figures("LIMIT reached at line 9\n")["runtime_s"] is None
