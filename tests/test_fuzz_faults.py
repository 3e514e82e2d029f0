"""Fault injection: a smoothing solver that raises or runs out of iterations ends the plan as a
status with the reason (exit 1, one line), never as an exception."""

from __future__ import annotations

import dataclasses
import tomllib

import pytest

from job_texts import tiny_saddle
from orient_opt.job import parse_job

TINY = tiny_saddle()


@pytest.fixture
def tiny_job(tmp_path):
    p = tmp_path / "tiny.toml"
    p.write_text(TINY)
    return p


def _raising(problem, *, initial=None, options=None):
    raise RuntimeError("factorization failed: matrix not positive definite")


def test_a_solver_that_raises_ends_as_an_infeasible_status_with_the_reason(monkeypatch):
    import orient_opt.optimize.ipm_backend as ipm
    from orient_opt import plan
    monkeypatch.setattr(ipm, "solve", _raising)
    result = plan(parse_job(tomllib.loads(TINY)))
    assert result.status == "infeasible"
    assert any("solver_error" in r and "banded-ipm backend failed: RuntimeError" in r for r in result.reasons)
    assert result.smoothing["status"] == "solver_error"


def test_the_cli_reports_a_failing_solver_in_one_line_exit_1(monkeypatch, tiny_job, tmp_path, capsys):
    import orient_opt.optimize.ipm_backend as ipm
    from orient_opt.cli import main
    monkeypatch.setattr(ipm, "solve", _raising)
    rc = main(["plan", str(tiny_job), "--out", str(tmp_path / "out"), "--quiet", "--no-report"])
    err = capsys.readouterr().err
    assert rc == 1 and len(err.strip().splitlines()) == 1 and "RuntimeError" in err
    assert not (tmp_path / "out" / "program.ngc").exists() and (tmp_path / "out" / "plan.json").exists()


def test_a_solver_out_of_iterations_ends_as_a_status_with_the_reason(monkeypatch):
    import orient_opt.optimize.ipm_backend as ipm
    from orient_opt import plan
    real = ipm.solve

    def out_of_iterations(problem, *, initial=None, options=None):
        r = real(problem, initial=initial, options={"max_sqp": 1})
        return dataclasses.replace(r, status="max_iter", reason="iteration limit (max_sqp = 1) reached")

    monkeypatch.setattr(ipm, "solve", out_of_iterations)
    result = plan(parse_job(tomllib.loads(TINY)))
    assert result.status == "infeasible" and result.smoothing["status"] == "max_iter"
    assert "smoothing: max_iter: iteration limit (max_sqp = 1) reached" in result.reasons
