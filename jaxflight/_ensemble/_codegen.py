"""C source generated from a jaxpr: the engine's tile function as one compiled kernel.

XLA-CPU compiles the engine's step as ~100 separate loops over a whole tile of samples,
each a pass over memory (`docs/ensemble-engine.md`). The same jaxpr translated to C for one
lane group of 16 samples keeps every intermediate in L1: each equation becomes a loop over
its (small, static) shape that the C compiler vectorises, the arrays live in one stack
arena whose slots are reused by liveness, and control flow (`scan`, `while`, `cond`) is C
control flow. The translation is generic over the primitives the engine's jaxprs use; an
unsupported primitive raises [`Unsupported`][] and the caller keeps the XLA path. There is
no second copy of the physics: the C is the model's own traced equations.

Semantics follow XLA's where C differs: `max`/`min` propagate NaN, complex values are
carried as separate real and imaginary arrays and multiplied/divided in real arithmetic
(as XLA does), `abs` of a complex is the scaled hypotenuse. The compiler may contract
`a*b + c` into a fused multiply-add, so results agree with XLA's to rounding, not bitwise;
per sample they do not depend on the other samples of the group, the group's position or
the thread that runs it.
"""

import dataclasses
import math
import re

import numpy as np
from jax.extend import core as jcore


class Unsupported(NotImplementedError):
    """The jaxpr uses a primitive (or form) the C translation does not handle."""


_ARENAS = {
    np.dtype("float64"): ("D", "double"),
    np.dtype("float32"): ("F", "float"),
    np.dtype("bool"): ("B", "uint8_t"),
    np.dtype("int32"): ("I", "int32_t"),
    np.dtype("int64"): ("L", "int64_t"),
    np.dtype("uint32"): ("U", "uint32_t"),
}
_COMPLEX = {np.dtype("complex128"): np.dtype("float64"), np.dtype("complex64"): np.dtype("float32")}
_ALIGN = 8  # elements per arena slot boundary (64 bytes of float64)


@dataclasses.dataclass(eq=False)
class _Storage:
    arena: str
    size: int
    first: int = -1
    last: int = -1
    offset: int = -1
    name: str | None = None  # a fixed C name (input pointer, constant table)


@dataclasses.dataclass(eq=False)
class _Val:
    """A value: a real array in a storage (possibly a broadcast scalar), a literal, or a
    complex pair of real values."""

    shape: tuple
    dtype: np.dtype
    st: _Storage | None = None
    off: int = 0
    bcast: bool = False  # one stored element stands for the whole shape
    lit: str | None = None
    litval: object = None
    doff: str | None = None  # dynamic element offset (a C expression), e.g. a scan slice
    tmp: str | None = None  # a scalar temporary of a fused lane loop (element i only)
    re: "_Val | None" = None
    im: "_Val | None" = None

    @property
    def size(self):
        return math.prod(self.shape)

    @property
    def cplx(self):
        return self.re is not None


def _c_literal(x, dtype):
    dtype = np.dtype(dtype)
    if dtype == np.bool_:
        return "1" if x else "0"
    if dtype.kind in "iu":
        v = int(x)
        return f"INT64_C({v})" if dtype.itemsize == 8 else str(v)
    x = float(x)
    if math.isnan(x):
        s = "NAN"
    elif math.isinf(x):
        s = "INFINITY" if x > 0 else "(-INFINITY)"
    else:
        s = repr(x)
        if "e" not in s and "." not in s:
            s += ".0"
    if dtype == np.float32:
        return f"((float){s})"
    return f"({s})"


class _Gen:
    def __init__(self):
        self.lines = []
        self.t = 0
        self.storages = []
        self.regions = []
        self.depth = 1
        self.globals = []
        self.n_loops = 0
        self.fused = None  # (n, declarations, statements) while a fused loop is open
        self.n_tmp = 0
        self.bool_ctype = "uint8_t"  # as wide as the kernel's floats: vectorises with them

    def ctype(self, dtype):
        dtype = np.dtype(dtype)
        return self.bool_ctype if dtype == np.bool_ else _ARENAS[dtype][1]

    # -- storage and timeline -------------------------------------------------------------
    def new(self, shape, dtype, arena=False):
        dtype = np.dtype(dtype)
        if dtype in _COMPLEX:
            r = _COMPLEX[dtype]
            return _Val(
                tuple(shape), dtype, re=self.new(shape, r, arena), im=self.new(shape, r, arena)
            )
        if dtype not in _ARENAS:
            raise Unsupported(f"dtype {dtype}")
        if self.fused is not None and not arena:
            if math.prod(shape) != self.fused[0]:
                raise Unsupported("fused value of another size")
            self.n_tmp += 1
            name = f"t{self.n_tmp}"
            self.fused[1].append(f"{self.ctype(dtype)} {name};")
            return _Val(tuple(shape), dtype, tmp=name)
        st = _Storage(_ARENAS[dtype][0], max(1, math.prod(shape)))
        self.storages.append(st)
        return _Val(tuple(shape), dtype, st=st)

    def touch(self, v):
        if v.cplx:
            self.touch(v.re)
            self.touch(v.im)
        elif v.st is not None:
            if v.st.first < 0:
                v.st.first = self.t
            v.st.last = max(v.st.last, self.t)

    def emit(self, line, *vals):
        for v in vals:
            self.touch(v)
        self.lines.append("  " * self.depth + line)
        self.t += 1

    def open(self, line):
        self.emit(line)
        self.depth += 1
        return self.t

    def close(self, t0):
        self.depth -= 1
        self.emit("}")
        self.regions.append((t0, self.t))

    # -- element access ---------------------------------------------------------------------
    def at(self, v, i):
        """C expression of element `i` (an int or a C index expression) of real value `v`."""
        if v.lit is not None:
            return v.lit
        if v.tmp is not None:
            return v.tmp
        st = v.st
        base = st.name if st.name else f"{st.arena}[@{id(st)}@"
        idx = [str(v.off)] if v.off else []
        if v.doff:
            idx.append(v.doff)
        if not v.bcast and v.size > 1:
            idx.append(str(i))
        e = "+".join(idx) or "0"
        return f"{base}[{e}]" if st.name else f"{base}+{e}]"

    def loop(self, n, body, *vals):
        """`body(i)` (a C statement) for i < n, as one vectorisable loop (or a statement of
        the open fused loop)."""
        if self.fused is not None:
            if n != self.fused[0]:
                raise Unsupported("loop of another size inside a fused loop")
            for v in vals:
                self.touch(v)
            self.fused[2].append(body("i"))
            self.t += 1
            return
        if n == 1:
            self.emit(body("0"), *vals)
        else:
            self.emit(f"for (int i = 0; i < {n}; i++) {body('i')}", *vals)

    def begin_fused(self, n):
        self.fused = (n, [], [])
        self.fused_t0 = self.t
        self.t += 1

    def end_fused(self):
        n, decls, stmts = self.fused
        self.fused = None
        if stmts:
            pad = "  " * (self.depth + 1)
            self.lines.append("  " * self.depth + f"for (int i = 0; i < {n}; i++) {{")
            self.lines.extend(pad + d for d in decls)
            self.lines.extend(pad + s for s in stmts)
            self.lines.append("  " * self.depth + "}")
        self.t += 1
        # every storage read or written in the loop stays live to its end (a broadcast
        # operand is read in every iteration)
        self.regions.append((self.fused_t0, self.t))

    def copy(self, dst, src):
        if dst.cplx:
            src_re, src_im = (src.re, src.im) if src.cplx else (src, _lit(0.0, dst.re.dtype))
            self.copy(dst.re, src_re)
            self.copy(dst.im, src_im)
            return
        if src.cplx:
            src = src.re
        if src.st is dst.st and src.off == dst.off and src.doff == dst.doff and not src.bcast:
            return
        ctype = self.ctype(dst.dtype)
        self.loop(
            dst.size, lambda i: f"{self.at(dst, i)} = ({ctype})({self.at(src, i)});", dst, src
        )

    def copy_map(self, dst, src, index):
        """dst[k] = src[index[k]] (flat indices, numpy), as runs of contiguous loops."""
        if dst.cplx:
            self.copy_map(dst.re, src.re, index)
            self.copy_map(dst.im, src.im, index)
            return
        index = np.asarray(index, np.int64).ravel()
        k, n = 0, len(index)
        while k < n:
            j = k + 1
            if src.bcast or src.lit is not None:
                j = n
                stride = 0
            else:
                stride = 1 if j < n and index[j] == index[k] + 1 else 0
                while j < n and index[j] == index[j - 1] + stride:
                    j += 1
            base, ln = int(index[k]), j - k
            d = dataclasses.replace(dst, off=dst.off + k, shape=(ln,), bcast=False)
            s = (
                src
                if (src.bcast or src.lit is not None)
                else dataclasses.replace(
                    src, off=src.off + base, shape=(ln,) if stride else (), bcast=stride == 0
                )
            )
            self.copy(d, s)
            k = j


def _extreme_identity(dtype, low):
    """C literal of the identity of max (`low`) or min over `dtype`: ∓infinity for floats,
    the integer bounds for integers (converting an infinity to an integer is undefined)."""
    dtype = np.dtype(dtype)
    if dtype.kind == "f":
        return "(-INFINITY)" if low else "INFINITY"
    if dtype == np.bool_:
        return "0" if low else "1"
    info = np.iinfo(dtype)
    if low and info.min == -(2**63):
        return "INT64_MIN"  # its literal does not parse (-(9223372036854775808) overflows)
    if not low and info.max == 2**64 - 1:
        return "UINT64_MAX"
    return _c_literal(info.min if low else info.max, dtype)


def _lit(x, dtype):
    return _Val((), np.dtype(dtype), lit=_c_literal(x, dtype), litval=x)


def _view(v, shape, off=0):
    """`v` reinterpreted with another shape (row-major: reshape, squeeze, expand)."""
    if v.cplx:
        return dataclasses.replace(
            v, shape=tuple(shape), re=_view(v.re, shape, off), im=_view(v.im, shape, off)
        )
    if v.lit is not None or v.bcast:
        return dataclasses.replace(v, shape=tuple(shape))
    return dataclasses.replace(v, shape=tuple(shape), off=v.off + off)


def _flat_index(shape):
    return np.arange(math.prod(shape), dtype=np.int64).reshape(shape)


# -- translation of jaxpr equations ----------------------------------------------------------
_UNARY = {
    "neg": "(-{a})",
    "sqrt": "sqrt({a})",
    "rsqrt": "(1.0/sqrt({a}))",
    "exp": "exp({a})",
    "exp2": "exp2({a})",
    "log": "log({a})",
    "log1p": "log1p({a})",
    "expm1": "expm1({a})",
    "sin": "sin({a})",
    "cos": "cos({a})",
    "tan": "tan({a})",
    "asin": "asin({a})",
    "acos": "acos({a})",
    "atan": "atan({a})",
    "sinh": "sinh({a})",
    "cosh": "cosh({a})",
    "tanh": "tanh({a})",
    "erf": "erf({a})",
    "floor": "floor({a})",
    "ceil": "ceil({a})",
    "round": "round({a})",
    "is_finite": "(isfinite({a}) != 0)",
    "square": "(({a})*({a}))",
    "logistic": "(1.0/(1.0+exp(-({a}))))",
    "sign": "(({a}) > 0 ? 1.0 : (({a}) < 0 ? -1.0 : ({a})))",
    "cbrt": "cbrt({a})",
}
_BINARY = {
    "add": "({a} + {b})",
    "sub": "({a} - {b})",
    "mul": "({a} * {b})",
    "div": "({a} / {b})",
    "pow": "pow({a}, {b})",
    "atan2": "atan2({a}, {b})",
    "nextafter": "nextafter({a}, {b})",
    "gt": "({a} > {b})",
    "lt": "({a} < {b})",
    "ge": "({a} >= {b})",
    "le": "({a} <= {b})",
    "eq": "({a} == {b})",
    "ne": "({a} != {b})",
    "shift_left": "({a} << {b})",
    "shift_right_arithmetic": "({a} >> {b})",
}
_FLOAT_FN = re.compile(
    r"\b(sqrt|exp|exp2|log|log1p|expm1|sin|cos|tan|asin|acos|atan|sinh|cosh|tanh|erf|floor|"
    r"ceil|round|cbrt|pow|atan2|nextafter|fabs|fmod|copysign)\("
)


def _f32(expr):
    """Single-precision libm names and literals for a float32 expression."""
    expr = _FLOAT_FN.sub(lambda m: m.group(1) + "f(", expr)
    return expr.replace("1.0", "1.0f").replace("-1.0f", "-1.0f")


class _Ref:
    """A name of an inlined call's equation (one per inlining: a call's body may be
    inlined at several sites)."""

    __slots__ = ("aval",)

    def __init__(self, aval):
        self.aval = aval


class _Eqn:
    """An equation with renamed operands and results (`Translator._flatten`)."""

    __slots__ = ("primitive", "params", "invars", "outvars")

    def __init__(self, primitive, params, invars, outvars):
        self.primitive, self.params, self.invars, self.outvars = primitive, params, invars, outvars


class Translator:
    """Translates a closed jaxpr into the body of a C function over static shapes."""

    def __init__(self, prefix="", outline=None):
        self.g = _Gen()
        self.outline = outline or _OUTLINE_EQNS
        self.prefix = prefix  # of the C names of this translator's constants and functions
        self._functions = {}  # outlined calls: jaxpr -> C function name
        self._ctx = []  # (env, last_use, index of the current equation) per open jaxpr

    # values of jaxpr atoms
    def read(self, env, atom):
        if isinstance(atom, jcore.Literal):
            return self.constant(np.asarray(atom.val, dtype=atom.aval.dtype))
        return env[atom]

    def constant(self, x):
        x = np.asarray(x)
        if x.dtype in _COMPLEX:
            r = _COMPLEX[x.dtype]
            re_, im_ = self.constant(x.real.astype(r)), self.constant(x.imag.astype(r))
            return _Val(x.shape, x.dtype, re=re_, im=im_)
        if x.dtype not in _ARENAS:
            raise Unsupported(f"constant of dtype {x.dtype}")
        flat = x.ravel()
        if flat.size == 0 or np.all(flat == flat[0]) and not np.isnan(flat[0]) or flat.size == 1:
            v = _lit(flat[0] if flat.size else 0, x.dtype)
            return dataclasses.replace(v, shape=x.shape)
        name = f"{self.prefix}K{len(self.g.globals)}"
        ctype = self.g.ctype(x.dtype)
        body = ", ".join(_c_literal(e, x.dtype) for e in flat)
        self.g.globals.append(f"static const {ctype} {name}[{flat.size}] = {{{body}}};")
        st = _Storage("K", flat.size, name=name)
        return _Val(x.shape, x.dtype, st=st)

    def _flatten(self, eqns, env, sub):
        """`eqns` with small calls inlined (their equations, renamed), so that elementwise
        runs continue through jnp's helper functions; `sub` maps names to their values'
        atoms (a call's outputs to what its body returns)."""
        out = []
        for e in eqns:
            ins = [a if isinstance(a, jcore.Literal) else sub.get(a, a) for a in e.invars]
            name = e.primitive.name
            if name in ("jit", "pjit") and _size(e.params["jaxpr"].jaxpr) < self.outline:
                cj = e.params["jaxpr"]
                inner = {}
                for v, c in zip(cj.jaxpr.constvars, cj.consts):
                    r = _Ref(v.aval)
                    env[r] = c if isinstance(c, _Val) else self.constant(c)
                    inner[v] = r
                inner.update(zip(cj.jaxpr.invars, ins))
                out.extend(self._flatten(cj.jaxpr.eqns, env, inner))
                for ov, iv in zip(e.outvars, cj.jaxpr.outvars):
                    if not isinstance(ov, jcore.DropVar):
                        sub[ov] = iv if isinstance(iv, jcore.Literal) else inner.get(iv, iv)
                continue
            outs = []
            for v in e.outvars:
                if isinstance(v, jcore.DropVar) or sub.get("top"):
                    outs.append(v)
                else:
                    r = _Ref(v.aval)
                    sub[v] = r
                    outs.append(r)
            out.append(_Eqn(e.primitive, e.params, ins, outs))
        return out

    def jaxpr(self, jaxpr, consts, args, fresh=()):
        env = {}
        for v, c in zip(jaxpr.constvars, consts):
            env[v] = c if isinstance(c, _Val) else self.constant(c)
        for v, a in zip(jaxpr.invars, args):
            env[v] = a
        sub = {"top": True}
        eqns = self._flatten(jaxpr.eqns, env, sub)
        outvars = [a if isinstance(a, jcore.Literal) else sub.get(a, a) for a in jaxpr.outvars]
        last_use = {}
        for k, e in enumerate(eqns):
            for a in e.invars:
                if not isinstance(a, jcore.Literal):
                    last_use[a] = k
        for a in outvars:
            if not isinstance(a, jcore.Literal):
                last_use[a] = len(eqns)
        # Inputs of an inlined call or a branch are the caller's values: never overwritten.
        own = {jaxpr.invars[i] for i in fresh}
        ctx = [env, last_use, 0, (set(jaxpr.invars) | set(jaxpr.constvars)) - own]
        self._ctx.append(ctx)
        k = 0
        while k < len(eqns):
            ctx[2] = k
            n = _fusable(eqns[k])
            if not n:
                self._one(env, eqns[k])
                k += 1
                continue
            # A run of elementwise equations over `n` elements: one loop, values used only
            # inside the run kept in scalar temporaries.
            j = k
            while j < len(eqns) and _fusable(eqns[j]) == n:
                j += 1
            self.g.begin_fused(n)
            for m in range(k, j):
                local = {v for v in eqns[m].outvars if last_use.get(v, -1) < j}
                self._one(env, eqns[m], local)
            self.g.end_fused()
            k = j
        self._ctx.pop()
        return [self.read(env, a) for a in outvars]

    def _owned(self, atom, v):
        """Whether `v` (the value of jaxpr variable `atom`, an operand of the current
        equation) is a whole arena storage that nothing reads after this equation: an
        equation may then write its result into it (no copy)."""
        if isinstance(atom, jcore.Literal) or not self._ctx or v.cplx:
            return False
        env, last_use, k, borrowed = self._ctx[-1]
        st = v.st
        if (
            atom in borrowed
            or st is None
            or st.name is not None
            or v.off
            or v.doff
            or v.bcast
            or v.tmp is not None
            or v.size != st.size
            or last_use.get(atom, -1) > k
        ):
            return False
        # Any other live name for the storage forbids it.
        for other, val in env.items():
            if other is atom or last_use.get(other, -1) <= k:
                continue
            for part in (val.re, val.im) if val.cplx else (val,):
                if part.st is st:
                    return False
        return True

    def p_gather(self, ins, p, avals):
        op, idx = ins
        if op.cplx:
            raise Unsupported("complex gather")
        dn = p["dimension_numbers"]
        mode = str(p["mode"])
        slice_sizes = tuple(int(x) for x in p["slice_sizes"])
        out_shape = tuple(avals[0].shape)
        offset_dims = tuple(int(d) for d in dn.offset_dims)
        collapsed = {int(d) for d in dn.collapsed_slice_dims}
        start_map = tuple(int(d) for d in dn.start_index_map)
        op_batch = tuple(int(d) for d in dn.operand_batching_dims)
        idx_batch = tuple(int(d) for d in dn.start_indices_batching_dims)
        # the index vector is the last dimension of the indices (jnp's convention)
        idx_shape = tuple(idx.shape)
        nvec = idx_shape[-1] if idx_shape else 0
        if len(start_map) != nvec:
            raise Unsupported("gather form")
        window = [d for d in range(len(op.shape)) if d not in collapsed and d not in op_batch]
        g = self.g
        fill = "NAN" if np.dtype(avals[0].dtype).kind == "f" else "0"
        ctype = g.ctype(avals[0].dtype)
        idx_flat = _flat_index(idx_shape) if idx_shape else None
        if _lane_gather(op.shape, idx_shape, slice_sizes, out_shape):
            # One element per lane: a loop over the lanes (joins a fused run).
            out = g.new(out_shape, avals[0].dtype)

            def body(i):
                terms, checks = [], []
                for d in range(len(op.shape)):
                    stride = int(np.prod(op.shape[d + 1 :], dtype=np.int64))
                    if d in op_batch:
                        terms.append(f"({i})*{stride}")
                    elif d in start_map:
                        j = start_map.index(d)
                        e = g.at(idx, f"(({i})*{nvec}+{j})") if nvec > 1 else g.at(idx, i)
                        hi = op.shape[d] - slice_sizes[d]
                        if mode.endswith("FILL_OR_DROP"):
                            checks.append(f"(({e}) >= 0 && ({e}) <= {hi})")
                            terms.append(f"({e})*{stride}")
                        else:
                            terms.append(
                                f"(({e}) < 0 ? 0 : (({e}) > {hi} ? {hi} : ({e})))*{stride}"
                            )
                flat = dataclasses.replace(op, shape=(max(op.size, 2),))
                value = f"({ctype})({g.at(flat, '(' + '+'.join(terms or ['0']) + ')')})"
                if checks:
                    value = f"({' && '.join(checks)} ? {value} : ({ctype}){fill})"
                return f"{g.at(out, i)} = {value};"

            g.loop(out.size, body, out, op, idx)
            return [out]
        out = g.new(out_shape, avals[0].dtype, arena=True)
        lines = []
        for k, oi in enumerate(np.ndindex(*out_shape) if out_shape else [()]):
            bpos = [oi[d] for d in range(len(out_shape)) if d not in offset_dims]
            wpos = [oi[d] for d in offset_dims]
            flat, checks = self._element_index(
                op.shape, idx, idx_flat, bpos, wpos, window, op_batch, idx_batch, start_map,
                lambda d: slice_sizes[d], clip=not mode.endswith("FILL_OR_DROP"),
            )  # fmt: skip
            src = (
                g.at(dataclasses.replace(op, shape=(op.size,)), flat)
                if not (op.bcast or op.lit is not None)
                else g.at(op, 0)
            )
            value = f"({ctype})({src})"
            if checks:
                value = f"({' && '.join(checks)} ? {value} : ({ctype}){fill})"
            lines.append(f"{g.at(out, k)} = {value};")
        g.emit("{ " + " ".join(lines) + " }", out, op, idx)
        return [out]

    def _element_index(
        self, shape, idx, idx_flat, bpos, wpos, window, op_batch, idx_batch, starts, extent, clip
    ):
        """C expression of the flat operand index of one gathered or scattered element,
        and its bounds checks: batching dimensions from the lane position `bpos`, started
        dimensions from the index vector (clamped to fit `extent(d)` when `clip`, else
        checked), window offsets `wpos`."""
        terms, checks = [], []
        for d in range(len(shape)):
            stride = int(np.prod(shape[d + 1 :], dtype=np.int64))
            if d in op_batch:
                terms.append(str(bpos[idx_batch[op_batch.index(d)]] * stride))
                continue
            off = wpos[window.index(d)] if d in window else 0
            if d in starts:
                e = self.g.at(idx, int(idx_flat[tuple(bpos) + (starts.index(d),)]))
                hi = shape[d] - extent(d)
                if clip:
                    e = f"(({e}) < 0 ? 0 : (({e}) > {hi} ? {hi} : ({e})))"
                else:
                    checks.append(f"(({e}) >= 0 && ({e}) <= {hi})")
                terms.append(f"(({e}) + {off})*{stride}")
            elif off:
                terms.append(str(off * stride))
        return "(" + "+".join(terms or ["0"]) + ")", checks

    def p_scatter(self, ins, p, avals):
        if p.get("update_jaxpr") is not None:
            raise Unsupported("scatter with a combiner")
        op, idx, upd = ins
        if op.cplx or upd.cplx:
            raise Unsupported("complex scatter")
        dn = p["dimension_numbers"]
        mode = str(p["mode"])
        uw = tuple(int(d) for d in dn.update_window_dims)
        inserted = {int(d) for d in dn.inserted_window_dims}
        sdims = tuple(int(d) for d in dn.scatter_dims_to_operand_dims)
        op_batch = tuple(int(d) for d in dn.operand_batching_dims)
        idx_batch = tuple(int(d) for d in dn.scatter_indices_batching_dims)
        idx_shape = tuple(idx.shape)
        nvec = idx_shape[-1] if idx_shape else 0
        if len(sdims) != nvec:
            raise Unsupported("scatter form")
        g = self.g
        eqn_atoms = self._current_invars
        if self._owned(eqn_atoms[0], op):
            out = op
        else:
            out = g.new(op.shape, op.dtype, arena=True)
            g.copy(out, op)
        window = [d for d in range(len(op.shape)) if d not in inserted and d not in op_batch]
        upd_shape = tuple(upd.shape)
        idx_flat = _flat_index(idx_shape) if idx_shape else None
        ctype = g.ctype(op.dtype)
        lines = []
        for k, ui in enumerate(np.ndindex(*upd_shape) if upd_shape else [()]):
            bpos = [ui[d] for d in range(len(upd_shape)) if d not in uw]
            wpos = [ui[d] for d in uw]
            flat, checks = self._element_index(
                op.shape, idx, idx_flat, bpos, wpos, window, op_batch, idx_batch, sdims,
                lambda d: 1 if d in inserted else upd_shape[uw[window.index(d)]],
                clip=mode.endswith("CLIP"),
            )  # fmt: skip
            dst = g.at(dataclasses.replace(out, shape=(out.size,)), flat)
            stmt = f"{dst} = ({ctype})({g.at(upd, k)});"
            lines.append(f"if ({' && '.join(checks)}) {stmt}" if checks else stmt)
        g.emit("{ " + " ".join(lines) + " }", out, idx, upd)
        return [out]

    def _one(self, env, eqn, local=None):
        ins = [self.read(env, a) for a in eqn.invars]
        self._current_invars = eqn.invars
        outs = self.eqn(eqn, ins)
        for v, o in zip(eqn.outvars, outs):
            if isinstance(v, jcore.DropVar):
                continue
            if local is not None and v not in local and _has_tmp(o):
                stored = self.g.new(o.shape, o.dtype, arena=True)
                self.g.copy(stored, o)
                o = stored
            env[v] = o

    def closed(self, cj, args, fresh=()):
        """Translate `cj` on `args`; `fresh`: positions of arguments that are the loop's own
        storages (`_owned` may let an equation overwrite them)."""
        if isinstance(cj, jcore.ClosedJaxpr):
            return self.jaxpr(cj.jaxpr, cj.consts, args, fresh)
        return self.jaxpr(cj, [], args, fresh)

    # one equation
    def eqn(self, eqn, ins):
        name = eqn.primitive.name
        p = eqn.params
        avals = [v.aval for v in eqn.outvars]
        if name in _ELEMENTWISE and avals:
            # lax broadcasts size-1 dimensions of elementwise operands ((1, n) with (m, n))
            ins = [self._fit(a, tuple(avals[0].shape)) for a in ins]
        method = getattr(self, "p_" + name, None)
        if method is not None:
            return method(ins, p, avals)
        if name in _UNARY or name in _BINARY:
            return self.elementwise(name, ins, avals[0])
        raise Unsupported(f"primitive `{name}`")

    def _fit(self, v, shape):
        """`v` as an operand of an elementwise result of `shape` (numpy broadcasting)."""
        if v.size == math.prod(shape) or v.size == 1 or v.lit is not None or v.bcast:
            return v
        rank = len(shape)
        src = _flat_index(v.shape).reshape((1,) * (rank - len(v.shape)) + tuple(v.shape))
        out = self.g.new(shape, v.dtype, arena=True)
        self.g.copy_map(out, v, np.broadcast_to(src, shape))
        return out

    # -- calls: inlined, or one C function per large program (a right-hand side called by
    # every stage of a Runge–Kutta step would otherwise be repeated in the source) --
    def p_jit(self, ins, p, avals):
        cj = p["jaxpr"]
        if (
            _size(cj.jaxpr) < self.outline
            or any(v.cplx for v in ins)
            or any(np.dtype(a.dtype) in _COMPLEX for a in avals)
        ):
            return self.closed(cj, ins)
        return self._call(cj, ins, avals)

    def _call(self, cj, ins, avals):
        g = self.g
        key = id(cj)
        if key not in self._functions:
            name = f"{self.prefix}f{len(self._functions)}"
            sub = Translator(prefix=name + "_")  # inside: the default (fused, inlined)
            sub.g.bool_ctype = g.bool_ctype
            prologue, args = [], []
            for k, v in enumerate(cj.jaxpr.invars):
                dt, shape = np.dtype(v.aval.dtype), tuple(v.aval.shape)
                ct = sub.g.ctype(dt)
                prologue.append(f"const {ct} *a{k} = (const {ct} *)in[{k}];")
                args.append(_Val(shape, dt, st=_Storage("X", math.prod(shape) or 1, name=f"a{k}")))
            outs = sub.closed(cj, args)
            for k, (v, o) in enumerate(zip(cj.jaxpr.outvars, outs)):
                ct = sub.g.ctype(v.aval.dtype)
                sub.g.loop(
                    math.prod(v.aval.shape) or 1,
                    lambda i, k=k, o=o, ct=ct: (
                        f"(({ct}*)out[{k}])[{i}] = ({ct})({sub.g.at(o, i)});"
                    ),
                    o,
                )
            text, _ = _assemble(sub.g, f"static void {name}(const void **in, void **out)", prologue)
            g.globals.extend(sub.g.globals)
            g.globals.append(text)
            self._functions[key] = (name, cj)  # keeps `cj` alive: its id stays unique
        name = self._functions[key][0]
        ptrs, used = [], []
        for v in ins:
            if v.lit is not None or v.bcast or v.tmp is not None or v.st is None:
                m = g.new(v.shape, v.dtype, arena=True)
                g.copy(m, v)
                v = m
            used.append(v)
            ptrs.append(
                "(const void *)&" + g.at(dataclasses.replace(v, shape=(max(v.size, 2),)), 0)
            )
        outs = [g.new(tuple(a.shape), a.dtype, arena=True) for a in avals]
        optrs = [
            "(void *)&" + g.at(dataclasses.replace(o, shape=(max(o.size, 2),)), 0) for o in outs
        ]
        g.emit(
            f"{{ const void *fi[] = {{{', '.join(ptrs) or '0'}}}; "
            f"void *fo[] = {{{', '.join(optrs) or '0'}}}; {name}(fi, fo); }}",
            *used,
            *outs,
        )
        return outs

    p_pjit = p_jit
    p_closed_call = p_jit
    p_core_call = p_jit

    def p_checkpoint(self, ins, p, avals):
        return self.closed(p["jaxpr"], ins)

    p_remat = p_checkpoint
    p_remat2 = p_checkpoint

    def p_custom_jvp_call(self, ins, p, avals):
        return self.closed(p["call_jaxpr"], ins)

    def p_custom_vjp_call(self, ins, p, avals):
        return self.closed(p.get("call_jaxpr", p.get("fun_jaxpr")), ins)

    p_custom_vjp_call_jaxpr = p_custom_vjp_call

    # -- elementwise --
    def elementwise(self, name, ins, aval):
        g = self.g
        out_dtype = np.dtype(aval.dtype)
        if any(a.cplx for a in ins):
            return self.complex_op(name, ins, aval)
        out = g.new(aval.shape, out_dtype)
        in_dtype = ins[0].dtype
        if name in _UNARY:
            expr = _UNARY[name]
            if name == "neg" and in_dtype == np.bool_:
                raise Unsupported("neg of bool")
        else:
            expr = _BINARY[name]
        if in_dtype == np.float32:
            expr = _f32(expr)
        if in_dtype.kind in "iub" and name in ("sqrt", "exp", "log", "sin", "cos", "tanh"):
            raise Unsupported(f"{name} of {in_dtype}")
        ctype = self.g.ctype(out_dtype)

        def body(i):
            a = g.at(ins[0], i)
            b = g.at(ins[1], i) if len(ins) > 1 else None
            return f"{g.at(out, i)} = ({ctype}){expr.format(a=a, b=b)};"

        g.loop(out.size, body, out, *ins)
        return [out]

    def _expr(self, ins, aval, fmt):
        g = self.g
        out = g.new(aval.shape, aval.dtype)
        ctype = self.g.ctype(np.dtype(aval.dtype))
        f32 = np.dtype(aval.dtype) == np.float32
        fmt = _f32(fmt) if f32 else fmt

        def body(i):
            refs = [g.at(a, i) for a in ins]
            if "?" not in fmt:
                return f"{g.at(out, i)} = ({ctype}){fmt.format(*refs)};"
            # Conditional expressions on loaded values, not on array reads: the C compiler
            # then if-converts and vectorises them.
            loads, names = [], []
            for k, (a, r) in enumerate(zip(ins, refs)):
                if a.lit is None and a.tmp is None:
                    loads.append(f"{self.g.ctype(a.dtype)} a{k} = {r};")
                    names.append(f"a{k}")
                else:
                    names.append(r)
            return f"{{ {' '.join(loads)} {g.at(out, i)} = ({ctype}){fmt.format(*names)}; }}"

        g.loop(out.size, body, out, *ins)
        return out

    def p_max(self, ins, p, avals):
        if any(a.cplx for a in ins):
            raise Unsupported("complex max")
        if ins[0].dtype.kind == "f":  # NaN-propagating, as XLA
            return [
                self._expr(
                    ins,
                    avals[0],
                    "(({0}) != ({0}) ? ({0}) : (({1}) != ({1}) ? ({1}) : (({0}) > ({1}) ? ({0}) : ({1}))))",
                )
            ]
        return [self._expr(ins, avals[0], "(({0}) > ({1}) ? ({0}) : ({1}))")]

    def p_min(self, ins, p, avals):
        if any(a.cplx for a in ins):
            raise Unsupported("complex min")
        if ins[0].dtype.kind == "f":
            return [
                self._expr(
                    ins,
                    avals[0],
                    "(({0}) != ({0}) ? ({0}) : (({1}) != ({1}) ? ({1}) : (({0}) < ({1}) ? ({0}) : ({1}))))",
                )
            ]
        return [self._expr(ins, avals[0], "(({0}) < ({1}) ? ({0}) : ({1}))")]

    def p_abs(self, ins, p, avals):
        (a,) = ins
        if a.cplx:  # scaled hypotenuse: no overflow of re² + im²
            x, y = (
                self._expr([a.re], avals[0], "fabs({0})"),
                self._expr([a.im], avals[0], "fabs({0})"),
            )
            hi = self._expr([x, y], avals[0], "(({0}) > ({1}) || ({0}) != ({0}) ? ({0}) : ({1}))")
            lo = self._expr([x, y], avals[0], "(({0}) > ({1}) || ({0}) != ({0}) ? ({1}) : ({0}))")
            return [
                self._expr(
                    [hi, lo],
                    avals[0],
                    "(({0}) == 0 || isinf({0}) ? ({0}) : ({0}) * sqrt(1.0 + (({1})/({0}))*(({1})/({0}))))",
                )
            ]
        if a.dtype.kind == "f":
            return [self._expr([a], avals[0], "fabs({0})")]
        return [self._expr([a], avals[0], "(({0}) < 0 ? -({0}) : ({0}))")]

    def p_integer_pow(self, ins, p, avals):
        (a,) = ins
        y = int(p["y"])
        if y == 0:
            return [self.constant(np.ones(avals[0].shape, avals[0].dtype))]
        # square-and-multiply, as jax's lowering
        acc, base, n = None, a, abs(y)
        while n:
            if n & 1:
                acc = base if acc is None else self.mul(acc, base, avals[0])
            n >>= 1
            if n:
                base = self.mul(base, base, avals[0])
        if y < 0:
            one = self.constant(np.ones((), avals[0].dtype))
            acc = self.div(one, acc, avals[0])
        return [acc]

    def mul(self, a, b, aval):
        return self.elementwise("mul", [a, b], aval)[0]

    def div(self, a, b, aval):
        return self.elementwise("div", [a, b], aval)[0]

    def p_rem(self, ins, p, avals):
        if ins[0].dtype.kind == "f":
            return [self._expr(ins, avals[0], "fmod({0}, {1})")]
        return [self._expr(ins, avals[0], "(({0}) % ({1}))")]

    def p_clamp(self, ins, p, avals):
        lo, x, hi = ins
        m = self.p_max([x, lo], p, avals)[0]
        return self.p_min([m, hi], p, avals)

    def _logic(self, ins, avals, op):
        if avals[0].dtype == np.bool_:
            return [self._expr(ins, avals[0], "(({0}) " + op + " ({1}))")]
        return [self._expr(ins, avals[0], "(({0}) " + op + " ({1}))")]

    def p_and(self, ins, p, avals):
        return self._logic(ins, avals, "&")

    def p_or(self, ins, p, avals):
        return self._logic(ins, avals, "|")

    def p_xor(self, ins, p, avals):
        return self._logic(ins, avals, "^")

    def p_not(self, ins, p, avals):
        if avals[0].dtype == np.bool_:
            return [self._expr(ins, avals[0], "(!({0}))")]
        return [self._expr(ins, avals[0], "(~({0}))")]

    # Comparisons in lax's total order (`jnp.searchsorted`): NaN above everything, -0 < +0.
    # (A NaN with the sign bit set, below -inf in that order, is taken as NaN.)
    def _total(self, ins, avals, op):
        a, b = ins
        if a.dtype.kind in "iub":
            return [self._expr(ins, avals[0], "(({0}) " + op + " ({1}))")]
        # Integer keys of the bit patterns order floats as lax's total order does
        # (-NaN < -inf < ... < -0 < +0 < ... < +inf < +NaN), branch-free: vectorises.
        key = "jf_key64" if a.dtype == np.float64 else "jf_key32"
        return [self._expr(ins, avals[0], f"({key}({{0}}) {op} {key}({{1}}))")]

    def p_lt_to(self, ins, p, avals):
        return self._total(ins, avals, "<")

    def p_le_to(self, ins, p, avals):
        return self._total(ins, avals, "<=")

    def p_eq_to(self, ins, p, avals):
        return self._total(ins, avals, "==")

    def p_select_n(self, ins, p, avals):
        which, *cases = ins
        if len(cases) == 1:
            return [cases[0]]
        if any(c.cplx for c in cases):
            re_ = self.p_select_n(
                [which] + [self._re(c) for c in cases], p, [_real_aval(avals[0])]
            )[0]
            im_ = self.p_select_n(
                [which] + [self._im(c) for c in cases], p, [_real_aval(avals[0])]
            )[0]
            return [_Val(tuple(avals[0].shape), np.dtype(avals[0].dtype), re=re_, im=im_)]
        if len(cases) == 2:
            return [self._expr([which, cases[1], cases[0]], avals[0], "(({0}) ? ({1}) : ({2}))")]
        fmt = "({1})"
        for k in range(1, len(cases)):
            fmt = f"(({{0}}) == {k} ? ({{{k + 1}}}) : {fmt})"
        return [self._expr([which] + cases, avals[0], fmt)]

    def p_convert_element_type(self, ins, p, avals):
        (a,) = ins
        new = np.dtype(p["new_dtype"])
        if new == a.dtype:
            return [a]
        if new in _COMPLEX:
            if a.cplx:
                r = _real_aval_of(avals[0])
                return [_Val(a.shape, new, re=self._convert(a.re, r), im=self._convert(a.im, r))]
            r = _real_aval_of(avals[0])
            return [
                _Val(
                    a.shape,
                    new,
                    re=self._convert(a, r),
                    im=dataclasses.replace(self.constant(np.zeros((), r.dtype)), shape=a.shape),
                )
            ]
        if a.cplx:
            a = a.re
        return [self._convert(a, avals[0])]

    def _convert(self, a, aval):
        new = np.dtype(aval.dtype)
        if a.dtype == new:
            return a
        if a.lit is not None:
            return dataclasses.replace(
                _lit(np.asarray(a.litval).astype(new)[()], new), shape=a.shape
            )
        if new == np.bool_:
            return self._expr([a], aval, "(({0}) != 0)")
        return self._expr([a], aval, "({0})")

    def p_real(self, ins, p, avals):
        return [self._re(ins[0])]

    def p_imag(self, ins, p, avals):
        return [self._im(ins[0])]

    def _re(self, a):
        return a.re if a.cplx else a

    def _im(self, a):
        if a.cplx:
            return a.im
        return dataclasses.replace(self.constant(np.zeros((), a.dtype)), shape=a.shape)

    def p_complex(self, ins, p, avals):
        a, b = ins
        return [_Val(tuple(avals[0].shape), np.dtype(avals[0].dtype), re=a, im=b)]

    def p_conj(self, ins, p, avals):
        (a,) = ins
        r = _real_aval_of(avals[0])
        if not a.cplx:
            return [_Val(a.shape, np.dtype(avals[0].dtype), re=a, im=self._im(a))]
        return [_Val(a.shape, a.dtype, re=a.re, im=self._expr([a.im], r, "(-({0}))"))]

    def complex_op(self, name, ins, aval):
        r = _real_aval_of(aval) if np.dtype(aval.dtype) in _COMPLEX else aval
        # A complex value with an exactly zero imaginary part (a real promoted to complex)
        # is used as the real it is: x + 0i times z is x·z (XLA's full product adds 0·z
        # terms, which differ only where z is not finite; the sample is then flagged).
        ins = [x.re if x.cplx and _is_zero(x.im) else x for x in ins]
        a = ins[0]
        if not any(x.cplx for x in ins) and name in ("add", "sub", "mul", "div", "neg"):
            re_ = self.elementwise(name, ins, r)[0]
            return [_Val(tuple(aval.shape), np.dtype(aval.dtype), re=re_, im=self._im(re_))]
        if name in ("eq", "ne"):
            b = ins[1]
            e_re = self.elementwise(name, [self._re(a), self._re(b)], aval)[0]
            e_im = self.elementwise(name, [self._im(a), self._im(b)], aval)[0]
            return [self._logic([e_re, e_im], [aval], "&" if name == "eq" else "|")[0]]
        if name in ("add", "sub"):
            b = ins[1]
            re_ = self.elementwise(name, [self._re(a), self._re(b)], r)[0]
            if not b.cplx:
                im_ = a.im
            elif not a.cplx and name == "add":
                im_ = b.im
            else:
                im_ = self.elementwise(name, [self._im(a), self._im(b)], r)[0]
            return [_Val(tuple(aval.shape), np.dtype(aval.dtype), re=re_, im=im_)]
        if name == "neg":
            return [
                _Val(
                    tuple(aval.shape),
                    np.dtype(aval.dtype),
                    re=self.elementwise("neg", [self._re(a)], r)[0],
                    im=self.elementwise("neg", [self._im(a)], r)[0],
                )
            ]
        if name == "mul":
            b = ins[1]
            if not a.cplx or not b.cplx:  # real × complex
                c, z = (a, b) if not a.cplx else (b, a)
                return [
                    _Val(
                        tuple(aval.shape),
                        np.dtype(aval.dtype),
                        re=self.elementwise("mul", [c, z.re], r)[0],
                        im=self.elementwise("mul", [c, z.im], r)[0],
                    )
                ]
            re_ = self._expr([a.re, b.re, a.im, b.im], r, "(({0})*({1}) - ({2})*({3}))")
            im_ = self._expr([a.re, b.im, a.im, b.re], r, "(({0})*({1}) + ({2})*({3}))")
            return [_Val(tuple(aval.shape), np.dtype(aval.dtype), re=re_, im=im_)]
        if name == "div":
            b = ins[1]
            if not b.cplx:
                return [
                    _Val(
                        tuple(aval.shape),
                        np.dtype(aval.dtype),
                        re=self.elementwise("div", [self._re(a), b], r)[0],
                        im=self.elementwise("div", [self._im(a), b], r)[0],
                    )
                ]
            ar, ai = self._re(a), self._im(a)
            # Smith's algorithm (robust to overflow), as XLA's complex division
            big = self._expr([b.re, b.im], aval_bool(r), "(fabs({0}) >= fabs({1}))")
            rr = self._expr([big, b.re, b.im], r, "(({0}) ? ({2})/({1}) : ({1})/({2}))")
            den = self._expr(
                [big, b.re, b.im, rr], r, "(({0}) ? ({1}) + ({2})*({3}) : ({2}) + ({1})*({3}))"
            )
            re_ = self._expr(
                [big, ar, ai, rr, den],
                r,
                "(({0}) ? (({1}) + ({2})*({3}))/({4}) : (({1})*({3}) + ({2}))/({4}))",
            )
            im_ = self._expr(
                [big, ar, ai, rr, den],
                r,
                "(({0}) ? (({2}) - ({1})*({3}))/({4}) : (({2})*({3}) - ({1}))/({4}))",
            )
            return [_Val(tuple(aval.shape), np.dtype(aval.dtype), re=re_, im=im_)]
        if name == "exp":
            m = self._expr([a.re], r, "exp({0})")
            re_ = self._expr([m, a.im], r, "(({0})*cos({1}))")
            im_ = self._expr([m, a.im], r, "(({0})*sin({1}))")
            return [_Val(tuple(aval.shape), np.dtype(aval.dtype), re=re_, im=im_)]
        if name == "sqrt":  # principal branch: t = sqrt((|z| + |x|)/2)
            m = self.p_abs([a], {}, [r])[0]
            t = self._expr([m, a.re], r, "sqrt((({0}) + fabs({1})) * 0.5)")
            re_ = self._expr(
                [t, a.re, a.im],
                r,
                "(({0}) == 0 ? 0.0 : (({1}) >= 0 ? ({0}) : fabs({2}) / (2.0*({0}))))",
            )
            im_ = self._expr(
                [t, a.re, a.im],
                r,
                "(({0}) == 0 ? ({2}) : (({1}) >= 0 ? ({2}) / (2.0*({0})) : copysign({0}, {2})))",
            )
            return [_Val(tuple(aval.shape), np.dtype(aval.dtype), re=re_, im=im_)]
        raise Unsupported(f"complex `{name}`")

    # -- structure --
    def p_broadcast_in_dim(self, ins, p, avals):
        (a,) = ins
        shape = tuple(p["shape"])
        if a.size == 1:
            return [self._bcast(a, shape)]
        dims = p["broadcast_dimensions"]
        src = _flat_index(a.shape)
        idx = np.broadcast_to(
            src.reshape([a.shape[dims.index(k)] if k in dims else 1 for k in range(len(shape))]),
            shape,
        )
        if math.prod(shape) == a.size:
            return [_view(a, shape)]
        out = self.g.new(shape, avals[0].dtype)
        self.g.copy_map(out, a, idx)
        return [out]

    def _bcast(self, a, shape):
        if a.cplx:
            return dataclasses.replace(
                a, shape=shape, re=self._bcast(a.re, shape), im=self._bcast(a.im, shape)
            )
        if a.lit is not None:
            return dataclasses.replace(a, shape=shape)
        return dataclasses.replace(a, shape=shape, bcast=True)

    def p_reshape(self, ins, p, avals):
        if p.get("dimensions") is not None:
            raise Unsupported("reshape with dimensions")
        return [_view(ins[0], avals[0].shape)]

    def p_squeeze(self, ins, p, avals):
        return [_view(ins[0], avals[0].shape)]

    def p_expand_dims(self, ins, p, avals):
        return [_view(ins[0], avals[0].shape)]

    def p_copy(self, ins, p, avals):
        return [ins[0]]

    p_copy_p = p_copy

    def p_optimization_barrier(self, ins, p, avals):
        return list(ins)

    def p_slice(self, ins, p, avals):
        (a,) = ins
        strides = p["strides"] or (1,) * len(a.shape)
        idx = _flat_index(a.shape)[
            tuple(
                slice(s, e, k) for s, e, k in zip(p["start_indices"], p["limit_indices"], strides)
            )
        ].ravel()
        return [self._gathered(a, idx, avals[0])]

    def _gathered(self, a, idx, aval):
        idx = np.asarray(idx).ravel()
        shape = tuple(aval.shape)
        if a.bcast or a.lit is not None:
            return self._bcast(_view(a, ()), shape) if not a.cplx else self._bcast(a, shape)
        if len(idx) and np.all(np.diff(idx) == 1):
            return _view(a, shape, int(idx[0]))
        out = self.g.new(shape, aval.dtype)
        self.g.copy_map(out, a, idx)
        return out

    def p_transpose(self, ins, p, avals):
        (a,) = ins
        idx = _flat_index(a.shape).transpose(p["permutation"]).ravel()
        return [self._gathered(a, idx, avals[0])]

    def p_rev(self, ins, p, avals):
        (a,) = ins
        idx = np.flip(_flat_index(a.shape), axis=tuple(p["dimensions"])).ravel()
        return [self._gathered(a, idx, avals[0])]

    def p_concatenate(self, ins, p, avals):
        dim = p["dimension"]
        shape = tuple(avals[0].shape)
        out = self.g.new(shape, avals[0].dtype)
        start = 0
        whole = _flat_index(shape)
        for a in ins:
            n = a.shape[dim]
            sl = [slice(None)] * len(shape)
            sl[dim] = slice(start, start + n)
            dst_idx = whole[tuple(sl)].ravel()
            self._scatter(out, a, dst_idx)
            start += n
        return [out]

    def p_stack(self, ins, p, avals):
        axis = p["axis"]
        shape = tuple(avals[0].shape)
        out = self.g.new(shape, avals[0].dtype)
        whole = _flat_index(shape)
        for k, a in enumerate(ins):
            dst_idx = np.take(whole, k, axis=axis).ravel()
            self._scatter(out, a, dst_idx)
        return [out]

    def _scatter(self, out, a, dst_idx):
        """out[dst_idx[k]] = a[k]."""
        if out.cplx:
            ac = a if a.cplx else _Val(a.shape, out.dtype, re=a, im=self._im(a))
            self._scatter(out.re, ac.re, dst_idx)
            self._scatter(out.im, ac.im, dst_idx)
            return
        dst_idx = np.asarray(dst_idx).ravel()
        if np.all(np.diff(dst_idx) == 1):
            self.g.copy(
                _view(out, a.shape, int(dst_idx[0]))
                if a.shape
                else _view(out, (), int(dst_idx[0])),
                a,
            )
            return
        for k, d in enumerate(dst_idx):
            self.g.copy(_view(out, (), int(d)), self._gathered(a, [k], _Aval((), a.dtype)))

    def p_iota(self, ins, p, avals):
        shape = tuple(p["shape"])
        x = np.broadcast_to(
            np.arange(shape[p["dimension"]]).reshape(
                [-1 if k == p["dimension"] else 1 for k in range(len(shape))]
            ),
            shape,
        ).astype(p["dtype"])
        return [self.constant(x)]

    def _reduce(self, ins, p, avals, init, fmt):
        (a,) = ins
        axes = tuple(p["axes"])
        keep = [k for k in range(len(a.shape)) if k not in axes]
        idx = (
            _flat_index(a.shape).transpose(keep + list(axes)).reshape(math.prod(avals[0].shape), -1)
        )
        out = self.g.new(avals[0].shape, avals[0].dtype)
        ctype = self.g.ctype(avals[0].dtype)
        for k, row in enumerate(idx):
            dst = _view(out, (), k)
            src = [self._gathered(a, [j], _Aval((), a.dtype)) for j in row]
            # an accumulator, one statement per element (a nested expression would repeat
            # its operands)
            steps = " ".join(
                f"acc = ({ctype})" + fmt.format("acc", self.g.at(s, 0)) + ";" for s in src
            )
            self.g.emit(
                f"{{ {ctype} acc = {init}; {steps} {self.g.at(dst, 0)} = acc; }}", dst, *src
            )
        return [out]

    def p_reduce_or(self, ins, p, avals):
        return self._reduce(ins, p, avals, "0", "(({0}) | ({1}))")

    def p_reduce_and(self, ins, p, avals):
        return self._reduce(ins, p, avals, "1", "(({0}) & ({1}))")

    def p_reduce_sum(self, ins, p, avals):
        if ins[0].cplx:
            raise Unsupported("complex reduce_sum")
        return self._reduce(ins, p, avals, "0", "(({0}) + ({1}))")

    def p_reduce_max(self, ins, p, avals):
        if ins[0].cplx:
            raise Unsupported("complex reduce_max")
        return self._reduce(
            ins,
            p,
            avals,
            _extreme_identity(avals[0].dtype, low=True),
            "(({0}) != ({0}) ? ({0}) : (({1}) != ({1}) || ({1}) > ({0}) ? ({1}) : ({0})))",
        )

    def p_reduce_min(self, ins, p, avals):
        if ins[0].cplx:
            raise Unsupported("complex reduce_min")
        return self._reduce(
            ins,
            p,
            avals,
            _extreme_identity(avals[0].dtype, low=False),
            "(({0}) != ({0}) ? ({0}) : (({1}) != ({1}) || ({1}) < ({0}) ? ({1}) : ({0})))",
        )

    def p_argmax(self, ins, p, avals):
        return self._arg(ins, p, avals, ">")

    def p_argmin(self, ins, p, avals):
        return self._arg(ins, p, avals, "<")

    def _arg(self, ins, p, avals, op):
        (a,) = ins
        if a.cplx or len(p["axes"]) != 1:
            raise Unsupported("argmax form")
        axis = p["axes"][0]
        keep = [k for k in range(len(a.shape)) if k != axis]
        idx = _flat_index(a.shape).transpose(keep + [axis]).reshape(math.prod(avals[0].shape), -1)
        g = self.g
        out = g.new(avals[0].shape, avals[0].dtype)
        # first extreme (NaN counts as the extreme, first NaN wins), as XLA
        vt = g.ctype(a.dtype)
        for k, row in enumerate(idx):
            dst = _view(out, (), k)
            src = [self._gathered(a, [j], _Aval((), a.dtype)) for j in row]
            steps = []
            for j, s in enumerate(src[1:], 1):
                x = g.at(s, 0)
                cond = f"(({x}) {op} best)"
                if a.dtype.kind == "f":
                    cond = f"((({x}) != ({x}) && best == best) || {cond})"
                steps.append(f"if ({cond}) {{ best = {x}; arg = {j}; }}")
            expr = f"{{ {vt} best = {g.at(src[0], 0)}; int64_t arg = 0; {' '.join(steps)} {g.at(dst, 0)} = arg; }}"
            g.emit(expr, dst, *src)
        return [out]

    # -- control flow --
    def _carry(self, vals):
        """Fresh storages holding copies of `vals` (a loop's carry)."""
        out = []
        for v in vals:
            c = self.g.new(v.shape, v.dtype)
            self.g.copy(c, v)
            out.append(c)
        return out

    def _assign(self, dsts, srcs):
        """dsts[i] = srcs[i] all at once (a source may be another destination)."""
        owned = {id(_first_storage(d)) for d in dsts}
        staged = []
        for d, s in zip(dsts, srcs):
            fs = _first_storage(s)
            if fs is not None and id(fs) in owned and fs is not _first_storage(d):
                t = self.g.new(s.shape, s.dtype)
                self.g.copy(t, s)
                s = t
            staged.append(s)
        for d, s in zip(dsts, staged):
            self.g.copy(d, s)

    def p_scan(self, ins, p, avals):
        g = self.g
        nc, nk, length = p["num_consts"], p["num_carry"], p["length"]
        consts, init, xs = ins[:nc], ins[nc : nc + nk], ins[nc + nk :]
        carry = self._carry(init)
        ys_avals = avals[nk:]
        ys = [g.new(a.shape, a.dtype) for a in ys_avals]
        for y in ys:
            g.touch(y)
        g.n_loops += 1
        it = f"it{g.n_loops}"
        t0 = g.open(f"for (int64_t {it} = 0; {it} < {length}; {it}++) {{")
        pos = f"({length - 1} - {it})" if p["reverse"] else it
        x_slices = [self._slice_dyn(x, pos) for x in xs]
        fresh = range(len(consts), len(consts) + len(carry))
        outs = self.closed(p["jaxpr"], list(consts) + carry + x_slices, fresh)
        new_carry, y_vals = outs[:nk], outs[nk:]
        for y, v in zip(ys, y_vals):
            g.copy(self._slice_dyn(y, pos), v)
        self._assign(carry, new_carry)
        g.close(t0)
        return carry + ys

    def _slice_dyn(self, x, pos):
        shape = tuple(x.shape[1:])
        size = math.prod(shape)
        if x.cplx:
            return _Val(
                shape, x.dtype, re=self._slice_dyn(x.re, pos), im=self._slice_dyn(x.im, pos)
            )
        if x.bcast or x.lit is not None:
            return dataclasses.replace(x, shape=shape)
        d = f"({pos})*{size}" if size != 1 else f"({pos})"
        return dataclasses.replace(x, shape=shape, doff=f"{x.doff}+{d}" if x.doff else d)

    def p_while(self, ins, p, avals):
        g = self.g
        cn, bn = p["cond_nconsts"], p["body_nconsts"]
        cconsts, bconsts, init = ins[:cn], ins[cn : cn + bn], ins[cn + bn :]
        atoms = self._current_invars[cn + bn :]
        # An initial value nothing reads after the loop becomes the carry itself (a large
        # buffer carried through a nested loop is then never copied).
        carry = [
            v if self._owned(a, v) and not any(v.st is w.st for w in init if w is not v) else None
            for a, v in zip(atoms, init)
        ]
        copies = self._carry([v for v, c in zip(init, carry) if c is None])
        carry = [c if c is not None else copies.pop(0) for c in carry]
        t0 = g.open("for (;;) {")
        (pred,) = self.closed(p["cond_jaxpr"], list(cconsts) + carry)
        g.emit(f"if (!({g.at(pred, 0)})) break;", pred)
        fresh = range(len(bconsts), len(bconsts) + len(carry))
        outs = self.closed(p["body_jaxpr"], list(bconsts) + carry, fresh)
        self._assign(carry, outs)
        g.close(t0)
        return carry

    def p_cond(self, ins, p, avals):
        g = self.g
        index, *ops = ins
        branches = p["branches"]
        outs = [g.new(a.shape, a.dtype) for a in avals]
        for o in outs:
            g.touch(o)
        t0 = None
        for k, br in enumerate(branches):
            head = "if" if k == 0 else "} else if"
            if k == len(branches) - 1 and k > 0:
                line = "} else {"
            else:
                line = f"{head} (({g.at(index, 0)}) == {k}) {{" if len(branches) > 1 else "{"
            if k == 0:
                t0 = g.open(line)
                g.touch(index)
            else:
                g.depth -= 1
                g.emit(line, index)
                g.depth += 1
            res = self.closed(br, ops)
            for o, r in zip(outs, res):
                g.copy(o, r)
        g.close(t0)
        return outs


@dataclasses.dataclass
class _Aval:
    shape: tuple
    dtype: np.dtype


def _real_aval_of(aval):
    return _Aval(tuple(aval.shape), _COMPLEX[np.dtype(aval.dtype)])


def _real_aval(aval):
    return _real_aval_of(aval) if np.dtype(aval.dtype) in _COMPLEX else aval


def aval_bool(aval):
    return _Aval(tuple(aval.shape), np.dtype("bool"))


_FUSABLE = (
    set(_UNARY)
    | set(_BINARY)
    | {
        "max",
        "min",
        "abs",
        "integer_pow",
        "rem",
        "clamp",
        "and",
        "or",
        "xor",
        "not",
        "select_n",
        "convert_element_type",
        "real",
        "imag",
        "complex",
        "conj",
        "reshape",
        "squeeze",
        "expand_dims",
        "copy",
        "copy_p",
        "lt_to",
        "le_to",
        "eq_to",
    }
)


_ELEMENTWISE = _FUSABLE - {"reshape", "squeeze", "expand_dims", "copy", "copy_p"}


def _lane_gather(op_shape, idx_shape, slice_sizes, out_shape):
    """A gather of one element per lane (a table lookup under `vmap`): `(n, k)` indices,
    unit slices, `n` results, read from an operand larger than `n` (never a temporary of
    the fused run)."""
    n = math.prod(out_shape)
    return (
        len(idx_shape) == 2
        and idx_shape[0] == n
        and n > 1
        and math.prod(slice_sizes) == 1
        and math.prod(op_shape) > n
    )


def _fusable(eqn):
    """The element count of an elementwise equation that can join a fused loop, else 0."""
    if eqn.primitive.name == "gather":
        op, idx = eqn.invars
        n = math.prod(eqn.outvars[0].aval.shape)
        ok = _lane_gather(
            op.aval.shape, idx.aval.shape, eqn.params["slice_sizes"], eqn.outvars[0].aval.shape
        )
        return n if ok else 0
    if eqn.primitive.name == "broadcast_in_dim":
        # a stored scalar or a same-size operand is a view: no code, no break in the run
        (a,) = eqn.invars
        n = math.prod(eqn.outvars[0].aval.shape)
        return n if n > 1 and math.prod(a.aval.shape) in (1, n) else 0
    if eqn.primitive.name not in _FUSABLE:
        return 0
    sizes = {math.prod(v.aval.shape) for v in eqn.outvars}
    if len(sizes) != 1:
        return 0
    (n,) = sizes
    if n <= 1:
        return 0
    for a in eqn.invars:
        if math.prod(a.aval.shape) not in (1, n):
            return 0
    return n


def _is_zero(v):
    return v.lit is not None and not v.cplx and v.litval == 0


def _has_tmp(v):
    if v.cplx:
        return _has_tmp(v.re) or _has_tmp(v.im)
    return v.tmp is not None


def _first_storage(v):
    if v.cplx:
        return _first_storage(v.re)
    return v.st


def _assign_offsets(g):
    """Arena slots by liveness (first fit); values used inside a loop live to its end."""
    for st in g.storages:
        if st.first < 0:
            continue
        for t0, t1 in g.regions:
            if st.first < t0 <= st.last:
                st.last = max(st.last, t1)
    sizes = {}
    for arena in {st.arena for st in g.storages}:
        live = [st for st in g.storages if st.arena == arena and st.first >= 0 and st.name is None]
        live.sort(key=lambda s: s.first)
        active, free, top = [], [], 0
        for st in live:
            for a in [a for a in active if a.last < st.first]:
                active.remove(a)
                free.append((a.offset, -(-a.size // _ALIGN) * _ALIGN))
            need = -(-st.size // _ALIGN) * _ALIGN
            free.sort()
            for k, (off, sz) in enumerate(free):
                if sz >= need:
                    st.offset = off
                    free[k] = (off + need, sz - need)
                    if sz == need:
                        free.pop(k)
                    break
            else:
                st.offset = top
                top += need
            active.append(st)
            # merge adjacent free blocks
            free.sort()
            merged = []
            for off, sz in free:
                if merged and merged[-1][0] + merged[-1][1] == off:
                    merged[-1] = (merged[-1][0], merged[-1][1] + sz)
                else:
                    merged.append((off, sz))
            free = merged
        sizes[arena] = max(top, _ALIGN)
    return sizes


_STACK_BYTES = 1 << 20
_SIZEOF = {"double": 8, "float": 4, "uint8_t": 1, "int32_t": 4, "int64_t": 8, "uint32_t": 4}
_CTYPE_OF = {
    "D": "double",
    "F": "float",
    "B": "uint8_t",
    "I": "int32_t",
    "L": "int64_t",
    "U": "uint32_t",
}


_PRELUDE = [
    # total-order keys of floats (lt_to/le_to/eq_to)
    "static inline int64_t jf_key64(double x) { int64_t u; memcpy(&u, &x, 8);"
    " return u ^ ((u >> 63) & INT64_MAX); }",
    "static inline int32_t jf_key32(float x) { int32_t u; memcpy(&u, &x, 4);"
    " return u ^ ((u >> 31) & INT32_MAX); }",
]


def _size(jaxpr):
    """Equations of `jaxpr`, nested ones included."""
    n = 0
    for e in jaxpr.eqns:
        n += 1
        for v in e.params.values():
            for sub in v if isinstance(v, tuple | list) else (v,):
                if isinstance(sub, jcore.ClosedJaxpr):
                    n += _size(sub.jaxpr)
                elif isinstance(sub, jcore.Jaxpr):
                    n += _size(sub)
    return n


_OUTLINE_EQNS = 400  # a called program this large becomes a C function (default)


def _assemble(g, signature, prologue):
    """`signature { arenas; prologue; body }` of a translated program, and its arena bytes."""
    sizes = _assign_offsets(g)
    by_id = {str(id(st)): st for st in g.storages}
    body = "\n".join(g.lines)
    body = re.sub(r"@(\d+)@\+", lambda m: f"{by_id[m.group(1)].offset}+", body)
    ctypes_ = {a: g.bool_ctype if a == "B" else _CTYPE_OF[a] for a in sizes}
    total = sum(n * _SIZEOF[ctypes_[a]] for a, n in sizes.items())
    # Arenas beyond `_STACK_BYTES` (long histories) are per-thread statics, not stack arrays:
    # a thread's stack may be a few MiB.
    where = "static __thread " if total > _STACK_BYTES else ""
    decl = [
        f"  {where}{ctypes_[a]} {a}[{n}] __attribute__((aligned(64)));"
        for a, n in sorted(sizes.items())
    ]
    lines = [signature + " {", *decl, *["  " + s for s in prologue], body, "}"]
    return "\n".join(lines), total


def translate(closed_jaxpr, name="kernel", outline=None):
    """C source of `void name(const void **in, void **out)` computing `closed_jaxpr`.

    Inputs and outputs are flat row-major arrays of the jaxpr's avals (complex interleaved,
    as numpy), in order. Also defines `name_groups(g0, g1, in, in_stride, out, out_stride)`,
    which calls it for groups g0..g1-1, each argument advanced by its stride (bytes) per group.
    """
    tr = Translator(outline=outline)
    g = tr.g
    jaxpr = closed_jaxpr.jaxpr
    dtypes = {np.dtype(v.aval.dtype) for v in jaxpr.invars}
    wide = dtypes & {np.dtype("float64"), np.dtype("complex128")}
    g.bool_ctype = "int64_t" if wide else "int32_t"
    args = []
    for k, v in enumerate(jaxpr.invars):
        dt = np.dtype(v.aval.dtype)
        shape = tuple(v.aval.shape)
        if dt in _COMPLEX:
            val = g.new(shape, dt)
            ct = _CTYPE_OF[_ARENAS[_COMPLEX[dt]][0]]
            g.loop(
                val.size,
                lambda i, k=k, val=val, ct=ct: (
                    f"{{ {g.at(val.re, i)} = ((const {ct}*)in[{k}])[2*{i}]; "
                    f"{g.at(val.im, i)} = ((const {ct}*)in[{k}])[2*{i}+1]; }}"
                ),
                val,
            )
        else:
            if dt not in _ARENAS:
                raise Unsupported(f"input dtype {dt}")
            ct = _ARENAS[dt][1]
            st = _Storage("X", math.prod(shape) or 1, name=f"x{k}")
            g.globals_local = getattr(g, "globals_local", [])
            g.globals_local.append(f"const {ct} *x{k} = (const {ct} *)in[{k}];")
            val = _Val(shape, dt, st=st)
        args.append(val)
    outs = tr.closed(closed_jaxpr, args)
    for k, (v, o) in enumerate(zip(jaxpr.outvars, outs)):
        dt = np.dtype(v.aval.dtype)
        if dt in _COMPLEX:
            ct = _CTYPE_OF[_ARENAS[_COMPLEX[dt]][0]]
            g.loop(
                o.size,
                lambda i, k=k, o=o, ct=ct: (
                    f"{{ (({ct}*)out[{k}])[2*{i}] = {g.at(o.re, i)}; "
                    f"(({ct}*)out[{k}])[2*{i}+1] = {g.at(o.im, i)}; }}"
                ),
                o,
            )
        else:
            ct = _ARENAS[dt][1]
            size = math.prod(v.aval.shape) or 1
            g.loop(
                size,
                lambda i, k=k, o=o, ct=ct: f"(({ct}*)out[{k}])[{i}] = ({ct})({g.at(o, i)});",
                o,
            )
    text, total = _assemble(
        g, f"void {name}(const void **in, void **out)", getattr(g, "globals_local", [])
    )
    src = [
        "#include <math.h>",
        "#include <stdint.h>",
        "#include <string.h>",
        *_PRELUDE,
        *g.globals,
        text,
        "",
        f"void {name}_groups(int64_t g0, int64_t g1, const void **in, const int64_t *in_stride,",
        "                  int64_t n_in, void **out, const int64_t *out_stride, int64_t n_out) {",
        "  const void *pin[n_in]; void *pout[n_out];",
        "  for (int64_t g = g0; g < g1; g++) {",
        "    for (int64_t k = 0; k < n_in; k++) pin[k] = (const char *)in[k] + g * in_stride[k];",
        "    for (int64_t k = 0; k < n_out; k++) pout[k] = (char *)out[k] + g * out_stride[k];",
        f"    {name}(pin, pout);",
        "  }",
        "}",
    ]
    stats = {"lines": len(g.lines), "arena_bytes": total}
    return "\n".join(src) + "\n", stats
