#include <cmath>
#include <sstream>
#include <stdexcept>

#include "aggregators/borda.hpp"
#include "aggregators/kemeny.hpp"
#include "aggregators/leader.hpp"
#include "aggregators/majority.hpp"
#include "aggregators/mob.hpp"

namespace crowddrone::agg {

namespace {
constexpr std::array<std::string_view, 6> names = {"mob",   "leader",         "majority",
                                                   "borda", "weighted-borda", "kemeny"};
}

std::span<const std::string_view> aggregator_names() { return names; }

namespace {
// "field: expected a number in [lo, hi]" when v is outside, else empty.
std::string check_range(const char* field, double v, double lo, double hi) {
  if (std::isfinite(v) && v >= lo && v <= hi) return {};
  std::ostringstream out;
  out << field << ": expected a number in [" << lo << ", " << hi << "]";
  return out.str();
}
}  // namespace

std::string validate(const Params& p) {
  for (const std::string& why :
       {check_range("window_s", p.window_s, 0.01, 600), check_range("alpha", p.alpha, 0, 1),
        check_range("w0", p.w0, 0, 1e6)})
    if (!why.empty()) return why;
  return {};
}

std::unique_ptr<Aggregator> make_aggregator(std::string_view name, const Params& params) {
  if (std::string why = validate(params); !why.empty()) throw std::invalid_argument(why);
  if (name == "mob") return std::make_unique<Mob>(params);
  if (name == "leader") return std::make_unique<Leader>(params);
  if (name == "majority") return std::make_unique<RealTimeMajority>(params);
  if (name == "borda") return std::make_unique<RealTimeBorda>(params, false);
  if (name == "weighted-borda") return std::make_unique<RealTimeBorda>(params, true);
  if (name == "kemeny") return std::make_unique<RealTimeKemeny>(params);
  std::string list;
  for (std::string_view n : names) list += (list.empty() ? "" : ", ") + std::string(n);
  throw std::invalid_argument("unknown aggregator '" + std::string(name) + "' (valid: " + list +
                              ")");
}

}  // namespace crowddrone::agg
