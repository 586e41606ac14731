// tailbeat sweep: the paper's Figs 4-9 as CSV tables and SVG plots.
#include <errno.h>
#include <getopt.h>
#include <math.h>
#include <stddef.h>
#include <string.h>
#include <sys/stat.h>

#include "cli.h"
#include "outfile.h"
#include "plot.h"

static const char HELP[] =
    "usage: tailbeat sweep -o DIR [--points N] [model options]\n"
    "Steady states along the paper's sweeps, written to DIR:\n"
    "  fig4_bias.csv, fig5_amplitude.csv, fig6_frequency.csv  radius, period, beta0, speed\n"
    "  fig7_8_forward_amplitude.csv, fig7_8_forward_frequency.csv  thrust and speed with/without body motion\n"
    "  fig4a.svg fig4b.svg fig5a.svg fig5b.svg fig6a.svg fig6b.svg fig7a.svg fig7b.svg fig8a.svg fig8b.svg\n"
    "  fig9a.svg fig9b.svg fig9c.svg\n"
    "A pattern whose steady state cannot be solved is named on stderr, its fields are left empty and its\n"
    "point is not drawn; every other point is still written (exit status 1).\n"
    "  --points N   points per sweep (default 13)\n";
static const char EXAMPLES[] =
    "examples (from the repository root; a trailing note says what an example needs):\n"
    "  tailbeat sweep -o /tmp/figs\n"
    "  tailbeat sweep -o /tmp/figs-adapted --drag adapted --points 7\n"
    TB_CLI_EXIT_HELP;


static const char *const XLABEL[TB_SWEEP_NSERIES] = {"tail-beat bias (deg)", "tail-beat amplitude (deg)",
                                                     "tail-beat frequency (Hz)", "tail-beat amplitude (deg)",
                                                     "tail-beat frequency (Hz)"};

static double xval(const tb_sweep_point *p, int s)
{
    return (s == TB_SWEEP_BIAS) ? p->bias_deg : (s == TB_SWEEP_AMPLITUDE || s == TB_SWEEP_FWD_AMPLITUDE) ? p->amp_deg : p->freq_hz;
}

// A figure of a solve: empty when the solve failed (a missing value,
// docs/formats.md), else the number (nan for a straight orbit's radius).
static void field(FILE *f, tb_status st, double v)
{
    if (st == TB_OK) fprintf(f, ",%.8g", v);
    else fputc(',', f);
}

static int series_failed(const tb_sweep *sw, int s)
{
    int n = 0;
    for (int k = 0; k < sw->n[s]; k++) n += (sw->p[s][k].status != TB_OK) + (sw->p[s][k].status_nobody != TB_OK);
    return n;
}

// A column of a series' table: a figure of the steady state with body motion
// (p->s) or without it (p->s_nobody).
typedef struct column { const char *name; size_t offset; bool nobody; } column;

enum { NCOL = 4 };
static const column TURN_COLS[NCOL] = {{"radius_m", offsetof(tb_steady, radius_m), false},
                                   {"period_s", offsetof(tb_steady, period_s), false},
                                   {"beta0_rad", offsetof(tb_steady, beta0_rad), false},
                                   {"speed_mps", offsetof(tb_steady, speed_mps), false}};
static const column FWD_COLS[NCOL] = {{"thrust_n", offsetof(tb_steady, thrust_n), false},
                                  {"thrust_nobody_n", offsetof(tb_steady, thrust_n), true},
                                  {"speed_mps", offsetof(tb_steady, speed_mps), false},
                                  {"speed_nobody_mps", offsetof(tb_steady, speed_mps), true}};

// One series' table: the pattern, then the turning figures (Figs 4-6) or the
// forward ones with and without body motion (Figs 7-8).
static tb_status write_csv(const char *dir, const char *name, const tb_sweep *sw, int s)
{
    char path[4200];
    snprintf(path, sizeof path, "%s/%s", dir, name);
    tb_outfile o;
    tb_status st = tb_out_open(&o, path);
    if (st) return st;
    fprintf(o.f, "# synthetic: true (model prediction, tailbeat sweep)\n# series: %s\n", tb_sweep_series_name(s));
    int nf = series_failed(sw, s);
    if (nf) fprintf(o.f, "# failed: %d steady state(s), their fields empty\n", nf);
    const column *cols = s <= TB_SWEEP_FREQUENCY ? TURN_COLS : FWD_COLS;
    fprintf(o.f, "bias_deg,amp_deg,freq_hz");
    for (int c = 0; c < NCOL; c++) fprintf(o.f, ",%s", cols[c].name);
    fputc('\n', o.f);
    for (int k = 0; k < sw->n[s]; k++) {
        const tb_sweep_point *p = &sw->p[s][k];
        fprintf(o.f, "%.6g,%.6g,%.6g", p->bias_deg, p->amp_deg, p->freq_hz);
        for (int c = 0; c < NCOL; c++) {
            const tb_steady *ss = cols[c].nobody ? &p->s_nobody : &p->s;
            double v = *(const double *)((const char *)ss + cols[c].offset);
            field(o.f, cols[c].nobody ? p->status_nobody : p->status, v);
        }
        fputc('\n', o.f);
    }
    return tb_out_commit(&o);
}

enum { Y_RADIUS, Y_PERIOD, Y_BETA0, Y_THRUST, Y_SPEED };

static tb_status write_svg(const char *dir, const char *name, const char *title, const tb_sweep *sw, int s, int what)
{
    double x[TB_SWEEP_MAX_POINTS], y[TB_SWEEP_MAX_POINTS], y2[TB_SWEEP_MAX_POINTS];
    int n = sw->n[s];
    for (int k = 0; k < n; k++) {
        const tb_sweep_point *p = &sw->p[s][k];
        x[k] = xval(p, s);
        switch (what) {
        case Y_RADIUS: y[k] = p->s.radius_m * 100; break;
        case Y_PERIOD: y[k] = p->s.period_s; break;
        case Y_BETA0: y[k] = p->s.beta0_rad * 180 / M_PI; break;
        case Y_THRUST: y[k] = p->s.thrust_n * 1e3; y2[k] = p->s_nobody.thrust_n * 1e3; break;
        default: y[k] = p->s.speed_mps * 100; y2[k] = p->s_nobody.speed_mps * 100; break;
        }
    }
    tb_plot pl = tb_plot_default();
    char t[256];
    int nf = series_failed(sw, s);
    if (nf) snprintf(t, sizeof t, "%s [%d failed: not drawn]", title, nf);
    pl.title = nf ? t : title;
    pl.xlabel = XLABEL[s];
    static const char *const YL[] = {"turning radius (cm)", "turning period (s)", "cycle-averaged |beta| (deg)",
                                     "average thrust (mN)", "average speed (cm/s)"};
    pl.ylabel = YL[what];
    int twolines = what == Y_THRUST || what == Y_SPEED;
    tb_plot_add(&pl, TB_PLOT_LINE, x, y, (size_t)n, twolines ? "with body motion (13)" : "model", "#1f77b4");
    tb_plot_add(&pl, TB_PLOT_POINTS, x, y, (size_t)n, NULL, "#1f77b4");
    if (twolines) {
        int k = tb_plot_add(&pl, TB_PLOT_LINE, x, y2, (size_t)n, "without body motion (27)", "#d62728");
        pl.s[k].dashed = 1;
        tb_plot_add(&pl, TB_PLOT_POINTS, x, y2, (size_t)n, NULL, "#d62728");
    }
    char path[4200];
    snprintf(path, sizeof path, "%s/%s", dir, name);
    return tb_plot_save(&pl, path);
}

int tb_cmd_sweep(int argc, char **argv)
{
    const char *cmd = "sweep";
    enum { O_HELP = 1, O_POINTS };
    struct option lo[40] = {{"help", no_argument, 0, O_HELP}, {"points", required_argument, 0, O_POINTS}};
    int n = tb_cli_model_longopts(lo, 2);
    memset(&lo[n], 0, sizeof lo[n]);
    tb_cli_model cm;
    tb_cli_model_init(&cm);
    tb_sweep_opts so = tb_sweep_opts_default();
    const char *dir = NULL;
    bool err = false;
    int c;
    optind = 1;
    while ((c = getopt_long(argc, argv, "o:h", lo, NULL)) != -1) {
        if (c == O_HELP || c == 'h') { printf("%s\n%s%s", HELP, TB_CLI_MODEL_HELP, EXAMPLES); return 0; }
        if (c == 'o') { dir = optarg; continue; }
        if (c == O_POINTS) {
            long v;
            if (!tb_arg_int(cmd, "--points", optarg, 2, TB_SWEEP_MAX_POINTS, &v)) return TB_EXIT_USAGE;
            so.points = (int)v;
            continue;
        }
        if (tb_cli_model_option(&cm, cmd, c, optarg, &err)) {
            if (err) return tb_cli_model_exit(&cm);
            continue;
        }
        return tb_bad_option(cmd, c);
    }
    if (!dir) return tb_usage_error(cmd, "-o DIR is required");
    // Elsewhere "-o -" is stdout; here it would quietly create a directory "-".
    if (strcmp(dir, "-") == 0) return tb_usage_error(cmd, "-o needs a directory: 18 files cannot go to stdout");
    if (optind < argc) return tb_usage_error(cmd, "unexpected argument '%s'", argv[optind]);
    if (mkdir(dir, 0777) != 0 && errno != EEXIST) {
        tb_fail(TB_ERR_IO, "%s: cannot create directory: %s", dir, strerror(errno));
        return tb_report_error(cmd, TB_ERR_IO);
    }
    static tb_sweep sw;
    tb_status st = tb_sweep_run(&cm.robot, &cm.opts, &so, &sw);
    // Failed points do not lose the others: name each, write what was solved.
    tb_status solve_st = st;
    if (st && !sw.nfailed) return tb_report_error(cmd, st);
    for (int s = 0; s < TB_SWEEP_NSERIES; s++)
        for (int k = 0; k < sw.n[s]; k++) {
            const tb_sweep_point *p = &sw.p[s][k];
            if (p->status)
                fprintf(stderr, "tailbeat sweep: %s series: bias %g deg, amplitude %g deg, %g Hz failed: %s\n",
                        tb_sweep_series_name(s), p->bias_deg, p->amp_deg, p->freq_hz, p->error);
            if (p->status_nobody)
                fprintf(stderr, "tailbeat sweep: %s series: bias %g deg, amplitude %g deg, %g Hz without body motion failed: %s\n",
                        tb_sweep_series_name(s), p->bias_deg, p->amp_deg, p->freq_hz, p->error_nobody);
        }
    st = TB_OK;
    static const char *const CSV[] = {"fig4_bias.csv", "fig5_amplitude.csv", "fig6_frequency.csv",
                                      "fig7_8_forward_amplitude.csv", "fig7_8_forward_frequency.csv"};
    for (int s = 0; s < TB_SWEEP_NSERIES && st == TB_OK; s++) st = write_csv(dir, CSV[s], &sw, s);
    static const struct { const char *file, *title; int series, what; } F[] = {
        {"fig4a.svg", "Fig 4a: radius vs bias (15 deg, 0.9 Hz)", TB_SWEEP_BIAS, Y_RADIUS},
        {"fig4b.svg", "Fig 4b: period vs bias (15 deg, 0.9 Hz)", TB_SWEEP_BIAS, Y_PERIOD},
        {"fig5a.svg", "Fig 5a: radius vs amplitude (bias 20 deg, 0.9 Hz)", TB_SWEEP_AMPLITUDE, Y_RADIUS},
        {"fig5b.svg", "Fig 5b: period vs amplitude (bias 20 deg, 0.9 Hz)", TB_SWEEP_AMPLITUDE, Y_PERIOD},
        {"fig6a.svg", "Fig 6a: radius vs frequency (bias 20 deg, 15 deg)", TB_SWEEP_FREQUENCY, Y_RADIUS},
        {"fig6b.svg", "Fig 6b: period vs frequency (bias 20 deg, 15 deg)", TB_SWEEP_FREQUENCY, Y_PERIOD},
        {"fig7a.svg", "Fig 7a: thrust vs amplitude (0.9 Hz)", TB_SWEEP_FWD_AMPLITUDE, Y_THRUST},
        {"fig7b.svg", "Fig 7b: thrust vs frequency (15 deg)", TB_SWEEP_FWD_FREQUENCY, Y_THRUST},
        {"fig8a.svg", "Fig 8a: speed vs amplitude (0.9 Hz)", TB_SWEEP_FWD_AMPLITUDE, Y_SPEED},
        {"fig8b.svg", "Fig 8b: speed vs frequency (15 deg)", TB_SWEEP_FWD_FREQUENCY, Y_SPEED},
        {"fig9a.svg", "Fig 9a: beta0 vs bias", TB_SWEEP_BIAS, Y_BETA0},
        {"fig9b.svg", "Fig 9b: beta0 vs amplitude", TB_SWEEP_AMPLITUDE, Y_BETA0},
        {"fig9c.svg", "Fig 9c: beta0 vs frequency", TB_SWEEP_FREQUENCY, Y_BETA0},
    };
    for (size_t i = 0; i < sizeof F / sizeof F[0] && st == TB_OK; i++)
        st = write_svg(dir, F[i].file, F[i].title, &sw, F[i].series, F[i].what);
    if (st) return tb_report_error(cmd, st);
    fprintf(stderr, "tailbeat sweep: wrote 5 CSV tables and 13 SVG plots to %s\n", dir);
    if (solve_st) {
        fprintf(stderr, "tailbeat sweep: %d steady state(s) failed: their fields are empty and their points not drawn\n", sw.nfailed);
        return TB_EXIT_INPUT;
    }
    return 0;
}
