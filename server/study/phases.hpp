// The phases of an assignment in a study, and every transition between them,
// as one table (phases.cpp) that the lobby follows and the tests read:
//
//   preview --accept--> lobby --call--> called --start(ready)--> flying --plan_done--> done
//
// plus away (no heartbeat), dropped (away too long, too many missed calls,
// kicked) and blocked (a repeat or banned worker). An arrival that MTurk has
// not yet counted as accepted waits in checking, which is never logged: the
// next poll of MTurk's counts takes it to lobby (or blocked) or refuses it
// (it leaves the lobby, as an unknown assignment does). A move that is not in the
// table is refused (next() returns nothing), so the lobby cannot invent one.
//
// Terminal phases are done, dropped and blocked; entering one sets the
// assignment's exit status, which says how it ended.
#pragma once

#include <cstddef>
#include <optional>
#include <span>
#include <string_view>

namespace crowddrone::server::study {

enum class Phase { preview, lobby, called, flying, done, away, dropped, blocked, checking };
inline constexpr std::size_t phase_count = 9;

/// What happened to an assignment.
enum class Trigger {
  accept,           ///< the page opened with an assignment (MTurk's accept)
  repeat,           ///< the worker took part before (or is banned)
  call,             ///< the flight is called
  start_ready,      ///< the flight (or the next run) starts and this worker confirmed
  join_mid_run,     ///< confirmed during a run, with study.join_mid_run
  start_not_ready,  ///< the flight starts and this worker did not confirm
  too_many_missed,  ///< ... for the study.max_missed_calls-th time
  flight_full,      ///< confirmed, but the flight already has study.flight_size members
  flight_ended,     ///< the flight ended before this called worker flew
  plan_done,        ///< the last run of the plan ended (or the admin ended the flight)
  heartbeat_lost,   ///< no heartbeat for study.heartbeat_timeout_s
  back,             ///< a heartbeat again, after being away
  back_flying,      ///< ... and the run this worker flew in is still on
  away_too_long,    ///< away for study.away_drop_s
  lobby_timeout,    ///< waited study.lobby_max_wait_s without flying
  released,         ///< the study no longer needs this worker (overbooked lobby)
  kick,             ///< the admin removed this worker
  check,            ///< MTurk's counts do not yet show this assignment as accepted
};

/// How an assignment ended (assignments.exit_status).
enum class ExitStatus {
  completed,
  lobby_timeout,
  released,
  missed_calls,
  dropped,
  kicked,
  blocked
};

struct Transition {
  Phase from;
  Trigger trigger;
  Phase to;
  std::optional<ExitStatus> exit;  ///< set when `to` is terminal
};

/// The whole table, in the order it is documented.
std::span<const Transition> transitions();

/// The transition `trigger` makes from `from`, or nothing when the table has none.
std::optional<Transition> next(Phase from, Trigger trigger);

bool is_terminal(Phase p);
/// Whether waiting pay accrues in this phase (present and waiting: lobby, called).
bool is_paid_waiting(Phase p);

std::string_view to_string(Phase p);
std::string_view to_string(Trigger t);
std::string_view to_string(ExitStatus e);
std::optional<Phase> parse_phase(std::string_view s);
std::optional<ExitStatus> parse_exit(std::string_view s);

}  // namespace crowddrone::server::study
