/* A second C host, of another kind: OSP libcosim (C++, FMI Library) through its C API libcosimc,
 * in a process without Python. libcosim unpacks the FMU itself, loads its binary through FMI
 * Library and calls it from its own worker threads.
 *
 *   cosim_host FMU STEP STOP OUT.csv VR[,VR...]
 *
 * Steps a one-slave execution from 0 to STOP (step STEP) and writes time and the listed Real value
 * references (the test takes them from modelDescription.xml) after every step to OUT.csv. Exits 3
 * with libcosim's last error message on any failure.
 * libcosimc ships no header in the libcosimpy wheel: the few functions used are declared here as
 * libcosimpy's ctypes bindings declare them.
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef struct cosim_execution_s cosim_execution;
typedef struct cosim_slave_s cosim_slave;
typedef struct cosim_observer_s cosim_observer;

cosim_execution* cosim_execution_create(int64_t start_time, int64_t step_size);
cosim_slave* cosim_local_slave_create(const char* fmu_path, const char* instance_name);
int cosim_execution_add_slave(cosim_execution* execution, cosim_slave* slave);
cosim_observer* cosim_last_value_observer_create(void);
int cosim_execution_add_observer(cosim_execution* execution, cosim_observer* observer);
int cosim_execution_step(cosim_execution* execution, int64_t num_steps);
int cosim_observer_slave_get_real(cosim_observer* observer, int slave, const uint32_t vr[], size_t nv,
                                  double values[]);
int cosim_execution_destroy(cosim_execution* execution);
int cosim_observer_destroy(cosim_observer* observer);
int cosim_local_slave_destroy(cosim_slave* slave);
const char* cosim_last_error_message(void);
void cosim_log_set_output_level(int level);

#define COSIM_LOG_WARNING 3
#define MAX_VARS 256

static int fail(const char* what)
{
    fprintf(stderr, "%s failed: %s\n", what, cosim_last_error_message());
    return 3;
}

int main(int argc, char** argv)
{
    if (argc != 6) {
        fprintf(stderr, "usage: %s FMU STEP STOP OUT.csv VR[,VR...]\n", argv[0]);
        return 1;
    }
    const double step = atof(argv[2]), stop = atof(argv[3]);
    uint32_t vrs[MAX_VARS];
    size_t n = 0;
    for (char* tok = strtok(argv[5], ","); tok && n < MAX_VARS; tok = strtok(NULL, ","))
        vrs[n++] = (uint32_t)strtoul(tok, NULL, 10);

    cosim_log_set_output_level(COSIM_LOG_WARNING);
    const int64_t step_ns = (int64_t)(step * 1e9 + 0.5);
    cosim_execution* execution = cosim_execution_create(0, step_ns);
    if (!execution) return fail("cosim_execution_create");
    cosim_slave* slave = cosim_local_slave_create(argv[1], "car");
    if (!slave) return fail("cosim_local_slave_create");
    int index = cosim_execution_add_slave(execution, slave);
    if (index < 0) return fail("cosim_execution_add_slave");
    cosim_observer* observer = cosim_last_value_observer_create();
    if (!observer || cosim_execution_add_observer(execution, observer) != 0)
        return fail("cosim_execution_add_observer");

    FILE* out = fopen(argv[4], "w");
    if (!out) { perror("fopen"); return 4; }
    const long n_steps = (long)(stop / step + 0.5);
    double values[MAX_VARS];
    for (long k = 1; k <= n_steps; k++) {
        if (cosim_execution_step(execution, 1) != 0) return fail("cosim_execution_step");
        if (cosim_observer_slave_get_real(observer, index, vrs, n, values) != 0)
            return fail("cosim_observer_slave_get_real");
        fprintf(out, "%.17g", k * step);
        for (size_t i = 0; i < n; i++) fprintf(out, ",%.17g", values[i]);
        fputc('\n', out);
    }
    fclose(out);
    cosim_execution_destroy(execution);
    cosim_observer_destroy(observer);
    cosim_local_slave_destroy(slave);
    return 0;
}
