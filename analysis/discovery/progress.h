// The progress line of a long discovery (private to analysis/): on stderr,
// rewritten in place, the stage, the candidate being fitted, the time elapsed
// and an estimate of the time left from the fits done and still expected.
#ifndef TB_PROGRESS_H
#define TB_PROGRESS_H

#include <stdbool.h>

typedef struct dz_progress {
    bool on;             // print at all (the caller decides: a terminal, not --quiet)
    double t0;           // start (s, monotonic)
    int done;            // fits started so far
    int todo;            // fits expected in all (revised as the run learns)
    bool shown;          // a line is on the screen
} dz_progress;

void dz_progress_start(dz_progress *pg, bool on);
// Expects `more` fits from now on (replaces the earlier estimate).
void dz_progress_expect(dz_progress *pg, int more);
// A fit is about to run: "step 2: servo_lag".
void dz_progress_fit(dz_progress *pg, const char *stage, const char *what);
// Clears the line.
void dz_progress_end(dz_progress *pg);
// Seconds since an arbitrary start (monotonic clock).
double dz_now_s(void);

#endif
