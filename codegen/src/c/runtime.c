/* The runtime the controller calls, file-local: the angle helpers, the extrapolation of decided
 * references (paper eq. (30)), the checks of gains, parameters and integral action, and the
 * integrators (paper eq. (37)). Each function does, operation for operation, what the Rust
 * runtime's function of the same name does, so the C and Rust controllers agree to rounding. */

/* `x^n` by repeated squaring (the order of the Rust runtime's `powi`). */
static inline labc_real labc_powi(labc_real x, int n) {
    const bool recip = n < 0;
    labc_real r = LABC_LIT(1.0);
    unsigned int m = recip ? (unsigned int)(-(n + 1)) + 1u : (unsigned int)n;
    for (;;) {
        if (m & 1u) {
            r *= x;
        }
        m /= 2u;
        if (m == 0u) {
            break;
        }
        x *= x;
    }
    return recip ? LABC_LIT(1.0) / r : r;
}

/* asinh and atanh by the formulas of Rust's standard library (through log1p and hypot), so
 * that the C and the Rust controllers agree to the bit where <math.h>'s own would differ by an
 * ulp. */
static inline labc_real labc_asinh(labc_real x) {
    const labc_real ax = LABC_M(fabs)(x);
    const labc_real ix = LABC_LIT(1.0) / ax;
    return LABC_M(copysign)(LABC_M(log1p)(ax + ax / (LABC_M(hypot)(LABC_LIT(1.0), ix) + ix)), x);
}

static inline labc_real labc_atanh(labc_real x) {
    return LABC_LIT(0.5) * LABC_M(log1p)((LABC_LIT(2.0) * x) / (LABC_LIT(1.0) - x));
}

/* Records the decided value of a successful step. */
static inline void labc_history_push(labc_history *h, labc_real value) {
    h->values[1] = h->values[0];
    h->values[0] = value;
    h->known = h->known < 2u ? (unsigned char)(h->known + 1u) : 2u;
}

/* An angle wrapped into [-pi, pi); one already in range is returned unchanged. */
static inline labc_real labc_wrap_pi(labc_real a) {
    if (a >= -LABC_PI && a < LABC_PI) {
        return a;
    } else {
        const labc_real w = a - LABC_TAU * LABC_M(floor)((a + LABC_PI) / LABC_TAU);
        if (w >= LABC_PI) {
            return w - LABC_TAU;
        } else if (w < -LABC_PI) {
            return w + LABC_TAU;
        }
        return w;
    }
}

/* The representative of `angle` (mod 2 pi) nearest to `near`. */
static inline labc_real labc_unwrap_near(labc_real angle, labc_real near) {
    const labc_real d = angle - near;
    if (d >= -LABC_PI && d < LABC_PI) {
        return angle;
    }
    return near + labc_wrap_pi(d);
}

/* The last decision held where the angle is undetermined: the previous reference (the last of
 * `h`) on the branch nearest the measured angle, else the measured angle. */
static inline labc_real labc_held(labc_real measured, const labc_history *h) {
    return h->known > 0u ? labc_unwrap_near(h->values[0], measured) : measured;
}

/* The angle q of the polar pair s cos q = p1, s sin q = p2 (paper eq. (27)), on the branch
 * nearest `measured`; held while (p1, p2) is numerically zero. */
static inline labc_real labc_polar_angle(labc_real p1, labc_real p2, labc_real measured,
                                         const labc_history *h) {
    const labc_real tiny = LABC_LIT(1e-12);
    if (p1 * p1 + p2 * p2 > tiny * tiny) {
        return labc_unwrap_near(LABC_M(atan2)(p2, p1), measured);
    }
    return labc_held(measured, h);
}

/* The angle and the forward magnitude s >= 0 of a rotation with a known offset w:
 * s cos q - w sin q = p1, s sin q + w cos q = p2 (s = 0 when |p| < |w|, the least-squares
 * best); the magnitude goes to `*magnitude`. */
static inline labc_real labc_rotation_offset(labc_real p1, labc_real p2, labc_real w,
                                             labc_real measured, const labc_history *h,
                                             labc_real *magnitude) {
    const labc_real tiny = LABC_LIT(1e-12);
    const labc_real r2 = p1 * p1 + p2 * p2;
    const labc_real w2 = w * w;
    labc_real s;
    if (r2 <= tiny * tiny && w2 <= tiny * tiny) {
        *magnitude = LABC_LIT(0.0);
        return labc_held(measured, h);
    }
    s = r2 > w2 ? LABC_M(sqrt)(r2 - w2) : LABC_LIT(0.0);
    *magnitude = s;
    return labc_unwrap_near(LABC_M(atan2)(p2, p1) - LABC_M(atan2)(w, s), measured);
}

/* The heading at the end of the arc from the robot to the chord (p1, p2) (paper eqs. (41),
 * (43)): measured + 2 alpha, alpha in (-pi/2, pi/2]; held while the chord is numerically zero. */
static inline labc_real labc_chord_angle(labc_real p1, labc_real p2, labc_real measured,
                                         const labc_history *h) {
    const labc_real tiny = LABC_LIT(1e-12);
    labc_real alpha;
    if (p1 * p1 + p2 * p2 <= tiny * tiny) {
        return labc_held(measured, h);
    }
    alpha = labc_wrap_pi(LABC_M(atan2)(p2, p1) - measured);
    if (alpha > LABC_FRAC_PI_2) {
        alpha -= LABC_PI;
    } else if (alpha <= -LABC_FRAC_PI_2) {
        alpha += LABC_PI;
    }
    return measured + LABC_LIT(2.0) * alpha;
}

/* The speed along the chord (p1, p2) of an arc that turns by 2 phi from heading theta (paper
 * eq. (44) where it is well-conditioned, else the arc-consistent form); false when the turn
 * leaves no chord. */
static inline bool labc_chord_speed(labc_real p1, labc_real p2, labc_real theta, labc_real phi,
                                    labc_real *speed) {
    const labc_real sin_t = LABC_M(sin)(theta);
    const labc_real cos_t = LABC_M(cos)(theta);
    const labc_real den = p2 * cos_t - p1 * sin_t;
    const labc_real n2 = p1 * p1 + p2 * p2;
    const labc_real min = LABC_CHORD_SIN_MIN;
    labc_real ratio;
    if (den * den >= min * min * n2 && den != LABC_LIT(0.0)) {
        *speed = phi * n2 / den;
        return true;
    }
    if (LABC_M(fabs)(phi) < LABC_LIT(1e-4)) {
        const labc_real q = phi * phi;
        ratio = LABC_LIT(1.0) + q / LABC_LIT(6.0) + LABC_LIT(7.0) * q * q / LABC_LIT(360.0);
    } else {
        const labc_real s = LABC_M(sin)(phi);
        if (LABC_M(fabs)(s) < LABC_LIT(1e-9)) {
            return false;
        }
        ratio = phi / s;
    }
    *speed = (p1 * LABC_M(cos)(theta + phi) + p2 * LABC_M(sin)(theta + phi)) * ratio;
    return true;
}

/* The functions a controller inverts (`a h(s) + d = b`). */
enum labc_inverse {
    LABC_INV_TAN,
    LABC_INV_ATAN,
    LABC_INV_SIN,
    LABC_INV_ASIN,
    LABC_INV_EXP,
    LABC_INV_LN,
    LABC_INV_SINH,
    LABC_INV_TANH,
    LABC_INV_ODD_POWER
};

/* The real odd root sign(y) |y|^(1/n). */
static inline labc_real labc_odd_root(labc_real y, int n) {
    return LABC_M(copysign)(LABC_LIT(1.0), y) *
           LABC_M(pow)(LABC_M(fabs)(y), LABC_LIT(1.0) / (labc_real)n);
}

/* h^-1(y) into `*out`, false when y is outside the range of h or the result is not finite;
 * `has_measured`/`measured` pick the branch of tan's inverse. */
static inline bool labc_invert(enum labc_inverse h, int n, labc_real y, bool has_measured,
                               labc_real measured, labc_real *out) {
    labc_real v;
    switch (h) {
    case LABC_INV_TAN: {
        const labc_real a = LABC_M(atan)(y);
        v = has_measured ? a + LABC_PI * LABC_M(round)((measured - a) / LABC_PI) : a;
        break;
    }
    case LABC_INV_ATAN:
        if (!(LABC_M(fabs)(y) < LABC_FRAC_PI_2)) {
            return false;
        }
        v = LABC_M(tan)(y);
        break;
    case LABC_INV_SIN:
        if (!(LABC_M(fabs)(y) <= LABC_LIT(1.0))) {
            return false;
        }
        v = LABC_M(asin)(y);
        break;
    case LABC_INV_ASIN:
        if (!(LABC_M(fabs)(y) <= LABC_FRAC_PI_2)) {
            return false;
        }
        v = LABC_M(sin)(y);
        break;
    case LABC_INV_EXP:
        if (!(y > LABC_LIT(0.0))) {
            return false;
        }
        v = LABC_M(log)(y);
        break;
    case LABC_INV_LN:
        v = LABC_M(exp)(y);
        break;
    case LABC_INV_SINH:
        v = labc_asinh(y);
        break;
    case LABC_INV_TANH:
        if (!(LABC_M(fabs)(y) < LABC_LIT(1.0))) {
            return false;
        }
        v = labc_atanh(y);
        break;
    default:
        v = labc_odd_root(y, n);
        break;
    }
    if (!isfinite(v)) {
        return false;
    }
    *out = v;
    return true;
}

/* y moved to the nearest value of h's range (`*moved` says whether it had to be); false for a y
 * that is not finite. */
static inline bool labc_saturate_argument(enum labc_inverse h, labc_real y, labc_real *out,
                                          bool *moved) {
    labc_real lo, hi;
    if (!isfinite(y)) {
        return false;
    }
    switch (h) {
    case LABC_INV_SIN:
        lo = -LABC_LIT(1.0);
        hi = LABC_LIT(1.0);
        break;
    case LABC_INV_ASIN:
        lo = -LABC_FRAC_PI_2;
        hi = LABC_FRAC_PI_2;
        break;
    case LABC_INV_ATAN:
        hi = LABC_FRAC_PI_2 * (LABC_LIT(1.0) - LABC_EPSILON);
        lo = -hi;
        break;
    case LABC_INV_TANH:
        hi = LABC_LIT(1.0) - LABC_LIT(0.5) * LABC_EPSILON;
        lo = -hi;
        break;
    case LABC_INV_EXP:
        lo = LABC_MIN_POSITIVE;
        hi = LABC_MAX;
        break;
    case LABC_INV_LN:
        lo = -LABC_MAX;
        hi = LABC_M(log)(LABC_MAX);
        break;
    default:
        *out = y;
        *moved = false;
        return true;
    }
    if (y < lo) {
        *out = lo;
        *moved = true;
    } else if (y > hi) {
        *out = hi;
        *moved = true;
    } else {
        *out = y;
        *moved = false;
    }
    return true;
}

/* h^-1 at the value of h's range nearest y, and whether y had to be moved there (the
 * least-squares best of h(s) = y where it has no exact solution); false for a y that is not
 * finite. */
static inline bool labc_invert_saturating(enum labc_inverse h, int n, labc_real y,
                                          bool has_measured, labc_real measured, labc_real *out,
                                          bool *moved) {
    labc_real arg;
    if (!labc_saturate_argument(h, y, &arg, moved)) {
        return false;
    }
    if (!labc_invert(h, n, arg, has_measured, measured, out)) {
        *out = arg < LABC_LIT(0.0) ? -LABC_MAX : LABC_MAX;
        *moved = true;
    }
    return true;
}

/* A difference of decided values, wrapped for angles. */
static inline labc_real labc_difference(labc_real a, labc_real b, bool angle) {
    return angle ? labc_wrap_pi(a - b) : a - b;
}

/* The next decided reference from the present one and the stored past values, paper eq. (30):
 * order 0 (zero), 1 (first), 2 (second) or 3 (quadratic), lower until enough values are known. */
static inline labc_real labc_history_extrapolate(const labc_history *h, labc_real now, int order,
                                                 bool angle) {
    int available = order >= 2 ? 2 : order;
    if (available > (int)h->known) {
        available = (int)h->known;
    }
    if (available == 0) {
        return now;
    } else if (available == 1) {
        return now + labc_difference(now, h->values[0], angle);
    } else {
        const labc_real d1 = labc_difference(now, h->values[0], angle);
        const labc_real d0 = labc_difference(h->values[0], h->values[1], angle);
        if (order == 3) {
            return now + d1 + (d1 - d0);
        }
        return now + d1 + (d1 - d0) / LABC_LIT(2.0);
    }
}

/* The backward-difference rate of a decided reference (wrapped for angles), 0 without a
 * previous value (paper Remark 1). */
static inline labc_real labc_backward_rate(labc_real now, const labc_history *h,
                                           labc_real period, bool angle) {
    if (h->known == 0u) {
        return LABC_LIT(0.0);
    }
    return labc_difference(now, h->values[0], angle) / period;
}

/* v within [lo, hi] (NaN passing through). */
static inline labc_real labc_clamp(labc_real v, labc_real lo, labc_real hi) {
    if (v < lo) {
        return lo;
    }
    if (v > hi) {
        return hi;
    }
    return v;
}

/* One step of an integrator of order j >= 2, U_n+1 = U_n + T U^(j-1)_n (of order 1 with
 * lower = error, paper eq. (37)): frozen while |error| > window, clamped to +-limit. */
static inline labc_real labc_integrate_higher(labc_real previous, labc_real lower,
                                              labc_real error, labc_real period,
                                              labc_real window, labc_real limit) {
    const labc_real next = LABC_M(fabs)(error) <= window ? previous + period * lower : previous;
    return labc_clamp(next, -limit, limit);
}

/* One back-calculation correction of an integral u: u + c when c moves it toward zero, stopping
 * at zero; u unchanged otherwise. */
static inline labc_real labc_back_calculate(labc_real u, labc_real c) {
    if (u > LABC_LIT(0.0) && c < LABC_LIT(0.0)) {
        return LABC_M(fmax)(u + c, LABC_LIT(0.0));
    } else if (u < LABC_LIT(0.0) && c > LABC_LIT(0.0)) {
        return LABC_M(fmin)(u + c, LABC_LIT(0.0));
    }
    return u;
}

/* Whether every root of c[0] z^n + ... + c[n] (n = len - 1 <= 7) lies strictly inside the unit
 * circle (the Schur-Cohn recursion). */
static inline bool labc_schur_stable(const labc_real *c, int len) {
    labc_real p[8] = {0};
    int n = len - 1;
    int i;
    if (len < 1 || len > 8) {
        return false;
    }
    for (i = 0; i < len; i++) {
        p[i] = c[i];
    }
    while (n > 0) {
        labc_real q[8] = {0};
        labc_real a;
        if (!(p[0] != LABC_LIT(0.0))) {
            return false;
        }
        for (i = 0; i <= n; i++) {
            if (!isfinite(p[i])) {
                return false;
            }
        }
        a = p[n] / p[0];
        if (LABC_M(fabs)(a) >= LABC_LIT(1.0) || isnan(a)) {
            return false;
        }
        for (i = 0; i < n; i++) {
            q[i] = p[i] - a * p[n - i];
        }
        for (i = 0; i < 8; i++) {
            p[i] = q[i];
        }
        n -= 1;
    }
    return true;
}

/* (z - 1)^m, highest power first, padded to 5 coefficients. */
static inline void labc_binomial(int m, labc_real c[5]) {
    int i, k;
    for (i = 0; i < 5; i++) {
        c[i] = LABC_LIT(0.0);
    }
    c[0] = LABC_LIT(1.0);
    for (k = 0; k < m; k++) {
        for (i = 4; i >= 1; i--) {
            c[i] -= c[i - 1];
        }
    }
}

/* Whether integral gains K_1 ... K_q (q = 1 to 3) put every error pole of
 * z (z - 1)^q - k (z - 1)^q + z sum_j K_j T^j (z - 1)^(q - j) inside the unit circle (paper
 * eq. (37) for q = 1); trailing zero gains lower the order, all zero is no integral action. */
static inline bool labc_integral_stable(labc_real gain, const labc_real *ki, int q,
                                        labc_real period) {
    labc_real p[5] = {0};
    labc_real zq[5];
    labc_real t = LABC_LIT(1.0);
    int order = 0;
    int i, j;
    for (i = 0; i < q; i++) {
        if (ki[i] != LABC_LIT(0.0)) {
            order = i + 1;
        }
    }
    if (order == 0) {
        return true;
    }
    labc_binomial(order, zq);
    for (i = 0; i <= order; i++) {
        p[i] += zq[i];
        p[i + 1] -= gain * zq[i];
    }
    for (j = 0; j < order; j++) {
        labc_real b[5];
        const int shift = (order + 1) - (order - (j + 1) + 1);
        t *= period;
        labc_binomial(order - (j + 1), b);
        for (i = 0; i <= order - (j + 1); i++) {
            p[shift + i] += ki[j] * t * b[i];
        }
    }
    return labc_schur_stable(p, order + 2);
}

/* The sign, +-1 (NaN for NaN). */
static inline labc_real labc_signum(labc_real x) {
    return isnan(x) ? x : LABC_M(copysign)(LABC_LIT(1.0), x);
}

/* The minimum-norm least-squares solution z = A+ b of a rows x cols system (a by row; it is
 * overwritten, v is cols x cols workspace) by a one-sided Jacobi SVD, singular values below
 * LABC_LEAST_SQUARES_RANK_TOLERANCE times the largest treated as zero. false when an entry is
 * not finite, A is zero or the solution is not finite (z then undefined). */
static inline bool labc_least_squares(int rows, int cols, labc_real *a, const labc_real *b,
                                      labc_real *v, labc_real *sigma2, labc_real *z) {
    int i, j, p, q, sweep;
    labc_real largest = LABC_LIT(0.0);
    labc_real cut;
    for (i = 0; i < rows * cols; i++) {
        if (!isfinite(a[i])) {
            return false;
        }
    }
    for (i = 0; i < rows; i++) {
        if (!isfinite(b[i])) {
            return false;
        }
    }
    for (i = 0; i < cols * cols; i++) {
        v[i] = LABC_LIT(0.0);
    }
    for (i = 0; i < cols; i++) {
        v[i * cols + i] = LABC_LIT(1.0);
    }
    for (sweep = 0; sweep < 60; sweep++) {
        bool rotated = false;
        for (p = 0; p < cols; p++) {
            for (q = p + 1; q < cols; q++) {
                labc_real alpha = LABC_LIT(0.0), beta = LABC_LIT(0.0), gamma = LABC_LIT(0.0);
                labc_real zeta, t, c, s;
                for (i = 0; i < rows; i++) {
                    alpha += a[i * cols + p] * a[i * cols + p];
                    beta += a[i * cols + q] * a[i * cols + q];
                    gamma += a[i * cols + p] * a[i * cols + q];
                }
                if (gamma == LABC_LIT(0.0) ||
                    LABC_M(fabs)(gamma) <= LABC_EPSILON * LABC_M(sqrt)(alpha * beta)) {
                    continue;
                }
                rotated = true;
                zeta = (beta - alpha) / (LABC_LIT(2.0) * gamma);
                t = labc_signum(zeta) /
                    (LABC_M(fabs)(zeta) + LABC_M(sqrt)(LABC_LIT(1.0) + zeta * zeta));
                if (zeta == LABC_LIT(0.0)) {
                    t = LABC_LIT(1.0);
                }
                c = LABC_LIT(1.0) / LABC_M(sqrt)(LABC_LIT(1.0) + t * t);
                s = c * t;
                for (i = 0; i < rows; i++) {
                    const labc_real x = a[i * cols + p], y = a[i * cols + q];
                    a[i * cols + p] = c * x - s * y;
                    a[i * cols + q] = s * x + c * y;
                }
                for (i = 0; i < cols; i++) {
                    const labc_real x = v[i * cols + p], y = v[i * cols + q];
                    v[i * cols + p] = c * x - s * y;
                    v[i * cols + q] = s * x + c * y;
                }
            }
        }
        if (!rotated) {
            break;
        }
    }
    /* Column j of A is now sigma_j u_j: z = sum_j v_j (a_j . b) / sigma_j^2 over the kept ones. */
    for (j = 0; j < cols; j++) {
        labc_real sum = LABC_LIT(0.0);
        for (i = 0; i < rows; i++) {
            sum += a[i * cols + j] * a[i * cols + j];
        }
        sigma2[j] = sum;
        largest = LABC_M(fmax)(largest, sum);
    }
    if (largest <= LABC_LIT(0.0)) {
        return false;
    }
    cut = LABC_LEAST_SQUARES_RANK_TOLERANCE * LABC_LEAST_SQUARES_RANK_TOLERANCE * largest;
    for (i = 0; i < cols; i++) {
        z[i] = LABC_LIT(0.0);
    }
    for (j = 0; j < cols; j++) {
        labc_real wb = LABC_LIT(0.0);
        labc_real scale;
        if (sigma2[j] <= cut) {
            continue;
        }
        for (i = 0; i < rows; i++) {
            wb += a[i * cols + j] * b[i];
        }
        scale = wb / sigma2[j];
        for (i = 0; i < cols; i++) {
            z[i] += v[i * cols + j] * scale;
        }
    }
    for (i = 0; i < cols; i++) {
        if (!isfinite(z[i])) {
            return false;
        }
    }
    return true;
}

/* The residuals r(z) and the Jacobian J[i][k] = dr_i/dz_k (row-major, n x n) of a numeric
 * block; env holds the values the block reads besides its unknowns. */
typedef void (*labc_residuals)(const labc_real *env, const labc_real *z, labc_real *r,
                               labc_real *j);

static inline labc_real labc_max_abs(int n, const labc_real *r) {
    labc_real m = LABC_LIT(0.0);
    int i;
    for (i = 0; i < n; i++) {
        m = LABC_M(fmax)(m, LABC_M(fabs)(r[i]));
    }
    return m;
}

static inline bool labc_all_finite(int n, const labc_real *v) {
    int i;
    for (i = 0; i < n; i++) {
        if (!isfinite(v[i])) {
            return false;
        }
    }
    return true;
}

/* x solving a x = b (n x n, row-major; a and b are overwritten) by Gaussian elimination with
 * partial pivoting; false when singular or the solution is not finite. */
static inline bool labc_solve_linear(int n, labc_real *a, labc_real *b, labc_real *x) {
    int i, j, k;
    for (k = 0; k < n; k++) {
        int p = k;
        for (i = k + 1; i < n; i++) {
            if (LABC_M(fabs)(a[i * n + k]) > LABC_M(fabs)(a[p * n + k])) {
                p = i;
            }
        }
        if (a[p * n + k] == LABC_LIT(0.0) || !isfinite(a[p * n + k])) {
            return false;
        }
        if (p != k) {
            labc_real t;
            for (j = 0; j < n; j++) {
                t = a[k * n + j];
                a[k * n + j] = a[p * n + j];
                a[p * n + j] = t;
            }
            t = b[k];
            b[k] = b[p];
            b[p] = t;
        }
        for (i = k + 1; i < n; i++) {
            const labc_real f = a[i * n + k] / a[k * n + k];
            for (j = k; j < n; j++) {
                a[i * n + j] -= f * a[k * n + j];
            }
            b[i] -= f * b[k];
        }
    }
    for (k = n - 1; k >= 0; k--) {
        labc_real s = b[k];
        for (j = k + 1; j < n; j++) {
            s -= a[k * n + j] * x[j];
        }
        x[k] = s / a[k * n + k];
    }
    return labc_all_finite(n, x);
}

/* Levenberg-Marquardt on r(z) = 0 from z (n <= LABC_MAX_BLOCK unknowns; z is the start and
 * then the point of smallest residual reached), the iteration of the Rust runtime step for step:
 * (J'J + lambda s I) delta = -J' r with s the largest diagonal entry of J'J (floored), a step
 * accepted when the residual shrinks (lambda / 3, else 4 lambda), up to LABC_POLISH steps past
 * the tolerance, and a nudge of one unknown at a time where no damped step helps. false when a
 * value at the start is not finite; *converged whether z meets the tolerance. */
static inline bool labc_levenberg_marquardt(int n, labc_residuals f, const labc_real *env,
                                            labc_real *z, bool *converged) {
    labc_real r[LABC_MAX_BLOCK], j[LABC_MAX_BLOCK * LABC_MAX_BLOCK];
    labc_real rt[LABC_MAX_BLOCK], jt[LABC_MAX_BLOCK * LABC_MAX_BLOCK];
    labc_real jtj[LABC_MAX_BLOCK * LABC_MAX_BLOCK], g[LABC_MAX_BLOCK];
    labc_real a[LABC_MAX_BLOCK * LABC_MAX_BLOCK], rhs[LABC_MAX_BLOCK];
    labc_real delta[LABC_MAX_BLOCK], trial[LABC_MAX_BLOCK];
    labc_real tol, lambda = LABC_LIT(1e-3);
    int polished = 0, iteration, i, k, c, attempt;
    f(env, z, r, j);
    if (!labc_all_finite(n, r) || !labc_all_finite(n * n, j)) {
        return false;
    }
    tol = LABC_SOLVE_TOLERANCE * (LABC_LIT(1.0) + labc_max_abs(n, r));
    for (iteration = 0; iteration < LABC_MAX_ITERATIONS; iteration++) {
        const bool met = labc_max_abs(n, r) <= tol;
        labc_real scale = LABC_LIT(1e-12);
        bool accepted = false;
        if (met) {
            if (polished == LABC_POLISH || labc_max_abs(n, r) == LABC_LIT(0.0)) {
                break;
            }
            polished += 1;
        }
        for (k = 0; k < n * n; k++) {
            jtj[k] = LABC_LIT(0.0);
        }
        for (k = 0; k < n; k++) {
            g[k] = LABC_LIT(0.0);
        }
        for (i = 0; i < n; i++) {
            for (k = 0; k < n; k++) {
                g[k] += j[i * n + k] * r[i];
                for (c = 0; c < n; c++) {
                    jtj[k * n + c] += j[i * n + k] * j[i * n + c];
                }
            }
        }
        for (k = 0; k < n; k++) {
            if (jtj[k * n + k] > scale) {
                scale = jtj[k * n + k];
            }
        }
        for (attempt = 0; attempt < (met ? 1 : 8); attempt++) {
            for (k = 0; k < n * n; k++) {
                a[k] = jtj[k];
            }
            for (k = 0; k < n; k++) {
                a[k * n + k] += lambda * scale;
                rhs[k] = -g[k];
            }
            if (!labc_solve_linear(n, a, rhs, delta)) {
                lambda *= LABC_LIT(4.0);
                continue;
            }
            for (k = 0; k < n; k++) {
                trial[k] = z[k] + delta[k];
            }
            f(env, trial, rt, jt);
            if (labc_all_finite(n, rt) && labc_all_finite(n * n, jt) &&
                labc_max_abs(n, rt) < labc_max_abs(n, r)) {
                for (k = 0; k < n; k++) {
                    z[k] = trial[k];
                    r[k] = rt[k];
                }
                for (k = 0; k < n * n; k++) {
                    j[k] = jt[k];
                }
                lambda = LABC_M(fmax)(lambda / LABC_LIT(3.0), LABC_LIT(1e-12));
                accepted = true;
                break;
            }
            lambda *= LABC_LIT(4.0);
        }
        /* No damped step reduces the residual short of the tolerance: each unknown in turn is
         * nudged by +-LABC_NUDGE (1 + |z_k|), going on from the first point of smaller residual. */
        for (k = 0; k < n && !accepted && !met; k++) {
            int side;
            for (side = 0; side < 2 && !accepted; side++) {
                const labc_real sign = side == 0 ? LABC_LIT(1.0) : -LABC_LIT(1.0);
                for (c = 0; c < n; c++) {
                    trial[c] = z[c];
                }
                trial[k] += sign * LABC_NUDGE * (LABC_LIT(1.0) + LABC_M(fabs)(z[k]));
                f(env, trial, rt, jt);
                if (labc_all_finite(n, rt) && labc_all_finite(n * n, jt) &&
                    labc_max_abs(n, rt) < labc_max_abs(n, r)) {
                    for (c = 0; c < n; c++) {
                        z[c] = trial[c];
                        r[c] = rt[c];
                    }
                    for (c = 0; c < n * n; c++) {
                        j[c] = jt[c];
                    }
                    lambda = LABC_LIT(1e-3);
                    accepted = true;
                }
            }
        }
        if (!accepted) {
            break;
        }
    }
    *converged = labc_max_abs(n, r) <= tol;
    return true;
}

/* Where the bounded search puts an unknown. */
enum labc_bound { LABC_FREE = 0, LABC_LOWER = 1, LABC_UPPER = 2 };

/* The unknowns fixed at their bounds by set, the free ones solving their normal equations
 * H_FF u_F = c_F - H_FB u_B by a Cholesky factorisation that leaves out pivots the system does
 * not see (their unknowns stay 0). h is m x m, row-major. */
static inline void labc_reduced_solve(int m, const labc_real *h, const labc_real *c,
                                      const unsigned char *set, const labc_real *lower,
                                      const labc_real *upper, labc_real scale, labc_real *u) {
    int idx[LABC_MAX_BLOCK];
    labc_real k[LABC_MAX_BLOCK * LABC_MAX_BLOCK], l[LABC_MAX_BLOCK * LABC_MAX_BLOCK];
    labc_real r[LABC_MAX_BLOCK], y[LABC_MAX_BLOCK], x[LABC_MAX_BLOCK];
    bool kept[LABC_MAX_BLOCK];
    const labc_real tol = LABC_PIVOT_TOLERANCE * scale;
    int i, j, p, q, s, nf = 0;
    for (i = 0; i < m; i++) {
        u[i] = set[i] == LABC_LOWER ? lower[i] : (set[i] == LABC_UPPER ? upper[i] : LABC_LIT(0.0));
        if (set[i] == LABC_FREE) {
            idx[nf] = i;
            nf += 1;
        }
    }
    for (p = 0; p < nf; p++) {
        labc_real rhs = c[idx[p]];
        for (j = 0; j < m; j++) {
            if (set[j] != LABC_FREE) {
                rhs -= h[idx[p] * m + j] * u[j];
            }
        }
        r[p] = rhs;
        for (q = 0; q < nf; q++) {
            k[p * m + q] = h[idx[p] * m + idx[q]];
            l[p * m + q] = LABC_LIT(0.0);
        }
        kept[p] = false;
        y[p] = LABC_LIT(0.0);
        x[p] = LABC_LIT(0.0);
    }
    for (p = 0; p < nf; p++) {
        labc_real d = k[p * m + p];
        for (s = 0; s < p; s++) {
            d -= l[p * m + s] * l[p * m + s];
        }
        if (d > tol) {
            const labc_real root = LABC_M(sqrt)(d);
            kept[p] = true;
            l[p * m + p] = root;
            for (q = p + 1; q < nf; q++) {
                labc_real v = k[q * m + p];
                for (s = 0; s < p; s++) {
                    v -= l[q * m + s] * l[p * m + s];
                }
                l[q * m + p] = v / root;
            }
        }
    }
    for (p = 0; p < nf; p++) {
        if (kept[p]) {
            labc_real v = r[p];
            for (s = 0; s < p; s++) {
                v -= l[p * m + s] * y[s];
            }
            y[p] = v / l[p * m + p];
        }
    }
    for (p = nf - 1; p >= 0; p--) {
        if (kept[p]) {
            labc_real v = y[p];
            for (s = p + 1; s < nf; s++) {
                v -= l[s * m + p] * x[s];
            }
            x[p] = v / l[p * m + p];
        }
    }
    for (p = 0; p < nf; p++) {
        u[idx[p]] = x[p];
    }
}

/* The candidate of an active set into out when it satisfies the KKT conditions (to a tolerance
 * relative to the data's scale). */
static inline bool labc_kkt_point(int m, const labc_real *h, const labc_real *c,
                                  const unsigned char *set, const labc_real *lower,
                                  const labc_real *upper, labc_real scale, labc_real *out) {
    labc_real u[LABC_MAX_BLOCK];
    labc_real size = LABC_LIT(1.0), tol;
    int i, j;
    for (i = 0; i < m; i++) {
        if ((set[i] == LABC_LOWER && !isfinite(lower[i])) ||
            (set[i] == LABC_UPPER && !isfinite(upper[i]))) {
            return false;
        }
    }
    labc_reduced_solve(m, h, c, set, lower, upper, scale, u);
    for (i = 0; i < m; i++) {
        size = LABC_M(fmax)(size, LABC_M(fabs)(u[i]));
    }
    tol = LABC_KKT_TOLERANCE * scale * size;
    for (i = 0; i < m; i++) {
        labc_real g = -c[i];
        bool ok;
        for (j = 0; j < m; j++) {
            g += h[i * m + j] * u[j];
        }
        if (set[i] == LABC_FREE) {
            ok = u[i] >= lower[i] - LABC_BOUND_SLACK * size &&
                 u[i] <= upper[i] + LABC_BOUND_SLACK * size && LABC_M(fabs)(g) <= tol;
        } else if (set[i] == LABC_LOWER) {
            ok = g >= -tol;
        } else {
            ok = g <= tol;
        }
        if (!ok) {
            return false;
        }
    }
    for (i = 0; i < m; i++) {
        out[i] = labc_clamp(u[i], lower[i], upper[i]);
    }
    return true;
}

/* A block's solution z kept within [lower, upper] (a by rows, rows x cols): z itself where it
 * is inside; else the exact solution of min |A z - b|^2 over the box, by the active-set search
 * on the normal equations from z's active bounds, then every other assignment, fewest active
 * bounds first (at most 3^cols sets); the clamp for one unknown or data that is not finite. */
static inline void labc_bounded_block(int rows, int cols, const labc_real *a, const labc_real *b,
                                      const labc_real *z, const labc_real *lower,
                                      const labc_real *upper, labc_real *out) {
    labc_real h[LABC_MAX_BLOCK * LABC_MAX_BLOCK], c[LABC_MAX_BLOCK];
    unsigned char first[LABC_MAX_BLOCK], set[LABC_MAX_BLOCK];
    labc_real scale = LABC_MIN_POSITIVE;
    bool inside = true, finite = true;
    int i, j, r, active, code, total = 1;
    for (i = 0; i < cols; i++) {
        inside = inside && z[i] >= lower[i] && z[i] <= upper[i];
        finite = finite && isfinite(z[i]);
    }
    if (inside) {
        for (i = 0; i < cols; i++) {
            out[i] = z[i];
        }
        return;
    }
    finite = finite && labc_all_finite(rows * cols, a) && labc_all_finite(rows, b);
    if (cols == 1 || !finite) {
        for (i = 0; i < cols; i++) {
            out[i] = z[i] < lower[i] ? lower[i] : (z[i] > upper[i] ? upper[i] : z[i]);
        }
        return;
    }
    for (i = 0; i < cols * cols; i++) {
        h[i] = LABC_LIT(0.0);
    }
    for (i = 0; i < cols; i++) {
        c[i] = LABC_LIT(0.0);
    }
    for (r = 0; r < rows; r++) {
        for (i = 0; i < cols; i++) {
            c[i] += a[r * cols + i] * b[r];
            for (j = 0; j < cols; j++) {
                h[i * cols + j] += a[r * cols + i] * a[r * cols + j];
            }
        }
    }
    for (i = 0; i < cols; i++) {
        scale = LABC_M(fmax)(LABC_M(fmax)(scale, h[i * cols + i]), LABC_M(fabs)(c[i]));
        first[i] = z[i] < lower[i] ? LABC_LOWER : (z[i] > upper[i] ? LABC_UPPER : LABC_FREE);
        total *= 3;
    }
    if (labc_kkt_point(cols, h, c, first, lower, upper, scale, out)) {
        return;
    }
    for (active = 0; active <= cols; active++) {
        for (code = 0; code < total; code++) {
            int k = code, n_active = 0;
            bool same = true;
            for (i = 0; i < cols; i++) {
                set[i] = (unsigned char)(k % 3);
                n_active += set[i] != LABC_FREE ? 1 : 0;
                same = same && set[i] == first[i];
                k /= 3;
            }
            if (n_active != active || same) {
                continue;
            }
            if (labc_kkt_point(cols, h, c, set, lower, upper, scale, out)) {
                return;
            }
        }
    }
    /* Unreachable for a convex problem with finite data; rounding at the tolerances could still
     * miss the optimum's set: the clip. */
    for (i = 0; i < cols; i++) {
        out[i] = labc_clamp(z[i], lower[i], upper[i]);
    }
}
