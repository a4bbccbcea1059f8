"""`RESULTS`: an `equinox.Enumeration` whose integer codes, names and messages are what
batched outputs, netCDF files and JSON summaries store."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxflight as jf

R = jf.RESULTS

# The codes written to files (netCDF `flag_values`, recorded JSON): changing the order or a
# name breaks every stored result, so they are spelled out here, not read from the class.
STORED = {
    "successful": (0, "reached the final time"),
    "diverged": (1, "stopped: total angle of attack exceeded aoa_limit"),
    "max_steps_reached": (
        2,
        "stopped: maximum number of solver steps reached; increase `max_steps`",
    ),
    "nonfinite": (3, "stopped: the state became NaN or infinite"),
    "solver_failed": (4, "stopped: the solver failed (step size collapsed?)"),
    "max_duration": (
        5,
        "stopped at `duration` before reaching the ground; increase `duration`",
    ),
}


def test_is_an_equinox_enumeration_with_the_stored_codes():
    assert issubclass(R, eqx.Enumeration) and len(R) == len(STORED)
    assert R.names == tuple(STORED)
    assert R.messages == tuple(m for _, m in STORED.values())
    for name, (code, message) in STORED.items():
        item = getattr(R, name)
        assert isinstance(item, R)
        c = R.code(item)
        assert c.dtype == np.int32 and c.shape == () and int(c) == code
        assert int(R.code(name)) == code
        assert R.name(code) == R.name(item) == name
        assert R.message(code) == R.message(item) == R[item] == message
        # Round trip: code -> item -> code, and item equality only with its own item.
        back = R.item(code)
        assert bool(back == item) and int(R.code(back)) == code
        others = [getattr(R, n) for n in STORED if n != name]
        assert not any(bool(back == o) for o in others)


def test_codes_of_arrays_round_trip_and_count():
    codes = np.array([[0, 1, 1], [5, 3, 1]], dtype=np.int32)
    items = R.item(codes)
    np.testing.assert_array_equal(np.asarray(R.code(items)), codes)
    np.testing.assert_array_equal(np.asarray(items == R.diverged), codes == 1)
    counts = R.counts(codes)
    assert list(counts) == list(STORED)
    expected = np.bincount(codes.ravel(), minlength=len(STORED))
    assert [counts[n] for n in STORED] == expected.tolist()
    assert R.counts(items) == counts


def test_traced_where_and_conversion_to_codes():
    @jax.jit
    def classify(aoa, finite):
        result = R.where(aoa > 1.0, R.diverged, R.successful)
        return R.code(R.where(finite, result, R.nonfinite))

    aoa = jnp.array([0.5, 1.5, 0.5])
    finite = jnp.array([True, True, False])
    codes = jax.vmap(classify)(aoa, finite)
    assert codes.dtype == jnp.int32
    assert [R.name(c) for c in codes] == ["successful", "diverged", "nonfinite"]
    assert R.name(classify(jnp.asarray(2.0), jnp.asarray(True))) == "diverged"


def test_bad_codes_and_names_are_refused_with_the_valid_ones():
    with pytest.raises(ValueError, match=r"\[0, 6\).*7"):
        R.item(7)
    with pytest.raises(ValueError, match=r"\[0, 6\)"):
        R.name(-1)
    with pytest.raises(ValueError, match="diverged"):
        R.code("divergd")
    with pytest.raises(TypeError, match="already codes"):
        R.code(1)
    with pytest.raises(ValueError, match="integers"):
        R.item(np.array([0.5]))
    # The enumeration does not compare with bare integers (use RESULTS.code / item).
    with pytest.raises(ValueError):
        _ = R.diverged == 1
