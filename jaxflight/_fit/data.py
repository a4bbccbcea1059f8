"""Observation data of range or flight tests: format, validation, CSV and netCDF IO.

The format is documented in `docs/identification.md`. In short: per flight, rows of
`time` (s) — or `distance` (m) along the trajectory — and any of the observable channels
of the flight's model (`AbstractModel.observable_channels`), e.g. for the yaw–roll models

- `alpha` = Im ξ, `beta` = Re ξ (rad, non-rolling frame),
- `roll_angle` (rad, unwrapped), `roll_rate` (rad/s),

and for the point mass the radar channels `x`, `y`, `z` (m) and `speed` (m/s), with
optional per-row sigmas `sigma_<channel>` (same units). Each flight refers to a case
(vehicle, flight condition, known coefficients, model): one shared case, or one per
flight.
"""

import csv
import dataclasses
import difflib
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from .._case import Case, load_case, parse_case, to_toml
from .._files import atomic_output
from .._models import MODELS, AbstractYawRollModel
from .._models.base import Quantity


def _all_channels() -> dict[str, Quantity]:
    """The observable channels of every fittable model, in registration order."""
    out: dict[str, Quantity] = {}
    for model in MODELS.values():
        for name, q in model.observable_channels.items():
            if name in out and out[name].unit != q.unit:
                raise TypeError(
                    f"Channel {name!r} has unit {q.unit!r} in model {model.name!r} but "
                    f"{out[name].unit!r} in another; a channel name means one quantity."
                )
            out.setdefault(name, q)
    return out


#: The yaw–roll family's observable channels, in the order used in its fits.
CHANNELS: tuple[str, ...] = tuple(AbstractYawRollModel.observable_channels)
#: Every fittable model's channels (name → quantity): readers without a case accept these.
ALL_CHANNELS: dict[str, Quantity] = _all_channels()
#: Unit of every known channel.
CHANNEL_UNITS: dict[str, str] = {c: q.unit for c, q in ALL_CHANNELS.items()}
_TIME_COLUMNS = ("time", "distance")
_OTHER_COLUMNS = ("flight", "case")


def check_fittable(model) -> None:
    """`ValueError` naming the model when it declares no observable channels."""
    if not model.observable_channels:
        ok = [n for n, m in MODELS.items() if m.observable_channels]
        raise ValueError(
            f"Model {model.name!r} cannot be fitted: it declares no observable channels "
            f"(`observable_channels` of the model contract). Models that can: {', '.join(ok)}."
        )


def model_channels(case: Case | None) -> tuple[str, ...]:
    """The observable channels of the case's model (all known channels without a case).

    Raises `ValueError` naming the model when it cannot be fitted.
    """
    if case is None:
        return tuple(ALL_CHANNELS)
    model = case.model()
    check_fittable(model)
    return tuple(model.observable_channels)


def known_columns(channels: Sequence[str]) -> tuple[str, ...]:
    """The columns an observation file may have for these channels."""
    return (
        *_OTHER_COLUMNS,
        *_TIME_COLUMNS,
        *channels,
        *(f"sigma_{c}" for c in channels),
    )


#: Columns that other jaxflight writers add (`simulate --out`) and readers skip: derived
#: quantities, not observations.
IGNORED_COLUMNS: tuple[str, ...] = ("beta_rate", "alpha_rate", "total_aoa", "result", "stop_time")
#: Unit of the time-like columns.
_TIME_UNITS = {"time": "s", "distance": "m"}
#: Accepted unit spellings in a `name[unit]` header, with the factor to the SI unit.
_UNIT_FACTORS = {
    "rad": ("rad", 1.0),
    "deg": ("rad", math.pi / 180),
    "rad/s": ("rad/s", 1.0),
    "deg/s": ("rad/s", math.pi / 180),
    "s": ("s", 1.0),
    "m": ("m", 1.0),
    "km": ("m", 1000.0),
    "m/s": ("m/s", 1.0),
}


def column_unit(name: str) -> str:
    """SI unit of a known observation-file column (`time` → s, `sigma_alpha` → rad)."""
    if name in _TIME_UNITS:
        return _TIME_UNITS[name]
    base = name[len("sigma_") :] if name.startswith("sigma_") else name
    return CHANNEL_UNITS.get(base, "1")


def _split_header(src: str, h: str, known: Sequence[str]) -> tuple[str, float | None]:
    """`alpha[deg]` → (`alpha`, factor to rad); a bare `alpha` → (`alpha`, None)."""
    h = h.strip()
    if not h.endswith("]") or "[" not in h:
        return h, None
    name, unit = h[:-1].split("[", 1)
    name, unit = name.strip(), unit.strip()
    if name in _OTHER_COLUMNS or name in IGNORED_COLUMNS:
        return name, None
    want = column_unit(name) if name in known else None
    if want is None:
        return name, None
    got = _UNIT_FACTORS.get(unit)
    if got is None or got[0] != want:
        ok = [u for u, (si, _) in _UNIT_FACTORS.items() if si == want]
        raise ObservationError(
            f"{src}: column {h!r}: unit {unit!r} is not a unit of {name} ({want}); use "
            f"{' or '.join(f'{name}[{u}]' for u in ok)}."
        )
    return name, got[1]


class ObservationError(ValueError):
    """Observation data are malformed; the message names the file, flight, row or column."""


@dataclasses.dataclass(frozen=True, eq=False)
class FlightData:
    """Observations of one flight.

    **Fields:**

    - `name`: flight label (string).
    - `time`: observation times, s, strictly increasing, shape (n,). The fit's initial
      state of this flight refers to `time[0]`.
    - `values`: channel name → observed values, shape (n,): the observable channels of
      the flight's model (`AbstractModel.observable_channels`, in their units; any known
      model's channels when the flight has no case of its own, checked against the
      shared case's model by [`jaxflight.RangeData`][]).
      With `missing="mask"` at read time a NaN marks an unobserved value.
    - `sigma`: channel name → per-row standard deviations, shape (n,) (same units);
      channels without an entry get their sigma from the fit's `sigma=` argument or
      have it estimated from the residuals.
    - `case`: this flight's [`jaxflight.Case`][], or `None` to use the data set's
      shared case.
    - `truth`: for synthetic data, the generating coefficients and initial state
      (a dict); `None` otherwise.
    """

    name: str
    time: np.ndarray
    values: Mapping[str, np.ndarray]
    sigma: Mapping[str, np.ndarray] = dataclasses.field(default_factory=dict)
    case: Case | None = None
    truth: dict | None = None

    def __post_init__(self):
        where = f"flight {self.name!r}"
        time = np.asarray(self.time, dtype=float)
        if time.ndim != 1 or time.size < 2:
            raise ObservationError(f"{where}: needs at least 2 observation times, got {time.size}.")
        _check_times(where, time)
        allowed = model_channels(self.case)
        if not self.values:
            raise ObservationError(
                f"{where}: no observed channel; give at least one of {', '.join(allowed)}."
            )
        values, sigma = {}, {}
        for table, out in ((self.values, values), (self.sigma, sigma)):
            for ch, v in table.items():
                if ch not in allowed:
                    raise ObservationError(
                        _unknown(where, ch, allowed, "channel") + _model_note(self.case)
                    )
                arr = np.asarray(v, dtype=float)
                if arr.ndim == 0:
                    arr = np.full(time.shape, float(arr))
                if arr.shape != time.shape:
                    raise ObservationError(
                        f"{where}: channel {ch!r} has shape {arr.shape}, the times {time.shape}."
                    )
                out[ch] = arr
        for ch, s in sigma.items():
            if ch not in values:
                raise ObservationError(f"{where}: sigma given for {ch!r}, which is not observed.")
            bad = np.flatnonzero(~(np.isfinite(s) & (s > 0)))
            if bad.size:
                raise ObservationError(
                    f"{where}: sigma_{ch} must be finite and > 0; bad at rows {_rows(bad)}."
                )
        object.__setattr__(self, "time", time)
        object.__setattr__(self, "values", values)
        object.__setattr__(self, "sigma", sigma)

    @property
    def channels(self) -> tuple[str, ...]:
        """The observed channels, in the order of the model's `observable_channels`."""
        return tuple(c for c in ALL_CHANNELS if c in self.values)

    @property
    def num_observations(self) -> int:
        """Number of finite observed values over all channels."""
        return int(sum(np.sum(np.isfinite(v)) for v in self.values.values()))


@dataclasses.dataclass(frozen=True, eq=False)
class RangeData:
    """Observations of one or many flights: the input of [`jaxflight.fit`][].

    **Fields:**

    - `flights`: tuple of [`jaxflight.FlightData`][].
    - `case`: the shared case (known coefficients, starting guesses of the free ones),
      used by flights whose own `case` is `None`.
    - `source`: where the data came from (for messages).
    """

    flights: tuple[FlightData, ...]
    case: Case | None = None
    source: str = "<memory>"

    def __post_init__(self):
        flights = tuple(self.flights)
        if not flights:
            raise ObservationError(f"{self.source}: no flights.")
        names = [f.name for f in flights]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ObservationError(f"{self.source}: duplicate flight names {dup}.")
        for f in flights:
            if f.case is None and self.case is not None:
                allowed = model_channels(self.case)
                for ch in f.values:
                    if ch not in allowed:
                        raise ObservationError(
                            _unknown(f"{self.source}: flight {f.name!r}", ch, allowed, "channel")
                            + _model_note(self.case)
                        )
        object.__setattr__(self, "flights", flights)

    def __len__(self) -> int:
        return len(self.flights)

    @property
    def names(self) -> tuple[str, ...]:
        """Flight names."""
        return tuple(f.name for f in self.flights)

    @property
    def channels(self) -> tuple[str, ...]:
        """Channels observed in any flight, in the models' `observable_channels` order."""
        got = {c for f in self.flights for c in f.channels}
        return tuple(c for c in ALL_CHANNELS if c in got)

    def case_of(self, flight: FlightData) -> Case:
        """The case that applies to `flight`."""
        case = flight.case if flight.case is not None else self.case
        if case is None:
            raise ObservationError(
                f"{self.source}: flight {flight.name!r} has no case. Give a shared case "
                "(`case=` / `--case CASE.toml`) or a per-flight `case` column."
            )
        return case

    def with_case(self, case: Case | None) -> "RangeData":
        """A copy whose shared case is `case` (per-flight cases are kept)."""
        return dataclasses.replace(self, case=case)


# --------------------------------------------------------------------------- checks
def _rows(idx, offset=0, limit=12) -> str:
    idx = [int(i) + offset for i in idx]
    s = ", ".join(map(str, idx[:limit]))
    return s + (f", ... ({len(idx)} in all)" if len(idx) > limit else "")


def _model_note(case: Case | None) -> str:
    if case is None:
        return ""
    return f" (the observable channels of model {case.run.model!r})"


def _unknown(where, name, allowed, what):
    close = difflib.get_close_matches(name, allowed, n=1)
    hint = f" Did you mean {close[0]!r}?" if close else ""
    return f"{where}: unknown {what} {name!r}.{hint} Known: {', '.join(allowed)}."


def _check_times(where, time, rows=None):
    bad = np.flatnonzero(~np.isfinite(time))
    if bad.size:
        lab = bad if rows is None else rows[bad]
        raise ObservationError(f"{where}: time/distance is NaN or missing at rows {_rows(lab)}.")
    bad = np.flatnonzero(np.diff(time) <= 0)
    if bad.size:
        lab = bad + 1 if rows is None else rows[bad + 1]
        raise ObservationError(
            f"{where}: times must be strictly increasing; not at rows {_rows(lab)} "
            f"(e.g. {float(time[bad[0]]):g} then {float(time[bad[0] + 1]):g}). Sort the rows or fix the "
            "flight labels."
        )


def _apply_missing(where, values, rows, missing):
    """Report NaN observations (default) or keep them as masked values."""
    if missing not in ("error", "mask"):
        raise ValueError(f"`missing` must be 'error' or 'mask', got {missing!r}.")
    for ch, v in values.items():
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size and missing == "error":
            raise ObservationError(
                f"{where}: channel {ch!r} is NaN or empty at rows {_rows(rows[bad])}. NaN rows "
                "are never dropped silently: remove them, or read with missing='mask' "
                "(`--missing mask`) to treat them as unobserved."
            )
    if not any(np.any(np.isfinite(v)) for v in values.values()):
        raise ObservationError(f"{where}: no finite observation at all.")


def _distance_to_time(case: Case, distance):
    """Time (s) from distance along the trajectory (m), with the case's speed history."""
    if not hasattr(case.config, "nondimensional"):
        raise ObservationError(
            f"A 'distance' column needs a yaw–roll case (its speed history converts distance "
            f"to time); model {case.run.model!r} observations need a 'time' column (s)."
        )
    params = case.config.nondimensional()
    return np.asarray(params.time_of(np.asarray(distance) / float(params.diameter)))


def plausibility_warnings(data: RangeData) -> list[str]:
    """Unit and layout problems that data of the right units cannot show.

    Raises `ObservationError` when `alpha`/`beta` exceed π/2 rad (impossible for the
    yaw models: the file is in degrees); returns warnings for roll angles that jump by more
    than π rad between stations (degrees, or angles wrapped to ±180°/±π).
    """
    out = []
    for f in data.flights:
        for c in ("alpha", "beta"):
            v = f.values.get(c)
            if v is not None and np.nanmax(np.abs(v)) > math.pi / 2:
                raise ObservationError(
                    f"{data.source}: flight {f.name!r}: {c} reaches {np.nanmax(np.abs(v)):.4g} "
                    f"rad (> 90°): the values look like degrees. Write the header as "
                    f'`{c}[deg]` (CSV) or set units = "deg" (netCDF), or convert to rad.'
                )
        phi = f.values.get("roll_angle")
        if phi is not None and phi.size > 1:
            jumps = np.abs(np.diff(phi[np.isfinite(phi)]))
            if jumps.size and jumps.max() > math.pi:
                out.append(
                    f"flight {f.name!r}: roll_angle jumps by up to {jumps.max():.4g} rad between "
                    "stations: is it in degrees (write `roll_angle[deg]`) or wrapped to ±π "
                    "(unwrap it)? The fit expects an unwrapped angle in rad."
                )
    return out


# ----------------------------------------------------------------------------- CSV
def _parse_float(text, where, row, col):
    text = text.strip()
    if text == "" or text.lower() in ("nan", "na"):
        return math.nan
    try:
        return float(text)
    except ValueError:
        raise ObservationError(
            f"{where}: row {row}, column {col!r}: not a number: {text!r}."
        ) from None


def read_csv(
    path: str | Path,
    case: Case | None = None,
    *,
    missing: str = "error",
) -> RangeData:
    """Read observations from a CSV file.

    **Arguments:**

    - `path`: CSV file. Lines starting with `#` are comments. The header names the
      columns (any order): `flight` (optional; absent = one flight), `time` (s) or
      `distance` (m), any of the observable channels of the case's model (yaw–roll:
      `alpha`, `beta`, `roll_angle` (rad), `roll_rate` (rad/s); point mass: `x`, `y`, `z`
      (m), `speed` (m/s)), optional `sigma_<channel>` (per-row sigmas, same units) and
      optional `case` (path of a per-flight case file, relative to the CSV; constant
      within a flight).
    - `case`: the shared [`jaxflight.Case`][] (needed for flights without a `case` column
      and to convert `distance` to time); its model's channels are the accepted columns
      (without it, any fittable model's).
    - `missing`: `"error"` (default) reports NaN/empty observations with their rows;
      `"mask"` keeps them as unobserved values. Rows are never dropped silently.

    Row numbers in messages count the header as row 1, like a spreadsheet.

    **Returns:** [`jaxflight.RangeData`][].
    """
    path = Path(path)
    src = str(path)
    if not path.is_file():
        raise ObservationError(f"Observation file {src!r} does not exist.")
    lines = [(i + 1, ln) for i, ln in enumerate(_read_text(path).splitlines())]
    lines = [(i, ln) for i, ln in lines if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise ObservationError(f"{src}: empty file (no header).")
    reader = csv.reader([ln for _, ln in lines])
    rows = list(reader)
    channels = model_channels(case)
    known = known_columns(channels)
    split = [_split_header(src, h, known) for h in rows[0]]
    header = [h for h, _ in split]
    factors = {h: f for h, f in split if f is not None}
    header_line = lines[0][0]
    for h in header:
        if h not in known and h not in IGNORED_COLUMNS:
            raise ObservationError(_unknown(src, h, known, "column") + _model_note(case))
    dup = sorted({h for h in header if header.count(h) > 1})
    if dup:
        raise ObservationError(f"{src}: duplicate columns {dup}.")
    tcols = [c for c in _TIME_COLUMNS if c in header]
    if len(tcols) != 1:
        raise ObservationError(
            f"{src}: need exactly one of the columns 'time' (s) or 'distance' (m); got "
            f"{tcols or 'neither'} in header {header}."
        )
    chans = [c for c in channels if c in header]
    if not chans:
        raise ObservationError(
            f"{src}: no observation column; give at least one of {', '.join(channels)} "
            f"(header: {header})."
        )
    for sc in (f"sigma_{c}" for c in channels):
        if sc in header and sc[len("sigma_") :] not in header:
            raise ObservationError(f"{src}: column {sc!r} without the channel it belongs to.")
    col = {h: i for i, h in enumerate(header)}
    body = rows[1:]
    line_no = np.array([ln for ln, _ in lines[1:]])
    if not body:
        raise ObservationError(f"{src}: header only, no data rows.")
    for r, ln in zip(body, line_no):
        if len(r) != len(header):
            raise ObservationError(
                f"{src}: row {ln} has {len(r)} fields, the header {len(header)} (line "
                f"{header_line})."
            )
    labels = [r[col["flight"]].strip() for r in body] if "flight" in col else ["1"] * len(body)
    order = list(dict.fromkeys(labels))
    flights = []
    for name in order:
        idx = np.array([i for i, lab in enumerate(labels) if lab == name])
        where = f"{src}: flight {name!r}"
        rows_f = line_no[idx]

        def column(c, idx=idx, where=where):
            return factors.get(c, 1.0) * np.array(
                [_parse_float(body[i][col[c]], where, line_no[i], c) for i in idx], dtype=float
            )

        fcase = None
        if "case" in col:
            paths = {body[i][col["case"]].strip() for i in idx}
            if len(paths) != 1:
                raise ObservationError(
                    f"{where}: the 'case' column differs within the flight: {sorted(paths)}."
                )
            (p,) = paths
            if p:
                fcase = load_case((path.parent / p) if not Path(p).is_absolute() else Path(p))
        t = column(tcols[0])
        if tcols[0] == "distance":
            _check_times(where, t, rows_f)
            use = fcase if fcase is not None else case
            if use is None:
                raise ObservationError(
                    f"{where}: a 'distance' column needs the case (speed, drag) to convert to time."
                )
            t = _distance_to_time(use, t)
        _check_times(where, t, rows_f)
        values = {c: column(c) for c in chans}
        _apply_missing(where, values, rows_f, missing)
        sigma = {}
        for c in chans:
            sc = f"sigma_{c}"
            if sc in col:
                s = column(sc)
                obs = np.isfinite(values[c])
                bad = np.flatnonzero(obs & ~(np.isfinite(s) & (s > 0)))
                if bad.size:
                    raise ObservationError(
                        f"{where}: {sc} must be finite and > 0 where {c!r} is observed; bad at "
                        f"rows {_rows(rows_f[bad])}."
                    )
                sigma[c] = np.where(obs, s, 1.0)
        flights.append(FlightData(name=name, time=t, values=values, sigma=sigma, case=fcase))
    return RangeData(flights=tuple(flights), case=case, source=src)


def write_csv(data: RangeData, path: str | Path) -> None:
    """Write observations as CSV (`flight, time[s], <channel>[unit], sigma_<channel>[unit]`).

    Per-flight cases are not written (give the case on reading); NaN (masked) values
    are written as empty cells.
    """
    chans = data.channels
    sig = [c for c in chans if any(c in f.sigma for f in data.flights)]
    names = ["time", *chans, *(f"sigma_{c}" for c in sig)]
    header = ["flight", *(f"{n}[{column_unit(n)}]" for n in names)]

    def fmt(x):
        return "" if not np.isfinite(x) else repr(float(x))

    with atomic_output(path) as tmp, open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for f in data.flights:
            for i, t in enumerate(f.time):
                row = [f.name, repr(float(t))]
                row += [fmt(f.values[c][i]) if c in f.values else "" for c in chans]
                row += [fmt(f.sigma[c][i]) if c in f.sigma else "" for c in sig]
                w.writerow(row)


# -------------------------------------------------------------------------- netCDF
def write_netcdf(data: RangeData, path: str | Path) -> None:
    """Write observations as netCDF (dimensions `flight`, `station`).

    Variables `time` (s), the channels and `sigma_<channel>` have shape
    (flight, station), padded with NaN after each flight's last station (a NaN `time`
    marks padding). The shared case's TOML text is the global attribute `case`; per-flight
    cases, if any, are the string variable `case` (flight,) (empty = shared).
    """
    import xarray as xr

    n = max(f.time.size for f in data.flights)
    nf = len(data.flights)

    def pad(get):
        out = np.full((nf, n), np.nan)
        for i, f in enumerate(data.flights):
            v = get(f)
            if v is not None:
                out[i, : v.size] = v
        return out

    variables = {
        "time": (
            ("flight", "station"),
            pad(lambda f: f.time),
            {"units": "s", "long_name": "observation time (NaN: padding after the last station)"},
        )
    }
    for c in data.channels:
        variables[c] = (
            ("flight", "station"),
            pad(lambda f, c=c: f.values.get(c)),
            {"units": CHANNEL_UNITS[c], "long_name": f"observed {ALL_CHANNELS[c].doc}"},
        )
        if any(c in f.sigma for f in data.flights):
            variables[f"sigma_{c}"] = (
                ("flight", "station"),
                pad(lambda f, c=c: f.sigma.get(c)),
                {"units": CHANNEL_UNITS[c], "long_name": f"standard deviation of {c}"},
            )
    if any(f.case is not None for f in data.flights):
        texts = [_case_text(f.case) if f.case is not None else "" for f in data.flights]
        variables["case"] = (("flight",), np.array(texts, dtype=object))
    attrs = {
        "Conventions": "CF-1.10",
        "title": "jaxflight range observations",
        "format": "jaxflight range observations v1",
        **_versions(),
    }
    if data.case is not None:
        attrs["case"] = _case_text(data.case)
    coords = {"flight": ("flight", np.array(data.names, dtype=object), {"long_name": "flight"})}
    ds = xr.Dataset(variables, coords=coords, attrs=attrs)
    with atomic_output(path) as tmp:
        try:
            ds.to_netcdf(tmp, engine="netcdf4")
        except RuntimeError as e:  # netCDF/HDF library errors
            raise OSError(f"{path}: netCDF write failed: {e}") from e


def _versions() -> dict:
    import platform

    from .._version import __version__

    return {"jaxflight_version": __version__, "python_version": platform.python_version()}


def _read_text(path: Path) -> str:
    try:
        return path.read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raw = path.read_bytes()
        line = raw[: e.start].count(b"\n") + 1
        raise ObservationError(
            f"{path}:{line}: byte 0x{raw[e.start]:02x} is not UTF-8 text; save the file as "
            "UTF-8 (or ASCII) CSV."
        ) from None


def _case_text(case: Case) -> str:
    return to_toml(case.data)


def read_netcdf(path: str | Path, case: Case | None = None, *, missing: str = "error") -> RangeData:
    """Read observations written by [`write_netcdf`][] (or laid out the same way).

    The shared case is `case` if given, else the file's global attribute `case`.
    `missing` as in `read_csv`; padding (NaN `time` after a flight's last station)
    is layout, not missing data.
    """
    import xarray as xr

    path = Path(path)
    src = str(path)
    if not path.is_file():
        raise ObservationError(f"Observation file {src!r} does not exist.")
    try:
        with xr.open_dataset(path, engine="netcdf4") as ds:
            ds = ds.load()
    except (OSError, ValueError, RuntimeError) as e:
        raise ObservationError(
            f"{src}: not a readable netCDF file ({type(e).__name__}: {e}); give a file written "
            "by `jaxflight synth`/`simulate` or a CSV file."
        ) from None
    ds = ds.drop_vars([v for v in IGNORED_COLUMNS if v in ds.variables])
    if case is None and "case" in ds.attrs:
        case = parse_case(str(ds.attrs["case"]), source=f"{src}:case")
    channels = model_channels(case)
    known = known_columns(channels)
    for v in ds.data_vars:
        if v not in known:
            raise ObservationError(_unknown(src, str(v), known, "variable") + _model_note(case))
    for v in list(ds.variables):
        unit = ds[v].attrs.get("units")
        if str(v) in known and str(v) not in _OTHER_COLUMNS and unit is not None:
            got = _UNIT_FACTORS.get(str(unit).strip())
            want = column_unit(str(v))
            if got is None or got[0] != want:
                raise ObservationError(
                    f"{src}: variable {v!r} has units {unit!r}; expected {want}"
                    + (" (or deg)" if want.startswith("rad") else "")
                    + "."
                )
            if got[1] != 1.0:
                ds[v] = ds[v] * got[1]
    if "time" not in ds:
        raise ObservationError(f"{src}: no 'time' variable (s).")
    chans = [c for c in channels if c in ds]
    if not chans:
        raise ObservationError(
            f"{src}: no observation variable; give one of {', '.join(channels)}."
        )
    time = np.atleast_2d(np.asarray(ds["time"].values, dtype=float))
    names = (
        [str(x) for x in ds["flight"].values]
        if "flight" in ds.coords
        else [str(i + 1) for i in range(time.shape[0])]
    )
    flights = []
    for i, name in enumerate(names):
        where = f"{src}: flight {name!r}"
        t = time[i]
        n = t.size
        while n > 0 and not np.isfinite(t[n - 1]):
            n -= 1
        rows = np.arange(n)
        t = t[:n]
        _check_times(where + " (rows count stations from 0)", t, rows)
        values = {c: np.atleast_2d(np.asarray(ds[c].values, dtype=float))[i, :n] for c in chans}
        _apply_missing(where + " (rows count stations from 0)", values, rows, missing)
        sigma = {}
        for c in chans:
            if f"sigma_{c}" in ds:
                s = np.atleast_2d(np.asarray(ds[f"sigma_{c}"].values, dtype=float))[i, :n]
                sigma[c] = np.where(np.isfinite(values[c]), s, 1.0)
        fcase = None
        if "case" in ds.data_vars:
            text = str(ds["case"].values[i])
            if text:
                fcase = parse_case(text, source=f"{where}:case")
        flights.append(FlightData(name=name, time=t, values=values, sigma=sigma, case=fcase))
    return RangeData(flights=tuple(flights), case=case, source=src)


def read_observations(
    path: str | Path, case: Case | None = None, *, missing: str = "error"
) -> RangeData:
    """Read observations from CSV (`.csv`) or netCDF (`.nc`, `.nc4`, `.cdf`) by extension.

    See `read_csv` and `read_netcdf` for the layouts.
    """
    suffix = Path(path).suffix.lower()
    if suffix == ".csv":
        return read_csv(path, case, missing=missing)
    if suffix in (".nc", ".nc4", ".cdf", ".netcdf"):
        return read_netcdf(path, case, missing=missing)
    raise ObservationError(f"Cannot tell the format of {str(path)!r}: use a .csv or .nc file name.")


def write_observations(data: RangeData, path: str | Path) -> None:
    """Write observations as CSV or netCDF, chosen by the file extension."""
    suffix = Path(path).suffix.lower()
    if suffix == ".csv":
        return write_csv(data, path)
    if suffix in (".nc", ".nc4", ".cdf", ".netcdf"):
        return write_netcdf(data, path)
    raise ObservationError(f"Cannot tell the format of {str(path)!r}: use .csv or .nc.")


def from_arrays(
    time: Sequence[np.ndarray],
    values: Sequence[Mapping[str, np.ndarray]],
    *,
    case: Case | None = None,
    names: Sequence[str] | None = None,
    sigma: Sequence[Mapping[str, np.ndarray]] | None = None,
) -> RangeData:
    """Build [`jaxflight.RangeData`][] from per-flight arrays (times in s, channels in their
    units: rad, rad/s for the yaw–roll channels, m, m/s for the point mass's)."""
    nf = len(time)
    names = [str(i + 1) for i in range(nf)] if names is None else [str(n) for n in names]
    sigma = [{}] * nf if sigma is None else sigma
    if not (len(values) == len(names) == len(sigma) == nf):
        raise ValueError("`time`, `values`, `names` and `sigma` need one entry per flight.")
    return RangeData(
        flights=tuple(
            FlightData(name=n, time=np.asarray(t), values=v, sigma=s)
            for n, t, v, s in zip(names, time, values, sigma)
        ),
        case=case,
    )
