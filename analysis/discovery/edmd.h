// A data-driven yardstick beside the physics (private to analysis/): an
// extended dynamic mode decomposition with inputs (Korda and Mezic 2018).
// Lifted state z = the monomials of degree 1..degree of the body velocities
// (u, v, r), scaled by their training standard deviations; inputs w = 1, the
// commanded bias and amplitude (rad), sin and cos of the tail phase and their
// products with the amplitude. z_{k+1} = A z_k + B w_k is fitted by ridge
// least squares on consecutive samples of the training trials; a held-out
// trial is predicted open-loop from its first sample (z propagated linearly,
// u, v, r read from its degree-1 part), its track by integrating the
// predicted velocities with the predicted heading, and scored as discovery
// scores the physics: 2-D error after the rigid pose alignment.
#ifndef TB_EDMD_H
#define TB_EDMD_H

#include <stdbool.h>
#include <stddef.h>

#include "json.h"
#include "tailbeat/campaign.h"
#include "tailbeat/discover.h"
#include "trajfit.h"

#define DZ_EDMD_NW 7 // inputs: 1, bias, amp, sin, cos, amp sin, amp cos

typedef struct dz_edmd_opts {
    int degree;          // highest monomial degree of the lifting (1..3; default 2)
    double ridge;        // ridge weight relative to the mean diagonal of the Gram matrix (default 1e-6)
} dz_edmd_opts;

dz_edmd_opts dz_edmd_opts_default(void);

// The yardstick's figures on a campaign.
typedef struct dz_edmd_result {
    double heldout_rms_m;    // open-loop RMS 2-D error on the held-out trials (m)
    double train_rms_m;      // the same on the training trials (m)
    int lifted_states;       // dimension of z
    int ninputs;             // dimension of w
    size_t train_pairs;      // (z_k, z_{k+1}) pairs fitted
    bool velocities_measured; // u, v, r from the files' columns (else differentiated from the track)
    bool phase_from_manifest; // some trial's phase_deg is not 0
    int diverged;            // held-out predictions that left every physical range (scored as they are)
    double forecast_ss;      // held-out squared 2-D error after the campaign's forecast_from_s, the pose
    size_t forecast_n;       // aligned on the first part alone (forecast.h), and its samples
    char description[600];
} dz_edmd_result;

// Input names in the order of w.
extern const char *const DZ_EDMD_INPUTS[DZ_EDMD_NW];

// Number of monomials of degree 1..degree in 3 variables.
int dz_edmd_nlift(int degree);

// Ridge least squares for the linear map [A B] from pairs: Z, Z1 (m x nz,
// row-major: z_k and z_{k+1}), W (m x nw). A is nz x nz, B nz x nw (row-major).
// ridge is absolute (added to the Gram matrix's diagonal). Returns a tb_status.
int dz_edmd_lsq(const double *Z, const double *Z1, const double *W, size_t m, int nz, int nw, double ridge, double *A,
                double *B);

// Fits the yardstick on the campaign's non-held-out trials and scores it on
// the held-out ones (c->tr[i].heldout). `man` (may be NULL) gives the files,
// for measured body velocities. Returns a tb_status.
int dz_edmd_campaign(const dz_campaign *c, const tb_manifest *man, const dz_edmd_opts *o, dz_edmd_result *r);

// Discovery's yardstick: dz_edmd_campaign on the campaign's held-out split,
// or, with leave_pattern_out, once per pattern (that pattern held out; the
// held-out flags are restored to false). A failed fit leaves y->fitted false
// with the reason in y->description (the physics results stand).
void dz_yardstick(dz_campaign *c, const tb_manifest *man, bool leave_pattern_out, tb_yardstick *y);

// The discover JSON `yardstick` object.
void dz_yardstick_json(tb_json *j, const tb_yardstick *y);

// Independent baseline: every trial continues at its first sample's body
// velocities (a circle), scored with the same metric on the trials with
// heldout == want_heldout. Returns the RMS (m), NaN without samples.
double dz_constant_velocity_rms(const dz_campaign *c, const tb_manifest *man, bool want_heldout);

#endif
