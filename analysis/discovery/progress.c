// The progress line of a long discovery: "discover: step 2, fitting servo_lag,
// 0:42 elapsed, about 1:10 left", rewritten in place on stderr.
#include "progress.h"

#include <stdio.h>
#include <time.h>

double dz_now_s(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

void dz_progress_start(dz_progress *pg, bool on)
{
    *pg = (dz_progress){.on = on, .t0 = dz_now_s()};
}

void dz_progress_expect(dz_progress *pg, int more) { pg->todo = pg->done + (more > 0 ? more : 0); }

static void mmss(double s, char *buf, size_t cap)
{
    long t = (long)(s + 0.5);
    snprintf(buf, cap, "%ld:%02ld", t / 60, t % 60);
}

void dz_progress_fit(dz_progress *pg, const char *stage, const char *what)
{
    pg->done++;
    if (pg->todo < pg->done) pg->todo = pg->done;
    if (!pg->on) return;
    double el = dz_now_s() - pg->t0;
    char e[32], l[32] = "?";
    mmss(el, e, sizeof e);
    // Fits take about the same time each: the rate so far, over the fits left.
    if (pg->done > 1) mmss(el / (pg->done - 1) * (pg->todo - pg->done + 1), l, sizeof l);
    fprintf(stderr, "\rdiscover: %s, fitting %s, %s elapsed, about %s left\033[K", stage, what, e, l);
    fflush(stderr);
    pg->shown = true;
}

void dz_progress_end(dz_progress *pg)
{
    if (pg->on && pg->shown) {
        fprintf(stderr, "\r\033[K");
        fflush(stderr);
    }
    pg->shown = false;
}
