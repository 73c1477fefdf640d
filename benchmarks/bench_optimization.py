"""Benchmark: the frequency-domain route against time-domain FMU runs, measured in one run.

    python benchmarks/bench_optimization.py [--td-seconds 200]

Prints
  * one J evaluation: frequency domain (eq. (4)-(5)) vs one FMU run of the paper road
    (--td-seconds of road at 1 ms, the length that brings the TD metrics within ~1 %);
  * a whole Table 3 (six Hooke-Jeeves optimizations): measured in the frequency domain;
    for the FMU route the measured per-evaluation time times the same number of
    evaluations (running it would take hours; the figure says so);
  * FMU throughput: microseconds per communication step.
"""
import argparse
import time


from harness import frequency as fq
from harness import optimize as op
from harness.road import road_from_spec
from harness.simulate import FMUSession, simulate


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--td-seconds", type=float, default=200.0)
    ap.add_argument("--repeat", type=int, default=20)
    args = ap.parse_args()
    speed = 80 / 3.6

    t0 = time.perf_counter()
    for _ in range(args.repeat):
        J_fd = fq.performance_index(fq.analyze(n_per_hz=op.OPT_N_PER_HZ), 1e6)
    fd_eval = (time.perf_counter() - t0) / args.repeat

    with FMUSession() as s:
        road = road_from_spec("paper", speed, seed=0)
        t0 = time.perf_counter()
        res = simulate(road, speed, args.td_seconds, 0.001, session=s)
        J_td = fq.performance_index(fq.time_metrics(res, 0.001, settle=5.0), 1e6)
        td_eval = time.perf_counter() - t0
    steps = int(args.td_seconds / 0.001)

    t0 = time.perf_counter()
    results = op.table3()
    fd_table = time.perf_counter() - t0
    evals = sum(o.evaluations for o in results)

    print(f"one J evaluation, frequency domain : {fd_eval * 1e3:9.1f} ms   J = {J_fd:.5g}")
    print(f"one J evaluation, FMU ({args.td_seconds:g} s road)  : {td_eval:9.2f} s    J = {J_td:.5g} "
          f"({abs(J_td / J_fd - 1) * 100:.2f} % from the FD value)")
    print(f"  ratio FMU / FD                   : {td_eval / fd_eval:9.0f} x")
    print(f"  FMU throughput                   : {td_eval / steps * 1e6:9.1f} us per 1 ms step "
          "(incl. road synthesis, metrics)")
    print(f"Table 3 (6 optimizations, {evals} evaluations)")
    print(f"  frequency domain, measured       : {fd_table:9.1f} s")
    print(f"  FMU route, {evals} x measured eval: {evals * td_eval / 3600:9.1f} h (extrapolated)")
    print(f"  ratio                            : {evals * td_eval / fd_table:9.0f} x")


if __name__ == "__main__":
    main()
