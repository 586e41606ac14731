// The open library of terms: text form, the forces they add to (5)-(7)
// against closed forms, CVODES forward sensitivities against finite
// differences of whole simulations, and the screening that ranks them.
#include "harness.h"

#include <stddef.h>

#include "effects.h"
#include "screen.h"

// A body with no tail, drag or lift, released at rest: only the term acts.
static tb_status terms_bare_model(const tb_term *t, tb_model *m)
{
    tb_robot rb = tb_robot_default();
    rb.tail_length_m = 0;
    rb.tail_depth_m = 0;
    rb.cd = rb.cl_beta = rb.kd_kgm2 = 0;
    tb_pattern p = tb_pattern_deg(0, 15, 0.9);
    tb_model_opts o = tb_model_opts_default();
    tb_status st = t ? tb_effects_add_term(&o.fx, t) : TB_OK;
    return st ? st : tb_model_init(m, &rb, &p, &o);
}

// Constant force in surge or sway, constant moment in yaw, from rest: the
// body accelerates uniformly, x = F t^2 / (2 m1), y = F t^2 / (2 m2),
// psi = M t^2 / (2 J3) (momentum balance: no other force acts).
static int test_terms_constant_force_closed_form(void)
{
    const char *spec[3] = {"surge:1=0.002", "sway:1=0.002", "yaw:1=1e-5"};
    for (int e = 0; e < 3; e++) {
        tb_term t;
        CHECK_OK(tb_term_parse(spec[e], &t));
        tb_model m;
        CHECK_OK(terms_bare_model(&t, &m));
        tb_sim_opts so = tb_sim_opts_default();
        so.t1_s = 2;
        so.rtol = 1e-10;
        so.atol = 1e-13;
        tb_traj tr;
        CHECK_OK(tb_simulate(&m, &so, &tr));
        double T = tr.col[TB_COL_T][tr.n - 1];
        double got = e == 0 ? tr.col[TB_COL_X][tr.n - 1] : e == 1 ? tr.col[TB_COL_Y][tr.n - 1] : tr.col[TB_COL_PSI][tr.n - 1];
        double mass = e == 0 ? m.m1 : e == 1 ? m.m2 : m.J3;
        double want = t.coef * T * T / (2 * mass);
        double rate = e == 0 ? tr.col[TB_COL_U][tr.n - 1] : e == 1 ? tr.col[TB_COL_V][tr.n - 1] : tr.col[TB_COL_R][tr.n - 1];
        tb_traj_free(&tr);
        CHECK_NEAR(got, want, 1e-7 * fabs(want));
        CHECK_NEAR(rate, t.coef * T / mass, 1e-7 * fabs(t.coef * T / mass));
    }
    return 0;
}

// Two ways of writing one model, simulated with `sim` on one pattern: the
// first (a.csv) against the second (b.csv) and against no term at all
// (c.csv). *worst: their largest distance (m); *moved: the largest distance
// of the first from the model without it. Non-zero when a run or a read fails
// or the tracks differ in length.
static int terms_sim_three(const char *first, const char *second, double *worst, double *moved)
{
    const char *d = tb_test_tmpdir();
    const char *bin = tb_test_bin();
    const char *pat = "--bias-deg 20 --amp-deg 20 --freq-hz 1 --t-end 8";
    const char *opt[3] = {first, second, ""};
    tb_traj tr[3] = {{0}};
    int bad = 0, nread = 0;
    for (int i = 0; i < 3 && !bad; i++) {
        char p[700];
        snprintf(p, sizeof p, "%s/%c.csv", d, 'a' + i);
        bad = tb_test_sh("%s sim %s %s -o %s", bin, pat, opt[i], p) != 0 || tb_traj_read(p, &tr[i]) != TB_OK;
        nread += !bad;
    }
    bad = bad || tr[0].n != tr[1].n || tr[0].n != tr[2].n || tr[0].n <= 100;
    *worst = *moved = 0;
    for (size_t k = 0; !bad && k < tr[0].n; k++) {
        *worst = fmax(*worst, hypot(tr[0].col[TB_COL_X][k] - tr[1].col[TB_COL_X][k], tr[0].col[TB_COL_Y][k] - tr[1].col[TB_COL_Y][k]));
        *moved = fmax(*moved, hypot(tr[0].col[TB_COL_X][k] - tr[2].col[TB_COL_X][k], tr[0].col[TB_COL_Y][k] - tr[2].col[TB_COL_Y][k]));
    }
    for (int i = 0; i < nread; i++) tb_traj_free(&tr[i]);
    return bad;
}

// A linear surge term u with coefficient -b is the linear-drag effect b
// exactly (an independent switch of the same model), through the CLI.
static int test_terms_cli_equals_linear_drag(void)
{
    double worst, moved;
    CHECK(terms_sim_three("--linear-drag 0.01", "--term surge:u=-0.01", &worst, &moved) == 0);
    CHECK(worst < 1e-6);
    CHECK(moved > 1e-3); // the term does act
    return 0;
}

// The library: 72 distinct terms, 24 per equation, each of which formats to
// the canonical text and parses back to itself.
static int test_terms_library_round_trip(void)
{
    tb_term lib[TB_TERM_LIBRARY_SIZE + 4];
    CHECK(tb_term_library(lib, TB_TERM_LIBRARY_SIZE + 4) == 72);
    int per_eq[3] = {0};
    for (int i = 0; i < 72; i++) {
        per_eq[lib[i].eq]++;
        CHECK(tb_term_degree(&lib[i]) <= 2);
        for (int j = 0; j < i; j++) CHECK(!tb_term_same(&lib[i], &lib[j]));
        char buf[TB_TERM_TEXT_MAX];
        tb_term back;
        CHECK_OK(tb_term_parse(tb_term_format(&lib[i], buf, sizeof buf), &back));
        CHECK(tb_term_same(&lib[i], &back));
        char again[TB_TERM_TEXT_MAX];
        CHECK(strcmp(tb_term_format(&back, again, sizeof again), buf) == 0);
    }
    CHECK(per_eq[0] == 24 && per_eq[1] == 24 && per_eq[2] == 24);
    for (int i = 0; i < 72; i++) CHECK(lib[i].pow[5] == 0); // amp is not among the default library's factors
    // A library from a specification: exactly the listed terms, or the full one and more.
    tb_term spec[TB_TERM_LIBRARY_SIZE + 8];
    int ns;
    CHECK_OK(tb_term_library_spec("yaw:r,sway:v*abs(v),yaw:r", spec, TB_TERM_LIBRARY_SIZE + 8, &ns));
    CHECK(ns == 2 && spec[0].eq == TB_EQ_YAW && spec[1].eq == TB_EQ_SWAY);
    CHECK_OK(tb_term_library_spec("+yaw:u*u*u,yaw:r", spec, TB_TERM_LIBRARY_SIZE + 8, &ns));
    CHECK(ns == 73 && tb_term_degree(&spec[72]) == 3);
    // Canonical order whatever the order written; coefficients; values.
    tb_term t;
    CHECK_OK(tb_term_parse("sway:abs(v)*v=-0.8", &t));
    char buf[TB_TERM_TEXT_MAX];
    CHECK(strcmp(tb_term_format(&t, buf, sizeof buf), "sway:v*abs(v)") == 0);
    CHECK_NEAR(t.coef, -0.8, 0);
    double x[TB_TERM_NVAR] = {0.1, -0.5, 2, 0.3, -4, 0.35};
    CHECK_NEAR(tb_term_eval(&t, x), -0.25, 1e-15);
    CHECK_OK(tb_term_parse("yaw:alphadot*r*u*alpha", &t));
    CHECK(strcmp(tb_term_format(&t, buf, sizeof buf), "yaw:u*r*alpha*alphadot") == 0);
    CHECK_NEAR(tb_term_eval(&t, x), 0.1 * 2 * 0.3 * -4, 1e-15);
    CHECK_OK(tb_term_parse("surge:1", &t));
    CHECK(strcmp(tb_term_format(&t, buf, sizeof buf), "surge:1") == 0);
    CHECK_NEAR(tb_term_eval(&t, x), 1, 0);
    return 0;
}

// The factor amp, the trial's commanded tail-beat amplitude (a constant of
// the trial): it formats in its place, abs(amp) is refused, and a term in it
// is exactly a term in 1 with amp folded into the coefficient (20 deg:
// surge:amp=0.01 is surge:1=0.01*0.3490658504), through sim.
static int test_terms_amp_factor(void)
{
    tb_term t;
    CHECK_OK(tb_term_parse("surge:amp*abs(u)*u", &t));
    char buf[TB_TERM_TEXT_MAX];
    CHECK(strcmp(tb_term_format(&t, buf, sizeof buf), "surge:u*amp*abs(u)") == 0);
    CHECK(tb_term_degree(&t) == 3);
    double x[TB_TERM_NVAR] = {-0.1, 0.2, 0.3, 0.4, 0.5, 0.35};
    CHECK_NEAR(tb_term_eval(&t, x), -0.1 * 0.1 * 0.35, 1e-15);
    CHECK(tb_term_parse("sway:abs(amp)", &t) != TB_OK);
    CHECK(strstr(tb_last_error(), "abs(amp)"));
    char folded[64];
    snprintf(folded, sizeof folded, "--term surge:1=%.17g", 0.01 * 20 * M_PI / 180);
    double worst, moved;
    CHECK(terms_sim_three("--term surge:amp=0.01", folded, &worst, &moved) == 0);
    fprintf(stderr, "  surge:amp against surge:1 with amp folded in: %.3g m apart; the term moves the track %.3g m\n", worst, moved);
    CHECK(worst < 1e-9);
    CHECK(moved > 1e-3);
    return 0;
}

// A term that does not parse is a usage error naming the bad factor, in the
// library and on the command lines of sim and synth.
static int test_terms_bad_term_names_factor(void)
{
    struct { const char *spec, *needle; } bad[] = {
        {"sway:v*abz(v)", "'abz(v)'"},   {"sway:v*abs(alpha)", "'abs(alpha)'"}, {"heave:v", "'heave'"},
        {"yaw:r**r", "empty factor 2"}, {"yaw:u*u*u*u*u", "'u' is one too many"}, {"surge:1*u", "'1'"},
        {"sway:abs(v)*abs(v)", "'abs(v)' appears twice"}, {"surge:u=fast", "'fast'"}, {"surge u", "EQ:TERM"},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        tb_term t;
        CHECK(tb_term_parse(bad[i].spec, &t) == TB_ERR_INPUT);
        if (!strstr(tb_last_error(), bad[i].needle)) {
            fprintf(stderr, "  '%s': message '%s' lacks %s\n", bad[i].spec, tb_last_error(), bad[i].needle);
            return 1;
        }
    }
    const char *d = tb_test_tmpdir();
    char out[4096];
    CHECK(tb_test_capture(out, sizeof out, "%s sim --bias-deg 0 --amp-deg 15 --freq-hz 1 --term 'sway:v*abz(v)=1' -o %s/x.csv 2>&1",
                          tb_test_bin(), d) == 2);
    CHECK(strstr(out, "abz(v)") != NULL);
    CHECK(tb_test_capture(out, sizeof out, "%s synth --seed 1 --term 'yaw:r*absr=1' -o %s/s 2>&1", tb_test_bin(), d) == 2);
    CHECK(strstr(out, "'absr'") != NULL);
    CHECK(tb_test_capture(out, sizeof out, "%s discover %s/none.csv --terms 'yaw:r,sway:alpha*abs(alphadot)' 2>&1",
                          tb_test_bin(), d) == 2);
    CHECK(strstr(out, "'abs(alphadot)'") != NULL);
    CHECK(tb_test_capture(out, sizeof out, "%s synth --seed 1 --term 'yaw:r' -o %s/s 2>&1", tb_test_bin(), d) == 2);
    CHECK(strstr(out, "EQ:TERM=COEF") != NULL);
    return 0;
}

// synth --term hides the term: truth.json names it, the campaign differs from
// the one without it, and the term reaches the simulated trials.
static int test_terms_synth_hides_term(void)
{
    const char *d = tb_test_tmpdir();
    const char *bin = tb_test_bin();
    const char *common = "--seed 3 --patterns 2 --reps 1 --duration 4 --noise-mm 0 --missing 0";
    CHECK(tb_test_sh("%s synth %s --effect none -o %s/a 2>/dev/null", bin, common, d) == 0);
    CHECK(tb_test_sh("%s synth %s --term 'yaw:1=1e-4' -o %s/b 2>/dev/null", bin, common, d) == 0);
    char truth[4096];
    CHECK(tb_test_capture(truth, sizeof truth, "cat %s/b/truth.json", d) == 0);
    CHECK(strstr(truth, "\"equation\": \"yaw\", \"term\": \"1\", \"coef\": 0.0001") != NULL);
    char pa[700], pb[700];
    snprintf(pa, sizeof pa, "%s/a/trials/p1_r1.csv", d);
    snprintf(pb, sizeof pb, "%s/b/trials/p1_r1.csv", d);
    tb_traj a, b;
    CHECK_OK(tb_traj_read(pa, &a));
    CHECK_OK(tb_traj_read(pb, &b));
    CHECK(a.n == b.n);
    double dmax = 0;
    for (size_t k = 0; k < a.n; k++)
        if (a.col[TB_COL_OK][k] > 0) dmax = fmax(dmax, hypot(a.col[TB_COL_X][k] - b.col[TB_COL_X][k], a.col[TB_COL_Y][k] - b.col[TB_COL_Y][k]));
    tb_traj_free(&a);
    tb_traj_free(&b);
    CHECK(dmax > 0.005);
    return 0;
}

// Finite-difference derivative of a whole simulation's states at ts with
// respect to parameter `p` (step h), as an independent check of CVODES.
static tb_status terms_fd_sens(const tb_robot *rb, const tb_pattern *pat, const tb_model_opts *mo, const tb_sens_param *p,
                               double h, double hmax, int nsamp, const double *ts, double *out)
{
    double *ys[2];
    tb_status st = TB_OK;
    int n = mo->fx.servo_tau_s > 0 ? 7 : 6;
    ys[0] = malloc((size_t)nsamp * n * sizeof(double));
    ys[1] = malloc((size_t)nsamp * n * sizeof(double));
    for (int s = 0; s < 2 && st == TB_OK; s++) {
        double d = s ? -h : h;
        tb_robot r = *rb;
        tb_model_opts o = *mo;
        if (p->kind == TB_SENS_CD) r.cd += d;
        else if (p->kind == TB_SENS_KD) r.kd_kgm2 += d;
        else if (p->kind == TB_SENS_CL) r.cl_beta += d;
        else if (p->kind == TB_SENS_TAIL_DEPTH) r.tail_depth_m += d;
        else {
            tb_term t = p->term;
            t.coef = d;
            st = tb_effects_add_term(&o.fx, &t);
        }
        tb_model m;
        tb_integrator *it = NULL;
        double y0[7] = {0}, y1[7];
        if (st == TB_OK) st = tb_model_init(&m, &r, pat, &o);
        if (st == TB_OK) st = tb_integrator_create(&m, 1e-11, 1e-14, &it);
        if (st == TB_OK) st = tb_integrator_set_fixed_step(it, hmax);
        if (n == 7) y0[6] = tb_model_tail_periodic(&m, 0);
        if (st == TB_OK) st = tb_integrator_run(it, 0, y0, ts[nsamp - 1], y1, nsamp, ts, ys[s]);
        tb_integrator_destroy(it);
    }
    for (int k = 0; st == TB_OK && k < nsamp * n; k++) out[k] = (ys[0][k] - ys[1][k]) / (2 * h);
    free(ys[0]);
    free(ys[1]);
    return st;
}

// CVODES forward sensitivities (base coefficients, tail depth and library
// terms, one of them already in the model) agree with central differences of
// two full simulations to 1e-4 relative, with and without the servo lag.
static int test_terms_sensitivities_vs_finite_differences(void)
{
    tb_robot rb = tb_robot_default();
    tb_pattern pat = tb_pattern_deg(20, 20, 1.0);
    pat.phase_rad = 0.7;
    const char *terms[] = {"surge:u*abs(u)", "sway:v", "yaw:r", "sway:u*alpha", "yaw:1", "surge:alphadot*alphadot"};
    enum { NT = 6, NP = 4 + NT, NS = 40 };
    tb_sens_param par[NP];
    memset(par, 0, sizeof par);
    par[0].kind = TB_SENS_CD; par[0].scale = 0.2;
    par[1].kind = TB_SENS_KD; par[1].scale = 1e-3;
    par[2].kind = TB_SENS_CL; par[2].scale = 4;
    par[3].kind = TB_SENS_TAIL_DEPTH; par[3].scale = 0.02;
    const double h[NP] = {2e-4, 2e-6, 4e-3, 2e-5, 2e-4, 2e-4, 2e-6, 2e-4, 2e-6, 2e-6};
    for (int i = 0; i < NT; i++) {
        par[4 + i].kind = TB_SENS_TERM;
        CHECK_OK(tb_term_parse(terms[i], &par[4 + i].term));
        par[4 + i].scale = 1e-3;
    }
    double ts[NS];
    for (int k = 0; k < NS; k++) ts[k] = 0.2 * (k + 1);
    for (int servo = 0; servo < 2; servo++) {
        tb_model_opts mo = tb_model_opts_default();
        tb_term own;
        CHECK_OK(tb_term_parse("sway:v=-0.02", &own));
        CHECK_OK(tb_effects_add_term(&mo.fx, &own));
        if (servo) mo.fx.servo_tau_s = 0.08;
        tb_model m;
        CHECK_OK(tb_model_init(&m, &rb, &pat, &mo));
        const int n = m.nstate;
        tb_integrator *it = NULL;
        CHECK_OK(tb_integrator_create(&m, 1e-9, 1e-12, &it));
        double y0[7] = {0}, *ys = malloc(sizeof(double) * NS * n), *dys = malloc(sizeof(double) * NS * n * NP);
        double *fd = malloc(sizeof(double) * NS * n);
        if (n == 7) y0[6] = tb_model_tail_periodic(&m, 0);
        tb_status st = tb_integrator_run_sens(it, 0, y0, NS, ts, ys, NP, par, dys);
        // A plain run after a sensitivity run gives the same states.
        double *ys2 = malloc(sizeof(double) * NS * n), y1[7];
        if (st == TB_OK) st = tb_integrator_run(it, 0, y0, ts[NS - 1], y1, NS, ts, ys2);
        double dstate = 0;
        for (int k = 0; st == TB_OK && k < NS * n; k++) dstate = fmax(dstate, fabs(ys[k] - ys2[k]));
        for (int j = 0; j < NP && st == TB_OK; j++) {
            st = terms_fd_sens(&rb, &pat, &mo, &par[j], h[j], 0, NS, ts, fd);
            double num = 0, den = 0;
            for (int k = 0; k < NS; k++)
                for (int i = 0; i < n; i++) {
                    double a = dys[((size_t)k * NP + j) * n + i], b = fd[k * n + i];
                    num += (a - b) * (a - b);
                    den += b * b;
                }
            double rel = sqrt(num / den);
            if (getenv("TB_TERMS_DEBUG")) fprintf(stderr, "  servo %d p%d rel %.2g |fd| %.3g\n", servo, j, rel, sqrt(den));
            if (!(rel < 1e-4)) {
                fprintf(stderr, "  servo %d parameter %d: relative difference %.3g (|fd| %.3g)\n", servo, j, rel, sqrt(den));
                st = TB_ERR_SOLVER;
            }
        }
        free(ys); free(ys2); free(dys); free(fd);
        tb_integrator_destroy(it);
        CHECK_OK(st);
        CHECK(dstate < 1e-6);
    }
    return 0;
}

// Fixed steps: the states agree with a tight adaptive solve to 1e-5 m (a
// trial of 20 s at 30 Hz from rest, with and without the servo lag), and the
// stacked sensitivities are the derivative of the fixed-step solution itself:
// they agree with its central differences at a step of 1e-7 relative to
// 1e-6, where an adaptive solve's own differences at that step are noise.
static int test_terms_fixed_step_smooth(void)
{
    const double HFIX = 0.035; // the step docs/design.md measures (one step per sample at 30 Hz)
    tb_robot rb = tb_robot_default();
    tb_pattern pat = tb_pattern_deg(30, 25, 1.5);
    pat.phase_rad = 0.3;
    enum { NP = 3, NS = 600 };
    tb_sens_param par[NP];
    memset(par, 0, sizeof par);
    par[0].kind = TB_SENS_CD; par[0].scale = 0.2;
    par[1].kind = TB_SENS_TERM; par[1].scale = 1e-3;
    CHECK_OK(tb_term_parse("yaw:r", &par[1].term));
    par[2].kind = TB_SENS_CL; par[2].scale = 4;
    const double h[NP] = {1e-7 * 0.2, 1e-7 * 1e-3, 1e-7 * 4};
    double ts[NS];
    for (int k = 0; k < NS; k++) ts[k] = (k + 1) / 30.0;
    for (int servo = 0; servo < 2; servo++) {
        tb_model_opts mo = tb_model_opts_default();
        if (servo) mo.fx.servo_tau_s = 0.1;
        tb_model m;
        CHECK_OK(tb_model_init(&m, &rb, &pat, &mo));
        const int n = m.nstate;
        double y0[7] = {0}, y1[7];
        if (n == 7) y0[6] = tb_model_tail_periodic(&m, 0);
        double *ya = malloc(sizeof(double) * NS * n), *yf = malloc(sizeof(double) * NS * n);
        double *dys = malloc(sizeof(double) * NS * n * NP), *fd = malloc(sizeof(double) * NS * n);
        tb_integrator *it = NULL;
        CHECK_OK(tb_integrator_create(&m, 1e-12, 1e-14, &it));
        tb_status st = tb_integrator_run(it, 0, y0, ts[NS - 1], y1, NS, ts, ya);
        if (st == TB_OK) st = tb_integrator_set_fixed_step(it, HFIX);
        if (st == TB_OK) st = tb_integrator_run(it, 0, y0, ts[NS - 1], y1, NS, ts, yf);
        double dpos = 0;
        for (int k = 0; st == TB_OK && k < NS; k++) dpos = fmax(dpos, hypot(ya[k * n] - yf[k * n], ya[k * n + 1] - yf[k * n + 1]));
        if (st == TB_OK) st = tb_integrator_run_sens(it, 0, y0, NS, ts, ya, NP, par, dys);
        double dstate = 0;
        for (int k = 0; st == TB_OK && k < NS * n; k++) dstate = fmax(dstate, fabs(ya[k] - yf[k]));
        tb_integrator_destroy(it);
        double worst[2] = {0, 0};
        for (int a = 0; a < 2; a++)
            for (int j = 0; j < NP && st == TB_OK; j++) {
                st = terms_fd_sens(&rb, &pat, &mo, &par[j], h[j], a ? 0 : HFIX, NS, ts, fd);
                double num = 0, den = 0;
                for (int k = 0; k < NS; k++)
                    for (int i = 0; i < 2; i++) {
                        double x = dys[((size_t)k * NP + j) * n + i], b = fd[k * n + i];
                        num += (x - b) * (x - b);
                        den += b * b;
                    }
                worst[a] = fmax(worst[a], sqrt(num / den));
                if (getenv("TB_TERMS_DEBUG")) fprintf(stderr, "  servo %d %s p%d rel %.2g\n", servo, a ? "adaptive" : "fixed", j, sqrt(num / den));
            }
        fprintf(stderr, "  servo %d: fixed vs adaptive %.2g m; sensitivities vs differences: fixed %.2g, adaptive %.2g\n",
                servo, dpos, worst[0], worst[1]);
        free(ya); free(yf); free(dys); free(fd);
        CHECK_OK(st);
        CHECK(dpos < 1e-5);
        CHECK(dstate == 0);
        CHECK(worst[0] < 1e-6);
    }
    return 0;
}

// --- screening --------------------------------------------------------------

static void terms_campaign_free(dz_campaign *c)
{
    for (int i = 0; i < c->n; i++) {
        free(c->tr[i].t);
        free(c->tr[i].x);
        free(c->tr[i].y);
    }
    free(c->tr);
    memset(c, 0, sizeof *c);
}

static tb_status terms_campaign_new(dz_campaign *c, int n)
{
    memset(c, 0, sizeof *c);
    c->robot = tb_robot_default();
    c->model = tb_model_opts_default(); // the paper's model (13): a zeroed one leaves out the body motion
    c->rtol = 1e-7;
    c->threads = 2;
    c->tr = calloc((size_t)n, sizeof *c->tr);
    return c->tr ? TB_OK : TB_ERR_NOMEM;
}

static tb_status terms_trial_alloc(dz_trial *t, size_t n)
{
    t->t = malloc(n * sizeof(double));
    t->x = malloc(n * sizeof(double));
    t->y = malloc(n * sizeof(double));
    return t->t && t->x && t->y ? TB_OK : TB_ERR_NOMEM;
}

// The campaign a synth folder holds, read as discovery reads it (positions
// after t_start; the truth file is not read).
static tb_status terms_campaign_load(const char *dir, dz_campaign *c)
{
    char path[1200];
    snprintf(path, sizeof path, "%s/manifest.csv", dir);
    tb_manifest man;
    tb_status st = tb_manifest_read(path, &man);
    if (st) return st;
    if ((st = terms_campaign_new(c, (int)man.n))) {
        tb_manifest_free(&man);
        return st;
    }
    for (size_t i = 0; i < man.n && st == TB_OK; i++) {
        const tb_trial *row = &man.trials[i];
        tb_traj tr;
        if ((st = tb_trial_read_traj(row, &tr))) break;
        dz_trial *t = &c->tr[c->n++];
        t->index = (int)i;
        t->pat = tb_pattern_deg(row->bias_deg, row->amp_deg, row->freq_hz);
        t->pat.phase_rad = row->phase_deg * M_PI / 180;
        st = terms_trial_alloc(t, tr.n);
        for (size_t k = 0; k < tr.n && st == TB_OK; k++) {
            double tt = tr.col[TB_COL_T][k] - row->t_start_s;
            if (tt < -1e-6 || !tb_traj_valid(&tr, k)) continue;
            t->t[t->n] = tt < 0 ? 0 : tt;
            t->x[t->n] = tr.col[TB_COL_X][k];
            t->y[t->n] = tr.col[TB_COL_Y][k];
            t->n++;
        }
        if (t->n > c->nmax) c->nmax = t->n;
        tb_traj_free(&tr);
    }
    tb_manifest_free(&man);
    return st;
}

// The base coefficients fitted to the campaign, as discovery's first step.
// The paper robot's coefficients, no effect, no nuisances (each trial's
// loaded phase and initial state).
static void terms_params_paper(dz_params *p)
{
    tb_robot rb = tb_robot_default();
    memset(p, 0, sizeof *p);
    p->cd = rb.cd;
    p->kd = rb.kd_kgm2;
    p->cl = rb.cl_beta;
    p->tail_d = rb.tail_depth_m;
    p->fx = tb_effects_none();
}

static tb_status terms_fit_base(dz_campaign *c, dz_params *p)
{
    const dz_pdesc d[3] = {*dz_base_pdesc(0), *dz_base_pdesc(1), *dz_base_pdesc(2)}; // discovery's own
    terms_params_paper(p);
    int idx[64];
    for (int i = 0; i < c->n; i++) idx[i] = i;
    dz_fit_result r;
    return dz_fit(c, idx, c->n, p, 3, d, 30, &r);
}

static int terms_screen_finds(const char *hidden, double tol_rel)
{
    tb_term truth;
    CHECK_OK(tb_term_parse(hidden, &truth));
    char dir[1024];
    snprintf(dir, sizeof dir, "%s/%s", tb_test_tmpdir(), hidden);
    for (char *q = dir + strlen(tb_test_tmpdir()) + 1; *q; q++)
        if (*q == ':' || *q == '*' || *q == '=' || *q == '(' || *q == ')') *q = '_';
    tb_synth_opts so = tb_synth_opts_default();
    so.seed = 11;
    so.npatterns = 12; // smaller campaigns do not separate the terms (the sanitizers run fewer cases instead)
    so.reps = 1;
    so.duration_s = 10;
    so.nterms = 1;
    so.term[0] = truth;
    CHECK_OK(tb_synth_campaign(dir, &so, NULL));
    dz_campaign c;
    CHECK_OK(terms_campaign_load(dir, &c));
    dz_params p;
    tb_status st = terms_fit_base(&c, &p);
    tb_term lib[TB_TERM_LIBRARY_SIZE];
    dz_term_rank rk[TB_TERM_LIBRARY_SIZE];
    dz_screen_info info;
    int idx[64];
    for (int i = 0; i < c.n; i++) idx[i] = i;
    tb_term_library(lib, TB_TERM_LIBRARY_SIZE);
    if (st == TB_OK) st = dz_screen_terms_ex(&c, idx, c.n, &p, lib, TB_TERM_LIBRARY_SIZE, NULL, rk, &info);
    // The best few refitted nonlinearly (with the base), as discovery does.
    const dz_pdesc bd[3] = {*dz_base_pdesc(0), *dz_base_pdesc(1), *dz_base_pdesc(2)}; // discovery's own
    dz_fit_result fr[3];
    dz_params fp[3];
    int best = st == TB_OK ? dz_refit_terms(&c, idx, c.n, &p, 3, bd, rk, 3, 30, fr, fp) : st;
    if (best < 0) st = best;
    char meaning[512] = "";
    if (st == TB_OK) st = dz_term_meaning(&c, idx, c.n, &fp[best], &rk[best].term, fr[best].value[3], meaning, sizeof meaning);
    terms_campaign_free(&c);
    CHECK_OK(st);
    for (int i = 0; i < 3; i++)
        fprintf(stderr, "    refit %s: coef %.4g +- %.2g, rss %.5g\n", tb_term_format(&rk[i].term, meaning + 400, 100),
                fr[i].value[3], fr[i].se[3], fr[i].rss);
    char b0[TB_TERM_TEXT_MAX], b1[TB_TERM_TEXT_MAX];
    fprintf(stderr, "  hidden %s: first %s = %.4g +- %.2g (rss %.3g -> %.3g m^2), second %s; %d solves, %ld steps\n  meaning: %s\n",
            hidden, tb_term_format(&rk[0].term, b0, sizeof b0), rk[0].coef_lin, rk[0].se_lin, info.rss_base_lin,
            rk[0].rss_lin, tb_term_format(&rk[1].term, b1, sizeof b1), info.nsolves, info.steps, meaning);
    if (getenv("TB_TERMS_DEBUG"))
        for (int i = 0; i < 8; i++)
            fprintf(stderr, "    %d %s coef %.4g se %.2g gain %.3g corr %.3f\n", i, tb_term_format(&rk[i].term, b0, sizeof b0),
                    rk[i].coef_lin, rk[i].se_lin, rk[i].gain_lin, rk[i].corr_best);
    // The screening puts the hidden term among the best three, significant
    // (F above 25 against the noise left); its nonlinear refit wins, with the
    // coefficient within 3 SE (and tol_rel) of the truth.
    bool top3 = false;
    for (int i = 0; i < 3; i++) top3 = top3 || tb_term_same(&rk[i].term, &truth);
    CHECK(top3);
    CHECK(rk[0].gain_lin > 25 * rk[0].rss_lin / (double)info.nobs);
    CHECK(tb_term_same(&rk[best].term, &truth));
    CHECK_NEAR(fr[best].value[3], truth.coef, fmax(3 * fr[best].se[3], 0.0));
    CHECK_NEAR(fr[best].value[3], truth.coef, tol_rel * fabs(truth.coef));
    CHECK(strstr(meaning, truth.eq == TB_EQ_YAW ? "yaw moment" : truth.eq == TB_EQ_SWAY ? "sway force" : "surge force"));
    return 0;
}

// A hidden library term of each equation, made by synth, is found by the
// screening about the fitted base model and the nonlinear refit of its best
// three, with its coefficient.
static int test_slow_terms_screen_ranks_hidden_term(void)
{
    if (terms_screen_finds("surge:u=-0.012", 0.3)) return 1;
    if (!tb_test_san() && terms_screen_finds("sway:v*abs(v)=-10", 0.3)) return 1;
    if (terms_screen_finds("yaw:r=-2e-4", 0.3)) return 1;
    return 0;
}

// The test's own force, outside the library: a surge drag with exponent 1.5,
// -k u |u|^0.5, on top of the model (integrated here by classical RK4).
static void terms_rhs15(const tb_model *m, double k, double t, const double *y, double *dy)
{
    tb_model_extra ex = {{-k * y[3] * sqrt(fabs(y[3])), 0, 0}};
    tb_model_rhs_extra(m, t, y, &ex, dy, NULL);
}

static tb_status terms_rk4_trial(const tb_pattern *pat, double k, double dur, unsigned long long *rng, dz_trial *t)
{
    tb_robot rb = tb_robot_default();
    tb_model m;
    tb_status st = tb_model_init(&m, &rb, pat, NULL);
    const double fs = 30, h = 1 / (fs * 20);
    const size_t n = (size_t)(dur * fs) + 1;
    if (st == TB_OK) st = terms_trial_alloc(t, n);
    if (st) return st;
    t->pat = *pat;
    double y[6] = {0}, k1[6], k2[6], k3[6], k4[6], yt[6];
    const double th = 2 * M_PI * tb_test_uniform(rng), ox = tb_test_uniform(rng), oy = tb_test_uniform(rng);
    for (size_t s = 0; s < n; s++) {
        t->t[s] = (double)s / fs;
        t->x[s] = ox + cos(th) * y[0] - sin(th) * y[1] + 2.5e-3 * tb_test_normal(rng);
        t->y[s] = oy + sin(th) * y[0] + cos(th) * y[1] + 2.5e-3 * tb_test_normal(rng);
        for (int sub = 0; sub < 20; sub++) {
            double tt = t->t[s] + sub * h;
            terms_rhs15(&m, k, tt, y, k1);
            for (int i = 0; i < 6; i++) yt[i] = y[i] + 0.5 * h * k1[i];
            terms_rhs15(&m, k, tt + 0.5 * h, yt, k2);
            for (int i = 0; i < 6; i++) yt[i] = y[i] + 0.5 * h * k2[i];
            terms_rhs15(&m, k, tt + 0.5 * h, yt, k3);
            for (int i = 0; i < 6; i++) yt[i] = y[i] + h * k3[i];
            terms_rhs15(&m, k, tt + h, yt, k4);
            for (int i = 0; i < 6; i++) y[i] += h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
        }
    }
    t->n = n;
    return TB_OK;
}

// The fit's Jacobian by sensitivities (one CVODES solve per trial, the
// default) against central differences of whole simulations at a tight
// tolerance, on trials that fit every nuisance (phase, u0, v0, r0) with the
// base coefficients and effects that reach the track in each of the ways
// the evaluator has: through the model (C_D, K_D, C_Lbeta, the servo lag's
// extra state, the tail's flexibility), the initial state, the sample
// times (timebase) and the alignment (current). At discovery's tolerance
// (rtol 1e-6) every column within 1e-3 of its norm, and the worst ten times
// closer than the worst of the forward differences (step 0.01) that the fits
// took before (there 3.5e-4 against 1.2e-2).
// Three 4 s trials (RK4 truth) whose phase and initial velocities are
// fitted, with those nuisances' start values in nu.
static tb_status terms_nuisance_campaign(dz_campaign *c, dz_nuis nu[3])
{
    tb_status st = terms_campaign_new(c, 3);
    unsigned long long rng = 7;
    const double pats[3][3] = {{20, 20, 1.0}, {-30, 25, 1.4}, {5, 15, 0.7}};
    for (int i = 0; i < 3 && st == TB_OK; i++) {
        tb_pattern pat = tb_pattern_deg(pats[i][0], pats[i][1], pats[i][2]);
        st = terms_rk4_trial(&pat, 0, 4, &rng, &c->tr[i]);
        c->tr[i].index = i;
        c->tr[i].fit_nu = 1u << DZ_NU_PHASE | 1u << DZ_NU_U | 1u << DZ_NU_V | 1u << DZ_NU_R;
        c->tr[i].start = 'e';
        if (c->tr[i].n > c->nmax) c->nmax = c->tr[i].n;
        c->n++;
        nu[i] = (dz_nuis){{0.4 + 2 * i, 0.05, -0.01, 0.1 * (i - 1)}};
    }
    return st;
}

// The paper's robot as a fit's parameter set, no effect, with the nuisances nu
// (and their SEs' storage nu_se).
static dz_params terms_robot_params(dz_nuis *nu, dz_nuis *nu_se)
{
    const tb_robot rb = tb_robot_default();
    return (dz_params){.cd = rb.cd, .kd = rb.kd_kgm2, .cl = rb.cl_beta, .tail_d = rb.tail_depth_m, .fx = tb_effects_none(),
                       .nu = nu, .nu_se = nu_se};
}

// The fits' start off the robot's coefficients: C_D 30 % high, K_D 20 % low.
static dz_params terms_off_start(dz_nuis *nu, dz_nuis *nu_se)
{
    dz_params p = terms_robot_params(nu, nu_se);
    p.cd *= 1.3;
    p.kd *= 0.8;
    return p;
}

// rss_only (the stability folds' refits) skips the Jacobian after the last
// step and nothing else: the same parameters, nuisances and RSS to the bit,
// one sensitivity solve per trial fewer.
static int test_terms_fit_rss_only_same_fit(void)
{
    dz_campaign c;
    dz_nuis nu0[3], nu[2][3], nu_se[3];
    tb_status st = terms_nuisance_campaign(&c, nu0);
    dz_pdesc d[DZ_MAXP];
    int np = 0;
    dz_desc_add_base(3, d, &np);
    const int idx[3] = {0, 1, 2};
    dz_params p[2];
    dz_fit_result fr[2];
    long nsim[2] = {0, 0};
    c.rtol = 1e-6;
    for (int k = 0; k < 2 && st == TB_OK; k++) {
        memcpy(nu[k], nu0, sizeof nu0);
        p[k] = terms_off_start(nu[k], nu_se);
        c.rss_only = k == 1;
        const long n0 = c.nsim;
        st = dz_fit(&c, idx, 3, &p[k], np, d, 2, &fr[k]);
        nsim[k] = c.nsim - n0;
    }
    c.rss_only = false;
    terms_campaign_free(&c);
    CHECK_OK(st);
    fprintf(stderr, "  RSS %.9g and %.9g; %ld and %ld simulations; %d and %d iterations\n", fr[0].rss, fr[1].rss, nsim[0],
            nsim[1], fr[0].iterations, fr[1].iterations);
    CHECK(fr[0].iterations == 2 && fr[1].iterations == 2);
    CHECK(fr[0].rss == fr[1].rss && p[0].cd == p[1].cd && p[0].kd == p[1].kd && p[0].cl == p[1].cl);
    CHECK(memcmp(nu[0], nu[1], sizeof nu[0]) == 0);
    CHECK(nsim[1] == nsim[0] - 3);
    return 0;
}

// A trial's starting velocities are bounded (ten times anything the robot
// does), and a fit that a step takes past a bound comes back: the bound
// reflects, its column never zero. The three trials start from rest (RK4
// truth, the fitted robot the true one); one trial's u0 and r0 start beyond
// their bounds (0.4 m/s, -6 rad/s). With a clamp there, its columns were
// zero and the fit stayed on the bounds, an RMS far above the 2.5 mm noise.
static int test_terms_fit_start_beyond_bound_returns(void)
{
    dz_campaign c;
    dz_nuis nu[3], nu_se[3];
    tb_status st = terms_nuisance_campaign(&c, nu);
    CHECK_OK(st);
    for (int i = 0; i < 3; i++) nu[i] = (dz_nuis){{0, 0.02, 0, 0}};
    nu[1].v[DZ_NU_U] = 0.4;
    nu[1].v[DZ_NU_R] = -6;
    for (int i = 0; i < 3; i++) c.tr[i].fit_nu = 1u << DZ_NU_U | 1u << DZ_NU_V | 1u << DZ_NU_R; // the phase known (0)
    dz_params p = terms_robot_params(nu, nu_se);
    const int idx[3] = {0, 1, 2};
    dz_fit_result fr;
    c.rtol = 1e-8;
    st = dz_fit(&c, idx, 3, &p, 0, NULL, 150, &fr);
    terms_campaign_free(&c);
    CHECK_OK(st);
    const double rms = sqrt(fr.rss / (double)fr.nobs);
    fprintf(stderr, "  trial 1 from u0 0.4 m/s, r0 -6 rad/s: u0 %.3g +- %.2g m/s, v0 %.3g +- %.2g m/s, r0 %.3g +- %.2g rad/s "
                    "(truth 0); RMS %.3g mm (noise 2.5), %d iterations\n", nu[1].v[DZ_NU_U], nu_se[1].v[DZ_NU_U],
            nu[1].v[DZ_NU_V], nu_se[1].v[DZ_NU_V], nu[1].v[DZ_NU_R], nu_se[1].v[DZ_NU_R], 1e3 * rms, fr.iterations);
    for (int q = DZ_NU_U; q <= DZ_NU_R; q++) CHECK(fabs(nu[1].v[q]) < 3 * nu_se[1].v[q]);
    CHECK(rms < 1.2 * 2.5e-3);
    return 0;
}

// A fit counts as converged when its Gauss-Newton decrement is at most
// 0.01 (the remaining step at most 0.1 SE), and it iterates until then
// (or its cap, or a stall). Two iterations from 30 % off are not
// converged. Where a fit ends before its cap, the verdict is read against
// a refit run on from there: a converged fit gains less than 0.1 residual
// variances and moves no base coefficient by more than 0.1 of its SE; one
// judged not converged goes on to lower the RSS by more than 0.01 residual
// variances (on this campaign Levenberg-Marquardt still stands at 1.5
// times the minimum's RSS after 300 iterations, decrement 168).
static int test_terms_fit_converged_by_decrement(void)
{
    dz_campaign c;
    dz_nuis nu0[3], nu[3][3], nu_se[3];
    tb_status st = terms_nuisance_campaign(&c, nu0);
    dz_pdesc d[DZ_MAXP];
    int np = 0;
    dz_desc_add_base(3, d, &np);
    const int idx[3] = {0, 1, 2}, caps[3] = {2, 60, 60};
    dz_params p[3];
    dz_fit_result fr[3];
    c.rtol = 1e-9;
    for (int k = 0; k < 3 && st == TB_OK; k++) {
        if (k < 2) {
            memcpy(nu[k], nu0, sizeof nu0);
            p[k] = terms_off_start(nu[k], nu_se);
        } else { // on from where GSL stopped
            memcpy(nu[2], nu[1], sizeof nu[1]);
            p[2] = p[1];
            p[2].nu = nu[2];
        }
        st = dz_fit(&c, idx, 3, &p[k], np, d, caps[k], &fr[k]);
    }
    terms_campaign_free(&c);
    CHECK_OK(st);
    const double s2 = fr[1].rss / ((double)fr[1].nobs - 3 - fr[1].n_nuis);
    fprintf(stderr, "  2 iterations: decrement %.3g; GSL stopped after %d: decrement %.3g (converged %d); on: RSS %.6g -> "
                    "%.6g (%.3g residual variances), C_D %.6g -> %.6g (SE %.3g)\n",
            fr[0].decrement, fr[1].iterations, fr[1].decrement, fr[1].converged, fr[1].rss, fr[2].rss,
            (fr[1].rss - fr[2].rss) / s2, p[1].cd, p[2].cd, fr[1].se[0]);
    CHECK(!fr[0].converged && fr[0].decrement > 0.01);
    // It ends by its test, at its cap, or stalled, never earlier (GSL's own
    // step test once ended it at a decrement above 100).
    CHECK(fr[1].converged || fr[1].iterations == caps[1] || fr[1].status == GSL_ENOPROG);
    if (fr[1].converged) { // nothing left to gain, nothing left to move
        CHECK(fr[1].rss - fr[2].rss <= 0.1 * s2);
        CHECK(fabs(p[2].cd - p[1].cd) <= 0.1 * fr[1].se[0]);
        CHECK(fabs(p[2].kd - p[1].kd) <= 0.1 * fr[1].se[1]);
        CHECK(fabs(p[2].cl - p[1].cl) <= 0.1 * fr[1].se[2]);
    } else {
        CHECK(fr[1].rss - fr[2].rss > 0.01 * s2);
    }
    return 0;
}

// A fit stopped at its cap and fitted on (dz_fit_more) is one fit in the
// convergence counts: the continuation's, with both fits' iterations.
static int test_terms_fit_more_counts_once(void)
{
    dz_campaign c;
    dz_nuis nu0[3], nu_se[3];
    tb_status st = terms_nuisance_campaign(&c, nu0);
    dz_pdesc d[DZ_MAXP];
    int np = 0;
    dz_desc_add_base(3, d, &np);
    const int idx[3] = {0, 1, 2};
    dz_params p = terms_off_start(nu0, nu_se);
    dz_convergence conv;
    memset(&conv, 0, sizeof conv);
    c.rtol = 1e-9;
    c.conv = &conv;
    c.fit_kind = TB_FIT_KIND_STEP;
    dz_fit_result fr;
    if (st == TB_OK) st = dz_fit(&c, idx, 3, &p, np, d, 2, &fr);
    const dz_fit_result first = fr;
    const int fits1 = conv.fits, cap1 = conv.at_cap;
    if (st == TB_OK) st = dz_fit_more(&c, idx, 3, &p, np, d, 60, &fr);
    terms_campaign_free(&c);
    CHECK_OK(st);
    fprintf(stderr, "  capped at 2: decrement %.3g (at cap %d); on: %d iterations in all, decrement %.3g, converged %d; "
                    "counted %d fits, %d converged, %d at cap\n", first.decrement, first.at_cap, fr.iterations, fr.decrement,
            fr.converged, conv.fits, conv.converged, conv.at_cap);
    CHECK(fits1 == 1 && cap1 == 1 && first.at_cap && !first.converged && first.iterations == 2);
    CHECK(conv.fits == 1 && fr.iterations > 2 && fr.rss < first.rss);
    CHECK(conv.by_kind[TB_FIT_KIND_STEP][0] == 1);
    CHECK(conv.converged == (fr.converged ? 1 : 0) && conv.at_cap == (fr.at_cap ? 1 : 0));
    CHECK(fr.converged); // 60 more iterations are enough here (the test above: converged within 60 from the start)
    return 0;
}

static int test_terms_fit_jacobian_sensitivities(void)
{
    dz_campaign c;
    dz_nuis nu[3], nu_se[3];
    tb_status st = terms_nuisance_campaign(&c, nu);
    CHECK_OK(st);
    dz_params p = terms_robot_params(nu, nu_se);
    p.fx.servo_tau_s = 0.06;
    p.fx.flex_gain = 0.9;
    p.fx.flex_lag_rad = 0.2;
    p.fx.timebase_scale = 1.02;
    p.fx.current_vx_mps = 0.01;
    p.fx.current_vy_mps = -0.005;
    dz_pdesc d[DZ_MAXP];
    int np = 0;
    dz_desc_add_base(3, d, &np);
    dz_desc_add_effect(TB_EFFECT_SERVO_LAG, d, &np);
    dz_desc_add_effect(TB_EFFECT_TAIL_FLEX, d, &np);
    dz_desc_add_effect(TB_EFFECT_TIMEBASE, d, &np);
    dz_desc_add_effect(TB_EFFECT_CURRENT, d, &np);
    const int idx[3] = {0, 1, 2};
    gsl_matrix *Js = NULL, *Jp = NULL, *Jm = NULL, *Jf = NULL;
    c.rtol = 1e-6; // discovery's default
    st = dz_fit_jacobian(&c, idx, 3, &p, np, d, 0, &Js);
    if (st == TB_OK) st = dz_fit_jacobian(&c, idx, 3, &p, np, d, 1e-2, &Jf);
    c.rtol = 1e-11; // the reference: whole simulations, tight, central
    if (st == TB_OK) st = dz_fit_jacobian(&c, idx, 3, &p, np, d, 1e-4, &Jp);
    if (st == TB_OK) st = dz_fit_jacobian(&c, idx, 3, &p, np, d, -1e-4, &Jm);
    double worst = 0, worst_fd = 0;
    int bad = 0;
    for (size_t j = 0; st == TB_OK && j < Js->size2; j++) {
        double num = 0, num_fd = 0, den = 0;
        for (size_t k = 0; k < Js->size1; k++) {
            double ref = 0.5 * (gsl_matrix_get(Jp, k, j) + gsl_matrix_get(Jm, k, j));
            num += pow(gsl_matrix_get(Js, k, j) - ref, 2);
            num_fd += pow(gsl_matrix_get(Jf, k, j) - ref, 2);
            den += ref * ref;
        }
        double rel = sqrt(num / den), rel_fd = sqrt(num_fd / den);
        const char *name = (int)j < np ? d[j].name : "nuisance";
        if (getenv("TB_TERMS_DEBUG")) fprintf(stderr, "  column %zu (%s): %.2g, fd %.2g\n", j, name, rel, rel_fd);
        if (!(rel < 1e-3)) {
            fprintf(stderr, "  column %zu (%s): sensitivities %.2g from the reference (|col| %.3g)\n", j, name, rel, sqrt(den));
            bad = 1;
        }
        worst = fmax(worst, rel);
        worst_fd = fmax(worst_fd, rel_fd);
    }
    fprintf(stderr, "    worst column: sensitivities %.2g, forward differences (0.01) %.2g, relative to the reference\n", worst,
            worst_fd);
    gsl_matrix_free(Js);
    gsl_matrix_free(Jp);
    gsl_matrix_free(Jm);
    gsl_matrix_free(Jf);
    terms_campaign_free(&c);
    CHECK_OK(st);
    CHECK(!bad);
    CHECK(worst < worst_fd / 10);
    return 0;
}

// A hidden force the library only approximates (surge drag ~ u |u|^0.5) is
// found as its nearest terms: the screening's best is a surge term, and the
// refit winner is u or u|u| (u^2 alike) in surge, opposing the motion.
static int test_slow_terms_screen_nearest_to_outside_force(void)
{
    const double pats[][3] = {{20, 20, 1.0}, {-20, 20, 1.0}, {0, 20, 1.0}, {35, 15, 0.7}, {-35, 25, 1.4}, {10, 25, 0.7},
                              {-45, 20, 1.0}, {30, 25, 1.4}};
    const int np = 8;
    dz_campaign c;
    CHECK_OK(terms_campaign_new(&c, np));
    unsigned long long rng = 99;
    tb_status st = TB_OK;
    for (int i = 0; i < np && st == TB_OK; i++) {
        tb_pattern pat = tb_pattern_deg(pats[i][0], pats[i][1], pats[i][2]);
        pat.phase_rad = 2 * M_PI * tb_test_uniform(&rng);
        st = terms_rk4_trial(&pat, 0.06, 10, &rng, &c.tr[c.n]);
        c.tr[c.n].index = i;
        if (c.tr[c.n].n > c.nmax) c.nmax = c.tr[c.n].n;
        c.n++;
    }
    dz_params p;
    if (st == TB_OK) st = terms_fit_base(&c, &p);
    tb_term lib[TB_TERM_LIBRARY_SIZE];
    dz_term_rank rk[TB_TERM_LIBRARY_SIZE];
    int idx[64];
    for (int i = 0; i < c.n; i++) idx[i] = i;
    tb_term_library(lib, TB_TERM_LIBRARY_SIZE);
    if (st == TB_OK) st = dz_screen_terms(&c, idx, c.n, &p, lib, TB_TERM_LIBRARY_SIZE, rk);
    const dz_pdesc bd[3] = {*dz_base_pdesc(0), *dz_base_pdesc(1), *dz_base_pdesc(2)}; // discovery's own
    dz_fit_result fr[3];
    dz_params fp[3];
    int best = st == TB_OK ? dz_refit_terms(&c, idx, c.n, &p, 3, bd, rk, 3, 30, fr, fp) : st;
    if (best < 0) st = best;
    terms_campaign_free(&c);
    CHECK_OK(st);
    char b[TB_TERM_TEXT_MAX], e[TB_TERM_TEXT_MAX];
    for (int i = 0; i < 3; i++)
        fprintf(stderr, "  screen %d: %s (linearised %.4g), refit %.4g +- %.2g, rss %.5g\n", i, tb_term_format(&rk[i].term, b, sizeof b),
                rk[i].coef_lin, fr[i].value[3], fr[i].se[3], fr[i].rss);
    CHECK(rk[0].term.eq == TB_EQ_SURGE);
    const tb_term *w = &rk[best].term;
    tb_term_format_expr(w, e, sizeof e);
    CHECK(w->eq == TB_EQ_SURGE);
    CHECK(!strcmp(e, "u") || !strcmp(e, "u*abs(u)") || !strcmp(e, "u*u"));
    CHECK(fr[best].value[3] < 0);
    return 0;
}

// meaning: a surge u|u| term of -0.3 qS C_D at straight-swimming states is
// 30 % of the body drag, adding to it; a constant yaw moment reads as a bias.
static int test_terms_meaning_sentence(void)
{
    tb_robot rb = tb_robot_default();
    tb_pattern pat = tb_pattern_deg(0, 15, 1);
    tb_model m;
    CHECK_OK(tb_model_init(&m, &rb, &pat, NULL));
    double x[3 * 5] = {0.05, 0, 0, 0.1, 1, 0.08, 0, 0, -0.2, 0.5, 0.02, 0, 0, 0, -1};
    tb_term t;
    CHECK_OK(tb_term_parse("surge:u*abs(u)", &t));
    char buf[512];
    tb_term_meaning(&t, -0.3 * m.qS * m.cd, &m, 3, x, buf, sizeof buf);
    fprintf(stderr, "  %s\n", buf);
    CHECK(strstr(buf, "a surge force proportional to u|u|, 30 % of the body drag and adding to it: ") == buf);
    tb_term_meaning(&t, 0.5 * m.qS * m.cd, &m, 3, x, buf, sizeof buf);
    CHECK(strstr(buf, "50 % of the body drag and opposing it"));
    CHECK_OK(tb_term_parse("yaw:1", &t));
    double xr[5] = {0.05, 0.01, 0.4, 0.3, 1};
    tb_term_meaning(&t, 1e-5, &m, 1, xr, buf, sizeof buf);
    fprintf(stderr, "  %s\n", buf);
    CHECK(strstr(buf, "a yaw moment that is a constant") && strstr(buf, "bias"));
    return 0;
}

// End to end: tailbeat discover names a term hidden by synth (the truth file
// unread) with its equation, form and coefficient within 3 SE, the library
// given by --terms (the 72 and one more).
static int test_slow_terms_discover_names_hidden_term(void)
{
    if (tb_test_san()) SKIP("a whole discovery under the sanitizers is too slow (the screening tests run there)");
    const char *d = tb_test_tmpdir();
    const char *bin = tb_test_bin();
    CHECK(tb_test_sh("%s synth --term 'yaw:r=-2e-4' --seed 11 --patterns 12 --reps 2 --duration 10 -o %s/c 2>/dev/null", bin, d) == 0);
    CHECK(tb_test_sh("%s discover %s/c/manifest.csv --json --threads 2 --no-stability --max-steps 2 --quiet "
                     "--terms '+yaw:r*r*r' -o %s/out.json", bin, d, d) == 0);
    static char out[1 << 16];
    CHECK(tb_test_capture(out, sizeof out, "cat %s/out.json", d) == 0);
    const char *t = strstr(out, "\"kind\": \"term\"");
    CHECK(t != NULL);
    CHECK(strstr(t, "\"equation\": \"yaw\"") && strstr(t, "\"term\": \"r\""));
    const char *eq = strstr(t, "\"equation\": \"yaw\""), *next = strstr(t + 1, "\"kind\"");
    CHECK(!next || eq < next);
    double coef = tb_test_json_num(t, "coef"), se = tb_test_json_num(strstr(t, "params_se"), "coef");
    fprintf(stderr, "  yaw:r coef %.4g +- %.2g (truth -2e-4)\n", coef, se);
    CHECK(se > 0 && fabs(coef - -2e-4) < 3 * se);
    CHECK(strstr(t, "\"meaning\": \"a yaw moment proportional to r"));
    return 0;
}

// The text of a discovery JSON's "extension" array (malloc'd), or NULL.
static char *extension_text(const char *json)
{
    const char *a = json ? strstr(json, "\"extension\": [") : NULL, *b = a ? strstr(a, "\"extension_note\"") : NULL;
    if (!b) return NULL;
    char *t = malloc((size_t)(b - a) + 1);
    if (t) {
        memcpy(t, a, (size_t)(b - a));
        t[b - a] = '\0';
    }
    return t;
}

// Whether `needle` is in the flat JSON object that starts at obj.
static bool in_object(const char *obj, const char *needle)
{
    const char *end = obj ? strchr(obj, '}') : NULL, *at = obj ? strstr(obj, needle) : NULL;
    return at && end && at < end;
}

// discover --probe fits a step on the side. Probing the hidden term itself
// (a yaw moment in r, the truth file unread) passes with about the held-out
// gain of the leading step, which is that term, fitted by the leading step's
// own path; probing a term in another equation gains less than half of it.
// The probe competes with nothing: both runs' extensions are the same to the
// last digit. A probe that names no step ('none', a bad factor) is a usage
// error.
static int test_slow_terms_discover_probe(void)
{
    const char *d = tb_test_tmpdir();
    const char *bin = tb_test_bin();
    char err[4096];
    CHECK(tb_test_capture(err, sizeof err, "%s discover %s/none.csv --probe 'yaw:r*absr' 2>&1", bin, d) == 2);
    CHECK(strstr(err, "--probe") && strstr(err, "absr"));
    CHECK(tb_test_capture(err, sizeof err, "%s discover %s/none.csv --probe none 2>&1", bin, d) == 2);
    CHECK(strstr(err, "--probe") && strstr(err, "no step"));
    if (tb_test_san()) SKIP("two discoveries under the sanitizers are too slow (the probe's usage errors ran)");
    CHECK(tb_test_sh("%s synth --term 'yaw:r=-6e-4' --seed 12 --patterns 8 --reps 2 --duration 10 -o %s/c 2>/dev/null", bin, d) == 0);
    const char *common = "--json --threads 2 --no-stability --max-steps 1 --quiet --effects current,servo_lag "
                         "--terms 'yaw:r,yaw:u*alpha,sway:v*v,surge:u*abs(u)'";
    CHECK(tb_test_sh("%s discover %s/c/manifest.csv %s --probe yaw:r -o %s/a.json", bin, d, common, d) == 0);
    CHECK(tb_test_sh("%s discover %s/c/manifest.csv %s --probe sway:v*v -o %s/b.json", bin, d, common, d) == 0);
    char path[1100];
    snprintf(path, sizeof path, "%s/a.json", d);
    char *ja = tb_test_slurp(path);
    snprintf(path, sizeof path, "%s/b.json", d);
    char *jb = tb_test_slurp(path);
    char *ea = extension_text(ja), *eb = extension_text(jb);
    const char *pa = ja ? strstr(ja, "\"probe\": {") : NULL, *pb = jb ? strstr(jb, "\"probe\": {") : NULL;
    const char *lead = ea ? strstr(ea, "\"kind\": \"term\"") : NULL;
    int ok = ea && eb && pa && pb && lead;
    double g_lead = ok ? tb_test_json_num(ea, "reduction_pct") : NAN;
    double g_a = ok ? tb_test_json_num(pa, "reduction_pct") : NAN, g_b = ok ? tb_test_json_num(pb, "reduction_pct") : NAN;
    fprintf(stderr, "  leading step's gain %.3g %%; probe yaw:r %.3g %% (%s), sway:v*v %.3g %% (p %.2g)\n", g_lead, g_a,
            in_object(pa, "\"passes\": true") ? "passes" : "does not pass", g_b, pb ? tb_test_json_num(pb, "p_value") : NAN);
    ok = ok && strstr(lead, "\"equation\": \"yaw\"") && strstr(lead, "\"term\": \"r\"") &&
         in_object(pa, "\"step\": \"yaw:r\"") && in_object(pa, "\"fitted\": true") && in_object(pa, "\"passes\": true") &&
         g_lead > 2 && fabs(g_a - g_lead) < 0.25 * g_lead && !(g_b > 0.5 * g_lead) && strcmp(ea, eb) == 0;
    free(ea);
    free(eb);
    free(ja);
    free(jb);
    CHECK(ok);
    return 0;
}

// A coefficient law whose line falls below 0 at one of the campaign's
// patterns (C_D = 0.22 - 10 amp at 15 deg) gives that trial no drag, as the
// model floors an adapted drag, instead of a robot that fails to validate:
// a scorecard campaign stopped there, after its whole extension, its result
// lost.
static int test_law_below_zero_floored(void)
{
    dz_campaign c;
    CHECK_OK(terms_campaign_new(&c, 1));
    c.n = 1;
    c.tr[0].pat = tb_pattern_deg(20, 15, 0.9);
    c.model.drag_floor = true;
    dz_params p;
    terms_params_paper(&p);
    p.law[0][DZ_LAW_AMP] = -10; // (coefficient 0: C_D)
    tb_model m;
    double y0[TB_NSTATE_MAX];
    tb_status st = dz_trial_model(&c, &p, 0, &m, y0);
    fprintf(stderr, "  C_D 0.22 - 10 x 0.26 rad: %s, model C_D %g\n", st ? tb_last_error() : "simulated", st ? NAN : m.cd);
    int ok = st == TB_OK && m.cd == 0;
    c.model.drag_floor = false; // without the floor the robot is refused, and says why
    ok = ok && dz_trial_model(&c, &p, 0, &m, y0) == TB_ERR_INPUT && strstr(tb_last_error(), "cd must be >= 0");
    terms_campaign_free(&c);
    CHECK(ok);
    return 0;
}
