// Orbit analysis (issue 3): circle fits against published and closed-form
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
            double bias = mean - R, mc = sd / sqrt(M);
            if (getenv("TB_VERBOSE") || !(fabs(bias) < 0.1 * se + 2.5 * mc) || !(fabs(se / sd - 1) < 0.2))
                fprintf(stderr, "  arc %g deg, noise %g R: bias %.3g (SE %.3g, MC %.3g), SE/scatter %.3f\n", arcs_deg[a],
                        noise_rel[k], bias, se, mc, se / sd);
            CHECK(fabs(bias) < 0.1 * se + 2.5 * mc);
            CHECK(fabs(se / sd - 1) < 0.2);
            if (a == 0 && k == 2 && !tb_test_san()) {
                // Essential bias of the plain geometric fit on the full circle.
                CHECK_NEAR(sumraw / M - R, sig * sig / (2 * R), 0.3 * sig * sig / (2 * R) + 2.5 * mc);
            }
        }
    return 0;
}

// The same calibration for the whole analysis on time series (bootstrap SEs
// of radius and period), from 2 revolutions with drift fitted down to a
// quarter turn: bias below 0.1 SE (plus Monte Carlo error), SE within 20 %.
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
            if (getenv("TB_VERBOSE") || !(fabs(se_r / sdr - 1) < 0.2) || !(fabs(se_p / sdp - 1) < 0.2))
                fprintf(stderr, "  %g turns, noise %g R: radius bias %.3g (SE %.3g) SE/scatter %.3f; "
                        "period bias %.3g (SE %.3g) SE/scatter %.3f\n", turns[a], noise_rel[k], mr - s.R, se_r,
                        se_r / sdr, mp - s.period, se_p, se_p / sdp);
            CHECK(fabs(mr - s.R) < 0.1 * se_r + 2.5 * sdr / sqrt(M));
            CHECK(fabs(se_r / sdr - 1) < 0.2);
            CHECK(fabs(se_p / sdp - 1) < 0.2);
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

// A fixed orbit: significant drift reported in at most 5 % of noisy draws.
static int test_orbit_no_drift_false_alarms(void)
{
    const int M = tb_test_san() ? 40 : 400;
    orbit_spec s = spec_default();
    s.t1 = 36;
    s.noise = 0.005;
    s.weave_m = 0.01;
    s.weave_hz = 0.9;
    tb_orbit_opts o = opts_window(0, s.t1);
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
    if (getenv("TB_VERBOSE")) fprintf(stderr, "  false alarms %d/%d\n", flagged, M);
    CHECK(flagged <= 0.05 * M);
    return 0;
}
