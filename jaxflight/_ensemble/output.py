"""Ensemble results as xarray/netCDF: per-chunk files, a manifest, and the merged file.

Layout of a run directory (`results.nc` → `results.chunks/`):

- `manifest.json`: the job description (case text hash, seed, sample count, chunk size,
  dispersion, engine settings, versions) and the chunks finished so far;
- `chunk_000000.nc`, …: one netCDF file per finished chunk, written atomically
  (temporary name, then `os.replace`), so a file that exists is complete.

The merged file has dimension `sample` (plus `state` and `history` where present); it is
written chunk by chunk with netCDF4, so merging never holds more than one chunk in memory.
"""

import hashlib
import json
from collections.abc import Mapping, Sequence
from pathlib import Path

import netCDF4
import numpy as np
import xarray as xr

from .._files import commit, temporary_path
from .._results import RESULTS
from .dispersion import unit_of

#: Labels of the `state` dimension of `final_state` (the layout of `jaxflight.pack`).
STATE_LABELS = ("Re_xi", "Im_xi", "Re_mu", "Im_mu", "roll_angle", "pbar")
#: Chunk-only attributes (identity and checksum), not copied into the merged file.
CHUNK_ATTRS = ("chunk_index", "data_sha256")

#: Per-sample output variables: name -> (units, description).
OUTPUT_VARIABLES: dict[str, tuple[str, str]] = {
    "max_total_aoa": ("rad", "maximum total angle of attack alpha_T = |xi| over the flight"),
    "time_of_max_aoa": ("s", "time of the maximum total angle of attack"),
    "final_roll_rate": ("rad/s", "roll rate p at the end of the integration"),
    "final_alpha": ("rad", "Im(xi) at the end of the integration (non-rolling frame)"),
    "final_beta": ("rad", "Re(xi) at the end of the integration (non-rolling frame)"),
    "lock_in": ("1", "roll lock-in flag (engine definition; see engine docs)"),
    "result": ("1", "integration result code"),
    "stop_time": ("s", "time at which the integration ended (duration if successful)"),
    "error_ratio": ("1", "max over steps of the scaled local error estimate (<= 1: tolerance met)"),
    "step_level": ("1", "engine step halvings: step = base step / 2**step_level"),
    "refinements": ("1", "reruns with a shorter step after the error check"),
    "final_state": ("1", "model state at the end of the integration (components: `state`)"),
    "history_time": ("s", "time of the decimated history"),
    "history_alpha": ("rad", "Im(xi) history"),
    "history_beta": ("rad", "Re(xi) history"),
    "history_roll_rate": ("rad/s", "roll rate history"),
    # Trajectory ([launch]) studies: the model's per-sample summaries at the impact point.
    "range": ("m", "downrange distance x at ground impact"),
    "drift": ("m", "cross-range distance z at ground impact (positive right)"),
    "time_of_flight": ("s", "time of ground impact"),
    "max_height": ("m", "apex height above the muzzle"),
    "impact_speed": ("m/s", "ground-relative speed at impact"),
    "impact_angle": ("rad", "angle of fall below the horizontal at impact"),
    "max_total_aoa_deg": ("deg", "maximum total angle of attack over the saved points"),
    # The path's extremes (plausibility checks: tables and atmosphere left).
    "mach_min": ("1", "lowest Mach number over the saved points"),
    "mach_max": ("1", "highest Mach number over the saved points"),
    "altitude_min": ("m", "lowest altitude above sea level over the saved points"),
    "altitude_max": ("m", "highest altitude above sea level over the saved points"),
    "total_aoa_max": ("rad", "maximum total angle of attack over the saved points"),
}


def chunk_dataset(
    arrays: Mapping[str, np.ndarray],
    start: int,
    *,
    inputs: Sequence[str],
    attrs=None,
    state_labels: Sequence[str] | None = None,
) -> xr.Dataset:
    """An xarray Dataset of one chunk of per-sample results.

    **Arguments:**

    - `arrays`: `{name: array}` with leading sample axis (inputs under their case keys,
      outputs as in `OUTPUT_VARIABLES`).
    - `start`: global index of the chunk's first sample (the `sample` coordinate).
    - `inputs`: names of the sampled inputs in `arrays`.
    - `attrs`: global attributes.
    - `state_labels`: labels of the `state` dimension of `final_state` (default: the
      yaw–roll layout `STATE_LABELS` for 6 components, else `y0, y1, …`).
    """
    n = next(iter(arrays.values())).shape[0] if arrays else 0
    data_vars = {}
    for name, value in arrays.items():
        value = np.asarray(value)
        if value.ndim == 1:
            dims = ("sample",)
        elif name == "final_state":
            dims = ("sample", "state")
        else:
            dims = ("sample", "history")
        if name in inputs:
            var_attrs = {"units": unit_of(name), "long_name": f"sampled case key `{name}`"}
        else:
            units, desc = OUTPUT_VARIABLES.get(name, ("1", name))
            var_attrs = {"units": units, "long_name": desc}
        if name == "result":
            var_attrs["flag_values"] = np.arange(len(RESULTS.names), dtype=np.int32)
            var_attrs["flag_meanings"] = " ".join(RESULTS.names)
        data_vars[name] = (dims, value, var_attrs)
    coords = {
        "sample": (
            "sample",
            np.arange(start, start + n, dtype=np.int64),
            {"long_name": "global sample index", "units": "1"},
        )
    }
    if "final_state" in arrays:
        k = np.asarray(arrays["final_state"]).shape[1]
        labels = STATE_LABELS if k == len(STATE_LABELS) else tuple(f"y{i}" for i in range(k))
        if state_labels is not None:
            labels = tuple(state_labels)
        coords["state"] = (
            "state",
            np.array(labels, dtype=object),
            {
                "long_name": "component of the model state: xi (rad), mu (rad per caliber), "
                "roll angle (rad), nondimensional roll rate p d/V (1)"
            },
        )
    return xr.Dataset(data_vars, coords=coords, attrs=dict(attrs or {}))


def _atomic_path(path: Path) -> Path:
    return temporary_path(path)


def data_digest(nc: "netCDF4.Dataset") -> str:
    """SHA-256 over every variable's name, type, shape and raw bytes (order-independent)."""
    h = hashlib.sha256()
    for name in sorted(nc.variables):
        var = nc.variables[name]
        var.set_auto_maskandscale(False)
        values = np.asarray(var[:])
        h.update(f"{name}|{values.dtype.str}|{values.shape}|".encode())
        if values.dtype == object:
            h.update("\x00".join(map(str, values.ravel())).encode())
        else:
            h.update(np.ascontiguousarray(values).tobytes())
    return h.hexdigest()


def write_netcdf(ds: xr.Dataset, path: str | Path, *, digest: bool = False) -> str | None:
    """Write `ds` to `path` atomically (complete file or nothing).

    With `digest`, the file's `data_digest` is stored as its global attribute
    `data_sha256` (and returned), so that a reader can verify the data.
    """
    path = Path(path)
    tmp = _atomic_path(path)
    value = None
    try:
        ds.to_netcdf(tmp, engine="netcdf4")
        if digest:
            with netCDF4.Dataset(tmp, "a") as nc:
                value = data_digest(nc)
                nc.setncattr("data_sha256", value)
        commit(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return value


def write_json(obj, path: str | Path) -> None:
    """Write JSON atomically."""
    path = Path(path)
    tmp = _atomic_path(path)
    try:
        tmp.write_text(json.dumps(obj, indent=1, sort_keys=True, default=_json_default))
        commit(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def _json_default(x):
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, float):
        return repr(x)
    raise TypeError(f"not JSON serialisable: {x!r}")


def _attr_value(v):
    if isinstance(v, bool):
        return int(v)
    if isinstance(v, dict | list | tuple):
        return json.dumps(v, sort_keys=True)
    if v is None:
        return ""
    return v


def merge_chunks(
    chunk_files: Sequence[str | Path], out: str | Path, *, n_samples: int, attrs=None
) -> None:
    """Merge per-chunk netCDF files (in sample order) into one file, streaming.

    Variables are copied raw (encoded), one chunk at a time; the result is written to a
    temporary file and renamed onto `out`.
    """
    out = Path(out)
    tmp = _atomic_path(out)
    try:
        with netCDF4.Dataset(tmp, "w", format="NETCDF4") as dst:
            offset = 0
            for k, path in enumerate(chunk_files):
                with netCDF4.Dataset(path, "r") as src:
                    src.set_auto_maskandscale(False)
                    if k == 0:
                        for dim, d in src.dimensions.items():
                            dst.createDimension(dim, n_samples if dim == "sample" else len(d))
                        for name, var in src.variables.items():
                            fill = (
                                var.getncattr("_FillValue")
                                if "_FillValue" in var.ncattrs()
                                else None
                            )
                            v = dst.createVariable(
                                name, var.dtype, var.dimensions, fill_value=fill, zlib=False
                            )
                            v.set_auto_maskandscale(False)
                            v.setncatts(
                                {a: var.getncattr(a) for a in var.ncattrs() if a != "_FillValue"}
                            )
                        dst.setncatts(
                            {a: src.getncattr(a) for a in src.ncattrs() if a not in CHUNK_ATTRS}
                        )
                    m = len(src.dimensions["sample"])
                    for name, var in src.variables.items():
                        dv = dst.variables[name]
                        dv.set_auto_maskandscale(False)
                        if "sample" in var.dimensions:
                            dv[offset : offset + m] = var[:]
                        elif k == 0:
                            dv[:] = var[:]
                    offset += m
            if offset != n_samples:
                raise ValueError(f"merged {offset} samples, expected {n_samples}.")
            for key, value in (attrs or {}).items():
                dst.setncattr(key, _attr_value(value))
        commit(tmp, out)
    finally:
        if tmp.exists():
            tmp.unlink()


def encode_attrs(attrs: Mapping) -> dict:
    """Global attributes made netCDF-safe (dicts and lists as JSON, bools as 0/1)."""
    return {k: _attr_value(v) for k, v in attrs.items()}


__all__ = [
    "OUTPUT_VARIABLES",
    "STATE_LABELS",
    "chunk_dataset",
    "data_digest",
    "encode_attrs",
    "merge_chunks",
    "write_netcdf",
]
