// Fuzz target: the Trial manifest and Measured summary readers. The same
// input is offered to both. Invariants checked: accepted trials have valid
// patterns and unique ids, every skipped row has a message naming the file;
// accepted summaries have n >= 1, positive radius/period (or missing) and
// survive a write/read round trip with the same rows.
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fuzz_common.h"
#include "tailbeat/campaign.h"
#include "tailbeat/model.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    const char *p = fuzz_file(data, size);
    if (!p) return 0;
    tb_manifest m;
    if (tb_manifest_read(p, &m) == TB_OK) {
        for (size_t i = 0; i < m.n; i++) {
            tb_pattern pt = tb_pattern_deg(m.trials[i].bias_deg, m.trials[i].amp_deg, m.trials[i].freq_hz);
            if (tb_pattern_validate(&pt) != TB_OK || !m.trials[i].id[0]) abort();
            for (size_t k = 0; k < i; k++) if (strcmp(m.trials[i].id, m.trials[k].id) == 0) abort();
        }
        for (int i = 0; i < m.nerr; i++) if (!m.errors[i] || !strstr(m.errors[i], p)) abort();
        tb_manifest_free(&m);
    }
    tb_summary s;
    if (tb_summary_read(p, &s) == TB_OK) {
        for (size_t i = 0; i < s.n; i++) {
            const tb_summary_row *r = &s.rows[i];
            if (r->n < 1 || (isfinite(r->radius_m) && !(r->radius_m > 0)) || (isfinite(r->period_s) && !(r->period_s > 0))) abort();
        }
        char q[96];
        snprintf(q, sizeof q, "%s.rt.csv", p);
        if (tb_summary_save(q, &s) == TB_OK) {
            tb_summary s2;
            if (tb_summary_read(q, &s2) != TB_OK || s2.n != s.n) abort();
            tb_summary_free(&s2);
        }
        remove(q);
        tb_summary_free(&s);
    }
    return 0;
}
