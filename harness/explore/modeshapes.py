"""Mode shapes of the planar truck drawn as the deformed vehicle (`truckcab modes --plot`, the explore page).

The modes are tm.damped_modes' (the same list `truckcab modes` prints); this module adds
each mode's shape (the eigenvector's displacement part, phase-rotated to be real) and a side
view of the tractor, semitrailer, cab and the four axles with that shape added.  Drawing
coordinates: x forward from the tractor CG, z up from the road, m; the bodies sit at nominal
heights (tractor CG 1.2 m, axle centres 0.5 m) and the geometry parameters place the rest.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, List, Tuple

import numpy as np

from fmu_src import truckcab_model as tm

TRACTOR_CG_Z = 1.2          # drawing only: the model has no static heights
AXLE_Z = 0.5
AMPLITUDE = 0.45            # largest drawn displacement of a shape, m


@dataclass
class ModeShape:
    mode: tm.Mode            # frequency, damping ratio, dominant motion (as `truckcab modes`)
    shape: np.ndarray        # (9,) real displacement shape over tm.COORDINATES, largest entry 1


def mode_shapes(model: tm.TruckModel, include_internal: bool = False) -> List[ModeShape]:
    """tm.damped_modes(model) with their shapes, in the same order (the same eig of A and the
    same selection: one of each complex pair, real poles once).  Pure internal-state poles of
    EIC/ECD mounts have no body motion and are left out unless include_internal."""
    modes = tm.damped_modes(model)
    lam, vec = np.linalg.eig(model.A)
    out = []
    j = 0
    for i in np.argsort(np.abs(lam)):
        if lam[i].imag < -1e-9:
            continue
        m = modes[j]
        j += 1
        if not math.isclose(abs(lam[i]) / (2 * math.pi), m.frequency_hz, rel_tol=1e-9, abs_tol=1e-12):
            raise RuntimeError("mode order differs from truckcab_model.damped_modes")
        q = vec[:tm.N_Q, i]
        if np.linalg.norm(q) < 1e-12:
            if include_internal:
                out.append(ModeShape(m, np.zeros(tm.N_Q)))
            continue
        k = int(np.argmax(np.abs(q)))
        q = q * np.exp(-1j * np.angle(q[k]))          # the largest entry real: a standing shape
        out.append(ModeShape(m, np.real(q) / np.abs(q[k])))
    return out


def outline(params, shape: np.ndarray, amplitude: float = AMPLITUDE) -> Dict[str, Tuple[np.ndarray, np.ndarray]]:
    """Polylines {name: (x (n,), z (n,))} of the truck with ``shape`` (9,) added, scaled so that
    its largest point displacement is ``amplitude`` m (shape 0: the undeformed truck).
    Names: tractor, semitrailer, cab, axle1..axle4, suspension1..4, mount_front, mount_rear."""
    p = {**tm.DEFAULTS, **dict(params)}
    bodies = tm.build_bodies(p)
    zt = TRACTOR_CG_Z
    kp_x = -p["b1"]
    kp_z = zt + p["h1"]
    s_x, s_z = kp_x - p["b4"], kp_z + p["h2"]            # semitrailer CG
    cab_x, cab_z = p["b5"], zt + p["h_mount"] + p["h3"]  # cab CG
    mount_z = zt + p["h_mount"]
    axle_x = [p["b2"], -p["b8"], s_x - p["b3"], s_x - p["b3"] - p["b9"]]
    # (body, x, z) of each drawn point; displacements from the body's rows at (a, h) from its CG
    ref = {"tractor": (0.0, zt), "semitrailer": (s_x, s_z), "cab": (cab_x, cab_z)}
    shapes = {
        "tractor": [("tractor", x, z) for x, z in ((p["b2"] + 0.6, zt), (kp_x - 0.3, zt), (kp_x - 0.3, kp_z),
                                                    (p["b2"] + 0.6, kp_z))],
        "semitrailer": [("semitrailer", x, z) for x, z in ((kp_x + 0.8, kp_z + 0.05),
                                                            (axle_x[3] - 1.2, kp_z + 0.05),
                                                            (axle_x[3] - 1.2, kp_z + 2.6), (kp_x + 0.8, kp_z + 2.6))],
        "cab": [("cab", x, z) for x, z in ((cab_x - p["b7"] - 0.15, mount_z), (cab_x + p["b6"] + 0.35, mount_z),
                                            (cab_x + p["b6"] + 0.35, mount_z + 2 * p["h3"]),
                                            (cab_x - p["b7"] - 0.15, mount_z + 2 * p["h3"]))],
    }
    above = [("tractor", axle_x[0], zt), ("tractor", axle_x[1], zt),
             ("semitrailer", axle_x[2], kp_z + 0.05), ("semitrailer", axle_x[3], kp_z + 0.05)]
    mounts = [(cab_x + p["b6"], -p["b6"]), (cab_x - p["b7"], p["b7"])]

    def disp(body, x, z):
        b = bodies[body]
        x0, z0 = ref[body] if body in ref else (x, AXLE_Z)
        a, h = x - x0, z - z0
        return float(b.point_x(h) @ shape), float(b.point_z(a) @ shape)

    raw = {}
    for name, pts in shapes.items():
        raw[name] = [(x, z, *disp(b, x, z)) for b, x, z in pts + pts[:1]]
    for i in range(4):
        b = bodies[f"axle{i + 1}"]
        dz = float(b.z @ shape)
        t = np.linspace(0, 2 * math.pi, 25)
        raw[f"axle{i + 1}"] = [(axle_x[i] + 0.45 * math.cos(a), AXLE_Z + 0.45 * math.sin(a), 0.0, dz) for a in t]
        body, xb, zb = above[i]
        raw[f"suspension{i + 1}"] = [(axle_x[i], AXLE_Z, 0.0, dz), (xb, zb, *disp(body, xb, zb))]
    for name, (x, _) in zip(("mount_front", "mount_rear"), mounts):
        raw[name] = [(x, mount_z - 0.25, *disp("tractor", x, mount_z - 0.25)), (x, mount_z, *disp("cab", x, mount_z))]
    big = max((math.hypot(dx, dz) for pts in raw.values() for _, _, dx, dz in pts), default=0.0)
    s = amplitude / big if big > 0 else 0.0
    return {n: (np.array([x + s * dx for x, _, dx, _ in pts]), np.array([z + s * dz for _, z, _, dz in pts]))
            for n, pts in raw.items()}


def plot_strip(model: tm.TruckModel, path, title: str = "") -> Path:
    """A PNG strip: one panel per mode (mode_shapes), the deformed truck over the undeformed one
    (grey), titled with frequency, damping ratio and dominant motion."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    shapes = mode_shapes(model)
    n = len(shapes)
    cols = 3
    rows = max(1, math.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 2.2 * rows), squeeze=False)
    rest = outline(model.params, np.zeros(tm.N_Q))
    for ax, ms in zip(axes.ravel(), shapes):
        for x, z in rest.values():
            ax.plot(x, z, color="0.8", lw=0.8)
        for name, (x, z) in outline(model.params, ms.shape).items():
            ax.plot(x, z, color="C3" if name == "cab" else "C0", lw=1.2)
        m = ms.mode
        ax.set_title(f"{m.frequency_hz:.2f} Hz, zeta {m.damping_ratio:.2f}: {m.label} ({m.energy_share:.0%})",
                     fontsize=9)
        ax.set_aspect("equal")
        ax.axhline(0.0, color="0.5", lw=0.6)
        ax.set_axis_off()
    for ax in axes.ravel()[n:]:
        ax.set_axis_off()
    fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
