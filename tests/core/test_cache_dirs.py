"""Where the caches live (core/cache_dirs): a candidate in the shared temporary directory is used only
when it is this user's and nobody else can write into it (the caches hold programs resetfx runs: a
Verilator model, a compiled kernel); the HDL cache is per user (``~/.cache/resetfx/hdl``), never the
shared ``<tmp>/resetfx-hdl`` of earlier versions; a folder named by a variable is the user's choice."""
import os
import stat
import tempfile

import pytest

from resetfx.core import cache_dirs
from resetfx.toolchain import hdl_work


@pytest.fixture
def fake_tmp(tmp_path, monkeypatch):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "gettempdir", lambda: str(tmp))
    return tmp


def test_a_new_folder_in_the_shared_tmp_is_made_private(fake_tmp):
    got = cache_dirs.first_writable([fake_tmp / "resetfx-kernels-1"])
    assert got == fake_tmp / "resetfx-kernels-1"
    assert stat.S_IMODE(os.stat(got).st_mode) & 0o077 == 0 and cache_dirs.private(got)


def test_a_shared_tmp_folder_others_can_write_is_skipped(fake_tmp, tmp_path):
    planted = fake_tmp / "resetfx-hdl-0"
    planted.mkdir()
    os.chmod(planted, 0o777)                  # what another user's umask-0 run (or an attacker) leaves
    second = tmp_path / "home" / ".cache" / "resetfx" / "hdl"
    assert cache_dirs.first_writable([planted, second]) == second
    os.chmod(planted, 0o755)
    assert cache_dirs.first_writable([planted, second]) == planted


def test_a_shared_tmp_folder_of_another_user_is_skipped(fake_tmp, monkeypatch):
    planted = fake_tmp / "resetfx-kernels-0"
    planted.mkdir(mode=0o700)
    assert cache_dirs.private(planted)
    # the folder's owner is not the user running resetfx (seen from that user: no chown, no root)
    owner = os.stat(planted).st_uid
    monkeypatch.setattr(os, "getuid", lambda: owner + 1)
    assert not cache_dirs.private(planted)
    assert cache_dirs.first_writable([planted]) is None


def test_a_folder_outside_the_shared_tmp_is_not_judged(tmp_path, fake_tmp):
    team = tmp_path / "team-cache"
    team.mkdir()
    os.chmod(team, 0o777)                     # a group cache the user chose
    assert cache_dirs.first_writable([team]) == team


def test_the_hdl_cache_is_per_user(tmp_path, fake_tmp, monkeypatch):
    monkeypatch.delenv(hdl_work.CACHE_ENV, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert hdl_work.default_workdir() == tmp_path / "xdg" / "resetfx" / "hdl"
    monkeypatch.setenv("XDG_CACHE_HOME", "/proc/no-cache-here")          # no home cache: a private tmp one
    uid = os.getuid()
    assert hdl_work.default_workdir() == fake_tmp / f"resetfx-hdl-{uid}"
    assert cache_dirs.private(fake_tmp / f"resetfx-hdl-{uid}")
    monkeypatch.setenv(hdl_work.CACHE_ENV, str(tmp_path / "mine"))
    assert hdl_work.default_workdir() == tmp_path / "mine"
