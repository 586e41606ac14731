// tailbeat batch: a whole campaign, in parallel worker processes.
#include <getopt.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "cli.h"

static const char HELP[] =
    "usage: tailbeat batch MANIFEST.csv -o OUTDIR [-j N] [--only TRIAL] [options]\n"
    "       tailbeat batch MANIFEST.csv --list\n"
    "For every trial: track the video (when the source is one) and analyse the orbit; then aggregate the\n"
    "repetitions of each pattern group into OUTDIR/summary.csv (mean and SD, Measured summary CSV) and list\n"
    "every trial with its figures and flags in OUTDIR/trials.csv, and the trials analysed successfully, with\n"
    "their trajectories as sources, in the Trial manifest OUTDIR/traj-manifest.csv (what tailbeat discover\n"
    "OUTDIR reads; compare and report take OUTDIR too). Per-trial results are OUTDIR/trials/ID.csv,\n"
    "tracked trajectories OUTDIR/traj/ID.csv, overlay thumbnails OUTDIR/overlay/ID.png. A trajectory CSV with a\n"
    "calib has its px, py mapped to pool metres (into OUTDIR/traj/ID.csv); one that already has x, y is refused as\n"
    "ambiguous. Bad manifest rows are named and skipped, a failing trial is reported and the rest carry on (both:\n"
    "exit status 1 at the end).\n"
    "Re-running skips trials whose result is newer than their source and calibration and was made with the\n"
    "same settings. Every file is written to a temporary and renamed; the temporaries a killed run left behind\n"
    "(NAME.tmp.PID, the process gone) are removed by the next run without --only.\n"
    "  -j, --jobs N        worker processes (default 1)\n"
    "  --only TRIAL        run one trial only, no aggregation (for GNU parallel, Slurm: scripts/batch-*.sh)\n"
    "  --list              print the usable trial ids, one per line, and exit\n"
    "  --force             re-run trials that are up to date\n"
    "  --no-aggregate      do not write trials.csv and summary.csv\n"
    "  --no-overlay        no overlay thumbnails for video trials\n"
    "  --quiet             no per-trial progress\n"
    "  --min-revolutions R a turning trial enters the summary when its window covers R turns (default 0.75)\n"
    "orbit analysis (see tailbeat orbit --help):\n"
    "  --window T0,T1      analysis window, s (default: automatic steady-turning detection)\n"
    "  --no-drift          fit a fixed centre\n"
    "  --cycle-average     fit the cycle-averaged path\n"
    "  --bootstrap N       bootstrap replicates for the standard errors (default 200)\n"
    "  --yardstick         the paper's hand protocol (Sec 3.1) instead of the fits\n"
    "tracking (video sources):\n"
    "  --dark-target       dark object on a light background\n"
    "  --mog2              OpenCV MOG2 background\n"
    "  --threshold T       difference threshold (default automatic)\n"
    "examples (from the repository root; a trailing note says what an example needs):\n"
    "  tailbeat batch sample-data/campaign/manifest.csv --list\n"
    "  tailbeat batch sample-data/campaign/manifest.csv -j 2 -o /tmp/batch   (about 30 s)\n"
    TB_CLI_EXIT_HELP;


enum { O_HELP = 1, O_ONLY, O_LIST, O_FORCE, O_NOAGG, O_NOOVL, O_QUIET, O_WINDOW, O_NODRIFT, O_CYCLE, O_BOOT, O_YARD,
       O_DARK, O_MOG2, O_THRESH, O_MINREV };

int tb_cmd_batch(int argc, char **argv)
{
    const char *cmd = "batch";
    static const struct option lo[] = {
        {"help", no_argument, 0, O_HELP},        {"jobs", required_argument, 0, 'j'},
        {"only", required_argument, 0, O_ONLY},  {"list", no_argument, 0, O_LIST},
        {"force", no_argument, 0, O_FORCE},      {"no-aggregate", no_argument, 0, O_NOAGG},
        {"no-overlay", no_argument, 0, O_NOOVL}, {"quiet", no_argument, 0, O_QUIET},
        {"window", required_argument, 0, O_WINDOW}, {"no-drift", no_argument, 0, O_NODRIFT},
        {"cycle-average", no_argument, 0, O_CYCLE}, {"bootstrap", required_argument, 0, O_BOOT},
        {"yardstick", no_argument, 0, O_YARD},   {"dark-target", no_argument, 0, O_DARK},
        {"mog2", no_argument, 0, O_MOG2},        {"threshold", required_argument, 0, O_THRESH},
        {"min-revolutions", required_argument, 0, O_MINREV},
        {0, 0, 0, 0},
    };
    tb_batch_opts o = tb_batch_opts_default();
    const char *outdir = NULL;
    bool list = false;
    int c;
    long l;
    optind = 1;
    while ((c = getopt_long(argc, argv, "o:j:h", lo, NULL)) != -1) {
        switch (c) {
        case 'h': case O_HELP: printf("%s", HELP); return 0;
        case 'o': outdir = optarg; break;
        case 'j': if (!tb_arg_int(cmd, "-j", optarg, 1, 256, &l)) return TB_EXIT_USAGE; o.jobs = (int)l; break;
        case O_ONLY: o.only = optarg; break;
        case O_LIST: list = true; break;
        case O_FORCE: o.force = true; break;
        case O_NOAGG: o.aggregate = false; break;
        case O_NOOVL: o.overlay = false; break;
        case O_QUIET: o.quiet = true; break;
        case O_NODRIFT: o.orbit.fit_drift = false; break;
        case O_CYCLE: o.orbit.cycle_average = true; break;
        case O_YARD: o.orbit.protocol = TB_ORBIT_YARDSTICK; break;
        case O_BOOT: if (!tb_arg_int(cmd, "--bootstrap", optarg, 0, 100000, &l)) return TB_EXIT_USAGE; o.orbit.bootstrap = (int)l; break;
        case O_DARK: o.track.dark_target = true; break;
        case O_MINREV:
            if (!tb_arg_double(cmd, "--min-revolutions", optarg, &o.min_revolutions)) return TB_EXIT_USAGE;
            if (o.min_revolutions < 0) return tb_usage_error(cmd, "--min-revolutions must be >= 0, got %g", o.min_revolutions);
            break;
        case O_MOG2: o.track.use_mog2 = true; break;
        case O_THRESH: if (!tb_arg_double(cmd, "--threshold", optarg, &o.track.threshold)) return TB_EXIT_USAGE; break;
        case O_WINDOW: {
            const char *comma = strchr(optarg, ',');
            char a[64];
            if (!comma || (size_t)(comma - optarg) >= sizeof a) return tb_usage_error(cmd, "--window needs T0,T1");
            memcpy(a, optarg, (size_t)(comma - optarg));
            a[comma - optarg] = '\0';
            if (!tb_arg_double(cmd, "--window", a, &o.orbit.t_from_s) || !tb_arg_double(cmd, "--window", comma + 1, &o.orbit.t_to_s))
                return TB_EXIT_USAGE;
            if (!(o.orbit.t_to_s > o.orbit.t_from_s)) return tb_usage_error(cmd, "--window: T1 must be after T0");
            break;
        }
        default: return tb_bad_option(cmd, c);
        }
    }
    if (optind + 1 != argc) return tb_usage_error(cmd, "expected one MANIFEST.csv");
    const char *manifest = argv[optind];
    if (list) {
        tb_manifest m;
        tb_status st = tb_manifest_read(manifest, &m);
        if (st) return tb_report_error(cmd, st);
        // Only what `--only ID` can run: a trial whose result file name
        // clashes with an earlier one's is skipped, as the batch skips it.
        int nclash = 0;
        for (size_t i = 0; i < m.n; i++) {
            char why[600];
            if (tb_batch_trial_clashes(&m, i, why, sizeof why)) {
                fprintf(stderr, "tailbeat batch: skipped: %s\n", why);
                nclash++;
            } else printf("%s\n", m.trials[i].id);
        }
        for (int i = 0; i < m.nerr; i++) fprintf(stderr, "tailbeat batch: skipped: %s\n", m.errors[i]);
        int rc = m.nerr || nclash ? TB_EXIT_INPUT : 0;
        tb_manifest_free(&m);
        return rc;
    }
    if (!outdir) return tb_usage_error(cmd, "-o OUTDIR is required");
    tb_batch_stats s;
    tb_status st = tb_batch_run(manifest, outdir, &o, &s);
    if (st) return tb_report_error(cmd, st);
    if (!o.quiet && !o.only) {
        fprintf(stderr, "batch: %d trial(s): %d run, %d up to date, %d failed; %d manifest row(s) skipped; %d group(s); %.2f s\n",
                s.trials, s.ran, s.skipped, s.failed, s.bad_rows, s.groups, s.seconds);
        // The last line names what the next commands take.
        if (o.aggregate)
            fprintf(stderr, "batch: wrote %s/summary.csv, %s/trials.csv and the trajectory manifest %s/" TB_BATCH_TRAJ_MANIFEST
                            " (tailbeat compare|report|discover %s)\n", outdir, outdir, outdir, outdir);
    }
    // With --only the status is that trial's alone (the other rows are another command's business).
    return s.failed || (s.bad_rows && !o.only) ? TB_EXIT_INPUT : 0;
}
