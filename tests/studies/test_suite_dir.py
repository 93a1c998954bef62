"""Issue 27: a suite directory is as safe as a run's: one writer, no user files, no links."""

from __future__ import annotations

import pytest

from hftpc_bench.errors import InputError
from hftpc_bench.storage.ownership import read_record
from hftpc_bench.studies.suite_dir import lock_suite_dir


def test_a_second_suite_into_one_directory_gets_a_lock_error(tmp_path):
    lock = lock_suite_dir(tmp_path / "o")
    try:
        with pytest.raises(InputError, match="being written by another process"):
            lock_suite_dir(tmp_path / "o")
    finally:
        lock.release()
    lock_suite_dir(tmp_path / "o").release()  # free again
    assert read_record(tmp_path / "o")["kind"] == "suite"


def test_a_folder_of_user_files_and_a_linked_figures_are_refused(tmp_path):
    (tmp_path / "u").mkdir()
    (tmp_path / "u" / "report.md").write_text("mine")
    with pytest.raises(InputError, match="not a suite directory"):
        lock_suite_dir(tmp_path / "u")
    (tmp_path / "s").mkdir()
    (tmp_path / "s" / "figures").symlink_to(tmp_path, target_is_directory=True)
    with pytest.raises(InputError, match="symbolic link"):
        lock_suite_dir(tmp_path / "s")


def test_a_set_name_with_a_path_is_refused(tmp_path):
    from benchmarks import hostile
    from hftpc_bench.spec.testsets import load_testset

    hostile.w(tmp_path, "p.yaml", hostile.tiny())
    hostile.w(tmp_path, "set.yaml", "name: x/../../../escaped\nproblems:\n  - file: p.yaml\n"
                                    "    provenance: t\n")
    with pytest.raises(InputError) as info:
        load_testset(tmp_path / "set.yaml")
    assert info.value.key == "name"


def test_a_huge_generate_block_is_refused_up_front(tmp_path):
    from benchmarks import hostile
    from hftpc_bench.spec.testsets import load_testset

    hostile.w(tmp_path, "set.yaml", "name: big\ngenerate: {count: 10000, seed: 1, n: [200, 200], "
                                    "m: [1, 2], L: [20, 20]}\n")
    with pytest.raises(InputError, match="GB for their text") as info:
        load_testset(tmp_path / "set.yaml")
    assert info.value.key == "generate"


def test_a_non_utf8_problem_file_names_it(tmp_path):
    from benchmarks import hostile
    from hftpc_bench.spec.testsets import load_testset

    (tmp_path / "p.yaml").write_bytes(b"\xff\xfe name: x\n")
    hostile.w(tmp_path, "set.yaml", "name: s\nproblems:\n  - file: p.yaml\n    provenance: t\n")
    with pytest.raises(InputError, match="p.yaml"):
        load_testset(tmp_path / "set.yaml")
