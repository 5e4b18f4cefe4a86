"""Output folders, files and tool child processes (issue 10, parts 4 and 5).

Each test pins one rule of ``resetfx.reports.outputs`` / ``resetfx.toolchain.run`` by its observable effect: the
mode of a written file, the exit status and the single stderr line of a refused path, what is (not)
left in a folder, which processes are (not) still running.
"""
from __future__ import annotations

import errno
import fcntl
import json
import os
import shutil
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

from resetfx.app import cli
from resetfx.reports import outputs
from resetfx.toolchain import run as toolrun
from resetfx.app.build import manifest_files
from resetfx.core.errors import OutputDirError, ToolMissingError
from resetfx.reports.outputs import MARKER, OutputBusyError, OutputDir

SRC = str(Path(__file__).resolve().parents[2] / "src")


def _env():
    return {**os.environ, "PYTHONPATH": SRC + os.pathsep + os.environ.get("PYTHONPATH", "")}


def _tree(root: Path) -> dict[str, bytes | None]:
    """Every entry below root (None for folders), to show that nothing changed."""
    out = {}
    for p in sorted(root.rglob("*")):
        rel = str(p.relative_to(root))
        out[rel] = None if p.is_dir() and not p.is_symlink() else (os.readlink(p).encode() if p.is_symlink() else p.read_bytes())
    return out


def _main(capsys, *argv) -> tuple[int, list[str]]:
    rc = cli.main(list(argv))
    err = capsys.readouterr().err
    return rc, err.splitlines()


# ---------------------------------------------------------------------------------------------
# permissions follow the umask
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("mask,mode", [(0o022, 0o644), (0o002, 0o664)])
def test_files_get_the_mode_the_umask_gives(tmp_path, mask, mode):
    code = (f"import os, sys; os.umask({mask}); from resetfx.reports.outputs import OutputDir; from resetfx.app.cli import main\n"
            f"o = OutputDir(sys.argv[1]); o.write_text('a.txt', 'x'); o.sub('s').write_bytes('b.bin', b'y')\n"
            f"sys.exit(main(['init', sys.argv[2]]))")
    r = subprocess.run([sys.executable, "-c", code, str(tmp_path / "out"), str(tmp_path / "spec.toml")],
                       env=_env(), capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    for p in (tmp_path / "out" / "a.txt", tmp_path / "out" / "s" / "b.bin", tmp_path / "out" / MARKER,
              tmp_path / "spec.toml"):
        assert stat.S_IMODE(p.stat().st_mode) == mode, p


# ---------------------------------------------------------------------------------------------
# one run per folder
# ---------------------------------------------------------------------------------------------

def _hold_lock(folder: Path) -> int:
    """Lock ``folder`` as another resetfx process would (an independent open file description)."""
    fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    return fd


def test_second_run_on_a_locked_folder_stops_with_one_line(tmp_path):
    out = tmp_path / "out"
    OutputDir(out).write_text("keep.txt", "first run")
    before = _tree(out)
    fd = _hold_lock(out)
    try:
        r = subprocess.run([sys.executable, "-m", "resetfx", "analyse", "-o", str(out), "-q"], env=_env(),
                           capture_output=True, text=True, timeout=300)
    finally:
        os.close(fd)
    assert r.returncode == 3
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and "in use by another resetfx run" in lines[0] and "Traceback" not in r.stderr
    assert _tree(out) == before


def test_one_process_can_open_its_own_folder_twice(tmp_path):
    a = OutputDir(tmp_path / "o")
    b = OutputDir(tmp_path / "o")      # the same process: shares the lock, no self-deadlock
    b.write_text("x", "1")
    a.write_text("y", "2")
    fd = os.open(tmp_path / "o", os.O_RDONLY)
    try:
        with pytest.raises(BlockingIOError):   # still held for other processes
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        del a, b
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)   # released once nothing uses it
    finally:
        os.close(fd)


def test_busy_is_an_environment_problem(tmp_path):
    (tmp_path / "o").mkdir()
    fd = _hold_lock(tmp_path / "o")
    try:
        with pytest.raises(OutputBusyError):
            OutputDir(tmp_path / "o")
    finally:
        os.close(fd)


# ---------------------------------------------------------------------------------------------
# subfolders: the same checks, no links out of the folder
# ---------------------------------------------------------------------------------------------

def test_symlinked_subfolder_is_refused_and_the_users_file_untouched(tmp_path):
    mine = tmp_path / "my_src"
    mine.mkdir()
    (mine / "picglp_seq1.c").write_text("/* my hand-tuned controller */\n")
    root = OutputDir(tmp_path / "gen")
    os.symlink(mine, tmp_path / "gen" / "picglp_seq1")
    with pytest.raises(OutputDirError, match="symbolic link"):
        root.sub("picglp_seq1")
    with pytest.raises(OutputDirError, match="symbolic link"):
        root.write_text("picglp_seq1/picglp_seq1.c", "overwritten")
    assert (mine / "picglp_seq1.c").read_text() == "/* my hand-tuned controller */\n"
    assert sorted(os.listdir(mine)) == ["picglp_seq1.c"]


def test_subfolder_of_foreign_files_needs_force(tmp_path):
    root = OutputDir(tmp_path / "gen")
    (tmp_path / "gen" / "code").mkdir()
    (tmp_path / "gen" / "code" / "notes.txt").write_text("mine")
    with pytest.raises(OutputDirError, match="did not make"):
        root.sub("code")
    assert not (tmp_path / "gen" / "code" / MARKER).exists()
    OutputDir(tmp_path / "gen", force=True).sub("code").write_text("a.c", "x")
    assert (tmp_path / "gen" / "code" / "notes.txt").read_text() == "mine"


@pytest.mark.parametrize("name", ["..", "../x", "/etc", "a/../../b", "", "."])
def test_sub_and_file_names_stay_inside(tmp_path, name):
    root = OutputDir(tmp_path / "gen")
    with pytest.raises(OutputDirError):
        root.sub(name)
    with pytest.raises(OutputDirError):
        root.write_text(name, "x")
    assert sorted(os.listdir(tmp_path)) == ["gen"]


# ---------------------------------------------------------------------------------------------
# files of an earlier run that this run no longer writes
# ---------------------------------------------------------------------------------------------

def _run_writing(folder: Path, files: dict[str, str], kind: str = "generate") -> list[Path]:
    with outputs.session(kind):
        o = OutputDir(folder)
        for name, text in files.items():
            if "/" in name:
                sub, leaf = name.split("/", 1)
                o.sub(sub).write_text(leaf, text)
            else:
                o.write_text(name, text)
        return outputs.finish_all()


def test_stale_firmware_removed_users_files_kept(tmp_path):
    d = tmp_path / "fw"
    _run_writing(d, {"old_design.c": "int old;\n", "old_design.v": "module old; endmodule\n",
                     "edited.c": "as generated\n", "manifest.json": "{}\n", "seq3/seq3.c": "x\n"})
    (d / "notes.txt").write_text("the user's own file")
    (d / "edited.c").write_text("the user edited this generated file")
    removed = _run_writing(d, {"new_design.c": "int new;\n", "manifest.json": '{"new": 1}\n'})
    assert sorted(p.name for p in removed) == ["old_design.c", "old_design.v", "seq3.c"]
    assert sorted(os.listdir(d)) == [MARKER, "edited.c", "manifest.json", "new_design.c", "notes.txt"]
    assert (d / "notes.txt").read_text() == "the user's own file"
    assert (d / "edited.c").read_text() == "the user edited this generated file"


def test_an_unfinished_run_removes_nothing_and_the_next_one_catches_up(tmp_path):
    d = tmp_path / "fw"
    _run_writing(d, {"a.c": "1"})
    with outputs.session("generate"):    # a run that fails before finishing
        OutputDir(d).write_text("b.c", "2")
    assert sorted(os.listdir(d)) == [MARKER, "a.c", "b.c"]
    _run_writing(d, {"c.c": "3"})
    assert sorted(os.listdir(d)) == [MARKER, "c.c"]


def test_the_record_is_data_it_cannot_name_paths_outside(tmp_path):
    outside = tmp_path / "victim.txt"
    outside.write_text("keep")
    d = tmp_path / "fw"
    _run_writing(d, {"a.c": "1"})
    import hashlib
    sha = hashlib.sha256(b"keep").hexdigest()
    with open(d / MARKER, "a") as fh:
        fh.write(f"{sha} generate ../victim.txt\n{sha} generate {outside}\n{sha} generate link/victim.txt\n")
    os.symlink(tmp_path, d / "link")
    _run_writing(d, {"b.c": "2"})
    assert outside.read_text() == "keep"


def test_another_commands_files_are_not_stale(tmp_path):
    d = tmp_path / "out"
    _run_writing(d, {"ctrl.c": "int c;\n", "manifest.json": "{}\n"}, kind="generate")
    _run_writing(d, {"verify.json": "{}\n"}, kind="verify")       # generate then verify, one folder
    assert sorted(os.listdir(d)) == [MARKER, "ctrl.c", "manifest.json", "verify.json"]
    _run_writing(d, {"other.c": "int o;\n", "manifest.json": "{}\n"}, kind="generate")
    assert sorted(os.listdir(d)) == [MARKER, "manifest.json", "other.c", "verify.json"]


def test_fuzz_reproducers_accumulate(tmp_path):
    d = tmp_path / "fz"
    _run_writing(d, {"fail_1_0.json": "{}\n", "fuzz_summary.json": "1\n"}, kind="fuzz")
    _run_writing(d, {"fail_2_3.json": "{}\n", "fuzz_summary.json": "2\n"}, kind="fuzz")
    assert sorted(os.listdir(d)) == [MARKER, "fail_1_0.json", "fail_2_3.json", "fuzz_summary.json"]


def test_cli_generate_twice_removes_the_earlier_designs_firmware(tmp_path, capsys):
    d = tmp_path / "gen"
    assert _main(capsys, "generate", "-o", str(d), "--name", "first", "--no-verilog", "-q")[0] == 0
    (d / "mine.txt").write_text("mine")
    assert _main(capsys, "generate", "-o", str(d), "--name", "second", "--no-verilog", "-q")[0] == 0
    names = sorted(os.listdir(d))
    assert "first.c" not in names and "first.h" not in names and {"second.c", "second.h", "mine.txt"} <= set(names)
    listed = set(json.loads((d / "manifest.json").read_text())["files"])
    assert listed == {n for n in names if n not in (MARKER, "manifest.json", "mine.txt")}


# ---------------------------------------------------------------------------------------------
# the build manifest's file list
# ---------------------------------------------------------------------------------------------

def test_manifest_lists_files_of_a_folder_called_build(tmp_path):
    root = tmp_path / "build"
    for rel in ("report.md", "code/c.c", "verify/verify.json", "verify/build/harness", "verify/build/x/sim",
                "analysis/build/keep.png", MARKER, "code/" + MARKER, "code/.c.c.abc.tmp"):
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text("x")
    assert manifest_files(root) == ["analysis/build/keep.png", "code/c.c", "report.md", "verify/verify.json"]


# ---------------------------------------------------------------------------------------------
# init
# ---------------------------------------------------------------------------------------------

def test_init_leaves_the_users_tmp_file_alone(tmp_path, capsys):
    (tmp_path / "X.tmp").write_text("my scratch notes")
    rc, err = _main(capsys, "init", str(tmp_path / "X"))
    assert rc == 0 and err == []
    assert (tmp_path / "X.tmp").read_text() == "my scratch notes"
    assert "[controller]" in (tmp_path / "X").read_text()
    assert sorted(os.listdir(tmp_path)) == ["X", "X.tmp"]


# ---------------------------------------------------------------------------------------------
# bad output paths: one line, the right status, nothing created
# ---------------------------------------------------------------------------------------------

@pytest.fixture
def mount_tmpfs(tmp_path):
    """Mount a small tmpfs (``opts``) below tmp_path; None where mounting is not allowed."""
    mounted = []

    def mount(opts: str) -> Path | None:
        m = tmp_path / f"mnt{len(mounted)}"
        m.mkdir()
        r = subprocess.run(["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(m)], capture_output=True)
        if r.returncode != 0:
            return None
        mounted.append(m)
        return m
    yield mount
    for m in mounted:
        subprocess.run(["umount", "-l", str(m)], capture_output=True)


def _fill(m: Path) -> None:
    try:
        with open(m / "fill", "wb") as fh:
            while True:
                fh.write(b"\0" * 4096)
                fh.flush()
    except OSError as exc:
        assert exc.errno == errno.ENOSPC


def _case(kind: str, tmp_path: Path, mount_tmpfs, monkeypatch) -> tuple[str, Path]:
    """(path argument, folder whose content must not change) for one bad-path case."""
    if kind == "empty":
        return "", tmp_path
    if kind == "below_file":
        (tmp_path / "f").write_text("x")
        return str(tmp_path / "f" / "sub"), tmp_path
    if kind == "a_file":
        (tmp_path / "f").write_text("x")
        return str(tmp_path / "f"), tmp_path
    if kind == "dangling":
        os.symlink(tmp_path / "nowhere", tmp_path / "dl")
        return str(tmp_path / "dl"), tmp_path
    if kind == "folder":
        (tmp_path / "adir").mkdir()
        return str(tmp_path / "adir"), tmp_path
    if kind == "proc":
        return "/proc/x/out", tmp_path
    if kind in ("readonly", "full"):
        m = mount_tmpfs("ro,size=64k" if kind == "readonly" else "size=64k")
        if m is None:     # no mount here: the OS call fails as it would on such a file system
            m = tmp_path / "m"
            m.mkdir()
            code = errno.EROFS if kind == "readonly" else errno.ENOSPC

            def fail(*a, **k):
                raise OSError(code, os.strerror(code), str(m))
            monkeypatch.setattr(outputs.tempfile, "mkstemp", fail)
            monkeypatch.setattr(Path, "mkdir", fail)
        elif kind == "full":
            _fill(m)
        return str(m / "out"), m
    raise AssertionError(kind)


OUT_CASES = [("empty", 2), ("below_file", 2), ("a_file", 2), ("dangling", 2), ("proc", 3), ("readonly", 3),
             ("full", 3)]
INIT_CASES = [("empty", 2), ("below_file", 2), ("folder", 2), ("dangling", 2), ("readonly", 3), ("full", 3)]


@pytest.mark.parametrize("kind,status", OUT_CASES)
def test_bad_output_folder(kind, status, tmp_path, mount_tmpfs, monkeypatch, capsys):
    arg, watched = _case(kind, tmp_path, mount_tmpfs, monkeypatch)
    before = _tree(watched)
    rc, err = _main(capsys, "analyse", "-o", arg, "-q")
    assert rc == status
    assert len(err) == 1 and err[0].startswith("resetfx: ") and "Traceback" not in err[0], err
    monkeypatch.undo()
    assert _tree(watched) == before


@pytest.mark.parametrize("kind,status", INIT_CASES)
def test_bad_init_path(kind, status, tmp_path, mount_tmpfs, monkeypatch, capsys):
    arg, watched = _case(kind, tmp_path, mount_tmpfs, monkeypatch)
    before = _tree(watched)
    for force in ((), ("--force",)):
        rc, err = _main(capsys, "init", arg, *force)
        assert rc == status
        assert len(err) == 1 and err[0].startswith("resetfx: ") and "Traceback" not in err[0], err
    monkeypatch.undo()
    assert _tree(watched) == before       # in particular no adir.tmp beside a folder


def test_folder_where_an_output_file_goes(tmp_path, capsys):
    d = tmp_path / "out"
    OutputDir(d).sub("df_bode.csv")       # a resetfx folder with a folder named like its output
    before = _tree(d)
    rc, err = _main(capsys, "analyse", "-o", str(d), "-q")
    assert rc == 2 and len(err) == 1 and "is a folder where resetfx writes a file" in err[0]
    assert {k: v for k, v in _tree(d).items() if not k.startswith(".")} == \
           {k: v for k, v in before.items() if not k.startswith(".")}


# ---------------------------------------------------------------------------------------------
# tool processes
# ---------------------------------------------------------------------------------------------

def _alive(pid: int) -> bool:
    try:
        st = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return st[st.rindex(")") + 2] != "Z"


def _descendants(root: int) -> dict[int, tuple[int, str]]:
    """pid -> (pgid, command name) of every live descendant of ``root``."""
    info = {}
    for e in os.listdir("/proc"):
        if e.isdigit():
            try:
                st = Path(f"/proc/{e}/stat").read_text()
            except OSError:
                continue
            f = st[st.rindex(")") + 2:].split()
            info[int(e)] = (int(f[1]), int(f[2]), st[st.index("(") + 1:st.rindex(")")])
    out, todo = {}, [root]
    while todo:
        p = todo.pop()
        for c, (pp, pg, name) in info.items():
            if pp == p and c not in out:
                out[c] = (pg, name)
                todo.append(c)
    return out


def _group_alive(pgid: int) -> bool:
    """Some live (not zombie) process is in group ``pgid``."""
    for e in os.listdir("/proc"):
        if not e.isdigit():
            continue
        try:
            st = Path(f"/proc/{e}/stat").read_text()
        except OSError:
            continue                  # exited while we looked
        f = st[st.rindex(")") + 2:].split()
        if int(f[2]) == pgid and f[0] != "Z":
            return True
    return False


def _cmdline(pid: str) -> bytes:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return b""


def test_timeout_ends_the_whole_group():
    import random
    secs = f"{random.randint(100, 999)}.{os.getpid()}"    # names our sleeps apart from anyone else's
    t0 = time.monotonic()
    with pytest.raises(subprocess.TimeoutExpired):
        toolrun.run(["sh", "-c", f"sleep {secs} & sleep {secs}; wait"], timeout=0.5)
    assert time.monotonic() - t0 < 10
    # the backgrounded grandchild would be reparented and live on if only sh had been killed
    def leftover():
        return [p for p in os.listdir("/proc") if p.isdigit() and _alive(int(p))
                and _cmdline(p) == f"sleep\0{secs}\0".encode()]
    deadline = time.monotonic() + 3        # SIGKILL is delivered at once; exiting takes a moment
    while leftover() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert leftover() == []


def test_missing_program_is_tool_missing(tmp_path, monkeypatch, capsys):
    with pytest.raises(ToolMissingError):
        toolrun.run([str(tmp_path / "no-such-tool")])
    from resetfx.toolchain import tools
    monkeypatch.delenv("RESETFX_CC", raising=False)
    monkeypatch.setenv("CC", "no-such-cc-resetfx")          # the conventional name still counts
    with pytest.raises(ToolMissingError):
        tools.cc_command()
    monkeypatch.setenv("RESETFX_CC", "no-such-cc-resetfx")
    with pytest.raises(ToolMissingError, match="RESETFX_CC"):
        tools.cc_command()


def test_stale_marked_temp_folder_removed_unmarked_kept(tmp_path):
    gone = subprocess.Popen(["true"])
    gone.wait()
    stale = tmp_path / ".build-x-abc"
    stale.mkdir()
    (stale / toolrun.TMP_MARKER).write_text(json.dumps({"pid": gone.pid, "start": "1", "pgids": []}))
    alive = tmp_path / ".build-y-abc"
    alive.mkdir()
    (alive / toolrun.TMP_MARKER).write_text(json.dumps({"pid": os.getpid(), "start": toolrun._start_time(os.getpid()),
                                                         "pgids": []}))
    users = tmp_path / ".build-mine"
    users.mkdir()
    (users / "notes").write_text("x")
    toolrun.clean_stale(tmp_path, (".build-",))
    assert not stale.exists() and alive.exists() and (users / "notes").exists()


def _tools():
    return shutil.which("gcc") is not None


def _start_verify(tmp_path: Path) -> tuple[subprocess.Popen, Path]:
    out = tmp_path / "v"
    proc = subprocess.Popen([sys.executable, "-m", "resetfx", "verify", "-o", str(out), "-q", "--samples-c", "2000",
                             "--samples-verilog", "2000"], env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    return proc, out / "build"


def _wait_for_verilator(proc: subprocess.Popen, work: Path, timeout: float = 600) -> dict[int, tuple[int, str]]:
    """Poll until a Verilator build is under way (a .build-* folder and a tool child in it)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        assert proc.poll() is None, proc.stderr.read().decode()
        kids = _descendants(proc.pid)
        if list(work.glob(".build-*")) and any(n not in ("python", "python3") and pg != proc.pid
                                                for pg, n in kids.values()):
            time.sleep(1.0)          # let make/c++ start below it
            return _descendants(proc.pid)
        time.sleep(0.1)
    pytest.fail("no Verilator build started")


def _stop_verify_during_verilator(tmp_path, sig):
    """Start ``resetfx verify``, send ``sig`` once Verilator's build runs below it; returns the exit
    status, stderr, the tool processes seen (pid -> (pgid, name)) and the work folder."""
    if not _tools():
        pytest.skip("gcc not installed")
    proc, work = _start_verify(tmp_path)
    try:
        kids = _wait_for_verilator(proc, work)
        proc.send_signal(sig)
        rc = proc.wait(timeout=15)
        err = proc.stderr.read().decode()
    finally:
        if proc.poll() is None:
            proc.kill()
    return rc, err, kids, work


@pytest.mark.tools
def test_sigterm_ends_tool_groups_and_removes_the_build_folder(tmp_path):
    rc, err, kids, work = _stop_verify_during_verilator(tmp_path, signal.SIGTERM)
    groups = {pg for pg, _ in kids.values()}
    assert rc == toolrun.EXIT_TERMINATED and err.strip().splitlines()[-1] == "resetfx: terminated", err
    deadline = time.monotonic() + 5
    while any(_alive(p) for p in kids) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert [p for p in kids if _alive(p)] == []
    assert not any(_group_alive(g) for g in groups)
    assert list(work.glob(".build-*")) == []


@pytest.mark.tools
def test_after_sigkill_the_next_run_ends_leftovers_and_cleans_up(tmp_path):
    from resetfx.toolchain import hdl_work
    _, _, kids, work = _stop_verify_during_verilator(tmp_path, signal.SIGKILL)   # no chance to clean up
    assert list(work.glob(".build-*")), "the killed run left its temporary build folder"
    hdl_work.work_folder(work)             # what the next run does first
    deadline = time.monotonic() + 5
    while any(_alive(p) for p in kids) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert [p for p in kids if _alive(p)] == []
    assert list(work.glob(".build-*")) == []
