"""The FMI 2.0 value access and interface rules shared by the plant's and the controller's
pythonfmu adapters (vehicle4wd/slave.py, parking_controller/slave.py).

Standard library and pythonfmu only, and nothing of either model: a package of its own, which
vehicle4wd_build/fmus.py ships in both FMUs (as vehicle4wd_fmi_access_<hash>, named per build like
the model's package), so neither model's package imports the other.

`TableSlave` is a pythonfmu Fmi2Slave driven by a variable table (objects with name, type,
causality, min, max): a subclass gives the table, its check_value(name, value) and four hooks
(_value_of, _store, _current_time, _take_step). It implements the rules both FMUs keep (and the
native FMU's C layer keeps too, word for word):
- nothing raises into pythonfmu (pythonfmu turns an exception into fmi2Fatal and keeps using the
  freed instance);
- a refused call (unknown value reference, getter or setter of the wrong type, a call in the wrong
  FMI mode, a malformed FMU state) is logged with category REFUSED_CATEGORY, which the FMU's
  loader (fmu_src/vehicle4wd_loader/loader.c) turns into fmi2Error for the call, and reported once more by
  the next fmi2DoStep (fmi2Discard); a getter answers it with NaN / 0 / false / "";
- a bad value (NaN, inf, out of range) is refused and stays refused (every step is discarded)
  until a valid value is set; a write that can never be valid (to an output, to a fixed parameter
  after initialization, anything after fmi2Terminate) is refused and reported once, by the next
  step, like a refused call (the setter returns fmi2OK in both cases, as the native FMU's);
- FMI modes are tracked; fmi2DoStep takes a finite step 0 < h <= MAX_COMMUNICATION_STEP from the
  FMU's current time, at a resolution the time can represent, in step mode only;
- the loader channel: fmi2SetString on CHANNEL_VR with the key the loader sent first answers the
  loader's status query (mode, time, whether the last step was discarded) and its refusals (see
  loader.c). Without the key such a call is an unknown value reference like any other.
"""
import math

import collections

from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Status
from pythonfmu.logmsg import LogMsg

__all__ = ["INSTANTIATED", "INITIALIZATION", "STEP", "TERMINATED", "MODES", "REAL", "INTEGER", "BOOLEAN",
           "STRING", "MAX_COMMUNICATION_STEP", "MAX_START_TIME", "SENTINEL", "CONVERT", "CHANNEL_VR",
           "REFUSED_CATEGORY", "STATUS_CATEGORY", "VR_WRAP", "TableSlave", "is_number", "typed"]

INSTANTIATED, INITIALIZATION, STEP, TERMINATED = ("instantiated", "initialization mode", "step mode",
                                                  "terminated")
MODES = (INSTANTIATED, INITIALIZATION, STEP, TERMINATED)
REAL, INTEGER, BOOLEAN, STRING = "Real", "Integer", "Boolean", "String"
# Largest communication step (s): refuses absurd steps (1e9 s) before any work.
MAX_COMMUNICATION_STEP = 1000.0
# Largest |start time| (s, ~31 years): beyond it the time resolution (ulp 1.2e-7 s at 1e9 s)
# no longer resolves the integrators' steps.
MAX_START_TIME = 1e9
# the messages of refused calls kept for the next fmi2DoStep, "; "-joined: at most this many
# characters (the native FMU's fixed buffer, fmi_common.c PENDING - 1), so that memory stays bounded
# however many calls are refused between two steps
PENDING_CHARACTERS = 4095
# what a getter returns for a value reference it refuses
SENTINEL = {REAL: math.nan, INTEGER: 0, BOOLEAN: False, STRING: ""}
CONVERT = {REAL: float, INTEGER: int, BOOLEAN: bool, STRING: str}
# the loader channel (loader.c: CHANNEL_VR, REFUSED_CATEGORY, STATUS_CATEGORY)
CHANNEL_VR = 0xFFFFFFFE
REFUSED_CATEGORY = "vehicle4wd:refused"
STATUS_CATEGORY = "vehicle4wd:status"
# Messages to the loader go through an outbox, not pythonfmu's log queue: pythonfmu 0.7.0's wrapper
# keeps a reference to the text of every message it forwards (about 150 bytes a message, never
# freed). With the loader channel open, log() puts the message in the outbox and one shared marker
# (always the same objects, so nothing accumulates) in the log queue; on the marker the loader asks
# for the outbox ("<key> drain") and reads it one message at a time through fmi2GetString on
# CHANNEL_VR ("STATUS CATEGORY TEXT", "" when empty).
OUTBOX_CATEGORY = "vehicle4wd:outbox"
OUTBOX_LIMIT = 10000         # messages kept between two drains (the loader drains after every call)
_OUTBOX_MARKER = LogMsg(Fmi2Status.ok, OUTBOX_CATEGORY, "")
VR_WRAP = 1 << 32            # pythonfmu hands value references over as signed 32-bit integers


def is_number(x):
    return type(x) is float or isinstance(x, (int, float)) and not isinstance(x, bool)


def typed(var, value):
    """value is of var's FMI type (as stored in a state: bool, int or a number)"""
    if var.type == BOOLEAN:
        return isinstance(value, bool)
    if var.type == INTEGER:
        return isinstance(value, int) and not isinstance(value, bool)
    return is_number(value)


class TableSlave(Fmi2Slave):
    """Base of both adapters. Subclasses set TABLE (the variables in value-reference order),
    _by_vr (dict(enumerate(TABLE))), CHECK_VALUE(name, value) -> None or a message (a static
    method), and implement the hooks below."""
    TABLE = ()
    _by_vr = {}
    CHECK_VALUE = None

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._mode = INSTANTIATED
        self._start_time = 0.0
        self._errors = {}            # variable name -> message of a refused value (until a valid one)
        self._pending = []           # messages of refused calls, reported by the next fmi2DoStep
        self._discarded = False      # the last fmi2DoStep returned fmi2Discard (fmi2Terminated)
        self._loader_key = None
        self._outbox = collections.deque()
        self._marked = False         # the marker is in pythonfmu's log queue
        self._draining = False       # the loader reads the outbox

    # -- hooks ---------------------------------------------------------------------------------
    def _value_of(self, var):
        """The value of a variable of the table (a valid value reference of its type)."""
        raise NotImplementedError

    def _store(self, var, value):
        """Keep a valid value of a parameter or input."""
        raise NotImplementedError

    def _current_time(self):
        """The FMU's time in step mode (fmi2LastSuccessfulTime)."""
        raise NotImplementedError

    def _take_step(self, t, h):
        """The step from t of size h, all checks passed; True, or False after logging why not."""
        raise NotImplementedError

    def _blocking_problems(self):
        """Messages (besides refused calls and values) that refuse every step, e.g. a failed
        initialization."""
        return []

    # -- messages --------------------------------------------------------------------------------
    def log(self, msg, status=Fmi2Status.ok, category=None, debug=None):
        if self._loader_key is None:         # no loader channel: pythonfmu's log queue
            super().log(msg, status, category)
            return
        if category is None:
            category = f"logStatus{status.name.capitalize()}"
            category = category if category in self.log_categories else "logAll"
        if len(self._outbox) < OUTBOX_LIMIT:
            self._outbox.append(f"{int(status)} {category} {msg}")
        if not self._marked:
            self.log_queue.append(_OUTBOX_MARKER)
            self._marked = True

    def _error(self, message):
        self.log(message, Fmi2Status.error, "logStatusError")

    def _refuse_call(self, message):
        """A call that could not apply: logged now (fmi2Error through the loader), reported by
        the next fmi2DoStep."""
        self._add_pending(message)
        self.log(message, Fmi2Status.error, REFUSED_CATEGORY)

    def _refuse_value(self, name, message):
        """A bad value: refused until a valid value of the variable is set."""
        self._errors[name] = message
        self._error(message + " (value refused)")

    def _refuse_write(self, message):
        """A write that can never be valid: reported once, by the next step."""
        self._add_pending(message)
        self._error(message + " (value refused)")

    def _add_pending(self, message):
        """Keep a refused call's message for the next step while the "; "-joined messages are
        shorter than PENDING_CHARACTERS (the step reports them cut to that length)."""
        if len("; ".join(self._pending)) < PENDING_CHARACTERS:
            self._pending.append(message)

    # -- getters -----------------------------------------------------------------------------------
    def _describe(self, vr, type_):
        var = self._by_vr.get(vr)
        if var is None:
            return f"unknown value reference {vr} (this FMU has 0 ... {len(self.TABLE) - 1})"
        return f"value reference {vr} is {var.name}, of type {var.type}, not {type_}"

    def _get(self, fmi_name, type_, vrs):
        try:
            by_vr, convert, values = self._by_vr, CONVERT[type_], []
            for vr in vrs:
                if vr < 0:
                    vr += VR_WRAP
                var = by_vr.get(vr)
                if var is None or var.type != type_:
                    self._refuse_call(f"{fmi_name}: {self._describe(vr, type_)}; returned {SENTINEL[type_]!r}")
                    values.append(SENTINEL[type_])
                else:
                    values.append(convert(self._value_of(var)))
            return values
        except Exception as e:     # never raise into pythonfmu
            self._refuse_call(f"{fmi_name} failed: {e!r}")
            return [SENTINEL[type_]] * len(vrs)

    def get_real(self, vrs):
        return self._get("fmi2GetReal", REAL, vrs)

    def get_integer(self, vrs):
        return self._get("fmi2GetInteger", INTEGER, vrs)

    def get_boolean(self, vrs):
        return self._get("fmi2GetBoolean", BOOLEAN, vrs)

    def get_string(self, vrs):
        if self._draining and len(vrs) == 1 and vrs[0] in (CHANNEL_VR, CHANNEL_VR - VR_WRAP):
            if self._outbox:
                return [self._outbox.popleft()]
            self._draining = self._marked = False
            return [""]
        return self._get("fmi2GetString", STRING, vrs)

    # -- setters ---------------------------------------------------------------------------------
    def _set(self, fmi_name, type_, vrs, values):
        try:
            if len(vrs) != len(values):
                return self._refuse_call(f"{fmi_name}: {len(vrs)} value references, {len(values)} values")
            for vr, value in zip(vrs, values):
                self._set_one(fmi_name, type_, vr, value)
        except Exception as e:     # never raise into pythonfmu
            self._refuse_call(f"{fmi_name} failed: {e!r}")

    def _set_one(self, fmi_name, type_, vr, value):
        if vr < 0:
            vr += VR_WRAP
        var = self._by_vr.get(vr)
        if var is None or var.type != type_:
            self._refuse_call(f"{fmi_name}: {self._describe(vr, type_)}; nothing set")
        else:
            self._set_value(var, value)

    def _set_value(self, var, value):
        name = var.name
        if var.causality == "output":
            return self._refuse_write(f"{name} is an output and cannot be set")
        if self._mode == TERMINATED:
            return self._refuse_write(f"{name} cannot be set after fmi2Terminate")
        if var.causality == "parameter" and self._mode == STEP:
            return self._refuse_write(f"{name} is a fixed parameter and cannot change after initialization")
        problem = self.CHECK_VALUE(name, value)
        if problem:
            return self._refuse_value(name, problem)
        self._errors.pop(name, None)
        self._store(var, value)

    def set_real(self, vrs, values):
        self._set("fmi2SetReal", REAL, vrs, values)

    def set_integer(self, vrs, values):
        self._set("fmi2SetInteger", INTEGER, vrs, values)

    def set_boolean(self, vrs, values):
        self._set("fmi2SetBoolean", BOOLEAN, vrs, values)

    def set_string(self, vrs, values):
        if len(vrs) == 1 and vrs[0] in (CHANNEL_VR, CHANNEL_VR - VR_WRAP) and self._channel(values[0]):
            return
        self._set("fmi2SetString", STRING, vrs, values)

    # -- the loader channel ------------------------------------------------------------------------
    def _channel(self, message):
        """True if `message` was the loader's (see loader.c)."""
        try:
            if self._loader_key is None:
                if isinstance(message, str) and len(message) == 32 and " " not in message:
                    self._loader_key = message
                    return True
                return False
            key, _, command = str(message).partition(" ")
            if key != self._loader_key:
                return False
            command, _, text = command.partition(" ")
            if command == "drain":
                self._draining = True
            elif command == "status":
                time = self._current_time() if self._mode in (STEP, TERMINATED) else 0.0
                self.log(f"{MODES.index(self._mode)} {float(time).hex()} {int(self._discarded)}",
                         Fmi2Status.ok, STATUS_CATEGORY)
            elif command == "refuse":
                self._refuse_call(text)
            elif command == "boolean":           # an fmi2Boolean other than 0 and 1 (loader.c)
                vr, value = (int(x) for x in text.split())
                self._set_one("fmi2SetBoolean", BOOLEAN, vr, value)
            return True
        except Exception as e:     # never raise into pythonfmu
            self._error(f"loader channel: {e!r}")
            return True

    # -- life cycle ------------------------------------------------------------------------------
    def _in_mode(self, fmi_name, *modes):
        if self._mode in modes:
            return True
        self._refuse_call(f"{fmi_name} refused in {self._mode} (allowed in: {', '.join(modes)})")
        return False

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        try:
            if not self._in_mode("fmi2SetupExperiment", INSTANTIATED):
                return
            if not (is_number(start_time) and abs(start_time) <= MAX_START_TIME):
                return self._refuse_call(f"fmi2SetupExperiment: start time {start_time!r} is not a number "
                                         f"in [-{MAX_START_TIME:g}, {MAX_START_TIME:g}] s; the FMU starts at t = 0")
            if stop_time is not None and not (is_number(stop_time) and stop_time >= start_time):
                self._error(f"fmi2SetupExperiment: stop time {stop_time!r} before the start time "
                            f"{start_time!r} ignored (this FMU does not use the stop time)")
            self._start_time = float(start_time)
        except Exception as e:
            self._refuse_call(f"fmi2SetupExperiment failed: {e!r}")

    def enter_initialization_mode(self):
        if self._in_mode("fmi2EnterInitializationMode", INSTANTIATED):
            self._mode = INITIALIZATION

    def terminate(self):
        if self._mode == TERMINATED:
            self._error("fmi2Terminate called twice")
        self._mode = TERMINATED

    # -- fmi2DoStep ------------------------------------------------------------------------------
    def do_step(self, current_time, step_size):
        try:
            problem = self._step_problem(current_time, step_size)
            if problem and self._mode != STEP:       # an illegal call: fmi2Error through the loader
                self.log(f"step at t = {current_time!r} refused: {problem}", Fmi2Status.error, REFUSED_CATEGORY)
                ok = False
            elif problem:
                self._error(f"step at t = {current_time!r} refused: {problem}")
                ok = False
            else:
                ok = self._take_step(current_time, step_size)
        except Exception as e:       # never raise into pythonfmu
            self._error(f"step at t = {current_time!r} failed: internal error: {e!r}")
            ok = False
        self._discarded = not ok
        return ok

    def _step_problem(self, t, h):
        """Why a step from t of size h cannot be taken (None if it can); takes the pending
        messages of refused calls."""
        if self._mode != STEP:
            return ("fmi2DoStep called after fmi2Terminate" if self._mode == TERMINATED else
                    f"fmi2DoStep called before initialization ({self._mode}; call "
                    "fmi2ExitInitializationMode first)")
        pending = "; ".join(self._pending)[:PENDING_CHARACTERS]
        problems = ([pending] if self._pending else []) + self._blocking_problems() + list(self._errors.values())[:1]
        if problems:
            self._pending = []
            return "; ".join(problems)
        if not (is_number(h) and 0.0 < h <= MAX_COMMUNICATION_STEP):     # NaN fails the comparison
            return (f"communication step size {h!r} s must be finite, > 0 and <= {MAX_COMMUNICATION_STEP} s "
                    "(this FMU's limit)")
        if not (is_number(t) and math.isfinite(t)):
            return f"communication point {t!r} is not finite"
        now = self._current_time()
        if not math.isclose(t, now, rel_tol=1e-12, abs_tol=1e-12):
            return f"the FMU is at t = {now!r} (restore an FMU state to go back in time)"
        if t + h == t:
            return f"communication step size {h!r} s is below the time resolution at t = {t!r}"
        return None

    # -- FMU states: the fields every state of both adapters carries ---------------------------
    def _common_state(self):
        return {"mode": self._mode, "start_time": self._start_time, "errors": self._errors,
                "pending": self._pending, "discarded": self._discarded}

    def _validated_common(self, state, settable):
        """(mode, start_time, errors, pending, discarded) of a state, checked; raises ValueError."""
        mode, start_time = state["mode"], state["start_time"]
        if mode not in MODES:
            raise ValueError(f"unknown FMI mode {mode!r}")
        if not (is_number(start_time) and abs(start_time) <= MAX_START_TIME):
            raise ValueError(f"start time {start_time!r} is not a number in [-{MAX_START_TIME:g}, {MAX_START_TIME:g}] s")
        errors, pending, discarded = state["errors"], state["pending"], state["discarded"]
        if not (isinstance(errors, dict) and set(errors) <= set(settable)
                and all(isinstance(m, str) for m in errors.values())):
            raise ValueError("malformed refused-value messages")
        if not (isinstance(pending, list) and all(isinstance(m, str) for m in pending)):
            raise ValueError("malformed pending messages")
        if not isinstance(discarded, bool):
            raise ValueError("malformed step result")
        return mode, float(start_time), dict(errors), list(pending), discarded
