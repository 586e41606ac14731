// tailbeat steady and tailbeat sim.
#include <getopt.h>
#include <math.h>
#include <string.h>

#include "cli.h"
#include "json.h"
#include "outfile.h"

enum { O_BIAS = 1, O_AMP, O_FREQ, O_PHASE, O_JSON, O_HELP, O_TEND, O_DT, O_FROM, O_RTOL };

typedef struct pattern_args {
    double bias_deg, amp_deg, freq_hz, phase_deg;
    int have;  // bits: 1 bias, 2 amp, 4 freq
} pattern_args;

static int pattern_option(pattern_args *p, const char *cmd, int id, const char *arg, bool *err)
{
    *err = false;
    switch (id) {
    case O_BIAS: *err = !tb_arg_double(cmd, "--bias-deg", arg, &p->bias_deg); p->have |= 1; return 1;
    case O_AMP: *err = !tb_arg_double(cmd, "--amp-deg", arg, &p->amp_deg); p->have |= 2; return 1;
    case O_FREQ: *err = !tb_arg_double(cmd, "--freq-hz", arg, &p->freq_hz); p->have |= 4; return 1;
    case O_PHASE: *err = !tb_arg_double(cmd, "--phase-deg", arg, &p->phase_deg); return 1;
    }
    return 0;
}

// Options shared by steady and sim: the pattern, the model, -o, --rtol, --help.
typedef struct common_args {
    pattern_args pa;
    tb_cli_model cm;
    const char *outpath;
    double rtol;          // NaN: the command's default
} common_args;

static int common_longopts(struct option *lo)
{
    static const struct option C[] = {
        {"bias-deg", required_argument, 0, O_BIAS}, {"amp-deg", required_argument, 0, O_AMP},
        {"freq-hz", required_argument, 0, O_FREQ},  {"phase-deg", required_argument, 0, O_PHASE},
        {"help", no_argument, 0, O_HELP},           {"rtol", required_argument, 0, O_RTOL},
    };
    int n = 0;
    for (size_t i = 0; i < sizeof C / sizeof C[0]; i++) lo[n++] = C[i];
    return tb_cli_model_longopts(lo, n);
}

static void common_init(common_args *ca)
{
    memset(ca, 0, sizeof *ca);
    tb_cli_model_init(&ca->cm);
    ca->rtol = NAN;
}

// The examples that end each --help (after the model options).
static const char STEADY_EXAMPLES[] =
    "examples (from the repository root; a trailing note says what an example needs):\n"
    "  tailbeat steady --bias-deg 20 --amp-deg 15 --freq-hz 0.9 --json\n"
    "  tailbeat steady --bias-deg 0 --amp-deg 15 --freq-hz 0.9 --no-body-motion\n"
    TB_CLI_EXIT_HELP;
static const char SIM_EXAMPLES[] =
    "examples (from the repository root; a trailing note says what an example needs):\n"
    "  tailbeat sim --bias-deg 30 --amp-deg 15 --freq-hz 0.9 --t-end 60 -o /tmp/b30.csv\n"
    "  tailbeat orbit /tmp/b30.csv --json\n"
    TB_CLI_EXIT_HELP;

// Handles option `c`: returns 1 when consumed, 0 when not the common kind,
// and -1 with *exit_code set when the command must stop.
static int common_option(common_args *ca, const char *cmd, const char *help, int c, const char *arg, int *exit_code)
{
    bool err = false;
    if (c == O_HELP || c == 'h') {
        printf("%s\n%s%s", help, TB_CLI_MODEL_HELP, strcmp(cmd, "sim") == 0 ? SIM_EXAMPLES : STEADY_EXAMPLES);
        *exit_code = 0;
        return -1;
    }
    if (c == 'o') { ca->outpath = arg; return 1; }
    if (c == O_RTOL) {
        if (!tb_arg_double(cmd, "--rtol", arg, &ca->rtol)) { *exit_code = TB_EXIT_USAGE; return -1; }
        if (!(ca->rtol > 0)) { *exit_code = tb_usage_error(cmd, "--rtol must be > 0, got %g", ca->rtol); return -1; }
        return 1;
    }
    if (pattern_option(&ca->pa, cmd, c, arg, &err) || tb_cli_model_option(&ca->cm, cmd, c, arg, &err)) {
        if (err) { *exit_code = tb_cli_model_exit(&ca->cm); return -1; }
        return 1;
    }
    return 0;
}

// Validates the pattern and builds the model; prints the error itself.
static int make_model(const char *cmd, const pattern_args *pa, const tb_cli_model *cm, tb_model *m)
{
    if (pa->have != 7) return tb_usage_error(cmd, "--bias-deg, --amp-deg and --freq-hz are required");
    tb_pattern p = tb_pattern_deg(pa->bias_deg, pa->amp_deg, pa->freq_hz);
    p.phase_rad = pa->phase_deg * M_PI / 180;
    tb_status st = tb_model_init(m, &cm->robot, &p, &cm->opts);
    if (st) return tb_report_error(cmd, st);
    return 0;
}

static const char STEADY_HELP[] =
    "usage: tailbeat steady --bias-deg B --amp-deg A --freq-hz F [model options] [--json] [-o FILE]\n"
    "Periodic steady state by Newton shooting over one tail-beat period. Prints\n"
    "radius_m, period_s, speed_mps, beta0_rad (28), thrust_n (26); a straight\n"
    "pattern gives radius_m null and straight true.\n"
    "  --phase-deg P   tail-beat phase (25)\n"
    "  --rtol R        integrator relative tolerance (default 1e-8)\n";


int tb_cmd_steady(int argc, char **argv)
{
    const char *cmd = "steady";
    struct option lo[40];
    int n = common_longopts(lo);
    lo[n++] = (struct option){"json", no_argument, 0, O_JSON};
    memset(&lo[n], 0, sizeof lo[n]);
    common_args ca;
    common_init(&ca);
    bool json = false;
    int c, rc;
    optind = 1;
    while ((c = getopt_long(argc, argv, "o:h", lo, NULL)) != -1) {
        int k = common_option(&ca, cmd, STEADY_HELP, c, optarg, &rc);
        if (k < 0) return rc;
        if (k) continue;
        if (c == O_JSON) { json = true; continue; }
        return tb_bad_option(cmd, c);
    }
    if (optind < argc) return tb_usage_error(cmd, "unexpected argument '%s'", argv[optind]);
    tb_steady_opts so = tb_steady_opts_default();
    if (!isnan(ca.rtol)) { so.rtol = ca.rtol; so.atol = ca.rtol * 1e-2; }
    const pattern_args pa = ca.pa;
    const tb_cli_model cm = ca.cm;
    const char *outpath = ca.outpath;
    tb_model m;
    if ((rc = make_model(cmd, &pa, &cm, &m))) return rc;
    tb_steady s;
    tb_status st = tb_steady_solve(&m, &so, &s);
    if (st) return tb_report_error(cmd, st);
    tb_outfile of;
    if ((st = tb_out_open(&of, outpath))) return tb_report_error(cmd, st);
    FILE *f = of.f;
    if (json) {
        tb_json j;
        tb_json_init(&j, f, true);
        tb_json_obj(&j, NULL);
        tb_json_num(&j, "bias_deg", pa.bias_deg);
        tb_json_num(&j, "amp_deg", pa.amp_deg);
        tb_json_num(&j, "freq_hz", pa.freq_hz);
        tb_json_bool(&j, "straight", s.straight);
        tb_json_num(&j, "radius_m", s.radius_m);
        tb_json_num(&j, "radius_strobe_m", s.radius_strobe_m);
        tb_json_num(&j, "period_s", s.period_s);
        tb_json_num(&j, "speed_mps", s.speed_mps);
        tb_json_num(&j, "speed_abs_mps", s.speed_abs_mps);
        tb_json_num(&j, "beta0_rad", s.beta0_rad);
        tb_json_num(&j, "beta_mean_rad", s.beta_mean_rad);
        tb_json_num(&j, "thrust_n", s.thrust_n);
        tb_json_num(&j, "yaw_rate_radps", s.yaw_rate_radps);
        tb_json_num(&j, "dpsi_per_cycle_rad", s.dpsi_rad);
        tb_json_num(&j, "drift_vx_mps", s.drift_vx_mps);
        tb_json_num(&j, "drift_vy_mps", s.drift_vy_mps);
        tb_json_num(&j, "cd", m.cd);
        tb_json_num(&j, "kd", m.kd);
        tb_json_num(&j, "cl", m.cl);
        tb_json_str(&j, "drag", cm.opts.drag == TB_DRAG_FIXED ? "fixed" : "adapted");
        tb_json_str(&j, "lift", cm.opts.lift == TB_LIFT_BETA ? "beta" : "bias");
        tb_json_bool(&j, "body_motion", cm.opts.body_motion);
        tb_json_int(&j, "newton_iterations", s.iterations);
        tb_json_int(&j, "cycles_integrated", s.cycles);
        tb_json_num(&j, "residual", s.residual);
        tb_json_end(&j, '}');
        tb_json_finish(&j);
    } else {
        if (s.straight) fprintf(f, "straight: true\n");
        else fprintf(f, "radius_m: %.6g\nperiod_s: %.6g\n", s.radius_m, s.period_s);
        fprintf(f, "speed_mps: %.6g\nbeta0_rad: %.6g\nthrust_n: %.6g\n", s.speed_mps, s.beta0_rad, s.thrust_n);
    }
    if ((st = tb_out_commit(&of))) return tb_report_error(cmd, st);
    return 0;
}

static const char SIM_HELP[] =
    "usage: tailbeat sim --bias-deg B --amp-deg A --freq-hz F [model options] [-o traj.csv]\n"
    "Integrates the model with CVODES from rest at the origin (or --from) and writes a\n"
    "trajectory CSV: t,x,y,psi,u,v,r,alpha,beta,fhx,fhy,mhz. Output is synthetic and\n"
    "labelled so in its metadata.\n"
    "  --t-end S        end time (default 30 s)\n"
    "  --dt S           output interval (default 1/30 s)\n"
    "  --phase-deg P    tail-beat phase\n"
    "  --from X,Y,PSI,U,V,R   initial state (pool m, rad, body-frame m/s, rad/s); with a servo\n"
    "                   lag the servo starts at the command's start angle when U, V, R are 0\n"
    "                   (from rest), else on its periodic response (already swimming)\n"
    "  --rtol R         relative tolerance (default 1e-8)\n";


int tb_cmd_sim(int argc, char **argv)
{
    const char *cmd = "sim";
    struct option lo[40];
    int n = common_longopts(lo);
    lo[n++] = (struct option){"t-end", required_argument, 0, O_TEND};
    lo[n++] = (struct option){"dt", required_argument, 0, O_DT};
    lo[n++] = (struct option){"from", required_argument, 0, O_FROM};
    memset(&lo[n], 0, sizeof lo[n]);
    common_args ca;
    common_init(&ca);
    tb_sim_opts so = tb_sim_opts_default();
    int c, rc;
    optind = 1;
    while ((c = getopt_long(argc, argv, "o:h", lo, NULL)) != -1) {
        int k = common_option(&ca, cmd, SIM_HELP, c, optarg, &rc);
        if (k < 0) return rc;
        if (k) continue;
        if (c == O_TEND) { if (!tb_arg_double(cmd, "--t-end", optarg, &so.t1_s)) return TB_EXIT_USAGE; continue; }
        if (c == O_DT) { if (!tb_arg_double(cmd, "--dt", optarg, &so.dt_out_s)) return TB_EXIT_USAGE; continue; }
        if (c == O_FROM) {
            int k6;
            if (!tb_arg_list(cmd, "--from", optarg, so.y0, 6, &k6)) return TB_EXIT_USAGE;
            if (k6 != 6) return tb_usage_error(cmd, "--from needs six numbers X,Y,PSI,U,V,R, got %d", k6);
            so.has_y0 = true;
            continue;
        }
        return tb_bad_option(cmd, c);
    }
    if (optind < argc) return tb_usage_error(cmd, "unexpected argument '%s'", argv[optind]);
    if (!isnan(ca.rtol)) { so.rtol = ca.rtol; so.atol = ca.rtol * 1e-2; }
    const pattern_args pa = ca.pa;
    const tb_cli_model cm = ca.cm;
    const char *outpath = ca.outpath;
    tb_model m;
    if ((rc = make_model(cmd, &pa, &cm, &m))) return rc;
    if (so.has_y0 && m.nstate == 7) { // a servo at rest stands at the command's start; a swimming one is periodic
        double cmd3[3];
        tb_model_tail_cmd(&m, so.t0_s, cmd3);
        bool rest = so.y0[3] == 0 && so.y0[4] == 0 && so.y0[5] == 0;
        so.y0[6] = rest ? cmd3[0] : tb_model_tail_periodic(&m, so.t0_s);
    }
    // Opened first: a long run must not be lost to an unwritable -o.
    tb_outfile of;
    tb_status st = tb_out_open(&of, outpath);
    if (st) return tb_report_error(cmd, st);
    tb_traj tr;
    if ((st = tb_simulate(&m, &so, &tr))) { tb_out_abort(&of); return tb_report_error(cmd, st); }
    tb_traj_set_meta(&tr, "synthetic", "true (simulated by tailbeat sim)");
    tb_traj_set_meta_num(&tr, "bias_deg", pa.bias_deg);
    tb_traj_set_meta_num(&tr, "amp_deg", pa.amp_deg);
    tb_traj_set_meta_num(&tr, "freq_hz", pa.freq_hz);
    tb_traj_set_meta_num(&tr, "phase_deg", pa.phase_deg);
    tb_traj_set_meta_num(&tr, "t_start", so.t0_s);
    tb_traj_set_meta(&tr, "source", "tailbeat sim");
    tb_traj_set_meta(&tr, "drag", cm.opts.drag == TB_DRAG_FIXED ? "fixed" : "adapted");
    tb_traj_set_meta(&tr, "lift", cm.opts.lift == TB_LIFT_BETA ? "beta" : "bias");
    tb_traj_set_meta(&tr, "body_motion", cm.opts.body_motion ? "true" : "false");
    st = tb_traj_write(of.f, &tr);
    tb_traj_free(&tr);
    if (st == TB_OK) st = tb_out_commit(&of);
    tb_out_abort(&of);
    if (st) return tb_report_error(cmd, st);
    return 0;
}
