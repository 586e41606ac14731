// The HTML report of a batch output directory: one self-contained page that
// adapts to the campaign. It leads with what was learned (discovery and the
// fitted model; the paper's comparison when the trials turn steadily), says
// in one sentence why a section has nothing to show, and ends with the trials.
// Pipeline: load the inputs (each may be missing: the page says which and
// what makes it), read the design, write the sections.
#include "tailbeat/report.h"

#include <math.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

#include "csv.h"
#include "outfile.h"
#include "report_sections.h"
#include "tailbeat/fmt.h"

tb_report_opts tb_report_opts_default(void)
{
    tb_report_opts o;
    memset(&o, 0, sizeof o);
    o.compare = tb_compare_opts_default();
    o.identify = true;
    return o;
}

// --- loading ---------------------------------------------------------------------

__attribute__((format(printf, 2, 3))) static void note_missing(rp_page *pg, const char *fmt, ...)
{
    if (pg->nmissing == RP_MAX_MISSING) return;
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(pg->missing[pg->nmissing++], sizeof pg->missing[0], fmt, ap);
    va_end(ap);
}

// The output directory escaped for the missing-file notes (they hold markup).
static const char *outdir_html(const rp_page *pg, char *buf, size_t cap)
{
    size_t n = 0;
    for (const char *p = pg->outdir; *p && n + 7 < cap; p++) {
        const char *e = *p == '<' ? "&lt;" : *p == '>' ? "&gt;" : *p == '&' ? "&amp;" : *p == '"' ? "&quot;" : NULL;
        if (e) { memcpy(buf + n, e, strlen(e)); n += strlen(e); }
        else buf[n++] = *p;
    }
    buf[n] = '\0';
    return buf;
}

static const char *const TRIAL_COLS[RT_NCOL] = {
    "trial", "group", "kind", "bias_deg", "amp_deg", "freq_hz", "status", "message", "radius_m", "radius_se_m", "period_s",
    "period_se_s", "revolutions", "speed_mps", "warning", "steady", "straight", "traj", "overlay", "duration_s"};

static tb_status load_trials(rp_page *pg)
{
    char path[4300];
    snprintf(path, sizeof path, "%s/trials.csv", pg->outdir);
    tb_csv c;
    if (tb_csv_open(&c, path)) {
        tb_clear_error();
        char od[700];
        outdir_html(pg, od, sizeof od);
        note_missing(pg, "%s/trials.csv (the per-trial table, written by <code>tailbeat batch MANIFEST -o %s</code>)", od, od);
        return TB_OK;
    }
    int col[RT_NCOL], cap = 0;
    for (int k = 0; k < RT_NCOL; k++) col[k] = tb_csv_col(&c, TRIAL_COLS[k]);
    bool eof = false;
    tb_status st = TB_OK;
    while (st == TB_OK && (st = tb_csv_next(&c, &eof)) == TB_OK && !eof) {
        if (pg->tr.n == cap) {
            cap = cap ? 2 * cap : 64;
            char **nc = realloc(pg->tr.cell, (size_t)cap * RT_NCOL * sizeof *nc);
            if (!nc) { st = tb_fail(TB_ERR_NOMEM, "report: out of memory"); break; }
            pg->tr.cell = nc;
        }
        for (int k = 0; k < RT_NCOL; k++)
            pg->tr.cell[(size_t)pg->tr.n * RT_NCOL + k] = strdup(col[k] >= 0 ? tb_csv_str(&c, col[k]) : "");
        pg->tr.n++;
    }
    tb_csv_close(&c);
    pg->have_trials = true;
    return st;
}

static void free_trials(rp_trials *t)
{
    for (size_t i = 0; i < (size_t)t->n * RT_NCOL; i++) free(t->cell[i]);
    free(t->cell);
}

// Summary and the comparison with the paper's variants (not fatal: a
// comparison that cannot be made is said on the page).
static tb_status load_summary_compare(rp_page *pg)
{
    char path[4300], cdir[4300];
    snprintf(path, sizeof path, "%s/summary.csv", pg->outdir);
    struct stat sb;
    if (stat(path, &sb) != 0) {
        char od[700];
        outdir_html(pg, od, sizeof od);
        note_missing(pg, "%s/summary.csv (the per-pattern summary, written by <code>tailbeat batch MANIFEST -o %s</code>)", od, od);
        snprintf(pg->cmp_err, sizeof pg->cmp_err, "there is no measured summary (summary.csv)");
        return TB_OK;
    }
    tb_status st = tb_summary_read_ex(path, true, &pg->s);
    if (st) return st; // a summary that is there but broken is an error, not a guess
    pg->have_summary = true;
    if (pg->s.n == 0) {
        snprintf(pg->cmp_err, sizeof pg->cmp_err, "the measured summary %.900s has no rows (no trial succeeded)", path);
        return TB_OK;
    }
    tb_forward_set fs = {0, NULL, NULL};
    tb_status cs = tb_forward_set_add_batch(&fs, pg->outdir, true);
    if (cs == TB_OK) cs = tb_compare_run(&pg->s, fs.in, fs.n, &pg->o->compare, &pg->c);
    pg->have_c = cs == TB_OK;
    snprintf(cdir, sizeof cdir, "%s/compare", pg->outdir);
    if (cs == TB_OK) cs = tb_compare_save(&pg->c, cdir);
    if (cs) snprintf(pg->cmp_err, sizeof pg->cmp_err, "%s", tb_last_error());
    tb_clear_error();
    tb_forward_set_free(&fs);
    return TB_OK;
}

static void load_discovery(rp_page *pg)
{
    char path[4400];
    snprintf(path, sizeof path, "%s/discover/discover.json", pg->outdir);
    char *js = rp_slurp(path, NULL);
    if (!js) {
        char od[700];
        outdir_html(pg, od, sizeof od);
        note_missing(pg, "%s/discover/discover.json (what the model gets wrong, written by <code>tailbeat discover "
                         "MANIFEST --json --plot %s/discover -o %s/discover/discover.json</code>)", od, od, od);
        snprintf(pg->disc_err, sizeof pg->disc_err, "discovery was not run on this batch");
        return;
    }
    char err[256];
    if (tb_jv_parse(js, &pg->disc, err, sizeof err) != 0 || pg->disc.type != TB_JV_OBJ)
        snprintf(pg->disc_err, sizeof pg->disc_err, "%.300s: %.200s: not shown", path, err[0] ? err : "not a JSON object");
    else pg->have_disc = true;
    free(js);
}

// Distinct values of one column (up to a few), and their range.
static int distinct(const rp_page *pg, int col, double range[2])
{
    double seen[64];
    int n = 0;
    range[0] = INFINITY;
    range[1] = -INFINITY;
    for (int i = 0; i < pg->tr.n; i++) {
        double v = rp_cell_num(pg, i, col);
        if (!isfinite(v)) continue;
        range[0] = fmin(range[0], v);
        range[1] = fmax(range[1], v);
        int k = 0;
        while (k < n && seen[k] != v) k++;
        if (k == n && n < 64) seen[n++] = v;
    }
    return n;
}

static void read_design(rp_page *pg)
{
    rp_design *d = &pg->d;
    d->nbias = distinct(pg, RT_BIAS, d->bias);
    d->namp = distinct(pg, RT_AMP, d->amp);
    d->nfreq = distinct(pg, RT_FREQ, d->freq);
    d->max_rev = NAN;
    for (int i = 0; i < pg->tr.n; i++) {
        double r = rp_cell_num(pg, i, RT_REV);
        if (isfinite(r) && !(r <= d->max_rev)) d->max_rev = r;
        if (rp_cell_num(pg, i, RT_STEADY) == 1) d->nsteady++;
        int k = 0;
        while (k < i && strcmp(rp_cell(pg, k, RT_GROUP), rp_cell(pg, i, RT_GROUP)) != 0) k++;
        d->ngroups += k == i;
    }
}

// --- page ------------------------------------------------------------------------

static void range_text(char *buf, size_t cap, const char *what, const char *whats, int n, const double r[2], const char *unit)
{
    char a[48], b[48];
    rp_setting(a, sizeof a, r[0]);
    rp_setting(b, sizeof b, r[1]);
    if (n <= 0) snprintf(buf, cap, "%s unknown", what);
    else if (n == 1) snprintf(buf, cap, "one %s (%s%s)", what, a, unit);
    else snprintf(buf, cap, "%d %s from %s to %s%s", n, whats, a, b, unit);
}

// The campaign in one paragraph: size, what varies, whether it turns.
static void campaign_sentence(rp_page *pg)
{
    FILE *f = pg->f;
    const rp_design *d = &pg->d;
    if (!pg->have_trials) return;
    char b[160], a[160], q[160], rev[48];
    range_text(b, sizeof b, "bias", "biases", d->nbias, d->bias, "&deg;");
    range_text(a, sizeof a, "amplitude", "amplitudes", d->namp, d->amp, "&deg;");
    range_text(q, sizeof q, "frequency", "frequencies", d->nfreq, d->freq, " Hz");
    fprintf(f, "<p>The campaign: %d trial%s in %d pattern%s; %s, %s, %s.", pg->tr.n, pg->tr.n == 1 ? "" : "s", d->ngroups,
            d->ngroups == 1 ? "" : "s", b, a, q);
    if (d->nsteady == 0 && isfinite(d->max_rev))
        fprintf(f, " No trial completes a turn (at most %s revolutions), so no steady radius or period (Sec 3.2) can be "
                   "measured: what is learned comes from fitting whole tracks.", tb_fmt_value(rev, sizeof rev, d->max_rev, 2, NULL));
    else if (d->nsteady > 0)
        fprintf(f, " %d trial%s turn%s steadily (radius and period measured).", d->nsteady, d->nsteady == 1 ? "" : "s",
                d->nsteady == 1 ? "s" : "");
    fputs("</p>\n", f);
}

static void missing_box(rp_page *pg)
{
    if (!pg->nmissing) return;
    fputs("<div class=\"missing\"><p>This directory lacks:</p><ul>", pg->f);
    // the texts hold markup (<code>) and escaped paths (outdir_html)
    for (int k = 0; k < pg->nmissing; k++) fprintf(pg->f, "<li>%s</li>", pg->missing[k]);
    fputs("</ul><p>The sections that need them say so; the rest is shown.</p></div>\n", pg->f);
}

static const char CSS[] =
    "body{font-family:sans-serif;margin:1.5em;color:#222;max-width:1200px}"
    "h2{margin-top:1.6em;border-bottom:1px solid #ddd}"
    "table{border-collapse:collapse;margin:0.6em 0;font-size:13px}"
    "td,th{border:1px solid #ccc;padding:2px 6px;text-align:right;vertical-align:middle}"
    "td.t,th.t{text-align:left}td{white-space:nowrap}th{background:#f0f0f0}th.s{cursor:pointer}"
    "tr.bad{background:#fde8e8}tr.best{background:#e8f6e8}"
    ".warn{color:#a05a00}.muted{color:#888}td.msg{text-align:left;white-space:normal;max-width:360px;font-size:12px}"
    "figure{display:inline-block;margin:4px;vertical-align:top}figure svg{max-width:100%;height:auto}"
    "figure.fig{width:560px}figure.fig svg{width:100%;height:auto}"
    "figure.track{width:560px}figure.track svg{width:100%;height:auto}"
    "figure.th{margin:0;display:block;width:150px}.th svg{display:block}"
    ".missing{border:1px solid #e0b0b0;background:#fff6f6;padding:0 1em}"
    ".lead{font-size:15px}.note{color:#555;font-size:13px}"
    "pre{background:#f6f6f6;padding:8px;white-space:pre-wrap;word-break:break-word}"
    ".wide{max-width:100%;overflow-x:auto}";

// Click a header to sort; a select filters the rows by group. Without script
// the tables read in full.
static const char SCRIPT[] =
    "<script>(function(){"
    "document.querySelectorAll('table.sortable').forEach(function(t){"
    "var hs=t.querySelectorAll('th');"
    "hs.forEach(function(h,i){h.className+=' s';h.title='sort';h.addEventListener('click',function(){"
    "var b=t.tBodies[0],rs=Array.prototype.slice.call(b.rows),d=h.dataset.d==='1'?-1:1;h.dataset.d=d===1?'1':'0';"
    "rs.sort(function(x,y){var a=x.cells[i],c=y.cells[i];if(!a||!c)return 0;"
    "var p=a.dataset.v,q=c.dataset.v;if(p!==undefined&&q!==undefined){"
    "if(p==='')return 1;if(q==='')return -1;return d*(parseFloat(p)-parseFloat(q));}"
    "return d*a.textContent.localeCompare(c.textContent);});"
    "rs.forEach(function(r){b.appendChild(r);});});});"
    "var g={};t.querySelectorAll('tr[data-group]').forEach(function(r){g[r.dataset.group]=1;});"
    "var ks=Object.keys(g).sort();if(ks.length<2)return;"
    "var s=document.createElement('select');s.add(new Option('every group',''));"
    "ks.forEach(function(k){s.add(new Option(k,k));});"
    "s.addEventListener('change',function(){t.querySelectorAll('tr[data-group]').forEach(function(r){"
    "r.style.display=!s.value||r.dataset.group===s.value?'':'none';});});"
    "var l=document.createElement('label');l.textContent='show ';l.appendChild(s);t.parentNode.insertBefore(l,t);"
    "});})();</script>\n";

static void page_head(rp_page *pg)
{
    FILE *f = pg->f;
    char title[4400];
    snprintf(title, sizeof title, "tailbeat report: %s", pg->outdir);
    const char *t = pg->o->title ? pg->o->title : title;
    fputs("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
          "<meta name=\"viewport\" content=\"width=device-width\"><title>", f);
    rp_esc(f, t);
    fprintf(f, "</title><style>%s</style></head><body>\n<h1>", CSS);
    rp_esc(f, t);
    fputs("</h1>\n<p class=\"note\">Made by tailbeat from the batch output in <code>", f);
    rp_esc(f, pg->outdir);
    fputs("</code>", f);
    if (pg->o->timestamp) {
        char when[64];
        time_t now = time(NULL);
        strftime(when, sizeof when, "%Y-%m-%d %H:%M UTC", gmtime(&now));
        fprintf(f, " on %s", when);
    }
    fputs(". Data labelled <code># synthetic: true</code> is simulated, not measured.</p>\n", f);
}

static void write_page(rp_page *pg)
{
    FILE *f = pg->f;
    page_head(pg);
    missing_box(pg);
    fputs("<h2 id=\"findings\">Findings</h2>\n<div class=\"lead\">", f);
    campaign_sentence(pg);
    rp_findings_discovery(pg);
    rp_findings_steady(pg);
    fputs("</div>\n", f);
    rp_section_tracks(pg);
    fputs("<h2>What the model gets wrong (discovery)</h2>\n", f);
    rp_section_discovery(pg);
    fputs("<h2>Model against experiment</h2>\n", f);
    rp_section_compare(pg);
    fputs("<h2>Identified parameters</h2>\n", f);
    rp_section_identify(pg);
    fputs("<h2>Measured summary</h2>\n", f);
    rp_section_summary(pg);
    fputs("<h2>Trials</h2>\n", f);
    rp_section_trials(pg);
    char path[4300];
    snprintf(path, sizeof path, "%s/errors.txt", pg->outdir);
    char *errs = rp_slurp(path, NULL);
    if (errs && errs[0]) {
        fputs("<h2>Skipped rows and failed trials</h2><pre>", f);
        rp_esc(f, errs);
        fputs("</pre>\n", f);
    }
    free(errs);
    fputs(SCRIPT, f);
    fputs("</body></html>\n", f);
}

tb_status tb_report_write(const char *outdir, const char *html, const tb_report_opts *opts)
{
    tb_report_opts def = tb_report_opts_default();
    rp_page pg;
    memset(&pg, 0, sizeof pg);
    pg.o = opts ? opts : &def;
    pg.outdir = outdir;
    char hdir[4300];
    pg.c.best = -1;
    char path[4300];
    struct stat sb;
    if (stat(outdir, &sb) != 0 || !S_ISDIR(sb.st_mode)) return tb_fail(TB_ERR_INPUT, "%s: not a directory", outdir);
    if (!html) { snprintf(path, sizeof path, "%s/report.html", outdir); html = path; }
    snprintf(hdir, sizeof hdir, "%s", html);
    char *slash = strrchr(hdir, '/');
    if (slash) *slash = '\0';
    else snprintf(hdir, sizeof hdir, ".");
    if (!hdir[0]) snprintf(hdir, sizeof hdir, "/");
    pg.html_dir = hdir;
    tb_status st = load_trials(&pg);
    if (st == TB_OK) st = load_summary_compare(&pg);
    if (st == TB_OK) load_discovery(&pg);
    if (st == TB_OK && !pg.have_trials && !pg.have_summary && !pg.have_disc)
        st = tb_fail(TB_ERR_INPUT, "%s: nothing to report: no trials.csv or summary.csv (written by tailbeat batch) and no "
                                   "discover/discover.json (written by tailbeat discover)", outdir);
    if (st == TB_OK) read_design(&pg);
    tb_outfile of;
    if (st == TB_OK) st = tb_out_open(&of, html);
    if (st == TB_OK) {
        pg.f = of.f;
        write_page(&pg);
        st = tb_out_commit(&of);
    }
    if (pg.have_c) tb_compare_free(&pg.c);
    tb_summary_free(&pg.s);
    tb_jv_free(&pg.disc);
    free_trials(&pg.tr);
    return st;
}
