"""A user's program is compiled first in a child process, with a time and a memory limit.

The GL compiler runs inside the process that asked for it, and a shader is code: a method
file that makes the compiler run for minutes, take the machine's memory or overflow its
stack would take the grader (or a course's autograder) down with it. The static bounds of
:mod:`pom_gl.glsl_bounds` refuse the known shapes of such files; this module catches the
rest. Before the renderer compiles a program that holds a user's file, a child process
(``python -m pom_gl.compile_guard``, its own EGL context) compiles and links the same
sources under ``RLIMIT_DATA`` = :data:`MEMORY_LIMIT_BYTES` (its heap: a GPU driver's large
reservations of address space are not counted) and a wall-clock limit of
:data:`TIME_LIMIT_S`. Only a program the child compiled (or that failed with an ordinary
compile error, which the renderer then reports with file and line) is compiled in the
process itself; a child that ran out of time or memory, or crashed, is one refusal naming
the method file. Each program is checked once per process (by its sources' hash).

Built-in programs are trusted and never go through the child.
"""

from __future__ import annotations

import hashlib
import json
import resource
import signal
import subprocess
import sys

from pom_gl.glsl import MethodRefused

TIME_LIMIT_S = 60.0          # the slowest built-in program compiles in about 1 s here
MEMORY_LIMIT_BYTES = 4 << 30  # RLIMIT_DATA of the child (its heap; Mesa + LLVM use ~0.1 GiB)
_EXIT_COMPILED = 0
_EXIT_COMPILE_ERROR = 3

_checked: set[str] = set()


class CompileLimitExceeded(MethodRefused):
    """The child compile of a user's program ran out of time or memory, or crashed."""


def _limit_memory() -> None:  # runs in the child, before exec
    resource.setrlimit(resource.RLIMIT_DATA, (MEMORY_LIMIT_BYTES, MEMORY_LIMIT_BYTES))
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))


def _key(sources: dict[str, str]) -> str:
    return hashlib.sha256(json.dumps(sources, sort_keys=True).encode()).hexdigest()


def check_in_child(sources: dict[str, str], method: str) -> None:
    """Compile ``sources`` (moderngl stage name -> GLSL) in a child process under the
    limits; return when it compiled or failed with an ordinary compile error, raise
    :class:`CompileLimitExceeded` (its message names ``method``) when it did not finish."""
    key = _key(sources)
    if key in _checked:
        return
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "pom_gl.compile_guard"], input=json.dumps(sources),
            capture_output=True, text=True, timeout=TIME_LIMIT_S, preexec_fn=_limit_memory)
    except subprocess.TimeoutExpired:
        raise CompileLimitExceeded(
            f"{method}: method file refused: the GL compiler did not finish it within "
            f"{TIME_LIMIT_S:g} s (TIME_LIMIT_S, compiled in a child process): a program "
            "this slow to compile is refused") from None
    if proc.returncode not in (_EXIT_COMPILED, _EXIT_COMPILE_ERROR):
        if proc.returncode < 0:
            how = f"was ended by {signal.Signals(-proc.returncode).name}"
        else:
            how = f"exited with status {proc.returncode}"
        oom = "MemoryError" in proc.stderr or "out of memory" in proc.stderr.lower()
        raise CompileLimitExceeded(
            f"{method}: method file refused: the GL compiler "
            + ("ran out of memory" if oom else "crashed") + f" on it (the child process "
            f"compiling it {how}; limits {MEMORY_LIMIT_BYTES >> 30} GiB of memory and "
            f"{TIME_LIMIT_S:g} s): simplify the program (a very long expression or deep "
            "nesting overflows the compiler)")
    _checked.add(key)


def _child() -> int:
    """The child: compile and link the stages read from stdin as JSON."""
    import moderngl

    from pom_gl.context import get_context

    sources = json.loads(sys.stdin.read())
    try:
        get_context().program(**sources)
    except moderngl.Error:
        return _EXIT_COMPILE_ERROR
    return _EXIT_COMPILED


if __name__ == "__main__":
    sys.exit(_child())
