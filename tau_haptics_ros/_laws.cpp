// The control laws' and the simulated device's per-period arithmetic in C++: one call
// instead of a dozen numpy calls on six-vectors, each of which costs more to dispatch than
// its arithmetic.
//
// The Python law stays the reference and does every case this does not (control/pid.py:
// a reference trajectory, no native build); this computes the same equations elementwise,
// in numpy's floating-point order (built without contraction into fused multiply-adds), so
// that the two agree to the last bit (test_native_laws). Only pybind11 and the standard
// library: it builds in seconds, without Pinocchio.
//
//   pid_law: the six 2-DOF PIDs' law (PidController._law, without a trajectory):
//     dy = cr - q;  D = ad D + bd (dy - dy_prev);  v = ff + kp (br - q) + I + D;
//     u = min(max(v, -lim), lim);  I = I + ki_t ie(r - q)  [+ t_tt (u - v) with anti-windup]
//   with ie(e) = 0 where |e| <= threshold (the integral resting within half an encoder
//   count: Controller.integral_error), else e; threshold < 0: ie(e) = e. It returns u (a
//   new array) and updates the controller's state in place: D, dy_prev (= dy), I and the
//   saturated flags (u != v).
//
//   state_within: the control loop's per-period test of a joint state (WallLoop.command):
//     True if q and qd are C-ordered float64 vectors of n values whose sums are finite
//     (summed in order, as Python's sum of their floats: every value finite, no overflow)
//     with low <= q <= high and |qd| <= vmax elementwise; False for anything else, which the
//     Python checks then look at to say what is wrong.
//
//   deviation: the loss detector's largest |q - reference| and its joint (the first of equal
//     ones, as numpy's argmax), for control/watch.py
//
//   encode: the encoders (sim/sensing.py's Encoder, the header's equations with the constant
//     terms summed once): n = floor(q inv + shift), reading = level0 + n resolution
//   dac:    the DAC (sensing.py's TorqueDac): min(max(rint(tau inv_step), lo), hi) step
//   (Python's sensing classes stay the reference, and test_native_laws holds these to them
//   bit for bit.)
//
// Arguments are taken as the arrays they are (C-ordered float64 vectors, as numpy makes
// them): converting one costs more than the whole law, so anything else is refused.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace py = pybind11;

namespace
{

using Api = py::detail::npy_api;

// the data of a C-ordered vector of n elements of numpy type ``type`` (``writable``: and
// writable), else nullptr
char * data_or_null(const py::handle & h, py::ssize_t n, int type, bool writable = false)
{
  if (!Api::get().PyArray_Check_(h.ptr()))
  {
    return nullptr;
  }
  const auto * arr = py::detail::array_proxy(h.ptr());
  const auto * descr = py::detail::array_descriptor_proxy(arr->descr);
  const bool ok = arr->nd == 1 && arr->dimensions[0] == n && descr->type_num == type &&
    (arr->flags & Api::NPY_ARRAY_C_CONTIGUOUS_) &&
    (!writable || (arr->flags & Api::NPY_ARRAY_WRITEABLE_));
  return ok ? arr->data : nullptr;
}

// the same, else an error naming the function and the argument; ``writable``: the state
// updated in place
char * data_of(
  const py::handle & h, py::ssize_t n, const char * name, int type, bool writable = false,
  const char * function = "pid_law")
{
  char * data = data_or_null(h, n, type, writable);
  if (data != nullptr)
  {
    return data;
  }
  throw std::invalid_argument(
    std::string(function) + ": " + name + ": expected a C-ordered " +
    (type == Api::NPY_BOOL_ ? "bool" : "float64") + (writable ? " writable" : "") +
    " array of " + std::to_string(n) + " values");
}

// the length of a one-dimensional array (its other properties checked by in()), else an
// error naming the function and the argument
py::ssize_t length_of(const py::handle & h, const char * function, const char * name)
{
  if (!Api::get().PyArray_Check_(h.ptr()) || py::detail::array_proxy(h.ptr())->nd != 1)
  {
    throw std::invalid_argument(
      std::string(function) + ": " + name + ": expected a float64 vector");
  }
  return py::detail::array_proxy(h.ptr())->dimensions[0];
}

const double * in(
  const py::handle & h, py::ssize_t n, const char * name, const char * function = "pid_law")
{
  return reinterpret_cast<const double *>(data_of(h, n, name, Api::NPY_DOUBLE_, false, function));
}

double * state(const py::handle & h, py::ssize_t n, const char * name)
{
  return reinterpret_cast<double *>(data_of(h, n, name, Api::NPY_DOUBLE_, true));
}

py::array_t<double> pid_law(
  const py::handle & q, const py::handle & cr, const py::handle & br, const py::handle & r,
  const py::handle & kp, const py::handle & ad, const py::handle & bd, const py::handle & ff,
  const py::handle & ki_t, const py::handle & t_tt, const py::handle & lim,
  const py::handle & deriv, const py::handle & prev_dy, const py::handle & integral,
  const py::handle & saturated, bool anti_windup, double threshold)
{
  const py::ssize_t n = length_of(q, "pid_law", "q");
  const double * q_ = in(q, n, "q");
  const double * cr_ = in(cr, n, "cr");
  const double * br_ = in(br, n, "br");
  const double * r_ = in(r, n, "r");
  const double * kp_ = in(kp, n, "kp");
  const double * ad_ = in(ad, n, "ad");
  const double * bd_ = in(bd, n, "bd");
  const double * ff_ = in(ff, n, "ff");
  const double * ki_t_ = in(ki_t, n, "ki_t");
  const double * t_tt_ = in(t_tt, n, "t_tt");
  const double * lim_ = in(lim, n, "lim");
  double * d_ = state(deriv, n, "deriv");
  double * pdy_ = state(prev_dy, n, "prev_dy");
  double * i_ = state(integral, n, "integral");
  bool * s_ = reinterpret_cast<bool *>(data_of(saturated, n, "saturated", Api::NPY_BOOL_, true));
  py::array_t<double> u(n);
  double * u_ = u.mutable_data();
  for (py::ssize_t k = 0; k < n; ++k)
  {
    const double dy = cr_[k] - q_[k];
    const double d = ad_[k] * d_[k] + bd_[k] * (dy - pdy_[k]);
    const double v = ff_[k] + kp_[k] * (br_[k] - q_[k]) + i_[k] + d;
    const double out = std::min(std::max(v, -lim_[k]), lim_[k]);
    const double e = r_[k] - q_[k];
    const double ie = std::fabs(e) <= threshold ? 0.0 : e;
    double integ = i_[k] + ki_t_[k] * ie;
    if (anti_windup)
    {
      integ = integ + t_tt_[k] * (out - v);
    }
    u_[k] = out;
    d_[k] = d;
    pdy_[k] = dy;
    i_[k] = integ;
    s_[k] = out != v;
  }
  return u;
}

bool state_within(
  const py::handle & q, const py::handle & qd, const py::handle & low, const py::handle & high,
  const py::handle & vmax)
{
  const py::ssize_t n = length_of(low, "state_within", "low");
  const double * lo_ = in(low, n, "low", "state_within");
  const double * hi_ = in(high, n, "high", "state_within");
  const double * vm_ = in(vmax, n, "vmax", "state_within");
  const auto * q_ = reinterpret_cast<const double *>(data_or_null(q, n, Api::NPY_DOUBLE_));
  const auto * qd_ = reinterpret_cast<const double *>(data_or_null(qd, n, Api::NPY_DOUBLE_));
  if (q_ == nullptr || qd_ == nullptr)
  {
    return false;
  }
  double sum_q = 0.0, sum_qd = 0.0;
  bool within = true;
  for (py::ssize_t k = 0; k < n; ++k)
  {
    sum_q += q_[k];
    sum_qd += qd_[k];
    within = within && lo_[k] <= q_[k] && q_[k] <= hi_[k] && std::fabs(qd_[k]) <= vm_[k];
  }
  return within && std::isfinite(sum_q) && std::isfinite(sum_qd);
}

py::tuple deviation(const py::handle & q, const py::handle & reference)
{
  const py::ssize_t n = length_of(q, "deviation", "q");
  const double * q_ = in(q, n, "q", "deviation");
  const double * r_ = in(reference, n, "reference", "deviation");
  double top = 0.0;
  py::ssize_t worst = -1;
  for (py::ssize_t k = 0; k < n; ++k)
  {
    const double d = std::fabs(q_[k] - r_[k]);
    if (worst < 0 || d > top)
    {
      top = d;
      worst = k;
    }
  }
  if (worst < 0)
  {
    throw std::invalid_argument("deviation: q: expected at least one value");
  }
  return py::make_tuple(top, worst);
}

py::tuple encode(
  const py::handle & q, const py::handle & inv, const py::handle & shift,
  const py::handle & level0, const py::handle & resolution)
{
  const py::ssize_t n = length_of(inv, "encode", "inv");
  const double * q_ = in(q, n, "q", "encode");
  const double * inv_ = in(inv, n, "inv", "encode");
  const double * shift_ = in(shift, n, "shift", "encode");
  const double * level_ = in(level0, n, "level0", "encode");
  const double * res_ = in(resolution, n, "resolution", "encode");
  py::array_t<double> counts(n), reading(n);
  double * c_ = counts.mutable_data();
  double * r_ = reading.mutable_data();
  for (py::ssize_t k = 0; k < n; ++k)
  {
    const double scaled = q_[k] * inv_[k];
    c_[k] = std::floor(scaled + shift_[k]);
    const double span = c_[k] * res_[k];
    r_[k] = level_[k] + span;
  }
  return py::make_tuple(counts, reading);
}

py::array_t<double> dac(
  const py::handle & tau, const py::handle & inv_step, double lo, double hi,
  const py::handle & step)
{
  const py::ssize_t n = length_of(step, "dac", "step");
  const double * tau_ = in(tau, n, "tau", "dac");
  const double * inv_ = in(inv_step, n, "inv_step", "dac");
  const double * step_ = in(step, n, "step", "dac");
  py::array_t<double> out(n);
  double * o_ = out.mutable_data();
  for (py::ssize_t k = 0; k < n; ++k)
  {
    const double code = std::min(std::max(std::nearbyint(tau_[k] * inv_[k]), lo), hi);
    o_[k] = code * step_[k];
  }
  return out;
}

}  // namespace

PYBIND11_MODULE(_laws, m)
{
  m.doc() = "The control laws' per-period arithmetic in C++ (control/pid.py's reference).";
  m.def(
    "pid_law", &pid_law,
    "pid_law(q, cr, br, r, kp, ad, bd, ff, ki_t, t_tt, lim, deriv, prev_dy, integral, "
    "saturated, anti_windup, threshold) -> u: one period of the six PIDs; deriv, prev_dy, "
    "integral and saturated are updated in place.");
  m.def(
    "state_within", &state_within,
    "state_within(q, qd, low, high, vmax) -> bool: q, qd C-ordered float64 vectors with "
    "finite sums, low <= q <= high and |qd| <= vmax; False for anything else.");
  m.def(
    "deviation", &deviation,
    "deviation(q, reference) -> (largest |q - reference|, its index, the first of equals).");
  m.def(
    "encode", &encode,
    "encode(q, inv, shift, level0, resolution) -> (counts, reading): the encoders' counts "
    "floor(q inv + shift) and readings level0 + counts resolution.");
  m.def(
    "dac", &dac,
    "dac(tau, inv_step, lo, hi, step) -> torques: min(max(rint(tau inv_step), lo), hi) step.");
}
