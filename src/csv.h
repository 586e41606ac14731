// CSV reader shared by every tailbeat file format (private to the library).
// Comma separated, one header line, `# key: value` metadata lines before the
// header, empty fields or "nan" for missing values. Every error names the file
// and the line.
#ifndef TB_CSV_H
#define TB_CSV_H

#include <stdbool.h>
#include <stddef.h>
#include <stdio.h>

#include "tailbeat/status.h"

#define TB_CSV_MAX_COLS 64
#define TB_CSV_MAX_META 48

typedef struct tb_csv {
    const char *path;     // borrowed, for messages
    FILE *f;
    int line;             // current line number (1-based)
    char *buf;            // current line
    size_t bufcap;
    int ncol;
    char *names[TB_CSV_MAX_COLS];
    int nmeta;
    char *meta_key[TB_CSV_MAX_META];
    char *meta_val[TB_CSV_MAX_META];
    int nfield;
    char *field[TB_CSV_MAX_COLS]; // point into buf, valid until the next row
    char sep;             // ',' (default) or 0 for whitespace-separated
} tb_csv;

// Opens `path` and reads metadata and the header line.
tb_status tb_csv_open(tb_csv *c, const char *path);
// Opens a whitespace-separated numeric file with no header and `ncol` columns.
tb_status tb_csv_open_ws(tb_csv *c, const char *path, int ncol);
void tb_csv_close(tb_csv *c);
// Index of a column, or -1.
int tb_csv_col(const tb_csv *c, const char *name);
// Reads the next data row; *eof is set at end of file. Blank lines are skipped.
// A row with a different number of fields from the header is an error.
tb_status tb_csv_next(tb_csv *c, bool *eof);
// Field `col` of the current row as a number. Empty or "nan" gives NaN, which
// is an error unless `allow_missing`. Text that is not a number is an error.
tb_status tb_csv_num(const tb_csv *c, int col, bool allow_missing, double *out);
// Field `col` as a string (empty when absent).
const char *tb_csv_str(const tb_csv *c, int col);
// A metadata value, or NULL.
const char *tb_csv_meta(const tb_csv *c, const char *key);

// Opens a text file for reading: a directory is an error, a leading UTF-8
// byte order mark is skipped. NULL with *st set (and the message) on failure.
FILE *tb_text_open(const char *path, tb_status *st);

// Trims leading and trailing white space in place; returns the new start.
char *tb_trim(char *s);

// Parses a whole string as a finite decimal number or "nan" (any case);
// returns false otherwise: hexadecimal, "inf", overflow, trailing text.
// Leading/trailing blanks are allowed. Every reader and option uses it.
bool tb_parse_double(const char *s, double *out);
// Why tb_parse_double() refused `s`, as " (hexadecimal is not accepted...)" to
// append to a message, or "" when the text is simply not a number.
const char *tb_number_note(const char *s);

#endif
