/// \file calib_file.h
/// A pixel -> pool calibration as a file and a map, without pixels: the
/// calibration INI (load, save), the camera intrinsics it may hold, and the
/// map between image points and pool metres, applied to tracks. In the core
/// (libtailbeat, src/calib_file.c), so that every command that reads a
/// calibrated track works without the video library; building a calibration
/// from images is tb_calib_create() in video.h.
#ifndef TAILBEAT_CALIB_FILE_H
#define TAILBEAT_CALIB_FILE_H

#include <stdbool.h>

#include "tailbeat/traj.h"

#ifdef __cplusplus
extern "C" {
#endif

/// Pixel -> pool calibration (INI file written by `tailbeat calib`).
typedef struct tb_calib tb_calib;

/// Loads a calibration file; errors name the file and line.
tb_status tb_calib_load(const char *path, tb_calib **out);
/// Frees a calibration; accepts NULL.
void tb_calib_destroy(tb_calib *c);
/// Image size the calibration was made for (for checking against a video).
void tb_calib_image_size(const tb_calib *c, int *width, int *height);
/// Maps an image point (pixels, distorted as recorded) to pool metres: lens
/// distortion removed first when the calibration has a camera. With a rim
/// calibration the origin is the pool centre, x to the image right, y to the
/// image top; with surveyed points, the points' frame. NaN without a pool map.
void tb_calib_to_pool(const tb_calib *c, double px, double py, double *x_m, double *y_m);
/// Gives an uncalibrated track its pool positions: x, y from px, py for every
/// sample with an image position (and ok != 0 when the track has `ok`). Refuses,
/// with a message starting with `what` (the file), a track without px, py, one
/// that already has x, y (which would be replaced: ambiguous) and a
/// calibration without a pixel -> pool map.
tb_status tb_calib_apply(const tb_calib *c, tb_traj *tr, const char *what);

/// Camera intrinsics with OpenCV's distortion model (radial k1, k2, k3,
/// tangential p1, p2), for the image size it was made for.
typedef struct tb_camera {
    double fx, fy;     ///< focal lengths, px
    double cx, cy;     ///< principal point, px
    double k1, k2, p1, p2, k3; ///< distortion coefficients (dimensionless)
    int width, height; ///< image size, px
} tb_camera;

/// Writes the calibration INI (atomically; "-" is stdout).
tb_status tb_calib_save(const tb_calib *c, const char *path);
/// Intrinsics; false when the calibration has none.
bool tb_calib_camera(const tb_calib *c, tb_camera *out);
/// True when the calibration holds a pool map (not only intrinsics).
bool tb_calib_has_pool(const tb_calib *c);
/// Maps pool metres to an image point (pixels, with lens distortion).
void tb_calib_to_image(const tb_calib *c, double x_m, double y_m, double *px, double *py);
/// ROI polygon stored in the calibration (x y pairs, px; borrowed), or 0 points.
int tb_calib_roi(const tb_calib *c, const double **xy);

#ifdef __cplusplus
}
#endif
#endif
