/*
 * Interface of the omnifault structured SQP (omf_sqp.c): status codes, warm-start modes,
 * option and info indices, dimension limits and the exported functions.
 *
 * Every enumeration here is mirrored by an IntEnum in omnifault/control/codes.py; a test
 * (tests/test_native_codes.py) parses this file and checks that both sides agree, member by
 * member. Values are written out so that the file reads as the table it is.
 */
#ifndef OMF_SQP_H
#define OMF_SQP_H

/* Status codes returned by omf_solve (and written to info[INF_STATUS]). */
enum omf_status {
    OMF_CONVERGED = 0,  /* step and dynamics-gap tolerances met */
    OMF_MAXITER = 1,    /* SQP iteration limit reached */
    OMF_LINESEARCH = 2, /* no step satisfied the merit decrease condition */
    OMF_QPFAIL = 3,     /* the interior-point QP solve failed (non-finite, factorisation) */
    OMF_NONFINITE = 4,  /* the model returned non-finite values */
    OMF_BADDIMS = 5     /* dimensions do not match the compiled library or are out of range */
};

/* Initial guess of omf_solve (iopt[IO_WARM]). */
enum omf_warm {
    OMF_WARM_COLD = 0,   /* inputs U (clipped) rolled out from x0; duals zero */
    OMF_WARM_GUESS = 1,  /* X, U, lam, pi used as given */
    OMF_WARM_SHIFT = 2,  /* the previous solution shifted by one stage (primal and dual) */
    OMF_WARM_ROLLOUT = 3 /* shifted, then the states rolled out from the shifted inputs */
};

/* Integer options (iopt). */
enum omf_int_option {
    IO_N = 0,       /* horizon N, 1 <= N <= OMF_MAX_N */
    IO_NU = 1,      /* number of wheels: must equal the compiled OMF_NU */
    IO_M = 2,       /* obstacle slots: must equal the compiled OMF_M */
    IO_MAXSQP = 3,  /* SQP iterations */
    IO_MAXIPM = 4,  /* interior-point iterations per QP */
    IO_WARM = 5,    /* initial guess, enum omf_warm */
    IO_TERM_ON = 6, /* 1: the soft terminal set is enabled */
    IO_MAXLS = 7,   /* backtracking steps per SQP iteration */
    IO_CURV = 8,    /* 1: add the convexified curvature of active obstacle rows */
    IO_RATE_ON = 9, /* 1: hard wheel-rate rows |u_k - u_{k-1}| <= DO_DU_MAX (u_{-1} = x0[3:]) */
    IO_LEN = 10
};

/* Real options (dopt). */
enum omf_real_option {
    DO_TOL_DU = 0,         /* SQP step tolerance on wheel speeds [rad/s] */
    DO_TOL_DX = 1,         /* SQP step tolerance on poses [m, rad] */
    DO_TOL_EQ = 2,         /* dynamics gap tolerance [m, rad, rad/s] */
    DO_TOL_MU = 3,         /* interior-point complementarity tolerance */
    DO_RHO = 4,            /* L1 slack weight [cost per m] */
    DO_DT = 5,             /* sampling time [s] */
    DO_RW = 6,             /* input weight [(rad/s)^-2] */
    DO_RDW = 7,            /* input-rate weight [(rad/s)^-2] */
    DO_UMAX = 8,           /* wheel-speed bound [rad/s] */
    DO_DUAL_FLOOR = 9,     /* floor of warm-started interior-point slacks and duals */
    DO_ARMIJO = 10,        /* sufficient-decrease constant c1 of the merit line search */
    DO_LS_BACKTRACK = 11,  /* step reduction factor of the line search, in (0, 1) */
    DO_FRAC_BOUNDARY = 12, /* interior-point fraction to the boundary, in (0, 1) */
    DO_TOL_QP_PRIMAL = 13, /* interior-point primal residual tolerance */
    DO_TOL_QP_DUAL = 14,   /* interior-point dual (stationarity) residual tolerance */
    DO_DU_MAX = 15,        /* largest change of a wheel command per stage [rad/s] (IO_RATE_ON) */
    DO_LEN = 16
};

/* Info outputs (info). */
enum omf_info {
    INF_STATUS = 0,    /* enum omf_status */
    INF_SQP_ITER = 1,  /* SQP iterations */
    INF_IPM_ITER = 2,  /* interior-point iterations, summed over the SQP iterations */
    INF_COST = 3,      /* cost of the returned trajectory (with the L1 penalty) */
    INF_MAX_VIOL = 4,  /* largest obstacle violation [m] */
    INF_GAP = 5,       /* largest dynamics gap */
    INF_STEP = 6,      /* inf-norm of the last accepted step */
    INF_MERIT = 7,     /* merit weight on the dynamics gaps */
    INF_IPM_FAIL = 8,  /* QPs that hit the interior-point iteration limit */
    INF_LS_STEPS = 9,  /* backtracking steps, summed */
    INF_TERM_VIOL = 10, /* terminal-set violation [m] */
    INF_LEN = 11
};

/* Run-time dimension limits (checked by every entry point; BADDIMS outside them). */
#define OMF_MAX_N 2000 /* longest horizon */
#define OMF_MAX_M 64   /* most obstacle slots */

/* Test statistics of omf_test_ipm_iteration (stats). */
enum omf_ipm_stat {
    IPS_MU = 0,      /* complementarity at the given iterate */
    IPS_RES_P = 1,   /* primal residual (inf-norm) at the given iterate */
    IPS_RES_D = 2,   /* dual residual (inf-norm) at the given iterate */
    IPS_SIGMA = 3,   /* centring parameter of the corrector */
    IPS_ALPHA_P = 4, /* primal step length */
    IPS_ALPHA_D = 5, /* dual step length */
    IPS_LEN = 6
};

int omf_work_size(int N, int nu, int M, long long* n_double, long long* n_int);

/* obs (omf_solve, omf_evaluate, omf_test_rows): N + 1 blocks, stage k = 0..N, of the M slots
   [x, y, inflated radius], column-major 3 x M per block (stage k's obstacles at its time). */

int omf_solve(const int* iopt, const double* dopt, const double* x0, const double* ref,
              const double* qw, const double* gamma, const double* offset, const double* obs,
              const int* obs_on, const int* fixed, const double* term, double* X, double* U,
              double* lam, double* pi, double* work, int* iwork, double* info);

int omf_evaluate(const int* iopt, const double* dopt, const double* ref, const double* qw,
                 const double* gamma, const double* offset, const double* obs, const int* obs_on,
                 const double* term, const double* X, const double* U, double* work, int* iwork,
                 double* info);

int omf_test_riccati(int N, const double* A, const double* B, const double* Ht,
                     const double* qt, const double* e, double* dz, double* dpi, double* work,
                     int* iwork);

int omf_test_rows(const int* iopt, const double* dopt, const double* x0, const double* ref,
                  const double* qw, const double* gamma, const double* offset, const double* obs,
                  const int* obs_on, const int* fixed, const double* term, const double* X,
                  const double* U, double* G, double* cv, int* rmask, double* work, int* iwork);

int omf_test_ipm_iteration(int N, const double* dopt, double rho, const double* A,
                           const double* B, const double* H, const double* g, const double* gap,
                           const double* G, const double* cv, const int* rmask, double* dz,
                           double* pi, double* t, double* lam, double* s, double* sig,
                           double* step, double* stats, double* work, int* iwork);

#endif /* OMF_SQP_H */
