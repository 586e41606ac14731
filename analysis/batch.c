// Batch processing of a campaign: per-trial tracking and orbit analysis in
// forked worker processes, skip-if-up-to-date, and aggregation of the
// repetitions of each pattern group into the Measured summary CSV.
//
// A trial's result is one file, OUTDIR/trials/ID.csv, written atomically by
// the worker that ran it; the parent only reads those files. So a trial run
// by `--only` on another host (GNU parallel, Slurm) is the same as one run
// here, and an interrupted batch leaves only complete results.
#include "tailbeat/batch.h"

#include <ctype.h>
#include <dirent.h>
#include <errno.h>
#include <limits.h>
#include <signal.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "csv.h"
#include "outfile.h"
#include "video_lib.h"

#define BATCH_VERSION "tailbeat-batch-2"

tb_batch_opts tb_batch_opts_default(void)
{
    tb_batch_opts o;
    memset(&o, 0, sizeof o);
    o.jobs = 1;
    o.aggregate = true;
    o.overlay = true;
    o.min_revolutions = 0.75;
    o.orbit = tb_orbit_opts_default();
    o.track = tb_track_opts_default();
    o.track.quiet = true;
    return o;
}

void tb_batch_trial_file(const char *id, char *out, size_t cap)
{
    size_t i = 0;
    for (; id[i] && i + 1 < cap; i++) {
        char ch = id[i];
        bool ok = (ch >= 'a' && ch <= 'z') || (ch >= 'A' && ch <= 'Z') || (ch >= '0' && ch <= '9') || ch == '.' || ch == '_' || ch == '-';
        out[i] = ok ? ch : '_';
    }
    out[i] = '\0';
    if (out[0] == '.') out[0] = '_'; // never a hidden file or ".."
}

tb_status tb_trial_read_traj(const tb_trial *t, tb_traj *out)
{
    memset(out, 0, sizeof *out);
    if (t->is_video)
        return tb_fail(TB_ERR_INPUT, "trial '%s': source '%s' is a video; track it first (tailbeat track)", t->id, t->source);
    if (!t->calib[0]) return tb_traj_read(t->source, out);
    tb_status st = tb_traj_read_pixels(t->source, out);
    if (st) return st;
    tb_calib *cal = NULL;
    st = tb_calib_load(t->calib, &cal);
    if (st == TB_OK) st = tb_calib_apply(cal, out, t->source);
    if (st == TB_OK) st = tb_traj_set_meta(out, "calib", t->calib);
    tb_calib_destroy(cal);
    if (st) tb_traj_free(out);
    return st;
}

// ---------------------------------------------------------------------------
// One trial's result record

typedef struct result {
    char status[16];          // ok, failed
    char message[512];
    char traj[4200];          // trajectory analysed (relative to OUTDIR when inside it)
    char overlay[4200];
    double t_start_s;
    tb_orbit orb;
    bool have_orbit;
    double beta0_rad;         // cycle mean |beta| over the window (needs psi)
    double duration_s, valid_fraction;
    int steady;               // 1: a turning trial whose window covers min_revolutions (summarised)
} result;

static const char *const RESULT_COLS[] = {
    "trial", "group", "kind", "bias_deg", "amp_deg", "freq_hz", "phase_deg", "t_start", "source", "traj", "overlay",
    "status", "message", "radius_m", "radius_se_m", "period_s", "period_se_s", "center_x", "center_y", "drift_vx",
    "drift_vy", "drift_significant", "revolutions", "t_from", "t_to", "n_used", "rms_residual_m", "speed_mps",
    "straight", "beta0_rad", "duration_s", "valid_fraction", "warning", "method", "steady"};
#define NRESULT_COLS (sizeof RESULT_COLS / sizeof RESULT_COLS[0])

static void put_text(FILE *f, const char *s)
{
    // One CSV field: quoted (with "" for ") when it holds a comma or a quote,
    // so a path or id with a comma reads back as it was; newlines, which the
    // reader does not take inside a field, become spaces.
    if (!s) return;
    bool quote = strpbrk(s, ",\"") != NULL;
    if (quote) fputc('"', f);
    for (; *s; s++) {
        if (*s == '"') fputc('"', f);
        fputc(*s == '\n' || *s == '\r' ? ' ' : *s, f);
    }
    if (quote) fputc('"', f);
}

static void put_num(FILE *f, double v)
{
    if (isfinite(v)) fprintf(f, "%.9g", v);
}

static void write_result_row(FILE *f, const tb_trial *t, const result *r)
{
    const tb_orbit *o = &r->orb;
    bool h = r->have_orbit;
    put_text(f, t->id); fputc(',', f);
    put_text(f, t->group); fputc(',', f);
    fputs(t->kind == TB_TRIAL_FORWARD ? "forward," : "turn,", f);
    fprintf(f, "%.9g,%.9g,%.9g,%.9g,", t->bias_deg, t->amp_deg, t->freq_hz, t->phase_deg);
    put_num(f, r->t_start_s); fputc(',', f);
    put_text(f, t->source); fputc(',', f);
    put_text(f, r->traj); fputc(',', f);
    put_text(f, r->overlay); fputc(',', f);
    put_text(f, r->status); fputc(',', f);
    put_text(f, r->message); fputc(',', f);
    double v[] = {h ? o->radius_m : NAN, h ? o->radius_se_m : NAN, h ? o->period_s : NAN, h ? o->period_se_s : NAN,
                  h ? o->center_x_m : NAN, h ? o->center_y_m : NAN, h ? o->drift_vx_mps : NAN, h ? o->drift_vy_mps : NAN};
    for (size_t k = 0; k < sizeof v / sizeof v[0]; k++) { put_num(f, v[k]); fputc(',', f); }
    fputs(h ? (o->drift_significant ? "1," : "0,") : ",", f);
    double w[] = {h ? o->revolutions : NAN, h ? o->t_from_s : NAN, h ? o->t_to_s : NAN, h ? (double)o->n_used : NAN,
                  h ? o->rms_residual_m : NAN, h ? o->speed_mps : NAN};
    for (size_t k = 0; k < sizeof w / sizeof w[0]; k++) { put_num(f, w[k]); fputc(',', f); }
    fputs(h ? (o->straight ? "1," : "0,") : ",", f);
    put_num(f, r->beta0_rad); fputc(',', f);
    put_num(f, r->duration_s); fputc(',', f);
    put_num(f, r->valid_fraction); fputc(',', f);
    put_text(f, h ? o->warning : ""); fputc(',', f);
    put_text(f, h ? o->method : "");
    fputc(',', f);
    fputs(r->steady ? "1" : "0", f);
    fputc('\n', f);
}

static void write_header(FILE *f)
{
    for (size_t k = 0; k < NRESULT_COLS; k++) fprintf(f, "%s%s", k ? "," : "", RESULT_COLS[k]);
    fputc('\n', f);
}

// Fingerprint of everything a trial's result depends on besides file times.
static uint64_t fnv(uint64_t h, const void *p, size_t n)
{
    const unsigned char *b = p;
    for (size_t i = 0; i < n; i++) { h ^= b[i]; h *= 1099511628211ull; }
    return h;
}

static void settings_key(const tb_trial *t, const tb_batch_opts *o, char *out, size_t cap)
{
    char buf[10000];
    const tb_orbit_opts *a = &o->orbit;
    const tb_track_opts *k = &o->track;
    snprintf(buf, sizeof buf, "%s|%s|%s|%.17g|%.17g|%.17g|%.17g|%.17g|%s|%s|%d|orbit %.17g %.17g %d %d %.17g %d %lu %d %zu|"
             "track %d %d %d %.17g %.17g %d|min_rev %.17g", BATCH_VERSION, t->id, t->group, t->bias_deg, t->amp_deg, t->freq_hz,
             t->phase_deg, t->t_start_s, t->source, t->calib, (int)t->kind, a->t_from_s, a->t_to_s, a->fit_drift,
             a->cycle_average, a->freq_hz, a->bootstrap, a->seed, (int)a->protocol, a->min_points, k->dark_target,
             k->use_mog2, k->bg_samples, k->threshold, k->max_speed_px_s, o->overlay, o->min_revolutions);
    snprintf(out, cap, "%016llx", (unsigned long long)fnv(1469598103934665603ull, buf, strlen(buf)));
}

static double mtime_of(const char *path)
{
    struct stat sb;
    if (!path[0] || stat(path, &sb) != 0) return NAN;
    return (double)sb.st_mtim.tv_sec + 1e-9 * (double)sb.st_mtim.tv_nsec;
}

// True when OUTDIR/trials/ID.csv is a successful result with the same
// settings, newer than the source and the calibration.
static bool up_to_date(const char *res_path, const tb_trial *t, const char *key)
{
    double tr = mtime_of(res_path);
    if (isnan(tr)) return false;
    if (!(tr >= mtime_of(t->source))) return false;
    if (t->calib[0] && !(tr >= mtime_of(t->calib))) return false;
    tb_csv c;
    if (tb_csv_open(&c, res_path)) { tb_clear_error(); return false; }
    bool eof = false, ok = false;
    const char *k = tb_csv_meta(&c, "settings");
    int cs = tb_csv_col(&c, "status");
    if (k && strcmp(k, key) == 0 && cs >= 0 && tb_csv_next(&c, &eof) == TB_OK && !eof) ok = strcmp(tb_csv_str(&c, cs), "ok") == 0;
    tb_csv_close(&c);
    tb_clear_error();
    return ok;
}

// Cycle mean of |beta| over [t0, t1] from the heading and the velocity of
// the path (central differences), as (28) does for the model.
static double measured_beta0(const tb_traj *tr, double t0, double t1)
{
    const double *T = tr->col[TB_COL_T], *X = tr->col[TB_COL_X], *Y = tr->col[TB_COL_Y], *P = tr->col[TB_COL_PSI];
    if (!P) return NAN;
    double s = 0;
    int n = 0;
    for (size_t i = 1; i + 1 < tr->n; i++) {
        if (!(T[i] >= t0 && T[i] <= t1) || !tb_traj_valid(tr, i - 1) || !tb_traj_valid(tr, i + 1) || !isfinite(P[i])) continue;
        double dt = T[i + 1] - T[i - 1];
        double vx = (X[i + 1] - X[i - 1]) / dt, vy = (Y[i + 1] - Y[i - 1]) / dt;
        double c = cos(P[i]), sn = sin(P[i]);
        double u = c * vx + sn * vy, v = -sn * vx + c * vy;
        if (hypot(u, v) < 1e-6) continue;
        s += fabs(atan2(v, u));
        n++;
    }
    return n ? s / n : NAN;
}

static void rel_to(const char *outdir, const char *path, char *out, size_t cap)
{
    size_t n = strlen(outdir);
    if (strncmp(path, outdir, n) == 0 && path[n] == '/') snprintf(out, cap, "%s", path + n + 1);
    else snprintf(out, cap, "%s", path);
}

// OUTDIR/trials/FILE.csv: the result file of trial `id`.
static void result_path(const char *outdir, const char *id, char *out, size_t cap)
{
    char fname[256];
    tb_batch_trial_file(id, fname, sizeof fname);
    snprintf(out, cap, "%s/trials/%s.csv", outdir, fname);
}

// A trial's result before anything is measured.
static result result_blank(const tb_trial *t)
{
    result r;
    memset(&r, 0, sizeof r);
    r.beta0_rad = r.duration_s = r.valid_fraction = NAN;
    r.t_start_s = t->t_start_s;
    return r;
}

// Runs one trial (in a worker process) and writes its result file.
static tb_status run_trial(const tb_trial *t, const char *outdir, const tb_batch_opts *o, const char *key)
{
    char fname[256], res_path[4400], traj_path[4400], ovl_path[4400];
    tb_batch_trial_file(t->id, fname, sizeof fname);
    result_path(outdir, t->id, res_path, sizeof res_path);
    result r = result_blank(t);
    tb_traj tr;
    memset(&tr, 0, sizeof tr);
    tb_status st = TB_OK;
    if (t->is_video) {
        snprintf(traj_path, sizeof traj_path, "%s/traj/%s.csv", outdir, fname);
        snprintf(ovl_path, sizeof ovl_path, "%s/overlay/%s.png", outdir, fname);
        tb_calib *cal = NULL;
        if (t->calib[0]) st = tb_calib_load(t->calib, &cal);
        else st = tb_fail(TB_ERR_INPUT, "video source needs a calib file (manifest column 'calib') for metres");
        tb_track_opts to = o->track;
        to.overlay_path = o->overlay ? ovl_path : NULL;
        char partial[600] = "";
        if (st == TB_OK) {
            st = tb_vl_track_run(t->source, cal, &to, &tr, NULL);
            // A video that ends early keeps what was read: analyse that, say so.
            if (st == TB_ERR_INPUT && tr.n > 0) {
                snprintf(partial, sizeof partial, "tracking stopped early (%.500s)", tb_last_error());
                st = TB_OK;
            }
        }
        tb_calib_destroy(cal);
        if (st == TB_OK) {
            if (partial[0]) tb_traj_set_meta(&tr, "track_note", partial);
            tb_traj_set_meta_num(&tr, "bias_deg", t->bias_deg);
            tb_traj_set_meta_num(&tr, "amp_deg", t->amp_deg);
            tb_traj_set_meta_num(&tr, "freq_hz", t->freq_hz);
            // An unknown phase stays empty (discover then fits it), never 0.
            if (t->phase_given) tb_traj_set_meta_num(&tr, "phase_deg", t->phase_deg);
            else tb_traj_set_meta(&tr, "phase_deg", "");
            tb_traj_set_meta_num(&tr, "t_start", t->t_start_s);
            tb_traj_set_meta(&tr, "source", t->source);
            st = tb_traj_save(traj_path, &tr);
        }
        if (partial[0]) snprintf(r.message, sizeof r.message, "%s", partial);
        rel_to(outdir, traj_path, r.traj, sizeof r.traj);
        if (o->overlay && !isnan(mtime_of(ovl_path))) rel_to(outdir, ovl_path, r.overlay, sizeof r.overlay);
    } else if (t->calib[0]) {
        // A calibrated track is a new trajectory: kept under traj/ as a video's is.
        snprintf(traj_path, sizeof traj_path, "%s/traj/%s.csv", outdir, fname);
        st = tb_trial_read_traj(t, &tr);
        if (st == TB_OK) st = tb_traj_save(traj_path, &tr);
        rel_to(outdir, traj_path, r.traj, sizeof r.traj);
    } else {
        char abs_src[PATH_MAX];
        snprintf(r.traj, sizeof r.traj, "%s", realpath(t->source, abs_src) ? abs_src : t->source);
        st = tb_traj_read(t->source, &tr);
        // The trial's t_start: the manifest's, else the trajectory's metadata.
        double ts = NAN;
        if (st == TB_OK && t->t_start_s == 0 && tb_traj_meta_num(&tr, "t_start", NAN, &ts) == TB_OK && isfinite(ts)) r.t_start_s = ts;
        if (st == TB_OK) tb_clear_error(); // keep a read error's message for the result
    }
    if (st == TB_OK && tr.n > 0) {
        size_t nv = 0;
        for (size_t i = 0; i < tr.n; i++) nv += (size_t)tb_traj_valid(&tr, i);
        r.valid_fraction = (double)nv / (double)tr.n;
        r.duration_s = tr.col[TB_COL_T][tr.n - 1] - tr.col[TB_COL_T][0];
        tb_orbit_opts oo = o->orbit;
        oo.freq_hz = t->freq_hz;
        tb_status so = tb_orbit_fit(&tr, &oo, &r.orb);
        if (so == TB_OK) {
            r.have_orbit = true;
            r.beta0_rad = measured_beta0(&tr, r.orb.t_from_s, r.orb.t_to_s);
        } else if (t->kind == TB_TRIAL_FORWARD) {
            // A forward trial is compared as a whole trajectory; no orbit is needed.
            snprintf(r.message, sizeof r.message, "no orbit analysis: %s", tb_last_error());
        } else st = so;
    }
    if (st == TB_OK && t->kind == TB_TRIAL_TURN && r.have_orbit && r.orb.straight)
        snprintf(r.message, sizeof r.message, "swims straight: no turning radius");
    else if (st == TB_OK && t->kind == TB_TRIAL_TURN && r.have_orbit && !(r.orb.revolutions >= o->min_revolutions))
        snprintf(r.message, sizeof r.message, "not steady turning: the window covers %.2f of the %.2f revolutions needed; "
                 "radius and period not summarised", r.orb.revolutions, o->min_revolutions);
    else if (st == TB_OK && t->kind == TB_TRIAL_TURN && r.have_orbit && isfinite(r.orb.radius_m) && isfinite(r.orb.period_s))
        r.steady = 1;
    if (st) {
        snprintf(r.status, sizeof r.status, "failed");
        snprintf(r.message, sizeof r.message, "%s", tb_last_error()[0] ? tb_last_error() : tb_status_str(st));
    } else snprintf(r.status, sizeof r.status, "ok");
    tb_traj_free(&tr);
    tb_outfile of;
    tb_status wst = tb_out_open(&of, res_path);
    if (wst) return wst;
    fprintf(of.f, "# settings: %s\n", key);
    fprintf(of.f, "# tool: %s\n", BATCH_VERSION);
    write_header(of.f);
    write_result_row(of.f, t, &r);
    wst = tb_out_commit(&of);
    if (st == TB_OK && wst) st = wst;
    if (st) tb_fail(st, "%s", r.message[0] ? r.message : tb_last_error());
    return st;
}

// Records a failure that happened outside run_trial (a crashed worker).
static void write_crash(const tb_trial *t, const char *outdir, const char *key, const char *why)
{
    char res_path[4400];
    result_path(outdir, t->id, res_path, sizeof res_path);
    result r = result_blank(t);
    snprintf(r.status, sizeof r.status, "failed");
    snprintf(r.message, sizeof r.message, "%s", why);
    tb_outfile of;
    if (tb_out_open(&of, res_path)) return;
    fprintf(of.f, "# settings: %s\n# tool: %s\n", key, BATCH_VERSION);
    write_header(of.f);
    write_result_row(of.f, t, &r);
    tb_out_commit(&of);
}

// Index of an earlier trial whose id maps to the same file name as trial i
// (with the reason in `why`), or -1.
static int clash_with(const tb_manifest *m, size_t i, char *why, size_t cap)
{
    char fi[256], fk[256];
    tb_batch_trial_file(m->trials[i].id, fi, sizeof fi);
    for (size_t k = 0; k < i; k++) {
        tb_batch_trial_file(m->trials[k].id, fk, sizeof fk);
        if (strcmp(fi, fk) == 0) {
            snprintf(why, cap, "%.200s:%d: trial '%s' skipped: its file name '%s' is that of trial '%s' (line %d)", m->path,
                     m->trials[i].line, m->trials[i].id, fi, m->trials[k].id, m->trials[k].line);
            return (int)k;
        }
    }
    return -1;
}

bool tb_batch_trial_clashes(const tb_manifest *m, size_t i, char *why, size_t cap)
{
    char buf[600];
    bool c = clash_with(m, i, buf, sizeof buf) >= 0;
    if (why && cap) snprintf(why, cap, "%s", c ? buf : "");
    return c;
}

// ---------------------------------------------------------------------------
// Aggregation

typedef struct agg {
    char group[128];
    double bias, amp, freq;
    int kind;
    int n, nr, np, ns, nb, nre, npe;
    double sr, srr, sp, spp, ss, sb;
    double sre2, spe2; // sums of the trials' own squared SEs (nre, npe of them)
} agg;

static double sd_of(double s, double ss, int n)
{
    if (n < 2) return NAN;
    double m = s / n, v = (ss - n * m * m) / (n - 1);
    return v > 0 ? sqrt(v) : 0;
}

// The SE of a pattern's mean of n repetitions. From 4 on, their spread
// (SD / sqrt n). With 2 or 3 the spread is itself known only to a factor of
// about 2 and can come out far below what each trial is measured to (two
// orbits fitted to the same noise-free model agree to microns): the SD is then
// never taken below the trials' own orbit-fit SEs (root mean square), and the
// larger of the two, over sqrt n, is the SE. With 1, the trial's own SE.
static double mean_se(double s, double ss, int n, double own2, int nown)
{
    double sd = sd_of(s, ss, n), own = nown > 0 ? sqrt(own2 / nown) : NAN;
    if (n >= 4) return sd / sqrt(n);
    if (n == 1) return own;
    if (isfinite(own) && !(sd >= own)) sd = own;
    return sd / sqrt(n);
}

// One row of OUTDIR/traj-manifest.csv: the trial with its analysed
// trajectory as the source (a Trial manifest CSV, paths relative to OUTDIR
// as the traj column is). A phase the manifest did not give stays empty:
// unknown, so that discovery fits it.
static void write_traj_row(FILE *f, const tb_trial *t, const char *traj, double t_start_s)
{
    put_text(f, t->id); fputc(',', f);
    fprintf(f, "%.9g,%.9g,%.9g,", t->bias_deg, t->amp_deg, t->freq_hz);
    put_text(f, traj); fputc(',', f);
    if (t->phase_given) fprintf(f, "%.9g", t->phase_deg);
    fputc(',', f);
    put_num(f, t_start_s); fputc(',', f);
    put_text(f, t->group); fputc(',', f);
    fputs(t->kind == TB_TRIAL_FORWARD ? "forward," : "turn,", f);
    fputs(t->start == TB_START_REST ? "rest\n" : t->start == TB_START_MOVING ? "moving\n" : "\n", f);
}

static tb_status aggregate(const tb_manifest *m, const char *outdir, tb_batch_stats *stats)
{
    char path[4400];
    tb_outfile tf, mf;
    snprintf(path, sizeof path, "%s/trials.csv", outdir);
    tb_status st = tb_out_open(&tf, path);
    if (st) return st;
    snprintf(path, sizeof path, "%s/" TB_BATCH_TRAJ_MANIFEST, outdir);
    if ((st = tb_out_open(&mf, path))) { tb_out_abort(&tf); return st; }
    fprintf(tf.f, "# manifest: %s\n", m->path);
    write_header(tf.f);
    // The trajectories that tracking and calibration gave, as a manifest
    // that discover (and anything else reading a Trial manifest) takes.
    fprintf(mf.f, "# manifest: %s\n", m->path);
    if (m->robot_unknown) fprintf(mf.f, "# robot: unknown\n");
    fprintf(mf.f, "trial,bias_deg,amp_deg,freq_hz,source,phase_deg,t_start,group,kind,start\n");
    agg *g = calloc(m->n + 1, sizeof *g);
    size_t ng = 0;
    if (!g) { tb_out_abort(&tf); tb_out_abort(&mf); return tb_fail(TB_ERR_NOMEM, "out of memory"); }
    for (size_t i = 0; i < m->n; i++) {
        const tb_trial *t = &m->trials[i];
        char why[600];
        if (clash_with(m, i, why, sizeof why) >= 0) continue;
        result_path(outdir, t->id, path, sizeof path);
        tb_csv c;
        bool eof = true;
        if (tb_csv_open(&c, path) == TB_OK) {
            if (tb_csv_next(&c, &eof) != TB_OK) eof = true;
            if (!eof && c.nfield == (int)NRESULT_COLS) {
                for (int k = 0; k < c.nfield; k++) { if (k) fputc(',', tf.f); put_text(tf.f, tb_csv_str(&c, k)); }
                fputc('\n', tf.f);
                bool ok = strcmp(tb_csv_str(&c, tb_csv_col(&c, "status")), "ok") == 0;
                double rad = NAN, per = NAN, spd = NAN, b0 = NAN;
                tb_csv_num(&c, tb_csv_col(&c, "radius_m"), true, &rad);
                tb_csv_num(&c, tb_csv_col(&c, "period_s"), true, &per);
                double rse = NAN, pse = NAN;
                tb_csv_num(&c, tb_csv_col(&c, "radius_se_m"), true, &rse);
                tb_csv_num(&c, tb_csv_col(&c, "period_se_s"), true, &pse);
                tb_csv_num(&c, tb_csv_col(&c, "speed_mps"), true, &spd);
                tb_csv_num(&c, tb_csv_col(&c, "beta0_rad"), true, &b0);
                bool steady = strcmp(tb_csv_str(&c, tb_csv_col(&c, "steady")), "1") == 0;
                size_t k;
                for (k = 0; k < ng; k++) if (strcmp(g[k].group, t->group) == 0) break;
                if (k == ng) {
                    snprintf(g[k].group, sizeof g[k].group, "%s", t->group);
                    g[k].bias = t->bias_deg; g[k].amp = t->amp_deg; g[k].freq = t->freq_hz; g[k].kind = (int)t->kind;
                    ng++;
                }
                const char *traj = tb_csv_str(&c, tb_csv_col(&c, "traj"));
                if (ok && traj[0]) {
                    double ts = t->t_start_s;
                    tb_csv_num(&c, tb_csv_col(&c, "t_start"), true, &ts);
                    write_traj_row(mf.f, t, traj, isfinite(ts) ? ts : t->t_start_s);
                }
                if (ok) {
                    agg *a = &g[k];
                    a->n++;
                    if (t->kind == TB_TRIAL_TURN && steady && isfinite(rad) && isfinite(per)) {
                        a->nr++; a->sr += rad; a->srr += rad * rad;
                        a->np++; a->sp += per; a->spp += per * per;
                        if (isfinite(rse) && rse > 0) { a->nre++; a->sre2 += rse * rse; }
                        if (isfinite(pse) && pse > 0) { a->npe++; a->spe2 += pse * pse; }
                    }
                    if (isfinite(spd)) { a->ns++; a->ss += spd; }
                    if (isfinite(b0)) { a->nb++; a->sb += b0; }
                }
            } else eof = true;
            tb_csv_close(&c);
        }
        tb_clear_error();
        if (eof) { // no result yet: list the trial as missing
            result r;
            memset(&r, 0, sizeof r);
            r.beta0_rad = r.duration_s = r.valid_fraction = NAN;
            r.t_start_s = t->t_start_s;
            snprintf(r.status, sizeof r.status, "missing");
            snprintf(r.message, sizeof r.message, "not run yet");
            write_result_row(tf.f, t, &r);
        }
    }
    st = tb_out_commit(&tf);
    if (st == TB_OK) st = tb_out_commit(&mf);
    else tb_out_abort(&mf);
    tb_summary s = {0, NULL};
    if (st == TB_OK && !(s.rows = calloc(ng + 1, sizeof *s.rows))) st = tb_fail(TB_ERR_NOMEM, "out of memory");
    for (size_t k = 0; k < ng && st == TB_OK; k++) {
        const agg *a = &g[k];
        if (a->n == 0) continue; // no successful trial
        tb_summary_row *r = &s.rows[s.n++];
        r->bias_deg = a->bias;
        r->amp_deg = a->amp;
        r->freq_hz = a->freq;
        r->n = a->nr > 0 ? a->nr : a->n;
        r->radius_m = a->nr ? a->sr / a->nr : NAN;
        r->radius_sd_m = sd_of(a->sr, a->srr, a->nr);
        r->period_s = a->np ? a->sp / a->np : NAN;
        r->period_sd_s = sd_of(a->sp, a->spp, a->np);
        r->radius_se_m = a->nr ? mean_se(a->sr, a->srr, a->nr, a->sre2, a->nre) : NAN;
        r->period_se_s = a->np ? mean_se(a->sp, a->spp, a->np, a->spe2, a->npe) : NAN;
        r->speed_mps = a->ns ? a->ss / a->ns : NAN;
        r->beta0_rad = a->nb ? a->sb / a->nb : NAN;
        snprintf(r->group, sizeof r->group, "%s", a->group);
    }
    if (st == TB_OK) {
        snprintf(path, sizeof path, "%s/summary.csv", outdir);
        st = tb_summary_save(path, &s);
    }
    if (stats) stats->groups = (int)s.n;
    free(s.rows);
    free(g);
    return st;
}

// ---------------------------------------------------------------------------

static tb_status mkdir_p(const char *dir)
{
    char p[4200];
    snprintf(p, sizeof p, "%s", dir);
    for (char *s = p + 1; *s; s++) {
        if (*s != '/') continue;
        *s = '\0';
        if (mkdir(p, 0777) != 0 && errno != EEXIST) return tb_fail(TB_ERR_IO, "%s: cannot create: %s", p, strerror(errno));
        *s = '/';
    }
    if (mkdir(p, 0777) != 0 && errno != EEXIST) return tb_fail(TB_ERR_IO, "%s: cannot create: %s", p, strerror(errno));
    struct stat sb;
    if (stat(p, &sb) != 0 || !S_ISDIR(sb.st_mode)) return tb_fail(TB_ERR_INPUT, "%s: exists and is not a directory", p);
    return TB_OK;
}

static double now_s(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

static void progress(const tb_batch_opts *o, const char *fmt, ...)
{
    if (o->quiet) return;
    va_list ap;
    va_start(ap, fmt);
    fprintf(stderr, "batch: ");
    vfprintf(stderr, fmt, ap);
    fputc('\n', stderr);
    va_end(ap);
}

// ---------------------------------------------------------------------------
// Temporaries left by a killed run

// The PID in a temporary's name, NAME.tmp.PID (tb_out_open) or
// BASE.tmp.PID.EXT (video and image writers), with the final name in `final`;
// 0 when `name` is not such a temporary.
static long temp_pid(const char *name, char *final, size_t cap)
{
    const char *p = NULL;
    for (const char *q = strstr(name, ".tmp."); q; q = strstr(q + 1, ".tmp.")) p = q;
    if (!p || p == name || !isdigit((unsigned char)p[5])) return 0;
    char *end;
    errno = 0;
    long pid = strtol(p + 5, &end, 10);
    if (errno || pid <= 0 || pid > INT_MAX) return 0;
    if (*end && (*end != '.' || strchr(end + 1, '.') || !end[1])) return 0;
    snprintf(final, cap, "%.*s%s", (int)(p - name), name, end);
    return pid;
}

// Removes from `dir` the temporaries whose writer is no longer a running
// process (kill(pid, 0) fails with ESRCH) and only those; with `only_names`
// only the temporaries of those final names (OUTDIR itself may hold files
// that are not the batch's).
static void remove_stale_temps(const char *dir, const char *const *only_names, const tb_batch_opts *o)
{
    DIR *dp = opendir(dir);
    if (!dp) return;
    struct dirent *e;
    while ((e = readdir(dp))) {
        char final[512], path[4700];
        long pid = temp_pid(e->d_name, final, sizeof final);
        if (pid == 0) continue;
        bool ours = !only_names;
        for (const char *const *n = only_names; n && *n; n++) ours |= strcmp(*n, final) == 0;
        if (!ours) continue;
        if (kill((pid_t)pid, 0) == 0 || errno != ESRCH) continue; // running (or not ours to signal: EPERM)
        snprintf(path, sizeof path, "%s/%s", dir, e->d_name);
        struct stat sb;
        if (lstat(path, &sb) != 0 || !S_ISREG(sb.st_mode)) continue;
        if (unlink(path) == 0) progress(o, "removed %s: a temporary of process %ld, which is gone", path, pid);
    }
    closedir(dp);
}

// State of one batch run, shared by its stages.
typedef struct batch {
    const char *manifest, *outdir;
    const tb_batch_opts *o;
    tb_batch_stats *stats;
    tb_manifest m;
    bool *clash;          // trial i clashes with another one's result file
    char (*keys)[32];     // settings key of each trial
    int *todo, ntodo;     // trials to run
    size_t first, last;   // trials considered: [first, last)
} batch;

// The output folders, and the temporaries of a killed batch removed.
static tb_status make_dirs(batch *b)
{
    const tb_manifest *m = &b->m;
    char sub[4300];
    tb_status st = mkdir_p(b->outdir);
    if (st == TB_OK) {
        snprintf(sub, sizeof sub, "%s/trials", b->outdir);
        st = mkdir_p(sub);
    }
    bool any_video = false, any_traj = false;
    for (size_t i = 0; i < m->n; i++) {
        any_video |= m->trials[i].is_video;
        any_traj |= m->trials[i].is_video || m->trials[i].calib[0];
    }
    if (st == TB_OK && any_traj) {
        snprintf(sub, sizeof sub, "%s/traj", b->outdir);
        st = mkdir_p(sub);
    }
    if (st == TB_OK && any_video) {
        snprintf(sub, sizeof sub, "%s/overlay", b->outdir);
        st = mkdir_p(sub);
    }
    // A killed batch leaves its temporaries: remove those whose process is
    // gone. Not with --only: such runs share OUTDIR with runs on other hosts
    // (GNU parallel, Slurm), whose PIDs mean nothing here; the aggregating
    // run after them cleans up.
    if (st == TB_OK && !b->o->only) {
        static const char *const TOP[] = {"trials.csv", "summary.csv", "errors.txt", TB_BATCH_TRAJ_MANIFEST, NULL};
        remove_stale_temps(b->outdir, TOP, b->o);
        static const char *const SUBS[] = {"trials", "traj", "overlay"};
        for (size_t i = 0; i < sizeof SUBS / sizeof SUBS[0]; i++) {
            snprintf(sub, sizeof sub, "%s/%s", b->outdir, SUBS[i]);
            remove_stale_temps(sub, NULL, b->o);
        }
    }
    return st;
}

// The reason a manifest row with trial id `id` was skipped, or NULL when no
// skipped row names it (the reasons read "...: trial 'ID' skipped: why").
static const char *skipped_row(const tb_manifest *m, const char *id)
{
    char key[160];
    snprintf(key, sizeof key, "trial '%s' skipped", id);
    for (int i = 0; i < m->nerr; i++)
        if (strstr(m->errors[i], key)) return m->errors[i];
    return NULL;
}

// Trial ids that map to the same result file name cannot both be run; with
// --only, the one trial asked for.
static tb_status select_trials(batch *b)
{
    const tb_manifest *m = &b->m;
    b->clash = calloc(m->n + 1, sizeof *b->clash);
    if (!b->clash) return tb_fail(TB_ERR_NOMEM, "out of memory");
    for (size_t i = 0; i < m->n; i++) {
        char why[600];
        if (!(b->clash[i] = clash_with(m, i, why, sizeof why) >= 0)) continue;
        b->stats->bad_rows++;
        if (!b->o->only) fprintf(stderr, "batch: skipped: %s\n", why);
    }
    b->first = 0;
    b->last = m->n;
    if (!b->o->only) return TB_OK;
    size_t k;
    for (k = 0; k < m->n; k++) if (strcmp(m->trials[k].id, b->o->only) == 0) break;
    char why[600];
    tb_status st = TB_OK;
    if (k == m->n) {
        // A row that names the trial but was skipped (its source missing, a
        // bad value) is another problem than an id the manifest lacks.
        const char *row = skipped_row(m, b->o->only);
        if (row) st = tb_fail(TB_ERR_INPUT, "trial '%s' is in %s but cannot be run: %s", b->o->only, b->manifest, row);
        else st = tb_fail(TB_ERR_INPUT, "no trial '%s' in %s (tailbeat batch %s --list lists them)", b->o->only,
                          b->manifest, b->manifest);
    } else if (b->clash[k] && clash_with(m, k, why, sizeof why) >= 0) st = tb_fail(TB_ERR_INPUT, "%s", why);
    b->first = k;
    b->last = k + 1;
    return st;
}

// Which trials need running: those whose result is missing or out of date.
static tb_status plan(batch *b)
{
    const tb_manifest *m = &b->m;
    b->keys = calloc(m->n + 1, sizeof *b->keys);
    b->todo = calloc(m->n + 1, sizeof *b->todo);
    b->ntodo = 0;
    if (!b->keys || !b->todo) return tb_fail(TB_ERR_NOMEM, "out of memory");
    for (size_t i = b->first; i < b->last; i++) {
        char res_path[4400];
        settings_key(&m->trials[i], b->o, b->keys[i], sizeof b->keys[i]);
        result_path(b->outdir, m->trials[i].id, res_path, sizeof res_path);
        if (b->clash[i]) continue;
        if (!b->o->force && up_to_date(res_path, &m->trials[i], b->keys[i])) {
            b->stats->skipped++;
            progress(b->o, "%s: up to date", m->trials[i].id);
        } else b->todo[b->ntodo++] = (int)i;
    }
    return TB_OK;
}

// Counts a finished worker: a crash (killed by a signal) gets its result row.
static void reap(batch *b, int ti, int wst, int done)
{
    const tb_trial *t = &b->m.trials[ti];
    b->stats->ran++;
    if (WIFSIGNALED(wst)) {
        char why[128];
        snprintf(why, sizeof why, "worker killed by signal %d", WTERMSIG(wst));
        write_crash(t, b->outdir, b->keys[ti], why);
        fprintf(stderr, "batch: %s: FAILED: %s\n", t->id, why);
        b->stats->failed++;
    } else if (WEXITSTATUS(wst) != 0) b->stats->failed++;
    else progress(b->o, "[%d/%d] %s: ok", done, b->ntodo, t->id);
}

// Workers: one forked process per trial, at most `jobs` at a time; --only
// runs in this process (one independent command).
static tb_status run_trials(batch *b)
{
    const tb_batch_opts *o = b->o;
    const tb_manifest *m = &b->m;
    int ntodo = b->ntodo;
    // The video library is loaded here, once, when a trial to run is a video:
    // the workers inherit it (when it cannot be loaded, each video trial fails
    // with the reason and the others run).
    for (int k = 0; k < ntodo; k++)
        if (m->trials[b->todo[k]].is_video) {
            const tb_video_lib *v;
            if (tb_video_lib_load(&v)) tb_clear_error();
            break;
        }
    if (o->jobs == 1 && ntodo == 1 && o->only) {
        const tb_trial *t = &m->trials[b->todo[0]];
        tb_status rs = run_trial(t, b->outdir, o, b->keys[b->todo[0]]);
        b->stats->ran++;
        if (rs) { b->stats->failed++; fprintf(stderr, "batch: %s: FAILED: %s\n", t->id, tb_last_error()); }
        else progress(o, "%s: ok", t->id);
        return TB_OK;
    }
    if (!ntodo) return TB_OK;
    tb_status st = TB_OK;
    pid_t *pids = calloc((size_t)o->jobs, sizeof *pids);
    int *slot_trial = calloc((size_t)o->jobs, sizeof *slot_trial);
    if (!pids || !slot_trial) st = tb_fail(TB_ERR_NOMEM, "out of memory");
    int next = 0, running = 0, done = 0;
    while (st == TB_OK && (next < ntodo || running > 0)) {
        while (next < ntodo && running < o->jobs) {
            int slot = 0;
            while (pids[slot]) slot++;
            const int ti = b->todo[next++];
            fflush(stdout);
            fflush(stderr);
            pid_t pid = fork();
            if (pid < 0) { st = tb_fail(TB_ERR_IO, "fork failed: %s", strerror(errno)); break; }
            if (pid == 0) {
                tb_status rs = run_trial(&m->trials[ti], b->outdir, o, b->keys[ti]);
                if (rs) fprintf(stderr, "batch: %s: FAILED: %s\n", m->trials[ti].id, tb_last_error());
                fflush(stderr);
                _exit(rs ? 1 : 0);
            }
            pids[slot] = pid;
            slot_trial[slot] = ti;
            running++;
        }
        if (running == 0) break;
        int wst;
        pid_t pid = waitpid(-1, &wst, 0);
        if (pid < 0) { if (errno == EINTR) continue; st = tb_fail(TB_ERR_IO, "wait failed: %s", strerror(errno)); break; }
        int slot = 0;
        while (slot < o->jobs && pids[slot] != pid) slot++;
        if (slot == o->jobs) continue;
        pids[slot] = 0;
        running--;
        done++;
        reap(b, slot_trial[slot], wst, done);
    }
    // On an error above, wait for the workers still running.
    for (int k = 0; pids && k < o->jobs; k++) if (pids[k]) waitpid(pids[k], NULL, 0);
    free(pids);
    free(slot_trial);
    return st;
}

// errors.txt: the bad manifest rows and the failed trials (or empty).
static tb_status write_errors(batch *b)
{
    const tb_manifest *m = &b->m;
    char path[4400];
    snprintf(path, sizeof path, "%s/errors.txt", b->outdir);
    tb_outfile ef;
    tb_status st = tb_out_open(&ef, path);
    if (st) return st;
    for (int i = 0; i < m->nerr; i++) fprintf(ef.f, "skipped: %s\n", m->errors[i]);
    for (size_t i = 0; i < m->n; i++) {
        char why[600];
        if (clash_with(m, i, why, sizeof why) >= 0) { fprintf(ef.f, "skipped: %s\n", why); continue; }
        char rp[4400];
        result_path(b->outdir, m->trials[i].id, rp, sizeof rp);
        tb_csv c;
        bool eof = true;
        if (tb_csv_open(&c, rp) == TB_OK) {
            int cs = tb_csv_col(&c, "status"), cm = tb_csv_col(&c, "message");
            if (cs >= 0 && cm >= 0 && tb_csv_next(&c, &eof) == TB_OK && !eof && strcmp(tb_csv_str(&c, cs), "ok"))
                fprintf(ef.f, "failed: %s: %s\n", m->trials[i].id, tb_csv_str(&c, cm));
            tb_csv_close(&c);
        }
        tb_clear_error();
    }
    return tb_out_commit(&ef);
}

tb_status tb_batch_run(const char *manifest, const char *outdir, const tb_batch_opts *opts, tb_batch_stats *stats)
{
    tb_batch_opts def = tb_batch_opts_default();
    const tb_batch_opts *o = opts ? opts : &def;
    tb_batch_stats dummy;
    if (!stats) stats = &dummy;
    memset(stats, 0, sizeof *stats);
    double t0 = now_s();
    if (o->jobs < 1 || o->jobs > 256) return tb_fail(TB_ERR_INPUT, "jobs must be in [1, 256], got %d", o->jobs);
    batch b = {.manifest = manifest, .outdir = outdir, .o = o, .stats = stats};
    tb_status st = tb_manifest_read(manifest, &b.m);
    if (st) return st;
    if (b.m.n == 0 && b.m.nerr == 0) { // a header alone: nothing to run is not a success (wrong file?)
        tb_manifest_free(&b.m);
        return tb_fail(TB_ERR_INPUT, "%s: no trial rows", manifest);
    }
    stats->trials = (int)b.m.n;
    stats->bad_rows = b.m.nerr;
    for (int i = 0; i < b.m.nerr && !o->only; i++) fprintf(stderr, "batch: skipped: %s\n", b.m.errors[i]);
    st = make_dirs(&b);
    if (st == TB_OK) st = select_trials(&b);
    if (st == TB_OK) st = plan(&b);
    if (st == TB_OK) st = run_trials(&b);
    if (st == TB_OK && o->aggregate && !o->only) st = aggregate(&b.m, outdir, stats);
    if (st == TB_OK && !o->only) st = write_errors(&b);
    free(b.keys);
    free(b.todo);
    free(b.clash);
    tb_manifest_free(&b.m);
    stats->seconds = now_s() - t0;
    return st;
}
