// tailbeat report: a self-contained HTML page for a batch output directory.
#include <getopt.h>
#include <string.h>

#include "cli.h"

static const char HELP[] =
    "usage: tailbeat report OUTDIR [-o report.html] [--robot FILE] [--no-identify] [--title TEXT] [--timestamp]\n"
    "Writes one self-contained HTML page (inline SVG, no external resources) for a tailbeat batch output\n"
    "directory: the trials with a thumbnail of each track (the tracker's overlay image, else the path), the\n"
    "measured summary, the comparator's figures and error tables (files also in OUTDIR/compare/) and the\n"
    "coefficients identified as in Secs 3.2, 4.1 and 4.2. Default output: OUTDIR/report.html.\n"
    "  --robot FILE     robot and coefficients of the model variants (default: the paper's)\n"
    "  --no-identify    skip the Sec 3.2 / 4.1 identification table\n"
    "  --title TEXT     page title\n"
    "  --timestamp      say when the page was made (by default the same inputs give the same bytes)\n"
    "examples (from the repository root; a trailing note says what an example needs):\n"
    "  tailbeat report /tmp/batch -o /tmp/report.html   (after the batch example: tailbeat batch --help)\n"
    TB_CLI_EXIT_HELP;


int tb_cmd_report(int argc, char **argv)
{
    const char *cmd = "report";
    enum { O_HELP = 1, O_NOID, O_TITLE, O_TIME };
    struct option lo[40] = {
        {"help", no_argument, 0, O_HELP}, {"no-identify", no_argument, 0, O_NOID}, {"title", required_argument, 0, O_TITLE},
        {"timestamp", no_argument, 0, O_TIME},
    };
    int n = tb_cli_model_longopts(lo, 4);
    memset(&lo[n], 0, sizeof lo[n]);
    tb_cli_model cm;
    tb_cli_model_init(&cm);
    tb_report_opts o = tb_report_opts_default();
    const char *out = NULL;
    bool err = false;
    int c;
    optind = 1;
    while ((c = getopt_long(argc, argv, "o:h", lo, NULL)) != -1) {
        if (c == 'h' || c == O_HELP) { printf("%s", HELP); return 0; }
        if (c == 'o') { out = optarg; continue; }
        if (c == O_NOID) { o.identify = false; continue; }
        if (c == O_TITLE) { o.title = optarg; continue; }
        if (c == O_TIME) { o.timestamp = true; continue; }
        if (tb_cli_model_option(&cm, cmd, c, optarg, &err)) {
            if (err) return tb_cli_model_exit(&cm);
            continue;
        }
        return tb_bad_option(cmd, c);
    }
    if (optind + 1 != argc) return tb_usage_error(cmd, "expected one batch output directory");
    o.compare.robot = cm.robot;
    o.compare.model = cm.opts;
    tb_status st = tb_report_write(argv[optind], out, &o);
    if (st) return tb_report_error(cmd, st);
    return 0;
}
