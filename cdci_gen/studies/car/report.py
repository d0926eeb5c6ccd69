"""The car study's summary as plain-text tables (for the terminal and the README)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from cdci_gen.studies.car.simulate import STATES
from cdci_gen.studies.common import METHOD_LABELS, text_table

UNITS = {"sx": "m", "sy": "m", "delta": "rad", "v": "m/s", "psi": "rad", "psi_dot": "rad/s",
         "beta": "rad"}
"""Unit of each state's width."""


def _width(value) -> str:
    return "-" if value is None else f"{value:.3g}"


def format_drive(data: Mapping) -> str:
    """One drive's tables: misses (median width) per method; the CIO's risks over time."""
    parts = [
        f"{data['drive']}, {data['duration_s']:g} s (speed {data['speed_m_s']['min']:.3g}-"
        f"{data['speed_m_s']['max']:.3g} m/s, heading turned {data['heading_turned_rad']:.1f} rad, "
        f"{data['sensor_instants']} sensor instants): misses of the truth (median width)"
    ]
    header = ["method", "estimated", "CPU s / sim s",
              *[f"{q} ({UNITS[q]})" for q in STATES]]
    rows = []
    for method, entry in data["methods"].items():
        cells = [METHOD_LABELS.get(method, method), f"{entry['estimated_share']:.1%}",
                 f"{entry['cpu_per_simulated_s']:.3f}"]
        cells += [f"{entry['misses'][q]} ({_width(entry['median_width'][q])})" for q in STATES]
        rows.append(cells)
    parts.append(text_table(header, rows))
    for method, entry in data["methods"].items():
        if entry.get("first_non_finite_s") is not None:
            parts.append(f"{METHOD_LABELS.get(method, method)}: non-finite bounds from t = "
                         f"{entry['first_non_finite_s']:g} s on (scored as misses)")
        if entry.get("failure"):
            f = entry["failure"]
            parts.append(f"{METHOD_LABELS.get(method, method)} stopped at t = {f['time']:g} s "
                         f"({f['state']}): {f['detail']}")
    for method in ("cio-memory", "cio-aware"):
        cio = data["methods"].get(method)
        if not (cio and cio.get("risk_at")):
            continue
        parts.append("")
        parts.append(f"{METHOD_LABELS[method]}: reported risk (width) at t; share of instants "
                     "after 10 s meeting the objective")
        header = ["t (s)", *STATES]
        rows = [
            [t, *[f"{risks[q]:.2g} ({_width(cio['width_at'][t][q])})" for q in STATES]]
            for t, risks in cio["risk_at"].items()
        ]
        for label, risks in cio.get("risk_max", {}).items():
            rows.append([f"max {label} s", *[f"{risks[q]:.2g}" for q in STATES]])
        met = cio["objective_met_after_10s"]
        rows.append(["met > 10 s", *["-" if met[q] is None else f"{met[q]:.0%}" for q in STATES]])
        parts.append(text_table(header, rows))
        if cio.get("all_met_after_10s") is not None:
            parts.append(f"every state meeting its objective at once: "
                         f"{cio['all_met_after_10s']:.1%} of the instants after 10 s")
    return "\n".join(parts)


def format_tables(drives: Sequence[Mapping], wall_time: float | None = None) -> str:
    """Every drive's tables, then the wall time."""
    parts = [format_drive(data) for data in drives]
    text = "\n\n".join(parts)
    if wall_time is not None:
        text += f"\n\nwall time {wall_time:.1f} s"
    return text
