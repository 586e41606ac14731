// A small JSON reader (private): parses a whole document into a tree of
// values, for reading tailbeat's own JSON outputs back (the report reads
// discover's result). Numbers are doubles; strings are unescaped UTF-8
// (\uXXXX outside ASCII is written as UTF-8).
#ifndef TB_JSONV_H
#define TB_JSONV_H

#include <stdbool.h>
#include <stddef.h>

typedef enum { TB_JV_NULL, TB_JV_BOOL, TB_JV_NUM, TB_JV_STR, TB_JV_ARR, TB_JV_OBJ } tb_jv_type;

typedef struct tb_jv {
    tb_jv_type type;
    bool b;
    double num;
    char *str;            // TB_JV_STR
    int n;                // items of an array or object
    char **keys;          // object keys (n of them)
    struct tb_jv *items;  // array items or object values
} tb_jv;

// Parses `text`; on error returns -1 and writes "line L: what" into err.
int tb_jv_parse(const char *text, tb_jv *out, char *err, size_t errcap);
void tb_jv_free(tb_jv *v);
// Member of an object (NULL when v is not an object or has no such key).
const tb_jv *tb_jv_get(const tb_jv *v, const char *key);
// The number, or NaN when v is NULL or not a number.
double tb_jv_num(const tb_jv *v);
// The string, or NULL when v is NULL or not a string.
const char *tb_jv_str(const tb_jv *v);
// true for a JSON true, false otherwise.
bool tb_jv_true(const tb_jv *v);

#endif
