#include "aggregators/action.hpp"

namespace crowddrone::agg {

std::optional<Action> parse_action(std::string_view text) {
  for (Action a : all_actions)
    if (to_string(a) == text) return a;
  return std::nullopt;
}

std::string_view to_string(Action a) {
  switch (a) {
    case Action::forward: return "forward";
    case Action::backward: return "backward";
    case Action::left: return "left";
    case Action::right: return "right";
  }
  return "?";
}

}  // namespace crowddrone::agg
