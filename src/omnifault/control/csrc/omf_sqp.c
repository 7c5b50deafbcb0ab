/*
 * Structured Gauss-Newton SQP for the omnifault NMPC.
 *
 * The optimal control problem (multiple shooting, N stages) is
 *
 *   min   sum_k |r_k(x_k, u_k)|^2 + |r_N(x_N)|^2 + rho * sum_i s_i
 *   s.t.  x_{k+1} = f(x_k, u_k),   x_0 = x_init,
 *         -umax <= u_k <= umax   (hard),
 *         c_i(x_k) >= -s_i, s_i >= 0   (soft, exact L1 penalty).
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
 * All matrices are dense column-major: A[i + j * rows].
 */
#include <math.h>
#include <stddef.h>
#include <string.h>

#include "omf_model.h"

#define OMF_NQ 3

/* status codes (mirrored in Python) */
#define OMF_CONVERGED 0
#define OMF_MAXITER 1
#define OMF_LINESEARCH 2
#define OMF_QPFAIL 3
#define OMF_NONFINITE 4
#define OMF_BADDIMS 5

/* integer options */
enum {
    IO_N = 0, IO_NU, IO_M, IO_MAXSQP, IO_MAXIPM, IO_WARM, IO_TERM_ON, IO_MAXLS, IO_CURV, IO_LEN
};
/* real options */
enum {
    DO_TOL_DU = 0, /* step tolerance on wheel speeds [rad/s] */
    DO_TOL_DX,     /* step tolerance on states */
    DO_TOL_EQ,     /* dynamics gap tolerance */
    DO_TOL_MU,     /* interior-point complementarity tolerance */
    DO_RHO,        /* L1 slack weight (cost units per metre) */
    DO_DT,
    DO_RW,         /* input weight */
    DO_RDW,        /* input-rate weight */
    DO_UMAX,
    DO_DUAL_FLOOR, /* floor of warm-started interior-point duals/slacks */
    DO_LEN
};
/* info outputs */
enum {
    INF_STATUS = 0, INF_SQP_ITER, INF_IPM_ITER, INF_COST, INF_MAX_VIOL, INF_GAP, INF_STEP,
    INF_MERIT, INF_IPM_FAIL, INF_LS_STEPS, INF_TERM_VIOL, INF_LEN
};

/* The wheel count and the obstacle slots are compile-time constants (the generated model is
   specific to them anyway), so that every small dense loop has a fixed trip count. */
#ifndef OMF_NU
#error "compile with -DOMF_NU=<number of wheels> -DOMF_M=<obstacle slots>"
#endif
#define NU OMF_NU
#define NX (OMF_NQ + NU)
#define NZ (NX + NU)
#define NR (4 + 2 * NU)
#define NRT 4
#define MM OMF_M
#define NS (2 * NU + MM) /* inequality rows per stage: wheel bounds, obstacles */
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
        if (!(d > 1e-14)) return 1;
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

/* Python asks for the workspace sizes (doubles, ints) before calling omf_solve. */
int omf_work_size(int N, int nu, int M, long long* n_double, long long* n_int) {
    dims_t d;
    if (N < 1 || nu != NU || M != MM) return OMF_BADDIMS;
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

/* --- problem parameters ---------------------------------------------------------------- */

typedef struct {
    const double *x0, *ref, *qw, *gamma, *offset, *obs, *term;
    const int *obs_on, *fixed;
    double dt, rw, rdw, umax, rho;
    int term_on;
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
    arg[6] = P->obs;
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
    arg[3] = P->obs;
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
    if (!(nn > 0.5)) return; /* degenerate (at the centre) */
    nx_ /= nn;
    ny_ /= nn;
    double tx = -ny_, ty = nx_;
    int terminal_set = (k == W->d.N && q == MM);
    double d;
    if (terminal_set) {
        d = P->term[2] - W->cv[ri];
    } else {
        int m = (k < W->d.N) ? q - 2 * NU : q;
        d = W->cv[ri] + P->obs[3 * m + 2];
    }
    if (!(d > 1e-6)) return;
    double kappa = lam / d;
    if (terminal_set) kappa = -kappa;
    else {
        /* H_pp - kappa t t^T stays positive definite for kappa < 1 / (t^T H_pp^-1 t) */
        double a = H[0], b = H[1], c = H[1 + NZ];
        double det = a * c - b * b;
        if (!(det > 0.0)) return;
        double q = (c * tx * tx - 2.0 * b * tx * ty + a * ty * ty) / det;
        if (q > 0.0 && kappa > 0.5 / q) kappa = 0.5 / q;
    }
    H[0] -= kappa * tx * tx;
    H[1] -= kappa * tx * ty;
    H[NZ] -= kappa * tx * ty;
    H[1 + NZ] -= kappa * ty * ty;
}

/* Build the Gauss-Newton QP (in the step dz) at the current iterate. */
static void build_qp(ws_t* W, const prob_t* P, const double* X, const double* U,
                     const double* lam, int curvature) {
    const dims_t* d = &W->d;
    const lin_t* L = &W->cur;
    int nx = NX, nu = NU, nz = NZ, nr = NR, M = MM, N = d->N;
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
    /* rows */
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
            int nn = 0;
            if (mask)
                for (int i = 0; i < nz; ++i)
                    if (G[i] != 0.0) W->rnz[ri * nz + nn++] = i;
            W->rnn[ri] = nn;
            if (curvature && mask == 2 && lam[ri] > 0.0) add_curvature(W, P, k, q, ri, lam[ri]);
        }
    }
    W->nact = 0;
    for (int i = 0; i < rows_total(d); ++i)
        if (W->rmask[i]) W->act[W->nact++] = i;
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
        for (int i = 0; i < nu; ++i) Lk[i + i * nu] += 1e-10;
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

/* Interior-point solve of the QP built by build_qp. Iterates (dz, pi, t, lam, s, sig) are
   initialised by the caller (warm or cold). Returns the number of iterations, or -1 on
   failure. */
static int ipm_solve(ws_t* W, double rho, double tol_mu, int max_iter, double* mu_out) {
    const dims_t* d = &W->d;
    int N = d->N, nx = NX, nz = NZ, nu = NU;
    const lin_t* L = &W->cur;
    int ncomp = 0;
    const int nact = W->nact;
    const int* act = W->act;
    for (int a_ = 0; a_ < nact; ++a_) ncomp += (W->rmask[act[a_]] == 2) ? 2 : 1;
    double mu = 0.0;
    int it;
    for (it = 0; it < max_iter; ++it) {
        /* --- residuals ---------------------------------------------------------------- */
        double res_p = 0.0, res_d = 0.0;
        mu = 0.0;
        for (int a_ = 0; a_ < nact; ++a_) {
            int i = act[a_];
            int m = W->rmask[i];
            if (!m) continue;
            mu += W->lam[i] * W->t[i];
            if (m == 2) mu += W->sig[i] * W->s[i];
        }
        mu = ncomp ? mu / ncomp : 0.0;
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
            W->v[i] = rp; /* primal residual kept in v for now */
            if (fabs(rp) > res_p) res_p = fabs(rp);
        }
        for (int k = 1; k <= N; ++k)
            for (int i = 0; i < (k < N ? nz : nx); ++i)
                if (fabs(W->rd[k * nz + i]) > res_d) res_d = fabs(W->rd[k * nz + i]);
        for (int i = nx; i < nz; ++i)
            if (fabs(W->rd[i]) > res_d) res_d = fabs(W->rd[i]);
        if (!isfinite(mu) || !isfinite(res_p) || !isfinite(res_d)) return -1;
        if (mu <= tol_mu && res_p <= 1e-8 && res_d <= 1e-6) break;

        /* --- reduced Hessian ---------------------------------------------------------- */
        memcpy(W->Ht, W->H, sizeof(double) * (N + 1) * nz * nz);
        for (int a_ = 0; a_ < nact; ++a_) {
            int i = act[a_];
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
        if (riccati_factor(W)) return -1;

        /* --- predictor (affine) and corrector ---------------------------------------- */
        double sigma_c = 0.0;
        double alpha_p = 1.0, alpha_d = 1.0;
        for (int pass = 0; pass < 2; ++pass) {
            /* linear terms qt = rd - sum_rows G^T v_i */
            memcpy(W->qt, W->rd, sizeof(double) * (N + 1) * nz);
            for (int a_ = 0; a_ < nact; ++a_) {
                int i = act[a_];
                int m = W->rmask[i];
                if (!m) continue;
                double rp = W->v[i];
                double t = W->t[i], lam = W->lam[i];
                double a = lam / t;
                double rc1 = -lam * t, vv;
                if (pass == 1) rc1 += sigma_c * mu - W->dlam[i] * W->dt_[i];
                if (m == 1) {
                    vv = rc1 / t - a * rp;
                } else {
                    double s = W->s[i], sg = W->sig[i];
                    double b = sg / s, D = a + b;
                    double rc2 = -sg * s;
                    if (pass == 1) rc2 += sigma_c * mu - W->dsig[i] * W->ds[i];
                    double rs = rho - lam - sg;
                    double q = rc1 / t + rc2 / s - rs - a * rp;
                    vv = rc1 / t - a * rp - a * q / D;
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
                double rp = W->v[i];
                double t = W->t[i], lam = W->lam[i];
                double a = lam / t;
                double gdz = rowdot(W, i, W->ddz + k * nz);
                double rc1 = -lam * t;
                if (pass == 1) rc1 += sigma_c * mu - W->dlam[i] * W->dt_[i];
                double dts, dl;
                if (m == 1) {
                    dts = rp + gdz;
                    dl = (rc1 - lam * dts) / t;
                } else {
                    double s = W->s[i], sg = W->sig[i];
                    double b = sg / s, D = a + b;
                    double rc2 = -sg * s;
                    if (pass == 1) rc2 += sigma_c * mu - W->dsig[i] * W->ds[i];
                    double rs = rho - lam - sg;
                    double q = rc1 / t + rc2 / s - rs - a * rp;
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
            if (pass == 0) {
                /* affine complementarity */
                double mu_aff = 0.0;
                for (int a_ = 0; a_ < nact; ++a_) {
                    int i = act[a_];
                    int m = W->rmask[i];
                    if (!m) continue;
                    mu_aff += (W->lam[i] + ad * W->dlam[i]) * (W->t[i] + ap * W->dt_[i]);
                    if (m == 2) mu_aff += (W->sig[i] + ad * W->dsig[i]) * (W->s[i] + ap * W->ds[i]);
                }
                mu_aff = ncomp ? mu_aff / ncomp : 0.0;
                double ratio = (mu > 0.0) ? mu_aff / mu : 0.0;
                sigma_c = ratio * ratio * ratio;
                if (ncomp == 0) break; /* unconstrained: the affine step is exact */
            } else {
                alpha_p = fmin(1.0, 0.995 * ap);
                alpha_d = fmin(1.0, 0.995 * ad);
            }
        }
        if (ncomp == 0) alpha_p = alpha_d = 1.0;
        /* --- update ------------------------------------------------------------------ */
        for (int i = 0; i < (N + 1) * nz; ++i) W->dz[i] += alpha_p * W->ddz[i];
        for (int i = 0; i < (N + 1) * nx; ++i) W->pi[i] += alpha_d * W->dpi[i];
        for (int a_ = 0; a_ < nact; ++a_) {
            int i = act[a_];
            int m = W->rmask[i];
            if (!m) continue;
            W->t[i] += alpha_p * W->dt_[i];
            W->lam[i] += alpha_d * W->dlam[i];
            if (m == 2) {
                W->s[i] += alpha_p * W->ds[i];
                W->sig[i] += alpha_d * W->dsig[i];
            }
        }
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
        double l = lam_in ? lam_in[i] : 1.0;
        if (!(l > floor_)) l = floor_;
        if (m == 1) {
            W->t[i] = fmax(c, floor_);
            W->lam[i] = l;
        } else {
            if (l > 0.9 * rho) l = 0.9 * rho;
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

/*
 * Solve the NMPC problem.
 *   iopt, dopt : options (see enums)
 *   x0    [nx]       initial state (pose, previous command)
 *   ref   [(N+1)*3]  reference poses
 *   qw    [(N+1)*3]  diagonal tracking weights per stage (stage N: terminal)
 *   gamma, offset [nu]; obs [3*M] (x, y, inflated radius); obs_on [M]; fixed [nu]
 *   term  [3]        terminal set centre x, y and radius
 *   X [(N+1)*nx], U [N*nu]     in: initial guess (warm = 1) or previous solution to be
 *                              shifted by one stage (warm = 2; warm = 3: shifted, then the
 *                              states rolled out from the inputs), out: solution;
 *                              warm = 0: cold start from the inputs U rolled out
 *   lam [N*ns + nt], pi [(N+1)*nx]  in: dual guess (warm), out: multipliers
 *   work, iwork: workspace of omf_work_size; info [INF_LEN] out
 */
int omf_solve(const int* iopt, const double* dopt, const double* x0, const double* ref,
              const double* qw, const double* gamma, const double* offset, const double* obs,
              const int* obs_on, const int* fixed, const double* term, double* X, double* U,
              double* lam, double* pi, double* work, int* iwork, double* info) {
    dims_t d;
    ws_t W;
    prob_t P;
    int N = iopt[IO_N];
    if (N < 1 || iopt[IO_NU] != NU || iopt[IO_M] != MM) return OMF_BADDIMS;
    set_dims(&d, N);
    ws_bind(&W, &d, work, iwork);
    const int nx = NX, nz = NZ, nu = NU;
    int R = rows_total(&d);
    P.x0 = x0; P.ref = ref; P.qw = qw; P.gamma = gamma; P.offset = offset; P.obs = obs;
    P.term = term; P.obs_on = obs_on; P.fixed = fixed;
    P.dt = dopt[DO_DT]; P.rw = dopt[DO_RW]; P.rdw = dopt[DO_RDW]; P.umax = dopt[DO_UMAX];
    P.rho = dopt[DO_RHO]; P.term_on = iopt[IO_TERM_ON];
    /* the QP works with half the cost (0.5 |r|^2), so the slack weight is halved too */
    double rho_qp = 0.5 * P.rho;
    int max_sqp = iopt[IO_MAXSQP], max_ipm = iopt[IO_MAXIPM], warm = iopt[IO_WARM];
    int max_ls = iopt[IO_MAXLS];
    double floor_ = dopt[DO_DUAL_FLOOR];
    for (int i = 0; i < INF_LEN; ++i) info[i] = 0.0;

    if ((warm == 2 || warm == 3) && all_finite(X, (N + 1) * nx) && all_finite(U, N * nu)) {
        if (shift_guess(&W, &P, X, U, lam, pi)) warm = 0;
    }
    /* fixed inputs are exactly zero; the initial state is the measurement */
    for (int k = 0; k < N; ++k)
        for (int j = 0; j < nu; ++j) {
            if (fixed[j]) U[k * nu + j] = 0.0;
            double u = U[k * nu + j];
            if (!isfinite(u)) U[k * nu + j] = 0.0;
            else if (u > P.umax) U[k * nu + j] = P.umax;
            else if (u < -P.umax) U[k * nu + j] = -P.umax;
        }
    memcpy(X, x0, sizeof(double) * nx);
    if (!warm || warm == 3 || !all_finite(X, (N + 1) * nx)) {
        /* cold start, or warm == 3: the (shifted) inputs rolled out through the current model */
        if (rollout(&W, &P, X, U)) return OMF_NONFINITE;
        memset(lam, 0, sizeof(double) * R);
        memset(pi, 0, sizeof(double) * (N + 1) * nx);
    }
    if (eval_model(&W, &P, X, U, &W.cur)) return OMF_NONFINITE;
    double maxv = 0.0, tv = 0.0, maxgap = 0.0;
    double J = model_cost(&W, &P, &W.cur, &maxv, &tv);
    double nu_pen = 1.0; /* merit weight on the dynamics gaps */
    for (int i = 0; i < (N + 1) * nx; ++i) nu_pen = fmax(nu_pen, 2.0 * fabs(pi[i]));
    int status = OMF_MAXITER, ipm_total = 0, ls_total = 0, ipm_fail = 0;
    double step_inf = 0.0;
    int it;
    for (it = 0; it < max_sqp; ++it) {
        if (!isfinite(J)) {
            status = OMF_NONFINITE;
            break;
        }
        build_qp(&W, &P, X, U, lam, iopt[IO_CURV]);
        ipm_init(&W, warm || it > 0 ? lam : NULL, pi, rho_qp, floor_);
        double mu = 0.0;
        int nit = ipm_solve(&W, rho_qp, dopt[DO_TOL_MU], max_ipm, &mu);
        if (nit < 0) {
            status = OMF_QPFAIL;
            break;
        }
        ipm_total += nit;
        if (nit >= max_ipm) ipm_fail += 1;
        /* multipliers of the QP are the new NLP multiplier estimates (in units of the
           full cost: the QP is scaled by one half) */
        double pimax = 0.0;
        for (int i = 0; i < (N + 1) * nx; ++i) pimax = fmax(pimax, fabs(W.pi[i]));
        nu_pen = fmax(nu_pen, 1.2 * 2.0 * pimax + 1.0);
        /* merit and its predicted decrease */
        double g1 = gap_norm1(&W, &W.cur, X, &maxgap);
        double phi0 = J + nu_pen * g1;
        /* model decrease: -(2 g^T dz + dz^T H dz) for the quadratic part (full-cost units),
           the soft penalty difference and the gap reduction */
        double qdec = 0.0;
        for (int k = 0; k <= N; ++k) {
            const double* dzk = W.dz + k * nz;
            double* Hd = W.tmp1;
            mv(nz, nz, W.H + k * nz * nz, dzk, Hd);
            for (int i = 0; i < nz; ++i) qdec -= 2.0 * W.g[k * nz + i] * dzk[i] + Hd[i] * dzk[i];
        }
        for (int i = 0; i < R; ++i) {
            if (W.rmask[i] != 2) continue;
            int k = i / NS;
            double c0 = W.cv[i], c1 = c0 + rowdot(&W, i, W.dz + k * nz);
            qdec += P.rho * (fmax(0.0, -c0) - fmax(0.0, -c1));
        }
        qdec += nu_pen * g1;
        /* step size (inf-norm) for the convergence test */
        double su = 0.0, sx = 0.0;
        for (int k = 0; k <= N; ++k) {
            for (int i = 0; i < OMF_NQ; ++i) sx = fmax(sx, fabs(W.dz[k * nz + i]));
            if (k < N)
                for (int i = 0; i < nu; ++i) su = fmax(su, fabs(W.dz[k * nz + nx + i]));
        }
        /* backtracking line search */
        double alpha = 1.0, Jt = J, vt = 0.0, tvt = 0.0;
        int accepted = 0;
        for (int ls = 0; ls <= max_ls; ++ls) {
            for (int k = 0; k <= N; ++k) {
                for (int i = 0; i < nx; ++i)
                    W.Xt[k * nx + i] = X[k * nx + i] + alpha * W.dz[k * nz + i];
                if (k < N)
                    for (int i = 0; i < nu; ++i)
                        W.Ut[k * nu + i] = U[k * nu + i] + alpha * W.dz[k * nz + nx + i];
            }
            memcpy(W.Xt, x0, sizeof(double) * nx);
            for (int k = 0; k < N; ++k)
                for (int j = 0; j < nu; ++j) {
                    if (fixed[j]) W.Ut[k * nu + j] = 0.0;
                    double u = W.Ut[k * nu + j];
                    if (u > P.umax) W.Ut[k * nu + j] = P.umax;
                    if (u < -P.umax) W.Ut[k * nu + j] = -P.umax;
                }
            if (eval_model(&W, &P, W.Xt, W.Ut, &W.trial)) {
                alpha *= 0.5;
                continue;
            }
            Jt = model_cost(&W, &P, &W.trial, &vt, &tvt);
            double gt = gap_norm1(&W, &W.trial, W.Xt, NULL);
            double phit = Jt + nu_pen * gt;
            ls_total += (ls > 0);
            if (isfinite(phit) &&
                (phit <= phi0 - 1e-4 * alpha * fmax(qdec, 0.0) || qdec <= 1e-12 * (1.0 + J))) {
                accepted = 1;
                break;
            }
            alpha *= 0.5;
        }
        if (!accepted) {
            status = OMF_LINESEARCH;
            break;
        }
        memcpy(X, W.Xt, sizeof(double) * (N + 1) * nx);
        memcpy(U, W.Ut, sizeof(double) * N * nu);
        {
            lin_t tmp = W.cur;
            W.cur = W.trial;
            W.trial = tmp;
        }
        J = Jt;
        maxv = vt;
        tv = tvt;
        /* multipliers: convex combination towards the QP's */
        for (int i = 0; i < R; ++i) lam[i] = (1.0 - alpha) * lam[i] + alpha * W.lam[i];
        for (int i = 0; i < (N + 1) * nx; ++i) pi[i] = (1.0 - alpha) * pi[i] + alpha * W.pi[i];
        step_inf = alpha * fmax(su, sx);
        gap_norm1(&W, &W.cur, X, &maxgap);
        if (su <= dopt[DO_TOL_DU] && sx <= dopt[DO_TOL_DX] && maxgap <= dopt[DO_TOL_EQ]) {
            status = OMF_CONVERGED;
            ++it;
            break;
        }
    }
    if (status == OMF_MAXITER) it = max_sqp;
    if (!all_finite(X, (N + 1) * nx) || !all_finite(U, N * nu)) status = OMF_NONFINITE;
    info[INF_STATUS] = status;
    info[INF_SQP_ITER] = it;
    info[INF_IPM_ITER] = ipm_total;
    info[INF_COST] = J;
    info[INF_MAX_VIOL] = maxv;
    info[INF_GAP] = maxgap;
    info[INF_STEP] = step_inf;
    info[INF_MERIT] = nu_pen;
    info[INF_IPM_FAIL] = ipm_fail;
    info[INF_LS_STEPS] = ls_total;
    info[INF_TERM_VIOL] = tv;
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
    int N = iopt[IO_N];
    if (N < 1 || iopt[IO_NU] != NU || iopt[IO_M] != MM) return OMF_BADDIMS;
    set_dims(&d, N);
    ws_bind(&W, &d, work, iwork);
    int zero_fixed[64] = {0};
    P.x0 = X; P.ref = ref; P.qw = qw; P.gamma = gamma; P.offset = offset; P.obs = obs;
    P.term = term; P.obs_on = obs_on; P.fixed = zero_fixed;
    P.dt = dopt[DO_DT]; P.rw = dopt[DO_RW]; P.rdw = dopt[DO_RDW]; P.umax = dopt[DO_UMAX];
    P.rho = dopt[DO_RHO]; P.term_on = iopt[IO_TERM_ON];
    if (eval_model(&W, &P, X, U, &W.cur)) return OMF_NONFINITE;
    double mv_ = 0.0, tv = 0.0, mg = 0.0;
    info[INF_COST] = model_cost(&W, &P, &W.cur, &mv_, &tv);
    info[INF_MAX_VIOL] = mv_;
    info[INF_TERM_VIOL] = tv;
    gap_norm1(&W, &W.cur, X, &mg);
    info[INF_GAP] = mg;
    return 0;
}
