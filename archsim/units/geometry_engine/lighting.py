"""The Geometry Engine's lighting: OpenGL 1.x fixed-function lighting (GL 1.x specification, section
2.13.1), float32 in the order light_vertices documents; the light, material and light-model state."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from archsim.units.geometry_engine.transform import F32, _ONE, _ZERO, _as_matrix, _dot3, _normalize3, transform, transform_normals


def _vec(values, n: int, what: str) -> tuple:
    vals = tuple(float(F32(v)) for v in np.asarray(values, dtype=np.float64).reshape(-1))
    if len(vals) != n:
        raise ValueError(f"{what}: expected {n} numbers, got {len(vals)}")
    if not all(math.isfinite(v) for v in vals):
        raise ValueError(f"{what}: numbers must be finite")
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


def _pow(x: np.ndarray, e: float) -> np.ndarray:
    """x**e for x >= 0 in float64, rounded once to float32 (see the module docstring); 0**0 = 1.
    A power beyond float32's range (a long normal and a high exponent) saturates at the largest
    float32 instead of becoming infinite, so that a zero factor (spot 0, specular colour 0) still
    gives 0 rather than NaN; the colour clamps to 1 as the exact result does."""
    return np.minimum(np.power(x.astype(np.float64), np.float64(e)), FLT_MAX).astype(F32)


def _clamp01(c: np.ndarray) -> np.ndarray:
    """Clamp to [0, 1]; NaN (possible only from 0 * inf with a zero attenuation denominator) gives 0."""
    return np.where(c >= _ONE, _ONE, np.where(c > _ZERO, c, _ZERO)).astype(F32)


def _light_direction(lt: Light, V: list, finite: np.ndarray, n: int):
    """One light's unit direction L (three (n,) float32 arrays) from the vertices V and its factor
    att * spot, in light_vertices' order (errors ignored there: a zero attenuation gives inf or NaN,
    which the clamp handles)."""
    P = np.asarray(lt.position, F32)
    if lt.local:
        Pp = [P[i] / P[3] for i in range(3)]
        d = [np.where(finite, Pp[i] - V[i], -V[i]) for i in range(3)]
        dist2 = (d[0] * d[0] + d[1] * d[1]) + d[2] * d[2]
        dist = np.sqrt(dist2)
        L = [np.divide(d[i], dist, out=np.zeros(n, F32), where=dist > 0) for i in range(3)]
        k0, k1, k2 = F32(lt.constant_attenuation), F32(lt.linear_attenuation), F32(lt.quadratic_attenuation)
        att = _ONE / ((k0 + k1 * dist) + k2 * dist2)
        if not finite.all():
            far = (_ONE / k0) if (k1 == 0 and k2 == 0) else _ZERO
            att = np.where(finite, att, far).astype(F32)
    else:
        Linf = _normalize3(P[0], P[1], P[2])
        L = [np.broadcast_to(Linf[i], (n,)) for i in range(3)]
        if not finite.all():
            Lv = _normalize3(P[0] - V[0], P[1] - V[1], P[2] - V[2])
            L = [np.where(finite, L[i], Lv[i]) for i in range(3)]
        att = np.ones(n, F32)
    if lt.spot_cutoff == 180.0:
        return L, att
    s = _normalize3(*np.asarray(lt.spot_direction, F32))
    c = _dot3((-L[0], -L[1], -L[2]), s)
    c = np.maximum(c, _ZERO)
    cos_cut = F32(math.cos(lt.spot_cutoff * (math.pi / 180.0)))
    spot = np.where(c >= cos_cut, _pow(c, lt.spot_exponent), _ZERO).astype(F32)
    return L, att * spot


def _rows(a: np.ndarray) -> np.ndarray:
    """A per-draw (3,) product as one row, or per-vertex (n, 3) products (colour material) as they are."""
    return a if a.ndim == 2 else a[None, :]


def _material_colours(faces: list[Material], colour_material) -> list[dict]:
    """Each face's ambient, diffuse, specular and emission as float32 (4,) arrays, or (n, 4) per vertex
    for the parameters colour material replaces (light_vertices says how)."""
    mats = [{k: np.asarray(getattr(m, k), F32) for k in ("ambient", "diffuse", "specular", "emission")}
            for m in faces]
    if colour_material is not None:
        face, mode, per_vertex = colour_material
        params = ("ambient", "diffuse") if mode == "ambient_and_diffuse" else (mode,)
        for side, mt in zip(("front", "back"), mats):
            if face in (side, "front_and_back"):
                mt.update({p: np.asarray(per_vertex, F32) for p in params})
    return mats


def light_vertices(eye_pos, eye_normals, lights, model: LightModel, front: Material, back: Material,
                   colour_material=None):
    """OpenGL 1.x lighting (GL 1.x spec 2.13.1) of n vertices: (front_rgba (n, 4), back_rgba (n, 4) or None).

    eye_pos (n, 4) are eye coordinates, eye_normals (n, 3) transformed (and, with GL_NORMALIZE,
    normalised) normals; `lights` the enabled lights (lights with enabled False are skipped). The back
    colour (only with model.two_side) uses the back material and the negated normal.

    The equation, per colour component c (R, G, B):
        colour = e_m + a_m * a_model + sum_i att_i * spot_i * (a_m*a_i + max(n.L, 0) * d_m*d_i
                                                               + f_i * max(n.h, 0)**shininess * s_m*s_i)
    with f_i = 1 when n.L > 0, else 0; alpha = the material's diffuse alpha; all clamped to [0, 1].

    Float32 order. Once per draw (per light, per component): A_i = a_m*a_i, D_i = d_m*d_i, S_i =
    s_m*s_i, scene = e_m + a_m*a_model. Per vertex:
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
    """
    e = np.asarray(eye_pos, dtype=F32)
    nrm = np.asarray(eye_normals, dtype=F32)
    if e.ndim != 2 or e.shape[1] != 4 or nrm.shape != (e.shape[0], 3):
        raise ValueError(f"light_vertices: expected (n, 4) positions and (n, 3) normals, got {e.shape} "
                         f"and {nrm.shape}")
    lights = [lt for lt in lights if lt.enabled]
    faces = [front, back] if model.two_side else [front]
    n = e.shape[0]
    # Per draw: the products of material and light colours, the scene colour.
    mats = _material_colours(faces, colour_material)
    model_ambient = np.asarray(model.ambient, F32)
    colours = [np.broadcast_to(mt["emission"][..., :3] + mt["ambient"][..., :3] * model_ambient[:3], (n, 3)).copy()
               for mt in mats]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        w = e[:, 3]
        finite = w != 0
        V = [np.divide(e[:, i], w, out=e[:, i].copy(), where=finite) for i in range(3)]
        n3 = (nrm[:, 0], nrm[:, 1], nrm[:, 2])
        if model.local_viewer:
            E = _normalize3(-V[0], -V[1], -V[2])
        for lt in lights:
            L, scale = _light_direction(lt, V, finite, n)
            nl = _dot3(n3, L)
            if not np.all(np.isfinite(nl)):
                raise ValueError("lighting: a normal or light direction overflows float32 (its dot product is "
                                 "not finite); use smaller normals or enable normalize")
            if model.local_viewer:
                h = _normalize3(L[0] + E[0], L[1] + E[1], L[2] + E[2])
            else:
                h = _normalize3(L[0], L[1], L[2] + _ONE)
            nh = _dot3(n3, h)
            amb, dif, spc = (np.asarray(getattr(lt, k), F32) for k in ("ambient", "diffuse", "specular"))
            for face, (mt, col) in enumerate(zip(mats, colours)):
                fnl, fnh = (nl, nh) if face == 0 else (-nl, -nh)
                A = _rows(mt["ambient"][..., :3] * amb[:3])
                D = _rows(mt["diffuse"][..., :3] * dif[:3])
                S = _rows(mt["specular"][..., :3] * spc[:3])
                shin = (front if face == 0 else back).shininess
                spec = np.where(fnl > _ZERO, _pow(np.maximum(fnh, _ZERO), shin), _ZERO).astype(F32)
                diff = np.maximum(fnl, _ZERO)
                term = (A + diff[:, None] * D) + spec[:, None] * S
                col += scale[:, None] * term
    for col in colours:  # NaN (0 * inf of a zero attenuation) clamps to 0, see _clamp01; infinity is overflow
        if np.any(np.isinf(col)):
            raise ValueError("lighting: a lit colour overflows float32 (the lights' terms add up past its range: "
                             "normals, light or material values too large); use smaller normals or enable normalize")
    out = []
    for mt, col in zip(mats, colours):
        rgba = np.empty((n, 4), F32)
        rgba[:, :3] = _clamp01(col)
        rgba[:, 3] = _clamp01(mt["diffuse"][..., 3])
        out.append(rgba)
    return out[0], (out[1] if model.two_side else None)
