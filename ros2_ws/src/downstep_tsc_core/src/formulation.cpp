// The TSC QP of one plan (paper Sec. IV-B, tsc.formulate of downstep_controller): the task
// outputs, the exact elimination of (qdd, F_h) through the Cholesky factor of the stance rows'
// Schur complement, the stacked least-squares cost and the constraint rows; and the bindings.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <memory>
#include <limits>
#include <stdexcept>
#include <string>

#include "bindings.h"
#include "formulation.h"

namespace downstep_tsc_core {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// (a + pi) mod 2 pi - pi with Python's floor modulo (tsc.wrap_angle)
double wrap_angle(double a) {
  const double two_pi = 2.0 * M_PI;
  double r = std::fmod(a + M_PI, two_pi);
  if (r < 0.0) r += two_pi;
  return r - M_PI;
}

// Rows of Rz(yaw) Ry(pitch) Rx(roll) (tsc._rpy_rows), row-major 3 x 3.
void rpy_matrix(double roll, double pitch, double yaw, double* R) {
  const double cr = std::cos(roll), sr = std::sin(roll);
  const double cp = std::cos(pitch), sp = std::sin(pitch);
  const double cy = std::cos(yaw), sy = std::sin(yaw);
  const double M[9] = {cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr,
                       sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr,
                       -sp,     cp * sr,                cp * cr};
  std::memcpy(R, M, sizeof(M));
}

// In place: A (n x n, row-major, symmetric) -> its lower Cholesky factor; then B (n x k) ->
// A^-1 B. Throws std::domain_error when A is not positive definite (LAPACK dposv's info > 0).
void cholesky_solve(double* A, int n, double* B, int k) {
  for (int j = 0; j < n; ++j) {
    double s = A[j * n + j];
    for (int c = 0; c < j; ++c) s -= A[j * n + c] * A[j * n + c];
    if (!(s > 0.0)) {
      throw std::domain_error("holonomic constraints rank deficient (Schur complement not "
                              "positive definite at row " + std::to_string(j + 1) + ")");
    }
    const double ljj = std::sqrt(s);
    A[j * n + j] = ljj;
    for (int i = j + 1; i < n; ++i) {
      double t = A[i * n + j];
      for (int c = 0; c < j; ++c) t -= A[i * n + c] * A[j * n + c];
      A[i * n + j] = t / ljj;
    }
  }
  for (int i = 0; i < n; ++i) {  // L y = B
    for (int c = 0; c < i; ++c) {
      const double l = A[i * n + c];
      for (int a = 0; a < k; ++a) B[i * k + a] -= l * B[c * k + a];
    }
    const double inv = 1.0 / A[i * n + i];
    for (int a = 0; a < k; ++a) B[i * k + a] *= inv;
  }
  for (int i = n - 1; i >= 0; --i) {  // L^T x = y
    for (int c = i + 1; c < n; ++c) {
      const double l = A[c * n + i];
      for (int a = 0; a < k; ++a) B[i * k + a] -= l * B[c * k + a];
    }
    const double inv = 1.0 / A[i * n + i];
    for (int a = 0; a < k; ++a) B[i * k + a] *= inv;
  }
}

// The vertical-GRF band of one foot (tsc.grf_band): (1-c) F^d - dF <= S F_h <= (1+c) F^d + dF;
// (-inf, inf) when off or F^d is NaN; a negative F^d counts as 0.
void grf_band(double f_d, const Params& p, double* lo, double* hi) {
  if (!p.grf_band_enabled || !std::isfinite(f_d)) {
    *lo = -kInf;
    *hi = kInf;
    return;
  }
  f_d = std::max(f_d, 0.0);
  *lo = (1.0 - p.grf_c) * f_d - p.grf_delta_f;
  *hi = (1.0 + p.grf_c) * f_d + p.grf_delta_f;
}

}  // namespace

// One output row: J (nv), Jdot qd, error, rate error, feed-forward, gains, weight.
struct RowWriter {
  QP& q;
  int nv;
  int n = 0;
  double* add(double jdot, double err, double derr, double ydd_d, double kp, double kd,
              double w) {
    q.jdot[n] = jdot;
    q.err[n] = err;
    q.derr[n] = derr;
    q.ydd_d[n] = ydd_d;
    q.kp[n] = kp;
    q.kd[n] = kd;
    q.w[n] = w;
    return q.Jy.data() + nv * n++;
  }
};

// tsc.pelvis_outputs, tsc.com_outputs and tsc.swing_outputs (rows in that order).
void Formulation::outputs(const Plan& plan, const PlanReference& ref, QP& out) const {
  const mjData* d = d_;
  const int nv = nv_;
  const Params& p = p_;
  out.Jy.assign(kMaxOutputs * nv, 0.0);
  for (auto* v : {&out.jdot, &out.err, &out.derr, &out.ydd_d, &out.kp, &out.kd, &out.w}) {
    v->assign(kMaxOutputs, 0.0);
  }
  RowWriter rw{out, nv};

  // pelvis roll, pitch, yaw in the heading frame: H vee(R R_d^T), rate H omega
  const int pb = t_.pelvis_body;
  const double* R = d->xmat + 9 * pb;
  double Rd[9];
  rpy_matrix(ref.pelvis_roll, ref.pelvis_pitch, ref.heading, Rd);
  auto e = [&](int i, int j) {
    return R[3 * i] * Rd[3 * j] + R[3 * i + 1] * Rd[3 * j + 1] + R[3 * i + 2] * Rd[3 * j + 2];
  };
  const double ex = 0.5 * (e(2, 1) - e(1, 2)), ey = 0.5 * (e(0, 2) - e(2, 0));
  const double ez = 0.5 * (e(1, 0) - e(0, 1));
  const double c = std::cos(ref.heading), s = std::sin(ref.heading);
  const double* acc = d->cacc + 6 * pb;  // Jdot_rot qd (qacc = 0 pass)
  const double* w = d->cvel + 6 * pb;
  const double* Jr = s_.rot_J;  // pelvis
  const double jd3[3] = {c * acc[0] + s * acc[1], c * acc[1] - s * acc[0], acc[2]};
  const double e3[3] = {c * ex + s * ey, c * ey - s * ex, ez};
  const double w3[3] = {c * w[0] + s * w[1], c * w[1] - s * w[0], w[2]};
  for (int i = 0; i < 3; ++i) {
    double* row = rw.add(jd3[i], e3[i], w3[i], 0.0, p.kp_pelvis_rot, p.kd_pelvis_rot,
                         p.w_pelvis_rot);
    for (int k = 0; k < nv; ++k) {
      row[k] = i == 0   ? c * Jr[k] + s * Jr[nv + k]
               : i == 1 ? -s * Jr[k] + c * Jr[nv + k]
                        : Jr[2 * nv + k];
    }
  }

  // centre of mass: x, y (STAND target, or a zero acceleration in DSP), z
  const double* Jc = J_com_.data();
  if (plan.com_xy == ComXy::kTarget) {
    for (int i = 0; i < 2; ++i) {
      double* row = rw.add(jd_com_[i], p_com_[i] - plan.xy_target[i], v_com_[i], 0.0,
                           p.kp_com_xy, p.kd_com_xy, p.w_com_xy);
      std::memcpy(row, Jc + i * nv, nv * sizeof(double));
    }
  } else if (plan.com_xy == ComXy::kZeroAcceleration && p.w_dsp_com_acc > 0.0) {
    for (int i = 0; i < 2; ++i) {
      double* row = rw.add(jd_com_[i], 0.0, 0.0, 0.0, 0.0, 0.0, p.w_dsp_com_acc);
      std::memcpy(row, Jc + i * nv, nv * sizeof(double));
    }
  }
  double* row = rw.add(jd_com_[2], p_com_[2] - ref.z_com, v_com_[2] - ref.dz_com, ref.ddz_com,
                       p.kp_com_z, p.kd_com_z, p.w_com_z);
  std::memcpy(row, Jc + 2 * nv, nv * sizeof(double));

  // swing foot: capsule centre x, y, z; pitch of the foot line; yaw towards the heading
  if (plan.swing >= 0) {
    const int side = plan.swing;
    const int ic = t_.center_point[side];
    const double* Jp = s_.pt_J + 3 * nv * ic;
    const double* pc = s_.pt_p + 3 * ic;
    const double* ac = s_.pt_a + 3 * ic;
    for (int i = 0; i < 3; ++i) {
      double v = 0.0;
      for (int k = 0; k < nv; ++k) v += Jp[i * nv + k] * d->qvel[k];
      row = rw.add(ac[i], pc[i] - ref.p_swing[i], v - ref.v_swing[i], ref.a_swing[i],
                   p.kp_swing_pos, p.kd_swing_pos, p.w_swing_pos);
      std::memcpy(row, Jp + i * nv, nv * sizeof(double));
    }
    const int fb = t_.foot_body[side];
    const double* Jf = s_.rot_J + 3 * nv * (1 + side);
    const double* wf = d->cvel + 6 * fb;
    const double* af = d->cacc + 6 * fb;
    const double* p1 = s_.pt_p + 3 * t_.toe_point[side];
    const double* p2 = s_.pt_p + 3 * t_.heel_point[side];
    const double lx = p1[0] - p2[0], ly = p1[1] - p2[1], lz = p1[2] - p2[2];
    const double hl = std::hypot(lx, ly);
    const double tx = lx / hl, ty = ly / hl;
    // pitch rate (t x e_z) . omega, t x e_z = (ty, -tx, 0)
    row = rw.add(ty * af[0] - tx * af[1], std::atan2(lz, hl) - ref.swing_foot_pitch,
                 ty * wf[0] - tx * wf[1], 0.0, p.kp_swing_rot, p.kd_swing_rot, p.w_swing_rot);
    for (int k = 0; k < nv; ++k) row[k] = ty * Jf[k] - tx * Jf[nv + k];
    row = rw.add(af[2], wrap_angle(std::atan2(ly, lx) - ref.heading), wf[2], 0.0,
                 p.kp_swing_rot, p.kd_swing_rot, p.w_swing_rot);
    std::memcpy(row, Jf + 2 * nv, nv * sizeof(double));
  }
  out.ny = rw.n;
}

// tsc.formulate: F_h = [F_tau | f0][tau; 1] from Linv F_h = rhs on the plan's rows (Cholesky),
// qdd = D^-1 [B | -C] + (J D^-1)^T F_h, then cost and constraints over tau.
void Formulation::formulate(const Plan& plan, const PlanReference& ref, QP& out) const {
  if (!updated_) throw std::logic_error("formulate before the first update");
  const int nf = static_cast<int>(plan.stance.size());
  if (nf < 1 || nf > 2 || static_cast<int>(plan.grf_desired.size()) != nf) {
    throw std::invalid_argument("a plan needs 1 or 2 stance feet and one F^d per stance foot");
  }
  for (int s : plan.stance) {
    if (s != 0 && s != 1) throw std::invalid_argument("stance side must be 0 (left) or 1");
  }
  if (plan.swing < -1 || plan.swing > 1) throw std::invalid_argument("swing side: -1, 0 or 1");
  if (plan.extra_actuator >= nu_) throw std::invalid_argument("extra_actuator out of range");
  outputs(plan, ref, out);
  const int nv = nv_, nu = nu_, nc = nu + 1, ni = n_internal_;
  const int nh = ni + kContactRowsPerFoot * nf;
  const int ny = out.ny;
  int sel[kMaxHolonomicRows];
  for (int i = 0; i < ni; ++i) sel[i] = i;
  for (int k = 0; k < nf; ++k) {
    for (int r = 0; r < kContactRowsPerFoot; ++r) {
      sel[ni + kContactRowsPerFoot * k + r] = ni + kContactRowsPerFoot * plan.stance[k] + r;
    }
  }
  // Schur complement of the plan's rows and its solve: x = [F_tau | f0] (nh x nc)
  double L[kMaxHolonomicRows * kMaxHolonomicRows];
  std::vector<double> x(nh * nc);
  for (int i = 0; i < nh; ++i) {
    for (int j = 0; j < nh; ++j) L[i * nh + j] = L_all_[sel[i] * nh_ + sel[j]];
    std::memcpy(x.data() + i * nc, rhs_all_.data() + sel[i] * nc, nc * sizeof(double));
  }
  cholesky_solve(L, nh, x.data(), nc);
  // Aa = [A_tau | a0] = Xa + (J D^-1)^T x  (nv x nc)
  std::vector<double> Aa(Xa_);
  for (int i = 0; i < nh; ++i) {
    const double* xi = X_.data() + sel[i] * nv;  // row of J D^-1
    const double* fi = x.data() + i * nc;
    for (int k = 0; k < nv; ++k) {
      const double v = xi[k];
      double* ak = Aa.data() + k * nc;
      for (int a = 0; a < nc; ++a) ak[a] += v * fi[a];
    }
  }
  // GH = J_y Aa = [G | J_y a0]; h = J_y a0 + Jdot_y qd
  std::vector<double> GH(ny * nc, 0.0);
  for (int i = 0; i < ny; ++i) {
    const double* jy = out.Jy.data() + i * nv;
    double* gh = GH.data() + i * nc;
    for (int k = 0; k < nv; ++k) {
      const double v = jy[k];
      if (v == 0.0) continue;
      const double* ak = Aa.data() + k * nc;
      for (int a = 0; a < nc; ++a) gh[a] += v * ak[a];
    }
  }
  // cost ||Z [tau; 1]||^2: weighted outputs, sqrt(w_f) F_contact, sqrt(w_cop)(f1_z - f2_z)
  const double* xc = x.data() + ni * nc;
  const int ncr = kContactRowsPerFoot * nf;
  const int nz = ny + ncr + nf;
  std::vector<double> Z(nz * nc);
  for (int i = 0; i < ny; ++i) {
    const double sw = std::sqrt(out.w[i]);
    const double ydd_cmd = out.ydd_d[i] - out.kp[i] * out.err[i] - out.kd[i] * out.derr[i];
    for (int a = 0; a < nc; ++a) Z[i * nc + a] = GH[i * nc + a] * sw;
    Z[i * nc + nu] += (out.jdot[i] - ydd_cmd) * sw;
  }
  const double swf = std::sqrt(p_.w_force), swc = std::sqrt(plan.w_cop);
  for (int j = 0; j < ncr; ++j) {
    for (int a = 0; a < nc; ++a) Z[(ny + j) * nc + a] = xc[j * nc + a] * swf;
  }
  for (int k = 0; k < nf; ++k) {
    const double* f1 = xc + (kContactRowsPerFoot * k + 2) * nc;
    const double* f2 = xc + (kContactRowsPerFoot * k + 4) * nc;
    for (int a = 0; a < nc; ++a) Z[(ny + ncr + k) * nc + a] = (f1[a] - f2[a]) * swc;
  }
  out.nu = nu;
  out.P.assign(nu * nu, 0.0);
  out.q.assign(nu, 0.0);
  for (int a = 0; a < nu; ++a) {
    for (int b = a; b < nc; ++b) {
      double sum = 0.0;
      for (int r = 0; r < nz; ++r) sum += Z[r * nc + a] * Z[r * nc + b];
      sum *= 2.0;
      if (b == nu) {
        out.q[a] = sum;
      } else {
        out.P[a * nu + b] = sum;
        out.P[b * nu + a] = sum;
      }
    }
    out.P[a * nu + a] += 2.0 * p_.w_torque;
  }
  if (plan.extra_actuator >= 0) {
    out.P[plan.extra_actuator * nu + plan.extra_actuator] += 2.0 * plan.extra_weight;
  }

  // constraints: torque box, then per stance foot (tsc.contact_selection) fz >= fz_min at both
  // points, the pyramid along the line (foot total) and lateral (per point), the band
  const int m = nu + kRowsPerFoot * nf;
  out.m = m;
  out.A.assign(m * nu, 0.0);
  out.lb.assign(m, 0.0);
  out.ub.assign(m, 0.0);
  out.grf_bounds.assign(2 * nf, 0.0);
  for (int a = 0; a < nu; ++a) {
    out.A[a * m + a] = 1.0;
    out.lb[a] = -t_.torque_limit[a];
    out.ub[a] = t_.torque_limit[a];
  }
  const double mu = p_.mu;
  for (int k = 0; k < nf; ++k) {
    const double* f = xc + kContactRowsPerFoot * k * nc;  // rows: line1, lat1, z1, lat2, z2
    const double* f1l = f;
    const double* f1t = f + nc;
    const double* f1z = f + 2 * nc;
    const double* f2t = f + 3 * nc;
    const double* f2z = f + 4 * nc;
    const int r0 = nu + kRowsPerFoot * k;
    double band_lo, band_hi;
    grf_band(plan.grf_desired[k], p_, &band_lo, &band_hi);
    out.grf_bounds[2 * k] = band_lo;
    out.grf_bounds[2 * k + 1] = band_hi;
    const double lo[kRowsPerFoot] = {p_.fz_min, p_.fz_min, -kInf, -kInf, -kInf,
                                     -kInf,     -kInf,     -kInf, band_lo};
    const double hi[kRowsPerFoot] = {kInf, kInf, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, band_hi};
    for (int a = 0; a < nc; ++a) {
      const double v[kRowsPerFoot] = {f1z[a],
                                      f2z[a],
                                      f1l[a] - mu * (f1z[a] + f2z[a]),
                                      -f1l[a] - mu * (f1z[a] + f2z[a]),
                                      f1t[a] - mu * f1z[a],
                                      -f1t[a] - mu * f1z[a],
                                      f2t[a] - mu * f2z[a],
                                      -f2t[a] - mu * f2z[a],
                                      f1z[a] + f2z[a]};
      for (int r = 0; r < kRowsPerFoot; ++r) {
        if (a < nu) {
          out.A[a * m + r0 + r] = v[r];
        } else {
          out.lb[r0 + r] = lo[r] - v[r];
          out.ub[r0 + r] = hi[r] - v[r];
        }
      }
    }
  }

  // the maps back: qdd = a0 + A_tau tau, F_h = f0 + F_tau tau, ydd_a = G tau + h
  out.nh = nh;
  out.a0.resize(nv);
  out.A_tau.resize(nv * nu);
  for (int k = 0; k < nv; ++k) {
    std::memcpy(out.A_tau.data() + k * nu, Aa.data() + k * nc, nu * sizeof(double));
    out.a0[k] = Aa[k * nc + nu];
  }
  out.f0.resize(nh);
  out.F_tau.resize(nh * nu);
  for (int i = 0; i < nh; ++i) {
    std::memcpy(out.F_tau.data() + i * nu, x.data() + i * nc, nu * sizeof(double));
    out.f0[i] = x[i * nc + nu];
  }
  out.G.resize(ny * nu);
  out.h.resize(ny);
  for (int i = 0; i < ny; ++i) {
    std::memcpy(out.G.data() + i * nu, GH.data() + i * nc, nu * sizeof(double));
    out.h[i] = GH[i * nc + nu] + out.jdot[i];
  }
}

// ---------------------------------------------------------------------------- bindings
namespace py = pybind11;
using Array = py::array_t<double, py::array::c_style | py::array::forcecast>;

namespace {

// A C-contiguous float64 numpy array of the given shape that the core writes into (CassieDynamics'
// own buffers); anything else is a ValueError naming the buffer.
double* shared_buffer(py::dict buffers, const char* name, std::vector<py::ssize_t> shape) {
  if (!buffers.contains(name)) throw py::value_error(std::string("missing buffer ") + name);
  py::object o = buffers[name];
  if (!py::isinstance<py::array_t<double>>(o)) {
    throw py::value_error(std::string("buffer ") + name + " must be a float64 numpy array");
  }
  auto a = o.cast<py::array>();
  const bool contiguous = (a.flags() & py::array::c_style) != 0;
  bool same = a.ndim() == static_cast<py::ssize_t>(shape.size());
  for (size_t i = 0; same && i < shape.size(); ++i) same = a.shape(i) == shape[i];
  if (!contiguous || !a.writeable() || !same || a.dtype().kind() != 'f' || a.itemsize() != 8) {
    std::string want;
    for (auto s : shape) want += (want.empty() ? "" : " x ") + std::to_string(s);
    throw py::value_error(std::string("buffer ") + name +
                          " must be a writeable C-contiguous float64 array of shape " + want);
  }
  return static_cast<double*>(a.mutable_data());
}

template <typename T>
T get(py::dict d, const char* key) {
  if (!d.contains(key)) throw py::value_error(std::string("missing entry ") + key);
  return d[key].cast<T>();
}

py::array_t<double> to_array(const std::vector<double>& v, std::vector<py::ssize_t> shape) {
  py::array_t<double> a(shape);
  std::memcpy(a.mutable_data(), v.data(), v.size() * sizeof(double));
  return a;
}

// A column-major matrix (the QP's A) as a Fortran-ordered array: OSQP's CSC values of a dense
// matrix are its column-major ravel, so qp_solver passes it on without a copy.
py::array_t<double> to_fortran(const std::vector<double>& v, py::ssize_t rows, py::ssize_t cols) {
  py::array_t<double, py::array::f_style> a({rows, cols});
  std::memcpy(a.mutable_data(), v.data(), v.size() * sizeof(double));
  return a;
}

// The Python object: the Formulation plus references that keep its model, data and the shared
// buffers alive, and the last plan's QP (its outputs, for the tests).
class PyFormulation {
 public:
  PyFormulation(py::object model, py::object data, py::dict tables, py::dict params,
                py::dict buffers)
      : model_(model), data_(data), buffers_(buffers) {
    auto* m = reinterpret_cast<const mjModel*>(model.attr("_address").cast<std::uintptr_t>());
    auto* d = reinterpret_cast<mjData*>(data.attr("_address").cast<std::uintptr_t>());
    Tables t;
    t.point_body = get<std::vector<int>>(tables, "point_body");
    t.point_local = get<std::vector<std::array<double, 3>>>(tables, "point_local");
    t.point_offset = get<std::vector<std::array<double, 3>>>(tables, "point_offset");
    t.point_dofs = get<std::vector<std::vector<int>>>(tables, "point_dofs");
    t.rot_body = get<std::array<int, 3>>(tables, "rot_body");
    t.rot_dofs = get<std::array<std::vector<int>, 3>>(tables, "rot_dofs");
    auto chains = get<std::vector<std::vector<std::array<int, 3>>>>(tables, "chains");
    if (chains.size() != 2) throw py::value_error("chains: one list per leg (left, right)");
    for (int leg = 0; leg < 2; ++leg) {
      for (const auto& c : chains[leg]) t.chains[leg].push_back({c[0], c[1], c[2]});
    }
    t.spring_dof = get<std::vector<int>>(tables, "spring_dof");
    t.toe_point = get<std::array<int, 2>>(tables, "toe_point");
    t.heel_point = get<std::array<int, 2>>(tables, "heel_point");
    t.center_point = get<std::array<int, 2>>(tables, "center_point");
    t.foot_body = get<std::array<int, 2>>(tables, "foot_body");
    t.actuated_dof = get<std::vector<int>>(tables, "actuated_dof");
    t.torque_limit = get<std::vector<double>>(tables, "torque_limit");
    t.pelvis_body = get<int>(tables, "pelvis_body");
    t.total_mass = get<double>(tables, "total_mass");
    Params p{};
#define DOWNSTEP_PARAM(name) p.name = get<double>(params, #name)
    DOWNSTEP_PARAM(kp_pelvis_rot);
    DOWNSTEP_PARAM(kd_pelvis_rot);
    DOWNSTEP_PARAM(w_pelvis_rot);
    DOWNSTEP_PARAM(kp_com_z);
    DOWNSTEP_PARAM(kd_com_z);
    DOWNSTEP_PARAM(w_com_z);
    DOWNSTEP_PARAM(kp_com_xy);
    DOWNSTEP_PARAM(kd_com_xy);
    DOWNSTEP_PARAM(w_com_xy);
    DOWNSTEP_PARAM(kp_swing_pos);
    DOWNSTEP_PARAM(kd_swing_pos);
    DOWNSTEP_PARAM(w_swing_pos);
    DOWNSTEP_PARAM(kp_swing_rot);
    DOWNSTEP_PARAM(kd_swing_rot);
    DOWNSTEP_PARAM(w_swing_rot);
    DOWNSTEP_PARAM(w_dsp_com_acc);
    DOWNSTEP_PARAM(w_torque);
    DOWNSTEP_PARAM(w_force);
    DOWNSTEP_PARAM(mu);
    DOWNSTEP_PARAM(fz_min);
    DOWNSTEP_PARAM(kd_contact);
    DOWNSTEP_PARAM(kp_contact);
    DOWNSTEP_PARAM(grf_c);
    DOWNSTEP_PARAM(grf_delta_f);
#undef DOWNSTEP_PARAM
    p.grf_band_enabled = get<bool>(params, "grf_band_enabled");
    const py::ssize_t nv = m->nv, npt = static_cast<py::ssize_t>(t.point_body.size());
    const py::ssize_t nu = static_cast<py::ssize_t>(t.actuated_dof.size());
    py::ssize_t nh = 2 * kContactRowsPerFoot + static_cast<py::ssize_t>(t.spring_dof.size());
    for (const auto& leg : t.chains) {
      for (const auto& c : leg) nh += c.tarsus_body >= 0 ? 2 : 3;
    }
    SharedBuffers s{};
    s.pt_p = shared_buffer(buffers, "pt_p", {npt, 3});
    s.pt_J = shared_buffer(buffers, "pt_J", {npt, 3, nv});
    s.pt_a = shared_buffer(buffers, "pt_a", {npt, 3});
    s.rot_J = shared_buffer(buffers, "rot_J", {3, 3, nv});
    s.Y = shared_buffer(buffers, "Y", {nh + nu + 1, nv});
    s.jd_h = shared_buffer(buffers, "jd_h", {nh});
    s.C = shared_buffer(buffers, "C", {nv});
    core_ = std::make_unique<Formulation>(m, d, std::move(t), p, s);
    nq_ = m->nq;
    nv_ = m->nv;
  }

  void update(Array qpos, Array qvel) {
    if (qpos.ndim() != 1 || qpos.shape(0) != nq_ || qvel.ndim() != 1 || qvel.shape(0) != nv_) {
      throw py::value_error("update: qpos must have nq = " + std::to_string(nq_) +
                            " and qvel nv = " + std::to_string(nv_) + " entries");
    }
    core_->update(qpos.data(), qvel.data());
  }

  py::tuple formulate(std::vector<int> stance, int swing, int com_xy,
                      std::array<double, 2> xy_target, std::vector<double> grf_desired,
                      int extra_actuator, double extra_weight, double w_cop,
                      std::array<double, 16> ref_values) {
    if (com_xy < 0 || com_xy > 2) throw py::value_error("com_xy: 0 none, 1 target, 2 DSP");
    Plan plan;
    plan.stance = std::move(stance);
    plan.swing = swing;
    plan.com_xy = static_cast<ComXy>(com_xy);
    plan.xy_target = xy_target;
    plan.grf_desired = std::move(grf_desired);
    plan.extra_actuator = extra_actuator;
    plan.extra_weight = extra_weight;
    plan.w_cop = w_cop;
    const auto& r = ref_values;
    PlanReference ref;
    ref.z_com = r[0];
    ref.dz_com = r[1];
    ref.ddz_com = r[2];
    ref.pelvis_roll = r[3];
    ref.pelvis_pitch = r[4];
    ref.heading = r[5];
    ref.swing_foot_pitch = r[6];
    for (int i = 0; i < 3; ++i) {
      ref.p_swing[i] = r[7 + i];
      ref.v_swing[i] = r[10 + i];
      ref.a_swing[i] = r[13 + i];
    }
    core_->formulate(plan, ref, last_);
    const QP& q = last_;
    const py::ssize_t nu = q.nu, nv = core_->nv(), nh = q.nh, ny = q.ny;
    const py::ssize_t nf = static_cast<py::ssize_t>(plan.stance.size());
    return py::make_tuple(to_array(q.P, {nu, nu}), to_array(q.q, {nu}),
                          to_fortran(q.A, q.m, nu), to_array(q.lb, {q.m}),
                          to_array(q.ub, {q.m}), to_array(q.a0, {nv}),
                          to_array(q.A_tau, {nv, nu}), to_array(q.f0, {nh}),
                          to_array(q.F_tau, {nh, nu}), to_array(q.G, {ny, nu}),
                          to_array(q.h, {ny}), to_array(q.grf_bounds, {nf, 2}));
  }

  py::dict outputs() const {
    const QP& q = last_;
    const py::ssize_t ny = q.ny, nv = core_->nv();
    auto head = [ny](const std::vector<double>& v) {
      return to_array(std::vector<double>(v.begin(), v.begin() + ny), {ny});
    };
    py::dict o;
    o["J"] = to_array(std::vector<double>(q.Jy.begin(), q.Jy.begin() + ny * nv), {ny, nv});
    o["jdot_qdot"] = head(q.jdot);
    o["y_err"] = head(q.err);
    o["dy_err"] = head(q.derr);
    o["ydd_d"] = head(q.ydd_d);
    o["kp"] = head(q.kp);
    o["kd"] = head(q.kd);
    o["w"] = head(q.w);
    return o;
  }

  py::tuple com() const {
    const auto& pc = core_->p_com();
    const auto& vc = core_->v_com();
    const auto& jd = core_->jd_com();
    return py::make_tuple(to_array({pc[0], pc[1], pc[2]}, {3}), to_array({vc[0], vc[1], vc[2]}, {3}),
                          to_array(core_->J_com(), {3, core_->nv()}),
                          to_array({jd[0], jd[1], jd[2]}, {3}));
  }

  int n_internal() const { return core_->n_internal(); }
  int n_holonomic() const { return core_->n_holonomic(); }

 private:
  py::object model_, data_;
  py::dict buffers_;
  std::unique_ptr<Formulation> core_;
  py::ssize_t nq_ = 0, nv_ = 0;
  QP last_;
};

}  // namespace

void register_formulation(py::module_& m) {
  py::class_<PyFormulation>(m, "Formulation",
                            "The TSC's per-state terms and per-plan QP data (paper Sec. IV-B) "
                            "on a CassieDynamics' own MjModel/MjData and buffers.")
      .def(py::init<py::object, py::object, py::dict, py::dict, py::dict>(), py::arg("model"),
           py::arg("data"), py::arg("tables"), py::arg("params"), py::arg("buffers"),
           "model, data: mujoco.MjModel / MjData (kept alive; used through _address, no copy); "
           "tables: CassieDynamics' index tables; params: ControllerParams' fields; buffers: "
           "the numpy arrays written each update (pt_p, pt_J, pt_a, rot_J, Y, jd_h, C).")
      .def("update", &PyFormulation::update, py::arg("qpos"), py::arg("qvel"),
           "CassieDynamics.update on the shared MjData and buffers, plus the elimination "
           "terms of both feet and the CoM.")
      .def("formulate", &PyFormulation::formulate, py::arg("stance"), py::arg("swing"),
           py::arg("com_xy"), py::arg("xy_target"), py::arg("grf_desired"),
           py::arg("extra_actuator"), py::arg("extra_weight"), py::arg("w_cop"),
           py::arg("reference"),
           "One plan's QP: (P, q, A (Fortran order), lb, ub, a0, A_tau, f0, F_tau, G, h, "
           "grf_bounds). reference: z_com, dz_com, ddz_com, pelvis_roll, pelvis_pitch, "
           "heading, swing_foot_pitch, p_swing[3], v_swing[3], a_swing[3]. Raises ValueError "
           "when the Schur complement is not positive definite.")
      .def("outputs", &PyFormulation::outputs, "The last plan's stacked outputs (tsc.Outputs).")
      .def("com", &PyFormulation::com, "(p_com, v_com, J_com, Jdot_com qd) of the last update.")
      .def_property_readonly("n_internal", &PyFormulation::n_internal)
      .def_property_readonly("n_holonomic", &PyFormulation::n_holonomic);
}

}  // namespace downstep_tsc_core
