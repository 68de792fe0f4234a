# %% [markdown]
# # 02 · The look-ahead L (Sec. 6.2), and a rule for choosing it
#
# The arc guidance of Sec. 4 aims at a target point D_t a distance L ahead on the course
# and drives the circle through it. In Sec. 6.2 the paper runs its greedy ramp with the
# limiter on a course with one bend (its Fig. 12) for L = 0.1, 0.2 and 0.3 m: a longer L
# tracks the course less accurately; with L = 0.1 m the discriminant D of Eq. 25 becomes
# negative in the bend (no acceleration avoids slip) and the block slips; with 0.2 m the
# restriction acts and holds it; with 0.3 m the restriction is not needed. The paper
# leaves the choice of L open.
#
# This notebook redoes the three runs on `problems/paper_sec62.toml`, sweeps L, explains
# where D < 0 comes from, and proposes a rule for L that it checks on every bundled
# course.

# %%
# Jupyter runs the kernel in notebooks/: slipstudy imports from there, and finds the
# problem files from its own location.
import matplotlib.pyplot as plt
import numpy as np
import slipstudy as ss  # notebooks/slipstudy.py, the studies' shared helpers

from slipplan.sweep import run_metrics, sweep
from slipplan.tracking.plotting import accel_panel

print(f"repository: {ss.ROOT}; quick mode: {ss.QUICK}")

# %%
problem = ss.load("paper_sec62")
tracking = problem.tracking
kappa_course = np.abs(problem.course.sample(2000).kappa)
print(problem.summary())
print(f"tightest bend radius {1 / kappa_course.max():.3f} m; greedy ramp "
      f"{tracking.greedy_accel} m/s^2, stop command at {tracking.stop_time} s, "
      f"epsilon {tracking.epsilon} m/s^2, friction budget mu g = "
      f"{problem.friction_budget:.3f} m/s^2")

# %% [markdown]
# ## The paper's three runs: L = 0.1, 0.2, 0.3 m

# %%
PAPER_LOOKAHEADS_M = (0.1, 0.2, 0.3)
paper_cases = [(problem, "greedy", {"lookahead": L}) for L in PAPER_LOOKAHEADS_M]
runs = dict(zip(PAPER_LOOKAHEADS_M, sweep(ss.simulate_case, paper_cases), strict=True))

rows = []
for L, run in runs.items():
    m = run.metrics()
    d_neg = run.intervals("d_negative")
    where = ", ".join(f"s = {run.progress_at(a):.2f} m" for a, _ in d_neg)
    acting = run.intervals("limiter")
    rows.append([
        f"{L:.1f}", f"{1e3 * m['rms_cross_track_m']:.1f}", f"{1e3 * m['max_cross_track_m']:.1f}",
        ss.intervals_text(d_neg) + (f" ({where})" if where else ""),
        ss.intervals_text(acting), m["slip_events"],
        ss.fmt(m["completion_time_s"]) if m["completed"] else f"not completed ({m['end']})",
    ])
ss.show_markdown(ss.markdown_table(
    ["L [m]", "rms cross-track [mm]", "max cross-track [mm]", "D < 0", "restriction acts",
     "slips", "completion [s]"], rows, "rrrllrl"))

# %%
rms_by_lookahead = [runs[L].metrics()["rms_cross_track_m"] for L in PAPER_LOOKAHEADS_M]
# Sec. 6.2: a longer L tracks less accurately
assert rms_by_lookahead == sorted(rms_by_lookahead), rms_by_lookahead
assert runs[0.1].d_negative_intervals and runs[0.1].first_slip_time is not None
assert not runs[0.2].d_negative_intervals and runs[0.2].first_slip_time is None

# %% [markdown]
# ### Figs. 13-15 counterpart: (a) the path through the bend, (b) acceleration and bounds

# %%
bend = kappa_course > 0.05 * kappa_course.max()
pts = problem.course.sample(2000)
x_lo, x_hi = pts.x[bend].min() - 0.3, pts.x[bend].max() + 0.3
y_lo, y_hi = pts.y[bend].min() - 0.3, pts.y[bend].max() + 0.3

fig, axes = plt.subplots(2, 3, figsize=(15, 8.5), layout="constrained")
for col, (L, run) in enumerate(runs.items()):
    ax = axes[0, col]
    ss.plot_course(ax, problem)
    ax.plot(run.x, run.y, color="tab:blue", lw=1.3, label="robot")
    dn = run.d_negative
    ax.plot(run.x[dn], run.y[dn], ".", color="k", ms=4, label="D < 0")
    ax.set_xlim(x_lo, x_hi)
    ax.set_ylim(y_lo, y_hi)
    ax.set_aspect("equal")
    ss.label_axes(ax, f"(a) L = {L} m: trajectory in the bend", "x [m]", "y [m]")
    ax = axes[1, col]
    accel_panel(ax, run, shade=("d_negative", "limiter", "slip"))
    ax.set_xlim(7.0, min(float(run.t[-1]), 13.0))
    ax.set_title(f"(b) L = {L} m: acceleration and the no-slip bounds")
fig.suptitle("Figs. 13-15 counterpart: the greedy ramp through the bend for three look-aheads")
plt.show()

# %% [markdown]
# **Finding.** As in the paper, a longer L cuts the bend more (top row; the table gives
# the cross-track error). With the shortest L the bounds collapse in the bend: D < 0
# (grey), the paper's indeterminate dV/dt_max = 1.0 m/s^2 is used, and the block slips.
# With the longer ones the bounds narrow but stay real; the restriction acts (green)
# where the command reaches dV/dt_max.

# %% [markdown]
# ### Why D < 0 appears: speed against the bend's limit
#
# The planner's maximum-velocity curve is the steady speed at which *some* acceleration
# keeps the block in place on the course itself. The guidance does not drive the course
# exactly: it drives its own circles, which enter the bend later and tighter with a short
# L, earlier and wider with a long one.

# %%
v_bend_limit = float(np.min(ss.limit_plan(problem).load_speed_limit()))
rows = []
for L, run in runs.items():
    in_bend = np.interp(run.s, pts.s, kappa_course) > 0.05 * kappa_course.max()
    ds = np.diff(run.s[in_bend]).clip(1e-6)  # m per control period
    rate = float(np.max(np.abs(np.diff(run.kappa_c[in_bend])) / ds))  # 1/m^2
    rows.append([
        f"{L:.1f}", f"{float(np.max(run.v[in_bend])):.3f}", f"{v_bend_limit:.3f}",
        f"{float(np.max(np.abs(run.kappa_c[in_bend]))):.2f}", f"{kappa_course.max():.2f}",
        f"{rate:.1f}",
    ])
ss.show_markdown(ss.markdown_table(
    ["L [m]", "top speed in the bend [m/s]", "bend's steady limit [m/s]",
     "peak guidance curvature [1/m]", "course curvature [1/m]",
     "peak d(kappa_c)/ds [1/m^2]"], rows, "rrrrrr"))

# %% [markdown]
# **Finding.** The ramp reaches the bend above the bend's steady speed limit whatever L is:
# the speed command, not the guidance, asks for the impossible. A longer L helps only
# because the robot then drives a gentler path than the course (lower peak curvature and,
# above all, a slower change of curvature, hence less yaw acceleration), at the price of
# the cross-track error. That is a trade of accuracy for speed, not a cure.

# %% [markdown]
# ## A sweep over L
#
# The same greedy runs over a range of L, and the tracked time-optimal plan (notebook 04)
# over the same range, which drives the bend at a speed the block admits: planned, for
# each L, for the robot that drives it (on the path that L's guidance drives). (Quick
# mode: fewer L, and the tracked plan at the two ends of the range only.)

# %%
greedy_lookaheads = ss.pick(np.round(np.linspace(0.05, 0.4, 15), 3),
                            np.array([0.05, 0.2, 0.4]))
plan_lookaheads = ss.pick(greedy_lookaheads, np.array([0.05, 0.4]))
cases = [(problem, "greedy", {"lookahead": float(L)}) for L in greedy_lookaheads]
cases += [(problem, "plan", {"lookahead": float(L)}) for L in plan_lookaheads]
records = sweep(run_metrics, cases)
n = len(greedy_lookaheads)
by_controller = {"greedy + limiter": (greedy_lookaheads, records[:n]),
                 "tracked plan": (plan_lookaheads, records[n:])}

# %%
fig, (ax_xt, ax_t) = plt.subplots(1, 2, figsize=(13, 4.4), layout="constrained")
colors = {"greedy + limiter": "tab:blue", "tracked plan": "tab:green"}
for name, (lookaheads, recs) in by_controller.items():
    color = colors[name]
    rms = np.array([1e3 * r["rms_cross_track_m"] for r in recs])
    peak = np.array([1e3 * r["max_cross_track_m"] for r in recs])
    ax_xt.plot(lookaheads, rms, "o-", color=color, label=f"{name}: rms")
    ax_xt.plot(lookaheads, peak, "s--", color=color, mfc="none", label=f"{name}: max")
    t_end = np.array([r["completion_time_s"] if r["completed"] else r["simulated_time_s"]
                      for r in recs])
    done = np.array([r["completed"] for r in recs])
    slipped = np.array([r["slip_events"] > 0 for r in recs])
    ax_t.plot(lookaheads, t_end, "-", color=color, lw=1.0)
    ax_t.plot(lookaheads[done & ~slipped], t_end[done & ~slipped], "o", color=color,
              label=f"{name}: completed, no slip")
    ax_t.plot(lookaheads[slipped], t_end[slipped], "x", color="tab:red", ms=9, mew=2)
    ax_t.plot(lookaheads[~done], t_end[~done], "v", color=color, mfc="none", ms=8)
ax_t.plot([], [], "x", color="tab:red", ms=9, mew=2, label="block slipped")
ax_t.plot([], [], "v", color="0.3", mfc="none", ms=8, label="stopped away from the end")
ss.label_axes(ax_xt, "Tracking accuracy against L", "look-ahead L [m]", "cross-track error [mm]")
ss.label_axes(ax_t, "Completion time against L (end of run if not completed)",
              "look-ahead L [m]", "time [s]")
plt.show()

for name, (lookaheads, recs) in by_controller.items():
    bad = [f"{L:g}" for L, r in zip(lookaheads, recs, strict=True) if r["slip_events"]]
    neg = [f"{L:g}" for L, r in zip(lookaheads, recs, strict=True) if r["d_negative_events"]]
    print(f"{name}: slips at L = {', '.join(bad) or 'none'} m; D < 0 at L = "
          f"{', '.join(neg) or 'none'} m")
plan_records = by_controller["tracked plan"][1]
assert all(ss.slip_free(r) for r in plan_records), plan_records
plan_times = [r["completion_time_s"] for r in plan_records]
assert plan_times[-1] < plan_times[0], plan_times  # the longest L drives the gentlest path
print(f"tracked plan: completed without slip at every L from {plan_lookaheads[0]:g} to "
      f"{plan_lookaheads[-1]:g} m, {plan_times[0]:.2f} s to {plan_times[-1]:.2f} s")

# %% [markdown]
# **Finding.** The cross-track error grows roughly with L^2 (a chord of length L cuts a bend
# of radius R by its sagitta L^2 / 8R). The greedy run's completion time barely depends on
# L (its stop command at a fixed time decides it, and a run that stops short of the goal
# does not complete); its slips are where L is short. The tracked plan, made for each L on
# the path that L drives, completes without a slip at every L from 0.05 to 0.4 m (the
# assertion), faster the longer L is: a longer L drives a gentler path, at the price of the
# cross-track error.
#
# On the other bundled courses the plan controller holds over the same range of L0 too,
# with two exceptions that `benchmarks/robustness.py` measures (`benchmarks/README.md`,
# robustness): on `paper_round`, whose speed-scheduled look-ahead keeps its gain
# (L = L0 + 1.9 V^2), the block slips once at L0 = 0.4 m, where the robot cuts the
# corners by 24 cm; and on `paper_sine` with a speed-scheduled look-ahead (the paper's
# 0.07 + 1.9 V^2) the block creeps in the final braking with the exact backends (native,
# CasADi; peak utilisation 1.004), because the driven-path prediction has not converged
# when it stops (a known weakness, the strict xfail in `tests/test_tracking.py`).

# %% [markdown]
# ## A rule for L
#
# Three effects bound L:
#
# 1. **Lag.** Linearise the guidance about a straight course (lateral error e, heading
#    error psi, both small): it commands the curvature kappa_c = -2 e / L^2 - 2 psi / L.
#    The wheel servos make the robot's curvature follow kappa_c with a first-order lag
#    that, in distance travelled, is V tau_e, with tau_e = servo time constant + control
#    period. The closed loop in arc length, V tau_e e''' + e'' + (2/L) e' + (2/L^2) e = 0,
#    is stable (Routh-Hurwitz) only if **L > V tau_e**. We keep a factor 2 for damping:
#    L >= 2 V tau_e.
# 2. **Curvature jumps.** The guidance turns a jump of curvature dkappa into a ramp of
#    about L of travel, so an object at distance r from the axle midpoint feels a yaw
#    acceleration of about r V^2 dkappa / L. Keeping that within half its friction budget:
#    L >= 2 r dkappa V^2 / (mu g). (Clothoids need nothing: the course's own curvature
#    rate is already in the planner's and the limiter's physics.)
# 3. **Accuracy.** The cross-track error grows like the sagitta kappa L^2 / 8, so L should
#    be as short as 1 and 2 allow, with a floor below which the guidance amplifies position
#    noise (a lateral error e commands 2 e / L^2).
#
# Both lower bounds fit the speed-scheduled form L = L0 + c V^2 of Sec. 6.3, which
# slipplan's guidance implements (`lookahead`, `lookahead_gain`). Since
# L_f + (tau_e^2 / L_f) V^2 >= 2 tau_e V for every V (AM-GM), the rule is
#
# $$ L(V) = L_f + c\,V^2, \qquad c = \max\left(\frac{\tau_e^2}{L_f},\;
#    \frac{2\,\Delta\kappa_{jump}}{g}\,\max_i \frac{r_i}{\mu_i}\right),
#    \qquad \tau_e = \tau_{servo} + \Delta t_{control}, $$
#
# with L_f = 0.1 m (the paper's L of Sec. 6.1), Delta kappa_jump the largest curvature
# jump of the course (0 when the curvature is continuous), r_i the largest distance of
# object i (or of its region's corners) from the axle midpoint and mu_i its static
# friction. Every number comes from the problem file.

# %%
problems = ss.study_problems()  # quick mode: the two open paper courses
rows = []
rules, admissible = {}, {}
for stem, p in problems.items():
    rule = ss.lookahead_rule(p)
    rules[stem] = rule
    kappa_max = float(np.max(np.abs(p.course.sample(2000).kappa)))
    v_adm = admissible[stem] = ss.admissible_speed(p)
    rows.append([
        stem, f"{1e3 * rule.tau_e:.0f}", f"{rule.jump:.2f}", f"{rule.gain:.3f}",
        f"{v_adm:.2f}", f"{float(rule(v_adm)):.3f}",
        f"{1e3 * kappa_max * float(rule(v_adm)) ** 2 / 8:.1f}",
    ])
ss.show_markdown(ss.markdown_table(
    ["problem", "tau_e [ms]", "curvature jump [1/m]", "c [s^2/m]",
     "admissible cruise V [m/s]", "L(V) [m]", "sagitta kappa_max L^2/8 [mm]"],
    rows, "lrrrrrr"))

# %% [markdown]
# ### Evidence on every bundled course
#
# Each look-ahead policy drives every course (the round course for one lap)
#
# - with the paper's greedy method and limiter, capped at constant cruise speeds the
#   course admits: a fraction of the *admissible cruise speed* (85 % of the lowest steady
#   speed limit of the load, or the robot's top speed if lower). At such a speed a D < 0
#   event can only come from the guidance;
# - and tracking the time-optimal plan, which brakes for every bend.
#
# The policies: three constant L, the paper's 0.07 + 1.9 V^2 of Sec. 6.3, and the rule.
# (Quick mode: three of the policies at one cruise speed, and the tracked plan with the
# rule only.)

# %%
cruise_fractions = ss.pick((0.5, 1.0), (1.0,))
policies = {name: policy for name, policy in ss.LOOKAHEAD_POLICIES.items()
            if not ss.QUICK or name in ("L = 0.05 m", "paper 0.07 + 1.9 V^2", "rule")}
plan_policies = ss.pick(tuple(policies), ("rule",))
cases, labels = [], []
for stem, p in problems.items():
    v_adm = admissible[stem]
    for policy_name, policy in policies.items():
        options = ss.policy_options(p, policy)
        for fraction in cruise_fractions:
            cases.append(ss.cruise_case(p, fraction * v_adm, options))
            labels.append((stem, policy_name, f"cruise {fraction:g} V_adm"))
        # the tracked plan, planned for the robot with this look-ahead policy
        if policy_name in plan_policies:
            cases.append((p, "plan", options))
            labels.append((stem, policy_name, "tracked plan"))
evidence = dict(zip(labels, sweep(run_metrics, cases), strict=True))
print(f"{len(cases)} runs")

# %%
def summarise(stem, policy_name):
    """D < 0 events, slip events, worst max cross-track (mm), completed: over the runs."""
    recs = [r for (s, pol, _), r in evidence.items() if s == stem and pol == policy_name]
    return (sum(r["d_negative_events"] for r in recs), sum(r["slip_events"] for r in recs),
            max(1e3 * r["max_cross_track_m"] for r in recs), all(r["completed"] for r in recs))


header = ["problem"] + [f"{name}: D<0 / slips / max xt [mm]" for name in policies]
rows = []
for stem in problems:
    row = [stem]
    for name in policies:
        d_neg, slips, xt, done = summarise(stem, name)
        row.append(f"{d_neg} / {slips} / {xt:.1f}" + ("" if done else " (not all completed)"))
    rows.append(row)
ss.show_markdown(ss.markdown_table(header, rows, "l" + "r" * len(policies)))

# %%
fig, ax = plt.subplots(figsize=(13, 4.6), layout="constrained")
width = 0.8 / len(policies)
x_pos = np.arange(len(problems))
policy_handles = []
for k, name in enumerate(policies):
    stats = [summarise(stem, name) for stem in problems]
    xt = np.array([st[2] for st in stats])
    bad = np.array([st[0] > 0 or st[1] > 0 or not st[3] for st in stats])
    color = f"C{k}"
    bars = ax.bar(x_pos + (k - (len(policies) - 1) / 2) * width, xt, width, color=color)
    policy_handles.append(ss.patch_handle(name, color))
    for bar, is_bad in zip(bars, bad, strict=True):
        if is_bad:
            bar.set_hatch("xx")
            bar.set_edgecolor("k")
ax.set_yscale("log")
ax.set_xticks(x_pos, list(problems), rotation=15)
ss.label_axes(ax, "Worst cross-track error of each look-ahead policy (cruise and plan runs)",
              "bundled problem", "max cross-track error [mm] (log)",
              extra_handles=[*policy_handles,
                             ss.hatch_handle("D < 0, slip or not completed in some run")])
plt.show()

# %%
for stem in problems:
    cruise = [r for (s, pol, kind), r in evidence.items()
              if s == stem and pol == "rule" and kind != "tracked plan"]
    assert all(r["d_negative_events"] == 0 and r["completed"] for r in cruise), stem
    tracked = evidence[(stem, "rule", "tracked plan")]
    assert tracked["completed"] and tracked["slip_events"] == 0, (stem, tracked)
print("the rule: no D < 0 event in the cruise runs, every run completed, and the tracked "
      "plan never slipped, on every bundled course")
plan_d_neg = {stem: evidence[(stem, "rule", "tracked plan")]["d_negative_events"]
              for stem in problems}
print(f"D < 0 events of the tracked plan with the rule (it rides Eq. 25's boundary on "
      f"purpose; a period of D a hair below 0 is the limiter's model, not a slip): {plan_d_neg}")
rule_xt = max(summarise(stem, "rule")[2] for stem in problems)
rule_slips = sum(summarise(stem, "rule")[1] for stem in problems)
print(f"the rule: worst cross-track error {rule_xt:.1f} mm, {rule_slips} slip event(s) in total")

# %% [markdown]
# **Finding.** On every bundled course the rule avoids D < 0 in the cruise runs (the
# tracked plan rides Eq. 25's boundary on purpose) and keeps the cross-track error at the
# millimetre level (the assertion and printout above). For the paper's slow
# robot it gives back about the paper's 0.1 m; it differs where speed (the lag bound) or a
# curvature jump asks for more. The other policies fail in the ways the derivation
# predicts (table and chart): a short constant L goes unstable on the fast courses (the
# lag bound L > V tau_e), a constant L that ignores a curvature jump lets its yaw
# acceleration through at full speed, and long constant or speed-squared look-aheads
# (0.3 m; the paper's 0.07 + 1.9 V^2, tuned for a slow robot) cut the bends by
# centimetres and, at a fast robot's speed, by decimetres.
#
# ### And the paper's greedy ramp?
#
# The rule does not rescue the greedy ramp of Sec. 6.2, which drives the bend faster than
# the block allows there (see above): no look-ahead that keeps the robot on the course
# can. The next cell runs the file's greedy setting with the rule on the three paper
# problems and prints, for each D < 0 event, the speed against the lowest steady speed
# limit of the stretch the robot is entering (the next 0.5 m).

# %%
AHEAD_M = 0.5  # m, the stretch ahead whose lowest steady speed limit is printed
paper_stems = [s for s in ("paper_sine", "paper_sec62", "paper_round") if s in problems]
rule_runs = sweep(ss.simulate_case, [(problems[s], "greedy", rules[s].options())
                                     for s in paper_stems])
for stem, run in zip(paper_stems, rule_runs, strict=True):
    p = problems[stem]
    limits = ss.limit_plan(p)
    s_p, lim_p = limits.s, limits.load_speed_limit()
    print(f"{stem}: {run.summary()}")
    for a, _ in run.intervals("d_negative")[:3]:
        s_here = run.progress_at(a) % p.course.length
        v_here = float(np.interp(a, run.t, run.v))
        ahead = (s_p >= s_here) & (s_p <= s_here + AHEAD_M)
        if p.course.closed:
            ahead |= s_p <= s_here + AHEAD_M - p.course.length
        print(f"    D < 0 at {a:.2f} s, s = {s_here:.2f} m: speed {v_here:.3f} m/s, lowest "
              f"steady limit ahead {float(np.min(lim_p[ahead])):.3f} m/s")

# %% [markdown]
# **Finding.** Where the greedy ramp still meets D < 0 with the rule, compare the two
# speeds printed for each event: the ramp is entering a stretch whose steady speed limit is
# below its speed, so no acceleration can save the block once the guidance circle
# tightens. The remedy is a speed command that looks ahead by at least the braking
# distance (a plan, notebook 04), not a longer look-ahead.
