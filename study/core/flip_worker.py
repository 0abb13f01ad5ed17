"""FLIP in processes of its own, so that it runs beside the GL thread.

flip_evaluator holds Python's GIL for the whole of a call, and so does moderngl while the
GL thread waits for a frame: in one process the two take turns, however many threads score
rows (measured on four full-preset settings: 24.6 s with no scoring thread, 23.7 s with
two). A sweep therefore starts a few worker processes (:func:`start`), each running
flip_evaluator on the crops it is sent, and a scoring thread that asks one of them waits on
a pipe, with the GIL let go. The worker runs the same library on the same float32 bytes, so
its map and mean are the in-process call's, bit for bit (tests/test_metrics.py).

The protocol, on the worker's stdin and a private copy of its stdout: a request is
``(h, w)`` as two little-endian uint32 and then the reference and the test image, each
(h, w, 3) float32 in C order; the answer is the mean as a float64 and the (h, w) float32
error map. A worker ends when its stdin closes. Without :func:`start`, :func:`evaluate`
runs in this process.
"""

from __future__ import annotations

import atexit
import os
import queue
import struct
import subprocess
import sys
import threading

import numpy as np

_HEAD = struct.Struct("<II")
_MEAN = struct.Struct("<d")


def _flip_here(reference: np.ndarray, test: np.ndarray) -> tuple[np.ndarray, float]:
    """flip_evaluator's LDR map ((h, w) float32) and mean, in this process."""
    import flip_evaluator

    err, mean, _ = flip_evaluator.evaluate(reference, test, "LDR", inputsRGB=False,
                                           applyMagma=False)
    err = np.asarray(err, np.float32)
    return np.ascontiguousarray(err[..., 0] if err.ndim == 3 else err), float(mean)


def _read_exact(stream, n: int) -> bytearray | None:
    buf = bytearray(n)
    view, got = memoryview(buf), 0
    while got < n:
        k = stream.readinto(view[got:])
        if not k:
            return None
        got += k
    return buf


def _serve() -> None:
    """The worker's loop (``python -m study.core.flip_worker``)."""
    answers = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # whatever the library prints goes to stderr, not into the answers
    requests = sys.stdin.buffer
    while True:
        head = _read_exact(requests, _HEAD.size)
        if head is None:
            return
        h, w = _HEAD.unpack(head)
        n = h * w * 3 * 4
        ref, test = _read_exact(requests, n), _read_exact(requests, n)
        if ref is None or test is None:
            return
        err, mean = _flip_here(np.frombuffer(ref, np.float32).reshape(h, w, 3),
                               np.frombuffer(test, np.float32).reshape(h, w, 3))
        answers.write(_MEAN.pack(mean))
        answers.write(err.tobytes())
        answers.flush()


class _Worker:
    def __init__(self) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "study.core.flip_worker"], stdin=subprocess.PIPE,
            stdout=subprocess.PIPE, env={**os.environ, "PYTHONPATH": _package_root(),
                                         "OMP_NUM_THREADS": "1"},
            # a session of its own: a terminal's Ctrl-C (sent to the command's process
            # group) is the command's to answer, in one line; the worker ends when the
            # command closes its requests, or dies
            start_new_session=True)

    def evaluate(self, reference: np.ndarray, test: np.ndarray) -> tuple[np.ndarray, float]:
        h, w = reference.shape[:2]
        stdin, stdout = self.proc.stdin, self.proc.stdout
        stdin.write(_HEAD.pack(h, w))
        stdin.write(memoryview(reference).cast("B"))
        stdin.write(memoryview(test).cast("B"))
        stdin.flush()
        answer = _read_exact(stdout, _MEAN.size + h * w * 4)
        if answer is None:
            raise RuntimeError(f"the FLIP worker (pid {self.proc.pid}) ended "
                               f"(exit status {self.proc.wait()})")
        mean = _MEAN.unpack_from(answer)[0]
        err = np.frombuffer(answer, np.float32, offset=_MEAN.size).reshape(h, w)
        return err, mean

    def close(self) -> None:
        try:
            self.proc.stdin.close()
        except OSError:
            pass
        self.proc.wait()


def _package_root() -> str:
    """The folder that holds the ``study`` package, first on the worker's path (so the
    worker is this checkout's code, whatever the environment's PYTHONPATH says)."""
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    rest = os.environ.get("PYTHONPATH")
    return root + (os.pathsep + rest if rest else "")


_free: queue.Queue[_Worker] | None = None
_all: list[_Worker] = []
_lock = threading.Lock()


def start(n: int) -> None:
    """Have ``n`` worker processes serve :func:`evaluate` from now on (at most; once
    started, more calls change nothing until :func:`stop`)."""
    global _free
    with _lock:
        if _free is not None or n < 1:
            return
        _all.extend(_Worker() for _ in range(n))
        _free = queue.Queue()
        for worker in _all:
            _free.put(worker)


def stop() -> None:
    """End the workers; :func:`evaluate` runs in this process again."""
    global _free
    with _lock:
        for worker in _all:
            worker.close()
        _all.clear()
        _free = None


atexit.register(stop)


def evaluate(reference: np.ndarray, test: np.ndarray) -> tuple[np.ndarray, float]:
    """FLIP (LDR, linear inputs) of two (h, w, 3) C-ordered float32 images: the (h, w)
    float32 error map and flip_evaluator's mean, from a worker when :func:`start` made
    some, else here."""
    free = _free
    if free is None:
        return _flip_here(reference, test)
    worker = free.get()
    try:
        return worker.evaluate(reference, test)
    finally:
        free.put(worker)


if __name__ == "__main__":
    _serve()
