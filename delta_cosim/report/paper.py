"""The paper's claims (PHYSICS.md §8) set against measured metrics, stated honestly.

Each claim becomes one row: what the paper says, what our numbers are, and whether it holds here by a
criterion written in the row. A claim about a controller that was not run says so, and one about a
controller that did not complete (diverged, failed, interrupted) is "not judged": a diverged run's
numbers say nothing about the paper's claims. Summaries show the table only for scenarios that ask
for it (``report: {paper_claims: true}``), since the claims are about the paper's own study.
"""
from __future__ import annotations

from typing import Any

from .style import role_of

#: The paper's ranking in total joint RMSE, best first.
PAPER_RANKING = ("pd-asmc", "pd-smc", "pid")

#: Torque the Table 1 robot needs physically on the flower, N·m (upper bound; PHYSICS.md §8).
PHYSICAL_TORQUE_BOUND = 10.0

CAVEATS = (
    "For the Table 1 masses the physically needed torques are well under "
    f"{PHYSICAL_TORQUE_BOUND:g} N·m, so the paper's torque levels (> 100 N·m for PID, ~15–20 N·m for "
    "the sliding-mode laws) are not what this robot needs to follow the flower.",
    "The paper does not report the switching gain K of PD-SMC and PD-ASMC (only PD-ASMC's boundary "
    "layer, tanh(S), i.e. φ = 1); the ranking of PD-SMC against PD-ASMC depends on it, so the gains "
    "used are listed in this summary.",
)


def wants_claims(scenario: dict | None) -> bool:
    """Whether the scenario asks for the paper-claims table (``report.paper_claims``)."""
    return bool(((scenario or {}).get("report") or {}).get("paper_claims"))


def by_role(metrics_by_controller: dict[str, dict]) -> dict[str, dict]:
    """The first measured controller of each paper role (by law, then name) -> its metrics.

    A controller that stopped before its second sample has no numbers to set against a claim
    (``compute_metrics`` leaves them None), so its claims read as not run.
    """
    roles: dict[str, dict] = {}
    for name, metrics in metrics_by_controller.items():
        role = role_of(metrics.get("law"), name)
        if role and role not in roles and metrics.get("joint") is not None:
            roles[role] = metrics
    return roles


def improvement_percent(ours: float, reference: float) -> float:
    """How much lower ``ours`` is than ``reference``, % (positive: ours is better)."""
    return 100.0 * (1.0 - ours / reference)


def ranking_holds(rmse_by_role: dict[str, float]) -> bool | None:
    """Whether total RMSE orders PD-ASMC < PD-SMC < PID; None when a role is missing."""
    if any(rmse_by_role.get(role) is None for role in PAPER_RANKING):
        return None
    values = [rmse_by_role[role] for role in PAPER_RANKING]
    return values[0] < values[1] < values[2]


def _get(metrics: dict | None, group: str, key: str) -> float | None:
    values = (metrics or {}).get(group) or {}
    return values.get(key)


def _verdict(flag: bool | None) -> str:
    return {True: "yes", False: "**no**", None: "n/a"}[flag]


def _unjudged(*metrics) -> str | None:
    """"not judged (…)" when one of the controllers a claim is about did not complete, else None."""
    stopped = [m["controller"] for m in metrics if m is not None and not m.get("complete", True)]
    return f"not judged ({' and '.join(stopped)} did not complete)" if stopped else None


def role_entries(metrics_by_controller: dict[str, dict]) -> dict[str, dict]:
    """The first controller of each paper role, measured or not (for "not judged")."""
    roles: dict[str, dict] = {}
    for name, metrics in metrics_by_controller.items():
        role = role_of(metrics.get("law"), name)
        if role and role not in roles:
            roles[role] = {"controller": name, **metrics}
    return roles


def _improvement_row(roles, better: str, worse: str, claimed: float, entries=None) -> tuple[str, str, str]:
    claim = f"{better.upper()} lowers total joint RMSE by ~{claimed:g}% vs {worse.upper()}"
    a, b = _get(roles.get(better), "joint", "rmse_total"), _get(roles.get(worse), "joint", "rmse_total")
    unjudged = _unjudged((entries or roles).get(better), (entries or roles).get(worse))
    if unjudged:
        return claim, "—" if a is None or b is None else f"{a:.3g} vs {b:.3g} rad", unjudged
    if a is None or b is None or b == 0:
        return claim, "not run", "n/a"
    ours = improvement_percent(a, b)
    # "Holds" asks for the same direction and a size within 10 points of the claim, said in the row.
    return (claim, f"{ours:.1f}% ({a:.3g} vs {b:.3g} rad)",
            f"direction {_verdict(ours > 0)}, size within ±10 points {_verdict(abs(ours - claimed) <= 10)}")


def _chatter(metrics) -> str:
    tv = _get(metrics, "chattering", "total_variation_total")
    hf = _get(metrics, "chattering", "hf_power_fraction")
    cutoff = (metrics or {}).get("cutoff_hz")
    hf_text = "n/a" if hf is None else f"{max(hf):.2%}"
    return f"TV(τ) {tv:.3g} N·m, power above {cutoff:g} Hz {hf_text}"


def claim_rows(metrics_by_controller: dict[str, dict]) -> list[tuple[str, str, str]]:
    """Rows (paper's claim, this run, holds here?) for every claim of PHYSICS.md §8, on the whole run,
    then the RMSE claims and the ranking again in each other metric window (the paper does not say
    over which part of the run its RMSE is taken)."""
    roles = by_role(metrics_by_controller)
    pid, smc, asmc = (roles.get(r) for r in ("pid", "pd-smc", "pd-asmc"))
    rows = _rmse_rows(metrics_by_controller, "")
    rows[2:2] = _role_rows(pid, smc, asmc)
    first = next(iter(metrics_by_controller.values()), {})
    for window, w in (first.get("windows") or {}).items():
        if window == "whole":
            continue
        view = {name: {**m["windows"][window], "controller": name, "law": m.get("law")}
                for name, m in metrics_by_controller.items()}
        rows += _rmse_rows(view, f" [window {window}, {w['t0_s']:g}–{w['t1_s']:g} s]")
    return rows


def _rmse_rows(metrics_by_controller: dict[str, dict], where: str) -> list[tuple[str, str, str]]:
    """The two RMSE-improvement claims and the ranking claim, on the metrics given."""
    roles, entries = by_role(metrics_by_controller), role_entries(metrics_by_controller)
    rows = [_improvement_row(roles, "pd-asmc", "pid", 95.0, entries),
            _improvement_row(roles, "pd-asmc", "pd-smc", 30.0, entries)]
    holds = ranking_holds({role: _get(m, "joint", "rmse_total") for role, m in roles.items()})
    rmse_of = {n: _get(m, "joint", "rmse_total") for n, m in metrics_by_controller.items()}
    order = sorted(rmse_of, key=lambda n: float("inf") if rmse_of[n] is None else rmse_of[n])  # unmeasured last
    unjudged = _unjudged(*(entries.get(r) for r in PAPER_RANKING))
    rows.append(("Ranking by total RMSE: PD-ASMC < PD-SMC < PID", " < ".join(order), unjudged or _verdict(holds)))
    return [(claim + where, ours, verdict) for claim, ours, verdict in rows]


def _role_rows(pid, smc, asmc) -> list[tuple[str, str, str]]:
    """The claims about one or two controllers' torque, error and chattering."""
    rows = []
    if pid:
        e_max, t_max = _get(pid, "joint", "max_abs_error_total"), _get(pid, "torque", "max_abs_total")
        rows.append(("PID joint error stays within 0.005 rad", f"max |e| = {e_max:.3g} rad",
                     _unjudged(pid) or _verdict(e_max <= 0.005)))
        rows.append(("PID torque exceeds 100 N·m", f"max |τ| = {t_max:.3g} N·m",
                     _unjudged(pid) or _verdict(t_max > 100.0)))
    else:
        rows += [("PID joint error stays within 0.005 rad", "not run", "n/a"),
                 ("PID torque exceeds 100 N·m", "not run", "n/a")]
    tv_smc, tv_asmc = _get(smc, "chattering", "total_variation_total"), _get(asmc, "chattering", "total_variation_total")
    if smc:
        t_max = _get(smc, "torque", "max_abs_total")
        rows.append(("PD-SMC torque within ±15 N·m", f"max |τ| = {t_max:.3g} N·m",
                     _unjudged(smc) or _verdict(t_max <= 15.0)))
        rows.append(("PD-SMC chatters strongly (more than PD-ASMC)", _chatter(smc),
                     "n/a (PD-ASMC not run)" if tv_asmc is None else _unjudged(smc, asmc) or
                     f"{_verdict(tv_smc > 2.0 * tv_asmc)} (criterion: TV over 2× PD-ASMC's)"))
    if asmc:
        t_max = _get(asmc, "torque", "max_abs_total")
        rows.append(("PD-ASMC torque ~20 N·m", f"max |τ| = {t_max:.3g} N·m",
                     _unjudged(asmc) or f"{_verdict(10.0 <= t_max <= 30.0)} (criterion: 10–30 N·m)"))
        rows.append(("PD-ASMC does not chatter", _chatter(asmc),
                     "n/a (PD-SMC not run)" if tv_smc is None else _unjudged(smc, asmc) or
                     f"{_verdict(tv_asmc < 0.5 * tv_smc)} (criterion: TV under half PD-SMC's)"))
    return rows


def gains_lines(metrics_by_controller: dict[str, dict]) -> list[str]:
    """One line per controller with its law, the gains it ran with (defaults included) and its start."""
    lines = []
    for name, m in metrics_by_controller.items():
        gains = m.get("gains") or {}
        text = ", ".join(f"{k} = {v:g}" if not isinstance(v, list) else f"{k} = ({', '.join(f'{x:g}' for x in v)})"
                         for k, v in gains.items()) or "none"
        start = m.get("start") or {}
        state = start.get("initial_state") or []
        preload = f", state z(0) = ({', '.join(f'{x:.4g}' for x in state)})" if any(state) else ""
        lines.append(f"- {name} ({m.get('law', '?')}): {text}; start {start.get('mode', 'zero')}{preload}")
    return lines


def gains_text(scenario: dict[str, Any] | None) -> list[str]:
    """One line per controller of the scenario with its law and gains as configured."""
    lines = []
    for entry in (scenario or {}).get("controllers", []) or []:
        if not isinstance(entry, dict):
            continue
        gains = entry.get("gains", {k: v for k, v in entry.items() if k not in ("name", "law")})
        text = ", ".join(f"{k} = {v}" for k, v in gains.items()) if isinstance(gains, dict) else str(gains)
        lines.append(f"- {entry.get('name', '?')} ({entry.get('law', '?')}): {text}")
    return lines
