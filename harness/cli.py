"""`truckcab` command line: a thin layer over the harness functions.

    truckcab ride       drive the FMU over a road, ISO 2631 ride metrics, plots, CSV
    truckcab analyze    the same metrics exactly, in the frequency domain (eq. (4)-(5))
    truckcab tradeoff   ride/deflection trade-off curves (the paper's Figs 3-4)
    truckcab optimize   minimise J = sigma_aw^2 + rho (sigma_yf^2 + sigma_yr^2)/2 (Table 3)
    truckcab nonlinear  nonlinear springs and square-law dampers by FMU runs (Tables 4-5)
    truckcab reproduce  every table and figure of the paper beside the paper's (both readings)
    truckcab modes      natural frequencies, damping ratios and mode labels
    truckcab sweep      run a design study (TOML) on a dask cluster, resumable, to Parquet/CSV
    truckcab build      build dist/TruckCab.fmu
"""
from __future__ import annotations

import sys
from pathlib import Path

if __name__ == "__main__" or Path(sys.argv[0]).name == "truckcab":     # run as the program:
    from harness import interrupts as _early          # a signal during the imports below is one line too
    _early.exit_on_signal()

import argparse
import math
from typing import Dict, List, Optional

import numpy as np

from fmu_src import truckcab_model as tm
from harness import interrupts
from harness.output import OutputError, atomic_write_text, csv_size, print_table, run_folder, strict_json, write_csv

KMH = 1 / 3.6


class CLIError(Exception):
    pass


# ---------------------------------------------------------------------------
# option validation: one place, before any work; messages name the option and its range
# ---------------------------------------------------------------------------


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage block): 'truckcab CMD: error: ...', exit 2."""

    def error(self, message):
        # "argument --seed: -1: must be ..." -> "--seed -1: must be ..."
        opt, sep, rest = message.partition(": ")
        if sep and opt.startswith("argument "):
            message = f"{opt[len('argument '):].split('/')[0]} {rest}"
        self.exit(2, f"{self.prog}: error: {message}\n")


def number(lo: float = -math.inf, hi: float = math.inf, lo_open: bool = False, integer: bool = False):
    """argparse type: a finite number (an integer if ``integer``) in [lo, hi] ((lo, hi] if lo_open)."""
    kind = "an integer" if integer else "a number"
    fmt = "{}" if integer else "{:g}"
    parts = ([f"{'>' if lo_open else '>='} {fmt.format(lo)}"] if lo > -math.inf else []) + \
        ([f"<= {fmt.format(hi)}"] if hi < math.inf else [])
    rule = f"{kind} {' and '.join(parts)}" if parts else f"{kind}, finite"

    def parse(text: str):
        try:
            value = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text}: not {kind}, must be {rule}") from None
        ok = math.isfinite(value) and (value > lo if lo_open else value >= lo) and value <= hi
        if not ok:
            raise argparse.ArgumentTypeError(f"{text}: must be {rule}")
        return value
    parse.__name__ = "number"
    return parse


SPEED_KMH = number(3.6 * tm.PARAM_BY_NAME["speed"].lower, 3.6 * tm.PARAM_BY_NAME["speed"].upper)
DURATION = number(0.0, 1e9, lo_open=True)
STEP = number(0.0, 1.0, lo_open=True)
SEED = number(0, 2 ** 32 - 1, integer=True)
SETTLE = number(0.0, 1e9)
RHO = number(0.0, 1e12)


def _parse_set(items: List[str]) -> Dict[str, float]:
    from harness.options import parse_sets
    try:
        return parse_sets(items, tm.PARAM_BY_NAME)
    except ValueError as exc:
        raise CLIError(str(exc)) from None


def _settle(args, road) -> float:
    """--settle, its default (5 s on random roads, 0 on events), checked against --duration."""
    from harness.road import RandomRoad
    if args.settle is None:      # a random road starts with a transient; an event is the whole point
        settle = 5.0 if isinstance(road, RandomRoad) else 0.0
        if settle >= args.duration - 2 * args.step:
            raise CLIError(f"--duration {args.duration:g}: a random road's first {settle:g} s are left out of "
                           f"the metrics (its transient): use --duration > {settle + 2 * args.step:g} or give --settle")
        return settle
    if args.settle >= args.duration - 2 * args.step:
        raise CLIError(f"--settle {args.settle:g}: must be shorter than --duration {args.duration:g} "
                       "(by at least two steps)")
    return args.settle


MIN_WINDOW = 1.0     # s of record the metrics need: the MTVV's 1 s running rms, a spectrum's bins


def _window(args, settle: float) -> None:
    """Refuse a record too short for the metrics after the settling time is left out."""
    left = args.duration - settle
    if left >= MIN_WINDOW:
        return
    if args.settle is None or settle == 0.0:
        raise CLIError(f"--duration {args.duration:g}: the metrics need at least {MIN_WINDOW:g} s of record"
                       + (f" after the first {settle:g} s" if settle else "") +
                       f" (the MTVV's 1 s running rms): use --duration >= {settle + MIN_WINDOW:g}")
    raise CLIError(f"--settle {settle:g}: leaves {left:.3g} s of the {args.duration:g} s run for the metrics, "
                   f"they need at least {MIN_WINDOW:g} s: use --settle <= {args.duration - MIN_WINDOW:g} "
                   "or a longer --duration")


def _add_reading(p: argparse.ArgumentParser) -> None:
    """--reading, the one way every subcommand takes it (harness/readings.py)."""
    from harness.readings import DEFAULT_READING, READINGS
    p.add_argument("--reading", default=DEFAULT_READING, choices=READINGS,
                   help="reading of the paper: stated (as printed, the default) or paper (calibrated to "
                        "Tables 3-5: paper road at half level, seat 0.5 m above the cab CG); "
                        "see docs/paper-reading.md")


def _vehicle_options(p: argparse.ArgumentParser, road=True, duration=True):
    from harness.road import ROAD_SPEC_HELP
    _add_reading(p)
    if road:
        p.add_argument("--road", default="paper", help=f"road: {ROAD_SPEC_HELP} (default paper)")
    p.add_argument("--speed-kmh", type=SPEED_KMH, default=80.0, help="vehicle speed, km/h (default 80)")
    if duration:
        p.add_argument("--duration", type=DURATION, default=180.0, help="simulated time, s (default 180)")
        p.add_argument("--step", type=STEP, default=0.001, help="communication step, s (default 0.001)")
    p.add_argument("--seed", type=SEED, default=0, help="random road seed (default 0)")
    p.add_argument("--suspension", default="conventional", choices=tm.SUSPENSION_TYPES,
                   help="cab suspension type (default conventional)")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="override a model parameter in SI units, repeatable (e.g. --set k5=120e3)")
    p.add_argument("--out", default=None, help="output folder")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")


def _params(args) -> Dict[str, float]:
    from harness import readings
    sets = _parse_set(args.set)
    if "speed" in sets:
        raise CLIError("give the speed with --speed-kmh, not --set speed")
    for name, value in sets.items():      # the range of truckcab_model.PARAMS, as the FMU's min/max
        try:
            tm.check_ranges({name: value})
        except tm.ParameterError:
            spec = tm.PARAM_BY_NAME[name]
            raise CLIError(f"--set {name}={value:g}: {name} = {value!r} {spec.unit} is out of range: must be "
                           f"{spec.range_text()} ({spec.description.lower()})") from None
    params = readings.params(args.reading, sets)   # --set on top of the reading
    if "speed" in params:
        raise CLIError("give the speed with --speed-kmh, not --set speed")
    params["speed"] = args.speed_kmh * KMH
    tm.check_parameters(params, args.suspension)
    return params


def _road(args, speed: float, check_memory: bool = True):
    """The road of --road (as the reading defines it); errors name --road and its value.
    A CSV profile's memory is checked from its size before it is read."""
    import re
    from harness import readings
    from harness.road import spec_input_bytes
    from harness.simulate import check_inputs_memory
    try:
        need = spec_input_bytes(args.road) if check_memory else 0.0
        args.road_bytes = need
    except ValueError as exc:
        raise CLIError(f"--road {args.road}: {exc}") from None
    try:
        check_inputs_memory(need, f"--road {args.road}")
    except ValueError as exc:
        raise CLIError(str(exc)) from None
    try:
        return readings.road_from_spec(args.reading, args.road, speed, seed=args.seed)
    except ValueError as exc:
        msg = re.sub(r"^road (?:[a-z0-9]+|'[^']*'|\"[^\"]*\"): ", "", str(exc))
        raise CLIError(f"--road {args.road}: {msg}") from None


def _inputs_record(args, params, **more):
    rec = {"road": getattr(args, "road", None), "reading": args.reading, "speed_kmh": args.speed_kmh, "seed": args.seed,
           "suspension": args.suspension, "parameters": {k: v for k, v in params.items() if k != "speed"}}
    rec.update(more)
    return rec


# ---------------------------------------------------------------------------
# commands
# ---------------------------------------------------------------------------


def cmd_ride(args) -> int:
    from harness import frequency, iso2631 as iso, plots
    from harness import readings
    from harness.simulate import RIDE_OUTPUTS, check_fmu_variables, check_run_size, ensure_fmu, simulate

    # everything is checked before the run: options, road, size, output folder, FMU
    control = None
    if args.controller or any(item.startswith("controller.") for item in args.set):
        from harness import active      # CabController.fmu in the loop (harness/active/cosim.py)
        control = active.ride_controller(args)     # takes the controller.* items out of args.set
    params = _params(args)
    speed = params["speed"]
    road = _road(args, speed)
    settle = _settle(args, road)
    _window(args, settle)
    try:
        warnings = road.check_run(speed, args.duration, args.step, tm.axle_positions({**tm.DEFAULTS, **params}))
    except ValueError as exc:
        raise CLIError(f"--road {args.road}: {str(exc).split(': ', 1)[-1]}") from None
    rows = check_run_size(args.duration, args.step, len(RIDE_OUTPUTS), extra_bytes=args.road_bytes)
    folder = run_folder(args.out, "ride", csv_size(rows, 5 + len(RIDE_OUTPUTS)) + 5e6,
                        files=("ride.csv", "time_history.png", "psd.png", "metrics.json"))
    with folder:
        fmu = ensure_fmu(args.fmu)
        check_fmu_variables(fmu, RIDE_OUTPUTS, "--fmu")
        for w in warnings:
            print(w, file=sys.stderr)
        if control is None:
            res = simulate(road, speed, args.duration, args.step, params, args.suspension,
                           outputs=RIDE_OUTPUTS, fmu=fmu, progress=not args.json)
        else:
            res = active.simulate(road, speed, args.duration, args.step, params, args.suspension,
                                  control["law"], control["parameters"], fmu=fmu, progress=not args.json)
        fs = 1.0 / args.step
        i0 = int(round(settle * fs))
        aw_full = iso.weight_signal(res["seat_az"], fs, "Wk")     # once: the metrics, MTVV, crest factor
        metrics = (frequency.time_metrics if control is None else active.time_metrics)(
            res, args.step, settle=settle, az_wk=aw_full)
        aw_z = aw_full[i0:]
        a_v = iso.vibration_total_value(metrics["ax_wd_rms"], 0.0, metrics["az_wk_rms"], "comfort")
        extras = {"vibration_total_value": a_v, "az_mtvv": iso.mtvv(aw_z, fs),
                  "az_crest_factor": iso.crest_factor(aw_z)}
        del aw_z, aw_full
        write_csv(folder / "ride.csv", res)
        title = (f"{args.suspension} cab mount" if control is None else f"{control['law']} cab control") + \
            f", road {args.road}, {args.speed_kmh:g} km/h"
        plots.time_history(res[res["time"] <= min(args.duration, settle + 20.0)], folder / "time_history.png",
                           title)
        sl = slice(i0, None)
        f, paz = iso.acceleration_psd(res["seat_az"][sl], fs, resolution=0.1)
        _, pax = iso.acceleration_psd(res["seat_ax"][sl], fs, resolution=0.1)
        keep = f > 0
        plots.psd_with_boundaries(f[keep], {"seat_az": paz[keep], "seat_ax": pax[keep]}, folder / "psd.png",
                                  title + " (Welch, 0.1 Hz)")
        out = folder.path
        units = {**frequency.METRIC_UNITS, **({} if control is None else active.ACTIVE_UNITS)}
        more = {} if control is None else {"controller": control}
        doc = {"command": "ride", "metrics": metrics, "extra": extras,
               "units": {**{k: units[k] for k in metrics},
                         "vibration_total_value": "m/s2", "az_mtvv": "m/s2", "az_crest_factor": "1"},
               "inputs": _inputs_record(args, params, duration=args.duration, step=args.step, settle=settle,
                                        **more),
               "files": {"csv": str(out / "ride.csv"), "time_history": str(out / "time_history.png"),
                         "psd": str(out / "psd.png"), "json": str(out / "metrics.json")}}
        atomic_write_text(folder / "metrics.json", strict_json(doc, indent=2))
        folder.commit()
    if args.json:
        print(strict_json(doc))
    else:
        print_table({k: v for k, v in metrics.items() if control is None or k not in active.ACTIVE_KEYS}, {
            "vibration total value a_v (comfort, seated)": f"{a_v:.3f} m/s2 -> {iso.comfort_reaction(a_v)} "
                                                            "(ISO 2631-1 Annex C)",
            "az MTVV / crest factor": f"{extras['az_mtvv']:.3f} m/s2 / {extras['az_crest_factor']:.2f}"})
        if control is not None:
            active.print_actuator_table(metrics, control, args.step)
        print(f"wrote {out}/: ride.csv, time_history.png, psd.png, metrics.json")
    return 0


def cmd_analyze(args) -> int:
    from harness import frequency, plots, readings
    from harness.road import RandomRoad

    params = _params(args)
    if args.road.partition(":")[0].strip().lower() not in ("paper", "iso8608"):
        raise CLIError(f"--road {args.road}: analyze needs a random road (paper or iso8608:A..H)")
    road = _road(args, params["speed"])
    if not isinstance(road, RandomRoad):
        raise CLIError(f"--road {args.road}: analyze needs a random road (paper or iso8608:A..H)")
    folder = run_folder(args.out, "analyze", 5e6, files=("psd.png", "spectra.csv"))
    with folder:
        model = tm.build_model(params, args.suspension)
        equivalent = None
        if model.nonlinear:          # nonlinear mounts: equivalent linearization (harness/linearize.py)
            from harness.linearize import linearize
            lz = linearize(params, args.suspension, road.psd)
            model = tm.build_model(lz.params, args.suspension)
            equivalent = {"k_eq_front": lz.k_eq[0], "k_eq_rear": lz.k_eq[1], "c_eq_front": lz.c_eq[0],
                          "c_eq_rear": lz.c_eq[1], "iterations": lz.iterations, "converged": lz.converged}
        # the metrics by analyze's quadrature (the same numbers as harness.frequency.analyze);
        # the spectra, for the figure and the CSV, on a uniform grid
        metrics = frequency.analyze(model.params, args.suspension, road.psd, frequency.ROAD_BAND)
        sp = frequency.output_spectra(model, road.psd, frequency.ROAD_BAND)
        title = f"{args.suspension} cab mount, road {args.road}, {args.speed_kmh:g} km/h (exact, eq. 5)"
        plots.psd_with_boundaries(sp.f, {"seat_az": sp.psd["seat_az"], "seat_ax": sp.psd["seat_ax"]},
                                  folder / "psd.png", title)
        write_csv(folder / "spectra.csv", np.rec.fromarrays([sp.f, *sp.psd.values()],
                                                            names=["frequency_hz", *sp.psd.keys()]))
        folder.commit()
    out = folder.path
    doc = {"command": "analyze", "metrics": metrics,
           "units": {k: frequency.METRIC_UNITS[k] for k in metrics},
           "inputs": _inputs_record(args, params, band_hz=list(frequency.ROAD_BAND),
                                    paper_band_hz=list(frequency.PAPER_BAND)),
           "files": {"psd": str(out / "psd.png"), "spectra": str(out / "spectra.csv")}}
    if equivalent:
        doc["equivalent_linearization"] = equivalent
    if args.json:
        print(strict_json(doc))
    else:
        print_table(metrics, equivalent and {
            "equivalent linearization (Gaussian)": f"k_eq = {equivalent['k_eq_front'] / 1e3:.2f} / "
            f"{equivalent['k_eq_rear'] / 1e3:.2f} kN/m, c_eq = {equivalent['c_eq_front'] / 1e3:.3f} / "
            f"{equivalent['c_eq_rear'] / 1e3:.3f} kN.s/m (front / rear), {equivalent['iterations']} iterations"})
        print(f"wrote {out}/: psd.png, spectra.csv")
    return 0


def cmd_modes(args) -> int:
    params = _params(args)
    model = tm.build_model(params, args.suspension)
    modes = tm.damped_modes(model)
    undamped = tm.undamped_modes(tm.build_model({**params, **{k: 0.0 for k in (
        "c1", "c2", "c3", "c4", "ct1", "ct2", "ct3", "ct4", "c5", "c6")}}, "conventional")) \
        if args.suspension == "conventional" else []
    if args.json:
        print(strict_json({"command": "modes", "damped": [m.__dict__ for m in modes],
                           "undamped": [m.__dict__ for m in undamped]}))
        return 0
    print(f"{'f_n, Hz':>8} {'zeta':>6}  dominant motion (kinetic-energy share)")
    for m in modes:
        print(f"{m.frequency_hz:8.3f} {m.damping_ratio:6.3f}  {m.label} ({m.energy_share:.0%})")
    if undamped:
        print("\nundamped (all dampers removed):")
        for m in undamped:
            print(f"{m.frequency_hz:8.3f}         {m.label} ({m.energy_share:.0%})")
    return 0


def cmd_build(args) -> int:
    import build_fmu
    build_fmu.build(args.dest, with_reference=not args.no_reference)
    return 0


def cmd_tradeoff(args) -> int:
    from harness import tradeoff
    return tradeoff.cli(args, _params(args))


def cmd_optimize(args) -> int:
    from harness import optimize
    return optimize.cli(args, _params(args))


def cmd_sweep(args) -> int:
    from harness import sweep
    return sweep.cli(args)


def cmd_reproduce(args) -> int:
    from harness.paper import reproduce
    return reproduce.cli(args)


def cmd_nonlinear(args) -> int:
    from harness.paper import nonlinear
    return nonlinear.cli(args)


# ---------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="truckcab", description=__doc__.splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    sub = ap.add_subparsers(dest="command", required=True)

    p = sub.add_parser("ride", help="drive the FMU over a road and report ISO 2631 ride metrics")
    _vehicle_options(p)
    p.add_argument("--settle", type=SETTLE, default=None,
                   help="initial seconds left out of the metrics (default 5 on random roads, 0 on events)")
    p.add_argument("--fmu", default=None, help="FMU to run (default dist/TruckCab.fmu, built if missing or stale)")
    p.add_argument("--controller", default=None, metavar="LAW",
                   help="co-simulate with CabController.fmu: passive | skyhook | groundhook | semi-active | lqr; "
                        "its parameters by --set controller.NAME=VALUE (docs/active.md)")
    p.set_defaults(func=cmd_ride)

    p = sub.add_parser("analyze", help="the ride metrics exactly, in the frequency domain")
    _vehicle_options(p, duration=False)
    p.set_defaults(func=cmd_analyze)

    p = sub.add_parser("tradeoff", help="ride/deflection trade-off curves (Figs 3-4)")
    _vehicle_options(p, road=False, duration=False)
    p.add_argument("--zeta", default="0.1:0.8:8", help="damping ratios lo:hi:count (default 0.1:0.8:8)")
    p.add_argument("--ratios", default="2,5,10,20", help="stiffness ratios k_s/k for EIC and ECD (default 2,5,10,20)")
    p.add_argument("--road-psd", default="paper", help="paper | iso8608:A..H (default paper)")
    p.set_defaults(func=cmd_tradeoff)

    p = sub.add_parser("optimize", help="minimise the performance index J (Table 3)")
    _vehicle_options(p, road=False, duration=False)
    p.add_argument("--rho", type=RHO, default=1e6, help="deflection weight rho in J, 1/s^4 (default 1e6)")
    p.add_argument("--method", default="hooke-jeeves", choices=["hooke-jeeves", "scipy"],
                   help="pattern search as the paper, or scipy's Powell for comparison")
    p.add_argument("--road-psd", default="paper", help="paper | iso8608:A..H (default paper)")
    p.add_argument("--table3", action="store_true", help="reproduce all of Table 3 beside the paper's numbers")
    p.set_defaults(func=cmd_optimize)

    p = sub.add_parser("nonlinear", help="nonlinear springs and square-law dampers by FMU runs (Tables 4-5)")
    p.add_argument("--duration", type=number(10.0, 1e6, lo_open=True), default=120.0,
                   help="road per case, s (default 120)")
    p.add_argument("--step", type=number(0.0, 0.0125, lo_open=True), default=0.001,
                   help="communication step, s (default 0.001)")
    p.add_argument("--seed", type=SEED, default=0, help="random road seed (default 0)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the tables")
    _add_reading(p)
    p.set_defaults(func=cmd_nonlinear)

    p = sub.add_parser("reproduce", help="every table and figure of the paper, beside the paper's, both readings")
    p.add_argument("--out", default=None, help="output folder (default truckcab_out/reproduce)")
    p.add_argument("--quick", action="store_true", help="no optimizer, no FMU runs, coarser grid (< 1 min)")
    p.add_argument("--seeds", type=number(1, 100, integer=True), default=3,
                   help="road seeds of the FMU runs (default 3)")
    p.add_argument("--duration", type=number(10.0, 1e5, lo_open=True), default=120.0,
                   help="FMU run per case and seed, s (default 120)")
    p.add_argument("--json", action="store_true", help="print the tables as one JSON object")
    p.set_defaults(func=cmd_reproduce)

    p = sub.add_parser("modes", help="natural frequencies, damping ratios and mode labels")
    _vehicle_options(p, road=False, duration=False)
    p.set_defaults(func=cmd_modes)

    p = sub.add_parser("sweep", help="run a design study (TOML) on a dask cluster, resumable, to Parquet/CSV")
    from harness.sweep import add_arguments
    add_arguments(p)
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("build", help="build the FMU")
    p.add_argument("--dest", default=None, help="output .fmu path or folder (default dist/TruckCab.fmu)")
    p.add_argument("--no-reference", action="store_true", help="skip the cross-check reference results")
    p.set_defaults(func=cmd_build)
    return ap


def _one_line(exc: BaseException) -> str:
    if isinstance(exc, OSError) and not isinstance(exc, OutputError) and exc.filename and exc.strerror:
        text = f"{exc.filename}: {exc.strerror}"
    elif isinstance(exc, MemoryError):
        text = "out of memory: shorten --duration or use a larger --step"
    else:
        text = str(exc) or type(exc).__name__
    return "; ".join(line.strip() for line in text.splitlines() if line.strip())


def main(argv=None) -> int:
    """Run a command.  Errors: one line on stderr, exit 2.  SIGINT/SIGTERM: the line
    "interrupted", exit 130/143, outputs and temporary files as before the run."""
    from harness.simulate import FMUError
    previous = interrupts.install()
    try:
        try:
            args = build_parser().parse_args(argv)
        except SystemExit as exc:          # --help, or a one-line usage error (exit 2)
            return exc.code if isinstance(exc.code, int) else 2
        try:
            return args.func(args)
        except (CLIError, ValueError, FMUError, OSError, MemoryError) as exc:
            print(f"truckcab {args.command}: error: {_one_line(exc)}", file=sys.stderr)
            return 2
    except interrupts.Interrupted as exc:
        print("truckcab: interrupted", file=sys.stderr)
        return exc.exit_status
    except KeyboardInterrupt:
        print("truckcab: interrupted", file=sys.stderr)
        return 130
    finally:
        interrupts.restore(previous)


if __name__ == "__main__":
    sys.exit(main())
