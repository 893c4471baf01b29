"""The scenario figures stay readable: a law far off the others (one that diverged, a start-up
spike) cannot set a panel's axis and is marked instead, and laws whose curves coincide are
drawn in line styles of their own."""
from __future__ import annotations

import numpy as np

from scenarios.analysis.plots import _clip, _style, plt


def _panel(curves):
    fig, ax = plt.subplots()
    for name, t, y in curves:
        ax.plot(t, y, label=name)
    _clip(ax, curves)
    texts = [a.get_text() for a in ax.texts]
    limits = ax.get_ylim()
    plt.close(fig)
    return limits, texts


def test_a_diverged_laws_spike_is_marked_not_the_axis():
    t = np.linspace(0.0, 60.0, 3000)
    calm = [("PID", t, np.sin(t)), ("LogBLF", t, 1.2 * np.sin(t)), ("CTC", t, 0.8 * np.cos(t))]
    spike = ("PC", np.array([0.0, 2e-4, 4e-4]), np.array([0.0, -3e4, 8.7e15]))
    (lo, hi), texts = _panel(calm + [spike])
    assert -2.0 < lo < -1.2 and 1.2 < hi < 2.0
    assert texts == ["beyond the axis: PC from 0.0002 s (max |·| 8.7e+15)"]
    nan = ("PC+limit", t[:10], np.array([0.0] * 9 + [np.nan]))      # a non-finite end
    (lo, hi), texts = _panel(calm + [spike, nan])
    assert hi < 2.0 and texts[0].count(" from ") == 2 and "PC+limit from 0.18 s" in texts[0]
    (lo, hi), texts = _panel(calm)                 # nothing far off: matplotlib's limits
    assert texts == [] and hi >= 1.2


def test_a_tracking_panel_spans_the_reference_whatever_the_laws_do():
    """Most laws diverging (their peaks the median) still cannot set a tracking axis: it
    spans x_d and half its span again, and every law that leaves it is named."""
    t = np.linspace(0.0, 60.0, 3000)
    x_d = np.cos(t / 15.7) - 1.0
    gone = [(f"L{k}", t, np.where(t < 30.0, x_d, -20.0 * k)) for k in range(1, 6)]
    fig, ax = plt.subplots()
    _clip(ax, gone + [("PC+limit", t, x_d)], around=x_d)
    lo, hi = ax.get_ylim()
    note = [a.get_text() for a in ax.texts]
    plt.close(fig)
    assert -3.5 < lo < -2.9 and 0.9 < hi < 1.1
    assert len(note) == 1 and note[0].count(" from 30 s") == 5 and "PC+limit" not in note[0]


def test_every_law_of_a_figure_has_its_own_line():
    lines = [(_style(c)["color"], _style(c)["ls"]) for c in range(9)]
    assert len(set(lines)) == 9
    assert len({_style(c)["ls"] for c in range(4)}) == 4    # coinciding curves stay visible
