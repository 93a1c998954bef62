"""The controller's model from its YAML: modes (ZOH for continuous time), weights, bounds,
switching and the signal labels. Every error names the file, the key path and the line."""

from __future__ import annotations

from typing import Any

import numpy as np

from hftpc_bench.errors import DimensionError
from hftpc_bench.model.records import (
    Bounds,
    ControllerModel,
    Membership,
    Mode,
    RegionRule,
    SchedulePhase,
    SignalLabels,
    Switching,
    Vertex,
    frozen_array,
)
from hftpc_bench.model.systems import zoh
from hftpc_bench.spec.schema import (
    MATRIX_HINT,
    MAX_ENTRY,
    BoundsIn,
    MembershipIn,
    ModeIn,
    ModelIn,
    SwitchingIn,
    VertexIn,
)
from hftpc_bench.spec.yaml_source import SourceDoc


def norm(x: np.ndarray) -> float:
    """Euclidean norm without overflow warnings for huge entries."""
    big = float(np.abs(x).max()) if x.size else 0.0
    return 0.0 if big == 0.0 else big * float(np.linalg.norm(x / big))


def as_array(doc: SourceDoc, value: Any, path: tuple, what: str) -> np.ndarray:
    try:
        return np.array(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise doc.error(f"{what}: expected {MATRIX_HINT} (rows of equal length)", path,
                        DimensionError) from None


def finite_matrix(doc: SourceDoc, value: Any, path: tuple, shape: tuple[int, int] | None = None,
                   what: str = "matrix") -> np.ndarray:
    arr = as_array(doc, value, path, what)
    if arr.ndim == 0:
        arr = arr.reshape(1, 1)
    elif arr.ndim == 1:
        arr = arr.reshape(1, -1) if shape is None or shape[0] == 1 else arr.reshape(-1, 1)
    if arr.ndim != 2:
        raise doc.error(f"{what} must be a list of rows", path, DimensionError)
    if not np.all(np.isfinite(arr)):
        raise doc.error(f"{what} has non-finite entries (nan/inf)", path)
    if arr.size and float(np.abs(arr).max()) > MAX_ENTRY:
        raise doc.error(f"{what} has an entry of magnitude {float(np.abs(arr).max()):.3g}; "
                        f"entries beyond {MAX_ENTRY:.0e} overflow the design computations "
                        "(rescale the units)", path)
    if shape is not None and arr.shape != shape:
        raise doc.error(f"incompatible dimensions of {what}; expected {shape} but found "
                        f"{arr.shape}", path, DimensionError)
    return arr


def vector(doc: SourceDoc, value: Any, path: tuple, size: int, what: str,
            allow_inf: bool = False) -> np.ndarray:
    arr = as_array(doc, value, path, what).ravel()
    if arr.size == 1 and size != 1:
        arr = np.full(size, arr[0])
    if arr.size != size:
        raise doc.error(f"{what} must have {size} entries, found {arr.size}", path,
                        DimensionError)
    if np.any(np.isnan(arr)) or (not allow_inf and not np.all(np.isfinite(arr))):
        raise doc.error(f"{what} has non-finite entries", path)
    return arr


def square_weight(doc: SourceDoc, value: Any, path: tuple, size: int, name: str,
                   definite: bool) -> np.ndarray:
    arr = as_array(doc, value, path, name)
    if arr.ndim == 0 or (arr.ndim == 1 and arr.size == 1):
        arr = float(arr.ravel()[0]) * np.eye(size)
    elif arr.ndim == 1 and arr.size == size:
        arr = np.diag(arr)
    arr = finite_matrix(doc, arr, path, (size, size), name)
    if not np.allclose(arr, arr.T, atol=1e-10 * max(1.0, np.abs(arr).max())):
        raise doc.error(f"{name} must be symmetric", path)
    eig = np.linalg.eigvalsh(arr)
    if definite and eig.min() <= 0:
        raise doc.error(f"{name} must be positive definite (smallest eigenvalue {eig.min():.3g})",
                        path)
    if not definite and eig.min() < -1e-12 * max(1.0, abs(eig).max()):
        raise doc.error(f"{name} must be positive semidefinite (smallest eigenvalue "
                        f"{eig.min():.3g})", path)
    return arr


def build_mode(doc: SourceDoc, spec: ModeIn, path: tuple, i: int, time: str, Ts: float,
                dims: tuple[int, int, int] | None) -> Mode:
    A = finite_matrix(doc, spec.A, path + ("A",), None, "A")
    n = A.shape[0]
    if A.shape != (n, n):
        raise doc.error(f"A must be square; found {A.shape}", path + ("A",), DimensionError)
    if dims is not None and n != dims[0]:
        raise doc.error(f"mode {i} has {n} states but mode 0 has {dims[0]}", path + ("A",),
                        DimensionError)
    B = finite_matrix(doc, spec.B, path + ("B",), None, "B")
    if B.ndim == 2 and B.shape[0] == 1 and n != 1:
        B = B.reshape(-1, 1)
    if B.shape[0] != n:
        raise doc.error(f"incompatible dimensions of B; expected ({n}, m) but found {B.shape}",
                        path + ("B",), DimensionError)
    m = B.shape[1]
    C = finite_matrix(doc, spec.C, path + ("C",), None, "C")
    if C.shape[1] != n:
        raise doc.error(f"incompatible dimensions of C; expected (p, {n}) but found {C.shape}",
                        path + ("C",), DimensionError)
    p = C.shape[0]
    if dims is not None and (m, p) != dims[1:]:
        raise doc.error(f"mode {i} has {m} inputs and {p} outputs; mode 0 has {dims[1]} and "
                        f"{dims[2]}", path, DimensionError)
    Ad = (np.zeros((n, n)) if spec.Ad is None
          else finite_matrix(doc, spec.Ad, path + ("Ad",), (n, n), "Ad"))
    E = B.copy() if spec.E is None else finite_matrix(doc, spec.E, path + ("E",), None, "E")
    if E.shape != (n, m):
        raise doc.error(f"incompatible dimensions of E; expected ({n}, {m}) (actuator fault "
                        f"distribution) but found {E.shape}", path + ("E",), DimensionError)
    c = np.zeros(n) if spec.c is None else vector(doc, spec.c, path + ("c",), n, "c")
    verts_in = spec.vertices or [VertexIn()]
    raw_vertices = []
    for j, v in enumerate(verts_in):
        vp = path + ("vertices", j)
        Av = A if v.A is None else finite_matrix(doc, v.A, vp + ("A",), (n, n), "vertex A")
        Bv = B if v.B is None else finite_matrix(doc, np.array(v.B, float).reshape(n, -1)
                                                  if np.size(v.B) == n * m else v.B,
                                                  vp + ("B",), (n, m), "vertex B")
        Adv = Ad if v.Ad is None else finite_matrix(doc, v.Ad, vp + ("Ad",), (n, n),
                                                     "vertex Ad")
        raw_vertices.append((Av, Bv, Adv))
    if time == "continuous":
        # the delayed state x(t - d Ts) is held over a sample like an input (that is what the
        # plants do), so Ad is discretised exactly as an input matrix
        with np.errstate(over="ignore", invalid="ignore"):  # overflow is checked below
            A_d, B_d, c_d = zoh(A, B, Ts, c)
            _, E_d, _ = zoh(A, E, Ts)
            _, Ad_d, _ = zoh(A, Ad, Ts)
            verts = []
            for Av, Bv, Adv in raw_vertices:
                Avd, Bvd, _ = zoh(Av, Bv, Ts)
                _, Advd, _ = zoh(Av, Adv, Ts)
                verts.append(Vertex(frozen_array(Avd), frozen_array(Bvd), frozen_array(Advd)))
        A, B, E, c, Ad = A_d, B_d, E_d, c_d, Ad_d
        mats = [A, B, E, c, Ad] + [np.asarray(x) for v in verts for x in (v.A, v.B, v.Ad)]
        if not all(np.all(np.isfinite(x)) for x in mats):
            raise doc.error(f"the zero-order-hold discretisation at Ts = {Ts:g} s overflows "
                            "(entries too large for this sample time)", path + ("A",))
    else:
        verts = [Vertex(frozen_array(a), frozen_array(b), frozen_array(d))
                 for a, b, d in raw_vertices]
    return Mode(spec.name or f"mode{i + 1}", frozen_array(A), frozen_array(B), frozen_array(C),
                frozen_array(Ad), frozen_array(E), frozen_array(c), tuple(verts))


def build_modes(doc, specs, path, time, Ts) -> tuple[Mode, ...]:
    modes: list[Mode] = []
    for i, spec in enumerate(specs):
        dims = (modes[0].n, modes[0].m, modes[0].p) if modes else None
        modes.append(build_mode(doc, spec, path + (i,), i, time, Ts, dims))
    return tuple(modes)


def membership_of(spec: MembershipIn) -> Membership:
    return Membership(spec.shape, float(spec.center), float(spec.slope), float(spec.width),
                      float(spec.left), float(spec.right))


def build_switching(doc, sw: SwitchingIn, n_modes: int, n: int, p: int) -> Switching:
    base = ("model", "switching")
    sig_dim = n if sw.signal == "x" else p

    def check_mode(mode: int, path: tuple) -> None:
        if mode >= n_modes:
            raise doc.error(f"mode {mode} does not exist (the model has {n_modes} modes, "
                            f"numbered from 0)", path)

    check_mode(sw.default_mode, base + ("default_mode",))
    regions = []
    for i, r in enumerate(sw.regions):
        rp = base + ("regions", i)
        check_mode(r.mode, rp + ("mode",))
        if r.a is not None:
            a = vector(doc, r.a, rp + ("a",), sig_dim, "region normal a")
            b = float(r.b)
        elif r.index is not None and r.op is not None and r.value is not None:
            if r.index >= sig_dim:
                raise doc.error(f"index {r.index} out of range for signal '{sw.signal}' of size "
                                f"{sig_dim}", rp + ("index",))
            a = np.zeros(sig_dim)
            sign = 1.0 if r.op in ("<=", "<") else -1.0
            a[r.index] = sign
            b = sign * float(r.value)
        else:
            raise doc.error("a region needs either 'a' and 'b' (a . s <= b) or 'index', 'op' and "
                            "'value'", rp)
        regions.append(RegionRule(r.mode, frozen_array(a), b))
    for i, ph in enumerate(sw.schedule):
        check_mode(ph.mode, base + ("schedule", i, "mode"))
    if sw.kind == "regions" and not regions:
        raise doc.error("switching kind 'regions' needs at least one region", base + ("regions",))
    if sw.kind == "schedule" and not sw.schedule:
        raise doc.error("switching kind 'schedule' needs phases", base + ("schedule",))
    for i, mb in enumerate(sw.memberships):
        if mb.shape == "gaussian" and not mb.width > 0:
            raise doc.error(f"a gaussian membership needs width > 0 (got {mb.width:g})",
                            base + ("memberships", i, "width"))
        if mb.shape == "triangle" and not mb.left <= mb.center <= mb.right:
            raise doc.error("a triangle membership needs left <= center <= right",
                            base + ("memberships", i))
    mems = tuple(membership_of(m) for m in sw.memberships)
    if sw.kind == "fuzzy":
        if len(mems) != n_modes:
            raise doc.error(f"fuzzy switching needs one membership per mode ({n_modes}), found "
                            f"{len(mems)}", base + ("memberships",))
        if sw.premise_index >= n:
            raise doc.error(f"premise_index {sw.premise_index} out of range for {n} states",
                            base + ("premise_index",))
        from hftpc_bench.model.switching import membership_values

        grid = np.linspace(-10, 10, 2001)
        vals = np.array([membership_values(mems, z) for z in grid])
        if np.any(vals < -1e-9) or np.max(np.abs(vals.sum(axis=1) - 1.0)) > 1e-6:
            worst = float(grid[np.argmax(np.abs(vals.sum(axis=1) - 1.0))])
            raise doc.error(f"memberships must be >= 0 and sum to one (they do not at "
                            f"z = {worst:.3g}); use shape 'complement' for the last rule",
                            base + ("memberships",))
    if sw.kind == "single" and n_modes > 1:
        raise doc.error(f"the model has {n_modes} modes but switching kind is 'single'; choose "
                        "'regions', 'schedule' or 'fuzzy'", base + ("kind",))
    return Switching(sw.kind, sw.signal, tuple(regions), sw.default_mode,
                     tuple(SchedulePhase(ph.mode, ph.duration) for ph in sw.schedule),
                     sw.repeat, sw.premise_index, mems)


def bounds_of(doc, b: BoundsIn, m: int, p: int) -> Bounds:
    base = ("model", "bounds")

    def vec(v, key, size, default):
        if v is None:
            return np.full(size, default)
        return vector(doc, v, base + (key,), size, key, allow_inf=True)

    u_max = vec(b.u_max, "u_max", m, np.inf)
    u_min = vec(b.u_min, "u_min", m, -np.inf) if b.u_min is not None else -u_max
    y_max = vec(b.y_max, "y_max", p, np.inf)
    y_min = vec(b.y_min, "y_min", p, -np.inf) if b.y_min is not None else -y_max
    for lo, hi, key in ((u_min, u_max, "u_min"), (y_min, y_max, "y_min")):
        if np.any(hi == -np.inf) or np.any(lo == np.inf):  # no value lies within
            bad = key.replace("min", "max") if np.any(hi == -np.inf) else key
            raise doc.error(f"a bound of {'-inf' if bad.endswith('max') else 'inf'} admits no "
                            f"value (an upper bound must be > -inf, a lower one < inf)",
                            base + (bad,))
        if np.any(lo > hi):
            raise doc.error(f"bounds with min > max ({lo.tolist()} > {hi.tolist()})",
                            base + (key,))
    return Bounds(*(frozen_array(v) for v in (u_min, u_max, y_min, y_max)))




def labels_of(doc: SourceDoc, mi: ModelIn, model: ControllerModel) -> SignalLabels:
    """model.names / model.units: one entry per state, input and output when given."""
    sizes = {"states": model.n, "inputs": model.m, "outputs": model.p}
    out: dict[str, dict[str, tuple[str, ...]]] = {"names": {}, "units": {}}
    for key in ("names", "units"):
        given = getattr(mi, key)
        for kind, size in sizes.items():
            vals = getattr(given, kind)
            if vals is None:
                continue
            if len(vals) != size:
                raise doc.error(f"{len(vals)} {key} for {size} {kind}; give one per "
                                f"{kind[:-1]}", ("model", key, kind), DimensionError)
            out[key][kind] = tuple(str(v) for v in vals)
    return SignalLabels(**out)


def without_labels(data: Any) -> Any:
    """The document without model.names / model.units: labels change no result, so they do
    not change the content hash either."""
    if not isinstance(data, dict) or not isinstance(data.get("model"), dict):
        return data
    model = {k: v for k, v in data["model"].items() if k not in ("names", "units")}
    return {**data, "model": model}

