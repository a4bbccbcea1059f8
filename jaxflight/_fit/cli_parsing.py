"""Parsing helpers shared by the `fit` and `synth` subcommands."""

import argparse

import numpy as np

from .data import CHANNELS


def angle(text: str, *, default_unit: str = "rad") -> float:
    """A number with an optional `deg` or `rad` suffix, in rad (rad/s for rates)."""
    t = text.strip().lower()
    unit = default_unit
    for suffix in ("deg", "rad"):
        if t.endswith(suffix):
            t, unit = t[: -len(suffix)].strip(), suffix
            break
    try:
        v = float(t)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    return float(np.deg2rad(v)) if unit == "deg" else v


def key_values(text: str, *, what: str, allowed=None) -> dict[str, str]:
    """`a=1,b=2` → `{"a": "1", "b": "2"}`, checking names against `allowed`."""
    out = {}
    for item in filter(None, (s.strip() for s in text.split(","))):
        if "=" not in item:
            raise argparse.ArgumentTypeError(f"{what}: expected NAME=VALUE, got {item!r}")
        k, v = (s.strip() for s in item.split("=", 1))
        if allowed is not None and k not in allowed:
            raise argparse.ArgumentTypeError(
                f"{what}: unknown name {k!r}; known: {', '.join(allowed)}"
            )
        out[k] = v
    return out


def channel_list(text: str) -> tuple[str, ...]:
    """`alpha,beta` → a tuple of channel names, checked."""
    out = tuple(s.strip() for s in text.split(",") if s.strip())
    for c in out:
        if c not in CHANNELS:
            raise argparse.ArgumentTypeError(f"unknown channel {c!r}; known: {', '.join(CHANNELS)}")
    return out


def value_range(text: str) -> tuple[float, float]:
    """`LO:HI` → `(lo, hi)`."""
    try:
        lo, hi = (float(s) for s in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LO:HI, got {text!r}") from None
    if lo > hi:
        raise argparse.ArgumentTypeError(f"empty range {text!r}")
    return lo, hi
