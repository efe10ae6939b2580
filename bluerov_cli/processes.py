"""Worker processes that die with the command: forked pools and their ending.

Free of the numerics and of pandas, so that a command can start its figures' process before it
loads them (:func:`bluerov_cli.console.plot_worker`).
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
import sys
from concurrent.futures import ProcessPoolExecutor

PR_SET_PDEATHSIG = 1
"""``prctl`` option: the signal a process gets when its parent ends (Linux, ``prctl(2)``)."""


def die_with_parent(parent_pid: int) -> None:
    """Initializer of worker processes: end with SIGKILL when the parent ``parent_pid`` ends,
    however it ends (kill -9 included), so that no worker outlives the command.

    Linux only (``prctl(PR_SET_PDEATHSIG)``); elsewhere the pools' own shutdown ends them. A
    parent that ended before the signal was set is caught by the check that follows it.
    SIGTERM gets back its default action (the command line turns it into an exception).
    """
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if sys.platform.startswith("linux"):
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    if os.getppid() != parent_pid:
        os._exit(1)


def pool_context():
    """The start method of worker processes: ``fork`` where the system has it (they start with
    what is loaded), else the default."""
    return (multiprocessing.get_context("fork")
            if "fork" in multiprocessing.get_all_start_methods() else multiprocessing)


def forked_pool(workers: int, initializer=None) -> ProcessPoolExecutor:
    """A pool of ``workers`` processes that die with this one (:func:`die_with_parent`), then
    call ``initializer()``; forked where the system can (:func:`pool_context`)."""
    return ProcessPoolExecutor(max_workers=workers, mp_context=pool_context(),
                               initializer=_start_worker, initargs=(os.getpid(), initializer))


def _start_worker(parent_pid: int, initializer) -> None:
    die_with_parent(parent_pid)
    if initializer is not None:
        initializer()


def stop_pool(pool: ProcessPoolExecutor) -> None:
    """End a pool's workers now, their tasks unfinished (after an error or SIGTERM), rather
    than wait for them."""
    # ProcessPoolExecutor has no public call for this before Python 3.14 (terminate_workers).
    for process in list((getattr(pool, "_processes", None) or {}).values()):
        process.kill()
    pool.shutdown(wait=True, cancel_futures=True)
