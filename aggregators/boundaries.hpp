// The recalculation boundaries T_i = i * window, i = 1, 2, ... of Eq. 6 and of
// Leader's elections, applied in order and each exactly once.
#pragma once

#include <cstdint>

namespace crowddrone::agg {

class Boundaries {
 public:
  explicit Boundaries(double window_s) : window_s_(window_s) {}

  /// Calls on_boundary(T_i) for every boundary T_i <= t not yet applied.
  template <class F>
  void advance(double t_s, F&& on_boundary) {
    for (double T = static_cast<double>(next_) * window_s_; T <= t_s;
         T = static_cast<double>(next_) * window_s_) {
      on_boundary(T);
      ++next_;
    }
  }

 private:
  double window_s_;
  std::uint64_t next_ = 1;  // index i of the next boundary to apply
};

}  // namespace crowddrone::agg
