"""The Geometry Engine's lighting: OpenGL 1.x fixed-function lighting (GL 1.x specification, section
2.13.1), float32 in the order light_vertices documents; the light, material and light-model state."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from archsim.core import jit
from archsim.core.frozen import hashed_once
from archsim.core.jit import helper, kernel
from archsim.units.geometry_engine.transform import F32, _ONE, _ZERO, _as_matrix, transform, transform_normals


# The tuples _vec made, by id, with their length (held here, so an id is not reused while kept): a
# state's replace passes its unchanged vectors through _vec again (Light and Material re-check every
# field), and a tuple _vec made is already its answer.
_MADE: dict[int, tuple[tuple, int]] = {}
MADE_KEPT = 4096


def _vec(values, n: int, what: str) -> tuple:
    made = _MADE.get(id(values))
    if made is not None and made[0] is values and made[1] == n:
        return values
    # (each value rounded to float32 and widened back: one conversion of the array, not one per value)
    vals = tuple(np.asarray(values, dtype=np.float64).reshape(-1).astype(F32).tolist())
    if len(vals) != n:
        raise ValueError(f"{what}: expected {n} numbers, got {len(vals)}")
    if not all(math.isfinite(v) for v in vals):
        raise ValueError(f"{what}: numbers must be finite")
    if len(_MADE) >= MADE_KEPT:
        _MADE.clear()
    _MADE[id(vals)] = (vals, n)
    return vals


def _scalar(value, what: str) -> float:
    v = float(F32(value))
    if not math.isfinite(v):
        raise ValueError(f"{what}: must be finite")
    return v


@dataclass(frozen=True)
class Light:
    """One light's parameters (glLightfv), OpenGL's defaults for lights 1..7; Light.default(0) is light 0
    (white diffuse and specular). position (4) and spot_direction (3) are in EYE coordinates: the
    decoder transforms them by the modelview current at glLight (eye_light_position, eye_spot_direction).
    Values are stored as float32 numbers (Python floats that are exactly float32)."""

    __hash__ = hashed_once

    enabled: bool = False
    ambient: tuple = (0.0, 0.0, 0.0, 1.0)
    diffuse: tuple = (0.0, 0.0, 0.0, 1.0)
    specular: tuple = (0.0, 0.0, 0.0, 1.0)
    position: tuple = (0.0, 0.0, 1.0, 0.0)
    spot_direction: tuple = (0.0, 0.0, -1.0)
    spot_exponent: float = 0.0
    spot_cutoff: float = 180.0
    constant_attenuation: float = 1.0
    linear_attenuation: float = 0.0
    quadratic_attenuation: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "enabled", bool(self.enabled))
        for name, k in (("ambient", 4), ("diffuse", 4), ("specular", 4), ("position", 4), ("spot_direction", 3)):
            object.__setattr__(self, name, _vec(getattr(self, name), k, f"light {name}"))
        for name in ("spot_exponent", "spot_cutoff", "constant_attenuation", "linear_attenuation",
                     "quadratic_attenuation"):
            object.__setattr__(self, name, _scalar(getattr(self, name), f"light {name}"))
        if not 0.0 <= self.spot_exponent <= 128.0:
            raise ValueError(f"light spot_exponent must be in [0, 128], got {self.spot_exponent}")
        if not (0.0 <= self.spot_cutoff <= 90.0 or self.spot_cutoff == 180.0):
            raise ValueError(f"light spot_cutoff must be in [0, 90] or 180, got {self.spot_cutoff}")
        if min(self.constant_attenuation, self.linear_attenuation, self.quadratic_attenuation) < 0.0:
            raise ValueError("light attenuation factors must be >= 0")

    @classmethod
    def default(cls, index: int) -> Light:
        """OpenGL's initial state of light `index`: light 0 has white diffuse and specular."""
        if index == 0:
            return cls(diffuse=(1.0, 1.0, 1.0, 1.0), specular=(1.0, 1.0, 1.0, 1.0))
        return cls()

    @property
    def local(self) -> bool:
        """A positional light (w != 0): attenuated, direction computed per vertex."""
        return self.position[3] != 0.0


@dataclass(frozen=True)
class Material:
    """A material (glMaterialfv), OpenGL's defaults."""

    __hash__ = hashed_once

    ambient: tuple = (0.2, 0.2, 0.2, 1.0)
    diffuse: tuple = (0.8, 0.8, 0.8, 1.0)
    specular: tuple = (0.0, 0.0, 0.0, 1.0)
    emission: tuple = (0.0, 0.0, 0.0, 1.0)
    shininess: float = 0.0

    def __post_init__(self):
        for name in ("ambient", "diffuse", "specular", "emission"):
            object.__setattr__(self, name, _vec(getattr(self, name), 4, f"material {name}"))
        object.__setattr__(self, "shininess", _scalar(self.shininess, "material shininess"))
        if not 0.0 <= self.shininess <= 128.0:
            raise ValueError(f"material shininess must be in [0, 128], got {self.shininess}")


@dataclass(frozen=True)
class LightModel:
    """The light model (glLightModelfv), OpenGL's defaults."""

    __hash__ = hashed_once

    ambient: tuple = (0.2, 0.2, 0.2, 1.0)
    local_viewer: bool = False
    two_side: bool = False

    def __post_init__(self):
        object.__setattr__(self, "ambient", _vec(self.ambient, 4, "light model ambient"))
        object.__setattr__(self, "local_viewer", bool(self.local_viewer))
        object.__setattr__(self, "two_side", bool(self.two_side))


def eye_light_position(position4, modelview) -> tuple:
    """A light position as glLight stores it: transformed by the current modelview (transform above)."""
    p = np.asarray(_vec(position4, 4, "light position"), dtype=F32).reshape(1, 4)
    return tuple(float(c) for c in transform(modelview, p)[0])


def eye_spot_direction(dir3, modelview) -> tuple:
    """A spot direction as glLight stores it: transformed by the upper-left 3x3 of the current
    modelview (not its inverse transpose), out_i = (m[i,0]*x + m[i,1]*y) + m[i,2]*z."""
    m = _as_matrix(modelview, "eye_spot_direction")
    d = np.asarray(_vec(dir3, 3, "light spot_direction"), dtype=F32).reshape(1, 3)
    return tuple(float(c) for c in transform_normals(m[:3, :3], d)[0])


FLT_MAX = float(np.finfo(F32).max)


@helper
def _pow32(x, e):
    """x**e for x >= 0 in float64 (e float64), rounded once to float32 (see the module docstring); 0**0 = 1.
    A power beyond float32's range (a long normal and a high exponent) saturates at the largest
    float32 instead of becoming infinite, so that a zero factor (spot 0, specular colour 0) still
    gives 0 rather than NaN; the colour clamps to 1 as the exact result does. NaN stays NaN."""
    p = np.float64(x) ** e
    if p > FLT_MAX:
        return np.float32(FLT_MAX)
    return np.float32(p)


@helper
def _max0(x):
    """max(x, 0) as np.maximum takes it: NaN stays NaN, -0 stays -0."""
    if x < _ZERO:
        return _ZERO
    return x


@helper
def clamp01(c):
    """A float32 value clamped to [0, 1]; NaN (possible only from 0 * inf with a zero attenuation
    denominator) gives 0."""
    if c >= _ONE:
        return _ONE
    if c > _ZERO:
        return c
    return _ZERO


@helper
def _norm3(x, y, z):
    """_normalize3 of one float32 vector: each component over sqrt(dot3), zero-length stays zero."""
    s = np.sqrt((x * x + y * y) + z * z)
    if not s > _ZERO:  # (NaN too; and no division by zero: numba's would raise)
        return _ZERO, _ZERO, _ZERO
    return x / s, y / s, z / s


# A light as the lighting kernel takes it: one float32 row of LIGHT_ROWS (pack_lights).
(L_POS, L_SPOT_DIR, L_COS_CUT, L_SPOT_EXP, L_K0, L_K1, L_K2, L_LOCAL, L_SPOT, L_DIR, L_PPOS) = (
    0, 4, 7, 8, 9, 10, 11, 12, 13, 14, 17)
LIGHT_ROWS = 20
LIGHT_COLOURS = ("ambient", "diffuse", "specular")
MATERIAL_COLOURS = ("ambient", "diffuse", "specular", "emission")


@functools.lru_cache(maxsize=64)
def pack_lights(lights: tuple[Light, ...]) -> tuple[np.ndarray, np.ndarray]:
    """The lights' rows (n, LIGHT_ROWS) float32: position, the normalised spot direction, the
    cutoff's f32(cos(cutoff * pi / 180)), the spot exponent, the attenuation factors k0, k1, k2, flags
    local and spot (cutoff != 180), normalize(position.xyz) and position.xyz / position.w (a local
    light's); and their colours (n, 3, 4) float32, LIGHT_COLOURS. Cached per set of lights (a frame has
    a handful, and many small draw calls share one), so the arrays are shared: read them only."""
    rows = np.zeros((len(lights), LIGHT_ROWS), F32)
    colours = np.zeros((len(lights), 3, 4), F32)
    for i, lt in enumerate(lights):
        P = np.asarray(lt.position, F32)
        rows[i, L_POS:L_POS + 4] = P
        if lt.spot_cutoff != 180.0:
            rows[i, L_SPOT_DIR:L_SPOT_DIR + 3] = _norm3(*np.asarray(lt.spot_direction, F32))
            rows[i, L_COS_CUT] = F32(math.cos(lt.spot_cutoff * (math.pi / 180.0)))
            rows[i, L_SPOT] = 1
        rows[i, L_SPOT_EXP] = lt.spot_exponent
        rows[i, L_K0], rows[i, L_K1], rows[i, L_K2] = (lt.constant_attenuation, lt.linear_attenuation,
                                                       lt.quadratic_attenuation)
        rows[i, L_LOCAL] = lt.local
        rows[i, L_DIR:L_DIR + 3] = _norm3(P[0], P[1], P[2])
        if lt.local:
            rows[i, L_PPOS:L_PPOS + 3] = P[:3] / P[3]
        colours[i] = [getattr(lt, k) for k in LIGHT_COLOURS]
    return rows, colours


@functools.lru_cache(maxsize=64)
def _model_ambient(ambient: tuple) -> np.ndarray:
    """The light model's ambient colour as the lighting kernel takes it (float32; read it only)."""
    return np.asarray(ambient, F32)


@functools.lru_cache(maxsize=64)
def _shininess(faces: tuple[Material, ...]) -> np.ndarray:
    """Each face's shininess as the lighting kernel takes it, (faces, 1) float64 (read it only)."""
    return np.array([[m.shininess] for m in faces], np.float64)


@functools.lru_cache(maxsize=64)
def _materials(faces: tuple[Material, ...]) -> np.ndarray:
    """Each face's ambient, diffuse, specular and emission (MATERIAL_COLOURS), (faces, 4, 1, 4) float32;
    cached as pack_lights is (read it only)."""
    return np.array([[[getattr(m, name)] for name in MATERIAL_COLOURS] for m in faces], F32)


def _material_colours(faces: tuple[Material, ...], colour_material, n: int) -> np.ndarray:
    """Each face's ambient, diffuse, specular and emission (MATERIAL_COLOURS) as float32: (faces, 4,
    1, 4), or (faces, 4, n, 4) per vertex where colour material replaces some of them with the
    vertices' own colours (light_vertices says how)."""
    if colour_material is None:
        return _materials(faces)
    mats = np.repeat(_materials(faces), n, axis=2)
    face, mode, colours = colour_material
    params = ("ambient", "diffuse") if mode == "ambient_and_diffuse" else (mode,)
    for f, side in enumerate(("front", "back")[:len(faces)]):
        if face in (side, "front_and_back"):
            for name in params:
                mats[f, MATERIAL_COLOURS.index(name)] = np.asarray(colours, F32)
    return mats


LIGHT_NOT_FINITE, COLOUR_OVERFLOW = 1, 2  # the lighting kernel's error flags


@kernel
def _light_kernel(e, nrm, lights, light_colours, mats, model_ambient, shininess, local_viewer, out):
    """light_vertices' per-vertex work, one vertex at a time in the documented float32 order, into
    out (faces, n, 4); returns LIGHT_NOT_FINITE if a dot product n.L was not finite, else
    COLOUR_OVERFLOW if a lit colour was infinite, else 0. mats (faces, 4, m, 4) with m = 1 (one
    material) or n (colour material, or materials by runs of rows); shininess (faces, k) float64 with
    k = 1 or n (materials by runs)."""
    n = e.shape[0]
    faces = mats.shape[0]
    per_vertex = mats.shape[2] > 1
    shininess_per_vertex = shininess.shape[1] > 1
    flags = 0
    col = np.empty((faces, 3), np.float32)
    for v in range(n):
        mv = v if per_vertex else 0
        sv = v if shininess_per_vertex else 0
        w = e[v, 3]
        finite = w != _ZERO
        ww = w if finite else _ONE
        Vx = e[v, 0] / ww if finite else e[v, 0]
        Vy = e[v, 1] / ww if finite else e[v, 1]
        Vz = e[v, 2] / ww if finite else e[v, 2]
        nx, ny, nz = nrm[v, 0], nrm[v, 1], nrm[v, 2]
        Ex, Ey, Ez = _ZERO, _ZERO, _ZERO
        if local_viewer:
            Ex, Ey, Ez = _norm3(-Vx, -Vy, -Vz)
        for f in range(faces):
            for c in range(3):
                col[f, c] = mats[f, 3, mv, c] + mats[f, 0, mv, c] * model_ambient[c]
        for i in range(lights.shape[0]):
            lt = lights[i]
            if lt[L_LOCAL] != _ZERO:
                dx = lt[L_PPOS] - Vx if finite else -Vx
                dy = lt[L_PPOS + 1] - Vy if finite else -Vy
                dz = lt[L_PPOS + 2] - Vz if finite else -Vz
                dist2 = (dx * dx + dy * dy) + dz * dz
                dist = np.sqrt(dist2)
                ok = dist > _ZERO
                dd = dist if ok else _ONE
                Lx, Ly, Lz = (dx / dd if ok else _ZERO), (dy / dd if ok else _ZERO), (dz / dd if ok else _ZERO)
                k0, k1, k2 = lt[L_K0], lt[L_K1], lt[L_K2]
                den = (k0 + k1 * dist) + k2 * dist2
                att = _ONE / den if den != _ZERO else np.float32(np.inf)  # den >= +0 (or NaN): 1/+0 = +inf
                if not finite:
                    far = (_ONE / k0 if k0 != _ZERO else np.float32(np.inf)) if (k1 == _ZERO and k2 == _ZERO) else _ZERO
                    att = far
            else:
                Lx, Ly, Lz = lt[L_DIR], lt[L_DIR + 1], lt[L_DIR + 2]
                if not finite:
                    Lx, Ly, Lz = _norm3(lt[L_POS] - Vx, lt[L_POS + 1] - Vy, lt[L_POS + 2] - Vz)
                att = _ONE
            scale = att
            if lt[L_SPOT] != _ZERO:
                cs = _max0(((-Lx) * lt[L_SPOT_DIR] + (-Ly) * lt[L_SPOT_DIR + 1]) + (-Lz) * lt[L_SPOT_DIR + 2])
                spot = _pow32(cs, np.float64(lt[L_SPOT_EXP])) if cs >= lt[L_COS_CUT] else _ZERO
                scale = att * spot
            nl = (nx * Lx + ny * Ly) + nz * Lz
            if not np.isfinite(nl):
                flags |= LIGHT_NOT_FINITE
            if local_viewer:
                hx, hy, hz = _norm3(Lx + Ex, Ly + Ey, Lz + Ez)
            else:
                hx, hy, hz = _norm3(Lx, Ly, Lz + _ONE)
            nh = (nx * hx + ny * hy) + nz * hz
            for f in range(faces):
                fnl = nl if f == 0 else -nl
                fnh = nh if f == 0 else -nh
                spec = _pow32(_max0(fnh), shininess[f, sv]) if fnl > _ZERO else _ZERO
                diff = _max0(fnl)
                for c in range(3):
                    A = mats[f, 0, mv, c] * light_colours[i, 0, c]
                    D = mats[f, 1, mv, c] * light_colours[i, 1, c]
                    S = mats[f, 2, mv, c] * light_colours[i, 2, c]
                    col[f, c] = col[f, c] + scale * ((A + diff * D) + spec * S)
        for f in range(faces):
            for c in range(3):
                if np.isinf(col[f, c]):
                    flags |= COLOUR_OVERFLOW
                out[f, v, c] = clamp01(col[f, c])
            out[f, v, 3] = clamp01(mats[f, 1, mv, 3])
    return LIGHT_NOT_FINITE if flags & LIGHT_NOT_FINITE else flags


def light_vertices(eye_pos, eye_normals, lights, model: LightModel, front: Material, back: Material,
                   colour_material=None, runs=None):
    """OpenGL 1.x lighting (GL 1.x spec 2.13.1) of n vertices: (front_rgba (n, 4), back_rgba (n, 4) or None).

    eye_pos (n, 4) are eye coordinates, eye_normals (n, 3) transformed (and, with GL_NORMALIZE,
    normalised) normals; `lights` the enabled lights (lights with enabled False are skipped). The back
    colour (only with model.two_side) uses the back material and the negated normal.

    The equation, per colour component c (R, G, B):
        colour = e_m + a_m * a_model + sum_i att_i * spot_i * (a_m*a_i + max(n.L, 0) * d_m*d_i
                                                               + f_i * max(n.h, 0)**shininess * s_m*s_i)
    with f_i = 1 when n.L > 0, else 0; alpha = the material's diffuse alpha; all clamped to [0, 1].

    Float32 order (the lighting kernel, _light_kernel, one vertex at a time). Per light and component,
    the same for every vertex: A_i = a_m*a_i, D_i = d_m*d_i, S_i = s_m*s_i, scene = e_m + a_m*a_model.
    Per vertex:
    - V = eye.xyz / eye.w (three divisions; a vertex with w == 0 is a direction, V = eye.xyz).
    - L: a directional light (position w == 0): L = normalize(P.xyz) (per light; for a vertex at
      infinity normalize(P.xyz - V)). A positional light: P' = P.xyz / P.w (per light), d = P' - V
      per component (d = -V for a vertex at infinity), dist2 = dot3(d, d), dist = sqrt(dist2), L = d / dist
      per component (zero when dist == 0).
    - att = 1 / ((k0 + k1*dist) + k2*dist2) for a positional light (the float32 dist2 above, not
      dist*dist); 1 for a directional one. For a vertex at infinity att = 1/k0 if k1 = k2 = 0, else 0.
    - spot (cutoff != 180): s = normalize(spot_direction) (per light), c = dot3(-L, s); spot =
      pow(max(c, 0), spot_exponent) if max(c, 0) >= f32(cos(cutoff * pi / 180)), else 0. Else spot = 1.
      pow is _pow: float64 power rounded once to float32, saturating at the largest float32.
    - nl = dot3(n, L); h = (Lx, Ly, Lz + 1) for an infinite viewer, h = L + normalize(-V) per component
      for a local viewer; hn = normalize(h); nh = dot3(n, hn); spec = pow(max(nh, 0), shininess) where
      nl > 0, else 0.
    - term = (A_i + max(nl, 0) * D_i) + spec * S_i; colour = (...(scene + (att*spot) * term_0) + ...)
      + (att*spot) * term_last, lights in list order.
    - back: the same with the back material, nl -> -nl and nh -> -nh (bit-identical to dot products
      with the negated normal, since negation is exact).

    colour_material: None, or (face, mode, colours) of glColorMaterial: the material parameters that
    mode names (trace.COLOR_MATERIAL_MODES) of that face are each vertex's own colour (colours, (n, 4)
    float32) instead of the material's; the products above are then per vertex, in the same order.

    runs: None, or ((front, back, start, stop), ...), runs of the rows in order that cover them all,
    each lit with its own materials (a merged batch's calls: front and back above are then not used):
    the rows' values are those of a call per run, in one kernel call (a call per run took a batch some
    30-40 us a call more).
    """
    e = np.ascontiguousarray(eye_pos, dtype=F32)
    nrm = np.ascontiguousarray(eye_normals, dtype=F32)
    if e.ndim != 2 or e.shape[1] != 4 or nrm.shape != (e.shape[0], 3):
        raise ValueError(f"light_vertices: expected (n, 4) positions and (n, 3) normals, got {e.shape} "
                         f"and {nrm.shape}")
    n = e.shape[0]
    rows, light_colours = pack_lights(tuple(lt for lt in lights if lt.enabled))
    sides = 2 if model.two_side else 1
    if runs is None:
        faces = (front, back)[:sides]
        mats, shininess = _material_colours(faces, colour_material, n), _shininess(faces)
    else:  # each run's materials over its rows
        mats = np.empty((sides, len(MATERIAL_COLOURS), n, 4), F32)
        shininess = np.empty((sides, n), np.float64)
        for run_front, run_back, a, b in runs:
            faces = (run_front, run_back)[:sides]
            own = None if colour_material is None else (*colour_material[:2], colour_material[2][a:b])
            mats[:, :, a:b] = _material_colours(faces, own, b - a)
            shininess[:, a:b] = _shininess(faces)
    out = np.empty((sides, n, 4), F32)
    with jit.python_floats(divide="ignore", invalid="ignore", over="ignore"):
        flags = _light_kernel(e, nrm, rows, light_colours, mats, _model_ambient(model.ambient), shininess,
                              model.local_viewer, out)
    if flags == LIGHT_NOT_FINITE:
        raise ValueError("lighting: a normal or light direction overflows float32 (its dot product is "
                         "not finite); use smaller normals or enable normalize")
    if flags == COLOUR_OVERFLOW:  # NaN (0 * inf of a zero attenuation) clamps to 0, see clamp01; infinity is overflow
        raise ValueError("lighting: a lit colour overflows float32 (the lights' terms add up past its range: "
                         "normals, light or material values too large); use smaller normals or enable normalize")
    return out[0], (out[1] if model.two_side else None)
