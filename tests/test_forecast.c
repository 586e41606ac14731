// The forecast score (docs/formats.md "Forecast score"): the kinematic
// yardstick against closed forms, and on a synthetic real-shaped campaign
// (labelled synthetic, made by the model with a hidden current) the forecast
// after the first tail beat of the extended model against the base model's
// and the kinematic yardstick's.
#include "forecast.h"
#include "harness.h"
#include "rng.h"

// A trial of n samples at 30 Hz whose track is (x, y) (arrays of n).
static dz_trial fc_trial(size_t n, double *t, double *x, double *y)
{
    dz_trial tr;
    memset(&tr, 0, sizeof tr);
    tr.n = n;
    tr.t = t;
    tr.x = x;
    tr.y = y;
    tr.start = 'm';
    return tr;
}

// A circle at constant speed s and turn rate r (closed form), and a track
// with a speed slope and a heading curvature integrated independently (RK4
// in fine steps): fitted on their first second, the curves with 5 and 7 free
// numbers forecast the next 5 s to within a micrometre. The circle's curve
// with 3 free numbers (a pose, no motion) cannot: the count matters.
static int test_forecast_kinematic_closed_form(void)
{
    enum { N = 181 };
    static double t[N], x[N], y[N];
    const double x0 = 0.3, y0 = -0.2, h0 = 0.7, s = 0.05, r = 0.4;
    for (size_t k = 0; k < N; k++) {
        t[k] = 2.0 + (double)k / 30; // the trial's clock need not start at 0
        double tau = t[k] - t[0];
        x[k] = x0 + s / r * (sin(h0 + r * tau) - sin(h0));
        y[k] = y0 - s / r * (cos(h0 + r * tau) - cos(h0));
    }
    dz_trial tr = fc_trial(N, t, x, y);
    size_t k0 = dz_fc_first(&tr, 1.0);
    CHECK(k0 == 30);
    double ss, q[DZ_KIN_MAXP];
    CHECK_OK(dz_kin_forecast_ss(&tr, k0, 5, &ss, q));
    double rms = sqrt(ss / (double)(N - k0));
    fprintf(stderr, "  circle, 5 numbers: forecast RMS %.3g m (s %.5g, r %.5g)\n", rms, q[3], q[4]);
    CHECK(rms < 1e-6);
    CHECK_NEAR(q[4], r, 1e-5);
    CHECK_OK(dz_kin_forecast_ss(&tr, k0, 3, &ss, NULL));
    fprintf(stderr, "  circle, 3 numbers: forecast RMS %.3g m\n", sqrt(ss / (double)(N - k0)));
    CHECK(sqrt(ss / (double)(N - k0)) > 0.05);

    // Speed s0 + s1 tau, heading h0 + r0 tau + a tau^2, by RK4 at 1/3000 s.
    const double s0 = 0.04, s1 = 0.006, r0 = -0.3, a = 0.05;
    double X = x0, Y = y0;
    const int sub = 100;
    for (size_t k = 0; k < N; k++) {
        x[k] = X;
        y[k] = Y;
        const double h = 1.0 / 30 / sub;
        for (int j = 0; j < sub; j++) {
            double tau = (double)k / 30 + j * h, kx[4], ky[4];
            const double ts[4] = {tau, tau + h / 2, tau + h / 2, tau + h};
            for (int i = 0; i < 4; i++) {
                double sp = s0 + s1 * ts[i], ps = h0 + r0 * ts[i] + a * ts[i] * ts[i];
                kx[i] = sp * cos(ps);
                ky[i] = sp * sin(ps);
            }
            X += h / 6 * (kx[0] + 2 * kx[1] + 2 * kx[2] + kx[3]);
            Y += h / 6 * (ky[0] + 2 * ky[1] + 2 * ky[2] + ky[3]);
        }
    }
    CHECK_OK(dz_kin_forecast_ss(&tr, k0, 7, &ss, q));
    rms = sqrt(ss / (double)(N - k0));
    fprintf(stderr, "  curved, 7 numbers: forecast RMS %.3g m (s1 %.4g, a %.4g)\n", rms, q[5], q[6]);
    CHECK(rms < 1e-6);
    CHECK_NEAR(q[5], s1, 1e-5);
    CHECK_NEAR(q[6], a, 1e-5);
    // A first part too short, or the whole trial, cannot be forecast.
    CHECK(dz_fc_first(&tr, 0.1) == 0);
    CHECK(dz_fc_first(&tr, 100) == 0);
    return 0;
}

// A real-shaped campaign (6 s windows of a robot swimming 10-20 s after it
// started, no phase recorded, positions only at 0.9 mm noise) with a hidden
// water current. Fitted on a whole held-out trial, the starting velocities
// stand in for the current over 6 s; fitted on the first beats, they cannot.
// The forecast of the extended model beats the base model's and the
// kinematic yardstick's, and the held-out test, which it decides for trials
// in motion with --decide forecast, names the current. Six patterns: with
// four (four training windows) the current's vy is confounded with the
// windows' fitted starts (variance inflation 6e3), and whether it was named
// followed the model's rounding.
static int test_slow_forecast_hidden_current(void)
{
    if (tb_test_san()) SKIP("a whole discovery of a moving-window campaign: the normal build runs it (every discovery under the sanitizers scores forecasts)");
    char dir[1024], out[4096], path[1200];
    snprintf(dir, sizeof dir, "%s/fc_current", tb_test_tmpdir());
    int rc = tb_test_capture(out, sizeof out,
                             "'%s' synth --effect current --params 0.012,-0.008 --seed 42 --window 10-20:6 --no-phase "
                             "--patterns 6 --noise-mm 0.9 --duration 30 -o '%s' 2>&1",
                             tb_test_bin(), dir);
    CHECK(rc == 0);
    snprintf(path, sizeof path, "%s/truth.json", dir);
    CHECK(remove(path) == 0); // nothing for discovery to peek at
    snprintf(path, sizeof path, "%s/manifest.csv", dir);
    tb_manifest man;
    CHECK_OK(tb_manifest_read(path, &man));
    // Windows of a swimming robot, as the lab that recorded them knows (the
    // manifest's start column): the forecast is tested here, not the rule
    // that judges a start from a track.
    for (size_t i = 0; i < man.n; i++) man.trials[i].start = TB_START_MOVING;
    tb_discover_opts o = tb_discover_opts_default();
    o.max_steps = 1;
    o.stability = false;
    o.forecast_decides = true; // --decide forecast
    tb_discovery d;
    tb_status st = tb_discover(&man, &o, &d);
    if (st) tb_manifest_free(&man);
    CHECK_OK(st);
    const tb_forecast *f = &d.forecast;
    fprintf(stderr, "  named %s; forecast after %.3g s on %d trials (%s decides): base %.2f mm, extended %.2f mm, "
                    "edmd %.2f mm, kinematic %.2f mm; whole-trial refit: base %.2f mm, current %.2f mm\n",
            tb_effect_name(d.effect), f->from_s, f->trials, f->decides, 1e3 * f->rms_before, 1e3 * f->rms_after,
            1e3 * f->edmd, 1e3 * f->kinematic, 1e3 * d.cand[0].refit_rms_m, 1e3 * d.cand[TB_EFFECT_CURRENT].refit_rms_m);
    int ok = d.effect == TB_EFFECT_CURRENT && d.n_steps == 1;
    ok = ok && f->trials >= 3 && f->rms_after < f->rms_before && f->rms_after < f->kinematic;
    ok = ok && strcmp(f->decides, "heldout") != 0;
    // The candidate's forecast is the step's (one step: the same model).
    ok = ok && fabs(d.cand[TB_EFFECT_CURRENT].forecast_rms_m - d.steps[0].forecast_rms_m) < 0.2 * f->rms_after;
    tb_discovery_free(&d);
    tb_manifest_free(&man);
    CHECK(ok);
    CHECK(f->from_s > 1 && f->from_s <= 3); // two beats at 0.7-1.4 Hz, at most half of a 6 s window
    return 0;
}

// Bad usage: a first part that is not a positive time is refused, naming it.
static int test_forecast_from_bad_usage(void)
{
    char out[2048];
    int rc = tb_test_capture(out, sizeof out, "'%s' discover nowhere.csv --forecast-from -1 2>&1", tb_test_bin());
    fprintf(stderr, "  %s", out);
    CHECK(rc == 2 && strstr(out, "--forecast-from") && strstr(out, "> 0"));
    rc = tb_test_capture(out, sizeof out, "'%s' discover nowhere.csv --forecast-from 1s 2>&1", tb_test_bin());
    CHECK(rc == 2 && strstr(out, "--forecast-from"));
    return 0;
}
