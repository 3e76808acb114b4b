"""Adaptive Dormand-Prince 5(4) integrator with FSAL, in plain Python (no numpy in the FMU).

Error control per state: err_i / (rtol * (nominal_i + |y_i|)), max-norm over states; step-size
controller h_new = h * clamp(0.9 * err^-1/5, 0.2, 5). The proposal h carries over between calls,
so a long communication step is not forced to restart from a small step.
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

MIN_STEP = 1e-12
INITIAL_STEP = 1e-4  # s; the controller grows it by up to 5x per accepted step


class IntegrationError(RuntimeError):
    pass


class DormandPrince:
    def __init__(self, rhs, nominal, rtol):
        """rhs(y) -> dy/dt (autonomous: inputs are held over a communication step)."""
        self.rhs = rhs
        self.nominal = tuple(nominal)
        self.rtol = rtol
        self.h = None        # proposed next step size
        self.steps = 0
        self.rejected = 0

    def advance(self, y, k1, duration):
        """Integrate from y (with k1 = rhs(y)) over `duration`; return (y_end, k_end)."""
        rhs, rtol, nominal = self.rhs, self.rtol, self.nominal
        n = len(y)
        rng = range(n)
        remaining = duration
        h = self.h if self.h is not None else INITIAL_STEP
        while remaining > 0.0:
            last = h >= remaining * (1.0 - 1e-12)
            hs = remaining if last else h
            k2 = rhs([y[i] + hs * A21 * k1[i] for i in rng])
            k3 = rhs([y[i] + hs * (A31 * k1[i] + A32 * k2[i]) for i in rng])
            k4 = rhs([y[i] + hs * (A41 * k1[i] + A42 * k2[i] + A43 * k3[i]) for i in rng])
            k5 = rhs([y[i] + hs * (A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i]) for i in rng])
            k6 = rhs([y[i] + hs * (A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i] + A65 * k5[i])
                      for i in rng])
            y_new = [y[i] + hs * (B1 * k1[i] + B3 * k3[i] + B4 * k4[i] + B5 * k5[i] + B6 * k6[i])
                     for i in rng]
            k7 = rhs(y_new)
            err = 0.0
            for i in rng:
                e = hs * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i])
                e = abs(e) / (rtol * (nominal[i] + max(abs(y[i]), abs(y_new[i]))))
                if not e <= err:       # also catches NaN
                    err = e
            if not math.isfinite(err):
                if hs <= MIN_STEP:
                    raise IntegrationError(f"state became non-finite: {y_new}")
                h = 0.1 * hs
                self.rejected += 1
                continue
            factor = 5.0 if err == 0.0 else min(5.0, max(0.2, 0.9 * err ** -0.2))
            if err <= 1.0:
                y, k1 = y_new, k7
                remaining = remaining - hs if not last else 0.0
                self.steps += 1
                # a step cut short to land on the end does not shrink the next proposal
                h = max(h, hs * factor) if last else hs * factor
            else:
                self.rejected += 1
                h = hs * factor
                if h < MIN_STEP:
                    raise IntegrationError(f"step size fell below {MIN_STEP} s at state {y}")
        self.h = h
        return y, k1
