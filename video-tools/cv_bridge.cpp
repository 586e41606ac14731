// OpenCV bridge: the one C++ file; exposes cv_bridge.h's C API. Videos and
// images are read and written with FFmpeg's libraries (which OpenCV's videoio
// and imgcodecs wrap or duplicate) from here too, so that the video library
// links only OpenCV's core, imgproc, video and calib3d.
// Every entry point catches cv::Exception (and std::exception) and turns it
// into a tb_status with OpenCV's message.
#include "cv_bridge.h"

#include <sys/stat.h>
#include <unistd.h>
#include <cerrno>

#include <cstdio>
#include <cstdlib>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstring>
#include <exception>
#include <mutex>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/core/hal/intrin.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/background_segm.hpp>
#ifdef TB_CV_VIDEOIO
#include <opencv2/videoio.hpp>
#endif

extern "C" {
#include "outfile.h"
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libavutil/opt.h>
#include <libavutil/pixdesc.h>
#include <libswscale/swscale.h>
}

struct tb_cv_image {
    cv::Mat m;
};

#define CV_TRY try {
#define CV_CATCH(where_)                                                                   \
    }                                                                                    \
    catch (const cv::Exception &e) {                                                     \
        return tb_fail(TB_ERR_INPUT, "%s: OpenCV: %s", (where_), e.err.c_str());           \
    }                                                                                    \
    catch (const std::bad_alloc &) {                                                     \
        return tb_fail(TB_ERR_NOMEM, "%s: out of memory", (where_));                     \
    }                                                                                    \
    catch (const std::exception &e) {                                                    \
        return tb_fail(TB_ERR_INPUT, "%s: %s", (where_), e.what());                      \
    }

static cv::Rect clip_rect(tb_cv_rect r, const cv::Mat &m)
{
    return cv::Rect(r.x, r.y, r.w, r.h) & cv::Rect(0, 0, m.cols, m.rows);
}

tb_status tb_cv_image_create(int w, int h, int channels, tb_cv_depth depth, tb_cv_image **out)
{
    *out = nullptr;
    if (w <= 0 || h <= 0 || (channels != 1 && channels != 3))
        return tb_fail(TB_ERR_USAGE, "image: invalid size %dx%d or channels %d", w, h, channels);
    CV_TRY
    tb_cv_image *im = new tb_cv_image;
    int type = depth == TB_CV_F32 ? CV_MAKETYPE(CV_32F, channels) : CV_MAKETYPE(CV_8U, channels);
    im->m = cv::Mat::zeros(h, w, type);
    *out = im;
    return TB_OK;
    CV_CATCH("image")
}

void tb_cv_image_destroy(tb_cv_image *im) { delete im; }

void tb_cv_image_info(const tb_cv_image *im, int *w, int *h, int *channels)
{
    if (w) *w = im->m.cols;
    if (h) *h = im->m.rows;
    if (channels) *channels = im->m.channels();
}

unsigned char *tb_cv_image_data(tb_cv_image *im, size_t *stride)
{
    if (stride) *stride = im->m.step[0];
    return im->m.data;
}

const unsigned char *tb_cv_image_cdata(const tb_cv_image *im, size_t *stride)
{
    if (stride) *stride = im->m.step[0];
    return im->m.data;
}

tb_status tb_cv_image_convert(const tb_cv_image *src, tb_cv_image *dst)
{
    CV_TRY
    int sc = src->m.channels(), dc = dst->m.channels();
    if (sc == dc) src->m.copyTo(dst->m);
    else if (sc == 3 && dc == 1) cv::cvtColor(src->m, dst->m, cv::COLOR_BGR2GRAY);
    else cv::cvtColor(src->m, dst->m, cv::COLOR_GRAY2BGR);
    return TB_OK;
    CV_CATCH("image convert")
}

// ---- video reading, background and detection (tracker) ----

// Videos are decoded with libavformat and libavcodec (the FFmpeg that OpenCV's
// own reader wraps) rather than through cv::VideoCapture, which converts every
// frame to BGR and copies it, cannot be told how many decoder threads to use
// and loses the timestamps of the frames drained from the decoder at the end.
// A grey frame here is the luma plane, stretched from video range (16-235) to
// 0-255 unless the stream is full range: the same grey levels as OpenCV's
// BGR -> grey conversion of the decoded frame, at a fraction of the cost.

static std::string av_error_text(int e)
{
    char b[AV_ERROR_MAX_STRING_SIZE] = "";
    av_strerror(e, b, sizeof b);
    return b;
}

// One decoding pass over the best video stream of a file: frames in
// presentation order, with their timestamps.
struct av_source {
    AVFormatContext *fmt = nullptr;
    AVCodecContext *dec = nullptr;
    AVPacket *pkt = nullptr;
    AVFrame *frame = nullptr;   // the last decoded frame
    int stream = -1;
    double tb = 0;              // the stream's time base, s
    int64_t start = 0;          // the stream's start time, time-base units
    bool draining = false;      // the demuxer is done; the decoder gives what it holds
    bool ended = false;
    std::string error;          // why decoding stopped before the end ("" otherwise)
    long frames = 0;            // frames decoded so far

    av_source() = default;
    av_source(const av_source &) = delete;
    av_source &operator=(const av_source &) = delete;
    ~av_source() { close(); }
    void close()
    {
        av_frame_free(&frame);
        av_packet_free(&pkt);
        avcodec_free_context(&dec);
        avformat_close_input(&fmt);
        stream = -1;
        draining = ended = false;
        error.clear();
        frames = 0;
    }
    AVStream *st() const { return fmt->streams[stream]; }
    // Presentation time of the last decoded frame, s from the stream's start;
    // NaN when the stream gives none.
    double frame_time() const
    {
        int64_t p = frame->best_effort_timestamp;
        return p == AV_NOPTS_VALUE ? NAN : (double)(p - start) * tb;
    }
};

// Opens `path`'s best video stream with `threads` decoder threads (0: one per
// core). With `keys_only` the demuxer and the decoder skip all but key frames.
static tb_status av_open(av_source &s, const char *path, int threads, bool keys_only)
{
    s.close();
    // FFmpeg's own messages would duplicate ours; TB_FFMPEG_LOG=1 shows its
    // warnings and errors, for looking into a strange file.
    const char *log = getenv("TB_FFMPEG_LOG");
    av_log_set_level(log && *log && std::strcmp(log, "0") != 0 ? AV_LOG_WARNING : AV_LOG_QUIET);
    int e = avformat_open_input(&s.fmt, path, nullptr, nullptr);
    if (e < 0)
        return tb_fail(TB_ERR_INPUT, "%s: not a video FFmpeg can open (unknown format: %s)", path, av_error_text(e).c_str());
    if ((e = avformat_find_stream_info(s.fmt, nullptr)) < 0)
        return tb_fail(TB_ERR_INPUT, "%s: not a video FFmpeg can open (%s)", path, av_error_text(e).c_str());
    const AVCodec *codec = nullptr;
    s.stream = av_find_best_stream(s.fmt, AVMEDIA_TYPE_VIDEO, -1, -1, &codec, 0);
    if (s.stream == AVERROR_DECODER_NOT_FOUND || (s.stream >= 0 && !codec)) {
        int i = av_find_best_stream(s.fmt, AVMEDIA_TYPE_VIDEO, -1, -1, nullptr, 0);
        const char *name = i >= 0 ? avcodec_get_name(s.fmt->streams[i]->codecpar->codec_id) : "?";
        s.stream = -1;
        return tb_fail(TB_ERR_INPUT, "%s: not a video FFmpeg can open (unsupported codec %s)", path, name);
    }
    if (s.stream < 0) {
        s.stream = -1;
        return tb_fail(TB_ERR_INPUT, "%s: not a video FFmpeg can open (no video stream)", path);
    }
    for (unsigned i = 0; i < s.fmt->nb_streams; i++)
        if ((int)i != s.stream) s.fmt->streams[i]->discard = AVDISCARD_ALL;
    AVStream *st = s.st();
    if (keys_only) st->discard = AVDISCARD_NONKEY;
    s.dec = avcodec_alloc_context3(codec);
    s.pkt = av_packet_alloc();
    s.frame = av_frame_alloc();
    if (!s.dec || !s.pkt || !s.frame) return tb_fail(TB_ERR_NOMEM, "%s: out of memory", path);
    if ((e = avcodec_parameters_to_context(s.dec, st->codecpar)) < 0)
        return tb_fail(TB_ERR_INPUT, "%s: %s", path, av_error_text(e).c_str());
    s.dec->thread_count = threads;
    s.dec->thread_type = FF_THREAD_FRAME | FF_THREAD_SLICE;
    s.dec->pkt_timebase = st->time_base;
    if (keys_only) s.dec->skip_frame = AVDISCARD_NONKEY;
    if ((e = avcodec_open2(s.dec, codec, nullptr)) < 0)
        return tb_fail(TB_ERR_INPUT, "%s: not a video FFmpeg can open (codec %s: %s)", path, codec->name,
                       av_error_text(e).c_str());
    s.tb = av_q2d(st->time_base);
    s.start = st->start_time == AV_NOPTS_VALUE ? 0 : st->start_time;
    return TB_OK;
}

// Decodes the next frame into s.frame: true with a frame; false at the end,
// or where decoding stopped, with s.error saying why. A packet the decoder
// rejects, or a frame it marks corrupt, stops decoding there: what follows
// would be concealment, not the scene. The frames a read error or a rejected
// packet leaves in the decoder are still delivered.
static bool av_next(av_source &s)
{
    while (!s.ended) {
        int e = avcodec_receive_frame(s.dec, s.frame);
        if (e == 0) {
            if ((s.frame->flags & AV_FRAME_FLAG_CORRUPT) || s.frame->decode_error_flags) {
                char b[160];
                snprintf(b, sizeof b, "corrupt data: frame %ld (t = %.3f s) did not decode cleanly", s.frames, s.frame_time());
                s.error = b;
                s.ended = true;
                av_frame_unref(s.frame);
                return false;
            }
            s.frames++;
            return true;
        }
        if (e == AVERROR_EOF) { s.ended = true; break; }
        if (e != AVERROR(EAGAIN)) { s.error = "decoding failed: " + av_error_text(e); s.ended = true; break; }
        if (s.draining) { s.ended = true; break; } // cannot happen: a drained decoder ends with EOF
        e = av_read_frame(s.fmt, s.pkt);
        if (e < 0) {
            // The end of the file (or a read error): drain the decoder.
            if (e != AVERROR_EOF) s.error = "read error after frame " + std::to_string(s.frames) + ": " + av_error_text(e);
            s.draining = true;
            avcodec_send_packet(s.dec, nullptr);
            continue;
        }
        if (s.pkt->stream_index != s.stream) { av_packet_unref(s.pkt); continue; }
        int64_t pts = s.pkt->pts != AV_NOPTS_VALUE ? s.pkt->pts : s.pkt->dts;
        int64_t pos = s.pkt->pos;
        e = avcodec_send_packet(s.dec, s.pkt);
        av_packet_unref(s.pkt);
        if (e < 0 && e != AVERROR(EAGAIN)) {
            char b[240];
            snprintf(b, sizeof b, "corrupt data: the packet at t = %.3f s (byte %lld) after frame %ld: %s",
                     pts == AV_NOPTS_VALUE ? NAN : (double)(pts - s.start) * s.tb, (long long)pos, s.frames,
                     av_error_text(e).c_str());
            s.error = b;
            // What the decoder holds came before the bad packet: deliver it.
            s.draining = true;
            avcodec_send_packet(s.dec, nullptr);
        }
    }
    return false;
}

// The luma plane of `f` when its format has one (8-bit, planar), with whether
// it is full range.
static bool luma_plane(const AVFrame *f, bool *full)
{
    const AVPixFmtDescriptor *d = av_pix_fmt_desc_get((AVPixelFormat)f->format);
    if (!d || (d->flags & (AV_PIX_FMT_FLAG_RGB | AV_PIX_FMT_FLAG_PAL | AV_PIX_FMT_FLAG_BITSTREAM | AV_PIX_FMT_FLAG_HWACCEL)) ||
        d->nb_components < 1 || d->comp[0].plane != 0 || d->comp[0].step != 1 || d->comp[0].offset != 0 ||
        d->comp[0].shift != 0 || d->comp[0].depth != 8)
        return false;
    // Grey and the YUVJ formats are full range whatever the frame says.
    *full = f->color_range == AVCOL_RANGE_JPEG || d->nb_components <= 2 || std::strncmp(d->name, "yuvj", 4) == 0;
    return true;
}

// out = round((y - 16) * 255 / 219), saturated: video-range luma to 0-255, as
// d + (42 d + 128) / 256 with d = y - 16 in 16-bit lanes (error < 0.6 level).
static void stretch_video_range(const cv::Mat &y, cv::Mat &out)
{
    out.create(y.rows, y.cols, CV_8UC1);
    for (int r = 0; r < y.rows; r++) {
        const unsigned char *s = y.ptr<unsigned char>(r);
        unsigned char *d = out.ptr<unsigned char>(r);
        int x = 0;
#if CV_SIMD128
        const cv::v_int16x8 k16 = cv::v_setall_s16(16), k42 = cv::v_setall_s16(42), k128 = cv::v_setall_s16(128);
        for (; x + 16 <= y.cols; x += 16) {
            cv::v_uint16x8 lo, hi;
            cv::v_expand(cv::v_load(s + x), lo, hi);
            cv::v_int16x8 a = cv::v_reinterpret_as_s16(lo) - k16, b = cv::v_reinterpret_as_s16(hi) - k16;
            a = a + (cv::v_add_wrap(cv::v_mul_wrap(a, k42), k128) >> 8);
            b = b + (cv::v_add_wrap(cv::v_mul_wrap(b, k42), k128) >> 8);
            cv::v_store(d + x, cv::v_pack_u(a, b));
        }
#endif
        for (; x < y.cols; x++) {
            int v = s[x] - 16;
            v += (v * 42 + 128) >> 8;
            d[x] = (unsigned char)(v < 0 ? 0 : v > 255 ? 255 : v);
        }
    }
}

// Converts the decoded frame to 8-bit BGR or grey (`channels` 3 or 1) in
// `out`; `sws` caches the scaler for formats without a luma plane.
static void frame_convert(const AVFrame *f, int channels, SwsContext **sws, cv::Mat &out, cv::Mat &tmp)
{
    const int w = f->width, h = f->height;
    bool full = false;
    if (channels == 1 && luma_plane(f, &full)) {
        cv::Mat y(h, w, CV_8UC1, f->data[0], (size_t)f->linesize[0]);
        if (full) y.copyTo(out);
        else stretch_video_range(y, out);
        return;
    }
    cv::Mat &bgr = channels == 3 ? out : tmp;
    bgr.create(h, w, CV_8UC3);
    *sws = sws_getCachedContext(*sws, w, h, (AVPixelFormat)f->format, w, h, AV_PIX_FMT_BGR24, SWS_BICUBIC, nullptr,
                                nullptr, nullptr);
    if (!*sws) throw std::runtime_error(std::string("no conversion from pixel format ") +
                                        (av_get_pix_fmt_name((AVPixelFormat)f->format) ? av_get_pix_fmt_name((AVPixelFormat)f->format) : "?"));
    uint8_t *dst[4] = {bgr.data, nullptr, nullptr, nullptr};
    int dst_stride[4] = {(int)bgr.step[0], 0, 0, 0};
    sws_scale(*sws, f->data, f->linesize, 0, h, dst, dst_stride);
    if (channels == 1) cv::cvtColor(bgr, out, cv::COLOR_BGR2GRAY);
}

// The grey levels cv::imread(IMREAD_GRAYSCALE) gives for a colour image: for
// PNG libpng's conversion (weights 0.299, 0.587 in 1/32768, truncated), for
// the other formats OpenCV's own (weights in 1/16384, rounded).
static void imread_grey(const cv::Mat &bgr, bool png, cv::Mat &out)
{
    out.create(bgr.rows, bgr.cols, CV_8UC1);
    const int wb = png ? 3735 : 1868, wg = png ? 19235 : 9617, wr = png ? 9798 : 4899;
    const int shift = png ? 15 : 14, round = png ? 0 : 1 << 13;
    for (int r = 0; r < bgr.rows; r++) {
        const unsigned char *p = bgr.ptr<unsigned char>(r);
        unsigned char *d = out.ptr<unsigned char>(r);
        for (int x = 0; x < bgr.cols; x++, p += 3) d[x] = (unsigned char)((wb * p[0] + wg * p[1] + wr * p[2] + round) >> shift);
    }
}

// Images are decoded by FFmpeg too (its PNG, JPEG, BMP, TIFF decoders): BGR
// as OpenCV's imread gives it; grey the luma plane (JPEG, grey PNG), which is
// libjpeg's grey output, else imread's conversion of the colours.
tb_status tb_cv_imread(const char *path, bool grey, tb_cv_image **out)
{
    *out = nullptr;
    CV_TRY
    av_source s;
    if (av_open(s, path, 1, false) != TB_OK || !av_next(s)) return tb_fail(TB_ERR_INPUT, "%s: cannot read as an image", path);
    cv::Mat m, bgr;
    SwsContext *sws = nullptr;
    bool full = false;
    const bool luma = luma_plane(s.frame, &full);
    try {
        frame_convert(s.frame, grey && luma ? 1 : 3, &sws, grey && luma ? m : bgr, bgr);
    } catch (...) {
        sws_freeContext(sws);
        throw;
    }
    sws_freeContext(sws);
    if (grey && !luma) imread_grey(bgr, s.dec->codec_id == AV_CODEC_ID_PNG, m);
    else if (!grey) m = bgr;
    tb_clear_error();
    *out = new tb_cv_image{m};
    return TB_OK;
    CV_CATCH(path)
}

// Sequential reading decodes ahead in a thread of its own: the caller works
// on frame k (converting it, then tracking) while frame k+1 is decoded. The
// ring holds references to the decoder's frames, never copies.
enum { PREFETCH = 4 };

struct prefetched {
    AVFrame *frame = nullptr;
    double t_s = NAN;
    ~prefetched() { av_frame_free(&frame); }
};

struct tb_cv_reader {
    av_source src;
    std::string path;
    int w = 0, h = 0;
    double fps = 0;
    long nframes = -1;
    SwsContext *sws = nullptr; // conversions, on the caller's thread
    cv::Mat tmp;

    // Decode-ahead state; `src` belongs to the worker while it runs.
    std::thread worker;
    std::mutex mu;
    std::condition_variable changed;
    prefetched ring[PREFETCH];
    int head = 0, count = 0; // guarded by mu
    bool ended = false;      // the worker read past the last frame or stopped
    bool stop = false;       // asked to stop
    std::string error;       // why, when it stopped before the end

    ~tb_cv_reader() { sws_freeContext(sws); }
};

// Decoder threads: one core is left to the caller (converting and tracking);
// on two cores a single decoding thread also avoids the cost of frame
// threading, which is a third more work in all.
static int decoder_threads()
{
    static const int n = [] {
        const char *e = getenv("TB_DECODER_THREADS"); // for measurements
        if (e && std::atoi(e) > 0) return std::atoi(e);
        long c = sysconf(_SC_NPROCESSORS_ONLN);
        return (int)std::max(1L, std::min(16L, c - 1));
    }();
    return n;
}

static void prefetch_loop(tb_cv_reader *r)
{
    std::unique_lock<std::mutex> lk(r->mu);
    for (;;) {
        r->changed.wait(lk, [r] { return r->stop || r->count < PREFETCH; });
        if (r->stop) return;
        prefetched &slot = r->ring[(r->head + r->count) % PREFETCH];
        lk.unlock();
        bool ok = false;
        std::string err;
        try {
            if (!slot.frame && !(slot.frame = av_frame_alloc())) throw std::bad_alloc();
            ok = av_next(r->src);
            if (ok) {
                slot.t_s = r->src.frame_time();
                av_frame_move_ref(slot.frame, r->src.frame);
            } else {
                err = r->src.error;
            }
        } catch (const std::exception &e) {
            ok = false;
            err = e.what();
        }
        lk.lock();
        if (!ok) {
            r->ended = true;
            r->error = err;
            r->changed.notify_all();
            return;
        }
        r->count++;
        r->changed.notify_all();
    }
}

// Stops the decode-ahead thread and drops what it had read; `src` is then
// the caller's again.
static void prefetch_stop(tb_cv_reader *r)
{
    if (r->worker.joinable()) {
        {
            std::lock_guard<std::mutex> lk(r->mu);
            r->stop = true;
        }
        r->changed.notify_all();
        r->worker.join();
    }
    for (prefetched &p : r->ring) if (p.frame) av_frame_unref(p.frame);
    r->head = r->count = 0;
    r->ended = r->stop = false;
    r->error.clear();
}

static tb_status reader_reopen(tb_cv_reader *r)
{
    prefetch_stop(r);
    return av_open(r->src, r->path.c_str(), decoder_threads(), false);
}

tb_status tb_cv_reader_open(const char *path, tb_cv_reader **out)
{
    *out = nullptr;
    struct stat sb;
    if (stat(path, &sb) != 0) return tb_fail(TB_ERR_IO, "%s: no such file", path);
    if (!S_ISREG(sb.st_mode)) return tb_fail(TB_ERR_INPUT, "%s: not a regular file", path);
    if (sb.st_size == 0) return tb_fail(TB_ERR_INPUT, "%s: empty file (zero frames)", path);
    CV_TRY
    tb_cv_reader *r = new tb_cv_reader;
    r->path = path;
    tb_status st = reader_reopen(r);
    if (st == TB_OK) {
        const AVStream *s = r->src.st();
        r->w = s->codecpar->width;
        r->h = s->codecpar->height;
        AVRational fr = s->avg_frame_rate.num > 0 && s->avg_frame_rate.den > 0 ? s->avg_frame_rate : s->r_frame_rate;
        r->fps = fr.num > 0 && fr.den > 0 ? av_q2d(fr) : 0;
        if (s->nb_frames > 0) r->nframes = (long)s->nb_frames;
        else if (s->duration != AV_NOPTS_VALUE && r->fps > 0)
            r->nframes = (long)std::llround((double)s->duration * av_q2d(s->time_base) * r->fps);
        else if (r->src.fmt->duration != AV_NOPTS_VALUE && r->fps > 0)
            r->nframes = (long)std::llround((double)r->src.fmt->duration / AV_TIME_BASE * r->fps);
        // A first frame proves the codec works; then start again.
        if (!av_next(r->src))
            st = tb_fail(TB_ERR_INPUT, "%s: no decodable frame (zero frames, unsupported codec or corrupt data%s%s)", path,
                         r->src.error.empty() ? "" : ": ", r->src.error.c_str());
        else if (r->w <= 0 || r->h <= 0) { r->w = r->src.frame->width; r->h = r->src.frame->height; }
        if (st == TB_OK) st = reader_reopen(r);
    }
    if (st) { delete r; return st; }
    *out = r;
    return TB_OK;
    CV_CATCH(path)
}

void tb_cv_reader_destroy(tb_cv_reader *r)
{
    if (!r) return;
    prefetch_stop(r);
    delete r;
}

void tb_cv_reader_info(const tb_cv_reader *r, int *w, int *h, double *fps, long *nframes)
{
    if (w) *w = r->w;
    if (h) *h = r->h;
    if (fps) *fps = r->fps;
    if (nframes) *nframes = r->nframes;
}

tb_status tb_cv_reader_read(tb_cv_reader *r, tb_cv_image *frame, double *t_s, bool *eof)
{
    CV_TRY
    *eof = false;
    if (!r->worker.joinable()) r->worker = std::thread(prefetch_loop, r);
    std::unique_lock<std::mutex> lk(r->mu);
    r->changed.wait(lk, [r] { return r->count > 0 || r->ended; });
    if (r->count == 0) {
        if (!r->error.empty()) return tb_fail(TB_ERR_INPUT, "%s: %s", r->path.c_str(), r->error.c_str());
        *eof = true;
        return TB_OK;
    }
    prefetched &slot = r->ring[r->head];
    lk.unlock();
    // The slot is the caller's until it is handed back below.
    *t_s = slot.t_s;
    std::string err;
    try {
        frame_convert(slot.frame, frame->m.channels() == 3 ? 3 : 1, &r->sws, frame->m, r->tmp);
    } catch (const std::exception &e) {
        err = e.what();
    }
    av_frame_unref(slot.frame);
    lk.lock();
    r->head = (r->head + 1) % PREFETCH;
    r->count--;
    lk.unlock();
    r->changed.notify_all();
    if (!err.empty()) return tb_fail(TB_ERR_INPUT, "%s: %s", r->path.c_str(), err.c_str());
    return TB_OK;
    CV_CATCH(r->path.c_str())
}

tb_status tb_cv_reader_rewind(tb_cv_reader *r)
{
    CV_TRY
    return reader_reopen(r);
    CV_CATCH(r->path.c_str())
}

#ifdef TB_CV_VIDEOIO
tb_status tb_cv_opencv_read_loop(const char *path, long *frames, double *seconds)
{
    *frames = 0;
    *seconds = 0;
    CV_TRY
    cv::VideoCapture cap;
    if (!cap.open(path, cv::CAP_FFMPEG)) return tb_fail(TB_ERR_INPUT, "%s: OpenCV cannot open it", path);
    cv::Mat m;
    auto t0 = std::chrono::steady_clock::now();
    while (cap.read(m) && !m.empty()) (*frames)++;
    *seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return TB_OK;
    CV_CATCH(path)
}
#endif

// Key frames of the whole video (the demuxer and decoder skip the others,
// so sampling a long H.264 video costs a fraction of a second instead of a
// decode from a key frame per sample), as grey. Keeps at most 2 * nsamples
// frames evenly spread. False if the video cannot be read this way.
static bool key_frames(const std::string &path, int nsamples, std::vector<cv::Mat> &out)
{
    av_source s;
    if (av_open(s, path.c_str(), 1, true)) return false;
    SwsContext *sws = nullptr;
    cv::Mat grey, tmp;
    std::vector<cv::Mat> kept;
    long idx = 0, stride = 1;
    while (av_next(s)) {
        if (idx++ % stride) continue;
        frame_convert(s.frame, 1, &sws, grey, tmp);
        kept.push_back(grey.clone());
        if (kept.size() == (size_t)(2 * nsamples)) { // decimate: every other one
            for (size_t i = 0; 2 * i < kept.size(); i++) kept[i] = kept[2 * i];
            kept.resize(kept.size() / 2);
            stride *= 2;
        }
    }
    sws_freeContext(sws);
    if (!s.error.empty()) return false;
    size_t m = kept.size(), take = std::min(m, (size_t)nsamples);
    for (size_t i = 0; i < take; i++) out.push_back(kept[(size_t)((i + 0.5) * (double)m / (double)take)]);
    return true;
}

// Counts the video's frames by reading its packets (no decoding).
static long count_packets(av_source &s)
{
    long n = 0;
    while (av_read_frame(s.fmt, s.pkt) >= 0) {
        n += s.pkt->stream_index == s.stream;
        av_packet_unref(s.pkt);
    }
    return n;
}

// The frame shown at `index` (from the nominal rate): seeks to the key frame
// before it and decodes forward. False when there is none.
static bool seek_frame(av_source &s, long index, double fps)
{
    int64_t target = s.start + (int64_t)std::llround((double)index / fps / s.tb);
    if (av_seek_frame(s.fmt, s.stream, target, AVSEEK_FLAG_BACKWARD) < 0) return false;
    avcodec_flush_buffers(s.dec);
    s.draining = s.ended = false;
    const double half = 0.5 / fps / s.tb;
    while (av_next(s)) {
        int64_t p = s.frame->best_effort_timestamp;
        if (p == AV_NOPTS_VALUE || (double)p >= (double)target - half) return true;
    }
    return false;
}

tb_status tb_cv_median_background(tb_cv_reader *r, int nsamples, tb_cv_image *bg, double *noise)
{
    CV_TRY
    // The samples are read here, not by the worker, from the first frame
    // (a reader nothing has been read from is there already).
    const bool at_start = !r->worker.joinable() && r->src.frames == 0 && !r->src.ended;
    prefetch_stop(r);
    if (nsamples < 3) nsamples = 3;
    if (nsamples > 255) nsamples = 255;
    long n = r->nframes;
    tb_status st = TB_OK;
    std::vector<cv::Mat> samples;
    cv::Mat grey;
    if (!at_start && (st = reader_reopen(r))) return st;
    av_source &s = r->src;
    if (n < 0) { // unknown length: count the packets
        n = count_packets(s);
        if ((st = reader_reopen(r))) return st;
    }
    if (n < nsamples) nsamples = (int)std::max(1L, n);
    std::vector<long> want((size_t)nsamples);
    for (int i = 0; i < nsamples; i++) want[(size_t)i] = (long)((i + 0.5) * (double)n / nsamples);
    // Key frames first (cheap); then, if there are too few of them, reading
    // in order for short videos (seeking an H.264 stream decodes from the
    // previous key frame, so reading in order is cheaper unless the samples
    // are far apart), seeking for long ones.
    bool keys = n > 4L * nsamples && key_frames(r->path, nsamples, samples) &&
                (int)samples.size() >= std::max(3, nsamples / 2);
    if (!keys) samples.clear();
    bool sequential = !keys && (n <= 60L * nsamples || !(r->fps > 0));
    if (!keys && !sequential) {
        for (int i = 0; i < nsamples; i++) {
            if (!seek_frame(s, want[(size_t)i], r->fps)) break; // the declared length may be too long
            frame_convert(s.frame, 1, &r->sws, grey, r->tmp);
            samples.push_back(grey.clone());
        }
        if ((int)samples.size() < std::min(nsamples, 3)) { samples.clear(); sequential = true; }
        if ((st = reader_reopen(r))) return st;
    }
    if (sequential) {
        long k = 0;
        size_t next = 0;
        while (next < want.size() && av_next(s)) {
            if (k == want[next]) {
                frame_convert(s.frame, 1, &r->sws, grey, r->tmp);
                samples.push_back(grey.clone());
                next++;
            }
            k++;
        }
        if ((st = reader_reopen(r))) return st;
    }
    if (samples.empty()) return tb_fail(TB_ERR_INPUT, "%s: no frame could be read for the background", r->path.c_str());
    const int H = samples[0].rows, W = samples[0].cols, S = (int)samples.size();
    bg->m.create(H, W, CV_8UC1);
    std::vector<cv::Mat> masks; // 255 where a sample shows the target, not the background
    // Per-pixel median over the samples whose pixel is not masked (all of
    // them when fewer than 3 are left); rows in parallel.
    auto median = [&]() {
        cv::parallel_for_(cv::Range(0, H), [&](const cv::Range &rows) {
            std::vector<const unsigned char *> sp((size_t)S), mp((size_t)S);
            std::vector<unsigned char> v((size_t)S);
            for (int y = rows.start; y < rows.end; y++) {
                for (int k = 0; k < S; k++) {
                    sp[(size_t)k] = samples[(size_t)k].ptr<unsigned char>(y);
                    mp[(size_t)k] = masks.empty() ? nullptr : masks[(size_t)k].ptr<unsigned char>(y);
                }
                unsigned char *out = bg->m.ptr<unsigned char>(y);
                for (int x = 0; x < W; x++) {
                    int m = 0;
                    if (!masks.empty())
                        for (int k = 0; k < S; k++)
                            if (!mp[(size_t)k][x]) v[(size_t)m++] = sp[(size_t)k][x];
                    if (m < 3) {
                        m = 0;
                        for (int k = 0; k < S; k++) v[(size_t)m++] = sp[(size_t)k][x];
                    }
                    std::nth_element(v.begin(), v.begin() + m / 2, v.begin() + m);
                    out[x] = v[(size_t)(m / 2)];
                }
            }
        });
    };
    auto mad_noise = [&]() {
        long hist[256] = {0}, total = 0;
        for (int k = 0; k < std::min(S, 4); k++)
            for (int y = 0; y < H; y++) {
                const unsigned char *a = samples[(size_t)k].ptr<unsigned char>(y), *b = bg->m.ptr<unsigned char>(y);
                for (int x = 0; x < W; x++) { hist[std::abs((int)a[x] - (int)b[x])]++; total++; }
            }
        long acc = 0;
        int med = 0;
        for (med = 0; med < 255; med++) { acc += hist[med]; if (2 * acc >= total) break; }
        return med;
    };
    median();
    // A slow target covers some pixels in half the samples or more and leaks
    // into the median. Mask, in each sample, what differs from the median
    // (with a margin for a halo) and take the median again, twice.
    if (S >= 5) {
        cv::Mat kernel = cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(21, 21)), d;
        masks.resize((size_t)S);
        for (int pass = 0; pass < 2; pass++) {
            double thr = std::max(8.0, 4 * 1.4826 * std::max(0.5, (double)mad_noise()));
            for (int k = 0; k < S; k++) {
                cv::absdiff(samples[(size_t)k], bg->m, d);
                cv::Mat &mk = masks[(size_t)k];
                cv::threshold(d, mk, thr, 255, cv::THRESH_BINARY);
                // Dilating only around what was masked gives the same mask
                // (the rest stays 0) at a fraction of the cost.
                cv::Rect box = cv::boundingRect(mk);
                if (box.area() == 0) continue;
                box = cv::Rect(box.x - 10, box.y - 10, box.width + 20, box.height + 20) & cv::Rect(0, 0, W, H);
                cv::Mat roi = mk(box);
                cv::dilate(roi, roi, kernel);
            }
            median();
        }
    }
    int med = mad_noise();
    // With integer levels a MAD of 0 still means about half a level of noise.
    *noise = 1.4826 * std::max(0.5, (double)med);
    return TB_OK;
    CV_CATCH(r->path.c_str())
}

tb_status tb_cv_background_diff(const tb_cv_image *frame, const tb_cv_image *bg, const tb_cv_image *mask,
                                tb_cv_rect rect, int polarity, tb_cv_image *diff, double *max_diff)
{
    CV_TRY
    cv::Rect rc = clip_rect(rect, frame->m);
    *max_diff = 0;
    if (rc.area() == 0) return TB_OK;
    cv::Mat d = diff->m(rc);
    if (frame->m.channels() == 3) cv::cvtColor(frame->m(rc), d, cv::COLOR_BGR2GRAY);
    else frame->m(rc).copyTo(d);
    if (polarity >= 0) cv::subtract(d, bg->m(rc), d);
    else cv::subtract(bg->m(rc), d, d);
    if (mask) cv::bitwise_and(d, mask->m(rc), d);
    cv::minMaxLoc(d, nullptr, max_diff);
    return TB_OK;
    CV_CATCH("background difference")
}

struct tb_cv_blobber {
    std::vector<unsigned char> seen;  // per pixel of the last image size
    std::vector<int> queue;
    std::vector<tb_cv_blob> all;
    int w = 0, h = 0;
};

tb_status tb_cv_blobber_create(tb_cv_blobber **out)
{
    *out = nullptr;
    CV_TRY
    *out = new tb_cv_blobber;
    return TB_OK;
    CV_CATCH("blobs")
}

void tb_cv_blobber_destroy(tb_cv_blobber *b) { delete b; }

tb_status tb_cv_blobs(tb_cv_blobber *b, const tb_cv_image *diff, tb_cv_rect rect, double threshold, int min_area,
                      tb_cv_blob *out, int max, int *n)
{
    CV_TRY
    const cv::Mat &d = diff->m;
    *n = 0;
    if (b->w != d.cols || b->h != d.rows) {
        b->w = d.cols;
        b->h = d.rows;
        b->seen.assign((size_t)d.cols * d.rows, 0);
        b->queue.resize((size_t)d.cols * d.rows);
        b->all.reserve(256);
    }
    cv::Rect rc = clip_rect(rect, d);
    if (rc.area() == 0) return TB_OK;
    const int x0 = rc.x, y0 = rc.y, x1 = rc.x + rc.width, y1 = rc.y + rc.height, W = d.cols;
    for (int y = y0; y < y1; y++) std::memset(&b->seen[(size_t)y * W + x0], 0, (size_t)rc.width);
    b->all.clear();
    // Flood fill (8-connectivity) of the pixels above threshold, with the
    // sums for area, peak and the difference-weighted centroid.
    for (int y = y0; y < y1; y++) {
        const unsigned char *row = d.ptr<unsigned char>(y);
        for (int x = x0; x < x1; x++) {
            if (row[x] <= threshold || b->seen[(size_t)y * W + x]) continue;
            size_t head = 0, tail = 0;
            b->queue[tail++] = y * W + x;
            b->seen[(size_t)y * W + x] = 1;
            double sw = 0, swx = 0, swy = 0, peak = 0, mass = 0;
            int area = 0, bx0 = x, bx1 = x, by0 = y, by1 = y;
            while (head < tail) {
                int p = b->queue[head++], py = p / W, px = p % W;
                double v = d.ptr<unsigned char>(py)[px], wgt = v - threshold;
                sw += wgt; swx += wgt * px; swy += wgt * py; mass += v;
                if (v > peak) peak = v;
                area++;
                bx0 = std::min(bx0, px); bx1 = std::max(bx1, px);
                by0 = std::min(by0, py); by1 = std::max(by1, py);
                for (int dy = -1; dy <= 1; dy++) {
                    int qy = py + dy;
                    if (qy < y0 || qy >= y1) continue;
                    const unsigned char *qrow = d.ptr<unsigned char>(qy);
                    for (int dx = -1; dx <= 1; dx++) {
                        int qx = px + dx;
                        if (qx < x0 || qx >= x1) continue;
                        size_t q = (size_t)qy * W + qx;
                        if (b->seen[q] || qrow[qx] <= threshold) continue;
                        b->seen[q] = 1;
                        b->queue[tail++] = (int)q;
                    }
                }
            }
            if (area < min_area) continue;
            tb_cv_blob bl;
            bl.cx = swx / sw;
            bl.cy = swy / sw;
            bl.area_px = area;
            bl.peak = peak;
            bl.mass = mass;
            bl.box = tb_cv_rect{bx0, by0, bx1 - bx0 + 1, by1 - by0 + 1};
            bl.touches_edge = (bx0 == x0 && x0 > 0) || (by0 == y0 && y0 > 0) || (bx1 == x1 - 1 && x1 < d.cols) ||
                              (by1 == y1 - 1 && y1 < d.rows);
            b->all.push_back(bl);
        }
    }
    std::sort(b->all.begin(), b->all.end(), [](const tb_cv_blob &p, const tb_cv_blob &q) { return p.mass > q.mass; });
    int k = std::min(max, (int)b->all.size());
    for (int i = 0; i < k; i++) out[i] = b->all[(size_t)i];
    *n = k;
    return TB_OK;
    CV_CATCH("blobs")
}

struct tb_cv_mog2 {
    cv::Ptr<cv::BackgroundSubtractorMOG2> m;
    cv::Mat grey, fg;
};

tb_status tb_cv_mog2_create(int history, double var_threshold, tb_cv_mog2 **out)
{
    *out = nullptr;
    CV_TRY
    tb_cv_mog2 *g = new tb_cv_mog2;
    g->m = cv::createBackgroundSubtractorMOG2(history, var_threshold, false);
    *out = g;
    return TB_OK;
    CV_CATCH("MOG2")
}

void tb_cv_mog2_destroy(tb_cv_mog2 *m) { delete m; }

tb_status tb_cv_mog2_apply(tb_cv_mog2 *m, const tb_cv_image *frame, double learning_rate)
{
    CV_TRY
    if (frame->m.channels() == 3) cv::cvtColor(frame->m, m->grey, cv::COLOR_BGR2GRAY);
    else frame->m.copyTo(m->grey);
    m->m->apply(m->grey, m->fg, learning_rate);
    return TB_OK;
    CV_CATCH("MOG2")
}

tb_status tb_cv_mog2_background(tb_cv_mog2 *m, tb_cv_image *bg)
{
    CV_TRY
    m->m->getBackgroundImage(bg->m);
    if (bg->m.channels() == 3) cv::cvtColor(bg->m, bg->m, cv::COLOR_BGR2GRAY);
    return TB_OK;
    CV_CATCH("MOG2")
}

tb_status tb_cv_find_circle(const tb_cv_image *grey, double min_r, double max_r, double *cx, double *cy, double *r)
{
    CV_TRY
    cv::Mat g;
    if (grey->m.channels() == 3) cv::cvtColor(grey->m, g, cv::COLOR_BGR2GRAY);
    else g = grey->m.clone();
    cv::GaussianBlur(g, g, cv::Size(0, 0), 2.0);
    std::vector<cv::Vec3f> c;
    // Canny thresholds low enough for a faint rim; one circle wanted.
    cv::HoughCircles(g, c, cv::HOUGH_GRADIENT, 1.0, (double)g.rows, 40, 30, (int)min_r, (int)max_r);
    if (c.empty()) return tb_fail(TB_ERR_INPUT, "no circle (pool rim) found with radius %.0f-%.0f px", min_r, max_r);
    *cx = c[0][0];
    *cy = c[0][1];
    *r = c[0][2];
    return TB_OK;
    CV_CATCH("circle")
}

tb_status tb_cv_fill_polygon(tb_cv_image *mask, const double *xy, int npts)
{
    CV_TRY
    std::vector<cv::Point> p((size_t)npts);
    for (int i = 0; i < npts; i++) p[(size_t)i] = cv::Point((int)std::lround(xy[2 * i]), (int)std::lround(xy[2 * i + 1]));
    mask->m.setTo(0);
    std::vector<std::vector<cv::Point>> pp{p};
    cv::fillPoly(mask->m, pp, cv::Scalar(255));
    return TB_OK;
    CV_CATCH("polygon")
}

// ---- video writing, drawing, calibration (renderer, calib) ----

// The video is written to a temporary next to `path` (same extension, which
// FFmpeg uses to pick the container) and renamed on close, so that a failed
// or interrupted run never leaves a truncated video under the final name.
// Encoding is FFmpeg's (libavformat, libavcodec, libswscale), with the
// settings OpenCV's FFmpeg writer (cv::VideoWriter, OpenCV 4.6) used, so that
// the videos are what they were when they were written through it.
struct tb_cv_writer {
    std::string path, tmp;
    int width = 0, height = 0;          // the frames given (the video: even sizes, as OpenCV)
    AVFormatContext *oc = nullptr;
    AVCodecContext *enc = nullptr;
    AVStream *st = nullptr;
    AVFrame *yuv = nullptr;
    AVPacket *pkt = nullptr;
    SwsContext *sws = nullptr;
    std::vector<unsigned char> rows;    // the BGR frame with rows padded for swscale's SIMD reads
    int64_t next_pts = 0;
    bool finished = false, committed = false;

    ~tb_cv_writer() { release(); }
    void release()
    {
        if (oc && oc->pb) avio_closep(&oc->pb);
        avformat_free_context(oc);
        oc = nullptr;
        avcodec_free_context(&enc);
        av_frame_free(&yuv);
        av_packet_free(&pkt);
        sws_freeContext(sws);
        sws = nullptr;
    }
};

static std::string temp_video_path(const std::string &path)
{
    size_t slash = path.find_last_of('/');
    size_t dot = path.find_last_of('.');
    if (dot == std::string::npos || (slash != std::string::npos && dot < slash)) dot = path.size();
    return path.substr(0, dot) + ".tmp." + std::to_string((long)getpid()) + path.substr(dot);
}

// The encoder, as OpenCV configures it: time base 1/fps (a decimal fraction
// within 0.001), YUV 4:2:0; H.264 with x264's own defaults at crf 23; other
// codecs (MPEG-4) at 2 fps w h bits/s, qmin 3, a key frame every 12 frames.
static int writer_encoder(tb_cv_writer *wr, AVCodecID id, unsigned tag, double fps)
{
    const AVCodec *codec = avcodec_find_encoder(id);
    if (!codec || !(wr->enc = avcodec_alloc_context3(codec))) return AVERROR_ENCODER_NOT_FOUND;
    AVCodecContext *c = wr->enc;
    int rate = (int)(fps + 0.5), base = 1;
    while (std::fabs((double)rate / base - fps) > 0.001) {
        base *= 10;
        rate = (int)(fps * base + 0.5);
    }
    const double bitrate = std::min(fps * (wr->width & -2) * (wr->height & -2), (double)INT_MAX / 2);
    c->codec_tag = tag;
    c->width = wr->width & -2;
    c->height = wr->height & -2;
    c->time_base = AVRational{base, rate};
    c->pix_fmt = AV_PIX_FMT_YUV420P;
    c->bit_rate = (int64_t)(bitrate + 0.5) + (int64_t)(bitrate + 0.5) / 2;
    c->qmin = 3;
    c->gop_size = 12;
    if (id == AV_CODEC_ID_H264) {
        c->gop_size = -1;
        c->qmin = -1;
        c->bit_rate = 0;
        av_opt_set(c->priv_data, "crf", "23", 0);
    }
    c->bit_rate = c->bit_rate_tolerance = (int)std::min((int64_t)c->bit_rate + (int64_t)(bitrate / 2), (int64_t)INT_MAX);
    if (wr->oc->oformat->flags & AVFMT_GLOBALHEADER) c->flags |= AV_CODEC_FLAG_GLOBAL_HEADER;
    wr->st->avg_frame_rate = AVRational{rate, base};
    wr->st->time_base = c->time_base;
    int e = avcodec_open2(c, codec, nullptr);
    if (e >= 0) e = avcodec_parameters_from_context(wr->st->codecpar, c);
    return e;
}

// Opens the container and one codec; false (everything freed) when it fails.
static bool writer_try(tb_cv_writer *wr, AVCodecID id, unsigned tag, double fps)
{
    wr->release();
    int e = avformat_alloc_output_context2(&wr->oc, nullptr, nullptr, wr->tmp.c_str());
    if (e >= 0 && !(wr->st = avformat_new_stream(wr->oc, nullptr))) e = AVERROR(ENOMEM);
    if (e >= 0) {
        wr->oc->max_delay = (int)(0.7 * AV_TIME_BASE);
        e = writer_encoder(wr, id, tag, fps);
    }
    if (e >= 0 && !(wr->yuv = av_frame_alloc())) e = AVERROR(ENOMEM);
    if (e >= 0 && !(wr->pkt = av_packet_alloc())) e = AVERROR(ENOMEM);
    if (e >= 0) {
        wr->yuv->format = AV_PIX_FMT_YUV420P;
        wr->yuv->width = wr->enc->width;
        wr->yuv->height = wr->enc->height;
        e = av_frame_get_buffer(wr->yuv, 0);
    }
    if (e >= 0) e = avio_open(&wr->oc->pb, wr->tmp.c_str(), AVIO_FLAG_WRITE);
    if (e >= 0) e = avformat_write_header(wr->oc, nullptr);
    if (e < 0) wr->release();
    return e >= 0;
}

tb_status tb_cv_writer_open(const char *path, int w, int h, double fps, const char **codec, tb_cv_writer **out)
{
    *out = nullptr;
    CV_TRY
    tb_cv_writer *wr = new tb_cv_writer;
    wr->path = path;
    wr->tmp = temp_video_path(wr->path);
    wr->width = w;
    wr->height = h;
    // Ask the file system first so a missing directory or a read-only place
    // is reported as what it is, not as "no codec".
    FILE *probe = std::fopen(wr->tmp.c_str(), "wb");
    if (!probe) {
        int e = errno;
        delete wr;
        return tb_fail(TB_ERR_IO, "%s: cannot write: %s", path, std::strerror(e));
    }
    std::fclose(probe);
    av_log_set_level(AV_LOG_QUIET);
    const char *used = "h264 (avc1)";
    if (!(w >= 2 && h >= 2 && fps > 0) || !writer_try(wr, AV_CODEC_ID_H264, MKTAG('a', 'v', 'c', '1'), fps)) {
        used = "mpeg4 (mp4v)";
        if (!(w >= 2 && h >= 2 && fps > 0) || !writer_try(wr, AV_CODEC_ID_MPEG4, MKTAG('m', 'p', '4', 'v'), fps)) {
            std::remove(wr->tmp.c_str());
            delete wr;
            return tb_fail(TB_ERR_IO, "%s: cannot open a video writer (neither H.264 nor MPEG-4 available for this file type)", path);
        }
    }
    if (codec) *codec = used;
    *out = wr;
    return TB_OK;
    CV_CATCH(path)
}

// Sends a frame (NULL: the end) and writes the packets the encoder gives.
static tb_status writer_encode(tb_cv_writer *wr, const AVFrame *f)
{
    int e = avcodec_send_frame(wr->enc, f);
    while (e >= 0) {
        e = avcodec_receive_packet(wr->enc, wr->pkt);
        if (e == AVERROR(EAGAIN) || e == AVERROR_EOF) return TB_OK;
        if (e < 0) break;
        av_packet_rescale_ts(wr->pkt, wr->enc->time_base, wr->st->time_base);
        wr->pkt->stream_index = wr->st->index;
        e = av_interleaved_write_frame(wr->oc, wr->pkt);
    }
    return tb_fail(TB_ERR_IO, "%s: cannot encode the video: %s", wr->path.c_str(), av_error_text(e).c_str());
}

tb_status tb_cv_writer_write(tb_cv_writer *wr, const tb_cv_image *frame)
{
    CV_TRY
    if (frame->m.cols != wr->width || frame->m.rows != wr->height)
        return tb_fail(TB_ERR_USAGE, "%s: frame %dx%d does not match the video %dx%d", wr->path.c_str(), frame->m.cols,
                       frame->m.rows, wr->width, wr->height);
    if (wr->finished || !wr->enc) return tb_fail(TB_ERR_USAGE, "%s: the video is already finished", wr->path.c_str());
    // Rows 32-byte aligned with 32 bytes to spare: swscale's SIMD reads past
    // the end of a row (as OpenCV's writer pads them).
    const int step = (wr->width * 3 + 31) & ~31;
    wr->rows.resize((size_t)step * wr->height + 32);
    cv::Mat bgr(wr->height, wr->width, CV_8UC3, wr->rows.data(), (size_t)step);
    if (frame->m.type() == CV_8UC3) frame->m.copyTo(bgr);
    else cv::cvtColor(frame->m, bgr, cv::COLOR_GRAY2BGR);
    const int w = wr->enc->width, h = wr->enc->height;
    wr->sws = sws_getCachedContext(wr->sws, w, h, AV_PIX_FMT_BGR24, w, h, AV_PIX_FMT_YUV420P, SWS_BICUBIC, nullptr, nullptr,
                                   nullptr);
    int e = wr->sws ? av_frame_make_writable(wr->yuv) : AVERROR(EINVAL);
    if (e < 0) return tb_fail(TB_ERR_IO, "%s: cannot convert the frame: %s", wr->path.c_str(), av_error_text(e).c_str());
    const uint8_t *src[4] = {wr->rows.data(), nullptr, nullptr, nullptr};
    const int src_stride[4] = {step, 0, 0, 0};
    sws_scale(wr->sws, src, src_stride, 0, h, wr->yuv->data, wr->yuv->linesize);
    wr->yuv->pts = wr->next_pts++;
    return writer_encode(wr, wr->yuv);
    CV_CATCH(wr->path.c_str())
}

tb_status tb_cv_writer_finish(tb_cv_writer *wr)
{
    if (wr->finished) return TB_OK;
    if (!wr->enc) return tb_fail(TB_ERR_IO, "%s: the video was not written", wr->path.c_str());
    tb_status st = writer_encode(wr, nullptr);
    int e = st == TB_OK ? av_write_trailer(wr->oc) : 0;
    if (st == TB_OK && e >= 0) e = avio_closep(&wr->oc->pb);
    wr->release();
    if (st) return st;
    if (e < 0) return tb_fail(TB_ERR_IO, "%s: cannot finish the video: %s", wr->path.c_str(), av_error_text(e).c_str());
    struct stat sb;
    if (stat(wr->tmp.c_str(), &sb) != 0 || sb.st_size == 0 || wr->next_pts == 0)
        return tb_fail(TB_ERR_IO, "%s: the video was not written", wr->path.c_str());
    wr->finished = true;
    return TB_OK;
}

tb_status tb_cv_writer_close(tb_cv_writer *wr)
{
    tb_status st = tb_cv_writer_finish(wr);
    if (st) return st;
    if (std::rename(wr->tmp.c_str(), wr->path.c_str()) != 0)
        return tb_fail(TB_ERR_IO, "%s: cannot rename into place: %s", wr->path.c_str(), std::strerror(errno));
    wr->committed = true;
    return TB_OK;
}

void tb_cv_writer_destroy(tb_cv_writer *wr)
{
    if (!wr) return;
    wr->release();
    if (!wr->committed) std::remove(wr->tmp.c_str());
    delete wr;
}

// PNG by FFmpeg's encoder (8-bit grey or RGB, lossless, as cv::imwrite wrote
// it), written to a temporary and renamed into place.
tb_status tb_cv_imwrite(const char *path, const tb_cv_image *im)
{
    const char *dot = std::strrchr(path, '.');
    if (!dot || strcasecmp(dot, ".png") != 0) return tb_fail(TB_ERR_USAGE, "%s: images are written as .png only", path);
    CV_TRY
    const int w = im->m.cols, h = im->m.rows, grey = im->m.channels() == 1;
    const AVCodec *codec = avcodec_find_encoder(AV_CODEC_ID_PNG);
    AVCodecContext *c = codec ? avcodec_alloc_context3(codec) : nullptr;
    AVFrame *f = av_frame_alloc();
    AVPacket *pkt = av_packet_alloc();
    int e = c && f && pkt ? 0 : AVERROR(ENOMEM);
    if (e >= 0) {
        c->width = f->width = w;
        c->height = f->height = h;
        c->pix_fmt = (AVPixelFormat)(f->format = grey ? AV_PIX_FMT_GRAY8 : AV_PIX_FMT_RGB24);
        c->time_base = AVRational{1, 1};
        c->compression_level = 1; // cv::imwrite's default: fast
        e = avcodec_open2(c, codec, nullptr);
    }
    if (e >= 0) e = av_frame_get_buffer(f, 0);
    if (e >= 0) {
        cv::Mat dst(h, w, grey ? CV_8UC1 : CV_8UC3, f->data[0], (size_t)f->linesize[0]);
        if (grey) im->m.copyTo(dst);
        else cv::cvtColor(im->m, dst, cv::COLOR_BGR2RGB);
        e = avcodec_send_frame(c, f);
    }
    if (e >= 0) e = avcodec_send_frame(c, nullptr);
    if (e >= 0) e = avcodec_receive_packet(c, pkt);
    tb_status st = TB_OK;
    if (e < 0) st = tb_fail(TB_ERR_IO, "%s: cannot encode the image: %s", path, av_error_text(e).c_str());
    tb_outfile of;
    if (st == TB_OK && (st = tb_out_open(&of, path)) == TB_OK) {
        if (std::fwrite(pkt->data, 1, (size_t)pkt->size, of.f) != (size_t)pkt->size) {
            tb_out_abort(&of);
            st = tb_fail(TB_ERR_IO, "%s: cannot write the image", path);
        } else st = tb_out_commit(&of);
    }
    av_packet_free(&pkt);
    av_frame_free(&f);
    avcodec_free_context(&c);
    return st;
    CV_CATCH(path)
}

static const int SHIFT = 4; // sub-pixel drawing: coordinates in 1/16 px

static cv::Point sub(double x, double y) { return cv::Point((int)std::lround(x * 16), (int)std::lround(y * 16)); }

void tb_cv_draw_circle(tb_cv_image *im, double x, double y, double r, const unsigned char c[3], int thickness)
{
    try {
        cv::circle(im->m, sub(x, y), (int)std::lround(r * 16), cv::Scalar(c[0], c[1], c[2]), thickness, cv::LINE_AA, SHIFT);
    } catch (const cv::Exception &) {
    }
}

void tb_cv_draw_line(tb_cv_image *im, double x0, double y0, double x1, double y1, const unsigned char c[3], int thickness)
{
    try {
        cv::line(im->m, sub(x0, y0), sub(x1, y1), cv::Scalar(c[0], c[1], c[2]), thickness, cv::LINE_AA, SHIFT);
    } catch (const cv::Exception &) {
    }
}

void tb_cv_draw_text(tb_cv_image *im, double x, double y, const char *text, const unsigned char c[3])
{
    try {
        cv::putText(im->m, text, cv::Point((int)x, (int)y), cv::FONT_HERSHEY_SIMPLEX, 0.45, cv::Scalar(c[0], c[1], c[2]), 1,
                    cv::LINE_AA);
    } catch (const cv::Exception &) {
    }
}

void tb_cv_add_noise(tb_cv_image *im, double sigma, unsigned long long seed)
{
    if (!(sigma > 0)) return;
    try {
        cv::RNG rng((uint64)seed);
        cv::Mat noise(im->m.size(), CV_MAKETYPE(CV_16S, im->m.channels()));
        rng.fill(noise, cv::RNG::NORMAL, 0, sigma);
        cv::add(im->m, noise, im->m, cv::noArray(), im->m.type());
    } catch (const cv::Exception &) {
    }
}

void tb_cv_blur(tb_cv_image *im, double sigma)
{
    if (!(sigma > 0)) return;
    try {
        cv::GaussianBlur(im->m, im->m, cv::Size(0, 0), sigma);
    } catch (const cv::Exception &) {
    }
}

tb_status tb_cv_fit_ellipse(const double *x, const double *y, int n, double *cx, double *cy, double *a, double *b,
                            double *angle_rad)
{
    if (n < 5) return tb_fail(TB_ERR_INPUT, "ellipse fit: %d points, at least 5 needed", n);
    CV_TRY
    std::vector<cv::Point2f> p((size_t)n);
    for (int i = 0; i < n; i++) p[(size_t)i] = cv::Point2f((float)x[i], (float)y[i]);
    cv::RotatedRect e = cv::fitEllipseDirect(p);
    *cx = e.center.x;
    *cy = e.center.y;
    double w = e.size.width, h = e.size.height, ang = e.angle * CV_PI / 180;
    // RotatedRect: width along the angle direction.
    if (w >= h) { *a = w; *b = h; *angle_rad = ang; }
    else { *a = h; *b = w; *angle_rad = ang + CV_PI / 2; }
    return TB_OK;
    CV_CATCH("ellipse fit")
}

tb_status tb_cv_find_homography(const double *src, const double *dst, int n, double H[9])
{
    if (n < 4) return tb_fail(TB_ERR_INPUT, "homography: %d points, at least 4 needed", n);
    CV_TRY
    std::vector<cv::Point2d> s((size_t)n), d((size_t)n);
    for (int i = 0; i < n; i++) {
        s[(size_t)i] = cv::Point2d(src[2 * i], src[2 * i + 1]);
        d[(size_t)i] = cv::Point2d(dst[2 * i], dst[2 * i + 1]);
    }
    cv::Mat h = cv::findHomography(s, d, 0);
    if (h.empty()) return tb_fail(TB_ERR_INPUT, "homography: the points are degenerate (collinear or repeated)");
    for (int i = 0; i < 9; i++) H[i] = h.at<double>(i / 3, i % 3);
    return TB_OK;
    CV_CATCH("homography")
}

static cv::Mat camera_matrix(const tb_cv_camera *c)
{
    return (cv::Mat_<double>(3, 3) << c->fx, 0, c->cx, 0, c->fy, c->cy, 0, 0, 1);
}

static cv::Mat dist_coeffs(const tb_cv_camera *c) { return (cv::Mat_<double>(1, 5) << c->k1, c->k2, c->p1, c->p2, c->k3); }

tb_status tb_cv_undistort_points(const tb_cv_camera *cam, const double *in, double *out, int n)
{
    CV_TRY
    if (n <= 0) return TB_OK;
    cv::Mat src(n, 1, CV_64FC2, const_cast<double *>(in)), dst;
    cv::Mat K = camera_matrix(cam);
    cv::undistortPoints(src, dst, K, dist_coeffs(cam), cv::noArray(), K,
                        cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 100, 1e-12));
    std::memcpy(out, dst.ptr<double>(), sizeof(double) * 2 * (size_t)n);
    return TB_OK;
    CV_CATCH("undistort")
}

struct tb_cv_chessboard {
    cv::Size size;
    double square_m = 0;
    std::vector<std::vector<cv::Point2f>> views;
    cv::Mat grey;
};

tb_status tb_cv_chessboard_create(int cols, int rows, double square_m, tb_cv_chessboard **out)
{
    *out = nullptr;
    if (cols < 3 || rows < 3 || !(square_m > 0))
        return tb_fail(TB_ERR_INPUT, "checkerboard: need at least 3x3 inner corners and a positive square size");
    CV_TRY
    tb_cv_chessboard *cb = new tb_cv_chessboard;
    cb->size = cv::Size(cols, rows);
    cb->square_m = square_m;
    *out = cb;
    return TB_OK;
    CV_CATCH("checkerboard")
}

void tb_cv_chessboard_destroy(tb_cv_chessboard *cb) { delete cb; }

tb_status tb_cv_chessboard_add(tb_cv_chessboard *cb, const tb_cv_image *frame, bool *found)
{
    CV_TRY
    if (frame->m.channels() == 3) cv::cvtColor(frame->m, cb->grey, cv::COLOR_BGR2GRAY);
    else frame->m.copyTo(cb->grey);
    std::vector<cv::Point2f> c;
    *found = cv::findChessboardCorners(cb->grey, cb->size, c,
                                       cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE | cv::CALIB_CB_FAST_CHECK);
    if (*found) {
        cv::cornerSubPix(cb->grey, c, cv::Size(5, 5), cv::Size(-1, -1),
                         cv::TermCriteria(cv::TermCriteria::EPS | cv::TermCriteria::COUNT, 50, 1e-3));
        cb->views.push_back(c);
    }
    return TB_OK;
    CV_CATCH("checkerboard")
}

int tb_cv_chessboard_views(const tb_cv_chessboard *cb) { return (int)cb->views.size(); }

tb_status tb_cv_chessboard_calibrate(tb_cv_chessboard *cb, int w, int h, int nradial, bool tangential, tb_cv_camera *cam,
                                     double *rms_px)
{
    if (cb->views.size() < 3)
        return tb_fail(TB_ERR_INPUT, "checkerboard: found in %zu frames, at least 3 needed", cb->views.size());
    CV_TRY
    std::vector<cv::Point3f> obj;
    for (int r = 0; r < cb->size.height; r++)
        for (int c = 0; c < cb->size.width; c++) obj.emplace_back((float)(c * cb->square_m), (float)(r * cb->square_m), 0.f);
    std::vector<std::vector<cv::Point3f>> objs(cb->views.size(), obj);
    cv::Mat K, D;
    std::vector<cv::Mat> rv, tv;
    int flags = 0;
    if (!tangential) flags |= cv::CALIB_ZERO_TANGENT_DIST;
    if (nradial < 3) flags |= cv::CALIB_FIX_K3;
    if (nradial < 2) flags |= cv::CALIB_FIX_K2;
    *rms_px = cv::calibrateCamera(objs, cb->views, cv::Size(w, h), K, D, rv, tv, flags,
                                  cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 100, 1e-12));
    cam->fx = K.at<double>(0, 0);
    cam->fy = K.at<double>(1, 1);
    cam->cx = K.at<double>(0, 2);
    cam->cy = K.at<double>(1, 2);
    const double *d = D.ptr<double>();
    cam->k1 = d[0];
    cam->k2 = d[1];
    cam->p1 = d[2];
    cam->p2 = d[3];
    cam->k3 = D.total() > 4 ? d[4] : 0;
    return TB_OK;
    CV_CATCH("checkerboard calibration")
}
