"""Class 7 of issue 11: an FMU state is validated as strictly as parameters.

fmi2SetFMUstate with a state that parses but is inconsistent (from fmi2DeSerializeFMUstate of
edited bytes) returns fmi2Error, logs one line naming what is wrong, and leaves the instance
exactly as it was: the run continues bit for bit as if the call had not been made."""
import json
import math

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException


def _drive(r, k0, n, dt=0.003):
    out = []
    for k in range(k0, k0 + n):
        tk = k * dt
        r.set(road_z_1=0.02 * math.sin(5 * tk), road_v_1=0.1 * math.cos(5 * tk))
        r.fmu.doStep(tk, dt)
        out.append(r.get("seat_az", "cab_defl_rear", "tire_force_4"))
    return np.array(out)


def _edit_x(m):
    m["x"]["__ndarray__"][3] = float("nan")


def _short_x(m):
    m["x"]["__ndarray__"] = m["x"]["__ndarray__"][:-1]
    m["x"]["shape"] = [len(m["x"]["__ndarray__"])]


def _long_u(m):
    m["u"]["__ndarray__"].append(0.0)
    m["u"]["shape"] = [5]


BAD_STATES = {
    "NaN state vector": (_edit_x, "x has non-finite values"),
    "short state vector": (_short_x, "must have"),
    "five road inputs": (_long_u, "u has shape"),
    "negative k5": (lambda m: m["params"].update(k5=-1.0), "k5 = -1.0 N/m is out of range"),
    "NaN mass": (lambda m: m["params"].update(m_c=float("nan")), "m_c"),
    "unknown suspension": (lambda m: m.update(suspension="airbag"), "suspension = 'airbag' is not allowed"),
    "EIC without damper": (lambda m: (m.update(suspension="eic"), m["params"].update(c5=0.0)), "needs a damper"),
    "missing key": (lambda m: m.pop("history"), "missing history"),
    "missing parameter": (lambda m: m["params"].pop("k6"), "every model parameter"),
    "time NaN": (lambda m: m.update(t=float("nan")), "t = nan"),
    "negative s_out": (lambda m: m.update(s_out=-1.0), "s_out"),
    "substep too large": (lambda m: m.update(max_substep=1.0), "max_substep"),
    "history lengths differ": (lambda m: m["history"]["z"].append(0.0), "history t, z, v"),
}


@pytest.mark.parametrize("case", list(BAD_STATES))
def test_bad_state_is_an_error_and_changes_nothing(raw_fmu, case):
    edit, words = BAD_STATES[case]
    ref, r = raw_fmu("ref"), raw_fmu("bad")
    for c in (ref, r):
        c.setup()
        _drive(c, 0, 200)
    blob = r.fmu.serializeFMUstate(r.fmu.getFMUstate())
    doc = json.loads(bytes(blob).decode())
    edit(doc["model"])
    state = r.fmu.deSerializeFMUstate(json.dumps(doc).encode())
    n0 = len(r.messages)
    with pytest.raises(FMICallException) as exc:
        r.fmu.setFMUstate(state)
    assert exc.value.status == 3                                  # fmi2Error, not fmi2Fatal
    log = " ".join(m for _, _, m in r.messages[n0:])
    assert words in log, log
    # the instance is unchanged: it continues exactly like the untouched one
    assert np.array_equal(_drive(r, 200, 100), _drive(ref, 200, 100))


def test_garbage_bytes_and_bad_mode_are_errors(raw_fmu):
    r = raw_fmu()
    r.setup()
    before = _drive(r, 0, 10)[-1]
    blob = r.fmu.serializeFMUstate(r.fmu.getFMUstate())
    doc = json.loads(bytes(blob).decode())
    for data in (b"not json", json.dumps({**doc, "mode": "flying"}).encode(),
                 json.dumps({**doc, "start_time": None}).encode()):
        state = r.fmu.deSerializeFMUstate(data)
        with pytest.raises(FMICallException) as exc:
            r.fmu.setFMUstate(state)
        assert exc.value.status == 3
    assert np.all(np.isfinite(before))
    assert np.all(np.isfinite(_drive(r, 10, 10)))                 # still usable


def test_a_valid_edited_state_is_accepted(raw_fmu):
    """The validation is not a blanket refusal: a consistent edit (a softer k5) is applied."""
    r = raw_fmu()
    r.setup()
    _drive(r, 0, 50)
    doc = json.loads(bytes(r.fmu.serializeFMUstate(r.fmu.getFMUstate())).decode())
    doc["model"]["params"]["k5"] = 0.5e5
    r.fmu.setFMUstate(r.fmu.deSerializeFMUstate(json.dumps(doc).encode()))
    assert r.fmu.getReal([r.vr["k5"]])[0] == 0.5e5
