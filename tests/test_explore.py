"""`truckcab explore`: the page in a real headless browser (Debian's chromium and chromedriver
through selenium), its numbers against `truckcab analyze --json`, and the functions behind it.

The browser tests skip, saying why, where dash, selenium, chromium or chromedriver is missing.
Screenshots go to the test's tmp_path.
"""
import json
import math
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from fmu_src import truckcab_model as tm

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}
ENV.pop("http_proxy", None), ENV.pop("HTTP_PROXY", None)


def cli(*args, check=True):
    """`truckcab ARGS` (harness.cli.main in this process: the command line's own code, without
    a fresh interpreter per call); returns .returncode, .stdout, .stderr."""
    import contextlib
    import io
    import types
    from harness.cli import main
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(list(args))
    p = types.SimpleNamespace(returncode=rc, stdout=out.getvalue(), stderr=err.getvalue())
    if check and rc != 0:
        raise AssertionError(p.stderr)
    return p


def analyze_json(tmp_path, *args):
    return json.loads(cli("analyze", "--json", "--out", str(tmp_path / "an"), *args).stdout)["metrics"]


# ---------------------------------------------------------------------------
# without a browser
# ---------------------------------------------------------------------------


def test_mode_shapes_are_the_modes_command_modes():
    """The drawn shapes are tm.damped_modes' modes, and each shape is an eigenvector: the
    undamped conventional truck's shapes satisfy K phi = w^2 M phi."""
    from harness.explore import modeshapes
    for sus in tm.SUSPENSION_TYPES:
        model = tm.build_model({}, sus)
        shapes = modeshapes.mode_shapes(model, include_internal=True)
        assert [s.mode for s in shapes] == tm.damped_modes(model)
    bare = tm.build_model({k: 0.0 for k in ("c1", "c2", "c3", "c4", "ct1", "ct2", "ct3", "ct4", "c5", "c6")})
    for s in modeshapes.mode_shapes(bare):
        w2 = (2 * math.pi * s.mode.frequency_hz) ** 2
        r = bare.K_total @ s.shape - w2 * bare.M @ s.shape
        assert np.linalg.norm(r) < 1e-6 * np.linalg.norm(bare.K_total @ s.shape)


def test_outline_moves_as_the_shape():
    """A pure cab-bounce shape lifts the cab outline by the amplitude and leaves the rest."""
    from harness.explore import modeshapes
    q = np.zeros(tm.N_Q)
    q[tm.COORDINATES.index("z_c")] = 1.0
    rest, moved = modeshapes.outline({}, np.zeros(tm.N_Q)), modeshapes.outline({}, q, amplitude=0.3)
    assert np.allclose(moved["cab"][1] - rest["cab"][1], 0.3)
    assert np.allclose(moved["cab"][0], rest["cab"][0])
    for name in ("tractor", "semitrailer", "axle1", "axle4"):
        assert np.allclose(moved[name][1], rest[name][1]) and np.allclose(moved[name][0], rest[name][0])


def test_modes_plot_writes_the_strip(tmp_path):
    p = cli("modes", "--plot", "--out", str(tmp_path / "m"), "--suspension", "ecd")
    png = tmp_path / "m" / "mode_shapes.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"wrote {png}" in p.stdout


def test_page_numbers_are_analyze_json(tmp_path):
    """compute.metrics is analyze --json for the same inputs, to the last bit (one function)."""
    from harness.explore import compute as c
    d = c.parse_design({"k5": "150", "k6": "80", "c5": "6", "c6": "4", "k55": "900", "k66": "700"}, "eic", 60,
                       "iso8608:C", "paper")
    got = c.metrics(d).metrics
    want = analyze_json(tmp_path, "--suspension", "eic", "--reading", "paper", "--road", "iso8608:C",
                        "--speed-kmh", "60", "--set", "k5=150e3", "--set", "k6=80e3", "--set", "c5=6e3",
                        "--set", "c6=4e3", "--set", "k55=900e3", "--set", "k66=700e3")
    assert got == want
    # the design's --set line reproduces it
    line = d.set_line().split()[1:]
    assert analyze_json(tmp_path, *line[1:]) == want


@pytest.mark.parametrize("text", ["abc", "-5", "0"])
def test_bad_value_message_is_the_cli_message(text, tmp_path):
    from harness.explore import compute as c
    with pytest.raises(c.DesignError) as err:
        c.parse_design({"k5": text, "k6": "69.6", "c5": "9.63", "c6": "5.8"}, "conventional", 80, "paper", "stated")
    si = text if text == "abc" else f"{float(text) * 1e3:g}"
    p = cli("analyze", "--out", str(tmp_path / "a"), "--set", f"k5={si}", check=False)
    assert p.returncode == 2
    assert c.cli_message(str(err.value)) == p.stderr.strip()


@pytest.mark.parametrize("text", ["abc", "500", "1", "nan"])
def test_bad_speed_message_is_the_cli_message(text, tmp_path):
    """A typed speed goes through --speed-kmh's own check: the same one-line message."""
    from harness.explore import compute as c
    with pytest.raises(c.DesignError) as err:
        c.parse_design({"k5": "116", "k6": "69.6", "c5": "9.63", "c6": "5.8"}, "conventional", text, "paper",
                       "stated")
    p = cli("analyze", "--out", str(tmp_path / "a"), "--speed-kmh", text, check=False)
    assert p.returncode == 2
    assert c.cli_message(str(err.value)) == p.stderr.strip()
    assert "--speed-kmh" in p.stderr and "180" in p.stderr


def test_typed_speed_is_analyze_speed(tmp_path):
    from harness.explore import compute as c
    d = c.parse_design({"k5": "116", "k6": "69.6", "c5": "9.63", "c6": "5.8"}, "conventional", " 137.5 ", "paper",
                       "stated")
    assert d.speed_kmh == 137.5
    assert c.metrics(d).metrics == analyze_json(tmp_path, "--speed-kmh", "137.5", "--set", "k5=116e3",
                                                "--set", "k6=69.6e3", "--set", "c5=9.63e3", "--set", "c6=5.8e3")


def test_plane_off_the_request_path_is_the_functions():
    """plane_if_ready says None at first (the plane is being computed, here in a thread), then
    gives trade_off_plane's numbers: the front and the Table 3 points of that key."""
    from harness.explore import compute as c
    key = ("eic", "iso8608:B", "paper", 63.0)
    first = c.plane_if_ready(*key)
    got = c.wait_plane(*key)
    want = c.trade_off_plane(*key)
    assert first is None or first is got
    assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1]) and got[2] == want[2]
    assert c.plane_if_ready(*key) is got


def test_pareto_front_is_non_dominated():
    from harness.explore import compute as c
    d, a = c.pareto_front("conventional", "paper", "stated", 80.0)
    assert len(d) >= 5 and np.all(np.diff(d) > 0) and np.all(np.diff(a) < 0)
    # the baseline design is on the dominated side of (or on) the front
    m = c.metrics(c.Design("conventional", (), 80.0, "paper", "stated")).metrics
    assert m["az_wk_rms"] >= np.interp(c.mean_deflection(m), d, a) * (1 - 1e-9) or c.mean_deflection(m) < d[0]


def test_study_toml_loads(tmp_path):
    from harness.explore import compute as c
    from harness.sweep.study import load_study
    d = c.parse_design({"k5": "150", "k6": "80", "c5": "6", "c6": "4", "k55": "900", "k66": "700"}, "ecd", 70,
                       "paper", "paper")
    path = tmp_path / "s.toml"
    path.write_text(d.study_toml())
    study = load_study(path)
    assert study.suspension == ["ecd"] and study.speeds_kmh == [70.0] and study.reading == "paper"
    (case,) = study.cases()
    assert dict(case.params) == pytest.approx(dict(d.values), rel=1e-15)


@pytest.mark.slow
def test_ride_job_is_truckcab_ride(tmp_path):
    """The page's ride (background thread, progress) gives `truckcab ride --json`'s metrics
    and its ride.csv."""
    from harness.explore import compute as c
    d = c.parse_design({"k5": "116", "k6": "69.6", "c5": "9.63", "c6": "5.8"}, "conventional", 80, "paper",
                       "stated")
    job = c.RideJob(d, "bump:height=0.05,length=0.5,at=20", 6.0).start()
    seen = set()
    while not job.done:
        seen.add(round(job.progress, 3))
        time.sleep(0.01)
    assert job.error is None and job.progress == 1.0
    out = tmp_path / "r"
    p = cli("ride", "--road", "bump:height=0.05,length=0.5,at=20", "--duration", "6", "--json", "--out", str(out))
    assert json.loads(p.stdout)["metrics"] == job.metrics
    assert job.csv() == (out / "ride.csv").read_text()
    with pytest.raises(c.DesignError, match="its features lie at"):
        c.RideJob(d, "bump:height=0.05,length=0.5,at=2000", 6.0).check()


@pytest.mark.parametrize("road, duration", [("paper", 4.0), ("paper", 5.5), ("iso8608:C", 5.0)])
def test_ride_duration_message_is_the_cli_message(road, duration, tmp_path):
    """The page's ride refuses what `truckcab ride` refuses before running, with its message
    (harness.options.ride_settle: the transient left out, the 1 s the metrics need)."""
    from harness.explore import compute as c
    d = c.parse_design({"k5": "116", "k6": "69.6", "c5": "9.63", "c6": "5.8"}, "conventional", 80, "paper",
                       "stated")
    with pytest.raises(c.DesignError) as err:
        c.RideJob(d, road, duration).check()
    p = cli("ride", "--road", road, "--duration", f"{duration:g}", "--out", str(tmp_path / "r"), check=False)
    assert p.returncode == 2
    assert c.cli_message(str(err.value), "ride") == p.stderr.strip()


def test_port_taken_is_one_line(tmp_path):
    pytest.importorskip("dash")
    import socket
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen(1)
    try:
        p = cli("explore", "--port", str(s.getsockname()[1]), check=False)
    finally:
        s.close()
    assert p.returncode == 2 and p.stdout == ""
    assert re.fullmatch(r"truckcab explore: error: --host 127\.0\.0\.1 --port \d+: cannot listen there "
                        r"\(Address already in use\); .*\n", p.stderr)


# ---------------------------------------------------------------------------
# in the browser
# ---------------------------------------------------------------------------


def _browser_or_skip():
    pytest.importorskip("dash", reason="the [explore] extra (dash) is not installed")
    webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is not installed (the [test] extra)")
    chrome = shutil.which("chromium") or shutil.which("chromium-browser")
    driver = shutil.which("chromedriver")
    if not chrome or not driver:
        pytest.skip("Debian's chromium and chromium-driver are not installed (apt-get install chromium "
                    "chromium-driver; .ci/run does)")
    from selenium.webdriver.chrome.service import Service
    opts = webdriver.ChromeOptions()
    opts.binary_location = chrome
    for a in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--window-size=1500,1900",
              "--no-proxy-server", "--disable-gpu"):
        opts.add_argument(a)
    try:
        return webdriver.Chrome(service=Service(driver), options=opts)
    except Exception as exc:           # e.g. a chromium that cannot start here
        pytest.skip(f"headless chromium did not start: {str(exc).splitlines()[0]}")


@pytest.fixture(scope="module")
def server():
    """`truckcab explore --port 0` in its own process; yields its address."""
    pytest.importorskip("dash", reason="the [explore] extra (dash) is not installed")
    p = subprocess.Popen([sys.executable, "-m", "harness.cli", "explore", "--port", "0"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, env=ENV, cwd=ROOT)
    line = p.stdout.readline()
    m = re.match(r"truckcab explore: (http://127\.0\.0\.1:\d+/) ", line)
    if not m:
        p.kill()
        raise AssertionError(f"no address printed: {line!r} {p.stderr.read()}")
    yield m.group(1)
    p.terminate()
    try:
        p.wait(10)
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait()
    assert p.returncode in (143, -15)


@pytest.fixture
def browser():
    b = _browser_or_skip()
    yield b
    b.quit()


def _wait(cond, timeout=30.0, what="condition"):
    """cond()'s first true value; the page not there yet (an element missing or replaced, a
    script failing on a half-drawn graph: selenium's WebDriverException) counts as not yet."""
    from selenium.common.exceptions import WebDriverException
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        try:
            v = cond()
        except WebDriverException:
            v = None
        if v:
            return v
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def _shown(b):
    from harness.explore.app import METRIC_ROWS
    out = {}
    for key, _, _, factor, digits in METRIC_ROWS:
        text = b.find_element("id", f"metric-{key}").text
        out[key] = (float(text) / factor, 0.5 * 10 ** -digits / factor)
    return out


def _settled(b, previous=None):
    """The shown metrics once they are there and differ from ``previous`` (a text snapshot)."""
    def ready():
        txt = [b.find_element("id", f"metric-{k}").text for k in ("az_wk_rms", "defl_rear_rms")]
        return all(txt) and txt != previous and txt
    return _wait(ready, what="the metrics to update")


def _snapshot(b):
    return [b.find_element("id", f"metric-{k}").text for k in ("az_wk_rms", "defl_rear_rms")]


def _quiet(b, still=0.6, timeout=30.0):
    """Wait until the page has no callback in flight (Dash marks the document) and the shown
    metrics stay the same for ``still`` s."""
    t0 = time.monotonic()
    last, since = None, time.monotonic()
    while time.monotonic() - t0 < timeout:
        busy = b.execute_script("return !!document.querySelector('[data-dash-is-loading=\"true\"]')")
        snap = _snapshot(b)
        if snap != last or busy:
            last, since = snap, time.monotonic()
        elif time.monotonic() - since >= still:
            return snap
        time.sleep(0.05)
    raise AssertionError("the page did not settle")


def _type(b, name, text):
    from selenium.webdriver.common.keys import Keys
    el = b.find_element("id", f"input-{name}")
    el.send_keys(Keys.CONTROL, "a")
    el.send_keys(Keys.BACKSPACE)
    el.send_keys(text, Keys.ENTER)


def _assert_matches(b, tmp_path, *args):
    want = analyze_json(tmp_path, *args)
    for key, (value, half_digit) in _shown(b).items():
        assert abs(value - want[key]) <= half_digit * 1.0001, (key, value, want[key])


def test_server_survives_clients_that_leave(server):
    """Clients that close mid-request (half a body, or the whole request with the answer
    never read) do not stop the server: the next page load is answered."""
    import socket
    import urllib.request
    host, port = re.match(r"http://([\d.]+):(\d+)/", server).groups()
    body = b'{"output": "metric-az_wk_rms.children", "inputs": []}'
    head = (f"POST /_dash-update-component HTTP/1.1\r\nHost: {host}:{port}\r\nContent-Type: application/json\r\n"
            f"Content-Length: {len(body)}\r\n\r\n").encode()
    for part in (body[:10], body, body):
        with socket.create_connection((host, int(port))) as s:
            s.sendall(head + part)
    opener = urllib.request.build_opener(urllib.request.ProxyHandler({}))
    assert b"TruckCab explore" in opener.open(server, timeout=30).read()


@pytest.mark.slow
def test_page_in_the_browser(server, browser, tmp_path):
    from selenium.webdriver.common.action_chains import ActionChains
    b = browser
    b.get(server)
    _settled(b)
    b.save_screenshot(str(tmp_path / "page_baseline.png"))
    _assert_matches(b, tmp_path)                           # the defaults: `truckcab analyze`

    # move a slider (drag the k6 handle left): the typed value follows, the metrics follow that value
    before = _snapshot(b)
    handle = b.find_element("css selector", "#slider-k6 [role=slider]")
    ActionChains(b).click_and_hold(handle).move_by_offset(-60, 0).release().perform()
    _settled(b, before)
    _quiet(b)
    k6 = b.find_element("id", "input-k6").get_attribute("value")
    assert float(k6) < 69.6
    # type a value
    before = _snapshot(b)
    _type(b, "c5", "4.5")
    _settled(b, before)
    _quiet(b)
    assert b.find_element("id", "input-k6").get_attribute("value") == k6
    _assert_matches(b, tmp_path, "--set", f"k6={float(k6) * 1e3!r}", "--set", "c5=4500")

    # type a speed: the slider follows, the metrics are --speed-kmh's; the plane's front comes
    # from the server's worker and is pareto_front's for that speed
    before = _snapshot(b)
    _type(b, "speed", "97.5")
    _settled(b, before)
    _quiet(b)
    sets = ("--set", f"k6={float(k6) * 1e3!r}", "--set", "c5=4500")
    _assert_matches(b, tmp_path, "--speed-kmh", "97.5", *sets)
    assert float(b.find_element("css selector", "#speed [role=slider]").get_attribute("aria-valuenow")) > 90
    from harness.explore import compute as c
    fd, fa = c.pareto_front("conventional", "paper", "stated", 97.5)
    drawn = _wait(lambda: b.execute_script(
        "const g = document.querySelector('#tradeoff-graph .js-plotly-plot');"
        "return g && g.data[0].x.length ? [Array.from(g.data[0].x), Array.from(g.data[0].y)] : null;"),
        what="the Pareto front at 97.5 km/h")
    assert np.allclose(drawn[0], fd * 1e3, rtol=1e-12) and np.allclose(drawn[1], fa, rtol=1e-12)
    # a bad speed: the CLI's message, the last valid design kept
    before = _snapshot(b)
    _type(b, "speed", "250")
    msg = _wait(lambda: b.find_element("id", "message").text, what="the speed's error message")
    want = cli("analyze", "--out", str(tmp_path / "bad"), "--speed-kmh", "250", check=False).stderr.strip()
    assert msg.splitlines()[0] == want
    assert _snapshot(b) == before
    _type(b, "speed", "80")
    _wait(lambda: not b.find_element("id", "message").text, what="the message to clear")
    _settled(b, before)
    _quiet(b)
    _assert_matches(b, tmp_path, *sets)
    # the speed slider moves the typed speed (a multiple of its 5 km/h step)
    before = _snapshot(b)
    handle = b.find_element("css selector", "#speed [role=slider]")
    ActionChains(b).click_and_hold(handle).move_by_offset(-50, 0).release().perform()
    _settled(b, before)
    _quiet(b)
    v = float(b.find_element("id", "input-speed").get_attribute("value"))
    assert v < 80 and v % 5 == 0
    _assert_matches(b, tmp_path, "--speed-kmh", f"{v:g}", *sets)
    _type(b, "speed", "80")
    _quiet(b)

    # switch the mount type: the series springs appear, the metrics are EIC's
    before = _snapshot(b)
    b.find_element("css selector", "#suspension input[value='eic']").click()
    _settled(b, before)
    assert b.find_element("id", "row-k55").is_displayed()
    _quiet(b)
    _assert_matches(b, tmp_path, "--suspension", "eic", "--set", f"k6={float(k6) * 1e3!r}", "--set", "c5=4500")
    b.save_screenshot(str(tmp_path / "page_eic.png"))

    # a bad value: the CLI's message, the last valid design kept
    before = _snapshot(b)
    _type(b, "c6", "-2")
    msg = _wait(lambda: b.find_element("id", "message").text, what="the error message")
    want = cli("analyze", "--out", str(tmp_path / "bad"), "--suspension", "eic", "--set", "c6=-2000",
               check=False).stderr.strip()
    assert msg.splitlines()[0] == want
    assert _snapshot(b) == before
    b.save_screenshot(str(tmp_path / "page_bad_value.png"))
    _type(b, "c6", "5.8")
    _wait(lambda: not b.find_element("id", "message").text, what="the message to clear")

    # the time-domain ride: progress, then its plot
    b.find_element("id", "ride-run").click()
    _wait(lambda: b.find_element("id", "ride-graph").is_displayed() and
          b.find_elements("css selector", "#ride-graph .scatterlayer .trace"), timeout=120, what="the ride's plot")
    assert b.find_element("id", "ride-status").text.startswith("done in")
    assert b.find_element("id", "ride-progress").get_attribute("value") == "100"
    assert len(b.find_elements("css selector", "#ride-graph .scatterlayer .trace")) == 5
    assert b.find_element("id", "btn-csv").is_enabled()
    b.save_screenshot(str(tmp_path / "page_ride.png"))
    for name in ("page_baseline.png", "page_eic.png", "page_bad_value.png", "page_ride.png"):
        assert (tmp_path / name).read_bytes()[:4] == b"\x89PNG"
    if os.environ.get("TRUCKCAB_KEEP_SCREENSHOTS"):
        dest = Path(os.environ["TRUCKCAB_KEEP_SCREENSHOTS"])
        dest.mkdir(parents=True, exist_ok=True)
        for f in tmp_path.glob("page_*.png"):
            shutil.copy(f, dest / f.name)


@pytest.mark.slow
def test_preset_sets_the_table3_design(server, browser, tmp_path):
    b = browser
    b.get(server)
    _settled(b)
    before = _snapshot(b)
    dd = b.find_element("id", "preset")
    dd.click()
    opt = _wait(lambda: [o for o in b.find_elements("css selector", "[role=option], .Select-option")
                         if "ecd rho=1e+04" in o.text], what="the preset list")
    opt[0].click()
    _settled(b, before)
    _quiet(b)
    assert b.find_element("id", "input-k55").get_attribute("value") == "1420"
    _assert_matches(b, tmp_path, "--suspension", "ecd", "--set", "k5=58e3", "--set", "k6=80.4e3", "--set",
                    "c5=7.14e3", "--set", "c6=7.1e3", "--set", "k55=1420e3", "--set", "k66=852e3")
