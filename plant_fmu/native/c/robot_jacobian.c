/* robot_jacobian.c: exact directional derivatives of the DiamondRobot model (fmi2GetDirectionalDerivative).
 *
 * Complex-step differentiation: the model's formulas (robot_dynamics.c's robot_terms, robot_torques,
 * robot_acceleration and diamond_robot.c's outputs, the same operations in the same order) evaluated
 * on x + i h dx, u + i h du with h = 1e-100. Every operation's imaginary part is then h times the
 * exact first-order derivative, up to the rounding of the operation itself: there is no difference
 * quotient (no cancellation, no step-size error), and the neglected second-order terms are of
 * relative size h^2 = 1e-200, far below one rounding. sin, cos, sqrt, acos act on the real part with
 * their derivative on the imaginary part (first order is exact for an imaginary part this small).
 * Branches (torque limits, Coulomb sign, the opening angle's clamp) follow the real part: the
 * derivative of the branch taken, as in the real model. The real evaluation (robot_derivatives)
 * runs first and refuses states where the dynamics cannot be evaluated. */
/* no FMA contraction, whatever the flags (before the includes: the headers' inline code too). GCC's
 * SLP vectorizer turns the complex products below into vfmaddsub (fused) with -mfma even under
 * fp-contract=off, so this file also switches that vectorizer off (tests/test_platforms_sources.py). */
#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#elif defined(__GNUC__)
#pragma GCC optimize("fp-contract=off")
#pragma GCC optimize("no-tree-slp-vectorize")
#elif defined(_MSC_VER)
#pragma fp_contract(off)
#endif
#include "robot_internal.h"

#include <complex.h>
#include <math.h>

typedef double complex cx;

#define STEP 1e-100

static cx cx_make(double re, double im) { return re + im * I; }
static cx cx_sin(cx z) { return cx_make(sin(creal(z)), cimag(z) * cos(creal(z))); }
static cx cx_cos(cx z) { return cx_make(cos(creal(z)), -cimag(z) * sin(creal(z))); }
static cx cx_sqrt(cx z)
{
    double s = sqrt(creal(z));
    return cx_make(s, cimag(z) / (2.0 * s));
}
static cx cx_acos(cx z) { return cx_make(acos(creal(z)), -cimag(z) / sqrt(1.0 - creal(z) * creal(z))); }

typedef struct CxTerms {
    cx m11, m12, m22, h1, h2, a1, n11, n12, n22, nh1, nh2;
} CxTerms;

typedef struct CxShared {
    cx w, dw, a1, a2, c1, c2, a1a1, a1c1, c1c1, a1a2, mixed, a1c1dw, c1c2, a1dw, c1dw;
    cx gc1, gb2, gd_phi, gd_gamma, pd2, gd2, pdgd;
} CxShared;

static void cx_parameter_set_terms(const RobotCoefficients *k, const CxShared *s, cx *out)
{
    cx w = s->w;
    cx m11 = k->m0 + w * (k->m1 + k->m2 * w);
    cx p = k->n0 + w * (k->n1 + k->n2 * w);
    cx fr = k->f0 + k->f1 * w;
    cx e = k->e0 + k->e1 * w;
    cx d11 = s->dw * (k->m1 + k->two_m2 * w);
    cx d12 = s->a2 * p + s->a1dw * (k->n1 + k->two_n2 * w) + s->c2 * fr + s->c1dw * k->f1;
    cx d22 = s->a1a2 * m11 + s->a1a1 * d11 + s->mixed * e + k->two_e1 * s->a1c1dw + k->two_hz * s->c1c2;
    out[0] = m11;
    out[1] = s->a1 * p + s->c1 * fr;
    out[2] = s->a1a1 * m11 + 2.0 * s->a1c1 * e + s->c1c1 * k->hz;
    out[3] = d11 * s->pdgd + d12 * s->gd2 - (k->kc * s->gc1 + k->kb * s->gb2 + k->kd * s->gd_phi);
    out[4] = 0.5 * (d22 * s->gd2 - d11 * s->pd2) - (s->a1 * (k->kc * s->gc1 - k->kb * s->gb2) + k->kd * s->gd_gamma);
}

/* robot_terms on complex arguments (the real model has checked the state). */
static void cx_terms(const RobotModel *m, const cx *x, CxTerms *out)
{
    CxShared s;
    cx phi = x[0], gamma = x[1], phi_dot = x[2], gamma_dot = x[3], robot[5], model[5];
    cx cg = cx_cos(gamma), sg = cx_sin(gamma), half = cx_sin(0.5 * gamma), half2 = half * half;
    cx sa_sg = m->sa * sg;
    cx cos_a = (m->cb_ca + 2.0 * m->ca * half2) / sa_sg;
    cx sin_a = cx_sqrt(1.0 - cos_a * cos_a);
    cx dcos = (m->ca_cb + 2.0 * m->cb * half2) / (sa_sg * sg);
    cx ddcos = (4.0 * m->cb * half2 * half2 - 2.0 * cg * m->ca_cb) / (sa_sg * sg * sg);
    cx one_minus_w, sin_c, sp, cp, st1, ct1, st2, ct2;
    s.a1 = -dcos / sin_a;
    s.a2 = (-ddcos - cos_a * s.a1 * s.a1) / sin_a;
    one_minus_w = (2.0 * half2 - m->k_low) / m->sasb;
    s.w = 1.0 - one_minus_w;
    sin_c = cx_sqrt(one_minus_w * (2.0 - one_minus_w));
    s.dw = -sg / m->sasb;
    s.c1 = -s.dw / sin_c;
    s.c2 = (cg * sin_c + sg * s.w * s.dw / sin_c) / (m->sasb * sin_c * sin_c);
    sp = cx_sin(phi);
    cp = cx_cos(phi);
    s.a1a1 = s.a1 * s.a1;
    s.a1c1 = s.a1 * s.c1;
    s.c1c1 = s.c1 * s.c1;
    s.a1a2 = 2.0 * s.a1 * s.a2;
    s.mixed = 2.0 * (s.a2 * s.c1 + s.a1 * s.c2);
    s.a1c1dw = s.a1c1 * s.dw;
    s.c1c2 = s.c1 * s.c2;
    s.a1dw = s.a1 * s.dw;
    s.c1dw = s.c1 * s.dw;
    st1 = sp * cos_a + cp * sin_a;
    ct1 = cp * cos_a - sp * sin_a;
    st2 = sp * cos_a - cp * sin_a;
    ct2 = cp * cos_a + sp * sin_a;
    s.gc1 = m->gy * ct1 - m->gx * st1;
    s.gb2 = m->gy * ct2 - m->gx * st2;
    s.gd_phi = sg * (m->gy * cp - m->gx * sp);
    s.gd_gamma = cg * (m->gx * cp + m->gy * sp) - m->gz * sg;
    s.pd2 = phi_dot * phi_dot;
    s.gd2 = gamma_dot * gamma_dot;
    s.pdgd = phi_dot * gamma_dot;
    cx_parameter_set_terms(&m->robot, &s, robot);
    cx_parameter_set_terms(&m->model, &s, model);
    out->m11 = robot[0], out->m12 = robot[1], out->m22 = robot[2], out->h1 = robot[3], out->h2 = robot[4];
    out->n11 = model[0], out->n12 = model[1], out->n22 = model[2], out->nh1 = model[3], out->nh2 = model[4];
    out->a1 = s.a1;
}

static cx cx_limit(cx value, int limited, double bound)
{
    if (!limited) {
        return value;
    }
    return creal(value) > bound ? cx_make(bound, 0.0) : (creal(value) < -bound ? cx_make(-bound, 0.0) : value);
}

/* robot_torques: the applied torques with the held inputs (held: complex, seeded with du). */
static void cx_torques(const RobotModel *m, const CxTerms *t, const cx *x, const cx *held, cx *tau)
{
    cx t1, t2;
    if (m->setpoint) {
        cx acc1 = m->kp1 * (held[0] - x[0]) - m->kd1 * x[2];
        cx acc2 = m->kp2 * (held[1] - x[1]) - m->kd2 * x[3];
        cx force = t->n11 * acc1 + t->n12 * acc2 + t->nh1;
        cx ratio = (t->n12 * acc1 + t->n22 * acc2 + t->nh2) / t->a1;
        t1 = 0.5 * (force + ratio);
        t2 = 0.5 * (force - ratio);
    } else {
        t1 = held[2];
        t2 = held[3];
    }
    tau[0] = cx_limit(t1, m->limit1, m->tmax1);
    tau[1] = cx_limit(t2, m->limit2, m->tmax2);
}

static double coulomb(cx rate, double f)
{
    return creal(rate) > 0.0 ? f : (creal(rate) < 0.0 ? -f : 0.0);
}

/* robot_acceleration: Xddot with the torques tau (friction applied here). */
static void cx_acceleration(const RobotModel *m, const CxTerms *t, const cx *x, const cx *tau, cx *acc)
{
    cx t1 = tau[0], t2 = tau[1], q1, q2, det;
    if (m->friction) {
        cx rate1 = x[2] + t->a1 * x[3];
        cx rate2 = x[2] - t->a1 * x[3];
        t1 -= m->b1 * rate1 + coulomb(rate1, m->f1);
        t2 -= m->b2 * rate2 + coulomb(rate2, m->f2);
    }
    q1 = t1 + t2 - t->h1;
    q2 = t->a1 * (t1 - t2) - t->h2;
    det = t->m11 * t->m22 - t->m12 * t->m12;
    acc[0] = (t->m22 * q1 - t->m12 * q2) / det;
    acc[1] = (t->m11 * q2 - t->m12 * q1) / det;
}

/* robot_outputs on complex arguments, in ROBOT_OUTPUT_* order. */
static void cx_outputs(const RobotModel *m, const cx *x, const cx *tau, cx *out)
{
    cx cos_a = (m->cb - m->ca * cx_cos(x[1])) / (m->sa * cx_sin(x[1]));
    cx opening, sg = cx_sin(x[1]);
    if (!(creal(cos_a) < 1.0 && creal(cos_a) > -1.0)) {   /* the clamp: a constant there */
        cos_a = cx_make(creal(cos_a) < 1.0 ? -1.0 : 1.0, 0.0);
        opening = cx_make(acos(creal(cos_a)), 0.0);
    } else {
        opening = cx_acos(cos_a);
    }
    out[ROBOT_OUTPUT_PHI] = x[0];
    out[ROBOT_OUTPUT_GAMMA] = x[1];
    out[ROBOT_OUTPUT_Y1] = x[0] - m->phi0;
    out[ROBOT_OUTPUT_Y2] = x[1] - m->gamma0;
    out[ROBOT_OUTPUT_PHI_DOT] = x[2];
    out[ROBOT_OUTPUT_GAMMA_DOT] = x[3];
    out[ROBOT_OUTPUT_THETA1] = x[0] + opening;
    out[ROBOT_OUTPUT_THETA2] = x[0] - opening;
    out[ROBOT_OUTPUT_TAU1] = tau[0];
    out[ROBOT_OUTPUT_TAU2] = tau[1];
    out[ROBOT_OUTPUT_TIP_X] = -m->insertion_depth * sg * cx_cos(x[0]);
    out[ROBOT_OUTPUT_TIP_Y] = -m->insertion_depth * sg * cx_sin(x[0]);
    out[ROBOT_OUTPUT_TIP_Z] = -m->insertion_depth * cx_cos(x[1]);
}

int robot_directional(RobotModel *m, const double *dx, const double *du, double *d_derivatives,
                      double *d_outputs, char *msg, size_t msg_len)
{
    double value[ROBOT_N_STATES];
    cx x[ROBOT_N_STATES], held[4], tau[2], acc[2], out[ROBOT_N_OUTPUTS];
    CxTerms t;
    int code, k;
    if (dx == NULL || du == NULL || d_derivatives == NULL || d_outputs == NULL) {
        return robot_derivatives(m, NULL, msg, msg_len);   /* the NULL-pointer message */
    }
    code = robot_derivatives(m, value, msg, msg_len);    /* the real model accepts the state */
    if (code != ROBOT_OK) {
        return code;
    }
    x[0] = cx_make(m->phi, STEP * dx[0]);
    x[1] = cx_make(m->gamma, STEP * dx[1]);
    x[2] = cx_make(m->phi_dot, STEP * dx[2]);
    x[3] = cx_make(m->gamma_dot, STEP * dx[3]);
    held[0] = cx_make(m->held[0], STEP * du[ROBOT_INPUT_U1]);
    held[1] = cx_make(m->held[1], STEP * du[ROBOT_INPUT_U2]);
    held[2] = cx_make(m->held[2], STEP * du[ROBOT_INPUT_TAU_CMD1]);
    held[3] = cx_make(m->held[3], STEP * du[ROBOT_INPUT_TAU_CMD2]);
    cx_terms(m, x, &t);
    cx_torques(m, &t, x, held, tau);
    cx_acceleration(m, &t, x, tau, acc);
    cx_outputs(m, x, tau, out);
    d_derivatives[0] = dx[2];
    d_derivatives[1] = dx[3];
    d_derivatives[2] = cimag(acc[0]) / STEP;
    d_derivatives[3] = cimag(acc[1]) / STEP;
    for (k = 0; k < ROBOT_N_OUTPUTS; k++) {
        d_outputs[k] = cimag(out[k]) / STEP;
    }
    return ROBOT_OK;
}
