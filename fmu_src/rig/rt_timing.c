/* Ring buffer and timing report of the rig runner (rt_timing.h). */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "rt_timing.h"

int rt_ring_init(RtRing* r, size_t capacity)
{
    r->capacity = capacity ? capacity : 1;
    r->head = 0;
    r->slots = malloc(r->capacity * sizeof *r->slots);
    if (!r->slots) return -1;
    memset(r->slots, 0, r->capacity * sizeof *r->slots);      /* touched now: no page fault in the loop */
    return 0;
}

void rt_ring_free(RtRing* r)
{
    free(r->slots);
    r->slots = NULL;
}

size_t rt_ring_count(const RtRing* r)
{
    return r->head < r->capacity ? r->head : r->capacity;
}

const RtCycle* rt_ring_at(const RtRing* r, size_t i)
{
    size_t first = r->head < r->capacity ? 0 : r->head - r->capacity;
    return &r->slots[(first + i) % r->capacity];
}

static int by_value(const void* a, const void* b)
{
    double x = *(const double*)a, y = *(const double*)b;
    return x < y ? -1 : x > y;
}

/* median, 99th percentile (linear interpolation, as numpy's default) and maximum; sorts v */
static RtStats stats(double* v, size_t n)
{
    RtStats s = {NAN, NAN, NAN, 0};
    double pos;
    size_t i;
    s.n = n;
    if (n == 0) return s;
    qsort(v, n, sizeof *v, by_value);
    s.median = n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
    pos = 0.99 * (double)(n - 1);
    i = (size_t)pos;
    s.p99 = i + 1 < n ? v[i] + (pos - (double)i) * (v[i + 1] - v[i]) : v[i];
    s.max = v[n - 1];
    return s;
}

int rt_timing_report(const RtRing* r, int64_t period_ns, RtTimingReport* out)
{
    size_t n = rt_ring_count(r), k;
    double *wake, *step, *compute, sum = 0.0, sum2 = 0.0, median_compute;
    memset(out, 0, sizeof *out);
    out->cycles = n;
    out->period_us = (double)period_ns / 1e3;
    out->period_min_us = out->period_max_us = out->period_mean_us = out->period_std_us = NAN;
    wake = malloc((n + 1) * sizeof *wake);
    step = malloc((n + 1) * sizeof *step);
    compute = malloc((n + 1) * sizeof *compute);
    if (!wake || !step || !compute) { free(wake); free(step); free(compute); return -1; }
    for (k = 0; k < n; k++) {
        const RtCycle* c = rt_ring_at(r, k);
        wake[k] = (double)(c->wake - c->deadline) / 1e3;
        step[k] = (double)(c->step_end - c->step_begin) / 1e3;
        compute[k] = (double)(c->end - c->wake) / 1e3;
        if (k > 0) {
            double p = (double)(c->wake - rt_ring_at(r, k - 1)->wake) / 1e3;
            int bin = p < 0 ? 0 : (int)(p / RT_HIST_BIN_US);
            out->histogram[bin < RT_HIST_BINS ? bin : RT_HIST_BINS - 1]++;
            sum += p;
            sum2 += p * p;
            if (k == 1 || p < out->period_min_us) out->period_min_us = p;
            if (k == 1 || p > out->period_max_us) out->period_max_us = p;
        }
    }
    if (n > 1) {
        out->period_mean_us = sum / (double)(n - 1);
        out->period_std_us = sqrt(fmax(0.0, sum2 / (double)(n - 1) - out->period_mean_us * out->period_mean_us));
    }
    out->compute_us = stats(compute, n);
    median_compute = n ? out->compute_us.median : 0.0;
    for (k = 0; k < n; k++) {
        const RtCycle* c = rt_ring_at(r, k);
        if (c->end > c->deadline + period_ns) {
            out->deadline_misses++;
            if ((double)(c->wake - c->deadline) / 1e3 > out->period_us - median_compute) out->misses_late_wake++;
            else out->misses_long_compute++;
        }
    }
    out->wake_latency_us = stats(wake, n);
    out->step_us = stats(step, n);
    free(wake);
    free(step);
    free(compute);
    return 0;
}

static void json_stats(FILE* f, const char* name, RtStats s)
{
    if (s.n == 0) fprintf(f, "\"%s\": {\"median\": null, \"p99\": null, \"max\": null, \"n\": 0}", name);
    else fprintf(f, "\"%s\": {\"median\": %.3f, \"p99\": %.3f, \"max\": %.3f, \"n\": %lu}", name, s.median, s.p99,
                 s.max, (unsigned long)s.n);
}

static double finite_or_zero(double x) { return isfinite(x) ? x : 0.0; }

void rt_timing_json(FILE* f, const RtTimingReport* t)
{
    int b;
    fprintf(f, "\"cycles\": %lu, \"period_us\": %.3f, ", (unsigned long)t->cycles, t->period_us);
    json_stats(f, "wake_latency_us", t->wake_latency_us);
    fputs(", ", f);
    json_stats(f, "step_us", t->step_us);
    fputs(", ", f);
    json_stats(f, "compute_us", t->compute_us);
    fprintf(f, ", \"period_stats_us\": {\"mean\": %.4f, \"std\": %.4f, \"min\": %.3f, \"max\": %.3f}",
            finite_or_zero(t->period_mean_us), finite_or_zero(t->period_std_us), finite_or_zero(t->period_min_us),
            finite_or_zero(t->period_max_us));
    fprintf(f, ", \"period_histogram\": {\"bin_us\": %d, \"counts\": [", RT_HIST_BIN_US);
    for (b = 0; b < RT_HIST_BINS; b++) fprintf(f, "%s%lu", b ? ", " : "", (unsigned long)t->histogram[b]);
    fprintf(f, "]}, \"deadline_misses\": %lu, \"misses_late_wake\": %lu, \"misses_long_compute\": %lu",
            (unsigned long)t->deadline_misses, (unsigned long)t->misses_late_wake,
            (unsigned long)t->misses_long_compute);
}

void rt_timing_text(FILE* f, const RtTimingReport* t)
{
    int b;
    fprintf(f, "cycles run                 %lu of %.0f us\n", (unsigned long)t->cycles, t->period_us);
    fprintf(f, "wake-up latency [us]       median %.1f  p99 %.1f  max %.1f\n", t->wake_latency_us.median,
            t->wake_latency_us.p99, t->wake_latency_us.max);
    fprintf(f, "period [us]                mean %.3f  std %.1f  min %.1f  max %.1f\n", t->period_mean_us,
            t->period_std_us, t->period_min_us, t->period_max_us);
    fprintf(f, "FMU step [us]              median %.1f  p99 %.1f  max %.1f\n", t->step_us.median, t->step_us.p99,
            t->step_us.max);
    fprintf(f, "cycle work [us]            median %.1f  p99 %.1f  max %.1f\n", t->compute_us.median,
            t->compute_us.p99, t->compute_us.max);
    fprintf(f, "deadline misses            %lu (late wake-up %lu, long cycle work %lu)\n",
            (unsigned long)t->deadline_misses, (unsigned long)t->misses_late_wake,
            (unsigned long)t->misses_long_compute);
    fputs("period histogram [us]     ", f);
    for (b = 0; b < RT_HIST_BINS; b++)
        if (t->histogram[b])
            fprintf(f, " [%d%s]:%lu", b * RT_HIST_BIN_US, b == RT_HIST_BINS - 1 ? "+" : "",
                    (unsigned long)t->histogram[b]);
    fputc('\n', f);
}

int rt_timing_csv(const RtRing* r, const char* path)
{
    FILE* f = fopen(path, "w");
    size_t k, n = rt_ring_count(r);
    int64_t t0;
    if (!f) return -1;
    t0 = n ? rt_ring_at(r, 0)->deadline : 0;
    fputs("deadline_ns,wake_ns,step_begin_ns,step_end_ns,end_ns\n", f);
    for (k = 0; k < n; k++) {
        const RtCycle* c = rt_ring_at(r, k);
        fprintf(f, "%lld,%lld,%lld,%lld,%lld\n", (long long)(c->deadline - t0), (long long)(c->wake - t0),
                (long long)(c->step_begin - t0), (long long)(c->step_end - t0), (long long)(c->end - t0));
    }
    return fclose(f);
}
