// INI reader shared by the robot file and the calibration (see ini.h).
#include "ini.h"

#include <errno.h>
#include <stdlib.h>
#include <string.h>
#include <sys/types.h>

#include "csv.h"

tb_status tb_ini_open(tb_ini *ini, const char *path, const char *const *sections)
{
    memset(ini, 0, sizeof *ini);
    ini->path = path;
    ini->sections = sections;
    tb_status st;
    ini->f = tb_text_open(path, &st);
    return ini->f ? TB_OK : st;
}

void tb_ini_close(tb_ini *ini)
{
    free(ini->line);
    if (ini->f) fclose(ini->f);
    ini->line = NULL;
    ini->f = NULL;
}

// A [section] header: one of the known sections, nothing after the ']'.
static tb_status header(tb_ini *ini, char *s)
{
    char *e = strchr(s, ']');
    if (!e || tb_trim(e + 1)[0] != '\0')
        return tb_fail(TB_ERR_INPUT, "%s:%d: malformed section header '%s'", ini->path, ini->lineno, s);
    *e = '\0';
    char *name = tb_trim(s + 1);
    char known[256] = "";
    bool ok = false;
    for (const char *const *k = ini->sections; *k; k++) {
        ok |= strcmp(*k, name) == 0;
        size_t len = strlen(known);
        snprintf(known + len, sizeof known - len, "%s%s", len ? ", " : "", *k);
    }
    if (!ok) return tb_fail(TB_ERR_INPUT, "%s:%d: unknown section [%s] (known: %s)", ini->path, ini->lineno, name, known);
    snprintf(ini->section, sizeof ini->section, "%s", name);
    return TB_OK;
}

// A key given twice (two sections of the same name, an edited copy) would
// silently mean the last one: refuse it.
static tb_status once(tb_ini *ini, const char *key)
{
    char full[sizeof ini->seen[0].name];
    snprintf(full, sizeof full, "%s.%s", ini->section, key);
    // A list of items (a model file's terms and laws), one per line.
    const size_t len = strlen(full);
    for (const char *r = ini->repeatable; r && *r;) {
        const char *e = strchr(r, ' ');
        const size_t n = e ? (size_t)(e - r) : strlen(r);
        if (n == len && strncmp(r, full, n) == 0) {
            ini->nkeys++;
            return TB_OK;
        }
        r = e ? e + 1 : r + n;
    }
    for (int i = 0; i < ini->nkeys && i < TB_INI_MAX_SEEN; i++)
        if (strcmp(ini->seen[i].name, full) == 0)
            return tb_fail(TB_ERR_INPUT, "%s:%d: [%s] %s given twice (first on line %d)", ini->path, ini->lineno, ini->section,
                           key, ini->seen[i].line);
    if (ini->nkeys < TB_INI_MAX_SEEN) {
        snprintf(ini->seen[ini->nkeys].name, sizeof ini->seen[ini->nkeys].name, "%s", full);
        ini->seen[ini->nkeys].line = ini->lineno;
    }
    ini->nkeys++;
    return TB_OK;
}

tb_status tb_ini_next(tb_ini *ini, char **key, char **val, bool *more)
{
    *more = false;
    ssize_t len;
    while ((len = getline(&ini->line, &ini->cap, ini->f)) != -1) {
        ini->lineno++;
        char *line = ini->line;
        if ((size_t)len != strlen(line)) return tb_fail(TB_ERR_INPUT, "%s:%d: NUL byte: not a text file", ini->path, ini->lineno);
        char *c = strpbrk(line, ";#");
        if (c) *c = '\0';
        char *s = tb_trim(line);
        if (*s == '\0') continue;
        tb_status st;
        if (*s == '[') {
            if ((st = header(ini, s))) return st;
            continue;
        }
        char *eq = strchr(s, '=');
        if (!eq) return tb_fail(TB_ERR_INPUT, "%s:%d: expected 'key = value', got '%s'", ini->path, ini->lineno, s);
        *eq = '\0';
        *key = tb_trim(s);
        *val = tb_trim(eq + 1);
        if (!ini->section[0]) return tb_fail(TB_ERR_INPUT, "%s:%d: key '%s' before any [section]", ini->path, ini->lineno, *key);
        if ((st = once(ini, *key))) return st;
        *more = true;
        return TB_OK;
    }
    if (ferror(ini->f)) return tb_fail(TB_ERR_IO, "%s: read error: %s", ini->path, strerror(errno));
    return TB_OK;
}
