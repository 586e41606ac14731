// Screening of the open library of terms (private to analysis/): each
// trial's aligned track is linearised about the current fitted model with one
// CVODES forward-sensitivity solve (with respect to every library coefficient,
// the base coefficients, the model's own terms and each trial's fitted
// nuisances), and every library term is scored by the residual sum of
// squares of the linearised fit that adds it to the base coefficients, the
// trials' poses and their nuisances (phase, initial velocities), all refitted
// linearly. A term is credited only for what they cannot absorb.
#ifndef TB_SCREEN_H
#define TB_SCREEN_H

#include <stdbool.h>
#include <stddef.h>

#include "tailbeat/terms.h"
#include "trajfit.h"

typedef struct dz_term_rank {
    tb_term term;      // term.coef = coef_lin
    double rss_lin;    // m^2, linearised fit with this term (rss of the base refit when in_model)
    double coef_lin;   // its coefficient in that fit (N or N m per unit)
    double se_lin;     // its standard error (white noise, s^2 = rss_lin / dof)
    double gain_lin;   // m^2, rss without the term minus rss_lin (>= 0)
    double corr_best;  // |correlation| of its column with the best term's, both net of base and pose (1 for the best)
    bool in_model;     // already one of p->fx's terms: not a candidate, ranked last
    double dbase[4];   // dz_screen_laws: the shift of C_D, K_D, C_Lbeta, d in the same linearised fit (0: not refitted)
} dz_term_rank;

typedef struct dz_screen_opts {
    bool fit_cd, fit_kd, fit_cl; // base coefficients refitted linearly (default all)
    bool fit_tail_depth;         // also the tail depth (default false)
} dz_screen_opts;

dz_screen_opts dz_screen_opts_default(void);

typedef struct dz_screen_info {
    double rss0;         // m^2, residuals of p itself (aligned, nonlinear)
    double rss_base_lin; // m^2, after the linear refit of base coefficients, own terms and poses
    size_t nobs;         // residuals (2 per sample)
    int nsens;           // sensitivity parameters per solve
    int nsolves;         // sensitivity solves (one per trial)
    long steps;          // integrator steps of those solves
} dz_screen_info;

// Linearises the campaign's aligned tracks about p (one CVODES forward-
// sensitivity solve per trial, w.r.t. every library coefficient) and ranks the
// nlib library terms by the RSS of the linearised fit (with the base
// coefficients and pose refitted linearly). out[] (nlib) sorted best first.
int dz_screen_terms(dz_campaign *c, const int *idx, int nidx, const dz_params *p, const tb_term *lib, int nlib,
                    dz_term_rank *out);

// The same with options; info (may be NULL) receives the figures of the run.
int dz_screen_terms_ex(dz_campaign *c, const int *idx, int nidx, const dz_params *p, const tb_term *lib, int nlib,
                       const dz_screen_opts *o, dz_term_rank *out, dz_screen_info *info);

// Linearised screening of coefficient laws about p (laws.h), as
// dz_screen_terms: law j, (coefficient laws[j][0], factor laws[j][1]), has
// for its column each trial's sensitivity to the coefficient times the
// trial's factor g, and is scored net of the base coefficients of o, p's own
// terms and laws, the poses and the nuisances. out[j] (nlaws, in the order
// of laws; term unused): its slope c1 (coef_lin), SE, RSS and gain.
int dz_screen_laws(dz_campaign *c, const int *idx, int nidx, const dz_params *p, const int (*laws)[2], int nlaws,
                   const dz_screen_opts *o, dz_term_rank *out, dz_screen_info *info);

// Refits the nbest first terms of rank[] nonlinearly, each on its own: the
// base parameters base[0..nbase) and the term's coefficient (started at its
// linearised value) on top of p. res[i] and fitted[i] (nbest each) receive
// the fits; returns the index of the lowest RSS, or a negative tb_status.
int dz_refit_terms(dz_campaign *c, const int *idx, int nidx, const dz_params *p, int nbase, const dz_pdesc *base,
                   const dz_term_rank *rank, int nbest, int max_iter, dz_fit_result *res, dz_params *fitted);

// The sentence `meaning` of an accepted term with coefficient coef: the
// states are those of the model p along the trials idx (simulated here), and
// the term's force is compared with the base model's corresponding force
// there (tb_term_meaning). Returns a tb_status.
int dz_term_meaning(dz_campaign *c, const int *idx, int nidx, const dz_params *p, const tb_term *t, double coef, char *buf,
                    size_t cap);

#endif
