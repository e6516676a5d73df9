/* Event -> ranking -> coverage round trips of a C host, in spin mode (the C half of
 * capi/examples/latency_c_vs_rust.rs, which runs the same loop through the Rust client in the
 * same run and prints both side by side).
 *
 *   covrank_latency_c PREFIX ITERATIONS WARMUP
 * against `covrank serve --mode spin`: schedules and unschedules the requested observations of
 * the first full ranking in turn; per round trip sends the event, waits for its answer and
 * ranking, and waits until E and P have caught up. Prints every sample (ns) on stdout, one a
 * line, and p50 / p90 / p99 on stderr. Pins itself to CPU 1. */
#define _GNU_SOURCE
#include <sched.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "check.h"

static uint64_t now_ns(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (uint64_t)t.tv_sec * 1000000000u + (uint64_t)t.tv_nsec;
}

static int by_value(const void *a, const void *b) {
    uint64_t x = *(const uint64_t *)a, y = *(const uint64_t *)b;
    return (x > y) - (x < y);
}

int main(int argc, char **argv) {
    if (argc < 4) {
        fprintf(stderr, "usage: %s PREFIX ITERATIONS WARMUP\n", argv[0]);
        return 2;
    }
    const char *prefix = argv[1];
    size_t iters = (size_t)atol(argv[2]), warmup = (size_t)atol(argv[3]);
    cpu_set_t cpus;
    CPU_ZERO(&cpus);
    CPU_SET(1, &cpus);
    (void)sched_setaffinity(0, sizeof cpus, &cpus);

    covrank_connect_options_t o;
    CHECK(covrank_connect_options_init(&o));
    o.wait = COVRANK_WAIT_SPIN;
    o.notify_service = 0;
    o.connect_timeout_ms = 600000;
    covrank_client *c = NULL;
    CHECK(covrank_client_connect(prefix, &o, &c));
    const uint32_t t = 30000;
    CHECK(covrank_client_full_ranking(c, t, NULL));
    CHECK(covrank_client_wait_coverage(c, t));
    size_t n = 0;
    covrank_result_t r = covrank_client_ranking_entries(c, COVRANK_LIST_REQUESTED, NULL, 0, &n);
    if ((r != COVRANK_RESULT_OK && r != COVRANK_ERROR_INSUFFICIENT_SIZE) || n == 0) {
        fprintf(stderr, "no requested observations\n");
        return 1;
    }
    covrank_rank_entry_t *entries = calloc(n, sizeof *entries);
    uint64_t *samples = calloc(iters ? iters : 1, sizeof *samples);
    if (!entries || !samples) {
        return 1;
    }
    CHECK(covrank_client_ranking_entries(c, COVRANK_LIST_REQUESTED, entries, n, &n));
    uint32_t *ids = calloc(n, sizeof *ids);
    if (!ids) {
        return 1;
    }
    for (size_t i = 0; i < n; i++) {
        ids[i] = entries[i].id;
    }
    free(entries);

    for (size_t k = 0; k < iters + warmup; k++) {
        uint32_t id = ids[(k / 2) % n];
        uint64_t seq = 0, t0 = now_ns();
        CHECK(k % 2 == 0 ? covrank_client_schedule(c, id, &seq) : covrank_client_unschedule(c, id, &seq));
        CHECK(covrank_client_call(c, seq, t, NULL, NULL));
        CHECK(covrank_client_wait_coverage(c, t));
        uint64_t dt = now_ns() - t0;
        if (k >= warmup) {
            samples[k - warmup] = dt;
        }
    }
    covrank_client_free(c);
    for (size_t i = 0; i < iters; i++) {
        printf("%llu\n", (unsigned long long)samples[i]);
    }
    qsort(samples, iters, sizeof *samples, by_value);
    if (iters > 0) {
        fprintf(stderr, "C host: %zu round trips, p50 %.2f us, p90 %.2f us, p99 %.2f us\n", iters,
                samples[iters / 2] / 1e3, samples[iters * 9 / 10] / 1e3, samples[iters * 99 / 100] / 1e3);
    }
    free(samples);
    free(ids);
    return 0;
}
