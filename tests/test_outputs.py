"""Plan folders are written as one set: swapped in whole, hashed in plan.json, verified on reading."""

import json
import subprocess
import sys

import pytest

from job_texts import tiny_saddle
from orient_opt import _files
from orient_opt._files import verify_output_set, write_output_set
from orient_opt.errors import InconsistentOutputError, MissingFileError, OutputError

TINY = tiny_saddle(toolpath="max_step = 4.0\n")


def run_cli(*args, cwd=None, timeout=300):
    return subprocess.run([sys.executable, "-m", "orient_opt", *map(str, args)], capture_output=True,
                          text=True, cwd=cwd, timeout=timeout)


@pytest.fixture(scope="module")
def tiny_plan():
    from orient_opt import plan
    from orient_opt.job import parse_job
    import tomllib
    return plan(parse_job(tomllib.loads(TINY)))


def _writer(files: dict):
    def write(folder):
        out = {}
        for name, text in files.items():
            (folder / name).write_text(text)
            out[name] = folder / name
        return out
    return write


# ----------------------------------------------------------------------------- the set
def test_plan_json_records_the_size_and_hash_of_every_sibling(tmp_path, tiny_plan):
    written = tiny_plan.write(tmp_path / "out")
    data = json.loads(written["plan.json"].read_text())
    assert set(data["files"]) == {"program.ngc", "toolpath.csv", "report.html", "report_data.npz"}
    for name, rec in data["files"].items():
        assert rec == _files.file_record(tmp_path / "out" / name)
    assert verify_output_set(tmp_path / "out")["job"] == "tiny"


def test_a_new_set_replaces_every_old_plan_file_and_keeps_other_files(tmp_path, tiny_plan):
    out = tmp_path / "out"
    tiny_plan.write(out)
    (out / "notes.txt").write_text("mine")
    (out / "sub").mkdir()
    (out / "sub" / "deep.txt").write_text("mine too")
    tiny_plan.write(out, report=False)
    names = sorted(p.name for p in out.iterdir())
    assert names == ["notes.txt", "plan.json", "program.ngc", "sub", "toolpath.csv"]
    assert (out / "notes.txt").read_text() == "mine" and (out / "sub" / "deep.txt").read_text() == "mine too"
    verify_output_set(out)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".out.orient-opt-")]


def test_an_infeasible_plan_does_not_leave_the_previous_program_beside_it(tmp_path, tiny_plan):
    import dataclasses
    out = tmp_path / "out"
    tiny_plan.write(out, report=False)
    bad = dataclasses.replace(tiny_plan, status="infeasible", reasons=["test"])
    bad.write(out, report=False)
    assert not (out / "program.ngc").exists()
    assert verify_output_set(out)["status"] == "infeasible"


def test_an_interrupt_while_the_report_is_written_leaves_the_previous_set_untouched(tmp_path, tiny_plan,
                                                                                      monkeypatch):
    # issue 19: files were written one by one, so an interruption left a new plan.json
    # and program beside the old report
    import dataclasses

    import orient_opt.report as report
    out = tmp_path / "out"
    tiny_plan.write(out)
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(report, "write_plan_report", interrupted)
    other = dataclasses.replace(tiny_plan, job_name="other")
    with pytest.raises(KeyboardInterrupt):
        other.write(out)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_writing_without_a_folder_exchange_still_gives_one_set(tmp_path, tiny_plan, monkeypatch):
    out = tmp_path / "out"
    tiny_plan.write(out)
    (out / "notes.txt").write_text("mine")
    monkeypatch.setattr(_files, "_exchange", lambda a, b: False)
    tiny_plan.write(out, dialect="linuxcnc-tcp", report=False)
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt", "plan.json", "program.ngc", "toolpath.csv"]
    verify_output_set(out)


def test_an_error_while_writing_leaves_the_old_set_and_no_staging_folder(tmp_path):
    out = tmp_path / "out"
    write_output_set(out, _writer({"a.txt": "old"}), {"job": "old"})

    def boom(folder):
        (folder / "toolpath.csv").write_text("half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        write_output_set(out, boom, {"job": "new"})
    assert verify_output_set(out)["job"] == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_a_staging_folder_of_a_killed_run_is_removed_by_the_next_write(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True).stdout.strip()
    stale = tmp_path / f".out.orient-opt-{dead}-deadbeef"
    stale.mkdir()
    (stale / "plan.json").write_text("{}")
    write_output_set(tmp_path / "out", _writer({}), {"job": "x"})
    assert not stale.exists()


# ----------------------------------------------------------------------------- where to write
def test_out_that_is_an_existing_file_exits_2_with_one_line_before_planning(tmp_path):
    f = tmp_path / "taken"
    f.write_text("precious")
    r = run_cli("plan", "--out", f, "--quiet")
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip().splitlines() == [r.stderr.strip()] and "Traceback" not in r.stderr
    assert "OutputError" in r.stderr and "not a folder" in r.stderr
    assert f.read_text() == "precious"


def test_plan_write_to_a_file_raises_output_error(tmp_path, tiny_plan):
    f = tmp_path / "taken"
    f.write_text("precious")
    with pytest.raises(OutputError, match="not a folder"):
        tiny_plan.write(f)
    with pytest.raises(OutputError, match="is a file"):
        tiny_plan.write(f / "below")
    assert f.read_text() == "precious"


def test_the_working_folder_is_refused_as_a_plan_folder(tmp_path, monkeypatch, tiny_plan):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(OutputError, match="working folder"):
        tiny_plan.write(".")
    assert list(tmp_path.iterdir()) == []


# ----------------------------------------------------------------------------- verification
def test_verify_refuses_a_file_that_does_not_match(tmp_path):
    out = tmp_path / "out"
    write_output_set(out, _writer({"program.ngc": "G1 X1\n", "toolpath.csv": "a\n"}), {"job": "x"})
    (out / "program.ngc").write_text("G1 X2\n")
    with pytest.raises(InconsistentOutputError, match="program.ngc does not match plan.json"):
        verify_output_set(out)


def test_verify_refuses_a_plan_file_plan_json_does_not_list(tmp_path):
    out = tmp_path / "out"
    write_output_set(out, _writer({"toolpath.csv": "a\n"}), {"job": "x"})
    (out / "program.ngc").write_text("G1 X2\n")
    with pytest.raises(InconsistentOutputError, match="program.ngc not listed"):
        verify_output_set(out)


def test_verify_refuses_a_missing_file_unless_told_otherwise(tmp_path):
    out = tmp_path / "out"
    write_output_set(out, _writer({"toolpath.csv": "a\n", "report.html": "<html>"}), {"job": "x"})
    (out / "report.html").unlink()
    with pytest.raises(InconsistentOutputError, match="report.html is missing"):
        verify_output_set(out)
    assert verify_output_set(out, complete=False)["job"] == "x"


def test_verify_refuses_a_plan_json_without_hashes_and_a_folder_without_plan_json(tmp_path):
    (tmp_path / "plan.json").write_text('{"job": "old"}')
    with pytest.raises(InconsistentOutputError, match="records no file hashes"):
        verify_output_set(tmp_path)
    (tmp_path / "plan.json").unlink()
    with pytest.raises(MissingFileError, match="holds no plan.json"):
        verify_output_set(tmp_path)


def test_report_command_refuses_a_folder_whose_files_disagree(tmp_path, tiny_plan):
    out = tmp_path / "out"
    tiny_plan.write(out)
    before = (out / "report.html").read_bytes()
    with open(out / "report_data.npz", "ab") as fh:
        fh.write(b"\0")
    r = run_cli("report", out)
    assert r.returncode == 2, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "InconsistentOutputError" in r.stderr
    assert "report_data.npz does not match" in r.stderr
    assert (out / "report.html").read_bytes() == before


def test_report_command_regenerates_a_consistent_folder_to_the_same_bytes(tmp_path, tiny_plan):
    out = tmp_path / "out"
    tiny_plan.write(out)
    (out / "report.html").unlink()
    r = run_cli("report", out)
    assert r.returncode == 0, r.stderr
    verify_output_set(out)              # the regenerated page is the recorded one


def test_exchange_swaps_two_folders_atomically(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    (a / "x").write_text("a")
    (b / "x").write_text("b")
    assert _files._exchange(a, b) is sys.platform.startswith("linux")
    if sys.platform.startswith("linux"):
        assert (a / "x").read_text() == "b" and (b / "x").read_text() == "a"


def test_program_resolution_matches_the_posts_decimals():
    from orient_opt._limits import MIN_TOLERANCE_MM, PROGRAM_RESOLUTION_MM
    from orient_opt.post._base import MM_DECIMALS
    assert PROGRAM_RESOLUTION_MM == 10.0 ** -MM_DECIMALS
    assert (3 ** 0.5) / 2 * PROGRAM_RESOLUTION_MM <= MIN_TOLERANCE_MM / 2   # rounding within half


def test_program_extensions_are_the_dialects_and_other_program_files_are_kept(tmp_path):
    from orient_opt.post import DIALECTS
    assert set(_files.PROGRAM_EXTENSIONS) == {d.extension for d in DIALECTS.values()}
    out = tmp_path / "out"
    write_output_set(out, _writer({"program.nc": "G1\n"}), {"job": "a"})
    (out / "program.txt").write_text("my notes on the program")
    write_output_set(out, _writer({"program.ngc": "G1\n"}), {"job": "b"})
    assert sorted(p.name for p in out.iterdir()) == ["plan.json", "program.ngc", "program.txt"]


def test_a_symlinked_plan_folder_stays_a_symlink(tmp_path):
    real = tmp_path / "real"
    write_output_set(real, _writer({"toolpath.csv": "a\n"}), {"job": "a"})
    (tmp_path / "link").symlink_to(real)
    write_output_set(tmp_path / "link", _writer({"toolpath.csv": "b\n"}), {"job": "b"})
    assert (tmp_path / "link").is_symlink() and verify_output_set(real)["job"] == "b"


# ----------------------------------------------------------------------------- replan's source
def test_a_program_of_a_consistent_plan_folder_passes(tmp_path, tiny_plan):
    written = tiny_plan.write(tmp_path / "out")
    _files.verify_plan_member(written["program"])


def test_a_program_whose_plan_folder_disagrees_is_refused(tmp_path, tiny_plan):
    out = tmp_path / "out"
    tiny_plan.write(out)
    with open(out / "toolpath.csv", "a") as fh:
        fh.write("0,0,0\n")
    with pytest.raises(InconsistentOutputError, match="toolpath.csv does not match"):
        _files.verify_plan_member(out / "program.ngc")


def test_a_program_the_plan_json_beside_it_does_not_list_is_refused(tmp_path, tiny_plan):
    out = tmp_path / "out"
    tiny_plan.write(out)
    (out / "program.nc").write_text("G0 X0\n")         # another dialect's program, left behind
    with pytest.raises(InconsistentOutputError, match="not listed"):
        _files.verify_plan_member(out / "program.nc")


def test_replan_refuses_a_program_whose_plan_folder_disagrees_before_any_work(tmp_path, tiny_plan, capsys):
    from orient_opt.cli import main
    out = tmp_path / "out"
    tiny_plan.write(out, report=False)
    with open(out / "toolpath.csv", "a") as fh:
        fh.write("0,0,0\n")
    rc = main(["replan", str(out / "program.ngc"), "--machine", "xyzac-trt", "--out", str(tmp_path / "re"),
               "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    assert "InconsistentOutputError" in err and "toolpath.csv does not match" in err
    assert not (tmp_path / "re").exists()


def test_a_program_outside_a_plan_folder_is_not_checked(tmp_path):
    (tmp_path / "program.ngc").write_text("G0 X0\n")
    (tmp_path / "part.ngc").write_text("G0 X0\n")
    _files.verify_plan_member(tmp_path / "program.ngc")
    (tmp_path / "plan.json").write_text("{}")
    _files.verify_plan_member(tmp_path / "part.ngc")     # not a plan output
