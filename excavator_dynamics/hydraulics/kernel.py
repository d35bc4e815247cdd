"""Compiled kernels of the hydraulic circuit: orifice flows, chamber pressures, forces, the coupled step.

Nodes (pressures, Pa): 2 f and 2 f + 1 are chambers a and b of function f (0 slew motor, 1 boom, 2 arm,
3 bucket cylinder), node 8 the pump line; the tank is at a fixed pressure. Per node, flow continuity with
the oil's effective bulk modulus beta (Merritt 1967, the continuity equation of a compressible volume):

    dp_i/dt = beta / V_i (sum of the flows into i - A_i dx/dt)

with V_i the chamber's volume at the current stroke. Orifices are turbulent, Q = C_d a sqrt(2 dp / rho),
with the square root made smooth below the transition pressure dp_t:
Q = C_d a sqrt(2/rho) dp / (dp^2 + dp_t^2)^(1/4), exact to 0.1 % above 20 dp_t.

The pressure update is linearly implicit (Rosenbrock-Euler: (I - h J) dp = h f, J = df/dp), L-stable for
the orifice-volume time constants that are far below the step, halved where a valve would switch within
it (pressure_step); the mechanical motion dx/dt is held over
the step, so the pressure-mass oscillation is integrated like symplectic Euler: stable for
omega_h dt < 2 (excavator_dynamics.hydraulics.circuit.stability_margin).
"""
from __future__ import annotations

import math

import numpy as np

from ..dynamics import kernel as k
from ..dynamics.packing import unpack
from ..dynamics.kernel import njit
from ..dynamics.views import keep_alive, unowned, window

_CACHE = True
NODES = 9
PUMP = 8
# the scalars of the circuit, packed for the kernels (HydraulicCircuit._pack)
BETA, RHO, DPT, TANK, QMAX, PMAX, MARGIN, BAND, VPUMP, MAIN, KREL, CD, TAU, OVERLAP = range(14)
N_SCALARS = 14
MAX_HALVINGS = 6        # a pressure step that switches a valve is halved down to h / 2^6 at most
MIN_FRACTION = 0.5 ** MAX_HALVINGS
# the columns of the per-function table fp (4, N_COLUMNS): areas (m^2; the motor's m^3/rad), swept (1 for a
# cylinder), dead volumes, strokes at the end stops, valve areas, port relief, leakages, friction
(A_A, A_B, SWEPT, DEAD_A, DEAD_B, S_MIN, S_MAX, A_IN, A_OUT_A, A_OUT_B, RELIEF, LEAK, LEAK_INT,
 F_COULOMB, F_STATIC, V_STRIBECK, F_VISCOUS, V_SMOOTH) = range(18)
N_COLUMNS = 18
# the circuit's state vector: pressures (NODES), spool positions (4), spool commands (4)
U0, UCMD0, N_STATE = NODES, NODES + 4, NODES + 8


@njit(cache=_CACHE, inline='always')
def orifice(c, dp, dpt):
    """Smoothed turbulent orifice flow c dp / (dp^2 + dpt^2)^(1/4) and its slope dQ/d(dp) (>= 0);
    c = C_d a sqrt(2 / rho)."""
    r = dp * dp + dpt * dpt
    q4 = 1.0 / math.sqrt(math.sqrt(r))
    return c * dp * q4, c * q4 * (0.5 * dp * dp + dpt * dpt) / r


@njit(cache=_CACHE, inline='always')
def _link(i, j, q, g, stiff, f, jac):
    """Flow q (m^3/s) from node i to node j (j < 0: the tank) with slope g = dq/d(p_i - p_j); stiff (9,)
    holds each node's beta / V."""
    ci = stiff[i]
    f[i] -= q * ci
    jac[i, i] -= g * ci
    if j >= 0:
        cj = stiff[j]
        f[j] += q * cj
        jac[i, j] += g * ci
        jac[j, j] -= g * cj
        jac[j, i] += g * cj


@njit(cache=_CACHE)
def workspace():
    """Scratch arrays for the kernels, made once per call from Python: the rates and their Jacobian, and
    rows for the solver, the trial pressures, the nodes' stiffness beta / V and the powers."""
    return np.empty(NODES), np.empty((NODES, NODES)), np.empty((7, NODES))


@njit(cache=_CACHE)
def volumes(x, sc, fp, vol):
    """Chamber volumes (m^3) at the strokes x into vol (9,): V_a = dead_a + A_a (s - s_min),
    V_b = dead_b + A_b (s_max - s) for a cylinder (the motor's are constant), and the pump line's volume."""
    for f in range(4):
        r = fp[f]
        vol[2 * f] = r[DEAD_A] + r[SWEPT] * r[A_A] * max(x[f] - r[S_MIN], 0.0)
        vol[2 * f + 1] = r[DEAD_B] + r[SWEPT] * r[A_B] * max(r[S_MAX] - x[f], 0.0)
    vol[PUMP] = sc[VPUMP]


@njit(cache=_CACHE)
def rates(p, u, xd, stiff, sc, fp, f, jac, power, flows):
    """Into f, jac, power, with stiff (9,) = beta / V_i of each node (Pa/m^3: the volumes are held over a
    step, so the divisions are done once): dp/dt (9,), its Jacobian J = d(dp/dt)/dp (9, 9), the powers (W, against tank pressure):
    [pump (p_P - p_T) Q_P, throttling (sum of Q dp over every orifice, leak and relief), mechanical
    (sum of ((p_a - p_T) A_a - (p_b - p_T) A_b) dx/dt), pump flow Q_P (m^3/s)]; returns the mode: a number
    that changes whenever a valve switches (a load check, a relief, the regulator's limits, the sensed port).

    The anti-cavitation make-up valves are ideal check valves from the tank: a chamber at tank pressure
    whose net flow is outward is fed the deficit, so no pressure goes below the tank's.

    Without ``flows`` only the mode is returned (f, jac and power are left alone): what a trial state needs,
    at half the cost, since it takes no orifice's root.
    """
    tank, dpt = sc[TANK], sc[DPT]
    root = sc[CD] * math.sqrt(2.0 / sc[RHO])
    if flows:
        f[:] = 0.0
        jac[:, :] = 0.0
        power[:4] = 0.0
    loss = 0.0
    ls_node = -1
    ls_p = tank
    mode = 0
    for fn in range(4):
        a, b = 2 * fn, 2 * fn + 1
        r = fp[fn]
        opening = max(abs(u[fn]) - sc[OVERLAP], 0.0) / (1.0 - sc[OVERLAP])
        if opening > 0.0:
            port_in, port_out, out_area = (a, b, r[A_OUT_B]) if u[fn] > 0.0 else (b, a, r[A_OUT_A])
            dp = p[PUMP] - p[port_in]
            if dp < 0.0:                         # the load check valve: no flow back into the pump line
                mode += 1 << fn
            elif flows:
                q, g = orifice(root * opening * r[A_IN], dp, dpt)
                _link(PUMP, port_in, q, g, stiff, f, jac)
                loss += q * dp
            if flows:
                q, g = orifice(root * opening * out_area, p[port_out] - tank, dpt)
                _link(port_out, -1, q, g, stiff, f, jac)
                loss += q * (p[port_out] - tank)
            if p[port_in] > ls_p:                # the shuttle network senses the highest working port
                ls_p, ls_node = p[port_in], port_in
        for i in (a, b):
            over = p[i] - r[RELIEF]             # port relief: cracking pressure, finite gradient
            if over > 0.0:
                mode += 1 << (4 + i)
            if not flows:
                continue
            dp = p[i] - tank                     # spool clearance leakage to tank
            _link(i, -1, r[LEAK] * dp, r[LEAK], stiff, f, jac)
            loss += r[LEAK] * dp * dp
            if over > 0.0:
                _link(i, -1, sc[KREL] * over, sc[KREL], stiff, f, jac)
                loss += sc[KREL] * over * (p[i] - tank)
        if not flows:
            continue
        dp = p[a] - p[b]                         # across the piston
        _link(a, b, r[LEAK_INT] * dp, r[LEAK_INT], stiff, f, jac)
        loss += r[LEAK_INT] * dp * dp
        f[a] -= r[A_A] * xd[fn] * stiff[a]
        f[b] += r[A_B] * xd[fn] * stiff[b]
        power[2] += ((p[a] - tank) * r[A_A] - (p[b] - tank) * r[A_B]) * xd[fn]
    # load-sensing pump: displacement set by a proportional regulator holding p_P at p_LS + margin (capped
    # at the main relief setting: the pressure cut-off), flow limited by the maximum and the engine's power
    p_set = ls_p + sc[MARGIN]
    d_set = 1.0
    if p_set > sc[MAIN]:
        p_set, d_set = sc[MAIN], 0.0
        mode += 1 << 12
    pp = max(p[PUMP], 1.0)
    q_lim, dq_lim = sc[QMAX], 0.0
    if sc[PMAX] / pp < q_lim:
        q_lim, dq_lim = sc[PMAX] / pp, -sc[PMAX] / (pp * pp)
        mode += 1 << 13
    eps = (p_set - p[PUMP]) / sc[BAND]
    d_eps = 1.0 / sc[BAND]
    if eps >= 1.0:
        eps, d_eps = 1.0, 0.0
        mode += 1 << 14
    elif eps <= 0.0:
        eps, d_eps = 0.0, 0.0
        mode += 1 << 15
    over = p[PUMP] - sc[MAIN]
    if over > 0.0:
        mode += 1 << 16
    mode += (ls_node + 1) << 17
    if not flows:
        return mode
    q_pump = eps * q_lim
    cp = stiff[PUMP]
    f[PUMP] += q_pump * cp
    jac[PUMP, PUMP] += (-d_eps * q_lim + eps * dq_lim) * cp
    if ls_node >= 0:
        jac[PUMP, ls_node] += d_eps * d_set * q_lim * cp
    if over > 0.0:
        _link(PUMP, -1, sc[KREL] * over, sc[KREL], stiff, f, jac)
        loss += sc[KREL] * over * (p[PUMP] - tank)
    for i in range(PUMP):                        # the make-up check valves
        if p[i] <= tank and f[i] < 0.0:
            f[i] = 0.0
            for j in range(NODES):
                jac[i, j] = 0.0
    power[0] = (p[PUMP] - tank) * q_pump
    power[1] = loss
    power[3] = q_pump
    return mode


@njit(cache=_CACHE)
def _implicit_solve(h, jac, rhs, dp, y, z):
    """dp with (I - h J) dp = rhs (into dp; y, z scratch), by the circuit's structure: each function's two
    chambers couple to each other and to the pump line only, so the pump line's equation is eliminated last
    (a Schur complement). I - h J is strictly diagonally dominant by rows (every flow takes from its row's
    diagonal what it adds off it), so the 2 x 2 blocks and the complement are never singular."""
    d_pump = 1.0 - h * jac[PUMP, PUMP]
    b_pump = rhs[PUMP]
    for fn in range(4):
        a, b = 2 * fn, 2 * fn + 1
        m00, m01 = 1.0 - h * jac[a, a], -h * jac[a, b]
        m10, m11 = -h * jac[b, a], 1.0 - h * jac[b, b]
        det = m00 * m11 - m01 * m10
        ra, rb = rhs[a], rhs[b]                       # the block's right-hand side ...
        ca, cb = -h * jac[a, PUMP], -h * jac[b, PUMP]  # ... and its column to the pump line
        y[a], y[b] = (m11 * ra - m01 * rb) / det, (m00 * rb - m10 * ra) / det
        z[a], z[b] = (m11 * ca - m01 * cb) / det, (m00 * cb - m10 * ca) / det
        for i in (a, b):
            d_pump -= -h * jac[PUMP, i] * z[i]
            b_pump -= -h * jac[PUMP, i] * y[i]
    dp[PUMP] = b_pump / d_pump
    for i in range(PUMP):
        dp[i] = y[i] - z[i] * dp[PUMP]


@njit(cache=_CACHE)
def pressure_step(dt, substeps, state, x, xd, sc, fp, ws):
    """Advance the spools (first-order lag, exact) and the pressures over dt with the strokes x and speeds
    xd held; the state is updated in place.

    Per sub-step h the pressures take linearly implicit Euler steps, (I - h J) dp = h f. The linearisation
    holds while no valve switches; where one would within a step (a load check or a relief opening, the
    pump regulator reaching its set point), the step is halved until none does or it is h / 2^MAX_HALVINGS,
    which then crosses the switch, and the rest of h follows. The make-up valves and the pump line's floor
    clamp at tank pressure. ``ws`` is :func:`workspace`'s scratch.
    """
    fs, jac, rows = unowned(ws[0]), unowned(ws[1]), unowned(ws[2])    # views without reference counts
    state, x, xd, sc, fp = unowned(state), unowned(x), unowned(xd), unowned(sc), unowned(fp)
    dp, y, z, trial, stiff, power, rhs = rows[0], rows[1], rows[2], rows[3], rows[4], rows[5], rows[6]
    h = dt / substeps
    lag = math.exp(-h / sc[TAU])
    volumes(x, sc, fp, stiff)
    for i in range(NODES):                               # the volumes are held over the step: beta / V once
        stiff[i] = sc[BETA] / stiff[i]
    p = window(state, 0, (NODES,))
    u = window(state, U0, (4,))
    for _ in range(substeps):
        for fn in range(4):
            u[fn] = state[UCMD0 + fn] + (u[fn] - state[UCMD0 + fn]) * lag
        mode = rates(p, u, xd, stiff, sc, fp, fs, jac, power, True)   # fs, jac: the rates at p
        left = h
        step = h
        while left > 0.0:
            step = min(step, left)
            for i in range(NODES):
                rhs[i] = step * fs[i]
            _implicit_solve(step, jac, rhs, dp, y, z)
            for i in range(NODES):
                trial[i] = max(p[i] + dp[i], sc[TANK])   # ideal make-up (chambers), the pump line's floor
            mode1 = rates(trial, u, xd, stiff, sc, fp, fs, jac, power, False)   # did a valve switch?
            if mode1 != mode and step > h * MIN_FRACTION:
                step *= 0.5
                continue
            p[:] = trial
            left -= step
            mode = mode1
            if left > 0.0:                               # the rest of h starts from here
                rates(p, u, xd, stiff, sc, fp, fs, jac, power, True)
            step *= 2.0


@njit(cache=_CACHE)
def actuator_forces(p, xd, fp, out):
    """Slew torque (N m) and cylinder forces (N, positive extends) into out (4,): p_a A_a - p_b A_b minus
    friction [F_c + (F_s - F_c) exp(-(v / v_s)^2)] tanh(v / v_t) + b v (Coulomb, Stribeck, viscous)."""
    for fn in range(4):
        v = xd[fn]
        r = fp[fn]
        stribeck = r[F_COULOMB] + (r[F_STATIC] - r[F_COULOMB]) * math.exp(-(v / r[V_STRIBECK]) ** 2)
        out[fn] = (p[2 * fn] * r[A_A] - p[2 * fn + 1] * r[A_B]
                   - stribeck * math.tanh(v / r[V_SMOOTH]) - r[F_VISCOUS] * v)


@njit(cache=_CACHE, inline='always')
def _strokes_into(q, qd, anchors, links, branch, ell, axes, geo, x, xd):
    """x (4,) = slew angle, cylinder lengths; xd (4,) their rates (rad/s, m/s), eqs. (20)-(22), (32), into
    x and xd; geo is unowned scratch of GEO_SIZE."""
    j0 = q.shape[0] - 4
    arot = window(geo, 0, (5, 3, 3))
    s = window(geo, 45, (3,))
    ds = window(geo, 48, (3,))
    for i in range(2, 5):
        k._rodrigues_into(axes[i], q[j0 + i - 1], arot[i])
    k._cylinders_into(anchors, links, branch, ell, axes, arot, s, ds, window(geo, 51, (2, 3)))
    x[0], xd[0] = q[j0], qd[j0]
    for c in range(3):
        x[c + 1] = s[c]
        xd[c + 1] = ds[c] * qd[j0 + c + 1]


GEO_SIZE = 57           # the strokes' scratch: A^r_i (5, 3, 3), s (3,), ds (3,), the four-bar's (2, 3)


@njit(cache=_CACHE)
def strokes_and_speeds(q, qd, anchors, links, branch, ell, axes):
    """x (4,) = slew angle, cylinder lengths; xd (4,) their rates (rad/s, m/s), eqs. (20)-(22), (32)."""
    geo = np.empty(GEO_SIZE)
    x = np.empty(4)
    xd = np.empty(4)
    _strokes_into(unowned(q), unowned(qd), unowned(anchors), unowned(links), branch, unowned(ell),
                  unowned(axes), unowned(geo), unowned(x), unowned(xd))
    keep_alive(geo)
    return x, xd


@njit(cache=_CACHE)
def hydraulic_update(q, qd, dt, substeps, state, actuators, sc, fp, ws, anchors, links, branch, ell, axes):
    """One step of the circuit at the mechanical state (q, qd): spools and pressures advanced over dt, the
    actuator forces for the coming mechanical step written into `actuators` (4,)."""
    x, xd = strokes_and_speeds(q, qd, anchors, links, branch, ell, axes)
    pressure_step(dt, substeps, state, x, xd, sc, fp, ws)
    actuator_forces(state[:NODES], xd, fp, actuators)


@njit(cache=_CACHE)
def hydraulic_rk4_steps(q, qd, dt, steps, substeps, state, actuators, tip_force, sc, fp, bound, q_out, qd_out):
    """`steps` physics steps from (q, qd) into (q_out, qd_out): the circuit's update at the step's start
    state, then one RK4 step of the mechanics with the resulting actuator forces held (the force-driven
    step, unchanged). ``bound`` is the model's ``bound_parameters`` (dynamics/packing.py: one argument to
    dispatch instead of 21), which the RK4 step takes as it is; unpacked here for the cylinder geometry.
    The outputs come preallocated, as ``model.rk4``'s do (boxing two new arrays back to Python cost more
    than the circuit's update); one scratch array is allocated per call and every array passed on as an
    unowned view (dynamics/views.py), so the loop counts no references."""
    model_args = unpack(bound)
    ell, axes, anchors, links, branch = (model_args[4], model_args[6], model_args[8], model_args[9],
                                         model_args[10])
    n = q.shape[0]
    o = k.workspace_size(n)
    scratch = np.empty(o + GEO_SIZE + 8 + 8 * NODES + NODES * NODES)
    rk_ws = window(scratch, 0, (o,))
    geo = window(scratch, o, (GEO_SIZE,))
    x = window(scratch, o + GEO_SIZE, (4,))
    xd = window(scratch, o + GEO_SIZE + 4, (4,))
    o += GEO_SIZE + 8                                    # then :func:`workspace`'s three arrays
    ws = (window(scratch, o, (NODES,)), window(scratch, o + NODES, (NODES, NODES)),
          window(scratch, o + NODES + NODES * NODES, (7, NODES)))
    y, v, act, tip = window(q_out, 0, (n,)), window(qd_out, 0, (n,)), unowned(actuators), unowned(tip_force)
    for i in range(n):
        y[i] = q[i]
        v[i] = qd[i]
    for _ in range(steps):
        _strokes_into(y, v, anchors, links, branch, ell, axes, geo, x, xd)
        pressure_step(dt, substeps, state, x, xd, sc, fp, ws)
        actuator_forces(state, xd, fp, act)
        k._rk4_into(bound, y, v, dt, 1, act, tip, rk_ws, y, v)
    keep_alive(scratch)
