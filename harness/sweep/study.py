"""Design studies: what a sweep varies, as a TOML file or the same Python object.

A study is the Cartesian product of its axes (method, suspension, roads, speeds,
seeds, durations), of its parameter grids and lists, and of its sampled points
(Latin hypercube or uniform random within bounds, scipy.stats.qmc, seeded):

    name = "damping"
    method = "frequency"                  # or "time" (the FMU), or a list of both
    suspension = ["conventional", "eic", "ecd"]
    roads = ["paper"]                     # road specs as `truckcab ride --road`
    speeds_kmh = [80]
    seeds = [0, 1, 2]                     # or { range = [0, 20] }; time cases only
    duration = [60.0]                     # s, time cases only
    step = 0.002                          # s, communication step of time cases
    settle = 5.0                          # s left out of the metrics (default 5 on random roads, 0 on events)
    metrics = ["az_w85_rms", "defl_front_rms", "defl_rear_rms"]
    reading = "stated"                    # or "paper" (docs/paper-reading.md); `--reading` overrides it

    [parameters]                          # model parameters (SI) or design variables
    zeta = { grid = [0.1, 0.8, 8] }       # lo, hi, count (scale = "log" for geometric)
    ks_ratio = [2, 5, 10, 20]             # a list
    k6 = 69.6e3                           # a single value

    [sample]                              # jointly sampled points, crossed with the rest
    method = "lhs"                        # lhs | random
    n = 16
    seed = 1
    bounds = { m_c = [800.0, 1100.0], k5 = { lo = 5e4, hi = 2e5, scale = "log" } }

Design variables (Table 2, as ``harness.tradeoff``): ``zeta``, the cab damping
ratio at the baseline natural frequency, and ``ks_ratio`` = k55/k5 of an EIC or
ECD mount; they set k5, k6, c5, c6, k55, k66 (``ks_ratio`` is dropped on the
conventional mount, so those cases collapse into one).

Frequency-domain cases do not depend on seed, duration, step or settle (they
are recorded empty), so crossing them with seeds gives one case.  A case is
identified by a hash of its inputs (``Case.case_id``), the same on every
machine and every run.  The study is checked as a whole when it is made
(``StudyError``, one line naming the key and what is allowed), every
parameter value and sample bound against its physical range (the range of
truckcab_model.PARAMS that ride, analyze and the FMU check), the roads of time
cases with ride's road checks, and the number of cases (at most MAX_CASES);
a combination that no mount can have (k5 = 0 without a nonlinear spring, an
EIC mount without a damper) fails that case only.
"""
from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import sys
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from fmu_src import truckcab_model as tm
from harness.errors import BadFile
from harness.frequency import METRIC_KEYS

METHODS = ("frequency", "time")
ALL_METRICS = METRIC_KEYS + ("az_vdv",)          # az_vdv: time cases only
DESIGN_VARIABLES = {"zeta": "cab damping ratio at the baseline natural frequency (Table 2)",
                    "ks_ratio": "series-to-main spring ratio k55/k5 = k66/k6 of an EIC or ECD mount"}
SAMPLERS = ("lhs", "random")
SCALES = ("linear", "log")
STUDY_KEYS = ("name", "method", "suspension", "roads", "speeds_kmh", "seeds", "duration", "step", "settle",
              "metrics", "parameters", "sample", "reading")
READINGS = ("stated", "paper", "mount-plane")       # harness.readings.READINGS (checked by tests/test_newcomer.py)
SAMPLE_KEYS = ("method", "n", "seed", "bounds")
KMH = 1 / 3.6
# physically meaningful ranges of the design variables (lower excluded), as harness.tradeoff
DESIGN_RANGES = {"zeta": (0.0, 10.0), "ks_ratio": (0.0, 1000.0)}
MAX_STUDY_BYTES = 1 << 20     # a study file is a page of TOML
MAX_CASES = 100_000          # a study is refused up front beyond this many cases (or grid points)


class StudyError(BadFile):
    """The study definition is invalid; the message names the key and what is allowed.
    (A BadFile: `truckcab sweep` reports it as the user's mistake, one line, exit 2.)"""


# ---------------------------------------------------------------------------
# one case
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Case:
    """One evaluation: inputs only.  ``params`` holds model parameters and design
    variables, sorted by name; seed/duration/step/settle are None for frequency cases."""

    method: str
    suspension: str
    road: str
    speed_kmh: float
    seed: Optional[int]
    duration: Optional[float]
    step: Optional[float]
    settle: Optional[float]
    params: Tuple[Tuple[str, float], ...] = ()
    reading: str = "stated"          # harness/readings.py: what the paper road and the parameters mean

    def inputs(self) -> Dict[str, Any]:
        """Flat, JSON-able inputs (the parameters under their own names)."""
        d = {k: getattr(self, k) for k in ("method", "suspension", "road", "speed_kmh", "seed", "duration",
                                            "step", "settle")}
        d["params"] = dict(self.params)
        if self.reading != "stated":     # only when set: the case ids of earlier studies stay the same
            d["reading"] = self.reading
        return d

    @property
    def case_id(self) -> str:
        """16 hex digits of the SHA-256 of the canonical JSON of the inputs."""
        text = json.dumps(self.inputs(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    @classmethod
    def from_inputs(cls, d: Mapping[str, Any]) -> "Case":
        return cls(d["method"], d["suspension"], d["road"], d["speed_kmh"], d["seed"], d["duration"], d["step"],
                   d["settle"], tuple(sorted((k, float(v)) for k, v in d["params"].items())),
                   d.get("reading", "stated"))

    def model_params(self) -> Dict[str, float]:
        """The FMU/model parameters of this case (SI, with ``speed``): design
        variables turned into mount springs and dampers."""
        p = dict(self.params)
        zeta, ratio = p.pop("zeta", None), p.pop("ks_ratio", None)
        if zeta is not None:
            from harness.tradeoff import variant_params
            if self.suspension != "conventional" and ratio is None:
                raise StudyError(f"zeta on an {self.suspension.upper()} mount needs ks_ratio")
            if not (zeta > 0 and math.isfinite(zeta)):
                raise StudyError(f"zeta = {zeta!r}: the damping ratio must be > 0")
            if ratio is not None and not (ratio > 0 and math.isfinite(ratio)):
                raise StudyError(f"ks_ratio = {ratio!r}: the stiffness ratio must be > 0")
            p = variant_params(self.suspension, zeta, ratio, p)
        p = {k: float(v) for k, v in p.items()}
        p["speed"] = self.speed_kmh * KMH
        return p


# ---------------------------------------------------------------------------
# the study
# ---------------------------------------------------------------------------


def _err(key: str, msg: str) -> StudyError:
    return StudyError(f"study key '{key}': {msg}")


def _is_num(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _as_list(key: str, value, kind: str, allowed: Optional[Sequence] = None) -> List:
    """A scalar or a non-empty list of scalars of one kind ('str', 'num', 'int')."""
    items = list(value) if isinstance(value, (list, tuple)) else [value]
    if not items:
        raise _err(key, "the list is empty")
    for x in items:
        ok = {"str": isinstance(x, str), "num": _is_num(x),
              "int": isinstance(x, int) and not isinstance(x, bool)}[kind]
        if not ok:
            what = {"str": "a string", "num": "a finite number", "int": "an integer"}[kind]
            raise _err(key, f"{x!r} is not {what}" + (f"; allowed: {', '.join(allowed)}" if allowed else ""))
        if allowed is not None and x not in allowed:
            raise _err(key, f"{x!r} is not allowed; use {' | '.join(allowed)}")
    if len(set(items)) != len(items):
        raise _err(key, f"{items!r} repeats a value")
    return [float(x) if kind == "num" else x for x in items]


def check_value(key: str, name: str, value: float) -> None:
    """The one range check of a study value: a model parameter against its range in
    truckcab_model.PARAMS (the same check as ride, analyze and the FMU), a design
    variable against DESIGN_RANGES."""
    if name in DESIGN_RANGES:
        lo, hi = DESIGN_RANGES[name]
        if not (math.isfinite(value) and lo < value <= hi):
            raise _err(key, f"{name} = {value!r} is out of range: must be > {lo:g} and <= {hi:g}")
        return
    try:
        tm.check_ranges({name: value})
    except tm.ParameterError as exc:
        raise _err(key, str(exc)) from None


def _param_name(key: str, name: str) -> None:
    if name == "speed":
        raise _err(key, "give the speed with speeds_kmh, not as a parameter")
    if name not in tm.PARAM_BY_NAME and name not in DESIGN_VARIABLES:
        params = ", ".join(n for n in tm.PARAM_BY_NAME if n != "speed")
        raise _err(key, f"unknown parameter {name!r}; use a model parameter ({params}) "
                        f"or a design variable ({', '.join(DESIGN_VARIABLES)})")


def _grid(key: str, spec: Mapping[str, Any]) -> List[float]:
    bad = set(spec) - {"grid", "values", "scale"}
    if bad or ("grid" in spec) == ("values" in spec):
        raise _err(key, "a table needs exactly one of grid = [lo, hi, count] or values = [...], and optionally "
                        "scale = \"linear\" | \"log\"")
    scale = spec.get("scale", "linear")
    if scale not in SCALES:
        raise _err(f"{key}.scale", f"{scale!r} is not allowed; use {' | '.join(SCALES)}")
    if "values" in spec:
        return _as_list(f"{key}.values", spec["values"], "num")
    g = spec["grid"]
    if not (isinstance(g, (list, tuple)) and len(g) == 3 and _is_num(g[0]) and _is_num(g[1])
            and isinstance(g[2], int) and not isinstance(g[2], bool) and g[2] >= 1 and g[0] <= g[1]):
        raise _err(f"{key}.grid", f"{g!r}: use [lo, hi, count] with lo <= hi and an integer count >= 1")
    lo, hi, n = g
    if n > MAX_CASES:
        raise _err(f"{key}.grid", f"count = {n}: at most {MAX_CASES} points")
    if scale == "log":
        if lo <= 0:
            raise _err(f"{key}.grid", f"{g!r}: a log grid needs lo > 0")
        return [float(x) for x in np.geomspace(lo, hi, n)]
    return [float(x) for x in np.linspace(lo, hi, n)]


def _bounds(key: str, spec) -> Tuple[float, float, str]:
    if isinstance(spec, Mapping):
        bad = set(spec) - {"lo", "hi", "scale"}
        if bad or "lo" not in spec or "hi" not in spec:
            raise _err(key, "use [lo, hi] or { lo = .., hi = .., scale = \"linear\" | \"log\" }")
        lo, hi, scale = spec["lo"], spec["hi"], spec.get("scale", "linear")
    elif isinstance(spec, (list, tuple)) and len(spec) == 2:
        (lo, hi), scale = spec, "linear"
    else:
        raise _err(key, f"{spec!r}: use [lo, hi] or {{ lo = .., hi = .., scale = \"log\" }}")
    if not (_is_num(lo) and _is_num(hi) and lo < hi):
        raise _err(key, f"lo = {lo!r}, hi = {hi!r}: need finite numbers with lo < hi")
    if scale not in SCALES:
        raise _err(f"{key}.scale", f"{scale!r} is not allowed; use {' | '.join(SCALES)}")
    if scale == "log" and lo <= 0:
        raise _err(key, "a log scale needs lo > 0")
    return float(lo), float(hi), scale


def _seeds(value) -> List[int]:
    if isinstance(value, Mapping):
        r = value.get("range")
        if set(value) != {"range"} or not (isinstance(r, (list, tuple)) and len(r) == 2 and
                                           all(isinstance(x, int) and not isinstance(x, bool) for x in r)
                                           and 0 <= r[0] < r[1]):
            raise _err("seeds", f"{value!r}: use an integer, a list of integers or {{ range = [first, stop] }} "
                                "with 0 <= first < stop")
        if r[1] - r[0] > MAX_CASES:
            raise _err("seeds", f"{value!r} is {r[1] - r[0]} seeds: at most {MAX_CASES} cases in a study")
        return list(range(r[0], r[1]))
    seeds = _as_list("seeds", value, "int")
    if min(seeds) < 0:
        raise _err("seeds", f"{min(seeds)} is negative: seeds must be >= 0")
    return seeds


@dataclass
class Study:
    """A design study (see the module docstring); checked on construction.

    Every axis takes a value or a list of values; ``parameters`` maps a name to
    a value, a list, or {"grid": [lo, hi, count], "scale": "linear"|"log"};
    ``sample`` is {"method": "lhs"|"random", "n": int, "seed": int,
    "bounds": {name: [lo, hi] or {"lo", "hi", "scale"}}}.
    """

    name: str = "study"
    method: Any = "time"
    suspension: Any = "conventional"
    roads: Any = "paper"
    speeds_kmh: Any = 80.0
    seeds: Any = 0
    duration: Any = 60.0
    step: float = 0.001
    settle: Optional[float] = None
    metrics: Any = METRIC_KEYS
    parameters: Mapping[str, Any] = field(default_factory=dict)
    sample: Optional[Mapping[str, Any]] = None
    reading: str = "stated"              # stated | paper | mount-plane, as `--reading` (which overrides it)

    def __post_init__(self):
        if not (isinstance(self.name, str) and self.name.strip()):
            raise _err("name", f"{self.name!r}: give a non-empty string")
        if self.reading not in READINGS:
            raise _err("reading", f"{self.reading!r} is not allowed; use {' | '.join(READINGS)}")
        if self.folder_name() in (".", "..") or "\0" in self.name or len(self.name) > 200:
            raise _err("name", f"{self.name!r} cannot name the study's results folder: use letters, digits, "
                               "'-', '_' or '.' (not '.' or '..'), at most 200 characters")
        self.method = _as_list("method", self.method, "str", METHODS)
        self.suspension = _as_list("suspension", self.suspension, "str", tm.SUSPENSION_TYPES)
        self.roads = _as_list("roads", self.roads, "str")
        self.speeds_kmh = _as_list("speeds_kmh", self.speeds_kmh, "num")
        low, top = 3.6 * tm.PARAM_BY_NAME["speed"].lower, 3.6 * tm.PARAM_BY_NAME["speed"].upper
        if not all(low <= v <= top for v in self.speeds_kmh):
            raise _err("speeds_kmh", f"{self.speeds_kmh!r}: speeds must be >= {low:g} and <= {top:g} km/h")
        self.seeds = _seeds(self.seeds)
        self.duration = _as_list("duration", self.duration, "num")
        if not _is_num(self.step) or self.step <= 0:
            raise _err("step", f"{self.step!r}: the communication step must be a number > 0 s")
        self.step = float(self.step)
        if min(self.duration) <= self.step:
            raise _err("duration", f"{min(self.duration)!r} s: every duration must be longer than step = {self.step} s")
        if self.settle is not None:
            if not _is_num(self.settle) or self.settle < 0:
                raise _err("settle", f"{self.settle!r}: must be a number >= 0 s")
            if "time" in self.method and self.settle >= min(self.duration):
                raise _err("settle", f"{self.settle} s: must be shorter than every duration "
                                     f"(shortest {min(self.duration)} s)")
            self.settle = float(self.settle)
        self.metrics = _as_list("metrics", self.metrics, "str", ALL_METRICS)
        self._check_roads()
        self.parameters = self._check_parameters()
        self.sample = self._check_sample()
        names = set(self.parameters) | set((self.sample or {}).get("bounds", {}))
        if "zeta" in names:
            taken = sorted(names & {"c5", "c6", "k55", "k66"})
            if taken:
                raise _err("parameters", f"{', '.join(taken)} are set by zeta (and ks_ratio): vary one or the other")
            if "ks_ratio" not in names and set(self.suspension) - {"conventional"}:
                raise _err("parameters", "zeta on eic/ecd mounts needs ks_ratio (k55/k5) as well")
        elif "ks_ratio" in names:
            raise _err("parameters", "ks_ratio applies together with zeta (Table 2's design); add zeta, "
                                     "or vary k55/k66 directly")
        self._check_count()
        self.cases()                        # the product itself: settle against each duration

    def folder_name(self) -> str:
        """The results folder's name under truckcab_out/sweep/ (one path component)."""
        return self.name.strip().replace("/", "_").replace("\\", "_")

    def _check_count(self) -> None:
        """Refuse a study of more than MAX_CASES cases before any case is built."""
        n_time = len(self.seeds) * len(self.duration) if "time" in self.method else 0
        n_runs = n_time + ("frequency" in self.method)
        n = len(self.suspension) * len(self.roads) * len(self.speeds_kmh) * n_runs * \
            math.prod(len(v) for v in self.parameters.values()) * (self.sample["n"] if self.sample else 1)
        if n > MAX_CASES:
            raise StudyError(f"the study has {n} cases (the product of its axes): at most {MAX_CASES}; "
                             "use fewer seeds, grid points or sample points")

    def _check_roads(self) -> None:
        from harness.road import RandomRoad, RoadError, UnreadableFile, road_from_spec
        positions = tm.axle_positions(tm.DEFAULTS)
        for spec in self.roads:
            kind, _, rest = spec.partition(":")
            if kind.strip().lower() == "csv" and rest:          # a FIFO would block, a huge file fill memory
                from harness.road import spec_input_bytes
                from harness.simulate import check_inputs_memory
                try:
                    check_inputs_memory(spec_input_bytes(spec), f"road {spec!r}")
                except ValueError as exc:
                    raise _err("roads", str(exc)) from None
            try:
                road = road_from_spec(spec, 80 * KMH)
            except (RoadError, UnreadableFile, OSError) as exc:
                raise _err("roads", f"{spec!r}: {exc}") from None
            if "frequency" in self.method and not isinstance(road, RandomRoad):
                raise _err("roads", f"{spec!r} is not a random road: method = \"frequency\" needs paper or "
                                    "iso8608:A..H (use method = \"time\" for events)")
            if "time" not in self.method:
                continue
            # the road checks of `truckcab ride` (the case itself repeats them with its own geometry)
            for speed, duration in itertools.product(self.speeds_kmh, self.duration):
                try:
                    here = road_from_spec(spec, speed * KMH) if isinstance(road, RandomRoad) else road
                    here.check_run(speed * KMH, duration, self.step, positions)
                except RoadError as exc:
                    msg = str(exc).replace("--duration", "duration").replace("--step", "step")
                    raise _err("roads", f"{spec!r} at {speed:g} km/h, duration = {duration:g} s, "
                                        f"step = {self.step:g} s: {msg}") from None

    def _check_parameters(self) -> Dict[str, List[float]]:
        if not isinstance(self.parameters, Mapping):
            raise _err("parameters", "must be a table of name = value | [values] | { grid = [lo, hi, count] }")
        out = {}
        for name, spec in self.parameters.items():
            key = f"parameters.{name}"
            _param_name(key, name)
            if isinstance(spec, Mapping):
                if isinstance(spec.get("grid"), (list, tuple)) and len(spec["grid"]) == 3:
                    for x in spec["grid"][:2]:          # the ends, before any point is computed
                        if _is_num(x):
                            check_value(f"{key}.grid", name, float(x))
                out[name] = _grid(key, spec)
            else:
                out[name] = _as_list(key, spec, "num")
            for x in out[name]:
                check_value(key, name, x)
        return out

    def _check_sample(self) -> Optional[Dict[str, Any]]:
        s = self.sample
        if s is None:
            return None
        if not isinstance(s, Mapping):
            raise _err("sample", "must be a table with method, n, seed and bounds")
        bad = sorted(set(s) - set(SAMPLE_KEYS))
        if bad:
            raise _err(f"sample.{bad[0]}", f"unknown key; allowed: {', '.join(SAMPLE_KEYS)}")
        method = s.get("method", "lhs")
        if method not in SAMPLERS:
            raise _err("sample.method", f"{method!r} is not allowed; use {' | '.join(SAMPLERS)}")
        n = s.get("n")
        if not (isinstance(n, int) and not isinstance(n, bool) and 1 <= n <= MAX_CASES):
            raise _err("sample.n", f"{n!r}: the number of points must be an integer >= 1 and <= {MAX_CASES}")
        seed = s.get("seed", 0)
        if not (isinstance(seed, int) and not isinstance(seed, bool) and seed >= 0):
            raise _err("sample.seed", f"{seed!r}: must be an integer >= 0")
        bounds = s.get("bounds")
        if not (isinstance(bounds, Mapping) and bounds):
            raise _err("sample.bounds", "give at least one name = [lo, hi]")
        out = {}
        for name, spec in bounds.items():
            key = f"sample.bounds.{name}"
            _param_name(key, name)
            if name in self.parameters:
                raise _err(key, f"{name} is also under parameters: give it in one place")
            lo, hi, scale = _bounds(key, spec)
            check_value(key, name, lo)
            check_value(key, name, hi)
            out[name] = {"lo": lo, "hi": hi, "scale": scale}
        return {"method": method, "n": n, "seed": seed, "bounds": out}

    # -- building the cases --------------------------------------------------
    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "Study":
        if not isinstance(d, Mapping):
            raise StudyError("a study is a table of keys")
        bad = sorted(set(d) - set(STUDY_KEYS))
        if bad:
            raise _err(bad[0], f"unknown key; allowed: {', '.join(STUDY_KEYS)}")
        return cls(**d)

    def to_dict(self) -> Dict[str, Any]:
        """The normalized study (lists everywhere), JSON-able; Study.from_dict(s.to_dict()) == s."""
        d = asdict(self)
        d["parameters"] = {k: list(v) for k, v in d["parameters"].items()}
        return d

    def sample_points(self) -> List[Dict[str, float]]:
        """The sampled parameter points (n dicts), reproducible from the seed."""
        if not self.sample:
            return [{}]
        from scipy.stats import qmc
        names = list(self.sample["bounds"])
        n, seed = self.sample["n"], self.sample["seed"]
        if self.sample["method"] == "lhs":
            u = qmc.LatinHypercube(d=len(names), seed=np.random.default_rng(seed)).random(n)
        else:
            u = np.random.default_rng(seed).random((n, len(names)))
        pts = []
        for row in u:
            p = {}
            for name, x in zip(names, row):
                b = self.sample["bounds"][name]
                lo, hi, scale = b["lo"], b["hi"], b["scale"]
                p[name] = float(lo * (hi / lo) ** x if scale == "log" else lo + (hi - lo) * x)
            pts.append(p)
        return pts

    def cases(self) -> List[Case]:
        """Every case, in a fixed order, without duplicates.  Built once (the check, the
        sweep and its results table share it) and again only if a field has changed."""
        key = repr([getattr(self, f.name) for f in dataclasses.fields(self)])
        memo = self.__dict__.get("_cases_memo")
        if memo is None or memo[0] != key:
            memo = (key, self._build_cases())
            self.__dict__["_cases_memo"] = memo
        return list(memo[1])

    def _build_cases(self) -> List[Case]:
        from harness.road import RandomRoad, road_from_spec
        grids = [[(k, v) for v in vals] for k, vals in self.parameters.items()]
        points = [dict(combo) for combo in itertools.product(*grids)]
        samples = self.sample_points()
        random_road = {r: isinstance(road_from_spec(r, 80 * KMH), RandomRoad) for r in self.roads}
        seen, out = set(), []
        for method, sus, road, speed in itertools.product(self.method, self.suspension, self.roads, self.speeds_kmh):
            settle = self.settle if self.settle is not None else (5.0 if random_road[road] else 0.0)
            runs = [(None, None)] if method == "frequency" else list(itertools.product(self.seeds, self.duration))
            for point, sample, (seed, duration) in itertools.product(points, samples, runs):
                p = {**point, **sample}
                if sus == "conventional":
                    p.pop("ks_ratio", None)
                timed = method == "time"
                if timed and settle >= duration:
                    raise _err("settle", f"{settle} s (the default on random roads) is not shorter than "
                                         f"duration = {duration} s: set settle")
                c = Case(method, sus, road, float(speed), seed if timed else None, duration if timed else None,
                         self.step if timed else None, settle if timed else None,
                         tuple(sorted((k, float(v)) for k, v in p.items())), self.reading)
                if c.case_id not in seen:
                    seen.add(c.case_id)
                    out.append(c)
        return out

    def parameter_names(self) -> List[str]:
        """Names varied or set in the study (parameters, then sampled), in order."""
        return list(self.parameters) + [n for n in (self.sample or {}).get("bounds", {}) if n not in self.parameters]


def load_study(path) -> Study:
    """Read and check a study TOML file."""
    if sys.version_info >= (3, 11):
        import tomllib
    else:                                   # pragma: no cover - Python < 3.11
        import tomli as tomllib
    from harness.road import UnreadableFile, regular_file
    path = Path(path)
    if not path.exists() and not path.is_symlink():
        raise StudyError(f"{path}: no such study file")
    try:
        size = regular_file(path, "study file")      # a FIFO would block; sizes before content
    except UnreadableFile as exc:
        raise StudyError(str(exc)) from None
    if size > MAX_STUDY_BYTES:
        raise StudyError(f"study file {path} is {size} bytes: a study is at most {MAX_STUDY_BYTES} bytes of TOML")
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise StudyError(f"{path}: no such study file") from None
    except tomllib.TOMLDecodeError as exc:
        raise StudyError(f"study file {path}: not valid TOML: {exc}") from None
    except UnicodeDecodeError as exc:
        raise StudyError(f"study file {path}: not UTF-8 text (byte {exc.start})") from None
    except OSError as exc:
        raise StudyError(f"study file {path}: cannot read it: {exc.strerror or exc}") from None
    if not data:                            # an empty file (or comments only) is a mistake, not a default study
        raise StudyError(f"study file {path} has no keys: a study says at least what to vary "
                         "(truckcab sweep --help shows the keys)")
    try:
        return Study.from_dict(data)
    except StudyError as exc:
        raise StudyError(f"study file {path}: {exc}") from None
