// The calibration's representation, shared by its file and map (src/,
// core) and by the code that builds one from images (video-tools/calib.c).
// Private to the libraries.
#ifndef TB_CALIB_INT_H
#define TB_CALIB_INT_H

#include <stdbool.h>

#include "tailbeat/calib_file.h"

enum { MAX_ROI = 1024 };

struct tb_calib {
    int width, height;        // image size, px
    bool has_camera;
    tb_camera cam;
    bool has_pool;
    char method[32];
    double diameter_m;        // (a) only; NaN otherwise
    double H[9], Hinv[9];     // undistorted px -> pool m, and back
    double rms_px, rms_mm;    // reprojection errors of the fit
    int roi_n;
    double *roi_xy;
};

// A calibration with nothing in it (NaN errors and diameter); NULL when out of memory.
tb_calib *tb_calib_new(void);
// Replaces the ROI polygon by a copy of n x y pairs (px).
tb_status tb_calib_set_roi(tb_calib *c, const double *xy, int n);
// Removes lens distortion from an image point (px): fixed-point iteration, as
// cv::undistortPoints; the result is in undistorted px of the same camera matrix.
void tb_calib_undistort_px(const tb_camera *k, double u, double v, double *uu, double *vv);
// (X, Y) = H (x, y) in homogeneous coordinates.
void tb_calib_apply_h(const double H[9], double x, double y, double *X, double *Y);
// Inverse of a 3x3 matrix; false when singular.
bool tb_calib_invert3(const double a[9], double inv[9]);

#endif
