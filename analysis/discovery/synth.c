// Synthetic campaigns with one hidden effect (tailbeat synth): the model
// simulated with the effect switched on, the robot released at rest in the
// water at a random pose and tail-beat phase, sampled like tracked video
// (white noise of a few millimetres, missing frames in bursts), and the truth
// written beside the campaign in truth.json, which discovery never reads.
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "outfile.h"
#include "rng.h"
#include "tailbeat/synth.h"
#include "tailbeat/design.h"
#include "tailbeat/sim.h"
#include "tailbeat/terms.h"
#include "tailbeat/traj.h"
#include "laws.h"
#include "trajfit.h"

typedef struct pat3 { double bias_deg, amp_deg, freq_hz; } pat3;

// Patterns of each design, most informative first (a campaign uses the first n).
static const pat3 FULL[] = {{20, 20, 1.0}, {-20, 20, 1.0}, {0, 20, 1.0}, {35, 15, 0.7}, {-35, 25, 1.4}, {10, 25, 0.7},
                            {-45, 20, 1.0}, {30, 25, 1.4}, {0, 15, 0.7}, {-25, 15, 1.0}, {45, 15, 1.4}, {-10, 20, 0.7}};
static const pat3 POSITIVE[] = {{15, 20, 1.0}, {25, 20, 1.0}, {35, 15, 0.7}, {20, 25, 1.4}, {30, 25, 0.7}, {40, 20, 1.0},
                                {10, 15, 1.4}, {45, 15, 1.0}};
static const pat3 SINGLE[] = {{20, 20, 1.0}, {-20, 20, 1.0}, {0, 20, 1.0}, {35, 15, 1.0}, {-35, 25, 1.0}, {10, 25, 1.0},
                              {-45, 20, 1.0}, {30, 25, 1.0}};

tb_synth_opts tb_synth_opts_default(void)
{
    tb_synth_opts o;
    memset(&o, 0, sizeof o);
    o.effect = TB_EFFECT_NONE;
    o.seed = 1;
    o.design = TB_SYNTH_FULL;
    o.reps = 2;
    o.duration_s = 15;
    o.fps = 30;
    o.noise_m = 2.5e-3;
    o.missing_frac = 0.03;
    o.base_jitter = 0.1;
    o.npatterns = 6;
    o.robot = tb_robot_default();
    o.model = tb_model_opts_default();
    return o;
}

static double urand(unsigned long long *s) { return tb_rng_uniform(s); }
static double uni(unsigned long long *s, double a, double b) { return a + (b - a) * urand(s); }
static double nrand(unsigned long long *s) { return tb_rng_normal(s); }

// Effect parameters within realistic ranges, large enough to matter at a few
// millimetres of tracking noise over a campaign of short trials.
static void draw_effect(tb_effect_id e, unsigned long long *s, double *p)
{
    double sign = urand(s) < 0.5 ? -1 : 1;
    switch (e) {
    case TB_EFFECT_CURRENT: {
        double v = uni(s, 0.004, 0.010), a = uni(s, 0, 2 * M_PI);
        p[0] = v * cos(a);
        p[1] = v * sin(a);
        break;
    }
    case TB_EFFECT_SERVO_LAG: p[0] = uni(s, 0.06, 0.15); break;
    case TB_EFFECT_BIAS_OFFSET: p[0] = sign * uni(s, 2, 5) * M_PI / 180; break;
    case TB_EFFECT_AOA_DRAG: p[0] = uni(s, 0.3, 0.8); p[1] = uni(s, 2e-4, 6e-4); break;
    case TB_EFFECT_LINEAR_DRAG: p[0] = uni(s, 0.005, 0.015); break;
    case TB_EFFECT_TAIL_FLEX: p[0] = uni(s, 0.75, 0.9); p[1] = uni(s, 0.2, 0.6); break;
    case TB_EFFECT_TIMEBASE: p[0] = 1 + sign * uni(s, 0.03, 0.08); break;
    default: break;
    }
}

static int mkdir_one(const char *d) { return mkdir(d, 0777) == 0 || errno == EEXIST ? 0 : 1; }

// Measurement noise of the body columns (--columns body), of the size the
// real STATES files show: heading, body velocities over ground, yaw rate.
#define SYNTH_PSI_SD 0.01  // rad
#define SYNTH_UV_SD 0.003  // m/s
#define SYNTH_R_SD 0.05    // rad/s

// What one trial's file was made from, for truth.json.
typedef struct trial_truth {
    double t_start, phase_deg;  // phase of the command at t_start (model time since t_start)
    double psi0, uvr0[3];       // heading (rad) and water-relative body velocities at t_start
} trial_truth;

// Tracking faults of one sample stream: missing frames in bursts, and
// glitches (reflections, identity swaps) that displace 1-3 consecutive
// samples by 3-10 cm.
typedef struct faults {
    int burst, glitch;
    double gx, gy;
} faults;

static void draw_faults(faults *f, const tb_synth_opts *o, unsigned long long *rng, bool *missing)
{
    const double avg_burst = 4.5, p_start = o->missing_frac / avg_burst;
    if (f->burst == 0 && urand(rng) < p_start) f->burst = 1 + (int)(urand(rng) * 8);
    *missing = f->burst > 0;
    if (f->burst > 0) f->burst--;
    if (o->glitch_frac > 0 && !*missing) {
        if (f->glitch == 0 && urand(rng) < o->glitch_frac / 2.0) { // bursts of 2 samples on average
            f->glitch = 1 + (int)(urand(rng) * 3);
            double d = uni(rng, 0.03, 0.10), a = uni(rng, 0, 2 * M_PI);
            f->gx = d * cos(a);
            f->gy = d * sin(a);
        }
        if (f->glitch > 0) f->glitch--;
        else f->gx = f->gy = 0;
    }
}

// One written row from simulated sample j (pool frame, ground velocities).
static void sim_row(const tb_traj *sim, size_t j, double scale, const tb_synth_opts *o,
                    unsigned long long *rng, double *row)
{
    row[TB_COL_X] = sim->col[TB_COL_X][j] + o->noise_m * nrand(rng);
    row[TB_COL_Y] = sim->col[TB_COL_Y][j] + o->noise_m * nrand(rng);
    if (o->columns != TB_SYNTH_BODY) return;
    // As a tracker measures them: over ground (tb_simulate's u, v), per recorded second.
    row[TB_COL_PSI] = sim->col[TB_COL_PSI][j] + SYNTH_PSI_SD * nrand(rng);
    row[TB_COL_U] = scale * sim->col[TB_COL_U][j] + SYNTH_UV_SD * nrand(rng);
    row[TB_COL_V] = scale * sim->col[TB_COL_V][j] + SYNTH_UV_SD * nrand(rng);
    row[TB_COL_R] = scale * sim->col[TB_COL_R][j] + SYNTH_R_SD * nrand(rng);
}

static tb_status write_meta(tb_traj *out, const pat3 *pp, const tb_synth_opts *o, const trial_truth *tt)
{
    tb_status st = tb_traj_set_meta(out, "synthetic", "true (tailbeat synth; the truth is in truth.json)");
    if (st == TB_OK) st = tb_traj_set_meta_num(out, "bias_deg", pp->bias_deg);
    if (st == TB_OK) st = tb_traj_set_meta_num(out, "amp_deg", pp->amp_deg);
    if (st == TB_OK) st = tb_traj_set_meta_num(out, "freq_hz", pp->freq_hz);
    if (st == TB_OK && !o->no_phase) st = tb_traj_set_meta_num(out, "phase_deg", tt->phase_deg);
    if (st == TB_OK) st = tb_traj_set_meta_num(out, "t_start", tt->t_start);
    if (st == TB_OK) st = tb_traj_set_meta(out, "source", "tailbeat synth");
    return st;
}

// Simulates one trial and writes its file. Without a window the robot is
// released at t_start (before it, it drifts with the water); with one it
// starts from rest at t = 0 and only the window after tt->t_start is kept.
static tb_status write_trial(const char *path, const tb_model *m, const tb_synth_opts *o, unsigned long long *rng,
                             const pat3 *pp, double pose[3], trial_truth *tt)
{
    const tb_effects *fx = &m->opts.fx;
    const double scale = fx->timebase_scale;
    const bool window = o->window_len_s > 0;
    const double t_sim0 = window ? 0 : tt->t_start; // recorded time of the simulation's start
    tb_sim_opts so = tb_sim_opts_default();
    so.rtol = 1e-9;
    so.atol = 1e-11;
    so.t1_s = (window ? tt->t_start + o->window_len_s : o->duration_s) * scale;
    so.dt_out_s = scale / o->fps;
    so.has_y0 = true;
    so.y0[0] = pose[0];
    so.y0[1] = pose[1];
    so.y0[2] = pose[2];
    // At rest in the water: the ground velocity is the current's, in body axes.
    double cp = cos(pose[2]), sp = sin(pose[2]);
    so.y0[3] = cp * fx->current_vx_mps + sp * fx->current_vy_mps;
    so.y0[4] = -sp * fx->current_vx_mps + cp * fx->current_vy_mps;
    double cmd[3]; // the servo at rest where the command starts, as a real servo stands
    tb_model_tail_cmd(m, 0, cmd);
    so.y0[6] = cmd[0];
    tb_traj sim, out;
    tb_status st = tb_simulate(m, &so, &sim);
    if (st) return st;
    unsigned mask = 1u << TB_COL_OK;
    if (o->columns == TB_SYNTH_BODY) mask |= 1u << TB_COL_PSI | 1u << TB_COL_U | 1u << TB_COL_V | 1u << TB_COL_R;
    if ((st = tb_traj_init(&out, mask)) == TB_OK) st = tb_traj_reserve(&out, sim.n + (size_t)(t_sim0 * o->fps) + 2);
    faults fl = {0};
    // Before t_start the robot drifts with the water; then the simulated track.
    size_t npre = window ? 0 : (size_t)floor(tt->t_start * o->fps);
    size_t first = window ? (size_t)llround(tt->t_start * o->fps) : 0; // first simulated sample written
    bool have_start = false;
    for (size_t k = 0; k < npre + sim.n && st == TB_OK; k++) {
        if (k >= npre && k - npre < first) continue;
        double row[TB_NCOL];
        for (int c = 0; c < TB_NCOL; c++) row[c] = NAN;
        size_t j = k - npre;
        row[TB_COL_T] = k < npre ? (double)k / o->fps : t_sim0 + sim.col[TB_COL_T][j];
        if (k >= npre && !have_start) { // the true state at t_start (water-relative, per true second)
            double psi = sim.col[TB_COL_PSI][j], c = cos(psi), s = sin(psi);
            tt->psi0 = psi;
            tt->uvr0[0] = sim.col[TB_COL_U][j] - (c * fx->current_vx_mps + s * fx->current_vy_mps);
            tt->uvr0[1] = sim.col[TB_COL_V][j] - (-s * fx->current_vx_mps + c * fx->current_vy_mps);
            tt->uvr0[2] = sim.col[TB_COL_R][j];
            have_start = true;
        }
        bool missing;
        draw_faults(&fl, o, rng, &missing);
        row[TB_COL_OK] = missing ? 0 : 1;
        if (!missing && k < npre) {
            row[TB_COL_X] = pose[0] + fx->current_vx_mps * scale * (row[TB_COL_T] - tt->t_start) + o->noise_m * nrand(rng);
            row[TB_COL_Y] = pose[1] + fx->current_vy_mps * scale * (row[TB_COL_T] - tt->t_start) + o->noise_m * nrand(rng);
        } else if (!missing) {
            sim_row(&sim, j, scale, o, rng, row);
        }
        if (!missing) {
            row[TB_COL_X] += fl.gx;
            row[TB_COL_Y] += fl.gy;
        }
        st = tb_traj_push(&out, row);
    }
    if (st == TB_OK) st = write_meta(&out, pp, o, tt);
    if (st == TB_OK) st = tb_traj_save(path, &out);
    tb_traj_free(&sim);
    tb_traj_free(&out);
    return st;
}

// "terms": [{"equation": "sway", "term": "v*abs(v)", "coef": -0.8}, ...],
static void write_truth_terms(FILE *f, const tb_effects *fx)
{
    fprintf(f, "  \"terms\": [");
    for (int k = 0; k < fx->nterms; k++) {
        char e[TB_TERM_TEXT_MAX];
        fprintf(f, "%s{\"equation\": \"%s\", \"term\": \"%s\", \"coef\": %.10g}", k ? ", " : "",
                tb_equation_name(fx->term[k].eq), tb_term_format_expr(&fx->term[k], e, sizeof e), fx->term[k].coef);
    }
    fprintf(f, "],\n");
}

tb_status tb_synth_law_parse(const char *spec, tb_synth_law *out)
{
    char buf[96], *eq;
    snprintf(buf, sizeof buf, "%s", spec);
    if (!(eq = strchr(buf, '=')))
        return tb_fail(TB_ERR_INPUT, "law '%s': must be COEF:FACTOR=C1 (for example cd:amp=0.3)", spec);
    *eq = '\0';
    char *end;
    double c1 = strtod(eq + 1, &end);
    if (end == eq + 1 || *end || !isfinite(c1))
        return tb_fail(TB_ERR_INPUT, "law '%s': the slope C1 after '=' must be a finite number", spec);
    tb_status st = dz_law_parse(buf, &out->coef, &out->factor);
    if (st) return st;
    out->c1 = c1;
    return TB_OK;
}

// The robot of one trial under the hidden laws: its coefficients at the trial's pattern.
static tb_robot robot_at(const tb_robot *rb, const tb_model_opts *mo, const tb_synth_opts *o, const tb_pattern *pat)
{
    tb_robot r = *rb;
    if (o->nlaws == 0) return r;
    dz_params q = {.tail_d = rb->tail_depth_m};
    dz_robot_coefs(rb, mo, &q.cd, &q.kd, &q.cl);
    for (int k = 0; k < o->nlaws; k++) q.law[o->law[k].coef][o->law[k].factor] += o->law[k].c1;
    dz_law_apply(&q, pat, &q.cd, &q.kd, &q.cl, &q.tail_d);
    dz_robot_set_coefs(&r, mo, q.cd, q.kd, q.cl);
    r.tail_depth_m = q.tail_d;
    return r;
}

static tb_status validate(const tb_synth_opts *o, const pat3 *pats, int np)
{
    if (o->nlaws < 0 || o->nlaws > TB_SYNTH_MAX_LAWS) return tb_fail(TB_ERR_INPUT, "synth: at most %d laws, got %d", TB_SYNTH_MAX_LAWS, o->nlaws);
    for (int k = 0; k < o->nlaws; k++)
        if (o->law[k].coef < 0 || o->law[k].coef >= DZ_LAW_COEFS || o->law[k].factor < 0 || o->law[k].factor >= DZ_LAW_FACTORS ||
            !isfinite(o->law[k].c1))
            return tb_fail(TB_ERR_INPUT, "synth: law %d: coefficient %d, factor %d, slope %g out of range", k + 1, o->law[k].coef,
                           o->law[k].factor, o->law[k].c1);
    if (o->reps < 1 || o->reps > 50) return tb_fail(TB_ERR_INPUT, "synth: repetitions must be in [1, 50], got %d", o->reps);
    if (!(o->duration_s >= 2 && o->duration_s <= 600)) return tb_fail(TB_ERR_INPUT, "synth: duration must be in [2, 600] s, got %g", o->duration_s);
    if (!(o->fps >= 5 && o->fps <= 1000)) return tb_fail(TB_ERR_INPUT, "synth: fps must be in [5, 1000], got %g", o->fps);
    if (!(o->noise_m >= 0 && o->noise_m < 0.1)) return tb_fail(TB_ERR_INPUT, "synth: noise must be in [0, 0.1) m, got %g", o->noise_m);
    if (!(o->missing_frac >= 0 && o->missing_frac < 0.5)) return tb_fail(TB_ERR_INPUT, "synth: missing fraction must be in [0, 0.5), got %g", o->missing_frac);
    if (!(o->base_jitter >= 0 && o->base_jitter < 0.5)) return tb_fail(TB_ERR_INPUT, "synth: base jitter must be in [0, 0.5), got %g", o->base_jitter);
    if (!(o->glitch_frac >= 0 && o->glitch_frac <= 0.2)) return tb_fail(TB_ERR_INPUT, "synth: glitch fraction must be in [0, 0.2], got %g", o->glitch_frac);
    if (!(o->window_len_s >= 0)) return tb_fail(TB_ERR_INPUT, "synth: window length must be >= 0 s, got %g", o->window_len_s);
    if (o->window_len_s == 0) return TB_OK;
    if (!(o->window_t0_min_s >= 0 && o->window_t0_max_s >= o->window_t0_min_s))
        return tb_fail(TB_ERR_INPUT, "synth: window start range %g-%g s must be a range of times >= 0", o->window_t0_min_s, o->window_t0_max_s);
    double end = o->window_t0_max_s + o->window_len_s;
    if (end > o->duration_s + 1e-9)
        return tb_fail(TB_ERR_INPUT, "synth: the window (start up to %g s, length %g s) ends at %g s, after the end of the "
                       "trial at %g s (--duration)", o->window_t0_max_s, o->window_len_s, end, o->duration_s);
    for (int p = 0; p < np && o->no_phase; p++)
        if (o->window_len_s * pats[p].freq_hz < 1)
            return tb_fail(TB_ERR_INPUT, "synth: a %g s window is shorter than one tail beat of pattern p%d (%g s at %g Hz): "
                           "without phase_deg its phase could not be identified; use a longer window or keep the phase",
                           o->window_len_s, p + 1, 1 / pats[p].freq_hz, pats[p].freq_hz);
    if (o->window_len_s * o->fps < 30)
        return tb_fail(TB_ERR_INPUT, "synth: a %g s window holds fewer than 30 samples at %g fps", o->window_len_s, o->fps);
    return TB_OK;
}

static tb_status write_truth(const char *dir, const tb_synth_opts *o, const tb_synth_truth *tr,
                             const double (*more)[TB_EFFECT_MAX_PARAMS], const tb_effects *fx,
                             const trial_truth *tt, char (*ids)[64])
{
    char path[4096];
    tb_outfile tf;
    snprintf(path, sizeof path, "%s/truth.json", dir);
    tb_status st = tb_out_open(&tf, path);
    if (st) return st;
    fprintf(tf.f, "{\n  \"synthetic\": true,\n  \"effect\": \"%s\",\n  \"params\": {", tb_effect_name(o->effect));
    for (int i = 0; i < tb_effect_nparams(o->effect); i++)
        fprintf(tf.f, "%s\"%s\": %.10g", i ? ", " : "", tb_effect_param_name(o->effect, i), tr->params[i]);
    fprintf(tf.f, "},\n  \"hidden\": {");
    for (int k = -1; k < o->nmore; k++) { // every hidden effect with its parameters
        tb_effect_id e = k < 0 ? o->effect : o->more[k];
        if (e == TB_EFFECT_NONE) continue;
        fprintf(tf.f, "%s\"%s\": {", k < 0 ? "" : ", ", tb_effect_name(e));
        for (int i = 0; i < tb_effect_nparams(e); i++)
            fprintf(tf.f, "%s\"%s\": %.10g", i ? ", " : "", tb_effect_param_name(e, i), k < 0 ? tr->params[i] : more[k][i]);
        fprintf(tf.f, "}");
    }
    fprintf(tf.f, "},\n");
    write_truth_terms(tf.f, fx);
    fprintf(tf.f, "  \"base\": {\"cd\": %.10g, \"kd\": %.10g, \"cl_beta\": %.10g},\n", tr->cd, tr->kd_kgm2, tr->cl_beta);
    if (o->nplan) { // durations per trial: the plan's
        fprintf(tf.f, "  \"plan\": \"");
        for (const char *ch = o->plan_name; *ch; ch++) fprintf(tf.f, *ch == '"' || *ch == '\\' ? "\\%c" : "%c", *ch);
        fprintf(tf.f, "\",\n");
    }
    // The hidden coefficient laws: coefficient = base + c1 * factor of each trial.
    fprintf(tf.f, "  \"laws\": [");
    for (int k = 0; k < o->nlaws; k++)
        fprintf(tf.f, "%s{\"coefficient\": \"%s\", \"factor\": \"%s\", \"c1\": %.10g}", k ? ", " : "",
                dz_law_coef_name(o->law[k].coef), dz_law_factor_name(o->law[k].factor), o->law[k].c1);
    fprintf(tf.f, "],\n");
    fprintf(tf.f, "  \"seed\": %llu,\n  \"design\": \"%s\",\n  \"trials\": %d,\n  \"noise_m\": %g,\n  \"missing_frac\": %g,\n"
                  "  \"glitch_frac\": %g,\n  \"duration_s\": %g,\n  \"window_s\": %g,\n  \"phase_given\": %s,\n"
                  "  \"columns\": \"%s\",\n  \"fps\": %g,\n", o->seed,
            o->nplan ? "planned" : o->design == TB_SYNTH_POSITIVE ? "positive" : o->design == TB_SYNTH_SINGLE_FREQ ? "single-freq" : "full", tr->n_trials,
            o->noise_m, o->missing_frac, o->glitch_frac, o->nplan ? 0 : o->duration_s, o->nplan ? 0 : o->window_len_s,
            o->no_phase ? "false" : "true",
            o->columns == TB_SYNTH_BODY ? "body" : "xy", o->fps);
    // Per trial: the nuisances discovery estimates (phase of the command and
    // the water-relative body state at t_start).
    fprintf(tf.f, "  \"per_trial\": [\n");
    for (int i = 0; i < tr->n_trials; i++)
        fprintf(tf.f, "    {\"trial\": \"%s\", \"t_start\": %.10g, \"phase_deg\": %.6g, \"psi0\": %.6g, \"u0\": %.6g, "
                      "\"v0\": %.6g, \"r0\": %.6g}%s\n", ids[i], tt[i].t_start, tt[i].phase_deg, tt[i].psi0, tt[i].uvr0[0],
                tt[i].uvr0[1], tt[i].uvr0[2], i + 1 < tr->n_trials ? "," : "");
    fprintf(tf.f, "  ]\n}\n");
    return tb_out_commit(&tf);
}

static tb_status validate_plan(const tb_synth_opts *o)
{
    if (!(o->fps >= 5 && o->fps <= 1000)) return tb_fail(TB_ERR_INPUT, "synth: fps must be in [5, 1000], got %g", o->fps);
    if (!(o->noise_m >= 0 && o->noise_m < 0.1)) return tb_fail(TB_ERR_INPUT, "synth: noise must be in [0, 0.1) m, got %g", o->noise_m);
    if (!(o->missing_frac >= 0 && o->missing_frac < 0.5)) return tb_fail(TB_ERR_INPUT, "synth: missing fraction must be in [0, 0.5), got %g", o->missing_frac);
    if (!(o->base_jitter >= 0 && o->base_jitter < 0.5)) return tb_fail(TB_ERR_INPUT, "synth: base jitter must be in [0, 0.5), got %g", o->base_jitter);
    if (!(o->glitch_frac >= 0 && o->glitch_frac <= 0.2)) return tb_fail(TB_ERR_INPUT, "synth: glitch fraction must be in [0, 0.2], got %g", o->glitch_frac);
    if (o->window_len_s > 0) return tb_fail(TB_ERR_INPUT, "synth: a plan gives each trial's start and length: --window does not apply");
    for (int i = 0; i < o->nplan; i++) {
        const tb_planned_trial *t = &o->plan[i];
        const char *at = o->plan_name[0] ? o->plan_name : "plan";
        if (!(t->duration_s * o->fps >= 30))
            return tb_fail(TB_ERR_INPUT, "%s:%d: trial '%s': %g s holds fewer than 30 samples at %g fps", at, t->line, t->id,
                           t->duration_s, o->fps);
        if (o->no_phase && t->duration_s * t->freq_hz < 1)
            return tb_fail(TB_ERR_INPUT, "%s:%d: trial '%s' is shorter than one tail beat: without phase_deg its phase could "
                           "not be identified", at, t->line, t->id);
    }
    return TB_OK;
}

// The trial's own options and start: from rest at a random t_start, or
// (record_from_s > 0) a window of a trial from rest at 0.
static void plan_trial(const tb_synth_opts *o, const tb_planned_trial *pl, tb_synth_opts *ot,
                       pat3 *pp, double *t_start)
{
    *ot = *o;
    pp->bias_deg = pl->bias_deg;
    pp->amp_deg = pl->amp_deg;
    pp->freq_hz = pl->freq_hz;
    double ts = *t_start;
    if (pl->record_from_s > 0) {
        ts = round(pl->record_from_s * o->fps) / o->fps;
        ot->window_t0_min_s = ot->window_t0_max_s = ts;
        ot->window_len_s = pl->duration_s;
        ot->duration_s = ts + pl->duration_s;
    } else {
        ot->window_len_s = 0;
        ot->duration_s = pl->duration_s;
    }
    *t_start = ts;
}

tb_status tb_synth_campaign(const char *dir, const tb_synth_opts *opts, tb_synth_truth *truth)
{
    tb_synth_opts o = opts ? *opts : tb_synth_opts_default();
    const pat3 *pats = o.design == TB_SYNTH_POSITIVE ? POSITIVE : o.design == TB_SYNTH_SINGLE_FREQ ? SINGLE : FULL;
    int nmax = o.design == TB_SYNTH_POSITIVE ? (int)(sizeof POSITIVE / sizeof POSITIVE[0])
             : o.design == TB_SYNTH_SINGLE_FREQ ? (int)(sizeof SINGLE / sizeof SINGLE[0]) : (int)(sizeof FULL / sizeof FULL[0]);
    int np = o.npatterns > 0 && o.npatterns < nmax ? o.npatterns : nmax;
    tb_status st = o.nplan > 0 ? validate_plan(&o) : validate(&o, pats, np);
    if (st) return st;
    unsigned long long rng = o.seed * 0x2545F4914F6CDD1Dull + 17;
    tb_synth_truth tr;
    memset(&tr, 0, sizeof tr);
    tr.effect = o.effect;
    draw_effect(o.effect, &rng, tr.params);
    if (o.params_given) memcpy(tr.params, o.params, sizeof tr.params);
    tb_robot rb = o.robot;
    // The coefficients the model variant reads (dz_robot_coefs: C'_D0, K'_D0 under adapted drag).
    double cd, kd, cl;
    dz_robot_coefs(&rb, &o.model, &cd, &kd, &cl);
    cd *= 1 + uni(&rng, -o.base_jitter, o.base_jitter);
    kd *= 1 + uni(&rng, -o.base_jitter, o.base_jitter);
    cl *= 1 + uni(&rng, -o.base_jitter, o.base_jitter);
    dz_robot_set_coefs(&rb, &o.model, cd, kd, cl);
    tr.cd = cd;
    tr.kd_kgm2 = kd;
    tr.cl_beta = cl;
    tb_model_opts mo = o.model;
    tb_effect_set(o.effect, tr.params, &mo.fx);
    for (int k = 0; k < o.nterms; k++) {
        tb_status ts = tb_effects_add_term(&mo.fx, &o.term[k]);
        if (ts) return ts;
    }
    double more[TB_EFFECT_COUNT][TB_EFFECT_MAX_PARAMS] = {{0}};
    for (int k = 0; k < o.nmore && k < TB_EFFECT_COUNT - 2; k++) { // drawn after the first: one effect alone is unchanged
        draw_effect(o.more[k], &rng, more[k]);
        tb_effect_set(o.more[k], more[k], &mo.fx);
    }

    char path[4096];
    snprintf(path, sizeof path, "%s/trials", dir);
    if (mkdir_one(dir) || mkdir_one(path)) return tb_fail(TB_ERR_IO, "synth: cannot create '%s': %s", path, strerror(errno));
    size_t ntrials = o.nplan ? (size_t)o.nplan : (size_t)(o.reps * np);
    trial_truth *tt = calloc(ntrials, sizeof *tt);
    char (*ids)[64] = calloc(ntrials, sizeof *ids);
    if (!tt || !ids) {
        free(tt);
        free(ids);
        return tb_fail(TB_ERR_NOMEM, "synth: out of memory");
    }
    tb_outfile man;
    snprintf(path, sizeof path, "%s/manifest.csv", dir);
    if ((st = tb_out_open(&man, path))) goto done;
    fprintf(man.f, "# synthetic: true (tailbeat synth, seed %llu; the truth is in truth.json)\n", o.seed);
    // A planned trial from rest records its command's phase (the lab starts the command); --no-phase leaves it
    // out of the trials recorded in motion only.
    fprintf(man.f, "trial,bias_deg,amp_deg,freq_hz,%st_start,source,group,kind%s\n", o.no_phase && !o.nplan ? "" : "phase_deg,",
            o.nplan ? ",start" : "");
    int ntr = 0;
    // A plan's trials draw their poses, phases and noise from a stream of
    // their own: the truth above is the seed's campaign's, the trials are new.
    if (o.nplan) rng ^= 0x9E3779B97F4A7C15ull;
    int nrep = o.nplan ? 1 : o.reps, npat = o.nplan ? o.nplan : np;
    for (int r = 0; r < nrep && st == TB_OK; r++) {
        for (int p = 0; p < npat && st == TB_OK; p++) {
            tb_synth_opts ot = o;
            pat3 planned;
            const pat3 *pp = &pats[o.nplan ? 0 : p];
            double phase_deg = floor(uni(&rng, 0, 360));
            double t_start = round(uni(&rng, 0.3, 0.8) * o.fps) / o.fps;
            if (o.nplan) {
                plan_trial(&o, &o.plan[p], &ot, &planned, &t_start);
                ot.no_phase = o.no_phase && o.plan[p].record_from_s > 0;
                pp = &planned;
            }
            tb_pattern pat = tb_pattern_deg(pp->bias_deg, pp->amp_deg, pp->freq_hz);
            pat.phase_rad = phase_deg * M_PI / 180;
            double pose[3] = {uni(&rng, 0.4, 1.3), uni(&rng, 0.4, 1.3), uni(&rng, -M_PI, M_PI)};
            trial_truth *t = &tt[ntr];
            t->t_start = t_start;
            t->phase_deg = phase_deg;
            if (ot.window_len_s > 0) { // from rest at 0; the command's phase at the window's start
                if (!o.nplan) t->t_start = round(uni(&rng, o.window_t0_min_s, o.window_t0_max_s) * o.fps) / o.fps;
                t->phase_deg = fmod(phase_deg + 360 * pp->freq_hz * mo.fx.timebase_scale * t->t_start, 360);
            }
            tb_model m;
            const tb_robot rt = robot_at(&rb, &mo, &o, &pat);
            if ((st = tb_robot_validate(&rt, "synth: the robot under its hidden laws"))) break;
            if ((st = tb_model_init(&m, &rt, &pat, &mo))) break;
            char rel[128];
            if (o.nplan) snprintf(ids[ntr], sizeof ids[ntr], "%s", o.plan[p].id);
            else snprintf(ids[ntr], sizeof ids[ntr], "p%d_r%d", p + 1, r + 1);
            snprintf(rel, sizeof rel, "trials/%.100s.csv", ids[ntr]);
            snprintf(path, sizeof path, "%s/%s", dir, rel);
            if ((st = write_trial(path, &m, &ot, &rng, pp, pose, t))) break;
            fprintf(man.f, "%s,%g,%g,%g,", ids[ntr], pp->bias_deg, pp->amp_deg, pp->freq_hz);
            if (o.nplan && ot.no_phase) fprintf(man.f, ",");
            else if (!o.no_phase || o.nplan) fprintf(man.f, "%.10g,", t->phase_deg);
            if (o.nplan)
                fprintf(man.f, "%.10g,%s,%s,%s,%s\n", t->t_start, rel, o.plan[p].group, pp->bias_deg == 0 ? "forward" : "turn",
                        o.plan[p].record_from_s > 0 ? "moving" : "rest");
            else fprintf(man.f, "%.10g,%s,p%d,%s\n", t->t_start, rel, p + 1, pp->bias_deg == 0 ? "forward" : "turn");
            ntr++;
        }
    }
    if (st) {
        tb_out_abort(&man);
        goto done;
    }
    if ((st = tb_out_commit(&man))) goto done;
    tr.n_trials = ntr;
    // The truth, for tests and people only.
    if ((st = write_truth(dir, &o, &tr, (const double (*)[TB_EFFECT_MAX_PARAMS])more, &mo.fx, tt, ids))) goto done;
    if (truth) *truth = tr;
done:
    free(tt);
    free(ids);
    return st;
}
