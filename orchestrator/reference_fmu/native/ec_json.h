/* A small JSON reader (RFC 8259 values into a malloc'ed tree), C99, libc only: enough for the
 * Reference FMU's signal parameter {"kind": ..., "params": {...}}. Depth and size are bounded. */
#ifndef EC_JSON_H
#define EC_JSON_H

#include <stddef.h>

typedef enum { EC_JSON_NULL, EC_JSON_FALSE, EC_JSON_TRUE, EC_JSON_NUMBER, EC_JSON_INTEGER, EC_JSON_STRING,
               EC_JSON_ARRAY, EC_JSON_OBJECT } EcJsonType;

typedef struct EcJson {
    EcJsonType type;
    double number;            /* NUMBER and INTEGER (an integer literal, as Python's json gives int) */
    char *string;             /* STRING (NUL-terminated UTF-8) */
    size_t count;             /* ARRAY / OBJECT entries */
    struct EcJson *items;     /* ARRAY items / OBJECT values */
    char **keys;              /* OBJECT keys */
} EcJson;

/* Parse text; 0 and *out on success, else -1 with a message ("... at char N"). */
int ec_json_parse(const char *text, EcJson *out, char *msg, size_t msg_len);
void ec_json_free(EcJson *value);
/* The value of key in an object (the last one if repeated, as Python's json), or NULL. */
const EcJson *ec_json_get(const EcJson *object, const char *key);

#endif
