// Actions a crowd member can vote for and the decisions an aggregator makes.
//
// The paper's action set is Theta = {forward, backward, left, right} (Eq. 1).
// A decision is the expanded action of section 4.1.4: a linear component in
// {+1 forward, 0, -1 backward} and an angular component in {+1 left
// (counter-clockwise), 0, -1 right}.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string_view>

namespace crowddrone::agg {

enum class Action : std::uint8_t { forward = 0, backward = 1, left = 2, right = 3 };

inline constexpr std::size_t action_count = 4;
inline constexpr std::array<Action, action_count> all_actions = {Action::forward, Action::backward,
                                                                 Action::left, Action::right};

/// Index of an action into per-action arrays (tallies, counts).
constexpr std::size_t index(Action a) { return static_cast<std::size_t>(a); }

struct Decision {
  int linear = 0;   ///< +1 forward, 0 none, -1 backward
  int angular = 0;  ///< +1 left (counter-clockwise), 0 none, -1 right
  friend bool operator==(const Decision&, const Decision&) = default;
};

/// The decision that executes a single action (Mob, Leader, Majority).
constexpr Decision decision_of(Action a) {
  switch (a) {
    case Action::forward: return {1, 0};
    case Action::backward: return {-1, 0};
    case Action::left: return {0, 1};
    case Action::right: return {0, -1};
  }
  return {};
}

/// "forward" -> Action::forward; nullopt for any other text.
std::optional<Action> parse_action(std::string_view text);
std::string_view to_string(Action a);

}  // namespace crowddrone::agg
