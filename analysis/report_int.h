// Internals of the HTML report (analysis/report*.c): the page being written,
// the inputs read for it and the pieces every section uses (report_page.c).
// The sections are in report_sections.h; this header knows nothing of them.
#ifndef TB_REPORT_INT_H
#define TB_REPORT_INT_H

#include <stdbool.h>
#include <stdio.h>

#include "jsonv.h"
#include "tailbeat/report.h"

// Columns of trials.csv the report uses (any may be absent).
enum {
    RT_TRIAL, RT_GROUP, RT_KIND, RT_BIAS, RT_AMP, RT_FREQ, RT_STATUS, RT_MESSAGE, RT_RADIUS, RT_RADIUS_SE, RT_PERIOD,
    RT_PERIOD_SE, RT_REV, RT_SPEED, RT_WARNING, RT_STEADY, RT_STRAIGHT, RT_TRAJ, RT_OVERLAY, RT_DURATION, RT_NCOL
};

// trials.csv held as text (n rows of RT_NCOL cells; "" when absent).
typedef struct rp_trials {
    int n;
    char **cell;
} rp_trials;

// What varies across the campaign (distinct values over the trials).
typedef struct rp_design {
    int nbias, namp, nfreq;      // distinct values
    double bias[2], amp[2], freq[2]; // min, max
    double max_rev;              // most revolutions of any trial (NaN: unknown)
    int nsteady;                 // trials that turned steadily enough for a radius
    int ngroups;
} rp_design;

#define RP_MAX_MISSING 4

typedef struct rp_page {
    FILE *f;
    const char *outdir;
    const char *html_dir;        // the folder the page is written to (links are relative to it)
    const tb_report_opts *o;
    int svg_count;               // prefix of inlined SVG ids (unique in the page)
    bool have_trials;
    rp_trials tr;
    rp_design d;
    bool have_summary;
    tb_summary s;
    bool have_c;
    tb_compare c;
    char cmp_err[1024];
    bool have_disc;
    tb_jv disc;                  // discover.json
    char disc_err[600];          // why discovery is not shown ("" when it is)
    int nmissing;
    char missing[RP_MAX_MISSING][2400]; // "file: what makes it"
} rp_page;

// report_page.c: the pieces every section uses
struct tb_plot;
void rp_esc(FILE *f, const char *s);
char *rp_slurp(const char *path, size_t *len);
// Copies an SVG document into the page with ids made unique.
void rp_inline_svg(rp_page *pg, const char *text);
bool rp_inline_svg_file(rp_page *pg, const char *path, const char *cls);
// A plot drawn into the page as <figure class="cls"> (NULL: no class, its own size).
void rp_inline_plot(rp_page *pg, const struct tb_plot *p, const char *cls);
// A trials.csv cell of row i ("" when absent).
const char *rp_cell(const rp_page *pg, int i, int col);
double rp_cell_num(const rp_page *pg, int i, int col);
// A setting of the design (bias, amplitude, frequency) as given: "-20", "0.9".
const char *rp_setting(char *buf, size_t cap, double v);
// A speed in m/s as "55.1 mm/s".
const char *rp_speed(char *buf, size_t cap, double v_mps);
// <td> with a sort key and formatted text.
void rp_td_num(FILE *f, double sortkey, const char *text);
// A number of a trial by id from discover.json's trials (NaN when absent).
double rp_disc_trial_num(const rp_page *pg, const char *trial, const char *key);

#endif
