"""Compiled kernels of the hydraulic circuit: orifice flows, chamber pressures, forces, the coupled step.

Nodes (pressures, Pa): 2 f and 2 f + 1 are chambers a and b of function f (0 slew motor, 1 boom, 2 arm,
3 bucket cylinder), nodes 8 and 9 the lines of pumps 1 and 2; the tank is at a fixed pressure. Per node, flow
continuity with the oil's effective bulk modulus beta (Merritt 1967, the continuity equation of a compressible volume):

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

from ..conventions import FloatArray
from ..dynamics import kernel as k
from ..dynamics.kernel import njit
from ..dynamics.packing import unpack
from ..dynamics.views import assign, contiguous, keep_alive, unowned, window

_CACHE = True
NODES = 10
PUMP = 8                # pump 1's line; pump 2's is PUMP + 1
N_PUMPS = 2
CURVE_POINTS = 8        # the spool's stroke-to-area table holds up to this many points
# the scalars of the circuit, packed for the kernels (HydraulicCircuit.__init__); the stroke-to-area table
# at CURVE_S (strokes) and CURVE_A (area fractions), N_CURVE points of it used; LAG_H .. LAG_GAIN the spools'
# lag factors for the last step length (_advance_spools keeps them: two exponentials less a step)
(BETA, RHO, DPT, TANK, QMAX, PMAX, MARGIN, BAND, VPUMP, MAIN, KREL, CD, TAU, TAU_PILOT, P_VAPOUR, MU_CRACK,
 MU_GRADIENT, N_CURVE, LAG_H, LAG_P, LAG_S, LAG_GAIN) = range(22)
CURVE_S = 22
CURVE_A = CURVE_S + CURVE_POINTS
N_SCALARS = CURVE_A + CURVE_POINTS
MAX_HALVINGS = 6        # a pressure step that switches a valve is halved down to h / 2^6 at most
MIN_FRACTION = 0.5 ** MAX_HALVINGS
# the columns of the per-function table fp (4, N_COLUMNS): areas (m^2; the motor's m^3/rad), swept (1 for a
# cylinder), dead volumes, strokes at the end stops, valve areas at full spool (meter-in from pump 1 to
# port a (u > 0) and to b (u < 0), the same from pump 2; meter-out a -> T (u < 0) and b -> T (u > 0)),
# port relief, leakages, friction
(A_A, A_B, SWEPT, DEAD_A, DEAD_B, S_MIN, S_MAX, A_IN1_A, A_IN1_B, A_IN2_A, A_IN2_B, A_OUT_A, A_OUT_B, RELIEF,
 LEAK, LEAK_INT, F_COULOMB, F_STATIC, V_STRIBECK, F_VISCOUS, V_SMOOTH) = range(21)
N_COLUMNS = 21
# the circuit's state vector: pressures (NODES), spool positions (4), pilot pressures (4, as the spool
# travel they ask for), spool commands (4: the levers)
U0, PILOT0, UCMD0, N_STATE = NODES, NODES + 4, NODES + 8, NODES + 12
# the mode's bits (rates): a load check closed (pump k to function f) 0-7, a port relief open 8-15, a make-up
# valve open 16-23, pump k's regulator (cut-off, full stroke, zero stroke, main relief open) 24 + 4 k ..,
# the power limit 32, a chamber at vapour pressure 33-40, the sensed port of pump k + 1 from 41 + 4 k


@njit(cache=_CACHE, inline='always')
def orifice(c: float, dp: float, dpt: float) -> tuple[float, float]:
    """Smoothed turbulent orifice flow c dp / (dp^2 + dpt^2)^(1/4) and its slope dQ/d(dp) (>= 0);
    c = C_d a sqrt(2 / rho)."""
    r = dp * dp + dpt * dpt
    q4 = 1.0 / math.sqrt(math.sqrt(r))
    return c * dp * q4, c * q4 * (0.5 * dp * dp + dpt * dpt) / r


@njit(cache=_CACHE, inline='always')
def _link(i: int, j: int, q: float, g: float, stiff: FloatArray, f: FloatArray, jac: FloatArray) -> None:
    """Flow q (m^3/s) from node i to node j (j < 0: the tank) with slope g = dq/d(p_i - p_j); stiff (10,)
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
def workspace() -> tuple[FloatArray, FloatArray, FloatArray]:
    """Scratch arrays for the kernels, made once per call from Python: the rates and their Jacobian, and
    rows for the solver, the trial pressures, the nodes' stiffness beta / V and the powers."""
    return np.empty(NODES), np.empty((NODES, NODES)), np.empty((9, NODES))


@njit(cache=_CACHE)
def volumes(x: FloatArray, sc: FloatArray, fp: FloatArray, vol: FloatArray) -> None:
    """Chamber volumes (m^3) at the strokes x into vol (10,): V_a = dead_a + A_a (s - s_min),
    V_b = dead_b + A_b (s_max - s) for a cylinder (the motor's are constant), and the pump lines' volumes."""
    for f in range(4):
        r = fp[f]
        vol[2 * f] = r[DEAD_A] + r[SWEPT] * r[A_A] * max(x[f] - r[S_MIN], 0.0)
        vol[2 * f + 1] = r[DEAD_B] + r[SWEPT] * r[A_B] * max(r[S_MAX] - x[f], 0.0)
    vol[PUMP] = sc[VPUMP]
    vol[PUMP + 1] = sc[VPUMP]


@njit(cache=_CACHE, inline='always')
def area_fraction(stroke: float, sc: FloatArray) -> float:
    """The fraction of a valve's full-spool area open at the spool stroke |u| (the stroke-to-area table of
    sc, interpolated linearly; zero over the overlap it starts with)."""
    n = int(sc[N_CURVE])
    if stroke <= sc[CURVE_S]:
        return sc[CURVE_A]  # type: ignore[no-any-return]  # an array element: Any to numpy's stubs
    for i in range(1, n):
        s1 = sc[CURVE_S + i]
        if stroke <= s1:
            s0 = sc[CURVE_S + i - 1]
            a0 = sc[CURVE_A + i - 1]
            return a0 + (sc[CURVE_A + i] - a0) * (stroke - s0) / (s1 - s0)  # type: ignore[no-any-return]  # an array element: Any to numpy's stubs
    return sc[CURVE_A + n - 1]  # type: ignore[no-any-return]  # an array element: Any to numpy's stubs


@njit(cache=_CACHE)
def openings(u: FloatArray, sc: FloatArray, out: FloatArray) -> None:
    """Each spool's open fraction of its valve areas, signed as the spool (u > 0: P -> a, b -> T), into out (4,)."""
    for fn in range(4):
        a = area_fraction(abs(u[fn]), sc)
        out[fn] = a if u[fn] > 0.0 else -a


@njit(cache=_CACHE)
def rates(p: FloatArray, o: FloatArray, xd: FloatArray, stiff: FloatArray, sc: FloatArray, fp: FloatArray,
          f: FloatArray, jac: FloatArray, power: FloatArray, flows: bool) -> int:
    """Into f, jac, power, with o (4,) the spools' signed open fractions (:func:`openings`), stiff (10,) =
    beta / V_i of each node (Pa/m^3: the volumes are held over a step, so the divisions are done once):
    dp/dt (10,), its Jacobian J = d(dp/dt)/dp (10, 10), the powers (W, against tank pressure):
    [pump (sum of (p_P - p_T) Q_P over both pumps), losses (sum of Q dp over every orifice, leak, relief and
    make-up valve, and the work lost to cavities), mechanical (sum of ((p_a - p_T) A_a - (p_b - p_T) A_b)
    dx/dt), pump flow (both pumps, m^3/s)]; returns the mode: a number that changes whenever a valve
    switches (the bits are listed at the top of this module).

    Each function's spool opens P -> a, b -> T for u > 0 and P -> b, a -> T for u < 0, from each pump that
    feeds it in that direction (its meter-in areas), each pump with a load check valve. The make-up valves
    feed a chamber from the tank line once it is p_crack below it, Q = K (p_T - p_crack - p) (finite
    gradient); a chamber at vapour pressure whose net flow is still outward cavitates: the deficit becomes
    vapour and the chamber's pressure stays there (its volume's work is counted as lost).

    Without ``flows`` only the mode is returned (f, jac and power are left alone): what a trial state needs,
    at half the cost, since it takes no orifice's root.
    """
    tank, dpt = sc[TANK], sc[DPT]
    root = sc[CD] * math.sqrt(2.0 / sc[RHO])
    mu_open = tank - sc[MU_CRACK]
    if flows:
        f[:] = 0.0
        _clear_jacobian(jac)
        power[:4] = 0.0
    loss = 0.0
    ls_node1, ls_node2 = -1, -1
    ls_p1, ls_p2 = tank, tank
    mode = 0
    for fn in range(4):
        a, b = 2 * fn, 2 * fn + 1
        r = fp[fn]
        opening = abs(o[fn])
        if opening > 0.0:
            if o[fn] > 0.0:
                port_in, port_out, out_area, in1, in2 = a, b, r[A_OUT_B], r[A_IN1_A], r[A_IN2_A]
            else:
                port_in, port_out, out_area, in1, in2 = b, a, r[A_OUT_A], r[A_IN1_B], r[A_IN2_B]
            for pk in range(N_PUMPS):
                area = in1 if pk == 0 else in2
                if area <= 0.0:
                    continue
                pump = PUMP + pk
                dp = p[pump] - p[port_in]
                if dp < 0.0:                     # the load check valve: no flow back into the pump line
                    mode += 1 << (2 * fn + pk)
                elif flows:
                    q, g = orifice(root * opening * area, dp, dpt)
                    _link(pump, port_in, q, g, stiff, f, jac)
                    loss += q * dp
                if pk == 0 and p[port_in] > ls_p1:   # each pump's shuttle network senses its highest port
                    ls_p1, ls_node1 = p[port_in], port_in
                elif pk == 1 and p[port_in] > ls_p2:
                    ls_p2, ls_node2 = p[port_in], port_in
            if flows:                            # the meter-out orifice
                q, g = orifice(root * opening * out_area, p[port_out] - tank, dpt)
                _link(port_out, -1, q, g, stiff, f, jac)
                loss += q * (p[port_out] - tank)
        for i in (a, b):
            over = p[i] - r[RELIEF]             # port relief: cracking pressure, finite gradient
            if over > 0.0:
                mode += 1 << (8 + i)
            under = mu_open - p[i]              # make-up valve: cracking below tank, finite gradient
            if under > 0.0:
                mode += 1 << (16 + i)
            if p[i] <= sc[P_VAPOUR]:
                mode += 1 << (33 + i)
            if not flows:
                continue
            dp = p[i] - tank                     # spool clearance leakage to tank
            _link(i, -1, r[LEAK] * dp, r[LEAK], stiff, f, jac)
            loss += r[LEAK] * dp * dp
            if over > 0.0:
                _link(i, -1, sc[KREL] * over, sc[KREL], stiff, f, jac)
                loss += sc[KREL] * over * dp
            if under > 0.0:                      # a flow from the tank: q (i -> T) < 0, the loss q dp > 0
                _link(i, -1, -sc[MU_GRADIENT] * under, sc[MU_GRADIENT], stiff, f, jac)
                loss -= sc[MU_GRADIENT] * under * dp
        if not flows:
            continue
        dp = p[a] - p[b]                         # across the piston
        _link(a, b, r[LEAK_INT] * dp, r[LEAK_INT], stiff, f, jac)
        loss += r[LEAK_INT] * dp * dp
        f[a] -= r[A_A] * xd[fn] * stiff[a]
        f[b] += r[A_B] * xd[fn] * stiff[b]
        power[2] += ((p[a] - tank) * r[A_A] - (p[b] - tank) * r[A_B]) * xd[fn]
    # two load-sensing pumps: each one's displacement set by a proportional regulator holding its line at its
    # sensed pressure + margin (capped at the main relief setting: the pressure cut-off); each one's flow
    # limited by its maximum and by the total-power control, Q_k <= P / (p_1 + p_2) (the engine's power)
    psum = max(p[PUMP] + p[PUMP + 1], 1.0)
    q_lim, dq_lim = sc[QMAX], 0.0
    if sc[PMAX] / psum < q_lim:
        q_lim, dq_lim = sc[PMAX] / psum, -sc[PMAX] / (psum * psum)
        mode += 1 << 32
    q_total = 0.0
    pump_power = 0.0
    for pk in range(N_PUMPS):
        pump = PUMP + pk
        ls_p, ls_node = (ls_p1, ls_node1) if pk == 0 else (ls_p2, ls_node2)
        bit = 24 + 4 * pk
        p_set = ls_p + sc[MARGIN]
        d_set = 1.0
        if p_set > sc[MAIN]:
            p_set, d_set = sc[MAIN], 0.0
            mode += 1 << bit
        eps = (p_set - p[pump]) / sc[BAND]
        d_eps = 1.0 / sc[BAND]
        if eps >= 1.0:
            eps, d_eps = 1.0, 0.0
            mode += 1 << (bit + 1)
        elif eps <= 0.0:
            eps, d_eps = 0.0, 0.0
            mode += 1 << (bit + 2)
        over = p[pump] - sc[MAIN]
        if over > 0.0:
            mode += 1 << (bit + 3)
        mode += (ls_node + 1) << (41 + 4 * pk)
        if not flows:
            continue
        q_pump = eps * q_lim
        cp = stiff[pump]
        f[pump] += q_pump * cp
        jac[pump, pump] += (-d_eps * q_lim + eps * dq_lim) * cp
        jac[pump, PUMP + 1 - pk] += eps * dq_lim * cp
        if ls_node >= 0:
            jac[pump, ls_node] += d_eps * d_set * q_lim * cp
        if over > 0.0:
            _link(pump, -1, sc[KREL] * over, sc[KREL], stiff, f, jac)
            loss += sc[KREL] * over * (p[pump] - tank)
        q_total += q_pump
        pump_power += (p[pump] - tank) * q_pump
    if not flows:
        return mode
    for i in range(PUMP):                        # cavitation: vapour fills what the make-up cannot
        if p[i] <= sc[P_VAPOUR] and f[i] < 0.0:
            loss += f[i] / stiff[i] * (p[i] - tank)
            f[i] = 0.0
            for j in range(NODES):
                jac[i, j] = 0.0
    power[0] = pump_power
    power[1] = loss
    power[3] = q_total
    return mode


@njit(cache=_CACHE, inline='always')
def _clear_jacobian(jac: FloatArray) -> None:
    """Zero the entries of J the circuit can fill (each function's 2 x 2 block, its rows and columns to the
    pump lines, the pump lines' 2 x 2): the only ones :func:`_implicit_solve` reads."""
    for fn in range(4):
        a, b = 2 * fn, 2 * fn + 1
        for i in (a, b):
            jac[i, a] = 0.0
            jac[i, b] = 0.0
            for node in range(PUMP, NODES):
                jac[i, node] = 0.0
                jac[node, i] = 0.0
    for i in range(PUMP, NODES):
        for node in range(PUMP, NODES):
            jac[i, node] = 0.0


@njit(cache=_CACHE)
def _implicit_solve(h: float, jac: FloatArray, rhs: FloatArray, dp: FloatArray, y: FloatArray, z1: FloatArray,
                    z2: FloatArray) -> None:
    """dp with (I - h J) dp = rhs (into dp; y, z1, z2 scratch), by the circuit's structure: each function's
    two chambers couple to each other and to the two pump lines only, so the pump lines' 2 x 2 system is
    eliminated last (a Schur complement). I - h J is strictly diagonally dominant by rows (every flow takes
    from its row's diagonal what it adds off it), so the 2 x 2 blocks and the complement are never singular."""
    p1, p2 = PUMP, PUMP + 1
    s11, s12 = 1.0 - h * jac[p1, p1], -h * jac[p1, p2]
    s21, s22 = -h * jac[p2, p1], 1.0 - h * jac[p2, p2]
    b1, b2 = rhs[p1], rhs[p2]
    for fn in range(4):
        a, b = 2 * fn, 2 * fn + 1
        m00, m01 = 1.0 - h * jac[a, a], -h * jac[a, b]
        m10, m11 = -h * jac[b, a], 1.0 - h * jac[b, b]
        det = m00 * m11 - m01 * m10
        ra, rb = rhs[a], rhs[b]                       # the block's right-hand side ...
        y[a], y[b] = (m11 * ra - m01 * rb) / det, (m00 * rb - m10 * ra) / det
        ca, cb = -h * jac[a, p1], -h * jac[b, p1]     # ... and its columns to the pump lines
        z1[a], z1[b] = (m11 * ca - m01 * cb) / det, (m00 * cb - m10 * ca) / det
        ca, cb = -h * jac[a, p2], -h * jac[b, p2]
        z2[a], z2[b] = (m11 * ca - m01 * cb) / det, (m00 * cb - m10 * ca) / det
        for i in (a, b):
            r1, r2 = -h * jac[p1, i], -h * jac[p2, i]
            s11 -= r1 * z1[i]
            s12 -= r1 * z2[i]
            s21 -= r2 * z1[i]
            s22 -= r2 * z2[i]
            b1 -= r1 * y[i]
            b2 -= r2 * y[i]
    det = s11 * s22 - s12 * s21
    dp[p1] = (s22 * b1 - s12 * b2) / det
    dp[p2] = (s11 * b2 - s21 * b1) / det
    for i in range(PUMP):
        dp[i] = y[i] - z1[i] * dp[p1] - z2[i] * dp[p2]


@njit(cache=_CACHE, inline='always')
def _advance_spools(state: FloatArray, h: float, sc: FloatArray) -> None:
    """The levers' command through the pilot stage (first order, tau_pilot) and the spool's own lag (first
    order, tau): both exact over h for a command held over it."""
    if sc[LAG_H] != h:
        tp, ts = sc[TAU_PILOT], sc[TAU]
        sc[LAG_P], sc[LAG_S] = math.exp(-h / tp), math.exp(-h / ts)
        sc[LAG_GAIN] = (tp / (tp - ts) * (sc[LAG_P] - sc[LAG_S]) if abs(tp - ts) > 1e-9 * ts
                        else h / ts * sc[LAG_S])
        sc[LAG_H] = h
    lag_p, lag_s, gain = sc[LAG_P], sc[LAG_S], sc[LAG_GAIN]
    for fn in range(4):
        c = state[UCMD0 + fn]
        e1 = state[PILOT0 + fn] - c
        state[U0 + fn] = c + (state[U0 + fn] - c) * lag_s + e1 * gain
        state[PILOT0 + fn] = c + e1 * lag_p


@njit(cache=_CACHE)
def pressure_step(dt: float, substeps: int, state: FloatArray, x: FloatArray, xd: FloatArray, sc: FloatArray,
                  fp: FloatArray, ws: tuple[FloatArray, FloatArray, FloatArray]) -> None:
    """Advance the pilot stage and spools (exact) and the pressures over dt with the strokes x and speeds
    xd held; the state is updated in place.

    Per sub-step h the pressures take linearly implicit Euler steps, (I - h J) dp = h f. The linearisation
    holds while no valve switches; where one would within a step (a load check, a relief or a make-up valve
    opening, a chamber reaching vapour pressure, a pump regulator reaching its set point), the step is halved
    until none does or it is h / 2^MAX_HALVINGS, which then crosses the switch, and the rest of h follows.
    The chambers' floor is the vapour pressure, the pump lines' the tank's. ``ws`` is :func:`workspace`'s
    scratch.
    """
    fs, jac, rows = unowned(ws[0]), unowned(ws[1]), unowned(ws[2])    # views without reference counts
    state, x, xd, sc, fp = unowned(state), unowned(x), unowned(xd), unowned(sc), unowned(fp)
    dp, y, z1, trial, stiff, power, rhs, z2 = rows[0], rows[1], rows[2], rows[3], rows[4], rows[5], rows[6], rows[7]
    o = rows[8]
    h = dt / substeps
    volumes(x, sc, fp, stiff)
    for i in range(NODES):                               # the volumes are held over the step: beta / V once
        stiff[i] = sc[BETA] / stiff[i]
    p = window(state, 0, (NODES,))
    u = window(state, U0, (4,))
    for _ in range(substeps):
        _advance_spools(state, h, sc)
        openings(u, sc, o)
        mode = rates(p, o, xd, stiff, sc, fp, fs, jac, power, True)   # fs, jac: the rates at p
        left = h
        step = h
        while left > 0.0:
            step = min(step, left)
            for i in range(NODES):
                rhs[i] = step * fs[i]
            _implicit_solve(step, jac, rhs, dp, y, z1, z2)
            for i in range(NODES):
                trial[i] = max(p[i] + dp[i], sc[P_VAPOUR] if i < PUMP else sc[TANK])
            mode1 = rates(trial, o, xd, stiff, sc, fp, fs, jac, power, False)   # did a valve switch?
            if mode1 != mode and step > h * MIN_FRACTION:
                step *= 0.5
                continue
            assign(p, trial)
            left -= step
            mode = mode1
            if left > 0.0:                               # the rest of h starts from here
                rates(p, o, xd, stiff, sc, fp, fs, jac, power, True)
            step *= 2.0


@njit(cache=_CACHE)
def actuator_forces(p: FloatArray, xd: FloatArray, fp: FloatArray, out: FloatArray) -> None:
    """Slew torque (N m) and cylinder forces (N, positive extends) into out (4,): p_a A_a - p_b A_b minus
    friction [F_c + (F_s - F_c) exp(-(v / v_s)^2)] tanh(v / v_t) + b v (Coulomb, Stribeck, viscous)."""
    for fn in range(4):
        v = xd[fn]
        r = fp[fn]
        stribeck = r[F_COULOMB] + (r[F_STATIC] - r[F_COULOMB]) * math.exp(-(v / r[V_STRIBECK]) ** 2)
        out[fn] = (p[2 * fn] * r[A_A] - p[2 * fn + 1] * r[A_B]
                   - stribeck * math.tanh(v / r[V_SMOOTH]) - r[F_VISCOUS] * v)


@njit(cache=_CACHE, inline='always')
def _strokes_into(q: FloatArray, qd: FloatArray, anchors: FloatArray, links: FloatArray, branch: float, ell: FloatArray,
                  axes: FloatArray, geo: FloatArray, x: FloatArray, xd: FloatArray) -> None:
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
def strokes_and_speeds(q: FloatArray, qd: FloatArray, anchors: FloatArray, links: FloatArray, branch: float,
                       ell: FloatArray, axes: FloatArray) -> tuple[FloatArray, FloatArray]:
    """x (4,) = slew angle, cylinder lengths; xd (4,) their rates (rad/s, m/s), eqs. (20)-(22), (32)."""
    geo = np.empty(GEO_SIZE)
    x = np.empty(4)
    xd = np.empty(4)
    _strokes_into(contiguous(q), contiguous(qd), unowned(anchors), unowned(links), branch, unowned(ell),
                  unowned(axes), unowned(geo), unowned(x), unowned(xd))
    keep_alive(geo)
    return x, xd


@njit(cache=_CACHE)
def hydraulic_update(q: FloatArray, qd: FloatArray, dt: float, substeps: int, state: FloatArray, actuators: FloatArray,
                     sc: FloatArray, fp: FloatArray, ws: tuple[FloatArray, FloatArray, FloatArray], anchors: FloatArray,
                     links: FloatArray, branch: float, ell: FloatArray, axes: FloatArray) -> None:
    """One step of the circuit at the mechanical state (q, qd): spools and pressures advanced over dt, the
    actuator forces for the coming mechanical step written into `actuators` (4,)."""
    x, xd = strokes_and_speeds(q, qd, anchors, links, branch, ell, axes)
    pressure_step(dt, substeps, state, x, xd, sc, fp, ws)
    actuator_forces(state[:NODES], xd, fp, actuators)


@njit(cache=_CACHE)
def hydraulic_rk4_steps(q: FloatArray, qd: FloatArray, dt: float, steps: int, substeps: int, state: FloatArray,
                        actuators: FloatArray, tip_force: FloatArray, sc: FloatArray, fp: FloatArray, bound: FloatArray,
                        q_out: FloatArray, qd_out: FloatArray) -> None:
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
    scratch = np.empty(o + GEO_SIZE + 8 + 10 * NODES + NODES * NODES)
    rk_ws = window(scratch, 0, (o,))
    geo = window(scratch, o, (GEO_SIZE,))
    x = window(scratch, o + GEO_SIZE, (4,))
    xd = window(scratch, o + GEO_SIZE + 4, (4,))
    o += GEO_SIZE + 8                                    # then :func:`workspace`'s three arrays
    ws = (window(scratch, o, (NODES,)), window(scratch, o + NODES, (NODES, NODES)),
          window(scratch, o + NODES + NODES * NODES, (9, NODES)))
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
