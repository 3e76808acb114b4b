/* AUTOSAR E2E profile 1 check and the E2E state machine (v4_e2e.h). */
#include <stddef.h>
#include <string.h>

#include "v4_can.h"
#include "v4_e2e.h"

#define COUNTER_MAX 14u          /* profile 1: counter 0..14 (15 is not a counter) */

size_t v4_e2e_state_size(void) { return sizeof(V4E2EState); }
V4SmState v4_e2e_sm_state(const V4E2EState* st) { return st->sm_state; }

void v4_e2e_init(V4E2EState* st)
{
    memset(st, 0, sizeof *st);
    st->wait_for_first_data = 1;
    st->sm_state = V4_SM_NODATA;
}

/* the common tail of the OK and OK-some-lost branches: SYNC while resynchronising */
static V4P01Status ok_or_sync(const V4E2EConfig* cfg, V4E2EState* st, V4P01Status ok)
{
    if (st->no_new_or_repeated_data_counter <= cfg->max_no_new_or_repeated_data) {
        st->no_new_or_repeated_data_counter = 0;
    } else {
        st->no_new_or_repeated_data_counter = 0;
        st->sync_counter = cfg->sync_counter_init;
    }
    if (st->sync_counter > 0) {
        st->sync_counter--;
        return V4_P01_SYNC;
    }
    return ok;
}

V4P01Status v4_p01_check(const V4E2EConfig* cfg, V4E2EState* st, uint16_t data_id, const uint8_t* data, int dlc)
{
    unsigned received, delta;
    if (st->max_delta_counter < COUNTER_MAX) st->max_delta_counter++;
    if (data == NULL) {
        if (st->no_new_or_repeated_data_counter < COUNTER_MAX) st->no_new_or_repeated_data_counter++;
        return V4_P01_NONEWDATA;
    }
    received = data[1] & 0x0Fu;
    if (dlc < 2 || received > COUNTER_MAX || data[0] != v4_crc8_p01(data_id, data, dlc)) return V4_P01_WRONGCRC;
    if (st->wait_for_first_data) {
        st->wait_for_first_data = 0;
        st->max_delta_counter = cfg->max_delta_counter_init;
        st->last_valid_counter = received;
        return V4_P01_INITIAL;
    }
    delta = (received + COUNTER_MAX + 1u - st->last_valid_counter) % (COUNTER_MAX + 1u);
    if (delta == 0) {
        if (st->no_new_or_repeated_data_counter < COUNTER_MAX) st->no_new_or_repeated_data_counter++;
        return V4_P01_REPEATED;
    }
    if (delta <= st->max_delta_counter) {
        st->max_delta_counter = cfg->max_delta_counter_init;
        st->last_valid_counter = received;
        st->lost_data = delta - 1u;
        return ok_or_sync(cfg, st, delta == 1 ? V4_P01_OK : V4_P01_OKSOMELOST);
    }
    st->no_new_or_repeated_data_counter = 0;
    st->sync_counter = cfg->sync_counter_init;
    if (st->sync_counter > 0) {
        st->max_delta_counter = cfg->max_delta_counter_init;
        st->last_valid_counter = received;
    }
    return V4_P01_WRONGSEQUENCE;
}

V4CheckStatus v4_p01_map(V4P01Status status)
{
    switch (status) {
    case V4_P01_OK: case V4_P01_OKSOMELOST: case V4_P01_SYNC: return V4_P_OK;
    case V4_P01_REPEATED: return V4_P_REPEATED;
    case V4_P01_NONEWDATA: return V4_P_NONEWDATA;
    case V4_P01_WRONGSEQUENCE: case V4_P01_INITIAL: return V4_P_WRONGSEQUENCE;
    default: return V4_P_ERROR;
    }
}

/* E2E_SMAddStatus: the newest status into the window, the counts over it */
static void add_status(const V4E2EConfig* cfg, V4E2EState* st, V4CheckStatus status)
{
    unsigned i, n = cfg->window_size < V4_SM_MAX_WINDOW ? cfg->window_size : V4_SM_MAX_WINDOW;
    st->window[st->window_index] = (uint8_t)(status + 1);     /* 0: empty slot */
    st->window_index = (st->window_index + 1u) % n;
    st->ok_count = st->error_count = 0;
    for (i = 0; i < n; i++) {
        st->ok_count += st->window[i] == V4_P_OK + 1;
        st->error_count += st->window[i] == V4_P_ERROR + 1;
    }
}

V4SmState v4_sm_check(const V4E2EConfig* cfg, V4E2EState* st, V4CheckStatus status)
{
    switch (st->sm_state) {
    case V4_SM_NODATA:
        if (status != V4_P_ERROR && status != V4_P_NONEWDATA) {
            add_status(cfg, st, status);
            st->sm_state = V4_SM_INIT;
        }
        break;
    case V4_SM_INIT:
        add_status(cfg, st, status);
        if (st->error_count <= cfg->max_error_init && st->ok_count >= cfg->min_ok_init) st->sm_state = V4_SM_VALID;
        else if (st->error_count > cfg->max_error_init) st->sm_state = V4_SM_INVALID;
        break;
    case V4_SM_VALID:
        add_status(cfg, st, status);
        if (!(st->error_count <= cfg->max_error_valid && st->ok_count >= cfg->min_ok_valid))
            st->sm_state = V4_SM_INVALID;
        break;
    case V4_SM_INVALID:
        add_status(cfg, st, status);
        if (st->error_count <= cfg->max_error_invalid && st->ok_count >= cfg->min_ok_invalid)
            st->sm_state = V4_SM_VALID;
        break;
    }
    return st->sm_state;
}

const char* v4_p01_status_name(V4P01Status status)
{
    static const char* const names[] = {"OK", "NONEWDATA", "WRONGCRC", "SYNC", "INITIAL", "REPEATED", "OKSOMELOST",
                                        "WRONGSEQUENCE"};
    return (unsigned)status < sizeof names / sizeof names[0] ? names[status] : "?";
}

const char* v4_check_status_name(V4CheckStatus status)
{
    static const char* const names[] = {"OK", "REPEATED", "WRONGSEQUENCE", "ERROR", "NONEWDATA"};
    return (unsigned)status < sizeof names / sizeof names[0] ? names[status] : "?";
}

const char* v4_sm_state_name(V4SmState state)
{
    static const char* const names[] = {"NODATA", "INIT", "VALID", "INVALID"};
    return (unsigned)state < sizeof names / sizeof names[0] ? names[state] : "?";
}
