// Model discovery: fit the base model and each candidate effect to a
// campaign's trajectories, score them on training (AICc, BIC, nested F test
// with the effective sample size) and on held-out trials, and name the effect
// that the data support (tailbeat discover; shared/formats.md).
#include "tailbeat/discover.h"

#include <gsl/gsl_cdf.h>
#include <gsl/gsl_errno.h>
#include <math.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "discover_int.h"
#include "edmd.h"
#include "json.h"
#include "outfile.h"
#include "tailbeat/batch.h"
#include "tailbeat/traj.h"
#include "gsl_policy.h"

// --- effect table ---------------------------------------------------------------

typedef struct effect_def {
    const char *name;
    int np;
    dz_pdesc pd[TB_EFFECT_MAX_PARAMS]; // names as in formats.md; scale: a typical size
    double start[TB_EFFECT_MAX_PARAMS];
    const char *units[TB_EFFECT_MAX_PARAMS];
} effect_def;

#define OFF(field) offsetof(dz_params, field)

static const effect_def EFFECTS[TB_EFFECT_COUNT] = {
    [TB_EFFECT_NONE] = {"none", 0, {{0}}, {0}, {0}},
    [TB_EFFECT_CURRENT] = {"current", 2,
                           {{"vx", OFF(fx.current_vx_mps), 0.005, -INFINITY}, {"vy", OFF(fx.current_vy_mps), 0.005, -INFINITY}},
                           {0, 0}, {"m/s", "m/s"}},
    [TB_EFFECT_SERVO_LAG] = {"servo_lag", 1, {{"tau", OFF(fx.servo_tau_s), 0.05, 0.005}}, {0.05}, {"s"}},
    [TB_EFFECT_BIAS_OFFSET] = {"bias_offset", 1, {{"delta", OFF(fx.bias_offset_rad), 0.05, -INFINITY}}, {0}, {"rad"}},
    [TB_EFFECT_AOA_DRAG] = {"aoa_drag", 2,
                            {{"cd1", OFF(fx.aoa_cd1), 0.2, -INFINITY}, {"kd1", OFF(fx.aoa_kd1_kgm2), 2e-4, -INFINITY}},
                            {0, 0}, {"1/rad^2", "kg m^2/rad"}},
    [TB_EFFECT_LINEAR_DRAG] = {"linear_drag", 1, {{"b", OFF(fx.linear_drag_nspm), 0.01, 0}}, {0.002}, {"N s/m"}},
    [TB_EFFECT_TAIL_FLEX] = {"tail_flex", 2,
                             {{"gain", OFF(fx.flex_gain), 0.1, 0.2}, {"lag", OFF(fx.flex_lag_rad), 0.3, -INFINITY}},
                             {1, 0}, {"", "rad"}},
    [TB_EFFECT_TIMEBASE] = {"timebase", 1, {{"scale", OFF(fx.timebase_scale), 0.01, 0.5}}, {1}, {""}},
};

static const dz_pdesc BASE_PD[TB_BASE_NPARAMS] = {
    {"cd", OFF(cd), 0.05, 1e-3},
    {"kd", OFF(kd), 3e-4, 1e-6},
    {"cl_beta", OFF(cl), 1.0, 0},
    {"tail_depth", OFF(tail_d), 0.005, 1e-3},
};

const char *tb_effect_name(tb_effect_id e) { return e >= 0 && e < TB_EFFECT_COUNT ? EFFECTS[e].name : "?"; }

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

int tb_effect_nparams(tb_effect_id e) { return e >= 0 && e < TB_EFFECT_COUNT ? EFFECTS[e].np : 0; }

const char *tb_effect_param_name(tb_effect_id e, int i)
{
    return e >= 0 && e < TB_EFFECT_COUNT && i >= 0 && i < EFFECTS[e].np ? EFFECTS[e].pd[i].name : "?";
}

void tb_effect_set(tb_effect_id e, const double *params, tb_effects *fx)
{
    dz_params p = {0};
    p.fx = *fx;
    for (int i = 0; i < tb_effect_nparams(e); i++) *(double *)((char *)&p + EFFECTS[e].pd[i].off) = params[i];
    *fx = p.fx;
}

void tb_effect_get(tb_effect_id e, const tb_effects *fx, double *params)
{
    dz_params p = {0};
    p.fx = *fx;
    for (int i = 0; i < tb_effect_nparams(e); i++) params[i] = *(const double *)((const char *)&p + EFFECTS[e].pd[i].off);
}

tb_discover_opts tb_discover_opts_default(void)
{
    tb_discover_opts o;
    memset(&o, 0, sizeof o);
    o.robot = tb_robot_default();
    o.fit_base = true;
    o.holdout = TB_HOLDOUT_REP;
    o.alpha = 0.01;
    o.min_gain_pct = 1;
    o.daicc_indist = 6;
    o.vif_max = 1e3;
    o.threads = 2;
    o.max_iter = 40;
    o.rtol = 1e-6;
    o.max_duration_s = 60;
    o.effects_mask = ~0u;
    return o;
}

void tb_discovery_free(tb_discovery *d)
{
    if (!d) return;
    free(d->trials);
    d->trials = NULL;
}

static double now_s(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

// --- loading ----------------------------------------------------------------------

static void campaign_free(dz_campaign *c)
{
    for (int i = 0; i < c->n; i++) {
        free(c->tr[i].t);
        free(c->tr[i].x);
        free(c->tr[i].y);
        free(c->tr[i].psi);
    }
    free(c->tr);
    memset(c, 0, sizeof *c);
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

static tb_status load_trial(const tb_trial *row, int index, double max_dur, dz_trial *t)
{
    memset(t, 0, sizeof *t);
    t->index = index;
    if (row->is_video)
        return tb_fail(TB_ERR_INPUT, "trial '%s': source '%s' is a video; track it first (tailbeat track) and list the "
                                     "trajectory CSV", row->id, row->source);
    tb_traj tr;
    tb_status st = tb_trial_read_traj(row, &tr); // with the row's calibration, if any
    if (st) {
        tb_error_prefix(row->id);
        return st;
    }
    t->pat = tb_pattern_deg(row->bias_deg, row->amp_deg, row->freq_hz);
    t->pat.phase_rad = row->phase_deg * M_PI / 180;
    const double *T = tr.col[TB_COL_T], *psi = tr.col[TB_COL_PSI];
    t->t = malloc(tr.n * sizeof(double));
    t->x = malloc(tr.n * sizeof(double));
    t->y = malloc(tr.n * sizeof(double));
    if (psi) t->psi = malloc(tr.n * sizeof(double));
    if (!t->t || !t->x || !t->y || (psi && !t->psi)) {
        tb_traj_free(&tr);
        return tb_fail(TB_ERR_NOMEM, "trial '%s': out of memory", row->id);
    }
    bool first = true;
    for (size_t k = 0; k < tr.n; k++) {
        double tt = T[k] - row->t_start_s;
        if (tt < -1e-6 || tt > max_dur || !tb_traj_valid(&tr, k)) continue;
        if (tt < 0) tt = 0; // t_start printed with fewer digits than the samples
        if (psi && !isfinite(psi[k])) continue;
        if (first) {
            // Measured body velocities at the start, when the file has them.
            const double *u = tr.col[TB_COL_U], *v = tr.col[TB_COL_V], *r = tr.col[TB_COL_R];
            if (u && v && r && isfinite(u[k]) && isfinite(v[k]) && isfinite(r[k])) {
                t->uvr0[0] = u[k];
                t->uvr0[1] = v[k];
                t->uvr0[2] = r[k];
            }
            first = false;
        }
        t->t[t->n] = tt;
        t->x[t->n] = tr.col[TB_COL_X][k];
        t->y[t->n] = tr.col[TB_COL_Y][k];
        if (psi) t->psi[t->n] = psi[k];
        t->n++;
    }
    tb_traj_free(&tr);
    if (t->n < 30)
        return tb_fail(TB_ERR_INPUT, "trial '%s' (%s): only %zu valid samples after t_start = %g s (need 30)", row->id,
                       row->source, t->n, row->t_start_s);
    if (psi) { // unwrap the measured heading
        for (size_t k = 1; k < t->n; k++) {
            double d = t->psi[k] - t->psi[k - 1];
            t->psi[k] -= 2 * M_PI * round(d / (2 * M_PI));
        }
    }
    // Median sampling rate.
    size_t m = t->n - 1;
    double *dt = malloc(m * sizeof *dt);
    if (!dt) return tb_fail(TB_ERR_NOMEM, "trial '%s': out of memory", row->id);
    for (size_t k = 0; k < m; k++) dt[k] = t->t[k + 1] - t->t[k];
    qsort(dt, m, sizeof *dt, cmp_double);
    t->fs_hz = 1.0 / dt[m / 2];
    free(dt);
    return TB_OK;
}

static bool in_list(const char *list, const char *name)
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

// --- helpers ------------------------------------------------------------------------

// Measurement noise per coordinate from second differences of consecutive
// samples: var(x[k+1] - 2 x[k] + x[k-1]) = 6 sigma^2 for white noise (the
// motion's own curvature at 30 Hz is far below a millimetre).
static double noise_floor(const dz_campaign *c)
{
    double s = 0;
    size_t n = 0;
    for (int i = 0; i < c->n; i++) {
        const dz_trial *t = &c->tr[i];
        double dt = 1.0 / t->fs_hz;
        for (size_t k = 1; k + 1 < t->n; k++) {
            if (fabs(t->t[k] - t->t[k - 1] - dt) > 0.25 * dt || fabs(t->t[k + 1] - t->t[k] - dt) > 0.25 * dt) continue;
            double ax = t->x[k + 1] - 2 * t->x[k] + t->x[k - 1], ay = t->y[k + 1] - 2 * t->y[k] + t->y[k - 1];
            s += ax * ax + ay * ay;
            n += 2;
        }
    }
    return n ? sqrt(s / (6.0 * (double)n)) : NAN;
}

// Design-level identifiability: what the campaign's training trials cannot
// reveal whatever the data quality.
static bool structurally_identifiable(const dz_campaign *c, const int *idx, int nidx, tb_effect_id e, char *why, size_t cap)
{
    int pos = 0, neg = 0, zero = 0;
    double absb[512];
    int nab = 0;
    double amp_max = 0;
    for (int i = 0; i < nidx; i++) {
        const tb_pattern *p = &c->tr[idx[i]].pat;
        double b = p->bias_rad * 180 / M_PI;
        if (fabs(b) < 1e-9) zero++;
        else if (b > 0) pos++;
        else neg++;
        double ab = round(fabs(b) * 10) / 10;
        bool seen = false;
        for (int k = 0; k < nab; k++) seen |= absb[k] == ab;
        if (!seen && nab < 512) absb[nab++] = ab;
        if (p->amp_rad > amp_max) amp_max = p->amp_rad;
    }
    switch (e) {
    case TB_EFFECT_BIAS_OFFSET:
        if (zero == 0 && (pos == 0 || neg == 0)) {
            snprintf(why, cap, "every training trial turns the same way (all biases %s) and none swims forward: a servo "
                     "zero offset then only shifts every bias, which the fitted drag and lift coefficients absorb; "
                     "add turns the other way or forward swimming", pos ? "positive" : "negative");
            return false;
        }
        break;
    case TB_EFFECT_AOA_DRAG:
        if (nab < 2) {
            snprintf(why, cap, "all training trials have the same |bias|: bias-dependent drag is then a constant change of "
                     "C_D and K_D; add other biases");
            return false;
        }
        break;
    case TB_EFFECT_SERVO_LAG:
    case TB_EFFECT_TAIL_FLEX:
        if (!(amp_max > 0)) {
            snprintf(why, cap, "no training trial beats its tail (all amplitudes 0)");
            return false;
        }
        break;
    default: break;
    }
    why[0] = '\0';
    return true;
}

static void desc_for(tb_effect_id e, int nbase, dz_pdesc *d, int *np)
{
    int n = 0;
    for (int i = 0; i < nbase; i++) d[n++] = BASE_PD[i];
    for (int i = 0; i < EFFECTS[e].np; i++) d[n++] = EFFECTS[e].pd[i];
    *np = n;
}

static void start_params(const dz_params *base, tb_effect_id e, dz_params *p)
{
    *p = *base;
    for (int i = 0; i < EFFECTS[e].np; i++) *(double *)((char *)p + EFFECTS[e].pd[i].off) = EFFECTS[e].start[i];
}

static bool near_nominal(const dz_params *a, const dz_params *b)
{
    return fabs(a->cd / b->cd - 1) < 0.05 && fabs(a->kd / b->kd - 1) < 0.05 && fabs(a->cl / b->cl - 1) < 0.05 &&
           fabs(a->tail_d / b->tail_d - 1) < 0.05;
}

// Sum of squared 2-D errors of p on the held-out trials `idx`.
static int heldout_ss(dz_campaign *c, const int *idx, int nidx, const dz_params *p, double *ss, size_t *n)
{
    *ss = 0;
    *n = 0;
    if (nidx == 0) return TB_OK;
    return dz_score(c, idx, nidx, p, ss, n, NULL);
}

// --- discovery ----------------------------------------------------------------------

tb_status tb_discover(const tb_manifest *man, const tb_discover_opts *opts, tb_discovery *out)
{
    const double t0 = now_s();
    tb_discover_opts o = opts ? *opts : tb_discover_opts_default();
    memset(out, 0, sizeof *out);
    tb_gsl_errors_as_values();
    dz_campaign c;
    memset(&c, 0, sizeof c);
    int *train = NULL, *test = NULL;
    dz_params fitted[TB_EFFECT_COUNT];
    tb_status st = TB_OK;
    if (!man || man->n == 0) {
        st = tb_fail(TB_ERR_INPUT, "discover: the manifest has no usable trials");
        goto done;
    }
    if ((st = tb_robot_validate(&o.robot, "discover: robot"))) goto done;
    c.robot = o.robot;
    c.rtol = o.rtol > 0 ? o.rtol : 1e-7;
    c.threads = o.threads;
    c.n = (int)man->n;
    c.tr = calloc(man->n, sizeof *c.tr);
    train = malloc(man->n * sizeof *train);
    test = malloc(man->n * sizeof *test);
    out->trials = calloc(man->n, sizeof *out->trials);
    if (!c.tr || !train || !test || !out->trials) {
        st = tb_fail(TB_ERR_NOMEM, "discover: out of memory");
        goto done;
    }
    for (size_t i = 0; i < man->n && st == TB_OK; i++) {
        st = load_trial(&man->trials[i], (int)i, o.max_duration_s, &c.tr[i]);
        if (st == TB_OK && c.tr[i].n > c.nmax) c.nmax = c.tr[i].n;
    }
    if (st) goto done;
    // Groups (patterns) and the held-out trials.
    for (int i = 0; i < c.n; i++) {
        c.tr[i].group = -1;
        for (int k = 0; k < i; k++)
            if (strcmp(man->trials[k].group, man->trials[i].group) == 0) { c.tr[i].group = c.tr[k].group; break; }
        if (c.tr[i].group < 0) c.tr[i].group = c.ngroups++;
    }
    tb_holdout_mode mode = o.holdout;
    if (mode == TB_HOLDOUT_REP) {
        int held = 0;
        for (int g = 0; g < c.ngroups; g++) {
            int cnt = 0, last = -1;
            for (int i = 0; i < c.n; i++) if (c.tr[i].group == g) { cnt++; last = i; }
            if (cnt >= 2) { c.tr[last].heldout = true; held++; }
        }
        if (held == 0) mode = TB_HOLDOUT_PATTERN; // no repetitions: leave one pattern out instead
        else snprintf(out->holdout_desc, sizeof out->holdout_desc,
                      "the last repetition of each of %d patterns with repetitions (%d trials held out)", held, held);
    }
    if (mode == TB_HOLDOUT_SPLIT) {
        // Every listed name must be a trial or a group: a typo would silently
        // move a trial meant for the test set into the training set.
        for (const char *p = o.split; *p;) {
            const char *e = strchr(p, ',');
            size_t len = e ? (size_t)(e - p) : strlen(p);
            char name[256];
            snprintf(name, sizeof name, "%.*s", (int)(len < sizeof name ? len : sizeof name - 1), p);
            bool known = false;
            for (int i = 0; i < c.n && !known; i++)
                known = strcmp(man->trials[i].id, name) == 0 || strcmp(man->trials[i].group, name) == 0;
            if (!known) {
                st = tb_fail(TB_ERR_INPUT, "discover: --holdout split: '%s' is no usable trial id or group of %s", name, man->path);
                goto done;
            }
            if (!e) break;
            p = e + 1;
        }
        int held = 0;
        for (int i = 0; i < c.n; i++) {
            c.tr[i].heldout = in_list(o.split, man->trials[i].id) || in_list(o.split, man->trials[i].group);
            held += c.tr[i].heldout;
        }
        if (held == 0 || held == c.n) {
            st = tb_fail(TB_ERR_INPUT, "discover: --holdout split=%s selects %s of the %d trials (names are trial ids or "
                         "groups)", o.split, held ? "all" : "none", c.n);
            goto done;
        }
        snprintf(out->holdout_desc, sizeof out->holdout_desc, "declared split: %d trials held out (%.120s)", held, o.split);
    }
    if (mode == TB_HOLDOUT_PATTERN) {
        if (c.ngroups < 2) {
            st = tb_fail(TB_ERR_INPUT, "discover: one pattern without repetitions leaves nothing to hold out");
            goto done;
        }
        for (int i = 0; i < c.n; i++) c.tr[i].heldout = false;
        snprintf(out->holdout_desc, sizeof out->holdout_desc, "leave one pattern out (%d refits per candidate)", c.ngroups);
    }
    int ntrain = 0, ntest = 0;
    for (int i = 0; i < c.n; i++) {
        if (c.tr[i].heldout) test[ntest++] = i;
        else train[ntrain++] = i;
    }
    out->n_trials = c.n;
    out->n_train = ntrain;
    out->n_heldout = mode == TB_HOLDOUT_PATTERN ? c.n : ntest;
    out->noise_m = noise_floor(&c);
    snprintf(out->metric, sizeof out->metric,
             "RMS 2-D position error (m) over every sample of the held-out trials, after aligning each trial's start "
             "position and heading (rigid fit); models fitted on the training trials only");

    // Base model.
    dz_params base = {.cd = o.robot.cd, .kd = o.robot.kd_kgm2, .cl = o.robot.cl_beta, .tail_d = o.robot.tail_depth_m,
                      .fx = tb_effects_none()};
    const dz_params nominal = base;
    const int nb = o.fit_base ? (o.fit_tail_depth ? 4 : 3) : 0; // fitted base parameters
    dz_pdesc d[DZ_MAXP];
    int np;
    tb_candidate *cb = &out->cand[TB_EFFECT_NONE];
    cb->effect = TB_EFFECT_NONE;
    cb->identifiable = true;
    if (o.fit_base) {
        desc_for(TB_EFFECT_NONE, nb, d, &np);
        dz_fit_result fr;
        if ((st = dz_fit(&c, train, ntrain, &base, np, d, o.max_iter, &fr))) goto done;
        for (int i = 0; i < TB_BASE_NPARAMS; i++) {
            cb->base[i] = i == 0 ? base.cd : i == 1 ? base.kd : i == 2 ? base.cl : base.tail_d;
            cb->base_se[i] = i < nb ? fr.se[i] : 0;
        }
        cb->rss_m2 = fr.rss;
        cb->rho1 = fr.rho1;
        cb->n_eff = fr.n_eff;
        cb->iterations = fr.iterations;
        out->n_obs = fr.nobs;
        snprintf(out->base_desc, sizeof out->base_desc,
                 "paper model (13)-(24), constant drag, lift (20); C_D, K_D, C_Lbeta%s fitted to the training trials",
                 nb == 4 ? " and the tail depth (the robot's masses are unknown)" : "");
    } else {
        size_t ns;
        if ((st = dz_score(&c, train, ntrain, &base, &cb->rss_m2, &ns, &cb->rho1))) goto done;
        out->n_obs = 2 * ns;
        cb->n_eff = dz_n_eff(out->n_obs, cb->rho1, 3 * ntrain);
        cb->base[0] = base.cd; cb->base[1] = base.kd; cb->base[2] = base.cl; cb->base[3] = base.tail_d;
        for (int i = 0; i < TB_BASE_NPARAMS; i++) cb->base_se[i] = 0;
        snprintf(out->base_desc, sizeof out->base_desc, "paper model (13)-(24) with the robot's coefficients (not refitted)");
    }
    cb->fitted = true;
    cb->k = nb + 1;
    fitted[TB_EFFECT_NONE] = base;
    if (o.verbose)
        fprintf(stderr, "discover: base model: RMS %.2f mm (noise %.2f mm), C_D %.4g K_D %.4g C_Lb %.4g (%.1f s)\n",
                1e3 * sqrt(cb->rss_m2 / (double)out->n_obs), 1e3 * out->noise_m, base.cd, base.kd, base.cl, now_s() - t0);

    // Candidates.
    int nfit = 0;
    for (int e = 1; e < TB_EFFECT_COUNT; e++) {
        tb_candidate *ca = &out->cand[e];
        ca->effect = (tb_effect_id)e;
        ca->np = EFFECTS[e].np;
        ca->f_stat = ca->p_value = ca->lr_p_value = NAN;
        ca->aicc = ca->bic = ca->heldout_rms_m = ca->reduction_pct = NAN;
        if (!(o.effects_mask & (1u << e))) {
            snprintf(ca->reason, sizeof ca->reason, "not tried (excluded by the options)");
            ca->identifiable = true;
            continue;
        }
        ca->identifiable = structurally_identifiable(&c, train, ntrain, (tb_effect_id)e, ca->reason, sizeof ca->reason);
        if (!ca->identifiable) continue;
        // Two starts: from the fitted base model, and from the robot's own
        // coefficients (the base fit may have bent its coefficients to mimic
        // the effect, a poor start for the extended model).
        dz_params p;
        start_params(&base, (tb_effect_id)e, &p);
        desc_for((tb_effect_id)e, nb, d, &np);
        dz_fit_result fr;
        if ((st = dz_fit(&c, train, ntrain, &p, np, d, o.max_iter, &fr))) goto done;
        // A fit already at the measurement noise needs no second start.
        bool at_noise = fr.rss / (double)fr.nobs < pow(1.05 * out->noise_m, 2);
        if (o.fit_base && !near_nominal(&base, &nominal) && !at_noise) {
            // A few iterations show whether this start leads anywhere better;
            // only then is it carried to convergence.
            dz_params p2;
            dz_fit_result fr2;
            start_params(&nominal, (tb_effect_id)e, &p2);
            if ((st = dz_fit(&c, train, ntrain, &p2, np, d, 5, &fr2))) goto done;
            if (fr2.rss < 0.97 * fr.rss && (st = dz_fit(&c, train, ntrain, &p2, np, d, o.max_iter, &fr2))) goto done;
            if (fr2.rss < fr.rss) {
                p = p2;
                fr = fr2;
            }
        }
        for (int i = 0; i < TB_BASE_NPARAMS; i++) {
            ca->base[i] = i == 0 ? p.cd : i == 1 ? p.kd : i == 2 ? p.cl : p.tail_d;
            ca->base_se[i] = i < nb ? fr.se[i] : 0;
        }
        for (int i = 0; i < ca->np; i++) {
            ca->params[i] = fr.value[nb + i];
            ca->params_se[i] = fr.se[nb + i];
            ca->vif[i] = fr.vif[nb + i];
        }
        ca->rss_m2 = fr.rss;
        ca->rho1 = fr.rho1;
        ca->n_eff = fr.n_eff;
        ca->iterations = fr.iterations;
        ca->k = np + 1;
        ca->fitted = true;
        fitted[e] = p;
        nfit++;
        for (int i = 0; i < ca->np; i++)
            if (!(ca->vif[i] < o.vif_max)) {
                ca->identifiable = false;
                snprintf(ca->reason, sizeof ca->reason,
                         "parameter %s is confounded with the other fitted parameters (variance inflation %.3g): the "
                         "campaign cannot separate it", EFFECTS[e].pd[i].name, ca->vif[i]);
            }
        if (o.verbose)
            fprintf(stderr, "discover: %-12s RMS %.3f mm, %s = %.4g (%d iterations, %ld simulations, %.1f s)\n",
                    EFFECTS[e].name, 1e3 * sqrt(fr.rss / (double)fr.nobs), EFFECTS[e].pd[0].name, ca->params[0],
                    fr.iterations, c.nsim, now_s() - t0);
    }

    // Held-out errors.
    if (mode == TB_HOLDOUT_PATTERN) {
        double ss[TB_EFFECT_COUNT] = {0};
        size_t nn[TB_EFFECT_COUNT] = {0};
        for (int g = 0; g < c.ngroups && st == TB_OK; g++) {
            int ntr = 0, nte = 0;
            for (int i = 0; i < c.n; i++) {
                if (c.tr[i].group == g) test[nte++] = i;
                else train[ntr++] = i;
            }
            for (int e = 0; e < TB_EFFECT_COUNT && st == TB_OK; e++) {
                if (!out->cand[e].fitted) continue;
                dz_params p = fitted[e];
                desc_for((tb_effect_id)e, nb, d, &np);
                if (np > 0) {
                    dz_fit_result fr;
                    if ((st = dz_fit(&c, train, ntr, &p, np, d, o.max_iter / 3 + 3, &fr))) break;
                }
                double s;
                size_t n;
                st = heldout_ss(&c, test, nte, &p, &s, &n);
                ss[e] += s;
                nn[e] += n;
            }
        }
        if (st) goto done;
        for (int e = 0; e < TB_EFFECT_COUNT; e++)
            if (out->cand[e].fitted) out->cand[e].heldout_rms_m = sqrt(ss[e] / (double)nn[e]);
        // Restore the index lists (all trials train).
        ntrain = c.n;
        for (int i = 0; i < c.n; i++) train[i] = i;
        ntest = 0;
    } else {
        for (int e = 0; e < TB_EFFECT_COUNT; e++) {
            if (!out->cand[e].fitted) continue;
            double s;
            size_t n;
            if ((st = heldout_ss(&c, test, ntest, &fitted[e], &s, &n))) goto done;
            out->cand[e].heldout_rms_m = sqrt(s / (double)n);
        }
    }

    // Scores: common effective sample size from the whitest (lowest-RSS) fit.
    {
        int best_rss = 0;
        for (int e = 1; e < TB_EFFECT_COUNT; e++)
            if (out->cand[e].fitted && out->cand[e].rss_m2 < out->cand[best_rss].rss_m2) best_rss = e;
        double ne = out->cand[best_rss].n_eff;
        out->n_eff_common = ne;
        double nobs = (double)out->n_obs;
        const tb_candidate *b0 = &out->cand[0];
        for (int e = 0; e < TB_EFFECT_COUNT; e++) {
            tb_candidate *ca = &out->cand[e];
            if (!ca->fitted) continue;
            double k = ca->k;
            ca->rms_m = sqrt(ca->rss_m2 / nobs);
            ca->aicc = ne * log(ca->rss_m2 / nobs) + 2 * k + (ne - k - 1 > 0 ? 2 * k * (k + 1) / (ne - k - 1) : INFINITY);
            ca->bic = ne * log(ca->rss_m2 / nobs) + k * log(ne);
            if (e == 0) continue;
            // Nested F test with the candidate's own effective sample size;
            // numerator and denominator both count n_eff independent residuals.
            // F = (dRSS/q) / (RSS1/dof) counts N residuals; correlated residuals
            // inflate the numerator by about N/n_eff, so both the statistic and
            // its denominator degrees of freedom are scaled by n_eff/N.
            double q = ca->np, ne1 = ca->n_eff, dof = nobs - (k - 1) - 3.0 * ntrain;
            double dof2 = dof * ne1 / nobs;
            if (dof2 < 1) dof2 = 1;
            double drss = b0->rss_m2 - ca->rss_m2;
            ca->f_stat = drss > 0 ? (drss / q) / (ca->rss_m2 / dof) * (ne1 / nobs) : 0;
            ca->p_value = gsl_cdf_fdist_Q(ca->f_stat, q, dof2);
            double lr = drss > 0 ? ne1 * log(b0->rss_m2 / ca->rss_m2) : 0;
            ca->lr_p_value = gsl_cdf_chisq_Q(lr, q);
            ca->reduction_pct = 100 * (1 - ca->heldout_rms_m / b0->heldout_rms_m);
            ca->significant = ca->p_value < o.alpha / (nfit > 0 ? nfit : 1);
            ca->improves = ca->reduction_pct >= o.min_gain_pct;
        }
        out->cand[0].reduction_pct = 0;
    }

    // Selection: significant, held-out improvement, identifiable; best AICc.
    {
        int best = 0;
        for (int e = 1; e < TB_EFFECT_COUNT; e++) {
            const tb_candidate *ca = &out->cand[e];
            if (!ca->fitted || !ca->identifiable || !ca->significant || !ca->improves) continue;
            if (best == 0 || ca->aicc < out->cand[best].aicc) best = e;
        }
        out->effect = (tb_effect_id)best;
        if (best)
            for (int e = 1; e < TB_EFFECT_COUNT; e++) {
                const tb_candidate *ca = &out->cand[e];
                if (e == best || !ca->fitted || !ca->identifiable || !ca->significant || !ca->improves) continue;
                if (ca->aicc - out->cand[best].aicc < o.daicc_indist) out->indist[e] = out->indist[best] = true;
            }
    }

    // The data-driven yardstick on the same split (EDMD, analysis/edmd.c).
    dz_yardstick(&c, man, mode == TB_HOLDOUT_PATTERN, &out->yardstick);

    // Residual analysis of every trial under the base and the chosen model.
    st = dz_residual_analysis(&c, man, &fitted[0], &fitted[out->effect], out, o.plot_dir);
    if (st) goto done;
    out->simulations = c.nsim;
    out->elapsed_s = now_s() - t0;
done:
    campaign_free(&c);
    free(train);
    free(test);
    if (st) tb_discovery_free(out);
    return st;
}

// --- output -------------------------------------------------------------------------

static void json_params(tb_json *j, const char *key, const tb_candidate *ca, bool se)
{
    tb_json_obj(j, key);
    for (int i = 0; i < ca->np; i++) tb_json_num(j, EFFECTS[ca->effect].pd[i].name, se ? ca->params_se[i] : ca->params[i]);
    tb_json_end(j, '}');
}

static void json_base(tb_json *j, const char *key, const tb_candidate *ca)
{
    tb_json_obj(j, key);
    for (int i = 0; i < TB_BASE_NPARAMS; i++) tb_json_num(j, BASE_PD[i].name, ca->base[i]);
    tb_json_obj(j, "se");
    for (int i = 0; i < TB_BASE_NPARAMS; i++) tb_json_num(j, BASE_PD[i].name, ca->base_se[i]);
    tb_json_end(j, '}');
    tb_json_end(j, '}');
}

void tb_discovery_write_json(FILE *f, const tb_manifest *man, const tb_discovery *d)
{
    tb_json j;
    tb_json_init(&j, f, true);
    tb_json_obj(&j, NULL);
    const tb_candidate *named = &d->cand[d->effect], *b0 = &d->cand[0];
    tb_json_str(&j, "effect", tb_effect_name(d->effect));
    json_params(&j, "params", named, false);
    json_params(&j, "params_se", named, true);
    tb_json_obj(&j, "gain");
    tb_json_num(&j, "heldout_rms_before", b0->heldout_rms_m);
    tb_json_num(&j, "heldout_rms_after", named->heldout_rms_m);
    tb_json_num(&j, "reduction_pct", d->effect ? named->reduction_pct : 0.0);
    tb_json_str(&j, "metric", d->metric);
    tb_json_end(&j, '}');
    tb_json_arr(&j, "candidates");
    for (int e = 1; e < TB_EFFECT_COUNT; e++) {
        const tb_candidate *ca = &d->cand[e];
        tb_json_obj(&j, NULL);
        tb_json_str(&j, "effect", tb_effect_name(ca->effect));
        tb_json_bool(&j, "fitted", ca->fitted);
        tb_json_bool(&j, "identifiable", ca->identifiable);
        if (ca->reason[0]) tb_json_str(&j, "reason", ca->reason);
        if (ca->fitted) {
            json_params(&j, "params", ca, false);
            json_params(&j, "params_se", ca, true);
            tb_json_obj(&j, "vif");
            for (int i = 0; i < ca->np; i++) tb_json_num(&j, EFFECTS[e].pd[i].name, ca->vif[i]);
            tb_json_end(&j, '}');
            json_base(&j, "base", ca);
            tb_json_num(&j, "rss", ca->rss_m2);
            tb_json_num(&j, "rms_m", ca->rms_m);
            tb_json_num(&j, "aicc", ca->aicc);
            tb_json_num(&j, "bic", ca->bic);
            tb_json_num(&j, "daicc", ca->aicc - b0->aicc);
            tb_json_num(&j, "heldout_rms", ca->heldout_rms_m);
            tb_json_num(&j, "reduction_pct", ca->reduction_pct);
            tb_json_num(&j, "f_stat", ca->f_stat);
            tb_json_num(&j, "p_value", ca->p_value);
            tb_json_num(&j, "lr_p_value", ca->lr_p_value);
            tb_json_num(&j, "rho1", ca->rho1);
            tb_json_num(&j, "n_eff", ca->n_eff);
            tb_json_bool(&j, "significant", ca->significant);
            tb_json_bool(&j, "improves_heldout", ca->improves);
            tb_json_int(&j, "iterations", ca->iterations);
        }
        tb_json_end(&j, '}');
    }
    tb_json_end(&j, ']');
    tb_json_str(&j, "residual_signature", d->signature);
    tb_json_arr(&j, "indistinguishable");
    for (int e = 1; e < TB_EFFECT_COUNT; e++)
        if (d->indist[e]) tb_json_str(&j, NULL, tb_effect_name((tb_effect_id)e));
    tb_json_end(&j, ']');
    tb_json_arr(&j, "not_identifiable");
    for (int e = 1; e < TB_EFFECT_COUNT; e++)
        if (!d->cand[e].identifiable) {
            tb_json_obj(&j, NULL);
            tb_json_str(&j, "effect", tb_effect_name((tb_effect_id)e));
            tb_json_str(&j, "reason", d->cand[e].reason);
            tb_json_end(&j, '}');
        }
    tb_json_end(&j, ']');
    tb_json_obj(&j, "base_model");
    tb_json_str(&j, "description", d->base_desc);
    json_base(&j, "coefficients", b0);
    tb_json_num(&j, "rss", b0->rss_m2);
    tb_json_num(&j, "rms_m", b0->rms_m);
    tb_json_num(&j, "aicc", b0->aicc);
    tb_json_num(&j, "bic", b0->bic);
    tb_json_num(&j, "heldout_rms", b0->heldout_rms_m);
    tb_json_num(&j, "rho1", b0->rho1);
    tb_json_num(&j, "n_eff", b0->n_eff);
    tb_json_end(&j, '}');
    dz_yardstick_json(&j, &d->yardstick);
    tb_json_obj(&j, "data");
    tb_json_int(&j, "trials", d->n_trials);
    tb_json_int(&j, "train", d->n_train);
    tb_json_int(&j, "heldout", d->n_heldout);
    tb_json_str(&j, "holdout", d->holdout_desc);
    tb_json_int(&j, "residuals", (long)d->n_obs);
    tb_json_num(&j, "n_eff_common", d->n_eff_common);
    tb_json_num(&j, "noise_m", d->noise_m);
    tb_json_int(&j, "simulations", d->simulations);
    tb_json_obj(&j, "residual_correlation");
    tb_json_num(&j, "along_track_vs_surge", d->corr_along_u);
    tb_json_num(&j, "cross_track_vs_yaw_rate", d->corr_cross_r);
    tb_json_end(&j, '}');
    tb_json_num(&j, "elapsed_s", d->elapsed_s);
    tb_json_end(&j, '}');
    tb_json_arr(&j, "trials");
    for (int i = 0; i < d->n_trials; i++) {
        const tb_trial_residual *r = &d->trials[i];
        tb_json_obj(&j, NULL);
        tb_json_str(&j, "trial", man->trials[r->trial].id);
        tb_json_bool(&j, "heldout", r->heldout);
        tb_json_num(&j, "rms_base_m", r->rms_base_m);
        tb_json_num(&j, "rms_best_m", r->rms_best_m);
        tb_json_num(&j, "radius_meas_m", r->radius_meas_m);
        tb_json_num(&j, "radius_model_m", r->radius_model_m);
        tb_json_num(&j, "period_meas_s", r->period_meas_s);
        tb_json_num(&j, "period_model_s", r->period_model_s);
        tb_json_num(&j, "resid_drift_x_mps", r->resid_drift_x_mps);
        tb_json_num(&j, "resid_drift_y_mps", r->resid_drift_y_mps);
        tb_json_num(&j, "heading_rms_base_rad", r->heading_rms_base_rad);
        tb_json_num(&j, "dist_meas_m", r->dist_meas_m);
        tb_json_num(&j, "dist_model_m", r->dist_model_m);
        tb_json_num(&j, "turn_meas_rad", r->turn_meas_rad);
        tb_json_num(&j, "turn_model_rad", r->turn_model_rad);
        tb_json_end(&j, '}');
    }
    tb_json_end(&j, ']');
    tb_json_end(&j, '}');
    tb_json_finish(&j);
}

tb_status tb_discovery_write_table(const char *path, const tb_manifest *man, const tb_discovery *d)
{
    tb_outfile of;
    tb_status st = tb_out_open(&of, path);
    if (st) return st;
    FILE *f = of.f;
    fprintf(f, "# discovery residual table: base model = %s; best = %s\n", d->base_desc, tb_effect_name(d->effect));
    fprintf(f, "trial,group,bias_deg,amp_deg,freq_hz,heldout,n,duration_s,rms_base_mm,rms_best_mm,heading_rms_base_deg,"
               "radius_meas_m,radius_model_m,period_meas_s,period_model_s,drift_meas_x_mps,drift_meas_y_mps,"
               "drift_model_x_mps,drift_model_y_mps,resid_drift_x_mps,resid_drift_y_mps,dist_meas_m,dist_model_m,"
               "turn_meas_deg,turn_model_deg\n");
    for (int i = 0; i < d->n_trials; i++) {
        const tb_trial_residual *r = &d->trials[i];
        const tb_trial *t = &man->trials[r->trial];
        fprintf(f, "%s,%s,%g,%g,%g,%d,%zu,%.4g,%.4g,%.4g,%.4g,%.5g,%.5g,%.5g,%.5g,%.4g,%.4g,%.4g,%.4g,%.4g,%.4g,%.5g,%.5g,%.5g,%.5g\n",
                t->id, t->group, t->bias_deg, t->amp_deg, t->freq_hz, r->heldout, r->n, r->duration_s, 1e3 * r->rms_base_m,
                1e3 * r->rms_best_m, r->heading_rms_base_rad * 180 / M_PI, r->radius_meas_m, r->radius_model_m,
                r->period_meas_s, r->period_model_s, r->drift_meas_x_mps, r->drift_meas_y_mps, r->drift_model_x_mps,
                r->drift_model_y_mps, r->resid_drift_x_mps, r->resid_drift_y_mps, r->dist_meas_m, r->dist_model_m,
                r->turn_meas_rad * 180 / M_PI, r->turn_model_rad * 180 / M_PI);
    }
    return tb_out_commit(&of);
}
