/* Small dense linear algebra and the matrix exponential, mirroring controller_fmu/runtime/linalg.py
 * operation by operation (same summation order, same pivoting, same Pade degrees and squarings), so
 * the exact ZOH of a controller is the Python runtime's to the last bits (with -ffp-contract=off).
 * Matrices are row-major n x n arrays; the caller provides the workspace (no malloc). */
#ifndef EC_LINALG_H
#define EC_LINALG_H

#include <stddef.h>

/* Workspace for ec_expm of matrices up to EC_LINALG_MAX x EC_LINALG_MAX (set by the includer). */
#ifndef EC_LINALG_MAX
#error "define EC_LINALG_MAX (largest matrix order) before including ec_linalg.h"
#endif
#define EC_LINALG_MATS 14

typedef struct EcExpmWork {
    double m[EC_LINALG_MATS][EC_LINALG_MAX * EC_LINALG_MAX];
    double solve[EC_LINALG_MAX * 2 * EC_LINALG_MAX];
    double vec[2][EC_LINALG_MAX];
    double scale[EC_LINALG_MAX];
} EcExpmWork;

/* out = exp(a) for a square n x n matrix (n <= EC_LINALG_MAX); 0 on success, else -1 with the
 * Python runtime's LinalgError text in msg. out must not alias a. */
int ec_expm(const double *a, int n, double *out, EcExpmWork *w, char *msg, size_t msg_len);

#endif
