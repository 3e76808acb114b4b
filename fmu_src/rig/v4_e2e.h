/* The receiver's end-to-end check of the plant's CAN frames: AUTOSAR E2E profile 1 (E2E_P01Check:
 * CRC-8 SAE J1850 over the data ID in mode BOTH and the payload, 4-bit alive counter 0..14 in the
 * low nibble of byte 1) and the E2E state machine (E2E_SMCheck: windowed counts of OK and ERROR
 * statuses, states NODATA, INIT, VALID, INVALID). The configuration is generated into
 * v4_can_table.h from vehicle4wd_build/e2e_profile.py, which the Python receiver
 * (test_harness/hil/e2e.py) follows too: one behaviour on both sides of the bus.
 * C99, the C library only. */
#ifndef V4_E2E_H
#define V4_E2E_H

#include <stddef.h>
#include <stdint.h>

/* E2E_P01CheckStatusType */
typedef enum {
    V4_P01_OK, V4_P01_NONEWDATA, V4_P01_WRONGCRC, V4_P01_SYNC, V4_P01_INITIAL, V4_P01_REPEATED,
    V4_P01_OKSOMELOST, V4_P01_WRONGSEQUENCE
} V4P01Status;

/* E2E_PCheckStatusType: what the state machine counts */
typedef enum { V4_P_OK, V4_P_REPEATED, V4_P_WRONGSEQUENCE, V4_P_ERROR, V4_P_NONEWDATA } V4CheckStatus;

typedef enum { V4_SM_NODATA, V4_SM_INIT, V4_SM_VALID, V4_SM_INVALID } V4SmState;

typedef struct {
    unsigned max_delta_counter_init;        /* E2E_P01ConfigType.MaxDeltaCounterInit */
    unsigned max_no_new_or_repeated_data;   /* .MaxNoNewOrRepeatedData */
    unsigned sync_counter_init;             /* .SyncCounterInit */
    unsigned window_size;                   /* E2E_SMConfigType */
    unsigned min_ok_init, max_error_init, min_ok_valid, max_error_valid, min_ok_invalid, max_error_invalid;
} V4E2EConfig;

#define V4_SM_MAX_WINDOW 32

typedef struct {
    /* E2E_P01CheckStateType */
    unsigned last_valid_counter, max_delta_counter, no_new_or_repeated_data_counter, sync_counter, lost_data;
    int wait_for_first_data;
    /* E2E_SMCheckStateType */
    uint8_t window[V4_SM_MAX_WINDOW];
    unsigned window_index, ok_count, error_count;
    V4SmState sm_state;
} V4E2EState;

const V4E2EConfig* v4_e2e_config(void);           /* the generated configuration */

void v4_e2e_init(V4E2EState* st);
size_t v4_e2e_state_size(void);                   /* for hosts that hold the state opaque (ctypes) */
V4SmState v4_e2e_sm_state(const V4E2EState* st);

/* E2E_P01Check of one reception: data[dlc] (NULL: no new data since the last call); the counter
 * is the low nibble of byte 1, the CRC byte 0 (v4_crc8_p01). */
V4P01Status v4_p01_check(const V4E2EConfig* cfg, V4E2EState* st, uint16_t data_id, const uint8_t* data, int dlc);

/* E2E_P01MapStatusToSM (AUTOSAR 4.2 behaviour: INITIAL counts as WRONGSEQUENCE) */
V4CheckStatus v4_p01_map(V4P01Status status);

/* E2E_SMCheck: the state after adding `status` to the window */
V4SmState v4_sm_check(const V4E2EConfig* cfg, V4E2EState* st, V4CheckStatus status);

const char* v4_p01_status_name(V4P01Status status);
const char* v4_check_status_name(V4CheckStatus status);
const char* v4_sm_state_name(V4SmState state);

#endif /* V4_E2E_H */
