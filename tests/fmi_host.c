/* fmi_host.c: a minimal FMI 2.0 co-simulation host of ours, in plain C99, for the platform tests.
 *
 * Compiled for each platform (linux64 natively, win64 with MinGW-w64 and run under wine, aarch64-linux
 * with the cross gcc and run under qemu-aarch64), it loads the FMU binaries of that platform and runs a
 * script read from stdin, one command a line (K: an instance slot 0..15; VR: a value reference;
 * X: a double as the 16 hex digits of its IEEE-754 bits, so that every number crosses exactly):
 *
 *   load K GUID NAME PATH     dlopen/LoadLibrary PATH (rest of the line), fmi2Instantiate (co-simulation)
 *   real K VR X               fmi2SetReal
 *   str K VR TEXT             fmi2SetString (TEXT: rest of the line)
 *   int K VR N                fmi2SetInteger (N: a decimal integer)
 *   bool K VR B               fmi2SetBoolean (B: 0 or 1)
 *   init K X                  fmi2SetupExperiment(start X), fmi2EnterInitializationMode, ...Exit...
 *   step K X H                fmi2DoStep(X, H, fmi2True)
 *   copy K VR K2 VR2          fmi2GetReal of K, fmi2SetReal of K2 (a connection)
 *   get K VR...               prints "= K X..." (fmi2GetReal)
 *   free K                    fmi2Terminate, fmi2FreeInstance
 *
 * Every fmi2 call that does not return fmi2OK prints "! <function> K <status>"; the FMU's log messages
 * go to stderr. Exit status: 0, or 2 for a malformed script or a library that does not load.
 */
#if defined(_WIN32)
#include <windows.h>
#else
#include <dlfcn.h>
#endif
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define SLOTS 16
#define LINE 4096

typedef struct {
    fmi2Component c;
    fmi2InstantiateTYPE *instantiate;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter;
    fmi2ExitInitializationModeTYPE *exit_init;
    fmi2SetRealTYPE *set_real;
    fmi2GetRealTYPE *get_real;
    fmi2SetStringTYPE *set_string;
    fmi2SetIntegerTYPE *set_integer;
    fmi2SetBooleanTYPE *set_boolean;
    fmi2DoStepTYPE *do_step;
    fmi2TerminateTYPE *terminate;
    fmi2FreeInstanceTYPE *free_instance;
} Slot;

static Slot slots[SLOTS];

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    va_list args;
    (void)env;
    fprintf(stderr, "[%s] %s (status %d): ", category ? category : "", name ? name : "", (int)status);
    va_start(args, message);
    vfprintf(stderr, message ? message : "", args);
    va_end(args);
    fputc('\n', stderr);
}

static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

static int fail(const char *what, const char *line) {
    fprintf(stderr, "fmi_host: %s: %s\n", what, line);
    return 2;
}

static int parse_double(const char *text, double *value) {
    unsigned long hi = 0, lo = 0;
    int i;
    unsigned char bits[8];
    for (i = 0; i < 16; i++) {
        char ch = text[i];
        int digit = ch >= '0' && ch <= '9' ? ch - '0' : ch >= 'a' && ch <= 'f' ? ch - 'a' + 10 : -1;
        if (digit < 0) return -1;
        if (i < 8) hi = hi * 16 + (unsigned long)digit; else lo = lo * 16 + (unsigned long)digit;
    }
    if (text[16] != '\0' && text[16] != ' ' && text[16] != '\n' && text[16] != '\r') return -1;
    for (i = 0; i < 4; i++) {  /* little-endian byte order of the double (every target here) */
        bits[i] = (unsigned char)(lo >> (8 * i));
        bits[4 + i] = (unsigned char)(hi >> (8 * i));
    }
    memcpy(value, bits, sizeof *value);
    return 0;
}

static void print_double(double value) {
    unsigned char bits[8];
    unsigned long hi = 0, lo = 0;
    int i;
    memcpy(bits, &value, sizeof bits);
    for (i = 3; i >= 0; i--) {
        lo = lo * 256 + bits[i];
        hi = hi * 256 + bits[4 + i];
    }
    printf(" %08lx%08lx", hi & 0xffffffffUL, lo & 0xffffffffUL);
}

static void *symbol(void *library, const char *name) {
#if defined(_WIN32)
    return (void *)GetProcAddress((HMODULE)library, name);
#else
    return dlsym(library, name);
#endif
}

static int load(int k, const char *guid, const char *name, const char *path) {
    Slot *s = &slots[k];
    void *library;
#if defined(_WIN32)
    library = (void *)LoadLibraryA(path);
    if (library == NULL) {
        fprintf(stderr, "fmi_host: LoadLibrary(%s) failed: error %lu\n", path, (unsigned long)GetLastError());
        return 2;
    }
#else
    library = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (library == NULL) {
        fprintf(stderr, "fmi_host: dlopen(%s) failed: %s\n", path, dlerror());
        return 2;
    }
#endif
#define RESOLVE(field, fname)                                                          \
    memcpy(&s->field, (void *[]){symbol(library, fname)}, sizeof s->field);            \
    if (s->field == NULL) { fprintf(stderr, "fmi_host: %s has no %s\n", path, fname); return 2; }
    RESOLVE(instantiate, "fmi2Instantiate")
    RESOLVE(setup, "fmi2SetupExperiment")
    RESOLVE(enter, "fmi2EnterInitializationMode")
    RESOLVE(exit_init, "fmi2ExitInitializationMode")
    RESOLVE(set_real, "fmi2SetReal")
    RESOLVE(get_real, "fmi2GetReal")
    RESOLVE(set_string, "fmi2SetString")
    RESOLVE(set_integer, "fmi2SetInteger")
    RESOLVE(set_boolean, "fmi2SetBoolean")
    RESOLVE(do_step, "fmi2DoStep")
    RESOLVE(terminate, "fmi2Terminate")
    RESOLVE(free_instance, "fmi2FreeInstance")
#undef RESOLVE
    s->c = s->instantiate(name, fmi2CoSimulation, guid, "file:///", &callbacks, fmi2False, fmi2False);
    if (s->c == NULL) printf("! fmi2Instantiate %d NULL\n", k);
    return 0;
}

static void report(const char *function, int k, fmi2Status status) {
    if (status != fmi2OK) printf("! %s %d %d\n", function, k, (int)status);
}

/* One command; returns 0, or 2 for a malformed line or a library that does not load. */
static int run(char *line) {
    char command[16], text[LINE];
    int k = -1, k2 = -1, used = 0;
    unsigned int vr, vr2;
    double x, h;
    fmi2Real value;
    line[strcspn(line, "\r\n")] = '\0';
    if (line[0] == '\0') return 0;
    if (sscanf(line, "%15s %d %n", command, &k, &used) < 2 || k < 0 || k >= SLOTS) return fail("bad line", line);
    if (strcmp(command, "load") == 0) {
        char guid[128], name[128];
        int more = 0;
        if (sscanf(line + used, "%127s %127s %n", guid, name, &more) < 2 || more == 0) return fail("bad load", line);
        return load(k, guid, name, line + used + more);
    }
    if (slots[k].c == NULL) return fail("no instance in that slot", line);
    if (strcmp(command, "real") == 0) {
        if (sscanf(line + used, "%u %16s", &vr, text) != 2 || parse_double(text, &x) != 0) return fail("bad real", line);
        report("fmi2SetReal", k, slots[k].set_real(slots[k].c, &vr, 1, &x));
    } else if (strcmp(command, "str") == 0) {
        int more = 0;
        fmi2String strings[1];
        if (sscanf(line + used, "%u %n", &vr, &more) != 1 || more == 0) return fail("bad str", line);
        strings[0] = line + used + more;
        report("fmi2SetString", k, slots[k].set_string(slots[k].c, &vr, 1, strings));
    } else if (strcmp(command, "int") == 0 || strcmp(command, "bool") == 0) {
        int number;
        if (sscanf(line + used, "%u %d", &vr, &number) != 2) return fail("bad int/bool", line);
        if (command[0] == 'i') {
            fmi2Integer values[1];
            values[0] = number;
            report("fmi2SetInteger", k, slots[k].set_integer(slots[k].c, &vr, 1, values));
        } else {
            fmi2Boolean values[1];
            if (number != 0 && number != 1) return fail("bad bool", line);
            values[0] = number ? fmi2True : fmi2False;
            report("fmi2SetBoolean", k, slots[k].set_boolean(slots[k].c, &vr, 1, values));
        }
    } else if (strcmp(command, "init") == 0) {
        if (sscanf(line + used, "%16s", text) != 1 || parse_double(text, &x) != 0) return fail("bad init", line);
        report("fmi2SetupExperiment", k, slots[k].setup(slots[k].c, fmi2False, 0.0, x, fmi2False, 0.0));
        report("fmi2EnterInitializationMode", k, slots[k].enter(slots[k].c));
        report("fmi2ExitInitializationMode", k, slots[k].exit_init(slots[k].c));
    } else if (strcmp(command, "step") == 0) {
        char text2[LINE];
        if (sscanf(line + used, "%16s %16s", text, text2) != 2 || parse_double(text, &x) != 0
            || parse_double(text2, &h) != 0) return fail("bad step", line);
        report("fmi2DoStep", k, slots[k].do_step(slots[k].c, x, h, fmi2True));
    } else if (strcmp(command, "copy") == 0) {
        if (sscanf(line + used, "%u %d %u", &vr, &k2, &vr2) != 3 || k2 < 0 || k2 >= SLOTS || slots[k2].c == NULL)
            return fail("bad copy", line);
        value = 0.0;
        report("fmi2GetReal", k, slots[k].get_real(slots[k].c, &vr, 1, &value));
        report("fmi2SetReal", k2, slots[k2].set_real(slots[k2].c, &vr2, 1, &value));
    } else if (strcmp(command, "get") == 0) {
        const char *rest = line + used;
        int n = 0;
        printf("= %d", k);
        while (sscanf(rest, "%u%n", &vr, &n) == 1) {
            value = 0.0;
            rest += n;
            if (slots[k].get_real(slots[k].c, &vr, 1, &value) != fmi2OK) printf(" !");
            else print_double(value);
        }
        printf("\n");
    } else if (strcmp(command, "free") == 0) {
        report("fmi2Terminate", k, slots[k].terminate(slots[k].c));
        slots[k].free_instance(slots[k].c);
        slots[k].c = NULL;
    } else {
        return fail("unknown command", line);
    }
    return 0;
}

int main(void) {
    static char line[LINE];
    int status = 0;
    while (status == 0 && fgets(line, sizeof line, stdin) != NULL) status = run(line);
    fflush(stdout);
    return status;
}
