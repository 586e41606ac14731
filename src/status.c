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
    char tmp[sizeof g_msg];
    snprintf(tmp, sizeof tmp, "%s: %s", prefix, g_msg);
    memcpy(g_msg, tmp, sizeof g_msg);
}

void tb_clear_error(void) { g_msg[0] = '\0'; }
