// The state that the stages of tb_orbit_fit() share (orbit.c runs them,
// orbit_se.c holds the uncertainty stages), and the one helper both use.
// Private to the library.
#ifndef TB_ORBIT_STATE_H
#define TB_ORBIT_STATE_H

#include <stdbool.h>
#include <stddef.h>

#include "circlefit.h"
#include "tailbeat/orbit.h"
#include "tailbeat/traj.h"

// Heading drift of the cycle-averaged path (rad/s, its SE) and the mean speed
// along it (m/s).
typedef struct heading_stats { double rate, rate_se, speed; } heading_stats;

typedef struct orbit_fit {
    tb_orbit_opts o;
    tb_orbit *out;
    size_t min_points;   // at least 6
    double beat_hz;      // tail-beat frequency, NaN when unknown
    double t_start_s;    // the trajectory's `t_start` metadata (-inf: none)

    // Buffers, all owned here (orbit_free releases them).
    double *bt, *bx, *by; // valid samples of the trajectory
    double *scratch;      // 5 (nall + 8) doubles
    double *ftau;         // times - tcen of the fitted points
    double *th, *eth, *rr; // per sample: unwrapped angle, its regression residual, radial residual
    double *avt, *avx, *avy; // cycle-averaged points
    size_t *avidx;        // sample index of each cycle-averaged point
    double *psi;          // influence of each sample on the q estimates

    // Samples in the window (t, x, y point into bt, bx, by).
    const double *t, *x, *y;
    size_t n;
    double dt_med;        // median sample interval (s)
    double block_s;       // block duration of the cycle-averaged path (s)
    double dur, tcen;     // window length and centre (s)
    double *tc, *xc, *yc, *hh, *htm; // scratch: block centroids and chord headings

    heading_stats hs;
    bool have_h;          // hs.rate is known
    double seed[3];       // algebraic (Hyper) circle: cx, cy, R

    // Points to fit: the samples, or the cycle-averaged path.
    const double *ft, *fx, *fy;
    const size_t *fidx;   // sample index of fitted point j (NULL: j itself)
    size_t nf;
    double Nf, wend, noise_gain; // averaging box: weight in samples, end weight, noise variance factor
    size_t hm;            // half width of the box's full-weight part

    // Fit.
    int np, q;            // circle parameters (3 or 5); estimates (np + the angular rate)
    double par[TB_GP_MAX];
    double omega;         // angular rate (rad/s); on entry to orbit_period the unwrapping guess (NaN: none)
    double a0, tbar, stt; // angle regression th = a0 + omega (t - tbar), Sum (t - tbar)^2
    double G;             // gain of the averaging box on the orbit
    double noise;         // white tracking noise (m)
    double R;             // bias-corrected radius (m)
    double Hi[TB_GP_MAX * TB_GP_MAX]; // (J'J)^-1 of the circle fit
    double gv[TB_GP_MAX]; // d omega / d circle parameters
    double rss;           // residual sum of squares of the circle fit (m^2)
    double cov[(TB_GP_MAX + 1) * (TB_GP_MAX + 1)]; // q x q covariance of the estimates
    double nblocks_eff;   // independent blocks behind the covariance
} orbit_fit;

// Appends a sentence to the result's warning.
void orbit_warn(tb_orbit *r, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;

#endif
