// Status names and the per-thread error message.
#include "tailbeat/status.h"

#include <stdarg.h>
#include <stdio.h>
#include <string.h>

static _Thread_local char g_msg[1024];

const char *tb_status_str(tb_status s)
{
    switch (s) {
    case TB_OK: return "ok";
    case TB_ERR_INPUT: return "input error";
    case TB_ERR_IO: return "i/o error";
    case TB_ERR_SOLVER: return "solver error";
    case TB_ERR_NOMEM: return "out of memory";
    case TB_ERR_USAGE: return "usage error";
    }
    return "unknown status";
}

tb_status tb_fail(tb_status code, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(g_msg, sizeof g_msg, fmt, ap);
    va_end(ap);
    return code;
}

const char *tb_last_error(void) { return g_msg; }

void tb_error_prefix(const char *prefix)
{
    // The message is cut to what fits after the prefix (g_msg's size).
    char tmp[sizeof g_msg];
    size_t n = strlen(prefix);
    if (n > sizeof tmp - 3) n = sizeof tmp - 3;
    memcpy(tmp, prefix, n);
    memcpy(tmp + n, ": ", 2);
    size_t rest = sizeof tmp - n - 3, m = strnlen(g_msg, rest);
    memcpy(tmp + n + 2, g_msg, m);
    tmp[n + 2 + m] = '\0';
    memcpy(g_msg, tmp, sizeof g_msg);
}

void tb_clear_error(void) { g_msg[0] = '\0'; }
