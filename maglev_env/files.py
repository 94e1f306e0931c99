"""Files written atomically, and strict JSON: the one writer of every output of the project's commands.

``atomic_path`` yields a temporary name in the target's own folder (same file system, so ``os.replace`` is an
atomic rename) and moves it into place only when the block succeeds: a run that fails, is interrupted or meets a
full disk never leaves a file that looks finished under its final name, and a reader sees either the old file or
the complete new one. A failure to write raises ``OSError`` whose message names the target path. The file gets
the permissions the umask gives a new file (0o666 less the umask), not ``tempfile``'s 0o600.

JSON is written strictly (RFC 8259): a non-finite number (NaN, Infinity), which ``json`` would write as the
invalid tokens ``NaN``/``Infinity``, is written as ``null``.

``maglev_env`` is the bottom layer of the project; ``agents.common.files`` re-exports these.
"""
from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any


def _named(exc: OSError, target: Path) -> OSError:
    """The OSError ``exc`` re-worded to name ``target`` (errno kept)."""
    reason = exc.strerror or str(exc) or type(exc).__name__
    named = OSError(exc.errno, f"cannot write {target}: {reason}") if exc.errno else OSError(
        f"cannot write {target}: {reason}")
    named.filename = str(target)
    return named


def current_umask() -> int:
    """The process's umask (read by setting and restoring it)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def honour_umask(path: str | os.PathLike) -> None:
    """Give ``path`` the permissions a plain ``open(path, "w")`` would: 0o666 less the umask (``tempfile`` creates
    its files 0o600, which would make every output private whatever the user's umask)."""
    os.chmod(path, 0o666 & ~current_umask())


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path`` (same suffix); on success rename it onto ``path``, else delete it.

    The temporary name starts with a dot and holds ``.partial``, so it never looks like a finished output; its
    suffix is kept so that writers that add a missing suffix (SB3's ``save``, numpy) write exactly there. An
    ``OSError`` (full disk, read-only folder...) is re-raised naming ``path``.
    """
    target = Path(path)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp_name = tempfile.mkstemp(dir=target.parent, prefix=f".{target.stem}.",
                                        suffix=f".partial{target.suffix}")
        os.close(fd)
    except OSError as exc:
        raise _named(exc, target) from exc
    tmp = Path(tmp_name)
    try:
        try:
            yield tmp
            honour_umask(tmp)
            os.replace(tmp, target)
        except OSError as exc:
            if str(target) in str(exc):
                raise
            raise _named(exc, target) from exc
    except BaseException:  # KeyboardInterrupt included: no half-written file may survive
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> Path:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; returns the path."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def strict_json_data(data: Any) -> Any:
    """``data`` with every non-finite float (numpy's included) replaced by None and numpy scalars/arrays made
    plain, so that ``json.dumps(..., allow_nan=False)`` accepts it."""
    if isinstance(data, dict):
        return {k: strict_json_data(v) for k, v in data.items()}
    if isinstance(data, (list, tuple)):
        return [strict_json_data(v) for v in data]
    if hasattr(data, "tolist") and not isinstance(data, (str, bytes)):  # numpy scalar or array
        return strict_json_data(data.tolist())
    if isinstance(data, float) and not math.isfinite(data):
        return None
    return data


def dumps_strict(data: Any, indent: int | None = 2) -> str:
    """Strict JSON text of ``data`` (non-finite numbers as null)."""
    return json.dumps(strict_json_data(data), indent=indent, allow_nan=False)


def write_json_atomic(path: str | os.PathLike, data: Any) -> Path:
    """Write ``data`` as indented strict JSON (non-finite numbers as null) to ``path`` atomically."""
    return write_text_atomic(path, dumps_strict(data) + "\n")


def savefig_atomic(fig, path: str | os.PathLike, **kwargs) -> Path:
    """``fig.savefig`` to ``path`` atomically (the format from ``path``'s suffix unless given)."""
    target = Path(path)
    kwargs.setdefault("format", target.suffix.lstrip(".") or "png")
    with atomic_path(target) as tmp:
        fig.savefig(tmp, **kwargs)
    return target


def savetxt_atomic(path: str | os.PathLike, data, **kwargs) -> Path:
    """``numpy.savetxt`` to ``path`` atomically."""
    import numpy as np

    with atomic_path(path) as tmp:
        np.savetxt(tmp, data, **kwargs)
    return Path(path)


def restaged_error(exc: OSError, stage: Path, out: Path) -> OSError:
    """``exc`` with the staging folder's name replaced by the final folder's (the file the user will look for)."""
    text = str(exc.strerror or exc)
    filename = str(exc.filename) if exc.filename is not None else None
    if filename and filename.startswith(str(stage)):
        filename = str(out) + filename[len(str(stage)):]
    if str(stage) in text:
        text = text.replace(str(stage), str(out))
    elif filename:
        text = f"cannot write {filename}: {text}"
    else:
        text = f"cannot write into {out}: {text}"
    named = OSError(exc.errno, text) if exc.errno else OSError(text)
    named.filename = filename
    return named


@contextlib.contextmanager
def staged_folder(out: str | os.PathLike) -> Iterator[Path]:
    """Yield a staging folder beside ``out`` (``.<name>.XXXX.partial``); when the block succeeds, move each of its
    entries into ``out`` (created if missing, same-named entries replaced), else delete it: a failure while writing
    (a full disk, a plot that fails) leaves no half set of files in ``out`` that looks finished. An ``OSError`` that
    names a staged file is re-raised naming the file in ``out``."""
    out = Path(out)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        stage = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.", suffix=".partial"))
    except OSError as exc:
        raise _named(exc, out) from exc
    try:
        try:
            yield stage
            out.mkdir(parents=True, exist_ok=True)
            for item in sorted(stage.iterdir()):
                target = out / item.name
                if item.is_dir() and target.is_dir():
                    shutil.rmtree(target)
                os.replace(item, target)
        except OSError as exc:
            raise restaged_error(exc, stage, out) from exc
    finally:
        shutil.rmtree(stage, ignore_errors=True)
