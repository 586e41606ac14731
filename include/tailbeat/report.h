/// \file report.h
/// A self-contained HTML report of a batch output directory (interface of
/// `tailbeat report`): the trials with a thumbnail of each track (the
/// tracker's overlay image when there is one, else the path drawn as SVG),
/// the measured summary, the comparator's figures and error tables, and the
/// identified coefficients. Inline SVG and data: URIs only; no external
/// resources, no scripts.
#ifndef TAILBEAT_REPORT_H
#define TAILBEAT_REPORT_H

#include <stdbool.h>

#include "tailbeat/compare.h"

#ifdef __cplusplus
extern "C" {
#endif

/// Options; start from tb_report_opts_default().
typedef struct tb_report_opts {
    tb_compare_opts compare;  ///< comparator settings (robot, variants)
    bool identify;            ///< also run the paper's identification (Secs 3.2, 4.1, 4.2) (default true)
    const char *title;        ///< page title (default "tailbeat report: OUTDIR")
} tb_report_opts;

tb_report_opts tb_report_opts_default(void);

/// Writes the report for `outdir` (which holds summary.csv and trials.csv
/// from tailbeat batch) to `html` (NULL: OUTDIR/report.html). Writes the
/// comparator's files to OUTDIR/compare/ on the way.
tb_status tb_report_write(const char *outdir, const char *html, const tb_report_opts *o);

#ifdef __cplusplus
}
#endif
#endif
