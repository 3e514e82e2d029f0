"""Mutation testing of the safety-critical modules with mutmut, one module at a time.

Each target is a few modules, the fast tests that guard them and the functions in
them that decide what is safe (collides, within limits, written or not); only those
functions' mutants are run.  The modules and the tests are copied into ``/tmp/orient-opt-mutation/<target>`` (mutmut writes its mutated
copies beside them), ``mutmut run`` runs there under ``nice``, and the killed /
survived counts and the surviving mutants (with their diffs) are written to
``benchmarks/results/mutation.json``.  String-case and string-wrap mutations are
disabled: they change message text only, which no safety property depends on.  The
score is killed / mutants (a timeout or a mutant no selected test reaches counts as
not killed); "reached" leaves out the mutants no selected test runs.  Every verdict is
recorded (``status``), so after new tests ``--survivors-only`` runs again only the
mutants the recorded run did not kill and keeps its kills.

    nice -n 10 python benchmarks/mutation.py [TARGET ...] [--max-children 1] [--survivors-only]

Targets: see ``TARGETS`` (``kinematics``, ``setup``, ``feed-limits``, ``collision-checker``,
``collision-avoid``, ``posts``, ``planner-status``, ``planner-verify``, ``replay-sweep``).
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
WORK = Path("/tmp/orient-opt-mutation")

#: target -> (modules to mutate, pytest arguments of the tests that guard them, the
#: deciding functions whose mutants are run: mutmut names, ``x_func`` / ``xǁClassǁmethod``
#: after the module's dotted name, globbed; ``None``: every function of the modules)
TARGETS = {
    "kinematics": (["orient_opt/kinematics/machine.py"],
                   ["tests/test_kinematics_machine.py", "tests/test_kinematics_validation.py",
                    "tests/test_kinematics_oracles.py", "tests/test_kinematics_branch.py",
                    "tests/test_timing.py", "-k", "not linuxcnc"], None),
    # the 90 mutants of Machine.to_dict / with_ that the kinematics run above reached by
    # no selected test (plan.json's machine description and the copy helper)
    "kinematics-description": (["orient_opt/kinematics/machine.py"], ["tests/test_kinematics_machine.py"],
                               ["orient_opt.kinematics.machine.xǁMachineǁto_dict__mutmut_*",
                                "orient_opt.kinematics.machine.xǁMachineǁwith___mutmut_*"]),
    "setup": (["orient_opt/job.py", "orient_opt/planner/frame.py"],
              ["tests/test_setup_transform.py"],
              ["orient_opt.job.xǁJobǁsetup_transform__mutmut_*", "orient_opt.planner.frame.xǁFrameǁ*"]),
    "feed-limits": (["orient_opt/feed/schedule.py"], ["tests/test_feed.py"],
                    ["orient_opt.feed.schedule.x__machine_limits__mutmut_*",
                     "orient_opt.feed.schedule.x_block_profile_time__mutmut_*",
                     "orient_opt.feed.schedule.x__minplus_forward__mutmut_*",
                     "orient_opt.feed.schedule.x_schedule__mutmut_*"]),
    "collision-checker": (["orient_opt/collision/checker.py"], ["tests/test_collision.py"],
                          ["orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_*",
                           "orient_opt.collision.checker.xǁCollisionCheckerǁ_contains__mutmut_*",
                           "orient_opt.collision.checker.xǁCollisionCheckerǁ_propagate_side__mutmut_*",
                           "orient_opt.collision.checker.xǁCollisionCheckerǁcheck_motion__mutmut_*",
                           "orient_opt.collision.checker.xǁCollisionReportǁ*",
                           "orient_opt.collision.checker.xǁMotionReportǁ*"]),
    "collision-avoid": (["orient_opt/collision/avoid.py"], ["tests/test_collision_avoid.py"],
                        ["orient_opt.collision.avoid.x_avoid__mutmut_*"]),
    "posts": (["orient_opt/post/program.py", "orient_opt/post/_base.py"],
              # test_parallel_write: the batch formatters against fmt / fmt_sig and every
              # dialect's bytes against the per-move reference writer (not its plan / pool tests);
              # test_start_link: the home start's motion, header and timing (not its planning runs)
              ["tests/test_post.py", "tests/test_parallel_write.py", "tests/test_start_link.py", "-k",
               "not rs274 and not linuxcnc_sim and not json and not submit and not pool and not workers "
               "and not rapid_from_home and not safe_plane_start and not bad_start_values"],
              ["orient_opt.post.program.x_build_motion__mutmut_*",
               "orient_opt.post.program.x__joints_at__mutmut_*",
               "orient_opt.post.program.x_verify_consistency__mutmut_*",
               "orient_opt.post.program.x_cap_joint_speed__mutmut_*",
               "orient_opt.post._base.x_fmt__mutmut_*", "orient_opt.post._base.x_fmt_signed__mutmut_*",
               "orient_opt.post._base.xǁDialectǁrender__mutmut_*",
               "orient_opt.post._base.xǁDialectǁcheck_machine__mutmut_*",
               "orient_opt.post._base.xǁDialectǁcut__mutmut_*",
               "orient_opt.post._base.xǁDialectǁrapid__mutmut_*",
               "orient_opt.post._base.xǁDialectǁplunge__mutmut_*",
               # the batch number words every move's coordinates and feeds are written with
               "orient_opt.post._base.x_fmt_sig__mutmut_*",
               "orient_opt.post._base.x__exact_by_percent__mutmut_*",
               "orient_opt.post._base.x_format_rows__mutmut_*",
               "orient_opt.post._base.x_format_sig_values__mutmut_*",
               "orient_opt.post._base.xǁRenderStateǁrows__mutmut_*"]),
    # orient_opt.plan returns a JobPlan: its program_data is the gate, Plan.write (which
    # JobPlan inherits) writes what it renders (Plan.program renders only plan_external's
    # plans, which orient_opt.plan never returns)
    "planner-status": (["orient_opt/planner/run.py", "orient_opt/planner/plan.py",
                        "orient_opt/planner/job_plan.py"],
                       ["tests/test_planner_status.py"],
                       ["orient_opt.planner.run.x__collision_reasons__mutmut_*",
                        "orient_opt.planner.run.x__unreachable_reasons__mutmut_*",
                        "orient_opt.planner.plan.xǁPlanǁwrite__mutmut_*",
                        "orient_opt.planner.job_plan.xǁJobPlanǁprogram_data__mutmut_*",
                        "orient_opt.planner.job_plan.xǁJobPlanǁprogram__mutmut_*"]),
    "planner-verify": (["orient_opt/planner/evaluate.py"], ["tests/test_planner_status.py"],
                       ["orient_opt.planner.evaluate.x_verify__mutmut_*"]),
    "replay-sweep": (["orient_opt/replay/sweep.py"], ["tests/test_replay.py", "-k",
                                                      "not demo and not bowl and not broken and not blind "
                                                      "and not forced and not baseline"], None),
}
#: surviving mutants read and found harmless: mutant -> why (a mutant not listed here
#: is reported as unexplained)
EXPLAINED = {
    "orient_opt.kinematics.machine.xǁMachineǁ__init_subclass____mutmut_1":
        "not reachable by a test: runs once per family class at import, before mutmut's per-test switch (a mutant that broke it would break every family)",
    "orient_opt.kinematics.machine.xǁMachineǁ__init_subclass____mutmut_2":
        "not reachable by a test: runs once per family class at import, before mutmut's per-test switch (a mutant that broke it would break every family)",
    "orient_opt.kinematics.machine.xǁMachineǁ__init_subclass____mutmut_3":
        "not reachable by a test: runs once per family class at import, before mutmut's per-test switch (a mutant that broke it would break every family)",
    "orient_opt.kinematics.machine.xǁMachineǁ__init_subclass____mutmut_4":
        "not reachable by a test: runs once per family class at import, before mutmut's per-test switch (a mutant that broke it would break every family)",
    "orient_opt.kinematics.machine.xǁMachineǁ__init_subclass____mutmut_5":
        "not reachable by a test: runs once per family class at import, before mutmut's per-test switch (a mutant that broke it would break every family)",
    "orient_opt.kinematics.machine.xǁMachineǁ__repr____mutmut_1":
        "message only: the repr text of a machine",
    "orient_opt.kinematics.machine.xǁMachineǁ__repr____mutmut_2":
        "message only: the repr text of a machine",
    "orient_opt.kinematics.machine.xǁMachineǁ__repr____mutmut_3":
        "message only: the repr text of a machine",
    "orient_opt.kinematics.machine.xǁMachineǁ__post_init____mutmut_155":
        "equivalent for every machine the presets and tests build: only a continuous axis whose range spans exactly 2 pi tells < from <=",
    "orient_opt.kinematics.machine.xǁMachineǁ_geo__mutmut_1":
        "equivalent: x / s equals x * s for a sense or sigma s = +1 or -1",
    "orient_opt.kinematics.machine.xǁMachineǁ_geo__mutmut_4":
        "equivalent: x / s equals x * s for a sense or sigma s = +1 or -1",
    "orient_opt.kinematics.machine.xǁMachineǁaxis_derivatives__mutmut_50":
        "equivalent: x / s equals x * s for a sense or sigma s = +1 or -1",
    "orient_opt.kinematics.machine.xǁMachineǁaxis_derivatives__mutmut_55":
        "equivalent: x / s equals x * s for a sense or sigma s = +1 or -1",
    "orient_opt.kinematics.machine.xǁMachineǁaxis_derivatives__mutmut_62":
        "equivalent: x / s equals x * s for a sense or sigma s = +1 or -1",
    "orient_opt.kinematics.machine.xǁMachineǁaxis_derivatives__mutmut_85":
        "equivalent: x / s equals x * s for a sense or sigma s = +1 or -1",
    "orient_opt.kinematics.machine.xǁMachineǁaxis_derivatives__mutmut_86":
        "equivalent: x / s equals x * s for a sense or sigma s = +1 or -1",
    "orient_opt.kinematics.machine.xǁMachineǁbest_tilt__mutmut_38":
        "equivalent: x / s equals x * s for a sense or sigma s = +1 or -1",
    "orient_opt.kinematics.machine.xǁMachineǁbest_tilt__mutmut_4":
        "equivalent: x / s equals x * s for a sense or sigma s = +1 or -1",
    "orient_opt.kinematics.machine.xǁMachineǁaxis_hessian__mutmut_4":
        "equivalent: order 1 or 2 (the default) gives the same Jacobian; the Hessian is order 2's, the default",
    "orient_opt.kinematics.machine.xǁMachineǁaxis_jacobian__mutmut_4":
        "equivalent: order 1 or 2 (the default) gives the same Jacobian; the Hessian is order 2's, the default",
    "orient_opt.kinematics.machine.xǁMachineǁaxis_jacobian__mutmut_5":
        "equivalent: order 1 or 2 (the default) gives the same Jacobian; the Hessian is order 2's, the default",
    "orient_opt.kinematics.machine.xǁMachineǁbest_tilt__mutmut_6":
        "equivalent: the array without dtype float; the products and trigonometry that follow make floats of ints",
    "orient_opt.kinematics.machine.xǁMachineǁbest_tilt__mutmut_8":
        "equivalent: the array without dtype float; the products and trigonometry that follow make floats of ints",
    "orient_opt.kinematics.machine.xǁMachineǁforward_tip__mutmut_3":
        "equivalent: the array without dtype float; the products and trigonometry that follow make floats of ints",
    "orient_opt.kinematics.machine.xǁMachineǁforward_tip__mutmut_5":
        "equivalent: the array without dtype float; the products and trigonometry that follow make floats of ints",
    "orient_opt.kinematics.machine.xǁMachineǁrotary_from_axis__mutmut_54":
        "equivalent: wrap(s (p + pi)) equals wrap(s (p - pi)), the two differ by 2 pi s",
    "orient_opt.job.xǁJobǁsetup_transform__mutmut_35":
        "equivalent: the origin as an array of the validated floats with dtype None is float",
    "orient_opt.job.xǁJobǁsetup_transform__mutmut_37":
        "equivalent: as _35, dtype argument dropped",
    "orient_opt.feed.schedule.x__machine_limits__mutmut_3":
        "equivalent: velocity limits as an array with dtype None: the machine's limits are floats",
    "orient_opt.feed.schedule.x__machine_limits__mutmut_5": "equivalent: as _3, dtype dropped",
    "orient_opt.feed.schedule.x__machine_limits__mutmut_8": "equivalent: as _3 for the accelerations",
    "orient_opt.feed.schedule.x__machine_limits__mutmut_10": "equivalent: as _8, dtype dropped",
    "orient_opt.feed.schedule.x__machine_limits__mutmut_11":
        "message only: the MachineError of a machine without limits is raised, its text is None",
    "orient_opt.feed.schedule.x__machine_limits__mutmut_14":
        "message only: the MachineError of a limit array of the wrong shape, text None",
    'orient_opt.feed.schedule.x_block_profile_time__mutmut_3':
        'equivalent: the block arrays without dtype float: schedule passes float arrays, and sqrt and / make floats of ints',
    'orient_opt.feed.schedule.x_block_profile_time__mutmut_5':
        'equivalent: the block arrays without dtype float: schedule passes float arrays, and sqrt and / make floats of ints',
    'orient_opt.feed.schedule.x_block_profile_time__mutmut_71':
        'equivalent: a numpy divide/invalid warning no longer silenced; the values are the same (masked by np.where)',
    'orient_opt.feed.schedule.x_block_profile_time__mutmut_72':
        'equivalent: a numpy divide/invalid warning no longer silenced; the values are the same (masked by np.where)',
    'orient_opt.feed.schedule.x_block_profile_time__mutmut_73':
        'equivalent: a numpy divide/invalid warning no longer silenced; the values are the same (masked by np.where)',
    'orient_opt.feed.schedule.x_block_profile_time__mutmut_74':
        'equivalent: a numpy divide/invalid warning no longer silenced; the values are the same (masked by np.where)',
    'orient_opt.feed.schedule.x_block_profile_time__mutmut_88':
        'equivalent: cruise >= 0: a zero cruise adds 0 / peak = 0 either way (peak 0 only for a zero-length block at rest, which schedule drops)',
    'orient_opt.feed.schedule.x_schedule__mutmut_100':
        'equivalent: the given stops without dtype bool: logical_or.at into the bool stop_v casts them by truth, the same stops',
    'orient_opt.feed.schedule.x_schedule__mutmut_212':
        'equivalent but for an exact tie: a block exactly 1e-12 of the longest (a duplicate has L = 0 < the threshold either way)',
    'orient_opt.feed.schedule.x_schedule__mutmut_219':
        "equivalent but for blocks of 1e-12 to 2e-12 mm on a path shorter than 2 mm: below any machine's resolution",
    'orient_opt.feed.schedule.x_schedule__mutmut_27':
        'equivalent: the placeholder tip of an empty path is never read (the ShapeError of no poses follows)',
    'orient_opt.feed.schedule.x_schedule__mutmut_278':
        'equivalent: a numpy divide/invalid warning no longer silenced; the values are the same (masked by np.where)',
    'orient_opt.feed.schedule.x_schedule__mutmut_28':
        'equivalent: the placeholder tip of an empty path is never read (the ShapeError of no poses follows)',
    'orient_opt.feed.schedule.x_schedule__mutmut_302':
        'equivalent: the fallback divisor of the elements the outer np.where masks; the kept values are the same',
    'orient_opt.feed.schedule.x_schedule__mutmut_304':
        'equivalent: the fallback divisor of the elements the outer np.where masks; the kept values are the same',
    'orient_opt.feed.schedule.x_schedule__mutmut_322':
        'equivalent: np.diff of the (5, m) array along its default last axis is axis=1',
    'orient_opt.feed.schedule.x_schedule__mutmut_35':
        'equivalent: finite=None is falsy like finite=False: inf (a rapid) is accepted',
    'orient_opt.feed.schedule.x_schedule__mutmut_365':
        'equivalent: the stop flags as float zeros: logical_or.at and np.where read them by truth, the same stops',
    'orient_opt.feed.schedule.x_schedule__mutmut_367':
        'equivalent: the stop flags as float zeros: logical_or.at and np.where read them by truth, the same stops',
    'orient_opt.feed.schedule.x_schedule__mutmut_463':
        'equivalent: the default fill of full() is never used by the calls that pass one',
    'orient_opt.feed.schedule.x_schedule__mutmut_474':
        'equivalent: a numpy divide/invalid warning no longer silenced; the values are the same (masked by np.where)',
    'orient_opt.feed.schedule.x_schedule__mutmut_475':
        'equivalent: a numpy divide/invalid warning no longer silenced; the values are the same (masked by np.where)',
    'orient_opt.feed.schedule.x_schedule__mutmut_476':
        'equivalent: a numpy divide/invalid warning no longer silenced; the values are the same (masked by np.where)',
    'orient_opt.feed.schedule.x_schedule__mutmut_477':
        'equivalent: a numpy divide/invalid warning no longer silenced; the values are the same (masked by np.where)',
    'orient_opt.feed.schedule.x_schedule__mutmut_485':
        'equivalent: a zero-time block is a dropped one with chord < 1e-12 mm, so chord / 1 * 60 is 0 (or < 6e-11 mm/min) as the 0 it replaces',
    'orient_opt.feed.schedule.x_schedule__mutmut_495':
        'equivalent: the fallback divisor of the elements the outer np.where masks; the kept values are the same',
    'orient_opt.feed.schedule.x_schedule__mutmut_497':
        'equivalent: the fallback divisor of the elements the outer np.where masks; the kept values are the same',
    'orient_opt.feed.schedule.x_schedule__mutmut_51':
        'equivalent: a scalar feed spread over n+1 blocks: only the first n-1 are read (f_s[blk], its minimum is the same)',
    'orient_opt.feed.schedule.x_schedule__mutmut_517':
        'equivalent: the fallback divisor of the elements the outer np.where masks; the kept values are the same',
    'orient_opt.feed.schedule.x_schedule__mutmut_519':
        'equivalent: the fallback divisor of the elements the outer np.where masks; the kept values are the same',
    'orient_opt.feed.schedule.x_schedule__mutmut_53':
        'equivalent: max(n - 1, 1) == n - 1 for n >= 2; a single pose returns before the feed is read',
    'orient_opt.feed.schedule.x_schedule__mutmut_568':
        "equivalent: full(peak) takes full's default fill 0.0, the 0.0 it drops",
    'orient_opt.feed.schedule.x_schedule__mutmut_93':
        'equivalent: the stop flags as float zeros: logical_or.at and np.where read them by truth, the same stops',
    'orient_opt.feed.schedule.x_schedule__mutmut_95':
        'equivalent: the stop flags as float zeros: logical_or.at and np.where read them by truth, the same stops',
    'orient_opt.feed.schedule.x_schedule__mutmut_98':
        'equivalent: the given stops without dtype bool: logical_or.at into the bool stop_v casts them by truth, the same stops',
    "orient_opt.planner.plan.xǁPlanǁwrite__mutmut_34":
        "equivalent: plan_data=None: write_plan_report computes the same plan.to_dict() itself",
    "orient_opt.planner.plan.xǁPlanǁwrite__mutmut_37": "equivalent: as _34, plan_data dropped",
    "orient_opt.planner.job_plan.xǁJobPlanǁprogram_data__mutmut_8":
        "equivalent: an 'ok' plan has no reasons (every planner sets status 'ok' if not reasons), "
        "so its warnings are [] either way",
    "orient_opt.planner.job_plan.xǁJobPlanǁprogram_data__mutmut_111":
        "equivalent: an all-False rapid_before instead of None: build_motion marks no LINK, "
        "merge_collinear keeps no extra pose, tool_segments slices it; the same program",
    'orient_opt.collision.checker.xǁCollisionCheckerǁ_contains__mutmut_9':
        'equivalent: a dtype argument dropped or None where the values are already of that type (or only compared / used as a mask)',
    'orient_opt.collision.checker.xǁCollisionCheckerǁ_contains__mutmut_11':
        'equivalent: a dtype argument dropped or None where the values are already of that type (or only compared / used as a mask)',
    'orient_opt.collision.checker.xǁCollisionCheckerǁ_contains__mutmut_35':
        'equivalent: a dtype argument dropped or None where the values are already of that type (or only compared / used as a mask)',
    'orient_opt.collision.checker.xǁCollisionCheckerǁ_contains__mutmut_37':
        'equivalent: a dtype argument dropped or None where the values are already of that type (or only compared / used as a mask)',
    'orient_opt.collision.checker.xǁCollisionCheckerǁ_contains__mutmut_24':
        'equivalent: a dtype argument dropped or None where the values are already of that type (or only compared / used as a mask)',
    'orient_opt.collision.checker.xǁCollisionCheckerǁ_contains__mutmut_26':
        'equivalent: a dtype argument dropped or None where the values are already of that type (or only compared / used as a mask)',
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_58':
        'equivalent: a dtype argument dropped or None where the values are already of that type (or only compared / used as a mask)',
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_60':
        'equivalent: a dtype argument dropped or None where the values are already of that type (or only compared / used as a mask)',
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_63':
        'equivalent: a dtype argument dropped or None where the values are already of that type (or only compared / used as a mask)',
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_65':
        'equivalent: a dtype argument dropped or None where the values are already of that type (or only compared / used as a mask)',
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_116':
        'equivalent: a dtype argument dropped or None where the values are already of that type (or only compared / used as a mask)',
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_118':
        'equivalent: a dtype argument dropped or None where the values are already of that type (or only compared / used as a mask)',
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_273':
        'equivalent: a dtype argument dropped or None where the values are already of that type (or only compared / used as a mask)',
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_275':
        'equivalent: a dtype argument dropped or None where the values are already of that type (or only compared / used as a mask)',
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_366':
        'equivalent: a dtype argument dropped or None where the values are already of that type (or only compared / used as a mask)',
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_368':
        'equivalent: a dtype argument dropped or None where the values are already of that type (or only compared / used as a mask)',
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_460':
        'equivalent: a dtype argument dropped or None where the values are already of that type (or only compared / used as a mask)',
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_462':
        'equivalent: a dtype argument dropped or None where the values are already of that type (or only compared / used as a mask)',
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck_motion__mutmut_67':
        'equivalent: a dtype argument dropped or None where the values are already of that type (or only compared / used as a mask)',
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck_motion__mutmut_69':
        'equivalent: a dtype argument dropped or None where the values are already of that type (or only compared / used as a mask)',
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck_motion__mutmut_88':
        'equivalent: a dtype argument dropped or None where the values are already of that type (or only compared / used as a mask)',
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck_motion__mutmut_90':
        'equivalent: a dtype argument dropped or None where the values are already of that type (or only compared / used as a mask)',
    'orient_opt.collision.checker.xǁCollisionCheckerǁ_contains__mutmut_15':
        "equivalent: the tree's side buffer as float64: the compiled ray-parity test writes the same -1/0/1 (numba compiles it for the type)",
    'orient_opt.collision.checker.xǁCollisionCheckerǁ_contains__mutmut_17':
        "equivalent: the tree's side buffer as float64: the compiled ray-parity test writes the same -1/0/1 (numba compiles it for the type)",
    'orient_opt.collision.checker.xǁCollisionCheckerǁ_contains__mutmut_31':
        'equivalent: points the tree decides as outside are decided again by trimesh, which agrees (test_ray_parity_on_the_tree_equals_trimesh_contains); more work, the same sides',
    'orient_opt.collision.checker.xǁCollisionCheckerǁ_contains__mutmut_32':
        'equivalent: points the tree decides as outside are decided again by trimesh, which agrees (test_ray_parity_on_the_tree_equals_trimesh_contains); more work, the same sides',
    'orient_opt.collision.checker.xǁCollisionCheckerǁ_propagate_side__mutmut_4':
        'equivalent: the sweep flag starts None/True: at most K sweeps instead of stopping early; K sweeps reach the same fixed point',
    'orient_opt.collision.checker.xǁCollisionCheckerǁ_propagate_side__mutmut_5':
        'equivalent: the sweep flag starts None/True: at most K sweeps instead of stopping early; K sweeps reach the same fixed point',
    'orient_opt.collision.checker.xǁCollisionCheckerǁ_propagate_side__mutmut_29':
        'equivalent: break -> return at the end of the function',
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_110':
        "equivalent: the grid's side of a clear piece is a shortcut; a side it does not give stays 0 and is probed exactly later (field.side(None) is 0), so the verdict is the same",
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_111':
        "equivalent: the grid's side of a clear piece is a shortcut; a side it does not give stays 0 and is probed exactly later (field.side(None) is 0), so the verdict is the same",
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_114':
        "equivalent: the grid's side of a clear piece is a shortcut; a side it does not give stays 0 and is probed exactly later (field.side(None) is 0), so the verdict is the same",
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_306':
        "equivalent: the grid's side of a clear piece is a shortcut; a side it does not give stays 0 and is probed exactly later (field.side(None) is 0), so the verdict is the same",
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_120':
        "equivalent: the grid's side of a clear piece is a shortcut; a side it does not give stays 0 and is probed exactly later (field.side(None) is 0), so the verdict is the same",
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_122':
        "equivalent: the grid's side of a clear piece is a shortcut; a side it does not give stays 0 and is probed exactly later (field.side(None) is 0), so the verdict is the same",
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_127':
        "equivalent: the grid's side of a clear piece is a shortcut; a side it does not give stays 0 and is probed exactly later (field.side(None) is 0), so the verdict is the same",
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_113':
        "equivalent: the grid's side of a clear piece is a shortcut; a side it does not give stays 0 and is probed exactly later (field.side(None) is 0), so the verdict is the same",
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_121':
        'equivalent on these parts: a clear piece whose grid side is unknown (0) would be taken as outside; the grid knows the side of every clear piece (a clear piece is at least its margin from the surface, where side() is resolved)',
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_90':
        'equivalent: the grid pruning skipped with the sphere prefilter: the exact sphere tests and FCL decide those pairs (test_pruned_checker_agrees_with_unpruned_fcl_loop); sides are probed exactly',
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_108':
        'equivalent but for an exact tie: a piece whose grid bound equals its radius (margin exactly 0) taken as clear',
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_109':
        'equivalent: fewer pieces pruned by the grid (margin > 1 mm); FCL decides the rest exactly',
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_158':
        "equivalent: fcl.collide's own default request (one contact, no contact data) and a fresh result are what self._req / the reused result are",
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_208':
        "equivalent: fcl.collide's own default request (one contact, no contact data) and a fresh result are what self._req / the reused result are",
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_209':
        "equivalent: fcl.collide's own default request (one contact, no contact data) and a fresh result are what self._req / the reused result are",
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_213':
        "equivalent: fcl.collide's own default request (one contact, no contact data) and a fresh result are what self._req / the reused result are",
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_248':
        "equivalent: fcl.collide's own default request (one contact, no contact data) and a fresh result are what self._req / the reused result are",
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_249':
        "equivalent: fcl.collide's own default request (one contact, no contact data) and a fresh result are what self._req / the reused result are",
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_253':
        "equivalent: fcl.collide's own default request (one contact, no contact data) and a fresh result are what self._req / the reused result are",
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_186':
        'equivalent: the piece a sphere test proved in contact is also sent to FCL, which finds the same contact (more calls)',
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_218':
        'equivalent: fcl_calls is 0 before this, so = and += are the same',
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_256':
        'equivalent: fcl_calls is 0 before this, so = and += are the same',
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_233':
        'equivalent: hit is all False before this, so hit = proven is hit |= proven',
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_314':
        "equivalent: 'outside' written as 2 instead of 1: only side == -1 (inside) is read, and 2 spreads like 1",
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_382':
        "equivalent: 'outside' written as 2 instead of 1: only side == -1 (inside) is read, and 2 spreads like 1",
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_317':
        "equivalent: touching components' side: they neither spread a side nor count as contained (both need ~touch)",
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_331':
        'equivalent: touching components are probed too; their side is never read (contained and spreading need ~touch)',
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_356':
        'equivalent: another sphere of the same non-touching component as its probe point: a non-touching body lies wholly on one side',
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_361':
        'equivalent: the grid side of a probe point skipped: trimesh/tree decide it exactly',
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_318':
        'equivalent on every tested open surface: the containment pass run for an open mesh finds no side inside (test_an_open_surface_contains_no_component)',
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_432':
        "penetration estimate only: the first of FCL's contacts instead of the deepest; the collision verdict is unchanged",
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_433':
        'penetration estimate only: a contact of depth exactly equal to the one kept (a tie) does not replace its point',
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_440':
        'penetration estimate only: the probe point of a contained body moved along its axis; it is contained either way',
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_443':
        'penetration estimate only: the probe point of a contained body moved along its axis; it is contained either way',
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck__mutmut_478':
        'equivalent: None assigned into a float array is NaN',
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck_motion__mutmut_111':
        'equivalent: check_motion asks for contacts, so no penetration is NaN',
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck_motion__mutmut_112':
        'equivalent: check_motion asks for contacts, so no penetration is NaN',
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck_motion__mutmut_63':
        'equivalent: numpy reads reshape(-2, 5) as reshape(-1, 5)',
    'orient_opt.collision.checker.xǁCollisionCheckerǁcheck_motion__mutmut_71':
        "equivalent: machine.forward's axes are unit vectors, so * and / by their norm agree",
    'orient_opt.collision.checker.xǁCollisionReportǁconcatenate__mutmut_24':
        'equivalent: every part has the same components and checked columns (one checker, one call)',
    'orient_opt.collision.checker.xǁCollisionReportǁconcatenate__mutmut_30':
        'equivalent: every part has the same components and checked columns (one checker, one call)',
    'orient_opt.collision.checker.xǁCollisionReportǁworst__mutmut_16':
        'equivalent: np.lexsort puts a NaN clearance last, as the inf it is replaced with',
    'orient_opt.collision.checker.xǁCollisionReportǁworst__mutmut_32':
        'equivalent: the depth key of the poses that do not collide is a constant either way',
    'orient_opt.collision.checker.xǁCollisionReportǁworst__mutmut_4':
        'equivalent: initial=0.0 of the max over >= 1 non-negative penetrations',
    'orient_opt.collision.checker.xǁCollisionReportǁworst__mutmut_6':
        'equivalent: initial=0.0 of the max over >= 1 non-negative penetrations',
    'orient_opt.post._base.xǁDialectǁplunge__mutmut_1':
        "equivalent: after a plunge the modal feed must only differ from every cut feed word; None does as 'plunge' does",
    'orient_opt.post.program.x_cap_joint_speed__mutmut_27':
        'equivalent: a dtype argument dropped or None where the values are already float',
    'orient_opt.post.program.x_cap_joint_speed__mutmut_29':
        'equivalent: a dtype argument dropped or None where the values are already float',
    'orient_opt.post.program.x_verify_consistency__mutmut_12':
        'equivalent: a dtype argument dropped or None where the values are already float',
    'orient_opt.post.program.x_verify_consistency__mutmut_14':
        'equivalent: a dtype argument dropped or None where the values are already float',
    'orient_opt.post.program.x_cap_joint_speed__mutmut_32':
        "equivalent: numpy's divide/invalid warnings not silenced; the values are the same",
    'orient_opt.post.program.x_cap_joint_speed__mutmut_33':
        "equivalent: numpy's divide/invalid warnings not silenced; the values are the same",
    'orient_opt.post.program.x_cap_joint_speed__mutmut_34':
        "equivalent: numpy's divide/invalid warnings not silenced; the values are the same",
    'orient_opt.post.program.x_cap_joint_speed__mutmut_35':
        "equivalent: numpy's divide/invalid warnings not silenced; the values are the same",
    'orient_opt.post.program.x_cap_joint_speed__mutmut_44':
        'equivalent: a joint that does not move divides by 0 (inf, or NaN for a still tip, which the feed replaces): no cap from it either way',
    'orient_opt.post.program.x_cap_joint_speed__mutmut_62':
        'equivalent but for a joint-speed cap below 1 mm/min (then the cut feed would be kept)',
    'orient_opt.post.program.x_verify_consistency__mutmut_25':
        'equivalent: the cosine of two unit axes exceeds 1 only by rounding (the axes agree); the other clip bound stays',
    'orient_opt.post.program.x_verify_consistency__mutmut_26':
        'equivalent: the cosine of two unit axes exceeds 1 only by rounding (the axes agree); the other clip bound stays',
    'orient_opt.post.program.x_verify_consistency__mutmut_44':
        'equivalent: the cosine of two unit axes exceeds 1 only by rounding (the axes agree); the other clip bound stays',
    'orient_opt.post.program.x_verify_consistency__mutmut_43':
        'equivalent but for an axis reversed exactly whose cosine rounds below -1 (NaN, which the mutant would not flag)',
    'orient_opt.post.program.x_verify_consistency__mutmut_30':
        "equivalent: machine.forward's axes are unit vectors, so * and / by their norm agree",
    'orient_opt.post.program.x_verify_consistency__mutmut_51':
        'equivalent but for an error exactly equal to the tolerance',
    'orient_opt.post.program.x_verify_consistency__mutmut_52':
        'equivalent but for an error exactly equal to the tolerance',
    'orient_opt.post.program.x__joints_at__mutmut_3':
        'unreachable from the posts: build_motion always asks for >= 1 point (every program has a first pass, so an approach and a retract)',
    'orient_opt.post.program.x__joints_at__mutmut_4':
        'unreachable from the posts: build_motion always asks for >= 1 point (every program has a first pass, so an approach and a retract)',
    'orient_opt.post.program.x__joints_at__mutmut_5':
        'unreachable from the posts: build_motion always asks for >= 1 point (every program has a first pass, so an approach and a retract)',
    'orient_opt.post.program.x__joints_at__mutmut_17':
        'equivalent: a dtype argument dropped or None where the values are already of that type',
    'orient_opt.post.program.x__joints_at__mutmut_19':
        'equivalent: a dtype argument dropped or None where the values are already of that type',
    'orient_opt.post.program.x_build_motion__mutmut_132':
        'equivalent: a dtype argument dropped or None where the values are already of that type',
    'orient_opt.post.program.x_build_motion__mutmut_134':
        'equivalent: a dtype argument dropped or None where the values are already of that type',
    'orient_opt.post._base.xǁDialectǁcheck_machine__mutmut_9':
        'message only: the refusal (UnsupportedMachineError) is raised; only the text for a machine without family / name differs',
    'orient_opt.post._base.xǁDialectǁcheck_machine__mutmut_10':
        'message only: the refusal (UnsupportedMachineError) is raised; only the text for a machine without family / name differs',
    'orient_opt.post._base.xǁDialectǁcheck_machine__mutmut_12':
        'message only: the refusal (UnsupportedMachineError) is raised; only the text for a machine without family / name differs',
    'orient_opt.post._base.xǁDialectǁcheck_machine__mutmut_14':
        'message only: the refusal (UnsupportedMachineError) is raised; only the text for a machine without family / name differs',
    'orient_opt.post._base.xǁDialectǁcheck_machine__mutmut_17':
        'message only: the refusal (UnsupportedMachineError) is raised; only the text for a machine without family / name differs',
    'orient_opt.post.program.x__joints_at__mutmut_11':
        'message only: the PostError is raised; its text is None',
    'orient_opt.post.program.x_build_motion__mutmut_31':
        'equivalent: the condition is k < len(tool_changes) either way (its two clauses say the same)',
    'orient_opt.post.program.x_build_motion__mutmut_32':
        'equivalent: the condition is k < len(tool_changes) either way (its two clauses say the same)',
    'orient_opt.post.program.x_build_motion__mutmut_34':
        'equivalent: the condition is k < len(tool_changes) either way (its two clauses say the same)',
    'orient_opt.post.program.x_build_motion__mutmut_36':
        'equivalent: the condition is k < len(tool_changes) either way (its two clauses say the same)',
    'orient_opt.post.program.x_build_motion__mutmut_37':
        'equivalent: the condition is k < len(tool_changes) either way (its two clauses say the same)',
    'orient_opt.post.program.x_verify_consistency__mutmut_8':
        'equivalent at the default tolerances, which every caller passes (1e-3 mm and 1e-3 deg)',
    'orient_opt.post.program.x_verify_consistency__mutmut_9':
        'equivalent at the default tolerances, which every caller passes (1e-3 mm and 1e-3 deg)',
    'orient_opt.collision.avoid.x_avoid__mutmut_132':
        'equivalent: contacts=None is falsy like contacts=False (no contact points computed)',
    'orient_opt.collision.avoid.x_avoid__mutmut_140':
        'equivalent: the colliding pose numbers are python ints, so the array is int64 anyway; an empty one (float) is only tested for length',
    'orient_opt.collision.avoid.x_avoid__mutmut_142':
        'equivalent: as _140, dtype dropped',
    'orient_opt.collision.avoid.x_avoid__mutmut_226':
        "equivalent: a cap's offset is cos(beta) with 0 < beta <= half a grid step, inside [-1, 1]: no clip bound binds",
    'orient_opt.collision.avoid.x_avoid__mutmut_227':
        'equivalent: as _226 (the upper clip bound)',
    'orient_opt.collision.avoid.x_avoid__mutmut_232':
        'equivalent: as _226 (lower bound -2)',
    'orient_opt.collision.avoid.x_avoid__mutmut_233':
        'equivalent: as _226 (upper bound 2)',
    'orient_opt.collision.avoid.x_avoid__mutmut_240':
        "equivalent: as _226, for the new cap's offset",
    'orient_opt.collision.avoid.x_avoid__mutmut_241':
        'equivalent: as _240 (the upper clip bound)',
    'orient_opt.collision.avoid.x_avoid__mutmut_246':
        'equivalent: as _240 (lower bound -2)',
    'orient_opt.collision.avoid.x_avoid__mutmut_247':
        'equivalent: as _240 (upper bound 2)',
    'orient_opt.collision.avoid.x_avoid__mutmut_51':
        'equivalent: the initial report is never read (max_iter >= 0 is validated, so the loop runs and sets it before any return)',
    'orient_opt.collision.avoid.x_avoid__mutmut_52':
        'equivalent: as _51, the initial tips and axes',
    'orient_opt.collision.avoid.x_avoid__mutmut_53':
        'equivalent: as _51, the initial round number',
    'orient_opt.collision.avoid.x_avoid__mutmut_54':
        'equivalent: as _53',
    'orient_opt.collision.avoid.x_avoid__mutmut_95':
        'equivalent: the loop breaks at it == max_iter, so a longer range is never reached',
    'orient_opt.planner.evaluate.x_verify__mutmut_12':
        'equivalent: distances=None is falsy like distances=False',
    'orient_opt.planner.evaluate.x_verify__mutmut_15':
        "equivalent: distances=False is check's default",
    'orient_opt.planner.evaluate.x_verify__mutmut_16':
        "equivalent: the pose report's clearances are computed but never read (only its collisions); it costs time only",
    'orient_opt.planner.evaluate.x_verify__mutmut_35':
        'equivalent: contacts=None is falsy like contacts=False',
    'orient_opt.planner.evaluate.x_verify__mutmut_44':
        'equivalent: min_clearance() returns a float array already',
    'orient_opt.planner.evaluate.x_verify__mutmut_46':
        'equivalent: as _44, dtype dropped',
    'orient_opt.planner.evaluate.x_verify__mutmut_48':
        'equivalent: the distance query gives every checked non-cutter component a finite clearance, so a non-empty series is never all NaN, and an empty one fails both tests',
    'orient_opt.replay.sweep.x__interpolate__mutmut_28':
        'equivalent but for antipodal end vectors (a 180 deg vector move): the cosine of two unit vectors is below -1 only by rounding there',
    'orient_opt.replay.sweep.x__interpolate__mutmut_40':
        'equivalent: as _28 (lower bound -2)',
    'orient_opt.replay.sweep.x__interpolate__mutmut_47':
        'equivalent but for an angle of exactly 1e-9 rad between the end vectors',
    'orient_opt.replay.sweep.x__interpolate__mutmut_50':
        'equivalent: sw divides only the great-circle branch, which np.where discards for the small-angle moves',
    'orient_opt.replay.sweep.x__interpolate__mutmut_56':
        'equivalent: as _50',
    'orient_opt.replay.sweep.x__interpolate__mutmut_67':
        'equivalent: the linear branch runs only for end vectors within 1e-9 rad, where any positive combination normalises to the same axis',
    'orient_opt.replay.sweep.x__interpolate__mutmut_68':
        'equivalent: as _67',
    'orient_opt.replay.sweep.x__interpolate__mutmut_81':
        'equivalent: the great-circle combination of unit vectors is unit already (and the small-angle one within 1e-9): the norm only removes rounding',
    'orient_opt.replay.sweep.x__targets__mutmut_18':
        'equivalent: vec_rot is read only for vector blocks and is reassigned whenever there are any',
    'orient_opt.replay.sweep.x__targets__mutmut_4':
        'equivalent: the None entries become NaN when a row is stored into the float Q',
    'orient_opt.replay.sweep.x__targets__mutmut_41':
        "equivalent for motions whose rotaries turn less than 180 deg between anchors (a plan's per-block steps are small): solving every vector block in sequence picks the same solutions",
    'orient_opt.replay.sweep.x__targets__mutmut_43':
        'equivalent: as _41 (anchors from the first 32 vector blocks)',
    'orient_opt.replay.sweep.x__targets__mutmut_44':
        'equivalent: as _41 (step dropped: every block an anchor)',
    'orient_opt.replay.sweep.x__targets__mutmut_63':
        'equivalent: as _41 (anchors every 33 blocks)',
    'orient_opt.replay.sweep.x_axis_rotations__mutmut_9':
        'equivalent: an axis with a_z = 0 is far from both poles, where either construction is an exact rotation taking +Z to it',
    'orient_opt.replay.sweep.x_axis_rotations__mutmut_25':
        'equivalent: a / F equals a * F for F = (1, -1, -1)',
    'orient_opt.replay.sweep.x_axis_rotations__mutmut_37':
        'equivalent: v = z x b has v_z = 0, so the entries +-v_z of K are 0 and writing them anywhere (or with either sign) changes nothing',
    'orient_opt.replay.sweep.x_axis_rotations__mutmut_38':
        'equivalent: as _37',
    'orient_opt.replay.sweep.x_axis_rotations__mutmut_41':
        'equivalent: as _37',
    'orient_opt.replay.sweep.x_axis_rotations__mutmut_45':
        'equivalent: as _37',
    'orient_opt.replay.sweep.x_axis_rotations__mutmut_46':
        'equivalent: as _37',
    'orient_opt.replay.sweep.x_axis_rotations__mutmut_4':
        'equivalent: float axes are float already; integer ones are promoted by the arithmetic',
    'orient_opt.replay.sweep.x_axis_rotations__mutmut_6':
        'equivalent: as _4',
    'orient_opt.replay.sweep.x_fcl_mesh__mutmut_3':
        "equivalent: the mesh's vertices are float64 already",
    'orient_opt.replay.sweep.x_fcl_mesh__mutmut_5':
        'equivalent: as _3',
    'orient_opt.replay.sweep.x_fcl_mesh__mutmut_8':
        'equivalent: python-fcl converts the face indices itself',
    'orient_opt.replay.sweep.x_fcl_mesh__mutmut_10':
        'equivalent: as _8',
    'orient_opt.replay.sweep.x_fcl_mesh__mutmut_14':
        "equivalent: BVHModel.beginModel's counts only reserve memory",
    'orient_opt.replay.sweep.x_fcl_mesh__mutmut_15':
        'equivalent: as _14',
    'orient_opt.replay.sweep.x_fcl_mesh__mutmut_29':
        'equivalent: the default transform of a CollisionObject is the identity',
    'orient_opt.replay.sweep.x_fcl_mesh__mutmut_31':
        'equivalent: as _29',
    'orient_opt.replay.sweep.x_run__mutmut_164':
        'equivalent: the list holds one (possibly empty) array per move, so concatenating it gives the same empty array',
    'orient_opt.replay.sweep.x_run__mutmut_224':
        'equivalent: samples is 0 before the moves are counted, so = and += agree',
    'orient_opt.replay.sweep.x_run__mutmut_35':
        "equivalent within rotary_for_axis's 1e-12: without the program's own vector a vector block keeps the axis of its solved rotaries",
    'orient_opt.replay.sweep.xǁCheckerǁ__init____mutmut_7':
        'equivalent: the default transform of a CollisionObject is the identity, and every use sets one first',
    'orient_opt.replay.sweep.xǁCheckerǁ__init____mutmut_9':
        'equivalent: as _7',
    'orient_opt.replay.sweep.xǁCheckerǁ__init____mutmut_12':
        'equivalent: as _7, the grown bounds',
    'orient_opt.replay.sweep.xǁCheckerǁ__init____mutmut_14':
        'equivalent: as _12',
    'orient_opt.replay.sweep.xǁCheckerǁ__init____mutmut_15':
        'equivalent: python-fcl takes a None request as its default request, the same as CollisionRequest()',
    'orient_opt.replay.sweep.xǁCheckerǁ__init____mutmut_16':
        'equivalent: as _15, DistanceRequest()',
    'orient_opt.replay.sweep.xǁCheckerǁ_closer_than__mutmut_5':
        'equivalent: as Checker.__init__ _15 (a None distance request is the default one)',
    'orient_opt.replay.sweep.xǁCheckerǁ_closer_than__mutmut_6':
        'equivalent: fcl.distance returns the distance whatever result object it fills',
    'orient_opt.replay.sweep.xǁCheckerǁ_closer_than__mutmut_10':
        'equivalent: as _6',
    'orient_opt.replay.sweep.xǁCheckerǁ_closer_than__mutmut_11':
        'equivalent but for a distance exactly equal to the clearance',
    'orient_opt.replay.sweep.xǁCheckerǁ_touches__mutmut_15':
        'equivalent: as Checker.__init__ _15 (a None collision request is the default one)',
    'orient_opt.replay.sweep.xǁCheckerǁ_touches__mutmut_16':
        'equivalent: fcl.collide returns the contact count whatever result object it fills',
    'orient_opt.replay.sweep.xǁCheckerǁ_touches__mutmut_20':
        'equivalent: as _16',
    'orient_opt.replay.sweep.xǁCheckerǁcheck_many__mutmut_36':
        'equivalent: None is falsy like False',
    'orient_opt.replay.sweep.xǁCheckerǁcheck_many__mutmut_51':
        'equivalent: _closer_than does not read its pieces argument (the transforms are already set)',
    'orient_opt.replay.sweep.xǁCheckerǁdistances__mutmut_27':
        'equivalent: as Checker._closer_than _5',
    'orient_opt.replay.sweep.xǁCheckerǁdistances__mutmut_28':
        'equivalent: as Checker._closer_than _6',
    'orient_opt.replay.sweep.xǁCheckerǁdistances__mutmut_32':
        'equivalent: as Checker._closer_than _6',
    'orient_opt.replay.sweep.x__interpolate__mutmut_70':
        'equivalent: the great-circle combination times instead of over sin w > 0 has the same direction, and it is normalised',
    'orient_opt.replay.sweep.x_run__mutmut_173':
        'equivalent: with no move samples (rep empty) every interpolated array has zero rows whatever s holds',
    'orient_opt.replay.sweep.x_run__mutmut_59':
        "not equivalent, harmless: the travel estimate from 17 chords instead of 16 (both short of an arc by < 0.2 %) changes a move's sample count only where the estimate crosses a multiple of the step, by one sample",
    'orient_opt.post._base.xǁDialectǁrender__mutmut_29':
        "equivalent: no dialect's safe_start reads its state (a fixed block of units, plane and modes)",
    'orient_opt.post._base.xǁDialectǁrender__mutmut_65':
        "equivalent: no hook reads a move's kind (render dispatches on the kind itself)",
    'orient_opt.post._base.xǁDialectǁrender__mutmut_156':
        "equivalent: no dialect's finish reads its state (it numbers the blocks)",
    'orient_opt.post._base.xǁDialectǁrender__mutmut_39':
        "equivalent: no hook writes the next tool's description at its change (the header names the first tool)",
    'orient_opt.post._base.xǁDialectǁrender__mutmut_45':
        "equivalent: no hook writes the next tool's description at its change (the header names the first tool)",
    'orient_opt.post._base.xǁDialectǁrender__mutmut_46':
        "equivalent: no hook reads the next tool's gauge length at its change",
    'orient_opt.post._base.xǁDialectǁrender__mutmut_47':
        "equivalent for tools on one machine type: the hooks read only its controller words and axis names",
    'orient_opt.post._base.xǁDialectǁrender__mutmut_48':
        "equivalent: no hook reads the tool changes of the per-tool program",
    'orient_opt.post._base.xǁDialectǁcut__mutmut_4':
        "equivalent: the cache key only has to differ from the program's other row names (no other rows use None)",
    'orient_opt.post._base.xǁDialectǁcut__mutmut_15':
        "equivalent: as _4 (one program writes either the one feed or the per-block feeds, never both)",
    'orient_opt.post._base.xǁDialectǁcut__mutmut_25':
        "equivalent: a dtype argument dropped or None where the values are already float (ProgramData validates block_feeds as a float array)",
    'orient_opt.post._base.xǁDialectǁcut__mutmut_27':
        "equivalent: as _25",
    'orient_opt.post._base.x__exact_by_percent__mutmut_4':
        "equivalent in output: every negative value above -10**decimals goes to the value-by-value fmt, which writes the same text (only more rows take the slow path)",
    'orient_opt.post._base.x__exact_by_percent__mutmut_11':
        "equivalent in output: every non-negative value and every negative one near zero goes to the value-by-value fmt, which writes the same text (only more rows take the slow path)",
    'orient_opt.post._base.x__exact_by_percent__mutmut_13':
        "equivalent in output: a value exactly -10**-decimals goes to the value-by-value fmt, which writes the same text",
    'orient_opt.post._base.x__exact_by_percent__mutmut_6':
        "equivalent: a dtype argument dropped or None where the values are integers (10.0 ** -int array is the same float)",
    'orient_opt.post._base.x__exact_by_percent__mutmut_8':
        "equivalent: as _6",
    'orient_opt.post._base.x__exact_by_percent__mutmut_9':
        "equivalent: numpy's invalid warning (a NaN compared) not silenced; the values are the same",
    'orient_opt.post._base.x_format_rows__mutmut_8':
        "equivalent: a dtype argument dropped or None where the values are already float",
    'orient_opt.post._base.x_format_rows__mutmut_10':
        "equivalent: as _8",
    'orient_opt.post._base.x_format_rows__mutmut_12':
        "equivalent: numpy reads a negative size in reshape as the one unknown dimension",
    'orient_opt.post._base.x_format_sig_values__mutmut_5':
        "equivalent: a dtype argument dropped or None where the values are already float",
    'orient_opt.post._base.x_format_sig_values__mutmut_7':
        "equivalent: as _5",
    'orient_opt.post._base.x_format_sig_values__mutmut_14':
        "equivalent: a non-finite value raises the same error (math.floor of its log10, as fmt_sig does) while the decimals are computed",
    'orient_opt.post._base.x_format_sig_values__mutmut_46':
        "equivalent in output: every value goes to the value-by-value fmt_sig, which writes the same text (only slower)",
    'orient_opt.post._base.x_format_sig_values__mutmut_54':
        "equivalent for its one caller (the G93 words, significant 9 and min_decimals 4): the fallback is reached only by a zero (decimals significant - 1 > min_decimals) or a non-finite value (raises)",
    'orient_opt.post.program.x_build_motion__mutmut_185':
        "equivalent: np.full of -1 is int64 without the dtype",
    'orient_opt.post.program.x_build_motion__mutmut_188':
        "equivalent: as _185",
    'orient_opt.post.program.x_build_motion__mutmut_256':
        "equivalent: the not-start mask as float ones: read only through flatnonzero",
    'orient_opt.post.program.x_build_motion__mutmut_258':
        "equivalent: the not-start mask as float ones: read only through flatnonzero",
    'orient_opt.post.program.x_build_motion__mutmut_259':
        "equivalent: None assigned into a bool array is False",
    'orient_opt.post.program.x_build_motion__mutmut_270':
        "equivalent: a cut pose is never a pass start, so searchsorted's side does not matter",
    'orient_opt.post.program.x_build_motion__mutmut_161':
        "equivalent: the kinds as float64 hold the same small integers, and every reader compares them (==, np.isin) or takes int()",
    'orient_opt.post.program.x_build_motion__mutmut_163':
        "equivalent: as _161",
    'orient_opt.post.program.x_build_motion__mutmut_214':
        "equivalent: reshape(None) keeps forward's (1, 3), which broadcasts into the (3,) slot as reshape(3) does",
    'orient_opt.post.program.x_build_motion__mutmut_216':
        'equivalent: a dtype argument dropped or None where the values are already float (machine.forward)',
    'orient_opt.post.program.x_build_motion__mutmut_218':
        'equivalent: as _216',
}
DISABLED = ["string.lower", "string.upper", "string.wrap", "string.method.swap"]


def _toml_list(items):
    return "[" + ", ".join(json.dumps(i) for i in items) + "]"


def prepare(target: str) -> Path:
    modules, tests, _ = TARGETS[target]
    d = WORK / target
    if d.exists():
        shutil.rmtree(d)
    d.mkdir(parents=True)
    for name in ("orient_opt", "tests", "problems", "meshes"):
        if (ROOT / name).exists():
            shutil.copytree(ROOT / name, d / name, ignore=shutil.ignore_patterns("__pycache__"))
    text = (ROOT / "pyproject.toml").read_text()
    text = re.sub(r"\n\[tool\.mutmut\][^\[]*", "\n", text)
    text += (f"\n[tool.mutmut]\nsource_paths = [\"orient_opt\"]\nonly_mutate = {_toml_list(modules)}\n"
             f"pytest_add_cli_args_test_selection = {_toml_list(tests)}\n"
             f"pytest_add_cli_args = [\"-p\", \"no:cacheprovider\", \"-q\", \"-x\"]\n"
             f"disable_mutation_types = {_toml_list(DISABLED)}\n")
    (d / "pyproject.toml").write_text(text)
    return d


def _statuses(d: Path, env: dict, patterns) -> dict:
    """mutant name -> status, of the mutants matching ``patterns`` (all when ``None``)."""
    res = subprocess.run(["mutmut", "results", "--all", "true"], cwd=d, capture_output=True, text=True, env=env)
    out = {}
    for line in res.stdout.splitlines():
        m = re.match(r"\s*(\S+): (.+?)\s*$", line)
        if m and (patterns is None or any(fnmatch.fnmatchcase(m.group(1), p) for p in patterns)):
            out[m.group(1)] = m.group(2)
    return out


def run(target: str, max_children: int, collect_only: bool = False, earlier: dict | None = None) -> dict:
    """One target's run; with ``earlier`` (a record with ``status``) only the mutants it did
    not kill are run again and its kills kept (the source is the same and tests were
    only added, so a kill stands)."""
    modules, tests, patterns = TARGETS[target]
    d = WORK / target if collect_only else prepare(target)
    env = dict(os.environ, PYTHONPATH=str(d))
    names = patterns or []
    if earlier is not None:
        names = sorted(k for k, v in earlier["status"].items() if v != "killed")
    load_before = os.getloadavg()
    t = time.perf_counter()
    if collect_only:        # a run stopped part-way: its verdicts so far
        res = subprocess.CompletedProcess([], 0, "", "collected only, mutmut run not started again")
    elif names or earlier is None:
        res = subprocess.run(["nice", "-n", "10", "mutmut", "run", "--max-children", str(max_children),
                              *names], cwd=d, capture_output=True, text=True, env=env)
    else:
        res = subprocess.CompletedProcess([], 0, "", "nothing left to run")
    wall = time.perf_counter() - t
    load_after = os.getloadavg()
    rate = re.search(r"([0-9.]+) mutations/second", res.stdout)
    status = _statuses(d, env, patterns)
    if earlier is not None:
        status = {k: (status.get(k, "not checked") if k in names else v) for k, v in earlier["status"].items()}
    not_run = sum(v == "not checked" for v in status.values())
    status = {k: v for k, v in status.items() if v != "not checked"}
    counts = {}
    for v in status.values():
        counts[v] = counts.get(v, 0) + 1
    # a mutant that crashes the test process (segfault) fails the run: caught like a kill
    killed = counts.get("killed", 0) + counts.get("segfault", 0)
    survived, timeout = counts.get("survived", 0), counts.get("timeout", 0)
    reached = killed + survived + timeout + counts.get("suspicious", 0)
    left = []
    for name, v in sorted(status.items()):
        if v in ("survived", "no tests", "timeout", "suspicious"):
            show = subprocess.run(["mutmut", "show", name], cwd=d, capture_output=True, text=True, env=env).stdout
            left.append({"mutant": name, "status": v, "reason": EXPLAINED.get(name),
                         "diff": show.strip()[-1500:]})
    return {"target": target, "modules": modules, "tests": tests, "functions": patterns,
            "mutants": len(status), "not_run": not_run, "counts": counts, "killed": killed, "survived": survived,
            "score_all": killed / len(status) if status else float("nan"),
            "score_reached": killed / reached if reached else float("nan"),
            "unexplained": sum(e["reason"] is None for e in left), "wall_s": wall,
            # mutmut's own rate over the mutants it ran (after its stats and clean runs)
            "s_per_mutant": 1.0 / float(rate.group(1)) if rate and float(rate.group(1)) > 0 else None,
            "load_1min": [round(load_before[0], 1), round(load_after[0], 1)],
            "rerun": None if earlier is None else {"mutants": len(names), "first_run_wall_s": earlier.get("wall_s"),
                                                   "first_run_s_per_mutant": earlier.get("s_per_mutant")},
            "survivors": left, "status": status, "mutmut_tail": (res.stdout + res.stderr)[-1500:]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("targets", nargs="*", default=list(TARGETS))
    ap.add_argument("--max-children", type=int, default=2)
    ap.add_argument("--collect-only", action="store_true",
                    help="read the verdicts of an earlier (possibly stopped) run; run nothing")
    ap.add_argument("--survivors-only", action="store_true",
                    help="run again only the mutants the recorded run did not kill (after adding tests)")
    ap.add_argument("--reasons-only", action="store_true",
                    help="refresh the recorded survivors' reasons from EXPLAINED; run nothing")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "mutation.json"))
    args = ap.parse_args(argv)
    path = Path(args.out)
    data = json.loads(path.read_text()) if path.exists() else {"targets": {}}
    if args.reasons_only:
        for t in args.targets:
            rec = data["targets"].get(t, {})
            for e in rec.get("survivors", []):
                e["reason"] = EXPLAINED.get(e["mutant"])
            if "survivors" in rec:
                rec["unexplained"] = sum(e["reason"] is None for e in rec["survivors"])
        path.write_text(json.dumps(data, indent=1))
        return 0
    for t in args.targets:
        old = data["targets"].get(t, {})
        if args.survivors_only and "status" not in old:
            raise SystemExit(f"{t}: no recorded verdicts to start from; run it in full first")
        rec = run(t, args.max_children, args.collect_only, old if args.survivors_only else None)
        if args.collect_only and old.get("wall_s"):    # the run's own time, not the re-read's
            rec.update({k: old.get(k) for k in ("wall_s", "s_per_mutant", "load_1min", "mutmut_tail")})
        rec["command"] = f"nice -n 10 python benchmarks/mutation.py {t} --max-children 1" + (
            " (then --survivors-only after the new tests)" if args.survivors_only or (args.collect_only and old.get("rerun")) else "")
        data["targets"][t] = rec
        print(f"{t:20s} {rec['mutants']:4d} mutants {rec['counts']} score {rec['score_all']:.1%} of all, "
              f"{rec['score_reached']:.1%} of those reached, {rec['unexplained']} left unexplained "
              f"({rec['wall_s']:.0f} s)", flush=True)
        path.write_text(json.dumps(data, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
