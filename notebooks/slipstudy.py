"""Shared helpers of the study notebooks (``notebooks/*.ipynb``) and ``benchmarks/headline.py``.

Nothing here is part of the ``slipplan`` package: it is the glue the studies share, kept
in one place so that a notebook cell stays short and the headline script computes its
numbers exactly as notebook 04 does. What a user of slipplan would want too lives in
the package (``Problem.with_tracking``/``with_robot``/``with_plan``/``with_object``/
``with_friction_scale``, ``Problem.friction_budget``, ``Plan.load_speed_limit``/
``load_limited_share``, ``Run.intervals``/``progress_at``/``time_at``/``lap_metrics``,
``slipplan.plotting.shade_intervals``, ``slipplan.tracking.plotting.accel_panel``), and
the notebooks call it there.

- **Quick mode**: ``SLIPPLAN_NOTEBOOK_QUICK=1`` (set by ``tests/test_notebooks.py``) makes
  :func:`pick` return the smaller sweep grids; every cell still runs.
- **Problems**: :func:`bundled` loads every ``problems/*.toml``; all numbers (friction,
  object positions, servo, look-ahead) are read from the problem objects, never copied.
- **Studies**: the load's steady speed limit at the file's mu (:func:`limit_plan`), the
  look-ahead rule of notebook 02 (:func:`lookahead_rule`) and its cruise runs, and the
  planned-vs-greedy comparison of notebook 04 and the headline script
  (:func:`compare_courses`). (Notebook 03's greedy ramp read as an acceleration request
  is the package's ``greedy_ramp = "speed"``.)
- **Output**: a pandas-free markdown table (:func:`markdown_table`) and a few plotting
  helpers (matplotlib only).
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Iterable, Sequence
from functools import partial
from pathlib import Path

import numpy as np

import slipplan
from slipplan.sweep import run_metrics, sweep
from slipplan.tracking import tracked_plans

ROOT = Path(__file__).resolve().parents[1]
PROBLEM_DIR = ROOT / "problems"

#: Environment variable that shrinks the sweeps (the notebook test sets it).
QUICK_ENV = "SLIPPLAN_NOTEBOOK_QUICK"
QUICK = os.environ.get(QUICK_ENV, "").strip() not in ("", "0", "false", "False")


def pick(full, quick):
    """``quick`` in quick mode, else ``full`` (a sweep grid, a lap count, ...)."""
    return quick if QUICK else full


# ---------------------------------------------------------------------------
# Problems
# ---------------------------------------------------------------------------
def load(stem: str) -> slipplan.Problem:
    """``problems/<stem>.toml``."""
    return slipplan.load_problem(PROBLEM_DIR / f"{stem}.toml")


def bundled(closed: bool | None = None) -> dict[str, slipplan.Problem]:
    """Every bundled problem by file stem, sorted; ``closed`` filters by course type."""
    out = {}
    for path in sorted(PROBLEM_DIR.glob("*.toml")):
        problem = slipplan.load_problem(path)
        if closed is None or problem.course.closed == closed:
            out[path.stem] = problem
    return out


#: The bundled problems a quick-mode study runs where the full study runs every bundled
#: problem (:func:`study_problems`): the two open paper courses, slick (friction decides
#: the speed) and the cheapest to plan for the robot and to simulate.
QUICK_STEMS = ("paper_sec62", "paper_sine")


def study_problems(closed: bool | None = None) -> dict[str, slipplan.Problem]:
    """:func:`bundled`, or in quick mode only its problems in :data:`QUICK_STEMS`."""
    problems = bundled(closed)
    if QUICK:
        problems = {stem: p for stem, p in problems.items() if stem in QUICK_STEMS}
    return problems


def plans_of(problems: dict[str, slipplan.Problem], backend: str | None = None) -> dict:
    """``tracked_plans(p, backend=backend)`` of every problem by stem, in one sweep.

    A study that runs several ``plan`` runs of one problem whose plan does not change
    (``friction_scale`` only changes the simulated contacts, and the plan and the limiter
    keep the file's mu) passes these as ``plans=``, instead of planning for each run.
    """
    func = tracked_plans if backend is None else partial(tracked_plans, backend=backend)
    return dict(zip(problems, sweep(func, list(problems.values())), strict=True))


def simulate_case(case: tuple):
    """The run of a :func:`run_metrics` case ``(problem, controller, options)``.

    A ``plan`` case without ``plans`` returns ``(tracked plans, run)``: the plans it
    planned for the robot, for the study to reuse. A sweep over these cases runs the
    expensive planning in a worker, next to the other runs.
    """
    problem, controller, options = case
    if controller == "plan" and "plans" not in options:
        # the plans simulate() would make: for the problem with the run's settings
        plans = tracked_plans(problem.with_tracking(**options, controller=controller))
        return plans, slipplan.simulate(problem, controller, plans=plans, **options)
    return slipplan.simulate(problem, controller, **options)


def limit_plan(problem: slipplan.Problem) -> slipplan.Plan:
    """The TOPP-RA plan at the file's mu, without its ``[plan] friction_margin``.

    Its :meth:`~slipplan.Plan.load_speed_limit` is where the load allows which steady
    speed: the fastest at which some acceleration keeps every object in place.
    """
    return slipplan.plan(problem.with_plan(friction_margin=1.0), "toppra")


def admissible_speed(problem: slipplan.Problem, fraction: float = 0.85) -> float:
    """A cruise speed every point of the course admits, m/s.

    ``fraction`` of the lowest steady speed limit of the load (:func:`limit_plan`), or
    the robot's ``max_speed`` if that is lower.
    """
    limit = limit_plan(problem).load_speed_limit()
    return min(fraction * float(np.min(limit)), problem.robot.max_speed)


#: ``simulate`` keywords that clear the file's greedy ``stop_time``/``stop_distance``:
#: the greedy command then stops where the rest of the course needs it, so a faster ramp
#: still ends at the course's end.
NO_STOP = {"stop_time": None, "stop_distance": None}


# ---------------------------------------------------------------------------
# Notebook 02: the look-ahead rule
# ---------------------------------------------------------------------------
#: Floor L_f of the proposed look-ahead, m (the paper's L of Sec. 6.1).
RULE_FLOOR = 0.1
#: Share of the friction budget the guidance may spend on a curvature jump's yaw
#: acceleration.
RULE_JUMP_SHARE = 0.5


@dataclasses.dataclass(frozen=True)
class LookaheadRule:
    """``L(V) = floor + gain V^2`` (the package's ``lookahead`` and ``lookahead_gain``).

    Attributes
    ----------
    floor : float
        L_f, m.
    gain : float
        c, s^2/m: the larger of ``lag_gain`` and ``jump_gain``.
    lag_gain : float
        ``tau_e^2 / L_f`` with ``tau_e`` the servo time constant plus the control
        period: it makes ``L >= 2 V tau_e`` at every speed (AM-GM).
    jump_gain : float
        ``dkappa_jump max_i(r_i / mu_i) / (RULE_JUMP_SHARE g)``: the guidance spreads a
        curvature jump over about L of travel, so the yaw acceleration it commands at an
        object r_i from the axle midpoint, ``r_i V^2 dkappa_jump / L``, stays within
        ``RULE_JUMP_SHARE`` of that object's friction budget ``mu_i g``.
    tau_e : float
        s.
    jump : float
        Largest curvature jump of the course, 1/m (0 when curvature is continuous).
    """

    floor: float
    gain: float
    lag_gain: float
    jump_gain: float
    tau_e: float
    jump: float

    def __call__(self, v):
        """L at speed ``v`` (m/s), m."""
        return self.floor + self.gain * np.asarray(v, dtype=float) ** 2

    def options(self) -> dict:
        """The ``simulate`` keywords that apply the rule."""
        return {"lookahead": self.floor, "lookahead_gain": self.gain}


def lookahead_rule(problem: slipplan.Problem, floor: float = RULE_FLOOR) -> LookaheadRule:
    """The look-ahead rule of notebook 02 for ``problem`` (formula in the notebook)."""
    tracking = problem.tracking
    tau_e = tracking.servo_time_constant + tracking.control_period
    lag_gain = tau_e**2 / floor
    jump = max(
        (abs(j.kappa_after - j.kappa_before) for j in problem.course.curvature_jumps),
        default=0.0,
    )
    reach_per_mu = max(
        float(np.max(np.hypot(o.points[:, 0], o.points[:, 1]))) / o.mu_static
        for o in problem.objects
    )
    jump_gain = jump * reach_per_mu / (RULE_JUMP_SHARE * problem.g)
    return LookaheadRule(
        floor=floor,
        gain=max(lag_gain, jump_gain),
        lag_gain=lag_gain,
        jump_gain=jump_gain,
        tau_e=tau_e,
        jump=jump,
    )


#: Look-ahead policies compared in notebook 02: name -> (L0 [m], c [s^2/m]) or "rule".
LOOKAHEAD_POLICIES = {
    "L = 0.05 m": (0.05, 0.0),
    "L = 0.1 m": (0.1, 0.0),
    "L = 0.3 m": (0.3, 0.0),
    "paper 0.07 + 1.9 V^2": (0.07, 1.9),
    "rule": "rule",
}


def policy_options(problem: slipplan.Problem, policy) -> dict:
    """``simulate`` keywords of a look-ahead policy (see :data:`LOOKAHEAD_POLICIES`)."""
    if policy == "rule":
        return lookahead_rule(problem).options()
    base, gain = policy
    return {"lookahead": base, "lookahead_gain": gain}


def cruise_case(problem: slipplan.Problem, speed: float, options: dict) -> tuple:
    """A :func:`run_metrics` case: the greedy method capped at a constant ``speed`` (m/s).

    The ramp (and the stop) use half the load's friction budget; the limiter is on. On a
    closed course one lap is driven.
    """
    budget = problem.friction_budget
    opts = {"greedy_accel": 0.5 * budget, "greedy_decel": 0.5 * budget, **NO_STOP, **options}
    if problem.course.closed:
        opts["laps"] = 1
    return (problem.with_robot(max_speed=speed), "greedy", opts)


# ---------------------------------------------------------------------------
# Notebook 04 and the headline: planned vs greedy
# ---------------------------------------------------------------------------
#: dV_0d/dt of the greedy sweep as fractions of the load's friction budget mu_min g.
GREEDY_FRACTIONS_FULL = tuple(float(f) for f in np.geomspace(0.01, 1.0, 13))
GREEDY_FRACTIONS_QUICK = (0.1, 0.3, 1.0)
#: Bisection steps (in log dV_0d/dt) that refine the fastest slip-free greedy setting.
REFINE_STEPS_FULL = 3
REFINE_STEPS_QUICK = 1


def greedy_case(problem: slipplan.Problem, accel: float, plans=None) -> tuple:
    """A :func:`run_metrics` case: the greedy ramp ``accel`` (m/s^2) both up and down.

    The stop command brakes at the same rate (``greedy_decel = greedy_accel``) and starts
    where the rest of the course needs it (:data:`NO_STOP`).
    """
    options = {"greedy_accel": accel, "greedy_decel": accel, **NO_STOP}
    if plans is not None:
        options["plans"] = plans
    return (problem, "greedy", options)


def slip_free(record: dict) -> bool:
    """A completed run in which nothing slipped, fell off or tipped over (load intact)."""
    return (bool(record["completed"]) and record["slip_events"] == 0
            and not record["fell_off"] and bool(record.get("load_intact", True)))


def fastest_slip_free(records: Sequence[dict]) -> dict | None:
    """The slip-free record with the shortest completion time (None if there is none)."""
    good = [r for r in records if slip_free(r)]
    return min(good, key=lambda r: r["completion_time_s"]) if good else None


def _refine_step(studies: dict, steps_left: dict, n_jobs: int | None) -> bool:
    """One bisection step (geometric, between the fastest slip-free ramp and the next one
    up) on every course that still has one to do, all in one sweep; False when none did."""
    todo = []
    for stem, st in studies.items():
        best = fastest_slip_free(st["greedy"])
        if steps_left[stem] <= 0 or best is None:
            continue
        a_best = best["greedy_accel_mps2"]
        higher = sorted(r["greedy_accel_mps2"] for r in st["greedy"]
                        if r["greedy_accel_mps2"] > a_best)
        if not higher:
            continue
        todo.append((stem, math.sqrt(a_best * higher[0])))
        steps_left[stem] -= 1
    if not todo:
        return False
    cases = [greedy_case(studies[stem]["problem"], a, studies[stem]["plans"])
             for stem, a in todo]
    for (stem, a), rec in zip(todo, sweep(run_metrics, cases, n_jobs=n_jobs), strict=True):
        rec["greedy_accel_mps2"] = a
        studies[stem]["greedy"].append(rec)
    return True


def compare_courses(
    problems: dict[str, slipplan.Problem],
    fractions: Sequence[float],
    refine_steps: int = 0,
    casadi_plans: dict | None = None,
    n_jobs: int | None = None,
) -> dict[str, dict]:
    """Every run of the planned-vs-greedy study on every course, by stem.

    Each study is a dict with ``"plan_default"`` (metrics of the tracked plan of the
    ``[plan]`` backend), ``"plan_casadi"`` (None unless ``casadi_plans`` has plans for
    the course), ``"curvature"`` (metric records), ``"greedy"`` (records sorted by
    dV_0d/dt, each with ``greedy_accel_mps2``), ``"fastest_greedy"`` (the fastest
    slip-free greedy record, or None), ``"problem"`` and ``"plans"`` (the tracked plans).
    The tracked plans are planned in one sweep, all the runs in another, and the
    ``refine_steps`` bisection steps of the fastest slip-free greedy ramp one sweep each.
    """
    casadi_plans = casadi_plans or {}
    all_plans = plans_of(problems)
    cases, index = [], []
    for stem, problem in problems.items():
        plans = all_plans[stem]
        cases += [(problem, "plan", {"plans": plans}), (problem, "curvature", {"plans": plans})]
        index += [(stem, "plan_default", None), (stem, "curvature", None)]
        if casadi_plans.get(stem) is not None:
            cases.append((problem, "plan", {"plans": casadi_plans[stem]}))
            index.append((stem, "plan_casadi", None))
        for f in fractions:
            a = f * problem.friction_budget
            cases.append(greedy_case(problem, a, plans))
            index.append((stem, "greedy", a))
    studies = {stem: {"problem": p, "plans": all_plans[stem], "plan_casadi": None,
                      "greedy": []} for stem, p in problems.items()}
    for (stem, key, a), rec in zip(index, sweep(run_metrics, cases, n_jobs=n_jobs),
                                   strict=True):
        if key == "greedy":
            rec["greedy_accel_mps2"] = a
            studies[stem]["greedy"].append(rec)
        else:
            studies[stem][key] = rec
    steps_left = dict.fromkeys(problems, refine_steps)
    while _refine_step(studies, steps_left, n_jobs):
        pass
    for st in studies.values():
        st["greedy"].sort(key=lambda r: r["greedy_accel_mps2"])
        st["fastest_greedy"] = fastest_slip_free(st["greedy"])
    return studies


def compare_course(
    problem: slipplan.Problem,
    fractions: Sequence[float],
    refine_steps: int = 0,
    casadi_plans=None,
    n_jobs: int | None = None,
) -> dict:
    """:func:`compare_courses` of one course (``casadi_plans``: its CasADi-tracked plans)."""
    stem = problem.name
    return compare_courses({stem: problem}, fractions, refine_steps,
                           {stem: casadi_plans}, n_jobs)[stem]


def casadi_tracked_plans(problems: Iterable[slipplan.Problem], n_jobs: int = 1):
    """``tracked_plans(p, backend="casadi")`` for every problem.

    In this process by default, not in the sweep's workers: a CasADi/IPOPT solve on a
    fine grid (``waiter_tray``: about 300 MB) leaves its process that much larger, which
    loky's memory-leak check takes for a leak (a worker grown by 300 MB since its first
    task is replaced), in this sweep or in a later one that reuses the worker. ``sweep``
    silences joblib's "A worker stopped while some jobs were given to the executor"
    about it; run here, no worker has to be replaced.
    """
    return sweep(partial(tracked_plans, backend="casadi"), list(problems), n_jobs=n_jobs)


def time_saved(study: dict, key: str = "plan_default") -> tuple[float, float] | None:
    """Seconds and percent the tracked plan saves over the fastest slip-free greedy run."""
    best = study["fastest_greedy"]
    plan = study[key]
    if best is None or plan is None or not slip_free(plan):
        return None
    dt = best["completion_time_s"] - plan["completion_time_s"]
    return dt, 100.0 * dt / best["completion_time_s"]


# ---------------------------------------------------------------------------
# Output
# ---------------------------------------------------------------------------
def fmt(value, spec: str = ".2f", none: str = "-") -> str:
    """A number formatted with ``spec``, or ``none`` for None/NaN."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return none
    return format(value, spec)


def markdown_table(headers: Sequence[str], rows: Iterable[Sequence], align: str = "") -> str:
    """A markdown table; ``align`` has one letter per column (``l``, ``r``), default left."""
    rows = [[str(c) for c in row] for row in rows]
    align = align or "l" * len(headers)
    rule = ["---:" if a == "r" else "---" for a in align]
    lines = ["| " + " | ".join(headers) + " |", "| " + " | ".join(rule) + " |"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def show_markdown(text: str) -> None:
    """Display markdown in a notebook (print it elsewhere)."""
    try:
        from IPython import get_ipython
        from IPython.display import Markdown, display

        if get_ipython() is not None:
            display(Markdown(text))
            return
    except ImportError:  # pragma: no cover - IPython is there in a kernel
        pass
    print(text)


def plot_course(ax, problem: slipplan.Problem, samples: int = 800, **style) -> None:
    """The course centre line on ``ax`` (world frame, m)."""
    pts = problem.course.sample(samples)
    kw = {"color": "0.6", "lw": 3.0, "alpha": 0.6, "label": "course"}
    kw.update(style)
    ax.plot(pts.x, pts.y, **kw)


def patch_handle(label: str, color) -> object:
    """A plain legend entry for bars of ``color`` (immune to later hatching)."""
    from matplotlib.patches import Patch

    return Patch(facecolor=color, label=label)


def hatch_handle(label: str):
    """A legend entry for hatched (marked) bars."""
    from matplotlib.patches import Patch

    return Patch(facecolor="white", edgecolor="k", hatch="xx", label=label)


def label_axes(ax, title: str, xlabel: str, ylabel: str, legend: bool = True,
               extra_handles: Sequence = ()) -> None:
    """Title, axis labels (with units), a light grid and a legend (plus ``extra_handles``)."""
    ax.set_title(title)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    handles, _ = ax.get_legend_handles_labels()
    handles = list(handles) + list(extra_handles)
    if legend and handles:
        ax.legend(handles=handles, fontsize=8, loc="best")


def intervals_text(intervals, unit: str = "s", digits: int = 2) -> str:
    """``"9.85-10.38 s, 12.0-12.5 s"`` or ``"none"``."""
    if not intervals:
        return "none"
    parts = []
    for a, b in intervals:
        end = "end" if b is None else f"{b:.{digits}f}"
        parts.append(f"{a:.{digits}f}-{end} {unit}")
    return ", ".join(parts)
