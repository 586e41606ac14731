// tailbeat orbit: turning radius, period and drift of a trajectory.
#include <getopt.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "cli.h"
#include "json.h"
#include "outfile.h"
#include "plot.h"

enum { O_JSON = 1, O_HELP, O_FROM, O_TO, O_NODRIFT, O_AVG, O_FREQ, O_PROTO, O_BOOT, O_SEED, O_PLOT, O_MINPTS };

static const char ORBIT_HELP[] =
    "usage: tailbeat orbit TRAJ.csv [--json] [-o FILE] [--from S] [--to S] [--no-drift]\n"
    "                      [--cycle-average] [--freq-hz F] [--protocol fit|yardstick]\n"
    "                      [--bootstrap N] [--seed N] [--min-points N] [--plot out.svg]\n"
    "Turning radius, period and orbit drift of the steady-turning part of a trajectory\n"
    "(t, x, y in metres; missing samples skipped), with standard errors from a\n"
    "moving-block bootstrap that holds for autocorrelated tracking errors.\n"
    "  --from S, --to S     analysis window (default: drop the start-up transient, to the end)\n"
    "  --no-drift           hold the orbit centre fixed (default: centre moving at constant velocity)\n"
    "  --cycle-average      fit the path averaged over each tail-beat cycle instead of through the weave\n"
    "  --freq-hz F          tail-beat frequency (default: '# freq_hz:' metadata)\n"
    "  --protocol P         fit (default) or yardstick: the paper's hand protocol (Sec 3.1), radius\n"
    "                       |AB|/2 and period 2 (t_B - t_A) from where the robot enters (A) and\n"
    "                       leaves (B) a half-plane of the line through the leftmost and rightmost points\n"
    "  --bootstrap N        bootstrap replicates (default 200; 0: naive errors for independent noise)\n"
    "  --seed N             bootstrap seed (default 1)\n"
    "  --min-points N       fewer valid samples is an error (default 20)\n"
    "  --plot FILE.svg      trajectory with the fitted orbit, and residuals against time\n"
    "  --json               one JSON object (radius_m, radius_se_m, period_s, period_se_s, center_x,\n"
    "                       center_y, drift_vx, drift_vy, revolutions, t_from, t_to, ...)\n"
    "examples (from the repository root; a trailing note says what an example needs):\n"
    "  tailbeat orbit sample-data/campaign/truth/b30_r1.csv --json\n"
    "  tailbeat orbit sample-data/campaign/truth/b30_r1.csv --cycle-average\n"
    TB_CLI_EXIT_HELP;


static void write_json(FILE *f, const char *path, const tb_orbit *r)
{
    tb_json j;
    tb_json_init(&j, f, true);
    tb_json_obj(&j, NULL);
    tb_json_str(&j, "file", path);
    tb_json_str(&j, "method", r->method);
    tb_json_bool(&j, "straight", r->straight);
    tb_json_str(&j, "warning", r->warning);
    tb_json_num(&j, "radius_m", r->radius_m);
    tb_json_num(&j, "radius_se_m", r->radius_se_m);
    tb_json_num(&j, "period_s", r->period_s);
    tb_json_num(&j, "period_se_s", r->period_se_s);
    tb_json_num(&j, "center_x", r->center_x_m);
    tb_json_num(&j, "center_y", r->center_y_m);
    tb_json_num(&j, "center_se_x", r->center_se_x_m);
    tb_json_num(&j, "center_se_y", r->center_se_y_m);
    tb_json_num(&j, "t_center", r->t_center_s);
    tb_json_num(&j, "drift_vx", r->drift_vx_mps);
    tb_json_num(&j, "drift_vy", r->drift_vy_mps);
    tb_json_num(&j, "drift_se_vx", r->drift_se_vx_mps);
    tb_json_num(&j, "drift_se_vy", r->drift_se_vy_mps);
    tb_json_num(&j, "drift_p_value", r->drift_p_value);
    tb_json_num(&j, "drift_floor", r->drift_floor_mps);
    tb_json_bool(&j, "drift_significant", r->drift_significant);
    tb_json_num(&j, "revolutions", r->revolutions);
    tb_json_num(&j, "t_from", r->t_from_s);
    tb_json_num(&j, "t_to", r->t_to_s);
    tb_json_int(&j, "n_used", (long)r->n_used);
    tb_json_num(&j, "rms_residual_m", r->rms_residual_m);
    tb_json_num(&j, "noise_m", r->noise_m);
    tb_json_num(&j, "radius_raw_m", r->radius_raw_m);
    tb_json_num(&j, "radius_fit_m", r->radius_fit_m);
    tb_json_num(&j, "radius_fit_se_m", r->radius_fit_se_m);
    tb_json_num(&j, "period_fit_s", r->period_fit_s);
    tb_json_num(&j, "period_fit_se_s", r->period_fit_se_s);
    tb_json_num(&j, "speed_mps", r->speed_mps);
    tb_json_num(&j, "heading_drift_radps", r->heading_drift_radps);
    tb_json_num(&j, "heading_drift_se_radps", r->heading_drift_se_radps);
    tb_json_num(&j, "radius_lower_bound_m", r->radius_lower_bound_m);
    tb_json_num(&j, "yaw_sign", r->yaw_sign);
    tb_json_num(&j, "freq_hz", r->beat_hz);
    tb_json_int(&j, "bootstrap", r->bootstrap);
    tb_json_int(&j, "block_len", r->block_len);
    tb_json_int(&j, "nrev", r->nrev);
    tb_json_arr(&j, "rev_radius_m");
    for (int k = 0; k < r->nrev; k++) tb_json_num(&j, NULL, r->rev_radius_m[k]);
    tb_json_end(&j, ']');
    tb_json_arr(&j, "rev_period_s");
    for (int k = 0; k < r->nrev; k++) tb_json_num(&j, NULL, r->rev_period_s[k]);
    tb_json_end(&j, ']');
    tb_json_num(&j, "radius_rev_sd_m", r->radius_rev_sd_m);
    tb_json_num(&j, "period_rev_sd_s", r->period_rev_sd_s);
    if (r->nchord > 0) {
        tb_json_arr(&j, "yardstick_line");
        for (int k = 0; k < 4; k++) tb_json_num(&j, NULL, r->yard_line_m[k]);
        tb_json_end(&j, ']');
        tb_json_arr(&j, "chords");
        for (int k = 0; k < r->nchord; k++) {
            tb_json_obj(&j, NULL);
            tb_json_num(&j, "ax", r->chord_ax_m[k]);
            tb_json_num(&j, "ay", r->chord_ay_m[k]);
            tb_json_num(&j, "ta", r->chord_ta_s[k]);
            tb_json_num(&j, "bx", r->chord_bx_m[k]);
            tb_json_num(&j, "by", r->chord_by_m[k]);
            tb_json_num(&j, "tb", r->chord_tb_s[k]);
            tb_json_end(&j, '}');
        }
        tb_json_end(&j, ']');
    }
    tb_json_end(&j, '}');
    tb_json_finish(&j);
}

static void write_text(FILE *f, const tb_orbit *r)
{
    fprintf(f, "method: %s\n", r->method);
    if (r->straight) {
        fprintf(f, "straight: true\nspeed_mps: %.6g\nheading_drift_radps: %.6g +- %.2g\nradius_lower_bound_m: %.6g\n",
                r->speed_mps, r->heading_drift_radps, r->heading_drift_se_radps, r->radius_lower_bound_m);
    } else {
        fprintf(f, "radius_m: %.6g +- %.2g\nperiod_s: %.6g +- %.2g\n", r->radius_m, r->radius_se_m, r->period_s, r->period_se_s);
        fprintf(f, "center: %.6g %.6g (at t = %.6g s)\n", r->center_x_m, r->center_y_m, r->t_center_s);
        if (isfinite(r->drift_vx_mps))
            fprintf(f, "drift_mps: %.3g +- %.2g, %.3g +- %.2g (p = %.3g%s)\n", r->drift_vx_mps, r->drift_se_vx_mps,
                    r->drift_vy_mps, r->drift_se_vy_mps, r->drift_p_value, r->drift_significant ? ", significant" : "");
        fprintf(f, "revolutions: %.3g (%d complete)\n", r->revolutions, r->nrev);
        if (r->nrev >= 2)
            fprintf(f, "per revolution: radius SD %.3g m, period SD %.3g s\n", r->radius_rev_sd_m, r->period_rev_sd_s);
    }
    fprintf(f, "window: %.6g to %.6g s (%zu samples)\n", r->t_from_s, r->t_to_s, r->n_used);
    if (r->warning[0]) fprintf(f, "warning: %s\n", r->warning);
}

// Trajectory with the fitted orbit (at the start, middle and end of the
// window when it drifts), and the radial residuals against time.
static tb_status write_plot(const char *path, const tb_traj *tr, const tb_orbit *r)
{
    enum { NC = 241 };
    size_t n = tr->n;
    double *buf = malloc((4 * n + 6 * NC + 8) * sizeof(double));
    if (!buf) return tb_fail(TB_ERR_NOMEM, "plot: out of memory");
    double *wx = buf, *wy = wx + n, *rt = wy + n, *rv = rt + n, *cx = rv + n, *cy = cx + NC;
    double *c0x = cy + NC, *c0y = c0x + NC, *c1x = c0y + NC, *c1y = c1x + NC, *path_xy = c1y + NC;
    size_t nw = 0;
    const double *T = tr->col[TB_COL_T], *X = tr->col[TB_COL_X], *Y = tr->col[TB_COL_Y];
    for (size_t i = 0; i < n; i++) {
        if (!tb_traj_valid(tr, i) || T[i] < r->t_from_s || T[i] > r->t_to_s) continue;
        wx[nw] = X[i];
        wy[nw] = Y[i];
        rt[nw] = T[i];
        double ox, oy;
        tb_orbit_center_at(r, T[i], &ox, &oy);
        rv[nw] = r->straight ? NAN : hypot(X[i] - ox, Y[i] - oy) - r->radius_fit_m;
        nw++;
    }
    tb_plot a = tb_plot_default(), b = tb_plot_default();
    a.title = r->method;
    a.xlabel = "x (m)";
    a.ylabel = "y (m)";
    a.equal_aspect = 1;
    a.height = 560;
    tb_plot_add(&a, TB_PLOT_LINE, X, Y, n, "trajectory", "#bbbbbb");
    tb_plot_add(&a, TB_PLOT_POINTS, wx, wy, nw, "analysed window", "#1f77b4");
    if (!r->straight) {
        double ts[3] = {r->t_center_s, r->t_from_s, r->t_to_s};
        double *px[3] = {cx, c0x, c1x}, *py[3] = {cy, c0y, c1y};
        bool drift = isfinite(r->drift_vx_mps);
        for (int k = 0; k < (drift ? 3 : 1); k++) {
            double ox, oy;
            tb_orbit_center_at(r, ts[k], &ox, &oy);
            for (int i = 0; i < NC; i++) {
                px[k][i] = ox + r->radius_fit_m * cos(2 * M_PI * i / (NC - 1));
                py[k][i] = oy + r->radius_fit_m * sin(2 * M_PI * i / (NC - 1));
            }
            int s = tb_plot_add(&a, TB_PLOT_LINE, px[k], py[k], NC, k == 0 ? "fitted orbit" : k == 1 ? "orbit at start/end" : NULL,
                                k == 0 ? "#d62728" : "#ff9896");
            if (s >= 0 && k > 0) a.s[s].dashed = 1;
        }
        double *pxs = path_xy, *pys = path_xy + 2;
        tb_orbit_center_at(r, r->t_from_s, &pxs[0], &pys[0]);
        tb_orbit_center_at(r, r->t_to_s, &pxs[1], &pys[1]);
        tb_plot_add(&a, drift ? TB_PLOT_LINE : TB_PLOT_POINTS, pxs, pys, 2, drift ? "centre drift" : "centre", "#2ca02c");
    }
    if (r->nchord > 0) {
        double *lx = path_xy + 4, *ly = path_xy + 6;
        lx[0] = r->yard_line_m[0]; ly[0] = r->yard_line_m[1]; lx[1] = r->yard_line_m[2]; ly[1] = r->yard_line_m[3];
        tb_plot_add(&a, TB_PLOT_LINE, lx, ly, 2, "yardstick", "#9467bd");
        tb_plot_add(&a, TB_PLOT_POINTS, r->chord_ax_m, r->chord_ay_m, (size_t)r->nchord, "A (enter)", "#8c564b");
        tb_plot_add(&a, TB_PLOT_POINTS, r->chord_bx_m, r->chord_by_m, (size_t)r->nchord, "B (leave)", "#e377c2");
    }
    b.title = "radial residual against time";
    b.xlabel = "t (s)";
    b.ylabel = "residual (m)";
    b.height = 300;
    if (!r->straight) tb_plot_add(&b, TB_PLOT_LINE, rt, rv, nw, "distance to the orbit - radius", "#1f77b4");
    const tb_plot *panels[2] = {&a, &b};
    tb_status st = tb_plot_save_stack(panels, r->straight ? 1 : 2, path);
    free(buf);
    return st;
}

int tb_cmd_orbit(int argc, char **argv)
{
    const char *cmd = "orbit";
    static const struct option lo[] = {
        {"json", no_argument, 0, O_JSON},           {"help", no_argument, 0, O_HELP},
        {"from", required_argument, 0, O_FROM},     {"to", required_argument, 0, O_TO},
        {"no-drift", no_argument, 0, O_NODRIFT},    {"cycle-average", no_argument, 0, O_AVG},
        {"freq-hz", required_argument, 0, O_FREQ},  {"protocol", required_argument, 0, O_PROTO},
        {"bootstrap", required_argument, 0, O_BOOT}, {"seed", required_argument, 0, O_SEED},
        {"plot", required_argument, 0, O_PLOT},     {"min-points", required_argument, 0, O_MINPTS},
        {0, 0, 0, 0},
    };
    tb_orbit_opts oo = tb_orbit_opts_default();
    bool json = false;
    const char *outpath = NULL, *plotpath = NULL;
    long v;
    int c;
    optind = 1;
    while ((c = getopt_long(argc, argv, "o:h", lo, NULL)) != -1) {
        switch (c) {
        case 'h':
        case O_HELP: printf("%s", ORBIT_HELP); return TB_EXIT_OK;
        case 'o': outpath = optarg; break;
        case O_JSON: json = true; break;
        case O_FROM: if (!tb_arg_double(cmd, "--from", optarg, &oo.t_from_s)) return TB_EXIT_USAGE; break;
        case O_TO: if (!tb_arg_double(cmd, "--to", optarg, &oo.t_to_s)) return TB_EXIT_USAGE; break;
        case O_NODRIFT: oo.fit_drift = false; break;
        case O_AVG: oo.cycle_average = true; break;
        case O_FREQ:
            if (!tb_arg_double(cmd, "--freq-hz", optarg, &oo.freq_hz)) return TB_EXIT_USAGE;
            if (!(oo.freq_hz > 0)) return tb_usage_error(cmd, "--freq-hz must be > 0, got %g", oo.freq_hz);
            break;
        case O_PROTO:
            if (strcmp(optarg, "fit") == 0) oo.protocol = TB_ORBIT_FIT;
            else if (strcmp(optarg, "yardstick") == 0) oo.protocol = TB_ORBIT_YARDSTICK;
            else return tb_usage_error(cmd, "--protocol must be 'fit' or 'yardstick', got '%s'", optarg);
            break;
        case O_BOOT: if (!tb_arg_int(cmd, "--bootstrap", optarg, 0, 1000000, &v)) return TB_EXIT_USAGE; oo.bootstrap = (int)v; break;
        case O_SEED: if (!tb_arg_int(cmd, "--seed", optarg, 0, 2147483647L, &v)) return TB_EXIT_USAGE; oo.seed = (unsigned long)v; break;
        case O_MINPTS: if (!tb_arg_int(cmd, "--min-points", optarg, 6, 100000000L, &v)) return TB_EXIT_USAGE; oo.min_points = (size_t)v; break;
        case O_PLOT: plotpath = optarg; break;
        default: return tb_bad_option(cmd, c);
        }
    }
    if (optind >= argc) return tb_usage_error(cmd, "missing TRAJ.csv");
    if (optind + 1 < argc) return tb_usage_error(cmd, "unexpected argument '%s'", argv[optind + 1]);
    if (!isnan(oo.t_from_s) && !isnan(oo.t_to_s) && !(oo.t_from_s < oo.t_to_s))
        return tb_usage_error(cmd, "--from %g must be before --to %g", oo.t_from_s, oo.t_to_s);
    const char *path = argv[optind];
    tb_traj tr;
    tb_status st = tb_traj_read(path, &tr);
    if (st) return tb_report_error(cmd, st);
    tb_orbit *r = malloc(sizeof *r);
    if (!r) { tb_traj_free(&tr); return tb_report_error(cmd, tb_fail(TB_ERR_NOMEM, "out of memory")); }
    st = tb_orbit_fit(&tr, &oo, r);
    if (st) tb_error_prefix(path);
    if (st == TB_OK && plotpath) st = write_plot(plotpath, &tr, r);
    tb_outfile of;
    if (st == TB_OK) st = tb_out_open(&of, outpath);
    if (st == TB_OK) {
        if (json) write_json(of.f, path, r);
        else write_text(of.f, r);
        st = tb_out_commit(&of);
    }
    if (st == TB_OK && r->warning[0] && json) fprintf(stderr, "tailbeat orbit: warning: %s\n", r->warning);
    free(r);
    tb_traj_free(&tr);
    return st ? tb_report_error(cmd, st) : TB_EXIT_OK;
}
