// OSQP's embedded solver (code generation, mode 2) for the dense TSC QP of paper Sec. IV-B:
//   min 1/2 x' P x + q' x  s.t.  l <= A x <= u,  x = tau (10 actuated joints),
// one generated workspace per number of stance feet (m = 10 + 9 n_feet rows). The same
// algorithm, settings and warm start as downstep_controller.qp_solver.DenseQPSolver (the osqp
// wheel through Python), without Python in the loop. Usable from other C++ files.
#pragma once

#include <memory>
#include <vector>

namespace downstep_tsc_core {

// OSQP's status_val (osqp_api_constants.h) and this solver's own codes.
constexpr int kQPSolved = 1;
constexpr int kQPSolvedInaccurate = 2;
constexpr int kQPPrimalInfeasible = 3;  // also: some lower bound above its upper bound
constexpr int kQPMaxIter = 7;
constexpr int kQPInvalidData = -100;  // non-finite P, q, A or bounds (qp_solver.STATUS_EXCEPTION)

// The settings ControllerParams exposes and those DenseQPSolver fixes. max_iter, eps_abs,
// eps_rel, rho, warm_starting and check_termination can change at run time; polish and
// adaptive_rho are fixed when the workspace is generated (EmbeddedQP refuses other values).
struct EmbeddedQPSettings {
  int max_iter = 200;          // bounded iterations per solve [-]
  double eps_abs = 1e-5;       // [-]
  double eps_rel = 1e-5;       // [-]
  double rho = 0.1;            // initial ADMM step (osqp_update_rho) [-]
  bool polish = false;         // must be false: embedded OSQP has no polishing
  bool warm_starting = true;   // [-]
  bool adaptive_rho = true;    // fixed at generation: every 50 iterations [-]
  int check_termination = 5;   // check the residuals every this many iterations [-]
  double accept_prim_res = 1.0;  // a 2 / 7 result is usable below this primal residual [N, N m]
};

struct EmbeddedQPResult {
  int status = 0;             // kQP* above (OSQP's status_val, or kQPInvalidData)
  int iterations = 0;         // ADMM iterations (0 when the data were refused)
  double prim_res = 0.0;      // primal residual of the returned iterate [N, N m]
  double dual_res = 0.0;      // dual residual [-]
  bool usable = false;        // solved, or 2 / 7 with prim_res < accept_prim_res, and finite
  double solve_time_s = 0.0;  // update + warm start + solve, wall time [s]
  const double* x = nullptr;  // n values: the last iterate (owned by the EmbeddedQP, valid until
                              // its next solve); use it only when `usable`
};

struct WorkspaceSlot;  // qp.cpp: one generated workspace and which EmbeddedQP holds it

// One embedded workspace's QP. The generated workspace is a set of C globals; several
// EmbeddedQP of the same size may exist (two controllers in one process): each keeps its own
// copy of the workspace's state and swaps it in when it solves after another one did (a copy
// of 18-24 kB, only on a change of owner). Solves of one size are serialised by a mutex.
class EmbeddedQP {
 public:
  // Throws std::invalid_argument for an n_feet without a workspace or invalid settings.
  explicit EmbeddedQP(int n_feet, const EmbeddedQPSettings& settings = {});
  ~EmbeddedQP();
  EmbeddedQP(const EmbeddedQP&) = delete;
  EmbeddedQP& operator=(const EmbeddedQP&) = delete;

  int n() const { return n_; }
  int m() const { return m_; }
  int n_feet() const { return n_feet_; }
  const EmbeddedQPSettings& settings() const { return settings_; }

  // Applies the run-time settings (osqp_update_settings, osqp_update_rho when rho changes).
  void update_settings(const EmbeddedQPSettings& settings);

  // P: n x n, row-major (only the upper triangle is read); q: n; A: m x n, column-major;
  // l, u: m (clipped to +-OSQP_INFTY); x_warm: n, or nullptr for this solver's last usable x.
  // The dual warm start is the last usable solution's y. A lower bound above its upper bound
  // gives kQPPrimalInfeasible without touching the workspace.
  EmbeddedQPResult solve(const double* P, const double* q, const double* A, const double* l,
                         const double* u, const double* x_warm = nullptr);

 private:
  void activate();  // make the generated globals hold this instance's state
  void apply_settings(const EmbeddedQPSettings& settings);

  int n_feet_, n_, m_;
  EmbeddedQPSettings settings_;
  WorkspaceSlot* slot_;
  std::vector<unsigned char> state_;  // this instance's workspace state while another holds it
  std::vector<double> Px_, l_, u_, x_last_, y_last_, x_out_;
};

// The (n_feet, n, m) of every workspace compiled in.
std::vector<std::vector<int>> embedded_qp_sizes();

}  // namespace downstep_tsc_core
