/* See ec_json.h. Numbers are converted by strtod (correctly rounded, as Python's float()). */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "ec_json.h"
#include "eyecosim_fmi.h"

#define MAX_DEPTH 32

typedef struct Parser {
    const char *start, *p;
    char *msg;
    size_t msg_len;
    int failed;
} Parser;

/* Python's json.JSONDecodeError text: "<what>: line L column C (char N)" (N counts characters). */
static void error_at(Parser *ps, const char *what, const char *where) {
    long line = 1, column = 1, chars = 0;
    const char *q;
    if (ps->failed) return;
    for (q = ps->start; q < where && *q; q++) {
        if (((unsigned char)*q & 0xC0) == 0x80) continue;   /* a UTF-8 continuation byte */
        chars++;
        if (*q == '\n') { line++; column = 1; } else { column++; }
    }
    ec_format(ps->msg, ps->msg_len, "%s: line %ld column %ld (char %ld)", what, line, column, chars);
    ps->failed = 1;
}

static void error(Parser *ps, const char *what) { error_at(ps, what, ps->p); }

static void skip(Parser *ps) {
    while (*ps->p == ' ' || *ps->p == '\t' || *ps->p == '\n' || *ps->p == '\r') ps->p++;
}

static int parse_value(Parser *ps, EcJson *out, int depth);

static int hex4(const char *p, unsigned *value) {
    int i;
    *value = 0;
    for (i = 0; i < 4; i++) {
        char c = p[i];
        unsigned d;
        if (c >= '0' && c <= '9') d = (unsigned)(c - '0');
        else if (c >= 'a' && c <= 'f') d = (unsigned)(c - 'a' + 10);
        else if (c >= 'A' && c <= 'F') d = (unsigned)(c - 'A' + 10);
        else return -1;
        *value = *value * 16u + d;
    }
    return 0;
}

static size_t put_utf8(char *out, unsigned code) {
    if (code < 0x80) { out[0] = (char)code; return 1; }
    if (code < 0x800) { out[0] = (char)(0xC0 | (code >> 6)); out[1] = (char)(0x80 | (code & 0x3F)); return 2; }
    if (code < 0x10000) {
        out[0] = (char)(0xE0 | (code >> 12)); out[1] = (char)(0x80 | ((code >> 6) & 0x3F));
        out[2] = (char)(0x80 | (code & 0x3F)); return 3;
    }
    out[0] = (char)(0xF0 | (code >> 18)); out[1] = (char)(0x80 | ((code >> 12) & 0x3F));
    out[2] = (char)(0x80 | ((code >> 6) & 0x3F)); out[3] = (char)(0x80 | (code & 0x3F));
    return 4;
}

static char *parse_string(Parser *ps) {
    const char *p = ps->p + 1;
    size_t capacity = 0, length = 0;
    char *out;
    const char *opening;
    for (; *p && *p != '"'; p++) {   /* an upper bound of the decoded length */
        if (*p == '\\' && p[1]) p++;
        capacity++;
    }
    opening = ps->p;
    out = (char *)malloc(capacity * 4 + 1);
    if (out == NULL) { error(ps, "out of memory"); return NULL; }
    ps->p++;
    while (*ps->p != '"') {
        unsigned char c = (unsigned char)*ps->p;
        if (c == '\0') { free(out); error_at(ps, "Unterminated string starting at", opening); return NULL; }
        if (c < 0x20) { free(out); error(ps, "Invalid control character at"); return NULL; }
        if (c == '\\') {
            char e = ps->p[1];
            unsigned code;
            ps->p += 2;
            switch (e) {
            case '"': out[length++] = '"'; break;
            case '\\': out[length++] = '\\'; break;
            case '/': out[length++] = '/'; break;
            case 'b': out[length++] = '\b'; break;
            case 'f': out[length++] = '\f'; break;
            case 'n': out[length++] = '\n'; break;
            case 'r': out[length++] = '\r'; break;
            case 't': out[length++] = '\t'; break;
            case 'u':
                if (hex4(ps->p, &code) != 0) { free(out); error_at(ps, "Invalid \\uXXXX escape", ps->p - 1); return NULL; }
                ps->p += 4;
                if (code >= 0xD800 && code < 0xDC00 && ps->p[0] == '\\' && ps->p[1] == 'u') {
                    unsigned low;
                    if (hex4(ps->p + 2, &low) == 0 && low >= 0xDC00 && low < 0xE000) {
                        code = 0x10000 + ((code - 0xD800) << 10) + (low - 0xDC00);
                        ps->p += 6;
                    }
                }
                if (code == 0) code = 0xFFFD;   /* keep strings NUL-free */
                length += put_utf8(out + length, code);
                break;
            default: free(out); error_at(ps, "Invalid \\escape", ps->p - 2); return NULL;
            }
            continue;
        }
        out[length++] = (char)c;
        ps->p++;
    }
    ps->p++;
    out[length] = '\0';
    return out;
}

static int parse_number(Parser *ps, EcJson *out) {
    const char *p = ps->p;
    char *end;
    int integer = 1;
    if (*p == '-') p++;
    if (*p == '0') p++;
    else if (*p >= '1' && *p <= '9') while (*p >= '0' && *p <= '9') p++;
    else { error(ps, "Expecting value"); return -1; }
    if (*p == '.') {
        integer = 0;
        p++;
        if (!(*p >= '0' && *p <= '9')) { error(ps, "Expecting value"); return -1; }
        while (*p >= '0' && *p <= '9') p++;
    }
    if (*p == 'e' || *p == 'E') {
        integer = 0;
        p++;
        if (*p == '+' || *p == '-') p++;
        if (!(*p >= '0' && *p <= '9')) { error(ps, "Expecting value"); return -1; }
        while (*p >= '0' && *p <= '9') p++;
    }
    out->type = integer ? EC_JSON_INTEGER : EC_JSON_NUMBER;
    out->number = strtod(ps->p, &end);
    ps->p = p;
    return 0;
}

static int literal(Parser *ps, const char *word, EcJsonType type, EcJson *out) {
    size_t n = strlen(word);
    if (strncmp(ps->p, word, n) != 0) { error(ps, "Expecting value"); return -1; }
    ps->p += n;
    out->type = type;
    return 0;
}

static int grow(Parser *ps, EcJson *out, size_t *capacity, int with_keys) {
    size_t next;
    EcJson *items;
    if (out->count < *capacity) return 0;
    next = *capacity ? *capacity * 2 : 4;
    items = (EcJson *)realloc(out->items, next * sizeof *items);
    if (items == NULL) { error(ps, "out of memory"); return -1; }
    out->items = items;
    if (with_keys) {
        char **keys = (char **)realloc(out->keys, next * sizeof *keys);
        if (keys == NULL) { error(ps, "out of memory"); return -1; }
        out->keys = keys;
    }
    *capacity = next;
    return 0;
}

static int parse_array(Parser *ps, EcJson *out, int depth) {
    size_t capacity = 0;
    out->type = EC_JSON_ARRAY;
    ps->p++;
    skip(ps);
    if (*ps->p == ']') { ps->p++; return 0; }
    for (;;) {
        if (grow(ps, out, &capacity, 0) != 0) return -1;
        memset(&out->items[out->count], 0, sizeof out->items[0]);
        out->count++;
        if (parse_value(ps, &out->items[out->count - 1], depth + 1) != 0) return -1;
        skip(ps);
        if (*ps->p == ',') { ps->p++; continue; }
        if (*ps->p == ']') { ps->p++; return 0; }
        error(ps, "Expecting ',' delimiter");
        return -1;
    }
}

static int parse_object(Parser *ps, EcJson *out, int depth) {
    size_t capacity = 0;
    out->type = EC_JSON_OBJECT;
    ps->p++;
    skip(ps);
    if (*ps->p == '}') { ps->p++; return 0; }
    for (;;) {
        char *key;
        skip(ps);
        if (*ps->p != '"') { error(ps, "Expecting property name enclosed in double quotes"); return -1; }
        key = parse_string(ps);
        if (key == NULL) return -1;
        if (grow(ps, out, &capacity, 1) != 0) { free(key); return -1; }
        memset(&out->items[out->count], 0, sizeof out->items[0]);
        out->keys[out->count] = key;
        out->count++;
        skip(ps);
        if (*ps->p != ':') { error(ps, "Expecting ':' delimiter"); return -1; }
        ps->p++;
        if (parse_value(ps, &out->items[out->count - 1], depth + 1) != 0) return -1;
        skip(ps);
        if (*ps->p == ',') { ps->p++; continue; }
        if (*ps->p == '}') { ps->p++; return 0; }
        error(ps, "Expecting ',' delimiter");
        return -1;
    }
}

static int parse_value(Parser *ps, EcJson *out, int depth) {
    if (depth > MAX_DEPTH) { error(ps, "nesting too deep"); return -1; }
    skip(ps);
    switch (*ps->p) {
    case '{': return parse_object(ps, out, depth);
    case '[': return parse_array(ps, out, depth);
    case '"':
        out->type = EC_JSON_STRING;
        out->string = parse_string(ps);
        return out->string == NULL ? -1 : 0;
    case 't': return literal(ps, "true", EC_JSON_TRUE, out);
    case 'f': return literal(ps, "false", EC_JSON_FALSE, out);
    case 'n': return literal(ps, "null", EC_JSON_NULL, out);
    case 'N': /* Python's json accepts NaN, Infinity and -Infinity */
        out->number = NAN;
        return literal(ps, "NaN", EC_JSON_NUMBER, out);
    case 'I':
        out->number = INFINITY;
        return literal(ps, "Infinity", EC_JSON_NUMBER, out);
    case '-':
        if (ps->p[1] == 'I') {
            ps->p++;
            out->number = -INFINITY;
            return literal(ps, "Infinity", EC_JSON_NUMBER, out);
        }
        return parse_number(ps, out);
    default: return parse_number(ps, out);
    }
}

void ec_json_free(EcJson *value) {
    size_t i;
    if (value == NULL) return;
    for (i = 0; i < value->count; i++) {
        ec_json_free(&value->items[i]);
        if (value->keys != NULL) free(value->keys[i]);
    }
    free(value->items);
    free(value->keys);
    free(value->string);
    memset(value, 0, sizeof *value);
}

int ec_json_parse(const char *text, EcJson *out, char *msg, size_t msg_len) {
    Parser ps;
    memset(out, 0, sizeof *out);
    ps.start = ps.p = text;
    ps.msg = msg;
    ps.msg_len = msg_len;
    ps.failed = 0;
    if (parse_value(&ps, out, 0) == 0) {
        skip(&ps);
        if (*ps.p != '\0') error(&ps, "Extra data");
    }
    if (ps.failed) {
        ec_json_free(out);
        return -1;
    }
    return 0;
}

const EcJson *ec_json_get(const EcJson *object, const char *key) {
    size_t i;
    const EcJson *found = NULL;
    if (object == NULL || object->type != EC_JSON_OBJECT) return NULL;
    for (i = 0; i < object->count; i++)
        if (strcmp(object->keys[i], key) == 0) found = &object->items[i];
    return found;
}
