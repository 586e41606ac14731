// Small SVG plotter for the figures tailbeat writes (private): line, marker
// and error-bar series on linear axes with ticks, labels and a legend.
#ifndef TB_PLOT_H
#define TB_PLOT_H

#include <stddef.h>
#include <stdio.h>

#include "tailbeat/status.h"

#define TB_PLOT_MAX_SERIES 16

typedef enum { TB_PLOT_LINE, TB_PLOT_POINTS, TB_PLOT_ERRBAR } tb_plot_kind;

typedef struct tb_plot_series {
    tb_plot_kind kind;
    const double *x, *y, *yerr; // borrowed until tb_plot_save(); yerr for ERRBAR
    size_t n;
    const char *label;          // legend text (NULL: not in the legend)
    const char *color;          // CSS colour ("#1f77b4")
    int dashed;
} tb_plot_series;

typedef struct tb_plot {
    const char *title, *xlabel, *ylabel;
    int width, height;          // pixels
    int equal_aspect;           // same scale on both axes (trajectories)
    int max_ticks;              // most ticks per axis (0: 6); thumbnails use 3
    int font_px;                // tick and label font size (0: 12)
    int nseries;
    tb_plot_series s[TB_PLOT_MAX_SERIES];
} tb_plot;

tb_plot tb_plot_default(void);
// Adds a series; returns its index or -1 when full.
int tb_plot_add(tb_plot *p, tb_plot_kind kind, const double *x, const double *y, size_t n,
                const char *label, const char *color);
// Ticks are "nice" (1, 2 or 5 times a power of ten), at most max_ticks per
// axis, and spaced so that their labels never overlap; the margins follow
// the labels' widths. The output depends only on the plot's content (the clip
// path's id is a hash of it), so the same plot gives the same bytes.
// Writes a stand-alone SVG document to `path` (atomically).
tb_status tb_plot_save(const tb_plot *p, const char *path);
// Writes the SVG element to an open stream (for embedding in HTML).
void tb_plot_write(const tb_plot *p, FILE *f);
// Writes `n` plots stacked top to bottom as one SVG document (atomically).
tb_status tb_plot_save_stack(const tb_plot *const *p, int n, const char *path);

#endif
