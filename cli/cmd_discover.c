// tailbeat discover and tailbeat synth.
#include <ctype.h>
#include <errno.h>
#include <getopt.h>
#include <limits.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "cli.h"
#include "outfile.h"
#include "tailbeat/discover.h"

enum { O_JSON = 1, O_HELP, O_PLOT, O_TABLE, O_HOLDOUT, O_ROBOT, O_NOBASE, O_ALPHA, O_GAIN, O_THREADS, O_EFFECTS,
       O_MAXDUR, O_VERBOSE, O_EFFECT, O_SEED, O_DESIGN, O_REPS, O_DURATION, O_PATTERNS, O_NOISE, O_MISSING, O_FPS,
       O_PARAMS, O_JITTER, O_FITTAIL, O_WINDOW, O_NOPHASE, O_COLUMNS, O_GLITCHES,
       O_MAXSTEPS, O_NOSTAB, O_QUIET, O_SUBSET, O_CHECKSUB, O_UNKNOWN, O_JACOBIAN, O_STEP, O_REVERSE };

enum { O_SYNTH_TERM = 200, O_DISCOVER_TERMS, O_PROBE, O_DRAG_LAW, O_LIFT_LAW, O_NO_BODY, O_MODEL_IN, O_MODEL_OUT, O_FORECAST_FROM, O_DECIDE, O_PLAN, O_SYNTH_LAW, O_NO_PER_PATTERN, O_NO_LAWS }; // synth --term, discover --terms: ids above the shared enum

static const char DISCOVER_HELP[] =
    "usage: tailbeat discover MANIFEST|BATCH_OUTDIR [--json] [-o FILE] [--plot DIR] [--table FILE] [--holdout MODE]\n"
    "MANIFEST is a Trial manifest CSV of trajectory sources; BATCH_OUTDIR the output directory\n"
    "of tailbeat batch, whose traj-manifest.csv lists the trajectories it tracked (a directory\n"
    "with a manifest.csv, as tailbeat synth writes, is read as that manifest).\n"
    "Finds what the paper's model gets wrong on a campaign of trajectory trials, which\n"
    "candidate effect explains it (current, servo_lag, bias_offset, aoa_drag,\n"
    "linear_drag, tail_flex, timebase) and the gain on held-out trials.\n"
    "Every trial is simulated from its t_start (from rest, or for a track that begins\n"
    "there from its measured or estimated body velocities, fitted per trial; a phase\n"
    "the manifest does not give is fitted per trial too) and aligned to the measured\n"
    "track by a rigid motion; C_D, K_D, C_Lbeta and each effect are fitted by GSL\n"
    "nonlinear least squares; candidates are scored by AICc, BIC, an F test with the\n"
    "effective (autocorrelation-corrected) sample size, and held-out RMS error.\n"
    "  --json              the Discovery result JSON (docs/formats.md)\n"
    "  -o FILE             write the result to FILE (default stdout)\n"
    "  --plot DIR          SVG plots of the residual analysis\n"
    "  --table FILE        per-trial residual table (CSV)\n"
    "  --holdout rep       hold out the last repetition of each pattern (default)\n"
    "  --holdout pattern   leave one pattern out (one refit per pattern; slower)\n"
    "  --holdout split=A,B hold out the listed trial ids or groups\n"
    "  --robot FILE        robot INI (masses, geometry, starting coefficients)\n"
    "  --model FILE        a model file (--model-out): its robot and coefficients are the\n"
    "                      starting base model and its variant the model's; its effects and\n"
    "                      terms are not kept, the extension is discovered anew\n"
    "  --model-out FILE    write the extended model as a model file (docs/formats.md): the\n"
    "                      robot with the fitted coefficients, the variant and the extension,\n"
    "                      which sim, steady, sweep, compare and discover read with --model\n"
    "  --drag fixed|adapted  the model's drag: constant (default) or bias-adapted (29)-(30),\n"
    "                      whose C'_D0, K'_D0 are then fitted as C_D, K_D (slopes the robot's)\n"
    "  --lift beta|bias    lift from the angle of attack (20, default) or from the bias (31)\n"
    "  --no-body-motion    tail force without the body motion (27) instead of (13)\n"
    "  --no-fit-base       keep C_D, K_D, C_Lbeta at the robot's values\n"
    "  --fit-tail-depth    also fit the tail depth (the tail's virtual mass, hence the\n"
    "                      thrust per unit body mass) for a robot whose masses are unknown\n"
    "  --unknown-robot     a robot of unknown mass: also fit the tail length, sway/surge mass\n"
    "                      ratio and yaw inertia per mass, analyse which parameters the data\n"
    "                      determine and hold the others at the full fit's values (the default\n"
    "                      for a manifest marked '# robot: unknown', as tailbeat import writes)\n"
    "  --effects LIST      candidates to try (comma-separated; default all)\n"
    "  --terms LIST        open-library terms to screen: EQ:TERM,... exactly those, or\n"
    "                      +EQ:TERM,... the 72-term library and those (default the library)\n"
    "  --alpha A           family-wise significance level (default 0.01)\n"
    "  --min-gain PCT      held-out reduction needed to name an effect (default 1)\n"
    "  --forecast-from S   the forecast score's first part: nuisances and pose fitted on each\n"
    "                      held-out trial's first S seconds, the rest predicted (default two\n"
    "                      tail beats and at least 2 s, at most half the median trial)\n"
    "  --decide refit|forecast  the held-out test of trials that start in motion: each\n"
    "                      held-out trial refitted whole (refit, the default) or its forecast\n"
    "                      (forecast); trials from rest always take the refit; both are reported\n"
    "  --max-duration S    use at most S seconds of each trial (default 60)\n"
    "  --design N          also plan N trials to run next (tailbeat design): the JSON's\n"
    "                      `design` section, a block of text; off by default, as it adds\n"
    "                      about 1000 simulations (seconds to a minute)\n"
    "  --threads N         worker threads (default 2)\n"
    "  --max-steps N       extend the model by at most N steps (default 4, at most 6; 1: the\n"
    "                      leading effect only). Each further step is fitted together with the\n"
    "                      earlier ones and must pass the same tests; a backward check then\n"
    "                      drops steps the later ones made redundant\n"
    "  --no-stability      skip the resampled selection (each step's stability)\n"
    "  --no-per-pattern    skip the base coefficients fitted pattern by pattern (per_pattern)\n"
    "  --no-laws           offer no coefficient laws (a base coefficient c0 + c1 g) as steps\n"
    "  --jacobian fd|sens  the Jacobians of the fits: CVODES forward sensitivities, one solve\n"
    "                      per trial (sens, the default), or forward differences of whole\n"
    "                      simulations (fd; a known robot's base fit, which starts far from\n"
    "                      its optimum, always takes these at adaptive steps)\n"
    "  --step S            every simulation in fixed steps of at most S seconds (e.g. 0.035:\n"
    "                      a smooth objective, about 2.7x the CPU); 0, the default: CVODE's\n"
    "                      adaptive steps at rtol 1e-6\n"
    "  --reverse-order     try the listed effects, the library's terms and the laws in\n"
    "                      reverse order (a check: the answer must not change)\n"
    "  --subset KEY=V,...  only the trials with KEY (amp_deg, bias_deg, freq_hz, group,\n"
    "                      trial) among the values\n"
    "  --check-subset KEY=V,...  also name the leading cause on this subset (repeatable,\n"
    "                      e.g. the two halves amp_deg=15,25 and amp_deg=20,30), from the\n"
    "                      whole set's base model (an unknown robot's identified body kept):\n"
    "                      leading_stable says whether every subset agrees; a subset that\n"
    "                      names another cause also fits the whole set's (whole_leader)\n"
    "  --probe STEP        also fit STEP (a listed effect or EQ:TERM) alone on the base model,\n"
    "                      on the side: its p value and held-out gain, competing with nothing\n"
    "  --quiet             no progress line (it is shown only when stderr is a terminal)\n"
    "  --verbose           a line per fit on stderr\n"
    "examples (from the repository root; a trailing note says what an example needs):\n"
    "  tailbeat synth --effect current --seed 1 --patterns 3 --duration 8 -o /tmp/synth3\n"
    "  tailbeat discover /tmp/synth3 --max-steps 1 --no-stability --json   (after the synth line; about 10 s)\n"
    "  tailbeat discover /tmp/synth3 --max-steps 1 --no-stability --model-out /tmp/synth3.model   (after the synth line; about 10 s)\n"
    "  tailbeat discover /tmp/batch --json -o /tmp/discover.json   (after the batch example; several minutes)\n"
    TB_CLI_EXIT_HELP;


static bool parse_effects(const char *cmd, const char *arg, unsigned *mask)
{
    char buf[512];
    snprintf(buf, sizeof buf, "%s", arg);
    *mask = 0;
    char *save = NULL;
    for (char *tok = strtok_r(buf, ",", &save); tok; tok = strtok_r(NULL, ",", &save)) {
        tb_effect_id e;
        if (tb_effect_parse(tok, &e)) {
            fprintf(stderr, "tailbeat %s: --effects: %s\n", cmd, tb_last_error());
            return false;
        }
        *mask |= 1u << e;
    }
    // No candidate would make "none" the answer without testing anything.
    if ((*mask & ~1u) == 0) {
        fprintf(stderr, "tailbeat %s: --effects: no candidate effect in '%s' (names: see --help)\n", cmd, arg);
        return false;
    }
    return true;
}

// k v as fmt ("%.Nf" or "%.Ng", N one digit) says, or "-" when it is not a
// number: the text never prints "nan".
static const char *num(char *buf, size_t cap, const char *fmt, double v, double k)
{
    int prec = fmt[2] - '0';
    if (!isfinite(v)) snprintf(buf, cap, "-");
    else if (fmt[3] == 'g') snprintf(buf, cap, "%.*g", prec, k * v);
    else snprintf(buf, cap, "%.*f", prec, k * v);
    return buf;
}

// A step fitted on the side: whether it passes, its p value and held-out gain.
static void print_probe(FILE *f, const tb_probe *pr)
{
    if (!pr->fitted) {
        fprintf(f, "could not be fitted (%s)", pr->reason);
        return;
    }
    char p[96];
    fprintf(f, "%s (p %s", pr->passes ? "passes" : "does not pass", num(p, sizeof p, "%.2g", pr->p_value, 1));
    if (isfinite(pr->reduction_pct)) fprintf(f, ", %.1f %%", pr->reduction_pct);
    fprintf(f, ")");
}

// Parameter i of a step for a reader: an effect's in its unit, a term's
// coefficient in SI (its unit from the term).
static const char *step_param(const tb_ext_step *s, int i, char *buf, size_t cap)
{
    if (s->kind == TB_STEP_LAW) return tb_fmt_value_se(buf, cap, s->params[i], s->params_se[i], NULL);
    if (s->kind != TB_STEP_TERM) return tb_effect_param_text(s->effect, i, s->params[i], s->params_se[i], buf, cap);
    tb_equation eq;
    tb_term t;
    char unit[64] = "";
    if (tb_equation_parse(s->equation, &eq) == TB_OK && tb_term_parse_expr(eq, s->term, &t) == TB_OK)
        tb_term_coef_unit(&t, unit, sizeof unit);
    return tb_fmt_value_se(buf, cap, s->params[i], s->params_se[i], unit);
}

// The extended model: the body equations (5)-(7) with the fitted terms, and
// the listed effects in words.
static void print_equations(FILE *f, const tb_discovery *d)
{
    tb_term terms[TB_MAX_STEPS];
    double se[TB_MAX_STEPS];
    int n = 0;
    bool eqs[3] = {false, false, false};
    for (int k = 0; k < d->n_steps; k++) {
        const tb_ext_step *s = &d->steps[k];
        tb_equation eq;
        if (s->kind != TB_STEP_TERM || tb_equation_parse(s->equation, &eq) || tb_term_parse_expr(eq, s->term, &terms[n]))
            continue;
        terms[n].coef = s->params[0];
        se[n++] = s->params_se[0];
        eqs[eq] = true;
    }
    if (d->n_steps == 0) return;
    fprintf(f, "extended model:\n");
    for (int q = 0; q < 3; q++) {
        if (!eqs[q]) continue;
        char line[1024];
        fprintf(f, "  %s\n", tb_term_equation((tb_equation)q, terms, se, n, line, sizeof line));
    }
    for (int k = 0; k < d->n_steps; k++) {
        const tb_ext_step *s = &d->steps[k];
        if (s->kind == TB_STEP_TERM) continue;
        if (s->kind == TB_STEP_LAW) {
            fprintf(f, "  with %s = c0 + c1 %s: %s\n", s->coefficient, s->factor, s->meaning);
            continue;
        }
        char words[512];
        fprintf(f, "  with %s\n", tb_effect_words(s->effect, s->params, s->params_se, words, sizeof words));
    }
}

static void print_extension(FILE *f, const tb_discovery *d)
{
    fprintf(f, "extension: %s\n", d->n_steps ? "" : "none");
    for (int k = 0; k < d->n_steps; k++) {
        const tb_ext_step *s = &d->steps[k];
        bool term = s->kind == TB_STEP_TERM, law = s->kind == TB_STEP_LAW;
        if (law) fprintf(f, "  %d. law %s~%s:", k + 1, s->coefficient, s->factor);
        else fprintf(f, "  %d. %s%s%s:", k + 1, term ? s->equation : tb_effect_name(s->effect), term ? ": " : "", term ? s->term : "");
        for (int i = 0; i < s->np; i++) {
            char v[128];
            fprintf(f, "%s %s = %s", i ? "," : "", law ? "c1" : term ? "coef" : tb_effect_param_name(s->effect, i), step_param(s, i, v, sizeof v));
        }
        char h[96], g[96];
        fprintf(f, "; held-out %s mm (%s %%), stability ", num(h, sizeof h, "%.2f", s->heldout_rms_m, 1e3),
                num(g, sizeof g, "%.1f", s->reduction_pct, 1));
        if (isfinite(s->stability)) fprintf(f, "%.2f\n", s->stability);
        else fprintf(f, "not computed\n");
        if ((term || law) && s->meaning[0]) fprintf(f, "     %s\n", s->meaning);
        if (!s->converged && s->iterations > 0)
            fprintf(f, "     its fit stopped unconverged after %d iterations (Gauss-Newton decrement %.3g; converged: <= 0.01)\n",
                    s->iterations, s->decrement);
        if (s->n_conf > 1) { // the data cannot rank the step's set: the step is the set
            fprintf(f, "     one of a set the data cannot rank (AICc within the margin):");
            for (int q = 0; q < s->n_conf; q++) {
                const tb_conf_member *c = &s->conf[q];
                fprintf(f, "%s %s (dAICc %.1f, weight %.2f)%s", q ? "," : "", c->name, c->daicc, c->weight, c->taken ? " taken" : "");
            }
            fprintf(f, "\n");
        }
    }
    if (d->n_steps > 0 && d->steps[0].se_with_body)
        fprintf(f, "  (+- SEs with the identified body uncertain; with it taken as exact, as the fits hold it, they are "
                   "params_se_given_body in the JSON)\n");
    if (d->extension_note[0]) fprintf(f, "  %s\n", d->extension_note);
    print_equations(f, d);
    fprintf(f, "leading cause %s:", d->leading_stable ? "stable" : "UNSTABLE");
    for (int k = 0; k < d->n_subsets; k++) {
        const tb_subset_answer *a = &d->leading_by_subset[k];
        fprintf(f, "%s %s -> %s", k ? ";" : "", a->subset, a->skipped[0] ? "skipped" : a->effect);
        if (isfinite(a->reduction_pct)) fprintf(f, " (%.1f %%)", a->reduction_pct);
        if (a->whole.name[0]) {
            fprintf(f, ", where %s ", a->whole.name);
            print_probe(f, &a->whole);
        }
    }
    fprintf(f, "\n");
    if (d->probe.name[0]) {
        fprintf(f, "probe %s: ", d->probe.name);
        print_probe(f, &d->probe);
        fprintf(f, "\n");
    }
}

// The per-trial nuisances and, for a measured start, the priors' sigmas.
static void print_nuisances(FILE *f, const tb_discovery *d)
{
    if (d->n_nuisances == 0) return;
    fprintf(f, "nuisances: phase %s, initial state %s", d->nu_phase,
            d->n_start_priors ? "measured (prior)" : d->nu_start);
    if (d->n_start_priors)
        fprintf(f, " on %d trials: sigma u0 %.2g m/s, v0 %.2g m/s, r0 %.2g rad/s (median; column scatter %.2g m/s, "
                   "%.2g m/s, %.2g rad/s)", d->n_start_priors, d->prior_sigma_uvr[0], d->prior_sigma_uvr[1],
                d->prior_sigma_uvr[2], d->meas_sd_uvr[0], d->meas_sd_uvr[1], d->meas_sd_uvr[2]);
    if (d->n_start_priors && d->prior_widening > 1)
        fprintf(f, ", widened %.3g times: the model misses the measured starts by more than 6 SEs", d->prior_widening);
    fprintf(f, "; %d fitted on the training trials\n", d->n_nuisances);
}

// The forecast score beside the held-out one (docs/formats.md "Forecast score").
static void print_forecast(FILE *f, const tb_discovery *d)
{
    const tb_forecast *fc = &d->forecast;
    if (!(fc->from_s > 0)) return;
    fprintf(f, "forecast after the first %.3g s (%d trials; the held-out test uses the %s score): base %.2f mm -> %.2f mm; "
               "edmd %.2f mm, kinematic %.2f mm\n",
            fc->from_s, fc->trials, strcmp(fc->decides, "heldout") == 0 ? "whole-trial" : fc->decides, 1e3 * fc->rms_before,
            1e3 * fc->rms_after, 1e3 * fc->edmd, 1e3 * fc->kinematic);
}

static void print_text(FILE *f, const tb_discovery *d)
{
    const tb_candidate *b = &d->cand[0], *n = &d->cand[d->effect];
    if (d->failed_stage[0]) fprintf(f, "INCOMPLETE: %s failed: %s\n", d->failed_stage, d->failed_error);
    fprintf(f, "split: %d trials, %s\n", d->n_trials, d->holdout_desc);
    fprintf(f, "effect: %s\n", tb_effect_name(d->effect));
    for (int i = 0; i < n->np; i++) {
        char v[128];
        fprintf(f, "  %s = %s\n", tb_effect_param_name(d->effect, i),
                tb_effect_param_text(d->effect, i, n->params[i], n->params_se[i], v, sizeof v));
    }
    char x[5][96];
    fprintf(f, "held-out RMS: %s mm -> %s mm (%s %%)\n", num(x[0], sizeof x[0], "%.2f", b->heldout_rms_m, 1e3),
            num(x[1], sizeof x[1], "%.2f", n->heldout_rms_m, 1e3), num(x[2], sizeof x[2], "%.1f", d->effect ? n->reduction_pct : 0.0, 1));
    fprintf(f, "%-12s %10s %10s %10s %10s %9s %s\n", "candidate", "rms_mm", "dAICc", "heldout_mm", "p_value", "gain_%", "");
    for (int e = 0; e < TB_EFFECT_COUNT; e++) {
        const tb_candidate *c = &d->cand[e];
        if (!c->fitted) {
            fprintf(f, "%-12s %s\n", tb_effect_name((tb_effect_id)e), c->reason);
            continue;
        }
        fprintf(f, "%-12s %10s %10s %10s %10s %9s %s%s%s\n", e ? tb_effect_name((tb_effect_id)e) : "base",
                num(x[0], sizeof x[0], "%.3f", c->rms_m, 1e3), num(x[1], sizeof x[1], "%.1f", c->aicc - b->aicc, 1),
                num(x[2], sizeof x[2], "%.3f", c->heldout_rms_m, 1e3), num(x[3], sizeof x[3], "%.2g", c->p_value, 1),
                num(x[4], sizeof x[4], "%.1f", c->reduction_pct, 1),
                !c->identifiable ? "not identifiable " : !c->physical ? "not physical " : "", d->indist[e] ? "indistinguishable " : "",
                e && e == (int)d->effect ? "<- named" : "");
    }
    if (d->yardstick.fitted)
        fprintf(f, "%-12s %10s %10s %10s   (EDMD yardstick, %d lifted states, open-loop from the first sample)\n",
                "edmd", num(x[0], sizeof x[0], "%.3f", d->yardstick.train_rms_m, 1e3), "",
                num(x[1], sizeof x[1], "%.3f", d->yardstick.heldout_rms_m, 1e3), d->yardstick.lifted_states);
    else
        fprintf(f, "edmd         %s\n", d->yardstick.description);
    print_forecast(f, d);
    print_extension(f, d);
    print_nuisances(f, d);
    if (d->ident.done) fprintf(f, "\nunknown robot: %s\n", d->ident.summary);
    const tb_candidate *b0 = &d->cand[0];
    if (!b0->converged && b0->iterations > 0)
        fprintf(f, "the base model's fit%s stopped unconverged after %d iterations (Gauss-Newton decrement %.3g; "
                   "converged: <= 0.01): every candidate and step starts from it\n",
                d->ident.done ? " (the identification's last)" : "", b0->iterations, b0->decrement);
    fprintf(f, "fits: %d of %d converged", d->fits_converged, d->fits);
    if (d->fits_on_bound) fprintf(f, " (%d with a parameter on its bound)", d->fits_on_bound);
    if (d->fits_at_cap) fprintf(f, "; %d stopped at their iteration caps, not by their convergence tests", d->fits_at_cap);
    fprintf(f, "\n");
    fprintf(f, "\n%s\n", d->signature);
}

// The model variant options of discover and synth (--drag, --lift,
// --no-body-motion) into mo; false after a usage message.
static bool parse_variant(const char *cmd, int id, const char *arg, tb_model_opts *mo)
{
    if (id == O_NO_BODY) mo->body_motion = false;
    else if (id == O_DRAG_LAW && strcmp(arg, "fixed") == 0) mo->drag = TB_DRAG_FIXED;
    else if (id == O_DRAG_LAW && strcmp(arg, "adapted") == 0) mo->drag = TB_DRAG_ADAPTED;
    else if (id == O_LIFT_LAW && strcmp(arg, "beta") == 0) mo->lift = TB_LIFT_BETA;
    else if (id == O_LIFT_LAW && strcmp(arg, "bias") == 0) mo->lift = TB_LIFT_BIAS;
    else {
        tb_usage_error(cmd, "%s must be %s, got '%s'", id == O_DRAG_LAW ? "--drag" : "--lift",
                       id == O_DRAG_LAW ? "'fixed' or 'adapted'" : "'beta' or 'bias'", arg);
        return false;
    }
    return true;
}

#define VARIANT_LONGOPTS                                                                                            \
    {"drag", required_argument, 0, O_DRAG_LAW}, {"lift", required_argument, 0, O_LIFT_LAW},                         \
        {"no-body-motion", no_argument, 0, O_NO_BODY}

int tb_cmd_discover(int argc, char **argv)
{
    const char *cmd = "discover";
    static const struct option lo[] = {
        {"json", no_argument, 0, O_JSON},          {"help", no_argument, 0, O_HELP},
        {"plot", required_argument, 0, O_PLOT},    {"table", required_argument, 0, O_TABLE},
        {"holdout", required_argument, 0, O_HOLDOUT}, {"robot", required_argument, 0, O_ROBOT},
        {"no-fit-base", no_argument, 0, O_NOBASE}, {"alpha", required_argument, 0, O_ALPHA},
        {"min-gain", required_argument, 0, O_GAIN}, {"threads", required_argument, 0, O_THREADS},
        {"forecast-from", required_argument, 0, O_FORECAST_FROM},
        {"decide", required_argument, 0, O_DECIDE},
        {"design", required_argument, 0, O_PLAN},
        {"effects", required_argument, 0, O_EFFECTS}, {"max-duration", required_argument, 0, O_MAXDUR},
        {"verbose", no_argument, 0, O_VERBOSE},    {"fit-tail-depth", no_argument, 0, O_FITTAIL},
        {"max-steps", required_argument, 0, O_MAXSTEPS}, {"no-stability", no_argument, 0, O_NOSTAB},
        {"no-per-pattern", no_argument, 0, O_NO_PER_PATTERN}, {"no-laws", no_argument, 0, O_NO_LAWS},
        {"jacobian", required_argument, 0, O_JACOBIAN}, {"step", required_argument, 0, O_STEP},
        {"reverse-order", no_argument, 0, O_REVERSE},
        {"quiet", no_argument, 0, O_QUIET},        {"subset", required_argument, 0, O_SUBSET},
        {"probe", required_argument, 0, O_PROBE},
        {"check-subset", required_argument, 0, O_CHECKSUB},
        {"terms", required_argument, 0, O_DISCOVER_TERMS}, {"unknown-robot", no_argument, 0, O_UNKNOWN},
        {"model", required_argument, 0, O_MODEL_IN}, {"model-out", required_argument, 0, O_MODEL_OUT},
        VARIANT_LONGOPTS,                          {0, 0, 0, 0},
    };
    tb_discover_opts o = tb_discover_opts_default();
    bool json = false, quiet = false;
    bool base_flag = false; // the user said how to treat the robot's coefficients
    const char *outpath = NULL, *table = NULL, *model_out = NULL;
    int plan_n = 0;
    long lv;
    int c;
    optind = 1;
    while ((c = getopt_long(argc, argv, "o:h", lo, NULL)) != -1) {
        switch (c) {
        case 'h':
        case O_HELP: printf("%s", DISCOVER_HELP); return TB_EXIT_OK;
        case 'o': outpath = optarg; break;
        case O_JSON: json = true; break;
        case O_PLOT: snprintf(o.plot_dir, sizeof o.plot_dir, "%s", optarg); break;
        case O_TABLE: table = optarg; break;
        case O_HOLDOUT:
            if (strcmp(optarg, "rep") == 0) o.holdout = TB_HOLDOUT_REP;
            else if (strcmp(optarg, "pattern") == 0) o.holdout = TB_HOLDOUT_PATTERN;
            else if (strncmp(optarg, "split=", 6) == 0 && optarg[6]) {
                o.holdout = TB_HOLDOUT_SPLIT;
                snprintf(o.split, sizeof o.split, "%s", optarg + 6);
            } else return tb_usage_error(cmd, "--holdout must be rep, pattern or split=ID,..., got '%s'", optarg);
            break;
        case O_ROBOT: {
            tb_status st = tb_robot_load(optarg, &o.robot);
            if (st) return tb_report_error(cmd, st);
            base_flag = true;
            break;
        }
        case O_MODEL_IN: {
            tb_model_opts mo;
            tb_status st = tb_model_file_load(optarg, &o.robot, &mo);
            if (st) return tb_report_error(cmd, st);
            o.model.drag = mo.drag;
            o.model.lift = mo.lift;
            o.model.body_motion = mo.body_motion;
            base_flag = true;
            break;
        }
        case O_MODEL_OUT: model_out = optarg; break;
        case O_NOBASE: o.fit_base = false; base_flag = true; break;
        case O_FITTAIL: o.fit_tail_depth = true; base_flag = true; break;
        case O_UNKNOWN: o.unknown_robot = true; break;
        case O_DRAG_LAW:
        case O_LIFT_LAW:
        case O_NO_BODY: if (!parse_variant(cmd, c, optarg, &o.model)) return TB_EXIT_USAGE; break;
        case O_ALPHA:
            if (!tb_arg_double(cmd, "--alpha", optarg, &o.alpha)) return TB_EXIT_USAGE;
            if (!(o.alpha > 0 && o.alpha < 1)) return tb_usage_error(cmd, "--alpha must be in (0, 1), got %g", o.alpha);
            break;
        case O_GAIN: if (!tb_arg_double(cmd, "--min-gain", optarg, &o.min_gain_pct)) return TB_EXIT_USAGE; break;
        case O_DECIDE:
            if (strcmp(optarg, "refit") == 0) o.forecast_decides = false;
            else if (strcmp(optarg, "forecast") == 0) o.forecast_decides = true;
            else return tb_usage_error(cmd, "--decide must be 'refit' or 'forecast', got '%s'", optarg);
            break;
        case O_FORECAST_FROM:
            if (!tb_arg_double(cmd, "--forecast-from", optarg, &o.forecast_from_s)) return TB_EXIT_USAGE;
            if (!(o.forecast_from_s > 0)) return tb_usage_error(cmd, "--forecast-from must be > 0 s, got %g", o.forecast_from_s);
            break;
        case O_THREADS: if (!tb_arg_int(cmd, "--threads", optarg, 1, 16, &lv)) return TB_EXIT_USAGE; o.threads = (int)lv; break;
        case O_PLAN: if (!tb_arg_int(cmd, "--design", optarg, 1, TB_DESIGN_MAXN, &lv)) return TB_EXIT_USAGE; plan_n = (int)lv; break;
        case O_EFFECTS: if (!parse_effects(cmd, optarg, &o.effects_mask)) return TB_EXIT_USAGE; break;
        case O_MAXDUR:
            if (!tb_arg_double(cmd, "--max-duration", optarg, &o.max_duration_s)) return TB_EXIT_USAGE;
            if (!(o.max_duration_s > 0)) return tb_usage_error(cmd, "--max-duration must be > 0, got %g", o.max_duration_s);
            break;
        case O_VERBOSE: o.verbose = true; break;
        case O_MAXSTEPS:
            if (!tb_arg_int(cmd, "--max-steps", optarg, 1, TB_MAX_STEPS, &lv)) return TB_EXIT_USAGE;
            o.max_steps = (int)lv;
            break;
        case O_NOSTAB: o.stability = false; break;
        case O_NO_PER_PATTERN: o.per_pattern = false; break;
        case O_NO_LAWS: o.laws = false; break;
        case O_JACOBIAN:
            if (strcmp(optarg, "fd") && strcmp(optarg, "sens")) {
                fprintf(stderr, "%s: --jacobian: '%s' is neither fd nor sens\n", cmd, optarg);
                return TB_EXIT_USAGE;
            }
            o.jacobian_fd = strcmp(optarg, "fd") == 0;
            break;
        case O_STEP:
            if (!tb_arg_double(cmd, "--step", optarg, &o.fixed_step_s)) return TB_EXIT_USAGE;
            if (!(o.fixed_step_s >= 0 && o.fixed_step_s <= 1))
                return tb_usage_error(cmd, "--step must be between 0 and 1 s, got %g", o.fixed_step_s);
            break;
        case O_REVERSE: o.reverse_order = true; break;
        case O_QUIET: quiet = true; break;
        case O_SUBSET:
            if (tb_subset_parse(optarg)) return tb_usage_error(cmd, "--subset: %s", tb_last_error());
            snprintf(o.subset, sizeof o.subset, "%s", optarg);
            break;
        case O_CHECKSUB:
            if (tb_subset_parse(optarg)) return tb_usage_error(cmd, "--check-subset: %s", tb_last_error());
            if (o.n_check_subsets >= TB_MAX_SUBSETS) return tb_usage_error(cmd, "--check-subset: at most %d", TB_MAX_SUBSETS);
            snprintf(o.check_subset[o.n_check_subsets++], sizeof o.check_subset[0], "%s", optarg);
            break;
        case O_DISCOVER_TERMS:
            if (tb_term_library_spec(optarg, o.terms, TB_DISCOVER_MAX_TERMS, &o.nterms))
                return tb_usage_error(cmd, "--terms: %s", tb_last_error());
            break;
        case O_PROBE:
            if (tb_step_parse(optarg)) return tb_usage_error(cmd, "--probe: %s", tb_last_error());
            if (strlen(optarg) >= sizeof o.probe) return tb_usage_error(cmd, "--probe: '%s' is too long", optarg);
            snprintf(o.probe, sizeof o.probe, "%s", optarg);
            break;
        default: return tb_bad_option(cmd, c);
        }
    }
    if (optind + 1 != argc) return tb_usage_error(cmd, "expected one MANIFEST or BATCH_OUTDIR argument");
    // The progress line is for a person watching a terminal, never for a log.
    o.progress = !quiet && !o.verbose && isatty(STDERR_FILENO);
    tb_manifest man;
    char mpath[4200];
    const char *manifest = tb_cli_manifest_path(argv[optind], mpath, sizeof mpath);
    if (!manifest) return tb_report_error(cmd, TB_ERR_INPUT);
    tb_status st = tb_manifest_read(manifest, &man);
    if (st) return tb_report_error(cmd, st);
    for (int i = 0; i < man.nerr; i++) fprintf(stderr, "tailbeat %s: %s\n", cmd, man.errors[i]);
    // A manifest marked `# robot: unknown` switches the unknown-robot fit on,
    // unless the user said how to treat the robot (--robot, --no-fit-base, --fit-tail-depth).
    if (man.robot_unknown && !base_flag) o.unknown_robot = true;
    tb_discovery d;
    st = tb_discover(&man, &o, &d);
    if (st) {
        tb_manifest_free(&man);
        return tb_report_error(cmd, st);
    }
    // A step's stability needs resamples with training trials left.
    if (o.stability && d.n_steps > 0 && d.n_resamples == 0)
        fprintf(stderr, "tailbeat %s: warning: stability not computed: no resample could be made%s%s%s; it needs 2 or "
                "more patterns\n", cmd, d.resamples_skipped[0] ? " (" : "", d.resamples_skipped,
                d.resamples_skipped[0] ? ")" : "");
    if (plan_n > 0) { // the trials to run next (design.h), as tailbeat design plans them
        tb_design_opts dopt = tb_design_opts_default();
        dopt.n = plan_n;
        dopt.alpha = o.alpha;
        dopt.daicc_indist = o.daicc_indist;
        dopt.min_gain_pct = o.min_gain_pct;
        dopt.threads = o.threads;
        if (!(d.design = malloc(sizeof *d.design))) st = tb_fail(TB_ERR_NOMEM, "discover: out of memory");
        if (st == TB_OK) st = tb_design_plan(&man, &d, &dopt, d.design);
        if (st) { // the discovery is still written, without its design, and the command fails
            free(d.design);
            d.design = NULL;
            tb_discovery_stage_failed(&d, "design", st);
            st = TB_OK;
        }
    }
    tb_outfile of;
    if ((st = tb_out_open(&of, outpath)) == TB_OK) {
        if (json) tb_discovery_write_json(of.f, &man, &d);
        else print_text(of.f, &d);
        if (!json && d.design) tb_plan_write_text(of.f, d.design);
        st = tb_out_commit(&of);
    }
    if (st == TB_OK && table) st = tb_discovery_write_table(table, &man, &d);
    if (st == TB_OK && model_out) st = tb_discovery_write_model(model_out, &d);
    int nerr = man.nerr;
    if (st == TB_OK && d.failed_stage[0]) { // written without it; the command still fails
        st = tb_fail(d.failed_status ? d.failed_status : TB_ERR_SOLVER, "%s failed: %s (the answer and the other stages "
                     "are written%s%s)", d.failed_stage, d.failed_error, outpath ? " to " : "", outpath ? outpath : "");
    }
    tb_discovery_free(&d);
    tb_manifest_free(&man);
    if (st) return tb_report_error(cmd, st);
    return nerr ? TB_EXIT_INPUT : TB_EXIT_OK;
}

static const char SYNTH_HELP[] =
    "usage: tailbeat synth --effect NAME[,NAME...]|none --seed N -o DIR [options]\n"
    "Writes a synthetic campaign made by the model with one hidden effect: DIR/manifest.csv,\n"
    "DIR/trials/*.csv (t,x,y,ok at ~30 Hz, labelled '# synthetic: true') and the truth in\n"
    "DIR/truth.json. The robot starts at rest in the water at a random pose and phase; the\n"
    "effect's parameters and the base coefficients (+-10 %) are drawn from the seed.\n"
    "  --design full|positive|single-freq  patterns (default full: both turn directions,\n"
    "                      forward swimming, 0.7-1.4 Hz, 15-25 deg)\n"
    "  --design FILE       exactly the trials of a Planned trials CSV (tailbeat design), with\n"
    "                      the truth of the same --seed and --effect (--params and --base-jitter\n"
    "                      as for that campaign); from rest when record_from_s is 0, else\n"
    "                      recorded from then on after a run-up from rest; the manifest says\n"
    "                      which (start) and gives a trial from rest its command's phase\n"
    "                      (--no-phase applies to trials recorded in motion); --patterns,\n"
    "                      --reps, --duration, --window do not apply\n"
    "  --patterns N        first N patterns of the design (default 6)\n"
    "  --reps N            repetitions of each pattern (default 2: one of them is held out)\n"
    "  --duration S        seconds after t_start (default 15)\n"
    "  --noise-mm X        tracking noise SD per coordinate (default 2.5)\n"
    "  --missing F         fraction of missing frames, in bursts (default 0.03)\n"
    "  --fps F             sampling rate (default 30)\n"
    "  --params A[,B]      effect parameters instead of random ones (docs/formats.md units)\n"
    "  --base-jitter F     relative spread of the true C_D, K_D, C_Lbeta (default 0.1)\n"
    "  --robot FILE        robot INI\n"
    "  --drag fixed|adapted, --lift beta|bias, --no-body-motion  the model variant that makes\n"
    "                      the trials (default: constant drag, lift (20), body motion (13))\n"
    "  --term EQ:TERM=COEF hide an open-library term: COEF * TERM added to equation EQ\n"
    "                      (surge, sway, yaw; N or N m), e.g. sway:v*abs(v)=-0.8; repeatable;\n"
    "                      --effect may then be left out (none)\n"
    "  --law COEF:FACTOR=C1  hide a coefficient law: base coefficient COEF (cd, kd, cl_beta,\n"
    "                      tail_depth) plus C1 times the trial's FACTOR (abs(bias), bias^2,\n"
    "                      amp, amp^2 in rad; freq in Hz), e.g. cd:amp=0.3; repeatable (up\n"
    "                      to 4); --effect may then be left out; the laws are in truth.json\n"
    "Real-shaped campaigns (like the Tan lab trials of tailbeat import):\n"
    "  --window T0:LEN     each trial runs from rest at t = 0 with a random phase for\n"
    "                      --duration s; only LEN s from T0 on are written (t_start = T0);\n"
    "                      T0 may be a range A-B, drawn per trial (e.g. --window 4-9:5)\n"
    "  --no-phase          the manifest and files give no phase_deg (it is in truth.json)\n"
    "  --columns xy|body   positions only (default), or also heading, body velocities\n"
    "                      over ground and yaw rate, with noise, as the real files have\n"
    "  --glitches F        fraction of samples displaced 3-10 cm (reflections, identity\n"
    "                      swaps), in runs of 1-3 samples (default 0)\n"
    "examples (from the repository root; a trailing note says what an example needs):\n"
    "  tailbeat synth --effect current --seed 1 -o /tmp/synth\n"
    "  tailbeat synth --effect servo_lag --params 0.3 --seed 2 --reps 3 -o /tmp/synth-lag\n"
    TB_CLI_EXIT_HELP;


// --window T0:LEN or A-B:LEN (seconds).
static bool parse_window(const char *cmd, const char *arg, tb_synth_opts *o)
{
    char a[64], *colon;
    snprintf(a, sizeof a, "%s", arg);
    if (!(colon = strchr(a, ':'))) {
        tb_usage_error(cmd, "--window must be T0:LEN or A-B:LEN (seconds), got '%s'", arg);
        return false;
    }
    *colon = '\0';
    char *dash = strchr(a + 1, '-'); // a leading '-' is a sign (and rejected below)
    if (dash) *dash = '\0';
    if (!tb_arg_double(cmd, "--window", a, &o->window_t0_min_s)) return false;
    o->window_t0_max_s = o->window_t0_min_s;
    if (dash && !tb_arg_double(cmd, "--window", dash + 1, &o->window_t0_max_s)) return false;
    if (!tb_arg_double(cmd, "--window", colon + 1, &o->window_len_s)) return false;
    if (!(o->window_t0_min_s >= 0 && o->window_t0_max_s >= o->window_t0_min_s && o->window_len_s > 0)) {
        tb_usage_error(cmd, "--window %s: the start must be >= 0 (a range A-B with A <= B) and the length > 0", arg);
        return false;
    }
    return true;
}

// One hidden effect, or several together: --effect current,servo_lag.
static bool parse_hidden_effects(const char *cmd, const char *arg, tb_synth_opts *o)
{
    char buf[256];
    snprintf(buf, sizeof buf, "%s", arg);
    char *save = NULL;
    o->nmore = 0;
    int k = 0;
    for (char *tok = strtok_r(buf, ",", &save); tok; tok = strtok_r(NULL, ",", &save), k++) {
        tb_effect_id e;
        if (tb_effect_parse(tok, &e)) {
            tb_usage_error(cmd, "%s", tb_last_error());
            return false;
        }
        if (k > 0 && (e == TB_EFFECT_NONE || o->effect == TB_EFFECT_NONE)) {
            tb_usage_error(cmd, "--effect: 'none' cannot be combined with other effects");
            return false;
        }
        bool twice = false;
        for (int j = -1; j < o->nmore && k > 0; j++) twice |= (j < 0 ? o->effect : o->more[j]) == e;
        if (twice) {
            tb_usage_error(cmd, "--effect: '%s' is listed twice", tok);
            return false;
        }
        if (k == 0) o->effect = e;
        else o->more[o->nmore++] = e;
    }
    if (k == 0) {
        tb_usage_error(cmd, "--effect: no effect in '%s'", arg);
        return false;
    }
    return true;
}

int tb_cmd_synth(int argc, char **argv)
{
    const char *cmd = "synth";
    static const struct option lo[] = {
        {"help", no_argument, 0, O_HELP},          {"effect", required_argument, 0, O_EFFECT},
        {"seed", required_argument, 0, O_SEED},    {"design", required_argument, 0, O_DESIGN},
        {"reps", required_argument, 0, O_REPS},    {"duration", required_argument, 0, O_DURATION},
        {"patterns", required_argument, 0, O_PATTERNS}, {"noise-mm", required_argument, 0, O_NOISE},
        {"missing", required_argument, 0, O_MISSING}, {"fps", required_argument, 0, O_FPS},
        {"params", required_argument, 0, O_PARAMS}, {"base-jitter", required_argument, 0, O_JITTER},
        {"robot", required_argument, 0, O_ROBOT},  {"term", required_argument, 0, O_SYNTH_TERM},
        {"window", required_argument, 0, O_WINDOW},
        {"no-phase", no_argument, 0, O_NOPHASE},   {"columns", required_argument, 0, O_COLUMNS},
        {"glitches", required_argument, 0, O_GLITCHES}, {"law", required_argument, 0, O_SYNTH_LAW}, VARIANT_LONGOPTS,
        {0, 0, 0, 0},
    };
    tb_synth_opts o = tb_synth_opts_default();
    const char *dir = NULL, *plan_path = NULL;
    bool campaign_shape = false; // --patterns, --reps, --duration or --window given
    bool have_effect = false;
    int nparams = 0;
    long lv;
    double v;
    int c;
    optind = 1;
    while ((c = getopt_long(argc, argv, "o:h", lo, NULL)) != -1) {
        switch (c) {
        case 'h':
        case O_HELP: printf("%s", SYNTH_HELP); return TB_EXIT_OK;
        case 'o': dir = optarg; break;
        case O_EFFECT:
            if (!parse_hidden_effects(cmd, optarg, &o)) return TB_EXIT_USAGE;
            have_effect = true;
            break;
        case O_SEED: {
            // strtoull() would take "-1" (and wrap it) or an overflow (as ULLONG_MAX).
            char *end;
            errno = 0;
            o.seed = strtoull(optarg, &end, 10);
            if (!isdigit((unsigned char)optarg[0]) || *end || errno == ERANGE)
                return tb_usage_error(cmd, "--seed must be a whole number from 0 to %llu, got '%s'", ULLONG_MAX, optarg);
            break;
        }
        case O_DESIGN:
            if (strcmp(optarg, "full") == 0) o.design = TB_SYNTH_FULL;
            else if (strcmp(optarg, "positive") == 0) o.design = TB_SYNTH_POSITIVE;
            else if (strcmp(optarg, "single-freq") == 0) o.design = TB_SYNTH_SINGLE_FREQ;
            else plan_path = optarg; // a Planned trials CSV (tailbeat design)
            break;
        case O_REPS: campaign_shape = true; if (!tb_arg_int(cmd, "--reps", optarg, 1, 50, &lv)) return TB_EXIT_USAGE; o.reps = (int)lv; break;
        case O_PATTERNS: campaign_shape = true; if (!tb_arg_int(cmd, "--patterns", optarg, 1, 100, &lv)) return TB_EXIT_USAGE; o.npatterns = (int)lv; break;
        case O_DURATION: campaign_shape = true; if (!tb_arg_double(cmd, "--duration", optarg, &o.duration_s)) return TB_EXIT_USAGE; break;
        case O_NOISE: if (!tb_arg_double(cmd, "--noise-mm", optarg, &v)) return TB_EXIT_USAGE; o.noise_m = v * 1e-3; break;
        case O_MISSING: if (!tb_arg_double(cmd, "--missing", optarg, &o.missing_frac)) return TB_EXIT_USAGE; break;
        case O_FPS: if (!tb_arg_double(cmd, "--fps", optarg, &o.fps)) return TB_EXIT_USAGE; break;
        case O_JITTER: if (!tb_arg_double(cmd, "--base-jitter", optarg, &o.base_jitter)) return TB_EXIT_USAGE; break;
        case O_WINDOW: campaign_shape = true; if (!parse_window(cmd, optarg, &o)) return TB_EXIT_USAGE; break;
        case O_NOPHASE: o.no_phase = true; break;
        case O_COLUMNS:
            if (strcmp(optarg, "xy") == 0) o.columns = TB_SYNTH_XY;
            else if (strcmp(optarg, "body") == 0) o.columns = TB_SYNTH_BODY;
            else return tb_usage_error(cmd, "--columns must be xy or body, got '%s'", optarg);
            break;
        case O_GLITCHES: if (!tb_arg_double(cmd, "--glitches", optarg, &o.glitch_frac)) return TB_EXIT_USAGE; break;
        case O_PARAMS: {
            char buf[256];
            snprintf(buf, sizeof buf, "%s", optarg);
            char *save = NULL;
            int k = 0;
            for (char *tok = strtok_r(buf, ",", &save); tok; tok = strtok_r(NULL, ",", &save), k++) {
                if (k >= TB_EFFECT_MAX_PARAMS) return tb_usage_error(cmd, "--params: at most %d values", TB_EFFECT_MAX_PARAMS);
                if (!tb_arg_double(cmd, "--params", tok, &o.params[k])) return TB_EXIT_USAGE;
            }
            nparams = k;
            o.params_given = true;
            break;
        }
        case O_ROBOT: {
            tb_status st = tb_robot_load(optarg, &o.robot);
            if (st) return tb_report_error(cmd, st);
            break;
        }
        case O_SYNTH_LAW:
            if (o.nlaws >= TB_SYNTH_MAX_LAWS) return tb_usage_error(cmd, "--law: at most %d laws", TB_SYNTH_MAX_LAWS);
            if (tb_synth_law_parse(optarg, &o.law[o.nlaws])) return tb_usage_error(cmd, "--law: %s", tb_last_error());
            o.nlaws++;
            break;
        case O_SYNTH_TERM: {
            tb_effects fx = tb_effects_none();
            fx.nterms = o.nterms;
            memcpy(fx.term, o.term, sizeof fx.term);
            if (!tb_arg_term(cmd, "--term", optarg, &fx)) return TB_EXIT_USAGE;
            o.nterms = fx.nterms;
            memcpy(o.term, fx.term, sizeof o.term);
            break;
        }
        case O_DRAG_LAW:
        case O_LIFT_LAW:
        case O_NO_BODY: if (!parse_variant(cmd, c, optarg, &o.model)) return TB_EXIT_USAGE; break;
        default: return tb_bad_option(cmd, c);
        }
    }
    if (optind < argc) return tb_usage_error(cmd, "unexpected argument '%s'", argv[optind]);
    if (!dir) return tb_usage_error(cmd, "-o DIR is required");
    if (!have_effect && o.nterms == 0 && o.nlaws == 0) return tb_usage_error(cmd, "--effect NAME|none, --term or --law is required");
    if (plan_path && campaign_shape)
        return tb_usage_error(cmd, "--design FILE gives every trial: --patterns, --reps, --duration and --window do not apply");
    if (o.params_given && o.nmore > 0) return tb_usage_error(cmd, "--params takes the parameters of one effect only");
    // Every parameter of the effect, or none: a missing one must not silently become 0.
    if (o.params_given && nparams != tb_effect_nparams(o.effect)) {
        char names[128] = "";
        for (int i = 0; i < tb_effect_nparams(o.effect); i++)
            snprintf(names + strlen(names), sizeof names - strlen(names), "%s%s", i ? "," : "", tb_effect_param_name(o.effect, i));
        return tb_usage_error(cmd, "--params: effect '%s' takes %d value(s)%s%s%s, got %d", tb_effect_name(o.effect),
                              tb_effect_nparams(o.effect), names[0] ? " (" : "", names, names[0] ? ")" : "", nparams);
    }
    tb_planned_trial *plan = NULL;
    if (plan_path) {
        tb_status pst = tb_plan_read(plan_path, &plan, &o.nplan);
        if (pst) return tb_report_error(cmd, pst);
        o.plan = plan;
        snprintf(o.plan_name, sizeof o.plan_name, "%s", plan_path);
    }
    tb_synth_truth tr;
    tb_status st = tb_synth_campaign(dir, &o, &tr);
    free(plan);
    if (st) return tb_report_error(cmd, st);
    fprintf(stderr, "tailbeat synth: wrote %d trials to %s/manifest.csv (hidden effect: see %s/truth.json)\n", tr.n_trials,
            dir, dir);
    return TB_EXIT_OK;
}
