"""What the GL compiler will see of a method: its size after macro expansion, the length of
its statements and the nesting of its expressions, bounded before anything is compiled.

The size cap of a file (:data:`pom_gl.glsl.MAX_SOURCE_BYTES`) does not bound the program:
four nested macros of four copies each (``#define R1(x) x x x x``, ``R2(x) R1(R1(x))``, ...)
turn one line into 65536 copies of a statement, and a 100 KB expression of 20000 terms
overflows the compiler's stack. So the method side of a program (the method file and what
it includes, in order) is run through a macro expander of its own here, the C
preprocessor's rules (object-like and function-like macros, arguments expanded before
substitution, the result rescanned with the macro's name hidden: Prosser's hide sets), with
a budget on the tokens it produces, and the tokens that come out are measured:

* at most :data:`MAX_EXPANDED_TOKENS` tokens in all (the largest built-in method, its
  includes with it, is about 6000);
* at most :data:`MAX_STATEMENT_TOKENS` tokens in one statement (between ``;``, ``{`` and
  ``}``; the longest of the built-ins is about 90);
* parentheses and brackets nested at most :data:`MAX_NESTING` deep (the built-ins: 6).

Every ``#if`` branch is counted as taken, so the bound is an upper one. What passes still
goes to the compiler in a child process with a time and memory limit
(:mod:`pom_gl.compile_guard`): these bounds refuse the known bombs early with a message
naming the file, the child process catches what no static bound foresees.
"""

from __future__ import annotations

import re
from collections import deque
from dataclasses import dataclass

MAX_EXPANDED_TOKENS = 64_000
MAX_STATEMENT_TOKENS = 1_000
MAX_NESTING = 32

_TOKEN = re.compile(
    r"[A-Za-z_]\w*"                       # identifiers and keywords
    r"|\.?\d(?:[eE][+-]|[\w.])*"          # numbers (pp-numbers)
    r"|<<=|>>=|\+\+|--|<<|>>|<=|>=|==|!=|&&|\|\||\^\^|[-+*/%&|^]="
    r"|\S"                                # any other single character
)
_DIRECTIVE = re.compile(r"^\s*#\s*(\w*)(.*)$")
_DEFINE = re.compile(r"^\s*([A-Za-z_]\w*)(\((?:[^()]*)\))?(.*)$")


class ExpansionTooLarge(ValueError):
    """The method side of a program would be too large or too deep after macro expansion.
    ``where`` names the file and line, ``why`` what was exceeded."""

    def __init__(self, where: str, why: str):
        super().__init__(f"{where}: {why}")
        self.where = where
        self.why = why


@dataclass(frozen=True)
class _Macro:
    params: tuple[str, ...] | None  # None: object-like
    body: tuple[str, ...]


class _Budget:
    def __init__(self, limit: int):
        self.left = limit

    def spend(self, n: int) -> None:
        self.left -= n
        if self.left < 0:
            raise _OverBudget


class _OverBudget(Exception):
    pass


def _tokens(line: str) -> list[str]:
    return _TOKEN.findall(line)


def _collect_args(stream: deque, budget: _Budget):
    """Pop ``( a, b )`` from the front of ``stream`` (its first token is ``(``): the argument
    token lists (with hide sets) and the closing paren's hide set; None if unclosed."""
    stream.popleft()
    args: list[list] = [[]]
    depth = 0
    while stream:
        tok = stream.popleft()
        budget.spend(1)
        text = tok[0]
        if text == "(":
            depth += 1
        elif text == ")":
            if depth == 0:
                return args, tok[1]
            depth -= 1
        elif text == "," and depth == 0:
            args.append([])
            continue
        args[-1].append(tok)
    return None


def _expand(stream: deque, macros: dict[str, _Macro], budget: _Budget, emit) -> None:
    """Expand ``stream`` (deque of (token, hideset)) and pass each output token to ``emit``."""
    while stream:
        text, hide = stream.popleft()
        macro = macros.get(text)
        if macro is None or text in hide:
            emit(text)
            continue
        if macro.params is None:
            budget.spend(len(macro.body))
            new_hide = hide | {text}
            stream.extendleft(reversed([(b, new_hide) for b in macro.body]))
            continue
        if not stream or stream[0][0] != "(":
            emit(text)
            continue
        collected = _collect_args(stream, budget)
        if collected is None:
            emit(text)
            return
        args, close_hide = collected
        if macro.params == () and args == [[]]:
            args = []
        expanded_args = []
        for arg in args:
            out: list[str] = []
            _expand(deque(arg), macros, budget, out.append)
            expanded_args.append(out)
        new_hide = (hide & close_hide) | {text}
        index = {p: k for k, p in enumerate(macro.params)}
        result: list = []
        for b in macro.body:
            k = index.get(b)
            if k is None:
                result.append((b, new_hide))
            elif k < len(expanded_args):
                result.extend((a, new_hide) for a in expanded_args[k])
        budget.spend(len(result))
        stream.extendleft(reversed(result))


class _Measure:
    """The shape of the expanded token stream: count, statement length, nesting."""

    def __init__(self) -> None:
        self.count = 0
        self.statement = 0
        self.longest = 0
        self.depth = 0
        self.deepest = 0

    def __call__(self, tok: str) -> None:
        self.count += 1
        if tok in (";", "{", "}"):
            self.statement = 0
            return
        self.statement += 1
        self.longest = max(self.longest, self.statement)
        if tok in ("(", "["):
            self.depth += 1
            self.deepest = max(self.deepest, self.depth)
        elif tok in (")", "]") and self.depth > 0:
            self.depth -= 1


def _define(rest: str, macros: dict[str, _Macro]) -> None:
    rest = rest.lstrip()
    m = _DEFINE.match(rest)
    if not m:
        return
    name, params, body = m.groups()
    if params is not None and rest[len(name):].startswith("("):
        names = tuple(p.strip() for p in params[1:-1].split(",") if p.strip())
        macros[name] = _Macro(names, tuple(_tokens(body)))
    else:  # object-like: whatever follows the name (a space before a paren) is the body
        macros[name] = _Macro(None, tuple(_tokens((params or "") + body)))


def measure_method_side(lines: list[tuple[str, int, str]]) -> _Measure:
    """Expand the method side of a program and measure it.

    ``lines``: (file name, line number, text) in program order, each text a line of
    :func:`pom_gl.glsl.logical_text`. Raises :class:`ExpansionTooLarge` naming the file and
    line where a bound was crossed."""
    macros: dict[str, _Macro] = {}
    budget = _Budget(MAX_EXPANDED_TOKENS)
    measure = _Measure()
    for name, lineno, text in lines:
        where = f"{name}:{lineno}"
        d = _DIRECTIVE.match(text)
        if d:
            kind, rest = d.groups()
            if kind == "define":
                _define(rest, macros)
            elif kind == "undef":
                macros.pop(rest.strip(), None)
            continue
        try:
            _expand(deque((t, frozenset()) for t in _tokens(text)), macros, budget, measure)
        except _OverBudget:
            raise ExpansionTooLarge(where, f"after macro expansion the method would be over "
                                           f"{MAX_EXPANDED_TOKENS} tokens (MAX_EXPANDED_TOKENS): "
                                           "macros that multiply their arguments are refused "
                                           "before the compiler sees them") from None
        if measure.longest > MAX_STATEMENT_TOKENS:
            raise ExpansionTooLarge(where, f"a statement of over {MAX_STATEMENT_TOKENS} tokens "
                                           "(MAX_STATEMENT_TOKENS) after macro expansion: split "
                                           "the expression into statements")
        if measure.deepest > MAX_NESTING:
            raise ExpansionTooLarge(where, f"parentheses or brackets nested over {MAX_NESTING} "
                                           "deep (MAX_NESTING) after macro expansion")
        if measure.count > MAX_EXPANDED_TOKENS:
            raise ExpansionTooLarge(where, f"the method is over {MAX_EXPANDED_TOKENS} tokens "
                                           "after macro expansion (MAX_EXPANDED_TOKENS)")
    return measure
