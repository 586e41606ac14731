// make bench, video: tracking frames/s against decoding alone in the same run
// (an OpenCV read loop, the bridge's own reader, and the ffmpeg binary decoding to
// the null muxer), on the real 640x480 H.264 mouse video, or on a rendered
// 640x480 H.264 clip when shared/ is absent. Figures are printed, never asserted.
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "cv_bridge.h"
#include "tailbeat/tailbeat.h"

static double bv_now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

// Frames/s of an OpenCV read loop (cv::VideoCapture, BGR frames).
static double bv_decode_opencv(const char *video, long *frames)
{
    double el = 0;
    if (tb_cv_opencv_read_loop(video, frames, &el)) return 0;
    return el > 0 ? (double)*frames / el : 0;
}

// Frames/s of the bridge's reader alone (grey frames, as the tracker reads them).
static double bv_decode_reader(const char *video, long *frames)
{
    tb_cv_reader *r = NULL;
    tb_cv_image *im = NULL;
    int w, h;
    *frames = 0;
    if (tb_cv_reader_open(video, &r)) return 0;
    tb_cv_reader_info(r, &w, &h, NULL, NULL);
    double t0 = bv_now();
    if (tb_cv_image_create(w, h, 1, TB_CV_U8, &im) == TB_OK) {
        for (;;) {
            bool eof = false;
            double t;
            if (tb_cv_reader_read(r, im, &t, &eof) || eof) break;
            (*frames)++;
        }
    }
    double el = bv_now() - t0;
    tb_cv_image_destroy(im);
    tb_cv_reader_destroy(r);
    return el > 0 ? (double)*frames / el : 0;
}

static double bv_decode_ffmpeg(const char *video, long frames, const char *threads)
{
    char cmd[4200];
    snprintf(cmd, sizeof cmd, "ffmpeg -v error -nostdin %s -i '%s' -an -f null - 2>/dev/null", threads, video);
    double t0 = bv_now();
    int rc = system(cmd);
    double el = bv_now() - t0;
    return rc == 0 && el > 0 ? (double)frames / el : 0;
}

static double bv_track(const char *video, bool dark, long *frames)
{
    tb_track_opts o = tb_track_opts_default();
    o.quiet = true;
    o.dark_target = dark;
    tb_traj tr;
    tb_track_summary s;
    double t0 = bv_now();
    tb_status st = tb_track_run(video, NULL, &o, &tr, &s);
    double el = bv_now() - t0;
    *frames = s.frames;
    if (st == TB_OK) tb_traj_free(&tr);
    return st == TB_OK && el > 0 ? (double)s.frames / el : 0;
}

static double bv_max(double a, double b) { return a > b ? a : b; }

void bench_video_tracking(void)
{
    char video[1200], dir[256] = "";
    const char *shared = getenv("TB_SHARED") ? getenv("TB_SHARED") : "../shared";
    bool dark = true;
    struct stat sb;
    snprintf(video, sizeof video, "%s/real/tracktor-mouse/mouse_video.mp4", shared);
    if (stat(video, &sb) != 0) {
        // No real video: render 40 s of a turning robot.
        const char *bin = getenv("TB_BIN") ? getenv("TB_BIN") : "build/tailbeat";
        snprintf(dir, sizeof dir, "/tmp/tailbeat-bench.%ld", (long)getpid());
        char cmd[2000];
        snprintf(cmd, sizeof cmd,
                 "mkdir -p %s && %s sim --bias-deg 40 --amp-deg 25 --freq-hz 1.3 --t-end 40 --from 0.3,-0.25,0.6,0.1,0,0 -o %s/sim.csv && "
                 "%s render %s/sim.csv -o %s/pool.mp4",
                 dir, bin, dir, bin, dir, dir);
        if (system(cmd) != 0) { printf("video tracking: could not render a benchmark clip\n"); return; }
        snprintf(video, sizeof video, "%s/pool.mp4", dir);
        dark = false;
    }
    // Interleaved, best of two, so that load from other processes hits both alike.
    long nd = 0, nr = 0, nt = 0;
    double dec = 0, rd = 0, trk = 0, ff1 = 0, ffn = 0;
    for (int rep = 0; rep < 2; rep++) {
        dec = bv_max(dec, bv_decode_opencv(video, &nd));
        rd = bv_max(rd, bv_decode_reader(video, &nr));
        ff1 = bv_max(ff1, bv_decode_ffmpeg(video, nd, "-threads 1"));
        trk = bv_max(trk, bv_track(video, dark, &nt));
    }
    ffn = bv_decode_ffmpeg(video, nd, "");
    printf("video tracking (%s, %ld frames, 640x480 H.264%s):\n", dir[0] ? "rendered clip" : "mouse_video.mp4", nd,
           dark ? ", --dark-target" : "");
    printf("  decode, OpenCV read loop (BGR):                      %7.0f frames/s\n", dec);
    printf("  decode, tailbeat's reader (grey, what track reads):  %7.0f frames/s\n", rd);
    printf("  decode, ffmpeg -f null (1 thread / default threads): %7.0f / %.0f frames/s\n", ff1, ffn);
    printf("  tailbeat track (whole run, background included): %7.0f frames/s = %.0f %% of ffmpeg 1 thread, "
           "%.0f %% of the OpenCV read loop\n",
           trk, ff1 > 0 ? 100 * trk / ff1 : 0, dec > 0 ? 100 * trk / dec : 0);
    if (dir[0]) {
        char cmd[400];
        snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
        if (system(cmd) != 0) printf("  (could not remove %s)\n", dir);
    }
}
