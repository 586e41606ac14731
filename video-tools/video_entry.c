// The one symbol the loadable video library exports (src/video_lib.h): the
// table of its entry points, for the core's loader.
#include "video_lib.h"

static const tb_video_lib TABLE = {
    .abi = TB_VIDEO_ABI,
    .sizes = {sizeof(tb_video_lib), sizeof(tb_traj), sizeof(tb_track_opts), sizeof(tb_render_opts)},
    .last_error = tb_last_error,
    .track_run = tb_track_run,
    .video_size = tb_video_size,
    .calib_create = tb_calib_create,
    .render_video = tb_render_video,
    .render_checkerboard = tb_render_checkerboard,
};

const tb_video_lib *tb_video_lib_entry(void) { return &TABLE; }
