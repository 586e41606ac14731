// The defaults of the video options (calibration, tracking, rendering): data,
// no pixels. They are in the core so that batch and the command line fill the
// options without loading the video library (src/video_lib.c).
#include <math.h>

#include "tailbeat/video.h"

tb_calib_opts tb_calib_opts_default(void)
{
    tb_calib_opts o = {0};
    o.pool_diameter_m = 1.75;
    o.board_cols = 9;
    o.board_rows = 6;
    o.square_m = 0.05;
    o.nradial = 2;
    return o;
}

tb_track_opts tb_track_opts_default(void)
{
    tb_track_opts o = {0};
    o.bg_samples = 25;
    o.threshold = NAN;
    o.max_speed_px_s = 600;
    o.min_area_px = 2;
    o.lost_after_s = 0.5;
    return o;
}

tb_render_opts tb_render_opts_default(void)
{
    tb_render_opts o = {
        .width = 640, .height = 480, .fps = 30, .pool_diameter_m = 1.75, .camera_height_m = 2.5, .focal_px = 630,
        .tilt_deg = 3, .tilt_axis_deg = 30, .k1 = -0.12, .k2 = 0.02, .noise_sigma = 2,
        .led_sigma_px = 1.6, .led_gain = 3, .halo_sigma_px = 5, .halo_gain = 0.18,
        .led_bgr = {0, 255, 255}, .ghost_gain = 0.35, .ghost_scale = 0.8,
        .occlusion_rate_hz = 0.15, .occlusion_min_s = 0.1, .occlusion_max_s = 0.3,
        .pool_level = 14, .deck_level = 34, .rim_level = 60, .vignetting = 0.25, .seed = 1,
    };
    return o;
}
