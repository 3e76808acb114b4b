"""The end-to-end protection of the plant's CAN frames as AUTOSAR defines it: E2E profile 1
(E2E_P01) with the E2E state machine (E2E_SM), configured from the mapping table's
MAX_DELTA_COUNTER and TIMEOUT_CYCLES (can_mapping.py).

Profile 1, data-ID mode E2E_P01_DATAID_BOTH: byte 0 is the CRC-8 SAE J1850 (polynomial 0x1D)
over the data ID's low byte, its high byte and bytes 1..7, with profile 1's start value 0x00 and
no final XOR (the chained Crc_CalculateCRC8 calls of E2E_P01Protect); the alive counter 0..14 is
the low nibble of byte 1 (CounterOffset 8, CRCOffset 0); the data ID is the CAN identifier.

The receiver (the C rig runner's fmu_src/rig/v4_e2e.c and the Python test_harness/hil/e2e.py)
calls E2E_P01Check for every frame received and once, with no new data, at the end of every
cycle time of the frame in which none arrived; each status, mapped to the state machine's
(OK, REPEATED, WRONGSEQUENCE, ERROR, NONEWDATA; a frame whose CRC and counter are right but a
value is out of range counts as ERROR), goes into E2E_SMCheck. A frame's values are used when its
status is OK and the state machine is VALID after it; while the state machine is not VALID (before
the first frames, or WINDOW_SIZE checks without an OK one) the plant applies the timeout reaction.
"""
from . import can_mapping as mapping

PROFILE = "AUTOSAR E2E profile 1 (P01), data-ID mode BOTH"
CRC_START = 0x00

# E2E_P01ConfigType. MaxDeltaCounter grows by one per check call (per frame, or per cycle without
# one) and is reset to this after a frame used: the next frame may be up to MAX_DELTA_COUNTER ahead.
MAX_DELTA_COUNTER_INIT = mapping.MAX_DELTA_COUNTER - 1
MAX_NO_NEW_OR_REPEATED_DATA = 14
SYNC_COUNTER_INIT = 0             # a wrong sequence does not move the reference counter

# E2E_SMConfigType: the window is the timeout (TIMEOUT_CYCLES checks without an OK one: INVALID)
WINDOW_SIZE = mapping.TIMEOUT_CYCLES
MIN_OK_STATE_INIT, MAX_ERROR_STATE_INIT = 1, 1
MIN_OK_STATE_VALID, MAX_ERROR_STATE_VALID = 1, 2
MIN_OK_STATE_INVALID, MAX_ERROR_STATE_INVALID = 1, 1

CONFIG = dict(max_delta_counter_init=MAX_DELTA_COUNTER_INIT, max_no_new_or_repeated_data=MAX_NO_NEW_OR_REPEATED_DATA,
              sync_counter_init=SYNC_COUNTER_INIT, window_size=WINDOW_SIZE,
              min_ok_init=MIN_OK_STATE_INIT, max_error_init=MAX_ERROR_STATE_INIT,
              min_ok_valid=MIN_OK_STATE_VALID, max_error_valid=MAX_ERROR_STATE_VALID,
              min_ok_invalid=MIN_OK_STATE_INVALID, max_error_invalid=MAX_ERROR_STATE_INVALID)
