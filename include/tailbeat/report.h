/// \file report.h
/// A self-contained HTML report of a batch output directory (interface of
/// `tailbeat report`). It adapts to the campaign: first what was learned (the
/// discovery result and its held-out gain, the extension steps, the fitted
/// base model with standard errors; the paper's comparison and
/// identification when the trials turn steadily), then the track fits, the
/// discovery details, the comparison, the summary and the trials (thumbnail
/// of each track, orbit warnings beside the radius). A section with nothing
/// to show is one sentence that says why. Numbers are formatted for a reader
/// (fmt.h); JSON and CSV files keep full precision. Inline SVG and a few
/// lines of inline script (sorting and filtering; the page reads in full
/// without it); the one thing not inside the page is the tracker's overlay
/// frame of each trial, linked from its thumbnail (relative to the page).
/// The same inputs give the same bytes (no timestamp unless asked for).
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
    bool timestamp;           ///< say when the page was made (default false: the same inputs give the same bytes)
} tb_report_opts;

tb_report_opts tb_report_opts_default(void);

/// Writes the report for `outdir` (summary.csv and trials.csv from tailbeat
/// batch, discover/discover.json and its plots from tailbeat discover) to
/// `html` (NULL: OUTDIR/report.html). A missing input is named on the page
/// with the command that makes it; TB_ERR_INPUT only when there is nothing
/// to report (none of them) or a file that is there cannot be read. Writes
/// the comparator's files to OUTDIR/compare/ on the way.
tb_status tb_report_write(const char *outdir, const char *html, const tb_report_opts *o);

#ifdef __cplusplus
}
#endif
#endif
