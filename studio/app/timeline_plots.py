"""The Dataset tab's timeline: an episode's joints, action labels and events as uPlot charts
under the review panes, with a playhead that follows the scrubber.

Three charts share the episode's time axis [s from start]: measured (solid) against commanded
(dashed) joint positions; the action labels with the measured finger width; and an event lane
(gripper command changes, the safety filter's interventions, the trim) carrying the playhead.
Only the event lane is re-sent when the scrubber moves (a few dozen points), never the signals.
"""

from __future__ import annotations

import math

import numpy as np
import viser
import viser.uplot as up

from recorder.timeline import Timeline, resample

COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2")
JOINTS_TITLE = "Joints [rad]: measured (solid), commanded (dashed)"
ACTION_TITLE = "Action per step: translation [mm], rotation [deg]; finger width [cm]"
EVENTS_TITLE = "Events"
COMPARE_TITLE = "Compare joints [rad]"
EVENT_LEVELS = {"gripper": 3.0, "intervention": 2.0, "trim": 1.0}
EVENT_COLOURS = {"gripper": "#2ca02c", "intervention": "#d62728", "trim": "#7f7f7f"}
EVENT_LABELS = {"gripper": "gripper", "intervention": "filter", "trim": "trim"}
HEIGHT_PX = 170
_EPS_S = 1e-6  # the playhead is two points this far apart: a vertical line in uPlot


def _x_scale(duration_s: float) -> dict[str, up.Scale]:
    return {"x": {"time": False, "range": (0.0, max(duration_s, 1e-3))}}


def _line(label: str, colour: str, *, dash: bool = False, scale: str = "y") -> up.Series:
    s: up.Series = {"label": label, "stroke": colour, "width": 1.5, "scale": scale}
    if dash:
        s["dash"] = (5.0, 4.0)
    return s


def _marks(label: str, colour: str) -> up.Series:
    return {
        "label": label,
        "stroke": colour,
        "width": 0,
        "points": {"show": True, "size": 9, "fill": colour, "stroke": colour},
    }


def events_data(events: dict[str, np.ndarray], playhead_s: float) -> tuple[np.ndarray, ...]:
    """The event lane's aligned columns: x = every event time and the playhead, each kind's
    level at its own times (NaN elsewhere: not drawn), the playhead a vertical line."""
    xs = [np.asarray(events.get(k, ()), dtype=float) for k in EVENT_LEVELS]
    head = np.array([playhead_s, playhead_s + _EPS_S])
    x = np.concatenate([*xs, head])
    order = np.argsort(x, kind="stable")
    cols = []
    offset = 0
    for level, times in zip(EVENT_LEVELS.values(), xs, strict=True):
        col = np.full(len(x), np.nan)
        col[offset : offset + len(times)] = level
        cols.append(col[order])
        offset += len(times)
    now = np.full(len(x), np.nan)
    now[offset:] = (0.0, len(EVENT_LEVELS) + 1.0)
    return _f64(x[order], *cols, now[order])


def _f64(*cols: np.ndarray) -> tuple[np.ndarray, ...]:
    """Contiguous float64 columns: the page reads them as Float64Array views."""
    return tuple(np.ascontiguousarray(c, dtype=np.float64) for c in cols)


class TimelinePlots:
    """The three charts (in the GUI container open when constructed)."""

    def __init__(self, gui: viser.GuiApi) -> None:
        empty = np.array([0.0, 1.0])
        nan = np.full(2, np.nan)
        joints = [_line(f"q{i + 1}", c) for i, c in enumerate(COLOURS)]
        joints += [_line(f"cmd{i + 1}", c, dash=True) for i, c in enumerate(COLOURS)]
        self.joints = gui.add_uplot(
            (empty, *[nan] * 14),
            ({"label": "t [s]"}, *joints),
            title=JOINTS_TITLE,
            scales=_x_scale(1.0),
            legend={"show": True, "live": False},
            height=HEIGHT_PX,
        )
        action = [_line(n, c) for n, c in zip(("x", "y", "z"), COLOURS[:3], strict=True)]
        action += [
            _line(n, c, dash=True) for n, c in zip(("rx", "ry", "rz"), COLOURS[:3], strict=True)
        ]
        action.append(_line("width", "#333333", scale="cm"))
        self.action = gui.add_uplot(
            (empty, *[nan] * 7),
            ({"label": "t [s]"}, *action),
            title=ACTION_TITLE,
            scales={**_x_scale(1.0), "cm": {"auto": True}},
            axes=({}, {"label": "mm, deg"}, {"scale": "cm", "side": 1, "grid": {"show": False}}),
            legend={"show": True, "live": False},
            height=HEIGHT_PX,
        )
        marks = [_marks(EVENT_LABELS[k], EVENT_COLOURS[k]) for k in EVENT_LEVELS]
        self.events = gui.add_uplot(
            events_data({}, 0.0),
            ({"label": "t [s]"}, *marks, _line("now", "#000000")),
            title=EVENTS_TITLE,
            scales={**_x_scale(1.0), "y": {"range": (0.0, len(EVENT_LEVELS) + 1.0)}},
            axes=({}, {"show": False}),
            legend={"show": True, "live": False},
            height=90,
        )
        self._events: dict[str, np.ndarray] = {}

    def show(
        self,
        tl: Timeline,
        trim_s: tuple[float | None, float | None],
        *,
        playhead_s: float = 0.0,
    ) -> None:
        """Draw an episode; trim_s: the catalog's trim start / end [s] (None: untrimmed)."""
        scales = _x_scale(tl.duration_s)
        self.joints.scales = scales
        self.joints.data = _f64(tl.t, *tl.q.T, *tl.q_cmd.T)
        a = tl.action
        self.action.scales = {**scales, "cm": {"auto": True}}
        self.action.data = _f64(
            tl.t,
            *(a[:, :3].T * 1e3),
            *np.degrees(a[:, 3:6]).T,
            tl.gripper_m * 100.0,
        )
        trims = [t for t in trim_s if t is not None and math.isfinite(t)]
        self._events = {**tl.events, "trim": np.array(trims, dtype=float)}
        self.events.scales = {**scales, "y": {"range": (0.0, len(EVENT_LEVELS) + 1.0)}}
        self.playhead(playhead_s)

    def playhead(self, t_s: float) -> None:
        self.events.data = events_data(self._events, t_s)

    def clear(self) -> None:
        self._events = {}
        empty, nan = np.array([0.0, 1.0]), np.full(2, np.nan)
        self.joints.data = (empty, *[nan] * 14)
        self.action.data = (empty, *[nan] * 7)
        self.events.data = events_data({}, 0.0)


COMPARE_POINTS = 1000


class CompareChart:
    """Two episodes' measured joints on one time axis: the reviewed one solid, the other
    dashed (hidden until something is compared)."""

    def __init__(self, gui: viser.GuiApi) -> None:
        nan = np.full(2, np.nan)
        series = [_line(f"q{i + 1}", c) for i, c in enumerate(COLOURS)]
        series += [_line(f"other q{i + 1}", c, dash=True) for i, c in enumerate(COLOURS)]
        self.chart = gui.add_uplot(
            (np.array([0.0, 1.0]), *[nan] * 14),
            ({"label": "t [s]"}, *series),
            title=COMPARE_TITLE,
            scales=_x_scale(1.0),
            legend={"show": True, "live": False},
            height=HEIGHT_PX,
            visible=False,
        )

    def show(self, a: Timeline, b: Timeline, b_name: str) -> None:
        span = max(a.duration_s, b.duration_s)
        t = np.linspace(0.0, span, COMPARE_POINTS)
        self.chart.title = f"{COMPARE_TITLE}: this (solid), {b_name} (dashed)"
        self.chart.scales = _x_scale(span)
        self.chart.data = _f64(t, *resample(a, t).T, *resample(b, t).T)
        self.chart.visible = True

    def hide(self) -> None:
        self.chart.visible = False
