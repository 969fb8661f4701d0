#include "server/study/phases.hpp"

#include <array>

namespace crowddrone::server::study {

namespace {

using P = Phase;
using T = Trigger;
using E = ExitStatus;

// Every move an assignment can make. An assignment is born in preview (the
// page's first visit with an assignment id is its accept).
//
//   from      trigger            to       exit status
constexpr Transition table[] = {
    {P::preview, T::accept, P::lobby, {}},
    {P::preview, T::repeat, P::blocked, E::blocked},
    {P::preview, T::check, P::checking, {}},

    {P::checking, T::accept, P::lobby, {}},
    {P::checking, T::repeat, P::blocked, E::blocked},

    {P::lobby, T::call, P::called, {}},
    {P::lobby, T::heartbeat_lost, P::away, {}},
    {P::lobby, T::lobby_timeout, P::done, E::lobby_timeout},
    {P::lobby, T::released, P::done, E::released},
    {P::lobby, T::kick, P::dropped, E::kicked},

    {P::called, T::start_ready, P::flying, {}},
    {P::called, T::join_mid_run, P::flying, {}},
    {P::called, T::start_not_ready, P::lobby, {}},
    {P::called, T::too_many_missed, P::dropped, E::missed_calls},
    {P::called, T::flight_full, P::done, E::released},
    {P::called, T::flight_ended, P::lobby, {}},
    {P::called, T::heartbeat_lost, P::away, {}},
    {P::called, T::kick, P::dropped, E::kicked},

    {P::flying, T::plan_done, P::done, E::completed},
    {P::flying, T::heartbeat_lost, P::away, {}},
    {P::flying, T::kick, P::dropped, E::kicked},

    {P::away, T::back, P::lobby, {}},
    {P::away, T::back_flying, P::flying, {}},
    {P::away, T::away_too_long, P::dropped, E::dropped},
    {P::away, T::released, P::done, E::released},
    {P::away, T::kick, P::dropped, E::kicked},
};

}  // namespace

std::span<const Transition> transitions() { return table; }

std::optional<Transition> next(Phase from, Trigger trigger) {
  for (const Transition& t : table)
    if (t.from == from && t.trigger == trigger) return t;
  return std::nullopt;
}

bool is_terminal(Phase p) { return p == P::done || p == P::dropped || p == P::blocked; }
bool is_paid_waiting(Phase p) { return p == P::lobby || p == P::called; }

std::string_view to_string(Phase p) {
  constexpr std::array<std::string_view, phase_count> names = {
      "preview", "lobby", "called", "flying", "done", "away", "dropped", "blocked", "checking"};
  return names.at(static_cast<std::size_t>(p));
}

std::string_view to_string(Trigger t) {
  constexpr std::array<std::string_view, 18> names = {
      "accept",          "repeat",         "call",
      "start_ready",     "join_mid_run",   "start_not_ready",
      "too_many_missed", "flight_full",    "flight_ended",
      "plan_done",       "heartbeat_lost", "back",
      "back_flying",     "away_too_long",  "lobby_timeout",
      "released",        "kick",           "check"};
  return names.at(static_cast<std::size_t>(t));
}

std::string_view to_string(ExitStatus e) {
  constexpr std::array<std::string_view, 7> names = {
      "completed", "lobby_timeout", "released", "missed_calls", "dropped", "kicked", "blocked"};
  return names.at(static_cast<std::size_t>(e));
}

std::optional<Phase> parse_phase(std::string_view s) {
  for (std::size_t i = 0; i < phase_count; ++i)
    if (to_string(static_cast<Phase>(i)) == s) return static_cast<Phase>(i);
  return std::nullopt;
}

std::optional<ExitStatus> parse_exit(std::string_view s) {
  for (int i = 0; i < 7; ++i)
    if (to_string(static_cast<ExitStatus>(i)) == s) return static_cast<ExitStatus>(i);
  return std::nullopt;
}

}  // namespace crowddrone::server::study
