// The paper's identification procedure on a measured summary: the
// reference pattern's C_D, C_Lbeta, K_D (Sec 3.2, and with lift (31) the
// first step of Sec 4.2), then with the lift coefficient fixed the per-bias
// C_D, K_D on the bias sweep and the adaptation law (29)-(30) through them
// (Sec 4.1, repeated in Sec 4.2): the targets of tb_identify_reference() and
// tb_identify_adapt() (identify.c), chosen from the summary's sweeps.
#include "tailbeat/identify.h"

#include <math.h>
#include <stdbool.h>
#include <string.h>

#include "tailbeat/compare.h"

tb_paper_opts tb_paper_opts_default(void)
{
    tb_paper_opts o;
    memset(&o, 0, sizeof o);
    o.step = TB_PAPER_ALL;
    o.lift = TB_LIFT_BETA;
    return o;
}

// The reference pattern's summary row: opts->pattern, else the pattern the
// sweeps share (sw).
static tb_status reference_target(const tb_summary *s, const tb_paper_opts *o, tb_sweeps *sw, tb_target_steady *t)
{
    tb_status st = tb_sweeps_find(s, sw);
    if (st) return st;
    if (o->have_pattern) {
        sw->ref_bias_deg = o->pattern[0];
        sw->ref_amp_deg = o->pattern[1];
        sw->ref_freq_hz = o->pattern[2];
    }
    for (size_t i = 0; i < s->n; i++) {
        const tb_summary_row *r = &s->rows[i];
        if (fabs(r->bias_deg - sw->ref_bias_deg) < 1e-6 && fabs(r->amp_deg - sw->ref_amp_deg) < 1e-6 &&
            fabs(r->freq_hz - sw->ref_freq_hz) < 1e-6) {
            *t = tb_target_from_summary(r);
            return TB_OK;
        }
    }
    return tb_fail(TB_ERR_INPUT, "identify: no summary row for the pattern bias %g deg, amp %g deg, %g Hz", sw->ref_bias_deg,
                   sw->ref_amp_deg, sw->ref_freq_hz);
}

// Targets of the bias sweep (at the reference amplitude and frequency).
static tb_status bias_targets(const tb_summary *s, const tb_sweeps *sw, const tb_paper_opts *o, tb_target_steady *t,
                              int *n)
{
    *n = 0;
    bool found[TB_PAPER_MAX_BIAS] = {false};
    for (size_t i = 0; i < s->n && *n < TB_PAPER_MAX_BIAS; i++) {
        const tb_summary_row *r = &s->rows[i];
        if (!(tb_sweeps_of(sw, r->bias_deg, r->amp_deg, r->freq_hz) & TB_IN_SWEEP_BIAS)) continue;
        if (!isfinite(r->radius_m) || !isfinite(r->period_s)) continue;
        bool want = o->nbias == 0;
        for (int k = 0; k < o->nbias; k++)
            if (fabs(o->biases_deg[k] - r->bias_deg) < 1e-6) want = found[k] = true;
        if (want) t[(*n)++] = tb_target_from_summary(r);
    }
    // A listed bias the sweep cannot give is an error: fitting the law to
    // the others without a word is not what was asked for.
    for (int k = 0; k < o->nbias; k++)
        if (!found[k])
            return tb_fail(TB_ERR_INPUT, "identify: --biases %g: no row of the bias sweep (amp %g deg, %g Hz) with that bias and "
                           "both radius and period", o->biases_deg[k], sw->ref_amp_deg, sw->ref_freq_hz);
    if (*n < 2) return tb_fail(TB_ERR_INPUT, "identify: %d usable biases in the bias sweep (amp %g deg, %g Hz); need 2 or more",
                               *n, sw->ref_amp_deg, sw->ref_freq_hz);
    return TB_OK;
}

tb_status tb_identify_paper(const tb_robot *robot, const tb_summary *s, const tb_paper_opts *opts,
                            tb_paper_result *res)
{
    static const char *const REF_BETA[3] = {"hydro.cd", "hydro.kd", "hydro.cl_beta"};
    static const char *const REF_BIAS[3] = {"bias_lift.cd", "bias_lift.kd", "bias_lift.cl_bias"};
    memset(res, 0, sizeof *res);
    for (int i = 0; i < 3; i++) { res->param_beta[i] = REF_BETA[i]; res->param_bias[i] = REF_BIAS[i]; }
    bool all = opts->step == TB_PAPER_ALL, ref_only = opts->step == TB_PAPER_REFERENCE;
    tb_lift_law lift = opts->lift;
    tb_robot r_beta = *robot, r_bias = *robot;
    tb_sweeps sw = {0};
    tb_target_steady ref, t[TB_PAPER_MAX_BIAS];
    int n = 0;
    tb_status st = reference_target(s, opts, &sw, &ref);
    if (st == TB_OK && !ref_only) st = bias_targets(s, &sw, opts, t, &n);
    if (st == TB_OK && (all || ref_only)) {
        // Sec 3.2 and the first step of Sec 4.2.
        res->has_fit_beta = all || lift == TB_LIFT_BETA;
        res->has_fit_bias = all || lift == TB_LIFT_BIAS;
        if (res->has_fit_beta) st = tb_identify_reference(robot, TB_LIFT_BETA, &ref, &res->fit_beta, &r_beta);
        if (st == TB_OK && res->has_fit_bias) st = tb_identify_reference(&r_beta, TB_LIFT_BIAS, &ref, &res->fit_bias, &r_bias);
        r_bias.cd = r_beta.cd; r_bias.kd_kgm2 = r_beta.kd_kgm2; r_bias.cl_beta = r_beta.cl_beta;
    }
    if (st == TB_OK && all) {
        res->has_law_beta = res->has_law_bias = true;
        st = tb_identify_adapt(&r_bias, TB_LIFT_BETA, t, (size_t)n, res->table_beta, &res->law_beta, &r_bias);
        if (st == TB_OK) st = tb_identify_adapt(&r_bias, TB_LIFT_BIAS, t, (size_t)n, res->table_bias, &res->law_bias, &r_bias);
    } else if (st == TB_OK && !ref_only) {
        bool beta = lift == TB_LIFT_BETA;
        res->has_law_beta = beta;
        res->has_law_bias = !beta;
        st = tb_identify_adapt(robot, lift, t, (size_t)n, beta ? res->table_beta : res->table_bias,
                               beta ? &res->law_beta : &res->law_bias, &r_bias);
    }
    res->ref_bias_deg = sw.ref_bias_deg;
    res->ref_amp_deg = sw.ref_amp_deg;
    res->ref_freq_hz = sw.ref_freq_hz;
    res->beta0_measured = st == TB_OK && isfinite(ref.beta0_rad);
    res->n = n;
    res->robot = ref_only && lift == TB_LIFT_BETA ? r_beta : r_bias;
    return st;
}
