// tailbeat identify: adapt | table | reference | paper | fit.
#include <getopt.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "cli.h"
#include "csv.h"
#include "json.h"
#include "outfile.h"

static const char HELP[] =
    "usage: tailbeat identify adapt TABLE.csv [--json] [-o FILE]\n"
    "       tailbeat identify table SUMMARY.csv|BATCH_OUTDIR [--lift beta|bias] [--biases LIST] [--robot FILE] [-o TABLE.csv] [--json]\n"
    "       tailbeat identify reference SUMMARY.csv|BATCH_OUTDIR [--pattern B,A,F] [--lift beta|bias] [--robot FILE] [--robot-out FILE] [--json]\n"
    "       tailbeat identify paper SUMMARY.csv|BATCH_OUTDIR [--pattern B,A,F] [--biases LIST] [--robot FILE] [--robot-out FILE] [--json]\n"
    "       tailbeat identify fit SUMMARY.csv|BATCH_OUTDIR|MANIFEST.csv --params LIST [--trajectories] [options] [--json]\n"
    "\n"
    "adapt      Sec 4.1: fits C_D = cd0 + cd1 a0^2 (29) and K_D = kd0 + kd1 |a0| (30) (a0 in rad) to a table with\n"
    "           columns bias_deg,cd,kd by linear least squares; prints cd0, cd1, kd0, kd1 and standard errors.\n"
    "table      Sec 4.1 (lift beta) or 4.2 (lift bias): with the lift coefficient fixed, fits C_D and K_D to each\n"
    "           bias of the bias sweep (radius and period), writes the TABLE (bias_deg,cd,kd) and fits the law.\n"
    "reference  Sec 3.2 (lift beta: C_D, C_Lbeta, K_D) or 4.2 (lift bias: C'_Lbeta, C_D, K_D) fitted to one\n"
    "           pattern's radius, period and, when the summary has beta0_rad, cycle-averaged |beta|.\n"
    "paper      the whole procedure: reference (both lifts), then the per-bias tables and both laws.\n"
    "fit        general nonlinear least squares (GSL) of any parameters to summaries (radius, period, beta0,\n"
    "           speed) or, with a manifest of trajectory CSVs or a batch directory and --trajectories, to whole\n"
    "           trajectories (positions at the measured times, from the first tail beat).\n"
    "\n"
    "options:\n"
    "  --pattern B,A,F      reference pattern (default: the pattern shared by the sweeps)\n"
    "  --biases LIST        biases (deg) for the per-bias fits (default: the bias sweep; the paper used 20,30,40)\n"
    "  --lift beta|bias     lift form (20) or (31) (default beta)\n"
    "  --robot FILE         starting robot (INI; default the paper's)\n"
    "  --robot-out FILE     write the identified robot as INI\n"
    "  --params LIST        fit: parameter names, e.g. hydro.cd,hydro.kd,effect.current_vx (--list-params)\n"
    "  --bounds LIST        fit: NAME=LO:HI,... (empty side: none), e.g. hydro.cd=0.05:1\n"
    "  --starts N           fit: starting points (default 1: the robot's values; more: random factors)\n"
    "  --spread S           fit: log-spread of extra starts (default 0.7)\n"
    "  --weight rel|sd      fit: residuals relative to the measurement (default) or divided by its SD\n"
    "  --pos-sd M           fit: trajectory position scale, m (default 0.01)\n"
    "  --trajectories       fit: with a batch directory, fit its trials' trajectories instead of summary.csv\n"
    "  --drag, --lift, --no-body-motion, effect options: the model variant for fit (see tailbeat steady --help)\n"
    "  --max-iter N         fit: iterations per start (default 60)\n"
    "  --jacobian fd|sens   fit: the trajectory rows' Jacobian by CVODES forward sensitivities (default sens:\n"
    "                       one solve per trajectory for all parameters) or by forward differences of whole\n"
    "                       simulations; the steady rows' always by forward differences\n"
    "  --threads N          fit: threads for the trajectory targets (default 2; the result is the same)\n"
    "  --rtol R             integrator tolerance (default 1e-9)\n"
    "  --verbose            progress of each start on stderr\n"
    "  --json               one JSON object on stdout\n"
    "  -o FILE              output (TABLE for 'table', else the result)\n"
    "examples (from the repository root; a trailing note says what an example needs):\n"
    "  tailbeat identify paper /tmp/batch --json   (after the batch example: tailbeat batch --help)\n"
    "  tailbeat identify table /tmp/batch -o /tmp/table.csv   (after the batch example: tailbeat batch --help)\n"
    "  tailbeat identify adapt /tmp/table.csv --json   (after the table line)\n"
    TB_CLI_EXIT_HELP;


enum { O_PATTERN = 1, O_BIASES, O_ROBOT_OUT, O_PARAMS, O_BOUNDS, O_STARTS, O_SPREAD, O_WEIGHT, O_POSSD, O_MAXIT,
       O_VERBOSE, O_LIST, O_TRAJ, O_JACOBIAN, O_THREADS };

typedef struct args {
    const char *sub, *input, *out, *robot_out;
    bool json, verbose, lift_set, trajectories, jacobian_given;
    tb_paper_opts po;
    tb_cli_model cm;
    tb_fit_opts fo;
    const char *bounds;
} args;

static void json_law(tb_json *j, const tb_adapt_law *l)
{
    tb_json_num(j, "cd0", l->cd0);
    tb_json_num(j, "cd1", l->cd1);
    tb_json_num(j, "kd0", l->kd0_kgm2);
    tb_json_num(j, "kd1", l->kd1_kgm2);
    tb_json_num(j, "cd0_se", l->cd0_se);
    tb_json_num(j, "cd1_se", l->cd1_se);
    tb_json_num(j, "kd0_se", l->kd0_se_kgm2);
    tb_json_num(j, "kd1_se", l->kd1_se_kgm2);
    tb_json_num(j, "cd_rms", l->cd_rms);
    tb_json_num(j, "kd_rms", l->kd_rms_kgm2);
    tb_json_num(j, "cd_corr", l->cd_corr);
    tb_json_num(j, "kd_corr", l->kd_corr);
    tb_json_int(j, "n", l->n);
}

static void text_law(FILE *f, const tb_adapt_law *l, const char *what)
{
    fprintf(f, "%s (%d biases):\n  C'_D0 = %.4g +- %.2g\n  C'_D1 = %.4g +- %.2g /rad^2\n  K'_D0 = %.4g +- %.2g kg m^2\n"
               "  K'_D1 = %.4g +- %.2g kg m^2/rad\n", what, l->n, l->cd0, l->cd0_se, l->cd1, l->cd1_se, l->kd0_kgm2,
            l->kd0_se_kgm2, l->kd1_kgm2, l->kd1_se_kgm2);
}

static void json_fit(tb_json *j, const char *key, const char *const *param, const tb_fit_result *r)
{
    tb_json_obj(j, key);
    tb_json_obj(j, "params");
    for (int i = 0; i < r->nparam; i++) tb_json_num(j, param[i], r->value[i]);
    tb_json_end(j, '}');
    tb_json_obj(j, "params_se");
    for (int i = 0; i < r->nparam; i++) tb_json_num(j, param[i], r->se[i]);
    tb_json_end(j, '}');
    tb_json_arr(j, "correlation");
    for (int a = 0; a < r->nparam; a++) {
        tb_json_arr(j, NULL);
        for (int b = 0; b < r->nparam; b++) tb_json_num(j, NULL, r->corr[a][b]);
        tb_json_end(j, ']');
    }
    tb_json_end(j, ']');
    tb_json_obj(j, "start");
    for (int i = 0; i < r->nparam; i++) tb_json_num(j, param[i], r->start_value[i]);
    tb_json_end(j, '}');
    tb_json_int(j, "residuals", r->nres);
    tb_json_int(j, "dof", r->dof);
    tb_json_num(j, "cost", r->cost);
    tb_json_num(j, "rms", r->rms);
    tb_json_num(j, "rms_radius_rel", r->rms_radius_rel);
    tb_json_num(j, "rms_period_rel", r->rms_period_rel);
    tb_json_num(j, "rms_beta0_rel", r->rms_beta0_rel);
    tb_json_num(j, "rms_pos_m", r->rms_pos_m);
    tb_json_num(j, "fit_pct", r->fit_pct);
    tb_json_int(j, "iterations", r->iterations);
    tb_json_int(j, "starts_converged", r->starts_ok);
    tb_json_int(j, "best_start", r->start + 1);
    tb_json_bool(j, "converged", r->converged);
    tb_json_str(j, "message", r->message);
    tb_json_str(j, "jacobian", r->jacobian ? r->jacobian : "finite differences");
    tb_json_int(j, "jacobian_simulations", r->jacobian_sims);
    tb_json_int(j, "jacobian_fallbacks", r->jacobian_fallbacks);
    tb_json_end(j, '}');
}

static void text_fit(FILE *f, const char *const *param, const tb_fit_result *r)
{
    for (int i = 0; i < r->nparam; i++) {
        if (isfinite(r->se[i])) fprintf(f, "  %-20s %.6g +- %.3g\n", param[i], r->value[i], r->se[i]);
        else fprintf(f, "  %-20s %.6g (no SE: %s)\n", param[i], r->value[i], r->dof == 0 ? "exact fit, dof 0" : "singular");
    }
    fprintf(f, "  rms %.4g (%d residuals, dof %d)", r->rms, r->nres, r->dof);
    if (isfinite(r->rms_radius_rel)) fprintf(f, ", radius %.2f %%", 100 * r->rms_radius_rel);
    if (isfinite(r->rms_period_rel)) fprintf(f, ", period %.2f %%", 100 * r->rms_period_rel);
    if (isfinite(r->rms_pos_m)) fprintf(f, ", position %.4f m", r->rms_pos_m);
    if (isfinite(r->fit_pct)) fprintf(f, ", fit %.1f %%", r->fit_pct);
    fprintf(f, "; %s\n", r->message);
}

static tb_status save_robot(const char *path, const tb_robot *rb)
{
    if (!path) return TB_OK;
    tb_outfile o;
    tb_status st = tb_out_open(&o, path);
    if (st) return st;
    tb_robot_write(o.f, rb);
    return tb_out_commit(&o);
}

static bool looks_like_manifest(const char *path)
{
    tb_csv c;
    if (tb_csv_open(&c, path)) { tb_clear_error(); return false; }
    bool m = tb_csv_col(&c, "trial") >= 0;
    tb_csv_close(&c);
    return m;
}

static tb_status apply_bounds(tb_fit_opts *o, const char *spec)
{
    if (!spec) return TB_OK;
    char buf[2048];
    snprintf(buf, sizeof buf, "%s", spec);
    char *save = NULL;
    for (char *tok = strtok_r(buf, ",", &save); tok; tok = strtok_r(NULL, ",", &save)) {
        char *eq = strchr(tok, '='), *colon = eq ? strchr(eq, ':') : NULL;
        if (!eq || !colon) return tb_fail(TB_ERR_USAGE, "--bounds: expected NAME=LO:HI, got '%s'", tok);
        *eq = *colon = '\0';
        int k = -1;
        for (int i = 0; i < o->nparam; i++) if (strcmp(o->param[i], tok) == 0) k = i;
        if (k < 0) return tb_fail(TB_ERR_USAGE, "--bounds: '%s' is not in --params", tok);
        double lo = NAN, hi = NAN;
        if (eq[1] && !tb_parse_double(eq + 1, &lo)) return tb_fail(TB_ERR_USAGE, "--bounds: bad lower bound '%s'", eq + 1);
        if (colon[1] && !tb_parse_double(colon + 1, &hi)) return tb_fail(TB_ERR_USAGE, "--bounds: bad upper bound '%s'", colon + 1);
        // "nan" parses as a number but is no bound: say so rather than drop it.
        if ((eq[1] && isnan(lo)) || (colon[1] && isnan(hi))) return tb_fail(TB_ERR_USAGE, "--bounds: '%s': a bound cannot be NaN", tok);
        if (isfinite(lo) && isfinite(hi) && !(hi > lo))
            return tb_fail(TB_ERR_USAGE, "--bounds: '%s': upper bound %g must exceed lower bound %g", tok, hi, lo);
        o->lo[k] = lo;
        o->hi[k] = hi;
    }
    return TB_OK;
}

static int run_adapt(args *a, FILE *f)
{
    tb_adapt_row *rows;
    size_t n;
    tb_status st = tb_adapt_table_read(a->input, &rows, &n);
    tb_adapt_law law;
    if (st == TB_OK) st = tb_adapt_fit(rows, n, &law);
    free(rows);
    if (st) return tb_report_error("identify", st);
    if (a->json) {
        tb_json j;
        tb_json_init(&j, f, true);
        tb_json_obj(&j, NULL);
        json_law(&j, &law);
        tb_json_end(&j, '}');
        tb_json_finish(&j);
    } else text_law(f, &law, "adaptation law (29)-(30)");
    return 0;
}

static int run_table_or_paper(args *a, FILE *f, bool paper)
{
    tb_summary s;
    tb_status st = tb_summary_load(a->input, &s);
    if (st) return tb_report_error("identify", st);
    bool ref_only = !paper && strcmp(a->sub, "reference") == 0;
    tb_lift_law lift = a->cm.opts.lift;
    a->po.step = paper ? TB_PAPER_ALL : ref_only ? TB_PAPER_REFERENCE : TB_PAPER_TABLE;
    a->po.lift = lift;
    tb_paper_result r;
    st = tb_identify_paper(&a->cm.robot, &s, &a->po, &r);
    tb_summary_free(&s);
    if (st) return tb_report_error("identify", st);
    if ((st = save_robot(a->robot_out, &r.robot))) return tb_report_error("identify", st);
    int n = r.n;
    if (!paper && !ref_only && a->out && !a->json) {
        // `table -o FILE` writes the TABLE CSV itself (for identify adapt).
        const tb_adapt_row *tab = lift == TB_LIFT_BETA ? r.table_beta : r.table_bias;
        fprintf(f, "bias_deg,cd,kd\n");
        for (int i = 0; i < n; i++) fprintf(f, "%.9g,%.9g,%.9g\n", tab[i].bias_deg, tab[i].cd, tab[i].kd_kgm2);
        return 0;
    }
    if (a->json) {
        tb_json j;
        tb_json_init(&j, f, true);
        tb_json_obj(&j, NULL);
        tb_json_obj(&j, "reference_pattern");
        tb_json_num(&j, "bias_deg", r.ref_bias_deg);
        tb_json_num(&j, "amp_deg", r.ref_amp_deg);
        tb_json_num(&j, "freq_hz", r.ref_freq_hz);
        tb_json_bool(&j, "beta0_measured", r.beta0_measured);
        tb_json_end(&j, '}');
        if (r.has_fit_beta) json_fit(&j, "sec32_lift_beta", r.param_beta, &r.fit_beta);
        if (r.has_fit_bias) json_fit(&j, "sec42_lift_bias", r.param_bias, &r.fit_bias);
        for (int w = 0; w < 2; w++) {
            if (!(w ? r.has_law_bias : r.has_law_beta)) continue;
            tb_json_obj(&j, w ? "adapt_lift_bias" : "adapt_lift_beta");
            tb_json_arr(&j, "table");
            const tb_adapt_row *tab = w ? r.table_bias : r.table_beta;
            for (int i = 0; i < n; i++) {
                tb_json_obj(&j, NULL);
                tb_json_num(&j, "bias_deg", tab[i].bias_deg);
                tb_json_num(&j, "cd", tab[i].cd);
                tb_json_num(&j, "kd", tab[i].kd_kgm2);
                tb_json_end(&j, '}');
            }
            tb_json_end(&j, ']');
            json_law(&j, w ? &r.law_bias : &r.law_beta);
            tb_json_end(&j, '}');
        }
        tb_json_end(&j, '}');
        tb_json_finish(&j);
    } else {
        fprintf(f, "reference pattern: bias %g deg, amplitude %g deg, %g Hz%s\n", r.ref_bias_deg, r.ref_amp_deg,
                r.ref_freq_hz, r.beta0_measured ? "" : " (no beta0 measured: lift coefficient kept)");
        if (r.has_fit_beta) { fprintf(f, "Sec 3.2 (lift 20):\n"); text_fit(f, r.param_beta, &r.fit_beta); }
        if (r.has_fit_bias) { fprintf(f, "Sec 4.2 (lift 31):\n"); text_fit(f, r.param_bias, &r.fit_bias); }
        for (int w = 0; w < 2; w++) {
            if (!(w ? r.has_law_bias : r.has_law_beta)) continue;
            const tb_adapt_row *tab = w ? r.table_bias : r.table_beta;
            fprintf(f, "per-bias C_D, K_D with lift (%s):\n", w ? "31" : "20");
            for (int i = 0; i < n; i++) fprintf(f, "  %6g deg  C_D %.4f  K_D %.4e\n", tab[i].bias_deg, tab[i].cd, tab[i].kd_kgm2);
            text_law(f, w ? &r.law_bias : &r.law_beta, w ? "law with lift (31)" : "law (29)-(30) with lift (20)");
        }
    }
    return 0;
}

// *wrote: the result was written to f (also when some trials were skipped).
static int run_fit(args *a, FILE *f, bool *wrote)
{
    *wrote = false;
    tb_fit_opts *o = &a->fo;
    o->model = a->cm.opts;
    o->quiet = !a->verbose;
    tb_status st = apply_bounds(o, a->bounds);
    if (st) return tb_report_error("identify", st);
    tb_summary s = {0};
    tb_manifest m = {0};
    tb_traj_targets tg = {0};
    tb_target_traj *tt = NULL;
    const tb_target_traj *targets = NULL;
    tb_target_steady *ts = NULL;
    size_t ntt = 0;
    int rc = 0;
    struct stat sb;
    tb_forward_set fs = {0, NULL, NULL};
    if (a->trajectories && !(stat(a->input, &sb) == 0 && S_ISDIR(sb.st_mode))) {
        st = tb_fail(TB_ERR_USAGE, "--trajectories needs a batch output directory");
    } else if (a->trajectories) {
        st = tb_forward_set_add_batch(&fs, a->input, false);
        if (st == TB_OK && fs.n == 0) st = tb_fail(TB_ERR_INPUT, "%s: no successful trial in trials.csv", a->input);
        if (st == TB_OK && !(tt = calloc(fs.n, sizeof *tt))) st = tb_fail(TB_ERR_NOMEM, "identify: out of memory");
        for (size_t i = 0; st == TB_OK && i < fs.n; i++) tt[i] = fs.in[i].target;
        targets = tt;
        ntt = fs.n;
    } else if (looks_like_manifest(a->input)) {
        st = tb_manifest_read(a->input, &m);
        for (int i = 0; st == TB_OK && i < m.nerr; i++) fprintf(stderr, "tailbeat identify: skipped: %s\n", m.errors[i]);
        if (st == TB_OK && m.nerr) rc = TB_EXIT_INPUT; // named and skipped: exit 1 at the end (formats.md)
        if (st == TB_OK) st = tb_traj_targets_read(&m, &tg);
        for (int i = 0; i < tg.nskip; i++) fprintf(stderr, "tailbeat identify: skipped: %s\n", tg.skipped[i]);
        if (tg.nskip) rc = TB_EXIT_INPUT;
        targets = tg.target;
        ntt = tg.n;
        if (st == TB_OK && ntt == 0) st = tb_fail(TB_ERR_INPUT, "%s: no trajectory to fit", a->input);
    } else {
        st = tb_summary_load(a->input, &s);
        if (st == TB_OK && !(ts = calloc(s.n + 1, sizeof *ts))) st = tb_fail(TB_ERR_NOMEM, "identify: out of memory");
        for (size_t i = 0; st == TB_OK && i < s.n; i++) ts[i] = tb_target_from_summary(&s.rows[i]);
    }
    tb_fit_result r;
    tb_robot fitted;
    if (st == TB_OK) st = tb_fit(&a->cm.robot, o, ts, s.n, targets, ntt, &r, &fitted);
    if (st == TB_OK) st = save_robot(a->robot_out, &fitted);
    if (st == TB_OK) {
        *wrote = true;
        if (a->json) {
            tb_json j;
            tb_json_init(&j, f, true);
            tb_json_obj(&j, NULL);
            tb_json_str(&j, "input", a->input);
            tb_json_int(&j, "patterns", (long)s.n);
            tb_json_int(&j, "trajectories", (long)ntt);
            json_fit(&j, "fit", o->param, &r);
            tb_json_end(&j, '}');
            tb_json_finish(&j);
        } else {
            fprintf(f, "fit of %d parameter(s) to %zu pattern(s), %zu trajector%s:\n", o->nparam, s.n, ntt, ntt == 1 ? "y" : "ies");
            text_fit(f, o->param, &r);
        }
    }
    tb_traj_targets_free(&tg);
    tb_forward_set_free(&fs);
    free(tt);
    free(ts);
    tb_summary_free(&s);
    tb_manifest_free(&m);
    if (st) return tb_report_error("identify", st);
    return rc;
}

static int identify_option(void *ctx, const char *cmd, int c, const char *arg)
{
    args *a = ctx;
    long l;
    int which;
    switch (c) {
    case O_LIST:
        for (const char *const *p = tb_param_names(); *p; p++) printf("%s\n", *p);
        return 0;
    case O_VERBOSE: a->verbose = true; break;
    case O_TRAJ: a->trajectories = true; break;
    case O_THREADS:
        if (!tb_arg_int(cmd, "--threads", arg, 1, TB_FIT_MAX_THREADS, &l)) return TB_EXIT_USAGE;
        a->fo.threads = (int)l;
        break;
    case O_JACOBIAN:
        if (!tb_arg_choice(cmd, "--jacobian", arg, "sens", "fd", &which)) return TB_EXIT_USAGE;
        a->fo.jacobian_fd = which == 1;
        a->jacobian_given = true;
        break;
    case O_ROBOT_OUT: a->robot_out = arg; break;
    case O_PATTERN: {
        int n;
        if (!tb_arg_list(cmd, "--pattern", arg, a->po.pattern, 3, &n)) return TB_EXIT_USAGE;
        if (n != 3) return tb_usage_error(cmd, "--pattern needs B,A,F (three numbers), got '%s'", arg);
        a->po.have_pattern = true;
        break;
    }
    case O_BIASES: if (!tb_arg_list(cmd, "--biases", arg, a->po.biases_deg, TB_PAPER_MAX_BIAS, &a->po.nbias)) return TB_EXIT_USAGE; break;
    case O_PARAMS: {
        char buf[1024];
        snprintf(buf, sizeof buf, "%s", arg);
        char *save = NULL;
        for (char *tok = strtok_r(buf, ",", &save); tok; tok = strtok_r(NULL, ",", &save)) {
            tb_status st = tb_fit_opts_add(&a->fo, tok);
            if (st) return tb_usage_error(cmd, "%s", tb_last_error());
        }
        break;
    }
    case O_BOUNDS: a->bounds = arg; break;
    case O_STARTS: if (!tb_arg_int(cmd, "--starts", arg, 1, 1000, &l)) return TB_EXIT_USAGE; a->fo.starts = (int)l; break;
    case O_MAXIT: if (!tb_arg_int(cmd, "--max-iter", arg, 1, 100000, &l)) return TB_EXIT_USAGE; a->fo.max_iter = (int)l; break;
    case O_SPREAD: if (!tb_arg_double(cmd, "--spread", arg, &a->fo.spread)) return TB_EXIT_USAGE; break;
    case O_POSSD: if (!tb_arg_positive(cmd, "--pos-sd", arg, &a->fo.pos_sd_m)) return TB_EXIT_USAGE; break;
    case O_WEIGHT:
        if (!tb_arg_choice(cmd, "--weight", arg, "rel", "sd", &which)) return TB_EXIT_USAGE;
        a->fo.weight = which ? TB_WEIGHT_SD : TB_WEIGHT_RELATIVE;
        break;
    default: return TB_CLI_NOT_MINE;
    }
    return TB_CLI_NEXT;
}

int tb_cmd_identify(int argc, char **argv)
{
    const char *cmd = "identify";
    static const struct option OWN[] = {
        {"pattern", required_argument, 0, O_PATTERN}, {"biases", required_argument, 0, O_BIASES},
        {"robot-out", required_argument, 0, O_ROBOT_OUT}, {"params", required_argument, 0, O_PARAMS},
        {"bounds", required_argument, 0, O_BOUNDS}, {"starts", required_argument, 0, O_STARTS},
        {"spread", required_argument, 0, O_SPREAD}, {"weight", required_argument, 0, O_WEIGHT},
        {"pos-sd", required_argument, 0, O_POSSD}, {"max-iter", required_argument, 0, O_MAXIT},
        {"verbose", no_argument, 0, O_VERBOSE},    {"list-params", no_argument, 0, O_LIST},
        {"trajectories", no_argument, 0, O_TRAJ},  {"jacobian", required_argument, 0, O_JACOBIAN},
        {"threads", required_argument, 0, O_THREADS},
    };
    args a;
    memset(&a, 0, sizeof a);
    tb_cli_model_init(&a.cm);
    a.fo = tb_fit_opts_default();
    a.po = tb_paper_opts_default();
    tb_cli_shared sh = {.help = HELP, .rtol = &a.fo.rtol, .cm = &a.cm};
    int rc = tb_cli_shared_parse(&sh, cmd, argc, argv, OWN, (int)(sizeof OWN / sizeof OWN[0]), identify_option, &a);
    if (rc != TB_CLI_NEXT) return rc;
    a.out = sh.out;
    a.json = sh.json;
    if (optind + 2 != argc) return tb_usage_error(cmd, "expected a subcommand (adapt, table, reference, paper, fit) and one input");
    a.sub = argv[optind];
    a.input = argv[optind + 1];
    bool is_fit = strcmp(a.sub, "fit") == 0;
    if (!is_fit && a.fo.nparam) return tb_usage_error(cmd, "--params is for 'identify fit'");
    if (!is_fit && a.jacobian_given) return tb_usage_error(cmd, "--jacobian is for 'identify fit'");
    if (is_fit && a.fo.nparam == 0) return tb_usage_error(cmd, "fit needs --params");
    if (strcmp(a.sub, "adapt") && strcmp(a.sub, "table") && strcmp(a.sub, "reference") && strcmp(a.sub, "paper") && !is_fit)
        return tb_usage_error(cmd, "unknown subcommand '%s'", a.sub);
    tb_outfile of;
    tb_status st = tb_out_open(&of, a.out);
    if (st) return tb_report_error(cmd, st);
    bool wrote = false;
    if (strcmp(a.sub, "adapt") == 0) rc = run_adapt(&a, of.f);
    else if (is_fit) rc = run_fit(&a, of.f, &wrote);
    else rc = run_table_or_paper(&a, of.f, strcmp(a.sub, "paper") == 0);
    // A fit with skipped trials keeps its result; a failed one leaves -o FILE as it was.
    if (rc == TB_EXIT_USAGE || (rc && !wrote)) { tb_out_abort(&of); return rc; }
    if ((st = tb_out_commit(&of))) return tb_report_error(cmd, st);
    return rc;
}
