"""Road profiles and the axle inputs they make (used by the harness as
``harness.road`` and shipped inside RoadProfile.fmu; numpy/scipy only).

A road is a profile z(x) along the track (x in m, z in m).  The truck's
front axle is at x = speed * t; axle j is d_j behind it, so it sees
z(speed * t - d_j) with rate speed * z'(speed * t - d_j) (eq. (3)).

Spectra (single-sided, spatial frequency n in cycles/m, G in m^3 = m^2/(c/m)):

* ``paper_psd``: the paper's eq. (1), s(n) = s(n0) (n0/n)^w with
  n0 = 1/(2 pi), w = 2 below n0 and 1.5 above, s(n0) = 100e-6 m^3.
* ``iso8608_psd``: ISO 8608 classes A-H, Gd(n) = Gd(n0) (n/n0)^-w, n0 = 0.1
  c/m, w = 2, Gd(n0) the class's geometric mean (ISO8608_GD0).
* ``temporal_psd``: at speed v, G(f) = Gd(f/v)/v in m^2/Hz.

Random profiles are sums of cosines on a uniform frequency grid dn with
amplitudes sqrt(2 G(n_i) dn) and uniform random phases (seeded).  Sampled on
the time grid of a run, the grid is dn = 1/(speed * duration), so the sum is
an inverse FFT and every axle gets the same series evaluated at x - d_j
(a phase factor), not a shifted, rounded index.
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

N0_PAPER = 1.0 / (2.0 * math.pi)        # c/m
S0_PAPER = 100e-6                       # m^3/cycle
N0_ISO = 0.1                            # c/m
# geometric mean of each class, m^3 (ISO 8608 Table; class limits at half and double)
ISO8608_GD0 = {c: 16e-6 * 4 ** i for i, c in enumerate("ABCDEFGH")}
# an event road must be sampled with at least this many steps per shortest period (project
# choice: a half-cosine bump over 4.5 steps gave 1/3 of its resolved seat rms)
MIN_STEPS_PER_PERIOD = 10
# a road's elevation, m: the lowest and highest roads on Earth lie within this (a profile
# may carry its altitude); beyond it a CSV value is a unit or format error, not a road
MAX_ELEVATION = 1e4
# peak memory of a CSV profile per row, bytes (33 measured on a 399 MB file of 2.04e7 rows: peak
# RSS 0.74 GB; the two columns made at the file's line count (16), the PCHIP slopes (8) and a
# block's temporaries), with a margin; scipy's PchipInterpolator needed 113 (2.34 GB for that file)
CSV_BYTES_PER_ROW = 40
CSV_BLOCK_ROWS = 1 << 16
# memory of one block of lines while it is parsed, bytes: its Python strings (about 70 B a line)
# and numpy's parse of it (measured 4.5 MB for 65536 lines), with a margin
CSV_BLOCK_BYTES = 8e6


class RoadError(ValueError):
    """A road that cannot be used as given (its spec, an option of it, a road CSV's content,
    a run it cannot drive); the message names the road and what is allowed."""


class UnreadableFile(ValueError):
    """A file the user named is missing, a folder, not a regular file or not readable
    (regular_file); the message names what it was for and the path."""


def regular_file(path, what: str) -> int:
    """Size (bytes) of ``path`` if it is a regular, readable file; else UnreadableFile naming
    ``what`` and the path.  A FIFO, a device or a socket is refused without opening it
    (reading one would block or never end)."""
    import os
    import stat
    path = Path(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        if os.path.islink(path):
            raise UnreadableFile(f"{what} {path} is a broken symbolic link (to {os.readlink(path)})") from None
        raise UnreadableFile(f"{what} {path} does not exist") from None
    except OSError as exc:
        raise UnreadableFile(f"{what} {path}: cannot read it: {exc.strerror or exc}") from None
    if stat.S_ISDIR(st.st_mode):
        raise UnreadableFile(f"{what} {path} is a folder, not a file")
    if not stat.S_ISREG(st.st_mode):
        kind = "a FIFO" if stat.S_ISFIFO(st.st_mode) else "a socket" if stat.S_ISSOCK(st.st_mode) else \
            "a device" if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode) else "not a regular file"
        raise UnreadableFile(f"{what} {path} is {kind}: give a regular file")
    if not os.access(path, os.R_OK):
        raise UnreadableFile(f"{what} {path}: cannot read it: permission denied")
    return st.st_size


def csv_rows(path) -> int:
    """Lines of a CSV file, counted in constant memory (the size of the profile before it is read)."""
    n = 0
    last = b"\n"
    with open(path, "rb") as fh:
        while True:
            block = fh.read(1 << 20)
            if not block:
                break
            n += block.count(b"\n")
            last = block[-1:]
    return n + (last != b"\n")


def spec_input_bytes(spec: str) -> float:
    """Peak memory (bytes) the road ``spec`` needs to be read (a CSV profile: by its rows),
    found before reading it; 0 for analytic and random roads (their cost is per step)."""
    kind, _, rest = str(spec).partition(":")
    if kind.strip().lower() != "csv" or not rest:
        return 0.0
    regular_file(rest, "road CSV")
    return float(csv_rows(rest)) * CSV_BYTES_PER_ROW + CSV_BLOCK_BYTES


def _round_down(x: float) -> str:
    """x rounded down to 2 significant digits, as text."""
    e = math.floor(math.log10(x)) - 1
    return f"{math.floor(x / 10 ** e + 1e-9) * 10 ** e:.2g}"


def paper_psd(n, s0: float = S0_PAPER, n0: float = N0_PAPER, w1: float = 2.0, w2: float = 1.5):
    """The paper's road PSD (eq. (1)), m^3, for spatial frequency n (c/m, > 0)."""
    n = np.asarray(n, dtype=float)
    return s0 * (n0 / n) ** np.where(n <= n0, w1, w2)


# spatial frequencies (c/m) where a spectrum's slope changes: quadrature rules split there
paper_psd.kinks = (N0_PAPER,)


def iso8608_psd(n, road_class: str = "C", waviness: float = 2.0):
    """ISO 8608 displacement PSD Gd(n), m^3, of class A..H at n (c/m, > 0)."""
    cls = str(road_class).upper()
    if cls not in ISO8608_GD0:
        raise RoadError(f"road class {road_class!r} is unknown: use one of {', '.join(ISO8608_GD0)}")
    n = np.asarray(n, dtype=float)
    return ISO8608_GD0[cls] * (n / N0_ISO) ** (-waviness)


@dataclass(frozen=True)
class ISO8608PSD:
    """Picklable ISO 8608 spectrum of one class: ``ISO8608PSD("C")(n)`` = iso8608_psd(n, "C")."""

    road_class: str = "C"
    waviness: float = 2.0

    def __post_init__(self):
        iso8608_psd(N0_ISO, self.road_class, self.waviness)      # validates the class

    def __call__(self, n):
        return iso8608_psd(n, self.road_class, self.waviness)


def temporal_psd(spatial_psd: Callable, f, speed: float):
    """Temporal PSD (m^2/Hz) at frequency f (Hz) for a vehicle at ``speed`` m/s."""
    _check_speed(speed)
    f = np.asarray(f, dtype=float)
    return spatial_psd(f / speed) / speed


def _check_speed(speed):
    if not (speed > 0 and math.isfinite(speed)):
        raise RoadError(f"speed = {speed!r} m/s: must be > 0")


# ---------------------------------------------------------------------------
# Profiles
# ---------------------------------------------------------------------------


class Road:
    """A road profile: ``elevation(x)`` (m) and ``slope(x)`` (dz/dx) at x (m)."""

    name = "road"

    def elevation(self, x: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def slope(self, x: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def axle_inputs(self, speed: float, t: np.ndarray, positions: Sequence[float]) -> Tuple[np.ndarray, np.ndarray]:
        """Road elevation (m) and vertical rate (m/s) under each axle at times t.

        positions: distance of each axle behind the front one, m (4,).
        Returns z, v of shape (len(t), len(positions)).
        """
        _check_speed(speed)
        t = np.asarray(t, dtype=float)
        x = speed * t[:, None] - np.asarray(positions, dtype=float)[None, :]
        return self.elevation(x), speed * self.slope(x)

    def axle_input_chunks(self, speed: float, step: float, n: int, positions: Sequence[float],
                          chunk: int = 1 << 15):
        """``axle_inputs`` on the grid t_k = k step, k = 0..n-1, in pieces of ``chunk`` rows:
        yields (z, v) of shape (rows, len(positions)), so memory does not grow with n."""
        for k0 in range(0, n, chunk):
            yield self.axle_inputs(speed, step * np.arange(k0, min(n, k0 + chunk)), positions)

    # -- what a run needs from the road (support and content) ------------------
    def support(self) -> Optional[Tuple[float, float]]:
        """Interval of x (m) outside which the road is flat; None: everywhere."""
        return None

    def shortest_period(self, speed: float) -> Optional[float]:
        """Shortest period (s) of the road's content at ``speed``; None: no limit known."""
        return None

    def exact_content(self) -> bool:
        """True if shortest_period is the road's true content (an analytic road), False if it is
        only the sampling of a measured one."""
        return True

    def check_run(self, speed: float, duration: float, step: float, positions: Sequence[float]) -> List[str]:
        """Refuse (RoadError) a run that this road would make meaningless: the truck never
        reaches the road's features, or the step cannot resolve them.  Returns warnings."""
        warnings = []
        sup = self.support()
        if sup is not None:
            a, b = sup
            reach = speed * duration            # front axle travels [0, reach]; the rear one from -d
            rear = -float(np.max(positions))
            if a > reach or b < rear:
                need = max(0.0, a) / speed
                raise RoadError(f"road {self.name}: its features lie at x = {a:g}..{b:g} m, but in --duration "
                                f"{duration:g} s at {speed * 3.6:g} km/h the axles cover x = {rear:.4g}.."
                                f"{reach:.4g} m; "
                                f"use --duration > {need:.3g} s or move the feature (at=)")
        period = self.shortest_period(speed)
        if period is None:
            return warnings
        if self.exact_content() and step > period / MIN_STEPS_PER_PERIOD * (1 + 1e-9):
            raise RoadError(f"road {self.name}: --step {step:g} s under-resolves its shortest period "
                            f"{period:.3g} s at {speed * 3.6:g} km/h (needs >= {MIN_STEPS_PER_PERIOD} steps per "
                            f"period): use --step {_round_down(period / MIN_STEPS_PER_PERIOD)} or smaller")
        if not self.exact_content() and step > period / 2 * (1 + 1e-9):
            warnings.append(f"warning: road {self.name}: --step {step:g} s skips points of the measured profile "
                            f"(they pass every {period / 2:.3g} s at {speed * 3.6:g} km/h); use --step "
                            f"{_round_down(period / 2)} or smaller to follow it")
        return warnings


@dataclass
class RandomRoad(Road):
    """Gaussian random profile with a given spatial PSD.

    psd: G(n) in m^3; band [n_min, n_max] c/m; seed for the phases.
    The frequency grid is set by the run (``axle_inputs``): dn = 1/(speed T).
    """

    psd: Callable = paper_psd
    n_min: float = 0.1 / 22.2
    n_max: float = 40.0 / 22.2
    seed: int = 0
    name: str = "random"
    _length: Optional[float] = field(default=None, repr=False)

    def components(self, length: float) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Spatial frequencies n_i (c/m), amplitudes A_i (m), phases phi_i (rad)
        of a profile that repeats after ``length`` m."""
        dn = 1.0 / length
        i = np.arange(max(1, math.ceil(self.n_min / dn - 1e-9)), math.floor(self.n_max / dn + 1e-9) + 1)
        if i.size == 0:
            raise RoadError(f"no frequency of the grid dn = {dn:g} c/m falls in [{self.n_min:g}, {self.n_max:g}] "
                            "c/m: make the run longer or the band wider")
        n = i * dn
        amp = np.sqrt(2.0 * self.psd(n) * dn)
        phase = np.random.default_rng(self.seed).uniform(0.0, 2 * np.pi, size=n.size)
        return n, amp, phase

    def profile_length(self) -> float:
        """The length (m) after which the profile repeats: its frequency grid is 1/length.
        Set by ``axle_inputs`` (from the run's duration and speed) or ``with_length``."""
        if self._length is None:
            raise ValueError("RandomRoad: call axle_inputs first or set the profile length with with_length()")
        return self._length

    def with_length(self, length: float) -> "RandomRoad":
        self._length = float(length)
        return self

    def elevation(self, x):
        n, a, p = self.components(self.profile_length())
        return _cos_sum(np.asarray(x, dtype=float), n, a, p, derivative=False)

    def slope(self, x):
        n, a, p = self.components(self.profile_length())
        return _cos_sum(np.asarray(x, dtype=float), n, a, p, derivative=True)

    def axle_inputs(self, speed, t, positions):
        _check_speed(speed)
        t = np.asarray(t, dtype=float)
        nt = t.size
        dt = (t[-1] - t[0]) / (nt - 1) if nt > 1 else 1.0
        # uniform within a millionth of the step (np.allclose's absolute 1e-12 s fails from
        # about 17000 s on, where one ulp of t exceeds it)
        uniform = nt > 2 and dt > 0 and bool(np.all(np.abs(np.diff(t) - dt) <= 1e-6 * dt))
        if not uniform:
            self._length = speed * dt * nt
            return super().axle_inputs(speed, t, positions)
        return self._fft_inputs(speed, dt, nt, positions, t[0])

    def axle_input_chunks(self, speed, step, n, positions, chunk=1 << 15):
        # one inverse FFT per axle for the whole record (the profile repeats after the record),
        # then handed out in pieces
        z, v = self._fft_inputs(speed, step, n, positions, 0.0)
        for k0 in range(0, n, chunk):
            yield z[k0:k0 + chunk], v[k0:k0 + chunk]

    def _fft_inputs(self, speed, dt, nt, positions, t0):
        """z, v (nt, axles) on t0 + dt k by a real inverse FFT per axle and quantity
        (memory: the two outputs plus one half spectrum)."""
        _check_speed(speed)
        self._length = speed * dt * nt
        n, a, p = self.components(self._length)
        m = np.rint(n * self._length).astype(int)        # FFT bin of each component
        if m.max() >= nt / 2:
            raise RoadError(f"road band up to {self.n_max * speed:g} Hz exceeds the Nyquist frequency "
                            f"{0.5 / dt:g} Hz of the step {dt:g} s: use a smaller step or a lower band")
        x0 = speed * t0
        if nt > 1 << 18:
            # long records: one real inverse FFT per axle and quantity keeps the memory at the
            # two outputs plus one half spectrum (the batch below needs ~6 complex copies)
            z = np.empty((nt, len(positions)))
            v = np.empty_like(z)
            c = np.zeros(nt // 2 + 1, dtype=complex)
            for j, d in enumerate(positions):
                shift = a * np.exp(1j * (p + 2 * np.pi * n * (x0 - d)))
                # Re sum_m c_m e^(2 pi i m k / nt) = irfft(c) nt / 2 for bins 0 < m < nt/2
                c[m] = shift
                z[:, j] = np.fft.irfft(c, nt) * (0.5 * nt)
                c[m] = 1j * 2 * np.pi * n * speed * shift
                v[:, j] = np.fft.irfft(c, nt) * (0.5 * nt)
            return z, v
        d = np.asarray(positions, dtype=float)
        cz = a * np.exp(1j * (p + 2 * np.pi * n * (x0 - d[:, None])))      # (axles, components)
        cv = 1j * 2 * np.pi * n * speed * cz
        # every axle's elevation z and rate v as one batch of inverse DFTs: z = Re X(cz) and
        # v = Re X(cv) are real, so z + i v is the inverse DFT of (cz + i cv)/2 on bins m and
        # (conj cz + i conj cv)/2 on bins -m: one transform per axle instead of two
        m0, M = int(m[0]), len(m)
        start = -(m0 + M - 1)                       # the band -(m0+M-1) .. m0+M-1, zeros between
        packed = np.zeros((len(d), 2 * (m0 + M) - 1), dtype=complex)
        packed[:, m0 - start:m0 - start + M] = 0.5 * (cz + 1j * cv)
        packed[:, -(m0 + np.arange(M)) - start] = 0.5 * (np.conj(cz) + 1j * np.conj(cv))
        zv = sparse_idft(packed, start, nt)                                   # (axles, nt)
        return np.ascontiguousarray(zv.real.T), np.ascontiguousarray(zv.imag.T)

    def check_run(self, speed, duration, step, positions):
        f_max = self.n_max * speed
        if step >= 0.5 / f_max:
            raise RoadError(f"road {self.name}: its band reaches {f_max:g} Hz, above the Nyquist frequency "
                            f"{0.5 / step:g} Hz of --step {step:g} s: use --step {_round_down(0.5 / f_max)} "
                            "or smaller")
        length = speed * step * (int(round(duration / step)) + 1)
        if math.floor(self.n_max * length + 1e-9) < max(1, math.ceil(self.n_min * length - 1e-9)):
            raise RoadError(f"road {self.name}: --duration {duration:g} s is too short for its band "
                            f"{self.n_min * speed:g}-{f_max:g} Hz: use --duration > "
                            f"{1 / (f_max - self.n_min * speed):.3g}")
        return []


def _fast_len(n: int) -> int:
    """The smallest 2^a 3^b 5^c 7^d >= n: a length numpy's pocketfft transforms fast.  Written
    here (scipy.fft.next_fast_len does the same) because importing scipy.fft costs about 0.4 s
    at the start of every ride, longer than the road takes to make."""
    best = 1 << max(0, (n - 1).bit_length())
    p7 = 1
    while p7 < best:
        p5 = p7
        while p5 < best:
            p3 = p5
            while p3 < best:
                p2 = p3 << max(0, (-(-n // p3) - 1).bit_length())     # the least p3 * 2^a >= n
                best = min(best, p2)
                p3 *= 3
            p5 *= 5
        p7 *= 7
    return best


def sparse_idft(c: np.ndarray, m0: int, nt: int) -> np.ndarray:
    """X[..., k] = sum_j c[..., j] exp(2 pi i (m0 + j) k / nt), k = 0..nt-1: the inverse DFT
    (times nt) of a length-nt spectrum whose only nonzero bins are m0 .. m0 + M - 1.

    Bluestein's chirp-z transform on a fast length >= nt + M - 1, so a record of prime
    length (180001 samples for 180 s at 1 ms) costs a few FFTs of ~nt instead of pocketfft's
    2 nt Bluestein per signal; the chirps' angles are reduced exactly (integer k^2 mod 2 nt),
    so the result equals np.fft.ifft(...) * nt to rounding (tested to 1e-12)."""
    c = np.asarray(c, dtype=complex)
    M = c.shape[-1]
    N = _fast_len(nt + M - 1)

    def chirp(j):                       # exp(i pi j^2 / nt) for integer j
        j = np.asarray(j, dtype=np.int64)
        return np.exp(1j * np.pi * ((j * j) % (2 * nt)) / nt)

    a = np.zeros(c.shape[:-1] + (N,), dtype=complex)
    a[..., :M] = c * chirp(np.arange(M))
    b = np.zeros(N, dtype=complex)
    b[:nt + M - 1] = np.conj(chirp(np.arange(-(M - 1), nt)))
    conv = np.fft.ifft(np.fft.fft(a, axis=-1) * np.fft.fft(b), axis=-1)
    k = np.arange(nt, dtype=np.int64)
    turn = np.exp(2j * np.pi * ((m0 * k) % nt) / nt)           # the bins start at m0
    return conv[..., M - 1:M - 1 + nt] * (chirp(k) * turn)


def _cos_sum(x, n, a, p, derivative):
    out = np.zeros(x.shape)
    flat = x.reshape(-1)
    res = out.reshape(-1)
    for k0 in range(0, n.size, 256):               # chunks keep memory bounded
        arg = 2 * np.pi * np.outer(flat, n[k0:k0 + 256]) + p[k0:k0 + 256]
        if derivative:
            res -= (np.sin(arg) * (2 * np.pi * n[k0:k0 + 256] * a[k0:k0 + 256])).sum(axis=1)
        else:
            res += (np.cos(arg) * a[k0:k0 + 256]).sum(axis=1)
    return out


@dataclass
class SumOfSines(Road):
    """z(x) = sum A_i cos(2 pi n_i x + phi_i): exact, for cross-checks."""

    n: np.ndarray
    amplitude: np.ndarray
    phase: np.ndarray
    name: str = "sines"

    def elevation(self, x):
        return _cos_sum(np.asarray(x, dtype=float), np.asarray(self.n), np.asarray(self.amplitude),
                        np.asarray(self.phase), derivative=False)

    def slope(self, x):
        return _cos_sum(np.asarray(x, dtype=float), np.asarray(self.n), np.asarray(self.amplitude),
                        np.asarray(self.phase), derivative=True)


@dataclass
class Bump(Road):
    """Half-cosine bump (height > 0) or pothole (height < 0): z = H/2 (1 - cos(2 pi (x - at)/length))
    for at <= x <= at + length, flat elsewhere."""

    height: float = 0.05
    length: float = 0.5
    at: float = 20.0
    name: str = "bump"

    def __post_init__(self):
        what = "pothole" if self.name == "pothole" else "bump"
        h = "depth" if what == "pothole" else "height"
        _in_range(what, h, abs(self.height), 0.0, 1.0, lo_open=True)
        _in_range(what, "length", self.length, 0.0, 1e4, lo_open=True)
        _in_range(what, "at", self.at, 0.0, 1e9)

    def support(self):
        return self.at, self.at + self.length

    def shortest_period(self, speed):
        return self.length / speed

    def elevation(self, x):
        x = np.asarray(x, dtype=float)
        s = (x - self.at) / self.length
        inside = (s >= 0) & (s <= 1)
        return np.where(inside, 0.5 * self.height * (1 - np.cos(2 * np.pi * s)), 0.0)

    def slope(self, x):
        x = np.asarray(x, dtype=float)
        s = (x - self.at) / self.length
        inside = (s >= 0) & (s <= 1)
        return np.where(inside, 0.5 * self.height * 2 * np.pi / self.length * np.sin(2 * np.pi * s), 0.0)


@dataclass
class Step(Road):
    """Ideal step of ``height`` at x = at (the elevation jumps; its rate is 0)."""

    height: float = 0.02
    at: float = 20.0
    name: str = "step"

    def __post_init__(self):
        if not (math.isfinite(self.height) and 0 < abs(self.height) <= 1.0):
            raise RoadError(f"road step: height = {self.height!r} m is out of range: must be nonzero, "
                            "between -1 and 1 m")
        _in_range("step", "at", self.at, 0.0, 1e9)

    def support(self):
        return self.at, self.at

    def elevation(self, x):
        return np.where(np.asarray(x, dtype=float) >= self.at, self.height, 0.0)

    def slope(self, x):
        return np.zeros(np.shape(x))


@dataclass
class SineSweep(Road):
    """Sine whose temporal frequency at ``speed`` sweeps exponentially from f0 to f1 Hz
    between x = at and x = at + length; flat outside."""

    amplitude: float = 0.005
    f0: float = 0.5
    f1: float = 20.0
    length: float = 1000.0
    at: float = 0.0
    speed: float = 80 / 3.6
    name: str = "sweep"

    def __post_init__(self):
        _in_range("sweep", "amplitude", self.amplitude, 0.0, 1.0, lo_open=True)
        _in_range("sweep", "f0", self.f0, 0.0, 1e4, lo_open=True)
        _in_range("sweep", "f1", self.f1, 0.0, 1e4, lo_open=True)
        if not (self.f0 < self.f1):
            raise RoadError(f"road sweep: needs f0 < f1, got f0 = {self.f0!r}, f1 = {self.f1!r} Hz")
        _in_range("sweep", "length", self.length, 0.0, 1e9, lo_open=True)
        _in_range("sweep", "at", self.at, 0.0, 1e9)

    def support(self):
        return self.at, self.at + self.length

    def shortest_period(self, speed):
        return self.speed / (self.f1 * speed)      # f1 is the temporal frequency at self.speed

    def _phase(self, x):
        n0, n1 = self.f0 / self.speed, self.f1 / self.speed
        k = math.log(n1 / n0) / self.length
        s = np.clip(np.asarray(x, dtype=float) - self.at, 0.0, self.length)
        return 2 * np.pi * n0 * np.expm1(k * s) / k, 2 * np.pi * n0 * np.exp(k * s)

    def elevation(self, x):
        x = np.asarray(x, dtype=float)
        ph, _ = self._phase(x)
        inside = (x >= self.at) & (x <= self.at + self.length)
        return np.where(inside, self.amplitude * np.sin(ph), 0.0)

    def slope(self, x):
        x = np.asarray(x, dtype=float)
        ph, dph = self._phase(x)
        inside = (x >= self.at) & (x <= self.at + self.length)
        return np.where(inside, self.amplitude * np.cos(ph) * dph, 0.0)


def _end_slope(h0, h1, m0, m1) -> float:
    """PCHIP's one-sided three-point slope at an end, shape-preserving (scipy's _edge_case)."""
    d = ((2 * h0 + h1) * m0 - h0 * m1) / (h0 + h1)
    if np.sign(d) != np.sign(m0):
        return 0.0
    if np.sign(m0) != np.sign(m1) and abs(d) > 3 * abs(m0):
        return 3 * m0
    return d


def pchip_slopes(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The slopes of the PCHIP interpolant of (x, y) at its points (scipy.interpolate.
    PchipInterpolator's: zero where the secants change sign or one is zero, else their weighted
    harmonic mean), computed in blocks of CSV_BLOCK_ROWS (memory: the result, 8 B per point)."""
    n = x.size
    out = np.empty(n)
    hk0, mk0 = x[1] - x[0], (y[1] - y[0]) / (x[1] - x[0])
    if n == 2:
        out[:] = mk0
        return out
    for a in range(1, n - 1, CSV_BLOCK_ROWS):          # interior points a .. b-1
        b = min(a + CSV_BLOCK_ROWS, n - 1)
        hk = np.diff(x[a - 1:b + 1])
        mk = np.diff(y[a - 1:b + 1]) / hk
        keep = (np.sign(mk[1:]) == np.sign(mk[:-1])) & (mk[1:] != 0) & (mk[:-1] != 0)
        w1, w2 = 2 * hk[1:] + hk[:-1], hk[1:] + 2 * hk[:-1]
        with np.errstate(divide="ignore", invalid="ignore"):
            whmean = (w1 / mk[:-1] + w2 / mk[1:]) / (w1 + w2)
            out[a:b] = np.where(keep, 1.0 / whmean, 0.0)
    h1, m1 = x[2] - x[1], (y[2] - y[1]) / (x[2] - x[1])
    out[0] = _end_slope(hk0, h1, mk0, m1)
    hl, ml = x[-1] - x[-2], (y[-1] - y[-2]) / (x[-1] - x[-2])
    hp, mp = x[-2] - x[-3], (y[-2] - y[-3]) / (x[-2] - x[-3])
    out[-1] = _end_slope(hl, hp, ml, mp)
    return out


class MeasuredRoad(Road):
    """A measured profile (distance m, elevation m) resampled by a monotone cubic
    (PCHIP) interpolant; before the first and after the last point the
    elevation is held.

    The interpolant is scipy's PchipInterpolator's (Fritsch-Butland slopes, Moler's end
    slopes), written out here (``pchip_slopes``, ``_hermite``) so that a long profile costs
    24 B per row held and about as much while it is built: scipy's object holds 40 B per row and
    needs 96 B per row of temporaries to build (a 400 MB CSV peaked at 2.8 GB);
    tests/test_road.py checks the two agree to 1e-12."""

    name = "csv"

    def __init__(self, distance, elevation, name: str = "csv"):
        d = np.asarray(distance, dtype=float)
        z = np.asarray(elevation, dtype=float)
        if d.size < 2:
            raise RoadError("a measured profile needs at least 2 points (distance, elevation)")
        if not np.all(np.isfinite(d)) or not np.all(np.isfinite(z)):
            raise RoadError(f"road {name}: the measured profile has non-finite values")
        big = np.flatnonzero(np.abs(z) > MAX_ELEVATION)
        if big.size:
            raise RoadError(f"road {name}: elevation {z[big[0]]:g} m at distance {d[big[0]]:g} m is out of "
                            f"range: a road's elevation must be within +-{MAX_ELEVATION:g} m (metres, not mm?)")
        if np.any(np.diff(d) <= 0):
            raise RoadError("the measured profile's distances must increase strictly")
        if np.ptp(z) == 0:
            raise RoadError(f"road {name}: the measured profile is flat (every elevation {z[0]:g} m): "
                            "it would not excite the truck")
        self.name = name
        self._spacing = float(np.median(np.diff(d)))
        self._d, self._z = d, z
        self._m = pchip_slopes(d, z)
        self._d0, self._d1 = d[0], d[-1]
        self._z0, self._z1 = z[0], z[-1]

    def elevation(self, x):
        x = np.asarray(x, dtype=float)
        z = self._hermite(np.clip(x, self._d0, self._d1), 0)
        return np.where(x < self._d0, self._z0, np.where(x > self._d1, self._z1, z))

    def slope(self, x):
        x = np.asarray(x, dtype=float)
        s = self._hermite(np.clip(x, self._d0, self._d1), 1)
        return np.where((x < self._d0) | (x > self._d1), 0.0, s)

    def _hermite(self, x: np.ndarray, nu: int) -> np.ndarray:
        """The cubic Hermite interpolant (nu = 0) or its slope (nu = 1) at x within the profile,
        in blocks of CSV_BLOCK_ROWS points (its temporaries do not grow with a run's length)."""
        d, z, m = self._d, self._z, self._m
        flat = x.ravel()
        out = np.empty(flat.shape)
        for a in range(0, flat.size, CSV_BLOCK_ROWS):
            xb = flat[a:a + CSV_BLOCK_ROWS]
            i = np.clip(np.searchsorted(d, xb, side="right") - 1, 0, d.size - 2)
            h = d[i + 1] - d[i]
            t = (xb - d[i]) / h
            z0, z1, m0, m1 = z[i], z[i + 1], m[i] * h, m[i + 1] * h
            if nu == 0:     # h00 z0 + h10 h m0 + h01 z1 + h11 h m1
                out[a:a + xb.size] = z0 + t * (m0 + t * (3 * (z1 - z0) - 2 * m0 - m1 + t * (2 * (z0 - z1) + m0 + m1)))
            else:
                out[a:a + xb.size] = (m0 + t * (2 * (3 * (z1 - z0) - 2 * m0 - m1) + 3 * t * (2 * (z0 - z1) + m0 + m1))
                                      ) / h
        return out.reshape(x.shape)

    def support(self):
        return self._d0, self._d1

    def shortest_period(self, speed):
        return 2 * self._spacing / speed            # the profile's own sampling (Nyquist)

    def exact_content(self):
        return False

    @classmethod
    def from_csv(cls, path) -> "MeasuredRoad":
        path = Path(path)
        regular_file(path, "road CSV")           # a FIFO or a device would block
        try:
            rows = csv_rows(path)                 # the first pass: the columns are made once, at their size
            with path.open(newline="", encoding="utf-8-sig") as fh:   # -sig: a byte-order mark is not data
                d, z = cls._read_rows(fh, path, rows)
        except UnicodeDecodeError as exc:
            raise RoadError(f"road CSV {path}: not UTF-8 text (byte {exc.start})") from None
        except OSError as exc:
            raise RoadError(f"road CSV {path}: cannot read it: {exc.strerror or exc}") from None
        if not d.size:
            raise RoadError(f"road CSV {path} " + ("is empty" if not rows else "has no data rows (only a header, "
                            "comments or blank lines)") + ": expected rows of 'distance_m, elevation_m'")
        try:
            return cls(d, z, name=f"csv:{path.name}")
        except RoadError as exc:
            msg = str(exc).replace(f"road csv:{path.name}: ", "")
            raise RoadError(f"road CSV {path}: {msg}") from None

    @staticmethod
    def _read_rows(fh, path, rows: int):
        """(distance, elevation) arrays, parsed by numpy's C parser in blocks of lines into two
        columns of ``rows`` (the file's line count, an upper bound of its data rows) made before
        reading: memory 16 B per row and one block, no concatenation.  A block that does not parse
        is read again row by row for a message with its line number.  numpy's warnings (a block
        of comments only) are not printed: an empty profile is said by the caller."""
        import itertools
        import warnings
        d, z = np.empty(rows), np.empty(rows)
        n, line0, first = 0, 0, True
        while True:
            lines = list(itertools.islice(fh, CSV_BLOCK_ROWS))
            if not lines:
                break
            if first:                    # only the first data line may be a header
                k = next((i for i, ln in enumerate(lines) if ln.strip() and not ln.lstrip().startswith("#")), None)
                if k is not None:
                    first = False
                    try:
                        [float(v) for v in next(csv.reader([lines[k]]))[:2]]
                    except ValueError:
                        lines[k] = "\n"
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")          # "input contained no data"
                    block = np.loadtxt(lines, delimiter=",", comments="#", ndmin=2, quotechar='"')
                if not block.size:                      # comments and blank lines only
                    block = block.reshape(0, 2)
                elif block.shape[1] != 2:               # a third column would be dropped without a word
                    raise ValueError("not two columns")
            except ValueError:
                MeasuredRoad._row_error(lines, line0, path)
                raise
            if n + len(block) > rows:    # the file grew since it was counted: a longer column
                d, z = np.resize(d, n + len(block)), np.resize(z, n + len(block))
            d[n:n + len(block)], z[n:n + len(block)] = block[:, 0], block[:, 1]
            n += len(block)
            line0 += len(lines)
        return d[:n], z[:n]

    @staticmethod
    def _row_error(lines, line0, path):
        for k, row in enumerate(csv.reader(lines)):
            if not row or row[0].strip().startswith("#"):
                continue
            try:
                float(row[0]), float(row[1])
                if len(row) != 2:
                    raise ValueError("not two values")
            except (ValueError, IndexError):
                raise RoadError(f"road CSV {path}, line {line0 + k + 1}: expected 'distance, elevation' "
                                f"numbers, got {row!r}") from None
        raise RoadError(f"road CSV {path}, lines {line0 + 1}..{line0 + len(lines)}: expected rows of "
                        "'distance, elevation' numbers")


# ---------------------------------------------------------------------------
# Road from a command-line spec
# ---------------------------------------------------------------------------

ROAD_SPEC_HELP = ("paper | iso8608:A..H | csv:PATH | bump:height=0.05,length=0.5,at=20 | "
                  "pothole:depth=0.05,length=0.5,at=20 | step:height=0.02,at=20 | "
                  "sweep:amplitude=0.005,f0=0.5,f1=20,length=1000")


# The road by numbers, for hosts that drop String parameters (OMSimulator's SSP import): road_id k > 0 is
# ROAD_KINDS[k - 1]; an event's numbers are the event_* / sweep_* parameters (EVENT_SPEC: which is which).
# Not encodable: csv:PATH (a file; use the String road or feed TruckCab from a table).
ROAD_KINDS = ("paper",) + tuple(f"iso8608:{c}" for c in "ABCDEFGH") + ("bump", "pothole", "step", "sweep")
EVENT_SPEC = {"bump": (("height", "event_size"), ("length", "event_length"), ("at", "event_at")),
              "pothole": (("depth", "event_size"), ("length", "event_length"), ("at", "event_at")),
              "step": (("height", "event_size"), ("at", "event_at")),
              "sweep": (("amplitude", "event_size"), ("f0", "sweep_f0"), ("f1", "sweep_f1"),
                        ("length", "event_length"), ("at", "event_at"))}
# name: (start, unit, min, max, description); the starts are the bump's (and the sweep's f0, f1) defaults
EVENT_PARAMS = {
    "event_size": (0.05, "m", -1.0, 1.0, "road_id's event: bump height, pothole depth, step height or sweep "
                   "amplitude"),
    "event_length": (0.5, "m", 0.0, 1e9, "road_id's event: bump or pothole length, or sweep length"),
    "event_at": (20.0, "m", 0.0, 1e9, "road_id's event: where it starts along the road (the front axle starts "
                 "at 0)"),
    "sweep_f0": (0.5, "Hz", 0.0, 1e4, "road_id's sweep: start frequency at the run's speed"),
    "sweep_f1": (20.0, "Hz", 0.0, 1e4, "road_id's sweep: end frequency at the run's speed"),
}


def road_by_number(road_id: int, event: Mapping[str, float]) -> str:
    """The road spec road_id and the event parameters (a dict) choose (road_id >= 1)."""
    kind = ROAD_KINDS[road_id - 1]
    if kind not in EVENT_SPEC:
        return kind
    return f"{kind}:" + ",".join(f"{key}={event[name]!r}" for key, name in EVENT_SPEC[kind])


def road_numbers(spec: str) -> Optional[Dict[str, float]]:
    """road_id and the event parameters that choose the road ``spec`` (RoadProfile's numbers; every
    event field explicit, its default where the spec leaves it out), None for csv:PATH (no number).
    road_from_spec refuses a bad spec (RoadError)."""
    kind = spec.partition(":")[0].strip().lower()
    if kind == "csv":
        return None
    road = road_from_spec(spec, 80 / 3.6)
    if kind in ("paper", "iso8608"):
        return {"road_id": ROAD_KINDS.index(road.name) + 1}
    fields = {key: getattr(road, key) for key in ("height", "length", "at", "amplitude", "f0", "f1")
              if hasattr(road, key)}
    if kind == "pothole":
        fields["depth"] = -fields.pop("height")
    return {"road_id": ROAD_KINDS.index(kind) + 1, **{name: float(fields[key]) for key, name in EVENT_SPEC[kind]}}


def band_for(speed: float, f_min: float = 0.1, f_max: float = 40.0) -> Tuple[float, float]:
    """Spatial band (c/m) that gives temporal frequencies f_min..f_max Hz at speed."""
    _check_speed(speed)
    return f_min / speed, f_max / speed


def _kv(text: str, allowed: Sequence[str], what: str) -> Dict[str, float]:
    out = {}
    for item in filter(None, text.split(",")):
        key, sep, val = item.partition("=")
        key = key.strip()
        if not sep or key not in allowed:
            raise RoadError(f"road {what}: unknown option {item!r}; allowed: {', '.join(allowed)}")
        if key in out:
            raise RoadError(f"road {what}: {key} is given twice")
        try:
            out[key] = float(val)
        except ValueError:
            raise RoadError(f"road {what}: {key} = {val!r} is not a number") from None
        if not math.isfinite(out[key]):
            raise RoadError(f"road {what}: {key} = {val.strip()} is not finite")
    return out


def _in_range(what: str, key: str, value: float, lo: float, hi: float, lo_open: bool = False) -> None:
    ok = math.isfinite(value) and (value > lo if lo_open else value >= lo) and value <= hi
    if not ok:
        raise RoadError(f"road {what}: {key} = {value!r} is out of range: must be "
                        f"{'>' if lo_open else '>='} {lo:g} and <= {hi:g}")


def road_from_spec(spec: str, speed: float, seed: int = 0, f_band: Tuple[float, float] = (0.1, 40.0)) -> Road:
    """Build a road from a spec string (see ROAD_SPEC_HELP)."""
    _check_speed(speed)
    kind, _, rest = spec.partition(":")
    kind = kind.strip().lower()
    n_min, n_max = band_for(speed, *f_band)
    if kind == "paper":
        if rest.strip():
            raise RoadError(f"road {spec!r}: paper takes no options (use --road paper)")
        return RandomRoad(paper_psd, n_min, n_max, seed, name="paper")
    if kind == "iso8608":
        cls = rest.strip().upper()
        if cls not in ISO8608_GD0:
            raise RoadError(f"road class {rest!r} is unknown: use iso8608:A .. iso8608:H")
        return RandomRoad(ISO8608PSD(cls), n_min, n_max, seed, name=f"iso8608:{cls}")
    if kind == "csv":
        if not rest:
            raise RoadError("road csv: give a path, csv:PATH")
        return MeasuredRoad.from_csv(rest)
    if kind == "bump":
        return Bump(**_kv(rest, ("height", "length", "at"), "bump"))
    if kind == "pothole":
        kw = _kv(rest, ("depth", "length", "at"), "pothole")
        return Bump(height=-kw.pop("depth", 0.05), name="pothole", **kw)
    if kind == "step":
        return Step(**_kv(rest, ("height", "at"), "step"))
    if kind == "sweep":
        return SineSweep(speed=speed, **_kv(rest, ("amplitude", "f0", "f1", "length", "at"), "sweep"))
    raise RoadError(f"road {spec!r} is unknown: use {ROAD_SPEC_HELP}")
