"""The batched integration engine: one chunk of an ensemble, all samples in lockstep.

Design (measurements in `docs/ensemble-engine.md` and `benchmarks/resonance_mc.py`):

- **Fixed steps, state batched over samples.** The samples of a group take the same
  number of steps of an explicit Runge–Kutta method, so a step is a handful of fused
  elementwise loops over the sample axis; there is no adaptive controller whose
  `while_loop` would step in lockstep until the slowest member finishes. The step length
  is uniform in arclength per sample, `h = s(duration)/n_steps`.
- **Error control on top.** Each step's embedded error estimate is scaled by
  `atol + rtol·max(|y_n|, |y_{n+1}|)` (RMS norm, as `simulate`'s diffrax controller) and
  its maximum over the flight kept per sample (`error_ratio`). Eagerly, each sample starts
  at a level `k` (step `base/2^k`) that keeps its fastest linear mode over the flight
  (release spin and steady spin) inside the method's accurate region; samples whose ratio
  exceeds 1 are rerun at a finer level predicted from the ratio, in padded groups; a sample
  still above 1 is `solver_failed`. Every decision depends on the sample alone. A
  diverging sample's last step, its least accurate, does not count when it crosses the
  limit with a margin of 10× its error estimate (on resonance-mc this halves the
  diverged samples sent to the finest level).
- **Roll orientation as a phasor.** `z = e^{iφ}` is carried as state (`z' = i p̄ z`) and
  the core building blocks [`jaxflight.yaw_rates`][], [`jaxflight.roll_acceleration`][]
  are called with it: a step is multiplications and additions only (see `engine_forms`).
  Where the orientation cannot act (no Maple–Synge terms, no trim: a body of revolution,
  the linear model) `z` is not integrated, so a spinning shell's step follows its yaw
  modes, not its spin.
- **Held leaves.** Leaves whose derivative is identically zero (that `z`, and p̄ at a
  constant imposed spin: the form's `frozen_leaves`) are held at their initial values
  outside the step (`engine_forms.HeldForm`): no stage sums, updates or masking on them,
  bitwise the same results (1.4× in CPU time on the .308 shell, `benchmarks/engine_ab.py`).
- **Stages stored once.** Each right-hand-side evaluation is computed behind an
  always-true conditional (`_integrators.materialised`), so XLA-CPU cannot fuse it into,
  and recompute it in, every later stage; compiled with 512-bit vectors where the CPU has
  AVX-512 (`COMPILER_OPTIONS`).
- **Threads.** Called eagerly, a chunk's tiles are split across CPU threads (XLA-CPU runs
  one computation per core, but computations from different threads concurrently); a
  refinement group smaller than one tile per thread runs in smaller tiles, one per thread.
- **Masking.** A sample that exceeds `aoa_limit` or becomes non-finite is frozen at its
  stop state and flagged (one whose step is unstable for its linearised modes is not
  started, and refined); frozen samples are fed a benign state so that nothing they compute (or
  its derivative) can disturb the others.
- **Differentiable.** Plain `lax.scan`s: forward- and reverse-mode. Under a
  transformation no sample can be refined: all run the base step and those missing the
  tolerance are flagged `solver_failed` (choose `dt` so that none is). The steps are grouped
  in segments whose bodies are rematerialised (`jax.checkpoint`), so reverse mode stores
  one state per segment instead of one per step.
"""

import dataclasses
import functools
import math
import threading

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Complex, Float, Int

from .._models import AbstractModel
from .._parameters import NondimensionalParameters
from .._results import RESULTS
from .._simulate import DEFAULT_ATOL, DEFAULT_RTOL, SOLVERS
from .._threads import map_in_threads, resolve_threads
from . import compiled
from ._integrators import TABLEAUS, error_estimates, error_ratio, materialised, rk_step
from .engine_forms import HeldForm, form_of

#: Default fixed step (s of flight) per method: the largest step meeting the accuracy target
#: of the resonance-mc benchmark (median error ≤ 1e-6 rad in ξ and ≤ 1e-6 relative in roll rate
#: at 20 s, against a rtol 1e-11 reference; Table 1 missile, V/d ≈ 904 calibers/s).
DEFAULT_DT = {
    "rk4-phasor": 8.0e-3,
    "dopri5-phasor": 2.0e-2,
    "dop853-phasor": 8.0e-2,
}
METHODS = tuple(DEFAULT_DT)
FLOAT32_TOLERANCES = (1e-4, 1e-6)
DTYPES = ("float64", "float32")

_LANES = 16  # samples per SIMD lane group: 16 float32 or 2 × 8 float64 AVX-512 lanes
_TRACES = {"run_chunk": 0}
_LOCK = threading.Lock()


#: XLA compiler options for the engine's computations: 512-bit vectors on CPUs with AVX-512
#: (XLA-CPU prefers 256-bit by default). Measured 1.7× faster on the resonance-mc step
#: (22,600 vs 13,300 trajectories/s per thread, docs/ensemble-engine.md); the states are
#: bitwise unchanged and max |ξ| agrees to an ulp (tested). Callers that `jit` around
#: [`run_chunk`][] pass these to their own `jax.jit(..., compiler_options=...)`.
COMPILER_OPTIONS: dict = {"xla_cpu_prefer_vector_width": 512} if compiled.has_avx512() else {}


def trace_count() -> int:
    """How many times the engine's jitted chunk function has been traced (compiled).

    Calls with the same model, settings, sample count and parameter shapes reuse one
    compilation; tests use this counter to check that chunks do not recompile.
    """
    return _TRACES["run_chunk"]


class EnsembleSettings(eqx.Module):
    """Static settings of the batched engine (hashable: changing one recompiles).

    **Arguments:**

    - `duration`: flight time, s.
    - `aoa_limit`: total angle of attack, rad, beyond which a sample stops with
      `RESULTS.diverged` (its state at the stop is kept). Default 1.0 rad.
    - `method`: `"dop853-phasor"` (default; Dormand–Prince 8th order, 12 stages, with
      Hairer's 5th/3rd-order error estimates), `"dopri5-phasor"` (5th order, 6 stages, 4th
      order estimate) or `"rk4-phasor"` (classical RK4 with an embedded 3rd-order estimate
      on the end-point derivative), the roll orientation carried as a unit phasor.
    - `dt`: base step, s of flight (default per method, `DEFAULT_DT`). The engine takes
      `n = ceil(duration/dt)` steps (rounded up to a whole number of segments) of equal
      arclength `s(duration)/n` per sample, times `2^k` at a sample's level `k`.
    - `rtol`, `atol`: tolerances of the scaled local error estimate (as for `simulate`;
      default `None`: 1e-8, 1e-10 in float64, 1e-4, 1e-6 in float32).
    - `error_control`: default True (a-priori level, refinement, flagging, described in
      the module docstring). False: every sample takes the base step, `error_ratio` is
      reported but nothing is refined or flagged for it.
    - `max_refinements`: reruns after the error check (default 4; each goes 1–3 levels
      finer, to at most 2^16 times the base steps).
    - `lock_in_tolerance`, `lock_in_window`: a sample is **locked in** (roll–yaw resonance
      lock-in) when it finished successfully and its roll rate stayed within
      `|p − ω₁(p)| < lock_in_tolerance · ω₁(p)` at every step of the final
      `lock_in_window` seconds, ω₁(p) being the nutation frequency at the current spin
      (cruciform paper eq. 3.8): the roll rate is trapped at resonance instead of reaching
      its steady value. Defaults 0.25 and 5 s: in the Table 1 passage (p_ss = 3ω₁) a
      sample that escapes has p/ω₁ → 3 within a few seconds, a trapped one oscillates
      about p/ω₁ = 1 by much less than ±25 %.
    - `history_every`: save ξ and the roll rate every this many steps (plus s = 0);
      `None` saves no history (summaries only: ~100 bytes of output per sample).
    - `dtype`: `"float64"` (default; needs `jax_enable_x64`) or `"float32"`.
    - `aoa_substeps`: |ξ| is also checked (for `max_total_aoa` and the divergence stop) at
      `aoa_substeps − 1` interior points of every step, on the cubic Hermite interpolant of
      ξ, ξ' at the step ends (no extra right-hand-side evaluations). Default 8: max α_T to
      ~1e-5 rad (median) on the resonance passage; 1 checks step points only.
    - `segment`: steps per rematerialised segment for reverse-mode gradients (default
      `history_every`, else ≈ √n). Memory for reverse mode scales as `n/segment + segment`
      states per sample.
    - `tile`: samples integrated together (default 1024); a larger chunk runs tile after
      tile so the stage arrays stay in cache. `None`: the whole chunk at once.
    - `solver`: adaptive solver of the contract-model engine (trajectory and other
      non-yaw–roll models, `run_model_chunk`): `"tsit5"` (default, as `simulate`),
      `"dopri5"` or `"dopri8"`; ensembles of a case take its `[run] solver`. Unused by
      the yaw–roll engine (its method is `method`).
    - `backend`: where an eager CPU chunk runs: `"auto"` (default: the C kernel compiled
      from the engine's own program when a C compiler is found, else XLA), `"compiled"`
      (the kernel, or an error saying why not) or `"xla"`. Under `jit`, `grad`, `vmap`
      the XLA program always runs. The two agree to rounding (see
      `jaxflight._ensemble.compiled`). Contract models ([`jaxflight.run_model_chunk`][]):
      `"auto"` and `"xla"` run diffrax on XLA, `"compiled"` the lockstep C kernel
      (`docs/ensemble-engine.md`), agreeing to the tolerance's global error.
    """

    duration: float = eqx.field(static=True)
    aoa_limit: float = eqx.field(default=1.0, static=True)
    method: str = eqx.field(default="dop853-phasor", static=True)
    dt: float | None = eqx.field(default=None, static=True)
    lock_in_tolerance: float = eqx.field(default=0.25, static=True)
    lock_in_window: float = eqx.field(default=5.0, static=True)
    history_every: int | None = eqx.field(default=None, static=True)
    dtype: str = eqx.field(default="float64", static=True)
    aoa_substeps: int = eqx.field(default=8, static=True)
    segment: int | None = eqx.field(default=None, static=True)
    tile: int | None = eqx.field(default=1024, static=True)
    rtol: float | None = eqx.field(default=None, static=True)
    atol: float | None = eqx.field(default=None, static=True)
    error_control: bool = eqx.field(default=True, static=True)
    max_refinements: int = eqx.field(default=4, static=True)
    solver: str | None = eqx.field(default=None, static=True)
    backend: str = eqx.field(default="auto", static=True)

    def __check_init__(self):
        def positive(name, value, unit=""):
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"`{name}` must be a positive number{unit}, got {value!r}.")

        positive("duration", self.duration, " (s)")
        positive("aoa_limit", self.aoa_limit, " (rad)")
        if self.method not in DEFAULT_DT:
            raise ValueError(f"Unknown `method` {self.method!r}; choose one of {METHODS}.")
        if self.dt is not None:
            positive("dt", self.dt, " (s)")
        positive("lock_in_tolerance", self.lock_in_tolerance)
        for name in ("rtol", "atol"):
            if getattr(self, name) is not None:
                positive(name, getattr(self, name))
        if not isinstance(self.error_control, bool):
            raise ValueError(f"`error_control` must be True or False, got {self.error_control!r}.")
        if not (isinstance(self.max_refinements, int) and self.max_refinements >= 0):
            raise ValueError(
                f"`max_refinements` must be a non-negative integer, got {self.max_refinements!r}."
            )
        positive("lock_in_window", self.lock_in_window, " (s)")
        for name in ("history_every", "segment", "aoa_substeps", "tile"):
            v = getattr(self, name)
            if name == "aoa_substeps" and v is None:
                raise ValueError("`aoa_substeps` must be a positive integer, got None.")
            if v is not None and not (isinstance(v, int) and not isinstance(v, bool) and v > 0):
                raise ValueError(f"`{name}` must be a positive integer or None, got {v!r}.")
        if self.solver is not None and self.solver not in SOLVERS:
            raise ValueError(
                f"Unknown `solver` {self.solver!r}; choose one of {', '.join(SOLVERS)}."
            )
        if self.dtype not in DTYPES:
            raise ValueError(f"`dtype` must be one of {DTYPES}, got {self.dtype!r}.")
        if self.backend not in compiled.BACKENDS:
            raise ValueError(f"`backend` must be one of {compiled.BACKENDS}, got {self.backend!r}.")

    @property
    def tolerances(self) -> tuple[float, float]:
        """`(rtol, atol)` in force: as given, else `simulate`'s defaults (1e-8, 1e-10) in
        float64 and (1e-4, 1e-6) in float32, whose rounding (~1e-7) the error estimate
        cannot resolve below that."""
        if self.dtype == "float32":
            default = FLOAT32_TOLERANCES
        else:
            default = (DEFAULT_RTOL, DEFAULT_ATOL)
        return (
            default[0] if self.rtol is None else self.rtol,
            default[1] if self.atol is None else self.atol,
        )

    @property
    def step(self) -> float:
        """Requested step, s of flight."""
        return DEFAULT_DT[self.method] if self.dt is None else self.dt

    @property
    def segment_length(self) -> int:
        """Steps per segment (history interval / rematerialisation block)."""
        if self.history_every is not None:
            return self.history_every
        if self.segment is not None:
            return self.segment
        return max(1, round(math.sqrt(math.ceil(self.duration / self.step))))

    @property
    def num_segments(self) -> int:
        return max(1, math.ceil(math.ceil(self.duration / self.step) / self.segment_length))

    @property
    def num_steps(self) -> int:
        """Steps taken by every sample."""
        return self.num_segments * self.segment_length


class ChunkOutputs(eqx.Module):
    """Per-sample summaries of one chunk (leading sample axis `N`; SI units).

    **Fields:**

    - `max_total_aoa`: max of |ξ| over the step and dense points, rad. A diverged sample
      reports exactly `aoa_limit` (its motion left the model's range: the true maximum is
      unknown, and a long fixed step can integrate far past the blow-up).
    - `time_of_max_aoa`: time of that maximum (for a diverged sample: of the crossing), s.
    - `final_roll_rate`: roll rate p at the end, or for a stopped sample at its last
      step point within the limit (finite), rad/s.
    - `final_xi`: complex angle of attack ξ there, rad, non-rolling frame.
    - `final_state`: the model's state there, `(N, k)`, in the model's layout
      (`[Re ξ, Im ξ, Re μ, Im μ, φ, p̄]`, or the 8 induced-roll states), φ as an angle.
    - `lock_in`: roll lock-in flag (definition in [`jaxflight.EnsembleSettings`][]).
    - `result`: [`jaxflight.RESULTS`][] codes: `successful`, `diverged` (|ξ| > aoa_limit;
      frozen at its last step point within the limit), `nonfinite` (frozen at the last
      finite state), `solver_failed` (the error ratio exceeds 1 at the finest step tried,
      or, without error control, the step is unstable for the sample's linearised modes:
      not integrated, stop time 0). Fixed steps never give `max_steps_reached`.
    - `stop_time`: time the sample stopped (the duration when successful), s; for a
      diverged sample the first (dense) point beyond `aoa_limit`, resolution step/aoa_substeps.
    - `error_ratio`: max over the sample's steps of the scaled error estimate (≤ 1: the
      tolerance was met; `inf` for a step that was unstable or non-finite). For a
      diverged sample: over the steps up to its crossing of `aoa_limit`, the crossing step
      included unless its end point lies beyond the limit by more than 10× the step's
      error estimate (the crossing is then certain to within the local error, and the
      state kept is that step's start).
    - `step_level`: `k`, the sample's step being the base step / 2^k.
    - `refinements`: levels added after the error check (0 when the a-priori step met
      the tolerance).
    - `history_time`, `history_xi`, `history_roll_rate`: `(N, n_hist)` histories every
      `history_every` steps from t = 0 (s, rad, rad/s; held at the stop state, with the
      stop time, after a stop), or `None`.
    """

    max_total_aoa: Float[Array, " N"]
    time_of_max_aoa: Float[Array, " N"]
    final_roll_rate: Float[Array, " N"]
    final_xi: Complex[Array, " N"]
    final_state: Float[Array, "N k"]
    lock_in: Bool[Array, " N"]
    result: Int[Array, " N"]
    stop_time: Float[Array, " N"]
    error_ratio: Float[Array, " N"]
    step_level: Int[Array, " N"]
    refinements: Int[Array, " N"]
    history_time: Float[Array, "N h"] | None = None
    history_xi: Complex[Array, "N h"] | None = None
    history_roll_rate: Float[Array, "N h"] | None = None


def _all_finite(y):
    acc = 0.0
    for leaf in jax.tree.leaves(y):
        acc = acc + (jnp.real(leaf) + jnp.imag(leaf) if jnp.iscomplexobj(leaf) else leaf)
    return jnp.isfinite(acc)


def _step_unstable(tableau, modes, h):
    """True where the fixed step amplifies a decaying linear mode: `|R(hσ)| > 1 + 1e-3`
    with `Re σ < 0`, `R` the method's stability function (e.g. a stiff roll-damping mode
    `σ = k_a⁻² C*_ℓp` with a tiny I_x). Such a sample cannot be integrated with this step.
    (An accurate step has |R(hσ)| ≈ e^{h Re σ} < 1; the margin keeps truncation error on a
    nearly undamped mode from being mistaken for instability.)"""
    coeffs = tableau.stability_polynomial()
    out = jnp.zeros(jnp.shape(h), bool)
    for sigma in modes:
        z = h * sigma
        r = jnp.zeros_like(z)
        for c in reversed(coeffs):  # Horner
            r = r * z + c
        out = out | ((jnp.real(sigma) < 0) & (jnp.abs(r) > 1.0 + 1e-3))
    return out


def _pad_samples(x, pad):
    """`x` with `pad` copies of sample 0 appended (scalars unchanged)."""
    if jnp.ndim(x) == 0 or pad == 0:
        return x
    return jnp.concatenate([x, jnp.broadcast_to(x[:1], (pad,) + x.shape[1:])])


def _where(mask, new, old):
    return jax.tree.map(lambda a, b: jnp.where(mask, a, b), new, old)


def _run_impl(form, settings, level, params, xi0, dxi0, phi0, pbar0, early_exit=False):
    with _LOCK:
        _TRACES["run_chunk"] += 1
    n = xi0.shape[0]
    # Tiles run one after another, so the RK stages of one tile stay in cache. A tile is a
    # whole number of SIMD lane groups: every sample then takes the same vectorised code
    # path (a remainder loop may contract multiply-adds differently, changing the last bit),
    # so results do not depend on a sample's position, the chunk size or the device count.
    # Padding repeats sample 0 (discarded).
    tile = _LANES * -(-min(settings.tile or n, n) // _LANES)
    n_tiles = -(-n // tile)
    pad = n_tiles * tile - n

    def split(x):
        if jnp.ndim(x) == 0:
            return x
        return _pad_samples(x, pad).reshape((n_tiles, tile) + x.shape[1:])

    per_sample = jax.tree.map(lambda x: jnp.ndim(x) > 0, params)
    tiled_params = jax.tree.map(split, params)
    dyn, static = eqx.partition(tiled_params, per_sample)

    def one(args):
        dyn_i, a, b, c, d = args
        return _run_tile(form, settings, level, eqx.combine(dyn_i, static), a, b, c, d, early_exit)

    args = (dyn, split(xi0), split(dxi0), split(phi0), split(pbar0))
    if n_tiles == 1:
        out = jax.tree.map(lambda x: x[None], one(jax.tree.map(lambda x: x[0], args)))
    else:
        out = jax.lax.map(one, args)
    return jax.tree.map(lambda x: x.reshape((n_tiles * tile,) + x.shape[2:])[:n], out)


def _run_eager_impl(form, settings, level, params, xi0, dxi0, phi0, pbar0):
    return _run_impl(form, settings, level, params, xi0, dxi0, phi0, pbar0, early_exit=True)


# Eager calls (never differentiated) stop a tile once none of its samples is active.
_run = eqx.filter_jit(_run_eager_impl, compiler_options=COMPILER_OPTIONS)
# Under a transformation (jit, grad, vmap) the caller's compilation options apply: JAX
# accepts `compiler_options` on top-level jits only.
_run_traced = eqx.filter_jit(_run_impl)


def _run_tile(form, settings, level, params, xi0, dxi0, phi0, pbar0, early_exit=False):
    tableau = TABLEAUS[settings.method.removesuffix("-phasor")]
    real = xi0.real.dtype
    n_samples = xi0.shape[0]
    # Refinement level `level` halves the step `level` times; the history stays on the
    # level-0 grid (every `2^level` times as many steps per segment).
    # `level` is a Python int (under transformations: reverse mode needs the fixed-length
    # scans), or a traced int32 in eager calls and the compiled kernel (one program for
    # every level: the steps of a segment become a loop with a data-dependent trip count).
    dynamic = not isinstance(level, int)
    n_seg = settings.num_segments
    seg = settings.segment_length * (jnp.left_shift(1, level) if dynamic else 2**level)
    n_steps = n_seg * seg
    rtol, atol = settings.tolerances
    zeros = jnp.zeros(n_samples, real)
    if dynamic:
        n_steps = n_steps.astype(real)

    def steps(c):
        if dynamic:
            return jax.lax.fori_loop(0, seg, lambda _, ci: step(ci, None)[0], c)
        return jax.lax.scan(step, c, None, length=seg)[0]

    y, const = form.init(params, xi0, dxi0, phi0, pbar0)
    y = jax.tree.map(lambda a: a + jnp.zeros(n_samples, a.dtype), y)
    # Leaves with zero derivative are held, not integrated (`HeldForm`); the RMS norm
    # still counts their (exactly zero) error components.
    form = HeldForm(form, y)
    y = form.reduce(y)
    measured = form.error_leaves()
    n_components = sum(2 if jnp.iscomplexobj(y[i]) else 1 for i in measured) + form.error_zeros
    s1 = params.arclength_of(settings.duration) + zeros
    h = s1 / n_steps
    lim2 = settings.aoa_limit**2
    tol = settings.lock_in_tolerance
    args = (params, const)

    def outside(pbar):
        w1 = params.epicyclic_rates(pbar)[0]
        return jnp.abs(pbar - w1) >= tol * jnp.abs(w1)

    xi, pbar = form.observe(y, const, raw=True)
    a2 = jnp.real(xi) ** 2 + jnp.imag(xi) ** 2
    finite = _all_finite(form.join(y, raw=True))
    diverged = finite & (a2 > lim2)
    unstable = finite & ~diverged & _step_unstable(tableau, form.linear_modes(params, pbar), h)
    result = jnp.select(
        [~finite, diverged, unstable],
        [
            RESULTS.code(RESULTS.nonfinite),
            RESULTS.code(RESULTS.diverged),
            RESULTS.code(RESULTS.solver_failed),
        ],
        RESULTS.code(RESULTS.successful),
    ).astype(jnp.int32)
    k = form.rhs(zeros, y, args)
    carry0 = dict(
        y=y,
        k=jax.tree.map(lambda a: jnp.where(finite, a, jnp.zeros_like(a)), k),
        active=finite & ~diverged & ~unstable,
        result=result,
        s_stop=zeros,
        a2max=jnp.where(finite, a2, 0.0),
        s_max=zeros,
        s_out=zeros,
        # A sample not started because its step is unstable needs a smaller step.
        emax=jnp.where(unstable, jnp.inf, zeros),
        n=jnp.zeros((), real),
    )

    # Hermite cubic weights at the interior dense points θ = j/m, j = 1..m−1.
    m = settings.aoa_substeps
    theta = [j / m for j in range(1, m)]  # Python floats: weak types keep the dtype
    w00 = [2 * t**3 - 3 * t**2 + 1 for t in theta]
    w10 = [t**3 - 2 * t**2 + t for t in theta]
    w01 = [-2 * t**3 + 3 * t**2 for t in theta]
    w11 = [t**3 - t**2 for t in theta]

    def dense_a2(args_):
        # |ξ|² at the interior points of the Hermite cubic on (ξ, ξ') at the step ends, then
        # at the end point: one (m, N) array, each row computed once.
        y_in, k_in, y_new, k_new = args_
        xi = form.observe(y_new, const)[0]
        rows = []
        if m > 1:
            xi0 = form.observe(y_in, const)[0]
            d0 = h * form.xi_rate(k_in, const)
            d1 = h * form.xi_rate(k_new, const)
            for j in range(m - 1):
                xj = w00[j] * xi0 + w10[j] * d0 + w01[j] * xi + w11[j] * d1
                rows.append(jnp.real(xj) ** 2 + jnp.imag(xj) ** 2)
        rows.append(jnp.real(xi) ** 2 + jnp.imag(xi) ** 2)
        return jnp.stack(rows)

    def events(args_):
        # Divergence, finiteness and the dense maximum of |ξ| over one step. Materialised
        # once (not fused into, and recomputed by, each of the ~15 carry updates).
        s, a2_points, y_new, k_new, active, a2max, r, emax = args_
        s_new = s + h
        points = [(a2_points[j], s + theta[j] * h) for j in range(m - 1)]
        points.append((a2_points[m - 1], s_new))
        # Scan the points in order up to the first beyond the limit. Past it the cubic
        # model can blow up within one long fixed step (|ξ| ~ 1e48 seen), so a diverged
        # sample reports max |ξ| = aoa_limit at the crossing: the motion left the model's
        # range and its true maximum is unknown.
        crossed = jnp.zeros_like(active)
        a2, s_a2, s_cross = jnp.zeros_like(a2max), s_new + zeros, s_new + zeros
        for aj, sj in points:
            use = ~crossed
            hit = use & (aj > lim2)
            up = use & ~hit & (aj > a2)
            a2 = jnp.where(up, aj, a2)
            s_a2 = jnp.where(up, sj, s_a2)
            s_cross = jnp.where(hit, sj, s_cross)
            crossed = crossed | hit
        finite = _all_finite(y_new) & _all_finite(k_new)
        ok = active & finite
        div = ok & crossed
        a2 = jnp.where(div, lim2, a2)
        # The step's error counts, except a crossing step whose end point lies beyond the
        # limit by more than `_CROSSING_SAFETY` times its error estimate (the largest
        # component error the RMS ratio allows): the crossing is then certain to within
        # the local error, the state kept is the step's start and the steps before it
        # are checked. (A diverging sample's last step is its least accurate.)
        xi_end = jnp.sqrt(a2_points[m - 1])
        margin = _CROSSING_SAFETY * math.sqrt(2 * n_components) * r * (atol + rtol * xi_end)
        certain = div & (xi_end - margin > settings.aoa_limit)
        counted = active & ~certain
        return dict(
            emax=jnp.where(
                counted, jnp.maximum(emax, jnp.where(active & ~finite, jnp.inf, r)), emax
            ),
            keep=ok & ~div,  # a diverged sample keeps its last state within the limit
            div=div,
            bad=active & ~finite,
            better=ok & (a2 > a2max),
            a2=a2,
            s_a2=jnp.where(div, s_cross, s_a2),
            s_cross=s_cross,
            outside=outside(form.observe(y_new, const)[1]),
        )

    def ratio(args_):
        # Scaled RMS norm of the embedded estimates over the measured real components
        # (complex leaves as their real and imaginary parts), as diffrax's PIDController.
        y_in, y_new, ks, k_new = args_
        ests = error_estimates(tableau, h, ks, k_new)
        rows = []
        for est in ests:
            comps = []
            for i in measured:
                a, b, e = y_in[i], y_new[i], est[i]
                parts = (
                    [
                        (jnp.real(a), jnp.real(b), jnp.real(e)),
                        (jnp.imag(a), jnp.imag(b), jnp.imag(e)),
                    ]
                    if jnp.iscomplexobj(e)
                    else [(a, b, e)]
                )
                for pa, pb, pe in parts:
                    comps.append(pe / (atol + rtol * jnp.maximum(jnp.abs(pa), jnp.abs(pb))))
            rows.append(comps + [0.0] * form.error_zeros)
        r = error_ratio(tableau, rows)
        return jnp.where(jnp.isfinite(r), r, jnp.inf)

    def step(c, _):
        s = c["n"] * h
        active = c["active"]
        # Always True; a traced predicate, so the conditionals stay (see `materialised`).
        gate = c["n"] >= 0
        y_in = form.safe(c["y"], active)
        k_in = jax.tree.map(lambda k: jnp.where(active, k, jnp.zeros_like(k)), c["k"])
        y_rk, ks = rk_step(tableau, form.rhs, s, y_in, k_in, h, args, gate=gate)
        y_new = form.renormalise(y_rk)
        k_new = materialised(gate, lambda v: form.rhs(s + h, v, args), y_new)
        r = materialised(gate, ratio, (y_in, y_rk, ks, k_new))
        a2_points = materialised(gate, dense_a2, (y_in, k_in, y_new, k_new))
        e = materialised(
            gate, events, (s, a2_points, y_new, k_new, active, c["a2max"], r, c["emax"])
        )
        keep, div, bad = e["keep"], e["div"], e["bad"]
        s_new = s + h
        c = dict(
            y=_where(keep, y_new, c["y"]),
            k=_where(keep, k_new, c["k"]),
            active=keep,
            result=jnp.where(
                div,
                RESULTS.code(RESULTS.diverged),
                jnp.where(bad, RESULTS.code(RESULTS.nonfinite), c["result"]),
            ),
            s_stop=jnp.where(div, e["s_cross"], jnp.where(bad, s_new, c["s_stop"])),
            a2max=jnp.where(e["better"], e["a2"], c["a2max"]),
            s_max=jnp.where(e["better"], e["s_a2"], c["s_max"]),
            s_out=jnp.where(keep & e["outside"], s_new, c["s_out"]),
            emax=e["emax"],
            n=c["n"] + 1,
        )
        return c, None

    @jax.checkpoint
    def segment(c, _):
        c = steps(c)
        xi, pbar = form.observe(c["y"], const, raw=True)
        s_hist = jnp.where(c["active"], c["n"] * h, jnp.where(c["result"] == 0, s1, c["s_stop"]))
        return c, (s_hist, xi, pbar) if settings.history_every is not None else None

    if early_exit and settings.history_every is None:
        # Forward only: a while loop over segments that ends when every sample of the
        # tile has stopped (diverged or non-finite samples, e.g. refined groups of them).
        def body(ci):
            c, i = ci
            return steps(c), i + 1

        c, _ = jax.lax.while_loop(
            lambda ci: (ci[1] < n_seg) & jnp.any(ci[0]["active"]), body, (carry0, 0)
        )
        hist = None
    else:
        c, hist = jax.lax.scan(segment, carry0, None, length=n_seg)

    y = c["y"]
    result = c["result"]
    xi, pbar = form.observe(y, const, raw=True)
    s_end = jnp.where(result == RESULTS.code(RESULTS.successful), s1, c["s_stop"])
    s_window = params.arclength_of(max(settings.duration - settings.lock_in_window, 0.0))
    out = dict(
        max_total_aoa=jnp.sqrt(c["a2max"]),
        time_of_max_aoa=params.time_of(c["s_max"]) + zeros,
        final_roll_rate=params.roll_rate_of(pbar, s_end) + zeros,
        final_xi=xi,
        final_state=form.model_state(y, const).T,
        lock_in=(result == RESULTS.code(RESULTS.successful)) & (c["s_out"] < s_window),
        result=result,
        stop_time=params.time_of(s_end) + zeros,
        error_ratio=c["emax"],
        step_level=jnp.full(n_samples, level, jnp.int32),
        refinements=jnp.zeros(n_samples, jnp.int32),
    )
    if settings.history_every is not None:
        s_h, xi_h, pbar_h = hist
        s_h = jnp.concatenate([zeros[None], s_h], axis=0)
        xi_0, pbar_0 = form.observe(carry0["y"], const, raw=True)
        xi_h = jnp.concatenate([xi_0[None], xi_h], axis=0)
        pbar_h = jnp.concatenate([pbar_0[None], pbar_h], axis=0)
        out["history_time"] = params.time_of(s_h).T
        out["history_xi"] = xi_h.T
        out["history_roll_rate"] = params.roll_rate_of(pbar_h, s_h).T
    return ChunkOutputs(**out)


def _check_dtype(dtype):
    if dtype == "float64" and not jax.config.jax_enable_x64:
        raise ValueError(
            "`dtype` = 'float64' needs 64-bit JAX: call "
            "`jax.config.update('jax_enable_x64', True)` first, or use dtype='float32'."
        )


def run_chunk(
    model: AbstractModel,
    params: NondimensionalParameters,
    xi0: Complex[ArrayLike, " N"],
    dxi0_ds: Complex[ArrayLike, " N"],
    roll_angle0: Float[ArrayLike, " N"],
    pbar0: Float[ArrayLike, " N"],
    settings: EnsembleSettings,
    *,
    threads: int | None = None,
) -> ChunkOutputs:
    """Integrate one chunk of `N` samples in lockstep and return per-sample summaries.

    **Arguments:**

    - `model`: a core model instance: [`jaxflight.CoupledYawRoll`][],
      [`jaxflight.PrescribedRoll`][] (constant spin or `spin(t)`),
      [`jaxflight.InducedRoll`][] or [`jaxflight.LinearTricyclic`][].
    - `params`: [`jaxflight.NondimensionalParameters`][]; each leaf scalar (shared) or of
      shape `(N,)` (per-sample parameters).
    - `xi0`: initial complex angle of attack ξ, rad, non-rolling frame, `(N,)`.
    - `dxi0_ds`: initial ξ' = (d/V) dξ/dt, rad per caliber, `(N,)`.
    - `roll_angle0`: φ₀, rad, `(N,)`. `pbar0`: p̄₀ = p d/V, `(N,)`.
      (These are what `initial.resolve(params)` returns.)
    - `settings`: [`jaxflight.EnsembleSettings`][].
    - `threads`: CPU threads (default: the cores available, `os.sched_getaffinity`). The
      chunk's tiles are split into that many equal parts run concurrently; results do not
      depend on it. Under a JAX transformation (`jit`, `vmap`, `grad`) the chunk runs as one
      computation on one thread, compiled with the caller's options (pass
      `compiler_options=COMPILER_OPTIONS` to an enclosing `jax.jit` for the engine's
      vector width).

    Error control (default): each sample runs at its a-priori step level, samples whose
    error ratio exceeds 1 are rerun finer (groups padded to powers of two, or whole tiles), and
    those still above 1 are `solver_failed`; see [`EnsembleSettings`][].

    Jitted internally: calls with the same model, settings, step level, `N`, parameter
    shapes and dtypes reuse one compilation (no recompilation across chunks).
    Differentiable in forward and reverse mode with respect to `params` and the initial
    values (pathwise gradients; `max_total_aoa` is a max over step points,
    differentiable almost everywhere). May be called inside `jit`, `vmap`, `grad`: there
    every sample takes the base step `dt` (no refinement) and a sample over tolerance is
    `solver_failed`; pick `dt` so that an eager call reports `step_level == 0`, or finish
    a traced chunk with [`refine_chunk`][].

    **Returns:** [`jaxflight.ChunkOutputs`][].
    """
    if not isinstance(model, AbstractModel):
        raise TypeError(f"`model` must be a jaxflight model, got {type(model).__name__}.")
    if not isinstance(params, NondimensionalParameters):
        raise TypeError(
            "`params` must be NondimensionalParameters (use `config.nondimensional()`), got "
            f"{type(params).__name__}."
        )
    if not isinstance(settings, EnsembleSettings):
        raise TypeError(f"`settings` must be EnsembleSettings, got {type(settings).__name__}.")
    _check_dtype(settings.dtype)
    real = jnp.float64 if settings.dtype == "float64" else jnp.float32
    cplx = jnp.complex128 if settings.dtype == "float64" else jnp.complex64
    xi0 = jnp.asarray(xi0).astype(cplx)
    if xi0.ndim != 1:
        raise ValueError(f"`xi0` must have shape (N,), got {xi0.shape}.")
    n = xi0.shape[0]
    dxi0_ds = jnp.asarray(dxi0_ds).astype(cplx)
    roll_angle0 = jnp.asarray(roll_angle0).astype(real)
    pbar0 = jnp.asarray(pbar0).astype(real)
    for name, v in (("dxi0_ds", dxi0_ds), ("roll_angle0", roll_angle0), ("pbar0", pbar0)):
        if v.shape != (n,):
            raise ValueError(f"`{name}` must have shape ({n},) like `xi0`, got {v.shape}.")
    leaves = {}
    for name in params.__dataclass_fields__:
        leaf = jnp.asarray(getattr(params, name)).astype(real)
        if leaf.shape not in ((), (n,)):
            raise ValueError(
                f"Parameter `{name}` must be a scalar or have shape ({n},), got {leaf.shape}."
            )
        leaves[name] = leaf
    params = NondimensionalParameters(**leaves)
    form = form_of(model, params)
    threads = resolve_threads(threads)
    state = (xi0, dxi0_ds, roll_angle0, pbar0)
    if any(isinstance(x, jax.core.Tracer) for x in jax.tree.leaves((params, state))):
        # No data-dependent refinement under a transformation: one step for all samples
        # (the base step); a sample missing the tolerance is flagged, not refined.
        out = _run_traced(form, settings, 0, params, *state)
        if not settings.error_control:
            return out
        integrated = (out.result == RESULTS.code(RESULTS.successful)) | (
            out.result == RESULTS.code(RESULTS.diverged)
        )
        failed = (out.error_ratio > 1.0) & integrated
        return eqx.tree_at(
            lambda o: o.result,
            out,
            jnp.where(failed, RESULTS.code(RESULTS.solver_failed), out.result),
        )
    return _refined(form, settings, params, state, threads)


def refine_chunk(
    model: AbstractModel,
    params: NondimensionalParameters,
    xi0: Complex[ArrayLike, " N"],
    dxi0_ds: Complex[ArrayLike, " N"],
    roll_angle0: Float[ArrayLike, " N"],
    pbar0: Float[ArrayLike, " N"],
    settings: EnsembleSettings,
    out: ChunkOutputs,
    *,
    threads: int | None = None,
) -> ChunkOutputs:
    """Finish, eagerly, a chunk that [`run_chunk`][] computed under a transformation.

    Traced (under `jit`, `shard_map`), the engine runs every sample at the base step and
    flags those missing the tolerance. This reruns, with the eager path's per-sample
    levels and refinement, every sample whose a-priori level is above 0 or whose error
    ratio exceeds 1, and keeps the others: the result equals an eager `run_chunk` of the
    same inputs (per sample, bitwise), e.g. for the sharded executor. Where eager chunks
    use the compiled kernel (`EnsembleSettings.backend`, CPU), every sample is rerun.
    Arguments as for [`run_chunk`][] (concrete arrays), plus the traced call's `out`.
    """
    xi0, dxi0_ds, roll_angle0, pbar0 = (jnp.asarray(x) for x in (xi0, dxi0_ds, roll_angle0, pbar0))
    params = jax.tree.map(jnp.asarray, params)
    form = form_of(model, params)
    state = (xi0, dxi0_ds, roll_angle0, pbar0)
    if _kernel_applies(settings):
        # Eager chunks run the compiled kernel, whose results agree with the traced XLA
        # program's only to rounding: rerun every sample, so that the result is still the
        # eager one bitwise (on CPU the local executor does this work once).
        return run_chunk(model, params, *state, settings, threads=threads)
    if not settings.error_control:
        return out
    levels = _a_priori_levels(form, settings, params, pbar0)
    redo = np.flatnonzero((levels > 0) | ~(np.asarray(out.error_ratio) <= 1.0))
    if len(redo) == 0:
        return out
    idx = jnp.asarray(redo)
    sub = jax.tree.map(lambda x: x if jnp.ndim(x) == 0 else x[idx], params)
    state = tuple(x[idx] for x in (xi0, dxi0_ds, roll_angle0, pbar0))
    again = run_chunk(model, sub, *state, settings, threads=threads)
    merged = jax.tree.map(lambda r, x: _assign(np.asarray(r), redo, np.asarray(x)), out, again)
    return jax.tree.map(jnp.asarray, merged)


def _kernel_applies(settings):
    return settings.backend == "compiled" or (settings.backend == "auto" and compiled.available())


def _kernel(form, settings, params, state):
    """The compiled kernel for this form, settings and input layout, or None (XLA)."""
    if settings.backend == "xla":
        return None
    if settings.backend == "auto" and not compiled.available():
        compiled.note_fallback(
            f"no C compiler found (JAX backend {jax.default_backend()}); set $CC or install gcc"
        )
        return None
    if settings.backend == "compiled":
        compiled.require()
    form_dyn, form_static = eqx.partition(form, eqx.is_array)
    lanes = compiled.lanes(settings.dtype)
    # Settings that only steer the driver (tiles, refinement) do not change the kernel.
    strict = settings.backend == "compiled"
    settings = dataclasses.replace(settings, tile=None, max_refinements=0, backend="auto")

    def lane(x):
        shape = () if jnp.ndim(x) == 0 else (lanes,) + jnp.shape(x)[1:]
        return jax.ShapeDtypeStruct(shape, jnp.result_type(x))

    p16 = jax.tree.map(lane, params)
    s16 = [lane(x) for x in state]
    # arrays held by the model form are shared by every sample (not lane-shaped)
    d16 = jax.tree.map(lambda x: jax.ShapeDtypeStruct(jnp.shape(x), jnp.result_type(x)), form_dyn)
    layout = jax.tree.map(lambda a: (a.shape, str(a.dtype)), (d16, p16, s16))
    try:
        key = (form_static, settings, jax.tree.structure(layout), tuple(jax.tree.leaves(layout)))
        hash(key)
    except TypeError:
        if strict:
            raise compiled.KernelUnavailable("the model holds unhashable static data") from None
        return None

    def trace():
        def tile(level, dyn, p, *st):
            f = eqx.combine(dyn, form_static)
            return _run_tile(f, settings, level, p, *st, early_exit=True)

        args = (jax.ShapeDtypeStruct((), jnp.int32), d16, p16, *s16)
        closed, out_shape = jax.make_jaxpr(tile, return_shape=True)(*args)
        shared = [False] * (1 + len(jax.tree.leaves(d16)))
        per_sample = shared + [len(a.shape) > 0 for a in jax.tree.leaves((p16, *s16))]
        return closed, jax.tree.structure(out_shape), per_sample

    try:
        k = compiled.kernel(key, trace, lanes)
    except compiled.KernelUnavailable as e:
        if strict:
            raise
        compiled.note_fallback(str(e))
        return None
    return k, jax.tree.leaves(form_dyn)


def _dispatch(form, settings, level, params, state, threads):
    n = state[0].shape[0]
    found = _kernel(form, settings, params, state)
    if found is not None:
        k, form_leaves = found
        leaves = [np.int32(level), *form_leaves, *jax.tree.leaves(params), *state]
        return k.run(leaves, n, threads)
    tile = settings.tile or n
    n_tiles = -(-n // tile)
    parts = min(threads, n_tiles)
    # The level as data, as in the kernel: one XLA program serves every refinement level.
    args = (form, settings, jnp.asarray(level, jnp.int32), params, *state)
    if parts <= 1:
        return _run(*args)
    return _run_threaded(args, n, parts, -(-n_tiles // parts) * tile)


@functools.cache
def _linear_reach(method: str, rtol: float) -> float:
    """Largest |hσ| on the imaginary axis for which the method's own error estimate of
    `y' = σy` stays below 1/2 at `rtol` (bisection): the a-priori step is chosen so that
    the fastest linear mode of a sample stays inside it."""
    tab = TABLEAUS[method.removesuffix("-phasor")]
    if not tab.error:
        return math.inf

    def ratio(x):
        z = 1j * x
        ks = []
        for i in range(tab.stages):
            yi = 1.0 + sum(a * k for a, k in zip(tab.a[i], ks))
            ks.append(z * yi)  # h·f at stage i
        y1 = 1.0 + sum(b * k for b, k in zip(tab.b, ks))
        ks.append(z * y1)
        scale = rtol * max(1.0, abs(y1))
        rows = []
        for row in tab.error:
            e = sum(c * k for c, k in zip(row, ks)) / scale
            rows.append([np.asarray(e.real), np.asarray(e.imag)])
        return float(error_ratio(tab, [[jnp.asarray(v) for v in r] for r in rows]))

    lo, hi = 0.0, 4.0
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ratio(mid) < 0.5 else (lo, mid)
    return lo


def _fastest_rate(form, params, pbar0):
    """Per sample, the largest |σ| (per caliber) of the linearised modes over the flight:
    yaw modes at the release spin and at the steady spin p̄_ss (the roll rate relaxes
    monotonically between them), the roll-damping mode, and the spin itself when the roll
    phasor is integrated."""
    pbars = [pbar0]
    if form.free_roll:
        damp = params.ka2 * params.Clp + params.CD
        pbars.append(
            jnp.where(damp != 0, -params.ka2 * params.Cl0 / jnp.where(damp != 0, damp, 1.0), pbar0)
        )
    rate = jnp.zeros_like(pbar0)
    for pb in pbars:
        for sigma in form.linear_modes(params, pb):
            rate = jnp.maximum(rate, jnp.abs(sigma))
        if form.phasor:
            rate = jnp.maximum(rate, jnp.abs(pb))
    return np.asarray(jnp.where(jnp.isfinite(rate), rate, 0.0))


def _a_priori_levels(form, settings, params, pbar0):
    """Per-sample refinement level `k ≥ 0` (step `h/2^k`) that keeps the fastest linear
    mode inside the method's accurate region: a function of the sample alone."""
    n = pbar0.shape[0]
    if not settings.error_control:
        return np.zeros(n, np.int64)
    reach = _linear_reach(settings.method, settings.tolerances[0])
    s1 = np.asarray(params.arclength_of(settings.duration)) + np.zeros(n)
    h = s1 / settings.num_steps
    need = _fastest_rate(form, params, pbar0) * h / reach
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.ceil(np.log2(np.where(need > 1, need, 1.0)))
    return np.clip(np.nan_to_num(k), 0, _MAX_LEVEL).astype(np.int64)


#: A diverging sample's crossing step is exempt from the error check when its end point
#: exceeds `aoa_limit` by more than this many times the step's error estimate.
_CROSSING_SAFETY = 10.0
_MAX_LEVEL = 16  # at most 2^16 times the base number of steps
_BUCKETS = (16, 32, 64, 128, 256, 512)  # padded sizes of refinement groups (bounded compilations)


def _group_size(m, tile):
    """Padded size of a group of `m` samples: a bucket below the tile, else whole tiles
    (the engine pads to whole tiles anyway, so whole tiles cost nothing extra)."""
    return next((b for b in _BUCKETS if m <= b and b < tile), tile * -(-m // tile))


def _take(params, state, idx, size):
    """Samples `idx` (padded to `size` with copies of the first)."""
    full = np.concatenate([idx, np.full(size - len(idx), idx[0])])
    p = jax.tree.map(lambda x: x if jnp.ndim(x) == 0 else x[full], params)
    return p, tuple(x[full] for x in state)


def _refined(form, settings, params, state, threads):
    """Run every sample at its a-priori level, then rerun those whose error ratio exceeds
    1 at a finer level (predicted from the measured ratio), up to `max_refinements` times;
    samples still above 1 are `solver_failed`. Each decision is a function of the sample
    alone, so results do not depend on chunking, threads or the other samples."""
    n = state[0].shape[0]
    levels = _a_priori_levels(form, settings, params, state[3])
    # A sample with non-finite inputs is not refined: no step can make it finite.
    finite_inputs = np.ones(n, bool)
    for x in (*jax.tree.leaves(params), *state):
        x = np.asarray(x)
        if x.ndim:
            finite_inputs &= np.isfinite(x)
    start = levels.copy()
    tab = TABLEAUS[settings.method.removesuffix("-phasor")]
    result = None
    pending = np.arange(n)
    for attempt in range(settings.max_refinements + 1):
        for level in np.unique(levels[pending]):
            idx = pending[levels[pending] == level]
            m = len(idx)
            if result is None and m == n:
                # The first pass runs the chunk as it comes. (Padding it to a bucket would
                # share compilations between chunk sizes, but changes results in the last
                # bits against the sharded path and the recorded outputs: not done.)
                sub = _group_settings(settings, n, threads)
                out = _dispatch(form, sub, int(level), params, state, threads)
                part = jax.tree.map(np.asarray, out)
                result = part
                continue
            size = _group_size(m, settings.tile or 1024)
            p, st = _take(params, state, idx, size)
            sub = _group_settings(settings, size, threads)
            part = jax.tree.map(np.asarray, _dispatch(form, sub, int(level), p, st, threads))
            if result is None:
                result = jax.tree.map(lambda x: np.zeros((n,) + x.shape[1:], x.dtype), part)
            result = jax.tree.map(lambda r, x: _assign(r, idx, x[:m]), result, part)
        if not settings.error_control or attempt == settings.max_refinements:
            break
        ratio = result.error_ratio[pending]
        again = (ratio > 1.0) & (levels[pending] < _MAX_LEVEL) & finite_inputs[pending]
        if not again.any():
            break
        with np.errstate(divide="ignore", over="ignore"):
            jump = np.ceil(np.log2(np.minimum(ratio[again], 1e300) / 0.5) / (tab.error_order + 1))
        jump = np.clip(np.nan_to_num(jump, nan=1.0, posinf=3.0), 1, 3).astype(np.int64)
        pending = pending[again]
        levels[pending] = np.minimum(levels[pending] + jump, _MAX_LEVEL)
    # An integrated sample whose error estimate exceeds the tolerance at its finest step
    # is `solver_failed` (a non-finite one stays `nonfinite`).
    integrated = np.isin(
        result.result, [RESULTS.code(RESULTS.successful), RESULTS.code(RESULTS.diverged)]
    )
    failed = (result.error_ratio > 1.0) & integrated & settings.error_control
    codes = np.where(failed, RESULTS.code(RESULTS.solver_failed), result.result).astype(np.int32)
    result = eqx.tree_at(
        lambda o: (o.result, o.refinements), result, (codes, (levels - start).astype(np.int32))
    )
    return jax.tree.map(jnp.asarray, result)


def _group_settings(settings, size, threads):
    """Settings for a group of `size` samples (a chunk, a refinement group): with fewer
    tiles than threads, tiles of `size/threads` (whole SIMD lane groups), so that every
    thread gets one instead of one thread integrating the group alone. (A sample's result
    does not depend on the tile it shares: refinement groups already run in tiles of 16
    to `tile` samples.)"""
    if settings.tile is None or threads <= 1 or size >= threads * settings.tile:
        return settings
    per = _LANES * -(-size // (threads * _LANES))
    return settings if per >= settings.tile else dataclasses.replace(settings, tile=per)


def _assign(r, idx, x):
    r = r.copy()
    r[idx] = x
    return r


def _run_threaded(args, n, parts, size):
    """`_run` on `parts` slices of `size` samples (whole tiles), one thread each.

    XLA-CPU runs one computation on one core, but computations launched from different
    Python threads run concurrently (measured 1.9× on 2 cores, docs/ensemble-engine.md).
    The samples are independent and every slice has the same shape (the last is padded
    with copies of sample 0, discarded), so one compilation serves all and the results
    do not depend on the split.
    """
    form, settings, level, params, *state = args
    pad = parts * size - n
    params = jax.tree.map(lambda x: _pad_samples(x, pad), params)
    state = [_pad_samples(x, pad) for x in state]

    def part(i):
        sl = slice(i * size, (i + 1) * size)
        p = jax.tree.map(lambda x: x if jnp.ndim(x) == 0 else x[sl], params)
        return jax.block_until_ready(_run(form, settings, level, p, *(x[sl] for x in state)))

    ordered = map_in_threads(
        part, [(i,) for i in range(parts)], (form, settings, level, params, size)
    )
    return jax.tree.map(lambda *xs: jnp.concatenate(xs)[:n], *ordered)


def bytes_per_sample(model: AbstractModel, settings: EnsembleSettings) -> int:
    """Approximate peak working memory of [`run_chunk`][] per sample, bytes (forward pass).

    The RK stages dominate: `(stages + 3)` copies of the engine state (the form's
    `state_reals`), plus the carry and the outputs (and the history, if saved).
    """
    form = form_of(model)
    itemsize = 8 if settings.dtype == "float64" else 4
    stages = TABLEAUS[settings.method.removesuffix("-phasor")].stages
    state = form.state_reals * itemsize
    out = (8 + 8) * itemsize
    hist = 0
    if settings.history_every is not None:
        hist = (settings.num_segments + 1) * 4 * itemsize
    return int((stages + 3) * state + 2 * state + out + hist + np.dtype(np.int32).itemsize)
