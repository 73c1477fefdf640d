import os
import shutil
import subprocess
from pathlib import Path

import pytest

C_HOSTS = Path(__file__).resolve().parent / "c_host"


@pytest.fixture(scope="session")
def build_c_host(tmp_path_factory):
    """build_c_host(source, *cflags, libs=("-ldl",)) -> the executable compiled from
    tests/c_host/<source> in a temporary folder; skips the test where there is no C compiler."""
    def build(source: str, *cflags: str, libs=("-ldl",)) -> Path:
        cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
        if not cc:
            pytest.skip("no C compiler (cc) to build the plain C host")
        exe = tmp_path_factory.mktemp(Path(source).stem) / Path(source).stem
        subprocess.run([cc, "-O1", "-g", "-Wall", "-Wextra", *cflags, "-o", str(exe), str(C_HOSTS / source), *libs],
                       check=True, capture_output=True)
        return exe
    return build


@pytest.fixture(scope="session")
def fmu_path(tmp_path_factory):
    """The FMU, built once per test session from the working tree."""
    import build_fmu
    return build_fmu.build(tmp_path_factory.mktemp("fmu") / "TruckCab.fmu", quiet=True)


@pytest.fixture(scope="session")
def session(fmu_path):
    from harness.simulate import FMUSession
    s = FMUSession(fmu_path, rebuild="never")
    yield s
    s.close()


class RawFMU:
    """fmpy's FMU2Slave with the log captured, for tests of FMI behaviour."""

    def __init__(self, fmu_path, name="raw"):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave
        from harness.simulate import fmi2_callbacks
        self.md = read_model_description(str(fmu_path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.dir = extract(str(fmu_path))
        self.messages = []
        self._cb = fmi2_callbacks(self.messages)
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir, modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName=name)
        self.fmu.instantiate(callbacks=self._cb)

    def setup(self, params=None, strings=None, booleans=None, inputs=None):
        f = self.fmu
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        for k, val in (strings or {}).items():
            f.setString([self.vr[k]], [val])
        for k, val in (booleans or {}).items():
            f.setBoolean([self.vr[k]], [val])
        if params:
            f.setReal([self.vr[k] for k in params], list(params.values()))
        if inputs:
            f.setReal([self.vr[k] for k in inputs], list(inputs.values()))
        f.exitInitializationMode()

    def set(self, **values):
        self.fmu.setReal([self.vr[k] for k in values], list(values.values()))

    def get(self, *names):
        return self.fmu.getReal([self.vr[n] for n in names])

    def close(self):
        import shutil
        try:
            self.fmu.terminate()        # refused (fmi2Error) in the states the standard does not allow it in
        except Exception:
            pass
        self.fmu.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)


@pytest.fixture
def raw_fmu(fmu_path):
    made = []

    def make(name="raw"):
        r = RawFMU(fmu_path, name)
        made.append(r)
        return r
    yield make
    for r in made:
        try:
            r.close()
        except Exception:
            pass
