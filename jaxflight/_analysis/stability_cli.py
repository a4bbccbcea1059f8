"""`jaxflight stability CASE.toml [--json]`: linear theory and critical roll rates of a case."""

import argparse
import json
import math

import jax
import numpy as np

from .critical import critical_roll_rates, frequency_ratio
from .linear_theory import linear_theory, yaw_of_repose

_PER_CAL = ("P", "M", "H", "T", "phi1", "phi2", "lambda1", "lambda2")


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the `stability` subcommand to an argparse `subparsers` object."""
    p = subparsers.add_parser(
        "stability",
        help="linear theory (P, M, H, T, s_g, s_d, rates) and critical roll rates of a case",
        description="Linear (tricyclic) theory of a case at its initial roll rate: Murphy's "
        "P, M, H, T, epicyclic rates and dampings, s_g, s_d, the yaw of repose, and the "
        "critical roll rates (resonance p = ω₁, (3ω₁+ω₂)/4, Magnus-critical spin, steady "
        "roll). With no CASE, the embedded Table 1 missile (6000 m ISA 1976 assumed).",
    )
    p.add_argument("case", nargs="?", help="case file (TOML); default: embedded Table 1 case")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.add_argument(
        "--roll-rate",
        type=float,
        default=None,
        help="evaluate at this roll rate p (rad/s) instead of the case's initial roll rate",
    )
    p.set_defaults(func=run)
    return p


def _num(x):
    """A JSON-safe float: NaN and inf become None."""
    v = float(np.asarray(x)) + 0.0  # no "-0"
    return v if math.isfinite(v) else None


@jax.jit
def _evaluate(params, pbar):
    # One compiled program instead of hundreds of eager dispatches.
    return linear_theory(params, pbar), yaw_of_repose(params, pbar), frequency_ratio(params, pbar)


def _theory(params, roll_rate) -> dict:
    lt, k4, ratio = _evaluate(params, params.pbar_of(roll_rate))
    k4 = complex(np.asarray(k4))
    out = {name: _num(getattr(lt, name)) for name in _PER_CAL}
    out.update(
        roll_rate=_num(lt.roll_rate),
        pbar=_num(lt.pbar),
        p_over_omega1=_num(ratio),
        omega1=_num(lt.omega1),
        omega2=_num(lt.omega2),
        sg=_num(lt.sg),
        sd=_num(lt.sd),
        sg_required=_num(lt.sg_required),
        lambda1_exact=_num(lt.lambda1_exact),
        lambda2_exact=_num(lt.lambda2_exact),
        phi1_exact=_num(lt.phi1_exact),
        phi2_exact=_num(lt.phi2_exact),
        gyroscopically_stable=bool(lt.gyroscopically_stable),
        dynamically_stable=bool(lt.dynamically_stable),
        yaw_of_repose=[_num(k4.real), _num(k4.imag)],
    )
    return out


def _check_yaw_roll_case(case, what: str) -> None:
    """Refuse a case that is not of the yaw–roll family (its linear theory is undefined)."""
    if hasattr(getattr(case, "config", None), "nondimensional"):
        return
    from .._models import MODELS, AbstractYawRollModel

    family = sorted(k for k, m in MODELS.items() if issubclass(m, AbstractYawRollModel))
    model = getattr(getattr(case, "run", None), "model", None)
    if hasattr(getattr(case, "initial", None), "elevation"):
        other = "`jaxflight trajectory`, `firing-table` or `aim`"
    elif model == "murphy_cubic":
        other = "`jaxflight circular` (its steady circular motions)"
    else:
        other = "`jaxflight simulate`"
    raise ValueError(
        f"{getattr(case, 'source', 'the case')}: {what} works on the linear theory of a "
        f"yaw–roll case ([flight] and [aero], model {', '.join(family)}); this case has model "
        f"{model!r}: use {other}."
    )


def stability_report(case, roll_rate: float | None = None) -> dict:
    """The `stability` report of a [`jaxflight.Case`][] as a JSON-ready dict.

    Linear theory at `roll_rate` (rad/s; default the case's initial roll rate) and, when
    the case has a stable steady roll different from it, again at the steady roll
    (`"at_steady_roll"`). Per-caliber quantities: P, M, H, T, phi1, phi2, lambda1,
    lambda2 (Murphy's formulas; `*_exact` the exact exponents); rad/s: omega1, omega2 and
    every roll rate. NaN (no such rate) is written as `null`.
    """
    _check_yaw_roll_case(case, "`jaxflight stability`")
    params = case.config.nondimensional()
    p0 = float(case.initial.roll_rate) if roll_rate is None else float(roll_rate)
    crit = jax.jit(critical_roll_rates)(params)
    report = {
        "case": case.source,
        "evaluated_at": "initial roll rate" if roll_rate is None else "--roll-rate",
    }
    report.update(_theory(params, p0))
    report.update(
        resonance_roll_rate=_num(crit.resonance),
        resonance_roll_rate_exact=_num(crit.resonance_exact),
        half_resonance_roll_rate=_num(crit.half_resonance),
        zero_spin_roll_rate=0.0,
        design_roll_rate_3w1=_num(crit.design_3w1),
        magnus_critical_roll_rate=_num(crit.magnus_critical),
        magnus_critical_roll_rate_exact=_num(crit.magnus_critical_exact),
        magnus_critical_mode=int(crit.magnus_mode),
        magnus_critical_p_over_omega1=_num(crit.magnus_ratio),
        steady_roll_rate=_num(crit.steady),
        steady_p_over_omega1=_num(crit.steady_ratio),
        speed=_num(params.speed),
        diameter=_num(params.diameter),
    )
    pss = report["steady_roll_rate"]
    if pss is not None and abs(pss - p0) > 1e-9 * max(abs(pss), 1.0):
        report["at_steady_roll"] = _theory(params, pss)
    return report


def _fmt(v, unit=""):
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    return f"{v:.6g}{unit}"


def _print_theory(t: dict, indent: str = "  ") -> None:
    rows = [
        ("P", t["P"], " /cal"),
        ("M", t["M"], " /cal²"),
        ("H", t["H"], " /cal"),
        ("T", t["T"], " /cal"),
        ("φ'₁ (nutation)", t["phi1"], " rad/cal"),
        ("φ'₂ (precession)", t["phi2"], " rad/cal"),
        ("λ₁", t["lambda1"], " /cal"),
        ("λ₂", t["lambda2"], " /cal"),
        ("λ₁, λ₂ exact", None, ""),
        ("ω₁", t["omega1"], " rad/s"),
        ("ω₂", t["omega2"], " rad/s"),
        ("s_g", t["sg"], ""),
        ("s_d", t["sd"], ""),
        ("s_g required", t["sg_required"], "  (1/(s_d(2 − s_d)))"),
        ("p/ω₁", t["p_over_omega1"], ""),
        ("gyro. stable", t["gyroscopically_stable"], ""),
        ("dyn. stable", t["dynamically_stable"], ""),
    ]
    for label, value, unit in rows:
        if label == "λ₁, λ₂ exact":
            text = f"{_fmt(t['lambda1_exact'])}, {_fmt(t['lambda2_exact'])} /cal"
        else:
            text = _fmt(value, unit)
        print(f"{indent}{label:<18} {text}")
    re, im = t["yaw_of_repose"]
    if re is None or im is None:
        text = "—"
    else:
        text = f"{_fmt(re)} {'+' if im >= 0 else '−'} {_fmt(abs(im))}i rad"
    print(f"{indent}{'yaw of repose K₄':<18} {text}")


def run(args) -> int:
    """Run `jaxflight stability`; prints a table (or JSON with `--json`). Returns 0."""
    from .._case import load_case, table1

    case = load_case(args.case) if args.case else table1()
    rate = getattr(args, "roll_rate", None)
    if rate is not None and not math.isfinite(rate):
        raise ValueError(f"--roll-rate must be a finite roll rate in rad/s, got {rate}.")
    report = stability_report(case, rate)
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    print(f"case               {report['case']}")
    print(
        f"evaluated at       p = {_fmt(report['roll_rate'], ' rad/s')} "
        f"({report['evaluated_at']}; p d/V = {_fmt(report['pbar'])}, V = {_fmt(report['speed'], ' m/s')})"
    )
    _print_theory(report)
    print("critical roll rates (rad/s at V₀; Murphy's undamped ω₁,₂)")
    crit = [
        ("zero spin", report["zero_spin_roll_rate"], ""),
        ("(3ω₁ + ω₂)/4", report["half_resonance_roll_rate"], ""),
        ("resonance p = ω₁", report["resonance_roll_rate"], ""),
        ("  (exact ω₁)", report["resonance_roll_rate_exact"], ""),
        ("design p = 3ω₁", report["design_roll_rate_3w1"], ""),
        (
            "Magnus-critical",
            report["magnus_critical_roll_rate"],
            f"  (mode {report['magnus_critical_mode']} unstable "
            f"{'above' if report['magnus_critical_mode'] == 1 else 'below'}; p/ω₁ = "
            f"{_fmt(report['magnus_critical_p_over_omega1'])})",
        ),
        (
            "steady roll p_ss",
            report["steady_roll_rate"],
            f"  (p/ω₁ = {_fmt(report['steady_p_over_omega1'])})",
        ),
    ]
    for label, value, extra in crit:
        print(f"  {label:<18} {_fmt(value)}{extra}")
    if report["resonance_roll_rate"] is None:
        print("  (no resonance: C_mα ≥ 0, the spin always exceeds ω₁)")
    if "at_steady_roll" in report:
        print(f"at the steady roll p_ss = {_fmt(report['steady_roll_rate'], ' rad/s')}")
        _print_theory(report["at_steady_roll"])
    return 0
