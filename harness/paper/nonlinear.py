"""Nonlinear cab mounts (the paper's section 8, Tables 4-5), by time-domain FMU runs.

The paper sizes each nonlinear law "by setting the force balance for the nonlinear
suspension equal to the peak force obtained from the optimal conventional suspension
with rho = 1e6" and solves by equivalent linearization.  Here:

* peak deflection y_p and peak rate v_p of each mount: 3 sigma of the linear optimum
  (frequency domain), the Gaussian 99.7 % level (project choice);
* linear-square spring, linear part k_l = a k_op:  K_n = (k_op - k_l) / y_p   (eq. (7)),
  linear-cube spring:                              K_n = (k_op - k_l) / y_p^2 (eq. (8)),
  so both give the optimum's force k_op y_p at y_p; square-law damper (eq. (9)):
  c_n = c_op / v_p, so c_n v_p^2 = c_op v_p;
* the responses come from the FMU itself (RK4), not from linearization, and the
  "equivalent" stiffness and damping are the statistical-linearization values
  E[F y]/E[y^2] and E[F_d v]/E[v^2] measured on the run.
The linear optimum is the paper's (the model defaults): k5 116, k6 69.6 kN/m,
c5 9.63, c6 5.8 kN.s/m.
"""
from __future__ import annotations


from typing import Dict, List, Mapping, Optional

import numpy as np

from fmu_src import truckcab_model as tm
from harness import frequency as fq
from harness import paper
from harness.errors import BadOption
from harness.linearize import mount_rms
from harness.output import strict_json
from harness.road import paper_psd

N_SIGMA = 3.0
ALPHAS = (0.0, 0.25, 0.5, 0.75)
OUTPUTS = ("seat_az", "seat_ax", "cab_defl_front", "cab_defl_rear", "cab_defl_rate_front", "cab_defl_rate_rear")


def peaks(base: Optional[Mapping[str, float]] = None, spatial_psd=paper_psd) -> Dict[str, float]:
    """3-sigma deflection (m) and rate (m/s) of each mount of the linear baseline."""
    y, v = mount_rms({**(base or {})}, "conventional", spatial_psd)
    return {"y5": N_SIGMA * y[0], "y6": N_SIGMA * y[1], "v5": N_SIGMA * v[0], "v6": N_SIGMA * v[1]}


def spring_params(law: str, alpha: float, base: Optional[Mapping[str, float]] = None,
                  spatial_psd=paper_psd, pk: Optional[Mapping[str, float]] = None) -> Dict[str, float]:
    """Mount parameters of a law with linear part alpha k_op, sized to the optimum's peak force
    (pk: ``peaks(base, spatial_psd)`` when the caller has it)."""
    p = {**tm.DEFAULTS, **(base or {})}
    pk = pk or peaks(base, spatial_psd)
    out = {}
    for j in ("5", "6"):
        k_op = p[f"k{j}"]
        k_l = alpha * k_op
        y = pk[f"y{j}"]
        out[f"k{j}"] = k_l
        if law == "linear-square":
            out[f"kq{j}"] = (k_op - k_l) / y
        elif law == "linear-cube":
            out[f"kc{j}"] = (k_op - k_l) / y ** 2
        elif law != "linear":
            raise BadOption(f"spring law {law!r} is unknown: linear, linear-square or linear-cube")
    return {**(base or {}), **out}


def damper_params(base: Optional[Mapping[str, float]] = None, spatial_psd=paper_psd,
                  pk: Optional[Mapping[str, float]] = None) -> Dict[str, float]:
    """Square-law dampers c_n = c_op / v_p in place of the viscous ones."""
    p = {**tm.DEFAULTS, **(base or {})}
    pk = pk or peaks(base, spatial_psd)
    return {**(base or {}), "c5": 0.0, "c6": 0.0, "cn5": p["c5"] / pk["v5"], "cn6": p["c6"] / pk["v6"]}


def _equivalents(res: np.ndarray, params: Mapping[str, float], settle_idx: int) -> Dict[str, float]:
    p = {**tm.DEFAULTS, **params}
    out = {}
    for j, m in (("5", "front"), ("6", "rear")):
        y = res[f"cab_defl_{m}"][settle_idx:]
        v = res[f"cab_defl_rate_{m}"][settle_idx:]
        fs = p[f"k{j}"] * y + p[f"kq{j}"] * y * np.abs(y) + p[f"kc{j}"] * y ** 3
        fd = p[f"c{j}"] * v + p[f"cn{j}"] * v * np.abs(v)
        out[f"k_eq_{m}"] = float(np.mean(fs * y) / np.mean(y * y))
        out[f"c_eq_{m}"] = float(np.mean(fd * v) / np.mean(v * v))
        yc = y - y.mean()          # 3 for a Gaussian: how far the equivalent linearization's premise holds
        out[f"kurtosis_{m}"] = float(np.mean(yc ** 4) / np.mean(yc ** 2) ** 2)
    return out


def cases(reading: str = "stated") -> List[Dict]:
    """The Table 4-5 cases under a reading (harness/readings.py): sized on its road."""
    from harness import readings
    base, psd = readings.setup(reading)
    pk = peaks(base, psd)             # one baseline solution sizes every case
    rows = [{"law": "linear", "alpha": 1.0, "params": spring_params("linear", 1.0, base, psd, pk)}]
    for law in ("linear-square", "linear-cube"):
        rows += [{"law": law, "alpha": a, "params": spring_params(law, a, base, psd, pk)} for a in ALPHAS]
    rows.append({"law": "square-law damper", "alpha": 1.0, "params": damper_params(base, psd, pk)})
    return rows


DEFAULT_STEP = 0.001       # s, the communication step of the FMU runs (reproduce's, which has no --step)


def run_cases(rows: List[Dict], duration: float = 120.0, step: float = DEFAULT_STEP, seed: int = 0,
              settle: float = 5.0, processes: Optional[int] = None, fmu=None, reading: str = "stated",
              progress: bool = False) -> List[Dict]:
    """Run each case through the FMU on the paper road (as the reading defines it; in parallel processes)."""
    from harness.readings import road_from_spec
    from harness.simulate import run_many
    speed = tm.DEFAULTS["speed"]
    road = road_from_spec(reading, "paper", speed, seed=seed)
    jobs = [dict(road=road, speed=speed, duration=duration, step=step, params=r["params"], outputs=OUTPUTS)
            for r in rows]
    results = run_many(jobs, fmu=fmu, processes=processes, progress=progress,
                       label=f"nonlinear mounts, {len(jobs)} FMU runs of {duration:g} s")
    out = []
    for r, res in zip(rows, results):
        met = fq.time_metrics(res, step, settle)
        out.append({**r, "metrics": met, **_equivalents(res, r["params"], int(round(settle / step)))})
    return out


def format_tables(rows: List[Dict]) -> str:
    lines = ["Table 4 (ours, the paper's in brackets): spring laws sized to the rho = 1e6 optimum's peak force",
             "| spring | k_l / k_op | az w85, g | ax w85, g | defl front, mm | defl rear, mm | k_eq front, kN/m "
             "| k_eq rear, kN/m |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if r["law"] == "square-law damper":
            continue
        p = paper.TABLE4.get((r["law"], r["alpha"]))
        m = r["metrics"]
        ours = (m["az_w85_rms"] / paper.G, m["ax_w85_rms"] / paper.G, m["defl_front_rms"] * 1e3,
                m["defl_rear_rms"] * 1e3,
                r["k_eq_front"] / 1e3, r["k_eq_rear"] / 1e3)
        printed = p if p else (None,) * 6     # not `paper`: that is the module (Table 5 below needs it)
        scale = (1, 1, 10, 10, 1, 1)          # paper deflections in cm
        cells = [f"{o:.3f} ({pp * s:.3f})" if pp is not None else f"{o:.3f}" for o, pp, s in zip(ours, printed, scale)]
        lines.append(f"| {r['law']} | {r['alpha']:.2f} | " + " | ".join(cells) + " |")
    d = [r for r in rows if r["law"] == "square-law damper"]
    if d:
        r, m = d[0], d[0]["metrics"]
        lines += ["", "Table 5 (ours, the paper's in brackets): square-law dampers sized to the optimum's peak force",
                  "| az w85, g | ax w85, g | defl front, mm | defl rear, mm | c_eq front, kNs/m | c_eq rear, kNs/m |",
                  "|---|---|---|---|---|---|"]
        ours = (m["az_w85_rms"] / paper.G, m["ax_w85_rms"] / paper.G, m["defl_front_rms"] * 1e3,
                m["defl_rear_rms"] * 1e3,
                r["c_eq_front"] / 1e3, r["c_eq_rear"] / 1e3)
        scale = (1, 1, 10, 10, 1, 1)
        lines.append("| " + " | ".join(f"{o:.3f} ({pp * s:.3f})" for o, pp, s in zip(ours, paper.T5, scale)) + " |")
    return "\n".join(lines)


def check_size(n_cases: int, duration: float, step: float, processes: Optional[int] = None,
               step_option: Optional[str] = "--step") -> None:
    """Refuse, before any run, FMU runs whose records do not fit in memory (OutOfRange naming
    --duration and ``step_option``; None: the caller's step is fixed): each worker holds its
    run's record while this process keeps every finished one."""
    from harness.resources import check_run_size, usable_cpus
    workers = processes or min(n_cases, usable_cpus())
    check_run_size(duration, step, len(OUTPUTS), records=n_cases + workers, processes=workers + 1,
                   step_option=step_option)


def cli(args) -> int:
    from harness import readings
    reading = getattr(args, "reading", "stated")
    fmu = getattr(args, "fmu", None)
    if fmu:                              # checked before the runs: one line naming --fmu
        from harness.simulate import check_fmu_variables, ensure_fmu
        fmu = ensure_fmu(fmu)
        check_fmu_variables(fmu, OUTPUTS, "--fmu")
    todo = cases(reading)
    check_size(len(todo), args.duration, args.step)
    rows = run_cases(todo, args.duration, args.step, args.seed, fmu=fmu, reading=reading, progress=True)
    base, psd = readings.setup(reading)
    if args.json:
        print(strict_json({"command": "nonlinear", "reading": reading, "peaks": peaks(base, psd),
                          "cases": [{k: v for k, v in r.items()} for r in rows]}))
    else:
        pk = peaks(base, psd)
        print(f"reading {reading}; peaks (3 sigma of the linear optimum): y = {pk['y5'] * 1e3:.2f}/"
              f"{pk['y6'] * 1e3:.2f} mm, "
              f"v = {pk['v5']:.3f}/{pk['v6']:.3f} m/s (front/rear); {args.duration:g} s of the paper road, "
              f"seed {args.seed}")
        print(format_tables(rows))
    return 0
