// Background-subtraction tracker for one target (an LED on the robot, or a
// dark animal with --dark-target):
//   background  per-pixel median of frames sampled across the video (or MOG2)
//   ROI         the pool found as the dominant circle, or a given polygon
//   detection   difference > threshold, connected components, centroid
//               weighted by the difference, area and peak recorded
//   tracking    after the first fix only a window around the position
//               predicted from the recent motion is searched, and a blob is
//               accepted only within the distance the target can travel at
//               the maximum speed, so a reflection or glare cannot capture
//               the track; after `lost_after_s` without a fix, the whole ROI.
// Frames without a fix are written with ok = 0 and no position: nothing is
// interpolated. Times are the frames' presentation timestamps.
#include "tailbeat/video.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "cv_bridge.h"

enum { MAX_BLOBS = 32, ROI_VERTICES = 72, TRAIL = 90 };

static double now_s(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

// Where to search in the frame at time t and what was found there.
typedef struct search {
    bool tracking;     // searching a window around the prediction (else the whole ROI)
    double pxp, pyp;   // predicted position (px)
    double gate;       // distance the target can have travelled (px)
    int found;         // index of the accepted blob, -1: none
    tb_cv_blob blobs[MAX_BLOBS];
} search;

// Everything one run owns (released in one place) and the run's state,
// shared by its stages.
typedef struct tracker {
    tb_track_opts o;
    const char *video;
    const tb_calib *calib;
    tb_traj *out;
    tb_track_summary *sum;
    double t_start;               // wall clock at the start (s)
    int w, h;                     // frame size (px)
    double fps, dt_nom;           // declared frame rate and its interval (s)
    long nfr;                     // frames the file declares (-1: unknown)
    bool overlay_video;           // an overlay video (not a .png summary)
    int polarity;                 // +1 bright target, -1 dark
    bool have;                    // a fix to predict from
    double lx, ly, lt;            // last fix, px and s
    double vx, vy;                // smoothed velocity, px/s
    double extent;                // size of the last blob, px
    double prev_t, first_gap_t;   // time of the previous frame, before the first gap (s)
    long frame_no, gaps, untimed; // frames read, gaps in their times, frames without a time
    const char *stop;             // why the video stopped being readable (NULL: it did not)
    char stopmsg[256];
    search search;
    tb_cv_reader *reader;
    tb_cv_image *frame, *bg, *diff, *mask, *overlay;
    tb_cv_blobber *blobber;
    tb_cv_mog2 *mog2;
    tb_cv_writer *writer;
    double roi[2 * ROI_VERTICES + 2 * 1024];
    int roi_n;
    tb_cv_rect roi_box;
    double trail[2 * TRAIL];
    int trail_n;
} tracker;

static void tracker_free(tracker *k)
{
    tb_cv_writer_destroy(k->writer);
    tb_cv_mog2_destroy(k->mog2);
    tb_cv_blobber_destroy(k->blobber);
    tb_cv_image_destroy(k->overlay);
    tb_cv_image_destroy(k->mask);
    tb_cv_image_destroy(k->diff);
    tb_cv_image_destroy(k->bg);
    tb_cv_image_destroy(k->frame);
    tb_cv_reader_destroy(k->reader);
}

static bool ends_with(const char *s, const char *suffix)
{
    size_t a = strlen(s), b = strlen(suffix);
    return a >= b && strcasecmp(s + a - b, suffix) == 0;
}

static tb_cv_rect clip(tb_cv_rect r, tb_cv_rect within)
{
    int x0 = r.x > within.x ? r.x : within.x, y0 = r.y > within.y ? r.y : within.y;
    int x1 = r.x + r.w < within.x + within.w ? r.x + r.w : within.x + within.w;
    int y1 = r.y + r.h < within.y + within.h ? r.y + r.h : within.y + within.h;
    tb_cv_rect o = {x0, y0, x1 > x0 ? x1 - x0 : 0, y1 > y0 ? y1 - y0 : 0};
    return o;
}

static const unsigned char GREEN[3] = {60, 220, 60}, RED[3] = {40, 40, 230}, CYAN[3] = {220, 200, 40},
                           WHITE[3] = {230, 230, 230};

static void draw_roi(tracker *k, tb_cv_image *im)
{
    for (int i = 0; i < k->roi_n; i++) {
        int j = (i + 1) % k->roi_n;
        tb_cv_draw_line(im, k->roi[2 * i], k->roi[2 * i + 1], k->roi[2 * j], k->roi[2 * j + 1], CYAN, 1);
    }
}

static void progress(long done, long total, double t0)
{
    double el = now_s() - t0;
    if (total > 0) {
        int w = 30, fill = (int)(w * (double)done / (double)total);
        if (fill > w) fill = w;
        fprintf(stderr, "\rtrack [%.*s%*s] %3d%% %ld/%ld frames %.0f fps ", fill, "##############################", w - fill, "",
                (int)(100.0 * (double)done / (double)total), done, total, el > 0 ? (double)done / el : 0.0);
    } else {
        fprintf(stderr, "\rtrack %ld frames %.0f fps ", done, el > 0 ? (double)done / el : 0.0);
    }
}

// ROI: the given polygon, the calibration's, the dominant circle, or none.
static tb_status setup_roi(tracker *k, const tb_track_opts *o, const tb_calib *calib, int w, int h, tb_track_summary *sum,
                           const char *video)
{
    const double *xy = NULL;
    int n = 0;
    if (o->roi_xy && o->roi_npts >= 3) { xy = o->roi_xy; n = o->roi_npts; }
    else if (calib) n = tb_calib_roi(calib, &xy);
    if (!o->roi_full_frame && n < 3) {
        double cx, cy, r;
        int m = w < h ? w : h, M = w > h ? w : h;
        if (tb_cv_find_circle(k->bg, 0.25 * m, 0.75 * M, &cx, &cy, &r) == TB_OK) {
            // A little larger than the rim: a target at the wall stays inside.
            r *= 1.04;
            for (int i = 0; i < ROI_VERTICES; i++) {
                k->roi[2 * i] = cx + r * cos(2 * M_PI * i / ROI_VERTICES);
                k->roi[2 * i + 1] = cy + r * sin(2 * M_PI * i / ROI_VERTICES);
            }
            k->roi_n = ROI_VERTICES;
            sum->roi_cx = cx;
            sum->roi_cy = cy;
            sum->roi_r = r;
        } else {
            tb_clear_error();
            if (!o->quiet) fprintf(stderr, "tailbeat track: %s: no pool rim found; searching the whole frame\n", video);
        }
    } else if (!o->roi_full_frame) {
        if (n > 1024) n = 1024;
        memcpy(k->roi, xy, sizeof(double) * 2 * (size_t)n);
        k->roi_n = n;
    }
    tb_cv_rect full = {0, 0, w, h};
    k->roi_box = full;
    if (k->roi_n < 3) return TB_OK;
    double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
    for (int i = 0; i < k->roi_n; i++) {
        x0 = fmin(x0, k->roi[2 * i]); x1 = fmax(x1, k->roi[2 * i]);
        y0 = fmin(y0, k->roi[2 * i + 1]); y1 = fmax(y1, k->roi[2 * i + 1]);
    }
    // Clamped to just beyond the frame first: a far-off vertex (a polygon in
    // other units, say) must not overflow the conversion to int.
    x0 = fmin(fmax(x0, -2.0), w + 2.0); x1 = fmin(fmax(x1, -2.0), w + 2.0);
    y0 = fmin(fmax(y0, -2.0), h + 2.0); y1 = fmin(fmax(y1, -2.0), h + 2.0);
    tb_cv_rect b = {(int)floor(x0) - 1, (int)floor(y0) - 1, (int)ceil(x1 - x0) + 3, (int)ceil(y1 - y0) + 3};
    k->roi_box = clip(b, full);
    if (k->roi_box.w < 2 || k->roi_box.h < 2)
        return tb_fail(TB_ERR_INPUT, "%s: the region of interest lies outside the %dx%d frame", video, w, h);
    tb_status st = tb_cv_image_create(w, h, 1, TB_CV_U8, &k->mask);
    if (st == TB_OK) st = tb_cv_fill_polygon(k->mask, k->roi, k->roi_n);
    return st;
}

// Overlay summary image: the background, the ROI and the whole track.
static tb_status write_png_overlay(tracker *k, const tb_traj *out, const char *path, const tb_track_summary *sum)
{
    int w, h;
    tb_cv_image_info(k->bg, &w, &h, NULL);
    tb_status st = tb_cv_image_create(w, h, 3, TB_CV_U8, &k->overlay);
    if (st == TB_OK) st = tb_cv_image_convert(k->bg, k->overlay);
    if (st) return st;
    draw_roi(k, k->overlay);
    const double *px = out->col[TB_COL_PX], *py = out->col[TB_COL_PY], *ok = out->col[TB_COL_OK];
    for (size_t i = 1; i < out->n; i++)
        if (ok[i] > 0.5 && ok[i - 1] > 0.5) tb_cv_draw_line(k->overlay, px[i - 1], py[i - 1], px[i], py[i], GREEN, 1);
    for (size_t i = 0; i < out->n; i++)
        if (ok[i] > 0.5) { tb_cv_draw_circle(k->overlay, px[i], py[i], 3, WHITE, 1); break; }
    char txt[160];
    snprintf(txt, sizeof txt, "%ld frames, %ld detected (%.1f %%), threshold %.0f", sum->frames, sum->detected,
             sum->frames ? 100.0 * (double)sum->detected / (double)sum->frames : 0.0, sum->threshold);
    tb_cv_draw_text(k->overlay, 8, 18, txt, WHITE);
    return tb_cv_imwrite(path, k->overlay);
}

tb_status tb_video_size(const char *video, int *width, int *height)
{
    tb_cv_reader *r = NULL;
    tb_status st = tb_cv_reader_open(video, &r);
    if (st == TB_OK) tb_cv_reader_info(r, width, height, NULL, NULL);
    tb_cv_reader_destroy(r);
    return st;
}

tb_status tb_track_video(const char *video, const tb_calib *calib, const tb_track_opts *o, tb_traj *out)
{
    return tb_track_run(video, calib, o, out, NULL);
}

static tb_status check_opts(tb_track_opts *o, const tb_calib *calib)
{
    if (o->bg_samples < 3 || o->bg_samples > 255)
        return tb_fail(TB_ERR_INPUT, "track: background samples must be 3-255, got %d", o->bg_samples);
    if (!(o->max_speed_px_s > 0)) return tb_fail(TB_ERR_INPUT, "track: maximum speed must be > 0 px/s, got %g", o->max_speed_px_s);
    if (!isnan(o->threshold) && !(o->threshold >= 1 && o->threshold < 255))
        return tb_fail(TB_ERR_INPUT, "track: threshold must be in [1, 255) grey levels, got %g", o->threshold);
    if (!(o->lost_after_s >= 0)) return tb_fail(TB_ERR_INPUT, "track: lost-after time must be >= 0 s");
    if (o->min_area_px < 1) o->min_area_px = 1;
    if (o->overlay_path && !ends_with(o->overlay_path, ".png") && !ends_with(o->overlay_path, ".mp4") &&
        !ends_with(o->overlay_path, ".avi") && !ends_with(o->overlay_path, ".mkv"))
        return tb_fail(TB_ERR_INPUT, "track: overlay '%s' must end in .png or .mp4", o->overlay_path);
    if (calib && !tb_calib_has_pool(calib))
        return tb_fail(TB_ERR_INPUT, "track: the calibration holds only camera intrinsics, no pixel -> pool map");
    return TB_OK;
}

// The video, its images, the background, the ROI, the threshold, the overlay
// writer and the trajectory to fill.
static tb_status open_video(tracker *k)
{
    const tb_track_opts *o = &k->o;
    tb_track_summary *sum = k->sum;
    int w = 0, h = 0;
    tb_status st = tb_cv_reader_open(k->video, &k->reader);
    if (st == TB_OK) {
        tb_cv_reader_info(k->reader, &w, &h, &k->fps, &k->nfr);
        sum->fps = k->fps;
        sum->frames_declared = k->nfr;
        if (k->calib) {
            int cw, ch;
            tb_calib_image_size(k->calib, &cw, &ch);
            if (cw != w || ch != h)
                st = tb_fail(TB_ERR_INPUT, "%s: the video is %dx%d but the calibration is for %dx%d images", k->video, w, h, cw, ch);
        }
    }
    k->w = w;
    k->h = h;
    // Grey frames (the luma plane, no colour conversion) unless colour is
    // wanted: for MOG2, which models colour, and for an overlay video.
    k->overlay_video = o->overlay_path && !ends_with(o->overlay_path, ".png");
    if (st == TB_OK) st = tb_cv_image_create(w, h, o->use_mog2 || k->overlay_video ? 3 : 1, TB_CV_U8, &k->frame);
    if (st == TB_OK) st = tb_cv_image_create(w, h, 1, TB_CV_U8, &k->bg);
    if (st == TB_OK) st = tb_cv_image_create(w, h, 1, TB_CV_U8, &k->diff);
    if (st == TB_OK) st = tb_cv_blobber_create(&k->blobber);
    if (st == TB_OK) st = tb_cv_median_background(k->reader, o->bg_samples, k->bg, &sum->noise);
    if (st == TB_OK && o->use_mog2) st = tb_cv_mog2_create(500, 16, &k->mog2);
    if (st == TB_OK) st = setup_roi(k, o, k->calib, w, h, sum, k->video);
    // Automatic threshold: well above the noise, and never so low that
    // compression artefacts pass.
    sum->threshold = isnan(o->threshold) ? fmax(12.0, 6 * sum->noise) : o->threshold;
    if (st == TB_OK && k->overlay_video) {
        st = tb_cv_image_create(w, h, 3, TB_CV_U8, &k->overlay);
        if (st == TB_OK) st = tb_cv_writer_open(o->overlay_path, w, h, k->fps > 0 ? k->fps : 30, NULL, &k->writer);
    }
    unsigned mask = 1u << TB_COL_PX | 1u << TB_COL_PY | 1u << TB_COL_OK | 1u << TB_COL_AREA_PX | 1u << TB_COL_PEAK;
    if (st == TB_OK) st = tb_traj_init(k->out, mask);
    if (st == TB_OK && k->nfr > 0) st = tb_traj_reserve(k->out, (size_t)k->nfr + 16);
    k->dt_nom = k->fps > 0 ? 1 / k->fps : 1.0 / 30;
    k->extent = 6;
    k->prev_t = -INFINITY;
    k->first_gap_t = NAN;
    return st;
}

// Reads the next frame and its time. *more is false at the end of the video,
// or where it stops being readable (k->stop says why).
static tb_status read_frame(tracker *k, double *t, bool *more)
{
    bool eof = false;
    *more = false;
    *t = 0;
    if (tb_cv_reader_read(k->reader, k->frame, t, &eof)) {
        // The reader's message names the video, as ours will.
        const char *e = tb_last_error();
        size_t nv = strlen(k->video);
        if (strncmp(e, k->video, nv) == 0 && strncmp(e + nv, ": ", 2) == 0) e += nv + 2;
        snprintf(k->stopmsg, sizeof k->stopmsg, "%s", e);
        k->stop = k->stopmsg;
        return TB_OK;
    }
    if (eof) return TB_OK;
    if (!isnan(*t) && !(*t > k->prev_t)) {
        snprintf(k->stopmsg, sizeof k->stopmsg, "timestamp %.6g s at frame %ld is not after the previous %.6g s", *t,
                 k->frame_no, k->prev_t);
        k->stop = k->stopmsg;
        return TB_OK;
    }
    // A frame the stream gives no presentation time for (rare: a raw
    // H.264 stream) is timed at the nominal rate, and the metadata says so.
    if (isnan(*t)) {
        *t = k->frame_no > 0 ? k->prev_t + k->dt_nom : 0;
        k->untimed++;
    }
    if (k->frame_no > 0 && *t - k->prev_t > 1.5 * k->dt_nom) {
        if (!k->gaps) k->first_gap_t = k->prev_t;
        k->gaps++;
    }
    *more = true;
    return TB_OK;
}

// MOG2 learns from every frame; its background replaces the median once it
// has seen enough frames to be meaningful.
static tb_status update_background(tracker *k)
{
    tb_status st = TB_OK;
    if (!k->mog2) return TB_OK;
    if ((st = tb_cv_mog2_apply(k->mog2, k->frame, -1))) return st;
    if (k->frame_no >= 50 && k->frame_no % 15 == 0) st = tb_cv_mog2_background(k->mog2, k->bg);
    return st;
}

// Search region: a window around the prediction, or the whole ROI. Blobs come
// largest mass first: the strongest within the gate; a blob cut by the
// window border has a biased centroid, so the window widens.
static tb_status detect(tracker *k, double t, search *s)
{
    const tb_track_opts *o = &k->o;
    s->tracking = k->have && (t - k->lt) <= o->lost_after_s;
    s->pxp = k->lx + k->vx * (t - k->lt);
    s->pyp = k->ly + k->vy * (t - k->lt);
    s->gate = o->max_speed_px_s * (t - k->lt) + 3;
    s->found = -1;
    tb_cv_rect rect = k->roi_box;
    int nb = 0;
    double maxd = 0;
    for (int attempt = 0; attempt < 3; attempt++) {
        if (s->tracking) {
            double half = s->gate + k->extent + 4 + attempt * (k->extent + 8);
            tb_cv_rect r = {(int)floor(s->pxp - half), (int)floor(s->pyp - half), (int)ceil(2 * half) + 1, (int)ceil(2 * half) + 1};
            rect = clip(r, k->roi_box);
        }
        tb_status st = tb_cv_background_diff(k->frame, k->bg, k->mask, rect, k->polarity, k->diff, &maxd);
        if (st) return st;
        if (maxd > k->sum->brightest_diff) k->sum->brightest_diff = maxd;
        if ((st = tb_cv_blobs(k->blobber, k->diff, rect, k->sum->threshold, o->min_area_px, s->blobs, MAX_BLOBS, &nb))) return st;
        s->found = -1;
        for (int i = 0; i < nb; i++) {
            if (s->tracking && hypot(s->blobs[i].cx - s->pxp, s->blobs[i].cy - s->pyp) > s->gate) continue;
            s->found = i;
            break;
        }
        if (s->found < 0 || !s->tracking || !s->blobs[s->found].touches_edge) break;
    }
    return TB_OK;
}

// The frame's row (ok = 0 and no position without a fix), and the motion
// model updated from the fix.
static tb_status record(tracker *k, double t, const search *s)
{
    double row[TB_NCOL];
    for (int c = 0; c < TB_NCOL; c++) row[c] = NAN;
    row[TB_COL_T] = t;
    row[TB_COL_OK] = 0;
    if (s->found >= 0) {
        const tb_cv_blob *b = &s->blobs[s->found];
        row[TB_COL_PX] = b->cx;
        row[TB_COL_PY] = b->cy;
        row[TB_COL_OK] = 1;
        row[TB_COL_AREA_PX] = b->area_px;
        row[TB_COL_PEAK] = b->peak;
        if (k->calib) tb_calib_to_pool(k->calib, b->cx, b->cy, &row[TB_COL_X], &row[TB_COL_Y]);
        double dt = t - k->lt;
        if (k->have && dt > 0 && dt <= 4 * k->dt_nom) {
            k->vx = 0.5 * k->vx + 0.5 * (b->cx - k->lx) / dt;
            k->vy = 0.5 * k->vy + 0.5 * (b->cy - k->ly) / dt;
        } else {
            k->vx = k->vy = 0;
        }
        k->lx = b->cx;
        k->ly = b->cy;
        k->lt = t;
        k->have = true;
        k->extent = fmax(4, fmax(b->box.w, b->box.h));
        k->sum->detected++;
    }
    return tb_traj_push(k->out, row);
}

// One frame of the overlay video: the ROI, the trail, the fix (green) or the
// gate searched in vain (red).
static tb_status draw_frame(tracker *k, const search *s)
{
    tb_status st = tb_cv_image_convert(k->frame, k->overlay);
    if (st) return st;
    draw_roi(k, k->overlay);
    if (s->found >= 0) {
        if (k->trail_n == TRAIL) { memmove(k->trail, k->trail + 2, sizeof(double) * 2 * (TRAIL - 1)); k->trail_n--; }
        k->trail[2 * k->trail_n] = k->lx;
        k->trail[2 * k->trail_n + 1] = k->ly;
        k->trail_n++;
    }
    for (int i = 1; i < k->trail_n; i++)
        tb_cv_draw_line(k->overlay, k->trail[2 * i - 2], k->trail[2 * i - 1], k->trail[2 * i], k->trail[2 * i + 1], GREEN, 1);
    if (s->found >= 0) tb_cv_draw_circle(k->overlay, k->lx, k->ly, k->extent / 2 + 4, GREEN, 1);
    else if (s->tracking) tb_cv_draw_circle(k->overlay, s->pxp, s->pyp, s->gate, RED, 1);
    return tb_cv_writer_write(k->writer, k->overlay);
}

// Every frame: read, background, detect, record, draw.
static tb_status track_frames(tracker *k)
{
    const bool show = !k->o.quiet && isatty(STDERR_FILENO);
    long step = k->nfr > 200 ? k->nfr / 200 : 1;
    search *s = &k->search;
    tb_status st = TB_OK;
    for (;;) {
        double t;
        bool more;
        if ((st = read_frame(k, &t, &more)) || !more) break;
        if ((st = update_background(k))) break;
        if ((st = detect(k, t, s))) break;
        if ((st = record(k, t, s))) break;
        if (k->writer && (st = draw_frame(k, s))) break;
        k->prev_t = t;
        k->sum->t_last_s = t;
        k->frame_no++;
        if (show && k->frame_no % step == 0) progress(k->frame_no, k->nfr, k->t_start);
    }
    if (show) { progress(k->frame_no, k->nfr, k->t_start); fputc('\n', stderr); }
    k->sum->frames = k->frame_no;
    return st;
}

// Closes the overlay (or writes the summary image) and labels the trajectory.
static tb_status finish_output(tracker *k)
{
    const tb_track_opts *o = &k->o;
    tb_traj *out = k->out;
    tb_status st = TB_OK;
    if (k->writer) st = tb_cv_writer_close(k->writer);
    if (st == TB_OK && o->overlay_path && !k->overlay_video && k->frame_no > 0)
        st = write_png_overlay(k, out, o->overlay_path, k->sum);
    if (k->untimed) {
        char buf[160];
        snprintf(buf, sizeof buf, "%ld frames had no presentation time: previous time + 1/fps", k->untimed);
        tb_traj_set_meta(out, "timestamps", buf);
    }
    if (st == TB_OK && k->frame_no > 0) {
        char buf[64];
        snprintf(buf, sizeof buf, "%.6g", k->sum->threshold);
        tb_traj_set_meta(out, "source", k->video);
        tb_traj_set_meta(out, "tracker", o->use_mog2 ? "tailbeat track (MOG2 background)" : "tailbeat track (median background)");
        tb_traj_set_meta(out, "threshold", buf);
        snprintf(buf, sizeof buf, "%dx%d", k->w, k->h); // lets a calibration applied later check it is for this camera
        tb_traj_set_meta(out, "image_size_px", buf);
        tb_traj_set_meta(out, "units", k->calib ? "x, y in pool metres; px, py in pixels" : "px, py in pixels (uncalibrated)");
    }
    return st;
}

// The run's verdict: a video that stopped early (what was read is kept), no
// frame, a still image, no target; or a note about dropped frames.
static tb_status verdict(tracker *k)
{
    const tb_track_opts *o = &k->o;
    tb_track_summary *sum = k->sum;
    const char *video = k->video;
    long frame_no = k->frame_no;
    // Where the video stopped, if it did not reach its declared end.
    if (!k->stop && k->nfr > 0 && frame_no < k->nfr - 1) {
        snprintf(k->stopmsg, sizeof k->stopmsg, "read %ld of the %ld frames the file declares", frame_no, k->nfr);
        k->stop = k->stopmsg;
    }
    if (k->stop && frame_no == 0) return tb_fail(TB_ERR_INPUT, "%s: no frame could be decoded (%s)", video, k->stop);
    if (k->stop) {
        sum->partial = true;
        char gapmsg[128] = "";
        if (k->gaps)
            snprintf(gapmsg, sizeof gapmsg, "; %ld gaps in the timestamps, the first after t = %.3f s", k->gaps, k->first_gap_t);
        return tb_fail(TB_ERR_INPUT, "%s: the video ends early or is corrupt: %s; stopped after frame %ld at t = %.3f s%s",
                       video, k->stop, frame_no - 1, k->prev_t, gapmsg);
    }
    if (sum->detected == 0 && frame_no < 3) {
        // The background is the median over the frames: with one or two
        // (a still image opened as a video) nothing can differ from it.
        return tb_fail(TB_ERR_INPUT, "%s: only %ld frame%s (a still image?): tracking needs a video, its background is the "
                       "median of many frames", video, frame_no, frame_no == 1 ? "" : "s");
    }
    if (sum->detected == 0)
        return tb_fail(TB_ERR_INPUT,
                       "%s: no target found in %ld frames: the largest %s difference from the background was %.0f grey levels, "
                       "the threshold %.0f (try --threshold%s)",
                       video, frame_no, o->dark_target ? "dark" : "bright", sum->brightest_diff, sum->threshold,
                       o->dark_target ? " or drop --dark-target" : " or --dark-target");
    if (k->gaps && !o->quiet)
        fprintf(stderr, "tailbeat track: %s: %ld gaps in the timestamps (the first after t = %.3f s): frames were dropped\n",
                video, k->gaps, k->first_gap_t);
    return TB_OK;
}

tb_status tb_track_run(const char *video, const tb_calib *calib, const tb_track_opts *opts, tb_traj *out,
                       tb_track_summary *sum_out)
{
    tb_track_opts o = opts ? *opts : tb_track_opts_default();
    tb_track_summary sum_local, *sum = sum_out ? sum_out : &sum_local;
    memset(sum, 0, sizeof *sum);
    sum->roi_cx = sum->roi_cy = sum->roi_r = sum->threshold = sum->noise = sum->t_last_s = NAN;
    memset(out, 0, sizeof *out);
    const double t_start = now_s();
    tb_status st = check_opts(&o, calib);
    if (st) return st;
    tracker *k = calloc(1, sizeof *k);
    if (!k) return tb_fail(TB_ERR_NOMEM, "track: out of memory");
    k->o = o;
    k->video = video;
    k->calib = calib;
    k->out = out;
    k->sum = sum;
    k->t_start = t_start;
    k->polarity = o.dark_target ? -1 : +1;
    st = open_video(k);
    if (st) { tracker_free(k); free(k); tb_traj_free(out); return st; }
    st = track_frames(k);
    if (st == TB_OK) st = finish_output(k);
    if (st == TB_OK) st = verdict(k);
    sum->elapsed_s = now_s() - t_start;
    tracker_free(k);
    free(k);
    if (st && !sum->partial) tb_traj_free(out);
    return st;
}
