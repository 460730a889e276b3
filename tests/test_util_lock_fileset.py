"""The folder lock and the file set (util/lock.py, util/atomic.py): one writer per folder,
a run's files appear as one set, what killed writers leave is cleaned."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from servogen.errors import OutputError
from servogen.util.atomic import SET_LIST, clean_stale, file_set
from servogen.util.lock import LOCK_NAME, folder_lock


def test_second_writer_is_refused_with_the_owner(tmp_path):
    code = ("import sys, time; from servogen.util.lock import folder_lock\n"
            f"with folder_lock({str(tmp_path)!r}, 'servogen simulate paper-circle'):\n"
            "    print('locked', flush=True); time.sleep(30)\n")
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "locked"
        with pytest.raises(OutputError, match=r"in use by servogen simulate paper-circle \(pid "
                           + str(p.pid)):
            with folder_lock(tmp_path):
                pass
    finally:
        p.kill()
        p.wait()
    with folder_lock(tmp_path, "me") as lock:  # the dead owner's lock went with it
        assert lock.read_text().startswith("me (pid ")


def test_lock_does_not_follow_a_planted_symlink(tmp_path):
    victim = tmp_path / "victim"
    victim.write_text("keep me")
    out = tmp_path / "out"
    out.mkdir()
    (out / LOCK_NAME).symlink_to(victim)
    with pytest.raises(OutputError, match="symbolic link"):
        with folder_lock(out):
            pass
    assert victim.read_text() == "keep me"


def test_file_set_replaces_the_previous_set_manifest_last(tmp_path):
    with file_set(tmp_path, "summary.json") as fs:
        fs.path("a.txt").write_text("1")
        fs.path("old-only.txt").write_text("x")
        fs.path("summary.json").write_text("{}")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [SET_LIST, "a.txt", "old-only.txt", "summary.json"])
    with file_set(tmp_path, "summary.json") as fs:
        fs.path("a.txt").write_text("2")
        fs.path("summary.json").write_text('{"run": 2}')
    assert (tmp_path / "a.txt").read_text() == "2"
    assert not (tmp_path / "old-only.txt").exists()  # the previous set's file is gone
    assert (tmp_path / "summary.json").read_text() == '{"run": 2}'
    assert not list(tmp_path.glob(".partial-*"))


def test_failed_set_leaves_the_previous_one(tmp_path):
    with file_set(tmp_path, "summary.json") as fs:
        fs.path("a.txt").write_text("1")
        fs.path("summary.json").write_text("{}")
    with pytest.raises(RuntimeError):
        with file_set(tmp_path, "summary.json") as fs:
            fs.path("a.txt").write_text("2")
            raise RuntimeError("writer failed")
    assert (tmp_path / "a.txt").read_text() == "1"
    assert (tmp_path / "summary.json").is_file()
    assert not list(tmp_path.glob(".partial-*"))


def test_a_set_without_its_manifest_is_refused(tmp_path):
    with pytest.raises(OutputError, match="no manifest"):
        with file_set(tmp_path, "summary.json") as fs:
            fs.path("a.txt").write_text("1")
    assert not (tmp_path / "a.txt").exists()


def test_kill_between_renames_never_leaves_a_manifest_beside_new_files(tmp_path):
    with file_set(tmp_path, "summary.json") as fs:
        fs.path("a.txt").write_text("old")
        fs.path("summary.json").write_text("old")
    code = ("import os; from servogen.util import atomic\n"
            "real = atomic._commit\n"
            "def dying(tmp, path):\n"
            "    real(tmp, path)\n"
            "    if path.name == 'a.txt': os._exit(9)\n"
            "atomic._commit = dying\n"
            f"with atomic.file_set({str(tmp_path)!r}, 'summary.json') as fs:\n"
            "    fs.path('a.txt').write_text('new'); fs.path('summary.json').write_text('new')\n")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 9
    assert (tmp_path / "a.txt").read_text() == "new"
    assert not (tmp_path / "summary.json").exists()  # incomplete: no manifest of the old run
    assert list(tmp_path.glob(".partial-*"))          # left by the killed writer ...
    assert clean_stale(tmp_path)                       # ... and cleaned by the next one
    assert not list(tmp_path.glob(".partial-*"))


def test_clean_stale_keeps_live_writers_files(tmp_path):
    mine = tmp_path / f".x.{os.getpid()}.abcd.tmp"
    mine.write_text("")
    dead = tmp_path / ".x.999999999.abcd.tmp"
    dead.write_text("")
    assert clean_stale(tmp_path) == [dead]
    assert mine.exists()


def test_file_names_are_plain(tmp_path):
    with pytest.raises(ValueError):
        with file_set(tmp_path, "summary.json") as fs:
            fs.path("../escape.txt")


def test_file_set_with_a_sub_folder(tmp_path):
    with file_set(tmp_path, "summary.json") as fs:
        fs.path("figures/image.png").write_text("1")
        fs.path("figures/old.png").write_text("x")
        fs.path("summary.json").write_text("{}")
    assert (tmp_path / "figures" / "image.png").read_text() == "1"
    with file_set(tmp_path, "summary.json") as fs:
        fs.path("figures/image.png").write_text("2")
        fs.path("summary.json").write_text("{}")
    assert sorted(p.name for p in (tmp_path / "figures").iterdir()) == ["image.png"]
    assert (tmp_path / "figures" / "image.png").read_text() == "2"
    with file_set(tmp_path, "summary.json") as fs:  # a set without figures: none left
        fs.path("summary.json").write_text("{}")
    assert not (tmp_path / "figures").exists()


def test_file_set_sub_folder_is_never_a_symlink(tmp_path):
    victim = tmp_path / "elsewhere"
    victim.mkdir()
    out = tmp_path / "out"
    out.mkdir()
    (out / "figures").symlink_to(victim)
    with pytest.raises(OutputError, match="symbolic link"):
        with file_set(out, "summary.json") as fs:
            fs.path("figures/image.png").write_text("1")
            fs.path("summary.json").write_text("{}")
    assert list(victim.iterdir()) == []
    assert not list(out.glob(".partial-*"))
    for bad in ("a/b/c.png", "../x.png", "figures/..", "/abs.png"):
        with pytest.raises(ValueError):
            with file_set(out, "summary.json") as fs:
                fs.path(bad)
