// OSQP's embedded solver for the dense TSC QP (paper Sec. IV-B), and its Python binding.
#include "qp.h"

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <mutex>
#include <stdexcept>
#include <string>

#include "bindings.h"
#include "osqp.h"
#include "osqp_workspaces.h"

namespace py = pybind11;

namespace downstep_tsc_core {

struct WorkspaceSlot {
  const TscOsqpWorkspace* ws = nullptr;
  std::size_t state_size = 0;
  std::vector<unsigned char> pristine;  // the generated state, before any solve
  EmbeddedQP* owner = nullptr;          // whose state the globals hold (nullptr: nobody's)
  std::mutex mutex;
};

namespace {

void save_state(const TscOsqpWorkspace& ws, unsigned char* out) {
  for (int k = 0; k < *ws.n_regions; ++k) {
    std::memcpy(out, ws.regions[k].ptr, ws.regions[k].size);
    out += ws.regions[k].size;
  }
}

void load_state(const TscOsqpWorkspace& ws, const unsigned char* in) {
  for (int k = 0; k < *ws.n_regions; ++k) {
    std::memcpy(ws.regions[k].ptr, in, ws.regions[k].size);
    in += ws.regions[k].size;
  }
}

// One slot per generated workspace; built on first use, which is before any solve (only
// EmbeddedQP touches the workspaces), so `pristine` is the generated state.
std::vector<WorkspaceSlot>& slots() {
  static std::vector<WorkspaceSlot> all = [] {
    std::vector<WorkspaceSlot> v(tsc_osqp_n_workspaces);
    for (int i = 0; i < tsc_osqp_n_workspaces; ++i) {
      const TscOsqpWorkspace& ws = tsc_osqp_workspaces[i];
      v[i].ws = &ws;
      for (int k = 0; k < *ws.n_regions; ++k) v[i].state_size += ws.regions[k].size;
      v[i].pristine.resize(v[i].state_size);
      save_state(ws, v[i].pristine.data());
    }
    return v;
  }();
  return all;
}

std::string available_feet() {
  std::string s;
  for (int i = 0; i < tsc_osqp_n_workspaces; ++i) {
    if (!s.empty()) s += ", ";
    s += std::to_string(tsc_osqp_workspaces[i].n_feet);
  }
  return s;
}

}  // namespace

std::vector<std::vector<int>> embedded_qp_sizes() {
  std::vector<std::vector<int>> out;
  for (int i = 0; i < tsc_osqp_n_workspaces; ++i) {
    const TscOsqpWorkspace& ws = tsc_osqp_workspaces[i];
    out.push_back({ws.n_feet, ws.n, ws.m});
  }
  return out;
}

EmbeddedQP::EmbeddedQP(int n_feet, const EmbeddedQPSettings& settings)
    : n_feet_(n_feet), n_(0), m_(0), slot_(nullptr) {
  for (WorkspaceSlot& s : slots()) {
    if (s.ws->n_feet == n_feet) slot_ = &s;
  }
  if (slot_ == nullptr) {
    throw std::invalid_argument("no embedded OSQP workspace for n_feet = " +
                                std::to_string(n_feet) + " (generated: " + available_feet() +
                                ")");
  }
  n_ = slot_->ws->n;
  m_ = slot_->ws->m;
  state_ = slot_->pristine;
  Px_.resize(static_cast<std::size_t>(n_) * (n_ + 1) / 2);
  l_.resize(m_);
  u_.resize(m_);
  x_last_.assign(n_, 0.0);
  y_last_.assign(m_, 0.0);
  x_out_.assign(n_, 0.0);
  std::lock_guard<std::mutex> lock(slot_->mutex);
  activate();
  settings_.rho = slot_->ws->solver->settings->rho;  // the generated rho: no update unless new
  try {
    apply_settings(settings);
  } catch (...) {
    // no destructor runs for an object whose constructor threw: it must not stay the owner
    // (the next activate() would save the globals into its freed state)
    slot_->owner = nullptr;
    throw;
  }
}

EmbeddedQP::~EmbeddedQP() {
  std::lock_guard<std::mutex> lock(slot_->mutex);
  if (slot_->owner == this) slot_->owner = nullptr;
}

void EmbeddedQP::activate() {
  if (slot_->owner == this) return;
  if (slot_->owner != nullptr) save_state(*slot_->ws, slot_->owner->state_.data());
  load_state(*slot_->ws, state_.data());
  slot_->owner = this;
}

void EmbeddedQP::update_settings(const EmbeddedQPSettings& settings) {
  std::lock_guard<std::mutex> lock(slot_->mutex);
  activate();
  apply_settings(settings);
}

void EmbeddedQP::apply_settings(const EmbeddedQPSettings& s) {
  OSQPSolver* solver = slot_->ws->solver;
  const OSQPSettings& gen = *solver->settings;
  if (s.polish) {
    throw std::invalid_argument(
        "polish = true: embedded OSQP has no polishing (compiled out of OSQP_EMBEDDED_MODE); "
        "use polish = false or the wheel's solver (DenseQPSolver)");
  }
  if (s.adaptive_rho != (gen.adaptive_rho != 0)) {
    throw std::invalid_argument(
        std::string("adaptive_rho = ") + (s.adaptive_rho ? "true" : "false") +
        ", but the workspace was generated with adaptive_rho = " +
        (gen.adaptive_rho ? "true" : "false") +
        " (fixed at code generation: change tools/generate_osqp.py and rebuild)");
  }
  if (s.max_iter < 1) throw std::invalid_argument("max_iter must be >= 1");
  if (!(s.eps_abs >= 0.0) || !(s.eps_rel >= 0.0)) {
    throw std::invalid_argument("eps_abs and eps_rel must be >= 0");
  }
  if (!(s.rho > 0.0) || !std::isfinite(s.rho)) throw std::invalid_argument("rho must be > 0");
  if (s.check_termination < 0) throw std::invalid_argument("check_termination must be >= 0");
  if (!(s.accept_prim_res >= 0.0)) throw std::invalid_argument("accept_prim_res must be >= 0");
  OSQPSettings next = gen;
  next.max_iter = s.max_iter;
  next.eps_abs = s.eps_abs;
  next.eps_rel = s.eps_rel;
  next.warm_starting = s.warm_starting ? 1 : 0;
  next.check_termination = s.check_termination;
  next.polishing = 0;
  if (osqp_update_settings(solver, &next) != 0) {
    throw std::invalid_argument("OSQP refused the settings (osqp_update_settings)");
  }
  if (s.rho != settings_.rho && osqp_update_rho(solver, s.rho) != 0) {
    throw std::invalid_argument("OSQP refused rho = " + std::to_string(s.rho));
  }
  settings_ = s;
}

EmbeddedQPResult EmbeddedQP::solve(const double* P, const double* q, const double* A,
                                   const double* l, const double* u, const double* x_warm) {
  if (!P || !q || !A || !l || !u) throw std::invalid_argument("EmbeddedQP::solve: null data");
  const auto t0 = std::chrono::steady_clock::now();
  EmbeddedQPResult res;
  res.x = x_out_.data();
  auto done = [&]() {
    res.solve_time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return res;
  };
  // Values in the workspace's CSC order: P's upper triangle by column, then row (P row-major);
  // A with every entry, by column: its column-major array as it is.
  bool finite = true;
  std::size_t k = 0;
  for (int j = 0; j < n_; ++j) {
    for (int i = 0; i <= j; ++i) {
      const double v = P[static_cast<std::size_t>(i) * n_ + j];
      finite = finite && std::isfinite(v);
      Px_[k++] = v;
    }
    finite = finite && std::isfinite(q[j]);
  }
  const std::size_t nA = static_cast<std::size_t>(m_) * n_;
  for (std::size_t i = 0; i < nA; ++i) finite = finite && std::isfinite(A[i]);
  bool ordered = true;
  for (int i = 0; i < m_; ++i) {
    finite = finite && !std::isnan(l[i]) && !std::isnan(u[i]);
    l_[i] = std::max(l[i], -OSQP_INFTY);  // as osqp.OSQP.update and DenseQPSolver do
    u_[i] = std::min(u[i], OSQP_INFTY);
    ordered = ordered && l_[i] <= u_[i];
  }
  if (x_warm != nullptr) {
    for (int i = 0; i < n_; ++i) finite = finite && std::isfinite(x_warm[i]);
  }
  if (!finite) {
    res.status = kQPInvalidData;
    return done();
  }
  if (!ordered) {  // OSQP would refuse the bounds ("problem data validation") and keep the old
    res.status = kQPPrimalInfeasible;
    return done();
  }
  std::lock_guard<std::mutex> lock(slot_->mutex);
  activate();
  OSQPSolver* solver = slot_->ws->solver;
  if (osqp_update_data_vec(solver, q, l_.data(), u_.data()) != 0 ||
      osqp_update_data_mat(solver, Px_.data(), OSQP_NULL, static_cast<OSQPInt>(Px_.size()), A,
                           OSQP_NULL, static_cast<OSQPInt>(nA)) != 0) {
    res.status = kQPInvalidData;
    return done();
  }
  osqp_warm_start(solver, x_warm != nullptr ? x_warm : x_last_.data(), y_last_.data());
  osqp_solve(solver);
  const OSQPInfo& info = *solver->info;
  res.status = static_cast<int>(info.status_val);
  res.iterations = static_cast<int>(info.iter);
  res.prim_res = info.prim_res;
  res.dual_res = info.dual_res;
  const double* x = solver->solution->x;
  bool x_finite = true;
  for (int i = 0; i < n_; ++i) x_finite = x_finite && std::isfinite(x[i]);
  std::copy(x, x + n_, x_out_.begin());
  res.usable = x_finite && (res.status == kQPSolved ||
                            ((res.status == kQPSolvedInaccurate || res.status == kQPMaxIter) &&
                             info.prim_res < settings_.accept_prim_res));
  if (res.usable) {
    std::copy(x, x + n_, x_last_.begin());
    std::copy(solver->solution->y, solver->solution->y + m_, y_last_.begin());
  }
  return done();
}

// ---------------------------------------------------------------------------- Python binding

namespace {

using CArray = py::array_t<double, py::array::c_style | py::array::forcecast>;
using FArray = py::array_t<double, py::array::f_style | py::array::forcecast>;

void check_shape(const py::array& a, const char* name, py::ssize_t rows, py::ssize_t cols) {
  const bool ok = cols < 0 ? (a.ndim() == 1 && a.shape(0) == rows)
                           : (a.ndim() == 2 && a.shape(0) == rows && a.shape(1) == cols);
  if (!ok) {
    std::string shape = "(";
    for (py::ssize_t d = 0; d < a.ndim(); ++d) shape += (d ? ", " : "") + std::to_string(a.shape(d));
    shape += a.ndim() == 1 ? ",)" : ")";
    const std::string want = cols < 0 ? "(" + std::to_string(rows) + ",)"
                                      : "(" + std::to_string(rows) + ", " +
                                            std::to_string(cols) + ")";
    throw py::value_error(std::string("EmbeddedQP.solve: ") + name + " has shape " + shape +
                          ", expected " + want);
  }
}

EmbeddedQPSettings make_settings(int max_iter, double eps_abs, double eps_rel, double rho,
                                 bool polish, bool warm_starting, bool adaptive_rho,
                                 int check_termination, double accept_prim_res) {
  EmbeddedQPSettings s;
  s.max_iter = max_iter;
  s.eps_abs = eps_abs;
  s.eps_rel = eps_rel;
  s.rho = rho;
  s.polish = polish;
  s.warm_starting = warm_starting;
  s.adaptive_rho = adaptive_rho;
  s.check_termination = check_termination;
  s.accept_prim_res = accept_prim_res;
  return s;
}

}  // namespace

void register_qp(py::module_& m) {
  m.attr("OSQP_VERSION_BUILT") = DOWNSTEP_OSQP_VERSION;
  m.attr("OSQP_INFTY") = static_cast<double>(OSQP_INFTY);
  m.def(
      "embedded_qp_sizes",
      [] {
        py::list out;
        for (const auto& s : embedded_qp_sizes()) out.append(py::make_tuple(s[0], s[1], s[2]));
        return out;
      },
      "[(n_feet, n, m)] of every embedded OSQP workspace compiled in.");
  py::class_<EmbeddedQP>(m, "EmbeddedQP",
                         "OSQP's embedded workspace of the dense TSC QP with n_feet stance feet "
                         "(qp.h). Settings as qp_solver.DenseQPSolver; polish and adaptive_rho "
                         "are fixed at code generation.")
      .def(py::init([](int n_feet, int max_iter, double eps_abs, double eps_rel, double rho,
                       bool polish, bool warm_starting, bool adaptive_rho, int check_termination,
                       double accept_prim_res) {
             return std::make_unique<EmbeddedQP>(
                 n_feet, make_settings(max_iter, eps_abs, eps_rel, rho, polish, warm_starting,
                                       adaptive_rho, check_termination, accept_prim_res));
           }),
           py::arg("n_feet"), py::kw_only(), py::arg("max_iter") = 200, py::arg("eps_abs") = 1e-5,
           py::arg("eps_rel") = 1e-5, py::arg("rho") = 0.1, py::arg("polish") = false,
           py::arg("warm_starting") = true, py::arg("adaptive_rho") = true,
           py::arg("check_termination") = 5, py::arg("accept_prim_res") = 1.0)
      .def_property_readonly("n", &EmbeddedQP::n)
      .def_property_readonly("m", &EmbeddedQP::m)
      .def_property_readonly("n_feet", &EmbeddedQP::n_feet)
      .def(
          "update_settings",
          [](EmbeddedQP& self, int max_iter, double eps_abs, double eps_rel, double rho,
             bool polish, bool warm_starting, bool adaptive_rho, int check_termination,
             double accept_prim_res) {
            self.update_settings(make_settings(max_iter, eps_abs, eps_rel, rho, polish,
                                               warm_starting, adaptive_rho, check_termination,
                                               accept_prim_res));
          },
          py::kw_only(), py::arg("max_iter") = 200, py::arg("eps_abs") = 1e-5,
          py::arg("eps_rel") = 1e-5, py::arg("rho") = 0.1, py::arg("polish") = false,
          py::arg("warm_starting") = true, py::arg("adaptive_rho") = true,
          py::arg("check_termination") = 5, py::arg("accept_prim_res") = 1.0,
          "Apply run-time settings (the whole set; omitted ones take their defaults).")
      .def(
          "solve",
          [](EmbeddedQP& self, const CArray& P, const CArray& q, const FArray& A,
             const CArray& lb, const CArray& ub, const py::object& x_warm) {
            const py::ssize_t n = self.n(), m = self.m();
            check_shape(P, "P", n, n);
            check_shape(q, "q", n, -1);
            check_shape(A, "A", m, n);
            check_shape(lb, "lb", m, -1);
            check_shape(ub, "ub", m, -1);
            CArray xw;
            if (!x_warm.is_none()) {
              xw = CArray::ensure(x_warm);
              if (!xw) throw py::value_error("EmbeddedQP.solve: x_warm is not a float array");
              check_shape(xw, "x_warm", n, -1);
            }
            const EmbeddedQPResult r =
                self.solve(P.data(), q.data(), A.data(), lb.data(), ub.data(),
                           x_warm.is_none() ? nullptr : xw.data());
            py::object x = py::none();
            if (r.usable) {
              py::array_t<double> xa(n);
              std::copy(r.x, r.x + n, xa.mutable_data());
              x = std::move(xa);
            }
            return py::make_tuple(x, r.status, r.iterations, r.prim_res, r.solve_time_s);
          },
          py::arg("P"), py::arg("q"), py::arg("A"), py::arg("lb"), py::arg("ub"),
          py::arg("x_warm") = py::none(),
          "min 1/2 x'Px + q'x s.t. lb <= Ax <= ub (P n x n, A m x n, any memory order) -> "
          "(x or None when not usable, status, iterations, prim_res, solve_time_s).");
}

}  // namespace downstep_tsc_core
