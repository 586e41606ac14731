// The helper the stages of tb_orbit_fit() share (orbit_state.h).
#include "orbit_state.h"

#include <stdarg.h>
#include <stdio.h>
#include <string.h>

void orbit_warn(tb_orbit *r, const char *fmt, ...)
{
    size_t len = strlen(r->warning);
    if (len + 3 >= sizeof r->warning) return;
    if (len) { strcpy(r->warning + len, "; "); len += 2; }
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(r->warning + len, sizeof r->warning - len, fmt, ap);
    va_end(ap);
}
