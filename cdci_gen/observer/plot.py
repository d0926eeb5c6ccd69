"""The ``--plot`` figure: each state's interval over time, with the readings.

One panel per state: the corrected interval as a band, and the readings of
every sensor measuring that state directly as vertical bars. Drawn with
matplotlib's Agg backend (no display needed) and written atomically.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from cdci_gen.observer.logs import MeasurementLog
from cdci_gen.observer.observer import ObserverResult
from cdci_gen.observer.scenario import Scenario


def plot_estimates(
    path: str | os.PathLike[str], result: ObserverResult, log: MeasurementLog,
    scenario: Scenario,
) -> Path:
    """Draw the estimates of a run and write them as a PNG.

    Parameters
    ----------
    path : path-like
        The PNG file, replaced only once complete.
    result : ObserverResult
        The run's estimates.
    log : MeasurementLog
        The readings (those of sensors measuring a state are drawn).
    scenario : Scenario
        Says which sensor measures which state.

    Returns
    -------
    pathlib.Path
        The written file.
    """
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    n = len(result.states)
    figure = Figure(figsize=(9, 2.4 * n), layout="constrained")
    axes = figure.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    measures = {s.name: s.state for s in scenario.sensors if s.state is not None}
    for i, (ax, state) in enumerate(zip(axes, result.states, strict=True)):
        ax.fill_between(result.times, result.lower[:, i], result.upper[:, i], step=None,
                        alpha=0.35, color="tab:blue", label="estimate")
        for channel in sorted({c for c, s in measures.items() if s == state}):
            rows = [r for r in log if r.channel == channel]
            times = np.array([r.time for r in rows])
            ax.vlines(times, [r.lower for r in rows], [r.upper for r in rows], color="tab:orange",
                      linewidth=0.6, alpha=0.6, label=channel)
        ax.set_ylabel(state)
        ax.legend(loc="upper right", fontsize="small")
    axes[-1].set_xlabel("time (s)")
    if result.condition is not None:
        figure.suptitle(str(result.condition), fontsize="small")
    path = Path(path)
    handle, temporary = tempfile.mkstemp(dir=path.parent if str(path.parent) else ".",
                                         prefix=f".{path.name}.", suffix=".png")
    os.close(handle)
    try:
        figure.savefig(temporary, dpi=110, format="png")
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    return path
