// Physics core: the paper's published numbers, closed-form limits, symmetry,
// and the shooting solution against brute-force simulation.
#include "harness.h"

static tb_status steady_tol(double bias_deg, double amp_deg, double f, const tb_model_opts *o, double rtol,
                            tb_steady *s)
{
    tb_robot rb = tb_robot_default();
    tb_pattern p = tb_pattern_deg(bias_deg, amp_deg, f);
    tb_model m;
    tb_steady_opts so = tb_steady_opts_default();
    if (rtol > 0) { so.rtol = rtol; so.atol = rtol * 1e-2; }
    tb_status st = tb_model_init(&m, &rb, &p, o);
    return st ? st : tb_steady_solve(&m, &so, s);
}

static tb_status steady_for(double bias_deg, double amp_deg, double f, const tb_model_opts *o, tb_steady *s)
{
    return steady_tol(bias_deg, amp_deg, f, o, 0, s);
}

// Sec 3.4: 0.755 mN with body motion, 1.188 mN without (bias 0, 15 deg, 0.9 Hz).
static int test_paper_thrust_sec34(void)
{
    tb_model_opts o = tb_model_opts_default();
    tb_steady s;
    CHECK_OK(steady_for(0, 15, 0.9, &o, &s));
    CHECK(s.straight);
    CHECK_NEAR(s.thrust_n, 0.755e-3, 0.01 * 0.755e-3);
    o.body_motion = false;
    tb_steady s2;
    CHECK_OK(steady_for(0, 15, 0.9, &o, &s2));
    CHECK_NEAR(s2.thrust_n, 1.188e-3, 0.01 * 1.188e-3);
    // Fig 8: ignoring body motion over-estimates the speed by about 25 %.
    double over = s2.speed_mps / s.speed_mps - 1;
    CHECK(over > 0.18 && over < 0.32);
    return 0;
}

// Sec 3.3 / Fig 5: radius about 27.5 cm at bias 20, 15 deg, 0.9 Hz.
static int test_paper_radius_bias20(void)
{
    tb_model_opts o = tb_model_opts_default();
    tb_steady s;
    CHECK_OK(steady_for(20, 15, 0.9, &o, &s));
    CHECK(!s.straight);
    CHECK_NEAR(s.radius_m, 0.275, 0.005);
    return 0;
}

// Figs 4-6: radius nearly independent of amplitude and frequency, period
// falling with both; radius and period falling with bias.
static int test_paper_trends_figs4to6(void)
{
    tb_model_opts o = tb_model_opts_default();
    tb_steady s, prev;
    CHECK_OK(steady_for(20, 5, 0.9, &o, &prev));
    for (double a = 10; a <= 25; a += 5) {
        CHECK_OK(steady_for(20, a, 0.9, &o, &s));
        CHECK(s.period_s < prev.period_s);
        CHECK(fabs(s.radius_m / prev.radius_m - 1) < 0.05);
        prev = s;
    }
    CHECK_OK(steady_for(20, 15, 0.5, &o, &prev));
    for (double f = 0.7; f <= 1.31; f += 0.2) {
        CHECK_OK(steady_for(20, 15, f, &o, &s));
        CHECK(s.period_s < prev.period_s);
        CHECK(fabs(s.radius_m / prev.radius_m - 1) < 0.05);
        prev = s;
    }
    CHECK_OK(steady_for(10, 15, 0.9, &o, &prev));
    for (double b = 15; b <= 40; b += 5) {
        CHECK_OK(steady_for(b, 15, 0.9, &o, &s));
        CHECK(s.radius_m < prev.radius_m);
        CHECK(s.period_s < prev.period_s);
        prev = s;
    }
    return 0;
}

// Kirchhoff coasting: zero tail, no drag or lift -> kinetic energy conserved.
static int test_energy_conserved_coasting(void)
{
    tb_robot rb = tb_robot_default();
    rb.tail_length_m = 0; // no tail at all: no length and no virtual mass
    rb.tail_depth_m = 0;
    rb.cd = rb.cl_beta = rb.kd_kgm2 = 0;
    tb_pattern p = tb_pattern_deg(0, 15, 0.9);
    tb_model m;
    CHECK_OK(tb_model_init(&m, &rb, &p, NULL));
    tb_sim_opts so = tb_sim_opts_default();
    so.has_y0 = true;
    so.y0[3] = 0.1; so.y0[4] = 0.03; so.y0[5] = 0.4;
    so.t1_s = 20;
    so.rtol = 1e-10; so.atol = 1e-12;
    tb_traj tr;
    CHECK_OK(tb_simulate(&m, &so, &tr));
    double e0 = tb_model_energy(&m, so.y0);
    double worst = 0;
    for (size_t i = 0; i < tr.n; i++) {
        double y[6] = {0, 0, 0, tr.col[TB_COL_U][i], tr.col[TB_COL_V][i], tr.col[TB_COL_R][i]};
        double d = fabs(tb_model_energy(&m, y) / e0 - 1);
        if (d > worst) worst = d;
    }
    tb_traj_free(&tr);
    if (!(worst < 1e-7)) fprintf(stderr, "  worst relative energy change %g\n", worst);
    CHECK(worst < 1e-7);
    return 0;
}

// Mirrored bias gives the mirrored orbit.
static int test_mirror_symmetry(void)
{
    tb_model_opts o = tb_model_opts_default();
    for (int drag = 0; drag < 2; drag++) {
        o.drag = drag ? TB_DRAG_ADAPTED : TB_DRAG_FIXED;
        tb_steady a, b;
        // Tight tolerances: any asymmetry left is integration error.
        CHECK_OK(steady_tol(25, 15, 0.9, &o, 1e-11, &a));
        CHECK_OK(steady_tol(-25, 15, 0.9, &o, 1e-11, &b));
        CHECK_NEAR(a.radius_m, b.radius_m, 1e-7 * a.radius_m);
        CHECK_NEAR(a.period_s, b.period_s, 1e-7 * a.period_s);
        CHECK_NEAR(a.yaw_rate_radps, -b.yaw_rate_radps, 1e-7 * fabs(a.yaw_rate_radps));
        CHECK(a.yaw_rate_radps < 0); // positive bias turns clockwise
    }
    return 0;
}

static int test_tolerance_halving(void)
{
    tb_robot rb = tb_robot_default();
    tb_pattern p = tb_pattern_deg(30, 20, 1.1);
    tb_model m;
    CHECK_OK(tb_model_init(&m, &rb, &p, NULL));
    tb_steady_opts so = tb_steady_opts_default();
    tb_steady a, b;
    CHECK_OK(tb_steady_solve(&m, &so, &a));
    so.rtol *= 0.5; so.atol *= 0.5;
    CHECK_OK(tb_steady_solve(&m, &so, &b));
    CHECK(fabs(a.radius_m / b.radius_m - 1) < 1e-6);
    CHECK(fabs(a.period_s / b.period_s - 1) < 1e-6);
    return 0;
}

// Circle through stroboscopic points by the Kasa least-squares fit (an
// independent method from the rigid-motion formula used by the solver).
static void kasa_fit(const double *x, const double *y, int n, double *cx, double *cy, double *r)
{
    double S[3][3] = {{0}}, b[3] = {0};
    for (int i = 0; i < n; i++) {
        double row[3] = {x[i], y[i], 1}, rhs = x[i] * x[i] + y[i] * y[i];
        for (int a = 0; a < 3; a++) { b[a] += row[a] * rhs; for (int c = 0; c < 3; c++) S[a][c] += row[a] * row[c]; }
    }
    // Solve S p = b (Cramer).
    double d = S[0][0] * (S[1][1] * S[2][2] - S[1][2] * S[2][1]) - S[0][1] * (S[1][0] * S[2][2] - S[1][2] * S[2][0]) +
               S[0][2] * (S[1][0] * S[2][1] - S[1][1] * S[2][0]);
    double p[3];
    for (int k = 0; k < 3; k++) {
        double M[3][3];
        memcpy(M, S, sizeof M);
        for (int a = 0; a < 3; a++) M[a][k] = b[a];
        p[k] = (M[0][0] * (M[1][1] * M[2][2] - M[1][2] * M[2][1]) - M[0][1] * (M[1][0] * M[2][2] - M[1][2] * M[2][0]) +
                M[0][2] * (M[1][0] * M[2][1] - M[1][1] * M[2][0])) / d;
    }
    *cx = p[0] / 2; *cy = p[1] / 2;
    *r = sqrt(p[2] + *cx * *cx + *cy * *cy);
}

// The shooting solution agrees with a long brute-force simulation.
static int test_slow_shooting_vs_bruteforce(void)
{
    const double pats[][3] = {{20, 15, 0.9}, {35, 20, 1.2}, {10, 10, 0.6}};
    for (int k = 0; k < 3; k++) {
        tb_robot rb = tb_robot_default();
        tb_pattern p = tb_pattern_deg(pats[k][0], pats[k][1], pats[k][2]);
        tb_model m;
        CHECK_OK(tb_model_init(&m, &rb, &p, NULL));
        tb_steady s;
        CHECK_OK(tb_steady_solve(&m, NULL, &s));
        double T = 1 / p.freq_hz;
        tb_sim_opts so = tb_sim_opts_default();
        so.rtol = 1e-10; so.atol = 1e-12;
        so.dt_out_s = T;        // stroboscopic samples
        so.t1_s = fmax(400 * T, 4 * s.period_s); // many drag time constants
        tb_traj tr;
        CHECK_OK(tb_simulate(&m, &so, &tr));
        // Use the last revolution and a half of stroboscopic points.
        int per_rev = (int)ceil(s.period_s / T);
        int n = per_rev * 3 / 2 + 2;
        CHECK((size_t)n < tr.n / 2);
        const double *x = tr.col[TB_COL_X] + tr.n - n, *y = tr.col[TB_COL_Y] + tr.n - n;
        double cx, cy, r;
        kasa_fit(x, y, n, &cx, &cy, &r);
        // Period from the heading advance over the same points.
        const double *psi = tr.col[TB_COL_PSI] + tr.n - n;
        double period = 2 * M_PI * (n - 1) * T / fabs(psi[n - 1] - psi[0]);
        tb_traj_free(&tr);
        CHECK(fabs(r / s.radius_strobe_m - 1) < 1e-3);
        CHECK(fabs(period / s.period_s - 1) < 1e-3);
    }
    return 0;
}

// Bias-adapted drag (29)-(30) reproduces Table 2's C_D at bias 20 approximately
// and changes the radius in the direction the paper reports (Fig 10).
static int test_adapted_coefficients(void)
{
    tb_robot rb = tb_robot_default();
    tb_pattern p = tb_pattern_deg(20, 15, 0.9);
    tb_model_opts o = tb_model_opts_default();
    o.drag = TB_DRAG_ADAPTED;
    tb_model m;
    CHECK_OK(tb_model_init(&m, &rb, &p, &o));
    double a0 = 20 * M_PI / 180;
    CHECK_NEAR(m.cd, 0.1936 + 0.1412 * a0 * a0, 1e-12);
    CHECK_NEAR(m.kd, 9.655e-4 + 4.383e-4 * a0, 1e-15);
    p = tb_pattern_deg(0, 15, 0.9);
    CHECK_OK(tb_model_init(&m, &rb, &p, &o));
    CHECK_NEAR(m.cd, 0.1936, 1e-12); // Sec 4.1: C_D = 0.1936 at bias 0
    o.lift = TB_LIFT_BIAS;
    o.drag = TB_DRAG_FIXED;
    CHECK_OK(tb_model_init(&m, &rb, &p, &o));
    CHECK_NEAR(m.cl, 0.935, 1e-12);
    CHECK_NEAR(m.cd, 0.2131, 1e-12);
    o.drag = TB_DRAG_ADAPTED; // lift (31) with adaptation needs identified coefficients
    CHECK(tb_model_init(&m, &rb, &p, &o) == TB_ERR_INPUT);
    return 0;
}

static int test_pattern_validation(void)
{
    tb_robot rb = tb_robot_default();
    tb_model m;
    tb_pattern p = tb_pattern_deg(20, 15, 0);
    CHECK(tb_model_init(&m, &rb, &p, NULL) == TB_ERR_INPUT);
    p = tb_pattern_deg(20, 75, 1);
    CHECK(tb_model_init(&m, &rb, &p, NULL) == TB_ERR_INPUT);
    p = tb_pattern_deg(NAN, 15, 1);
    CHECK(tb_model_init(&m, &rb, &p, NULL) == TB_ERR_INPUT);
    p = tb_pattern_deg(20, 15, 1);
    rb.mass_kg = -0.3;
    CHECK(tb_model_init(&m, &rb, &p, NULL) == TB_ERR_INPUT);
    CHECK(strstr(tb_last_error(), "mass") != NULL);
    return 0;
}

// With the servo lag (a fourth periodic state) the shooting can stall at the
// integration's error (failing on about one pattern in ten, with a radius
// good only to 1e-4) unless its tolerances allow for it. Every pattern of a grid over the sweep range and
// servo constants must solve and agree with a solve at 100x tighter
// tolerances; and the orbit must be periodic for the full servo model.
static int test_steady_servo_lag_converges(void)
{
    tb_robot rb = tb_robot_default();
    const double taus[] = {0.02, 0.06, 0.1}, bias[] = {10, 17.5, 25}, amp[] = {5, 10, 15}, freq[] = {0.5, 0.7, 1.1};
    int solved = 0;
    double worst = 0;
    for (int it = 0; it < 3; it++)
        for (int b = 0; b < 3; b++)
            for (int a = 0; a < 3; a++)
                for (int f = 0; f < 3; f++) {
                    tb_pattern p = tb_pattern_deg(bias[b], amp[a], freq[f]);
                    tb_model_opts mo = tb_model_opts_default();
                    mo.fx.servo_tau_s = taus[it];
                    tb_model m;
                    CHECK_OK(tb_model_init(&m, &rb, &p, &mo));
                    tb_steady s, r;
                    tb_steady_opts tight = tb_steady_opts_default();
                    tight.rtol = 1e-10;
                    tight.atol = 1e-12;
                    tight.newton_tol = 1e-10;
                    if (tb_steady_solve(&m, NULL, &s) != TB_OK) {
                        fprintf(stderr, "  tau %g: %s\n", taus[it], tb_last_error());
                        continue;
                    }
                    CHECK_OK(tb_steady_solve(&m, &tight, &r));
                    solved++;
                    worst = fmax(worst, fmax(fabs(s.radius_m / r.radius_m - 1), fabs(s.period_s / r.period_s - 1)));
                }
    fprintf(stderr, "  %d of 81 solved; worst relative difference from the tight solve %.2g\n", solved, worst);
    CHECK(solved == 81);
    CHECK(worst < 1e-4);
    // Independently: the full 7-state model (servo state integrated), started
    // on the solved orbit, returns to it after a cycle and turns by dpsi.
    tb_pattern p = tb_pattern_deg(20, 15, 0.9);
    tb_model_opts mo = tb_model_opts_default();
    mo.fx.servo_tau_s = 0.05;
    tb_model m;
    CHECK_OK(tb_model_init(&m, &rb, &p, &mo));
    CHECK(m.nstate == 7);
    tb_steady s;
    CHECK_OK(tb_steady_solve(&m, NULL, &s));
    tb_integrator *it = NULL;
    CHECK_OK(tb_integrator_create(&m, 1e-11, 1e-13, &it));
    double y0[TB_NSTATE_MAX] = {0}, y1[TB_NSTATE_MAX];
    for (int i = 3; i < 7; i++) y0[i] = s.state[i];
    tb_status st = tb_integrator_run(it, 0, y0, 1 / p.freq_hz, y1, 0, NULL, NULL);
    tb_integrator_destroy(it);
    CHECK_OK(st);
    for (int i = 3; i < 6; i++) CHECK_NEAR(y1[i], y0[i], 1e-7);
    CHECK_NEAR(y1[6], y0[6], 1e-9);
    CHECK_NEAR(y1[2], s.dpsi_rad, 1e-6 * fabs(s.dpsi_rad));
    return 0;
}

// A step budget fails a run that needs more steps than it allows, with the
// solver's status, and changes nothing in one that needs fewer: the same
// states to the bit. The steps a run takes are counted by the integrator
// itself (tb_integrator_steps).
static int test_model_step_budget(void)
{
    tb_robot rb = tb_robot_default();
    tb_pattern p = tb_pattern_deg(20, 15, 0.9);
    tb_model m;
    CHECK_OK(tb_model_init(&m, &rb, &p, NULL));
    enum { NS = 40 };
    double ts[NS], y0[TB_NSTATE_MAX] = {0}, y1[TB_NSTATE_MAX], a[NS * TB_NSTATE_MAX], b[NS * TB_NSTATE_MAX];
    for (int k = 0; k < NS; k++) ts[k] = 0.5 * (k + 1); // 20 s
    tb_integrator *free_it = NULL, *tight = NULL, *loose = NULL;
    CHECK_OK(tb_integrator_create(&m, 1e-10, 1e-13, &free_it));
    CHECK_OK(tb_integrator_create(&m, 1e-10, 1e-13, &tight));
    CHECK_OK(tb_integrator_create(&m, 1e-10, 1e-13, &loose));
    tb_status st = tb_integrator_run(free_it, 0, y0, ts[NS - 1], y1, NS, ts, a);
    const long need = tb_integrator_steps(free_it);
    // A budget of 1000 + 20 s x rate: below the run's need it fails, above it the run is the same.
    const double below = (double)(need - 1000) / 20 - 30, above = (double)(need - 1000) / 20 + 30;
    tb_status st_tight = TB_OK, st_loose = TB_OK;
    if (st == TB_OK && need > 1200) {
        CHECK_OK(tb_integrator_set_step_budget(tight, below > 0 ? below : 0.5));
        CHECK_OK(tb_integrator_set_step_budget(loose, above));
        st_tight = tb_integrator_run(tight, 0, y0, ts[NS - 1], y1, NS, ts, b);
        st_loose = tb_integrator_run(loose, 0, y0, ts[NS - 1], y1, NS, ts, b);
    }
    fprintf(stderr, "  the run takes %ld steps; a budget below: %s; above: %s\n", need, tb_status_str(st_tight),
            tb_status_str(st_loose));
    tb_integrator_destroy(free_it);
    tb_integrator_destroy(tight);
    tb_integrator_destroy(loose);
    CHECK_OK(st);
    CHECK(need > 1200); // (at rtol 1e-10 over 20 s: the budget's base of 1000 steps is not enough)
    CHECK(st_tight == TB_ERR_SOLVER);
    CHECK_OK(st_loose);
    CHECK(memcmp(a, b, (size_t)NS * (size_t)m.nstate * sizeof *a) == 0); // (the rows hold m.nstate states)
    CHECK(tb_integrator_set_step_budget(loose, -1) == TB_ERR_INPUT);
    return 0;
}

// The servo lag in closed form against its lag state: on the periodic
// response from the start (a window of a swimming robot) and from rest, the
// servo standing at the command's start angle (a trial from rest), where the
// closed form adds the transient exp(-t/tau). Both integrate the same tracks.
static int test_model_servo_closed_form(void)
{
    tb_robot rb = tb_robot_default();
    tb_pattern p = tb_pattern_deg(10, 20, 1.2);
    p.phase_rad = 1.1;
    const double taus[2] = {0.005, 0.15};
    enum { NS = 50 };
    double ts[NS];
    for (int k = 0; k < NS; k++) ts[k] = 0.02 + 0.2 * k; // the first sample inside the transient
    for (int rest = 0; rest < 2; rest++)
        for (int i = 0; i < 2; i++) {
            tb_model_opts mo = tb_model_opts_default();
            mo.fx.servo_tau_s = taus[i];
            mo.fx.flex_gain = 0.8;
            mo.fx.flex_lag_rad = 0.3;
            mo.fx.bias_offset_rad = 0.05;
            tb_model m7, m6;
            CHECK_OK(tb_model_init(&m7, &rb, &p, &mo));
            mo.servo_periodic = true;
            mo.servo_from_rest = rest;
            CHECK_OK(tb_model_init(&m6, &rb, &p, &mo));
            CHECK(m7.nstate == 7 && m6.nstate == 6);
            double y0[TB_NSTATE_MAX] = {0}, y1[TB_NSTATE_MAX], ys7[NS * 7], ys6[NS * 6], cmd[3];
            tb_model_tail_cmd(&m7, 0, cmd);
            y0[6] = rest ? cmd[0] : tb_model_tail_periodic(&m7, 0);
            tb_integrator *a = NULL, *b = NULL;
            CHECK_OK(tb_integrator_create(&m7, 1e-10, 1e-13, &a));
            CHECK_OK(tb_integrator_create(&m6, 1e-10, 1e-13, &b));
            tb_status st = tb_integrator_run(a, 0, y0, ts[NS - 1], y1, NS, ts, ys7);
            if (st == TB_OK) st = tb_integrator_run(b, 0, y0, ts[NS - 1], y1, NS, ts, ys6);
            tb_integrator_destroy(a);
            tb_integrator_destroy(b);
            CHECK_OK(st);
            double worst = 0, travel = 0;
            for (int k = 0; k < NS; k++) {
                worst = fmax(worst, hypot(ys7[k * 7] - ys6[k * 6], ys7[k * 7 + 1] - ys6[k * 6 + 1]));
                travel = fmax(travel, hypot(ys6[k * 6], ys6[k * 6 + 1]));
                CHECK_NEAR(ys7[k * 7 + 2], ys6[k * 6 + 2], 1e-6);
            }
            fprintf(stderr, "    %s, tau %.3g s: tracks %.2g m apart over %.2f m\n", rest ? "from rest" : "periodic",
                    taus[i], worst, travel);
            CHECK(travel > 0.05); // the farthest point of the track (it circles)
            CHECK(worst < 1e-6);
            if (rest && i == 1) { // the transient is there: the periodic form is off from rest
                mo.servo_from_rest = false;
                tb_model mp;
                CHECK_OK(tb_model_init(&mp, &rb, &p, &mo));
                CHECK(fabs(tb_model_tail_periodic(&mp, 0) - cmd[0]) > 0.01);
            }
        }
    return 0;
}

// Tiny amplitudes: speed is proportional to amplitude in the small-amplitude
// limit (thrust ~ (A f)^2 against quadratic drag), so 0.01 deg must swim a
// tenth as fast as 0.1 deg. A fixed floor on the residual scale would let
// such patterns "converge" while still accelerating from rest (0.7 % slow at
// 0.01 deg; at 0.001 deg a 2.7 cm radius after one iteration). A pattern the
// solver cannot resolve must fail, never return a small radius.
static int test_steady_tiny_amplitude(void)
{
    tb_model_opts o = tb_model_opts_default();
    tb_steady a, b;
    CHECK_OK(steady_for(0.1, 0.1, 1, &o, &a));
    CHECK_OK(steady_for(0.01, 0.01, 1, &o, &b));
    CHECK_NEAR(b.speed_mps / a.speed_mps, 0.1, 1e-4);
    tb_steady c;
    tb_status st = steady_for(0.001, 0.001, 1, &o, &c);
    CHECK(st != TB_OK || c.straight || c.radius_m > 100);
    if (st) CHECK(strstr(tb_last_error(), "amplitude 0.001 deg"));
    return 0;
}
