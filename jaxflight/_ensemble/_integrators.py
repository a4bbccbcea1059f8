"""Fixed-step explicit Runge–Kutta steps over pytrees of batched arrays.

The ensemble engine advances every sample with the same number of steps, so the step is a
pure function of `(s, y, h)` with no controller: it vectorises over the sample axis with no
lockstep penalty (the cost of batched adaptive stepping, NOTES.md). Zero tableau entries are
skipped when tracing, so a sparse tableau costs only its non-zero terms.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np


class ButcherTableau(eqx.Module):
    """An explicit Runge–Kutta tableau (`a` strictly lower triangular, rows as tuples).

    `order` is the classical order of the propagated solution `b`.
    """

    a: tuple[tuple[float, ...], ...] = eqx.field(static=True)
    b: tuple[float, ...] = eqx.field(static=True)
    c: tuple[float, ...] = eqx.field(static=True)
    order: int = eqx.field(static=True)

    @property
    def stages(self) -> int:
        """Right-hand-side evaluations per step."""
        return len(self.b)


def _combine(y, h, coeffs, ks):
    """`y + h Σ c_j k_j` leafwise, skipping zero coefficients."""
    terms = [(c, k) for c, k in zip(coeffs, ks) if c != 0.0]
    if not terms:
        return y

    def leaf(y_, *k_):
        acc = terms[0][0] * k_[0]
        for (c, _), kk in zip(terms[1:], k_[1:]):
            acc = acc + c * kk
        return y_ + h * acc

    return jax.tree.map(leaf, y, *(k for _, k in terms))


def rk_step(tableau: ButcherTableau, rhs, s, y, h, args):
    """One explicit RK step `y(s) → y(s + h)` of `dy/ds = rhs(s, y, args)`.

    `y` is a pytree of arrays sharing the sample axis; `s` and `h` broadcast against it
    (per-sample step lengths are allowed).
    """
    ks = []
    for i in range(tableau.stages):
        yi = y if i == 0 else _combine(y, h, tableau.a[i], ks)
        ks.append(rhs(s + tableau.c[i] * h, yi, args))
    return _combine(y, h, tableau.b, ks)


RK4 = ButcherTableau(
    a=((), (0.5,), (0.0, 0.5), (0.0, 0.0, 1.0)),
    b=(1 / 6, 1 / 3, 1 / 3, 1 / 6),
    c=(0.0, 0.5, 0.5, 1.0),
    order=4,
)

DOP853 = ButcherTableau(
    a=(
        (),
        (0.05260015195876773,),
        (0.0197250569845379, 0.0591751709536137),
        (0.02958758547680685, 0.0, 0.08876275643042054),
        (0.2413651341592667, 0.0, -0.8845494793282861, 0.924834003261792),
        (0.037037037037037035, 0.0, 0.0, 0.17082860872947386, 0.12546768756682242),
        (0.037109375, 0.0, 0.0, 0.17025221101954405, 0.06021653898045596, -0.017578125),
        (
            0.03709200011850479,
            0.0,
            0.0,
            0.17038392571223998,
            0.10726203044637328,
            -0.015319437748624402,
            0.008273789163814023,
        ),
        (
            0.6241109587160757,
            0.0,
            0.0,
            -3.3608926294469414,
            -0.868219346841726,
            27.59209969944671,
            20.154067550477894,
            -43.48988418106996,
        ),
        (
            0.47766253643826434,
            0.0,
            0.0,
            -2.4881146199716677,
            -0.590290826836843,
            21.230051448181193,
            15.279233632882423,
            -33.28821096898486,
            -0.020331201708508627,
        ),
        (
            -0.9371424300859873,
            0.0,
            0.0,
            5.186372428844064,
            1.0914373489967295,
            -8.149787010746927,
            -18.52006565999696,
            22.739487099350505,
            2.4936055526796523,
            -3.0467644718982196,
        ),
        (
            2.273310147516538,
            0.0,
            0.0,
            -10.53449546673725,
            -2.0008720582248625,
            -17.9589318631188,
            27.94888452941996,
            -2.8589982771350235,
            -8.87285693353063,
            12.360567175794303,
            0.6433927460157636,
        ),
    ),
    b=(
        0.054293734116568765,
        0.0,
        0.0,
        0.0,
        0.0,
        4.450312892752409,
        1.8915178993145003,
        -5.801203960010585,
        0.3111643669578199,
        -0.1521609496625161,
        0.20136540080403034,
        0.04471061572777259,
    ),
    c=(
        0.0,
        0.05260015195876773,
        0.0789002279381516,
        0.1183503419072274,
        0.2816496580927726,
        0.3333333333333333,
        0.25,
        0.3076923076923077,
        0.6512820512820513,
        0.6,
        0.8571428571428571,
        1.0,
    ),
    order=8,
)
DOPRI5 = ButcherTableau(
    a=(
        (),
        (0.2,),
        (0.075, 0.225),
        (0.9777777777777777, -3.7333333333333334, 3.5555555555555554),
        (2.9525986892242035, -11.595793324188385, 9.822892851699436, -0.2908093278463649),
        (
            2.8462752525252526,
            -10.757575757575758,
            8.906422717743473,
            0.2784090909090909,
            -0.2735313036020583,
        ),
    ),
    b=(
        0.09114583333333333,
        0.0,
        0.44923629829290207,
        0.6510416666666666,
        -0.322376179245283,
        0.13095238095238096,
    ),
    c=(0.0, 0.2, 0.3, 0.8, 0.8888888888888888, 1.0),
    order=5,
)

#: Tableaus by name (`EnsembleSettings.method` uses `"<name>-phasor"`).
TABLEAUS = {"rk4": RK4, "dopri5": DOPRI5, "dop853": DOP853}


def rk_step_fsal(tableau: ButcherTableau, rhs, s, y, k1, h, args, *, unroll: bool = False):
    """One explicit RK step given `k1 = rhs(s, y)`; returns `(y(s+h), rhs(s+h, y(s+h)))`.

    Carrying the end-point derivative costs nothing extra (it is the next step's first
    stage) and gives the Hermite dense output used to track the maximum of |ξ| between
    step points. With `unroll=False` the stages run in a `lax.fori_loop` (the right-hand
    side is traced twice instead of once per stage: 12-stage methods compile in seconds
    rather than tens of seconds); `unroll=True` traces every stage, skipping zero entries.
    """
    if unroll:
        ks = [k1]
        for i in range(1, tableau.stages):
            yi = _combine(y, h, tableau.a[i], ks)
            # The barrier materialises each stage: without it XLA-CPU fuses the whole
            # step into its consumers, recomputing stages (slow to compile and to run).
            ks.append(jax.lax.optimization_barrier(rhs(s + tableau.c[i] * h, yi, args)))
        y_new = _combine(y, h, tableau.b, ks)
    else:
        n = tableau.stages
        a = np.zeros((n, n))
        for i, row in enumerate(tableau.a):
            a[i, : len(row)] = row
        b = np.asarray(tableau.b)
        c = np.asarray(tableau.c)
        ks0 = jax.tree.map(lambda k: jnp.zeros((n,) + k.shape, k.dtype).at[0].set(k), k1)

        def body(i, ks):
            ai = jnp.asarray(a, dtype=jnp.real(h).dtype)[i]
            yi = jax.tree.map(lambda y_, k_: y_ + h * _dot(ai, k_), y, ks)
            ki = rhs(s + jnp.asarray(c, dtype=jnp.real(h).dtype)[i] * h, yi, args)
            return jax.tree.map(lambda kk, k_: kk.at[i].set(k_), ks, ki)

        ks = jax.lax.fori_loop(1, n, body, ks0)
        bb = jnp.asarray(b, dtype=jnp.real(h).dtype)
        y_new = jax.tree.map(lambda y_, k_: y_ + h * _dot(bb, k_), y, ks)
    return y_new, rhs(s + h, y_new, args)


def _dot(coeffs, stacked):
    """`Σ_j coeffs[j] stacked[j]` over the leading stage axis."""
    return jnp.sum(coeffs.reshape((-1,) + (1,) * (stacked.ndim - 1)) * stacked, axis=0)
