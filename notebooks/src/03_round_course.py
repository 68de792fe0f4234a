# %% [markdown]
# # 03 · Continuous laps on the round course (Sec. 6.3)
#
# In Sec. 6.3 the paper drives its greedy method lap after lap around a closed course
# (its Fig. 16) with a small positive ramp, dV_0d/dt = 0.005 m/s^2, and the
# speed-scheduled look-ahead L = 0.07 + 1.9 V^2. It reports that the speed *saturates*:
# the limiter slows the robot in every corner, the ramp speeds it up on every straight,
# and the two balance, without slip (Figs. 17-19).
#
# This notebook drives `problems/paper_round.toml` for several laps (the `laps` option),
# draws the counterparts of Figs. 17-19 and the lap times, and checks the saturation
# claim. It finds that saturation depends on how the ramp is read, and shows both
# readings.

# %%
# Jupyter runs the kernel in notebooks/: slipstudy imports from there, and finds the
# problem files from its own location.
import matplotlib.pyplot as plt
import numpy as np
import slipstudy as ss  # notebooks/slipstudy.py, the studies' shared helpers

from slipplan.plotting import shade_intervals
from slipplan.sweep import sweep
from slipplan.tracking.plotting import accel_panel

print(f"repository: {ss.ROOT}; quick mode: {ss.QUICK}")

# %%
problem = ss.load("paper_round")
tracking = problem.tracking
lap_length = problem.course.length
N_LAPS = ss.pick(6, 2)
PAPER_EPSILON = 0.1  # m/s^2, the epsilon of Sec. 6.1-6.3
# epsilon of the relative ramp (below), as multiples of the paper's; the file's is among them
epsilon_factors = ss.pick((1.0, 1.25, 1.5, 2.0), (1.0, 1.5))
epsilons = [factor * PAPER_EPSILON for factor in epsilon_factors]  # m/s^2
print(problem.summary())
print(f"lap {lap_length:.3f} m; look-ahead L = {tracking.lookahead} + {tracking.lookahead_gain} "
      f"V^2 m; ramp {tracking.greedy_ramp!r} {tracking.greedy_accel} m/s^2; epsilon "
      f"{tracking.epsilon} m/s^2; {N_LAPS} laps")

# Every run of the notebook in one sweep: the tracked plan (planned for the robot in its
# worker, the most expensive job) and the greedy runs next to it.
cases = [(problem, "plan", {"laps": N_LAPS}),
         (problem, "greedy", {"laps": N_LAPS, "greedy_ramp": "time", "epsilon": PAPER_EPSILON})]
cases += [(problem, "greedy", {"laps": N_LAPS, "greedy_ramp": "speed", "epsilon": e})
          for e in epsilons]
(plans, planned), absolute, *relative_runs = sweep(ss.simulate_case, cases)
print(f"tracked plan: standing-start lap {plans.first.traversal_time:.2f} s, periodic lap "
      f"{plans.periodic.traversal_time:.2f} s")


def lap_table(run):
    """A markdown table of the run's per-lap records (``Run.lap_metrics``)."""
    rows = [[r["lap"], f"{r['lap_time_s']:.2f}", f"{r['max_speed_mps']:.3f}", r["slip_starts"],
             "yes" if r["sliding_at_end"] else "no", "yes" if r["objects_lost"] else "no",
             r["d_negative_starts"], f"{r['limiter_active_time_s']:.1f}"]
            for r in run.lap_metrics()]
    return ss.markdown_table(["lap", "lap time [s]", "peak speed [m/s]", "slips started",
                              "block sliding at lap end", "block lost by lap end",
                              "D < 0 events", "limiter acting [s]"], rows, "rrrrllrr")


# %% [markdown]
# ## The ramp in time: V_0d = (dV_0d/dt) t
#
# slipplan's `greedy` command with `greedy_ramp = "time"` is the formula of Sec. 6.1 taken
# literally: the desired speed is a ramp in time. It is run here with the paper's epsilon.

# %%
print(absolute.summary())
print(f"without a tray outline the block counts as lost once it is more than "
      f"{1e3 * tracking.max_slip_distance:.0f} mm from its place (max_slip_distance)")
ss.show_markdown(lap_table(absolute))

# %% [markdown]
# **Finding.** With the ramp in time the speed does not saturate: each lap is faster than
# the last (table). V_0d = (dV_0d/dt) t keeps growing, and after every corner in which the
# limiter held the robot back, the gap to V_0d is closed on the next straight at the
# limiter's bound, so the robot enters each corner faster than the one before until the
# corner's friction limit is passed (the table shows when D < 0 and slip begin). The tray
# of this problem has no outline: a block that slides further than `max_slip_distance`
# from its place counts as lost (the summary line says when) and is simulated no more,
# so the later laps are driven without a load to keep (the "lost" column).

# %% [markdown]
# ## The ramp as an acceleration request: V_0d = V + (dV_0d/dt) h
#
# The paper calls dV_0d/dt the *desired acceleration* and says the controller "always
# tries to increase the translational velocity". Read that way, the command asks each
# control period for dV_0d/dt on top of the measured speed (h is the limiter's
# prediction horizon, so Eq. 26 requests exactly dV_0d/dt): `greedy_ramp = "speed"`, the
# reading `paper_round.toml` uses. Below it is run with the paper's epsilon and with
# larger ones (the file's epsilon is among them).

# %%
relative_records = [run.metrics() for run in relative_runs]
rows = []
for e, rec in zip(epsilons, relative_records, strict=True):
    laps = rec["lap_times_s"]
    rows.append([f"{e:.3f}", rec["slip_events"], rec["d_negative_events"],
                 " / ".join(f"{x:.1f}" for x in laps),
                 f"{100 * abs(laps[-1] - laps[-2]) / laps[-1]:.2f}"])
ss.show_markdown(ss.markdown_table(
    ["epsilon [m/s^2]", "slips", "D < 0 events", "lap times [s]",
     "change of the last lap [%]"], rows, "rrrlr"))

# %%
slip_free_eps = [e for e, r in zip(epsilons, relative_records, strict=True)
                 if r["slip_events"] == 0]
eps_shown = min(slip_free_eps) if slip_free_eps else max(epsilons)
relative_paper_eps = relative_runs[epsilons.index(PAPER_EPSILON)]
relative = relative_runs[epsilons.index(eps_shown)]
print(f"file: greedy_ramp = {tracking.greedy_ramp!r}, epsilon = {tracking.epsilon} m/s^2")
print(f"relative ramp, paper epsilon:  {relative_paper_eps.summary()}")
print(f"relative ramp, epsilon {eps_shown:.3f}: {relative.summary()}")
print(f"tracked plan:                  {planned.summary()}")
print("smallest slip-free epsilon in the grid: "
      + (f"{eps_shown:.3f} m/s^2" if slip_free_eps else "none"))
planned_metrics = planned.metrics()
assert planned_metrics["completed"] and planned_metrics["slip_events"] == 0, planned.summary()
ss.show_markdown(lap_table(relative))

# %% [markdown]
# **Finding.** Read as an acceleration request, the ramp can saturate as the paper reports:
# where no lap slipped, the lap times converge (last column of the first table). Whether
# it gets there without slip depends on epsilon, the margin Eq. 27 keeps from the bounds:
# the printout gives the smallest value in the grid at which no lap slipped. With a
# smaller one the limiter meets D < 0 at a corner entry (it has no preview), the paper's
# D < 0 rule then allows dV/dt_max = 1.0 m/s^2, and the speed runs away. The figures
# below use the smallest slip-free setting.

# %% [markdown]
# ### Fig. 17 counterpart: trajectory

# %%
fig, (ax_xy, ax_xt) = plt.subplots(1, 2, figsize=(13, 4.8), layout="constrained",
                                   gridspec_kw={"width_ratios": [1.3, 1]})
ss.plot_course(ax_xy, problem)
starts = np.concatenate([[0.0], np.cumsum(relative.lap_times)])
for k in (0, len(relative.lap_times) - 1):
    mask = (relative.t >= starts[k]) & (relative.t <= starts[k + 1])
    ax_xy.plot(relative.x[mask], relative.y[mask], lw=1.2, label=f"lap {k + 1}")
ax_xy.set_aspect("equal", adjustable="datalim")
ss.label_axes(ax_xy, "Fig. 17 counterpart: the robot's path, first and last lap",
              "x [m]", "y [m]")
ax_xt.plot(relative.s / lap_length, 1e3 * relative.cross_track, lw=1.0, color="tab:blue",
           label="relative ramp")
ax_xt.plot(absolute.s / lap_length, 1e3 * absolute.cross_track, lw=0.8, color="tab:red",
           alpha=0.7, label="ramp in time")
ss.label_axes(ax_xt, "Cross-track error over the laps", "laps driven [-]",
              "distance from the course [mm] (+ left)")
plt.show()

# %% [markdown]
# **Finding.** The robot goes round the course lap after lap; it cuts every corner more
# as it gets faster, because L grows with V^2, and the path converges together with the
# speed (the cross-track pattern repeats from lap to lap). With the ramp in time the
# corners are cut ever more.

# %% [markdown]
# ### Figs. 18 and 19 counterpart: acceleration and velocity

# %%
fig, (ax_a, ax_v) = plt.subplots(2, 1, figsize=(13, 7.5), layout="constrained", sharex=True)
accel_panel(ax_a, relative)
ax_a.set_title("Fig. 18 counterpart: commanded acceleration against dV/dt_max")
ax_v.plot(relative.t, relative.v_command, color="tab:orange", lw=0.9,
          label="guidance output V~_0d (Eq. 28)")
ax_v.plot(relative.t, relative.v, color="tab:blue", lw=1.3, label="speed V_0 (relative ramp)")
ax_v.plot(absolute.t, absolute.v, color="tab:red", lw=0.9, alpha=0.7,
          label="speed V_0 (ramp in time)")
shade_intervals(ax_v, absolute.intervals("slip"), float(absolute.t[-1]), "tab:red",
                "block slips (ramp in time)", alpha=0.1)
for t_lap in starts[1:-1]:
    ax_v.axvline(t_lap, color="0.6", lw=0.6, ls=":")
ss.label_axes(ax_v, "Fig. 19 counterpart: translational velocity (dotted: lap ends)",
              "time t [s]", "speed [m/s]")
plt.show()

# %% [markdown]
# **Finding.** In every corner dV/dt_max falls, the command follows it down and turns
# negative, and the speed drops; on the straights the ramp's small acceleration builds it
# up again. With the relative ramp the two balance and the speed settles into the same
# pattern every lap, as in the paper's Fig. 19; with the ramp in time the speed keeps
# climbing.

# %% [markdown]
# ### Lap times and the speed over one lap

# %%
fig, (ax_laps, ax_s) = plt.subplots(1, 2, figsize=(13, 4.4), layout="constrained")
for name, run, style in (("ramp in time", absolute, "o-"),
                         ("relative ramp, paper epsilon", relative_paper_eps, "^-"),
                         (f"relative ramp, epsilon {eps_shown:.2f}", relative, "s-"),
                         ("tracked plan", planned, "D-")):
    laps = np.arange(1, len(run.lap_times) + 1)
    ax_laps.plot(laps, run.lap_times, style, label=name)
ax_laps.axhline(plans.periodic.traversal_time, color="tab:green", ls=":", lw=1.0,
                label="time-optimal periodic lap (planned)")
ss.label_axes(ax_laps, "Lap times", "lap [-]", "lap time [s]")

limits = ss.limit_plan(problem)
s_lim, v_lim = limits.s, limits.load_speed_limit()

k_last = len(relative.lap_times) - 1
mask = relative.t >= starts[k_last]
ax_s.plot(relative.s[mask] - k_last * lap_length, relative.v[mask], color="tab:blue",
          label=f"relative ramp, lap {k_last + 1}")
mask_p = planned.t >= sum(planned.lap_times[:-1])
ax_s.plot(planned.s[mask_p] - (len(planned.lap_times) - 1) * lap_length, planned.v[mask_p],
          color="tab:green", label="tracked plan, last lap")
ax_s.plot(s_lim, v_lim, "--", color="tab:red", lw=1.0, label="steady speed limit")
ax_s.set_ylim(0, 1.3 * float(np.max(planned.v)))
ss.label_axes(ax_s, "Speed over the last lap", "arc length along the lap s [m]",
              "speed [m/s]")
plt.show()
saturated = relative.lap_times[-1]
print(f"relative ramp: last lap {saturated:.2f} s; tracked plan: last lap "
      f"{planned.lap_times[-1]:.2f} s ({100 * (saturated / planned.lap_times[-1] - 1):+.0f} % "
      f"for the greedy method)")
above = relative.v[mask] - np.interp(relative.s[mask] - k_last * lap_length, s_lim, v_lim)
dt = float(relative.t[1] - relative.t[0])
print(f"relative ramp, lap {k_last + 1}: up to {above.max():+.3f} m/s above the course's "
      f"steady limit, for {dt * np.count_nonzero(above > 0):.2f} s; slips started in it: "
      f"{relative.lap_metrics()[k_last]['slip_starts']}")

# %% [markdown]
# **Finding.** The saturated, slip-free greedy lap is slower than the tracked time-optimal
# lap (the printout says by how much): the greedy method only ever reacts, so it brakes in
# a corner once the friction circle already binds and crawls up on the straights at its
# small ramp, whereas the plan uses the friction budget on the straights and brakes before
# each corner as much as the corner needs. Greedy laps faster than the plan are laps in
# which the block had been lost (tables and summary lines above). In the corners the
# greedy robot can exceed the course's steady limit without slip (printout) only because
# its long look-ahead makes it drive a wider path than the course.
