// Synthetic pool video from a trajectory, with the impairments of a real
// overhead recording: a dark pool with a faint rim, the LED as a small
// saturated spot with a soft halo, a tilted camera (a homography) with radial
// lens distortion, sensor noise, H.264 compression, a weaker ghost of the LED
// (a lens reflection, mirrored through the image centre) and short occlusions.
// The same camera model renders a checkerboard clip for `tailbeat calib`.
//
// Camera: pinhole at height H above the pool centre, its optical axis through
// the pool centre, tilted by tilt_deg about an axis at tilt_axis_deg in the
// image; OpenCV's radial model x_d = x (1 + k1 r^2 + k2 r^4) in normalised
// coordinates. Pool frame: origin at the centre, x to the image right, y to
// the image top (camera looking down).
#include "tailbeat/video.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "cv_bridge.h"
#include "outfile.h"
#include "rng.h"

typedef struct camera {
    double R[9];   // world -> camera rotation (row major)
    double C[3];   // camera centre in the world, m
    tb_camera k;   // intrinsics and distortion
} camera;

static void make_camera(const tb_render_opts *o, camera *c)
{
    // Looking straight down: camera x = world x, camera y = -world y, z = -z.
    double R0[9] = {1, 0, 0, 0, -1, 0, 0, 0, -1};
    double th = o->tilt_deg * M_PI / 180, ph = o->tilt_axis_deg * M_PI / 180;
    double ax = cos(ph), ay = sin(ph), ct = cos(th), st = sin(th), vt = 1 - ct;
    // Rodrigues rotation about the in-image axis (ax, ay, 0).
    double Rt[9] = {ct + ax * ax * vt, ax * ay * vt, ay * st, ax * ay * vt, ct + ay * ay * vt, -ax * st, -ay * st, ax * st, ct};
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            double s = 0;
            for (int m = 0; m < 3; m++) s += Rt[3 * i + m] * R0[3 * m + j];
            c->R[3 * i + j] = s;
        }
    // Optical axis in the world: third row of R; the camera sits on it at height H.
    double az[3] = {c->R[6], c->R[7], c->R[8]};
    double s = o->camera_height_m / -az[2];
    for (int i = 0; i < 3; i++) c->C[i] = -s * az[i];
    c->k = (tb_camera){o->focal_px, o->focal_px, o->width / 2.0, o->height / 2.0, o->k1, o->k2, 0, 0, 0, o->width, o->height};
}

static void distort(const tb_camera *k, double x, double y, double *u, double *v)
{
    double r2 = x * x + y * y, d = 1 + r2 * (k->k1 + r2 * k->k2);
    *u = k->fx * x * d + k->cx;
    *v = k->fy * y * d + k->cy;
}

static void project(const camera *c, double X, double Y, double Z, double *u, double *v)
{
    double p[3] = {X - c->C[0], Y - c->C[1], Z - c->C[2]}, q[3];
    for (int i = 0; i < 3; i++) q[i] = c->R[3 * i] * p[0] + c->R[3 * i + 1] * p[1] + c->R[3 * i + 2] * p[2];
    distort(&c->k, q[0] / q[2], q[1] / q[2], u, v);
}

void tb_render_camera(const tb_render_opts *o, tb_camera *cam)
{
    camera c;
    make_camera(o, &c);
    *cam = c.k;
}

void tb_render_project(const tb_render_opts *o, double x_m, double y_m, double *px, double *py)
{
    camera c;
    make_camera(o, &c);
    project(&c, x_m, y_m, 0, px, py);
}

static tb_status check_opts(const tb_render_opts *o)
{
    if (o->width < 64 || o->height < 64 || o->width > 8192 || o->height > 8192)
        return tb_fail(TB_ERR_INPUT, "render: frame size %dx%d outside 64-8192 px", o->width, o->height);
    const struct { const char *name; double v, lo, hi; } P[] = {
        {"fps", o->fps, 1, 1000}, {"pool diameter", o->pool_diameter_m, 0.01, 100},
        {"camera height", o->camera_height_m, 0.05, 1000}, {"focal length", o->focal_px, 10, 1e5},
        {"tilt", o->tilt_deg, 0, 45}, {"tilt axis", o->tilt_axis_deg, -360, 360}, {"k1", o->k1, -1, 1}, {"k2", o->k2, -1, 1},
        {"noise", o->noise_sigma, 0, 100}, {"LED size", o->led_sigma_px, 0.2, 50}, {"LED gain", o->led_gain, 0, 100},
        {"halo size", o->halo_sigma_px, 0.2, 100}, {"halo gain", o->halo_gain, 0, 10}, {"ghost gain", o->ghost_gain, 0, 10},
        {"ghost scale", o->ghost_scale, -10, 10}, {"occlusion rate", o->occlusion_rate_hz, 0, 100},
        {"occlusion min", o->occlusion_min_s, 0, 100}, {"occlusion max", o->occlusion_max_s, 0, 100},
        {"pool level", o->pool_level, 0, 255}, {"deck level", o->deck_level, 0, 255}, {"rim level", o->rim_level, 0, 255},
        {"vignetting", o->vignetting, 0, 1},
    };
    for (size_t i = 0; i < sizeof P / sizeof P[0]; i++)
        if (!(P[i].v >= P[i].lo && P[i].v <= P[i].hi))
            return tb_fail(TB_ERR_INPUT, "render: %s must be in [%g, %g], got %g", P[i].name, P[i].lo, P[i].hi, P[i].v);
    if (o->occlusion_max_s < o->occlusion_min_s) return tb_fail(TB_ERR_INPUT, "render: occlusion max is below min");
    return TB_OK;
}

// splitmix64, for reproducible occlusions.
// Rays of every pixel (sub-pixel grid ss x ss per pixel): undistorted
// normalised coordinates, x y pairs.
static tb_status pixel_rays(const tb_camera *k, int w, int h, int ss, double **out)
{
    size_t n = (size_t)w * h * ss * ss;
    double *xy = malloc(sizeof(double) * 2 * n);
    if (!xy) return tb_fail(TB_ERR_NOMEM, "render: out of memory");
    size_t i = 0;
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++)
            for (int sy = 0; sy < ss; sy++)
                for (int sx = 0; sx < ss; sx++, i++) {
                    xy[2 * i] = x + (sx + 0.5) / ss - 0.5;
                    xy[2 * i + 1] = y + (sy + 0.5) / ss - 0.5;
                }
    tb_cv_camera cc = {k->fx, k->fy, k->cx, k->cy, k->k1, k->k2, k->p1, k->p2, k->k3};
    tb_status st = tb_cv_undistort_points(&cc, xy, xy, (int)n);
    for (i = 0; st == TB_OK && i < n; i++) {
        xy[2 * i] = (xy[2 * i] - k->cx) / k->fx;
        xy[2 * i + 1] = (xy[2 * i + 1] - k->cy) / k->fy;
    }
    if (st) { free(xy); return st; }
    *out = xy;
    return TB_OK;
}

enum { NSURVEY = 8 };

static void survey_point(const tb_render_opts *o, int i, double *x, double *y)
{
    double r = o->pool_diameter_m / 2 + 0.04, a = (22.5 + 45.0 * i) * M_PI / 180;
    *x = r * cos(a);
    *y = r * sin(a);
}

// The static scene (water, rim, deck, survey marks) as float BGR.
static void render_scene(const tb_render_opts *o, const camera *c, const double *rays, float *bgr)
{
    const int w = o->width, h = o->height;
    const double R = o->pool_diameter_m / 2, rim_sd = 0.005, edge = 0.003;
    double rc2 = (double)(w * w + h * h) / 4;
    double sx[NSURVEY], sy[NSURVEY];
    for (int i = 0; i < NSURVEY; i++) survey_point(o, i, &sx[i], &sy[i]);
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++) {
            size_t i = (size_t)y * w + x;
            double d[3] = {rays[2 * i], rays[2 * i + 1], 1}, dw[3];
            for (int a = 0; a < 3; a++) dw[a] = c->R[a] * d[0] + c->R[3 + a] * d[1] + c->R[6 + a] * d[2];
            double s = -c->C[2] / dw[2];
            double X = c->C[0] + s * dw[0], Y = c->C[1] + s * dw[1], rho = hypot(X, Y);
            double deck = 1 / (1 + exp(-(rho - R) / edge));
            double v = o->pool_level + (o->deck_level - o->pool_level) * deck;
            v += (o->rim_level - fmax(o->pool_level, o->deck_level)) * exp(-(rho - R) * (rho - R) / (2 * rim_sd * rim_sd));
            for (int m = 0; m < NSURVEY; m++) {
                double e = hypot(X - sx[m], Y - sy[m]);
                if (e < 0.012) v += 90 / (1 + exp((e - 0.008) / 0.0015));
            }
            double dx = x - w / 2.0, dy = y - h / 2.0;
            v *= 1 - o->vignetting * (dx * dx + dy * dy) / rc2;
            // Water slightly blue, deck neutral.
            bgr[3 * i] = (float)(v * (1.10 - 0.10 * deck));
            bgr[3 * i + 1] = (float)v;
            bgr[3 * i + 2] = (float)(v * (0.92 + 0.08 * deck));
        }
}

// Adds a spot (clipped Gaussian core plus halo) at (u, v), integrated over
// each pixel on a 3 x 3 grid, to the 8-bit frame starting from the scene.
static void draw_spot(const tb_render_opts *o, const float *scene, unsigned char *frame, size_t stride, double u, double v,
                      double gain, double sigma_scale)
{
    const int w = o->width, h = o->height;
    const double sl = o->led_sigma_px * sigma_scale, sh = o->halo_sigma_px * sigma_scale;
    int rad = (int)ceil(4 * fmax(sl, sh)) + 1;
    int x0 = (int)floor(u) - rad, x1 = (int)ceil(u) + rad, y0 = (int)floor(v) - rad, y1 = (int)ceil(v) + rad;
    if (x0 < 0) x0 = 0;
    if (y0 < 0) y0 = 0;
    if (x1 > w - 1) x1 = w - 1;
    if (y1 > h - 1) y1 = h - 1;
    for (int y = y0; y <= y1; y++)
        for (int x = x0; x <= x1; x++) {
            double I = 0;
            for (int sy = 0; sy < 3; sy++)
                for (int sx = 0; sx < 3; sx++) {
                    double dx = x + (sx - 1) / 3.0 - u, dy = y + (sy - 1) / 3.0 - v, r2 = dx * dx + dy * dy;
                    I += fmin(1.0, o->led_gain * exp(-r2 / (2 * sl * sl))) + o->halo_gain * exp(-r2 / (2 * sh * sh));
                }
            I *= gain / 9;
            size_t i = (size_t)y * w + x;
            unsigned char *p = frame + (size_t)y * stride + 3 * (size_t)x;
            for (int ch = 0; ch < 3; ch++) {
                double val = scene[3 * i + ch] + I * o->led_bgr[ch];
                p[ch] = (unsigned char)(val > 255 ? 255 : val < 0 ? 0 : lround(val));
            }
        }
}

static void scene_to_u8(const float *scene, int w, int h, unsigned char *d, size_t stride)
{
    for (int y = 0; y < h; y++)
        for (int x = 0; x < 3 * w; x++) {
            double v = scene[(size_t)y * 3 * w + x];
            d[(size_t)y * stride + x] = (unsigned char)(v > 255 ? 255 : v < 0 ? 0 : lround(v));
        }
}

// Linear interpolation of column c at time t (NaN outside or next to a gap).
static double interp(const tb_traj *tr, int c, double t, size_t *hint)
{
    const double *T = tr->col[TB_COL_T];
    size_t n = tr->n, i = *hint;
    if (n == 0 || t < T[0] || t > T[n - 1]) return NAN;
    while (i + 1 < n && T[i + 1] < t) i++;
    while (i > 0 && T[i] > t) i--;
    *hint = i;
    if (i + 1 >= n) return tb_traj_valid(tr, n - 1) ? tr->col[c][n - 1] : NAN;
    if (!tb_traj_valid(tr, i) || !tb_traj_valid(tr, i + 1)) return NAN;
    double f = (t - T[i]) / (T[i + 1] - T[i]);
    return tr->col[c][i] + f * (tr->col[c][i + 1] - tr->col[c][i]);
}

static void write_params(FILE *f, const tb_render_opts *o, const camera *c)
{
    fprintf(f, "# synthetic: true (rendered by tailbeat render)\n");
    fprintf(f, "# render_size_px: %dx%d\n# render_fps: %.9g\n# render_pool_diameter_m: %.9g\n", o->width, o->height, o->fps,
            o->pool_diameter_m);
    fprintf(f, "# render_camera_height_m: %.9g\n# render_focal_px: %.9g\n# render_cx_px: %.9g\n# render_cy_px: %.9g\n",
            o->camera_height_m, o->focal_px, c->k.cx, c->k.cy);
    fprintf(f, "# render_tilt_deg: %.9g\n# render_tilt_axis_deg: %.9g\n# render_k1: %.9g\n# render_k2: %.9g\n", o->tilt_deg,
            o->tilt_axis_deg, o->k1, o->k2);
    fprintf(f, "# render_noise_sigma: %.9g\n# render_led_sigma_px: %.9g\n# render_led_gain: %.9g\n", o->noise_sigma,
            o->led_sigma_px, o->led_gain);
    fprintf(f, "# render_halo_sigma_px: %.9g\n# render_halo_gain: %.9g\n# render_led_bgr: %d %d %d\n", o->halo_sigma_px,
            o->halo_gain, o->led_bgr[0], o->led_bgr[1], o->led_bgr[2]);
    fprintf(f, "# render_ghost_gain: %.9g\n# render_ghost_scale: %.9g\n", o->ghost_gain, o->ghost_scale);
    fprintf(f, "# render_occlusion_rate_hz: %.9g\n# render_occlusion_s: %.9g-%.9g\n", o->occlusion_rate_hz, o->occlusion_min_s,
            o->occlusion_max_s);
    fprintf(f, "# render_levels: pool %.9g, deck %.9g, rim %.9g\n# render_vignetting: %.9g\n# render_seed: %llu\n",
            o->pool_level, o->deck_level, o->rim_level, o->vignetting, o->seed);
}

// Occlusions: a Poisson process of events with uniform durations; marks
// the frames they hide.
static void occlusions(const tb_render_opts *o, long nframes, unsigned char *occluded)
{
    unsigned long long rng = (unsigned long long)o->seed * 0x2545F4914F6CDD1Dull + 7;
    double t = 0, T = (double)(nframes - 1) / o->fps;
    while (o->occlusion_rate_hz > 0) {
        t += -log(tb_rng_uniform(&rng)) / o->occlusion_rate_hz;
        if (t > T) break;
        double dur = o->occlusion_min_s + (o->occlusion_max_s - o->occlusion_min_s) * tb_rng_uniform(&rng);
        for (long i = (long)ceil(t * o->fps); i < nframes && i <= (long)floor((t + dur) * o->fps); i++) occluded[i] = 1;
        t += dur;
    }
}

static void write_truth_header(FILE *f, const tb_render_opts *o, const camera *c, const char *codec, double t0)
{
    write_params(f, o, c);
    fprintf(f, "# source: tailbeat render\n# codec: %s\n# trajectory_t0_s: %.9g\n", codec, t0);
    fprintf(f, "# columns: t video time (s); x, y pool m; px, py exact LED image position (px, pixel centres at integers);"
               " occluded 1 when the LED is hidden (occlusion or outside the image); ghost_px, ghost_py the reflection\n");
    fprintf(f, "t,x,y,px,py,occluded,ghost_px,ghost_py\n");
}

// The survey: marks just outside the rim and their exact image positions.
static void write_survey(FILE *f, const tb_render_opts *o, const camera *c)
{
    write_params(f, o, c);
    fprintf(f, "# survey: marks 4 cm outside the rim; px, py their exact image positions\npx,py,x,y\n");
    for (int i = 0; i < NSURVEY; i++) {
        double x, y, u, v;
        survey_point(o, i, &x, &y);
        project(c, x, y, 0, &u, &v);
        fprintf(f, "%.6f,%.6f,%.9g,%.9g\n", u, v, x, y);
    }
}

// The video, its truth and its survey (tf, sf: NULL when not written) appear
// together or not at all: each is completed as a temporary first, and only
// then renamed, the truth last (a video under its final name always has its
// truth beside it).
static tb_status commit_outputs(tb_cv_writer *wr, const char *video_path, tb_outfile *tf, const char *survey_path, tb_outfile *sf)
{
    tb_status st = tb_cv_writer_finish(wr);
    if (st == TB_OK && tf) st = tb_out_finish(tf);
    if (st == TB_OK && sf) st = tb_out_finish(sf);
    bool video_in = false, survey_in = false;
    if (st == TB_OK) video_in = (st = tb_cv_writer_close(wr)) == TB_OK;
    if (st == TB_OK && sf) survey_in = (st = tb_out_commit(sf)) == TB_OK;
    if (st == TB_OK && tf) st = tb_out_commit(tf);
    if (st != TB_OK) {
        // A rename after the video's failed (rare: all are complete by now):
        // take back what was already put in place.
        if (video_in) remove(video_path);
        if (survey_in) remove(survey_path);
    }
    return st;
}

tb_status tb_render_video(const tb_traj *tr, const tb_render_opts *o, const char *video_path, const char *truth_path,
                          const char *survey_path)
{
    tb_status st = check_opts(o);
    if (st) return st;
    if (tr->n < 2) return tb_fail(TB_ERR_INPUT, "render: the trajectory has %zu samples, at least 2 needed", tr->n);
    size_t nvalid = 0;
    for (size_t i = 0; i < tr->n; i++) nvalid += tb_traj_valid(tr, i) != 0;
    // A video with no LED in any frame is never what was asked for (an
    // uncalibrated track has px, py but no pool x, y).
    if (nvalid == 0)
        return tb_fail(TB_ERR_INPUT, "render: none of the %zu samples has a pool position (x, y)%s", tr->n,
                       tr->col[TB_COL_PX] ? "; an uncalibrated track? (track --calib gives x, y)" : "");
    const int w = o->width, h = o->height;
    const double t0 = tr->col[TB_COL_T][0], t1 = tr->col[TB_COL_T][tr->n - 1];
    const double nframes_d = floor((t1 - t0) * o->fps + 1e-9) + 1;
    if (!(nframes_d <= 1e7)) // also keeps the conversion to long defined
        return tb_fail(TB_ERR_INPUT, "render: the trajectory spans %.6g s, %.3g frames at %g fps; at most 1e7 frames", t1 - t0,
                       nframes_d, o->fps);
    const long nframes = (long)nframes_d;
    long off_frame = 0;
    camera c;
    make_camera(o, &c);
    double *rays = NULL;
    float *scene = NULL;
    unsigned char *occluded = NULL, *scene8 = NULL;
    tb_cv_image *frame = NULL;
    tb_cv_writer *wr = NULL;
    tb_outfile tf = {0}, sf = {0};
    const char *codec = NULL;
    if (st == TB_OK) st = pixel_rays(&c.k, w, h, 1, &rays);
    if (st == TB_OK && !(scene = malloc(sizeof(float) * 3 * (size_t)w * h))) st = tb_fail(TB_ERR_NOMEM, "render: out of memory");
    if (st == TB_OK && !(scene8 = malloc(3 * (size_t)w * h))) st = tb_fail(TB_ERR_NOMEM, "render: out of memory");
    if (st == TB_OK && !(occluded = calloc((size_t)nframes, 1))) st = tb_fail(TB_ERR_NOMEM, "render: out of memory");
    if (st == TB_OK) st = tb_cv_image_create(w, h, 3, TB_CV_U8, &frame);
    if (st == TB_OK) st = tb_cv_writer_open(video_path, w, h, o->fps, &codec, &wr);
    if (st == TB_OK && truth_path) st = tb_out_open(&tf, truth_path);
    if (st == TB_OK && survey_path) st = tb_out_open(&sf, survey_path);
    if (st == TB_OK) {
        render_scene(o, &c, rays, scene);
        scene_to_u8(scene, w, h, scene8, 3 * (size_t)w);
        occlusions(o, nframes, occluded);
    }
    if (st == TB_OK && truth_path) write_truth_header(tf.f, o, &c, codec, t0);
    if (st == TB_OK && survey_path) write_survey(sf.f, o, &c);
    size_t stride = 0;
    unsigned char *data = frame ? tb_cv_image_data(frame, &stride) : NULL;
    size_t hint = 0;
    for (long i = 0; st == TB_OK && i < nframes; i++) {
        double tv = (double)i / o->fps, x = interp(tr, TB_COL_X, t0 + tv, &hint), y = interp(tr, TB_COL_Y, t0 + tv, &hint);
        for (int row = 0; row < h; row++) memcpy(data + (size_t)row * stride, scene8 + (size_t)row * 3 * w, 3 * (size_t)w);
        double u = NAN, v = NAN, gu = NAN, gv = NAN;
        bool visible = isfinite(x) && isfinite(y) && !occluded[i];
        if (isfinite(x) && isfinite(y)) {
            project(&c, x, y, 0, &u, &v);
            gu = c.k.cx - o->ghost_scale * (u - c.k.cx);
            gv = c.k.cy - o->ghost_scale * (v - c.k.cy);
            // An LED outside the image is hidden: the truth must not claim it can be seen.
            if (!(u >= 0 && u <= w - 1 && v >= 0 && v <= h - 1)) { visible = false; off_frame++; }
        }
        if (visible) {
            if (o->ghost_gain > 0) draw_spot(o, scene, data, stride, gu, gv, o->ghost_gain, 1.5);
            draw_spot(o, scene, data, stride, u, v, 1, 1);
        }
        tb_cv_add_noise(frame, o->noise_sigma, o->seed * 1000003ull + (unsigned long long)i);
        st = tb_cv_writer_write(wr, frame);
        if (truth_path) {
            fprintf(tf.f, "%.9g,", tv);
            if (isfinite(x)) fprintf(tf.f, "%.9g,%.9g,%.6f,%.6f,", x, y, u, v);
            else fprintf(tf.f, ",,,,");
            fprintf(tf.f, "%d,", !visible);
            if (isfinite(gu)) fprintf(tf.f, "%.6f,%.6f\n", gu, gv);
            else fprintf(tf.f, ",\n");
        }
    }
    if (st == TB_OK) st = commit_outputs(wr, video_path, truth_path ? &tf : NULL, survey_path, survey_path ? &sf : NULL);
    if (st == TB_OK && off_frame)
        fprintf(stderr, "tailbeat render: warning: the LED is outside the image in %ld of %ld frames (trajectory leaves the view; "
                        "those frames have no LED and are marked occluded in the truth)\n", off_frame, nframes);
    tb_out_abort(&tf);
    tb_out_abort(&sf);
    tb_cv_writer_destroy(wr);
    tb_cv_image_destroy(frame);
    free(occluded);
    free(scene8);
    free(scene);
    free(rays);
    return st;
}

// Rotation matrix from angles about x, then y, then z (rad), row major.
static void rot_xyz(double ax, double ay, double az, double R[9])
{
    double cx = cos(ax), sx = sin(ax), cy = cos(ay), sy = sin(ay), cz = cos(az), sz = sin(az);
    double Rx[9] = {1, 0, 0, 0, cx, -sx, 0, sx, cx}, Ry[9] = {cy, 0, sy, 0, 1, 0, -sy, 0, cy}, Rz[9] = {cz, -sz, 0, sz, cz, 0, 0, 0, 1};
    double T[9];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            T[3 * i + j] = 0;
            for (int m = 0; m < 3; m++) T[3 * i + j] += Ry[3 * i + m] * Rx[3 * m + j];
        }
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            R[3 * i + j] = 0;
            for (int m = 0; m < 3; m++) R[3 * i + j] += Rz[3 * i + m] * T[3 * m + j];
        }
}

tb_status tb_render_checkerboard(const tb_render_opts *o, int cols, int rows, double sq, int nframes, const char *video_path)
{
    tb_status st = check_opts(o);
    if (st) return st;
    if (cols < 3 || rows < 3 || cols > 40 || rows > 40) return tb_fail(TB_ERR_INPUT, "render: checkerboard must have 3-40 inner corners per side");
    if (!(sq > 0 && sq < 1)) return tb_fail(TB_ERR_INPUT, "render: checkerboard square must be in (0, 1) m, got %g", sq);
    if (nframes < 1 || nframes > 100000) return tb_fail(TB_ERR_INPUT, "render: checkerboard frames must be 1-100000");
    const int w = o->width, h = o->height, SS = 2;
    camera c;
    make_camera(o, &c);
    double *rays = NULL;
    tb_cv_image *frame = NULL;
    tb_cv_writer *wr = NULL;
    st = pixel_rays(&c.k, w, h, SS, &rays);
    if (st == TB_OK) st = tb_cv_image_create(w, h, 3, TB_CV_U8, &frame);
    if (st == TB_OK) st = tb_cv_writer_open(video_path, w, h, o->fps, NULL, &wr);
    size_t stride = 0;
    unsigned char *data = frame ? tb_cv_image_data(frame, &stride) : NULL;
    // Board: (cols+1) x (rows+1) squares with a one-square white margin; its
    // size sets the distance so that it spans about half the image width.
    const double bw = (cols + 1) * sq, bh = (rows + 1) * sq;
    const double Z0 = o->focal_px * bw / (0.5 * w);
    for (int f = 0; st == TB_OK && f < nframes; f++) {
        double ph = 2 * M_PI * f / nframes;
        double R[9], T[3];
        rot_xyz(0.55 * sin(2 * ph), 0.55 * cos(3 * ph + 0.4), 0.25 * sin(ph), R);
        double Z = Z0 * (1 + 0.15 * sin(3 * ph + 1));
        // Lateral offsets that take the board near the image corners, where
        // distortion is largest, while keeping it in view.
        T[0] = Z * (0.5 * w - 0.62 * o->focal_px * bw / Z) / o->focal_px * sin(ph);
        T[1] = Z * (0.5 * h - 0.62 * o->focal_px * bh / Z) / o->focal_px * sin(2 * ph + 0.7);
        T[2] = Z;
        double n[3] = {R[2], R[5], R[8]};
        double nT = n[0] * T[0] + n[1] * T[1] + n[2] * T[2];
        for (int y = 0; y < h; y++)
            for (int x = 0; x < w; x++) {
                double acc = 0;
                for (int s = 0; s < SS * SS; s++) {
                    size_t i = ((size_t)y * w + x) * SS * SS + s;
                    double d[3] = {rays[2 * i], rays[2 * i + 1], 1};
                    double nd = n[0] * d[0] + n[1] * d[1] + n[2] * d[2];
                    double lvl = 70; // the wall behind the board
                    if (nd > 1e-9) {
                        double t = nT / nd, P[3] = {t * d[0] - T[0], t * d[1] - T[1], t * d[2] - T[2]};
                        double bx = R[0] * P[0] + R[3] * P[1] + R[6] * P[2], by = R[1] * P[0] + R[4] * P[1] + R[7] * P[2];
                        double mx = bw / 2 + sq, my = bh / 2 + sq;
                        if (fabs(bx) < mx && fabs(by) < my) {
                            lvl = 215;
                            if (fabs(bx) < bw / 2 && fabs(by) < bh / 2) {
                                long ix = (long)floor((bx + bw / 2) / sq), iy = (long)floor((by + bh / 2) / sq);
                                if ((ix + iy) % 2 == 0) lvl = 25;
                            }
                        }
                    }
                    acc += lvl;
                }
                acc /= SS * SS;
                unsigned char *p = data + (size_t)y * stride + 3 * (size_t)x;
                p[0] = p[1] = p[2] = (unsigned char)lround(acc);
            }
        tb_cv_add_noise(frame, o->noise_sigma, o->seed * 7919ull + (unsigned long long)f);
        st = tb_cv_writer_write(wr, frame);
    }
    if (st == TB_OK) st = tb_cv_writer_close(wr);
    tb_cv_writer_destroy(wr);
    tb_cv_image_destroy(frame);
    free(rays);
    return st;
}
