// The only door to OpenCV: a C API of opaque handles implemented in
// cv_bridge.cpp. No OpenCV type appears here. Private to the library.
//
// Conventions: images are 8-bit grey (1 channel), 8-bit BGR (3 channels) or
// 32-bit float grey; pixel (x, y) has its centre at integer coordinates.
// Every create has a destroy that accepts NULL. Errors are tb_status values
// with a message (tb_fail) naming the file or the operation.
#ifndef TB_CV_BRIDGE_H
#define TB_CV_BRIDGE_H

#include <stdbool.h>
#include <stddef.h>

#include "tailbeat/status.h"

#ifdef __cplusplus
extern "C" {
#endif

// An image (cv::Mat inside).
typedef struct tb_cv_image tb_cv_image;

typedef enum tb_cv_depth { TB_CV_U8 = 0, TB_CV_F32 = 1 } tb_cv_depth;

// A rectangle in pixels: x, y top-left, w, h size.
typedef struct tb_cv_rect {
    int x, y, w, h;
} tb_cv_rect;

// Creates a w x h image with `channels` (1 or 3) of `depth`, filled with 0.
tb_status tb_cv_image_create(int w, int h, int channels, tb_cv_depth depth, tb_cv_image **out);
void tb_cv_image_destroy(tb_cv_image *im);
// Size and layout. `data` is borrowed: valid while the image lives and is not
// resized (reading a frame of another size into it reallocates it).
void tb_cv_image_info(const tb_cv_image *im, int *w, int *h, int *channels);
unsigned char *tb_cv_image_data(tb_cv_image *im, size_t *stride_bytes);
const unsigned char *tb_cv_image_cdata(const tb_cv_image *im, size_t *stride_bytes);
// Copies src into dst (converting BGR to grey when dst has one channel and
// src three, or grey to BGR in the other direction; 8-bit only).
tb_status tb_cv_image_convert(const tb_cv_image *src, tb_cv_image *dst);
// Reads a PNG/JPEG image (grey when `grey`), decoded by FFmpeg.
tb_status tb_cv_imread(const char *path, bool grey, tb_cv_image **out);

// ---- video reading, background and detection (tracker) ----

// A video being read: its best video stream, decoded by FFmpeg's libraries
// (libavformat, libavcodec) on two decoder threads.
typedef struct tb_cv_reader tb_cv_reader;

// Opens a video. A missing file, a file FFmpeg cannot open as a video (with
// the reason: unknown format, no video stream, unsupported codec) and a video
// without a decodable first frame are TB_ERR_INPUT.
tb_status tb_cv_reader_open(const char *path, tb_cv_reader **out);
void tb_cv_reader_destroy(tb_cv_reader *r);
// Frame size (px), nominal frame rate (1/s) and the frame count the container
// declares or its duration implies (-1 when unknown).
void tb_cv_reader_info(const tb_cv_reader *r, int *w, int *h, double *fps, long *nframes);
// Reads the next frame into `frame`: grey when `frame` has one channel (the
// luma plane stretched to full range, the grey levels OpenCV's BGR -> grey
// conversion gives), BGR when three. Frames are decoded ahead in a thread of
// the reader's own, converted to the kind of the first read's `frame`, and
// `frame` trades its buffer with the reader's: pointers from
// tb_cv_image_data(frame) are valid until the next read. `t_s` receives the
// frame's presentation time in seconds from the stream's start, or NaN when
// the stream gives none. At the end of the stream `*eof` is set and `frame`
// is unchanged. Where decoding stops early (a read error, a packet the decoder
// rejects, a frame it marks corrupt) the frames before are delivered, then
// TB_ERR_INPUT says where and why.
tb_status tb_cv_reader_read(tb_cv_reader *r, tb_cv_image *frame, double *t_s, bool *eof);
// Restarts reading from the first frame.
tb_status tb_cv_reader_rewind(tb_cv_reader *r);

// For benchmarks: reads every frame of `path` with cv::VideoCapture (BGR, as
// OpenCV's users get them), giving the count and the seconds it took. Only in
// the benchmark's build of the bridge (-DTB_CV_VIDEOIO, linking OpenCV's videoio).
tb_status tb_cv_opencv_read_loop(const char *path, long *frames, double *seconds);

// Per-pixel median (grey) of `nsamples` frames spread evenly over the video,
// which is robust to a target passing through (it covers each pixel in fewer
// than half of the samples); the median is taken again without the pixels
// where each sample differs from it (dilated), so that a slow target that
// lingers in half the samples does not leak into the background. The samples are key frames (the others are
// skipped undecoded) when the video has enough of them (fast); otherwise frames read in
// order (short videos) or by seeking (long ones). `bg` (1 channel, 8-bit, frame size) receives the median; `noise`
// the robust standard deviation (1.4826 MAD) of sample - median in grey
// levels. Leaves the reader rewound.
tb_status tb_cv_median_background(tb_cv_reader *r, int nsamples, tb_cv_image *bg, double *noise);

// Background difference inside `rect` (clipped to the image): for a bright
// target (polarity +1) grey(frame) - bg, for a dark target (-1) bg -
// grey(frame), clipped to [0, 255], and 0 where `mask` (8-bit, may be NULL)
// is 0. Pixels of `diff` (8-bit grey, frame size) outside rect are left as
// they were. Returns the largest difference in rect in `*max_diff`.
tb_status tb_cv_background_diff(const tb_cv_image *frame, const tb_cv_image *bg, const tb_cv_image *mask,
                                tb_cv_rect rect, int polarity, tb_cv_image *diff, double *max_diff);

// A connected blob of background difference.
typedef struct tb_cv_blob {
    double cx, cy;        // intensity-weighted centroid (weights: the difference), px
    double area_px;       // pixels above threshold
    double peak;          // largest difference in the blob, grey levels
    double mass;          // sum of the differences, grey levels * px
    tb_cv_rect box;       // bounding box
    bool touches_edge;    // the box touches the border of the searched rect
} tb_cv_blob;

// Workspace for tb_cv_blobs (buffers reused from call to call).
typedef struct tb_cv_blobber tb_cv_blobber;
tb_status tb_cv_blobber_create(tb_cv_blobber **out);
void tb_cv_blobber_destroy(tb_cv_blobber *b);
// Connected components (8-connectivity) of diff > threshold inside rect, with
// statistics. At most `max` blobs with area >= min_area are written to `out`,
// the largest masses first; `*n` receives their number.
tb_status tb_cv_blobs(tb_cv_blobber *b, const tb_cv_image *diff, tb_cv_rect rect, double threshold, int min_area,
                      tb_cv_blob *out, int max, int *n);

// OpenCV's MOG2 background model (for scenes whose lighting changes).
typedef struct tb_cv_mog2 tb_cv_mog2;
tb_status tb_cv_mog2_create(int history, double var_threshold, tb_cv_mog2 **out);
void tb_cv_mog2_destroy(tb_cv_mog2 *m);
// Updates the model with a frame (BGR or grey); learning_rate < 0: automatic.
tb_status tb_cv_mog2_apply(tb_cv_mog2 *m, const tb_cv_image *frame, double learning_rate);
// The model's current background, as 8-bit grey, into bg.
tb_status tb_cv_mog2_background(tb_cv_mog2 *m, tb_cv_image *bg);

// The dominant circle (Hough transform on a blurred copy of a grey image):
// centre and radius in px. TB_ERR_INPUT when none is found.
tb_status tb_cv_find_circle(const tb_cv_image *grey, double min_radius_px, double max_radius_px, double *cx,
                            double *cy, double *r);
// Fills `mask` (8-bit grey) with 255 inside the polygon (x0 y0 x1 y1 ...), 0 outside.
tb_status tb_cv_fill_polygon(tb_cv_image *mask, const double *xy, int npts);

// ---- video writing, drawing, calibration (renderer, calib) ----

// A video being written.
typedef struct tb_cv_writer tb_cv_writer;
// Opens `path` for writing w x h colour frames at `fps`: H.264 ("avc1") with
// FFmpeg's libraries and the settings of OpenCV's FFmpeg writer, falling back
// to MPEG-4 part 2 ("mp4v"); an odd width or height loses its last column or
// row, as there.
// `codec` receives the name of the codec used (may be NULL). Frames go to a
// temporary beside `path`, renamed into place by tb_cv_writer_close().
tb_status tb_cv_writer_open(const char *path, int w, int h, double fps, const char **codec, tb_cv_writer **out);
tb_status tb_cv_writer_write(tb_cv_writer *wr, const tb_cv_image *frame);
// Flushes, closes and renames into place; returns an error if the file could
// not be completed.
tb_status tb_cv_writer_close(tb_cv_writer *wr);
// Flushes and closes, checking the video was written, without renaming it:
// for a video that must appear together with other outputs (finish all of
// them, then tb_cv_writer_close() renames).
tb_status tb_cv_writer_finish(tb_cv_writer *wr);
// Frees the writer (NULL is fine); a video never closed is deleted, leaving
// whatever was at `path` before untouched.
void tb_cv_writer_destroy(tb_cv_writer *wr);

// Writes an image as PNG (the path must end in .png), with FFmpeg's encoder.
tb_status tb_cv_imwrite(const char *path, const tb_cv_image *im);

// Drawing on 8-bit images; colours are B, G, R (0-255). Sub-pixel positions.
void tb_cv_draw_circle(tb_cv_image *im, double x, double y, double r, const unsigned char bgr[3], int thickness);
void tb_cv_draw_line(tb_cv_image *im, double x0, double y0, double x1, double y1, const unsigned char bgr[3],
                     int thickness);
void tb_cv_draw_text(tb_cv_image *im, double x, double y, const char *text, const unsigned char bgr[3]);
// Gaussian noise of standard deviation sigma (grey levels) added to every
// channel, with a deterministic seed.
void tb_cv_add_noise(tb_cv_image *im, double sigma, unsigned long long seed);
// Gaussian blur with standard deviation sigma (px).
void tb_cv_blur(tb_cv_image *im, double sigma);

// Fits an ellipse to points (x, y px; at least 5): centre, full axes a >= b
// (px) and angle of the a axis (rad, from +x towards +y).
tb_status tb_cv_fit_ellipse(const double *x, const double *y, int n, double *cx, double *cy, double *a, double *b,
                            double *angle_rad);
// Homography H (row major, 3x3) mapping src points to dst points (n >= 4),
// least squares over all points (no RANSAC).
tb_status tb_cv_find_homography(const double *src_xy, const double *dst_xy, int n, double H[9]);

// Pinhole camera with radial (k1, k2, k3) and tangential (p1, p2) distortion,
// as in OpenCV.
typedef struct tb_cv_camera {
    double fx, fy, cx, cy;   // px
    double k1, k2, p1, p2, k3;
} tb_cv_camera;

// Removes lens distortion from n points (x y pairs, px); the result is in
// undistorted pixels of the same camera matrix. In place allowed.
tb_status tb_cv_undistort_points(const tb_cv_camera *cam, const double *xy_in, double *xy_out, int n);

// Accumulates checkerboard views and calibrates the camera.
typedef struct tb_cv_chessboard tb_cv_chessboard;
// cols x rows inner corners, square size in metres.
tb_status tb_cv_chessboard_create(int cols, int rows, double square_m, tb_cv_chessboard **out);
void tb_cv_chessboard_destroy(tb_cv_chessboard *cb);
// Looks for the board in a frame; when found, refines the corners to sub-pixel
// accuracy and keeps the view. *found tells whether it was.
tb_status tb_cv_chessboard_add(tb_cv_chessboard *cb, const tb_cv_image *frame, bool *found);
// Number of views kept.
int tb_cv_chessboard_views(const tb_cv_chessboard *cb);
// calibrateCamera on the views (at least 3) of w x h images. `nradial` (1-3)
// radial coefficients are estimated; tangential distortion is fixed at zero
// unless `tangential`. *rms_px receives the RMS reprojection error.
tb_status tb_cv_chessboard_calibrate(tb_cv_chessboard *cb, int w, int h, int nradial, bool tangential,
                                     tb_cv_camera *cam, double *rms_px);

#ifdef __cplusplus
}
#endif
#endif
