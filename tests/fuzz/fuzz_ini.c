// Fuzz target: the robot INI reader must reject or accept, never crash, and
// whatever it accepts must validate.
#include <stdlib.h>

#include "fuzz_common.h"
#include "tailbeat/robot.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    const char *p = fuzz_file(data, size);
    if (!p) return 0;
    tb_robot r;
    if (tb_robot_load(p, &r) == TB_OK && tb_robot_validate(&r, "fuzz") != TB_OK) abort();
    return 0;
}
