// The per-state terms (CassieDynamics.update and tsc._elimination_terms of downstep_controller):
// MuJoCo's rigid-body pass, the point table, J_h and Jdot_h qd of the chains, rigid springs and
// both feet, D^-1 products and the Schur complement of both feet, the CoM (paper Sec. IV-B).
#include <cmath>
#include <stdexcept>
#include <utility>

#include "formulation.h"

namespace downstep_tsc_core {

namespace {

// c = a x b
inline void cross3(const double* a, const double* b, double* c) {
  c[0] = a[1] * b[2] - a[2] * b[1];
  c[1] = a[2] * b[0] - a[0] * b[2];
  c[2] = a[0] * b[1] - a[1] * b[0];
}

}  // namespace

Formulation::Formulation(const mjModel* m, mjData* d, Tables tables, Params params,
                         SharedBuffers shared)
    : m_(m), d_(d), t_(std::move(tables)), p_(params), s_(shared) {
  nv_ = m->nv;
  nu_ = static_cast<int>(t_.actuated_dof.size());
  npt_ = static_cast<int>(t_.point_body.size());
  if (static_cast<int>(t_.torque_limit.size()) != nu_) {
    throw std::invalid_argument("torque_limit must have one entry per actuated dof");
  }
  int r = 0;
  for (const auto& leg : t_.chains) {
    for (const auto& c : leg) r += c.tarsus_body >= 0 ? 2 : 3;
  }
  n_chain_rows_ = r;
  n_internal_ = r + static_cast<int>(t_.spring_dof.size());
  nh_ = n_internal_ + 2 * kContactRowsPerFoot;
  if (nh_ > kMaxHolonomicRows) {
    throw std::invalid_argument("more than " + std::to_string(kMaxHolonomicRows) +
                                " holonomic rows");
  }
  auto check_body = [m](int b, const char* what) {
    if (b < 0 || b >= m->nbody) throw std::invalid_argument(std::string("bad body id: ") + what);
  };
  auto check_dofs = [m](const std::vector<int>& dofs) {
    for (int k : dofs) {
      if (k < 0 || k >= m->nv) throw std::invalid_argument("dof index out of range");
    }
  };
  for (int b : t_.point_body) check_body(b, "point_body");
  for (int b : t_.rot_body) check_body(b, "rot_body");
  for (int b : t_.foot_body) check_body(b, "foot_body");
  check_body(t_.pelvis_body, "pelvis_body");
  for (const auto& dofs : t_.point_dofs) check_dofs(dofs);
  for (const auto& dofs : t_.rot_dofs) check_dofs(dofs);
  check_dofs(t_.spring_dof);
  check_dofs(t_.actuated_dof);
  for (const auto& leg : t_.chains) {
    for (const auto& c : leg) {
      if (c.point_a < 0 || c.point_a >= npt_ || c.point_b < 0 || c.point_b >= npt_) {
        throw std::invalid_argument("chain point index out of range");
      }
      if (c.tarsus_body >= 0) check_body(c.tarsus_body, "tarsus_body");
    }
  }
  for (int side = 0; side < 2; ++side) {
    for (int i : {t_.toe_point[side], t_.heel_point[side], t_.center_point[side]}) {
      if (i < 0 || i >= npt_) throw std::invalid_argument("foot point index out of range");
    }
  }
  if (static_cast<int>(t_.point_dofs.size()) != npt_ ||
      static_cast<int>(t_.point_local.size()) != npt_ ||
      static_cast<int>(t_.point_offset.size()) != npt_) {
    throw std::invalid_argument("point tables of different lengths");
  }
  bias_.assign(nv_, 0.0);
  X_.assign((nh_ + nu_ + 1) * nv_, 0.0);
  L_all_.assign(nh_ * nh_, 0.0);
  rhs_all_.assign(nh_ * (nu_ + 1), 0.0);
  Xa_.assign(nv_ * (nu_ + 1), 0.0);
  J_com_.assign(3 * nv_, 0.0);
}

void Formulation::update(const double* qpos, const double* qvel) {
  const mjModel* m = m_;
  mjData* d = d_;
  mju_copy(d->qpos, qpos, m->nq);
  mju_copy(d->qvel, qvel, m->nv);
  mj_kinematics(m, d);
  mj_comPos(m, d);
  mj_crb(m, d);
  mj_factorM(m, d);
  mj_comVel(m, d);
  mj_rne(m, d, 0, bias_.data());
  mj_passive(m, d);
  for (int i = 0; i < nv_; ++i) s_.C[i] = bias_[i] - d->qfrc_passive[i];
  // classical bias accelerations: body accelerations with qacc = 0 (cacc, gravity offset)
  mju_zero(d->qacc, nv_);
  mj_rnePostConstraint(m, d);
  for (int j = 0; j < 3; ++j) origin_[j] = d->subtree_com[3 * t_.pelvis_body + j];
  points();
  holonomic();
  com();
  elimination();
  updated_ = true;
}

// The point table: p = R_b p_local + x_b + offset; J = mask_b (cdof_lin + cdof_ang x r) with
// r = p - o (o: subtree_com of the root, the origin of cdof/cvel/cacc); the classical bias
// acceleration a_p = a_O + alpha x r + omega x v_p (+ g: cacc carries the gravity offset).
void Formulation::points() {
  const mjData* d = d_;
  const double* g = m_->opt.gravity;
  const double* qd = d->qvel;
  for (int i = 0; i < npt_; ++i) {
    const int b = t_.point_body[i];
    const double* R = d->xmat + 9 * b;
    const double* l = t_.point_local[i].data();
    double* p = s_.pt_p + 3 * i;
    double r[3];
    for (int j = 0; j < 3; ++j) {
      p[j] = R[3 * j] * l[0] + R[3 * j + 1] * l[1] + R[3 * j + 2] * l[2] + d->xpos[3 * b + j] +
             t_.point_offset[i][j];
      r[j] = p[j] - origin_[j];
    }
    double* J = s_.pt_J + 3 * nv_ * i;
    for (int k = 0; k < 3 * nv_; ++k) J[k] = 0.0;
    double v[3] = {0.0, 0.0, 0.0};
    for (int k : t_.point_dofs[i]) {
      const double* cd = d->cdof + 6 * k;  // [angular; linear]
      double c[3];
      cross3(cd, r, c);
      for (int j = 0; j < 3; ++j) {
        const double x = cd[3 + j] + c[j];
        J[j * nv_ + k] = x;
        v[j] += x * qd[k];
      }
    }
    const double* w = d->cvel + 6 * b;
    const double* acc = d->cacc + 6 * b;
    double ar[3], wv[3];
    cross3(acc, r, ar);
    cross3(w, v, wv);
    double* a = s_.pt_a + 3 * i;
    for (int j = 0; j < 3; ++j) a[j] = acc[3 + j] + ar[j] + wv[j] + g[j];
  }
  for (int k = 0; k < 3; ++k) {
    double* J = s_.rot_J + 3 * nv_ * k;
    for (int c = 0; c < 3 * nv_; ++c) J[c] = 0.0;
    for (int i : t_.rot_dofs[k]) {
      for (int j = 0; j < 3; ++j) J[j * nv_ + i] = d->cdof[6 * i + j];
    }
  }
}

// J_h, Jdot_h qd (CassieDynamics._build_holonomic_map's layout): per leg the chain rows (planar
// loop: tarsus x, y axes; other connects: 3 world rows), one unit row per spring, 5 rows per
// foot (toe: foot line, lateral, z; heel: lateral, z; ground axes from the toe-heel line).
void Formulation::holonomic() {
  const mjData* d = d_;
  const int nv = nv_;
  double* Jh = s_.Y;
  double* jd = s_.jd_h;
  const double* pJ = s_.pt_J;
  const double* pa = s_.pt_a;
  int r = 0;
  for (const auto& leg : t_.chains) {
    for (const auto& c : leg) {
      const double* Ja = pJ + 3 * nv * c.point_a;
      const double* Jb = pJ + 3 * nv * c.point_b;
      const double* aa = pa + 3 * c.point_a;
      const double* ab = pa + 3 * c.point_b;
      if (c.tarsus_body >= 0) {
        const double* R = d->xmat + 9 * c.tarsus_body;
        for (int i = 0; i < 2; ++i) {  // tarsus axis i = column i of R
          const double e0 = R[i], e1 = R[3 + i], e2 = R[6 + i];
          double* row = Jh + (r + i) * nv;
          for (int k = 0; k < nv; ++k) {
            row[k] = e0 * (Ja[k] - Jb[k]) + e1 * (Ja[nv + k] - Jb[nv + k]) +
                     e2 * (Ja[2 * nv + k] - Jb[2 * nv + k]);
          }
          jd[r + i] = e0 * (aa[0] - ab[0]) + e1 * (aa[1] - ab[1]) + e2 * (aa[2] - ab[2]);
        }
        r += 2;
      } else {
        for (int j = 0; j < 3; ++j) {
          double* row = Jh + (r + j) * nv;
          for (int k = 0; k < nv; ++k) row[k] = Ja[j * nv + k] - Jb[j * nv + k];
          jd[r + j] = aa[j] - ab[j];
        }
        r += 3;
      }
    }
  }
  for (int dof : t_.spring_dof) {
    double* row = Jh + r * nv;
    for (int k = 0; k < nv; ++k) row[k] = 0.0;
    row[dof] = 1.0;
    jd[r] = 0.0;
    ++r;
  }
  for (int side = 0; side < 2; ++side) {
    const int i1 = t_.toe_point[side], i2 = t_.heel_point[side];
    const double* p1 = s_.pt_p + 3 * i1;
    const double* p2 = s_.pt_p + 3 * i2;
    const double lx = p1[0] - p2[0], ly = p1[1] - p2[1];
    const double hl = std::hypot(lx, ly);
    const double tx = lx / hl, ty = ly / hl;
    const double* J1 = pJ + 3 * nv * i1;
    const double* J2 = pJ + 3 * nv * i2;
    const double* a1 = pa + 3 * i1;
    const double* a2 = pa + 3 * i2;
    double* row = Jh + r * nv;
    for (int k = 0; k < nv; ++k) {
      row[k] = tx * J1[k] + ty * J1[nv + k];                  // toe, along the foot line
      row[nv + k] = -ty * J1[k] + tx * J1[nv + k];            // toe, lateral
      row[2 * nv + k] = J1[2 * nv + k];                       // toe, vertical
      row[3 * nv + k] = -ty * J2[k] + tx * J2[nv + k];        // heel, lateral
      row[4 * nv + k] = J2[2 * nv + k];                       // heel, vertical
    }
    jd[r] = tx * a1[0] + ty * a1[1];
    jd[r + 1] = -ty * a1[0] + tx * a1[1];
    jd[r + 2] = a1[2];
    jd[r + 3] = -ty * a2[0] + tx * a2[1];
    jd[r + 4] = a2[2];
    r += kContactRowsPerFoot;
  }
  for (int k = 0; k < nv; ++k) s_.Y[(nh_ + nu_) * nv + k] = s_.C[k];
}

// CoM of the whole robot: J_com column k = (m_sub(b_k) / M)(cdof_lin_k + cdof_ang_k x
// (c_sub(b_k) - o)), the subtree of the dof's body moving rigidly with dof k (what
// mj_jacSubtreeCom sums body by body); Jdot_com qd from the root's cfrc_int of the qacc = 0
// pass: the net force on the robot there is sum_b m_b (a_b - g) = M (Jdot_com qd - g).
void Formulation::com() {
  const mjModel* m = m_;
  const mjData* d = d_;
  const int root = t_.pelvis_body;
  for (int j = 0; j < 3; ++j) p_com_[j] = d->subtree_com[3 * root + j];
  const double total = m->body_subtreemass[root];
  v_com_ = {0.0, 0.0, 0.0};
  for (int k = 0; k < nv_; ++k) {
    const int b = m->dof_bodyid[k];
    const double* cd = d->cdof + 6 * k;
    double r[3], c[3];
    for (int j = 0; j < 3; ++j) r[j] = d->subtree_com[3 * b + j] - origin_[j];
    cross3(cd, r, c);
    const double s = m->body_subtreemass[b] / total;
    for (int j = 0; j < 3; ++j) {
      const double x = s * (cd[3 + j] + c[j]);
      J_com_[j * nv_ + k] = x;
      v_com_[j] += x * d->qvel[k];
    }
  }
  const double* g = m->opt.gravity;
  for (int j = 0; j < 3; ++j) {
    jd_com_[j] = d->cfrc_int[6 * root + 3 + j] / t_.total_mass + g[j];
  }
}

// Elimination terms of both feet's rows (tsc._elimination_terms): X = D^-1 Y in one mj_solveM,
// Linv = J D^-1 J^T, rhs = [-J D^-1 B | J D^-1 C - Jdot qd + b] with the contact stabilisation
// b = -Kd_c J_c qd - Kp_c e (e: toe/heel height difference) on the stance rows, Xa = D^-1 [B|-C].
void Formulation::elimination() {
  const int nv = nv_, nh = nh_, nu = nu_, nc = nu + 1;
  const double* Y = s_.Y;
  mj_solveM(m_, d_, X_.data(), Y, nh + nu + 1);
  const double* XC = X_.data() + (nh + nu) * nv;
  for (int i = 0; i < nh; ++i) {
    const double* xi = X_.data() + i * nv;
    for (int j = i; j < nh; ++j) {
      const double* yj = Y + j * nv;
      double s = 0.0;
      for (int k = 0; k < nv; ++k) s += xi[k] * yj[k];
      L_all_[i * nh + j] = s;
      L_all_[j * nh + i] = s;
    }
    double* rr = rhs_all_.data() + i * nc;
    for (int a = 0; a < nu; ++a) rr[a] = -xi[t_.actuated_dof[a]];
    const double* yi = Y + i * nv;
    double s = 0.0;
    for (int k = 0; k < nv; ++k) s += yi[k] * XC[k];
    rr[nu] = s - s_.jd_h[i];
  }
  if (p_.kd_contact != 0.0 || p_.kp_contact != 0.0) {
    const double* qd = d_->qvel;
    for (int i = n_internal_; i < nh; ++i) {
      const double* yi = Y + i * nv;
      double v = 0.0;
      for (int k = 0; k < nv; ++k) v += yi[k] * qd[k];
      rhs_all_[i * nc + nu] -= p_.kd_contact * v;
    }
    for (int side = 0; side < 2; ++side) {
      const double z1 = s_.pt_p[3 * t_.toe_point[side] + 2];
      const double z2 = s_.pt_p[3 * t_.heel_point[side] + 2];
      const double dz = p_.kp_contact * (0.5 * (z1 - z2));
      const int r = n_internal_ + kContactRowsPerFoot * side;
      rhs_all_[(r + 2) * nc + nu] -= dz;  // toe vertical
      rhs_all_[(r + 4) * nc + nu] += dz;  // heel vertical
    }
  }
  for (int k = 0; k < nv; ++k) {
    double* xa = Xa_.data() + k * nc;
    for (int a = 0; a < nu; ++a) xa[a] = X_[(nh + a) * nv + k];
    xa[nu] = -XC[k];
  }
}

}  // namespace downstep_tsc_core
