/// \file video.h
/// LED tracking in overhead video, calibration to pool coordinates, and the
/// synthetic pool-video renderer (issue: video). Everything that touches pixels
/// lives in video-tools/; OpenCV enters only through video-tools/cv_bridge.cpp.
#ifndef TAILBEAT_VIDEO_H
#define TAILBEAT_VIDEO_H

#include <stdbool.h>

#include "tailbeat/traj.h"

#ifdef __cplusplus
extern "C" {
#endif

/// Pixel -> pool calibration (INI file written by `tailbeat calib`).
typedef struct tb_calib tb_calib;

/// Loads a calibration file; errors name the file and line.
tb_status tb_calib_load(const char *path, tb_calib **out);
void tb_calib_destroy(tb_calib *c);
/// Image size the calibration was made for (for checking against a video).
void tb_calib_image_size(const tb_calib *c, int *width, int *height);
/// Maps an image point (pixels) to pool metres.
void tb_calib_to_pool(const tb_calib *c, double px, double py, double *x_m, double *y_m);

/// Tracker options; start from tb_track_opts_default().
typedef struct tb_track_opts {
    bool dark_target;          ///< dark object on light background (default: bright LED)
    bool use_mog2;             ///< OpenCV MOG2 background instead of the per-pixel median
    int bg_samples;            ///< frames sampled for the median background
    double threshold;          ///< difference threshold; NaN: automatic
    double max_speed_px_s;     ///< speed gate after the first fix
    bool quiet;                ///< no progress bar
    const char *overlay_path;  ///< .mp4 or .png overlay for checking by eye; NULL: none
} tb_track_opts;

tb_track_opts tb_track_opts_default(void);

/// Tracks the target in `video`. Writes t, x, y (metres when `calib` is not
/// NULL, else NaN), px, py, ok, area_px, peak. A video that ends early or is
/// corrupt keeps what was read in `out` and returns TB_ERR_INPUT saying where.
tb_status tb_track_video(const char *video, const tb_calib *calib, const tb_track_opts *o, tb_traj *out);

#ifdef __cplusplus
}
#endif
#endif
