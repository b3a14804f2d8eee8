/* Where the rigid FMUs' caches lie in a serialized FMU state: compiled by test_state_cache_forgery.py against the
 * sources/ of the archive under test (its own ModelData and ModelInternal), it prints "field offset size" lines,
 * offsets from the start of the InstanceSnapshot (the serialized body after the header). */
#include <stdio.h>
#include "fmi/instance.h"

#define FIELD(member) \
    printf("%s %zu %zu\n", #member, offsetof(InstanceSnapshot, member), sizeof ((InstanceSnapshot *)0)->member)

int main(void)
{
    printf("snapshot 0 %zu\n", sizeof(InstanceSnapshot));
#ifdef RIGID_CONTROLLER_STATE_H
    FIELD(data.q_s);
    FIELD(data.internal.frame.valid);
    FIELD(data.internal.frame.q_s);
    FIELD(data.internal.frame.frame);
#endif
#ifdef RIGID_PLANT_STATE_H
    FIELD(data.internal.desired.valid);
    FIELD(data.internal.desired.q);
#endif
#if defined RIGID_CONTROLLER_STATE_H || defined RIGID_PLANT_STATE_H
    FIELD(data.internal.chain_code.model);
    FIELD(data.internal.chain_code.model.code);
    FIELD(data.internal.chain_code.valid);
    FIELD(data.internal.chain_code.code);
#endif
    return 0;
}
