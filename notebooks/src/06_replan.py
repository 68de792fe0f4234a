# %% [markdown]
# # 06 · Smooth and online: jerk-limited plans and replanning in the loop
#
# A time-optimal profile is bang-bang: its acceleration jumps, which a wheel servo cannot
# follow and which shakes a load. And a plan made once before departure cannot absorb a
# robot that falls behind or a tray that turns out more slippery than the file says.
# This notebook shows slipplan's two answers (issue 12) on a short corner with two cups,
# against the plain time-optimal plan:
#
# - **a jerk limit**, `[robot] max_jerk` (m/s^3, the path jerk da/dt), planned by the
#   native backend (the default);
# - **the `replan` controller**: every `[tracking] replan_period` (0.1 s) it plans the rest
#   of the course again from the measured place and speed (native kernel, a fraction of
#   a millisecond here), tracks that plan as the `plan` controller tracks its own,
#   lowers its friction estimate when a cup is seen to creep, and measures the wheel
#   servos' saturation from the wheel odometry.
#
# Shown: speed and acceleration against time for the plans and for the closed-loop runs
# (the servo's acceleration), the time each disturbance costs (the speed held; both
# servos saturated), a tray whose friction is 20 % lower than the file says, and one wet
# cup among dry ones.

# %%
import time

import matplotlib.pyplot as plt
import numpy as np
import slipstudy as ss  # notebooks/slipstudy.py, the studies' shared helpers

import slipplan
from slipplan.tracking import simulate, tracked_plans

print(f"repository: {ss.ROOT}; quick mode: {ss.QUICK}")
wall = time.perf_counter()

# %% [markdown]
# ## The course
#
# A 0.8 m straight, a clothoid into a 0.4 m arc, a clothoid out and a 0.8 m straight; two
# cups off the reference point (mu_static 0.12 and 0.15); the wheels may accelerate at
# 1 m/s^2, more than the cups' friction allows, so friction sets the start and the bend
# (`notebooks/replan_corner.toml`, the same corner as `tests/test_replan.py`).

# %%
CORNER = ss.ROOT / "notebooks" / "replan_corner.toml"
problem = slipplan.load_problem(CORNER)
MAX_JERK = 5.0  # m/s^3
jerky = problem.with_robot(max_jerk=MAX_JERK)
print(f"course {problem.course.length:.2f} m, friction budget mu_min g = "
      f"{problem.friction_budget:.2f} m/s^2, jerk limit {MAX_JERK} m/s^3")

# %% [markdown]
# ## The plans: bang-bang against jerk-limited
#
# Both plans are the native backend's (the default); a jerk limit is a constraint between
# stages, which it imposes by an elastic barrier method started from the jerk-free
# solution (CasADi, IPOPT from the same start, reaches the same optimum:
# `tests/test_jerk_native.py`).

# %%
t0 = time.perf_counter()
plain = slipplan.plan(problem)
t_plain = time.perf_counter() - t0
t0 = time.perf_counter()
smooth = slipplan.plan(jerky)
t_smooth = time.perf_counter() - t0
jerk = smooth.columns()["j_mps3"]
assert smooth.backend == "native" and np.nanmax(np.abs(jerk)) <= MAX_JERK * (1 + 1e-6)
assert smooth.traversal_time > plain.traversal_time
print(f"plain plan ({plain.backend}): {plain.traversal_time:.3f} s, planned in "
      f"{1e3 * t_plain:.0f} ms")
print(f"jerk-limited plan ({smooth.backend}): {smooth.traversal_time:.3f} s "
      f"(+{100 * (smooth.traversal_time / plain.traversal_time - 1):.1f} %), planned in "
      f"{t_smooth:.1f} s; peak |jerk| {np.nanmax(np.abs(jerk)):.3f} m/s^3")

# %%
fig, (ax_v, ax_a) = plt.subplots(2, 1, figsize=(10, 6), sharex=True, layout="constrained")
for p, label, color in ((plain, "plain (bang-bang)", "tab:blue"),
                        (smooth, f"jerk-limited, {MAX_JERK:g} m/s^3", "tab:orange")):
    ax_v.plot(p.t, p.v, color=color, label=label)
    ax_a.step(p.t, p.a, where="post", color=color, label=label)
ss.label_axes(ax_v, "The plans", "", "speed [m/s]")
ss.label_axes(ax_a, "", "time [s]", "path acceleration [m/s^2]")
plt.show()

# %% [markdown]
# ## In the loop: the servo's acceleration
#
# Two closed-loop runs (guidance, inverted wheel servos, stick-slip cups): the `plan`
# controller tracking the plain plan, and the `replan` controller. Both track plans made
# on the path the guidance drives (the default `plan_path = "driven"`). The servo's
# acceleration is the robot's speed change over each control period. (A jerk-limited plan
# is not tracked here; tracked on the course itself, `plan_path = "course"`, it slips, as
# the driven path's curvature is not the course's.)

# %%
t0 = time.perf_counter()
plans = tracked_plans(problem)
print(f"tracked plans: {time.perf_counter() - t0:.1f} s")
runs = {
    "plan": simulate(problem, "plan", plans=plans),
    "replan": simulate(problem, "replan", plans=plans),
}


def servo_accel(run):
    """The robot's mean acceleration over each control period, m/s^2."""
    return np.diff(run.v) / np.diff(run.t)


rows = []
for name, run in runs.items():
    m = run.metrics()
    acc = servo_accel(run)
    rows.append([name, ss.fmt(m["completion_time_s"]), m["slip_events"],
                 f"{np.max(np.abs(acc)):.2f}", f"{np.max(np.abs(np.diff(acc))) / 0.01:.0f}",
                 m["replan_calls"], ss.fmt(m["replan_time_median_s"] and
                                           1e3 * m["replan_time_median_s"], ".3f"),
                 ss.fmt(m["replan_time_max_s"] and 1e3 * m["replan_time_max_s"], ".3f")])
    assert ss.slip_free(m), name
ss.show_markdown(ss.markdown_table(
    ["run", "time [s]", "slips", "peak |accel| [m/s^2]", "peak |jerk| [m/s^3]",
     "replannings", "median [ms]", "max [ms]"], rows, "lrrrrrrr"))

# %%
fig, (ax_v, ax_a) = plt.subplots(2, 1, figsize=(10, 6), sharex=True, layout="constrained")
for (name, run), color in zip(runs.items(), ("tab:blue", "tab:green"), strict=True):
    ax_v.plot(run.t, run.v, color=color, label=name)
    ax_a.plot(run.t[1:], servo_accel(run), color=color, lw=1.0, label=name)
ss.label_axes(ax_v, "Closed-loop runs", "", "speed [m/s]")
ss.label_axes(ax_a, "", "time [s]", "servo acceleration [m/s^2]")
plt.show()

# %% [markdown]
# Undisturbed, `replan` drives what `plan` drives: its first profile is the tracked plan
# itself, and each replanning from where the robot is finds the same profile again. The
# servo follows the bang-bang profile's steps within a control period or two (the table's
# peak jerk), which is what the jerk limit of the plans above removes, for 5 % more time.
#
# ## Disturbances: the speed held for a second
#
# From `disturbance_time` for `disturbance_duration` (1 s) the speed command may not rise
# above the speed the robot had then (a person crossing, a slow vehicle ahead): the robot
# falls behind its plan. The loss is the completion time over the undisturbed run's.

# %%
starts = ss.pick([0.25, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0], [0.5, 1.5])
variants = {"plan": ("plan", {}), "replan": ("replan", {}),
            "replan, no learning": ("replan", {"replan_learn": False})}
base = {name: runs[c].metrics()["completion_time_s"] for name, (c, _) in variants.items()}
disturbed = {name: [simulate(problem, c, plans=plans, disturbance_time=t, **opts).metrics()
                    for t in starts] for name, (c, opts) in variants.items()}
rows = []
for k, t in enumerate(starts):
    row = [f"{t:g}"]
    for name in variants:
        m = disturbed[name][k]
        assert m["completed"] and m["load_intact"], (name, t)
        row += [ss.fmt(m["completion_time_s"] - base[name]),
                f"{m['slip_events']} / {1e3 * m['slip_distance_m']:.1f}"]
    rows.append(row)
headers = ["held from [s]"]
for name in variants:
    headers += [f"{name}: loss [s]", f"{name}: slips / slid [mm]"]
ss.show_markdown(ss.markdown_table(headers, rows, "r" * len(headers)))

fig, ax = plt.subplots(figsize=(9, 3.5), layout="constrained")
width = 0.25 * min(np.diff(starts)) if len(starts) > 1 else 0.2
for off, name, color in ((-1, "plan", "tab:blue"), (0, "replan", "tab:green"),
                         (1, "replan, no learning", "tab:olive")):
    loss = [m["completion_time_s"] - base[name] for m in disturbed[name]]
    ax.bar(np.array(starts) + off * width, loss, width, color=color, label=name)
ss.label_axes(ax, "Time lost to a 1 s hold (every load intact)", "disturbance starts at [s]",
              "loss [s]")
plt.show()

# %% [markdown]
# **Finding.** Held on the straight, the controllers lose the same time, to the control
# period: the `plan` controller reads its plan where the robot is and catches up no faster
# than the plan's own constraints allow, which is already the time-optimal recovery for a
# robot that is *slower* than its plan (below a time-optimal profile the fastest motion
# accelerates at the limit until it meets the profile), and that is what replanning finds
# too (the fastest profile from a state below a time-optimal plan never rises above it).
# Held in the bend exit, where a cup rides its friction limit *with* the plan's
# acceleration (the yaw acceleration of the falling curvature takes part of its demand),
# the hold takes that acceleration away at once and the cup creeps a little under both.
# That break-away comes at a demand above what `replan` believes the friction holds, so it
# is not taken for low friction: with or without learning, `replan` then drives as `plan`
# does.
#
# ## Disturbances: a servo that saturates
#
# With `disturbance_kind = "servo"` both wheel servos saturate at
# `disturbance_servo_accel` (0.2 m/s^2, a fifth of the file's 1 m/s^2) from
# `disturbance_time` for `disturbance_duration` (3 s here: into the braking for the bend),
# and the controllers are not told. `plan` keeps inverting the servo it was given and
# starts braking where its plan does; `replan` compares each period's wheel speeds
# (odometry) with what its commands should have produced and plans with the saturation it
# measures (`replan_servo_learn`, on by default).

# %%
fault = {"disturbance_time": 0.3, "disturbance_duration": 3.0, "disturbance_kind": "servo",
         "disturbance_servo_accel": 0.2}
saturated = {c: simulate(problem, c, plans=plans, **fault) for c in ("plan", "replan")}


def load_table(runs: dict, mm: str = ".1f") -> None:
    """Show each run's time, slips, distance slid and whether the load arrived."""
    rows = []
    for name, run in runs.items():
        m = run.metrics()
        rows.append([name, ss.fmt(m["completion_time_s"]), m["slip_events"],
                     f"{1e3 * m['slip_distance_m']:{mm}}", "yes" if m["load_intact"] else "NO"])
    ss.show_markdown(ss.markdown_table(
        ["run", "time [s]", "slips", "slid [mm]", "load intact"], rows, "lrrrr"))


load_table(saturated)
assert not saturated["plan"].metrics()["load_intact"]
assert ss.slip_free(saturated["replan"].metrics())

fig, (ax_v, ax_a) = plt.subplots(2, 1, figsize=(10, 6), sharex=True, layout="constrained")
for (name, run), color in zip(saturated.items(), ("tab:blue", "tab:green"), strict=True):
    ax_v.plot(run.t, run.v, color=color, label=name)
    ax_a.plot(run.t[1:], servo_accel(run), color=color, lw=1.0, label=name)
for ax in (ax_v, ax_a):
    ax.axvspan(0.3, 3.3, color="0.9", zorder=0)
ss.label_axes(ax_v, "Both servos saturated at 0.2 m/s^2 from 0.3 s to 3.3 s (shaded)", "",
              "speed [m/s]")
ss.label_axes(ax_a, "", "time [s]", "servo acceleration [m/s^2]")
plt.show()

# %% [markdown]
# **Finding.** A saturation that ends before the braking only slows the robot, and the two
# controllers tie as for the hold above. One that lasts into the braking for the bend is
# a different matter: `plan` brakes where its plan does, cannot brake at the rate that plan
# counted on, and enters the bend too fast, where the cups slide off. `replan` measures the
# saturation in the first saturated period (the wheels fall short of what its commands
# should have produced), plans its braking within it and arrives with the load, later than
# undisturbed: its braking starts earlier and is gentler. It raises its estimate again when
# its plans ask for the full estimated acceleration and get it. Assuming that a
# saturation lasts has a price: one that ends *during* the braking (1 s from 0.5 s) finds
# `replan` braking within it, earlier than it turns out to need, and `plan`, which gets
# its servos back in time, arrives 0.15 s earlier (README, "replan").
#
# ## A tray 20 % more slippery than the file says
#
# The true friction is `friction_scale = 0.8` of the file's. The plan for the file's
# friction loses a cup; a margin of 1.25 on mu plans for exactly the true friction (1/1.25
# = 0.8), which a robot cannot know in advance; `replan` learns it from the first creep
# (from the demand at which the cup broke away, an upper bound of the friction, less 5 %),
# or is told it at the start of the leg (`replan_friction_scale = 0.8`).

# %%
true = 0.8
margin = problem.with_tracking(plan_friction_margin=1.25)
slippery = {
    "plan, file's friction": simulate(problem, "plan", plans=plans, friction_scale=true),
    "plan, margin 1.25": simulate(margin, "plan", plans=tracked_plans(margin),
                                  friction_scale=true),
    "replan, learned": simulate(problem, "replan", plans=plans, friction_scale=true),
    "replan, told 0.8": simulate(problem, "replan", plans=plans, friction_scale=true,
                                 replan_friction_scale=true, replan_learn=False),
}
load_table(slippery)
assert not slippery["plan, file's friction"].metrics()["load_intact"]
assert slippery["replan, learned"].metrics()["load_intact"]

fig, ax = plt.subplots(figsize=(10, 3.5), layout="constrained")
for name, run in slippery.items():
    ax.plot(run.t, run.v, label=name)
ss.label_axes(ax, "Friction 20 % lower than the file says", "time [s]", "speed [m/s]")
plt.show()

# %% [markdown]
# **Finding.** Told the friction, `replan` is the margin's plan (the same problem). Learning
# it costs one creep at the start, a fraction of a millimetre for a few control periods
# (on the straight, easing off the acceleration stops it at once), and a little time: the
# estimate is the demand at which the cup broke away less 5 %, somewhat below the true
# friction. No margin chosen in advance does better than the one that happens to be
# exact, and no learner can (its estimate must stay at or below the true friction); what
# learning buys is not needing to know it. Learning only works this well where a creep can
# be stopped: inside a bend at speed the centripetal part cannot be shed quickly, and a cup
# that starts to creep there slides on (on this corner, a tray only 10 % more slippery
# first creeps in the bend, some 30 mm: the wheels' acceleration cap holds the cups'
# demand on the straight below 0.9 of the file's friction, so the straight cannot show it).

# %% [markdown]
# ## One wet glass: learning per object
#
# Often only one item is more slippery than the file says (a wet glass among dry cups):
# `friction_scale` then takes a table by object name. A blanket margin of 1.25 slows the
# robot wherever *any* cup binds; `replan_learn_scope = "object"` lowers only the creeping
# cup's estimate, and the other keeps its friction where it binds. (The default, `"load"`,
# takes a creep for a wet tray and lowers every estimate: safer when all are wet, since
# under `"object"` a cup that first creeps in a bend at speed slides on.)

# %%
wet = {"cup1": 0.8}
one_wet = {
    "plan, margin 1.25": simulate(margin, "plan", plans=tracked_plans(margin),
                                  friction_scale=wet),
    "replan, per load": simulate(problem, "replan", plans=plans, friction_scale=wet),
    "replan, per object": simulate(problem, "replan", plans=plans, friction_scale=wet,
                                   replan_learn_scope="object"),
}
load_table(one_wet, ".2f")
times = {name: run.metrics()["completion_time_s"] for name, run in one_wet.items()}
assert all(run.metrics()["load_intact"] for run in one_wet.values())
assert times["replan, per object"] < times["plan, margin 1.25"]
print(f"notebook run time: {time.perf_counter() - wall:.1f} s")

# %% [markdown]
# **Finding.** Per object, `replan` learns cup1's friction from its first creep (a few
# hundredths of a millimetre on the straight) and drives cup2's own limit elsewhere: it
# arrives before the blanket margin's plan, which plans cup2 at 0.8 of its friction too.
