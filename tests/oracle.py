"""Independent oracle: the model of docs/model.md (the paper's model, the parking extension and the
ECU signals and actuators) written again, directly from the equations, with numpy/scipy.

Nothing here imports the FMU's physics package: the equations are re-implemented (np.interp for
the tables, scipy.optimize for the Magic Formula's B and for the normal-load loop) and integrated
with scipy's Radau at rtol = atol = 1e-9. Agreement with the FMU therefore checks the
implementation of every block as well as the FMU's integrator.

The oracle's state has a fixed layout, STATES: the paper's six, the wheel angle, the lagged engine
torque and brake (their derivatives are 0 and their values unused when the lag is off) and the
parking-brake engagement. Gear engagement after the shift time and the parking brake's ramp are
functions of time that `simulate_schedule` computes from the input changes, independently of the
FMU's event handling.
"""
import math

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

RPM = 2 * np.pi / 60
STATES = ("we", "ww", "V", "x", "uf", "ur", "theta", "tau_a", "b_a", "e")
# the model's state names (vehicle4wd.model) -> the oracle's
MODEL_STATES = dict(engine_speed="we", wheel_speed="ww", vehicle_speed="V", position="x", deflection_front="uf",
                    deflection_rear="ur", wheel_angle="theta", engine_torque_lagged="tau_a", brake_lagged="b_a",
                    parking_brake_engagement="e")
SPEC_DEFAULTS = dict(
    mass=1500.0, a=1.4, b=1.6, h=0.5, n=2, A=3.0, Cd=0.4, rho=1.18, g=9.81, r=0.4064, Jw=2.0645,
    k=2.0e5, c=1.0e3, Crr=0.015, vrr=0.01, Fz1=3000.0, Fx1=3500.0, kappa1=0.10, C=1.65, E=0.01,
    Pmax=150e3, w0=4500 * RPM, wmax=6000 * RPM, wstall=500 * RPM, Je=0.2, we0=800 * RPM, gb=2.0,
    gd=4.0, Jds=12.0, V0=0.0,
    # parking: brake capacity, stiction speed and time, reverse ratio, idle governor (0 = off)
    TBmax=4000.0, ws=0.01, taus=0.01, gR=2.0, widle=0.0, dIdle=100 * RPM,
    # ECU signals: pulses per revolution, sensor dead band, accelerometer bias, engine and brake
    # lags, shift time, parking brake torque and apply time
    z=96, vmin=0.1, bias=0.0, Te=0.0, Tb=0.0, Tshift=0.0, TEPB=2500.0, tEPB=1.0,
    phi=np.array([0, 0.50, 0.60, 0.70, 0.80, 0.87, 0.92, 0.94, 0.96, 0.97]),
    TR=np.array([2.2320, 1.5462, 1.4058, 1.2746, 1.1528, 1.0732, 1.0192, 0.9983, 0.9983, 0.9983]),
    K=np.array([12.2938, 12.8588, 13.1452, 13.6285, 14.6163, 16.2675, 19.3503, 22.1046, 29.9986, 50.0]),
)


def interp_extrapolated_below(x, xs, ys):
    """Table interpolation, first segment extrapolated below xs[0], constant above xs[-1]."""
    if x < xs[0]:
        return ys[0] + (ys[1] - ys[0]) * (x - xs[0]) / (xs[1] - xs[0])
    return float(np.interp(x, xs, ys))


class Oracle:
    def __init__(self, **overrides):
        p = dict(SPEC_DEFAULTS)
        p.update(overrides)
        self.p = p
        # B from C atan(B k1 - E (B k1 - atan(B k1))) = pi/2
        C, E, k1 = p["C"], p["E"], p["kappa1"]
        self.B = brentq(lambda B: C * np.arctan(B * k1 - E * (B * k1 - np.arctan(B * k1))) - np.pi / 2,
                        1e-6, 1e4, xtol=1e-14, rtol=1e-15)
        self.D = p["Fx1"] / p["Fz1"]
        self.Jeq = 2 * p["n"] * p["Jw"] + p["gd"] ** 2 * p["Jds"]

    # ---- blocks -----------------------------------------------------------------------
    def engine_torque(self, we, throttle):
        p = self.p
        w = we / p["w0"]
        tmax = p["Pmax"] / p["w0"] * (1 + w - w * w)
        d = 100 * RPM
        f = np.clip(min((we - (p["wstall"] - d)) / d, ((p["wmax"] + d) - we) / d), 0.0, 1.0)
        return throttle * tmax * f

    def capacity(self, phi):
        p = self.p
        if phi > p["phi"][-1]:
            return (1 / p["K"][-1] ** 2) * (1 - phi) / (1 - p["phi"][-1]) if phi < 1 else 0.0
        return 1 / interp_extrapolated_below(phi, p["phi"], p["K"]) ** 2

    def converter(self, wI, wT):
        if wI > 0 and wT <= wI:
            phi = max(wT / wI, -1.0)
            tI = wI ** 2 * self.capacity(phi)
            return tI, interp_extrapolated_below(phi, self.p["phi"], self.p["TR"]) * tI
        if wT > wI >= 0:
            tT = -wT ** 2 * self.capacity(wI / wT)
            return tT, tT
        return 0.0, 0.0

    def governed_throttle(self, we, thr):
        """Idle governor: theta_eff = max(theta, clamp((w_idle - w_e) / band, 0, 1)) when w_idle > 0."""
        p = self.p
        if p["widle"] <= 0:
            return thr
        return max(thr, float(np.clip((p["widle"] - we) / p["dIdle"], 0.0, 1.0)))

    def gearbox_ratio(self, gear):
        """Gear selector: signed gearbox ratio g_s (D: g_b, R: -g_R); None in N (nothing transmitted)."""
        return {1: self.p["gb"], -1: -self.p["gR"], 0: None}[gear]

    def brake(self, TB, ww, rest):
        """Brake: (tau_B, held)."""
        if TB == 0:
            return 0.0, False
        if abs(ww) >= self.p["ws"]:
            return -TB * np.sign(ww), False
        want = -rest - self.Jeq * ww / self.p["taus"]
        return float(np.clip(want, -TB, TB)), -TB < want < TB

    def mf(self, kappa, Fz):
        if Fz <= 0:
            return 0.0
        Bk = self.B * kappa
        return Fz * self.D * np.sin(self.p["C"] * np.arctan(Bk - self.p["E"] * (Bk - np.arctan(Bk))))

    def tire(self, u, Fz, V, ww):
        p = self.p
        Ck = self.B * p["C"] * self.D * Fz if Fz > 0 else 0.0
        Vs = p["r"] * ww - V
        Vref = max(abs(V), abs(p["r"] * ww))
        den = Ck + p["c"] * Vref
        du = (Ck * Vs - Vref * p["k"] * u) / den if den > 0 else 0.0
        kappa = (p["k"] * u + p["c"] * du) / Ck if Ck > 0 else 0.0
        return du, self.mf(kappa, Fz)

    def loads(self, acc, Fd, beta):
        p = self.p
        m, g, h, a, b, n = p["mass"], p["g"], p["h"], p["a"], p["b"], p["n"]
        T = h * (Fd + m * g * np.sin(beta) + m * acc)
        return max((-T + b * m * g * np.cos(beta)) / (n * (a + b)), 0.0), \
            max((T + a * m * g * np.cos(beta)) / (n * (a + b)), 0.0)

    # ---- assembled right-hand side ----------------------------------------------------
    def solve_loop(self, y, inputs):
        """The normal-load algebraic loop, by bracketing root finding (not fixed point)."""
        we, ww, V, x, uf, ur = y[:6]
        beta, Vw = inputs[:2]
        p = self.p
        Fd = 0.5 * p["Cd"] * p["rho"] * p["A"] * (V + Vw) ** 2 * np.sign(V + Vw)

        def accel(acc):
            Fzf, Fzr = self.loads(acc, Fd, beta)
            duf, Fxf = self.tire(uf, Fzf, V, ww)
            dur, Fxr = self.tire(ur, Fzr, V, ww)
            return (p["n"] * (Fxf + Fxr) - Fd - p["mass"] * p["g"] * np.sin(beta)) / p["mass"], \
                (Fzf, Fzr, duf, dur, Fxf, Fxr)

        acc = brentq(lambda z: accel(z)[0] - z, -100.0, 100.0, xtol=1e-13, rtol=1e-15)
        return acc, accel(acc)[1], Fd

    def rhs(self, t, y, inputs_at):
        return self.evaluate(y, inputs_at(t))[0]

    def evaluate(self, y, inputs):
        """(dy/dt, extras) at state y (STATES, or only the paper's six: the others 0); inputs =
        (beta [rad], V_w, throttle[, brake, engaged gear[, brake efficiency, engine torque factor,
        de/dt of the parking brake]])."""
        y = list(y) + [0.0] * (len(STATES) - len(y))
        we, ww, V, x, uf, ur, theta, tau_a, b_a, e = y
        beta, Vw, thr, pedal, gear, eff, factor, epb_rate = tuple(inputs) + (0.0, 1, 1.0, 1.0, 0.0)[len(inputs) - 3:]
        p = self.p
        acc, (Fzf, Fzr, duf, dur, Fxf, Fxr), _ = self.solve_loop(y, inputs)
        thr_eff = self.governed_throttle(we, thr)
        te_command = factor * self.engine_torque(we, thr_eff)
        te = tau_a if p["Te"] > 0 else te_command
        applied = b_a if p["Tb"] > 0 else pedal
        gs = self.gearbox_ratio(gear)
        tI, tT = (0.0, 0.0) if gs is None else self.converter(max(we, 0.0), gs * p["gd"] * ww)
        net = te - tI
        dwe = 0.0 if (we <= 0 and net < 0) else net / p["Je"]
        rr = sum(p["r"] * p["Crr"] * Fz * np.tanh(p["r"] * ww / p["vrr"]) for Fz in (Fzf, Fzr))
        rest = (0.0 if gs is None else gs * p["gd"] * tT) - p["r"] * p["n"] * (Fxf + Fxr) - p["n"] * rr
        tB, held = self.brake(applied * p["TBmax"] * eff + min(max(e, 0.0), 1.0) * p["TEPB"], ww, rest)
        dww = (rest + tB) / self.Jeq
        d = [dwe, dww, acc, V, duf, dur, ww, (te_command - tau_a) / p["Te"] if p["Te"] > 0 else 0.0,
             (pedal - b_a) / p["Tb"] if p["Tb"] > 0 else 0.0, epb_rate]
        return d, dict(brake_torque=tB, brake_locked=held, throttle_effective=thr_eff, engine_torque=te,
                       brake_applied=applied, **self.sensors(y, acc, beta))

    def sensors(self, y, acc, beta):
        """The healthy sensors at state y (STATES) with acceleration acc on slope beta [rad]."""
        p = self.p
        theta, ww = y[6], y[1]
        return dict(wheel_pulse_count=int(np.floor(theta * p["z"] / (2 * np.pi))),
                    wheel_speed_measured=ww if abs(ww) * p["r"] >= p["vmin"] else 0.0,
                    acceleration_measured=acc + p["g"] * np.sin(beta) + p["bias"])

    def initial_state(self, inputs):
        """STATES at t = 0 for the inputs of simulate_schedule (lags at their commands, the
        parking brake applied if it is requested)."""
        p = self.p
        y = [p["we0"], p["V0"] / p["r"], p["V0"], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        y[7] = inputs["fault_engine_torque"] * self.engine_torque(y[0], self.governed_throttle(y[0], inputs["throttle"]))
        y[8] = inputs["brake"]
        y[9] = 1.0 if inputs["parking_brake"] else 0.0
        return y

    def simulate_schedule(self, t_eval, changes, rtol=1e-9, atol=1e-9):
        """Piecewise-constant inputs: `changes` = [(time, {input: value})], the first at t_eval[0]
        with every input (names as the FMU's). The gear engages `Tshift` after each change of the
        request (N meanwhile; a change during a shift restarts the wait), the parking brake ramps
        at 1/tEPB towards its request. Each piece between known instants is integrated on its own
        with Radau. Returns (t, y [STATES], engaged gear at each t)."""
        p = self.p
        t0, inputs = changes[0][0], dict(changes[0][1])
        y = np.array(self.initial_state(inputs))
        engaged, shift_end = inputs["gear"], None
        pending = sorted(changes[1:], key=lambda c: c[0])
        t_end = t_eval[-1]
        ts, ys, gears = [], [], []
        t = t0
        while t < t_end - 1e-12:
            e = y[9]
            target = 1.0 if inputs["parking_brake"] else 0.0
            rate = 0.0 if abs(e - target) < 1e-12 else (1.0 if target > e else -1.0) / p["tEPB"]
            kink = None if rate == 0.0 else t + abs(target - e) * p["tEPB"]
            candidates = [t_end] + [c[0] for c in pending[:1]] + [x for x in (shift_end, kink) if x is not None]
            t_next = min(candidates)
            args = (math.radians(inputs["slope"]), inputs["wind_speed"], inputs["throttle"], inputs["brake"],
                    engaged, inputs["fault_brake_efficiency"], inputs["fault_engine_torque"], rate)
            # a point at the piece's end belongs to it when an input change ends it (outputs at a
            # communication point are those of the step that ended there), to the next piece when
            # a known instant does (the model switches there)
            instant = any(x is not None and abs(x - t_next) < 1e-12 for x in (shift_end, kink))
            inside = [x for x in t_eval if t - 1e-12 <= x and (x < t_next - 1e-12 or (not instant and x <= t_next + 1e-12))
                      and (not ts or x > ts[-1] + 1e-12)]
            if t_next > t:
                sol = solve_ivp(lambda _t, z: self.evaluate(z, args)[0], (t, t_next), y, method="Radau",
                                dense_output=True, rtol=rtol, atol=atol)
                assert sol.success, sol.message
                if inside:
                    ts += inside
                    ys += list(sol.sol(np.array(inside)).T)
                    gears += [engaged] * len(inside)
                y = sol.y[:, -1].copy()
            t = t_next
            if kink is not None and t >= kink - 1e-12:
                y[9] = target
            if shift_end is not None and t >= shift_end - 1e-12:
                engaged, shift_end = inputs["gear"], None
            while pending and pending[0][0] <= t + 1e-12:
                _, new = pending.pop(0)
                if "gear" in new and new["gear"] != inputs["gear"]:
                    if p["Tshift"] > 0:
                        engaged, shift_end = 0, t + p["Tshift"]
                    else:
                        engaged = new["gear"]
                if "brake" in new and p["Tb"] <= 0:
                    y[8] = new["brake"]
                inputs.update(new)
        return np.array(ts), np.array(ys), np.array(gears)

    def simulate(self, t_eval, slope_deg=15.0, wind=0.0, throttle=0.4, brake=0.0, gear=1, rtol=1e-9,
                 atol=1e-9, method="Radau"):
        """Constant inputs; returns (t, y) with y[:, i] the states (STATES)."""
        p = self.p
        inputs = (math.radians(slope_deg), wind, throttle, brake, gear)
        y0 = [p["we0"], p["V0"] / p["r"], p["V0"], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        if p["Te"] > 0 or p["Tb"] > 0:
            raise ValueError("simulate covers the model without lags: use simulate_schedule")
        sol = solve_ivp(self.rhs, (t_eval[0], t_eval[-1]), y0, method=method, t_eval=t_eval,
                        rtol=rtol, atol=atol, args=(lambda t: inputs,))
        assert sol.success, sol.message
        return sol.t, sol.y.T


# ---- planar motion (docs/model.md, "Planar motion"): steering, pose, yaw ------------------------
PLANAR_DEFAULTS = dict(t=1.6, kz=1.5, dmax=math.radians(35.0), rate=math.radians(25.0), Ts=0.0, Td=0.0,
                       yaw0=0.0)
PLANAR_STATES = ("we", "ww", "V", "x", "uf", "ur", "theta", "delta", "X", "Y", "psi")


class PlanarOracle(Oracle):
    """The kinematic single track on the inclined road plane, written again from its equations:
    the car's one degree of freedom along its path, V, with kinetic energy 1/2 M(delta) V^2,
    M = m + (m b^2 + m k_z^2) kappa^2, kappa = tan(delta) / L; the front tires on their ground speed
    V / cos(delta), their force acting along the front wheel; the grade along the car m g sin(beta)
    cos(psi) and, on the path, m g sin(beta) (cos(psi) - b kappa sin(psi)); the CG's longitudinal
    acceleration dV/dt - b (V kappa)^2 in the load transfer; dX = V cos(psi), dY = V sin(psi),
    dpsi = V kappa. The steering actuator: the command is the request clamped to +-delta_max and
    delayed by Td; with Ts = 0 the angle moves at +-rate until it reaches the command (the instant is
    computed here and the integration split there), with Ts > 0 at clamp((cmd - delta) / Ts, +-rate);
    stuck, it holds. No lags, no parking brake (their parameters at the defaults)."""

    def __init__(self, **overrides):
        planar = {k: overrides.pop(k) for k in list(overrides) if k in PLANAR_DEFAULTS}
        super().__init__(**overrides)
        self.p.update(PLANAR_DEFAULTS)
        self.p.update(planar)

    def evaluate_planar(self, y, inputs, cmd, stuck, rate_limit):
        """(dy/dt over PLANAR_STATES, extras) under inputs (beta [rad], V_w, throttle, brake, gear)."""
        p = self.p
        we, ww, V, x, uf, ur, theta, delta, X, Y, psi = y
        beta, Vw, thr, pedal, gear = inputs
        m, g, h, a, b, n = p["mass"], p["g"], p["h"], p["a"], p["b"], p["n"]
        L = a + b
        kappa = np.tan(delta) / L
        yaw_rate = V * kappa
        if stuck:
            ddelta = 0.0
        elif p["Ts"] > 0:
            ddelta = float(np.clip((cmd - delta) / p["Ts"], -p["rate"], p["rate"]))
        else:
            ddelta = rate_limit
        J = m * b ** 2 + m * p["kz"] ** 2
        M = m + J * kappa ** 2
        Fd = 0.5 * p["Cd"] * p["rho"] * p["A"] * (V + Vw) ** 2 * np.sign(V + Vw)
        grade = m * g * np.sin(beta)
        Vf = V / np.cos(delta)

        def accel(acc):
            T = h * (Fd + grade * np.cos(psi) + m * (acc - b * yaw_rate ** 2))
            Fzf = max((-T + b * m * g * np.cos(beta)) / (n * L), 0.0)
            Fzr = max((T + a * m * g * np.cos(beta)) / (n * L), 0.0)
            duf, Fxf = self.tire(uf, Fzf, Vf, ww)
            dur, Fxr = self.tire(ur, Fzr, V, ww)
            power = (n * Fxr + n * Fxf / np.cos(delta) - Fd - grade * (np.cos(psi) - b * kappa * np.sin(psi))
                     - J * kappa * ddelta * V / (L * np.cos(delta) ** 2))
            return power / M, (Fzf, Fzr, duf, dur, Fxf, Fxr)

        acc = brentq(lambda z: accel(z)[0] - z, -100.0, 100.0, xtol=1e-13, rtol=1e-15)
        Fzf, Fzr, duf, dur, Fxf, Fxr = accel(acc)[1]
        thr_eff = self.governed_throttle(we, thr)
        te = self.engine_torque(we, thr_eff)
        gs = self.gearbox_ratio(gear)
        tI, tT = (0.0, 0.0) if gs is None else self.converter(max(we, 0.0), gs * p["gd"] * ww)
        net = te - tI
        dwe = 0.0 if (we <= 0 and net < 0) else net / p["Je"]
        rr = sum(p["r"] * p["Crr"] * Fz * np.tanh(p["r"] * ww / p["vrr"]) for Fz in (Fzf, Fzr))
        rest = (0.0 if gs is None else gs * p["gd"] * tT) - p["r"] * n * (Fxf + Fxr) - n * rr
        tB, _ = self.brake(pedal * p["TBmax"], ww, rest)
        d = [dwe, (rest + tB) / self.Jeq, acc, V, duf, dur, ww, ddelta, V * np.cos(psi), V * np.sin(psi), yaw_rate]
        extras = dict(tire_force_front=Fxf, tire_force_rear=Fxr, engine_torque=te, NF=Fzf, NR=Fzr,
                      acceleration=acc, yaw_rate=yaw_rate, kappa=kappa, ddelta=ddelta)
        return d, extras

    def command(self, request_deg):
        return float(np.clip(math.radians(request_deg), -self.p["dmax"], self.p["dmax"]))

    def simulate_planar(self, t_eval, changes, rtol=1e-9, atol=1e-9):
        """Piecewise-constant inputs `changes` = [(time, {input: value})], the first at t_eval[0]
        with slope, wind_speed, throttle, brake, gear, steering_angle, fault_steering. Pieces end
        at input changes, at the instants a delayed request takes effect and where the rate limit
        reaches its command. Returns (t, y [PLANAR_STATES])."""
        p = self.p
        t0, inputs = changes[0][0], dict(changes[0][1])
        cmd = self.command(inputs["steering_angle"])
        y = np.array([p["we0"], p["V0"] / p["r"], p["V0"], 0.0, 0.0, 0.0, 0.0, cmd, 0.0, 0.0, p["yaw0"]])
        pending = sorted(changes[1:], key=lambda c: c[0])
        # the command's schedule: each change of the request acts Td later
        commands = sorted((c[0] + p["Td"], self.command(c[1]["steering_angle"])) for c in pending
                          if "steering_angle" in c[1])
        t_end = t_eval[-1]
        ts, ys = [], []
        t = t0
        while t < t_end - 1e-12:
            stuck = inputs.get("fault_steering", 0) == 1
            gap = cmd - y[7]
            rate = 0.0 if (stuck or p["Ts"] > 0 or abs(gap) < 1e-13) else math.copysign(p["rate"], gap)
            kink = None if rate == 0.0 else t + abs(gap) / p["rate"]
            candidates = [t_end] + [c[0] for c in pending[:1]] + [c[0] for c in commands[:1]] + (
                [kink] if kink is not None else [])
            t_next = min(candidates)
            args = (math.radians(inputs["slope"]), inputs["wind_speed"], inputs["throttle"], inputs["brake"],
                    inputs["gear"])
            inside = [x for x in t_eval if t - 1e-12 <= x <= t_next + 1e-12 and (not ts or x > ts[-1] + 1e-12)]
            if t_next > t:
                sol = solve_ivp(lambda _t, z: self.evaluate_planar(z, args, cmd, stuck, rate)[0], (t, t_next), y,
                                method="Radau", dense_output=True, rtol=rtol, atol=atol)
                assert sol.success, sol.message
                if inside:
                    ts += inside
                    ys += list(sol.sol(np.array(inside)).T)
                y = sol.y[:, -1].copy()
            t = t_next
            if kink is not None and t >= kink - 1e-12:
                y[7] = cmd
            while commands and commands[0][0] <= t + 1e-12:
                cmd = commands.pop(0)[1]
            while pending and pending[0][0] <= t + 1e-12:
                inputs.update(pending.pop(0)[1])
        return np.array(ts), np.array(ys)
