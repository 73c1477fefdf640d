"""Active cab suspension: the closed loop TruckCab + CabController, exactly in
the frequency domain, and the extra metrics of an actuator.

The closed loop composes TruckCab's linear model with the same linear law the
controller FMU runs (fmu_src/cab_control.py), actuator lag included,
saturation off: states X = [x, f, x_w],

    f_cmd = Ky y + Kf f + Kw x_w,     y = Cm x + Dm f + Dmz u + Dmv u'   (the measurements)
    f'    = 2 pi f_b (f_cmd - f),     x_w' = Aw x_w + Bw (Wy y + Wf f)   (the LQR's Wk filter)

It is a TruckModel again (A, Bz, Bv, Cy, Dz, Dv replaced; outputs: TruckCab's
plus the two actuator forces), so truckcab_model.frequency_response and
harness.frequency work on it unchanged.  Continuous time: no coupling delay,
no sampling; the co-simulation (harness/active/cosim.py) converges to it as the step
shrinks.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Callable, Dict, Mapping, Optional, Sequence

import numpy as np

from fmu_src import cab_control as cc
from fmu_src import truckcab_model as tm
from harness import frequency as fq
from harness import iso2631 as iso
from harness.errors import BadOption
from harness.road import paper_psd

ACTIVE_KEYS = ("act_force_front_rms", "act_force_rear_rms", "act_force_front_peak", "act_force_rear_peak",
               "act_power_mean", "act_power_positive_mean")
ACTIVE_UNITS = {"act_force_front_rms": "N", "act_force_rear_rms": "N", "act_force_front_peak": "N",
                "act_force_rear_peak": "N", "act_power_mean": "W", "act_power_positive_mean": "W"}
ACTIVE_DESCRIPTIONS = {
    "act_force_front_rms": "front actuator force rms",
    "act_force_rear_rms": "rear actuator force rms",
    "act_force_front_peak": "front actuator force peak |f|",
    "act_force_rear_peak": "rear actuator force peak |f|",
    "act_power_mean": "mean mechanical power f*y' of both actuators (+ = delivered to the truck)",
    "act_power_positive_mean": "mean of the delivered part max(f*y', 0), both actuators (what a supply gives)",
}
RATES = ("cab_defl_rate_front", "cab_defl_rate_rear")


def closed_loop_model(model: tm.TruckModel, law: str, cparams: Optional[Mapping[str, float]] = None,
                      design: Optional[tm.TruckModel] = None) -> tm.TruckModel:
    """TruckCab's linear model with the controller's linear law in the loop.

    design: the model the lqr law is designed on (default: TruckCab's defaults,
    as the FMU does).  Outputs: model.output_names + cab_control.FORCES.
    """
    p = cc.check_parameters(law, dict(cparams or {}))
    lin = cc.linear_law(law, p, design)
    plant = cc.augmented_plant(model, p["actuator_bandwidth"], lin.Aw, lin.Bw)
    n, N = plant.n, plant.A.shape[0]
    rows = [model.output_index(name) for name in cc.INPUTS]
    Cm, Dm, Dmz, Dmv = model.Cy[rows], model.Df[rows], model.Dz[rows], model.Dv[rows]
    wa = 2 * np.pi * p["actuator_bandwidth"]
    # the law closes the loop on the actuator rows: f' = wa (Ky y + Kf f + Kw x_w - f)
    A, Bz, Bv = plant.A, plant.Bz, plant.Bv
    A[n:n + 2, :n] = wa * lin.Ky @ Cm
    A[n:n + 2, n:n + 2] = wa * (lin.Ky @ Dm + lin.Kf - np.eye(2))
    A[n:n + 2, n + 2:] = wa * lin.Kw
    Bz[n:n + 2], Bv[n:n + 2] = wa * lin.Ky @ Dmz, wa * lin.Ky @ Dmv
    # the filter's input as the controller computes it (the design model's seat_az from the measurements)
    A[n + 2:, :n] = lin.Bw @ lin.Wy @ Cm
    A[n + 2:, n:n + 2] = lin.Bw @ (lin.Wy @ Dm + lin.Wf)
    Bz[n + 2:], Bv[n + 2:] = lin.Bw @ lin.Wy @ Dmz, lin.Bw @ lin.Wy @ Dmv
    no = len(model.output_names)
    Cy = np.zeros((no + 2, N))
    Cy[:no, :n], Cy[:no, n:n + 2] = model.Cy, model.Df
    Cy[no:, n:n + 2] = np.eye(2)
    Dz = np.vstack([model.Dz, np.zeros((2, tm.N_ROAD))])
    Dv = np.vstack([model.Dv, np.zeros((2, tm.N_ROAD))])
    return dataclasses.replace(model, A=A, Bz=Bz, Bv=Bv, Bf=np.zeros((N, 2)), G=np.zeros((N, 2)),
                               mount_F=np.zeros((2, N)), output_names=tuple(model.output_names) + cc.FORCES,
                               Cy=Cy, Dz=Dz, Dv=Dv, Df=np.zeros((no + 2, 2)), Hy=np.zeros((no + 2, 2)))


def closed_loop_poles(params: Optional[Mapping[str, float]] = None, law: str = "lqr",
                      cparams: Optional[Mapping[str, float]] = None) -> np.ndarray:
    """Eigenvalues of the closed loop, 1/s."""
    return np.linalg.eigvals(closed_loop_model(tm.build_model(params), law, cparams).A)


def analyze(params: Optional[Mapping[str, float]] = None, law: str = "passive",
            cparams: Optional[Mapping[str, float]] = None, spatial_psd: Callable = paper_psd,
            band=fq.ROAD_BAND, n_per_hz: int = 200, spectra: bool = False):
    """Ride metrics (frequency.METRIC_KEYS) plus actuator force rms and mean
    power of the closed loop on a random road, exactly (saturation off).
    With spectra=True also returns the Spectra (seat_az, seat_ax, forces)."""
    cl = closed_loop_model(tm.build_model(params), law, cparams)
    outs = ("seat_az", "seat_ax", "cab_defl_front", "cab_defl_rear") + cc.FORCES + RATES
    sp = fq.output_spectra(cl, spatial_psd, band, n_per_hz, outputs=outs)
    m = fq.metrics_from_spectra(sp, band)
    for j, mount in enumerate(tm.MOUNTS):
        m[f"act_force_{mount}_rms"] = iso.band_rms_from_psd(sp.f, sp.psd[cc.FORCES[j]], *band)
    power = 0.0
    for j in range(2):
        s = fq.cross_spectrum(cl, cc.FORCES[j], RATES[j], sp.f, spatial_psd)
        power += float(np.trapezoid(s.real, sp.f))
    m["act_power_mean"] = power
    return (m, sp) if spectra else m


def time_metrics(res: np.ndarray, step: float, settle: float = 10.0,
                 az_wk: Optional[np.ndarray] = None, ax_wd: Optional[np.ndarray] = None) -> Dict[str, float]:
    """frequency.time_metrics plus ACTIVE_KEYS from a co-simulation result
    (fields seat_az, seat_ax, cab_defl_*, cab_defl_rate_*, cab_force_*)."""
    m = fq.time_metrics(res, step, settle, az_wk, ax_wd)
    i0 = int(round(settle / step))
    power = np.zeros(res.size - i0)
    for j, mount in enumerate(tm.MOUNTS):
        f = res[cc.FORCES[j]][i0:]
        m[f"act_force_{mount}_rms"] = iso.rms(f)
        m[f"act_force_{mount}_peak"] = float(np.max(np.abs(f)))
        power += f * res[RATES[j]][i0:]
    m["act_power_mean"] = float(np.mean(power))
    m["act_power_positive_mean"] = float(np.mean(np.maximum(power, 0.0)))
    return m


def law_summary(law: str, cparams: Mapping[str, float]) -> str:
    p = cc.check_parameters(law, dict(cparams))
    keys = {"passive": [], "skyhook": ["c_sky"], "groundhook": ["c_gnd"],
            "semi-active": ["c_sky", "c_min", "c_max"], "lqr": ["lqr_defl_ref", "lqr_force_ref"]}[law]
    keys += ["f_max", "actuator_bandwidth"]
    return ", ".join(f"{k}={p[k]:g} {cc.PARAM_BY_NAME[k].unit}" for k in keys)


def sweep(law: str, gain: str, values: Sequence[float], params=None, cparams=None,
          spatial_psd: Callable = paper_psd) -> Dict[str, np.ndarray]:
    """Frequency-domain metrics as one controller parameter is swept: {gain: (n,), key: (n,)}."""
    rows = [analyze(params, law, {**(cparams or {}), gain: v}, spatial_psd, n_per_hz=50) for v in values]
    return {gain: np.asarray(values, dtype=float), **{k: np.array([r[k] for r in rows]) for k in rows[0]}}


# ---------------------------------------------------------------------------
# The co-simulated system: TruckCab + CabController (+ RoadProfile)
# ---------------------------------------------------------------------------

TRUCK_RECORD = ("seat_az", "seat_ax", "cab_defl_front", "cab_defl_rear") + RATES


def connections(road_fmu: bool = False):
    """The system's connections: measurements to the controller, forces to the
    truck, and (road_fmu) the road source's eight outputs to the truck."""
    conns = [("truck", n, "controller", n) for n in cc.INPUTS]
    conns += [("controller", f, "truck", f) for f in cc.FORCES]
    if road_fmu:
        conns += [("road", f"road_{q}_{i}", "truck", f"road_{q}_{i}") for q in "zv" for i in range(1, 5)]
    return conns


def fmu_paths(fmu: Optional[Path] = None) -> Dict[str, Path]:
    """TruckCab.fmu (built if missing or stale) and its siblings CabController.fmu, RoadProfile.fmu
    (for the native TruckCab.fmu, dist/native/, the Python ones of its FMI version: native.siblings_dir)."""
    from harness.native import siblings_dir
    from harness.simulate import ensure_fmu
    truck = ensure_fmu(fmu)
    here = siblings_dir(truck)
    paths = {"truck": truck, "controller": here / "CabController.fmu", "road": here / "RoadProfile.fmu"}
    for p in paths.values():
        if not p.exists():
            raise FileNotFoundError(f"{p} does not exist: build it with `python build_fmu.py`")
    return paths


def system(law: str = "passive", cparams=None, params=None, suspension: str = "conventional",
           road_params=None, fmu: Optional[Path] = None):
    """A cosim.System of truck + controller (+ road when road_params is given:
    RoadProfile.fmu's start values, e.g. {"road": "paper", "seed": 0, "speed": v})."""
    from harness.active.cosim import Component, System
    cparams = cc.check_parameters(law, dict(cparams or {}))
    p = {**(params or {})}
    tm.check_parameters(p, suspension)
    paths = fmu_paths(fmu)
    comps = []
    if road_params is not None:
        comps.append(Component("road", paths["road"], dict(road_params)))
    comps.append(Component("controller", paths["controller"], {"law": law, **cparams}))
    comps.append(Component("truck", paths["truck"], {"suspension": suspension, **p}))
    return System(comps, connections(road_params is not None))


def simulate(road, speed: float, duration: float, step: float = 0.001, params=None,
             suspension: str = "conventional", law: str = "passive", cparams=None, order: str = "jacobi",
             sys_=None, fmu: Optional[Path] = None, progress: bool = False) -> np.ndarray:
    """TruckCab with CabController in the loop over ``road`` (harness road
    arrays, as harness.simulate.simulate); sys_: a reusable ``system()`` (the
    law and parameters given here are set for this run).  Returns a structured array: time,
    road_z_1..4, TRUCK_RECORD (and cab_stroke_* for EIC/ECD) and the actuator forces cab_force_front/rear
    (the controller's outputs, read as the coupling order says)."""
    from harness.simulate import ROAD_V, ROAD_Z, time_grid
    p = {**(params or {}), "speed": float(speed)}
    cp = cc.check_parameters(law, dict(cparams or {}))
    tm.check_parameters(p, suspension)
    t = time_grid(duration, step)
    z, v = road.axle_inputs(speed, t, tm.axle_positions({**tm.DEFAULTS, **p}))
    own = sys_ is None
    s = sys_ or system(law, cparams, p, suspension, fmu=fmu)
    # EIC/ECD: the strokes too (a conventional mount's stroke is its deflection), as a passive ride records
    record = TRUCK_RECORD + (tm.STROKE_OUTPUTS if suspension != "conventional" else ())
    try:
        ext = {"truck": {**{ROAD_Z[j]: z[:, j] for j in range(4)}, **{ROAD_V[j]: v[:, j] for j in range(4)}}}
        res = s.run(step, t.size - 1, inputs=ext, record={"truck": record, "controller": cc.FORCES},
                    order=order, progress=progress,
                    params={"controller": {"law": law, **cp}, "truck": {"suspension": suspension, **p}})
    finally:
        if own:
            s.close()
    names = ["time", *ROAD_Z, *record, *cc.FORCES]
    out = np.empty(t.size, dtype=[(n, float) for n in names])
    out["time"] = res["time"]["t"]
    for j, c in enumerate(ROAD_Z):
        out[c] = z[:, j]
    for n in record:
        out[n] = res["truck"][n]
    for n in cc.FORCES:
        out[n] = res["controller"][n]
    return out


def steady_state_metrics(model: tm.TruckModel, road, t: np.ndarray, settle: float) -> Dict[str, float]:
    """The six ride metrics of the exact steady-state response to the very road
    cosines a run used (road: a RandomRoad after axle_inputs on the uniform
    grid t), computed as time signals on the run's own window t >= settle:
    the frequency-domain truth for a finite record of one realization (no
    record-length spread).  model: a linear TruckModel or closed_loop_model().
    The components sit on the record's FFT bins, so each signal is one inverse FFT."""
    n, amp, phase = road.components(road.profile_length())
    nt = t.size
    m = np.rint(n * road.profile_length()).astype(int)
    f = n * model.params["speed"]
    H = tm.frequency_response(model, f, list(fq.METRIC_SIGNALS))
    keep = t >= settle - 1e-12
    out = {}
    for key, (i, w) in fq.metric_weights(f).items():
        spec = np.zeros(nt, dtype=complex)
        spec[m] = amp * H[i] * w * np.exp(1j * (phase + 2 * np.pi * f * t[0]))
        sig = (np.fft.ifft(spec) * nt).real[keep]
        out[key] = iso.rms(sig - sig.mean()) if key.startswith("defl") else iso.rms(sig)
    return out


# ---------------------------------------------------------------------------
# truckcab ride --controller LAW
# ---------------------------------------------------------------------------


def split_controller_sets(items: Sequence[str]):
    """--set items: (controller parameters {name: float}, the truck's items)."""
    from harness.options import parse_sets, split_sets
    mine, rest = split_sets(items, "controller.")
    return parse_sets(mine, cc.PARAM_BY_NAME, "controller.", "controller parameter", "c_sky=10e3"), rest


def ride_controller(args) -> dict:
    """`truckcab ride --controller LAW`: the law and its parameters from the command line,
    checked before any work; the controller.NAME=VALUE items are taken out of args.set
    (the rest are TruckCab parameters).  Returns the record the run's metrics.json keeps."""
    if not args.controller:
        raise BadOption("--set controller.NAME=VALUE needs --controller LAW")
    cparams, args.set = split_controller_sets(args.set)
    try:
        cp = cc.check_parameters(args.controller, cparams)
    except cc.ControlError as exc:
        raise BadOption(f"--controller {args.controller}: {exc}") from None
    return {"law": args.controller, "parameters": cp, "coupling": "jacobi"}


def print_actuator_table(metrics: Dict[str, float], control: dict, step: float) -> None:
    """The actuator lines of `truckcab ride --controller` after the ride table."""
    for k in ACTIVE_KEYS:
        print(f"{k:<24} {metrics[k]:9.1f}  {ACTIVE_UNITS[k]:<3} {ACTIVE_DESCRIPTIONS[k]}")
    print(f"controller: {control['law']} ({law_summary(control['law'], control['parameters'])}); "
          f"jacobi coupling, step {step:g} s")
