/* Links the installed shared libcovrank and checks it speaks the installed header's wire version. */
#include <stdio.h>

#include "covrank.h"

int main(void) {
    printf("libcovrank %s, wire v%u\n", covrank_version(), covrank_wire_version());
    covrank_client *c = NULL;
    covrank_connect_options_t o;
    if (covrank_connect_options_init(&o) != COVRANK_RESULT_OK) {
        return 1;
    }
    o.connect_timeout_ms = 50;
    covrank_result_t r = covrank_client_connect("consumer_nosuch", &o, &c);
    printf("connect to a prefix nobody serves: %s\n", covrank_result_message(r));
    return covrank_wire_version() == COVRANK_WIRE_VERSION && r == COVRANK_ERROR_NO_SERVICE ? 0 : 1;
}
