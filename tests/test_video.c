// Video: the tracker, the calibration and the renderer, end to end through
// the real binary (render a video, calibrate, track, compare with the truth),
// the real mouse video against two published trackers, and bad input.
#include <sys/stat.h>

#include "csv.h"
#include "cv_bridge.h"

// Runs the binary with arguments, output to a log in the test directory;
// returns the exit status.
#define VID_RUN(...) tb_test_sh("%s " __VA_ARGS__)

static const char *vid_dir(void) { return tb_test_tmpdir(); }

static long vid_file_size(const char *path)
{
    struct stat sb;
    return stat(path, &sb) == 0 ? (long)sb.st_size : -1;
}

// Reads a whole small file into buf (NUL-terminated).
static void vid_slurp(const char *path, char *buf, size_t cap)
{
    buf[0] = '\0';
    FILE *f = fopen(path, "rb");
    if (!f) return;
    size_t n = fread(buf, 1, cap - 1, f);
    buf[n] = '\0';
    fclose(f);
}

// Truth CSV of tailbeat render: per frame exact LED pixel / pool position,
// occlusion and the ghost (reflection) position.
typedef struct vid_truth {
    size_t n;
    double *t, *x, *y, *px, *py, *gx, *gy;
    int *occluded;
} vid_truth;

static void vid_truth_free(vid_truth *v)
{
    free(v->t); free(v->x); free(v->y); free(v->px); free(v->py); free(v->gx); free(v->gy); free(v->occluded);
    memset(v, 0, sizeof *v);
}

static int vid_truth_read(const char *path, vid_truth *v)
{
    memset(v, 0, sizeof *v);
    tb_csv c;
    if (tb_csv_open(&c, path)) return 1;
    const char *names[7] = {"t", "x", "y", "px", "py", "ghost_px", "ghost_py"};
    int idx[7], io = tb_csv_col(&c, "occluded");
    for (int k = 0; k < 7; k++) idx[k] = tb_csv_col(&c, names[k]);
    size_t cap = 4096;
    double **cols[7] = {&v->t, &v->x, &v->y, &v->px, &v->py, &v->gx, &v->gy};
    for (int k = 0; k < 7; k++) *cols[k] = malloc(sizeof(double) * cap);
    v->occluded = malloc(sizeof(int) * cap);
    bool eof = false;
    int bad = io < 0 || !tb_csv_meta(&c, "synthetic");
    while (!bad && tb_csv_next(&c, &eof) == TB_OK && !eof) {
        if (v->n == cap) {
            cap *= 2;
            for (int k = 0; k < 7; k++) *cols[k] = realloc(*cols[k], sizeof(double) * cap);
            v->occluded = realloc(v->occluded, sizeof(int) * cap);
        }
        for (int k = 0; k < 7; k++) if (idx[k] < 0 || tb_csv_num(&c, idx[k], true, &(*cols[k])[v->n])) bad = 1;
        double o;
        if (tb_csv_num(&c, io, false, &o)) bad = 1;
        v->occluded[v->n] = o > 0.5;
        v->n++;
    }
    tb_csv_close(&c);
    return bad;
}

// A tracked CSV read column by column (tb_traj_read turns a row without x, y
// into a missing one, and uncalibrated tracks have no x, y).
typedef struct vid_track {
    size_t n;
    double *t, *x, *y, *px, *py, *ok;
} vid_track;

static void vid_track_free(vid_track *v)
{
    free(v->t); free(v->x); free(v->y); free(v->px); free(v->py); free(v->ok);
    memset(v, 0, sizeof *v);
}

static int vid_track_read(const char *path, vid_track *v)
{
    memset(v, 0, sizeof *v);
    tb_csv c;
    if (tb_csv_open(&c, path)) { fprintf(stderr, "  %s\n", tb_last_error()); return 1; }
    const char *names[6] = {"t", "x", "y", "px", "py", "ok"};
    double **cols[6] = {&v->t, &v->x, &v->y, &v->px, &v->py, &v->ok};
    int idx[6], bad = 0;
    size_t cap = 1024;
    for (int k = 0; k < 6; k++) {
        idx[k] = tb_csv_col(&c, names[k]);
        bad |= idx[k] < 0;
        *cols[k] = malloc(sizeof(double) * cap);
    }
    bool eof = false;
    while (!bad && tb_csv_next(&c, &eof) == TB_OK && !eof) {
        if (v->n == cap) {
            cap *= 2;
            for (int k = 0; k < 6; k++) *cols[k] = realloc(*cols[k], sizeof(double) * cap);
        }
        for (int k = 0; k < 6; k++) if (tb_csv_num(&c, idx[k], k != 0, &(*cols[k])[v->n])) bad = 1;
        v->n++;
    }
    tb_csv_close(&c);
    return bad;
}

// Renders the standard synthetic test clip of a trajectory made with
// `tailbeat sim SIMARGS`, a checkerboard clip from the same camera, and a
// calibration from both (intrinsics + the 8 surveyed marks). Files in dir:
// sim.csv, pool.mp4, truth.csv, survey.csv, board.mp4, calib.ini.
static int vid_make_scene(const char *dir, const char *simargs)
{
    const char *b = tb_test_bin();
    if (VID_RUN("sim %s -o %s/sim.csv", b, simargs, dir)) return 1;
    if (VID_RUN("render %s/sim.csv -o %s/pool.mp4 --truth %s/truth.csv --survey %s/survey.csv", b, dir, dir, dir, dir)) return 1;
    if (VID_RUN("render --checkerboard -o %s/board.mp4", b, dir)) return 1;
    if (VID_RUN("calib --checkerboard %s/board.mp4 --points %s/survey.csv -o %s/calib.ini 2>%s/calib.log", b, dir, dir, dir, dir))
        return 1;
    return 0;
}

// Default impairments, 640x480, 30 fps, the 1.75 m pool filling the frame:
// calibrated RMS error against the truth <= 2 mm, no frame on the reflection,
// occluded frames missing.
static int test_slow_video_synthetic_accuracy(void)
{
    const char *d = vid_dir(), *b = tb_test_bin();
    // Start away from the pool centre: the ghost mirrors the LED through the
    // image centre, so there the two would be one blob.
    CHECK(vid_make_scene(d, "--bias-deg 30 --amp-deg 20 --freq-hz 1.1 --t-end 14 --from 0.35,-0.25,0.6,0,0,0") == 0);
    CHECK(VID_RUN("track %s/pool.mp4 --calib %s/calib.ini -o %s/track.csv --quiet", b, d, d, d) == 0);
    char path[1024];
    snprintf(path, sizeof path, "%s/track.csv", d);
    tb_traj tr;
    CHECK_OK(tb_traj_read(path, &tr));
    snprintf(path, sizeof path, "%s/truth.csv", d);
    vid_truth tu;
    int rc = vid_truth_read(path, &tu);
    CHECK(rc == 0);
    CHECK(tr.n == tu.n);
    size_t visible = 0, found = 0, occluded = 0, on_ghost = 0, far = 0;
    double ss = 0, worst_px = 0;
    for (size_t i = 0; i < tr.n; i++) {
        CHECK_NEAR(tr.col[TB_COL_T][i], tu.t[i], 1e-3); // presentation times
        int ok = tr.col[TB_COL_OK][i] > 0.5;
        if (tu.occluded[i]) {
            occluded++;
            if (ok) fprintf(stderr, "  frame %zu is occluded but has a fix\n", i);
            CHECK(!ok);
            CHECK(isnan(tr.col[TB_COL_X][i]));
            continue;
        }
        visible++;
        if (!ok) continue;
        found++;
        double e_px = hypot(tr.col[TB_COL_PX][i] - tu.px[i], tr.col[TB_COL_PY][i] - tu.py[i]);
        double e_ghost = hypot(tr.col[TB_COL_PX][i] - tu.gx[i], tr.col[TB_COL_PY][i] - tu.gy[i]);
        if (e_ghost < e_px) on_ghost++;
        if (e_px > 2) far++;
        if (e_px > worst_px) worst_px = e_px;
        double e = hypot(tr.col[TB_COL_X][i] - tu.x[i], tr.col[TB_COL_Y][i] - tu.y[i]);
        ss += e * e;
    }
    double rms_mm = 1e3 * sqrt(ss / (double)found);
    fprintf(stderr, "  %zu frames: %zu visible, %zu found, %zu occluded; RMS %.2f mm, worst %.2f px\n", tr.n, visible, found,
            occluded, rms_mm, worst_px);
    CHECK(occluded > 0);          // the clip does exercise occlusions
    CHECK(on_ghost == 0);
    CHECK(far == 0);
    CHECK(found >= visible - visible / 100);
    CHECK(rms_mm <= 2.0);
    tb_traj_free(&tr);
    vid_truth_free(&tu);
    return 0;
}

// Radius and period from `tailbeat orbit` on the tracked trajectory of a
// rendered steady turn, within 1 % of the pattern's steady state.
static int test_slow_video_orbit_of_rendered_turn(void)
{
    if (tb_test_san()) SKIP("a 50 s video: under the sanitizers the short clip renders and tracks, and the orbit tests fit; the normal build runs this one");
    const char *d = vid_dir(), *b = tb_test_bin();
    if (tb_test_sh("%s orbit --help >/dev/null 2>&1", b) != 0) SKIP("tailbeat orbit is not in this build (orbit branch not merged)");
    char js[4096];
    CHECK(tb_test_capture(js, sizeof js, "%s steady --bias-deg 40 --amp-deg 25 --freq-hz 1.3 --json", b) == 0);
    double r0 = tb_test_json_num(js, "radius_m"), p0 = tb_test_json_num(js, "period_s");
    CHECK(vid_make_scene(d, "--bias-deg 40 --amp-deg 25 --freq-hz 1.3 --t-end 50 --from 0.3,-0.25,0.6,0,0,0") == 0);
    CHECK(VID_RUN("track %s/pool.mp4 --calib %s/calib.ini -o %s/track.csv --quiet", b, d, d, d) == 0);
    // The tracked file carries no pattern metadata: give the tail-beat frequency.
    CHECK(tb_test_capture(js, sizeof js, "%s orbit %s/track.csv --freq-hz 1.3 --json", b, d) == 0);
    double r = tb_test_json_num(js, "radius_m"), p = tb_test_json_num(js, "period_s");
    fprintf(stderr, "  steady radius %.4f m period %.3f s; tracked video: radius %.4f m period %.3f s\n", r0, p0, r, p);
    CHECK_NEAR(r, r0, 0.01 * r0);
    CHECK_NEAR(p, p0, 0.01 * p0);
    return 0;
}

// The real mouse video: >= 99 % detected; median distance to Tracktor and to
// idtracker.ai <= 3 px, 95th percentile <= 8 px.
static int vid_cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

static int test_slow_video_mouse_against_published(void)
{
    const char *sh = tb_test_shared();
    if (!sh) SKIP("shared/ folder absent: no real mouse video");
    char video[1100], ref1[1100], ref2[1100];
    snprintf(video, sizeof video, "%s/real/tracktor-mouse/mouse_video.mp4", sh);
    snprintf(ref1, sizeof ref1, "%s/real/tracktor-mouse/mouse_video_tracked.csv", sh);
    snprintf(ref2, sizeof ref2, "%s/real/tracktor-mouse/mouse_video_idtracked.txt", sh);
    if (vid_file_size(video) <= 0) SKIP("shared/real/tracktor-mouse/mouse_video.mp4 absent");
    const char *d = vid_dir();
    CHECK(tb_test_sh("%s track '%s' --dark-target -o %s/mouse.csv --quiet", tb_test_bin(), video, d) == 0);
    char path[1024];
    snprintf(path, sizeof path, "%s/mouse.csv", d);
    vid_track tr;
    int rc = vid_track_read(path, &tr);
    CHECK(rc == 0);
    size_t det = 0;
    for (size_t i = 0; i < tr.n; i++) det += tr.ok[i] > 0.5;
    fprintf(stderr, "  %zu frames, %zu detected (%.2f %%)\n", tr.n, det, 100.0 * (double)det / (double)tr.n);
    CHECK(tr.n == 10000);
    CHECK(det >= tr.n * 99 / 100);
    double *dist = malloc(sizeof(double) * tr.n);
    CHECK(dist != NULL);
    for (int which = 0; which < 2; which++) {
        size_t m = 0;
        FILE *f = fopen(which == 0 ? ref1 : ref2, "r");
        CHECK(f != NULL);
        char line[512];
        long row = -1;
        while (fgets(line, sizeof line, f)) {
            double fx, fy, frame;
            long i;
            if (which == 0) { // Tracktor: ",frame,pos_x,pos_y", frame 1-based
                long idx;
                if (sscanf(line, "%ld,%lf,%lf,%lf", &idx, &frame, &fx, &fy) != 4) continue;
                i = (long)frame - 1;
            } else {          // idtracker.ai: "X Y ProbId", one row per frame from 0, NaN when missing
                if (row++ < 0) continue; // header
                char a[64], bb[64];
                if (sscanf(line, "%63s %63s", a, bb) != 2 || !tb_parse_double(a, &fx) || !tb_parse_double(bb, &fy) ||
                    isnan(fx))
                    continue;
                i = row - 1;
            }
            if (i < 0 || (size_t)i >= tr.n || tr.ok[i] < 0.5) continue;
            dist[m++] = hypot(tr.px[i] - fx, tr.py[i] - fy);
        }
        fclose(f);
        CHECK(m > tr.n * 9 / 10);
        qsort(dist, m, sizeof(double), vid_cmp_double);
        double med = dist[m / 2], p95 = dist[(size_t)(0.95 * (double)m)];
        fprintf(stderr, "  vs %s: %zu frames, median %.2f px, 95th percentile %.2f px\n", which ? "idtracker.ai" : "Tracktor", m,
                med, p95);
        if (med > 3 || p95 > 8) { free(dist); vid_track_free(&tr); }
        CHECK(med <= 3);
        CHECK(p95 <= 8);
    }
    free(dist);
    vid_track_free(&tr);
    return 0;
}

// Checkerboard calibration recovers the renderer's focal length within 1 %
// and its distortion coefficient within 10 %.
static int test_slow_video_checkerboard_recovers_camera(void)
{
    const char *d = vid_dir(), *b = tb_test_bin();
    // A different camera from the default, so nothing is tuned to one model.
    CHECK(VID_RUN("render --checkerboard --focal-px 580 --k1 -0.18 --k2 0 --frames 50 -o %s/board.mp4", b, d) == 0);
    CHECK(VID_RUN("calib --checkerboard %s/board.mp4 -o %s/cam.ini --json > %s/cam.json", b, d, d, d) == 0);
    char js[4096], path[1024];
    snprintf(path, sizeof path, "%s/cam.json", d);
    vid_slurp(path, js, sizeof js);
    double fx = tb_test_json_num(js, "fx"), fy = tb_test_json_num(js, "fy"), k1 = tb_test_json_num(js, "k1");
    fprintf(stderr, "  fx %.2f fy %.2f (580), k1 %.4f (-0.18)\n", fx, fy, k1);
    CHECK_NEAR(fx, 580, 5.8);
    CHECK_NEAR(fy, 580, 5.8);
    CHECK_NEAR(k1, -0.18, 0.018);
    // The file loads back as a camera-only calibration.
    snprintf(path, sizeof path, "%s/cam.ini", d);
    tb_calib *c = NULL;
    CHECK_OK(tb_calib_load(path, &c));
    tb_camera cam;
    CHECK(tb_calib_camera(c, &cam));
    CHECK(!tb_calib_has_pool(c));
    CHECK_NEAR(cam.fx, fx, 1e-6 * fx);
    tb_calib_destroy(c);
    return 0;
}

// Rim calibration on an ideal camera (no tilt, no distortion): the circle
// gives the pool scale, and positions within a few mm.
static int test_video_rim_circle_calibration(void)
{
    const char *d = vid_dir(), *b = tb_test_bin();
    CHECK(VID_RUN("sim --bias-deg 30 --amp-deg 20 --freq-hz 1.1 --t-end 3 --from 0.2,0.1,0,0,0,0 -o %s/sim.csv", b, d) == 0);
    CHECK(VID_RUN("render %s/sim.csv --ideal --noise 2 -o %s/pool.mp4 --truth %s/truth.csv", b, d, d, d) == 0);
    CHECK(VID_RUN("calib --rim %s/pool.mp4 -o %s/rim.ini --json > %s/rim.json", b, d, d, d) == 0);
    char js[4096], path[1024];
    snprintf(path, sizeof path, "%s/rim.json", d);
    vid_slurp(path, js, sizeof js);
    // Ideal camera: 630 px focal length, 2.5 m above the water.
    double scale = tb_test_json_num(js, "scale_px_per_m");
    fprintf(stderr, "  rim: %.2f px/m (expected %.2f), RMS %.3f px\n", scale, 630 / 2.5, tb_test_json_num(js, "rms_px"));
    CHECK_NEAR(scale, 630 / 2.5, 0.003 * 630 / 2.5);
    CHECK(tb_test_json_num(js, "rms_px") < 0.5);
    tb_calib *c = NULL;
    snprintf(path, sizeof path, "%s/rim.ini", d);
    CHECK_OK(tb_calib_load(path, &c));
    const double *roi;
    CHECK(tb_calib_roi(c, &roi) >= 36); // the rim is stored as the tracker's ROI
    double x, y, px, py;
    tb_calib_to_pool(c, 320, 240, &x, &y); // image centre = pool centre
    CHECK_NEAR(x, 0, 0.003);
    CHECK_NEAR(y, 0, 0.003);
    tb_calib_to_pool(c, 320 + 0.5 * 630 / 2.5, 240, &x, &y); // 0.5 m along +x
    CHECK_NEAR(x, 0.5, 0.004);
    CHECK_NEAR(y, 0, 0.003);
    tb_calib_to_image(c, 0.5, -0.3, &px, &py);
    tb_calib_to_pool(c, px, py, &x, &y);
    CHECK_NEAR(x, 0.5, 1e-9);
    CHECK_NEAR(y, -0.3, 1e-9);
    tb_calib_destroy(c);
    // The ellipse fit agrees on an untilted camera.
    CHECK(VID_RUN("calib --rim %s/pool.mp4 --ellipse -o %s/ell.ini --json > %s/ell.json", b, d, d, d) == 0);
    snprintf(path, sizeof path, "%s/ell.json", d);
    vid_slurp(path, js, sizeof js);
    CHECK(strstr(js, "\"ellipse\"") != NULL);
    CHECK_NEAR(tb_test_json_num(js, "scale_px_per_m"), scale, 0.002 * scale);
    return 0;
}

// Timestamps are the presentation times (also at another frame rate), the
// truth is labelled synthetic with its parameters, and the tracker finds the
// LED on a short uncalibrated clip (x, y empty, px, py set).
static int test_video_render_and_track_short_clip(void)
{
    const char *d = vid_dir(), *b = tb_test_bin();
    CHECK(VID_RUN("sim --bias-deg 30 --amp-deg 20 --freq-hz 1.1 --t-end 2 --from 0.3,-0.2,0.5,0.12,0,0 -o %s/sim.csv", b, d) == 0);
    CHECK(VID_RUN("render %s/sim.csv --fps 25 --led-color red --occlusion-rate-hz 0 -o %s/pool.mp4 --truth %s/truth.csv", b, d,
                  d, d) == 0);
    char path[1024], txt[8192];
    snprintf(path, sizeof path, "%s/truth.csv", d);
    vid_slurp(path, txt, sizeof txt);
    CHECK(strstr(txt, "# synthetic: true") != NULL);
    CHECK(strstr(txt, "# render_k1: -0.12") != NULL);
    CHECK(strstr(txt, "# render_led_bgr: 0 0 255") != NULL);
    CHECK(VID_RUN("track %s/pool.mp4 -o %s/track.csv --overlay %s/overlay.png --quiet", b, d, d, d) == 0);
    snprintf(path, sizeof path, "%s/overlay.png", d);
    CHECK(vid_file_size(path) > 1000);
    snprintf(path, sizeof path, "%s/track.csv", d);
    vid_track tr;
    int rc = vid_track_read(path, &tr);
    CHECK(rc == 0);
    vid_truth tu;
    snprintf(path, sizeof path, "%s/truth.csv", d);
    rc = vid_truth_read(path, &tu);
    CHECK(rc == 0);
    CHECK(tr.n == 51 && tu.n == 51);
    for (size_t i = 0; i < tr.n; i++) {
        CHECK_NEAR(tr.t[i], i / 25.0, 1e-3);
        CHECK(tr.ok[i] > 0.5);
        CHECK(isnan(tr.x[i]));
        CHECK_NEAR(tr.px[i], tu.px[i], 1.5);
        CHECK_NEAR(tr.py[i], tu.py[i], 1.5);
    }
    vid_track_free(&tr);
    // Every tracker option is accepted and still finds the LED; a polygon ROI
    // that excludes the LED finds nothing.
    CHECK(VID_RUN("track %s/pool.mp4 --bg-samples 15 --threshold 30 --max-speed 300 --min-area 3 --lost-after 0.2 "
                  "--roi full -o %s/opt.csv --quiet", b, d, d) == 0);
    snprintf(path, sizeof path, "%s/opt.csv", d);
    rc = vid_track_read(path, &tr);
    CHECK(rc == 0);
    for (size_t i = 0; i < tr.n; i++) CHECK(tr.ok[i] > 0.5 && fabs(tr.px[i] - tu.px[i]) < 1.5);
    vid_track_free(&tr);
    vid_truth_free(&tu);
    CHECK(VID_RUN("track %s/pool.mp4 --roi 10,10,100,10,100,100 -o %s/roi.csv --quiet 2>/dev/null", b, d, d) == 1);
    // A polygon far larger than the frame is the whole frame (its vertices
    // once overflowed the conversion to int and left an empty region).
    CHECK(VID_RUN("track %s/pool.mp4 --roi -1e12,-1e12,1e12,-1e12,1e12,1e12,-1e12,1e12 -o %s/big.csv --quiet", b, d, d) == 0);
    // --mog2 and an overlay video work on the same clip.
    CHECK(VID_RUN("track %s/pool.mp4 --mog2 -o %s/mog.csv --overlay %s/overlay.mp4 --quiet", b, d, d, d) == 0);
    snprintf(path, sizeof path, "%s/overlay.mp4", d);
    CHECK(vid_file_size(path) > 1000);
    return 0;
}

// The reader's grey frames have the grey levels of the decoded colour frame
// (luma stretched from video range, checked against BGR -> grey of the same
// frames, within swscale's rounding), and its timestamps are the presentation times of a variable-rate
// video with B-frames, to the last frame drained from the decoder.
static int test_video_reader_grey_levels_and_times(void)
{
    const char *d = vid_dir(), *b = tb_test_bin();
    CHECK(VID_RUN("sim --bias-deg 30 --amp-deg 20 --freq-hz 1.1 --t-end 2 --from 0.3,-0.2,0.5,0.12,0,0 -o %s/sim.csv", b, d) == 0);
    CHECK(VID_RUN("render %s/sim.csv --occlusion-rate-hz 0 -o %s/pool.mp4", b, d, d) == 0);
    // Frames 20 on are shown half a second late (15 frame times at 30/s).
    CHECK(tb_test_sh("ffmpeg -v error -i %s/pool.mp4 -vf \"setpts=(N+15*gte(N\\,20))/(30*TB)\" -fps_mode passthrough "
                     "-c:v libx264 -bf 2 -pix_fmt yuv420p -y %s/vfr.mp4",
                     d, d) == 0);
    char path[1024];
    snprintf(path, sizeof path, "%s/vfr.mp4", d);
    tb_cv_reader *rg = NULL, *rc = NULL;
    CHECK(tb_cv_reader_open(path, &rg) == TB_OK);
    CHECK(tb_cv_reader_open(path, &rc) == TB_OK);
    int w, h;
    tb_cv_reader_info(rg, &w, &h, NULL, NULL);
    tb_cv_image *grey = NULL, *bgr = NULL, *ref = NULL;
    CHECK(tb_cv_image_create(w, h, 1, TB_CV_U8, &grey) == TB_OK);
    CHECK(tb_cv_image_create(w, h, 3, TB_CV_U8, &bgr) == TB_OK);
    CHECK(tb_cv_image_create(w, h, 1, TB_CV_U8, &ref) == TB_OK);
    long n = 0;
    double sum_abs = 0, sum_signed = 0, count = 0;
    for (;;) {
        bool eg = false, ec = false;
        double tg = NAN, tc = NAN;
        CHECK(tb_cv_reader_read(rg, grey, &tg, &eg) == TB_OK);
        CHECK(tb_cv_reader_read(rc, bgr, &tc, &ec) == TB_OK);
        CHECK(eg == ec);
        if (eg) break;
        double want = (double)(n + (n >= 20 ? 15 : 0)) / 30;
        CHECK_NEAR(tg, want, 1e-3);
        CHECK_NEAR(tc, want, 1e-3);
        CHECK(tb_cv_image_convert(bgr, ref) == TB_OK);
        size_t sg, sr;
        const unsigned char *pg = tb_cv_image_cdata(grey, &sg), *pr = tb_cv_image_cdata(ref, &sr);
        for (int y = 0; y < h; y += 3)
            for (int x = 0; x < w; x += 3) {
                double e = (double)pg[(size_t)y * sg + (size_t)x] - (double)pr[(size_t)y * sr + (size_t)x];
                sum_abs += fabs(e);
                sum_signed += e;
                count++;
            }
        n++;
    }
    fprintf(stderr, "  %ld frames; grey - BGR->grey: mean %.3f, mean |.| %.3f levels\n", n, sum_signed / count,
            sum_abs / count);
    CHECK(n == 61);
    // swscale's BGR conversion rounds down (Y = 40 gives 27, not 27.95), so
    // the luma path reads about a level brighter; without the stretch from
    // video range the dark pool would differ by some 15 levels.
    CHECK(fabs(sum_signed / count) < 2.5);
    CHECK(sum_abs / count < 2.5);
    tb_cv_image_destroy(grey);
    tb_cv_image_destroy(bgr);
    tb_cv_image_destroy(ref);
    tb_cv_reader_destroy(rg);
    tb_cv_reader_destroy(rc);
    // The tracker writes the same times.
    CHECK(VID_RUN("track %s/vfr.mp4 -o %s/vfr.csv --quiet 2>/dev/null", b, d, d) == 0);
    vid_track tr;
    snprintf(path, sizeof path, "%s/vfr.csv", d);
    CHECK(vid_track_read(path, &tr) == 0);
    CHECK(tr.n == 61);
    for (size_t i = 0; i < tr.n; i++) CHECK_NEAR(tr.t[i], (double)(i + (i >= 20 ? 15 : 0)) / 30, 1e-3);
    vid_track_free(&tr);
    // A raw H.264 stream has no timestamps: the nominal rate from 0, said so.
    CHECK(tb_test_sh("ffmpeg -v error -i %s/pool.mp4 -c copy -f h264 -y %s/raw.h264", d, d) == 0);
    CHECK(VID_RUN("track %s/raw.h264 -o %s/raw.csv --quiet", b, d, d) == 0);
    snprintf(path, sizeof path, "%s/raw.csv", d);
    CHECK(vid_track_read(path, &tr) == 0);
    CHECK(tr.n == 61);
    for (size_t i = 0; i < tr.n; i++) CHECK_NEAR(tr.t[i], i / 30.0, 1e-6);
    vid_track_free(&tr);
    char txt[4096];
    vid_slurp(path, txt, sizeof txt);
    CHECK(strstr(txt, "# timestamps: 61 frames had no presentation time") != NULL);
    return 0;
}

// Pixel formats and codecs other than 8-bit 4:2:0 H.264 (10-bit, full-range
// MJPEG, raw BGR, PNG, 4:4:4, grey, MPEG-4 part 2) give the same track as the
// original clip, with the same times.
static int test_video_reader_pixel_formats(void)
{
    const char *d = vid_dir(), *b = tb_test_bin();
    CHECK(VID_RUN("sim --bias-deg 30 --amp-deg 20 --freq-hz 1.1 --t-end 1.5 --from 0.3,-0.2,0.5,0.12,0,0 -o %s/sim.csv", b, d) == 0);
    CHECK(VID_RUN("render %s/sim.csv --occlusion-rate-hz 0 -o %s/pool.mp4", b, d, d) == 0);
    CHECK(VID_RUN("track %s/pool.mp4 -o %s/ref.csv --quiet", b, d, d) == 0);
    char path[1024];
    snprintf(path, sizeof path, "%s/ref.csv", d);
    vid_track ref;
    CHECK(vid_track_read(path, &ref) == 0);
    CHECK(ref.n == 46);
    static const char *const specs[][2] = {
        {"-c:v libx264 -pix_fmt yuv420p10le", "x10.mp4"}, {"-c:v mjpeg -pix_fmt yuvj420p", "mj.avi"},
        {"-c:v rawvideo -pix_fmt bgr24", "raw.avi"},       {"-c:v png", "png.mov"},
        {"-c:v libx264 -pix_fmt yuv444p", "y444.mp4"},      {"-c:v libx264 -pix_fmt gray", "grey.mp4"},
        {"-c:v mpeg4 -q:v 2", "m4.mp4"},
    };
    // Under the sanitizers the first three (the three conversion paths: a
    // luma plane to stretch, a full-range one, BGR through swscale) suffice.
    const size_t nspecs = tb_test_san() ? 3 : sizeof specs / sizeof specs[0];
    for (size_t k = 0; k < nspecs; k++) {
        if (tb_test_sh("ffmpeg -v error -i %s/pool.mp4 %s -y %s/%s", d, specs[k][0], d, specs[k][1]) != 0) {
            fprintf(stderr, "  (ffmpeg cannot write %s here: skipped)\n", specs[k][1]);
            continue;
        }
        CHECK(VID_RUN("track %s/%s -o %s/f.csv --quiet", b, d, specs[k][1], d) == 0);
        snprintf(path, sizeof path, "%s/f.csv", d);
        vid_track tr;
        CHECK(vid_track_read(path, &tr) == 0);
        CHECK(tr.n == ref.n);
        double worst = 0;
        for (size_t i = 0; i < tr.n; i++) {
            CHECK_NEAR(tr.t[i], ref.t[i], 1e-6);
            CHECK(tr.ok[i] == ref.ok[i]);
            if (tr.ok[i] > 0.5) worst = fmax(worst, hypot(tr.px[i] - ref.px[i], tr.py[i] - ref.py[i]));
        }
        fprintf(stderr, "  %s: %zu frames, largest deviation %.3f px\n", specs[k][1], tr.n, worst);
        CHECK(worst < 0.5);
        vid_track_free(&tr);
    }
    vid_track_free(&ref);
    return 0;
}

// Bad input: missing file, not a video, zero frames, a truncated video (what
// was read is written, where it stopped is said, exit 1), no target, a
// calibration for another image size, bad usage.
static int test_video_bad_input(void)
{
    const char *d = vid_dir(), *b = tb_test_bin();
    char path[1024], log[8192];
    snprintf(path, sizeof path, "%s/err.log", d);
    CHECK(VID_RUN("track %s/none.mp4 -o %s/t.csv 2>%s/err.log", b, d, d, d) == 1);
    vid_slurp(path, log, sizeof log);
    CHECK(strstr(log, "none.mp4") && strstr(log, "no such file"));
    CHECK(tb_test_sh("echo 'not a video' > %s/text.mp4", d) == 0);
    CHECK(VID_RUN("track %s/text.mp4 -o %s/t.csv 2>%s/err.log", b, d, d, d) == 1);
    vid_slurp(path, log, sizeof log);
    CHECK(strstr(log, "text.mp4") && strstr(log, "not a video"));
    CHECK(tb_test_sh(": > %s/empty.mp4", d) == 0);
    CHECK(VID_RUN("track %s/empty.mp4 -o %s/t.csv 2>%s/err.log", b, d, d, d) == 1);
    vid_slurp(path, log, sizeof log);
    CHECK(strstr(log, "zero frames"));
    // A container with a video stream but no frames.
    char zero[1024];
    snprintf(zero, sizeof zero, "%s/zero.mp4", d);
    if (tb_test_sh("ffmpeg -v error -f lavfi -i color=black:s=64x64:r=30 -frames:v 0 -c:v libx264 -y %s 2>/dev/null", zero) == 0 &&
        vid_file_size(zero) > 0) {
        int rc = VID_RUN("track %s/zero.mp4 -o %s/t.csv 2>%s/err.log", b, d, d, d);
        vid_slurp(path, log, sizeof log);
        fprintf(stderr, "  zero-frame container: %s", log);
        CHECK(rc == 1);
    }
    // Usage errors exit 2.
    CHECK(VID_RUN("track 2>/dev/null", b) == 2);
    CHECK(VID_RUN("track a.mp4 --threshold -3 2>/dev/null", b) == 2);
    CHECK(VID_RUN("render --bogus 2>/dev/null", b) == 2);
    CHECK(VID_RUN("calib -o x.ini 2>/dev/null", b) == 2);
    CHECK(VID_RUN("track --help >/dev/null", b) == 0);
    CHECK(VID_RUN("calib --help >/dev/null", b) == 0);
    CHECK(VID_RUN("render --help >/dev/null", b) == 0);

    // A 3 s clip, then cut: the moov atom first so that the cut file opens.
    CHECK(VID_RUN("sim --bias-deg 30 --amp-deg 20 --freq-hz 1.1 --t-end 3 --from 0.3,-0.2,0.5,0.12,0,0 -o %s/sim.csv", b, d) == 0);
    CHECK(VID_RUN("render %s/sim.csv --occlusion-rate-hz 0 -o %s/pool.mp4", b, d, d) == 0);
    CHECK(tb_test_sh("ffmpeg -v error -i %s/pool.mp4 -c copy -movflags +faststart -y %s/fast.mp4", d, d) == 0);
    char fast[1024];
    snprintf(fast, sizeof fast, "%s/fast.mp4", d);
    long size = vid_file_size(fast);
    CHECK(size > 0);
    CHECK(tb_test_sh("head -c %ld %s > %s/cut.mp4", size * 6 / 10, fast, d) == 0);
    CHECK(VID_RUN("track %s/cut.mp4 -o %s/cut.csv 2>%s/err.log", b, d, d, d) == 1);
    vid_slurp(path, log, sizeof log);
    fprintf(stderr, "  truncated: %s", log);
    CHECK(strstr(log, "ends early") && strstr(log, "stopped after frame"));
    vid_track tr;
    snprintf(path, sizeof path, "%s/cut.csv", d);
    int rc = vid_track_read(path, &tr);
    CHECK(rc == 0);
    CHECK(tr.n > 10 && tr.n < 91);
    size_t found = 0;
    for (size_t i = 0; i < tr.n; i++) found += tr.ok[i] > 0.5;
    CHECK(found > tr.n / 2);
    vid_track_free(&tr);
    snprintf(path, sizeof path, "%s/err.log", d);

    // Corrupt in the middle: a quarter of the file zeroed after its half.
    CHECK(tb_test_sh("cp %s %s/mid.mp4", fast, d) == 0);
    char mid[1024];
    snprintf(mid, sizeof mid, "%s/mid.mp4", d);
    FILE *mf = fopen(mid, "r+b");
    CHECK(mf != NULL);
    fseek(mf, size / 2, SEEK_SET);
    for (long i = 0; i < size / 4; i++) fputc(0, mf);
    fclose(mf);
    CHECK(VID_RUN("track %s/mid.mp4 -o %s/mid.csv 2>%s/err.log", b, d, d, d) == 1);
    vid_slurp(path, log, sizeof log);
    fprintf(stderr, "  corrupt: %s", log);
    CHECK(strstr(log, "corrupt") && strstr(log, "stopped after frame"));
    snprintf(mid, sizeof mid, "%s/mid.csv", d);
    CHECK(vid_file_size(mid) > 100);

    // No target: an LED of zero brightness.
    CHECK(VID_RUN("render %s/sim.csv --led-gain 0 --halo-gain 0 -o %s/dark.mp4", b, d, d) == 0);
    CHECK(VID_RUN("track %s/dark.mp4 -o %s/t.csv 2>%s/err.log", b, d, d, d) == 1);
    vid_slurp(path, log, sizeof log);
    fprintf(stderr, "  no target: %s", log);
    CHECK(strstr(log, "no target found") && strstr(log, "difference") && strstr(log, "threshold"));

    // A calibration for another image size.
    CHECK(tb_test_sh("printf '[image]\\nwidth = 320\\nheight = 240\\n[pool]\\nh = 1 0 0 0 1 0 0 0 1\\n' > %s/small.ini", d) == 0);
    CHECK(VID_RUN("track %s/pool.mp4 --calib %s/small.ini -o %s/t.csv 2>%s/err.log", b, d, d, d, d) == 1);
    vid_slurp(path, log, sizeof log);
    CHECK(strstr(log, "small.ini") && strstr(log, "640x480") && strstr(log, "320x240"));
    return 0;
}

// Calibration files: errors name the file and the line; a saved file loads
// back to the same map.
static int test_video_calib_file_errors(void)
{
    const char *d = vid_dir();
    char path[1024];
    snprintf(path, sizeof path, "%s/bad.ini", d);
    const char *cases[][2] = {
        {"[image]\nwidth = 640\nheight = 480\n[pool]\nh = 1 0 0 0 1\n", ":5:"},
        {"[image]\nwidth = 640\nheigth = 480\n", ":3: unknown key 'heigth'"},
        {"[image]\nwidth = 640\nheight = 480\n[lens]\n", ":4: unknown section"},
        {"[image]\nwidth = 640\nheight = 480\n[camera]\nfx = -3\n", ":5:"},
        {"[image]\nwidth = 64.5\n", ":2:"},
        {"[image]\nwidth = 640\nheight = 480\n", "not a calibration"},
        {"[image]\nwidth = 640\nheight = 480\n[pool]\nh = 0 0 0 0 0 0 0 0 0\n", "singular"},
        {"[image]\nwidth = 640\nheight = 480\n[pool]\nh = 1 0 0 0 0x1 0 0 0 1\n", ":5: [pool] h needs 9 finite numbers (hexadecimal"},
        {"[image]\nwidth = 640\nheight = 480\n[roi]\npolygon = 0 0, 10 0, 10 inf\n", ":5: [roi] polygon needs at least 3 x y pairs of finite numbers (infinity"},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        CHECK(tb_test_write(path, cases[i][0]) == 0);
        tb_calib *c = NULL;
        tb_status st = tb_calib_load(path, &c);
        if (st == TB_OK || !strstr(tb_last_error(), cases[i][1]) || !strstr(tb_last_error(), "bad.ini"))
            fprintf(stderr, "  case %zu: '%s'\n", i, tb_last_error());
        CHECK(st == TB_ERR_INPUT);
        CHECK(c == NULL);
        CHECK(strstr(tb_last_error(), "bad.ini") != NULL);
        CHECK(strstr(tb_last_error(), cases[i][1]) != NULL);
    }
    CHECK(tb_calib_load("/nonexistent/calib.ini", &(tb_calib *){NULL}) == TB_ERR_IO);
    // Surveyed points, saved and loaded back.
    char pts[1024], out[1024];
    snprintf(pts, sizeof pts, "%s/points.csv", d);
    CHECK(tb_test_write(pts, "px,py,x,y\n100,100,-0.5,0.5\n540,100,0.5,0.5\n540,380,0.5,-0.5\n100,380,-0.5,-0.5\n320,240,0,0\n") == 0);
    tb_calib_opts o = tb_calib_opts_default();
    o.points_path = pts;
    o.width = 640;
    o.height = 480;
    tb_calib *c = NULL;
    tb_calib_report rep;
    CHECK_OK(tb_calib_create(&o, &c, &rep));
    CHECK(rep.npoints == 5);
    CHECK(rep.rms_px < 1e-6);
    snprintf(out, sizeof out, "%s/pts.ini", d);
    CHECK_OK(tb_calib_save(c, out));
    tb_calib *c2 = NULL;
    CHECK_OK(tb_calib_load(out, &c2));
    double x, y;
    tb_calib_to_pool(c2, 430, 170, &x, &y);
    CHECK_NEAR(x, 0.25, 1e-9);
    CHECK_NEAR(y, 0.25, 1e-9);
    int w, h;
    tb_calib_image_size(c2, &w, &h);
    CHECK(w == 640 && h == 480);
    tb_calib_destroy(c);
    tb_calib_destroy(c2);
    // Too few points, and a point outside the image.
    CHECK(tb_test_write(pts, "px,py,x,y\n100,100,-0.5,0.5\n540,100,0.5,0.5\n700,380,0.5,-0.5\n100,380,-0.5,-0.5\n") == 0);
    CHECK(tb_calib_create(&o, &c, &rep) == TB_ERR_INPUT);
    CHECK(strstr(tb_last_error(), "outside") != NULL);
    return 0;
}

// A failed render leaves no video under the final name (a failing --truth used
// to leave a 262-byte unplayable mp4 behind) and keeps an earlier video intact;
// an output directory that does not exist is named, not blamed on the codecs.
static int test_video_render_failure_leaves_no_partial_video(void)
{
    const char *d = vid_dir(), *b = tb_test_bin();
    char path[1024], log[2048];
    CHECK(VID_RUN("sim --bias-deg 30 --amp-deg 20 --freq-hz 1 --t-end 1 -o %s/sim.csv", b, d) == 0);
    CHECK(VID_RUN("render %s/sim.csv -o %s/v.mp4 --truth %s/nodir/t.csv 2>%s/err.log", b, d, d, d, d) == 1);
    snprintf(path, sizeof path, "%s/v.mp4", d);
    CHECK(vid_file_size(path) == -1);
    CHECK(VID_RUN("render %s/sim.csv -o %s/v.mp4 --size 64x64", b, d, d) == 0);
    long size = vid_file_size(path);
    CHECK(size > 0);
    CHECK(VID_RUN("render %s/sim.csv -o %s/v.mp4 --truth %s/nodir/t.csv 2>%s/err.log", b, d, d, d, d) == 1);
    CHECK(vid_file_size(path) == size);
    CHECK(VID_RUN("render %s/sim.csv -o %s/nodir/v.mp4 2>%s/err.log", b, d, d, d) == 1);
    snprintf(path, sizeof path, "%s/err.log", d);
    vid_slurp(path, log, sizeof log);
    CHECK(strstr(log, "nodir/v.mp4: cannot write: No such file or directory"));
    CHECK(tb_test_sh("ls %s | grep -q tmp", d) != 0); // no temporaries left
    return 0;
}

// A trajectory that leaves the camera's view: frames whose LED falls outside
// the image are marked occluded in the truth (not visible at a pixel
// position off the image) and a warning says so. A trajectory spanning
// an absurd time is refused with its duration instead of "out of memory".
static int test_video_render_led_outside_image_is_hidden(void)
{
    const char *d = vid_dir(), *b = tb_test_bin();
    char path[1024], log[2048];
    snprintf(path, sizeof path, "%s/leave.csv", d);
    CHECK(tb_test_write(path, "t,x,y\n0,0,0\n1,0.1,0\n2,3,3\n3,3,3\n") == 0);
    CHECK(VID_RUN("render %s/leave.csv -o %s/v.mp4 --size 64x64 --fps 4 --ideal --truth %s/truth.csv 2>%s/err.log", b, d, d, d, d) == 0);
    snprintf(path, sizeof path, "%s/err.log", d);
    vid_slurp(path, log, sizeof log);
    CHECK(strstr(log, "outside the image in"));
    vid_truth tr;
    snprintf(path, sizeof path, "%s/truth.csv", d);
    CHECK(vid_truth_read(path, &tr) == 0);
    CHECK(tr.n == 13);
    int inside = 0, outside = 0;
    for (size_t i = 0; i < tr.n; i++) {
        bool in = tr.px[i] >= 0 && tr.px[i] <= 63 && tr.py[i] >= 0 && tr.py[i] <= 63;
        if (in) inside += !tr.occluded[i];
        else { outside++; if (!tr.occluded[i]) { vid_truth_free(&tr); CHECK(!"an LED outside the image is marked visible"); } }
    }
    vid_truth_free(&tr);
    CHECK(inside >= 4 && outside >= 4);

    snprintf(path, sizeof path, "%s/long.csv", d);
    CHECK(tb_test_write(path, "t,x,y\n0,0,0\n1e300,0,0\n") == 0);
    CHECK(VID_RUN("render %s/long.csv -o %s/long.mp4 2>%s/err.log", b, d, d, d) == 1);
    snprintf(path, sizeof path, "%s/err.log", d);
    vid_slurp(path, log, sizeof log);
    CHECK(strstr(log, "spans 1e+300 s"));
    return 0;
}

// Surveyed points that cannot determine a homography are refused by name,
// not fitted: a repeated mark (4 rows, 3 distinct points) would give
// "RMS 0.000 px", and 4 points with 3 on a line an RMS of 7e15 px.
static int test_video_calib_points_degenerate(void)
{
    const char *d = vid_dir(), *b = tb_test_bin();
    static const struct { const char *rows, *needle; } cases[] = {
        {"0,0,0,0\n100,0,1,0\n0,100,0,1\n0,0,0,0\n", "point 4 repeats point 1"},
        {"0,0,0,0\n100,0,1,0\n0,100,0,1\n300,300,0,1\n", "point 4 repeats point 3"},
        {"0,0,0,0\n100,0,1,0\n200,0,2,0\n100,100,1,1\n", "points 1, 2, 3 lie on one line (image)"},
    };
    char path[1024], log[2048];
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        snprintf(path, sizeof path, "%s/pts.csv", d);
        CHECK(tb_test_writef(path, "px,py,x,y\n%s", cases[i].rows) == 0);
        int rc = VID_RUN("calib --points %s/pts.csv --image-size 640x480 -o %s/c.ini 2>%s/err.log", b, d, d, d);
        snprintf(path, sizeof path, "%s/err.log", d);
        vid_slurp(path, log, sizeof log);
        if (rc != 1 || !strstr(log, cases[i].needle)) {
            fprintf(stderr, "  case %zu: exit %d, '%s', wanted '%s'\n", i, rc, log, cases[i].needle);
            return 1;
        }
    }
    // A good square still calibrates.
    snprintf(path, sizeof path, "%s/pts.csv", d);
    CHECK(tb_test_write(path, "px,py,x,y\n100,100,0,0\n200,100,1,0\n100,200,0,1\n200,200,1,1\n") == 0);
    CHECK(VID_RUN("calib --points %s/pts.csv --image-size 640x480 -o %s/c.ini 2>/dev/null", b, d, d) == 0);
    return 0;
}

// A still image given as the video: said so, instead of "no target found in 1
// frames ... try --threshold".
static int test_video_track_still_image(void)
{
    const char *d = vid_dir(), *b = tb_test_bin();
    char path[1024], log[2048];
    CHECK(VID_RUN("render --checkerboard -o %s/board.mp4 --frames 2 --size 64x64", b, d) == 0);
    if (tb_test_sh("ffmpeg -v error -i %s/board.mp4 -frames:v 1 -y %s/still.png", d, d) != 0) SKIP("ffmpeg cannot extract a frame");
    CHECK(VID_RUN("track %s/still.png -o %s/t.csv 2>%s/err.log", b, d, d, d) == 1);
    snprintf(path, sizeof path, "%s/err.log", d);
    vid_slurp(path, log, sizeof log);
    CHECK(strstr(log, "only 1 frame (a still image?)"));
    return 0;
}

// Calibration INI: a key given twice is refused (it silently meant the last
// one: two [pool] sections gave the second homography); a UTF-8 BOM is skipped.
static int test_video_calib_ini_duplicate_key_and_bom(void)
{
    char path[1024];
    snprintf(path, sizeof path, "%s/c.ini", vid_dir());
    static const char good[] = "[image]\nwidth = 640\nheight = 480\n[pool]\nmethod = homography\nh = 0.01 0 0 0 0.01 0 0 0 1\n";
    CHECK(tb_test_writef(path, "%s[pool]\nh = 0.02 0 0 0 0.02 0 0 0 1\n", good) == 0);
    tb_calib *c = NULL;
    CHECK(tb_calib_load(path, &c) == TB_ERR_INPUT && !c);
    CHECK(strstr(tb_last_error(), "c.ini:8: [pool] h given twice (first on line 6)"));
    CHECK(tb_test_writef(path, "\xEF\xBB\xBF%s", good) == 0);
    CHECK_OK(tb_calib_load(path, &c));
    double x, y;
    tb_calib_to_pool(c, 100, 50, &x, &y);
    CHECK_NEAR(x, 1, 1e-12);
    CHECK_NEAR(y, 0.5, 1e-12);
    tb_calib_destroy(c);
    return 0;
}

// A trajectory without a single pool position (all samples missing, or an
// uncalibrated track: px, py only) is refused, not rendered as an LED-less video.
static int test_video_render_needs_a_position(void)
{
    const char *d = vid_dir(), *b = tb_test_bin();
    char path[1024], log[2048];
    snprintf(path, sizeof path, "%s/px.csv", d);
    CHECK(tb_test_write(path, "t,x,y,px,py,ok\n0,,,100,100,1\n0.5,,,101,100,1\n1,,,102,100,1\n") == 0);
    CHECK(VID_RUN("render %s/px.csv -o %s/v.mp4 --size 64x64 2>%s/err.log", b, d, d, d) == 1);
    snprintf(path, sizeof path, "%s/err.log", d);
    vid_slurp(path, log, sizeof log);
    CHECK(strstr(log, "none of the 3 samples has a pool position") && strstr(log, "uncalibrated"));
    snprintf(path, sizeof path, "%s/v.mp4", d);
    CHECK(vid_file_size(path) == -1);
    return 0;
}

// track opens -o before the (possibly long) tracking: an unwritable path
// fails at once instead of after the whole video was processed (the overlay,
// written during tracking, would show the work done and lost).
static int test_video_track_unwritable_output_fails_first(void)
{
    const char *d = vid_dir(), *b = tb_test_bin();
    char path[1024], log[2048];
    CHECK(VID_RUN("sim --bias-deg 30 --amp-deg 20 --freq-hz 1 --t-end 1 -o %s/sim.csv", b, d) == 0);
    CHECK(VID_RUN("render %s/sim.csv -o %s/v.mp4 --size 64x64 --ideal", b, d, d) == 0);
    CHECK(VID_RUN("track %s/v.mp4 --roi full --overlay %s/o.png -o %s/nodir/t.csv 2>%s/err.log", b, d, d, d, d) == 1);
    snprintf(path, sizeof path, "%s/err.log", d);
    vid_slurp(path, log, sizeof log);
    CHECK(strstr(log, "nodir/t.csv: cannot write"));
    snprintf(path, sizeof path, "%s/o.png", d);
    CHECK(vid_file_size(path) == -1);
    CHECK(VID_RUN("track %s/v.mp4 --roi full --quiet -o %s/t.csv", b, d, d) == 0);
    snprintf(path, sizeof path, "%s/t.csv", d);
    CHECK(vid_file_size(path) > 100);
    return 0;
}

// One path for two outputs, or an overlay onto the input video, is a usage
// error: the truth would replace the rendered video, and --overlay on the
// VIDEO itself would overwrite the video being tracked.
static int test_video_output_paths_must_differ(void)
{
    const char *d = vid_dir(), *b = tb_test_bin();
    char path[1024];
    CHECK(VID_RUN("sim --bias-deg 30 --amp-deg 20 --freq-hz 1 --t-end 1 -o %s/sim.csv", b, d) == 0);
    CHECK(VID_RUN("render %s/sim.csv -o %s/v.mp4 --truth %s/v.mp4 2>/dev/null", b, d, d, d) == 2);
    CHECK(VID_RUN("render %s/sim.csv -o %s/v.mp4 --truth %s/t.csv --survey %s/t.csv 2>/dev/null", b, d, d, d, d) == 2);
    CHECK(VID_RUN("render %s/sim.csv -o %s/v.mp4 --size 64x64 --ideal", b, d, d) == 0);
    snprintf(path, sizeof path, "%s/v.mp4", d);
    long size = vid_file_size(path);
    CHECK(VID_RUN("track %s/v.mp4 --overlay %s/v.mp4 -o %s/t.csv 2>/dev/null", b, d, d, d) == 2);
    CHECK(vid_file_size(path) == size);
    return 0;
}

// render writes the video, its truth and its survey together or not at all.
// Were the video renamed into place before the truth is committed, a truth
// that cannot be written (/dev/full: the failure shows only when it is
// flushed) would leave a video without its truth. A video already there stays
// as it was, and no temporary is left behind.
static int test_render_outputs_commit_together(void)
{
    const char *d = vid_dir(), *b = tb_test_bin();
    char v[1024], out[4096];
    snprintf(v, sizeof v, "%s/v.mp4", d);
    CHECK(VID_RUN("sim --bias-deg 20 --amp-deg 15 --freq-hz 0.9 --t-end 2 -o %s/sim.csv 2>/dev/null", b, d) == 0);
    CHECK(VID_RUN("render %s/sim.csv -o %s --truth /dev/full 2>/dev/null", b, d, v) == 1);
    CHECK(vid_file_size(v) < 0);
    CHECK(VID_RUN("render %s/sim.csv -o %s --truth %s/t.csv --survey /dev/full 2>/dev/null", b, d, v, d) == 1);
    CHECK(vid_file_size(v) < 0);
    CHECK(VID_RUN("render %s/sim.csv -o %s --truth %s/no/such/dir/t.csv 2>/dev/null", b, d, v, d) == 1);
    CHECK(vid_file_size(v) < 0);
    CHECK(tb_test_capture(out, sizeof out, "ls %s", d) == 0);
    CHECK(!strstr(out, "v.mp4") && !strstr(out, "t.csv") && !strstr(out, ".tmp."));
    // An earlier pair is left as it was.
    CHECK(tb_test_sh("printf old > %s && printf old > %s/t.csv", v, d) == 0);
    CHECK(VID_RUN("render %s/sim.csv -o %s --truth /dev/full 2>/dev/null", b, d, v) == 1);
    CHECK(vid_file_size(v) == 3);
    // And when everything can be written, everything is there.
    CHECK(VID_RUN("render %s/sim.csv -o %s --truth %s/t.csv --survey %s/s.csv 2>/dev/null", b, d, v, d, d) == 0);
    char t[1024];
    snprintf(t, sizeof t, "%s/t.csv", d);
    CHECK(vid_file_size(v) > 1000 && vid_file_size(t) > 100);
    CHECK(tb_test_capture(out, sizeof out, "ls %s", d) == 0 && !strstr(out, ".tmp."));
    return 0;
}
