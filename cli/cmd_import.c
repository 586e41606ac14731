// tailbeat import: real trajectories into tailbeat's formats.
#include <getopt.h>
#include <string.h>

#include "cli.h"
#include "json.h"

static const char HELP[] =
    "usage: tailbeat import tanlab DIR -o MANIFEST.csv [--amp LIST] [--bias LIST] [--json]\n"
    "Converts the Tan lab robotic-fish trajectories (DIR: shared/real/tanlab-koopman or its trainingData)\n"
    "into one Trajectory CSV per trial (t,x,y,psi,u,v,r; pattern in the metadata) in the manifest's folder\n"
    "under traj/, and a Trial manifest. Never writes inside DIR. Prints what the trials can and cannot\n"
    "identify (they are short: steady turning is not reached).\n"
    "  --amp LIST    amplitudes to import, deg (e.g. 15,20; default all)\n"
    "  --bias LIST   biases to import, deg (default all)\n"
    "  --json        the import figures as JSON on stdout\n"
    "examples (from the repository root; a trailing note says what an example needs):\n"
    "  tailbeat import tanlab ../shared/real/tanlab-koopman -o /tmp/real/manifest.csv   (with the Tan lab data in ../shared)\n"
    "  tailbeat import tanlab ../shared/real/tanlab-koopman --amp 15 --bias 0,20 -o /tmp/real15/manifest.csv --json   (with the Tan lab data in ../shared)\n"
    TB_CLI_EXIT_HELP;


int tb_cmd_import(int argc, char **argv)
{
    const char *cmd = "import";
    enum { O_HELP = 1, O_AMP, O_BIAS, O_JSON };
    static const struct option lo[] = {
        {"help", no_argument, 0, O_HELP}, {"amp", required_argument, 0, O_AMP},
        {"bias", required_argument, 0, O_BIAS}, {"json", no_argument, 0, O_JSON}, {0, 0, 0, 0},
    };
    tb_import_opts o = tb_import_opts_default();
    const char *out = NULL;
    bool json = false;
    int c;
    optind = 1;
    while ((c = getopt_long(argc, argv, "o:h", lo, NULL)) != -1) {
        switch (c) {
        case 'h': case O_HELP: printf("%s", HELP); return 0;
        case 'o': out = optarg; break;
        case O_JSON: json = true; break;
        case O_AMP: if (!tb_arg_list(cmd, "--amp", optarg, o.amp_deg, 16, &o.namp)) return TB_EXIT_USAGE; break;
        case O_BIAS: if (!tb_arg_list(cmd, "--bias", optarg, o.bias_deg, 32, &o.nbias)) return TB_EXIT_USAGE; break;
        default: return tb_bad_option(cmd, c);
        }
    }
    if (optind + 2 != argc) return tb_usage_error(cmd, "expected a format (tanlab) and a DIR");
    if (strcmp(argv[optind], "tanlab") != 0) return tb_usage_error(cmd, "unknown format '%s' (known: tanlab)", argv[optind]);
    if (!out) return tb_usage_error(cmd, "-o MANIFEST.csv is required");
    tb_import_stats s;
    tb_status st = tb_import_tanlab(argv[optind + 1], out, &o, &s);
    if (st) return tb_report_error(cmd, st);
    char text[4096];
    tb_import_explain(&s, text, sizeof text);
    if (json) {
        tb_json j;
        tb_json_init(&j, stdout, true);
        tb_json_obj(&j, NULL);
        tb_json_str(&j, "manifest", out);
        tb_json_int(&j, "folders", s.folders);
        tb_json_int(&j, "trials", s.trials);
        tb_json_int(&j, "skipped", s.skipped);
        tb_json_num(&j, "min_duration_s", s.min_duration_s);
        tb_json_num(&j, "max_duration_s", s.max_duration_s);
        tb_json_num(&j, "mean_duration_s", s.mean_duration_s);
        tb_json_int(&j, "turning", s.turning);
        tb_json_int(&j, "full_revolution", s.full_revolution);
        tb_json_num(&j, "max_revolutions", s.max_revolutions);
        tb_json_num(&j, "mean_speed_mps", s.mean_speed_mps);
        tb_json_bool(&j, "steady_turning_reached", s.full_revolution > 0);
        tb_json_str(&j, "identifiability", text);
        tb_json_end(&j, '}');
        tb_json_finish(&j);
    } else fputs(text, stdout);
    return s.skipped ? TB_EXIT_INPUT : 0;
}
