# %% [markdown]
# # 04 · Planned vs greedy: what the time-optimal plan buys
#
# The paper's online method is greedy: it ramps the speed up and relies on its limiter to
# hold the load, seeing the course only through the guidance circle. slipplan can instead
# plan the fastest slip-free speed profile for the whole course and track it online with
# the same guidance and limiter. This notebook compares, on **every bundled course**:
#
# - **the tracked plan**, planned for the robot that drives it (`tracked_plans`: the
#   servo's ripple and the path the guidance drives are budgeted where they act) with the
#   default backend and, independently, with CasADi/IPOPT;
# - **the greedy method** over a range of ramps dV_0d/dt, given as fractions of the load's
#   friction budget mu_min g (the stop command brakes at the same rate and starts where
#   the rest of the course needs it; limiter on, the file's epsilon);
# - **the curvature baseline** of pure-pursuit navigation stacks,
#   v <= sqrt(a_lat / |kappa_c|), with the load's friction budget as its limits.
#
# Every run uses the same closed-loop simulator (guidance, wheel servos, stick-slip load)
# and the file's guidance settings. The question: how much time does planning save at
# zero slip?
#
# Quick mode (`SLIPPLAN_NOTEBOOK_QUICK=1`, the test suite's) studies only the two open
# paper courses, on a coarser greedy grid, and skips the CasADi-tracked plans (their
# IPOPT solves take most of a full run); every cell still runs.

# %%
# Jupyter runs the kernel in notebooks/: slipstudy imports from there, and finds the
# problem files from its own location.
import time

import matplotlib.pyplot as plt
import numpy as np
import slipstudy as ss  # notebooks/slipstudy.py, the studies' shared helpers

print(f"repository: {ss.ROOT}; quick mode: {ss.QUICK}")

# %% [markdown]
# ## The runs
#
# The greedy grid is geometric; the fastest slip-free setting is then refined by a few
# bisection steps (geometric, between it and the next faster setting of the grid).

# %%
problems = ss.study_problems()
fractions = ss.pick(ss.GREEDY_FRACTIONS_FULL, ss.GREEDY_FRACTIONS_QUICK)
refine_steps = ss.pick(ss.REFINE_STEPS_FULL, ss.REFINE_STEPS_QUICK)
print(f"greedy dV_0d/dt = mu_min g x {', '.join(f'{f:.3g}' for f in fractions)}; "
      f"{refine_steps} refinement step(s)")

wall = time.perf_counter()
if ss.QUICK:
    casadi_plans = dict.fromkeys(problems)
else:
    casadi_plans = dict(zip(problems, ss.casadi_tracked_plans(problems.values()),
                            strict=True))
    print(f"CasADi plans: {time.perf_counter() - wall:.1f} s")
studies = ss.compare_courses(problems, fractions, refine_steps, casadi_plans)
print(f"all runs: {time.perf_counter() - wall:.1f} s")
BACKEND = next(iter(studies.values()))["plans"].first.backend  # the default backend
HAVE_CASADI = not ss.QUICK

# %%
for stem, study in studies.items():
    default, casadi = study["plan_default"], study["plan_casadi"]
    assert ss.slip_free(default), stem
    if HAVE_CASADI:
        assert ss.slip_free(casadi), stem
        gap = abs(default["completion_time_s"] / casadi["completion_time_s"] - 1)
        assert gap < 0.02, (stem, gap)
if HAVE_CASADI:
    print(f"both backends' ({BACKEND}, casadi) tracked plans complete every course without "
          f"slip, within 2 % of each other")
else:
    print(f"the {BACKEND} backend's tracked plans complete every course without slip "
          f"(quick mode: no CasADi-tracked plans)")

# %% [markdown]
# ## The comparison table
#
# One block per course: the two tracked plans, the fastest greedy setting that never
# slips, the fastest greedy setting of all (whatever it did to the load), and the
# curvature baseline. "vs plan" is relative to the default backend's tracked plan;
# "peak util." is the largest friction utilisation of any object (above 1 at a
# break-away).

# %%
def row(stem, label, rec, setting="-"):
    """One table row of a metrics record."""
    plan_time = studies[stem]["plan_default"]["completion_time_s"]
    done = rec["completed"]
    t = rec["completion_time_s"]
    return [
        stem, label, setting, "yes" if done else f"no ({rec['end']})",
        ss.fmt(t) if done else "-",
        f"{100 * (t / plan_time - 1):+.0f} %" if done else "-",
        rec["slip_events"], f"{1e3 * rec['slip_distance_m']:.0f}",
        f"{rec['max_friction_utilisation']:.2f}",
        f"{1e3 * rec['rms_cross_track_m']:.1f}", f"{1e3 * rec['max_cross_track_m']:.1f}",
    ]


def accel_label(rec, study):
    """A greedy ramp in m/s^2 and as a fraction of the load's friction budget."""
    a = rec["greedy_accel_mps2"]
    return f"{a:.3g} m/s^2 ({a / study['problem'].friction_budget:.2g} mu g)"


rows = []
for stem, study in studies.items():
    rows.append(row(stem, f"plan ({BACKEND})", study["plan_default"]))
    if HAVE_CASADI:
        rows.append(row(stem, "plan (CasADi)", study["plan_casadi"]))
    best = study["fastest_greedy"]
    if best is not None:
        rows.append(row(stem, "greedy, fastest slip-free", best, accel_label(best, study)))
    else:
        rows.append([stem, "greedy, fastest slip-free", "none in the range"] + ["-"] * 8)
    done = [r for r in study["greedy"] if r["completed"]]
    if done:
        fastest = min(done, key=lambda r: r["completion_time_s"])
        rows.append(row(stem, "greedy, fastest", fastest, accel_label(fastest, study)))
    rows.append(row(stem, "curvature baseline", study["curvature"]))
ss.show_markdown(ss.markdown_table(
    ["problem", "speed command", "dV_0d/dt", "completed", "time [s]", "vs plan", "slips",
     "slid [mm]", "peak util.", "rms xt [mm]", "max xt [mm]"], rows, "lllllrrrrrr"))

# %% [markdown]
# ## Completion time and slip against the greedy ramp

# %%
stems = list(studies)


def course_panels(row_height):
    """A figure with one panel per course (three a row, spare panels hidden).

    Returns the figure and, per course, ``(ax, stem, study, greedy records, their
    dV_0d/dt in m/s^2)``.
    """
    n_cols = 3
    n_rows = int(np.ceil(len(stems) / n_cols))
    fig, axes = plt.subplots(n_rows, n_cols, figsize=(15, row_height * n_rows),
                             layout="constrained", squeeze=False)
    for ax in list(axes.flat)[len(stems):]:
        ax.set_visible(False)
    panels = []
    for ax, stem in zip(axes.flat, stems, strict=False):
        greedy = studies[stem]["greedy"]
        accel = np.array([r["greedy_accel_mps2"] for r in greedy])
        panels.append((ax, stem, studies[stem], greedy, accel))
    return fig, panels


fig, panels = course_panels(4.2)
for ax, stem, study, greedy, accel in panels:
    t_done = np.array([r["completion_time_s"] if r["completed"] else np.nan for r in greedy])
    clean = np.array([ss.slip_free(r) for r in greedy])
    slipped = np.array([r["slip_events"] > 0 for r in greedy])
    ax.plot(accel, t_done, "-", color="0.6", lw=1.0)
    ax.plot(accel[clean], t_done[clean], "o", color="tab:blue", label="greedy, no slip")
    ax.plot(accel[slipped], t_done[slipped], "x", color="tab:red", ms=9, mew=2,
            label="greedy, load slipped")
    failed = ~np.array([r["completed"] for r in greedy])
    if failed.any():
        y_fail = np.nanmax(t_done) if np.isfinite(t_done).any() else 1.0
        ax.plot(accel[failed], np.full(failed.sum(), y_fail), "v", color="0.3", mfc="none",
                ms=8, label="greedy, not completed (drawn at the top)")
    ax.axhline(study["plan_default"]["completion_time_s"], color="tab:green", lw=1.5,
               label=f"tracked plan ({BACKEND})")
    if HAVE_CASADI:
        ax.axhline(study["plan_casadi"]["completion_time_s"], color="tab:olive", lw=1.0,
                   ls="--", label="tracked plan (CasADi)")
    curv = study["curvature"]
    if curv["completed"]:
        ax.axhline(curv["completion_time_s"], color="tab:purple", lw=1.0, ls=":",
                   label="curvature baseline" + (" (slips)" if curv["slip_events"] else ""))
    best = study["fastest_greedy"]
    if best is not None:
        ax.plot(best["greedy_accel_mps2"], best["completion_time_s"], "o", ms=13, mfc="none",
                mec="tab:blue", mew=1.5, label="fastest slip-free greedy")
    ax.set_xscale("log")
    ss.label_axes(ax, stem, "greedy ramp dV_0d/dt [m/s^2]", "completion time [s]")
fig.suptitle("Completion time of the greedy method against its ramp, with the tracked plans "
             "and the curvature baseline")
plt.show()

print("ramps steeper than the fastest slip-free one: slipped (of these, not completed) / "
      "slip-free but slower / not completed without a slip")
for stem, study in studies.items():
    best = study["fastest_greedy"]
    if best is None:
        continue
    steeper = [r for r in study["greedy"] if r["greedy_accel_mps2"] > best["greedy_accel_mps2"]]
    slipped = [r for r in steeper if r["slip_events"] > 0]
    stopped = [r for r in slipped if not r["completed"]]
    slower = [r for r in steeper if ss.slip_free(r)]
    print(f"  {stem:22s} {len(slipped)} ({len(stopped)}) / {len(slower)} / "
          f"{len(steeper) - len(slipped) - len(slower)}")

# %% [markdown]
# **Finding.** On every course the greedy method gets faster with a steeper ramp until the
# load starts to slip (red crosses); the fastest slip-free setting (circled) is still
# slower than the tracked plan wherever friction limits the speed, and close to it only
# where the robot's own speed and wheel limits bind (the table quantifies both). Steeper
# ramps than that slip, and some of them also stop away from the goal; only where the
# robot's own limits bind do steeper ramps stay slip-free, and they gain nothing (the
# printout counts each case per course).

# %%
fig, panels = course_panels(4.0)
for ax, stem, study, greedy, accel in panels:
    util = np.array([r["max_friction_utilisation"] for r in greedy])
    ax.plot(accel, util, "o-", color="tab:blue", label="greedy + limiter")
    ax.axhline(study["plan_default"]["max_friction_utilisation"], color="tab:green",
               label=f"tracked plan ({BACKEND})")
    ax.axhline(study["curvature"]["max_friction_utilisation"], color="tab:purple", ls=":",
               label="curvature baseline")
    ax.axhline(1.0, color="k", lw=0.8, ls="--", label="break-away (1)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ss.label_axes(ax, stem, "greedy ramp dV_0d/dt [m/s^2]", "peak friction utilisation [-]")
fig.suptitle("Peak friction utilisation of the load (1 = about to slip; above 1 it slipped)")
plt.show()

# %% [markdown]
# **Finding.** The tracked plan stays below 1 on every course, close to it where friction
# binds and the file asks for no extra margin; the greedy method crosses 1 once its ramp
# is steep enough, and on the slick paper problems its peak grows with the ramp to several
# times 1 (the paper problems have no tray edge: a block that slides further than
# `max_slip_distance` from its place counts as lost and is simulated no more). Where
# friction is ample, nobody comes near 1.

# %% [markdown]
# ## Time saved by planning, at zero slip

# %%
fig, (ax_t, ax_xt) = plt.subplots(1, 2, figsize=(14, 4.6), layout="constrained")
x_pos = np.arange(len(stems))
series = [
    (f"plan ({BACKEND})", lambda st: st["plan_default"], "tab:green"),
    ("plan (CasADi)", lambda st: st["plan_casadi"], "tab:olive"),
    ("greedy, fastest slip-free", lambda st: st["fastest_greedy"], "tab:blue"),
    ("curvature baseline", lambda st: st["curvature"], "tab:purple"),
]
if not HAVE_CASADI:
    del series[1]
width = 0.8 / len(series)
for k, (_name, get, color) in enumerate(series):
    ratio, xt, hatch = [], [], []
    for stem in stems:
        rec = get(studies[stem])
        plan_time = studies[stem]["plan_default"]["completion_time_s"]
        ok = rec is not None and rec["completed"]
        ratio.append(rec["completion_time_s"] / plan_time if ok else np.nan)
        xt.append(1e3 * rec["max_cross_track_m"] if rec is not None else np.nan)
        hatch.append(rec is not None and rec["slip_events"] > 0)
    offset = (k - (len(series) - 1) / 2) * width
    for ax, values in ((ax_t, ratio), (ax_xt, xt)):
        bars = ax.bar(x_pos + offset, values, width, color=color)
        for bar, slipped in zip(bars, hatch, strict=True):
            if slipped:
                bar.set_hatch("xx")
                bar.set_edgecolor("k")
for ax in (ax_t, ax_xt):
    ax.set_xticks(x_pos, stems, rotation=15)
ax_t.axhline(1.0, color="k", lw=0.8)
legend_handles = [ss.patch_handle(name, color) for name, _, color in series]
legend_handles.append(ss.hatch_handle("the load slipped"))
ss.label_axes(ax_t, "Completion time relative to the tracked plan", "bundled problem",
              f"completion time / tracked plan ({BACKEND}) [-]", extra_handles=legend_handles)
ax_xt.set_yscale("log")
ss.label_axes(ax_xt, "Tracking error", "bundled problem", "max cross-track error [mm] (log)",
              extra_handles=legend_handles)
plt.show()

# %%
headline = []
for stem, study in studies.items():
    saved = ss.time_saved(study)
    best = study["fastest_greedy"]
    headline.append([
        stem, f"{study['plan_default']['completion_time_s']:.2f}",
        ss.fmt((study["plan_casadi"] or {}).get("completion_time_s")),
        accel_label(best, study) if best else "none in the range",
        f"{best['completion_time_s']:.2f}" if best else "-",
        f"{saved[0]:.2f}" if saved else "-", f"{saved[1]:.0f} %" if saved else "-",
    ])
ss.show_markdown(ss.markdown_table(
    ["problem", f"plan {BACKEND} [s]", "plan CasADi [s]", "fastest slip-free greedy",
     "greedy time [s]", "saved [s]", "saved [%]"], headline, "lrrlrrr"))

# %%
print("courses by the time planning saves, with the share of the plan's time in which the "
      "load (not the robot) limits the speed:")
ranked = sorted(studies, key=lambda st: -(ss.time_saved(studies[st]) or (0.0, -1.0))[1])
for stem in ranked:
    saved = ss.time_saved(studies[stem])
    share = studies[stem]["plans"].first.load_limited_share
    print(f"  {stem:22s} saved {ss.fmt(saved[1] if saved else None, '.0f'):>4s} %   "
          f"load-limited {100 * share:3.0f} % of the plan")
for stem, study in studies.items():  # where the load sets the speed, planning saves time
    if study["plans"].first.load_limited_share >= 0.9:
        assert (ss.time_saved(study) or (-1.0, 0.0))[0] > 0, stem
beats = [st for st, study in studies.items() if (ss.time_saved(study) or (-1.0, 0.0))[0] >= 0]
print(f"the tracked plan is at least as fast as the best slip-free greedy ramp on "
      f"{len(beats)} of {len(studies)} courses")
faster = [st for st, study in studies.items() if study["curvature"]["completed"]
          and study["curvature"]["completion_time_s"] < study["plan_default"]["completion_time_s"]]
print(f"curvature baseline faster than the tracked plan on: {', '.join(faster) or 'none'}; "
      f"of these its load slipped on: "
      f"{', '.join(st for st in faster if studies[st]['curvature']['slip_events']) or 'none'}")

# %% [markdown]
# **Finding.** At zero slip, tracking the time-optimal plan beats or matches the best
# greedy ramp (the printout counts the courses). The saving follows how much of the course
# the load, rather than the robot's own speed and wheel limits, decides the speed (the
# ranking above): where friction rules, the greedy ramp must stay gentle enough for the
# worst bend everywhere, while the plan brakes only where a bend needs it; where the
# robot's limits rule, both end up at the same speed cap. The two backends agree (full mode). Where
# the curvature baseline is faster than the plan, its load slipped (printout and hatched
# bars): it adds tangential and lateral acceleration and ignores the yaw acceleration and
# where the objects stand. The right-hand chart shows the tracking errors; the round
# course's speed-scheduled look-ahead makes every controller cut its corners most. The
# same comparison, from `benchmarks/headline.py`, is in the README.
