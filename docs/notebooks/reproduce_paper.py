# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Reproducing the paper
#
# "Linear Quadratic-Based Computed-Torque Control of an Actuated Pendulum with Friction", section
# IV, step by step on the package's generated code: the gains of eq. (16), the closed-loop
# eigenvalues of eq. (19), the simulated tracking of Fig. 4 and the phase portrait of Fig. 2.
# Open it with `jupytext --to notebook docs/notebooks/reproduce_paper.py` (or in JupyterLab with
# jupytext installed); `pytest tests/test_notebooks.py` runs it, and the checks below are part of
# the test.

# %%
import matplotlib.pyplot as plt
import numpy as np

import pendulum
from pendulum.paper import figures

params = pendulum.PendulumParams()  # the paper's m, L, g, b (section II.B)
print(params)

# %% [markdown]
# ## The gains (eq. 16)
#
# Computed torque (eq. 12) leaves the double integrator θ̈ = v (eq. 13); the Riccati equation of
# the LQ problem with Q = diag(Q1, Q2) and R has the closed-form gains K1 = √(Q1/R),
# K2 = √(2 K1 + Q2/R). Section IV uses two weight sets:

# %%
sets = {"set 1: Q1 = Q2 = 20, R = 1": (20, 20, 1), "set 2: Q1 = Q2 = 5, R = 10": (5, 5, 10)}
gains = {label: pendulum.lq_gains(*weights) for label, weights in sets.items()}
for label, K in gains.items():
    print(f"{label}: K = {np.round(K, 4)}")

# the paper prints K1 = 4.72 for set 1, a misprint: eq. (16) gives sqrt(20) = 4.4721
np.testing.assert_allclose(gains["set 1: Q1 = Q2 = 20, R = 1"], [4.4721, 5.3800], atol=5e-5)
np.testing.assert_allclose(gains["set 2: Q1 = Q2 = 5, R = 10"], [0.7071, 1.3836], atol=5e-5)

# %% [markdown]
# ## The eigenvalues
#
# The error dynamics ë = −K1 e − K2 ė (eq. 18) have the eigenvalues −K2/2 ± √(K2²/4 − K1)
# (eq. 19): real and distinct for set 1 (no overshoot), complex for set 2 (a small overshoot).
# The open loop's equilibria (kπ, 0) alternate between a stable spiral and a saddle.

# %%
for label, K in gains.items():
    eig = pendulum.closed_loop_eigenvalues(K)
    print(f"{label}: {pendulum.eigenvalues_text(eig)} ({pendulum.eigen_class(eig)})")
for eq in pendulum.equilibria(params, ks=[0, 1]):
    print(f"open loop at ({eq.theta:.4f}, 0): {pendulum.eigenvalues_text(eq.eigenvalues)} -> {eq.kind}")

assert [e.kind for e in pendulum.equilibria(params, ks=[0, 1])] == ["stable spiral", "saddle"]

# %% [markdown]
# ## The simulation
#
# Both gain sets track the paper's reference θd = 0.1 cos(πt/2) from rest (x0 = 0, which the
# paper does not state) for 10 s, RK4 with dt = 1 ms, on the generated C.

# %%
runs = [
    (label, pendulum.simulate(pendulum.Controller.lq(*sets[label]), t_final=10.0, dt=1e-3)) for label in sets
]
for label, run in runs:
    print(
        f"{label}: overshoot {run.overshoot():.3g} %, rms e {run.rms_error:.4f} rad, "
        f"max |e| after 5 s {run.max_abs_error_after:.2g} rad, max |tau| {run.max_abs_torque:.4f} N m"
    )

assert runs[0][1].overshoot() == 0.0 and 0.5 < runs[1][1].overshoot() < 2.0

# %% [markdown]
# ## Fig. 4 and the torque, in subplots of our own
#
# Every function of `pendulum.paper.figures` takes `ax=` (or `axes=` for those of several panels), so
# the paper's figures can go into any layout:

# %%
fig, (left, right) = plt.subplots(1, 2, figsize=(12, 4.2), layout="constrained")
figures.position_tracking_figure(runs, ax=left)
figures.torque_figure(runs, ax=right)
plt.show()

# %% [markdown]
# ## Fig. 2: the phase portrait
#
# The streamlines of the open-loop drift f(x) (eq. 7, u = 0) with each equilibrium marked by its
# class.

# %%
fig, ax = plt.subplots(figsize=(8, 4.5), layout="constrained")
figures.phase_portrait_figure(params, ax=ax)
plt.show()

# %% [markdown]
# ## The same controller on a 2-link arm
#
# `pendulum.mechanism("arm2")` runs the same design on each joint; `figures.animate` draws any
# planar chain from its joint angles and link lengths (here into a GIF in a temporary folder).

# %%
import tempfile  # noqa: E402
from pathlib import Path  # noqa: E402

from PIL import Image  # noqa: E402

arm = pendulum.mechanism("arm2")
swing = arm.simulate([0.6, -0.4, 0.0, 0.0], K=arm.lq_gains(20, 20, 1), t_final=2.0)
with tempfile.TemporaryDirectory() as folder:
    gif = figures.animate(swing, arm, Path(folder) / "arm2.gif")
    with Image.open(gif) as image:
        print(f"{gif.name}: {image.n_frames} frames of {image.size[0]} x {image.size[1]} px")
        assert image.n_frames == 51
