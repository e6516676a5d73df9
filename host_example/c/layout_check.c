/* C sees the wire types as Rust lays them out: every size, alignment and field offset of
 * covrank_ipc.h against Rust's (wire_layout.h, generated from core::mem::offset_of! by
 * capi/tests/headers.rs). Checked twice: at compile time (_Static_assert) and at run time
 * (printed, so the ctest log shows what was compared). */
#include <stddef.h>
#include <stdio.h>

#include "covrank.h"

#define COVRANK_LAYOUT(type, what, c_expression, rust_value)                                       \
    _Static_assert((c_expression) == (rust_value), #type " " what " differs from Rust");
#include "wire_layout.h"
#undef COVRANK_LAYOUT

struct fact {
    const char *type, *what;
    size_t c, rust;
};

#define COVRANK_LAYOUT(type, what, c_expression, rust_value) {#type, what, (c_expression), (rust_value)},
static const struct fact facts[] = {
#include "wire_layout.h"
};
#undef COVRANK_LAYOUT

int main(void) {
    size_t bad = 0, n = sizeof facts / sizeof facts[0];
    for (size_t i = 0; i < n; i++) {
        int ok = facts[i].c == facts[i].rust;
        bad += !ok;
        printf("%-4s %s %s: C %zu, Rust %zu\n", ok ? "ok" : "BAD", facts[i].type, facts[i].what,
               facts[i].c, facts[i].rust);
    }
    if (covrank_wire_version() != COVRANK_WIRE_VERSION) {
        printf("BAD wire version: library %u, header %u\n", covrank_wire_version(), COVRANK_WIRE_VERSION);
        bad++;
    }
    printf("%zu layout facts, %zu differ\n", n, bad);
    return bad != 0;
}
