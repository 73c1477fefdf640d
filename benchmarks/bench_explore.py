"""Benchmark: the explore page's update latency, and a client that disconnects mid-update.

    python benchmarks/bench_explore.py [--changes 50] [--suspension conventional] [--json]

Starts `truckcab explore --port 0` in its own process (as a user would), loads the page's
callback graph (/_dash-dependencies) and sends, as the browser's Dash renderer does, one
POST /_dash-update-component per design change: ``--changes`` changes in a row of k5 (a
typed value, the main callback: metrics, PSD, trade-off, modes and mode shape) and as many
slider moves (the slider-to-typed-value callback runs in the browser since issue 30, so it
costs no request and is timed as 0; a slider move is then the design change alone).  Then 22 speed slider moves
(both callbacks; each a new speed, so a new trade-off plane, which the server's worker process
computes while the page shows the design: the poll that draws the plane, as the page's
front-interval sends it every 150 ms, is timed from the last move).  Each request's latency is
the wall time from sending to the whole response read, on a kept-alive connection.  Target:
each update < 100 ms on 2 cores.  Also printed: the server's CPU time per slider move (both
callbacks; /proc), which depends little on what else the machine runs, and the load average.

Then the disconnects: clients that send a whole update request and close before reading the
answer, and clients that close after half of the request body; the server must still
answer a normal update afterwards, and its process be alive.  Last, 3 s of a pure-Python
unit of work in this process alone: how long the machine itself stalls a thread (read the
maxima beside it).
"""
import argparse
import http.client
import json
import os
import re
import socket
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))          # this checkout, as bench_speed (run from anywhere)


def start_server():
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    p = subprocess.Popen([sys.executable, "-m", "harness.cli", "explore", "--port", "0"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, env=env, cwd=ROOT)
    m = re.match(r"truckcab explore: http://([\d.]+):(\d+)/", p.stdout.readline())
    if not m:
        p.kill()
        raise SystemExit(f"the server did not start: {p.stderr.read()}")
    return p, m.group(1), int(m.group(2))


def callback(deps, output_part):
    """The dependency whose output names ``output_part``."""
    return next(d for d in deps if output_part in d["output"])


def outputs_of(dep):
    """Dash's outputs list of a multi-output callback ('..a.b...c.d..')."""
    spec = dep["output"]
    parts = spec[2:-2].split("...") if spec.startswith("..") else [spec]
    return [{"id": p.rsplit(".", 1)[0], "property": p.rsplit(".", 1)[1]} for p in parts]


GEN = [0]


def wanted(values):
    """The page's numbered design (the ``wanted`` store the browser makes from the controls)."""
    names = ("k5", "k6", "c5", "c6", "k55", "k66")
    return {"client": "bench", "gen": GEN[0], "suspension": values["suspension.value"],
            "texts": {n: values[f"input-{n}.value"] for n in names}, "speed": values["input-speed.value"],
            "road": values["road.value"], "reading": values["reading.value"]}


def request(dep, values, changed):
    """A /_dash-update-component body: values {"id.prop": value} for the dependency's inputs
    (the design update's input is the ``wanted`` design made from the controls' values: a new
    generation for each change, the same for a plane poll)."""
    if any(i["id"] == "wanted" for i in dep["inputs"]):
        poll = changed == ["front-interval.n_intervals"]
        GEN[0] += not poll
        values = {**values, "wanted.data": wanted(values)}
        changed = changed if poll else ["wanted.data"]
    ins = [{"id": i["id"], "property": i["property"], "value": values[f"{i['id']}.{i['property']}"]}
           for i in dep["inputs"]]
    st = [{"id": s["id"], "property": s["property"], "value": values.get(f"{s['id']}.{s['property']}")}
          for s in dep["state"]]
    outs = outputs_of(dep)
    if dep.get("clientside_function"):
        return None
    return json.dumps({"output": dep["output"], "outputs": outs if len(outs) > 1 or dep["output"].startswith("..")
                       else outs[0], "inputs": ins, "state": st, "changedPropIds": changed}).encode()


def server_cpu(pid):
    """CPU seconds (user + system) the server process has used (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def post(conn, body):
    """(seconds, status, body) of one update; a callback the browser runs itself (clientside,
    e.g. the slider's typed value) costs no request: (0, 200, b"")."""
    if body is None:
        return 0.0, 200, b""
    t0 = time.perf_counter()
    conn.request("POST", "/_dash-update-component", body, {"Content-Type": "application/json"})
    r = conn.getresponse()
    data = r.read()
    return time.perf_counter() - t0, r.status, data


def wait_front(conn, main_cb, values, interval=0.15, timeout=60.0):
    """Poll as the page does (front-interval, every 150 ms) until the update draws the design's
    trade-off plane (Pareto front, Table 3 points); seconds from the first poll (204: still computing)."""
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < timeout:
        dt, status, body = post(conn, request(main_cb, values, ["front-interval.n_intervals"]))
        if status == 200:
            return time.perf_counter() - t0
        assert status == 204, status
        time.sleep(interval)
    raise SystemExit("the Pareto front never came")


def machine_stalls(seconds=3.0):
    """The machine's own hiccups, for reading the maxima: a ~2 ms pure-Python unit of work
    timed over and over in this process alone (the server stopped); (median ms, max ms, units
    over 20 ms).  On a shared machine a unit now and then takes ~100 ms: that is the machine."""
    def unit():
        s = 0
        for i in range(40000):
            s += i * i
        return s
    w, t_end = [], time.perf_counter() + seconds
    while time.perf_counter() < t_end:
        t = time.perf_counter()
        unit()
        w.append(1e3 * (time.perf_counter() - t))
    return statistics.median(w), max(w), sum(x > 20 for x in w), len(w)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--changes", type=int, default=50)
    ap.add_argument("--suspension", default="conventional", choices=["conventional", "eic", "ecd"])
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    proc, host, port = start_server()
    try:
        conn = http.client.HTTPConnection(host, port, timeout=30)
        conn.request("GET", "/")
        conn.getresponse().read()
        conn.request("GET", "/_dash-dependencies")
        deps = json.loads(conn.getresponse().read())
        main_cb = callback(deps, "metric-az_wk_rms.children")
        sync_cb = callback(deps, "input-k5.value")
        from fmu_src import truckcab_model as tm
        values = {"suspension.value": a.suspension, "speed.value": 80, "input-speed.value": "80",
                  "road.value": "paper", "reading.value": "stated", "mode-select.value": 0, "preset.value": None,
                  "design-store.data": None, "front-interval.n_intervals": None}
        for n in ("k5", "k6", "c5", "c6", "k55", "k66"):
            values[f"input-{n}.value"] = f"{tm.DEFAULTS[n] / 1e3:.4g}"
            values[f"slider-{n}.value"] = 0.0
        # the page's first update (the server asked its worker for the default fronts at start)
        dt, status, _ = post(conn, request(main_cb, values, ["suspension.value"]))
        first = dt
        assert status == 200, status
        front_at_start = wait_front(conn, main_cb, values)
        lat_main, lat_sync, lat_move = [], [], []
        cpu0 = server_cpu(proc.pid)
        for i in range(a.changes):
            k5 = 60.0 + 3.0 * i                                  # kN/m, a new value each time
            values["slider-k5.value"] = __import__("math").log10(k5)
            dt, status, _ = post(conn, request(sync_cb, values, ["slider-k5.value"]))
            assert status == 200, status
            lat_sync.append(dt)
            values["input-k5.value"] = f"{k5:g}"
            dt, status, body = post(conn, request(main_cb, values, ["input-k5.value"]))
            assert status == 200 and b"metric-az_wk_rms" in body, status
            lat_main.append(dt)
            lat_move.append(lat_sync[-1] + dt)

        cpu = (server_cpu(proc.pid) - cpu0) / a.changes

        # speed slider moves: each a new speed, so a new Pareto front (computed by the server's
        # worker process; the page draws it when its poll finds it): both callbacks timed
        lat_speed = []
        for v in list(range(85, 121, 5)) + list(range(75, 9, -5)):
            values["speed.value"] = v
            dt_s, status, _ = post(conn, request(sync_cb, values, ["speed.value"]))
            assert status == 200, status
            values["input-speed.value"] = f"{v:g}"
            dt_m, status, body = post(conn, request(main_cb, values, ["input-speed.value"]))
            assert status == 200 and b"metric-az_wk_rms" in body, status
            lat_speed.append(dt_s + dt_m)
        front_after_speed = wait_front(conn, main_cb, values)

        # disconnects mid-update
        body = request(main_cb, {**values, "input-k5.value": "123"}, ["input-k5.value"])
        head = (f"POST /_dash-update-component HTTP/1.1\r\nHost: {host}:{port}\r\n"
                f"Content-Type: application/json\r\nContent-Length: {len(body)}\r\n\r\n").encode()
        for _ in range(10):
            with socket.create_connection((host, port)) as s:        # whole request, answer never read
                s.sendall(head + body)
            with socket.create_connection((host, port)) as s:        # half the body, then gone
                s.sendall(head + body[:len(body) // 2])
            with socket.create_connection((host, port)) as s:        # closed at once with a reset
                s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, b"\x01\x00\x00\x00\x00\x00\x00\x00")
                s.sendall(head + body)
        time.sleep(0.5)
        conn2 = http.client.HTTPConnection(host, port, timeout=30)
        dt, status, _ = post(conn2, request(main_cb, values, ["input-k5.value"]))
        alive = status == 200 and proc.poll() is None
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()

    stall = machine_stalls()

    def summary(x):
        x = sorted(x)
        return {"median_ms": 1e3 * statistics.median(x), "p90_ms": 1e3 * x[int(0.9 * (len(x) - 1))],
                "max_ms": 1e3 * x[-1], "under_100ms": sum(v < 0.1 for v in x), "n": len(x)}
    res = {"suspension": a.suspension, "cpus": os.cpu_count(), "first_update_ms": 1e3 * first,
           "design_change": summary(lat_main), "slider_sync": summary(lat_sync),
           "slider_move": summary(lat_move), "speed_move": summary(lat_speed),
           "front_at_start_ms": 1e3 * front_at_start,
           "front_after_last_speed_ms": 1e3 * front_after_speed,
           "slider_move_total_median_ms": 1e3 * (statistics.median(lat_main) + statistics.median(lat_sync)),
           "server_cpu_per_slider_move_ms": 1e3 * cpu, "load_average_1min": os.getloadavg()[0],
           "after_30_disconnects": "answers" if alive else "DEAD",
           "machine_unit_median_ms": stall[0], "machine_unit_max_ms": stall[1],
           "machine_units_over_20ms": stall[2], "machine_units": stall[3]}
    if a.json:
        print(json.dumps(res))
        return
    print(f"explore, {a.suspension} mount, {a.changes} design changes in a row ({os.cpu_count()} cores):")
    print(f"  first update: {res['first_update_ms']:.0f} ms (its trade-off plane drawn "
          f"{res['front_at_start_ms']:.0f} ms later)")
    for name in ("design_change", "slider_sync", "slider_move", "speed_move"):
        s = res[name]
        print(f"  {name:<14} median {s['median_ms']:6.1f} ms  p90 {s['p90_ms']:6.1f} ms  max {s['max_ms']:6.1f} ms"
              f"  under 100 ms: {s['under_100ms']}/{s['n']}")
    print(f"  a slider move (both callbacks), median: {res['slider_move_total_median_ms']:.1f} ms; "
          f"server CPU per move {res['server_cpu_per_slider_move_ms']:.1f} ms (load average "
          f"{res['load_average_1min']:.1f})")
    print("  slider_move: both callbacks of a k5 slider move; speed_move: both callbacks of a speed slider move")
    print(f"  (a new speed: a new trade-off plane, drawn {res['front_after_last_speed_ms']:.0f} ms after the last)")
    print(f"  after 30 clients disconnected mid-update the server {res['after_30_disconnects']}")
    print(f"  the machine alone (server stopped): a {stall[0]:.1f} ms pure-Python unit took up to "
          f"{stall[1]:.0f} ms ({stall[2]} of {stall[3]} over 20 ms; load average {os.getloadavg()[0]:.1f})")


if __name__ == "__main__":
    main()
