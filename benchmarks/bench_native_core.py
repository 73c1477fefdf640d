"""Per-step time of the native model core in a C host (tests/c_host/native_core_driver.c).

    python benchmarks/bench_native_core.py [--steps N] [--dt H] [--repeat R] [--cflags=-O3]

One step = set the 10 inputs, tc_step, read the 41 outputs, timed in C over N steps after a
warm-up (the step maps cached).  Cases: the default conventional mounts (linear: the exact step,
one matrix-vector product), EIC, and the paper's nonlinear mounts (RK4 substeps).  The best of
R repeats is printed.  Targets (issue 27): <= 1.0 us linear, <= 3 us nonlinear.
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
NATIVE = ROOT / "fmu_src" / "native"
sys.path.insert(0, str(ROOT))

CASES = {
    "conventional (linear)": ("conventional", {}),
    "eic (linear)": ("eic", {}),
    "nonlinear springs + dampers (RK4)": ("conventional", {"kq5": 2e6, "kc6": 5e8, "cn5": 2e4, "cn6": 1e4}),
}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=200000)
    ap.add_argument("--dt", type=float, default=1e-3)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--cflags", default="-O3", help="optimization flags for gcc (default -O3, as the FMU is built)")
    a = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT / "fmu_src"))
    import truckcab_fmu  # the value references
    vr = {v.name: k for k, v in truckcab_fmu.TruckCab(instance_name="bench").vars.items()}
    with tempfile.TemporaryDirectory() as tmp:
        exe = Path(tmp) / "driver"
        driver = ROOT / "tests" / "c_host" / "native_core_driver.c"
        subprocess.run(["gcc", "-std=c99", *a.cflags.split(), f"-I{NATIVE}", str(driver),
                        str(NATIVE / "tc_model.c"), str(NATIVE / "truckcab_gen.c"), "-lm", "-o", str(exe)], check=True)
        print(f"native core (gcc {a.cflags}), one step of {a.dt:g} s (set 10 inputs, step, read 41 outputs), "
              f"best of {a.repeat}:")
        for label, (sus, extra) in CASES.items():
            cmds = [f"string {vr['suspension']} {sus}"] + [f"real {vr[k]} {v!r}" for k, v in extra.items()]
            cmds += ["init 0", f"bench 1000 {a.dt!r}"] + [f"bench {a.steps} {a.dt!r}"] * a.repeat
            out = subprocess.run([str(exe)], input="\n".join(cmds) + "\n", capture_output=True, text=True,
                                 check=True).stdout.splitlines()
            times = [float(x.split()[1]) for x in out if x.startswith("t ")][1:]
            errors = [x for x in out if x.startswith("err")]
            if errors:
                raise SystemExit(f"{label}: {errors[0]}")
            print(f"  {label:36s} {min(times) * 1e6:7.3f} us/step")


if __name__ == "__main__":
    main()
