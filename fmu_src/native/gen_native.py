"""Generate the native core's model code (truckcab_gen.c/.h) from fmu_src/truckcab_model.py.

Build time only (sympy); the generated C is committed, so building the native FMU needs no sympy.

    python fmu_src/native/gen_native.py            # rewrites fmu_src/native/truckcab_gen.{c,h}
    python fmu_src/native/gen_native.py --out DIR  # writes them into DIR (the up-to-date test)

How: the model's own builders (tm.build_model, build_bodies, build_elements, mass_matrix, the
output rows, tm.axle_delays, tm.TruckModel.nonlinear_force) are run over sympy symbols, with
``tm.np`` swapped for a numpy whose arrays hold objects.  The one numeric step they take,
``np.linalg.inv(M)``, returns a matrix of placeholder symbols ``mi[k]`` (only where the inverse
of M is structurally non-zero); the C computes that inverse and passes it in.  Every other
entry of A, Bz, Bv, Bf, G, Cy, Dz, Dv, Df, Hy, the mount rows and M is the builders' own
expression, printed by sympy's C printer after common-subexpression elimination.  No equation
is typed here.

The tables (parameters, every FMU variable with its value reference) come from TruckCab.fmu's
own facade (truckcab_fmu.TruckCab, instantiated in-process), so the value references are the
ones the Python FMU uses.
"""
from __future__ import annotations

import argparse
import re
import sys
import types
from pathlib import Path

import numpy as np
import sympy as sp
from sympy.codegen.rewriting import create_expand_pow_optimization, optimize
from sympy.printing.c import C99CodePrinter

HERE = Path(__file__).resolve().parent
SRC = HERE.parent
COMMAND = "python fmu_src/native/gen_native.py"
NX_MAX = 20
SOURCES = ("truckcab_model.py", "truckcab_fmu.py", "truckcab_stepping.py", "fmi_plumbing.py")
PY_NAME = "truckcab_gen.py"          # the Python twin, written to fmu_src/
PY_DOC = """
The native core's model code (fmu_src/native/truckcab_gen.c) in Python, for the Python engine.

The same statements as the C, in the same order: the same common subexpressions, the same
expression strings (C's + - * / and parentheses read the same in Python; fabs is abs), evaluated
with Python floats, so they round as the C does (compiled with -ffp-contract=off: no fused
multiply-add).  truckcab_stepping.stepping_model steps these matrices, so both engines step the
same doubles (issue 27: ill-conditioned sets amplify a few ulps of A).  tm.build_model stays the
source of the equations: the generator runs it over sympy symbols.  Flat row-major lists in the
layout of the C's TcMats (FIELDS).
"""


def _load():
    """truckcab_model and the facade, imported flat as TruckCab.fmu imports them."""
    sys.path.insert(0, str(SRC))
    try:
        import truckcab_fmu
        import truckcab_model
        import truckcab_stepping
    finally:
        sys.path.remove(str(SRC))
    return truckcab_model, truckcab_fmu, truckcab_stepping


def _components(M) -> list:
    """Connected components of M's non-zero pattern: the blocks its inverse is full on."""
    n = M.shape[0]
    root = list(range(n))

    def find(a):
        while root[a] != a:
            a = root[a]
        return a
    for i in range(n):
        for j in range(n):
            if sp.expand(M[i, j]) != 0:
                root[find(i)] = find(j)
    return [find(i) for i in range(n)]


def _object_numpy():
    """numpy with object-dtype zeros/eye and a placeholder inverse (module doc)."""
    shim = types.ModuleType("numpy_objects")
    shim.__dict__.update({k: getattr(np, k) for k in dir(np) if not k.startswith("__")})
    shim.zeros = lambda shape, dtype=None: np.zeros(shape, dtype=object)
    shim.eye = lambda *a, **k: np.eye(*a, **k).astype(object)

    def inv(M):
        n = M.shape[0]
        comp = _components(M)
        out = np.zeros((n, n), dtype=object)
        for i in range(n):
            for j in range(n):
                if comp[i] == comp[j]:
                    out[i, j] = sp.Symbol(f"mi[{i * n + j}]")
        return out
    shim.linalg = types.SimpleNamespace(inv=inv)
    return shim


def symbolic_model(tm, psym, suspension, fore_aft):
    """tm.build_model over the parameter symbols (check=False: the C checks the values)."""
    saved = tm.np
    tm.np = _object_numpy()
    try:
        return tm.build_model({**psym, "cab_fore_aft": fore_aft}, suspension, check=False)
    finally:
        tm.np = saved


class _Printer(C99CodePrinter):
    """C99 with p[i]/mi[k] kept as written and no pow() for small integer powers."""

    def _print_Symbol(self, expr):
        return expr.name


_EXPAND_POW = create_expand_pow_optimization(4)


def _c(expr) -> str:
    expr = optimize(sp.sympify(expr), [_EXPAND_POW])
    return _Printer().doprint(expr)


def _statements(targets, exprs, tmp="t") -> list:
    """(name, C expression, is_temporary) for the non-zero exprs, common subexpressions first."""
    pairs = [(t, sp.sympify(e)) for t, e in zip(targets, exprs) if sp.sympify(e) != 0]
    if not pairs:
        return []
    subs, reduced = sp.cse([e for _, e in pairs], symbols=sp.numbered_symbols(tmp), optimizations="basic")
    return [(str(s), _c(e), True) for s, e in subs] + [(t, _c(e), False) for (t, _), e in zip(pairs, reduced)]


def _assignments(statements) -> list:
    """C statements 'target = expr;' (temporaries as const double)."""
    return [f"    const double {t} = {e};" if tmp else f"    {t} = {e};" for t, e, tmp in statements]


_C_TO_PY = {"fabs": "abs", "sqrt": "math.sqrt", "pow": "math.pow"}


def _py(cexpr: str) -> str:
    """A C expression of the printer as Python: the same operators, parentheses and literals
    (C's + - * / and unary minus bind as Python's; a C double literal is a Python float literal),
    libm's functions as math's.  Anything else the C might print is refused here."""
    for word in re.findall(r"[A-Za-z_]\w*(?=\()", cexpr):
        assert word in _C_TO_PY, f"no Python twin for the C function {word}() in {cexpr}"
    assert not re.search(r"M_[A-Z]|\d[fFlL]\b|[?:%]", cexpr), cexpr
    return re.sub(r"\b(fabs|sqrt|pow)\(", lambda mt: _C_TO_PY[mt.group(1)] + "(", cexpr)


def _py_assignments(statements, indent="    ") -> list:
    """The same statements as Python (o->X[k] as X[k])."""
    return [f"{indent}{t.replace('o->', '')} = {_py(e)}" for t, e, _ in statements]


def _cstr(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _num(v) -> str:
    return "0.0" if v is None else repr(float(v))


def source_digest() -> str:
    """sha256 over the Python files the generated code follows (the fast up-to-date check)."""
    import hashlib
    h = hashlib.sha256()
    for name in SOURCES:
        h.update((SRC / name).read_bytes())
    return h.hexdigest()


def generate():
    tm, facade, stepping = _load()
    psym = {p.name: sp.Symbol(f"p[{i}]") for i, p in enumerate(tm.PARAMS)}
    sus_types, fore_afts = tm.SUSPENSION_TYPES, tm.STRUCTURES["cab_fore_aft"]
    n_out = len(tm.OUTPUTS)
    slave = facade.TruckCab(instance_name="gen_native")
    variables = list(slave.vars.items())
    vr_of = {v.name: vr for vr, v in variables}
    deps = facade._output_dependencies()

    h = []
    c = []
    head = (f"/* GENERATED by `{COMMAND}` from fmu_src/truckcab_model.py and truckcab_fmu.py: do not edit.\n"
            f" * sources sha256 {source_digest()} */")
    h += [head, "#ifndef TRUCKCAB_GEN_H", "#define TRUCKCAB_GEN_H", "", "#include <stddef.h>", ""]
    h += [f"#define TC_N_Q {tm.N_Q}", f"#define TC_N_ROAD {tm.N_ROAD}", f"#define TC_N_ACT {tm.N_ACT}",
          f"#define TC_N_IN {2 * tm.N_ROAD + tm.N_ACT}", f"#define TC_NX_MAX {NX_MAX}",
          f"#define TC_N_OUT {n_out}", f"#define TC_N_PARAMS {len(tm.PARAMS)}", f"#define TC_N_VARS {len(variables)}",
          f"#define TC_N_SUSPENSIONS {len(sus_types)}", f"#define TC_N_FORE_AFT {len(fore_afts)}",
          f"#define TC_MAX_SUBSTEP_DEFAULT {stepping.MAX_SUBSTEP_DEFAULT!r}",
          f"#define TC_EQUILIBRIUM_TOL {stepping.EQUILIBRIUM_TOL!r}",
          f"#define TC_EQUILIBRIUM_ROUNDING {stepping.EQUILIBRIUM_ROUNDING!r}",
          f"#define TC_DD_EXPM_NORM {tm.DD_EXPM_NORM!r}  /* ||Aa h||_1 above which the exponential is double-double */",
          f"#define TC_DD_TAYLOR_DEGREE {tm.DD_TAYLOR_DEGREE}",
          f"#define TC_MAX_EXPM_NORM {tm.MAX_EXPM_NORM!r}  /* ||Aa h||_1 above which a step is refused */",
          "#define TC_CACHE_KEY_SCALE 1e12  /* the step caches' key: round(h * 1e12) */", ""]
    for name in ("suspension", "cab_fore_aft", "road_front_only", "max_substep", *facade.TWINS):
        h.append(f"#define TC_VR_{name.upper()} {vr_of[name]}u")
    h.append(f"#define TC_VR_FIRST_INPUT {vr_of['road_z_1']}u  /* road_z_1..4, road_v_1..4, cab_force_front/rear */")
    h.append(f"#define TC_VR_FIRST_OUTPUT {vr_of[tm.OUTPUT_NAMES[0]]}u  /* tm.OUTPUTS order */")
    h.append(f"#define TC_VR_FIRST_PARAM {vr_of[tm.PARAMS[0].name]}u  /* tm.PARAMS order */")
    h.append("")
    assert [vr_of[n] for n in tm.OUTPUT_NAMES] == list(range(vr_of[tm.OUTPUT_NAMES[0]],
                                                             vr_of[tm.OUTPUT_NAMES[0]] + n_out))
    assert [vr_of[p.name] for p in tm.PARAMS] == list(range(vr_of[tm.PARAMS[0].name],
                                                            vr_of[tm.PARAMS[0].name] + len(tm.PARAMS)))
    for i, s in enumerate(sus_types):
        h.append(f"#define TC_SUS_{s.upper()} {i}")
    for i, s in enumerate(fore_afts):
        h.append(f"#define TC_FA_{s.upper()} {i}")
    h += ["", "extern const char *const tc_suspension_names[TC_N_SUSPENSIONS];",
          "extern const char *const tc_fore_aft_names[TC_N_FORE_AFT];", "",
          "/* One model parameter (tm.PARAMS), its FMU variable and its range (tm.Param.range_text). */",
          "typedef struct {", "    const char *name, *unit, *description, *range_text;", "    unsigned vr;",
          "    double start, lower, upper;", "    int has_lower, lower_open, has_upper;", "} TcParamInfo;",
          "extern const TcParamInfo tc_params[TC_N_PARAMS];", "",
          "/* Every variable of TruckCab.fmu as its facade registers it (value reference order). */",
          "typedef struct {",
          "    const char *name, *type, *causality, *variability, *unit, *description;",
          "    const char *start;        /* as text, NULL: none */",
          "    const char *depends_on;   /* outputs: the inputs with direct feedthrough, space-separated */",
          "    unsigned vr;", "    int has_min, has_max;", "    double min, max;", "} TcVarInfo;",
          "extern const TcVarInfo tc_vars[TC_N_VARS];", "",
          "/* The continuous model for one parameter set (tm.TruckModel's matrices), row-major.",
          " * Rows of A/Bz/Bv/Bf/G have stride TC_NX_MAX columns where they are over the state. */",
          "typedef struct {", "    int n;                                   /* states: 18 or 20 */",
          "    double A[TC_NX_MAX * TC_NX_MAX];", "    double Bz[TC_NX_MAX * TC_N_ROAD], Bv[TC_NX_MAX * TC_N_ROAD];",
          "    double Bf[TC_NX_MAX * TC_N_ACT], G[TC_NX_MAX * TC_N_ACT];",
          "    double Cy[TC_N_OUT * TC_NX_MAX];",
          "    double Dz[TC_N_OUT * TC_N_ROAD], Dv[TC_N_OUT * TC_N_ROAD], Df[TC_N_OUT * TC_N_ACT], Hy[TC_N_OUT * 2];",
          "    double mount_rows[2 * TC_N_Q];          /* cab-mount deflection rows d_j (front, rear) */",
          "} TcMats;", "",
          "/* M (9 x 9) of tm.mass_matrix for the cab's fore-aft structure fore_aft (TC_FA_*). */",
          "void tc_gen_mass(int fore_aft, const double *p, double *M);",
          "/* Every matrix of TcMats for suspension (TC_SUS_*) and fore_aft, given Minv = inv(M) (9 x 9).",
          " * Zeroes *out first. */",
          "void tc_gen_matrices(int suspension, int fore_aft, const double *p, const double *mi, TcMats *out);",
          "/* tm.axle_delays: road delay of each axle behind the front one, s. */",
          "void tc_gen_delays(const double *p, double d[4]);",
          "/* tm.TruckModel.nonlinear_force for deflections y (front, rear) and rates yd: F[2], N. */",
          "void tc_gen_mount_force(const double *p, const double y[2], const double yd[2], double F[2]);",
          "/* tm.TruckModel.nonlinear: 1 when any nonlinear mount coefficient is non-zero. */",
          "int tc_gen_nonlinear(const double *p);", "", "#endif", ""]

    c += [head, '#include "truckcab_gen.h"', "", "#include <math.h>", "#include <string.h>", ""]
    c.append("const char *const tc_suspension_names[TC_N_SUSPENSIONS] = {"
             + ", ".join(_cstr(s) for s in sus_types) + "};")
    c.append("const char *const tc_fore_aft_names[TC_N_FORE_AFT] = {" + ", ".join(_cstr(s) for s in fore_afts) + "};")
    c += ["", "const TcParamInfo tc_params[TC_N_PARAMS] = {"]
    for p in tm.PARAMS:
        c.append(f"    {{{_cstr(p.name)}, {_cstr(p.unit)}, {_cstr(p.description)}, {_cstr(p.range_text())}, "
                 f"{vr_of[p.name]}u, {_num(p.default)}, {_num(p.lower)}, {_num(p.upper)}, "
                 f"{int(p.lower is not None)}, {int(p.lower_open)}, {int(p.upper is not None)}}},")
    c += ["};", "", "const TcVarInfo tc_vars[TC_N_VARS] = {"]
    for vr, v in variables:
        meta = slave.meta[v.name]
        kind = type(v).__name__
        start = None
        if v.name in tm.PARAM_BY_NAME:
            start = repr(float(tm.PARAM_BY_NAME[v.name].default))
        elif v.causality.name == "input":
            start = "0.0"
        elif kind == "String":
            start = {"suspension": "conventional", "cab_fore_aft": tm.STRUCTURE_DEFAULTS["cab_fore_aft"]}[v.name]
        elif kind == "Boolean":
            start = "false"
        elif kind == "Integer":
            start = "0"
        elif v.name == "max_substep":
            start = repr(stepping.MAX_SUBSTEP_DEFAULT)
        dep = " ".join(deps[v.name]) if v.name in deps else None
        c.append(f"    {{{_cstr(v.name)}, {_cstr(kind)}, {_cstr(v.causality.name)}, {_cstr(v.variability.name)}, "
                 f"{_cstr(meta.unit) if meta.unit else 'NULL'}, {_cstr(v.description or '')}, "
                 f"{_cstr(start) if start is not None else 'NULL'}, {_cstr(dep) if dep is not None else 'NULL'}, "
                 f"{vr}u, {int(meta.min is not None)}, {int(meta.max is not None)}, {_num(meta.min)}, "
                 f"{_num(meta.max)}}},")
    c += ["};", ""]

    # the Python twin (module doc): the same statements, evaluated with Python floats
    fields = [("A", NX_MAX * NX_MAX), ("Bz", NX_MAX * tm.N_ROAD), ("Bv", NX_MAX * tm.N_ROAD),
              ("Bf", NX_MAX * tm.N_ACT), ("G", NX_MAX * tm.N_ACT), ("Cy", n_out * NX_MAX), ("Dz", n_out * tm.N_ROAD),
              ("Dv", n_out * tm.N_ROAD), ("Df", n_out * tm.N_ACT), ("Hy", n_out * 2), ("mount_rows", 2 * tm.N_Q)]
    py = ["# " + ln.lstrip("/* ").rstrip(" */") for ln in head.splitlines()]
    py += ["# ruff: noqa: E501", '"""' + PY_DOC.strip() + '\n"""',
           "import math  # noqa: F401 -- for libm functions the C may call", "",
           f"N_Q = {tm.N_Q}", f"NX_MAX = {NX_MAX}", f"N_OUT = {n_out}",
           f"SUSPENSIONS = {tuple(sus_types)!r}", f"FORE_AFT = {tuple(fore_afts)!r}",
           "# TcMats' fields: (name, length); rows of A, Bz, Bv, Bf, G over NX_MAX, of Cy over NX_MAX columns",
           f"FIELDS = {tuple(fields)!r}", "", ""]

    # M per structure
    c += ["void tc_gen_mass(int fore_aft, const double *p, double *M) {",
          "    memset(M, 0, sizeof(double) * TC_N_Q * TC_N_Q);"]
    py += ["def mass(fore_aft, p):", '    """tc_gen_mass: M (9 x 9, a flat row-major list) for FORE_AFT[fore_aft]."""',
           f"    M = [0.0] * {tm.N_Q * tm.N_Q}"]
    for k, fa in enumerate(fore_afts):
        m = symbolic_model(tm, psym, sus_types[0], fa)
        c.append(f"    {'if' if k == 0 else 'else if'} (fore_aft == {k}) {{  /* {fa} */")
        stm = _statements([f"M[{i}]" for i in range(tm.N_Q * tm.N_Q)], m.M.ravel())
        c += ["    " + ln for ln in _assignments(stm)]
        c.append("    }")
        py.append(f"    {'if' if k == 0 else 'elif'} fore_aft == {k}:  # {fa}")
        py += _py_assignments(stm, "        ")
    c += ["}", ""]
    py += ["    return M", "", ""]

    # the matrices per suspension and structure
    names = []
    for s_i, sus in enumerate(sus_types):
        for f_i, fa in enumerate(fore_afts):
            m = symbolic_model(tm, psym, sus, fa)
            n = m.A.shape[0]
            targets, exprs = [], []

            def add(field, mat, stride, targets=targets, exprs=exprs):
                for i in range(mat.shape[0]):
                    for j in range(mat.shape[1]):
                        targets.append(f"o->{field}[{i * stride + j}]")
                        exprs.append(mat[i, j])
            add("A", m.A, NX_MAX)
            for fld in ("Bz", "Bv"):
                add(fld, getattr(m, fld), tm.N_ROAD)
            for fld in ("Bf", "G"):
                add(fld, getattr(m, fld), tm.N_ACT)
            add("Cy", m.Cy, NX_MAX)
            for fld in ("Dz", "Dv"):
                add(fld, getattr(m, fld), tm.N_ROAD)
            add("Df", m.Df, tm.N_ACT)
            add("Hy", m.Hy, 2)
            add("mount_rows", m.mount_rows, tm.N_Q)
            fn = f"mats_{sus}_{fa}"
            names.append((s_i, f_i, fn))
            c += [f"static void {fn}(const double *p, const double *mi, TcMats *o) {{", f"    o->n = {n};"]
            stm = _statements(targets, exprs)
            c += _assignments(stm)
            c += ["}", ""]
            py += [f"def _{fn}(p, mi):"]
            py += [f"    {f} = [0.0] * {size}" for f, size in fields]
            py += _py_assignments(stm)
            py += [f"    return {n}, {{" + ", ".join(f"{f!r}: {f}" for f, _ in fields) + "}", "", ""]
    c += ["void tc_gen_matrices(int suspension, int fore_aft, const double *p, const double *mi, TcMats *out) {",
          "    memset(out, 0, sizeof *out);"]
    for s_i, f_i, fn in names:
        c.append(f"    if (suspension == {s_i} && fore_aft == {f_i}) {fn}(p, mi, out);")
    c += ["}", ""]
    py += ["_MATRICES = {" + ", ".join(f"({s_i}, {f_i}): _{fn}" for s_i, f_i, fn in names) + "}", "", "",
           "def matrices(suspension, fore_aft, p, mi):",
           '    """tc_gen_matrices for SUSPENSIONS[suspension], FORE_AFT[fore_aft], the parameters p (tm.PARAMS',
           "    order) and mi = inv(M) (flat, 81): (n, {field: flat list}), the layout of TcMats (FIELDS).\"\"\"",
           "    return _MATRICES[suspension, fore_aft](p, mi)", "", ""]

    # delays
    saved = tm.np
    tm.np = _object_numpy()
    try:
        delays = tm.axle_delays(psym)
    finally:
        tm.np = saved
    c += ["void tc_gen_delays(const double *p, double d[4]) {", "    d[0] = d[1] = d[2] = d[3] = 0.0;"]
    stm = _statements([f"d[{i}]" for i in range(4)], delays)
    c += _assignments(stm)
    c += ["}", ""]
    py += ["def delays(p):", '    """tc_gen_delays: the road delay of each axle behind the front one, s (4 floats)."""',
           "    d = [0.0] * 4", *_py_assignments(stm), "    return d", "", ""]

    # nonlinear mount force: the model's own law, over deflections y and rates yd of the mounts
    ysym = [sp.Symbol("y[0]"), sp.Symbol("y[1]")]
    dsym = [sp.Symbol("yd[0]"), sp.Symbol("yd[1]")]
    rows = np.zeros((2, tm.N_Q), dtype=object)
    rows[0, 0] = rows[1, 1] = 1
    fake = types.SimpleNamespace(params=psym, mount_rows=rows)
    x = np.zeros(2 * tm.N_Q, dtype=object)
    x[0], x[1], x[tm.N_Q], x[tm.N_Q + 1] = ysym[0], ysym[1], dsym[0], dsym[1]
    saved = tm.np
    tm.np = _object_numpy()
    try:
        force = tm.TruckModel.nonlinear_force(fake, x)
    finally:
        tm.np = saved
    c += ["void tc_gen_mount_force(const double *p, const double y[2], const double yd[2], double F[2]) {"]
    stm = _statements(["F[0]", "F[1]"], force)
    c += _assignments(stm)
    c += ["}", ""]
    py += ["def mount_force(p, y, yd):",
           '    """tc_gen_mount_force: the nonlinear mount forces (front, rear), N, for deflections y and rates yd."""',
           "    F = [0.0, 0.0]", *_py_assignments(stm), "    return F", ""]
    coeffs = sorted({s.name for e in force for s in sp.sympify(e).free_symbols if s.name.startswith("p[")},
                    key=lambda s: int(s[2:-1]))
    c += ["int tc_gen_nonlinear(const double *p) {",
          "    return " + " || ".join(f"{s} != 0.0" for s in coeffs) + ";", "}", ""]
    return "\n".join(h), "\n".join(c), "\n".join(py)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(HERE), help="directory to write truckcab_gen.c/.h into")
    a = ap.parse_args(argv)
    header, source, python = generate()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "truckcab_gen.h").write_text(header)
    (out / "truckcab_gen.c").write_text(source)
    # the Python twin beside the Python engine (fmu_src/), or into DIR with --out
    (out / PY_NAME if a.out != str(HERE) else SRC / PY_NAME).write_text(python)


if __name__ == "__main__":
    main()
