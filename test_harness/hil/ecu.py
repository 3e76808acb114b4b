"""An emulated parking ECU for the HIL bridge: the reference control law
(fmu_src/parking_controller/law.py) behind the bus, seeing only the plant's frames.

Each cycle (the manoeuvre's step, 10 ms, on its own absolute schedule) the ECU
- reads the frames that arrived (end-to-end checked like the plant's receiver, codec.Receiver);
- estimates position and speed from the wheel pulses, the measured wheel speed, the
  accelerometer and the brake-holding flags (MotionEstimator of
  fmu_src/parking_controller/estimator.py, the one the controller FMU runs: odometry by pulses
  refined between edges, the accelerometer below the wheel-speed sensor's minimum speed, the tires' slip taken
  off the wheel travel);
- steps the law with the estimates in place of position and vehicle_speed, and sends its
  throttle, brake, gear and done in ECU_PedalRequest (every cycle) and ECU_GearRequest (every
  second cycle, its 20 ms). The one thing it adds to the law: it requests the electric parking
  brake once the law reports done (the car is parked).
- While a plant frame is missing or timed out it does not step the law and requests throttle 0
  and at least the law's hold brake (its own safe state).
`stop_at` [s of the run] silences it (a stopped ECU, for the plant's timeout reaction).
"""
import math
import threading
import time

import can

from vehicle4wd_build import can_mapping as mapping, controller

from .. import sil
from . import codec
from .timing import tight_timer_slack
ParkingController = controller.module("law").ParkingController
MotionEstimator = controller.module("estimator").MotionEstimator
CONTROLLER_DEFAULTS = controller.module("variables").DEFAULTS

WHEEL, DYNAMICS, STATUS = "V4_WheelSpeed", "V4_Dynamics", "V4_DriveStatus"
TRACE = ("time", "position_estimate", "speed_estimate", "pulse_count", "phase", "leg", "speed_reference",
         "position_target", "throttle", "brake", "gear", "parking_brake", "done", "lateness")


class ReferenceEcu(threading.Thread):
    """The emulated ECU in its own thread, on its own bus connection (`bus_factory()`)."""

    def __init__(self, bus_factory, controller_values, calibration, period, stop_at=None, offset=0.002):
        super().__init__(name="reference-ecu", daemon=True)
        self.bus = bus_factory()
        self.params = {**{k: CONTROLLER_DEFAULTS[k] for k in CONTROLLER_DEFAULTS
                          if k not in ("vehicle_speed", "position")}, **controller_values}
        self.law = ParkingController(self.params)
        self.estimator = MotionEstimator(**calibration)
        self.period = period
        self.stop_at = stop_at
        self.receivers = {f.frame_id: codec.Receiver(f) for f in mapping.PLANT_FRAMES}
        self.wheel = self.receivers[mapping.BY_NAME[WHEEL].frame_id]
        self.dynamics = self.receivers[mapping.BY_NAME[DYNAMICS].frame_id]
        self.status = self.receivers[mapping.BY_NAME[STATUS].frame_id]
        self.senders = {f.name: codec.Sender(f) for f in mapping.ECU_FRAMES}
        self.every = {f.name: max(1, int(round(f.cycle_ms / 1000.0 / period))) for f in mapping.ECU_FRAMES}
        self.trace = []
        self.unknown_frames = 0
        self.send_errors = 0
        self.cycles = 0
        self.stopped_at = None
        self.error = None
        self.start_time = None          # perf_counter of t = 0 of the run, set by the bridge
        self.offset = offset            # the ECU's cycles start this long after t = 0 [s]
        self._quit = threading.Event()

    def quit(self):
        self._quit.set()

    def _drain(self, now):
        while True:
            msg = self.bus.recv(timeout=0)
            if msg is None:
                return
            rx = self.receivers.get(msg.arbitration_id)
            if rx is None or msg.is_extended_id:
                self.unknown_frames += 1
            else:
                rx.accept(msg.data, now)

    def _requests(self, running):
        law = self.law
        if running:
            throttle, brake = law.throttle, law.brake
        else:
            throttle, brake = 0.0, max(law.brake, self.params["hold_brake"])
        return {"throttle": throttle, "brake": brake, "gear": law.gear, "parking_brake": law.done,
                "done": law.done}

    def run(self):
        tight_timer_slack()               # this thread only
        try:
            self._run()
        except Exception as e:           # reported by the bridge, never a silent end
            self.error = f"{type(e).__name__}: {e}"

    def _run(self):
        clock = time.perf_counter
        while self.start_time is None and not self._quit.is_set():
            time.sleep(0.001)
        t0 = self.start_time
        for j in range(1 << 62):
            t_run = self.offset + j * self.period
            deadline = t0 + t_run
            delay = deadline - clock()
            if delay > 0:
                time.sleep(delay)
            if self._quit.is_set():
                return
            now = clock()
            if self.stop_at is not None and t_run >= self.stop_at:
                self.stopped_at = t_run
                return
            self._drain(now)
            running = not any(rx.poll(now) for rx in (self.wheel, self.dynamics, self.status))
            x = v = math.nan
            if running:
                wheel, status = self.wheel.values, self.status.values
                held = status["brake_locked"] or status["parking_brake_engaged"]
                x, v = self.estimator.update(wheel["wheel_pulse_count"], wheel["wheel_speed_measured"],
                                             self.dynamics.values["acceleration_measured"], held, self.period)
                self.law.step(self.period, v, x)
            req = self._requests(running)
            for f in mapping.ECU_FRAMES:
                if j % self.every[f.name] == 0:
                    data = self.senders[f.name].encode(req)
                    try:
                        self.bus.send(can.Message(arbitration_id=f.frame_id, data=data, is_extended_id=False),
                                      timeout=0)
                    except can.CanError:
                        self.send_errors += 1
            out = self.law.outputs()
            self.trace.append((t_run, x, v, self.wheel.values["wheel_pulse_count"] if self.wheel.values else 0,
                               out["phase"], out["leg"], out["speed_reference"], out["position_target"],
                               req["throttle"], req["brake"], req["gear"], req["parking_brake"], req["done"],
                               now - deadline))
            self.cycles += 1

    def report(self):
        now = time.perf_counter()
        lateness = [row[-1] for row in self.trace]
        return {"cycles": self.cycles, "period_s": self.period, "stopped_at_s": self.stopped_at,
                "error": self.error, "unknown_frames": self.unknown_frames,
                "send_errors": self.send_errors,
                "frames_sent": {n: s.sent for n, s in self.senders.items()},
                "plant_frames": {mapping.BY_ID[i].name: rx.report(now) for i, rx in self.receivers.items()},
                "lateness_us": _stats_us(lateness)}

    def close(self):
        self.bus.shutdown()


def _stats_us(seconds):
    import numpy as np
    s = np.asarray(seconds, dtype=float)
    if s.size == 0:
        return {"median": math.nan, "p99": math.nan, "max": math.nan, "n": 0}
    return {"median": float(np.median(s) * 1e6), "p99": float(np.percentile(s, 99) * 1e6),
            "max": float(np.max(s) * 1e6), "n": int(s.size)}


def _controller_values(manoeuvre):
    DEFAULTS = controller.module("variables").DEFAULTS
    return {**{k: v for k, v in DEFAULTS.items() if k not in ("vehicle_speed", "position")},
            **manoeuvre.values.get(sil.CONTROLLER, {})}


def _legs(values):
    legs = []
    for i in range(1, 5):
        d = float(values[f"leg_{i}_distance"])
        if d == 0.0:
            break
        legs.append(d)
    return legs


def ecu_calibration(vehicle):
    """The emulated ECU's calibration of the car: the plant's values of the manoeuvre (else the
    plant's defaults) of wheel radius, pulses per revolution, the wheel-speed sensor's minimum
    speed, and the tires' slip stiffness per load B C D of their Magic Formula."""
    from vehicle4wd.parameters import DEFAULTS
    from vehicle4wd.tire import magic_formula_B

    def value(name):
        return float(vehicle.get(name, DEFAULTS[name]))

    shape = value("mf_shape_C")
    b = magic_formula_B(shape, value("mf_curvature_E"), value("peak_slip"))
    return {"radius": value("wheel_radius"), "pulses_per_revolution": int(value("wheel_pulses_per_revolution")),
            "sensor_min_speed": value("wheel_speed_sensor_min_speed"),
            "slip_stiffness": b * shape * value("peak_force") / value("rated_load")}
