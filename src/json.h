// Minimal streaming JSON writer (private). Non-finite numbers are written as
// null, strings are escaped. Keys are ignored inside arrays (pass NULL).
#ifndef TB_JSON_H
#define TB_JSON_H

#include <stdbool.h>
#include <stdio.h>

#define TB_JSON_MAX_DEPTH 32

typedef struct tb_json {
    FILE *f;
    int depth;
    bool first[TB_JSON_MAX_DEPTH];
    bool pretty;
} tb_json;

void tb_json_init(tb_json *j, FILE *f, bool pretty);
void tb_json_obj(tb_json *j, const char *key);   // begins an object
void tb_json_arr(tb_json *j, const char *key);   // begins an array
void tb_json_end(tb_json *j, char close);        // '}' or ']'
void tb_json_num(tb_json *j, const char *key, double v);
void tb_json_int(tb_json *j, const char *key, long v);
void tb_json_bool(tb_json *j, const char *key, bool v);
void tb_json_str(tb_json *j, const char *key, const char *s);
void tb_json_null(tb_json *j, const char *key);
// Ends the document with a newline.
void tb_json_finish(tb_json *j);

#endif
