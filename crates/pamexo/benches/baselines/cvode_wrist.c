/* Outside baseline for `cargo bench`: the same equations and parameters as pamexo's wrist
 * model, integrated by SUNDIALS CVODE (BDF, Newton, dense direct solver), restarted at every
 * valve switch (CVodeReInit) with the switch as stop time.
 *
 * Equations (the paper's numbering, docs/model.md conventions, SI units):
 *   orifice Eqs. (1)-(2) with C*A, linear regularisation above r_lin;
 *   chamber Eqs. (5)-(6): dP/dt = k (R T m_dot - P dV/dt) / V, k by flow direction;
 *   volume Eq. (7): V = L (B^2 - L^2) / (4 pi n^2) + V_dead;
 *   Sarosi Eq. (3), clamped at 0; joint Eq. (11).
 *
 * usage: cvode_wrist <params.txt> <solution-out.txt | ->  ("-": solve, write nothing)
 * prints: "median_seconds <s> steps <n> rhs <n>" */
#include <cvode/cvode.h>
#include <math.h>
#include <nvector/nvector_serial.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sunlinsol/sunlinsol_dense.h>
#include <sunmatrix/sunmatrix_dense.h>
#include <time.h>

#define MAXM 4
#define MAXD 2
#define MAXS 4096

typedef struct {
  int nd, nm;
  double R, gamma, patm, psup, T, kc, kd, kb, rlin;
  double I[MAXD], Bv[MAXD], Bj[MAXD], kj[MAXD];
  double L0[MAXM], B[MAXM], n[MAXM], Vd[MAXM], eps_m[MAXM], arm[MAXM][MAXD], count[MAXM];
  double ca_c[MAXM], ca_d[MAXM], sa[MAXM], sb[MAXM], sc[MAXM], sd[MAXM], se[MAXM], sf[MAXM];
  int ns;
  double st[MAXS];
  int state[MAXS][MAXM];
  double t_end, dt;
  double y0[MAXD * 2 + MAXM];
  double rtol, atol_a, atol_w, atol_p;
  int reps;
  /* derived */
  double bstar, ks, ku, Lm[MAXM], vfloor[MAXM], lin[2][MAXM];
  const int *valves;
} Model;

static double shape(const Model *m, double r) {
  if (r <= m->bstar) return m->ks;
  double g = m->gamma;
  double tail = 1.0 - pow(r, (g - 1.0) / g);
  if (tail < 0) tail = 0;
  return m->ku * pow(r, 1.0 / g) * sqrt(tail);
}

/* signed mass flow a -> b through C*A */
static double flow(const Model *m, double ca, double pa, double pb) {
  double sgn = 1.0, pu = pa, pd = pb;
  if (pa < pb) { sgn = -1.0; pu = pb; pd = pa; }
  if (pu <= 0) return 0;
  double r = pd / pu;
  double phi = (m->rlin > 0 && r > m->rlin) ? shape(m, m->rlin) * (1.0 - r) / (1.0 - m->rlin) : shape(m, r);
  return sgn * ca / sqrt(m->T) * pu * phi;
}

static int rhs(sunrealtype t, N_Vector yv, N_Vector dyv, void *user) {
  (void)t;
  const Model *m = (const Model *)user;
  const double *y = N_VGetArrayPointer(yv);
  double *dy = N_VGetArrayPointer(dyv);
  double tau[MAXD] = {0, 0};
  int nd = m->nd;
  for (int i = 0; i < m->nm; i++) {
    double L = m->Lm[i], Ld = 0;
    for (int k = 0; k < nd; k++) { L -= m->arm[i][k] * y[2 * k]; Ld -= m->arm[i][k] * y[2 * k + 1]; }
    double P = y[2 * nd + i];
    double c4 = 4.0 * M_PI * m->n[i] * m->n[i];
    double V = L * (m->B[i] * m->B[i] - L * L) / c4 + m->Vd[i];
    double Vdot = (m->B[i] * m->B[i] - 3 * L * L) / c4 * Ld;
    if (V < m->vfloor[i]) { V = m->vfloor[i]; Vdot = 0; }
    double md = 0;
    int s = m->valves[i];
    if (s == 1) md = flow(m, m->ca_c[i], m->psup, P);
    else if (s == -1) md = -flow(m, m->ca_d[i], P, m->patm);
    double k = (s == 0) ? m->kb : (md > 0 ? m->kc : (md < 0 ? m->kd : m->kb));
    dy[2 * nd + i] = k * (m->R * m->T * md - P * Vdot) / V;
    double eps = (m->L0[i] - L) / m->L0[i];
    double pg = P - m->patm;
    double F = (m->sa[i] * pg + m->sb[i]) * exp(m->sc[i] * eps) + m->sd[i] * pg * eps + m->se[i] * pg + m->sf[i];
    if (F < 0) F = 0;
    for (int kk = 0; kk < nd; kk++) tau[kk] += m->count[i] * m->arm[i][kk] * F;
  }
  for (int k = 0; k < nd; k++) {
    dy[2 * k] = y[2 * k + 1];
    dy[2 * k + 1] = (tau[k] - (m->Bv[k] + m->Bj[k]) * y[2 * k + 1] - m->kj[k] * y[2 * k]) / m->I[k];
  }
  return 0;
}

static void expect(FILE *f, const char *key) {
  char buf[64];
  if (fscanf(f, "%63s", buf) != 1 || strcmp(buf, key) != 0) {
    fprintf(stderr, "params: expected %s, got %s\n", key, buf);
    exit(2);
  }
}

static double rd(FILE *f) {
  double v;
  if (fscanf(f, "%lf", &v) != 1) { fprintf(stderr, "params: number expected\n"); exit(2); }
  return v;
}

static int cmp(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return (x > y) - (x < y);
}

int main(int argc, char **argv) {
  if (argc != 3) { fprintf(stderr, "usage: cvode_wrist params.txt out.txt\n"); return 2; }
  FILE *f = fopen(argv[1], "r");
  if (!f) { perror(argv[1]); return 2; }
  static Model m;
  expect(f, "dims"); m.nd = (int)rd(f); m.nm = (int)rd(f);
  expect(f, "gas"); m.R = rd(f); m.gamma = rd(f);
  expect(f, "env"); m.patm = rd(f); m.psup = rd(f); m.T = rd(f);
  expect(f, "poly"); m.kc = rd(f); m.kd = rd(f); m.kb = rd(f);
  expect(f, "reg"); m.rlin = rd(f);
  for (int k = 0; k < m.nd; k++) { expect(f, "joint"); m.I[k] = rd(f); m.Bv[k] = rd(f); m.Bj[k] = rd(f); m.kj[k] = rd(f); }
  for (int i = 0; i < m.nm; i++) {
    expect(f, "muscle");
    m.L0[i] = rd(f); m.B[i] = rd(f); m.n[i] = rd(f); m.Vd[i] = rd(f); m.eps_m[i] = rd(f);
    m.arm[i][0] = rd(f); m.arm[i][1] = rd(f); m.count[i] = rd(f); m.ca_c[i] = rd(f); m.ca_d[i] = rd(f);
    m.sa[i] = rd(f); m.sb[i] = rd(f); m.sc[i] = rd(f); m.sd[i] = rd(f); m.se[i] = rd(f); m.sf[i] = rd(f);
  }
  expect(f, "switches"); m.ns = (int)rd(f);
  for (int s = 0; s < m.ns; s++) { m.st[s] = rd(f); for (int i = 0; i < m.nm; i++) m.state[s][i] = (int)rd(f); }
  expect(f, "grid"); m.t_end = rd(f); m.dt = rd(f);
  int n = 2 * m.nd + m.nm;
  expect(f, "y0"); for (int i = 0; i < n; i++) m.y0[i] = rd(f);
  expect(f, "tol"); m.rtol = rd(f); m.atol_a = rd(f); m.atol_w = rd(f); m.atol_p = rd(f);
  expect(f, "reps"); m.reps = (int)rd(f);
  fclose(f);

  double g = m.gamma;
  m.bstar = pow(2.0 / (g + 1.0), g / (g - 1.0));
  m.ks = sqrt(g / m.R * pow(2.0 / (g + 1.0), (g + 1.0) / (g - 1.0)));
  m.ku = sqrt(2.0 * g / (m.R * (g - 1.0)));
  for (int i = 0; i < m.nm; i++) {
    m.Lm[i] = m.L0[i] * (1.0 - m.eps_m[i]);
    double c4 = 4.0 * M_PI * m.n[i] * m.n[i];
    double vrest = m.L0[i] * (m.B[i] * m.B[i] - m.L0[i] * m.L0[i]) / c4;
    m.vfloor[i] = 1e-3 * vrest + m.Vd[i];
  }

  int rows = (int)floor(m.t_end / m.dt * (1.0 + 1e-12)) + 1;
  double *out = malloc(sizeof(double) * rows * n);
  double *times = malloc(sizeof(double) * m.reps);
  long steps = 0, nfe = 0;

  SUNContext ctx;
  SUNContext_Create(NULL, &ctx);
  N_Vector y = N_VNew_Serial(n, ctx);
  N_Vector abstol = N_VNew_Serial(n, ctx);
  double *av = N_VGetArrayPointer(abstol);
  for (int k = 0; k < m.nd; k++) { av[2 * k] = m.atol_a; av[2 * k + 1] = m.atol_w; }
  for (int i = 0; i < m.nm; i++) av[2 * m.nd + i] = m.atol_p;
  SUNMatrix A = SUNDenseMatrix(n, n, ctx);
  SUNLinearSolver LS = SUNLinSol_Dense(y, A, ctx);

  for (int rep = 0; rep < m.reps; rep++) {
    struct timespec t0, t1;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    double *yy = N_VGetArrayPointer(y);
    for (int i = 0; i < n; i++) yy[i] = m.y0[i];
    void *mem = CVodeCreate(CV_BDF, ctx);
    CVodeInit(mem, rhs, 0.0, y);
    CVodeSVtolerances(mem, m.rtol, abstol);
    CVodeSetUserData(mem, &m);
    CVodeSetLinearSolver(mem, LS, A);
    CVodeSetMaxNumSteps(mem, 10000000);
    int row = 0;
    steps = 0; nfe = 0;
    for (int s = 0; s < m.ns; s++) {
      double ta = m.st[s];
      if (ta >= m.t_end && s > 0) break;
      double tb = (s + 1 < m.ns && m.st[s + 1] < m.t_end) ? m.st[s + 1] : m.t_end;
      int last = tb >= m.t_end;
      m.valves = m.state[s];
      if (s > 0) CVodeReInit(mem, ta, y);
      CVodeSetStopTime(mem, tb);
      double slack = 1e-12 * (fabs(tb) > 1 ? fabs(tb) : 1);
      while (row < rows) {
        double tout = row * m.dt;
        if (last ? tout > tb + slack : tout >= tb - slack) break;
        if (tout <= ta + slack) {
          memcpy(out + row * n, yy, sizeof(double) * n);
        } else {
          double tret;
          /* CV_NORMAL returns the interpolated solution at tout in y */
          int flag = CVode(mem, tout, y, &tret, CV_NORMAL);
          if (flag < 0) { fprintf(stderr, "CVode failed %d at %g\n", flag, tret); return 1; }
          memcpy(out + row * n, yy, sizeof(double) * n);
        }
        row++;
      }
      /* reach the switch exactly */
      double tret;
      if (tb > ta) {
        double tcur; CVodeGetCurrentTime(mem, &tcur);
        if (tcur < tb - slack) {
          int flag = CVode(mem, tb, y, &tret, CV_NORMAL);
          if (flag < 0) { fprintf(stderr, "CVode failed %d at %g\n", flag, tret); return 1; }
        } else {
          CVodeGetDky(mem, tb, 0, y);
        }
      }
      long st_, fe_;
      CVodeGetNumSteps(mem, &st_);
      CVodeGetNumRhsEvals(mem, &fe_);
      steps += st_; nfe += fe_;
      if (last) break;
    }
    CVodeFree(&mem);
    clock_gettime(CLOCK_MONOTONIC, &t1);
    times[rep] = (t1.tv_sec - t0.tv_sec) + 1e-9 * (t1.tv_nsec - t0.tv_nsec);
  }
  qsort(times, m.reps, sizeof(double), cmp);
  /* out.txt "-": solve without writing (the whole-process comparison with `--no-trace`) */
  if (strcmp(argv[2], "-") != 0) {
    FILE *o = fopen(argv[2], "w");
    if (!o) { perror(argv[2]); return 2; }
    for (int r = 0; r < rows; r++) {
      for (int i = 0; i < n; i++) fprintf(o, i ? " %.17g" : "%.17g", out[r * n + i]);
      fprintf(o, "\n");
    }
    fclose(o);
  }
  printf("median_seconds %.9g steps %ld rhs %ld\n", times[m.reps / 2], steps, nfe);
  return 0;
}
