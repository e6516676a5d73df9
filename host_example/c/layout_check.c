/* C sees the wire types as Rust lays them out: every size, alignment and field offset of
 * covrank_ipc.h against Rust's (wire_layout.h, generated from core::mem::offset_of! by
 * capi/tests/headers.rs). Checked twice: at compile time (_Static_assert) and at run time
 * (printed, so the ctest log shows what was compared). */
#include <stddef.h>
#include <stdio.h>

#include "covrank.h"

/* compile time: one assertion per fact */
#define COVRANK_TYPE(type, size, align)                                                            \
    _Static_assert(sizeof(type) == (size), #type " sizeof differs from Rust");                     \
    _Static_assert(_Alignof(type) == (align), #type " _Alignof differs from Rust");
#define COVRANK_FIELD(type, field, offset)                                                         \
    _Static_assert(offsetof(type, field) == (offset), #type " offsetof " #field " differs from Rust");
#include "wire_layout.h"
#undef COVRANK_TYPE
#undef COVRANK_FIELD

/* run time: the same facts as one table, compared by one loop */
struct fact {
    const char *type, *what;
    size_t c, rust;
};

#define COVRANK_TYPE(type, size, align)                                                            \
    {#type, "sizeof", sizeof(type), (size)}, {#type, "_Alignof", _Alignof(type), (align)},
#define COVRANK_FIELD(type, field, offset) {#type, "offsetof " #field, offsetof(type, field), (offset)},
static const struct fact facts[] = {
#include "wire_layout.h"
};
#undef COVRANK_TYPE
#undef COVRANK_FIELD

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
