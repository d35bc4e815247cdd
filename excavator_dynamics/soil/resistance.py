r"""The digging resistance at the bucket tip K: Reece's equation with McKyes' factors, or the paper's F_w(t).

Everything here is in the paper's inertial frame Oxyz (z up; the boom works in the y–z plane and
points along +y at slew 0) or in the bucket frame O4ξ4η4ζ4; ``bucket_rotation`` is A_{-1,4}
(bucket -> world). No ROS import.

Bucket geometry, in the bucket frame (the packaged bucket of config/excavator.yaml, q4 = 0)::

            ζ4
            ^
            |    f              K: centre of the cutting edge, 1.33 m from O4, 0.6 rad below η4;
       O4 --+---/-----> η4         the edge runs along ξ4 (lateral), width w
             \ /                f: the face the cut soil slides up, from the lip into the bucket
              \                    (``bucket.face_direction``; K towards the soil's mass centre)
               K                b: heel -> lip (``bucket.bottom_direction``), the way the lip moves when
              /                    the bucket curls (q4 decreasing), near-tangent to its circle
             b

The rake angle of Reece's equation is the angle of f from the direction of travel −V_K/|V_K| (b at
rest), kept only within McKyes' admissible range. θb only enters the paper's eq. (15).

Resistance models (``resistance:`` in the config):

- ``fee``: Reece's fundamental earthmoving equation with McKyes' factors,
  F_w = w (γ g d² N_γ + c d N_c + q d N_q + c_a d N_a), from the depth d of the cutting edge below
  the terrain surface in front of it, plus a bucket's terms: the soil in the bucket as surcharge q, the
  side walls' friction and adhesion, the teeth's tips at the bearing capacity (docs/soil.md); resolved with the
  paper's δ as in Fig. 2 / eq. (15): a tangential part F_t = F_w cos δ against the tip's velocity t̂ and a
  normal part F_n = F_w sin δ normal to it on the side of the bucket's face (out of the cut); rate-independent,
  set-valued at rest (the coupled step decides stick or slip: :mod:`.stall`); the depth through a C1 ramp.
- ``paper``: eq. (15) with the paper's polynomial F_w(t) (Section 5).
- ``none``: zero force.
"""


from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from scipy.optimize import minimize_scalar

from ..conventions import FloatArray
from ..dynamics.jit import njit
from .paper_force import digging_force_n
from .terrain import _height

GRAVITY_M_S2 = 9.81


# --------------------------------------------------------------------------------------------------
# Soil parameters and presets
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SoilParameters:
    """Soil properties for Reece's equation (SI units; angles in rad).

    Attributes:
        density_kg_m3: bulk density ρ (unit weight γ = ρ g).
        cohesion_pa: cohesion c.
        friction_angle_rad: angle of internal friction φ.
        soil_tool_friction_rad: soil–metal friction angle δ_s (not the paper's δ of eq. (15)).
        adhesion_pa: soil–tool adhesion c_a.
        surcharge_pa: surcharge pressure q on the soil surface in front of the blade.
    """

    density_kg_m3: float
    cohesion_pa: float
    friction_angle_rad: float
    soil_tool_friction_rad: float
    adhesion_pa: float = 0.0
    surcharge_pa: float = 0.0


# Typical textbook values for the three soils (McKyes, Soil Cutting and Tillage, Elsevier 1985). The
# soil–tool friction angles (35/24, 30/20, 20/15 deg: about two thirds of phi) are our choice; with them,
# and zero adhesion and surcharge, Reece's equation (Reece 1964) gives, for w = 1 m, alpha = 45 deg and
# d = 0.1 / 0.3 m: sand 0.3 / 2.6 kN, loam 2.3 / 8.3 kN, clay 5.4 / 17.4 kN (test_soil). The clay's
# adhesion (a third of its cohesion) is our choice.
dry_sand = SoilParameters(1700.0, 0.0, math.radians(35.0), math.radians(24.0))
loam = SoilParameters(1800.0, 10.0e3, math.radians(30.0), math.radians(20.0))  # sandy loam
clay = SoilParameters(1900.0, 30.0e3, math.radians(20.0), math.radians(15.0), adhesion_pa=10.0e3)
PRESETS: dict[str, SoilParameters] = {'dry_sand': dry_sand, 'loam': loam, 'clay': clay}


# --------------------------------------------------------------------------------------------------
# McKyes' factors and Reece's equation
# --------------------------------------------------------------------------------------------------
class McKyesFactors(NamedTuple):
    """McKyes' factors at the failure angle β* that minimises N_γ (dimensionless, β in rad)."""

    beta_rad: float
    n_gamma: float
    n_c: float
    n_q: float
    n_a: float


def _factors_at(beta: float, alpha: float, phi: float, delta: float) -> McKyesFactors:
    """McKyes' factors for a given failure angle β (all angles in rad)."""
    cot_a = 1.0 / math.tan(alpha)
    cot_b = 1.0 / math.tan(beta)
    cot_bp = 1.0 / math.tan(beta + phi)
    d = math.cos(alpha + delta) + math.sin(alpha + delta) * cot_bp
    return McKyesFactors(
        beta,
        (cot_a + cot_b) / (2.0 * d),
        (1.0 + cot_b * cot_bp) / d,
        (cot_a + cot_b) / d,
        (1.0 - cot_a * cot_bp) / d,
    )


def mckyes_factors(
    rake_angle_rad: float, friction_angle_rad: float, soil_tool_friction_rad: float
) -> McKyesFactors:
    """McKyes' factors for a flat blade at rake angle α.

    With D = cos(α+δ) + sin(α+δ) cot(β+φ): N_γ = (cot α + cot β)/(2D), N_c = (1 + cot β cot(β+φ))/D,
    N_q = (cot α + cot β)/D, N_a = (1 − cot α cot(β+φ))/D; β* minimises N_γ on the admissible range
    0 < β < π − α − δ − φ (where D > 0).

    Args:
        rake_angle_rad: rake angle α of the blade from the horizontal, 0 < α < π.
        friction_angle_rad: internal friction angle φ.
        soil_tool_friction_rad: soil–tool friction angle δ.

    Raises:
        ValueError: if no failure angle is admissible (α + δ + φ ≥ π) or α is out of (0, π).
    """
    alpha, phi, delta = (
        float(rake_angle_rad),
        float(friction_angle_rad),
        float(soil_tool_friction_rad),
    )
    if not 0.0 < alpha < math.pi:
        raise ValueError(f'rake_angle_rad: must be in (0, pi), got {alpha}')
    upper = math.pi - alpha - delta - phi
    if upper <= 0.0:
        raise ValueError(
            f'no admissible failure angle: alpha + delta + phi = {math.pi - upper} >= pi'
        )

    def n_gamma(beta: float) -> float:
        return _factors_at(beta, alpha, phi, delta).n_gamma

    margin = min(1e-6, upper * 1e-6)
    res = minimize_scalar(
        n_gamma, bounds=(margin, upper - margin), method='bounded', options={'xatol': 1e-10}
    )
    return _factors_at(float(res.x), alpha, phi, delta)


def bearing_capacity_factors(friction_angle_rad: float) -> tuple[float, float]:
    """Prandtl's and Reissner's bearing capacity factors (N_q, N_c) of a strip: N_q = e^(π tan φ)
    tan²(π/4 + φ/2), N_c = (N_q − 1) cot φ (2 + π at φ = 0), as in Terzaghi, Theoretical Soil Mechanics
    (1943); the pressure a blunt tooth tip meets, c N_c + γ g d N_q."""
    phi = float(friction_angle_rad)
    if phi < 1e-9:
        return 1.0, 2.0 + math.pi
    n_q = math.exp(math.pi * math.tan(phi)) * math.tan(0.25 * math.pi + 0.5 * phi) ** 2
    return n_q, (n_q - 1.0) / math.tan(phi)


def fee_force_n(
    depth_m: float,
    width_m: float,
    rake_angle_rad: float,
    soil: SoilParameters,
    *,
    gravity_m_s2: float = GRAVITY_M_S2,
) -> float:
    """Reece's fundamental earthmoving equation with McKyes' factors (N).

    F = w (γ g d² N_γ + c d N_c + q d N_q + c_a d N_a) (Reece 1964; McKyes 1985), γ the density; zero
    for d ≤ 0. Clamped at >= 0 (N_a < 0 at small rake angles).
    """
    if depth_m <= 0.0:
        return 0.0
    f = mckyes_factors(rake_angle_rad, soil.friction_angle_rad, soil.soil_tool_friction_rad)
    d = depth_m
    per_width = (
        soil.density_kg_m3 * gravity_m_s2 * d * d * f.n_gamma
        + soil.cohesion_pa * d * f.n_c
        + soil.surcharge_pa * d * f.n_q
        + soil.adhesion_pa * d * f.n_a
    )
    return max(0.0, width_m * per_width)


# --------------------------------------------------------------------------------------------------
# numba kernels (the per-step path)
# --------------------------------------------------------------------------------------------------
# The terrain's geometry and every constant of the model live in one flat float64 array ``prm``
# (numba's dispatch costs ~0.15 µs per array argument): prm[0:3] = [x0, y0, resolution] is also the
# terrain's ``geo``; grid[ix, iy] is the surface height at (x0 + ix r, y0 + iy r).
# fmt: off
(_X0, _Y0, _RES, _W, _BX, _BY, _BZ, _SIN_D, _COS_D, _V0, _EPS, _RHOG, _C, _Q, _CA, _A0, _DA, _AMIN,
 _AMAX, _LOOK, _NTAB, _MODE, _TB, _T0, _CAP, _OX, _OY, _OZ, _TILT, _RAMP, _RATE,
 _SPREAD, _CUT, _FX, _FY, _FZ, _SIDE, _LSIDE, _TEETH, _NQB, _NCB, _QPAY) = range(42)
# fmt: on
_NPRM = 42
_TAB = _NPRM  # McKyes table: N_γ, N_c, N_q, N_a rows of length prm[_NTAB] from here
_MODES = {'fee': 0, 'paper': 1, 'none': 2}   # the compiled kernel's codes for SOIL_RESISTANCES


@njit(cache=True)
def _magnitude_kernel(p: FloatArray, u: FloatArray, R: FloatArray, grid: FloatArray, prm: FloatArray,
                      payload_m3: float) -> tuple[float, float, float]:
    """F_w (N) of the edge at K = p moving along u (any length; zero: along the bottom b), the mean cutting
    depth (m) and the side σ = ±1 of ξ4 × t^ the bucket's face f lies on (the side of eq. (15)'s normal part,
    :func:`_resolved_into`), as (F_w, depth, σ). F_w is rate-independent: no speed enters it.

    The depth is sampled at three points along the edge (the centres of its thirds): the higher of
    the surface right above the point and the surface a look-ahead distance in front of it
    (horizontal direction of travel), so that the surface the blade has just cut under itself does
    not hide the soil in front of it.
    """
    # bucket axes in the world: xi4 (the edge) and the bottom direction b (Fig. 2)
    ex = R[0, 0]
    ey = R[1, 0]
    ez = R[2, 0]
    bx = R[0, 0] * prm[_BX] + R[0, 1] * prm[_BY] + R[0, 2] * prm[_BZ]
    by = R[1, 0] * prm[_BX] + R[1, 1] * prm[_BY] + R[1, 2] * prm[_BZ]
    bz = R[2, 0] * prm[_BX] + R[2, 1] * prm[_BY] + R[2, 2] * prm[_BZ]
    # horizontal look-ahead direction: travel, biased towards the bottom's direction at low speed
    v0 = prm[_V0]
    lx = u[0] + v0 * bx
    ly = u[1] + v0 * by
    ln = math.sqrt(lx * lx + ly * ly)
    look = prm[_LOOK]
    if ln > 1e-12:
        lx = lx / ln * look
        ly = ly / ln * look
    else:
        lx = 0.0
        ly = 0.0
    w = prm[_W]
    eps = prm[_EPS]
    sum_d = 0.0
    sum_d2 = 0.0
    sum_raw = 0.0
    side = 0.0                                         # the side walls: the outer thirds' depths
    for k in range(3):
        s = (k - 1) * w / 3.0
        x = p[0] + s * ex
        y = p[1] + s * ey
        d = max(_height(grid, prm, x + lx, y + ly), _height(grid, prm, x, y)) - (p[2] + s * ez)
        if d > 0.0:
            sum_raw += d
            if d < eps:  # C1 ramp: d²/(2ε) below ε, d − ε/2 above
                d = d * d / (2.0 * eps)
            else:
                d = d - 0.5 * eps
            sum_d += d
            sum_d2 += d * d
            if k != 1:
                side += prm[_LSIDE] * (0.5 * prm[_RHOG] * prm[_SIDE] * d * d + prm[_CA] * d)
    if prm[_MODE] != 0.0 or sum_d <= 0.0:
        return 0.0, sum_raw / 3.0, 1.0
    # the direction of travel t^ (the bottom's b at rest)
    speed = math.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
    if speed > 1e-12:
        ux, uy, uz = u[0] / speed, u[1] / speed, u[2] / speed
    else:
        ux, uy, uz = bx, by, bz
    # rake angle: of the face the soil slides up (f, from the lip into the bucket) from -t^, in the plane
    # normal to the edge (McKyes' alpha is measured from the direction of travel: for a flat blade moving
    # horizontally, from the horizontal; for a bucket turning about O4 it stays what its geometry gives)
    fx = R[0, 0] * prm[_FX] + R[0, 1] * prm[_FY] + R[0, 2] * prm[_FZ]
    fy = R[1, 0] * prm[_FX] + R[1, 1] * prm[_FY] + R[1, 2] * prm[_FZ]
    fz = R[2, 0] * prm[_FX] + R[2, 1] * prm[_FY] + R[2, 2] * prm[_FZ]
    wx = ey * uz - ez * uy                             # xi4 x t^
    wy = ez * ux - ex * uz
    wz = ex * uy - ey * ux
    f_w = fx * wx + fy * wy + fz * wz
    alpha = math.atan2(abs(f_w), -(fx * ux + fy * uy + fz * uz))
    alpha = min(max(alpha, prm[_AMIN]), prm[_AMAX])    # McKyes' admissible range only
    n = int(prm[_NTAB])
    fa = (alpha - prm[_A0]) / prm[_DA]
    ia = min(max(int(fa), 0), n - 2)
    sa = fa - ia
    i = _TAB + ia
    n_g = prm[i] * (1.0 - sa) + prm[i + 1] * sa
    i += n
    n_c = prm[i] * (1.0 - sa) + prm[i + 1] * sa
    i += n
    n_q = prm[i] * (1.0 - sa) + prm[i + 1] * sa
    i += n
    n_a = prm[i] * (1.0 - sa) + prm[i + 1] * sa
    # Reece: F_w = w (γ g d² N_γ + (c N_c + q N_q + c_a N_a) d), summed over the edge's thirds, the
    # surcharge q on the surface plus the soil in the bucket spread over its floor (Luengo et al. 1998)
    q = prm[_Q] + prm[_QPAY] * payload_m3
    fw = (w / 3.0) * (prm[_RHOG] * n_g * sum_d2 + (prm[_C] * n_c + q * n_q + prm[_CA] * n_a) * sum_d)
    # side walls (earth pressure at rest K0 with the soil-steel friction, and adhesion) and the teeth's blunt
    # tips pressing on the soil ahead at its bearing capacity (Balovnev), smoothed in over the first ε
    mean = sum_d / 3.0
    ramp = min(1.0, sum_raw / (3.0 * eps))
    fw += side + prm[_TEETH] * ramp * ramp * (3.0 - 2.0 * ramp) * (prm[_C] * prm[_NCB] + prm[_RHOG] * mean * prm[_NQB])
    return max(fw, 0.0), sum_raw / 3.0, 1.0 if f_w >= 0.0 else -1.0


@njit(cache=True, inline='always')
def _resolved_into(fw: float, side: float, tx: float, ty: float, tz: float, R: FloatArray, prm: FloatArray,
                   out: FloatArray) -> None:
    """The resistance F_w resolved as Fig. 2 / eq. (15) against the unit direction of travel t^, into out:
    F = F_w (−cos δ t^ + sin δ n^), n^ = σ (ξ4 × t^) the normal on the side of the bucket's face, σ = `side`
    (the cavity's side, out of the cut: McKyes' wedge, docs/soil.md)."""
    sd = prm[_SIN_D] * side
    cd = prm[_COS_D]
    ex = R[0, 0]
    ey = R[1, 0]
    ez = R[2, 0]
    out[0] = fw * (-cd * tx + sd * (ey * tz - ez * ty))
    out[1] = fw * (-cd * ty + sd * (ez * tx - ex * tz))
    out[2] = fw * (-cd * tz + sd * (ex * ty - ey * tx))


@njit(cache=True)
def _paper_into(R: FloatArray, prm: FloatArray, time_s: float, out: FloatArray) -> None:
    """eq. (15): F^(4) = [0, -F_w cos(δ + θb), F_w sin(δ + θb)], F_w(t) of Section 5; world: A_{-1,4} F^(4)."""
    fw = digging_force_n(time_s - prm[_T0])
    ang = math.atan2(prm[_SIN_D], prm[_COS_D]) + prm[_TB]
    fy = -fw * math.cos(ang)
    fz = fw * math.sin(ang)
    out[0] = R[0, 1] * fy + R[0, 2] * fz
    out[1] = R[1, 1] * fy + R[1, 2] * fz
    out[2] = R[2, 1] * fy + R[2, 2] * fz


@njit(cache=True)
def _force_kernel(p: FloatArray, v: FloatArray, R: FloatArray, grid: FloatArray, prm: FloatArray, time_s: float,
                  payload_m3: float, out: FloatArray) -> float:
    """The soil's force at K (world, N) on a tip moving at v (a kinematically driven tip: the resistance it
    slides against, −F_w L t^, t^ = v/|v|; zero at rest, where the set-valued force is whatever holds the tip,
    :func:`~excavator_dynamics.soil.stall._set_valued_force`) into ``out``; returns the mean cutting depth (m).
    """
    if prm[_MODE] == 1.0:
        _paper_into(R, prm, time_s, out)
        return _magnitude_kernel(p, v, R, grid, prm, payload_m3)[1]
    fw, depth, side = _magnitude_kernel(p, v, R, grid, prm, payload_m3)
    speed = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if fw <= 0.0 or speed <= 0.0:
        out[0] = 0.0
        out[1] = 0.0
        out[2] = 0.0
        return depth
    _resolved_into(fw, side, v[0] / speed, v[1] / speed, v[2] / speed, R, prm, out)
    return depth
