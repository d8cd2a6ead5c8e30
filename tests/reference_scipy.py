"""Independent numpy/scipy reference implementation of one step (the Poincare map)
of the TC-AACG biped model described in docs/model.md.

This module deliberately imports nothing from the package under test; it exists so
that the test suite can compare the JAX implementation against a second, plainly
written implementation built on ``scipy.integrate.solve_ivp`` (DOP853, terminal
events with direction -1, earliest event wins).

Public API
----------
    reference_step(q, p, rtol=1e-12, atol=1e-12) -> dict
    eq3_rdot(l, thetadot_s_minus, alpha) -> float

``q = [thetadot_s, theta_n, thetadot_n]`` is the liftoff (Poincare) state and ``p``
a dict with keys m_b, l, g, b, k, r0, trig, slope, energy, mode
(mode in {'spring', 'impulsive', 'passive'}).

Returned dict keys: status, q_next, step_length, step_time, impact_loss,
stop_loss, pushoff_class, pushoff_time, strike_state, ds_time; plus the extras
post_strike (state right after the collision), energy_in (energy put in during
the step: 0.5 k r0^2 in spring mode when the walker lifts off, E in impulsive
mode) and liftoff_state (theta_s, thetadot_s of the new stance leg).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp

__all__ = ["reference_step", "eq3_rdot", "hip_energy_at_liftoff"]

STATUSES = ("ok", "fall_back", "flight", "stall", "late_liftoff", "no_strike", "nonfinite")

# Index layout of the 6-D single-support state.
TS, TSD, R, RD, TN, TND = range(6)

# A guard that starts at exactly zero (r at the start of SSP, r at the start of DS)
# is switched on this long after the segment start if, and only if, the plain guard
# fired a false event at the start (rounding made r dip below 0 on the first step).
_GUARD_DELAY = 1e-6
_MAX_SEGMENTS = 200

# Counts of false zero-start guard events that were discarded (diagnostics only).
DIAG = {"false_stop": 0, "false_ds_stall": 0}


def _u(th):
    return np.array([math.sin(th), math.cos(th)])


def _du(th):
    return np.array([math.cos(th), -math.sin(th)])


def eq3_rdot(l, thetadot_s_minus, alpha):
    """Paper's eq. (3): spring rate just after a post-collision pushoff from
    r- = rdot- = 0, alpha = theta_s- - theta_n- the inter-leg angle."""
    return 0.5 * l * thetadot_s_minus * math.sin(2.0 * alpha)


def hip_energy_at_liftoff(theta_s, thetadot_s, p):
    """Hip kinetic + gravitational energy at a liftoff (stance leg rigid, length l;
    potential measured from the stance toe, along the tilted gravity)."""
    m_b, l, g, gam = p["m_b"], p["l"], p["g"], p.get("slope", 0.0)
    return 0.5 * m_b * l * l * thetadot_s**2 + m_b * g * l * math.cos(theta_s + gam)


def _event(fn):
    fn.terminal = True
    fn.direction = -1
    return fn


def _finite(*xs):
    for x in xs:
        if not np.all(np.isfinite(np.asarray(x, dtype=float))):
            return False
    return True


def _result(status, **kw):
    out = dict(
        status=status,
        q_next=None,
        step_length=float("nan"),
        step_time=float("nan"),
        impact_loss=float("nan"),
        stop_loss=float("nan"),
        pushoff_class=None,
        pushoff_time=float("nan"),
        strike_state=None,
        ds_time=float("nan"),
        post_strike=None,
        energy_in=float("nan"),
        liftoff_state=None,
    )
    out.update(kw)
    return out


def reference_step(q, p: dict, rtol=1e-12, atol=1e-12) -> dict:
    m_b = float(p["m_b"])
    l = float(p["l"])
    g = float(p["g"])
    b = float(p["b"])
    k = float(p["k"])
    r0 = float(p["r0"])
    trig = float(p["trig"])
    gam = float(p.get("slope", 0.0))
    E_imp = float(p.get("energy", 0.0))
    mode = p["mode"]
    if mode not in ("spring", "impulsive", "passive"):
        raise ValueError(f"unknown mode {mode!r}")

    spring = mode == "spring"
    r0e = r0 if spring else 0.0
    push_allowed = spring and r0 > 0.0
    t_max = 10.0 * math.sqrt(l / g)

    q = np.asarray(q, dtype=float).reshape(3)
    thd_s0, th_n0, thd_n0 = (float(v) for v in q)

    # Bookkeeping shared by all failure returns.
    book = dict(stop_loss=0.0, had_ssp=False, pushoff_time=float("nan"))

    def fail(status, **kw):
        extra = dict(stop_loss=book["stop_loss"], pushoff_time=book["pushoff_time"])
        if not spring:
            extra["pushoff_class"] = "none"
            extra["pushoff_time"] = float("nan")
        elif book["had_ssp"]:
            extra["pushoff_class"] = "ext"
        extra.update(kw)
        return _result(status, **extra)

    if not _finite(q, [m_b, l, g, b, k, r0, trig, gam, E_imp]):
        return fail("nonfinite")

    c = (l + r0e) * math.cos(th_n0) / l
    if not (-1.0 <= c <= 1.0):
        # theta_n < arccos(l/(l+r0)): no valid liftoff configuration (arccos -> nan).
        return fail("nonfinite")
    th_s0 = -math.acos(c)

    # ------------------------------------------------------------------ dynamics
    def rhs_ss(t, y):
        ths, thds, _, _, thn, _ = y
        N = m_b * (g * math.cos(ths + gam) - l * thds * thds)
        return [thds, (g / l) * math.sin(ths + gam), 0.0, 0.0, y[TND], N / (m_b * b) * math.sin(ths - thn)]

    def rhs_ssp(t, y):
        ths, thds, r, rd, thn, thnd = y
        L = l + r
        F = k * (r0 - r)
        rdd = F / m_b + L * thds * thds - g * math.cos(ths + gam)
        thsdd = (g * math.sin(ths + gam) - 2.0 * rd * thds) / L
        return [thds, thsdd, rd, rdd, thnd, F / (m_b * b) * math.sin(ths - thn)]

    # ------------------------------------------------------------------ events
    ev_fall_back = _event(lambda t, y: y[TSD])
    ev_flight_ss = _event(lambda t, y: g * math.cos(y[TS] + gam) - l * y[TSD] ** 2)
    ev_flight_ssp = _event(lambda t, y: r0 - y[R])
    ev_no_strike = _event(lambda t, y: t_max - t)
    ev_arm = _event(lambda t, y: y[TN])
    ev_strike = _event(lambda t, y: (l + y[R]) * math.cos(y[TS]) - l * math.cos(y[TN]))

    def force_margin(ths, thds):
        """(F_p - F_i) / (m_b g): > 0 when the spring force beats the leg load."""
        Fp = k * r0 + m_b * l * thds * thds
        Fi = m_b * g * math.cos(ths + gam)
        return (Fp - Fi) / (m_b * g)

    # Before the trigger only the trigger is an event (pushoff there if F_p > F_i), after it
    # only F_p overtaking F_i: the pushoff starts at the first instant both hold, however soon
    # after the trigger F_p falls below F_i again.
    ev_trigger = _event(lambda t, y: -(y[TS] + trig))
    ev_pushoff = _event(lambda t, y: -force_margin(y[TS], y[TSD]))

    def push_condition(ths, thds):
        return (ths + trig > 0.0) and force_margin(ths, thds) > 0.0

    def make_zero_start_guard(idx, t_on):
        # r-type guard; positive (inactive) before t_on.
        if t_on is None:
            return _event(lambda t, y: y[idx])
        return _event(lambda t, y: y[idx] if t >= t_on else 1.0)

    def integrate(fun, t0, y0, events):
        sol = solve_ivp(fun, (t0, t_max), y0, method="DOP853", events=events, rtol=rtol, atol=atol)
        if sol.status == -1:
            return None, None, None
        for i, te in enumerate(sol.t_events):
            if len(te):
                return i, float(te[0]), np.array(sol.y_events[i][0], dtype=float)
        # Reached t_max without a recorded event.
        return -1, float(sol.t[-1]), np.array(sol.y[:, -1], dtype=float)

    def start_ssp(y, t):
        """Enter SSP at time t from r = r' = 0; returns (phase, ssp_guard_on, ssp_t0)."""
        y[R] = 0.0
        y[RD] = 0.0
        if not book["had_ssp"]:
            book["had_ssp"] = True
            book["pushoff_time"] = t
        return "SSP", None, t

    # ------------------------------------------------------------------ single support
    t = 0.0
    y = np.array([th_s0, thd_s0, 0.0, 0.0, th_n0, thd_n0])
    armed = th_n0 <= 0.0
    phase = "SS"
    new_ss = True  # at liftoff, and after every stop
    enabled = False  # the trigger has enabled the spring
    strike = None

    for _ in range(_MAX_SEGMENTS):
        if not _finite(y, t):
            return fail("nonfinite")
        if phase == "SS":
            if new_ss:
                new_ss = False
                enabled = enabled or y[TS] + trig > 0.0
                if y[TSD] <= 0.0:
                    return fail("fall_back")
                if g * math.cos(y[TS] + gam) - l * y[TSD] ** 2 <= 0.0:
                    return fail("flight")
                if push_allowed and push_condition(y[TS], y[TSD]):
                    phase, ssp_guard_on, ssp_t0 = start_ssp(y, t)
                    continue
            names = ["fall_back", "flight", "no_strike"]
            events = [ev_fall_back, ev_flight_ss, ev_no_strike]
            if push_allowed:
                names.append("pushoff" if enabled else "trigger")
                events.append(ev_pushoff if enabled else ev_trigger)
            names.append("strike" if armed else "arm")
            events.append(ev_strike if armed else ev_arm)
            i, te, ye = integrate(rhs_ss, t, y, events)
        else:  # SSP
            names = ["fall_back", "flight", "no_strike", "stop"]
            events = [ev_fall_back, ev_flight_ssp, ev_no_strike, make_zero_start_guard(R, ssp_guard_on)]
            names.append("strike" if armed else "arm")
            events.append(ev_strike if armed else ev_arm)
            i, te, ye = integrate(rhs_ssp, t, y, events)

        if i is None:
            return fail("nonfinite")
        if not _finite(ye, te):
            return fail("nonfinite")
        name = "no_strike" if i == -1 else names[i]

        if name == "stop" and (te - ssp_t0 <= 1e-9 or ye[RD] >= 0.0) and ssp_guard_on is None:
            # False stop right at the SSP start (r = rdot = 0 and rounding on the
            # first step): redo the segment with the guard switched on a moment later.
            ssp_guard_on = ssp_t0 + _GUARD_DELAY * math.sqrt(l / g)
            DIAG["false_stop"] += 1
            continue

        t, y = te, ye
        if name in ("fall_back", "flight", "no_strike"):
            return fail(name)
        if name == "arm":
            armed = True
            continue
        if name == "trigger":
            enabled = True
            if force_margin(y[TS], y[TSD]) > 0.0:  # only the force: the trigger is at its root
                phase, ssp_guard_on, ssp_t0 = start_ssp(y, t)
            continue
        if name == "pushoff":
            phase, ssp_guard_on, ssp_t0 = start_ssp(y, t)
            continue
        if name == "stop":
            book["stop_loss"] += 0.5 * m_b * y[RD] ** 2
            y[R] = 0.0
            y[RD] = 0.0
            phase = "SS"
            new_ss = True
            continue
        if name == "strike":
            strike = (phase, t, y.copy())
            break
        raise AssertionError(name)
    else:
        return fail("nonfinite")

    # ------------------------------------------------------------------ collision
    phase_s, t_s, ys = strike
    ths, thds, r_m, rd_m, thn, thnd = (float(v) for v in ys)
    strike_state = dict(theta_s=ths, thetadot_s=thds, r=r_m, rdot=rd_m, theta_n=thn, thetadot_n=thnd, t=t_s)
    L_m = l + r_m
    d = L_m * math.sin(ths) - l * math.sin(thn)

    if spring:
        if ths + trig <= 0.0:
            pclass = "none"
        elif book["had_ssp"]:
            pclass = "ext"
        else:
            pclass = "trig"
    else:
        pclass = "none"

    common = dict(strike_state=strike_state, step_length=d, pushoff_class=pclass, stop_loss=book["stop_loss"])

    us = _u(ths)
    v = rd_m * us + L_m * thds * _du(ths)
    energy_in = 0.0
    if mode == "impulsive":
        vu = float(v @ us)
        a = -vu + math.sqrt(vu * vu + 2.0 * E_imp / m_b)
        v = v + a * us
        energy_in = E_imp
    uf = _u(thn)
    s = float(v @ uf)
    if not _finite(v, s):
        return fail("nonfinite", **common)
    if s >= 0.0 or s * s <= 1e-18 * float(v @ v):  # not approaching, or grazing (legs together)
        return fail("stall", **common)
    v_p = v - s * uf
    impact_loss = 0.5 * m_b * s * s
    common["impact_loss"] = impact_loss
    r_p = r_m
    rd_p = float(v_p @ us)

    post_collision_pushoff = spring and r0 > 0.0 and phase_s == "SS"
    pushoff_time = book["pushoff_time"] if spring else float("nan")
    if post_collision_pushoff:
        pushoff_time = t_s
    common["pushoff_time"] = pushoff_time
    if post_collision_pushoff and rd_p < 0.0:
        return fail("stall", **common)

    phi0 = thn
    phid0 = float(v_p @ _du(thn)) / l
    common["post_strike"] = dict(phi=phi0, phidot=phid0, r=r_p, rdot=rd_p)

    # ------------------------------------------------------------------ double support
    def rear(phi, phid):
        h = l * _u(phi)
        w = h + np.array([d, 0.0])
        nw = math.hypot(w[0], w[1])
        ur = w / nw
        hd = l * phid * _du(phi)
        return w, nw, ur, hd

    if r0e > 0.0:

        def rhs_ds(t, z):
            phi, phid = z
            _, nw, ur, _ = rear(phi, phid)
            F = k * (r0 - (nw - l))
            return [phid, (g * math.sin(phi + gam) + F / m_b * float(ur @ _du(phi))) / l]

        def ds_r(t, z):
            _, nw, _, _ = rear(z[0], z[1])
            return nw - l

        def ds_Nf(t, z):
            phi, phid = z
            _, nw, ur, _ = rear(phi, phid)
            F = k * (r0 - (nw - l))
            return m_b * (g * math.cos(phi + gam) - l * phid * phid) - F * float(ur @ _u(phi))

        ev_lo = _event(lambda t, z: r0 - ds_r(t, z))
        ev_flight_ds = _event(ds_Nf)

        z0 = np.array([phi0, phid0])
        # [project choice, README] a front leg already in tension at DS start is a flight.
        if ds_Nf(t_s, z0) <= 0.0:
            return fail("flight", **common)
        guard_on = None
        while True:
            if guard_on is None:
                ev_stall_r = _event(ds_r)
            else:
                ev_stall_r = _event(lambda t, z, _on=guard_on: ds_r(t, z) if t >= _on else 1.0)
            names = ["liftoff", "stall", "flight", "stall_t"]
            events = [ev_lo, ev_stall_r, ev_flight_ds, ev_no_strike]
            i, te, ze = integrate(rhs_ds, t_s, z0, events)
            if i is None or not _finite(ze, te):
                return fail("nonfinite", **common)
            name = "stall_t" if i == -1 else names[i]
            if name == "stall" and guard_on is None:
                _, _, ur_e, hd_e = rear(ze[0], ze[1])
                if te - t_s <= 1e-9 or float(ur_e @ hd_e) >= 0.0:
                    guard_on = t_s + _GUARD_DELAY * math.sqrt(l / g)
                    DIAG["false_ds_stall"] += 1
                    continue
            break
        if name in ("stall", "stall_t"):
            return fail("stall", ds_time=te - t_s, **common)
        if name == "flight":
            return fail("flight", ds_time=te - t_s, **common)
        t_lo = te
        phi, phid = float(ze[0]), float(ze[1])
        if spring:
            energy_in += 0.5 * k * r0 * r0
    else:
        t_lo = t_s
        phi, phid = phi0, phid0

    # ------------------------------------------------------------------ liftoff
    w, nw, _, wd = rear(phi, phid)
    th_n_new = math.atan2(w[0], w[1])
    thd_n_new = (w[1] * wd[0] - w[0] * wd[1]) / (nw * nw)
    q_next = np.array([phid, th_n_new, thd_n_new])
    common.update(
        ds_time=t_lo - t_s, step_time=t_lo, energy_in=energy_in, liftoff_state=dict(theta_s=phi, thetadot_s=phid)
    )
    if not _finite(q_next):
        return fail("nonfinite", **common)
    if phi >= 0.0:
        return fail("late_liftoff", **common)
    out = _result("ok", **common)
    out["q_next"] = q_next
    return out
