"""A deadline for a process's teardown that fires while a C call holds the GIL.

Fast DDS 2.14 can livelock when a participant is deleted while a discovery callback is in flight
(``DomainParticipantImpl::set_listener`` spins at 100 % CPU, eProsima/Fast-DDS#6513): seen here in
``rcl_node_fini`` as the three nodes of a benchmark ended together, about one run in twenty. rclpy
holds the GIL through that call, so a ``threading.Timer`` never runs. A POSIX timer whose expiry
starts a thread at libc's ``_exit`` needs no interpreter: the process ends with its own exit code.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import faulthandler
import sys

_SIGEV_THREAD = 2
_CLOCK_MONOTONIC = 1


class _SigEvent(ctypes.Structure):
    """glibc's ``struct sigevent`` (64 bytes) with the ``_sigev_thread`` member of its union."""

    _fields_ = [("sigev_value", ctypes.c_void_p), ("sigev_signo", ctypes.c_int), ("sigev_notify", ctypes.c_int),
                ("sigev_notify_function", ctypes.c_void_p), ("sigev_notify_attributes", ctypes.c_void_p),
                ("_pad", ctypes.c_byte * 32)]


class _TimeSpec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


class _ITimerSpec(ctypes.Structure):
    _fields_ = [("it_interval", _TimeSpec), ("it_value", _TimeSpec)]


def arm_exit_deadline(seconds: float, code: int) -> bool:
    """End the process with ``code`` after ``seconds`` unless it has exited by then.

    Python tracebacks of every thread go to stderr just before (``faulthandler``), so a hang says
    where it was. Nothing cancels the deadline: it covers the interpreter's finalization as well.

    Returns:
        False where the C library has no ``timer_create`` (non-glibc); then only the tracebacks are
        written and the process may hang.
    """
    faulthandler.dump_traceback_later(max(seconds - 0.2, 0.1), exit=False, file=sys.stderr)
    libc = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
    try:
        timer_create, timer_settime = libc.timer_create, libc.timer_settime
    except AttributeError:
        return False
    event = _SigEvent(sigev_value=ctypes.c_void_p(code & 0xFF), sigev_notify=_SIGEV_THREAD,
                      sigev_notify_function=ctypes.cast(libc._exit, ctypes.c_void_p).value)
    timer = ctypes.c_void_p()
    if timer_create(_CLOCK_MONOTONIC, ctypes.byref(event), ctypes.byref(timer)) != 0:
        return False
    whole = int(seconds)
    due = _ITimerSpec(it_value=_TimeSpec(whole, int((seconds - whole) * 1e9)))
    return bool(timer_settime(timer, 0, ctypes.byref(due), None) == 0)
