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

// Everything one run owns; released in one place.
typedef struct tracker {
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

tb_status tb_track_run(const char *video, const tb_calib *calib, const tb_track_opts *opts, tb_traj *out,
                       tb_track_summary *sum_out)
{
    tb_track_opts o = opts ? *opts : tb_track_opts_default();
    tb_track_summary sum_local, *sum = sum_out ? sum_out : &sum_local;
    memset(sum, 0, sizeof *sum);
    sum->roi_cx = sum->roi_cy = sum->roi_r = sum->threshold = sum->noise = sum->t_last_s = NAN;
    memset(out, 0, sizeof *out);
    const double t_start = now_s();
    if (o.bg_samples < 3 || o.bg_samples > 255)
        return tb_fail(TB_ERR_INPUT, "track: background samples must be 3-255, got %d", o.bg_samples);
    if (!(o.max_speed_px_s > 0)) return tb_fail(TB_ERR_INPUT, "track: maximum speed must be > 0 px/s, got %g", o.max_speed_px_s);
    if (!isnan(o.threshold) && !(o.threshold >= 1 && o.threshold < 255))
        return tb_fail(TB_ERR_INPUT, "track: threshold must be in [1, 255) grey levels, got %g", o.threshold);
    if (!(o.lost_after_s >= 0)) return tb_fail(TB_ERR_INPUT, "track: lost-after time must be >= 0 s");
    if (o.min_area_px < 1) o.min_area_px = 1;
    if (o.overlay_path && !ends_with(o.overlay_path, ".png") && !ends_with(o.overlay_path, ".mp4") &&
        !ends_with(o.overlay_path, ".avi") && !ends_with(o.overlay_path, ".mkv"))
        return tb_fail(TB_ERR_INPUT, "track: overlay '%s' must end in .png or .mp4", o.overlay_path);
    if (calib && !tb_calib_has_pool(calib))
        return tb_fail(TB_ERR_INPUT, "track: the calibration holds only camera intrinsics, no pixel -> pool map");

    tracker *k = calloc(1, sizeof *k);
    if (!k) return tb_fail(TB_ERR_NOMEM, "track: out of memory");
    int w = 0, h = 0;
    double fps = 0;
    long nfr = -1;
    tb_status st = tb_cv_reader_open(video, &k->reader);
    if (st == TB_OK) {
        tb_cv_reader_info(k->reader, &w, &h, &fps, &nfr);
        sum->fps = fps;
        sum->frames_declared = nfr;
        if (calib) {
            int cw, ch;
            tb_calib_image_size(calib, &cw, &ch);
            if (cw != w || ch != h)
                st = tb_fail(TB_ERR_INPUT, "%s: the video is %dx%d but the calibration is for %dx%d images", video, w, h, cw, ch);
        }
    }
    // Grey frames (the luma plane, no colour conversion) unless colour is
    // wanted: for MOG2, which models colour, and for an overlay video.
    bool overlay_video = o.overlay_path && !ends_with(o.overlay_path, ".png");
    if (st == TB_OK) st = tb_cv_image_create(w, h, o.use_mog2 || overlay_video ? 3 : 1, TB_CV_U8, &k->frame);
    if (st == TB_OK) st = tb_cv_image_create(w, h, 1, TB_CV_U8, &k->bg);
    if (st == TB_OK) st = tb_cv_image_create(w, h, 1, TB_CV_U8, &k->diff);
    if (st == TB_OK) st = tb_cv_blobber_create(&k->blobber);
    if (st == TB_OK) st = tb_cv_median_background(k->reader, o.bg_samples, k->bg, &sum->noise);
    if (st == TB_OK && o.use_mog2) st = tb_cv_mog2_create(500, 16, &k->mog2);
    if (st == TB_OK) st = setup_roi(k, &o, calib, w, h, sum, video);
    // Automatic threshold: well above the noise, and never so low that
    // compression artefacts pass.
    sum->threshold = isnan(o.threshold) ? fmax(12.0, 6 * sum->noise) : o.threshold;
    if (st == TB_OK && overlay_video) {
        st = tb_cv_image_create(w, h, 3, TB_CV_U8, &k->overlay);
        if (st == TB_OK) st = tb_cv_writer_open(o.overlay_path, w, h, fps > 0 ? fps : 30, NULL, &k->writer);
    }
    unsigned mask = 1u << TB_COL_PX | 1u << TB_COL_PY | 1u << TB_COL_OK | 1u << TB_COL_AREA_PX | 1u << TB_COL_PEAK;
    if (st == TB_OK) st = tb_traj_init(out, mask);
    if (st == TB_OK && nfr > 0) st = tb_traj_reserve(out, (size_t)nfr + 16);
    if (st) { tracker_free(k); free(k); tb_traj_free(out); return st; }

    const bool show = !o.quiet && isatty(STDERR_FILENO);
    const int polarity = o.dark_target ? -1 : +1;
    const double thr = sum->threshold;
    const double dt_nom = fps > 0 ? 1 / fps : 1.0 / 30;
    tb_cv_blob blobs[MAX_BLOBS];
    bool have = false;            // a fix to predict from
    double lx = 0, ly = 0, lt = 0; // last fix, px and s
    double vx = 0, vy = 0;        // smoothed velocity, px/s
    double extent = 6;            // size of the last blob, px
    double prev_t = -INFINITY, first_gap_t = NAN;
    long frame_no = 0, gaps = 0, untimed = 0;
    const char *stop = NULL;
    char stopmsg[256] = "";
    long step = nfr > 200 ? nfr / 200 : 1;
    for (;;) {
        bool eof = false;
        double t = 0;
        st = tb_cv_reader_read(k->reader, k->frame, &t, &eof);
        if (st) {
            // The reader's message names the video, as ours will.
            const char *e = tb_last_error();
            size_t nv = strlen(video);
            if (strncmp(e, video, nv) == 0 && strncmp(e + nv, ": ", 2) == 0) e += nv + 2;
            snprintf(stopmsg, sizeof stopmsg, "%s", e);
            stop = stopmsg;
            st = TB_OK;
            break;
        }
        if (eof) break;
        if (!isnan(t) && !(t > prev_t)) {
            snprintf(stopmsg, sizeof stopmsg, "timestamp %.6g s at frame %ld is not after the previous %.6g s", t, frame_no, prev_t);
            stop = stopmsg;
            break;
        }
        // A frame the stream gives no presentation time for (rare: a raw
        // H.264 stream) is timed at the nominal rate, and the metadata says so.
        if (isnan(t)) {
            t = frame_no > 0 ? prev_t + dt_nom : 0;
            untimed++;
        }
        if (frame_no > 0 && t - prev_t > 1.5 * dt_nom) {
            if (!gaps) first_gap_t = prev_t;
            gaps++;
        }
        if (k->mog2) {
            // MOG2 learns from every frame; its background replaces the median
            // once it has seen enough frames to be meaningful.
            if ((st = tb_cv_mog2_apply(k->mog2, k->frame, -1))) break;
            if (frame_no >= 50 && frame_no % 15 == 0 && (st = tb_cv_mog2_background(k->mog2, k->bg))) break;
        }
        // Search region: a window around the prediction, or the whole ROI.
        bool tracking = have && (t - lt) <= o.lost_after_s;
        double pxp = lx + vx * (t - lt), pyp = ly + vy * (t - lt);
        double gate = o.max_speed_px_s * (t - lt) + 3;
        tb_cv_rect rect = k->roi_box;
        int found = -1, nb = 0;
        double maxd = 0;
        for (int attempt = 0; attempt < 3; attempt++) {
            if (tracking) {
                double half = gate + extent + 4 + attempt * (extent + 8);
                tb_cv_rect r = {(int)floor(pxp - half), (int)floor(pyp - half), (int)ceil(2 * half) + 1, (int)ceil(2 * half) + 1};
                rect = clip(r, k->roi_box);
            }
            if ((st = tb_cv_background_diff(k->frame, k->bg, k->mask, rect, polarity, k->diff, &maxd))) break;
            if (maxd > sum->brightest_diff) sum->brightest_diff = maxd;
            if ((st = tb_cv_blobs(k->blobber, k->diff, rect, thr, o.min_area_px, blobs, MAX_BLOBS, &nb))) break;
            found = -1;
            // Blobs come largest mass first: the strongest within the gate.
            for (int i = 0; i < nb; i++) {
                if (tracking && hypot(blobs[i].cx - pxp, blobs[i].cy - pyp) > gate) continue;
                found = i;
                break;
            }
            // A blob cut by the window border has a biased centroid: widen.
            if (found < 0 || !tracking || !blobs[found].touches_edge) break;
        }
        if (st) break;
        double row[TB_NCOL];
        for (int c = 0; c < TB_NCOL; c++) row[c] = NAN;
        row[TB_COL_T] = t;
        row[TB_COL_OK] = 0;
        if (found >= 0) {
            const tb_cv_blob *b = &blobs[found];
            row[TB_COL_PX] = b->cx;
            row[TB_COL_PY] = b->cy;
            row[TB_COL_OK] = 1;
            row[TB_COL_AREA_PX] = b->area_px;
            row[TB_COL_PEAK] = b->peak;
            if (calib) tb_calib_to_pool(calib, b->cx, b->cy, &row[TB_COL_X], &row[TB_COL_Y]);
            double dt = t - lt;
            if (have && dt > 0 && dt <= 4 * dt_nom) {
                vx = 0.5 * vx + 0.5 * (b->cx - lx) / dt;
                vy = 0.5 * vy + 0.5 * (b->cy - ly) / dt;
            } else {
                vx = vy = 0;
            }
            lx = b->cx;
            ly = b->cy;
            lt = t;
            have = true;
            extent = fmax(4, fmax(b->box.w, b->box.h));
            sum->detected++;
        }
        if ((st = tb_traj_push(out, row))) break;
        if (k->writer) {
            if ((st = tb_cv_image_convert(k->frame, k->overlay))) break;
            draw_roi(k, k->overlay);
            if (found >= 0) {
                if (k->trail_n == TRAIL) { memmove(k->trail, k->trail + 2, sizeof(double) * 2 * (TRAIL - 1)); k->trail_n--; }
                k->trail[2 * k->trail_n] = lx;
                k->trail[2 * k->trail_n + 1] = ly;
                k->trail_n++;
            }
            for (int i = 1; i < k->trail_n; i++)
                tb_cv_draw_line(k->overlay, k->trail[2 * i - 2], k->trail[2 * i - 1], k->trail[2 * i], k->trail[2 * i + 1], GREEN, 1);
            if (found >= 0) tb_cv_draw_circle(k->overlay, lx, ly, extent / 2 + 4, GREEN, 1);
            else if (tracking) tb_cv_draw_circle(k->overlay, pxp, pyp, gate, RED, 1);
            if ((st = tb_cv_writer_write(k->writer, k->overlay))) break;
        }
        prev_t = t;
        sum->t_last_s = t;
        frame_no++;
        if (show && frame_no % step == 0) progress(frame_no, nfr, t_start);
    }
    if (show) { progress(frame_no, nfr, t_start); fputc('\n', stderr); }
    sum->frames = frame_no;
    if (st == TB_OK && k->writer) st = tb_cv_writer_close(k->writer);
    if (st == TB_OK && o.overlay_path && !overlay_video && frame_no > 0) st = write_png_overlay(k, out, o.overlay_path, sum);
    if (untimed) {
        char buf[160];
        snprintf(buf, sizeof buf, "%ld frames had no presentation time: previous time + 1/fps", untimed);
        tb_traj_set_meta(out, "timestamps", buf);
    }
    if (st == TB_OK && frame_no > 0) {
        char buf[64];
        snprintf(buf, sizeof buf, "%.6g", thr);
        tb_traj_set_meta(out, "source", video);
        tb_traj_set_meta(out, "tracker", o.use_mog2 ? "tailbeat track (MOG2 background)" : "tailbeat track (median background)");
        tb_traj_set_meta(out, "threshold", buf);
        snprintf(buf, sizeof buf, "%dx%d", w, h); // lets a calibration applied later check it is for this camera
        tb_traj_set_meta(out, "image_size_px", buf);
        tb_traj_set_meta(out, "units", calib ? "x, y in pool metres; px, py in pixels" : "px, py in pixels (uncalibrated)");
    }
    // Where the video stopped, if it did not reach its declared end.
    if (st == TB_OK && !stop && nfr > 0 && frame_no < nfr - 1) {
        snprintf(stopmsg, sizeof stopmsg, "read %ld of the %ld frames the file declares", frame_no, nfr);
        stop = stopmsg;
    }
    if (st == TB_OK && stop && frame_no == 0) {
        st = tb_fail(TB_ERR_INPUT, "%s: no frame could be decoded (%s)", video, stop);
    } else if (st == TB_OK && stop) {
        sum->partial = true;
        char gapmsg[128] = "";
        if (gaps) snprintf(gapmsg, sizeof gapmsg, "; %ld gaps in the timestamps, the first after t = %.3f s", gaps, first_gap_t);
        st = tb_fail(TB_ERR_INPUT, "%s: the video ends early or is corrupt: %s; stopped after frame %ld at t = %.3f s%s",
                     video, stop, frame_no - 1, prev_t, gapmsg);
    } else if (st == TB_OK && sum->detected == 0 && frame_no < 3) {
        // The background is the median over the frames: with one or two
        // (a still image opened as a video) nothing can differ from it.
        st = tb_fail(TB_ERR_INPUT, "%s: only %ld frame%s (a still image?): tracking needs a video, its background is the "
                     "median of many frames", video, frame_no, frame_no == 1 ? "" : "s");
    } else if (st == TB_OK && sum->detected == 0) {
        st = tb_fail(TB_ERR_INPUT,
                     "%s: no target found in %ld frames: the largest %s difference from the background was %.0f grey levels, "
                     "the threshold %.0f (try --threshold%s)",
                     video, frame_no, o.dark_target ? "dark" : "bright", sum->brightest_diff, thr,
                     o.dark_target ? " or drop --dark-target" : " or --dark-target");
    } else if (st == TB_OK && gaps && !o.quiet) {
        fprintf(stderr, "tailbeat track: %s: %ld gaps in the timestamps (the first after t = %.3f s): frames were dropped\n",
                video, gaps, first_gap_t);
    }
    sum->elapsed_s = now_s() - t_start;
    tracker_free(k);
    free(k);
    if (st && !sum->partial) tb_traj_free(out);
    return st;
}
