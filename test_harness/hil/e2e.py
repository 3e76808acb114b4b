"""AUTOSAR E2E profile 1 check (E2E_P01Check) and the E2E state machine (E2E_SMCheck) of a
receiver, configured by vehicle4wd_build/e2e_profile.py: the same behaviour as the C rig
runner's fmu_src/rig/v4_e2e.c (the tests run both on the same frames)."""
from vehicle4wd_build import e2e_profile as profile
from vehicle4wd_build.can_mapping import COUNTER_MODULO

COUNTER_MAX = COUNTER_MODULO - 1          # 14

# E2E_P01CheckStatusType
OK, NONEWDATA, WRONGCRC, SYNC, INITIAL, REPEATED, OKSOMELOST, WRONGSEQUENCE = (
    "OK", "NONEWDATA", "WRONGCRC", "SYNC", "INITIAL", "REPEATED", "OKSOMELOST", "WRONGSEQUENCE")
P01_STATUSES = (OK, NONEWDATA, WRONGCRC, SYNC, INITIAL, REPEATED, OKSOMELOST, WRONGSEQUENCE)
# E2E_PCheckStatusType (what the state machine counts)
P_OK, P_REPEATED, P_WRONGSEQUENCE, P_ERROR, P_NONEWDATA = "OK", "REPEATED", "WRONGSEQUENCE", "ERROR", "NONEWDATA"
# E2E_SMStateType
NODATA, INIT, VALID, INVALID = "NODATA", "INIT", "VALID", "INVALID"

_MAP = {OK: P_OK, OKSOMELOST: P_OK, SYNC: P_OK, REPEATED: P_REPEATED, NONEWDATA: P_NONEWDATA,
        WRONGSEQUENCE: P_WRONGSEQUENCE, INITIAL: P_WRONGSEQUENCE, WRONGCRC: P_ERROR}


def map_status(status):
    """E2E_P01MapStatusToSM (AUTOSAR 4.2 behaviour: INITIAL counts as WRONGSEQUENCE)."""
    return _MAP[status]


class P01Check:
    """E2E_P01Check's state and the check of one reception (data None: no new data)."""

    def __init__(self, data_id, crc, config=profile.CONFIG):
        self.data_id, self.crc, self.config = data_id, crc, config
        self.wait_for_first_data = True
        self.last_valid_counter = self.max_delta_counter = 0
        self.no_new_or_repeated_data = self.sync_counter = self.lost_data = 0

    def _ok_or_sync(self, ok):
        if self.no_new_or_repeated_data > self.config["max_no_new_or_repeated_data"]:
            self.sync_counter = self.config["sync_counter_init"]
        self.no_new_or_repeated_data = 0
        if self.sync_counter > 0:
            self.sync_counter -= 1
            return SYNC
        return ok

    def check(self, data):
        cfg = self.config
        self.max_delta_counter = min(COUNTER_MAX, self.max_delta_counter + 1)
        if data is None:
            self.no_new_or_repeated_data = min(COUNTER_MAX, self.no_new_or_repeated_data + 1)
            return NONEWDATA
        received = data[1] & 0x0F
        if len(data) < 2 or received > COUNTER_MAX or data[0] != self.crc(self.data_id, data):
            return WRONGCRC
        if self.wait_for_first_data:
            self.wait_for_first_data = False
            self.max_delta_counter = cfg["max_delta_counter_init"]
            self.last_valid_counter = received
            return INITIAL
        delta = (received - self.last_valid_counter) % (COUNTER_MAX + 1)
        if delta == 0:
            self.no_new_or_repeated_data = min(COUNTER_MAX, self.no_new_or_repeated_data + 1)
            return REPEATED
        if delta <= self.max_delta_counter:
            self.max_delta_counter = cfg["max_delta_counter_init"]
            self.last_valid_counter, self.lost_data = received, delta - 1
            return self._ok_or_sync(OK if delta == 1 else OKSOMELOST)
        self.no_new_or_repeated_data = 0
        self.sync_counter = cfg["sync_counter_init"]
        if self.sync_counter > 0:
            self.max_delta_counter = cfg["max_delta_counter_init"]
            self.last_valid_counter = received
        return WRONGSEQUENCE


class StateMachine:
    """E2E_SMCheck: the last `window_size` statuses, counts of OK and ERROR over them."""

    def __init__(self, config=profile.CONFIG):
        self.config = config
        self.state = NODATA
        self.window = [None] * config["window_size"]
        self.index = self.ok_count = self.error_count = 0

    def _add(self, status):
        self.window[self.index] = status
        self.index = (self.index + 1) % len(self.window)
        self.ok_count = self.window.count(P_OK)
        self.error_count = self.window.count(P_ERROR)

    def check(self, status):
        cfg, ok, err = self.config, None, None
        if self.state == NODATA:
            if status not in (P_ERROR, P_NONEWDATA):
                self._add(status)
                self.state = INIT
            return self.state
        self._add(status)
        ok, err = self.ok_count, self.error_count
        if self.state == INIT:
            if err <= cfg["max_error_init"] and ok >= cfg["min_ok_init"]:
                self.state = VALID
            elif err > cfg["max_error_init"]:
                self.state = INVALID
        elif self.state == VALID:
            if not (err <= cfg["max_error_valid"] and ok >= cfg["min_ok_valid"]):
                self.state = INVALID
        elif err <= cfg["max_error_invalid"] and ok >= cfg["min_ok_invalid"]:
            self.state = VALID
        return self.state


