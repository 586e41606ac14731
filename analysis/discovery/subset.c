// Subset specifications (KEY=V1,V2,...) and step names, as the command line
// and tb_discover_opts give them.
#include "tailbeat/subset.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "tailbeat/effect.h"
#include "tailbeat/terms.h"
#include "names.h"

typedef enum subset_key { SK_AMP, SK_BIAS, SK_FREQ, SK_GROUP, SK_TRIAL, SK_COUNT } subset_key;
static const char *SUBSET_KEYS[SK_COUNT] = {"amp_deg", "bias_deg", "freq_hz", "group", "trial"};

// The key of "KEY=V1,V2" and where its values start; SK_COUNT when malformed.
static subset_key subset_split(const char *spec, const char **values)
{
    const char *eq = spec ? strchr(spec, '=') : NULL;
    if (!eq || !eq[1]) return SK_COUNT;
    for (int k = 0; k < SK_COUNT; k++)
        if (strlen(SUBSET_KEYS[k]) == (size_t)(eq - spec) && strncmp(spec, SUBSET_KEYS[k], (size_t)(eq - spec)) == 0) {
            *values = eq + 1;
            return (subset_key)k;
        }
    return SK_COUNT;
}

tb_status tb_subset_parse(const char *spec)
{
    const char *v;
    subset_key k = subset_split(spec, &v);
    if (k == SK_COUNT)
        return tb_fail(TB_ERR_INPUT, "subset '%s': expected KEY=V1,V2,... with KEY amp_deg, bias_deg, freq_hz, group or "
                       "trial", spec ? spec : "");
    if (k >= SK_GROUP) return TB_OK;
    for (const char *p = v; *p;) {
        char *end;
        double x = strtod(p, &end);
        if (end == p || !isfinite(x) || (*end && *end != ','))
            return tb_fail(TB_ERR_INPUT, "subset '%s': '%s' values must be numbers separated by commas", spec, SUBSET_KEYS[k]);
        p = *end ? end + 1 : end;
    }
    return TB_OK;
}

tb_status tb_step_parse(const char *step)
{
    tb_effect_id e;
    if (tb_effect_parse(step, &e) == TB_OK)
        return e == TB_EFFECT_NONE ? tb_fail(TB_ERR_INPUT, "step 'none' is no step (a listed effect or a library term EQ:TERM)")
                                   : TB_OK;
    tb_term t;
    if (tb_term_parse(step, &t) == TB_OK) return TB_OK;
    char why[256];
    snprintf(why, sizeof why, "%s", tb_last_error());
    return tb_fail(TB_ERR_INPUT, "step '%s' is neither a listed effect nor a library term: %s", step ? step : "", why);
}

bool tb_subset_match(const char *spec, const tb_trial *row)
{
    const char *v;
    subset_key k = subset_split(spec, &v);
    if (k == SK_GROUP) return dz_in_list(v, row->group);
    if (k == SK_TRIAL) return dz_in_list(v, row->id);
    if (k == SK_COUNT) return false;
    double x = k == SK_AMP ? row->amp_deg : k == SK_BIAS ? row->bias_deg : row->freq_hz;
    for (const char *p = v; *p;) {
        char *end;
        double y = strtod(p, &end);
        if (end == p) return false;
        if (fabs(x - y) <= 1e-6 * fmax(1, fabs(y))) return true;
        p = *end ? end + 1 : end;
    }
    return false;
}

bool dz_in_list(const char *list, const char *name)
{
    size_t n = strlen(name);
    for (const char *p = list; *p;) {
        const char *e = strchr(p, ',');
        size_t len = e ? (size_t)(e - p) : strlen(p);
        if (len == n && strncmp(p, name, n) == 0) return true;
        if (!e) break;
        p = e + 1;
    }
    return false;
}
