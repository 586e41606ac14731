// The video library (libtailbeat-video: tracking, calibration from images,
// rendering), as the core and the command line reach it: loaded on first use
// with dlopen, so that nothing that touches pixels (OpenCV, FFmpeg) is linked
// into libtailbeat or the tailbeat binary, and the commands that touch no
// pixels start without loading them. Private to the libraries.
//
// The loadable form, libtailbeat-video.so, holds the video library with its
// own copy of the core parts it uses and exports one symbol,
// tb_video_lib_entry(). It is looked for, in order, at $TB_VIDEO_LIB (a full
// path), EXEDIR/lib/tailbeat/ (the build tree), EXEDIR/../lib/tailbeat/ (an
// installed tree) and PREFIX/lib/tailbeat/ of the build, EXEDIR being the
// directory of the running program.
#ifndef TB_VIDEO_LIB_H
#define TB_VIDEO_LIB_H

#include <stddef.h>

#include "tailbeat/video.h"

#ifdef __cplusplus
extern "C" {
#endif

// Changes whenever the table or a type it passes changes.
#define TB_VIDEO_ABI "tailbeat-video-1"

// The entry points. Errors are the video library's own tb_status values; its
// message (per thread, in its copy of the core) is read with last_error.
typedef struct tb_video_lib {
    const char *abi;        // TB_VIDEO_ABI of the library's build
    size_t sizes[4];        // sizeof tb_video_lib, tb_traj, tb_track_opts, tb_render_opts there
    const char *(*last_error)(void);
    tb_status (*track_run)(const char *video, const tb_calib *calib, const tb_track_opts *o, tb_traj *out,
                           tb_track_summary *sum);
    tb_status (*video_size)(const char *video, int *width, int *height);
    tb_status (*calib_create)(const tb_calib_opts *o, tb_calib **out, tb_calib_report *rep);
    tb_status (*render_video)(const tb_traj *tr, const tb_render_opts *o, const char *video_path,
                              const char *truth_path, const char *survey_path);
    tb_status (*render_checkerboard)(const tb_render_opts *o, int cols, int rows, double square_m, int nframes,
                                     const char *video_path);
} tb_video_lib;

// The table, in libtailbeat-video (video-tools/video_entry.c).
const tb_video_lib *tb_video_lib_entry(void);

// Loads the video library once per process (later calls return the same
// table, or the same failure). When it cannot be loaded, TB_ERR_INPUT says
// which file is missing and the Debian package that provides it.
tb_status tb_video_lib_load(const tb_video_lib **out);

// The entry points through the loader, with the library's error message
// carried over to this thread's tb_last_error().
tb_status tb_vl_track_run(const char *video, const tb_calib *calib, const tb_track_opts *o, tb_traj *out,
                          tb_track_summary *sum);
tb_status tb_vl_video_size(const char *video, int *width, int *height);
tb_status tb_vl_calib_create(const tb_calib_opts *o, tb_calib **out, tb_calib_report *rep);
tb_status tb_vl_render_video(const tb_traj *tr, const tb_render_opts *o, const char *video_path,
                             const char *truth_path, const char *survey_path);
tb_status tb_vl_render_checkerboard(const tb_render_opts *o, int cols, int rows, double square_m, int nframes,
                                    const char *video_path);

// The Debian package that provides a shared library, from its soname by the
// Debian policy's rule (libavcodec.so.59 -> libavcodec59, libopencv_core.so.406
// -> libopencv-core406; the C library's parts -> libc6). `out` gets "" when
// the name is not a soname.
void tb_vl_package_of(const char *soname, char *out, size_t cap);

#ifdef __cplusplus
}
#endif
#endif
