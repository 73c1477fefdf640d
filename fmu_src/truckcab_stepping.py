"""The stepping engine of TruckCab.fmu: one communication step and the outputs, pure numpy.

The facade (truckcab_fmu.py) maps FMI variables onto a ``Stepper`` and calls it; this module
knows nothing of FMI or pythonfmu (the native C FMU is to mirror it line by line).  The
equations are truckcab_model.py's: x' = A x + Bz u + Bv u' + Bf f (+ G F_nl),
y = Cy x + Dz u + Dv u' + Df f (+ Hy F_nl).

The packed vector
-----------------
All the engine's inputs and its state live in one float vector ``z`` so that a step and the
outputs are each one matrix product over a leading slice of it::

    z = [ u (4) | v (4) | f (2) | x (n) | F_nl (2) | unused ]      len(z) = N_Z = 10 + NX_MAX + 2
          0:4     4:8     8:10    10:na   na:na+2                  na = N_IN + n

u: road elevation under each axle (m), v: its rate (m/s), both set at the start of a step;
over the step the road is u + v s (s: time since the step began).  f: actuator forces (N),
held.  x: the state (n = 18, or 20 for the EIC/ECD mounts, see tm.state_count).  F_nl: the
nonlinear mount forces at x (front, rear), written only for nonlinear mounts.  ``u``, ``v``,
``f`` and ``x`` are numpy views into ``z``: writing them writes ``z``.

The exact step (linear mounts)
------------------------------
With the road linear in time over a step h the discretization is exact:
x+ = Phi x + Gamma [u; v; f], (Phi, Gamma) = tm.step_matrices(model, h) (one expm of the
augmented system, cached per h in ``disc``).  The outputs at the end of the step are
y+ = Dz (u + v h) + Dv v + Df f + Cy x+, also linear in w = z[:na]; so one matrix

    S = [ Gamma | Phi ]        (n rows: x+)
        [ C_h           ]      (n_out rows: y+),   C_h = [Dz, Dz h + Dv, Df, 0] + Cy [Gamma | Phi]

gives both: buf = S w (``LinearStep``).

RK4 (nonlinear mounts)
----------------------
Classical RK4 in n_sub = tm.rk4_substeps(model, h, max_substep) substeps of hs = h / n_sub,
on the augmented system X = [u, v, f, x] (na values), X' = Aa X + Ga F(P X), whose u' = v
makes every stage's road u + v s exact.  F is the mount law per mount j,

    F_j = kq_j y |y| + kc_j (y y y) + cn_j d |d|    (y, d: the mount's deflection and its rate,
                                                     (y5, y6, d5, d6) = P X)

(that order of floating-point operations, everywhere: the generated C's, tc_gen_mount_force).
Every stage is a linear map of Y = [X, F1, F2, F3, F4] (na + 8 values: the stage forces, 2
each), precomputed once per h (``RK4Step``): stage k's mount deflections are E_k Y[:na + 2 (k - 1)], and the substep's
end is X+ = Xn Y.  Per substep: F1 = F(E1 X) (after the first substep: the forces at the end
of the previous one; in a step's first substep the forces kept from the previous step,
``f_at_x``), F2 = F(E2 Y[:na+2]), F3 = F(E3 Y[:na+4]), F4 = F(E4 Y[:na+6]), X = Xn Y.
After the last substep x+ = X[10:], F(x+) goes to z[na:na+2] and y+ = C z[:na+2] with
C = [Dz, Dz h + Dv, Df, Cy, Hy].

The outputs between steps
-------------------------
At s_out seconds after the inputs were set (0 after a set, h after a step of h) the outputs
are y = [Dz, Dz s + Dv, Df, Cy (, Hy)] z[:na (+2)] (``OutputMap``, cached per s_out); for
nonlinear mounts F(x) is written to z[na:na+2] first.

The generic path
----------------
``step`` and ``generic_outputs`` are the plain formulation the fast paths replace (and the
only one for ``road_front_only``, where the rear axles see the front road delayed and a step
is split into pieces with straight-line inputs, road_input.pieces): per piece x+ = Phi x +
Gamma [u; v; f] or tm.rk4_step.  tests/test_fast_paths.py holds the two to 1e-12.

Equal to the native core (issue 27)
-----------------------------------
fmu_src/native/tc_model.c mirrors this engine; on ill-conditioned parameter sets a few ulps of
difference grow to 1e-9 of an output, so where it decides, this engine computes the same doubles:
the model's matrices are the generated C's statements (``stepping_model``, truckcab_gen.py, inv(M)
by ``invert_like_core``); a stiff step (``stiff_step``: ||Aa h||_1 > tm.DD_EXPM_NORM, the
double-double exponential in both) sums its products in the C's loop order (``sum_rows``,
``dot_rows``, ``matmul_rows``: a cumulative sum, left to right); road_front_only pieces take
their length on the caches' grid (``grid_length``), a non-stiff exponential as the C computes it
(``expm_like_core``), that sum order, and the delays of truckcab_gen.delays.  Elsewhere numpy's
BLAS and scipy's expm (faster; a few ulps apart, which well-conditioned sets do not amplify).

Caches: ``disc`` (Phi, Gamma per h, least recently used of 256 dropped), ``cache`` (the
LinearStep / RK4Step / OutputMap per h or s_out, cleared beyond 256 entries),
``step_data`` / ``out_data`` (the ones last used).  ``clear_caches`` drops the step and
output maps (a new max_substep, road_front_only or suspension), ``forget_model`` everything
(new parameters).
"""
from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass, replace
from typing import Callable, List, Optional, Tuple

import numpy as np

try:                                 # the harness and the tests: fmu_src.truckcab_stepping
    from . import truckcab_gen as gen
    from . import truckcab_model as tm
    from .road_input import FrontHistory, pieces
except ImportError:                  # TruckCab.fmu: flat in resources/, siblings by bare name
    import truckcab_gen as gen
    import truckcab_model as tm
    from road_input import FrontHistory, pieces

N_IN = 2 * tm.N_ROAD + tm.N_ACT           # 10: u (4), v (4), f (2) at the head of z
NX_MAX = 2 * tm.N_Q + 2                   # the largest state (EIC/ECD)
N_Z = N_IN + NX_MAX + 2                   # z: inputs, the largest state, F_nl (2)
MAX_SUBSTEP_DEFAULT = 1e-3                # s, the largest RK4 substep
CACHE_LIMIT = 256                         # entries of disc / cache
EQUILIBRIUM_TOL = 1e-3                    # m/s2 (rad/s2): residual acceleration worth a warning
EQUILIBRIUM_ROUNDING = 1e-12              # static mount forces below this of the load's scale are rounding

Law = Tuple[float, float, float, float, float, float]


def size_key(h: float):
    """The cache key of a step size h (s): sizes within 1e-12 s share one entry between 1 ns and
    1e9 s; outside that range h itself (round(h * 1e12) would overflow for a huge h and merge every
    tiny one into 0)."""
    return round(h * 1e12) if 1e-9 <= h <= 1e9 else h


# s: a model whose step of this length is stiff (stiff_step; the largest max_substep) takes its
# road_front_only pieces' exponentials as the native core computes them (expm_like_core, 2 ms against
# scipy's 0.05 ms, a new piece length nearly every variable step) and its pieces' and generic outputs'
# products in the C's order (sum_rows, +17 us each); the default parameters are not (||Aa||_1 = 1.5e4 /s),
# the equality tests' random sets nearly all are (6e4 .. 1e11 /s)
STIFF_MODEL_STEP = 1e-2


def grid_length(h: float) -> float:
    """A road_front_only piece's length h (s) on the caches' grid (size_key / 1e12 between 1 ns and
    1e9 s): its matrices are then those of the grid length, whichever length of that key came into
    the cache first (up to 5e-13 s off h; the engines' caches differ in size, and a stiff set moved
    by 5e-9 when one engine recomputed a key for another length).  tc_model.c's grid_length."""
    return size_key(h) / 1e12 if 1e-9 <= h <= 1e9 else h


def check_finite(t: float, x, y) -> None:
    """Raise StepError naming the first non-finite entry of the state x or the outputs y (lists or
    arrays, None: not checked) after the step from t (s); nothing when all are finite (a sum that
    overflowed to inf over finite values is not an error)."""
    if x is not None and not np.all(np.isfinite(x)):
        raise StepError(f"the state became non-finite in the step from t = {t} s; "
                        "reduce max_substep or check the parameters")
    bad = [] if y is None else [i for i, v in enumerate(y) if not math.isfinite(v)]
    if bad:
        name = tm.OUTPUTS[bad[0]][0]
        raise StepError(f"output {name} = {y[bad[0]]!r} is not finite after the step from t = {t} s "
                        f"({len(bad)} of {len(y)} outputs): the inputs or parameters are too large for the model")


class StepError(ValueError):
    """A step the engine cannot take: the state became non-finite."""


def mount_projection(m: tm.TruckModel, na: int) -> np.ndarray:
    """(4, na) map of [u, v, f, x] to the mount deflections and deflection rates (front, rear)."""
    P = np.zeros((4, na))
    P[0:2, N_IN:N_IN + tm.N_Q] = m.mount_rows
    P[2:4, N_IN + tm.N_Q:N_IN + 2 * tm.N_Q] = m.mount_rows
    return P


def output_matrix(m: tm.TruckModel, s_out: float) -> np.ndarray:
    """(n_out, 10 + n): y = Cy x + Dz (u + v s) + Dv v + Df f as one matrix over [u, v, f, x]
    (s: time since the inputs were set; nonlinear mount forces not included)."""
    return np.hstack((m.Dz, m.Dz * s_out + m.Dv, m.Df, m.Cy))


def mount_law(p) -> Law:
    """Nonlinear mount coefficients (kq5, kq6, kc5, kc6, cn5, cn6): the force beyond the linear
    one is kq y|y| + kc y^3 + cn y'|y'| (tm.TruckModel.nonlinear_force, with Python floats)."""
    return p["kq5"], p["kq6"], p["kc5"], p["kc6"], p["cn5"], p["cn6"]


# The per-step-size data.  Plain classes with __slots__ (Python 3.9 has no dataclass(slots=True)):
# the hot loop reads their fields by name.

@dataclass
class LinearStep:
    """The exact step over h for linear mounts: buf = S w, x+ = buf[:n], y+ = buf[n:]."""
    __slots__ = ("h", "n", "x_slot", "S", "w", "buf", "x_new", "ordered")
    h: float
    n: int                   # states
    x_slot: slice            # x in z: N_IN:na
    S: np.ndarray            # (n + n_out, na): [Gamma | Phi] over the outputs after the step C_h
    w: np.ndarray            # view z[:na]: [u, v, f, x]
    buf: np.ndarray          # (n + n_out,) the product
    x_new: np.ndarray        # view buf[:n]
    ordered: bool            # a stiff step: S and S w summed in the native core's order (sum_rows)


@dataclass
class RK4Step:
    """RK4 over h for nonlinear mounts, every stage a precomputed linear map of Y (module doc)."""
    __slots__ = ("h", "n", "x_slot", "n_sub", "na", "Y", "X_end", "E1", "stages", "Xn", "law", "C", "zv",
                 "x_new", "ordered")
    h: float
    n: int                   # states
    x_slot: slice            # x in z: N_IN:na
    n_sub: int               # substeps
    na: int                  # N_IN + n: length of X, and where F_nl sits in z
    Y: np.ndarray            # (na + 8,) work vector [X, F1, F2, F3, F4]
    X_end: np.ndarray        # (na,) the substep's end, Xn Y
    E1: np.ndarray           # (4, na) X -> (y5, y6, d5, d6): mount deflections and rates
    stages: List[Tuple[np.ndarray, np.ndarray]]   # stages 2-4: (E_k, view Y[:na + 2 (k - 1)])
    Xn: np.ndarray           # (na, na + 8) Y -> X after one substep
    law: Law                 # (kq5, kq6, kc5, kc6, cn5, cn6)
    C: np.ndarray            # (n_out, na + 2) outputs after the step over [u, v, f, x, F_nl]
    zv: np.ndarray           # view z[:na + 2]
    x_new: np.ndarray        # (n,) x after the step
    ordered: bool            # a stiff step: the maps and the substeps' products in the native core's order


@dataclass
class OutputMap:
    """The outputs s_out after the inputs were set: y = C w (F_nl(x) written into z first)."""
    __slots__ = ("s_out", "C", "w", "law", "P", "na")
    s_out: float
    C: np.ndarray            # (n_out, na) or (n_out, na + 2) with Hy
    w: np.ndarray            # view z[:na] or z[:na + 2]
    law: Optional[Law]       # None for linear mounts
    P: Optional[np.ndarray]  # (4, na) mount projection, nonlinear mounts only
    na: int


def _mount_root(kq: float, kc: float, s: float, f0: float) -> float:
    """The root t of kq t|t| + kc t^3 - s t - f0 (increasing for s <= 0), m: by bisection from
    [-1e-9, 1e-9] doubled until it brackets (to 1e3 m at most); exact for f0 = 0."""
    def g(t):
        return kq * t * abs(t) + kc * (t * t * t) - s * t - f0
    hi = 1e-9
    while g(hi) < 0.0 or g(-hi) > 0.0:
        hi *= 2.0
        if hi > 1e3:
            break
    lo, mid = -hi, 0.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        gm = g(mid)
        if gm == 0.0 or mid == lo or mid == hi:
            break
        if gm < 0.0:
            lo = mid
        else:
            hi = mid
    return mid


def invert_like_core(M: List[float], n: int) -> List[float]:
    """inv(M) for M (n x n, a flat row-major list) as fmu_src/native/tc_model.c's ``invert`` computes
    it, operation by operation with Python floats (same bits): LU with partial pivoting (the first
    largest |pivot|), then the forward and back substitutions on the identity's columns, row-wise.
    Written by hand: numpy's inv (LAPACK, blocked) rounds otherwise.  Raises ZeroDivisionError
    for a singular M."""
    a = list(M)
    piv = []
    for k in range(n):                              # lu_factor
        p, best = k, abs(a[k * n + k])
        for i in range(k + 1, n):
            if abs(a[i * n + k]) > best:
                best, p = abs(a[i * n + k]), i
        piv.append(p)
        if best == 0.0 or not math.isfinite(best):
            raise ZeroDivisionError("the mass matrix is singular")
        if p != k:
            a[k * n:k * n + n], a[p * n:p * n + n] = a[p * n:p * n + n], a[k * n:k * n + n]
        for i in range(k + 1, n):
            a[i * n + k] /= a[k * n + k]
            lv = a[i * n + k]
            if lv != 0.0:
                for j in range(k + 1, n):
                    a[i * n + j] -= lv * a[k * n + j]
    b = [1.0 if i == j else 0.0 for i in range(n) for j in range(n)]
    for k in range(n):                              # lu_solve: the row swaps
        if piv[k] != k:
            q = piv[k]
            b[k * n:k * n + n], b[q * n:q * n + n] = b[q * n:q * n + n], b[k * n:k * n + n]
    for i in range(n):                              # L (unit lower) forward
        for k in range(i):
            lv = a[i * n + k]
            if lv != 0.0:
                for j in range(n):
                    b[i * n + j] -= lv * b[k * n + j]
    for i in range(n - 1, -1, -1):                  # U backward
        for k in range(i + 1, n):
            uv = a[i * n + k]
            if uv != 0.0:
                for j in range(n):
                    b[i * n + j] -= uv * b[k * n + j]
        for j in range(n):
            b[i * n + j] /= a[i * n + i]
    return b


def _param_list(params) -> List[float]:
    """The parameters in tm.PARAMS order, the native core's p[]."""
    return [float(params[q.name]) for q in tm.PARAMS]


def stepping_delays(params) -> np.ndarray:
    """tm.axle_delays as the native core evaluates it (truckcab_gen.delays: 1/speed times the
    positions, summed in sympy's order), s (4,): both engines then cut a road_front_only step at
    the same times and read the same road."""
    return np.array(gen.delays(_param_list({**tm.DEFAULTS, **params})))


def sum_rows(P: np.ndarray) -> np.ndarray:
    """Each row of P summed left to right (a (rows,) array): the order of tc_model.c's loops
    (`a += P[i][j]` for j = 0, 1, ...; no fused multiply-add).  With P = Phi * x this is Phi @ x
    rounded as the native core rounds it; BLAS sums in its own blocked order, and an
    ill-conditioned road_front_only run amplifies the difference of a few ulps to 1e-9."""
    return np.cumsum(P, axis=1)[:, -1]


def matmul_rows(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """A @ B with each entry summed over k = 0, 1, ... as tc_model.c's matmul sums it (sum_rows)."""
    return np.cumsum(A[:, :, None] * B[None, :, :], axis=1)[:, -1, :]


def dot_rows(A: np.ndarray, w: np.ndarray) -> np.ndarray:
    """A @ w summed as sum_rows sums it."""
    return sum_rows(A * w)


def stiff_step(m: tm.TruckModel, h: float) -> bool:
    """||Aa h||_1 > tm.DD_EXPM_NORM: as ill-conditioned as a step gets (both engines take the
    double-double exponential there).  The Python engine then sums the step's products in the
    native core's order (sum_rows, matmul_rows: a few numpy calls more per step), so the engines
    stay equal to 1e-9; elsewhere numpy's BLAS (faster; the Pade exponentials differ by ulps anyway)."""
    return tm.step_norm(tm.augmented_matrix(m) * h) > tm.DD_EXPM_NORM


def _norm1(A: np.ndarray) -> float:
    """tc_model.c's norm1: the largest column sum of |A|, each summed down the rows."""
    return max(0.0, float(np.cumsum(np.abs(A), axis=0)[-1].max()))


def _spin(absA: np.ndarray, w: np.ndarray) -> np.ndarray:
    """tc_model.c's spin: |A|^T w, each entry summed over the rows in order."""
    return np.cumsum(absA * w[:, None], axis=0)[-1]


def _ell(temp: float, norm_a: float, coeff: float, div: float) -> int:
    """tc_model.c's ell: max(0, ceil(log2(temp / normA / coeff) / div)), 0 when not finite (libm's log2)."""
    q = temp / norm_a / coeff
    if not (0.0 < q < math.inf):
        return 0
    v = math.ceil(math.log2(q) / div)
    return min(v, 1000000) if v > 0 else 0


def _lu_factor(A: np.ndarray) -> Tuple[np.ndarray, List[int]]:
    """tc_model.c's lu_factor (partial pivoting, the first largest |pivot|), rank-1 updates rounded
    as its loops round them; raises ZeroDivisionError when singular."""
    a = A.copy()
    n = a.shape[0]
    piv = []
    for k in range(n):
        p = k + int(np.argmax(np.abs(a[k:, k])))
        best = abs(a[p, k])
        if best == 0.0 or not math.isfinite(best):
            raise ZeroDivisionError("singular matrix")
        piv.append(p)
        if p != k:
            a[[k, p]] = a[[p, k]]
        a[k + 1:, k] /= a[k, k]
        a[k + 1:, k + 1:] -= a[k + 1:, k, None] * a[k, k + 1:]
    return a, piv


def _lu_solve_transposed(LU: np.ndarray, piv: List[int], B: np.ndarray) -> np.ndarray:
    """tc_model.c's lu_solve_transposed: T^T X = B for T = P L U, each row's updates summed in its
    loop order (x - y is x + (-y) exactly, so a cumulative sum of the negated terms)."""
    b = B.copy()
    n = LU.shape[0]
    for i in range(n):                              # U^T (lower) forward
        if i:
            b[i] = np.cumsum(np.vstack((b[i], -(LU[:i, i, None] * b[:i]))), axis=0)[-1]
        b[i] /= LU[i, i]
    for i in range(n - 2, -1, -1):                  # L^T (unit upper) backward
        b[i] = np.cumsum(np.vstack((b[i], -(LU[i + 1:, i, None] * b[i + 1:]))), axis=0)[-1]
    for k in range(n - 1, -1, -1):                  # X = P z: the swaps in reverse
        if piv[k] != k:
            b[[k, piv[k]]] = b[[piv[k], k]]
    return b


_THETA = (1.495585217958292e-002, 2.539398330063230e-001, 9.504178996162932e-001, 2.097847961257068e+000,
          4.250000000000000e+000)
_COEFF = (1.1191048088221578e-11, 1.1167770708198077e-06, 4.9826124310493469e-01, 6.5662862500000000e+05,
          1.2573361865339437e+19)
_PADE = {3: (120.0, 60.0, 12.0), 5: (30240.0, 15120.0, 3360.0, 420.0, 30.0),
         7: (17297280.0, 8648640.0, 1995840.0, 277200.0, 25200.0, 1512.0, 56.0),
         9: (17643225600.0, 8821612800.0, 2075673600.0, 302702400.0, 30270240.0, 2162160.0, 110880.0, 3960.0, 90.0),
         13: (64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0, 129060195264000.0,
              10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0, 40840800.0, 960960.0, 16380.0, 182.0)}


def expm_like_core(A0: np.ndarray) -> np.ndarray:
    """exp(A0) as fmu_src/native/tc_model.c's tc_expm computes it, operation by operation (the same
    bits): scipy.linalg.expm's algorithm (Higham 2005 with Al-Mohy & Higham 2009: the Pade degree and
    scaling from exact 1-norms of powers), with every product summed in the C's loop order
    (matmul_rows) and the solve as the C's LU.  scipy computes the same approximant through BLAS
    and LAPACK, a few ulps apart, and ill-conditioned road_front_only runs amplified those to 2.5e-9.
    Written by hand for that reason; 1-3 ms at 30 x 30 (scipy: 0.2 ms), once per step size."""
    n = A0.shape[0]
    eye = np.arange(n)
    absA = np.abs(A0)
    w1 = _spin(absA, np.ones(n))
    norm_a = max(0.0, float(w1.max()))
    A, A2 = A0, matmul_rows(A0, A0)
    A4 = matmul_rows(A2, A2)
    A6 = matmul_rows(A2, A4)
    d4, d6 = math.pow(_norm1(A4), 0.25), math.pow(_norm1(A6), 1.0 / 6.0)
    eta0 = max(d4, d6)
    m, s = 13, 0

    def spins(w, k):
        for _ in range(2 * k):
            w = _spin(absA, w)
        return w
    if norm_a == 0.0:
        m = 3
    else:
        w1 = spins(w1, 3)                           # |A|^7
        if eta0 < _THETA[0] and _ell(max(0.0, float(w1.max())), norm_a, _COEFF[0], 6) == 0:
            m = 3
        else:
            w1 = spins(w1, 2)                       # |A|^11
            if eta0 < _THETA[1] and _ell(max(0.0, float(w1.max())), norm_a, _COEFF[1], 10) == 0:
                m = 5
    if m == 13:
        A8 = matmul_rows(A4, A4)
        d8 = math.pow(_norm1(A8), 0.125)
        eta2 = max(d6, d8)
        w1 = spins(w1, 2)                           # |A|^15
        if eta2 < _THETA[2] and _ell(max(0.0, float(w1.max())), norm_a, _COEFF[2], 14) == 0:
            m = 7
        else:
            w1 = spins(w1, 2)                       # |A|^19
            if eta2 < _THETA[3] and _ell(max(0.0, float(w1.max())), norm_a, _COEFF[3], 18) == 0:
                m = 9
    if m == 13:
        d10 = math.pow(_norm1(matmul_rows(A6, A4)), 0.1)
        eta4 = min(eta2, max(d8, d10))
        s = max(0, math.ceil(math.log2(eta4 / _THETA[4]))) if eta4 > 0.0 else 0
        if s != 0:
            absA = absA * math.pow(2.0, -s)
            w1 = w1 * math.pow(2.0, -19.0 * s)
            norm_a *= math.pow(2.0, -s)
        w1 = spins(w1, 4)                           # |A|^27
        s += _ell(max(0.0, float(w1.max())), norm_a, _COEFF[4], 26.0)
        if s != 0:
            A, A2 = A * math.pow(2.0, -s), A2 * math.pow(4.0, -s)
            A4, A6 = A4 * math.pow(16.0, -s), A6 * math.pow(64.0, -s)
    b = _PADE[m]
    if m == 3:
        U = matmul_rows(A, A2) + b[1] * A
        V = b[2] * A2
    elif m == 5:
        T = A4 + b[3] * A2
        T[eye, eye] += b[1]
        U = matmul_rows(A, T)
        V = b[4] * A4 + b[2] * A2
    elif m == 7:
        T = A6 + b[5] * A4 + b[3] * A2
        T[eye, eye] += b[1]
        V = b[6] * A6 + b[4] * A4 + b[2] * A2
        U = matmul_rows(A, T)
    elif m == 9:
        T = A8 + b[7] * A6 + b[5] * A4 + b[3] * A2
        V = b[8] * A8 + b[6] * A6 + b[4] * A4 + b[2] * A2
        T[eye, eye] += b[1]
        U = matmul_rows(A, T)
    else:
        N = b[7] * A6 + b[5] * A4 + b[3] * A2
        Q = b[12] * A6 + b[10] * A4 + b[8] * A2
        V = b[6] * A6 + b[4] * A4 + b[2] * A2
        W = A6 + b[11] * A4 + b[9] * A2
        N[eye, eye] += b[1]
        V[eye, eye] += b[0]
        V = V + matmul_rows(A6, Q)
        N = N + matmul_rows(A6, W)
        U = matmul_rows(A, N)
    if m != 13:
        V[eye, eye] += b[0]
    LU, piv = _lu_factor((V - U).T)
    E = _lu_solve_transposed(LU, piv, U) * 2.0
    E[eye, eye] += 1.0
    for _ in range(s):
        E = matmul_rows(E, E)
    return E


def stepping_model(params, suspension: str = "conventional") -> tm.TruckModel:
    """The model the engine steps: tm.build_model (the checks, the equations, everything else) with
    A, Bz, Bv, Bf, G, Cy, Dz, Dv, Df, Hy and the mount rows evaluated as the native core evaluates
    them (truckcab_gen.py: the generated C's statements in Python, inv(M) by invert_like_core), so
    the two engines step the same doubles.  They equal build_model's to rounding (a few ulps);
    ill-conditioned sets amplify those ulps (issue 27)."""
    m = tm.build_model(params, suspension)
    p = _param_list(m.params)
    fa = tm.STRUCTURES["cab_fore_aft"].index(tm.structure(m.params))
    try:
        n, f = gen.matrices(gen.SUSPENSIONS.index(suspension), fa, p, invert_like_core(gen.mass(fa, p), tm.N_Q))
    except (ZeroDivisionError, OverflowError):
        return m                     # a degenerate set the C fills with inf/NaN: build_model's own then
    assert n == m.n_states
    mats = {}
    for name, _ in gen.FIELDS:                  # build_model's shapes; rows over the state have stride NX_MAX
        rows, cols = getattr(m, name).shape
        stride = gen.NX_MAX if name in ("A", "Cy") else cols
        mats[name] = np.array(f[name], float).reshape(-1, stride)[:rows, :cols]
    return replace(m, **mats)


def static_equilibrium(m: tm.TruckModel, load: np.ndarray) -> Tuple[np.ndarray, float]:
    """The static equilibrium x (n,) of x' = A x + G F_nl(x) + load = 0 with the velocities zero,
    and the residual acceleration it leaves (m/s2, rad/s2).  load (n,): the constant inputs'
    accelerations (Bz z0 + Bf f for a road and actuator forces; M^-1 times the weights for the
    sag under gravity, harness/constrained.py).  fmu_src/native/tc_model.c's equilibrium is the
    same computation.

    Linear mounts: one least-squares solve of A x = -load.  Nonlinear springs (conventional
    mounts): the unknowns are the two mount deflections y.  For a given y the statics are linear,
    [P Gv; D 0] [q; F] = [-c; y] (P, Gv the velocity rows of A and G, D the mount rows), so the
    nonlinear part of the mount force needed is F = F0 + S y, and the law must give it:
    h(y) = kq y|y| + kc y^3 - F0 - S y = 0.  Solved per mount by bisection for a start (h is
    monotone: a cube law's flat zero defeats a Jacobian there, and a least-squares start moved
    the two FMUs' runs apart by 2.4e-5, issue 27), then by Newton on the 2 x 2 system."""
    n = m.n_states
    x = np.linalg.lstsq(m.A, -load, rcond=None)[0] if np.any(load) else np.zeros(n)
    if not m.nonlinear or not np.any(load):
        return x, 0.0
    nq = tm.N_Q
    v = slice(nq, 2 * nq)
    p = m.params
    kq, kc = np.array([p["kq5"], p["kq6"]]), np.array([p["kc5"], p["kc6"]])
    K = np.zeros((nq + 2, nq + 2))
    K[:nq, :nq], K[:nq, nq:], K[nq:, :nq] = m.A[v, :nq], m.G[v], m.mount_rows
    rhs = np.zeros((nq + 2, 3))
    rhs[:nq, 0] = -(m.A[v, 2 * nq:] @ x[2 * nq:] + load[v])
    rhs[nq, 1] = rhs[nq + 1, 2] = 1.0
    try:
        sol = np.linalg.solve(K, rhs)                # columns: y = 0, then d/dy1, d/dy2
    except np.linalg.LinAlgError:                    # no static support: the owner warns
        return x, math.inf
    F0, S = sol[nq:, 0].copy(), sol[nq:, 1:]
    # A road alone loads the cab with nothing: F0 is then rounding (~1e-16 of the load's force
    # scale), which a cube law's root would turn into a deflection (3e-13 N: 1e-7 m).  Zero it.
    scale = np.abs(rhs[:nq, 0]).max() / np.abs(m.G[v]).max()
    F0[np.abs(F0) <= EQUILIBRIUM_ROUNDING * scale] = 0.0

    def h(y):
        return kq * y * np.abs(y) + kc * (y * y * y) - F0 - S @ y
    y = np.array([_mount_root(kq[j], kc[j], S[j, j], F0[j]) for j in range(2)])   # the start: each alone
    r = h(y)
    for _ in range(50):                              # Newton with both mounts coupled
        J = np.diag(2.0 * kq * np.abs(y) + 3.0 * kc * y ** 2) - S
        if not np.any(r) or np.linalg.det(J) == 0.0:
            break
        dy = np.linalg.solve(J, -r)
        y_new = y + dy
        r_new = h(y_new)
        if not np.abs(r_new).max() < np.abs(r).max():
            break
        y, r = y_new, r_new
    q = sol[:nq, 0] + sol[:nq, 1:] @ y
    x = np.concatenate((q, np.zeros(nq), x[2 * nq:]))
    acc = m.derivative(x, np.zeros(4), np.zeros(4), np.zeros(2)) + load
    return x, float(np.abs(acc[v]).max())


class Stepper:
    """Time, state, inputs and outputs of one TruckCab instance, and how a step advances them.

    ``get_model`` returns the current tm.TruckModel (the owner builds and caches it, and calls
    ``forget_model`` when it changes).  Fields: ``z`` (the packed vector, module doc) with its
    views ``u``, ``v``, ``f``, ``x`` (None before initialization); ``t``; ``s_out`` (time since
    the inputs were set); ``y`` (the outputs, a list, or None until computed); ``history``
    (the front road for ``road_front_only``); ``max_substep``.
    """

    def __init__(self, get_model: Callable[[], tm.TruckModel]):
        self._get_model = get_model
        self.z = np.zeros(N_Z)
        self.u = self.z[0:4]          # road elevation inputs, m
        self.v = self.z[4:8]          # road rate inputs, m/s
        self.f = self.z[8:10]         # actuator forces, N
        self.x = None                 # the state (a view into z), from initialize
        self.t = 0.0
        self.s_out = 0.0
        self.y = None
        self.road_front_only = False
        self.max_substep = MAX_SUBSTEP_DEFAULT
        self.history = FrontHistory()
        self.disc = OrderedDict()     # round(h * 1e12) -> (Phi, Gamma)
        self.cache = {}               # ("step" | "out", round(h * 1e12)) -> LinearStep | RK4Step | OutputMap
        self.step_data = None         # the LinearStep / RK4Step last used
        self.out_data = None          # the OutputMap last used
        self.f_at_x = None            # F_nl at x (front, rear), kept between RK4 steps
        self._delays = None           # (model, its stepping_delays, stiff_model)

    @property
    def model(self) -> tm.TruckModel:
        return self._get_model()

    # -- caches ---------------------------------------------------------------
    def clear_caches(self) -> None:
        """Drop the step and output maps (max_substep, road_front_only or the suspension changed)."""
        self.cache.clear()
        self.step_data = self.out_data = None

    def forget_model(self) -> None:
        """Drop everything derived from the model (its parameters changed)."""
        self.f_at_x = None
        self.disc.clear()
        self.clear_caches()
        self.y = None

    def inputs_changed(self) -> None:
        """An input was set: the outputs are those s = 0 after it, not yet computed."""
        self.s_out = 0.0
        self.y = None

    def step_matrices(self, h: float, like_core: bool = False) -> Tuple[np.ndarray, np.ndarray]:
        """(Phi, Gamma) of tm.step_matrices for the current model, cached per h.  like_core: a
        non-stiff exponential by expm_like_core (the native core's bits; road_front_only pieces)
        instead of scipy's (10x faster)."""
        key = size_key(h)
        hit = self.disc.get(key)
        if hit is None:
            try:
                hit = tm.step_matrices(self.model, h, expm_like_core if like_core else None)
            except tm.StepTooLong as exc:
                raise StepError(str(exc)) from None
            self.disc[key] = hit
            if len(self.disc) > CACHE_LIMIT:
                self.disc.popitem(last=False)
        return hit

    # -- state ------------------------------------------------------------------
    def put_state(self, x: Optional[np.ndarray]) -> None:
        """Store the state in z; self.x is the view (None: not initialized)."""
        self.f_at_x = None
        if x is None:
            self.x = None
            return
        n = len(x)
        self.z[N_IN:N_IN + n] = x
        self.x = self.z[N_IN:N_IN + n]

    def initialize(self, t0: float) -> float:
        """Start at t0 in the static equilibrium for the current inputs; returns the residual
        acceleration that equilibrium leaves (0 for linear mounts; above EQUILIBRIUM_TOL the
        owner warns that the run starts with a transient)."""
        self.t = t0
        self.s_out = 0.0
        z0 = self.u.copy()
        if self.road_front_only:
            z0[:] = self.u[0]
            self.history = FrontHistory(z_flat=self.u[0])
        x, left = self.equilibrium(z0)
        self.put_state(x)
        self.y = None
        return left

    def equilibrium(self, z0: np.ndarray) -> Tuple[np.ndarray, float]:
        """Static equilibrium for road elevation z0 and actuator force f (x' = 0, velocities
        zero) and the residual acceleration it leaves."""
        m = self.model
        return static_equilibrium(m, m.Bz @ z0 + m.Bf @ self.f)

    # -- the fast step ------------------------------------------------------------
    def fast_step(self, t: float, h: float) -> bool:
        """The step from t to t + h by the precomputed maps; False (nothing changed) when they
        do not apply: h not a valid step, its maps cannot be built, t not the current time,
        or road_front_only (the caller takes ``step``).  The inputs are taken as finite (the
        owner checks them when set).  Raises StepError for a non-finite state (nothing changed)
        or output (linear mounts: nothing changed; nonlinear: the state has advanced, the time
        not).  The check is one sum of what the step computes anyway."""
        if self.road_front_only:
            return False
        d = self.step_data
        if d is None or d.h != h:
            d = self._step_data(h)
            if d is None:
                return False
        t0 = self.t
        if not abs(t - t0) <= 1e-9 * max(1.0, abs(t0)):
            return False
        z = self.z
        xnew = d.x_new
        linear = type(d) is LinearStep
        if linear:
            # [x+; y+] = S [u, v, f, x]: the step and the outputs at its end in one product
            if d.ordered:
                d.buf[:] = dot_rows(d.S, d.w)
            else:
                d.S.dot(d.w, out=d.buf)
            vals = d.buf.tolist()
            y = vals[d.n:]
        else:
            f_end = self._rk4(d)
            vals = xnew.tolist()
        if not math.isfinite(sum(vals)):            # linear: the state and the outputs
            check_finite(t, xnew, y if linear else None)
        z[d.x_slot] = xnew
        if not linear:
            # the mount forces at x+ (kept for the next step's first stage) and the outputs
            na = d.na
            z[na], z[na + 1] = self.f_at_x = f_end
            y = d.C.dot(d.zv).tolist()
            if not math.isfinite(sum(y)):
                check_finite(t, None, y)
        self.t = t + h
        self.s_out = h
        self.y = y
        return True

    def _step_data(self, h: float):
        """The LinearStep / RK4Step for h (cached), or None when h is not a valid step or the
        maps cannot be built (the generic path then reports why)."""
        if not (0.0 < h < math.inf):
            return None
        key = ("step", size_key(h))
        d = self.cache.get(key)
        if d is None:
            try:
                d = self._build_step(h)
            except Exception:
                return None
            if len(self.cache) > CACHE_LIMIT:
                self.cache.clear()
            self.cache[key] = d
        self.step_data = d
        return d

    def _build_step(self, h: float):
        m = self.model
        n = m.n_states
        na = N_IN + n
        xs = slice(N_IN, na)
        if not m.nonlinear:
            phi, gamma = self.step_matrices(h)
            M = np.hstack((gamma, phi))
            # outputs at the end of the step: y = Cw w + Cx x+ with x+ = M z, so y = (Cw [I 0] + Cx M) z
            C = output_matrix(m, h)
            Cw = np.hstack((C[:, :N_IN], np.zeros((C.shape[0], n))))
            ordered = stiff_step(m, h)          # the native core's order (stiff_step)
            CM = matmul_rows(C[:, N_IN:], M) if ordered else C[:, N_IN:] @ M
            S = np.vstack((M, Cw + CM))
            buf = np.empty(S.shape[0])
            return LinearStep(h=h, n=n, x_slot=xs, S=S, w=self.z[:na], buf=buf, x_new=buf[:n], ordered=ordered)
        # RK4 on X = [u, v, f, x], X' = Aa X + Ga F(P X); the stages as maps of Y (module doc)
        nsub = tm.rk4_substeps(m, h, self.max_substep)
        hs = h / nsub
        ny = na + 8
        Aa = np.zeros((na, na))
        Aa[0:4, 4:8] = np.eye(4)
        Aa[N_IN:, 0:4], Aa[N_IN:, 4:8], Aa[N_IN:, 8:10], Aa[N_IN:, N_IN:] = m.Bz, m.Bv, m.Bf, m.A
        Ga = np.zeros((na, 2))
        Ga[N_IN:] = m.G
        P = mount_projection(m, na)
        X = np.eye(na, ny)

        def F(i):                                   # stage i's forces as a map of Y
            e = np.zeros((2, ny))
            e[:, na + 2 * i:na + 2 * i + 2] = np.eye(2)
            return e

        ordered = stiff_step(m, h)
        mm = matmul_rows if ordered else np.matmul
        K1 = mm(Aa, X) + Ga @ F(0)
        X2 = X + 0.5 * hs * K1
        K2 = mm(Aa, X2) + Ga @ F(1)
        X3 = X + 0.5 * hs * K2
        K3 = mm(Aa, X3) + Ga @ F(2)
        X4 = X + hs * K3
        K4 = mm(Aa, X4) + Ga @ F(3)
        Xn = X + hs / 6.0 * (K1 + 2.0 * K2 + 2.0 * K3 + K4)
        Y = np.zeros(ny)
        stages = [(mm(P, X2)[:, :na + 2].copy(), Y[:na + 2]), (mm(P, X3)[:, :na + 4].copy(), Y[:na + 4]),
                  (mm(P, X4)[:, :na + 6].copy(), Y[:na + 6])]
        C = np.hstack((output_matrix(m, h), m.Hy))    # outputs after the step, over [u, v, f, x, F(x)]
        return RK4Step(h=h, n=n, x_slot=xs, n_sub=nsub, na=na, Y=Y, X_end=np.empty(na), E1=P.copy(),
                       stages=stages, Xn=Xn, law=mount_law(m.params), C=C, zv=self.z[:na + 2],
                       x_new=np.empty(n), ordered=ordered)

    def _rk4(self, d: RK4Step) -> Tuple[float, float]:
        """d.n_sub RK4 substeps from z into d.x_new; returns the mount forces (F5, F6) there."""
        na, w, tmp, E1, Xn = d.na, d.Y, d.X_end, d.E1, d.Xn
        kq5, kq6, kc5, kc6, cn5, cn6 = d.law
        stages, ordered = d.stages, d.ordered
        dot = dot_rows if ordered else np.dot
        w[:na] = self.z[:na]
        f1 = self.f_at_x                            # the forces at the current x, from the last step
        for _ in range(d.n_sub):
            if f1 is None:
                y5, y6, d5, d6 = dot(E1, w[:na]).tolist()
                f1 = (kq5 * y5 * abs(y5) + kc5 * (y5 * y5 * y5) + cn5 * d5 * abs(d5),
                      kq6 * y6 * abs(y6) + kc6 * (y6 * y6 * y6) + cn6 * d6 * abs(d6))
            w[na], w[na + 1] = f1
            f1 = None
            i = na + 2
            for E, wv in stages:                    # stage deflections/rates -> stage forces
                y5, y6, d5, d6 = dot(E, wv).tolist()
                w[i] = kq5 * y5 * abs(y5) + kc5 * (y5 * y5 * y5) + cn5 * d5 * abs(d5)
                w[i + 1] = kq6 * y6 * abs(y6) + kc6 * (y6 * y6 * y6) + cn6 * d6 * abs(d6)
                i += 2
            if ordered:
                tmp[:] = dot_rows(Xn, w)
            else:
                Xn.dot(w, out=tmp)
            w[:na] = tmp
        d.x_new[:] = w[N_IN:na]
        y5, y6, d5, d6 = E1.dot(w[:na]).tolist()
        return (kq5 * y5 * abs(y5) + kc5 * (y5 * y5 * y5) + cn5 * d5 * abs(d5),
                kq6 * y6 * abs(y6) + kc6 * (y6 * y6 * y6) + cn6 * d6 * abs(d6))

    # -- the generic step ---------------------------------------------------------
    def delays(self) -> np.ndarray:
        """Road delay of each axle behind the front one, s (4,): stepping_delays, per model."""
        return self._model_facts()[1]

    def _model_facts(self):
        """(model, stepping_delays, stiff_model) for the current model, computed once per model."""
        m = self.model
        if self._delays is None or self._delays[0] is not m:
            self._delays = (m, stepping_delays(m.params), stiff_step(m, STIFF_MODEL_STEP))
        return self._delays

    def step(self, t: float, h: float) -> None:
        """The step from t to t + h, piece by piece (road_front_only) by the exact step or
        tm.rk4_step.  The owner has checked t and the inputs; raises StepError (nothing
        changed) for a non-finite state."""
        m = self.model
        stiff = self._model_facts()[2]
        if self.road_front_only:
            self.history.record(self.t, self.u[0], self.v[0])
            parts = pieces(self.t, h, self.delays(), self.history)
        else:
            parts = [(h, self.u, self.v)]
        x = self.x
        for length, u0, v0 in parts:
            if m.nonlinear:
                x = tm.rk4_step(m, x, u0, v0, self.f, length, tm.rk4_substeps(m, length, self.max_substep))
            else:
                w = np.concatenate((u0, v0, self.f))
                if self.road_front_only:            # the native core's bits (grid_length, expm_like_core)
                    phi, gamma = self.step_matrices(grid_length(length), like_core=stiff)
                else:
                    phi, gamma = self.step_matrices(length)
                # a stiff model: summed in the native core's order (sum_rows), x+ = (Phi x) + (Gamma w)
                x = dot_rows(phi, x) + dot_rows(gamma, w) if stiff else phi @ x + gamma @ w
        check_finite(t, x, None)
        old = self.x.copy(), self.t, self.s_out
        self.put_state(x)
        self.t = t + h
        self.s_out = h
        self.y = None
        y = self.generic_outputs()                  # this path is not the hot one: a full check
        if not math.isfinite(sum(y)):
            self.put_state(old[0])
            self.t, self.s_out = old[1], old[2]
            check_finite(t, None, y)
        if self.road_front_only:
            self.history.prune(self.t - self.delays().max() - h)

    # -- outputs ------------------------------------------------------------------
    def outputs(self) -> list:
        """All outputs (a list, tm.OUTPUTS' order) at the current time, by the OutputMap for
        s_out (the generic formulation for road_front_only or before initialization)."""
        if self.road_front_only or self.x is None:
            return self.generic_outputs()
        o = self.out_data
        if o is None or o.s_out != self.s_out:
            key = ("out", size_key(self.s_out))
            o = self.cache.get(key)
            if o is None:
                o = self.cache[key] = self._build_outputs(self.s_out)
            self.out_data = o
        law = o.law
        if law is not None:               # nonlinear mount forces at x, into the slots after x
            kq5, kq6, kc5, kc6, cn5, cn6 = law
            i = o.na
            y5, y6, d5, d6 = o.P.dot(o.w[:i]).tolist()
            self.z[i] = kq5 * y5 * abs(y5) + kc5 * (y5 * y5 * y5) + cn5 * d5 * abs(d5)
            self.z[i + 1] = kq6 * y6 * abs(y6) + kc6 * (y6 * y6 * y6) + cn6 * d6 * abs(d6)
        return o.C.dot(o.w).tolist()

    def _build_outputs(self, s_out: float) -> OutputMap:
        # y = Cy x + Dz (u + v s) + Dv v + Df f (+ Hy F_nl(x)): one matrix over z
        m = self.model
        na = N_IN + m.n_states
        nl = m.nonlinear
        C = np.hstack((output_matrix(m, s_out),) + ((m.Hy,) if nl else ()))
        if len(self.cache) > CACHE_LIMIT:
            self.cache.clear()
        if not nl:
            return OutputMap(s_out=s_out, C=C, w=self.z[:na], law=None, P=None, na=na)
        return OutputMap(s_out=s_out, C=C, w=self.z[:na + 2], law=mount_law(m.params),
                         P=mount_projection(m, na), na=na)

    def road_now(self) -> Tuple[np.ndarray, np.ndarray]:
        """Road elevation and rate at every axle at the current time (4,), (4,)."""
        if not self.road_front_only:
            return self.u + self.v * self.s_out, self.v.copy()
        z, v = np.empty(4), np.empty(4)
        z[0], v[0] = self.u[0] + self.v[0] * self.s_out, self.v[0]
        for j, d in enumerate(self.delays()[1:], start=1):
            z[j], v[j] = self.history.at(self.t - d) if d > 0 else (z[0], v[0])
        return z, v

    def generic_outputs(self) -> list:
        """All outputs (a list) by tm.TruckModel.outputs; NaN before initialization."""
        if self.x is None:
            return [math.nan] * len(tm.OUTPUTS)
        z, v = self.road_now()
        m = self.model
        if not self._model_facts()[2]:
            return m.outputs(self.x, z, v, self.f).tolist()
        # a stiff model: tm.TruckModel.outputs summed in the native core's order (tc_model.c's
        # model_outputs): a mount force is a difference of large terms, BLAS's order moved it by 1e-9
        y = dot_rows(m.Cy, self.x) + dot_rows(m.Dz, z) + dot_rows(m.Dv, v) + dot_rows(m.Df, self.f)
        if m.nonlinear:
            y = y + m.Hy @ m.nonlinear_force(self.x)
        return y.tolist()
