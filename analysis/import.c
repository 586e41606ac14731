// Import of the Tan lab trajectories (shared/real/tanlab-koopman): one
// Trajectory CSV per STATES<k>.txt and a Trial manifest.
#include "tailbeat/import.h"

#include <dirent.h>
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "csv.h"
#include "outfile.h"
#include "tailbeat/traj.h"

tb_import_opts tb_import_opts_default(void)
{
    tb_import_opts o;
    memset(&o, 0, sizeof o);
    return o;
}

static bool wanted(const double *v, int n, double x)
{
    if (n == 0) return true;
    for (int i = 0; i < n; i++) if (fabs(v[i] - x) < 1e-9) return true;
    return false;
}

// Reads one STATES file (t, v1, v2, omega, psi, x, y) into a trajectory.
static tb_status read_states(const char *path, double bias, double amp, const char *rel, tb_traj *tr, int *dropped)
{
    tb_csv c;
    tb_status st = tb_csv_open_ws(&c, path, 7);
    if (st) return st;
    unsigned mask = 1u << TB_COL_PSI | 1u << TB_COL_U | 1u << TB_COL_V | 1u << TB_COL_R;
    if ((st = tb_traj_init(tr, mask))) { tb_csv_close(&c); return st; }
    bool eof = false;
    double prev_t = -INFINITY, prev_psi = NAN;
    *dropped = 0;
    while ((st = tb_csv_next(&c, &eof)) == TB_OK && !eof) {
        double v[7];
        for (int k = 0; k < 7 && st == TB_OK; k++) st = tb_csv_num(&c, k, false, &v[k]);
        if (st) break;
        if (!(v[0] > prev_t)) { (*dropped)++; continue; } // repeated time stamps in the source
        // heading unwrapped so that psi is continuous, as the model's state
        if (isfinite(prev_psi)) {
            while (v[4] - prev_psi > M_PI) v[4] -= 2 * M_PI;
            while (v[4] - prev_psi < -M_PI) v[4] += 2 * M_PI;
        }
        prev_psi = v[4];
        prev_t = v[0];
        double row[TB_NCOL];
        for (int k = 0; k < TB_NCOL; k++) row[k] = NAN;
        row[TB_COL_T] = v[0];
        row[TB_COL_U] = v[1];
        row[TB_COL_V] = v[2];
        row[TB_COL_R] = v[3];
        row[TB_COL_PSI] = v[4];
        row[TB_COL_X] = v[5];
        row[TB_COL_Y] = v[6];
        if ((st = tb_traj_push(tr, row))) break;
    }
    tb_csv_close(&c);
    if (st == TB_OK && tr->n < 2) st = tb_fail(TB_ERR_INPUT, "%s: fewer than 2 samples", path);
    if (st == TB_OK) {
        tb_traj_set_meta(tr, "synthetic", "false (measured: Tan lab robotic fish, overhead camera)");
        tb_traj_set_meta(tr, "source", rel);
        tb_traj_set_meta(tr, "origin", "github.com/giorgosmamakoukas/dataDrivenControlOfRoboticFish trainingData, commit c8396194");
        tb_traj_set_meta_num(tr, "bias_deg", bias);
        tb_traj_set_meta_num(tr, "amp_deg", amp);
        tb_traj_set_meta_num(tr, "freq_hz", 1.0);
        tb_traj_set_meta(tr, "phase_deg", ""); // not recorded: unknown, so discover fits it
        // The tail was already beating at the first sample (the robot moves):
        // the model starts there from the measured state.
        tb_traj_set_meta_num(tr, "t_start", tr->col[TB_COL_T][0]);
        tb_traj_set_meta(tr, "note", "tail-beat phase not recorded (left empty: discover fits it per trial, identify fit takes 0); "
                                       "robot body parameters not given by the source");
    }
    if (st) tb_traj_free(tr);
    return st;
}

// realpath() of a folder that may not exist yet: its deepest existing
// ancestor resolved, with the rest appended.
static bool real_future(const char *path, char *out)
{
    char p[PATH_MAX], rest[PATH_MAX] = "";
    snprintf(p, sizeof p, "%s", path);
    for (;;) {
        if (realpath(p, out)) {
            size_t n = strlen(out);
            snprintf(out + n, PATH_MAX - n, "%s", rest);
            return true;
        }
        char *slash = strrchr(p, '/');
        const char *comp = slash ? slash + 1 : p;
        // rest = "/" comp rest
        size_t lc = strlen(comp), lr = strlen(rest);
        if (lc + lr + 2 > sizeof rest) return false;
        memmove(rest + lc + 1, rest, lr + 1);
        rest[0] = '/';
        memcpy(rest + 1, comp, lc);
        if (!slash) { snprintf(p, sizeof p, "."); continue; } // relative: under the working directory
        if (slash == p) { snprintf(p, sizeof p, "/"); continue; }
        *slash = '\0';
    }
}

// The pattern a folder is named for, "Amp<A>Bias<B>" with A and B decimal
// numbers (degrees); false for any other name.
static bool folder_pattern(const char *name, double *amp_deg, double *bias_deg)
{
    if (strncmp(name, "Amp", 3) != 0) return false;
    const char *b = strstr(name + 3, "Bias");
    char num[64];
    size_t n = b ? (size_t)(b - (name + 3)) : 0;
    if (n == 0 || n >= sizeof num) return false;
    memcpy(num, name + 3, n);
    num[n] = '\0';
    return tb_parse_double(num, amp_deg) && isfinite(*amp_deg) && tb_parse_double(b + 4, bias_deg) && isfinite(*bias_deg);
}

static int cmp_str(const void *a, const void *b) { return strcmp(*(char *const *)a, *(char *const *)b); }

// The Amp<A>Bias<B> folders of src (open as d, closed here), sorted by
// name, into *names (the caller frees them); fails when a requested
// amplitude or bias has none.
static tb_status list_folders(DIR *d, const char *src, const tb_import_opts *o, char ***names_out, size_t *nn_out)
{
    char **names = NULL;
    size_t nn = 0;
    struct dirent *e;
    tb_status st = TB_OK;
    while ((e = readdir(d))) {
        double a, b;
        if (!folder_pattern(e->d_name, &a, &b)) continue;
        char **nv = realloc(names, (nn + 1) * sizeof *nv);
        if (!nv || !(nv[nn] = strdup(e->d_name))) { names = nv ? nv : names; st = tb_fail(TB_ERR_NOMEM, "import: out of memory"); break; }
        names = nv;
        nn++;
    }
    closedir(d);
    *names_out = names;
    *nn_out = nn;
    if (st == TB_OK && nn == 0) st = tb_fail(TB_ERR_INPUT, "%s: no Amp<A>Bias<B> folders: not the tanlab-koopman trainingData", src);
    if (names) qsort(names, nn, sizeof *names, cmp_str);
    // A requested amplitude or bias that no folder has (a typo: 51 for 15)
    // would silently import less than asked for.
    for (int w = 0; w < 2 && st == TB_OK; w++) {
        const double *req = w ? o->bias_deg : o->amp_deg;
        int nreq = w ? o->nbias : o->namp;
        for (int i = 0; i < nreq && st == TB_OK; i++) {
            bool found = false;
            for (size_t k = 0; k < nn && !found; k++) {
                double a, b;
                if (folder_pattern(names[k], &a, &b)) found = fabs((w ? b : a) - req[i]) < 1e-9;
            }
            if (!found)
                st = tb_fail(TB_ERR_INPUT, "import: --%s %g: no Amp<A>Bias<B> folder in %s has that %s", w ? "bias" : "amp", req[i],
                             src, w ? "bias" : "amplitude");
        }
    }
    return st;
}

tb_status tb_import_tanlab(const char *dir, const char *manifest, const tb_import_opts *opts, tb_import_stats *stats)
{
    tb_import_opts def = tb_import_opts_default();
    const tb_import_opts *o = opts ? opts : &def;
    tb_import_stats s;
    memset(&s, 0, sizeof s);
    s.min_duration_s = INFINITY;
    s.max_duration_s = -INFINITY;
    char src[PATH_MAX], tmp[PATH_MAX + 32];
    snprintf(tmp, sizeof tmp, "%s/trainingData", dir);
    struct stat sb;
    const char *root = stat(tmp, &sb) == 0 && S_ISDIR(sb.st_mode) ? tmp : dir;
    if (!realpath(root, src)) return tb_fail(TB_ERR_IO, "%s: %s", root, strerror(errno));
    // Output folder: the manifest's, never inside the source.
    char mdir[PATH_MAX], mreal[PATH_MAX];
    snprintf(mdir, sizeof mdir, "%s", manifest);
    char *slash = strrchr(mdir, '/');
    if (slash) *slash = '\0';
    else snprintf(mdir, sizeof mdir, ".");
    if (!real_future(mdir, mreal)) return tb_fail(TB_ERR_IO, "%s: %s", mdir, strerror(errno));
    char srcparent[PATH_MAX];
    snprintf(srcparent, sizeof srcparent, "%s", src);
    if ((slash = strrchr(srcparent, '/'))) *slash = '\0'; // the dataset folder (README beside trainingData)
    size_t ls = strlen(srcparent);
    if (strncmp(mreal, srcparent, ls) == 0 && (mreal[ls] == '/' || mreal[ls] == '\0'))
        return tb_fail(TB_ERR_INPUT, "import: output folder %s is inside the source data %s: write elsewhere", mreal, srcparent);
    if (mkdir(mdir, 0777) != 0 && errno != EEXIST) return tb_fail(TB_ERR_IO, "%s: cannot create: %s", mdir, strerror(errno));
    char tdir[PATH_MAX + 16];
    snprintf(tdir, sizeof tdir, "%s/traj", mdir);
    if (mkdir(tdir, 0777) != 0 && errno != EEXIST) return tb_fail(TB_ERR_IO, "%s: cannot create: %s", tdir, strerror(errno));
    DIR *d = opendir(src);
    if (!d) return tb_fail(TB_ERR_IO, "%s: %s", src, strerror(errno));
    char **names = NULL;
    size_t nn = 0;
    tb_status st = list_folders(d, src, o, &names, &nn);
    tb_outfile mf;
    memset(&mf, 0, sizeof mf); // closed unless opened below: the cleanup tests mf.f
    if (st == TB_OK) st = tb_out_open(&mf, manifest);
    if (st == TB_OK) {
        fprintf(mf.f, "# synthetic: false\n# source: %s (Tan lab robotic fish; see its README)\n", src);
        // Not the paper's robot (it swims about 4 times faster): discover identifies its mass ratios.
        fprintf(mf.f, "# robot: unknown (masses, added masses and inertia not given by the source)\n");
        fprintf(mf.f, "trial,bias_deg,amp_deg,freq_hz,phase_deg,t_start,source,group,kind\n");
    }
    double sum_dur = 0, sum_speed = 0;
    for (size_t i = 0; i < nn && st == TB_OK; i++) {
        double a, b;
        folder_pattern(names[i], &a, &b); // names holds only folders it accepted
        if (!wanted(o->amp_deg, o->namp, a) || !wanted(o->bias_deg, o->nbias, b)) continue;
        s.folders++;
        for (int k = 1; k <= 9 && st == TB_OK; k++) {
            char path[PATH_MAX + 64], rel[300], out[PATH_MAX + 300], id[128];
            snprintf(path, sizeof path, "%s/%s/STATES%d.txt", src, names[i], k);
            if (stat(path, &sb) != 0) continue;
            snprintf(rel, sizeof rel, "trainingData/%s/STATES%d.txt", names[i], k);
            snprintf(id, sizeof id, "a%g_b%g_%d", a, b, k);
            tb_traj tr;
            int dropped = 0;
            if (read_states(path, b, a, rel, &tr, &dropped)) {
                fprintf(stderr, "import: skipped %s: %s\n", path, tb_last_error());
                s.skipped++;
                continue;
            }
            if (dropped) {
                char note[96];
                snprintf(note, sizeof note, "%d samples with repeated time stamps dropped", dropped);
                tb_traj_set_meta(&tr, "import_note", note);
            }
            snprintf(out, sizeof out, "%s/%s.csv", tdir, id);
            st = tb_traj_save(out, &tr);
            const double *T = tr.col[TB_COL_T], *P = tr.col[TB_COL_PSI], *X = tr.col[TB_COL_X], *Y = tr.col[TB_COL_Y];
            double dur = T[tr.n - 1] - T[0], rev = fabs(P[tr.n - 1] - P[0]) / (2 * M_PI), len = 0;
            for (size_t j = 1; j < tr.n; j++) len += hypot(X[j] - X[j - 1], Y[j] - Y[j - 1]);
            sum_dur += dur;
            sum_speed += dur > 0 ? len / dur : 0;
            if (dur < s.min_duration_s) s.min_duration_s = dur;
            if (dur > s.max_duration_s) s.max_duration_s = dur;
            if (b != 0) {
                s.turning++;
                if (rev >= 1) s.full_revolution++;
                if (rev > s.max_revolutions) s.max_revolutions = rev;
            }
            s.trials++;
            if (st == TB_OK)
                fprintf(mf.f, "%s,%g,%g,1,,%.9g,traj/%s.csv,a%g_b%g,%s\n", id, b, a, T[0], id, a, b, b == 0 ? "forward" : "turn");
            tb_traj_free(&tr);
        }
    }
    if (st == TB_OK && s.trials == 0) st = tb_fail(TB_ERR_INPUT, "%s: no trajectory matched", src);
    if (st == TB_OK) st = tb_out_commit(&mf);
    else if (mf.f) tb_out_abort(&mf);
    for (size_t i = 0; i < nn; i++) free(names[i]);
    free(names);
    if (s.trials) {
        s.mean_duration_s = sum_dur / s.trials;
        s.mean_speed_mps = sum_speed / s.trials;
    }
    if (stats) *stats = s;
    return st;
}

void tb_import_explain(const tb_import_stats *s, char *out, size_t cap)
{
    snprintf(out, cap,
             "%d trials from %d patterns; durations %.1f-%.1f s (mean %.1f s); mean speed %.3f m/s.\n"
             "%d of %d turning trials turn through a full revolution (largest heading change %.2f turns).\n"
             "Cannot be identified: the steady turning radius and period of Sec 3.2 (%s), hence not the\n"
             "paper's per-bias table or the adaptation law (29)-(30) from steady turning; the robot's mass, added\n"
             "masses and inertia (not given by the source: coefficients are identified relative to the assumed\n"
             "Table 1 body, since scaling every mass and every coefficient together leaves the motion unchanged);\n"
             "the tail-beat phase (not recorded: left empty in the files; discover fits it per trial, identify\n"
             "fit takes 0).\n"
             "Can be identified: drag, lift and moment coefficients (C_D, C_Lbeta, K_D, or a bias-dependent law)\n"
             "from whole-trajectory fits of the transient from the measured initial state (tailbeat identify fit\n"
             "MANIFEST --params ...), with standard errors that show how well each is determined.\n",
             s->trials, s->folders, s->min_duration_s, s->max_duration_s, s->mean_duration_s, s->mean_speed_mps,
             s->full_revolution, s->turning, s->max_revolutions,
             s->full_revolution == 0 ? "no trial completes one revolution: steady turning is never reached"
                                     : "only the trials completing a revolution give a radius");
}
