// Coefficient laws (laws.h).
#include "laws.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

static const char *const COEF_WORDS[DZ_LAW_COEFS] = {"the drag coefficient C_D", "the yaw drag coefficient K_D",
                                                     "the lift slope C_Lbeta", "the tail's depth"};
static const char *const FACTOR_WORDS[DZ_LAW_FACTORS] = {"the bias (in |bias|)", "the bias (in bias\xc2\xb2)",
                                                         "the tail-beat amplitude", "the tail-beat amplitude (in amp\xc2\xb2)",
                                                         "the tail-beat frequency"};

const char *dz_law_coef_name(int coef) { return tb_law_coef_name(coef); }

const char *dz_law_factor_name(int factor) { return tb_law_factor_name(factor); }

double dz_law_g(int factor, const tb_pattern *pat) { return tb_law_g((tb_law_factor)factor, pat); }

tb_status dz_law_parse(const char *s, int *coef, int *factor)
{
    const char *sep = strpbrk(s, ":~");
    if (sep && tb_law_lookup(s, (size_t)(sep - s), sep + 1, strlen(sep + 1), coef, factor)) return TB_OK;
    return tb_fail(TB_ERR_INPUT, "law '%s': must be COEF:FACTOR or COEF~FACTOR (its step's name) with COEF one of cd, kd, "
                                 "cl_beta, tail_depth and FACTOR one of abs(bias), bias^2, amp, amp^2, freq", s);
}

bool dz_law_is_aoa(int coef, int factor)
{
    return (coef == 0 && factor == DZ_LAW_BIAS2) || (coef == 1 && factor == DZ_LAW_ABS_BIAS);
}

int dz_law_degree(int factor) { return factor == DZ_LAW_BIAS2 || factor == DZ_LAW_AMP2 ? 2 : 1; }

bool dz_law_any(const dz_params *p)
{
    for (int i = 0; i < DZ_LAW_COEFS; i++)
        for (int f = 0; f < DZ_LAW_FACTORS; f++)
            if (p->law[i][f] != 0) return true;
    return false;
}

void dz_law_apply(const dz_params *p, const tb_pattern *pat, double *cd, double *kd, double *cl, double *tail_d)
{
    double *v[DZ_LAW_COEFS] = {cd, kd, cl, tail_d};
    for (int i = 0; i < DZ_LAW_COEFS; i++)
        for (int f = 0; f < DZ_LAW_FACTORS; f++)
            if (p->law[i][f] != 0) *v[i] += p->law[i][f] * dz_law_g(f, pat);
}

void dz_law_name(int coef, int factor, char *buf, size_t cap)
{
    snprintf(buf, cap, "%s~%s", dz_law_coef_name(coef), dz_law_factor_name(factor));
}

double dz_law_reader_value(int factor, double g, const char **unit)
{
    *unit = factor == DZ_LAW_FREQ ? "Hz" : "deg";
    switch (factor) {
    case DZ_LAW_ABS_BIAS:
    case DZ_LAW_AMP: return g * 180 / M_PI;
    case DZ_LAW_BIAS2:
    case DZ_LAW_AMP2: return sqrt(fmax(g, 0)) * 180 / M_PI;
    default: return g;
    }
}

void dz_law_meaning(int coef, int factor, double c0, double c1, double gmin, double gmax, char *buf, size_t cap)
{
    const char *unit;
    double lo = dz_law_reader_value(factor, gmin, &unit), hi = dz_law_reader_value(factor, gmax, &unit);
    double at_lo = c0 + c1 * gmin, at_hi = c0 + c1 * gmax;
    double pct = at_lo != 0 ? 100 * (at_hi - at_lo) / fabs(at_lo) : NAN;
    char a[32], b[32];
    if (factor == DZ_LAW_FREQ) {
        snprintf(a, sizeof a, "%.2g", lo);
        snprintf(b, sizeof b, "%.2g", hi);
    } else {
        snprintf(a, sizeof a, "%.0f", lo);
        snprintf(b, sizeof b, "%.0f", hi);
    }
    if (!(gmax > gmin) || !isfinite(pct)) {
        snprintf(buf, cap, "%s varies with %s", COEF_WORDS[coef < 0 || coef >= DZ_LAW_COEFS ? 0 : coef],
                 FACTOR_WORDS[factor < 0 || factor >= DZ_LAW_FACTORS ? 0 : factor]);
        return;
    }
    char p[32];
    if (fabs(pct) >= 10) snprintf(p, sizeof p, "%.0f", fabs(pct));
    else snprintf(p, sizeof p, "%.2g", fabs(pct));
    snprintf(buf, cap, "%s %s with %s, by %s %% from %s to %s %s", COEF_WORDS[coef], pct >= 0 ? "grows" : "falls",
             FACTOR_WORDS[factor], p, a, b, unit);
}
