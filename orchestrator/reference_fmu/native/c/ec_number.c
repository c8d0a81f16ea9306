/* See ec_number.h. The correctly rounded conversion is the "simple decimal conversion" (Go's strconv,
 * decimal.go): the digits are kept as a decimal number (up to DIGITS of them, a flag for nonzero digits
 * dropped beyond), scaled by powers of two until in [1/2, 1), then 53 bits are taken with
 * round-half-even. 800 digits hold every halfway point between two doubles exactly (at most 767
 * significant digits), so the dropped-digit flag decides the ties that need it. A number of at most
 * 15 digits times a power of ten up to 1e22 takes the exact fast path (one IEEE operation on exact
 * operands: correctly rounded when double arithmetic is not evaluated wider, FLT_EVAL_METHOD == 0). */
#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "ec_number.h"

#define DIGITS 800
#define SLACK 32        /* room for the digits one left shift adds (at most 19) */
#define MAX_SHIFT 60    /* bits per shift: n * 10 + 9 stays below 2^64 */
#define EXPONENT_CAP 100000000L   /* beyond it nothing changes; 10 times it fits a 32-bit long */
#define DOUBLE_BIAS (-1023)
#define MANTISSA_BITS 52
#define SHOWN 40

typedef struct Decimal {
    unsigned char d[DIGITS + SLACK];   /* digit values, most significant first */
    int nd;                            /* digits in use */
    long dp;                           /* value = 0.d[0]d[1]... * 10^dp */
    int trunc;                         /* nonzero digits were dropped after d[nd - 1] */
} Decimal;

static void trim(Decimal *a) {
    while (a->nd > 0 && a->d[a->nd - 1] == 0) a->nd--;
    if (a->nd == 0) a->dp = 0;
}

/* a *= 2^k, k <= MAX_SHIFT: digits from the right, written delta places further right, then moved. */
static void left_shift(Decimal *a, unsigned k) {
    int delta = (int)(k * 30103u / 100000u) + 1;   /* >= the digits added (k log10 2, rounded up) */
    int r, w = a->nd + delta, count, i;
    uint64_t n = 0;
    for (r = a->nd - 1; r >= 0; r--) {
        uint64_t quotient;
        n += (uint64_t)a->d[r] << k;
        quotient = n / 10;
        a->d[--w] = (unsigned char)(n - 10 * quotient);
        n = quotient;
    }
    while (n > 0) {
        uint64_t quotient = n / 10;
        a->d[--w] = (unsigned char)(n - 10 * quotient);
        n = quotient;
    }
    count = a->nd + delta - w;
    memmove(a->d, a->d + w, (size_t)count);
    a->dp += delta - w;
    if (count > DIGITS) {
        for (i = DIGITS; i < count; i++)
            if (a->d[i] != 0) a->trunc = 1;
        count = DIGITS;
    }
    a->nd = count;
    trim(a);
}

/* a /= 2^k, k <= MAX_SHIFT (decimal.go's rightShift). */
static void right_shift(Decimal *a, unsigned k) {
    int r = 0, w = 0;
    uint64_t n = 0, mask = ((uint64_t)1 << k) - 1;
    for (; (n >> k) == 0; r++) {
        if (r >= a->nd) {
            if (n == 0) { a->nd = 0; return; }
            while ((n >> k) == 0) { n *= 10; r++; }
            break;
        }
        n = n * 10 + a->d[r];
    }
    a->dp -= r - 1;
    for (; r < a->nd; r++) {
        uint64_t digit = a->d[r];
        a->d[w++] = (unsigned char)(n >> k);
        n &= mask;
        n = n * 10 + digit;
    }
    while (n > 0) {
        unsigned digit = (unsigned)(n >> k);
        n &= mask;
        if (w < DIGITS) a->d[w++] = (unsigned char)digit;
        else if (digit > 0) a->trunc = 1;
        n *= 10;
    }
    a->nd = w;
    trim(a);
}

static void shift(Decimal *a, int k) {
    if (a->nd == 0) return;
    for (; k > MAX_SHIFT; k -= MAX_SHIFT) left_shift(a, MAX_SHIFT);
    for (; k < -MAX_SHIFT; k += MAX_SHIFT) right_shift(a, MAX_SHIFT);
    if (k > 0) left_shift(a, (unsigned)k);
    if (k < 0) right_shift(a, (unsigned)-k);
}

/* Chopped after nd digits, does a round up (half to even; a dropped digit makes a tie an excess)? */
static int round_up(const Decimal *a, long nd) {
    if (nd < 0 || nd >= a->nd) return 0;
    if (a->d[nd] == 5 && nd + 1 == a->nd) return a->trunc || (nd > 0 && a->d[nd - 1] % 2 == 1);
    return a->d[nd] >= 5;
}

static uint64_t rounded_integer(const Decimal *a) {
    long i;
    uint64_t n = 0;
    if (a->dp > 20) return UINT64_MAX;
    for (i = 0; i < a->dp && i < a->nd; i++) n = n * 10 + a->d[i];
    for (; i < a->dp; i++) n *= 10;
    if (round_up(a, a->dp)) n++;
    return n;
}

static double from_bits(uint64_t bits) {
    double x;
    memcpy(&x, &bits, sizeof x);
    return x;
}

/* The nearest double of a (nd > 0, -330 <= dp <= 310), decimal.go's floatBits. */
static double nearest(Decimal *a, int negative) {
    static const int POWTAB[] = {1, 3, 6, 9, 13, 16, 19, 23, 26};
    const uint64_t sign = negative ? (uint64_t)1 << 63 : 0;
    int exp = 0;
    uint64_t mantissa;
    while (a->dp > 0) {
        int n = a->dp >= 9 ? 27 : POWTAB[a->dp];
        shift(a, -n);
        exp += n;
    }
    while (a->dp < 0 || (a->dp == 0 && a->d[0] < 5)) {
        int n = -a->dp >= 9 ? 27 : POWTAB[-a->dp];
        shift(a, n);
        exp -= n;
    }
    exp--;   /* [1/2, 1) to [1, 2) */
    if (exp < DOUBLE_BIAS + 1) {   /* subnormal: move the binary point up */
        int n = DOUBLE_BIAS + 1 - exp;
        shift(a, -n);
        exp += n;
    }
    if (exp - DOUBLE_BIAS >= 0x7FF) return from_bits(sign | (uint64_t)0x7FF << MANTISSA_BITS);
    shift(a, 1 + MANTISSA_BITS);
    mantissa = rounded_integer(a);
    if (mantissa == (uint64_t)2 << MANTISSA_BITS) {   /* rounding carried into a new bit */
        mantissa >>= 1;
        exp++;
        if (exp - DOUBLE_BIAS >= 0x7FF) return from_bits(sign | (uint64_t)0x7FF << MANTISSA_BITS);
    }
    if ((mantissa & (uint64_t)1 << MANTISSA_BITS) == 0) exp = DOUBLE_BIAS;
    return from_bits(sign | (mantissa & (((uint64_t)1 << MANTISSA_BITS) - 1))
                     | (uint64_t)((exp - DOUBLE_BIAS) & 0x7FF) << MANTISSA_BITS);
}

/* The mantissa's digits into a (leading zeros skipped, trailing ones trimmed); the index after the
 * number, or 0 when the text does not hold the grammar. */
static size_t scan(const char *s, size_t n, Decimal *a, int *negative) {
    size_t i = 0;
    int seen_digit = 0, seen_dot = 0;
    long exponent = 0, exponent_sign = 1;
    a->nd = 0;
    a->dp = 0;
    a->trunc = 0;
    *negative = 0;
    if (i < n && (s[i] == '+' || s[i] == '-')) *negative = s[i++] == '-';
    for (; i < n; i++) {
        char c = s[i];
        if (c == '.' && !seen_dot) { seen_dot = 1; continue; }
        if (c < '0' || c > '9') break;
        seen_digit = 1;
        if (a->nd == 0 && c == '0') {   /* a leading zero: after the point it moves the point */
            if (seen_dot && a->dp > -EXPONENT_CAP) a->dp--;
            continue;
        }
        if (!seen_dot && a->dp < EXPONENT_CAP) a->dp++;
        if (a->nd < DIGITS) a->d[a->nd++] = (unsigned char)(c - '0');
        else if (c != '0') a->trunc = 1;
    }
    if (!seen_digit) return 0;
    if (i < n && (s[i] == 'e' || s[i] == 'E')) {
        size_t first;
        i++;
        if (i < n && (s[i] == '+' || s[i] == '-')) exponent_sign = s[i++] == '-' ? -1 : 1;
        for (first = i; i < n && s[i] >= '0' && s[i] <= '9'; i++)
            if (exponent < EXPONENT_CAP) exponent = exponent * 10 + (s[i] - '0');
        if (i == first) return 0;
    }
    if (i != n) return 0;
    a->dp += exponent_sign * exponent;
    trim(a);
    return i;
}

static double exact_power_of_ten(int e) {
    static const double POWERS[] = {1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12,
                                    1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};
    return POWERS[e];
}

int ec_read_number(const char *text, size_t length, double *out) {
    Decimal a;
    int negative, i;
    if (text == NULL || out == NULL || length == 0 || scan(text, length, &a, &negative) == 0) return -1;
    if (a.nd == 0 || a.dp < -330) { *out = negative ? -0.0 : 0.0; return 0; }
    if (a.dp > 310) { *out = negative ? -HUGE_VAL : HUGE_VAL; return 0; }
#if defined(FLT_EVAL_METHOD) && FLT_EVAL_METHOD == 0
    if (a.nd <= 15 && !a.trunc && a.dp - a.nd >= -22 && a.dp - a.nd <= 22) {
        double mantissa = 0.0;
        long e = a.dp - a.nd;
        for (i = 0; i < a.nd; i++) mantissa = mantissa * 10.0 + a.d[i];   /* exact: below 10^15 */
        mantissa = e >= 0 ? mantissa * exact_power_of_ten((int)e) : mantissa / exact_power_of_ten((int)-e);
        *out = negative ? -mantissa : mantissa;
        return 0;
    }
#else
    (void)exact_power_of_ten;
    (void)i;
#endif
    *out = nearest(&a, negative);
    return 0;
}

static int separator(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\n'; }

static int printable_token(const char *s, size_t n) {
    size_t i;
    if (n > SHOWN) return 0;
    for (i = 0; i < n; i++)
        if (s[i] < '!' || s[i] > '~') return 0;
    return 1;
}

int ec_read_table(const char *name, const char *text, double **out, size_t *count, char *msg, size_t msg_len) {
    size_t tokens = 0, i = 0, k = 0;
    double *numbers;
    *out = NULL;
    *count = 0;
    if (text == NULL) text = "";
    while (text[i] != '\0') {   /* count the entries */
        while (separator(text[i])) i++;
        if (text[i] == '\0') break;
        tokens++;
        while (text[i] != '\0' && !separator(text[i])) i++;
    }
    if (tokens == 0) return 0;
    if (tokens > SIZE_MAX / sizeof(double)) {
        snprintf(msg, msg_len, "parameter '%s': too many numbers", name);
        return -1;
    }
    numbers = (double *)malloc(tokens * sizeof(double));
    if (numbers == NULL) {
        snprintf(msg, msg_len, "parameter '%s': out of memory for %lu numbers", name, (unsigned long)tokens);
        return -1;
    }
    for (i = 0; k < tokens; k++) {
        size_t start;
        while (separator(text[i])) i++;
        for (start = i; text[i] != '\0' && !separator(text[i]); i++) continue;
        if (ec_read_number(text + start, i - start, &numbers[k]) != 0) {
            if (printable_token(text + start, i - start))
                snprintf(msg, msg_len, "parameter '%s': entry %lu '%.*s' is not a number; expected decimal "
                         "numbers with a '.' separated by spaces", name, (unsigned long)k, (int)(i - start),
                         text + start);
            else
                snprintf(msg, msg_len, "parameter '%s': entry %lu is not a number; expected decimal numbers "
                         "with a '.' separated by spaces", name, (unsigned long)k);
            free(numbers);
            return -1;
        }
    }
    *out = numbers;
    *count = tokens;
    return 0;
}

void ec_write_number(double x, char *buf, size_t n) {
    char raw[64];
    size_t i, k = 0;
    int in_separator = 0;
    if (buf == NULL || n == 0) return;
    if (isnan(x)) {
        snprintf(buf, n, "nan");
        return;
    }
    snprintf(raw, sizeof raw, "%.17g", x);
    for (i = 0; raw[i] != '\0' && k + 1 < n; i++) {   /* any locale's decimal point becomes '.' */
        char c = raw[i];
        if ((c >= '0' && c <= '9') || c == '-' || c == '+' || c == 'e' || c == 'i' || c == 'n' || c == 'f') {
            buf[k++] = c;
            in_separator = 0;
            if (c == 'e' && (raw[i + 1] == '+' || raw[i + 1] == '-')) {   /* exponent: at least 2 digits, */
                size_t digits = strlen(raw + i + 2);                       /* no more (msvcrt writes 3) */
                if (k + 1 < n) buf[k++] = raw[++i];
                while (digits > 2 && raw[i + 1] == '0') { i++; digits--; }
            }
        } else if (!in_separator) {
            buf[k++] = '.';
            in_separator = 1;
        }
    }
    buf[k] = '\0';
}
