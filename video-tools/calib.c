// Building a pixel -> pool calibration from images: (a) the pool rim as a
// circle or an ellipse of a known diameter, (b) a homography from surveyed
// points, (c) camera intrinsics and lens distortion from a checkerboard clip,
// applied first. Every method ends as one map: undistort (camera, when
// present), then a homography H from undistorted pixels to pool metres. Pool
// frame: origin at the pool centre for (a), x to the image right, y to the
// image top. The map itself and its file are src/calib_file.c (core).
#include "calib_int.h"
#include "tailbeat/video.h"

#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#include "csv.h"
#include "cv_bridge.h"

// ---- building a calibration ----

static bool is_image_path(const char *p)
{
    const char *dot = strrchr(p, '.');
    if (!dot) return false;
    return !strcasecmp(dot, ".png") || !strcasecmp(dot, ".jpg") || !strcasecmp(dot, ".jpeg") || !strcasecmp(dot, ".bmp") ||
           !strcasecmp(dot, ".tif") || !strcasecmp(dot, ".tiff");
}

// A grey still of the scene: the image itself, or a video's median background.
static tb_status load_still(const char *path, tb_cv_image **out)
{
    if (is_image_path(path)) {
        tb_status st = tb_cv_imread(path, true, out);
        if (st) tb_error_prefix("calib");
        return st;
    }
    tb_cv_reader *r = NULL;
    tb_status st = tb_cv_reader_open(path, &r);
    int w = 0, h = 0;
    double noise;
    if (st == TB_OK) { tb_cv_reader_info(r, &w, &h, NULL, NULL); st = tb_cv_image_create(w, h, 1, TB_CV_U8, out); }
    if (st == TB_OK) st = tb_cv_median_background(r, 25, *out, &noise);
    tb_cv_reader_destroy(r);
    return st;
}

static double bilinear(const unsigned char *d, size_t stride, int w, int h, double x, double y)
{
    if (!(x >= 0 && y >= 0 && x <= w - 1.001 && y <= h - 1.001)) return NAN;
    int ix = (int)x, iy = (int)y;
    double fx = x - ix, fy = y - iy;
    const unsigned char *p = d + (size_t)iy * stride + ix;
    return (1 - fy) * ((1 - fx) * p[0] + fx * p[1]) + fy * ((1 - fx) * p[stride] + fx * p[stride + 1]);
}

// Parabolic sub-sample position of the maximum of f around index i.
static double subsample_peak(const double *f, int i)
{
    double a = f[i - 1], b = f[i], c = f[i + 1], den = a - 2 * b + c;
    return den < 0 ? i + 0.5 * (a - c) / den : i;
}

enum { RIM_ANGLES = 360, RIM_STEPS = 161 };

// Rim points along rays from a coarse circle: the crest of a bright rim line
// when the pool has one, else the strongest edge. Returns the number found.
static int rim_points(const tb_cv_image *grey, double cx, double cy, double r, double *xs, double *ys)
{
    int w, h;
    size_t stride;
    tb_cv_image_info(grey, &w, &h, NULL);
    const unsigned char *d = tb_cv_image_cdata(grey, &stride);
    double prof[RIM_STEPS], grad[RIM_STEPS];
    double s0 = 0.85 * r, ds = 0.3 * r / (RIM_STEPS - 1);
    int n = 0, ridges = 0;
    double crest[RIM_ANGLES], edge[RIM_ANGLES];
    for (int a = 0; a < RIM_ANGLES; a++) {
        double th = 2 * M_PI * a / RIM_ANGLES, c = cos(th), s = sin(th);
        bool inside = true;
        for (int k = 0; k < RIM_STEPS; k++) {
            prof[k] = bilinear(d, stride, w, h, cx + (s0 + k * ds) * c, cy + (s0 + k * ds) * s);
            if (isnan(prof[k])) inside = false;
        }
        crest[a] = edge[a] = NAN;
        if (!inside) continue;
        int kr = -1, kg = -1;
        double best_r = 0, best_g = 0;
        int off = (int)ceil(3.0 / ds); // a rim line is a few pixels wide
        for (int k = 1; k < RIM_STEPS - 1; k++) {
            grad[k] = fabs(prof[k + 1] - prof[k - 1]) / (2 * ds);
            if (grad[k] > best_g) { best_g = grad[k]; kg = k; }
            if (k - 2 * off < 0 || k + 2 * off >= RIM_STEPS) continue;
            double lo = fmax((prof[k - off] + prof[k - 2 * off]) / 2, (prof[k + off] + prof[k + 2 * off]) / 2);
            if (prof[k] - lo > best_r) { best_r = prof[k] - lo; kr = k; }
        }
        if (kr > 0 && best_r > 6) { crest[a] = s0 + subsample_peak(prof, kr) * ds; ridges++; }
        if (kg > 1 && kg < RIM_STEPS - 2) edge[a] = s0 + subsample_peak(grad, kg) * ds;
    }
    bool use_ridge = ridges > RIM_ANGLES / 2;
    for (int a = 0; a < RIM_ANGLES; a++) {
        double rho = use_ridge ? crest[a] : edge[a];
        if (isnan(rho)) continue;
        double th = 2 * M_PI * a / RIM_ANGLES;
        xs[n] = cx + rho * cos(th);
        ys[n] = cy + rho * sin(th);
        n++;
    }
    return n;
}

// Circle through points: algebraic (Kasa) fit refined by Gauss-Newton on the
// orthogonal distances. c = {cx, cy, r}.
static bool fit_circle(const double *x, const double *y, const unsigned char *use, int n, double c[3])
{
    double mx = 0, my = 0;
    int m = 0;
    for (int i = 0; i < n; i++) if (use[i]) { mx += x[i]; my += y[i]; m++; }
    if (m < 3) return false;
    mx /= m;
    my /= m;
    double suu = 0, suv = 0, svv = 0, suuu = 0, svvv = 0, suvv = 0, svuu = 0;
    for (int i = 0; i < n; i++) {
        if (!use[i]) continue;
        double u = x[i] - mx, v = y[i] - my;
        suu += u * u; suv += u * v; svv += v * v;
        suuu += u * u * u; svvv += v * v * v; suvv += u * v * v; svuu += v * u * u;
    }
    double det = suu * svv - suv * suv;
    if (fabs(det) < 1e-12) return false;
    double bu = 0.5 * (suuu + suvv), bv = 0.5 * (svvv + svuu);
    double uc = (bu * svv - bv * suv) / det, vc = (suu * bv - suv * bu) / det;
    c[0] = uc + mx;
    c[1] = vc + my;
    c[2] = sqrt(uc * uc + vc * vc + (suu + svv) / m);
    for (int it = 0; it < 20; it++) {
        double A[3][3] = {{0}}, g[3] = {0};
        for (int i = 0; i < n; i++) {
            if (!use[i]) continue;
            double dx = x[i] - c[0], dy = y[i] - c[1], d = hypot(dx, dy);
            if (d == 0) continue;
            double J[3] = {-dx / d, -dy / d, -1}, res = d - c[2];
            for (int a = 0; a < 3; a++) {
                g[a] += J[a] * res;
                for (int b = 0; b < 3; b++) A[a][b] += J[a] * J[b];
            }
        }
        double Ai[9], Af[9] = {A[0][0], A[0][1], A[0][2], A[1][0], A[1][1], A[1][2], A[2][0], A[2][1], A[2][2]};
        if (!tb_calib_invert3(Af, Ai)) break;
        double step = 0;
        for (int a = 0; a < 3; a++) {
            double da = -(Ai[3 * a] * g[0] + Ai[3 * a + 1] * g[1] + Ai[3 * a + 2] * g[2]);
            c[a] += da;
            step += fabs(da);
        }
        if (step < 1e-10) break;
    }
    return isfinite(c[0]) && isfinite(c[1]) && c[2] > 0;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

// Pool map from the rim (method a): points are undistorted px.
static tb_status calib_from_rim(tb_calib *c, const tb_calib_opts *o, const double *x, const double *y, int n,
                                tb_calib_report *rep)
{
    const double R = o->pool_diameter_m / 2;
    unsigned char *use = malloc((size_t)n);
    double *res = malloc(sizeof(double) * (size_t)n);
    tb_status st = (use && res) ? TB_OK : tb_fail(TB_ERR_NOMEM, "calib: out of memory");
    double circ[3] = {0};
    if (st == TB_OK) {
        memset(use, 1, (size_t)n);
        // Two passes: fit, drop points beyond 4 robust SDs (a ladder, a shadow), refit.
        for (int pass = 0; pass < 2 && st == TB_OK; pass++) {
            if (!fit_circle(x, y, use, n, circ)) { st = tb_fail(TB_ERR_INPUT, "calib: the rim points do not fit a circle"); break; }
            int m = 0;
            for (int i = 0; i < n; i++) if (use[i]) res[m++] = fabs(hypot(x[i] - circ[0], y[i] - circ[1]) - circ[2]);
            qsort(res, (size_t)m, sizeof(double), cmp_double);
            double lim = fmax(0.5, 4 * 1.4826 * res[m / 2]);
            for (int i = 0; i < n; i++) use[i] = fabs(hypot(x[i] - circ[0], y[i] - circ[1]) - circ[2]) <= lim;
        }
    }
    double H[9] = {0};
    double ecx = 0, ecy = 0, ea = 0, eb = 0, eang = 0;
    if (st == TB_OK && o->ellipse) {
        int m = 0;
        for (int i = 0; i < n; i++) if (use[i]) m++;
        double *xx = malloc(sizeof(double) * (size_t)m), *yy = malloc(sizeof(double) * (size_t)m);
        if (!xx || !yy) st = tb_fail(TB_ERR_NOMEM, "calib: out of memory");
        else {
            m = 0;
            for (int i = 0; i < n; i++) if (use[i]) { xx[m] = x[i]; yy[m] = y[i]; m++; }
            st = tb_cv_fit_ellipse(xx, yy, m, &ecx, &ecy, &ea, &eb, &eang);
        }
        free(xx);
        free(yy);
        if (st == TB_OK) {
            // pool = flipY * Rot(ang) * diag(2R/a, 2R/b) * Rot(-ang) * (p - centre)
            double ca = cos(eang), sa = sin(eang), sA = 2 * R / ea, sB = 2 * R / eb;
            double M00 = ca * ca * sA + sa * sa * sB, M01 = ca * sa * (sA - sB), M11 = sa * sa * sA + ca * ca * sB;
            double M[4] = {M00, M01, M01, M11};
            H[0] = M[0]; H[1] = M[1]; H[2] = -(M[0] * ecx + M[1] * ecy);
            H[3] = -M[2]; H[4] = -M[3]; H[5] = (M[2] * ecx + M[3] * ecy);
            H[8] = 1;
        }
    } else if (st == TB_OK) {
        double s = circ[2] / R; // px per m
        H[0] = 1 / s; H[2] = -circ[0] / s;
        H[4] = -1 / s; H[5] = circ[1] / s;
        H[8] = 1;
    }
    if (st == TB_OK) {
        memcpy(c->H, H, sizeof H);
        if (!tb_calib_invert3(c->H, c->Hinv)) st = tb_fail(TB_ERR_INPUT, "calib: degenerate rim fit");
    }
    if (st == TB_OK) {
        // Reprojection: each rim point against the rim in pool metres, and
        // back in pixels through the local scale.
        double scale = o->ellipse ? sqrt(ea * eb) / (2 * R) : circ[2] / R;
        double ss = 0, smax = 0;
        int m = 0;
        for (int i = 0; i < n; i++) {
            if (!use[i]) continue;
            double X, Y;
            tb_calib_apply_h(c->H, x[i], y[i], &X, &Y);
            double e = fabs(hypot(X, Y) - R);
            ss += e * e;
            if (e * scale > smax) smax = e * scale;
            m++;
        }
        c->rms_mm = 1e3 * sqrt(ss / m);
        c->rms_px = c->rms_mm * 1e-3 * scale;
        c->has_pool = true;
        c->diameter_m = o->pool_diameter_m;
        snprintf(c->method, sizeof c->method, "%s", o->ellipse ? "ellipse" : "circle");
        rep->npoints = m;
        rep->max_px = smax;
        rep->scale_px_per_m = scale;
    }
    free(use);
    free(res);
    return st;
}

// Surveyed points (method b): CSV px,py,x,y.
static tb_status read_points(const char *path, double **img, double **pool, int *n)
{
    tb_csv csv;
    tb_status st = tb_csv_open(&csv, path);
    if (st) return st;
    int ic[4] = {tb_csv_col(&csv, "px"), tb_csv_col(&csv, "py"), tb_csv_col(&csv, "x"), tb_csv_col(&csv, "y")};
    if (ic[0] < 0 || ic[1] < 0 || ic[2] < 0 || ic[3] < 0) {
        st = tb_fail(TB_ERR_INPUT, "%s:%d: columns px, py, x, y are required", path, csv.line);
        tb_csv_close(&csv);
        return st;
    }
    size_t cap = 16;
    int m = 0;
    *img = malloc(sizeof(double) * 2 * cap);
    *pool = malloc(sizeof(double) * 2 * cap);
    if (!*img || !*pool) st = tb_fail(TB_ERR_NOMEM, "%s: out of memory", path);
    bool eof = false;
    while (st == TB_OK) {
        if ((st = tb_csv_next(&csv, &eof)) || eof) break;
        if ((size_t)m == cap) {
            cap *= 2;
            double *a = realloc(*img, sizeof(double) * 2 * cap), *b = a ? realloc(*pool, sizeof(double) * 2 * cap) : NULL;
            if (a) *img = a;
            if (b) *pool = b;
            if (!a || !b) { st = tb_fail(TB_ERR_NOMEM, "%s: out of memory", path); break; }
        }
        double v[4];
        for (int k = 0; k < 4 && st == TB_OK; k++) st = tb_csv_num(&csv, ic[k], false, &v[k]);
        if (st) break;
        (*img)[2 * m] = v[0];
        (*img)[2 * m + 1] = v[1];
        (*pool)[2 * m] = v[2];
        (*pool)[2 * m + 1] = v[3];
        m++;
    }
    if (st == TB_OK && m < 4) st = tb_fail(TB_ERR_INPUT, "%s: %d points, a homography needs at least 4", path, m);
    // A repeated mark leaves fewer distinct points than the count suggests;
    // with 4 the homography is then underdetermined and any fit "succeeds".
    const double *I = *img, *P = *pool;
    for (int i = 1; st == TB_OK && i < m; i++)
        for (int j = 0; j < i; j++)
            if (hypot(I[2 * i] - I[2 * j], I[2 * i + 1] - I[2 * j + 1]) < 0.5 ||
                hypot(P[2 * i] - P[2 * j], P[2 * i + 1] - P[2 * j + 1]) < 1e-6) {
                st = tb_fail(TB_ERR_INPUT, "%s: point %d repeats point %d (same image or pool position)", path, i + 1, j + 1);
                break;
            }
    // Exactly 4 points: no 3 of them on one line, in the image or in the pool.
    for (int a = 0; st == TB_OK && m == 4 && a < 4; a++) {
        int q[3], k = 0;
        for (int i = 0; i < 4; i++) if (i != a) q[k++] = i;
        for (int w = 0; w < 2 && st == TB_OK; w++) {
            const double *X = w ? P : I;
            double ux = X[2 * q[1]] - X[2 * q[0]], uy = X[2 * q[1] + 1] - X[2 * q[0] + 1];
            double vx = X[2 * q[2]] - X[2 * q[0]], vy = X[2 * q[2] + 1] - X[2 * q[0] + 1];
            if (fabs(ux * vy - uy * vx) <= 1e-6 * (ux * ux + uy * uy + vx * vx + vy * vy))
                st = tb_fail(TB_ERR_INPUT, "%s: points %d, %d, %d lie on one line (%s); 4 points need no 3 collinear", path,
                             q[0] + 1, q[1] + 1, q[2] + 1, w ? "pool" : "image");
        }
    }
    tb_csv_close(&csv);
    *n = m;
    return st;
}

static tb_status calib_from_points(tb_calib *c, const tb_calib_opts *o, tb_calib_report *rep)
{
    double *img = NULL, *pool = NULL, *und = NULL;
    int n = 0;
    tb_status st = read_points(o->points_path, &img, &pool, &n);
    if (st == TB_OK && !(und = malloc(sizeof(double) * 2 * (size_t)n))) st = tb_fail(TB_ERR_NOMEM, "calib: out of memory");
    for (int i = 0; st == TB_OK && i < n; i++) {
        if (img[2 * i] < -0.5 || img[2 * i + 1] < -0.5 || img[2 * i] > c->width - 0.5 || img[2 * i + 1] > c->height - 0.5) {
            st = tb_fail(TB_ERR_INPUT, "%s: point %d (%.1f, %.1f) px is outside the %dx%d image", o->points_path, i + 1,
                         img[2 * i], img[2 * i + 1], c->width, c->height);
            break;
        }
        und[2 * i] = img[2 * i];
        und[2 * i + 1] = img[2 * i + 1];
        if (c->has_camera) tb_calib_undistort_px(&c->cam, img[2 * i], img[2 * i + 1], &und[2 * i], &und[2 * i + 1]);
    }
    if (st == TB_OK) st = tb_cv_find_homography(und, pool, n, c->H);
    if (st == TB_OK && !tb_calib_invert3(c->H, c->Hinv)) st = tb_fail(TB_ERR_INPUT, "%s: degenerate homography", o->points_path);
    if (st == TB_OK) {
        c->has_pool = true;
        snprintf(c->method, sizeof c->method, "homography");
        double spx = 0, smm = 0, mx = 0;
        for (int i = 0; i < n; i++) {
            double px, py, X, Y;
            tb_calib_to_image(c, pool[2 * i], pool[2 * i + 1], &px, &py);
            tb_calib_to_pool(c, img[2 * i], img[2 * i + 1], &X, &Y);
            double e = hypot(px - img[2 * i], py - img[2 * i + 1]);
            spx += e * e;
            if (e > mx) mx = e;
            e = hypot(X - pool[2 * i], Y - pool[2 * i + 1]) * 1e3;
            smm += e * e;
        }
        c->rms_px = sqrt(spx / n);
        c->rms_mm = sqrt(smm / n);
        rep->npoints = n;
        rep->max_px = mx;
        double x0, y0, x1, y1, cxp = c->width / 2.0, cyp = c->height / 2.0;
        tb_calib_to_pool(c, cxp - 5, cyp, &x0, &y0);
        tb_calib_to_pool(c, cxp + 5, cyp, &x1, &y1);
        rep->scale_px_per_m = 10 / hypot(x1 - x0, y1 - y0);
    }
    free(img);
    free(pool);
    free(und);
    return st;
}

static tb_status camera_from_checkerboard(const tb_calib_opts *o, tb_camera *cam, tb_calib_report *rep)
{
    tb_cv_chessboard *cb = NULL;
    tb_cv_reader *r = NULL;
    tb_cv_image *frame = NULL;
    int w = 0, h = 0;
    bool found = false;
    tb_status st = tb_cv_chessboard_create(o->board_cols, o->board_rows, o->square_m, &cb);
    if (st == TB_OK && is_image_path(o->checkerboard)) {
        if ((st = tb_cv_imread(o->checkerboard, true, &frame)) == TB_OK) {
            tb_cv_image_info(frame, &w, &h, NULL);
            st = tb_cv_chessboard_add(cb, frame, &found);
        }
    } else if (st == TB_OK) {
        long nf = 0;
        st = tb_cv_reader_open(o->checkerboard, &r);
        if (st == TB_OK) { tb_cv_reader_info(r, &w, &h, NULL, &nf); st = tb_cv_image_create(w, h, 1, TB_CV_U8, &frame); }
        // At most about 80 attempts and 40 views: enough for the fit and fast.
        long stride = nf > 80 ? nf / 80 : 1;
        for (long k = 0; st == TB_OK && tb_cv_chessboard_views(cb) < 40; k++) {
            bool eof = false;
            double t;
            if ((st = tb_cv_reader_read(r, frame, &t, &eof)) || eof) break;
            if (k % stride == 0) st = tb_cv_chessboard_add(cb, frame, &found);
        }
    }
    if (st == TB_OK) {
        tb_cv_camera cc;
        st = tb_cv_chessboard_calibrate(cb, w, h, o->nradial, false, &cc, &rep->camera_rms_px);
        if (st) tb_error_prefix(o->checkerboard);
        else {
            *cam = (tb_camera){cc.fx, cc.fy, cc.cx, cc.cy, cc.k1, cc.k2, cc.p1, cc.p2, cc.k3, w, h};
            rep->camera_views = tb_cv_chessboard_views(cb);
        }
    }
    tb_cv_image_destroy(frame);
    tb_cv_reader_destroy(r);
    tb_cv_chessboard_destroy(cb);
    return st;
}

tb_status tb_calib_create(const tb_calib_opts *o, tb_calib **out, tb_calib_report *rep)
{
    *out = NULL;
    memset(rep, 0, sizeof *rep);
    rep->rms_px = rep->rms_mm = rep->max_px = rep->camera_rms_px = rep->scale_px_per_m = NAN;
    if (o->rim_source && o->points_path) return tb_fail(TB_ERR_USAGE, "calib: give the rim or surveyed points, not both");
    if (!o->rim_source && !o->points_path && !o->checkerboard && !o->camera_path)
        return tb_fail(TB_ERR_USAGE, "calib: nothing to calibrate from (rim, points, checkerboard or camera)");
    if (o->checkerboard && o->camera_path) return tb_fail(TB_ERR_USAGE, "calib: give a checkerboard or a camera file, not both");
    if (!(o->pool_diameter_m > 0) || !isfinite(o->pool_diameter_m))
        return tb_fail(TB_ERR_INPUT, "calib: pool diameter must be a positive number of metres, got %g", o->pool_diameter_m);
    if (o->nradial < 1 || o->nradial > 3) return tb_fail(TB_ERR_INPUT, "calib: radial terms must be 1-3, got %d", o->nradial);
    tb_calib *c = tb_calib_new();
    tb_calib *cam_file = NULL;
    tb_cv_image *still = NULL;
    double *xs = NULL, *ys = NULL;
    tb_status st = c ? TB_OK : tb_fail(TB_ERR_NOMEM, "calib: out of memory");
    if (st == TB_OK && o->camera_path) {
        if ((st = tb_calib_load(o->camera_path, &cam_file)) == TB_OK && !tb_calib_camera(cam_file, &c->cam))
            st = tb_fail(TB_ERR_INPUT, "%s: has no [camera] section", o->camera_path);
        if (st == TB_OK) { c->has_camera = true; c->width = c->cam.width; c->height = c->cam.height; }
    }
    if (st == TB_OK && o->checkerboard && (st = camera_from_checkerboard(o, &c->cam, rep)) == TB_OK) {
        c->has_camera = true;
        c->width = c->cam.width;
        c->height = c->cam.height;
    }
    if (st == TB_OK && o->rim_source) {
        int w, h;
        double cx, cy, r;
        if ((st = load_still(o->rim_source, &still)) == TB_OK) tb_cv_image_info(still, &w, &h, NULL);
        if (st == TB_OK && c->width && (w != c->width || h != c->height))
            st = tb_fail(TB_ERR_INPUT, "%s: image is %dx%d but the camera calibration is for %dx%d", o->rim_source, w, h, c->width, c->height);
        if (st == TB_OK) { c->width = w; c->height = h; }
        int m = w < h ? w : h, M = w > h ? w : h;
        if (st == TB_OK && (st = tb_cv_find_circle(still, 0.25 * m, 0.75 * M, &cx, &cy, &r))) tb_error_prefix(o->rim_source);
        if (st == TB_OK) {
            xs = malloc(sizeof(double) * RIM_ANGLES);
            ys = malloc(sizeof(double) * RIM_ANGLES);
            if (!xs || !ys) st = tb_fail(TB_ERR_NOMEM, "calib: out of memory");
        }
        int n = 0;
        if (st == TB_OK && (n = rim_points(still, cx, cy, r, xs, ys)) < RIM_ANGLES / 4)
            st = tb_fail(TB_ERR_INPUT, "%s: the pool rim is visible at only %d of %d angles", o->rim_source, n, RIM_ANGLES);
        if (st == TB_OK) {
            // ROI: the rim as seen (distorted px), 3 % larger, every 5 degrees.
            double roi[2 * 72];
            int k = 0;
            for (int i = 0; i < n && k < 72; i += (n + 71) / 72, k++) {
                roi[2 * k] = cx + 1.03 * (xs[i] - cx);
                roi[2 * k + 1] = cy + 1.03 * (ys[i] - cy);
            }
            st = tb_calib_set_roi(c, roi, k);
            for (int i = 0; st == TB_OK && c->has_camera && i < n; i++) tb_calib_undistort_px(&c->cam, xs[i], ys[i], &xs[i], &ys[i]);
        }
        if (st == TB_OK) st = calib_from_rim(c, o, xs, ys, n, rep);
    }
    if (st == TB_OK && o->points_path) {
        if (!c->width) { c->width = o->width; c->height = o->height; }
        if (c->width <= 0 || c->height <= 0)
            st = tb_fail(TB_ERR_USAGE, "calib: the image size is needed with --points alone (give --video or --image-size)");
        else if (o->width > 0 && (o->width != c->width || o->height != c->height))
            st = tb_fail(TB_ERR_INPUT, "calib: image size %dx%d does not match the camera calibration %dx%d", o->width, o->height,
                         c->width, c->height);
        if (st == TB_OK) st = calib_from_points(c, o, rep);
    }
    if (st == TB_OK && o->roi_xy && o->roi_npts >= 3) st = tb_calib_set_roi(c, o->roi_xy, o->roi_npts);
    if (st == TB_OK) {
        c->cam.width = c->width;
        c->cam.height = c->height;
        snprintf(rep->method, sizeof rep->method, "%s", c->has_pool ? c->method : "camera");
        rep->rms_px = c->rms_px;
        rep->rms_mm = c->rms_mm;
        rep->has_camera = c->has_camera;
        rep->camera = c->cam;
    }
    free(xs);
    free(ys);
    tb_cv_image_destroy(still);
    tb_calib_destroy(cam_file);
    if (st) { tb_calib_destroy(c); return st; }
    *out = c;
    return TB_OK;
}
