# %% [markdown]
# # 05 · Sensitivity: friction, where the object stands, and friction lower than planned
#
# A plan is only as good as the numbers it was made with. This notebook asks three
# questions on the bundled problems:
#
# 1. How does the traversal time depend on the friction coefficient mu?
# 2. How does it depend on where the object stands on the tray?
# 3. What happens when today's tray is slicker than the file says (the simulated
#    contacts' friction is a fraction `friction_scale` of the file's; the plan and the
#    limiter still believe the file), and how much `[plan] friction_margin` is needed?
#
# Every sweep goes through `slipplan.sweep.sweep`, a thin layer over joblib: local worker
# processes by default (one per core, `SLIPPLAN_JOBS` caps them), any joblib backend
# when asked (the last section shows Dask). Quick mode (`SLIPPLAN_NOTEBOOK_QUICK=1`, the
# test suite's) studies only the two open paper courses, on coarser grids.

# %%
# Jupyter runs the kernel in notebooks/: slipstudy imports from there, and finds the
# problem files from its own location.
import matplotlib.pyplot as plt
import numpy as np
import slipstudy as ss  # notebooks/slipstudy.py, the studies' shared helpers

from slipplan.sweep import run_metrics, sweep, traversal_time

print(f"repository: {ss.ROOT}; quick mode: {ss.QUICK}")
problems = ss.study_problems()  # every bundled problem (quick mode: the open paper courses)

# %% [markdown]
# ## 1. Traversal time against mu
#
# Every object's mu_static and mu_kinetic are multiplied by the same factor; the plan
# (TOPP-RA, the file's `[plan]` settings; the periodic lap on the closed course) is
# recomputed for each.

# %%
mu_factors = ss.pick(np.geomspace(0.25, 4.0, 9), np.array([0.25, 1.0, 4.0]))
cases = [p.with_friction_scale(f) for p in problems.values() for f in mu_factors]
times = np.array(sweep(traversal_time, cases)).reshape(len(problems), len(mu_factors))

fig, ax = plt.subplots(figsize=(10, 5), layout="constrained")
for (stem, p), t_row in zip(problems.items(), times, strict=True):
    mu_min = min(o.mu_static for o in p.objects) * mu_factors
    (line,) = ax.plot(mu_min, t_row, "o-", label=stem)
    file_mu = min(o.mu_static for o in p.objects)
    ax.plot(file_mu, np.interp(1.0, mu_factors, t_row), "*", ms=14, color=line.get_color(),
            mec="k")
mu_ref = np.geomspace(0.01, 0.2, 2)
ax.plot(mu_ref, 2.0 * np.sqrt(0.05 / mu_ref), "k--", lw=1.0, label="slope -1/2 (T ~ mu^-1/2)")
ax.plot([], [], "*", ms=14, color="w", mec="k", label="the file's mu")
ax.set_xscale("log")
ax.set_yscale("log")
ss.label_axes(ax, "Traversal time of the plan against friction",
              "lowest mu_static of the load (all objects scaled together) [-]",
              "traversal time [s]")
plt.show()

# %%
print("local sensitivity at the file's mu, d ln T / d ln mu (-0.5: friction decides "
      "everything, 0: friction does not matter):")
i_file = int(np.argmin(np.abs(np.log(mu_factors))))
for stem, t_row in zip(problems, times, strict=True):
    lo, hi = max(i_file - 1, 0), min(i_file + 1, len(mu_factors) - 1)
    slope = np.log(t_row[hi] / t_row[lo]) / np.log(mu_factors[hi] / mu_factors[lo])
    print(f"  {stem:22s} {slope:+.2f}")

# %% [markdown]
# **Finding.** Where friction alone limits the speed, every speed limit scales with
# sqrt(mu g), so the time falls as mu^-1/2 (dashed slope): the slick paper problems sit on
# it. The other curves flatten as mu grows, once the robot's top speed, wheel limits or
# the bottle's tipping take over; the printed slopes say where each file sits.

# %% [markdown]
# ## 2. Traversal time over the object's position on the tray
#
# The single block of the two open paper problems is moved over a 0.40 m x 0.30 m tray
# area around the axle midpoint (the waiter robot's tray size), everything else as in
# the file.

# %%
px_grid = np.linspace(-0.15, 0.25, ss.pick(17, 5))  # m, forward
py_grid = np.linspace(-0.15, 0.15, ss.pick(13, 4))  # m, to the left
heat_stems = ("paper_sine", "paper_sec62")
cases = [problems[stem].with_object(0, position=(px, py), region=None) for stem in heat_stems
         for py in py_grid for px in px_grid]
heat = np.array(sweep(traversal_time, cases)).reshape(len(heat_stems), len(py_grid),
                                                       len(px_grid))

fig, axes = plt.subplots(1, 2, figsize=(14, 5), layout="constrained")
for ax, stem, grid in zip(axes, heat_stems, heat, strict=True):
    mesh = ax.pcolormesh(px_grid, py_grid, grid, shading="nearest", cmap="viridis")
    fig.colorbar(mesh, ax=ax, label="traversal time [s]")
    ax.contour(px_grid, py_grid, grid, colors="w", linewidths=0.6, alpha=0.7)
    pos = problems[stem].objects[0].position
    ax.plot(*pos, "r*", ms=14, mec="k", label="the file's position")
    ax.plot(0, 0, "k+", ms=12, mew=2, label="axle midpoint")
    ax.set_aspect("equal")
    ss.label_axes(ax, f"{stem}: traversal time against where the block stands",
                  "position forward of the axle x [m]", "position left of the axle y [m]")
plt.show()

i_x0 = int(np.argmin(np.abs(px_grid)))  # column nearest x = 0
j_y0 = int(np.argmin(np.abs(py_grid)))  # row nearest y = 0
for stem, grid in zip(heat_stems, heat, strict=True):
    j, i = np.unravel_index(np.nanargmin(grid), grid.shape)
    print(f"{stem}: fastest at ({px_grid[i]:+.2f}, {py_grid[j]:+.2f}) m with "
          f"{np.nanmin(grid):.2f} s, slowest {np.nanmax(grid):.2f} s "
          f"({100 * (np.nanmax(grid) / np.nanmin(grid) - 1):.0f} % more)")
    along_x, along_y = grid[j_y0, :], grid[:, i_x0]
    print(f"    spread moving forward/back on y = 0: {np.ptp(along_x):.2f} s; "
          f"moving sideways on x = 0: {np.ptp(along_y):.2f} s")

# %% [markdown]
# **Finding.** Where the block stands changes the traversal time by the spread printed
# above, and the map is far from round about the axle midpoint. Standing ahead of or
# behind the axle puts the block on a lever arm for the yaw acceleration of every change
# of curvature, which acts along the direction of travel, where braking and accelerating
# also need the friction budget. Standing to one side moves it towards or away from the
# centre of each turn: the inside of a course's tightest bends is favoured, the outside
# penalised, so the best place depends on which way the course turns (printout: the
# fastest place and the two spreads).

# %% [markdown]
# ## 3. When the real mu is lower than the planned one
#
# The tracked plan on every course, with the simulated contacts' friction a fraction of
# the file's (`friction_scale`); the plan and the limiter keep the file's mu, so each
# course's tracked plan is made once and driven at every friction.

# %%
plans = ss.plans_of(problems)
scales = ss.pick((1.0, 0.95, 0.9, 0.85, 0.8, 0.7, 0.6), (1.0, 0.9, 0.8))
cases = [(p, "plan", {"friction_scale": s, "plans": plans[stem]})
         for stem, p in problems.items() for s in scales]
scale_records = np.array(sweep(run_metrics, cases), dtype=object).reshape(len(problems),
                                                                          len(scales))
nominal = {stem: recs[0] for stem, recs in zip(problems, scale_records, strict=True)}
assert all(ss.slip_free(r) for r in nominal.values()), nominal  # at the planned mu

fig, (ax_d, ax_u) = plt.subplots(1, 2, figsize=(14, 4.6), layout="constrained")
for stem, recs in zip(problems, scale_records, strict=True):
    slid = [1e3 * r["slip_distance_m"] for r in recs]
    util = [r["max_friction_utilisation"] for r in recs]
    ax_d.plot(scales, slid, "o-", label=stem)
    ax_u.plot(scales, util, "o-", label=stem)
ax_u.axhline(1.0, color="k", ls="--", lw=0.8, label="break-away (1)")
ax_d.set_yscale("symlog", linthresh=1.0)
ax_u.set_yscale("log")
for ax in (ax_d, ax_u):
    ax.invert_xaxis()
ss.label_axes(ax_d, "Distance slid by the load, tracked plan",
              "real mu / the file's mu [-]", "largest distance slid [mm] (symlog)")
ss.label_axes(ax_u, "Peak friction utilisation against the real mu",
              "real mu / the file's mu [-]", "peak utilisation [-] (log)")
plt.show()

def first_scale(recs, happened):
    """The largest real mu / file mu of the grid at which ``happened(record)``, as text."""
    first = next((s for s, r in zip(scales, recs, strict=True) if happened(r)), None)
    return f"below {min(scales)}" if first is None else f"{first}"


for stem, recs in zip(problems, scale_records, strict=True):
    lost_by = "the tray's edge" if problems[stem].tray is not None else "max_slip_distance"
    print(f"  {stem:22s} the load first slips at real mu = "
          f"{first_scale(recs, lambda r: r['slip_events'])} x the file's, is first lost "
          f"({lost_by}) at {first_scale(recs, lambda r: not r['load_intact'])} x")

# %% [markdown]
# **Finding.** The tracked plan has no margin left for friction: it budgets what the servo
# and the guidance add exactly and rides the friction limit, so on the problems where
# friction binds and the file asks for no margin, any friction below the planned one
# makes the block slide, and on the slick paper trays (no outline) it then slides until
# it counts as lost (further than `max_slip_distance` from its place; printout).
# Problems whose speed is set by the robot or by a
# margin in the file (`waiter_tray` plans with mu / 1.25) tolerate a correspondingly
# lower mu.

# %% [markdown]
# ### The margin needed
#
# For each real mu, the smallest `[plan] friction_margin` m (planning with mu / m) from
# which on no run in the grid slips. Planning with the real
# mu would be m = 1 / (real mu / file mu): the dotted line.

# %%
needed_scales = ss.pick((0.9, 0.8, 0.7), (0.8,))
margins = ss.pick((1.0, 1.1, 1.2, 1.35, 1.5, 1.7, 2.0, 2.4, 3.0), (1.0, 1.25))
# a run at the file's own margin and a friction of the sweep above is already there
done = {(stem, s, problems[stem].plan.friction_margin): rec
        for stem, recs in zip(problems, scale_records, strict=True)
        for s, rec in zip(scales, recs, strict=True)}
keys = [(stem, s, m) for stem in problems for s in needed_scales for m in margins]
todo = [k for k in keys if k not in done]
cases = [(problems[stem].with_plan(friction_margin=m), "plan", {"friction_scale": s})
         for stem, s, m in todo]
done.update(zip(todo, sweep(run_metrics, cases), strict=True))
margin_records = np.array([done[k] for k in keys], dtype=object).reshape(
    len(problems), len(needed_scales), len(margins))


def margin_needed(recs):
    """Smallest margin in the grid from which on every run is slip-free (None: none)."""
    ok = [ss.slip_free(r) for r in recs]
    for k in range(len(margins)):
        if all(ok[k:]):
            return margins[k], recs[k]
    return None, None


fig, ax = plt.subplots(figsize=(9, 4.8), layout="constrained")
rows = []
markers = "osD^vP"  # distinct markers: several problems can need the same margins
for k, (stem, per_scale) in enumerate(zip(problems, margin_records, strict=True)):
    needed = [margin_needed(recs) for recs in per_scale]
    ax.plot(needed_scales, [np.nan if m is None else m for m, _ in needed],
            marker=markers[k % len(markers)], ms=11 - 1.2 * k, mfc="none", mew=1.5,
            ls="-" if k % 2 == 0 else "--", label=stem)
    base = problems[stem]
    for s, (m, rec) in zip(needed_scales, needed, strict=True):
        t0 = nominal[stem]["completion_time_s"]
        rows.append([stem, f"{s:g}", f"{base.plan.friction_margin:g}",
                     ss.fmt(m, "g", f"> {max(margins):g}"),
                     f"{1 / s:.2f}",
                     f"{100 * (rec['completion_time_s'] / t0 - 1):+.0f} %" if rec else "-"])
s_line = np.linspace(min(needed_scales) - 0.05, 1.0, 20)
ax.plot(s_line, 1 / s_line, "k:", label="1 / (real mu / file mu)")
ax.invert_xaxis()
ss.label_axes(ax, "Friction margin needed for a slip-free tracked plan",
              "real mu / the file's mu [-]", "[plan] friction_margin needed [-]")
plt.show()
ss.show_markdown(ss.markdown_table(
    ["problem", "real mu / file mu", "file's margin", "margin needed", "1 / ratio",
     "time cost vs file margin, nominal mu"], rows, "lrrrrr"))

# %% [markdown]
# **Finding.** Planning with the real mu (the dotted line) is not always enough: on the
# problems where friction binds, the margin needed can exceed 1 / (real mu / file mu),
# because the tracked run's peak utilisation is not a fixed multiple of the plan's (the
# guidance starts turning into a bend while the plan still brakes at the limit, and the
# tracking margin is spent there). The table gives each problem's margin and what it
# costs in completion time; problems limited by the robot pay little or nothing.

# %% [markdown]
# ## Running the sweeps on a cluster
#
# `slipplan.sweep.sweep` hands its cases to `joblib.Parallel`, so any joblib backend runs
# the same sweep unchanged. With Dask (`pip install dask distributed`; not a slipplan
# dependency, and not run here):
#
# ```python
# import joblib
# from dask.distributed import Client
#
# from slipplan.sweep import sweep, traversal_time
#
# client = Client("tcp://scheduler.example.org:8786")  # or Client() for local workers
# with joblib.parallel_config(backend="dask"):
#     times = sweep(traversal_time, cases)  # the same call as in section 1
# ```
#
# The functions and cases must be picklable: problems, plans and the ready-made sweep
# functions (`traversal_time`, `run_metrics`) are. On one machine, `SLIPPLAN_JOBS=4` caps
# the local workers.
