"""What every figure must satisfy for a reviewer to read it without the table.

:func:`check_figure` asserts, for a drawn matplotlib Figure: the axes have
the expected labels; each legend's entries are the expected ones; and every
legend entry's artist is *visible* — toggling it off changes the rendered
pixels of its axes (an empty artist, one outside the axes' limits, or one
drawn exactly under another changes none). Rendered once at low
resolution; each check redraws only the artist's axes.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.container import Container

DPI = 40
"""Resolution of the check's renderings (dots per inch)."""

MIN_PIXELS = 4
"""Least number of pixels an artist must change to count as visible at :data:`DPI`."""


def render(figure) -> np.ndarray:
    canvas = FigureCanvasAgg(figure)
    figure.set_dpi(DPI)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba()).copy()


def _artists(handle) -> list:
    if isinstance(handle, Container):
        return [a for a in handle.get_children() if a is not None]
    return [handle]


def legend_entries(ax) -> dict[str, object]:
    """Label -> artist of each entry of the axes' legend (asserting the legend shows them)."""
    legend = ax.get_legend()
    assert legend is not None, f"axes {ax.get_title()!r} has no legend"
    handles, labels = ax.get_legend_handles_labels()
    artists = dict(zip(labels, handles, strict=True))
    assert len(artists) == len(labels), f"repeated legend labels: {labels}"
    shown = [t.get_text() for t in legend.get_texts()]
    assert sorted(shown) == sorted(labels), (shown, labels)
    return {label: artists[label] for label in shown}


def changed_pixels(figure, ax, handle) -> int:
    """How many pixels of ``ax`` the artist(s) behind one legend handle change when drawn.

    The figure must have been rendered (:func:`render`); only ``ax`` is
    redrawn, without the artists, then with them again.
    """
    canvas = figure.canvas
    renderer = canvas.get_renderer()
    box = ax.bbox
    height = canvas.buffer_rgba().shape[0]
    rows = slice(int(height - box.y1), int(height - box.y0))
    cols = slice(int(box.x0), int(box.x1))
    before = np.asarray(canvas.buffer_rgba())[rows, cols].copy()
    artists = _artists(handle)
    states = [a.get_visible() for a in artists]
    for artist in artists:
        artist.set_visible(False)
    try:
        ax.draw(renderer)
        after = np.asarray(canvas.buffer_rgba())[rows, cols].copy()
    finally:
        for artist, state in zip(artists, states, strict=True):
            artist.set_visible(state)
        ax.draw(renderer)
    return int(np.count_nonzero(np.any(before != after, axis=-1)))


def check_figure(
    figure,
    *,
    xlabels: Iterable[str] = (),
    ylabels: Iterable[str] = (),
    legends: Iterable[Iterable[str]] = (),
    titles: Iterable[str] = (),
) -> dict[str, int]:
    """Assert labels, legend entries and the visibility of every legend entry's artist.

    Each of ``xlabels``, ``ylabels``, ``titles`` must be a substring of some
    axes' label or title (or the figure's suptitle); each set in
    ``legends`` must be the entries of one axes' legend, in order (an
    entry is matched by its start). Returns the changed pixels per entry.
    """
    axes = figure.get_axes()
    found_x = [ax.get_xlabel() for ax in axes]
    found_y = [ax.get_ylabel() for ax in axes]
    found_t = [ax.get_title() for ax in axes]
    if figure._suptitle is not None:
        found_t.append(figure._suptitle.get_text())
    for wanted, found in ((xlabels, found_x), (ylabels, found_y), (titles, found_t)):
        for text in wanted:
            assert any(text in label for label in found), (text, found)
    entries = [legend_entries(ax) for ax in axes if ax.get_legend() is not None]
    for wanted in legends:
        wanted = list(wanted)
        assert any(
            len(e) == len(wanted)
            and all(label.startswith(w) for label, w in zip(e, wanted, strict=True))
            for e in entries
        ), (wanted, [list(e) for e in entries])
    pixels = {}
    render(figure)
    figure.set_layout_engine("none")  # laid out once: hiding an artist must not move the axes
    for ax in axes:
        if ax.get_legend() is None:
            continue
        for label, handle in legend_entries(ax).items():
            pixels[label] = changed = changed_pixels(figure, ax, handle)
            assert changed >= MIN_PIXELS, f"legend entry {label!r}: its artist is not visible"
    return pixels
