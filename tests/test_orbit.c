// Orbit analysis: circle fits against published and closed-form
// values, Monte Carlo calibration of the standard errors, drift detection,
// the model's own trajectories against its shooting solution, bad input, and
// the binary end to end.
#include "harness.h"

// A known orbit: centre c + v t, radius R + weave sin(2 pi f t), angle
// phase + 2 pi t / period (negative period: clockwise), white noise.
typedef struct orbit_spec {
    double R, cx, cy, vx, vy, period, phase;
    double t0, t1, dt;
    double noise, weave_m, weave_hz;
    double missing;  // fraction of samples marked missing (ok = 0)
} orbit_spec;

static orbit_spec spec_default(void)
{
    orbit_spec s = {0};
    s.R = 0.3;
    s.period = 12;
    s.t1 = 24;
    s.dt = 1.0 / 30;
    return s;
}

static tb_status make_orbit(const orbit_spec *s, unsigned long long *rng, tb_traj *tr)
{
    tb_status st = tb_traj_init(tr, 1u << TB_COL_OK);
    size_t n = (size_t)floor((s->t1 - s->t0) / s->dt + 0.5) + 1;
    if (st == TB_OK) st = tb_traj_reserve(tr, n);
    double row[TB_NCOL];
    for (size_t i = 0; i < n && st == TB_OK; i++) {
        double t = s->t0 + (double)i * s->dt, th = s->phase + 2 * M_PI * t / s->period;
        double r = s->R + s->weave_m * sin(2 * M_PI * s->weave_hz * t);
        for (int k = 0; k < TB_NCOL; k++) row[k] = NAN;
        row[TB_COL_T] = t;
        row[TB_COL_X] = s->cx + s->vx * t + r * cos(th) + s->noise * tb_test_normal(rng);
        row[TB_COL_Y] = s->cy + s->vy * t + r * sin(th) + s->noise * tb_test_normal(rng);
        row[TB_COL_OK] = 1;
        if (s->missing > 0 && tb_test_uniform(rng) < s->missing) {
            row[TB_COL_X] = row[TB_COL_Y] = NAN;
            row[TB_COL_OK] = 0;
        }
        st = tb_traj_push(tr, row);
    }
    return st;
}

static tb_orbit_opts opts_window(double from, double to)
{
    tb_orbit_opts o = tb_orbit_opts_default();
    o.t_from_s = from;
    o.t_to_s = to;
    return o;
}

// Tolerance on SE / observed scatter: 20 %, or three times the sampling
// error of an SD from M draws, 1 / sqrt(2 (M - 1)), when M is small (the
// reduced sanitizer run).
static double se_tolerance(int M)
{
    double t = 3 / sqrt(2.0 * (M - 1));
    return t > 0.2 ? t : 0.2;
}

// Gander, Golub & Strebel (BIT 1994), Table/Fig. for their six points:
// geometric fit centre (4.7398, 2.9835), radius 4.7142.
static int test_orbit_ggs_geometric_fit(void)
{
    const double x[] = {1, 2, 5, 7, 9, 3}, y[] = {7, 6, 8, 7, 5, 7};
    double c[3], se[3];
    CHECK_OK(tb_circle_fit(x, y, 6, c, se));
    CHECK_NEAR(c[0], 4.7398, 1e-4);
    CHECK_NEAR(c[1], 2.9835, 1e-4);
    CHECK_NEAR(c[2], 4.7142, 1e-4);
    CHECK(se[0] > 0 && se[2] > 0);
    // At the optimum the residuals are orthogonal to the gradient: sum r_i u_i = 0
    // and sum r_i = 0 (the normal equations of the orthogonal-distance fit).
    double sr = 0, sux = 0;
    for (int i = 0; i < 6; i++) {
        double d = hypot(x[i] - c[0], y[i] - c[1]), r = d - c[2];
        sr += r;
        sux += r * (x[i] - c[0]) / d;
    }
    CHECK_NEAR(sr, 0, 1e-7);
    CHECK_NEAR(sux, 0, 1e-7);
    return 0;
}

// Points exactly on a circle, with a large offset and any scale: the Hyper
// seed and the geometric fit reproduce it, whatever the arc.
static int test_orbit_exact_circles(void)
{
    const double arcs[] = {2 * M_PI, M_PI, M_PI / 2, 0.3};
    for (int a = 0; a < 4; a++)
        for (int sc = -3; sc <= 3; sc += 3) {
            double R = pow(10, sc), cx = 1e3 * R + 7, cy = -2e3 * R, x[50], y[50];
            for (int i = 0; i < 50; i++) {
                double th = 0.4 + arcs[a] * i / 49.0;
                x[i] = cx + R * cos(th);
                y[i] = cy + R * sin(th);
            }
            double h[3];
            tb_circle f;
            CHECK_OK(tb_circle_hyper(x, y, 50, h));
            CHECK_NEAR(h[2] / R, 1, 1e-6);
            CHECK_OK(tb_circle_fit_ex(x, y, 50, &f));
            CHECK_NEAR(f.r_m / R, 1, 1e-8);
            CHECK_NEAR((f.cx_m - cx) / R, 0, 1e-8);
            CHECK_NEAR((f.cy_m - cy) / R, 0, 1e-8);
        }
    // Three points: the circumcircle, (0,0), (2,0), (0,2) -> centre (1,1), r sqrt 2.
    double x3[3] = {0, 2, 0}, y3[3] = {0, 0, 2}, c[3];
    CHECK_OK(tb_circle_fit(x3, y3, 3, c, NULL));
    CHECK_NEAR(c[0], 1, 1e-12);
    CHECK_NEAR(c[1], 1, 1e-12);
    CHECK_NEAR(c[2], sqrt(2), 1e-12);
    return 0;
}

// Noisy arcs of a known circle, full circles down to 90 deg, noise 0.5-5 % of
// R. The bias-corrected geometric radius is unbiased to within 0.1 standard
// errors (checked with the Monte Carlo error of the mean added) and the
// reported SE matches the observed scatter within 20 %. The uncorrected fit
// shows the essential bias sigma^2 / (2 R) the correction removes.
static int test_orbit_mc_circle_fit(void)
{
    const int M = tb_test_san() ? 60 : 400, n = 100;
    const double arcs_deg[] = {360, 180, 90}, noise_rel[] = {0.005, 0.02, 0.05};
    unsigned long long rng = 12345;
    double x[100], y[100];
    for (int a = 0; a < 3; a++)
        for (int k = 0; k < 3; k++) {
            double R = 0.3, sig = noise_rel[k] * R, arc = arcs_deg[a] * M_PI / 180;
            double sum = 0, sum2 = 0, sumraw = 0, sumse = 0;
            for (int m = 0; m < M; m++) {
                for (int i = 0; i < n; i++) {
                    double th = arc * (i + 0.5) / n;
                    x[i] = 1 + R * cos(th) + sig * tb_test_normal(&rng);
                    y[i] = 2 + R * sin(th) + sig * tb_test_normal(&rng);
                }
                tb_circle f;
                CHECK_OK(tb_circle_fit_ex(x, y, n, &f));
                sum += f.r_unbiased_m;
                sum2 += f.r_unbiased_m * f.r_unbiased_m;
                sumraw += f.r_m;
                sumse += f.se[2];
            }
            double mean = sum / M, sd = sqrt((sum2 - M * mean * mean) / (M - 1)), se = sumse / M;
            double bias = mean - R, mc = sd / sqrt(M), tol = se_tolerance(M);
            if (getenv("TB_VERBOSE") || !(fabs(bias) < 0.1 * se + 2.5 * mc) || !(fabs(se / sd - 1) < tol))
                fprintf(stderr, "  arc %g deg, noise %g R: bias %.3g (SE %.3g, MC %.3g), SE/scatter %.3f\n", arcs_deg[a],
                        noise_rel[k], bias, se, mc, se / sd);
            CHECK(fabs(bias) < 0.1 * se + 2.5 * mc);
            CHECK(fabs(se / sd - 1) < tol);
            if (a == 0 && k == 2 && !tb_test_san()) {
                // Essential bias of the plain geometric fit on the full circle.
                CHECK_NEAR(sumraw / M - R, sig * sig / (2 * R), 0.3 * sig * sig / (2 * R) + 2.5 * mc);
            }
        }
    return 0;
}

// The same calibration for the whole analysis on time series (bootstrap SEs
// of radius and period), from 2 revolutions with drift fitted down to a
// quarter turn: bias below 0.1 SE (plus Monte Carlo error), SE within 20 %
// (for a partial orbit the radius SE at least the scatter).
static int test_orbit_mc_orbit_se(void)
{
    const int M = tb_test_san() ? 40 : 400;
    const double turns[] = {2, 1.3, 0.5, 0.25}, noise_rel[] = {0.005, 0.05};
    unsigned long long rng = 777;
    for (int a = 0; a < 4; a++)
        for (int k = 0; k < 2; k++) {
            orbit_spec s = spec_default();
            s.noise = noise_rel[k] * s.R;
            s.t1 = turns[a] * s.period;
            s.dt = s.t1 / 149; // 150 samples
            tb_orbit_opts o = opts_window(s.t0, s.t1);
            o.bootstrap = tb_test_san() ? 50 : 200;
            double sr = 0, sr2 = 0, ser = 0, sp = 0, sp2 = 0, sep = 0;
            for (int m = 0; m < M; m++) {
                tb_traj tr;
                tb_orbit r;
                CHECK_OK(make_orbit(&s, &rng, &tr));
                o.seed = (unsigned long)m + 1;
                tb_status st = tb_orbit_fit(&tr, &o, &r);
                tb_traj_free(&tr);
                CHECK_OK(st);
                CHECK(!r.straight);
                sr += r.radius_m; sr2 += r.radius_m * r.radius_m; ser += r.radius_se_m;
                sp += r.period_s; sp2 += r.period_s * r.period_s; sep += r.period_se_s;
            }
            double mr = sr / M, sdr = sqrt((sr2 - M * mr * mr) / (M - 1)), se_r = ser / M;
            double mp = sp / M, sdp = sqrt((sp2 - M * mp * mp) / (M - 1)), se_p = sep / M;
            double tol = se_tolerance(M);
            if (getenv("TB_VERBOSE") || !(fabs(se_r / sdr - 1) < tol) || !(fabs(se_p / sdp - 1) < tol))
                fprintf(stderr, "  %g turns, noise %g R: radius bias %.3g (SE %.3g) SE/scatter %.3f; "
                        "period bias %.3g (SE %.3g) SE/scatter %.3f\n", turns[a], noise_rel[k], mr - s.R, se_r,
                        se_r / sdr, mp - s.period, se_p, se_p / sdp);
            // Under a turn the radius SE also holds the drift that the arc
            // cannot exclude (none here): at least the scatter, not equal to it.
            bool partial = turns[a] < 1;
            CHECK(fabs(mr - s.R) < 0.1 * (partial ? sdr : se_r) + 2.5 * sdr / sqrt(M));
            if (partial) CHECK(se_r / sdr > 1 - tol);
            else CHECK(fabs(se_r / sdr - 1) < tol);
            CHECK(fabs(se_p / sdp - 1) < tol);
        }
    return 0;
}

// A trochoid with a known drift: each draw's drift lies within 2 SE (in 95 %
// of draws, allowing the binomial spread), and the drift is flagged.
static int test_orbit_trochoid_drift(void)
{
    const int M = tb_test_san() ? 30 : 200;
    orbit_spec s = spec_default();
    s.vx = 0.003;
    s.vy = -0.002;
    s.t1 = 36;
    s.noise = 0.005;
    tb_orbit_opts o = opts_window(0, s.t1);
    unsigned long long rng = 99;
    int within = 0, flagged = 0;
    for (int m = 0; m < M; m++) {
        tb_traj tr;
        tb_orbit r;
        CHECK_OK(make_orbit(&s, &rng, &tr));
        tb_status st = tb_orbit_fit(&tr, &o, &r);
        tb_traj_free(&tr);
        CHECK_OK(st);
        CHECK(isfinite(r.drift_se_vx_mps) && r.drift_se_vx_mps > 0);
        if (fabs(r.drift_vx_mps - s.vx) < 2 * r.drift_se_vx_mps && fabs(r.drift_vy_mps - s.vy) < 2 * r.drift_se_vy_mps)
            within++;
        flagged += r.drift_significant;
        // The centre is reported at t_center.
        if (m == 0) {
            CHECK_NEAR(r.center_x_m, s.cx + s.vx * r.t_center_s, 4 * r.center_se_x_m);
            CHECK_NEAR(r.center_y_m, s.cy + s.vy * r.t_center_s, 4 * r.center_se_y_m);
            CHECK_NEAR(r.radius_m, s.R, 4 * r.radius_se_m);
        }
    }
    // Both components inside 2 SE: 0.95^2 = 0.90 expected.
    double p = 0.9025, lo = p - 3 * sqrt(p * (1 - p) / M);
    if (getenv("TB_VERBOSE")) fprintf(stderr, "  within 2 SE: %d/%d, flagged %d\n", within, M, flagged);
    CHECK(within >= lo * M);
    CHECK(flagged == M);
    return 0;
}

// A fixed orbit: significant drift reported in at most 5 % of noisy draws,
// with a tail-beat weave and tracking noise. With white noise alone the test
// is exactly sized (5 % expected), so there the observed rate may exceed 5 %
// by its binomial error (2 SE) and no more.
static int test_orbit_no_drift_false_alarms(void)
{
    const int M = tb_test_san() ? 100 : 400;
    for (int weave = 1; weave >= 0; weave--) {
        orbit_spec s = spec_default();
        s.t1 = 36;
        s.noise = 0.005;
        s.weave_m = weave ? 0.01 : 0;
        s.weave_hz = 0.9;
        tb_orbit_opts o = opts_window(0, s.t1);
        o.freq_hz = weave ? 0.9 : NAN;
        unsigned long long rng = 4242;
        int flagged = 0;
        for (int m = 0; m < M; m++) {
            tb_traj tr;
            tb_orbit r;
            CHECK_OK(make_orbit(&s, &rng, &tr));
            o.seed = (unsigned long)m;
            tb_status st = tb_orbit_fit(&tr, &o, &r);
            tb_traj_free(&tr);
            CHECK_OK(st);
            flagged += r.drift_significant;
        }
        if (getenv("TB_VERBOSE")) fprintf(stderr, "  weave %d: false alarms %d/%d\n", weave, flagged, M);
        if (weave) CHECK(flagged <= 0.05 * M);
        else CHECK(flagged <= (0.05 + 2 * sqrt(0.05 * 0.95 / M)) * M);
        // And not absurdly conservative (the test keeps its power).
        if (!weave) CHECK(flagged >= 0.01 * M);
    }
    return 0;
}

// Trajectories of the model itself, with a few millimetres of tracking noise,
// from rest (start-up transient included): the automatic window, the fits
// and the angle regression give the radius and period of the Newton-shooting
// steady state within 0.5 %, through the weave and cycle-averaged.
static int test_orbit_model_vs_steady(void)
{
    const double pats[][3] = {{20, 15, 0.9}, {-30, 20, 1.1}, {40, 20, 1.2}};
    int npat = tb_test_san() ? 1 : 3;
    unsigned long long rng = 2024;
    for (int k = 0; k < npat; k++) {
        tb_robot rb = tb_robot_default();
        tb_pattern p = tb_pattern_deg(pats[k][0], pats[k][1], pats[k][2]);
        tb_model m;
        CHECK_OK(tb_model_init(&m, &rb, &p, NULL));
        tb_steady ss;
        CHECK_OK(tb_steady_solve(&m, NULL, &ss));
        CHECK(!ss.straight);
        tb_sim_opts so = tb_sim_opts_default();
        so.t1_s = 40 + 4 * ss.period_s;
        tb_traj tr;
        CHECK_OK(tb_simulate(&m, &so, &tr));
        for (size_t i = 0; i < tr.n; i++) {
            tr.col[TB_COL_X][i] += 0.003 * tb_test_normal(&rng);
            tr.col[TB_COL_Y][i] += 0.003 * tb_test_normal(&rng);
        }
        CHECK_OK(tb_traj_set_meta_num(&tr, "freq_hz", pats[k][2]));
        for (int avg = 0; avg < 2; avg++) {
            tb_orbit_opts o = tb_orbit_opts_default();
            o.cycle_average = avg;
            tb_orbit r;
            tb_status st = tb_orbit_fit(&tr, &o, &r);
            if (st) tb_traj_free(&tr);
            CHECK_OK(st);
            if (getenv("TB_VERBOSE"))
                fprintf(stderr, "  %g/%g/%g avg %d: R %.6g vs %.6g (SE %.2g), T %.6g vs %.6g (SE %.2g), from %.3g s, %s\n",
                        pats[k][0], pats[k][1], pats[k][2], avg, r.radius_m, ss.radius_m, r.radius_se_m, r.period_s,
                        ss.period_s, r.period_se_s, r.t_from_s, r.warning);
            CHECK(!r.straight);
            CHECK(fabs(r.radius_m / ss.radius_m - 1) < 0.005);
            CHECK(fabs(r.period_s / ss.period_s - 1) < 0.005);
            CHECK(r.t_from_s > 5);               // the start-up transient is dropped
            CHECK(r.yaw_sign * ss.yaw_rate_radps > 0); // turning sense
            CHECK(r.nrev >= 3);
            CHECK(!r.drift_significant || fabs(r.drift_vx_mps) < 1e-4); // still water
        }
        tb_traj_free(&tr);
    }
    return 0;
}

// A synthetic start-up transient (radius and turn rate relaxing to steady
// values with a 3 s time constant) is dropped; --from/--to override it.
static int test_orbit_window(void)
{
    tb_traj tr;
    CHECK_OK(tb_traj_init(&tr, 0));
    unsigned long long rng = 5;
    double R = 0.25, w0 = 2 * M_PI / 10, th = 0, row[TB_NCOL];
    for (int k = 0; k < TB_NCOL; k++) row[k] = NAN;
    for (int i = 0; i <= 60 * 30; i++) {
        double t = i / 30.0, relax = exp(-t / 3);
        double r = R * (1 + 2 * relax);
        th += w0 * (1 - 0.6 * relax) / 30;
        row[TB_COL_T] = t;
        row[TB_COL_X] = r * cos(th) + 0.002 * tb_test_normal(&rng);
        row[TB_COL_Y] = r * sin(th) + 0.002 * tb_test_normal(&rng);
        CHECK_OK(tb_traj_push(&tr, row));
    }
    CHECK_OK(tb_traj_set_meta_num(&tr, "freq_hz", 1.0));
    tb_orbit r;
    tb_orbit_opts o = tb_orbit_opts_default();
    tb_status st = tb_orbit_fit(&tr, &o, &r);
    if (st == TB_OK && getenv("TB_VERBOSE")) fprintf(stderr, "  from %g s, R %g (SE %g), T %g\n", r.t_from_s, r.radius_m, r.radius_se_m, r.period_s);
    // Steady to 2 % (the detection's tolerance) once exp(-t/3) < 0.01: t > 14 s.
    if (st == TB_OK && !(r.t_from_s > 8 && r.t_from_s < 30)) st = tb_fail(TB_ERR_INPUT, "window from %g s", r.t_from_s);
    if (st == TB_OK && !(fabs(r.radius_m / R - 1) < 0.003)) st = tb_fail(TB_ERR_INPUT, "radius %g", r.radius_m);
    if (st == TB_OK && !(fabs(r.period_s / 10 - 1) < 0.003)) st = tb_fail(TB_ERR_INPUT, "period %g", r.period_s);
    // The override: exactly the samples in [from, to].
    o.t_from_s = 20;
    o.t_to_s = 50;
    if (st == TB_OK) st = tb_orbit_fit(&tr, &o, &r);
    tb_traj_free(&tr);
    CHECK_OK(st);
    CHECK(r.t_from_s >= 20 && r.t_from_s < 20 + 1.0 / 30);
    CHECK(r.t_to_s <= 50 && r.t_to_s > 50 - 1.0 / 30);
    CHECK(r.n_used == 901);
    return 0;
}

// Missing samples (ok = 0, empty x and y) are skipped: the count used is the
// number of valid samples, and the result is unchanged within its SE.
static int test_orbit_missing_samples(void)
{
    orbit_spec s = spec_default();
    s.t1 = 30;
    s.noise = 0.004;
    s.missing = 0.3;
    unsigned long long rng = 31;
    tb_traj tr;
    CHECK_OK(make_orbit(&s, &rng, &tr));
    // A long gap of 3 s as well (the robot hidden).
    size_t valid = 0;
    for (size_t i = 0; i < tr.n; i++) {
        if (tr.col[TB_COL_T][i] > 10 && tr.col[TB_COL_T][i] < 13) {
            tr.col[TB_COL_OK][i] = 0;
            tr.col[TB_COL_X][i] = tr.col[TB_COL_Y][i] = NAN;
        }
        valid += tr.col[TB_COL_OK][i] > 0.5;
    }
    tb_orbit_opts o = opts_window(0, s.t1);
    tb_orbit r;
    tb_status st = tb_orbit_fit(&tr, &o, &r);
    tb_traj_free(&tr);
    CHECK_OK(st);
    CHECK(r.n_used == valid);
    CHECK_NEAR(r.radius_m, s.R, 4 * r.radius_se_m);
    CHECK_NEAR(r.period_s, s.period, 4 * r.period_se_s);
    CHECK_NEAR(r.revolutions, 2.5, 0.01);
    CHECK(r.nrev == 2);
    return 0;
}

// Less than a revolution: a result, a warning, and a wider uncertainty than
// the same sampling over two revolutions.
static int test_orbit_partial_revolution(void)
{
    orbit_spec s = spec_default();
    s.noise = 0.003;
    unsigned long long rng = 8;
    tb_traj tr;
    tb_orbit full, part;
    s.t1 = 24;
    CHECK_OK(make_orbit(&s, &rng, &tr));
    tb_orbit_opts o = opts_window(0, s.t1);
    tb_status st = tb_orbit_fit(&tr, &o, &full);
    tb_traj_free(&tr);
    CHECK_OK(st);
    s.t1 = 7.2; // 0.6 revolution
    CHECK_OK(make_orbit(&s, &rng, &tr));
    o = opts_window(0, s.t1);
    st = tb_orbit_fit(&tr, &o, &part);
    tb_traj_free(&tr);
    CHECK_OK(st);
    CHECK(!part.straight);
    CHECK(strstr(part.warning, "less than one revolution") != NULL);
    CHECK(full.warning[0] == '\0' || strstr(full.warning, "less than") == NULL);
    CHECK_NEAR(part.revolutions, 0.6, 0.01);
    CHECK(part.radius_se_m > 1.5 * full.radius_se_m);
    CHECK(part.period_se_s > 1.5 * full.period_se_s);
    CHECK_NEAR(part.radius_m, s.R, 4 * part.radius_se_m);
    CHECK(!isfinite(part.drift_vx_mps)); // drift is not identifiable from a partial turn
    return 0;
}

// Straight swimming with a tail-beat weave: reported as straight, with its
// speed, heading drift and a radius lower bound, not as a huge circle; a
// gently curving path (R = 20 m) too, and its lower bound holds.
static int test_orbit_straight(void)
{
    unsigned long long rng = 3;
    const double Rtrue[] = {INFINITY, 20};
    for (int k = 0; k < 2; k++) {
        tb_traj tr;
        CHECK_OK(tb_traj_init(&tr, 0));
        double row[TB_NCOL], v = 0.08;
        for (int c = 0; c < TB_NCOL; c++) row[c] = NAN;
        for (int i = 0; i <= 20 * 30; i++) {
            double t = i / 30.0, s = v * t, lat = 0.01 * sin(2 * M_PI * 0.9 * t), x, y;
            if (isfinite(Rtrue[k])) {
                double a = s / Rtrue[k];
                x = (Rtrue[k] - lat) * sin(a);
                y = Rtrue[k] - (Rtrue[k] - lat) * cos(a);
            } else {
                x = s;
                y = lat;
            }
            row[TB_COL_T] = t;
            row[TB_COL_X] = 0.2 + x + 0.002 * tb_test_normal(&rng);
            row[TB_COL_Y] = -0.1 + y + 0.002 * tb_test_normal(&rng);
            CHECK_OK(tb_traj_push(&tr, row));
        }
        CHECK_OK(tb_traj_set_meta_num(&tr, "freq_hz", 0.9));
        tb_orbit r;
        tb_status st = tb_orbit_fit(&tr, NULL, &r);
        tb_traj_free(&tr);
        CHECK_OK(st);
        if (getenv("TB_VERBOSE")) fprintf(stderr, "  R %g: speed %g, drift %g +- %g, lower bound %g; %s\n", Rtrue[k], r.speed_mps, r.heading_drift_radps, r.heading_drift_se_radps, r.radius_lower_bound_m, r.warning);
        CHECK(r.straight);
        CHECK(isnan(r.radius_m) && isnan(r.period_s));
        CHECK(strstr(r.warning, "straight") != NULL);
        CHECK_NEAR(r.speed_mps, v, 0.02 * v);
        CHECK(r.radius_lower_bound_m > 2);    // informative: far beyond the pool
        CHECK(r.radius_lower_bound_m < Rtrue[k]); // and a true bound
        CHECK_NEAR(r.heading_drift_radps, isfinite(Rtrue[k]) ? v / Rtrue[k] : 0, 4 * r.heading_drift_se_radps);
    }
    return 0;
}

// The paper's yardstick protocol on a known circle: the line through the
// leftmost and rightmost points is the horizontal diameter, so every chord
// AB is 2 R long and takes half a period (closed form).
static int test_orbit_yardstick(void)
{
    orbit_spec s = spec_default();
    s.cx = 0.4;
    s.cy = -0.2;
    s.t1 = 40;
    s.dt = 1.0 / 60;
    s.period = -12; // clockwise
    unsigned long long rng = 1;
    tb_traj tr;
    CHECK_OK(make_orbit(&s, &rng, &tr));
    tb_orbit_opts o = opts_window(0, s.t1);
    o.protocol = TB_ORBIT_YARDSTICK;
    tb_orbit r;
    tb_status st = tb_orbit_fit(&tr, &o, &r);
    tb_traj_free(&tr);
    CHECK_OK(st);
    CHECK(strstr(r.method, "yardstick") != NULL);
    // Starting on the line at the rightmost point, the robot crosses it at
    // t = 6, 12, ..., 36 s: five complete half-plane sojourns between crossings.
    if (r.nchord != 5) fprintf(stderr, "  %d chords\n", r.nchord);
    CHECK(r.nchord == 5);
    CHECK_NEAR(r.yard_line_m[1], s.cy, 1e-3 * s.R); // the line is the diameter
    CHECK_NEAR(r.yard_line_m[3], s.cy, 1e-3 * s.R);
    for (int k = 0; k < r.nchord; k++) {
        CHECK_NEAR(fabs(r.chord_bx_m[k] - r.chord_ax_m[k]), 2 * s.R, 1e-4 * s.R);
        CHECK_NEAR(r.chord_tb_s[k] - r.chord_ta_s[k], 6, 1e-3);
    }
    CHECK_NEAR(r.radius_m, s.R, 1e-4 * s.R);
    CHECK_NEAR(r.period_s, 12, 2e-3);
    CHECK(r.yaw_sign < 0);
    // The fit is still reported alongside.
    CHECK_NEAR(r.radius_fit_m, s.R, 1e-9);
    CHECK_NEAR(r.period_fit_s, 12, 1e-6);
    return 0;
}

// Cycle averaging: a weaving circle (1.5 cm at the tail-beat frequency) and
// a box of one beat that spans 0.5 rad of orbit; the box's gain on the orbit
// (G, a closed form) is divided out, so the radius is R, not R G.
static int test_orbit_cycle_average(void)
{
    orbit_spec s = spec_default();
    s.period = 12;
    s.t1 = 36;
    s.weave_m = 0.015;
    s.weave_hz = 1 / (0.5 * 12 / (2 * M_PI)); // one beat = 0.5 rad of orbit
    unsigned long long rng = 2;
    tb_traj tr;
    CHECK_OK(make_orbit(&s, &rng, &tr));
    tb_orbit_opts o = opts_window(0, s.t1);
    o.cycle_average = true;
    o.freq_hz = s.weave_hz;
    tb_orbit avg, raw, none;
    tb_status st = tb_orbit_fit(&tr, &o, &avg);
    o.cycle_average = false;
    if (st == TB_OK) st = tb_orbit_fit(&tr, &o, &raw);
    // Without the frequency, cycle averaging is refused with a reason.
    o.cycle_average = true;
    o.freq_hz = NAN;
    tb_status st2 = tb_orbit_fit(&tr, &o, &none);
    tb_traj_free(&tr);
    CHECK_OK(st);
    CHECK(st2 == TB_ERR_INPUT && strstr(tb_last_error(), "freq") != NULL);
    CHECK(strstr(avg.method, "cycle-averaged") != NULL);
    // The uncorrected averaged radius would be R sin(0.25)/0.25 = 0.9896 R.
    CHECK_NEAR(avg.radius_m, s.R, 2e-4 * s.R);
    CHECK_NEAR(avg.period_s, 12, 1e-4);
    // Noise-free weave: the averaged path is a clean circle, the raw one is not.
    if (getenv("TB_VERBOSE")) fprintf(stderr, "  rms avg %g raw %g, R avg %.8g raw %.8g\n", avg.rms_residual_m, raw.rms_residual_m, avg.radius_m, raw.radius_m);
    CHECK(avg.rms_residual_m < 0.1 * raw.rms_residual_m);
    // Through the weave: its mean over a non-integer number of beats (37.7)
    // leaves ~ a / (2 pi 37.7) = 6e-5 m.
    CHECK_NEAR(raw.radius_m, s.R, 5e-4 * s.R);
    return 0;
}

// Too few valid points is an error that says how many were found and needed.
static int test_orbit_too_few_points(void)
{
    orbit_spec s = spec_default();
    s.t1 = 40 * s.dt;
    s.missing = 0; // 41 samples, 30 of them then removed
    unsigned long long rng = 1;
    tb_traj tr;
    CHECK_OK(make_orbit(&s, &rng, &tr));
    for (size_t i = 0; i < 30; i++) { tr.col[TB_COL_OK][i] = 0; tr.col[TB_COL_X][i] = NAN; }
    tb_orbit r;
    tb_status st = tb_orbit_fit(&tr, NULL, &r);
    tb_traj_free(&tr);
    CHECK(st == TB_ERR_INPUT);
    CHECK(strstr(tb_last_error(), "11 valid samples") != NULL);
    CHECK(strstr(tb_last_error(), "30 missing") != NULL);
    CHECK(strstr(tb_last_error(), "at least 20") != NULL);
    return 0;
}

// Bad trajectories given through the API: clear errors or a labelled
// degenerate result, never a crash.
static int test_orbit_bad_input_api(void)
{
    tb_traj tr;
    tb_orbit r;
    double row[TB_NCOL];
    for (int k = 0; k < TB_NCOL; k++) row[k] = NAN;
    // Empty.
    CHECK_OK(tb_traj_init(&tr, 0));
    CHECK(tb_orbit_fit(&tr, NULL, &r) == TB_ERR_INPUT);
    CHECK(strstr(tb_last_error(), "0 valid samples") != NULL);
    // All points identical.
    for (int i = 0; i < 50; i++) { row[TB_COL_T] = i; row[TB_COL_X] = 0.5; row[TB_COL_Y] = 0.25; CHECK_OK(tb_traj_push(&tr, row)); }
    CHECK(tb_orbit_fit(&tr, NULL, &r) == TB_ERR_INPUT);
    CHECK(strstr(tb_last_error(), "same position") != NULL);
    // Collinear points: straight, labelled degenerate.
    for (size_t i = 0; i < tr.n; i++) { tr.col[TB_COL_X][i] = 0.01 * (double)i; tr.col[TB_COL_Y][i] = 0.02 * (double)i; }
    CHECK_OK(tb_orbit_fit(&tr, NULL, &r));
    CHECK(r.straight && isnan(r.radius_m));
    CHECK(strstr(r.warning, "collinear") != NULL);
    // Duplicate and decreasing times.
    tr.col[TB_COL_T][10] = tr.col[TB_COL_T][9];
    CHECK(tb_orbit_fit(&tr, NULL, &r) == TB_ERR_INPUT);
    CHECK(strstr(tb_last_error(), "sample 10") != NULL);
    tr.col[TB_COL_T][10] = 8;
    CHECK(tb_orbit_fit(&tr, NULL, &r) == TB_ERR_INPUT);
    tr.col[TB_COL_T][10] = NAN;
    CHECK(tb_orbit_fit(&tr, NULL, &r) == TB_ERR_INPUT);
    CHECK(strstr(tb_last_error(), "not finite") != NULL);
    tr.col[TB_COL_T][10] = 10;
    // NaN positions are missing samples; all missing is "0 valid".
    for (size_t i = 0; i < tr.n; i++) tr.col[TB_COL_X][i] = NAN;
    CHECK(tb_orbit_fit(&tr, NULL, &r) == TB_ERR_INPUT);
    CHECK(strstr(tb_last_error(), "0 valid samples (50 missing)") != NULL);
    // Bad options.
    tb_orbit_opts o = tb_orbit_opts_default();
    o.t_from_s = 5;
    o.t_to_s = 2;
    CHECK(tb_orbit_fit(&tr, &o, &r) == TB_ERR_INPUT);
    o = tb_orbit_opts_default();
    o.freq_hz = -1;
    CHECK(tb_orbit_fit(&tr, &o, &r) == TB_ERR_INPUT);
    tb_traj_free(&tr);
    // Circle fits on degenerate sets.
    double x[3] = {0, 1, 2}, y[3] = {0, 1, 2}, c[3];
    CHECK(tb_circle_fit(x, y, 3, c, NULL) == TB_ERR_INPUT);
    CHECK(tb_circle_fit(x, y, 2, c, NULL) == TB_ERR_INPUT);
    return 0;
}

// Writes a file under the test's temporary directory; returns its path.
static const char *orbit_write_file(const char *name, const char *text)
{
    static char path[1024];
    snprintf(path, sizeof path, "%s/%s", tb_test_tmpdir(), name);
    return tb_test_write(path, text) == 0 ? path : NULL;
}

// Bad files through the real binary: exit 1 with a message naming the file
// (and the line), exit 2 for bad usage, never a crash.
static int test_orbit_bad_input_cli(void)
{
    const char *bin = tb_test_bin();
    char out[4096];
    struct { const char *name, *text, *msg; } cases[] = {
        {"empty.csv", "", "empty.csv"},
        {"nocol.csv", "t,x\n0,1\n1,2\n", "'y' missing"},
        {"back.csv", "t,x,y\n0,1,1\n2,1,2\n1,2,2\n", "back.csv:4"},
        {"dup.csv", "t,x,y\n0,1,1\n1,1,2\n1,2,2\n", "not after"},
        {"nanrows.csv", "t,x,y,ok\n0,nan,nan,0\n1,,,0\n2,nan,nan,0\n", "0 valid samples (3 missing)"},
        {"nanok.csv", "t,x,y,ok\n0,1,1,1\n1,nan,1,1\n", "nanok.csv:3: x is 'nan'"},
        {"nant.csv", "t,x,y\n0,1,1\nnan,nan,nan\n", "nant.csv:3"},
        {"same.csv", "t,x,y\n0,1,1\n1,1,1\n2,1,1\n3,1,1\n4,1,1\n5,1,1\n6,1,1\n7,1,1\n8,1,1\n9,1,1\n10,1,1\n"
                     "11,1,1\n12,1,1\n13,1,1\n14,1,1\n15,1,1\n16,1,1\n17,1,1\n18,1,1\n19,1,1\n20,1,1\n", "same position"},
        {"text.csv", "t,x,y\n0,1,abc\n", "text.csv:2"},
    };
    for (size_t k = 0; k < sizeof cases / sizeof cases[0]; k++) {
        const char *p = orbit_write_file(cases[k].name, cases[k].text);
        CHECK(p != NULL);
        int rc = tb_test_capture(out, sizeof out, "'%s' orbit '%s' --json 2>&1", bin, p);
        if (rc != 1 || !strstr(out, cases[k].msg)) fprintf(stderr, "  %s: rc %d: %s\n", cases[k].name, rc, out);
        CHECK(rc == 1);
        CHECK(strstr(out, cases[k].msg) != NULL);
    }
    CHECK(tb_test_capture(out, sizeof out, "'%s' orbit /nonexistent/traj.csv 2>&1", bin) == 1);
    CHECK(tb_test_capture(out, sizeof out, "'%s' orbit 2>&1", bin) == 2);
    CHECK(tb_test_capture(out, sizeof out, "'%s' orbit x.csv --protocol hand 2>&1", bin) == 2);
    CHECK(tb_test_capture(out, sizeof out, "'%s' orbit x.csv --bootstrap -3 2>&1", bin) == 2);
    CHECK(tb_test_capture(out, sizeof out, "'%s' orbit x.csv --from 5 --to 1 2>&1", bin) == 2);
    CHECK(tb_test_capture(out, sizeof out, "'%s' orbit x.csv --bogus 2>&1", bin) == 2);
    CHECK(tb_test_capture(out, sizeof out, "'%s' orbit --help", bin) == 0);
    CHECK(strstr(out, "--protocol") != NULL && strstr(out, "--cycle-average") != NULL);
    return 0;
}

// End to end: a tracked-looking CSV (ok column, missing frames, metadata)
// through the real binary, JSON read back and compared with the known orbit.
static int test_orbit_cli_end_to_end(void)
{
    orbit_spec s = spec_default();
    s.t1 = 40;
    s.cx = 0.9;
    s.cy = 0.8;
    s.vx = 0.002;
    s.noise = 0.003;
    s.weave_m = 0.008;
    s.weave_hz = 0.9;
    s.missing = 0.05;
    unsigned long long rng = 77;
    tb_traj tr;
    CHECK_OK(make_orbit(&s, &rng, &tr));
    CHECK_OK(tb_traj_set_meta_num(&tr, "freq_hz", 0.9));
    char path[1024], svg[1024], json[1024];
    snprintf(path, sizeof path, "%s/traj.csv", tb_test_tmpdir());
    snprintf(svg, sizeof svg, "%s/orbit.svg", tb_test_tmpdir());
    snprintf(json, sizeof json, "%s/orbit.json", tb_test_tmpdir());
    tb_status st = tb_traj_save(path, &tr);
    tb_traj_free(&tr);
    CHECK_OK(st);
    const char *bin = tb_test_bin();
    static char out[65536];
    int rc = tb_test_capture(out, sizeof out, "'%s' orbit '%s' --json --plot '%s' --from 0 2>/dev/null", bin, path, svg);
    CHECK(rc == 0);
    const char *keys[] = {"radius_m", "radius_se_m", "period_s", "period_se_s", "center_x", "center_y", "drift_vx",
                          "drift_vy", "revolutions", "t_from", "t_to"};
    for (size_t k = 0; k < sizeof keys / sizeof keys[0]; k++) CHECK(isfinite(tb_test_json_num(out, keys[k])));
    double R = tb_test_json_num(out, "radius_m"), Rse = tb_test_json_num(out, "radius_se_m");
    double T = tb_test_json_num(out, "period_s"), Tse = tb_test_json_num(out, "period_se_s");
    double vx = tb_test_json_num(out, "drift_vx"), vxse = tb_test_json_num(out, "drift_se_vx");
    double tc = tb_test_json_num(out, "t_center");
    CHECK_NEAR(R, s.R, 4 * Rse);
    CHECK_NEAR(T, s.period, 4 * Tse);
    CHECK_NEAR(vx, s.vx, 4 * vxse);
    CHECK_NEAR(tb_test_json_num(out, "center_x"), s.cx + s.vx * tc, 0.005);
    CHECK_NEAR(tb_test_json_num(out, "revolutions"), 40.0 / 12, 0.02);
    CHECK(strstr(out, "\"drift_significant\": true") != NULL);
    CHECK(strstr(out, "\"method\": \"geometric fit through the weave, drifting centre\"") != NULL);
    FILE *f = fopen(svg, "r");
    CHECK(f != NULL);
    char head[256] = {0};
    size_t got = fread(head, 1, sizeof head - 1, f);
    fclose(f);
    CHECK(got > 0 && strstr(head, "<svg") != NULL);
    // -o, text output, the other options.
    CHECK(tb_test_sh("'%s' orbit '%s' --json -o '%s' --cycle-average --no-drift --bootstrap 50 --seed 3 2>/dev/null", bin, path, json) == 0);
    f = fopen(json, "r");
    CHECK(f != NULL);
    got = fread(out, 1, sizeof out - 1, f);
    out[got] = '\0';
    fclose(f);
    CHECK(strstr(out, "cycle-averaged path, fixed centre") != NULL);
    CHECK(strstr(out, "\"drift_vx\": null") != NULL);
    CHECK(tb_test_json_num(out, "bootstrap") == 50);
    // A fixed centre on a drifting orbit (7 cm over the record) is the wrong
    // model: the radius is a little off and the blocks grow with the misfit.
    CHECK_NEAR(tb_test_json_num(out, "radius_m"), s.R, 0.01);
    CHECK(tb_test_json_num(out, "block_len") > 34);
    rc = tb_test_capture(out, sizeof out, "'%s' orbit '%s' --protocol yardstick --json --plot '%s'", bin, path, svg);
    CHECK(rc == 0);
    CHECK(strstr(out, "yardstick protocol") != NULL);
    CHECK_NEAR(tb_test_json_num(out, "radius_m"), s.R, 0.01);
    CHECK_NEAR(tb_test_json_num(out, "period_s"), s.period, 0.3);
    rc = tb_test_capture(out, sizeof out, "'%s' orbit '%s' --from 5 --to 30 --bootstrap 0", bin, path);
    CHECK(rc == 0);
    CHECK(strstr(out, "radius_m: ") != NULL && strstr(out, "naive") != NULL);
    CHECK(strstr(out, "window: 5") != NULL);
    return 0;
}

// Autocorrelated tracking error (AR(1), correlation time ~1 s, as a blob
// tracker wandering over the body gives): the bootstrap SEs of radius and
// period still match the scatter, where the naive ones fall short by more
// than half.
static int test_orbit_autocorrelated_noise(void)
{
    const int M = 300; // cheap enough for the sanitizer run too
    const double rho = exp(-1.0 / 30), sig = 0.006;
    unsigned long long rng = 6060;
    double stat[2][2][3] = {{{0}}}; // [naive/boot][radius/period][sum, sum2, sum se]
    for (int m = 0; m < M; m++) {
        orbit_spec s = spec_default();
        s.t1 = 30;
        tb_traj tr;
        CHECK_OK(make_orbit(&s, &rng, &tr));
        double ex = 0, ey = 0;
        for (size_t i = 0; i < tr.n; i++) {
            ex = rho * ex + sig * sqrt(1 - rho * rho) * tb_test_normal(&rng);
            ey = rho * ey + sig * sqrt(1 - rho * rho) * tb_test_normal(&rng);
            tr.col[TB_COL_X][i] += ex;
            tr.col[TB_COL_Y][i] += ey;
        }
        for (int b = 0; b < 2; b++) {
            tb_orbit_opts o = opts_window(0, s.t1);
            o.bootstrap = b ? 200 : 0;
            o.seed = (unsigned long)m + 1;
            tb_orbit r;
            tb_status st = tb_orbit_fit(&tr, &o, &r);
            if (st) tb_traj_free(&tr);
            CHECK_OK(st);
            double v[2] = {r.radius_m, r.period_s}, se[2] = {r.radius_se_m, r.period_se_s};
            for (int k = 0; k < 2; k++) {
                stat[b][k][0] += v[k];
                stat[b][k][1] += v[k] * v[k];
                stat[b][k][2] += se[k];
            }
        }
        tb_traj_free(&tr);
    }
    for (int k = 0; k < 2; k++) {
        double ratio[2];
        for (int b = 0; b < 2; b++) {
            double mean = stat[b][k][0] / M, sd = sqrt((stat[b][k][1] - M * mean * mean) / (M - 1));
            ratio[b] = stat[b][k][2] / M / sd;
        }
        if (getenv("TB_VERBOSE")) fprintf(stderr, "  %s: SE/scatter naive %.3f, bootstrap %.3f\n", k ? "period" : "radius", ratio[0], ratio[1]);
        CHECK(ratio[0] < 0.5);
        CHECK(fabs(ratio[1] - 1) < se_tolerance(M));
    }
    return 0;
}

// More revolutions than the per-revolution arrays hold: capped, not overrun
// (the sanitizer run checks the bounds), with the whole record still used.
static int test_orbit_many_revolutions(void)
{
    orbit_spec s = spec_default();
    s.period = 1;
    s.t1 = 300;
    s.dt = 0.02;
    s.noise = 0.002;
    unsigned long long rng = 12;
    tb_traj tr;
    CHECK_OK(make_orbit(&s, &rng, &tr));
    tb_orbit_opts o = opts_window(0, s.t1);
    o.protocol = TB_ORBIT_YARDSTICK;
    tb_orbit r;
    tb_status st = tb_orbit_fit(&tr, &o, &r);
    tb_traj_free(&tr);
    CHECK_OK(st);
    CHECK(r.nrev == TB_ORBIT_MAX_REV);
    CHECK(r.nchord == TB_ORBIT_MAX_REV);
    CHECK_NEAR(r.revolutions, 300, 0.01);
    CHECK_NEAR(r.period_fit_s, 1, 4 * r.period_fit_se_s);
    CHECK_NEAR(r.radius_m, s.R, 4 * r.radius_se_m);
    return 0;
}

// An uncalibrated track (px, py, ok = 1, no x, y) given to orbit: the error
// says why no sample is usable instead of only "0 valid samples (N missing)".
static int test_orbit_uncalibrated_track_message(void)
{
    char path[700];
    snprintf(path, sizeof path, "%s/px.csv", tb_test_tmpdir());
    FILE *f = fopen(path, "w");
    CHECK(f);
    fputs("t,x,y,px,py,ok\n", f);
    for (int i = 0; i < 40; i++) fprintf(f, "%g,,,%d,100,1\n", i / 30.0, 100 + i);
    fclose(f);
    tb_traj tr;
    CHECK_OK(tb_traj_read(path, &tr));
    tb_orbit r;
    tb_orbit_opts o = tb_orbit_opts_default();
    tb_status st = tb_orbit_fit(&tr, &o, &r);
    tb_traj_free(&tr);
    CHECK(st == TB_ERR_INPUT);
    CHECK(strstr(tb_last_error(), "0 valid samples (40 missing)") && strstr(tb_last_error(), "uncalibrated track"));
    return 0;
}

// --- single stages of tb_orbit_fit on hand-made inputs (src/orbit_int.h) ---
#include "orbit_int.h"

// A noiseless circle of radius R about a centre moving at (vx, vy), traversed
// at speed v (negative: clockwise), sampled at the given times.
static tb_status stage_circle(tb_traj *tr, const double *t, size_t n, double cx, double cy, double vx, double vy,
                              double R, double v, double tcen)
{
    tb_status st = tb_traj_init(tr, 0);
    double row[TB_NCOL];
    for (int k = 0; k < TB_NCOL; k++) row[k] = NAN;
    for (size_t i = 0; i < n && st == TB_OK; i++) {
        double th = 0.3 + v / R * t[i], tau = t[i] - tcen;
        row[TB_COL_T] = t[i];
        row[TB_COL_X] = cx + vx * tau + R * cos(th);
        row[TB_COL_Y] = cy + vy * tau + R * sin(th);
        st = tb_traj_push(tr, row);
    }
    return st;
}

// Runs the period stage on the circle about its true centre, unwrapping with
// the guess omega0 (NaN: none); returns the period (s) and sets *revs, *sign.
static double stage_period(const tb_traj *tr, const double *par, int np, double omega0, double *revs, double *sign)
{
    static tb_orbit r;
    orbit_fit s;
    tb_orbit_opts o = tb_orbit_opts_default();
    o.t_from_s = -1e9; // no start-up transient to look for
    double T = NAN;
    if (orbit_init(&s, tr, &o, &r) == TB_OK && orbit_samples(&s, tr) == TB_OK && orbit_window(&s) == TB_OK) {
        memcpy(s.par, par, sizeof s.par);
        s.np = np;
        s.omega = omega0;
        if (orbit_period(&s) == TB_OK) T = 2 * M_PI / fabs(s.omega);
        *revs = r.revolutions;
        *sign = r.yaw_sign;
    }
    orbit_free(&s);
    return T;
}

// The period stage: the angle about a circle traversed at speed v grows at
// v / R, so the period is 2 pi R / v exactly, whatever the sampling times
// (irregular, with a gap of 0.7 turn), the sense and the centre's drift. The
// guessed rate is what carries the turns across the gap: without it the gap
// loses one.
static int test_orbit_period_stage(void)
{
    enum { N = 1500 };
    static double t[N];
    size_t n = 0;
    for (int i = 0; i < N; i++) {
        double ti = i / 25.0 + 0.012 * sin(1.7 * i); // jittered, still increasing
        if (ti > 20 && ti < 31) continue;            // 11 s gap: 0.7 of a 15.7 s turn
        t[n++] = ti;
    }
    double R = 0.3, v = 0.12, T = 2 * M_PI * R / v, dur = t[n - 1] - t[0], tcen = 0.5 * (t[0] + t[n - 1]);
    for (int sense = -1; sense <= 1; sense += 2) {
        for (int np = 3; np <= 5; np += 2) {
            double vx = np == 5 ? 0.004 : 0, vy = np == 5 ? -0.003 : 0;
            double par[TB_GP_MAX] = {0.5, -0.2, R, vx, vy};
            tb_traj tr;
            CHECK_OK(stage_circle(&tr, t, n, par[0], par[1], vx, vy, R, sense * v, tcen));
            double revs = NAN, sign = NAN;
            double Tg = stage_period(&tr, par, np, 0.8 * sense * v / R, &revs, &sign);
            double revs0, sign0, T0 = stage_period(&tr, par, np, NAN, &revs0, &sign0);
            tb_traj_free(&tr);
            CHECK_NEAR(Tg, T, 1e-9 * T);
            CHECK_NEAR(revs, dur / T, 1e-9);
            CHECK(sign == sense);
            CHECK(fabs(T0 / T - 1) > 0.05);
        }
    }
    return 0;
}

// Runs samples and window on a track; returns the window's first time (s).
static double stage_window(const tb_traj *tr, char *warning, size_t cap)
{
    static tb_orbit r;
    orbit_fit s;
    double t0 = NAN;
    if (orbit_init(&s, tr, NULL, &r) == TB_OK && orbit_samples(&s, tr) == TB_OK && orbit_window(&s) == TB_OK) t0 = s.t[0];
    snprintf(warning, cap, "%s", r.warning);
    orbit_free(&s);
    return t0;
}

// The window stage on a track with a known end of the transient: straight
// swimming until T0, then a circle joined tangentially at the same speed,
// one tail-beat cycle a second (blocks of 1 s). The straight part is
// dropped, and no more than the reach of the detection's five-block running
// mean of the turn rate after it (the first block centroid clear of it is
// T0 + 5.5 blocks). A circle from the start loses nothing; a `t_start`
// metadata later than the detection wins; a record of fewer than 12 blocks
// keeps everything and says so.
static int test_orbit_window_stage(void)
{
    double T0 = 20, v = 0.1, R = 0.3, fs = 30, row[TB_NCOL];
    for (int k = 0; k < TB_NCOL; k++) row[k] = NAN;
    char warn[256];
    for (int kind = 0; kind < 4; kind++) {
        double t1 = kind == 3 ? 10 : 80, t_line = kind == 1 ? 0 : T0;
        tb_traj tr;
        CHECK_OK(tb_traj_init(&tr, 0));
        for (int i = 0; i / fs <= t1; i++) {
            double t = i / fs;
            row[TB_COL_T] = t;
            if (t < t_line) {
                row[TB_COL_X] = v * (t - t_line);
                row[TB_COL_Y] = 0;
            } else {
                double th = v * (t - t_line) / R; // circle through the origin, tangent to the line
                row[TB_COL_X] = R * sin(th);
                row[TB_COL_Y] = R * (1 - cos(th));
            }
            CHECK_OK(tb_traj_push(&tr, row));
        }
        CHECK_OK(tb_traj_set_meta_num(&tr, "freq_hz", 1.0));
        if (kind == 2) CHECK_OK(tb_traj_set_meta_num(&tr, "t_start", 40.0));
        double from = stage_window(&tr, warn, sizeof warn);
        tb_traj_free(&tr);
        if (getenv("TB_VERBOSE")) fprintf(stderr, "  kind %d: window from %g s (%s)\n", kind, from, warn);
        if (kind == 0) CHECK(from >= T0 && from <= T0 + 6);
        if (kind == 0) CHECK_NEAR(from, T0 + 5.5, 1 / fs);
        if (kind == 1) CHECK(from == 0);
        if (kind == 2) CHECK(from >= 40 && from < 40 + 1 / fs);
        if (kind == 3) CHECK(from == 0 && strstr(warn, "too short to detect the start-up transient"));
    }
    return 0;
}
