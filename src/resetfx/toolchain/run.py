"""Running external tools (gcc, Verilator and its make/c++ children, Yosys, the compiled harnesses)
so that none outlives the resetfx run that started it.

Owns five things:

* :func:`run`: ``subprocess.run`` with each tool in its own process group (a new session), the
  whole group ended (SIGTERM, then SIGKILL) on a timeout, an exception or an interrupt -- killing
  only the direct child would leave Verilator's make and c++ running;
* :func:`terminate_raises`: while the CLI runs, SIGTERM raises :class:`Terminated` so every
  ``finally`` runs (groups ended, temporary folders removed) instead of the process vanishing;
* :func:`temp_dir` / :func:`clean_stale`: temporary build folders carry a marker naming the run
  (pid and start time) and the tool process groups it started; a run killed with SIGKILL cannot
  clean up, so the next run in that folder ends the groups still running there and removes the
  folders whose run is gone.  Only folders with the marker are touched;
* :func:`run_checked`: :func:`run` for a tool step whose failure is a :class:`ToolError` naming the
  step, with the tail of the tool's output;
* :func:`end_all`: tools run from several threads at once (the verification's targets side by
  side); the thread that receives an interrupt ends every running tool group with it.
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import tempfile
import threading
from contextlib import contextmanager
from pathlib import Path
from typing import Iterable, Sequence

from resetfx.core.errors import ToolError, ToolMissingError, ToolTimeoutError

#: Exit status after SIGTERM (128 + 15, what a shell reports for a process killed by it).
EXIT_TERMINATED = 128 + signal.SIGTERM
#: Marker file of a temporary folder made by :func:`temp_dir`.
TMP_MARKER = ".resetfx-tmp"
#: Seconds a process group gets between SIGTERM and SIGKILL.
GRACE_S = 2.0

_active_dirs: list[Path] = []     # temporary folders of this run: tool groups are recorded there
# the verification plan runs tools from several threads at once: the folder list and the markers'
# read-modify-write (one temporary name per marker) must not interleave
_marker_lock = threading.RLock()
_live: set[subprocess.Popen] = set()      # tool processes running now, from any thread
_stopping = False                          # set by end_all(): no new tool process starts


class Terminated(KeyboardInterrupt):
    """SIGTERM arrived: unwinds like Ctrl-C so cleanup code runs."""


@contextmanager
def terminate_raises():
    """Within the block (main thread only), SIGTERM raises :class:`Terminated`."""
    def handler(signum, frame):
        raise Terminated()
    try:
        old = signal.signal(signal.SIGTERM, handler)
    except ValueError:              # not the main thread: leave signals alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def _start_time(pid: int) -> str | None:
    """Start time of ``pid`` in clock ticks since boot (field 22 of /proc/<pid>/stat): with the pid
    it identifies one process even after pids are reused."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    try:
        return text[text.rindex(")") + 2:].split()[19]
    except (ValueError, IndexError):
        return None


def _write_marker(d: Path, pgids: list[int]) -> None:
    data = {"pid": os.getpid(), "start": _start_time(os.getpid()), "pgids": pgids}
    tmp = d / f"{TMP_MARKER}.new"
    tmp.write_text(json.dumps(data))
    os.replace(tmp, d / TMP_MARKER)


def _read_marker(d: Path) -> dict | None:
    try:
        data = json.loads((d / TMP_MARKER).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or not isinstance(data.get("pid"), int):
        return None
    pg = data.get("pgids")
    data["pgids"] = [g for g in pg if isinstance(g, int) and g > 1] if isinstance(pg, list) else []
    return data


def _group_members_in(pgid: int, folder: Path) -> list[int]:
    """Processes of group ``pgid`` whose working directory is ``folder`` or below it (a group id
    from a marker is data: a reused id of some unrelated group must not be signalled)."""
    members = []
    root = str(folder.resolve())
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            text = Path(f"/proc/{entry}/stat").read_text()
            fields = text[text.rindex(")") + 2:].split()
            if int(fields[2]) != pgid:
                continue
            cwd = os.readlink(f"/proc/{entry}/cwd")
        except (OSError, ValueError, IndexError):
            continue
        if cwd == root or cwd.startswith(root + os.sep):
            members.append(int(entry))
    return members


def clean_stale(parent: Path, prefixes: Sequence[str]) -> list[Path]:
    """Remove temporary folders ``parent/<prefix>*`` left by runs that no longer exist (killed),
    ending tool groups still working in them first.  Folders without the marker, or whose run is
    still alive, are left alone.  Returns the removed folders."""
    removed = []
    try:
        entries = list(Path(parent).iterdir())
    except OSError:
        return removed
    for d in entries:
        if not d.name.startswith(tuple(prefixes)) or d.is_symlink() or not d.is_dir():
            continue
        m = _read_marker(d)
        if m is None:
            continue
        if m["pid"] > 0 and _start_time(m["pid"]) is not None and _start_time(m["pid"]) == m.get("start"):
            continue                  # its run is alive (another resetfx process)
        for g in m["pgids"]:
            for pid in _group_members_in(g, d):
                try:
                    os.kill(pid, signal.SIGKILL)
                except OSError:
                    pass
        shutil.rmtree(d, ignore_errors=True)
        removed.append(d)
    return removed


@contextmanager
def temp_dir(parent: Path, prefix: str, family: str | None = None):
    """A temporary folder ``parent/<prefix>XXXX`` with the marker :func:`clean_stale` recognises;
    removed on exit (also on an exception or SIGTERM).  Stale folders of killed runs named
    ``<family>*`` (default: ``prefix``) are removed first.  Tool groups started by :func:`run`
    while it is open are recorded in its marker."""
    parent = Path(parent)
    parent.mkdir(parents=True, exist_ok=True)
    clean_stale(parent, (family or prefix,))
    d = Path(tempfile.mkdtemp(dir=parent, prefix=prefix))
    try:
        with _marker_lock:
            _write_marker(d, [])
            _active_dirs.append(d)
        yield d
    finally:
        with _marker_lock:
            if d in _active_dirs:
                _active_dirs.remove(d)
        if d.exists():
            shutil.rmtree(d, ignore_errors=True)


def _kill_group(proc: subprocess.Popen) -> None:
    """End the process group of ``proc``: SIGTERM, then SIGKILL after :data:`GRACE_S`."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(proc.pid, sig)
        except (ProcessLookupError, PermissionError):
            pass
        try:
            proc.wait(timeout=GRACE_S)
            if sig == signal.SIGKILL:
                return
        except subprocess.TimeoutExpired:
            continue
    # the leader is gone; members may remain for a moment after SIGTERM: make sure
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


def run(cmd: Sequence[str], *, cwd=None, env=None, timeout: float | None = None,
        input: bytes | str | None = None, text: bool = True) -> subprocess.CompletedProcess:
    """Run ``cmd`` in its own process group, capturing stdout and stderr.

    Raises :class:`ToolMissingError` when the program cannot be started (not found, not
    executable), ``subprocess.TimeoutExpired`` after ending the group on a timeout; any other
    exception (Ctrl-C, :class:`Terminated`) also ends the group before it propagates."""
    cmd = [os.fspath(c) for c in cmd]
    if _stopping:
        raise Terminated(f"not starting {cmd[0]!r}: the run is being stopped")
    if cwd is not None and not os.path.isdir(cwd):
        # Popen would say FileNotFoundError as for a missing program: this is not a missing tool
        raise FileNotFoundError(2, "working folder does not exist", str(cwd))
    try:
        proc = subprocess.Popen(cmd, cwd=cwd, env=env, stdin=subprocess.PIPE if input is not None else subprocess.DEVNULL,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=text, start_new_session=True)
    except (FileNotFoundError, PermissionError) as exc:
        raise ToolMissingError(f"cannot run {cmd[0]!r}: {exc.strerror or exc}") from exc
    with _marker_lock:
        _live.add(proc)
        for d in _active_dirs:
            m = _read_marker(d)
            if m is not None:
                _write_marker(d, [*m["pgids"], proc.pid])    # so a later run can end it after SIGKILL
    try:
        out, err = proc.communicate(input=input, timeout=timeout)
    except BaseException:
        _kill_group(proc)
        raise
    finally:
        with _marker_lock:
            _live.discard(proc)
    # the leader exited; children it left behind in its group (a make that forked) go too
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
    return subprocess.CompletedProcess(cmd, proc.returncode, out, err)


def end_all(stop: bool = True) -> None:
    """End the process group of every tool :func:`run` is running now, in any thread (SIGKILL: the
    run is being interrupted), and with ``stop`` refuse to start new ones (:class:`Terminated`)
    until ``end_all(stop=False)``.  For the one thread that receives Ctrl-C or SIGTERM while other
    threads wait on tools (the verification plan's targets run side by side)."""
    global _stopping
    with _marker_lock:
        _stopping = stop
        procs = list(_live) if stop else []
    for proc in procs:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass


def run_checked(cmd: Sequence[str], cwd: Path, what: str, timeout: float = 1800.0,
                ok_codes: Iterable[int] = (0,)) -> subprocess.CompletedProcess:
    """:func:`run` one step of a tool flow (a Verilator build, a simulation, a Yosys run).

    Parameters
    ----------
    cmd : sequence of str
        The command.
    cwd : Path
        Its working folder (named in the failure message).
    what : str
        The step, for messages (``"Verilator build"``).
    timeout : float
        Seconds before the process group is ended.
    ok_codes : iterable of int
        Exit statuses that are not a failure (a lint run exits 1 with warnings).

    Returns
    -------
    subprocess.CompletedProcess
        With text stdout and stderr.

    Raises
    ------
    ToolMissingError
        The program cannot be started (the message starts with ``what``).
    ToolError
        Timed out, or an exit status outside ``ok_codes`` (the last 40 lines of output included).
    """
    try:
        proc = run(list(cmd), cwd=cwd, timeout=timeout)
    except ToolMissingError as exc:
        raise ToolMissingError(f"{what}: {exc}") from exc
    except subprocess.TimeoutExpired as exc:
        raise ToolTimeoutError(f"{what}: {cmd[0]} did not finish within {timeout:.0f} s") from exc
    if proc.returncode not in tuple(ok_codes):
        tail = "\n".join((proc.stdout + "\n" + proc.stderr).strip().splitlines()[-40:])
        raise ToolError(f"{what} failed (exit status {proc.returncode}) in {cwd}:\n{tail}")
    return proc
