/* See ec_linalg.h. Each function names the Python function of controller_fmu/runtime/linalg.py it
 * mirrors; comments mark where the order of operations matters. */
#include <math.h>
#include <string.h>

#include "ec_channels.h" /* EC_LINALG_MAX, then ec_linalg.h */
#include "eyecosim_fmi.h"

#define AT(a, n, i, j) ((a)[(size_t)(i) * (size_t)(n) + (size_t)(j)])

static void identity(double *out, int n) {
    int i;
    memset(out, 0, sizeof(double) * (size_t)n * (size_t)n);
    for (i = 0; i < n; i++) AT(out, n, i, i) = 1.0;
}

/* matmul: each entry is 0 + sum of products, left to right (Python's sum of floats). */
static void matmul(const double *a, const double *b, double *out, int n) {
    int i, j, k;
    for (i = 0; i < n; i++)
        for (j = 0; j < n; j++) {
            double s = 0.0;
            for (k = 0; k < n; k++) s += AT(a, n, i, k) * AT(b, n, k, j);
            AT(out, n, i, j) = s;
        }
}

static void matscale(const double *a, double factor, double *out, int n) {
    size_t k, count = (size_t)n * (size_t)n;
    for (k = 0; k < count; k++) out[k] = factor * a[k];
}

static double norm1(const double *a, int n) {
    int i, j;
    double best = 0.0;
    if (n == 0) return 0.0;
    for (j = 0; j < n; j++) {
        double s = 0.0;
        for (i = 0; i < n; i++) s += fabs(AT(a, n, i, j));
        if (j == 0 || s > best) best = s;
    }
    return best;
}

/* _combine: out = sum of coefficient * matrix, accumulated term by term from zero. */
static void combine(double *out, int n, int terms, const double *coefficients, const double *const *mats) {
    size_t k, count = (size_t)n * (size_t)n;
    int t;
    for (k = 0; k < count; k++) out[k] = 0.0;
    for (t = 0; t < terms; t++)
        for (k = 0; k < count; k++) out[k] += coefficients[t] * mats[t][k];
}

/* solve: X with A X = B (n x n each), Gaussian elimination with partial pivoting. */
static int solve(const double *a, const double *b, double *x, int n, double *work, char *msg, size_t msg_len) {
    int col, r, j, i, k, m = n, width = 2 * n;
    for (i = 0; i < n; i++) {
        for (j = 0; j < n; j++) work[i * width + j] = AT(a, n, i, j);
        for (j = 0; j < m; j++) work[i * width + n + j] = AT(b, n, i, j);
    }
    for (col = 0; col < n; col++) {
        int pivot_row = col;
        double pivot;
        for (r = col + 1; r < n; r++)   /* max() keeps the first of equal maxima */
            if (fabs(work[r * width + col]) > fabs(work[pivot_row * width + col])) pivot_row = r;
        pivot = work[pivot_row * width + col];
        if (pivot == 0) {
            ec_format(msg, msg_len, "solve: matrix is singular (no nonzero pivot in column %d)", col);
            return -1;
        }
        if (pivot_row != col)
            for (j = 0; j < width; j++) {
                double t = work[col * width + j];
                work[col * width + j] = work[pivot_row * width + j];
                work[pivot_row * width + j] = t;
            }
        for (r = col + 1; r < n; r++) {
            double factor = work[r * width + col] / pivot;
            if (factor != 0)
                for (j = col; j < n + m; j++) work[r * width + j] -= factor * work[col * width + j];
        }
    }
    for (j = 0; j < m; j++)
        for (i = n - 1; i >= 0; i--) {
            double acc = work[i * width + n + j];
            for (k = i + 1; k < n; k++) acc -= work[i * width + k] * AT(x, n, k, j);
            AT(x, n, i, j) = acc / work[i * width + i];
        }
    return 0;
}

static const double PADE3[] = {120.0, 60.0, 12.0, 1.0};
static const double PADE5[] = {30240.0, 15120.0, 3360.0, 420.0, 30.0, 1.0};
static const double PADE7[] = {17297280.0, 8648640.0, 1995840.0, 277200.0, 25200.0, 1512.0, 56.0, 1.0};
static const double PADE9[] = {17643225600.0, 8821612800.0, 2075673600.0, 302702400.0, 30270240.0,
                               2162160.0, 110880.0, 3960.0, 90.0, 1.0};
static const double PADE13[] = {64764752532480000.0, 32382376266240000.0, 7771770303897600.0,
                                1187353796428800.0, 129060195264000.0, 10559470521600.0, 670442572800.0,
                                33522128640.0, 1323241920.0, 40840800.0, 960960.0, 16380.0, 182.0, 1.0};
static const double THETA3 = 1.495585217958292e-2, THETA5 = 2.539398330063230e-1,
                    THETA7 = 9.504178996162932e-1, THETA9 = 2.097847961257068e0;
static const double THETA13_2009 = 4.25;
static const double ELL3 = 100800.0, ELL5 = 10059033600.0, ELL7 = 4487938430976000.0,
                    ELL9 = 5914384781877411840000.0, ELL13 = 113250775606021113483283660800000000.0;

static const double *pade(int degree) {
    switch (degree) {
    case 3: return PADE3;
    case 5: return PADE5;
    case 7: return PADE7;
    case 9: return PADE9;
    default: return PADE13;
    }
}

static double ell_reciprocal(int degree) {
    switch (degree) {
    case 3: return ELL3;
    case 5: return ELL5;
    case 7: return ELL7;
    case 9: return ELL9;
    default: return ELL13;
    }
}

/* _pade_solve: r_m(a) = (V - U)^-1 (V + U). even[k] = a^(2k) (k = 0: identity). */
static int pade_solve(const double *a, int n, int degree, const double *const *even, double *out,
                      EcExpmWork *w, char *msg, size_t msg_len) {
    const double *b = pade(degree);
    double *u = w->m[8], *v = w->m[9], *t1 = w->m[10], *t2 = w->m[11];
    size_t k, count = (size_t)n * (size_t)n;
    if (degree == 13) {
        const double *eye = even[0], *a2 = even[1], *a4 = even[2], *a6 = even[3];
        {
            const double c[] = {b[13], b[11], b[9]};
            const double *mats[] = {a6, a4, a2};
            combine(t1, n, 3, c, mats);
            matmul(a6, t1, t2, n); /* u_inner */
        }
        {
            const double c[] = {1.0, b[7], b[5], b[3], b[1]};
            const double *mats[] = {t2, a6, a4, a2, eye};
            combine(t1, n, 5, c, mats);
            matmul(a, t1, u, n);
        }
        {
            const double c[] = {b[12], b[10], b[8]};
            const double *mats[] = {a6, a4, a2};
            combine(t1, n, 3, c, mats);
            matmul(a6, t1, t2, n); /* v_inner */
        }
        {
            const double c[] = {1.0, b[6], b[4], b[2], b[0]};
            const double *mats[] = {t2, a6, a4, a2, eye};
            combine(v, n, 5, c, mats);
        }
    } else {
        double cu[7], cv[7];
        const double *mats[7];
        int terms = degree / 2 + 1, j;
        for (j = 0; j < terms; j++) {
            cu[j] = b[2 * j + 1];
            cv[j] = b[2 * j];
            mats[j] = even[j];
        }
        combine(t1, n, terms, cu, mats);
        matmul(a, t1, u, n);
        combine(v, n, terms, cv, mats);
    }
    for (k = 0; k < count; k++) {
        t1[k] = v[k] + -1.0 * u[k]; /* matadd(v, u, -1.0) */
        t2[k] = v[k] + 1.0 * u[k];  /* matadd(v, u) */
    }
    return solve(t1, t2, out, n, w->solve, msg, msg_len);
}

/* _onenorm_abs_power: || |a|^power ||_1 by propagating a row of ones. */
static double onenorm_abs_power(const double *a, int n, int power, EcExpmWork *w) {
    double *row = w->vec[0], *next = w->vec[1], best;
    int i, j, p;
    for (i = 0; i < n; i++) row[i] = 1.0;
    for (p = 0; p < power; p++) {
        for (j = 0; j < n; j++) {
            double s = 0.0;
            for (i = 0; i < n; i++) s += row[i] * fabs(AT(a, n, i, j));
            next[j] = s;
        }
        for (j = 0; j < n; j++) row[j] = next[j];
    }
    best = row[0];
    for (j = 1; j < n; j++)
        if (row[j] > best) best = row[j];
    return best;
}

static int ell(const double *a, int n, int degree, double norm_a, EcExpmWork *w) {
    double abs_power_norm = onenorm_abs_power(a, n, 2 * degree + 1, w), alpha, value;
    if (abs_power_norm == 0.0 || norm_a == 0.0) return 0;
    alpha = abs_power_norm / (norm_a * ell_reciprocal(degree));
    value = ceil(log2(alpha / ldexp(1.0, -53)) / (2 * degree));
    if (!(value > 0)) return 0;
    return value > 4000.0 ? 4000 : (int)value;
}

/* _balance: D^-1 A D with D powers of two (LAPACK gebal's scaling, no permutations). */
static void balance(const double *a, int n, double *out, double *scale) {
    int i, j, converged = 0;
    memcpy(out, a, sizeof(double) * (size_t)n * (size_t)n);
    for (i = 0; i < n; i++) scale[i] = 1.0;
    while (!converged) {
        converged = 1;
        for (i = 0; i < n; i++) {
            double col = 0.0, row = 0.0, total, factor = 1.0;
            for (j = 0; j < n; j++)
                if (j != i) col += fabs(AT(out, n, j, i));
            for (j = 0; j < n; j++)
                if (j != i) row += fabs(AT(out, n, i, j));
            if (col == 0.0 || row == 0.0) continue;
            total = col + row;
            while (col < row / 2.0) {
                factor *= 2.0;
                col *= 4.0;
            }
            while (col > row * 2.0) {
                factor /= 2.0;
                col /= 4.0;
            }
            if ((col + row) / factor < 0.95 * total) {
                converged = 0;
                scale[i] *= factor;
                for (j = 0; j < n; j++) AT(out, n, i, j) = AT(out, n, i, j) / factor;
                for (j = 0; j < n; j++) AT(out, n, j, i) *= factor;
            }
        }
    }
}

static double exp_divided_difference(double lam_1, double lam_2) {
    double hi = lam_1 >= lam_2 ? lam_1 : lam_2, lo = lam_1 >= lam_2 ? lam_2 : lam_1, gap = hi - lo;
    if (gap == 0.0) return exp(hi);
    return exp(hi) * (-expm1(-gap) / gap);
}

static void correct_triangular(double *mat, const double *t, int n, int level) {
    double factor = ldexp(1.0, -level);
    int j;
    for (j = 0; j < n; j++) AT(mat, n, j, j) = exp(factor * AT(t, n, j, j));
    for (j = 0; j < n - 1; j++)
        AT(mat, n, j, j + 1) = factor * AT(t, n, j, j + 1) *
                               exp_divided_difference(factor * AT(t, n, j, j), factor * AT(t, n, j + 1, j + 1));
}

static int is_upper_triangular(const double *a, int n) {
    int i, j;
    for (i = 0; i < n; i++)
        for (j = 0; j < i; j++)
            if (AT(a, n, i, j) != 0.0) return 0;
    return 1;
}

static double root_norm(const double *a, int n, int power) { return pow(norm1(a, n), 1.0 / power); }

/* _expm_unbalanced, into out. Uses w->m[0..13] except m[12], m[13] (the caller's). */
static int expm_unbalanced(const double *mat, int n, double *out, EcExpmWork *w, char *msg, size_t msg_len) {
    double *eye = w->m[0], *a2 = w->m[1], *a4 = w->m[2], *a6 = w->m[3], *a8 = w->m[4], *t = w->m[5];
    double *result = w->m[6], *sq = w->m[7];
    double norm_a = norm1(mat, n), d4, d6, d8, d10, eta_1, eta_3, eta_5, scale;
    int squarings, level;
    static const int low[] = {3, 5}, mid[] = {7, 9};
    int k;
    matmul(mat, mat, a2, n);
    matmul(a2, a2, a4, n);
    matmul(a4, a2, a6, n);
    identity(eye, n);
    d4 = root_norm(a4, n, 4);
    d6 = root_norm(a6, n, 6);
    eta_1 = d4 > d6 ? d4 : d6;
    for (k = 0; k < 2; k++) {
        double theta = low[k] == 3 ? THETA3 : THETA5;
        if (eta_1 < theta && ell(mat, n, low[k], norm_a, w) == 0) {
            const double *even[] = {eye, a2, a4};
            return pade_solve(mat, n, low[k], even, out, w, msg, msg_len);
        }
    }
    matmul(a4, a4, a8, n);
    d8 = root_norm(a8, n, 8);
    eta_3 = d6 > d8 ? d6 : d8;
    for (k = 0; k < 2; k++) {
        double theta = mid[k] == 7 ? THETA7 : THETA9;
        if (eta_3 < theta && ell(mat, n, mid[k], norm_a, w) == 0) {
            const double *even[] = {eye, a2, a4, a6, a8};
            return pade_solve(mat, n, mid[k], even, out, w, msg, msg_len);
        }
    }
    matmul(a4, a6, t, n);
    d10 = root_norm(t, n, 10);
    {
        double m810 = d8 > d10 ? d8 : d10;
        eta_5 = eta_3 < m810 ? eta_3 : m810;
    }
    if (eta_5 == 0) {
        squarings = 0;
    } else {
        double s = ceil(log2(eta_5 / THETA13_2009));
        squarings = s > 0 ? (s > 2000.0 ? 2000 : (int)s) : 0;
    }
    matscale(mat, ldexp(1.0, -squarings), t, n);
    squarings += ell(t, n, 13, norm_a * ldexp(1.0, -squarings), w);
    scale = ldexp(1.0, -squarings);
    {
        /* scaled powers: a * s, a2 * s^2, a4 * s^4, a6 * s^6 (Python: scale ** k) */
        double *sa = t, *sa2 = w->m[12], *sa4 = w->m[13], *sa6 = sq;
        const double *even[4];
        int status;
        matscale(mat, scale, sa, n);
        matscale(a2, pow(scale, 2.0), sa2, n);
        matscale(a4, pow(scale, 4.0), sa4, n);
        matscale(a6, pow(scale, 6.0), sa6, n);
        even[0] = eye; even[1] = sa2; even[2] = sa4; even[3] = sa6;
        status = pade_solve(sa, n, 13, even, result, w, msg, msg_len);
        if (status != 0) return status;
    }
    if (is_upper_triangular(mat, n)) {
        correct_triangular(result, mat, n, squarings);
        for (level = squarings - 1; level >= 0; level--) {
            matmul(result, result, sq, n);
            memcpy(result, sq, sizeof(double) * (size_t)n * (size_t)n);
            correct_triangular(result, mat, n, level);
        }
    } else {
        for (level = 0; level < squarings; level++) {
            matmul(result, result, sq, n);
            memcpy(result, sq, sizeof(double) * (size_t)n * (size_t)n);
        }
    }
    memcpy(out, result, sizeof(double) * (size_t)n * (size_t)n);
    return 0;
}

int ec_expm(const double *a, int n, double *out, EcExpmWork *w, char *msg, size_t msg_len) {
    int i, j, diagonal = 1;
    double *balanced = w->m[12], *unbalanced_out = w->m[13];
    if (n < 0 || n > EC_LINALG_MAX) {
        ec_format(msg, msg_len, "expm: matrix is %dx%d; expected at most %d", n, n, EC_LINALG_MAX);
        return -1;
    }
    for (i = 0; i < n; i++)
        for (j = 0; j < n; j++) {
            double x = AT(a, n, i, j);
            if (!isfinite(x)) {
                char text[40];
                ec_format_number(x, text, sizeof text);
                ec_format(msg, msg_len, "expm: entry [%d][%d] is %s; expected a finite number", i, j, text);
                return -1;
            }
            if (i != j && x != 0.0) diagonal = 0;
        }
    if (diagonal) {
        for (i = 0; i < n; i++)
            for (j = 0; j < n; j++) AT(out, n, i, j) = i == j ? exp(AT(a, n, i, i)) : 0.0;
        return 0;
    }
    balance(a, n, balanced, w->scale);
    if (norm1(balanced, n) < 0.5 * norm1(a, n)) {
        /* exp(D^-1 A D) = D^-1 exp(A) D exactly (powers of two). m[12] is reused by
         * expm_unbalanced: copy the balanced matrix into out first. */
        int status;
        memcpy(out, balanced, sizeof(double) * (size_t)n * (size_t)n);
        status = expm_unbalanced(out, n, unbalanced_out, w, msg, msg_len);
        if (status != 0) return status;
        for (i = 0; i < n; i++)
            for (j = 0; j < n; j++) AT(out, n, i, j) = AT(unbalanced_out, n, i, j) * w->scale[i] / w->scale[j];
        return 0;
    }
    return expm_unbalanced(a, n, out, w, msg, msg_len);
}
