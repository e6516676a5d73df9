// covrank.hpp: a small C++17 layer over libcovrank's C ABI (covrank.h). Header only.
//
// Errors are exceptions: every failing call throws covrank::Error, which carries the C result
// code, the library's detail, and, when the service refused a message
// (COVRANK_ERROR_REFUSED), its answer with the service's error code and field. Handles are
// move-only RAII types: Client closes (and releases control) when destroyed, GridLoan discards
// an unsent loan, CoverageView releases its view. As in C, a Client, its loans and its views
// belong to the thread that connected it (another thread gets COVRANK_ERROR_WRONG_THREAD), a
// GridLoan or CoverageView must not outlive its Client, and while a CoverageView is alive, calls
// that receive throw COVRANK_ERROR_VIEW_HELD.
//
//   auto host = covrank::Client::connect("demo");
//   auto d = host.descriptor();
//   auto loan = host.loan_grid(COVRANK_GRID_TERRAIN, COVRANK_GRID_FULL, host.full_window());
//   for (std::size_t i = 0; i < loan.size(); ++i) loan[i] = 0.0f;
//   host.call(loan.send());
//   auto r = host.call(host.add({x, y, 0.0, 1.0, 900, host.instrument("navcam")}));
#ifndef COVRANK_HPP
#define COVRANK_HPP

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "covrank.h"

namespace covrank {

/// The default wait of the calls that take a timeout.
inline constexpr std::chrono::milliseconds default_timeout{10000};

/// This thread's detail of its last failed covrank call.
inline std::string last_error_detail() {
    std::size_t needed = 0;
    covrank_last_error_detail(nullptr, 0, &needed);
    std::string s(needed, '\0');
    if (needed == 0 || covrank_last_error_detail(s.data(), s.size(), &needed) != COVRANK_RESULT_OK) {
        return {};
    }
    s.resize(needed - 1);
    return s;
}

/// A failed covrank call.
class Error : public std::runtime_error {
  public:
    Error(covrank_result_t code, const std::string &detail, std::optional<covrank_answer_t> answer = std::nullopt)
        : std::runtime_error(std::string(covrank_result_message(code)) + (detail.empty() ? "" : ": " + detail)),
          code_(code), answer_(answer) {}
    /// The C result code (COVRANK_ERROR_*).
    covrank_result_t code() const noexcept { return code_; }
    /// The service's answer, for COVRANK_ERROR_REFUSED (its `code` is a COVRANK_ERR_* of
    /// covrank_ipc.h, `field` a COVRANK_FIELD_*).
    const std::optional<covrank_answer_t> &answer() const noexcept { return answer_; }

  private:
    covrank_result_t code_;
    std::optional<covrank_answer_t> answer_;
};

/// Throws an Error for anything but COVRANK_RESULT_OK.
inline void check(covrank_result_t r) {
    if (r != COVRANK_RESULT_OK) {
        throw Error(r, last_error_detail());
    }
}

/// libcovrank's version.
inline const char *version() noexcept { return covrank_version(); }

/// Connect options (defaults: controlling host, sleep, 10 s connect timeout).
struct Options {
    covrank_connect_options_t raw;
    Options() { check(covrank_connect_options_init(&raw)); }
    Options &monitor() { raw.role = COVRANK_ROLE_MONITOR; return *this; }
    Options &spin() { raw.wait = COVRANK_WAIT_SPIN; return *this; }
    Options &notify_service(bool on) { raw.notify_service = on ? 1 : 0; return *this; }
    Options &connect_timeout(std::chrono::milliseconds t) { raw.connect_timeout_ms = static_cast<uint32_t>(t.count()); return *this; }
};

/// A ranking copied out of the client (O(top-K)).
struct Ranking {
    covrank_ranking_header_t header{};
    std::vector<covrank_rank_entry_t> requested; ///< highest contribution first
    std::vector<covrank_rank_entry_t> pending;   ///< lowest contribution first
};

/// A grid loaned in shared memory: fill it, then send() it; destroyed unsent, it is discarded.
class GridLoan {
  public:
    GridLoan(const GridLoan &) = delete;
    GridLoan &operator=(const GridLoan &) = delete;
    GridLoan(GridLoan &&o) noexcept : client_(o.client_), loan_(std::exchange(o.loan_, nullptr)), values_(o.values_), len_(o.len_) {}
    GridLoan &operator=(GridLoan &&o) noexcept {
        if (this != &o) {
            covrank_grid_loan_discard(loan_);
            client_ = o.client_;
            loan_ = std::exchange(o.loan_, nullptr);
            values_ = o.values_;
            len_ = o.len_;
        }
        return *this;
    }
    ~GridLoan() { covrank_grid_loan_discard(loan_); }

    float *data() noexcept { return values_; }
    std::size_t size() const noexcept { return len_; }
    float &operator[](std::size_t i) noexcept { return values_[i]; }
    float *begin() noexcept { return values_; }
    float *end() noexcept { return values_ + len_; }

    /// Sends the grid; returns its sequence number (for Client::call). The loan is consumed.
    uint64_t send() {
        uint64_t seq = 0;
        covrank_result_t r = covrank_grid_loan_send(client_, std::exchange(loan_, nullptr), &seq);
        check(r);
        return seq;
    }

  private:
    friend class Client;
    GridLoan(covrank_client *c, covrank_grid_loan *l, float *v, std::size_t n) : client_(c), loan_(l), values_(v), len_(n) {}
    covrank_client *client_;
    covrank_grid_loan *loan_;
    float *values_;
    std::size_t len_;
};

/// A read-only view of the client's copy of E or P, released when destroyed.
class CoverageView {
  public:
    CoverageView(const CoverageView &) = delete;
    CoverageView &operator=(const CoverageView &) = delete;
    CoverageView(CoverageView &&o) noexcept : client_(std::exchange(o.client_, nullptr)), matrix_(o.matrix_), view_(o.view_) {}
    CoverageView &operator=(CoverageView &&) = delete;
    ~CoverageView() {
        if (client_) {
            covrank_coverage_release(client_, matrix_);
        }
    }

    const covrank_coverage_header_t &header() const noexcept { return view_.header; }
    const float *data() const noexcept { return view_.values; }
    std::size_t size() const noexcept { return view_.len; }
    const float *begin() const noexcept { return view_.values; }
    const float *end() const noexcept { return view_.values + view_.len; }
    float at(std::size_t row, std::size_t col) const { return view_.values[row * view_.header.cols + col]; }

  private:
    friend class Client;
    CoverageView(covrank_client *c, uint16_t m) : client_(c), matrix_(m), view_{} {
        check(covrank_coverage_acquire(c, m, &view_));
    }
    covrank_client *client_;
    uint16_t matrix_;
    covrank_coverage_view_t view_;
};

/// A host connected to a covrank service (closed, releasing control, when destroyed).
class Client {
  public:
    /// Connects to instance `prefix` (throws COVRANK_ERROR_CLAIMED, _NO_SERVICE, _BAD_PREFIX, ...).
    static Client connect(const std::string &prefix, const Options &options = Options()) {
        covrank_client *c = nullptr;
        check(covrank_client_connect(prefix.c_str(), &options.raw, &c));
        return Client(c);
    }

    Client(const Client &) = delete;
    Client &operator=(const Client &) = delete;
    Client(Client &&o) noexcept : c_(std::exchange(o.c_, nullptr)) {}
    Client &operator=(Client &&o) noexcept {
        if (this != &o) {
            covrank_client_free(c_);
            c_ = std::exchange(o.c_, nullptr);
        }
        return *this;
    }
    ~Client() { covrank_client_free(c_); }

    /// The C handle (for calls this layer does not wrap).
    covrank_client *get() const noexcept { return c_; }

    covrank_descriptor_t descriptor() const {
        covrank_descriptor_t d;
        check(covrank_client_descriptor(c_, &d));
        return d;
    }
    covrank_client_status_t status() const {
        covrank_client_status_t s;
        check(covrank_client_status(c_, &s));
        return s;
    }
    /// The index of the instrument called `name` (throws COVRANK_ERROR_UNKNOWN_INSTRUMENT).
    uint16_t instrument(const std::string &name) const {
        uint16_t i = 0;
        check(covrank_client_instrument(c_, name.c_str(), &i));
        return i;
    }
    /// The whole working grid.
    covrank_window_t full_window() const {
        auto d = descriptor();
        return covrank_window_t{0, 0, d.rows, d.cols};
    }

    // Events and requests: each returns its sequence number, for call().
    uint64_t add(const covrank_observation_t &o) { uint64_t s = 0; check(covrank_client_add(c_, &o, &s)); return s; }
    uint64_t schedule(uint32_t id) { uint64_t s = 0; check(covrank_client_schedule(c_, id, &s)); return s; }
    uint64_t unschedule(uint32_t id) { uint64_t s = 0; check(covrank_client_unschedule(c_, id, &s)); return s; }
    uint64_t commit(uint32_t id) { uint64_t s = 0; check(covrank_client_commit(c_, id, &s)); return s; }
    uint64_t execute(uint32_t id) { uint64_t s = 0; check(covrank_client_execute(c_, id, &s)); return s; }
    uint64_t rescind(uint32_t id) { uint64_t s = 0; check(covrank_client_rescind(c_, id, &s)); return s; }
    uint64_t withdraw(uint32_t id) { uint64_t s = 0; check(covrank_client_withdraw(c_, id, &s)); return s; }
    uint64_t request(uint16_t kind) { uint64_t s = 0; check(covrank_client_request(c_, kind, &s)); return s; }

    /// Waits for the answer to `sequence` and the ranking after it. A refusal throws an Error
    /// whose answer() says why.
    Ranking call(uint64_t sequence, std::chrono::milliseconds timeout = default_timeout) {
        covrank_answer_t a{};
        covrank_ranking_header_t h{};
        covrank_result_t r = covrank_client_call(c_, sequence, ms(timeout), &a, &h);
        if (r == COVRANK_ERROR_REFUSED) {
            throw Error(r, last_error_detail(), a);
        }
        check(r);
        return ranking(h);
    }
    Ranking full_ranking(std::chrono::milliseconds timeout = default_timeout) {
        covrank_ranking_header_t h{};
        check(covrank_client_full_ranking(c_, ms(timeout), &h));
        return ranking(h);
    }
    Ranking resync(std::chrono::milliseconds timeout = default_timeout) {
        covrank_ranking_header_t h{};
        check(covrank_client_resync(c_, ms(timeout), &h));
        return ranking(h);
    }
    void release(std::chrono::milliseconds timeout = default_timeout) { check(covrank_client_release(c_, ms(timeout))); }

    /// Loans shared memory for a grid over `window` (values start as NaN).
    GridLoan loan_grid(uint16_t kind, uint16_t scope, const covrank_window_t &window) {
        covrank_grid_loan *l = nullptr;
        float *v = nullptr;
        std::size_t n = 0;
        check(covrank_client_loan_grid(c_, kind, scope, &window, &l, &v, &n));
        return GridLoan(c_, l, v, n);
    }

    /// Waits until E and P have caught up with the last ranking.
    void wait_coverage(std::chrono::milliseconds timeout = default_timeout) { check(covrank_client_wait_coverage(c_, ms(timeout))); }
    /// A view of E (COVRANK_MATRIX_EXECUTED) or P (COVRANK_MATRIX_PENDING), without a copy.
    CoverageView coverage(uint16_t matrix) { return CoverageView(c_, matrix); }

  private:
    explicit Client(covrank_client *c) : c_(c) {}
    static uint32_t ms(std::chrono::milliseconds t) { return static_cast<uint32_t>(t.count()); }
    std::vector<covrank_rank_entry_t> entries(uint32_t list) const {
        std::size_t n = 0;
        covrank_result_t r = covrank_client_ranking_entries(c_, list, nullptr, 0, &n);
        if (r != COVRANK_ERROR_INSUFFICIENT_SIZE) {
            check(r);
        }
        std::vector<covrank_rank_entry_t> v(n);
        check(covrank_client_ranking_entries(c_, list, v.data(), v.size(), &n));
        v.resize(n);
        return v;
    }
    Ranking ranking(const covrank_ranking_header_t &h) const {
        return Ranking{h, entries(COVRANK_LIST_REQUESTED), entries(COVRANK_LIST_PENDING)};
    }
    covrank_client *c_;
};

} // namespace covrank

#endif
