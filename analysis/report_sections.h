// The report's sections (report_disc.c, report_tables.c), written by the page
// (report.c) in order. They build on report_int.h only, never on each other
// or on report.c.
#ifndef TB_REPORT_SECTIONS_H
#define TB_REPORT_SECTIONS_H

#include "report_int.h"

// report_disc.c: what discovery found
void rp_findings_discovery(rp_page *pg);
void rp_section_tracks(rp_page *pg);
void rp_section_discovery(rp_page *pg);

// report_tables.c: trials, summary, comparison, identification
void rp_section_trials(rp_page *pg);
void rp_section_summary(rp_page *pg);
void rp_section_compare(rp_page *pg);
void rp_section_identify(rp_page *pg);
void rp_findings_steady(rp_page *pg);

#endif
