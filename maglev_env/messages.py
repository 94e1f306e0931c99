"""One-line error messages: the one formatter every command-line error goes through.

The command line's rule is "exit 2 and one line naming the parameter or file"; an exception's own text may span
several lines (YAML parser errors, OS errors with a file name), so every boundary that shows one uses
``one_line``, and every YAML reader names the problem's place with ``yaml_problem``.
"""
from __future__ import annotations

MAX_CHARS = 300  # a message longer than this is cut: it would only repeat a file's content


def yaml_problem(exc: BaseException) -> str:
    """``line L, column C: <problem>`` of a YAML parser error (the place is omitted where the parser gives none)."""
    mark = getattr(exc, "problem_mark", None)
    where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
    problem = getattr(exc, "problem", None) or (str(exc).splitlines() or [type(exc).__name__])[0]
    return f"{where}YAML error: {problem}"


def one_line(exc: BaseException) -> str:
    """The message of ``exc`` on one line, whitespace collapsed, at most ``MAX_CHARS`` characters."""
    if isinstance(exc, OSError) and exc.filename is not None:
        reason = str(exc.strerror or exc)
        text = reason if str(exc.filename) in reason else f"{reason}: {exc.filename!s}"  # the file named once
    elif hasattr(exc, "problem_mark") or type(exc).__module__.startswith("yaml"):
        mark = getattr(exc, "problem_mark", None)
        name = f"{mark.name}: " if mark is not None and getattr(mark, "name", None) else ""
        text = name + yaml_problem(exc)
    else:
        text = str(exc) or type(exc).__name__
    text = " ".join(text.split())
    return text if len(text) <= MAX_CHARS else text[:MAX_CHARS - 3] + "..."
