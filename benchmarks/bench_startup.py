"""Benchmark: how long TruckCab.fmu takes to start in a host without Python.

    python benchmarks/bench_startup.py [--runs 15] [--fmu A.fmu [B.fmu ...]]

The plain C host (tests/c_host/fmi_host.c) runs under `env -i PATH=/usr/bin:/bin` in
fresh processes; each prints the wall time of fmi2Instantiate of its first instance (the
bridge finds and starts Python, the slave module is imported, the instance created) and
of its first fmi2DoStep.  Beside them, the floors the imports set, each in a fresh
`python -I` process of the interpreter that built the FMU: the bare interpreter, `import
numpy`, and `import numpy, scipy.linalg`.  Printed: the median and the minimum over the
runs (the machine is shared: the minimum is the cost, the median what a user sees).
Several --fmu (e.g. an older build) are run interleaved, so that they see the same load.
Nothing here is a test: run it by hand.
"""
from __future__ import annotations

import argparse
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))
BARE = {"PATH": "/usr/bin:/bin"}


def _c_host(tmp: Path) -> Path:
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not cc:
        raise SystemExit("bench_startup: no C compiler (cc) for the C host")
    exe = tmp / "fmi_host"
    subprocess.run([cc, "-O1", "-o", str(exe), str(ROOT / "tests" / "c_host" / "fmi_host.c"), "-ldl"], check=True)
    return exe


def _python_floor(code: str, runs: int) -> list:
    exe = [sys.executable, "-I", "-c", code]
    out = []
    for _ in range(runs):
        t0 = time.perf_counter()
        subprocess.run(exe, check=True, env=BARE)
        out.append(time.perf_counter() - t0)
    return out


def _fmt(label: str, xs) -> str:
    return f"{label:<52} median {statistics.median(xs) * 1e3:7.1f} ms   min {min(xs) * 1e3:7.1f} ms"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=15, help="fresh processes per figure (default 15)")
    ap.add_argument("--fmu", nargs="+", help="the FMUs (default: dist/TruckCab.fmu, rebuilt when stale)")
    args = ap.parse_args(argv)
    if args.fmu:
        fmus = [Path(f) for f in args.fmu]
    else:
        import build_fmu
        fmus = [build_fmu.default_fmu_path()]
        if build_fmu.is_stale(fmus[0]):
            build_fmu.build(fmus[0], quiet=True)
    from fmpy import read_model_description
    figures = {}
    with tempfile.TemporaryDirectory(prefix="bench_startup_") as tmp:
        tmp = Path(tmp)
        host = _c_host(tmp)
        cases = []
        for k, fmu in enumerate(fmus):
            unz = tmp / f"unz{k}"
            with zipfile.ZipFile(fmu) as z:
                z.extractall(unz)
            cases.append((fmu, unz, read_model_description(str(fmu)).guid))
            figures[fmu] = ([], [], [])
        for _ in range(args.runs):
            for fmu, unz, guid in cases:
                t0 = time.perf_counter()
                run = subprocess.run([str(host), "--fmu", str(unz), "--id", "TruckCab", "--guid", guid, "--steps",
                                      "1", "--timing"], env=BARE, capture_output=True, text=True, timeout=120)
                wall = time.perf_counter() - t0
                m = re.search(r"instantiate_s=([\d.]+) first_step_s=([\d.]+)", run.stderr)
                if run.returncode != 0 or not m:
                    raise SystemExit(f"bench_startup: the C host failed ({run.returncode}) on {fmu}:\n{run.stderr}")
                inst, step, whole = figures[fmu]
                inst.append(float(m.group(1)))
                step.append(float(m.group(2)))
                whole.append(wall)
    for fmu, (inst, step, whole) in figures.items():
        print(f"TruckCab.fmu startup in the plain C host (env -i), {args.runs} fresh processes; {fmu}")
        print(_fmt("fmi2Instantiate, first instance", inst))
        print(_fmt("first fmi2DoStep", step))
        print(_fmt("instantiate + first step", [a + b for a, b in zip(inst, step)]))
        print(_fmt("whole process (load, instantiate, 1 step, exit)", whole))
    print(f"floors: fresh `{sys.executable} -I` processes")
    print(_fmt("  bare interpreter", _python_floor("pass", args.runs)))
    print(_fmt("  import numpy", _python_floor("import numpy", args.runs)))
    print(_fmt("  import numpy, scipy.linalg", _python_floor("import numpy, scipy.linalg", args.runs)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
