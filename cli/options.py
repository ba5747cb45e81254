"""Options that more than one command takes with the same meaning and default."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import click

from hapnet.core.receive import WAVE_FILTER_HZ
from hapnet.core.wave import WAVE_IMPEDANCE_N_S_PER_M

Decorator = Callable[[Callable[..., Any]], Callable[..., Any]]


def impedance_option(help_text: str = "Wave impedance b in N·s/m.") -> Decorator:
    """``--b``, stored as ``b_n_s_per_m``."""
    return click.option(
        "--b",
        "b_n_s_per_m",
        type=float,
        default=WAVE_IMPEDANCE_N_S_PER_M,
        show_default=True,
        help=help_text,
    )


def wave_filter_option(help_text: str) -> Decorator:
    """``--wave-filter-hz``: the passive low-pass on each received wave."""
    return click.option(
        "--wave-filter-hz",
        type=float,
        default=WAVE_FILTER_HZ,
        show_default=True,
        metavar="HZ",
        help=help_text,
    )


def mm_added_compliance_option(help_text: str = "") -> Decorator:
    """``--mm-added-compliance-mm-per-n``: mm's declared series compliance (DESIGN.md §10)."""
    return click.option(
        "--mm-added-compliance-mm-per-n",
        "mm_added_compliance_mm_per_n",
        type=float,
        default=0.0,
        show_default=True,
        metavar="C",
        help="mm only: render the model in series with C mm/N, to match the raw standard's "
        "displayed compliance (0: the model as estimated)." + help_text,
    )
