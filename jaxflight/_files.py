"""Output files: checks before computing, atomic writes, one symlink and one file-mode policy.

Policy for every writer (`simulate --out/--plot`, `synth --out`, `fit --report`, `mc --out`):

- The destination is checked before any computing: known suffix, not a directory, parent
  directory exists and is writable.
- Data are written to a temporary file in the destination's directory and renamed onto the
  destination (`os.replace`), so a destination is either complete or untouched, also when
  the disk fills up.
- A destination that is a symbolic link is replaced by the new file: the link's target is
  never written through.
- New files get the ordinary mode of the process (`0o666` minus the umask, as `open()`
  gives), not the `0o600` of temporary files.
"""

import contextlib
import os
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path


class OutputPathError(ValueError):
    """An output path cannot be written; the message names the path, option and fix."""


def user_cache_root() -> Path:
    """`$XDG_CACHE_HOME/jaxflight`, else `~/.cache/jaxflight`: where the CLI's compilation
    cache, kept programs and the compiled kernels live (each in its own subdirectory)."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base).expanduser() / "jaxflight"


def check_output_path(
    path: str | os.PathLike, *, suffixes: Sequence[str] | None = None, what: str = "output"
) -> Path:
    """Check that `path` can be written as a new or replaced file, before computing.

    **Arguments:**

    - `path`: destination file.
    - `suffixes`: allowed suffixes (lower case, with the dot), or None for any.
    - `what`: the option or argument named in messages (e.g. `"--out"`).

    Raises `OutputPathError` (a `ValueError`) naming `what`, the path and the fix.
    """
    p = Path(path)
    if p.is_dir() and not p.is_symlink():
        raise OutputPathError(f"{what} {str(p)!r} is a directory; give a file name inside it.")
    if suffixes is not None and p.suffix.lower() not in suffixes:
        raise OutputPathError(
            f"{what} {str(p)!r}: unknown file type {p.suffix or '(no suffix)'!r}; "
            f"use a name ending in {' or '.join(suffixes)}."
        )
    check_directory(p.parent, what=what, target=p)
    return p


def check_directory(d: Path, *, what: str, target: Path | None = None) -> None:
    """`d` exists, is a directory and is writable (where files are created)."""
    d = Path(d) if str(d) else Path(".")
    shown = str(target if target is not None else d)
    if not d.exists():
        # Walk up to the first existing ancestor to say what is wrong there.
        anc = d
        while not anc.exists() and anc != anc.parent:
            anc = anc.parent
        if anc.exists() and not anc.is_dir():
            raise OutputPathError(
                f"{what} {shown!r}: {str(anc)!r} is a file, not a directory; choose another path."
            )
        raise OutputPathError(
            f"{what} {shown!r}: directory {str(d)!r} does not exist; create it first "
            f"(mkdir -p {d})."
        )
    if not d.is_dir():
        raise OutputPathError(
            f"{what} {shown!r}: {str(d)!r} is a file, not a directory; choose another path."
        )
    if not os.access(d, os.W_OK | os.X_OK):
        raise OutputPathError(
            f"{what} {shown!r}: directory {str(d)!r} is not writable; choose a writable "
            "location or fix its permissions."
        )


def default_mode() -> int:
    """`0o666` minus the process umask: the mode `open()` gives a new file."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def temporary_path(path: str | os.PathLike) -> Path:
    """A new empty temporary file next to `path` (same file system, so renames are atomic)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent or ".")
    os.close(fd)
    return Path(tmp)


def commit(tmp: Path, path: str | os.PathLike) -> None:
    """Give `tmp` the default mode and rename it onto `path` (replacing a symlink itself)."""
    os.chmod(tmp, default_mode())
    os.replace(tmp, path)


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike) -> Iterator[Path]:
    """`with atomic_output(p) as tmp: write(tmp)`: `p` is replaced only if the block succeeds.

    The temporary file is removed on any error (a full disk leaves nothing behind).
    """
    tmp = temporary_path(path)
    try:
        yield tmp
        commit(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


__all__ = [
    "OutputPathError",
    "atomic_output",
    "check_directory",
    "check_output_path",
    "commit",
    "default_mode",
    "temporary_path",
]
