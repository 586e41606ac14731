// The core links no pixels, and the video library is reached on
// demand. The tailbeat binary must not load OpenCV or FFmpeg; a program that
// calls the model and the circle fit links against libtailbeat.a with
// SUNDIALS, GSL and libm only (through the tailbeat.pc the build writes); a
// video library that cannot be loaded is named with the package that
// provides it while the commands that touch no pixels keep working.
#include <libgen.h>

#include "harness.h"
#include "video_lib.h"

// The build directory of the binary under test (build/ or build/san/).
static void build_dir(char *out, size_t cap)
{
    char bin[4096];
    snprintf(bin, sizeof bin, "%s", tb_test_bin());
    snprintf(out, cap, "%s", dirname(bin));
}

// The pixel libraries: OpenCV, FFmpeg's, and what OpenCV's videoio and
// imgcodecs bring (GDAL, GStreamer, HDF5, DICOM).
#define PIXEL_LIBS "opencv|libav(codec|format|util|device|filter)|libsw(scale|resample)|gdal|gst|hdf5|dcmtk|libdcm"

static int test_startup_core_links_without_pixels(void)
{
    static char out[65536];
    char dir[4096];
    build_dir(dir, sizeof dir);
    CHECK(tb_test_capture(out, sizeof out, "ldd '%s'", tb_test_bin()) == 0);
    // SUNDIALS is linked, shared (Debian's) or static (scripts/check-sundials7.sh).
    CHECK(strstr(out, "libc.so"));
    CHECK(strstr(out, "libsundials_cvodes") || tb_test_sh("nm '%s' | grep -q ' T CVodeCreate$'", tb_test_bin()) == 0);
    CHECK(tb_test_sh("ldd '%s' | grep -Ei '%s'", tb_test_bin(), PIXEL_LIBS) == 1);
    // The video library itself: no OpenCV videoio or imgcodecs (nor what they pull in).
    CHECK(tb_test_sh("ldd '%s/lib/tailbeat/libtailbeat-video.so' | grep -q libavcodec", dir) == 0);
    CHECK(tb_test_sh("ldd '%s/lib/tailbeat/libtailbeat-video.so' | grep -Ei 'videoio|imgcodecs|gdal|gst|hdf5|dcm'", dir) == 1);

    // A program on the core alone: the model's steady state and the circle fit.
    const char *tmp = tb_test_tmpdir();
    char path[4200];
    snprintf(path, sizeof path, "%s/core_user.c", tmp);
    CHECK(tb_test_writef(path, "#include <math.h>\n#include <stdio.h>\n#include \"tailbeat/tailbeat.h\"\n"
                               "int main(void)\n{\n"
                               "    tb_robot rb = tb_robot_default();\n"
                               "    tb_pattern p = tb_pattern_deg(20, 15, 0.9);\n"
                               "    tb_model m;\n    tb_steady s;\n"
                               "    if (tb_model_init(&m, &rb, &p, NULL) || tb_steady_solve(&m, NULL, &s)) return 1;\n"
                               "    double x[90], y[90], c[3], se[3];\n"
                               "    for (int i = 0; i < 90; i++) {\n"
                               "        double a = 0.07 * i;\n        x[i] = 1 + 2 * cos(a);\n        y[i] = -3 + 2 * sin(a);\n    }\n"
                               "    if (tb_circle_fit(x, y, 90, c, se)) return 1;\n"
                               "    printf(\"radius_m %%.6f centre %%.9f %%.9f r %%.9f\\n\", s.radius_m, c[0], c[1], c[2]);\n"
                               "    return 0;\n}\n") == 0);
    const char *san = tb_test_san() ? "-fsanitize=address,undefined" : "";
    CHECK(tb_test_capture(out, sizeof out, "PKG_CONFIG_PATH='%s' pkg-config --static --libs tailbeat", dir) == 0);
    CHECK(strstr(out, "-ltailbeat") && strstr(out, "-lsundials_cvodes") && strstr(out, "-lgsl") && strstr(out, "-lm"));
    CHECK(tb_test_sh("printf '%%s' '%s' | grep -Eiq '%s'", out, PIXEL_LIBS "|stdc\\+\\+") == 1);
    CHECK(tb_test_sh("cd '%s' && cc %s -o core_user core_user.c $(PKG_CONFIG_PATH='%s' pkg-config --cflags --static --libs tailbeat)",
                     tmp, san, dir) == 0);
    CHECK(tb_test_sh("ldd '%s/core_user' | grep -Ei '%s'", tmp, PIXEL_LIBS) == 1);
    CHECK(tb_test_capture(out, sizeof out, "'%s/core_user'", tmp) == 0);
    double r, cx, cy, cr;
    CHECK(sscanf(out, "radius_m %lf centre %lf %lf r %lf", &r, &cx, &cy, &cr) == 4);
    CHECK_NEAR(r, 0.275, 0.005); // the paper's Sec 3.4 turn, as test_cli_steady_json_contract
    CHECK_NEAR(cx, 1, 1e-9);
    CHECK_NEAR(cy, -3, 1e-9);
    CHECK_NEAR(cr, 2, 1e-9);
    return 0;
}

// Debian policy's rule, checked against the packages that really own the
// video library's direct dependencies on this machine (dpkg -S).
static int test_startup_package_names(void)
{
    char pkg[128];
    tb_vl_package_of("libavcodec.so.59", pkg, sizeof pkg);
    CHECK(strcmp(pkg, "libavcodec59") == 0);
    tb_vl_package_of("/usr/lib/x86_64-linux-gnu/libopencv_calib3d.so.406", pkg, sizeof pkg);
    CHECK(strcmp(pkg, "libopencv-calib3d406") == 0);
    tb_vl_package_of("libx264.so.164", pkg, sizeof pkg);
    CHECK(strcmp(pkg, "libx264-164") == 0);
    tb_vl_package_of("libm.so.6", pkg, sizeof pkg);
    CHECK(strcmp(pkg, "libc6") == 0);
    tb_vl_package_of("notalibrary", pkg, sizeof pkg);
    CHECK(pkg[0] == '\0');
    static char out[16384];
    char dir[4096];
    build_dir(dir, sizeof dir);
    if (tb_test_sh("command -v dpkg-query >/dev/null && command -v objdump >/dev/null") != 0) SKIP("no dpkg-query or objdump");
    // One dpkg-query for all of them (it is slow): lines "package:arch: /usr/lib/.../soname".
    CHECK(tb_test_capture(out, sizeof out,
                          "cd /usr/lib/x86_64-linux-gnu && dpkg-query -S $(objdump -p '%s/lib/tailbeat/libtailbeat-video.so' | "
                          "awk '/NEEDED/ && !/san/ {print \"/usr/lib/x86_64-linux-gnu/\" $2}') 2>/dev/null",
                          dir) >= 0);
    int checked = 0;
    char *save = NULL;
    for (char *line = strtok_r(out, "\n", &save); line; line = strtok_r(NULL, "\n", &save)) {
        char owner[256], so[1024];
        const char *slash = strrchr(line, '/');
        if (sscanf(line, "%255[^:]:", owner) != 1 || !slash) continue;
        snprintf(so, sizeof so, "%s", slash + 1);
        tb_vl_package_of(so, pkg, sizeof pkg);
        if (strcmp(pkg, owner) != 0) fprintf(stderr, "  %s: rule %s, dpkg %s\n", so, pkg, owner);
        CHECK(strcmp(pkg, owner) == 0);
        checked++;
    }
    CHECK(checked >= 8);
    return 0;
}

static int test_startup_missing_video_library(void)
{
    static char out[16384];
    const char *tmp = tb_test_tmpdir();
    // No library where TB_VIDEO_LIB points: the video commands say so; the others work.
    int rc = tb_test_capture(out, sizeof out, "TB_VIDEO_LIB=%s/none/libtailbeat-video.so %s track %s/v.mp4 -o %s/t.csv 2>&1",
                             tmp, tb_test_bin(), tmp, tmp);
    CHECK(rc == 1 && strstr(out, "libtailbeat-video.so was not found") && strstr(out, "/none/libtailbeat-video.so"));
    rc = tb_test_capture(out, sizeof out, "TB_VIDEO_LIB=%s/none.so %s steady --bias-deg 20 --amp-deg 15 --freq-hz 0.9 --json",
                         tmp, tb_test_bin());
    CHECK(rc == 0);
    CHECK_NEAR(tb_test_json_num(out, "radius_m"), 0.275, 0.005);
    // A library whose dependency (an FFmpeg of another release) is missing:
    // named, with its Debian package.
    CHECK(tb_test_sh("cd '%s' && printf 'int tb_dep(void) { return 1; }\\n' > dep.c && "
                     "printf 'int tb_dep(void);\\nint tb_video_lib_entry(void) { return tb_dep(); }\\n' > fake.c && "
                     "cc -shared -fPIC -Wl,-soname,libavcodec.so.99 -o libdep.so dep.c && "
                     "cc -shared -fPIC -o fake.so fake.c ./libdep.so && rm libdep.so", tmp) == 0);
    rc = tb_test_capture(out, sizeof out, "TB_VIDEO_LIB=%s/fake.so %s render --checkerboard -o %s/c.mp4 2>&1", tmp,
                         tb_test_bin(), tmp);
    CHECK(rc == 1 && strstr(out, "needs libavcodec.so.99") && strstr(out, "Debian package libavcodec99"));
    CHECK(tb_test_sh("test -e '%s/c.mp4'", tmp) == 1);
    rc = tb_test_capture(out, sizeof out, "TB_VIDEO_LIB=%s/fake.so %s sim --bias-deg 20 --amp-deg 15 --freq-hz 0.9 --t-end 2 -o %s/s.csv",
                         tmp, tb_test_bin(), tmp);
    CHECK(rc == 0);
    // --help needs no library.
    CHECK(tb_test_capture(out, sizeof out, "TB_VIDEO_LIB=%s/none.so %s track --help", tmp, tb_test_bin()) == 0);
    CHECK(strstr(out, "usage: tailbeat track"));
    return 0;
}
