// The simulator's hot path in C++: one control period's RK4 stages of the closed-loop
// dynamics in one call, Pinocchio's own C++ algorithms doing the dynamics.
//
// The Python Simulator (dynamics.py) stays the reference and does every rare case (a joint
// near a stop, a step in pieces, the proximal fallback, building the friction cache); this
// module does the two steps it takes at nearly every period, with the same equations in the
// same order:
//
//   rk4:           x+ = x + dt/6 (k1 + 2 k2 + 2 k3 + k4),  k = [v_s; a(q_s, v_s, tau_s)],
//                  tau_s = -d v_s + tau (+ J_tcp(q_s)^T w),
//                  a = constraintDynamics(...)  (closures Baumgarte-stabilised)
//   friction_rk4:  the first stage with the last step's friction forces f' as a guess,
//                  k1' = a(x, tau + f'); f = clip(gain [v; k1'] - guess_gain f', -level,
//                  level); k1 = k1' + G (f - f'); then the RK4 above with tau + f held.
//   advance:       the device's common period (Simulator.advance without contacts): the
//                  motor torques saturated, min(max(tau, low), high), as the generalized
//                  forces of the actuated joints, `steps` RK4 steps, and the TCP pose at the
//                  end (tcp_pose's), so that the next sample reads it without a call
//
// and the closures' kinematics that a control loop and a simulation check every few periods
// (kinematics.py's closure_residual and _closure_terms_at, the same Pinocchio calls in the
// same order, on a Data of their own):
//
//   closure_residual:  c = p1 - p2, the two ends' world positions oMi * placement, per
//                      point closure (with the orientation error log3(R2^T R1) of a 6-D one)
//   closure_terms:     (c, dc/dq): the ends' LOCAL_WORLD_ALIGNED frame Jacobians'
//                      difference, its linear rows (Jlog3(R2^T R1) R1^T times its angular
//                      rows for a 6-D closure), world axes
//
// The model is rebuilt here from the Python model's joints, inertias, armature and gravity
// (Plant's constructor), so no object crosses between two binding libraries; the tests
// check this model's dynamics against Pinocchio's Python bindings to 1e-12.
#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/constrained-dynamics.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/math.hpp>

#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <array>
#include <stdexcept>
#include <string>
#include <tuple>
#include <vector>

namespace py = pybind11;
namespace pin = pinocchio;

using Vec = Eigen::VectorXd;
using Mat = Eigen::MatrixXd;
using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

namespace
{
  pin::SE3 placement(const Eigen::Matrix4d & h)
  {
    return pin::SE3(h.topLeftCorner<3, 3>(), h.topRightCorner<3, 1>());
  }

  pin::JointModel joint_model(const std::string & kind, const Eigen::Vector3d & axis)
  {
    if (kind == "JointModelRX")
      return pin::JointModelRX();
    if (kind == "JointModelRY")
      return pin::JointModelRY();
    if (kind == "JointModelRZ")
      return pin::JointModelRZ();
    if (kind == "JointModelRevoluteUnaligned")
      return pin::JointModelRevoluteUnaligned(axis);
    if (kind == "JointModelPX")
      return pin::JointModelPX();
    if (kind == "JointModelPY")
      return pin::JointModelPY();
    if (kind == "JointModelPZ")
      return pin::JointModelPZ();
    if (kind == "JointModelPrismaticUnaligned")
      return pin::JointModelPrismaticUnaligned(axis);
    throw std::invalid_argument(
      "joint type " + kind
      + ": the native simulator takes 1-DOF revolute and prismatic joints only");
  }
} // namespace

class Plant
{
public:
  // joints: (parent, type, axis, placement 4x4, mass, lever, rotational inertia 3x3) per
  // joint of the tree, in Pinocchio's order from joint 1; neg_damping: minus the viscous
  // damping per joint (N m s/rad); constraints: (6 for a 6-D closure
  // else 3, joint1, placement1, joint2, placement2, Kp, Kd), every one LOCAL; prox:
  // (absolute accuracy, relative accuracy, mu, max iterations).
  Plant(
    const std::vector<py::tuple> & joints,
    const Eigen::Vector3d & gravity,
    const Vec & armature,
    const Vec & neg_damping,
    int tcp_joint,
    const Eigen::Matrix4d & tcp_placement,
    const std::vector<py::tuple> & constraints,
    const py::tuple & prox)
  : prox_(
      prox[0].cast<double>(), prox[1].cast<double>(), prox[2].cast<double>(),
      prox[3].cast<int>())
  {
    for (std::size_t i = 0; i < joints.size(); ++i)
    {
      const py::tuple & j = joints[i];
      const auto parent = j[0].cast<pin::JointIndex>();
      const pin::JointIndex id = model_.addJoint(
        parent, joint_model(j[1].cast<std::string>(), j[2].cast<Eigen::Vector3d>()),
        placement(j[3].cast<Eigen::Matrix4d>()), "joint" + std::to_string(i + 1));
      model_.appendBodyToJoint(
        id,
        pin::Inertia(
          j[4].cast<double>(), j[5].cast<Eigen::Vector3d>(), j[6].cast<Eigen::Matrix3d>()),
        pin::SE3::Identity());
    }
    if (armature.size() != model_.nv)
      throw std::invalid_argument("armature: expected one inertia per joint");
    model_.armature = armature;
    if (neg_damping.size() != model_.nv)
      throw std::invalid_argument("neg_damping: expected one value per joint");
    neg_damping_ = neg_damping;
    model_.gravity = pin::Motion(gravity, Eigen::Vector3d::Zero());
    tcp_ = model_.addFrame(pin::Frame(
      "tcp", static_cast<pin::JointIndex>(tcp_joint), placement(tcp_placement),
      pin::OP_FRAME));
    for (const py::tuple & c : constraints)
    {
      const pin::ContactType type = c[0].cast<int>() == 6 ? pin::CONTACT_6D : pin::CONTACT_3D;
      pin::RigidConstraintModel cmodel(
        type, model_, c[1].cast<pin::JointIndex>(), placement(c[2].cast<Eigen::Matrix4d>()),
        c[3].cast<pin::JointIndex>(), placement(c[4].cast<Eigen::Matrix4d>()), pin::LOCAL);
      cmodel.setBaumgarteCorrectorParameters(
        pin::BaumgarteCorrectorParametersTpl<double>(c[5].cast<double>(), c[6].cast<double>()));
      cmodels_.push_back(cmodel);
      cdatas_.push_back(pin::RigidConstraintData(cmodel));
    }
    data_ = pin::Data(model_);
    kin_ = pin::Data(model_);
    pin::initConstraintDynamics(model_, data_, cmodels_, cdatas_);
    for (const auto & cmodel : cmodels_)
      nc_ += rows_of(cmodel);
    const Eigen::Index nv = model_.nv;
    xs_ = Vec::Zero(2 * nv);
    k_ = Vec::Zero(2 * nv);
    acc_ = Vec::Zero(2 * nv);
    forces_ = Vec::Zero(nv);
    jac_ = Mat::Zero(6, nv);
  }

  int nv() const
  {
    return model_.nv;
  }

  // Joint accelerations (nv) of the closed chain for q, v and the generalized forces tau.
  Vec dynamics(const Vec & q, const Vec & v, const Vec & tau)
  {
    check(q, "q");
    check(v, "v");
    check(tau, "tau");
    return pin::constraintDynamics(model_, data_, q, v, tau, cmodels_, cdatas_, prox_);
  }

  // One RK4 step of dt from x = [q; v] with the generalized force tau (nv) held and the
  // viscous term neg_damping * v; wrench (6, or empty) at the TCP as J_tcp(q_s)^T w per
  // stage. Returns the new state.
  Vec rk4(const Vec & x, const Vec & tau, double dt, const Vec & wrench)
  {
    check(x, "x", 2);
    check(tau, "tau");
    if (wrench.size() != 0 && wrench.size() != 6)
      throw std::invalid_argument("wrench: expected 6 values or none");
    tau_ = tau;
    return rk4_step(x, dt, wrench);
  }

  // The friction cache of the Python simulator: fric, the m friction rows; gain (m, 2 nv),
  // the map [v; a0] -> stick forces; guess_gain (m, m); cols (nv, m), G's friction columns;
  // level (m), the Coulomb levels (N m). Kept until the next call.
  void set_friction(
    const std::vector<int> & fric,
    const Mat & gain,
    const Mat & guess_gain,
    const Mat & cols,
    const Vec & level)
  {
    const Eigen::Index nv = model_.nv, m = static_cast<Eigen::Index>(fric.size());
    if (
      level.size() != m || gain.rows() != m || gain.cols() != 2 * nv || guess_gain.rows() != m
      || guess_gain.cols() != m || cols.rows() != nv || cols.cols() != m)
      throw std::invalid_argument("set_friction: inconsistent friction cache shapes");
    for (const int row : fric)
      if (row < 0 || row >= nv)
        throw std::invalid_argument("set_friction: friction row out of range");
    fric_ = fric;
    gain_ = gain;
    guess_gain_ = guess_gain;
    cols_ = cols;
    level_ = level;
  }

  // The friction step of dt (see the header) with the cache of set_friction and the last
  // step's forces guess: returns (x+, f, the TCP pose at x+ as tcp_pose gives it). force (3
  // values, N, or none): a force at the TCP held over the step as J_v^T F, J_v the TCP's
  // linear Jacobian at x that tcp_start computed (the user's hand; Python's held force).
  std::tuple<Vec, Vec, Vec> friction_rk4(
    const Vec & x, const Vec & tau, double dt, const Vec & guess, const std::vector<double> & force)
  {
    check(x, "x", 2);
    check(tau, "tau");
    const Eigen::Index nv = model_.nv, m = static_cast<Eigen::Index>(fric_.size());
    if (guess.size() != m)
      throw std::invalid_argument("friction_rk4: expected one guess per friction row");
    tau_ = tau;
    if (!force.empty())
    {
      if (force.size() != 3)
        throw std::invalid_argument("friction_rk4: expected a force of 3 values or none");
      if (!start_valid_ || start_ != x)
        throw std::invalid_argument("friction_rk4: a force needs tcp_start at the same x first");
      const Eigen::Map<const Eigen::Vector3d> f3(force.data());
      tau_ += jac_start_.topRows<3>().transpose() * f3;
    }
    for (Eigen::Index i = 0; i < m; ++i)
      tau_[fric_[i]] += guess[i];
    xs_ = x;
    const Vec none;
    stage(none); // k1' = a0 + G f'
    Vec f = gain_ * k_;
    f -= guess_gain_ * guess;
    f = f.cwiseMax(-level_).cwiseMin(level_);
    if (f != guess)
    {
      const Vec change = f - guess;
      for (Eigen::Index i = 0; i < m; ++i)
        tau_[fric_[i]] += change[i];
      k_.tail(nv) += cols_ * change;
    }
    Vec next = finish_rk4(x, dt, none);
    Vec pose = tcp_pose(next.head(nv));
    return {next, f, pose};
  }

  // The actuated joints (indices into v, in command order) and their torque limits (N m)
  // for advance.
  void set_actuation(const std::vector<int> & index, const Vec & low, const Vec & high)
  {
    const auto n = static_cast<Eigen::Index>(index.size());
    if (low.size() != n || high.size() != n)
      throw std::invalid_argument("set_actuation: expected one low and one high limit per joint");
    for (const int i : index)
      if (i < 0 || i >= model_.nv)
        throw std::invalid_argument("set_actuation: joint index out of range");
    act_ = index;
    low_ = low;
    high_ = high;
  }

  // steps RK4 steps of dt from x with the motor torques tau_act saturated at the limits of
  // set_actuation (the other joints unforced) and the TCP wrench (6, or empty) held;
  // returns (x+, the saturated torques, the TCP pose at x+).
  std::tuple<Vec, Vec, Vec> advance(
    const Vec & x, const Vec & tau_act, double dt, int steps, const Vec & wrench)
  {
    check(x, "x", 2);
    const auto n = static_cast<Eigen::Index>(act_.size());
    if (tau_act.size() != n || n == 0)
      throw std::invalid_argument(
        "advance: expected " + std::to_string(n) + " motor torques (set_actuation first)");
    if (wrench.size() != 0 && wrench.size() != 6)
      throw std::invalid_argument("wrench: expected 6 values or none");
    Vec applied(n);
    tau_ = Vec::Zero(model_.nv);
    for (Eigen::Index k = 0; k < n; ++k)
    {
      applied[k] = std::min(std::max(tau_act[k], low_[k]), high_[k]);
      tau_[act_[k]] = applied[k];
    }
    Vec state = x;
    for (int i = 0; i < steps; ++i)
      state = rk4_step(state, dt, wrench);
    return {state, applied, tcp_pose(state.head(model_.nv))};
  }

  // TCP position (m) and linear velocity (m/s) at x = [q; v], as two lists of 3 floats;
  // keeps the TCP Jacobian there for friction_rk4's force.
  std::pair<std::array<double, 3>, std::array<double, 3>> tcp_start(const Vec & x)
  {
    check(x, "x", 2);
    const Eigen::Index nv = model_.nv;
    jac_start_.setZero(6, nv);
    pin::computeFrameJacobian(
      model_, data_, x.head(nv), tcp_, pin::LOCAL_WORLD_ALIGNED, jac_start_);
    const Eigen::Vector3d p = data_.oMf[tcp_].translation();
    const Eigen::Vector3d v = jac_start_.topRows<3>() * x.tail(nv);
    start_ = x;
    start_valid_ = true;
    return {{p[0], p[1], p[2]}, {v[0], v[1], v[2]}};
  }

  // TCP position (3), linear velocity (3) and frame Jacobian (6 x nv, LOCAL_WORLD_ALIGNED)
  // at x = [q; v].
  py::tuple tcp(const Vec & x)
  {
    check(x, "x", 2);
    const Eigen::Index nv = model_.nv;
    jac_.setZero();
    pin::computeFrameJacobian(
      model_, data_, x.head(nv), tcp_, pin::LOCAL_WORLD_ALIGNED, jac_);
    const Eigen::Vector3d position = data_.oMf[tcp_].translation();
    const Eigen::Vector3d velocity = jac_.topRows<3>() * x.tail(nv);
    return py::make_tuple(position, velocity, jac_);
  }

  // TCP pose [px, py, pz, alpha, beta, gamma] (m, rad; roll-pitch-yaw about world axes) at
  // the positions q (kinematics.tcp_pose's, in Pinocchio's C++)
  Vec tcp_pose(const Vec & q)
  {
    check(q, "q");
    pin::forwardKinematics(model_, data_, q);
    const pin::SE3 & placement = pin::updateFramePlacement(model_, data_, tcp_);
    Vec pose(6);
    pose.head<3>() = placement.translation();
    pose.tail<3>() = pin::rpy::matrixToRpy(placement.rotation());
    return pose;
  }

  // The closure error c(q) (nc: m, and rad for a 6-D closure's orientation), stacked in the
  // closures' order.
  Vec closure_residual(const Vec & q)
  {
    check(q, "q");
    pin::forwardKinematics(model_, kin_, q);
    Vec r(nc_);
    Eigen::Index row = 0;
    for (const auto & c : cmodels_)
    {
      const pin::SE3 & m1 = kin_.oMi[c.joint1_id];
      const pin::SE3 & m2 = kin_.oMi[c.joint2_id];
      r.segment<3>(row) = m1.act(c.joint1_placement.translation())
        - m2.act(c.joint2_placement.translation());
      if (c.type == pin::CONTACT_6D)
      {
        const Eigen::Matrix3d r1 = (m1 * c.joint1_placement).rotation();
        const Eigen::Matrix3d r2 = (m2 * c.joint2_placement).rotation();
        r.segment<3>(row + 3) = pin::log3(Eigen::Matrix3d(r2.transpose() * r1));
      }
      row += rows_of(c);
    }
    return r;
  }

  // (c(q), dc/dq (nc x nv)), world axes.
  std::pair<Vec, Mat> closure_terms(const Vec & q)
  {
    check(q, "q");
    const Eigen::Index nv = model_.nv;
    pin::computeJointJacobians(model_, kin_, q);
    Vec r(nc_);
    Mat jac(nc_, nv);
    Mat j1 = Mat::Zero(6, nv), j2 = Mat::Zero(6, nv);
    Eigen::Index row = 0;
    for (const auto & c : cmodels_)
    {
      const pin::SE3 f1 = kin_.oMi[c.joint1_id] * c.joint1_placement;
      const pin::SE3 f2 = kin_.oMi[c.joint2_id] * c.joint2_placement;
      r.segment<3>(row) = f1.translation() - f2.translation();
      j1.setZero();
      j2.setZero();
      pin::getFrameJacobian(
        model_, kin_, c.joint1_id, c.joint1_placement, pin::LOCAL_WORLD_ALIGNED, j1);
      pin::getFrameJacobian(
        model_, kin_, c.joint2_id, c.joint2_placement, pin::LOCAL_WORLD_ALIGNED, j2);
      const Mat diff = j1 - j2;
      jac.middleRows(row, 3) = diff.topRows(3);
      if (c.type == pin::CONTACT_6D)
      {
        const Eigen::Matrix3d rel = f2.rotation().transpose() * f1.rotation();
        r.segment<3>(row + 3) = pin::log3(rel);
        Eigen::Matrix3d jlog;
        pin::Jlog3(rel, jlog);
        const Eigen::Matrix3d left = jlog * f1.rotation().transpose();
        jac.middleRows(row + 3, 3) = left * diff.bottomRows(3);
      }
      row += rows_of(c);
    }
    return {r, jac};
  }

private:
  void check(const Vec & v, const char * name, int times = 1) const
  {
    if (v.size() != times * model_.nv)
      throw std::invalid_argument(
        std::string(name) + ": expected " + std::to_string(times * model_.nv) + " values, got "
        + std::to_string(v.size()));
  }

  // a closure's rows in c: 3 for a point, 6 with the orientation
  static Eigen::Index rows_of(const pin::RigidConstraintModel & c)
  {
    return c.type == pin::CONTACT_6D ? 6 : 3;
  }

  // one RK4 step of dt from x with tau_ held (rk4's)
  Vec rk4_step(const Vec & x, double dt, const Vec & wrench)
  {
    xs_ = x;
    stage(wrench);
    return finish_rk4(x, dt, wrench);
  }

  // k_ = [v_s; a(q_s, v_s, tau_ - d v_s (+ J(q_s)^T w))] at xs_ = [q_s; v_s]
  void stage(const Vec & wrench)
  {
    const Eigen::Index nv = model_.nv;
    forces_ = neg_damping_.cwiseProduct(xs_.tail(nv));
    forces_ += tau_;
    if (wrench.size() == 6)
    {
      jac_.setZero();
      pin::computeFrameJacobian(
        model_, data_, xs_.head(nv), tcp_, pin::LOCAL_WORLD_ALIGNED, jac_);
      forces_ += jac_.transpose() * wrench;
    }
    k_.head(nv) = xs_.tail(nv);
    k_.tail(nv) = pin::constraintDynamics(
      model_, data_, xs_.head(nv), xs_.tail(nv), forces_, cmodels_, cdatas_, prox_);
  }

  // the rest of RK4 with k1 in k_ (Python's _rk4, in its floating-point order)
  Vec finish_rk4(const Vec & x, double dt, const Vec & wrench)
  {
    const double half = 0.5 * dt;
    acc_ = k_;
    xs_ = x + k_ * half;
    for (const double weight : {half, dt})
    {
      stage(wrench);
      acc_ = acc_ + k_ * 2.0;
      xs_ = x + k_ * weight;
    }
    stage(wrench);
    acc_ = acc_ + k_;
    return x + acc_ * (dt / 6.0);
  }

  pin::Model model_;
  pin::Data data_, kin_;
  Eigen::Index nc_ = 0;
  std::vector<pin::RigidConstraintModel, Eigen::aligned_allocator<pin::RigidConstraintModel>>
    cmodels_;
  std::vector<pin::RigidConstraintData, Eigen::aligned_allocator<pin::RigidConstraintData>>
    cdatas_;
  pin::ProximalSettings prox_;
  pin::FrameIndex tcp_;
  Vec neg_damping_, xs_, k_, acc_, forces_, tau_, level_;
  Mat jac_, jac_start_, gain_, guess_gain_, cols_;
  std::vector<int> fric_, act_;
  Vec low_, high_;
  Vec start_;
  bool start_valid_ = false;
};

PYBIND11_MODULE(_physics, m)
{
  m.doc() = "The simulator's hot path (RK4 of Pinocchio's constrained dynamics) in C++.";
  py::class_<Plant>(m, "Plant")
    .def(
      py::init<
        const std::vector<py::tuple> &, const Eigen::Vector3d &, const Vec &, const Vec &, int,
        const Eigen::Matrix4d &, const std::vector<py::tuple> &, const py::tuple &>(),
      py::arg("joints"), py::arg("gravity"), py::arg("armature"), py::arg("neg_damping"),
      py::arg("tcp_joint"),
      py::arg("tcp_placement"), py::arg("constraints"), py::arg("prox"))
    .def_property_readonly("nv", &Plant::nv)
    .def("dynamics", &Plant::dynamics, py::arg("q"), py::arg("v"), py::arg("tau"))
    .def("rk4", &Plant::rk4, py::arg("x"), py::arg("tau"), py::arg("dt"), py::arg("wrench"))
    .def(
      "set_friction", &Plant::set_friction, py::arg("fric"), py::arg("gain"),
      py::arg("guess_gain"), py::arg("cols"), py::arg("level"))
    .def(
      "friction_rk4", &Plant::friction_rk4, py::arg("x"), py::arg("tau"), py::arg("dt"),
      py::arg("guess"), py::arg("force") = std::vector<double>())
    .def("tcp_start", &Plant::tcp_start, py::arg("x"))
    .def("tcp", &Plant::tcp, py::arg("x"))
    .def("tcp_pose", &Plant::tcp_pose, py::arg("q"))
    .def(
      "set_actuation", &Plant::set_actuation, py::arg("index"), py::arg("low"),
      py::arg("high"))
    .def(
      "advance", &Plant::advance, py::arg("x"), py::arg("tau_act"), py::arg("dt"),
      py::arg("steps"), py::arg("wrench"))
    .def("closure_residual", &Plant::closure_residual, py::arg("q"))
    .def("closure_terms", &Plant::closure_terms, py::arg("q"));
}
