// Fuzz target: the trajectory CSV reader (and, through it, the CSV tokenizer).
// Accepted trajectories must have increasing times and NaN-free valid samples.
#include <math.h>
#include <stdlib.h>

#include "fuzz_common.h"
#include "tailbeat/traj.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    const char *p = fuzz_file(data, size);
    if (!p) return 0;
    tb_traj tr;
    if (tb_traj_read(p, &tr) != TB_OK) return 0;
    for (size_t i = 0; i < tr.n; i++) {
        if (i && !(tr.col[TB_COL_T][i] > tr.col[TB_COL_T][i - 1])) abort();
        if (tb_traj_valid(&tr, i) && (!isfinite(tr.col[TB_COL_X][i]) || !isfinite(tr.col[TB_COL_Y][i]))) abort();
    }
    tb_traj_free(&tr);
    return 0;
}
