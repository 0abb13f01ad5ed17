"""``pom-study``: the command line. One verb per job, one module per verb
(``study/cli/<verb>.py``: its ``HELP``, ``add_arguments(parser)`` and ``run(args)``, which
turns the namespace into the verb's typed request and calls the layer that defines it);
every option shows its default. The CLI is the top layer: it composes the others (it hands
the report's writer to the sweep and the bench, which never import the report)."""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
import textwrap
import threading
from types import FrameType

from study.cli.options import HelpFormatter, Parser

VERBS = ("run", "report", "render", "truth", "bench", "stress", "tune", "check", "grade", "cache")

EXAMPLES = """\
Examples:
  pom-study run                          # the quick preset: sweep, table, report
  pom-study run --preset full            # the report-grade sweep
  pom-study run --dry-run                # print the plan: what is cached, what would run
  pom-study run --scenes bricks --methods pom relief
  pom-study run --workers 2              # settings in parallel on a Dask LocalCluster
  pom-study render bricks --view oblique --method pom --param steps=32 --out out/pom
  pom-study render maps/my.toml --method quadtree --volume --out out/q   # out/q/quadtree.exr
  pom-study truth bricks --view oblique --out out/truth
  pom-study report                       # rebuild report/ from results/quick
  pom-study check                        # the regression gate against study/data/baseline/
  pom-study check --update               # rewrite the baseline, print the diff
  pom-study check --method-file pom=my_pom.glsl   # would this shader pass the gate?
  pom-study grade my_method.glsl         # grade a parallax method; HTML feedback page
  pom-study grade relief --json          # a built-in, machine-readable
  pom-study bench                        # run time against error; cold and warm study time
  pom-study tune --method pom --target p95=0.5   # the cheapest step schedule, as a shader
  pom-study cache info                   # entries and bytes per product kind
  pom-study cache clear
"""


def build_parser() -> argparse.ArgumentParser:
    """The parser: one sub-parser per module of :data:`VERBS`, each with the options every
    verb shares (the cache)."""
    parser = Parser(
        prog="pom-study",
        description="Parallax occlusion mapping measured against a ray-traced ground truth.",
        epilog=EXAMPLES,
        formatter_class=HelpFormatter,
    )
    sub = parser.add_subparsers(dest="verb", metavar="VERB", required=True,
                                parser_class=Parser)
    for name in VERBS:
        verb = importlib.import_module(f"study.cli.{name}")
        p = sub.add_parser(name, help=verb.HELP, description=verb.HELP, epilog=EXAMPLES,
                           formatter_class=HelpFormatter)
        p.set_defaults(handler=verb.run)
        p.add_argument("--cache-dir", default=None,
                       help="cache folder, marked by a .pom-study-cache file; `cache clear` "
                            "deletes only its entries (default: $POM_STUDY_CACHE if set and "
                            "not empty, else .cache/ in the repo)")
        p.add_argument("--no-cache", action="store_true",
                       help="recompute everything, store nothing")
        verb.add_arguments(p)
    return parser


def error_line(exc: BaseException) -> str | None:
    """The one line a user gets for ``exc``, or None where it is not a user-facing error
    (a bug: its traceback is kept). Bad input anywhere raises a ValueError (SceneError,
    HeightfieldError, OutputError, ...), a shader error (refused, not compiling, a bad
    parameter), a CacheError, an OSError (a file, a full disk) or a MemoryError."""
    from study.core.cache import CacheError

    if isinstance(exc, OSError) and exc.filename is not None and exc.strerror:
        text = f"{exc.filename}: {exc.strerror}"
    elif isinstance(exc, MemoryError):
        text = f"out of memory: {exc}" if str(exc) else "out of memory"
    elif isinstance(exc, (ValueError, CacheError, OSError)) or _is_shader_error(exc):
        text = str(exc)
    else:
        return None
    return "pom-study: error: " + textwrap.shorten(" ".join(text.split()), 2000)


def _is_shader_error(exc: BaseException) -> bool:
    pom_gl = sys.modules.get("pom_gl")  # only loaded when something used it
    return pom_gl is not None and isinstance(exc, pom_gl.ShaderError)


EXIT_PIPE = 141  # 128 + SIGPIPE: what a shell reports for a writer whose reader went away


def main(argv: list[str] | None = None) -> int:
    status = guarded(_parse_and_run, argv)  # it catches Ctrl-C from here on
    if status == INTERRUPTED or argv is None:
        # the command is over (argv None: this is the process's own entry, the script or
        # python -m): a Ctrl-C now must not tear the exit. Python leaves an ignored signal
        # ignored while it finalizes, where a default one killed a finished run (-2)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    return status


def _parse_and_run(argv: list[str] | None) -> int:
    from study.core import paths

    try:
        args = build_parser().parse_args(argv)  # imports every verb: a Ctrl-C may land here
    except SystemExit as done:  # --help, or an argument error: its text may meet a closed pipe
        code = done.code if isinstance(done.code, int) else 0 if done.code is None else 2
        return _flushed(code)
    paths.forget_inputs()  # this command's inputs: none read yet
    return args.handler(args)


USAGE = 2  # a command-line value wrong in itself, as argparse exits for its own errors
INTERRUPTED = 130  # 128 + SIGINT, what a shell reports for a Ctrl-C
_interrupt = threading.Event()


def _on_sigint(signum: int, frame: FrameType | None) -> None:
    """Raise KeyboardInterrupt where Python code of its own runs; while an extension module
    initializes (an import) or a native call runs Python code of the GL binding, an
    exception there aborts the process (Dr.Jit: std::terminate; moderngl: a segfault), so
    it is raised a moment later instead, once the main thread is out of it."""
    _interrupt.set()
    if _torn_if_raised(frame):
        signal.signal(signal.SIGALRM, _on_sigint)
        signal.siginterrupt(signal.SIGALRM, False)
        signal.setitimer(signal.ITIMER_REAL, 0.02)
        return
    raise KeyboardInterrupt


def _torn_if_raised(frame: FrameType | None) -> bool:
    inner = frame
    while frame is not None:
        if frame.f_code.co_filename.startswith("<frozen importlib"):
            return True
        frame = frame.f_back
    return inner is not None and f"{os.sep}moderngl{os.sep}" in inner.f_code.co_filename


def catch_interrupts() -> None:
    """Make Ctrl-C (SIGINT) raise KeyboardInterrupt as Python's own handler does, and
    remember that it came: an extension module whose import it tears (Mitsuba, Dr.Jit)
    then raises SystemError, ImportError or NameError instead, which :func:`guarded` reads
    as the interruption it is. Only from the main thread, and only over Python's handler."""
    if (threading.current_thread() is threading.main_thread()
            and signal.getsignal(signal.SIGINT) is signal.default_int_handler):
        signal.signal(signal.SIGINT, _on_sigint)
        # restart the system call a Ctrl-C lands in (SA_RESTART): the handler only flags
        # it, and native code that does not expect EINTR (Mesa compiling a shader) crashed
        signal.siginterrupt(signal.SIGINT, False)


def _stdout_closed() -> bool:
    """Whether stdout is a pipe whose reader has gone (``pom-study cache info | head -1``):
    poll reports an error on the pipe's write end then."""
    import select

    try:
        poll = select.poll()
        poll.register(sys.stdout.fileno(), select.POLLOUT)
        return any(ev & select.POLLERR for _, ev in poll.poll(0))
    except (OSError, ValueError, AttributeError):
        return False


def _silence_stdout() -> int:
    """Point stdout at /dev/null (what is left in its buffer cannot reach a closed pipe, and
    the interpreter's last flush would print a traceback); the exit status of a closed pipe."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):
        pass
    return EXIT_PIPE


def _flushed(code: int) -> int:
    """``code``, once stdout is flushed; a reader that went away ends the command quietly."""
    try:
        sys.stdout.flush()
    except BrokenPipeError:
        return _silence_stdout()
    return code


def guarded(fn, *args) -> int:
    """Run ``fn(*args)`` as a command: its return value is the exit status; a user error
    becomes its one line on stderr and status 1, or 2 for a command-line value wrong in
    itself (:class:`study.core.errors.UsageError`, as argparse's own errors); a Ctrl-C, whatever it interrupted, one
    line and status 130; a bug keeps its traceback (as does every error with
    POM_STUDY_DEBUG set). A closed stdout (``| head -1``) ends it quietly with status 141,
    as a shell reports SIGPIPE. The verbs and the developer tools in tools/ share it."""
    catch_interrupts()
    try:
        return _flushed(int(fn(*args) or 0))
    except KeyboardInterrupt:
        return _interrupted()
    except Exception as exc:  # noqa: BLE001 - user errors become one line, bugs re-raise
        if _interrupt.is_set() and not os.environ.get("POM_STUDY_DEBUG"):
            return _interrupted()  # an import or a call torn by the Ctrl-C
        if isinstance(exc, BrokenPipeError) and _stdout_closed():
            return _silence_stdout()  # its reader stopped reading: not an error of ours
        line = error_line(exc)
        if line is None or os.environ.get("POM_STUDY_DEBUG"):
            raise
        from study.core.errors import UsageError

        print(line, file=sys.stderr)
        return USAGE if isinstance(exc, UsageError) else 1
    finally:
        _disarm_deferred_interrupt()


def _disarm_deferred_interrupt() -> None:
    """No deferred Ctrl-C (:func:`_on_sigint`'s timer) outlives the command: at exit Python
    puts SIGALRM back to its default action, and a timer firing then killed a process that
    had finished (status -14; about one run in three of tests/test_interrupts.py). Ignored
    first, so a timer firing now does nothing, then stopped."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGALRM, signal.SIG_IGN)
        signal.setitimer(signal.ITIMER_REAL, 0)


def _interrupted() -> int:
    print("pom-study: interrupted; cached work is kept, rerun to resume", file=sys.stderr)
    return INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
