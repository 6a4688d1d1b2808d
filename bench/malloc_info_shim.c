/* Per-arena heap of a running process, from inside it: an LD_PRELOAD library that starts one
 * thread which appends glibc's malloc_info(3) XML (one <malloc> element per arena, "heap nr=0"
 * being the main, brk arena) to $MALLOC_INFO_DIR/<program>-<pid>.xml every
 * $MALLOC_INFO_EVERY seconds (default 60), each sample preceded by "<sample t_ms=...>" with
 * the CLOCK_MONOTONIC time. Only programs named in $MALLOC_INFO_PROGS (comma-separated,
 * e.g. "farc_controller,plant_sim") are sampled; everything else it is preloaded into is left
 * alone. gdb cannot call malloc_info in a live process on this VM (the inferior call aborts
 * it), hence this. Build and use (bench/malloc_arenas.py reads the files):
 *   gcc -O2 -shared -fPIC -o /tmp/malloc_info_shim.so bench/malloc_info_shim.c -lpthread
 *   LD_PRELOAD=/tmp/malloc_info_shim.so MALLOC_INFO_DIR=/tmp/mi MALLOC_INFO_PROGS=plant_sim,farc_controller ...
 * The sampling thread gets a malloc arena of its own (fopen allocates), so it does not show
 * in the main arena's figures.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <malloc.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

static char path[4096];
static unsigned every_s = 60;

static long long now_ms(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (long long)ts.tv_sec * 1000 + ts.tv_nsec / 1000000;
}

static void *sampler(void *arg) {
    (void)arg;
    for (;;) {
        FILE *f = fopen(path, "a");
        if (f) {
            fprintf(f, "<sample t_ms=\"%lld\">\n", now_ms());
            malloc_info(0, f);
            fprintf(f, "</sample>\n");
            fclose(f);
        }
        sleep(every_s);
    }
    return NULL;
}

static int wanted(const char *progs, const char *name) {
    size_t n = strlen(name);
    const char *p = progs;
    while (p && *p) {
        const char *end = strchr(p, ',');
        size_t len = end ? (size_t)(end - p) : strlen(p);
        if (len == n && strncmp(p, name, n) == 0) return 1;
        p = end ? end + 1 : NULL;
    }
    return 0;
}

__attribute__((constructor)) static void start(void) {
    const char *dir = getenv("MALLOC_INFO_DIR");
    const char *progs = getenv("MALLOC_INFO_PROGS");
    if (!dir || !progs || !wanted(progs, program_invocation_short_name)) return;
    const char *e = getenv("MALLOC_INFO_EVERY");
    if (e && atoi(e) > 0) every_s = (unsigned)atoi(e);
    snprintf(path, sizeof path, "%s/%s-%d.xml", dir, program_invocation_short_name, (int)getpid());
    pthread_t t;
    pthread_attr_t a;
    pthread_attr_init(&a);
    pthread_attr_setdetachstate(&a, PTHREAD_CREATE_DETACHED);
    pthread_create(&t, &a, sampler, NULL);
    pthread_attr_destroy(&a);
}
