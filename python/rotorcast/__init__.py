"""rotorcast: propeller RPM from event-camera recordings of drones, and RPM-modulated Kalman
forecasting on the FRED dataset, from Python.

The functions wrap the Rust library (the same code as the ``rotorcast`` command), so their
numbers equal the command's::

    import rotorcast
    ev = rotorcast.read("seq/Event/events.raw")          # numpy structured array, faery's dtype
    table = rotorcast.rpm(sequence="seq")                 # the columns of ``rotorcast rpm``
    scores = rotorcast.eval("FRED", split="canonical")   # the JSON ``rotorcast eval`` writes

Long calls release the GIL and stop on Ctrl-C (``KeyboardInterrupt``). Bad input raises
:class:`InputError` (a ``ValueError``) with the command's message, which names the file and the
byte offset or line; damaged but readable data gives a :class:`DamageWarning`.
"""

from __future__ import annotations

import json
import os
import warnings
from pathlib import Path
from typing import Any, Dict, Iterator, Optional, Sequence, Tuple, Union

import numpy as np

from . import _rotorcast as _native

__all__ = [
    "EVENTS_DTYPE",
    "DamageWarning",
    "Error",
    "InputError",
    "RpmTable",
    "eval",
    "info",
    "read",
    "rpm",
    "stream",
    "synth",
    "__version__",
]

__version__: str = _native.VERSION

#: One event: time in µs after the time shift, pixel column and row, polarity (True = ON).
#: The same packed layout as faery's ``EVENTS_DTYPE`` (13 bytes).
EVENTS_DTYPE = np.dtype([("t", "<u8"), ("x", "<u2"), ("y", "<u2"), (("p", "on"), "?")])
assert EVENTS_DTYPE.itemsize == _native.EVENT_BYTES

PathLike = Union[str, "os.PathLike[str]"]
GeometryLike = Union[str, Tuple[int, int], None]


class Error(Exception):
    """An error of the rotorcast library, with the command line's message.

    ``exit_code`` is what the command would exit with (1 runtime, 2 bad input), ``path`` the
    file at fault (or None) and ``location`` where in it (``"byte 123"``, ``"line 4"``, or None).
    """

    def __init__(self, message: str, exit_code: int = 1, path: Optional[str] = None, location: Optional[str] = None):
        super().__init__(message)
        self.exit_code = exit_code
        self.path = path
        self.location = location


class InputError(Error, ValueError):
    """Bad input or bad arguments: a truncated or corrupt file, an unparsable annotation line,
    a missing folder, an invalid option (exit code 2 on the command line)."""


class DamageWarning(UserWarning):
    """The data looks damaged (time jumps, undefined words, events outside the sensor); the
    results from it may be wrong. ``strict=True`` makes this an :class:`InputError`."""


def _translate(e: Exception) -> Error:
    message, exit_code, path, location = e.args
    cls = InputError if exit_code == 2 else Error
    return cls(message, exit_code, path, location)


def _call(fn, *args):
    try:
        return fn(*args)
    except _native.NativeError as e:
        raise _translate(e) from None


def _warn_lines(lines: Sequence[str]) -> None:
    for text in lines:
        category = DamageWarning if "looks damaged" in text else UserWarning
        warnings.warn(text, category, stacklevel=3)


def _geometry(geometry: GeometryLike) -> Optional[str]:
    if geometry is None:
        return None
    if isinstance(geometry, str):
        return geometry
    width, height = geometry
    return f"{int(width)}x{int(height)}"


def _file_args(geometry: GeometryLike, time_shift: bool, event_time_offset_us: Optional[int], strict: bool) -> list:
    return [_geometry(geometry), bool(time_shift), event_time_offset_us, bool(strict)]


def _time(t: Optional[int], name: str) -> Optional[int]:
    if t is None:
        return None
    if isinstance(t, float) and not t.is_integer():
        raise InputError(f"{name} {t}: times are integer microseconds", 2)
    return int(t)


def info(path: PathLike, *, geometry: GeometryLike = None, time_shift: bool = True,
         event_time_offset_us: Optional[int] = None, strict: bool = False) -> Dict[str, Any]:
    """What ``rotorcast info --json`` says of an event file: format, geometry, event counts,
    time range, rates and damage. Streams the file once."""
    text, warning = _call(_native.info, os.fspath(path), *_file_args(geometry, time_shift, event_time_offset_us, strict))
    _warn_lines([warning] if warning else [])
    return json.loads(text)


def read(path: PathLike, t0: Optional[int] = None, t1: Optional[int] = None, geometry: GeometryLike = None,
         time_shift: bool = True, *, event_time_offset_us: Optional[int] = None, strict: bool = False) -> np.ndarray:
    """Every event of the file with ``t0 <= t < t1`` (µs after the time shift; either bound may
    be None), in file order, as a structured array of :data:`EVENTS_DTYPE`.

    The same events, in the same order, as ``rotorcast decode``. Formats: EVT 3.0, 2.0, 2.1
    ``.raw``, ``.dat`` and Prophesee ``.hdf5``. ``geometry`` (``"1280x720"`` or ``(1280, 720)``)
    is for files whose header gives none (one that contradicts the header is an
    :class:`InputError`); ``time_shift=False`` keeps times as encoded.
    """
    raw, warning = _call(_native.read, os.fspath(path), _time(t0, "t0"), _time(t1, "t1"),
                         *_file_args(geometry, time_shift, event_time_offset_us, strict))
    _warn_lines([warning] if warning else [])
    return raw.view(EVENTS_DTYPE)


def stream(path: PathLike, chunk_events: int = 1 << 20, *, t0: Optional[int] = None, t1: Optional[int] = None,
           geometry: GeometryLike = None, time_shift: bool = True, event_time_offset_us: Optional[int] = None,
           strict: bool = False) -> Iterator[np.ndarray]:
    """The events of :func:`read`, as arrays of at most ``chunk_events`` events each.

    Memory stays bounded by one chunk (13 bytes per event) plus the decoder's buffers,
    whatever the file's size. A damage warning, if any, comes when the file is exhausted.
    """
    s = _call(_native.Stream, os.fspath(path), int(chunk_events), _time(t0, "t0"), _time(t1, "t1"),
              *_file_args(geometry, time_shift, event_time_offset_us, strict))
    return _chunks(s)


def _chunks(s) -> Iterator[np.ndarray]:
    while True:
        raw = _call(s.next_chunk)
        if raw is None:
            break
        yield raw.view(EVENTS_DTYPE)
    warning = s.damage()
    _warn_lines([warning] if warning else [])


class RpmTable(np.ndarray):
    """The rows of ``rotorcast rpm`` as a structured array (columns as in ``rpm.csv``: missing
    values are NaN, and a rotor's ``samples`` is 0 where the job found fewer rotors), with
    ``stages``: the line naming where the RPM stages ran (CPU threads or GPU adapter)."""

    stages: str

    def __array_finalize__(self, obj) -> None:
        self.stages = getattr(obj, "stages", "")


def _flag(argv: list, name: str, value) -> None:
    if value is None or value is False:
        return
    if value is True:
        argv.append(f"--{name}")
    else:
        argv.extend([f"--{name}", os.fspath(value) if isinstance(value, os.PathLike) else str(value)])


def _global(backend: str, quiet: bool = True) -> list:
    return ["rotorcast", "--backend", str(backend)] + (["--quiet"] if quiet else [])


def _event_flags(argv: list, geometry: GeometryLike, time_shift: bool, event_time_offset_us: Optional[int], strict: bool) -> None:
    _flag(argv, "geometry", _geometry(geometry))
    _flag(argv, "no-time-shift", not time_shift)
    _flag(argv, "event-time-offset-us", event_time_offset_us)
    _flag(argv, "strict", strict)


def rpm(sequence: Optional[PathLike] = None, events: Optional[PathLike] = None, boxes: Optional[PathLike] = None,
        method: str = "paper", per_rotor: bool = False, backend: str = "auto", threads: Optional[int] = None, *,
        rotors: int = 4, blades: Optional[int] = None, class_blades: Optional[Dict[str, int]] = None,
        percentile: int = 70, geometry: GeometryLike = None, time_shift: bool = True,
        event_time_offset_us: Optional[int] = None, strict: bool = False) -> RpmTable:
    """RPM per (track, annotated frame), as ``rotorcast rpm``: from a FRED ``sequence`` folder,
    or from an ``events`` file and its ``boxes`` (``coordinates.txt``).

    ``method`` is ``"paper"`` or ``"refined"`` (adds ``confidence``); ``per_rotor`` adds the
    per-rotor columns for ``rotors`` rotors. ``backend`` is ``"auto"``, ``"gpu"`` or ``"cpu"``
    (same rows on every path); ``threads`` bounds the worker threads of this call.
    """
    argv = _global(backend) + ["rpm"]
    if sequence is not None:
        _flag(argv, "sequence", sequence)
    if events is not None:
        _flag(argv, "events", events)
    if boxes is not None:
        _flag(argv, "boxes", boxes)
    _flag(argv, "rpm-method", method)
    _flag(argv, "per-rotor", per_rotor)
    _flag(argv, "rotors", rotors)
    _flag(argv, "blades", blades)
    for cls, n in (class_blades or {}).items():
        _flag(argv, "class-blades", f"{cls}={n}")
    _flag(argv, "percentile", percentile)
    _event_flags(argv, geometry, time_shift, event_time_offset_us, strict)
    cols, stages, lines = _call(_native.rpm, argv, threads)
    _warn_lines(lines)
    n = len(cols[0][1]) if cols else 0
    table = np.empty(n, dtype=[(name, arr.dtype) for name, arr in cols]).view(RpmTable)
    for name, arr in cols:
        table[name] = arr
    table.stages = stages
    return table


def eval(fred: Optional[PathLike] = None, split: str = "canonical", methods: str = "paper",  # noqa: A001
         config: Optional[PathLike] = None, *, sequence: Optional[PathLike] = None, half: str = "test",
         annotations: Optional[str] = None, rpm_csv: Optional[PathLike] = None, out: Optional[PathLike] = None,
         resume: bool = False, shard: Optional[str] = None, skip_missing: bool = False, fail_fast: bool = False,
         bootstrap: Optional[int] = None, seed: Optional[int] = None, csv: Optional[PathLike] = None,
         plots: Optional[PathLike] = None, backend: str = "auto", threads: Optional[int] = None,
         geometry: GeometryLike = None, time_shift: bool = True, event_time_offset_us: Optional[int] = None,
         strict: bool = False) -> Dict[str, Any]:
    """Score forecasting methods as ``rotorcast eval`` does, and return the JSON it writes
    (``--json``) as a dict: per-sequence and pooled ADE/FDE, bootstrap intervals, failures.

    ``fred`` is the FRED root with ``split`` (``canonical``, ``challenging``, ``all`` or a file of
    ids) and ``half``; or give one ``sequence`` folder. ``methods`` is a comma-separated list or
    ``"paper"`` / ``"all"``; ``config`` a JSON file written by ``rotorcast tune``. When some
    sequences fail the others are scored, the failures are in the result, and a warning says so.
    """
    argv = _global(backend) + ["eval"]
    _flag(argv, "fred", fred)
    _flag(argv, "sequence", sequence)
    if sequence is None:
        _flag(argv, "split", split)
        _flag(argv, "half", half)
    _flag(argv, "methods", methods)
    _flag(argv, "config", config)
    _flag(argv, "annotations", annotations)
    _flag(argv, "rpm-csv", rpm_csv)
    _flag(argv, "out", out)
    _flag(argv, "resume", resume)
    _flag(argv, "shard", shard)
    _flag(argv, "skip-missing", skip_missing)
    _flag(argv, "fail-fast", fail_fast)
    _flag(argv, "bootstrap", bootstrap)
    _flag(argv, "seed", seed)
    _flag(argv, "csv", csv)
    _flag(argv, "plots", plots)
    _event_flags(argv, geometry, time_shift, event_time_offset_us, strict)
    text, failed = _call(_native.eval, argv, threads)
    if failed:
        warnings.warn(failed, UserWarning, stacklevel=2)
    return json.loads(text)


def synth(out: PathLike, sequences: int = 4, seed: int = 0, duration: float = 10.0, drones: str = "1-2", *,
          steady: bool = False, threads: Optional[int] = None, **options: Any) -> Path:
    """Write a synthetic FRED-layout dataset with ground truth into ``out`` (new or empty), as
    ``rotorcast synth`` does, and return its path. Every other option of ``rotorcast synth``
    is a keyword argument with ``_`` for ``-`` (``noise_rate=2e4``, ``geometry="640x480"``,
    ``classes="mini2,tello"``, ``hot_pixels=0``, ``max_rate=5e6`` ...)."""
    argv = _global("cpu") + ["synth"]
    _flag(argv, "out", out)
    _flag(argv, "sequences", sequences)
    _flag(argv, "seed", seed)
    _flag(argv, "duration", duration)
    _flag(argv, "drones", drones)
    _flag(argv, "steady", steady)
    for name, value in options.items():
        _flag(argv, name.replace("_", "-"), value)
    _call(_native.run, argv, threads)
    return Path(out)
