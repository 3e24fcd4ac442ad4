"""Column maps: read another logger's names and units into the telemetry contract.

A column map (YAML, schema in docs/telemetry.md) gives, per contract column, the
logger's source column and how to convert it to SI::

    value_SI = raw * unit_factor * scale + offset

``unit`` names the logger's unit (its factor to SI), ``scale`` is an extra signed
factor (e.g. ``scale: -9.80665`` turns a vertical load factor in g into body-z
specific force), ``offset`` is added last, in SI units. Contract columns the map
does not name are read from the column of the same name, already in SI units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from estimation.constants import GRAVITY
from pipeline.errors import RacepathError
from pipeline.io.strict_yaml import brief, finite_number

#: quantity -> unit -> factor to the SI unit of the contract (first entry)
UNIT_FACTORS: dict[str, dict[str, float]] = {
    "time": {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9},
    "specific force": {"m/s^2": 1.0, "g": GRAVITY},
    "angular rate": {"rad/s": 1.0, "deg/s": math.pi / 180.0},
    "angle": {"rad": 1.0, "deg": math.pi / 180.0},
    "length": {"m": 1.0, "ft": 0.3048},
    "speed": {"m/s": 1.0, "kt": 1852.0 / 3600.0, "km/h": 1.0 / 3.6, "mph": 0.44704},
    "geodetic angle": {"deg": 1.0, "degE7": 1e-7, "rad": 180.0 / math.pi},
    "count": {"1": 1.0},
}
QUANTITY: dict[str, str] = {
    "time": "time",
    **dict.fromkeys(("ax", "ay", "az"), "specific force"),
    **dict.fromkeys(("p", "q", "r"), "angular rate"),
    **dict.fromkeys(("roll", "pitch", "yaw"), "angle"),
    **dict.fromkeys(("baro_alt", "gps_alt"), "length"),
    "tas": "speed",
    **dict.fromkeys(("gps_lat", "gps_lon"), "geodetic angle"),
    **dict.fromkeys(("gps_sats", "gps_hdop"), "count"),
}
TOP_KEYS = {"description", "columns", "csv"}
SPEC_KEYS = {"column", "unit", "scale", "offset"}
CSV_KEYS = {"delimiter": str, "decimal": str, "skip_rows": int, "comment": str}


def describe_rows(index: np.ndarray, limit: int = 5) -> str:
    """Human row numbers (1-based data rows, header excluded) of the offending rows."""
    shown = ", ".join(str(int(i) + 1) for i in index[:limit])
    more = f" and {len(index) - limit} more" if len(index) > limit else ""
    return f"row{'s' if len(index) > 1 else ''} {shown}{more}"


def numeric_column(raw: pd.Series, src: str, label: str) -> np.ndarray:
    """Column as float64; a cell that is not a number (or is +-inf) raises naming the column and rows."""
    if pd.api.types.is_datetime64_any_dtype(raw.dtype):
        raise RacepathError(
            f"{src}: column {label}: date-time values; the contract needs float seconds on the logger's clock"
        )
    if pd.api.types.is_timedelta64_dtype(raw.dtype):
        return raw.dt.total_seconds().to_numpy(dtype=float, na_value=np.nan)
    if pd.api.types.is_bool_dtype(raw.dtype):
        raise RacepathError(f"{src}: column {label}: boolean values, expected numbers")
    if pd.api.types.is_numeric_dtype(raw.dtype):
        values = raw.to_numpy(dtype=float, na_value=np.nan)
    else:
        values = pd.to_numeric(raw, errors="coerce").to_numpy(dtype=float, na_value=np.nan)
        text = raw.astype("string").str.strip()
        bad = np.flatnonzero(np.isnan(values) & raw.notna().to_numpy() & (text.fillna("") != "").to_numpy())
        bad = bad[~text.iloc[bad].str.lower().isin(["nan", "na", "n/a", "null", "none"]).to_numpy()]
        if len(bad):
            raise RacepathError(
                f"{src}: column {label}: non-numeric value {str(raw.iloc[bad[0]])!r} at {describe_rows(bad)}"
            )
    inf = np.flatnonzero(np.isinf(values))
    if len(inf):
        raise RacepathError(f"{src}: column {label}: value {values[inf[0]]} is not finite at {describe_rows(inf)}")
    return values


@dataclass(frozen=True)
class ColumnSpec:
    target: str
    column: str  # the logger's column name
    factor: float  # unit factor * scale
    offset: float  # SI, added after the factor

    def convert(self, raw: np.ndarray) -> np.ndarray:
        return raw * self.factor + self.offset


@dataclass(frozen=True)
class ColumnMap:
    specs: dict[str, ColumnSpec]
    csv_options: dict = field(default_factory=dict)  # keyword arguments for pandas.read_csv
    source: str = "<column map>"


def _fail(src: str, where: str, msg: str) -> RacepathError:
    return RacepathError(f"{src}: {where}: {msg}")


def _number(src: str, where: str, key: str, value) -> float:
    number = finite_number(value)
    if number is None:
        raise _fail(src, where, f"key '{key}' must be a finite number, got {brief(value)}")
    return number


def _spec(src: str, target: str, spec) -> ColumnSpec:
    where = f"columns.{target}"
    if isinstance(spec, str):
        spec = {"column": spec}
    if not isinstance(spec, dict):
        raise _fail(src, where, f"expected a source column name or a mapping, got {type(spec).__name__}")
    for key in spec:
        if key not in SPEC_KEYS:
            raise _fail(src, where, f"unknown key '{key}' (allowed: {', '.join(sorted(SPEC_KEYS))})")
    column = spec.get("column", target)
    if not isinstance(column, (str, int)) or isinstance(column, bool):
        raise _fail(src, where, f"key 'column' must be a column name, got {brief(column)}")
    quantity = QUANTITY[target]
    units = UNIT_FACTORS[quantity]
    unit = spec.get("unit", next(iter(units)))
    if not isinstance(unit, str) or unit not in units:
        allowed = ", ".join(units)
        raise _fail(src, where, f"unknown unit {brief(unit)} for {quantity} column '{target}' (allowed: {allowed})")
    scale = _number(src, where, "scale", spec.get("scale", 1.0))
    if scale == 0.0:
        raise _fail(src, where, "key 'scale' must not be 0")
    offset = _number(src, where, "offset", spec.get("offset", 0.0))
    return ColumnSpec(target, str(column), units[unit] * scale, offset)


def _check_csv_option(src: str, key: str, value) -> None:
    """The values pandas accepts, checked here so that the message names the map and the key."""
    if key == "skip_rows" and value < 0:
        raise _fail(src, "csv", f"key 'skip_rows' must be a count of lines (>= 0), got {value}")
    if key in ("decimal", "comment") and len(value) != 1:
        raise _fail(src, "csv", f"key '{key}' must be one character, got {brief(value)}")
    if key == "delimiter" and (len(value) != 1 or value in "\r\n\"" or value.isalnum()):
        raise _fail(src, "csv", f"key 'delimiter' must be one character that is not a letter, digit, quote or "
                    f"line break, got {brief(value)}")


def parse_column_map(data, src: str = "<column map>") -> ColumnMap:
    """Validate a parsed column-map mapping; an unknown target, key or unit raises naming it."""
    if not isinstance(data, dict):
        raise RacepathError(f"{src}: a column map must be a mapping with key 'columns', got {type(data).__name__}")
    for key in data:
        if key not in TOP_KEYS:
            raise _fail(src, "top level", f"unknown key '{key}' (allowed: {', '.join(sorted(TOP_KEYS))})")
    columns = data.get("columns", {} if "csv" in data else None)  # a map of csv options alone: contract names
    if not isinstance(columns, dict) or not (columns or "csv" in data):
        raise _fail(src, "top level", "key 'columns' must be a non-empty mapping of contract column -> source "
                                      "(or give only 'csv' for a file with the contract's names)")
    specs = {}
    for target, spec in columns.items():
        if target not in QUANTITY:
            raise _fail(src, "columns", f"unknown target column '{target}' (contract columns: {', '.join(QUANTITY)})")
        specs[target] = _spec(src, target, spec)
    csv = data.get("csv", {}) or {}
    if not isinstance(csv, dict):
        raise _fail(src, "csv", f"expected a mapping, got {type(csv).__name__}")
    options = {}
    for key, value in csv.items():
        if key not in CSV_KEYS:
            raise _fail(src, "csv", f"unknown key '{key}' (allowed: {', '.join(CSV_KEYS)})")
        if not isinstance(value, CSV_KEYS[key]) or isinstance(value, bool):
            raise _fail(src, "csv", f"key '{key}' must be a {CSV_KEYS[key].__name__}, got {brief(value)}")
        _check_csv_option(src, key, value)
        options[{"delimiter": "sep", "skip_rows": "skiprows"}.get(key, key)] = value
    if options.get("sep", ",") == options.get("decimal", "."):
        raise _fail(src, "csv", f"'delimiter' and 'decimal' must differ, both are {options.get('sep', ',')!r}")
    return ColumnMap(specs, options, src)


def apply_column_map(raw: pd.DataFrame, column_map: ColumnMap, src: str) -> pd.DataFrame:
    """The logger's table -> a table in the contract's names and SI units (unmapped columns pass by name).

    A logger's column feeds one contract column: read as two (``ax: ay`` while ``ay`` passes by name,
    or two targets naming one source) is a mistake of the map, refused naming both."""
    readers: dict[str, str] = {}
    for target in QUANTITY:
        spec = column_map.specs.get(target)
        source = spec.column if spec is not None else (target if target in raw.columns else None)
        if source is None:
            continue
        if source in readers:
            first = readers[source]
            raise RacepathError(
                f"{column_map.source}: column '{source}' of {src} would be read as both '{first}' and '{target}'"
                f" (a column unmapped in the map is read by its own name): map each contract column to its own column")
        readers[source] = target
    out = {}
    for target in QUANTITY:
        spec = column_map.specs.get(target)
        if spec is None:
            if target in raw.columns:
                out[target] = raw[target]
            continue
        if spec.column not in raw.columns:
            raise RacepathError(
                f"{src}: column '{spec.column}' (mapped to '{target}' by {column_map.source}) not found "
                f"(has: {', '.join(map(str, raw.columns[:20]))})"
            )
        label = f"'{spec.column}' (mapped to '{target}')"
        out[target] = spec.convert(numeric_column(raw[spec.column], src, label))
    return pd.DataFrame(out, index=raw.index)
