"""Output paths checked before any work, and files written atomically.

``check_output_path`` refuses, with one line naming the option, an output that could only fail later (after a
long run): an empty path, a parent that is a file, a file where a folder is wanted (or the reverse), a place that
is not writable. It creates nothing, so a rejected command leaves no empty ``--out`` folder behind.

``atomic_path`` and the ``write_*``/``save*_atomic`` helpers (from :mod:`maglev_env.files`) write every output of
the commands: a temporary name in the target's own folder, renamed into place only when complete (a failed or
interrupted run, or a full disk, never leaves a file that looks finished); an error names the path; JSON is
strict (non-finite numbers as null).
"""
from __future__ import annotations

import os
from pathlib import Path

# the writers live in maglev_env (the bottom layer: the solver uses them too)
from maglev_env.files import (  # noqa: F401 (re-exported)
    atomic_path,
    dumps_strict,
    restaged_error,
    savefig_atomic,
    savetxt_atomic,
    strict_json_data,
    write_bytes_atomic,
    write_json_atomic,
    write_text_atomic,
)

from .errors import OutputPathError

KINDS = ("file", "dir")


def check_output_path(path: str | os.PathLike | None, option: str, kind: str = "file") -> Path:
    """``path`` as a Path if it can be written as a ``kind`` ('file' or 'dir'); raise OutputPathError otherwise.

    Nothing is created. An existing path must already be of the wanted kind; for a path that does not exist yet,
    the nearest existing ancestor must be a writable folder (its missing folders are created later).
    """
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    if path is None or not isinstance(path, (str, os.PathLike)):
        raise OutputPathError(f"{option}: expected a path, got {path!r}")
    text = os.fspath(path)
    if not isinstance(text, str) or not text.strip():
        raise OutputPathError(f"{option}: the path is empty; give a file or folder name")
    if "\0" in text:
        raise OutputPathError(f"{option}: the path {text!r} contains a NUL character")
    target = Path(text).expanduser()
    if target.exists():
        if kind == "dir" and not target.is_dir():
            raise OutputPathError(f"{option}: {str(target)!r} is a file, a folder is wanted")
        if kind == "file" and target.is_dir():
            raise OutputPathError(f"{option}: {str(target)!r} is a folder, a file name is wanted")
        folder = target if kind == "dir" else target.parent
        if not os.access(folder, os.W_OK | os.X_OK):
            raise OutputPathError(f"{option}: {str(folder)!r} is not writable")
        if kind == "file" and not os.access(target, os.W_OK):
            raise OutputPathError(f"{option}: {str(target)!r} is not writable")
        return target
    ancestor = target.parent
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise OutputPathError(f"{option}: {str(ancestor)!r} is a file, so {str(target)!r} cannot be created")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise OutputPathError(f"{option}: {str(ancestor)!r} is not writable, so {str(target)!r} cannot be created")
    return target


def _same_file(a: Path, b: Path) -> bool:
    """Whether ``a`` and ``b`` name one file: the same inode (a hard link, a symlink) where both exist, else the same
    resolved path."""
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
        return os.path.realpath(a) == os.path.realpath(b)
    except (OSError, ValueError):  # a NUL in a path: the option's own check names it
        return False


def refuse_output_is_input(outputs, inputs) -> None:
    """Refuse (OutputPathError, one line) an output that is one of the command's inputs, or two outputs that are
    one file, before any work: writing it would replace the input (``--trace M.zip`` of ``--controller M.zip``).

    ``outputs`` and ``inputs``: (option, path) pairs (None paths are skipped); a folder output is given as the
    files the command writes in it. Files are compared with ``os.path.samefile`` (hard links and symlinks
    included) where they exist, by their resolved paths otherwise.
    """
    outputs = [(option, Path(os.fspath(path)).expanduser()) for option, path in outputs if path is not None]
    inputs = [(option, Path(os.fspath(path)).expanduser()) for option, path in inputs if path is not None]
    for k, (option, out) in enumerate(outputs):
        for in_option, source in inputs:
            if _same_file(out, source):
                same = "" if os.fspath(out) == os.fspath(source) else f" {str(source)!r}, the same file"
                raise OutputPathError(f"{option} {str(out)!r} is an input of this command ({in_option}{same}): "
                                      f"writing it would replace the input; give another path")
        for other_option, other in outputs[k + 1:]:
            if _same_file(out, other):
                raise OutputPathError(f"{option} and {other_option} name the same file {str(out)!r}: give each "
                                      f"output its own path")


def recorded_path(path: str | os.PathLike, folder: str | os.PathLike) -> str:
    """``path`` as an index inside ``folder`` records it: relative to ``folder`` (POSIX separators) when it lies
    inside it, so that a moved or copied folder still finds it; absolute otherwise."""
    target, base = Path(os.path.abspath(path)), Path(os.path.abspath(folder))
    try:
        return target.relative_to(base).as_posix()
    except ValueError:
        return str(target)


def resolve_recorded_path(recorded: str | os.PathLike, folder: str | os.PathLike) -> Path:
    """The file an index in ``folder`` names with ``recorded`` (``recorded_path``): a relative path is relative to
    the folder (or, as written by earlier versions, to the working directory); an absolute path that no longer
    exists (the folder was moved or copied) is looked for under the folder by its trailing parts (at least the
    file and its folder, ``trial_3/best_model.zip``). The best guess is returned even if it does not exist."""
    recorded, folder = Path(recorded), Path(folder)
    if not recorded.is_absolute():
        inside = folder / recorded
        return inside if inside.exists() or not recorded.exists() else recorded
    if recorded.exists():
        return recorded
    parts = recorded.parts[1:]
    for k in range(len(parts) - 1):  # the longest tail first; never the bare file name alone
        candidate = folder.joinpath(*parts[k:])
        if len(parts) - k >= 2 and candidate.exists():
            return candidate
    return recorded
