"""Figures of a closed-loop run, like the paper's Fig. 7 and 8 (matplotlib, optional extra)."""

from __future__ import annotations

from typing import Any

import numpy as np

from hapnet.sim.loop import SimRun


def draw_run(run: SimRun, plt: Any) -> Any:
    """Positions, forces, both wave paths and both energy margins of DoF 0; returns the figure."""
    t = run.traces
    time_s = np.arange(t.hsi_position_m.shape[0]) * run.config.ts_s
    figure, axes = plt.subplots(5, 1, figsize=(10, 12), sharex=True)
    c = run.config
    figure.suptitle(
        f"hapnet simulate: {c.codec} k={c.k}, {run.config.environment.name}, "
        f"delay {c.delay_ms:g} ms"
    )
    axes[0].plot(time_s, t.hsi_position_m[:, 0] * 1e3, label="HSI x")
    axes[0].plot(time_s, t.to_position_m[:, 0] * 1e3, label="TO x")
    axes[0].set_ylabel("position (mm)")
    axes[1].plot(time_s, t.hsi_force_n[:, 0], label="displayed f_c")
    axes[1].plot(time_s, t.to_force_n[:, 0], label="contact f_t")
    axes[1].set_ylabel("force (N)")
    axes[2].plot(time_s, t.g_l[:, 0], label="g_l sent")
    axes[2].plot(time_s, t.g_r[:, 0], label="g_r decoded")
    axes[2].set_ylabel("command wave (√W)")
    axes[3].plot(time_s, t.h_r[:, 0], label="h_r sent")
    axes[3].plot(time_s, t.h_l[:, 0], label="h_l decoded")
    axes[3].set_ylabel("reflection wave (√W)")
    axes[4].plot(time_s, t.command_in_j[:, 0] - t.command_out_j[:, 0], label="command path")
    axes[4].plot(
        time_s, t.reflection_in_j[:, 0] - t.reflection_out_j[:, 0], label="reflection path"
    )
    axes[4].set_ylabel("margin E_in − E_out (J)")
    axes[4].set_xlabel("time (s)")
    for axis in axes:
        axis.legend(loc="upper right", fontsize=8)
        axis.grid(alpha=0.3)
    figure.tight_layout()
    return figure
