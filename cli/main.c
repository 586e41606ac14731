// tailbeat: git-style subcommands.
#include <stdio.h>
#include <string.h>

#include "cli.h"

typedef struct command {
    const char *name;
    int (*run)(int argc, char **argv);
    const char *summary;
} command;

static const command COMMANDS[] = {
    {"steady", tb_cmd_steady, "periodic steady state of a tail-beat pattern (radius, period, speed, thrust)"},
    {"sim", tb_cmd_sim, "simulate the model and write a trajectory CSV"},
    {"sweep", tb_cmd_sweep, "the paper's Figs 4-9 sweeps as CSV and SVG"},
    {"orbit", tb_cmd_orbit, "turning radius, period and drift of a trajectory, with standard errors"},
    {"batch", tb_cmd_batch, "track and analyse every trial of a manifest in parallel; summary CSV"},
    {"compare", tb_cmd_compare, "model variants against measured radius, period and forward swimming; best variant"},
    {"identify", tb_cmd_identify, "identify hydrodynamic coefficients (Secs 3.2, 4.1, 4.2) and fit any parameters"},
    {"report", tb_cmd_report, "self-contained HTML report of a batch output directory"},
    {"import", tb_cmd_import, "import real trajectories (tanlab) as trajectory CSVs and a manifest"},
    {"track", tb_cmd_track, "track the LED in an overhead video: trajectory CSV (t,x,y,px,py,ok)"},
    {"calib", tb_cmd_calib, "pixel -> pool calibration from the rim, surveyed points or a checkerboard"},
    {"render", tb_cmd_render, "render a synthetic pool video (and its truth) from a trajectory"},
    {"discover", tb_cmd_discover, "what the model gets wrong on a campaign, which effect explains it, the gain"},
    {"design", tb_cmd_design, "the trials to run next: what a campaign leaves open, and their predicted power"},
    {"synth", tb_cmd_synth, "synthetic campaign from the model with one hidden effect (truth beside it)"},
};

static void usage(FILE *f)
{
    fprintf(f, "usage: tailbeat COMMAND [options]   (tailbeat COMMAND --help for details)\n\ncommands:\n");
    for (size_t i = 0; i < sizeof COMMANDS / sizeof COMMANDS[0]; i++)
        fprintf(f, "  %-9s %s\n", COMMANDS[i].name, COMMANDS[i].summary);
}

int main(int argc, char **argv)
{
    if (argc < 2) {
        usage(stderr);
        return TB_EXIT_USAGE;
    }
    if (strcmp(argv[1], "--help") == 0 || strcmp(argv[1], "-h") == 0 || strcmp(argv[1], "help") == 0) {
        usage(stdout);
        return TB_EXIT_OK;
    }
    if (strcmp(argv[1], "--version") == 0) {
        printf("tailbeat 0.1.0\n");
        return TB_EXIT_OK;
    }
    for (size_t i = 0; i < sizeof COMMANDS / sizeof COMMANDS[0]; i++)
        if (strcmp(argv[1], COMMANDS[i].name) == 0) {
            // getopt names argv[0] in its own messages ("option '--dt' requires
            // an argument"): make it "tailbeat sim" like every other message.
            static char prog[64];
            snprintf(prog, sizeof prog, "tailbeat %s", COMMANDS[i].name);
            argv[1] = prog;
            return COMMANDS[i].run(argc - 1, argv + 1);
        }
    fprintf(stderr, "tailbeat: unknown command '%s'\n", argv[1]);
    usage(stderr);
    return TB_EXIT_USAGE;
}
