// Numbers for a reader: precision from the standard error, units, powers of
// ten as "× 10⁻⁴" (fmt.h).
#include "tailbeat/fmt.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

static const char DASH[] = "\xe2\x80\x93"; // en dash: a value that is not a number

// Decimal exponent of |v| (v != 0, finite).
static int exponent10(double v)
{
    int e = (int)floor(log10(fabs(v)));
    // log10 of 999.9999999 may round up to 3: check against the power itself
    if (fabs(v) < pow(10, e)) e--;
    else if (fabs(v) >= pow(10, e + 1)) e++;
    return e;
}

// v rounded to the decimal place 10^place, written without exponent.
static void fixed(char *buf, size_t cap, double v, int place)
{
    // the nudge makes a decimal tie (9.655 stored as 9.65499..) round as written
    double q = pow(10, place), r = round(v / q * (1 + 1e-12)) * q;
    if (r == 0) r = 0; // no "-0"
    snprintf(buf, cap, "%.*f", place < 0 ? -place : 0, r);
}

// " × 10⁻⁴" for exponent e (UTF-8 superscripts).
static void power10(char *buf, size_t cap, int e)
{
    static const char *const SUP[10] = {"\xe2\x81\xb0", "\xc2\xb9", "\xc2\xb2", "\xc2\xb3", "\xe2\x81\xb4",
                                        "\xe2\x81\xb5", "\xe2\x81\xb6", "\xe2\x81\xb7", "\xe2\x81\xb8", "\xe2\x81\xb9"};
    char digits[16];
    snprintf(digits, sizeof digits, "%d", e < 0 ? -e : e);
    snprintf(buf, cap, " \xc3\x97 10%s", e < 0 ? "\xe2\x81\xbb" : "");
    for (const char *d = digits; *d; d++) strncat(buf, SUP[*d - '0'], cap - strlen(buf) - 1);
}

static void with_unit(char *buf, size_t cap, const char *num, const char *unit)
{
    if (unit && unit[0]) snprintf(buf, cap, "%s %s", num, unit);
    else snprintf(buf, cap, "%s", num);
}

static int needs_power(double a)
{
    return a != 0 && (a < 1e-2 || a >= 1e5);
}

const char *tb_fmt_value(char *buf, size_t cap, double value, int sig, const char *unit)
{
    if (!cap) return buf;
    if (!isfinite(value)) { with_unit(buf, cap, DASH, NULL); return buf; }
    if (sig < 1 || sig > 4) sig = 3;
    char num[64], pw[48] = "";
    if (value == 0) snprintf(num, sizeof num, "0");
    else {
        int e = exponent10(value);
        if (needs_power(fabs(value))) {
            fixed(num, sizeof num, value / pow(10, e), 1 - sig);
            power10(pw, sizeof pw, e);
            strncat(num, pw, sizeof num - strlen(num) - 1);
        } else {
            fixed(num, sizeof num, value, e - sig + 1);
        }
    }
    with_unit(buf, cap, num, unit);
    return buf;
}

const char *tb_fmt_value_se(char *buf, size_t cap, double value, double se, const char *unit)
{
    if (!cap) return buf;
    if (!isfinite(value)) { with_unit(buf, cap, DASH, NULL); return buf; }
    if (!isfinite(se) || !(se > 0)) return tb_fmt_value(buf, cap, value, 3, unit);
    // two significant digits of the SE, one when two would give the value more than 4; the value to the same place
    int place = exponent10(se) - 1;
    if (round(se / pow(10, place) * (1 + 1e-12)) >= 100) place++; // 0.00999 is 0.010, not 0.0100
    if (value != 0 && exponent10(value) - place + 1 > 4) place++;
    int splace = place;
    double a = fmax(fabs(value), se);
    char v[64], s[64], num[256];
    if (needs_power(a)) {
        int ea = exponent10(a);
        double sc = pow(10, ea);
        fixed(v, sizeof v, value / sc, place - ea);
        fixed(s, sizeof s, se / sc, splace - ea);
        char pw[48];
        power10(pw, sizeof pw, ea);
        snprintf(num, sizeof num, "(%s \xc2\xb1 %s)%s", v, s, pw);
    } else {
        fixed(v, sizeof v, value, place);
        fixed(s, sizeof s, se, splace);
        snprintf(num, sizeof num, "%s \xc2\xb1 %s", v, s);
    }
    with_unit(buf, cap, num, unit);
    return buf;
}

const char *tb_fmt_length(char *buf, size_t cap, double value_m, double se_m)
{
    int mm = !isfinite(value_m) || fabs(value_m) < 1;
    double k = mm ? 1000 : 1;
    return tb_fmt_value_se(buf, cap, value_m * k, se_m * k, mm ? "mm" : "m");
}

const char *tb_fmt_pct(char *buf, size_t cap, double pct)
{
    if (!cap) return buf;
    if (!isfinite(pct)) snprintf(buf, cap, "%s", DASH);
    else if (fabs(pct) >= 9.95) snprintf(buf, cap, "%+.0f %%", pct);
    else if (fabs(pct) < 0.05) snprintf(buf, cap, "0 %%");
    else snprintf(buf, cap, "%+.1f %%", pct);
    return buf;
}
