// Helpers shared by the subcommands: messages, number parsing, model options.
#include <getopt.h>
#include <math.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "cli.h"
#include "csv.h"

int tb_usage_error(const char *cmd, const char *fmt, ...)
{
    va_list ap;
    fprintf(stderr, "tailbeat %s: ", cmd);
    va_start(ap, fmt);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fprintf(stderr, " (see tailbeat %s --help)\n", cmd);
    return TB_EXIT_USAGE;
}

int tb_bad_option(const char *cmd, int c)
{
    // getopt_long has printed what is wrong ("unrecognized option '--x'",
    // "option '--dt' requires an argument"); only point to the help.
    if (c == '?' || c == ':') fprintf(stderr, "tailbeat %s: see tailbeat %s --help\n", cmd, cmd);
    else fprintf(stderr, "tailbeat %s: option not handled (see tailbeat %s --help)\n", cmd, cmd);
    return TB_EXIT_USAGE;
}

const char *tb_cli_message(const char *cmd, const char *msg)
{
    // The library names its module ("orbit: 2 valid samples"), which is the
    // command's own name when the command prints it after "tailbeat orbit: ".
    static char buf[2048];
    char word[64];
    snprintf(word, sizeof word, "%s: ", cmd);
    size_t n = strlen(word);
    if (strncmp(msg, word, n) == 0) return msg + n;
    char inner[72];
    snprintf(inner, sizeof inner, ": %s", word);
    const char *p = strstr(msg, inner);
    if (!p || strlen(msg) >= sizeof buf) return msg;
    size_t head = (size_t)(p - msg) + 2;
    memcpy(buf, msg, head);
    snprintf(buf + head, sizeof buf - head, "%s", p + 2 + n);
    return buf;
}

int tb_report_error(const char *cmd, tb_status st)
{
    fprintf(stderr, "tailbeat %s: %s\n", cmd, tb_last_error()[0] ? tb_cli_message(cmd, tb_last_error()) : tb_status_str(st));
    return st == TB_ERR_USAGE ? TB_EXIT_USAGE : TB_EXIT_INPUT;
}

bool tb_arg_double(const char *cmd, const char *opt, const char *s, double *out)
{
    if (!s || !tb_parse_double(s, out) || isnan(*out)) {
        fprintf(stderr, "tailbeat %s: %s: '%s' is not a finite number%s\n", cmd, opt, s ? s : "", tb_number_note(s));
        return false;
    }
    return true;
}

bool tb_arg_list(const char *cmd, const char *opt, const char *s, double *v, int max, int *n)
{
    *n = 0;
    const char *p = s ? s : "";
    if (!*p) { fprintf(stderr, "tailbeat %s: %s: empty list\n", cmd, opt); return false; }
    for (;;) {
        const char *e = strchr(p, ',');
        size_t len = e ? (size_t)(e - p) : strlen(p);
        char tok[128];
        if (*n == max) { fprintf(stderr, "tailbeat %s: %s: more than %d numbers in '%s'\n", cmd, opt, max, s); return false; }
        // An empty item ("20,,30", a trailing comma) is a typo, not nothing.
        if (len == 0 && !e && *n > 0) { fprintf(stderr, "tailbeat %s: %s: trailing comma in '%s'\n", cmd, opt, s); return false; }
        if (len == 0) { fprintf(stderr, "tailbeat %s: %s: empty field %d in '%s'\n", cmd, opt, *n + 1, s); return false; }
        if (len >= sizeof tok) { fprintf(stderr, "tailbeat %s: %s: '%.*s' is not a finite number\n", cmd, opt, (int)len, p); return false; }
        memcpy(tok, p, len);
        tok[len] = '\0';
        if (!tb_arg_double(cmd, opt, tok, &v[*n])) return false;
        (*n)++;
        if (!e) return true;
        p = e + 1;
    }
}

bool tb_arg_positive(const char *cmd, const char *opt, const char *s, double *out)
{
    if (!tb_arg_double(cmd, opt, s, out)) return false;
    if (*out > 0) return true;
    tb_usage_error(cmd, "%s must be > 0, got %g", opt, *out);
    return false;
}

bool tb_arg_choice(const char *cmd, const char *opt, const char *s, const char *a, const char *b, int *which)
{
    if (strcmp(s, a) == 0) { *which = 0; return true; }
    if (strcmp(s, b) == 0) { *which = 1; return true; }
    tb_usage_error(cmd, "%s must be '%s' or '%s', got '%s'", opt, a, b, s);
    return false;
}

bool tb_arg_int(const char *cmd, const char *opt, const char *s, long lo, long hi, long *out)
{
    char *end;
    long v = s ? strtol(s, &end, 10) : 0;
    if (!s || end == s || *end || v < lo || v > hi) {
        fprintf(stderr, "tailbeat %s: %s: '%s' is not a whole number in [%ld, %ld]\n", cmd, opt, s ? s : "", lo, hi);
        return false;
    }
    *out = v;
    return true;
}

bool tb_arg_term(const char *cmd, const char *opt, const char *s, tb_effects *fx)
{
    tb_term t;
    tb_status st = tb_term_parse(s ? s : "", &t);
    if (st == TB_OK && !strchr(s, '=')) st = tb_fail(TB_ERR_INPUT, "term '%s': expected EQ:TERM=COEF", s);
    if (st == TB_OK) st = tb_effects_add_term(fx, &t);
    if (st) fprintf(stderr, "tailbeat %s: %s: %s\n", cmd, opt, tb_cli_message(cmd, tb_last_error()));
    return st == TB_OK;
}

void tb_cli_model_init(tb_cli_model *cm)
{
    cm->robot = tb_robot_default();
    cm->opts = tb_model_opts_default();
    cm->robot_path = NULL;
    cm->input_error = false;
}

int tb_cli_model_exit(const tb_cli_model *cm) { return cm->input_error ? TB_EXIT_INPUT : TB_EXIT_USAGE; }

enum {
    O_ROBOT = TB_OPT_MODEL_BASE, O_DRAG, O_LIFT, O_NOBODY, O_CURRENT, O_SERVO, O_OFFSET, O_AOA, O_LINDRAG,
    O_FLEX, O_TIMEBASE, O_TERM, O_MODEL, O_END
};

const char TB_CLI_MODEL_HELP[] =
    "model options:\n"
    "  --model FILE          a model file (discover --model-out; docs/formats.md): its robot,\n"
    "                        variant, effects and terms, as if given by the options below\n"
    "                        (options after it change or add to them)\n"
    "  --robot FILE          robot parameters (INI; default: the paper's Table 1 robot)\n"
    "  --drag fixed|adapted  constant drag (Sec 3.2) or bias-adapted drag (29)-(30)\n"
    "  --lift beta|bias      lift from the angle of attack (20) or from the bias (31)\n"
    "  --no-body-motion      tail force without the body motion (27) instead of (13)\n"
    "effects (model extensions):\n"
    "  --current VX,VY       uniform water current, pool frame, m/s\n"
    "  --servo-tau S         first-order servo lag, s\n"
    "  --bias-offset-deg D   servo zero offset added to the bias, deg\n"
    "  --aoa-drag CD1,KD1    extra drag C_D += CD1 a0^2, K_D += KD1 |a0|\n"
    "  --linear-drag B       added linear surge damping, N s/m\n"
    "  --tail-flex GAIN,LAG  tail amplitude gain and phase lag (rad)\n"
    "  --timebase S          true time / recorded time\n"
    "  --term EQ:TERM=COEF   add COEF * TERM to equation EQ (surge, sway, yaw), N or N m;\n"
    "                        TERM: u, v, r, alpha, alphadot, abs(u), abs(v), abs(r) joined\n"
    "                        by '*', or 1 (repeatable, at most 8)\n";

int tb_cli_model_longopts(struct option *o, int n)
{
    static const struct option M[] = {
        {"robot", required_argument, 0, O_ROBOT},     {"drag", required_argument, 0, O_DRAG},
        {"lift", required_argument, 0, O_LIFT},       {"no-body-motion", no_argument, 0, O_NOBODY},
        {"current", required_argument, 0, O_CURRENT}, {"servo-tau", required_argument, 0, O_SERVO},
        {"bias-offset-deg", required_argument, 0, O_OFFSET}, {"aoa-drag", required_argument, 0, O_AOA},
        {"linear-drag", required_argument, 0, O_LINDRAG}, {"tail-flex", required_argument, 0, O_FLEX},
        {"timebase", required_argument, 0, O_TIMEBASE}, {"term", required_argument, 0, O_TERM},
        {"model", required_argument, 0, O_MODEL},
    };
    for (size_t i = 0; i < sizeof M / sizeof M[0]; i++) o[n++] = M[i];
    return n;
}

static bool pair(const char *cmd, const char *opt, const char *arg, double *a, double *b)
{
    double v[2];
    int n;
    if (!tb_arg_list(cmd, opt, arg, v, 2, &n)) return false;
    if (n != 2) {
        fprintf(stderr, "tailbeat %s: %s: expected two numbers 'A,B', got '%s'\n", cmd, opt, arg ? arg : "");
        return false;
    }
    *a = v[0];
    *b = v[1];
    return true;
}

int tb_cli_model_option(tb_cli_model *cm, const char *cmd, int id, const char *arg, bool *err)
{
    tb_effects *e = &cm->opts.fx;
    *err = false;
    switch (id) {
    case O_ROBOT: {
        cm->robot_path = arg;
        tb_status st = tb_robot_load(arg, &cm->robot);
        if (st) { tb_report_error(cmd, st); *err = true; cm->input_error = true; }
        return 1;
    }
    case O_MODEL: {
        cm->robot_path = arg;
        tb_status st = tb_model_file_load(arg, &cm->robot, &cm->opts);
        if (st) { tb_report_error(cmd, st); *err = true; cm->input_error = true; }
        return 1;
    }
    case O_DRAG:
        if (strcmp(arg, "fixed") == 0) cm->opts.drag = TB_DRAG_FIXED;
        else if (strcmp(arg, "adapted") == 0) cm->opts.drag = TB_DRAG_ADAPTED;
        else { fprintf(stderr, "tailbeat %s: --drag must be 'fixed' or 'adapted', got '%s'\n", cmd, arg); *err = true; }
        return 1;
    case O_LIFT:
        if (strcmp(arg, "beta") == 0) cm->opts.lift = TB_LIFT_BETA;
        else if (strcmp(arg, "bias") == 0) cm->opts.lift = TB_LIFT_BIAS;
        else { fprintf(stderr, "tailbeat %s: --lift must be 'beta' or 'bias', got '%s'\n", cmd, arg); *err = true; }
        return 1;
    case O_NOBODY: cm->opts.body_motion = false; return 1;
    case O_CURRENT: *err = !pair(cmd, "--current", arg, &e->current_vx_mps, &e->current_vy_mps); return 1;
    case O_SERVO: *err = !tb_arg_double(cmd, "--servo-tau", arg, &e->servo_tau_s); return 1;
    case O_OFFSET:
        *err = !tb_arg_double(cmd, "--bias-offset-deg", arg, &e->bias_offset_rad);
        e->bias_offset_rad *= M_PI / 180;
        return 1;
    case O_AOA: *err = !pair(cmd, "--aoa-drag", arg, &e->aoa_cd1, &e->aoa_kd1_kgm2); return 1;
    case O_LINDRAG: *err = !tb_arg_double(cmd, "--linear-drag", arg, &e->linear_drag_nspm); return 1;
    case O_FLEX: *err = !pair(cmd, "--tail-flex", arg, &e->flex_gain, &e->flex_lag_rad); return 1;
    case O_TIMEBASE: *err = !tb_arg_double(cmd, "--timebase", arg, &e->timebase_scale); return 1;
    case O_TERM: *err = !tb_arg_term(cmd, "--term", arg, e); return 1;
    }
    return 0;
}

// The shared options, the command's own[0..nown), the model options and the
// terminator: lo must hold nown + 17 entries.
static void shared_longopts(struct option *lo, const struct option *own, int nown)
{
    static const struct option S[] = {
        {"json", no_argument, 0, TB_OPT_JSON},
        {"help", no_argument, 0, TB_OPT_HELP},
        {"rtol", required_argument, 0, TB_OPT_RTOL},
    };
    int n = 0;
    for (size_t i = 0; i < sizeof S / sizeof S[0]; i++) lo[n++] = S[i];
    for (int i = 0; i < nown; i++) lo[n++] = own[i];
    n = tb_cli_model_longopts(lo, n);
    memset(&lo[n], 0, sizeof lo[n]);
}

// Handles option `c` when it is a shared one, else reports it unknown.
static int shared_option(tb_cli_shared *sh, const char *cmd, int c, const char *arg)
{
    bool err = false;
    switch (c) {
    case 'h': case TB_OPT_HELP: printf("%s", sh->help); return TB_EXIT_OK;
    case 'o': sh->out = arg; return TB_CLI_NEXT;
    case TB_OPT_JSON: sh->json = true; return TB_CLI_NEXT;
    case TB_OPT_RTOL: return tb_arg_positive(cmd, "--rtol", arg, sh->rtol) ? TB_CLI_NEXT : TB_EXIT_USAGE;
    default:
        if (tb_cli_model_option(sh->cm, cmd, c, arg, &err)) return err ? tb_cli_model_exit(sh->cm) : TB_CLI_NEXT;
        return tb_bad_option(cmd, c);
    }
}

int tb_cli_shared_parse(tb_cli_shared *sh, const char *cmd, int argc, char **argv, const struct option *own, int nown,
                        tb_cli_own_fn own_option, void *ctx)
{
    enum { CAP = 64 };
    struct option lo[CAP];
    if (nown < 0 || nown + 17 > CAP) return tb_usage_error(cmd, "internal: %d options are too many", nown);
    shared_longopts(lo, own, nown);
    int c;
    optind = 1;
    while ((c = getopt_long(argc, argv, "o:h", lo, NULL)) != -1) {
        int rc = own_option(ctx, cmd, c, optarg);
        if (rc == TB_CLI_NOT_MINE) rc = shared_option(sh, cmd, c, optarg);
        if (rc != TB_CLI_NEXT) return rc;
    }
    return TB_CLI_NEXT;
}

const char *tb_cli_manifest_path(const char *arg, char *buf, size_t cap)
{
    struct stat sb;
    if (stat(arg, &sb) != 0 || !S_ISDIR(sb.st_mode)) return arg;
    // A batch output directory: its manifest of the tracked trajectories.
    size_t n = strlen(arg);
    while (n > 1 && arg[n - 1] == '/') n--;
    if (snprintf(buf, cap, "%.*s/%s", (int)n, arg, TB_BATCH_TRAJ_MANIFEST) >= (int)cap) return arg;
    if (stat(buf, &sb) == 0) return buf;
    // A campaign directory (tailbeat synth -o DIR): its manifest.csv.
    if (snprintf(buf, cap, "%.*s/manifest.csv", (int)n, arg) < (int)cap && stat(buf, &sb) == 0) return buf;
    tb_fail(TB_ERR_INPUT, "%s is a directory without %s or manifest.csv: give a Trial manifest CSV, the output "
            "directory of tailbeat batch (which writes %s) or of tailbeat synth", arg, TB_BATCH_TRAJ_MANIFEST,
            TB_BATCH_TRAJ_MANIFEST);
    return NULL;
}
