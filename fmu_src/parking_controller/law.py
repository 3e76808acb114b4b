"""The reference parking control law: legs driven one after the other, each as

    HOLD -> RELEASE -> DRIVE -> STOP -> (next leg's HOLD, or DONE)

HOLD     brake at `hold_brake`, throttle 0, the leg's gear selected (gear changes only here, at
         rest), for at least `settle_time` and until the vehicle is at rest and (when the step is
         given `gear_engaged`) the gearbox reports the gear engaged.
RELEASE  hill-hold hand-over. The brake is released at `release_rate` with the throttle at 0
         (only the idle governor's creep drives). Where the slope is stronger than the creep, the
         wheels break away backwards first: a backward speed above `rollback_speed`, once the
         vehicle has rolled back more than `rollback_distance` (not the tire carcass), re-applies
         the brake at `reapply_rate` and latches "uphill", from when on the throttle rises at
         `throttle_ramp` under the brake, which is released again as soon as the vehicle stops
         rolling back (or once the brake is off and the vehicle still does not go). The
         drivetrain has taken over when the vehicle moves the right way faster than `go_speed`
         and is `go_distance` ahead of where the release began (not a bounce of the tires):
         DRIVE starts bumplessly, its integrator
         initialised with the throttle reached (the slope feed-forward found by the hand-over).
DRIVE    speed profile from the distance to go e:  v_ref = clamp(sqrt(2 a_dec (e - e_creep)),
         v_creep, v_cruise), its rise limited to `acceleration`: the vehicle arrives at creep
         speed `creep_distance` e_creep before the target and creeps the rest, so that the stop
         starts from a low, well-tracked speed. PI speed loop on the effort
         u = kp (v_ref - v) + I, saturated to [-1/brake_gain, throttle_max] with back-calculation
         anti-windup (time constant `anti_windup_time`); u > 0 is throttle, u < 0 is brake
         (brake = -u brake_gain).
STOP     when the predicted stopping distance v stop_lag + v^2 / (2 stop_deceleration) reaches
         the distance to go (or the target is passed): throttle 0, brake rising at
         `stop_brake_rate` to `hold_brake`. The leg ends after `standstill_time` below
         `standstill_speed`.
DONE     brake held at `hold_brake`, gear N, `done` true.

Leg targets are cumulative from the position at the first step, so errors do not add up from leg
to leg. Every quantity is signed along the leg (s = sign of the leg): s*v is the speed towards the
target, so one law serves D and R, uphill and downhill.
"""
import math

from .variables import LEG_NAMES

HOLD, RELEASE, DRIVE, STOP, DONE = range(5)
KMH = 1.0 / 3.6


def _clamp(x, lo, hi):
    return lo if x < lo else hi if x > hi else x


class ParkingController:
    """Discrete-time controller: `step(dt, speed, position[, gear_engaged])` returns the outputs to apply over the
    next communication step. `p` maps parameter names (variables.PARAMETERS) to values."""

    def __init__(self, p, legs=None):
        self.p = dict(p)
        if legs is None:
            legs = [p[n] for n in LEG_NAMES]
            if 0.0 in legs:
                legs = legs[:legs.index(0.0)]
        self.legs = list(legs)
        self.speed_limit = math.inf  # m/s, a cap of the profile the caller may set each step (not below creep)
        self.leg = 0                 # index into self.legs
        self.phase = HOLD if self.legs else DONE
        self.origin = None           # position at the first step
        self.timer = 0.0             # time in the current phase (HOLD) or at rest (STOP)
        self.integral = 0.0
        self.throttle = 0.0
        self.brake = p["hold_brake"]
        self.uphill = False
        self.v_ref = 0.0
        self.anchor = 0.0            # position where the brake release started
        self.hold_level = 0.0        # brake that held the vehicle after a roll-back (+ margin)

    # -- outputs -----------------------------------------------------------------------------
    @property
    def direction(self):
        return 0 if self.phase == DONE else (1 if self.legs[self.leg] > 0 else -1)

    @property
    def gear(self):
        return self.direction

    @property
    def done(self):
        return self.phase == DONE

    @property
    def origin_or_zero(self):
        return 0.0 if self.origin is None else self.origin

    @property
    def target(self):
        origin = 0.0 if self.origin is None else self.origin
        return origin + sum(self.legs[:min(self.leg + 1, len(self.legs))])

    def outputs(self):
        return {"throttle": self.throttle, "brake": self.brake, "gear": self.gear, "done": self.done,
                "leg": 0 if self.done else self.leg + 1, "phase": self.phase,
                "speed_reference": self.direction * self.v_ref, "position_target": self.target}

    # -- state (FMU get/set state) -----------------------------------------------------------
    STATE = ("leg", "phase", "origin", "timer", "integral", "throttle", "brake", "uphill", "v_ref", "anchor", "hold_level")

    def snapshot(self):
        return {k: getattr(self, k) for k in self.STATE}

    def restore(self, snap):
        if set(snap) != set(self.STATE):
            raise ValueError("not a state of this law")
        for k in self.STATE:
            setattr(self, k, snap[k])

    # -- the law ------------------------------------------------------------------------------
    def step(self, dt, speed, position, gear_engaged=None, ready=True):
        """`ready`: the caller's own condition for a leg's start (e.g. the steering at its
        request), waited for in HOLD like the gear."""
        if self.origin is None:
            self.origin = position
        if self.phase == DONE:
            self.throttle, self.brake, self.v_ref = 0.0, self.p["hold_brake"], 0.0
            return self.outputs()
        p = self.p
        s = self.direction
        v = s * speed                             # speed towards the target
        to_go = s * (self.target - position)      # distance to go
        still = abs(speed) < p["standstill_speed"]
        if self.phase == HOLD:
            self._hold(dt, still and gear_engaged in (None, s) and ready, position)
        elif self.phase == RELEASE:
            self._release(dt, v, s * (self.anchor - position))
        if self.phase == DRIVE:
            self._drive(dt, v, to_go)
        if self.phase == STOP:
            self._stop(dt, still)
        return self.outputs()

    def _hold(self, dt, ready, position):
        p = self.p
        self.throttle, self.v_ref = 0.0, 0.0
        self.brake = min(p["hold_brake"], self.brake + p["stop_brake_rate"] * dt)
        self.timer = self.timer + dt if ready else 0.0
        if self.timer >= p["settle_time"] - 1e-12:
            self.phase, self.timer, self.uphill, self.anchor = RELEASE, 0.0, False, position

    def _release(self, dt, v, rolled):
        p = self.p
        rolling_back = v < -p["rollback_speed"] and rolled > p["rollback_distance"]
        if not self.uphill:
            if rolling_back:                      # the slope beats the creep: hold, then throttle
                self.uphill = True
                self.hold_level = min(p["hold_brake"], self.brake + p["hold_margin"])
            elif self.brake == 0.0 and v <= p["go_speed"]:
                self.uphill, self.hold_level = True, 0.0   # brake off and still not going
            else:
                self.brake = max(0.0, self.brake - p["release_rate"] * dt)
        if self.uphill:
            if rolling_back:
                self.hold_level = min(p["hold_brake"], self.hold_level + p["reapply_rate"] * dt)
            if v <= p["go_speed"]:
                self.throttle = min(p["throttle_max"], self.throttle + p["throttle_ramp"] * dt)
            # the drive takes over the brake's share as the throttle rises (brake_gain: brake
            # per unit of throttle-equivalent effort)
            self.brake = max(0.0, self.hold_level - self.throttle * p["brake_gain"])
        if v > p["go_speed"] and -rolled > p["go_distance"]:   # really going, not a tire bounce
            self.phase = DRIVE
            self.v_ref = max(v, 0.0)
            # bumpless transfer: the loop starts from the net effort applied now, throttle less
            # the brake still on (the slope feed-forward the hand-over found)
            effort = self.throttle - self.brake / p["brake_gain"]
            self.integral = effort - p["speed_kp"] * (self.v_ref - v)

    def _profile(self, to_go):
        p = self.p
        v_prof = math.sqrt(2.0 * p["deceleration"] * max(to_go - p["creep_distance"], 0.0))
        return _clamp(v_prof, p["creep_speed"] * KMH, min(p["cruise_speed"] * KMH, max(self.speed_limit,
                                                                                        p["creep_speed"] * KMH)))

    def _drive(self, dt, v, to_go):
        p = self.p
        stopping = max(v, 0.0) * p["stop_lag"] + max(v, 0.0) ** 2 / (2.0 * p["stop_deceleration"])
        if to_go <= stopping:
            self.phase, self.timer, self.integral = STOP, 0.0, 0.0
            return
        v_ref = min(self._profile(to_go), self.v_ref + p["acceleration"] * dt)
        feed_forward = p["acceleration_feedforward"] * (v_ref - self.v_ref) / dt
        self.v_ref = v_ref
        error = v_ref - v
        u_free = feed_forward + p["speed_kp"] * error + self.integral
        u = _clamp(u_free, -1.0 / p["brake_gain"], p["throttle_max"])
        self.integral += (p["speed_ki"] * error + (u - u_free) / p["anti_windup_time"]) * dt
        self.throttle = max(u, 0.0)
        self.brake = max(-u, 0.0) * p["brake_gain"]

    def _stop(self, dt, still):
        p = self.p
        self.throttle, self.v_ref = 0.0, 0.0
        self.brake = min(p["hold_brake"], self.brake + p["stop_brake_rate"] * dt)
        self.timer = self.timer + dt if still else 0.0
        if self.timer >= p["standstill_time"] - 1e-12:
            self.timer = 0.0
            if self.leg + 1 < len(self.legs):
                self.leg += 1
                self.phase = HOLD
            else:
                self.phase = DONE
                self.brake = p["hold_brake"]
