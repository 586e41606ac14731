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
#include "tailbeat/discover.h"
#include "tailbeat/sim.h"
#include "tailbeat/traj.h"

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

static tb_status write_trial(const char *path, const tb_model *m, const tb_synth_opts *o, unsigned long long *rng,
                             const pat3 *pp, double phase_deg, double t_start, double pose[3])
{
    const tb_effects *fx = &m->opts.fx;
    const double scale = fx->timebase_scale;
    tb_sim_opts so = tb_sim_opts_default();
    so.rtol = 1e-9;
    so.atol = 1e-11;
    so.t1_s = o->duration_s * scale;
    so.dt_out_s = scale / o->fps;
    so.has_y0 = true;
    so.y0[0] = pose[0];
    so.y0[1] = pose[1];
    so.y0[2] = pose[2];
    // At rest in the water: the ground velocity is the current's, in body axes.
    double cp = cos(pose[2]), sp = sin(pose[2]);
    so.y0[3] = cp * fx->current_vx_mps + sp * fx->current_vy_mps;
    so.y0[4] = -sp * fx->current_vx_mps + cp * fx->current_vy_mps;
    so.y0[6] = tb_model_tail_periodic(m, 0); // the tail starts beating on its periodic response
    tb_traj sim, out;
    tb_status st = tb_simulate(m, &so, &sim);
    if (st) return st;
    if ((st = tb_traj_init(&out, 1u << TB_COL_OK)) == TB_OK) st = tb_traj_reserve(&out, sim.n + (size_t)(t_start * o->fps) + 2);
    int burst = 0;
    const double avg_burst = 4.5, p_start = o->missing_frac / avg_burst;
    // Before t_start the robot drifts with the water; then the simulated track.
    size_t npre = (size_t)floor(t_start * o->fps);
    for (size_t k = 0; k < npre + sim.n && st == TB_OK; k++) {
        double row[TB_NCOL];
        for (int c = 0; c < TB_NCOL; c++) row[c] = NAN;
        double t, x, y;
        if (k < npre) {
            t = (double)k / o->fps;
            x = pose[0] + fx->current_vx_mps * scale * (t - t_start);
            y = pose[1] + fx->current_vy_mps * scale * (t - t_start);
        } else {
            size_t j = k - npre;
            t = t_start + sim.col[TB_COL_T][j];
            x = sim.col[TB_COL_X][j];
            y = sim.col[TB_COL_Y][j];
        }
        if (burst == 0 && urand(rng) < p_start) burst = 1 + (int)(urand(rng) * 8);
        row[TB_COL_T] = t;
        if (burst > 0) {
            burst--;
            row[TB_COL_OK] = 0;
        } else {
            row[TB_COL_OK] = 1;
            row[TB_COL_X] = x + o->noise_m * nrand(rng);
            row[TB_COL_Y] = y + o->noise_m * nrand(rng);
        }
        st = tb_traj_push(&out, row);
    }
    if (st == TB_OK) st = tb_traj_set_meta(&out, "synthetic", "true (tailbeat synth; the truth is in truth.json)");
    if (st == TB_OK) st = tb_traj_set_meta_num(&out, "bias_deg", pp->bias_deg);
    if (st == TB_OK) st = tb_traj_set_meta_num(&out, "amp_deg", pp->amp_deg);
    if (st == TB_OK) st = tb_traj_set_meta_num(&out, "freq_hz", pp->freq_hz);
    if (st == TB_OK) st = tb_traj_set_meta_num(&out, "phase_deg", phase_deg);
    if (st == TB_OK) st = tb_traj_set_meta_num(&out, "t_start", t_start);
    if (st == TB_OK) st = tb_traj_set_meta(&out, "source", "tailbeat synth");
    if (st == TB_OK) st = tb_traj_save(path, &out);
    tb_traj_free(&sim);
    tb_traj_free(&out);
    return st;
}

tb_status tb_synth_campaign(const char *dir, const tb_synth_opts *opts, tb_synth_truth *truth)
{
    tb_synth_opts o = opts ? *opts : tb_synth_opts_default();
    const pat3 *pats = o.design == TB_SYNTH_POSITIVE ? POSITIVE : o.design == TB_SYNTH_SINGLE_FREQ ? SINGLE : FULL;
    int nmax = o.design == TB_SYNTH_POSITIVE ? (int)(sizeof POSITIVE / sizeof POSITIVE[0])
             : o.design == TB_SYNTH_SINGLE_FREQ ? (int)(sizeof SINGLE / sizeof SINGLE[0]) : (int)(sizeof FULL / sizeof FULL[0]);
    int np = o.npatterns > 0 && o.npatterns < nmax ? o.npatterns : nmax;
    if (o.reps < 1 || o.reps > 50) return tb_fail(TB_ERR_INPUT, "synth: repetitions must be in [1, 50], got %d", o.reps);
    if (!(o.duration_s >= 2 && o.duration_s <= 600)) return tb_fail(TB_ERR_INPUT, "synth: duration must be in [2, 600] s, got %g", o.duration_s);
    if (!(o.fps >= 5 && o.fps <= 1000)) return tb_fail(TB_ERR_INPUT, "synth: fps must be in [5, 1000], got %g", o.fps);
    if (!(o.noise_m >= 0 && o.noise_m < 0.1)) return tb_fail(TB_ERR_INPUT, "synth: noise must be in [0, 0.1) m, got %g", o.noise_m);
    if (!(o.missing_frac >= 0 && o.missing_frac < 0.5)) return tb_fail(TB_ERR_INPUT, "synth: missing fraction must be in [0, 0.5), got %g", o.missing_frac);
    if (!(o.base_jitter >= 0 && o.base_jitter < 0.5)) return tb_fail(TB_ERR_INPUT, "synth: base jitter must be in [0, 0.5), got %g", o.base_jitter);
    unsigned long long rng = o.seed * 0x2545F4914F6CDD1Dull + 17;
    tb_synth_truth tr;
    memset(&tr, 0, sizeof tr);
    tr.effect = o.effect;
    draw_effect(o.effect, &rng, tr.params);
    if (o.params_given) memcpy(tr.params, o.params, sizeof tr.params);
    tb_robot rb = o.robot;
    rb.cd *= 1 + uni(&rng, -o.base_jitter, o.base_jitter);
    rb.kd_kgm2 *= 1 + uni(&rng, -o.base_jitter, o.base_jitter);
    rb.cl_beta *= 1 + uni(&rng, -o.base_jitter, o.base_jitter);
    tr.cd = rb.cd;
    tr.kd_kgm2 = rb.kd_kgm2;
    tr.cl_beta = rb.cl_beta;
    tb_model_opts mo = tb_model_opts_default();
    tb_effect_set(o.effect, tr.params, &mo.fx);
    double more[TB_EFFECT_COUNT][TB_EFFECT_MAX_PARAMS] = {{0}};
    for (int k = 0; k < o.nmore && k < TB_EFFECT_COUNT - 2; k++) { // drawn after the first: one effect alone is unchanged
        draw_effect(o.more[k], &rng, more[k]);
        tb_effect_set(o.more[k], more[k], &mo.fx);
    }

    char path[4096];
    snprintf(path, sizeof path, "%s/trials", dir);
    if (mkdir_one(dir) || mkdir_one(path)) return tb_fail(TB_ERR_IO, "synth: cannot create '%s': %s", path, strerror(errno));
    tb_outfile man;
    snprintf(path, sizeof path, "%s/manifest.csv", dir);
    tb_status st = tb_out_open(&man, path);
    if (st) return st;
    fprintf(man.f, "# synthetic: true (tailbeat synth, seed %llu; the truth is in truth.json)\n", o.seed);
    fprintf(man.f, "trial,bias_deg,amp_deg,freq_hz,phase_deg,t_start,source,group,kind\n");
    int ntr = 0;
    for (int r = 0; r < o.reps && st == TB_OK; r++) {
        for (int p = 0; p < np && st == TB_OK; p++) {
            const pat3 *pp = &pats[p];
            tb_pattern pat = tb_pattern_deg(pp->bias_deg, pp->amp_deg, pp->freq_hz);
            double phase_deg = floor(uni(&rng, 0, 360));
            pat.phase_rad = phase_deg * M_PI / 180;
            double t_start = round(uni(&rng, 0.3, 0.8) * o.fps) / o.fps;
            double pose[3] = {uni(&rng, 0.4, 1.3), uni(&rng, 0.4, 1.3), uni(&rng, -M_PI, M_PI)};
            tb_model m;
            if ((st = tb_model_init(&m, &rb, &pat, &mo))) break;
            char id[64], rel[128];
            snprintf(id, sizeof id, "p%d_r%d", p + 1, r + 1);
            snprintf(rel, sizeof rel, "trials/%s.csv", id);
            snprintf(path, sizeof path, "%s/%s", dir, rel);
            if ((st = write_trial(path, &m, &o, &rng, pp, phase_deg, t_start, pose))) break;
            fprintf(man.f, "%s,%g,%g,%g,%g,%.10g,%s,p%d,%s\n", id, pp->bias_deg, pp->amp_deg, pp->freq_hz, phase_deg, t_start,
                    rel, p + 1, pp->bias_deg == 0 ? "forward" : "turn");
            ntr++;
        }
    }
    if (st) {
        tb_out_abort(&man);
        return st;
    }
    if ((st = tb_out_commit(&man))) return st;
    tr.n_trials = ntr;
    // The truth, for tests and people only.
    tb_outfile tf;
    snprintf(path, sizeof path, "%s/truth.json", dir);
    if ((st = tb_out_open(&tf, path))) return st;
    fprintf(tf.f, "{\n  \"synthetic\": true,\n  \"effect\": \"%s\",\n  \"params\": {", tb_effect_name(o.effect));
    for (int i = 0; i < tb_effect_nparams(o.effect); i++)
        fprintf(tf.f, "%s\"%s\": %.10g", i ? ", " : "", tb_effect_param_name(o.effect, i), tr.params[i]);
    fprintf(tf.f, "},\n  \"hidden\": {");
    for (int k = -1; k < o.nmore; k++) { // every hidden effect with its parameters
        tb_effect_id e = k < 0 ? o.effect : o.more[k];
        if (e == TB_EFFECT_NONE) continue;
        fprintf(tf.f, "%s\"%s\": {", k < 0 ? "" : ", ", tb_effect_name(e));
        for (int i = 0; i < tb_effect_nparams(e); i++)
            fprintf(tf.f, "%s\"%s\": %.10g", i ? ", " : "", tb_effect_param_name(e, i), k < 0 ? tr.params[i] : more[k][i]);
        fprintf(tf.f, "}");
    }
    fprintf(tf.f, "},\n  \"base\": {\"cd\": %.10g, \"kd\": %.10g, \"cl_beta\": %.10g},\n", tr.cd, tr.kd_kgm2, tr.cl_beta);
    fprintf(tf.f, "  \"seed\": %llu,\n  \"design\": \"%s\",\n  \"trials\": %d,\n  \"noise_m\": %g,\n  \"missing_frac\": %g,\n"
                  "  \"duration_s\": %g,\n  \"fps\": %g\n}\n", o.seed,
            o.design == TB_SYNTH_POSITIVE ? "positive" : o.design == TB_SYNTH_SINGLE_FREQ ? "single-freq" : "full", ntr,
            o.noise_m, o.missing_frac, o.duration_s, o.fps);
    if ((st = tb_out_commit(&tf))) return st;
    if (truth) *truth = tr;
    return TB_OK;
}
