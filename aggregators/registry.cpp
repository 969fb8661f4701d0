#include <cmath>
#include <stdexcept>

#include "aggregators/borda.hpp"
#include "aggregators/leader.hpp"
#include "aggregators/majority.hpp"
#include "aggregators/mob.hpp"

namespace crowddrone::agg {

namespace {
constexpr std::array<std::string_view, 5> names = {"mob", "leader", "majority", "borda",
                                                   "weighted-borda"};
}

std::span<const std::string_view> aggregator_names() { return names; }

std::string validate(const Params& p) {
  if (!std::isfinite(p.window_s) || p.window_s <= 0) return "window must be a number > 0 seconds";
  if (!std::isfinite(p.alpha) || p.alpha < 0 || p.alpha > 1) return "alpha must be in [0, 1]";
  if (!std::isfinite(p.w0) || p.w0 < 0) return "w0 must be a number >= 0";
  return {};
}

std::unique_ptr<Aggregator> make_aggregator(std::string_view name, const Params& params) {
  if (std::string why = validate(params); !why.empty()) throw std::invalid_argument(why);
  if (name == "mob") return std::make_unique<Mob>(params);
  if (name == "leader") return std::make_unique<Leader>(params);
  if (name == "majority") return std::make_unique<RealTimeMajority>(params);
  if (name == "borda") return std::make_unique<RealTimeBorda>(params, false);
  if (name == "weighted-borda") return std::make_unique<RealTimeBorda>(params, true);
  std::string list;
  for (std::string_view n : names) list += (list.empty() ? "" : ", ") + std::string(n);
  throw std::invalid_argument("unknown aggregator '" + std::string(name) + "' (valid: " + list +
                              ")");
}

}  // namespace crowddrone::agg
