"""The explore page: a Dash app over harness.explore.compute (layout and callbacks only).

Dash (Flask + React + Plotly) is the library FMPy's own web app uses; its callbacks are plain
Python functions of the inputs, so the page is a thin layer over compute.  Figures are built
as plain dicts of numpy arrays (no plotly.graph_objects validation, and plotly's JSON encoder
takes arrays whole, where it walks lists item by item: both cost more than the model).
"""
from __future__ import annotations

import math
import threading
from typing import Dict

import numpy as np
from dash import Dash, Input, Output, State, ctx, dcc, html, no_update
from dash.exceptions import PreventUpdate

from fmu_src import truckcab_model as tm
from harness import frequency
from harness.explore import compute as c
from harness.explore import modeshapes

METRIC_ROWS = (  # key, label, page unit, factor from SI, digits (as `truckcab analyze`'s table)
    ("az_wk_rms", "seat vertical, Wk (ISO 2631-1:1997)", "m/s²", 1.0, 4),
    ("ax_wd_rms", "seat longitudinal, Wd", "m/s²", 1.0, 4),
    ("az_w85_rms", "seat vertical, older ISO (the paper's)", "m/s²", 1.0, 4),
    ("ax_w85_rms", "seat longitudinal, older ISO", "m/s²", 1.0, 4),
    ("defl_front_rms", "front mount deflection rms", "mm", 1e3, 3),
    ("defl_rear_rms", "rear mount deflection rms", "mm", 1e3, 3),
)
TYPE_COLORS = {"conventional": "#1f77b4", "eic": "#d62728", "ecd": "#2ca02c"}
_BOX = {"border": "1px solid #ddd", "borderRadius": "6px", "padding": "8px 12px", "marginBottom": "10px",
        "background": "white"}


def _fmt(v: float) -> str:
    return f"{v:.4g}"


def _slider_marks(lo: float, hi: float) -> Dict[float, str]:
    marks = {}
    wide = math.log10(hi / lo) > 2.5           # more than 2.5 decades: decades only, so the labels fit
    for m in ((1, 10, 100, 1000, 10000, 100000) if wide else
              (0.5, 1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 2000, 5000)):
        if lo <= m <= hi:
            marks[round(math.log10(m), 6)] = f"{m:g}"
    return marks


def _variable_row(name: str, value_si: float):
    lo, hi = c.SLIDER_RANGE[name]
    page = c.to_page(name, value_si)
    return html.Div(id=f"row-{name}", style={"marginBottom": "6px"}, children=[
        html.Div(style={"display": "flex", "alignItems": "center", "gap": "8px"}, children=[
            html.Label(f"{c.LABELS[name]}, {c.PAGE_UNITS[name]}", htmlFor=f"input-{name}", style={"flex": "1"}),
            dcc.Input(id=f"input-{name}", type="text", value=_fmt(page), debounce=True,
                      style={"width": "90px", "textAlign": "right"}),
        ]),
        dcc.Slider(id=f"slider-{name}", min=math.log10(lo), max=math.log10(hi), step=0.005,
                   value=min(max(math.log10(page), math.log10(lo)), math.log10(hi)),
                   marks=_slider_marks(lo, hi), updatemode="drag", included=False, allow_direct_input=False),
    ])


def layout(reading: str):
    presets = c.presets()
    return html.Div(style={"fontFamily": "system-ui, sans-serif", "fontSize": "14px", "background": "#f6f7f9",
                           "padding": "10px"}, children=[
        html.H2("TruckCab explore: cab suspension design", style={"margin": "4px 0 10px 0"}),
        html.Div(style={"display": "flex", "gap": "12px", "alignItems": "flex-start"}, children=[
            # -- the design -------------------------------------------------------------
            html.Div(style={"width": "360px", "flex": "none"}, children=[
                html.Div(style=_BOX, children=[
                    html.Label("preset"),
                    dcc.Dropdown(id="preset", options=[{"label": k, "value": k} for k in presets],
                                 placeholder="baseline or a Table 3 optimum", clearable=True),
                    html.Label("mount type", style={"display": "block", "marginTop": "8px"}),
                    dcc.RadioItems(id="suspension", value="conventional", inline=True,
                                   options=[{"label": s if s == "conventional" else s.upper(), "value": s}
                                            for s in tm.SUSPENSION_TYPES]),
                ]),
                html.Div(style=_BOX, children=[_variable_row(n, tm.DEFAULTS[n]) for n in c.VARIABLES]),
                html.Div(style=_BOX, children=[
                    html.Div(style={"display": "flex", "alignItems": "center", "gap": "8px"}, children=[
                        html.Label("speed, km/h", htmlFor="input-speed", style={"flex": "1"}),
                        dcc.Input(id="input-speed", type="text", value="80", debounce=True,
                                  style={"width": "90px", "textAlign": "right"}),
                    ]),
                    dcc.Slider(id="speed", min=c.SPEED_RANGE_KMH[0], max=c.SPEED_RANGE_KMH[1], step=5, value=80,
                               marks={v: str(v) for v in range(20, 121, 20)}, updatemode="drag",
                               allow_direct_input=False),
                    html.Div(style={"display": "flex", "gap": "10px"}, children=[
                        html.Div(style={"flex": "1"}, children=[
                            html.Label("road"),
                            dcc.Dropdown(id="road", value="paper", clearable=False,
                                         options=[{"label": r, "value": r} for r in c.ROADS])]),
                        html.Div(style={"flex": "1"}, children=[
                            html.Label("reading"),
                            dcc.RadioItems(id="reading", value=reading, inline=True,
                                           options=[{"label": r, "value": r} for r in ("stated", "paper")])]),
                    ]),
                ]),
                html.Div(id="message", role="alert",
                         style={"color": "#b00020", "whiteSpace": "pre-wrap", "minHeight": "1em"}),
                html.Div(style=_BOX, children=[
                    html.B("downloads"), html.Br(),
                    html.Button("design (--set line)", id="btn-design"), " ",
                    html.Button("study (TOML)", id="btn-toml"),
                    html.Pre(id="set-line", style={"whiteSpace": "pre-wrap", "fontSize": "11px", "margin": "6px 0"}),
                    dcc.Download(id="download-design"), dcc.Download(id="download-toml"),
                ]),
            ]),
            # -- the answer -------------------------------------------------------------
            html.Div(style={"flex": "1", "minWidth": "0"}, children=[
                html.Div(style={"display": "flex", "gap": "12px"}, children=[
                    html.Div(style={**_BOX, "flex": "none", "width": "420px"}, children=[
                        html.B("ride metrics (exact, frequency domain: truckcab analyze)"),
                        html.Table(id="metrics", style={"width": "100%", "marginTop": "4px"}, children=[
                            html.Tr([html.Td(label), html.Td(id=f"metric-{key}", style={"textAlign": "right",
                                                                                         "fontWeight": "bold"}),
                                     html.Td(unit)])
                            for key, label, unit, _, _ in METRIC_ROWS]),
                        html.Div(id="comfort", style={"marginTop": "6px"}),
                    ]),
                    html.Div(style={**_BOX, "flex": "1"}, children=[
                        dcc.Graph(id="tradeoff-graph", config={"displayModeBar": False}, style={"height": "250px"})]),
                ]),
                html.Div(style=_BOX, children=[
                    dcc.Graph(id="psd-graph", config={"displayModeBar": False}, style={"height": "300px"})]),
                html.Div(style={"display": "flex", "gap": "12px"}, children=[
                    html.Div(style={**_BOX, "flex": "none", "width": "420px"}, children=[
                        html.B("modes (truckcab modes)"),
                        html.Table(id="modes-table", style={"width": "100%", "fontSize": "12px"}),
                    ]),
                    html.Div(style={**_BOX, "flex": "1"}, children=[
                        dcc.Dropdown(id="mode-select", value=0, clearable=False, options=[]),
                        dcc.Graph(id="mode-graph", config={"displayModeBar": False}, style={"height": "230px"})]),
                ]),
                html.Div(style=_BOX, children=[
                    html.B("time-domain ride through the FMU (truckcab ride)"),
                    html.Div(style={"display": "flex", "gap": "8px", "alignItems": "center", "margin": "6px 0"},
                             children=[
                        html.Label("road", htmlFor="ride-road"),
                        dcc.Input(id="ride-road", type="text", value=c.RIDE_DEFAULT_ROAD, style={"width": "300px"}),
                        html.Label("duration, s", htmlFor="ride-duration"),
                        dcc.Input(id="ride-duration", type="text", value="10", style={"width": "60px"}),
                        html.Button("run ride", id="ride-run"),
                        html.Progress(id="ride-progress", value="0", max="100", style={"width": "160px"}),
                        html.Span(id="ride-status"),
                        html.Button("download CSV", id="btn-csv", disabled=True),
                        dcc.Download(id="download-csv"),
                    ]),
                    html.Div(id="ride-message", role="alert", style={"color": "#b00020"}),
                    html.Div(id="ride-metrics", style={"fontSize": "12px"}),
                    html.Div(id="ride-plot"),       # the graph is made when a run is done (sized then)
                ]),
            ]),
        ]),
        dcc.Store(id="design-store"),
        dcc.Store(id="ride-job"),
        dcc.Interval(id="ride-interval", interval=250, disabled=True),
        dcc.Interval(id="front-interval", interval=150, disabled=True),     # until the Pareto front is there
    ])


# ---------------------------------------------------------------------------
# figures (plain dicts)
# ---------------------------------------------------------------------------


def _psd_figure(f, psd, fdp_f, fdp) -> dict:
    data = []
    for i, (key, axis, title) in enumerate((("seat_az", "z", "vertical"), ("seat_ax", "x", "longitudinal"))):
        xa, ya = ("x", "y") if i == 0 else ("x2", "y2")
        data.append({"x": f, "y": psd[key], "name": f"seat {title}", "xaxis": xa, "yaxis": ya,
                     "line": {"color": "#1f77b4" if i == 0 else "#ff7f0e"}, "type": "scatter", "mode": "lines"})
        for e, dash in zip(c.FDP_EXPOSURES, ("dash", "dot")):
            data.append({"x": fdp_f, "y": fdp[f"{axis} {e}"], "name": f"ISO FDP {e}",
                         "xaxis": xa, "yaxis": ya, "showlegend": i == 0, "type": "scatter", "mode": "lines",
                         "line": {"color": "black", "dash": dash, "width": 1}})
    top = [float(np.max(psd[k])) for k in ("seat_az", "seat_ax")]
    ax = {"type": "log", "title": {"text": "frequency, Hz"}, "range": [math.log10(0.5), math.log10(40)]}
    ya = lambda t, top: {"type": "log", "title": {"text": t}, "range": [math.log10(top) - 5, math.log10(top) + 1.5]}
    return {"data": data, "layout": {
        "margin": {"l": 60, "r": 10, "t": 30, "b": 40}, "legend": {"orientation": "h", "y": 1.18, "x": 0.3},
        "xaxis": {**ax, "domain": [0, 0.46]}, "xaxis2": {**ax, "domain": [0.54, 1], "anchor": "y2"},
        "yaxis": ya("vertical PSD, (m/s²)²/Hz", top[0]),
        "yaxis2": {**ya("longitudinal PSD, (m/s²)²/Hz", top[1]), "anchor": "x2"},
        "uirevision": "psd"}}


def _tradeoff_figure(design: c.Design, m, plane) -> dict:
    """plane: c.plane_if_ready's (front deflection, front az, Table 3 points) or None (being
    computed: the design alone, the other traces empty)."""
    fd, fa, table3 = plane if plane is not None else (np.empty(0), np.empty(0), [])
    name = f"Pareto front, {design.suspension}" + ("" if plane is not None else " (computing)")
    data = [{"x": fd * 1e3, "y": fa, "name": name,
             "mode": "lines+markers", "type": "scatter", "marker": {"size": 4},
             "line": {"color": TYPE_COLORS[design.suspension], "width": 1}}]
    for sus in tm.SUSPENSION_TYPES:
        pts = [p for p in table3 if p[1] == sus]
        data.append({"x": [p[2] * 1e3 for p in pts], "y": [p[3] for p in pts], "text": [p[0] for p in pts],
                     "name": f"Table 3 {sus}", "mode": "markers", "type": "scatter", "hoverinfo": "text+x+y",
                     "marker": {"symbol": "diamond", "size": 9, "color": TYPE_COLORS[sus],
                                "line": {"color": "black", "width": 1}}})
    data.append({"x": [c.mean_deflection(m) * 1e3], "y": [m["az_wk_rms"]], "name": "this design", "mode": "markers",
                 "type": "scatter", "marker": {"symbol": "star", "size": 16, "color": "gold",
                                               "line": {"color": "black", "width": 1}}})
    return {"data": data, "layout": {
        "margin": {"l": 55, "r": 10, "t": 25, "b": 40}, "title": {"text": "trade-off", "font": {"size": 13}},
        "xaxis": {"title": {"text": "mean rms mount deflection, mm"}},
        "yaxis": {"title": {"text": "Wk rms, m/s²"}}, "legend": {"font": {"size": 10}}}}


MODE_FRAMES = 12         # phases of one period in the mode's animation


def _mode_figure(params, shape: modeshapes.ModeShape) -> dict:
    """The undeformed truck (grey) and the deformed one; 'play' animates one period of the
    standing shape (frames: the shape times cos of the phase)."""
    rest = modeshapes.outline(params, np.zeros(tm.N_Q))
    line = lambda name: {"color": "#d62728" if name == "cab" else "#1f77b4", "width": 2}
    trace = lambda x, z, ln: {"x": np.round(x, 3), "y": np.round(z, 3), "mode": "lines",
                              "type": "scatter", "hoverinfo": "skip", "showlegend": False, "line": ln}
    data = [trace(x, z, {"color": "#cccccc", "width": 1}) for x, z in rest.values()]
    n0 = len(data)
    moved = modeshapes.outline(params, shape.shape)
    data += [trace(x, z, line(name)) for name, (x, z) in moved.items()]
    frames = []
    for k in range(MODE_FRAMES):              # the drawing is linear in the shape's amplitude
        a = math.cos(2 * math.pi * k / MODE_FRAMES)
        frames.append({"name": str(k), "traces": list(range(n0, len(data))),
                       "data": [trace(x0 + a * (moved[n][0] - x0), z0 + a * (moved[n][1] - z0), line(n))
                                for n, (x0, z0) in rest.items()]})
    m = shape.mode
    play = {"label": "play", "method": "animate",
            "args": [None, {"frame": {"duration": 60, "redraw": False}, "transition": {"duration": 0},
                            "fromcurrent": True, "mode": "immediate"}]}
    return {"data": data, "frames": frames, "layout": {
        "margin": {"l": 10, "r": 10, "t": 28, "b": 10},
        "title": {"text": f"{m.frequency_hz:.2f} Hz, ζ = {m.damping_ratio:.2f}: {m.label}", "font": {"size": 13}},
        "updatemenus": [{"type": "buttons", "showactive": False, "x": 0, "y": 1.12, "xanchor": "left",
                         "buttons": [play]}],
        "xaxis": {"visible": False}, "yaxis": {"visible": False, "scaleanchor": "x"}}}


RIDE_PLOT_POINTS = 4000      # per trace: a stride, so long runs stay light in the browser


def _ride_figure(res) -> dict:
    res = res[::max(1, res.size // RIDE_PLOT_POINTS)]
    t = np.ascontiguousarray(res["time"])
    rows = ((res["road_z_1"] * 1e3, "road, front axle", "y"), (res["seat_az"], "seat_az", "y2"),
            (res["seat_ax"], "seat_ax", "y2"), (res["cab_defl_front"] * 1e3, "cab_defl_front", "y3"),
            (res["cab_defl_rear"] * 1e3, "cab_defl_rear", "y3"))
    data = [{"x": t, "y": np.ascontiguousarray(v), "name": n, "yaxis": ya, "type": "scatter", "mode": "lines",
             "line": {"width": 1}} for v, n, ya in rows]
    return {"data": data, "layout": {
        "margin": {"l": 60, "r": 10, "t": 10, "b": 40}, "xaxis": {"title": {"text": "time, s"}, "anchor": "y3"},
        "yaxis": {"domain": [0.7, 1], "title": {"text": "road, mm"}},
        "yaxis2": {"domain": [0.36, 0.66], "title": {"text": "accel., m/s²"}},
        "yaxis3": {"domain": [0, 0.32], "title": {"text": "defl., mm"}}, "legend": {"orientation": "h", "y": 1.08}}}


# ---------------------------------------------------------------------------
# the app: server settings, then the callbacks of each part of the page
# ---------------------------------------------------------------------------


def make_app(reading: str = "stated") -> Dash:
    """The page for ``reading`` (the reading selected first): the Dash app, its layout and
    callbacks; ``app.server`` is the WSGI application harness.explore serves."""
    app = Dash(__name__, title="TruckCab explore", update_title=None)
    app.layout = layout(reading)
    _sync_callbacks(app)
    _design_callbacks(app)
    _download_callbacks(app)
    _ride_callbacks(app, _RideJobs())
    return app


def _sync_callbacks(app: Dash) -> None:
    """The design's inputs kept consistent: sliders and typed values, presets, the series rows."""
    variables = c.VARIABLES

    @app.callback([Output(f"slider-{n}", "value") for n in variables] +
                  [Output(f"input-{n}", "value") for n in variables] + [Output("suspension", "value"),
                                                                        Output("speed", "value"),
                                                                        Output("input-speed", "value")],
                  [Input(f"slider-{n}", "value") for n in variables] +
                  [Input(f"input-{n}", "value") for n in variables] + [Input("preset", "value"),
                                                                       Input("speed", "value"),
                                                                       Input("input-speed", "value")],
                  prevent_initial_call=True)
    def sync(*values):
        """A slider moves its typed value, a typed value in range moves its slider, a preset both."""
        k = len(variables)
        sliders, texts, preset = values[:k], values[k:2 * k], values[2 * k]
        speed_slider, speed_text = values[2 * k + 1:]
        out_s, out_t, out_sus = [no_update] * k, [no_update] * k, no_update
        trig = ctx.triggered_id
        if trig == "speed":
            return out_s + out_t + [out_sus, no_update, f"{speed_slider:g}"]
        if trig == "input-speed":
            try:
                v = float(speed_text)
            except (TypeError, ValueError):
                v = math.nan
            lo, hi = c.SPEED_RANGE_KMH
            moved = min(max(v, lo), hi) if math.isfinite(v) else no_update
            return out_s + out_t + [out_sus, moved, no_update]
        if trig == "preset":
            if not preset:
                return out_s + out_t + [out_sus, no_update, no_update]
            sus, vals = c.presets()[preset]
            for i, n in enumerate(variables):
                page = c.to_page(n, vals[n])
                lo, hi = c.SLIDER_RANGE[n]
                out_t[i] = _fmt(page)
                out_s[i] = math.log10(min(max(page, lo), hi))
            return out_s + out_t + [sus, no_update, no_update]
        if isinstance(trig, str) and trig.startswith("slider-"):
            i = variables.index(trig[len("slider-"):])
            out_t[i] = _fmt(10 ** sliders[i])
        elif isinstance(trig, str) and trig.startswith("input-"):
            i = variables.index(trig[len("input-"):])
            try:
                page = float(texts[i])
            except (TypeError, ValueError):
                page = math.nan
            lo, hi = c.SLIDER_RANGE[variables[i]]
            if math.isfinite(page) and page > 0:
                out_s[i] = math.log10(min(max(page, lo), hi))
        return out_s + out_t + [out_sus, no_update, no_update]

    @app.callback([Output(f"row-{n}", "style") for n in ("k55", "k66")], Input("suspension", "value"))
    def series_rows(sus):
        style = {"marginBottom": "6px", "display": "none" if sus == "conventional" else "block"}
        return style, style


def _design_callbacks(app: Dash) -> None:
    """The design's numbers and figures (metrics, comfort, PSDs, trade-off plane, modes) and
    the store the downloads and the ride read."""
    variables = c.VARIABLES
    metric_outputs = [Output(f"metric-{key}", "children") for key, *_ in METRIC_ROWS]

    @app.callback(metric_outputs + [Output("comfort", "children"), Output("message", "children"),
                                    Output("psd-graph", "figure"), Output("tradeoff-graph", "figure"),
                                    Output("modes-table", "children"), Output("mode-select", "options"),
                                    Output("mode-graph", "figure"), Output("design-store", "data"),
                                    Output("set-line", "children"), Output("front-interval", "disabled")],
                  [Input("suspension", "value")] + [Input(f"input-{n}", "value") for n in variables] +
                  [Input("input-speed", "value"), Input("road", "value"), Input("reading", "value"),
                   Input("mode-select", "value"), Input("front-interval", "n_intervals")])
    def update(sus, *rest):
        """The design's numbers and figures; polled by front-interval while its Pareto front is
        computed off the request path (one callback draws the plane: no stale figure can win)."""
        texts = dict(zip(variables, rest[:len(variables)]))
        speed, road, reading_, mode_i, _ = rest[len(variables):]
        keep = [no_update] * (len(METRIC_ROWS) + 1)
        try:
            design = c.parse_design(texts, sus, speed, road, reading_)
        except c.DesignError as exc:          # the last valid design stays on the page
            msg = c.cli_message(str(exc)) + "\n(the page keeps the last valid design)"
            if ctx.triggered_id == "front-interval":
                return keep + [no_update] * 8 + [True]   # no polling while the design is bad
            return keep + [msg] + [no_update] * 8
        plane = c.plane_if_ready(design.suspension, design.road, design.reading, design.speed_kmh)
        if ctx.triggered_id == "front-interval" and plane is None:
            raise PreventUpdate                   # still computing: the page stays as it is
        res = c.metrics(design)
        m = res.metrics
        shown = [f"{m[key] * factor:.{digits}f}" for key, _, _, factor, digits in METRIC_ROWS]
        a_v, words = c.comfort(m)
        comfort = f"vibration total value a_v = {a_v:.3f} m/s² → {words} (ISO 2631-1 Annex C)"
        f, psd = c.seat_psd(design, res)
        every = modeshapes.mode_shapes(res.model, include_internal=True)     # tm.damped_modes, with shapes
        modes = [s.mode for s in every]
        shapes = [s for s in every if np.any(s.shape)]
        table = [html.Tr([html.Th("f, Hz"), html.Th("ζ"), html.Th("dominant motion (energy share)")])] + [
            html.Tr([html.Td(f"{md.frequency_hz:.3f}"), html.Td(f"{md.damping_ratio:.3f}"),
                     html.Td(f"{md.label} ({md.energy_share:.0%})")]) for md in modes]
        options = [{"label": f"mode {i + 1}: {s.mode.frequency_hz:.2f} Hz {s.mode.label}", "value": i}
                   for i, s in enumerate(shapes)]
        i = mode_i if isinstance(mode_i, int) and 0 <= mode_i < len(shapes) else 0
        store = {"suspension": design.suspension, "values": [list(v) for v in design.values],
                 "speed_kmh": design.speed_kmh, "road": design.road, "reading": design.reading}
        return shown + [comfort, "", _psd_figure(f, psd, *c.fdp_curves()), _tradeoff_figure(design, m, plane),
                        table, options, _mode_figure(res.model.params, shapes[i]), store, design.set_line(),
                        plane is not None]


def _stored_design(store) -> c.Design:
    """The design the page shows, from its store (design-store's data)."""
    return c.Design(store["suspension"], tuple((k, float(v)) for k, v in store["values"]), store["speed_kmh"],
                    store["road"], store["reading"])


def _download_callbacks(app: Dash) -> None:
    """The design as a --set line and as a study file."""

    @app.callback(Output("download-design", "data"), Input("btn-design", "n_clicks"), State("design-store", "data"),
                  prevent_initial_call=True)
    def download_design(_, store):
        return dcc.send_string(_stored_design(store).set_line() + "\n", "design.txt") if store else no_update

    @app.callback(Output("download-toml", "data"), Input("btn-toml", "n_clicks"), State("design-store", "data"),
                  prevent_initial_call=True)
    def download_toml(_, store):
        return dcc.send_string(_stored_design(store).study_toml(), "design_study.toml") if store else no_update


class _RideJobs:
    """The page's ride jobs by id: the running ones and the last few finished (a server's
    requests run in threads: adding and pruning under a lock)."""

    KEEP_DONE = 2             # finished jobs kept besides the one added

    def __init__(self):
        self._jobs: Dict[str, c.RideJob] = {}
        self._lock = threading.Lock()

    def add(self, job: c.RideJob) -> None:
        with self._lock:
            for old in [k for k, j in self._jobs.items() if j.done][:-self.KEEP_DONE]:
                self._jobs.pop(old, None)
            self._jobs[job.id] = job

    def get(self, job_id):
        """The job of that id, or None (unknown, or pruned)."""
        return self._jobs.get(job_id)


def _ride_callbacks(app: Dash, jobs: _RideJobs) -> None:
    """The time-domain ride through the FMU: start, progress and result, the CSV."""

    @app.callback([Output("ride-job", "data"), Output("ride-interval", "disabled", allow_duplicate=True),
                   Output("ride-message", "children", allow_duplicate=True), Output("btn-csv", "disabled",
                                                                                    allow_duplicate=True)],
                  Input("ride-run", "n_clicks"),
                  [State("design-store", "data"), State("ride-road", "value"), State("ride-duration", "value")],
                  prevent_initial_call=True)
    def ride_start(_, store, road_spec, duration):
        if not store:
            return no_update, True, "no valid design yet", True
        try:
            try:
                dur = float(duration)
            except (TypeError, ValueError):
                raise c.DesignError(f"--duration {duration!r}: not a number") from None
            job = c.RideJob(_stored_design(store), str(road_spec or "").strip(), dur).start()
        except c.DesignError as exc:
            return no_update, True, c.cli_message(str(exc), "ride"), True
        jobs.add(job)
        return job.id, False, "", True

    @app.callback([Output("ride-progress", "value"), Output("ride-status", "children"),
                   Output("ride-plot", "children"), Output("ride-metrics", "children"),
                   Output("ride-interval", "disabled"), Output("ride-message", "children"),
                   Output("btn-csv", "disabled")],
                  Input("ride-interval", "n_intervals"), State("ride-job", "data"), prevent_initial_call=True)
    def ride_poll(_, job_id):
        job = jobs.get(job_id)
        if job is None:
            return "0", "", no_update, no_update, True, "", True
        pct = f"{100 * job.progress:.0f}"
        if not job.done:
            return pct, f"{pct} %", no_update, no_update, False, "", True
        if job.error:
            return pct, "failed", no_update, no_update, True, c.cli_message(job.error, "ride"), True
        m = job.metrics
        text = ", ".join(f"{k} {m[k] * (1e3 if k.startswith('defl') else 1):.4g}"
                         f"{' mm' if k.startswith('defl') else ''}" for k in frequency.METRIC_KEYS + ("az_vdv",))
        graph = dcc.Graph(id="ride-graph", figure=_ride_figure(job.result), config={"displayModeBar": False},
                          style={"height": "380px"})
        return ("100", f"done in {job.seconds:.1f} s", graph, f"run metrics (time domain, SI): {text}", True, "",
                False)

    @app.callback(Output("download-csv", "data"), Input("btn-csv", "n_clicks"), State("ride-job", "data"),
                  prevent_initial_call=True)
    def download_csv(_, job_id):
        job = jobs.get(job_id)
        if job is None or not job.done or job.error:
            return no_update
        return dcc.send_string(job.csv(), "ride.csv")
