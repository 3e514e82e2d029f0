"""The CLI on bad input: exit 2, one line on stderr, no traceback, nothing written."""

import json
import subprocess
import sys
import textwrap

import pytest

from job_texts import BALL_TOOL

GOOD = '\n[job]\nname = "t"\n[surface]\ngenerator = "saddle"\n' + BALL_TOOL


def run_cli(*args, cwd=None, timeout=120):
    return subprocess.run([sys.executable, "-m", "orient_opt", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=timeout)


BAD_JOBS = {
    "toml_syntax": (GOOD + "\n[feed\n", "TOML syntax error"),
    "unknown_key": (GOOD + "\n[feed]\nfeedrate = 10\n", "feed.feedrate: unknown key"),
    "wrong_type": (GOOD + '\n[feed]\nfeed_mm_min = "fast"\n', "feed.feed_mm_min"),
    "missing_file": (GOOD.replace('generator = "saddle"', 'json = "missing.json"'), "surface.json: file not found"),
    "negative_tolerance": (GOOD + "\n[toolpath]\nchord_tol = -1\n", "toolpath.chord_tol"),
    "negative_tool_size": (GOOD.replace("diameter = 6.0", "diameter = -6.0"), "tool"),
    "unknown_preset": (GOOD + '\n[machine]\npreset = "no-such-machine"\n', "no-such-machine"),
}


@pytest.mark.parametrize("case", sorted(BAD_JOBS))
def test_bad_job_exits_2_with_one_line_and_writes_nothing(tmp_path, case):
    text, needle = BAD_JOBS[case]
    job = tmp_path / "job.toml"
    job.write_text(textwrap.dedent(text))
    out = tmp_path / "out"
    r = run_cli("plan", str(job), "--out", str(out), "--quiet")
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert "Traceback" not in r.stderr
    assert needle in lines[0]
    assert not out.exists() or not any(out.iterdir())


def test_check_accepts_the_demo_job():
    from orient_opt.job import DEMO_JOB
    r = run_cli("check", str(DEMO_JOB))
    assert r.returncode == 0, r.stderr
    assert "ok" in r.stdout


def test_missing_job_file_exits_2(tmp_path):
    r = run_cli("check", str(tmp_path / "nope.toml"))
    assert r.returncode == 2
    assert r.stderr.strip().startswith("orient-opt: error: MissingFileError: job file not found")


def test_bench_runs_outside_the_checkout_and_writes_its_results(tmp_path):
    r = run_cli("bench", "--quick", "--only", "cylinder_branch_ac", "--no-plots", "--out", "res",
                cwd=tmp_path, timeout=900)
    assert r.returncode == 0, r.stderr
    (result,) = (tmp_path / "res").glob("*-quick.json")
    data = json.loads(result.read_text())
    assert [c["case"] for c in data["cases"]] == ["cylinder_branch_ac"]
    assert data["cases"][0]["status"] == "ok" and data["command"] == "orient-opt bench --quick"
    assert "cylinder_branch_ac" in (tmp_path / "res" / result.name.replace(".json", ".md")).read_text()


def test_bench_with_an_unknown_case_exits_2_and_names_the_known_ones(tmp_path):
    r = run_cli("bench", "--quick", "--only", "no_such_case", "--out", "res", cwd=tmp_path)
    assert r.returncode == 2
    assert "no_such_case" in r.stderr and "demo_saddle_ac" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "res").exists()


def _main_without_planning(monkeypatch, argv, capsys):
    """Run the CLI in-process with the planner replaced by a tripwire: bad arguments must
    be refused before any planning work starts."""
    import orient_opt.planner as planner
    from orient_opt.cli import main

    def tripwire(*a, **k):
        raise AssertionError("planning started before the arguments were checked")

    monkeypatch.setattr(planner, "plan", tripwire)
    rc = main(argv)
    return rc, capsys.readouterr().err


def test_unknown_dialect_is_refused_before_planning_and_writes_nothing(tmp_path, monkeypatch, capsys):
    rc, err = _main_without_planning(monkeypatch, ["plan", "--dialect", "bogus", "--out",
                                                   str(tmp_path / "out"), "--quiet"], capsys)
    assert rc == 2 and len(err.strip().splitlines()) == 1
    assert "--dialect: unknown G-code dialect 'bogus'" in err and "linuxcnc-joint" in err
    assert not (tmp_path / "out").exists()


def test_unknown_dialect_in_the_job_is_refused_before_planning(tmp_path, monkeypatch, capsys):
    job = tmp_path / "job.toml"
    job.write_text(textwrap.dedent(GOOD) + '\n[output]\ndialect = "bogus"\n')
    rc, err = _main_without_planning(monkeypatch, ["plan", str(job), "--out", str(tmp_path / "o")], capsys)
    assert rc == 2 and "output.dialect: unknown G-code dialect 'bogus'" in err


def test_unknown_backend_is_refused_before_planning(tmp_path, monkeypatch, capsys):
    job = tmp_path / "job.toml"
    job.write_text(textwrap.dedent(GOOD) + '\n[smoothing]\nbackend = "gurobi"\n')
    rc, err = _main_without_planning(monkeypatch, ["check", str(job)], capsys)
    assert rc == 2 and "smoothing.backend" in err and "gurobi" in err


def test_dialect_that_cannot_drive_the_machine_is_refused_before_planning(tmp_path, monkeypatch, capsys):
    # found by the job fuzzer: refused only when the program was written, after the plan
    job = tmp_path / "job.toml"
    job.write_text(textwrap.dedent(GOOD) + '\n[machine]\npreset = "xyzbc-ht"\n')
    rc, err = _main_without_planning(monkeypatch, ["plan", str(job), "--dialect", "linuxcnc-tcp",
                                                   "--out", str(tmp_path / "o"), "--quiet"], capsys)
    assert rc == 2 and len(err.strip().splitlines()) == 1
    assert "--dialect: dialect 'linuxcnc-tcp' cannot drive machine 'xyzbc-ht'" in err
    assert not (tmp_path / "o").exists()


def test_bad_option_value_is_one_line_exit_2(capsys):
    from orient_opt.cli import main
    with pytest.raises(SystemExit) as e:
        main(["plan", "--max-cc-points", "0"])
    err = capsys.readouterr().err
    assert e.value.code == 2 and err.strip().splitlines() == [
        "orient-opt: error: plan: argument --max-cc-points: must be a whole number >= 1; received '0'"]


@pytest.mark.parametrize("key, value", [("chord_tol", "1e-7"), ("scallop_height", "1e-6")])
def test_tolerance_below_the_program_resolution_is_refused_at_once(tmp_path, key, value):
    from orient_opt.job import DEMO_JOB
    text = DEMO_JOB.read_text()
    lines = [line for line in text.splitlines() if not line.startswith(f"{key} =")]
    text = "\n".join(f"[toolpath]\n{key} = {value}" if line == "[toolpath]" else line
                     for line in lines)
    job = tmp_path / "job.toml"
    job.write_text(text)
    r = run_cli("plan", str(job), "--out", str(tmp_path / "out"), "--quiet", timeout=60)
    assert r.returncode == 2, r.stderr
    (line,) = r.stderr.strip().splitlines()
    assert f"toolpath.{key}: must be >= 0.0002 mm" in line and f"(received {float(value)!r})" in line
    assert not (tmp_path / "out").exists()


def test_max_cc_points_option_refuses_with_the_estimate_and_the_tolerances_that_fit(tmp_path):
    r = run_cli("plan", "--max-cc-points", "1000", "--out", str(tmp_path / "out"), "--quiet")
    assert r.returncode == 2, r.stderr
    (line,) = r.stderr.strip().splitlines()
    assert "WorkLimitError" in line and "need about" in line and "above max_cc_points = 1000" in line
    assert "would fit" in line
    assert not (tmp_path / "out").exists()


def test_check_names_the_step_extra_when_opencascade_is_missing(monkeypatch, capsys):
    import orient_opt.job as jobmod
    from orient_opt.cli import main
    from orient_opt.suite import SUITE_FILE

    real = jobmod._module_available
    monkeypatch.setattr(jobmod, "_module_available", lambda name: name != "OCP" and real(name))
    rc = main(["check", str(SUITE_FILE.parent / "impeller_blade.toml")])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1
    assert "MissingDependencyError" in err and "pip install 'orient_opt[step]'" in err


def test_an_interrupt_a_library_swallowed_still_ends_as_interrupted_and_writes_nothing(
        tmp_path, monkeypatch, capsys):
    import os
    import signal

    import orient_opt.planner as planner
    from orient_opt.cli import main
    from orient_opt.errors import CollisionSetupError

    def swallowing_plan(*a, **k):
        try:                            # e.g. an optional import under `except BaseException`
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(1000):
                pass
        except BaseException:
            pass
        raise CollisionSetupError("name '_ndimage_api' is not defined")

    monkeypatch.setattr(planner, "plan", swallowing_plan)
    rc = main(["plan", "--out", str(tmp_path / "out"), "--quiet"])
    assert rc == 130 and capsys.readouterr().err.strip().splitlines() == ["orient-opt: interrupted"]
    assert not (tmp_path / "out").exists()
