"""Issue 30: `truckcab params` / `--set help` list every parameter --set can set, with unit,
default, range and meaning, from the table the range checks use; checked here against the
FMU's own modelDescription.xml (what another tool sees) and against the range checks."""
import json
import math
import xml.etree.ElementTree as ET
import zipfile

import pytest

from fmu_src import truckcab_model as tm
from harness import param_table
from harness.cli import main

FMU_ONLY = {"suspension", "road_front_only", "max_substep"}      # FMU settings the harness sets from its options
FMU_ONLY |= {"suspension_id", "cab_fore_aft_id"}                  # the Strings' Integer twins, for other hosts


def _variables(fmu_path):
    with zipfile.ZipFile(fmu_path) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    return {v.get("name"): v for v in root.iter("ScalarVariable") if v.get("causality") == "parameter"}


@pytest.mark.slow                 # the fmu_path fixture builds the FMU
def test_the_list_is_the_fmus_model_description(fmu_path):
    md = _variables(fmu_path)
    rows = param_table.rows("stated")
    assert {r["name"] for r in rows} == set(md) - FMU_ONLY
    for r in rows:
        v = md[r["name"]]
        assert v.get("description") == r["description"], r["name"]
        if r["name"] in tm.STRUCTURES:
            assert v.find("String").get("start") == r["default"]
            continue
        real = v.find("Real")
        assert real.get("unit") == r["unit"], r["name"]
        assert float(real.get("start")) == pytest.approx(r["default"], rel=1e-15), r["name"]
        assert float(real.get("min")) == r["lower"] and float(real.get("max")) == r["upper"], r["name"]


def test_the_ranges_listed_are_the_ranges_checked():
    for r in param_table.rows("stated"):
        if r["lower"] is None:
            continue
        name, lo, hi = r["name"], r["lower"], r["upper"]
        tm.check_ranges({name: hi})
        with pytest.raises(tm.ParameterError):
            tm.check_ranges({name: hi * (1 + 1e-9) + 1e-9})
        with pytest.raises(tm.ParameterError):
            tm.check_ranges({name: lo - 1e-9 * max(1.0, abs(lo))})
        if r["lower_open"]:
            with pytest.raises(tm.ParameterError):
                tm.check_ranges({name: lo})
        else:
            tm.check_ranges({name: lo})
        assert r["range"] == (f"{'>' if r['lower_open'] else '>='} {lo:g} and <= {hi:g}")


def test_defaults_follow_the_reading_and_the_mount_type(capsys):
    paper = {r["name"]: r for r in param_table.rows("paper")}
    assert paper["b5"]["default"] == 1.5 and paper["b5"]["reading_sets"]
    assert paper["seat_z"]["default"] == -1.1 and paper["cab_fore_aft"]["default"] == "tractor_cg"
    assert paper["k5"]["default"] == 116e3 and not paper["k5"]["reading_sets"]
    assert {r["name"] for r in param_table.rows("stated", "conventional")} == set(paper) - {"k55", "k66"}
    assert "kq5" not in {r["name"] for r in param_table.rows("stated", "ecd")}
    assert main(["params", "--reading", "paper", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert [r["name"] for r in doc["parameters"]] == list(paper)
    assert main(["ride", "--set", "help", "--reading", "paper"]) == 0        # nothing is run
    text = capsys.readouterr().out
    assert main(["params", "--reading", "paper", "--suspension", "conventional"]) == 0   # ride's default mount
    assert capsys.readouterr().out == text
    line = next(x for x in text.splitlines() if x.startswith("b5 "))
    assert line.split()[:3] == ["b5", "m", "1.5*"] and "Tractor CG to cab CG, ahead" in line
    assert len(text.splitlines()) == 2 + len(paper) - 2 and not any(math.isnan(r["default"]) for r in doc["parameters"]
                                                                 if not isinstance(r["default"], str))
