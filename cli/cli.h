// Command-line front end (private to the tailbeat binary).
#ifndef TB_CLI_H
#define TB_CLI_H

#include <stdbool.h>
#include <stdio.h>

#include "tailbeat/tailbeat.h"

// Exit statuses of every subcommand (docs/formats.md).
enum { TB_EXIT_OK = 0, TB_EXIT_INPUT = 1, TB_EXIT_USAGE = 2 };

// The last line of every --help (docs/formats.md, "Commands").
#define TB_CLI_EXIT_HELP "exit status: 0 ok, 1 bad input (a file or value that cannot be used), 2 bad usage\n"

// Subcommands: argv[0] is the subcommand name.
int tb_cmd_steady(int argc, char **argv);
int tb_cmd_sim(int argc, char **argv);
int tb_cmd_sweep(int argc, char **argv);
int tb_cmd_orbit(int argc, char **argv);
int tb_cmd_track(int argc, char **argv);
int tb_cmd_calib(int argc, char **argv);
int tb_cmd_render(int argc, char **argv);
int tb_cmd_batch(int argc, char **argv);
int tb_cmd_compare(int argc, char **argv);
int tb_cmd_identify(int argc, char **argv);
int tb_cmd_report(int argc, char **argv);
int tb_cmd_import(int argc, char **argv);
int tb_cmd_discover(int argc, char **argv);
int tb_cmd_synth(int argc, char **argv);
int tb_cmd_design(int argc, char **argv);

// Prints "tailbeat CMD: message" to stderr and returns TB_EXIT_USAGE.
int tb_usage_error(const char *cmd, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;
// For getopt_long's '?' (whose message getopt printed): points to --help and
// returns TB_EXIT_USAGE.
int tb_bad_option(const char *cmd, int c);
// `msg` without a "CMD: " that would repeat the command's name after the
// "tailbeat CMD: " prefix (at its start or after a "FILE: "); may return a
// static buffer.
const char *tb_cli_message(const char *cmd, const char *msg);
// Prints "tailbeat CMD: <last error>" and returns the exit status for `st`.
int tb_report_error(const char *cmd, tb_status st);
// The Trial manifest that operand `arg` names: arg itself, or for a batch
// output directory DIR/traj-manifest.csv, for a campaign directory
// DIR/manifest.csv (written into buf). NULL (with the error set) for a
// directory with neither.
const char *tb_cli_manifest_path(const char *arg, char *buf, size_t cap);
// Parses a finite number for option `opt`; false (with a message) when invalid.
bool tb_arg_double(const char *cmd, const char *opt, const char *s, double *out);
bool tb_arg_int(const char *cmd, const char *opt, const char *s, long lo, long hi, long *out);
// Comma-separated finite numbers, 1 to max of them, into v[0..*n); false with a
// message on stderr for an empty list or field, a bad number or too many.
bool tb_arg_list(const char *cmd, const char *opt, const char *s, double *v, int max, int *n);

// Parses "EQ:TERM=COEF" for option `opt` and adds the term to fx; false
// (with a message on stderr naming the bad factor) when invalid.
bool tb_arg_term(const char *cmd, const char *opt, const char *s, tb_effects *fx);
// A finite number > 0 for option `opt`; false (with a message) otherwise.
bool tb_arg_positive(const char *cmd, const char *opt, const char *s, double *out);
// One of two words for option `opt`: *which = 0 for `a`, 1 for `b`; false
// (with a message) for anything else.
bool tb_arg_choice(const char *cmd, const char *opt, const char *s, const char *a, const char *b, int *which);

// Model options shared by steady, sim, sweep: --robot, --drag, --lift,
// --no-body-motion and the effect switches. Returns 1 if `opt` was consumed
// (with *err set on bad values), 0 if it is not a model option.
typedef struct tb_cli_model {
    tb_robot robot;
    tb_model_opts opts;
    const char *robot_path;
    bool input_error;   // the robot file could not be used (exit 1, not 2)
} tb_cli_model;
// Exit status for an error reported by tb_cli_model_option().
int tb_cli_model_exit(const tb_cli_model *cm);
void tb_cli_model_init(tb_cli_model *cm);
// getopt_long option ids for model options start here.
enum { TB_OPT_MODEL_BASE = 1000 };
extern const char TB_CLI_MODEL_HELP[];
int tb_cli_model_option(tb_cli_model *cm, const char *cmd, int id, const char *arg, bool *err);
// Appends the model options to a getopt_long table; returns the new count.
struct option;
int tb_cli_model_longopts(struct option *opts, int n);

// Options shared by the analysis commands (compare, identify): -h/--help,
// -o FILE, --json, --rtol R and the model options.
enum { TB_OPT_JSON = 900, TB_OPT_HELP, TB_OPT_RTOL };
typedef struct tb_cli_shared {
    const char *help;   // printed by --help
    const char *out;    // -o FILE (NULL: stdout)
    bool json;          // --json
    double *rtol;       // where --rtol R goes (> 0)
    tb_cli_model *cm;   // where the model options go
} tb_cli_shared;
// getopt_long over argv: the command's own options go to own(ctx, cmd, c,
// arg), which returns TB_CLI_NEXT, an exit status, or TB_CLI_NOT_MINE for
// the shared ones. Returns TB_CLI_NEXT when every option was taken (optind
// is then the first operand), else the exit status: 0 after --help, 1 or 2
// for a bad value or an unknown option.
enum { TB_CLI_NEXT = -1, TB_CLI_NOT_MINE = -2 };
typedef int (*tb_cli_own_fn)(void *ctx, const char *cmd, int c, const char *arg);
int tb_cli_shared_parse(tb_cli_shared *sh, const char *cmd, int argc, char **argv, const struct option *own, int nown,
                        tb_cli_own_fn own_option, void *ctx);

#endif
