/*
 * Structured Gauss-Newton SQP for the omnifault NMPC.
 *
 * The optimal control problem (multiple shooting, N stages) is
 *
 *   min   sum_k |r_k(x_k, u_k)|^2 + |r_N(x_N)|^2 + rho * sum_i s_i
 *   s.t.  x_{k+1} = f(x_k, u_k),   x_0 = x_init,
 *         -umax <= u_k <= umax   (hard),
 *         -du_max <= u_k - v_k <= du_max   (hard, optional: the wheel-rate limit),
 *         c_i(x_k; o_k) >= -s_i, s_i >= 0   (soft, exact L1 penalty).
 *
 * The obstacle slots o_k are parameters of each stage (obs holds N + 1 blocks of M slots):
 * a moving obstacle's predicted position and uncertainty-grown radius at the stage's time,
 * a static one the same at every stage. Stage k's model function gets its own block, so the
 * rows and the Riccati recursion are those of a static problem.
 *
 * The model (f, r, c and their Jacobians) comes from CasADi-generated C code
 * (omf_stage, omf_term in omf_model.c), i.e. from the very same expressions
 * as the rest of the package.  Each SQP iteration forms the Gauss-Newton QP
 * and solves it with a primal-dual interior-point method (Mehrotra
 * predictor-corrector) whose Newton systems are solved by a Riccati recursion
 * over the stages: the cost of one QP iteration is linear in N.  Soft
 * constraints are eliminated row by row inside the interior-point method, so
 * slacks do not enlarge the Riccati recursion.  A backtracking line search on
 * an exact L1 merit function globalises the SQP.
 *
 * The state x_k = [q_k, v_k] carries the previous command (v_{k+1} = u_k, v_0 =
 * the command applied last), so the optional wheel-rate limit |u_k - u_{k-1}| <=
 * du_max is a mixed input-state row of stage k alone (two nonzeros; at k = 0 the
 * state is fixed and it bounds u_0).  It enters the interior-point method like the
 * wheel bounds, as hard rows of the stage's block, and the Riccati recursion keeps
 * its size.  With the linear dynamics of v, a QP step that keeps the row of stage k
 * keeps u_k - u_{k-1} within the limit whatever the gaps of the iterate.
 *
 * References
 *   S. Mehrotra, "On the implementation of a primal-dual interior point method",
 *     SIAM J. Optimization 2(4), 575-601, 1992: the predictor-corrector steps and the
 *     centring heuristic sigma = (mu_aff / mu)^3.
 *   C. V. Rao, S. J. Wright, J. B. Rawlings, "Application of interior-point methods to
 *     model predictive control", J. Optimization Theory and Applications 99(3), 723-757,
 *     1998: the Riccati recursion for the Newton systems of the interior-point method.
 *   J. Nocedal, S. J. Wright, Numerical Optimization, 2nd ed., Springer, 2006: the SQP
 *     with the exact L1 merit function (ch. 18.3, 15.5) and the backtracking line search
 *     with the sufficient-decrease (Armijo) condition (ch. 3.1).
 *
 * Interface (status codes, options, info fields, limits): omf_sqp.h.
 * All matrices are dense column-major: A[i + j * rows].
 */
#include <math.h>
#include <stddef.h>
#include <string.h>

#include "omf_model.h"
#include "omf_sqp.h"

#define OMF_NQ 3

/* --- numerical constants -------------------------------------------------------------------
   The tuning parameters of the method (line-search constants, fraction to the boundary,
   interior-point tolerances) are options (DO_*, set from NMPCSettings.solver); these are the
   safeguards that are not meant to be tuned. */

/* smallest accepted Cholesky pivot (before the square root) */
#define OMF_CHOL_MIN_PIVOT 1e-14
/* regularisation added to the diagonal of R + B^T P B in the Riccati recursion */
#define OMF_RICCATI_REG 1e-10
/* obstacle-row curvature: skipped when the gradient norm is below this (the robot at the
   centre; the gradient of a distance has norm 1 elsewhere) */
#define OMF_CURV_MIN_GRAD_NORM 0.5
/* ... or when the distance to the centre is below this [m] */
#define OMF_CURV_MIN_DIST 1e-6
/* ... and it is clipped to this fraction of what would make the position block singular */
#define OMF_CURV_CLIP_FRACTION 0.5
/* cold-start dual of an inequality row */
#define OMF_COLD_DUAL 1.0
/* warm-started dual of a soft row at most this fraction of its L1 weight (sigma = rho - lam
   must stay positive) */
#define OMF_SOFT_DUAL_CAP 0.9
/* the merit weight on the dynamics gaps is at least OMF_MERIT_MARGIN and at least
   OMF_MERIT_FACTOR times the largest multiplier (plus the margin), so that the QP step is a
   descent direction of the exact L1 merit function (Nocedal & Wright, Theorem 18.2) */
#define OMF_MERIT_MARGIN 1.0
#define OMF_MERIT_FACTOR 1.2
/* a predicted merit decrease below this (relative to 1 + cost) accepts the full step: the
   iterate is stationary to rounding */
#define OMF_LS_TINY_DECREASE 1e-12

/* The wheel count and the obstacle slots are compile-time constants (the generated model is
   specific to them anyway), so that every small dense loop has a fixed trip count. */
#ifndef OMF_NU
#error "compile with -DOMF_NU=<number of wheels> -DOMF_M=<obstacle slots>"
#endif
#if OMF_NU < 1
#error "OMF_NU (the number of wheels) must be at least 1"
#endif
#if OMF_M < 0 || OMF_M > OMF_MAX_M
#error "OMF_M (obstacle slots) must lie in 0 .. OMF_MAX_M"
#endif
#define NU OMF_NU
#define NX (OMF_NQ + NU)
#define NZ (NX + NU)
#define NR (4 + 2 * NU)
#define NRT 4
#define MM OMF_M
/* inequality rows per stage: wheel bounds, obstacles, wheel-rate rows (disabled unless
   IO_RATE_ON) */
#define NS (4 * NU + MM)
#define RATE0 (2 * NU + MM) /* first wheel-rate row of a stage */
#define NT (MM + 1)      /* terminal rows: obstacles, terminal set */

typedef struct {
    int N;
} dims_t;

/* --- small dense helpers ------------------------------------------------------------- */

static inline int all_finite(const double* v, int n) {
    for (int i = 0; i < n; ++i)
        if (!isfinite(v[i])) return 0;
    return 1;
}

/* C (m x n) = A^T (k x m)^T * B (k x n) : C = A^T B */
static inline void mtm(int k, int m, int n, const double* A, const double* B, double* C) {
    for (int j = 0; j < n; ++j)
        for (int i = 0; i < m; ++i) {
            double acc = 0.0;
            const double* a = A + i * k;
            const double* b = B + j * k;
            for (int l = 0; l < k; ++l) acc += a[l] * b[l];
            C[i + j * m] = acc;
        }
}

/* C (m x n) = A (m x k) * B (k x n) */
static inline void mm(int m, int k, int n, const double* A, const double* B, double* C) {
    for (int j = 0; j < n; ++j) {
        double* c = C + j * m;
        for (int i = 0; i < m; ++i) c[i] = 0.0;
        for (int l = 0; l < k; ++l) {
            double b = B[l + j * k];
            if (b == 0.0) continue;
            const double* a = A + l * m;
            for (int i = 0; i < m; ++i) c[i] += a[i] * b;
        }
    }
}

/* y (m) = A (m x n) x */
static inline void mv(int m, int n, const double* A, const double* x, double* y) {
    for (int i = 0; i < m; ++i) y[i] = 0.0;
    for (int j = 0; j < n; ++j) {
        double xj = x[j];
        if (xj == 0.0) continue;
        const double* a = A + j * m;
        for (int i = 0; i < m; ++i) y[i] += a[i] * xj;
    }
}

/* y (n) += A (m x n)^T x */
static inline void mtv_add(int m, int n, const double* A, const double* x, double* y) {
    for (int j = 0; j < n; ++j) {
        const double* a = A + j * m;
        double acc = 0.0;
        for (int i = 0; i < m; ++i) acc += a[i] * x[i];
        y[j] += acc;
    }
}

/* In-place Cholesky of SPD A (n x n); lower factor in A. Returns 0 on success. */
static inline int chol(int n, double* A) {
    for (int j = 0; j < n; ++j) {
        double d = A[j + j * n];
        for (int l = 0; l < j; ++l) d -= A[j + l * n] * A[j + l * n];
        if (!(d > OMF_CHOL_MIN_PIVOT)) return 1;
        d = sqrt(d);
        A[j + j * n] = d;
        for (int i = j + 1; i < n; ++i) {
            double v = A[i + j * n];
            for (int l = 0; l < j; ++l) v -= A[i + l * n] * A[j + l * n];
            A[i + j * n] = v / d;
        }
    }
    return 0;
}

/* Solve L L^T y = b in place (L lower, n x n). */
static inline void chol_solve(int n, const double* L, double* b) {
    for (int i = 0; i < n; ++i) {
        double v = b[i];
        for (int l = 0; l < i; ++l) v -= L[i + l * n] * b[l];
        b[i] = v / L[i + i * n];
    }
    for (int i = n - 1; i >= 0; --i) {
        double v = b[i];
        for (int l = i + 1; l < n; ++l) v -= L[l + i * n] * b[l];
        b[i] = v / L[i + i * n];
    }
}

/* --- workspace layout ---------------------------------------------------------------- */

typedef struct {
    /* model data at the current SQP iterate (one set per stage) */
    double *f, *A, *B, *r, *Jx, *Ju, *c, *Cx; /* stages 0..N-1 */
    double *rT, *JxT, *cT, *CxT;              /* terminal */
} lin_t;

typedef struct {
    dims_t d;
    lin_t cur, trial;
    /* QP data */
    double *H;    /* (N+1) * nz * nz   (stage N uses the nx x nx block) */
    double *g;    /* (N+1) * nz */
    double *gap;  /* N * nx : f_k - x_{k+1} */
    double *G;    /* rows: total_rows * nz */
    double *cv;   /* total_rows: constraint value at the iterate */
    int *rmask;   /* total_rows: 0 off, 1 hard, 2 soft */
    int *rnz;     /* total_rows * nz nonzero indices */
    int *rnn;     /* total_rows: number of nonzeros */
    int *act;     /* indices of the enabled rows */
    int nact;
    /* interior-point iterates */
    double *dz, *pi;              /* (N+1)*nz, (N+1)*nx */
    double *t, *lam, *s, *sig;    /* total_rows */
    double *dt_, *dlam, *ds, *dsig; /* total_rows */
    double *ddz, *dpi;
    double *v;                     /* elimination right-hand side per row */
    double *Wr;                    /* effective row weights */
    /* Riccati */
    double *Ht, *qt;   /* reduced Hessian / linear term per stage */
    double *P, *p;     /* (N+1) * nx*nx, (N+1)*nx */
    double *K, *L;     /* N * nu*nx, N * nu*nu */
    double *dyn;       /* dynamics residual N * nx */
    double *rd;        /* stationarity residual (N+1)*nz */
    /* scratch */
    double *tmp1, *tmp2, *tmp3, *tmp4;
    /* trial trajectories */
    double *Xt, *Ut;
    /* casadi scratch */
    double *cw;
    long long int *ciw;
} ws_t;

static int rows_total(const dims_t* d) { return d->N * NS + NT; }

static size_t lin_size(const dims_t* d) {
    size_t N = (size_t)d->N;
    return N * (NX + NX * NX + NX * NU + NR + NR * NX + NR * NU +
                MM + MM * NX) +
           (size_t)(NRT + NRT * NX + NT + NT * NX);
}

static double* lin_bind(const dims_t* d, lin_t* L, double* w) {
    int N = d->N;
    L->f = w; w += N * NX;
    L->A = w; w += N * NX * NX;
    L->B = w; w += N * NX * NU;
    L->r = w; w += N * NR;
    L->Jx = w; w += N * NR * NX;
    L->Ju = w; w += N * NR * NU;
    L->c = w; w += N * MM;
    L->Cx = w; w += N * MM * NX;
    L->rT = w; w += NRT;
    L->JxT = w; w += NRT * NX;
    L->cT = w; w += NT;
    L->CxT = w; w += NT * NX;
    return w;
}

#define CW_SIZE (omf_stage_SZ_W > omf_term_SZ_W ? omf_stage_SZ_W : omf_term_SZ_W)
#define CIW_SIZE (omf_stage_SZ_IW > omf_term_SZ_IW ? omf_stage_SZ_IW : omf_term_SZ_IW)

static void set_dims(dims_t* d, int N) { d->N = N; }

static size_t ws_doubles(const dims_t* d) {
    size_t N = (size_t)d->N, nz = NZ, nx = NX, nu = NU;
    size_t R = (size_t)rows_total(d);
    size_t n = 0;
    n += 2 * lin_size(d);
    n += (N + 1) * nz * nz + (N + 1) * nz + N * nx; /* H g gap */
    n += R * nz + R;                                /* G cv */
    n += (N + 1) * nz + (N + 1) * nx;               /* dz pi */
    n += 8 * R;                                     /* t lam s sig + deltas */
    n += (N + 1) * nz + (N + 1) * nx;               /* ddz dpi */
    n += 2 * R;                                     /* v Wr */
    n += (N + 1) * nz * nz + (N + 1) * nz;          /* Ht qt */
    n += (N + 1) * nx * nx + (N + 1) * nx;          /* P p */
    n += N * nu * nx + N * nu * nu;                 /* K L */
    n += N * nx + (N + 1) * nz;                     /* dyn rd */
    n += 4 * (nz * nz + 4 * nz);                    /* scratch */
    n += (N + 1) * nx + N * nu;                     /* trial trajectories */
    n += CW_SIZE + 8;
    return n;
}

static size_t ws_ints(const dims_t* d) {
    size_t R = (size_t)rows_total(d);
    return 3 * R + R * NZ + 2 * (CIW_SIZE + 4);
}

/* Run-time dimensions against the compiled ones (OMF_NU wheels, OMF_M obstacle slots) and
   the horizon limit of omf_sqp.h. */
static int dims_ok(int N, int nu, int M) {
    return N >= 1 && N <= OMF_MAX_N && nu == NU && M == MM;
}

/* Python asks for the workspace sizes (doubles, ints) before calling omf_solve. */
int omf_work_size(int N, int nu, int M, long long* n_double, long long* n_int) {
    dims_t d;
    if (!dims_ok(N, nu, M)) return OMF_BADDIMS;
    set_dims(&d, N);
    *n_double = (long long)ws_doubles(&d);
    *n_int = (long long)ws_ints(&d);
    return 0;
}

static void ws_bind(ws_t* W, const dims_t* d, double* w, int* iw) {
    int N = d->N, nz = NZ, nx = NX, nu = NU;
    int R = rows_total(d);
    W->d = *d;
    w = lin_bind(d, &W->cur, w);
    w = lin_bind(d, &W->trial, w);
    W->H = w; w += (N + 1) * nz * nz;
    W->g = w; w += (N + 1) * nz;
    W->gap = w; w += N * nx;
    W->G = w; w += R * nz;
    W->cv = w; w += R;
    W->dz = w; w += (N + 1) * nz;
    W->pi = w; w += (N + 1) * nx;
    W->t = w; w += R;
    W->lam = w; w += R;
    W->s = w; w += R;
    W->sig = w; w += R;
    W->dt_ = w; w += R;
    W->dlam = w; w += R;
    W->ds = w; w += R;
    W->dsig = w; w += R;
    W->ddz = w; w += (N + 1) * nz;
    W->dpi = w; w += (N + 1) * nx;
    W->v = w; w += R;
    W->Wr = w; w += R;
    W->Ht = w; w += (N + 1) * nz * nz;
    W->qt = w; w += (N + 1) * nz;
    W->P = w; w += (N + 1) * nx * nx;
    W->p = w; w += (N + 1) * nx;
    W->K = w; w += N * nu * nx;
    W->L = w; w += N * nu * nu;
    W->dyn = w; w += N * nx;
    W->rd = w; w += (N + 1) * nz;
    W->tmp1 = w; w += nz * nz + 4 * nz;
    W->tmp2 = w; w += nz * nz + 4 * nz;
    W->tmp3 = w; w += nz * nz + 4 * nz;
    W->tmp4 = w; w += nz * nz + 4 * nz;
    W->Xt = w; w += (N + 1) * nx;
    W->Ut = w; w += N * nu;
    W->cw = w;
    W->rmask = iw; iw += R;
    W->rnn = iw; iw += R;
    W->act = iw; iw += R;
    W->nact = 0;
    W->rnz = iw; iw += R * nz;
    W->ciw = (long long int*)(void*)(((size_t)iw + 7) & ~(size_t)7);
}

/* Preamble of the entry points that take iopt: the run-time dimensions checked (0 or
   OMF_BADDIMS) and the workspace bound to them. */
static int enter(const int* iopt, dims_t* d, ws_t* W, double* work, int* iwork) {
    if (!dims_ok(iopt[IO_N], iopt[IO_NU], iopt[IO_M])) return OMF_BADDIMS;
    set_dims(d, iopt[IO_N]);
    ws_bind(W, d, work, iwork);
    return 0;
}

/* --- problem parameters ---------------------------------------------------------------- */

typedef struct {
    const double *x0, *ref, *qw, *gamma, *offset, *obs, *term;
    const int *obs_on, *fixed;
    double dt, rw, rdw, umax, rho;
    double du_max; /* largest command change per stage [rad/s] (rate_on) */
    int term_on, rate_on;
} prob_t;

/* Arguments of omf_stage for stage k (state, input, reference, weights, model parameters). */
static void stage_args(const prob_t* P, const double* X, const double* U, int k,
                       const double** arg) {
    arg[0] = X + k * NX;
    arg[1] = U + k * NU;
    arg[2] = P->ref + 3 * k;
    arg[3] = P->qw + 3 * k;
    arg[4] = P->gamma;
    arg[5] = P->offset;
    arg[6] = P->obs + 3 * MM * k; /* the obstacle block of stage k */
    arg[7] = &P->dt;
    arg[8] = &P->rw;
    arg[9] = &P->rdw;
}

/* Evaluate the model (values and Jacobians) along (X, U) into L. */
static int eval_model(ws_t* W, const prob_t* P, const double* X, const double* U, lin_t* L) {
    const dims_t* d = &W->d;
    int nx = NX, nu = NU, M = MM, nr = NR;
    const double* arg[16];
    double* res[16];
    for (int k = 0; k < d->N; ++k) {
        stage_args(P, X, U, k, arg);
        res[0] = L->f + k * nx;
        res[1] = L->A + k * nx * nx;
        res[2] = L->B + k * nx * nu;
        res[3] = L->r + k * nr;
        res[4] = L->Jx + k * nr * nx;
        res[5] = L->Ju + k * nr * nu;
        res[6] = L->c + k * M;
        res[7] = L->Cx + k * M * nx;
        if (omf_stage(arg, res, W->ciw, W->cw, 0)) return 1;
    }
    arg[0] = X + d->N * nx;
    arg[1] = P->ref + 3 * d->N;
    arg[2] = P->qw + 3 * d->N;
    arg[3] = P->obs + 3 * MM * d->N;
    arg[4] = P->term;
    res[0] = L->rT;
    res[1] = L->JxT;
    res[2] = L->cT;
    res[3] = L->CxT;
    if (omf_term(arg, res, W->ciw, W->cw, 0)) return 1;
    return 0;
}

/* Cost (eq. 18 with the L1 slack penalty) and worst obstacle violation of a model set. */
static double model_cost(const ws_t* W, const prob_t* P, const lin_t* L, double* max_viol,
                         double* term_viol) {
    const dims_t* d = &W->d;
    double J = 0.0, mv_ = 0.0, tv = 0.0;
    for (int k = 0; k < d->N; ++k) {
        const double* r = L->r + k * NR;
        for (int i = 0; i < NR; ++i) J += r[i] * r[i];
        if (k >= 1)
            for (int m = 0; m < MM; ++m) {
                if (!P->obs_on[m]) continue;
                double c = L->c[k * MM + m];
                if (c < 0.0) {
                    J += P->rho * (-c);
                    if (-c > mv_) mv_ = -c;
                }
            }
    }
    for (int i = 0; i < NRT; ++i) J += L->rT[i] * L->rT[i];
    for (int m = 0; m < MM; ++m) {
        if (!P->obs_on[m]) continue;
        double c = L->cT[m];
        if (c < 0.0) {
            J += P->rho * (-c);
            if (-c > mv_) mv_ = -c;
        }
    }
    if (P->term_on && L->cT[MM] < 0.0) {
        J += P->rho * (-L->cT[MM]);
        tv = -L->cT[MM];
    }
    if (max_viol) *max_viol = mv_;
    if (term_viol) *term_viol = tv;
    return J;
}

static double gap_norm1(const ws_t* W, const lin_t* L, const double* X, double* maxgap) {
    const dims_t* d = &W->d;
    double s = 0.0, mx = 0.0;
    for (int k = 0; k < d->N; ++k)
        for (int i = 0; i < NX; ++i) {
            double gk = fabs(L->f[k * NX + i] - X[(k + 1) * NX + i]);
            s += gk;
            if (gk > mx) mx = gk;
        }
    if (maxgap) *maxgap = mx;
    return s;
}

/* Curvature of the soft distance constraints in the Lagrangian Hessian (position block).
   c = |p - o| - R has Hessian (I - n n^T) / d, so an active obstacle adds the negative
   semidefinite term -lam (I - n n^T) / d: it is clipped to at most half of what would make the
   position block singular, so the QP stays convex. The terminal set
   (c = radius - |p - centre|) adds a positive semidefinite term and is not clipped. */
static void add_curvature(ws_t* W, const prob_t* P, int k, int q, int ri, double lam) {
    double* H = W->H + k * NZ * NZ;
    const double* G = W->G + ri * NZ;
    double nx_ = G[0], ny_ = G[1];
    double nn = sqrt(nx_ * nx_ + ny_ * ny_);
    if (!(nn > OMF_CURV_MIN_GRAD_NORM)) return; /* degenerate (at the centre) */
    nx_ /= nn;
    ny_ /= nn;
    double tx = -ny_, ty = nx_;
    int terminal_set = (k == W->d.N && q == MM);
    double d;
    if (terminal_set) {
        d = P->term[2] - W->cv[ri];
    } else {
        int m = (k < W->d.N) ? q - 2 * NU : q;
        d = W->cv[ri] + P->obs[3 * MM * k + 3 * m + 2];
    }
    if (!(d > OMF_CURV_MIN_DIST)) return;
    double kappa = lam / d;
    if (terminal_set) kappa = -kappa;
    else {
        /* H_pp - kappa t t^T stays positive definite for kappa < 1 / (t^T H_pp^-1 t) */
        double a = H[0], b = H[1], c = H[1 + NZ];
        double det = a * c - b * b;
        if (!(det > 0.0)) return;
        double tHt = (c * tx * tx - 2.0 * b * tx * ty + a * ty * ty) / det; /* t^T H_pp^-1 t */
        if (tHt > 0.0 && kappa > OMF_CURV_CLIP_FRACTION / tHt) kappa = OMF_CURV_CLIP_FRACTION / tHt;
    }
    H[0] -= kappa * tx * tx;
    H[1] -= kappa * tx * ty;
    H[NZ] -= kappa * tx * ty;
    H[1 + NZ] -= kappa * ty * ty;
}

/* Nonzero pattern of every enabled row (rnz, rnn) and the list of enabled rows (act). */
static void index_rows(ws_t* W) {
    int nz = NZ, R = rows_total(&W->d);
    W->nact = 0;
    for (int ri = 0; ri < R; ++ri) {
        const double* G = W->G + ri * nz;
        int nn = 0;
        if (W->rmask[ri])
            for (int i = 0; i < nz; ++i)
                if (G[i] != 0.0) W->rnz[ri * nz + nn++] = i;
        W->rnn[ri] = nn;
        if (W->rmask[ri]) W->act[W->nact++] = ri;
    }
}

/* Gauss-Newton cost blocks H_k = J_k^T J_k, g_k = J_k^T r_k (failed inputs decoupled) and
   the dynamics gaps at the current iterate. */
static void build_costs(ws_t* W, const prob_t* P, const double* X, const double* U) {
    const lin_t* L = &W->cur;
    int nx = NX, nu = NU, nz = NZ, nr = NR, N = W->d.N;
    double* J = W->tmp1; /* nr x nz */
    for (int k = 0; k < N; ++k) {
        /* J = [Jx Ju] (nr x nz) */
        memcpy(J, L->Jx + k * nr * nx, sizeof(double) * nr * nx);
        memcpy(J + nr * nx, L->Ju + k * nr * nu, sizeof(double) * nr * nu);
        double* H = W->H + k * nz * nz;
        double* g = W->g + k * nz;
        mtm(nr, nz, nz, J, J, H);
        for (int i = 0; i < nz; ++i) g[i] = 0.0;
        mtv_add(nr, nz, J, L->r + k * nr, g);
        /* fixed (failed) inputs: du_j = -u_j, decoupled */
        for (int j = 0; j < nu; ++j) {
            if (!P->fixed[j]) continue;
            int c = nx + j;
            for (int i = 0; i < nz; ++i) {
                H[i + c * nz] = 0.0;
                H[c + i * nz] = 0.0;
            }
            H[c + c * nz] = 1.0;
            g[c] = U[k * nu + j];
        }
        for (int i = 0; i < nx; ++i) W->gap[k * nx + i] = L->f[k * nx + i] - X[(k + 1) * nx + i];
    }
    {
        double* H = W->H + N * nz * nz;
        double* g = W->g + N * nz;
        memset(H, 0, sizeof(double) * nz * nz);
        memset(g, 0, sizeof(double) * nz);
        /* terminal: only the nx x nx block, stored with leading dimension nz */
        for (int j = 0; j < nx; ++j)
            for (int i = 0; i < nx; ++i) {
                double acc = 0.0;
                for (int l = 0; l < NRT; ++l)
                    acc += L->JxT[l + i * NRT] * L->JxT[l + j * NRT];
                H[i + j * nz] = acc;
            }
        for (int i = 0; i < nx; ++i) {
            double acc = 0.0;
            for (int l = 0; l < NRT; ++l) acc += L->JxT[l + i * NRT] * L->rT[l];
            g[i] = acc;
        }
    }
}

/* Inequality rows (G, cv, rmask) at the current iterate: wheel bounds (hard), obstacles
   and the terminal set (soft), with rate_on the wheel-rate rows (hard; rows of a failed
   wheel, whose command is fixed to zero, stay disabled); with curvature, active obstacle
   rows add their convexified curvature to H. */
static void build_rows(ws_t* W, const prob_t* P, const double* X, const double* U,
                       const double* lam, int curvature) {
    const lin_t* L = &W->cur;
    int nx = NX, nu = NU, nz = NZ, M = MM, N = W->d.N;
    for (int k = 0; k <= N; ++k) {
        int nrow = (k < N) ? NS : NT;
        int base = k * NS;
        for (int q = 0; q < nrow; ++q) {
            int ri = base + q;
            double* G = W->G + ri * nz;
            memset(G, 0, sizeof(double) * nz);
            int mask = 0;
            double cv = 0.0;
            if (k < N && q < 2 * nu) {
                int j = q % nu;
                double sgn = (q < nu) ? 1.0 : -1.0;
                if (!P->fixed[j]) {
                    mask = 1;
                    G[nx + j] = sgn;
                    cv = sgn * U[k * nu + j] + P->umax;
                }
            } else if (k < N && q >= RATE0) {
                /* +-(u_k - v_k) + du_max >= 0; v_0 (the applied command) is fixed */
                int j = (q - RATE0) % nu;
                double sgn = (q < RATE0 + nu) ? 1.0 : -1.0;
                if (P->rate_on && !P->fixed[j]) {
                    mask = 1;
                    G[nx + j] = sgn;
                    if (k >= 1) G[OMF_NQ + j] = -sgn;
                    cv = sgn * (U[k * nu + j] - X[k * nx + OMF_NQ + j]) + P->du_max;
                }
            } else if (k < N) {
                int m = q - 2 * nu;
                if (k >= 1 && P->obs_on[m]) {
                    mask = 2;
                    cv = L->c[k * M + m];
                    for (int i = 0; i < nx; ++i) G[i] = L->Cx[k * M * nx + m + i * M];
                }
            } else {
                if (q < M) {
                    if (P->obs_on[q]) {
                        mask = 2;
                        cv = L->cT[q];
                        for (int i = 0; i < nx; ++i) G[i] = L->CxT[q + i * NT];
                    }
                } else if (P->term_on) {
                    mask = 2;
                    cv = L->cT[q];
                    for (int i = 0; i < nx; ++i) G[i] = L->CxT[q + i * NT];
                }
            }
            W->rmask[ri] = mask;
            W->cv[ri] = cv;
            if (curvature && mask == 2 && lam[ri] > 0.0) add_curvature(W, P, k, q, ri, lam[ri]);
        }
    }
}

/* Build the Gauss-Newton QP (in the step dz) at the current iterate. */
static void build_qp(ws_t* W, const prob_t* P, const double* X, const double* U,
                     const double* lam, int curvature) {
    build_costs(W, P, X, U);
    build_rows(W, P, X, U, lam, curvature);
    index_rows(W);
}

static inline double rowdot(const ws_t* W, int ri, const double* z) {
    int nz = NZ;
    const double* G = W->G + ri * nz;
    const int* idx = W->rnz + ri * nz;
    double acc = 0.0;
    for (int l = 0; l < W->rnn[ri]; ++l) acc += G[idx[l]] * z[idx[l]];
    return acc;
}

/* Riccati factorisation of the reduced KKT system (Ht, qt, dynamics A, B, dyn). */
static int riccati_factor(ws_t* W) {
    const dims_t* d = &W->d;
    int N = d->N, nx = NX, nu = NU, nz = NZ;
    const lin_t* L = &W->cur;
    double* PA = W->tmp1;           /* nx x nx */
    double* PB = W->tmp2;           /* nx x nu */
    double* Se = W->tmp3;           /* nu x nx */
    double* Qe = W->tmp4;           /* nx x nx */
    /* terminal */
    double* PN = W->P + N * nx * nx;
    const double* HN = W->Ht + N * nz * nz;
    for (int j = 0; j < nx; ++j)
        for (int i = 0; i < nx; ++i) PN[i + j * nx] = HN[i + j * nz];
    for (int k = N - 1; k >= 0; --k) {
        const double* A = L->A + k * nx * nx;
        const double* B = L->B + k * nx * nu;
        const double* P1 = W->P + (k + 1) * nx * nx;
        const double* H = W->Ht + k * nz * nz;
        double* Lk = W->L + k * nu * nu;
        double* K = W->K + k * nu * nx;
        mm(nx, nx, nu, P1, B, PB);
        /* Re = R + B^T P B */
        mtm(nx, nu, nu, B, PB, Lk);
        for (int j = 0; j < nu; ++j)
            for (int i = 0; i < nu; ++i) Lk[i + j * nu] += H[(nx + i) + (nx + j) * nz];
        for (int i = 0; i < nu; ++i) Lk[i + i * nu] += OMF_RICCATI_REG;
        /* Se = S + B^T P A, S = H[nx:, :nx] */
        mm(nx, nx, nx, P1, A, PA);
        mtm(nx, nu, nx, B, PA, Se);
        for (int j = 0; j < nx; ++j)
            for (int i = 0; i < nu; ++i) Se[i + j * nu] += H[(nx + i) + j * nz];
        if (chol(nu, Lk)) return 1;
        /* K = -Re^{-1} Se */
        for (int j = 0; j < nx; ++j) {
            double* col = K + j * nu;
            for (int i = 0; i < nu; ++i) col[i] = -Se[i + j * nu];
            chol_solve(nu, Lk, col);
        }
        if (k == 0) break;
        /* P = Q + A^T P A + Se^T K */
        double* Pk = W->P + k * nx * nx;
        mtm(nx, nx, nx, A, PA, Qe);
        for (int j = 0; j < nx; ++j)
            for (int i = 0; i < nx; ++i) {
                double acc = Qe[i + j * nx] + H[i + j * nz];
                for (int l = 0; l < nu; ++l) acc += Se[l + i * nu] * K[l + j * nu];
                Pk[i + j * nx] = acc;
            }
        /* symmetrise */
        for (int j = 0; j < nx; ++j)
            for (int i = j + 1; i < nx; ++i) {
                double a = 0.5 * (Pk[i + j * nx] + Pk[j + i * nx]);
                Pk[i + j * nx] = a;
                Pk[j + i * nx] = a;
            }
    }
    return 0;
}

/* Back-substitution: given qt (linear terms) and dyn (dynamics residuals), compute
   ddz (step) and dpi (multiplier step). */
static void riccati_solve(ws_t* W) {
    const dims_t* d = &W->d;
    int N = d->N, nx = NX, nu = NU, nz = NZ;
    const lin_t* L = &W->cur;
    double* w = W->tmp1;
    double* re = W->tmp2;
    /* p_N = qt_N (x part) */
    for (int i = 0; i < nx; ++i) W->p[N * nx + i] = W->qt[N * nz + i];
    for (int k = N - 1; k >= 0; --k) {
        const double* A = L->A + k * nx * nx;
        const double* B = L->B + k * nx * nu;
        const double* P1 = W->P + (k + 1) * nx * nx;
        const double* p1 = W->p + (k + 1) * nx;
        const double* e = W->dyn + k * nx;
        const double* q = W->qt + k * nz;
        /* w = P e + p */
        mv(nx, nx, P1, e, w);
        for (int i = 0; i < nx; ++i) w[i] += p1[i];
        for (int i = 0; i < nu; ++i) re[i] = q[nx + i];
        mtv_add(nx, nu, B, w, re);
        /* kff = -Re^{-1} re, stored in ddz[k].u */
        double* kf = W->ddz + k * nz + nx;
        for (int i = 0; i < nu; ++i) kf[i] = -re[i];
        chol_solve(nu, W->L + k * nu * nu, kf);
        if (k == 0) break;
        /* p = q_x + A^T w + K^T re */
        double* pk = W->p + k * nx;
        for (int i = 0; i < nx; ++i) pk[i] = q[i];
        mtv_add(nx, nx, A, w, pk);
        mtv_add(nu, nx, W->K + k * nu * nx, re, pk);
    }
    /* forward */
    double* dx = W->ddz; /* stage 0 x step is zero */
    for (int i = 0; i < nx; ++i) dx[i] = 0.0;
    for (int k = 0; k < N; ++k) {
        double* zk = W->ddz + k * nz;
        double* du = zk + nx;
        /* du = K dx + kff (kff already in du) */
        const double* K = W->K + k * nu * nx;
        for (int j = 0; j < nx; ++j) {
            double xj = zk[j];
            if (xj == 0.0) continue;
            for (int i = 0; i < nu; ++i) du[i] += K[i + j * nu] * xj;
        }
        double* xn = W->ddz + (k + 1) * nz;
        const double* A = L->A + k * nx * nx;
        const double* B = L->B + k * nx * nu;
        mv(nx, nx, A, zk, xn);
        double* tmp = W->tmp4;
        mv(nx, nu, B, du, tmp);
        for (int i = 0; i < nx; ++i) xn[i] += tmp[i] + W->dyn[k * nx + i];
    }
    for (int i = 0; i < nu; ++i) W->ddz[N * nz + nx + i] = 0.0;
    /* multipliers dpi_k = P_k dx_k + p_k, k = 1..N */
    for (int i = 0; i < nx; ++i) W->dpi[i] = 0.0;
    for (int k = 1; k <= N; ++k) {
        mv(nx, nx, W->P + k * nx * nx, W->ddz + k * nz, W->dpi + k * nx);
        for (int i = 0; i < nx; ++i) W->dpi[k * nx + i] += W->p[k * nx + i];
    }
}

/* --- primal-dual interior-point method (Mehrotra predictor-corrector) ------------------------
   The QP built by build_qp: min 0.5 dz^T H dz + g^T dz subject to the linearised dynamics and
   the rows cv + G dz - t + s = 0, t >= 0 (dual lam), s >= 0 (dual sig, soft rows only, cost
   rho s). Each Newton system is reduced to the stages' KKT system (the rows eliminated into
   the Hessian) and solved by the Riccati recursion (Rao, Wright & Rawlings 1998). */

typedef struct {
    double tol_mu, tol_p, tol_d; /* complementarity, primal and dual residual tolerances */
    double frac;                 /* fraction to the boundary */
} ipm_opts_t;

/* Number of complementarity pairs: one per enabled row, two per soft row. */
static int ipm_ncomp(const ws_t* W) {
    int ncomp = 0;
    for (int a_ = 0; a_ < W->nact; ++a_) ncomp += (W->rmask[W->act[a_]] == 2) ? 2 : 1;
    return ncomp;
}

/* Mean complementarity of the current iterate. */
static double ipm_mu(const ws_t* W, int ncomp) {
    double mu = 0.0;
    for (int a_ = 0; a_ < W->nact; ++a_) {
        int i = W->act[a_];
        int m = W->rmask[i];
        if (!m) continue;
        mu += W->lam[i] * W->t[i];
        if (m == 2) mu += W->sig[i] * W->s[i];
    }
    return ncomp ? mu / ncomp : 0.0;
}

/* Residuals of the current iterate: dynamics (dyn), stationarity (rd) and the rows' primal
   residuals (kept in v); their inf-norms in *res_p, *res_d. */
static void ipm_residuals(ws_t* W, double* res_p_out, double* res_d_out) {
    const dims_t* d = &W->d;
    int N = d->N, nx = NX, nz = NZ, nu = NU;
    const lin_t* L = &W->cur;
    const int nact = W->nact;
    const int* act = W->act;
    double res_p = 0.0, res_d = 0.0;
    /* dynamics residual: dyn_k = gap_k + A dx_k + B du_k - dx_{k+1} */
    for (int k = 0; k < N; ++k) {
        const double* zk = W->dz + k * nz;
        double* e = W->dyn + k * nx;
        mv(nx, nx, L->A + k * nx * nx, zk, e);
        double* tmp = W->tmp4;
        mv(nx, nu, L->B + k * nx * nu, zk + nx, tmp);
        for (int i = 0; i < nx; ++i) {
            e[i] += tmp[i] + W->gap[k * nx + i] - W->dz[(k + 1) * nz + i];
            if (fabs(e[i]) > res_p) res_p = fabs(e[i]);
        }
    }
    /* stationarity residual rd = H dz + g - G^T lam + [A^T pi_{k+1} - pi_k; B^T pi_{k+1}] */
    for (int k = 0; k <= N; ++k) {
        double* rd = W->rd + k * nz;
        mv(nz, nz, W->H + k * nz * nz, W->dz + k * nz, rd);
        for (int i = 0; i < nz; ++i) rd[i] += W->g[k * nz + i];
        if (k < N) {
            mtv_add(nx, nx, L->A + k * nx * nx, W->pi + (k + 1) * nx, rd);
            mtv_add(nx, nu, L->B + k * nx * nu, W->pi + (k + 1) * nx, rd + nx);
        }
        for (int i = 0; i < nx; ++i) rd[i] -= W->pi[k * nx + i];
    }
    for (int a_ = 0; a_ < nact; ++a_) {
        int i = act[a_];
        int m = W->rmask[i];
        if (!m) continue;
        int k = i / NS;
        const double* G = W->G + i * nz;
        const int* idx = W->rnz + i * nz;
        double* rd = W->rd + k * nz;
        for (int l = 0; l < W->rnn[i]; ++l) rd[idx[l]] -= G[idx[l]] * W->lam[i];
        double rp = W->cv[i] + rowdot(W, i, W->dz + k * nz) - W->t[i];
        if (m == 2) rp += W->s[i];
        W->v[i] = rp; /* primal residual kept in v for the directions */
        if (fabs(rp) > res_p) res_p = fabs(rp);
    }
    /* the initial state is fixed: no stationarity condition for dx_0 */
    for (int k = 1; k <= N; ++k)
        for (int i = 0; i < (k < N ? nz : nx); ++i)
            if (fabs(W->rd[k * nz + i]) > res_d) res_d = fabs(W->rd[k * nz + i]);
    for (int i = nx; i < nz; ++i)
        if (fabs(W->rd[i]) > res_d) res_d = fabs(W->rd[i]);
    *res_p_out = res_p;
    *res_d_out = res_d;
}

/* Reduced Hessian Ht = H + sum_rows w_i G_i^T G_i (w_i = lam/t, or for a soft row the series
   combination of lam/t and sig/s) and its Riccati factorisation. Returns 0 on success. */
static int ipm_factor(ws_t* W) {
    int N = W->d.N, nz = NZ;
    memcpy(W->Ht, W->H, sizeof(double) * (N + 1) * nz * nz);
    for (int a_ = 0; a_ < W->nact; ++a_) {
        int i = W->act[a_];
        int m = W->rmask[i];
        if (!m) continue;
        double a = W->lam[i] / W->t[i], wgt = a;
        if (m == 2) {
            double b = W->sig[i] / W->s[i];
            wgt = a * b / (a + b);
        }
        W->Wr[i] = wgt;
        int k = i / NS;
        double* H = W->Ht + k * nz * nz;
        const double* G = W->G + i * nz;
        const int* idx = W->rnz + i * nz;
        int nn = W->rnn[i];
        for (int p = 0; p < nn; ++p)
            for (int q = 0; q < nn; ++q)
                H[idx[p] + idx[q] * nz] += wgt * G[idx[p]] * G[idx[q]];
    }
    return riccati_factor(W);
}

/* Right-hand sides of row i's complementarity conditions (lam t = rc1, for a soft row also
   sig s = rc2; pass 1 adds the centring and second-order terms) and, for a soft row, the
   term q of the eliminated slack: ds = (q - (lam / t) G dz) / (lam / t + sig / s). */
static inline void row_rhs(const ws_t* W, int i, int soft, int pass, double sigma_c, double mu,
                           double rho, double* rc1, double* rc2, double* q) {
    double t = W->t[i], lam = W->lam[i];
    *rc1 = -lam * t;
    if (pass == 1) *rc1 += sigma_c * mu - W->dlam[i] * W->dt_[i];
    *rc2 = *q = 0.0;
    if (!soft) return;
    double s = W->s[i], sg = W->sig[i];
    *rc2 = -sg * s;
    if (pass == 1) *rc2 += sigma_c * mu - W->dsig[i] * W->ds[i];
    double rs = rho - lam - sg;
    *q = *rc1 / t + *rc2 / s - rs - (lam / t) * W->v[i];
}

/* One Newton direction on the factorised system: pass 0 the affine (predictor) direction,
   pass 1 the corrector with the centring term sigma_c * mu and the second-order term of the
   affine direction (Mehrotra 1992). Writes ddz, dpi and the row steps dt_, dlam, ds, dsig;
   *ap, *ad are the largest primal and dual steps that keep the iterate positive. */
static void ipm_direction(ws_t* W, int pass, double sigma_c, double mu, double rho, double* ap_out,
                          double* ad_out) {
    int N = W->d.N, nz = NZ;
    const int nact = W->nact;
    const int* act = W->act;
    /* linear terms qt = rd - sum_rows G^T v_i */
    memcpy(W->qt, W->rd, sizeof(double) * (N + 1) * nz);
    for (int a_ = 0; a_ < nact; ++a_) {
        int i = act[a_];
        int m = W->rmask[i];
        if (!m) continue;
        double rc1, rc2, q;
        row_rhs(W, i, m == 2, pass, sigma_c, mu, rho, &rc1, &rc2, &q);
        double t = W->t[i], a = W->lam[i] / t;
        double vv = rc1 / t - a * W->v[i];
        if (m == 2) {
            double D = a + W->sig[i] / W->s[i];
            vv -= a * q / D;
        }
        int k = i / NS;
        const double* G = W->G + i * nz;
        const int* idx = W->rnz + i * nz;
        double* qt = W->qt + k * nz;
        for (int l = 0; l < W->rnn[i]; ++l) qt[idx[l]] -= G[idx[l]] * vv;
    }
    riccati_solve(W);
    /* recover row steps */
    double ap = 1.0, ad = 1.0;
    for (int a_ = 0; a_ < nact; ++a_) {
        int i = act[a_];
        int m = W->rmask[i];
        if (!m) continue;
        int k = i / NS;
        double rc1, rc2, q;
        row_rhs(W, i, m == 2, pass, sigma_c, mu, rho, &rc1, &rc2, &q);
        double rp = W->v[i];
        double t = W->t[i], lam = W->lam[i];
        double a = lam / t;
        double gdz = rowdot(W, i, W->ddz + k * nz);
        double dts, dl;
        if (m == 1) {
            dts = rp + gdz;
            dl = (rc1 - lam * dts) / t;
        } else {
            double s = W->s[i], sg = W->sig[i];
            double D = a + sg / s;
            double dss = (q - a * gdz) / D;
            dts = rp + gdz + dss;
            dl = (rc1 - lam * dts) / t;
            double dsg = (rc2 - sg * dss) / s;
            W->ds[i] = dss;
            W->dsig[i] = dsg;
            if (dss < 0.0 && -s / dss < ap) ap = -s / dss;
            if (dsg < 0.0 && -sg / dsg < ad) ad = -sg / dsg;
        }
        W->dt_[i] = dts;
        W->dlam[i] = dl;
        if (dts < 0.0 && -t / dts < ap) ap = -t / dts;
        if (dl < 0.0 && -lam / dl < ad) ad = -lam / dl;
    }
    *ap_out = ap;
    *ad_out = ad;
}

/* Mean complementarity after the steps ap, ad along the current direction. */
static double ipm_mu_affine(const ws_t* W, int ncomp, double ap, double ad) {
    double mu_aff = 0.0;
    for (int a_ = 0; a_ < W->nact; ++a_) {
        int i = W->act[a_];
        int m = W->rmask[i];
        if (!m) continue;
        mu_aff += (W->lam[i] + ad * W->dlam[i]) * (W->t[i] + ap * W->dt_[i]);
        if (m == 2) mu_aff += (W->sig[i] + ad * W->dsig[i]) * (W->s[i] + ap * W->ds[i]);
    }
    return ncomp ? mu_aff / ncomp : 0.0;
}

/* Move the iterate along the current direction. */
static void ipm_update(ws_t* W, double alpha_p, double alpha_d) {
    int N = W->d.N, nz = NZ, nx = NX;
    for (int i = 0; i < (N + 1) * nz; ++i) W->dz[i] += alpha_p * W->ddz[i];
    for (int i = 0; i < (N + 1) * nx; ++i) W->pi[i] += alpha_d * W->dpi[i];
    for (int a_ = 0; a_ < W->nact; ++a_) {
        int i = W->act[a_];
        int m = W->rmask[i];
        if (!m) continue;
        W->t[i] += alpha_p * W->dt_[i];
        W->lam[i] += alpha_d * W->dlam[i];
        if (m == 2) {
            W->s[i] += alpha_p * W->ds[i];
            W->sig[i] += alpha_d * W->dsig[i];
        }
    }
}

/* One predictor-corrector iteration from the residuals of ipm_residuals (complementarity
   mu): factorise, affine direction, centring sigma = (mu_aff / mu)^3, corrector, step with
   the fraction to the boundary. Without inequality rows the affine step is exact and taken
   in full. Writes sigma and the step lengths to stats (IPS_*) if given; -1 if the
   factorisation fails. */
static int ipm_iteration(ws_t* W, double rho, double frac, int ncomp, double mu,
                         double* stats) {
    if (ipm_factor(W)) return -1;
    double sigma_c = 0.0;
    double alpha_p = 1.0, alpha_d = 1.0;
    for (int pass = 0; pass < 2; ++pass) {
        double ap, ad;
        ipm_direction(W, pass, sigma_c, mu, rho, &ap, &ad);
        if (pass == 0) {
            double mu_aff = ipm_mu_affine(W, ncomp, ap, ad);
            double ratio = (mu > 0.0) ? mu_aff / mu : 0.0;
            sigma_c = ratio * ratio * ratio;
            if (ncomp == 0) break; /* unconstrained: the affine step is exact */
        } else {
            alpha_p = fmin(1.0, frac * ap);
            alpha_d = fmin(1.0, frac * ad);
        }
    }
    if (ncomp == 0) alpha_p = alpha_d = 1.0;
    ipm_update(W, alpha_p, alpha_d);
    if (stats) {
        stats[IPS_SIGMA] = sigma_c;
        stats[IPS_ALPHA_P] = alpha_p;
        stats[IPS_ALPHA_D] = alpha_d;
    }
    return 0;
}

/* Interior-point solve of the QP built by build_qp. Iterates (dz, pi, t, lam, s, sig) are
   initialised by the caller (warm or cold). Returns the number of iterations, or -1 on
   failure. */
static int ipm_solve(ws_t* W, double rho, const ipm_opts_t* opt, int max_iter, double* mu_out) {
    int ncomp = ipm_ncomp(W);
    double mu = 0.0;
    int it;
    for (it = 0; it < max_iter; ++it) {
        double res_p, res_d;
        mu = ipm_mu(W, ncomp);
        ipm_residuals(W, &res_p, &res_d);
        if (!isfinite(mu) || !isfinite(res_p) || !isfinite(res_d)) return -1;
        if (mu <= opt->tol_mu && res_p <= opt->tol_p && res_d <= opt->tol_d) break;
        if (ipm_iteration(W, rho, opt->frac, ncomp, mu, NULL)) return -1;
        if (ncomp == 0) {
            ++it;
            break;
        }
    }
    *mu_out = mu;
    return it;
}

/* Initialise the interior-point iterates from the duals given (warm) or from scratch. */
static void ipm_init(ws_t* W, const double* lam_in, const double* pi_in, double rho,
                     double floor_) {
    const dims_t* d = &W->d;
    int R = rows_total(d);
    int N = d->N, nz = NZ, nx = NX;
    memset(W->dz, 0, sizeof(double) * (N + 1) * nz);
    for (int i = 0; i < (N + 1) * nx; ++i) W->pi[i] = pi_in ? pi_in[i] : 0.0;
    for (int i = 0; i < R; ++i) {
        int m = W->rmask[i];
        W->t[i] = W->lam[i] = W->s[i] = W->sig[i] = 0.0;
        if (!m) continue;
        double c = W->cv[i];
        double l = lam_in ? lam_in[i] : OMF_COLD_DUAL;
        if (!(l > floor_)) l = floor_;
        if (m == 1) {
            W->t[i] = fmax(c, floor_);
            W->lam[i] = l;
        } else {
            if (l > OMF_SOFT_DUAL_CAP * rho) l = OMF_SOFT_DUAL_CAP * rho;
            if (c >= 0.0) {
                W->t[i] = fmax(c, floor_);
                W->s[i] = floor_;
            } else {
                W->t[i] = floor_;
                W->s[i] = -c + floor_;
            }
            W->lam[i] = l;
            W->sig[i] = fmax(rho - l, floor_);
        }
    }
}

/* Roll the state trajectory forward from X[0] with the inputs U (cold start). */
static int rollout(ws_t* W, const prob_t* P, double* X, const double* U) {
    const dims_t* d = &W->d;
    /* the trial buffers serve as scratch for the Jacobians, which are not needed here */
    for (int k = 0; k < d->N; ++k) {
        const double* arg[16];
        double* res[16];
        stage_args(P, X, U, k, arg);
        res[0] = X + (k + 1) * NX;
        res[1] = W->trial.A;
        res[2] = W->trial.B;
        res[3] = W->trial.r;
        res[4] = W->trial.Jx;
        res[5] = W->trial.Ju;
        res[6] = W->trial.c;
        res[7] = W->trial.Cx;
        if (omf_stage(arg, res, W->ciw, W->cw, 0)) return 1;
    }
    return 0;
}

/* Shift the previous solution by one stage (warm start of the next step): primal states and
   inputs, the stage-row duals and the dynamics multipliers. The new last state is the model's
   prediction from the repeated last input, so the shifted guess has no gap at the end. */
static int shift_guess(ws_t* W, const prob_t* P, double* X, double* U, double* lam, double* pi) {
    int N = W->d.N;
    memmove(X, X + NX, sizeof(double) * N * NX);
    if (N > 1) memmove(U, U + NU, sizeof(double) * (N - 1) * NU);
    if (N > 1) memmove(lam, lam + NS, sizeof(double) * (N - 1) * NS);
    memmove(pi, pi + NX, sizeof(double) * N * NX);
    const double* arg[16];
    double* res[16];
    int k = N - 1;
    stage_args(P, X, U, k, arg);
    res[0] = X + N * NX;
    res[1] = W->trial.A;
    res[2] = W->trial.B;
    res[3] = W->trial.r;
    res[4] = W->trial.Jx;
    res[5] = W->trial.Ju;
    res[6] = W->trial.c;
    res[7] = W->trial.Cx;
    return omf_stage(arg, res, W->ciw, W->cw, 0) != 0 || !all_finite(X + N * NX, NX);
}

/* --- the SQP --------------------------------------------------------------------------------- */

/* Problem parameters from the caller's arrays and options. */
static void prob_set(prob_t* P, const int* iopt, const double* dopt, const double* x0,
                     const double* ref, const double* qw, const double* gamma,
                     const double* offset, const double* obs, const int* obs_on,
                     const int* fixed, const double* term) {
    P->x0 = x0; P->ref = ref; P->qw = qw; P->gamma = gamma; P->offset = offset; P->obs = obs;
    P->term = term; P->obs_on = obs_on; P->fixed = fixed;
    P->dt = dopt[DO_DT]; P->rw = dopt[DO_RW]; P->rdw = dopt[DO_RDW]; P->umax = dopt[DO_UMAX];
    P->rho = dopt[DO_RHO]; P->term_on = iopt[IO_TERM_ON];
    P->rate_on = iopt[IO_RATE_ON]; P->du_max = dopt[DO_DU_MAX];
}

/* With rate_on, each command of wheel j clipped into [u_{k-1} - du_max, u_{k-1} + du_max]
   from u_{-1} = x0[3 + j], stage after stage (failed wheels are skipped: fixed to zero).
   A command within the wheel bounds stays within them: the clipped value lies between the
   command and the previous one, and |u_{-1}| <= umax (the caller keeps the applied command
   within the bounds). */
static void clip_rates(const prob_t* P, double* U, int N) {
    if (!P->rate_on) return;
    for (int j = 0; j < NU; ++j) {
        if (P->fixed[j]) continue;
        double prev = P->x0[OMF_NQ + j];
        for (int k = 0; k < N; ++k) {
            double u = U[k * NU + j];
            double lo = prev - P->du_max, hi = prev + P->du_max;
            if (u > hi) u = hi;
            else if (u < lo) u = lo;
            U[k * NU + j] = u;
            prev = u;
        }
    }
}

/* Initial inputs: fixed (failed) wheels exactly zero, non-finite values zero, the rest
   clipped to the wheel bounds and, with rate_on, into the rate limit (clip_rates): every
   initial guess (shifted, rolled out or cold) is feasible for the hard rows. */
static void clean_inputs(const prob_t* P, double* U, int N) {
    const int* fixed = P->fixed;
    double umax = P->umax;
    for (int k = 0; k < N; ++k)
        for (int j = 0; j < NU; ++j) {
            if (fixed[j]) U[k * NU + j] = 0.0;
            double u = U[k * NU + j];
            if (!isfinite(u)) U[k * NU + j] = 0.0;
            else if (u > umax) U[k * NU + j] = umax;
            else if (u < -umax) U[k * NU + j] = -umax;
        }
    clip_rates(P, U, N);
}

/* Predicted decrease of the merit function by the QP step dz (full-cost units): the
   quadratic model -(2 g^T dz + dz^T H dz), the change of the soft penalty and the removal
   of the gaps g1 weighted by nu_pen. */
static double predicted_decrease(ws_t* W, const prob_t* P, double nu_pen, double g1) {
    int N = W->d.N, nz = NZ, R = rows_total(&W->d);
    double qdec = 0.0;
    for (int k = 0; k <= N; ++k) {
        const double* dzk = W->dz + k * nz;
        double* Hd = W->tmp1;
        mv(nz, nz, W->H + k * nz * nz, dzk, Hd);
        for (int i = 0; i < nz; ++i) qdec -= 2.0 * W->g[k * nz + i] * dzk[i] + Hd[i] * dzk[i];
    }
    for (int i = 0; i < R; ++i) {
        if (W->rmask[i] != 2) continue;
        int k = i / NS;
        double c0 = W->cv[i], c1 = c0 + rowdot(W, i, W->dz + k * nz);
        qdec += P->rho * (fmax(0.0, -c0) - fmax(0.0, -c1));
    }
    return qdec + nu_pen * g1;
}

/* Inf-norms of the pose part (*sx) and the wheel-speed part (*su) of the step dz. */
static void step_norms(const ws_t* W, double* su_out, double* sx_out) {
    int N = W->d.N, nz = NZ, nx = NX;
    double su = 0.0, sx = 0.0;
    for (int k = 0; k <= N; ++k) {
        for (int i = 0; i < OMF_NQ; ++i) sx = fmax(sx, fabs(W->dz[k * nz + i]));
        if (k < N)
            for (int i = 0; i < NU; ++i) su = fmax(su, fabs(W->dz[k * nz + nx + i]));
    }
    *su_out = su;
    *sx_out = sx;
}

/* Trial point X + alpha dz, U + alpha du into W->Xt, W->Ut (initial state kept, fixed
   wheels zero, wheel speeds clipped to the bounds and into the rate limit: the iterate and
   the QP solution keep both, so the clipping only removes the QP's residuals). */
static void trial_point(ws_t* W, const prob_t* P, const double* X, const double* U,
                        double alpha) {
    int N = W->d.N, nx = NX, nu = NU, nz = NZ;
    for (int k = 0; k <= N; ++k) {
        for (int i = 0; i < nx; ++i) W->Xt[k * nx + i] = X[k * nx + i] + alpha * W->dz[k * nz + i];
        if (k < N)
            for (int i = 0; i < nu; ++i)
                W->Ut[k * nu + i] = U[k * nu + i] + alpha * W->dz[k * nz + nx + i];
    }
    memcpy(W->Xt, P->x0, sizeof(double) * nx);
    for (int k = 0; k < N; ++k)
        for (int j = 0; j < nu; ++j) {
            if (P->fixed[j]) W->Ut[k * nu + j] = 0.0;
            double u = W->Ut[k * nu + j];
            if (u > P->umax) W->Ut[k * nu + j] = P->umax;
            if (u < -P->umax) W->Ut[k * nu + j] = -P->umax;
        }
    clip_rates(P, W->Ut, N);
}

typedef struct {
    double armijo;    /* sufficient-decrease constant c1 */
    double backtrack; /* step reduction factor */
    int max_ls;       /* backtracking steps */
} ls_opts_t;

typedef struct {
    double alpha, J, viol, term_viol; /* accepted step, its cost and violations */
    int steps;                        /* backtracking steps taken */
} ls_result_t;

/* Backtracking line search on the exact L1 merit function phi = J + nu_pen |gaps|_1
   (Nocedal & Wright 2006, ch. 3.1 and 18.3): the first alpha = backtrack^j with
   phi(alpha) <= phi0 - armijo alpha max(qdec, 0) is accepted, any alpha when the predicted
   decrease qdec is negligible. The accepted point is in W->Xt, W->Ut with its model in
   W->trial. Returns 1 if a step was accepted. */
static int line_search(ws_t* W, const prob_t* P, const double* X, const double* U, double J,
                       double phi0, double qdec, double nu_pen, const ls_opts_t* o,
                       ls_result_t* res) {
    double alpha = 1.0;
    res->steps = 0;
    for (int ls = 0; ls <= o->max_ls; ++ls) {
        trial_point(W, P, X, U, alpha);
        if (eval_model(W, P, W->Xt, W->Ut, &W->trial)) {
            alpha *= o->backtrack;
            continue;
        }
        double vt = 0.0, tvt = 0.0;
        double Jt = model_cost(W, P, &W->trial, &vt, &tvt);
        double gt = gap_norm1(W, &W->trial, W->Xt, NULL);
        double phit = Jt + nu_pen * gt;
        res->steps += (ls > 0);
        if (isfinite(phit) && (phit <= phi0 - o->armijo * alpha * fmax(qdec, 0.0) ||
                               qdec <= OMF_LS_TINY_DECREASE * (1.0 + J))) {
            res->alpha = alpha;
            res->J = Jt;
            res->viol = vt;
            res->term_viol = tvt;
            return 1;
        }
        alpha *= o->backtrack;
    }
    return 0;
}

/* Prepare the initial guess in place (*warm: enum omf_warm, set to OMF_WARM_COLD when the
   shift fails): shift, clean the inputs, put the measured state first, roll out for a cold
   start. Returns 0, or OMF_NONFINITE. */
static int initial_guess(ws_t* W, const prob_t* P, int* warm, double* X, double* U,
                         double* lam, double* pi) {
    int N = W->d.N, nx = NX;
    if ((*warm == OMF_WARM_SHIFT || *warm == OMF_WARM_ROLLOUT) && all_finite(X, (N + 1) * nx) &&
        all_finite(U, N * NU)) {
        if (shift_guess(W, P, X, U, lam, pi)) *warm = OMF_WARM_COLD;
    }
    clean_inputs(P, U, N);
    memcpy(X, P->x0, sizeof(double) * nx);
    if (*warm == OMF_WARM_COLD || *warm == OMF_WARM_ROLLOUT || !all_finite(X, (N + 1) * nx)) {
        /* the (shifted) inputs rolled out through the current model */
        if (rollout(W, P, X, U)) return OMF_NONFINITE;
        memset(lam, 0, sizeof(double) * rows_total(&W->d));
        memset(pi, 0, sizeof(double) * (N + 1) * nx);
    }
    return 0;
}

typedef struct {
    double rho_qp;       /* L1 weight in QP units (the QP holds half the cost) */
    double dual_floor;   /* floor of warm-started slacks and duals */
    double tol_du, tol_dx, tol_eq;
    int max_ipm, curvature;
    ipm_opts_t ipm;
    ls_opts_t ls;
} sqp_opts_t;

typedef struct {
    double J, maxv, tv, maxgap; /* cost, obstacle and terminal violation, largest gap */
    double step_inf, nu_pen;    /* last accepted step (inf-norm), merit weight on the gaps */
    int ipm_total, ls_total, ipm_fail;
} sqp_state_t;

static void sqp_options(sqp_opts_t* o, const int* iopt, const double* dopt) {
    o->rho_qp = 0.5 * dopt[DO_RHO];
    o->dual_floor = dopt[DO_DUAL_FLOOR];
    o->tol_du = dopt[DO_TOL_DU];
    o->tol_dx = dopt[DO_TOL_DX];
    o->tol_eq = dopt[DO_TOL_EQ];
    o->max_ipm = iopt[IO_MAXIPM];
    o->curvature = iopt[IO_CURV];
    o->ipm.tol_mu = dopt[DO_TOL_MU];
    o->ipm.tol_p = dopt[DO_TOL_QP_PRIMAL];
    o->ipm.tol_d = dopt[DO_TOL_QP_DUAL];
    o->ipm.frac = dopt[DO_FRAC_BOUNDARY];
    o->ls.armijo = dopt[DO_ARMIJO];
    o->ls.backtrack = dopt[DO_LS_BACKTRACK];
    o->ls.max_ls = iopt[IO_MAXLS];
}

/* One SQP iteration from (X, U, lam, pi) with its model in W->cur: the Gauss-Newton QP,
   its interior-point solve (from the duals lam when warm_duals, else cold), the merit line
   search and the step. Returns OMF_CONVERGED, OMF_MAXITER (not converged yet) or the
   failure. */
static int sqp_iteration(ws_t* W, const prob_t* P, const sqp_opts_t* o, int warm_duals,
                         double* X, double* U, double* lam, double* pi, sqp_state_t* st) {
    int N = W->d.N, nx = NX, nu = NU, R = rows_total(&W->d);
    if (!isfinite(st->J)) return OMF_NONFINITE;
    build_qp(W, P, X, U, lam, o->curvature);
    ipm_init(W, warm_duals ? lam : NULL, pi, o->rho_qp, o->dual_floor);
    double mu = 0.0;
    int nit = ipm_solve(W, o->rho_qp, &o->ipm, o->max_ipm, &mu);
    if (nit < 0) return OMF_QPFAIL;
    st->ipm_total += nit;
    if (nit >= o->max_ipm) st->ipm_fail += 1;
    /* multipliers of the QP are the new NLP multiplier estimates (in units of the full
       cost: the QP is scaled by one half) */
    double pimax = 0.0;
    for (int i = 0; i < (N + 1) * nx; ++i) pimax = fmax(pimax, fabs(W->pi[i]));
    st->nu_pen = fmax(st->nu_pen, OMF_MERIT_FACTOR * 2.0 * pimax + OMF_MERIT_MARGIN);
    double g1 = gap_norm1(W, &W->cur, X, &st->maxgap);
    double phi0 = st->J + st->nu_pen * g1;
    double qdec = predicted_decrease(W, P, st->nu_pen, g1);
    double su, sx;
    step_norms(W, &su, &sx);
    ls_result_t ls;
    int accepted = line_search(W, P, X, U, st->J, phi0, qdec, st->nu_pen, &o->ls, &ls);
    st->ls_total += ls.steps;
    if (!accepted) return OMF_LINESEARCH;
    double alpha = ls.alpha;
    memcpy(X, W->Xt, sizeof(double) * (N + 1) * nx);
    memcpy(U, W->Ut, sizeof(double) * N * nu);
    {
        lin_t tmp = W->cur;
        W->cur = W->trial;
        W->trial = tmp;
    }
    st->J = ls.J;
    st->maxv = ls.viol;
    st->tv = ls.term_viol;
    /* multipliers: convex combination towards the QP's */
    for (int i = 0; i < R; ++i) lam[i] = (1.0 - alpha) * lam[i] + alpha * W->lam[i];
    for (int i = 0; i < (N + 1) * nx; ++i) pi[i] = (1.0 - alpha) * pi[i] + alpha * W->pi[i];
    st->step_inf = alpha * fmax(su, sx);
    gap_norm1(W, &W->cur, X, &st->maxgap);
    if (su <= o->tol_du && sx <= o->tol_dx && st->maxgap <= o->tol_eq) return OMF_CONVERGED;
    return OMF_MAXITER;
}

static void write_info(double* info, int status, int it, const sqp_state_t* st) {
    info[INF_STATUS] = status;
    info[INF_SQP_ITER] = it;
    info[INF_IPM_ITER] = st->ipm_total;
    info[INF_COST] = st->J;
    info[INF_MAX_VIOL] = st->maxv;
    info[INF_GAP] = st->maxgap;
    info[INF_STEP] = st->step_inf;
    info[INF_MERIT] = st->nu_pen;
    info[INF_IPM_FAIL] = st->ipm_fail;
    info[INF_LS_STEPS] = st->ls_total;
    info[INF_TERM_VIOL] = st->tv;
}

/*
 * Solve the NMPC problem.
 *   iopt, dopt : options (enum omf_int_option, omf_real_option in omf_sqp.h)
 *   x0    [nx]       initial state (pose, previous command)
 *   ref   [(N+1)*3]  reference poses
 *   qw    [(N+1)*3]  diagonal tracking weights per stage (stage N: terminal)
 *   gamma [nu]; offset [nu] stuck speeds, for nu > 3 followed by the wheel mix [nu*nu]
 *                    (passed through to the model functions); obs [(N+1)*3*M] per stage
 *                    k = 0..N the M slots (x, y, inflated radius) at the stage's time;
 *                    obs_on [M]; fixed [nu]
 *   term  [3]        terminal set centre x, y and radius
 *   X [(N+1)*nx], U [N*nu]     in: initial guess (enum omf_warm), out: solution
 *   lam [N*ns + nt], pi [(N+1)*nx]  in: dual guess (warm), out: multipliers
 *   work, iwork: workspace of omf_work_size; info [INF_LEN] out
 * Returns an enum omf_status (BADDIMS: nothing else is touched but info).
 */
int omf_solve(const int* iopt, const double* dopt, const double* x0, const double* ref,
              const double* qw, const double* gamma, const double* offset, const double* obs,
              const int* obs_on, const int* fixed, const double* term, double* X, double* U,
              double* lam, double* pi, double* work, int* iwork, double* info) {
    dims_t d;
    ws_t W;
    prob_t P;
    sqp_opts_t opt;
    for (int i = 0; i < INF_LEN; ++i) info[i] = 0.0;
    if (enter(iopt, &d, &W, work, iwork)) {
        info[INF_STATUS] = OMF_BADDIMS;
        return OMF_BADDIMS;
    }
    int N = d.N;
    prob_set(&P, iopt, dopt, x0, ref, qw, gamma, offset, obs, obs_on, fixed, term);
    sqp_options(&opt, iopt, dopt);
    int max_sqp = iopt[IO_MAXSQP], warm = iopt[IO_WARM];
    if (initial_guess(&W, &P, &warm, X, U, lam, pi)) return OMF_NONFINITE;
    if (eval_model(&W, &P, X, U, &W.cur)) return OMF_NONFINITE;
    sqp_state_t st = {0};
    st.J = model_cost(&W, &P, &W.cur, &st.maxv, &st.tv);
    st.nu_pen = OMF_MERIT_MARGIN;
    for (int i = 0; i < (N + 1) * NX; ++i) st.nu_pen = fmax(st.nu_pen, 2.0 * fabs(pi[i]));
    int status = OMF_MAXITER, it;
    for (it = 0; it < max_sqp; ++it) {
        status = sqp_iteration(&W, &P, &opt, warm || it > 0, X, U, lam, pi, &st);
        if (status != OMF_MAXITER) {
            if (status == OMF_CONVERGED) ++it;
            break;
        }
    }
    if (status == OMF_MAXITER) it = max_sqp;
    if (!all_finite(X, (N + 1) * NX) || !all_finite(U, N * NU)) status = OMF_NONFINITE;
    write_info(info, status, it, &st);
    return status;
}

/* Evaluate cost and model at a given trajectory (for tests and diagnostics). */
int omf_evaluate(const int* iopt, const double* dopt, const double* ref, const double* qw,
                 const double* gamma, const double* offset, const double* obs, const int* obs_on,
                 const double* term, const double* X, const double* U, double* work, int* iwork,
                 double* info) {
    dims_t d;
    ws_t W;
    prob_t P;
    if (enter(iopt, &d, &W, work, iwork)) return OMF_BADDIMS;
    int zero_fixed[NU] = {0};
    prob_set(&P, iopt, dopt, X, ref, qw, gamma, offset, obs, obs_on, zero_fixed, term);
    if (eval_model(&W, &P, X, U, &W.cur)) return OMF_NONFINITE;
    double mv_ = 0.0, tv = 0.0, mg = 0.0;
    info[INF_COST] = model_cost(&W, &P, &W.cur, &mv_, &tv);
    info[INF_MAX_VIOL] = mv_;
    info[INF_TERM_VIOL] = tv;
    gap_norm1(&W, &W.cur, X, &mg);
    info[INF_GAP] = mg;
    return 0;
}

/* --- test entry points: the kernels on given data (tests/test_native_kernels.py) ------------ */

/* Solve the stages' KKT system min sum_k 0.5 dz_k^T Ht_k dz_k + qt_k^T dz_k subject to
   dx_{k+1} = A_k dx_k + B_k du_k + e_k, dx_0 = 0 by the Riccati recursion. Ht [(N+1) nz nz]
   (stage N: the nx x nx block, leading dimension nz), qt [(N+1) nz], A [N nx nx],
   B [N nx nu], e [N nx]; out: dz [(N+1) nz] and the dynamics multipliers dpi [(N+1) nx]
   (dpi_0 = 0). Returns 0, OMF_QPFAIL (not positive definite) or OMF_BADDIMS. */
int omf_test_riccati(int N, const double* A, const double* B, const double* Ht,
                     const double* qt, const double* e, double* dz, double* dpi, double* work,
                     int* iwork) {
    dims_t d;
    ws_t W;
    if (!dims_ok(N, NU, MM)) return OMF_BADDIMS;
    set_dims(&d, N);
    ws_bind(&W, &d, work, iwork);
    int nx = NX, nu = NU, nz = NZ;
    memcpy(W.cur.A, A, sizeof(double) * N * nx * nx);
    memcpy(W.cur.B, B, sizeof(double) * N * nx * nu);
    memcpy(W.Ht, Ht, sizeof(double) * (N + 1) * nz * nz);
    memcpy(W.qt, qt, sizeof(double) * (N + 1) * nz);
    memcpy(W.dyn, e, sizeof(double) * N * nx);
    if (riccati_factor(&W)) return OMF_QPFAIL;
    riccati_solve(&W);
    memcpy(dz, W.ddz, sizeof(double) * (N + 1) * nz);
    memcpy(dpi, W.dpi, sizeof(double) * (N + 1) * nx);
    return 0;
}

/* The inequality rows the solver builds at (X, U) (model evaluated there, no curvature):
   G [R nz], cv [R], rmask [R] in the solver's order, R = N (4 nu + M) + M + 1: per stage
   the lower and upper wheel bounds, the obstacle slots and the lower and upper wheel-rate
   rows, then the terminal obstacles and the terminal set. Arguments as for omf_solve; the
   rows are those of (X, U) as given (X[0] holds the applied command, as after the solver's
   initial guess). Returns 0, OMF_NONFINITE or OMF_BADDIMS. */
int omf_test_rows(const int* iopt, const double* dopt, const double* x0, const double* ref,
                  const double* qw, const double* gamma, const double* offset, const double* obs,
                  const int* obs_on, const int* fixed, const double* term, const double* X,
                  const double* U, double* G, double* cv, int* rmask, double* work, int* iwork) {
    dims_t d;
    ws_t W;
    prob_t P;
    if (enter(iopt, &d, &W, work, iwork)) return OMF_BADDIMS;
    prob_set(&P, iopt, dopt, x0, ref, qw, gamma, offset, obs, obs_on, fixed, term);
    if (eval_model(&W, &P, X, U, &W.cur)) return OMF_NONFINITE;
    build_rows(&W, &P, X, U, NULL, 0);
    int R = rows_total(&d);
    memcpy(G, W.G, sizeof(double) * R * NZ);
    memcpy(cv, W.cv, sizeof(double) * R);
    memcpy(rmask, W.rmask, sizeof(int) * R);
    return 0;
}

/* One predictor-corrector iteration of the interior-point method on a given QP: H [(N+1) nz
   nz], g [(N+1) nz], gap [N nx], A, B as for omf_test_riccati; rows G [R nz], cv [R],
   rmask [R] (0 off, 1 hard, 2 soft with L1 weight rho), R = N (4 nu + M) + M + 1 rows in
   the solver's order. The iterate dz [(N+1) nz], pi [(N+1) nx], t, lam, s, sig [R] is
   updated in place; step gets the direction (ddz, dpi, dt, dlam, ds, dsig, concatenated),
   stats the IPS_* values. dopt: DO_FRAC_BOUNDARY is used. Returns 0, OMF_QPFAIL or
   OMF_BADDIMS. */
int omf_test_ipm_iteration(int N, const double* dopt, double rho, const double* A,
                           const double* B, const double* H, const double* g, const double* gap,
                           const double* G, const double* cv, const int* rmask, double* dz,
                           double* pi, double* t, double* lam, double* s, double* sig,
                           double* step, double* stats, double* work, int* iwork) {
    dims_t d;
    ws_t W;
    if (!dims_ok(N, NU, MM)) return OMF_BADDIMS;
    set_dims(&d, N);
    ws_bind(&W, &d, work, iwork);
    int nx = NX, nu = NU, nz = NZ, R = rows_total(&d);
    size_t nzb = sizeof(double) * (N + 1) * nz, nxb = sizeof(double) * (N + 1) * nx;
    size_t rb = sizeof(double) * R;
    memcpy(W.cur.A, A, sizeof(double) * N * nx * nx);
    memcpy(W.cur.B, B, sizeof(double) * N * nx * nu);
    memcpy(W.H, H, nzb * nz);
    memcpy(W.g, g, nzb);
    memcpy(W.gap, gap, sizeof(double) * N * nx);
    memcpy(W.G, G, rb * nz);
    memcpy(W.cv, cv, rb);
    memcpy(W.rmask, rmask, sizeof(int) * R);
    index_rows(&W);
    memcpy(W.dz, dz, nzb);
    memcpy(W.pi, pi, nxb);
    memcpy(W.t, t, rb);
    memcpy(W.lam, lam, rb);
    memcpy(W.s, s, rb);
    memcpy(W.sig, sig, rb);
    int ncomp = ipm_ncomp(&W);
    double mu = ipm_mu(&W, ncomp);
    ipm_residuals(&W, &stats[IPS_RES_P], &stats[IPS_RES_D]);
    stats[IPS_MU] = mu;
    if (ipm_iteration(&W, rho, dopt[DO_FRAC_BOUNDARY], ncomp, mu, stats)) return OMF_QPFAIL;
    double* out = step;
    memcpy(out, W.ddz, nzb); out += (N + 1) * nz;
    memcpy(out, W.dpi, nxb); out += (N + 1) * nx;
    memcpy(out, W.dt_, rb); out += R;
    memcpy(out, W.dlam, rb); out += R;
    memcpy(out, W.ds, rb); out += R;
    memcpy(out, W.dsig, rb);
    memcpy(dz, W.dz, nzb);
    memcpy(pi, W.pi, nxb);
    memcpy(t, W.t, rb);
    memcpy(lam, W.lam, rb);
    memcpy(s, W.s, rb);
    memcpy(sig, W.sig, rb);
    return 0;
}
