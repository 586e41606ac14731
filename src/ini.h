// Reader of the INI files (the robot, a calibration), private to the library:
// one `key = value` at a time, with the comments (; #) stripped, [section]
// headers checked against the known sections, a key before any section or
// given twice refused, and every message naming the file and the line.
// What a key means and which values it takes is the caller's.
#ifndef TB_INI_H
#define TB_INI_H

#include <stdbool.h>
#include <stddef.h>
#include <stdio.h>

#include "tailbeat/status.h"

enum { TB_INI_MAX_SEEN = 64 };

typedef struct tb_ini {
    const char *path;
    const char *const *sections; // the known sections, NULL-terminated
    FILE *f;
    char *line;
    size_t cap;
    int lineno;                  // lines read so far: the line of the last key (for messages)
    char section[64];            // the current section
    int nkeys;                   // keys read so far
    const char *repeatable;      // "section.key ..." (space-separated) that may be given more than once (NULL: none), set after open
    struct { char name[160]; int line; } seen[TB_INI_MAX_SEEN]; // "section.key" and its line
} tb_ini;

// Opens `path` (a text file); `sections` must outlive the reader.
tb_status tb_ini_open(tb_ini *ini, const char *path, const char *const *sections);
// The next key and value of ini->section (trimmed; valid until the next
// call). *more is false at the end of the file.
tb_status tb_ini_next(tb_ini *ini, char **key, char **val, bool *more);
void tb_ini_close(tb_ini *ini);

#endif
