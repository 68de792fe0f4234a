# %% [markdown]
# # 01 · The paper's Sec. 6.1: acceleration restriction on the sine course
#
# Mukono and Minami drive a two-wheel robot along a sine course with a loose block on
# top. The speed command is the **greedy ramp** V_0d = (dV_0d/dt) t; their online
# **limiter** (Eq. 25-29) clamps the commanded acceleration between the two
# accelerations at which the block would start to slip, dV/dt_max and dV/dt_min.
# Without the limiter the block slipped at 7.74 s (stop command at 8.0 s, Fig. 7a);
# with it, it did not (Fig. 7b-11b).
#
# This notebook redoes both runs in slipplan's closed-loop simulator (arc guidance,
# first-order wheel servos, a stick-slip block) on `problems/paper_sine.toml`, draws the
# counterparts of the paper's Figs. 7, 8, 9 and 11, and then asks what the paper did not
# show: what the limited greedy run does when it drives on.

# %%
# Jupyter runs the kernel in notebooks/: slipstudy imports from there, and finds the
# problem files from its own location.
import matplotlib.pyplot as plt
import numpy as np
import slipstudy as ss  # notebooks/slipstudy.py, the studies' shared helpers

import slipplan
from slipplan.plotting import shade_intervals
from slipplan.tracking.plotting import accel_panel
from slipplan.tracking.run import intervals

print(f"repository: {ss.ROOT}; quick mode: {ss.QUICK}")

# %% [markdown]
# ## The problem
#
# Everything below is read from the problem file: course, robot, the block's position and
# friction, and the paper's tracking settings (ramp, stop deceleration, look-ahead L,
# epsilon). The file explains where each number comes from.

# %%
problem = ss.load("paper_sine")
block = problem.objects[0]
tracking = problem.tracking
print(problem.summary())
print(f"block at {block.position} m (robot frame), mu_static {block.mu_static}, "
      f"mu_kinetic {block.mu_kinetic}: friction budget mu g = {problem.friction_budget:.3f} m/s^2")
print(f"greedy ramp dV_0d/dt = {tracking.greedy_accel} m/s^2, stop deceleration "
      f"{tracking.greedy_decel} m/s^2, look-ahead L = {tracking.lookahead} m "
      f"({tracking.guidance} guidance), epsilon = {tracking.epsilon} m/s^2")

# %% [markdown]
# ## The two runs of Fig. 7: unrestricted (a) and restricted (b)
#
# Both use the paper's stop command at 8.0 s (its "A"). The assertions check the paper's
# result: the unrestricted run slips shortly before the stop command (paper: 7.74 s), the
# restricted one never.

# %%
STOP_COMMAND_S = 8.0  # s, the paper's stop command of Sec. 6.1

unrestricted = slipplan.simulate(problem, "greedy", limiter=False, stop_time=STOP_COMMAND_S)
restricted = slipplan.simulate(problem, "greedy", limiter=True, stop_time=STOP_COMMAND_S)
runs = {"(a) unrestricted": unrestricted, "(b) restricted": restricted}
for name, run in runs.items():
    print(f"{name}: {run.summary()}")

first_slip_s = unrestricted.first_slip_time
assert first_slip_s is not None and 7.4 <= first_slip_s <= 8.0, first_slip_s
assert restricted.first_slip_time is None, restricted.slip_intervals
print(f"\nunrestricted: the block starts to slip at {first_slip_s:.2f} s (paper: 7.74 s)")

# %%
acting = restricted.intervals("limiter")
print(f"restricted: the limiter changed the command in {len(acting)} interval(s): "
      f"{ss.intervals_text(acting)}")
peak_b = restricted.metrics()["max_friction_utilisation"]
peak_a = unrestricted.metrics()["max_friction_utilisation"]
print(f"peak friction utilisation (1 = about to slip): restricted {peak_b:.3f}, "
      f"unrestricted {peak_a:.3f}")

# %% [markdown]
# ### Fig. 7 counterpart: translational velocity

# %%
fig, axes = plt.subplots(1, 2, figsize=(13, 4.2), sharey=True, layout="constrained")
for ax, (name, run) in zip(axes, runs.items(), strict=True):
    t_end = float(run.t[-1])
    ax.plot(run.t, run.v_desired, "--", color="0.5", lw=1.0, label="desired V_0d (ramp, stop)")
    ax.plot(run.t, run.v_command, color="tab:orange", lw=1.0, label="command after limiter")
    ax.plot(run.t, run.v, color="tab:blue", lw=1.8, label="speed V_0")
    ax.axvline(STOP_COMMAND_S, color="k", ls=":", lw=1.0, label="stop command")
    shade_intervals(ax, run.intervals("slip"), t_end, "tab:red", "block slips")
    shade_intervals(ax, run.intervals("limiter"), t_end, "tab:green", "limiter acts",
                    alpha=0.25)
    ss.label_axes(ax, f"{name}: translational velocity", "time t [s]", "speed [m/s]")
fig.suptitle("Fig. 7 counterpart: the greedy ramp with and without the acceleration restriction")
plt.show()

# %% [markdown]
# **Finding.** Both runs ramp up identically until the block's friction circle binds near
# the first crest. Without the restriction the speed keeps rising and the block slips
# (red) just before the stop command; with it, the limiter (green) holds the speed back
# while the curve needs it, so the restricted run is slightly slower there and nothing
# slips.

# %% [markdown]
# ### Fig. 8 counterpart: trajectories

# %%
fig, (ax_xy, ax_err) = plt.subplots(1, 2, figsize=(13, 4.2), layout="constrained")
ss.plot_course(ax_xy, problem)
styles = {"(a) unrestricted": ("tab:red", "-"), "(b) restricted": ("tab:blue", "--")}
for name, run in runs.items():
    color, ls = styles[name]
    ax_xy.plot(run.x, run.y, color=color, ls=ls, lw=1.3, label=name)
    ax_err.plot(run.x, 1e3 * run.cross_track, color=color, ls=ls, lw=1.3, label=name)
ax_xy.set_aspect("equal", adjustable="datalim")
ss.label_axes(ax_xy, "Trajectories of the robot (axle midpoint)", "x [m]", "y [m]")
ss.label_axes(ax_err, "Cross-track error along the course", "x [m]",
              "distance from the course [mm] (+ left)")
fig.suptitle("Fig. 8 counterpart: the restriction does not change the path")
plt.show()
for name, run in runs.items():
    m = run.metrics()
    print(f"{name}: cross-track rms {1e3 * m['rms_cross_track_m']:.2f} mm, "
          f"max {1e3 * m['max_cross_track_m']:.2f} mm")

# %% [markdown]
# **Finding.** The two trajectories lie on top of each other and on the course (the
# cross-track error stays at the millimetre level), as in the paper's Fig. 8: the limiter
# changes only the speed, never the guidance circle, so it does not change the path.

# %% [markdown]
# ### Fig. 9 counterpart: commanded acceleration against dV/dt_max and dV/dt_min
#
# The limiter's bounds are computed in every run, with the limiter on or off. The panel
# (slipplan's `accel_panel`, as in `Run.plot()`) clips them at twice the friction budget
# mu g; on a straight stretch they are about +-mu g, far from the ramp's small
# acceleration. Grey marks D < 0 (no acceleration avoids slip), red the block slipping.

# %%
fig, axes = plt.subplots(1, 2, figsize=(13, 4.4), sharey=True, layout="constrained")
for ax, (name, run) in zip(axes, runs.items(), strict=True):
    accel_panel(ax, run, shade=("d_negative", "slip"))
    ax.set_title(f"{name}: acceleration and the no-slip bounds")
fig.suptitle("Fig. 9 counterpart: the command crosses dV/dt_max only without the limiter")
plt.show()

# %%
exceed = unrestricted.accel_command > unrestricted.accel_max
t_exceed = float(unrestricted.t[np.argmax(exceed)]) if exceed.any() else None
print(f"unrestricted: the command first exceeds dV/dt_max at {ss.fmt(t_exceed)} s; "
      f"the block starts to slip at {first_slip_s:.2f} s; D < 0: "
      f"{ss.intervals_text(unrestricted.intervals('d_negative'))}")
margin_b = restricted.accel_max - restricted.accel_command
print(f"restricted: smallest dV/dt_max - command = {margin_b.min():.3f} m/s^2 "
      f"(epsilon = {tracking.epsilon} m/s^2)")

# %% [markdown]
# **Finding.** In (a) the constant ramp acceleration meets the falling dV/dt_max just
# before the block slips, which is the paper's reading of its Fig. 9(a); around the
# break-away the bounds collapse (D < 0, grey: at that speed no acceleration keeps the
# block in place; the printout gives both times). In (b) the
# command follows dV/dt_max down, about epsilon below it (Eq. 27), so the robot slows down
# in the curve and the block stays put.
#
# Eq. 27 keeps epsilon from *both* bounds. Where the band between them is narrow,
# dV/dt_min + epsilon can be positive: a braking request is then turned into an
# acceleration. The next cell measures whether that happened after the stop command
# (it shows in Fig. 7(b) as the speed rising again after 8 s).

# %%
after_stop = restricted.t >= STOP_COMMAND_S
forced_up = after_stop & (restricted.accel_request < 0) & (restricted.accel_command > 0)
dt_control = float(restricted.t[1] - restricted.t[0])
forced_text = ss.intervals_text(intervals(forced_up, restricted.t))
lowest_allowed = float(np.max((restricted.accel_min + tracking.epsilon)[after_stop]))
print(f"after the stop command the robot was made to accelerate for "
      f"{forced_up.sum() * dt_control:.2f} s ({forced_text}); largest dV/dt_min + epsilon "
      f"then: {lowest_allowed:+.3f} m/s^2")

# %% [markdown]
# ### Fig. 10 counterpart: a close-up of the restriction in (b)

# %%
t0, t1 = acting[0][0] - 0.5, acting[-1][1] + 0.5
window = (restricted.t >= t0) & (restricted.t <= t1)
upper = restricted.accel_max - tracking.epsilon  # the bounds of Eq. 27, m/s^2
lower = restricted.accel_min + tracking.epsilon
fig, ax = plt.subplots(figsize=(8, 3.6), layout="constrained")
for values, color, ls, label in (
    (restricted.accel_max, "tab:red", "-", "dV/dt_max"),
    (upper, "tab:red", ":", "dV/dt_max - epsilon"),
    (lower, "tab:purple", ":", "dV/dt_min + epsilon"),
    (restricted.accel_min, "tab:purple", "-", "dV/dt_min"),
):
    ax.plot(restricted.t[window], values[window], color=color, ls=ls, label=label)
ax.plot(restricted.t[window], restricted.accel_command[window], color="tab:blue", lw=1.5,
        label="commanded dV/dt")
ss.label_axes(ax, "Fig. 10 counterpart: (b) while the limiter acts", "time t [s]",
              "acceleration [m/s^2]")
plt.show()

acts, command = restricted.limiter_active, restricted.accel_command
where = {
    "on dV/dt_max - epsilon": acts & np.isclose(command, upper, rtol=0, atol=1e-9),
    "on dV/dt_min + epsilon": acts & np.isclose(command, lower, rtol=0, atol=1e-9),
    "midway between the bounds (band narrower than 2 epsilon)": acts & (lower > upper),
}
for name, mask in where.items():
    print(f"the command sits {name}: {ss.intervals_text(intervals(mask, restricted.t))}")

# %% [markdown]
# **Finding.** While the restriction acts the command sits on a bound of Eq. 27 (the
# printout gives when): on dV/dt_max - epsilon while the ramp asks for more than the
# curve allows; where the band between dV/dt_min and dV/dt_max is narrower than 2
# epsilon, Eq. 27 has no admissible value and the command is the band's midpoint; after
# the stop command, on dV/dt_min + epsilon, which holds the braking back. Outside these
# intervals the ramp's own acceleration is below the bound.

# %% [markdown]
# ### Fig. 11 counterpart: the block on the tray

# %%
fig, (ax_path, ax_t) = plt.subplots(1, 2, figsize=(13, 4.2), layout="constrained")
for name, run in runs.items():
    color, ls = styles[name]
    trace = run.objects[0]
    ax_path.plot(1e3 * trace.displacement_x, 1e3 * trace.displacement_y, color=color, ls=ls,
                 marker="." if name.startswith("(b)") else None, label=name)
    ax_t.plot(run.t, 1e3 * trace.displacement, color=color, ls=ls, label=name)
ax_path.set_aspect("equal", adjustable="datalim")
ss.label_axes(ax_path, "Path of the block relative to the robot",
              "displacement forward [mm]", "displacement left [mm]")
ss.label_axes(ax_t, "Distance of the block from where it stood", "time t [s]",
              "displacement [mm]")
fig.suptitle("Fig. 11 counterpart: slipping trajectories of the carried block")
plt.show()
for name, run in runs.items():
    dx, dy = run.objects[0].final_displacement
    print(f"{name}: final displacement ({1e3 * dx:.1f}, {1e3 * dy:.1f}) mm")

# %% [markdown]
# **Finding.** Without the restriction the block slides away from its place once it breaks
# away and stays displaced (printed above); with the restriction it does not move at all,
# the paper's Fig. 11(b).

# %% [markdown]
# ## Driving on: what the limiter cannot prevent
#
# The paper's restricted run drove on and began to stop at 15.5 s (its "B"). Here the
# limited greedy run drives on twice: with the stop command at 15.5 s, and with the
# default stop, which begins where the rest of the course needs it so the robot comes to
# rest at the course's end. The simulator's answer is printed, not assumed.

# %%
STOP_PAPER_B_S = 15.5  # s, the paper's restricted run began to stop here

continued = {
    "stop at 15.5 s": slipplan.simulate(problem, "greedy", limiter=True,
                                        stop_time=STOP_PAPER_B_S),
    "stop at the course end": slipplan.simulate(problem, "greedy", limiter=True),
}
for name, run in continued.items():
    s_stop = run.progress_at(STOP_PAPER_B_S)
    print(f"{name}: {run.summary()}")
    print(f"    at {STOP_PAPER_B_S} s the robot has driven {s_stop:.2f} m of the "
          f"{problem.course.length:.2f} m course")

# %% [markdown]
# The limiter of Eq. 25 sees the course only through the guidance circle of this control
# period: its curvature and that curvature's rate of change. It cannot brake for a bend it
# does not yet see, and when it does see it, braking competes for the same friction
# circle as the centripetal and yaw terms. A bend can be driven at its steady speed limit
# v_lim(s) (the planner's maximum-velocity curve: the fastest speed at which *some*
# acceleration keeps the block in place). If the ramp brings the robot into a bend faster
# than v_lim, no acceleration is slip-free any more: D < 0 in Eq. 25. The next cell
# compares the continued run's speed with v_lim and with the time-optimal plan, which
# brakes ahead of time.

# %%
run_on = continued["stop at the course end"]
limits = ss.limit_plan(problem)
s_lim, v_lim = limits.s, limits.load_speed_limit()
nominal_plan = slipplan.plan(problem)

fig, ax = plt.subplots(figsize=(11, 4.2), layout="constrained")
ax.plot(s_lim, v_lim, color="tab:red", ls="--", lw=1.2, label="steady speed limit v_lim(s)")
ax.plot(nominal_plan.s, nominal_plan.v, color="tab:green", lw=1.5, label="time-optimal plan")
ax.plot(run_on.s, run_on.v, color="tab:blue", lw=1.5, label="greedy + limiter, driving on")
ax.plot(unrestricted.s, unrestricted.v, color="0.5", lw=1.0, ls=":",
        label="greedy, no limiter, stop at 8 s")
for a, b in run_on.intervals("d_negative"):
    ax.axvspan(run_on.progress_at(a), run_on.progress_at(b), color="k", alpha=0.15, lw=0)
ax.plot([], [], color="k", alpha=0.15, lw=6, label="D < 0 (no slip-free acceleration)")
for a, _ in run_on.intervals("slip"):
    ax.axvline(run_on.progress_at(a), color="tab:red", lw=1.0)
ax.plot([], [], color="tab:red", lw=1.0, label="block starts to slip")
ax.set_ylim(0, 1.3 * float(np.max(nominal_plan.v)))
ss.label_axes(ax, "Speed along the course against the block's speed limit",
              "arc length s [m]", "speed [m/s]")
plt.show()

# %%
slips = run_on.intervals("slip")
if slips:
    t_slip = slips[0][0]
    s_slip = run_on.progress_at(t_slip)
    x_slip = float(np.interp(t_slip, run_on.t, run_on.x))
    v_slip = float(np.interp(t_slip, run_on.t, run_on.v))
    ahead = (s_lim >= s_slip - 0.2) & (s_lim <= s_slip + 0.4)
    v_bend = float(np.min(v_lim[ahead]))
    print(f"driving on, the block first slips at {t_slip:.2f} s, at s = {s_slip:.2f} m "
          f"(x = {x_slip:.2f} m), at {v_slip:.3f} m/s")
    print(f"the lowest steady speed limit of that bend is {v_bend:.3f} m/s: the ramp arrives "
          f"{100 * (v_slip / v_bend - 1):+.0f} % above it")
    bend = (nominal_plan.s >= s_slip - 0.6) & (nominal_plan.s <= s_slip)
    s_brake = float(nominal_plan.s[bend][np.argmax(nominal_plan.v[bend])])
    bound_then = float(np.interp(run_on.time_at(s_brake), run_on.t, run_on.accel_max))
    print(f"the plan starts braking for it at s = {s_brake:.2f} m, "
          f"{s_slip - s_brake:.2f} m before; there the limiter still allowed "
          f"dV/dt up to {bound_then:+.3f} m/s^2 (look-ahead L = {tracking.lookahead} m)")
else:
    print("driving on, the limited greedy run did not slip on this course")

# %% [markdown]
# **Finding.** Whether the no-preview limiter keeps the block in place is decided by the
# speed at which the ramp reaches each bend, not by the limiter. Where that speed is below
# the bend's steady limit (the first crest at the paper's 8 s) the limiter restricts the
# acceleration and the block stays; where the ramp arrives above it, the printout says
# how far above, the bound dV/dt_max is still positive where a time-optimal plan already
# brakes, and by the time the guidance circle tightens, D < 0 and the block slips with
# the limiter on. Preventing that needs a preview of at least the braking distance, which
# is what tracking a plan provides (notebook 04).

# %% [markdown]
# ## Is there a set-up in which both of the paper's runs hold?
#
# The paper reports both: the unrestricted run slips at about 7.7 s, and the restricted
# one drives on without slipping until its stop command at 15.5 s. With the file's
# numbers the second does not hold here (above). The paper gives neither the course's
# numbers, nor the block's place, nor its friction, so all five are ours to choose:
# `benchmarks/fig7b_search.py` searches amplitude, wavenumber, x_end, the block's
# position and its friction together (600 random geometries, seeded; for each, the
# friction interval in which run (a) slips inside 7.4-8.0 s is computed exactly from one
# run with a block that cannot slip, and run (b) is simulated at the top and the middle of
# that interval). Its result file is read here; the cell after the figure reruns the
# latest-slipping sample to show that the file is what the simulator gives.

# %%
import json  # noqa: E402

from slipplan.course import Sine  # noqa: E402

search = json.loads((ss.ROOT / "benchmarks" / "fig7b_search.json").read_text())
t_lo, t_hi = search["window_s"]
rows = []  # (a)'s first slip, (b)'s first slip or None, whether (b) moved at all
for rec in search["samples"]:
    for b in rec.get("b", []):
        t_a = b["a_first_slip_s"]
        if t_a is not None and t_lo <= t_a <= t_hi:
            moved = b["b_progress_at_stop_m"] > b["a_slip_progress_m"]
            rows.append((t_a, b["b_first_slip_s"], moved, rec, b))
n_geo = len(search["samples"])
n_like = sum(1 for _, t_b, moved, _, b in rows
             if t_b is None and moved and b["b_course_left_at_stop_m"] > 0)
print(f"{n_geo} geometries; {len(rows)} runs (a) slip in [{t_lo}, {t_hi}] s; of their "
      f"runs (b): {sum(t_b is not None for _, t_b, *_ in rows)} slip, "
      f"{sum(t_b is None and not m for _, t_b, m, *_ in rows)} never pass the place "
      f"where (a) slipped (the limiter's clamp leaves no room to start), "
      f"{n_like} drive on without slipping")
t_b_all = np.array([t_b for _, t_b, *_ in rows if t_b is not None])
print(f"(b)'s first slip: median {np.median(t_b_all):.2f} s, latest {t_b_all.max():.2f} s")

fig, ax = plt.subplots(figsize=(9, 4.2), layout="constrained")
y_top = 23.0  # s: room above the paper's band for the legend
slipped = [(t_a, t_b) for t_a, t_b, *_ in rows if t_b is not None]
stuck = [t_a for t_a, t_b, moved, *_ in rows if t_b is None and not moved]
ax.scatter(*zip(*slipped, strict=True), s=14, color="tab:red", alpha=0.6,
           label="(b) slips")
ax.scatter(stuck, [1.0] * len(stuck), s=30, marker="x", color="0.3",
           label="(b) never slips, but never passes where (a) slipped (drawn at 1 s)")
ax.axhspan(search["stops_s"][1], y_top, color="tab:green", alpha=0.12, lw=0)
ax.plot([], [], color="tab:green", alpha=0.3, lw=6,
        label="the paper's Fig. 7(b): no slip to the stop at 15.5 s (empty)")
ax.axvspan(t_lo, t_hi, color="0.9", lw=0, zorder=-1)
ax.set_xlim(t_lo - 0.2, t_hi + 0.2)
ax.set_ylim(0, y_top)
ss.label_axes(ax, "Fig. 7 over 600 set-ups: wherever (a) slips like the paper's, (b) slips too",
              "(a) unrestricted, stop at 8 s: first slip [s]",
              "(b) restricted, stop at 15.5 s: first slip [s]")
plt.show()

# %%
# Rerun the sample whose run (b) slipped latest: the file is what the simulator gives.
t_a, t_b, _, rec, b = max((r for r in rows if r[1] is not None), key=lambda r: r[1])
sample = problem.replace(course=Sine(rec["amplitude"], rec["wavenumber"], rec["x_end"]))
sample = sample.with_object("block", position=(rec["px"], rec["py"]),
                            mu_static=b["mu_static"], mu_kinetic=0.8 * b["mu_static"])
again_a = slipplan.simulate(sample, "greedy", limiter=False, stop_time=search["stops_s"][0])
again_b = slipplan.simulate(sample, "greedy", limiter=True, stop_time=search["stops_s"][1])
assert again_a.first_slip_time == t_a and again_b.first_slip_time == t_b
print(f"latest (b) slip: A = {rec['amplitude']:.3f} m, wavenumber {rec['wavenumber']:.2f} "
      f"rad/m, x_end {rec['x_end']:.2f} m, block at ({rec['px']:.3f}, {rec['py']:.3f}) m, "
      f"mu_s {b['mu_static']:.4f}: (a) slips at {t_a:.2f} s, (b) at {t_b:.2f} s")

# %% [markdown]
# **Finding.** No set-up gives both of the paper's results (the green band is empty);
# wherever the unrestricted run slips in the paper's window, the restricted run slips
# too, most often at the same bend or the next one (median and latest first slip printed
# above: 8.0 s and 14.9 s), or it cannot start. The physics: the limiter of Eq. 25 sees
# the course only through the guidance circle. At the edge of the friction circle in a
# tightening bend, all the friction goes to the lateral and yaw terms and none is left
# to brake, so a limiter without preview can keep the block only where the robot reaches
# each bend's tightest point below that bend's steady speed limit. Run (a) slipping at
# 7.7 s says that the ramp's speed has just reached the steady limit of the bend it is
# in; the time ramp V_0d = 0.03 t keeps growing, Eq. 26 catches up with it after every
# restriction, and a sine repeats its bends with the same curvature, so the robot enters
# a later bend of the same kind faster than the first one's limit and the block slips
# there. The paper's set-up must have differed in something this model does not vary
# (for example the command's behaviour after the limiter acted, or a speed cap below the
# bends' limits).
