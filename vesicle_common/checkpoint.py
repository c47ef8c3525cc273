"""Checkpoint files: a nested dict of numbers, strings, None, lists, tuples and numpy arrays,
stored exactly (bit for bit) in one ``.npz`` and written atomically.

Layout: every array is an entry ``a<k>`` of the npz; the tree itself is JSON in the 0-d string
entry ``tree`` (arrays replaced by ``{"__array__": "a<k>"}``, tuples by ``{"__tuple__": [...]}``);
floats go through ``repr`` (shortest round-trip form, so they come back identical, NaN and
infinities included). Nothing is pickled: ``numpy.load(path, allow_pickle=False)`` reads it.

:func:`write` writes to a temporary file in the same folder, flushes it to disk and moves it
onto the target with ``os.replace``: a reader (or a process killed at any moment) sees the old
file or the new one, never a part of one.
"""
from __future__ import annotations

import json
import os
import tempfile

import numpy as np

FORMAT = 1


def _umask() -> int:
    old = os.umask(0)
    os.umask(old)
    return old


#: mode of the files written (mkstemp makes 0600; the outputs get the usual 0666 & ~umask)
FILE_MODE = 0o666 & ~_umask()


def _encode(obj, arrays: dict):
    if isinstance(obj, np.ndarray):
        key = f"a{len(arrays)}"
        arrays[key] = obj
        return {"__array__": key}
    if isinstance(obj, dict):
        for k in obj:
            if not isinstance(k, str) or k.startswith("__"):
                raise TypeError(f"checkpoint keys must be strings not starting with '__': {k!r}")
        return {k: _encode(v, arrays) for k, v in obj.items()}
    if isinstance(obj, tuple):
        return {"__tuple__": [_encode(v, arrays) for v in obj]}
    if isinstance(obj, list):
        return [_encode(v, arrays) for v in obj]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return {"__float__": repr(float(obj))}
    if obj is None or isinstance(obj, str):
        return obj
    raise TypeError(f"cannot checkpoint a {type(obj).__name__}")


def _decode(obj, data):
    if isinstance(obj, dict):
        if "__array__" in obj:
            return np.array(data[obj["__array__"]])
        if "__tuple__" in obj:
            return tuple(_decode(v, data) for v in obj["__tuple__"])
        if "__float__" in obj:
            return float(obj["__float__"])
        return {k: _decode(v, data) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_decode(v, data) for v in obj]
    return obj


def atomic_write(path, write):
    """Call ``write(tmp_path)``, flush the file to disk, then move it onto ``path``."""
    path = os.fspath(path)
    d = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(dir=d, prefix=".tmp-", suffix=os.path.splitext(path)[1])
    os.close(fd)
    try:
        write(tmp)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.chmod(tmp, FILE_MODE)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise


def write(path, state: dict):
    """Store the nested dict ``state`` at ``path`` (npz, atomic)."""
    arrays = {}
    tree = _encode({"format": FORMAT, "state": state}, arrays)
    text = json.dumps(tree)

    def save(tmp):
        with open(tmp, "wb") as fh:
            np.savez(fh, tree=np.array(text), **arrays)

    atomic_write(path, save)


def read(path) -> dict:
    """The dict stored by :func:`write`; ValueError if the file is not a checkpoint."""
    try:
        with np.load(os.fspath(path), allow_pickle=False) as data:
            tree = json.loads(str(data["tree"][()]))
            out = _decode(tree, data)
    except (OSError, KeyError, ValueError) as exc:
        raise ValueError(f"{path} is not a readable checkpoint ({exc})") from None
    if out.get("format") != FORMAT:
        raise ValueError(f"{path}: checkpoint format {out.get('format')!r}, expected {FORMAT}")
    return out["state"]
