/// \file video.h
/// The video library (libtailbeat-video, pkg-config tailbeat-video): LED
/// tracking in overhead video, building a calibration from images, and the
/// synthetic pool-video renderer. Everything that touches pixels lives in
/// video-tools/; OpenCV and FFmpeg enter only through video-tools/cv_bridge.cpp.
/// The options' defaults need no pixels and are in the core (libtailbeat), as
/// is the calibration file and its map (calib_file.h).
#ifndef TAILBEAT_VIDEO_H
#define TAILBEAT_VIDEO_H

#include <stdbool.h>

#include "tailbeat/calib_file.h"
#include "tailbeat/traj.h"

#ifdef __cplusplus
extern "C" {
#endif

/// How `tailbeat calib` builds a calibration; start from tb_calib_opts_default().
/// Exactly one of rim_source and points_path gives the pixel -> pool map; a
/// camera (checkerboard or camera_path) is optional and applied first.
typedef struct tb_calib_opts {
    const char *rim_source;     ///< (a) video or image whose pool rim is fitted; NULL: none
    bool ellipse;               ///< (a) fit an ellipse (tilted camera) instead of a circle
    double pool_diameter_m;     ///< (a) rim diameter (default 1.75 m, the paper's pool)
    const char *points_path;    ///< (b) CSV with columns px,py,x,y (px, m), >= 4 rows; NULL: none
    const char *checkerboard;   ///< (c) checkerboard video or image; NULL: none
    int board_cols, board_rows; ///< (c) inner corners (default 9 x 6)
    double square_m;            ///< (c) checkerboard square size (default 0.05 m)
    int nradial;                ///< (c) radial coefficients estimated, 1-3 (default 2)
    const char *camera_path;    ///< intrinsics from an earlier calibration file; NULL: none
    int width, height;          ///< image size when only points are given (0: from the sources)
    const double *roi_xy;       ///< optional ROI polygon stored with the calibration (x y pairs, px)
    int roi_npts;
} tb_calib_opts;

tb_calib_opts tb_calib_opts_default(void);

/// What a calibration achieved (reprojection errors of the points it fitted).
typedef struct tb_calib_report {
    char method[32];          ///< "circle", "ellipse", "homography", "camera"
    int npoints;              ///< points fitted (rim samples or surveyed points)
    double rms_px;            ///< RMS reprojection error, px
    double rms_mm;            ///< the same in pool millimetres
    double max_px;            ///< largest reprojection error, px
    bool has_camera;
    tb_camera camera;         ///< intrinsics when has_camera
    int camera_views;         ///< checkerboard views used
    double camera_rms_px;     ///< calibrateCamera RMS reprojection error, px
    double scale_px_per_m;    ///< mean image scale at the pool centre
} tb_calib_report;

/// Builds a calibration. Errors name the source file and what is wrong.
tb_status tb_calib_create(const tb_calib_opts *o, tb_calib **out, tb_calib_report *rep);

/// Tracker options; start from tb_track_opts_default().
typedef struct tb_track_opts {
    bool dark_target;          ///< dark object on light background (default: bright LED)
    bool use_mog2;             ///< OpenCV MOG2 background instead of the per-pixel median
    int bg_samples;            ///< frames sampled for the median background (default 25)
    double threshold;          ///< difference threshold, grey levels; NaN: automatic
    double max_speed_px_s;     ///< speed gate after the first fix (default 600 px/s)
    bool quiet;                ///< no progress bar
    const char *overlay_path;  ///< .mp4 or .png overlay for checking by eye; NULL: none
    int min_area_px;           ///< smallest blob accepted (default 2 px)
    const double *roi_xy;      ///< ROI polygon (x y pairs, px); NULL: from the calibration or automatic
    int roi_npts;              ///< vertices in roi_xy
    bool roi_full_frame;       ///< no ROI: search the whole frame
    double lost_after_s;       ///< time without a fix before searching the whole ROI (default 0.5 s)
} tb_track_opts;

tb_track_opts tb_track_opts_default(void);

/// What a tracking run saw (filled even when it fails part-way).
typedef struct tb_track_summary {
    long frames;               ///< frames read
    long frames_declared;      ///< frames the container declares (-1: unknown)
    long detected;             ///< frames with a fix
    double threshold;          ///< difference threshold used, grey levels
    double noise;              ///< background noise estimate (robust SD), grey levels
    double brightest_diff;     ///< largest background difference seen in a searched region
    double roi_cx, roi_cy, roi_r; ///< ROI circle when found automatically (px; NaN otherwise)
    double t_last_s;           ///< presentation time of the last frame read
    double fps;                ///< nominal frame rate
    double elapsed_s;          ///< wall-clock time of the run
    bool partial;              ///< the video stopped early: the trajectory holds what was read
} tb_track_summary;

/// Tracks the target in `video`. Writes t, x, y (metres when `calib` is not
/// NULL, else NaN), px, py, ok, area_px, peak. A video that ends early or is
/// corrupt keeps what was read in `out` and returns TB_ERR_INPUT saying where.
tb_status tb_track_video(const char *video, const tb_calib *calib, const tb_track_opts *o, tb_traj *out);
/// The same, also reporting what the run saw in `sum` (may be NULL).
tb_status tb_track_run(const char *video, const tb_calib *calib, const tb_track_opts *o, tb_traj *out,
                       tb_track_summary *sum);

/// Frame size of a video (px); errors as tb_track_video's for unreadable files.
tb_status tb_video_size(const char *video, int *width, int *height);

/// Synthetic pool-video renderer options; start from tb_render_opts_default().
/// Every impairment has a realistic default; set it to 0 to switch it off.
typedef struct tb_render_opts {
    int width, height;         ///< frame size (default 640 x 480 px)
    double fps;                ///< frame rate (default 30 /s)
    double pool_diameter_m;    ///< default 1.75 m
    double camera_height_m;    ///< camera above the water (default 2.5 m)
    double focal_px;           ///< focal length (default 630 px: the pool fills the frame)
    double tilt_deg;           ///< camera tilt from vertical (default 3 deg)
    double tilt_axis_deg;      ///< direction of the tilt axis in the image (default 30 deg)
    double k1, k2;             ///< radial lens distortion (default -0.12, 0.02)
    double noise_sigma;        ///< sensor noise SD, grey levels (default 2)
    double led_sigma_px;       ///< LED spot Gaussian SD (default 1.6 px)
    double led_gain;           ///< LED peak / saturation (default 3: clipped core)
    double halo_sigma_px;      ///< halo SD (default 5 px)
    double halo_gain;          ///< halo peak relative to saturation (default 0.18)
    unsigned char led_bgr[3];  ///< LED colour, B G R (default yellow 0, 255, 255)
    double ghost_gain;         ///< reflection brightness relative to the LED (default 0.35)
    double ghost_scale;        ///< reflection position: mirrored through the image centre at this scale (default 0.8)
    double occlusion_rate_hz;  ///< occlusions per second (default 0.15)
    double occlusion_min_s, occlusion_max_s; ///< occlusion duration range (default 0.1-0.3 s)
    double pool_level, deck_level, rim_level; ///< grey levels of water, deck, rim line (default 14, 34, 60)
    double vignetting;         ///< brightness fall-off at the frame corner (default 0.25)
    unsigned long long seed;   ///< random seed for noise and occlusions (default 1)
} tb_render_opts;

tb_render_opts tb_render_opts_default(void);

/// The renderer's camera as a calibration-free model: intrinsics, and the
/// exact projection of a pool point (m) to the distorted image (px).
void tb_render_camera(const tb_render_opts *o, tb_camera *cam);
void tb_render_project(const tb_render_opts *o, double x_m, double y_m, double *px, double *py);

/// Renders a trajectory (pool metres, its t column resampled at o->fps) to an
/// H.264 video. `truth_path` (may be NULL) receives a CSV with the exact
/// pixel and pool position of the LED in every frame, whether it is occluded,
/// and the reflection's position, labelled `# synthetic: true` with the
/// parameters. `survey_path` (may be NULL) receives surveyed marks around the
/// pool (columns px,py,x,y), for `tailbeat calib --points`.
tb_status tb_render_video(const tb_traj *tr, const tb_render_opts *o, const char *video_path, const char *truth_path,
                          const char *survey_path);
/// Renders a checkerboard calibration clip (cols x rows inner corners, square
/// size in m) moving in front of the same camera, `nframes` frames long.
tb_status tb_render_checkerboard(const tb_render_opts *o, int cols, int rows, double square_m, int nframes,
                                 const char *video_path);

#ifdef __cplusplus
}
#endif
#endif
