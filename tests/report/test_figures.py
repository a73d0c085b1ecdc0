"""dcomm.report.figures: a hue per channel, shades within one, legends that fit (the tasks'
own figures: tests/tasks/)."""

from __future__ import annotations

import colorsys
import itertools
import json

import matplotlib.pyplot as plt
import numpy as np
import pytest

from dcomm.report.arms import Arm
from dcomm.report.figures import CHANNEL_COLORS, channel_colors, legend_below, palette

MIN_RGB_DISTANCE = 0.3  # Euclidean, RGB in [0, 1]: real blue and M=16 red are 0.8 apart


def _arm(name: str, label: str, **cfg) -> Arm:
    config = {"task": {"name": "cora"}, "channel": {"name": name, **cfg.pop("channel", {})}, **cfg}
    return Arm(key=json.dumps(config, sort_keys=True), task="cora", channel=name, channel_label=label, config=config,
               runs=[])


def _dist(a, b) -> float:
    return float(np.linalg.norm(np.subtract(a, b)))


def test_every_channel_has_its_own_colour_and_its_series_shades_of_it():
    arms = [_arm("real", "real", model={"hidden": 8}), _arm("real", "real", model={"hidden": 1}),
            *[_arm("discrete", f"M={m}", channel={"levels": m}) for m in (16, 8, 4, 2)],
            *[_arm("bernoulli", f"RCL {b} bits", channel={"bits": b}) for b in (40, 20, 10)],
            *[_arm("gumbel", f"Gumbel M={m}", channel={"levels": m}) for m in (16, 8, 4, 2)], _arm("none", "none"),
            _arm("smoke", "smoke signals"), _arm("pigeon", "pigeon post")]
    styles = palette(arms)
    for a, b in itertools.combinations(arms, 2):
        if a.channel != b.channel:
            assert _dist(styles[a.key].color, styles[b.key].color) >= MIN_RGB_DISTANCE, (a.key, b.key)
        else:
            assert styles[a.key].color != styles[b.key].color  # shades of one hue...
            assert styles[a.key].linestyle != styles[b.key].linestyle  # ...and another line style
    hues = {}
    for a in arms:
        h, light, s = colorsys.rgb_to_hls(*styles[a.key].color)
        if s > 0.1:
            hues.setdefault(a.channel, set()).add(round(h, 3))
    assert all(len(h) == 1 for h in hues.values())  # one hue per channel
    names = [*CHANNEL_COLORS, "smoke", "pigeon"]
    base = channel_colors(names)
    chromatic = [colorsys.rgb_to_hls(*base[n])[0] for n in names if n != "none"]
    gaps = [min(abs(a - b), 1 - abs(a - b)) for a, b in itertools.combinations(chromatic, 2)]
    assert min(gaps) > 0.04  # distinct hues (> 14 degrees apart)


def test_unknown_channels_get_further_distinct_colours():
    names = [f"chan{i}" for i in range(12)]
    colors = channel_colors(names)
    assert len(set(colors.values())) == 12
    known = [channel_colors([c])[c] for c in CHANNEL_COLORS]
    for c in list(colors.values())[:4]:  # the first few new ones stay clear of the known channels' hues
        assert min(_dist(c, k) for k in known) >= MIN_RGB_DISTANCE
    assert min(_dist(a, b) for a, b in itertools.combinations(colors.values(), 2)) > 0.05


@pytest.mark.parametrize("chars, cols", [(12, 4), (95, 2)])
def test_the_legend_takes_the_columns_the_width_holds_and_sits_under_the_panels(chars, cols):
    fig, axes = plt.subplots(1, 4, figsize=(18.4, 4.8))
    for i in range(11):  # fig7 of the cora_wire page: 11 entries, labels of up to 95 characters
        for ax in axes:
            ax.plot([0, 1], [i, i + 1], label=f"arm {i:2d} " + "x" * (chars - 7))
    legend_below(fig, axes, 4)
    fig.canvas.draw()
    (legend,), renderer = fig.legends, fig.canvas.get_renderer()
    box, page = legend.get_window_extent(renderer), fig.bbox
    assert legend._ncols == cols and len(legend.get_texts()) == 11
    assert page.x0 <= box.x0 and box.x1 <= page.x1 and page.y0 <= box.y0  # nothing cut at the sides
    assert box.y1 < min(ax.get_tightbbox(renderer).y0 for ax in axes)  # under the panels, tick labels included
    assert fig.get_figheight() > 4.8  # the figure grew by the legend, the panels kept their height
    plt.close(fig)
