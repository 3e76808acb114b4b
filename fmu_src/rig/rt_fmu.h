/* The plant FMU as the rig runner sees it: an FMI 2.0 or FMI 3.0 co-simulation FMU, unzipped,
 * its binary loaded with dlopen the way any FMI importer loads it; variables by name, values as
 * doubles (Real/Float64, Integer/Int32, Boolean). C99 and POSIX. */
#ifndef RT_FMU_H
#define RT_FMU_H

#include <stddef.h>

typedef struct {
    unsigned vr;
    char type;          /* 'R', 'I', 'B' */
    char causality;     /* 'p' parameter, 'i' input, 'o' output, 'l' local, '?' */
} RtVar;

typedef struct RtFmu RtFmu;

/* Load UNZIPDIR's modelDescription.xml and binary; NULL with a message in err on failure. */
RtFmu* rt_fmu_open(const char* unzipdir, char* err, size_t n);
int rt_fmu_version(const RtFmu* f);                       /* 2 or 3 */
const char* rt_fmu_identifier(const RtFmu* f);
int rt_fmu_lookup(const RtFmu* f, const char* name, RtVar* var);     /* 1 found, 0 not */

/* Each returns 0 on OK, else the FMI status (the FMU's last message in rt_fmu_message). */
int rt_fmu_instantiate(RtFmu* f, const char* instance);
int rt_fmu_enter_initialization(RtFmu* f);               /* start time 0 */
int rt_fmu_exit_initialization(RtFmu* f);
int rt_fmu_set(RtFmu* f, const RtVar* var, double value);
int rt_fmu_get(RtFmu* f, const RtVar* var, double* value);
int rt_fmu_do_step(RtFmu* f, double t, double h);
void rt_fmu_close(RtFmu* f);                              /* terminate, free, dlclose */
const char* rt_fmu_message(const RtFmu* f);               /* "" when none */

#endif /* RT_FMU_H */
