// tailbeat track, tailbeat calib and tailbeat render (video-tools/).
#include <getopt.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "cli.h"
#include "json.h"
#include "outfile.h"
#include "video_lib.h"

// Parses "x0,y0,x1,y1,..." (at least 3 points) into a new array.
static bool parse_polygon(const char *cmd, const char *s, double **xy, int *n)
{
    size_t cap = 2;
    for (const char *p = s; *p; p++) cap += *p == ',';
    double *v = malloc(sizeof(double) * cap);
    if (!v) return false;
    int k = 0;
    bool ok = tb_arg_list(cmd, "--roi", s, v, (int)cap, &k);
    if (ok && (k < 6 || k % 2)) {
        fprintf(stderr, "tailbeat %s: --roi needs at least 3 x,y pairs (x0,y0,x1,y1,x2,y2,...), got %d numbers\n", cmd, k);
        ok = false;
    }
    if (!ok) { free(v); return false; }
    *xy = v;
    *n = k / 2;
    return true;
}

static bool parse_size(const char *cmd, const char *opt, const char *s, int *w, int *h)
{
    char x;
    int end = 0;
    // %n: "640x480x3" or "640x480px" is not a size with something ignored.
    if (!s || sscanf(s, "%d%c%d%n", w, &x, h, &end) != 3 || s[end] != '\0' || (x != 'x' && x != 'X') || *w < 1 || *h < 1) {
        fprintf(stderr, "tailbeat %s: %s: expected WxH, got '%s'\n", cmd, opt, s ? s : "");
        return false;
    }
    return true;
}

// ---- track ----

static const char TRACK_HELP[] =
    "usage: tailbeat track VIDEO [--calib FILE] [-o traj.csv] [options]\n"
    "Tracks one target (the LED on the robot) by background subtraction and writes a\n"
    "trajectory CSV t,x,y,px,py,ok,area_px,peak: t the frames' presentation times (s),\n"
    "x,y pool metres (empty without --calib), px,py the intensity-weighted centroid\n"
    "(px). Frames without a fix have ok=0 and empty x,y: nothing is interpolated.\n"
    "  --calib FILE        calibration from tailbeat calib (must match the video size)\n"
    "  --dark-target       dark object on a light background (default: bright LED)\n"
    "  --mog2              OpenCV MOG2 background (changing light) instead of the median\n"
    "  --bg-samples N      frames sampled for the median background (default 25)\n"
    "  --threshold T       background difference threshold, grey levels (default: 6 noise SDs, >= 12)\n"
    "  --max-speed PX_S    speed gate after the first fix, px/s (default 600)\n"
    "  --min-area PX       smallest blob accepted (default 2)\n"
    "  --lost-after S      search the whole ROI after S seconds without a fix (default 0.5)\n"
    "  --roi x0,y0,x1,y1,...  ROI polygon in px; 'full' for the whole frame\n"
    "                      (default: from the calibration, else the pool found as the dominant circle)\n"
    "  --overlay FILE      .mp4: the video with detections drawn; .png: one summary image\n"
    "  --quiet             no progress bar or summary on stderr\n"
    "A video that ends early keeps and writes what was read (exit status 1).\n"
    "examples (from the repository root; a trailing note says what an example needs):\n"
    "  tailbeat track sample-data/campaign/b30_r1.mp4 --calib sample-data/campaign/calib.ini -o /tmp/b30_r1.csv\n"
    "  tailbeat orbit /tmp/b30_r1.csv --json\n"
    TB_CLI_EXIT_HELP;


enum { T_CALIB = 1, T_DARK, T_MOG2, T_BGS, T_THR, T_SPEED, T_AREA, T_LOST, T_ROI, T_OVERLAY, T_QUIET, T_HELP };

int tb_cmd_track(int argc, char **argv)
{
    const char *cmd = "track";
    static const struct option lo[] = {
        {"calib", required_argument, 0, T_CALIB}, {"dark-target", no_argument, 0, T_DARK},
        {"mog2", no_argument, 0, T_MOG2},         {"bg-samples", required_argument, 0, T_BGS},
        {"threshold", required_argument, 0, T_THR}, {"max-speed", required_argument, 0, T_SPEED},
        {"min-area", required_argument, 0, T_AREA}, {"lost-after", required_argument, 0, T_LOST},
        {"roi", required_argument, 0, T_ROI},     {"overlay", required_argument, 0, T_OVERLAY},
        {"quiet", no_argument, 0, T_QUIET},       {"help", no_argument, 0, T_HELP},
        {0, 0, 0, 0},
    };
    tb_track_opts o = tb_track_opts_default();
    const char *calib_path = NULL, *outpath = NULL;
    double *roi = NULL;
    long v;
    int c, rc = TB_EXIT_OK;
    optind = 1;
    while (rc == TB_EXIT_OK && (c = getopt_long(argc, argv, "o:h", lo, NULL)) != -1) {
        switch (c) {
        case 'h': case T_HELP: free(roi); fputs(TRACK_HELP, stdout); return TB_EXIT_OK;
        case 'o': outpath = optarg; break;
        case T_CALIB: calib_path = optarg; break;
        case T_DARK: o.dark_target = true; break;
        case T_MOG2: o.use_mog2 = true; break;
        case T_BGS: if (!tb_arg_int(cmd, "--bg-samples", optarg, 3, 255, &v)) rc = TB_EXIT_USAGE; else o.bg_samples = (int)v; break;
        case T_THR:
            if (!tb_arg_double(cmd, "--threshold", optarg, &o.threshold)) rc = TB_EXIT_USAGE;
            else if (!(o.threshold >= 1 && o.threshold < 255)) rc = tb_usage_error(cmd, "--threshold must be in [1, 255) grey levels, got %g", o.threshold);
            break;
        case T_SPEED:
            if (!tb_arg_double(cmd, "--max-speed", optarg, &o.max_speed_px_s)) rc = TB_EXIT_USAGE;
            else if (!(o.max_speed_px_s > 0)) rc = tb_usage_error(cmd, "--max-speed must be > 0 px/s, got %g", o.max_speed_px_s);
            break;
        case T_AREA: if (!tb_arg_int(cmd, "--min-area", optarg, 1, 1000000, &v)) rc = TB_EXIT_USAGE; else o.min_area_px = (int)v; break;
        case T_LOST:
            if (!tb_arg_double(cmd, "--lost-after", optarg, &o.lost_after_s)) rc = TB_EXIT_USAGE;
            else if (!(o.lost_after_s >= 0)) rc = tb_usage_error(cmd, "--lost-after must be >= 0 s, got %g", o.lost_after_s);
            break;
        case T_ROI:
            free(roi);
            roi = NULL;
            if (strcmp(optarg, "full") == 0) { o.roi_full_frame = true; o.roi_npts = 0; }
            else if (!parse_polygon(cmd, optarg, &roi, &o.roi_npts)) rc = TB_EXIT_USAGE;
            o.roi_xy = roi;
            break;
        case T_OVERLAY: o.overlay_path = optarg; break;
        case T_QUIET: o.quiet = true; break;
        default: rc = tb_bad_option(cmd, c);
        }
    }
    if (rc == TB_EXIT_OK && optind != argc - 1)
        rc = tb_usage_error(cmd, optind >= argc ? "a VIDEO is required" : "exactly one VIDEO expected");
    if (rc == TB_EXIT_OK && o.overlay_path && ((outpath && strcmp(o.overlay_path, outpath) == 0) || strcmp(o.overlay_path, argv[optind]) == 0))
        rc = tb_usage_error(cmd, "--overlay must differ from -o and from the VIDEO");
    tb_calib *calib = NULL;
    tb_status st = TB_OK;
    if (rc == TB_EXIT_OK && calib_path && (st = tb_calib_load(calib_path, &calib))) rc = tb_report_error(cmd, st);
    tb_traj tr = {0};
    tb_track_summary sum;
    // The output is opened before tracking, which can take minutes: a path
    // that cannot be written fails now, not after the work is done.
    tb_outfile of = {0};
    if (rc == TB_EXIT_OK && (st = tb_out_open(&of, outpath))) rc = tb_report_error(cmd, st);
    if (rc == TB_EXIT_OK) {
        st = tb_vl_track_run(argv[optind], calib, &o, &tr, &sum);
        if (st && calib_path && strstr(tb_last_error(), "calibration is for")) tb_error_prefix(calib_path);
        if (st && !sum.partial) rc = tb_report_error(cmd, st);
        else {
            // A video that stopped early: write what was read, then fail.
            char err[1024];
            snprintf(err, sizeof err, "%s", tb_last_error());
            tb_status ws = tb_traj_write(of.f, &tr);
            if (ws == TB_OK) ws = tb_out_commit(&of);
            if (ws) rc = tb_report_error(cmd, ws);
            else if (st) {
                fprintf(stderr, "tailbeat %s: %s (the %ld frames read were written)\n", cmd, err, sum.frames);
                rc = TB_EXIT_INPUT;
            } else if (!o.quiet) {
                fprintf(stderr, "tailbeat %s: %ld frames, %ld detected (%.1f %%), threshold %.0f (noise %.1f), %.0f frames/s\n",
                        cmd, sum.frames, sum.detected, 100.0 * (double)sum.detected / (double)sum.frames, sum.threshold,
                        sum.noise, (double)sum.frames / sum.elapsed_s);
            }
        }
    }
    tb_out_abort(&of);
    tb_traj_free(&tr);
    tb_calib_destroy(calib);
    free(roi);
    return rc;
}

// ---- calib ----

static const char CALIB_HELP[] =
    "usage: tailbeat calib (--rim VIDEO|IMAGE | --points CSV | --checkerboard VIDEO|IMAGE) [options] -o calib.ini\n"
    "Pixel -> pool metres, saved as an INI file for tailbeat track --calib:\n"
    "  (a) --rim SRC         the pool rim, found as the dominant circle in an image or in a\n"
    "                        video's median background, fitted as a circle of known diameter\n"
    "      --ellipse         fit an ellipse instead (camera slightly tilted)\n"
    "      --diameter-m D    pool rim diameter (default 1.75 m)\n"
    "  (b) --points CSV      four or more surveyed points: columns px,py (image) and x,y (pool m);\n"
    "                        a homography. Image size from --video VIDEO or --image-size WxH\n"
    "  (c) --checkerboard SRC  camera intrinsics and radial distortion from a checkerboard clip\n"
    "                        (OpenCV findChessboardCorners + calibrateCamera), applied before (a)\n"
    "                        or (b); alone it writes a camera-only file\n"
    "      --board CxR       inner corners (default 9x6)   --square-mm S  square size (default 50)\n"
    "      --radial N        radial coefficients fitted, 1-3 (default 2)\n"
    "      --camera FILE     intrinsics from an earlier calib file instead of a checkerboard\n"
    "  --roi x0,y0,x1,y1,... ROI polygon (px) stored in the file for track\n"
    "  --json                print the report as JSON on stdout (-o required)\n"
    "Reports the reprojection error in pixels and millimetres on stderr.\n"
    "examples (from the repository root; a trailing note says what an example needs):\n"
    "  tailbeat calib --checkerboard sample-data/campaign/checkerboard.mp4 -o /tmp/camera.ini\n"
    "  tailbeat calib --points sample-data/campaign/survey.csv --camera /tmp/camera.ini --video sample-data/campaign/b30_r1.mp4 -o /tmp/calib.ini\n"
    TB_CLI_EXIT_HELP;


enum { C_RIM = 1, C_ELLIPSE, C_DIAM, C_POINTS, C_VIDEO, C_SIZE, C_CHECK, C_BOARD, C_SQUARE, C_RADIAL, C_CAMERA, C_ROI, C_JSON, C_HELP };

int tb_cmd_calib(int argc, char **argv)
{
    const char *cmd = "calib";
    static const struct option lo[] = {
        {"rim", required_argument, 0, C_RIM},          {"ellipse", no_argument, 0, C_ELLIPSE},
        {"diameter-m", required_argument, 0, C_DIAM},  {"points", required_argument, 0, C_POINTS},
        {"video", required_argument, 0, C_VIDEO},      {"image-size", required_argument, 0, C_SIZE},
        {"checkerboard", required_argument, 0, C_CHECK}, {"board", required_argument, 0, C_BOARD},
        {"square-mm", required_argument, 0, C_SQUARE}, {"radial", required_argument, 0, C_RADIAL},
        {"camera", required_argument, 0, C_CAMERA},    {"roi", required_argument, 0, C_ROI},
        {"json", no_argument, 0, C_JSON},              {"help", no_argument, 0, C_HELP},
        {0, 0, 0, 0},
    };
    tb_calib_opts o = tb_calib_opts_default();
    const char *outpath = NULL, *video = NULL;
    double *roi = NULL, sq_mm = 50;
    bool json = false;
    long v;
    int c, rc = TB_EXIT_OK;
    optind = 1;
    while (rc == TB_EXIT_OK && (c = getopt_long(argc, argv, "o:h", lo, NULL)) != -1) {
        switch (c) {
        case 'h': case C_HELP: free(roi); fputs(CALIB_HELP, stdout); return TB_EXIT_OK;
        case 'o': outpath = optarg; break;
        case C_RIM: o.rim_source = optarg; break;
        case C_ELLIPSE: o.ellipse = true; break;
        case C_DIAM:
            if (!tb_arg_double(cmd, "--diameter-m", optarg, &o.pool_diameter_m)) rc = TB_EXIT_USAGE;
            else if (!(o.pool_diameter_m > 0)) rc = tb_usage_error(cmd, "--diameter-m must be > 0, got %g", o.pool_diameter_m);
            break;
        case C_POINTS: o.points_path = optarg; break;
        case C_VIDEO: video = optarg; break;
        case C_SIZE: if (!parse_size(cmd, "--image-size", optarg, &o.width, &o.height)) rc = TB_EXIT_USAGE; break;
        case C_CHECK: o.checkerboard = optarg; break;
        case C_BOARD: if (!parse_size(cmd, "--board", optarg, &o.board_cols, &o.board_rows)) rc = TB_EXIT_USAGE; break;
        case C_SQUARE:
            if (!tb_arg_double(cmd, "--square-mm", optarg, &sq_mm)) rc = TB_EXIT_USAGE;
            else if (!(sq_mm > 0)) rc = tb_usage_error(cmd, "--square-mm must be > 0, got %g", sq_mm);
            break;
        case C_RADIAL: if (!tb_arg_int(cmd, "--radial", optarg, 1, 3, &v)) rc = TB_EXIT_USAGE; else o.nradial = (int)v; break;
        case C_CAMERA: o.camera_path = optarg; break;
        case C_ROI:
            free(roi);
            roi = NULL;
            if (!parse_polygon(cmd, optarg, &roi, &o.roi_npts)) rc = TB_EXIT_USAGE;
            o.roi_xy = roi;
            break;
        case C_JSON: json = true; break;
        default: rc = tb_bad_option(cmd, c);
        }
    }
    o.square_m = sq_mm * 1e-3;
    if (rc == TB_EXIT_OK && optind < argc) rc = tb_usage_error(cmd, "unexpected argument '%s'", argv[optind]);
    if (rc == TB_EXIT_OK && o.rim_source && o.points_path) rc = tb_usage_error(cmd, "--rim and --points are alternatives");
    if (rc == TB_EXIT_OK && !o.rim_source && !o.points_path && !o.checkerboard)
        rc = tb_usage_error(cmd, "one of --rim, --points or --checkerboard is required");
    if (rc == TB_EXIT_OK && o.checkerboard && o.camera_path) rc = tb_usage_error(cmd, "--checkerboard and --camera are alternatives");
    if (rc == TB_EXIT_OK && json && (!outpath || strcmp(outpath, "-") == 0)) rc = tb_usage_error(cmd, "--json needs -o FILE");
    tb_status st = TB_OK;
    if (rc == TB_EXIT_OK && video) {
        // Only the image size is taken from the video.
        int w = 0, h = 0;
        st = tb_vl_video_size(video, &w, &h);
        if (st) rc = tb_report_error(cmd, st);
        else if (o.width && (o.width != w || o.height != h))
            rc = tb_report_error(cmd, tb_fail(TB_ERR_INPUT, "--image-size %dx%d does not match %s (%dx%d)", o.width, o.height, video, w, h));
        else { o.width = w; o.height = h; }
    }
    tb_calib *cal = NULL;
    tb_calib_report rep;
    if (rc == TB_EXIT_OK && (st = tb_vl_calib_create(&o, &cal, &rep))) rc = tb_report_error(cmd, st);
    if (rc == TB_EXIT_OK && (st = tb_calib_save(cal, outpath))) rc = tb_report_error(cmd, st);
    if (rc == TB_EXIT_OK) {
        if (rep.has_camera && o.checkerboard)
            fprintf(stderr, "tailbeat calib: camera from %d checkerboard views: fx %.2f fy %.2f px, centre (%.1f, %.1f), k1 %.4f k2 %.4f, RMS %.3f px\n",
                    rep.camera_views, rep.camera.fx, rep.camera.fy, rep.camera.cx, rep.camera.cy, rep.camera.k1, rep.camera.k2,
                    rep.camera_rms_px);
        if (strcmp(rep.method, "camera") != 0)
            fprintf(stderr, "tailbeat calib: %s from %d points: reprojection RMS %.3f px = %.2f mm (max %.3f px), %.1f px/m\n",
                    rep.method, rep.npoints, rep.rms_px, rep.rms_mm, rep.max_px, rep.scale_px_per_m);
        if (json) {
            tb_json j;
            tb_json_init(&j, stdout, true);
            tb_json_obj(&j, NULL);
            tb_json_str(&j, "method", rep.method);
            tb_json_int(&j, "points", rep.npoints);
            tb_json_num(&j, "rms_px", rep.rms_px);
            tb_json_num(&j, "rms_mm", rep.rms_mm);
            tb_json_num(&j, "max_px", rep.max_px);
            tb_json_num(&j, "scale_px_per_m", rep.scale_px_per_m);
            tb_json_bool(&j, "camera", rep.has_camera);
            if (rep.has_camera) {
                tb_json_num(&j, "fx", rep.camera.fx);
                tb_json_num(&j, "fy", rep.camera.fy);
                tb_json_num(&j, "cx", rep.camera.cx);
                tb_json_num(&j, "cy", rep.camera.cy);
                tb_json_num(&j, "k1", rep.camera.k1);
                tb_json_num(&j, "k2", rep.camera.k2);
                tb_json_int(&j, "camera_views", rep.camera_views);
                tb_json_num(&j, "camera_rms_px", rep.camera_rms_px);
            }
            tb_json_end(&j, '}');
            tb_json_finish(&j);
        }
    }
    tb_calib_destroy(cal);
    free(roi);
    return rc;
}

// ---- render ----

static const char RENDER_HELP[] =
    "usage: tailbeat render TRAJ.csv -o video.mp4 [--truth truth.csv] [--survey points.csv] [options]\n"
    "       tailbeat render --checkerboard -o clip.mp4 [--board 9x6] [--square-mm 50] [--frames 60] [camera options]\n"
    "Renders a synthetic overhead pool video (H.264) of the LED following TRAJ's x,y\n"
    "(pool m, resampled at --fps), with a realistic camera and impairments. --truth\n"
    "writes the exact LED pixel and pool position of every frame and which are\n"
    "occluded (labelled '# synthetic: true' with the parameters); --survey writes 8\n"
    "surveyed marks around the pool (px,py,x,y) for tailbeat calib --points.\n"
    "scene and camera:\n"
    "  --size WxH (640x480)  --fps F (30)  --pool-diameter-m D (1.75)\n"
    "  --camera-height-m H (2.5)  --focal-px F (630)  --tilt-deg T (3)  --tilt-axis-deg A (30)\n"
    "  --k1 K (-0.12)  --k2 K (0.02)   radial lens distortion\n"
    "  --pool-level L (14)  --deck-level L (34)  --rim-level L (60)  --vignetting V (0.25)\n"
    "LED and impairments:\n"
    "  --led-color NAME|B,G,R (yellow)  --led-sigma-px S (1.6)  --led-gain G (3: saturated core)\n"
    "  --halo-sigma-px S (5)  --halo-gain G (0.18)\n"
    "  --noise SD (2 grey levels)  --ghost-gain G (0.35)  --ghost-scale S (0.8: mirrored through the centre)\n"
    "  --occlusion-rate-hz R (0.15)  --occlusion-s MIN,MAX (0.1,0.3)  --seed N (1)\n"
    "  --ideal               no tilt, distortion, noise, ghost, occlusion or vignetting\n"
    "examples (from the repository root; a trailing note says what an example needs):\n"
    "  tailbeat sim --bias-deg 30 --amp-deg 15 --freq-hz 0.9 --t-end 5 -o /tmp/b30-5s.csv\n"
    "  tailbeat render /tmp/b30-5s.csv -o /tmp/b30-5s.mp4 --truth /tmp/b30-5s-truth.csv\n"
    TB_CLI_EXIT_HELP;


enum {
    R_TRUTH = 1, R_SURVEY, R_CHECK, R_BOARD, R_SQUARE, R_FRAMES, R_SIZE, R_FPS, R_POOL, R_HEIGHT, R_FOCAL, R_TILT, R_AXIS,
    R_K1, R_K2, R_PLEVEL, R_DLEVEL, R_RLEVEL, R_VIGN, R_COLOR, R_LSIG, R_LGAIN, R_HSIG, R_HGAIN, R_NOISE, R_GGAIN, R_GSCALE,
    R_ORATE, R_OS, R_SEED, R_IDEAL, R_HELP
};

static bool parse_color(const char *s, unsigned char bgr[3])
{
    static const struct { const char *name; unsigned char c[3]; } N[] = {
        {"yellow", {0, 255, 255}}, {"red", {0, 0, 255}}, {"green", {0, 255, 0}}, {"blue", {255, 0, 0}},
        {"white", {255, 255, 255}}, {"cyan", {255, 255, 0}}, {"magenta", {255, 0, 255}},
    };
    for (size_t i = 0; i < sizeof N / sizeof N[0]; i++)
        if (strcmp(s, N[i].name) == 0) { memcpy(bgr, N[i].c, 3); return true; }
    int b, g, r;
    char end;
    if (sscanf(s, "%d,%d,%d%c", &b, &g, &r, &end) != 3 || b < 0 || b > 255 || g < 0 || g > 255 || r < 0 || r > 255) return false;
    bgr[0] = (unsigned char)b;
    bgr[1] = (unsigned char)g;
    bgr[2] = (unsigned char)r;
    return true;
}

int tb_cmd_render(int argc, char **argv)
{
    const char *cmd = "render";
    static const struct option lo[] = {
        {"truth", required_argument, 0, R_TRUTH}, {"survey", required_argument, 0, R_SURVEY},
        {"checkerboard", no_argument, 0, R_CHECK}, {"board", required_argument, 0, R_BOARD},
        {"square-mm", required_argument, 0, R_SQUARE}, {"frames", required_argument, 0, R_FRAMES},
        {"size", required_argument, 0, R_SIZE}, {"fps", required_argument, 0, R_FPS},
        {"pool-diameter-m", required_argument, 0, R_POOL}, {"camera-height-m", required_argument, 0, R_HEIGHT},
        {"focal-px", required_argument, 0, R_FOCAL}, {"tilt-deg", required_argument, 0, R_TILT},
        {"tilt-axis-deg", required_argument, 0, R_AXIS}, {"k1", required_argument, 0, R_K1},
        {"k2", required_argument, 0, R_K2}, {"pool-level", required_argument, 0, R_PLEVEL},
        {"deck-level", required_argument, 0, R_DLEVEL}, {"rim-level", required_argument, 0, R_RLEVEL},
        {"vignetting", required_argument, 0, R_VIGN}, {"led-color", required_argument, 0, R_COLOR},
        {"led-sigma-px", required_argument, 0, R_LSIG}, {"led-gain", required_argument, 0, R_LGAIN},
        {"halo-sigma-px", required_argument, 0, R_HSIG}, {"halo-gain", required_argument, 0, R_HGAIN},
        {"noise", required_argument, 0, R_NOISE}, {"ghost-gain", required_argument, 0, R_GGAIN},
        {"ghost-scale", required_argument, 0, R_GSCALE}, {"occlusion-rate-hz", required_argument, 0, R_ORATE},
        {"occlusion-s", required_argument, 0, R_OS}, {"seed", required_argument, 0, R_SEED},
        {"ideal", no_argument, 0, R_IDEAL}, {"help", no_argument, 0, R_HELP},
        {0, 0, 0, 0},
    };
    tb_render_opts o = tb_render_opts_default();
    const char *outpath = NULL, *truth = NULL, *survey = NULL;
    bool checker = false;
    int bc = 9, br = 6;
    double sq_mm = 50;
    long v, frames = 60;
    int c, rc = TB_EXIT_OK;
    optind = 1;
    while (rc == TB_EXIT_OK && (c = getopt_long(argc, argv, "o:h", lo, NULL)) != -1) {
        double *d = NULL;
        const char *name = NULL;
        switch (c) {
        case 'h': case R_HELP: fputs(RENDER_HELP, stdout); return TB_EXIT_OK;
        case 'o': outpath = optarg; break;
        case R_TRUTH: truth = optarg; break;
        case R_SURVEY: survey = optarg; break;
        case R_CHECK: checker = true; break;
        case R_BOARD: if (!parse_size(cmd, "--board", optarg, &bc, &br)) rc = TB_EXIT_USAGE; break;
        case R_SQUARE: d = &sq_mm; name = "--square-mm"; break;
        case R_FRAMES: if (!tb_arg_int(cmd, "--frames", optarg, 1, 100000, &frames)) rc = TB_EXIT_USAGE; break;
        case R_SIZE: if (!parse_size(cmd, "--size", optarg, &o.width, &o.height)) rc = TB_EXIT_USAGE; break;
        case R_FPS: d = &o.fps; name = "--fps"; break;
        case R_POOL: d = &o.pool_diameter_m; name = "--pool-diameter-m"; break;
        case R_HEIGHT: d = &o.camera_height_m; name = "--camera-height-m"; break;
        case R_FOCAL: d = &o.focal_px; name = "--focal-px"; break;
        case R_TILT: d = &o.tilt_deg; name = "--tilt-deg"; break;
        case R_AXIS: d = &o.tilt_axis_deg; name = "--tilt-axis-deg"; break;
        case R_K1: d = &o.k1; name = "--k1"; break;
        case R_K2: d = &o.k2; name = "--k2"; break;
        case R_PLEVEL: d = &o.pool_level; name = "--pool-level"; break;
        case R_DLEVEL: d = &o.deck_level; name = "--deck-level"; break;
        case R_RLEVEL: d = &o.rim_level; name = "--rim-level"; break;
        case R_VIGN: d = &o.vignetting; name = "--vignetting"; break;
        case R_COLOR:
            if (!parse_color(optarg, o.led_bgr)) rc = tb_usage_error(cmd, "--led-color: a name (yellow, red, ...) or B,G,R 0-255, got '%s'", optarg);
            break;
        case R_LSIG: d = &o.led_sigma_px; name = "--led-sigma-px"; break;
        case R_LGAIN: d = &o.led_gain; name = "--led-gain"; break;
        case R_HSIG: d = &o.halo_sigma_px; name = "--halo-sigma-px"; break;
        case R_HGAIN: d = &o.halo_gain; name = "--halo-gain"; break;
        case R_NOISE: d = &o.noise_sigma; name = "--noise"; break;
        case R_GGAIN: d = &o.ghost_gain; name = "--ghost-gain"; break;
        case R_GSCALE: d = &o.ghost_scale; name = "--ghost-scale"; break;
        case R_ORATE: d = &o.occlusion_rate_hz; name = "--occlusion-rate-hz"; break;
        case R_OS: {
            char *comma = strchr(optarg, ',');
            if (!comma) { rc = tb_usage_error(cmd, "--occlusion-s needs MIN,MAX seconds"); break; }
            *comma = '\0';
            if (!tb_arg_double(cmd, "--occlusion-s", optarg, &o.occlusion_min_s) ||
                !tb_arg_double(cmd, "--occlusion-s", comma + 1, &o.occlusion_max_s))
                rc = TB_EXIT_USAGE;
            *comma = ',';
            break;
        }
        case R_SEED: if (!tb_arg_int(cmd, "--seed", optarg, 0, 2147483647L, &v)) rc = TB_EXIT_USAGE; else o.seed = (unsigned long long)v; break;
        case R_IDEAL:
            o.tilt_deg = o.k1 = o.k2 = o.noise_sigma = o.ghost_gain = o.occlusion_rate_hz = o.vignetting = 0;
            break;
        default: rc = tb_bad_option(cmd, c);
        }
        if (d && !tb_arg_double(cmd, name, optarg, d)) rc = TB_EXIT_USAGE;
    }
    if (rc) return rc;
    if (!outpath || strcmp(outpath, "-") == 0) return tb_usage_error(cmd, "-o video.mp4 is required (a video cannot go to stdout)");
    // One file for two outputs: the later one would silently replace the other.
    if ((truth && strcmp(truth, outpath) == 0) || (survey && strcmp(survey, outpath) == 0) || (truth && survey && strcmp(truth, survey) == 0))
        return tb_usage_error(cmd, "-o, --truth and --survey must be different files");
    tb_status st;
    if (checker) {
        if (optind < argc) return tb_usage_error(cmd, "--checkerboard takes no trajectory");
        if (truth || survey) return tb_usage_error(cmd, "--truth and --survey go with a trajectory, not --checkerboard");
        st = tb_vl_render_checkerboard(&o, bc, br, sq_mm * 1e-3, (int)frames, outpath);
        return st ? tb_report_error(cmd, st) : TB_EXIT_OK;
    }
    if (optind != argc - 1) return tb_usage_error(cmd, optind >= argc ? "a trajectory CSV is required" : "exactly one trajectory expected");
    tb_traj tr;
    if ((st = tb_traj_read(argv[optind], &tr))) return tb_report_error(cmd, st);
    st = tb_vl_render_video(&tr, &o, outpath, truth, survey);
    tb_traj_free(&tr);
    return st ? tb_report_error(cmd, st) : TB_EXIT_OK;
}
