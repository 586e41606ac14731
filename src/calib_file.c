// A pixel -> pool calibration as a file and a map, without pixels: the INI
// file (load, save), undistortion and the homography to pool metres, applied
// to tracks. Building one from images (the rim, surveyed points, a
// checkerboard) is video-tools/calib.c, in the video library; this part is in
// the core, so that every command that reads a calibrated track (batch,
// identify, discover) works without it.
#include "calib_int.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "csv.h"
#include "ini.h"
#include "outfile.h"

void tb_calib_destroy(tb_calib *c)
{
    if (!c) return;
    free(c->roi_xy);
    free(c);
}

void tb_calib_image_size(const tb_calib *c, int *width, int *height)
{
    *width = c->width;
    *height = c->height;
}

bool tb_calib_camera(const tb_calib *c, tb_camera *out)
{
    if (c->has_camera && out) *out = c->cam;
    return c->has_camera;
}

bool tb_calib_has_pool(const tb_calib *c) { return c->has_pool; }

int tb_calib_roi(const tb_calib *c, const double **xy)
{
    *xy = c->roi_xy;
    return c->roi_n;
}

// ---- camera model (OpenCV's): normalised coordinates <-> pixels ----

static void distort_norm(const tb_camera *k, double x, double y, double *u, double *v)
{
    double r2 = x * x + y * y;
    double rad = 1 + r2 * (k->k1 + r2 * (k->k2 + r2 * k->k3));
    double xd = x * rad + 2 * k->p1 * x * y + k->p2 * (r2 + 2 * x * x);
    double yd = y * rad + k->p1 * (r2 + 2 * y * y) + 2 * k->p2 * x * y;
    *u = k->fx * xd + k->cx;
    *v = k->fy * yd + k->cy;
}

// Inverse of distort_norm by fixed-point iteration (as cv::undistortPoints),
// result in undistorted pixels of the same camera matrix.
void tb_calib_undistort_px(const tb_camera *k, double u, double v, double *uu, double *vv)
{
    double x0 = (u - k->cx) / k->fx, y0 = (v - k->cy) / k->fy, x = x0, y = y0;
    for (int it = 0; it < 50; it++) {
        double r2 = x * x + y * y;
        double icd = 1 / (1 + r2 * (k->k1 + r2 * (k->k2 + r2 * k->k3)));
        double dx = 2 * k->p1 * x * y + k->p2 * (r2 + 2 * x * x);
        double dy = k->p1 * (r2 + 2 * y * y) + 2 * k->p2 * x * y;
        double nx = (x0 - dx) * icd, ny = (y0 - dy) * icd;
        double step = fabs(nx - x) + fabs(ny - y);
        x = nx;
        y = ny;
        if (step < 1e-14) break;
    }
    *uu = x * k->fx + k->cx;
    *vv = y * k->fy + k->cy;
}

void tb_calib_apply_h(const double H[9], double x, double y, double *X, double *Y)
{
    double w = H[6] * x + H[7] * y + H[8];
    *X = (H[0] * x + H[1] * y + H[2]) / w;
    *Y = (H[3] * x + H[4] * y + H[5]) / w;
}

bool tb_calib_invert3(const double a[9], double inv[9])
{
    double det = a[0] * (a[4] * a[8] - a[5] * a[7]) - a[1] * (a[3] * a[8] - a[5] * a[6]) + a[2] * (a[3] * a[7] - a[4] * a[6]);
    if (!isfinite(det) || fabs(det) < 1e-300) return false;
    inv[0] = (a[4] * a[8] - a[5] * a[7]) / det;
    inv[1] = (a[2] * a[7] - a[1] * a[8]) / det;
    inv[2] = (a[1] * a[5] - a[2] * a[4]) / det;
    inv[3] = (a[5] * a[6] - a[3] * a[8]) / det;
    inv[4] = (a[0] * a[8] - a[2] * a[6]) / det;
    inv[5] = (a[2] * a[3] - a[0] * a[5]) / det;
    inv[6] = (a[3] * a[7] - a[4] * a[6]) / det;
    inv[7] = (a[1] * a[6] - a[0] * a[7]) / det;
    inv[8] = (a[0] * a[4] - a[1] * a[3]) / det;
    return true;
}

void tb_calib_to_pool(const tb_calib *c, double px, double py, double *x_m, double *y_m)
{
    if (!c->has_pool || !isfinite(px) || !isfinite(py)) { *x_m = *y_m = NAN; return; }
    double u = px, v = py;
    if (c->has_camera) tb_calib_undistort_px(&c->cam, px, py, &u, &v);
    tb_calib_apply_h(c->H, u, v, x_m, y_m);
}

tb_status tb_calib_apply(const tb_calib *c, tb_traj *tr, const char *what)
{
    if (!c->has_pool)
        return tb_fail(TB_ERR_INPUT, "%s: the calibration holds only camera intrinsics, no pixel -> pool map", what);
    double *px = tr->col[TB_COL_PX], *py = tr->col[TB_COL_PY], *ok = tr->col[TB_COL_OK];
    if (!px || !py) return tb_fail(TB_ERR_INPUT, "%s: no px, py columns: nothing for the calibration to map", what);
    // tailbeat track records the image size; other trackers' files cannot be checked.
    const char *size = tb_traj_meta(tr, "image_size_px");
    if (size) {
        int w = 0, h = 0, end = 0;
        if (sscanf(size, "%dx%d%n", &w, &h, &end) != 2 || size[end] || w < 1 || h < 1)
            return tb_fail(TB_ERR_INPUT, "%s: image_size_px '%s' is not WIDTHxHEIGHT", what, size);
        if (w != c->width || h != c->height)
            return tb_fail(TB_ERR_INPUT, "%s: tracked in %dx%d images but the calibration is for %dx%d", what, w, h, c->width,
                           c->height);
    }
    tb_status st = tb_traj_add_col(tr, TB_COL_X);
    if (st == TB_OK) st = tb_traj_add_col(tr, TB_COL_Y);
    if (st) return st;
    double *x = tr->col[TB_COL_X], *y = tr->col[TB_COL_Y];
    for (size_t i = 0; i < tr->n; i++)
        if (isfinite(x[i]) || isfinite(y[i]))
            return tb_fail(TB_ERR_INPUT, "%s: already has pool x, y (sample %zu) and a calibration would replace them: "
                                         "ambiguous; give either the calibration or x, y", what, i + 1);
    for (size_t i = 0; i < tr->n; i++)
        if (!ok || ok[i] != 0) tb_calib_to_pool(c, px[i], py[i], &x[i], &y[i]);
    return tb_traj_set_meta(tr, "units", "x, y in pool metres (calibrated from px, py); px, py in pixels");
}

void tb_calib_to_image(const tb_calib *c, double x_m, double y_m, double *px, double *py)
{
    if (!c->has_pool) { *px = *py = NAN; return; }
    double u, v;
    tb_calib_apply_h(c->Hinv, x_m, y_m, &u, &v);
    if (c->has_camera) {
        const tb_camera *k = &c->cam;
        distort_norm(k, (u - k->cx) / k->fx, (v - k->cy) / k->fy, px, py);
    } else {
        *px = u;
        *py = v;
    }
}

// ---- the INI file ----

tb_status tb_calib_save(const tb_calib *c, const char *path)
{
    tb_outfile of;
    tb_status st = tb_out_open(&of, path);
    if (st) return st;
    FILE *f = of.f;
    fprintf(f, "; tailbeat calibration (tailbeat calib): pixel -> pool metres\n");
    fprintf(f, "[image]\nwidth = %d\nheight = %d\n", c->width, c->height);
    if (c->has_camera) {
        const tb_camera *k = &c->cam;
        fprintf(f, "\n[camera]          ; pinhole + OpenCV distortion, px\n");
        fprintf(f, "fx = %.12g\nfy = %.12g\ncx = %.12g\ncy = %.12g\n", k->fx, k->fy, k->cx, k->cy);
        fprintf(f, "k1 = %.12g\nk2 = %.12g\np1 = %.12g\np2 = %.12g\nk3 = %.12g\n", k->k1, k->k2, k->p1, k->p2, k->k3);
    }
    if (c->has_pool) {
        fprintf(f, "\n[pool]            ; homography from undistorted px to pool m (row major)\n");
        fprintf(f, "method = %s\n", c->method);
        if (isfinite(c->diameter_m)) fprintf(f, "diameter_m = %.12g\n", c->diameter_m);
        fprintf(f, "h =");
        for (int i = 0; i < 9; i++) fprintf(f, " %.17g", c->H[i]);
        fprintf(f, "\n");
        if (isfinite(c->rms_px)) fprintf(f, "rms_px = %.6g\n", c->rms_px);
        if (isfinite(c->rms_mm)) fprintf(f, "rms_mm = %.6g\n", c->rms_mm);
    }
    if (c->roi_n > 0) {
        fprintf(f, "\n[roi]             ; polygon, x y pairs in px\npolygon =");
        for (int i = 0; i < c->roi_n; i++) fprintf(f, " %.2f %.2f", c->roi_xy[2 * i], c->roi_xy[2 * i + 1]);
        fprintf(f, "\n");
    }
    return tb_out_commit(&of);
}

// Parses up to `max` numbers separated by blanks; returns how many, or -1.
static int parse_list(char *s, double *out, int max)
{
    int n = 0;
    char *save = NULL;
    for (char *tok = strtok_r(s, " \t,", &save); tok; tok = strtok_r(NULL, " \t,", &save)) {
        if (n == max) return -1;
        if (!tb_parse_double(tok, &out[n]) || !isfinite(out[n])) return -1;
        n++;
    }
    return n;
}

// Why a list of numbers was refused, when one of them is written in a form
// that is never accepted (hexadecimal, infinity): tb_number_note's text.
static const char *list_note(const char *s)
{
    char *copy = strdup(s), *save = NULL;
    const char *note = "";
    if (!copy) return note;
    for (char *tok = strtok_r(copy, " \t,", &save); tok && !note[0]; tok = strtok_r(NULL, " \t,", &save))
        note = tb_number_note(tok);
    free(copy);
    return note;
}


tb_status tb_calib_set_roi(tb_calib *c, const double *xy, int n)
{
    free(c->roi_xy);
    c->roi_xy = NULL;
    c->roi_n = 0;
    if (n <= 0) return TB_OK;
    c->roi_xy = malloc(sizeof(double) * 2 * (size_t)n);
    if (!c->roi_xy) return tb_fail(TB_ERR_NOMEM, "calibration: out of memory");
    memcpy(c->roi_xy, xy, sizeof(double) * 2 * (size_t)n);
    c->roi_n = n;
    return TB_OK;
}

tb_calib *tb_calib_new(void)
{
    tb_calib *c = calloc(1, sizeof *c);
    if (!c) return NULL;
    c->diameter_m = c->rms_px = c->rms_mm = NAN;
    return c;
}

// What tb_calib_load has read so far.
typedef struct calib_reader {
    tb_calib *c;
    double *roi;   // 2 MAX_ROI doubles
    int ncam;      // bits: fx, fy, cx, cy given
    bool have_h;
} calib_reader;

// [image] width / height: whole numbers of pixels. *ok false: no such key.
static tb_status image_key(tb_calib *c, const tb_ini *ini, const char *key, double x, bool *ok)
{
    if (strcmp(key, "width") == 0) c->width = (int)x;
    else if (strcmp(key, "height") == 0) c->height = (int)x;
    else { *ok = false; return TB_OK; }
    if (x < 1 || x > 100000 || x != floor(x))
        return tb_fail(TB_ERR_INPUT, "%s:%d: [image] %s must be a whole number of pixels, got %g", ini->path, ini->lineno, key, x);
    return TB_OK;
}

// [camera] intrinsics: fx and fy > 0. *ok false: no such key.
static tb_status camera_key(calib_reader *cr, const tb_ini *ini, const char *key, double x, bool *ok)
{
    tb_camera *cam = &cr->c->cam;
    double *dst = strcmp(key, "fx") == 0 ? &cam->fx : strcmp(key, "fy") == 0 ? &cam->fy
                : strcmp(key, "cx") == 0 ? &cam->cx : strcmp(key, "cy") == 0 ? &cam->cy
                : strcmp(key, "k1") == 0 ? &cam->k1 : strcmp(key, "k2") == 0 ? &cam->k2
                : strcmp(key, "k3") == 0 ? &cam->k3 : strcmp(key, "p1") == 0 ? &cam->p1
                : strcmp(key, "p2") == 0 ? &cam->p2 : NULL;
    if (!dst) { *ok = false; return TB_OK; }
    *dst = x;
    cr->ncam |= (dst == &cam->fx) | (dst == &cam->fy) << 1 | (dst == &cam->cx) << 2 | (dst == &cam->cy) << 3;
    if ((dst == &cam->fx || dst == &cam->fy) && !(x > 0))
        return tb_fail(TB_ERR_INPUT, "%s:%d: [camera] %s must be > 0, got %g", ini->path, ini->lineno, key, x);
    return TB_OK;
}

// The value of one key of a calibration file.
static tb_status calib_key(calib_reader *cr, const tb_ini *ini, const char *key, char *val)
{
    tb_calib *c = cr->c;
    const char *path = ini->path, *section = ini->section;
    int lineno = ini->lineno;
    bool pool = strcmp(section, "pool") == 0;
    if (pool && strcmp(key, "method") == 0) {
        if (strcmp(val, "circle") && strcmp(val, "ellipse") && strcmp(val, "homography"))
            return tb_fail(TB_ERR_INPUT, "%s:%d: [pool] method must be circle, ellipse or homography, got '%s'", path, lineno, val);
        snprintf(c->method, sizeof c->method, "%s", val);
        return TB_OK;
    }
    if (strcmp(section, "roi") == 0 && strcmp(key, "polygon") == 0) {
        const char *note = list_note(val);
        int n = parse_list(val, cr->roi, 2 * MAX_ROI);
        if (n < 6 || n % 2)
            return tb_fail(TB_ERR_INPUT, "%s:%d: [roi] polygon needs at least 3 x y pairs of finite numbers%s", path, lineno, note);
        return tb_calib_set_roi(c, cr->roi, n / 2);
    }
    if (pool && strcmp(key, "h") == 0) {
        const char *note = list_note(val);
        if (parse_list(val, c->H, 9) != 9) return tb_fail(TB_ERR_INPUT, "%s:%d: [pool] h needs 9 finite numbers%s", path, lineno, note);
        cr->have_h = true;
        return TB_OK;
    }
    double v[1];
    if (parse_list(val, v, 1) != 1)
        return tb_fail(TB_ERR_INPUT, "%s:%d: [%s] %s: '%s' is not a finite number%s", path, lineno, section, key, val,
                       tb_number_note(val));
    double x = v[0];
    bool ok = true;
    tb_status st = TB_OK;
    if (strcmp(section, "image") == 0) st = image_key(c, ini, key, x, &ok);
    else if (strcmp(section, "camera") == 0) st = camera_key(cr, ini, key, x, &ok);
    else if (pool) {
        if (strcmp(key, "diameter_m") == 0) c->diameter_m = x;
        else if (strcmp(key, "rms_px") == 0) c->rms_px = x;
        else if (strcmp(key, "rms_mm") == 0) c->rms_mm = x;
        else ok = false;
    } else ok = false;
    if (st == TB_OK && !ok) st = tb_fail(TB_ERR_INPUT, "%s:%d: unknown key '%s' in [%s]", path, lineno, key, section);
    return st;
}

// What the whole file must hold: the image size, a complete camera or none,
// and a pixel -> pool map or a camera.
static tb_status calib_complete(calib_reader *cr, const char *path)
{
    tb_calib *c = cr->c;
    if (c->width <= 0 || c->height <= 0) return tb_fail(TB_ERR_INPUT, "%s: [image] width and height are required", path);
    if (cr->ncam && cr->ncam != 15) return tb_fail(TB_ERR_INPUT, "%s: [camera] needs fx, fy, cx and cy", path);
    if (!cr->ncam && !cr->have_h) return tb_fail(TB_ERR_INPUT, "%s: neither [camera] nor [pool] h: not a calibration", path);
    if (cr->have_h && !c->method[0]) snprintf(c->method, sizeof c->method, "homography");
    if (cr->have_h && !tb_calib_invert3(c->H, c->Hinv)) return tb_fail(TB_ERR_INPUT, "%s: [pool] h is singular", path);
    c->has_camera = cr->ncam == 15;
    c->cam.width = c->width;
    c->cam.height = c->height;
    c->has_pool = cr->have_h;
    return TB_OK;
}

tb_status tb_calib_load(const char *path, tb_calib **out)
{
    static const char *const SECTIONS[] = {"image", "camera", "pool", "roi", NULL};
    *out = NULL;
    tb_ini ini;
    tb_status st = tb_ini_open(&ini, path, SECTIONS);
    if (st) return st;
    calib_reader cr = {.c = tb_calib_new(), .roi = malloc(sizeof(double) * 2 * MAX_ROI)};
    if (!cr.c || !cr.roi) st = tb_fail(TB_ERR_NOMEM, "%s: out of memory", path);
    char *key, *val;
    bool more = true;
    while (st == TB_OK && (st = tb_ini_next(&ini, &key, &val, &more)) == TB_OK && more) st = calib_key(&cr, &ini, key, val);
    if (st == TB_OK) st = calib_complete(&cr, path);
    tb_ini_close(&ini);
    free(cr.roi);
    if (st) { tb_calib_destroy(cr.c); return st; }
    *out = cr.c;
    return TB_OK;
}

