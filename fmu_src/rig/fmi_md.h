/* Just enough of modelDescription.xml for a C host: the file's text, and the value of an
 * attribute in a tag, a variable's value reference and type. Shared by the rig runner (rt_fmu.c)
 * and the test hosts of tests/c_master/.
 * C99, the C library only (static functions: include it in one translation unit). */
#ifndef FMI_MD_H
#define FMI_MD_H

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* the whole file as a NUL-terminated string (malloc'ed), NULL if it cannot be read */
static char* fmi_md_read(const char* path)
{
    FILE* f = fopen(path, "rb");
    long n;
    char* text;
    if (!f) return NULL;
    fseek(f, 0, SEEK_END);
    n = ftell(f);
    fseek(f, 0, SEEK_SET);
    text = n >= 0 ? malloc((size_t)n + 1) : NULL;
    if (text && fread(text, 1, (size_t)n, f) != (size_t)n) { free(text); text = NULL; }
    if (text) text[n] = '\0';
    fclose(f);
    return text;
}

/* value of attribute `name` in the tag that starts at `tag` (up to its '>'), copied into out;
 * 1 found, 0 not (or longer than size - 1) */
static int fmi_md_attribute(const char* tag, const char* name, char* out, size_t size)
{
    const char* end = tag ? strchr(tag, '>') : NULL;
    size_t len = strlen(name);
    const char* p;
    if (!end) return 0;
    for (p = strstr(tag, name); p && p < end; p = strstr(p + 1, name)) {
        if ((p[-1] == ' ' || p[-1] == '\n' || p[-1] == '\t' || p[-1] == '\r') && p[len] == '=' && p[len + 1] == '"') {
            const char* v = p + len + 2;
            const char* q = strchr(v, '"');
            if (!q || (size_t)(q - v) >= size) return 0;
            memcpy(out, v, (size_t)(q - v));
            out[q - v] = '\0';
            return 1;
        }
    }
    return 0;
}

/* The variable called `name` of an FMI `version` (2 or 3) modelDescription: its value reference,
 * its type ('R' Real/Float64, 'I' Integer/Enumeration/Int32, 'B' Boolean) and its tag (for more
 * attributes, e.g. causality); NULL when there is none of those types by that name. */
static const char* fmi_md_variable(const char* xml, int version, const char* name, unsigned* vr, char* type)
{
    static const char* const fmi3_tags[3] = {"<Float64", "<Int32", "<Boolean"};
    char value[512];
    const char* p;
    int t;
    if (version == 3) {
        for (t = 0; t < 3; t++) {
            size_t len = strlen(fmi3_tags[t]);
            for (p = strstr(xml, fmi3_tags[t]); p; p = strstr(p + 1, fmi3_tags[t])) {
                if ((p[len] != ' ' && p[len] != '\n') || !fmi_md_attribute(p, "name", value, sizeof value)
                    || strcmp(value, name) != 0)
                    continue;
                if (!fmi_md_attribute(p, "valueReference", value, sizeof value)) return NULL;
                *vr = (unsigned)strtoul(value, NULL, 10);
                *type = "RIB"[t];
                return p;
            }
        }
        return NULL;
    }
    for (p = strstr(xml, "<ScalarVariable"); p; p = strstr(p + 1, "<ScalarVariable")) {
        const char *close, *child;
        if (!fmi_md_attribute(p, "name", value, sizeof value) || strcmp(value, name) != 0) continue;
        if (!fmi_md_attribute(p, "valueReference", value, sizeof value)) return NULL;
        *vr = (unsigned)strtoul(value, NULL, 10);
        close = strchr(p, '>');
        child = close ? strchr(close, '<') : NULL;
        if (!child) return NULL;
        if (strncmp(child, "<Real", 5) == 0) *type = 'R';
        else if (strncmp(child, "<Integer", 8) == 0 || strncmp(child, "<Enumeration", 12) == 0) *type = 'I';
        else if (strncmp(child, "<Boolean", 8) == 0) *type = 'B';
        else return NULL;
        return p;
    }
    return NULL;
}

#endif /* FMI_MD_H */
