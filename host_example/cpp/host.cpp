// A C++ host of a running covrank service through covrank.hpp: connect, read the descriptor,
// upload a terrain through a loan of shared memory, add an observation by instrument name,
// schedule the best, read the ranking and the pending coverage grid, handle an error answer.
//
//   covrank serve --scenario examples/scenarios/small.toml --prefix demo &
//   ./build/covrank_host_cpp demo
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "covrank.hpp"

int main(int argc, char **argv) try {
    const char *env = std::getenv("COVRANK_PREFIX");
    std::string prefix = argc > 1 ? argv[1] : env ? env : "default";

    auto host = covrank::Client::connect(prefix);                       // claims control
    auto d = host.descriptor();                                         // geometry, instruments
    auto terrain = host.loan_grid(COVRANK_GRID_TERRAIN, COVRANK_GRID_FULL, host.full_window());
    for (std::size_t i = 0; i < terrain.size(); ++i) terrain[i] = -0.05f * float(i % d.cols);
    host.call(terrain.send());                                          // written in place, sent
    covrank_observation_t obs{d.origin_x + 0.5 * d.cols * d.cell_size, d.origin_y - 0.5 * d.rows * d.cell_size,
                              0.0, 1.0, 900, host.instrument("navcam"), 0};
    auto ranking = host.call(host.add(obs));                            // answer, then ranking
    auto best = ranking.requested.at(0).id;
    ranking = host.call(host.schedule(best));
    host.wait_coverage();                                               // E and P caught up
    auto covered = [&] {
        auto p = host.coverage(COVRANK_MATRIX_PENDING);                 // a view, no copy
        return std::count_if(p.begin(), p.end(), [](float v) { return v > 0.0f; });
    }();
    try {
        host.call(host.schedule(424242));
    } catch (const covrank::Error &e) {                                 // a refusal, named
        if (!e.answer() || e.answer()->code != COVRANK_ERR_UNKNOWN_ID) throw;
        std::printf("refused as expected: %s\n", e.what());
    }

    std::printf("covrank %s: %u x %u cells, %u instruments; scheduled %u, score(P) = %.3f, %ld cells covered\n",
                covrank::version(), d.rows, d.cols, d.instrument_count, best, ranking.header.pending_score,
                static_cast<long>(covered));
    return covered > 0 ? 0 : 1;
} catch (const covrank::Error &e) {
    std::fprintf(stderr, "covrank: %s\n", e.what());
    return 1;
}
