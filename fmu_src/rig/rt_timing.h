/* Per-cycle timestamps of the rig runner: a single-producer ring buffer the loop writes without
 * a lock, a system call or an allocation (its memory allocated and touched before the run), read
 * after the run into the timing report (period histogram, deadline misses, wake-up latency, FMU
 * step cost). All times are CLOCK_MONOTONIC nanoseconds. */
#ifndef RT_TIMING_H
#define RT_TIMING_H

#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

typedef struct {
    int64_t deadline;      /* the cycle's absolute start: t0 + k * period */
    int64_t wake;          /* clock_nanosleep returned */
    int64_t step_begin, step_end;   /* the FMU's doStep */
    int64_t end;           /* the cycle's work done (frames sent) */
} RtCycle;

typedef struct {
    RtCycle* slots;
    size_t capacity;
    size_t head;           /* cycles written (the writer's index; published with release order) */
} RtRing;

int rt_ring_init(RtRing* r, size_t capacity);    /* 0, or -1 out of memory */
void rt_ring_free(RtRing* r);

static inline void rt_ring_push(RtRing* r, const RtCycle* c)
{
    size_t h = r->head;
    r->slots[h % r->capacity] = *c;
#if defined(__GNUC__)
    __atomic_store_n(&r->head, h + 1, __ATOMIC_RELEASE);
#else
    r->head = h + 1;
#endif
}

/* the cycles in the ring, oldest first (at most capacity: older ones were overwritten) */
size_t rt_ring_count(const RtRing* r);
const RtCycle* rt_ring_at(const RtRing* r, size_t i);

typedef struct { double median, p99, max; size_t n; } RtStats;

#define RT_HIST_BIN_US 50
#define RT_HIST_BINS 60    /* 0 .. 3 ms in 50 us bins, the last one all above */

typedef struct {
    size_t cycles;
    double period_us;
    RtStats wake_latency_us, step_us, compute_us;
    double period_mean_us, period_std_us, period_min_us, period_max_us;
    size_t histogram[RT_HIST_BINS];
    size_t deadline_misses;          /* work ended after the next cycle's deadline */
    size_t misses_late_wake;         /* of which the wake-up alone was later than the period less the median compute */
    size_t misses_long_compute;      /* the others: the cycle's own work too long */
} RtTimingReport;

/* the report of the ring's cycles (allocates scratch memory: call after the run) */
int rt_timing_report(const RtRing* r, int64_t period_ns, RtTimingReport* out);
void rt_timing_json(FILE* f, const RtTimingReport* t);     /* the "timing" object's members */
void rt_timing_text(FILE* f, const RtTimingReport* t);
int rt_timing_csv(const RtRing* r, const char* path);      /* one row per cycle, ns relative to t0 */

#endif /* RT_TIMING_H */
