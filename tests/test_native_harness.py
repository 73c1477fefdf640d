"""The harness's studies with --fmu dist/native/TruckCab.fmu (and the FMI 3.0 one) give what they give with
TruckCab.fmu (issue 27, "the harness takes it everywhere"): `truckcab nonlinear`, `truckcab sweep`,
`truckcab ride --controller` and the active SSP (`python -m harness.active.ssp --fmu ...` written, and its
system run by the project's own master).  Numbers to 1e-9 of each value; the printed tables character for
character.  All slow: each runs the Python FMU for reference."""
import json
import zipfile

import numpy as np
import pytest

from harness.cli import main

pytestmark = pytest.mark.slow
REL = 1e-9


@pytest.fixture(scope="module")
def fmus(fmu_path):
    """{label: path}: the Python FMU and the two native ones beside it (built with it)."""
    return {"python": fmu_path, "native2": fmu_path.parent / "native" / "TruckCab.fmu",
            "native3": fmu_path.parent / "native" / "fmi3" / "TruckCab.fmu"}


def _cli(capsys, *argv):
    assert main(list(argv)) == 0
    return capsys.readouterr().out


def _close(a, b, path="", rel=REL):
    """Every number of a within rel of b's (strings, keys and list lengths equal); the first difference."""
    if isinstance(a, dict):
        assert set(a) == set(b), path
        for k in a:
            _close(a[k], b[k], f"{path}.{k}", rel)
    elif isinstance(a, list):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            _close(x, y, f"{path}[{i}]", rel)
    elif isinstance(a, float) and isinstance(b, float):
        assert abs(a - b) <= rel * max(abs(a), abs(b)) + 1e-300, (path, a, b)
    else:
        assert a == b, (path, a, b)


def _drop(doc, keys):
    """doc without the keys that name the FMU file or the run folder (they differ by design)."""
    if isinstance(doc, dict):
        return {k: _drop(v, keys) for k, v in doc.items() if k not in keys}
    if isinstance(doc, list):
        return [_drop(v, keys) for v in doc]
    return doc


# the keys that name the FMU file or the run folder, or time the run: they differ by design
TIMING_AND_PATHS = {"fmu", "out", "folder", "path", "files", "elapsed_s", "wall_s", "seconds"}
NONLINEAR_ARGV = ("nonlinear", "--duration", "12", "-q")


def test_nonlinear_numbers(capsys, fmus):
    """The JSON's numbers of every case to 1e-9, the purely nonlinear springs (k5 = k6 = 0) included (they
    were 2.4e-5 apart while the two FMUs' static equilibria were two Levenberg-Marquardt solves)."""
    ref = json.loads(_cli(capsys, *NONLINEAR_ARGV, "--json", "--fmu", str(fmus["python"])))
    for k in ("native2", "native3"):
        got = json.loads(_cli(capsys, *NONLINEAR_ARGV, "--json", "--fmu", str(fmus[k])))
        for r, g in zip(ref["cases"], got["cases"]):
            _close(g, r, f"{k} {r['law']} {r['alpha']}")


def test_nonlinear_tables_print_the_same(capsys, fmus):
    """The printed Tables 4-5 (3 decimals) character for character."""
    text = {k: _cli(capsys, *NONLINEAR_ARGV, "--fmu", str(p)) for k, p in fmus.items()}
    assert text["native2"] == text["python"]
    assert text["native3"] == text["python"]


def test_sweep_time_cases(capsys, fmus, tmp_path):
    study = tmp_path / "s.toml"
    study.write_text('name = "n"\nmethod = "time"\nsuspension = ["conventional", "eic"]\nroads = ["paper"]\n'
                     'speeds_kmh = [80]\nseeds = [0]\nduration = [12.0]\nstep = 0.001\n'
                     'metrics = ["az_w85_rms", "defl_front_rms", "defl_rear_rms"]\n'
                     '[parameters]\nk5 = [8e4, 1.6e5]\n')
    docs = {k: json.loads(_cli(capsys, "sweep", str(study), "--json", "-q", "--fmu", str(p),
                               "--out", str(tmp_path / k))) for k, p in fmus.items()}
    ref = _drop(docs["python"], TIMING_AND_PATHS)
    for k in ("native2", "native3"):
        _close(_drop(docs[k], TIMING_AND_PATHS), ref, k)


def test_ride_with_a_controller(capsys, fmus, tmp_path):
    docs = {k: json.loads(_cli(capsys, "ride", "--controller", "skyhook", "--duration", "8", "--json",
                               "--out", str(tmp_path / k), "--fmu", str(p))) for k, p in fmus.items()}
    for k in ("native2", "native3"):
        _close(docs[k]["metrics"], docs["python"]["metrics"], k)


def test_active_ssp_with_the_native_fmu(fmus, tmp_path):
    """The SSP written with --fmu dist/native/TruckCab.fmu carries the native TruckCab (no execution tool)
    and its system, run by the project's master, equals the Python FMU's."""
    import subprocess
    import sys
    from helpers import HOST_OUTS, active_host_case, fmpy_master
    dest = tmp_path / "a.ssp"
    run = subprocess.run([sys.executable, "-m", "harness.active.ssp", "--fmu", str(fmus["native2"]),
                          "--dest", str(dest)], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    with zipfile.ZipFile(dest) as z:
        inner = next(n for n in z.namelist() if n.endswith("TruckCab.fmu"))
        with z.open(inner) as f, zipfile.ZipFile(f) as fmu:
            assert 'needsExecutionTool="false"' in fmu.read("modelDescription.xml").decode()
    out = {}
    for k in ("python", "native2"):
        (tmp_path / k).mkdir()
        path, c, truck = active_host_case(fmus[k], tmp_path / k, "lqr", {})
        out[k] = fmpy_master(fmus[k], c, truck, "lqr", {}, "transfer")
    for o in HOST_OUTS:
        want, got = out["python"]["truck"][o], out["native2"]["truck"][o]
        assert np.max(np.abs(got - want)) <= REL * np.abs(want).max(), o
