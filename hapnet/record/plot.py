"""``hapnet replay --plot``: signals, waves, energy margins and bit rate over time (matplotlib)."""

from __future__ import annotations

from typing import Any

from hapnet.record.reader import LogData
from hapnet.record.report import per_second_bitrate


def draw_logs(logs: list[LogData], plt: Any) -> Any:
    """One column of five panels for one or two logs (DoF 0); returns the figure."""
    figure, axes = plt.subplots(5, 1, figsize=(10, 13), sharex=True)
    start_ns = min(int(log.energy.time_ns[0]) for log in logs if len(log.energy))
    config = logs[0].config
    figure.suptitle(f"hapnet replay: {config['codec']} k={config['k']}")
    for log in logs:
        role = log.role
        t = (log.energy.times() - start_ns) / 1e9
        ts = (log.signals.times() - start_ns) / 1e9
        axes[0].plot(ts, log.signals.array("position_m")[:, 0] * 1e3, label=f"{role} x")
        axes[1].plot(ts, log.signals.array("force_n")[:, 0], label=f"{role} f")
        axes[2].plot(ts, log.signals.array("wave_out")[:, 0], label=f"{role} wave out")
        axes[2].plot(ts, log.signals.array("wave_in")[:, 0], label=f"{role} wave in", alpha=0.7)
        energy = log.energy
        tx_margin = energy.array("enc_in_j")[:, 0] - energy.array("enc_out_j")[:, 0]
        rx_margin = energy.array("dec_credit_j")[:, 0] - energy.array("dec_out_j")[:, 0]
        axes[3].plot(t, tx_margin, label=f"{role} tx: E_in − E_out (mirror)")
        axes[3].plot(t, rx_margin, label=f"{role} rx: credit − debit", linestyle="--")
        seconds, bps = per_second_bitrate(log, start_ns)
        axes[4].stairs(bps / 1e3, [*seconds, len(seconds)], baseline=None, label=f"{role} tx")
    axes[0].set_ylabel("position (mm)")
    axes[1].set_ylabel("force (N)")
    axes[2].set_ylabel("wave (√W)")
    axes[3].set_ylabel("margin (J)")
    axes[4].set_ylabel("bit rate (kbit/s)")
    axes[4].set_xlabel("time (s)")
    for axis in axes:
        axis.legend(loc="upper right", fontsize="small")
        axis.grid(alpha=0.3)
    figure.tight_layout()
    return figure
