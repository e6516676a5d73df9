/* Small helpers the C programs share: CHECK a covrank call, print its message and detail. */
#ifndef COVRANK_EXAMPLE_CHECK_H
#define COVRANK_EXAMPLE_CHECK_H

#include <stdio.h>
#include <stdlib.h>

#include "covrank.h"

/* Prints "what: message (detail)" for a result to stderr. */
static inline void covrank_example_report(const char *what, covrank_result_t r) {
    char detail[512];
    size_t needed = 0;
    if (covrank_last_error_detail(detail, sizeof detail, &needed) != COVRANK_RESULT_OK) {
        detail[0] = '\0';
    }
    fprintf(stderr, "%s: %s (0x%08x)%s%s\n", what, covrank_result_message(r), (unsigned)r,
            detail[0] ? ": " : "", detail);
}

/* Runs a covrank call; on failure reports it and exits 1. */
#define CHECK(call)                                                                                \
    do {                                                                                           \
        covrank_result_t check_r_ = (call);                                                        \
        if (check_r_ != COVRANK_RESULT_OK) {                                                              \
            covrank_example_report(#call, check_r_);                                               \
            exit(1);                                                                               \
        }                                                                                          \
    } while (0)

/* Asserts a call gives exactly `expected`, printing its message and detail either way. */
#define EXPECT(expected, call)                                                                     \
    do {                                                                                           \
        covrank_result_t expect_r_ = (call);                                                       \
        covrank_example_report(#call, expect_r_);                                                  \
        if (expect_r_ != (covrank_result_t)(expected)) {                                           \
            fprintf(stderr, "  FAILED: expected %s\n", covrank_result_message(expected));          \
            exit(1);                                                                               \
        }                                                                                          \
    } while (0)

/* The instance prefix: argv[1], else $COVRANK_PREFIX. */
static inline const char *covrank_example_prefix(int argc, char **argv) {
    if (argc > 1) {
        return argv[1];
    }
    const char *p = getenv("COVRANK_PREFIX");
    if (!p) {
        fprintf(stderr, "usage: %s PREFIX (or set COVRANK_PREFIX)\n", argv[0]);
        exit(2);
    }
    return p;
}

#endif
