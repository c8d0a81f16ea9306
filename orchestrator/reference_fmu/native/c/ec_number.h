/* Numbers as text, independent of the C library's locale (C99, libc and libm only).
 *
 * ec_read_number reads one number of the grammar of orchestrator/reference_fmu/tables.py,
 *   [+-]? (digits [. digits?] | . digits) ([eE] [+-]? digits)?   (ASCII; nothing before or after)
 * correctly rounded to the nearest double (ties to even), as Python's float() reads it: an overflow
 * is +-inf, an underflow +-0. It never calls strtod, so a host that set a comma-decimal locale
 * (setlocale(LC_ALL, "de_DE.UTF-8")) still reads 0.5 as 0.5.
 * ec_read_table reads a table parameter (numbers separated by space, tab, CR or LF).
 * ec_write_number writes %.17g with '.' as the decimal point whatever the locale ("nan" for any NaN). */
#ifndef EC_NUMBER_H
#define EC_NUMBER_H

#include <stddef.h>

/* 0 and *out if text[0..length) is a number of the grammar, else -1 (*out untouched). */
int ec_read_number(const char *text, size_t length, double *out);

/* The numbers of the table parameter `name` into *out (malloc'ed, NULL if none) and *count; 0 on
 * success, else -1 with tables.py's message in msg. */
int ec_read_table(const char *name, const char *text, double **out, size_t *count, char *msg, size_t msg_len);

/* x as "%.17g" in the C locale, NUL-terminated in buf[n]. */
void ec_write_number(double x, char *buf, size_t n);

#endif
