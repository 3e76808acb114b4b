/* Pack/unpack of the plant's CAN frames and their E2E profile 1 CRC (v4_can.h). The layout
 * constants come from the generated table. */
#include <math.h>
#include <stddef.h>

#include "v4_can.h"
#include "v4_can_table.h"

#if V4_CAN_CRC_BYTE != 0
#error "v4_crc8_p01 covers bytes 1..n-1: the CRC is byte 0"
#endif

/* the generated table, included once (here) */
int v4_can_nframes(void) { return V4_CAN_NFRAMES; }
const V4CanFrame* v4_can_frame_at(int i) { return i >= 0 && i < V4_CAN_NFRAMES ? &V4_CAN_FRAMES[i] : NULL; }
const V4CanSignal* v4_can_signals(void) { return V4_CAN_SIGNALS; }
const V4E2EConfig* v4_e2e_config(void) { return &V4_E2E_CONFIG; }
const char* v4_e2e_profile(void) { return V4_E2E_PROFILE; }
int v4_can_dlc(void) { return V4_CAN_DLC; }
unsigned v4_can_counter_modulo(void) { return V4_CAN_COUNTER_MODULO; }

const V4CanFrame* v4_can_frame(uint32_t id)
{
    int i;
    for (i = 0; i < V4_CAN_NFRAMES; i++)
        if (V4_CAN_FRAMES[i].id == id) return &V4_CAN_FRAMES[i];
    return NULL;
}

uint8_t v4_crc8_p01(uint16_t data_id, const uint8_t* data, int n)
{
    uint8_t head[2];
    uint8_t crc = 0x00;
    int i, k;
    head[0] = (uint8_t)(data_id & 0xFFu);
    head[1] = (uint8_t)(data_id >> 8);
    for (i = 0; i < 2 + n - 1; i++) {
        crc ^= i < 2 ? head[i] : data[i - 2 + 1];
        for (k = 0; k < 8; k++) crc = (uint8_t)((crc & 0x80u) ? ((unsigned)crc << 1) ^ 0x1Du : (unsigned)crc << 1);
    }
    return crc;
}

double v4_can_limit(const V4CanSignal* s, double value)
{
    if (s->type == 'B') return value != 0.0 ? 1.0 : 0.0;
    if (value != value) return s->minimum;      /* NaN: the lower end, as the range check would refuse it */
    return value < s->minimum ? s->minimum : value > s->maximum ? s->maximum : value;
}

/* raw value of a physical one, or 0 with *ok = 0 when the signal cannot carry it */
static int64_t to_raw(const V4CanSignal* s, double value, int* ok)
{
    double raw;
    *ok = 1;
    if (s->type == 'B') {
        if (value != 0.0 && value != 1.0) *ok = 0;
        return value == 1.0;
    }
    if (!(value - value == 0.0)) { *ok = 0; return 0; }          /* NaN or infinite */
    if (s->type == 'I' && value != floor(value)) { *ok = 0; return 0; }
    raw = nearbyint(value / s->factor);                            /* ties to even, as Python's round() */
    if (raw < (double)s->raw_min || raw > (double)s->raw_max) { *ok = 0; return 0; }
    return (int64_t)raw;
}

static void put_word(uint64_t word, uint8_t* data)
{
    int i;
    for (i = 0; i < V4_CAN_DLC; i++) data[i] = (uint8_t)(word >> (8 * i));
}

static uint64_t get_word(const uint8_t* data)
{
    uint64_t word = 0;
    int i;
    for (i = 0; i < V4_CAN_DLC; i++) word |= (uint64_t)data[i] << (8 * i);
    return word;
}

static uint64_t mask(int length)
{
    return length >= 64 ? ~(uint64_t)0 : (((uint64_t)1 << length) - 1u);
}

int v4_can_pack(const V4CanFrame* f, const V4CanSignal* signals, const double* values, unsigned counter,
                uint8_t* data)
{
    uint64_t word;
    int j, ok;
    if (counter >= V4_CAN_COUNTER_MODULO) return -2;
    word = (uint64_t)counter << V4_CAN_COUNTER_START_BIT;
    for (j = 0; j < f->nsignals; j++) {
        const V4CanSignal* s = &signals[f->first_signal + j];
        int64_t raw = to_raw(s, values[j], &ok);
        if (!ok) return j;
        word |= ((uint64_t)raw & mask(s->length)) << s->start;
    }
    put_word(word, data);
    data[V4_CAN_CRC_BYTE] = v4_crc8_p01((uint16_t)f->id, data, V4_CAN_DLC);
    return -1;
}

int v4_can_unpack(const V4CanFrame* f, const V4CanSignal* signals, const uint8_t* data, double* values,
                  unsigned* counter)
{
    uint64_t word = get_word(data);
    int j, problem = -1;
    *counter = (unsigned)((word >> V4_CAN_COUNTER_START_BIT) & mask(V4_CAN_COUNTER_BITS));
    for (j = 0; j < f->nsignals; j++) {
        const V4CanSignal* s = &signals[f->first_signal + j];
        uint64_t bits = (word >> s->start) & mask(s->length);
        int64_t raw = (int64_t)bits;
        if (s->is_signed && (bits >> (s->length - 1)) & 1u) raw = (int64_t)(bits | ~mask(s->length));
        if (problem == -1 && (raw < s->raw_min || raw > s->raw_max)) problem = j;
        values[j] = s->type == 'R' ? (double)raw * s->factor : (double)raw;
    }
    if (problem == -1 && *counter >= V4_CAN_COUNTER_MODULO) problem = -2;
    return problem;
}
