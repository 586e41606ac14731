// The listed candidate effects of discovery: names and parameters as in
// docs/formats.md, their place among the fit's free parameters, start
// values, a phrase for the summary, and the design each needs to be revealed.
#include "effects.h"

#include "tailbeat/terms.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

typedef struct effect_def {
    const char *name;
    int np;
    dz_pdesc pd[TB_EFFECT_MAX_PARAMS]; // names as in formats.md; scale: a typical size
    double start[TB_EFFECT_MAX_PARAMS];
    const char *units[TB_EFFECT_MAX_PARAMS];
    const char *phrase;
} effect_def;

#define OFF(field) offsetof(dz_params, field)

static const effect_def EFFECTS[TB_EFFECT_COUNT] = {
    [TB_EFFECT_NONE] = {"none", 0, {{0}}, {0}, {0}, "nothing"},
    [TB_EFFECT_CURRENT] = {"current", 2,
                           {{"vx", OFF(fx.current_vx_mps), 0.005, -INFINITY}, {"vy", OFF(fx.current_vy_mps), 0.005, -INFINITY}},
                           {0, 0}, {"m/s", "m/s"}, "a uniform water current"},
    [TB_EFFECT_SERVO_LAG] = {"servo_lag", 1, {{"tau", OFF(fx.servo_tau_s), 0.05, 0.005}}, {0.05}, {"s"},
                             "a first-order servo lag"},
    [TB_EFFECT_BIAS_OFFSET] = {"bias_offset", 1, {{"delta", OFF(fx.bias_offset_rad), 0.05, -INFINITY}}, {0}, {"rad"},
                               "a servo zero offset"},
    [TB_EFFECT_AOA_DRAG] = {"aoa_drag", 2,
                            {{"cd1", OFF(fx.aoa_cd1), 0.2, -INFINITY}, {"kd1", OFF(fx.aoa_kd1_kgm2), 2e-4, -INFINITY}},
                            {0, 0}, {"1/rad^2", "kg m^2/rad"}, "drag growing with the bias"},
    [TB_EFFECT_LINEAR_DRAG] = {"linear_drag", 1, {{"b", OFF(fx.linear_drag_nspm), 0.01, 0}}, {0.002}, {"N s/m"},
                               "added linear surge damping"},
    [TB_EFFECT_TAIL_FLEX] = {"tail_flex", 2,
                             {{"gain", OFF(fx.flex_gain), 0.1, 0.2}, {"lag", OFF(fx.flex_lag_rad), 0.3, -INFINITY}},
                             {1, 0}, {"", "rad"}, "a flexible tail (amplitude gain and phase lag)"},
    [TB_EFFECT_TIMEBASE] = {"timebase", 1, {{"scale", OFF(fx.timebase_scale), 0.01, 0.5}}, {1}, {""},
                            "a clock running at the wrong rate"},
};

static const dz_pdesc BASE_PD[TB_BASE_NPARAMS] = {
    {"cd", OFF(cd), 0.05, 1e-3, false},
    {"kd", OFF(kd), 3e-4, 1e-6, false},
    {"cl_beta", OFF(cl), 1.0, 0, false},
    {"tail_depth", OFF(tail_d), 0.005, 1e-3, false},
};

static bool valid(tb_effect_id e) { return e >= 0 && e < TB_EFFECT_COUNT; }

static double *field(dz_params *p, const dz_pdesc *d) { return (double *)((char *)p + d->off); }

// --- public names and parameter mapping ---------------------------------------------

const char *tb_effect_name(tb_effect_id e) { return valid(e) ? EFFECTS[e].name : "?"; }

tb_status tb_effect_parse(const char *name, tb_effect_id *out)
{
    for (int e = 0; e < TB_EFFECT_COUNT; e++)
        if (name && strcmp(name, EFFECTS[e].name) == 0) {
            *out = (tb_effect_id)e;
            return TB_OK;
        }
    return tb_fail(TB_ERR_INPUT, "unknown effect '%s' (none, current, servo_lag, bias_offset, aoa_drag, linear_drag, "
                                 "tail_flex, timebase)", name ? name : "");
}

int tb_effect_nparams(tb_effect_id e) { return valid(e) ? EFFECTS[e].np : 0; }

const char *tb_effect_param_name(tb_effect_id e, int i)
{
    return valid(e) && i >= 0 && i < EFFECTS[e].np ? EFFECTS[e].pd[i].name : "?";
}

void tb_effect_set(tb_effect_id e, const double *params, tb_effects *fx)
{
    dz_params p = {0};
    p.fx = *fx;
    for (int i = 0; i < tb_effect_nparams(e); i++) *field(&p, &EFFECTS[e].pd[i]) = params[i];
    *fx = p.fx;
}

void tb_effect_get(tb_effect_id e, const tb_effects *fx, double *params)
{
    dz_params p = {0};
    p.fx = *fx;
    for (int i = 0; i < tb_effect_nparams(e); i++) params[i] = *field(&p, &EFFECTS[e].pd[i]);
}

// --- free parameters of the fit ----------------------------------------------------

const dz_pdesc *dz_base_pdesc(int i) { return &BASE_PD[i]; }

const dz_pdesc *dz_effect_pdesc(tb_effect_id e, int i) { return &EFFECTS[e].pd[i]; }

void dz_desc_add_base(int nbase, dz_pdesc *d, int *np)
{
    for (int i = 0; i < nbase && *np < DZ_MAXP; i++) d[(*np)++] = BASE_PD[i];
}

void dz_desc_add_effect(tb_effect_id e, dz_pdesc *d, int *np)
{
    for (int i = 0; i < tb_effect_nparams(e) && *np < DZ_MAXP; i++) d[(*np)++] = EFFECTS[e].pd[i];
}

void dz_effect_start(tb_effect_id e, dz_params *p)
{
    for (int i = 0; i < tb_effect_nparams(e); i++) *field(p, &EFFECTS[e].pd[i]) = EFFECTS[e].start[i];
}

double dz_effect_off_value(tb_effect_id e, int i)
{
    dz_params none = {.fx = tb_effects_none()};
    return *field(&none, &EFFECTS[e].pd[i]);
}

void dz_effect_off(tb_effect_id e, dz_params *p)
{
    for (int i = 0; i < tb_effect_nparams(e); i++) *field(p, &EFFECTS[e].pd[i]) = dz_effect_off_value(e, i);
}

bool dz_param_confounded(double value, double se, double vif, double off_value, double vif_max)
{
    if (vif < vif_max) return false;
    if (!(vif < 100 * vif_max) || !(se > 0)) return true;
    return !(fabs(value - off_value) > 5 * se);
}

bool dz_effect_is_term(tb_effect_id e, const tb_term *t)
{
    tb_term u;
    return e == TB_EFFECT_LINEAR_DRAG && tb_term_parse("surge:u", &u) == TB_OK && tb_term_same(t, &u);
}

bool dz_effect_can_hold_last(tb_effect_id e) { return e == TB_EFFECT_AOA_DRAG || e == TB_EFFECT_TAIL_FLEX; }

void dz_effect_hold_last(tb_effect_id e, dz_params *p)
{
    int last = tb_effect_nparams(e) - 1;
    if (last >= 0) *field(p, &EFFECTS[e].pd[last]) = dz_effect_off_value(e, last);
}

void dz_base_values(const dz_params *p, double v[TB_BASE_NPARAMS])
{
    v[0] = p->cd;
    v[1] = p->kd;
    v[2] = p->cl;
    v[3] = p->tail_d;
}

const char *dz_effect_phrase(tb_effect_id e) { return valid(e) ? EFFECTS[e].phrase : "nothing"; }

// --- physical ranges ---------------------------------------------------------------

// The range each listed effect's parameters can have on a real robot (as in
// docs/formats.md). An effect fitted outside it, or onto its edge, is some
// other force that the effect's shape happens to mimic: it is not named.
typedef struct phys_range {
    double lo, hi;
    const char *what;
} phys_range;

static const phys_range RANGES[TB_EFFECT_COUNT][TB_EFFECT_MAX_PARAMS] = {
    [TB_EFFECT_SERVO_LAG] = {{0.005, 0.5, "a servo's lag of 5 ms to 0.5 s"}},
    [TB_EFFECT_BIAS_OFFSET] = {{-0.35, 0.35, "a servo zero offset within +-20 deg"}},
    [TB_EFFECT_LINEAR_DRAG] = {{0, 1, "a damping (positive)"}},
    [TB_EFFECT_TAIL_FLEX] = {{0.3, 1.3, "a flexible tail's amplitude gain of 0.3 to 1.3"},
                             {-0.3, M_PI / 2, "a flexible tail's phase lag of at most 90 deg"}},
    [TB_EFFECT_TIMEBASE] = {{0.9, 1.1, "a clock within 10 %"}},
};

bool dz_effect_range(tb_effect_id e, int i, double *lo, double *hi)
{
    if (!valid(e) || i < 0 || i >= tb_effect_nparams(e) || !RANGES[e][i].what) return false;
    *lo = RANGES[e][i].lo;
    *hi = RANGES[e][i].hi;
    return true;
}

bool dz_effect_physical(tb_effect_id e, const dz_params *p, const dz_phys_context *ctx, char *why, size_t cap)
{
    why[0] = '\0';
    if (!valid(e)) return true;
    if (e == TB_EFFECT_CURRENT) {
        double c = hypot(p->fx.current_vx_mps, p->fx.current_vy_mps);
        if (ctx && ctx->speed_mps > 0 && !(c < ctx->speed_mps)) {
            snprintf(why, cap, "a current of %.3g mm/s is not slower than the robot's typical speed (%.3g mm/s)",
                     c * 1e3, ctx->speed_mps * 1e3);
            return false;
        }
        return true;
    }
    if (e == TB_EFFECT_AOA_DRAG) { // the adapted coefficients (29)-(30) stay positive over the campaign's biases
        double a = ctx ? ctx->bias_max_rad : 0;
        double cd = p->cd + p->fx.aoa_cd1 * a * a, kd = p->kd + p->fx.aoa_kd1_kgm2 * a;
        if (!(cd > 0) || !(kd > 0)) {
            snprintf(why, cap, "the drag it adapts turns negative at a bias of %.0f deg (C_D %.3g, K_D %.3g)",
                     a * 180 / M_PI, cd, kd);
            return false;
        }
        return true;
    }
    for (int i = 0; i < tb_effect_nparams(e); i++) {
        const phys_range *r = &RANGES[e][i];
        if (!r->what) continue;
        double v = *field((dz_params *)p, &EFFECTS[e].pd[i]);
        double edge = 1e-6 * fmax(1, fabs(v));
        if (!(v > r->lo + edge && v < r->hi - edge)) {
            snprintf(why, cap, "%s = %.4g %s is %s %s", EFFECTS[e].pd[i].name, v, EFFECTS[e].units[i],
                     v >= r->lo - edge && v <= r->hi + edge ? "on the edge of" : "outside", r->what);
            return false;
        }
    }
    return true;
}

// --- what a design can reveal ----------------------------------------------------

// Counts of turning directions and distinct |bias| values, and the largest amplitude.
typedef struct design_summary {
    int pos, neg, zero, nabs;
    double amp_max_rad;
} design_summary;

static design_summary summarise_design(const dz_campaign *c, const int *idx, int nidx)
{
    design_summary s = {0};
    double absb[512];
    for (int i = 0; i < nidx; i++) {
        const tb_pattern *p = &c->tr[idx[i]].pat;
        double b = p->bias_rad * 180 / M_PI;
        if (fabs(b) < 1e-9) s.zero++;
        else if (b > 0) s.pos++;
        else s.neg++;
        double ab = round(fabs(b) * 10) / 10;
        bool seen = false;
        for (int k = 0; k < s.nabs; k++) seen |= absb[k] == ab;
        if (!seen && s.nabs < 512) absb[s.nabs++] = ab;
        if (p->amp_rad > s.amp_max_rad) s.amp_max_rad = p->amp_rad;
    }
    return s;
}

bool dz_effect_identifiable(const dz_campaign *c, const int *idx, int nidx, tb_effect_id e, char *why, size_t cap)
{
    design_summary s = summarise_design(c, idx, nidx);
    switch (e) {
    case TB_EFFECT_BIAS_OFFSET:
        if (s.zero == 0 && (s.pos == 0 || s.neg == 0)) {
            snprintf(why, cap, "every training trial turns the same way (all biases %s) and none swims forward: a servo "
                     "zero offset then only shifts every bias, which the fitted drag and lift coefficients absorb; "
                     "add turns the other way or forward swimming", s.pos ? "positive" : "negative");
            return false;
        }
        break;
    case TB_EFFECT_AOA_DRAG:
        if (s.nabs < 2) {
            snprintf(why, cap, "all training trials have the same |bias|: bias-dependent drag is then a constant change of "
                     "C_D and K_D; add other biases");
            return false;
        }
        break;
    case TB_EFFECT_SERVO_LAG:
    case TB_EFFECT_TAIL_FLEX:
        if (!(s.amp_max_rad > 0)) {
            snprintf(why, cap, "no training trial beats its tail (all amplitudes 0)");
            return false;
        }
        break;
    default: break;
    }
    why[0] = '\0';
    return true;
}
