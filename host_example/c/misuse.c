/* Misuse of the C ABI against a live service: each case gives a result code and a message,
 * nothing crashes, and the service keeps serving (every case ends with a round trip).
 *
 *   covrank_misuse CASE PREFIX     CASE: null | destroyed | wrong-thread | short-buffer |
 *                                        unknown-prefix | unknown-instrument |
 *                                        second-controller | service-dies
 * service-dies kills the service whose pid is in $COVRANK_SERVICE_PID while the host waits. */
#include <pthread.h>
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "check.h"

#define TIMEOUT_MS 10000u

static covrank_client *connect_with(const char *prefix, uint32_t role, uint32_t timeout_ms) {
    covrank_connect_options_t o;
    CHECK(covrank_connect_options_init(&o));
    o.role = role;
    o.connect_timeout_ms = timeout_ms;
    covrank_client *c = NULL;
    CHECK(covrank_client_connect(prefix, &o, &c));
    return c;
}

/* A full round trip: the service still serves this host. */
static void still_serving(covrank_client *c) {
    covrank_ranking_header_t h;
    CHECK(covrank_client_full_ranking(c, TIMEOUT_MS, &h));
    printf("still serving: ranking %llu, score(P) %.3f\n", (unsigned long long)h.ranking_number,
           h.pending_score);
}

/* How a case that held up ends: the service still serves the host, which then goes. */
static int passed_and_still_serving(covrank_client *c) {
    still_serving(c);
    covrank_client_free(c);
    return 0;
}

/* Fails the case (returns 1 from it) with a message unless `condition` holds. */
#define REQUIRE(condition, ...)                                                                    \
    do {                                                                                           \
        if (!(condition)) {                                                                        \
            fprintf(stderr, __VA_ARGS__);                                                          \
            return 1;                                                                              \
        }                                                                                          \
    } while (0)

static int case_null(const char *prefix) {
    covrank_client *c = NULL;
    EXPECT(COVRANK_ERROR_NULL_PARAMETER, covrank_client_connect(NULL, NULL, &c));
    EXPECT(COVRANK_ERROR_NULL_PARAMETER, covrank_client_connect(prefix, NULL, NULL));
    EXPECT(COVRANK_ERROR_NULL_PARAMETER, covrank_connect_options_init(NULL));
    covrank_client_status_t s;
    EXPECT(COVRANK_ERROR_NULL_PARAMETER, covrank_client_status(NULL, &s));
    covrank_client_free(NULL);       /* no-op */
    covrank_grid_loan_discard(NULL); /* no-op */
    c = connect_with(prefix, COVRANK_ROLE_CONTROL, TIMEOUT_MS);
    EXPECT(COVRANK_ERROR_NULL_PARAMETER, covrank_client_status(c, NULL));
    EXPECT(COVRANK_ERROR_NULL_PARAMETER, covrank_client_descriptor(c, NULL));
    EXPECT(COVRANK_ERROR_NULL_PARAMETER, covrank_client_add(c, NULL, NULL));
    uint16_t index;
    EXPECT(COVRANK_ERROR_NULL_PARAMETER, covrank_client_instrument(c, NULL, &index));
    covrank_window_t w = {0, 0, 1, 1};
    float *values;
    size_t len;
    covrank_grid_loan *loan;
    EXPECT(COVRANK_ERROR_NULL_PARAMETER,
           covrank_client_loan_grid(c, COVRANK_GRID_TERRAIN, COVRANK_GRID_PATCH, NULL, &loan, &values, &len));
    EXPECT(COVRANK_ERROR_NULL_PARAMETER,
           covrank_client_loan_grid(c, COVRANK_GRID_TERRAIN, COVRANK_GRID_PATCH, &w, NULL, &values, &len));
    EXPECT(COVRANK_ERROR_NULL_PARAMETER, covrank_grid_loan_send(c, NULL, NULL));
    EXPECT(COVRANK_ERROR_NULL_PARAMETER, covrank_client_send_grid(c, COVRANK_GRID_TERRAIN, COVRANK_GRID_PATCH, &w, NULL, 1, NULL));
    EXPECT(COVRANK_ERROR_NULL_PARAMETER, covrank_coverage_acquire(c, COVRANK_MATRIX_PENDING, NULL));
    size_t count;
    EXPECT(COVRANK_ERROR_NULL_PARAMETER, covrank_client_ranking_entries(c, COVRANK_LIST_REQUESTED, NULL, 0, NULL));
    (void)count;
    /* out-of-range arguments */
    EXPECT(COVRANK_ERROR_INVALID_ARGUMENT,
           covrank_client_loan_grid(c, 77, COVRANK_GRID_PATCH, &w, &loan, &values, &len));
    EXPECT(COVRANK_ERROR_INVALID_ARGUMENT, covrank_coverage_release(c, COVRANK_MATRIX_PENDING));
    printf("unknown code message: %s\n", covrank_result_message(12345));
    return passed_and_still_serving(c);
}

static int case_destroyed(const char *prefix) {
    covrank_client *c = connect_with(prefix, COVRANK_ROLE_CONTROL, TIMEOUT_MS);
    covrank_window_t w = {0, 0, 2, 2};
    covrank_grid_loan *loan = NULL;
    float *values;
    size_t len;
    CHECK(covrank_client_loan_grid(c, COVRANK_GRID_PRIORITY, COVRANK_GRID_PATCH, &w, &loan, &values, &len));
    covrank_grid_loan_discard(loan);
    EXPECT(COVRANK_ERROR_INVALID_HANDLE, covrank_grid_loan_send(c, loan, NULL)); /* a discarded loan */
    covrank_grid_loan_discard(loan);                                              /* twice: refused, no crash */
    /* a client handed where a loan belongs, and the other way round */
    EXPECT(COVRANK_ERROR_INVALID_HANDLE, covrank_grid_loan_send(c, (covrank_grid_loan *)c, NULL));
    EXPECT(COVRANK_ERROR_INVALID_HANDLE, covrank_client_status((covrank_client *)loan, NULL));
    still_serving(c);
    covrank_client_free(c);
    covrank_client_status_t s;
    EXPECT(COVRANK_ERROR_INVALID_HANDLE, covrank_client_status(c, &s)); /* use after free: refused */
    EXPECT(COVRANK_ERROR_INVALID_HANDLE, covrank_client_schedule(c, 1, NULL));
    covrank_client_free(c); /* double free: refused, no crash */
    REQUIRE(!covrank_client_is_live(c), "a freed client is live\n");
    /* the instance was released by the free: a new host can claim it */
    c = connect_with(prefix, COVRANK_ROLE_CONTROL, TIMEOUT_MS);
    return passed_and_still_serving(c);
}

struct foreign {
    covrank_client *c;
    covrank_result_t r;
};

static void *from_another_thread(void *arg) {
    struct foreign *f = arg;
    covrank_client_status_t s;
    f->r = covrank_client_status(f->c, &s);
    covrank_example_report("covrank_client_status from another thread", f->r);
    covrank_client_free(f->c); /* refused: the client stays usable on its own thread */
    return NULL;
}

static int case_wrong_thread(const char *prefix) {
    covrank_client *c = connect_with(prefix, COVRANK_ROLE_CONTROL, TIMEOUT_MS);
    struct foreign f = {c, COVRANK_RESULT_OK};
    pthread_t t;
    if (pthread_create(&t, NULL, from_another_thread, &f) != 0 || pthread_join(t, NULL) != 0) {
        return 1;
    }
    REQUIRE(f.r == COVRANK_ERROR_WRONG_THREAD, "expected COVRANK_ERROR_WRONG_THREAD\n");
    return passed_and_still_serving(c);
}

static int case_short_buffer(const char *prefix) {
    covrank_client *c = connect_with(prefix, COVRANK_ROLE_CONTROL, TIMEOUT_MS);
    size_t count = 0;
    covrank_rank_entry_t one[1];
    EXPECT(COVRANK_ERROR_NO_DATA, covrank_client_ranking_entries(c, COVRANK_LIST_REQUESTED, one, 1, &count));
    still_serving(c);
    EXPECT(COVRANK_ERROR_INSUFFICIENT_SIZE, covrank_client_ranking_entries(c, COVRANK_LIST_REQUESTED, one, 1, &count));
    REQUIRE(count >= 2, "expected the needed length (>= 2), got %zu\n", count);
    printf("needed %zu entries\n", count);
    covrank_rank_entry_t *all = calloc(count, sizeof *all);
    CHECK(covrank_client_ranking_entries(c, COVRANK_LIST_REQUESTED, all, count, &count));
    free(all);
    /* the detail string: too short a buffer gets the needed length and nothing else */
    covrank_window_t w = {0, 0, 2, 2};
    float v[3] = {0, 0, 0};
    EXPECT(COVRANK_ERROR_INVALID_ARGUMENT, covrank_client_send_grid(c, COVRANK_GRID_TERRAIN, COVRANK_GRID_PATCH, &w, v, 3, NULL));
    char small[4] = {'x', 'x', 'x', 'x'};
    size_t needed = 0;
    covrank_result_t short_detail = covrank_last_error_detail(small, sizeof small, &needed);
    REQUIRE(short_detail == COVRANK_ERROR_INSUFFICIENT_SIZE && needed > sizeof small && small[0] == 'x',
            "a short detail buffer was not refused (needed %zu)\n", needed);
    char *big = malloc(needed);
    CHECK(covrank_last_error_detail(big, needed, &needed));
    printf("detail of %zu bytes: %s\n", needed, big);
    free(big);
    /* a grid larger than the working grid */
    covrank_descriptor_t d;
    CHECK(covrank_client_descriptor(c, &d));
    covrank_window_t huge = {0, 0, d.rows + 1, d.cols};
    covrank_grid_loan *loan;
    float *values;
    size_t len;
    EXPECT(COVRANK_ERROR_BAD_GRID, covrank_client_loan_grid(c, COVRANK_GRID_TERRAIN, COVRANK_GRID_FULL, &huge, &loan, &values, &len));
    return passed_and_still_serving(c);
}

static int case_unknown_prefix(const char *prefix) {
    covrank_connect_options_t o;
    CHECK(covrank_connect_options_init(&o));
    o.connect_timeout_ms = 300;
    covrank_client *c = NULL;
    char other[128];
    snprintf(other, sizeof other, "%s_nosuch", prefix);
    EXPECT(COVRANK_ERROR_NO_SERVICE, covrank_client_connect(other, &o, &c));
    EXPECT(COVRANK_ERROR_BAD_PREFIX, covrank_client_connect("not/a prefix", &o, &c));
    REQUIRE(c == NULL, "a failed connect wrote a handle\n");
    c = connect_with(prefix, COVRANK_ROLE_CONTROL, TIMEOUT_MS);
    return passed_and_still_serving(c);
}

static int case_unknown_instrument(const char *prefix) {
    covrank_client *c = connect_with(prefix, COVRANK_ROLE_CONTROL, TIMEOUT_MS);
    uint16_t index = 0;
    EXPECT(COVRANK_ERROR_UNKNOWN_INSTRUMENT, covrank_client_instrument(c, "nosuchcam", &index));
    /* an index the catalogue does not have: the service refuses it and names the field */
    covrank_observation_t obs = {.x = 10, .y = -10, .cost = 1, .id = 77001, .instrument = 999};
    uint64_t seq;
    CHECK(covrank_client_add(c, &obs, &seq));
    covrank_answer_t a;
    EXPECT(COVRANK_ERROR_REFUSED, covrank_client_call(c, seq, TIMEOUT_MS, &a, NULL));
    printf("answer: code %u, field %.*s\n", a.code, (int)sizeof a.field_name, (const char *)a.field_name);
    REQUIRE(a.code == COVRANK_ERR_UNKNOWN_INSTRUMENT && a.field == COVRANK_FIELD_INSTRUMENT,
            "expected COVRANK_ERR_UNKNOWN_INSTRUMENT on field instrument\n");
    return passed_and_still_serving(c);
}

static int case_second_controller(const char *prefix) {
    covrank_client *first = connect_with(prefix, COVRANK_ROLE_CONTROL, TIMEOUT_MS);
    covrank_client *second = NULL;
    EXPECT(COVRANK_ERROR_CLAIMED, covrank_client_connect(prefix, NULL, &second));
    covrank_client *monitor = connect_with(prefix, COVRANK_ROLE_MONITOR, TIMEOUT_MS);
    EXPECT(COVRANK_ERROR_READ_ONLY, covrank_client_schedule(monitor, 1, NULL));
    still_serving(first);
    covrank_ranking_header_t h;
    CHECK(covrank_client_wait_ranking(monitor, 0, 0, TIMEOUT_MS, &h));
    printf("the monitor sees ranking %llu\n", (unsigned long long)h.ranking_number);
    covrank_client_free(monitor);
    covrank_client_free(first);
    return 0;
}

static pid_t service_pid;

static void *kill_service(void *arg) {
    (void)arg;
    struct timespec t = {0, 300 * 1000 * 1000};
    nanosleep(&t, NULL);
    kill(service_pid, SIGKILL);
    return NULL;
}

static int case_service_dies(const char *prefix) {
    const char *pid = getenv("COVRANK_SERVICE_PID");
    if (!pid) {
        fprintf(stderr, "service-dies needs COVRANK_SERVICE_PID\n");
        return 2;
    }
    service_pid = (pid_t)atol(pid);
    covrank_client *c = connect_with(prefix, COVRANK_ROLE_CONTROL, TIMEOUT_MS);
    still_serving(c);
    covrank_client_status_t s;
    CHECK(covrank_client_status(c, &s));
    pthread_t t;
    if (pthread_create(&t, NULL, kill_service, NULL) != 0) {
        return 1;
    }
    /* wait for an answer that never comes; the service is killed meanwhile */
    EXPECT(COVRANK_ERROR_SERVICE_GONE, covrank_client_wait_answer(c, s.next_sequence + 100, 3000, NULL));
    pthread_join(t, NULL);
    CHECK(covrank_client_status(c, &s));
    printf("service_gone = %u\n", s.service_gone);
    covrank_result_t r = covrank_client_full_ranking(c, 500, NULL);
    covrank_example_report("a request to the dead service", r);
    if (r == COVRANK_RESULT_OK) {
        return 1;
    }
    covrank_client_free(c);
    return 0;
}

int main(int argc, char **argv) {
    if (argc < 3) {
        fprintf(stderr, "usage: %s CASE PREFIX\n", argv[0]);
        return 2;
    }
    const char *which = argv[1], *prefix = argv[2];
    static const struct {
        const char *name;
        int (*run)(const char *);
    } cases[] = {
        {"null", case_null},
        {"destroyed", case_destroyed},
        {"wrong-thread", case_wrong_thread},
        {"short-buffer", case_short_buffer},
        {"unknown-prefix", case_unknown_prefix},
        {"unknown-instrument", case_unknown_instrument},
        {"second-controller", case_second_controller},
        {"service-dies", case_service_dies},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        if (strcmp(cases[i].name, which) == 0) {
            int rc = cases[i].run(prefix);
            printf("%s: %s\n", which, rc == 0 ? "passed" : "FAILED");
            return rc;
        }
    }
    fprintf(stderr, "unknown case %s\n", which);
    return 2;
}
