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
# numbers the second does not hold here (above). The scan below varies the two numbers
# that decide where the ramp's speed meets each bend's steady limit: the block's
# friction (mu_static and mu_kinetic scaled together) and the course's amplitude
# (its curvature, amplitude x wavenumber^2, at the same wavenumber and length), and for
# each set-up runs both of the paper's runs: unrestricted with the stop command at 8.0 s,
# restricted with the stop command at 15.5 s. (Quick mode: the file's amplitude at two
# frictions.)

# %%
from slipplan.course import Sine  # noqa: E402
from slipplan.sweep import run_metrics, sweep  # noqa: E402

scan_mu = ss.pick(np.array([0.7, 0.8, 0.9, 1.0, 1.1, 1.25, 1.5]), np.array([1.0, 1.25]))
scan_amplitude = ss.pick(np.array([0.1, 0.15, 0.2, 0.3]), np.array([0.2]))  # m
course = problem.course


def variant(mu_factor, amplitude):
    """The paper's problem with the block's mu scaled and the sine's amplitude changed."""
    sine = Sine(float(amplitude), course.wavenumber, course.x_end)
    return problem.with_friction_scale(float(mu_factor)).replace(course=sine)


# the file's set-up is the two runs above: (a) unrestricted and (b) stop at 15.5 s
file_pair = (unrestricted.metrics(), continued["stop at 15.5 s"].metrics())
grid = [(f, amp) for f in scan_mu for amp in scan_amplitude]
new = [g for g in grid if not (g[0] == 1.0 and g[1] == course.amplitude)]
cases = []
for f, amp in new:
    cases.append((variant(f, amp), "greedy", {"limiter": False, "stop_time": STOP_COMMAND_S}))
    cases.append((variant(f, amp), "greedy", {"limiter": True, "stop_time": STOP_PAPER_B_S}))
records = iter(sweep(run_metrics, cases))
pairs = {g: (next(records), next(records)) for g in new}
scan = np.empty((len(scan_mu), len(scan_amplitude), 2), dtype=object)
for k, g in enumerate(grid):
    scan[k // len(scan_amplitude), k % len(scan_amplitude)] = pairs.get(g, file_pair)
slip_a = np.array([[ss.fmt(r[0]["first_slip_time_s"], ".1f") for r in row] for row in scan])
slip_b = np.array([[ss.fmt(r[1]["first_slip_time_s"], ".1f") for r in row] for row in scan])
rows = [[f"{f:g}", f"{f * block.mu_static:.4f}"]
        + [f"{a} / {b}" for a, b in zip(slip_a[i], slip_b[i], strict=True)]
        for i, f in enumerate(scan_mu)]
ss.show_markdown(ss.markdown_table(
    ["mu factor", "mu_static"] + [f"A = {a:g} m" for a in scan_amplitude], rows,
    "rr" + "r" * len(scan_amplitude)))
print("first slip [s], unrestricted (stop at 8.0 s) / restricted (stop at 15.5 s); "
      "'-': no slip")

# %%
def paper_like(pair):
    """Both of the paper's results: (a) slips at 7.4-8.0 s, (b) never slips."""
    t_a, t_b = pair[0]["first_slip_time_s"], pair[1]["first_slip_time_s"]
    return t_a is not None and 7.4 <= t_a <= 8.0 and t_b is None


both = [(f, a) for i, f in enumerate(scan_mu) for j, a in enumerate(scan_amplitude)
        if paper_like(scan[i, j])]
i_file = int(np.argmin(np.abs(scan_mu - 1.0)))
j_file = int(np.argmin(np.abs(scan_amplitude - course.amplitude)))
assert not paper_like(scan[i_file, j_file])  # the file's set-up: (b) slips (above)
print("set-ups of the grid in which both of the paper's runs hold: "
      + (", ".join(f"mu x {f:g}, A = {a:g} m" for f, a in both) or "none"))
b_clean = [(f, a) for i, f in enumerate(scan_mu) for j, a in enumerate(scan_amplitude)
           if scan[i, j, 1]["first_slip_time_s"] is None]
print("set-ups in which the restricted run never slips: "
      + (", ".join(f"mu x {f:g}, A = {a:g} m" for f, a in b_clean) or "none"))

# %% [markdown]
# **Finding.** In the full grid (mu x 0.7 to 1.5, amplitude 0.1 to 0.3 m) no set-up gives
# both of the paper's results (printout; the table gives every first slip). Wherever the
# unrestricted run slips before its stop command, near 7.7 s at the file's amplitude and
# mu at most the file's, the restricted run slips too, at a later bend (10.6 to 12.9 s;
# 8.0 s at 0.3 m); where friction is higher or the course gentler, it slips later (up to
# 16 s, in the braking after the stop command at 15.5 s), never not at all. At the
# file's amplitude the restricted run's first slip hardly moves with mu (10.9 s from
# mu x 0.7 to 1.0): the limiter holds the block at the first crest in every case, and
# what fails is the no-preview limiter at a later bend, which the ramp in time enters
# faster each time (previous section). So in this model (time ramp, arc guidance with
# L = 0.1 m, first-order servos, Eq. 25-29 limiter) neither the block's friction nor the
# course's amplitude reconciles the two runs; the paper's set-up must have differed in
# something the scan does not vary: how the command behaves after the limiter acted (for
# example the ramp read as an acceleration request, notebook 03, which does not catch up
# with V_0d = (dV_0d/dt) t after a bend), or a speed that the robot's own limits capped
# below the later bends' steady limits. Neither is tested here.
