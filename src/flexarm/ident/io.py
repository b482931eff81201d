"""Readers for a user's measured data: CSV/text, NumPy NPZ and MATLAB MAT files (the only file I/O of ``ident``)."""

from __future__ import annotations

import re
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import DataError, ParameterError

__all__ = ["DataSet", "load_data"]

_TEXT_SUFFIXES = (".csv", ".txt", ".dat", ".tsv", ".asc")
# Column (or NPZ/MAT variable) names read as a time column, compared in lower case without spaces.
_TIME_NAMES = ("t", "time", "times", "t_s", "time_s", "t(s)", "time(s)", "t[s]", "time[s]", "seconds", "timestamp")
# A time column's steps may differ from their median by this fraction (values printed with few digits).
_TIME_RTOL = 1e-3


@dataclass(frozen=True, eq=False)
class DataSet:
    """Input and output time series read from one file.

    Attributes
    ----------
    y : numpy.ndarray, shape (n_samples, n_outputs)
        Outputs, time first, in the file's units.
    u : numpy.ndarray or None, shape (n_samples, n_inputs)
        Inputs, or None if no input column was selected.
    output_names, input_names : tuple of str
        The selected columns' names (header names, or ``var`` / ``var[j]`` for NPZ and MAT variables, or
        ``col<j>`` for a text file without a header; j is 1-based).
    path : pathlib.Path
        The file read.
    variables : tuple of str
        The NPZ/MAT variables the selected columns come from, in order (empty for a text file).
    time : numpy.ndarray or None, shape (n_samples,)
        The file's time column, s, if it has one (see ``load_data``); never among the signals.
    time_name : str or None
        That column's name.
    text_columns : tuple of str
        The text file's columns of text, not numbers (such as ``active_controller`` in the
        ``timeseries.csv`` that ``flexarm run`` writes), left out: never a signal.
    """

    y: np.ndarray
    u: np.ndarray | None
    output_names: tuple[str, ...]
    input_names: tuple[str, ...]
    path: Path
    variables: tuple[str, ...] = ()
    time: np.ndarray | None = None
    time_name: str | None = None
    text_columns: tuple[str, ...] = ()

    @property
    def n_samples(self) -> int:
        """Number of samples."""
        return int(self.y.shape[0])

    @property
    def dt(self) -> float | None:
        """The sample time of the time column (the median step), s; None without one."""
        if self.time is None:
            return None
        return float(np.median(np.diff(self.time)))


def load_data(path: str | Path, *, inputs: str | int | Sequence[str | int] | None = None,
              outputs: str | int | Sequence[str | int] | None = None) -> DataSet:
    """Read input/output columns from a CSV or text, NPZ or MATLAB (v5/v7) file.

    Parameters
    ----------
    path : str or path-like
        ``.csv/.txt/.dat/.tsv/.asc`` (comma-, tab- or space-separated numbers, optionally one header line
        of names, ``#`` comments), ``.npz`` (``numpy.savez``) or ``.mat`` (``scipy.io.loadmat``; v7.3/HDF5
        is not supported). Every variable of an NPZ/MAT file must be a 1-D or 2-D real array; 2-D arrays are
        time first, except that one with more columns than rows is read as (signals x time) and transposed.
    inputs, outputs : str, int or sequence of (str or int), optional
        Column selections. Each item is a 1-based column number over all the file's columns in order, a
        range ``'3-5'``, a column name, or an NPZ/MAT variable name (all its columns). A string is split at
        commas: ``'1'``, ``'u,y'``, ``'3-30'``. Default: no inputs; every column not used as an input (and
        not the time column, nor a column of text) is an output.

    Returns
    -------
    DataSet
        The selected columns as float64 arrays (inputs may be None), the variables they come from, and the
        time column if there is one.

    Raises
    ------
    DataError
        Missing or unreadable file, a non-numeric value in a column of numbers (the column and line named),
        ragged data, columns of different lengths (named, with
        their lengths), a time column that is not uniformly sampled.
    ParameterError
        A selection that names no column or variable (the message lists those of the file), a column number
        out of range, a column used twice, or a column of text.

    Notes
    -----
    **Time column.** A column (or NPZ/MAT variable) named ``t``, ``time``, ``time_s``, ``time (s)``,
    ``seconds`` or ``timestamp`` (any case), or else a first column that increases in equal steps, is the
    file's time: it is left out of the default outputs and returned as ``DataSet.time``. Its steps must be
    equal to 0.1 % (``DataSet.dt`` is their median). A time column selected explicitly as an input or an
    output is a signal like any other.

    **Text columns.** A column of a text file whose every value is text (not a number) is left out of the
    default outputs and named in ``DataSet.text_columns``; selecting it is an error. A column of numbers with
    one value of text is an error that names the column and the line.
    """
    path, names, columns, sources, text = _valid_load_data(path)
    in_idx = _select(inputs, names, columns, "inputs", path, sources) if inputs is not None else []
    out_idx = _select(outputs, names, columns, "outputs", path, sources) if outputs is not None else None
    for arg, idx in (("inputs", in_idx), ("outputs", out_idx or [])):
        chosen = [names[i] for i in idx if i in text]
        if chosen:
            raise ParameterError(f"{arg}: column(s) {', '.join(map(repr, chosen))} of {path.name} hold text, "
                                 "not numbers")
    t_idx = _time_column(names, columns, set(in_idx) | set(out_idx or []) | text)
    if out_idx is None:
        out_idx = [i for i in range(len(names)) if i not in in_idx and i != t_idx and i not in text]
    if not out_idx:
        raise ParameterError(f"outputs: no output column left in {path.name} (columns: {', '.join(names)})")
    both = sorted(set(in_idx) & set(out_idx))
    if both:
        raise ParameterError(f"outputs: column(s) {', '.join(names[i] for i in both)} also selected as inputs")
    used = in_idx + out_idx + ([t_idx] if t_idx is not None else [])
    lengths = {columns[i].shape[0] for i in used}
    if len(lengths) != 1:
        what = ", ".join(f"{names[i]} ({columns[i].shape[0]} samples)" for i in used)
        raise DataError(f"{path.name}: the selected columns have different lengths: {what}; choose the "
                        f"ones that belong together with inputs/outputs")
    y = np.column_stack([columns[i] for i in out_idx])
    u = np.column_stack([columns[i] for i in in_idx]) if in_idx else None
    variables = tuple(dict.fromkeys(sources[i] for i in in_idx + out_idx if sources[i] is not None))
    time = None if t_idx is None else _valid_time(columns[t_idx], names[t_idx], path)
    return DataSet(y=y, u=u, output_names=tuple(names[i] for i in out_idx),
                   input_names=tuple(names[i] for i in in_idx), path=path, variables=variables, time=time,
                   time_name=None if t_idx is None else names[t_idx],
                   text_columns=tuple(names[i] for i in sorted(text)))


def _time_column(names: list[str], columns: list[np.ndarray], picked: set[int]) -> int | None:
    """Index of the file's time column (see ``load_data``'s Notes), or None; never a picked column."""
    for i, name in enumerate(names):
        if i not in picked and name.lower().replace(" ", "") in _TIME_NAMES:
            return i
    if 0 in picked or len(columns) < 2 or columns[0].shape[0] < 3:
        return None
    steps = np.diff(columns[0])
    if np.all(np.isfinite(steps)) and np.all(steps > 0.0):
        dt = float(np.median(steps))
        if np.max(np.abs(steps - dt)) <= _TIME_RTOL * dt:
            return 0
    return None


def _valid_time(t: np.ndarray, name: str, path: Path) -> np.ndarray:
    steps = np.diff(t)
    if t.shape[0] < 2 or not np.all(np.isfinite(t)) or not np.all(steps > 0.0):
        raise DataError(f"{path.name}: time column {name!r} must increase strictly (finite values)")
    dt = float(np.median(steps))
    worst = float(np.max(np.abs(steps - dt)))
    if worst > _TIME_RTOL * dt:
        raise DataError(f"{path.name}: time column {name!r} is not uniformly sampled (steps from "
                        f"{float(steps.min()):.6g} to {float(steps.max()):.6g} s); resample it first")
    return t


def _valid_load_data(path) -> tuple[Path, list[str], list[np.ndarray], list[str | None], set[int]]:
    path = Path(path)
    if not path.is_file():
        raise DataError(f"path: no such file {str(path)!r}")
    suffix = path.suffix.lower()
    if suffix in _TEXT_SUFFIXES:
        names, columns, text = _read_text(path)
        sources = [None] * len(names)
    elif suffix == ".npz":
        (names, columns, sources), text = _read_npz(path), set()
    elif suffix == ".mat":
        (names, columns, sources), text = _read_mat(path), set()
    else:
        raise DataError(f"path: expected a {', '.join(_TEXT_SUFFIXES)}, .npz or .mat file, got {path.name!r}")
    if len(columns) == len(text):
        raise DataError(f"{path.name}: no numeric column found")
    return path, names, columns, sources, text


def _read_text(path: Path) -> tuple[list[str], list[np.ndarray], set[int]]:
    """(names, columns, indices of the columns of text); a column of text is all NaN in ``columns``."""
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise DataError(f"{path.name}: cannot read as text ({exc})") from None
    lines = [ln for ln in (raw.split("#", 1)[0].strip() for raw in text.splitlines()) if ln]
    if not lines:
        raise DataError(f"{path.name}: no data")
    delimiter = "," if "," in lines[0] else (";" if ";" in lines[0] else None)

    def split(line: str) -> list[str]:
        if delimiter is None:
            return line.split()
        tokens = [t.strip() for t in line.split(delimiter)]
        return tokens[:-1] if tokens and tokens[-1] == "" else tokens          # a trailing delimiter

    header = split(lines[0])
    try:
        [float(t) for t in header if t]
        names = None
    except ValueError:
        names = [t.strip('"').strip("'") or f"col{j + 1}" for j, t in enumerate(header)]
        lines = lines[1:]
    first = 2 if names else 1  # the file's line number of the first data line (comments and blanks not counted)
    rows = [split(line) for line in lines]
    if not rows:
        raise DataError(f"{path.name}: a header but no data")
    widths = {len(r) for r in rows}
    if len(widths) != 1:
        raise DataError(f"{path.name}: rows have different numbers of columns {sorted(widths)}")
    width = widths.pop()
    if names is None:
        names = [f"col{j + 1}" for j in range(width)]
    if len(names) != width:
        raise DataError(f"{path.name}: the header has {len(names)} names but the rows have {width} columns")
    data = np.full((len(rows), width), np.nan)
    text: set[int] = set()
    for j in range(width):
        bad = []
        for n, row in enumerate(rows):
            if row[j]:
                try:
                    data[n, j] = float(row[j])
                except ValueError:
                    bad.append(n)
        if bad and len(bad) == sum(bool(row[j]) for row in rows):
            text.add(j)  # a column of text (a label per sample): not a signal
        elif bad:
            n = bad[0]
            raise DataError(f"{path.name}: non-numeric value {rows[n][j][:30]!r} in column {names[j]!r} "
                            f"(column {j + 1}) on data line {n + first}: {lines[n][:60]!r}")
    return names, [data[:, j] for j in range(width)], text


def _read_npz(path: Path) -> tuple[list[str], list[np.ndarray], list[str]]:
    try:
        with np.load(path, allow_pickle=False) as archive:
            variables = [(k, archive[k]) for k in archive.files]
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        raise DataError(f"{path.name}: cannot read as NPZ ({exc})") from None
    return _columns_of(path, variables)


def _read_mat(path: Path) -> tuple[list[str], list[np.ndarray], list[str]]:
    import scipy.io

    try:
        contents = scipy.io.loadmat(path)
    except NotImplementedError:
        raise DataError(f"{path.name}: MATLAB v7.3 (HDF5) files are not supported; save with '-v7'") from None
    except (OSError, ValueError, TypeError, IndexError, scipy.io.matlab.MatReadError) as exc:
        # (scipy raises IndexError on some truncated headers)
        raise DataError(f"{path.name}: cannot read as a MATLAB file ({type(exc).__name__}: {exc})") from None
    variables = [(k, v) for k, v in contents.items() if not k.startswith("__")]
    variables = [(k, v) for k, v in variables if isinstance(v, np.ndarray) and v.dtype.kind in "biuf"]
    return _columns_of(path, variables)


def _columns_of(path: Path, variables) -> tuple[list[str], list[np.ndarray], list[str]]:
    names, columns, sources = [], [], []
    for key, value in variables:
        arr = np.asarray(value)
        if arr.dtype.kind not in "biuf":
            raise DataError(f"{path.name}: variable {key!r} is not a real numeric array (dtype {arr.dtype})")
        arr = arr.astype(float)
        if arr.ndim == 1:
            arr = arr[:, None]
        if arr.ndim != 2:
            raise DataError(f"{path.name}: variable {key!r} must be 1-D or 2-D, got shape {arr.shape}")
        if arr.shape[1] > arr.shape[0]:
            arr = arr.T                                        # (signals x time) -> time first
        for j in range(arr.shape[1]):
            names.append(key if arr.shape[1] == 1 else f"{key}[{j + 1}]")
            columns.append(arr[:, j])
            sources.append(key)
    return names, columns, sources


def _select(spec, names: list[str], columns: list[np.ndarray], arg: str, path: Path,
            sources: list[str | None]) -> list[int]:
    """Column indices (0-based, in order, no repeats) for a selection; see ``load_data``."""
    if isinstance(spec, str):
        items = [s.strip() for s in spec.split(",")]
    elif isinstance(spec, int | np.integer):
        items = [spec]
    else:
        items = list(spec)
    picked: list[int] = []
    for item in items:
        for idx in _resolve(item, names, columns, arg, path, sources):
            if idx in picked:
                raise ParameterError(f"{arg}: column {names[idx]} selected twice")
            picked.append(idx)
    if not picked:
        raise ParameterError(f"{arg}: the selection {spec!r} names no column")
    return picked


def _resolve(item, names: list[str], columns: list[np.ndarray], arg: str, path: Path,
             sources: list[str | None]) -> list[int]:
    n = len(names)
    if isinstance(item, bool):
        raise ParameterError(f"{arg}: expected column numbers or names, got {item!r}")
    if isinstance(item, int | np.integer):
        item = str(int(item))
    if not isinstance(item, str) or not item:
        raise ParameterError(f"{arg}: expected column numbers or names, got {item!r}")
    m = re.fullmatch(r"(\d+)(?:-(\d+))?", item)
    if m:
        lo = int(m.group(1))
        hi = int(m.group(2)) if m.group(2) else lo
        if not 1 <= lo <= hi <= n:
            raise ParameterError(f"{arg}: column numbers run from 1 to {n}, got {item!r}")
        return list(range(lo - 1, hi))
    exact = [i for i, name in enumerate(names) if name == item]
    if exact:
        return exact
    variable = [i for i, name in enumerate(names) if name.startswith(item + "[")]
    if variable:
        return variable
    if any(src is not None for src in sources):
        shapes = {}
        for col, src in zip(columns, sources, strict=True):
            shapes.setdefault(src, [col.shape[0], 0])[1] += 1
        listing = ", ".join(f"{src} ({n} x {w})" for src, (n, w) in shapes.items())
        raise ParameterError(f"{arg}: {path.name} has no variable or column named {item!r} (variables: {listing})")
    raise ParameterError(f"{arg}: no column named {item!r} in {path.name} (columns: {', '.join(names)})")
