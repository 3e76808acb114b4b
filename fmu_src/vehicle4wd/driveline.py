"""Gearbox, driveshaft and the two open differentials (MODEL_SPEC §4.3).

Ideal (lossless, massless) gears; there is no centre differential, so with identical tires and
equal left/right loads every wheel turns at w_w, w_ds = g_d * w_w and w_T = g_b * g_d * w_w.
The driveline is reduced to the wheel speed: its inertia J_eq = 2 n J_w + g_d^2 J_ds.
"""


class Driveline:
    def __init__(self, gear_ratio, differential_ratio, driveshaft_inertia_kgm2, wheel_inertia_kgm2,
                 wheels_per_axle):
        self.gear_ratio = gear_ratio
        self.differential_ratio = differential_ratio
        self.total_ratio = gear_ratio * differential_ratio          # turbine : wheel
        self.wheels_per_axle = wheels_per_axle
        self.equivalent_inertia = (2 * wheels_per_axle * wheel_inertia_kgm2
                                   + differential_ratio ** 2 * driveshaft_inertia_kgm2)

    def turbine_speed(self, wheel_speed):
        """w_T [rad/s] from the common wheel speed."""
        return self.total_ratio * wheel_speed

    def driveshaft_speed(self, wheel_speed):
        return self.differential_ratio * wheel_speed

    def wheel_acceleration(self, turbine_torque, tire_force_sum, rolling_torque_sum, wheel_radius):
        """d(w_w)/dt: J_eq w' = g_b g_d tau_T - r n (F_xf + F_xr) - n (tau_rr,f + tau_rr,r)."""
        n = self.wheels_per_axle
        return (self.total_ratio * turbine_torque - wheel_radius * n * tire_force_sum
                - n * rolling_torque_sum) / self.equivalent_inertia
