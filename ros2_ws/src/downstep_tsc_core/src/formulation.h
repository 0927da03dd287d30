// The TSC QP's data from a state (paper Sec. IV-B): CassieDynamics.update, the task outputs and
// tsc.formulate of downstep_controller, compiled. Dense row-major (numpy C order) throughout.
#pragma once

#include <mujoco/mujoco.h>

#include <array>
#include <string>
#include <vector>

namespace downstep_tsc_core {

constexpr int kContactRowsPerFoot = 5;  // toe: line, lateral, z; heel: lateral, z
constexpr int kRowsPerFoot = 9;         // constraint rows per stance foot (tsc.contact_selection)
constexpr int kMaxOutputs = 11;         // pelvis 3 + CoM xy 2 + z 1 + swing pos 3, pitch, yaw
constexpr int kMaxHolonomicRows = 48;   // bound of the chains + springs + both feet (24 here)

// One closed-chain connect of a leg: its two points (rows of the point table) and, for the
// planar foot loop, the tarsus whose x, y axes carry the 2 rows (-1: 3 world rows).
struct ChainPair {
  int point_a;
  int point_b;
  int tarsus_body;
};

// The index tables CassieDynamics builds in Python (names resolved there, not here).
struct Tables {
  std::vector<int> point_body;                 // npt: body of each point
  std::vector<std::array<double, 3>> point_local;   // npt: point in its body frame [m]
  std::vector<std::array<double, 3>> point_offset;  // npt: world offset added (toe/heel: -r e_z)
  std::vector<std::vector<int>> point_dofs;    // npt: dofs that move the point's body
  std::array<int, 3> rot_body{};               // pelvis, left foot, right foot
  std::array<std::vector<int>, 3> rot_dofs;    // dofs that move each of them
  std::array<std::vector<ChainPair>, 2> chains;  // per leg (left, right), connects order
  std::vector<int> spring_dof;                 // rigid spring rows, in order
  std::array<int, 2> toe_point{};              // per foot: point of the toe ground point
  std::array<int, 2> heel_point{};             // per foot: heel ground point
  std::array<int, 2> center_point{};           // per foot: capsule centre
  std::array<int, 2> foot_body{};              // per foot: body id
  std::vector<int> actuated_dof;               // nu, ACTUATOR_NAMES order
  std::vector<double> torque_limit;            // nu [N m]
  int pelvis_body = 0;
  double total_mass = 0.0;                     // [kg]
};

// The ControllerParams fields the formulation reads (frozen for the object's lifetime).
struct Params {
  double kp_pelvis_rot, kd_pelvis_rot, w_pelvis_rot;
  double kp_com_z, kd_com_z, w_com_z;
  double kp_com_xy, kd_com_xy, w_com_xy;
  double kp_swing_pos, kd_swing_pos, w_swing_pos;
  double kp_swing_rot, kd_swing_rot, w_swing_rot;
  double w_dsp_com_acc, w_torque, w_force;
  double mu, fz_min, kd_contact, kp_contact;
  bool grf_band_enabled;
  double grf_c, grf_delta_f;
};

// The reference values one plan's outputs use (tsc.pelvis_outputs, com_outputs, swing_outputs).
struct PlanReference {
  double z_com = 0.0, dz_com = 0.0, ddz_com = 0.0;      // [m, m/s, m/s^2]
  double pelvis_roll = 0.0, pelvis_pitch = 0.0, heading = 0.0;  // [rad]
  double swing_foot_pitch = 0.0;                        // [rad]
  std::array<double, 3> p_swing{}, v_swing{}, a_swing{};  // world [m, m/s, m/s^2]
};

// A plan: its stance feet (0 left, 1 right, in the order given), swing foot (-1: none), the
// horizontal-CoM row kind, and its cost extras.
enum class ComXy { kNone = 0, kTarget = 1, kZeroAcceleration = 2 };

struct Plan {
  std::vector<int> stance;
  int swing = -1;
  ComXy com_xy = ComXy::kNone;
  std::array<double, 2> xy_target{};       // [m] (ComXy::kTarget)
  std::vector<double> grf_desired;         // F^d per stance foot [N]; NaN = no band
  int extra_actuator = -1;                 // actuator with an extra torque weight (-1: none)
  double extra_weight = 0.0;               // [1/(N m)^2]
  double w_cop = 0.0;                      // CoP centring weight [1/N^2]
};

// One plan's QP over tau (tsc.QPMatrices' layout, row-major except A, which is column-major as
// OSQP takes a dense matrix's CSC values; A has m = nu + 9 n_feet rows).
struct QP {
  int nu = 0, m = 0, nh = 0, ny = 0;
  std::vector<double> P, q, A, lb, ub;     // P nu x nu (symmetric), A m x nu column-major
  std::vector<double> a0, A_tau;           // qdd = a0 + A_tau tau (nv, nv x nu)
  std::vector<double> f0, F_tau;           // F_h = f0 + F_tau tau (nh, nh x nu)
  std::vector<double> G, h;                // ydd_a = G tau + h (ny x nu, ny)
  std::vector<double> grf_bounds;          // n_feet x 2 [N]
  // the stacked outputs (tsc.Outputs): J (ny x nv), jdot_qdot, y_err, dy_err, ydd_d, kp, kd, w
  std::vector<double> Jy, jdot, err, derr, ydd_d, kp, kd, w;
};

// Buffers CassieDynamics owns in Python and the core writes each update (no copy): the point
// table, the rotation Jacobians, Y = [J_h (both feet); B^T; C] and Jdot_h qd.
struct SharedBuffers {
  double* pt_p;      // npt x 3
  double* pt_J;      // npt x 3 x nv
  double* pt_a;      // npt x 3
  double* rot_J;     // 3 x 3 x nv
  double* Y;         // (nh + nu + 1) x nv; rows nh .. nh + nu - 1 (B^T) are not written
  double* jd_h;      // nh
  double* C;         // nv
};

class Formulation {
 public:
  Formulation(const mjModel* m, mjData* d, Tables tables, Params params, SharedBuffers shared);

  // CassieDynamics.update + the per-state elimination terms (tsc._elimination_terms) + the CoM.
  void update(const double* qpos, const double* qvel);
  // tsc.pelvis/com/swing_outputs + tsc.formulate for one plan; throws std::domain_error when
  // the Schur complement is not positive definite (J_h rank deficient).
  void formulate(const Plan& plan, const PlanReference& ref, QP& out) const;

  int nv() const { return nv_; }
  int nu() const { return nu_; }
  int n_holonomic() const { return nh_; }
  int n_internal() const { return n_internal_; }
  int n_points() const { return npt_; }
  bool updated() const { return updated_; }

  // per-state terms, for the tests (row-major)
  const std::vector<double>& J_com() const { return J_com_; }
  const std::array<double, 3>& p_com() const { return p_com_; }
  const std::array<double, 3>& v_com() const { return v_com_; }
  const std::array<double, 3>& jd_com() const { return jd_com_; }
  const std::vector<double>& schur_all() const { return L_all_; }
  const std::vector<double>& rhs_all() const { return rhs_all_; }

 private:
  void points();
  void holonomic();
  void com();
  void elimination();
  void outputs(const Plan& plan, const PlanReference& ref, QP& out) const;

  const mjModel* m_;
  mjData* d_;
  Tables t_;
  Params p_;
  SharedBuffers s_;
  int nv_, nu_, npt_, nh_, n_chain_rows_, n_internal_;
  bool updated_ = false;
  std::array<double, 3> origin_{};
  std::vector<double> bias_;             // qfrc_bias of mj_rne (nv)
  std::vector<double> X_;                // D^-1 Y (rows)
  std::vector<double> L_all_;            // J D^-1 J^T (nh x nh)
  std::vector<double> rhs_all_;          // [-J D^-1 B | J D^-1 C - Jdot qd + b] (nh x (nu+1))
  std::vector<double> Xa_;               // D^-1 [B | -C] (nv x (nu+1))
  std::vector<double> J_com_;            // 3 x nv
  std::array<double, 3> p_com_{}, v_com_{}, jd_com_{};
};

}  // namespace downstep_tsc_core
