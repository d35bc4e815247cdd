"""The soil model a simulator couples to the machine: :class:`SoilModel` (terrain, resistance, payload on
preallocated arrays), its compiled step together with the machine's, its benchmark and :func:`load_soil`.

No ROS import. The per-step path (:meth:`SoilModel.steps_with`, :meth:`SoilModel.advance`) runs in numba
kernels; the optimizer behind McKyes' factors runs only at construction.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from ..config import ConfigError
from ..conventions import FloatArray
from ..dynamics import kernel as _kernel
from ..dynamics.jit import njit
from ..dynamics.packing import unpack as _unpack
from ..dynamics.views import keep_alive, unowned, window
from .config import SoilSettings, soil_section
from .payload import (
    _NSTATE,
    _S_DEPTH,
    _S_DISSIPATED,
    _S_DUMPED,
    _S_FX,
    _S_FY,
    _S_FZ,
    _S_KX,
    _S_KY,
    _S_KZ,
    _S_LOST,
    _S_PAYLOAD,
    _S_REMOVED,
    _S_STUCK,
    _advance_kernel,
    _bucket_step,
)
from .resistance import (
    _A0,
    _AMAX,
    _AMIN,
    _BX,
    _BY,
    _BZ,
    _C,
    _CA,
    _CAP,
    _COS_D,
    _CUT,
    _DA,
    _EPS,
    _FX,
    _FY,
    _FZ,
    _LOOK,
    _LSIDE,
    _MODE,
    _MODES,
    _NCB,
    _NPRM,
    _NQB,
    _NTAB,
    _OX,
    _OY,
    _OZ,
    _Q,
    _QPAY,
    _RAMP,
    _RATE,
    _RES,
    _RHOG,
    _SIDE,
    _SIN_D,
    _SPREAD,
    _T0,
    _TAB,
    _TB,
    _TEETH,
    _TILT,
    _V0,
    _W,
    _X0,
    _Y0,
    _force_kernel,
    bearing_capacity_factors,
    mckyes_factors,
)
from .stall import STAGE_SIZE, _soil_rk4_step
from .terrain import Terrain

if TYPE_CHECKING:
    from ..dynamics.model import ExcavatorModel, ModelData


#: The bucket's mass in the dynamics follows the soil in it in steps of this much (kg): a cut adds grams a
#: step, and re-forming the bucket's inertia every step would cost more than the soil model itself.
PAYLOAD_RESOLUTION_KG = 0.1
_NO_RECORD = np.zeros((1, 1))    # no sensors' record (period 0: never written)


@njit(cache=True)
def _coupled_steps_kernel(q: FloatArray, qd: FloatArray, dt_s: float, steps: int, first_step: int,
                          actuators: FloatArray, tip_force: FloatArray, grid: FloatArray, prm: FloatArray,
                          state: FloatArray, out: FloatArray, bound: FloatArray, density: float, centre: FloatArray,
                          base: tuple[float, FloatArray, FloatArray], payload_kg: float, ring: FloatArray,
                          period: int, record_from: int) -> tuple[FloatArray, FloatArray, float]:
    """``steps`` physics steps of machine and soil in one compiled call, each: the RK4 step with the
    set-valued resistance decided at its start and held over it (:func:`~.stall._soil_rk4_step`: the tip
    sticks or slides), the edge cutting or the bucket dumping at the step's start state
    (:func:`~.payload._bucket_step`), then the bucket's payload in the dynamics following the soil in it (in
    steps of PAYLOAD_RESOLUTION_KG, emptied exactly). The force of the last step is left in ``tip_force`` and
    ``out``; the soil's work F·ΔK of each step is counted in the dissipated energy (exact for a force held at
    the material point K).

    The model comes as its bound parameter array (``model.bound_parameters``, dynamics/packing.py), whose
    bucket mass, centre and inertia the payload rewrites in place from ``base`` (the bucket's own mass,
    centre and inertia; eq. (13)'s V4 plus a point mass at ``centre``, bucket frame); ``payload_kg`` is the
    payload the model holds now. Step i (from 0) starts at sim time (first_step + i) dt_s, the ``paper``
    model's clock. The sensors' record (``ring``, ``period``: ``Simulator.step``) gets the state after step i,
    step ``record_from + i + 1`` on the sensors' count, where that is a multiple of ``period`` (> 0), with its
    accelerations at the force of step i and the payload after it. Returns (q, qd, the payload the model holds
    after the steps, kg).
    """
    args = _unpack(bound)             # the model's arrays as unowned views into `bound`
    base_mass, base_com, base_inertia = base
    n = q.shape[0]
    size = _kernel.workspace_size(n)
    ws = np.empty(size + 2 * n + STAGE_SIZE + 6 * n + 12)  # the dynamics' scratch, q, qd, the step's stage, the end
    kin = window(ws, 0, (size,))
    q_now, qd_now = window(ws, size, (n,)), window(ws, size + n, (n,))
    stage = window(ws, size + 2 * n, (STAGE_SIZE + 6 * n,))
    p, r = window(stage, 0, (3,)), window(stage, 3, (3, 3))
    end = window(ws, size + STAGE_SIZE + 8 * n, (12,))
    actuators, tip_force = unowned(actuators), unowned(tip_force)
    for i in range(n):
        q_now[i], qd_now[i] = q[i], qd[i]
    for i in range(steps):
        depth, stuck = _soil_rk4_step(bound, q_now, qd_now, dt_s, actuators, tip_force, kin, stage, grid, prm,
                                      state, state[_S_PAYLOAD], (first_step + i) * dt_s, q_now, qd_now)
        # the previous step's work, F·ΔK, now that K's new place is known; this step's force and K kept
        state[_S_DISSIPATED] -= (state[_S_FX] * (p[0] - state[_S_KX]) + state[_S_FY] * (p[1] - state[_S_KY])
                                 + state[_S_FZ] * (p[2] - state[_S_KZ]))
        state[_S_KX], state[_S_KY], state[_S_KZ] = p[0], p[1], p[2]
        state[_S_FX], state[_S_FY], state[_S_FZ] = tip_force[0], tip_force[1], tip_force[2]
        state[_S_STUCK] = stuck
        out[0], out[1], out[2] = tip_force[0], tip_force[1], tip_force[2]
        _bucket_step(p, r, grid, prm, state, dt_s, depth, out)
        payload = state[_S_PAYLOAD] * density
        if abs(payload - payload_kg) >= PAYLOAD_RESOLUTION_KG or (payload == 0.0 and payload_kg > 0.0):
            _kernel.add_point_mass(args[2], args[5], args[3], 4, base_mass, base_com, base_inertia, payload,
                                   centre)
            payload_kg = payload
        _kernel._record_into(bound, q_now, qd_now, actuators, tip_force, kin, ring, period, record_from + i + 1)
    if steps > 0:                     # the last step's work, at K's place after it
        pe, ve, re = window(end, 0, (3,)), window(end, 3, (3,)), window(end, 6, (3, 3))
        _kernel._tip_state_into(q_now, qd_now, args[0], args[4], args[5], args[6], args[7], kin, pe, ve, re)
        state[_S_DISSIPATED] -= (state[_S_FX] * (pe[0] - state[_S_KX]) + state[_S_FY] * (pe[1] - state[_S_KY])
                                 + state[_S_FZ] * (pe[2] - state[_S_KZ]))
        state[_S_FX], state[_S_FY], state[_S_FZ] = 0.0, 0.0, 0.0
    q_out, qd_out = q_now.copy(), qd_now.copy()
    keep_alive(ws)
    return q_out, qd_out, payload_kg


class SoilModel:
    """Terrain, digging resistance at K and the soil in the bucket, stepped with the dynamics.

    The simulator calls :meth:`steps_with` for its steps (the machine's steps, :meth:`advance` and the
    payload's ``ModelData.set_payload`` in one compiled call).
    """

    def __init__(self, config: Mapping[str, Any] | None = None, *, where: str = 'soil') -> None:
        """Args:
            config: the ``soil:`` section (keys as in :data:`~excavator_dynamics.soil.config.DEFAULT_CONFIG`;
                any omitted key takes its default).
            where: the section's name, used in error messages.

        Raises:
            ConfigError: on an unknown key or an invalid value; the message names the field.
        """
        s = SoilSettings(config, where=where)
        self.settings = s
        self.config = s.config
        self.resistance: str = s.resistance
        self.cutting: bool = s.cutting
        self.soil = s.soil
        self.force_angle_rad = s.force_angle_rad
        self.width_m = s.width_m
        self.heaped_capacity_m3 = s.heaped_capacity_m3
        self.bottom_direction = s.bottom_direction
        self.terrain = Terrain(**s.terrain_extent)

        # McKyes factors on a grid of rake angles (the per-step path interpolates, never optimizes)
        a_min, a_max = s.rake_angle_min_rad, s.rake_angle_max_rad
        phi, dst = self.soil.friction_angle_rad, self.soil.soil_tool_friction_rad
        a_hi = min(a_max, math.pi - phi - dst - math.radians(2.0))
        if a_hi <= a_min:
            raise ConfigError(
                f'{where}.rake_angle_max_rad: no admissible failure angle above '
                f'rake_angle_min_rad for phi + delta = {phi + dst:.3f} rad'
            )
        n = max(2, int(math.ceil((a_hi - a_min) / math.radians(0.25))) + 1)
        alphas = np.linspace(a_min, a_hi, n)
        table = np.empty((4, n))
        for i, a in enumerate(alphas):
            f = mckyes_factors(float(a), phi, dst)
            table[:, i] = (f.n_gamma, f.n_c, f.n_q, f.n_a)
        self.rake_angles_rad = alphas
        self.factor_table = table
        nt = alphas.size
        prm = np.zeros(_NPRM + 4 * nt)
        prm[_X0], prm[_Y0], prm[_RES] = self.terrain._geo[:3]
        prm[_W] = s.width_m
        prm[_BX], prm[_BY], prm[_BZ] = s.bottom_direction
        prm[_SIN_D], prm[_COS_D] = math.sin(self.force_angle_rad), math.cos(self.force_angle_rad)
        prm[_V0], prm[_EPS] = s.velocity_regularisation_m_s, s.depth_smoothing_m
        prm[_RHOG] = self.soil.density_kg_m3 * s.gravity_m_s2
        prm[_C], prm[_Q], prm[_CA] = (
            self.soil.cohesion_pa,
            self.soil.surcharge_pa,
            self.soil.adhesion_pa,
        )
        prm[_A0], prm[_DA] = a_min, (alphas[1] - alphas[0])
        prm[_AMIN], prm[_AMAX] = a_min, a_hi
        prm[_LOOK] = s.lookahead_m
        prm[_NTAB] = nt
        prm[_MODE] = _MODES[self.resistance]
        prm[_TB] = s.bottom_angle_rad
        prm[_T0] = s.paper_start_time_s
        prm[_CAP] = s.heaped_capacity_m3
        prm[_OX], prm[_OY], prm[_OZ] = s.opening_normal
        prm[_TILT] = s.dump_tilt_angle_rad
        prm[_RAMP] = s.dump_ramp_rad
        prm[_RATE] = s.dump_rate_m3_s
        prm[_SPREAD] = s.dump_spread_radius_m
        prm[_CUT] = 1.0 if self.cutting else 0.0
        prm[_FX], prm[_FY], prm[_FZ] = s.face_direction
        phi = self.soil.friction_angle_rad
        prm[_SIDE] = (1.0 - math.sin(phi)) * math.tan(self.soil.soil_tool_friction_rad)   # K0 tan δ_s (Jaky)
        prm[_LSIDE] = s.side_wall_length_m
        prm[_TEETH] = s.teeth_tip_area_m2
        prm[_NQB], prm[_NCB] = bearing_capacity_factors(phi)
        prm[_QPAY] = self.soil.density_kg_m3 * s.gravity_m_s2 / (s.width_m * s.floor_length_m)
        prm[_TAB:] = table.ravel()
        prm.setflags(write=False)
        self._prm = prm
        self._state = np.zeros(_NSTATE)
        self._out = np.zeros(6)  # world force, then the same in the bucket frame
        self._density = float(self.soil.density_kg_m3)
        self.reset()

    # ---- state -----------------------------------------------------------------------------------
    def reset(self) -> None:
        """Flat terrain, empty bucket, zero counters and clock."""
        self.terrain.reset()
        self._state[:] = 0.0
        self._out[:] = 0.0

    @property
    def removed_volume_m3(self) -> float:
        """Total volume cut out of the terrain into the bucket (m³, in situ)."""
        return float(self._state[_S_REMOVED])

    @property
    def dumped_volume_m3(self) -> float:
        """Total volume dumped back onto the terrain (m³)."""
        return float(self._state[_S_DUMPED])

    @property
    def lost_volume_m3(self) -> float:
        """Total volume dumped off the grid, which the terrain cannot hold (m³)."""
        return float(self._state[_S_LOST])

    @property
    def payload_mass_kg(self) -> float:
        """Mass of the soil in the bucket (kg), for ``ModelData.set_payload``."""
        return float(self._state[_S_PAYLOAD]) * self.soil.density_kg_m3

    @property
    def payload_volume_m3(self) -> float:
        """In-situ volume of the soil in the bucket (m³)."""
        return float(self._state[_S_PAYLOAD])

    @property
    def payload_centre_m(self) -> np.ndarray:
        """Mass centre of the soil in the bucket, bucket frame, relative to O4 (m; read-only)."""
        return self.settings.payload_centre_m

    @property
    def cutting_depth_m(self) -> float:
        """Depth of the cutting edge below the surface in front of it at the last step's start, or the last
        :meth:`advance` (m)."""
        return float(self._state[_S_DEPTH])

    @property
    def dissipated_energy_j(self) -> float:
        """The work done against the soil (J): Σ −F·ΔK over the coupled steps (F held over each, ΔK the tip's
        displacement in it), Σ −F·v dt over :meth:`advance`.

        With ``fee`` the soil only takes energy: F·v <= 0 when sliding, zero work when stuck. The ``paper``
        force is prescribed in time, not dissipative by construction: there this is the work done against it,
        either sign.
        """
        return float(self._state[_S_DISSIPATED])

    @property
    def tip_stuck(self) -> bool:
        """Whether the tip stuck in the soil in the last coupled step (the set-valued resistance held it)."""
        return bool(self._state[_S_STUCK])

    @property
    def tip_force_world_n(self) -> np.ndarray:
        """The resistance at K held over the last step (or at the last :meth:`advance`), world frame (N; a
        copy)."""
        return self._out[:3].copy()  # type: ignore[no-any-return]  # numpy's stubs: Any

    @property
    def tip_force_bucket_n(self) -> np.ndarray:
        """The same force in the bucket frame, A_{-1,4}ᵀ F (N; a copy)."""
        return self._out[3:].copy()  # type: ignore[no-any-return]  # numpy's stubs: Any

    @property
    def terrain_heights_m(self) -> np.ndarray:
        """The height grid: heights[i, j] at (terrain.x_m[i], terrain.y_m[j]) (m; live array)."""
        return self.terrain.heights

    # ---- the per-step path -----------------------------------------------------------------------
    def resistance_force_n(
        self,
        time_s: float,
        tip_position_m: np.ndarray,
        tip_velocity_m_s: np.ndarray,
        bucket_rotation: np.ndarray,
    ) -> np.ndarray:
        """The soil's force on a bucket whose tip K moves at V_K (prescribed: the resistance it slides against,
        −F_w L t^, t^ = V_K/|V_K|), world frame (N), shape (3,). Zero at rest, where the force is set-valued
        (whatever holds the tip, up to F_w: the coupled step, :mod:`.stall`).

        Args:
            time_s: simulation time (s); used by the ``paper`` model only.
            tip_position_m: K in Oxyz (m), float64 (3,).
            tip_velocity_m_s: V_K in Oxyz (m/s), float64 (3,).
            bucket_rotation: A_{-1,4}, bucket frame -> world, float64 (3, 3).
        """
        out = np.empty(3)
        _force_kernel(
            tip_position_m,
            tip_velocity_m_s,
            bucket_rotation,
            self.terrain.heights,
            self._prm,
            time_s,
            float(self._state[_S_PAYLOAD]),
            out,
        )
        return out

    def advance(
        self,
        dt_s: float,
        tip_position_m: np.ndarray,
        tip_velocity_m_s: np.ndarray,
        bucket_rotation: np.ndarray,
        *,
        time_s: float | None = None,
    ) -> None:
        """One physics step of a kinematically driven tip (scripted tests): record the force, cut the terrain,
        fill or empty the bucket.

        Call once per step with the state at the end of the step. The cut soil enters the bucket up
        to its heaped capacity (a full bucket cuts no more); the bucket empties at
        ``dump.rate_m3_s`` once its opening tilts past ``dump.tilt_angle_rad`` from straight up with
        the edge out of the soil, and the soil lands on a disc of the terrain under K.

        Args:
            dt_s: step (s).
            tip_position_m, tip_velocity_m_s, bucket_rotation: as for :meth:`resistance_force_n`.
            time_s: simulation time at the end of the step (s), the ``paper`` model's clock;
                None: the model's own clock, Σ dt since :meth:`reset`.

        Afterwards :attr:`tip_force_world_n` is the force at K for this state: what
        :meth:`resistance_force_n` returns for it.
        """
        _advance_kernel(
            tip_position_m,
            tip_velocity_m_s,
            bucket_rotation,
            self.terrain.heights,
            self._prm,
            self._state,
            dt_s,
            math.nan if time_s is None else time_s,
            self._out,
        )

    def steps_with(self, data: ModelData, q: np.ndarray, qd: np.ndarray, dt_s: float, steps: int,
                   first_step: int, actuators: np.ndarray, tip_force_n: np.ndarray, ring: np.ndarray = _NO_RECORD,
                   period: int = 0, record_from: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """``steps`` physics steps of `data`'s model with its payload (``data.loaded``) coupled to the soil in one
        compiled call (the simulator's path): each an RK4 step with the set-valued resistance decided at its start
        and held over it (the tip sticks while the soil can hold what pushes it, slides against F_w otherwise:
        :mod:`.stall`), the edge cutting or the bucket dumping at the step's start state; the last step's force is
        left in `tip_force_n` (updated in place); the bucket's payload in `data` follows the soil in steps of
        PAYLOAD_RESOLUTION_KG (``data.set_payload``). The same to the last bit as ``steps`` calls with ``steps=1``.

        Args:
            first_step: the steps done before these (step i starts at (first_step + i) dt_s: the ``paper``
                model's clock).
            ring, period, record_from: the sensors' record of the steps that are multiples of ``period`` (0:
                none), counted from ``record_from`` (``Simulator.step``).

        Returns:
            (q, qd) after the steps.
        """
        p = data.model.params
        q, qd, payload = _coupled_steps_kernel(
            q, qd, dt_s, steps, first_step, actuators, tip_force_n, self.terrain.heights, self._prm, self._state,
            self._out, data.loaded.bound_parameters, self._density, self.payload_centre_m,
            (p.mass_kg[4], p.com_m[4], p.inertia_kg_m2[4]), data.payload_mass_kg, ring, period, record_from)
        if payload != data.payload_mass_kg:    # the kernel re-formed the inertia: the data's record of it
            data.set_payload(payload, self.payload_centre_m)
        return q, qd




def bench_soil(
    n: int = 10000, *, repeats: int = 5, config: Mapping[str, Any] | None = None
) -> dict[str, float]:
    """Time the per-step path at the default terrain resolution, the edge 0.2 m deep and cutting.

    Args:
        n: calls per timing run; repeats: runs (the best is reported); config: the soil section.

    Returns:
        ``{'resistance_force_us': µs per resistance_force_n call,
        'advance_us': µs per advance call}``.
    """
    model = SoilModel(config if config is not None else {'bucket': {'heaped_capacity_m3': 1e9}})
    h = model.terrain.base_height_m
    # bucket turned about x so that its bottom b points along +y, 40 deg below the horizontal
    b = model.bottom_direction
    ang = -math.radians(40.0) - math.atan2(b[2], b[1])
    c, s = math.cos(ang), math.sin(ang)
    R = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    p = np.array([0.0, 3.0, h - 0.2])
    v = np.array([0.0, 0.2, 0.0])
    model.resistance_force_n(0.0, p, v, R)  # compile / load the kernels
    model.advance(1e-3, p, v, R)
    dt = 1e-3
    best_force = best_advance = math.inf
    for _ in range(repeats):  # best of the repeats: the least disturbed by other processes
        t0 = time.perf_counter()
        for _ in range(n):
            model.resistance_force_n(0.0, p, v, R)
        t1 = time.perf_counter()
        model.reset()
        q = p.copy()
        for _ in range(n):
            q[1] += v[1] * dt  # cutting fresh soil at every step
            model.advance(dt, q, v, R)
        t2 = time.perf_counter()
        best_force = min(best_force, (t1 - t0) / n)
        best_advance = min(best_advance, (t2 - t1) / n)
    return {'resistance_force_us': best_force * 1e6, 'advance_us': best_advance * 1e6}




def load_soil(model: ExcavatorModel, path: str | os.PathLike[str] | None = None, *,
              overrides: Mapping[str, Any] | None = None) -> SoilModel:
    """The soil model for a machine: the ``soil:`` section of a YAML file (None: the packaged
    ``config/soil.yaml``) over what the machine's model file defines, with `overrides` merged over it
    (:func:`~excavator_dynamics.soil.config.soil_section`).

    Raises:
        ConfigError: naming the file and the field.
    """
    section, p = soil_section(model, path, overrides=overrides)
    try:
        return SoilModel(section)
    except ConfigError as exc:
        raise ConfigError(f'{p}: {exc}') from None
