"""Issue 27: an output directory knows its own files; the user's are never touched."""

from __future__ import annotations

import pytest

from hftpc_bench.errors import InputError
from hftpc_bench.storage.ownership import claim, read_record, record_files, remove_recorded
from hftpc_bench.storage.run_dir import new_run_dir, out_path


def test_a_folder_of_user_files_is_refused_with_or_without_force(tmp_path):
    (tmp_path / "figures").mkdir()
    (tmp_path / "figures" / "thesis.png").write_bytes(b"mine")
    (tmp_path / "report.html").write_text("mine")
    for force in (False, True):
        with pytest.raises(InputError, match="not empty and is not a run directory"):
            new_run_dir("results", "x", out=tmp_path, force=force)
    assert (tmp_path / "report.html").read_text() == "mine"
    assert (tmp_path / "figures" / "thesis.png").exists()


def test_force_removes_only_the_recorded_files(tmp_path):
    d = tmp_path / "r"
    d.mkdir()
    record_files(d, "run", ["manifest.json", "figures/a.png", "steps.partial/"])
    for name in ("manifest.json", "figures/a.png", "figures/mine.png", "steps.partial/p",
                 "notes.txt"):
        (d / name).parent.mkdir(parents=True, exist_ok=True)
        (d / name).write_text("x")
    remove_recorded(d, ())
    assert sorted(p.relative_to(d).as_posix() for p in d.rglob("*") if p.is_file()) == [
        "figures/mine.png", "notes.txt"]


def test_a_record_cannot_point_outside(tmp_path):
    d = tmp_path / "r"
    d.mkdir()
    (tmp_path / "victim").write_text("x")
    record_files(d, "run", ["../victim", "/etc/passwd"])
    remove_recorded(d, ())
    assert (tmp_path / "victim").exists()


def test_an_older_run_without_a_record_is_still_a_run(tmp_path):
    (tmp_path / "manifest.json").write_text("{}")
    claim(tmp_path, "run", ("manifest.json",), "run directory")  # no error
    with pytest.raises(InputError, match="not a suite directory"):
        claim(tmp_path, "suite", ("report.json", "tasks.json"), "suite directory")


def test_a_run_records_its_files(tmp_path):
    run_dir, lock = new_run_dir("results", "x", out=tmp_path / "r")
    lock.release()
    assert read_record(run_dir)["kind"] == "run"
    assert "manifest.json" in read_record(run_dir)["files"]


@pytest.mark.parametrize("out, fragment", [
    ("", "name is empty"),
    ("o" * 300, "too long"),
])
def test_unusable_output_paths(tmp_path, out, fragment):
    with pytest.raises(InputError, match=fragment):
        out_path(out)


def test_a_link_loop_as_output(tmp_path):
    (tmp_path / "loop").symlink_to("loop")
    with pytest.raises(InputError, match="loops"):
        out_path(tmp_path / "loop")


def test_a_sweep_into_a_folder_of_user_files_is_refused(tmp_path):
    from hftpc_bench.studies.sweep.store import lock_out

    (tmp_path / "aggregate.md").write_text("mine")
    with pytest.raises(InputError, match="not a sweep directory"):
        lock_out(tmp_path)
