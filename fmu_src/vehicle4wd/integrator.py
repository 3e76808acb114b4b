"""Adaptive Dormand-Prince 5(4) integrator with FSAL and dense output, in plain Python (no numpy
in the FMU).

Error control per state: err_i / (rtol * (nominal_i + |y_i|)), max-norm over the states that have a
nominal magnitude (the first len(nominal) and those of `extra_norm`; the others are integrated but
not controlled); step-size
controller h_new = h * clamp(0.9 * err^-1/5, 0.2, 5). The integrator keeps its last accepted step
[t0, t1] with all seven stage derivatives, so a value anywhere inside it comes from the
4th-order continuous extension (Shampine 1986, the one scipy's RK45 uses) at no extra cost of
right-hand-side evaluations. The caller decides whether a step may run past the time it needs
(`advance(t_end, overshoot=True)`): with inputs held constant the step sequence is then
independent of the communication grid.

rhs(y, accel_guess) -> dy/dt; `accel_guess` (the acceleration of the previous stage) only seeds
the normal-load loop of the model and changes the result by less than the loop's tolerance.
"""
import math

# Butcher tableau (Dormand & Prince 1980)
A21 = 1 / 5
A31, A32 = 3 / 40, 9 / 40
A41, A42, A43 = 44 / 45, -56 / 15, 32 / 9
A51, A52, A53, A54 = 19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729
A61, A62, A63, A64, A65 = 9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656
B1, B3, B4, B5, B6 = 35 / 384, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84
# error coefficients: 5th-order minus embedded 4th-order weights
E1, E3, E4, E5, E6, E7 = (71 / 57600, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525, -1 / 40)
# continuous extension: y(t0 + s h) = y0 + h * sum_j k_j * (P_j1 s + P_j2 s^2 + P_j3 s^3 + P_j4 s^4)
P = (
    (1.0, -8048581381 / 2820520608, 8663915743 / 2820520608, -12715105075 / 11282082432),
    (0.0, 0.0, 0.0, 0.0),
    (0.0, 131558114200 / 32700410799, -68118460800 / 10900136933, 87487479700 / 32700410799),
    (0.0, -1754552775 / 470086768, 14199869525 / 1410260304, -10690763975 / 1880347072),
    (0.0, 127303824393 / 49829197408, -318862633887 / 49829197408, 701980252875 / 199316789632),
    (0.0, -282668133 / 205662961, 2019193451 / 616988883, -1453857185 / 822651844),
    (0.0, 40617522 / 29380423, -110615467 / 29380423, 69997945 / 29380423),
)

MIN_STEP = 1e-12
# Work bound of one advance (one fmi2DoStep): accepted steps. Each accepted step costs at most
# ~20 rejected tries (the step shrinks by >= 5x per try down to MIN_STEP), so one call does bounded
# work. Normal driving takes steps of 1-10 ms, so this admits communication steps of minutes.
MAX_STEPS_PER_ADVANCE = 100_000
INITIAL_STEP = 1e-4  # s; the controller grows it by up to 5x per accepted step
ACCEL = 2            # index of dV/dt in the state derivative (seed of the load loop)


class IntegrationError(RuntimeError):
    pass


class DormandPrince:
    def __init__(self, rhs, nominal, rtol, extra_norm=()):
        self.rhs = rhs
        self.nominal = tuple(nominal)
        # (index, nominal) of every state in the error norm: the first len(nominal), then extra_norm's
        self.norm = tuple(enumerate(self.nominal)) + tuple(extra_norm)
        self.rtol = rtol
        self.h = INITIAL_STEP  # proposed next step size
        self.steps = 0
        self.rejected = 0
        self.t0 = self.y0 = self.stages = None   # last accepted step (None before the first)
        self.t1 = self.y1 = self.k1 = None       # its end point and derivative there

    def start(self, t, y, k):
        """(Re)start at time t, state y with derivative k; forgets the last step."""
        self.t0 = self.y0 = self.stages = None
        self.t1, self.y1, self.k1 = t, y, k

    def advance(self, t_end, overshoot):
        """Take steps until the last one ends at or after t_end; without `overshoot` the last step
        is cut to end exactly at t_end. Raises IntegrationError after MAX_STEPS_PER_ADVANCE steps."""
        taken = 0
        while self.t1 < t_end and not math.isclose(self.t1, t_end, rel_tol=1e-13, abs_tol=1e-13):
            if taken == MAX_STEPS_PER_ADVANCE:
                raise IntegrationError(f"{MAX_STEPS_PER_ADVANCE} integrator steps did not reach "
                                       f"t = {t_end!r} from t = {self.t1!r}: use a shorter communication step")
            taken += 1
            remaining = t_end - self.t1
            cut = not overshoot and self.h >= remaining * (1.0 - 1e-12)
            if self._step(remaining if cut else self.h, cut) == remaining:
                self.t1 = t_end          # land exactly, free of rounding in t0 + h

    def value_at(self, t):
        """The state at time t inside the last step (its end point exactly at t1)."""
        if t == self.t1 or self.stages is None:
            return list(self.y1)
        h = self.t1 - self.t0
        s = (t - self.t0) / h
        s2 = s * s
        s3 = s2 * s
        s4 = s3 * s
        w1, _, w3, w4, w5, w6, w7 = [h * (p1 * s + p2 * s2 + p3 * s3 + p4 * s4) for p1, p2, p3, p4 in P]
        k1, _, k3, k4, k5, k6, k7 = self.stages
        y0 = self.y0
        return [y0[i] + w1 * k1[i] + w3 * k3[i] + w4 * k4[i] + w5 * k5[i] + w6 * k6[i] + w7 * k7[i]
                for i in range(len(y0))]

    def accel_at(self, t):
        """dV/dt at t, linear between the stage ends (a seed for the load loop only)."""
        if self.stages is None or t >= self.t1:
            return self.k1[ACCEL]
        a0, a1 = self.stages[0][ACCEL], self.k1[ACCEL]
        return a0 + (a1 - a0) * (t - self.t0) / (self.t1 - self.t0)

    def _step(self, h, keep_size):
        """One accepted step of size <= h from (t1, y1); shrinks h until the error is accepted.
        Returns the size of the step taken."""
        rhs, rtol, norm = self.rhs, self.rtol, self.norm
        y, k1 = self.y1, self.k1
        rng = range(len(y))
        while True:
            k2 = rhs([y[i] + h * A21 * k1[i] for i in rng], k1[ACCEL])
            k3 = rhs([y[i] + h * (A31 * k1[i] + A32 * k2[i]) for i in rng], k2[ACCEL])
            k4 = rhs([y[i] + h * (A41 * k1[i] + A42 * k2[i] + A43 * k3[i]) for i in rng], k3[ACCEL])
            k5 = rhs([y[i] + h * (A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i]) for i in rng],
                     k4[ACCEL])
            k6 = rhs([y[i] + h * (A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i] + A65 * k5[i])
                      for i in rng], k5[ACCEL])
            y_new = [y[i] + h * (B1 * k1[i] + B3 * k3[i] + B4 * k4[i] + B5 * k5[i] + B6 * k6[i])
                     for i in rng]
            k7 = rhs(y_new, k6[ACCEL])
            err = 0.0
            for i, nominal in norm:
                e = h * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i])
                e = abs(e) / (rtol * (nominal + max(abs(y[i]), abs(y_new[i]))))
                if not e <= err:       # also catches NaN
                    err = e
            if not math.isfinite(err):
                if h <= MIN_STEP:
                    raise IntegrationError(f"state became non-finite: {y_new}")
                self.rejected += 1
                h *= 0.1
                keep_size = False
                continue
            factor = 5.0 if err == 0.0 else min(5.0, max(0.2, 0.9 * err ** -0.2))
            if err <= 1.0:
                break
            self.rejected += 1
            h *= factor
            keep_size = False
            if h < MIN_STEP:
                raise IntegrationError(f"step size fell below {MIN_STEP} s at state {y}")
        self.steps += 1
        self.t0, self.y0, self.stages = self.t1, y, (k1, k2, k3, k4, k5, k6, k7)
        self.t1, self.y1, self.k1 = self.t1 + h, y_new, k7
        # a step cut short to land on a communication point does not shrink the next proposal
        self.h = max(self.h, h * factor) if keep_size else h * factor
        return h
