// Links the installed static libcovrank through the C++ layer.
#include <cstdio>

#include "covrank.hpp"

int main() {
    std::printf("libcovrank %s (C++ layer), wire v%u\n", covrank::version(), covrank_wire_version());
    return covrank_wire_version() == COVRANK_WIRE_VERSION ? 0 : 1;
}
