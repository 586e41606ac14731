// The on-demand loader of the video library (src/video_lib.h).
#include "video_lib.h"

#include <ctype.h>
#include <dlfcn.h>
#include <limits.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#ifndef TB_VIDEO_LIBDIR
#define TB_VIDEO_LIBDIR "/usr/local/lib/tailbeat"
#endif
#define PLUGIN "libtailbeat-video.so"

enum { NCAND = 4 };

static pthread_once_t g_once = PTHREAD_ONCE_INIT;
static const tb_video_lib *g_lib;
static char g_why[2048];       // why loading failed ("" when it did not)

void tb_vl_package_of(const char *soname, char *out, size_t cap)
{
    const char *base = strrchr(soname, '/');
    base = base ? base + 1 : soname;
    const char *so = strstr(base, ".so");
    out[0] = '\0';
    if (!so || so == base || cap < 2) return;
    size_t n = (size_t)(so - base);
    static const char *const GLIBC[] = {"libc", "libm", "libpthread", "libdl", "librt", "libresolv", "ld-linux-x86-64"};
    for (size_t i = 0; i < sizeof GLIBC / sizeof GLIBC[0]; i++)
        if (strlen(GLIBC[i]) == n && strncmp(base, GLIBC[i], n) == 0) { snprintf(out, cap, "libc6"); return; }
    const char *ver = so[3] == '.' ? so + 4 : "";
    size_t k = 0;
    for (size_t i = 0; i < n && k + 1 < cap; i++) out[k++] = base[i] == '_' ? '-' : (char)tolower((unsigned char)base[i]);
    // Policy 8.1: a '-' between a name that ends in a digit and the version.
    if (*ver && isdigit((unsigned char)out[k - 1]) && k + 1 < cap) out[k++] = '-';
    for (; *ver && k + 1 < cap; ver++) out[k++] = *ver;
    out[k] = '\0';
}

// The places the library is looked for (src/video_lib.h); returns how many.
static int candidates(char cand[NCAND][PATH_MAX + 64])
{
    const char *env = getenv("TB_VIDEO_LIB");
    if (env && *env) {
        snprintf(cand[0], sizeof cand[0], "%s", env);
        return 1;
    }
    int n = 0;
    char exe[PATH_MAX];
    ssize_t len = readlink("/proc/self/exe", exe, sizeof exe - 1);
    if (len > 0) {
        exe[len] = '\0';
        char *slash = strrchr(exe, '/');
        if (slash) *slash = '\0';
        snprintf(cand[n++], sizeof cand[0], "%s/lib/tailbeat/" PLUGIN, exe);
        snprintf(cand[n++], sizeof cand[0], "%s/../lib/tailbeat/" PLUGIN, exe);
    }
    snprintf(cand[n++], sizeof cand[0], "%s/" PLUGIN, TB_VIDEO_LIBDIR);
    return n;
}

// Explains a dlopen failure: a missing dependency by name and package.
static void explain_dlerror(const char *path, const char *err)
{
    const char *tail = strstr(err, ": cannot open shared object file");
    if (!tail) {
        snprintf(g_why, sizeof g_why, "cannot load the video library %.900s: %.900s", path, err);
        return;
    }
    char lib[256], pkg[256];
    snprintf(lib, sizeof lib, "%.*s", (int)(tail - err), err);
    tb_vl_package_of(lib, pkg, sizeof pkg);
    snprintf(g_why, sizeof g_why,
             "cannot load the video library %.900s: it needs %s, which is not installed (Debian package %s: "
             "apt-get install %s, or make deps); the commands that touch no pixels work without it",
             path, lib, pkg[0] ? pkg : "?", pkg[0] ? pkg : lib);
}

static const tb_video_lib *open_lib(const char *path)
{
    void *h = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!h) {
        const char *e = dlerror();
        explain_dlerror(path, e ? e : "unknown error");
        return NULL;
    }
    const tb_video_lib *(*entry)(void) = NULL;
    *(void **)&entry = dlsym(h, "tb_video_lib_entry");
    const tb_video_lib *v = entry ? entry() : NULL;
    size_t want[4] = {sizeof(tb_video_lib), sizeof(tb_traj), sizeof(tb_track_opts), sizeof(tb_render_opts)};
    if (!v || strcmp(v->abi, TB_VIDEO_ABI) != 0 || memcmp(v->sizes, want, sizeof want) != 0) {
        snprintf(g_why, sizeof g_why, "%.900s is not the video library of this build of tailbeat (%.100s); rebuild with make",
                 path, v ? v->abi : "no tb_video_lib_entry");
        dlclose(h);
        return NULL;
    }
    return v;
}

static void load_once(void)
{
    char cand[NCAND][PATH_MAX + 64];
    int n = candidates(cand);
    for (int i = 0; i < n; i++) {
        if (access(cand[i], F_OK) != 0) continue;
        g_lib = open_lib(cand[i]);
        return;
    }
    size_t k = (size_t)snprintf(g_why, sizeof g_why, "the video library %s was not found (looked for", PLUGIN);
    for (int i = 0; i < n && k < sizeof g_why; i++)
        k += (size_t)snprintf(g_why + k, sizeof g_why - k, "%s %.900s", i ? "," : "", cand[i]);
    if (k < sizeof g_why)
        snprintf(g_why + k, sizeof g_why - k, "); make builds it, make install installs it, TB_VIDEO_LIB=PATH names it");
}

tb_status tb_video_lib_load(const tb_video_lib **out)
{
    pthread_once(&g_once, load_once);
    *out = g_lib;
    return g_lib ? TB_OK : tb_fail(TB_ERR_INPUT, "%s", g_why);
}

// Carries the library's message over to this thread's (the library has its
// own copy of the core, so its own tb_last_error()).
static tb_status relay(const tb_video_lib *v, tb_status st)
{
    if (st != TB_OK) tb_fail(st, "%s", v->last_error());
    return st;
}

tb_status tb_vl_track_run(const char *video, const tb_calib *calib, const tb_track_opts *o, tb_traj *out,
                          tb_track_summary *sum)
{
    const tb_video_lib *v;
    tb_status st = tb_video_lib_load(&v);
    return st ? st : relay(v, v->track_run(video, calib, o, out, sum));
}

tb_status tb_vl_video_size(const char *video, int *width, int *height)
{
    const tb_video_lib *v;
    tb_status st = tb_video_lib_load(&v);
    return st ? st : relay(v, v->video_size(video, width, height));
}

tb_status tb_vl_calib_create(const tb_calib_opts *o, tb_calib **out, tb_calib_report *rep)
{
    const tb_video_lib *v;
    tb_status st = tb_video_lib_load(&v);
    return st ? st : relay(v, v->calib_create(o, out, rep));
}

tb_status tb_vl_render_video(const tb_traj *tr, const tb_render_opts *o, const char *video_path,
                             const char *truth_path, const char *survey_path)
{
    const tb_video_lib *v;
    tb_status st = tb_video_lib_load(&v);
    return st ? st : relay(v, v->render_video(tr, o, video_path, truth_path, survey_path));
}

tb_status tb_vl_render_checkerboard(const tb_render_opts *o, int cols, int rows, double square_m, int nframes,
                                    const char *video_path)
{
    const tb_video_lib *v;
    tb_status st = tb_video_lib_load(&v);
    return st ? st : relay(v, v->render_checkerboard(o, cols, rows, square_m, nframes, video_path));
}
