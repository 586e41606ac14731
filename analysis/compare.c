// Model against experiment (paper Secs 3.3, 4.1, 4.2; Figs 4-6, 10-13 for
// steady turning, Fig 11 for forward swimming from rest).
#include "tailbeat/compare.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "csv.h"
#include "json.h"
#include "outfile.h"
#include "plot.h"

static const char *const VNAME[TB_NVARIANT] = {"fixed_beta", "adapted_beta", "fixed_bias", "adapted_bias"};
static const char *const VCOLOR[TB_NVARIANT] = {"#1f77b4", "#d62728", "#2ca02c", "#9467bd"};
static const char *const SWEEP_NAME[3] = {"bias", "amp", "freq"};

const char *tb_variant_name(int v) { return v >= 0 && v < TB_NVARIANT ? VNAME[v] : "?"; }

tb_model_opts tb_variant_opts(int v, const tb_model_opts *base)
{
    tb_model_opts o = base ? *base : tb_model_opts_default();
    o.drag = v == TB_VAR_ADAPTED_BETA || v == TB_VAR_ADAPTED_BIAS ? TB_DRAG_ADAPTED : TB_DRAG_FIXED;
    o.lift = v == TB_VAR_FIXED_BIAS || v == TB_VAR_ADAPTED_BIAS ? TB_LIFT_BIAS : TB_LIFT_BETA;
    return o;
}

tb_status tb_summary_load(const char *path, tb_summary *out)
{
    struct stat sb;
    if (stat(path, &sb) != 0) {
        memset(out, 0, sizeof *out);
        return tb_fail(TB_ERR_IO, "%s: %s", path, strerror(errno));
    }
    if (S_ISDIR(sb.st_mode)) {
        char p[4200];
        snprintf(p, sizeof p, "%s/summary.csv", path);
        return tb_summary_read(p, out);
    }
    return tb_summary_read(path, out);
}

tb_status tb_forward_set_add(tb_forward_set *s, const char *path, const char *trial, double t_start_s)
{
    tb_traj *tr = calloc(1, sizeof *tr);
    if (!tr) return tb_fail(TB_ERR_NOMEM, "compare: out of memory");
    tb_status st = tb_traj_read(path, tr);
    if (st) { free(tr); return st; }
    double b, a, f, ph, t0;
    if ((st = tb_traj_meta_num(tr, "bias_deg", 0, &b)) == TB_OK && (st = tb_traj_meta_num(tr, "amp_deg", NAN, &a)) == TB_OK &&
        (st = tb_traj_meta_num(tr, "freq_hz", NAN, &f)) == TB_OK && (st = tb_traj_meta_num(tr, "phase_deg", 0, &ph)) == TB_OK &&
        (st = tb_traj_meta_num(tr, "t_start", 0, &t0)) == TB_OK && (!isfinite(a) || !isfinite(f)))
        st = tb_fail(TB_ERR_INPUT, "%s: a forward trajectory needs '# amp_deg:' and '# freq_hz:' metadata", path);
    tb_traj **nt = st ? NULL : realloc(s->traj, (s->n + 1) * sizeof *nt);
    if (!st && nt) s->traj = nt;
    tb_forward_input *ni = st || !nt ? NULL : realloc(s->in, (s->n + 1) * sizeof *ni);
    if (!st && ni) s->in = ni;
    char *name = st || !ni ? NULL : strdup(trial ? trial : path);
    if (!st && !name) st = tb_fail(TB_ERR_NOMEM, "compare: out of memory");
    if (st) { tb_traj_free(tr); free(tr); return st; }
    s->traj[s->n] = tr;
    tb_forward_input *in = &s->in[s->n];
    in->target.traj = tr;
    in->target.pat = tb_pattern_deg(b, a, f);
    in->target.pat.phase_rad = ph * M_PI / 180;
    in->target.t_start_s = isfinite(t_start_s) ? t_start_s : t0;
    in->target.t_end_s = NAN;
    in->target.align = TB_ALIGN_PATH;
    in->trial = name;
    s->n++;
    return TB_OK;
}

tb_status tb_forward_set_add_batch(tb_forward_set *s, const char *dir, bool forward_only)
{
    char p[4200];
    snprintf(p, sizeof p, "%s/trials.csv", dir);
    struct stat sb;
    if (stat(p, &sb) != 0) return TB_OK;
    tb_csv c;
    tb_status st = tb_csv_open(&c, p);
    if (st) return st;
    int ck = tb_csv_col(&c, "kind"), cs = tb_csv_col(&c, "status"), ct = tb_csv_col(&c, "traj"), ci = tb_csv_col(&c, "trial"),
        c0 = tb_csv_col(&c, "t_start");
    if (ck < 0 || cs < 0 || ct < 0 || ci < 0 || c0 < 0) {
        tb_csv_close(&c);
        return tb_fail(TB_ERR_INPUT, "%s: not a tailbeat batch trials.csv", p);
    }
    bool eof = false;
    while ((st = tb_csv_next(&c, &eof)) == TB_OK && !eof) {
        if ((forward_only && strcmp(tb_csv_str(&c, ck), "forward")) || strcmp(tb_csv_str(&c, cs), "ok")) continue;
        const char *t = tb_csv_str(&c, ct);
        char full[8400];
        if (t[0] == '/') snprintf(full, sizeof full, "%s", t);
        else snprintf(full, sizeof full, "%s/%s", dir, t);
        double t0 = NAN;
        if ((st = tb_csv_num(&c, c0, true, &t0))) break;
        if ((st = tb_forward_set_add(s, full, tb_csv_str(&c, ci), t0))) break;
    }
    tb_csv_close(&c);
    return st;
}

void tb_forward_set_free(tb_forward_set *s)
{
    if (!s) return;
    for (size_t k = 0; k < s->n; k++) {
        tb_traj_free(s->traj[k]);
        free(s->traj[k]);
        free((char *)s->in[k].trial);
    }
    free(s->traj);
    free(s->in);
    memset(s, 0, sizeof *s);
}

static bool same(double a, double b) { return fabs(a - b) <= 1e-6 * fmax(1, fabs(a)); }

tb_status tb_sweeps_find(const tb_summary *s, tb_sweeps *out)
{
    out->ref_row = -1;
    out->ref_bias_deg = out->ref_amp_deg = out->ref_freq_hz = NAN;
    int best = -1;
    for (size_t i = 0; i < s->n; i++) {
        const tb_summary_row *a = &s->rows[i];
        if (!isfinite(a->radius_m)) continue;
        int cnt = 0;
        for (size_t j = 0; j < s->n; j++) {
            const tb_summary_row *b = &s->rows[j];
            if (j == i) continue;
            cnt += same(a->bias_deg, b->bias_deg) + same(a->amp_deg, b->amp_deg) + same(a->freq_hz, b->freq_hz) >= 2;
        }
        if (cnt > best) { best = cnt; out->ref_row = (int)i; }
    }
    if (out->ref_row < 0) return tb_fail(TB_ERR_INPUT, "summary: no turning pattern (every radius is missing)");
    const tb_summary_row *r = &s->rows[out->ref_row];
    out->ref_bias_deg = r->bias_deg;
    out->ref_amp_deg = r->amp_deg;
    out->ref_freq_hz = r->freq_hz;
    return TB_OK;
}

unsigned tb_sweeps_of(const tb_sweeps *sw, double b, double a, double f)
{
    unsigned m = 0;
    if (same(a, sw->ref_amp_deg) && same(f, sw->ref_freq_hz)) m |= TB_IN_SWEEP_BIAS;
    if (same(b, sw->ref_bias_deg) && same(f, sw->ref_freq_hz)) m |= TB_IN_SWEEP_AMP;
    if (same(b, sw->ref_bias_deg) && same(a, sw->ref_amp_deg)) m |= TB_IN_SWEEP_FREQ;
    return m;
}

tb_compare_opts tb_compare_opts_default(void)
{
    tb_compare_opts o;
    memset(&o, 0, sizeof o);
    o.robot = tb_robot_default();
    o.model = tb_model_opts_default();
    o.identify_bias_law = true;
    o.curve_points = 13;
    o.rtol = 1e-9;
    return o;
}

static tb_status predict(const tb_robot *rb, const tb_model_opts *mo, double b, double a, double f, double rtol,
                         tb_steady *s)
{
    tb_pattern p = tb_pattern_deg(b, a, f);
    tb_model m;
    tb_steady_opts so = tb_steady_opts_default();
    so.rtol = rtol;
    so.atol = rtol * 1e-2;
    so.newton_tol = fmax(1e-10, rtol);
    tb_status st = tb_model_init(&m, rb, &p, mo);
    return st ? st : tb_steady_solve(&m, &so, s);
}

// Sec 4.2: the adaptation law with lift (31), from the bias sweep.
static void identify_bias_law(const tb_summary *s, const tb_compare_opts *o, tb_compare *c, tb_compare_variant *v)
{
    tb_target_steady t[32];
    int n = 0;
    char used[160] = "";
    for (size_t i = 0; i < s->n && n < 32; i++) {
        const tb_summary_row *r = &s->rows[i];
        if (!(tb_sweeps_of(&c->sw, r->bias_deg, r->amp_deg, r->freq_hz) & TB_IN_SWEEP_BIAS)) continue;
        if (!isfinite(r->radius_m) || !isfinite(r->period_s) || r->bias_deg == 0) continue;
        bool want = o->n_adapt_bias == 0;
        for (int k = 0; k < o->n_adapt_bias; k++) want |= same(o->adapt_bias_deg[k], r->bias_deg);
        if (!want) continue;
        t[n] = tb_target_from_summary(r);
        size_t l = strlen(used);
        snprintf(used + l, sizeof used - l, "%s%g", n ? ", " : "", r->bias_deg);
        n++;
    }
    int distinct = 0;
    for (int i = 0; i < n; i++) {
        bool seen = false;
        for (int k = 0; k < i; k++) seen |= same(fabs(t[k].pat.bias_rad), fabs(t[i].pat.bias_rad));
        distinct += !seen;
    }
    if (distinct < 2) {
        snprintf(v->note, sizeof v->note, "absent: the bias sweep has %d usable bias value(s); the adaptation law "
                 "(29)-(30) with lift (31) needs 2 or more", distinct);
        return;
    }
    tb_robot out;
    tb_status st = tb_identify_adapt(&o->robot, TB_LIFT_BIAS, t, (size_t)n, c->bias_table, &c->bias_law, &out);
    if (st) {
        snprintf(v->note, sizeof v->note, "absent: identification failed: %s", tb_last_error());
        return;
    }
    c->nbias_table = n;
    v->robot = out;
    v->present = true;
    snprintf(v->note, sizeof v->note, "law (29)-(30) with lift (31) identified from biases %s deg (C'_Lbeta %g fixed)",
             used, o->robot.cl_bias);
    // Requested biases the sweep could not give are named, not dropped silently.
    for (int k = 0; k < o->n_adapt_bias; k++) {
        bool got = false;
        for (int i = 0; i < n && !got; i++) got = same(o->adapt_bias_deg[k], t[i].pat.bias_rad * 180 / M_PI);
        size_t l = strlen(v->note);
        if (!got && l + 40 < sizeof v->note)
            snprintf(v->note + l, sizeof v->note - l, "; requested bias %g not in the sweep", o->adapt_bias_deg[k]);
    }
}

static double rms_of(double ss, int n) { return n > 0 ? sqrt(ss / n) : NAN; }

static void run_variant(const tb_summary *s, const tb_compare_opts *o, tb_compare *c, int vi)
{
    tb_compare_variant *v = &c->v[vi];
    const tb_robot *rb = &v->robot;
    double ssr = 0, ssp = 0, swr[3] = {0}, swp[3] = {0};
    int nr = 0, np = 0, nwr[3] = {0}, nwp[3] = {0};
    for (size_t i = 0; i < s->n; i++) {
        const tb_summary_row *r = &s->rows[i];
        tb_compare_row *q = &v->rows[i];
        memset(q, 0, sizeof *q);
        q->bias_deg = r->bias_deg;
        q->amp_deg = r->amp_deg;
        q->freq_hz = r->freq_hz;
        q->n = r->n;
        q->radius_m = r->radius_m;
        q->radius_sd_m = r->radius_sd_m;
        q->period_s = r->period_s;
        q->period_sd_s = r->period_sd_s;
        q->sweeps = tb_sweeps_of(&c->sw, r->bias_deg, r->amp_deg, r->freq_hz);
        q->radius_model_m = q->period_model_s = NAN;
        tb_steady st;
        if (predict(rb, &v->opts, r->bias_deg, r->amp_deg, r->freq_hz, o->rtol, &st))
            snprintf(q->note, sizeof q->note, "model failed: %.100s", tb_last_error());
        else if (st.straight)
            snprintf(q->note, sizeof q->note, "model swims straight");
        else {
            q->radius_model_m = st.radius_m;
            q->period_model_s = st.period_s;
        }
        q->radius_err_m = q->radius_model_m - q->radius_m;
        q->period_err_s = q->period_model_s - q->period_s;
        q->radius_rel = q->radius_err_m / q->radius_m;
        q->period_rel = q->period_err_s / q->period_s;
        // A measured turn the model cannot predict counts as a 100 % error.
        double er = isfinite(q->radius_m) ? (isfinite(q->radius_rel) ? q->radius_rel : 1) : NAN;
        double ep = isfinite(q->period_s) ? (isfinite(q->period_rel) ? q->period_rel : 1) : NAN;
        if (isfinite(er)) { ssr += er * er; nr++; }
        if (isfinite(ep)) { ssp += ep * ep; np++; }
        for (int k = 0; k < 3; k++) {
            if (!(q->sweeps & (1u << k))) continue;
            if (isfinite(er)) { swr[k] += er * er; nwr[k]++; }
            if (isfinite(ep)) { swp[k] += ep * ep; nwp[k]++; }
        }
    }
    v->rms_radius_rel = rms_of(ssr, nr);
    v->rms_period_rel = rms_of(ssp, np);
    v->rms_rel = rms_of(ssr + ssp, nr + np);
    for (int k = 0; k < 3; k++) {
        v->sweep_rms_radius_rel[k] = rms_of(swr[k], nwr[k]);
        v->sweep_rms_period_rel[k] = rms_of(swp[k], nwp[k]);
        v->sweep_rms_rel[k] = rms_of(swr[k] + swp[k], nwr[k] + nwp[k]);
        v->sweep_n[k] = nwr[k] > nwp[k] ? nwr[k] : nwp[k];
    }
    // Model curves over each sweep's range.
    for (int k = 0; k < 3 && o->curve_points >= 2; k++) {
        double lo = INFINITY, hi = -INFINITY;
        for (size_t i = 0; i < s->n; i++) {
            const tb_summary_row *r = &s->rows[i];
            if (!(v->rows[i].sweeps & (1u << k)) || !isfinite(r->radius_m)) continue;
            double x = k == 0 ? r->bias_deg : k == 1 ? r->amp_deg : r->freq_hz;
            lo = fmin(lo, x);
            hi = fmax(hi, x);
        }
        if (!(hi > lo)) continue;
        int n = o->curve_points > 64 ? 64 : o->curve_points;
        tb_compare_curve *cv = &v->curve[k];
        cv->n = n;
        for (int j = 0; j < n; j++) {
            double x = lo + (hi - lo) * j / (n - 1);
            double b = k == 0 ? x : c->sw.ref_bias_deg, a = k == 1 ? x : c->sw.ref_amp_deg, f = k == 2 ? x : c->sw.ref_freq_hz;
            tb_steady st;
            cv->x[j] = x;
            cv->radius_m[j] = cv->period_s[j] = NAN;
            if (predict(rb, &v->opts, b, a, f, o->rtol, &st) == TB_OK && !st.straight) {
                cv->radius_m[j] = st.radius_m;
                cv->period_s[j] = st.period_s;
            }
        }
    }
}

static tb_status run_forward(const tb_forward_input *in, tb_compare *c, const tb_compare_opts *o, tb_forward_cmp *fw)
{
    const tb_traj *tr = in->target.traj;
    snprintf(fw->trial, sizeof fw->trial, "%s", in->trial ? in->trial : "forward");
    for (int v = 0; v < TB_NVARIANT; v++) fw->rms_m[v] = fw->final_err_m[v] = NAN;
    size_t n = tr->n;
    double *buf = calloc(n * (3 + 3 * TB_NVARIANT) + 2 * n, sizeof *buf);
    if (!buf) return tb_fail(TB_ERR_NOMEM, "compare: out of memory");
    fw->t = buf;
    fw->x = buf + n;
    fw->y = buf + 2 * n;
    double *sx = buf + (3 + 3 * TB_NVARIANT) * n, *sy = sx + n;
    // The window: from the first tail beat to the end.
    size_t i0 = 0;
    while (i0 < n && (tr->col[TB_COL_T][i0] < in->target.t_start_s - 1e-9 || !tb_traj_valid(tr, i0))) i0++;
    size_t m = 0;
    for (size_t i = i0; i < n; i++) {
        if (!(tr->col[TB_COL_T][i] <= in->target.t_end_s) && isfinite(in->target.t_end_s)) break;
        fw->t[m] = tr->col[TB_COL_T][i] - in->target.t_start_s;
        fw->x[m] = tb_traj_valid(tr, i) ? tr->col[TB_COL_X][i] : NAN;
        fw->y[m] = tb_traj_valid(tr, i) ? tr->col[TB_COL_Y][i] : NAN;
        m++;
    }
    fw->n = m;
    for (int v = 0; v < TB_NVARIANT; v++) {
        if (!c->v[v].present) continue;
        tb_target_traj tg = in->target;
        tg.align = o->align;
        if (tb_predict_traj(&c->v[v].robot, &c->v[v].opts, &tg, 1e-8, sx, sy)) continue;
        fw->xm[v] = buf + (3 + 3 * v) * n;
        fw->ym[v] = fw->xm[v] + n;
        fw->err[v] = fw->ym[v] + n;
        double ss = 0;
        int cnt = 0;
        for (size_t k = 0; k < m; k++) {
            fw->xm[v][k] = sx[i0 + k];
            fw->ym[v][k] = sy[i0 + k];
            fw->err[v][k] = hypot(fw->xm[v][k] - fw->x[k], fw->ym[v][k] - fw->y[k]);
            if (isfinite(fw->err[v][k])) { ss += fw->err[v][k] * fw->err[v][k]; cnt++; fw->final_err_m[v] = fw->err[v][k]; }
        }
        fw->rms_m[v] = rms_of(ss, cnt);
    }
    return TB_OK;
}

tb_status tb_compare_run(const tb_summary *s, const tb_forward_input *fw, size_t nfw, const tb_compare_opts *o,
                         tb_compare *out)
{
    memset(out, 0, sizeof *out);
    out->best = out->best_forward = -1;
    tb_compare_opts def = tb_compare_opts_default();
    if (!o) o = &def;
    tb_status st = TB_OK;
    if (s->n == 0 && nfw == 0) return tb_fail(TB_ERR_INPUT, "compare: nothing to compare (no patterns, no forward trials)");
    if (s->n) st = tb_sweeps_find(s, &out->sw);
    else out->sw.ref_row = -1;
    if (st && nfw == 0) return st;
    st = TB_OK;
    for (int v = 0; v < TB_NVARIANT; v++) {
        tb_compare_variant *cv = &out->v[v];
        cv->opts = tb_variant_opts(v, &o->model);
        cv->robot = o->robot;
        cv->present = true;
        const tb_robot *r = &o->robot;
        if (v == TB_VAR_ADAPTED_BETA && !(isfinite(r->cd0) && isfinite(r->cd1) && isfinite(r->kd0_kgm2) && isfinite(r->kd1_kgm2))) {
            cv->present = false;
            snprintf(cv->note, sizeof cv->note, "absent: the robot has no [adapt] law");
        }
        if (v == TB_VAR_ADAPTED_BIAS) {
            cv->present = false;
            if (o->identify_bias_law && out->sw.ref_row < 0)
                snprintf(cv->note, sizeof cv->note, "absent: no steady-turning pattern to identify its law from");
            else if (o->identify_bias_law) identify_bias_law(s, o, out, cv);
            else if (isfinite(r->cd0_bias) && isfinite(r->cd1_bias) && isfinite(r->kd0_bias_kgm2) && isfinite(r->kd1_bias_kgm2)) {
                cv->present = true;
                snprintf(cv->note, sizeof cv->note, "law (29)-(30) with lift (31) from the robot file");
            } else snprintf(cv->note, sizeof cv->note, "absent: no [bias_lift] cd0..kd1 and identification is off");
        }
        if (v == TB_VAR_FIXED_BETA) snprintf(cv->note, sizeof cv->note, "Sec 3.2: C_D %g, C_Lbeta %g, K_D %g", r->cd, r->cl_beta, r->kd_kgm2);
        if (v == TB_VAR_ADAPTED_BETA && cv->present)
            snprintf(cv->note, sizeof cv->note, "(29)-(30): C'_D0 %g, C'_D1 %g, K'_D0 %g, K'_D1 %g", r->cd0, r->cd1, r->kd0_kgm2, r->kd1_kgm2);
        if (v == TB_VAR_FIXED_BIAS) snprintf(cv->note, sizeof cv->note, "Sec 4.2: C'_Lbeta %g, C_D %g, K_D %g", r->cl_bias, r->cd_bias, r->kd_bias_kgm2);
        if (!cv->present || s->n == 0) continue;
        cv->n = s->n;
        if (!(cv->rows = calloc(s->n, sizeof *cv->rows))) { st = tb_fail(TB_ERR_NOMEM, "compare: out of memory"); break; }
        run_variant(s, o, out, v);
    }
    double best = INFINITY;
    for (int v = 0; v < TB_NVARIANT && st == TB_OK; v++)
        if (out->v[v].present && out->v[v].rms_rel < best) { best = out->v[v].rms_rel; out->best = v; }
    if (st == TB_OK && nfw) {
        if (!(out->fw = calloc(nfw, sizeof *out->fw))) st = tb_fail(TB_ERR_NOMEM, "compare: out of memory");
        for (size_t k = 0; k < nfw && st == TB_OK; k++, out->nfw++) st = run_forward(&fw[k], out, o, &out->fw[k]);
    }
    // The variant closest to the forward trials (mean RMS position error).
    out->best_forward = -1;
    double bf = INFINITY;
    for (int v = 0; v < TB_NVARIANT && st == TB_OK && out->nfw; v++) {
        double sum = 0;
        size_t n = 0;
        for (size_t k = 0; k < out->nfw; k++) if (isfinite(out->fw[k].rms_m[v])) { sum += out->fw[k].rms_m[v]; n++; }
        if (n == out->nfw && sum / (double)n < bf) { bf = sum / (double)n; out->best_forward = v; }
    }
    if (st) tb_compare_free(out);
    return st;
}

void tb_compare_free(tb_compare *c)
{
    if (!c) return;
    for (int v = 0; v < TB_NVARIANT; v++) free(c->v[v].rows);
    for (size_t k = 0; k < c->nfw; k++) free(c->fw[k].t);
    free(c->fw);
    memset(c, 0, sizeof *c);
    c->best = c->best_forward = -1;
}

// ---------------------------------------------------------------------------
// Output

static void json_robot_coeffs(tb_json *j, int v, const tb_robot *r)
{
    tb_json_obj(j, "coefficients");
    if (v == TB_VAR_FIXED_BETA) { tb_json_num(j, "cd", r->cd); tb_json_num(j, "cl_beta", r->cl_beta); tb_json_num(j, "kd", r->kd_kgm2); }
    if (v == TB_VAR_ADAPTED_BETA) {
        tb_json_num(j, "cl_beta", r->cl_beta);
        tb_json_num(j, "cd0", r->cd0); tb_json_num(j, "cd1", r->cd1); tb_json_num(j, "kd0", r->kd0_kgm2); tb_json_num(j, "kd1", r->kd1_kgm2);
    }
    if (v == TB_VAR_FIXED_BIAS) { tb_json_num(j, "cl_bias", r->cl_bias); tb_json_num(j, "cd", r->cd_bias); tb_json_num(j, "kd", r->kd_bias_kgm2); }
    if (v == TB_VAR_ADAPTED_BIAS) {
        tb_json_num(j, "cl_bias", r->cl_bias);
        tb_json_num(j, "cd0", r->cd0_bias); tb_json_num(j, "cd1", r->cd1_bias); tb_json_num(j, "kd0", r->kd0_bias_kgm2); tb_json_num(j, "kd1", r->kd1_bias_kgm2);
    }
    tb_json_end(j, '}');
}

void tb_compare_write_json(const tb_compare *c, FILE *f)
{
    tb_json j;
    tb_json_init(&j, f, true);
    tb_json_obj(&j, NULL);
    if (c->best >= 0) tb_json_str(&j, "best", VNAME[c->best]);
    else tb_json_null(&j, "best");
    if (c->best_forward >= 0) tb_json_str(&j, "best_forward", VNAME[c->best_forward]);
    else tb_json_null(&j, "best_forward");
    tb_json_bool(&j, "steady_patterns", c->sw.ref_row >= 0);
    tb_json_obj(&j, "reference");
    tb_json_num(&j, "bias_deg", c->sw.ref_bias_deg);
    tb_json_num(&j, "amp_deg", c->sw.ref_amp_deg);
    tb_json_num(&j, "freq_hz", c->sw.ref_freq_hz);
    tb_json_end(&j, '}');
    tb_json_arr(&j, "variants");
    for (int v = 0; v < TB_NVARIANT; v++) {
        const tb_compare_variant *cv = &c->v[v];
        if (!cv->present) continue;
        tb_json_obj(&j, NULL);
        tb_json_str(&j, "name", VNAME[v]);
        tb_json_str(&j, "drag", cv->opts.drag == TB_DRAG_FIXED ? "fixed" : "adapted");
        tb_json_str(&j, "lift", cv->opts.lift == TB_LIFT_BETA ? "beta" : "bias");
        tb_json_str(&j, "note", cv->note);
        json_robot_coeffs(&j, v, &cv->robot);
        tb_json_num(&j, "rms_radius_rel", cv->rms_radius_rel);
        tb_json_num(&j, "rms_period_rel", cv->rms_period_rel);
        tb_json_num(&j, "rms_rel", cv->rms_rel);
        tb_json_obj(&j, "sweeps");
        for (int k = 0; k < 3; k++) {
            tb_json_obj(&j, SWEEP_NAME[k]);
            tb_json_int(&j, "n", cv->sweep_n[k]);
            tb_json_num(&j, "rms_radius_rel", cv->sweep_rms_radius_rel[k]);
            tb_json_num(&j, "rms_period_rel", cv->sweep_rms_period_rel[k]);
            tb_json_num(&j, "rms_rel", cv->sweep_rms_rel[k]);
            tb_json_end(&j, '}');
        }
        tb_json_end(&j, '}');
        tb_json_arr(&j, "patterns");
        for (size_t i = 0; i < cv->n; i++) {
            const tb_compare_row *q = &cv->rows[i];
            tb_json_obj(&j, NULL);
            tb_json_num(&j, "bias_deg", q->bias_deg);
            tb_json_num(&j, "amp_deg", q->amp_deg);
            tb_json_num(&j, "freq_hz", q->freq_hz);
            tb_json_int(&j, "n", q->n);
            tb_json_num(&j, "radius_m", q->radius_m);
            tb_json_num(&j, "radius_sd_m", q->radius_sd_m);
            tb_json_num(&j, "radius_model_m", q->radius_model_m);
            tb_json_num(&j, "radius_err_m", q->radius_err_m);
            tb_json_num(&j, "radius_rel", q->radius_rel);
            tb_json_num(&j, "period_s", q->period_s);
            tb_json_num(&j, "period_sd_s", q->period_sd_s);
            tb_json_num(&j, "period_model_s", q->period_model_s);
            tb_json_num(&j, "period_err_s", q->period_err_s);
            tb_json_num(&j, "period_rel", q->period_rel);
            tb_json_arr(&j, "sweeps");
            for (int k = 0; k < 3; k++) if (q->sweeps & (1u << k)) tb_json_str(&j, NULL, SWEEP_NAME[k]);
            tb_json_end(&j, ']');
            if (q->note[0]) tb_json_str(&j, "note", q->note);
            tb_json_end(&j, '}');
        }
        tb_json_end(&j, ']');
        tb_json_end(&j, '}');
    }
    tb_json_end(&j, ']');
    tb_json_arr(&j, "absent");
    for (int v = 0; v < TB_NVARIANT; v++) {
        if (c->v[v].present) continue;
        tb_json_obj(&j, NULL);
        tb_json_str(&j, "name", VNAME[v]);
        tb_json_str(&j, "reason", c->v[v].note);
        tb_json_end(&j, '}');
    }
    tb_json_end(&j, ']');
    if (c->nbias_table) {
        tb_json_obj(&j, "bias_lift_adaptation");
        tb_json_arr(&j, "table");
        for (int i = 0; i < c->nbias_table; i++) {
            tb_json_obj(&j, NULL);
            tb_json_num(&j, "bias_deg", c->bias_table[i].bias_deg);
            tb_json_num(&j, "cd", c->bias_table[i].cd);
            tb_json_num(&j, "kd", c->bias_table[i].kd_kgm2);
            tb_json_end(&j, '}');
        }
        tb_json_end(&j, ']');
        const tb_adapt_law *l = &c->bias_law;
        tb_json_num(&j, "cd0", l->cd0); tb_json_num(&j, "cd1", l->cd1);
        tb_json_num(&j, "kd0", l->kd0_kgm2); tb_json_num(&j, "kd1", l->kd1_kgm2);
        tb_json_num(&j, "cd0_se", l->cd0_se); tb_json_num(&j, "cd1_se", l->cd1_se);
        tb_json_num(&j, "kd0_se", l->kd0_se_kgm2); tb_json_num(&j, "kd1_se", l->kd1_se_kgm2);
        tb_json_end(&j, '}');
    }
    tb_json_arr(&j, "forward");
    for (size_t k = 0; k < c->nfw; k++) {
        const tb_forward_cmp *fw = &c->fw[k];
        tb_json_obj(&j, NULL);
        tb_json_str(&j, "trial", fw->trial);
        tb_json_int(&j, "samples", (long)fw->n);
        tb_json_num(&j, "duration_s", fw->n ? fw->t[fw->n - 1] : NAN);
        tb_json_arr(&j, "variants");
        for (int v = 0; v < TB_NVARIANT; v++) {
            if (!fw->err[v]) continue;
            tb_json_obj(&j, NULL);
            tb_json_str(&j, "name", VNAME[v]);
            tb_json_num(&j, "rms_pos_m", fw->rms_m[v]);
            tb_json_num(&j, "final_err_m", fw->final_err_m[v]);
            tb_json_end(&j, '}');
        }
        tb_json_end(&j, ']');
        tb_json_end(&j, '}');
    }
    tb_json_end(&j, ']');
    tb_json_end(&j, '}');
    tb_json_finish(&j);
}

static void csv_num(FILE *f, double v, const char *sep)
{
    if (isfinite(v)) fprintf(f, "%.9g%s", v, sep);
    else fprintf(f, "%s", sep);
}

static tb_status save_sweep_plots(const tb_compare *c, const char *dir, int k)
{
    static const char *const XL[3] = {"tail-beat bias (deg)", "tail-beat amplitude (deg)", "tail-beat frequency (Hz)"};
    int any = 0;
    for (int v = 0; v < TB_NVARIANT; v++) any |= c->v[v].present && c->v[v].curve[k].n > 0;
    if (!any) return TB_OK;
    // Measured points of the sweep (from the first present variant's rows).
    const tb_compare_variant *v0 = NULL;
    for (int v = 0; v < TB_NVARIANT && !v0; v++) if (c->v[v].present) v0 = &c->v[v];
    size_t n = v0->n;
    double *buf = malloc(5 * (n + 1) * sizeof *buf);
    if (!buf) return tb_fail(TB_ERR_NOMEM, "compare: out of memory");
    double *mx = buf, *mr = buf + n + 1, *mrs = mr + n + 1, *mp = mrs + n + 1, *mps = mp + n + 1;
    size_t m = 0;
    for (size_t i = 0; i < n; i++) {
        const tb_compare_row *q = &v0->rows[i];
        if (!(q->sweeps & (1u << k)) || !isfinite(q->radius_m)) continue;
        mx[m] = k == 0 ? q->bias_deg : k == 1 ? q->amp_deg : q->freq_hz;
        mr[m] = q->radius_m;
        mrs[m] = q->radius_sd_m;
        mp[m] = q->period_s;
        mps[m] = q->period_sd_s;
        m++;
    }
    tb_status st = TB_OK;
    for (int what = 0; what < 2 && st == TB_OK; what++) {
        tb_plot p = tb_plot_default();
        char title[128], path[4300];
        snprintf(title, sizeof title, "Turning %s vs %s", what ? "period" : "radius", k == 0 ? "bias" : k == 1 ? "amplitude" : "frequency");
        p.title = title;
        p.xlabel = XL[k];
        p.ylabel = what ? "turning period (s)" : "turning radius (m)";
        for (int v = 0; v < TB_NVARIANT; v++) {
            const tb_compare_variant *cv = &c->v[v];
            if (!cv->present || cv->curve[k].n == 0) continue;
            tb_plot_add(&p, TB_PLOT_LINE, cv->curve[k].x, what ? cv->curve[k].period_s : cv->curve[k].radius_m,
                        (size_t)cv->curve[k].n, VNAME[v], VCOLOR[v]);
        }
        int e = tb_plot_add(&p, TB_PLOT_ERRBAR, mx, what ? mp : mr, m, "measured (mean, SD)", "#000000");
        if (e >= 0) p.s[e].yerr = what ? mps : mrs;
        snprintf(path, sizeof path, "%s/%s_%s.svg", dir, what ? "period" : "radius", SWEEP_NAME[k]);
        st = tb_plot_save(&p, path);
        // One variant per figure over the bias sweep, as the paper's Figs 4, 10, 12, 13.
        static const char *const FIG[TB_NVARIANT] = {"Fig 4", "Fig 10", "Fig 12", "Fig 13"};
        for (int v = 0; v < TB_NVARIANT && k == 0 && st == TB_OK; v++) {
            const tb_compare_variant *cv = &c->v[v];
            if (!cv->present || cv->curve[0].n == 0) continue;
            tb_plot q = tb_plot_default();
            char t2[160];
            snprintf(t2, sizeof t2, "%s style: %s vs bias, %s", FIG[v], what ? "period" : "radius", VNAME[v]);
            q.title = t2;
            q.xlabel = p.xlabel;
            q.ylabel = p.ylabel;
            tb_plot_add(&q, TB_PLOT_LINE, cv->curve[0].x, what ? cv->curve[0].period_s : cv->curve[0].radius_m,
                        (size_t)cv->curve[0].n, "model", VCOLOR[v]);
            int e2 = tb_plot_add(&q, TB_PLOT_ERRBAR, mx, what ? mp : mr, m, "measured (mean, SD)", "#000000");
            if (e2 >= 0) q.s[e2].yerr = what ? mps : mrs;
            snprintf(path, sizeof path, "%s/%s_bias_%s.svg", dir, what ? "period" : "radius", VNAME[v]);
            st = tb_plot_save(&q, path);
        }
    }
    free(buf);
    return st;
}

static tb_status save_forward_plots(const tb_compare *c, const char *dir)
{
    if (c->nfw == 0) return TB_OK;
    const tb_forward_cmp *fw = &c->fw[0]; // the paper's Fig 11 shows one trial
    static const char *const NAMES[4] = {"forward_x", "forward_y", "forward_path", "forward_err"};
    static const char *const TITLES[4] = {"Forward swimming from rest: X(t)", "Forward swimming from rest: Y(t)",
                                          "Forward swimming from rest: path", "Position error"};
    tb_status st = TB_OK;
    for (int w = 0; w < 4 && st == TB_OK; w++) {
        tb_plot p = tb_plot_default();
        char path[4300], title[256];
        snprintf(title, sizeof title, "%s (%s)", TITLES[w], fw->trial);
        p.title = title;
        p.xlabel = w == 2 ? "X (m)" : "time from first tail beat (s)";
        p.ylabel = w == 0 ? "X (m)" : w == 1 || w == 2 ? "Y (m)" : "|model - measured| (m)";
        p.equal_aspect = w == 2;
        if (w < 3) {
            const double *xs = w == 2 ? fw->x : fw->t, *ys = w == 0 ? fw->x : fw->y;
            tb_plot_add(&p, TB_PLOT_POINTS, xs, ys, fw->n, "measured", "#000000");
        }
        for (int v = 0; v < TB_NVARIANT; v++) {
            if (!fw->err[v]) continue;
            const double *xs = w == 2 ? fw->xm[v] : fw->t;
            const double *ys = w == 0 ? fw->xm[v] : w == 3 ? fw->err[v] : fw->ym[v];
            tb_plot_add(&p, TB_PLOT_LINE, xs, ys, fw->n, VNAME[v], VCOLOR[v]);
        }
        snprintf(path, sizeof path, "%s/%s.svg", dir, NAMES[w]);
        st = tb_plot_save(&p, path);
    }
    return st;
}

tb_status tb_compare_save(const tb_compare *c, const char *dir)
{
    if (mkdir(dir, 0777) != 0 && errno != EEXIST) return tb_fail(TB_ERR_IO, "%s: cannot create: %s", dir, strerror(errno));
    char path[4300];
    tb_outfile o;
    snprintf(path, sizeof path, "%s/compare.json", dir);
    tb_status st = tb_out_open(&o, path);
    if (st) return st;
    tb_compare_write_json(c, o.f);
    if ((st = tb_out_commit(&o))) return st;
    snprintf(path, sizeof path, "%s/compare.csv", dir);
    if ((st = tb_out_open(&o, path))) return st;
    fprintf(o.f, "variant,bias_deg,amp_deg,freq_hz,n,radius_m,radius_sd_m,radius_model_m,radius_err_m,radius_rel,"
                 "period_s,period_sd_s,period_model_s,period_err_s,period_rel,sweeps\n");
    for (int v = 0; v < TB_NVARIANT; v++) {
        const tb_compare_variant *cv = &c->v[v];
        if (!cv->present) continue;
        for (size_t i = 0; i < cv->n; i++) {
            const tb_compare_row *q = &cv->rows[i];
            fprintf(o.f, "%s,%g,%g,%g,%d,", VNAME[v], q->bias_deg, q->amp_deg, q->freq_hz, q->n);
            csv_num(o.f, q->radius_m, ","); csv_num(o.f, q->radius_sd_m, ","); csv_num(o.f, q->radius_model_m, ",");
            csv_num(o.f, q->radius_err_m, ","); csv_num(o.f, q->radius_rel, ","); csv_num(o.f, q->period_s, ",");
            csv_num(o.f, q->period_sd_s, ","); csv_num(o.f, q->period_model_s, ","); csv_num(o.f, q->period_err_s, ",");
            csv_num(o.f, q->period_rel, ",");
            fprintf(o.f, "%s%s%s\n", q->sweeps & 1 ? "b" : "", q->sweeps & 2 ? "a" : "", q->sweeps & 4 ? "f" : "");
        }
    }
    if ((st = tb_out_commit(&o))) return st;
    snprintf(path, sizeof path, "%s/sweeps.csv", dir);
    if ((st = tb_out_open(&o, path))) return st;
    fprintf(o.f, "variant,sweep,n,rms_radius_rel,rms_period_rel,rms_rel\n");
    for (int v = 0; v < TB_NVARIANT; v++) {
        const tb_compare_variant *cv = &c->v[v];
        if (!cv->present) continue;
        for (int k = 0; k < 4; k++) {
            fprintf(o.f, "%s,%s,%d,", VNAME[v], k < 3 ? SWEEP_NAME[k] : "all", k < 3 ? cv->sweep_n[k] : (int)cv->n);
            csv_num(o.f, k < 3 ? cv->sweep_rms_radius_rel[k] : cv->rms_radius_rel, ",");
            csv_num(o.f, k < 3 ? cv->sweep_rms_period_rel[k] : cv->rms_period_rel, ",");
            csv_num(o.f, k < 3 ? cv->sweep_rms_rel[k] : cv->rms_rel, "\n");
        }
    }
    if ((st = tb_out_commit(&o))) return st;
    if (c->nfw) {
        snprintf(path, sizeof path, "%s/forward.csv", dir);
        if ((st = tb_out_open(&o, path))) return st;
        fprintf(o.f, "trial,t,x,y");
        for (int v = 0; v < TB_NVARIANT; v++)
            if (c->fw[0].err[v]) fprintf(o.f, ",x_%s,y_%s,err_%s", VNAME[v], VNAME[v], VNAME[v]);
        fputc('\n', o.f);
        for (size_t k = 0; k < c->nfw; k++) {
            const tb_forward_cmp *fw = &c->fw[k];
            for (size_t i = 0; i < fw->n; i++) {
                fprintf(o.f, "%s,%.6g,", fw->trial, fw->t[i]);
                csv_num(o.f, fw->x[i], ",");
                csv_num(o.f, fw->y[i], "");
                for (int v = 0; v < TB_NVARIANT; v++) {
                    if (!c->fw[0].err[v]) continue;
                    fputc(',', o.f);
                    if (!fw->err[v]) { fputs(",,", o.f); continue; }
                    csv_num(o.f, fw->xm[v][i], ",");
                    csv_num(o.f, fw->ym[v][i], ",");
                    csv_num(o.f, fw->err[v][i], "");
                }
                fputc('\n', o.f);
            }
        }
        if ((st = tb_out_commit(&o))) return st;
    }
    for (int k = 0; k < 3 && st == TB_OK; k++) st = save_sweep_plots(c, dir, k);
    if (st == TB_OK) st = save_forward_plots(c, dir);
    return st;
}
