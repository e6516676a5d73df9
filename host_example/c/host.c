/* A C host of a running covrank service: connect, read the descriptor, upload a terrain through
 * a loan of shared memory, add an observation by instrument name, schedule the best, read the
 * ranking and the pending coverage grid, and handle an error answer.
 *
 *   covrank serve --scenario examples/scenarios/small.toml --prefix demo &
 *   ./build/c/covrank_host_c demo
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "check.h"

#define TIMEOUT_MS 10000u

int main(int argc, char **argv) {
    const char *prefix = covrank_example_prefix(argc, argv);
    covrank_client *host = NULL;
    CHECK(covrank_client_connect(prefix, NULL, &host)); /* claims control of the instance */

    covrank_descriptor_t d;
    CHECK(covrank_client_descriptor(host, &d));
    printf("covrank %.*s (wire v%u): %u x %u cells of %g m\n", (int)sizeof d.crate_version,
           (const char *)d.crate_version, d.wire_version, d.rows, d.cols, d.cell_size);
    for (uint32_t i = 0; i < d.instrument_count; i++) {
        printf("  instrument %u = %.*s, mast %g m, fov %g deg\n", d.instruments[i].index,
               (int)sizeof d.instruments[i].name, (const char *)d.instruments[i].name,
               d.instruments[i].mast_height, d.instruments[i].fov_deg);
    }

    /* a terrain, a gentle slope down to the east, written straight into loaned shared memory */
    covrank_window_t full = {0, 0, d.rows, d.cols};
    covrank_grid_loan *loan = NULL;
    float *heights = NULL;
    size_t n = 0;
    CHECK(covrank_client_loan_grid(host, COVRANK_GRID_TERRAIN, COVRANK_GRID_FULL, &full, &loan,
                                   &heights, &n));
    for (size_t i = 0; i < n; i++) {
        heights[i] = -0.05f * (float)(i % d.cols);
    }
    uint64_t seq = 0;
    CHECK(covrank_grid_loan_send(host, loan, &seq));
    CHECK(covrank_client_call(host, seq, TIMEOUT_MS, NULL, NULL));

    /* an observation by instrument name, in the middle of the site */
    uint16_t navcam = 0;
    CHECK(covrank_client_instrument(host, "navcam", &navcam));
    covrank_observation_t obs = {
        .x = d.origin_x + 0.5 * d.cols * d.cell_size,
        .y = d.origin_y - 0.5 * d.rows * d.cell_size,
        .azimuth_deg = 0.0,
        .cost = 1.0,
        .id = 900,
        .instrument = navcam,
    };
    CHECK(covrank_client_add(host, &obs, &seq));
    covrank_ranking_header_t ranking;
    CHECK(covrank_client_call(host, seq, TIMEOUT_MS, NULL, &ranking));

    /* schedule the best requested observation */
    size_t count = 0; /* ask for the length first: a NULL buffer of capacity 0 */
    covrank_result_t r = covrank_client_ranking_entries(host, COVRANK_LIST_REQUESTED, NULL, 0, &count);
    if (r != COVRANK_RESULT_OK && r != COVRANK_ERROR_INSUFFICIENT_SIZE) {
        covrank_example_report("ranking entries", r);
        return 1;
    }
    covrank_rank_entry_t *requested = calloc(count ? count : 1, sizeof *requested);
    CHECK(covrank_client_ranking_entries(host, COVRANK_LIST_REQUESTED, requested, count, &count));
    if (count == 0) {
        fprintf(stderr, "no requested observation to schedule\n");
        return 1;
    }
    uint32_t id = requested[0].id;
    free(requested);
    CHECK(covrank_client_schedule(host, id, &seq));
    CHECK(covrank_client_call(host, seq, TIMEOUT_MS, NULL, &ranking));
    printf("scheduled %u: score(P) = %.3f, bound %.3f\n", id, ranking.pending_score,
           ranking.upper_bound);

    /* the pending coverage P, read in place once it has caught up with this ranking */
    CHECK(covrank_client_wait_coverage(host, TIMEOUT_MS));
    covrank_coverage_view_t p;
    CHECK(covrank_coverage_acquire(host, COVRANK_MATRIX_PENDING, &p));
    size_t covered = 0;
    for (size_t i = 0; i < p.len; i++) {
        covered += p.values[i] > 0.0f;
    }
    printf("P version %llu: %zu of %zu cells covered, score %.3f\n",
           (unsigned long long)p.header.version, covered, p.len, p.header.score);
    CHECK(covrank_coverage_release(host, COVRANK_MATRIX_PENDING));
    if (covered == 0) {
        fprintf(stderr, "the scheduled observation covers nothing\n");
        return 1;
    }

    /* an error answer: scheduling an id the service does not know */
    CHECK(covrank_client_schedule(host, 424242, &seq));
    covrank_answer_t answer;
    r = covrank_client_call(host, seq, TIMEOUT_MS, &answer, NULL);
    if (r != COVRANK_ERROR_REFUSED || answer.code != COVRANK_ERR_UNKNOWN_ID) {
        covrank_example_report("schedule 424242", r);
        return 1;
    }
    printf("refused as expected: code %u, field %.*s\n", answer.code,
           (int)sizeof answer.field_name, (const char *)answer.field_name);

    covrank_client_free(host); /* releases the instance */
    return 0;
}
